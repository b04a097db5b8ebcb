"""Implicit derivatives (eqs. 15-17) against finite differences, and smoothness
through a contact switch."""

import numpy as np
import pytest

from cimpc_drake.lcp import FactoredLcp, LcpSolverOptions, solve
from cimpc_drake.lcp.testing import random_lcp_batch

SIZES = [(2, 8), (4, 4), (7, 6), (9, 16), (11, 16), (18, 24)]


def _tight(kappa):
    return LcpSolverOptions.relaxed(kappa, centrality_tol=1e-12, residual_tol=1e-13)


def _w(R):
    return np.concatenate([R.x, R.y, R.z], axis=-1)


@pytest.mark.parametrize("kappa", [1e-4, 1e-2])
@pytest.mark.parametrize("n,m", SIZES)
def test_fh_derivatives_match_finite_differences(n, m, kappa):
    rng = np.random.default_rng(17 * n + m)
    B = 100
    P = random_lcp_batch(rng, n, m, B, degenerate_probability=0.2)
    lcp = FactoredLcp(P.E, P.F, P.G, P.H, batched=True)
    opts = _tight(kappa)
    R = lcp.solve(P.f, P.h, options=opts)
    assert R.converged.all()
    D = R.derivatives()
    J = np.concatenate(
        [np.concatenate([D.dx_df, D.dx_dh], 2), np.concatenate([D.dy_df, D.dy_dh], 2),
         np.concatenate([D.dz_df, D.dz_dh], 2)], axis=1)
    eps = 1e-6
    fd = np.empty_like(J)
    ws = (R.x, R.y, R.z)
    for j in range(n + m):
        df = np.zeros((B, n))
        dh = np.zeros((B, m))
        (df if j < n else dh)[:, j if j < n else j - n] = eps
        Rp = lcp.solve(P.f + df, P.h + dh, options=opts, warm_start=ws)
        Rm = lcp.solve(P.f - df, P.h - dh, options=opts, warm_start=ws)
        assert Rp.converged.all() and Rm.converged.all()
        fd[:, :, j] = (_w(Rp) - _w(Rm)) / (2 * eps)
    rel = np.linalg.norm(J - fd, axis=(1, 2)) / np.linalg.norm(fd, axis=(1, 2))
    assert rel.max() <= 1e-5, rel.max()


def test_general_sensitivity_matches_fh_path_and_matrix_data():
    """∂r/∂θ given as a matrix: θ = an entry of H (enters r through H y)."""
    rng = np.random.default_rng(2)
    P = random_lcp_batch(rng, 4, 6, 1)[0]
    opts = _tight(1e-3)
    R = solve(P.E, P.F, P.G, P.H, P.f, P.h, options=opts)
    n, m = 4, 6
    # general path reproduces ∂/∂f
    drdf = np.zeros((n + 2 * m, n))
    drdf[:n] = np.eye(n)
    np.testing.assert_allclose(R.sensitivity_general(drdf)[:n], R.derivatives().dx_df, atol=1e-12)
    # θ = H[2, 3]: ∂r/∂θ = y_3 e_{n+2}
    dr = np.zeros((n + 2 * m, 1))
    dr[n + 2, 0] = R.y[3]
    g = R.sensitivity_general(dr)[:, 0]
    eps = 1e-6
    Hp, Hm = P.H.copy(), P.H.copy()
    Hp[2, 3] += eps
    Hm[2, 3] -= eps
    wp = _w(solve(P.E, P.F, P.G, Hp, P.f, P.h, options=opts))
    wm = _w(solve(P.E, P.F, P.G, Hm, P.f, P.h, options=opts))
    fd = (wp - wm) / (2 * eps)
    assert np.linalg.norm(g - fd) <= 1e-5 * np.linalg.norm(fd)


def _point_mass_step(u, kappa, m=1.0, h=0.1, g=9.81, z0=0.05, v0=0.0):
    """One implicit-Euler step of a point mass above the ground, as an LCP.

    x = z⁺ (next height), y = γ (normal impulse), slack = φ(z⁺) = z⁺.
    Dynamics m (z⁺ − z₀ − h v₀)/h = h (u − m g)/h ... in impulse form:
    (m/h) z⁺ − γ − [(m/h)(z₀ + h v₀) + h (u − m g)] = 0, and z⁺ − s = 0.
    Returns (z⁺, ∂z⁺/∂u).
    """
    E = np.array([[m / h]])
    F = np.array([[-1.0]])
    f = np.array([-(m / h) * (z0 + h * v0) - h * (u - m * g)])
    G = np.array([[-1.0]])  # G x + H y + s + hvec = 0  ->  s = z⁺
    H = np.zeros((1, 1))
    hv = np.zeros(1)
    R = solve(E, F, G, H, f, hv, options=_tight(kappa))
    assert R.converged
    dx, _, _ = R.sensitivity(df_dtheta=np.array([[-h]]))
    return R.x[0], dx[0, 0]


def test_contact_switch_gradient_is_smooth_and_monotone():
    """∂z⁺/∂u of a point mass pushed toward the ground: 0 deep in contact, h²/m in
    free flight, varying smoothly and monotonically between, smoother for larger κ."""
    h, mass, g, z0 = 0.1, 1.0, 9.81, 0.05
    free = h * h / mass
    u_switch = mass * g - mass * z0 / h**2  # z⁺ = 0 without contact force
    widths = {}
    for kappa in (1e-4, 1e-2):
        # far from the switch: contact (gradient ~0) and free flight (~h²/m)
        lo = _point_mass_step(u_switch - 60.0, kappa)[1]
        hi = _point_mass_step(u_switch + 80.0, kappa)[1]
        assert lo < 0.02 * free and hi > 0.97 * free
        # through the switch on a fine grid
        us = u_switch + np.linspace(-8.0, 8.0, 801)
        grads = np.array([_point_mass_step(u, kappa)[1] for u in us])
        assert np.all(grads >= -1e-12) and np.all(grads <= free + 1e-12)
        assert np.all(np.diff(grads) >= -1e-9), "gradient is monotone through the switch"
        assert np.abs(np.diff(grads)).max() < 0.05 * free, "no jump at the switch"
        # width of the transition band (10 % .. 90 % of the free-flight gradient)
        band = us[(grads > 0.1 * free) & (grads < 0.9 * free)]
        widths[kappa] = np.ptp(band) if band.size else 0.0
    assert widths[1e-2] > 3 * widths[1e-4] > 0
