"""State lives in the Context: one diagram, several contexts, no cross-talk.

The pushbot push-recovery diagram (LcpSimulator + CiMpcController) run from two
initial states: advancing the two contexts interleaved (A, B, A, B, ...) gives
exactly the trajectories of two separate runs.  Then two controllers (and two
simulators) with their own names in one diagram."""

from __future__ import annotations

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.diagrams import build_pushbot_push
from cimpc_drake.planning import Reference
from cimpc_drake.robots import get_robot
from cimpc_drake.systems import AddLcpSimulator
from cimpc_drake.systems.cimpc_controller import AddCiMpcController

STARTS = {"A": (0.15, 0.0), "B": (-0.1, 0.05)}  # (pole angle, arm extension)
END = 1.2  # s
CHUNK = 0.04  # s: one controller period per turn


def _run(sc, contexts: dict, order):
    sims = {k: Simulator(sc.diagram, ctx) for k, ctx in contexts.items()}
    for s in sims.values():
        s.Initialize()
    t = 0.0
    while t < END - 1e-9:
        t = min(t + CHUNK, END)
        for k in order:
            sims[k].AdvanceTo(t)
    return {k: (sc.state_log.FindLog(c).data().copy(), sc.diag_log.FindLog(c).data().copy())
            for k, c in contexts.items()}


def _contexts(sc, keys):
    sim = sc.diagram.GetSubsystemByName("lcp_simulator")
    out = {}
    for k in keys:
        ctx = sc.diagram.CreateDefaultContext()
        sim.SetInitialState(sim.GetMyMutableContextFromRoot(ctx), np.array(STARTS[k]))
        out[k] = ctx
    return out


def test_two_contexts_interleaved_equal_two_separate_runs():
    sc = build_pushbot_push(plant="lcp", push_times=(0.3,), push_impulses=(1.0,))
    together = _run(sc, _contexts(sc, "AB"), "AB")
    alone = {k: _run(sc, _contexts(sc, k), k)[k] for k in "AB"}
    for k in "AB":
        x_t, d_t = together[k]
        x_a, d_a = alone[k]
        assert x_t.shape == x_a.shape and x_t.shape[1] > 10
        np.testing.assert_array_equal(x_t, x_a)  # the trajectory, bit for bit
        # the controller's records (everything but the measured times) too
        from cimpc_drake.systems.cimpc_controller import DIAGNOSTICS

        keep = [i for i, n in enumerate(DIAGNOSTICS) if not n.endswith("_ms")]
        np.testing.assert_array_equal(d_t[keep], d_a[keep])
    assert np.abs(together["A"][0] - together["B"][0]).max() > 0.1  # the two runs really differ


def test_two_controllers_share_one_diagram():
    """Two pushbots, each with its own simulator and controller, named apart, in one diagram."""
    spec = get_robot("pushbot")
    model = PlantContactModel.from_spec(spec)
    h = spec.defaults.time_step
    ref = Reference.constant("pushbot", spec.q_nominal, 30, h, model.nu, model.nc, model.friction_directions)
    b = DiagramBuilder()
    pairs = {}
    for k, q0 in STARTS.items():
        sim = AddLcpSimulator(b, model, h / 2, q0=np.array(q0), name=f"sim_{k}")
        ctrl = AddCiMpcController(b, model, ref, spec.defaults.controller, name=f"cimpc_{k}")
        b.Connect(sim.state_port, ctrl.state_port)
        b.Connect(ctrl.control_port, sim.u_port)
        pairs[k] = (sim, ctrl)
    diagram = b.Build()
    assert {s.get_name() for s in diagram.GetSystems()} >= {"sim_A", "sim_B", "cimpc_A", "cimpc_B"}
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.0)
    ctx = simulator.get_context()
    for k, (sim, _) in pairs.items():
        q = sim.state_port.Eval(sim.GetMyContextFromRoot(ctx))[: model.nq]
        assert abs(q[spec.index("pole_pivot")]) < abs(STARTS[k][0])  # each controller rights its own pole


def test_force_ports_of_both_plants_fit_the_controller_input():
    """Both plants' helpers output the normal contact forces (nc, N) that the controller's
    ``contact_forces`` input takes; at rest they carry the robot's weight on either plant."""
    from cimpc_drake.constants import GRAVITY
    from cimpc_drake.diagrams.common import AddSimulatedRobot
    from cimpc_drake.planning.config import CiMpcConfig
    from cimpc_drake.robots.point_mass import SPEC as mass_spec

    model = PlantContactModel.from_spec(mass_spec)
    for plant in ("lcp", "drake"):
        b = DiagramBuilder()
        robot = AddSimulatedRobot(b, mass_spec, model, plant, step=0.01, q0=mass_spec.q_nominal)
        assert robot.force_port.size() == model.nc
        diagram = b.Build()
        simulator = Simulator(diagram)
        simulator.AdvanceTo(0.3)
        f = robot.force_port.Eval(robot.force_port.get_system().GetMyContextFromRoot(simulator.get_context()))
        np.testing.assert_allclose(f, [1.0 * GRAVITY], rtol=0.02)  # the 1 kg mass at rest
    # and the controller's input is the same size: connected without an adapter
    spec = get_robot("hopper")
    hopper = PlantContactModel.from_spec(spec)
    ref = Reference.constant("hopper", spec.q_nominal, 20, 0.01, hopper.nu, hopper.nc, hopper.friction_directions)
    b = DiagramBuilder()
    robot = AddSimulatedRobot(b, spec, hopper, "drake", step=0.002, q0=spec.q_nominal)
    ctrl = AddCiMpcController(b, hopper, ref, CiMpcConfig(**{**spec.defaults.controller.__dict__,
                                                             "impact_threshold": 0.05}))
    b.Connect(robot.force_port, ctrl.contact_forces_port)
    b.Build()


def test_live_solve_times_follow_the_run():
    """Progress displays read the solve times of the run in progress from its context
    (run_scenario points them at its simulator's context; here a hand-made run)."""
    from cimpc_drake.diagrams import run_scenario

    sc = build_pushbot_push(plant="lcp", push_times=(), push_impulses=())
    live = sc.live_solve_times
    assert len(live) == 0
    simulator = Simulator(sc.diagram)
    sc.extra["running_context"] = simulator.get_context()
    counts = []
    for t in (0.1, 0.2, 0.3):
        simulator.AdvanceTo(t)
        counts.append(len(live))
    assert counts[0] >= 1 and counts[0] < counts[1] < counts[2]  # grows with the run
    res = run_scenario(sc, 0.4)  # a new run: the view follows it
    np.testing.assert_allclose(np.asarray(live) * 1e3, res.solve_ms)
    assert len(live) == 10
