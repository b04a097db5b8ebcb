"""The time-varying LCP is expanded about the reference's (q̄, ū, γ̄, β̄) (paper eqs. 19-21).

At stance knots of the shipped biped and quadruped gaits its Jacobians ∂q⁺/∂(q⁻, q, u)
match central differences of the nonlinear step (eq. 11) through the reference point;
the expansion about zero impulses (the old point) misses ∂(Bū)/∂q and ∂(Jᵀλ̄)/∂q and
is off by percents."""

from __future__ import annotations

import numpy as np
import pytest

from cimpc_drake.constants import GRAVITY
from cimpc_drake.contact.dynamics import nonlinear_step
from cimpc_drake.lcp import LcpSolverOptions
from cimpc_drake.planning.linearization import time_varying_lcp
from cimpc_drake.planning.trajopt import make_model
from cimpc_drake.tasks import get_motion, load_reference, reference_path

TIGHT = LcpSolverOptions(kappa_tol=1e-10, residual_tol=1e-11, max_iterations=200)


def stance_knots(ref, model, load: float = 0.05, clear: float = 5e-3) -> list[int]:
    """Knots t whose steps t−1, t, t+1 have every contact either loaded (γ > ``load`` m g h)
    or clear of the ground (φ > ``clear``), at least one loaded: away from contact switches."""
    mgh = float(model.plant.CalcTotalMass(model.context)) * GRAVITY * ref.h
    out = []
    for t in range(2, ref.T - 2):
        steady = all(np.all((ref.gamma[k] > load * mgh) | (model.evaluate(ref.q[k + 2]).phi > clear))
                     for k in (t - 1, t, t + 1))
        if steady and ref.gamma[t].max() > load * mgh:
            out.append(t)
    return out


def step_jacobian_fd(model, ref, t: int, eps: float = 1e-6) -> np.ndarray:
    """Central differences of q⁺ = nonlinear_step(q⁻, q, u) at the reference's step t, as
    (nq, 2 nq + nu) with the input block per impulse (the TVLCP's u is an impulse)."""
    h, nq, nu = ref.h, model.nq, model.nu
    th0 = np.concatenate([ref.q[t], ref.q[t + 1], ref.u[t] / h])
    J = np.empty((nq, 2 * nq + nu))
    for i in range(th0.size):
        e = np.zeros_like(th0)
        e[i] = eps
        qp = [nonlinear_step(model, x[:nq], x[nq:2 * nq], x[2 * nq:], h, kappa=1e-10).q_next for x in (th0 + e, th0 - e)]
        J[:, i] = (qp[0] - qp[1]) / (2 * eps)
    J[:, 2 * nq:] /= h
    return J


@pytest.mark.parametrize("name", ["biped_walk", "quadruped_gait"])
def test_tvlcp_jacobians_match_the_nonlinear_step_at_stance_knots(name):
    if not reference_path(name).is_file():
        pytest.skip(f"{name} not generated")
    ref = load_reference(name)
    _, model = make_model(get_motion(name))
    knots = stance_knots(ref, model)
    assert len(knots) >= 10  # the gaits stand on their feet most of the cycle
    tvs = {e: time_varying_lcp(model, ref, expansion=e) for e in ("reference", "zero_impulses")}
    for t in (knots[0], knots[len(knots) // 2]):
        J_fd = step_jacobian_fd(model, ref, t)
        scale = np.abs(J_fd).max()
        err = {}
        for e, tv in tvs.items():
            st = tv.evaluate(np.array([t]), ref.q[t][None], ref.q[t + 1][None], ref.u[t][None], options=TIGHT)
            # the LCP reproduces the reference step at the reference point either way ...
            assert np.abs(st.q_next[0] - ref.q[t + 2]).max() < 1e-7
            J = np.concatenate([st.dq_prev[0], st.dq[0], st.du[0]], axis=1)
            err[e] = float(np.abs(J - J_fd).max() / scale)
        # ... but only the expansion about the reference's impulses has the step's derivatives
        assert err["reference"] < 1e-5, err
        assert err["zero_impulses"] > 1e-3, err
