"""The policy's hot path (issue 19) against its reference formulations: the cost by blocks vs
½‖S z − r‖² with the sparse S, the KKT values written into the CSC template vs the block
assembly, and horizon windows as views of the extended knot batch vs fresh sub-batches."""

import numpy as np
import pytest

from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.lcp import LcpSolverOptions
from cimpc_drake.planning import Reference, TrackingCost, TrackingOptimizer, TrackingOptions
from cimpc_drake.planning.linearization import time_varying_lcp
from cimpc_drake.robots import get_robot

H, h, T = 12, 0.04, 20


@pytest.fixture(scope="module", params=[False, True], ids=["held", "periodic"])
def setup(request):
    spec = get_robot("pushbot")
    model = PlantContactModel.from_spec(spec)
    ref = Reference.constant("pushbot", spec.q_nominal, T, h, model.nu, model.nc, model.friction_directions)
    # held past its end (no stride), or periodic with a non-zero stride (the shifted path)
    stride = np.full(model.nq, 0.05) if request.param else None
    # configurations varying by knot, so that every knot's LCP data differs
    q = ref.q + 0.02 * np.sin(np.arange(T + 2))[:, None] * np.arange(1, model.nq + 1)
    ref = Reference(ref.robot, ref.h, q, ref.u, ref.gamma, ref.beta, stride=stride)
    tv = time_varying_lcp(model, ref)
    cost = TrackingCost(q=(10.0, 1.0), v=(1.0, 0.1), u=(1.0, 1.0), terminal=3.0, u_max=(0.02, 0.02))
    return model, ref, tv, TrackingOptimizer(tv, ref, cost, TrackingOptions(horizon=H))


def test_cost_by_blocks_matches_the_sparse_form(setup):
    _, _, _, opt = setup
    rng = np.random.default_rng(0)
    for t0 in (0, 5, T + 3):
        z = 0.05 * rng.standard_normal(opt.nz)
        r = opt._targets(t0, rng.standard_normal(opt.nq))
        J, g = opt._cost(z, r)
        e = opt.S @ z - r
        u = z.reshape(H, -1)[:, : opt.nu]
        over = np.maximum(np.abs(u) - opt.u_max, 0.0)
        assert np.any(over > 0)  # the bound's penalty is exercised
        J_ref = 0.5 * e @ e + 0.5 * opt.u_limit_weight * np.sum(over**2)
        g_ref = opt.St @ e
        g_ref.reshape(H, -1)[:, : opt.nu] += opt.u_limit_weight * over * np.sign(u)
        assert J == pytest.approx(J_ref, rel=1e-13)
        np.testing.assert_allclose(g, g_ref, rtol=1e-12, atol=1e-12 * np.abs(g_ref).max())


def test_kkt_values_match_the_block_assembly(setup):
    _, _, _, opt = setup
    rng = np.random.default_rng(1)
    nq, nu = opt.nq, opt.nu
    A1, A2, Bu = (rng.standard_normal((H, nq, nq)), rng.standard_normal((H, nq, nq)),
                  rng.standard_normal((H, nq, nu)))
    for extra in (None, rng.random(opt.nz)):
        np.testing.assert_array_equal(opt._kkt_values(A1, A2, Bu, 1e-3, 1e-9, extra),
                                      opt._kkt_values_reference(A1, A2, Bu, 1e-3, 1e-9, extra))


def test_window_views_match_fresh_sub_batches(setup):
    """Consecutive windows (also running past the reference's end) and an arbitrary knot set
    give the same solutions as the batch taken knot by knot."""
    model, ref, tv, _ = setup
    rng = np.random.default_rng(2)
    opts = LcpSolverOptions.relaxed(2e-4)
    for knots in (np.arange(3, 3 + H), np.arange(T - 4, T - 4 + H), np.array([7, 2, 2, 15])):
        n = len(knots)
        qp = ref.q_at(knots + 1) + 1e-3 * rng.standard_normal((n, model.nq))
        q = ref.q_at(knots + 2) + 1e-3 * rng.standard_normal((n, model.nq))
        u = ref.u_at(knots) + 1e-3 * rng.standard_normal((n, model.nu))
        step = tv.evaluate(knots, qp, q, u, options=opts)
        for i, k in enumerate(knots):  # one knot at a time: a fresh single-knot sub-batch
            one = tv.evaluate(np.array([k]), qp[i : i + 1], q[i : i + 1], u[i : i + 1], options=opts)
            np.testing.assert_allclose(step.q_next[i], one.q_next[0], rtol=0, atol=1e-12)
            np.testing.assert_allclose(step.dq[i], one.dq[0], rtol=0, atol=1e-10)
