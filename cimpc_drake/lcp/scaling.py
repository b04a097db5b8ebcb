"""Equilibration of LCPs of form (13) (Ruiz scaling of [[E, F], [G, H]]).

The problem E x + F y + f = 0, G x + H y + z + h = 0, y ∘ z = 0 is solved in
scaled variables x = C_x x̂, y = C_y ŷ, z = ẑ / D_2 with the rows scaled by
D_1, D_2:

    Ê = D_1 E C_x,  F̂ = D_1 F C_y,  Ĝ = D_2 G C_x,  Ĥ = D_2 H C_y,
    f̂ = D_1 f,      ĥ = D_2 h,

an LCP of the same form (the z coefficient D_2 is absorbed by ẑ = D_2 z)
with the same solutions mapped one to one, and ŷ_i ẑ_i = ω_i y_i z_i with the
pair weights ω = D_2 / C_y.  Row and column factors come from Ruiz's
iteration (each pass divides every row and column by the square root of its
∞-norm, so all of them tend to norm one), with the free common factor between
rows and columns chosen so that the weights ω have geometric mean one; they
are rounded to powers of two,
so scaling and unscaling are exact in floating point.  They are chosen once
per data set (per member of a batch) from the matrices alone and reused for
every right-hand side (f, h), warm start and derivative.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .data import LcpMatrices

__all__ = ["LcpScaling", "ruiz_scaling", "SCALING_METHODS"]

SCALING_METHODS = ("ruiz", "none")


@dataclass(frozen=True)
class LcpScaling:
    """Row factors ``row`` = [D_1, D_2] and column factors ``col`` = [C_x, C_y],
    shapes (B, n + m); ``vector`` = [row, col, 1/row, 1/col, ω, 1/ω]
    (B, 4(n + m) + 2m) in the compiled kernel's layout."""

    row: np.ndarray
    col: np.ndarray
    n: int

    @property
    def vector(self) -> np.ndarray:
        """[row, col, 1/row, 1/col, ω, 1/ω] (B, 4(n + m) + 2m), the compiled kernel's layout."""
        om = self.weights
        return np.ascontiguousarray(np.concatenate([self.row, self.col, 1.0 / self.row, 1.0 / self.col, om,
                                                    1.0 / om], axis=1))

    @property
    def weights(self) -> np.ndarray:
        """ω = D_2 / C_y: ŷ ∘ ẑ = ω ∘ y ∘ z."""
        return self.row[:, self.n:] / self.col[:, self.n:]

    def take(self, index) -> "LcpScaling":
        """The scaling of the batch entries ``index``."""
        return LcpScaling(self.row[index], self.col[index], self.n)

    def apply(self, mats: LcpMatrices) -> LcpMatrices:
        """The scaled blocks (Ê, F̂, Ĝ, Ĥ)."""
        n = self.n
        d1, d2 = self.row[:, :n, None], self.row[:, n:, None]
        cx, cy = self.col[:, None, :n], self.col[:, None, n:]
        return LcpMatrices(E=d1 * mats.E * cx, F=d1 * mats.F * cy, G=d2 * mats.G * cx, H=d2 * mats.H * cy)

    # -- caller units <-> scaled units (batched (B, .) arrays) ----------------
    def to_scaled(self, W: np.ndarray) -> np.ndarray:
        """w = (x, y, z) -> ŵ = (x / C_x, y / C_y, D_2 z)."""
        n, k = self.n, self.row.shape[1]
        out = np.empty_like(W)
        out[:, :k] = W[:, :k] / self.col
        out[:, k:] = W[:, k:] * self.row[:, n:]
        return out

    def to_caller(self, W: np.ndarray) -> np.ndarray:
        """ŵ -> w (the inverse of :meth:`to_scaled`)."""
        n, k = self.n, self.row.shape[1]
        out = np.empty_like(W)
        out[:, :k] = W[:, :k] * self.col
        out[:, k:] = W[:, k:] / self.row[:, n:]
        return out


def ruiz_scaling(mats: LcpMatrices, iterations: int = 12) -> LcpScaling:
    """Ruiz equilibration of K = [[E, F], [G, H]] (per batch member).

    Zero rows or columns keep the factor one.  Factors are powers of two.
    """
    E, F, G, H = mats.E, mats.F, mats.G, mats.H
    B, n, m = mats.batch_size, mats.n, mats.m
    K = np.abs(np.concatenate([np.concatenate([E, F], axis=2), np.concatenate([G, H], axis=2)], axis=1))
    r = np.ones((B, n + m))
    c = np.ones((B, n + m))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for _ in range(iterations):
            Ks = r[:, :, None] * K * c[:, None, :]
            rn = Ks.max(axis=2)
            cn = Ks.max(axis=1)
            # zero (or overflowing) rows and columns keep their factor
            rn = np.where((rn > 0) & np.isfinite(rn), rn, 1.0)
            cn = np.where((cn > 0) & np.isfinite(cn), cn, 1.0)
            r /= np.sqrt(rn)
            c /= np.sqrt(cn)
            if np.abs(rn - 1).max(initial=0.0) < 0.5 and np.abs(cn - 1).max(initial=0.0) < 0.5:
                break
    # the split of a common factor between rows and columns is free (t r, c / t give the
    # same scaled matrix); choose it so that the pair weights ω = D_2 / C_y have geometric
    # mean one: the complementarity products keep their overall size
    lr, lc = np.log2(r), np.log2(c)
    if m:
        t = -0.5 * np.mean(lr[:, n:] - lc[:, n:], axis=1, keepdims=True)
        lr, lc = lr + t, lc - t
    # powers of two: exact scaling; bounded so that the products stay representable
    lr = np.where(np.isfinite(lr), lr, 0.0)
    lc = np.where(np.isfinite(lc), lc, 0.0)
    r = np.exp2(np.clip(np.round(lr), -400, 400))
    c = np.exp2(np.clip(np.round(lc), -400, 400))
    return LcpScaling(row=np.ascontiguousarray(r), col=np.ascontiguousarray(c), n=n)


def identity_scaling(mats: LcpMatrices) -> LcpScaling:
    """No scaling (all factors one)."""
    B, k = mats.batch_size, mats.n + mats.m
    return LcpScaling(row=np.ones((B, k)), col=np.ones((B, k)), n=mats.n)
