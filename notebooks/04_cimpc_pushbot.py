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
# # 04 · CI-MPC on the pushbot, Diagram by hand
#
# The pushbot (paper §V-B): an inverted pendulum with a prismatic arm between two walls.  It is pushed; to
# recover from the larger pushes it must push on a wall, which its policy discovers through the complementarity
# constraints of the time-varying LCP: nothing tells it the walls are useful.
#
# Here the Drake Diagram is built by hand: the simulator (the `LcpSimulator`, or Drake's `MultibodyPlant`), the
# `CiMpcController`, a push, loggers and Meshcat.  The recording is embedded in the notebook (Meshcat's static
# HTML: no server needed to watch it).  `cimpc run pushbot-push` builds the same Diagram
# (`cimpc_drake.diagrams.build_pushbot_push`).
#
# `CIMPC_NOTEBOOK_SHORT=1` simulates 3 s (one push) instead of 6 s (two pushes).

# %%
import html
import os
import shutil
import subprocess

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import HTML, SVG, display
from pydrake.geometry import StartMeshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.diagrams.common import AddStateVisualizer, ImpulseSchedule
from cimpc_drake.planning import Reference
from cimpc_drake.robots import get_robot
from cimpc_drake.systems import AddLcpSimulator
from cimpc_drake.systems.cimpc_controller import DIAGNOSTICS, AddCiMpcController

SHORT = os.environ.get("CIMPC_NOTEBOOK_SHORT", "") not in ("", "0")
DURATION = 3.0 if SHORT else 6.0
PUSHES = [(0.4, -2.0), (3.4, 2.0)]  # (time s, impulse on the pole angle N·m·s)

# %% [markdown]
# ## Model, reference, controller settings
#
# The planning model comes from the same SDF as the simulator.  The reference is constant: upright, arm centred,
# no contact (50 knots of h = 40 ms).  The controller settings are the robot's defaults (horizon 40 knots,
# 6 Gauss-Newton iterations per update, κ = 1e-4).

# %%
spec = get_robot("pushbot")
model = PlantContactModel.from_spec(spec)
h = spec.defaults.time_step
ref = Reference.constant("pushbot", spec.q_nominal, 50, h, model.nu, model.nc, model.friction_directions)
config = spec.defaults.controller
print(spec.description)
print("q =", spec.position_names, "| inputs =", spec.input_names, "| contacts =", spec.contact_names)
print(config)

# %% [markdown]
# ## The Diagram
#
# `StartMeshcat()` gives a Meshcat server (in a notebook on a desktop, click its URL for a live view); the
# recording below works without it.  The `LcpSimulator` steps twice per controller update.

# %%
meshcat = StartMeshcat()
b = DiagramBuilder()
sim = AddLcpSimulator(b, model, h / spec.defaults.substeps, q0=np.array(spec.q_nominal))
ctrl = AddCiMpcController(b, model, ref, config)
b.Connect(sim.state_port, ctrl.state_port)
b.Connect(ctrl.control_port, sim.u_port)
times = [t for t, _ in PUSHES if t < DURATION]
impulses = np.zeros((len(times), model.nq))
impulses[:, 0] = [j for t, j in PUSHES if t < DURATION]
push = b.AddSystem(ImpulseSchedule(model.nq, times, impulses, h / spec.defaults.substeps))
push.set_name("push")
b.Connect(push.get_output_port(), sim.impulse_port)
vis, _ = AddStateVisualizer(b, spec, spec.terrain(), sim.state_port, meshcat, planar=True)
state_log = b.AddSystem(VectorLogSink(sim.state_port.size(), h / spec.defaults.substeps))
b.Connect(sim.state_port, state_log.get_input_port())
force_log = b.AddSystem(VectorLogSink(sim.contact_forces_port.size(), h / spec.defaults.substeps))
b.Connect(sim.contact_forces_port, force_log.get_input_port())
diag_log = b.AddSystem(VectorLogSink(ctrl.diagnostics_port.size(), h))
b.Connect(ctrl.diagnostics_port, diag_log.get_input_port())
diagram = b.Build()
diagram.set_name("pushbot CI-MPC")

# %% [markdown]
# Its Graphviz picture (rendered when Graphviz's `dot` is installed; `GetGraphvizString` works without it):

# %%
dot_src = diagram.GetGraphvizString(max_depth=1)
if shutil.which("dot"):
    display(SVG(subprocess.run(["dot", "-Tsvg"], input=dot_src.encode(), capture_output=True, check=True).stdout))
else:
    print(dot_src[:600], "...")

# %% [markdown]
# ## Run it, recording for Meshcat

# %%
simulator = Simulator(diagram)
vis.StartRecording()
simulator.AdvanceTo(DURATION)
vis.StopRecording()
vis.PublishRecording()
ctx = simulator.get_context()
slog, flog, dlog = state_log.FindLog(ctx), force_log.FindLog(ctx), diag_log.FindLog(ctx)
t, x = slog.sample_times(), slog.data().T
forces = flog.data().T
diag = dlog.data().T
solve_ms = diag[:, DIAGNOSTICS.index("solve_ms")]
print(f"{len(solve_ms)} controller updates; solve time median {np.median(solve_ms):.1f} ms,"
      f" 95th percentile {np.percentile(solve_ms, 95):.1f} ms (period {h * 1e3:.0f} ms)")

# %% [markdown]
# The recording, embedded (drag to rotate, use the player in Meshcat's controls, "Open Controls" → Animations):

# %%
page = meshcat.StaticHtml()
display(HTML(f'<div><iframe srcdoc="{html.escape(page)}" style="width: 100%; height: 420px; border: none"></iframe></div>'))

# %% [markdown]
# ## Tracking, contact and solve times

# %%
walls = forces[:, :2].max(axis=1)  # normal forces of the arm on the two walls
fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
ax[0].plot(t, x[:, 0], label="pole angle θ (rad)")
ax[0].plot(t, x[:, 1], label="arm position (m)")
ax[0].axhline(0.0, color="k", lw=0.6, ls="--", label="reference")
for tp in times:
    ax[0].axvline(tp, color="r", lw=0.6)
ax[0].legend(fontsize=8)
ax[1].plot(t, walls)
ax[1].set_ylabel("wall normal force (N)")
tu = np.arange(len(solve_ms)) * h
ax[2].plot(tu, solve_ms, ".", ms=3)
ax[2].axhline(h * 1e3, color="r", lw=0.8, label="period")
ax[2].set_ylabel("solve time (ms)"); ax[2].set_xlabel("time (s)"); ax[2].legend(fontsize=8)
fig.tight_layout()
plt.show()

# %% [markdown]
# The outcome, checked: the pole did not fall, it is upright again 2 s after the push, and the arm used a wall
# while recovering.

# %%
th = x[:, 0]
assert np.abs(th).max() < 1.2, "the pole fell"
for tp in times:
    during = (t >= tp) & (t < tp + 2.0)
    after = (t > tp + 2.0) & (t < tp + 2.05)
    print(f"push at {tp} s: max |θ| {np.abs(th[during]).max():.2f} rad, wall force peak {walls[during].max():.1f} N,"
          f" |θ| 2 s later {np.abs(th[after]).max() if after.any() else float('nan'):.3f} rad")
    assert walls[during].max() > 0, "no wall contact during the recovery"
    if after.any():
        assert np.abs(th[after]).max() < 0.05
