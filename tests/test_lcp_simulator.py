"""The LcpSimulator LeafSystem in a Diagram driven by Drake's Simulator."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from cimpc_drake.constants import GRAVITY
from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.robots import get_robot, point_mass
from cimpc_drake.systems import AddLcpSimulator, LcpSimulator
from cimpc_drake.systems.lcp_simulator import SIM_DIAGNOSTICS

G = GRAVITY


class _LegPd(LeafSystem):
    """u = [0, m g + kp (r0 - r) - kd ṙ] from the simulator's (q, v) (a feedback loop)."""

    def __init__(self):
        super().__init__()
        self.x = self.DeclareVectorInputPort("x", 8)
        self.DeclareVectorOutputPort("u", 2, self.Calc)

    def Calc(self, context, out):
        x = self.x.Eval(context)
        out.SetFromVector([0.0, 3.0 * G + 300.0 * (0.5 - x[3]) - 30.0 * x[7]])


@pytest.fixture(scope="module")
def hopper_model():
    spec = get_robot("hopper")
    return spec, PlantContactModel.from_spec(spec)


def test_closed_loop_hopper_drop_in_simulator(hopper_model):
    spec, model = hopper_model
    b = DiagramBuilder()
    q0 = np.array(spec.q_nominal)
    q0[1] += 0.3
    sim = AddLcpSimulator(b, model, 0.01, q0=q0)
    pd = b.AddSystem(_LegPd())
    b.Connect(sim.state_port, pd.x)  # feedback loop: no algebraic loop (state output)
    b.Connect(pd.get_output_port(), sim.u_port)
    diagram = b.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(2.0)
    ctx = sim.GetMyContextFromRoot(simulator.get_context())
    x = sim.state_port.Eval(ctx)
    np.testing.assert_allclose(x[:4], spec.q_nominal, atol=1e-4)
    np.testing.assert_allclose(x[4:], 0.0, atol=1e-3)  # PD settling (ζ = 0.5, ω = 10 rad/s)
    forces = sim.contact_forces_port.Eval(ctx)
    assert forces[0] == pytest.approx(3.3 * G, rel=1e-3)
    assert sim.diagnostics_port.Eval(ctx)[SIM_DIAGNOSTICS.index("step_status")] == 0  # converged


def test_impulse_input_pushes_point_mass():
    model = PlantContactModel.from_spec(point_mass.SPEC)
    b = DiagramBuilder()
    sim = AddLcpSimulator(b, model, 0.01, q0=np.array([0.0, 1.0]))
    kick = b.AddSystem(ConstantVectorSource(np.array([0.5, 0.0])))  # 0.5 N·s along x every step
    b.Connect(kick.get_output_port(), sim.impulse_port)
    diagram = b.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.1)  # ten steps in free flight (no ground contact yet)
    x = sim.state_port.Eval(sim.GetMyContextFromRoot(simulator.get_context()))
    assert x[2] == pytest.approx(10 * 0.5, rel=1e-6)  # v_x = n·j/m


def test_bad_command_is_reported_not_raised(hopper_model):
    spec, model = hopper_model
    b = DiagramBuilder()
    sim = AddLcpSimulator(b, model, 0.01, q0=np.array(spec.q_nominal))
    src = b.AddSystem(ConstantVectorSource(np.array([np.nan, 0.0])))
    b.Connect(src.get_output_port(), sim.u_port)
    simulator = Simulator(b.Build())
    simulator.AdvanceTo(0.05)
    ctx = sim.GetMyContextFromRoot(simulator.get_context())
    assert np.all(np.isfinite(sim.state_port.Eval(ctx)))


def test_set_initial_state_and_validation(hopper_model):
    spec, model = hopper_model
    sim = LcpSimulator(model, 0.01)
    ctx = sim.CreateDefaultContext()
    sim.SetInitialState(ctx, np.array(spec.q_nominal), np.array([0.1, 0, 0, 0]))
    x = sim.state_port.Eval(ctx)
    np.testing.assert_allclose(x[4:], [0.1, 0, 0, 0])
    with pytest.raises(ValueError, match="time_step"):
        LcpSimulator(model, -0.01)
    with pytest.raises(ValueError, match="q0"):
        LcpSimulator(model, 0.01, q0=np.zeros(3))
    with pytest.raises(ValueError, match="^q "):
        sim.SetInitialState(ctx, np.array([np.nan, 0, 0, 0]))
