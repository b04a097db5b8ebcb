"""PlanLatency: a plan made at t becomes visible at t + delay, as on a real computer (issue 13 §5).

In simulation the CI-MPC update computes its plan in zero simulated time. On the
robot the plan of the state at t is ready only after the solve: the low-level
loop sees it at t + solve time. :class:`PlanLatency` sits between a planner's
``plan`` output and the low-level controller and releases each plan ``delay``
after its time stamp:

* ``latency = "off"``: no system (:func:`AddPlanLatency` returns the planner's port);
* ``latency = <seconds>``: a fixed delay;
* ``latency = "measured"``: the solve time the planner measured for that plan
  (CiMpcController's ``diagnostics`` entry ``solve_ms``, wall clock).

Plans are released in order (a plan is never released before an older one:
one solver thread), at the first tick of ``period`` (the receiving loop's rate)
strictly after t + delay: with a delay of 0 the loop sees a plan made at t at its
next tick, as it does with no latency system, so a delay d adds exactly d (a
multiple of the tick) to the age of every plan the loop uses. The plan's stamp is read by ``time_of`` (default its
``time`` attribute: :class:`~cimpc_drake.systems.force_plan.ForcePlan`).

Ports:
    input  ``plan``        abstract, a time-stamped plan (or None).
    input  ``diagnostics`` (12, only in the measured mode) the planner's diagnostics.
    output ``plan``        abstract, the newest released plan (None before the first).
    output ``latency``     (2) [delay given to the newest plan received (s), delay of the
                           plan released last (s)]; −1 before any.
"""


import math
from dataclasses import dataclass
from typing import Union

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from cimpc_drake.systems.cimpc_controller import DIAGNOSTICS

__all__ = ["LatencyConfig", "PlanLatency", "AddPlanLatency", "parse_latency", "LATENCY_MODES"]

LATENCY_MODES = ("off", "measured")
_SOLVE_MS = DIAGNOSTICS.index("solve_ms")
_EPS = 1e-7


def parse_latency(value) -> str | float:
    """``"off"``, ``"measured"`` or a delay in seconds (a number >= 0 or a numeric string; YAML's
    ``off`` / ``false`` mean "off"). ValueError naming ``latency`` otherwise."""
    if value is False or value is None:
        return "off"
    if isinstance(value, str):
        s = value.strip().lower()
        if s in LATENCY_MODES:
            return s
        try:
            value = float(s)
        except ValueError:
            raise ValueError(f"latency must be 'off', 'measured' or a delay in seconds >= 0, got {value!r}") from None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"latency must be 'off', 'measured' or a delay in seconds >= 0, got {value!r}")
    x = float(value)
    if not math.isfinite(x) or x < 0.0 or x > 1.0:
        raise ValueError(f"latency must be 'off', 'measured' or a delay in seconds in [0, 1], got {value!r}")
    return x


@dataclass
class LatencyConfig:
    """Latency mode (loadable from YAML with pydrake's ``yaml_load_typed``).

    Attributes:
        latency: ``"off"``, ``"measured"`` or a fixed delay in seconds (:func:`parse_latency`).
        period: tick of the loop receiving the plans (s): a plan is released at the first
            tick at or after its release time.
    """

    latency: Union[str, float, int, bool] = "off"
    period: float = 0.001

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Check every field; ValueError naming the field."""
        self.mode  # noqa: B018 - parses, raises naming the field
        p = self.period
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not math.isfinite(p) or not 0 < p <= 0.1:
            raise ValueError(f"period must be in (0, 0.1] s, got {p!r}")

    @property
    def mode(self) -> str | float:
        """The parsed latency: "off", "measured" or seconds."""
        return parse_latency(self.latency)


class _Queue:
    """Plans waiting for release and the one released, with their release times (immutable)."""

    __slots__ = ("pending", "released", "released_age", "last_stamp", "last_release", "last_delay")

    def __init__(self, pending=(), released=None, released_age=-1.0, last_stamp=-math.inf, last_release=-math.inf,
                 last_delay=-1.0):
        self.pending, self.released, self.released_age = tuple(pending), released, released_age
        self.last_stamp, self.last_release, self.last_delay = last_stamp, last_release, last_delay

    def __deepcopy__(self, memo):
        return self

    def visible(self, t: float):
        """(plan, age at release) of the newest plan released by time ``t``."""
        plan, age = self.released, self.released_age
        for release, stamp, p in self.pending:
            if release < t - _EPS:
                plan, age = p, release - stamp
        return plan, age


class PlanLatency(LeafSystem):
    """Delays time-stamped plans (module docstring).

    Args:
        latency: ``"measured"`` or a delay in seconds (``"off"`` needs no system).
        period: the receiving loop's tick (s).
        time_of: callable plan -> its time stamp (s).
    """

    def __init__(self, latency, *, period: float = 0.001, time_of=None):
        super().__init__()
        cfg = LatencyConfig(latency=latency, period=period)
        mode = cfg.mode
        if mode == "off":
            raise ValueError("latency: 'off' needs no PlanLatency (AddPlanLatency returns the planner's port)")
        if time_of is not None and not callable(time_of):
            raise TypeError("time_of must be a callable plan -> time stamp (s)")
        self.mode, self.period = mode, float(cfg.period)
        self._time_of = time_of if time_of is not None else (lambda plan: plan.time)
        self.plan_in_port = self.DeclareAbstractInputPort("plan", AbstractValue.Make(None))
        self.diagnostics_port = self.DeclareVectorInputPort("diagnostics", len(DIAGNOSTICS))
        self._queue = self.DeclareAbstractState(AbstractValue.Make(_Queue()))
        self._info = self.DeclareDiscreteState(BasicVector(np.array([-1.0, -1.0])))
        self.plan_port = self.DeclareAbstractOutputPort(
            "plan", lambda: AbstractValue.Make(None), self.CalcPlan,
            prerequisites_of_calc={self.abstract_state_ticket(self._queue), self.time_ticket(),
                                   self.input_port_ticket(self.plan_in_port.get_index()),
                                   self.input_port_ticket(self.diagnostics_port.get_index())})
        self.latency_port = self.DeclareStateOutputPort("latency", self._info)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self.Update)

    def _delay(self, context) -> float:
        if self.mode != "measured":
            return float(self.mode)
        if not self.diagnostics_port.HasValue(context):
            raise RuntimeError("PlanLatency: the measured mode needs its diagnostics input connected")
        ms = float(self.diagnostics_port.Eval(context)[_SOLVE_MS])
        return ms / 1e3 if math.isfinite(ms) and ms > 0.0 else 0.0

    def _arrival(self, context, q: _Queue):
        """(release, stamp, plan, delay) of a new plan on the input (one not queued yet), or None."""
        plan = self.plan_in_port.Eval(context) if self.plan_in_port.HasValue(context) else None
        if plan is None:
            return None
        stamp = float(self._time_of(plan))
        if not stamp > q.last_stamp + _EPS:
            return None
        delay = self._delay(context)
        return max(stamp + delay, q.last_release), stamp, plan, delay

    def Update(self, context, state) -> None:
        """The periodic update: queues a newly arrived plan and releases those whose delay has passed."""
        t = context.get_time()
        q: _Queue = context.get_abstract_state(self._queue).get_value()
        pending = list(q.pending)
        last_stamp, last_release, last_delay = q.last_stamp, q.last_release, q.last_delay
        new = self._arrival(context, q)
        if new is not None:
            release, last_stamp, plan, last_delay = new
            pending.append((release, last_stamp, plan))
            last_release = release
        released, age = q.released, q.released_age
        keep = []
        for item in pending:
            if item[0] < t - _EPS:
                released, age = item[2], item[0] - item[1]
            else:
                keep.append(item)
        state.get_mutable_abstract_state(self._queue).set_value(
            _Queue(keep, released, age, last_stamp, last_release, last_delay))
        state.get_mutable_discrete_state(self._info).SetFromVector([last_delay, age])

    def CalcPlan(self, context, output) -> None:
        """The newest plan released strictly before now: queued ones, or one arriving now
        whose release time has passed (a delay shorter than a tick)."""
        t = context.get_time()
        q: _Queue = context.get_abstract_state(self._queue).get_value()
        plan, _ = q.visible(t)
        new = self._arrival(context, q)
        if new is not None and new[0] < t - _EPS:
            plan = new[2]
        output.set_value(plan)


def AddPlanLatency(builder, plan_port, config: LatencyConfig | str | float, *, diagnostics_port=None,
                   time_of=None, name: str = "plan_latency"):
    """Insert the latency ``config`` (a :class:`LatencyConfig` or a latency value) after
    ``plan_port`` (an output port); return the output port the low-level controller reads:
    ``plan_port`` itself when the latency is off, else the new :class:`PlanLatency`'s ``plan``
    (its system: ``port.get_system()``). The measured mode needs ``diagnostics_port`` (the
    planner's ``diagnostics`` output)."""
    cfg = config if isinstance(config, LatencyConfig) else LatencyConfig(latency=config)
    cfg.validate()
    mode = cfg.mode
    if mode == "off":
        return plan_port
    if mode == "measured" and diagnostics_port is None:
        raise ValueError("diagnostics_port: latency 'measured' needs the planner's diagnostics output")
    sys_ = builder.AddSystem(PlanLatency(mode, period=cfg.period, time_of=time_of))
    sys_.set_name(name)
    builder.Connect(plan_port, sys_.plan_in_port)
    if diagnostics_port is not None and mode == "measured":
        builder.Connect(diagnostics_port, sys_.diagnostics_port)
    return sys_.plan_port
