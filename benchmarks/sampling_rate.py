#!/usr/bin/env python
"""Sampling-rate robustness (paper §V-A): every scenario on the LcpSimulator stepping at
several multiples of the reference rate, the policy running at the reference rate.

For each scenario and sub-step count it runs the closed loop and records the
scenario's own success criterion and its tracking summary:

    {"<scenario>": {"<substeps>": {"success", "failure_reason", "q_rms", "x_progress_m",
                                   "reference_x_progress_m", "fallbacks", "wall_time_s"}}}

    python benchmarks/sampling_rate.py --json sampling.json [--scenarios a,b] [--substeps 5,10]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402

from cimpc_drake.diagrams import SCENARIOS, run_scenario  # noqa: E402
from cimpc_drake.progress import SimulationProgress  # noqa: E402

#: scenario -> simulated seconds (the durations of the scenarios' acceptance runs)
DURATIONS = {"pushbot-push": 12.0, "hopper-in-place": 10.0, "hopper-forward": 20.0, "quadruped-forward": 20.0,
             "biped-walk": 20.0, "hopper3d-forward": 10.0, "hopper-parkour": 5.3}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--scenarios", metavar="NAMES", help="comma-separated (default: every registered one in DURATIONS)")
    ap.add_argument("--substeps", default="5,10", help="comma-separated simulator steps per policy period")
    ap.add_argument("--duration", type=float, default=None, help="override every scenario's duration (s)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar (none either when stderr is not a terminal)")
    args = ap.parse_args(argv)
    names = args.scenarios.split(",") if args.scenarios else [n for n in DURATIONS if n in SCENARIOS]
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        ap.error(f"unknown scenario(s) {', '.join(unknown)}; known: {', '.join(SCENARIOS)}")
    try:
        substeps = [int(s) for s in args.substeps.split(",")]
    except ValueError:
        ap.error(f"--substeps must be comma-separated integers, got {args.substeps!r}")
    out: dict = {}
    for name in names:
        duration = args.duration or DURATIONS.get(name, 10.0)
        for k in substeps:
            sc = SCENARIOS[name](plant="lcp", substeps=k)
            with SimulationProgress(duration, solve_times=sc.live_solve_times, desc=f"{name} substeps {k}",
                                    quiet=args.quiet, leave=False) as bar:
                res = run_scenario(sc, duration, monitor=bar if bar.enabled else None)
            s = res.summary(sc.reference, sc.reference.h * 1e3)
            r = {"success": s["success"], "failure_reason": s["failure_reason"], "duration_s": duration,
                 "q_rms": s["tracking"]["q_rms"], "x_progress_m": s["tracking"]["x_progress_m"],
                 "reference_x_progress_m": s["tracking"]["reference_x_progress_m"],
                 "fallbacks": s["policy"]["fallbacks"], "wall_time_s": s["wall_time_s"]}
            out.setdefault(name, {})[str(k)] = r
            print(f"{name:18s} substeps {k:2d}: {'ok  ' if r['success'] else 'FAIL'} q_rms {r['q_rms']:.4f} "
                  f"progress {r['x_progress_m']:.3f} / {r['reference_x_progress_m']:.3f} m  "
                  f"fallbacks {r['fallbacks']}  {r['failure_reason']}", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
