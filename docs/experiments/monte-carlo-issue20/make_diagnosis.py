"""Issue 20 diagnosis figure: the three quadruped starts (seed 0, samples 3, 12, 17 of
``cimpc experiment monte-carlo``) that fell on the MultibodyPlant with the flat-ground
weights, rerun with the planner's joint limits and with the Monte Carlo weights.

Input: .npz logs (t, x, diag) written by a run of each job (see the report);
usage: python make_diagnosis.py OUT.png DIR (DIR holds {variant}_quadruped-drake-00NN.npz)."""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cimpc_drake.experiments.compat import load_reference  # noqa: E402
from cimpc_drake.systems.cimpc_controller import diagnostic  # noqa: E402

VARIANTS = {"q": "flat-ground weights (joints 2.5e-2)", "jl": "+ planner joint limits",
            "mcw": "Monte Carlo weights (joints 7.5e-2)"}
SAMPLES = ("0003", "0012", "0017")


def main(out, folder):
    ref = load_reference("quadruped_gait")
    folder = Path(folder)
    fig, ax = plt.subplots(4, 3, figsize=(13, 10), sharex=True, sharey="row")
    tr = np.arange(0, 2.5, ref.h)
    qr = ref.q_at(np.round(tr / ref.h).astype(int) + 1)
    for c, (v, label) in enumerate(VARIANTS.items()):
        for k, s in enumerate(SAMPLES):
            d = np.load(folder / f"{v}_quadruped-drake-{s}.npz")
            t, x, dg = d["t"], d["x"], d["diag"]
            sel = t <= 2.5
            col = f"C{k}"
            ax[0, c].plot(t[sel], x[sel, 1], col, label=f"start {int(s)}")
            ax[1, c].plot(t[sel], x[sel, 2], col)
            ax[2, c].plot(t[sel], np.max(x[sel][:, [8, 10]], axis=1), col)
            tk = np.arange(len(dg)) * ref.h
            bad = (diagnostic(dg, "plan_status") >= 2).astype(float)  # line-search or LCP failure
            w = np.convolve(bad, np.ones(16) / 16, mode="same")  # fraction over 0.25 s
            ax[3, c].plot(tk[tk <= 2.5], w[tk <= 2.5], col)
        ax[0, c].plot(tr, qr[:, 1], "k:", label="reference")
        ax[1, c].plot(tr, qr[:, 2], "k:")
        ax[2, c].plot(tr, np.max(qr[:, [8, 10]], axis=1), "k:")
        ax[2, c].axhline(-0.3, color="r", lw=0.8, ls="--")
        ax[0, c].set_title(label, fontsize=10)
        ax[3, c].set_xlabel("t (s)")
    for a, n in zip(ax[:, 0], ("base height (m)", "pitch (rad)", "front knees: max (rad)\n(stop -0.3, red)",
                               "plans with line-search\nor LCP failure (0.25 s mean)")):
        a.set_ylabel(n)
    ax[1, 0].set_ylim(-0.6, 1.2)
    ax[0, 0].set_ylim(0.2, 0.6)
    ax[0, 0].legend(fontsize=8)
    for a in ax.ravel():
        a.grid(alpha=0.3)
    fig.suptitle("Quadruped on the MultibodyPlant, the three starts of 20 that fell (seed 0, 1x ranges)")
    fig.tight_layout()
    fig.savefig(out, dpi=80)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
