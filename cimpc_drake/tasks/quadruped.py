"""Planar quadruped task: a forward trot (reference ``quadruped_gait``).

Pair A = feet 1, 3 (rear and front), pair B = feet 2, 4: a trot of the planar model
(one rear and one front foot always down), the contact pattern of the published gait.
"""

from __future__ import annotations

import numpy as np

from cimpc_drake.planning.guesses import leg_ik, swing_profile
from cimpc_drake.planning.trajopt import MotionSpec, Stage, TrajOptOptions, Waypoint
from cimpc_drake.robots import get_robot
from cimpc_drake.robots import quadruped as qd

__all__ = ["quadruped_gait", "quadruped_gait_guess", "T", "STRIDE", "CLEARANCE", "SWING", "HIP_OFFSET"]

T = 60
STRIDE = 0.185  # m per cycle
CLEARANCE = 0.04  # m, apex of the swing arc in the guess
#: swing phases (configuration knots, first .. last) per foot (contact name)
SWING = {"foot_1": (33, 57), "foot_3": (33, 57), "foot_2": (3, 27), "foot_4": (3, 27)}
#: x of each leg's hip in the torso frame: legs 1, 2 at the rear hip, 3, 4 at the front hip
HIP_OFFSET = {"foot_1": 0.0, "foot_2": 0.0, "foot_3": 0.366, "foot_4": 0.366}
#: the (hip, knee) coordinates of the leg of each foot
LEG_JOINTS = {f"foot_{i}": (f"hip_{i}", f"knee_{i}") for i in range(1, 5)}


def quadruped_gait_guess(spec, model, motion: MotionSpec, *, swing=None, clearance: float = CLEARANCE,
                         height: float | None = None):
    """A trot at constant body speed: level torso at constant height moving ``stride`` per
    cycle; each foot stands still on the ground in stance (mid-stance under its hip) and
    swings ``stride`` forward in a low sine arc; joint angles by leg inverse kinematics."""
    swing = SWING if swing is None else swing
    T_, h = motion.T, motion.h
    stride = float(np.asarray(motion.stride)[motion.forward_index])
    q0 = np.array(spec.q_nominal, dtype=float)
    ix, iz, ip = spec.index("base_x"), spec.index("base_z"), spec.index("base_pitch")
    z = q0[iz] if height is None else height
    v = stride / (T_ * h)
    q = np.tile(q0, (T_ + 2, 1))
    for j in range(T_ + 2):
        xb = q0[ix] + v * j * h
        q[j, ix], q[j, iz], q[j, ip] = xb, z, 0.0
        for foot, (a, b) in swing.items():
            mid = (b - T_ + a) / 2.0  # mid-stance knot of the stance before the swing, under the hip
            x_foot0 = q0[ix] + HIP_OFFSET[foot] + v * mid * h
            s, lift = swing_profile(j, a, b, clearance)
            fx = x_foot0 + stride * s
            fz = qd.CONTACT_RADIUS + lift  # sphere centre
            dx, dz = fx - (xb + HIP_OFFSET[foot]), fz - z
            hip, knee = (spec.index(n) for n in LEG_JOINTS[foot])
            q[j, hip], q[j, knee] = leg_ik(dx, dz, 0.0, qd.THIGH_LENGTH, qd.CALF_LENGTH)
    return q


def quadruped_gait() -> MotionSpec:
    """The ``quadruped_gait`` motion: one trot cycle (T = 60 at the robot's h), periodic with a
    forward stride; feet on the ground in stance, clear of it mid-swing."""
    spec = get_robot("quadruped")
    h = spec.defaults.time_step
    ix = spec.index("base_x")
    stride = np.zeros(spec.nq)
    stride[ix] = STRIDE
    wps = []
    for foot, (a, b) in SWING.items():
        c = spec.contact_index(foot)
        # contact schedule: on the ground (gap 0) in stance, clear of it mid-swing
        stance = [(0, a)] + ([(b, T + 1)] if b <= T + 1 else [])
        for k0, k1 in stance:
            wps.append(Waypoint((k0, k1), "gap", c, upper=0.0))
        wps.append(Waypoint((a + 3, b - 3), "gap", c, lower=0.01))
    return MotionSpec(
        name="quadruped_gait",
        robot="quadruped",
        spec=spec,
        T=T,
        h=h,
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
        forward_index=ix,
        # IPOPT on the l1-penalised problem, then a longer SNOPT polish (300 major
        # iterations stop at a dynamics defect of 2e-6)
        options=TrajOptOptions(stages=(Stage(10.0, None, 300), Stage(1e3, None, 1000, fix_mode=True, solver="snopt"))),
        description=f"planar quadruped trot, {STRIDE} m per {T * h:.4g} s cycle (~0.2 m/s)",
    )
