"""The paper's point-foot quadruped planning model (§V-B "Point-foot model", Table V).

A single rigid body with four point feet (the reference implementation's
"centroidal quadruped"), as a :class:`~cimpc_drake.contact.model.ContactModel`
with analytic terms:

* q = (p_b, θ, p_1, p_2, p_3, p_4) ∈ R¹⁸: body centre-of-mass position (world),
  body Euler angles θ = (θ₁, θ₂, θ₃) with R(θ) = R_z(θ₁) R_y(θ₂) R_x(θ₃)
  (the reference's ``euler_rotation_matrix``; θ₂ is the pitch), and the four
  foot points (world), in the order FL, FR, RL, RR;
* u = (f_1, …, f_4) ∈ R¹²: the force each leg exerts on the body at its foot
  point (world frame); the foot receives −f_i (the leg is massless);
* M = blkdiag(m_b I₃, I_b, m_f I₁₂) (constant);
* C(q, v) = (m_b g e_z, ω × I_b ω, m_f g e_z ×4) + D v with ω = θ̇ (the
  reference's gyroscopic term on the Euler rates) and D = diag(d_p I₃, d_θ I₃,
  d_f I₁₂) an optional linear damping;
* B(q) = [I I I I; Rᵀ[r₁]× … Rᵀ[r₄]×; −I₁₂], r_i = p_i − p_b;
* each contact pairs a foot with a terrain surface: φ = surface.φ(p_i) − radius,
  N, Jn, P the surface's gradient, normal and tangents (d = 4) on the foot's
  three coordinates.

Parameters: :class:`PointFootParams`; :func:`reference_params` are the
reference implementation's (13.5 kg body, inertia diag(0.178533, 0.377999,
0.456542), 0.2 kg feet, μ = 0.3, damping 10 / 30 / 10); the Go1's are derived
from its full plant by :func:`cimpc_drake.robots.go1_point_foot.derive_params`.
numpy only (no Drake).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cimpc_drake.contact.model import ContactTerms, _vector
from cimpc_drake.contact.terrain import Terrain

__all__ = ["PointFootParams", "FootContact", "PointFootModel", "euler_rotation", "euler_rotation_derivatives",
           "reference_params",
           "FEET", "GRAVITY"]

FEET = ("FL", "FR", "RL", "RR")
GRAVITY = 9.81


def _positive(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not math.isfinite(x) or x <= 0:
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return x


def _nonneg(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number >= 0, got {value!r}") from None
    if not math.isfinite(x) or x < 0:
        raise ValueError(f"{name} must be a number >= 0, got {value!r}")
    return x


@dataclass(frozen=True)
class PointFootParams:
    """Physical parameters of the point-foot model.

    Attributes:
        body_mass: m_b (kg).
        body_inertia: I_b (3x3, body frame, about the body CoM), as nested tuples.
        foot_mass: m_f (kg) of each foot.
        friction: μ.
        damping: (d_p, d_θ, d_f) linear damping on body translation (N·s/m),
            orientation (N·m·s) and feet (N·s/m).
        foot_radius: contact radius of a foot (m; the gap is surface.φ − radius).
        gravity: g (m/s²).
    """

    body_mass: float
    body_inertia: tuple
    foot_mass: float
    friction: float
    damping: tuple[float, float, float] = (0.0, 0.0, 0.0)
    foot_radius: float = 0.0
    gravity: float = GRAVITY

    def __post_init__(self):
        object.__setattr__(self, "body_mass", _positive("body_mass", self.body_mass))
        object.__setattr__(self, "foot_mass", _positive("foot_mass", self.foot_mass))
        object.__setattr__(self, "friction", _positive("friction", self.friction))
        object.__setattr__(self, "gravity", _positive("gravity", self.gravity))
        object.__setattr__(self, "foot_radius", _nonneg("foot_radius", self.foot_radius))
        try:
            I = np.asarray(self.body_inertia, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"body_inertia must be a 3x3 matrix, got {self.body_inertia!r}") from None
        if I.shape == (3,):
            I = np.diag(I)
        if I.shape != (3, 3) or not np.all(np.isfinite(I)) or not np.allclose(I, I.T, atol=1e-12):
            raise ValueError(f"body_inertia must be a finite symmetric 3x3 matrix (or its diagonal), got {I}")
        if np.linalg.eigvalsh(I).min() <= 0:
            raise ValueError("body_inertia must be positive definite")
        object.__setattr__(self, "body_inertia", tuple(map(tuple, I.tolist())))
        try:
            d = tuple(_nonneg("damping", x) for x in self.damping)
        except TypeError:
            raise ValueError(f"damping must be 3 numbers >= 0, got {self.damping!r}") from None
        if len(d) != 3:
            raise ValueError(f"damping must be 3 numbers >= 0 (translation, orientation, feet), got {self.damping!r}")
        object.__setattr__(self, "damping", d)

    @property
    def inertia(self) -> np.ndarray:
        """Body inertia as an array (kg m²)."""
        return np.array(self.body_inertia)

    @property
    def total_mass(self) -> float:
        """Body plus four feet mass (kg)."""
        return self.body_mass + 4 * self.foot_mass


def reference_params() -> PointFootParams:
    """The reference implementation's centroidal quadruped (for the published references)."""
    return PointFootParams(body_mass=13.5, body_inertia=(0.178533, 0.377999, 0.456542), foot_mass=0.2,
                           friction=0.3, damping=(10.0, 30.0, 10.0), foot_radius=0.0)


@dataclass(frozen=True)
class FootContact:
    """Foot ``foot`` (index 0..3 into FL, FR, RL, RR) against terrain surface ``surface``."""

    foot: int
    surface: str = "ground"

    def __post_init__(self):
        if not isinstance(self.foot, (int, np.integer)) or isinstance(self.foot, bool) or not 0 <= self.foot < 4:
            raise ValueError(f"foot must be an index 0..3 (FL, FR, RL, RR), got {self.foot!r}")
        if not isinstance(self.surface, str) or not self.surface:
            raise ValueError(f"surface must be a non-empty surface name, got {self.surface!r}")

    @property
    def name(self) -> str:
        """Contact name: foot name and surface, ``<foot>_<surface>``."""
        return f"{FEET[self.foot]}_{self.surface}"


def euler_rotation(theta) -> np.ndarray:
    """R(θ) = R_z(θ₁) R_y(θ₂) R_x(θ₃) (body to world)."""
    a, b, c = theta
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    return np.array([
        [ca * cb, ca * sb * sc - sa * cc, ca * sb * cc + sa * sc],
        [sa * cb, sa * sb * sc + ca * cc, sa * sb * cc - ca * sc],
        [-sb, cb * sc, cb * cc],
    ])


def euler_rotation_derivatives(theta) -> np.ndarray:
    """dR/dθ_i, (3, 3, 3) with the last index i."""
    a, b, c = theta
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    Rz = np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cc, -sc], [0.0, sc, cc]])
    dRz = np.array([[-sa, -ca, 0.0], [ca, -sa, 0.0], [0.0, 0.0, 0.0]])
    dRy = np.array([[-sb, 0.0, cb], [0.0, 0.0, 0.0], [-cb, 0.0, -sb]])
    dRx = np.array([[0.0, 0.0, 0.0], [0.0, -sc, -cc], [0.0, cc, -sc]])
    return np.stack([dRz @ Ry @ Rx, Rz @ dRy @ Rx, Rz @ Ry @ dRx], axis=-1)


def _skew(r: np.ndarray) -> np.ndarray:
    x, y, z = r
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


class PointFootModel:
    """:class:`~cimpc_drake.contact.model.ContactModel` of the point-foot quadruped (module docstring).

    Args:
        params: :class:`PointFootParams`.
        terrain: the :class:`Terrain`.
        contacts: :class:`FootContact` s in contact order (default: the four feet on "ground").
        position_lower, position_upper: optional (18,) bounds on q used by the
            trajectory optimiser (default ±inf; no joint-limit constraints in the dynamics).

    Attributes: nq = 18, nv = 18, nu = 12, nc, friction, friction_directions = 4, nl = 0,
    params, terrain, contacts, position_names, input_names, contact_names, planar = False.
    """

    nq = 18
    nv = 18
    nu = 12
    friction_directions = 4
    nl = 0
    planar = False

    def __init__(self, params: PointFootParams, terrain: Terrain, contacts: Sequence[FootContact] | None = None,
                 *, position_lower=None, position_upper=None):
        if not isinstance(params, PointFootParams):
            raise ValueError(f"params must be PointFootParams, got {type(params).__name__}")
        if not isinstance(terrain, Terrain):
            raise ValueError(f"terrain must be a Terrain, got {type(terrain).__name__}")
        contacts = tuple(FootContact(i) for i in range(4)) if contacts is None else tuple(contacts)
        if not contacts:
            raise ValueError("contacts must not be empty")
        for c in contacts:
            if not isinstance(c, FootContact):
                raise ValueError(f"contacts must be FootContact objects, got {type(c).__name__}")
            if c.surface not in terrain:
                raise ValueError(f"contact {c.name!r}: surface {c.surface!r} is not in the terrain "
                                 f"(surfaces: {', '.join(terrain.names)})")
        names = [c.name for c in contacts]
        if len(set(names)) != len(names):
            raise ValueError(f"contacts: duplicate foot/surface pairs {names}")
        self.params, self.terrain, self.contacts = params, terrain, contacts
        self.nc = len(contacts)
        self.friction = params.friction
        self.contact_names = tuple(names)
        self.position_names = ("body_x", "body_y", "body_z", "body_yaw", "body_pitch", "body_roll") + tuple(
            f"{f}_{a}" for f in FEET for a in "xyz")
        self.input_names = tuple(f"{f}_f{a}" for f in FEET for a in "xyz")
        lo = np.full(18, -np.inf) if position_lower is None else np.asarray(position_lower, dtype=float)
        hi = np.full(18, np.inf) if position_upper is None else np.asarray(position_upper, dtype=float)
        if lo.shape != (18,) or hi.shape != (18,) or np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
            raise ValueError("position_lower/position_upper must be (18,) bounds with lower <= upper")
        self.position_lower, self.position_upper = lo, hi
        m_b, m_f = params.body_mass, params.foot_mass
        self._I = params.inertia
        self._M = np.zeros((18, 18))
        self._M[:3, :3] = m_b * np.eye(3)
        self._M[3:6, 3:6] = self._I
        self._M[6:, 6:] = m_f * np.eye(12)
        g = params.gravity
        self._G = np.zeros(18)
        self._G[2] = m_b * g
        self._G[8::3] = m_f * g
        dp, dth, df = params.damping
        self._D = np.concatenate([np.full(3, dp), np.full(3, dth), np.full(12, df)])
        self._feet = np.array([c.foot for c in contacts])
        self._surface_groups = []
        for s in dict.fromkeys(c.surface for c in contacts):
            idx = np.array([i for i, c in enumerate(contacts) if c.surface == s])
            self._surface_groups.append((terrain.surface(s), idx))
        # translational Jacobians: selection of each contact's foot coordinates
        self._Jp = np.zeros((self.nc, 3, 18))
        for i, f in enumerate(self._feet):
            self._Jp[i, :, 6 + 3 * f:9 + 3 * f] = np.eye(3)

    def __repr__(self) -> str:
        return f"PointFootModel(nc={self.nc}, friction={self.friction}, surfaces={self.terrain.names})"

    @property
    def total_mass(self) -> float:
        """m_b + 4 m_f (kg)."""
        return self.params.total_mass

    def position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) bounds on q for the trajectory optimiser."""
        return self.position_lower.copy(), self.position_upper.copy()

    # ----------------------------------------------------------------- kinematics
    @staticmethod
    def feet(q: np.ndarray) -> np.ndarray:
        """Foot positions (4, 3)."""
        return np.asarray(q[6:18], dtype=float).reshape(4, 3)

    def contact_positions(self, q) -> np.ndarray:
        """World positions (nc, 3) of the contact feet at ``q``."""
        q = _vector("q", q, 18)
        return self.feet(q)[self._feet]

    def input_matrix(self, q) -> np.ndarray:
        """B(q) (18, 12)."""
        q = np.asarray(q, dtype=float)
        R = euler_rotation(q[3:6])
        B = np.zeros((18, 12))
        pb = q[:3]
        for k in range(4):
            B[:3, 3 * k:3 * k + 3] = np.eye(3)
            B[3:6, 3 * k:3 * k + 3] = R.T @ _skew(q[6 + 3 * k:9 + 3 * k] - pb)
            B[6 + 3 * k:9 + 3 * k, 3 * k:3 * k + 3] = -np.eye(3)
        return B

    def bias(self, q, v) -> np.ndarray:
        """C(q, v) = gravity + ω × I ω + D v (18,)."""
        w = np.asarray(v[3:6], dtype=float)
        C = self._G + self._D * v
        C[3:6] += np.cross(w, self._I @ w)
        return C

    # ----------------------------------------------------------------- ContactModel
    def evaluate(self, q, v=None) -> ContactTerms:
        """All :class:`ContactTerms` at ``q`` and ``v`` (zeros when None)."""
        q = _vector("q", q, 18)
        v = np.zeros(18) if v is None else _vector("v", v, 18)
        nc = self.nc
        p = self.feet(q)[self._feet]
        phi = np.empty(nc)
        W = np.empty((nc, 4, 3))  # rows: grad, normal, t1, t2
        for surface, idx in self._surface_groups:
            ps = p[idx]
            phi[idx] = surface.phi(ps)
            W[idx, 0] = surface.grad(ps)
            W[idx, 1] = surface.normal(ps)
            W[idx, 2:] = np.swapaxes(surface.tangents(ps), -1, -2)
        phi -= self.params.foot_radius
        Jp = self._Jp.copy()
        R = W @ Jp  # (nc, 4, 18)
        P = np.empty((nc, 4, 18))
        P[:, 0::2] = R[:, 2:]
        P[:, 1::2] = -R[:, 2:]
        return ContactTerms(
            M=self._M.copy(), C=self.bias(q, v), B=self.input_matrix(q), phi=phi, N=R[:, 0].copy(),
            Jn=R[:, 1].copy(), P=P.reshape(nc * 4, 18), Jp=Jp, p=p, limit_phi=np.zeros(0),
            limit_N=np.zeros((0, 18)),
        )

    def gaps(self, q) -> np.ndarray:
        """φ of :meth:`evaluate` at ``q`` alone, (nc,): the feet and the surfaces' gaps, none of
        the dynamics terms (equal to ``evaluate(q).phi``; the controller's eq. 38 offsets)."""
        q = _vector("q", q, 18)
        p = self.feet(q)[self._feet]
        phi = np.empty(self.nc)
        for surface, idx in self._surface_groups:
            phi[idx] = surface.phi(p[idx])
        phi -= self.params.foot_radius
        return phi

    # ----------------------------------------------------------------- analytic derivatives
    def _surface_derivatives(self, p: np.ndarray):
        """Per contact: normal n, tangent t1, and dn/dp, dt1/dp (nc, 3, 3) at foot points p (nc, 3)."""
        nc = self.nc
        n = np.empty((nc, 3))
        t1 = np.empty((nc, 3))
        dn = np.empty((nc, 3, 3))
        for surface, idx in self._surface_groups:
            ps = p[idx]
            g = surface.grad(ps)
            Hs = surface.hessian(ps)
            ng = np.linalg.norm(g, axis=-1)
            nn = g / ng[:, None]
            n[idx] = nn
            proj = np.eye(3)[None] - nn[:, :, None] * nn[:, None, :]
            dn[idx] = proj @ Hs / ng[:, None, None]
        t1[:, 0], t1[:, 1], t1[:, 2] = n[:, 2], 0.0, -n[:, 0]
        dt1 = np.zeros((nc, 3, 3))
        dt1[:, 0], dt1[:, 2] = dn[:, 2], -dn[:, 0]
        return n, t1, dn, dt1

    def step_jacobian(self, q_next, q, u, gamma, beta, h: float):
        """Exact derivatives of the one-step rows of eq. 11 with every term at q⁺ = ``q_next``:

        the momentum residual d = M (q⁺ − 2q + q⁻)/h + h C(q⁺, (q⁺ − q)/h) − Jnᵀγ − Pᵀβ − B u
        and the tangential rows P(q⁺)(q⁺ − q)/h. Returns (∂d/∂q⁺, ∂d/∂q, ∂tan/∂q⁺), shapes
        (18, 18), (18, 18), (nc·4, 18); the remaining blocks are constant (∂d/∂q⁻ = M/h,
        ∂tan/∂q = −P/h, ∂d/∂u = −B, ∂d/∂γ = −Jnᵀ, ∂d/∂β = −Pᵀ).
        """
        qp = np.asarray(q_next, dtype=float)
        v = (qp - np.asarray(q, dtype=float)) / h
        u = np.asarray(u, dtype=float).reshape(4, 3)
        gamma = np.asarray(gamma, dtype=float)
        beta = np.asarray(beta, dtype=float).reshape(self.nc, 4)
        # dC/dv: damping and the gyroscopic term ω × I ω
        dCdv = np.diag(self._D)
        w = v[3:6]
        dCdv[3:6, 3:6] += _skew(w) @ self._I - _skew(self._I @ w)
        Dqp = self._M / h + dCdv
        Dq = -2.0 * self._M / h - dCdv
        # − B(q⁺) u: body torque rows Rᵀ Σ r_k × f_k
        R = euler_rotation(qp[3:6])
        dR = euler_rotation_derivatives(qp[3:6])
        pb = qp[:3]
        tau_w = np.zeros(3)
        for k in range(4):
            rk = qp[6 + 3 * k:9 + 3 * k] - pb
            tau_w += np.cross(rk, u[k])
            Sk = R.T @ _skew(u[k])  # d(Rᵀ (r × f))/dr = −Rᵀ[f]×
            Dqp[3:6, 6 + 3 * k:9 + 3 * k] += Sk
            Dqp[3:6, 0:3] -= Sk
        for i in range(3):
            Dqp[3:6, 3 + i] -= dR[:, :, i].T @ tau_w
        # − Jnᵀγ − Pᵀβ: foot forces n γ + t1 (β₀ − β₁) + t2 (β₂ − β₃) with n, t1 depending on the foot point
        p = self.feet(qp)[self._feet]
        n, t1, dn, dt1 = self._surface_derivatives(p)
        b1 = beta[:, 0] - beta[:, 1]
        T = np.zeros((self.nc * 4, 18))
        for i, f in enumerate(self._feet):
            sl = slice(6 + 3 * f, 9 + 3 * f)
            Dqp[sl, sl] -= dn[i] * gamma[i] + dt1[i] * b1[i]
            dp = v[sl]  # (q⁺ − q)/h of this foot
            row1 = t1[i] / h + dt1[i].T @ dp
            row2 = np.array([0.0, 1.0 / h, 0.0])
            T[4 * i + 0, sl], T[4 * i + 1, sl] = row1, -row1
            T[4 * i + 2, sl], T[4 * i + 3, sl] = row2, -row2
        return Dqp, Dq, T
