"""The Gauss-Newton iteration with its trial points and line search in the compiled kernel
(``_ipm_kernel.gn_search``, issue 19) against its Python reference (the same optimiser on the
numpy evaluation path): the same plans, statuses and iteration counts, held and periodic
references, contact offsets (eq. 38), input bounds, both linear solvers; bad input is still a
ValueError. Also the point-foot model's gaps against its full evaluation."""

import numpy as np
import pytest

from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.lcp import kernel
from cimpc_drake.planning import Reference, TrackingCost, TrackingOptimizer, TrackingOptions
from cimpc_drake.planning.tracking import PlanStatus
from cimpc_drake.planning.linearization import time_varying_lcp
from cimpc_drake.robots import get_robot

pytestmark = pytest.mark.skipif(not kernel.available(), reason="compiled LCP kernel not built")

H, h, T = 12, 0.04, 20


def _pushbot(stride, linear_solver="structured"):
    spec = get_robot("pushbot")
    model = PlantContactModel.from_spec(spec)
    ref = Reference.constant("pushbot", spec.q_nominal, T, h, model.nu, model.nc, model.friction_directions)
    q = ref.q + 0.02 * np.sin(np.arange(T + 2))[:, None] * np.arange(1, model.nq + 1)
    ref = Reference(ref.robot, ref.h, q, ref.u, ref.gamma, ref.beta, stride=stride)
    tv = time_varying_lcp(model, ref)
    if linear_solver != "structured":
        from cimpc_drake.contact.tvlcp import TimeVaryingLcp

        tv = TimeVaryingLcp(model, ref.q, h, stride=ref.stride, linear_solver=linear_solver, u_ref=ref.u,
                            gamma_ref=ref.gamma, beta_ref=ref.beta)
    return model, ref, tv


def _pair(tv, ref, cost, **kw):
    fast = TrackingOptimizer(tv, ref, cost, TrackingOptions(horizon=H, **kw))
    slow = TrackingOptimizer(tv, ref, cost, TrackingOptions(horizon=H, **kw))
    assert fast._compiled
    slow._compiled = False  # the Python iteration (the reference)
    return fast, slow


@pytest.mark.parametrize("case", ["held", "periodic", "dense", "unbounded"])
def test_compiled_iteration_matches_the_python_one(case):
    nq = 2
    stride = np.full(nq, 0.05) if case in ("periodic", "dense") else None
    model, ref, tv = _pushbot(stride, "dense" if case == "dense" else "structured")
    u_max = None if case == "unbounded" else (0.02, 0.02)
    cost = TrackingCost(q=(10.0, 1.0), v=(1.0, 0.1), u=(1.0, 1.0), terminal=3.0, u_max=u_max)
    fast, slow = _pair(tv, ref, cost)
    rng = np.random.default_rng(0)
    pf = ps = None
    statuses = set()
    for t0 in range(2 * T):  # runs past the reference's end (wrapped, or its last knot held)
        qm1 = ref.q_at(t0) + 0.05 * rng.standard_normal(nq)
        q0 = ref.q_at(t0 + 1) + 0.05 * rng.standard_normal(nq)
        offs = 0.01 * rng.standard_normal(model.nc) if t0 % 3 == 0 else None
        pf = fast.solve(t0, qm1, q0, None if pf is None else fast.shift(pf), contact_offsets=offs)
        ps = slow.solve(t0, qm1, q0, None if ps is None else slow.shift(ps), contact_offsets=offs)
        assert (pf.status, pf.iterations, pf.lcp_failures) == (ps.status, ps.iterations, ps.lcp_failures)
        for a, b in ((pf.q, ps.q), (pf.u, ps.u), (pf.gamma, ps.gamma), (pf.beta, ps.beta)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-8)
        for a, b in zip(pf._lcp_warm, ps._lcp_warm):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-8)
        assert pf.cost == pytest.approx(ps.cost, rel=1e-9, abs=1e-12)
        assert pf.violation == pytest.approx(ps.violation, rel=1e-6, abs=1e-10)
        assert set(pf.timing) == {"lcp_solve", "derivatives", "kkt", "total"}
        statuses.add(pf.status)
    assert PlanStatus.NEWTON_FAILURE not in statuses


def test_compiled_iteration_line_search_failure_and_bad_input():
    model, ref, tv = _pushbot(None)
    cost = TrackingCost(q=(10.0, 1.0), v=(1.0, 0.1), u=(1.0, 1.0))
    fast, slow = _pair(tv, ref, cost, max_halvings=0, iterations=8)
    # far from the reference: full steps are rejected now and then (no halving allowed)
    q0 = ref.q_at(1) + np.array([0.4, -0.3])
    pf, ps = fast.solve(0, q0, q0), slow.solve(0, q0, q0)
    assert (pf.status, pf.iterations) == (ps.status, ps.iterations)
    np.testing.assert_allclose(pf.q, ps.q, rtol=0, atol=1e-8)
    for bad in (np.array([np.nan, 0.0]), np.array([0.0])):
        with pytest.raises(ValueError):
            fast.solve(0, bad, q0)
    with pytest.raises(ValueError, match="contact_offsets"):
        fast.solve(0, q0, q0, contact_offsets=[np.inf])
    warm = fast.initial_guess(0, q0, q0)
    warm.q[3, 0] = np.inf  # a warm start with a non-finite knot
    with pytest.raises(ValueError):
        fast.solve(0, q0, q0, warm)


def test_compiled_iteration_newton_failure_is_a_status(monkeypatch):
    model, ref, tv = _pushbot(None)
    fast, _ = _pair(tv, ref, TrackingCost(q=(10.0, 1.0), v=(1.0, 0.1), u=(1.0, 1.0)))
    monkeypatch.setattr(fast, "_factor_solve", lambda K, rhs: np.full(rhs.shape, np.nan))
    q0 = np.asarray(ref.q_at(1))
    plan = fast.solve(0, q0, q0)
    assert plan.status == PlanStatus.NEWTON_FAILURE and np.all(np.isfinite(plan.u))


def test_point_foot_gaps_equal_the_evaluated_phi():
    from cimpc_drake.robots import go1_point_foot

    rng = np.random.default_rng(3)
    for name in ("flat", "wall", "step"):
        model = go1_point_foot.make_model(name)
        q0 = np.asarray(get_robot("go1_point_foot").q_nominal, dtype=float)
        for _ in range(4):
            q = q0 + 0.05 * rng.standard_normal(q0.shape)
            np.testing.assert_array_equal(model.gaps(q), model.evaluate(q).phi)
