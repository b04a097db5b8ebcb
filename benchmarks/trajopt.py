#!/usr/bin/env python
"""Wall time of each reference generation (contact-implicit trajectory optimisation).

For every registered motion (or those named with ``--only``): generate it from
its hand-written guess with the registry's settings, check the residuals, replay
it open loop in ``nonlinear_step``, and compare q with the shipped file.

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
from cimpc_drake.planning.trajopt import make_model, optimize, replay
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
        t0 = time.perf_counter()
        res = optimize(m, progress=args.progress or progress_enabled(args.quiet))
        wall = time.perf_counter() - t0
        _, model = make_model(m)
        entry = {"wall_time_s": round(wall, 2), "success": res.success, "status": res.status,
                 "iterations": res.iterations, **res.residuals, "replay": replay(res.reference, model)}
        path = motions.reference_path(name)
        if path.is_file():
            shipped = motions.load_reference(name)
            entry["max_abs_dq_vs_shipped"] = float(np.abs(shipped.q - res.reference.q).max())
        if args.save:
            res.reference.save(path)
        out["motions"][name] = entry
        print(json.dumps({name: entry}), flush=True)
    with open(args.json, "w") as fh:
        json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
