#!/usr/bin/env python
"""Wall time of each reference generation (contact-implicit trajectory optimisation).

For every registered motion (or those named with ``--only``): generate it from
its hand-written guess with the registry's settings, check the residuals (and the
motion's task checks), replay it open loop in ``nonlinear_step``, and compare q
with the shipped file.  Times: wall, process CPU and main-thread CPU (the
solvers run in the calling thread; on a shared machine the CPU times are the
comparable figures).

    python benchmarks/trajopt.py --json trajopt.json [--only hopper_in_place ...] [--save]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from cimpc_drake.tasks import registry as motions
from cimpc_drake.planning.trajopt import check_motion, make_model, optimize, replay
from cimpc_drake.progress import progress_bar, progress_enabled


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", metavar="PATH", required=True)
    ap.add_argument("--only", nargs="*", default=None, help="motion names (default: all)")
    ap.add_argument("--save", action="store_true", help="overwrite the shipped files with the results")
    ap.add_argument("--progress", action="store_true", help="(the default on a terminal)")
    ap.add_argument("--quiet", action="store_true", help="no progress bars (none either when stderr is not a terminal)")
    args = ap.parse_args(argv)
    names = args.only or list(motions.motion_names())
    out = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform()}, "motions": {}}
    for name in progress_bar(names, desc="trajopt", unit="motion", quiet=args.quiet):
        m = motions.get_motion(name)
        t0, c0, th0 = time.perf_counter(), time.process_time(), time.thread_time()
        res = optimize(m, progress=args.progress or progress_enabled(args.quiet))
        wall, cpu, thread = time.perf_counter() - t0, time.process_time() - c0, time.thread_time() - th0
        _, model = make_model(m)
        checks = {k: v for k, v in check_motion(m, res.reference, model, name=name).items() if k not in res.residuals}
        entry = {"wall_time_s": round(wall, 2), "cpu_time_s": round(cpu, 2), "thread_cpu_time_s": round(thread, 2),
                 "success": res.success, "status": res.status, "iterations": res.iterations, **res.residuals,
                 **checks, "replay": replay(res.reference, model)}
        path = motions.reference_path(name)
        if path.is_file():
            shipped = motions.load_reference(name)
            if shipped.q.shape == res.reference.q.shape:
                entry["max_abs_dq_vs_shipped"] = float(np.abs(shipped.q - res.reference.q).max())
            else:
                entry["max_abs_dq_vs_shipped"] = None  # the motion changed length since the file was made
                entry["shipped_shape"] = list(shipped.q.shape)
        if args.save:
            res.reference.save(path)
        out["motions"][name] = entry
        print(json.dumps({name: entry}), flush=True)
    with open(args.json, "w") as fh:
        json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
