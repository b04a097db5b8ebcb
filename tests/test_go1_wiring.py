"""Issue 13 wiring of the Go1 diagram: the estimator's status drives the force controller's safe
mode, and the plan's contact schedule can feed the estimator's ``contact`` input.

Unit tests of :class:`~cimpc_drake.systems.plan_contact.PlanStanceSchedule` and of the force
controller's ``estimator_status`` input, and a short closed loop on the full Go1 (drake plant,
sensors, Kalman filter) in which the filter diverges and the controller ends in its safe mode,
the fault reported on both status ports, every torque finite.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from cimpc_drake.robots import go1
from cimpc_drake.robots.go1_kinematics import full_configuration
from cimpc_drake.robots.go1_point_foot import make_model
from cimpc_drake.systems.force_plan import ForcePlan, force_plan_from_reference
from cimpc_drake.systems.go1_force_controller import (
    Go1ForceController,
    Go1ForceControllerConfig,
    Reason,
    status_entry,
)
from cimpc_drake.systems.legged_estimator import EstimatorStatus, LeggedEstimatorConfig
from cimpc_drake.systems.plan_contact import AddPlanStanceSchedule, PlanStanceSchedule
from cimpc_drake.tasks.registry import load_reference
from cimpc_drake.diagrams.go1 import go1_leg_data


def _plan(t0=0.0, h=0.05):
    stance = np.array([[1, 0, 0, 1], [0, 1, 1, 0]], dtype=bool)
    return ForcePlan(t0, h, np.zeros((3, 18)), np.zeros((2, 12)), stance)


def _contact_at(system, plan, t):
    ctx = system.CreateDefaultContext()
    ctx.SetTime(t)
    system.plan_port.FixValue(ctx, AbstractValue.Make(plan))
    return system.contact_port.Eval(ctx)


def test_plan_stance_schedule_is_the_plans_stance_now():
    s = PlanStanceSchedule()
    p = _plan(t0=1.0)
    assert np.array_equal(_contact_at(s, p, 1.01), [1, 0, 0, 1])  # step 0
    assert np.array_equal(_contact_at(s, p, 1.07), [0, 1, 1, 0])  # step 1
    assert np.array_equal(_contact_at(s, p, 2.0), [0, 1, 1, 0])  # past the end: the last step
    assert np.array_equal(_contact_at(s, p, 0.5), [1, 0, 0, 1])  # before the plan: its first step


def test_plan_stance_schedule_without_a_usable_plan_is_nan():
    s = PlanStanceSchedule()
    assert np.isnan(_contact_at(s, None, 0.0)).all()
    bad = ForcePlan(0.0, 0.05, np.full((3, 18), np.nan), np.zeros((2, 12)), np.ones((2, 4), bool))
    assert np.isnan(_contact_at(s, bad, 0.0)).all()
    with pytest.raises(TypeError, match="force_plan"):
        _contact_at(s, {"q": 0}, 0.0)


@pytest.fixture(scope="module")
def controller_case():
    from cimpc_drake.contact.plant import add_robot_plant
    from pydrake.systems.framework import DiagramBuilder

    b = DiagramBuilder()
    plant, _, mi = add_robot_plant(b, go1.SPEC, time_step=1e-3, discrete_contact_approximation="sap")
    b.Build()
    legs = go1_leg_data()
    stand = load_reference("go1_stand")
    q0, ok = full_configuration(stand.q[1])
    assert ok
    x0 = np.concatenate([q0, np.zeros(plant.num_velocities())])
    plan = force_plan_from_reference(stand, make_model(), 0.0, 2)
    return plant, legs, x0, plan


@pytest.mark.parametrize("status, mode, reason", [
    (None, 0, Reason.OK),  # not connected: not checked
    (EstimatorStatus.OK, 0, Reason.OK),
    (EstimatorStatus.HOLDING, 0, Reason.OK),  # one held sample: the default keeps the plan
    (EstimatorStatus.DIVERGED, 1, Reason.ESTIMATOR_FAULT),
    (math.nan, 1, Reason.ESTIMATOR_FAULT),
])
def test_estimator_status_input_drives_the_safe_mode(controller_case, status, mode, reason):
    plant, legs, x0, plan = controller_case
    fc = Go1ForceController(plant, legs)
    ctx = fc.CreateDefaultContext()
    fc.state_port.FixValue(ctx, x0)
    fc.plan_port.FixValue(ctx, AbstractValue.Make(plan))
    if status is not None:
        fc.estimator_status_port.FixValue(ctx, [float(status)])
    sim = Simulator(fc, ctx)
    sim.AdvanceTo(0.0025)
    st = fc.status_port.Eval(sim.get_context())
    assert status_entry(st, "mode") == mode and status_entry(st, "reason") == reason
    assert np.isfinite(fc.torques_port.Eval(sim.get_context())).all()


def test_estimator_fault_status_threshold_is_configurable(controller_case):
    plant, legs, x0, plan = controller_case
    fc = Go1ForceController(plant, legs, Go1ForceControllerConfig(estimator_fault_status=1.0))
    ctx = fc.CreateDefaultContext()
    fc.state_port.FixValue(ctx, x0)
    fc.plan_port.FixValue(ctx, AbstractValue.Make(plan))
    fc.estimator_status_port.FixValue(ctx, [float(EstimatorStatus.HOLDING)])
    sim = Simulator(fc, ctx)
    sim.AdvanceTo(0.0025)
    assert status_entry(fc.status_port.Eval(sim.get_context()), "reason") == Reason.ESTIMATOR_FAULT
    with pytest.raises(ValueError, match="estimator_fault_status"):
        Go1ForceControllerConfig(estimator_fault_status=0.0)


def test_estimator_divergence_in_the_closed_loop_ends_in_safe_mode():
    """The full Go1 standing with the estimator's motion capture off and a position bound it
    must exceed (its position variance grows without mocap): DIVERGED within the run, the
    force controller in safe mode from then on with reason ESTIMATOR_FAULT, both statuses in
    the run's figures, no NaN torque. The safe mode's joint PD acts on the joint encoders (the
    filter holds its estimate once DIVERGED, frozen joints included; on those the robot rolled
    over to about 1.1 rad by 0.8 s), so the robot keeps standing: |roll|, |pitch| < 0.05 rad and
    the trunk within 2 cm of its stand height."""
    from cimpc_drake.diagrams.common import run_scenario
    from cimpc_drake.diagrams.go1 import build_go1

    est_cfg = LeggedEstimatorConfig(use_mocap=False, max_position_std=0.0015)
    sc = build_go1(motion="go1_stand", name="go1-stand", plant="drake", estimator="on", estimator_config=est_cfg,
                   duration=0.8)
    res = run_scenario(sc, 0.8)
    ctx = sc.extra["running_context"]
    h = sc.extra["handles"]
    es = h.estimator_status_log.FindLog(ctx)
    est_status, t_est = es.data()[0], es.sample_times()
    fs = h.force_status_log.FindLog(ctx)
    force_status, t_f = fs.data().T, fs.sample_times()
    diverged = np.flatnonzero(est_status == EstimatorStatus.DIVERGED)
    assert len(diverged) and 0.05 < t_est[diverged[0]] < 0.7
    t_div = t_est[diverged[0]]
    after = t_f > t_div + 0.002
    assert np.all(status_entry(force_status[after], "mode") == 1)
    assert np.all(status_entry(force_status[after], "reason") == Reason.ESTIMATOR_FAULT)
    before = (t_f > 0.02) & (t_f < t_div - 0.002)
    assert np.all(status_entry(force_status[before], "reason") == Reason.OK)
    assert np.isfinite(sc.extra["force_controller"].torques_port.Eval(
        sc.extra["force_controller"].GetMyContextFromRoot(ctx))).all()
    figs = sc.extra["checks"]["safe_mode"]
    assert figs["reasons"].get("ESTIMATOR_FAULT", 0) > 0 and figs["estimator_status"].get("DIVERGED", 0) > 0
    assert np.all(np.isfinite(res.x))
    q = h.true_full_log.FindLog(ctx).data()[:7]  # the true trunk quaternion and position
    w, qx, qy, qz = q[:4]
    roll = np.arctan2(2 * (w * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    pitch = np.arcsin(np.clip(2 * (w * qy - qz * qx), -1.0, 1.0))
    assert np.abs(roll).max() < 0.05 and np.abs(pitch).max() < 0.05
    assert np.abs(q[6] - q[6, 0]).max() < 0.02


def test_plan_contact_feeds_the_estimator():
    """``estimator_contact="plan"``: the filter's contact pattern is the plan's stance schedule."""
    from cimpc_drake.diagrams.common import run_scenario
    from cimpc_drake.diagrams.go1 import build_go1

    sc = build_go1(motion="go1_trot", name="go1-trot", plant="drake", estimator="on", estimator_contact="plan",
                   duration=0.5)
    run_scenario(sc, 0.5)
    ctx = sc.extra["running_context"]
    est = sc.extra["estimator_system"]
    sched = next(s for s in sc.diagram.GetSystems() if isinstance(s, PlanStanceSchedule))
    used = est.contact_port.Eval(est.GetMyContextFromRoot(ctx))
    planned = sched.contact_port.Eval(sched.GetMyContextFromRoot(ctx))
    assert np.array_equal(used, planned)
    with pytest.raises(ValueError, match="estimator_contact"):
        build_go1(motion="go1_trot", name="go1-trot", plant="drake", estimator_contact="maybe")


def test_add_plan_stance_schedule_names_the_field():
    from pydrake.systems.framework import DiagramBuilder

    with pytest.raises(ValueError, match="name"):
        AddPlanStanceSchedule(DiagramBuilder(), name="")


def test_go1_defaults_are_table_v():
    """Table V: the trot's 0.10 s horizon (2 knots of h = 0.05 s) at 100 Hz; the last knot weighted
    as the cost-to-go the short horizon leaves out (robots/go1_point_foot.py)."""
    from cimpc_drake.robots import get_robot

    d = get_robot("go1_point_foot").defaults
    c = d.controller
    assert c.horizon * d.time_step == pytest.approx(0.10) and c.update_period == pytest.approx(0.01)
    assert c.terminal == pytest.approx(100.0)
