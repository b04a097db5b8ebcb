"""Active-set polishing of an interior-point solution (exact complementarity).

An interior-point solve stops with y ∘ z ≈ κ > 0.  Given an active set —
for each pair, which of y_i, z_i is basic (solved for) while the other is
zero — the LCP (13) restricted to it is a square linear system; its
solution, when non-negative, satisfies complementarity exactly.  A pair may
instead keep y_i *fixed* at its current value with z_i basic (complementary
only if z_i comes out zero), which resolves pairs that are free in the
original problem (e.g. the sliding speed of a contact in flight).
"""

from __future__ import annotations

import numpy as np

__all__ = ["polish"]


def polish(E, F, G, H, f, h, y, z, *, basic_y=None, fixed_y=None, tol: float = 1e-12):
    """Solve eq. 13 on an active set.

    Args:
        E, F, G, H, f, h: one problem of form (13) (unbatched).
        y, z: an (approximate) interior-point solution.
        basic_y: bool mask, True where y_i is solved for and z_i = 0
            (default y > z).
        fixed_y: bool mask of pairs whose y_i stays at its given value with
            z_i solved for (overrides ``basic_y``).
        tol: largest negative entry accepted (then clipped to zero).
    Returns:
        (x, y, z, ok); ok is False (and x None) when the system is singular,
        its solution has negative entries, or a fixed pair is not complementary.
    """
    n, m = E.shape[0], H.shape[0]
    by = (y > z) if basic_y is None else np.asarray(basic_y, bool).copy()
    fx = np.zeros(m, bool) if fixed_y is None else np.asarray(fixed_y, bool)
    by &= ~fx
    yfix = np.where(fx, y, 0.0)
    K = np.zeros((n + m, n + m))
    K[:n, :n] = E
    K[n:, :n] = G
    K[:n, n:] = F * by
    K[n:, n:] = H * by + np.diag((~by).astype(float))
    rhs = -np.concatenate([f + F @ yfix, h + H @ yfix])
    try:
        sol = np.linalg.solve(K, rhs)
    except np.linalg.LinAlgError:
        return None, y, z, False
    if not np.all(np.isfinite(sol)):
        return None, y, z, False
    x, u = sol[:n], sol[n:]
    if np.any(u < -tol) or np.any(np.abs(u[fx] * yfix[fx]) > tol):
        return None, y, z, False
    u = np.maximum(u, 0.0)
    y_new = np.where(by, u, yfix)
    z_new = np.where(by, 0.0, u)
    return x, y_new, z_new, True
