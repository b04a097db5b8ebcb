"""The planar hopper's stair parkour (``hopper_parkour``): three hops, each up one stair,
standing at rest on every stair top, then a front flip (pitch +2π) landing upright on the
top tread.

A :class:`~cimpc_drake.planning.segmented.SegmentedMotion` of rest-to-rest
segments: the first hop (ground → stair 1) and the flip are optimised; the hops
onto stairs 2 and 3 are the first hop translated by one stair (rise, tread): the
staircase is uniform and the hopper's dynamics are invariant under translation,
so the translated hop satisfies the dynamics on its stair exactly (verified by the
check of the whole motion, which also reports ``stair_tops`` and ``rotation_rad``).

The stair geometry is the task's (:func:`parkour_terrain`): the planner, the
simulated plant and the Meshcat view of the ``hopper-parkour`` scenario use it.
"""

from __future__ import annotations

import math

import numpy as np

from cimpc_drake.contact import terrain as _terrain
from cimpc_drake.planning.guesses import rest_to_rest_hop_guess
from cimpc_drake.planning.segmented import SegmentedMotion, Shifted
from cimpc_drake.planning.trajopt import MotionSpec, Stage, TrajOptOptions, Waypoint
from cimpc_drake.robots import get_robot

__all__ = ["hopper_parkour", "parkour_checks", "parkour_terrain", "stand_report", "STAIR_COUNT", "STAIR_DEPTH",
           "STAIR_HEIGHT"]

#: three 0.25 m stairs of 0.5 m tread, first riser at x = 0.25: the hopper starts on the
#: ground at x = 0 and stands on the tread centres x = 0.5, 1.0, 1.5 (the top tread is endless)
STAIR_HEIGHT = 0.25
STAIR_DEPTH = 0.5
STAIR_COUNT = 3
STAIR_X0 = 0.25
STAIR_SMOOTHING = 0.02  # m: width of the planner's C2-smoothed edges (Drake's geometry is sharp)
HOP_T, HOP_PUSH, HOP_FLIGHT = 100, 15, 50
FLIP_T, FLIP_PUSH, FLIP_FLIGHT = 130, 15, 75
CROUCH = 0.08  # m: body rise over the push (leg extension) in the guesses
HOLD = 6  # knots at the end of every segment held at the goal: the hopper stands (static inputs)
UPRIGHT_TOL = 0.1  # rad: the flip lands upright (|pitch − 2π| from touchdown on)
ROTATION_TOL = 0.1  # rad


def _guess(push: int, flight: int, retract: float = 0.0):
    def guess(spec, model, motion):
        return rest_to_rest_hop_guess(spec, model, motion, push_steps=push, flight_steps=flight, crouch=CROUCH,
                                      retract=retract, **_indices(spec))

    return guess


def _indices(spec) -> dict:
    return dict(leg_index=spec.index("leg_extension"), height_index=spec.index("base_z"),
                pitch_index=spec.index("base_pitch"), forward_index=spec.index("base_x"))


def parkour_terrain() -> _terrain.Terrain:
    """The staircase of the parkour task (``stairs``: smoothed edges for the planner, boxes for Drake)."""
    return _terrain.stairs(STAIR_HEIGHT, STAIR_DEPTH, STAIR_COUNT, STAIR_X0, smoothing=STAIR_SMOOTHING,
                           x_range=(-2.0, 5.0))


# ----------------------------------------------------------------------------- checks
def stand_report(ref, model, knot: int, tread: tuple[float, float, float], *, margin: float = 0.02) -> dict:
    """Is the robot standing at rest on ``tread`` = (x_start, x_end, height) at ``knot``
    (q_knot = q_knot+1 within 1e-6 m, every contact's gap |φ| ≤ 1e-6 at a foot position
    inside the tread (``margin`` from its edges), a positive normal impulse holding it)?"""
    q0, q1 = ref.q[knot], ref.q[knot + 1]
    speed = float(np.abs(q1 - q0).max() / ref.h)
    p = model.contact_positions(q1)
    phi = model.evaluate(q1).phi
    step = min(max(knot - 1, 0), ref.T - 1)  # the step producing q_{knot+1}
    gam = ref.gamma[step]
    a, b, z = tread
    inside = bool(np.all((p[:, 0] >= a + margin) & (p[:, 0] <= b - margin)))
    on_top = bool(inside and np.all(np.abs(phi) <= 1e-6) and speed * ref.h <= 1e-6 and np.all(gam > 0))
    return {"knot": int(knot), "time_s": round(knot * ref.h, 6), "foot_x_m": p[:, 0].tolist(),
            "tread": [a, b if math.isfinite(b) else None, z], "gap_m": phi.tolist(), "speed_mps": speed,
            "normal_impulse": gam.tolist(), "on_top": on_top}


def parkour_checks(ref, model) -> dict:
    """The parkour task fields of the check JSON: ``stair_tops`` (at the end of each hop the
    hopper stands at rest on stair k's top), ``flip_landing`` (the same on the top tread at
    the end), ``rotation_rad`` (total pitch change, 2π ± 0.1 for the flip), ``rotation_ok``."""
    ip = get_robot("hopper").index("base_pitch")
    levels = [lv for lv in parkour_terrain()["ground"].levels()]  # ground, stair 1 .. stair n
    segs = ref.metadata.get("segments") or []
    ends = [int(s["first_knot"]) + int(s["T"]) for s in segs]
    stairs = [dict(stair=k + 1, **stand_report(ref, model, ends[k], levels[k + 1]))
              for k in range(min(STAIR_COUNT, len(ends)))]
    rot = float(ref.q[-1, ip] - ref.q[0, ip])
    return {
        "stair_tops": stairs,
        "stair_tops_ok": bool(len(stairs) == STAIR_COUNT and all(s["on_top"] for s in stairs)),
        "flip_landing": stand_report(ref, model, ref.T, levels[-1]),
        "rotation_rad": rot,
        "rotation_ok": bool(abs(rot - 2 * math.pi) <= ROTATION_TOL),
    }


# ----------------------------------------------------------------------------- the motion
def _config(spec, **named) -> np.ndarray:
    """A configuration of ``spec`` from named coordinates (the rest zero)."""
    q = np.zeros(spec.nq)
    for name, value in named.items():
        q[spec.index(name)] = value
    return q


def _rest(spec, x: float, z: float, pitch: float, leg: float) -> np.ndarray:
    """A rest pair (two equal configurations)."""
    return np.tile(_config(spec, base_x=x, base_z=z, base_pitch=pitch, leg_extension=leg), (2, 1))


def _hold(goal: np.ndarray, T: int, knots: int = HOLD) -> tuple[Waypoint, ...]:
    """Configurations T + 1 − knots .. T + 1 fixed at the goal: the segment ends standing."""
    return tuple(Waypoint((T + 1 - knots, T + 1), "q", i, lower=float(v), upper=float(v))
                 for i, v in enumerate(goal[0]))


def hopper_parkour() -> SegmentedMotion:
    """Three stair hops (0.25 m rise, 0.5 m tread) and a front flip on the top tread."""
    spec = get_robot("hopper")
    x0, z0, r0 = (spec.q_nominal[spec.index(c)] for c in ("base_x", "base_z", "leg_extension"))
    rise, tread = STAIR_HEIGHT, STAIR_DEPTH
    n = STAIR_COUNT
    ix, ip = spec.index("base_x"), spec.index("base_pitch")
    foot = spec.contact_index("foot")
    stand = [_rest(spec, x0 + k * tread, z0 + k * rise, 0.0, r0) for k in range(n + 1)]
    flip_dx = 0.3
    flip_goal = _rest(spec, x0 + n * tread + flip_dx, z0 + n * rise, 2 * math.pi, r0)
    common = dict(robot="hopper", spec=spec, h=spec.defaults.time_step, terrain=parkour_terrain,
                  terrain_name="stairs", forward_index=ix,
                  u_lower=(-50.0, -300.0), u_upper=(50.0, 300.0), w_effort=(1e-2, 1e-3),
                  w_smooth=(1e-4, 1e-4, 1e-4, 1e-4), options=TrajOptOptions())
    hop = MotionSpec(
        name="stair_hop", T=HOP_T, guess=_guess(HOP_PUSH, HOP_FLIGHT), q_start=stand[0], q_goal=stand[1],
        # in flight the foot clears the terrain (the riser included: φ is the vertical gap to the stair profile)
        waypoints=(Waypoint((HOP_PUSH + 7, HOP_PUSH + HOP_FLIGHT - 5), "gap", foot, lower=0.02),
                   *_hold(stand[1], HOP_T)),
        q_lower=(x0 - 0.5, 0.2, -0.6, 0.3), q_upper=(x0 + tread + 0.5, 2.0, 0.6, 0.9),
        description="hop up one stair, rest to rest", **common)
    flip = MotionSpec(
        name="front_flip", T=FLIP_T, guess=_guess(FLIP_PUSH, FLIP_FLIGHT, retract=0.15), q_start=stand[n],
        q_goal=flip_goal,
        # the whole turn in the air: upright until the push ends and again from touchdown on
        waypoints=(Waypoint((FLIP_PUSH + 7, FLIP_PUSH + FLIP_FLIGHT - 5), "gap", foot, lower=0.02),
                   Waypoint((0, FLIP_PUSH), "q", ip, lower=-UPRIGHT_TOL, upper=UPRIGHT_TOL),
                   Waypoint((FLIP_PUSH + FLIP_FLIGHT, FLIP_T + 1), "q", ip, lower=2 * math.pi - UPRIGHT_TOL,
                            upper=2 * math.pi + UPRIGHT_TOL),
                   *_hold(flip_goal, FLIP_T)),
        q_lower=(stand[n][0, ix] - 0.6, z0 + n * rise - 0.3, -0.6, 0.2),
        q_upper=(flip_goal[0, ix] + 0.6, z0 + n * rise + 2.0, 2 * math.pi + 0.6, 0.9),
        description="front flip on the top tread, rest to rest",
        **{**common, "options": TrajOptOptions(stages=(Stage(10.0, None, 300),
                                                       Stage(1e3, None, 600, fix_mode=True, solver="snopt")))})
    shifts = [Shifted(0, tuple(map(float, _config(spec, base_x=k * tread, base_z=k * rise))), name=f"stair_hop_{k + 1}")
              for k in range(1, n)]
    return SegmentedMotion(
        name="hopper_parkour", robot="hopper", segments=(hop, *shifts, flip), checks=parkour_checks, forward_index=ix,
        description=f"planar hopper: {n} hops up {rise} m stairs ({tread} m treads), standing on each, "
                    "then a front flip on the top tread")
