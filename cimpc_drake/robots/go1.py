"""Unitree Go1: the full multibody description (``models/go1/go1.urdf``).

The description is the project's own, written (by ``models/go1/generate.py``)
from the figures of the official Unitree description; tests cross-check it
against the official URDF (PyPI ``example-robot-data``).

Plant layout (MultibodyPlant, trunk as a quaternion free body): q = (trunk
quaternion w x y z, trunk position, 12 joint angles), v = (ω_W, v_W, 12 joint
rates); legs in the order FL, FR, RL, RR, each (hip, thigh, calf). Joint
angles follow the official conventions: hip about the trunk x axis, thigh and
calf about the hip's y axis, 0 = leg straight down; the knee bends backwards
for calf < 0 (limits −2.818 … −0.888 rad).

:data:`SPEC` is the full plant as a :class:`RobotSpec` (the "hardware": it
is simulated by Drake's MultibodyPlant; its quaternion base has q̇ ≠ v, so
it is not a planning model — the planning model is
:mod:`cimpc_drake.robots.go1_point_foot`).
"""

from __future__ import annotations

import math

import numpy as np

from cimpc_drake.contact import terrain as _terrain
from cimpc_drake.contact.points import ContactPoint
from cimpc_drake.robots.spec import RobotSpec

__all__ = [
    "LEGS", "JOINTS", "FOOT_RADIUS", "HIP_OFFSET", "THIGH_OFFSET", "THIGH_LENGTH", "CALF_LENGTH",
    "POSITION_LOWER", "POSITION_UPPER", "EFFORT_LIMITS", "VELOCITY_LIMITS", "STAND_JOINTS",
    "ROTOR_INERTIA", "GEAR_RATIOS", "SPEC", "make_go1_plant", "stand_configuration",
]

MODEL_FILE = "go1/go1.urdf"
LEGS = ("FL", "FR", "RL", "RR")
JOINTS = tuple(f"{leg}_{j}_joint" for leg in LEGS for j in ("hip", "thigh", "calf"))
FOOT_RADIUS = 0.02
#: hip joint in the trunk frame per leg (official: (±0.1881, ±0.04675, 0))
HIP_OFFSET = {leg: np.array([0.1881 if leg[0] == "F" else -0.1881, 0.04675 if leg[1] == "L" else -0.04675, 0.0])
              for leg in LEGS}
#: thigh joint in the hip frame: (0, ±0.08, 0), + on the left
THIGH_OFFSET = {leg: 0.08 if leg[1] == "L" else -0.08 for leg in LEGS}
THIGH_LENGTH = 0.213
CALF_LENGTH = 0.213
POSITION_LOWER = np.array([-0.863, -0.686, -2.818] * 4)
POSITION_UPPER = np.array([0.863, 4.501, -0.888] * 4)
EFFORT_LIMITS = np.array([23.7, 23.7, 35.55] * 4)
VELOCITY_LIMITS = np.array([30.1, 30.1, 20.06] * 4)
#: the nominal stand: hip 0, thigh 0.9, calf −1.8 rad
STAND_JOINTS = np.array([0.0, 0.9, -1.8] * 4)
#: reflected-rotor option: rotor inertia about its axis (official rotor links) and the
#: Go1 gearboxes (6.33 at hip and thigh; the knee linkage adds 1.5 at the calf, which is
#: why the calf effort limit is 1.5 × 23.7 N·m)
ROTOR_INERTIA = 0.000111842
GEAR_RATIOS = np.array([6.33, 6.33, 9.495] * 4)


def default_terrain() -> _terrain.Terrain:
    """Flat ground at z = 0."""
    return _terrain.flat(0.0)


def _stand_height() -> float:
    """Trunk height with the feet on the ground at the nominal stand (thigh 0.9, calf −1.8)."""
    th, ca = 0.9, -1.8
    return THIGH_LENGTH * math.cos(th) + CALF_LENGTH * math.cos(th + ca) + FOOT_RADIUS


def stand_configuration(height: float | None = None) -> np.ndarray:
    """The full plant's q (19) at the nominal stand, trunk level at ``height`` (default: feet on z = 0)."""
    z = _stand_height() if height is None else float(height)
    return np.concatenate([[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, z], STAND_JOINTS])


SPEC = RobotSpec(
    name="go1",
    model_file=MODEL_FILE,
    planar=False,
    contacts=tuple(ContactPoint(f"{leg}_foot", f"{leg}_foot", (0.0, 0.0, 0.0), FOOT_RADIUS, "ground")
                   for leg in LEGS),
    inputs=JOINTS,
    friction=0.6,
    terrain=default_terrain,
    q_nominal=tuple(stand_configuration()),
    base_body="trunk",
    position_names=("trunk_qw", "trunk_qx", "trunk_qy", "trunk_qz", "trunk_x", "trunk_y", "trunk_z") + JOINTS,
    description="Unitree Go1, full multibody plant (13.10 kg, quaternion base, 12 joint torques)",
)


def make_go1_plant(time_step: float = 0.0, *, reflected_rotor_inertia: bool = False, plant=None):
    """A finalized MultibodyPlant holding the Go1 (no terrain) and its model instance.

    Args:
        time_step: plant time step (0: continuous).
        reflected_rotor_inertia: also give each actuator the rotor inertia
            :data:`ROTOR_INERTIA` and gear ratio :data:`GEAR_RATIOS` (Drake adds
            ρ²·I_rotor to the joint's diagonal of the mass matrix). Off by default:
            the official description models the rotors only as welded bodies.
        plant: an unfinalized plant to add to (then it is not finalized here).

    Returns:
        (plant, model_instance).
    """
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from cimpc_drake.resources import model_path

    if not isinstance(reflected_rotor_inertia, bool):
        raise ValueError(f"reflected_rotor_inertia must be a bool, got {reflected_rotor_inertia!r}")
    own = plant is None
    if own:
        if not (isinstance(time_step, (int, float)) and math.isfinite(time_step) and time_step >= 0):
            raise ValueError(f"time_step must be a number >= 0, got {time_step!r}")
        plant = MultibodyPlant(float(time_step))
    (instance,) = Parser(plant).AddModels(str(model_path(MODEL_FILE)))
    if reflected_rotor_inertia:
        for k, name in enumerate(JOINTS):
            act = plant.GetJointActuatorByName(name.replace("_joint", "_motor"), instance)
            act.set_default_rotor_inertia(ROTOR_INERTIA)
            act.set_default_gear_ratio(float(GEAR_RATIOS[k]))
    if own:
        plant.Finalize()
    return plant, instance
