#!/usr/bin/env python
"""Side-by-side timing of this checkout's LCP solver against another checkout's, in ONE process.

The other checkout's ``cimpc_drake/lcp`` package (pure Python plus its own compiled kernel,
built in place there) is loaded under the name ``base_lcp``; both solvers get the same
instances of ``benchmarks/lcp_solver.py``'s cases (robot sizes, B in {1, 10, 40}, 10 %
degenerate pairs) and are timed interleaved, call by call (thread CPU time, median over
round-robin repeats), so that the load of a shared machine hits both alike.  Reports the
per-LCP times, the ratios new/base and the dense/structured ratio of each.

    python benchmarks/lcp_solver_compare.py --base /tmp/base_checkout --json cmp.json
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import cimpc_drake.lcp as new  # noqa: E402
from cimpc_drake.lcp.testing import random_lcp_batch  # noqa: E402

SIZES = [(2, 8), (4, 4), (7, 6), (9, 16), (11, 16), (18, 24)]
BATCHES = [1, 10, 40]
COLUMNS = ("dense_batched", "structured_batched", "structured_batched_grad", "structured")


def load_base(root: Path):
    pkg = root / "cimpc_drake" / "lcp"
    if not (pkg / "__init__.py").is_file():
        raise SystemExit(f"--base: {pkg} is not an LCP package")
    spec = importlib.util.spec_from_file_location("base_lcp", pkg / "__init__.py",
                                                  submodule_search_locations=[str(pkg)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["base_lcp"] = mod
    spec.loader.exec_module(mod)
    return mod


def compare(base, reps: int, seed: int) -> list[dict]:
    clock = time.thread_time
    rng = np.random.default_rng(seed)
    rows = []
    for (n, m) in SIZES:
        for B in BATCHES:
            P = random_lcp_batch(rng, n, m, B, degenerate_probability=0.1)
            fns = {}
            for tag, mod in (("base", base), ("new", new)):
                bs = mod.FactoredLcp(P.E, P.F, P.G, P.H, batched=True)
                bd = mod.FactoredLcp(P.E, P.F, P.G, P.H, batched=True, linear_solver="dense")
                ss = [mod.FactoredLcp(P.E[i], P.F[i], P.G[i], P.H[i]) for i in range(B)]
                for mode in ("relaxed", "converge"):
                    o = mod.LcpSolverOptions(mode=mode, kappa=1e-4)
                    fns[(tag, mode, "dense_batched")] = lambda bd=bd, o=o: bd.solve(P.f, P.h, options=o)
                    fns[(tag, mode, "structured_batched")] = lambda bs=bs, o=o: bs.solve(P.f, P.h, options=o)
                    fns[(tag, mode, "structured_batched_grad")] = (
                        lambda bs=bs, o=o: bs.solve(P.f, P.h, options=o).derivatives())
                    fns[(tag, mode, "structured")] = (
                        lambda ss=ss, o=o: [s.solve(P.f[i], P.h[i], options=o) for i, s in enumerate(ss)])
            samples = {k: [] for k in fns}
            for f in fns.values():
                f()  # warm-up
            for _ in range(reps):
                for k, f in fns.items():
                    t0 = clock()
                    f()
                    samples[k].append(clock() - t0)
            med = {k: float(np.median(v)) / B * 1e6 for k, v in samples.items()}
            for mode in ("relaxed", "converge"):
                row = {"size": f"{n}x{m}", "B": B, "mode": mode}
                for c in COLUMNS:
                    row[c] = {"base_us": med[("base", mode, c)], "new_us": med[("new", mode, c)],
                              "ratio": med[("new", mode, c)] / med[("base", mode, c)]}
                rows.append(row)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", required=True, type=Path, help="the other checkout (its kernel built in place)")
    ap.add_argument("--reps", type=int, default=25)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args(argv)
    base = load_base(args.base.resolve())
    if not (base.kernel.available() and new.kernel.available()):
        raise SystemExit(f"compiled kernels needed: base {base.kernel.load_error()}, new {new.kernel.load_error()}")
    rows = compare(base, args.reps, args.seed)
    print(f"{'size':>6} {'mode':>8} {'B':>3} | " + " | ".join(f"{c:>25}" for c in COLUMNS) + " | dense/structured")
    for r in rows:
        cells = [f"{r[c]['base_us']:7.1f} ->{r[c]['new_us']:7.1f} ({r[c]['ratio']:4.2f})" for c in COLUMNS]
        rb = r["dense_batched"]["base_us"] / r["structured_batched"]["base_us"]
        rn = r["dense_batched"]["new_us"] / r["structured_batched"]["new_us"]
        print(f"{r['size']:>6} {r['mode']:>8} {r['B']:>3} | " + " | ".join(f"{x:>25}" for x in cells)
              + f" | {rb:4.2f} -> {rn:4.2f}")
    gm = {c: float(np.exp(np.mean([np.log(r[c]["ratio"]) for r in rows]))) for c in COLUMNS}
    print("geometric mean new/base:", {c: round(v, 3) for c, v in gm.items()})
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"base": str(args.base), "reps": args.reps, "clock": "thread CPU time",
                       "units": "microseconds per LCP (median)", "rows": rows, "geometric_mean_ratio": gm}, fh,
                      indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
