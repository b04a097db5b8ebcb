"""Writes ``go1.urdf``: the project's Unitree Go1 description (run: ``python models/go1/generate.py``).

Every figure below is typed from the official Unitree Go1 description
(``go1_description/urdf/go1.urdf``, MPL-2.0, as shipped in PyPI
``example-robot-data`` 6.0.0): link masses, centres of mass and inertias, joint
origins, axes, position / velocity / effort limits and damping (0.01 N·m·s;
the official ``friction`` is dropped: MultibodyPlant has no joint friction).
Left and right legs mirror in y, front and rear hips in x (the official values
follow exactly these mirror rules; thighs and calves are the same front and rear).

Differences from the official file, all without dynamic effect:
* visuals are primitives (boxes, cylinders, spheres) instead of the 83 MB of meshes;
* the trunk is the floating body (the official 1e-6 kg ``base`` link welded at the
  trunk origin is left out: its 1e-6 kg·m² inertia is below the cross-check tolerance);
* the sensor links (cameras, ultrasound, 1e-5 kg each, IMU 0.001 kg) are kept as welded
  links so the mass properties agree; their optical / laser-scan frames (massless) are not;
* collision shapes: trunk box, hip cylinders, thigh and calf boxes and foot spheres
  (radius 0.02 m) as in the official file; the rotor cylinders have none; all robot
  self-collisions are filtered (one collision filter group);
* legs are listed FL, FR, RL, RR (the order of the paper's point-foot model).

The motor rotors stay as bodies welded to their parents (0.089 kg each), so the mass
matrices agree with the official description; reflected rotor inertia is an option
of :func:`cimpc_drake.robots.go1.make_go1_plant` (off by default).
"""

from __future__ import annotations

from pathlib import Path

# ---------------------------------------------------------------- figures (official description, FR leg)
TRUNK = dict(mass=5.204, com=(0.0223, 0.002, -0.0005),
             inertia=(0.0168128557, -0.0002296769, -0.0002945293, 0.063009565, -4.18731e-05, 0.0716547275),
             box=(0.3762, 0.0935, 0.114))
IMU = dict(xyz=(-0.01592, -0.06659, -0.00617), mass=0.001, inertia=(1e-4, 0, 0, 1e-4, 0, 1e-4))
SENSORS = {  # name: position in the trunk frame; each 1e-5 kg, 1e-6 kg·m² (isotropic)
    "camera_face": (0.2785, 0.0125, 0.0167),
    "camera_chin": (0.2522, 0.0125, -0.0436),
    "camera_left": (-0.066, 0.082, -0.0176),
    "camera_right": (-0.041, -0.082, -0.0176),
    "camera_rearDown": (-0.0825, 0.0125, -0.04365),
    "ultraSound_left": (-0.0535, 0.0826, 0.00868),
    "ultraSound_right": (-0.0535, -0.0826, 0.00868),
    "ultraSound_face": (0.2747, 0.0, -0.0088),
}
HIP_XYZ = (0.1881, -0.04675, 0.0)  # FR hip joint in the trunk frame
HIP_ROTOR_XYZ = (0.11215, -0.04675, 0.0)
HIP = dict(mass=0.591, com=(-0.005657, 0.008752, -0.000102),
           inertia=(0.000334008405, 1.0826066e-05, 1.290732e-06, 0.000619101213, -1.643194e-06, 0.00040057614))
THIGH_XYZ = (0.0, -0.08, 0.0)  # thigh joint in the hip frame
THIGH_ROTOR_XYZ = (0.0, 0.00015, 0.0)
THIGH = dict(mass=0.92, com=(-0.003342, 0.018054, -0.033451),
             inertia=(0.004431760472, -5.7496807e-05, -0.000218457134, 0.004485671726, -0.000572001265,
                      0.000740309489))
CALF_XYZ = (0.0, 0.0, -0.213)  # calf joint in the thigh frame
CALF_ROTOR_XYZ = (0.0, 0.03235, 0.0)
CALF = dict(mass=0.135862, com=(0.006197, 0.001408, -0.116695),
            inertia=(0.001088793059, -2.55679e-07, 7.117814e-06, 0.001100428748, 2.077264e-06, 2.4787446e-05))
FOOT_XYZ = (0.0, 0.0, -0.213)  # foot centre in the calf frame
FOOT = dict(mass=0.06, inertia=(9.6e-06, 0, 0, 9.6e-06, 0, 9.6e-06), radius=0.02)
ROTOR_MASS = 0.089
ROTOR_AXIAL, ROTOR_RADIAL = 0.000111842, 5.9647e-05
LIMITS = {  # joint: (lower, upper, effort N·m, velocity rad/s)
    "hip": (-0.863, 0.863, 23.7, 30.1),
    "thigh": (-0.686, 4.501, 23.7, 30.1),
    "calf": (-2.818, -0.888, 35.55, 20.06),
}
DAMPING = 0.01
HIP_COLLISION = dict(length=0.04, radius=0.046, y=-0.08)  # FR; cylinder axis along y
THIGH_COLLISION = (0.213, 0.0245, 0.034)  # box, rotated pi/2 about y, centre z = -0.1065
CALF_COLLISION = (0.213, 0.016, 0.016)
LEGS = ("FL", "FR", "RL", "RR")

HALF_PI = 1.5707963267948966


def _f(v) -> str:
    return " ".join(repr(float(x)) if x != 0 else "0" for x in v)


def _inertial(mass, com, inertia) -> str:
    ixx, ixy, ixz, iyy, iyz, izz = inertia
    return (f'    <inertial>\n      <origin xyz="{_f(com)}" rpy="0 0 0"/>\n      <mass value="{mass!r}"/>\n'
            f'      <inertia ixx="{ixx!r}" ixy="{ixy!r}" ixz="{ixz!r}" iyy="{iyy!r}" iyz="{iyz!r}" izz="{izz!r}"/>\n'
            f'    </inertial>\n')


def _geom(kind, tag, xyz, rpy, shape, name=None, color=None) -> str:
    nm = f' name="{name}"' if name else ""
    mat = f'\n      <material name="{color}"/>' if color and kind == "visual" else ""
    return (f'    <{kind}{nm}>\n      <origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/>\n'
            f'      <geometry><{tag} {shape}/></geometry>{mat}\n    </{kind}>\n')


def _mirror(leg: str):
    """(sx, sy): x sign (front +1, rear -1) and y sign (left -1 relative to the FR figures)."""
    return (1.0 if leg[0] == "F" else -1.0), (1.0 if leg[1] == "R" else -1.0)


def _mirror_inertia(i, sx, sy):
    ixx, ixy, ixz, iyy, iyz, izz = i
    return (ixx, sx * sy * ixy, sx * ixz, iyy, sy * iyz, izz)


def _link(name, body: str) -> str:
    return f'  <link name="{name}">\n{body}  </link>\n'


def _fixed(name, parent, child, xyz) -> str:
    return (f'  <joint name="{name}" type="fixed">\n    <origin xyz="{_f(xyz)}" rpy="0 0 0"/>\n'
            f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n  </joint>\n')


def _revolute(name, parent, child, xyz, axis, kind) -> str:
    lo, hi, effort, vel = LIMITS[kind]
    return (f'  <joint name="{name}" type="revolute">\n    <origin xyz="{_f(xyz)}" rpy="0 0 0"/>\n'
            f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n    <axis xyz="{_f(axis)}"/>\n'
            f'    <dynamics damping="{DAMPING!r}"/>\n'
            f'    <limit lower="{lo!r}" upper="{hi!r}" effort="{effort!r}" velocity="{vel!r}"/>\n  </joint>\n')


def _rotor(name, axis: str) -> str:
    ax = {"x": ((ROTOR_AXIAL, 0, 0, ROTOR_RADIAL, 0, ROTOR_RADIAL), (0, HALF_PI, 0)),
          "y": ((ROTOR_RADIAL, 0, 0, ROTOR_AXIAL, 0, ROTOR_RADIAL), (HALF_PI, 0, 0))}[axis]
    body = _inertial(ROTOR_MASS, (0, 0, 0), ax[0])
    body += _geom("visual", "cylinder", (0, 0, 0), ax[1], 'length="0.02" radius="0.035"', color="dark")
    return _link(name, body)


def leg(leg: str) -> str:
    sx, sy = _mirror(leg)
    out = []
    hip_xyz = (sx * HIP_XYZ[0], sy * HIP_XYZ[1], 0.0)
    out.append(_revolute(f"{leg}_hip_joint", "trunk", f"{leg}_hip", hip_xyz, (1, 0, 0), "hip"))
    out.append(_fixed(f"{leg}_hip_rotor_joint", "trunk", f"{leg}_hip_rotor",
                      (sx * HIP_ROTOR_XYZ[0], sy * HIP_ROTOR_XYZ[1], 0.0)))
    hc = HIP["com"]
    body = _inertial(HIP["mass"], (sx * hc[0], sy * hc[1], hc[2]), _mirror_inertia(HIP["inertia"], sx, sy))
    body += _geom("visual", "cylinder", (0, sy * HIP_COLLISION["y"], 0), (HALF_PI, 0, 0),
                  f'length="{HIP_COLLISION["length"]}" radius="{HIP_COLLISION["radius"]}"', color="silver")
    body += _geom("visual", "box", (0, sy * HIP_COLLISION["y"] / 2, 0), (0, 0, 0),
                  'size="0.07 0.08 0.05"', color="silver")
    body += _geom("collision", "cylinder", (0, sy * HIP_COLLISION["y"], 0), (HALF_PI, 0, 0),
                  f'length="{HIP_COLLISION["length"]}" radius="{HIP_COLLISION["radius"]}"', name=f"{leg}_hip_collision")
    out.append(_link(f"{leg}_hip", body))
    out.append(_rotor(f"{leg}_hip_rotor", "x"))
    # thigh (not mirrored front/rear)
    out.append(_revolute(f"{leg}_thigh_joint", f"{leg}_hip", f"{leg}_thigh",
                         (0.0, sy * THIGH_XYZ[1], 0.0), (0, 1, 0), "thigh"))
    out.append(_fixed(f"{leg}_thigh_rotor_joint", f"{leg}_hip", f"{leg}_thigh_rotor",
                      (0.0, sy * THIGH_ROTOR_XYZ[1], 0.0)))
    tc = THIGH["com"]
    body = _inertial(THIGH["mass"], (tc[0], sy * tc[1], tc[2]), _mirror_inertia(THIGH["inertia"], 1.0, sy))
    size = 'size="{} {} {}"'.format(*THIGH_COLLISION)
    body += _geom("visual", "box", (0, 0, -0.1065), (0, HALF_PI, 0), size, color="silver")
    body += _geom("collision", "box", (0, 0, -0.1065), (0, HALF_PI, 0), size, name=f"{leg}_thigh_collision")
    out.append(_link(f"{leg}_thigh", body))
    out.append(_rotor(f"{leg}_thigh_rotor", "y"))
    # calf (identical on all four legs in the official description)
    out.append(_revolute(f"{leg}_calf_joint", f"{leg}_thigh", f"{leg}_calf", CALF_XYZ, (0, 1, 0), "calf"))
    out.append(_fixed(f"{leg}_calf_rotor_joint", f"{leg}_thigh", f"{leg}_calf_rotor",
                      (0.0, sy * CALF_ROTOR_XYZ[1], 0.0)))
    body = _inertial(CALF["mass"], CALF["com"], CALF["inertia"])
    size = 'size="{} {} {}"'.format(*CALF_COLLISION)
    body += _geom("visual", "box", (0, 0, -0.1065), (0, HALF_PI, 0), size, color="dark")
    body += _geom("collision", "box", (0, 0, -0.1065), (0, HALF_PI, 0), size, name=f"{leg}_calf_collision")
    out.append(_link(f"{leg}_calf", body))
    out.append(_rotor(f"{leg}_calf_rotor", "y"))
    out.append(_fixed(f"{leg}_foot_fixed", f"{leg}_calf", f"{leg}_foot", FOOT_XYZ))
    body = _inertial(FOOT["mass"], (0, 0, 0), FOOT["inertia"])
    r = f'radius="{FOOT["radius"]}"'
    body += _geom("visual", "sphere", (0, 0, 0), (0, 0, 0), r, color="dark")
    body += _geom("collision", "sphere", (0, 0, 0), (0, 0, 0), r, name=f"{leg}_foot")
    out.append(_link(f"{leg}_foot", body))
    for j in ("hip", "thigh", "calf"):
        out.append(f'  <transmission name="{leg}_{j}_tran">\n'
                   '    <type>transmission_interface/SimpleTransmission</type>\n'
                   f'    <joint name="{leg}_{j}_joint"/>\n'
                   f'    <actuator name="{leg}_{j}_motor"><mechanicalReduction>1</mechanicalReduction></actuator>\n'
                   '  </transmission>\n')
    return "".join(out)


def urdf() -> str:
    out = ['<?xml version="1.0"?>\n<!-- Generated by models/go1/generate.py: edit that file, not this one. -->\n',
           '<robot name="go1" xmlns:drake="http://drake.mit.edu">\n',
           '  <material name="silver"><color rgba="0.70 0.75 0.84 1"/></material>\n',
           '  <material name="dark"><color rgba="0.15 0.15 0.15 1"/></material>\n']
    body = _inertial(TRUNK["mass"], TRUNK["com"], TRUNK["inertia"])
    size = 'size="{} {} {}"'.format(*TRUNK["box"])
    body += _geom("visual", "box", (0, 0, 0), (0, 0, 0), size, color="silver")
    body += _geom("visual", "box", (0.2, 0, 0.0), (0, 0, 0), 'size="0.02 0.08 0.06"', color="dark")
    body += _geom("collision", "box", (0, 0, 0), (0, 0, 0), size, name="trunk_collision")
    out.append(_link("trunk", body))
    out.append(_fixed("imu_joint", "trunk", "imu_link", IMU["xyz"]))
    out.append(_link("imu_link", _inertial(IMU["mass"], (0, 0, 0), IMU["inertia"])))
    for name, xyz in SENSORS.items():
        out.append(_fixed(f"{name}_joint", "trunk", name, xyz))
        out.append(_link(name, _inertial(1e-5, (0, 0, 0), (1e-6, 0, 0, 1e-6, 0, 1e-6))))
    for lg in LEGS:
        out.append(leg(lg))
    members = ["trunk"] + [f"{lg}_{p}" for lg in LEGS for p in ("hip", "thigh", "calf", "foot")]
    out.append('  <drake:collision_filter_group name="go1_self">\n')
    out += [f'    <drake:member link="{m}"/>\n' for m in members]
    out.append('    <drake:ignored_collision_filter_group name="go1_self"/>\n  </drake:collision_filter_group>\n')
    out.append("</robot>\n")
    return "".join(out)


if __name__ == "__main__":
    path = Path(__file__).with_name("go1.urdf")
    path.write_text(urdf())
    print(f"wrote {path}")
