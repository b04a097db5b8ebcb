"""A reference indexed by fractional time: the policy running faster than the reference's step.

The paper's Go1 policy updates at 100 Hz on a model step h = 0.05 s (Table V): an
update at time t = (k + j/n)·h, between knots k and k + 1, plans from the state at t
with the same step h, so its horizon's knots sit at t + i·h. Their targets and
expansion points (eqs. 19-21) are the reference at those fractional times. For an
update period h/n they are one of n *phase-shifted* references

    q̄ʲ_i = (1 − a) q̄_i + a q̄_{i+1},   ūʲ_i = (1 − a) ū_i + a ū_{i+1}   (γ̄, β̄ alike),
    a = j/n,

each a :class:`~cimpc_drake.planning.Reference` of the same h, length and stride,
so every phase gets its own pre-factorised time-varying LCP offline and the online
work per update is the same as at one update per knot (one batched solve per
Gauss-Newton iteration). Linear interpolation is exact for the configurations at
the knots (j = 0 is the reference itself) and first-order between them; the
interpolated point is only the expansion point and the target: the dynamics of
every step are still the model's, linearised there.
"""

from __future__ import annotations

import math

import numpy as np

from cimpc_drake.planning.reference import Reference

__all__ = ["phase_count", "resample", "phase_references", "shift_fraction"]


def phase_count(h: float, period) -> int:
    """n = h / period for an update ``period`` dividing the step h (None: 1); ValueError
    naming ``update_period`` otherwise."""
    if period is None:
        return 1
    if isinstance(period, bool) or not isinstance(period, (int, float)) or not math.isfinite(period) or period <= 0:
        raise ValueError(f"update_period must be a positive number of seconds or None, got {period!r}")
    n = h / float(period)
    k = int(round(n))
    if k < 1 or abs(n - k) > 1e-6 * max(1.0, n):
        raise ValueError(f"update_period must divide the reference's step h = {h:g} s into a whole number "
                         f"of updates (h/n), got {period!r}")
    return k


def _rows_at(a: np.ndarray, k: np.ndarray, periodic: bool) -> np.ndarray:
    """Rows k of a per-step array (T, ·): wrapped when periodic, held at the last otherwise."""
    T = a.shape[0]
    return a[k % T] if periodic else a[np.minimum(k, T - 1)]


def resample(reference: Reference, offset: float) -> Reference:
    """The reference shifted by ``offset`` ∈ [0, 1) of a step (module docstring); offset 0
    returns ``reference`` itself."""
    a = float(offset)
    if not (0.0 <= a < 1.0):
        raise ValueError(f"offset must be in [0, 1), got {offset!r}")
    if a == 0.0:
        return reference
    T = reference.T
    i = np.arange(T + 2)
    q = (1.0 - a) * reference.q_at(i) + a * reference.q_at(i + 1)
    k = np.arange(T)
    per = reference.periodic

    def lerp(x):
        return (1.0 - a) * _rows_at(x, k, per) + a * _rows_at(x, k + 1, per)

    meta = dict(reference.metadata)
    meta["phase_offset"] = a
    return Reference(reference.robot, reference.h, q, lerp(reference.u), lerp(reference.gamma),
                     lerp(reference.beta), stride=reference.stride, metadata=meta)


def phase_references(reference: Reference, n: int) -> list[Reference]:
    """The n phase-shifted references j/n, j = 0 … n − 1 (the first is ``reference``)."""
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    return [resample(reference, j / n) for j in range(n)]


def shift_fraction(x: np.ndarray, a: float, tail: np.ndarray) -> np.ndarray:
    """Rows of a knot trajectory moved ``a`` of a step later: (1 − a) x_i + a x_{i+1}, the
    last row towards ``tail`` (the next row past the end). The warm start of an update
    made ``a`` of a step after the previous one (§IV-E's shift, fractional)."""
    x = np.asarray(x, dtype=float)
    nxt = np.concatenate([x[1:], np.asarray(tail, dtype=float)[None]], axis=0)
    return (1.0 - a) * x + a * nxt
