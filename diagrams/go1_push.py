"""One push of the Go1 (issue 13's push trials; issue 16's ``pushes`` experiment).

:func:`build_go1_push` is the Go1 closed loop of :func:`~cimpc_drake.diagrams.go1.build_go1`
(trot or stand, drake or lcp plant) with ONE horizontal push at the body's centre of mass,
spread over 0.1 s, at ``push_time``; the run lasts ``push_time + settle`` s. Success is issue
13's criteria (:func:`~cimpc_drake.diagrams.go1.go1_checks`: no fall, the trot resumed within
2 s of the push, every foot within 0.15 m of its reference position at the end).
``benchmarks/go1_push.py`` and ``cimpc experiment pushes`` bisect its impulse.
"""

from __future__ import annotations

import math

import numpy as np

from .common import Scenario

__all__ = ["GO1_PUSH_MOTIONS", "GO1_PUSH_DIRECTIONS", "GO1_PUSH_TIME", "GO1_PUSH_SETTLE", "build_go1_push"]

#: scenario name -> the shipped reference it tracks
GO1_PUSH_MOTIONS = {"go1-trot": "go1_trot", "go1-stand": "go1_stand"}
#: push direction name -> unit vector (world frame)
GO1_PUSH_DIRECTIONS = {"lateral": (0.0, 1.0, 0.0), "forward": (1.0, 0.0, 0.0)}
GO1_PUSH_TIME = 1.2  # s: the trot has settled by then
GO1_PUSH_SETTLE = 2.0  # s after the push: issue 13's resume window


def build_go1_push(*, scenario: str = "go1-trot", plant: str = "drake", direction: str = "lateral",
                   impulse: float = 0.0, push_time: float = GO1_PUSH_TIME, settle: float = GO1_PUSH_SETTLE,
                   meshcat=None, config=None, substeps=None, estimator: str | None = None, latency=None,
                   push_duration: float = 0.1) -> Scenario:
    """The Go1 of ``scenario`` (``go1-trot`` / ``go1-stand``) pushed once: ``impulse`` N·s along
    ``direction`` (``lateral`` +y, ``forward`` +x, or a 3-vector) at ``push_time``; the
    scenario's duration is ``push_time + settle``. Other arguments as
    :func:`~cimpc_drake.diagrams.go1.build_go1`."""
    from .go1 import build_go1

    if scenario not in GO1_PUSH_MOTIONS:
        raise ValueError(f"scenario must be one of {', '.join(GO1_PUSH_MOTIONS)}, got {scenario!r}")
    if isinstance(direction, str):
        if direction not in GO1_PUSH_DIRECTIONS:
            raise ValueError(f"direction must be one of {', '.join(GO1_PUSH_DIRECTIONS)} or a 3-vector, "
                             f"got {direction!r}")
        d = np.asarray(GO1_PUSH_DIRECTIONS[direction], dtype=float)
    else:
        d = np.asarray(direction, dtype=float).reshape(-1)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or abs(d[2]) > 0 or not np.linalg.norm(d) > 0:
            raise ValueError(f"direction must be a horizontal non-zero 3-vector, got {direction!r}")
        d = d / np.linalg.norm(d)
    for name, v, lo in (("impulse", impulse, 0.0), ("push_time", push_time, None), ("settle", settle, None)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or \
                (v < lo if lo is not None else v <= 0):
            raise ValueError(f"{name} must be a {'number >= 0' if lo is not None else 'positive number'}, got {v!r}")
    return build_go1(motion=GO1_PUSH_MOTIONS[scenario], name=f"{scenario}-push", plant=plant, meshcat=meshcat,
                     config=config, substeps=substeps, estimator=estimator, latency=latency,
                     pushes=([float(push_time)], [d * float(impulse)]), push_duration=push_duration,
                     duration=float(push_time) + float(settle))
