#!/usr/bin/env python
"""Each shipped gait next to its counterpart published with the original implementation.

For every pair (our reference, the ``../shared/references`` file of the same
robot and motion) it reports the period T·h, the forward stride per cycle, the
peak normal impulse per contact (N·s, and as a multiple of the gravity impulse
m·g·h so that different time steps compare), and the stance fraction per contact
(share of steps with a normal impulse above 1e-4 N·s; contacts in the same order
in both models).  The published files are validation data, not part of this
repository: the script needs the folder and says so when it is missing.

    python benchmarks/reference_comparison.py --json comparison.json [--references DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from cimpc_drake.constants import GRAVITY
from cimpc_drake.tasks import registry as motions
from cimpc_drake.planning.trajopt import make_model, total_mass

STANCE_GAMMA = 1e-4  # N·s
DEFAULT_REFERENCES = Path(__file__).resolve().parents[1].parent / "shared" / "references"

#: our reference -> (published file, index of its forward coordinate)
PAIRS = {
    "hopper_in_place": ("hopper_2D__gait_in_place", 0),
    "hopper_forward": ("hopper_2D__gait_forward", 0),
    "hopper3d_forward": ("hopper_3D__gait_forward", 0),
    "quadruped_gait": ("quadruped__gait2", 0),
    "biped_walk": ("flamingo__gait_forward_36_4", 0),
    "hopper_parkour": ("hopper_2D__hopper_stairs_flip_ref", 0),
    "go1_trot": ("centroidal_quadruped__inplace_trot_v7", 0),
    "go1_wall_stand": ("centroidal_quadruped__wall_stand_FL_4", 0),
    "go1_step": ("centroidal_quadruped_box__step_over_box_v2", 0),
}


def point_foot_stats(q: np.ndarray, gamma: np.ndarray) -> dict:
    """Point-foot extras: foot clearance (max foot z above its lowest), body height and pitch."""
    feet_z = q[:, 8:18:3]
    return {
        "foot_clearance_m": [float(v) for v in feet_z.max(axis=0) - feet_z.min(axis=0)],
        "body_height_m": [float(q[:, 2].min()), float(q[:, 2].max())],
        "body_pitch_rad": [float(q[:, 4].min()), float(q[:, 4].max())],
        "stance_fraction_ground": [float(np.mean(gamma[:, c] > STANCE_GAMMA)) for c in range(4)],
    }


def stats(q: np.ndarray, gamma: np.ndarray, h: float, mass: float, forward: int = 0) -> dict:
    """Period, stride, peak normal impulse and stance fraction of one cycle (q: T + 2 rows)."""
    T = gamma.shape[0]
    peak = gamma.max(axis=0)
    stride = float(q[T, forward] - q[0, forward])
    return {
        "T": int(T), "h": float(h), "period_s": float(T * h), "stride_m": stride,
        "speed_m_s": stride / (T * h),
        "peak_normal_impulse": [float(p) for p in peak],
        "peak_normal_impulse_over_mgh": [float(p / (mass * GRAVITY * h)) for p in peak],
        "stance_fraction": [float(np.mean(gamma[:, c] > STANCE_GAMMA)) for c in range(gamma.shape[1])],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--references", type=Path, default=DEFAULT_REFERENCES, help="folder of the published files")
    args = ap.parse_args(argv)
    if not args.references.is_dir():
        print(f"no published references at {args.references}: nothing to compare", file=sys.stderr)
        return 2
    out = {}
    for ours, (theirs, fwd) in PAIRS.items():
        if ours not in motions.motion_names() or not motions.reference_path(ours).is_file():
            continue
        path = args.references / f"{theirs}.npz"
        if not path.is_file():
            continue
        ref = motions.load_reference(ours)
        _, model = make_model(motions.get_motion(ours))
        mass = total_mass(model)
        pub = np.load(path)
        out[ours] = {
            "published": theirs,
            "ours": stats(ref.q, ref.gamma, ref.h, mass, int(ref.metadata.get("forward_index", 0))),
            "theirs": stats(pub["q"], pub["gamma"], float(pub["h"]), mass, fwd),
        }
        if ref.q.shape[1] == 18:  # the Go1 point-foot model
            out[ours]["ours"].update(point_foot_stats(ref.q, ref.gamma))
            out[ours]["theirs"].update(point_foot_stats(pub["q"], pub["gamma"]))
    cols = ("period_s", "stride_m", "speed_m_s")
    print(f"{'reference':18s} {'':6s} " + " ".join(f"{c:>10s}" for c in cols) + "  peak γ/(mgh) per contact"
          "       stance fraction per contact")
    for name, e in out.items():
        for side in ("ours", "theirs"):
            s = e[side]
            print(f"{name if side == 'ours' else '':18s} {side:6s} " + " ".join(f"{s[c]:10.3f}" for c in cols)
                  + "  " + " ".join(f"{v:5.1f}" for v in s["peak_normal_impulse_over_mgh"]).ljust(26)
                  + " " + " ".join(f"{v:4.2f}" for v in s["stance_fraction"]))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
