#!/usr/bin/env python
"""The largest trunk push the trotting Go1 survives (issue 13), by bisection.

Each trial: the go1_trot reference on the full Drake Go1 (SAP, 1 ms) under CI-MPC at 100 Hz
and the low-level force controller, one horizontal push of the given impulse at the body CoM
(spread over 0.1 s) at ``--push-time``, simulated to push time + 2 s; survived = issue 13's
criteria (no fall, trot resumed within 2 s, feet within 0.15 m of their reference positions
at the end). The impulse is bisected on [0, ``--max``] N·s for each direction (lateral +y,
forward +x) and each setting: the estimator on (sensors + Kalman filter, default noise),
off (true state), and on with the plan delayed by the measured solve time.

    {"settings": {...}, "results": {"<setting>": {"lateral": {"survived_Ns", "failed_Ns",
     "trials": [{"impulse_Ns", "survived", "reason"}]}, "forward": {...}}}}

    python benchmarks/go1_push.py --json go1_push.json [--iterations 4] [--settings true,estimator]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from cimpc_drake.diagrams import run_scenario  # noqa: E402
from cimpc_drake.diagrams.go1_push import GO1_PUSH_DIRECTIONS, build_go1_push  # noqa: E402
from cimpc_drake.experiments.definitions import push_chain  # noqa: E402

SETTINGS = {"true_state": {"estimator": "off"}, "estimator": {"estimator": "on"},
            "estimator_latency": {"estimator": "on", "latency": "measured"}}
DIRECTIONS = GO1_PUSH_DIRECTIONS


def trial(setting: dict, direction, impulse: float, push_time: float) -> tuple[bool, str]:
    """One push of ``impulse`` N·s along ``direction``; (survived, reason)."""
    sc = build_go1_push(scenario="go1-trot", plant="drake", direction=direction, impulse=impulse,
                        push_time=push_time, **setting)
    res = run_scenario(sc, sc.extra["duration"])
    return bool(res.success), res.failure_reason


def bisect(setting: dict, direction, hi: float, iterations: int, push_time: float) -> dict:
    """Bisection on the impulse over [0, ``hi``] (0, the unpushed trot, assumed survived; ``hi``
    tried first): :func:`cimpc_drake.experiments.definitions.push_chain` without expansions,
    as the ``pushes`` experiment's chains."""
    trials, outcomes = [], []
    while True:
        values, lo, fail = push_chain(hi, iterations + 1, outcomes, expansions=0)
        if len(outcomes) >= len(values):
            return {"survived_Ns": lo, "failed_Ns": fail, "trials": trials}
        ok, why = trial(setting, direction, values[len(outcomes)], push_time)
        trials.append({"impulse_Ns": values[len(outcomes)], "survived": ok, "reason": why})
        outcomes.append(ok)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--settings", default=",".join(SETTINGS), help=f"comma-separated subset of {', '.join(SETTINGS)}")
    ap.add_argument("--directions", default=",".join(DIRECTIONS), help="lateral,forward")
    ap.add_argument("--max", type=float, default=12.0, help="upper end of the bisection (N·s)")
    ap.add_argument("--iterations", type=int, default=4, help="bisection steps after the first trial at --max")
    ap.add_argument("--push-time", type=float, default=1.2, help="time of the push (s; trot settled by then)")
    args = ap.parse_args(argv)
    settings = args.settings.split(",")
    dirs = args.directions.split(",")
    for s in settings:
        if s not in SETTINGS:
            ap.error(f"--settings: unknown setting {s!r}; known: {', '.join(SETTINGS)}")
    for d in dirs:
        if d not in DIRECTIONS:
            ap.error(f"--directions: unknown direction {d!r}; known: {', '.join(DIRECTIONS)}")
    if not (args.max > 0 and args.iterations >= 0 and args.push_time > 0):
        ap.error("--max and --push-time must be positive, --iterations >= 0")
    out = {"settings": {"max_Ns": args.max, "iterations": args.iterations, "push_time_s": args.push_time,
                        "push_duration_s": 0.1, "reference": "go1_trot", "plant": "drake SAP 1 ms"},
           "results": {}}
    for s in settings:
        out["results"][s] = {}
        for d in dirs:
            t0 = time.perf_counter()
            r = bisect(SETTINGS[s], d, args.max, args.iterations, args.push_time)
            r["wall_s"] = time.perf_counter() - t0
            out["results"][s][d] = r
            print(f"{s:18s} {d:8s} survived {r['survived_Ns']:.2f} N·s"
                  + ("" if r["failed_Ns"] is None else f", failed {r['failed_Ns']:.2f} N·s")
                  + f"  ({len(r['trials'])} trials, {r['wall_s']:.0f} s)", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
