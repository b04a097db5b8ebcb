"""The CI-MPC tracking optimiser: Gauss-Newton on the horizon (paper eqs. 31-37).

Decision variables over a horizon of H knots starting at absolute knot t0
(the planner's state x_t = (q_{t−1}, q_t), eq. 31):

    z = [u_0, q_1, u_1, q_2, …, u_{H−1}, q_H]      (u impulses, q configurations)

with q_{−1}, q_0 given (the current state).  Constraints (eq. 32), one
batched time-varying LCP solve for all knots (eq. 21):

    k_t(z) = q_{t+1} − LCP_{t0+t}(q_{t−1}, q_t, u_t) = 0.

Cost: ½ Σ_t ‖q_{t+1} − q̄‖²_Q + ‖(q_{t+1} − q_t)/h − v̄‖²_Qv + ‖u_t − ū‖²_R
(velocities by finite differences), written ½‖S z − r‖² with S constant, so
the Hessian W = SᵀS is constant and pre-computed (eqs. 35-36).  Each
Gauss-Newton step solves the quasi-definite KKT system (eq. 37)

    [W + ρI   Cᵀ ] [Δz]   [−∇J]
    [C       −δI ] [ ν] = [−k ]

with C = ∂k/∂z from the implicit LCP derivatives (eq. 34), by a sparse
LDLᵀ (QDLDL when installed, else SuperLU), whose symbolic factorisation is
done once per horizon length.  A backtracking line search on the exact
penalty merit J + μ‖k‖₁ (up to ``max_halvings`` halvings) makes sure a step
never makes the plan worse; the best iterate is returned (§IV-E).
"""

from __future__ import annotations

import copy
import enum
import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from cimpc_drake.lcp import LcpSolverOptions, LcpStatus
from cimpc_drake.lcp import kernel as _kernel

try:  # the LDLᵀ the paper uses
    import qdldl as _qdldl
except ImportError:  # pragma: no cover
    _qdldl = None

__all__ = ["TrackingCost", "TrackingOptions", "Plan", "PlanStatus", "TrackingOptimizer"]


class PlanStatus(enum.IntEnum):
    """Outcome of one :meth:`TrackingOptimizer.solve`."""

    CONVERGED = 0  # constraint violation below tolerance after the iterations
    ITERATION_LIMIT = 1  # best iterate after the fixed iteration budget
    LINE_SEARCH_FAILURE = 2  # no step decreased the merit (best iterate returned)
    NEWTON_FAILURE = 3  # the KKT system could not be solved
    LCP_FAILURE = 4  # some knot's LCP did not converge at the returned plan


def _all_finite(*arrays: np.ndarray) -> bool:
    """Whether every entry of the arrays is finite (a finite sum says so in one call; a sum that
    is not finite is checked entry by entry, so overflow is no false alarm)."""
    return all(math.isfinite(a.sum()) or bool(np.isfinite(a).all()) for a in arrays)


def _weights(name: str, w, n: int, H: int) -> np.ndarray:
    """Weights as (H, n): a vector (n,) for every knot, or one row per knot (H, n)."""
    a = np.asarray(w, dtype=float)
    if a.shape not in ((n,), (H, n)):
        raise ValueError(f"{name} must have shape ({n},) or ({H}, {n}), got {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{name} must be finite and non-negative")
    return np.broadcast_to(a, (H, n)).copy()


@dataclass(frozen=True)
class TrackingCost:
    """Diagonal tracking weights (eq. 33): configuration, velocity, input impulse.

    Each is a vector (one value per coordinate, every knot) or an (H, n) array
    (a schedule over the horizon, e.g. growing towards its end).  ``terminal``
    multiplies the configuration and velocity weights of the last knot.
    ``u_max`` bounds |u_t| (impulses) through the penalty
    ½ w Σ max(0, |u| − u_max)² (w = ``u_limit_weight``); its Gauss-Newton
    Hessian adds w on the diagonal of the inputs beyond their bound.
    """

    q: tuple
    v: tuple
    u: tuple
    terminal: float = 1.0
    u_max: tuple | None = None  # (nu,) bounds on |u| as impulses (force × h); None: unbounded
    u_limit_weight: float = 1e4  # weight of the quadratic penalty beyond u_max


@dataclass(frozen=True)
class TrackingOptions:
    """Settings of the online optimiser (the paper's reference-code values as defaults).

    Attributes:
        horizon: H, knots planned.
        iterations: Gauss-Newton iterations per control step.
        kappa: central-path value of the LCP solves (§IV-G).
        residual_tol: stop early when ‖k‖∞ is below this and the last step
            moved no decision variable by more than ``step_tol``.
        max_halvings: line-search halvings.
        primal_reg, dual_reg: ρ and δ of the KKT system.
        lcp_max_iterations: interior-point iteration limit per solve.
        lcp_warm_start_floor: warm-started LCP variables y, z are raised to at
            least this. A previous solution's near-zero pairs belong to another
            knot's (shifted) problem; starting the interior point right at the
            boundary there stalls it (measured on the hopper: 10 of 10 knots
            failing with 1e-8, none with 0.1).
    """

    horizon: int
    iterations: int = 5
    kappa: float = 2e-4
    residual_tol: float = 3e-4
    step_tol: float = 1e-4
    max_halvings: int = 6
    primal_reg: float = 1e-8
    dual_reg: float = 1e-9
    lcp_max_iterations: int = 50
    lcp_warm_start_floor: float = 0.1

    def __post_init__(self):
        for name in ("horizon", "iterations", "max_halvings", "lcp_max_iterations"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < (0 if name == "max_halvings" else 1):
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        for name in ("kappa", "residual_tol", "step_tol", "primal_reg", "dual_reg", "lcp_warm_start_floor"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be positive, got {v!r}")


@dataclass
class Plan:
    """An optimised horizon (absolute knots t0 … t0 + H − 1).

    Attributes:
        t0: absolute index of the first knot (the step from q[0], q[1]).
        q: (H + 2, nq): q_{−1}, q_0 (the state it was planned from), q_1 … q_H.
        u: (H, nu) input impulses; gamma (H, nc), beta (H, nc·d) contact impulses.
        status, iterations, violation (‖k‖∞), cost, merit, lcp_failures (knots).
        start_time: the simulation time (s) of q[1] (the controller sets it; NaN otherwise).
        timing: seconds spent in :meth:`TrackingOptimizer.solve` by part: ``lcp_solve``
            (batched LCP solves, eq. 21), ``derivatives`` (implicit differentiation,
            eqs. 15-17), ``kkt`` (assembling and factorising the Gauss-Newton KKT system,
            eqs. 35-37) and ``total``.
    """

    t0: int
    q: np.ndarray
    u: np.ndarray
    gamma: np.ndarray
    beta: np.ndarray
    status: PlanStatus = PlanStatus.ITERATION_LIMIT
    iterations: int = 0
    violation: float = np.inf
    cost: float = np.inf
    merit: float = np.inf
    lcp_failures: int = 0
    timing: dict = field(default_factory=dict)
    _lcp_warm: tuple | None = field(default=None, repr=False)
    _lcp_w: np.ndarray | None = field(default=None, repr=False)  # (H, N) whose column blocks _lcp_warm is
    start_time: float = float("nan")  # simulation time (s) of q[1], the state planned from (set by the controller)

    def __deepcopy__(self, memo):  # Drake copies abstract state: keep it cheap
        return copy.copy(self)

    @property
    def horizon(self) -> int:
        """Number of planned steps (rows of ``u``)."""
        return self.u.shape[0]


class TrackingOptimizer:
    """Gauss-Newton tracking of a reference through a time-varying LCP.

    Args:
        tvlcp: :class:`~cimpc_drake.contact.tvlcp.TimeVaryingLcp` of the reference.
        reference: :class:`~cimpc_drake.planning.Reference` (same q as the tvlcp).
        cost: :class:`TrackingCost`.
        options: :class:`TrackingOptions`.
    """

    def __init__(self, tvlcp, reference, cost: TrackingCost, options: TrackingOptions):
        self._timing: dict | None = None  # the current solve's timing (see Plan.timing)
        self.tv, self.ref, self.options = tvlcp, reference, options
        nq, nu, H = tvlcp.nq, tvlcp.nu, options.horizon
        self.nq, self.nu, self.H, self.h = nq, nu, H, tvlcp.h
        if reference.q.shape[1] != nq or reference.u.shape[1] != nu:
            raise ValueError("reference: sizes do not match the time-varying LCP")
        self.wq = _weights("cost.q", cost.q, nq, H)
        self.wv = _weights("cost.v", cost.v, nq, H)
        self.wu = _weights("cost.u", cost.u, nu, H)
        if not (np.isfinite(cost.terminal) and cost.terminal > 0):
            raise ValueError("cost.terminal must be positive")
        self.terminal = float(cost.terminal)
        self.u_max = None
        if cost.u_max is not None:
            self.u_max = np.asarray(cost.u_max, dtype=float)
            if self.u_max.shape != (nu,) or not np.all(self.u_max > 0):
                raise ValueError(f"cost.u_max must be positive with shape ({nu},)")
            if not (np.isfinite(cost.u_limit_weight) and cost.u_limit_weight > 0):
                raise ValueError("cost.u_limit_weight must be positive")
        self.u_limit_weight = float(cost.u_limit_weight)
        self.lcp_options = LcpSolverOptions.relaxed(options.kappa, max_iterations=options.lcp_max_iterations,
                                                    warm_start_floor=options.lcp_warm_start_floor)
        self._build_cost()
        self._build_kkt_pattern()
        self._solver = None
        self._knots = None  # the absolute knots of the horizon being solved
        self._r_key, self._r_blocks = None, None
        # the Gauss-Newton trial points and line search in the compiled kernel (the Python
        # path below is their reference and the fallback without it)
        self._compiled = tvlcp.lcp.backend == "compiled"
        self._umax_c = None if self.u_max is None else np.ascontiguousarray(self.u_max)
        self._kernel_cost = None  # the arrays of the cost gn_search reads (built on first use)
        self._kernel_par = None  # gn_search's parameter and scalar-output vectors (reused; see _solve_compiled)

    # -- constant structure -------------------------------------------------
    def _build_cost(self) -> None:
        """S (rows: q, v, u residuals) with J = ½‖S z − r‖²; W = SᵀS."""
        nq, nu, H, h = self.nq, self.nu, self.H, self.h
        s = nu + nq
        nz = H * s
        sq = np.sqrt(self.wq)
        sv = np.sqrt(self.wv)
        su = np.sqrt(self.wu)
        term = np.ones(H)
        term[-1] = np.sqrt(self.terminal)
        rows, cols, vals = [], [], []
        t = np.arange(H)
        qcol = t[:, None] * s + nu + np.arange(nq)[None, :]  # columns of q_{t+1}
        ucol = t[:, None] * s + np.arange(nu)[None, :]
        # q rows: 0 .. H nq
        r0 = t[:, None] * nq + np.arange(nq)[None, :]
        rows.append(r0.ravel()); cols.append(qcol.ravel()); vals.append((term[:, None] * sq).ravel())
        # v rows: H nq .. 2 H nq: (q_{t+1} − q_t)/h
        r1 = H * nq + r0
        wv = (term[:, None] * sv) / h
        rows.append(r1.ravel()); cols.append(qcol.ravel()); vals.append(wv.ravel())
        rows.append(r1[1:].ravel()); cols.append(qcol[:-1].ravel()); vals.append(-wv[1:].ravel())
        # u rows
        r2 = 2 * H * nq + t[:, None] * nu + np.arange(nu)[None, :]
        rows.append(r2.ravel()); cols.append(ucol.ravel()); vals.append(su.ravel())
        nr = 2 * H * nq + H * nu
        S = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(nr, nz))
        self.S, self.St = S, S.T.tocsr()
        self.W = (S.T @ S).tocoo()
        self._term, self._sq, self._sv, self._su = term, sq, sv, su
        # the rows of S by block, for _cost (S z without a sparse product): q rows cq q_{t+1},
        # v rows cv (q_{t+1} − q_t) (q_0 is in r), u rows su u_t
        self._cq, self._cv = term[:, None] * sq, wv
        self.nz = nz

    def _targets(self, t0: int, q0: np.ndarray) -> np.ndarray:
        """r of the cost for a horizon starting at absolute knot t0 from q_0."""
        H, h = self.H, self.h
        qq = self.ref.q_at(t0 + 1 + np.arange(H + 1))  # absolute configuration indices of q_0 .. q_H
        qbar, qbar_prev = qq[1:], qq[:-1]
        vbar = (qbar - qbar_prev) / h
        ubar = self.ref.u_at(t0 + np.arange(H))
        term = self._term[:, None]
        rq = term * self._sq * qbar
        rv = term * self._sv * vbar
        rv[0] += term[0, 0] * self._sv[0] * q0 / h
        ru = self._su * ubar
        return np.concatenate([rq.ravel(), rv.ravel(), ru.ravel()])

    def _build_kkt_pattern(self) -> None:
        """COO indices of the upper triangle of K = [[W + ρI, Cᵀ], [C, −δI]] (no duplicates)
        and the CSC order; the LDLᵀ factorisation reads the upper triangle only."""
        nq, nu, H = self.nq, self.nu, self.H
        s = nu + nq
        nz, nk = self.nz, H * nq
        W = self.W
        # every diagonal entry stored (ρ goes there), duplicates merged, zeros kept
        Wd = sp.coo_matrix((np.concatenate([W.data, np.zeros(nz)]),
                            (np.concatenate([W.row, np.arange(nz)]), np.concatenate([W.col, np.arange(nz)]))),
                           shape=(nz, nz))
        Wd.sum_duplicates()
        t = np.arange(H)
        ii = np.arange(nq)
        # C blocks: row block t; columns: u_t (nq x nu), q_{t+1} (nq x nq), q_t (t>=1), q_{t-1} (t>=2)
        def block(rt, c0, ncols):
            r = (rt[:, None, None] * nq + ii[None, :, None]) + 0 * np.arange(ncols)[None, None, :]
            c = c0[:, None, None] + np.arange(ncols)[None, None, :] + 0 * ii[None, :, None]
            return r.ravel(), c.ravel()

        rb, cb = [], []
        for rt, c0, nc_ in ((t, t * s, nu), (t, t * s + nu, nq), (t[1:], (t[1:] - 1) * s + nu, nq),
                            (t[2:], (t[2:] - 2) * s + nu, nq)):
            r, c = block(rt, c0, nc_)
            rb.append(r)
            cb.append(c)
        self._c_sizes = [len(r) for r in rb]
        crow, ccol = np.concatenate(rb), np.concatenate(cb)
        upper = Wd.row <= Wd.col
        rows = np.concatenate([Wd.row[upper], ccol, nz + np.arange(nk)])
        cols = np.concatenate([Wd.col[upper], nz + crow, nz + np.arange(nk)])
        n = nz + nk
        order = sp.coo_matrix((np.arange(1, len(rows) + 1, dtype=float), (rows, cols)), shape=(n, n)).tocsc()
        self._perm = order.data.astype(np.int64) - 1
        self._K = order
        self._W_data = Wd.data[upper]
        self._W_diag = (Wd.row == Wd.col)[upper]
        self._W_diag_index = Wd.row[upper][self._W_diag]
        self._C_shape = (nk, nz)
        self._crow, self._ccol = crow, ccol
        self.nk = nk
        # K.data = data[perm] directly: the constant entries (W, the identity blocks, −δ placed
        # by _kkt_values) in a template, the varying ones written through their K positions
        inv = np.empty_like(self._perm)
        inv[self._perm] = np.arange(len(self._perm))
        nw = len(self._W_data)
        c0 = nw + np.cumsum([0] + self._c_sizes)
        self._k_wdiag = inv[np.flatnonzero(self._W_diag)]
        self._k_bu, self._k_a2, self._k_a1 = inv[c0[0] : c0[1]], inv[c0[2] : c0[3]], inv[c0[3] : c0[4]]
        self._k_dual = inv[c0[4] :]
        eye = np.broadcast_to(np.eye(nq), (H, nq, nq)).ravel()
        template = np.concatenate([self._W_data, np.zeros(c0[1] - nw), eye, np.zeros(c0[4] - c0[2] + nk)])
        self._k_template = template[self._perm]
        self._k_wdiag_data = self._W_data[self._W_diag]

    def _kkt_values(self, A1, A2, Bu, rho: float, delta: float, extra_diag=None) -> np.ndarray:
        """K.data (CSC order of the KKT pattern) at the Jacobians A1 = ∂q⁺/∂q_{t−1},
        A2 = ∂q⁺/∂q_t, Bu = ∂q⁺/∂u_t (eq. 37)."""
        data = self._k_template.copy()
        wd = self._k_wdiag_data + rho
        if extra_diag is not None:
            wd += extra_diag[self._W_diag_index]
        data[self._k_wdiag] = wd
        data[self._k_bu] = -Bu.ravel()
        data[self._k_a2] = -A2[1:].ravel()
        data[self._k_a1] = -A1[2:].ravel()
        data[self._k_dual] = -delta
        return data

    def _kkt_values_reference(self, A1, A2, Bu, rho: float, delta: float, extra_diag=None) -> np.ndarray:
        """:meth:`_kkt_values` assembled block by block and permuted (the reference for tests)."""
        nq = self.nq
        eye = np.broadcast_to(np.eye(nq), (self.H, nq, nq))
        # element order of each block: (row i, col j) with i major — matches block()
        cdata = np.concatenate([(-Bu).ravel(), eye.ravel(), (-A2[1:]).ravel(), (-A1[2:]).ravel()])
        wdata = self._W_data + rho * self._W_diag
        if extra_diag is not None:
            wdata = wdata.copy()
            wdata[self._W_diag] += extra_diag[self._W_diag_index]
        data = np.concatenate([wdata, cdata, np.full(self.nk, -delta)])
        return data[self._perm]

    # -- evaluation -----------------------------------------------------------
    def _unpack(self, z):
        s = self.nu + self.nq
        Z = z.reshape(self.H, s)
        return Z[:, : self.nu], Z[:, self.nu :]

    def _evaluate(self, t0, qm1, q0, z, warm, derivatives=True, offsets=None):
        u, qf = self._unpack(z)
        Q = np.empty((self.H + 2, self.nq))
        Q[0], Q[1], Q[2:] = qm1, q0, qf
        if self._knots is None or self._knots[0] != t0:
            self._knots = t0 + np.arange(self.H)
        out = self.tv.evaluate(self._knots, Q[:-2], Q[1:-1], u, options=self.lcp_options, warm_start=warm,
                               derivatives=derivatives, offsets=offsets, timing=self._timing)
        k = qf - out.q_next
        return out, k.ravel()

    def _cost(self, z, r):
        """J = ½‖S z − r‖² (plus the input-bound penalty) and its gradient Sᵀ(S z − r), by
        blocks of S (one diagonal per block: no sparse products)."""
        H, nq, nu = self.H, self.nq, self.nu
        u, qf = self._unpack(z)
        if r is not self._r_key:  # the blocks of r, kept over one horizon's evaluations
            self._r_key = r
            self._r_blocks = (r[: H * nq].reshape(H, nq), r[H * nq : 2 * H * nq].reshape(H, nq),
                              r[2 * H * nq :].reshape(H, nu))
        rq, rv, ru = self._r_blocks
        dq = qf.copy()
        dq[1:] -= qf[:-1]
        eq = self._cq * qf - rq
        ev = self._cv * dq - rv
        eu = self._su * u - ru
        J = 0.5 * (float(np.vdot(eq, eq)) + float(np.vdot(ev, ev)) + float(np.vdot(eu, eu)))
        G = np.empty((H, nu + nq))
        gv = self._cv * ev
        G[:, nu:] = self._cq * eq + gv
        G[:-1, nu:] -= gv[1:]
        G[:, :nu] = self._su * eu
        if self.u_max is not None:
            over = np.maximum(np.abs(u) - self.u_max, 0.0)
            J += 0.5 * self.u_limit_weight * float(np.sum(over**2))
            G[:, :nu] += self.u_limit_weight * over * np.sign(u)
        return J, G.ravel()

    def _limit_hessian(self, z) -> np.ndarray | None:
        """Diagonal Gauss-Newton Hessian of the input-bound penalty (over the decision vector)."""
        if self.u_max is None:
            return None
        u = self._unpack(z)[0]
        d = np.zeros((self.H, self.nu + self.nq))
        d[:, : self.nu] = self.u_limit_weight * (np.abs(u) > self.u_max)
        return d.ravel()

    # -- the optimiser --------------------------------------------------------
    def initial_guess(self, t0: int, q_prev, q) -> Plan:
        """The reference over the horizon (the first warm start, §IV-E)."""
        H = self.H
        j = t0 + 2 + np.arange(H)
        qf = self.ref.q_at(j)
        return Plan(t0, np.vstack([q_prev, q, qf]), self.ref.u_at(t0 + np.arange(H)).copy(),
                    np.zeros((H, self.tv.nc)), np.zeros((H, self.tv.layout.beta.stop - self.tv.layout.beta.start)))

    def warm_plan(self, t0: int, q: np.ndarray, u: np.ndarray, W: np.ndarray) -> Plan:
        """A warm start from its configurations q (H + 2, nq), inputs u (H, nu) and LCP point
        W (H, N) = (x, y, z) per knot: γ, β and the LCP warm start are views of W."""
        nq, nc, lay = self.nq, self.tv.nc, self.tv.layout
        m = lay.m
        return Plan(t0, q, u, W[:, nq : nq + nc], W[:, nq + 2 * nc : nq + lay.beta.stop],
                    _lcp_warm=(W[:, :nq], W[:, nq : nq + m], W[:, nq + m :]), _lcp_w=W)

    def shift(self, plan: Plan) -> Plan:
        """Warm start for the next knot: drop the first knot, append the reference's next."""
        t0 = plan.t0 + 1
        H = self.H
        ref = self.ref
        j, k = t0 + 1 + H, t0 + H - 1  # the appended configuration and input (Reference.q_at, u_at)
        if ref.periodic:
            T = ref.T
            q_next, u_next = ref.q[j % T] + (j // T) * ref.stride, ref.u[k % T]
        else:
            q_next, u_next = ref.q[min(j, ref.T + 1)], ref.u[min(k, ref.T - 1)]
        cat = np.concatenate
        q = cat((plan.q[1:], q_next[None]))
        u = cat((plan.u[1:], u_next[None]))
        warm = plan._lcp_warm
        W = plan._lcp_w
        if W is not None:  # the compiled path's plans: (x, y, z) and γ, β are views of one (H, N) array
            return self.warm_plan(t0, q, u, cat((W[1:], W[-1:])))
        g = cat((plan.gamma[1:], plan.gamma[-1:]))
        b = cat((plan.beta[1:], plan.beta[-1:]))
        if warm is not None:
            x, y, zz = warm
            warm = (cat((x[1:], x[-1:])), cat((y[1:], y[-1:])), cat((zz[1:], zz[-1:])))
        return Plan(t0, q, u, g, b, _lcp_warm=warm)

    def solve(self, t0: int, q_prev, q, warm: Plan | None = None, *, contact_offsets=None,
              target_shift=None) -> Plan:
        """Optimise the horizon starting at absolute knot ``t0`` from the state (q_prev, q).

        Args:
            t0: absolute knot index of the first step.
            q_prev, q: the current planner state x = (q_{t−1}, q_t).
            warm: a plan for the same t0 (typically :meth:`shift` of the last one);
                None starts from the reference.
            contact_offsets: (nc,) per-contact height offsets a of eq. 38
                (φ_MPC = φ + a), held over the horizon; None means zero.
            target_shift: (nq,) added to the reference's configurations q̄ of the cost over
                the horizon (and to a cold start's), e.g. to cap the tracking error a far
                start sees (CiMpcConfig.track_error_max); None means zero.
        Returns:
            the best :class:`Plan` found within the iteration budget (never NaN).
        """
        t_start = time.perf_counter()
        self._timing = timing = {"lcp_solve": 0.0, "derivatives": 0.0, "kkt": 0.0}
        opt = self.options
        nq = self.nq
        qm1 = np.asarray(q_prev, dtype=float)
        q0 = np.asarray(q, dtype=float)
        if qm1.shape != (nq,) or q0.shape != (nq,) or not _all_finite(qm1, q0):
            raise ValueError(f"q_prev and q must be finite vectors of shape ({nq},)")
        shift = None if target_shift is None else np.asarray(target_shift, dtype=float)
        if shift is not None and (shift.shape != (nq,) or not np.all(np.isfinite(shift))):
            raise ValueError(f"target_shift must be finite with shape ({nq},)")
        if warm is None or warm.t0 != t0:
            warm = self.initial_guess(t0, qm1, q0)
            if shift is not None:
                warm.q[2:] += shift
        z = np.concatenate([warm.u, warm.q[2:]], axis=1).ravel()
        offs = None
        if contact_offsets is not None:
            a = np.asarray(contact_offsets, dtype=float)
            if a.shape != (self.tv.nc,) or not _all_finite(a):
                raise ValueError(f"contact_offsets must be finite with shape ({self.tv.nc},)")
            if a.any():
                offs = a
        # the compiled iteration, the offsets (nc,) held over the horizon; with a target shift the
        # Python iteration (the same arithmetic: the kernel reads the reference's targets unshifted)
        if self._compiled and shift is None:
            c = np.ascontiguousarray
            return self._solve_compiled(t0, c(qm1), c(q0), z, warm, None if offs is None else c(offs), t_start)
        if offs is not None:
            offs = np.broadcast_to(offs, (self.H, self.tv.nc))
        r = self._targets(t0, q0)
        if shift is not None:  # rq = cq (q̄ + shift); the velocity targets are differences
            r[: self.H * nq] += (self._cq * shift).ravel()
        out, k = self._evaluate(t0, qm1, q0, z, warm._lcp_warm, derivatives=False, offsets=offs)
        J, g = self._cost(z, r)
        mu = 10.0
        k1, kinf = float(np.abs(k).sum()), float(np.abs(k).max())  # ‖k‖₁, ‖k‖∞ of the current iterate
        merit = J + mu * k1
        status = PlanStatus.ITERATION_LIMIT
        it = 0
        rho = opt.primal_reg
        last_step = np.inf
        for it in range(1, opt.iterations + 1):
            if kinf < opt.residual_tol and last_step < opt.step_tol:
                status = PlanStatus.CONVERGED
                it -= 1
                break
            out = self.tv.differentiate(out, timing=timing)  # only accepted points are differentiated
            sol = self._newton_solve(out.dq_prev, out.dq, out.du, rho, z, g, k, timing)
            if sol is None or not np.isfinite(sol).all():
                status = PlanStatus.NEWTON_FAILURE
                break
            dz, nu_ = sol[: self.nz], sol[self.nz :]
            mu = max(mu, 1.1 * np.abs(nu_).max())
            merit = J + mu * k1
            D = float(g @ dz) - mu * k1
            alpha, accepted = 1.0, False
            for _ in range(opt.max_halvings + 1):
                zt = z + alpha * dz
                out_t, k_t = self._evaluate(t0, qm1, q0, zt, (out.result.x, out.result.y, out.result.z),
                                            derivatives=False, offsets=offs)
                J_t, g_t = self._cost(zt, r)
                kabs_t = np.abs(k_t)
                k1_t = float(kabs_t.sum())
                m_t = J_t + mu * k1_t
                if np.isfinite(m_t) and m_t <= merit + 1e-4 * alpha * min(D, 0.0):
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:
                rho *= 10.0
                status = PlanStatus.LINE_SEARCH_FAILURE
                continue
            rho = max(opt.primal_reg, rho / 10.0)
            # accepted steps decrease the merit: the current iterate is the best one
            last_step = alpha * float(np.abs(dz).max())
            z, out, k, J, g = zt, out_t, k_t, J_t, g_t
            k1, kinf = k1_t, float(kabs_t.max())
            merit = m_t
            status = PlanStatus.ITERATION_LIMIT
        else:
            if kinf < opt.residual_tol and last_step < opt.step_tol:
                status = PlanStatus.CONVERGED
        u, qf = self._unpack(z)
        lcp_fail = int(np.sum(out.status != LcpStatus.CONVERGED))
        if lcp_fail and status in (PlanStatus.CONVERGED, PlanStatus.ITERATION_LIMIT):
            status = PlanStatus.LCP_FAILURE
        res = out.result
        timing["total"] = time.perf_counter() - t_start
        return Plan(t0, np.vstack([qm1[None], q0[None], qf]), u.copy(), out.gamma.copy(), out.beta.copy(),
                    status=status, iterations=it, violation=kinf, cost=J, merit=float(merit),
                    lcp_failures=lcp_fail, timing=timing, _lcp_warm=(res.x.copy(), res.y.copy(), res.z.copy()))

    def _solve_compiled(self, t0, qm1, q0, z, warm_plan: Plan, offs, t_start) -> Plan:
        """:meth:`solve`'s iteration with the trial points and the line search in the compiled
        kernel (``gn_search``: one call evaluates the LCPs, k, the cost and the merit of every
        step length tried); the same arithmetic as the Python iteration."""
        opt, timing = self.options, self._timing
        H, nq, nu, nz = self.H, self.nq, self.nu, self.nz
        win = self.tv.kernel_horizon(t0, H)
        shift, structured, consts, f0, Df, h0, Dh, _, _, m = win
        N = nq + 2 * m
        lo = self.lcp_options
        cost = self._kernel_cost
        if cost is None:  # the cost's constant blocks and the reference, as the kernel reads them
            ref, c = self.ref, np.ascontiguousarray
            cost = self._kernel_cost = (lo._kernel_vector, c(self._cq), c(self._cv), c(self._su), self._umax_c,
                                        c(ref.q), c(ref.u), None if ref.stride is None else c(ref.stride),
                                        c(self._term[:, None] * self._sv))
        clock = _kernel.CLOCK_THREAD if time.perf_counter is time.thread_time else _kernel.CLOCK_MONOTONIC
        sizes = [int(structured), H, nq, nu, self.tv.nc, m, opt.max_halvings, clock, int(t0), self.ref.T]
        if self._kernel_par is None:  # [floor, slack, limit weight, J, ‖k‖₁, μ, h] and the outputs' scalars
            self._kernel_par = (np.array([lo.warm_start_floor, lo.initial_slack, self.u_limit_weight, 0.0, 0.0,
                                          0.0, self.h]), np.empty(11))
        par, scal = self._kernel_par
        fixed = consts + (f0, Df, h0, Dh, shift, offs, qm1, q0)
        empty = np.empty

        def outputs():  # (z_t, W, status, iterations, summary, k, gradient) of a trial point
            return (empty(nz), empty((H, N)), empty(H, np.int64), empty(H, np.int64), empty((H, 4)),
                    empty(H * nq), empty(nz))

        def search(z, sol, W, g, out):
            code = _kernel.gn_search(tuple(sizes), fixed + (z, sol, W, *cost, g) + out, par, scal)
            if code == _kernel.NONFINITE_STEP:
                return code
            timing["lcp_solve"] += scal[6]
            if code:
                raise ValueError({_kernel.NONFINITE_F: "f contains NaN or Inf",
                                  _kernel.NONFINITE_H: "h contains NaN or Inf",
                                  _kernel.NONFINITE_TRIAL: "the trial point contains NaN or Inf",
                                  _kernel.NONFINITE_WARM: "warm_start contains NaN or Inf"}.get(code, "gn_search"))
            return code

        warm, lcp_warm = warm_plan._lcp_w, warm_plan._lcp_warm
        if lcp_warm is not None and (warm is None or warm.shape != (H, N)):
            warm = empty((H, N))
            warm[:, :nq], warm[:, nq : nq + m], warm[:, nq + m :] = lcp_warm
        elif lcp_warm is None:
            warm = None
        cur, spare = outputs(), outputs()  # the current point and the trial points' buffers
        sizes[6] = 0
        search(z, None, warm, None, cur)
        sizes[6] = opt.max_halvings
        z, W, st, _, _, k, g = cur
        J, k1, kinf = float(scal[0]), float(scal[1]), float(scal[2])
        mu = 10.0
        merit = J + mu * k1
        status = PlanStatus.ITERATION_LIMIT
        it = 0
        rho = opt.primal_reg
        last_step = np.inf
        jac = None  # the Jacobians at the current iterate (only accepted points are differentiated)
        for it in range(1, opt.iterations + 1):
            if kinf < opt.residual_tol and last_step < opt.step_tol:
                status = PlanStatus.CONVERGED
                it -= 1
                break
            if jac is None:
                t_der = time.perf_counter()
                jac = self.tv.kernel_jacobians(win, W)
                timing["derivatives"] += time.perf_counter() - t_der
            sol = self._newton_solve(jac[0], jac[1], jac[2], rho, z, g, k, timing)
            if sol is None or sol.dtype != np.float64 or sol.shape != (nz + H * nq,):
                status = PlanStatus.NEWTON_FAILURE
                break
            par[3], par[4], par[5] = J, k1, mu
            if search(z, np.ascontiguousarray(sol), W, g, spare) == _kernel.NONFINITE_STEP:
                status = PlanStatus.NEWTON_FAILURE
                break
            mu, merit = float(scal[8]), float(scal[9])
            if not scal[5]:  # no step length decreased the merit
                rho *= 10.0
                status = PlanStatus.LINE_SEARCH_FAILURE
                continue
            rho = max(opt.primal_reg, rho / 10.0)
            # accepted steps decrease the merit: the current iterate is the best one
            last_step = float(scal[10])
            cur, spare = spare, cur
            z, W, st, _, _, k, g = cur
            J, k1, kinf, merit, jac = float(scal[0]), float(scal[1]), float(scal[2]), float(scal[3]), None
            status = PlanStatus.ITERATION_LIMIT
        else:
            if kinf < opt.residual_tol and last_step < opt.step_tol:
                status = PlanStatus.CONVERGED
        # the plan keeps views of the current point's buffers (not written again)
        Z = z.reshape(H, nu + nq)
        lcp_fail = int(np.count_nonzero(st))  # LcpStatus.CONVERGED is 0
        if lcp_fail and status in (PlanStatus.CONVERGED, PlanStatus.ITERATION_LIMIT):
            status = PlanStatus.LCP_FAILURE
        q = empty((H + 2, nq))
        q[0], q[1], q[2:] = qm1, q0, Z[:, nu:]
        nc, lay = self.tv.nc, self.tv.layout
        timing["total"] = time.perf_counter() - t_start
        return Plan(t0, q, Z[:, :nu], W[:, nq : nq + nc], W[:, nq + 2 * nc : nq + lay.beta.stop], status=status,
                    iterations=it, violation=kinf, cost=J, merit=merit, lcp_failures=lcp_fail, timing=timing,
                    _lcp_warm=(W[:, :nq], W[:, nq : nq + m], W[:, nq + m :]), _lcp_w=W)

    def _newton_solve(self, dq_prev, dq, du, rho, z, g, k, timing) -> np.ndarray | None:
        """The Gauss-Newton step of both iterations: K = [[W + ρI, Cᵀ], [C, −δI]] at the Jacobians
        (A1, A2, B) solved for −(g, k) by the sparse LDLᵀ; None when the factorisation fails (a
        Newton failure). Its time goes to ``timing["kkt"]``."""
        t_kkt = time.perf_counter()
        K = self._K
        K.data = self._kkt_values(dq_prev, dq, du, rho, self.options.dual_reg, self._limit_hessian(z))
        try:
            sol = self._factor_solve(K, -np.concatenate([g, k]))
        except Exception:  # noqa: BLE001 - any factorisation failure is a Newton failure
            sol = None
        timing["kkt"] += time.perf_counter() - t_kkt
        return sol

    def _factor_solve(self, K, rhs):
        """Solve K x = rhs with K given by its upper triangle (sparse LDLᵀ, §IV-D)."""
        if _qdldl is not None:
            if self._solver is None:
                self._solver = _qdldl.Solver(K, upper=True)
            else:
                self._solver.update(K, upper=True)
            return self._solver.solve(rhs)
        from scipy.sparse.linalg import splu

        full = K + sp.triu(K, 1).T
        return splu(full.tocsc()).solve(rhs)
