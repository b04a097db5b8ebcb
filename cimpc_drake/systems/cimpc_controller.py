"""CiMpcController: contact-implicit MPC as a Drake LeafSystem (paper §IV, Algorithm 2).

Every update period (``config.update_period``; default the reference's h, one
update per knot; a divisor h/n runs n updates per knot on the reference at the
update's fractional time, :mod:`cimpc_drake.planning.phases`, as the Go1's 100 Hz
policy on h = 0.05 s, Table V) a periodic unrestricted update reads
the state estimate, converts the plant-style (q, v) to the planner's state
(q − h v, q), warm-starts from the previous plan shifted by one knot
(§IV-E; by the elapsed fraction of a knot between knots), runs a fixed
number of Gauss-Newton iterations of the tracking problem through the
time-varying LCP (eqs. 31-37), and stores the first input of the plan as
the command (held until the next update: no direct feedthrough).

Ports:
    input  ``state``        (2 nq) plant-style (q, v) estimate.
    input  ``contact_forces`` (nc, optional) measured normal contact forces (N),
                            one per contact in the robot's contact order: the
                            ``force_port`` of both plants' helpers
                            (``SimulatedRobot``: the LcpSimulator's
                            ``normal_forces``, the MultibodyPlant's
                            ContactForceReporter); with
                            ``impact_threshold`` set they drive the contact-height
                            heuristic of eq. 38 (§IV-E): when a contact's normal
                            impulse over the last period exceeds the threshold,
                            its offset a_c becomes −φ_c(q), the planner's ground
                            is moved to where the contact is.
    output ``control``      (nu) inputs as forces/torques (plan impulse / h).
    output ``plan``         abstract: the last :class:`~cimpc_drake.planning.Plan` (its
                            ``start_time`` is the simulation time it was planned from;
                            its knots are ``start_time + i·h``).
    output ``contact_offsets`` (nc) the current offsets a of eq. 38.
    output ``diagnostics``  (12) named by :data:`DIAGNOSTICS` (read them with
                            :func:`diagnostic` or the :data:`Diagnostics` namedview):
                            solve time (ms, wall clock), Gauss-Newton iterations,
                            plan status, LCP failures (knots), fallback (0/1),
                            knot, constraint violation, state fault (0/1), the
                            update's thread CPU time (ms) and its split: batched
                            LCP solves, implicit derivatives, KKT (ms).

All the controller's memory (command, plan and warm start, contact offsets,
diagnostics and timing records of the last update) is context state: one
diagram can run several contexts (Monte Carlo batches, resets) independently.
Logging ``diagnostics`` once per period gives the per-update timing records.

Faults (non-finite state, Newton failure, non-finite plan) never raise: the
controller holds a safe command — the previous plan's next input when it
has one, else the reference's feed-forward input — and says so in
``diagnostics``.
"""


import math
import time

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from cimpc_drake.planning.config import CiMpcConfig
from cimpc_drake.planning.linearization import EXPANSIONS, time_varying_lcp
from cimpc_drake.planning.phases import phase_count, phase_references, shift_fraction
from cimpc_drake.planning.tracking import Plan, PlanStatus, TrackingOptimizer

__all__ = ["CiMpcConfig", "CiMpcController", "AddCiMpcController", "DIAGNOSTICS", "Diagnostics", "diagnostic"]

#: names of the ``diagnostics`` output entries, in order
DIAGNOSTICS = ("solve_ms", "iterations", "plan_status", "lcp_failures", "fallback", "knot", "violation",
               "state_fault", "cpu_ms", "lcp_solve_ms", "derivatives_ms", "kkt_ms")
#: named view of one diagnostics vector (``Diagnostics(vec).solve_ms``)
Diagnostics = namedview("CiMpcDiagnostics", DIAGNOSTICS)
_INDEX = {name: i for i, name in enumerate(DIAGNOSTICS)}


def diagnostic(data, name: str) -> np.ndarray:
    """Entry ``name`` of diagnostics ``data`` ((n, 12) logged rows or one (12,) vector)."""
    try:
        i = DIAGNOSTICS.index(name)
    except ValueError:
        raise ValueError(f"name: unknown diagnostic {name!r}; known: {', '.join(DIAGNOSTICS)}") from None
    return np.asarray(data)[..., i]


class CiMpcController(LeafSystem):
    """Contact-implicit MPC tracking ``reference`` with the planning ``model``.

    Args:
        model: the planner's ContactModel.
        reference: :class:`~cimpc_drake.planning.Reference` (its h is the model step and, unless
            ``config.update_period`` says otherwise, the update period).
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
        if config.expansion not in EXPANSIONS:
            raise ValueError(f"config.expansion must be one of {EXPANSIONS}, got {config.expansion!r}")
        fs = config.friction_scale
        if isinstance(fs, bool) or not isinstance(fs, (int, float)) or not (0.0 < fs <= 1.0):
            raise ValueError(f"config.friction_scale must be in (0, 1], got {fs!r}")
        self._error_cap = None  # config.track_error_max (issue 20): the caps, inf where none
        if getattr(config, "track_error_max", None) is not None:
            try:
                cap = np.asarray(config.track_error_max, dtype=float)
            except (TypeError, ValueError):
                cap = np.empty(0)  # not numbers: the error below names the field
            if cap.shape != (nq,) or np.any(np.isnan(cap)) or np.any(cap <= 0):
                raise ValueError(f"config.track_error_max must be {nq} positive numbers (inf: uncapped), "
                                 f"got {config.track_error_max!r}")
            self._error_cap = cap
        if not isinstance(config.joint_limits, bool):
            raise ValueError(f"config.joint_limits must be a bool, got {config.joint_limits!r}")
        if config.joint_limits and hasattr(model, "with_joint_limits"):  # the plant's stops in the plan
            model = model.with_joint_limits()
        self.model, self.reference, self.config = model, reference, config
        self.h = reference.h
        self.start_knot = int(start_knot)
        try:
            self.n_phases = phase_count(self.h, getattr(config, "update_period", None))
        except ValueError as exc:
            raise ValueError(f"config.{exc}") from None
        self.period = self.h / self.n_phases  # the update period (s)
        # eqs. 19-21 about the reference's (q̄, ū, γ̄, β̄) (config.expansion)
        self.tvlcp = time_varying_lcp(model, reference, expansion=config.expansion,
                                      **({} if fs == 1.0 else {"friction": fs * model.friction}))
        self.optimizer = TrackingOptimizer(self.tvlcp, reference, config.cost(reference.h), config.options())
        # one pre-factorised time-varying LCP per phase j/n of a knot (phase 0: the reference's own)
        self.optimizers = [self.optimizer] + [
            TrackingOptimizer(time_varying_lcp(model, r, expansion=config.expansion,
                                               **({} if fs == 1.0 else {"friction": fs * model.friction})),
                              r, config.cost(reference.h), config.options())
            for r in phase_references(reference, self.n_phases)[1:]]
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
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self.Update)

    def knot_at(self, t: float) -> int:
        """The reference knot of the update at time t (the one at or before t)."""
        return self.update_at(t) // self.n_phases

    def update_at(self, t: float) -> int:
        """The absolute update index at time t, counted in update periods from the reference's
        knot 0 (knot = index // n, phase = index % n)."""
        return self.start_knot * self.n_phases + int(round(t / self.period))

    def Update(self, context, state) -> None:
        """The periodic update: warm-started Gauss-Newton iterations of the tracking problem
        (eqs. 31-37) from the state estimate; stores the plan, command and diagnostics."""
        t0, c0 = time.perf_counter(), time.thread_time()
        x = self.state_port.Eval(context)
        n = self.n_phases
        s = self.update_at(context.get_time())
        knot, phase = divmod(s, n)  # n = 1: the knot, phase 0
        opt = self.optimizers[phase]
        prev: Plan | None = context.get_abstract_state(self._plan).get_value()
        if n == 1:
            follows = prev is not None and prev.t0 == knot - 1
        else:  # the previous plan was made one period ago
            follows = prev is not None and np.isfinite(prev.start_time) and self.update_at(prev.start_time) == s - 1
        nq = self.nq
        q, v = x[:nq], x[nq:]
        fault = not (math.isfinite(x.sum()) or np.isfinite(x).all())  # a finite sum: all finite (one call)
        offsets = context.get_discrete_state(self._offsets).get_value().copy()
        if not fault and self.config.impact_threshold is not None and self.contact_forces_port.HasValue(context):
            impulse = self.contact_forces_port.Eval(context) * self.period
            hit = np.isfinite(impulse) & (impulse > self.config.impact_threshold)
            if hit.any():  # eq. 38: the planner's surface moves to where the contact is now
                phi = self.model.gaps(q) if hasattr(self.model, "gaps") else self.model.evaluate(q).phi
                offsets[hit] = -phi[hit]
        plan = None
        if not fault:
            warm = None
            if follows:
                warm = opt.shift(prev) if n == 1 else self._shift_phased(prev, (s - 1) % n, knot)
            shift = self._target_shift(opt, knot, q)
            if shift is not None and warm is not None:
                warm.q[-1] += shift  # the tail knot the shift appended from the reference
            try:
                plan = opt.solve(knot, q - self.h * v, q, warm, contact_offsets=offsets,
                                 **({} if shift is None else {"target_shift": shift}))
            except (ValueError, FloatingPointError, np.linalg.LinAlgError):
                plan = None
        ok = (plan is not None and (math.isfinite(plan.u.sum()) or bool(np.isfinite(plan.u).all()))
              and plan.status != PlanStatus.NEWTON_FAILURE)
        if ok:
            u = plan.u[0] / self.h
            fallback = 0.0
        else:  # safe command: previous plan's input at this time, else the reference's feed-forward
            if follows and prev.horizon > 1:
                u = (prev.u[1] if n == 1 else (1.0 - 1.0 / n) * prev.u[0] + prev.u[1] / n) / self.h
            else:
                u = opt.ref.u_at(knot) / self.h
            fallback = 1.0
        if self._u_limit is not None:
            u = np.clip(u, -self._u_limit, self._u_limit)
        state.get_mutable_discrete_state(self._u).SetFromVector(u)
        timing = plan.timing if plan is not None else {}
        vec = np.zeros(len(DIAGNOSTICS))
        i = _INDEX
        vec[i["iterations"]] = plan.iterations if plan else 0
        vec[i["plan_status"]] = int(plan.status) if plan else int(PlanStatus.NEWTON_FAILURE)
        vec[i["lcp_failures"]] = plan.lcp_failures if plan else 0
        vec[i["fallback"]], vec[i["knot"]], vec[i["state_fault"]] = fallback, knot + phase / n, float(fault)
        vec[i["violation"]] = plan.violation if plan else np.inf
        vec[i["lcp_solve_ms"]] = 1e3 * timing.get("lcp_solve", 0.0)
        vec[i["derivatives_ms"]] = 1e3 * timing.get("derivatives", 0.0)
        vec[i["kkt_ms"]] = 1e3 * timing.get("kkt", 0.0)
        vec[i["solve_ms"]] = 1e3 * (time.perf_counter() - t0)
        vec[i["cpu_ms"]] = 1e3 * (time.thread_time() - c0)
        if not math.isfinite(vec.sum()):  # nan_to_num leaves finite entries alone (an overflowing sum too)
            vec = np.nan_to_num(vec, posinf=1e300)
        state.get_mutable_discrete_state(self._diag).SetFromVector(vec)
        state.get_mutable_discrete_state(self._offsets).SetFromVector(offsets)
        if ok:
            plan.start_time = context.get_time()
        state.get_mutable_abstract_state(self._plan).set_value(plan if ok else prev)

    def _target_shift(self, opt, knot: int, q: np.ndarray) -> np.ndarray | None:
        """config.track_error_max: the shift of the reference that caps the error q − q̄ of the
        state's knot (None: no caps, or all errors within them)."""
        if self._error_cap is None:
            return None
        err = q - opt.ref.q_at(knot + 1)
        shift = err - np.clip(err, -self._error_cap, self._error_cap)
        return shift if np.any(shift) else None

    def _shift_phased(self, prev: Plan, phase_prev: int, knot: int) -> Plan:
        """Warm start of an update one period after ``prev`` (planned at phase ``phase_prev``):
        its knots moved 1/n of a step later (§IV-E's shift, fractional), the tail from the
        reference of ``prev``'s phase."""
        a = 1.0 / self.n_phases
        ref = self.optimizers[phase_prev].ref
        H = prev.horizon
        q = shift_fraction(prev.q, a, ref.q_at(prev.t0 + H + 2))
        u = shift_fraction(prev.u, a, ref.u_at(prev.t0 + H))
        if prev._lcp_w is not None:  # one (H, N) LCP point: γ, β and the warm start are its views
            return self.optimizer.warm_plan(knot, q, u, shift_fraction(prev._lcp_w, a, prev._lcp_w[-1]))
        g = shift_fraction(prev.gamma, a, prev.gamma[-1])
        b = shift_fraction(prev.beta, a, prev.beta[-1])
        warm = None
        if prev._lcp_warm is not None:
            warm = tuple(shift_fraction(w, a, w[-1]) for w in prev._lcp_warm)
        return Plan(knot, q, u, g, b, _lcp_warm=warm)

    def CalcPlan(self, context, output) -> None:
        """The last update's plan (``Plan``)."""
        output.set_value(context.get_abstract_state(self._plan).get_value())


def AddCiMpcController(builder, model, reference, config: CiMpcConfig, *, name: str = "cimpc_controller",
                       **kwargs) -> CiMpcController:
    """Add a :class:`CiMpcController` called ``name`` to ``builder`` and return it (give each
    controller of one diagram its own name)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    ctrl = builder.AddSystem(CiMpcController(model, reference, config, **kwargs))
    ctrl.set_name(name)
    return ctrl
