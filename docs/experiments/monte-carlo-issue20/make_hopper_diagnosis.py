"""Issue 20: the hopper's failing 1.5x starts on the MultibodyPlant (seed 0, samples 0, 12, 19;
sample 3 recovered), base height and leg extension against the reference.

usage: python make_hopper_diagnosis.py OUT.png DIR (DIR holds h15_hopper-drake-00NN.npz)."""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cimpc_drake.experiments.compat import load_reference  # noqa: E402

SAMPLES = {"0000": "start 0: leg drawn 0.06 m, below its 0.1 m stop", "0012": "start 12: dropped from 0.94 m",
           "0019": "start 19: end q rms 0.10", "0003": "start 3 (recovered)"}


def main(out, folder):
    ref = load_reference("hopper_in_place")
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for k, (s, label) in enumerate(SAMPLES.items()):
        d = np.load(Path(folder) / f"h15_hopper-drake-{s}.npz")
        t, x = d["t"], d["x"]
        sel = t <= 4.0
        ax[0].plot(t[sel], x[sel, 1], f"C{k}", label=label)
        ax[1].plot(t[sel], x[sel, 3], f"C{k}")
    tr = np.arange(0, 4.0, ref.h)
    qr = ref.q_at(np.round(tr / ref.h).astype(int) + 1)
    ax[0].plot(tr, qr[:, 1], "k:", label="reference")
    ax[1].plot(tr, qr[:, 3], "k:")
    ax[0].axhline(0.2, color="r", ls="--", lw=0.8)
    ax[1].axhline(0.1, color="r", ls="--", lw=0.8)
    ax[0].set_ylabel("base height (m)\n(fall at 0.2 m, red)")
    ax[1].set_ylabel("leg extension (m)\n(stop 0.1 m, red)")
    ax[1].set_xlabel("t (s)")
    ax[0].legend(fontsize=8, ncol=2)
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle("Hopper on the MultibodyPlant, 1.5x ranges: launched by the first push, landing on the leg's stop")
    fig.tight_layout()
    fig.savefig(out, dpi=80)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
