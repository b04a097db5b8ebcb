"""CiMpcController in Diagrams: closed loop, faults, Meshcat recording."""

import dataclasses

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.diagrams import build_pushbot_push, run_scenario
from cimpc_drake.diagrams.common import AddStateVisualizer
from cimpc_drake.planning import Reference
from cimpc_drake.planning.tracking import PlanStatus
from cimpc_drake.robots import get_robot
from cimpc_drake.systems import AddLcpSimulator
from cimpc_drake.systems.cimpc_controller import DIAGNOSTICS, AddCiMpcController, CiMpcConfig

PUSHBOT = get_robot("pushbot").defaults
H_STEP = PUSHBOT.time_step
CONTROLLER = dataclasses.asdict(PUSHBOT.controller)
D = {name: i for i, name in enumerate(DIAGNOSTICS)}


def _hand_built(meshcat=None, q0=(0.1, 0.0), horizon=20):
    spec = get_robot("pushbot")
    model = PlantContactModel.from_spec(spec)
    ref = Reference.constant("pushbot", spec.q_nominal, 30, H_STEP, model.nu, model.nc, model.friction_directions)
    cfg = CiMpcConfig(**{**CONTROLLER, "horizon": horizon,
                         "q_weights": [10.0, 1.0]})
    b = DiagramBuilder()
    sim = AddLcpSimulator(b, model, H_STEP / 2, q0=np.array(q0))
    ctrl = AddCiMpcController(b, model, ref, cfg)
    b.Connect(sim.state_port, ctrl.state_port)
    b.Connect(ctrl.control_port, sim.u_port)
    vis = None
    if meshcat is not None:
        vis, _ = AddStateVisualizer(b, spec, spec.terrain(), sim.state_port, meshcat, planar=True)
    return b, sim, ctrl, vis


def test_hand_built_diagram_records_the_robot(tmp_path):
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    b, sim, ctrl, vis = _hand_built(meshcat)
    simulator = Simulator(b.Build())
    vis.StartRecording()
    simulator.AdvanceTo(1.0)
    vis.StopRecording()
    vis.PublishRecording()
    path = tmp_path / "pushbot.html"
    path.write_text(meshcat.StaticHtml())
    html = path.read_text()
    assert len(html) > 100_000
    assert "animation" in html and "pole" in html and "arm" in html
    ctx = sim.GetMyContextFromRoot(simulator.get_context())
    x = sim.state_port.Eval(ctx)
    assert abs(x[0]) < 0.1  # on its way back to upright


def test_nan_state_estimate_holds_a_safe_command():
    class NanAfter(LeafSystem):  # passes the state through, NaN between 0.2 s and 0.3 s
        def __init__(self, n):
            super().__init__()
            self.inp = self.DeclareVectorInputPort("x", n)
            self.DeclareVectorOutputPort("y", n, self.Calc)

        def Calc(self, context, out):
            x = self.inp.Eval(context).copy()
            if 0.2 <= context.get_time() < 0.3:
                x[:] = np.nan
            out.SetFromVector(x)

    spec = get_robot("pushbot")
    model = PlantContactModel.from_spec(spec)
    ref = Reference.constant("pushbot", spec.q_nominal, 30, H_STEP, model.nu, model.nc, model.friction_directions)
    b = DiagramBuilder()
    sim = AddLcpSimulator(b, model, H_STEP / 2, q0=np.array([0.05, 0.0]))
    ctrl = AddCiMpcController(b, model, ref, CiMpcConfig(**{**CONTROLLER, "horizon": 20,
                                                            "q_weights": [10.0, 1.0]}))
    filt = b.AddSystem(NanAfter(4))
    b.Connect(sim.state_port, filt.inp)
    b.Connect(filt.get_output_port(), ctrl.state_port)
    b.Connect(ctrl.control_port, sim.u_port)
    simulator = Simulator(b.Build())
    simulator.AdvanceTo(0.25)
    cctx = ctrl.GetMyContextFromRoot(simulator.get_context())
    diag = ctrl.diagnostics_port.Eval(cctx)
    assert diag[D["state_fault"]] == 1 and diag[D["fallback"]] == 1
    assert np.all(np.isfinite(ctrl.control_port.Eval(cctx)))
    simulator.AdvanceTo(1.0)  # the run goes on and recovers
    diag = ctrl.diagnostics_port.Eval(cctx)
    assert diag[D["state_fault"]] == 0 and diag[D["fallback"]] == 0
    assert np.all(np.isfinite(sim.state_port.Eval(sim.GetMyContextFromRoot(simulator.get_context()))))


def test_singular_kkt_is_a_newton_failure_with_fallback(monkeypatch):
    b, sim, ctrl, _ = _hand_built()

    def broken(K, rhs):
        raise RuntimeError("singular KKT (forced)")

    monkeypatch.setattr(ctrl.optimizer, "_factor_solve", broken)
    simulator = Simulator(b.Build())
    simulator.AdvanceTo(0.2)
    cctx = ctrl.GetMyContextFromRoot(simulator.get_context())
    diag = ctrl.diagnostics_port.Eval(cctx)
    assert diag[D["plan_status"]] == PlanStatus.NEWTON_FAILURE and diag[D["fallback"]] == 1
    assert np.all(np.isfinite(ctrl.control_port.Eval(cctx)))


def test_lcp_non_convergence_is_reported():
    from cimpc_drake.lcp import LcpSolverOptions

    b, sim, ctrl, _ = _hand_built(q0=(0.3, 0.0))
    ctrl.optimizer.lcp_options = LcpSolverOptions.relaxed(1e-4, max_iterations=1, centrality_tol=1e-14)  # forced
    simulator = Simulator(b.Build())
    simulator.AdvanceTo(0.2)
    cctx = ctrl.GetMyContextFromRoot(simulator.get_context())
    diag = ctrl.diagnostics_port.Eval(cctx)
    assert diag[D["lcp_failures"]] > 0
    assert np.all(np.isfinite(ctrl.control_port.Eval(cctx)))
    assert np.all(np.isfinite(sim.state_port.Eval(sim.GetMyContextFromRoot(simulator.get_context()))))


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["lcp", "drake"])
def test_pushbot_push_scenario_recovers_using_the_wall(plant):
    """After every push the pole is back within 0.05 rad within 2 s, touching a wall on the way."""
    sc = build_pushbot_push(plant=plant)
    res = run_scenario(sc, 12.0)
    assert res.success, res.failure_reason
    s = res.summary(sc.reference, 40.0)
    assert s["policy"]["fallbacks"] == 0  # solve times: benchmarks/policy.py
    assert res.forces[:, :2].max() > 1.0  # newtons on a wall


@pytest.mark.slow
def test_pushbot_without_contact_in_the_planner_does_not_recover():
    """The contrast run: the same pushes, the planner's walls out of reach — the weak pole
    motor cannot bring the pole back, so the contact in the model is what saves it."""
    sc = build_pushbot_push(planner_contact=False)
    res = run_scenario(sc, 12.0)
    assert not res.success
    assert "upright" in res.failure_reason or "fell" in res.failure_reason


def test_config_validation():
    spec = get_robot("pushbot")
    model = PlantContactModel.from_spec(spec)
    ref = Reference.constant("pushbot", spec.q_nominal, 30, H_STEP, model.nu, model.nc, model.friction_directions)
    with pytest.raises(ValueError, match="q_weights"):
        AddCiMpcController(DiagramBuilder(), model, ref, CiMpcConfig(horizon=10, q_weights=[1.0],
                                                                      v_weights=[1.0, 1.0], u_weights=[1.0, 1.0]))
    with pytest.raises(ValueError, match="input_limits"):
        AddCiMpcController(DiagramBuilder(), model, ref, CiMpcConfig(**{**CONTROLLER,
                                                                        "input_limits": [1.0, -1.0]}))
    with pytest.raises(ValueError, match="duration"):
        run_scenario(build_pushbot_push(), -1.0)
    with pytest.raises(ValueError, match="plant"):
        build_pushbot_push(plant="mujoco")


def test_contact_height_heuristic_moves_the_planner_surface():
    """Eq. 38: an impact (normal impulse above the threshold) sets a_c = −φ_c(q)."""
    from pydrake.systems.primitives import ConstantVectorSource

    spec = get_robot("pushbot")
    model = PlantContactModel.from_spec(spec)
    ref = Reference.constant("pushbot", spec.q_nominal, 30, H_STEP, model.nu, model.nc, model.friction_directions)
    cfg = CiMpcConfig(**{**CONTROLLER, "horizon": 10, "q_weights": [10.0, 1.0],
                         "impact_threshold": 0.05})
    b = DiagramBuilder()
    q0 = np.array([0.1, 0.3])  # arm end at x = sin 0.1 + 0.3 cos 0.1, 0.1 m from the right wall
    sim = AddLcpSimulator(b, model, H_STEP / 2, q0=q0)
    ctrl = AddCiMpcController(b, model, ref, cfg)
    forces = b.AddSystem(ConstantVectorSource(np.array([0.0, 5.0])))  # "measured": right contact hit
    b.Connect(forces.get_output_port(), ctrl.contact_forces_port)
    b.Connect(sim.state_port, ctrl.state_port)
    b.Connect(ctrl.control_port, sim.u_port)
    simulator = Simulator(b.Build())
    simulator.AdvanceTo(0.0)
    cctx = ctrl.GetMyContextFromRoot(simulator.get_context())
    a = ctrl.contact_offsets_port.Eval(cctx)
    phi = model.evaluate(q0).phi
    assert a[0] == 0.0
    assert a[1] == pytest.approx(-phi[1], abs=1e-9) and a[1] < -0.05


@pytest.mark.parametrize("plant", ["lcp", "drake"])
@pytest.mark.parametrize("scenario,duration,min_progress", [
    ("hopper-forward", 3.0, 0.25),  # about 0.1 m per 0.92 s hop
    ("hopper3d-forward", 3.0, 0.25),  # 3-D hopper, 0.1 m per 0.92 s hop along x
    ("quadruped-forward", 2.0, 0.3),  # 0.185 m per 0.94 s gait cycle
    ("biped-walk", 2.0, 0.3),  # 0.224 m per 1.12 s gait cycle (0.2 m/s)
])
def test_gait_scenario_moves_forward_like_its_reference(scenario, duration, min_progress, plant):
    """A generated forward gait under CI-MPC: no fall, forward progress within the scenario's
    tolerance (20 %, 25 % for the 3-D hopper) of the reference's, q_rms within the scenario's bound (its success criterion), no fallbacks."""
    from cimpc_drake.diagrams import SCENARIOS

    sc = SCENARIOS[scenario](plant=plant)
    res = run_scenario(sc, duration)
    assert res.success, res.failure_reason
    s = res.summary(sc.reference, sc.reference.h * 1e3)
    assert s["tracking"]["x_progress_m"] > min_progress
    assert s["policy"]["fallbacks"] == 0


@pytest.mark.parametrize("plant", ["lcp", "drake"])
def test_hopper_in_place_tracks_its_generated_reference(plant):
    """CI-MPC on the trajectory-optimised hopping reference, on both plants."""
    from cimpc_drake.diagrams import build_hopper_in_place

    sc = build_hopper_in_place(plant=plant)
    res = run_scenario(sc, 2.0)
    assert res.success, res.failure_reason
    s = res.summary(sc.reference, 10.0)
    assert s["tracking"]["q_rms"] < 0.02
    assert s["policy"]["fallbacks"] == 0 and s["policy"]["lcp_failures"] == 0
    assert res.x[:, 1].max() > 0.9  # it really hops (apex of the reference: 1.036 m)


def test_config_round_trips_through_yaml(tmp_path):
    from pydrake.common.yaml import yaml_dump_typed

    cfg = CiMpcConfig(**CONTROLLER)
    path = tmp_path / "pushbot.yaml"
    path.write_text(yaml_dump_typed(cfg))
    assert CiMpcConfig.from_yaml(str(path)) == cfg
    partial = CiMpcConfig.from_yaml("horizon: 12\nq_weights: [1.0, 2.0]\n")
    assert partial.horizon == 12 and partial.kappa == CiMpcConfig().kappa


def test_planner_joint_limits_option():
    """CiMpcConfig.joint_limits (issue 20): the planner's time-varying LCP then carries one
    complementarity pair per finite joint limit of the plant; bad values are a ValueError."""
    import dataclasses

    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.robots import get_robot
    from cimpc_drake.systems.cimpc_controller import CiMpcController
    from cimpc_drake.tasks import load_reference

    spec = get_robot("hopper")
    model = PlantContactModel.from_spec(spec)
    ref = load_reference("hopper_in_place")
    cfg = spec.defaults.controller
    plain = CiMpcController(model, ref, cfg)
    limited = CiMpcController(model, ref, dataclasses.replace(cfg, joint_limits=True))
    assert plain.tvlcp.layout.nl == 0 and limited.tvlcp.layout.nl == 2  # the leg's 0.1 m and 1 m stops
    q = ref.q[1].copy()
    q[3] = 0.12  # leg compressed near its stop: the limited plan keeps it there or above
    plan = limited.optimizer.solve(0, q, q)
    assert np.all(np.isfinite(plan.u)) and plan.q[2:, 3].min() >= 0.1 - 1e-3
    with pytest.raises(ValueError, match="joint_limits"):
        CiMpcController(model, ref, dataclasses.replace(cfg, joint_limits="yes"))


def test_track_error_max_caps_the_error_the_cost_sees():
    """CiMpcConfig.track_error_max (issue 20): a state 0.2 m off the reference's x is planned
    for as if it were the cap (5 cm) off: the reference is shifted by the rest; within the
    cap nothing changes; bad caps are a ValueError naming the field."""
    import dataclasses

    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.robots import get_robot
    from cimpc_drake.systems.cimpc_controller import CiMpcController
    from cimpc_drake.tasks import load_reference

    spec = get_robot("hopper")
    model = PlantContactModel.from_spec(spec)
    ref = load_reference("hopper_in_place")
    cfg = dataclasses.replace(spec.defaults.controller, track_error_max=[0.05, np.inf, np.inf, np.inf])
    ctrl = CiMpcController(model, ref, cfg)
    q = ref.q[1].copy()
    q[0] += 0.2
    shift = ctrl._target_shift(ctrl.optimizer, 0, q)
    np.testing.assert_allclose(shift, [0.15, 0.0, 0.0, 0.0], atol=1e-12)
    near = ref.q[1].copy()
    near[0] += 0.03
    assert ctrl._target_shift(ctrl.optimizer, 0, near) is None
    capped = ctrl.optimizer.solve(0, q - ref.h * (ref.q[1] - ref.q[0]) / ref.h, q, target_shift=shift)
    q5 = q.copy()
    q5[0] -= 0.15  # the same state 5 cm off: on flat ground the same plan, moved in x
    as_cap = ctrl.optimizer.solve(0, q5 - (ref.q[1] - ref.q[0]), q5)
    np.testing.assert_allclose(capped.u, as_cap.u, atol=1e-6)
    np.testing.assert_allclose(capped.q[2:, 0] - 0.15, as_cap.q[2:, 0], atol=1e-6)
    for bad in ([0.05], [0.05, 0.0, 1.0, 1.0], [np.nan] * 4, "x", ["a", "b", "c", "d"]):
        with pytest.raises(ValueError, match="track_error_max"):
            CiMpcController(model, ref, dataclasses.replace(cfg, track_error_max=bad))
