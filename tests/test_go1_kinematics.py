"""Go1 leg kinematics: analytic FK/IK against the full plant, and the plan feasibility check."""

from __future__ import annotations

import numpy as np
import pytest

from cimpc_drake.robots import go1, go1_point_foot
from cimpc_drake.robots.go1_kinematics import full_configuration, leg_feasibility, leg_fk, leg_ik, leg_jacobian


@pytest.fixture(scope="module")
def plant():
    return go1.make_go1_plant()[0]


def _angles(rng):
    a = rng.uniform(go1.POSITION_LOWER, go1.POSITION_UPPER)
    a[0::3] = rng.uniform(-0.6, 0.6, 4)
    a[1::3] = rng.uniform(-0.3, 1.5, 4)
    a[2::3] = rng.uniform(-2.4, -0.888, 4)  # with these thighs, feet below the hips (the IK's branch)
    return a


def test_fk_and_jacobian_match_the_plant(plant):
    from pydrake.multibody.tree import JacobianWrtVariable

    rng = np.random.default_rng(1)
    ctx = plant.CreateDefaultContext()
    trunk = plant.GetFrameByName("trunk")
    for _ in range(5):
        joints = _angles(rng)
        q = go1.stand_configuration()
        q[7:] = joints
        plant.SetPositions(ctx, q)
        for k, leg in enumerate(go1.LEGS):
            foot = plant.GetFrameByName(f"{leg}_foot")
            p = plant.CalcRelativeTransform(ctx, trunk, foot).translation()
            np.testing.assert_allclose(leg_fk(leg, joints[3 * k:3 * k + 3]), p, atol=1e-12)
            J = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, foot, np.zeros(3), trunk, trunk)
            cols = [plant.GetJointByName(f"{leg}_{j}_joint").velocity_start() for j in ("hip", "thigh", "calf")]
            np.testing.assert_allclose(leg_jacobian(leg, joints[3 * k:3 * k + 3]), J[:, cols], atol=1e-12)
            ang, ok = leg_ik(leg, p)
            assert ok and ang[2] < 0
            np.testing.assert_allclose(ang, joints[3 * k:3 * k + 3], atol=1e-9)


def test_ik_unreachable_and_bad_input():
    ang, ok = leg_ik("FL", go1.HIP_OFFSET["FL"] + np.array([0.0, 0.08, -0.5]))  # beyond 0.426 m
    assert not ok and np.all(np.isfinite(ang))
    with pytest.raises(ValueError, match="leg"):
        leg_ik("XX", np.zeros(3))
    with pytest.raises(ValueError, match="p_trunk"):
        leg_ik("FL", [0.0, np.nan, 0.0])


def test_full_configuration_puts_the_plant_feet_on_the_plan(plant):
    q_pf = go1_point_foot.stand_configuration()
    q_pf[3:6] = (0.1, -0.15, 0.05)
    q_pf[6:9] += (0.03, 0.0, 0.05)
    q, ok = full_configuration(q_pf)
    assert ok
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    for k, leg in enumerate(go1.LEGS):
        p = plant.GetFrameByName(f"{leg}_foot").CalcPoseInWorld(ctx).translation()
        np.testing.assert_allclose(p, q_pf[6 + 3 * k:9 + 3 * k], atol=1e-9)
    assert np.all(q[7:] >= go1.POSITION_LOWER) and np.all(q[7:] <= go1.POSITION_UPPER)


def test_feasibility_check():
    h = 0.05
    q = np.tile(go1_point_foot.stand_configuration(), (4, 1))
    w = go1_point_foot.go1_params().params.body_mass * 9.81 / 4
    u = np.tile([0.0, 0.0, w * h], (2, 4))
    out = leg_feasibility(q, u, h)
    assert out["feasible"] and out["reachable"] and out["within_limits"]
    assert 0.05 < out["max_effort_ratio"] < 0.5  # about 30 N per leg at the stand
    far = q.copy()
    far[2, 8] = -0.3  # a foot 0.3 m below the ground: out of reach
    assert not leg_feasibility(far, u, h)["feasible"]
    heavy = u * 20  # 20 times the weight: beyond the knee's 35.55 N·m
    bad = leg_feasibility(q, heavy, h)
    assert bad["max_effort_ratio"] > 1.0 and not bad["feasible"]
    with pytest.raises(ValueError, match="q must be"):
        leg_feasibility(q[:, :10], u, h)
