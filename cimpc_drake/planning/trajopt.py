"""Contact-implicit trajectory optimisation (the paper's offline step, §IV-F, §VI-A).

The discretisation is exactly the one of :mod:`cimpc_drake.contact.dynamics`
in its nonlinear form (eq. 11): for every step t = 0 .. T−1, mapping
(q_t, q_{t+1}, u_t) to q_{t+2}, with impulses u, γ, β over the step,

    d_t  = M(q_{t+2})(q_{t+2} − 2 q_{t+1} + q_t)/h
           + h C(q_{t+2}, v_{t+2}) − Jn(q_{t+2})ᵀ γ_t − P(q_{t+2})ᵀ β_t − B(q_{t+2}) u_t = 0
    s_φ  = φ(q_{t+2})                                   γ ∘ s_φ = 0
    η    = P(q_{t+2}) (q_{t+2} − q_{t+1})/h + E ψ_t      β ∘ η  = 0
    s_ψ  = μ γ_t − Eᵀ β_t                               ψ ∘ s_ψ = 0

with every variable and slack ≥ 0, so a solution is a trajectory of the
LcpSimulator's :func:`~cimpc_drake.contact.dynamics.nonlinear_step` (the
residual is :func:`~cimpc_drake.contact.dynamics._momentum_residual`).

Decision variables: q_0 .. q_{T+1} (q_0, q_1 fixed by bounds when the motion
gives a start), u_t, γ_t, β_t, ψ_t and the slacks s_φ, η, s_ψ.  The nonlinear
rows of one step (d_t, φ − s_φ, tangential row − η) are a single Python
constraint on that step's variables only, evaluated on doubles for values and
on AutoDiffXd for gradients, the Jacobian assembled from the model's own terms
(exact blocks for u, γ, β, ψ, slacks and q_t; central differences of the model
terms for q_{t+1}, q_{t+2}), so IPOPT sees the block-sparse structure.

Complementarity is handled by an exact ℓ1 penalty ρ Σ (γ∘s_φ + ψ∘s_ψ + β∘η)
(all factors are non-negative, so the sum is the ℓ1 norm of the
complementarity vector; the "elastic mode" of the paper's ref. [34]) and,
optionally, the relaxation γ∘s_φ ≤ ε (etc.) in a schedule of warm-started
solves with increasing ρ and decreasing ε.

Task terms come from a :class:`MotionSpec` (see
:mod:`cimpc_drake.tasks` for the registry of shipped motions):
periodicity with a stride (q_T = q_0 + s, q_{T+1} = q_1 + s), start
configurations, waypoint bounds on coordinates or contact gaps over knot
ranges, coordinate and input bounds, costs on input effort, configuration
smoothness (second differences) and friction impulses.

Functions: :func:`optimize` (MotionSpec → :class:`TrajOptResult`),
:func:`check_reference` (the residuals JSON), :func:`replay` (open loop in
``nonlinear_step``), :func:`inverse_dynamics_guess` (impulses for a
configuration guess), :func:`model_hash`.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace

import numpy as np

from cimpc_drake.constants import GRAVITY
from cimpc_drake.contact.dynamics import ContactLayout, _momentum_residual, nonlinear_step
from cimpc_drake.planning.reference import Reference

__all__ = [
    "Waypoint", "Mirror", "MotionSpec", "TrajOptOptions", "Stage", "TrajOptResult", "TrajectoryOptimizer",
    "optimize", "check_reference", "check_motion", "replay", "inverse_dynamics_guess", "model_hash", "total_mass",
]

# ----------------------------------------------------------------------------- problem description
@dataclass(frozen=True)
class Waypoint:
    """A bound on one quantity over a range of knots (configuration indices, 0 .. T+1).

    Attributes:
        knots: (first, last) configuration indices, inclusive.
        kind: ``"q"`` (coordinate ``index`` of q), ``"gap"`` (contact gap φ of contact ``index``)
            or ``"normal"`` (normal impulse γ of contact ``index`` over the step ending at the
            knot: knots ≥ 2; a lower bound > 0 keeps a stance contact strictly loaded, not
            touching with zero force).
        index: coordinate or contact index.
        lower, upper: bounds (±inf for none).
    """

    knots: tuple[int, int]
    kind: str
    index: int
    lower: float = -math.inf
    upper: float = math.inf

    def __post_init__(self):
        if self.kind not in ("q", "gap", "normal"):
            raise ValueError(f"waypoint kind must be 'q', 'gap' or 'normal', got {self.kind!r}")
        a, b = self.knots
        if not (0 <= a <= b):
            raise ValueError(f"waypoint knots must be (first, last) with 0 <= first <= last, got {self.knots}")


@dataclass(frozen=True)
class Stage:
    """One solve of the schedule: penalty weight ρ, relaxation ε (None: no relaxation
    constraint), iteration budget.  ``fix_mode``: identify the contact mode of the
    warm start (per complementarity pair, the factor below ``mode_ratio`` times the
    other) and fix that factor to 0 — a smooth NLP whose
    solution is exactly complementary (a polishing stage)."""

    penalty: float
    relaxation: float | None = None
    max_iterations: int = 1000
    fix_mode: bool = False
    mode_ratio: float = 1e-2
    solver: str | None = None  # None: TrajOptOptions.solver


@dataclass(frozen=True)
class TrajOptOptions:
    """Solver settings (stored in the reference's metadata).

    Attributes:
        solver: ``"ipopt"`` or ``"snopt"``.
        stages: the penalty / relaxation schedule, solved in order, each warm-started
            from the previous one.  Default: IPOPT on the ℓ1-penalised problem (ρ = 10,
            300 iterations: finds the contact mode), then SNOPT with that mode fixed
            (an SQP method converges the smooth polishing problem much faster than
            IPOPT with Drake's limited-memory Hessian).
        tol: IPOPT ``tol`` (and SNOPT optimality tolerance).
        constraint_tol: IPOPT ``constr_viol_tol`` (SNOPT feasibility tolerance).
        fd_eps: central-difference step of the configuration derivatives.
        progress: show a tqdm bar of solver iterations.
        print_level: IPOPT print level (0: silent).
    """

    solver: str = "ipopt"
    stages: tuple[Stage, ...] = (Stage(10.0, None, 300), Stage(1e3, None, 300, fix_mode=True, solver="snopt"))
    tol: float = 1e-9
    constraint_tol: float = 1e-10
    fd_eps: float = 1e-6
    progress: bool = True
    print_level: int = 0

    def to_dict(self) -> dict:
        """The options as a dict, stages included."""
        d = asdict(self)
        d["stages"] = [asdict(s) for s in self.stages]
        return d


@dataclass(frozen=True)
class Mirror:
    """A symmetric gait solved as half a cycle (a biped's leg swap): the second half is the
    first with coordinates, inputs and contacts permuted, so the optimiser solves steps
    0 .. T/2 − 1 with the periodicity q_{T/2+j} = q_j[q] + stride/2 (j = 0, 1) and stores the
    full cycle (the half and its permuted copy).  Each permutation must be an involution
    (applied twice it is the identity); the stride must be invariant under ``q``.

    Attributes:
        q: coordinate permutation (nq,): the mirrored configuration is q[q].
        u: input permutation (nu,).
        contacts: contact permutation (nc,) (normal and friction impulses, ψ).
    """

    q: tuple[int, ...]
    u: tuple[int, ...]
    contacts: tuple[int, ...]

    def __post_init__(self):
        for name in ("q", "u", "contacts"):
            p = np.asarray(getattr(self, name))
            if p.ndim != 1 or sorted(p.tolist()) != list(range(p.size)) or not np.array_equal(p[p], np.arange(p.size)):
                raise ValueError(f"mirror {name} must be a permutation that is its own inverse, got {getattr(self, name)}")

    def check(self, nq: int, nu: int, nc: int) -> None:
        """ValueError unless the q, u and contacts maps have nq, nu and nc entries."""
        for name, n in (("q", nq), ("u", nu), ("contacts", nc)):
            if len(getattr(self, name)) != n:
                raise ValueError(f"mirror {name} must have {n} entries, got {len(getattr(self, name))}")

    def full_cycle(self, x: dict, stride: np.ndarray, d: int) -> dict:
        """The full cycle (2T steps) of a half-cycle solution ``x`` (q: (T + 2, nq), the
        impulse blocks (T, ·)), ``stride``: the half cycle's shift."""
        q = np.asarray(x["q"])
        qm = q[2:, list(self.q)] + stride  # q_{T+2} .. q_{2T+1}
        c = list(self.contacts)

        def per_contact(a, k):
            a = np.asarray(a)
            return a.reshape(a.shape[0], -1, k)[:, c].reshape(a.shape[0], -1)

        out = dict(x)
        out["q"] = np.concatenate([q, qm])
        out["u"] = np.concatenate([x["u"], np.asarray(x["u"])[:, list(self.u)]])
        for key, k in (("gamma", 1), ("psi", 1), ("sphi", 1), ("spsi", 1), ("beta", d), ("eta", d)):
            if key in x:
                out[key] = np.concatenate([x[key], per_contact(x[key], k)])
        return out


@dataclass(frozen=True)
class MotionSpec:
    """Everything that defines one reference motion (data; the registry of the shipped
    motions lives in :mod:`cimpc_drake.tasks`).

    Attributes:
        name: registry name (also the file name of the shipped reference).
        robot: robot registry name (``spec.name``).
        T: number of steps; h: time step (s).
        guess: callable(spec, model, motion) → (T + 2, nq) configuration guess.
        q_start: fixed (q_0, q_1) as a (2, nq) array-like, or None (free).
        q_goal: fixed (q_T, q_{T+1}) as a (2, nq) array-like, or None (free); equal rows
            end the motion at rest there (a segment of a stitched motion).
        stride: configuration shift per period (nq,) for a periodic motion, or None.
        waypoints: :class:`Waypoint` bounds.
        q_lower, q_upper: per-coordinate bounds over the whole motion (None: the plant's limits).
        u_lower, u_upper: per-input bounds on the *force* u/h (None: unbounded).
        w_effort: per-input weight of Σ (u/h)ᵀ W (u/h) · h.
        w_smooth: per-coordinate weight of Σ ‖(q_{t+2} − 2q_{t+1} + q_t)/h²‖² · h.
        w_friction: weight of Σ ‖β‖² (picks one of the stiction splits).
        w_psi: weight of Σ ψ² (picks the smallest friction dual in flight).
        friction: μ override (None: the robot's).
        terrain: optional zero-argument callable returning a Terrain (None: the robot's).
        terrain_name: label stored in the metadata.
        forward_index: q index of the forward coordinate (for ``stride_m``).
        options: the :class:`TrajOptOptions`.
        description: one line.
        mirror: a :class:`Mirror` to solve the motion as half a cycle (T even; the
            guess is still the full cycle, waypoints index the first half's knots
            0 .. T/2 + 1); None: the whole cycle.
        checks: optional callable(reference, model) → dict of task-specific check
            fields added by :func:`check_motion`.
        spec: the robot's description (a ``RobotSpec``: model file, contacts, inputs,
            q_nominal, ...); the planner never looks robots up by name, the task that
            defines the motion hands the spec in.  None: give ``spec`` (and ``model``) to
            :class:`TrajectoryOptimizer` yourself.
    """

    name: str
    robot: str
    T: int
    h: float
    guess: Callable
    q_start: object = None
    q_goal: object = None
    stride: object = None
    waypoints: tuple[Waypoint, ...] = ()
    q_lower: object = None
    q_upper: object = None
    u_lower: object = None
    u_upper: object = None
    w_effort: object = 1.0
    w_smooth: object = 0.0
    w_friction: float = 1e-3
    w_psi: float = 1e-4
    friction: float | None = None
    terrain: Callable | None = None
    terrain_name: str = "default"
    forward_index: int = 0
    options: TrajOptOptions = TrajOptOptions()
    description: str = ""
    checks: Callable | None = None
    mirror: Mirror | None = None
    spec: object = None

    def __post_init__(self):
        if self.spec is not None and getattr(self.spec, "name", None) != self.robot:
            raise ValueError(f"spec: the spec of robot {getattr(self.spec, 'name', None)!r} "
                             f"does not match robot {self.robot!r}")


@dataclass
class TrajOptResult:
    """Outcome of :func:`optimize`.  ``success``: the result meets the acceptance
    tolerances (defect ≤ 1e-6, complementarity ≤ 1e-4, cone ≤ 1e-6, periodicity ≤ 1e-4),
    whatever the last solver status (stored in the metadata)."""

    reference: Reference
    success: bool
    status: list
    iterations: list
    wall_time_s: float
    residuals: dict


# ----------------------------------------------------------------------------- helpers
def model_hash(spec) -> str:
    """sha256 (first 16 hex digits) of the robot's model file."""
    return hashlib.sha256(spec.model_path.read_bytes()).hexdigest()[:16]


def total_mass(model) -> float:
    """Total mass of a PlantContactModel's plant (kg), or a model's own ``total_mass``."""
    if hasattr(model, "total_mass"):  # models that are not plants (the point-foot model)
        return float(model.total_mass)
    return float(model.plant.CalcTotalMass(model.context))


def position_limits(model) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) configuration bounds: the plant's joint limits, or a model's ``position_limits()``."""
    if hasattr(model, "position_limits"):
        return model.position_limits()
    return model.plant.GetPositionLowerLimits(), model.plant.GetPositionUpperLimits()


def make_model(motion: MotionSpec):
    """(spec, PlantContactModel) of a motion's robot (``motion.spec``), terrain and μ."""
    from cimpc_drake.contact.model import PlantContactModel

    spec = getattr(motion, "spec", None)
    if spec is None:
        raise ValueError(f"spec: motion {motion.name!r} has no robot spec (set MotionSpec.spec)")
    terrain = None if motion.terrain is None else motion.terrain()
    if hasattr(spec, "contact_model"):  # a planning model that is not a plant (go1_point_foot)
        return spec, spec.contact_model(terrain=terrain, friction=motion.friction)
    return spec, PlantContactModel.from_spec(spec, terrain=terrain, friction=motion.friction)


def _rest_pair(value, nq: int, name: str) -> np.ndarray:
    """A (2, nq) pair of configurations (ValueError naming ``name`` otherwise)."""
    a = np.asarray(value, dtype=float)
    if a.shape != (2, nq) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite (2, {nq}) array of configurations, got shape {a.shape}")
    return a


def _per(value, n: int, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have {n} entries, got shape {a.shape}")
    return a


def inverse_dynamics_guess(model, q: np.ndarray, h: float):
    """Impulses (u, γ, β) that best explain a configuration sequence in the dynamics.

    Per step, a bounded least-squares fit of the momentum residual in (u, γ, β)
    with γ, β ≥ 0 and γ = β = 0 where the contact gap φ(q⁺) exceeds 1 cm.
    """
    from scipy.optimize import lsq_linear

    T = q.shape[0] - 2
    nu, nc, d = model.nu, model.nc, model.friction_directions
    u = np.zeros((T, nu))
    gam = np.zeros((T, nc))
    beta = np.zeros((T, nc * d))
    for t in range(T):
        qm, qc, qp = q[t], q[t + 1], q[t + 2]
        terms = model.evaluate(qp, (qp - qc) / h)
        r0 = _momentum_residual(model, qm, qc, qp, np.zeros(nu), np.zeros(nc * (1 + d)), h, d)
        A = np.concatenate([terms.B, terms.Jn.T, terms.P.T], axis=1)
        lo = np.concatenate([np.full(nu, -np.inf), np.zeros(nc + nc * d)])
        hi = np.full(A.shape[1], np.inf)
        far = terms.phi > 0.01
        hi[nu:nu + nc][far] = 1e-12
        hi[nu + nc:].reshape(nc, d)[far] = 1e-12
        sol = lsq_linear(A, r0, bounds=(lo, hi), method="bvls")
        u[t], gam[t], beta[t] = sol.x[:nu], sol.x[nu:nu + nc], sol.x[nu + nc:]
    return u, gam, np.maximum(beta, 0.0)


# ----------------------------------------------------------------------------- the optimiser
class _StepConstraint:
    """Nonlinear rows of one step: [d_t; φ(q⁺) − s_φ; P(q⁺)(q⁺ − q)/h + Eψ − η] = 0.

    Variable order: q⁻, q, q⁺ (nq each), u (nu), γ (nc), β (nc·d), ψ (nc), s_φ (nc), η (nc·d).
    """

    def __init__(self, model, h: float, eps: float):
        self.model, self.h, self.eps = model, h, eps
        nq, nu, nc, d = model.nq, model.nu, model.nc, model.friction_directions
        self.sizes = (nq, nq, nq, nu, nc, nc * d, nc, nc, nc * d)
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)])
        self.nvar = int(self.offsets[-1])
        self.nrow = nq + nc + nc * d
        self.E = ContactLayout(nc, d).direction_map()

    def split(self, x):
        o = self.offsets
        return [x[o[i]:o[i + 1]] for i in range(len(self.sizes))]

    def _rows(self, qm, q, qp, u, gam, beta, psi, sphi, eta, terms=None):
        h, model = self.h, self.model
        t = model.evaluate(qp, (qp - q) / h) if terms is None else terms
        # eq. 5' / 11 exactly as dynamics._momentum_residual: both momenta with M(q⁺)
        # (the M⁺v⁺ − M v form differs by (M(q⁺) − M(q)) v: x/pitch rows of a moving hopper)
        dyn = t.M @ (qp - 2.0 * q + qm) / h + h * t.C - t.Jn.T @ gam - t.P.T @ beta - t.B @ u
        gap = t.phi - sphi
        tan = t.P @ (qp - q) / h + self.E @ psi - eta
        return np.concatenate([dyn, gap, tan]), t

    def value(self, x):
        return self._rows(*self.split(np.asarray(x, dtype=float)))[0]

    def value_and_jacobian(self, x):
        x = np.asarray(x, dtype=float)
        qm, q, qp, u, gam, beta, psi, sphi, eta = parts = self.split(x)
        val, t = self._rows(*parts)
        model, h, eps = self.model, self.h, self.eps
        nq, nc = model.nq, model.nc
        o = self.offsets
        J = np.zeros((self.nrow, self.nvar))
        rd, rg, rt = slice(0, nq), slice(nq, nq + nc), slice(nq + nc, self.nrow)
        # q⁻: exact
        J[rd, o[0]:o[1]] = t.M / h
        if hasattr(model, "step_jacobian"):  # a model with analytic derivatives (the point-foot model)
            Dqp, Dq, Tqp = model.step_jacobian(qp, q, u, gam, beta, h)
            J[rd, o[1]:o[2]] = Dq
            J[rt, o[1]:o[2]] = -t.P / h
            J[rd, o[2]:o[3]] = Dqp
            J[rg, o[2]:o[3]] = t.N
            J[rt, o[2]:o[3]] = Tqp
            return val, self._fixed_blocks(J, t)
        # q: −2 M(q⁺)/h exact, C(q⁺, (q⁺ − q)/h) by central differences; tangential row exact
        for i in range(nq):
            e = np.zeros(nq)
            e[i] = eps
            Cp = model.evaluate(qp, (qp - q - e) / h).C
            Cm = model.evaluate(qp, (qp - q + e) / h).C
            J[rd, o[1] + i] = h * (Cp - Cm) / (2 * eps)
        J[rd, o[1]:o[2]] -= 2.0 * t.M / h
        J[rt, o[1]:o[2]] = -t.P / h
        # q⁺: every term by central differences; the gap row exact (N)
        for i in range(nq):
            e = np.zeros(nq)
            e[i] = eps
            vp = self._rows(qm, q, qp + e, u, gam, beta, psi, sphi, eta)[0]
            vm = self._rows(qm, q, qp - e, u, gam, beta, psi, sphi, eta)[0]
            J[:, o[2] + i] = (vp - vm) / (2 * eps)
        J[rg, o[2]:o[3]] = t.N
        return val, self._fixed_blocks(J, t)

    def _fixed_blocks(self, J, t):
        """The exact blocks of the impulses and slacks."""
        o, nq, nc = self.offsets, self.model.nq, self.model.nc
        nd = nc * self.model.friction_directions
        rd, rg, rt = slice(0, nq), slice(nq, nq + nc), slice(nq + nc, self.nrow)
        J[rd, o[3]:o[4]] = -t.B
        J[rd, o[4]:o[5]] = -t.Jn.T
        J[rd, o[5]:o[6]] = -t.P.T
        J[rt, o[6]:o[7]] = self.E
        J[rg, o[7]:o[8]] = -np.eye(nc)
        J[rt, o[8]:o[9]] = -np.eye(nd)
        return J

    def __call__(self, x):
        if x.dtype == object:
            from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

            v = ExtractValue(x).ravel()
            val, J = self.value_and_jacobian(v)
            return InitializeAutoDiff(val, J @ ExtractGradient(x)).ravel()
        return self.value(x)


def _complementarity_pairs(nc: int, nd: int):
    """Pairs (y, z) as (name, name) of the per-step variable blocks."""
    return (("gamma", "sphi"), ("psi", "spsi"), ("beta", "eta"))


class TrajectoryOptimizer:
    """Builds and solves the contact-implicit program of one :class:`MotionSpec`.

    Args:
        motion: the motion.
        model: optional prebuilt ContactModel (default: from the motion's robot).
    """

    def __init__(self, motion: MotionSpec, model=None, spec=None):
        if model is None:
            spec, model = make_model(motion)
        elif spec is None:
            spec = motion.spec
            if spec is None:
                raise ValueError(f"spec: motion {motion.name!r} has no robot spec (set MotionSpec.spec)")
        self.motion, self.model, self.spec = motion, model, spec
        if not (isinstance(motion.T, int) and motion.T >= 2):
            raise ValueError(f"T must be an integer >= 2, got {motion.T!r}")
        if not (np.isfinite(motion.h) and motion.h > 0):
            raise ValueError(f"h must be a positive time step, got {motion.h!r}")
        self.nq, self.nu, self.nc, self.d = model.nq, model.nu, model.nc, model.friction_directions
        self.nd = self.nc * self.d
        self.full_motion = motion
        if motion.mirror is not None:  # solve the first half, periodic up to the permutation
            mr = motion.mirror
            mr.check(self.nq, self.nu, self.nc)
            if motion.T % 2 or motion.T < 4:
                raise ValueError(f"T must be even (>= 4) for a mirrored motion, got {motion.T}")
            if motion.stride is None:
                raise ValueError("stride is required for a mirrored motion")
            s = _per(motion.stride, self.nq, "stride")
            if not np.allclose(s[list(mr.q)], s):
                raise ValueError(f"stride must be invariant under the mirror's q permutation, got {s}")
            self.motion = replace(motion, T=motion.T // 2, stride=0.5 * s)

    # -------------------------------------------------------------- program
    def _build(self, stage: Stage, warm: dict | None = None):
        from pydrake.solvers import MathematicalProgram

        m, model = self.motion, self.model
        T, h, nq, nu, nc, nd = m.T, m.h, self.nq, self.nu, self.nc, self.nd
        prog = MathematicalProgram()
        V = {
            "q": prog.NewContinuousVariables(T + 2, nq, "q"),
            "u": prog.NewContinuousVariables(T, nu, "u"),
            "gamma": prog.NewContinuousVariables(T, nc, "gamma"),
            "beta": prog.NewContinuousVariables(T, nd, "beta"),
            "psi": prog.NewContinuousVariables(T, nc, "psi"),
            "sphi": prog.NewContinuousVariables(T, nc, "sphi"),
            "eta": prog.NewContinuousVariables(T, nd, "eta"),
            "spsi": prog.NewContinuousVariables(T, nc, "spsi"),
        }
        Q = V["q"]
        for k in ("gamma", "beta", "psi", "sphi", "eta", "spsi"):
            prog.AddBoundingBoxConstraint(0.0, np.inf, V[k].reshape(-1))
        # configuration bounds
        lo = position_limits(model)[0] if m.q_lower is None else _per(m.q_lower, nq, "q_lower")
        hi = position_limits(model)[1] if m.q_upper is None else _per(m.q_upper, nq, "q_upper")
        prog.AddBoundingBoxConstraint(np.tile(lo, T + 2), np.tile(hi, T + 2), Q.reshape(-1))
        if m.u_lower is not None or m.u_upper is not None:
            ul = np.full(nu, -np.inf) if m.u_lower is None else _per(m.u_lower, nu, "u_lower") * h
            uh = np.full(nu, np.inf) if m.u_upper is None else _per(m.u_upper, nu, "u_upper") * h
            prog.AddBoundingBoxConstraint(np.tile(ul, T), np.tile(uh, T), V["u"].reshape(-1))
        # start and periodicity
        if m.q_start is not None:
            qs = np.asarray(m.q_start, dtype=float).reshape(2, nq)
            prog.AddBoundingBoxConstraint(qs.reshape(-1), qs.reshape(-1), Q[:2].reshape(-1))
        if m.q_goal is not None:
            qg = _rest_pair(m.q_goal, nq, "q_goal")
            prog.AddBoundingBoxConstraint(qg.reshape(-1), qg.reshape(-1), Q[T:].reshape(-1))
        if m.stride is not None:
            s = _per(m.stride, nq, "stride")
            I = np.eye(nq)
            P = I if m.mirror is None else I[list(m.mirror.q)]  # (P q)_i = q[perm_i]
            for j in (0, 1):
                prog.AddLinearEqualityConstraint(np.hstack([I, -P]), s, np.concatenate([Q[T + j], Q[j]]))
        # dynamics, gaps, tangential rows
        self.step = step = _StepConstraint(model, h, m.options.fd_eps)
        zeros = np.zeros(step.nrow)
        mu = model.friction
        Ed = ContactLayout(nc, self.d).direction_map()
        for t in range(T):
            vars_t = np.concatenate([Q[t], Q[t + 1], Q[t + 2], V["u"][t], V["gamma"][t], V["beta"][t],
                                     V["psi"][t], V["sphi"][t], V["eta"][t]])
            c = prog.AddConstraint(step, zeros, zeros, vars_t)
            c.evaluator().set_description(f"step{t}")
            # s_ψ = μγ − Eᵀβ
            A = np.hstack([mu * np.eye(nc), -Ed.T, -np.eye(nc)])
            prog.AddLinearEqualityConstraint(A, np.zeros(nc), np.concatenate([V["gamma"][t], V["beta"][t],
                                                                              V["spsi"][t]]))
        # waypoints
        for w in m.waypoints:
            a, b = w.knots
            if b > T + 1:
                raise ValueError(f"waypoint knots {w.knots} beyond the last configuration {T + 1}")
            if w.kind == "q":
                if not 0 <= w.index < nq:
                    raise ValueError(f"waypoint coordinate {w.index} out of range")
                prog.AddBoundingBoxConstraint(w.lower, w.upper, Q[a:b + 1, w.index])
            elif w.kind == "normal":
                if not 0 <= w.index < nc:
                    raise ValueError(f"waypoint contact {w.index} out of range")
                if a < 2:
                    raise ValueError(f"normal-impulse waypoint knots must be >= 2 (knot k ends step k - 2), got {w.knots}")
                prog.AddBoundingBoxConstraint(w.lower, w.upper, V["gamma"][a - 2:b - 1, w.index])
            else:
                if not 0 <= w.index < nc:
                    raise ValueError(f"waypoint contact {w.index} out of range")
                for k in range(a, b + 1):
                    if k >= 2:  # knot k is the q⁺ of step k − 2: its gap slack is s_φ
                        prog.AddBoundingBoxConstraint(w.lower, w.upper, V["sphi"][k - 2, w.index])
                    else:
                        prog.AddConstraint(_GapConstraint(model, w.index), [w.lower], [w.upper], Q[k])
        # costs, one small term per step: the solvers evaluate every cost on AutoDiffXd over its
        # own variables, so one dense quadratic over all knots costs O(n³) per evaluation
        W = _per(m.w_effort, nu, "w_effort") / h
        ws = _per(m.w_smooth, nq, "w_smooth")
        D = np.hstack([np.eye(nq), -2.0 * np.eye(nq), np.eye(nq)])
        Qs = 2 * D.T @ np.diag(ws / h**3) @ D
        for t in range(T):
            prog.AddQuadraticCost(2 * np.diag(W), np.zeros(nu), V["u"][t], is_convex=True)
            if np.any(ws > 0):
                prog.AddQuadraticCost(Qs, np.zeros(3 * nq), np.concatenate([Q[t], Q[t + 1], Q[t + 2]]),
                                      is_convex=True)
            if m.w_friction > 0:
                prog.AddQuadraticCost(2 * m.w_friction * np.eye(nd), np.zeros(nd), V["beta"][t], is_convex=True)
            if m.w_psi > 0:
                prog.AddQuadraticCost(2 * m.w_psi * np.eye(nc), np.zeros(nc), V["psi"][t], is_convex=True)
        # contact mode fixed from the warm start: the smaller factor of each pair is 0
        if stage.fix_mode:
            if warm is None:
                raise ValueError("a fix_mode stage needs a warm start")
            for yk, zk in _complementarity_pairs(nc, nd):
                y, z = np.asarray(warm[yk]), np.asarray(warm[zk])
                zero_y = y < stage.mode_ratio * z  # clearly the smaller factor; degenerate pairs
                zero_z = z < stage.mode_ratio * y  # (both ~0) stay free under the penalty
                if zero_y.any():
                    prog.AddBoundingBoxConstraint(0.0, 0.0, V[yk][zero_y])
                if zero_z.any():
                    prog.AddBoundingBoxConstraint(0.0, 0.0, V[zk][zero_z])
        # complementarity: exact ℓ1 penalty ρ yᵀz per step (bilinear) and optional relaxation y∘z ≤ ε
        for t in range(T):
            for yk, zk in _complementarity_pairs(nc, nd):
                y, z = V[yk][t], V[zk][t]
                n = y.shape[0]
                if stage.penalty > 0:
                    Hm = np.zeros((2 * n, 2 * n))
                    Hm[:n, n:] = Hm[n:, :n] = stage.penalty * np.eye(n)
                    prog.AddQuadraticCost(Hm, np.zeros(2 * n), np.concatenate([y, z]), is_convex=False)
                if stage.relaxation is not None:
                    prog.AddConstraint(_Bilinear(n), np.full(n, -np.inf), np.full(n, stage.relaxation),
                                       np.concatenate([y, z]))
        return prog, V

    # -------------------------------------------------------------- guess
    def initial_guess(self, q=None, u=None, gamma=None, beta=None) -> dict:
        """Values of every variable block from a configuration guess (default: the motion's)."""
        m, model = self.motion, self.model
        T, h = m.T, m.h
        if q is None:
            full = self.full_motion
            q = np.asarray(full.guess(self.spec, model, full), dtype=float)
            if m.mirror is not None and q.shape == (full.T + 2, self.nq):
                q = q[:T + 2]  # a mirrored motion solves the first half of the full-cycle guess
        if q.shape != (T + 2, self.nq):
            raise ValueError(f"guess must have shape {(T + 2, self.nq)}, got {q.shape}")
        if u is None or gamma is None or beta is None:
            u, gamma, beta = inverse_dynamics_guess(model, q, h)
        return self._complete(q, u, gamma, beta)

    def _complete(self, q, u, gamma, beta) -> dict:
        """Slacks and ψ consistent with (q, u, γ, β)."""
        model, h = self.model, self.motion.h
        T, nc, d = self.motion.T, self.nc, self.d
        sphi = np.empty((T, nc))
        psi = np.empty((T, nc))
        eta = np.empty((T, nc * d))
        for t in range(T):
            terms = model.evaluate(q[t + 2])
            sphi[t] = np.maximum(terms.phi, 0.0)
            vt = (terms.P @ (q[t + 2] - q[t + 1]) / h).reshape(nc, d)
            psi[t] = np.maximum(-vt.min(axis=1), 0.0)
            eta[t] = (vt + psi[t][:, None]).reshape(-1)
        Ed = ContactLayout(nc, d).direction_map()
        spsi = np.maximum(model.friction * gamma - beta @ Ed, 0.0)
        return {"q": q, "u": u, "gamma": gamma, "beta": beta, "psi": psi, "sphi": sphi, "eta": eta, "spsi": spsi}

    # -------------------------------------------------------------- solve
    def solve(self, guess: dict | None = None, *, stages: Sequence[Stage] | None = None) -> TrajOptResult:
        """Run the stage schedule from ``guess`` (default: :meth:`initial_guess`)."""
        from pydrake.solvers import IpoptSolver, SnoptSolver, SolverOptions

        m = self.motion
        opts = m.options
        stages = tuple(opts.stages if stages is None else stages)
        x = self.initial_guess() if guess is None else dict(guess)
        for st in stages:
            if (st.solver or opts.solver) not in ("ipopt", "snopt"):
                raise ValueError(f"solver must be 'ipopt' or 'snopt', got {st.solver or opts.solver!r}")
        statuses, iterations = [], []
        t0 = time.perf_counter()
        solver_success = not stages  # an empty schedule: the guess is the reference (a constant motion)
        for k, stage in enumerate(stages):
            name = stage.solver or opts.solver
            solver = IpoptSolver() if name == "ipopt" else SnoptSolver()
            prev = stages[k - 1].solver or opts.solver if k > 0 else None
            prog, V = self._build(stage, warm=x)
            x0 = np.zeros(prog.num_vars())
            for key, var in V.items():
                prog.SetDecisionVariableValueInVector(var, np.asarray(x[key], float), x0)
            so = SolverOptions()
            sid = solver.solver_id()
            if name == "ipopt":
                so.SetOption(sid, "max_iter", int(stage.max_iterations))
                so.SetOption(sid, "tol", float(opts.tol))
                so.SetOption(sid, "constr_viol_tol", float(opts.constraint_tol))
                so.SetOption(sid, "acceptable_iter", 0)  # no early 'acceptable' exits
                so.SetOption(sid, "print_level", int(opts.print_level))
                so.SetOption(sid, "mu_strategy", "adaptive")
                if prev == "ipopt":  # warm start: a small initial barrier keeps the iterate near the previous solution
                    so.SetOption(sid, "warm_start_init_point", "yes")
                    so.SetOption(sid, "mu_init", 1e-6)
                    so.SetOption(sid, "bound_push", 1e-9)
                    so.SetOption(sid, "bound_frac", 1e-9)
            else:
                so.SetOption(sid, "Major iterations limit", int(stage.max_iterations))
                so.SetOption(sid, "Iterations limit", int(stage.max_iterations) * 100)
                so.SetOption(sid, "Major optimality tolerance", float(opts.tol))
                so.SetOption(sid, "Major feasibility tolerance", float(opts.constraint_tol))
            log = tempfile.NamedTemporaryFile(prefix="cimpc_trajopt_", suffix=".log", delete=False)
            log.close()
            if name == "ipopt":
                so.SetOption(sid, "output_file", log.name)
                so.SetOption(sid, "file_print_level", 3)
            else:
                so.SetOption(sid, "Print file", log.name)
            count = [0]
            bar = None
            if opts.progress:
                from tqdm import tqdm

                bar = tqdm(desc=f"{m.name} stage {k + 1}/{len(stages)} (ρ={stage.penalty:g})",
                           unit=" evals", leave=False, mininterval=1.0)

            def cb(_z, count=count, bar=bar):
                count[0] += 1
                if bar is not None:
                    bar.update(1)

            prog.AddVisualizationCallback(cb, prog.decision_variables())
            res = solver.Solve(prog, x0, so)
            if bar is not None:
                bar.close()
            det = res.get_solver_details()
            if name == "ipopt":
                iterations.append(_iterations_from_log(log.name, name))
                statuses.append(f"ipopt: {det.ConvertStatusToString()}")
            else:  # SNOPT's print file stays empty under Drake: count function evaluations
                iterations.append(count[0])
                statuses.append(f"snopt: info {int(det.info)}")
            os.unlink(log.name)
            solver_success = bool(res.is_success())
            x = {key: np.asarray(res.GetSolution(var), float).reshape(np.shape(var)) for key, var in V.items()}
        wall = time.perf_counter() - t0
        ref = self.to_reference(x, success=solver_success, status=statuses, iterations=iterations, wall_time=wall)
        resid = check_reference(ref, self.model, name=m.name)
        ok = (resid["dynamics_defect"] <= 1e-6 and resid["complementarity"] <= 1e-4
              and resid["friction_cone"] <= 1e-6 and resid["periodicity"] <= 1e-4)
        # the last solver status may be a non-success (SNOPT 41: no further improvement
        # possible at tolerance 1e-9) for a result that meets every acceptance tolerance
        ref = replace(ref, metadata={**ref.metadata, "acceptance_met": bool(ok),
                                     "residuals": {k: v for k, v in resid.items() if k != "name"}})
        return TrajOptResult(ref, ok, statuses, iterations, wall, resid)

    def to_reference(self, x: dict, *, success: bool, status, iterations, wall_time: float) -> Reference:
        """The Reference of solution ``x`` (the full cycle of a mirrored half), with its metadata."""
        m = self.full_motion
        if m.mirror is not None:  # the full cycle from the solved half
            x = m.mirror.full_cycle(x, _per(self.motion.stride, self.nq, "stride"), self.d)
        stride = None if m.stride is None else _per(m.stride, self.nq, "stride")
        meta = {
            "kind": "trajopt" if m.options.stages else "constant",
            "motion": m.name,
            "description": m.description,
            "robot": m.robot,
            "terrain": m.terrain_name,
            "mu": self.model.friction,
            "model_file": self.spec.model_file,
            "model_hash": model_hash(self.spec),
            "options": m.options.to_dict(),
            "solver_status": status,
            "solver_iterations": iterations,  # IPOPT: iterations; SNOPT: function evaluations
            "solver_success": success,
            "wall_time_s": round(wall_time, 3),
            "forward_index": m.forward_index,
            "psi": np.asarray(x["psi"]).tolist(),
        }
        if m.mirror is not None:
            meta["mirror"] = asdict(m.mirror)
        return Reference(m.robot, m.h, x["q"], x["u"], x["gamma"], x["beta"], stride=stride, metadata=meta)


def _iterations_from_log(path: str, solver: str) -> int:
    """Iteration count from the solver's log file (-1 when not found)."""
    try:
        text = open(path, errors="replace").read()
    except OSError:
        return -1
    if solver == "ipopt":
        mt = re.findall(r"Number of Iterations\.*:\s*(\d+)", text)
    else:
        mt = re.findall(r"No\. of major iterations\s+(\d+)", text) or \
            re.findall(r"Major iterations\s+(\d+)", text)
    return int(mt[-1]) if mt else -1


class _GapConstraint:
    """φ_i(q) as a constraint (for waypoints on the two initial configurations)."""

    def __init__(self, model, i):
        self.model, self.i = model, i

    def __call__(self, x):
        if x.dtype == object:
            from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

            v = ExtractValue(x).ravel()
            t = self.model.evaluate(v)
            return InitializeAutoDiff(t.phi[[self.i]], t.N[[self.i]] @ ExtractGradient(x)).ravel()
        return self.model.evaluate(np.asarray(x, float)).phi[[self.i]]


class _Bilinear:
    """y ∘ z for x = (y, z)."""

    def __init__(self, n):
        self.n = n

    def __call__(self, x):
        n = self.n
        if x.dtype == object:
            from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

            v = ExtractValue(x).ravel()
            J = np.hstack([np.diag(v[n:]), np.diag(v[:n])])
            return InitializeAutoDiff(v[:n] * v[n:], J @ ExtractGradient(x)).ravel()
        return x[:n] * x[n:]


def optimize(motion: MotionSpec, *, guess: dict | None = None, stages=None, model=None,
             progress: bool | None = None) -> TrajOptResult:
    """Solve ``motion`` (see :class:`TrajectoryOptimizer`).  A motion that solves itself
    (one with an ``optimize`` method, e.g. a
    :class:`~cimpc_drake.planning.segmented.SegmentedMotion`, solved segment by segment and
    stitched) is handed to that method."""
    own = getattr(motion, "optimize", None)
    if callable(own):
        if guess is not None or stages is not None:
            raise ValueError("guess and stages are per segment for a SegmentedMotion; set them in its segments")
        return own(model=model, progress=progress)
    if progress is not None:
        motion = replace(motion, options=replace(motion.options, progress=progress))
    return TrajectoryOptimizer(motion, model=model).solve(guess, stages=stages)


# ----------------------------------------------------------------------------- checks
def _psi_of(ref: Reference, model) -> np.ndarray:
    psi = ref.metadata.get("psi")
    if psi is not None:
        psi = np.asarray(psi, dtype=float)
        if psi.shape == (ref.T, model.nc) and np.all(np.isfinite(psi)):
            return psi
    # the smallest ψ that makes η ≥ 0
    out = np.empty((ref.T, model.nc))
    d = model.friction_directions
    for t in range(ref.T):
        P = model.evaluate(ref.q[t + 2]).P
        vt = (P @ (ref.q[t + 2] - ref.q[t + 1]) / ref.h).reshape(model.nc, d)
        out[t] = np.maximum(-vt.min(axis=1), 0.0)
    return out


def check_reference(ref: Reference, model, *, name: str | None = None) -> dict:
    """Residuals of a reference in the project's discrete dynamics (the issue's JSON).

    ``dynamics_defect``: max over steps of ‖d_t‖∞ / (m g h) (eq. 11 residual,
    impulses); ``complementarity``: max over steps of the products γ∘φ(q⁺),
    β∘η, ψ∘s_ψ; ``friction_cone``: largest violation of γ, β ≥ 0,
    μγ − Eᵀβ ≥ 0, η ≥ 0 and φ(q⁺) ≥ 0 (the feasibility of the complementarity
    system); ``periodicity``: max |q_{T+j} − q_j − stride| over j = 0, 1 and
    every coordinate (0 for a non-periodic reference: not applicable);
    ``stride_m``: the forward stride; ``period_s``: T h.
    """
    nq, nc, d = model.nq, model.nc, model.friction_directions
    if ref.q.shape[1] != nq or ref.u.shape[1] != model.nu or ref.gamma.shape[1] != nc \
            or ref.beta.shape[1] != nc * d:
        raise ValueError(f"reference shapes {ref.q.shape}, {ref.u.shape}, {ref.gamma.shape}, {ref.beta.shape} "
                         f"do not fit the model (nq={nq}, nu={model.nu}, nc={nc}, d={d})")
    h, T = ref.h, ref.T
    scale = total_mass(model) * GRAVITY * h
    Ed = ContactLayout(nc, d).direction_map()
    psi = _psi_of(ref, model)
    mu = model.friction
    defect = comp = cone = 0.0
    worst = 0
    for t in range(T):
        qm, q, qp = ref.q[t], ref.q[t + 1], ref.q[t + 2]
        lam = np.concatenate([ref.gamma[t], ref.beta[t]])
        r = _momentum_residual(model, qm, q, qp, ref.u[t], lam, h, d)
        dt = float(np.abs(r).max()) / scale
        if dt > defect:
            defect, worst = dt, t
        terms = model.evaluate(qp)
        phi = terms.phi
        eta = terms.P @ (qp - q) / h + Ed @ psi[t]
        spsi = mu * ref.gamma[t] - Ed.T @ ref.beta[t]
        prods = np.concatenate([ref.gamma[t] * np.maximum(phi, 0), ref.beta[t] * np.maximum(eta, 0),
                                psi[t] * np.maximum(spsi, 0)])
        comp = max(comp, float(np.abs(prods).max()))
        viol = np.concatenate([-ref.gamma[t], -ref.beta[t], -psi[t], -spsi, -eta, -phi])
        cone = max(cone, float(max(viol.max(), 0.0)))
    fwd = int(ref.metadata.get("forward_index", 0))
    if ref.periodic:
        per = max(float(np.abs(ref.q[T + j] - ref.q[j] - ref.stride).max()) for j in (0, 1))
        stride_m = float(ref.stride[fwd])
    else:
        per, stride_m = 0.0, float(ref.q[-1, fwd] - ref.q[0, fwd])
    return {
        "name": name if name is not None else ref.metadata.get("motion", ref.robot),
        "dynamics_defect": defect,
        "dynamics_defect_step": worst,
        "complementarity": comp,
        "friction_cone": cone,
        "periodicity": per,
        "stride_m": stride_m,
        "period_s": T * h,
        "peak_normal_impulse": float(ref.gamma.max()),
        "stance_fraction": [float(np.mean(ref.gamma[:, c] > 1e-4)) for c in range(nc)],
    }


def replay(ref: Reference, model, *, cycles: int = 1, steps: int | None = None, follow_tol: float = 0.01) -> dict:
    """Open-loop replay of the reference's inputs in :func:`nonlinear_step` from (q_0, q_1).

    Replays ``steps`` steps (default: ``cycles`` periods).  Returns
    ``{"position_error_m": max |q_sim − q_ref| over all coordinates, "final_error_m":
    at the end of the replay, "steps", "failed_steps", "follow_steps": steps before the
    error first exceeds ``follow_tol``}``.
    """
    T, h = ref.T, ref.h
    n = cycles * T if steps is None else int(steps)
    if n < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    qs = [ref.q[0].copy(), ref.q[1].copy()]
    err = 0.0
    failed = 0
    follow = None
    warm = None
    for k in range(n):
        r = nonlinear_step(model, qs[-2], qs[-1], ref.u_at(k) / h, h, warm=warm)
        failed += int(not r.converged)
        warm = r
        qs.append(r.q_next)
        e = float(np.abs(r.q_next - ref.q_at(k + 2)).max())
        if follow is None and e > follow_tol:
            follow = k
        err = max(err, e)
    final = float(np.abs(qs[-1] - ref.q_at(n + 1)).max())
    return {"position_error_m": err, "final_error_m": final, "steps": n, "failed_steps": failed,
            "follow_steps": n if follow is None else follow}


def check_motion(motion, ref: Reference, model, *, name: str | None = None) -> dict:
    """:func:`check_reference` plus the motion's own task checks (``motion.checks``)."""
    out = check_reference(ref, model, name=name if name is not None else motion.name)
    if getattr(motion, "checks", None) is not None:
        out.update(motion.checks(ref, model))
    return out
