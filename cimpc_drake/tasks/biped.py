"""The planar biped's (Spring Flamingo) forward walk: hand-written guess and motion spec.

Registered as ``biped_walk`` in :mod:`cimpc_drake.tasks`.  A gait cycle
of T steps: leg 1 swings over ``SWING[0]`` (configuration knots), leg 2 half a cycle
later; both feet flat on the ground in stance (toe and heel in contact), double
support between the swings.  The walk is symmetric, so the optimiser solves half a
cycle with the leg swap :data:`LEG_SWAP` (a :class:`~cimpc_drake.planning.trajopt.Mirror`)
and stores the full cycle.
"""

from __future__ import annotations

import math

import numpy as np

from cimpc_drake.planning.guesses import leg_ik, swing_profile
from cimpc_drake.planning.trajopt import Mirror, MotionSpec, Stage, TrajOptOptions, Waypoint
from cimpc_drake.robots import biped as bp
from cimpc_drake.robots import get_robot

__all__ = ["biped_walk", "biped_walk_guess", "LEG_SWAP", "SWING", "STANCE_IMPULSE", "T", "STRIDE"]

T = 70
STRIDE = 0.224  # m per cycle: 0.2 m/s
CLEARANCE = 0.04  # m, apex of the swing arc in the guess
HEIGHT = 0.79  # m, hip height of the guess
#: swing phases (configuration knots, first .. last) of leg 1 and leg 2, half a cycle apart:
#: 26 of 70 steps scheduled in swing (stance 0.63, as the published flamingo gait's 0.61-0.63;
#: the optimised feet land two knots early: stance 0.69)
SWING = ((4, 30), (39, 65))
#: the leg swap: q = (x, z, theta, leg 1, leg 2), inputs (leg 1, leg 2), contacts (toe_1, heel_1, toe_2, heel_2)
def _leg_swap(names) -> tuple[int, ...]:
    """Permutation of ``names`` exchanging every ``*_1`` with its ``*_2`` (others fixed)."""
    def other(n):
        return n[:-1] + {"1": "2", "2": "1"}[n[-1]] if n[-2:] in ("_1", "_2") else n

    return tuple(names.index(other(n)) for n in names)


LEG_SWAP = Mirror(q=_leg_swap(bp.SPEC.position_names), u=_leg_swap(bp.SPEC.input_names),
                  contacts=_leg_swap(bp.SPEC.contact_names))
#: The walk is open-loop unstable (the torso pitches about the hips under feed-forward
#: torques; errors grow ~17/s), so its open-loop replay needs an exact simulator. The flat
#: feet's toe and heel friction is redundant (only the sum is determined), so the active-set
#: polish has no exact solution there; the simulator then continues the interior point to
#: complementarity 1e-11: one-step error ~3e-10, the replay follows the whole cycle (1.5 mm).
#: least normal impulse (N s per step) of every toe and heel in stance
STANCE_IMPULSE = 0.3
#: foot point under the hip at mid-stance (m ahead of the ankle): the middle of the flat foot
FOOT_CENTRE = 0.06


def biped_walk_guess(spec, model, motion: MotionSpec, *, swing=SWING, clearance: float = CLEARANCE,
                     height: float = HEIGHT) -> np.ndarray:
    """Walking at constant torso speed and height, torso upright: each foot flat and still on
    the ground in stance (its middle under the hip at mid-stance) and swung ``stride`` forward,
    flat, on a low sine arc; hip/knee angles by planar leg inverse kinematics, the ankle
    keeping the foot level (absolute foot angle pitch + hip + knee + ankle = 0)."""
    T, h = motion.T, motion.h
    stride = float(np.asarray(motion.stride)[motion.forward_index])
    q0 = np.array(spec.q_nominal, dtype=float)
    v = stride / (T * h)
    ix, iz, ip = spec.index("base_x"), spec.index("base_z"), spec.index("base_pitch")
    q = np.tile(q0, (T + 2, 1))
    for j in range(T + 2):
        xb = q0[ix] + v * j * h
        q[j, ix], q[j, iz], q[j, ip] = xb, height, 0.0
        for leg in range(2):
            a, b = swing[leg]
            mid = (b - T + a) / 2.0  # mid-stance knot of the stance before the swing
            x_ankle0 = q0[ix] + v * mid * h - FOOT_CENTRE
            s, lift = swing_profile(j, a, b, clearance)
            dx = x_ankle0 + stride * s - xb
            dz = bp.CONTACT_RADIUS + lift - height
            hip, knee = leg_ik(dx, dz, 0.0, bp.THIGH_LENGTH, bp.CALF_LENGTH)
            joints = [spec.index(f"{n}_{leg + 1}") for n in ("hip", "knee", "ankle")]
            q[j, joints] = hip, knee, -(hip + knee)
    return q


def biped_walk() -> MotionSpec:
    """The ``biped_walk`` motion: one full gait cycle, periodic with a forward stride."""
    spec = get_robot("biped")
    H = spec.defaults.time_step  # s (paper Table IV)
    ix = spec.index("base_x")
    stride = np.zeros(spec.nq)
    stride[ix] = STRIDE
    last = T // 2 + 1  # the solved half cycle's last knot (the rest is its mirror image)
    wps = []
    for leg, (a, b) in enumerate(SWING):
        for c in (spec.contact_index(f"toe_{leg + 1}"), spec.contact_index(f"heel_{leg + 1}")):
            # contact schedule: on the ground (gap 0) in stance, clear of it mid-swing
            for (k0, k1), lo, hi in (((0, a), -math.inf, 0.0), ((b, T + 1), -math.inf, 0.0),
                                     ((a + 3, b - 3), 0.01, math.inf)):
                if k0 <= last:
                    wps.append(Waypoint((k0, min(k1, last)), "gap", c, lower=lo, upper=hi))
            # ... and loaded in stance: a contact touching with zero force is a degenerate
            # complementarity pair the simulator resolves only to its tolerance (one-step
            # replay errors of 3e-4 in a solution with the toes resting unloaded)
            for k0, k1 in ((2, a), (b, T + 1)):
                if k0 <= last:
                    wps.append(Waypoint((k0, min(k1, last)), "normal", c, lower=STANCE_IMPULSE))
    return MotionSpec(
        name="biped_walk",
        robot="biped",
        spec=spec,
        T=T,
        h=H,
        guess=biped_walk_guess,
        q_start=None,
        stride=stride,
        waypoints=tuple(wps),
        # torso: forward range, hip height, a small pitch; joints: the SDF limits, but knees
        # bent by at least 0.4 rad (a nearly straight loaded knee buckles open loop: the
        # replay of an unconstrained solution, knees at -0.02, diverges 3x per step)
        q_lower=(-1.0, 0.6, -0.05) + (-1.0, -2.4, -0.6) * 2,
        q_upper=(1.5, 0.81, 0.05) + (1.8, -0.4, 1.4) * 2,
        u_lower=(-60.0,) * 6,
        u_upper=(60.0,) * 6,
        w_effort=1e-3,
        w_smooth=1e-5,
        terrain_name="flat",
        forward_index=ix,
        mirror=LEG_SWAP,
        options=TrajOptOptions(stages=(Stage(10.0, None, 300), Stage(1e3, None, 1000, fix_mode=True, solver="snopt"))),
        description=f"planar biped (Spring Flamingo) walking, {STRIDE} m per {T * H:.4g} s cycle (0.2 m/s)",
    )
