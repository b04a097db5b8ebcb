"""Badly scaled, ill-conditioned contact-like LCPs with planted solutions (issue 15):
the equilibrated solver solves >= 99 % of them, and every failure is a status."""

import numpy as np
import pytest

from cimpc_drake.lcp import FactoredLcp, LcpSolverOptions, LcpStatus, kernel
from cimpc_drake.lcp.testing import (
    PlantedClass,
    planted_classes,
    planted_lcp_batch,
    planted_problem_set,
    planted_success,
    relative_residual,
)

BACKENDS = ["numpy"] + (["compiled"] if kernel.available() else [])


def test_generator_plants_the_solution():
    rng = np.random.default_rng(0)
    P = planted_lcp_batch(rng, 11, 16, 50, cond=1e4)
    # the planted point solves the problem (relative residual at rounding level)
    assert relative_residual(P, P.x, P.y, P.z).max() < 1e-12
    assert (P.degenerate == 2).all()  # 10 % of 16 pairs, rounded
    # E has the requested conditioning, M = G E^-1 F - H is a P-matrix (positive definite)
    np.testing.assert_allclose(np.linalg.cond(P.E), 1e4, rtol=1e-6)
    # 30 % of the rows of (G, H, h) carry a factor 1e3 or 1e-3
    rn = np.abs(np.concatenate([P.G, P.H], axis=2)).max(axis=2)
    assert ((rn > 30) | (rn < 0.03)).sum(axis=1).min() >= 4
    # a perturbed point is not a solution
    assert (relative_residual(P, P.x + 1e-3, P.y, P.z) > 1e-6).all()


def test_classes_cover_the_issue_ranges():
    cls = planted_classes()
    assert {(c.n, c.m) for c in cls} >= {(2, 8), (30, 40)}
    assert {c.cond for c in cls} == {1.0, 1e2, 1e4}
    assert {c.scaled for c in cls} == {False, True}


@pytest.mark.parametrize("backend", BACKENDS)
def test_planted_set_converge_mode(backend):
    """Fixed seed, 8 problems of each of the 42 classes (336 problems)."""
    total = solved = 0
    for c, P in planted_problem_set(15, 8):
        R = FactoredLcp(P.E, P.F, P.G, P.H, batched=True, backend=backend).solve(P.f, P.h)
        ok = planted_success(P, R)
        assert np.isfinite(R.x).all() and np.isfinite(R.y).all() and np.isfinite(R.z).all()
        # every failure is a status: nothing reports convergence without meeting the check
        assert np.all(ok | (R.status != LcpStatus.CONVERGED)), c.name
        total += ok.size
        solved += ok.sum()
    assert solved / total >= 0.99, f"{solved}/{total}"


def test_scaling_is_what_makes_them_converge():
    """Without the equilibration the scaled classes fail often (the issue's report)."""
    rng = np.random.default_rng(3)
    P = planted_lcp_batch(rng, 18, 24, 40, cond=1e2)
    ok = {}
    for sc in ("ruiz", "none"):
        R = FactoredLcp(P.E, P.F, P.G, P.H, batched=True, scaling=sc).solve(P.f, P.h)
        ok[sc] = planted_success(P, R).mean()
    assert ok["ruiz"] == 1.0
    assert ok["none"] < 0.5


@pytest.mark.parametrize("backend", BACKENDS)
def test_planted_relaxed_mode_and_derivatives_in_caller_units(backend):
    """Relaxed mode lands on y ∘ z = κ in the caller's units; its derivatives match
    finite differences on a badly scaled problem."""
    rng = np.random.default_rng(4)
    P = planted_lcp_batch(rng, 7, 6, 20, cond=1e2)
    kappa = 1e-3
    opts = LcpSolverOptions.relaxed(kappa, centrality_tol=1e-10, residual_tol=1e-12)
    lcp = FactoredLcp(P.E, P.F, P.G, P.H, batched=True, backend=backend)
    R = lcp.solve(P.f, P.h, options=opts)
    sel = R.converged
    assert sel.mean() >= 0.9
    np.testing.assert_allclose((R.y * R.z)[sel], kappa, rtol=1e-8)
    D = R.derivatives()
    eps = 1e-7
    for j in range(6):
        dh = np.zeros((20, 6))
        dh[:, j] = eps * np.maximum(np.abs(P.h[:, j]), 1e-3)
        Rp = lcp.solve(P.f, P.h + dh, options=opts, warm_start=(R.x, R.y, R.z))
        Rm = lcp.solve(P.f, P.h - dh, options=opts, warm_start=(R.x, R.y, R.z))
        both = sel & Rp.converged & Rm.converged
        fd = (Rp.x - Rm.x) / (2 * dh[:, j:j + 1])
        an = D.dx_dh[:, :, j]
        err = np.abs(fd - an)[both].max(axis=1) / np.maximum(np.abs(an)[both].max(axis=1), 1e-8)
        assert np.all(err < 1e-3), err.max()
    # the same point and derivatives as the unscaled solver (where that one converges)
    Rn = FactoredLcp(P.E, P.F, P.G, P.H, batched=True, backend=backend, scaling="none").solve(
        P.f, P.h, options=opts)
    both = sel & Rn.converged
    assert both.sum() >= 10
    np.testing.assert_allclose(R.x[both], Rn.x[both], rtol=1e-6, atol=1e-9)
    Dn = Rn.derivatives()
    for a, b in zip(D, Dn):
        scale = np.abs(b[both]).max(axis=(1, 2), keepdims=True)
        assert np.all(np.abs(a[both] - b[both]) <= 1e-5 * np.maximum(scale, 1e-12))


def test_planted_class_name():
    assert PlantedClass(11, 16, 1e4, True).name == "11x16 cond=1e+04 scaled"


def test_warm_start_in_caller_units_on_a_scaled_problem():
    """A warm start (caller's units) at a nearby solution saves iterations after scaling."""
    P = planted_lcp_batch(np.random.default_rng(6), 11, 16, 30, cond=1e2)
    lcp = FactoredLcp(P.E, P.F, P.G, P.H, batched=True)
    opts = LcpSolverOptions.relaxed(1e-4, centrality_tol=1e-9, residual_tol=1e-12)
    R0 = lcp.solve(P.f, P.h, options=opts)
    df = 1e-4 * np.abs(P.f).max(axis=1, keepdims=True)
    warm = lcp.solve(P.f + df, P.h, options=opts, warm_start=(R0.x, R0.y, R0.z))
    cold = lcp.solve(P.f + df, P.h, options=opts)
    assert warm.converged.all() and cold.converged.all()
    assert warm.iterations.mean() < cold.iterations.mean()
    np.testing.assert_allclose(warm.x, cold.x, rtol=1e-5, atol=1e-7)
