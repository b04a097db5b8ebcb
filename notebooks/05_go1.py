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
# # 05 · The Go1: the hardware-like closed loop, trotting under a push
#
# The paper's hardware experiment (§V-B, Table V) is the Unitree Go1 trotting and standing under pushes, its
# CI-MPC policy planning on a point-foot model at 100 Hz while a 1 kHz low-level controller turns the planned
# foot forces into joint torques.  Here the whole loop runs in one Drake Diagram
# (`cimpc_drake.diagrams.go1.build_go1`, what `cimpc run go1-trot` builds):
#
# MultibodyPlant (full Go1, SAP, 1 ms) → sensors (IMU, joint encoders, motion capture) → Kalman filter at 1 kHz
# → state map (full state → point-foot state) → CI-MPC at 100 Hz → plan → force controller at 1 kHz → the
# plant's actuation; pushes act on the trunk (drawn as a red arrow in the recording).
#
# The planner never sees the true state: it sees the filter's estimate.  The plots below show the tracking,
# the planned against the measured foot forces, and the estimator's error against the plant's true state.
#
# `CIMPC_NOTEBOOK_SHORT=1` simulates 2.5 s (one sideways push at 1 s) instead of 8 s (pushes every 2 s).

# %%
import html
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import HTML, SVG, display
from pydrake.geometry import StartMeshcat

from cimpc_drake.diagrams import run_scenario
from cimpc_drake.diagrams.go1 import build_go1, estimation_errors, push_schedule
from cimpc_drake.robots.go1_point_foot import go1_params
from cimpc_drake.robots.go1_state import quaternion_rotation
from cimpc_drake.systems.go1_force_controller import status_entry

SHORT = os.environ.get("CIMPC_NOTEBOOK_SHORT", "") not in ("", "0")
DURATION = 2.5 if SHORT else 8.0
PUSH_SIZE = 3.0  # N·s, spread over 0.1 s: a shove
push_times, push_impulses = push_schedule("trot", size=PUSH_SIZE, start=1.0, interval=2.0, duration=DURATION - 0.5)
print("pushes (s, N·s):", [(float(t), tuple(float(c) for c in j)) for t, j in zip(push_times, push_impulses)])

# %% [markdown]
# ## The Diagram
#
# `build_go1` takes the reference (`go1_trot`: trotting in place, h = 0.05 s), the plant (`"drake"`: the full
# Go1 as the hardware stand-in; `"lcp"`: the planner's own point-foot model), the estimator (`"on"`), the
# pushes and a Meshcat.  The scenario it returns carries the Diagram, the controller and the loggers.

# %%
meshcat = StartMeshcat()
sc = build_go1(motion="go1_trot", name="go1-trot", plant="drake", estimator="on", meshcat=meshcat,
               pushes=(push_times, push_impulses), duration=DURATION)
sc.diagram.set_name("Go1 CI-MPC")
ctrl = sc.controller
print(f"controller: update every {ctrl.period * 1e3:.0f} ms on the point-foot model (h = {sc.reference.h} s),"
      f" horizon {ctrl.config.horizon} knots")
for s in sc.diagram.GetSystems():  # the loggers left out
    if "VectorLogSink" not in s.get_name():
        print(f"  {s.get_name() if '@' not in s.get_name() else '(unnamed)':30s} {type(s).__name__}")

# %% [markdown]
# Its Graphviz picture (`GetGraphvizString`, rendered when Graphviz's `dot` is installed; the README shows the
# same picture, `docs/img/go1_diagram.svg`):

# %%
dot_src = sc.diagram.GetGraphvizString(max_depth=1)
if shutil.which("dot"):
    display(SVG(subprocess.run(["dot", "-Tsvg"], input=dot_src.encode(), capture_output=True, check=True).stdout))
else:
    print(dot_src[:600], "...")

# %% [markdown]
# ## Run it, recording for Meshcat
#
# `run_scenario` sets the plant's initial state (the reference's first knot), runs the Simulator and checks the
# scenario's success criteria (no fall, nothing but the feet on the ground, trot resumed after each push,
# feet near their references at the end).

# %%
recording = Path(tempfile.mkdtemp(prefix="cimpc-go1-")) / "go1-trot.html"
res = run_scenario(sc, DURATION, record=str(recording))
checks = sc.extra["checks"]
print(f"simulated {res.sim_time_s:g} s in {res.wall_time_s:.1f} s of wall time;"
      f" success: {res.success} {res.failure_reason}")
print(f"lowest body height {checks['min_body_height_m']:.3f} m, largest |pitch| {checks['max_abs_pitch_rad']:.3f} rad,"
      f" |roll| {checks['max_abs_roll_rad']:.3f} rad, feet at the end {checks['end_foot_error_m']:.3f} m from"
      " the reference")
for r in checks.get("resumed", []):
    print("push at {push_time_s:g} s: foot height RMS {foot_height_rms_m:.3f} m, smallest lift"
          " {min_lift_fraction:.2f} of the reference's, resumed {resumed}".format(**r))
solve_ms = res.solve_ms
print(f"{len(solve_ms)} controller updates; solve time median {np.median(solve_ms):.1f} ms,"
      f" 95th percentile {np.percentile(solve_ms, 95):.1f} ms (period {ctrl.period * 1e3:.0f} ms)")

# %% [markdown]
# The recording, embedded (Meshcat's static HTML: no server needed; "Open Controls" → Animations plays it):

# %%
page = recording.read_text()
display(HTML(f'<div><iframe srcdoc="{html.escape(page)}" style="width: 100%; height: 420px; border: none"></iframe></div>'))

# %% [markdown]
# ## Tracking, planned vs measured forces, estimation error
#
# The logs are in the run's context: the point-foot state of the true plant (`res.x`, 36 per row: body
# position, yaw-pitch-roll, the four feet, then velocities), the measured normal force of each foot
# (`res.forces`), the planned foot forces of each update, and the estimated and true full states.

# %%
ctx = sc.extra["running_context"]
hd = sc.extra["handles"]
ref = sc.reference
qref = ref.q_at(np.round(res.t / ref.h).astype(np.int64) + 1)
Lp = hd.planned_force_log.FindLog(ctx)
tp, planned = Lp.sample_times(), Lp.data().T
Le, Lt = hd.estimate_log.FindLog(ctx), hd.true_full_log.FindLog(ctx)
te, est, true = Le.sample_times(), Le.data().T, Lt.data().T
n = min(len(est), len(true))
pos_err = np.linalg.norm(est[:n, 4:7] - true[:n, 4:7], axis=1)
vel_err = np.linalg.norm(est[:n, 22:25] - true[:n, 22:25], axis=1)
att_err = np.array([np.arccos(np.clip(0.5 * (np.trace(quaternion_rotation(a[:4]).T @ quaternion_rotation(b[:4])) - 1),
                                      -1.0, 1.0)) for a, b in zip(est[:n], true[:n])])
feet = ("FL", "FR", "RL", "RR")

fig, ax = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
for i, nm in enumerate(("x", "y", "z")):
    line, = ax[0].plot(res.t, res.x[:, i], label=f"body {nm}")
    ax[0].plot(res.t, qref[:, i], "--", color=line.get_color(), lw=0.8)
ax[0].set_ylabel("body CoM (m)\nsolid: true, dashed: reference")
ax[0].legend(fontsize=7, ncol=3)
for k in range(4):
    line, = ax[1].plot(res.t, res.x[:, 8 + 3 * k], label=feet[k])
    ax[1].plot(res.t, qref[:, 8 + 3 * k], "--", color=line.get_color(), lw=0.8)
ax[1].set_ylabel("foot height (m)")
ax[1].legend(fontsize=7, ncol=4)
for k in (0, 1):  # one diagonal pair each: FL (with RR), FR (with RL)
    line, = ax[2].plot(res.t, res.forces[:, k], lw=0.8, label=f"{feet[k]} measured normal")
    ax[2].step(tp, planned[:, 3 * k + 2], where="post", color=line.get_color(), ls="--", lw=1.0,
               label=f"{feet[k]} planned f_z")
ax[2].set_ylim(-10.0, 150.0)  # touchdown impacts (1 ms spikes) clipped
ax[2].set_ylabel("vertical foot force (N)")
ax[2].legend(fontsize=7, ncol=2)
ax[3].plot(te[:n], pos_err * 1e3, label="trunk position (mm)")
ax[3].plot(te[:n], vel_err * 1e2, label="trunk velocity (cm/s)")
ax[3].plot(te[:n], np.degrees(att_err) * 10, label="attitude (0.1°)")
ax[3].set_ylabel("estimation error")
ax[3].set_xlabel("time (s)")
ax[3].legend(fontsize=7, ncol=3)
for tpush in push_times:
    for a in ax:
        a.axvline(tpush, color="r", lw=0.6, alpha=0.6)
fig.suptitle("go1-trot on the full Diagram; red lines: pushes")
fig.tight_layout()
plt.show()

# %% [markdown]
# The estimator's RMS errors over the run (`estimation_errors`, the same figures `cimpc run --json` reports),
# the low-level controller's status (safe mode would mean a missing or stale plan), and the outcome, checked.

# %%
errs = estimation_errors(est, true, np.array(go1_params().com_offset))
for k, v in errs.items():
    print(f"  {k:24s} {v:.4g}" if isinstance(v, float) else f"  {k:24s} {v}")
status = hd.force_status_log.FindLog(ctx).data().T
mode = status_entry(status, "mode")
print(f"force controller: safe mode in {np.mean(mode > 0):.1%} of the samples, largest plan age"
      f" {status_entry(status, 'plan_age').max() * 1e3:.0f} ms")

assert res.success, res.failure_reason
assert errs["trunk_position_rms_m"] < 0.02 and errs["attitude_rms_rad"] < 0.05, errs
assert np.mean(mode > 0) < 0.05, "the force controller spent the run in safe mode"
stance = res.forces[:, :4] > 1.0
assert stance.any(axis=0).all() and (~stance).any(axis=0).all(), "every foot both carries load and swings"
