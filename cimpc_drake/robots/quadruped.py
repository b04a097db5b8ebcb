"""Planar quadruped (Unitree A1 proportions).

q = (x, z, theta, hip_1, knee_1, hip_2, knee_2, hip_3, knee_3, hip_4, knee_4).
Base frame: ``torso`` at the REAR hip, as in the Julia quadruped model (whose
(x, z) is the rear hip); the torso extends along its +x axis to the front hip
0.366 m ahead, its centre of mass 0.1957 m ahead of the rear hip. theta is the
torso pitch about +y (0 level; positive tips the front down). Legs 1, 2 hang
from the rear hip and legs 3, 4 from the front hip (Julia numbering, same q
order). Joint angles are relative, about +y, 0 = link hanging straight down
along the parent's -z; positive moves the link's lower end towards -x.

Julia absolute angles (from the downward vertical, counter-clockwise in the x-z
view) convert as theta = pi/2 - torso_j, hip_i = -thigh_j_i - theta,
knee_i = thigh_j_i - calf_j_i (see :func:`from_julia`).

Inputs: the 8 joint torques in q order. Contacts ``foot_1..4`` (1 mm spheres at
the calf ends) on "ground". q_nominal: level torso, hips pi/4, knees -pi/2
(knees pointing backwards, feet under the hips).
"""

import math

import numpy as np

from cimpc_drake.contact import terrain as _terrain
from cimpc_drake.contact.points import ContactPoint
from cimpc_drake.planning.config import CiMpcConfig
from cimpc_drake.robots.spec import FallCriterion, RobotDefaults, RobotSpec

CONTACT_RADIUS = 0.001  # m; SDFormat rejects zero-radius spheres
THIGH_LENGTH = 0.2
CALF_LENGTH = 0.2
JOINTS = ("hip_1", "knee_1", "hip_2", "knee_2", "hip_3", "knee_3", "hip_4", "knee_4")


def default_terrain() -> _terrain.Terrain:
    """Flat ground at z = 0."""
    return _terrain.flat(0.0)


def from_julia(q_julia) -> np.ndarray:
    """Julia quadruped coordinates (x, z, torso, 8 absolute link angles) -> plant q.

    Works on (..., 11) arrays. The Julia feet are points; ours are 1 mm spheres,
    so add ``CONTACT_RADIUS`` to z for the same foot clearance.
    """
    qj = np.asarray(q_julia, dtype=float)
    q = np.empty_like(qj)
    q[..., 0] = qj[..., 0]
    q[..., 1] = qj[..., 1]
    theta = 0.5 * math.pi - qj[..., 2]
    q[..., 2] = theta
    for leg in range(4):
        thigh, calf = qj[..., 3 + 2 * leg], qj[..., 4 + 2 * leg]
        q[..., 3 + 2 * leg] = -thigh - theta
        q[..., 4 + 2 * leg] = thigh - calf
    q[..., 1] = q[..., 1] + CONTACT_RADIUS  # sphere centre 1 mm above the Julia point foot
    return q


_Q_HIP = math.pi / 4


# ---------------------------------------------------------------- scenario defaults
#: the paper's quadruped setting (Table IV): h = 0.015625 s, H = 10, 5 simulator sub-steps.
#: CI-MPC: the original implementation's quadruped weight pattern (configuration only,
#: inputs on impulses) with the configuration weights 10x larger (tuned on this model:
#: with the original scale the policy falls within 2 s).
#: A fall: torso below half its nominal height, or pitched 0.5 rad.
DEFAULTS = RobotDefaults(
    time_step=0.015625,
    substeps=5,
    controller=CiMpcConfig(
        horizon=10, iterations=5, kappa=2e-4,
        q_weights=[1e-1, 2e-3, 2.5e-2] + [2.5e-2] * 8,
        v_weights=[0.0] * 11,
        u_weights=[3e-2] * 8,
        terminal=1.0,
    ),
    fall=FallCriterion(height_min=0.5 * 0.284, attitude_max=0.5),
    render_box=(-0.5, 4.5, -0.1, 0.6),
)

SPEC = RobotSpec(
    name="quadruped",
    model_file="quadruped.sdf",
    planar=True,
    contacts=tuple(
        ContactPoint(f"foot_{i}", f"calf_{i}", (0.0, 0.0, -CALF_LENGTH), CONTACT_RADIUS, "ground")
        for i in range(1, 5)
    ),
    inputs=JOINTS,
    friction=1.0,
    terrain=default_terrain,
    # z = (THIGH + CALF) cos(pi/4) + radius; stored as numbers.
    q_nominal=(0.0, 0.28384271247461906, 0.0) + (_Q_HIP, -2.0 * _Q_HIP) * 4,
    base_body="torso",
    position_names=("base_x", "base_z", "base_pitch") + JOINTS,
    description="planar quadruped with Unitree A1 proportions (12.213 kg), 8 joint torques",
    defaults=DEFAULTS,
)
