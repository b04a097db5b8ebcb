# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 02 · Contact dynamics: the hopper
#
# A robot is a model file (SDFormat) plus a `RobotSpec` naming its contact points and inputs.
# `PlantContactModel` evaluates, from Drake's `MultibodyPlant`, the terms of the discrete contact dynamics
# (eqs. 4-12): mass matrix $M$, bias $C$, input map $B$, gaps $\phi$ and their Jacobians.  One time step is then
# an LCP of form (13); the `LcpSimulator` LeafSystem steps with it, and here it is compared with Drake's own
# `MultibodyPlant` (compliant point contact) on a drop.
#
# `CIMPC_NOTEBOOK_SHORT=1` shortens the drop.

# %%
import os

import matplotlib.pyplot as plt
import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink

from cimpc_drake.contact.dynamics import nonlinear_step, step_lcp
from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.contact.plant import add_robot_plant
from cimpc_drake.robots import get_robot
from cimpc_drake.systems import AddContactForceReporter, AddLcpSimulator, AddRobotInputs

SHORT = os.environ.get("CIMPC_NOTEBOOK_SHORT", "") not in ("", "0")
DURATION = 1.0 if SHORT else 2.0

# %% [markdown]
# ## The model from its SDF
#
# The hopper: a body with a pitch joint and a prismatic leg, q = (x, z, θ, r), a 1 mm foot sphere on flat ground.

# %%
spec = get_robot("hopper")
print(spec.description)
print("model file:", spec.model_path.name, "| q:", spec.position_names, "| inputs:", spec.input_names)
model = PlantContactModel.from_spec(spec)
q = np.array(spec.q_nominal)
terms = model.evaluate(q)
print("M =\n", np.round(terms.M, 3))
print("gap φ at q_nominal:", terms.phi, " N = dφ/dq:", terms.N)
q_up = q + np.array([0.0, 0.2, 0.0, 0.0])
print("gap 0.2 m higher:", model.evaluate(q_up).phi)

# %% [markdown]
# ## One step
#
# `step_lcp` builds the partially linearised LCP of eq. 12 for θ = (q⁻, q, u); `nonlinear_step` solves the
# nonlinear step of eq. 11 (terms at q⁺, iterated to a fixed point), the step the `LcpSimulator` takes.
# Here the hopper falls onto the ground at 1 m/s, its leg unpowered: the step finds the foot's impulse.

# %%
h = 0.01
q_now = q + np.array([0.0, 0.005, 0.0, 0.0])  # foot 5 mm above the ground
q_prev = q_now + np.array([0.0, 1.0 * h, 0.0, 0.0])  # falling at 1 m/s
u = np.zeros(model.nu)
lcp = step_lcp(model, q_prev, q_now, u, h)
print("LCP sizes: n =", lcp.E.shape[0], " m =", lcp.F.shape[1])
step = nonlinear_step(model, q_prev, q_now, u, h)
print("status:", step.status.name, "| q+ =", np.round(step.q_next, 4))
print("normal impulse γ =", step.gamma, "N·s | gap after the step:", model.evaluate(step.q_next).phi)
assert step.converged and step.gamma[0] > 0 and model.evaluate(step.q_next).phi[0] > -1e-6

# %% [markdown]
# ## A drop: LcpSimulator vs MultibodyPlant
#
# The same leg feedback law (a force holding the body up with a spring-damper on the leg extension) drives
# both simulators from their (q, v) output ports: the `LcpSimulator` (rigid complementarity contact, h = 10 ms)
# and Drake's `MultibodyPlant` (compliant point contact, its default discrete solver, 1 ms) built from the same SDF by
# `add_robot_plant`.  The hopper is released 0.3 m above its standing height.

# %%
G = 9.81
ir = spec.position_names.index("leg_extension")
ku = spec.input_names.index("leg_extension")


class LegLaw(LeafSystem):
    """u_leg = 3.0 g + 300 (0.5 - r) - 30 ṙ, body torque 0."""

    def __init__(self):
        super().__init__()
        self.state = self.DeclareVectorInputPort("state", 2 * spec.nq)
        self.DeclareVectorOutputPort("u", spec.nu, self.CalcU)

    def CalcU(self, context, out):
        x = self.state.Eval(context)
        u = np.zeros(spec.nu)
        u[ku] = 3.0 * G + 300.0 * (0.5 - x[ir]) - 30.0 * x[spec.nq + ir]
        out.SetFromVector(u)


q0 = q + np.array([0.0, 0.3, 0.0, 0.0])
sample = 0.01


def run(kind):
    b = DiagramBuilder()
    law = b.AddSystem(LegLaw())
    if kind == "lcp":
        sim = AddLcpSimulator(b, model, 0.01, q0=q0)
        state, u_port, force = sim.state_port, sim.u_port, sim.contact_forces_port
    else:
        plant, scene_graph, mi = add_robot_plant(b, spec, time_step=1e-3)
        inputs = AddRobotInputs(b, plant, spec, mi)
        state, u_port = plant.get_state_output_port(mi), inputs.u_port
        force = AddContactForceReporter(b, plant, scene_graph, spec.contact_names).get_output_port()
    b.Connect(state, law.state)
    b.Connect(law.get_output_port(), u_port)
    xlog = b.AddSystem(VectorLogSink(2 * spec.nq, sample))
    b.Connect(state, xlog.get_input_port())
    flog = b.AddSystem(VectorLogSink(force.size(), sample))
    b.Connect(force, flog.get_input_port())
    diagram = b.Build()
    simulator = Simulator(diagram)
    if kind == "drake":
        pctx = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
        plant.SetPositions(pctx, mi, q0)
    simulator.AdvanceTo(DURATION)
    ctx = simulator.get_context()
    xl, fl = xlog.FindLog(ctx), flog.FindLog(ctx)
    return xl.sample_times(), xl.data().T, fl.data().T[:, 0]


t_l, x_l, f_l = run("lcp")
t_d, x_d, f_d = run("drake")

fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
ax[0].plot(t_l, x_l[:, 1], label="LcpSimulator (10 ms)")
ax[0].plot(t_d, x_d[:, 1], "--", label="MultibodyPlant (1 ms)")
ax[0].set_xlabel("time (s)"); ax[0].set_ylabel("body height z (m)"); ax[0].legend()
ax[1].plot(t_l, f_l, label="LcpSimulator")
ax[1].plot(t_d, f_d, "--", label="MultibodyPlant")
ax[1].set_xlabel("time (s)"); ax[1].set_ylabel("foot normal force (N)"); ax[1].legend()
fig.tight_layout()
plt.show()

mass = float(terms.M[1, 1])  # M[z, z]: the total mass
z_end_l, z_end_d = x_l[-1, 1], x_d[-1, 1]
print(f"final height: LcpSimulator {z_end_l:.4f} m, MultibodyPlant {z_end_d:.4f} m;"
      f" max difference over the drop {np.abs(np.interp(t_d, t_l, x_l[:, 1]) - x_d[:, 1]).max():.3f} m")
print(f"final foot force: LcpSimulator {f_l[-1]:.1f} N, MultibodyPlant {f_d[-1]:.1f} N (m g = {mass * G:.1f} N)")
assert abs(z_end_l - z_end_d) < 0.02
assert abs(f_l[-1] - mass * G) < 0.1 * mass * G and abs(f_d[-1] - mass * G) < 0.1 * mass * G
