#!/usr/bin/env python
"""Real-time factor of the LcpSimulator (the paper's simulator, eq. 11) in each scenario.

Runs every scenario in closed loop on the LcpSimulator plant at the robot's default
substeps and times, in CPU seconds of the simulating thread, the plant's discrete
updates alone (the nonlinear contact step) and the whole run (plant, controller and
the rest of the diagram):

    {"<scenario>": {"sim_time_s", "plant_step_s", "steps", "plant_cpu_s", "plant_ms_per_step",
                    "plant_rtf", "run_cpu_s", "run_rtf", "wall_rtf", "success",
                    "q_rms", "x_progress_m"}}

plant_rtf = simulated seconds / plant CPU seconds (≥ 1: the plant alone is faster than
real time); run_rtf the same for the whole run.

    python benchmarks/simulator.py --json simulator.json [--scenarios a,b] [--duration-scale 0.25]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from cimpc_drake.diagrams import SCENARIOS, run_scenario  # noqa: E402
from cimpc_drake.systems import lcp_simulator  # noqa: E402

# scenario -> simulated seconds (the policy benchmark's durations; the pushbot's whole push run)
CASES = {"pushbot-push": 12.0, "hopper-forward": 20.0, "hopper3d-forward": 10.0, "quadruped-forward": 20.0,
         "biped-walk": 20.0, "hopper-parkour": 5.3}


class _PlantClock:
    """CPU seconds spent in LcpSimulator.Update (class-level wrapper, installed for one run)."""

    def __init__(self):
        self.seconds, self.steps = 0.0, 0
        self._orig = None

    def __enter__(self):
        self._orig = orig = lcp_simulator.LcpSimulator.Update
        clock = self

        def Update(sim, context, discrete_state):
            t = time.thread_time()
            orig(sim, context, discrete_state)
            clock.seconds += time.thread_time() - t
            clock.steps += 1

        lcp_simulator.LcpSimulator.Update = Update
        return self

    def __exit__(self, *exc):
        lcp_simulator.LcpSimulator.Update = self._orig


def measure(name: str, duration: float) -> dict:
    with _PlantClock() as clock:  # the wrapper must be in place when the system declares its update
        sc = SCENARIOS[name](plant="lcp")
        sims = [s for s in sc.diagram.GetSystems() if isinstance(s, lcp_simulator.LcpSimulator)]
        t = time.thread_time()
        res = run_scenario(sc, duration)
        run_cpu = time.thread_time() - t
    summ = res.summary(sc.reference, sc.reference.h * 1e3)
    sim_t = res.sim_time_s
    return {
        "sim_time_s": sim_t, "plant_step_s": sims[0].h if sims else None, "steps": clock.steps,
        "plant_cpu_s": clock.seconds,
        "plant_ms_per_step": 1e3 * clock.seconds / max(clock.steps, 1),
        "plant_rtf": sim_t / clock.seconds if clock.seconds > 0 else None,
        "run_cpu_s": run_cpu, "run_rtf": sim_t / run_cpu if run_cpu > 0 else None,
        "wall_rtf": summ["real_time_factor"], "success": bool(res.success),
        "q_rms": summ["tracking"]["q_rms"], "x_progress_m": summ["tracking"]["x_progress_m"],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--scenarios", metavar="NAMES", help=f"comma-separated subset of {', '.join(CASES)}")
    ap.add_argument("--duration-scale", type=float, default=1.0, metavar="S",
                    help="multiply every simulated duration by S (short runs: the RTF, not the verdict)")
    args = ap.parse_args(argv)
    names = list(CASES) if not args.scenarios else args.scenarios.split(",")
    unknown = [n for n in names if n not in CASES]
    if unknown:
        ap.error(f"unknown scenario(s) {', '.join(unknown)}; known: {', '.join(CASES)}")
    if not (np.isfinite(args.duration_scale) and args.duration_scale > 0):
        ap.error("--duration-scale must be positive")
    out = {}
    for name in names:
        r = out[name] = measure(name, CASES[name] * args.duration_scale)
        print(f"{name:18s} {r['sim_time_s']:5.1f} s sim, {r['steps']} steps of {1e3 * r['plant_step_s']:.1f} ms: "
              f"plant {r['plant_ms_per_step']:.2f} ms/step, RTF plant {r['plant_rtf']:.2f}, whole run "
              f"{r['run_rtf']:.2f}  success {r['success']}  q_rms {r['q_rms']:.4f}", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
