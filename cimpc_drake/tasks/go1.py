"""Go1 reference motions on the point-foot planning model (issue 12 §4).

* ``go1_stand``: the nominal stand held (h = 0.05 s, 0.5 s, periodic).
* ``go1_trot``: trot in place, 0.8 s cycle at h = 0.05 s (Table V), periodic;
  the diagonal pairs (FL, RR) and (FR, RL) alternate, each 0.3 s in the air
  (6 knots) with a 4 cm apex clearance, two knots of four-foot support between.
* ``go1_wall_stand``: from the stand to standing on the hind feet with both front
  feet against a vertical wall in front of the robot, then holding (a
  :class:`~cimpc_drake.planning.segmented.SegmentedMotion` of rest-to-rest segments).
* ``go1_step``: both front feet onto a box step in front of the robot, right then
  left, then holding (segmented alike).

Every motion's task check is the Go1 leg feasibility (reachability within the
joint limits, knee bent backwards, joint torques within the effort limits) of
:func:`cimpc_drake.robots.go1_kinematics.leg_feasibility`.
"""

from __future__ import annotations

import math

import numpy as np

from cimpc_drake.planning.trajopt import MotionSpec, Stage, TrajOptOptions, Waypoint

__all__ = ["go1_motions", "go1_stand", "go1_trot", "leg_check", "TROT_T", "TROT_H"]

ROBOT = "go1_point_foot"
TROT_T, TROT_H = 16, 0.05
CLEARANCE = 0.04  # m, swing apex above the stance height
FORCE_BOUND = (60.0, 60.0, 150.0)  # N per leg: |f_x|, |f_y| and f_z in [-20, 150]


#: SNOPT for every stage: on these problems IPOPT's time goes to its sparse factorisation (SPRAL,
#: ~0.6 s per iteration for the 16-step trot), SNOPT's SQP is ~10x faster per iteration
SNOPT_SCHEDULE = TrajOptOptions(stages=(Stage(10.0, None, 400, solver="snopt"),
                                        Stage(1e3, None, 400, fix_mode=True, solver="snopt")))


def leg_check(ref, model) -> dict:
    """The Go1 leg feasibility of a point-foot reference (prefixed ``leg_``)."""
    from cimpc_drake.robots.go1_kinematics import leg_feasibility

    out = leg_feasibility(ref.q, ref.u, ref.h)
    return {f"leg_{k}": v for k, v in out.items()}


def _stand():
    from cimpc_drake.robots.go1_point_foot import stand_configuration

    return stand_configuration()


def _bounds(q0: np.ndarray, *, body_xy: float = 0.05, foot_xy: float = 0.08, foot_z: float = 0.25):
    """Box bounds on q around the stand keeping every foot near its hip (leg workspace)."""
    lo, hi = q0.copy(), q0.copy()
    lo[:2] -= body_xy
    hi[:2] += body_xy
    lo[2], hi[2] = 0.18, 0.36
    lo[3:6], hi[3:6] = -0.3, 0.3
    for k in range(4):
        i = 6 + 3 * k
        lo[i:i + 2] -= foot_xy
        hi[i:i + 2] += foot_xy
        lo[i + 2], hi[i + 2] = q0[i + 2] - 1e-3, q0[i + 2] + foot_z
    return lo, hi


def _force_bounds(scale: float = 1.0):
    fx, fy, fz = FORCE_BOUND
    return (np.tile([-fx, -fy, -20.0], 4) * scale, np.tile([fx, fy, fz], 4) * scale)


def _constant(spec, model, motion):
    return np.tile(_stand(), (motion.T + 2, 1))


def go1_stand() -> MotionSpec:
    """The nominal stand held for 0.5 s (periodic): the holding forces by the optimiser."""
    q0 = _stand()
    lo, hi = _bounds(q0)
    ul, uh = _force_bounds()
    return MotionSpec(
        name="go1_stand", robot=ROBOT, T=10, h=0.05, guess=_constant,
        q_start=np.tile(q0, (2, 1)), stride=np.zeros(18),
        waypoints=tuple(Waypoint((0, 11), "gap", c, upper=0.0) for c in range(4)),
        q_lower=lo, q_upper=hi, u_lower=ul, u_upper=uh, w_effort=1e-3, w_smooth=1e-4,
        terrain_name="flat", forward_index=0,
        options=SNOPT_SCHEDULE,
        description="Go1 standing at the nominal height (thigh 0.9, calf -1.8 rad), 0.5 s",
        checks=leg_check,
    )


def _trot_phase(k: int, T: int = TROT_T):
    """(airborne pair, swing progress in (0, 1)) at knot k, or (None, None) in four-foot support."""
    c = k % T
    half = T // 2
    pair = 0 if c < half else 1
    s = c - pair * half  # 0 .. half-1
    if 2 <= s <= half - 1:
        return pair, (s - 1) / (half - 1)
    return None, None


PAIRS = ((0, 3), (1, 2))  # (FL, RR) then (FR, RL)


def trot_guess(spec, model, motion):
    """The stand with the swing feet on a sine arc of height CLEARANCE."""
    q = np.tile(_stand(), (motion.T + 2, 1))
    for k in range(motion.T + 2):
        pair, s = _trot_phase(k, motion.T)
        if pair is not None:
            for f in PAIRS[pair]:
                q[k, 8 + 3 * f] += CLEARANCE * math.sin(math.pi * s)
    return q


def go1_trot() -> MotionSpec:
    """Trot in place: 0.8 s cycle, h = 0.05 s, diagonal pairs alternating (periodic)."""
    T = TROT_T
    q0 = _stand()
    lo, hi = _bounds(q0)
    ul, uh = _force_bounds()
    wps = []
    for k in range(T + 2):
        pair, s = _trot_phase(k, T)
        for p, feet in enumerate(PAIRS):
            for f in feet:
                if pair == p:  # airborne: the apex clear, lift-off and touch-down knots left free
                    if 0.3 <= s <= 0.7:
                        wps.append(Waypoint((k, k), "gap", f, lower=0.75 * CLEARANCE))
                    elif 0.2 < s < 0.8:
                        wps.append(Waypoint((k, k), "gap", f, lower=0.005))
                else:
                    wps.append(Waypoint((k, k), "gap", f, upper=0.0))
    return MotionSpec(
        name="go1_trot", robot=ROBOT, T=T, h=TROT_H, guess=trot_guess,
        q_start=None, stride=np.zeros(18), waypoints=tuple(wps),
        q_lower=lo, q_upper=hi, u_lower=ul, u_upper=uh, w_effort=1e-3, w_smooth=1e-4,
        terrain_name="flat", forward_index=0,
        options=SNOPT_SCHEDULE,
        description=f"Go1 trot in place, {T * TROT_H:g} s cycle, diagonal pairs, {CLEARANCE * 100:g} cm clearance",
        checks=leg_check,
    )


def go1_motions() -> list:
    """The Go1 motions for the registry (:mod:`cimpc_drake.planning.motions`)."""
    return [go1_stand(), go1_trot()]
