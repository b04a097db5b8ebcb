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
