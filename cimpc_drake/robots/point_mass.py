"""Point mass: 1 kg moving in the x-z plane, one contact, no inputs (physics checks).

q = (x, z) through prismatic joints along world x and z. The contact is a 1 mm
sphere at the mass; q_nominal rests it on flat ground (z = radius).
"""

from cimpc_drake.contact import terrain as _terrain
from cimpc_drake.contact.points import ContactPoint
from cimpc_drake.robots.spec import RobotSpec

CONTACT_RADIUS = 0.001  # m

SPEC = RobotSpec(
    name="point_mass",
    model_file="point_mass.sdf",
    planar=True,
    contacts=(ContactPoint("mass_contact", "mass", (0.0, 0.0, 0.0), CONTACT_RADIUS, "ground"),),
    inputs=(),
    friction=0.5,
    terrain=_terrain.flat,
    q_nominal=(0.0, CONTACT_RADIUS),
    base_body="mass",
    position_names=("x", "z"),
    description="1 kg point mass in the x-z plane (simulator physics checks)",
)
