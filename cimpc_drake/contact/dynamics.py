"""One-step contact dynamics as an LCP of form (13) (paper eqs. 4-12).

Discretisation (backward Euler in velocity form, implicit in the new
configuration): with configurations q⁻ (previous), q (current), q⁺ (next),
velocities v = (q − q⁻)/h, v⁺ = (q⁺ − q)/h, and **impulses over the step**
(force × h) for the inputs u, the normal contact variables γ and the
friction variables β,

    M (v⁺ − v) + h C − Jnᵀ γ − Pᵀ β − B u − j = 0                           (5')

with C = C(q, v)v − τ_g the full bias (Drake's Coriolis/centrifugal terms
minus gravity).  The paper's eq. 5 writes the momentum difference
M⁺ v⁺ − M⁻ v; with the full Coriolis term in C that counts Ṁ v twice (the
bias already contains it), which injects energy when M changes quickly
(fast-folding legs).  (5') is its consistent form: both momenta use the same
M, so the scheme is dissipative like backward Euler.
    s_φ = φ(q⁺) + a                     γ ∘ s_φ = 0                         (6)
    η   = P (q⁺ − q)/h + E ψ            β ∘ η  = 0                          (7)
    s_ψ = μ γ − Eᵀ β                    ψ ∘ s_ψ = 0                         (8)

with γ, β, ψ, s_φ, η, s_ψ ≥ 0, E the (nc·d × nc) map from contact to friction
direction, j an external generalised impulse and a a per-contact height
offset (eq. 38; zero for simulation).  ψ is the sliding speed (friction dual).

The terms (M, C, Jn, P, B, φ, N) are evaluated at a *linearisation point*
q_lin and φ(q⁺) ≈ φ(q_lin) + N(q_lin)(q⁺ − q_lin):

* ``q_lin = q`` (C at v): the partially linearised LCP of eq. 12;
* ``q_lin = q⁺`` (iterated to a fixed point, C at v⁺): the nonlinear
  problem of eq. 11 (:func:`nonlinear_step`, used by the LcpSimulator);
* ``q_lin = q̄⁺`` of a reference knot: the time-varying LCP of eqs. 19-21
  (:mod:`cimpc_drake.contact.tvlcp`), which is exact at the reference.

In the LCP: x = q⁺, y = (γ, ψ, β), z = (s_φ, s_ψ, η).  Given the evaluated
terms the rows are affine in θ = (q⁻, q, u): f = f₀ + D_f θ, h = h₀ + D_h θ.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from cimpc_drake.lcp import FactoredLcp, LcpSolverOptions, LcpStatus, polish

from .model import ContactTerms

__all__ = ["ContactLayout", "StepLcp", "build_step_lcp", "linearize_step", "step_lcp", "nonlinear_step",
           "StepResult", "limit_energy", "ENERGY_TOL"]


@functools.lru_cache(maxsize=64)
def _direction_map(nc: int, d: int) -> np.ndarray:
    return np.kron(np.eye(nc), np.ones((d, 1)))


@dataclass(frozen=True)
class ContactLayout:
    """Index layout of y = (γ, ψ, β, λ_lim) and z = (s_φ, s_ψ, η, s_lim) for nc contacts
    with d directions and nl joint-limit constraints (frictionless, last)."""

    nc: int
    d: int
    nl: int = 0

    @property
    def m(self) -> int:
        """Length of y (and z): nc (2 + d) + nl."""
        return self.nc * (2 + self.d) + self.nl

    @property
    def limit(self) -> slice:
        """Slice of the joint-limit entries (λ_lim, s_lim)."""
        return slice(self.nc * (2 + self.d), self.m)

    @property
    def gamma(self) -> slice:
        """Slice of the normal entries (γ, s_φ)."""
        return slice(0, self.nc)

    @property
    def psi(self) -> slice:
        """Slice of the friction-cone entries (ψ, s_ψ)."""
        return slice(self.nc, 2 * self.nc)

    @property
    def beta(self) -> slice:
        """Slice of the friction-direction entries (β, η)."""
        return slice(2 * self.nc, self.nc * (2 + self.d))

    def direction_map(self) -> np.ndarray:
        """E: (nc·d, nc), 1 where friction direction i belongs to contact c (a new array)."""
        return _direction_map(self.nc, self.d).copy()


@dataclass(frozen=True)
class StepLcp:
    """The LCP (13) of one step, with f and h affine in θ = (q⁻, q, u).

    Attributes:
        E, F, G, H: blocks of eq. 13 (x = q⁺, y = (γ, ψ, β)).
        f0, Df: f = f0 + Df θ, shapes (nq,), (nq, 2 nq + nu).
        h0, Dh: h = h0 + Dh θ − offsets, shapes (m,), (m, 2 nq + nu);
            the per-contact height offsets a enter the s_φ rows as h ← h − a.
        layout: the y/z layout.
    """

    E: np.ndarray
    F: np.ndarray
    G: np.ndarray
    H: np.ndarray
    f0: np.ndarray
    Df: np.ndarray
    h0: np.ndarray
    Dh: np.ndarray
    layout: ContactLayout

    def vectors(self, q_prev, q, u, offsets=None, impulse=None):
        """(f, h) for θ = (q_prev, q, u), contact height offsets a and external impulse j."""
        theta = np.concatenate([q_prev, q, u])
        f = self.f0 + self.Df @ theta
        if impulse is not None:
            f = f - impulse
        h = self.h0 + self.Dh @ theta
        if offsets is not None:
            h = h.copy()
            h[self.layout.gamma] -= offsets
        return f, h


def build_step_lcp(terms: ContactTerms, h: float, friction: float,
                   q_lin: np.ndarray, d: int) -> StepLcp:
    """Assemble the LCP of eqs. 5-8 from terms evaluated at ``q_lin`` (module docstring).

    Args:
        terms: :class:`ContactTerms` at q_lin (C evaluated with the velocity of
            the step being linearised).
        h: time step (s).
        friction: μ.
        q_lin: the linearisation point of φ.
        d: friction directions per contact.
    """
    nq, nu = terms.B.shape
    nc = terms.phi.shape[0]
    nl = terms.limit_phi.shape[0]
    lay = ContactLayout(nc, d, nl)
    m = lay.m
    Ed = lay.direction_map()
    inv_h = 1.0 / h
    E = terms.M * inv_h
    F = np.zeros((nq, m))
    F[:, lay.gamma] = -terms.Jn.T
    F[:, lay.beta] = -terms.P.T
    if nl:
        F[:, lay.limit] = -terms.limit_N.T
    # f = −M (2q − q⁻)/h + h C − B u
    Df = np.zeros((nq, 2 * nq + nu))
    Df[:, :nq] = terms.M * inv_h
    Df[:, nq : 2 * nq] = -2.0 * terms.M * inv_h
    Df[:, 2 * nq :] = -terms.B
    f0 = h * terms.C
    # second block: rows s_φ, s_ψ, η
    G = np.zeros((m, nq))
    G[lay.gamma] = -terms.N
    G[lay.beta] = -terms.P * inv_h
    H = np.zeros((m, m))
    H[lay.psi, lay.gamma] = -friction * np.eye(nc)
    H[lay.psi, lay.beta] = Ed.T
    H[lay.beta, lay.psi] = -Ed
    h0 = np.zeros(m)
    h0[lay.gamma] = -(terms.phi - terms.N @ q_lin)
    if nl:
        G[lay.limit] = -terms.limit_N
        h0[lay.limit] = -(terms.limit_phi - terms.limit_N @ q_lin)
    Dh = np.zeros((m, 2 * nq + nu))
    Dh[lay.beta, nq : 2 * nq] = terms.P * inv_h
    return StepLcp(E, F, G, H, f0, Df, h0, Dh, lay)


def _momentum_residual(model, q_prev, q, q_next, u, lam, h, d):
    """Eq. 5' with every term at q⁺ (eq. 11): the nonlinear momentum residual (impulses)."""
    t = model.evaluate(q_next, (q_next - q) / h)
    nc = t.phi.shape[0]
    gamma, beta = lam[:nc], lam[nc:]
    return t.M @ (q_next - 2.0 * q + q_prev) / h + h * t.C - t.Jn.T @ gamma - t.P.T @ beta - t.B @ u


def linearize_step(model, q_prev, q, q_next, u, gamma, beta, h: float, *, eps: float = 1e-6,
                   limit_impulse=None, friction: float | None = None) -> StepLcp:
    """First-order expansion of the nonlinear step (eqs. 5-11) about a reference point (eq. 19).

    The momentum residual d(q⁻, q, q⁺, u, λ) of eq. 11 is expanded to first
    order about (q⁻, q, q⁺, u, λ) — including the configuration dependence of
    M, C, J, B (e.g. the gravity-torque gradient that makes an inverted
    pendulum unstable), by central differences of the model terms — and so is
    the tangential-velocity row P(q⁺)(q⁺ − q)/h; φ is expanded as in
    :func:`build_step_lcp`.  At the reference point the LCP reproduces the
    nonlinear step exactly.

    Args:
        model: ContactModel.
        q_prev, q, q_next: the reference configurations q̄⁻, q̄, q̄⁺.
        u, gamma, beta: the reference input and contact impulses.
        h: time step.
        eps: finite-difference step.
        limit_impulse: (nl,) joint-limit impulses of the reference (zeros if None),
            when the model enforces joint limits.
        friction: μ of the friction cone row ψ ⟂ μγ − Σβ (eq. 10; None: the model's), e.g.
            a planner's margin μ_plan < μ.
    """
    nq, nu, nc, d = model.nq, model.nu, model.nc, model.friction_directions
    q_prev, q, q_next = (np.asarray(a, dtype=float) for a in (q_prev, q, q_next))
    u, gamma, beta = (np.asarray(a, dtype=float) for a in (u, gamma, beta))
    lam = np.concatenate([gamma, beta])
    terms = model.evaluate(q_next, (q_next - q) / h)
    nl = terms.limit_phi.shape[0]
    lay = ContactLayout(nc, d, nl)
    m = lay.m
    lam_lim = np.zeros(nl) if limit_impulse is None else np.asarray(limit_impulse, dtype=float)
    lim_force = terms.limit_N.T @ lam_lim if nl else 0.0  # constant rows: no q dependence
    Ed = lay.direction_map()
    gamma_, beta_ = lam[:nc], lam[nc:]

    def momentum(t, qm, qq, qp):  # eq. 11 residual from terms t at q⁺
        return (t.M @ (qp - 2.0 * qq + qm) / h + h * t.C - t.Jn.T @ gamma_ - t.P.T @ beta_ - t.B @ u
                - lim_force)

    d0 = momentum(terms, q_prev, q, q_next)
    D_qm = terms.M / h  # exact: the residual is linear in q⁻
    D_q = np.empty((nq, nq))
    D_qp = np.empty((nq, nq))
    T_q = np.empty((nc * d, nq))  # ∂[P(q⁺)(q⁺ − q)/h]/∂q = −P(q⁺)/h (P depends on q⁺ only)
    T_qp = np.empty((nc * d, nq))
    many, bias_many = getattr(model, "evaluate_many", None), getattr(model, "bias_many", None)
    if many is not None and bias_many is not None:
        # the same central differences with the plant evaluations batched (equal results):
        # q⁺ ± e every term, q ± e only C(q⁺, v⁺) (M, J, B are those at q⁺)
        Ie = np.eye(nq) * eps
        Qp = np.concatenate([q_next + Ie, q_next - Ie])
        tpm = many(Qp, (Qp - q) / h)
        Cs = bias_many(q_next, np.concatenate([q_next - q - Ie, q_next - q + Ie]) / h)
        ts = [SimpleNamespace(M=terms.M, C=c, Jn=terms.Jn, P=terms.P, B=terms.B) for c in Cs]
        pert = [(tpm[i], tpm[nq + i], ts[i], ts[nq + i]) for i in range(nq)]
    else:
        pert = None
    for i in range(nq):
        e = np.zeros(nq)
        e[i] = eps
        # q⁺ ± e: terms at the perturbed q⁺
        if pert is None:
            tp = model.evaluate(q_next + e, (q_next + e - q) / h)
            tm = model.evaluate(q_next - e, (q_next - e - q) / h)
        else:
            tp, tm, sp_, sm_ = pert[i]
        D_qp[:, i] = (momentum(tp, q_prev, q, q_next + e) - momentum(tm, q_prev, q, q_next - e)) / (2 * eps)
        T_qp[:, i] = (tp.P @ (q_next + e - q) - tm.P @ (q_next - e - q)) / (2 * eps * h)
        # q ± e: the velocity in C(q⁺, v⁺) changes, and the explicit −2 M q / h term
        if pert is None:
            sp_ = model.evaluate(q_next, (q_next - q - e) / h)
            sm_ = model.evaluate(q_next, (q_next - q + e) / h)
        D_q[:, i] = (momentum(sp_, q_prev, q + e, q_next) - momentum(sm_, q_prev, q - e, q_next)) / (2 * eps)
    T_q[:] = -terms.P / h
    D_u = -terms.B
    E = D_qp
    F = np.zeros((nq, m))
    F[:, lay.gamma] = -terms.Jn.T
    F[:, lay.beta] = -terms.P.T
    if nl:
        F[:, lay.limit] = -terms.limit_N.T
    Df = np.concatenate([D_qm, D_q, D_u], axis=1)
    theta_ref = np.concatenate([q_prev, q, u])
    y_ref = np.zeros(m)
    y_ref[lay.gamma], y_ref[lay.beta] = gamma, beta
    if nl:
        y_ref[lay.limit] = lam_lim
    f0 = d0 - E @ q_next - F @ y_ref - Df @ theta_ref
    # second block
    G = np.zeros((m, nq))
    G[lay.gamma] = -terms.N
    G[lay.beta] = -T_qp
    H = np.zeros((m, m))
    H[lay.psi, lay.gamma] = -(model.friction if friction is None else friction) * np.eye(nc)
    H[lay.psi, lay.beta] = Ed.T
    H[lay.beta, lay.psi] = -Ed
    eta0 = terms.P @ (q_next - q) / h  # tangential velocity at the reference
    h0 = np.zeros(m)
    h0[lay.gamma] = -(terms.phi - terms.N @ q_next)
    Dh = np.zeros((m, 2 * nq + nu))
    Dh[lay.beta, nq : 2 * nq] = -T_q
    h0[lay.beta] = -(eta0 - T_qp @ q_next - T_q @ q)
    if nl:
        G[lay.limit] = -terms.limit_N
        h0[lay.limit] = -(terms.limit_phi - terms.limit_N @ q_next)
    return StepLcp(E, F, G, H, f0, Df, h0, Dh, lay)


@dataclass
class StepResult:
    """Outcome of one simulated step."""

    q_next: np.ndarray
    gamma: np.ndarray  # normal impulses (nc,)
    beta: np.ndarray  # friction impulses (nc·d,)
    psi: np.ndarray
    status: LcpStatus
    lcp_iterations: int
    fixed_point_iterations: int
    converged: bool
    lcp: object = field(default=None, repr=False)  # the last interior-point result (None: active sets alone)
    fallback: bool = False  # the nonlinear iteration failed; this is the eq. 12 step
    energy_scale: float = 1.0  # α < 1: the step q⁺ − q was shortened to α of it (see limit_energy)
    y: np.ndarray | None = field(default=None, repr=False)  # the last LCP iterate's y = (γ, ψ, β, λ_lim)
    z: np.ndarray | None = field(default=None, repr=False)  # and z: its active set warm-starts the next step


#: energy (J) a step may gain beyond the work of its inputs before :func:`limit_energy` acts
ENERGY_TOL = 1e-8


def limit_energy(model, q_prev, q, q_next, h: float, u, impulse=None, *, tol: float = ENERGY_TOL):
    """Shorten a step so that it creates no mechanical energy: returns (q⁺', α).

    With v = (q − q⁻)/h and v⁺ = (q⁺ − q)/h, the step may raise E = T + V by at most
    the work of the inputs and the external impulse, W(α) = α (h B(q) u + j)·v⁺, plus
    ``tol``.  If E(q⁺, v⁺) exceeds that, q⁺' = q + α (q⁺ − q) with the largest α in
    [0, 1] (bisection) that satisfies it; α = 0 holds q (E = V(q) ≤ E(q, v) when no
    work is done): contact and friction impulses of eqs. 11-12 only dissipate, so a
    rise comes from the linearisation of a failed or fallback step, never from physics.
    Models without ``mechanical_energy`` are returned unchanged (α = 1).
    """
    energy = getattr(model, "mechanical_energy", None)
    if energy is None or not np.all(np.isfinite(q_next)):
        return q_next, 1.0
    v, dq = (q - q_prev) / h, q_next - q
    e0 = energy(q, v)
    if energy(q_next, dq / h) <= e0 + tol:
        return q_next, 1.0
    g = h * (model.evaluate(q).B @ u) + (0.0 if impulse is None else impulse)
    w1 = float(g @ (dq / h))

    def excess(a):
        return energy(q + a * dq, a * dq / h) - e0 - max(a * w1, 0.0) - tol

    if excess(1.0) <= 0.0:
        return q_next, 1.0
    lo, hi = 0.0, 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) <= 0.0 else (lo, mid)
    return q + lo * dq, lo


def _active_set(lay: ContactLayout, y: np.ndarray, z: np.ndarray):
    """Active set for :func:`polish` of a contact LCP: y_i basic where y_i > z_i, except
    that of two opposite friction directions at most one is basic (stiction splits are
    otherwise free), and a contact in flight keeps its sliding speed ψ fixed."""
    basic = y > z
    nc, d = lay.nc, lay.d
    beta_b = basic[lay.beta].reshape(nc, d // 2, 2)
    beta_v = y[lay.beta].reshape(nc, d // 2, 2)
    both = beta_b[..., 0] & beta_b[..., 1]
    drop_first = both & (beta_v[..., 0] < beta_v[..., 1])
    beta_b[..., 0] &= ~drop_first
    beta_b[..., 1] &= ~(both & ~drop_first)
    basic[lay.beta] = beta_b.reshape(-1)
    fixed = np.zeros_like(basic)
    flight = ~basic[lay.gamma]
    fixed[lay.psi] = flight
    return basic, fixed


def _net_friction(lay: ContactLayout, y: np.ndarray) -> np.ndarray:
    """y with each pair of opposite friction directions replaced by its net impulse on the
    larger one (the other zero): the split :func:`polish` keeps when a redundant active set
    leaves it free."""
    out = y.copy()
    b = y[lay.beta].reshape(lay.nc, lay.d // 2, 2)
    net = b[..., 0] - b[..., 1]
    nb = np.stack([np.maximum(net, 0.0), np.maximum(-net, 0.0)], axis=-1)
    out[lay.beta] = nb.reshape(-1)
    return out


def _check_vec(name: str, v, n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or Inf")
    return a


def step_lcp(model, q_prev, q, u, h: float) -> StepLcp:
    """The partially linearised one-step LCP of eq. 12 (terms at q, M⁻ = M(q⁻))."""
    nq, nu = model.nq, model.nu
    q_prev = _check_vec("q_prev", q_prev, nq)
    q = _check_vec("q", q, nq)
    _check_vec("u", u, nu)
    _check_h(h)
    terms = model.evaluate(q, (q - q_prev) / h)
    return build_step_lcp(terms, h, model.friction, q, model.friction_directions)


def _check_h(h) -> None:
    if not isinstance(h, (int, float, np.floating)) or not np.isfinite(h) or h <= 0:
        raise ValueError(f"h must be a positive time step, got {h!r}")


#: complementarity of the re-solve when the active-set polish finds no exact solution
_TIGHT_KAPPA = 1e-11
_TIGHT_OPTIONS = LcpSolverOptions(kappa_tol=_TIGHT_KAPPA, residual_tol=1e-11, max_iterations=100,
                                  warm_start_floor=1e-12)


def nonlinear_step(model, q_prev, q, u, h: float, *, impulse=None, kappa: float = 1e-6,
                   tol: float = 1e-10, max_fixed_point: int = 30, warm=None,
                   polish_active_set: bool = True,
                   picard_iterations: int = 4, energy_guard: str = "fallback") -> StepResult:
    """One step of the nonlinear contact dynamics (eq. 11): terms at q⁺.

    Solved by iterating on the linearisation point q_lin: solve an LCP to
    ``kappa`` (interior point, converge mode), set q_lin ← q⁺, until
    ‖Δq⁺‖∞ < tol.  The first ``picard_iterations`` use the terms evaluated
    at q_lin and held constant (cheap; enough when they vary slowly); later
    ones the first-order expansion of the whole step at the iterate
    (:func:`linearize_step`, a Josephy-Newton step: fast links, impacts).  At
    convergence every term is evaluated at q⁺ and φ(q⁺) is exact, so the
    result solves eq. 11.

    Args:
        model: a ContactModel.
        q_prev, q: the two last configurations.
        u: the inputs as forces/torques held over the step (the LCP uses the
            impulse h·u).
        h: time step.
        impulse: optional external generalised impulse (nq,).
        kappa: complementarity tolerance of the LCP solves.
        warm: optional previous StepResult to warm-start from: the fixed-point iteration
            starts at its ``q_next``, and when it carries the last LCP iterate (``y``,
            ``z``) of a converged step, that active set is tried first (see below).
        polish_active_set: after each converged LCP solve, solve the LCP exactly
            on the identified active set (:func:`cimpc_drake.lcp.polish`) when
            that gives a non-negative solution: exact complementarity, no
            penetration or stored barrier energy from the relaxation κ.  When it
            does not, the interior point is continued to complementarity 1e-11.  Before
            an interior-point solve, the active set of the last iterate (of the warm
            start's step for the first one) is tried the same way: when it gives an exact
            solution, that is the solution and no interior-point solve is needed (contact
            modes persist over most steps and iterations).
        energy_guard: ``"fallback"`` (default): a step that did not converge (the
            eq. 12 fallback or the last iterate) is shortened by :func:`limit_energy`
            so that it creates no energy; ``"always"``: every step is; ``"off"``.
    """
    if energy_guard not in ("off", "fallback", "always"):
        raise ValueError(f"energy_guard must be 'off', 'fallback' or 'always', got {energy_guard!r}")
    nq, nu = model.nq, model.nu
    q_prev = _check_vec("q_prev", q_prev, nq)
    q = _check_vec("q", q, nq)
    u = _check_vec("u", u, nu)
    _check_h(h)
    j = None if impulse is None else _check_vec("impulse", impulse, nq)
    opts = LcpSolverOptions(kappa_tol=kappa, residual_tol=1e-9, max_iterations=100)
    q_lin = q + (q - q_prev) if warm is None else warm.q_next.copy()
    ws = None
    total_it = 0
    status = LcpStatus.ITERATION_LIMIT
    res = None
    conv = False
    k = 0
    lay = ContactLayout(model.nc, model.friction_directions, getattr(model, "nl", 0))
    y_lin = z_lin = None
    y_act, z_act = None, None  # the point whose active set is tried before an interior-point solve
    wy, wz = getattr(warm, "y", None), getattr(warm, "z", None)
    if wy is not None and wz is not None and np.shape(wy) == (lay.m,) and np.shape(wz) == (lay.m,):
        y_act, z_act = np.asarray(wy, dtype=float), np.asarray(wz, dtype=float)
    for k in range(1, max_fixed_point + 1):
        if k <= picard_iterations or y_lin is None:
            # Picard: terms at q_lin, held constant (cheap, contracts for slowly varying terms)
            terms = model.evaluate(q_lin, (q_lin - q) / h)
            lcp = build_step_lcp(terms, h, model.friction, q_lin, model.friction_directions)
        else:
            # Newton (Josephy): first-order expansion of the whole step at the iterate
            lcp = linearize_step(model, q_prev, q, q_lin, h * u, y_lin[lay.gamma], y_lin[lay.beta], h,
                                 limit_impulse=y_lin[lay.limit])
        f, hv = lcp.vectors(q_prev, q, h * u, impulse=j)
        exact = None
        if polish_active_set and y_act is not None:
            # the last iterate's active set first: the set rarely changes between fixed-point
            # iterations, and when it gives a non-negative complementary solution of this LCP
            # that solution is exact, with no interior-point solve
            basic, fixed = _active_set(lcp.layout, y_act, z_act)
            xp, yp, zp, ok = polish(lcp.E, lcp.F, lcp.G, lcp.H, f, hv, y_act, z_act, basic_y=basic, fixed_y=fixed,
                                    least_squares=True, y_ref=_net_friction(lcp.layout, y_act), reduced=True)
            if ok:
                exact = (xp, yp, zp)
                status = LcpStatus.CONVERGED
        if exact is not None:
            x, y, z = exact
        else:
            fl = FactoredLcp(lcp.E, lcp.F, lcp.G, lcp.H, linear_solver="dense")
            res = fl.solve(f, hv, options=opts, warm_start=ws)
            total_it += res.iterations
            status = res.status
            if status != LcpStatus.CONVERGED:
                break
            x, y, z = res.x, res.y, res.z
        if polish_active_set and exact is None:
            basic, fixed = _active_set(lcp.layout, y, z)
            xp, yp, zp, ok = polish(lcp.E, lcp.F, lcp.G, lcp.H, f, hv, y, z, basic_y=basic, fixed_y=fixed,
                                    least_squares=True, y_ref=_net_friction(lcp.layout, y), reduced=True)
            if ok:
                x, y, z = xp, yp, zp
            elif kappa > _TIGHT_KAPPA:
                # no exact active-set solution (a degenerate or mis-identified set): drive the
                # interior point itself further along the central path instead
                tight = fl.solve(f, hv, options=_TIGHT_OPTIONS, warm_start=(x, y, z))
                total_it += tight.iterations
                if tight.status == LcpStatus.CONVERGED:
                    x, y, z = tight.x, tight.y, tight.z
        dq = np.abs(x - q_lin).max()
        q_lin, y_lin, z_lin = x, y, z
        y_act, z_act = y, z
        ws = (x, np.maximum(y, 1e-6), np.maximum(z, 1e-6))
        if dq < tol:
            conv = True
            break
    if not (conv and status == LcpStatus.CONVERGED):
        # the nonlinear iteration failed: take the partially linearised step of eq. 12
        # (terms at q), one LCP that is well posed whenever the nonlinear one is hard
        lin = step_lcp(model, q_prev, q, u, h)
        f, hv = lin.vectors(q_prev, q, h * u, impulse=j)
        rl = FactoredLcp(lin.E, lin.F, lin.G, lin.H, linear_solver="dense").solve(f, hv, options=opts)
        total_it += rl.iterations
        if rl.status == LcpStatus.CONVERGED:
            y = rl.y
            q_next, alpha = rl.x.copy(), 1.0
            if energy_guard != "off":
                q_next, alpha = limit_energy(model, q_prev, q, q_next, h, u, j)
            return StepResult(
                q_next=q_next, gamma=y[lay.gamma].copy(), beta=y[lay.beta].copy(), psi=y[lay.psi].copy(),
                status=status, lcp_iterations=total_it, fixed_point_iterations=k, converged=False, lcp=rl,
                fallback=True, energy_scale=alpha)
        x, y = res.x, res.y
    converged = conv and status == LcpStatus.CONVERGED
    q_next, alpha = np.array(x, dtype=float), 1.0
    if energy_guard == "always" or (energy_guard == "fallback" and not converged):
        q_next, alpha = limit_energy(model, q_prev, q, q_next, h, u, j)
    return StepResult(
        q_next=q_next, gamma=y[lay.gamma].copy(), beta=y[lay.beta].copy(), psi=y[lay.psi].copy(),
        status=status, lcp_iterations=total_it, fixed_point_iterations=k,
        converged=converged, lcp=res, energy_scale=alpha,
        y=np.array(y, dtype=float) if converged else None, z=np.array(z, dtype=float) if converged else None,
    )
