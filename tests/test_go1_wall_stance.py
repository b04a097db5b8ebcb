"""Stance per contact surface in the Go1 force controller (issue 14): the ForcePlan's surface
normals from the planner's wall contacts, the friction cone about each foot's own normal, and the
wall feet's friction margin and contact-frame PD. Unit checks on the controller's maths at a pose of
the go1_wall_stand reference (both front feet on the wall); the closed loop is in test_go1_terrain."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pydrake")

from pydrake.multibody.tree import JacobianWrtVariable  # noqa: E402

from cimpc_drake.robots import go1  # noqa: E402
from cimpc_drake.robots.go1_point_foot import go1_params, make_model, make_terrain  # noqa: E402
from cimpc_drake.robots.go1_state import full_state  # noqa: E402
from cimpc_drake.systems.force_plan import ForcePlan, force_plan_from_reference  # noqa: E402
from cimpc_drake.systems.go1_force_controller import (  # noqa: E402
    Go1ForceController,
    Go1ForceControllerConfig,
    LegData,
    _Active,
)
from cimpc_drake.tasks import go1 as task  # noqa: E402
from cimpc_drake.tasks.registry import load_reference  # noqa: E402
from cimpc_drake.diagrams.go1 import go1_leg_data  # noqa: E402

WALL_N = np.array([-1.0, 0.0, 0.0])  # the wall faces -x


@pytest.fixture(scope="module")
def legs() -> LegData:
    return go1_leg_data()


@pytest.fixture(scope="module")
def wall_model():
    return make_model(make_terrain("wall", wall_x=task.WALL_X))


@pytest.fixture(scope="module")
def wall_ref():
    return load_reference("go1_wall_stand")


@pytest.fixture(scope="module")
def plant():
    return go1.make_go1_plant(1e-3)[0]


def _hold_plan(wall_ref, wall_model, t=2.1):
    return force_plan_from_reference(wall_ref, wall_model, t, 3)


def test_force_plan_normals_name_each_stance_foot_surface(wall_ref, wall_model):
    """In the wall stand's hold the front feet are in stance on the wall (normal -x), the hind feet on
    the ground (+z); on flat ground the plan carries no normals (all +z); bad normals name the field."""
    plan = _hold_plan(wall_ref, wall_model)
    assert plan.stance.all()
    assert plan.normals.shape == (3, 4, 3)
    assert np.allclose(plan.normals[:, :2], WALL_N) and np.allclose(plan.normals[:, 2:], [0.0, 0.0, 1.0])
    early = force_plan_from_reference(wall_ref, wall_model, 0.1, 3)  # rearing on four feet: all on the ground
    assert np.allclose(early.normals, [0.0, 0.0, 1.0])
    stand = force_plan_from_reference(load_reference("go1_stand"), make_model(), 0.0, 2)
    assert stand.normals is None
    with pytest.raises(ValueError, match="normals"):
        ForcePlan(0.0, 0.05, plan.q, plan.forces, plan.stance, np.zeros((3, 4, 2)))
    with pytest.raises(ValueError, match="normals"):
        ForcePlan(0.0, 0.05, plan.q, plan.forces, plan.stance, np.full((3, 4, 3), 0.5))


def _state(plan, t):
    q, v, _, _ = plan.sample(t)
    return full_state(np.concatenate([q, v]), go1_params().com_offset)[0]


def _feedforward(plant, legs, x, lam):
    """τ = −Σ J_iᵀ λ_i − g (leg joints in LegData order): the paper's J_legᵀ f."""
    ctx = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(ctx, x)
    vj = [plant.GetJointByName(n).velocity_start() for n in legs.leg_joints]
    tau = -plant.CalcGravityGeneralizedForces(ctx)[vj]
    W = plant.world_frame()
    for i, f in enumerate(legs.foot_frames):
        J = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, plant.GetFrameByName(f),
                                                    np.zeros(3), W, W)
        tau -= J[:, vj].T @ lam[i]
    return tau


def test_wall_feet_get_their_wall_force_as_joint_torques(plant, legs, wall_ref, wall_model):
    """With the feedback gains at zero the stance torques are τ = −J_iᵀ λ_i − g with λ_i the plan's
    surface force for every foot, the front feet's wall forces (normal −x, friction up) included;
    without the normals (every force taken as a ground force) the cone about +z cuts the wall
    feet's normal force down to μ times their vertical force, and the torques differ."""
    zero = [0.0, 0.0, 0.0]
    cfg = Go1ForceControllerConfig(body_kp=zero, body_kd=zero, attitude_kp=zero, attitude_kd=zero, wall_kp=zero,
                                   wall_kd=zero, wall_friction=10.0, friction=10.0)
    fc = Go1ForceController(plant, legs, cfg)
    plan = _hold_plan(wall_ref, wall_model)
    t = plan.time + 0.02
    x = _state(plan, t)
    tau, lam_out, n_stance = fc._normal(x, _Active(plan, fc._trunk_frame_feet(plan)), t)
    lam = plan.sample(t)[2].reshape(4, 3) + np.array([0.0, 0.0, legs.foot_mass * 9.81])
    assert n_stance == 4
    assert lam[0] @ WALL_N > 10.0 and lam[1] @ WALL_N > 10.0  # the plan presses both front feet on the wall
    assert np.allclose(lam_out.reshape(4, 3), lam, atol=1e-9)
    assert np.allclose(tau, _feedforward(plant, legs, x, lam), atol=1e-9)
    ground = ForcePlan(plan.time, plan.h, plan.q, plan.forces, plan.stance)  # no normals: all "ground"
    cfg_g = Go1ForceControllerConfig(body_kp=zero, body_kd=zero, attitude_kp=zero, attitude_kd=zero)
    fc_g = Go1ForceController(plant, legs, cfg_g)
    _, lam_g, _ = fc_g._normal(x, _Active(ground, fc_g._trunk_frame_feet(ground)), t)
    lam_g = lam_g.reshape(4, 3)
    assert np.all(np.abs(lam_g[:2, 0]) <= 0.6 * lam_g[:2, 2] + 1e-9)  # the wall force clipped to μ λ_z
    assert abs(lam_g[0, 0]) < 0.8 * abs(lam[0, 0])


def test_friction_cone_about_each_normal(plant, legs):
    """The cone about +z is the ground cone; about −x a wall force keeps its normal part and its
    tangential part is scaled to μ times it; a pulling force becomes zero."""
    fc = Go1ForceController(plant, legs, Go1ForceControllerConfig(friction=0.5))
    rng = np.random.default_rng(0)
    lam = rng.normal(0.0, 10.0, (4, 3))
    ez = np.tile([0.0, 0.0, 1.0], (4, 1))
    assert np.allclose(fc._cone_about(lam, ez), fc._cone(lam))
    n = np.tile(WALL_N, (4, 1))
    wall = np.array([[-20.0, 1.0, 4.0], [-20.0, 0.0, 30.0], [5.0, 1.0, 2.0], [-10.0, 3.0, -4.0]])
    out = fc._cone_about(wall, n)
    assert np.allclose(out[0], wall[0])  # inside: unchanged
    assert np.allclose(out[1], [-20.0, 0.0, 10.0])  # 30 N up on 20 N normal, μ 0.5: 10 N
    assert np.allclose(out[2], 0.0)  # pulling away from the wall
    assert np.allclose(out[3], [-10.0, 3.0, -4.0])  # |λ_t| = 5 = μ λ_n: on the edge


def test_wall_foot_friction_margin_and_contact_frame_pd(plant, legs):
    """A wall foot's force is pressed into the wall until |λ_t| ≤ μ_wall λ_n (its tangential part
    kept); the PD pushes a foot that slid down the wall back up (+z), and at the planned point
    presses it into the wall by kp_n × preload; ground feet are left alone."""
    cfg = Go1ForceControllerConfig(wall_friction=0.4, wall_kp=[300.0, 500.0, 700.0], wall_kd=[0.0, 0.0, 0.0],
                                   wall_preload=0.01)
    fc = Go1ForceController(plant, legs, cfg)
    normals = np.array([WALL_N, WALL_N, [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    wall = np.array([True, True, False, False])
    lam = np.array([[-15.4, 0.0, 9.3], [-30.0, 0.0, 9.0], [15.0, 0.0, 55.0], [15.0, 0.0, 55.0]])
    p_des = np.array([[0.43, 0.13, 0.32], [0.43, -0.13, 0.32], [-0.19, 0.13, 0.02], [-0.19, -0.13, 0.02]])
    feet = p_des.copy()
    feet[0, 2] -= 0.02  # FL slid 2 cm down the wall
    feet[0, 1] += 0.01  # and 1 cm sideways (+y)
    out, F = fc._wall_forces(lam, normals, wall, p_des, np.zeros((4, 3)), feet, np.zeros((4, 3)))
    assert np.allclose(out[0], [-9.3 / 0.4, 0.0, 9.3])  # pressed harder, the friction part kept
    assert np.allclose(out[1:], lam[1:])  # inside the margin / ground feet: unchanged
    assert np.allclose(F[2:], 0.0)
    assert np.allclose(F[1], [700.0 * 0.01, 0.0, 0.0])  # at the planned point: the preload into the wall
    # FL: up the wall 500 N/m × 2 cm, back along the wall (t_a = +y) −300 N/m × 1 cm, preload into the wall
    assert np.allclose(F[0], [7.0, -3.0, 10.0])


def test_wall_config_fields_name_the_field():
    with pytest.raises(ValueError, match="wall_friction"):
        Go1ForceControllerConfig(wall_friction=0.0)
    with pytest.raises(ValueError, match="wall_kp"):
        Go1ForceControllerConfig(wall_kp=[1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match="wall_preload"):
        Go1ForceControllerConfig(wall_preload=-0.01)
    with pytest.raises(ValueError, match="wall_normal_z"):
        Go1ForceControllerConfig(wall_normal_z=2.0)
    with pytest.raises(TypeError, match="wall_balance"):
        Go1ForceControllerConfig(wall_balance=1)
    cfg = Go1ForceControllerConfig.from_yaml("wall_friction: 0.3\nwall_balance: false\n")
    assert cfg.wall_friction == 0.3 and not cfg.wall_balance
