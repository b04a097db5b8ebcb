#!/usr/bin/env python
"""Benchmark of the interior-point LCP solver against its dense reference and Drake's Lemke.

For every problem size (n, m) of the paper's robots and batch size B it times,
per LCP, on the same random instances (generated around known solutions, 10 %
of the complementarity pairs degenerate):

  (a) dense_us                    dense-LU interior point, one problem at a time
  (b) structured_us               structured (Schur) interior point, one at a time
  (c) dense_batched_us            dense-LU interior point, whole batch in one call
  (d) structured_batched_us       structured, whole batch in one call
  (e) structured_batched_grad_us  (d) plus the implicit derivatives ∂(x, y, z)/∂(f, h)
  (f) lemke_us                    Drake's UnrevisedLemkeSolver (programs built before
                                  timing; no derivatives, no relaxed mode)

in converge mode (κ → 1e-8) and relaxed mode (κ = 1e-4), with the mean
iteration count and, for context, the time of one Newton linear solve
(factorise + predictor + corrector) of each KKT implementation.

Then the planted-solution set of :mod:`cimpc_drake.lcp.testing` (issue 15:
sizes 2×8 … 30×40, cond(E) 1 … 1e4, 10 % degenerate pairs, 30 % of the rows
of G, H, h scaled by 1e±3 in the "scaled" classes): per class the fraction
solved in converge mode to a relative residual of 1e-6 with x within 1e-2 of
the planted solution (``planted_success``), the status counts, the mean
iterations, and the fraction converged in relaxed mode (κ = 1e-4).
Methods are timed round-robin and the median of the repeats is reported.
The clock is the thread's CPU time by default (``--clock cpu``: every method is
single-threaded here, and CPU time ignores preemption by other processes on a
busy machine); ``--clock wall`` uses perf_counter.

    python benchmarks/lcp_solver.py --json lcp.json [--quick]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small matrices: threads only add overhead

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

_clock = time.thread_time  # set by --clock

from cimpc_drake.lcp import DenseKkt, FactoredLcp, LcpSolverOptions, StructuredKkt  # noqa: E402
from cimpc_drake.lcp.testing import planted_problem_set, planted_success, random_lcp_batch  # noqa: E402

SIZES = [(2, 8), (4, 4), (7, 6), (9, 16), (11, 16), (18, 24)]
ROBOT = {(2, 8): "pushbot", (4, 4): "hopper", (7, 6): "hopper3d", (9, 16): "biped",
         (11, 16): "quadruped", (18, 24): "point-foot quadruped"}
BATCHES = [1, 10, 40]


def _lemke_programs(P):
    """One MathematicalProgram per instance: the reduced LCP z = M y + q."""
    from pydrake.solvers import MathematicalProgram, UnrevisedLemkeSolver

    progs = []
    for i in range(P.E.shape[0]):
        Einv = np.linalg.inv(P.E[i])
        M = P.G[i] @ Einv @ P.F[i] - P.H[i]
        q = P.G[i] @ Einv @ P.f[i] - P.h[i]
        prog = MathematicalProgram()
        y = prog.NewContinuousVariables(len(q), "y")
        prog.AddLinearComplementarityConstraint(M, q, y)
        progs.append((prog, y))
    return UnrevisedLemkeSolver(), progs


def _round_robin(fns: dict, reps: int, min_time: float) -> dict:
    """Median seconds per call of each function, timed interleaved."""
    samples = {k: [] for k in fns}
    for f in fns.values():
        f()  # warm-up
    t_start = _clock()
    r = 0
    while r < reps or (_clock() - t_start < min_time and r < 50 * reps):
        for k, f in fns.items():
            t0 = _clock()
            f()
            samples[k].append(_clock() - t0)
        r += 1
    return {k: float(np.median(v)) for k, v in samples.items()}


def bench_size(n: int, m: int, B: int, rng, reps: int, min_time: float) -> dict:
    P = random_lcp_batch(rng, n, m, B, degenerate_probability=0.1)
    out = {}
    singles_s = [FactoredLcp(P.E[i], P.F[i], P.G[i], P.H[i]) for i in range(B)]
    singles_d = [FactoredLcp(P.E[i], P.F[i], P.G[i], P.H[i], linear_solver="dense") for i in range(B)]
    batch_s = FactoredLcp(P.E, P.F, P.G, P.H, batched=True)
    batch_d = FactoredLcp(P.E, P.F, P.G, P.H, batched=True, linear_solver="dense")
    lemke, progs = _lemke_programs(P)
    lemke_ok = [lemke.Solve(p).is_success() for p, _ in progs]

    def run_lemke():
        for p, _ in progs:
            lemke.Solve(p)

    for mode in ("relaxed", "converge"):
        opts = LcpSolverOptions(mode=mode, kappa=1e-4)
        f, h = P.f, P.h
        fns = {
            "dense_us": lambda: [s.solve(f[i], h[i], options=opts) for i, s in enumerate(singles_d)],
            "structured_us": lambda: [s.solve(f[i], h[i], options=opts) for i, s in enumerate(singles_s)],
            "dense_batched_us": lambda: batch_d.solve(f, h, options=opts),
            "structured_batched_us": lambda: batch_s.solve(f, h, options=opts),
            "structured_batched_grad_us": lambda: batch_s.solve(f, h, options=opts).derivatives(),
            "lemke_us": run_lemke,
        }
        t = _round_robin(fns, reps, min_time)
        res = {k: v / B * 1e6 for k, v in t.items()}
        R = batch_s.solve(f, h, options=opts)
        res["iterations"] = float(np.mean(R.iterations))
        res["converged_fraction"] = float(np.mean(R.converged))
        res["lemke_success_fraction"] = float(np.mean(lemke_ok))
        res["ratio_dense_over_structured_batched"] = res["dense_batched_us"] / res["structured_batched_us"]
        res["ratio_grad_over_lemke"] = res["structured_batched_grad_us"] / res["lemke_us"]
        out[mode] = res

    # one Newton linear solve (factorise + two right-hand sides) at a mid-solve point
    mats = batch_s.matrices
    y = rng.uniform(1e-3, 1.0, (B, m))
    z = rng.uniform(1e-3, 1.0, (B, m))
    sk, dk = StructuredKkt(mats), DenseKkt(mats)
    r1, r2, a3 = rng.standard_normal((B, n)), rng.standard_normal((B, m)), rng.standard_normal((B, m))

    def kkt_step(k):
        fac = k.factor(y, z)
        fac.prepare(r1, r2)
        fac.step(a3, want_x=False)
        fac.step(a3)

    t = _round_robin({"dense": lambda: kkt_step(dk), "structured": lambda: kkt_step(sk)}, reps * 5, min_time)
    out["newton_solve_us"] = {"dense": t["dense"] / B * 1e6, "structured": t["structured"] / B * 1e6,
                              "ratio": t["dense"] / t["structured"]}
    return out


def planted_rates(seed: int, per_class: int) -> dict:
    """Success rate per class of the planted-solution set (see the module docstring)."""
    from cimpc_drake.lcp import LcpStatus

    out = {}
    relaxed = LcpSolverOptions.relaxed(1e-4)
    for c, P in planted_problem_set(seed, per_class):
        lcp = FactoredLcp(P.E, P.F, P.G, P.H, batched=True)
        R = lcp.solve(P.f, P.h)
        ok = planted_success(P, R)
        Rr = lcp.solve(P.f, P.h, options=relaxed)
        out[c.name] = {
            "n": c.n, "m": c.m, "cond": c.cond, "scaled": c.scaled, "problems": int(ok.size),
            "success_fraction": float(ok.mean()),
            "status_counts": {LcpStatus(s).name: int((R.status == s).sum()) for s in np.unique(R.status)},
            "converged_but_failed_check": int((R.converged & ~ok).sum()),
            "iterations": float(np.mean(R.iterations)),
            "relaxed_converged_fraction": float(np.mean(Rr.converged)),
        }
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH", help="write the results here")
    ap.add_argument("--quick", action="store_true", help="11x16 only, B in {1, 10}, few repeats")
    ap.add_argument("--reps", type=int, default=7, help="repeats per measurement (default 7)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--planted-per-class", type=int, default=100,
                    help="problems per class of the planted-solution set (0: skip; --quick: 10)")
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                    help="cpu: thread CPU time (default; robust on a busy machine); wall: perf_counter")
    args = ap.parse_args(argv)
    global _clock
    _clock = time.thread_time if args.clock == "cpu" else time.perf_counter
    if args.reps < 1:
        ap.error("--reps must be >= 1")
    sizes = [(11, 16)] if args.quick else SIZES
    batches = [1, 10] if args.quick else BATCHES
    reps = 3 if args.quick else args.reps
    min_time = 0.05 if args.quick else 0.3
    rng = np.random.default_rng(args.seed)

    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        def tqdm(x, **_):
            return x

    results = {"sizes": {}, "meta": {
        "python": sys.version.split()[0], "numpy": np.__version__, "machine": platform.machine(),
        "cpus": os.cpu_count(), "reps": reps, "clock": args.clock, "units": "microseconds per LCP (median)",
        "kappa_relaxed": 1e-4, "kappa_tol_converge": 1e-8,
    }}
    jobs = [(n, m, B) for (n, m) in sizes for B in batches]
    t0 = time.time()
    for n, m, B in tqdm(jobs, desc="lcp benchmark", unit="case"):
        key = f"{n}x{m}"
        entry = results["sizes"].setdefault(key, {"robot": ROBOT.get((n, m), ""), "relaxed": {},
                                                  "converge": {}, "newton_solve_us": {}})
        r = bench_size(n, m, B, rng, reps, min_time)
        entry["relaxed"][str(B)] = r["relaxed"]
        entry["converge"][str(B)] = r["converge"]
        entry["newton_solve_us"][str(B)] = r["newton_solve_us"]
    results["meta"]["wall_time_s"] = time.time() - t0
    per_class = min(args.planted_per_class, 10) if args.quick else args.planted_per_class
    if per_class > 0:
        results["planted"] = planted_rates(args.seed, per_class)

    cols = ["dense_us", "structured_us", "dense_batched_us", "structured_batched_us",
            "structured_batched_grad_us", "lemke_us", "iterations"]
    print(f"\n{'size':>6} {'mode':>8} {'B':>3} " + " ".join(f"{c.replace('_us', ''):>14}" for c in cols)
          + f" {'(c)/(d)':>8} {'kkt d/s':>8}")
    for key, entry in results["sizes"].items():
        for mode in ("relaxed", "converge"):
            for B, r in entry[mode].items():
                print(f"{key:>6} {mode:>8} {B:>3} " + " ".join(f"{r[c]:14.1f}" for c in cols)
                      + f" {r['ratio_dense_over_structured_batched']:8.2f}"
                      + f" {entry['newton_solve_us'][B]['ratio']:8.2f}")
    if "planted" in results:
        pl = results["planted"]
        print(f"\nplanted-solution set ({per_class} per class), converge mode: success = relative residual "
              "<= 1e-6 and x within 1e-2")
        print(f"{'class':>30} {'success':>8} {'iters':>6} {'relaxed conv':>12}  statuses")
        for name, r in pl.items():
            print(f"{name:>30} {r['success_fraction']:8.3f} {r['iterations']:6.1f} "
                  f"{r['relaxed_converged_fraction']:12.3f}  {r['status_counts']}")
        tot = sum(r["problems"] for r in pl.values())
        ok = sum(r["success_fraction"] * r["problems"] for r in pl.values())
        results["planted_overall_success_fraction"] = ok / tot
        print(f"{'overall':>30} {ok / tot:8.4f}  ({tot} problems)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
