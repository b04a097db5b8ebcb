"""Convex MPC (Di Carlo et al. 2018) as a planner for the full Go1: the QP of
:mod:`.convex_mpc` turned into a point-foot :class:`~cimpc_drake.planning.tracking.Plan`, the
output CI-MPC gives, so the same chain drives the robot: ``PlanToForcePlan`` → (latency) →
the 1 kHz low-level force controller (:mod:`cimpc_drake.systems.go1_force_controller`).

Every ``period`` (30-100 Hz) the QP is solved from the (estimated) point-foot state at t. The
plan has knots q_0 … q_H at t + j h, h the point-foot model's step (the reference's, a multiple
m of the QP's dt; H = N / m):

* body (CoM, yaw/pitch/roll) at knot j: the QP's predicted state s_{jm} (q_0: the state planned
  from);
* feet: the QP's planned foot positions at t + j h — stance feet where they are, feet that
  swing before then on the reference's swing profile shifted by the body drift and Raibert's
  term (:meth:`.ConvexMpcQp.shift`);
* step j's leg force: the mean of the QP's forces over its m steps (stance feet); a swing foot
  gets the force that gives its point mass the planned acceleration, f = −m_f (p̈ + g e_z)
  (the low-level controller's swing feed-forward);
* normal impulses γ = h f_z of the stance feet (the force plan's stance: γ / h > 1 N, or a foot
  within 1 mm of the ground at the step's end, as for CI-MPC's plans); friction impulses 0.
"""


import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from cimpc_drake.constants import GRAVITY
from cimpc_drake.planning.tracking import Plan, PlanStatus

from .convex_mpc import ConvexMpcConfig, ConvexMpcQp

__all__ = ["ConvexMpcPlanner", "AddConvexMpcPlanner", "plan_from_solution"]


def plan_from_solution(sol, q, v, t: float, h: float, m: int, foot_mass: float, model, t0: int = 0) -> Plan:
    """The point-foot :class:`Plan` (knots h = m dt apart) of a :class:`~.convex_mpc.QpSolution`
    solved from (q, v) at time t (module docstring); ``model``: the point-foot model (its contacts
    name the feet)."""
    n = sol.forces.shape[0]
    H = n // m
    knots = np.empty((H + 2, 18))
    knots[0] = q - h * v  # q_{-1} (not used by the force plan)
    knots[1] = q
    s = sol.states[m - 1::m][:H]  # s_{jm}, j = 1..H
    knots[2:, 0:3] = s[:, 3:6]
    knots[2:, 3:6] = s[:, 0:3]
    knots[1:, 6:] = sol.feet[::m][:H + 1].reshape(H + 1, 12)
    knots[1, 6:] = np.where(np.repeat(sol.stance[0], 3), q[6:], knots[1, 6:])  # stance feet: where they are
    f = sol.forces[:H * m].reshape(H, m, 4, 3).mean(axis=1)  # (H, 4, 3)
    stance = sol.stance[:H * m:m]  # (H, 4): the schedule at each step's start
    feet = knots[:, 6:].reshape(H + 2, 4, 3)
    acc = (feet[2:] - 2.0 * feet[1:-1] + feet[:-2]) / h ** 2  # (H, 4, 3) at knots 0..H-1
    swing_f = -foot_mass * (acc + np.array([0.0, 0.0, GRAVITY]))
    forces = np.where(stance[..., None], f, swing_f)
    feet_of = np.array([c.foot for c in model.contacts])
    on_ground = np.array([getattr(c, "surface", "ground") == "ground" for c in model.contacts])
    fz = np.where(stance, np.maximum(f[..., 2], 0.0), 0.0)  # (H, 4)
    gamma = np.where(on_ground[None], fz[:, feet_of], 0.0) * h
    beta = np.zeros((H, len(feet_of) * model.friction_directions))
    return Plan(t0, knots, forces.reshape(H, 12) * h, gamma, beta,
                status=PlanStatus.CONVERGED if sol.ok else PlanStatus.ITERATION_LIMIT, iterations=1,
                violation=0.0, start_time=float(t))


class ConvexMpcPlanner(LeafSystem):
    """Convex MPC planning for the full Go1 (module docstring); the ports CI-MPC's Go1 loop uses.

    Args:
        model: the point-foot model (nq 18, nu 12) whose step ``model``-h the plan's knots use.
        reference: the point-foot reference (its contact schedule is the MPC's, fixed).
        params: the point-foot parameters (body mass and inertia, foot mass).
        config: :class:`~.convex_mpc.ConvexMpcConfig` (``period``: the update period; ``dt`` must
            divide the reference's step h).

    Ports: input ``state`` (36, point-foot (q, v)); input ``contact_forces`` (nc, unused: the
    schedule is fixed); output ``plan`` (abstract :class:`Plan`, None before the first update);
    output ``control`` (12: the plan's first-step leg forces, N, swing legs' included); output ``diagnostics`` (12,
    :class:`~.convex_mpc.ConvexMpcController`'s layout: [update ms (wall), 0, plan status (0
    solved, 1 not), 0, fallback, reference knot, 0, state fault, cpu ms, QP cpu ms, data ms, QP ms]).
    A failed QP gives the previous first-step forces held over the horizon and the reference's body
    motion (fallback 1); a non-finite state keeps the last plan (it goes stale in the force
    controller, which then holds its safe stand).
    """

    def __init__(self, model, reference, params, config: ConvexMpcConfig | None = None):
        super().__init__()
        cfg = ConvexMpcConfig() if config is None else config
        if not isinstance(cfg, ConvexMpcConfig):
            raise TypeError(f"config must be ConvexMpcConfig, got {type(cfg).__name__}")
        if getattr(model, "nq", None) != 18 or getattr(model, "nu", None) != 12:
            raise ValueError("model must be the point-foot model (nq 18, nu 12)")
        h = float(reference.h)
        m = h / cfg.dt
        if abs(m - round(m)) > 1e-9 or round(m) < 1:
            raise ValueError(f"dt must divide the reference's step h = {h} s, got {cfg.dt!r}")
        self._m = int(round(m))
        if cfg.horizon < self._m:
            raise ValueError(f"horizon must cover at least one reference step ({self._m} steps of dt), "
                             f"got {cfg.horizon!r}")
        self.qp = ConvexMpcQp(reference, params, cfg)
        self.config, self.reference, self.model = cfg, reference, model
        self.h = h
        self.period = cfg.period
        self.n_phases = 1  # the planner reads (q, v): no knot difference in front of it
        self.m_f = self.qp.m_f
        self.state_port = self.DeclareVectorInputPort("state", 36)
        self.contact_forces_port = self.DeclareVectorInputPort("contact_forces", model.nc)
        self._u = self.DeclareDiscreteState(12)
        self._diag = self.DeclareDiscreteState(12)
        self._plan = self.DeclareAbstractState(AbstractValue.Make(None))
        self.control_port = self.DeclareStateOutputPort("control", self._u)
        self.diagnostics_port = self.DeclareStateOutputPort("diagnostics", self._diag)
        self.plan_port = self.DeclareAbstractOutputPort(
            "plan", lambda: AbstractValue.Make(None), self.CalcPlan,
            prerequisites_of_calc={self.abstract_state_ticket(self._plan)})
        self.DeclarePeriodicUnrestrictedUpdateEvent(cfg.period, 0.0, self.Update)

    def CalcPlan(self, context, output) -> None:
        """The last plan (None before the first update)."""
        output.set_value(context.get_abstract_state(self._plan).get_value())

    def Update(self, context, state) -> None:
        """Every ``period``: the QP from the state now and its plan."""
        c0 = time.thread_time()
        x = np.asarray(self.state_port.Eval(context), float)
        t = context.get_time()
        u_prev = context.get_discrete_state(self._u).get_value()
        if not np.all(np.isfinite(x)):
            diag = context.get_discrete_state(self._diag).get_value().copy()
            diag[7] = diag[4] = 1.0
            state.get_mutable_discrete_state(self._diag).SetFromVector(diag)
            return
        q, v = x[:18], x[18:]
        sol = self.qp.solve(q, v, t, u_prev)
        plan = plan_from_solution(sol, q, v, t, self.h, self._m, self.m_f, self.model,
                                  t0=int(np.floor(t / self.h + 1e-9)))
        state.get_mutable_abstract_state(self._plan).set_value(plan)
        state.get_mutable_discrete_state(self._u).SetFromVector(plan.u[0] / self.h)
        sol.diag[8] = 1e3 * (time.thread_time() - c0)
        state.get_mutable_discrete_state(self._diag).SetFromVector(sol.diag)


def AddConvexMpcPlanner(builder, model, reference, params, config: ConvexMpcConfig | None = None,
                        *, name: str = "convex_mpc") -> ConvexMpcPlanner:
    """Add a :class:`ConvexMpcPlanner` called ``name``; returns it."""
    sys_ = builder.AddSystem(ConvexMpcPlanner(model, reference, params, config))
    sys_.set_name(name)
    return sys_
