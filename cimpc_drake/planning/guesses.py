"""Hand-written initial guesses for trajectory optimisation (robot-agnostic helpers).

Every helper takes coordinate *indices* (or link lengths) as arguments and
knows no robot: the task modules (:mod:`cimpc_drake.tasks`) look the indices
up by name in the robot's ``position_names`` and pass them in.  A guess is a
(T + 2, nq) configuration array (knot 1 is time 0; ``q_0 = q_1``: at rest).
"""

from __future__ import annotations

import math

import numpy as np

from cimpc_drake.constants import GRAVITY

__all__ = ["constant_guess", "hop_guess", "leg_ik", "rest_to_rest_hop_guess", "smoothstep", "swing_profile"]


def constant_guess(spec, model, motion):
    """The nominal configuration held over the horizon."""
    return np.tile(np.asarray(spec.q_nominal, dtype=float), (motion.T + 2, 1))


def hop_guess(spec, model, motion, *, push_steps: int, land_steps: int, stride: float = 0.0,
              leg_index: int, height_index: int, forward_index: int):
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


def smoothstep(s: float) -> float:
    """The quintic smoothstep on [0, 1] (zero first and second derivatives at both ends)."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def rest_to_rest_hop_guess(spec, model, motion, *, push_steps: int, flight_steps: int, crouch: float,
                           retract: float = 0.0, leg_index: int, height_index: int, pitch_index: int,
                           forward_index: int) -> np.ndarray:
    """A hop from the rest pair ``motion.q_start`` to the rest pair ``motion.q_goal``.

    Push (foot fixed, leg extending by ``crouch``, accelerating body), a ballistic flight
    of ``flight_steps`` between the two raised configurations (forward position linear,
    pitch by a smoothstep from start to goal, leg shortened by ``retract`` mid-flight),
    a mirrored landing onto the goal foot position, then rest at the goal.
    """
    T, h = motion.T, motion.h
    qs = np.asarray(motion.q_start, dtype=float).reshape(2, -1)[1]
    qg = np.asarray(motion.q_goal, dtype=float).reshape(2, -1)[0]
    tp, tf = push_steps * h, flight_steps * h
    foot_s = qs[height_index] - qs[leg_index] * math.cos(qs[pitch_index])
    foot_g = qg[height_index] - qg[leg_index] * math.cos(qg[pitch_index])
    zt, zl = qs[height_index] + crouch, qg[height_index] + crouch  # takeoff, touchdown
    vz = (zl - zt) / tf + GRAVITY * tf / 2
    q = np.tile(qg, (T + 2, 1))
    for j in range(T + 2):
        t = (j - 1) * h  # knot 1 is time 0 (q_0 = q_1: at rest)
        row = q[j]
        if t <= tp:
            row[:] = qs
            row[height_index] = qs[height_index] + crouch * smoothstep(max(t, 0.0) / tp)
            row[leg_index] = row[height_index] - foot_s
        elif t <= tp + tf:
            s = (t - tp) / tf
            row[forward_index] = qs[forward_index] + (qg[forward_index] - qs[forward_index]) * s
            row[height_index] = zt + vz * (t - tp) - 0.5 * GRAVITY * (t - tp) ** 2
            row[pitch_index] = qs[pitch_index] + (qg[pitch_index] - qs[pitch_index]) * smoothstep(s)
            r0, r1 = qs[leg_index] + crouch, qg[leg_index] + crouch
            row[leg_index] = r0 + (r1 - r0) * s - retract * math.sin(math.pi * s)
        else:
            s = min((t - tp - tf) / tp, 1.0)  # mirrored landing over the push time
            row[height_index] = qg[height_index] + crouch * (1.0 - smoothstep(s))
            row[leg_index] = row[height_index] - foot_g
    return q


def leg_ik(dx: float, dz: float, pitch: float, thigh: float, calf: float):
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
