"""Loader of the optional compiled interior-point loop (``_ipm_kernel.c``).

The shared library is built by ``pip install`` when a C compiler is present
and called through ctypes.  :func:`available` says whether it loaded; the
numpy implementation in :mod:`cimpc_drake.lcp.solver` is used otherwise.
Set the environment variable ``CIMPC_LCP_BACKEND=numpy`` to ignore it.
"""

from __future__ import annotations

import ctypes
import os

import numpy as np

__all__ = ["available", "load_error", "run"]

_lib = None
_error: str | None = None


def _load():
    global _lib, _error
    if os.environ.get("CIMPC_LCP_BACKEND", "").lower() == "numpy":
        _error = "disabled by CIMPC_LCP_BACKEND=numpy"
        return
    try:
        from . import _ipm_kernel  # the extension module; its file is the shared library
    except ImportError as exc:
        _error = f"compiled kernel not built ({exc})"
        return
    try:
        lib = ctypes.CDLL(_ipm_kernel.__file__)
        fn = lib.cimpc_ipm_solve
    except (OSError, AttributeError) as exc:  # pragma: no cover
        _error = f"compiled kernel failed to load ({exc})"
        return
    vp = ctypes.c_void_p
    fn.argtypes = [ctypes.c_int] * 4 + [vp] * 11
    fn.restype = ctypes.c_int
    _lib = fn


_load()


def available() -> bool:
    """True when the compiled kernel is loaded."""
    return _lib is not None


def load_error() -> str | None:
    """Why the compiled kernel is not available (None when it is)."""
    return _error


def _ptr(a: np.ndarray | None):
    return None if a is None else a.ctypes.data


def pointers(A, pre) -> tuple:
    """Addresses of the constant arrays of a factored batch (kept alive by the caller)."""
    if pre is None:
        return (A.ctypes.data, None, None, None, None)
    for a in pre:
        if not a.flags.c_contiguous or a.dtype != np.float64:
            raise ValueError("pre-computed arrays must be C-contiguous float64")
    return (A.ctypes.data,) + tuple(a.ctypes.data for a in pre)


def run(structured: bool, ptrs: tuple, b, w, opts_vec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the iteration in place on ``w`` (B, N); returns (status, iterations, summary)
    with summary (B, 4) = [residual, max y∘z, mean y∘z, max |y∘z − κ|].

    ``ptrs`` comes from :func:`pointers` for the batch's (A, Einv, GEinv, EinvF, S0).
    Every array must be C-contiguous float64 (checked by the caller).
    """
    B, N = w.shape
    m = N - b.shape[1]
    n = b.shape[1] - m
    status = np.empty(B, dtype=np.int64)
    iters = np.empty(B, dtype=np.int64)
    res = np.empty((B, 4))  # residual, max y∘z, mean y∘z, max |y∘z − κ|
    pA, pEinv, pGEinv, pEinvF, pS0 = ptrs
    rc = _lib(B, n, m, 1 if structured else 0, pA, b.ctypes.data, pEinv, pGEinv, pEinvF, pS0,
              w.ctypes.data, status.ctypes.data, iters.ctypes.data, opts_vec.ctypes.data,
              res.ctypes.data)
    if rc != 0:  # pragma: no cover - allocation failure
        raise MemoryError("cimpc_ipm_solve could not allocate its workspace")
    return status, iters, res


def _setup_sensitivity():
    if _lib is None:
        return None
    from . import _ipm_kernel

    fn = ctypes.CDLL(_ipm_kernel.__file__).cimpc_ipm_sensitivity
    vp = ctypes.c_void_p
    fn.argtypes = [ctypes.c_int] * 4 + [vp] * 6 + [ctypes.c_int] + [vp] * 5
    fn.restype = ctypes.c_int
    return fn


_sens = _setup_sensitivity()


def sensitivity(structured: bool, A, pre, w, a1, a2, a3) -> tuple[np.ndarray, np.ndarray]:
    """Newton solves at the points ``w`` (B, N) for right-hand sides a1 (B, n, k),
    a2 (B, m, k), a3 (B, m, k) or None; returns (out (B, N, k), ok (B,) bool)."""
    B, N = w.shape
    n, m, k = a1.shape[1], a2.shape[1], a2.shape[2]
    out = np.empty((B, N, k))
    ok = np.empty(B, dtype=np.int64)
    Einv = GEinv = EinvF = S0 = None
    if structured:
        Einv, GEinv, EinvF, S0 = pre
    rc = _sens(B, n, m, 1 if structured else 0, _ptr(A), _ptr(Einv), _ptr(GEinv), _ptr(EinvF),
               _ptr(S0), _ptr(w), k, _ptr(a1), _ptr(a2), _ptr(a3), _ptr(out), _ptr(ok))
    if rc != 0:  # pragma: no cover
        raise MemoryError("cimpc_ipm_sensitivity could not allocate its workspace")
    return out, ok.astype(bool)
