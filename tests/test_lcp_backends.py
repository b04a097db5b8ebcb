"""The compiled loop and the numpy reference run the same algorithm."""

import os

import numpy as np
import pytest

from cimpc_drake.lcp import FactoredLcp, LcpSolverOptions, kernel
from cimpc_drake.lcp.testing import random_lcp_batch

if not kernel.available():
    if os.environ.get("CIMPC_REQUIRE_KERNEL") == "1":
        raise RuntimeError(f"compiled LCP kernel required but unavailable: {kernel.load_error()}")
    pytest.skip(f"compiled kernel unavailable: {kernel.load_error()}", allow_module_level=True)


@pytest.mark.parametrize("linear_solver", ["structured", "dense"])
@pytest.mark.parametrize("mode", ["converge", "relaxed"])
@pytest.mark.parametrize("n,m", [(2, 8), (4, 4), (7, 6), (11, 16), (18, 24), (0, 5)])
def test_compiled_matches_numpy(n, m, mode, linear_solver):
    rng = np.random.default_rng(n + 7 * m)
    P = random_lcp_batch(rng, n, m, 60, degenerate_probability=0.15)
    opts = LcpSolverOptions(mode=mode)
    res = {}
    for backend in ("compiled", "numpy"):
        lcp = FactoredLcp(P.E, P.F, P.G, P.H, batched=True, linear_solver=linear_solver, backend=backend)
        assert lcp.backend == backend
        res[backend] = lcp.solve(P.f, P.h, options=opts)
    c, p = res["compiled"], res["numpy"]
    np.testing.assert_array_equal(c.status, p.status)
    assert np.abs(c.iterations - p.iterations).max() <= 1
    same = c.iterations == p.iterations
    assert same.mean() > 0.9
    for a in ("x", "y", "z"):
        np.testing.assert_allclose(getattr(c, a)[same], getattr(p, a)[same], atol=1e-8)
    np.testing.assert_allclose(c.residual[same], p.residual[same], atol=1e-10)
    # derivatives at the same point agree to rounding
    dc, dp = c.derivatives(), p.derivatives()
    for a, b in zip(dc, dp):
        if b.size == 0:
            continue
        np.testing.assert_allclose(a[same], b[same], atol=1e-6 * max(1.0, np.abs(b).max()))


def test_compiled_general_sensitivity_with_a3():
    rng = np.random.default_rng(9)
    P = random_lcp_batch(rng, 5, 7, 4)
    opts = LcpSolverOptions.relaxed(1e-3)
    dr = rng.standard_normal((4, 5 + 14, 3))
    out = {}
    for backend in ("compiled", "numpy"):
        R = FactoredLcp(P.E, P.F, P.G, P.H, batched=True, backend=backend).solve(P.f, P.h, options=opts)
        out[backend] = R.sensitivity_general(dr)
    np.testing.assert_allclose(out["compiled"], out["numpy"], rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("linear_solver", ["structured", "dense"])
@pytest.mark.parametrize("mode", ["converge", "relaxed"])
def test_compiled_matches_numpy_on_badly_scaled_problems(mode, linear_solver):
    """The equilibration (scaling.py) is the same in both backends."""
    from cimpc_drake.lcp.testing import planted_lcp_batch

    P = planted_lcp_batch(np.random.default_rng(21), 11, 16, 40, cond=1e2)
    opts = LcpSolverOptions(mode=mode)
    res = {b: FactoredLcp(P.E, P.F, P.G, P.H, batched=True, linear_solver=linear_solver, backend=b).solve(
        P.f, P.h, options=opts) for b in ("compiled", "numpy")}
    c, p = res["compiled"], res["numpy"]
    np.testing.assert_array_equal(c.status, p.status)
    same = c.iterations == p.iterations
    assert same.mean() > 0.9
    for a in ("x", "y", "z"):
        ref = getattr(p, a)[same]
        np.testing.assert_allclose(getattr(c, a)[same], ref, atol=1e-7 * max(1.0, np.abs(ref).max()))
    np.testing.assert_allclose(c.residual[same], p.residual[same], rtol=1e-3, atol=1e-9)
    for a, b in zip(c.derivatives(), p.derivatives()):
        np.testing.assert_allclose(a[same], b[same], atol=1e-6 * max(1.0, np.abs(b).max()))


@pytest.mark.parametrize("linear_solver", ["structured", "dense"])
def test_dedicated_derivatives_path_matches_general_sensitivity(linear_solver):
    """The kernel's ∂/∂(f, h) path (identity right-hand sides built in place) equals the
    general sensitivity solve, on badly scaled problems and on one unbatched problem."""
    from cimpc_drake.lcp.testing import planted_lcp_batch

    P = planted_lcp_batch(np.random.default_rng(22), 7, 6, 12, cond=1e3)
    n, m = 7, 6
    for batched in (True, False):
        sl = (lambda a: a) if batched else (lambda a: a[0])
        lcp = FactoredLcp(sl(P.E), sl(P.F), sl(P.G), sl(P.H), batched=batched, linear_solver=linear_solver,
                          backend="compiled")
        R = lcp.solve(sl(P.f), sl(P.h), options=LcpSolverOptions.relaxed(1e-3))
        D = R.derivatives()
        eye = np.eye(n + m)
        dx, dy, dz = R.sensitivity(eye[:n], eye[n:]) if not batched else R.sensitivity(
            np.broadcast_to(eye[:n], (12, n, n + m)), np.broadcast_to(eye[n:], (12, m, n + m)))
        for a, b in ((D.dx_df, dx[..., :n]), (D.dx_dh, dx[..., n:]), (D.dy_df, dy[..., :n]),
                     (D.dy_dh, dy[..., n:]), (D.dz_df, dz[..., :n]), (D.dz_dh, dz[..., n:])):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(b).max()))
