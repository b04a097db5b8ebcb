"""CiMpcController: contact-implicit MPC as a Drake LeafSystem (paper §IV, Algorithm 2).

Every ``time_step`` (the reference's h) a periodic unrestricted update reads
the state estimate, converts the plant-style (q, v) to the planner's state
(q − h v, q), warm-starts from the previous plan shifted by one knot
(§IV-E), runs a fixed number of Gauss-Newton iterations of the tracking
problem through the time-varying LCP (eqs. 31-37), and stores the first
input of the plan as the command (held until the next update: no direct
feedthrough).

Ports:
    input  ``state``        (2 nq) plant-style (q, v) estimate.
    input  ``contact_forces`` (nc, optional) measured normal forces; with
                            ``impact_threshold`` set they drive the contact-height
                            heuristic of eq. 38 (§IV-E): when a contact's normal
                            impulse over the last period exceeds the threshold,
                            its offset a_c becomes −φ_c(q), the planner's ground
                            is moved to where the contact is.
    output ``control``      (nu) inputs as forces/torques (plan impulse / h).
    output ``plan``         abstract: the last :class:`~cimpc_drake.planning.Plan`.
    output ``contact_offsets`` (nc) the current offsets a of eq. 38.
    output ``diagnostics``  (8): [solve time (ms), Gauss-Newton iterations,
                            plan status, LCP failures (knots), fallback (0/1),
                            knot, constraint violation, state fault (0/1)].

Faults (non-finite state, Newton failure, non-finite plan) never raise: the
controller holds a safe command — the previous plan's next input when it
has one, else the reference's feed-forward input — and says so in
``diagnostics``.
"""


import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from cimpc_drake.contact.tvlcp import TimeVaryingLcp
from cimpc_drake.planning.tracking import Plan, PlanStatus, TrackingCost, TrackingOptimizer, TrackingOptions

__all__ = ["CiMpcConfig", "CiMpcController", "AddCiMpcController", "DIAGNOSTICS"]

DIAGNOSTICS = ("solve_ms", "iterations", "plan_status", "lcp_failures", "fallback", "knot", "violation",
               "state_fault")


@dataclass
class CiMpcConfig:
    """Controller settings (loadable from YAML with pydrake's ``yaml_load_typed``).

    Attributes:
        horizon: H, knots planned.
        iterations: Gauss-Newton iterations per update.
        kappa: central-path value of the planner's LCP solves.
        q_weights, v_weights, u_weights: diagonal tracking weights, one value per
            coordinate (nq, nq, nu).
        q_ramp_power: the configuration weights of knot t (1..H) are scaled by
            (t/H)^p — deviations early in the horizon are cheap, at its end
            they are not (0: uniform).
        terminal: multiplier of the last knot's q and v weights.
        residual_tol: constraint tolerance of the optimiser.
        input_limits: (nu,) bounds on |u| as forces/torques; the planner keeps
            its inputs inside them (penalty) and the command is clipped to them.
            None: unbounded.
        impact_threshold: normal impulse (N·s over one period) above which a
            contact counts as an impact for the contact-height heuristic
            (eq. 38); None disables it (the reference code uses 0.02-0.1).
    """

    horizon: int = 10
    iterations: int = 5
    kappa: float = 2e-4
    q_weights: list[float] = field(default_factory=list)
    v_weights: list[float] = field(default_factory=list)
    u_weights: list[float] = field(default_factory=list)
    q_ramp_power: float = 0.0
    terminal: float = 1.0
    residual_tol: float = 3e-4
    impact_threshold: Optional[float] = None
    input_limits: Optional[list[float]] = None

    @classmethod
    def from_yaml(cls, source: str) -> "CiMpcConfig":
        """Load from a YAML file path or YAML text (pydrake's ``yaml_load_typed``); fields
        left out keep their defaults."""
        import os

        from pydrake.common.yaml import yaml_load_typed

        if os.path.isfile(source):
            return yaml_load_typed(schema=cls, filename=source)
        return yaml_load_typed(schema=cls, data=source)

    def cost(self, h: float) -> TrackingCost:
        u_max = None if self.input_limits is None else tuple(np.asarray(self.input_limits, float) * h)
        q = np.asarray(self.q_weights, float)
        if self.q_ramp_power:
            ramp = (np.arange(1, self.horizon + 1) / self.horizon) ** self.q_ramp_power
            q = ramp[:, None] * q[None, :]
        return TrackingCost(q=q, v=np.asarray(self.v_weights, float),
                            u=np.asarray(self.u_weights, float), terminal=self.terminal, u_max=u_max)

    def options(self) -> TrackingOptions:
        return TrackingOptions(horizon=self.horizon, iterations=self.iterations, kappa=self.kappa,
                               residual_tol=self.residual_tol)


class CiMpcController(LeafSystem):
    """Contact-implicit MPC tracking ``reference`` with the planning ``model``.

    Args:
        model: the planner's ContactModel.
        reference: :class:`~cimpc_drake.planning.Reference` (its h is the update period).
        config: :class:`CiMpcConfig`.
        start_knot: knot of the reference at simulation time 0.
    """

    def __init__(self, model, reference, config: CiMpcConfig, *, start_knot: int = 0):
        super().__init__()
        nq, nu = model.nq, model.nu
        for name, w, n in (("q_weights", config.q_weights, nq), ("v_weights", config.v_weights, nq),
                           ("u_weights", config.u_weights, nu)):
            shape = np.shape(w)
            if shape != (n,):
                raise ValueError(f"config.{name} must have {n} entries, got shape {shape}")
        if config.input_limits is not None:
            lim = np.asarray(config.input_limits, dtype=float)
            if lim.shape != (nu,) or not np.all(lim > 0):
                raise ValueError(f"config.input_limits must be {nu} positive numbers, got {config.input_limits!r}")
        self.model, self.reference, self.config = model, reference, config
        self.h = reference.h
        self.start_knot = int(start_knot)
        self.tvlcp = TimeVaryingLcp(model, reference.q, reference.h, stride=reference.stride)
        self.optimizer = TrackingOptimizer(self.tvlcp, reference, config.cost(reference.h), config.options())
        self._u_limit = None if config.input_limits is None else np.asarray(config.input_limits, float)
        self.nq, self.nu = nq, nu
        self.state_port = self.DeclareVectorInputPort("state", 2 * nq)
        self.contact_forces_port = self.DeclareVectorInputPort("contact_forces", model.nc)
        self._offsets = self.DeclareDiscreteState(model.nc)
        u0 = reference.u_at(self.start_knot) / self.h
        self._u = self.DeclareDiscreteState(BasicVector(u0))
        self._diag = self.DeclareDiscreteState(len(DIAGNOSTICS))
        self._plan = self.DeclareAbstractState(AbstractValue.Make(None))
        self.control_port = self.DeclareStateOutputPort("control", self._u)
        self.diagnostics_port = self.DeclareStateOutputPort("diagnostics", self._diag)
        self.contact_offsets_port = self.DeclareStateOutputPort("contact_offsets", self._offsets)
        self.plan_port = self.DeclareAbstractOutputPort(
            "plan", lambda: AbstractValue.Make(None), self.CalcPlan,
            prerequisites_of_calc={self.abstract_state_ticket(self._plan)})
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.h, 0.0, self.Update)
        self.solve_times: list[float] = []  # wall-clock seconds per update (for summaries)
        # per update: Plan.timing (seconds by part) plus "update" (wall clock) and
        # "update_cpu" (this thread's CPU time: what the update costs without preemption)
        self.timings: list[dict] = []

    def knot_at(self, t: float) -> int:
        return self.start_knot + int(round(t / self.h))

    def Update(self, context, state) -> None:
        t0, c0 = time.perf_counter(), time.thread_time()
        x = self.state_port.Eval(context)
        knot = self.knot_at(context.get_time())
        prev: Plan | None = context.get_abstract_state(self._plan).get_value()
        nq = self.nq
        q, v = x[:nq], x[nq:]
        fault = not np.all(np.isfinite(x))
        offsets = context.get_discrete_state(self._offsets).get_value().copy()
        if not fault and self.config.impact_threshold is not None and self.contact_forces_port.HasValue(context):
            impulse = self.contact_forces_port.Eval(context) * self.h
            hit = np.isfinite(impulse) & (impulse > self.config.impact_threshold)
            if hit.any():  # eq. 38: the planner's surface moves to where the contact is now
                phi = self.model.evaluate(q).phi
                offsets[hit] = -phi[hit]
        plan = None
        if not fault:
            warm = None
            if prev is not None and prev.t0 == knot - 1:
                warm = self.optimizer.shift(prev)
            try:
                plan = self.optimizer.solve(knot, q - self.h * v, q, warm, contact_offsets=offsets)
            except (ValueError, FloatingPointError, np.linalg.LinAlgError):
                plan = None
        ok = plan is not None and np.all(np.isfinite(plan.u)) and plan.status != PlanStatus.NEWTON_FAILURE
        if ok:
            u = plan.u[0] / self.h
            fallback = 0.0
        else:  # safe command: previous plan's next input, else the reference's feed-forward
            if prev is not None and prev.t0 == knot - 1 and prev.horizon > 1:
                u = prev.u[1] / self.h
            else:
                u = self.reference.u_at(knot) / self.h
            fallback = 1.0
        if self._u_limit is not None:
            u = np.clip(u, -self._u_limit, self._u_limit)
        dt = time.perf_counter() - t0
        self.solve_times.append(dt)
        self.timings.append({**(plan.timing if plan is not None else {}), "update": dt,
                             "update_cpu": time.thread_time() - c0})
        state.get_mutable_discrete_state(self._u).SetFromVector(u)
        diag = [dt * 1e3, plan.iterations if plan else 0, int(plan.status) if plan else int(PlanStatus.NEWTON_FAILURE),
                plan.lcp_failures if plan else 0, fallback, knot, plan.violation if plan else np.inf, float(fault)]
        diag = np.nan_to_num(np.array(diag, dtype=float), posinf=1e300)
        state.get_mutable_discrete_state(self._diag).SetFromVector(diag)
        state.get_mutable_discrete_state(self._offsets).SetFromVector(offsets)
        state.get_mutable_abstract_state(self._plan).set_value(plan if ok else prev)

    def CalcPlan(self, context, output) -> None:
        output.set_value(context.get_abstract_state(self._plan).get_value())


def AddCiMpcController(builder, model, reference, config: CiMpcConfig, **kwargs) -> CiMpcController:
    """Add a :class:`CiMpcController` to ``builder`` and return it."""
    ctrl = builder.AddSystem(CiMpcController(model, reference, config, **kwargs))
    ctrl.set_name("cimpc_controller")
    return ctrl
