#!/usr/bin/env python
"""Benchmark of the time-varying LCP (paper eqs. 19-21) for every robot.

For each robot: the offline pre-computation per knot (contact terms from the
MultibodyPlant, LCP assembly, structured pre-factorisation), and the online
time to evaluate one MPC horizon (q_{t+1} for every knot with the Jacobians
∂q_{t+1}/∂(q_{t-1}, q_t, u_t)) in one batched call versus one LCP at a time,
in relaxed mode (κ = 1e-4, as CI-MPC plans).  The trajectory is the nominal
stance with a small sway, so the stance contacts are active.

    python benchmarks/contact_dynamics.py --json contact.json
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from cimpc_drake.contact.model import PlantContactModel  # noqa: E402
from cimpc_drake.contact.tvlcp import TimeVaryingLcp  # noqa: E402
from cimpc_drake.lcp import LcpSolverOptions  # noqa: E402
from cimpc_drake.progress import progress_bar  # noqa: E402
from cimpc_drake.robots import get_robot  # noqa: E402

# horizon and time step per robot (the paper's Table IV settings)
SETTINGS = {"pushbot": (40, 0.04), "hopper": (10, 0.01), "hopper3d": (20, 0.01),
            "quadruped": (10, 0.0156), "biped": (15, 0.0157)}


def _median_time(fn, reps: int) -> float:
    fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def bench_robot(name: str, reps: int) -> dict:
    spec = get_robot(name)
    H, h = SETTINGS[name]
    model = PlantContactModel.from_spec(spec)
    T = 2 * H
    q0 = np.array(spec.q_nominal)
    sway = 1e-3 * np.sin(np.linspace(0, 2 * np.pi, T + 2))[:, None] * np.ones(model.nq)
    q_ref = q0 + sway
    t0 = time.perf_counter()
    tv = TimeVaryingLcp(model, q_ref, h)
    offline = (time.perf_counter() - t0) / T
    knots = np.arange(H)
    q_prev, q = q_ref[:H], q_ref[1 : H + 1]
    u = np.zeros((H, model.nu))
    opts = LcpSolverOptions.relaxed(1e-4)
    singles = [tv.lcp.take(np.array([k])) for k in range(H)]  # offline, like the batch

    def batched():
        return tv.evaluate(knots, q_prev, q, u, options=opts)

    def sequential():
        theta = np.concatenate([q_prev, q, u], axis=1)
        for k in range(H):
            f = tv.f0[k] + tv.Df[k] @ theta[k]
            hv = tv.h0[k] + tv.Dh[k] @ theta[k]
            r = singles[k].solve(f[None], hv[None], options=opts)
            r.sensitivity(tv.Df[k][None], tv.Dh[k][None])

    tb = _median_time(batched, reps)
    ts = _median_time(sequential, reps)
    out = batched()
    return {
        "H": H, "h": h, "nq": model.nq, "nu": model.nu, "m": tv.layout.m,
        "offline_ms_per_knot": offline * 1e3,
        "online_batched_ms": tb * 1e3,
        "online_sequential_ms": ts * 1e3,
        "sequential_over_batched": ts / tb,
        "iterations_mean": float(np.mean(out.iterations)),
        "converged_fraction": float(np.mean(out.status == 0)),
        "lcp_backend": tv.lcp.backend,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--reps", type=int, default=30)
    ap.add_argument("--robots", default=",".join(SETTINGS), help="comma-separated robot names")
    ap.add_argument("--quiet", action="store_true", help="no progress bar (none either when stderr is not a terminal)")
    args = ap.parse_args(argv)
    res = {}
    for name in progress_bar(args.robots.split(","), desc="contact dynamics", unit="robot", quiet=args.quiet,
                             leave=False):
        res[name] = bench_robot(name, args.reps)
        r = res[name]
        print(f"{name:10s} H={r['H']:2d} nq={r['nq']:2d} m={r['m']:2d}  offline {r['offline_ms_per_knot']:6.2f} ms/knot"
              f"  horizon batched {r['online_batched_ms']:6.3f} ms  one-at-a-time {r['online_sequential_ms']:6.3f} ms"
              f"  ratio {r['sequential_over_batched']:4.1f}  iters {r['iterations_mean']:.1f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
