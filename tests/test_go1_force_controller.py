"""The Go1 low-level force controller (issue 13 §3) and the plan latency (§5).

Closed loops on the full Go1 MultibodyPlant (SAP, 1 ms, point contact) with the true
state fed back: the go1_stand reference's forces hold the robot up and the contact
forces Drake measures are the commanded ones; a leg is lifted and put down following
a plan; faults (NaN estimate, NaN plan, stale plan, no plan) end in the safe mode with
a status and finite torques; the latency is the delay asked for.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.common.value import AbstractValue
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from cimpc_drake.contact.plant import add_robot_plant
from cimpc_drake.planning.reference import Reference
from cimpc_drake.robots import go1
from cimpc_drake.robots.go1_kinematics import full_configuration
from cimpc_drake.robots.go1_point_foot import go1_params, make_model
from cimpc_drake.systems import AddContactForceReporter
from cimpc_drake.systems.cimpc_controller import DIAGNOSTICS
from cimpc_drake.systems.force_plan import (
    AddReferencePlanSource,
    ForcePlan,
    PlanToForcePlan,
    force_plan_from_plan,
    force_plan_from_reference,
)
from cimpc_drake.systems.go1_force_controller import (
    STATUS,
    AddGo1ForceController,
    Go1ForceControllerConfig,
    LegData,
    Reason,
    status_entry,
)
from cimpc_drake.systems.latency import AddPlanLatency, LatencyConfig, PlanLatency, parse_latency
from cimpc_drake.tasks.registry import load_reference
from cimpc_drake.diagrams.go1 import go1_leg_data

G = 9.81


@pytest.fixture(scope="module")
def legs() -> LegData:
    return go1_leg_data()


@pytest.fixture(scope="module")
def model():
    return make_model()


@pytest.fixture(scope="module")
def stand():
    return load_reference("go1_stand")


# ---------------------------------------------------------------------- diagram helpers
class StateFault(LeafSystem):
    """Passes the plant state through, NaN in [t0, t1) (entries ``which``, default all)."""

    def __init__(self, n, t0, t1, which=None):
        super().__init__()
        self._t = (t0, t1)
        self._which = slice(None) if which is None else which
        self.u = self.DeclareVectorInputPort("x", n)
        self.DeclareVectorOutputPort("y", n, self.Calc)

    def Calc(self, context, out):
        x = self.u.Eval(context).copy()
        if self._t[0] <= context.get_time() < self._t[1]:
            x[self._which] = np.nan
        out.SetFromVector(x)


class PlanFault(LeafSystem):
    """Passes plans through; from ``t0`` on: ``"nan"`` replaces them by a NaN plan, ``"freeze"``
    keeps the last plan made before t0 (a planner that stopped), ``"none"`` gives no plan."""

    def __init__(self, kind, t0):
        super().__init__()
        self._kind, self._t0 = kind, t0
        self.u = self.DeclareAbstractInputPort("plan", AbstractValue.Make(None))
        self._last = self.DeclareAbstractState(AbstractValue.Make(None))
        self.DeclarePeriodicUnrestrictedUpdateEvent(1e-3, 0.0, self.Update)
        self.DeclareAbstractOutputPort("plan", lambda: AbstractValue.Make(None), self.Calc)

    def Update(self, context, state):
        if context.get_time() < self._t0:
            state.get_mutable_abstract_state(self._last).set_value(self.u.Eval(context))

    def Calc(self, context, out):
        p = self.u.Eval(context)
        if context.get_time() < self._t0 or p is None:
            out.set_value(p)
        elif self._kind == "nan":
            out.set_value(ForcePlan(p.time, p.h, np.full_like(p.q, np.nan), p.forces, p.stance))
        elif self._kind == "freeze":
            out.set_value(context.get_abstract_state(self._last).get_value())
        else:
            out.set_value(None)


class TrunkPushes(LeafSystem):
    """Generalised force on the trunk's translational entries: impulses (N·s, world) over 20 ms."""

    def __init__(self, nv, v_start, pushes):
        super().__init__()
        self._nv, self._vs, self._pushes = nv, v_start, [(t, np.asarray(j, float)) for t, j in pushes]
        self.DeclareVectorOutputPort("f", nv, self.Calc)

    def Calc(self, context, out):
        f = np.zeros(self._nv)
        t = context.get_time()
        for t0, j in self._pushes:
            if t0 <= t < t0 + 0.02 - 1e-9:
                f[self._vs + 3:self._vs + 6] += j / 0.02
        out.SetFromVector(f)


def build(legs, reference, model, *, config=None, state_fault=None, plan_fault=None, plan=True, latency=None,
          pushes=()):
    b = DiagramBuilder()
    plant, sg, mi = add_robot_plant(b, go1.SPEC, time_step=1e-3, discrete_contact_approximation="sap")
    if pushes:
        trunk = plant.GetBodyByName("trunk")
        push = b.AddSystem(TrunkPushes(plant.num_velocities(), trunk.floating_velocities_start_in_v(), pushes))
        b.Connect(push.get_output_port(), plant.get_applied_generalized_force_input_port())
    state = plant.get_state_output_port(mi)
    if state_fault is not None:
        f = b.AddSystem(StateFault(plant.num_multibody_states(), *state_fault))
        b.Connect(state, f.u)
        state = f.get_output_port()
    fc = AddGo1ForceController(b, plant, legs, config, state_port=state)
    if plan:
        port = AddReferencePlanSource(b, reference, model, period=0.01, horizon=2).plan_port
        if plan_fault is not None:
            pf = b.AddSystem(PlanFault(*plan_fault))
            b.Connect(port, pf.u)
            port = pf.get_output_port()
        if latency is not None:
            port = AddPlanLatency(b, port, latency)
        b.Connect(port, fc.plan_port)
    forces = AddContactForceReporter(b, plant, sg, go1.SPEC.contact_names)
    logs = {"x": LogVectorOutput(plant.get_state_output_port(mi), b, 0.005),
            "status": LogVectorOutput(fc.status_port, b, 1e-3),
            "tau": LogVectorOutput(fc.torques_port, b, 1e-3),
            "cmd": LogVectorOutput(fc.commanded_forces_port, b, 0.005),
            "normal": LogVectorOutput(forces.get_output_port(), b, 0.005)}
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    q0, ok = full_configuration(reference.q[1])
    assert ok
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), mi, q0)
    return sim, plant, mi, fc, logs


def run(sim, logs, duration):
    sim.AdvanceTo(duration)
    ctx = sim.get_context()
    out = {}
    for k, lg in logs.items():
        log = lg.FindLog(ctx)
        out[k] = log.data().T
        out[k + "_t"] = log.sample_times()
    return out


def attitude(x) -> np.ndarray:
    """(n, 2) roll and pitch of the trunk from logged states."""
    w, i, j, k = x[:, 0], x[:, 1], x[:, 2], x[:, 3]
    roll = np.arctan2(2 * (w * i + j * k), 1 - 2 * (i * i + j * j))
    pitch = np.arcsin(np.clip(2 * (w * j - k * i), -1, 1))
    return np.stack([roll, pitch], axis=1)


def foot_forces(plant, context) -> np.ndarray:
    """(4, 3) contact force on each foot (world), from the plant's contact results."""
    res = plant.get_contact_results_output_port().Eval(context)
    feet = {plant.GetBodyByName(f"{leg}_foot").index(): i for i, leg in enumerate(go1.LEGS)}
    out = np.zeros((4, 3))
    for n in range(res.num_point_pair_contacts()):
        info = res.point_pair_contact_info(n)
        if info.bodyB_index() in feet:
            out[feet[info.bodyB_index()]] += info.contact_force()
        if info.bodyA_index() in feet:
            out[feet[info.bodyA_index()]] -= info.contact_force()
    return out


# ---------------------------------------------------------------------- ForcePlan
def test_force_plan_sampling_is_linear_in_q_and_holds_forces():
    q = np.zeros((3, 18))
    q[1, 0], q[2, 0] = 1.0, 3.0
    f = np.array([np.full(12, 5.0), np.full(12, 7.0)])
    st = np.array([[1, 1, 1, 1], [0, 1, 1, 1]], dtype=bool)
    p = ForcePlan(2.0, 0.5, q, f, st)
    assert p.horizon == 2 and p.duration == 1.0 and p.finite
    qs, v, fs, ss = p.sample(2.25)
    assert qs[0] == pytest.approx(0.5) and v[0] == pytest.approx(2.0) and fs[0] == 5.0 and ss.all()
    qs, v, fs, ss = p.sample(2.75)
    assert qs[0] == pytest.approx(2.0) and v[0] == pytest.approx(4.0) and fs[0] == 7.0 and not ss[0]
    qs, v, _, _ = p.sample(1.0)  # before the start: knot 0
    assert qs[0] == 0.0
    qs, v, fs, _ = p.sample(10.0)  # past the end: the last knot, at rest
    assert qs[0] == 3.0 and v[0] == 0.0 and fs[0] == 7.0
    with pytest.raises(AttributeError):
        p.time = 3.0
    with pytest.raises(ValueError):
        p.q[0, 0] = 1.0  # read-only
    assert not ForcePlan(0.0, 0.5, np.full((3, 18), np.nan), f, st).finite


def test_force_plan_from_plan_and_reference(model, stand):
    h = stand.h

    class FakePlan:  # a planning Plan's layout: q_{-1}, q_0 ... q_H; impulses
        q = stand.q[:4]
        u = stand.u[:2]
        gamma = stand.gamma[:2]

    fp = force_plan_from_plan(FakePlan, 1.5, h, model)
    assert fp.time == 1.5 and fp.q.shape == (3, 18) and np.allclose(fp.q, stand.q[1:4])
    assert np.allclose(fp.forces, stand.u[:2] / h) and fp.stance.all()
    FakePlan.gamma = np.zeros((2, 4))
    FakePlan.q = stand.q[:4].copy()
    FakePlan.q[2:, 8] += 0.05  # FL foot 5 cm up at q_1, q_2: no force, no surface -> swing
    fp = force_plan_from_plan(FakePlan, 0.0, h, model)
    assert not fp.stance[:, 0].any() and fp.stance[:, 1:].all()  # the others touch the surface
    assert not force_plan_from_plan(FakePlan, 0.0, h, model, gap_tolerance=None).stance.any()
    # the reference at fractional time: knot 1 + t/h, forces of the step containing t
    rp = force_plan_from_reference(stand, model, 0.5 * h, 2)
    assert np.allclose(rp.q[0], 0.5 * (stand.q[1] + stand.q[2]))
    assert np.allclose(rp.forces[0], stand.u[0] / h) and np.allclose(rp.forces[1], stand.u[1] / h)


# ---------------------------------------------------------------------- closed loops
def test_stand_holds_and_commanded_forces_are_the_measured_ones(legs, stand, model):
    """go1_stand's forces (no MPC) hold the Go1 up; Drake's contact forces at rest are the
    commanded ground forces to 5 % per foot, and so are the plan's own λ = f + m_f g (the
    balance feedback is small at rest). Contrast: told half the forces, with the balance
    feedback off and stiff stance-leg springs instead, the ground carries what the weight
    needs, not what was commanded (the check sees the difference)."""
    sim, plant, mi, fc, logs = build(legs, stand, model)
    out = run(sim, logs, 1.5)
    x, st = out["x"], out["status"]
    z0 = x[0, 6]
    assert np.abs(x[:, 6] - z0).max() < 0.005
    assert np.abs(attitude(x)).max() < 0.02
    assert np.all(st[1:, 0] == 0) and np.all(st[1:, 1] == Reason.OK)  # normal mode after the first tick
    assert np.isfinite(out["tau"]).all() and st[1:, 3].max() == 0  # no saturation standing
    meas = foot_forces(plant, plant.GetMyContextFromRoot(sim.get_context()))
    cmd = out["cmd"][-1].reshape(4, 3)
    err = np.linalg.norm(meas - cmd, axis=1) / np.linalg.norm(cmd, axis=1)
    assert err.max() < 0.05, (err, meas, cmd)
    plan = force_plan_from_reference(stand, model, out["x_t"][-1], 1)
    lam = plan.forces[0].reshape(4, 3) + np.array([0, 0, legs.foot_mass * G])
    assert (np.linalg.norm(meas - lam, axis=1) / np.linalg.norm(lam, axis=1)).max() < 0.05
    assert meas[:, 2].sum() == pytest.approx(plant.CalcTotalMass(plant.CreateDefaultContext()) * G, rel=0.01)

    half = Reference(stand.robot, stand.h, stand.q, 0.5 * stand.u, stand.gamma, stand.beta, stride=stand.stride)
    springs = Go1ForceControllerConfig(body_kp=[0, 0, 0], body_kd=[0, 0, 0], attitude_kp=[0, 0, 0],
                                       attitude_kd=[0, 0, 0], stance_kp=[3000] * 3, stance_kd=[50] * 3)
    sim, plant, mi, fc, logs = build(legs, half, model, config=springs)
    out = run(sim, logs, 0.6)
    meas = foot_forces(plant, plant.GetMyContextFromRoot(sim.get_context()))
    cmd = out["cmd"][-1].reshape(4, 3)
    assert out["x"][-1, 6] > 0.9 * z0  # the springs hold it
    assert (np.linalg.norm(meas - cmd, axis=1) / np.linalg.norm(cmd, axis=1)).min() > 0.3


def test_stand_survives_3_Ns_pushes_forward_and_sideways(legs, stand, model):
    """The issue's push size (3 N·s, 0.23 m/s on 13 kg) forward at 0.3 s and sideways at 0.9 s, the
    stand reference's plans (no MPC): the balance feedback brings the trunk back within 1 cm, level,
    no torque saturated. Contrast: with the balance gains at zero (the plan's forces alone) the
    robot does not come back."""
    pushes = [(0.3, [3.0, 0.0, 0.0]), (0.9, [0.0, 3.0, 0.0])]
    sim, plant, mi, fc, logs = build(legs, stand, model, pushes=pushes)
    out = run(sim, logs, 1.6)
    x, t = out["x"], out["x_t"]
    moved = np.abs(x[:, 4:6] - x[0, 4:6])
    assert moved[(t > 0.3) & (t < 0.9), 0].max() > 0.005 and moved[t > 0.9, 1].max() > 0.005  # pushed
    assert np.linalg.norm(x[-1, 4:6] - x[0, 4:6]) < 0.01 and np.abs(attitude(x)).max() < 0.05
    assert x[:, 6].min() > 0.9 * x[0, 6] and status_entry(out["status"], "saturated").max() == 0

    off = Go1ForceControllerConfig(body_kp=[0, 0, 0], body_kd=[0, 0, 0], attitude_kp=[0, 0, 0],
                                   attitude_kd=[0, 0, 0])
    sim, plant, mi, fc, logs = build(legs, stand, model, config=off, pushes=pushes)
    x = run(sim, logs, 1.6)["x"]
    assert np.linalg.norm(x[-1, 4:6] - x[0, 4:6]) > 0.05 or x[:, 6].min() < 0.5 * x[0, 6]


def lift_reference(h=0.05, lift=0.06, shift=(-0.035, -0.025)) -> Reference:
    """A point-foot plan lifting the FL foot ``lift`` m and putting it back: the body moves
    towards the other three feet first (0-0.4 s), the FL load goes to zero (0.5-0.6 s), FL
    swings up and down (0.6-1.0 s), the load comes back (1.0-1.1 s), the body moves back
    (1.1-1.5 s), then rests; static leg forces (vertical) balance the body at every step."""
    d = go1_params()
    m_b, m_f = d.params.body_mass, d.params.foot_mass
    q_stand = load_reference("go1_stand").q[1]
    T = int(round(1.7 / h))
    t = h * np.arange(-1, T + 1)  # knot j at time (j - 1) h
    q = np.tile(q_stand, (T + 2, 1))
    s = np.clip(t / 0.4, 0, 1) - np.clip((t - 1.1) / 0.4, 0, 1)
    q[:, 0:2] += s[:, None] * np.array(shift)
    sw = np.clip((t - 0.6) / 0.4, 0, 1)
    q[:, 8] += lift * np.sin(np.pi * sw)
    feet = q_stand[6:18].reshape(4, 3)

    def statics(pb, stance, extra):
        """Vertical forces of the stance legs balancing m_b g minus ``extra`` (a leg force on the
        body at a point): Σ f = m_b g − extra_z, Σ r × f = −r_e × extra (x, y rows)."""
        idx = np.flatnonzero(stance)
        r = feet[idx, :2] - pb[:2]
        A = np.vstack([np.ones(len(idx)), r[:, 1], -r[:, 0]])
        pe, fe = extra
        re = pe[:2] - pb[:2]
        b = np.array([m_b * G - fe, -re[1] * fe, re[0] * fe])
        fz = np.zeros(4)
        fz[idx] = np.linalg.lstsq(A, b, rcond=None)[0]
        return fz

    u, gamma = np.zeros((T, 12)), np.zeros((T, 4))
    for k in range(T):
        tk = k * h  # step k: from knot k + 1 (time k h) to k + 2
        qn = q[k + 2]
        a_z = (q[k + 3, 8] - 2 * q[k + 2, 8] + q[k + 1, 8]) / h ** 2 if k + 3 < T + 2 else 0.0
        if 0.6 <= tk < 1.0:  # FL in the air: its leg force moves the foot, m_f a = -f - m_f g
            f_fl = -m_f * (a_z + G)
            fz = statics(qn[:3], np.array([0, 1, 1, 1], bool), (qn[6:9], f_fl))
            fz[0] = f_fl
        else:
            w = float(np.clip((tk - 0.5) / 0.1, 0, 1) - np.clip((tk - 1.0) / 0.1, 0, 1))
            f4 = statics(qn[:3], np.ones(4, bool), (qn[6:9], 0.0))
            f3 = statics(qn[:3], np.array([0, 1, 1, 1], bool), (qn[6:9], 0.0))
            fz = (1 - w) * f4 + w * f3
        u[k, 2::3] = fz * h
        gamma[k] = np.where(fz > 0, (fz + m_f * G) * h, 0.0)
        if 0.6 <= tk < 1.0:
            gamma[k, 0] = 0.0
    return Reference("go1_point_foot", h, q, u, gamma, np.zeros((T, 16)), stride=None)


def test_swing_leg_lifts_and_places_the_foot(legs, model):
    """The FL foot follows a planned 6 cm lift and lands where it left, while the other three
    legs carry the robot; without the plan's body shift first the robot would tip (contrast
    on the plan, not needed here: the shift is what the statics ask for)."""
    ref = lift_reference()
    sim, plant, mi, fc, logs = build(legs, ref, model)
    out = run(sim, logs, 1.7)
    x, t = out["x"], out["x_t"]
    ctx = plant.CreateDefaultContext()
    frame = plant.GetFrameByName("FL_foot")
    foot = np.empty((len(t), 3))
    for n, xn in enumerate(x):
        plant.SetPositions(ctx, xn[:19])
        foot[n] = plant.CalcPointsPositions(ctx, frame, np.zeros(3), plant.world_frame())[:, 0]
    planned = np.array([force_plan_from_reference(ref, model, tn, 1).q[0, 6:9] for tn in t])
    swing = (t > 0.65) & (t < 0.95)
    assert np.abs(foot[swing] - planned[swing]).max() < 0.01  # tracks the swing to 1 cm
    assert foot[(t > 0.75) & (t < 0.85), 2].max() > 0.02 + 0.05  # lifted (sphere centre)
    assert out["normal"][(out["normal_t"] > 0.65) & (out["normal_t"] < 0.95), 0].max() == 0.0  # FL in the air
    end = t > 1.6
    assert np.abs(foot[end, :2] - planned[end, :2]).max() < 0.01  # placed where planned
    assert out["normal"][-1, 0] > 20.0  # FL carries load again
    assert np.abs(x[:, 6] - x[0, 6]).max() < 0.02 and np.abs(attitude(x)).max() < 0.05
    st = out["status"]
    assert np.all(st[1:, 1] == Reason.OK) and status_entry(st[(out["status_t"] > 0.65) & (out["status_t"] < 0.95)],
                                                          "stance").max() == 3


@pytest.mark.parametrize("fault, reason", [
    ("estimate", Reason.NONFINITE_ESTIMATE),
    ("trunk_estimate", Reason.NONFINITE_ESTIMATE),
    ("nan_plan", Reason.NONFINITE_PLAN),
    ("stale_plan", Reason.STALE_PLAN),
    ("no_plan", Reason.NO_PLAN),
])
def test_faults_end_in_safe_mode_with_finite_torques(legs, stand, model, fault, reason):
    """A fault from 0.3 s (the estimate NaN until 0.6 s, everywhere or only the trunk pose; the
    plan NaN, frozen or gone for good): safe mode with the reason on ``status``, no NaN torque,
    the robot standing throughout (trunk above 80 % of its height; blind, with the whole
    estimate NaN for 0.3 s, the constant stand torques let it sway up to about 0.15 rad)
    and level again at 1.2 s."""
    kw = {}
    if fault == "estimate":
        kw["state_fault"] = (0.3, 0.6)
    elif fault == "trunk_estimate":
        kw["state_fault"] = (0.3, 0.6, slice(0, 7))
    else:
        kw["plan_fault"] = ({"nan_plan": "nan", "stale_plan": "freeze", "no_plan": "none"}[fault], 0.3)
    cfg = Go1ForceControllerConfig(stale_after=0.03)
    sim, plant, mi, fc, logs = build(legs, stand, model, config=cfg, **kw)
    out = run(sim, logs, 1.2)
    st, ts = out["status"], out["status_t"]
    assert np.isfinite(out["tau"]).all() and np.isfinite(st).all()
    assert np.all(st[(ts > 0.01) & (ts < 0.3), 1] == Reason.OK)
    late = (ts > 0.36) & (ts < 0.6)  # stale: after 0.3 + 0.03 s (and the last plan's age)
    assert np.all(st[late, 0] == 1) and np.all(st[late, 1] == reason)
    if fault in ("estimate", "trunk_estimate"):  # the estimate comes back: normal mode again
        assert np.all(st[ts > 0.62, 1] == Reason.OK)
    x = out["x"]  # not fallen (the criterion: |roll|, |pitch| < 0.5), standing level at the end
    assert x[:, 6].min() > 0.8 * x[0, 6] and np.abs(attitude(x)).max() < 0.3
    assert np.abs(attitude(x[-20:])).max() < 0.05
    assert np.abs(out["tau"]).max(axis=0) == pytest.approx(np.abs(out["tau"]).max(axis=0).clip(
        max=go1.EFFORT_LIMITS))


def test_unconnected_plan_is_safe_mode(legs, stand, model):
    sim, plant, mi, fc, logs = build(legs, stand, model, plan=False)
    out = run(sim, logs, 0.3)
    assert np.all(out["status"][:, 1] == Reason.NO_PLAN) and np.all(out["status"][:, 2] == -1)
    assert np.isfinite(out["tau"]).all() and out["x"][-1, 6] > 0.9 * out["x"][0, 6]


# ---------------------------------------------------------------------- latency
def _age_profile(legs, stand, model, latency, *, diagnostics=None, duration=0.1):
    """Ages (s) of the plan the force controller uses at each 1 kHz tick, on a constant state."""
    b = DiagramBuilder()
    plant, sg, mi = add_robot_plant(b, go1.SPEC, time_step=1e-3, discrete_contact_approximation="sap")
    x0 = np.concatenate([full_configuration(stand.q[1])[0], np.zeros(18)])
    state = b.AddSystem(ConstantVectorSource(x0))
    fc = AddGo1ForceController(b, plant, legs, state_port=state.get_output_port())
    src = AddReferencePlanSource(b, stand, model, period=0.01, horizon=2)
    diag = None
    if diagnostics is not None:
        diag = b.AddSystem(ConstantVectorSource(diagnostics)).get_output_port()
    port = AddPlanLatency(b, src.plan_port, latency, diagnostics_port=diag)
    b.Connect(port, fc.plan_port)
    log = LogVectorOutput(fc.status_port, b, 1e-3)
    sim = Simulator(b.Build())
    sim.AdvanceTo(duration)
    data = log.FindLog(sim.get_context()).data().T
    return status_entry(data[2:], "plan_age")  # logged rows from t = 2 ms (the update of t = 1 ms on)


@pytest.mark.parametrize("delay", [0.0, 0.004, 0.012])
def test_fixed_latency_adds_exactly_the_delay(legs, stand, model, delay):
    off = _age_profile(legs, stand, model, "off")
    on = _age_profile(legs, stand, model, delay)
    assert off.min() == pytest.approx(0.001) and off.max() == pytest.approx(0.010)
    # every plan is used from its time + delay + one tick (as with no latency) for one policy period
    assert on[20:].min() == pytest.approx(0.001 + delay) and on[20:].max() == pytest.approx(0.010 + delay)


def test_measured_latency_is_the_solve_time(legs, stand, model):
    d = np.zeros(len(DIAGNOSTICS))
    d[DIAGNOSTICS.index("solve_ms")] = 7.0
    on = _age_profile(legs, stand, model, "measured", diagnostics=d)
    assert on[20:].min() == pytest.approx(0.008) and on[20:].max() == pytest.approx(0.017)


def test_latency_keeps_plans_in_order():
    """A plan is never released before an older one (one solver): a long solve then a short one."""
    lat = PlanLatency("measured")
    ctx = lat.CreateDefaultContext()
    plan = ForcePlan(0.0, 0.05, np.zeros((2, 18)), np.zeros((1, 12)), np.ones((1, 4), bool))
    diag = np.zeros(len(DIAGNOSTICS))
    seen = []
    for n in range(40):
        t = n * 1e-3
        ctx.SetTime(t)
        if n == 1:
            lat.plan_in_port.FixValue(ctx, AbstractValue.Make(plan))
            diag[0] = 20.0  # 20 ms solve
        if n == 11:
            lat.plan_in_port.FixValue(ctx, AbstractValue.Make(ForcePlan(0.01, 0.05, plan.q, plan.forces, plan.stance)))
            diag[0] = 2.0  # 2 ms: would be ready at 12 ms, but the solver is busy until 20 ms
        lat.diagnostics_port.FixValue(ctx, diag)
        p = lat.plan_port.Eval(ctx)
        seen.append(-1.0 if p is None else p.time)
        nxt = ctx.Clone()
        lat.Update(ctx, nxt.get_mutable_state())  # the periodic update, by hand
        ctx.SetStateAndParametersFrom(nxt)
    seen = np.array(seen)
    assert np.all(seen[:21] == -1.0) and seen[21] == 0.01  # both due by 20 ms: the newer one shows
    assert np.all(np.diff(seen) >= 0)


# ---------------------------------------------------------------------- bad input
def test_bad_config_names_the_field():
    with pytest.raises(ValueError, match="stance_kp"):
        Go1ForceControllerConfig(stance_kp=[1.0, -2.0, 3.0])
    with pytest.raises(ValueError, match="swing_kd"):
        Go1ForceControllerConfig(swing_kd=[1.0, 2.0])
    with pytest.raises(ValueError, match="safe_kp"):
        Go1ForceControllerConfig(safe_kp=[1.0, math.nan, 3.0])
    with pytest.raises(TypeError, match="swing_kp"):
        Go1ForceControllerConfig(swing_kp="stiff")
    with pytest.raises(ValueError, match="period"):
        Go1ForceControllerConfig(period=0.0)
    with pytest.raises(ValueError, match="stale_after"):
        Go1ForceControllerConfig(stale_after=-1.0)
    with pytest.raises(ValueError, match="effort_scale"):
        Go1ForceControllerConfig(effort_scale=1.5)
    with pytest.raises(TypeError, match="swing_feedforward"):
        Go1ForceControllerConfig(swing_feedforward=1)
    cfg = Go1ForceControllerConfig.from_yaml("stance_kp: [100, 200, 300]\nstale_after: 0.05\n")
    assert cfg.stance_kp == [100, 200, 300] and cfg.stale_after == 0.05
    with pytest.raises(ValueError, match="stance_kd"):
        Go1ForceControllerConfig.from_yaml("stance_kd: [1, 2, -3]\n")


def test_bad_plans_and_robot_data_name_the_field(legs, model, stand):
    f, st = np.zeros((2, 12)), np.ones((2, 4), bool)
    with pytest.raises(ValueError, match="q must"):
        ForcePlan(0.0, 0.05, np.zeros((3, 17)), f, st)
    with pytest.raises(ValueError, match="forces"):
        ForcePlan(0.0, 0.05, np.zeros((3, 18)), np.zeros((3, 12)), st)
    with pytest.raises(ValueError, match="stance"):
        ForcePlan(0.0, 0.05, np.zeros((3, 18)), f, np.full((2, 4), 0.5))
    with pytest.raises(ValueError, match="h must"):
        ForcePlan(0.0, -0.05, np.zeros((3, 18)), f, st)
    with pytest.raises(ValueError, match="time"):
        ForcePlan(math.nan, 0.05, np.zeros((3, 18)), f, st)
    with pytest.raises(TypeError, match="time"):
        ForcePlan("now", 0.05, np.zeros((3, 18)), f, st)
    with pytest.raises(ValueError, match="horizon"):
        force_plan_from_reference(stand, model, 0.0, 0)
    with pytest.raises(ValueError, match="model"):
        force_plan_from_reference(stand, object(), 0.0, 2)
    with pytest.raises(ValueError, match="force_threshold"):
        force_plan_from_reference(stand, model, 0.0, 2, force_threshold=-1.0)
    with pytest.raises(TypeError, match="plan"):
        force_plan_from_plan(object(), 0.0, 0.05, model)
    with pytest.raises(ValueError, match="stand_joints"):
        LegData(legs.trunk_body, legs.foot_frames, legs.leg_joints, (0.0,) * 11, legs.foot_mass, legs.com_offset)
    with pytest.raises(ValueError, match="foot_frames"):
        LegData(legs.trunk_body, legs.foot_frames[:3], legs.leg_joints, legs.stand_joints, legs.foot_mass,
                legs.com_offset)
    with pytest.raises(ValueError, match="foot_mass"):
        LegData(legs.trunk_body, legs.foot_frames, legs.leg_joints, legs.stand_joints, -1.0, legs.com_offset)
    plant, _ = go1.make_go1_plant(1e-3)
    from cimpc_drake.systems.go1_force_controller import Go1ForceController

    bad = LegData(legs.trunk_body, ("FL_foot", "FR_foot", "RL_foot", "XX_foot"), legs.leg_joints,
                  legs.stand_joints, legs.foot_mass, legs.com_offset)
    with pytest.raises(ValueError, match="foot_frames"):
        Go1ForceController(plant, bad)
    bad = LegData("FL_hip", legs.foot_frames, legs.leg_joints, legs.stand_joints, legs.foot_mass, legs.com_offset)
    with pytest.raises(ValueError, match="trunk_body"):
        Go1ForceController(plant, bad)
    with pytest.raises(TypeError, match="config"):
        Go1ForceController(plant, legs, {"stance_kp": [1, 2, 3]})


def test_wrong_port_sizes_and_plan_types_are_errors(legs, stand):
    plant, _ = go1.make_go1_plant(1e-3)
    from cimpc_drake.systems.go1_force_controller import Go1ForceController

    fc = Go1ForceController(plant, legs)
    assert fc.state_port.size() == 37 and fc.torques_port.size() == 12 and fc.status_port.size() == len(STATUS)
    ctx = fc.CreateDefaultContext()
    with pytest.raises(Exception, match="size"):
        fc.state_port.FixValue(ctx, np.zeros(36))
    b = DiagramBuilder()
    fc2 = b.AddSystem(Go1ForceController(plant, legs))
    src = b.AddSystem(ConstantVectorSource(np.zeros(36)))
    with pytest.raises(Exception, match="size|mismatch"):
        b.Connect(src.get_output_port(), fc2.state_port)
    fc.state_port.FixValue(ctx, np.concatenate([go1.stand_configuration(), np.zeros(18)]))
    fc.plan_port.FixValue(ctx, AbstractValue.Make(stand))  # a Reference is not a ForcePlan
    with pytest.raises(TypeError, match="ForcePlan"):
        fc.Update(ctx, ctx.Clone().get_mutable_state())


@pytest.mark.parametrize("value, expected", [("off", "off"), (False, "off"), ("measured", "measured"),
                                             (" Measured ", "measured"), (0.01, 0.01), ("0.02", 0.02), (0, 0.0)])
def test_latency_values(value, expected):
    assert parse_latency(value) == expected


@pytest.mark.parametrize("value", ["fast", -0.01, math.inf, math.nan, True, 5.0, [0.01]])
def test_bad_latency_values_name_the_field(value):
    with pytest.raises(ValueError, match="latency"):
        LatencyConfig(latency=value)


def test_latency_config_yaml_and_helper_errors(stand, model):
    from pydrake.common.yaml import yaml_load_typed

    assert yaml_load_typed(schema=LatencyConfig, data="latency: 0.01").mode == 0.01
    assert yaml_load_typed(schema=LatencyConfig, data="latency: measured").mode == "measured"
    assert yaml_load_typed(schema=LatencyConfig, data="latency: off").mode == "off"
    with pytest.raises(ValueError, match="period"):
        LatencyConfig(latency=0.01, period=0.0)
    b = DiagramBuilder()
    src = AddReferencePlanSource(b, stand, model)
    assert AddPlanLatency(b, src.plan_port, "off") is src.plan_port
    with pytest.raises(ValueError, match="diagnostics_port"):
        AddPlanLatency(b, src.plan_port, "measured")
    with pytest.raises(ValueError, match="latency"):
        PlanLatency("off")


def test_plan_to_force_plan_system(model, stand):
    class FakePlan:
        q = stand.q[:4]
        u = stand.u[:2]
        gamma = stand.gamma[:2]
        time = 0.25

    conv = PlanToForcePlan(model, stand.h, lambda p: p.time)
    ctx = conv.CreateDefaultContext()
    conv.plan_port.FixValue(ctx, AbstractValue.Make(None))
    assert conv.force_plan_port.Eval(ctx) is None
    conv.plan_port.FixValue(ctx, AbstractValue.Make(FakePlan()))
    fp = conv.force_plan_port.Eval(ctx)
    assert isinstance(fp, ForcePlan) and fp.time == 0.25 and np.allclose(fp.forces, stand.u[:2] / stand.h)
    with pytest.raises(TypeError, match="plan_time"):
        PlanToForcePlan(model, stand.h, 0.25)


def test_diverged_estimate_and_numerical_faults_are_safe_mode(legs, stand, model, monkeypatch):
    """A diverged estimator (finite, absurd: 1e3 m/s, 1e308; a non-unit quaternion) is
    IMPLAUSIBLE_ESTIMATE; normal-mode torques that come out non-finite, or kinematics that
    throw, are NUMERICAL; the torques stay finite and within the limits."""
    plant, _ = go1.make_go1_plant(1e-3)
    from cimpc_drake.systems.go1_force_controller import Go1ForceController

    fc = Go1ForceController(plant, legs)
    ctx = fc.CreateDefaultContext()
    fc.plan_port.FixValue(ctx, AbstractValue.Make(force_plan_from_reference(stand, model, 0.0, 2)))
    x0 = np.concatenate([full_configuration(stand.q[1])[0], np.zeros(18)])

    def tick(x):
        fc.state_port.FixValue(ctx, x)
        nxt = ctx.Clone()
        fc.Update(ctx, nxt.get_mutable_state())
        tau = fc.torques_port.Eval(nxt)
        assert np.isfinite(tau).all() and np.all(np.abs(tau) <= go1.EFFORT_LIMITS + 1e-12)
        return fc.status_port.Eval(nxt)[1]

    assert tick(x0) == Reason.OK
    fast, huge, quat = x0.copy(), x0.copy(), x0.copy()
    fast[19 + 3] = 1e3
    huge[19:] = 1e308
    quat[:4] = [0.5, 0.0, 0.0, 0.0]
    assert tick(fast) == tick(huge) == tick(quat) == Reason.IMPLAUSIBLE_ESTIMATE
    real = fc._normal
    monkeypatch.setattr(fc, "_normal", lambda *a: (np.full(12, np.nan),) + real(*a)[1:])
    assert tick(x0) == Reason.NUMERICAL

    def throws(*a):
        raise RuntimeError("kinematics failed")

    monkeypatch.setattr(fc, "_normal", throws)
    assert tick(x0) == Reason.NUMERICAL
    with pytest.raises(ValueError, match="max_speed"):
        Go1ForceControllerConfig(max_speed=0.0)


def test_balance_wrench_and_its_distribution(legs):
    """The balance feedback's corrections Δλ of three or four stance feet sum to the PD force
    F = K_p (p_des − p_com) + K_d (v_des − v_com) and their moments about the CoM to the PD moment,
    and are the least-norm such forces (in the row space of G); checked on random poses against
    numpy's own linear algebra."""
    from pydrake.math import RollPitchYaw, RotationMatrix

    from cimpc_drake.contact.point_foot import euler_rotation
    from cimpc_drake.systems.go1_force_controller import Go1ForceController

    plant, _ = go1.make_go1_plant(1e-3)
    cfg = Go1ForceControllerConfig(body_kp=[800, 900, 1000], body_kd=[50, 60, 70], attitude_kp=[100, 120, 40],
                                   attitude_kd=[5, 6, 7])
    fc = Go1ForceController(plant, legs, cfg)
    rng = np.random.default_rng(3)
    c = np.array(legs.com_offset)
    for trial in range(50):
        R = RotationMatrix(RollPitchYaw(rng.normal(0, 0.2, 3))).matrix()
        q, v = rng.normal(0, 0.1, 18), rng.normal(0, 0.3, 18)
        pt, w, vt = rng.normal(0, 0.05, 3), rng.normal(0, 0.5, 3), rng.normal(0, 0.3, 3)
        feet = np.array([[0.19, 0.13, 0.0], [0.19, -0.13, 0.0], [-0.19, 0.13, 0.0], [-0.19, -0.13, 0.0]])
        feet += rng.normal(0, 0.02, (4, 3))
        stance = np.ones(4, bool)
        if trial % 2:
            stance[rng.integers(0, 4)] = False  # three or four feet
        d = fc._balance(q, v, R, pt, w, vt, feet, stance)
        assert np.all(d[~stance] == 0.0)
        p_com, v_com = pt + R @ c, vt + np.cross(w, R @ c)
        F = np.array(cfg.body_kp) * (q[:3] - p_com) + np.array(cfg.body_kd) * (v[:3] - v_com)
        Rd = euler_rotation(q[3:6])
        dRd = (euler_rotation(q[3:6] + 1e-7 * v[3:6]) - euler_rotation(q[3:6] - 1e-7 * v[3:6])) / 2e-7
        Wd = dRd @ Rd.T
        w_des = np.array([Wd[2, 1], Wd[0, 2], Wd[1, 0]])
        E = Rd @ R.T
        e = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
        M = R @ (np.array(cfg.attitude_kp) * (R.T @ e) + np.array(cfg.attitude_kd) * (R.T @ (w_des - w)))
        r = feet[stance] - p_com
        tol = 1e-3  # the ε = 1e-6 regularisation of G Gᵀ
        assert np.allclose(d[stance].sum(axis=0), F, rtol=tol, atol=tol)
        assert np.allclose(np.cross(r, d[stance]).sum(axis=0), M, rtol=tol, atol=tol)
        G = np.vstack([np.hstack([np.eye(3)] * len(r)),
                       np.hstack([np.array([[0, -x[2], x[1]], [x[2], 0, -x[0]], [-x[1], x[0], 0]]) for x in r])])
        y = np.linalg.lstsq(G.T, d[stance].reshape(-1), rcond=None)
        assert np.allclose(G.T @ y[0], d[stance].reshape(-1), atol=1e-8)  # least norm: in range(Gᵀ)
