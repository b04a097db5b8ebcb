"""Robot model files, robot specs and the registry, plant building, a passive drop."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from cimpc_drake.contact.plant import (
    add_robot_plant,
    contact_gaps,
    contact_positions,
    make_plant,
    plant_position_names,
)
from cimpc_drake.contact.points import BodyTorqueInput, ContactPoint
from cimpc_drake.contact import terrain as T
from cimpc_drake.resources import model_path
from cimpc_drake.robots import ROBOTS, RobotSpec, get_robot, robot_names

# name: (total mass, nq, nv, number of actuators in the model, number of spec inputs, contacts)
EXPECTED = {
    "pushbot": (1.01, 2, 2, 2, 2, 2),
    "hopper": (3.3, 4, 4, 1, 2, 1),
    "hopper3d": (3.3, 7, 7, 1, 3, 1),
    "quadruped": (12.213, 11, 11, 8, 8, 4),
    "biped": (14.2248, 9, 9, 6, 6, 4),
}
REFERENCES = Path(__file__).resolve().parents[1].parent / "shared" / "references"


def test_registry_lists_all_robots():
    assert set(robot_names()) == set(EXPECTED) | {"go1", "go1_point_foot"}  # Go1: tests/test_go1_*.py
    for name in robot_names():
        assert get_robot(name) is ROBOTS[name]
        assert get_robot(name).name == name


def test_unknown_robot_raises_naming_name():
    with pytest.raises(ValueError, match="name") as err:
        get_robot("hexapod")
    assert "hexapod" in str(err.value) and "hopper" in str(err.value)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_model_file_parses_with_expected_mass_and_sizes(name):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    spec = get_robot(name)
    mass, nq, nv, na, nu, nc = EXPECTED[name]
    plant = MultibodyPlant(0.0)
    (instance,) = Parser(plant).AddModels(str(model_path(spec.model_file)))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    assert plant.CalcTotalMass(context) == pytest.approx(mass, abs=1e-9)
    assert (plant.num_positions(), plant.num_velocities(), plant.num_actuators()) == (nq, nv, na)
    assert (spec.nq, spec.nu, spec.nc) == (nq, nu, nc)
    assert plant_position_names(plant, instance) == spec.position_names
    # qdot = v (no quaternions; the floating bases are joint chains)
    q = np.linspace(0.1, 0.7, nq)
    plant.SetPositions(context, q)
    np.testing.assert_allclose(plant.MapVelocityToQDot(context, q[::-1]), q[::-1])
    # only actuated joints carry actuators, and the spec lists exactly those
    actuated = {plant.get_joint_actuator(a).joint().name() for a in plant.GetJointActuatorIndices(instance)}
    assert actuated == {u for u in spec.inputs if isinstance(u, str)}
    # collision geometry only on the contact spheres, named after the contacts
    from pydrake.geometry import SceneGraph

    plant2 = MultibodyPlant(0.0)
    sg = SceneGraph()
    plant2.RegisterAsSourceForSceneGraph(sg)
    (inst2,) = Parser(plant2).AddModels(str(model_path(spec.model_file)))
    plant2.Finalize()
    inspector = sg.model_inspector()
    names = sorted(
        inspector.GetName(g).split("::")[-1]
        for b in plant2.GetBodyIndices(inst2)
        for g in plant2.GetCollisionGeometriesForBody(plant2.get_body(b))
    )
    assert names == sorted(spec.contact_names)
    for c in spec.contacts:
        body = plant2.GetFrameByName(c.frame, inst2).body()
        (gid,) = [
            g for g in plant2.GetCollisionGeometriesForBody(body)
            if inspector.GetName(g).split("::")[-1] == c.name
        ]
        np.testing.assert_allclose(inspector.GetPoseInFrame(gid).translation(), c.offset, atol=1e-12)
        assert inspector.GetShape(gid).radius() == pytest.approx(c.radius)
        assert len(plant2.GetVisualGeometriesForBody(body)) >= 1


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_q_nominal_puts_stance_contacts_on_terrain(name):
    spec = get_robot(name)
    plant = make_plant(spec)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.array(spec.q_nominal))
    gaps = contact_gaps(plant, context, spec)
    stance = {c.name for c in spec.stance_contacts}
    for c, phi in zip(spec.contacts, gaps):
        if c.name in stance:
            assert abs(phi) <= 1e-6, (c.name, phi)
        else:
            assert phi > 0.0, (c.name, phi)
    if spec.planar:
        np.testing.assert_allclose(contact_positions(plant, context, spec)[:, 1], 0.0, atol=1e-15)


def test_model_geometry_conventions():
    """A few hand-computed kinematics checks of the documented conventions."""
    hopper = get_robot("hopper")
    plant = make_plant(hopper)
    ctx = plant.CreateDefaultContext()
    x, z, th, r = 0.3, 0.7, 0.2, 0.6
    plant.SetPositions(ctx, [x, z, th, r])
    np.testing.assert_allclose(
        contact_positions(plant, ctx, hopper)[0], [x - r * np.sin(th), 0, z - r * np.cos(th)], atol=1e-12
    )
    pushbot = get_robot("pushbot")
    plant = make_plant(pushbot)
    ctx = plant.CreateDefaultContext()
    th, d = 0.3, 0.2
    plant.SetPositions(ctx, [th, d])
    tip = np.array([np.sin(th), 0, np.cos(th)])
    np.testing.assert_allclose(
        contact_positions(plant, ctx, pushbot)[0], tip + d * np.array([np.cos(th), 0, -np.sin(th)]), atol=1e-12
    )
    # quadruped: with the nominal pose, rear feet under x = 0 and front feet under x = 0.366
    quad = get_robot("quadruped")
    plant = make_plant(quad)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, quad.q_nominal)
    np.testing.assert_allclose(contact_positions(plant, ctx, quad)[:, 0], [0, 0, 0.366, 0.366], atol=1e-12)
    com = plant.CalcCenterOfMassPositionInWorld(ctx)
    assert 0.15 < com[0] < 0.22  # torso COM 0.1957 m ahead of the rear hip dominates
    # hopper3d: yaw-pitch-roll chain gives R = Rz Ry Rx
    from pydrake.math import RollPitchYaw

    h3 = get_robot("hopper3d")
    plant = make_plant(h3)
    ctx = plant.CreateDefaultContext()
    yaw, pitch, roll = 0.4, -0.3, 0.2
    plant.SetPositions(ctx, [0.1, 0.2, 0.9, yaw, pitch, roll, 0.5])
    R = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName("body")).rotation().matrix()
    np.testing.assert_allclose(R, RollPitchYaw(roll, pitch, yaw).ToRotationMatrix().matrix(), atol=1e-12)
    foot = np.array([0.1, 0.2, 0.9]) + R @ [0, 0, -0.5]
    np.testing.assert_allclose(contact_positions(plant, ctx, h3)[0], foot, atol=1e-12)


def test_missing_contact_frame_raises_naming_frame():
    spec = get_robot("hopper")
    bad = dataclasses.replace(
        spec, contacts=(ContactPoint("foot", "no_such_link", (0.0, 0.0, 0.0), 0.001, "ground"),)
    )
    with pytest.raises(ValueError, match="no_such_link"):
        make_plant(bad)
    from pydrake.systems.framework import DiagramBuilder

    with pytest.raises(ValueError, match="no_such_link"):
        add_robot_plant(DiagramBuilder(), bad)


def test_inputs_are_validated_against_the_model():
    spec = get_robot("hopper")
    with pytest.raises(ValueError, match="knee"):
        make_plant(dataclasses.replace(spec, inputs=("knee",)))
    with pytest.raises(ValueError, match="base_pitch"):  # joint exists but is unactuated
        make_plant(dataclasses.replace(spec, inputs=("base_pitch", "leg_extension")))
    with pytest.raises(ValueError, match="leg_extension"):  # actuator left out of the inputs
        make_plant(dataclasses.replace(spec, inputs=(BodyTorqueInput("tau", "body", (0, 1, 0)),)))
    with pytest.raises(ValueError, match="head"):
        make_plant(dataclasses.replace(spec, inputs=(BodyTorqueInput("tau", "head", (0, 1, 0)), "leg_extension")))
    with pytest.raises(ValueError, match="position_names"):
        make_plant(dataclasses.replace(spec, position_names=("a", "b", "c", "d")))


def test_terrain_without_paired_surface_is_rejected():
    from pydrake.systems.framework import DiagramBuilder

    with pytest.raises(ValueError, match="left_wall"):
        add_robot_plant(DiagramBuilder(), get_robot("pushbot"), terrain=T.flat())


def test_spec_and_point_validation():
    spec = get_robot("hopper")
    with pytest.raises(ValueError, match="friction"):
        dataclasses.replace(spec, friction=-1.0)
    with pytest.raises(ValueError, match="q_nominal"):
        dataclasses.replace(spec, q_nominal=(0.0, 0.5))
    with pytest.raises(ValueError, match="q_nominal"):
        dataclasses.replace(spec, q_nominal=(0.0, float("nan"), 0.0, 0.5))
    with pytest.raises(ValueError, match="contacts"):
        dataclasses.replace(spec, contacts=spec.contacts * 2)
    with pytest.raises(ValueError, match="stance"):
        dataclasses.replace(spec, stance=("hand",))
    with pytest.raises(ValueError, match="terrain"):
        dataclasses.replace(spec, terrain=None)
    with pytest.raises(ValueError, match="radius"):
        ContactPoint("foot", "leg", (0, 0, 0), -0.01, "ground")
    with pytest.raises(ValueError, match="offset"):
        ContactPoint("foot", "leg", (0, 0), 0.0, "ground")
    with pytest.raises(ValueError, match="frame"):
        ContactPoint("foot", "", (0, 0, 0), 0.0, "ground")
    with pytest.raises(ValueError, match="axis"):
        BodyTorqueInput("tau", "body", (0, 0, 0))
    assert BodyTorqueInput("tau", "body", (0, 2, 0)).axis == (0.0, 1.0, 0.0)
    assert spec.input_names == ("body_torque", "leg_extension")
    assert spec.model_path.name == "hopper.sdf" and spec.model_path.is_file()
    assert isinstance(spec, RobotSpec)
    for name in robot_names():
        s = get_robot(name)
        terrain = s.terrain()
        assert all(c.surface in terrain for c in s.contacts)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_add_robot_plant_pairs_contacts_with_their_surfaces(name):
    from pydrake.multibody.plant import ContactModel
    from pydrake.systems.framework import DiagramBuilder

    spec = get_robot(name)
    builder = DiagramBuilder()
    plant, sg, instance = add_robot_plant(builder, spec)
    assert plant.is_finalized() and plant.time_step() == pytest.approx(1e-3)
    assert plant.get_contact_model() == ContactModel.kPoint
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, np.array(spec.q_nominal))
    query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(context))
    inspector = query.inspector()
    pairs = set()
    for pair in query.ComputeSignedDistancePairwiseClosestPoints(5.0):
        a, b = (inspector.GetName(pair.id_A), inspector.GetName(pair.id_B))
        pairs.add(tuple(sorted((a.split("::")[-1], b))))
    contact_names = set(spec.contact_names)
    for a, b in pairs:  # never robot-robot, and each contact only with its own surface
        robot_side = [n for n in (a, b) if n in contact_names]
        assert len(robot_side) == 1, (a, b)
        terrain_side = b if robot_side[0] == a else a
        assert terrain_side.startswith(f"terrain_{spec.contact(robot_side[0]).surface}_"), (a, b)
    assert {n for pair in pairs for n in pair if n in contact_names} == contact_names
    for c in spec.contacts:  # friction of the robot side set to the robot's friction
        body = plant.GetFrameByName(c.frame, instance).body()
        for g in plant.GetCollisionGeometriesForBody(body):
            fr = inspector.GetProximityProperties(g).GetProperty("material", "coulomb_friction")
            assert fr.dynamic_friction() == pytest.approx(spec.friction)


def test_hopper_passive_drop_with_drake_physics():
    """1 s drop from 0.1 m above q_nominal: SAP, point contact, 1 ms, zero inputs."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    spec = get_robot("hopper")
    builder = DiagramBuilder()
    plant, _, _ = add_robot_plant(builder, spec, time_step=1e-3)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.get_actuation_input_port().FixValue(context, np.zeros(plant.num_actuators()))
    q0 = np.array(spec.q_nominal)
    q0[1] += 0.1
    plant.SetPositions(context, q0)
    simulator.AdvanceTo(1.0)
    q, v = plant.GetPositions(context), plant.GetVelocities(context)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(v))
    (phi,) = contact_gaps(plant, context, spec)
    assert abs(phi) < 1e-3  # foot resting on the ground, not through it
    # no leg force: the body settles onto the leg's lower limit (r = 0.1), upright
    assert q[3] == pytest.approx(0.1, abs=2e-3)
    assert q[1] == pytest.approx(0.1 + spec.contacts[0].radius, abs=3e-3)
    assert abs(q[0]) < 1e-6 and abs(q[2]) < 1e-6
    assert np.abs(v).max() < 1e-3
    results = plant.get_contact_results_output_port().Eval(context)
    assert results.num_point_pair_contacts() == 1
    force = results.point_pair_contact_info(0).contact_force()
    assert abs(force[2]) == pytest.approx(3.3 * 9.81, rel=1e-3)


@pytest.mark.skipif(not REFERENCES.is_dir(), reason="external reference trajectories not available")
@pytest.mark.parametrize(
    "name,file,tol",
    [
        ("hopper", "hopper_2D__gait_in_place.npz", 1e-6),
        ("quadruped", "quadruped__gait2.npz", 1e-6),
        ("biped", "flamingo__gait_forward_36_4.npz", 1e-6),
    ],
)
def test_julia_reference_stance_feet_on_ground(name, file, tol):
    """Converted Julia references keep stance feet on the ground with these models."""
    import importlib

    module = importlib.import_module(f"cimpc_drake.robots.{name}")
    spec = module.SPEC
    data = np.load(REFERENCES / file)
    q = module.from_julia(data["q"])  # includes the contact radius in z
    plant = make_plant(spec)
    context = plant.CreateDefaultContext()
    gaps = []
    for t in range(len(data["gamma"])):
        plant.SetPositions(context, q[t + 2])  # gamma[t] acts at q[t + 2]
        gaps.append(contact_gaps(plant, context, spec))
    gaps = np.array(gaps)
    stance = data["gamma"] > 1e-3
    assert stance.any() and (~stance).any()
    assert np.abs(gaps[stance]).max() < tol
    assert gaps[~stance].min() > -tol


def test_contact_layer_does_not_import_robots():
    import ast

    import cimpc_drake.contact as contact

    for path in Path(contact.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                mods = [node.module or ""]
            elif isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            else:
                continue
            assert not any(m.startswith("cimpc_drake.robots") for m in mods), (path.name, mods)


def test_shipped_robot_defaults_fit_their_robots():
    """Typed defaults: every shipped robot's RobotDefaults names its own coordinates and has one
    weight per coordinate/input; a misfit is named."""
    import dataclasses as dc

    from cimpc_drake.robots import FallCriterion, RobotDefaults, robot_names

    with_defaults = [n for n in robot_names() if getattr(get_robot(n), "defaults", None) is not None]
    # every robot with a tracking scenario has typed defaults (the Go1 models get theirs with its closed loop)
    assert {"pushbot", "hopper", "hopper3d", "quadruped", "biped"} <= set(with_defaults)
    for name in with_defaults:
        spec = get_robot(name)
        assert isinstance(spec.defaults, RobotDefaults)
        spec.check_defaults()
    spec = get_robot("hopper")
    bad = dc.replace(spec, defaults=dc.replace(spec.defaults, fall=FallCriterion(0.2, attitude=("base_roll",))))
    with pytest.raises(ValueError, match="base_roll"):
        bad.check_defaults()
    with pytest.raises(ValueError, match="substeps"):
        dc.replace(spec.defaults, substeps=0)
    with pytest.raises(TypeError, match="controller"):
        dc.replace(spec.defaults, controller=dict(horizon=10))
