"""3-D hopper: q = (x, y, z, yaw, pitch, roll, r), qdot = v.

Base frame: ``body`` at the body centre of mass. The floating base is a chain of
prismatic x, y, z and revolute yaw (about z), pitch (about y), roll (about x)
joints, so the body rotation is R = Rz(yaw) Ry(pitch) Rx(roll) (Drake's
RollPitchYaw(roll, pitch, yaw)); it is singular at pitch = +-pi/2. The Julia
hopper_3D uses modified Rodrigues parameters instead: convert attitudes, not
numbers. r is the leg extension along the body -z axis (foot at p + R (0, 0, -r)).

Inputs, in order: ``body_torque_x``, ``body_torque_y`` (idealised torques about
the body x and y axes) and the leg force ``leg_extension``.
Contact: ``foot`` (1 mm sphere) on "ground"; q_nominal upright with r = 0.5.
"""

from cimpc_drake.contact import terrain as _terrain
from cimpc_drake.contact.points import BodyTorqueInput, ContactPoint
from cimpc_drake.planning.config import CiMpcConfig
from cimpc_drake.robots.spec import FallCriterion, RobotDefaults, RobotSpec

CONTACT_RADIUS = 0.001  # m; SDFormat rejects zero-radius spheres
LEG_NOMINAL = 0.5


def default_terrain() -> _terrain.Terrain:
    """Flat ground at z = 0 (4 m x 10 m of visual geometry)."""
    return _terrain.flat(0.0, width=10.0)


# ---------------------------------------------------------------- scenario defaults
#: the paper's 3-D hopper setting (Table IV): h = 0.01 s, 0.2 s horizon (H = 20), 5 sub-steps.
#: CI-MPC: the planar hopper's pattern (configuration only, inputs on impulses) with the
#: lateral coordinates (y, roll) weighted like their sagittal counterparts (x, pitch).
#: Order: x, y, z, yaw, pitch, roll, r.  A fall: by base height, pitch or roll.
DEFAULTS = RobotDefaults(
    time_step=0.01,
    substeps=5,
    controller=CiMpcConfig(
        horizon=20, iterations=5, kappa=2e-4,
        q_weights=[0.01, 0.01, 0.3, 0.01, 0.1, 0.1, 0.3],
        v_weights=[0.0] * 7,
        u_weights=[1e-3, 1e-3, 1.0],
        terminal=1.0,
    ),
    render_box=(-1.0, 3.0, -0.2, 1.4),
    fall=FallCriterion(height_min=0.2, attitude_max=0.5, attitude=("base_pitch", "base_roll")),
)

SPEC = RobotSpec(
    name="hopper3d",
    model_file="hopper3d.sdf",
    planar=False,
    contacts=(ContactPoint("foot", "leg", (0.0, 0.0, 0.0), CONTACT_RADIUS, "ground"),),
    inputs=(
        BodyTorqueInput("body_torque_x", "body", (1.0, 0.0, 0.0)),
        BodyTorqueInput("body_torque_y", "body", (0.0, 1.0, 0.0)),
        "leg_extension",
    ),
    friction=1.5,
    terrain=default_terrain,
    q_nominal=(0.0, 0.0, LEG_NOMINAL + CONTACT_RADIUS, 0.0, 0.0, 0.0, LEG_NOMINAL),
    base_body="body",
    position_names=(
        "base_x", "base_y", "base_z", "base_yaw", "base_pitch", "base_roll", "leg_extension",
    ),
    description="3-D one-legged hopper (3.3 kg), two body torques and leg force",
    defaults=DEFAULTS,
)
