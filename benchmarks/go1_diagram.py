#!/usr/bin/env python
"""Real-time factor of the whole Go1 diagram (issue 13) and its split by system.

The full Drake Go1 (SAP, 1 ms) with sensors, the Kalman filter, the state map, CI-MPC at
100 Hz and the 1 kHz force controller, trotting (go1_trot, no pushes, no recording). Every
Python LeafSystem's callbacks (Calc*/Update methods) are timed in thread CPU time,
exclusively (time spent evaluating an upstream system inside a callback is that system's);
the rest of the step — the MultibodyPlant and SceneGraph, Drake's IMU systems, the loggers
and the Simulator itself, all C++ — is reported as ``plant_and_drake``.

    {"sim_time_s", "wall_s", "cpu_s", "real_time_factor" (sim / wall), "cpu_real_time_factor"
     (sim / thread CPU), "per_sim_second_ms": {"<system>": CPU ms per simulated second, ...,
     "plant_and_drake"}, "share": {...}}

    python benchmarks/go1_diagram.py --json go1_diagram.json [--duration 4] [--estimator off]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import functools  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402

_ACC: dict = defaultdict(float)
_STACK: list = []


def _timed(name: str, fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        now = time.thread_time()
        if _STACK:
            _ACC[_STACK[-1][0]] += now - _STACK[-1][1]
        _STACK.append([name, now])
        try:
            return fn(*args, **kwargs)
        finally:
            end = time.thread_time()
            _ACC[name] += end - _STACK[-1][1]
            _STACK.pop()
            if _STACK:
                _STACK[-1][1] = end

    return wrapper


def instrument() -> list[str]:
    """Wrap the callbacks of the diagram's Python LeafSystems (before they are constructed:
    the Declare* calls bind the class attributes)."""
    from cimpc_drake.diagrams import go1 as dgo1
    from cimpc_drake.systems import cimpc_controller, contact_forces, force_plan, go1_force_controller
    from cimpc_drake.systems import go1_sensors, knot_difference, latency, legged_estimator, state_map

    classes = {"cimpc_controller": cimpc_controller.CiMpcController,
               "force_controller": go1_force_controller.Go1ForceController,
               "estimator": legged_estimator.LeggedKalmanFilter, "sensors": go1_sensors.Go1Sensors,
               "state_maps": state_map.StateMap, "knot_difference": knot_difference.KnotDifference,
               "plan_conversion": force_plan.PlanToForcePlan, "plan_latency": latency.PlanLatency,
               "contact_force_reporter": contact_forces.ContactForceReporter, "pushes": dgo1.Go1Pushes,
               "contact_check": dgo1._NonFootContacts}
    for label, cls in classes.items():
        for attr in list(vars(cls)):
            if attr.startswith(("Calc", "Update", "_Calc", "Draw")) and callable(getattr(cls, attr)):
                setattr(cls, attr, _timed(label, getattr(cls, attr)))
    return list(classes)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--duration", type=float, default=4.0, help="simulated seconds")
    ap.add_argument("--estimator", choices=("on", "off"), default="on")
    ap.add_argument("--latency", default="off", help="off, measured or a delay in seconds")
    args = ap.parse_args(argv)
    if not args.duration > 0:
        ap.error("--duration must be positive")
    labels = instrument()
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.go1 import build_go1

    sc = build_go1(motion="go1_trot", name="go1-diagram", plant="drake", estimator=args.estimator,
                   latency=args.latency)
    _ACC.clear()
    c0 = time.thread_time()
    res = run_scenario(sc, args.duration)
    cpu = time.thread_time() - c0
    per = {k: 1e3 * _ACC.get(k, 0.0) / args.duration for k in labels}
    per["plant_and_drake"] = 1e3 * (cpu - sum(_ACC.values())) / args.duration
    out = {"sim_time_s": args.duration, "wall_s": res.wall_time_s, "cpu_s": cpu,
           "real_time_factor": args.duration / res.wall_time_s, "cpu_real_time_factor": args.duration / cpu,
           "estimator": args.estimator, "latency": args.latency, "scenario_success": bool(res.success),
           "per_sim_second_ms": per, "share": {k: v / (1e3 * cpu / args.duration) for k, v in per.items()}}
    print(f"RTF {out['real_time_factor']:.3f} (wall), {out['cpu_real_time_factor']:.3f} (thread CPU); "
          "CPU ms per simulated s: " + ", ".join(f"{k} {v:.0f}" for k, v in sorted(per.items(), key=lambda kv: -kv[1])))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
