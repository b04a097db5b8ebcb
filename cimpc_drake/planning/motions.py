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


def _hopper_guess(push, land, stride=0.0):
    def guess(spec, model, motion):
        return hop_guess(spec, model, motion, push_steps=push, land_steps=land, stride=stride)

    return guess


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
        # a flight phase over the middle of the cycle with a 0.2 m apex clearance
        waypoints=(
            Waypoint((push + 8, T - land - 8), "gap", 0, lower=0.02),
            Waypoint((push + 1 + (T - push - land) // 2,) * 2, "gap", 0, lower=0.2),
        ),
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


def _registry() -> dict[str, MotionSpec]:
    motions = [
        _hopper_motion("hopper_in_place", 0.0, "planar hopper hopping in place, 0.92 s per hop"),
        _hopper_motion("hopper_forward", 0.1, "planar hopper hopping forward 0.1 m per 0.92 s cycle"),
    ]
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
