"""Random LCPs of form (13) with a known complementary solution.

Used by the tests and the benchmark.  The reduced problem after eliminating
x is the standard LCP z = M y + q with M = G E⁻¹ F − H; M is made positive
definite (so a P-matrix: the solution is unique) by choosing H.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RandomLcp", "random_lcp", "random_lcp_batch", "standard_lcp_to_form13"]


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
