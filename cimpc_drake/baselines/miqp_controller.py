"""The MIQP hybrid MPC and the PWA pendulum as Drake systems (paper §V-B, Table I).

:class:`PwaPendulumSimulator` is the plant of the comparison: the discrete PWA map
itself (the mode picked by the state), stepping at dt, with the torque disturbance
added to the command. :class:`MiqpController` solves the big-M MIQP of
:mod:`.miqp` from the measured state and outputs the first input of the plan.

Timing: the controller's ``control`` output depends directly on ``state`` and is
cached on it (one MIQP per new state), so the simulator's update at t_k applies the
plan computed from x(t_k) — the discrete-time loop u_k = π(x_k) of the reference code,
with no added delay; the planning time is reported, not simulated.
"""


import copy
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from .miqp import HybridMpcProblem, MiqpSolution, make_solver
from .pwa_pendulum import PendulumWallsParams, PwaPendulum

__all__ = ["MiqpConfig", "MiqpController", "PwaPendulumSimulator", "AddMiqpController", "PLAN_STATUS"]

#: diagnostics entries (CiMpcController's DIAGNOSTICS layout, cpu_ms at 8)
N_DIAGNOSTICS = 12
#: diagnostics plan_status codes
PLAN_STATUS = {"optimal": 0, "time_limit": 1, "previous_plan": 2, "zero": 3}


@dataclass
class MiqpConfig:
    """Settings of the MIQP policy (loadable from YAML with pydrake's ``yaml_load_typed``).

    Attributes:
        horizon: T; q, q_final, r: the weights Q, Q_f, R (times identity); big_m: M.
        solver: "auto" (Gurobi when its licence takes the problem, else SCIP), "scip", "gurobi".
        time_limit: CPU seconds per solve (default 1 s; None: to optimality, the relative gap ``gap``).
        warm_start: hand the solver start solutions: the previous plan's inputs shifted by one
            step and the zero input, each rolled out through the PWA map from the measured state
            (kept when they stay in the modes' domains; cf. the paper's ref. [50]).
    """

    horizon: int = 40
    q: float = 1.0
    q_final: float = 50.0
    r: float = 1.0
    big_m: float = 1e3
    solver: str = "scip"
    time_limit: float | None = 1.0
    gap: float = 1e-6
    warm_start: bool = True


class PwaPendulumSimulator(LeafSystem):
    """The PWA pendulum stepping at dt: x⁺ = A_i x + B_i (u + w) + c_i, i the mode of x.

    Ports: input ``u`` (1) command torque, input ``disturbance`` (1, optional) torque added to u;
    output ``state`` (θ, θ̇), output ``contact_forces`` (2) the left and right wall forces
    k max(0, ∓lθ − d) (N), output ``mode`` (1).
    """

    def __init__(self, pwa: PwaPendulum, x0=(0.0, 0.0)):
        super().__init__()
        self.pwa = pwa
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (2,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be a finite (theta, theta_dot), got {x0!r}")
        self._x = self.DeclareDiscreteState(x0)
        self.u_port = self.DeclareVectorInputPort("u", 1)
        self.disturbance_port = self.DeclareVectorInputPort("disturbance", 1)
        self.DeclarePeriodicDiscreteUpdateEvent(pwa.params.dt, 0.0, self.Update)
        self.state_port = self.DeclareStateOutputPort("state", self._x)
        self.contact_forces_port = self.DeclareVectorOutputPort(
            "contact_forces", 2, self.CalcForces, prerequisites_of_calc={self.xd_ticket()})
        self.mode_port = self.DeclareVectorOutputPort(
            "mode", 1, lambda c, o: o.SetAtIndex(0, pwa.mode(c.get_discrete_state(self._x).get_value())),
            prerequisites_of_calc={self.xd_ticket()})

    def Update(self, context, discrete_state):
        """One step of the PWA map at dt with the command plus the disturbance (if connected)."""
        x = context.get_discrete_state(self._x).get_value()
        u = float(self.u_port.Eval(context)[0])
        if self.disturbance_port.HasValue(context):
            u += float(self.disturbance_port.Eval(context)[0])
        discrete_state.get_mutable_vector(self._x).SetFromVector(self.pwa.step(x, u))

    def CalcForces(self, context, out):
        """Wall contact forces (N) of the tip: (left wall, right wall), stiffness times penetration."""
        p = self.pwa.params
        tip = float(context.get_discrete_state(self._x).get_value()[0]) * p.length
        out.SetFromVector([p.stiffness * max(0.0, -tip - p.wall), p.stiffness * max(0.0, tip - p.wall)])


class MiqpController(LeafSystem):
    """Hybrid MPC by MIQP (big-M, :class:`~.miqp.HybridMpcProblem`) of the PWA pendulum.

    Ports: input ``state`` (θ, θ̇); output ``control`` (1) the plan's first torque
    (when the solve ends without a plan: the previous plan's next input, else 0);
    output ``diagnostics`` (12) with CiMpcController's layout:
    [solve_ms (thread CPU), nodes, plan_status (see PLAN_STATUS), 0, fallback (0/1),
    step, relative gap, state fault (0/1), cpu_ms, 0, 0, 0].
    ``solve_times`` (s) and ``solutions`` collect every solve.
    """

    def __init__(self, pwa: PwaPendulum, config: MiqpConfig | None = None):
        super().__init__()
        cfg = MiqpConfig() if config is None else config
        if not isinstance(cfg, MiqpConfig):
            raise TypeError(f"config must be MiqpConfig, got {type(cfg).__name__}")
        if cfg.time_limit is not None and not (np.isfinite(cfg.time_limit) and cfg.time_limit > 0):
            raise ValueError(f"time_limit must be positive or None, got {cfg.time_limit!r}")
        self.config, self.pwa = cfg, pwa
        self.h = pwa.params.dt  # update period (s)
        self.problem = HybridMpcProblem(pwa, cfg.horizon, q=cfg.q, q_final=cfg.q_final, r=cfg.r,
                                        big_m=cfg.big_m)
        self.solver = make_solver(self.problem, cfg.solver, time_limit=cfg.time_limit, gap=cfg.gap)
        self.solve_times: list[float] = []
        self.timings: list[dict] = []
        self.solutions: list[MiqpSolution] = []
        self._previous: list = [None, 0]  # (plan, steps since it was made)
        self.state_port = self.DeclareVectorInputPort("state", 2)
        model_value = AbstractValue.Make((0.0, np.zeros(N_DIAGNOSTICS)))
        self._plan = self.DeclareCacheEntry(
            "plan", ValueProducer(allocate=model_value.Clone, calc=self.CalcPlan),
            prerequisites_of_calc={self.input_port_ticket(self.state_port.get_index())})
        self.control_port = self.DeclareVectorOutputPort(
            "control", 1, lambda c, o: o.SetAtIndex(0, self._plan.Eval(c)[0]),
            prerequisites_of_calc={self._plan.ticket()})
        self.diagnostics_port = self.DeclareVectorOutputPort(
            "diagnostics", BasicVector(N_DIAGNOSTICS), lambda c, o: o.SetFromVector(self._plan.Eval(c)[1]),
            prerequisites_of_calc={self._plan.ticket()})

    def CalcPlan(self, context, value):
        """Solve the MIQP from the measured state: (first input, diagnostics) of the plan."""
        x = np.asarray(self.state_port.Eval(context), dtype=float)
        step = int(round(context.get_time() / self.pwa.params.dt))
        diag = np.zeros(N_DIAGNOSTICS)
        diag[5] = step
        if not np.all(np.isfinite(x)):
            diag[2], diag[4], diag[7] = PLAN_STATUS["zero"], 1.0, 1.0
            value.set_value((0.0, diag))
            return
        starts = []
        if self.config.warm_start:
            prev = self._previous[0]
            T = self.problem.T
            candidates = [np.zeros(T)]
            if prev is not None:
                age = self._previous[1] + 1
                candidates.insert(0, np.concatenate([prev.u[age:, 0], np.zeros(min(age, T))])[:T])
            starts = [v for v in (self.problem.rollout_vector(x, u) for u in candidates) if v is not None]
        sol = self.solver.solve(x, starts)
        self.solve_times.append(sol.cpu_s)
        self.solutions.append(sol)
        self.timings.append({"update": sol.cpu_s})
        diag[0], diag[1], diag[8] = 1e3 * sol.cpu_s, sol.nodes, 1e3 * sol.cpu_s
        if sol.has_plan:
            self._previous = [sol, 0]
            u = float(sol.u[0, 0])
            diag[2] = PLAN_STATUS["optimal"] if sol.status == "optimal" else PLAN_STATUS["time_limit"]
            diag[6] = sol.gap
        else:
            prev, age = self._previous
            age += 1
            self._previous[1] = age
            if prev is not None and age < prev.u.shape[0]:
                u, diag[2] = float(prev.u[age, 0]), PLAN_STATUS["previous_plan"]
            else:
                u, diag[2] = 0.0, PLAN_STATUS["zero"]
            diag[4], diag[6] = 1.0, np.inf
        value.set_value((u, diag))


def AddMiqpController(builder, params: PendulumWallsParams | None = None, config: MiqpConfig | None = None):
    """Add a :class:`MiqpController` for the pendulum of ``params``; returns it."""
    pwa = PwaPendulum(copy.deepcopy(params) if params is not None else None)
    return builder.AddSystem(MiqpController(pwa, config))
