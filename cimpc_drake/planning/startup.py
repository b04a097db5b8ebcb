"""Start-up of a policy from a state off its reference (issue 20, paper Fig. 7).

A perturbed start (a hopper dropped from 0.3 m above the reference's stance, at rest) is far
from the reference's first knot but close to another knot of the same gait (the apex). Tracking
the gait from that knot (the reference phase-shifted, :func:`phase_shifted`) instead of chasing
the first one is "choosing the reference knot nearest the measured state at start-up".
"""

from __future__ import annotations

import numpy as np

from cimpc_drake.planning.reference import Reference

__all__ = ["nearest_knot", "phase_shifted"]


def nearest_knot(reference: Reference, q, v, *, skip=(0,), velocity_time: float = 0.1) -> int:
    """The knot k of one period (0 <= k < T) whose state (q̄ = q_at(k + 1), v̄ = its finite
    difference) is nearest the state (q, v): least ‖q − q̄‖² + (``velocity_time`` ‖v − v̄‖)²
    over the coordinates not in ``skip`` (by default the forward position, which a periodic
    gait does not repeat). ValueError on a non-periodic reference or wrong sizes."""
    if not reference.periodic:
        raise ValueError("reference must be periodic to be started at another knot")
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    nq = reference.q.shape[1]
    if q.shape != (nq,) or v.shape != (nq,) or not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        raise ValueError(f"q and v must be finite vectors of shape ({nq},)")
    if not (np.isfinite(velocity_time) and velocity_time >= 0):
        raise ValueError(f"velocity_time must be >= 0, got {velocity_time!r}")
    keep = np.setdiff1d(np.arange(nq), np.asarray(skip, dtype=int))
    k = np.arange(reference.T)
    qb = reference.q_at(k + 1)
    vb = (qb - reference.q_at(k)) / reference.h
    d = np.sum((qb[:, keep] - q[keep]) ** 2, axis=1) + velocity_time ** 2 * np.sum((vb[:, keep] - v[keep]) ** 2, axis=1)
    return int(np.argmin(d))


def phase_shifted(reference: Reference, k: int) -> Reference:
    """The periodic ``reference`` started at its knot ``k``: q'[j] = q_at(j + k), u'[t] = u_at(t + k)
    (and the contact impulses); the same gait and stride, so time 0 of a policy tracking it is
    knot k of the original."""
    if not reference.periodic:
        raise ValueError("reference must be periodic to be phase-shifted")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise TypeError(f"k must be an integer knot, got {k!r}")
    k = int(k)
    if k == 0:
        return reference
    T = reference.T
    j = np.arange(T + 2) + k
    t = (np.arange(T) + k) % T
    meta = dict(reference.metadata)
    meta["phase_shift_knots"] = int(meta.get("phase_shift_knots", 0)) + k
    return Reference(reference.robot, reference.h, reference.q_at(j), reference.u[t], reference.gamma[t],
                     reference.beta[t], stride=reference.stride, metadata=meta)
