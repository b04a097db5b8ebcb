"""Newton (KKT) linear algebra for the interior-point LCP solver.

The Newton matrix of the residual (18) has the pattern (eq. 22)

    ∂r/∂w = [[E, F, 0], [G, H, I], [0, diag(z), diag(y)]].

Two interchangeable implementations solve ∂r/∂w · Δ = a for right-hand
sides a = (a1, a2, a3):

* :class:`StructuredKkt` (eqs. 23-30): the x-block is eliminated by its
  Schur complement and one of (Δy_i, Δz_i) per pair with the third row.
  E⁻¹, G E⁻¹, E⁻¹ F and S₀ = H − G E⁻¹ F are computed once per data set
  ("offline"); each iteration only factorises one m×m matrix, a diagonal
  update of S₀ (see :class:`_StructuredFactor`).
* :class:`DenseKkt`: LU of the full (n + 2m)-square matrix, the reference
  path.

Both work on batches (leading axis B) and on right-hand sides with a
trailing column axis k, so one call serves a Newton step (k = 1) and
implicit differentiation (k = number of parameters).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from .data import LcpMatrices

try:  # numpy's batched-solve kernel without the Python wrapper (about 6 µs less per call)
    from numpy.linalg import _umath_linalg as _ul

    _solve1 = _ul.solve1
except (ImportError, AttributeError):  # pragma: no cover - other numpy versions
    _solve1 = None

__all__ = ["StructuredKkt", "DenseKkt", "BatchLu", "make_kkt"]


class BatchLu:
    """LU factorisation of a stack of square matrices (B, k, k), reused by solves.

    Each matrix is factorised once with LAPACK getrf and every solve re-uses the
    factors (getrs).  For small matrices (k <= ``NUMPY_SOLVE_MAX``) in a stack,
    numpy's batched solve is faster than B separate getrf/getrs calls (it runs
    the batch loop in C) and is used instead for single right-hand sides; the
    LAPACK factors are then computed lazily, only if a many-column solve (the
    implicit derivatives) asks for them.  A singular matrix never raises: its
    solutions are zero and ``ok`` is False.
    """

    NUMPY_SOLVE_MAX = 24

    __slots__ = ("_a", "_factors", "ok")

    def __init__(self, a: np.ndarray):
        self._a = a
        self.ok = np.ones(a.shape[0], dtype=bool)
        self._factors = None
        if a.shape[0] == 1 or a.shape[1] > self.NUMPY_SOLVE_MAX:
            self._factorise()

    def _factorise(self):
        fs = []
        for i, ai in enumerate(self._a):
            lu, piv, info = lapack.dgetrf(ai)
            if info != 0 or not np.isfinite(lu[-1, -1]):
                self.ok[i] = False
            fs.append((lu, piv))
        self._factors = fs

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve A X = rhs for rhs of shape (B, k) or (B, k, c)."""
        if self._factors is None and (rhs.ndim == 2 or rhs.shape[2] == 1):
            if rhs.ndim == 2:
                if _solve1 is not None:
                    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                        x = _solve1(self._a, rhs, signature="dd->d")
                    if np.isfinite(x.sum()):
                        return x
                else:
                    try:
                        return np.linalg.solve(self._a, rhs[..., None])[..., 0]
                    except np.linalg.LinAlgError:
                        pass
            else:
                try:
                    return np.linalg.solve(self._a, rhs)
                except np.linalg.LinAlgError:
                    pass
            # some matrix is singular (or the result overflowed): find which, below
        if self._factors is None:
            self._factorise()
        out = np.empty_like(rhs)
        ok = self.ok
        for i, (lu, piv) in enumerate(self._factors):
            if ok[i]:
                out[i] = lapack.dgetrs(lu, piv, rhs[i])[0]
            else:
                out[i] = 0.0
        return out


class StructuredKkt:
    """Schur-complement Newton solves (eqs. 23-30), pre-factorised per data set."""

    kind = "structured"

    def __init__(self, mats: LcpMatrices):
        self.n, self.m = mats.n, mats.m
        E, F, G, H = mats.E, mats.F, mats.G, mats.H
        B, n = mats.batch_size, self.n
        if n:
            cond = np.linalg.cond(E)
            bad = ~np.isfinite(cond) | (cond > 1e14)
            if np.any(bad):
                raise ValueError(
                    f"E is singular or nearly so (condition number {np.max(cond):.3g} in batch "
                    f"entry {int(np.argmax(np.where(np.isfinite(cond), cond, np.inf)))}); the "
                    "structured solver needs an invertible E: use linear_solver='dense'"
                )
            Einv = np.linalg.inv(E)
        else:
            Einv = np.zeros((B, 0, 0))
        self.Einv = Einv
        self.GEinv = G @ Einv  # (B, m, n)
        self.EinvF = Einv @ F  # (B, n, m)
        self.S0 = H - G @ self.EinvF  # (B, m, m)   eq. 28, the constant part

    def take(self, index: np.ndarray) -> "StructuredKkt":
        """The KKT data of the batch entries ``index``."""
        out = StructuredKkt.__new__(StructuredKkt)
        out.n, out.m = self.n, self.m
        out.Einv, out.GEinv = self.Einv[index], self.GEinv[index]
        out.EinvF, out.S0 = self.EinvF[index], self.S0[index]
        return out

    def factor(self, y: np.ndarray, z: np.ndarray) -> "_StructuredFactor":
        """Factorise the condensed matrix at the point (y, z), shapes (B, m)."""
        return _StructuredFactor(self, y, z)

    def condensed_matrix(self, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The m×m matrix factorised at (y, z) (see :class:`_StructuredFactor`)."""
        return _StructuredFactor(self, y, z, factorise=False).matrix


class _StructuredFactor:
    """The condensed Newton system at one point (y, z) (eqs. 25-30).

    Eliminating x leaves S₀ Δy + Δz = ρ (S₀ = H − G E⁻¹ F, ρ = a2 − G E⁻¹ a1)
    and z ∘ Δy + y ∘ Δz = a3.  The paper eliminates Δz = (a3 − z ∘ Δy) / y
    everywhere, giving S₀ − diag(z / y); near a solution z / y grows without
    bound for inactive pairs and Δz inherits the rounding error of Δy times
    z / y.  Here each pair eliminates the variable of its *larger* partner:
    Δz_i = (a3_i − z_i Δy_i) / y_i when y_i ≥ z_i, Δy_i = (a3_i − y_i Δz_i) / z_i
    otherwise.  With u the kept unknowns, Δy = p + c ∘ u, Δz = q + e ∘ u and

        (S₀ diag(c) + diag(e)) u = ρ − S₀ p − q,

    |c|, |e| <= 1.  It is the same m×m solve as eq. 29 (a column scaling of
    S₀ − diag(z / y)), at the same cost, without the huge entries.
    """

    __slots__ = ("kkt", "y", "z", "lu", "matrix", "_c", "_e", "_iy", "_iz", "_rho", "_ex")

    def __init__(self, kkt: StructuredKkt, y, z, factorise: bool = True):
        self.kkt, self.y, self.z = kkt, y, z
        keep_y = y >= z
        t = np.minimum(y, z) / np.maximum(y, z)  # z / y where y is kept, else y / z
        self._c = np.where(keep_y, 1.0, -t)
        self._e = np.where(keep_y, -t, 1.0)
        self._iy = keep_y / y
        self._iz = ~keep_y / z
        S = kkt.S0 * self._c[:, None, :]
        m = kkt.m
        S.reshape(S.shape[0], m * m)[:, :: m + 1] += self._e
        self.matrix = S
        self.lu = BatchLu(S) if factorise else None

    @property
    def ok(self) -> np.ndarray:
        return self.lu.ok

    def prepare(self, r1: np.ndarray, r2: np.ndarray) -> None:
        """Cache the parts of a Newton step's right-hand side shared by the
        predictor and the corrector: a1 = −r1, a2 = −r2 (vectors (B, n), (B, m))."""
        k = self.kkt
        if k.n:
            self._rho = (k.GEinv @ r1[..., None])[..., 0] - r2
            self._ex = -(k.Einv @ r1[..., None])[..., 0]
        else:
            self._rho = -r2
            self._ex = r1[:, :0]

    def step(self, a3: np.ndarray, want_x: bool = True):
        """Newton step for a1 = −r1, a2 = −r2 (see :meth:`prepare`) and the
        complementarity right-hand side a3 (B, m); returns (Δx or None, Δy, Δz)."""
        k = self.kkt
        p = a3 * self._iz
        q = a3 * self._iy
        u = self.lu.solve(self._rho - (k.S0 @ p[..., None])[..., 0] - q)
        dy = p + self._c * u
        dz = q + self._e * u
        if not want_x:
            return None, dy, dz
        dx = self._ex - (k.EinvF @ dy[..., None])[..., 0] if k.n else self._ex
        return dx, dy, dz

    def solve(self, a1, a2, a3):
        """Δ for right-hand sides a1 (B, n, k), a2 (B, m, k), a3 (B, m, k) (eqs. 25-30)."""
        k = self.kkt
        rho = a2 - k.GEinv @ a1 if k.n else a2
        p = a3 * self._iz[..., None]
        q = a3 * self._iy[..., None]
        u = self.lu.solve(rho - k.S0 @ p - q)
        dy = p + self._c[..., None] * u
        dz = q + self._e[..., None] * u
        dx = k.Einv @ a1 - k.EinvF @ dy if k.n else a1
        return dx, dy, dz


class DenseKkt:
    """Dense LU of the full Newton matrix: the reference path."""

    kind = "dense"

    def __init__(self, mats: LcpMatrices):
        B, n, m = mats.batch_size, mats.n, mats.m
        self.n, self.m = n, m
        N = n + 2 * m
        J0 = np.zeros((B, N, N))
        J0[:, :n, :n] = mats.E
        J0[:, :n, n : n + m] = mats.F
        J0[:, n : n + m, :n] = mats.G
        J0[:, n : n + m, n : n + m] = mats.H
        J0[:, n : n + m, n + m :] = np.eye(m)
        self.J0 = J0
        rows = n + m + np.arange(m)
        self._zidx = rows * N + n + np.arange(m)  # flat indices of the diag(z) block
        self._yidx = rows * N + n + m + np.arange(m)  # flat indices of the diag(y) block

    def take(self, index: np.ndarray) -> "DenseKkt":
        """The KKT data of the batch entries ``index``."""
        out = DenseKkt.__new__(DenseKkt)
        out.n, out.m, out._zidx, out._yidx = self.n, self.m, self._zidx, self._yidx
        out.J0 = self.J0[index]
        return out

    def jacobian(self, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The full matrix ∂r/∂w at (y, z), shape (B, n + 2m, n + 2m)."""
        J = self.J0.copy()
        flat = J.reshape(J.shape[0], -1)
        flat[:, self._zidx] = z
        flat[:, self._yidx] = y
        return J

    def factor(self, y, z) -> "_DenseFactor":
        """Factor the KKT matrix at the iterate (y, z)."""
        return _DenseFactor(self, y, z)


class _DenseFactor:
    __slots__ = ("n", "m", "lu", "_a12")

    def __init__(self, kkt: DenseKkt, y, z):
        self.n, self.m = kkt.n, kkt.m
        self.lu = BatchLu(kkt.jacobian(y, z))

    @property
    def ok(self) -> np.ndarray:
        return self.lu.ok

    def prepare(self, r1: np.ndarray, r2: np.ndarray) -> None:
        self._a12 = -np.concatenate([r1, r2], axis=1)

    def step(self, a3: np.ndarray, want_x: bool = True):
        n, m = self.n, self.m
        d = self.lu.solve(np.concatenate([self._a12, a3], axis=1))
        return d[:, :n], d[:, n : n + m], d[:, n + m :]

    def solve(self, a1, a2, a3):
        n, m = self.n, self.m
        d = self.lu.solve(np.concatenate([a1, a2, a3], axis=1))
        return d[:, :n], d[:, n : n + m], d[:, n + m :]


def make_kkt(mats: LcpMatrices, linear_solver: str):
    """The KKT implementation named ``linear_solver`` ('structured' or 'dense')."""
    if linear_solver == "structured":
        return StructuredKkt(mats)
    if linear_solver == "dense":
        return DenseKkt(mats)
    raise ValueError(f"linear_solver must be 'structured' or 'dense', got {linear_solver!r}")
