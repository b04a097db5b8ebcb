#!/usr/bin/env python
"""Expansion point of the time-varying LCP (eqs. 19-21): the reference's (q̄, ū, γ̄, β̄) vs
q̄ with zero impulses, side by side on every shipped scenario and both plants.

    {"<scenario>": {"<plant>": {"reference": {"success", "failure_reason", "q_rms", "x_progress_m",
                                              "reference_x_progress_m", "fallbacks", "solve_p95_ms"},
                                "zero_impulses": {...}}}}

    python benchmarks/expansion_point.py --json expansion.json [--scenarios a,b] [--plants lcp,drake]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402

import numpy as np  # noqa: E402

from cimpc_drake.diagrams import SCENARIOS, run_scenario  # noqa: E402
from cimpc_drake.planning.linearization import EXPANSIONS  # noqa: E402

#: scenario -> simulated seconds (the durations of the tests; the parkour's whole task)
DURATIONS = {"pushbot-push": 12.0, "hopper-in-place": 2.0, "hopper-forward": 3.0, "hopper-parkour": 4.4,
             "hopper3d-forward": 3.0, "quadruped-forward": 2.0, "biped-walk": 2.0}


def run(scenario: str, plant: str, expansion: str, duration: float) -> dict:
    default = SCENARIOS[scenario](plant=plant).controller.config  # the scenario's own settings
    sc = SCENARIOS[scenario](plant=plant, config=dataclasses.replace(default, expansion=expansion))
    res = run_scenario(sc, duration)
    s = res.summary(sc.reference, sc.reference.h * 1e3)
    return {"success": bool(res.success), "failure_reason": res.failure_reason, "q_rms": s["tracking"]["q_rms"],
            "x_progress_m": s["tracking"]["x_progress_m"],
            "reference_x_progress_m": s["tracking"]["reference_x_progress_m"],
            "fallbacks": s["policy"]["fallbacks"], "solve_p95_ms": float(np.percentile(res.diagnostic("cpu_ms"), 95))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--scenarios", help=f"comma-separated subset of {', '.join(DURATIONS)}")
    ap.add_argument("--plants", default="lcp,drake")
    args = ap.parse_args(argv)
    names = list(DURATIONS) if not args.scenarios else args.scenarios.split(",")
    out = {}
    for name in names:
        out[name] = {}
        for plant in args.plants.split(","):
            out[name][plant] = {e: run(name, plant, e, DURATIONS[name]) for e in EXPANSIONS}
            row = out[name][plant]
            print(f"{name:18s} {plant:5s} " + "  ".join(
                f"{e}: {'ok ' if r['success'] else 'FAIL'} q_rms {r['q_rms']:.4f} "
                f"prog {r['x_progress_m'] if r['x_progress_m'] is None else round(r['x_progress_m'], 3)}"
                for e, r in row.items()), flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
