"""Go1 reference motions on the point-foot planning model (issue 12 §4).

* ``go1_stand``: the nominal stand held (h = 0.05 s, 0.5 s, periodic).
* ``go1_trot``: trot in place, 0.8 s cycle at h = 0.05 s (Table V), periodic;
  the diagonal pairs (FL, RR) and (FR, RL) alternate, each 0.3 s in the air
  (6 knots) with a 4 cm apex clearance, two knots of four-foot support between.
* ``go1_wall_stand``: from the stand to standing on the hind feet with both front
  feet against a vertical wall in front of the robot, then holding: a
  :class:`~cimpc_drake.planning.segmented.SegmentedMotion` of rest-to-rest segments
  (rear up on four feet; FL to the wall; FR to the wall; hold), every segment
  starting and ending in a static pose (:data:`WALL_BODY`), so each is a short,
  quasi-static program (~40 s CPU in all). One program over the whole motion with
  both front feet lifted together cannot be quasi-static: with only the hind feet
  down, the CoM is ahead of them and the robot must rear up ballistically, a contact
  mode far from any hand-written guess.
* ``go1_step``: both front feet onto a box step in front of the robot, right then
  left, then holding (one program).

Every motion's task check is the Go1 leg feasibility (reachability within the
joint limits, knee bent backwards, joint torques within the effort limits) of
:func:`cimpc_drake.robots.go1_kinematics.leg_feasibility`.
"""

from __future__ import annotations

import math

import numpy as np

from cimpc_drake.planning.trajopt import MotionSpec, Stage, TrajOptOptions, Waypoint
from cimpc_drake.robots import get_robot

__all__ = ["go1_motions", "go1_stand", "go1_trot", "go1_step", "go1_wall_stand", "leg_check", "wall_check",
           "TROT_T", "TROT_H"]

ROBOT = "go1_point_foot"
TROT_T, TROT_H = 16, 0.05
CLEARANCE = 0.04  # m, swing apex above the stance height
FORCE_BOUND = (60.0, 60.0, 150.0)  # N per leg: |f_x|, |f_y| and f_z in [-20, 150]


#: SNOPT for every stage: on these problems IPOPT's time goes to its sparse factorisation (SPRAL,
#: ~0.6 s per iteration for the 16-step trot), SNOPT's SQP is ~10x faster per iteration
SNOPT_SCHEDULE = TrajOptOptions(stages=(Stage(10.0, None, 300, solver="snopt"),
                                        Stage(1e3, None, 300, solver="snopt"),
                                        Stage(1e3, None, 300, fix_mode=True, solver="snopt")))


def leg_check(ref, model) -> dict:
    """The Go1 leg feasibility of a point-foot reference (prefixed ``leg_``)."""
    from cimpc_drake.robots.go1_kinematics import leg_feasibility

    out = leg_feasibility(ref.q, ref.u, ref.h)
    return {f"leg_{k}": v for k, v in out.items()}


def _stand():
    from cimpc_drake.robots.go1_point_foot import stand_configuration

    return stand_configuration()


def _bounds(q0: np.ndarray, *, body_xy: float = 0.03, foot_xy: float = 0.08, foot_z: float = 0.25,
            angle: float = 0.1):
    """Box bounds on q around the stand keeping every foot near its hip (leg workspace): body
    within ``body_xy`` and 0.22 .. 0.32 m high, Euler angles within ±``angle``."""
    lo, hi = q0.copy(), q0.copy()
    lo[:2] -= body_xy
    hi[:2] += body_xy
    lo[2], hi[2] = 0.22, 0.32
    lo[3:6], hi[3:6] = -angle, angle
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
        name="go1_stand", robot=ROBOT, spec=get_robot(ROBOT), T=10, h=0.05, guess=_constant,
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
        name="go1_trot", robot=ROBOT, spec=get_robot(ROBOT), T=T, h=TROT_H, guess=trot_guess,
        q_start=None, stride=np.zeros(18), waypoints=tuple(wps),
        q_lower=lo, q_upper=hi, u_lower=ul, u_upper=uh, w_effort=1e-3, w_smooth=1e-4,
        terrain_name="flat", forward_index=0,
        options=SNOPT_SCHEDULE,
        description=f"Go1 trot in place, {T * TROT_H:g} s cycle, diagonal pairs, {CLEARANCE * 100:g} cm clearance",
        checks=leg_check,
    )


# ----------------------------------------------------------------------------- step onto a box
STEP_T, STEP_H = 60, 0.05
STEP_X, STEP_HEIGHT = 0.32, 0.1  # box edge (m) and height: the front feet land at x = 0.40
STEP_FOOT_X = 0.40
#: (first, last) knots of each phase
STEP_PHASES = dict(shift1=(2, 10), swing_FR=(12, 22), shift2=(24, 32), swing_FL=(34, 44), rise=(46, 56))


def _smooth(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def step_keyframes():
    """Body offsets (x, y, z, pitch) after each phase and the final configuration."""
    q0 = _stand()
    body = {"start": (0.0, 0.0, 0.0, 0.0), "shift1": (-0.02, 0.03, 0.0, 0.0), "swing_FR": (-0.02, 0.03, 0.0, 0.0),
            "shift2": (-0.02, -0.03, 0.0, 0.0), "swing_FL": (-0.02, -0.03, 0.0, 0.0), "rise": (0.05, 0.0, 0.05, -0.15)}
    q_end = q0.copy()
    dx, dy, dz, pitch = body["rise"]
    q_end[0] += dx
    q_end[1] += dy
    q_end[2] += dz
    q_end[4] = pitch
    for f in (0, 1):  # FL, FR on the box
        q_end[6 + 3 * f] = STEP_FOOT_X
        q_end[8 + 3 * f] = STEP_HEIGHT + q0[8]
    return q0, body, q_end


def step_guess(spec, model, motion):
    """Body shifts and the two front-foot arcs (apex 0.08 m above the box top) of :data:`STEP_PHASES`."""
    q0, body, q_end = step_keyframes()
    T = motion.T
    q = np.tile(q0, (T + 2, 1))
    order = ["shift1", "swing_FR", "shift2", "swing_FL", "rise"]
    for k in range(T + 2):
        prev = body["start"]
        cur = np.array(prev, float)
        for ph in order:
            a, b = STEP_PHASES[ph]
            s = _smooth((k - a) / (b - a))
            cur = np.array(prev, float) + s * (np.array(body[ph]) - np.array(prev))
            if k <= b:
                break
            prev = body[ph]
        q[k, [0, 1, 2, 4]] += cur[:3].tolist() + [0.0]
        q[k, 4] = cur[3]
        for f, ph in ((1, "swing_FR"), (0, "swing_FL")):
            a, b = STEP_PHASES[ph]
            s = min(max((k - a) / (b - a), 0.0), 1.0)
            i = 6 + 3 * f
            q[k, i] = q0[i] + _smooth(s) * (STEP_FOOT_X - q0[i])
            q[k, i + 2] = q0[i + 2] + _smooth(s) * STEP_HEIGHT + (0.08 + 0.5 * STEP_HEIGHT) * math.sin(math.pi * s)
    q[-2:] = q_end
    return q


def go1_step() -> MotionSpec:
    """Both front feet onto a 0.1 m box step 0.13 m ahead of them, right then left, then holding."""
    from cimpc_drake.robots.go1_point_foot import make_terrain

    q0, _, q_end = step_keyframes()
    T = STEP_T
    lo, hi = _bounds(q0)
    lo[0], hi[0] = -0.1, 0.15
    lo[2], hi[2] = 0.22, 0.34  # body height and pitch bounded so the hind legs stay bent
    lo[4], hi[4] = -0.2, 0.1
    for f in (0, 1):
        lo[6 + 3 * f], hi[6 + 3 * f] = 0.1, 0.45
        hi[8 + 3 * f] = 0.25
    ul, uh = _force_bounds()
    wps = []
    for f, ph in ((1, "swing_FR"), (0, "swing_FL")):
        a, b = STEP_PHASES[ph]
        wps.append(Waypoint((0, a), "gap", f, upper=0.0))
        wps.append(Waypoint((b, T + 1), "gap", f, upper=0.0))
        wps.append(Waypoint((a + 3, b - 3), "gap", f, lower=0.03))
    for f in (2, 3):
        wps.append(Waypoint((0, T + 1), "gap", f, upper=0.0))
    # the front knees clear the box (found on the full Go1, issue 14): with a front foot on the box and
    # the body crouched (below 0.30 m) or level, the knee-backward calf cuts through the box's front edge
    k_fr = STEP_PHASES["swing_FR"][1] - 2
    wps.append(Waypoint((k_fr, T + 1), "q", 2, lower=0.30))
    wps.append(Waypoint((k_fr, T + 1), "q", 4, upper=-0.1))
    return MotionSpec(
        name="go1_step", robot=ROBOT, spec=get_robot(ROBOT), T=T, h=STEP_H, guess=step_guess,
        q_start=np.tile(q0, (2, 1)), q_goal=np.tile(q_end, (2, 1)), waypoints=tuple(wps),
        q_lower=lo, q_upper=hi, u_lower=ul, u_upper=uh, w_effort=1e-3, w_smooth=1e-4,
        terrain=lambda: make_terrain("step", step_x=STEP_X, step_height=STEP_HEIGHT), terrain_name="step",
        forward_index=0, options=SNOPT_SCHEDULE,
        description=f"Go1 front feet onto a {STEP_HEIGHT:g} m box step (right, then left), {T * STEP_H:g} s",
        checks=leg_check,
    )


# ----------------------------------------------------------------------------- wall stand
WALL_H = 0.05
WALL_X = 0.45  # wall face (m); a front foot centre touches it at x = WALL_X - foot radius = 0.43
WALL_FOOT_Z = 0.32  # height of the front feet on the wall
#: the body pose the robot rears to (offsets from the stand: x, CoM height, pitch; nose up) and keeps
#: while each front foot moves to the wall: a static pose on every support of the motion (four feet;
#: FR + hind feet; FL on the wall + FR + hind feet; FL on the wall + hind feet; both front feet on the
#: wall + hind feet), every leg within its joint limits and below 0.5 of its effort limits
WALL_BODY = (-0.04, 0.30, -0.35)
#: (segment, steps): rear up on four feet, FL to the wall, FR to the wall, hold
WALL_SEGMENTS = (("rear", 12), ("FL_to_wall", 14), ("FR_to_wall", 14), ("hold", 6))
WALL_SWING = (3, 11)  # lift-off and wall-contact knots of a swing segment (14 steps)


def wall_keyframes():
    """The rest configurations between the segments: stand, reared, FL on the wall, both on the wall."""
    from cimpc_drake.robots.go1_point_foot import go1_params

    q0 = _stand()
    qa = q0.copy()
    qa[0] += WALL_BODY[0]
    qa[2], qa[4] = WALL_BODY[1], WALL_BODY[2]
    x_foot = WALL_X - go1_params().params.foot_radius
    qb = qa.copy()
    qb[6], qb[8] = x_foot, WALL_FOOT_Z  # FL
    qc = qb.copy()
    qc[9], qc[11] = x_foot, WALL_FOOT_Z  # FR
    return q0, qa, qb, qc


def _wall_rear_guess(spec, model, motion):
    """The body moves smoothly from the stand to the reared pose, the feet stay."""
    q0, qa, _, _ = wall_keyframes()
    T = motion.T
    q = np.empty((T + 2, 18))
    for k in range(T + 2):
        q[k] = q0 + _smooth((k - 1) / (T - 1)) * (qa - q0)
    return q


def _wall_swing_guess(foot: int, start, goal):
    """One front foot on an arc (up first, then forward) from ``start`` to ``goal``, the rest still."""
    a, b = WALL_SWING

    def guess(spec, model, motion):
        q = np.tile(start, (motion.T + 2, 1))
        i = 6 + 3 * foot
        for k in range(motion.T + 2):
            s = min(max((k - a) / (b - a), 0.0), 1.0)
            rise = _smooth(min(1.0, 1.5 * s))  # the height first, the wall last
            q[k, i] = start[i] + _smooth(s) ** 2 * (goal[i] - start[i])
            q[k, i + 2] = start[i + 2] + rise * (goal[i + 2] - start[i + 2]) + 0.04 * math.sin(math.pi * s)
        q[-2:] = goal
        return q

    return guess


def _wall_hold_guess(spec, model, motion):
    return np.tile(wall_keyframes()[3], (motion.T + 2, 1))


def wall_check(ref, model) -> dict:
    """Task checks of the wall stand: the hind feet loaded on the ground at every step, and at the end
    both front feet on the wall (gap ≤ 1 mm, loaded) and off the ground (gap ≥ 5 cm); plus
    :func:`leg_check`."""
    out = leg_check(ref, model)
    names = list(model.contact_names)
    hind = [names.index(f"{f}_ground") for f in ("RL", "RR")]
    front_wall = [names.index(f"{f}_wall") for f in ("FL", "FR")]
    front_ground = [names.index(f"{f}_ground") for f in ("FL", "FR")]
    phi = np.array([model.evaluate(q).phi for q in ref.q])  # (T + 2, nc)
    end = slice(ref.T - WALL_SEGMENTS[-1][1] + 2, ref.T + 2)  # the hold
    out["hind_feet_on_ground"] = bool(np.all(np.abs(phi[:, hind]) <= 1e-3) and np.all(ref.gamma[:, hind] > 0))
    out["front_feet_on_wall"] = bool(np.all(np.abs(phi[end][:, front_wall]) <= 1e-3)
                                     and np.all(ref.gamma[end.start - 2:, front_wall] > 0)
                                     and np.all(phi[end][:, front_ground] >= 0.05))
    out["front_feet_wall_force_n"] = [float(x) for x in ref.gamma[-1, front_wall] / ref.h]
    return out


def go1_wall_stand():
    """From the stand to standing on the hind feet with both front feet against a wall ahead, holding:
    a :class:`~cimpc_drake.planning.segmented.SegmentedMotion` of rest-to-rest segments (rear up on
    four feet, FL to the wall, FR to the wall, hold), each a short program on the wall terrain."""
    from cimpc_drake.planning.segmented import SegmentedMotion
    from cimpc_drake.robots.go1_point_foot import make_terrain

    q0, qa, qb, qc = wall_keyframes()
    spec = get_robot(ROBOT)
    terrain = lambda: make_terrain("wall", wall_x=WALL_X)  # noqa: E731 (one object shared by the segments)
    lo, hi = _bounds(q0, body_xy=0.05)
    lo[0], hi[0] = q0[0] - 0.1, q0[0] + 0.05
    lo[2], hi[2] = 0.22, 0.36
    lo[4], hi[4] = -0.5, 0.1
    for f in (0, 1):  # the front feet up to the wall
        hi[6 + 3 * f] = WALL_X
        hi[8 + 3 * f] = 0.5
    # while a front foot swings the body stays near the reared pose: left free, the cheapest plan pitches
    # the body further up and lifts it, and the stance front leg's knee straightens past its limit
    lo_s, hi_s = lo.copy(), hi.copy()
    lo_s[0], hi_s[0] = qa[0] - 0.03, qa[0] + 0.03
    lo_s[2], hi_s[2] = qa[2] - 0.02, qa[2] + 0.01
    lo_s[3:6], hi_s[3:6] = -0.05, 0.05
    lo_s[4], hi_s[4] = qa[4] - 0.05, qa[4] + 0.05
    ul, uh = _force_bounds()
    FL, FR, RL, RR, FLw, FRw = 0, 1, 2, 3, 4, 5
    a, b = WALL_SWING
    (n_rear, T_rear), (n_fl, T_fl), (n_fr, T_fr), (n_hold, T_hold) = WALL_SEGMENTS

    def on(c, T, at, first=0, last=None):
        """Contact c closed over knots first .. last, its foot pinned where configuration ``at``
        puts it (a foot in contact does not slide)."""
        last = T + 1 if last is None else last
        i0 = 6 + 3 * (c % 4)
        return [Waypoint((first, last), "gap", c, upper=0.0)] + [
            Waypoint((first, last), "q", i, lower=at[i], upper=at[i]) for i in range(i0, i0 + 3)]

    def closed(T, at, contacts):
        return [w for c in contacts for w in on(c, T, at)]

    def swing(foot, wall, T, start, goal):
        return [*on(foot, T, start, 0, a), Waypoint((a + 2, T + 1), "gap", foot, lower=0.03),
                *on(wall, T, goal, b)]

    def segment(name, T, start, goal, guess, wps, bounds=(lo, hi)):
        return MotionSpec(
            name=f"go1_wall_stand/{name}", robot=ROBOT, spec=spec, T=T, h=WALL_H, guess=guess,
            q_start=np.tile(start, (2, 1)), q_goal=np.tile(goal, (2, 1)), waypoints=tuple(wps),
            q_lower=bounds[0], q_upper=bounds[1], u_lower=ul, u_upper=uh, w_effort=1e-3, w_smooth=1e-4,
            terrain=terrain, terrain_name="wall", forward_index=0, options=SNOPT_SCHEDULE,
            description=f"go1_wall_stand segment {name}", checks=leg_check)

    segs = (
        segment(n_rear, T_rear, q0, qa, _wall_rear_guess, closed(T_rear, q0, (FL, FR, RL, RR))),
        segment(n_fl, T_fl, qa, qb, _wall_swing_guess(0, qa, qb), closed(T_fl, qa, (FR, RL, RR))
                + swing(FL, FLw, T_fl, qa, qb), (lo_s, hi_s)),
        segment(n_fr, T_fr, qb, qc, _wall_swing_guess(1, qb, qc), closed(T_fr, qb, (RL, RR, FLw))
                + swing(FR, FRw, T_fr, qb, qc), (lo_s, hi_s)),
        segment(n_hold, T_hold, qc, qc, _wall_hold_guess, closed(T_hold, qc, (RL, RR, FLw, FRw))),
    )
    T = sum(t for _, t in WALL_SEGMENTS)
    return SegmentedMotion(
        name="go1_wall_stand", robot=ROBOT, segments=segs, checks=wall_check, forward_index=0,
        description=f"Go1 rears up and puts its front feet (FL, then FR) {WALL_FOOT_Z:g} m high on a wall "
                    f"{WALL_X:g} m ahead, standing on its hind feet, {T * WALL_H:g} s")


def go1_motions() -> list:
    """The Go1 motions (each also registered in :mod:`cimpc_drake.tasks.registry`)."""
    return [go1_stand(), go1_trot(), go1_step(), go1_wall_stand()]
