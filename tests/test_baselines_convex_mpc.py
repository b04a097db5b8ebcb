"""Convex MPC for the Go1 point-foot model (issue 17; Di Carlo et al. 2018)."""

import numpy as np
import pytest

from cimpc_drake.baselines.convex_mpc import (ConvexMpcConfig, ConvexMpcController, condensed_dynamics,
                                              contact_schedule, free_response, friction_rows, sparse_dynamics)


def test_sparse_and_condensed_dynamics_agree():
    rng = np.random.default_rng(0)
    n, dt = 5, 0.03
    B, c, s0 = rng.normal(size=(n, 12, 12)), rng.normal(size=(n, 12)), rng.normal(size=12)
    u = rng.normal(size=(n, 12))
    A = np.eye(12)
    A[0:3, 6:9] = A[3:6, 9:12] = dt * np.eye(3)
    s, traj = s0, []
    for k in range(n):  # the recursion itself
        s = A @ s + B[k] @ u[k] + c[k]
        traj.append(s)
    traj = np.concatenate(traj)
    Gam, cc = condensed_dynamics(B, c, dt)
    assert np.allclose(free_response(s0, n, dt) + cc + Gam @ u.reshape(-1), traj, atol=1e-12)
    Aeq, beq = sparse_dynamics(B, c, s0, dt)
    assert np.allclose(Aeq @ np.concatenate([traj, u.reshape(-1)]), beq, atol=1e-12)


def test_friction_rows_and_schedule():
    G = friction_rows(np.array([[True, False, True, True]]), 0.5)
    assert G.shape == (12, 12)
    inside = np.array([0.2, -0.2, 1.0, 0, 0, 0, 0.5, 0.0, 1.0, -0.49, 0.49, 1.0])
    assert np.all(G @ inside <= 1e-12)
    inside[0] = 0.6
    assert np.any(G @ inside > 0)
    from cimpc_drake.tasks import load_reference

    sched = contact_schedule(load_reference("go1_trot"))
    assert sched.shape == (16, 4) and sched.any(axis=1).all()  # never all feet in the air
    assert not sched.all(axis=0).any()  # every foot swings once per cycle


def test_config_checks_name_the_field():
    with pytest.raises(ValueError, match="period"):
        ConvexMpcConfig(period=0.1)  # 10 Hz: below the 30-100 Hz of the method
    with pytest.raises(ValueError, match="servo_period"):
        ConvexMpcConfig(period=0.025, servo_period=0.01)
    with pytest.raises(ValueError, match="solver"):
        ConvexMpcConfig(solver="gurobi")
    with pytest.raises(ValueError, match="q_weights"):
        ConvexMpcConfig(q_weights=[1.0])
    with pytest.raises(ValueError, match="plant"):
        from cimpc_drake.diagrams.baselines import build_go1_point_foot_convex_mpc

        build_go1_point_foot_convex_mpc(plant="drake")
    with pytest.raises(TypeError, match="ConvexMpcConfig"):
        from cimpc_drake.robots import go1_point_foot
        from cimpc_drake.tasks import load_reference

        ConvexMpcController(load_reference("go1_trot"), go1_point_foot.go1_params().params, config=object())


def test_convex_mpc_trots_10_s_on_the_point_foot_go1():
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import build_go1_point_foot_convex_mpc

    sc = build_go1_point_foot_convex_mpc()
    res = run_scenario(sc, 10.0)
    assert res.success, res.failure_reason
    d = res.diagnostics
    assert len(d) >= 399 and np.all(d[:, 2] == 0)  # a QP solved at every 25 ms update (40 Hz)
    f = res.forces  # normal forces FL, FR, RL, RR
    on = f > 1.0
    lifts = np.sum(on[:-1] & ~on[1:], axis=0)
    assert np.all(lifts >= 11)  # every foot lifts off in every 0.8 s cycle
    assert np.all(on[1:].sum(axis=1) >= 2)  # a diagonal pair always carries the body (sample 0: before a step)
    ref = sc.reference
    qr = ref.q_at(np.round(res.t / ref.h).astype(np.int64) + 1)
    assert np.abs(res.x[:, 2] - qr[:, 2]).max() < 0.03  # body height tracked
    assert np.abs(res.x[:, 3:6] - qr[:, 3:6]).max() < 0.05  # attitude tracked
    assert np.hypot(*(res.x[:, :2] - qr[:, :2]).T).max() < 0.05  # trotting in place
    feet_z = res.x[:, 8:18:3]
    assert feet_z.max() > 0.1  # the swing clearance of the reference
