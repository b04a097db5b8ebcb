"""Closed-form four-leg Go1 kinematics (robots/go1_legs.py) against the MultibodyPlant, to 1e-9."""

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable

from cimpc_drake.robots import go1
from cimpc_drake.robots.go1_legs import Go1LegKinematics, foot_angular_velocities, foot_jacobians, foot_positions
from cimpc_drake.systems.legged_estimator import GO1_FEET, Go1StateEstimator, PlantLegKinematics


@pytest.fixture(scope="module")
def plant():
    return go1.make_go1_plant(1e-3)[0]


def _states(n=12, seed=7):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (rng.uniform(go1.POSITION_LOWER, go1.POSITION_UPPER), rng.uniform(-20, 20, 12),
               rng.uniform(-5, 5, 3), rng.uniform(-1, 1, 4))


def test_feet_jacobians_and_spin_match_the_plant(plant):
    ctx = plant.CreateDefaultContext()
    trunk = plant.GetBodyByName("trunk")
    feet = [plant.GetFrameByName(f) for f in GO1_FEET]
    joints = [plant.GetJointByName(j) for j in go1.JOINTS]
    qi = [j.position_start() for j in joints]
    vi = [j.velocity_start() for j in joints]
    for qj, vj, w_b, quat in _states():
        quat /= np.linalg.norm(quat)
        q = plant.GetPositions(ctx)
        q[:7] = np.concatenate([quat, [0.3, -0.2, 0.4]])
        q[qi] = qj
        plant.SetPositions(ctx, q)
        R = plant.EvalBodyPoseInWorld(ctx, trunk).rotation().matrix()
        v = np.zeros(plant.num_velocities())
        v[:3] = R @ w_b  # the plant's ω is in the world frame
        v[vi] = vj
        plant.SetVelocities(ctx, v)
        P, J, W = foot_positions(qj), foot_jacobians(qj), foot_angular_velocities(qj, vj, w_b)
        for k, f in enumerate(feet):
            np.testing.assert_allclose(P[k], plant.CalcRelativeTransform(ctx, trunk.body_frame(), f).translation(),
                                       rtol=0, atol=1e-9)
            Jp = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, f, np.zeros(3),
                                                         trunk.body_frame(), trunk.body_frame())
            np.testing.assert_allclose(J[k], Jp[:, vi[3 * k:3 * k + 3]], rtol=0, atol=1e-9)
            w_foot = plant.EvalBodySpatialVelocityInWorld(ctx, f.body()).rotational()
            np.testing.assert_allclose(W[k], R.T @ w_foot, rtol=0, atol=1e-9)


def test_the_estimator_takes_the_closed_form_and_checks_it(plant):
    est = Go1StateEstimator(plant, kinematics=Go1LegKinematics())
    assert isinstance(est.kinematics, Go1LegKinematics)
    assert isinstance(Go1StateEstimator(plant).kinematics, PlantLegKinematics)
    ref = PlantLegKinematics(plant, "trunk", GO1_FEET)
    for qj, vj, w_b, _ in _states(4, seed=3):
        np.testing.assert_allclose(est.kinematics.foot_offsets(qj), ref.foot_offsets(qj), rtol=0, atol=1e-9)
        np.testing.assert_allclose(est.kinematics.foot_spin(qj, vj, w_b), ref.foot_spin(qj, vj, w_b), rtol=0,
                                   atol=1e-9)

    class Longer(Go1LegKinematics):
        def foot_offsets(self, joints):
            return super().foot_offsets(joints) * 1.001

    with pytest.raises(ValueError, match="kinematics"):
        Go1StateEstimator(plant, kinematics=Longer())


def test_the_go1_diagram_uses_the_closed_form():
    from cimpc_drake.diagrams.go1 import build_go1

    sc = build_go1(motion="go1_stand", name="go1-stand", plant="drake")
    assert isinstance(sc.extra["estimator_system"].kinematics, Go1LegKinematics)


def test_a_different_leg_is_detected():
    class Longer(Go1LegKinematics):
        def foot_offsets(self, joints):
            return super().foot_offsets(joints) * 1.001

    assert Go1LegKinematics().matches(Go1LegKinematics())
    assert not Go1LegKinematics().matches(Longer())


def test_kinematics_without_the_methods_is_a_type_error(plant):
    from cimpc_drake.systems.legged_estimator import LeggedKalmanFilter

    with pytest.raises(TypeError, match="kinematics"):
        LeggedKalmanFilter(plant, kinematics=object())
