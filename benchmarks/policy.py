#!/usr/bin/env python
"""Solve time of the CI-MPC policy per update, at each robot's default horizon (paper Table IV).

Runs the robot's scenario in closed loop (LcpSimulator plant) and records the
wall-clock time of every controller update (warm-started Gauss-Newton through
the batched time-varying LCP):

    {"<robot>": {"scenario", "horizon", "period_ms", "updates",
                 "solve_ms": {"mean", "p50", "p95", "max"}, "p95_over_period",
                 "cpu_ms": {"mean", "p95", "max"}, "cpu_p95_over_period",
                 "split_mean_ms": {"lcp_solve", "derivatives", "kkt", "overhead", "update"},
                 "scenario_success", "tracking": {"q_rms", "x_progress_m", "reference_x_progress_m"}}}

    python benchmarks/policy.py --json policy.json
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402

import numpy as np  # noqa: E402

from cimpc_drake.diagrams import SCENARIOS, run_scenario  # noqa: E402
from cimpc_drake.progress import SimulationProgress  # noqa: E402

# robot -> (scenario, simulated seconds): the paper's Table IV robots at their default horizons
CASES = {"pushbot": ("pushbot-push", 12.0), "hopper": ("hopper-forward", 20.0),
         "quadruped": ("quadruped-forward", 20.0), "hopper3d": ("hopper3d-forward", 10.0),
         "biped": ("biped-walk", 20.0), "hopper_parkour": ("hopper-parkour", 5.3)}
CASES["go1"] = ("go1-trot", 10.0)  # the Go1 point-foot policy at 100 Hz (Table V), on the point-foot plant
#: builder arguments per robot (the Go1's scenarios default to the full MultibodyPlant)
KWARGS = {"go1": {"plant": "lcp"}}


def _go1_table_v(horizon: int):
    """The Go1 defaults (100 Hz on h = 0.05 s) at a Table V horizon (knots)."""
    import copy

    from cimpc_drake.robots import get_robot

    cfg = copy.deepcopy(get_robot("go1_point_foot").defaults.controller)
    cfg.horizon = horizon
    return cfg


# the Go1 rows of Table V (issue 14): trot 0.10 s, wall stand 0.15 s, step 0.10 s horizons at 100 Hz, on
# the point-foot plant (the policy's cost does not depend on the plant)
CASES["go1_trot"] = ("go1-trot", 6.0)
CASES["go1_wall_stand"] = ("go1-wall-stand", 4.8)
CASES["go1_step"] = ("go1-step", 5.0)
KWARGS["go1_trot"] = {"plant": "lcp", "config": _go1_table_v(2)}
KWARGS["go1_wall_stand"] = {"plant": "lcp"}
KWARGS["go1_step"] = {"plant": "lcp"}


def _split_ms(res) -> dict:
    """Mean milliseconds per update by part: the batched LCP solves, the implicit
    derivatives, the Gauss-Newton KKT assembly and factorisation, and the rest of the
    update (cost and data assembly, line search bookkeeping, the controller's own work),
    from the controller's logged diagnostics (one row per update)."""
    parts = ("lcp_solve", "derivatives", "kkt")
    if not len(res.solve_ms):
        return {}
    mean = {k: float(np.mean(res.diagnostic(f"{k}_ms"))) for k in parts}
    mean["update"] = float(np.mean(res.solve_ms))
    mean["overhead"] = mean["update"] - sum(mean[k] for k in parts)
    return {k: mean[k] for k in parts + ("overhead", "update")}


def _profile_updates():
    """(profile, restore): a cProfile.Profile (thread CPU clock) enabled during every update of the
    CiMpcControllers built until ``restore()`` (the periodic event keeps the method it was declared with)."""
    import cProfile
    import time

    from cimpc_drake.systems.cimpc_controller import CiMpcController

    prof = cProfile.Profile(time.thread_time)
    update = CiMpcController.Update

    def profiled(self, context, state):
        prof.enable()
        try:
            return update(self, context, state)
        finally:
            prof.disable()

    CiMpcController.Update = profiled

    def restore():
        CiMpcController.Update = update

    return prof, restore


def _print_profile(robot: str, prof, updates: int, n: int) -> None:
    """The ``n`` entries with the most own time, in µs per update."""
    import pstats

    st = pstats.Stats(prof)
    rows = sorted(st.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:n]
    print(f"{robot}: profile of {updates} updates (µs per update: own, cumulative; calls per update)")
    for (file, line, fn), (cc, nc, tt, ct, _) in rows:
        name = fn if file == "~" else f"{os.path.basename(file)}:{line}({fn})"
        print(f"  {1e6 * tt / max(updates, 1):8.1f} {1e6 * ct / max(updates, 1):8.1f} {nc / max(updates, 1):6.2f}  {name}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--robots", metavar="NAMES", help=f"comma-separated subset of {', '.join(CASES)}")
    ap.add_argument("--quiet", action="store_true", help="no progress bar (none either when stderr is not a terminal)")
    ap.add_argument("--cpu-split", action="store_true",
                    help="time the split (and solve_ms) in thread CPU time: the controller's and optimiser's "
                         "time.perf_counter reads time.thread_time for the run (on a loaded machine wall-clock "
                         "parts include preemption by other processes)")
    ap.add_argument("--profile", type=int, metavar="N", default=0,
                    help="cProfile the controller's updates (thread CPU clock) and print the N entries with "
                         "the most own time per robot (the profiler inflates the timings of that run)")
    ap.add_argument("--duration-scale", type=float, default=1.0, metavar="S",
                    help="simulate S times each robot's duration (e.g. 0.25 for a quick profile)")
    args = ap.parse_args(argv)
    if args.cpu_split:
        import time

        time.perf_counter = time.thread_time
    robots = list(CASES) if not args.robots else args.robots.split(",")
    unknown = [r for r in robots if r not in CASES]
    if unknown:
        ap.error(f"unknown robot(s) {', '.join(unknown)}; known: {', '.join(CASES)}")
    if not (args.duration_scale > 0):
        ap.error("--duration-scale must be positive")
    out = {}
    for robot in robots:
        scenario, duration = CASES[robot]
        duration *= args.duration_scale
        prof, restore = _profile_updates() if args.profile > 0 else (None, None)
        sc = SCENARIOS[scenario](**KWARGS.get(robot, {}))
        if restore is not None:
            restore()
        with SimulationProgress(duration, solve_times=sc.live_solve_times, desc=f"{robot} ({scenario})",
                                quiet=args.quiet, leave=False) as bar:
            res = run_scenario(sc, duration, monitor=bar if bar.enabled else None)
        if prof is not None:
            _print_profile(robot, prof, len(res.solve_ms), args.profile)
        s = res.solve_ms
        period = getattr(sc.controller, "period", sc.reference.h) * 1e3  # the update period
        split = _split_ms(res)
        cpu = res.diagnostic("cpu_ms")
        out[robot] = {
            "scenario": scenario, "horizon": sc.controller.optimizer.H, "period_ms": period,
            "updates": int(len(s)),
            "solve_ms": {"mean": float(s.mean()), "p50": float(np.percentile(s, 50)),
                         "p95": float(np.percentile(s, 95)), "max": float(s.max())},
            "p95_over_period": float(np.percentile(s, 95) / period),
            # the same updates in CPU time of the controller's thread (immune to preemption
            # by other processes; equals wall time on an idle machine)
            "cpu_ms": {"mean": float(cpu.mean()), "p95": float(np.percentile(cpu, 95)), "max": float(cpu.max())},
            "cpu_p95_over_period": float(np.percentile(cpu, 95) / period),
            "split_mean_ms": split,
            "scenario_success": bool(res.success),
            # the run's tracking (q_rms against the reference, forward progress): accuracy side by side
            "tracking": res.summary(sc.reference, period)["tracking"],
        }
        r = out[robot]
        print(f"{robot:10s} H={r['horizon']} period {period:.1f} ms  solve mean {r['solve_ms']['mean']:.2f} "
              f"p95 {r['solve_ms']['p95']:.2f} max {r['solve_ms']['max']:.2f} ms  p95/period {r['p95_over_period']:.2f}"
              f"  (cpu mean {r['cpu_ms']['mean']:.2f} p95 {r['cpu_ms']['p95']:.2f})"
              "  split: " + ", ".join(f"{k} {v:.2f}" for k, v in split.items()))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
