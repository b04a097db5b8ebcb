"""Batched primal-dual interior-point solver for LCPs of form (13).

Algorithm 1 of the paper with a Mehrotra predictor-corrector (§III-C, §IV-C):

1. affine (predictor) step Δ_aff for the residual (18) with κ = 0 (in relaxed
   mode with the target κ, so the last steps are Newton steps on the
   central-path equations);
2. step to the boundary α_aff, μ = yᵀz/m, μ_aff at the affine point,
   centring σ = (μ_aff/μ)³ clipped to [0, 1], target κ = max(σμ, κ_floor);
3. corrector: the complementarity right-hand side gets the second-order term
   Δy_aff ∘ Δz_aff, solved with the same factorisation;
4. fraction to the boundary τ = max(τ_min, 1 − v_c) keeps y, z > 0
   (v_c the complementarity violation; in relaxed mode relative to κ); a
   corrector step shorter than 0.1 is retried without the second-order term
   (which can cancel the centring of a pair far below its target);
5. backtracking: up to ``max_backtracks`` halvings while neither the equality
   violation nor the complementarity violation decreases.

Every iteration is vectorised over the batch; each problem has its own step
length and convergence flag, and problems that finish leave the working set.

Equilibration (:mod:`cimpc_drake.lcp.scaling`): by default the iteration runs
on the Ruiz-scaled problem Ê = D₁ E C_x, F̂ = D₁ F C_y, Ĝ = D₂ G C_x,
Ĥ = D₂ H C_y, f̂ = D₁ f, ĥ = D₂ h (ŵ = (x/C_x, y/C_y, D₂ z), factors powers of
two, chosen once per data set in :class:`FactoredLcp`), whose rows and columns
of [[Ê, F̂], [Ĝ, Ĥ]] have ∞-norm about one.  Results, warm starts and
derivatives are in the caller's units.

Two modes (§IV-G) and their scale-aware tolerances:

* ``"converge"``: stop when the *scaled* equality residual
  ‖D₁(Ex+Fy+f), D₂(Gx+Hy+z+h)‖∞ ≤ residual_tol and the scaled
  complementarity max_i ω_i y_i z_i ≤ kappa_tol, ω = D₂/C_y (the simulator's
  setting, κ → 0).  Each equation is thus measured relative to the size of
  its coefficients and each product relative to its pair's units; for a
  problem that is already equilibrated (all factors one) these are the plain
  absolute tests.
* ``"relaxed"``: stop on the central path at a fixed κ = ``kappa`` *in the
  caller's units*, y_i z_i = κ for every pair (the scaled problem targets
  ŷ_i ẑ_i = κ ω_i): scaled equality residual ≤ residual_tol and
  max|y∘z − κ| ≤ centrality_tol·κ.  The solution is then a smooth function
  of the data, differentiable by :meth:`LcpResult.sensitivity` (eqs. 15-17),
  and it does not depend on the scaling.

``FactoredLcp(..., scaling="none")`` turns equilibration off (all factors
one: the tests are then absolute, as before the scaling existed).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, fields
from typing import NamedTuple

import numpy as np

from . import kernel as _kernel
from .data import LcpMatrices, as_float_array, check_vector_batch
from .kkt import make_kkt
from .scaling import SCALING_METHODS, LcpScaling, identity_scaling, ruiz_scaling

__all__ = [
    "LcpStatus",
    "LcpSolverOptions",
    "LcpResult",
    "LcpDerivatives",
    "FactoredLcp",
    "solve",
    "solve_batch",
]


class LcpStatus(enum.IntEnum):
    """Termination status of one LCP solve."""

    CONVERGED = 0
    ITERATION_LIMIT = 1
    LINE_SEARCH_FAILURE = 2  # the step length collapsed (no progress possible)
    NUMERICAL_FAILURE = 3  # singular Newton matrix or non-finite step
    DIVERGED = 4  # iterates grew without bound (typically an infeasible LCP)


@dataclass(frozen=True)
class LcpSolverOptions:
    """Settings of the interior-point iteration (defaults: the simulator's).

    Attributes:
        mode: ``"converge"`` (drive κ to ``kappa_tol``) or ``"relaxed"``
            (stop on the central path at ``kappa``).
        kappa: relaxed-mode central-path value κ (CI-MPC uses 1e-4 to 2e-4).
        kappa_tol: converge-mode tolerance on the scaled complementarity
            max(ω ∘ y ∘ z) (see the module docstring; ω = 1 unscaled).
        residual_tol: tolerance on the scaled equality residual ‖D r‖∞ (D
            the row factors of the equilibration; D = 1 unscaled).
        centrality_tol: relaxed mode: tolerance on max|y∘z − κ| relative to κ.
        max_iterations: iteration limit.
        undercut: converge mode: the centring target never goes below
            ``kappa_tol / undercut``.
        max_backtracks: line-search halvings per iteration.
        step_fraction: smallest fraction-to-the-boundary factor τ_min.
        initial_slack: cold start y = z = initial_slack, x = 0.
        warm_start_floor: warm-started y and z are raised to at least this.
        min_step: a step length below this ends the solve (line-search failure).
        max_norm: an iterate larger than this (∞-norm) ends the solve (diverged).
    """

    mode: str = "converge"
    kappa: float = 1e-4
    kappa_tol: float = 1e-8
    residual_tol: float = 1e-8
    centrality_tol: float = 1e-2
    max_iterations: int = 100
    undercut: float = 10.0
    max_backtracks: int = 3
    step_fraction: float = 0.95
    initial_slack: float = 1.0
    warm_start_floor: float = 1e-8
    min_step: float = 1e-12
    max_norm: float = 1e12

    def __post_init__(self):
        self._validate()
        object.__setattr__(self, "_kernel_vector", _options_vector(self))

    def _validate(self):
        if self.mode not in ("converge", "relaxed"):
            raise ValueError(f"mode must be 'converge' or 'relaxed', got {self.mode!r}")
        for f in fields(self):
            if f.name == "mode":
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise TypeError(f"{f.name} must be a number, got {type(v).__name__}")
            if not np.isfinite(v) or v <= 0:
                if f.name == "max_backtracks" and v == 0:
                    continue
                raise ValueError(f"{f.name} must be finite and positive, got {v}")
        if int(self.max_iterations) != self.max_iterations:
            raise ValueError(f"max_iterations must be an integer, got {self.max_iterations}")
        if int(self.max_backtracks) != self.max_backtracks:
            raise ValueError(f"max_backtracks must be an integer, got {self.max_backtracks}")
        if not self.step_fraction < 1:
            raise ValueError(f"step_fraction must be in (0, 1), got {self.step_fraction}")

    @classmethod
    def relaxed(cls, kappa: float = 1e-4, **kwargs) -> "LcpSolverOptions":
        """Options for CI-MPC planning: stop on the central path at ``kappa``."""
        return cls(mode="relaxed", kappa=kappa, **kwargs)


class LcpDerivatives(NamedTuple):
    """∂(x, y, z)/∂(f, h) at a solution; batched shapes (B, rows, cols)."""

    dx_df: np.ndarray
    dx_dh: np.ndarray
    dy_df: np.ndarray
    dy_dh: np.ndarray
    dz_df: np.ndarray
    dz_dh: np.ndarray


@dataclass(eq=False)
class LcpResult:
    """Solution of one LCP or a batch (leading axis B when ``batched``).

    Attributes:
        x, y, z: the last iterate (the solution when converged); never NaN.
        status: :class:`LcpStatus` (one problem) or an int array of them.
        iterations: Newton iterations taken.
        residual: ‖(Ex+Fy+f, Gx+Hy+z+h)‖∞ at the returned point, in the caller's
            units (the convergence test uses the scaled residual).
        complementarity: max(y ∘ z) at the returned point.
        centrality: max|y∘z − κ| (relaxed mode; equals complementarity in
            converge mode).
        kappa: the central-path value of the returned point, mean(y ∘ z).
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    status: object
    iterations: object
    residual: object
    complementarity: object
    centrality: object
    kappa: object
    batched: bool
    options: LcpSolverOptions
    _lcp: "FactoredLcp" = field(repr=False)
    _factor: object = field(default=None, repr=False)

    @property
    def converged(self):
        """True where the solve converged (bool, or bool array when batched)."""
        return np.asarray(self.status) == LcpStatus.CONVERGED if self.batched else (
            self.status == LcpStatus.CONVERGED
        )

    # -- implicit differentiation (eqs. 15-17) ------------------------------
    def _newton_solve(self, a1, a2, a3):
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return self._newton_solve_impl(a1, a2, a3)

    def _newton_solve_impl(self, a1, a2, a3):
        """Solve ∂r/∂w Δ = (a1, a2, a3) at the returned point; batched (B, ., k) arrays
        (a3 may be None for zero).  Returns (Δ (B, N, k), ok (B,)), Δ = 0 where singular."""
        lcp = self._lcp
        if lcp.backend == "compiled":
            W = np.concatenate([self.x, self.y, self.z], axis=-1)
            W = W if self.batched else W[None]
            c = np.ascontiguousarray
            out, ok = _kernel.sensitivity(lcp.linear_solver == "structured", lcp._A, lcp._pre, lcp._sc, c(W),
                                          c(a1), c(a2), None if a3 is None else c(a3))
            return out, ok
        n, sc = lcp.n, lcp._scale
        if self._factor is None:
            W = np.concatenate([self.x, self.y, self.z], axis=-1)
            W = sc.to_scaled(W if self.batched else W[None])
            self._factor = lcp._kkt.factor(W[:, n : n + lcp.m], W[:, n + lcp.m :])
        fac = self._factor
        if a3 is None:
            a3 = np.zeros((a2.shape[0], lcp.m, a2.shape[2]))
        # the Newton system in scaled units: rows times (D1, D2, ω), unknowns (x/Cx, y/Cy, D2 z)
        a1 = a1 * sc.row[:, :n, None]
        a2 = a2 * sc.row[:, n:, None]
        a3 = a3 * sc.weights[:, :, None]
        dx, dy, dz = fac.solve(a1, a2, a3)
        out = np.concatenate([dx * sc.col[:, :n, None], dy * sc.col[:, n:, None], dz / sc.row[:, n:, None]],
                             axis=1)
        ok = fac.ok & np.isfinite(out).all(axis=(1, 2))
        out[~ok] = 0.0
        return out, ok

    @property
    def sensitivity_ok(self):
        """False where the Newton matrix at the solution is singular (derivatives then zero)."""
        lcp = self._lcp
        B, n, m = lcp.batch_size, lcp.n, lcp.m
        _, ok = self._newton_solve(np.zeros((B, n, 1)), np.zeros((B, m, 1)), None)
        return ok if self.batched else bool(ok[0])

    def sensitivity_general(self, dr_dtheta) -> np.ndarray:
        """∂w*/∂θ = −(∂r/∂w)⁻¹ ∂r/∂θ (eq. 17) for a general ∂r/∂θ.

        Args:
            dr_dtheta: (n + 2m, k), or (B, n + 2m, k) when batched.
        Returns:
            ∂(x, y, z)/∂θ stacked, same shape as ``dr_dtheta``.
        """
        n, m = self._lcp.n, self._lcp.m
        a = as_float_array("dr_dtheta", dr_dtheta)
        if not self.batched:
            a = a[None]
        if a.ndim != 3 or a.shape[:2] != (self._lcp.batch_size, n + 2 * m):
            raise ValueError(
                f"dr_dtheta must have shape {'(B, ' if self.batched else '('}{n + 2 * m}, k), got "
                f"{np.shape(dr_dtheta)}"
            )
        if not np.isfinite(a).all():
            raise ValueError("dr_dtheta contains NaN or Inf")
        out, _ = self._newton_solve(-a[:, :n], -a[:, n : n + m], -a[:, n + m :])
        return out if self.batched else out[0]

    def sensitivity(self, df_dtheta=None, dh_dtheta=None):
        """∂(x, y, z)/∂θ when only f and h depend on θ (as in CI-MPC, eq. 20).

        Args:
            df_dtheta: ∂f/∂θ, (n, k) or (B, n, k); None means zero.
            dh_dtheta: ∂h/∂θ, (m, k) or (B, m, k); None means zero.
        Returns:
            (dx, dy, dz) with shapes (.., n, k), (.., m, k), (.., m, k).
        """
        lcp = self._lcp
        n, m, B = lcp.n, lcp.m, lcp.batch_size
        if df_dtheta is None and dh_dtheta is None:
            raise ValueError("df_dtheta and dh_dtheta: give at least one")
        mats = {}
        k = None
        for name, val, rows in (("df_dtheta", df_dtheta, n), ("dh_dtheta", dh_dtheta, m)):
            if val is None:
                continue
            a = as_float_array(name, val)
            if not self.batched:
                a = a[None]
            if a.ndim != 3 or a.shape[:2] != (B, rows):
                raise ValueError(f"{name} must have {rows} rows (and batch {B}), got shape {np.shape(val)}")
            if k is not None and a.shape[2] != k:
                raise ValueError(f"{name} has {a.shape[2]} columns, the other has {k}")
            if not np.isfinite(a).all():
                raise ValueError(f"{name} contains NaN or Inf")
            k = a.shape[2]
            mats[name] = a
        a1 = -mats["df_dtheta"] if "df_dtheta" in mats else np.zeros((B, n, k))
        a2 = -mats["dh_dtheta"] if "dh_dtheta" in mats else np.zeros((B, m, k))
        out, _ = self._newton_solve(a1, a2, None)
        dx, dy, dz = out[:, :n], out[:, n : n + m], out[:, n + m :]
        if self.batched:
            return dx, dy, dz
        return dx[0], dy[0], dz[0]

    def derivatives(self) -> LcpDerivatives:
        """∂(x, y, z)/∂f and ∂(x, y, z)/∂h, all blocks (eq. 17)."""
        lcp = self._lcp
        n, m, B = lcp.n, lcp.m, lcp.batch_size
        k = n + m
        if lcp.backend == "compiled":
            # identity right-hand sides: the kernel's dedicated path (no products with them)
            W = np.concatenate([self.x, self.y, self.z], axis=-1)
            out, _ = _kernel.derivatives(lcp.linear_solver == "structured", lcp._A, lcp._pre, lcp._sc,
                                         W if self.batched else W[None])
            if not self.batched:
                out = out[0]
            dx, dy, dz = out[..., :n, :], out[..., n : n + m, :], out[..., n + m :, :]
            return LcpDerivatives(dx[..., :n], dx[..., n:], dy[..., :n], dy[..., n:], dz[..., :n], dz[..., n:])
        eye = np.eye(k) if not self.batched else np.broadcast_to(np.eye(k), (B, k, k))
        dx, dy, dz = self.sensitivity(eye[..., :n, :], eye[..., n:, :])
        f_cols, h_cols = (Ellipsis, slice(0, n)), (Ellipsis, slice(n, k))
        return LcpDerivatives(dx[f_cols], dx[h_cols], dy[f_cols], dy[h_cols], dz[f_cols], dz[h_cols])


class FactoredLcp:
    """A batch of LCPs with fixed (E, F, G, H), pre-factorised once.

    The "offline" part of §IV-B: for the structured solver E⁻¹, G E⁻¹, E⁻¹F and
    H − G E⁻¹ F are computed here; :meth:`solve` then takes new (f, h) for
    every call (in CI-MPC they carry the configurations and inputs).

    Args:
        E, F, G, H: blocks of eq. 13, shapes (n, n), (n, m), (m, n), (m, m),
            or with a leading batch axis B when ``batched``.
        batched: whether the blocks carry a leading batch axis.
        linear_solver: ``"structured"`` (Schur complement, eqs. 23-30) or
            ``"dense"`` (LU of the full Newton matrix, the reference path).
        backend: ``"auto"`` (the compiled loop when it is built, else numpy),
            ``"compiled"`` or ``"numpy"``.  Both run the same algorithm; the
            numpy one is the reference and supports ``trace``.
        scaling: ``"ruiz"`` (default: equilibrate once here, see the module
            docstring) or ``"none"``.
    """

    def __init__(self, E, F, G, H, *, batched: bool = False, linear_solver: str = "structured",
                 backend: str = "auto", scaling: str = "ruiz"):
        if backend not in ("auto", "compiled", "numpy"):
            raise ValueError(f"backend must be 'auto', 'compiled' or 'numpy', got {backend!r}")
        if backend == "compiled" and not _kernel.available():
            raise ValueError(f"backend 'compiled' is not available: {_kernel.load_error()}")
        if scaling not in SCALING_METHODS:
            raise ValueError(f"scaling must be one of {SCALING_METHODS}, got {scaling!r}")
        if linear_solver not in ("structured", "dense"):
            raise ValueError(f"linear_solver must be 'structured' or 'dense', got {linear_solver!r}")
        self._mats = LcpMatrices.create(E, F, G, H, batched=batched)
        self._dims = (self._mats.batch_size, self._mats.n, self._mats.m)
        self._cold = None
        self.batched = batched
        self.scaling = scaling
        self._scale: LcpScaling = (ruiz_scaling(self._mats) if scaling == "ruiz"
                                   else identity_scaling(self._mats))
        # the iteration's data: the equilibrated blocks
        mats = self._scale.apply(self._mats) if scaling == "ruiz" else self._mats
        self._sc = self._scale.vector if scaling == "ruiz" else None
        self._kkt = make_kkt(mats, linear_solver)
        self.linear_solver = linear_solver
        self.backend = "compiled" if backend == "auto" and _kernel.available() else (
            "numpy" if backend == "auto" else backend)
        B, n, m = mats.batch_size, mats.n, mats.m
        A = np.zeros((B, n + m, n + 2 * m))
        A[:, :n, :n], A[:, :n, n : n + m] = mats.E, mats.F
        A[:, n:, :n], A[:, n:, n : n + m] = mats.G, mats.H
        A[:, n:, n + m :] = np.eye(m)
        self._A = A  # equality rows of the scaled r(ŵ): [[Ê, F̂, 0], [Ĝ, Ĥ, I]]
        self._pre = None
        if self.backend == "compiled":
            k = self._kkt
            # the kernel takes S0 transposed (its columns are read contiguously)
            self._pre = ((k.Einv, k.GEinv, k.EinvF, np.ascontiguousarray(k.S0.transpose(0, 2, 1)))
                         if linear_solver == "structured" else None)
            self._consts = _kernel.check_arrays((A,) + (self._pre or (None,) * 4) + (self._sc,))

    def take(self, index) -> "FactoredLcp":
        """The sub-batch ``index`` (int array or slice), sharing nothing mutable and
        re-using the pre-factorisation (no new offline work)."""
        if not self.batched:
            raise ValueError("take: only a batched FactoredLcp has sub-batches")
        out = FactoredLcp.__new__(FactoredLcp)
        out._mats = self._mats.take(index)
        out._dims = (out._mats.batch_size, out._mats.n, out._mats.m)
        out._cold = None
        out.batched = True
        out.scaling = self.scaling
        out._scale = self._scale.take(index)
        out._sc = None if self._sc is None else np.ascontiguousarray(self._sc[index])
        out._kkt = self._kkt.take(index)
        out.linear_solver, out.backend = self.linear_solver, self.backend
        out._A = np.ascontiguousarray(self._A[index])
        out._pre = None
        if out.backend == "compiled":
            k = out._kkt
            if out.linear_solver == "structured":
                out._pre = tuple(np.ascontiguousarray(a) for a in (k.Einv, k.GEinv, k.EinvF,
                                                                    k.S0.transpose(0, 2, 1)))
                k.Einv, k.GEinv, k.EinvF = out._pre[:3]
            out._consts = _kernel.check_arrays((out._A,) + (out._pre or (None,) * 4) + (out._sc,))
        return out

    def kernel_data(self) -> tuple:
        """(structured, constants) of the compiled kernel for this batch: the arrays a kernel
        entry point such as ``_ipm_kernel.gn_search`` reads in place (backend "compiled" only)."""
        if self.backend != "compiled":
            raise ValueError("kernel_data: the backend is not 'compiled'")
        return self.linear_solver == "structured", self._consts

    @property
    def n(self) -> int:
        """Size n of the free variable x."""
        return self._dims[1]

    @property
    def m(self) -> int:
        """Number m of complementarity pairs."""
        return self._dims[2]

    @property
    def batch_size(self) -> int:
        """Number B of LCPs in the batch."""
        return self._dims[0]

    def _cold_start(self, slack: float) -> np.ndarray:
        """A fresh cold-start point (x = 0, y = z = ``slack``), copied from a cached one."""
        c = self._cold
        if c is None or c[0] != slack:
            B, n, m = self._dims
            w = np.empty((B, n + 2 * m))
            w[:, :n] = 0.0
            w[:, n:] = slack
            self._cold = c = (slack, w)
        return c[1].copy()

    @property
    def matrices(self) -> LcpMatrices:
        """The blocks (E, F, G, H) in the caller's units."""
        return self._mats

    @property
    def equilibration(self) -> LcpScaling:
        """The row and column factors of the equilibration (all one with ``scaling="none"``)."""
        return self._scale

    def solve(self, f, h, *, options: LcpSolverOptions | None = None, warm_start=None,
              trace: list | None = None) -> LcpResult:
        """Solve with vectors f (n,) and h (m,) (or (B, n), (B, m) when batched).

        Args:
            f, h: the vectors of eq. 13.
            options: :class:`LcpSolverOptions` (default: converge mode).
            warm_start: optional (x, y, z) initial point (y, z are raised to
                ``options.warm_start_floor``).
            trace: optional list; each iteration appends a tuple
                (batch indices of the working set, their iterates w = (x, y, z)
                in the caller's units) before the Newton step (for diagnostics
                and tests).
        Returns:
            :class:`LcpResult`. Never raises on a numerical failure; the
            status says what happened and the arrays are finite.
        """
        if options is None:
            options = LcpSolverOptions()
        elif not isinstance(options, LcpSolverOptions):
            raise TypeError(f"options must be LcpSolverOptions, got {type(options).__name__}")
        B, n, m = self._dims
        bt = self.batched
        compiled = self.backend == "compiled" and trace is None
        # the compiled kernel checks finiteness itself (before solving), so well-formed
        # float64 arrays skip the Python-side check
        fk = _as_kernel_vector(f, B, n, bt) if compiled else None
        hk = _as_kernel_vector(h, B, m, bt) if compiled else None
        f = check_vector_batch("f", f, B, n, bt) if fk is None else fk
        h = check_vector_batch("h", h, B, m, bt) if hk is None else hk
        if warm_start is None:
            w0 = self._cold_start(options.initial_slack)
        else:
            w0 = np.empty((B, n + 2 * m))
            if len(warm_start) != 3:
                raise ValueError("warm_start must be a tuple (x, y, z)")
            xs, ys, zs = warm_start
            xk, yk, zk = (_as_kernel_vector(a, B, k, bt) for a, k in ((xs, n), (ys, m), (zs, m)))
            if xk is not None and yk is not None and zk is not None and np.isfinite(
                    xk.sum() + yk.sum() + zk.sum()):
                # well-formed finite float64 arrays (the usual case): no copies, one check
                w0[:, :n] = xk
                np.maximum(yk, options.warm_start_floor, out=w0[:, n : n + m])
                np.maximum(zk, options.warm_start_floor, out=w0[:, n + m :])
            else:
                w0[:, :n] = check_vector_batch("warm_start x", xs, B, n, bt)
                w0[:, n : n + m] = np.maximum(check_vector_batch("warm_start y", ys, B, m, bt),
                                              options.warm_start_floor)
                w0[:, n + m :] = np.maximum(check_vector_batch("warm_start z", zs, B, m, bt),
                                            options.warm_start_floor)
        if compiled:
            return self._run_compiled(f, h, options, w0)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            sc = self._scale
            fs, hs = f * sc.row[:, :n], h * sc.row[:, n:]
            W = sc.to_caller(self._run(fs, hs, options, sc.to_scaled(w0), trace))
            status, iters = self._last_status
            if not np.isfinite(W).all():  # unscaling overflowed: a numerical failure, no Inf out
                bad = ~np.isfinite(W).all(axis=1)
                W[bad] = np.nan_to_num(W[bad], nan=0.0, posinf=0.0, neginf=0.0)
                status[bad] = LcpStatus.NUMERICAL_FAILURE
            return self._make_result(W, status, iters, f, h, options)

    def _run_compiled(self, f, h, opt: LcpSolverOptions, w0: np.ndarray) -> LcpResult:
        code, status, iters, summ = _kernel.run(self.linear_solver == "structured", self._consts, f, h, w0,
                                                opt._kernel_vector)
        if code == _kernel.NONFINITE_F:
            raise ValueError("f contains NaN or Inf")
        if code == _kernel.NONFINITE_H:
            raise ValueError("h contains NaN or Inf")
        if code == _kernel.NONFINITE_ITERATE:
            nonfinite = ~np.isfinite(w0).all(axis=1)
            w0[nonfinite] = np.nan_to_num(w0[nonfinite], nan=0.0, posinf=0.0, neginf=0.0)
            status[nonfinite] = LcpStatus.NUMERICAL_FAILURE
            return self._make_result(w0, status, iters, f, h, opt)
        _, n, m = self._dims
        x, y, z = w0[:, :n], w0[:, n : n + m], w0[:, n + m :]
        res, comp, kap = summ[:, 0], summ[:, 1], summ[:, 2]
        cen = summ[:, 3] if opt.mode == "relaxed" else comp
        if self.batched:
            return LcpResult(x, y, z, status, iters, res, comp, cen, kap, True, opt, self)
        return LcpResult(x[0], y[0], z[0], LcpStatus(int(status[0])), int(iters[0]), float(res[0]),
                         float(comp[0]), float(cen[0]), float(kap[0]), False, opt, self)

    # -- the iteration -----------------------------------------------------
    def _run(self, f, h, opt: LcpSolverOptions, w0: np.ndarray, trace=None) -> np.ndarray:
        """The iteration on the scaled problem (f, h, w0 scaled); returns the scaled
        iterates W and leaves (status, iterations) in ``self._last_status``."""
        B, n, m = self.batch_size, self.n, self.m
        relaxed = opt.mode == "relaxed"
        om = self._scale.weights  # ŷ ∘ ẑ = ω ∘ y ∘ z
        # relaxed: per-pair target κ ω (y ∘ z = κ in the caller's units); converge: 0
        kt = opt.kappa * om if relaxed else np.zeros((B, m))
        kappa_floor = opt.kappa_tol / opt.undercut
        comp_tol = opt.centrality_tol * opt.kappa if relaxed else opt.kappa_tol
        rtol, inv_m = opt.residual_tol, 1.0 / m
        scale = self._scale

        def comp_violation(yz, kt, om):
            return (np.abs(yz - kt) / om).max(axis=1) if relaxed else yz.max(axis=1)

        W = w0.copy()
        status = np.full(B, int(LcpStatus.ITERATION_LIMIT), dtype=np.int64)
        iters = np.zeros(B, dtype=np.int64)
        active = np.arange(B)
        b = np.concatenate([f, h], axis=1)
        A, kkt, w = self._A, self._kkt, W
        r = np.matmul(A, w[..., None])[..., 0] + b
        yz = w[:, n : n + m] * w[:, n + m :]
        eqv = np.abs(r).max(axis=1)
        cv = comp_violation(yz, kt, om)

        for it in range(opt.max_iterations + 1):
            # -- convergence: finished problems leave the working set -------
            done = (eqv <= rtol) & (cv <= comp_tol)
            if done.any():
                status[active[done]] = LcpStatus.CONVERGED
                W[active[done]] = w[done]
                keep = ~done
                active = active[keep]
                if active.size == 0:
                    break
                w, r, b, A, yz, eqv, cv, kt, om, kkt = _compact(keep, w, r, b, A, yz, eqv, cv, kt, om, kkt)
            if it == opt.max_iterations:
                break

            if trace is not None:
                trace.append((active.copy(), scale.take(active).to_caller(w)))
            v = w[:, n:]  # (y, z) side by side
            y, z = v[:, :m], v[:, m:]
            fac = kkt.factor(y, z)
            fac.prepare(r[:, :n], r[:, n:])
            # predictor (affine) step: complementarity target κ_target
            a3 = kt - yz
            _, dya, dza = fac.step(a3, want_x=False)
            s = np.maximum((-np.concatenate([dya, dza], axis=1) / v).max(axis=1), 1.0)
            alpha_aff = (1.0 / s)[:, None]
            # μ: mean excess of the products over their targets kt (0 in converge mode);
            # relaxed mode follows the shifted central path ŷ ∘ ẑ = kt + σμ 1
            mu = (yz - kt).sum(axis=1) * inv_m
            mu_aff = ((y + alpha_aff * dya) * (z + alpha_aff * dza) - kt).sum(axis=1) * inv_m
            sigma = np.minimum(np.maximum(mu_aff / mu, 0.0), 1.0) ** 3
            if relaxed:
                kap = kt + np.maximum(sigma * mu, 0.0)[:, None]
            else:
                kap = np.maximum(sigma * mu, kappa_floor)[:, None]
            # corrector: centring plus the second-order term, same factorisation
            dx, dy, dz = fac.step(kap - yz - dya * dza)
            d = np.concatenate([dx, dy, dz], axis=1)
            bad = None
            if not (np.isfinite(d.sum()) and fac.ok.all()):
                bad = ~fac.ok | ~np.isfinite(d).all(axis=1)
                d[bad] = 0.0
            # fraction to the boundary keeps (y, z) > 0
            # relaxed mode: the distance to the central point relative to κ
            tau = np.maximum(opt.step_fraction, 1.0 - (cv / opt.kappa if relaxed else cv))
            alpha = _boundary_step(d[:, n:], v, tau)
            if bad is not None:
                alpha[bad] = 0.0
            short = alpha < _CORRECTOR_MIN_STEP
            if bad is not None:
                short &= ~bad
            if short.any():
                # safeguard: the second-order term can cancel the centring of a pair far
                # below its target; try the plain centred Newton step
                d2 = np.concatenate(fac.step(kap - yz), axis=1)
                alpha2 = _boundary_step(d2[:, n:], v, tau)
                better = short & (alpha2 > alpha) & np.isfinite(d2).all(axis=1)
                d[better] = d2[better]
                alpha[better] = alpha2[better]
            # backtracking: halve while neither violation decreases
            for k in range(opt.max_backtracks + 1):
                w_new = w + alpha[:, None] * d
                # (y, z) stay >= 0 also when rounding undercuts the fraction to the boundary
                np.maximum(w_new[:, n:], 0.0, out=w_new[:, n:])
                r_new = np.matmul(A, w_new[..., None])[..., 0] + b
                yz_new = w_new[:, n : n + m] * w_new[:, n + m :]
                eq_new = np.abs(r_new).max(axis=1)
                cv_new = comp_violation(yz_new, kt, om)
                ok = (eq_new < eqv) | (cv_new < cv)
                if k == opt.max_backtracks or ok.all():
                    break
                alpha = np.where(ok, alpha, 0.5 * alpha)
            w, r, yz, eqv, cv = w_new, r_new, yz_new, eq_new, cv_new
            iters[active] += 1

            # -- failures: collapsed step, singular matrix, divergence ------
            failed = alpha < opt.min_step
            if bad is not None:
                failed |= bad
            big = np.abs(w).max(axis=1) > opt.max_norm
            if big.any():
                failed |= big
            if failed.any():
                fail_status = np.where(
                    alpha < opt.min_step, LcpStatus.LINE_SEARCH_FAILURE, LcpStatus.DIVERGED
                )
                if bad is not None:
                    fail_status[bad] = LcpStatus.NUMERICAL_FAILURE
                # a problem that meets the tolerances anyway is still converged
                conv = (eqv <= rtol) & (cv <= comp_tol)
                status[active[failed]] = np.where(conv[failed], LcpStatus.CONVERGED, fail_status[failed])
                W[active[failed]] = w[failed]
                keep = ~failed
                active = active[keep]
                if active.size == 0:
                    break
                w, r, b, A, yz, eqv, cv, kt, om, kkt = _compact(keep, w, r, b, A, yz, eqv, cv, kt, om, kkt)
        if active.size:
            W[active] = w

        # guard: never hand out NaN (a failed problem keeps its last finite point)
        if not np.isfinite(W).all():
            nonfinite = ~np.isfinite(W).all(axis=1)
            W[nonfinite] = np.nan_to_num(W[nonfinite], nan=0.0, posinf=0.0, neginf=0.0)
            status[nonfinite] = LcpStatus.NUMERICAL_FAILURE
        self._last_status = (status, iters)
        return W

    def _make_result(self, W, status, iters, f, h, opt, res=None) -> LcpResult:
        """The result for iterates W in the caller's units (and the caller's f, h)."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return self._make_result_impl(W, status, iters, f, h, opt, res)

    def _make_result_impl(self, W, status, iters, f, h, opt, res) -> LcpResult:
        n, m = self.n, self.m
        if res is None:
            mats = self._mats
            x, y, z = W[:, :n, None], W[:, n : n + m, None], W[:, n + m :]
            r1 = (mats.E @ x + mats.F @ y)[..., 0] + f
            r2 = (mats.G @ x + mats.H @ y)[..., 0] + z + h
            res = np.maximum(np.abs(r1).max(axis=1, initial=0.0), np.abs(r2).max(axis=1))
            if not np.isfinite(res).all():
                res = np.where(np.isfinite(res), res, np.finfo(float).max)
        x, y, z = W[:, :n], W[:, n : n + m], W[:, n + m :]
        yz = y * z
        comp = yz.max(axis=1)
        cen = np.abs(yz - opt.kappa).max(axis=1) if opt.mode == "relaxed" else comp
        kap = yz.sum(axis=1) / m
        if self.batched:
            return LcpResult(x, y, z, status, iters, res, comp, cen, kap, True, opt, self)
        return LcpResult(
            x[0], y[0], z[0], LcpStatus(int(status[0])), int(iters[0]), float(res[0]),
            float(comp[0]), float(cen[0]), float(kap[0]), False, opt, self,
        )


#: a corrector step shorter than this is retried without the second-order term (as in the kernel)
_CORRECTOR_MIN_STEP = 0.1


def _boundary_step(dv: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Largest α <= 1 with v + α dv >= (1 − τ) v, per row."""
    s = (-dv / v).max(axis=1)
    return np.where(s > 0, np.minimum(1.0, tau / np.where(s > 0, s, 1.0)), 1.0)


def _as_kernel_vector(a, B: int, size: int, batched: bool):
    """``a`` as a (B, size) C-contiguous float64 array without copying, or None when it
    needs the general validation (finiteness is checked by the kernel)."""
    if type(a) is not np.ndarray or a.dtype != np.float64 or not a.flags.c_contiguous:
        return None
    if batched:
        return a if a.shape == (B, size) else None
    return a.reshape(1, size) if a.shape == (size,) else None


def _compact(keep, *arrays_and_kkt):
    """The working set's arrays (and KKT pre-factorisation, last) restricted to ``keep``."""
    *arrays, kkt = arrays_and_kkt
    return (*(a[keep] for a in arrays), kkt.take(keep))


def _options_vector(o: LcpSolverOptions) -> np.ndarray:
    """Options in the layout of the compiled kernel (``O_*`` in _ipm_kernel.c)."""
    return np.array([
        1.0 if o.mode == "relaxed" else 0.0, o.kappa, o.kappa_tol, o.residual_tol, o.centrality_tol,
        o.max_iterations, o.undercut, o.max_backtracks, o.step_fraction, o.min_step, o.max_norm,
    ], dtype=np.float64)


def solve(E, F, G, H, f, h, *, options: LcpSolverOptions | None = None, warm_start=None,
          linear_solver: str = "structured", backend: str = "auto", scaling: str = "ruiz") -> LcpResult:
    """Solve one LCP of form (13).

    Args:
        E, F, G, H, f, h: problem data θ, shapes (n, n), (n, m), (m, n),
            (m, m), (n,), (m,).
        options: :class:`LcpSolverOptions`; default converge mode to 1e-8.
        warm_start: optional initial point (x, y, z).
        linear_solver: ``"structured"`` or ``"dense"``.
        backend: ``"auto"``, ``"compiled"`` or ``"numpy"`` (see :class:`FactoredLcp`).
        scaling: ``"ruiz"`` (equilibrate, default) or ``"none"``.
    Returns:
        :class:`LcpResult` with ``x``, ``y``, ``z``, ``status``,
        ``iterations``, ``residual``; ``result.derivatives()`` gives
        ∂(x, y, z)/∂(f, h).
    """
    lcp = FactoredLcp(E, F, G, H, batched=False, linear_solver=linear_solver, backend=backend, scaling=scaling)
    return lcp.solve(f, h, options=options, warm_start=warm_start)


def solve_batch(E, F, G, H, f, h, *, options: LcpSolverOptions | None = None, warm_start=None,
                linear_solver: str = "structured", backend: str = "auto", scaling: str = "ruiz") -> LcpResult:
    """Solve B LCPs of equal size at once; every argument has a leading batch axis B
    (keywords as :func:`solve`)."""
    lcp = FactoredLcp(E, F, G, H, batched=True, linear_solver=linear_solver, backend=backend, scaling=scaling)
    return lcp.solve(f, h, options=options, warm_start=warm_start)
