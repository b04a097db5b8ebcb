"""Cross-check: the same robot model and feedback law in Drake's MultibodyPlant and the LcpSimulator.

(a) ``add_robot_plant`` at 1 ms (point contact, SAP solver, Drake's compliant
point contact); (b) the LcpSimulator (rigid complementarity contact, eq. 11) on
``PlantContactModel.from_spec`` at h = 0.01, kappa = 1e-6. One feedback
LeafSystem (:class:`FeedbackLaw`) drives both from their (q, v) outputs; the
robot input vector reaches the MultibodyPlant through ``AddRobotInputs``
(joint actuation plus external body torques).

The helpers here are also used by ``benchmarks/crosscheck_report.py``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pytest
from pydrake.multibody.plant import ContactModel, DiscreteContactSolver
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from cimpc_drake.constants import GRAVITY
from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.contact.plant import add_robot_plant
from cimpc_drake.contact.points import BodyTorqueInput
from cimpc_drake.robots import get_robot
from cimpc_drake.systems import AddLcpSimulator, AddRobotInputs, BodyTorqueApplier
from cimpc_drake.systems.lcp_simulator import SIM_DIAGNOSTICS

G = GRAVITY
LEGGED_LCP_STEP = 0.002  # s
LCP_STEP = 0.01
LCP_KAPPA = 1e-6
DRAKE_STEP = 1e-3
SAMPLE = 0.01  # common sample period of both trajectories
FORCE_THRESHOLD = 1.0  # N: a contact "is in contact" above this normal force
# Joint PD gains (kp, kd) by joint kind. The suggested uniform kp = 100, kd = 5 is unstable
# when sampled every 10 ms (spectral radius 18 quadruped, 32 biped; the biped's is 1.8 even
# at 1 ms): the light calves / feet swing in flight. These are inside the 10 ms stability
# region (see sampled_pd_spectral_radius) and the stance is held by a static feedforward.
PD_GAINS = {
    "quadruped": {"hip": (100.0, 1.0), "knee": (30.0, 0.2)},
    "biped": {"hip": (100.0, 2.0), "knee": (100.0, 1.5), "ankle": (20.0, 0.1)},
}


# ----------------------------------------------------------------------------- feedback laws
class FeedbackLaw(LeafSystem):
    """u = law(q, v) from a (q, v) state input; direct feedthrough (no internal state)."""

    def __init__(self, nq: int, nu: int, law):
        super().__init__()
        self._nq, self._law = nq, law
        self.state_port = self.DeclareVectorInputPort("state", 2 * nq)
        self.u_port = self.DeclareVectorOutputPort(
            "u", nu, self._calc, prerequisites_of_calc={self.input_port_ticket(self.state_port.get_index())}
        )

    def _calc(self, context, output):
        x = self.state_port.Eval(context)
        output.SetFromVector(self._law(x[: self._nq], x[self._nq :]))


def hopper_law(spec):
    """Leg force 3.0 g + 300 (0.5 - r) - 30 r_dot, body torque 0 (inputs in spec order)."""
    ir = spec.position_names.index("leg_extension")
    ku = spec.input_names.index("leg_extension")
    nu = spec.nu

    def law(q, v):
        u = np.zeros(nu)
        u[ku] = 3.0 * G + 300.0 * (0.5 - q[ir]) - 30.0 * v[ir]
        return u

    return law


def pd_gains(spec) -> tuple[np.ndarray, np.ndarray]:
    """(kp, kd) per input (``spec.inputs`` order) from PD_GAINS (joint kind = name before '_')."""
    table = PD_GAINS[spec.name]
    kp = np.array([table[u.split("_")[0]][0] for u in spec.inputs])
    kd = np.array([table[u.split("_")[0]][1] for u in spec.inputs])
    return kp, kd


def static_torques(spec, model=None) -> np.ndarray:
    """Joint torques (spec.inputs order) holding ``q_nominal`` in static equilibrium on all stance contacts.

    Least-norm solution of B u + Jn^T gamma + T^T f = C(q_nominal, 0) (= -gravity
    forces) over inputs u, normal forces gamma and in-plane tangential forces f.
    """
    model = PlantContactModel.from_spec(spec) if model is None else model
    terms = model.evaluate(np.array(spec.q_nominal))
    stance = [i for i, c in enumerate(spec.contacts) if c in spec.stance_contacts]
    d = model.friction_directions
    T = terms.P[0::2].reshape(model.nc, d // 2, model.nq)[stance].reshape(-1, model.nq)
    A = np.hstack([terms.B, terms.Jn[stance].T, T.T])
    x = np.linalg.lstsq(A, terms.C, rcond=None)[0]
    assert np.allclose(A @ x, terms.C, atol=1e-9)
    return x[: model.nu]


def joint_pd_law(spec, kp: float, kd: float, u_ff=None):
    """u_j = u_ff_j + kp (q_nominal_j - q_j) - kd v_j for every actuated joint, ``spec.inputs`` order."""
    idx = np.array([spec.position_names.index(u) for u in spec.inputs])
    q_ref = np.array(spec.q_nominal)[idx]
    u_ff = np.zeros(len(idx)) if u_ff is None else np.asarray(u_ff, dtype=float)

    def law(q, v):
        return u_ff + kp * (q_ref - q[idx]) - kd * v[idx]

    return law


def sampled_pd_spectral_radius(spec, kp, kd, h: float, model=None) -> float:
    """Spectral radius of the free-flight loop of the joint PD sampled every h and held.

    Both simulators evaluate the law on their state at the start of a step and
    hold u over it (the LcpSimulator by design, the MultibodyPlant because the
    actuation input is sampled at each discrete step), with v the backward
    difference: q+ = 2 q - q- - h^2 M^-1 (K q + D (q - q-)/h) near q_nominal
    (no contact, gravity and feedforward drop out of the variation). Stable iff
    the radius is <= 1 (the free-floating base adds eigenvalues exactly 1).
    """
    model = PlantContactModel.from_spec(spec) if model is None else model
    M = model.evaluate(np.array(spec.q_nominal)).M
    n = M.shape[0]
    idx = [spec.position_names.index(u) for u in spec.inputs]
    K = np.zeros((n, n))
    D = np.zeros((n, n))
    K[idx, idx] = kp
    D[idx, idx] = kd
    W = np.linalg.inv(M)
    A = np.block([
        [2.0 * np.eye(n) - h * h * W @ K - h * W @ D, h * W @ D - np.eye(n)],
        [np.eye(n), np.zeros((n, n))],
    ])
    return float(np.abs(np.linalg.eigvals(A)).max())


# ----------------------------------------------------------------------------- runs
@dataclass
class Run:
    """A simulated trajectory sampled every SAMPLE seconds."""

    t: np.ndarray
    q: np.ndarray  # (T, nq)
    normal_forces: dict  # final normal force per contact name (N)
    wall_time: float  # s, simulation only (AdvanceTo calls)
    info: dict = field(default_factory=dict)

    def contact_set(self, threshold: float = FORCE_THRESHOLD) -> set:
        return {n for n, f in self.normal_forces.items() if f > threshold}


def _sample_times(duration: float) -> np.ndarray:
    return np.round(np.arange(0.0, duration + 0.5 * SAMPLE, SAMPLE), 10)


def run_drake(spec, law, q0, duration: float, *, time_step: float = DRAKE_STEP,
              approximation: str | None = None, point_stiffness: float | None = None) -> Run:
    """MultibodyPlant (add_robot_plant) driven by ``law``; positions sampled every SAMPLE s."""
    builder = DiagramBuilder()
    plant, scene_graph, mi = add_robot_plant(
        builder, spec, time_step=time_step, discrete_contact_approximation=approximation,
        point_stiffness=point_stiffness,
    )
    inputs = AddRobotInputs(builder, plant, spec, mi)
    ctrl = builder.AddSystem(FeedbackLaw(spec.nq, spec.nu, law))
    builder.Connect(plant.get_state_output_port(mi), ctrl.state_port)
    builder.Connect(ctrl.u_port, inputs.u_port)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    plant.SetPositions(pctx, mi, np.asarray(q0, dtype=float))
    plant.SetVelocities(pctx, mi, np.zeros(spec.nq))
    sim.Initialize()
    ts = _sample_times(duration)
    qs = [plant.GetPositions(pctx, mi).copy()]
    wall = time.perf_counter()
    for t in ts[1:]:
        sim.AdvanceTo(t)
        qs.append(plant.GetPositions(pctx, mi).copy())
    wall = time.perf_counter() - wall
    # normal force per contact name (the sphere geometries carry the contact names)
    inspector = scene_graph.model_inspector()
    forces = {c.name: 0.0 for c in spec.contacts}
    results = plant.get_contact_results_output_port().Eval(pctx)
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        pp = info.point_pair()
        n = abs(float(info.contact_force() @ pp.nhat_BA_W))
        for g in (pp.id_A, pp.id_B):
            name = inspector.GetName(g).split("::")[-1]
            if name in forces:
                forces[name] += n
    info = {
        "solver": str(plant.get_discrete_contact_solver()),
        "approximation": str(plant.get_discrete_contact_approximation()),
        "contact_model": str(plant.get_contact_model()),
        "plant_time_step": plant.time_step(),
    }
    return Run(ts, np.array(qs), forces, wall, info)


def run_lcp(spec, law, q0, duration: float, *, h: float = LCP_STEP, kappa: float = LCP_KAPPA,
            model=None) -> Run:
    """LcpSimulator on PlantContactModel.from_spec(spec) driven by ``law``."""
    model = PlantContactModel.from_spec(spec) if model is None else model
    builder = DiagramBuilder()
    sim_sys = AddLcpSimulator(builder, model, h, kappa=kappa, q0=np.asarray(q0, dtype=float))
    ctrl = builder.AddSystem(FeedbackLaw(spec.nq, spec.nu, law))
    builder.Connect(sim_sys.state_port, ctrl.state_port)
    builder.Connect(ctrl.u_port, sim_sys.u_port)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    sctx = sim_sys.GetMyContextFromRoot(ctx)
    sim.Initialize()
    ts = _sample_times(duration)
    nq = spec.nq
    qs = [sim_sys.state_port.Eval(sctx)[:nq].copy()]
    failed = 0
    wall = time.perf_counter()
    for t in ts[1:]:
        sim.AdvanceTo(t)
        qs.append(sim_sys.state_port.Eval(sctx)[:nq].copy())
        failed += int(sim_sys.diagnostics_port.Eval(sctx)[SIM_DIAGNOSTICS.index("step_status")] != 0)
    wall = time.perf_counter() - wall
    fn = sim_sys.normal_forces_port.Eval(sctx)
    forces = {c.name: float(f) for c, f in zip(spec.contacts, fn)}
    return Run(ts, np.array(qs), forces, wall, {"failed_steps": failed, "h": h, "kappa": kappa})


# ----------------------------------------------------------------------------- scenarios
def hopper_drop(duration: float = 2.0, height: float = 0.3, **drake_kwargs):
    spec = get_robot("hopper")
    q0 = np.array(spec.q_nominal)
    q0[1] += height
    law = hopper_law(spec)
    return spec, run_drake(spec, law, q0, duration, **drake_kwargs), run_lcp(spec, law, q0, duration)


def legged_drop(name: str, duration: float = 1.0, height: float = 0.1, kp: float | None = None,
                kd: float | None = None, feedforward: bool = True, **drake_kwargs):
    spec = get_robot(name)
    q0 = np.array(spec.q_nominal)
    q0[spec.position_names.index("base_z")] += height
    gkp, gkd = pd_gains(spec)
    kp = gkp if kp is None else kp
    kd = gkd if kd is None else kd
    law = joint_pd_law(spec, kp, kd, static_torques(spec) if feedforward else None)
    # the feedback law runs at each simulator's step: 1 ms in Drake; the LcpSimulator at
    # LEGGED_LCP_STEP keeps the two closed loops comparable (at 10 ms they differ by the
    # sampling of the PD law more than by the contact physics)
    # the SDF joint limits, enforced by Drake, are enforced by the LcpSimulator too
    model = PlantContactModel.from_spec(spec, joint_limits=True)
    return spec, run_drake(spec, law, q0, duration, **drake_kwargs), run_lcp(spec, law, q0, duration,
                                                                             h=LEGGED_LCP_STEP, model=model)


def compare(spec, drake: Run, lcp: Run) -> dict:
    """Differences (Drake - LCP) of base height and pitch, sampled at common times."""
    assert np.allclose(drake.t, lcp.t)
    iz = spec.position_names.index("base_z")
    ip = spec.position_names.index("base_pitch")
    dz = drake.q[:, iz] - lcp.q[:, iz]
    dp = drake.q[:, ip] - lcp.q[:, ip]
    return {
        "final_height_drake": float(drake.q[-1, iz]),
        "final_height_lcp": float(lcp.q[-1, iz]),
        "final_height_diff": float(dz[-1]),
        "final_pitch_drake": float(drake.q[-1, ip]),
        "final_pitch_lcp": float(lcp.q[-1, ip]),
        "final_pitch_diff": float(dp[-1]),
        "height_diff_max": float(np.abs(dz).max()),
        "height_diff_rms": float(np.sqrt(np.mean(dz**2))),
        "pitch_diff_max": float(np.abs(dp).max()),
        "final_q_drake": drake.q[-1].tolist(),
        "final_q_lcp": lcp.q[-1].tolist(),
        "normal_forces_drake": drake.normal_forces,
        "normal_forces_lcp": lcp.normal_forces,
        "contacts_drake": sorted(drake.contact_set()),
        "contacts_lcp": sorted(lcp.contact_set()),
        "wall_time_drake": drake.wall_time,
        "wall_time_lcp": lcp.wall_time,
        "drake": drake.info,
        "lcp": lcp.info,
    }


# ----------------------------------------------------------------------------- tests
@pytest.fixture(scope="module")
def hopper_runs():
    return hopper_drop()


def test_drake_plant_uses_point_contact_and_sap():
    spec = get_robot("hopper")
    plant, _, _ = add_robot_plant(DiagramBuilder(), spec, time_step=DRAKE_STEP)
    assert plant.get_contact_model() == ContactModel.kPoint
    assert plant.get_discrete_contact_solver() == DiscreteContactSolver.kSap
    assert plant.time_step() == DRAKE_STEP


def test_hopper_rest_height_agrees(hopper_runs):
    spec, drake, lcp = hopper_runs
    d = compare(spec, drake, lcp)
    assert lcp.info["failed_steps"] <= 2  # measured 1 of 500 (taken by the eq. 12 fallback, reported)
    assert drake.info["solver"].endswith("kSap") and drake.info["contact_model"].endswith("kPoint")
    # the drop really happened and both came to rest on the foot, upright
    assert lcp.q[:, 1].min() < spec.q_nominal[1] - 0.01
    assert abs(d["final_height_diff"]) < 2e-3, d
    assert abs(d["final_pitch_drake"]) < 1e-6 and abs(d["final_pitch_lcp"]) < 1e-6
    assert drake.contact_set() == lcp.contact_set() == {"foot"}
    assert drake.normal_forces["foot"] == pytest.approx(3.3 * G, rel=0.02)
    assert lcp.normal_forces["foot"] == pytest.approx(3.3 * G, rel=1e-3)
    # recorded (not tight) trajectory difference: compliant 1 ms vs rigid 10 ms contact
    assert d["height_diff_max"] < 0.05, d


@pytest.mark.parametrize("name", ["quadruped", "biped"])
def test_pd_gains_are_stable_at_the_lcp_step(name):
    spec = get_robot(name)
    kp, kd = pd_gains(spec)
    assert sampled_pd_spectral_radius(spec, kp, kd, LCP_STEP) <= 1.0 + 1e-6
    assert sampled_pd_spectral_radius(spec, kp, kd, DRAKE_STEP) <= 1.0 + 1e-6
    # the uniform kp = 100, kd = 5 is not (why the gains above are per joint kind)
    assert sampled_pd_spectral_radius(spec, 100.0, 5.0, LCP_STEP) > 10.0


@pytest.mark.parametrize("name", ["quadruped", "biped"])
def test_legged_drop_same_contact_state(name):
    spec, drake, lcp = legged_drop(name)
    d = compare(spec, drake, lcp)
    assert lcp.info["failed_steps"] <= 2  # measured 1 of 500 (taken by the eq. 12 fallback, reported)
    feet = set(spec.contact_names)
    assert drake.contact_set() == lcp.contact_set() == feet, d
    # both still standing (the biped is not at rest at 1 s: see the report)
    assert abs(d["final_pitch_drake"]) < 0.35 and abs(d["final_pitch_lcp"]) < 0.35, d
    assert abs(d["final_height_diff"]) < 0.03, d


@pytest.mark.parametrize("name", ["quadruped", "biped"])
def test_passive_drop_same_contact_state(name):
    """No control at all: the legs fold onto their joint limits (enforced by both simulators);
    after 1 s the same contacts carry load in both."""
    spec, drake, lcp = legged_drop(name, kp=0.0, kd=0.0, feedforward=False)
    d = compare(spec, drake, lcp)
    assert drake.contact_set() == lcp.contact_set(), d
    assert lcp.info["failed_steps"] <= 5, d  # measured: 3 of 500 (quadruped), 0 (biped); eq. 12 fallback


# ----------------------------------------------------------------------------- BodyTorqueApplier
def test_body_torque_applier_matches_contact_model_input_map():
    """A pure body torque on the hopper in the MultibodyPlant equals the PlantContactModel B column."""
    from pydrake.systems.primitives import ConstantVectorSource

    spec = get_robot("hopper")
    builder = DiagramBuilder()
    plant, _, mi = add_robot_plant(builder, spec, time_step=DRAKE_STEP)
    app = AddRobotInputs(builder, plant, spec, mi)
    u = np.array([2.0, 7.0])  # body torque, leg force
    src = builder.AddSystem(ConstantVectorSource(u))
    builder.Connect(src.get_output_port(), app.u_port)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    q = np.array([0.1, 2.0, 0.4, 0.6])  # in the air, pitched
    plant.SetPositions(pctx, mi, q)
    forces = app.spatial_forces_port.Eval(app.GetMyContextFromRoot(ctx))
    assert len(forces) == 1
    tau = plant.CalcGeneralizedForces(pctx, _multibody_forces(plant, pctx, forces))
    B = PlantContactModel.from_spec(spec).evaluate(q).B
    np.testing.assert_allclose(tau, B[:, 0] * u[0], atol=1e-12)
    assert tau[2] == pytest.approx(2.0)  # the torque acts on the pitch coordinate only
    act = app.actuation_port.Eval(app.GetMyContextFromRoot(ctx))
    np.testing.assert_allclose(plant.MakeActuationMatrix() @ act, B[:, 1] * u[1], atol=1e-12)


def _multibody_forces(plant, context, spatial_forces):
    from pydrake.multibody.tree import MultibodyForces_

    mbf = MultibodyForces_[float](plant)
    for f in spatial_forces:
        body = plant.get_body(f.body_index)
        # F_Bq_W applied at Bq = Bo (p_BoBq_B = 0 here)
        assert np.allclose(f.p_BoBq_B, 0.0)
        body.AddInForce(context, np.zeros(3), f.F_Bq_W, plant.world_frame(), mbf)
    return mbf


def test_body_torque_applier_drives_pitch_like_the_lcp_simulator():
    """Hopper in flight with a constant body torque: same pitch after 0.2 s in both simulators."""
    spec = get_robot("hopper")
    q0 = np.array(spec.q_nominal)
    q0[1] += 5.0  # high above the ground for the whole run
    ku = spec.input_names.index("body_torque")

    def law(q, v):
        u = np.zeros(spec.nu)
        u[ku] = 0.5
        return u

    drake = run_drake(spec, law, q0, 0.2)
    lcp = run_lcp(spec, law, q0, 0.2)
    ip = spec.position_names.index("base_pitch")
    # free rotation about the system COM: I = 0.75 + 0.075 + (3.0 * 0.3 / 3.3) r^2, r = 0.5
    alpha = 0.5 / (0.825 + 0.9 / 3.3 * 0.25)
    exact = 0.5 * alpha * 0.2**2
    n = round(0.2 / LCP_STEP)
    assert drake.q[-1, ip] == pytest.approx(exact, rel=0.02)
    # implicit-position Euler at h: h^2 alpha n (n + 1) / 2
    assert lcp.q[-1, ip] == pytest.approx(LCP_STEP**2 * alpha * n * (n + 1) / 2, rel=0.03)


def test_body_torque_applier_bad_inputs():
    spec = get_robot("hopper")
    plant, _, mi = add_robot_plant(DiagramBuilder(), spec)
    with pytest.raises(ValueError, match="not in inputs"):
        BodyTorqueApplier(plant, (spec.inputs[0],), mi)
    with pytest.raises(ValueError, match="body 'nope'"):
        BodyTorqueApplier(plant, (BodyTorqueInput("t", "nope", (0, 1, 0)), "leg_extension"), mi)
    with pytest.raises(ValueError, match="no actuator"):
        BodyTorqueApplier(plant, ("base_pitch", "leg_extension"), mi)
