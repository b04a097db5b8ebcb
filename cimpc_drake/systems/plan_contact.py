"""PlanStanceSchedule: the plan's contact schedule as the estimator's ``contact`` input (issue 13 §2).

The legged Kalman filter (:mod:`.legged_estimator`) holds stance feet still and lets swing feet
follow the leg kinematics; which feet are in stance it takes from its ``contact`` input when
connected. This system gives it the schedule of the plan the force controller executes: the
stance flags of the :class:`~cimpc_drake.systems.force_plan.ForcePlan` step containing the
current time (:meth:`ForcePlan.sample`, zero-order hold over a model step, as the force
controller samples it).

Without a plan, or with a non-finite one, the output is NaN: the filter then estimates the
contacts itself (its ``contact`` input is used only when finite).

Ports:
    input  ``force_plan`` abstract :class:`~cimpc_drake.systems.force_plan.ForcePlan` (or None).
    output ``contact``    (4) 1 = stance, 0 = swing (NaN: no usable plan); direct feedthrough
                          of the input and the time.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from cimpc_drake.systems.force_plan import NFEET, ForcePlan

__all__ = ["PlanStanceSchedule", "AddPlanStanceSchedule"]


class PlanStanceSchedule(LeafSystem):
    """The stance flags of the input plan at the current time (module docstring)."""

    def __init__(self):
        super().__init__()
        self.plan_port = self.DeclareAbstractInputPort("force_plan", AbstractValue.Make(None))
        self.contact_port = self.DeclareVectorOutputPort(
            "contact", NFEET, self.CalcContact,
            prerequisites_of_calc={self.time_ticket(), self.input_port_ticket(self.plan_port.get_index())})

    def CalcContact(self, context, output) -> None:
        """1 for the feet the plan has in stance now, 0 in swing; NaN without a finite plan."""
        plan = self.plan_port.Eval(context) if self.plan_port.HasValue(context) else None
        if plan is not None and not isinstance(plan, ForcePlan):
            raise TypeError(f"force_plan input must hold a ForcePlan (or None), got {type(plan).__name__}")
        if plan is None or not plan.finite:
            output.SetFromVector(np.full(NFEET, np.nan))
            return
        k, _ = plan.step_at(context.get_time())
        output.SetFromVector(plan.stance[k].astype(float))


def AddPlanStanceSchedule(builder, plan_port=None, *, name: str = "plan_stance_schedule") -> PlanStanceSchedule:
    """Add a :class:`PlanStanceSchedule` called ``name``; ``plan_port`` (an output port holding
    ForcePlans) is connected to its input when given. Returns the system."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    sys_ = builder.AddSystem(PlanStanceSchedule())
    sys_.set_name(name)
    if plan_port is not None:
        builder.Connect(plan_port, sys_.plan_port)
    return sys_
