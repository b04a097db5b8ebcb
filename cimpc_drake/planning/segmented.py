"""Segmented reference motions: rest-to-rest segments optimised one by one and stitched.

A long task (the hopper's stair parkour: three hops and a flip, ~500 knots)
is too slow as one contact-implicit program.  A :class:`SegmentedMotion`
splits it at rest configurations: every segment is a :class:`MotionSpec`
with a fixed start pair (q_0, q_1) and a fixed goal pair (q_T, q_{T+1}),
both "at rest" (equal rows).  Segment k + 1 starts from exactly the rest
pair segment k ends in, so the stitched trajectory

    q = [q⁰_0 .. q⁰_{T0+1}, q¹_2 .. q¹_{T1+1}, ...],   u = [u⁰; u¹; ...]  (γ, β alike)

is, step for step, the segments' steps: its residuals in the discrete
dynamics (eq. 11) are the segments' residuals.  A :class:`Shifted` segment
repeats an earlier segment's solution translated in q (exact when the
robot's dynamics and the terrain are invariant under the translation, e.g. a
hop up one stair of a uniform staircase; the check of the stitched motion
verifies it against the full terrain).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from cimpc_drake.planning.reference import Reference
from cimpc_drake.planning.trajopt import (MotionSpec, TrajectoryOptimizer, TrajOptResult, check_motion, make_model,
                                          model_hash)

__all__ = ["Shifted", "SegmentedMotion", "optimize_segmented", "stitch", "shift_reference"]


@dataclass(frozen=True)
class Shifted:
    """Segment ``source``'s solution (an earlier segment) translated by ``offset`` (nq) in q."""

    source: int
    offset: tuple
    name: str = ""


@dataclass(frozen=True)
class SegmentedMotion:
    """A motion made of rest-to-rest segments (see the module docstring).

    Attributes:
        name, robot, description: as :class:`MotionSpec`.
        segments: :class:`MotionSpec` (optimised) or :class:`Shifted` entries, in order.
        checks: optional callable(reference, model) → dict of task check fields
            (:func:`~cimpc_drake.planning.trajopt.check_motion`).
        forward_index: q index of the forward coordinate.
    The terrain, μ and h are the first segment's (every segment must share them).
    """

    name: str
    robot: str
    segments: tuple
    description: str = ""
    checks: Callable | None = None
    forward_index: int = 0

    def __post_init__(self):
        segs = tuple(self.segments)
        if not segs or not isinstance(segs[0], MotionSpec):
            raise ValueError("segments must start with a MotionSpec")
        for k, s in enumerate(segs):
            if isinstance(s, MotionSpec):
                if s.robot != self.robot:
                    raise ValueError(f"segments[{k}].robot is {s.robot!r}, not {self.robot!r}")
                if s.spec is not segs[0].spec:
                    raise ValueError(f"segments[{k}] must share the first segment's robot spec")
                if s.h != segs[0].h:
                    raise ValueError(f"segments[{k}].h = {s.h} differs from the first segment's {segs[0].h}")
                if s.terrain is not segs[0].terrain or s.friction != segs[0].friction:
                    raise ValueError(f"segments[{k}] must share the first segment's terrain and friction")
                if s.q_start is None or s.q_goal is None or s.stride is not None:
                    raise ValueError(f"segments[{k}] must have q_start and q_goal and no stride")
            elif isinstance(s, Shifted):
                if not (0 <= s.source < k) or not isinstance(segs[s.source], MotionSpec):
                    raise ValueError(f"segments[{k}].source must name an earlier MotionSpec segment, got {s.source}")
            else:
                raise ValueError(f"segments[{k}] must be a MotionSpec or Shifted, got {type(s).__name__}")
        object.__setattr__(self, "segments", segs)
        nq = np.asarray(segs[0].q_start).shape[-1]
        for k in range(1, len(segs)):
            end, start = self.segment_goal(k - 1), self.segment_start(k)
            if end.shape != (2, nq) or start.shape != (2, nq) or not np.array_equal(end, start):
                raise ValueError(f"segments[{k}] must start at the rest pair segments[{k - 1}] ends in")

    # --------------------------------------------------------------- per-segment data
    def spec_of(self, k: int) -> MotionSpec:
        """The MotionSpec of segment ``k`` (a shifted segment's source)."""
        s = self.segments[k]
        return s if isinstance(s, MotionSpec) else self.segments[s.source]

    def _offset(self, k: int) -> np.ndarray:
        s = self.segments[k]
        nq = np.asarray(self.segments[0].q_start).shape[-1]
        return np.zeros(nq) if isinstance(s, MotionSpec) else np.asarray(s.offset, dtype=float).reshape(nq)

    def segment_start(self, k: int) -> np.ndarray:
        """(2, nq) start configurations of segment ``k``, shifted by its offset."""
        return np.asarray(self.spec_of(k).q_start, dtype=float).reshape(2, -1) + self._offset(k)

    def segment_goal(self, k: int) -> np.ndarray:
        """(2, nq) goal configurations of segment ``k``, shifted by its offset."""
        return np.asarray(self.spec_of(k).q_goal, dtype=float).reshape(2, -1) + self._offset(k)

    def segment_name(self, k: int) -> str:
        """Name of segment ``k`` (a shifted one without a name: ``<source>+shift``)."""
        s = self.segments[k]
        return s.name if isinstance(s, MotionSpec) else (s.name or f"{self.spec_of(k).name}+shift")

    def segment_knots(self) -> list[int]:
        """First knot of every segment in the stitched motion (and the end knot T)."""
        out = [0]
        for k in range(len(self.segments)):
            out.append(out[-1] + self.spec_of(k).T)
        return out

    # --------------------------------------------------------------- MotionSpec-like view
    @property
    def T(self) -> int:
        """Number of knot steps of the stitched motion."""
        return self.segment_knots()[-1]

    @property
    def h(self) -> float:
        """Model step h (s), the first segment's."""
        return self.segments[0].h

    @property
    def terrain(self):
        """Terrain of the motion, the first segment's."""
        return self.segments[0].terrain

    @property
    def friction(self):
        """Friction coefficient of the motion, the first segment's."""
        return self.segments[0].friction

    @property
    def terrain_name(self) -> str:
        """Terrain name of the motion, the first segment's."""
        return self.segments[0].terrain_name

    @property
    def stride(self):
        """None: a segmented motion is not periodic."""
        return None

    @property
    def q_start(self):
        """(2, nq) start configurations of the first segment."""
        return self.segment_start(0)

    @property
    def spec(self):
        """The robot spec (the first segment's)."""
        return self.segments[0].spec

    def optimize(self, *, model=None, progress: bool | None = None) -> TrajOptResult:
        """:func:`optimize_segmented` of this motion (what :func:`~cimpc_drake.planning.trajopt.optimize` calls)."""
        return optimize_segmented(self, model=model, progress=progress)



def shift_reference(ref: Reference, offset) -> Reference:
    """``ref`` translated by ``offset`` in q (same impulses)."""
    return replace(ref, q=ref.q + np.asarray(offset, dtype=float))


def stitch(refs: list[Reference], metadata: dict) -> Reference:
    """One reference from rest-to-rest segments (each starts from the previous one's last pair)."""
    for k in range(1, len(refs)):
        if not np.allclose(refs[k].q[:2], refs[k - 1].q[-2:], rtol=0, atol=1e-9):
            raise ValueError(f"segment {k} does not start where segment {k - 1} ends")
    q = np.concatenate([refs[0].q] + [r.q[2:] for r in refs[1:]])
    u = np.concatenate([r.u for r in refs])
    gamma = np.concatenate([r.gamma for r in refs])
    beta = np.concatenate([r.beta for r in refs])
    psi = np.concatenate([np.asarray(r.metadata["psi"], float).reshape(r.T, -1) for r in refs])
    return Reference(refs[0].robot, refs[0].h, q, u, gamma, beta, stride=None,
                     metadata={**metadata, "psi": psi.tolist()})


def optimize_segmented(motion: SegmentedMotion, *, model=None, progress: bool | None = None) -> TrajOptResult:
    """Optimise every :class:`MotionSpec` segment, repeat the :class:`Shifted` ones, stitch,
    and check the whole motion (``success``: the acceptance tolerances of
    :class:`~cimpc_drake.planning.trajopt.TrajOptResult` on the stitched motion)."""
    spec, model0 = make_model(motion)
    model = model0 if model is None else model
    t0 = time.perf_counter()
    refs, seg_meta, statuses, iterations = [], [], [], []
    solved: dict[int, Reference] = {}
    knots = motion.segment_knots()
    for k, s in enumerate(motion.segments):
        if isinstance(s, MotionSpec):
            m = s if progress is None else replace(s, options=replace(s.options, progress=progress))
            res = TrajectoryOptimizer(m, model=model, spec=spec).solve()
            solved[k] = res.reference
            ref = res.reference
            statuses.append(res.status)
            iterations.append(res.iterations)
            info = {"wall_time_s": round(res.wall_time_s, 3), "solver_status": res.status,
                    "acceptance_met": bool(res.success), "options": s.options.to_dict()}
        else:
            ref = shift_reference(solved[s.source], s.offset)
            info = {"shifted_from": s.source, "offset": list(map(float, s.offset))}
        refs.append(ref)
        seg_meta.append({"name": motion.segment_name(k), "first_knot": knots[k], "T": ref.T, **info})
    wall = time.perf_counter() - t0
    meta = {
        "kind": "segmented",
        "motion": motion.name,
        "description": motion.description,
        "robot": motion.robot,
        "terrain": motion.terrain_name,
        "mu": model.friction,
        "model_file": spec.model_file,
        "model_hash": model_hash(spec),
        "segments": seg_meta,
        "solver_status": statuses,
        "solver_iterations": iterations,
        "wall_time_s": round(wall, 3),
        "forward_index": motion.forward_index,
    }
    ref = stitch(refs, meta)
    resid = check_motion(motion, ref, model)
    ok = (resid["dynamics_defect"] <= 1e-6 and resid["complementarity"] <= 1e-4
          and resid["friction_cone"] <= 1e-6)
    ref = replace(ref, metadata={**ref.metadata, "solver_success": bool(ok), "acceptance_met": bool(ok),
                                 "residuals": {k: v for k, v in resid.items() if k != "name"}})
    return TrajOptResult(ref, ok, statuses, iterations, wall, resid)
