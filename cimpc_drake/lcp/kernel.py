"""Loader of the optional compiled interior-point loop (``_ipm_kernel.c``).

The extension is built by ``pip install`` when a C compiler is present; its
functions take numpy arrays through the buffer protocol and run with the GIL
released.  :func:`available` says whether it loaded; the numpy implementation
in :mod:`cimpc_drake.lcp.solver` is used otherwise.  Set the environment
variable ``CIMPC_LCP_BACKEND=numpy`` to ignore it.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["available", "load_error", "run", "sensitivity", "derivatives", "check_arrays", "gn_search",
           "CLOCK_MONOTONIC", "CLOCK_THREAD"]

_mod = None
_error: str | None = None
#: interface version of the extension this loader expects
ABI = 6


def _load():
    global _mod, _error
    if os.environ.get("CIMPC_LCP_BACKEND", "").lower() == "numpy":
        _error = "disabled by CIMPC_LCP_BACKEND=numpy"
        return
    try:
        from . import _ipm_kernel
    except ImportError as exc:
        _error = f"compiled kernel not built ({exc})"
        return
    if getattr(_ipm_kernel, "ABI", 1) != ABI:  # pragma: no cover
        _error = "compiled kernel is out of date (reinstall the package)"
        return
    _mod = _ipm_kernel


_load()

#: return codes of ``_ipm_kernel.solve``
NONFINITE_ITERATE, NONFINITE_F, NONFINITE_H = 1, 2, 3
#: further return codes of ``_ipm_kernel.gn_search``: the trial point or the warm start is not finite
NONFINITE_TRIAL, NONFINITE_WARM = 4, 5
#: ``gn_search``: the Newton step is not finite (nothing was evaluated)
NONFINITE_STEP = 6
#: clocks of ``gn_search``'s LCP timing: time.perf_counter's (CLOCK_MONOTONIC) or time.thread_time's
CLOCK_MONOTONIC, CLOCK_THREAD = 0, 1


def available() -> bool:
    """True when the compiled kernel is loaded."""
    return _mod is not None


def load_error() -> str | None:
    """Why the compiled kernel is not available (None when it is)."""
    return _error


def check_arrays(arrays) -> tuple:
    """The constant arrays of a factored batch, checked C-contiguous float64 (the kernel
    reads them in place; the caller keeps them alive)."""
    for a in arrays:
        if a is not None and (not a.flags.c_contiguous or a.dtype != np.float64):
            raise ValueError("pre-computed arrays must be C-contiguous float64")
    return tuple(arrays)


def run(structured: bool, consts: tuple, f, h, w, opts_vec) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """Run the iteration in place on ``w`` (B, N) for the vectors f (B, n), h (B, m).

    ``consts`` = (A, Einv, GEinv, EinvF, S0ᵀ, sc) from :func:`check_arrays` (S0ᵀ the
    transpose of S0 = H − G E⁻¹ F, C-contiguous; Einv ... S0ᵀ None for the dense solver; sc the scaling vector (B, 4(n + m) + 2m) of
    :class:`~cimpc_drake.lcp.scaling.LcpScaling` or None; the other arrays in
    scaled units, f, h and w in the caller's).  Returns (code, status, iterations, summary) with
    summary (B, 4) = [residual, max y∘z, mean y∘z, max |y∘z − κ|] and code 0, or
    ``NONFINITE_ITERATE`` (some row of w is not finite), ``NONFINITE_F`` /
    ``NONFINITE_H`` (the data is not finite; nothing was solved).
    """
    B, n = f.shape
    m = h.shape[1]
    status = np.empty(B, dtype=np.int64)
    iters = np.empty(B, dtype=np.int64)
    res = np.empty((B, 4))
    A, Einv, GEinv, EinvF, S0, sc = consts
    code = _mod.solve(1 if structured else 0, B, n, m, A, f, h, Einv, GEinv, EinvF, S0, sc, w, status, iters,
                      opts_vec, res)
    return code, status, iters, res


def sensitivity(structured: bool, A, pre, sc, w, a1, a2, a3) -> tuple[np.ndarray, np.ndarray]:
    """Newton solves at the points ``w`` (B, N) for right-hand sides a1 (B, n, k),
    a2 (B, m, k), a3 (B, m, k) or None; returns (out (B, N, k), ok (B,) bool).
    w, the right-hand sides and out are in the caller's units (``sc`` as in :func:`run`)."""
    B, N = w.shape
    n, m, k = a1.shape[1], a2.shape[1], a2.shape[2]
    out = np.empty((B, N, k))
    ok = np.empty(B, dtype=np.int64)
    Einv, GEinv, EinvF, S0 = pre if structured else (None,) * 4
    _mod.sensitivity(1 if structured else 0, B, n, m, A, Einv, GEinv, EinvF, S0, sc, w, k, a1, a2, a3, out, ok)
    return out, ok.astype(bool)


def derivatives(structured: bool, A, pre, sc, w) -> tuple[np.ndarray, np.ndarray]:
    """∂w/∂(f, h) at the points ``w`` (B, N) (caller units): (out (B, N, n + m) with the
    columns [f | h], ok (B,) bool); zero where the Newton matrix is singular."""
    B, N = w.shape
    m = A.shape[2] - A.shape[1]  # A: (B, n + m, n + 2m)
    n = A.shape[1] - m
    out = np.empty((B, N, n + m))
    ok = np.empty(B, dtype=np.int64)
    Einv, GEinv, EinvF, S0 = pre if structured else (None,) * 4
    _mod.derivatives(1 if structured else 0, B, n, m, A, Einv, GEinv, EinvF, S0, sc, w, out, ok)
    return out, ok.astype(bool)


def gn_search(sizes: tuple, arrays: tuple, par: np.ndarray, scal: np.ndarray) -> int:
    """Trial points of the Gauss-Newton tracking optimiser and its backtracking line search, in
    one call (``gn_search`` in _ipm_kernel.c; its Python reference is
    :meth:`cimpc_drake.planning.tracking.TrackingOptimizer.solve` on the numpy backend).

    ``sizes`` = (structured, H, nq, nu, nc, m, max_halvings, clock, t0, T); ``arrays`` = the
    window's constants (A, Einv, GEinv, EinvF, S0ᵀ, sc), f0, Df, h0, Dh, shift, offsets (nc,), q_{−1},
    q_0, z, the KKT solution [Δz; ν] (None: evaluate z only), the warm start (H, N), the options
    vector, the cost blocks cq, cv, su, u_max, the reference's q (T + 2, nq), u (T, nu), stride,
    term·sv, the gradient at z (None where absent), then the outputs z_t, W (H, N), status,
    iterations, summary (H, 4), k, gradient; ``par`` = [warm-start floor, cold slack, limit
    weight, J, ‖k‖₁, μ, h] of the current point; ``scal`` (11,) receives [J, ‖k‖₁, ‖k‖∞, merit,
    α, accepted, LCP seconds, trials, μ, merit at z, α‖Δz‖∞].  Returns 0, or ``NONFINITE_F`` /
    ``NONFINITE_H`` / ``NONFINITE_TRIAL`` / ``NONFINITE_WARM`` / ``NONFINITE_STEP``."""
    return _mod.gn_search(sizes, arrays, par, scal)
