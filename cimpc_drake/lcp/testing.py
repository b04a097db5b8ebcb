"""Random LCPs of form (13) with a known complementary solution.

Used by the tests and the benchmark.  The reduced problem after eliminating
x is the standard LCP z = M y + q with M = G E⁻¹ F − H; M is made positive
definite (so a P-matrix: the solution is unique) by choosing H.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RandomLcp", "random_lcp", "random_lcp_batch", "standard_lcp_to_form13", "PlantedClass",
           "planted_classes", "planted_lcp_batch", "planted_problem_set", "planted_success", "relative_residual"]


@dataclass(frozen=True)
class RandomLcp:
    """Problem data and its known solution (x, y, z); batched shapes (B, ...)."""

    E: np.ndarray
    F: np.ndarray
    G: np.ndarray
    H: np.ndarray
    f: np.ndarray
    h: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    degenerate: np.ndarray  # (B,) number of pairs with y_i = z_i = 0

    def __getitem__(self, i) -> "RandomLcp":
        return RandomLcp(*(getattr(self, k)[i] for k in self.__dataclass_fields__))


def random_lcp_batch(rng: np.random.Generator, n: int, m: int, batch: int, *,
                     degenerate_probability: float = 0.0, skew: float = 0.5) -> RandomLcp:
    """``batch`` random LCPs of size (n, m) around known solutions.

    Args:
        rng: numpy random generator.
        n, m: sizes of x and of y (and z).
        batch: number of problems.
        degenerate_probability: probability of each complementarity pair being
            degenerate (y_i = z_i = 0) at the solution.
        skew: weight of the skew-symmetric (non-symmetric) part of M.
    """
    if n < 0 or m < 1 or batch < 1:
        raise ValueError(f"need n >= 0, m >= 1, batch >= 1; got n={n}, m={m}, batch={batch}")
    B = batch
    E = 2.0 * np.eye(n) + rng.standard_normal((B, n, n)) / np.sqrt(max(n, 1))
    F = rng.standard_normal((B, n, m))
    G = rng.standard_normal((B, m, n))
    L = rng.standard_normal((B, m, m)) / np.sqrt(m)
    K = rng.standard_normal((B, m, m)) / np.sqrt(m)
    M = L @ L.transpose(0, 2, 1) + 0.1 * np.eye(m) + skew * (K - K.transpose(0, 2, 1))
    Einv_F = np.linalg.solve(E, F) if n else np.zeros((B, 0, m))
    H = G @ Einv_F - M
    # complementary solution: active (y > 0), inactive (z > 0) or degenerate
    u = rng.random((B, m))
    dege = rng.random((B, m)) < degenerate_probability
    act = (u < 0.5) & ~dege
    ina = ~act & ~dege
    y = np.where(act, rng.uniform(0.1, 2.0, (B, m)), 0.0)
    z = np.where(ina, rng.uniform(0.1, 2.0, (B, m)), 0.0)
    x = rng.standard_normal((B, n))
    f = -(E @ x[..., None] + F @ y[..., None])[..., 0]
    h = -(G @ x[..., None] + H @ y[..., None])[..., 0] - z
    return RandomLcp(E, F, G, H, f, h, x, y, z, dege.sum(axis=1))


def random_lcp(rng: np.random.Generator, n: int, m: int, **kwargs) -> RandomLcp:
    """One random LCP (unbatched arrays); keyword arguments as :func:`random_lcp_batch`."""
    return random_lcp_batch(rng, n, m, 1, **kwargs)[0]


def standard_lcp_to_form13(M: np.ndarray, q: np.ndarray):
    """Blocks of form (13) for the standard LCP w = M y + q, w, y >= 0, wᵀy = 0.

    There is no x (n = 0); z plays w: G x + H y + z + h = 0 with H = −M, h = −q.
    Returns (E, F, G, H, f, h).
    """
    M = np.asarray(M, float)
    q = np.asarray(q, float)
    m = q.shape[0]
    return np.zeros((0, 0)), np.zeros((0, m)), np.zeros((m, 0)), -M, np.zeros(0), -q


# -- contact-like, badly scaled problems with planted solutions (issue 15) -----------

#: problem sizes (n, m) of the generated set: the paper's robots and a larger one
PLANTED_SIZES = ((2, 8), (4, 4), (7, 6), (9, 16), (11, 16), (18, 24), (30, 40))
#: condition numbers of E in the generated set
PLANTED_CONDS = (1.0, 1e2, 1e4)


@dataclass(frozen=True)
class PlantedClass:
    """One class of :func:`planted_lcp_batch` problems."""

    n: int
    m: int
    cond: float
    scaled: bool

    @property
    def name(self) -> str:
        """Label of the class: size, condition number and scaling."""
        return f"{self.n}x{self.m} cond={self.cond:.0e} {'scaled' if self.scaled else 'unscaled'}"


def planted_classes(sizes=PLANTED_SIZES, conds=PLANTED_CONDS) -> list[PlantedClass]:
    """Every (size, conditioning, row scaling on/off) class of the generated set."""
    return [PlantedClass(n, m, c, s) for (n, m) in sizes for c in conds for s in (False, True)]


def planted_lcp_batch(rng: np.random.Generator, n: int, m: int, batch: int, *, cond: float = 1.0,
                      degenerate_fraction: float = 0.1, scaled_fraction: float = 0.3,
                      row_scale: float = 1e3, min_eigenvalue: float = 1e-3,
                      skew: float = 0.3) -> RandomLcp:
    """Contact-like LCPs of form (13) around planted solutions (issue 15).

    * E = Q diag(1 … cond) Qᵀ (Q random orthogonal; geometric spacing);
    * M = G E⁻¹F − H a near-rank-deficient P-matrix: symmetric part with
      eigenvalues from 1 down to ``min_eigenvalue`` plus a skew part, so the
      solution is unique but badly conditioned;
    * ``degenerate_fraction`` of the pairs (rounded, at least one when > 0)
      have y_i = z_i = 0 at the solution, the others split active/inactive;
    * ``scaled_fraction`` of the rows of (G, H, h) are multiplied by
      ``row_scale`` or 1/``row_scale`` (at random), as when impulses in N·s
      meet metres and radians; the planted z is scaled with them (the z
      coefficient stays 1), so the planted point remains the unique solution.

    Returns a :class:`RandomLcp` (batched arrays).
    """
    if n < 0 or m < 1 or batch < 1:
        raise ValueError(f"need n >= 0, m >= 1, batch >= 1; got n={n}, m={m}, batch={batch}")
    if not cond >= 1:
        raise ValueError(f"cond must be >= 1, got {cond}")
    B = batch

    def orthogonal(k):
        Q, R = np.linalg.qr(rng.standard_normal((B, k, k)))
        return Q * np.sign(np.diagonal(R, axis1=1, axis2=2))[:, None, :]

    if n:
        Q = orthogonal(n)
        lam = np.logspace(0.0, np.log10(cond), n) if n > 1 else np.ones(1)
        E = (Q * lam[None, None, :]) @ Q.transpose(0, 2, 1)
    else:
        E = np.zeros((B, 0, 0))
    F = rng.standard_normal((B, n, m))
    G = rng.standard_normal((B, m, n))
    V = orthogonal(m)
    mu = np.logspace(0.0, np.log10(min_eigenvalue), m) if m > 1 else np.ones(1)
    K = rng.standard_normal((B, m, m)) / np.sqrt(m)
    M = (V * mu[None, None, :]) @ V.transpose(0, 2, 1) + skew * (K - K.transpose(0, 2, 1))
    EinvF = np.linalg.solve(E, F) if n else np.zeros((B, 0, m))
    H = G @ EinvF - M
    # planted complementary solution
    nd = int(round(degenerate_fraction * m)) if degenerate_fraction > 0 else 0
    nd = max(nd, 1) if degenerate_fraction > 0 else 0
    order = np.argsort(rng.random((B, m)), axis=1)
    dege = np.zeros((B, m), bool)
    np.put_along_axis(dege, order[:, :nd], True, axis=1)
    act = (rng.random((B, m)) < 0.5) & ~dege
    ina = ~act & ~dege
    y = np.where(act, rng.uniform(0.1, 2.0, (B, m)), 0.0)
    z = np.where(ina, rng.uniform(0.1, 2.0, (B, m)), 0.0)
    x = rng.standard_normal((B, n))
    f = -(E @ x[..., None] + F @ y[..., None])[..., 0]
    h = -(G @ x[..., None] + H @ y[..., None])[..., 0] - z
    # unit mismatch: some rows of (G, H, h) scaled by row_scale^±1 (and z with them)
    ns = int(round(scaled_fraction * m))
    s = np.ones((B, m))
    if ns:
        order = np.argsort(rng.random((B, m)), axis=1)[:, :ns]
        np.put_along_axis(s, order, np.where(rng.random((B, ns)) < 0.5, row_scale, 1.0 / row_scale), axis=1)
    G, H, h, z = G * s[..., None], H * s[..., None], h * s, z * s
    return RandomLcp(E, F, G, H, f, h, x, y, z, dege.sum(axis=1))


def planted_problem_set(seed: int, per_class: int, classes=None) -> list[tuple[PlantedClass, RandomLcp]]:
    """``per_class`` problems of every class (default :func:`planted_classes`), reproducible."""
    rng = np.random.default_rng(seed)
    out = []
    for c in planted_classes() if classes is None else classes:
        out.append((c, planted_lcp_batch(rng, c.n, c.m, per_class, cond=c.cond,
                                         scaled_fraction=0.3 if c.scaled else 0.0)))
    return out


def relative_residual(P: RandomLcp, x, y, z) -> np.ndarray:
    """Scale-invariant residual of (x, y, z) for the batched problems P, shape (B,).

    The largest of: each equality row's residual relative to the magnitude of
    its terms, |r_i| / (Σ_j |A_ij w_j| + |b_i|) (componentwise backward error),
    and the complementarity products y_i z_i relative to the scale of y
    (max(1, ‖y‖∞)) times the scale of z_i (its row's magnitude); negative entries
    count as violations relative to the same scales.
    """
    E, F, G, H, f, h = P.E, P.F, P.G, P.H, P.f, P.h
    mv = lambda A, v: (A @ v[..., None])[..., 0]  # noqa: E731
    absv = lambda A, v: (np.abs(A) @ np.abs(v)[..., None])[..., 0]  # noqa: E731
    r1 = mv(E, x) + mv(F, y) + f
    r2 = mv(G, x) + mv(H, y) + z + h
    d1 = absv(E, x) + absv(F, y) + np.abs(f)
    d2 = absv(G, x) + absv(H, y) + np.abs(z) + np.abs(h)
    tiny = np.finfo(float).tiny
    e1 = np.abs(r1) / np.maximum(d1, tiny) if r1.shape[-1] else np.zeros(r1.shape[:-1] + (1,))
    e2 = np.abs(r2) / np.maximum(d2, tiny)
    ys = np.maximum(np.abs(y).max(axis=-1, keepdims=True), 1.0)
    zs = np.maximum(d2, tiny)
    yr, zr = y / ys, z / zs
    comp = np.maximum(np.maximum(yr * zr, 0.0), np.maximum(-yr, -zr))
    return np.maximum(np.maximum(e1.max(axis=-1), e2.max(axis=-1)), comp.max(axis=-1))


def planted_success(P: RandomLcp, R, *, residual_tol: float = 1e-6, x_tol: float = 1e-2) -> np.ndarray:
    """Per problem: converged status, :func:`relative_residual` ≤ ``residual_tol``
    and ‖x − x*‖∞ ≤ ``x_tol`` · max(1, ‖x*‖∞) for the planted x*."""
    status = np.atleast_1d(np.asarray(R.status))
    rel = relative_residual(P, R.x, R.y, R.z)
    xs = np.maximum(np.abs(P.x).max(axis=-1), 1.0) if P.x.shape[-1] else np.ones(status.shape)
    xerr = np.abs(R.x - P.x).max(axis=-1) if P.x.shape[-1] else np.zeros(status.shape)
    return (status == 0) & (rel <= residual_tol) & (xerr <= x_tol * xs)
