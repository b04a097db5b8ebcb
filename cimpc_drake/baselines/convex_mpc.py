"""Convex MPC of a single rigid body with a fixed contact schedule (Di Carlo, Wensing, Katz, Bledt,
Kim, "Dynamic locomotion in the MIT Cheetah 3 through convex model-predictive control", IROS 2018).

The body s = (θ, p, ω, v) ∈ R¹² (Euler angles θ = (yaw, pitch, roll) as the point-foot model,
CoM position, angular rate ω = θ̇ — the point-foot model's own convention, eq. of
:mod:`cimpc_drake.contact.point_foot` — and CoM velocity) obeys, with the orientation R frozen at
the measured one and the lever arms r_i = p_i − p_b taken from the planned foot positions:

    θ̇ = ω,  ṗ = v,  ω̇ = I_b⁻¹ Rᵀ Σ r_i × f_i,  v̇ = Σ f_i / m_b − g e_z (+ the swing feet's weight),

discretised by forward Euler at ``dt`` over ``horizon`` steps. The contact schedule is fixed: foot
i can push at step k only if the reference has it in contact at t + k dt (γ > 0). The QP in the
forces U (12 per step; the states condensed out, S = Φ s₀ + Γ U + c):

    min ½ Σ ‖s_k − s̄_k‖²_Q + ‖f_k − f̄_k‖²_R   s.t.  |f_x|, |f_y| ≤ μ f_z,  f_min ≤ f_z ≤ f_max  (stance),
                                                  f = 0 (swing),

(solved in its sparse form: states and forces as variables, the dynamics as equalities;
:func:`condensed_dynamics` is the condensed S = Φ s₀ + Γ U + c, for checks) is solved once per
period by OSQP (or Clarabel) through Drake's MathematicalProgram; the first
step's forces drive the stance legs. Swing feet track the reference's swing profile, shifted by
the body's horizontal error and a Raibert term ½ T_stance (v − v̄), by a PD on the point feet.

Plant: the Go1 point-foot model (:mod:`cimpc_drake.robots.go1_point_foot`) whose inputs are the
legs' forces on the body at the feet (the foot receives −f_i), so the QP's forces drive it directly
(:class:`ConvexMpcController`). The rotation above is the point-foot model's own convention; for
the full Go1 (``angular_model="rigid_body"``) ω̇ is replaced by the Euler-angle acceleration of a
rigid body, θ̈ = E(θ)⁻¹ R I_b⁻¹ Rᵀ Σ r_i × f_i (ω_W = E(θ) θ̇), and the QP
(:class:`ConvexMpcQp`) plans for the low-level force controller through
:class:`~cimpc_drake.baselines.convex_mpc_plan.ConvexMpcPlanner`. A finite (non-periodic)
reference holds its last knot's schedule after its end.
"""


import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, SolverOptions
from pydrake.systems.framework import LeafSystem

from cimpc_drake.constants import GRAVITY
from cimpc_drake.contact.point_foot import euler_rotation

__all__ = ["ConvexMpcConfig", "ConvexMpcController", "ConvexMpcQp", "QpSolution", "AddConvexMpcController", "contact_schedule",
           "condensed_dynamics", "sparse_dynamics", "friction_rows", "free_response"]


@dataclass
class ConvexMpcConfig:
    """Settings (loadable from YAML with pydrake's ``yaml_load_typed``).

    Attributes:
        period: QP update period (s; 1/30 to 1/100 s); servo_period: the swing feet's PD and the
        output's period (s; ``period`` a multiple of it); dt, horizon: prediction step (s) and steps.
        q_weights: Q on (yaw, pitch, roll, x, y, z, ω (3), v (3)); r_weight: R on each force (1/N²).
        friction: μ of the friction pyramid (a margin below the ground's); fz_min, fz_max: normal
        force bounds of a stance foot (N).
        kp_swing, kd_swing: the swing feet's PD (1/s², 1/s, times the foot mass).
        raibert_gain: the foot placement term's factor on ½ T_stance (v − v̄).
        solver: "osqp" or "clarabel"; contact_threshold: reference impulse (N s) meaning contact.
        angular_model: the body's rotation in the prediction: ``"point_foot"``, the point-foot
        model's own θ̈ = I_b⁻¹ Rᵀ Σ r_i × f_i (its plant); ``"rigid_body"``, a rigid body's,
        θ̈ = E(θ)⁻¹ R I_b⁻¹ Rᵀ Σ r_i × f_i with ω_W = E(θ) θ̇ (Di Carlo's world-frame inertia and
        Euler-rate map, both frozen at the measured attitude; the full Go1).
        follow_drift: the reference's body and foot targets move with the body's horizontal
        drift (Di Carlo's in-place trot: a push moves the robot, it trots on where it is); False:
        the absolute reference (the body is brought back, as CI-MPC tracks it).
    """

    period: float = 0.025
    servo_period: float = 0.005
    dt: float = 0.025
    horizon: int = 16
    q_weights: list[float] = field(default_factory=lambda: [20.0, 50.0, 50.0, 20.0, 20.0, 200.0,
                                                            0.5, 0.5, 0.5, 2.0, 2.0, 2.0])
    r_weight: float = 1e-4
    friction: float = 0.45
    fz_min: float = 2.0
    fz_max: float = 150.0
    kp_swing: float = 900.0
    kd_swing: float = 60.0
    raibert_gain: float = 1.0
    solver: str = "clarabel"
    contact_threshold: float = 1e-4
    angular_model: str = "point_foot"
    follow_drift: bool = True

    def __post_init__(self):
        for name in ("period", "servo_period", "dt", "r_weight", "friction", "fz_max", "kp_swing", "kd_swing", "contact_threshold"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        if not 1.0 / 100.0 - 1e-12 <= self.period <= 1.0 / 30.0 + 1e-12:
            raise ValueError(f"period must be between 1/100 and 1/30 s (30-100 Hz), got {self.period!r}")
        ratio = self.period / self.servo_period
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"period must be a multiple of servo_period, got {self.period!r} / {self.servo_period!r}")
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {self.horizon!r}")
        if len(self.q_weights) != 12 or any(not np.isfinite(w) or w < 0 for w in self.q_weights):
            raise ValueError(f"q_weights must be 12 non-negative numbers, got {self.q_weights!r}")
        if not 0 <= self.fz_min < self.fz_max:
            raise ValueError(f"fz_min must be in [0, fz_max), got {self.fz_min!r}")
        if self.solver not in ("osqp", "clarabel"):
            raise ValueError(f"solver must be 'osqp' or 'clarabel', got {self.solver!r}")
        if not isinstance(self.follow_drift, bool):
            raise TypeError(f"follow_drift must be a bool, got {type(self.follow_drift).__name__}")
        if self.angular_model not in ("point_foot", "rigid_body"):
            raise ValueError(f"angular_model must be 'point_foot' or 'rigid_body', got {self.angular_model!r}")


def contact_schedule(reference, threshold: float = 1e-4) -> np.ndarray:
    """(T, 4) booleans: foot i in contact during reference knot k (γ_k > ``threshold``)."""
    return np.asarray(reference.gamma, float)[:, :4] > threshold


def euler_rate_matrix(theta) -> np.ndarray:
    """E(θ), ω_W = E(θ) θ̇ for θ = (yaw, pitch, roll), R = R_z R_y R_x: columns e_z, R_z e_y, R_z R_y e_x."""
    ca, sa, cb, sb = np.cos(theta[0]), np.sin(theta[0]), np.cos(theta[1]), np.sin(theta[1])
    return np.array([[0.0, -sa, ca * cb], [0.0, ca, sa * cb], [1.0, 0.0, -sb]])


def _skew(r):
    """[r]× for r (..., 3)."""
    z = np.zeros(r.shape[:-1])
    return np.stack([np.stack([z, -r[..., 2], r[..., 1]], -1), np.stack([r[..., 2], z, -r[..., 0]], -1),
                     np.stack([-r[..., 1], r[..., 0], z], -1)], -2)


def condensed_dynamics(B, c, dt: float):
    """Γ (12N x 12N) and the free response's affine part (12N) of s_{k+1} = A s_k + B_k u_k + c_k,
    A = I + dt N (N: θ ← ω, p ← v; N² = 0 so A^m = I + m dt N), for B (N, 12, 12), c (N, 12);
    Φ s₀ is :func:`free_response`. Vectorised (no loop over the horizon)."""
    n = B.shape[0]
    Nm = np.zeros((12, 12))
    Nm[0:3, 6:9] = Nm[3:6, 9:12] = np.eye(3)
    k = np.arange(1, n + 1)[:, None]
    j = np.arange(n)[None, :]
    m = (k - 1 - j).astype(float)  # powers of A between input j and state k
    mask = (m >= 0)[:, :, None, None]
    NB = Nm @ B  # (N, 12, 12)
    G = np.where(mask, B[None] + (m * dt)[:, :, None, None] * NB[None], 0.0)  # (k, j, 12, 12)
    Gam = G.transpose(0, 2, 1, 3).reshape(12 * n, 12 * n)
    Nc = c @ Nm.T  # (N, 12)
    cc = np.where(mask[..., 0], c[None] + (m * dt)[:, :, None] * Nc[None], 0.0).sum(axis=1)  # (k, 12)
    return Gam, cc.reshape(-1)


def sparse_dynamics(B, c, s0, dt: float):
    """The horizon's dynamics as sparse equalities on z = (s_1..s_N, u_0..u_{N-1}):
    s_{k+1} − A s_k − B_k u_k = c_k (s_0 given), A = I + dt N; returns (A_eq (12N x 24N), b_eq)."""
    n = B.shape[0]
    A = np.eye(12)
    A[0:3, 6:9] = A[3:6, 9:12] = dt * np.eye(3)
    states = sp.eye(12 * n, format="csc") - sp.kron(sp.eye(n, k=-1), A, format="csc")
    inputs = sp.bsr_matrix((-B, np.arange(n), np.arange(n + 1)), shape=(12 * n, 12 * n)).tocsc()
    b = c.copy()
    b[0] += A @ s0
    return sp.hstack([states, inputs], format="csc"), b.reshape(-1)


def friction_rows(stance, mu: float):
    """Rows ±f_x − μ f_z ≤ 0, ±f_y − μ f_z ≤ 0 of the stance feet (stance (N, 4)), sparse on u (12N)."""
    blk = np.array([[1, 0, -mu], [-1, 0, -mu], [0, 1, -mu], [0, -1, -mu]], float)
    rows = sp.kron(sp.eye(stance.size), blk, format="csr")
    keep = np.repeat(np.asarray(stance, bool).reshape(-1), 4)
    return rows[keep].tocsc()


def free_response(s0, n: int, dt: float):
    """Φ s₀ stacked: A^k s₀ for k = 1..n (12n)."""
    k = np.arange(1, n + 1)[:, None]
    out = np.tile(s0, (n, 1))
    out[:, 0:3] += k * dt * s0[6:9]
    out[:, 3:6] += k * dt * s0[9:12]
    return out.reshape(-1)


class QpSolution:
    """One convex-MPC solve (:meth:`ConvexMpcQp.solve`): ``ok``; ``forces`` (N, 12) the leg forces
    of each step (on the body, world); ``states`` (N, 12) s_1..s_N (θ, p, ω, v); ``feet`` (N + 1,
    4, 3) the planned foot positions at t + k dt (the lever arms of steps 0..N−1); ``stance``
    (N + 1, 4) the schedule at those times; ``shift`` (2) the foot targets' shift; ``diag`` (12)."""

    __slots__ = ("ok", "forces", "states", "feet", "stance", "shift", "diag")

    def __init__(self, ok, forces, states, feet, stance, shift, diag):
        self.ok, self.forces, self.states, self.feet = ok, forces, states, feet
        self.stance, self.shift, self.diag = stance, shift, diag


class ConvexMpcQp:
    """The convex MPC's QP on a reference's contact schedule (module docstring), shared by
    :class:`ConvexMpcController` (point-foot plant) and
    :class:`~cimpc_drake.baselines.convex_mpc_plan.ConvexMpcPlanner` (full Go1 through the
    force controller). Not a system: the solver workspace is rewritten by every solve."""

    def __init__(self, reference, params, config: ConvexMpcConfig):
        cfg = config
        if reference.q.shape[1] != 18 or reference.u.shape[1] != 12:
            raise ValueError(f"reference must be a point-foot reference (q 18, u 12), got q {reference.q.shape}")
        self.config = cfg
        self.reference = reference
        self.m_b, self.m_f = float(params.body_mass), float(params.foot_mass)
        self.I_b = np.asarray(params.body_inertia, float)
        self.I_inv = np.linalg.inv(self.I_b)
        self.schedule = contact_schedule(reference, cfg.contact_threshold)
        self.stance_time = float(np.mean(self.schedule) * reference.T * reference.h)
        self._solver = OsqpSolver() if cfg.solver == "osqp" else ClarabelSolver()
        self._options = SolverOptions()
        if cfg.solver == "osqp":
            for k, v in (("eps_abs", 1e-4), ("eps_rel", 1e-4), ("max_iter", 4000)):
                self._options.SetOption(OsqpSolver.id(), k, v)
        self._qp = self._program()

    def _program(self) -> dict:
        """The QP's structure, built once (a solver workspace, not state: every solve first writes
        all its changing data — the linear cost, the dynamics and the force bounds). The friction
        pyramid covers every foot at every step (a swing foot's force is bounded to 0, which it
        satisfies), so it never changes."""
        cfg, n = self.config, self.config.horizon
        prog = MathematicalProgram()
        S = prog.NewContinuousVariables(12 * n, "s")
        U = prog.NewContinuousVariables(12 * n, "f")
        z = np.concatenate([S, U])
        w = np.concatenate([np.tile(np.asarray(cfg.q_weights, float), n), np.full(12 * n, cfg.r_weight)])
        prog.AddQuadraticCost(np.diag(w), np.zeros(24 * n), z, is_convex=True)
        linear = prog.AddLinearCost(np.zeros(24 * n), 0.0, z)
        B0 = np.zeros((n, 12, 12))
        Aeq, beq = sparse_dynamics(B0, np.zeros((n, 12)), np.zeros(12), cfg.dt)
        dynamics = prog.AddLinearEqualityConstraint(Aeq, beq, z)
        G = friction_rows(np.ones((n, 4), bool), cfg.friction)
        prog.AddLinearConstraint(G, np.full(G.shape[0], -np.inf), np.zeros(G.shape[0]), U)
        bounds = prog.AddBoundingBoxConstraint(np.zeros(12 * n), np.zeros(12 * n), U)
        return {"prog": prog, "S": S, "U": U, "linear": linear, "dynamics": dynamics, "bounds": bounds}

    # ------------------------------------------------------------------ reference
    def ref_at(self, t):
        """Reference q (…, 18), velocity (…, 18) and force (…, 12) at times t (linear in the knots;
        knot k of the reference is q[k + 1] at t = k h, as the CI-MPC scenarios start)."""
        ref, h = self.reference, self.reference.h
        s = np.asarray(t, float) / h
        k = np.floor(s).astype(np.int64)
        a = (s - k)[..., None]
        q0, q1, q2 = ref.q_at(k + 1), ref.q_at(k + 2), ref.q_at(k + 3)
        q = (1 - a) * q0 + a * q1
        v = (1 - a) * (q1 - q0) / h + a * (q2 - q1) / h
        f = ref.u_at(k) / h  # impulses per knot -> forces (a non-periodic reference holds its last)
        return q, v, f

    def stance_at(self, t):
        """(…, 4) booleans: the schedule's stance feet at times t."""
        ref = self.reference
        k = np.floor(np.asarray(t, float) / ref.h + 1e-9).astype(np.int64)
        k = k % ref.T if ref.periodic else np.minimum(k, ref.T - 1)  # a finite reference: its last knot held
        return self.schedule[k]

    def shift(self, v, v_ref0, offset):
        """Horizontal shift of the reference's foot targets: the body's drift plus Raibert's
        ½ T_stance (v − v̄) (x, y)."""
        return offset[:2] + self.config.raibert_gain * 0.5 * self.stance_time * (v[:2] - v_ref0[:2])

    # ------------------------------------------------------------------ solve
    def solve(self, q, v, t, f_prev) -> QpSolution:
        """The QP from the point-foot state (q, v) at time t; on failure ``ok`` is False and the
        forces are ``f_prev`` (12) held over the horizon."""
        w0 = time.perf_counter()
        cfg = self.config
        diag = np.zeros(12)
        n, dt = cfg.horizon, cfg.dt
        times = t + dt * np.arange(n + 1)
        q_ref, v_ref, f_ref = self.ref_at(times)
        stance = self.stance_at(times)  # (n + 1, 4)
        offset = np.zeros(3)
        if cfg.follow_drift:
            offset[:2] = q[:2] - q_ref[0, :2]  # the plan follows the body's horizontal drift
        shift = self.shift(v, v_ref[0], offset)
        feet_now = q[6:].reshape(4, 3)
        # planned foot positions: stance feet where they are; feet that swing first, at their targets
        target = q_ref[:, 6:].reshape(-1, 4, 3).copy()
        target[..., :2] += shift
        swung = np.cumsum(~np.vstack([stance[:1], stance[:n]]), axis=0) > 0  # (n + 1, 4)
        feet = np.where(swung[..., None], target, feet_now[None])
        body = q_ref[:n, :3] + offset
        R = euler_rotation(q[3:6])
        r = feet[:n] - body[:, None, :]
        B = np.zeros((n, 12, 12))
        rot = self.I_inv @ R.T
        if cfg.angular_model == "rigid_body":
            rot = np.linalg.solve(euler_rate_matrix(q[3:6]), R @ rot)
        B[:, 6:9, :] = dt * np.einsum("ab,kibc->kaic", rot, _skew(r)).reshape(n, 3, 12)
        B[:, 9:12, :] = dt * np.tile(np.eye(3), (1, 4)) / self.m_b
        c = np.zeros((n, 12))
        c[:, 11] = dt * (-GRAVITY - GRAVITY * self.m_f * np.sum(~stance[:n], axis=1) / self.m_b)
        s0 = np.concatenate([q[3:6], q[:3], v[3:6], v[:3]])
        s_ref = np.concatenate([q_ref[1:, 3:6], q_ref[1:, :3] + offset, v_ref[1:, 3:6], v_ref[1:, :3]], axis=1)
        Aeq, beq = sparse_dynamics(B, c, s0, dt)
        Qd = np.tile(np.asarray(cfg.q_weights, float), n)
        lin = -np.concatenate([Qd * s_ref.reshape(-1), cfg.r_weight * f_ref[:n].reshape(-1)])
        on = np.repeat(stance[:n].reshape(-1), 3)  # (12 n) per force component
        lo = np.where(on, -np.inf, 0.0)
        hi = np.where(on, np.inf, 0.0)
        zi = np.arange(12 * n).reshape(n, 4, 3)[..., 2].reshape(-1)
        lo[zi] = np.where(stance[:n].reshape(-1), cfg.fz_min, 0.0)
        hi[zi] = np.where(stance[:n].reshape(-1), cfg.fz_max, 0.0)
        b1, c1 = time.perf_counter(), time.thread_time()
        qp = self._qp
        qp["linear"].evaluator().UpdateCoefficients(lin, 0.0)
        qp["dynamics"].evaluator().UpdateCoefficients(Aeq, beq)
        qp["bounds"].evaluator().set_bounds(lo, hi)
        res = self._solver.Solve(qp["prog"], None, self._options)
        qp_cpu = 1e3 * (time.thread_time() - c1)
        qp_ms = 1e3 * (time.perf_counter() - b1)
        ok = bool(res.is_success())
        forces = res.GetSolution(qp["U"]).reshape(n, 12) if ok else None
        states = res.GetSolution(qp["S"]).reshape(n, 12) if ok else None
        if ok and not (np.all(np.isfinite(forces)) and np.all(np.isfinite(states))):
            ok = False
        if not ok:
            forces = np.tile(np.asarray(f_prev, float), (n, 1))
            states = s_ref
        diag[:] = [1e3 * (time.perf_counter() - w0), 0.0, 0.0 if ok else 1.0, 0.0, 0.0 if ok else 1.0,
                   np.floor(t / self.reference.h + 1e-9) % self.reference.T, 0.0, 0.0, 0.0, qp_cpu,
                   1e3 * (b1 - w0), qp_ms]
        return QpSolution(ok, forces, states, feet, stance, shift, diag)


class ConvexMpcController(LeafSystem):
    """Convex MPC for the Go1 point-foot model q = (p_b, θ, p_1..p_4) (18), u = the four leg forces (12).

    Ports (as :class:`~cimpc_drake.systems.cimpc_controller.CiMpcController`): input ``state`` (36)
    plant-style (q, v); output ``control`` (12, N); output ``diagnostics`` (12, CiMpcController's
    layout): [update ms (wall), 0, plan status (0 solved, 1 not), 0, fallback (0/1: the last good
    forces held), reference knot, 0, state fault, cpu ms (the whole update, thread CPU), QP solve
    cpu ms, data build ms (wall), QP solve ms (wall)]; written at each QP. The command is held
    between servo ticks.
    """

    def __init__(self, reference, params, config: ConvexMpcConfig | None = None):
        super().__init__()
        cfg = ConvexMpcConfig() if config is None else config
        if not isinstance(cfg, ConvexMpcConfig):
            raise TypeError(f"config must be ConvexMpcConfig, got {type(cfg).__name__}")
        self.qp = ConvexMpcQp(reference, params, cfg)
        self.config = cfg
        self.reference = reference
        self.m_f = self.qp.m_f
        self.h = self.period = cfg.period
        self._every = int(round(cfg.period / cfg.servo_period))
        self.state_port = self.DeclareVectorInputPort("state", 36)
        self._u = self.DeclareDiscreteState(12)
        self._diag = self.DeclareDiscreteState(12)
        # the plan: [QP forces of its first step (12), foot-target shift (2), servo ticks, QP solves]
        self._plan = self.DeclareDiscreteState(16)
        self.DeclarePeriodicDiscreteUpdateEvent(cfg.servo_period, 0.0, self.Update)
        self.control_port = self.DeclareStateOutputPort("control", self._u)
        self.diagnostics_port = self.DeclareStateOutputPort("diagnostics", self._diag)

    # ------------------------------------------------------------------ update
    def Update(self, context, discrete_state):
        """Every servo tick: the output (stance: the plan's forces; swing: the feet's PD); every
        ``period``: a new QP."""
        c0 = time.thread_time()
        x = np.asarray(self.state_port.Eval(context), float)
        t = context.get_time()
        plan = context.get_discrete_state(self._plan).get_value().copy()
        if not np.all(np.isfinite(x)):
            diag = context.get_discrete_state(self._diag).get_value().copy()
            diag[7] = diag[4] = 1.0
            discrete_state.get_mutable_vector(self._diag).SetFromVector(diag)
            return
        q, v = x[:18], x[18:]
        if int(plan[14]) % self._every == 0:
            sol = self.qp.solve(q, v, t, plan[:12])
            plan[:12], plan[12:14] = sol.forces[0], sol.shift
            plan[15] += 1
            sol.diag[8] = 1e3 * (time.thread_time() - c0)
            discrete_state.get_mutable_vector(self._diag).SetFromVector(sol.diag)
        plan[14] += 1
        u = self._leg_forces(plan[:12].reshape(4, 3), self.qp.stance_at(t), q, v, t, plan[12:14])
        discrete_state.get_mutable_vector(self._plan).SetFromVector(plan)
        discrete_state.get_mutable_vector(self._u).SetFromVector(u)

    def _leg_forces(self, f, stance_now, q, v, t, shift):
        """Stance legs: the plan's forces; swing legs: the force giving the point foot the PD
        acceleration towards its target at t (the foot receives −f_i: f_i = −m_f (a + g e_z))."""
        cfg = self.config
        p, pd = q[6:].reshape(4, 3), v[6:].reshape(4, 3)
        q_ref, v_ref, _ = self.qp.ref_at(np.array([t]))
        goal = q_ref[0, 6:].reshape(4, 3).copy()
        goal[:, :2] += shift
        goal_v = v_ref[0, 6:].reshape(4, 3)
        a = cfg.kp_swing * (goal - p) + cfg.kd_swing * (goal_v - pd)
        swing = -self.m_f * (a + np.array([0.0, 0.0, GRAVITY]))
        return np.where(stance_now[:, None], f, swing).reshape(-1)


def AddConvexMpcController(builder, reference, params, config: ConvexMpcConfig | None = None) -> ConvexMpcController:
    """Add a :class:`ConvexMpcController`; returns it."""
    return builder.AddSystem(ConvexMpcController(reference, params, config))
