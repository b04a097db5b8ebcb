"""Pushbot: an inverted pendulum with a prismatic arm that pushes on two walls.

q = (theta, d). ``theta`` is the pole angle about +y (0 upright; the tip at
(sin theta, 0, cos theta)); ``d`` is the arm extension along the pole-local x
axis (0 at the tip; the arm end at tip + d (cos theta, 0, -sin theta)). The
pivot is fixed at the world origin, so there is no floating base; ``base_body``
is the pole. Julia ContactImplicitMPC.jl: theta_julia = -theta, d identical.

Inputs: pole torque (``pole_pivot``), arm force (``arm_extension``).
Contacts: the arm end against the left wall (x = -0.5, facing +x) and the right
wall (x = +0.5, facing -x); two coincident 1 mm spheres, each filtered to its
own wall by ``add_robot_plant``. q_nominal is the upright pose with the arm
centred, touching neither wall (``stance = ()``).
"""

import numpy as np

from cimpc_drake.contact import terrain as _terrain
from cimpc_drake.contact.points import ContactPoint
from cimpc_drake.planning.config import CiMpcConfig
from cimpc_drake.robots.spec import RobotDefaults, RobotSpec

CONTACT_RADIUS = 0.001  # m; SDFormat rejects zero-radius spheres


def default_terrain() -> _terrain.Terrain:
    """Walls at x = -0.5 ("left_wall") and x = +0.5 ("right_wall")."""
    # thick walls: the light arm end (10 g) must not tunnel through them in compliant simulators
    return _terrain.walls(-0.5, 0.5, x_range=(-1.5, 1.5), width=1.0, thickness=1.0)


def from_julia(q_julia) -> np.ndarray:
    """Julia pushbot coordinates (theta_j, d) (..., 2) -> plant q = (-theta_j, d)."""
    q = np.array(q_julia, dtype=float)
    q[..., 0] = -q[..., 0]
    return q


# ---------------------------------------------------------------- scenario defaults
#: the paper's pushbot setting (Table IV): h = 0.04 s, H = 40, 2 simulator sub-steps.
#: CI-MPC: configuration weights growing along the horizon (deviations now are cheap,
#: being upright at the end of the horizon is not); inputs on impulses (the pole torque
#: is expensive, the arm cheap); a weak pole motor (N m) and a strong arm (N): the torque
#: alone cannot hold the pole beyond 0.3 rad, so recovering from the larger pushes needs a wall.
DEFAULTS = RobotDefaults(
    time_step=0.04,
    substeps=2,
    controller=CiMpcConfig(
        horizon=40, iterations=6, kappa=1e-4,
        q_weights=[12.0, 12.0], q_ramp_power=2.0,
        v_weights=[1.0, 0.01],
        u_weights=[100.0, 1.0],
        terminal=1.0,
        input_limits=[3.0, 1000.0],
    ),
    fall=None,  # the push scenario judges the pole angle itself
    forward=None,  # fixed pivot: no forward coordinate
)

SPEC = RobotSpec(
    name="pushbot",
    model_file="pushbot.sdf",
    planar=True,
    contacts=(
        ContactPoint("arm_end_left", "arm", (0.0, 0.0, 0.0), CONTACT_RADIUS, "left_wall"),
        ContactPoint("arm_end_right", "arm", (0.0, 0.0, 0.0), CONTACT_RADIUS, "right_wall"),
    ),
    inputs=("pole_pivot", "arm_extension"),
    friction=0.5,
    terrain=default_terrain,
    q_nominal=(0.0, 0.0),
    base_body="pole",
    position_names=("pole_pivot", "arm_extension"),
    description="inverted pendulum with a prismatic arm pushing on walls at x = +-0.5 m",
    stance=(),
    defaults=DEFAULTS,
)
