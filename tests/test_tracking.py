"""The Gauss-Newton tracking optimiser (eqs. 31-37) on the pushbot."""

import numpy as np
import pytest
import scipy.sparse as sp

from cimpc_drake.contact.dynamics import nonlinear_step
from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.planning.linearization import time_varying_lcp
from cimpc_drake.planning import Reference, TrackingCost, TrackingOptimizer, TrackingOptions
from cimpc_drake.planning.tracking import PlanStatus
from cimpc_drake.robots import get_robot

H, h = 40, 0.04


@pytest.fixture(scope="module")
def pushbot():
    spec = get_robot("pushbot")
    model = PlantContactModel.from_spec(spec)
    ref = Reference.constant("pushbot", spec.q_nominal, 50, h, model.nu, model.nc, model.friction_directions)
    tv = time_varying_lcp(model, ref)  # about the reference's q, u, γ, β
    cost = TrackingCost(q=(10.0, 1.0), v=(1.0, 0.1), u=(1.0, 1.0))
    opt = TrackingOptimizer(tv, ref, cost, TrackingOptions(horizon=H, kappa=1e-4))
    return spec, model, ref, opt


def test_constraint_jacobian_matches_finite_differences(pushbot):
    """C = ∂k/∂z assembled from the implicit LCP derivatives (eq. 34) vs central differences."""
    spec, model, ref, opt = pushbot
    rng = np.random.default_rng(0)
    qm1 = np.array([0.05, 0.0])
    q0 = np.array([0.06, 0.01])
    z = 0.05 * rng.standard_normal(opt.nz)
    from cimpc_drake.lcp import LcpSolverOptions

    loose = opt.lcp_options
    opt.lcp_options = LcpSolverOptions.relaxed(1e-4, centrality_tol=1e-12, residual_tol=1e-13)
    out, k = opt._evaluate(3, qm1, q0, z, None)
    K = opt._K.copy()
    K.data = opt._kkt_values(out.dq_prev, out.dq, out.du, 0.0, 0.0)
    C = sp.csc_matrix(K)[: opt.nz, opt.nz :].toarray().T  # K stores its upper triangle
    eps = 1e-6
    fd = np.empty_like(C)
    for j in range(opt.nz):
        zp, zm = z.copy(), z.copy()
        zp[j] += eps
        zm[j] -= eps
        fd[:, j] = (opt._evaluate(3, qm1, q0, zp, None, False)[1] - opt._evaluate(3, qm1, q0, zm, None, False)[1]) / (2 * eps)
    opt.lcp_options = loose
    assert np.abs(C - fd).max() <= 1e-5 * max(1.0, np.abs(fd).max())


def test_cost_gradient_matches_finite_differences(pushbot):
    _, _, _, opt = pushbot
    rng = np.random.default_rng(1)
    z = rng.standard_normal(opt.nz)
    r = opt._targets(4, np.array([0.02, 0.0]))
    J, g = opt._cost(z, r)
    eps = 1e-2  # J is quadratic: central differences are exact up to rounding
    fd = np.array([(opt._cost(z + eps * e, r)[0] - opt._cost(z - eps * e, r)[0]) / (2 * eps) for e in np.eye(opt.nz)])
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-6)


def test_at_reference_the_plan_is_the_reference(pushbot):
    spec, _, ref, opt = pushbot
    q = np.array(spec.q_nominal)
    plan = opt.solve(0, q, q)
    assert plan.status == PlanStatus.CONVERGED
    np.testing.assert_allclose(plan.u, 0.0, atol=1e-6)
    np.testing.assert_allclose(plan.q[2:], ref.q_at(np.arange(2, H + 2)), atol=1e-6)


def test_closed_loop_recovers_from_tilt(pushbot):
    """Receding horizon on the nonlinear simulator (2 sub-steps per knot) brings the pole upright."""
    spec, model, ref, opt = pushbot
    q = np.array([0.12, 0.0])
    qp = q.copy()
    plan = None
    hs = h / 2
    for step in range(50):
        q_plan_prev = q - h * (q - qp) / hs
        plan = opt.solve(step, q_plan_prev, q, opt.shift(plan) if plan is not None else None)
        assert np.all(np.isfinite(plan.u))
        for _ in range(2):
            r = nonlinear_step(model, qp, q, plan.u[0] / h, hs)
            qp, q = q, r.q_next
    assert abs(q[0]) < 0.01 and abs(q[1]) < 0.05


def test_bad_options_and_state(pushbot):
    _, _, _, opt = pushbot
    with pytest.raises(ValueError, match="horizon"):
        TrackingOptions(horizon=0)
    with pytest.raises(ValueError, match="kappa"):
        TrackingOptions(horizon=5, kappa=-1.0)
    with pytest.raises(ValueError, match="q_prev"):
        opt.solve(0, np.array([np.nan, 0.0]), np.zeros(2))


def test_target_shift_moves_the_reference_of_the_cost(pushbot):
    """solve(target_shift=s): the plan tracks q̄ + s (issue 20's capped tracking error); a
    shift of zero is the plain solve."""
    spec, _, ref, opt = pushbot
    q = np.array(spec.q_nominal)
    plain = opt.solve(0, q, q)
    same = opt.solve(0, q, q, target_shift=np.zeros(2))
    np.testing.assert_allclose(same.u, plain.u, atol=1e-12)
    s = np.array([0.02, 0.0])  # the pole's target tilted by 0.02 rad
    r = opt._targets(0, q)
    r_shifted = r.copy()
    r_shifted[: opt.H * opt.nq] += (opt._cq * s).ravel()
    assert opt._cost(np.zeros(opt.nz), r_shifted)[0] != opt._cost(np.zeros(opt.nz), r)[0]
    shifted = opt.solve(0, q, q, target_shift=s)
    assert np.abs(shifted.u).max() > 1e-4  # it acts to move the pole towards the shifted target
    with pytest.raises(ValueError, match="target_shift"):
        opt.solve(0, q, q, target_shift=np.zeros(3))


def test_start_at_the_nearest_knot():
    """planning.startup (issue 20): a phase-shifted periodic reference is the same gait from
    knot k; the nearest knot of a state taken from the reference is that knot."""
    from cimpc_drake.planning.startup import nearest_knot, phase_shifted
    from cimpc_drake.tasks import load_reference

    ref = load_reference("hopper_in_place")
    s = phase_shifted(ref, 40)
    j = np.arange(3 * ref.T)
    np.testing.assert_allclose(s.q_at(j), ref.q_at(j + 40), atol=1e-12)
    np.testing.assert_allclose(s.u_at(j), ref.u_at(j + 40), atol=1e-12)
    assert phase_shifted(ref, 0) is ref
    q, v = ref.q_at(51), (ref.q_at(51) - ref.q_at(50)) / ref.h
    q = q + np.array([0.3, 0.0, 0.0, 0.0])  # the forward position does not count
    assert nearest_knot(ref, q, v) == 50
    with pytest.raises(ValueError, match="q and v"):
        nearest_knot(ref, q[:2], v)
    with pytest.raises(TypeError, match="k must"):
        phase_shifted(ref, 1.5)
