#!/usr/bin/env python
"""Robustness of the Go1 step and wall stand (issue 14): the step edge / wall face moved from where the
reference was planned and the plant's friction scaled below the planned μ.

Each case is a full run of ``go1-step`` / ``go1-wall-stand`` (the scenario's own duration) with the
issue's success checks; reported per case: success, the failure reason, the checks' figures (final
foot positions, wall / box-top forces and contact durations, q_rms, fallbacks, solve CPU times).

    python benchmarks/go1_terrain_robustness.py --json out/go1_robust.json \
        [--kinds step,wall] [--plant drake] [--estimator on] [--offsets -0.02,0.02] [--mu 0.5,0.7,0.85,1.0]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402


def _floats(s: str) -> list[float]:
    return [float(v) for v in s.split(",") if v.strip()]


def main(argv=None) -> int:
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.go1_terrain import build_go1_terrain

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH", required=True)
    ap.add_argument("--kinds", default="step,wall")
    ap.add_argument("--plant", default="drake", choices=("drake", "lcp"))
    ap.add_argument("--estimator", default=None, choices=("on", "off"))
    ap.add_argument("--offsets", default="-0.02,0.02", help="step / wall moved along x (m), at μ scale 1")
    ap.add_argument("--mu", default="0.5,0.7,0.85", help="plant μ / planned μ, at offset 0")
    args = ap.parse_args(argv)
    cases = [(o, 1.0) for o in _floats(args.offsets)] + [(0.0, m) for m in _floats(args.mu)]
    out = {"plant": args.plant, "estimator": args.estimator, "runs": []}
    for kind in args.kinds.split(","):
        for off, mu in cases:
            t0 = time.perf_counter()
            sc = build_go1_terrain(kind, plant=args.plant, estimator=args.estimator, offset=off, friction_scale=mu)
            res = run_scenario(sc, sc.extra["duration"])
            row = {"kind": kind, "offset_m": off, "friction_scale": mu, "success": bool(res.success),
                   "reason": res.failure_reason, "wall_s": time.perf_counter() - t0, "checks": sc.extra.get("checks")}
            out["runs"].append(row)
            print(json.dumps({k: row[k] for k in ("kind", "offset_m", "friction_scale", "success", "reason")}),
                  flush=True)
            with open(args.json, "w") as fh:
                json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
