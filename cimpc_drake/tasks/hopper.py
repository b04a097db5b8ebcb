"""Planar and 3-D hopper tasks: hopping in place and forward (references ``hopper_in_place``,
``hopper_forward``, ``hopper3d_forward``).

One hop per cycle: T = 92 steps of h = 0.01 s (paper Table IV), push 12 and land 24
steps, a flight phase over the middle of the cycle with a 0.2 m apex clearance; the
guess is :func:`~cimpc_drake.planning.guesses.hop_guess` on the named coordinates.
"""

from __future__ import annotations

import numpy as np

from cimpc_drake.planning.guesses import hop_guess
from cimpc_drake.planning.trajopt import MotionSpec, TrajOptOptions, Waypoint
from cimpc_drake.robots import get_robot

__all__ = ["hopper_motion", "hopper_in_place", "hopper_forward", "hopper3d_forward", "hop_waypoints", "HOP_T", "HOP_PUSH", "HOP_LAND"]

HOP_T = 92  # steps per hop cycle
HOP_PUSH, HOP_LAND = 12, 24  # steps of the push and of the landing in the guess


def _hop_indices(spec) -> dict:
    names = spec.position_names
    return dict(leg_index=names.index("leg_extension"), height_index=names.index("base_z"),
                forward_index=names.index("base_x"))


def _hop(push: int, land: int, stride: float = 0.0):
    """hop_guess with fixed phases on the robot's named coordinates."""
    def guess(spec, model, motion):
        return hop_guess(spec, model, motion, push_steps=push, land_steps=land, stride=stride, **_hop_indices(spec))

    return guess


def hop_waypoints(T: int, push: int, land: int, foot: int = 0) -> tuple[Waypoint, ...]:
    """A flight phase over the middle of the cycle with a 0.2 m apex clearance of contact ``foot``."""
    return (
        Waypoint((push + 8, T - land - 8), "gap", foot, lower=0.02),
        Waypoint((push + 1 + (T - push - land) // 2,) * 2, "gap", foot, lower=0.2),
    )


def hopper_motion(name: str, stride: float, description: str) -> MotionSpec:
    """The planar hopper hopping ``stride`` m forward per cycle (0: in place)."""
    spec = get_robot("hopper")
    q0 = np.array(spec.q_nominal)
    idx = _hop_indices(spec)
    s = np.zeros(spec.nq)
    s[idx["forward_index"]] = stride
    return MotionSpec(
        name=name,
        robot="hopper",
        spec=spec,
        T=HOP_T,
        h=spec.defaults.time_step,
        guess=_hop(HOP_PUSH, HOP_LAND, stride),
        q_start=np.tile(q0, (2, 1)),
        stride=tuple(s),
        waypoints=hop_waypoints(HOP_T, HOP_PUSH, HOP_LAND, spec.contact_names.index("foot")),
        #        x     z    pitch  r
        q_lower=(-1.0, 0.2, -0.6, 0.3),
        q_upper=(1.0, 2.0, 0.6, 0.9),
        u_lower=(-50.0, -300.0),
        u_upper=(50.0, 300.0),
        w_effort=(1e-2, 1e-3),
        w_smooth=(1e-4, 1e-4, 1e-4, 1e-4),
        terrain_name="flat",
        forward_index=idx["forward_index"],
        options=TrajOptOptions(),
        description=description,
    )


def hopper_in_place() -> MotionSpec:
    """The ``hopper_in_place`` motion: one hop in place per 0.92 s cycle."""
    return hopper_motion("hopper_in_place", 0.0, "planar hopper hopping in place, 0.92 s per hop")


def hopper_forward() -> MotionSpec:
    """The ``hopper_forward`` motion: 0.1 m forward per 0.92 s hop."""
    return hopper_motion("hopper_forward", 0.1, "planar hopper hopping forward 0.1 m per 0.92 s cycle")


def hopper3d_forward() -> MotionSpec:
    """The 3-D hopper hopping forward along x: the planar hopper's schedule (T = 92,
    h = 0.01 s, Table IV; push 12, land 24 steps, same flight waypoints) on the
    7-dof model with 4 friction directions; y, yaw and roll are free and periodic."""
    spec = get_robot("hopper3d")
    q0 = np.array(spec.q_nominal)
    stride = 0.1
    idx = _hop_indices(spec)
    s = np.zeros(len(q0))
    s[idx["forward_index"]] = stride
    h = spec.defaults.time_step
    return MotionSpec(
        name="hopper3d_forward",
        robot="hopper3d",
        spec=spec,
        T=HOP_T,
        h=h,
        guess=_hop(HOP_PUSH, HOP_LAND, stride),
        q_start=np.tile(q0, (2, 1)),
        stride=s,
        waypoints=hop_waypoints(HOP_T, HOP_PUSH, HOP_LAND, spec.contact_names.index("foot")),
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
        description=f"3-D hopper hopping forward along x, {stride} m per {HOP_T * h:.2f} s cycle",
    )
