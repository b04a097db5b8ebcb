"""Drake MultibodyPlant vs LcpSimulator cross-check: the numbers behind tests/test_drake_crosscheck.py.

    python benchmarks/crosscheck_report.py --json out/crosscheck.json

Runs the same comparisons as the test module (its helpers are imported from
there) and writes the recorded differences as JSON, no assertions:

* hopper: 0.3 m drop, 2 s, leg PD; Drake at 1 ms with its default 'lagged' and
  with the 'sap' approximation; LcpSimulator at h = 0.01 (and at h = 1e-3 as a
  diagnostic of the time-discretisation part of the trajectory difference);
* quadruped, biped: 0.1 m drop, 1 s, joint PD (per-joint-kind gains of the
  test) plus static feedforward; and the uniform kp = 100, kd = 5 PD without
  feedforward (unstable when sampled at 10 ms; failed steps recorded).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]


def _load_helpers():
    path = ROOT / "tests" / "test_drake_crosscheck.py"
    spec = importlib.util.spec_from_file_location("drake_crosscheck_helpers", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look the module up
    spec.loader.exec_module(mod)
    return mod


def _summary(xc, spec, drake, lcp) -> dict:
    d = xc.compare(spec, drake, lcp)
    d["lcp_failed_steps"] = lcp.info.get("failed_steps")
    d["same_contact_set"] = d["contacts_drake"] == d["contacts_lcp"]
    d["all_feet_drake"] = d["contacts_drake"] == sorted(spec.contact_names)
    d["all_feet_lcp"] = d["contacts_lcp"] == sorted(spec.contact_names)
    return d


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", required=True, type=Path, help="output JSON path")
    ap.add_argument("--quiet", action="store_true", help="no progress bar (none either when stderr is not a terminal)")
    args = ap.parse_args(argv)
    from cimpc_drake.progress import progress_bar

    bar = progress_bar(total=3, desc="crosscheck", unit="robot", quiet=args.quiet, leave=False)

    import numpy as np

    from cimpc_drake.robots import get_robot

    xc = _load_helpers()
    out: dict = {"settings": {
        "drake_time_step": xc.DRAKE_STEP, "lcp_time_step": xc.LCP_STEP, "lcp_kappa": xc.LCP_KAPPA,
        "sample_period": xc.SAMPLE, "force_threshold_N": xc.FORCE_THRESHOLD,
        "pd_gains": xc.PD_GAINS,
    }}
    t_all = time.perf_counter()

    # ---------------------------------------------------------------- hopper
    spec, drake, lcp = xc.hopper_drop()
    hop = {"default_lagged": _summary(xc, spec, drake, lcp)}
    law = xc.hopper_law(spec)
    q0 = np.array(spec.q_nominal)
    q0[1] += 0.3
    from pydrake.multibody.plant import DiscreteContactApproximation

    # add_robot_plant forwards the value to set_discrete_contact_approximation, which in
    # pydrake 1.51 takes the enum (its docstring's string "sap" raises TypeError)
    drake_sap = xc.run_drake(spec, law, q0, 2.0, approximation=DiscreteContactApproximation.kSap)
    hop["sap_approximation"] = _summary(xc, spec, drake_sap, lcp)
    lcp_fine = xc.run_lcp(spec, law, q0, 2.0, h=1e-3)
    hop["lcp_h_1e-3_vs_drake_default"] = _summary(xc, spec, drake, lcp_fine)
    hop["lcp_h_1e-2_vs_lcp_h_1e-3"] = {
        "height_diff_max": float(np.abs(lcp.q[:, 1] - lcp_fine.q[:, 1]).max()),
        "height_diff_rms": float(np.sqrt(np.mean((lcp.q[:, 1] - lcp_fine.q[:, 1]) ** 2))),
    }
    out["hopper"] = hop
    bar.update(1)

    # ---------------------------------------------------------------- legged drops
    for name in ("quadruped", "biped"):
        spec = get_robot(name)
        kp, kd = xc.pd_gains(spec)
        spec, drake, lcp = xc.legged_drop(name)
        entry = {"chosen_gains": _summary(xc, spec, drake, lcp)}
        entry["chosen_gains"]["spectral_radius_h_1e-2"] = xc.sampled_pd_spectral_radius(spec, kp, kd, xc.LCP_STEP)
        entry["chosen_gains"]["spectral_radius_h_1e-3"] = xc.sampled_pd_spectral_radius(spec, kp, kd, xc.DRAKE_STEP)
        entry["chosen_gains"]["static_feedforward"] = xc.static_torques(spec).tolist()
        spec, drake, lcp = xc.legged_drop(name, kp=100.0, kd=5.0, feedforward=False)
        u = _summary(xc, spec, drake, lcp)
        u["spectral_radius_h_1e-2"] = xc.sampled_pd_spectral_radius(spec, 100.0, 5.0, xc.LCP_STEP)
        u["spectral_radius_h_1e-3"] = xc.sampled_pd_spectral_radius(spec, 100.0, 5.0, xc.DRAKE_STEP)
        # the LCP run blew up: keep finite summaries only
        for k in ("height_diff_max", "height_diff_rms", "pitch_diff_max"):
            u[k] = u[k] if np.isfinite(u[k]) and u[k] < 1e3 else None
        entry["uniform_kp100_kd5_no_feedforward"] = u
        out[name] = entry
        bar.update(1)
    bar.close()

    out["total_wall_time"] = time.perf_counter() - t_all
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=2, default=float))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
