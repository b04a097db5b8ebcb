"""Convex MPC on the full Drake Go1 through the low-level force controller (issue 17)."""

import numpy as np
import pytest

from cimpc_drake.baselines.convex_mpc import ConvexMpcConfig, ConvexMpcQp, euler_rate_matrix
from cimpc_drake.contact.point_foot import euler_rotation


def test_euler_rate_matrix_is_the_angular_velocity_of_the_euler_angles():
    rng = np.random.default_rng(1)
    th, thd = rng.uniform(-0.4, 0.4, 3), rng.normal(size=3)
    eps = 1e-6
    Rdot = (euler_rotation(th + eps * thd) - euler_rotation(th - eps * thd)) / (2 * eps)
    W = Rdot @ euler_rotation(th).T  # [ω_W]×
    assert np.allclose([W[2, 1], W[0, 2], W[1, 0]], euler_rate_matrix(th) @ thd, atol=1e-8)
    with pytest.raises(ValueError, match="angular_model"):
        ConvexMpcConfig(angular_model="euler")


def test_plan_carries_the_fixed_schedule_into_the_force_plan():
    from cimpc_drake.baselines.convex_mpc_plan import plan_from_solution
    from cimpc_drake.robots import get_robot
    from cimpc_drake.robots.go1_point_foot import go1_params
    from cimpc_drake.systems.force_plan import force_plan_from_plan
    from cimpc_drake.tasks import load_reference

    ref = load_reference("go1_trot")
    model = get_robot("go1_point_foot").contact_model()
    qp = ConvexMpcQp(ref, go1_params().params, ConvexMpcConfig(angular_model="rigid_body"))
    q, v = ref.q[1], (ref.q[1] - ref.q[0]) / ref.h
    t = 0.05  # knot 1: FL and RR in swing
    sol = qp.solve(q, v, t, np.zeros(12))
    assert sol.ok
    plan = plan_from_solution(sol, q, v, t, ref.h, 2, qp.m_f, model)
    assert plan.q.shape == (10, 18) and plan.u.shape == (8, 12) and plan.start_time == t
    fp = force_plan_from_plan(plan, plan.start_time, ref.h, model)
    assert fp.finite
    assert np.array_equal(fp.stance[0], qp.stance_at(t))  # FR, RL carry the body
    f = fp.forces.reshape(-1, 4, 3)
    fz = f[fp.stance][:, 2]
    assert np.all((fz >= 2.0 - 1e-6) & (fz <= 150.0 + 1e-6))  # the normal force bounds
    assert np.abs(f[~fp.stance]).max() < 10.0  # swing legs: only their foot mass times its acceleration
    qr, _, _ = qp.ref_at(t + ref.h * np.arange(9))
    assert np.abs(fp.q[:, 2] - qr[:, 2]).max() < 0.03  # the predicted body height follows the reference
    assert np.all(np.abs(f[0, fp.stance[0], :2]) <= 0.45 * f[0, fp.stance[0], 2:] + 1e-6)  # friction pyramid
    assert np.all(fp.q[1:4, 8:18:3][:, [0, 3]] > 0.04)  # FL and RR lifted along their swing (to knot 4)


def test_convex_mpc_trots_on_the_full_go1_with_the_estimator():
    """3 s of go1-trot --controller convex-mpc (estimator on): a 3 N·s lateral push at 2 s."""
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import baseline_builder
    from cimpc_drake.systems.go1_force_controller import status_entry

    sc = baseline_builder("go1-trot", "convex-mpc")()
    assert sc.extra["estimator"] == "on"
    res = run_scenario(sc, 3.0)
    assert res.success, res.failure_reason
    d = res.diagnostics
    assert len(d) >= 119 and np.all(d[:, 2] == 0)  # a QP solved every 25 ms
    q = res.x[:, :18]
    ref = sc.reference
    qr = ref.q_at(np.round(res.t / ref.h).astype(np.int64) + 1)
    assert np.abs(q[:, 2] - qr[:, 2]).max() < 0.05  # body height
    assert np.abs(q[:, 4:6] - qr[:, 4:6]).max() < 0.15  # pitch and roll
    lift = q[:, 8:18:3].max(axis=0) - q[:, 8:18:3].min(axis=0)
    assert np.all(lift > 0.05)  # every foot swings
    status = sc.extra["handles"].force_status_log.FindLog(sc.extra["running_context"]).data().T
    assert np.all(status_entry(status, "mode")[1:] == 0)  # the force controller never fell back to safe mode


def test_go1_convex_mpc_scenarios_on_the_lcp_plant_and_their_errors():
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import baseline_builder

    build = baseline_builder("go1-trot", "convex-mpc")
    with pytest.raises(ValueError, match="estimator"):
        build(plant="lcp", estimator="on")
    with pytest.raises(TypeError, match="ConvexMpcConfig"):
        build(config=object())
    with pytest.raises(ValueError, match="schedule"):
        baseline_builder("go1-step", "convex-mpc")(schedule="go1_wall_stand")
    sc = build(plant="lcp")  # the point-foot model under the point-foot convex MPC
    res = run_scenario(sc, 1.0)
    assert res.success, res.failure_reason
    assert sc.controller.config.angular_model == "point_foot"


def test_a_finite_reference_holds_its_last_knot():
    from cimpc_drake.robots.go1_point_foot import go1_params
    from cimpc_drake.tasks import load_reference

    ref = load_reference("go1_step")  # 3 s, not periodic: FR swings at knots 12-18 only
    qp = ConvexMpcQp(ref, go1_params().params, ConvexMpcConfig())
    t = ref.h * np.array([ref.T - 1, ref.T, ref.T + 14, 10 * ref.T])
    assert np.all(qp.stance_at(t) == qp.schedule[-1])
    _, _, f = qp.ref_at(t)
    assert np.allclose(f, ref.u[-1] / ref.h)
