"""``cimpc experiment NAME [--samples N] [--out DIR] [--scheduler tcp://HOST:PORT] [--workers N] ...``."""

from __future__ import annotations

import argparse
import sys

from cimpc_drake.cli_args import positive_float, positive_int

__all__ = ["add_subparser", "main"]

NAMES = ("monte-carlo", "terrains", "payload", "incline", "pushes")


def add_subparser(sub) -> argparse.ArgumentParser:
    """Add ``experiment`` to the ``cimpc`` subcommands."""
    ex = sub.add_parser("experiment", help="the paper's simulation experiments on Dask (" + ", ".join(NAMES) + ")")
    ex.add_argument("name", help="experiment: " + ", ".join(NAMES))
    ex.add_argument("--samples", type=positive_int, default=None,
                    help="monte-carlo: starts per robot and plant (100); terrains: amplitude levels (2); "
                         "incline: levels from 0 deg (6); pushes: bisection steps (6)")
    ex.add_argument("--scale", type=positive_float, default=1.0, help="scale of the perturbation ranges (1.5: 1.5x)")
    ex.add_argument("--duration", type=positive_float, default=None, help="simulated seconds per job")
    ex.add_argument("--seed", type=int, default=0)
    ex.add_argument("--plants", default="lcp,drake", help="comma list of lcp, drake")
    ex.add_argument("--robots", default=None, help="monte-carlo: comma list of hopper, quadruped (default: both)")
    from cimpc_drake.baselines.registry import CONTROLLERS

    ex.add_argument("--controller", default="cimpc", choices=tuple(CONTROLLERS),
                    help="cimpc, or a baseline in place of CI-MPC for the experiment's scenarios that offer it: "
                         + ", ".join(CONTROLLERS))
    ex.add_argument("--out", default=None, help="results folder (default: ./experiment-results/NAME)")
    ex.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="an existing Dask scheduler")
    ex.add_argument("--workers", type=positive_int, default=None,
                    help="LocalCluster worker processes (default: one per core)")
    ex.add_argument("--timeout", type=positive_float, default=None,
                    help="wall-time limit per job in s (default 60 + 40 x duration)")
    ex.add_argument("--retry-failed", action="store_true", help="rerun the jobs recorded as failed")
    ex.add_argument("--no-progress", "--quiet", "-q", dest="no_progress", action="store_true",
                    help="no progress bar (drawn only on a terminal anyway)")
    ex.set_defaults(fn=main)
    return ex


def main(args) -> int:
    """Run ``cimpc experiment`` with parsed ``args``; exit code 0, or 2 for bad input / no scheduler."""
    from cimpc_drake.experiments.definitions import EXPERIMENTS, Options
    from cimpc_drake.experiments.runner import ExperimentError, run_experiment

    if args.name not in EXPERIMENTS:
        print(f"unknown experiment {args.name!r}; known: {', '.join(EXPERIMENTS)}", file=sys.stderr)
        return 2
    try:
        opts = Options(samples=args.samples, scale=args.scale, duration=args.duration, seed=args.seed,
                       plants=tuple(p.strip() for p in args.plants.split(",") if p.strip()),
                       controller=args.controller,
                       robots=None if args.robots is None else tuple(r.strip() for r in args.robots.split(",") if r.strip()))
        results = run_experiment(args.name, args.out or f"experiment-results/{args.name}", options=opts,
                                 scheduler=args.scheduler, workers=args.workers, timeout=args.timeout,
                                 progress=not args.no_progress, retry_failed=args.retry_failed)
    except (ValueError, ExperimentError) as exc:
        print(f"cimpc experiment: {exc}", file=sys.stderr)
        return 2
    out = args.out or f"experiment-results/{args.name}"
    print(f"{results['jobs']} jobs ({results['jobs_failed']} failed); report: {out}/report.md", file=sys.stderr)
    return 0
