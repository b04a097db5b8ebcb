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
# # 03 · References: contact-implicit trajectory optimisation
#
# CI-MPC tracks a reference: configurations, inputs and contact impulses for every knot (the paper's offline
# step, §IV-F).  `cimpc_drake.planning.trajopt` makes them with the same discretisation as the simulator
# (eq. 11), complementarity as an exact ℓ1 penalty solved by IPOPT, then polished with the contact mode fixed by
# SNOPT.  Here: one short hop of the hopper (0.4 s, apex clearance 5 cm), optimised from a rough guess,
# checked, replayed open loop and plotted.
#
# `CIMPC_NOTEBOOK_SHORT=1` uses a small iteration budget (about 15 s); without it the budget is the project's
# default schedule (about a minute).

# %%
import os
import time

import matplotlib.pyplot as plt
import numpy as np

from cimpc_drake.planning.guesses import hop_guess
from cimpc_drake.tasks import load_reference
from cimpc_drake.planning.trajopt import (MotionSpec, Stage, TrajOptOptions, Waypoint, check_reference, make_model,
                                          optimize, replay)
from cimpc_drake.robots import get_robot

SHORT = os.environ.get("CIMPC_NOTEBOOK_SHORT", "") not in ("", "0")

# %% [markdown]
# ## The motion
#
# A `MotionSpec` is data: robot, horizon T and step h, a guess, a fixed start at rest, waypoint bounds (here the
# foot's gap at mid-flight ≥ 5 cm), coordinate and input bounds and cost weights.  `stride = 0` makes it periodic
# in place: the last two configurations equal the first two, so the hop can be repeated.

# %%
spec = get_robot("hopper")
q0 = np.array(spec.q_nominal)
T, push, land = 40, 8, 12
stages = ((Stage(10.0, None, 100), Stage(1e3, None, 100, fix_mode=True, solver="snopt")) if SHORT
          else TrajOptOptions().stages)
idx = dict(leg_index=spec.position_names.index("leg_extension"), height_index=spec.position_names.index("base_z"),
           forward_index=spec.position_names.index("base_x"))
motion = MotionSpec(
    name="short_hop", robot="hopper", spec=spec, T=T, h=0.01,
    guess=lambda s, m, mo: hop_guess(s, m, mo, push_steps=push, land_steps=land, **idx),
    q_start=np.tile(q0, (2, 1)), stride=(0.0, 0.0, 0.0, 0.0),
    waypoints=(Waypoint((push + 1 + (T - push - land) // 2,) * 2, "gap", 0, lower=0.05),),
    q_lower=(-1.0, 0.2, -0.6, 0.3), q_upper=(1.0, 2.0, 0.6, 0.9),
    u_lower=(-50.0, -300.0), u_upper=(50.0, 300.0),
    w_effort=(1e-2, 1e-3), w_smooth=(1e-4,) * 4,
    options=TrajOptOptions(stages=stages, progress=False),
    description="hopper: one 0.4 s hop in place")
_, model = make_model(motion)
guess_q = hop_guess(spec, model, motion, push_steps=push, land_steps=land, **idx)

# %% [markdown]
# ## Optimise

# %%
t0 = time.perf_counter()
res = optimize(motion, model=model)
print(f"{time.perf_counter() - t0:.1f} s wall; solver status {res.status}, iterations {res.iterations}")
print("success (defect ≤ 1e-6, complementarity ≤ 1e-4, cone ≤ 1e-6, periodicity ≤ 1e-4):", res.success)
ref = res.reference

# %% [markdown]
# ## Check it
#
# `check_reference` measures the residuals in the project's discrete dynamics; `replay` runs the reference's
# inputs open loop through the simulator's step (`nonlinear_step`) from its first two configurations.

# %%
check = check_reference(ref, model)
for k in ("dynamics_defect", "complementarity", "friction_cone", "periodicity", "peak_normal_impulse",
          "stance_fraction"):
    print(f"{k:20s} {check[k]}")
rep = replay(ref, model)
print("open-loop replay:", rep)
assert res.success
assert check["dynamics_defect"] <= 1e-6 and check["complementarity"] <= 1e-4
foot_gap = np.array([model.evaluate(qk).phi[0] for qk in ref.q])
assert foot_gap.max() >= 0.05 - 1e-6  # the hop clears the waypoint

# %% [markdown]
# ## Plot: configuration, foot gap and contact impulses
#
# The normal impulse γ is non-zero only while the foot touches the ground (gap 0): complementarity, found by the
# optimiser from a guess that only knew a rough timing.

# %%
t_q = np.arange(ref.q.shape[0]) * ref.h
t_u = np.arange(ref.T) * ref.h
fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
ax[0].plot(t_q, ref.q[:, 1], label="body height z (optimised)")
ax[0].plot(t_q, guess_q[:, 1], ":", label="z (guess)")
ax[0].plot(t_q, ref.q[:, 3], label="leg extension r")
ax[0].set_ylabel("m"); ax[0].legend(fontsize=8)
ax[1].plot(t_q, foot_gap)
ax[1].axhline(0.05, color="r", lw=0.8, ls="--", label="waypoint: gap ≥ 5 cm at knot 19")
ax[1].set_ylabel("foot gap φ (m)"); ax[1].legend(fontsize=8)
ax[2].step(t_u, ref.gamma[:, 0], where="post", label="normal impulse γ")
ax[2].step(t_u, ref.beta[:, 0] - ref.beta[:, 1], where="post", label="friction impulse β⁺ − β⁻")
ax[2].step(t_u, ref.u[:, 1], where="post", label="leg input impulse u")
ax[2].set_ylabel("N·s per step"); ax[2].set_xlabel("time (s)"); ax[2].legend(fontsize=8)
fig.tight_layout()
plt.show()
gap_next = foot_gap[2:]
assert np.all(ref.gamma[:, 0] * gap_next <= 1e-4)  # no impulse through a gap

# %% [markdown]
# The shipped references are made the same way (`cimpc reference generate NAME`, a few minutes each) and loaded
# with `load_reference`: for comparison, the shipped 0.92 s hop in place.

# %%
shipped = load_reference("hopper_in_place")
print(shipped.T, "knots at h =", shipped.h, "| peak normal impulse",
      round(float(shipped.gamma.max()), 3), "N·s vs", round(float(ref.gamma.max()), 3), "for the short hop")
