"""The full Go1 state <-> point-foot state map against the plant's own kinematics, and its LeafSystem."""

from __future__ import annotations

import numpy as np
import pytest

from cimpc_drake.contact.point_foot import euler_rotation
from cimpc_drake.robots import go1, go1_point_foot
from cimpc_drake.robots.go1_kinematics import full_configuration
from cimpc_drake.robots.go1_state import (euler_angles, euler_rate_matrix, full_state, point_foot_state,
                                          quaternion_rotation, rotation_quaternion)


@pytest.fixture(scope="module")
def plant():
    return go1.make_go1_plant()[0]


def _random_state(rng):
    from cimpc_drake.robots.go1_state import rotation_quaternion

    th = rng.uniform([-3.0, -1.2, -1.2], [3.0, 1.2, 1.2])
    q = np.zeros(19)
    q[:4] = rotation_quaternion(euler_rotation(th))
    q[4:7] = rng.normal(size=3)
    j = np.empty(12)
    j[0::3] = rng.uniform(-0.6, 0.6, 4)
    j[1::3] = rng.uniform(-0.3, 1.5, 4)
    j[2::3] = rng.uniform(-2.4, -0.9, 4)
    q[7:] = j
    return q, rng.normal(size=18)


def test_map_matches_the_plant_kinematics(plant):
    c = np.array(go1_point_foot.go1_params().com_offset)
    ctx = plant.CreateDefaultContext()
    world = plant.world_frame()
    trunk = plant.GetBodyByName("trunk")
    rng = np.random.default_rng(3)
    for _ in range(6):
        q, v = _random_state(rng)
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        x = point_foot_state(np.concatenate([q, v]))
        X = trunk.EvalPoseInWorld(ctx)
        np.testing.assert_allclose(x[:3], X.multiply(c), atol=1e-9)
        np.testing.assert_allclose(euler_rotation(x[3:6]), X.rotation().matrix(), atol=1e-9)
        V = trunk.EvalSpatialVelocityInWorld(ctx)
        np.testing.assert_allclose(x[18:21], V.Shift(X.rotation().multiply(c)).translational(), atol=1e-9)
        np.testing.assert_allclose(euler_rate_matrix(x[3:6]) @ x[21:24], V.rotational(), atol=1e-9)
        for k, leg in enumerate(go1.LEGS):
            foot = plant.GetBodyByName(f"{leg}_foot")
            np.testing.assert_allclose(x[6 + 3 * k:9 + 3 * k], foot.EvalPoseInWorld(ctx).translation(), atol=1e-9)
            np.testing.assert_allclose(x[24 + 3 * k:27 + 3 * k],
                                       foot.EvalSpatialVelocityInWorld(ctx).translational(), atol=1e-9)
        # Euler rates are the time derivative of the angles: finite difference along v
        dt = 1e-6
        qn = plant.GetPositions(ctx).copy()
        qdot = plant.MapVelocityToQDot(ctx, v)
        xp = point_foot_state(np.concatenate([qn + dt * qdot, v]))
        xm = point_foot_state(np.concatenate([qn - dt * qdot, v]))
        np.testing.assert_allclose((xp[:18] - xm[:18]) / (2 * dt), x[18:], atol=2e-5)


def test_round_trip_and_full_configuration():
    rng = np.random.default_rng(4)
    for _ in range(6):
        q, v = _random_state(rng)
        x = np.concatenate([q, v])
        xf, ok = full_state(point_foot_state(x))
        assert ok
        if np.dot(xf[:4], q[:4]) < 0:
            xf[:4] *= -1
        np.testing.assert_allclose(xf, x, atol=1e-9)
        qf, _ = full_configuration(point_foot_state(x)[:18])
        np.testing.assert_allclose(qf[4:], q[4:], atol=1e-9)
    x_pf = np.concatenate([go1_point_foot.stand_configuration(), rng.normal(scale=0.1, size=18)])
    xf, ok = full_state(x_pf)
    assert ok
    np.testing.assert_allclose(point_foot_state(xf), x_pf, atol=1e-9)


def test_rotation_helpers():
    rng = np.random.default_rng(5)
    for _ in range(20):
        th = rng.uniform([-3.1, -1.5, -3.1], [3.1, 1.5, 3.1])
        R = euler_rotation(th)
        np.testing.assert_allclose(euler_angles(R), th, atol=1e-9)
        np.testing.assert_allclose(quaternion_rotation(rotation_quaternion(R)), R, atol=1e-12)


def test_bad_and_nonfinite_input():
    with pytest.raises(ValueError, match="x_full"):
        point_foot_state(np.zeros(36))
    with pytest.raises(ValueError, match="x_pf"):
        full_state(np.zeros(37))
    with pytest.raises(ValueError, match="com_offset"):
        point_foot_state(np.zeros(37), com_offset=(0.0, 1.0))
    x = np.concatenate([go1.stand_configuration(), np.zeros(18)])
    x[20] = np.nan
    assert np.all(np.isnan(point_foot_state(x)))


def test_state_map_system():
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from cimpc_drake.diagrams.go1 import AddGo1StateMap

    x = np.concatenate([go1.stand_configuration(), np.linspace(-1, 1, 18)])
    b = DiagramBuilder()
    src = b.AddSystem(ConstantVectorSource(x))
    m = AddGo1StateMap(b)
    b.Connect(src.get_output_port(), m.GetInputPort("plant_state"))
    b.ExportOutput(m.GetOutputPort("point_foot_state"), "x_pf")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    np.testing.assert_allclose(d.GetOutputPort("x_pf").Eval(ctx), point_foot_state(x), atol=0)
    with pytest.raises(ValueError, match="name"):
        AddGo1StateMap(DiagramBuilder(), name="")
    from cimpc_drake.systems.state_map import StateMap

    with pytest.raises(ValueError, match="output_size"):
        StateMap(lambda x: x, 3, 0)
    with pytest.raises(TypeError, match="fn"):
        StateMap(None, 3, 3)
    with pytest.raises(ValueError, match="com_offset"):
        AddGo1StateMap(DiagramBuilder(), com_offset=[np.nan, 0, 0])
