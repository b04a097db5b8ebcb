"""Registry of the reference motions the project generates and ships.

Each entry is a :class:`~cimpc_drake.planning.trajopt.MotionSpec`: robot, horizon,
task constraints, cost weights, the solver schedule and a hand-written
initial guess.  The shipped files live in ``models/references/<name>.npz``
(package data ``cimpc_drake.models``) and are regenerated with
``cimpc reference generate NAME``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cimpc_drake.planning.reference import Reference
from cimpc_drake.planning.trajopt import MotionSpec, Stage, TrajOptOptions, Waypoint

__all__ = ["MOTIONS", "motion_names", "get_motion", "reference_path", "load_reference", "references_dir"]

GRAVITY = 9.81


# ----------------------------------------------------------------------------- hand-written guesses
def hop_guess(spec, model, motion: MotionSpec, *, push_steps: int, land_steps: int, stride: float = 0.0,
              leg_index: int = 3, height_index: int = 1, forward_index: int = 0):
    """A vertical hop for a body-plus-prismatic-leg robot: rest, push off with constant
    acceleration for ``push_steps``, a ballistic flight, a mirrored landing back to rest.

    The body moves ``stride`` forward during the flight; the foot stays on the
    ground in stance (leg vertical), the leg length is frozen in flight.
    """
    T, h = motion.T, motion.h
    q0 = np.array(spec.q_nominal, dtype=float)
    n_flight = T - push_steps - land_steps
    tf = n_flight * h
    v0 = GRAVITY * tf / 2  # takeoff speed of a symmetric ballistic flight
    tp = push_steps * h
    a = v0 / tp
    zt = q0[height_index] + 0.5 * a * tp**2  # takeoff height
    q = np.tile(q0, (T + 2, 1))
    for j in range(T + 2):
        t = (j - 1) * h  # configuration 1 is time 0 (q_0 = q_1: at rest)
        if t <= 0:
            z, x = q0[height_index], 0.0
        elif t <= tp:
            z, x = q0[height_index] + 0.5 * a * t**2, 0.0
        elif t <= tp + tf:
            s = t - tp
            z, x = zt + v0 * s - 0.5 * GRAVITY * s**2, stride * s / tf
        else:
            s = min(T * h - t, tp)  # mirrored landing
            z, x = q0[height_index] + 0.5 * a * max(s, 0.0) ** 2, stride
        q[j, height_index] = z
        q[j, forward_index] = q0[forward_index] + x
        q[j, leg_index] = min(z, zt) - (q0[height_index] - q0[leg_index])
    return q


def _hopper_guess(push, land, stride=0.0, **indices):
    """hop_guess with fixed phases; ``indices``: its leg/height/forward coordinate indices."""
    def guess(spec, model, motion):
        return hop_guess(spec, model, motion, push_steps=push, land_steps=land, stride=stride, **indices)

    return guess


def _hop_waypoints(T: int, push: int, land: int) -> tuple[Waypoint, ...]:
    """A flight phase over the middle of the cycle with a 0.2 m apex clearance (foot = contact 0)."""
    return (
        Waypoint((push + 8, T - land - 8), "gap", 0, lower=0.02),
        Waypoint((push + 1 + (T - push - land) // 2,) * 2, "gap", 0, lower=0.2),
    )


def _hopper_motion(name: str, stride: float, description: str) -> MotionSpec:
    from cimpc_drake.robots import get_robot

    spec = get_robot("hopper")
    q0 = np.array(spec.q_nominal)
    T = 92
    push, land = 12, 24
    return MotionSpec(
        name=name,
        robot="hopper",
        T=T,
        h=0.01,
        guess=_hopper_guess(push, land, stride),
        q_start=np.tile(q0, (2, 1)),
        stride=(stride, 0.0, 0.0, 0.0),
        waypoints=_hop_waypoints(T, push, land),
        q_lower=(-1.0, 0.2, -0.6, 0.3),
        q_upper=(1.0, 2.0, 0.6, 0.9),
        u_lower=(-50.0, -300.0),
        u_upper=(50.0, 300.0),
        w_effort=(1e-2, 1e-3),
        w_smooth=(1e-4, 1e-4, 1e-4, 1e-4),
        terrain_name="flat",
        forward_index=0,
        options=TrajOptOptions(),
        description=description,
    )


def _hopper3d_forward() -> MotionSpec:
    """The 3-D hopper hopping forward along x: the planar hopper's schedule (T = 92,
    h = 0.01 s, Table IV; push 12, land 24 steps, same flight waypoints) on the
    7-dof model with 4 friction directions; y, yaw and roll are free and periodic."""
    from cimpc_drake.robots import get_robot

    spec = get_robot("hopper3d")
    names = spec.position_names
    q0 = np.array(spec.q_nominal)
    T, push, land, stride = 92, 12, 24, 0.1
    s = np.zeros(len(q0))
    s[names.index("base_x")] = stride
    idx = dict(leg_index=names.index("leg_extension"), height_index=names.index("base_z"),
               forward_index=names.index("base_x"))
    return MotionSpec(
        name="hopper3d_forward",
        robot="hopper3d",
        T=T,
        h=0.01,
        guess=_hopper_guess(push, land, stride, **idx),
        q_start=np.tile(q0, (2, 1)),
        stride=s,
        waypoints=_hop_waypoints(T, push, land),
        #        x     y     z    yaw   pitch  roll   r
        q_lower=(-1.0, -0.5, 0.2, -0.6, -0.6, -0.6, 0.3),
        q_upper=(1.0, 0.5, 2.0, 0.6, 0.6, 0.6, 0.9),
        u_lower=(-50.0, -50.0, -300.0),
        u_upper=(50.0, 50.0, 300.0),
        w_effort=(1e-2, 1e-2, 1e-3),
        w_smooth=1e-4,
        terrain_name="flat",
        forward_index=idx["forward_index"],
        options=TrajOptOptions(),
        description=f"3-D hopper hopping forward along x, {stride} m per {T * 0.01:.2f} s cycle",
    )


def _constant_guess(spec, model, motion):
    """The nominal configuration held over the horizon."""
    return np.tile(np.asarray(spec.q_nominal, dtype=float), (motion.T + 2, 1))


def _pushbot_upright() -> MotionSpec:
    """Pushbot upright, arm centred, no contact (Reference.constant style): an
    equilibrium, so no optimisation (an empty stage schedule; the impulses are the
    least-squares fit of the guess, all zero)."""
    from cimpc_drake.robots import get_robot

    q0 = np.array(get_robot("pushbot").q_nominal, dtype=float)
    return MotionSpec(
        name="pushbot_upright",
        robot="pushbot",
        T=50,
        h=0.04,
        guess=_constant_guess,
        q_start=np.tile(q0, (2, 1)),
        stride=np.zeros(q0.shape[0]),
        w_effort=1.0,
        terrain_name="walls",
        forward_index=0,
        options=TrajOptOptions(stages=()),
        description="pushbot upright, arm centred, no contact (constant, 2 s)",
    )


# ----------------------------------------------------------------------------- planar quadruped gait
_QUAD_T = 60
_QUAD_H = 0.015625
_QUAD_STRIDE = 0.185
_QUAD_CLEARANCE = 0.04  # m, apex of the swing arc in the guess
# swing phases (configuration knots, first .. last): pair A = feet 1, 3 (rear and front),
# pair B = feet 2, 4 -- a trot of the planar model (one rear and one front foot always down),
# the contact pattern of the published gait.
_QUAD_SWING = {0: (33, 57), 2: (33, 57), 1: (3, 27), 3: (3, 27)}


def _leg_ik(dx: float, dz: float, pitch: float, thigh: float, calf: float):
    """(hip, knee) of a planar leg placing the foot at (dx, dz) from the hip (world axes),
    knee pointing backwards (knee < 0). Absolute link angles are pitch + hip (thigh) and
    pitch + hip + knee (calf); a link at absolute angle a points along (−sin a, −cos a)."""
    r = math.hypot(dx, dz)
    r = min(r, 0.999 * (thigh + calf))
    c = (r**2 - thigh**2 - calf**2) / (2 * thigh * calf)
    knee = -math.acos(max(-1.0, min(1.0, c)))
    # direction of the foot from the hip (absolute angle), corrected for unequal links
    alpha = math.atan2(-dx, -dz)
    off = math.atan2(calf * math.sin(knee), thigh + calf * math.cos(knee))
    return alpha - off - pitch, knee


def swing_profile(j: int, a: int, b: int, clearance: float) -> tuple[float, float]:
    """(progress s in [0, 1], lift) of a foot swinging over knots a .. b at knot j: a cycloid
    in the forward direction (zero velocity at both ends) and a sin² arc of apex ``clearance``."""
    if j <= a:
        return 0.0, 0.0
    if j >= b:
        return 1.0, 0.0
    tau = (j - a) / (b - a)
    return tau - math.sin(2 * math.pi * tau) / (2 * math.pi), clearance * math.sin(math.pi * tau) ** 2


def quadruped_gait_guess(spec, model, motion: MotionSpec, *, swing=None, clearance: float = _QUAD_CLEARANCE,
                         height: float | None = None):
    """A trot at constant body speed: level torso at constant height moving ``stride`` per
    cycle; each foot stands still on the ground in stance (mid-stance under its hip) and
    swings ``stride`` forward in a low sine arc; joint angles by leg inverse kinematics."""
    from cimpc_drake.robots import quadruped as qd

    swing = _QUAD_SWING if swing is None else swing
    T, h = motion.T, motion.h
    stride = float(np.asarray(motion.stride)[motion.forward_index])
    q0 = np.array(spec.q_nominal, dtype=float)
    z = q0[1] if height is None else height
    v = stride / (T * h)
    hip_off = (0.0, 0.0, 0.366, 0.366)  # legs 1, 2 at the rear hip, 3, 4 at the front hip
    q = np.tile(q0, (T + 2, 1))
    for j in range(T + 2):
        xb = q0[0] + v * j * h
        q[j, 0], q[j, 1], q[j, 2] = xb, z, 0.0
        for leg in range(4):
            a, b = swing[leg]
            # mid-stance (knot) of the stance before the swing, under the hip
            mid = (b - T + a) / 2.0
            x_foot0 = q0[0] + hip_off[leg] + v * mid * h
            s, lift = swing_profile(j, a, b, clearance)
            fx = x_foot0 + stride * s
            fz = qd.CONTACT_RADIUS + lift  # sphere centre
            dx, dz = fx - (xb + hip_off[leg]), fz - z
            q[j, 3 + 2 * leg], q[j, 4 + 2 * leg] = _leg_ik(dx, dz, 0.0, qd.THIGH_LENGTH, qd.CALF_LENGTH)
    return q


def _quadruped_gait() -> MotionSpec:
    from cimpc_drake.robots import get_robot

    spec = get_robot("quadruped")
    nq = len(spec.q_nominal)
    T = _QUAD_T
    stride = np.zeros(nq)
    stride[0] = _QUAD_STRIDE
    wps = []
    for leg, (a, b) in _QUAD_SWING.items():
        # contact schedule: on the ground (gap 0) in stance, clear of it mid-swing
        stance = [(0, a)] + ([(b, T + 1)] if b <= T + 1 else [])
        for k0, k1 in stance:
            wps.append(Waypoint((k0, k1), "gap", leg, upper=0.0))
        wps.append(Waypoint((a + 3, b - 3), "gap", leg, lower=0.01))
    return MotionSpec(
        name="quadruped_gait",
        robot="quadruped",
        T=T,
        h=_QUAD_H,
        guess=quadruped_gait_guess,
        q_start=None,
        stride=stride,
        waypoints=tuple(wps),
        q_lower=(-1.0, 0.2, -0.5) + (-0.8, -2.7) * 4,
        q_upper=(1.0, 0.4, 0.5) + (2.4, -0.3) * 4,
        u_lower=(-40.0,) * 8,
        u_upper=(40.0,) * 8,
        w_effort=1e-3,
        w_smooth=1e-5,
        terrain_name="flat",
        forward_index=0,
        # IPOPT on the l1-penalised problem, then a longer SNOPT polish (300 major
        # iterations stop at a dynamics defect of 2e-6)
        options=TrajOptOptions(stages=(Stage(10.0, None, 300), Stage(1e3, None, 1000, fix_mode=True, solver="snopt"))),
        description=f"planar quadruped trot, {_QUAD_STRIDE} m per {T * _QUAD_H:.4g} s cycle (~0.2 m/s)",
    )


def _biped_walk() -> MotionSpec:
    from cimpc_drake.planning.biped_walk import biped_walk

    return biped_walk()


def _registry() -> dict[str, MotionSpec]:
    from cimpc_drake.planning.parkour import hopper_parkour  # a SegmentedMotion (stitched rest-to-rest segments)

    motions = [
        _pushbot_upright(),
        _hopper_motion("hopper_in_place", 0.0, "planar hopper hopping in place, 0.92 s per hop"),
        _hopper_motion("hopper_forward", 0.1, "planar hopper hopping forward 0.1 m per 0.92 s cycle"),
        _hopper3d_forward(),
        _quadruped_gait(),
        _biped_walk(),
        hopper_parkour(),
    ]
    from cimpc_drake.tasks.go1 import go1_motions  # Go1 point-foot references (issue 12)

    motions += go1_motions()
    return {m.name: m for m in motions}


MOTIONS: dict[str, MotionSpec] = _registry()


def motion_names() -> tuple[str, ...]:
    return tuple(MOTIONS)


def get_motion(name: str) -> MotionSpec:
    """The registered motion ``name`` (ValueError naming the known ones otherwise)."""
    try:
        return MOTIONS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown reference {name!r}; known references: {', '.join(MOTIONS)}") from None


def references_dir() -> Path:
    from cimpc_drake.resources import models_dir

    return models_dir() / "references"


def reference_path(name: str) -> Path:
    """File of the shipped reference ``name``."""
    get_motion(name)
    return references_dir() / f"{name}.npz"


def load_reference(name: str) -> Reference:
    """The shipped reference ``name``, validated for its robot."""
    m = get_motion(name)
    path = reference_path(name)
    if not path.is_file():
        raise ValueError(f"reference {name!r} has no shipped file ({path}); run `cimpc reference generate {name}`")
    return Reference.load(path, robot=m.robot)
