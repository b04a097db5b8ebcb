"""LCP problem data in the paper's form (13) and its relaxed residual (18).

The problem: find x in R^n, y, z in R^m with

    E x + F y + f = 0
    G x + H y + z + h = 0
    y ∘ z = 0,   y, z >= 0.

θ = (E, F, G, H, f, h) is the problem data and w = (x, y, z) the variables.
In CI-MPC x is the next configuration, y the contact variables and z their
slacks (paper §III-B); the matrices are fixed per knot of a reference and
only (f, h) change online (§IV-B), which is why the solver separates the
matrices (pre-factorised once) from the vectors.

Every array may carry a leading batch axis of length B; the functions here
work on batched arrays internally and accept unbatched ones at the public
boundary.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LcpMatrices", "as_float_array", "check_vector_batch", "residual"]


def as_float_array(name: str, value) -> np.ndarray:
    """``value`` as a float64 array; TypeError naming ``name`` if not numeric."""
    if isinstance(value, (str, bytes)) or value is None:
        raise TypeError(f"{name} must be a numeric array, got {type(value).__name__}")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric array: {exc}") from None
    return arr


def _check_finite(name: str, arr: np.ndarray) -> None:
    # fast path: a finite sum means every entry is finite (an overflowing sum falls through)
    if arr.size and np.isfinite(arr.sum()):
        return
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or Inf")


@dataclass(frozen=True)
class LcpMatrices:
    """The constant blocks (E, F, G, H) of a batch of LCPs, shapes (B, ., .).

    Build with :meth:`create`, which validates shapes and finiteness.
    """

    E: np.ndarray  # (B, n, n)
    F: np.ndarray  # (B, n, m)
    G: np.ndarray  # (B, m, n)
    H: np.ndarray  # (B, m, m)

    @property
    def batch_size(self) -> int:
        """Number B of LCPs in the batch."""
        return self.H.shape[0]

    @property
    def n(self) -> int:
        """Size n of the free variable x (E is n × n)."""
        return self.E.shape[1]

    @property
    def m(self) -> int:
        """Number m of complementarity pairs (H is m × m)."""
        return self.H.shape[1]

    @classmethod
    def create(cls, E, F, G, H, *, batched: bool) -> "LcpMatrices":
        """Validate and stack the blocks.

        Args:
            E, F, G, H: the blocks of eq. 13, each (rows, cols) or, with
                ``batched=True``, (B, rows, cols).
            batched: whether the arrays carry a leading batch axis.
        Raises:
            TypeError: a block is not numeric.
            ValueError: wrong number of dimensions, non-square E or H,
                inconsistent sizes or batch lengths, NaN or Inf.
        """
        nd = 3 if batched else 2
        arrs = {}
        for name, val in (("E", E), ("F", F), ("G", G), ("H", H)):
            a = as_float_array(name, val)
            if a.ndim != nd:
                raise ValueError(
                    f"{name} must have {nd} dimensions "
                    f"({'(B, rows, cols)' if batched else '(rows, cols)'}), got shape {a.shape}"
                )
            _check_finite(name, a)
            arrs[name] = a if batched else a[None]
        E, F, G, H = arrs["E"], arrs["F"], arrs["G"], arrs["H"]
        if E.shape[1] != E.shape[2]:
            raise ValueError(f"E must be square, got shape {E.shape[1:]}")
        if H.shape[1] != H.shape[2]:
            raise ValueError(f"H must be square, got shape {H.shape[1:]}")
        n, m = E.shape[1], H.shape[1]
        if m == 0:
            raise ValueError("H must have at least one row (m >= 1 complementarity pairs)")
        if F.shape[1:] != (n, m):
            raise ValueError(f"F must have shape (n, m) = ({n}, {m}), got {F.shape[1:]}")
        if G.shape[1:] != (m, n):
            raise ValueError(f"G must have shape (m, n) = ({m}, {n}), got {G.shape[1:]}")
        B = E.shape[0]
        for name, a in (("F", F), ("G", G), ("H", H)):
            if a.shape[0] != B:
                raise ValueError(f"{name} has batch length {a.shape[0]}, E has {B}")
        if B == 0:
            raise ValueError("E: the batch is empty (B = 0)")
        return cls(E=E, F=F, G=G, H=H)

    def take(self, index: np.ndarray) -> "LcpMatrices":
        """The sub-batch ``index``."""
        return LcpMatrices(self.E[index], self.F[index], self.G[index], self.H[index])


def check_vector_batch(name: str, value, batch: int, size: int, batched: bool) -> np.ndarray:
    """Validate a vector argument, returned with shape (B, size)."""
    a = as_float_array(name, value)
    if batched:
        if a.ndim == 1 and a.shape[0] == size:  # the same vector for every problem
            a = np.broadcast_to(a, (batch, size))
        if a.shape != (batch, size):
            raise ValueError(f"{name} must have shape (B, {size}) = ({batch}, {size}), got {a.shape}")
    else:
        if a.shape != (size,):
            raise ValueError(f"{name} must have shape ({size},), got {a.shape}")
        a = a[None]
    _check_finite(name, a)
    return np.ascontiguousarray(a)


def residual(E, F, G, H, f, h, x, y, z, kappa: float = 0.0) -> np.ndarray:
    """Relaxed residual r(w; θ, κ) of eq. 18 for one problem.

    Returns the stacked vector [E x + F y + f; G x + H y + z + h; y ∘ z − κ 1]
    of length n + 2m.
    """
    mats = LcpMatrices.create(E, F, G, H, batched=False)
    n, m = mats.n, mats.m
    f = check_vector_batch("f", f, 1, n, False)[0]
    h = check_vector_batch("h", h, 1, m, False)[0]
    x = check_vector_batch("x", x, 1, n, False)[0]
    y = check_vector_batch("y", y, 1, m, False)[0]
    z = check_vector_batch("z", z, 1, m, False)[0]
    kappa = float(kappa)
    if not np.isfinite(kappa) or kappa < 0:
        raise ValueError(f"kappa must be finite and >= 0, got {kappa}")
    E, F, G, H = mats.E[0], mats.F[0], mats.G[0], mats.H[0]
    return np.concatenate([E @ x + F @ y + f, G @ x + H @ y + z + h, y * z - kappa])
