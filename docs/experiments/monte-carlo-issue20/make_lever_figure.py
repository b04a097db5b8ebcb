"""Issue 20, this session's two levers, before / after on the MultibodyPlant (seed 0, 1.5x ranges):
the hopper's start 18 with the leg-force weight 1.0 (defaults) and 0.01 (the Monte Carlo's), and the
quadruped's start 17 without and with the 5 cm cap on the x error (both with the planner's joint
limits). Runs the four jobs (about 1 min of CPU).

usage: python make_lever_figure.py OUT.png"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cimpc_drake.experiments.definitions import EXPERIMENTS, Options  # noqa: E402
from cimpc_drake.experiments.jobs import run_job  # noqa: E402


def job(robot, i, config, duration):
    jobs = EXPERIMENTS["monte-carlo"].plan(Options(samples=i + 1, scale=1.5, duration=duration, plants=("drake",),
                                                   robots=(robot,)), {})
    j = [j for j in jobs if j.key.endswith(f"{i:04d}")][0].to_dict()
    j["perturbation"]["config"] = config
    r = run_job(j)
    return np.array(r["trajectory"]["t"]), np.array(r["trajectory"]["q"]), np.array(r["reference"]), r["outcome"]


def main(out):
    fig, ax = plt.subplots(2, 2, figsize=(13, 6.5), sharex="col")
    inf = float("inf")
    for k, (label, cfg) in enumerate((("leg-force weight 1.0 (defaults)", {"u_weights": [1e-3, 1.0]}),
                                      ("leg-force weight 0.01 (Monte Carlo)", {"u_weights": [1e-3, 1e-2]}))):
        t, q, qr, o = job("hopper", 18, cfg, 3.0)
        tag = "fell" if o["fell_at_s"] is not None else "no fall"
        ax[0, 0].plot(t, q[:, 1], f"C{k}", label=f"{label}: {tag}")
        ax[1, 0].plot(t, q[:, 3], f"C{k}")
    ax[0, 0].plot(t, qr[:, 1], "k:", label="reference")
    ax[1, 0].plot(t, qr[:, 3], "k:")
    ax[0, 0].axhline(0.2, color="r", ls="--", lw=0.8)
    ax[1, 0].axhline(0.1, color="r", ls="--", lw=0.8)
    ax[0, 0].set_ylabel("hopper base height (m)\n(fall at 0.2 m)")
    ax[1, 0].set_ylabel("hopper leg (m)\n(stop 0.1 m)")
    ax[0, 0].set_title("hopper start 18: dropped from 0.88 m, leg on its stop")
    for k, (label, cfg) in enumerate((("x error uncapped", {"joint_limits": True}),
                                      ("x error capped at 5 cm", {"joint_limits": True,
                                                                 "track_error_max": [0.05] + [inf] * 10}))):
        t, q, qr, o = job("quadruped", 17, cfg, 3.0)
        tag = "fell" if o["fell_at_s"] is not None else "no fall"
        ax[0, 1].plot(t, q[:, 0] - qr[:, 0], f"C{k}", label=f"{label}: {tag}")
        ax[1, 1].plot(t, q[:, 2] - qr[:, 2], f"C{k}")
    ax[0, 1].set_ylabel("quadruped x - reference's (m)")
    ax[1, 1].set_ylabel("pitch - reference's (rad)\n(fall at 0.5)")
    ax[1, 1].axhline(0.5, color="r", ls="--", lw=0.8)
    ax[1, 1].axhline(-0.5, color="r", ls="--", lw=0.8)
    ax[0, 1].set_title("quadruped start 17 (1.5x)")
    for a in ax.ravel():
        a.grid(alpha=0.3)
    for a in ax[0]:
        a.legend(fontsize=8)
    for a in ax[1]:
        a.set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(out, dpi=80)


if __name__ == "__main__":
    main(sys.argv[1])
