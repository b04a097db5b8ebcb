"""Planar hopper (Raibert style): q = (x, z, theta, r).

Base frame: ``body`` at the body centre of mass, so (x, z) is the body COM as in
the Julia hopper_2D model; theta is the pitch about +y (theta_julia = -theta);
r is the leg extension along the body's -z axis (foot at
(x - r sin theta, z - r cos theta)). The leg's mass (0.3 kg) sits at the foot.

Inputs, in order: ``body_torque`` (idealised torque about the body y axis,
applied as an external torque; the pitch joint itself is unactuated) and the
leg force ``leg_extension`` (prismatic actuator, positive pushes the foot away
from the body). Julia's u = (-body_torque, leg_force).

Contact: ``foot`` (1 mm sphere at the leg end) on "ground". q_nominal: upright,
r = 0.5, foot on flat ground (body z = 0.5 + radius).
"""

import numpy as np

from cimpc_drake.contact import terrain as _terrain
from cimpc_drake.contact.points import BodyTorqueInput, ContactPoint
from cimpc_drake.planning.config import CiMpcConfig
from cimpc_drake.robots.spec import FallCriterion, RobotDefaults, RobotSpec

CONTACT_RADIUS = 0.001  # m; SDFormat rejects zero-radius spheres
LEG_NOMINAL = 0.5


def default_terrain() -> _terrain.Terrain:
    """Flat ground at z = 0."""
    return _terrain.flat(0.0)


def from_julia(q_julia) -> np.ndarray:
    """Julia hopper_2D coordinates (x, z, theta_j, r) (..., 4) -> plant q: theta = -theta_j.

    The Julia foot is a point; ours is a 1 mm sphere, so add ``CONTACT_RADIUS`` to z
    for the same foot clearance.
    """
    q = np.array(q_julia, dtype=float)
    q[..., 2] = -q[..., 2]
    q[..., 1] = q[..., 1] + CONTACT_RADIUS  # sphere centre 1 mm above the Julia point foot
    return q


# ---------------------------------------------------------------- scenario defaults
#: the paper's hopper setting (Table IV): h = 0.01 s, H = 10, 5 simulator sub-steps; the
#: original implementation's hopper weights: configuration only, inputs on impulses.
#: A fall: base height <= 0.2 m or |pitch - nominal| >= 0.5 rad.
DEFAULTS = RobotDefaults(
    time_step=0.01,
    substeps=5,
    controller=CiMpcConfig(
        horizon=10, iterations=5, kappa=2e-4,
        q_weights=[0.01, 0.3, 0.1, 0.3],
        v_weights=[0.0, 0.0, 0.0, 0.0],
        u_weights=[1e-3, 1.0],
        terminal=1.0,
    ),
    render_box=(-1.0, 3.0, -0.2, 1.4),
    fall=FallCriterion(height_min=0.2, attitude_max=0.5),
)

SPEC = RobotSpec(
    name="hopper",
    model_file="hopper.sdf",
    planar=True,
    contacts=(ContactPoint("foot", "leg", (0.0, 0.0, 0.0), CONTACT_RADIUS, "ground"),),
    inputs=(BodyTorqueInput("body_torque", "body", (0.0, 1.0, 0.0)), "leg_extension"),
    friction=0.8,
    terrain=default_terrain,
    q_nominal=(0.0, LEG_NOMINAL + CONTACT_RADIUS, 0.0, LEG_NOMINAL),
    base_body="body",
    position_names=("base_x", "base_z", "base_pitch", "leg_extension"),
    description="planar one-legged hopper (3.3 kg), body torque and leg force",
    defaults=DEFAULTS,
)
