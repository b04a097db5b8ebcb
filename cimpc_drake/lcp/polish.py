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


def polish(E, F, G, H, f, h, y, z, *, basic_y=None, fixed_y=None, tol: float = 1e-12,
           least_squares: bool = False, y_ref=None, reduced: bool = False):
    """Solve eq. 13 on an active set.

    Args:
        E, F, G, H, f, h: one problem of form (13) (unbatched).
        y, z: an (approximate) interior-point solution.
        basic_y: bool mask, True where y_i is solved for and z_i = 0
            (default y > z).
        fixed_y: bool mask of pairs whose y_i stays at its given value with
            z_i solved for (overrides ``basic_y``).
        tol: largest negative entry accepted (then clipped to zero).
        least_squares: when the LU solution is not acceptable, also try the least-squares
            correction of the given point (y, z) (its split of a free null space kept),
            accepted only when it solves the restricted system (relative residual below
            1e-10): an active set with redundant constraints (e.g. two sticking contacts
            of one rigid foot, whose friction split is free) makes the system singular
            but consistent.
        y_ref: the y whose split the least-squares correction keeps (default ``y``).
        reduced: solve for (x, basic y) only, n + (number of basic pairs) unknowns, and
            compute the other z from their rows afterwards (the same solution, cheaper
            when few pairs are basic); False: the full (n + m) system.
    Returns:
        (x, y, z, ok); ok is False (and x None) when the system is singular,
        its solution has negative entries, or a fixed pair is not complementary.
    """
    n, m = E.shape[0], H.shape[0]
    by = (y > z) if basic_y is None else np.asarray(basic_y, bool).copy()
    fx = np.zeros(m, bool) if fixed_y is None else np.asarray(fixed_y, bool)
    by &= ~fx
    yfix = np.where(fx, y, 0.0)
    if reduced:
        return _polish_reduced(E, F, G, H, f, h, y, z, by, fx, yfix, tol, least_squares, y_ref)
    K = np.zeros((n + m, n + m))
    K[:n, :n] = E
    K[n:, :n] = G
    K[:n, n:] = F * by
    K[n:, n:] = H * by + np.diag((~by).astype(float))
    rhs = -np.concatenate([f + F @ yfix, h + H @ yfix])
    try:
        sol = np.linalg.solve(K, rhs)
    except np.linalg.LinAlgError:
        sol = None
    ok = _acceptable(sol, n, fx, yfix, tol)
    if not ok and least_squares:
        sol = _least_squares(K, rhs, n, by, y if y_ref is None else np.asarray(y_ref, dtype=float))
        ok = (sol is not None and _acceptable(sol, n, fx, yfix, tol)
              and np.linalg.norm(K @ sol - rhs) <= 1e-10 * (1.0 + np.linalg.norm(rhs)))
    if not ok:
        return None, y, z, False
    x, u = sol[:n], sol[n:]
    u = np.maximum(u, 0.0)
    y_new = np.where(by, u, yfix)
    z_new = np.where(by, 0.0, u)
    return x, y_new, z_new, True


def _acceptable(sol, n: int, fx, yfix, tol: float) -> bool:
    """A finite solution whose y/z part is non-negative (to ``tol``) and whose fixed pairs are
    complementary."""
    if sol is None or not np.all(np.isfinite(sol)):
        return False
    u = sol[n:]
    return not (np.any(u < -tol) or np.any(np.abs(u[fx] * yfix[fx]) > tol))


def _least_squares(K, rhs, n: int, by, y_ref):
    """A solution of the singular system K w = rhs: the minimum-norm one plus the null-space
    component whose basic y are nearest to ``y_ref`` (the given point's split of a free
    redundancy); None when K has no null space (then there is nothing to choose)."""
    U, s, Vt = np.linalg.svd(K)
    if not s.size or not np.isfinite(s[0]) or s[0] == 0.0:
        return None
    keep = s > 1e-12 * s[0]
    if keep.all():
        return None
    sol = Vt[keep].T @ ((U[:, keep].T @ rhs) / s[keep])  # minimum norm
    Nb = Vt[~keep].T  # null-space basis (columns)
    sel = n + np.flatnonzero(by)
    if sel.size:
        t = np.linalg.lstsq(Nb[sel], y_ref[by] - sol[sel], rcond=None)[0]
        sol = sol + Nb @ t
    return sol


def _polish_reduced(E, F, G, H, f, h, y, z, by, fx, yfix, tol, least_squares, y_ref):
    """:func:`polish` on the unknowns (x, y_B) of the basic pairs B; z_N = −(G_N x + H_NB y_B
    + h_N + H_N y_fix) afterwards."""
    n, m = E.shape[0], H.shape[0]
    b, nb = np.flatnonzero(by), np.flatnonzero(~by)
    k = b.size
    Fy, Hy = F @ yfix, H @ yfix
    K = np.empty((n + k, n + k))
    K[:n, :n] = E
    K[:n, n:] = F[:, b]
    K[n:, :n] = G[b]
    K[n:, n:] = H[b][:, b]
    rhs = -np.concatenate([f + Fy, h[b] + Hy[b]])

    def full(sol):
        # a negative basic y rejects the point before the other rows are formed
        if sol is None or not np.all(np.isfinite(sol)) or (k and sol[n:].min() < -tol):
            return None
        u = np.empty(m)
        u[b] = sol[n:]
        u[nb] = -(G[nb] @ sol[:n] + H[nb][:, b] @ sol[n:] + h[nb] + Hy[nb])
        return np.concatenate([sol[:n], u])

    try:
        sol = full(np.linalg.solve(K, rhs))
    except np.linalg.LinAlgError:
        sol = None
    ok = _acceptable(sol, n, fx, yfix, tol)
    if not ok and least_squares:
        yr = (y if y_ref is None else np.asarray(y_ref, dtype=float))[b]
        red = _least_squares(K, rhs, n, np.ones(k, bool), yr) if k else None
        ok = (red is not None and np.linalg.norm(K @ red - rhs) <= 1e-10 * (1.0 + np.linalg.norm(rhs)))
        sol = full(red) if ok else None
        ok = ok and _acceptable(sol, n, fx, yfix, tol)
    if not ok:
        return None, y, z, False
    x, u = sol[:n], np.maximum(sol[n:], 0.0)
    return x, np.where(by, u, yfix), np.where(by, 0.0, u), True
