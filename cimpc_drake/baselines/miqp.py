"""Hybrid MPC of a PWA system as a mixed-integer QP, big-M formulation (paper §V-B, Table I, ref. [49]).

For horizon T the decision variables are the states x_0..x_T, the inputs
u_0..u_{T−1}, one binary δ_{t,i} per step and mode, and the mode-wise
successor states z_{t,i} (mixed-logical-dynamical form):

    minimise   Σ_{t<T} x_tᵀ Q x_t + u_tᵀ R u_t + x_Tᵀ Q_f x_T
    subject to x_0 = x̂,   x_{t+1} = Σ_i z_{t,i},   Σ_i δ_{t,i} = 1,
               |z_{t,i}| ≤ M δ_{t,i},
               |z_{t,i} − (A_i x_t + B_i u_t + c_i)| ≤ M (1 − δ_{t,i}),
               H_i [x_t; u_t] ≤ h_i + M (1 − δ_{t,i}).

For the pendulum between walls (2 states, 1 input, 3 modes, 6 domain
inequalities per mode) at T = 40 that is 82 + 40 + 120 + 240 = 482 variables
(120 binary) and 2 + 40 (2 + 1 + 24 + 18) = 1,802 constraints, the paper's counts.

Solvers: SCIP through PySCIPOpt (the ``baselines`` extra), Gurobi when ``gurobipy``
is importable, and :func:`solve_by_enumeration` (every mode sequence, one QP each
through Drake's MathematicalProgram) for checking small instances.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .pwa_pendulum import PwaPendulum

__all__ = ["HybridMpcProblem", "MiqpSolution", "ScipMiqpSolver", "GurobiMiqpSolver", "make_solver",
           "solve_by_enumeration", "gurobi_available", "gurobi_fits", "scip_available"]


def scip_available() -> bool:
    """PySCIPOpt importable (the ``baselines`` extra)."""
    try:
        import pyscipopt  # noqa: F401
    except ImportError:
        return False
    return True


def gurobi_available() -> bool:
    """gurobipy importable and its licence usable (a tiny model solves)."""
    try:
        import gurobipy as gp
    except ImportError:
        return False
    try:
        with gp.Env(params={"OutputFlag": 0}) as env, gp.Model(env=env) as m:
            m.addVar()
            m.optimize()
        return True
    except Exception:  # noqa: BLE001 - no or expired licence
        return False


@dataclass
class MiqpSolution:
    """One MIQP solve.

    status: "optimal", "time_limit" (an incumbent, optimality not proven), "no_solution"
    (time limit without incumbent), "infeasible", or the solver's word otherwise.
    u, x, modes: the plan (None without a solution); cost: its objective; bound: the
    solver's lower bound; cpu_s: thread CPU time of the solve; nodes: branch-and-bound nodes.
    """

    status: str
    u: np.ndarray | None
    x: np.ndarray | None
    modes: np.ndarray | None
    cost: float
    bound: float
    cpu_s: float
    nodes: int = 0

    @property
    def has_plan(self) -> bool:
        """Whether the solve returned a plan (``u`` is not None)."""
        return self.u is not None

    @property
    def gap(self) -> float:
        """Relative optimality gap |cost − bound| / |cost| (inf without a plan)."""
        if not self.has_plan:
            return float("inf")
        return abs(self.cost - self.bound) / max(abs(self.cost), 1e-9)


class HybridMpcProblem:
    """The big-M MIQP of :class:`PwaPendulum` (any PWA system with A, B, c, H, h lists) in matrix form.

    ``A_eq v = b_eq(x̂)``, ``A_in v <= b_in``, cost ``vᵀ P v`` (P diagonal), binaries at ``binary``.
    """

    def __init__(self, pwa: PwaPendulum, horizon: int = 40, *, q: float = 1.0, q_final: float = 50.0,
                 r: float = 1.0, big_m: float = 1e3):
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
        for name, value in (("q", q), ("q_final", q_final), ("r", r), ("big_m", big_m)):
            if not (np.isfinite(value) and value >= 0) or (name in ("r", "big_m") and value <= 0):
                raise ValueError(f"{name} must be {'positive' if name in ('r', 'big_m') else 'non-negative'}, "
                                 f"got {value!r}")
        self.pwa, self.T, self.big_m = pwa, int(horizon), float(big_m)
        self.weights = (float(q), float(q_final), float(r))
        nx, nu, nm, T = pwa.nx, pwa.nu, pwa.n_modes, self.T
        self.nx, self.nu, self.nm = nx, nu, nm
        self.ix = lambda t, j: t * nx + j
        off_u = (T + 1) * nx
        self.iu = lambda t, j: off_u + t * nu + j
        off_d = off_u + T * nu
        self.id = lambda t, i: off_d + t * nm + i
        off_z = off_d + T * nm
        self.iz = lambda t, i, j: off_z + (t * nm + i) * nx + j
        self.n_vars = off_z + T * nm * nx
        self.binary = np.arange(off_d, off_z)
        M = self.big_m
        eq_r, eq_c, eq_v, beq = [], [], [], []
        in_r, in_c, in_v, bin_ = [], [], [], []

        def eq(row):
            k = len(beq)
            for col, val in row[0]:
                eq_r.append(k), eq_c.append(col), eq_v.append(val)
            beq.append(row[1])

        def ineq(entries, rhs):
            k = len(bin_)
            for col, val in entries:
                in_r.append(k), in_c.append(col), in_v.append(val)
            bin_.append(rhs)

        for j in range(nx):  # x_0 = x̂ (the right-hand side is set per solve)
            eq(([(self.ix(0, j), 1.0)], 0.0))
        for t in range(T):
            for j in range(nx):
                eq(([(self.ix(t + 1, j), 1.0)] + [(self.iz(t, i, j), -1.0) for i in range(nm)], 0.0))
            eq(([(self.id(t, i), 1.0) for i in range(nm)], 1.0))
            xu = [self.ix(t, j) for j in range(nx)] + [self.iu(t, j) for j in range(nu)]
            for i in range(nm):
                d = self.id(t, i)
                AB = np.hstack([pwa.A[i], pwa.B[i]])
                for j in range(nx):
                    z = self.iz(t, i, j)
                    f = [(col, AB[j, k]) for k, col in enumerate(xu) if AB[j, k] != 0.0]
                    ineq([(z, 1.0), (d, -M)], 0.0)
                    ineq([(z, -1.0), (d, -M)], 0.0)
                    ineq([(z, 1.0), (d, M)] + [(c, -v) for c, v in f], pwa.c[i][j] + M)
                    ineq([(z, -1.0), (d, M)] + [(c, v) for c, v in f], -pwa.c[i][j] + M)
                for row, rhs in zip(pwa.H[i], pwa.h[i]):
                    ineq([(col, row[k]) for k, col in enumerate(xu) if row[k] != 0.0] + [(d, M)], rhs + M)
        n = self.n_vars
        self.A_eq = sp.csr_matrix((eq_v, (eq_r, eq_c)), shape=(len(beq), n))
        self._b_eq = np.array(beq)
        self.A_in = sp.csr_matrix((in_v, (in_r, in_c)), shape=(len(bin_), n))
        self.b_in = np.array(bin_)
        P = np.zeros(n)
        P[[self.ix(t, j) for t in range(T) for j in range(nx)]] = q
        P[[self.ix(T, j) for j in range(nx)]] = q_final
        P[[self.iu(t, j) for t in range(T) for j in range(nu)]] = r
        self.P = P
        # variable bounds implied by the constraints (the domains bound x_t, u_t for t < T;
        # |z| <= M bounds z and so x_T): they change no solution but let SCIP bound its
        # outer approximation of the quadratic objective
        lb, ub = np.full(n, -M), np.full(n, M)
        for t in range(T):
            for j in range(nx + nu):
                k = self.ix(t, j) if j < nx else self.iu(t, j - nx)
                lo = min(self._axis_bound(pwa, j, -1.0))
                hi = max(self._axis_bound(pwa, j, 1.0))
                lb[k], ub[k] = lo, hi
        lb[self.binary], ub[self.binary] = 0.0, 1.0
        self.lb, self.ub = lb, ub

    @staticmethod
    def _axis_bound(pwa, j: int, sign: float) -> list[float]:
        """Per mode, the bound sign * v_j <= b of coordinate j of (x, u) in the mode's domain
        (from its axis-aligned rows; infinite when the domain has none)."""
        out = []
        for H, h in zip(pwa.H, pwa.h):
            rows = [k for k in range(H.shape[0]) if H[k, j] * sign > 0 and np.count_nonzero(H[k]) == 1]
            b = min((h[k] / abs(H[k, j]) for k in rows), default=np.inf)
            out.append(sign * b)
        return out

    @property
    def n_binary(self) -> int:
        """Number of binary (mode) variables."""
        return len(self.binary)

    @property
    def n_constraints(self) -> int:
        """Number of equality plus inequality constraint rows."""
        return self.A_eq.shape[0] + self.A_in.shape[0]

    def b_eq(self, x0) -> np.ndarray:
        """Right-hand side of the equality constraints for initial state ``x0``; ValueError if not finite (nx)."""
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (self.nx,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be a finite vector of {self.nx}, got {x0!r}")
        b = self._b_eq.copy()
        b[: self.nx] = x0
        return b

    def unpack(self, v) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x (T+1, nx), u (T, nu), modes (T,)) of a solution vector."""
        v = np.asarray(v, float)
        T, nx, nu, nm = self.T, self.nx, self.nu, self.nm
        x = v[: (T + 1) * nx].reshape(T + 1, nx)
        u = v[(T + 1) * nx: (T + 1) * nx + T * nu].reshape(T, nu)
        d = v[self.binary].reshape(T, nm)
        return x, u, np.argmax(d, axis=1)

    def rollout_vector(self, x0, u) -> np.ndarray | None:
        """The full variable vector of applying inputs ``u`` (T,) from ``x0`` through the PWA map
        (mode by state), or None when it leaves the modes' domains (a start solution for a solver)."""
        pwa, T, nx = self.pwa, self.T, self.nx
        v = np.zeros(self.n_vars)
        x = np.asarray(x0, float).copy()
        u = np.asarray(u, float).reshape(T)
        for t in range(T):
            i = pwa.mode(x)
            if not pwa.in_domain(x, u[t], i, tol=0.0):
                return None
            nxt = pwa.step(x, u[t], i)
            v[[self.ix(t, j) for j in range(nx)]] = x
            v[self.iu(t, 0)] = u[t]
            v[self.id(t, i)] = 1.0
            v[[self.iz(t, i, j) for j in range(nx)]] = nxt
            x = nxt
        if np.any(np.abs(x) > self.big_m):
            return None
        v[[self.ix(T, j) for j in range(nx)]] = x
        return v

    def cost(self, x, u) -> float:
        """Objective of states ``x`` and inputs ``u``: stage, terminal and input quadratic weights."""
        qq, qf, r = self.weights
        x, u = np.asarray(x, float), np.asarray(u, float)
        return float(qq * np.sum(x[:-1] ** 2) + qf * np.sum(x[-1] ** 2) + r * np.sum(u ** 2))


class ScipMiqpSolver:
    """SCIP (PySCIPOpt) on a :class:`HybridMpcProblem`; the model is built once and only the
    initial-state constraint changes between solves. Single thread, CPU clock for the time limit.

    The quadratic objective enters as an epigraph (one extra variable and one convex quadratic
    constraint; SCIP's objective is linear)."""

    name = "scip"

    def __init__(self, problem: HybridMpcProblem, *, time_limit: float | None = None, gap: float = 1e-6):
        from pyscipopt import Model, quicksum

        self.problem = problem
        m = Model("hybrid_mpc")
        m.hideOutput()
        m.setParam("timing/clocktype", 1)  # CPU time
        m.setParam("parallel/maxnthreads", 1)
        m.setParam("limits/gap", gap)
        if time_limit is not None:
            m.setParam("limits/time", float(time_limit))
        n = problem.n_vars
        binary = set(problem.binary.tolist())
        v = [m.addVar(f"v{k}", vtype="B" if k in binary else "C", lb=problem.lb[k], ub=problem.ub[k])
             for k in range(n)]
        self.vars = v
        A = problem.A_eq
        b = problem.b_eq(np.zeros(problem.nx))
        self.eq = []
        for k in range(A.shape[0]):
            s, e = A.indptr[k], A.indptr[k + 1]
            self.eq.append(m.addCons(quicksum(A.data[p] * v[A.indices[p]] for p in range(s, e)) == b[k]))
        A = problem.A_in
        for k in range(A.shape[0]):
            s, e = A.indptr[k], A.indptr[k + 1]
            m.addCons(quicksum(A.data[p] * v[A.indices[p]] for p in range(s, e)) <= problem.b_in[k])
        self.epi = epi = m.addVar("cost", lb=0.0, ub=None)
        nz = np.flatnonzero(problem.P)
        m.addCons(quicksum(problem.P[k] * v[k] * v[k] for k in nz) <= epi)
        m.setObjective(epi, "minimize")
        self.model = m

    def solve(self, x0, starts=()) -> MiqpSolution:
        """Solve from ``x0``; ``starts``: full variable vectors (e.g. :meth:`HybridMpcProblem.rollout_vector`)
        handed to SCIP as start solutions."""
        m, p = self.model, self.problem
        b = p.b_eq(x0)
        m.freeTransform()
        for k in range(p.nx):
            m.chgLhs(self.eq[k], b[k])
            m.chgRhs(self.eq[k], b[k])
        t0 = time.thread_time()
        for vec in starts:
            sol = m.createSol()
            for var, val in zip(self.vars, vec):
                m.setSolVal(sol, var, float(val))
            m.setSolVal(sol, self.epi, p.cost(*p.unpack(vec)[:2]) * (1 + 1e-9) + 1e-9)
            m.addSol(sol, free=True)
        m.optimize()
        cpu = time.thread_time() - t0
        st = m.getStatus()
        nodes = int(m.getNNodes())
        bound = float(m.getDualbound()) if st in ("optimal", "timelimit", "gaplimit") else float("nan")
        if m.getNSols() == 0 or st == "infeasible":
            status = "infeasible" if st == "infeasible" else ("no_solution" if st == "timelimit" else st)
            return MiqpSolution(status, None, None, None, float("inf"), bound, cpu, nodes)
        sol = m.getBestSol()
        vals = np.array([m.getSolVal(sol, var) for var in self.vars])
        x, u, modes = p.unpack(vals)
        status = {"optimal": "optimal", "gaplimit": "optimal", "timelimit": "time_limit"}.get(st, st)
        return MiqpSolution(status, u, x, modes, p.cost(x, u), bound, cpu, nodes)


class GurobiMiqpSolver:
    """Gurobi (gurobipy) on a :class:`HybridMpcProblem`, single thread."""

    name = "gurobi"

    def __init__(self, problem: HybridMpcProblem, *, time_limit: float | None = None, gap: float = 1e-6):
        import gurobipy as gp
        from gurobipy import GRB

        self.problem, self.GRB = problem, GRB
        self.env = gp.Env(params={"OutputFlag": 0})
        m = gp.Model(env=self.env)
        m.Params.Threads = 1
        m.Params.MIPGap = gap
        if time_limit is not None:
            m.Params.TimeLimit = float(time_limit)
        n = problem.n_vars
        vtype = np.full(n, GRB.CONTINUOUS)
        vtype[problem.binary] = GRB.BINARY
        v = m.addMVar(n, lb=problem.lb, ub=problem.ub, vtype=vtype)
        self.eq = m.addMConstr(problem.A_eq, v, "=", problem.b_eq(np.zeros(problem.nx)))
        m.addMConstr(problem.A_in, v, "<", problem.b_in)
        m.setMObjective(sp.diags(problem.P).tocsr(), None, 0.0, sense=GRB.MINIMIZE)
        self.vars, self.model = v, m

    def solve(self, x0, starts=()) -> MiqpSolution:
        """Solve from ``x0``; the first of ``starts`` (full variable vectors) is Gurobi's MIP start."""
        m, p, GRB = self.model, self.problem, self.GRB
        b = p.b_eq(x0)
        for k in range(p.nx):
            self.eq[k].RHS = b[k]
        starts = list(starts)
        self.vars.Start = starts[0] if starts else np.full(p.n_vars, GRB.UNDEFINED)
        t0 = time.thread_time()
        m.optimize()
        cpu = time.thread_time() - t0
        st = m.Status
        if m.SolCount == 0:
            status = {GRB.INFEASIBLE: "infeasible", GRB.TIME_LIMIT: "no_solution"}.get(st, f"gurobi_{st}")
            return MiqpSolution(status, None, None, None, float("inf"), float("nan"), cpu, int(m.NodeCount))
        x, u, modes = p.unpack(self.vars.X)
        status = {GRB.OPTIMAL: "optimal", GRB.TIME_LIMIT: "time_limit"}.get(st, f"gurobi_{st}")
        return MiqpSolution(status, u, x, modes, p.cost(x, u), float(m.ObjBound), cpu, int(m.NodeCount))


def gurobi_fits(problem: HybridMpcProblem) -> bool:
    """Whether Gurobi's licence takes ``problem`` (the pip package's licence is size-limited: with
    gurobipy 14 the quadratic objective of the T = 40 pendulum problem is already too large)."""
    if not gurobi_available():
        return False
    import gurobipy as gp

    try:
        GurobiMiqpSolver(problem, time_limit=0.1).solve(np.zeros(problem.nx))
    except gp.GurobiError:
        return False
    return True


def make_solver(problem: HybridMpcProblem, solver: str = "auto", *, time_limit: float | None = None,
                gap: float = 1e-6):
    """``"scip"``, ``"gurobi"`` or ``"auto"`` (Gurobi when importable and its licence takes the
    problem, else SCIP)."""
    if solver not in ("auto", "scip", "gurobi"):
        raise ValueError(f"solver must be 'auto', 'scip' or 'gurobi', got {solver!r}")
    if solver == "gurobi" or (solver == "auto" and gurobi_fits(problem)):
        return GurobiMiqpSolver(problem, time_limit=time_limit, gap=gap)
    if not scip_available():
        raise ImportError("the MIQP baseline needs PySCIPOpt: pip install 'cimpc_drake[baselines]'")
    return ScipMiqpSolver(problem, time_limit=time_limit, gap=gap)


def solve_by_enumeration(problem: HybridMpcProblem, x0) -> MiqpSolution:
    """The exact optimum by brute force: one QP per mode sequence (nm^T of them), straight from
    the PWA model (no big-M), through Drake's MathematicalProgram. For small T only."""
    from pydrake.solvers import MathematicalProgram, Solve

    pwa, T, nx = problem.pwa, problem.T, problem.nx
    if problem.nm ** T > 20000:
        raise ValueError(f"enumeration of {problem.nm}^{T} mode sequences is too large; use a shorter horizon")
    x0 = np.asarray(x0, float)
    qq, qf, r = problem.weights
    best = MiqpSolution("infeasible", None, None, None, float("inf"), float("inf"), 0.0)
    t0 = time.thread_time()
    for seq in itertools.product(range(problem.nm), repeat=T):
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(T + 1, nx, "x")
        u = prog.NewContinuousVariables(T, 1, "u")
        prog.AddLinearEqualityConstraint(np.eye(nx), x0, x[0])
        for t, i in enumerate(seq):
            Aeq = np.hstack([pwa.A[i], pwa.B[i], -np.eye(nx)])
            prog.AddLinearEqualityConstraint(Aeq, -pwa.c[i], np.concatenate([x[t], u[t], x[t + 1]]))
            prog.AddLinearConstraint(pwa.H[i], np.full(len(pwa.h[i]), -np.inf), pwa.h[i],
                                     np.concatenate([x[t], u[t]]))
        for t in range(T):
            prog.AddQuadraticCost(2 * qq * np.eye(nx), np.zeros(nx), x[t], is_convex=True)
            prog.AddQuadraticCost(2 * r * np.eye(1), np.zeros(1), u[t], is_convex=True)
        prog.AddQuadraticCost(2 * qf * np.eye(nx), np.zeros(nx), x[T], is_convex=True)
        res = Solve(prog)
        if not res.is_success():
            continue
        xs, us = res.GetSolution(x), res.GetSolution(u)
        c = problem.cost(xs, us)
        if c < best.cost:
            best = MiqpSolution("optimal", us, xs, np.array(seq), c, c, 0.0)
    best.cpu_s = time.thread_time() - t0
    return best
