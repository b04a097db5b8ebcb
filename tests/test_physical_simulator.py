"""The LcpSimulator stays physical (issue 11): joint limits on, no step creates energy.

Each legged robot is dropped from 0.5 m above its nominal pose and simulated for 3 s
by the LcpSimulator (through a Drake Simulator): with random bounded torques the state
stays finite and bounded; with zero torque the mechanical energy never rises by more
than 1e-6 J in a step.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from cimpc_drake.contact.dynamics import limit_energy, nonlinear_step
from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.robots import get_robot
from cimpc_drake.systems.lcp_simulator import SIM_DIAGNOSTICS, AddLcpSimulator

LEGGED = ["hopper", "hopper3d", "biped", "quadruped"]
H = 0.004  # s
DURATION = 3.0  # s


def _drop(name, torque: bool):
    spec = get_robot(name)
    model = PlantContactModel.from_spec(spec)
    q0 = np.asarray(spec.q_nominal, float).copy()
    q0[spec.index("base_z")] += 0.5
    b = DiagramBuilder()
    sim = AddLcpSimulator(b, model, H, q0=q0)
    if torque:
        # random torques within the robot's input limits, a new draw every 0.05 s
        lim = spec.defaults.controller.input_limits or [20.0] * model.nu
        rng = np.random.default_rng(7)
        ts = np.arange(0.0, DURATION + 0.1, 0.05)
        us = np.asarray(lim, float)[:, None] * rng.uniform(-1, 1, (model.nu, len(ts)))
        src = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(ts, us)))
    else:
        src = b.AddSystem(ConstantVectorSource(np.zeros(model.nu)))
    b.Connect(src.get_output_port(), sim.u_port)
    log = b.AddSystem(VectorLogSink(2 * model.nq, H))
    b.Connect(sim.state_port, log.get_input_port())
    dlog = b.AddSystem(VectorLogSink(len(SIM_DIAGNOSTICS), H))
    b.Connect(sim.diagnostics_port, dlog.get_input_port())
    d = b.Build()
    s = Simulator(d)
    s.AdvanceTo(DURATION)
    ctx = d.GetMyContextFromRoot(s.get_context())
    x = log.FindLog(ctx).data().T
    diag = dlog.FindLog(ctx).data().T
    u = us[:, np.minimum(np.searchsorted(ts, log.FindLog(ctx).sample_times(), side="right") - 1, len(ts) - 1)].T \
        if torque else np.zeros((len(x), model.nu))
    return spec, sim.model, x, diag, u


@pytest.mark.parametrize("name", LEGGED)
def test_drop_zero_torque_creates_no_energy(name):
    spec, model, x, _, _ = _drop(name, torque=False)
    assert model.nl > 0  # the simulator enforces the model's joint limits by default
    nq = model.nq
    assert np.all(np.isfinite(x))
    e = np.array([model.mechanical_energy(r[:nq], r[nq:]) for r in x])
    assert np.max(np.diff(e)) <= 1e-6
    assert e[-1] < e[0] - 1.0  # the landing dissipated energy (it did fall and hit the ground)


@pytest.mark.parametrize("name", LEGGED)
def test_drop_random_torques_stays_bounded(name):
    spec, model, x, diag, u = _drop(name, torque=True)
    nq = model.nq
    assert np.all(np.isfinite(x))
    q, v = x[:, :nq], x[:, nq:]
    assert np.max(np.abs(v)) < 1e3  # rad/s or m/s (a light leg under full torque spins fast)
    # no step gains more energy than its torques did work on it
    e = np.array([model.mechanical_energy(r[:nq], r[nq:]) for r in x])
    work = np.array([H * (model.evaluate(q[k]).B @ u[k]) @ v[k + 1] for k in range(len(q) - 1)])
    assert np.max(np.diff(e) - np.maximum(work, 0.0)) <= 1e-6
    z = q[:, spec.index("base_z")]
    assert z.max() < spec.q_nominal[spec.index("base_z")] + 1.0  # torques cannot throw it far up
    assert np.max(np.abs(q[:, spec.index("base_x")])) < 3.0
    # the model's contact points stay above the ground (its bodies have no other contacts)
    gaps = np.array([model.evaluate(r).phi.min() for r in q[::10]])
    assert gaps.min() > -0.01
    lo, hi = model.plant.GetPositionLowerLimits(), model.plant.GetPositionUpperLimits()
    assert np.all(q >= lo - 1e-3) and np.all(q <= hi + 1e-3)  # joint limits hold
    assert np.all(np.isfinite(diag))


def test_limit_energy_shortens_an_energy_creating_step():
    spec = get_robot("quadruped")
    model = PlantContactModel.from_spec(spec)
    q = np.asarray(spec.q_nominal, float) + np.array([0, 0.3] + [0] * (model.nq - 2))
    q_prev = q.copy()
    q_next = q + 0.01 * np.ones(model.nq)  # a step that creates kinetic energy from nothing
    qn, a = limit_energy(model, q_prev, q, q_next, H, np.zeros(model.nu))
    assert 0.0 <= a < 1.0
    e0 = model.mechanical_energy(q, (q - q_prev) / H)
    assert model.mechanical_energy(qn, (qn - q) / H) <= e0 + 1e-6
    # a free-fall step of the dynamics is left alone
    r = nonlinear_step(model, q_prev, q, np.zeros(model.nu), H, energy_guard="always")
    assert r.energy_scale == 1.0
    with pytest.raises(ValueError, match="energy_guard"):
        nonlinear_step(model, q_prev, q, np.zeros(model.nu), H, energy_guard="sometimes")
