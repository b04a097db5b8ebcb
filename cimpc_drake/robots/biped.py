"""Planar biped (Spring Flamingo).

q = (x, z, theta, hip_1, knee_1, ankle_1, hip_2, knee_2, ankle_2).
Base frame: ``torso`` at the HIP, as in the Julia flamingo model; the torso
extends up its +z axis (0.385 m, centre of mass 0.20 m above the hip). theta is
the torso pitch about +y (0 upright; positive leans the torso towards +x).
Hip and knee angles are relative, about +y, 0 = link hanging straight down along
the parent's -z, positive moves the lower end towards -x. The foot frame sits
at the ankle with the foot along its +x axis (toe 0.1725 m ahead, heel 0.0525 m
behind); ankle = 0 puts the foot perpendicular to the calf (flat for a vertical
calf).

The Julia model orders q as (x, z, torso, thigh_1, calf_1, thigh_2, calf_2,
foot_1, foot_2) with absolute angles; :func:`from_julia` converts:
theta = -torso_j, hip_i = -thigh_j_i - theta, knee_i = thigh_j_i - calf_j_i,
ankle_i = calf_j_i + pi/2 - foot_j_i.

Inputs: the 6 joint torques in q order (Julia: hip_1, knee_1, hip_2, knee_2,
ankle_1, ankle_2). Contacts ``toe_1, heel_1, toe_2, heel_2`` (1 mm spheres) on
"ground". q_nominal: upright torso, both legs alike with the thigh at 0.5 rad,
the ankle under the hip and the feet flat.
"""

import math

import numpy as np

from cimpc_drake.contact import terrain as _terrain
from cimpc_drake.contact.points import ContactPoint
from cimpc_drake.planning.config import CiMpcConfig
from cimpc_drake.robots.spec import FallCriterion, RobotDefaults, RobotSpec

CONTACT_RADIUS = 0.001  # m; SDFormat rejects zero-radius spheres
TOE = 0.1725
HEEL = 0.0525
THIGH_LENGTH = 0.42
CALF_LENGTH = 0.45
JOINTS = ("hip_1", "knee_1", "ankle_1", "hip_2", "knee_2", "ankle_2")


def default_terrain() -> _terrain.Terrain:
    """Flat ground at z = 0."""
    return _terrain.flat(0.0)


def from_julia(q_julia) -> np.ndarray:
    """Julia flamingo coordinates (..., 9) -> plant q (..., 9); add CONTACT_RADIUS to z
    for the same foot clearance (the Julia feet are points)."""
    qj = np.asarray(q_julia, dtype=float)
    q = np.empty_like(qj)
    q[..., 0] = qj[..., 0]
    q[..., 1] = qj[..., 1]
    theta = -qj[..., 2]
    q[..., 2] = theta
    for leg, (thigh_i, calf_i, foot_i) in enumerate([(3, 4, 7), (5, 6, 8)]):
        thigh, calf, foot = qj[..., thigh_i], qj[..., calf_i], qj[..., foot_i]
        q[..., 3 + 3 * leg] = -thigh - theta
        q[..., 4 + 3 * leg] = thigh - calf
        q[..., 5 + 3 * leg] = calf + 0.5 * math.pi - foot
    q[..., 1] = q[..., 1] + CONTACT_RADIUS  # sphere centre 1 mm above the Julia point foot
    return q


# thigh 0.5 rad, calf chosen so the ankle is under the hip:
# calf_abs = -asin(0.42 sin 0.5 / 0.45), z = 0.42 cos(0.5) + 0.45 cos(calf_abs) + radius.
_LEG = (0.5, -0.963927405994655, 0.46392740599465493)


# ---------------------------------------------------------------- scenario defaults
#: the paper's biped setting (Table IV): h = 0.016 s, 0.23 s horizon, 5 simulator sub-steps.
#: CI-MPC: H = 15 knots (0.24 s; the paper's 0.23 s, the original flamingo's H = 15),
#: configuration weights only -- torso height and pitch 10x the joints and the forward
#: position -- and inputs on impulses.  Measured on biped-walk (20 s): q_rms 0.007
#: (LcpSimulator, 5 or 10 sub-steps) and 0.008 (MultibodyPlant), no fallbacks, solve p95 ~2.6 ms.
#: A fall: torso below half its nominal height, or pitched 0.5 rad.
DEFAULTS = RobotDefaults(
    time_step=0.016,
    substeps=5,
    controller=CiMpcConfig(
        horizon=15, iterations=5, kappa=2e-4,
        q_weights=[1e-1, 1.0, 1.0] + [1e-1] * 6,
        v_weights=[0.0] * 9,
        u_weights=[3e-2] * 6,
        terminal=1.0,
    ),
    fall=FallCriterion(height_min=0.5 * 0.772, attitude_max=0.5),
    render_box=(-0.5, 4.5, -0.1, 1.3),
)

SPEC = RobotSpec(
    name="biped",
    model_file="biped.sdf",
    planar=True,
    contacts=(
        ContactPoint("toe_1", "foot_1", (TOE, 0.0, 0.0), CONTACT_RADIUS, "ground"),
        ContactPoint("heel_1", "foot_1", (-HEEL, 0.0, 0.0), CONTACT_RADIUS, "ground"),
        ContactPoint("toe_2", "foot_2", (TOE, 0.0, 0.0), CONTACT_RADIUS, "ground"),
        ContactPoint("heel_2", "foot_2", (-HEEL, 0.0, 0.0), CONTACT_RADIUS, "ground"),
    ),
    inputs=JOINTS,
    friction=0.9,
    terrain=default_terrain,
    q_nominal=(0.0, 0.7720205881309948, 0.0) + _LEG + _LEG,
    base_body="torso",
    position_names=("base_x", "base_z", "base_pitch") + JOINTS,
    description="planar biped, Spring Flamingo (14.2248 kg), 6 joint torques",
    defaults=DEFAULTS,
)
