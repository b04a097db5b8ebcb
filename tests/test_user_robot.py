"""A user's own robot, defined entirely in this file: its SDF (written to a temporary
folder), its RobotSpec with typed defaults, registered with ``register_robot``, a
reference generated from a configuration path by the public inverse-dynamics helper,
and a closed-loop run on both plants through the same helpers the shipped scenarios
use (``build_gait`` -> ``run_scenario``; ``AddSimulatedRobot`` underneath)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cimpc_drake.constants import GRAVITY
from cimpc_drake.contact import terrain as _terrain
from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.contact.points import ContactPoint
from cimpc_drake.diagrams import build_gait, run_scenario
from cimpc_drake.planning import Reference
from cimpc_drake.planning.config import CiMpcConfig
from cimpc_drake.planning.guesses import smoothstep
from cimpc_drake.planning.trajopt import check_reference, inverse_dynamics_guess
from cimpc_drake.robots import FallCriterion, RobotDefaults, RobotSpec, get_robot, register_robot, robot_names

#: a 0.5 kg puck on prismatic x and z joints, both actuated (a "thruster puck")
PUCK_SDF = """<?xml version="1.0"?>
<sdf version="1.9">
<model name="user_puck">
  <link name="carriage">
    <inertial><mass>0</mass><inertia><ixx>0</ixx><iyy>0</iyy><izz>0</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
  </link>
  <link name="puck">
    <inertial><mass>0.5</mass>
      <inertia><ixx>0</ixx><iyy>0</iyy><izz>0</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
    <visual name="puck"><geometry><sphere><radius>0.04</radius></sphere></geometry></visual>
    <collision name="bottom"><geometry><sphere><radius>0.001</radius></sphere></geometry></collision>
  </link>
  <joint name="slide_x" type="prismatic">
    <parent>world</parent><child>carriage</child>
    <axis><xyz>1 0 0</xyz><limit><effort>50</effort></limit></axis>
  </joint>
  <joint name="lift_z" type="prismatic">
    <parent>carriage</parent><child>puck</child>
    <axis><xyz>0 0 1</xyz><limit><effort>50</effort></limit></axis>
  </joint>
</model>
</sdf>
"""
MASS = 0.5
RADIUS = 0.001
H = 0.02  # s, policy period
RISE_X, RISE_Z = 0.2, 0.15  # m: the reference lifts off and moves forward ...
RISE_T = 0.8  # s: ... over this time, then hovers


def _spec(model_file: str) -> RobotSpec:
    return RobotSpec(
        name="user_puck", model_file=model_file, planar=True,
        contacts=(ContactPoint("bottom", "puck", (0.0, 0.0, 0.0), RADIUS, "ground"),),
        inputs=("slide_x", "lift_z"), friction=0.5, terrain=_terrain.flat,
        q_nominal=(0.0, RADIUS), base_body="puck", position_names=("slide_x", "lift_z"),
        description="a user's thruster puck (test)",
        defaults=RobotDefaults(
            time_step=H, substeps=4,
            controller=CiMpcConfig(horizon=10, iterations=5, kappa=2e-4, q_weights=[1.0, 1.0],
                                   v_weights=[1e-2, 1e-2], u_weights=[1e-2, 1e-2]),
            fall=FallCriterion(height_min=-0.05, height="lift_z", attitude=()),
            forward="slide_x", render_box=(-0.5, 0.8, -0.1, 0.5)))


@pytest.fixture(scope="module")
def puck(tmp_path_factory):
    folder = tmp_path_factory.mktemp("user_robot")
    path = folder / "user_puck.sdf"
    path.write_text(PUCK_SDF)
    spec = register_robot(_spec(str(path.resolve())), replace=True)
    model = PlantContactModel.from_spec(spec)
    # the reference: rest on the ground, a smooth lift-off and forward move, then a hover;
    # its impulses are the least-squares inverse dynamics of that path (contact forces >= 0)
    T = 75
    t = (np.arange(T + 2) - 1) * H
    s = np.array([smoothstep(max(tk, 0.0) / RISE_T) for tk in t])
    q = np.stack([RISE_X * s, RADIUS + RISE_Z * s], axis=1)
    u, gamma, beta = inverse_dynamics_guess(model, q, H)
    ref = Reference("user_puck", H, q, u, gamma, beta, metadata={"kind": "user"})
    return spec, model, ref


def test_register_robot_puts_a_user_model_in_the_registry(puck):
    spec, model, ref = puck
    assert "user_puck" in robot_names() and get_robot("user_puck") is spec
    assert spec.model_path.is_absolute() and model.nq == 2 and model.nu == 2
    # the generated reference is a trajectory of the project's dynamics (exact impulses)
    r = check_reference(ref, model)
    assert r["dynamics_defect"] < 1e-9 and r["friction_cone"] < 1e-9
    hover = ref.u[-1] / H
    assert hover[1] == pytest.approx(MASS * GRAVITY, rel=1e-6)  # the lift holds the weight


def test_register_robot_rejects_bad_input(puck, tmp_path):
    spec, _, _ = puck
    with pytest.raises(ValueError, match="registered already"):
        register_robot(_spec(spec.model_file))
    with pytest.raises(ValueError, match="model_file"):
        register_robot(_spec(str(tmp_path / "missing.sdf")), replace=True)
    with pytest.raises(TypeError, match="RobotSpec"):
        register_robot({"name": "x"})
    bad = (tmp_path / "bad.sdf")
    bad.write_text(PUCK_SDF.replace('name="lift_z"', 'name="lift"'))
    with pytest.raises(ValueError, match="lift_z"):  # the spec names a joint the model lacks
        register_robot(_spec(str(bad)), replace=True)
    assert get_robot("user_puck") is spec  # a failed registration leaves the registry alone


@pytest.mark.parametrize("plant", ["lcp", "drake"])
def test_user_robot_runs_closed_loop_on_both_plants(puck, plant):
    """CI-MPC lifts the puck off the ground, carries it forward and holds the hover."""
    spec, _, ref = puck
    sc = build_gait(robot="user_puck", reference=ref, name="user-puck-lift", plant=plant, q_rms_max=0.02)
    res = run_scenario(sc, 1.4)
    assert res.success, res.failure_reason
    q = res.x[:, :2]
    assert q[0, 1] < 0.01  # it starts on the ground
    end = q[res.t >= 1.2]
    np.testing.assert_allclose(end.mean(axis=0), [RISE_X, RADIUS + RISE_Z], atol=0.01)
    s = res.summary(sc.reference, H * 1e3)
    assert s["tracking"]["x_progress_m"] == pytest.approx(RISE_X, abs=0.02)
    assert s["policy"]["fallbacks"] == 0
    assert math.isfinite(s["tracking"]["q_rms"])
