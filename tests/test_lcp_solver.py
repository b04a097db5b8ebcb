"""Correctness of the interior-point LCP solver (issue: LCP solver acceptance)."""

import numpy as np
import pytest

from cimpc_drake.lcp import (
    FactoredLcp,
    LcpSolverOptions,
    LcpStatus,
    residual,
    solve,
    solve_batch,
)
from cimpc_drake.lcp.testing import random_lcp, random_lcp_batch

SIZES = [(2, 8), (4, 4), (7, 6), (9, 16), (11, 16), (18, 24)]


def _violations(P, R, scale=None):
    """Equality residuals and complementarity; with ``scale`` (an LcpScaling) the scaled
    (scale-aware) measures of the convergence test."""
    E, F, G, H = P.E, P.F, P.G, P.H
    r1 = (E @ R.x[..., None] + F @ R.y[..., None])[..., 0] + P.f
    r2 = (G @ R.x[..., None] + H @ R.y[..., None])[..., 0] + R.z + P.h
    yz = R.y * R.z
    if scale is not None:
        n = E.shape[-1]
        r1, r2, yz = r1 * scale.row[:, :n], r2 * scale.row[:, n:], yz * scale.weights
    return np.abs(r1).max(axis=1, initial=0.0), np.abs(r2).max(axis=1), yz.max(axis=1)


@pytest.mark.parametrize("n,m", SIZES)
def test_converge_mode_random_instances(n, m):
    """1000 instances per size around known solutions, 30 % of them with degenerate pairs."""
    rng = np.random.default_rng(1000 + 31 * n + m)
    P1 = random_lcp_batch(rng, n, m, 700, degenerate_probability=0.0)
    P2 = random_lcp_batch(rng, n, m, 300, degenerate_probability=0.25)
    assert P2.degenerate.sum() > 0
    for P in (P1, P2):
        lcp = FactoredLcp(P.E, P.F, P.G, P.H, batched=True)
        R = lcp.solve(P.f, P.h)
        # the tolerances apply to the equilibrated problem (scale-aware, see solver.py)
        v1, v2, vc = _violations(P, R, lcp.equilibration)
        ok = (v1 <= 1e-8) & (v2 <= 1e-8) & (vc <= 1e-8) & (R.y >= 0).all(1) & (R.z >= 0).all(1)
        conv = R.converged
        # every instance reporting convergence really meets the tolerances ...
        assert np.all(ok[conv])
        # ... the others say so, and (nearly) all converge
        assert np.all(R.status[~conv] != LcpStatus.CONVERGED)
        assert conv.mean() >= 0.999
        assert np.all(np.isfinite(R.x)) and np.all(np.isfinite(R.y)) and np.all(np.isfinite(R.z))
        # the unique solution (M is a P-matrix) is the known one
        nondeg = conv & (P.degenerate == 0)
        if nondeg.any():
            assert np.abs(R.y - P.y)[nondeg].max() < 1e-5


@pytest.mark.parametrize("n,m", [(4, 4), (11, 16)])
def test_relaxed_mode_stops_on_central_path(n, m):
    rng = np.random.default_rng(7)
    P = random_lcp_batch(rng, n, m, 200, degenerate_probability=0.2)
    for kappa in (1e-4, 1e-2):
        opts = LcpSolverOptions.relaxed(kappa, centrality_tol=1e-3)
        R = solve_batch(P.E, P.F, P.G, P.H, P.f, P.h, options=opts)
        assert R.converged.all()
        yz = R.y * R.z
        assert np.abs(yz - kappa).max() <= 1e-3 * kappa
        assert R.residual.max() <= 1e-8
        np.testing.assert_allclose(R.kappa, kappa, rtol=1e-3)


def test_single_matches_batched_and_dense_matches_structured():
    rng = np.random.default_rng(3)
    P = random_lcp_batch(rng, 9, 16, 8, degenerate_probability=0.1)
    Rb = solve_batch(P.E, P.F, P.G, P.H, P.f, P.h)
    Rd = solve_batch(P.E, P.F, P.G, P.H, P.f, P.h, linear_solver="dense")
    for i in range(8):
        Ri = solve(P.E[i], P.F[i], P.G[i], P.H[i], P.f[i], P.h[i])
        assert Ri.status == LcpStatus.CONVERGED and Ri.iterations == Rb.iterations[i]
        np.testing.assert_allclose(Ri.y, Rb.y[i], atol=1e-10)
        np.testing.assert_allclose(Rd.y[i], Rb.y[i], atol=1e-10)
        np.testing.assert_allclose(Rd.x[i], Rb.x[i], atol=1e-10)


def test_residual_function_eq18():
    rng = np.random.default_rng(4)
    P = random_lcp(rng, 3, 5)
    r = residual(P.E, P.F, P.G, P.H, P.f, P.h, P.x, P.y, P.z)
    assert r.shape == (13,)
    assert np.abs(r).max() < 1e-12
    r = residual(P.E, P.F, P.G, P.H, P.f, P.h, P.x, P.y + 1.0, P.z + 1.0, kappa=0.5)
    np.testing.assert_allclose(r[8:], (P.y + 1) * (P.z + 1) - 0.5)


def test_warm_start_from_nearby_solution_takes_fewer_iterations():
    rng = np.random.default_rng(5)
    P = random_lcp_batch(rng, 11, 16, 20)
    opts = LcpSolverOptions.relaxed(1e-4)
    lcp = FactoredLcp(P.E, P.F, P.G, P.H, batched=True)
    R0 = lcp.solve(P.f, P.h, options=opts)
    R1 = lcp.solve(P.f + 1e-3, P.h - 1e-3, options=opts, warm_start=(R0.x, R0.y, R0.z))
    cold = lcp.solve(P.f + 1e-3, P.h - 1e-3, options=opts)
    assert R1.converged.all()
    assert R1.iterations.mean() < cold.iterations.mean()
    np.testing.assert_allclose(R1.y, cold.y, atol=1e-5)


def test_standard_lcp_with_no_x():
    """n = 0 works: the standard LCP w = M y + q directly."""
    M = np.array([[2.0, 1.0], [0.0, 3.0]])
    q = np.array([-1.0, 2.0])
    R = solve(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), -M, np.zeros(0), -q,
              options=LcpSolverOptions(kappa_tol=1e-12))
    assert R.status == LcpStatus.CONVERGED
    np.testing.assert_allclose(R.y, [0.5, 0.0], atol=1e-9)
    np.testing.assert_allclose(R.z, M @ R.y + q, atol=1e-9)


@pytest.mark.parametrize("n,m", [(4, 4), (11, 16)])
def test_unscaled_option_keeps_absolute_tolerances(n, m):
    """scaling='none': the tests are absolute, in the caller's units."""
    rng = np.random.default_rng(8)
    P = random_lcp_batch(rng, n, m, 100, degenerate_probability=0.1)
    R = solve_batch(P.E, P.F, P.G, P.H, P.f, P.h, scaling="none")
    v1, v2, vc = _violations(P, R)
    assert R.converged.all()
    assert max(v1.max(), v2.max(), vc.max()) <= 1e-8


def test_scaled_and_unscaled_relaxed_solutions_agree():
    """The relaxed solution (y ∘ z = κ in the caller's units) does not depend on the scaling."""
    rng = np.random.default_rng(9)
    P = random_lcp_batch(rng, 11, 16, 50, degenerate_probability=0.1)
    opts = LcpSolverOptions.relaxed(1e-4, centrality_tol=1e-8, residual_tol=1e-12)
    Rs = solve_batch(P.E, P.F, P.G, P.H, P.f, P.h, options=opts)
    Rn = solve_batch(P.E, P.F, P.G, P.H, P.f, P.h, options=opts, scaling="none")
    assert Rs.converged.all() and Rn.converged.all()
    np.testing.assert_allclose(Rs.y, Rn.y, atol=1e-8)
    np.testing.assert_allclose(Rs.x, Rn.x, atol=1e-8)
    Ds, Dn = Rs.derivatives(), Rn.derivatives()
    for a, b in zip(Ds, Dn):
        np.testing.assert_allclose(a, b, atol=1e-5 * max(1.0, np.abs(b).max()))
