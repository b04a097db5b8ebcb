"""The full Go1 plant (models/go1/go1.urdf): facts, and the cross-check against the official
Unitree description shipped in PyPI example-robot-data (skipped when that package is absent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cimpc_drake.robots import go1

N_CONFIGS = 20
RTOL = 1e-6


@pytest.fixture(scope="module")
def ours():
    plant, _ = go1.make_go1_plant()
    return plant


def _official_urdf() -> Path:
    import sysconfig  # the example-robot-data (cmeel) wheel installs share/ under cmeel.prefix

    for base in {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}:
        share = Path(base) / "cmeel.prefix" / "share" / "example-robot-data"
        urdf = share / "robots" / "go1_description" / "urdf" / "go1.urdf"
        if urdf.is_file():
            return urdf
    pytest.skip("PyPI package example-robot-data (official Go1 URDF) is not installed: "
                "pip install example-robot-data to run the cross-check")


@pytest.fixture(scope="module")
def official():
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    urdf = _official_urdf()
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    parser.package_map().Add("example-robot-data", str(urdf.parents[3]))
    parser.AddModels(str(urdf))
    plant.Finalize()
    return plant


# ----------------------------------------------------------------------------- facts
def test_total_mass_trunk_and_layout(ours):
    ctx = ours.CreateDefaultContext()
    assert ours.CalcTotalMass(ctx) == pytest.approx(13.10, abs=0.005)
    assert (ours.num_positions(), ours.num_velocities(), ours.num_actuators()) == (19, 18, 12)
    trunk = ours.GetBodyByName("trunk")
    assert trunk.default_mass() == pytest.approx(5.204)
    G = trunk.default_spatial_inertia().CalcRotationalInertia().CopyToFullMatrix3()  # about the trunk origin
    com = trunk.default_spatial_inertia().get_com()
    Icm = G - 5.204 * (np.dot(com, com) * np.eye(3) - np.outer(com, com))
    np.testing.assert_allclose(np.diag(Icm), [0.0168, 0.0630, 0.0717], atol=1e-4)
    rotors = [b for b in (ours.get_body(i) for i in ours.GetBodyIndices(ours.GetModelInstanceByName("go1")))
              if b.name().endswith("_rotor")]
    assert len(rotors) == 12 and all(b.default_mass() == pytest.approx(0.089) for b in rotors)
    for leg in go1.LEGS:
        hip = ours.GetJointByName(f"{leg}_hip_joint")
        np.testing.assert_allclose(hip.frame_on_parent().GetFixedPoseInBodyFrame().translation(),
                                   go1.HIP_OFFSET[leg], atol=1e-12)
        for j, (lo, hi, eff) in zip(("hip", "thigh", "calf"), ((-0.863, 0.863, 23.7), (-0.686, 4.501, 23.7),
                                                              (-2.818, -0.888, 35.55))):
            joint = ours.GetJointByName(f"{leg}_{j}_joint")
            assert (joint.position_lower_limits()[0], joint.position_upper_limits()[0]) == (lo, hi)
            assert joint.default_damping() == pytest.approx(0.01)
            assert ours.GetJointActuatorByName(f"{leg}_{j}_motor").effort_limit() == eff


def test_nominal_stand_feet(ours):
    ctx = ours.CreateDefaultContext()
    ours.SetPositions(ctx, go1.stand_configuration(0.0))
    for leg in go1.LEGS:
        p = ours.GetFrameByName(f"{leg}_foot").CalcPoseInWorld(ctx).translation()
        sx, sy = (1 if leg[0] == "F" else -1), (1 if leg[1] == "L" else -1)
        np.testing.assert_allclose(p, [sx * 0.1881, sy * 0.12675, -0.2648], atol=1e-4)
    ours.SetPositions(ctx, go1.stand_configuration())  # default height: feet spheres touch z = 0
    for leg in go1.LEGS:
        assert ours.GetFrameByName(f"{leg}_foot").CalcPoseInWorld(ctx).translation()[2] == pytest.approx(0.02)


def test_reflected_rotor_inertia_option():
    plant, _ = go1.make_go1_plant(reflected_rotor_inertia=True)
    base, _ = go1.make_go1_plant()
    c1, c0 = plant.CreateDefaultContext(), base.CreateDefaultContext()
    dM = plant.CalcMassMatrix(c1) - base.CalcMassMatrix(c0)
    expected = np.zeros(18)
    expected[6:] = go1.GEAR_RATIOS**2 * go1.ROTOR_INERTIA
    np.testing.assert_allclose(dM, np.diag(expected), atol=1e-12)
    with pytest.raises(ValueError, match="reflected_rotor_inertia"):
        go1.make_go1_plant(reflected_rotor_inertia="yes")


def test_primitive_visuals_only():
    text = (Path(go1.SPEC.model_path)).read_text()
    assert "<mesh" not in text and "package://" not in text


# ----------------------------------------------------------------------------- cross-check
def _set_state(plant, ctx, floating, quat, pos, joints, w, v, qd):
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RigidTransform
    from pydrake.multibody.math import SpatialVelocity

    body = plant.GetBodyByName(floating)
    plant.SetFreeBodyPose(ctx, body, RigidTransform(Quaternion(quat), pos))
    plant.SetFreeBodySpatialVelocity(ctx, body, SpatialVelocity(w, v))
    for k, name in enumerate(go1.JOINTS):
        joint = plant.GetJointByName(name)
        joint.set_angle(ctx, joints[k])
        joint.set_angular_rate(ctx, qd[k])


def _velocity_order(plant, floating):
    body = plant.GetBodyByName(floating)
    start = body.floating_velocities_start_in_v()
    return [start + i for i in range(6)] + [plant.GetJointByName(n).velocity_start() for n in go1.JOINTS]


def test_cross_check_against_official_description(ours, official):
    rng = np.random.default_rng(12)
    co, cf = ours.CreateDefaultContext(), official.CreateDefaultContext()
    io, if_ = _velocity_order(ours, "trunk"), _velocity_order(official, "base")
    assert official.CalcTotalMass(cf) == pytest.approx(ours.CalcTotalMass(co), rel=1e-6)
    from pydrake.multibody.tree import JacobianWrtVariable

    worst = {}
    for _ in range(N_CONFIGS):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        pos = rng.uniform(-1, 1, 3)
        joints = rng.uniform(go1.POSITION_LOWER, go1.POSITION_UPPER)
        w, v, qd = rng.normal(size=3), rng.normal(size=3), rng.normal(size=12) * 3
        _set_state(ours, co, "trunk", quat, pos, joints, w, v, qd)
        _set_state(official, cf, "base", quat, pos, joints, w, v, qd)
        pairs = {
            "mass_matrix": (ours.CalcMassMatrix(co)[np.ix_(io, io)], official.CalcMassMatrix(cf)[np.ix_(if_, if_)]),
            "bias": (ours.CalcBiasTerm(co)[io], official.CalcBiasTerm(cf)[if_]),
            "gravity": (ours.CalcGravityGeneralizedForces(co)[io], official.CalcGravityGeneralizedForces(cf)[if_]),
        }
        for leg in go1.LEGS:
            fo, ff = ours.GetFrameByName(f"{leg}_foot"), official.GetFrameByName(f"{leg}_foot")
            pairs[f"{leg}_foot_position"] = (fo.CalcPoseInWorld(co).translation(),
                                             ff.CalcPoseInWorld(cf).translation())
            Jo = ours.CalcJacobianTranslationalVelocity(co, JacobianWrtVariable.kV, fo, np.zeros(3),
                                                        ours.world_frame(), ours.world_frame())
            Jf = official.CalcJacobianTranslationalVelocity(cf, JacobianWrtVariable.kV, ff, np.zeros(3),
                                                            official.world_frame(), official.world_frame())
            pairs[f"{leg}_foot_jacobian"] = (Jo[:, io], Jf[:, if_])
        for key, (a, b) in pairs.items():
            rel = float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-12))
            worst[key] = max(worst.get(key, 0.0), rel)
    print("worst relative differences:", {k: f"{v:.1e}" for k, v in worst.items()})
    bad = {k: v for k, v in worst.items() if v > RTOL}
    assert not bad, f"relative differences above {RTOL}: {bad}"
