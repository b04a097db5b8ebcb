"""Command line: ``cimpc info`` and ``cimpc robots`` (scenarios come with the controller)."""

from __future__ import annotations

import argparse
import json
import sys


def _info(args) -> int:
    import numpy as np

    from cimpc_drake import __version__
    from cimpc_drake.lcp import kernel

    out = {
        "cimpc_drake": __version__,
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "lcp_backend": "compiled" if kernel.available() else "numpy",
        "lcp_kernel_note": kernel.load_error(),
    }
    from importlib.metadata import PackageNotFoundError, version

    try:
        out["drake"] = version("drake")
    except PackageNotFoundError:  # pragma: no cover - e.g. a source build of Drake
        out["drake"] = None
    print(json.dumps(out, indent=2))
    return 0


def _robots(args) -> int:
    from cimpc_drake.robots import get_robot, robot_names

    for name in robot_names():
        s = get_robot(name)
        kind = "planar" if s.planar else "3-D"
        print(f"{name:10s} {kind:6s} nq={s.nq:2d} nu={s.nu:2d} contacts={s.nc}  {s.description}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="cimpc", description="Contact-implicit MPC on Drake")
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("info", help="versions and the LCP backend in use").set_defaults(fn=_info)
    sub.add_parser("robots", help="list the robot registry").set_defaults(fn=_robots)
    args = ap.parse_args(argv)
    return args.fn(args)


if __name__ == "__main__":
    raise SystemExit(main())
