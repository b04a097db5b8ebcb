#!/usr/bin/env python
"""Solve time of the CI-MPC policy per update, at each robot's default horizon (paper Table IV).

Runs the robot's scenario in closed loop (LcpSimulator plant) and records the
wall-clock time of every controller update (warm-started Gauss-Newton through
the batched time-varying LCP):

    {"<robot>": {"scenario", "horizon", "period_ms", "updates",
                 "solve_ms": {"mean", "p50", "p95", "max"}, "p95_over_period"}}

    python benchmarks/policy.py --json policy.json
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402

import numpy as np  # noqa: E402

from cimpc_drake.diagrams import SCENARIOS, run_scenario  # noqa: E402

# robot -> (scenario, simulated seconds); robots whose scenario needs a generated reference come later
CASES = {"pushbot": ("pushbot-push", 12.0), "hopper": ("hopper-forward", 20.0),
         "quadruped": ("quadruped-forward", 20.0)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args(argv)
    out = {}
    for robot, (scenario, duration) in CASES.items():
        sc = SCENARIOS[scenario]()
        res = run_scenario(sc, duration)
        s = res.solve_ms
        period = sc.reference.h * 1e3
        out[robot] = {
            "scenario": scenario, "horizon": sc.controller.optimizer.H, "period_ms": period,
            "updates": int(len(s)),
            "solve_ms": {"mean": float(s.mean()), "p50": float(np.percentile(s, 50)),
                         "p95": float(np.percentile(s, 95)), "max": float(s.max())},
            "p95_over_period": float(np.percentile(s, 95) / period),
            "scenario_success": bool(res.success),
        }
        r = out[robot]
        print(f"{robot:10s} H={r['horizon']} period {period:.0f} ms  solve mean {r['solve_ms']['mean']:.1f} "
              f"p95 {r['solve_ms']['p95']:.1f} max {r['solve_ms']['max']:.1f} ms  p95/period {r['p95_over_period']:.2f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
