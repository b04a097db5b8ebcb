#!/usr/bin/env python
"""Scaling of ``cimpc experiment`` on a LocalCluster: the same small experiment with 1 worker and
with 2 workers (issue 16's closing note: "wall time of the Monte Carlo on 2 workers vs 1").

Each run is a fresh ``run_experiment`` into its own temporary folder (same jobs, same seed):
by default the Monte Carlo of the hopper on the LcpSimulator, ``--samples`` perturbed starts of
``--duration`` s. Per worker count: the jobs' wall time (first submission to last result, the
runner's ``last_run``), the whole call's wall time (cluster start and report included), the
summed per-job wall times and their ratio to the jobs' wall time (how many jobs ran at once),
and the outcomes (the runs must agree: same starts, same results). Then the speed-up
wall(1 worker) / wall(N workers). Run it on a quiet machine: on a loaded one the speed-up
measures the load, not the runner. Each worker process pays its first job's imports and model
set-up (a second or two), so very short jobs understate the speed-up.

    {"settings": {...}, "machine": {"cpus", "load_average_before"},
     "runs": {"1": {"jobs_wall_s", "call_wall_s", "summed_job_s", "concurrency", "jobs", "failed",
                    "recovered"}, "2": {...}},
     "speedup_jobs_wall": wall_1 / wall_2, "speedup_call_wall": ...}

    python benchmarks/experiment_scaling.py --json experiment_scaling.json [--samples 8] [--duration 3]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from cimpc_drake.experiments import Options, run_experiment  # noqa: E402
from cimpc_drake.experiments.runner import load_records  # noqa: E402


def run_once(experiment: str, opts: Options, workers: int, folder: Path, timeout: float | None) -> dict:
    """One run of ``experiment`` on a LocalCluster of ``workers`` processes into ``folder``."""
    t0 = time.perf_counter()
    res = run_experiment(experiment, folder, options=opts, workers=workers, timeout=timeout, progress=False)
    call = time.perf_counter() - t0
    recs = list(load_records(folder).values())
    summed = sum(float(r.get("elapsed_s", 0.0)) for r in recs)
    jobs_wall = float(res["last_run"]["jobs_s"])
    return {"workers": workers, "jobs_wall_s": jobs_wall, "call_wall_s": call, "summed_job_s": summed,
            "concurrency": summed / jobs_wall if jobs_wall > 0 else None, "jobs": len(recs),
            "failed": sum(r.get("status") != "done" for r in recs),
            "outcomes": {r["key"]: bool(r.get("outcome", {}).get("ok")) for r in recs if r.get("status") == "done"},
            "pids": len({r.get("pid") for r in recs})}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--experiment", default="monte-carlo")
    ap.add_argument("--robots", default="hopper", help="comma list (the experiment's --robots)")
    ap.add_argument("--plants", default="lcp")
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--duration", type=float, default=3.0, help="simulated s per job")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", default="1,2", help="comma list of worker counts, run in this order")
    ap.add_argument("--timeout", type=float, default=None, help="per-job wall limit (s)")
    ap.add_argument("--keep", metavar="DIR", help="keep each run's folder under DIR (default: a temporary one)")
    args = ap.parse_args(argv)
    try:
        counts = [int(w) for w in args.workers.split(",") if w.strip()]
    except ValueError:
        ap.error(f"--workers must be a comma list of positive integers, got {args.workers!r}")
    if not counts or any(c < 1 for c in counts):
        ap.error(f"--workers must be a comma list of positive integers, got {args.workers!r}")
    if args.samples < 1 or not args.duration > 0:
        ap.error("--samples must be a positive integer and --duration positive")
    try:
        opts = Options(samples=args.samples, duration=args.duration, seed=args.seed,
                       plants=tuple(p for p in args.plants.split(",") if p),
                       robots=tuple(r for r in args.robots.split(",") if r) or None)
    except ValueError as exc:
        ap.error(str(exc))
    out = {"settings": {"experiment": args.experiment, "robots": args.robots, "plants": args.plants,
                        "samples": args.samples, "duration_s": args.duration, "seed": args.seed,
                        "workers": counts, "clock": "wall (perf_counter)"},
           "machine": {"cpus": os.cpu_count(), "load_average_before": list(os.getloadavg())}, "runs": {}}
    base = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="cimpc_scaling_"))
    for n in counts:
        folder = base / f"{args.experiment}-{n}-workers"
        if folder.exists() and any(folder.iterdir()):
            ap.error(f"--keep: {folder} is not empty (each run must start from nothing)")
        r = run_once(args.experiment, opts, n, folder, args.timeout)
        out["runs"][str(n)] = r
        print(f"{n} worker(s): {r['jobs']} jobs ({r['failed']} failed) in {r['jobs_wall_s']:.1f} s "
              f"(call {r['call_wall_s']:.1f} s); summed job time {r['summed_job_s']:.1f} s, "
              f"concurrency {r['concurrency']:.2f}", flush=True)
    first = out["runs"][str(counts[0])]
    for n in counts[1:]:
        r = out["runs"][str(n)]
        r["speedup_jobs_wall"] = first["jobs_wall_s"] / r["jobs_wall_s"]
        r["speedup_call_wall"] = first["call_wall_s"] / r["call_wall_s"]
        r["same_outcomes"] = r["outcomes"] == first["outcomes"]
        print(f"{n} vs {counts[0]} worker(s): speed-up {r['speedup_jobs_wall']:.2f} (jobs wall), "
              f"{r['speedup_call_wall']:.2f} (whole call); same outcomes: {r['same_outcomes']}")
    if len(counts) >= 2:
        out["speedup_jobs_wall"] = out["runs"][str(counts[1])]["speedup_jobs_wall"]
        out["speedup_call_wall"] = out["runs"][str(counts[1])]["speedup_call_wall"]
    out["machine"]["load_average_after"] = list(os.getloadavg())
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
