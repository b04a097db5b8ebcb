"""Command line: ``cimpc list``, ``cimpc run SCENARIO``, ``cimpc info``, ``cimpc robots``,
``cimpc reference list|generate|check``."""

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


def _list(args) -> int:
    from cimpc_drake.diagrams import SCENARIOS

    width = max(len(name) for name in SCENARIOS)
    for name, fn in SCENARIOS.items():
        doc = (fn.__doc__ or "").strip().splitlines()[0]
        print(f"{name:{width}s}  {doc}")
    return 0


def _plot(res, sc, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    nq = res.x.shape[1] // 2
    knots = np.round(res.t / sc.reference.h).astype(int)
    qref = sc.reference.q_at(knots + 1)
    from cimpc_drake.robots import get_robot

    spec = get_robot(sc.reference.robot)
    names = spec.position_names if len(spec.position_names) == nq else [f"q[{i}]" for i in range(nq)]
    contacts = spec.contact_names
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for i in range(nq):
        line, = ax[0].plot(res.t, res.x[:, i], label=names[i])
        ax[0].plot(res.t, qref[:, i], "--", color=line.get_color(), lw=0.8)
    ax[0].set_ylabel("configuration (solid) / reference (dashed)")
    ax[0].legend(ncol=min(nq, 6), fontsize=7)
    if res.forces is not None:
        nc = sc.controller.model.nc
        for c in range(nc):
            ax[1].plot(res.t, res.forces[:, c], label=contacts[c] if c < len(contacts) else f"contact {c}")
        ax[1].set_ylabel("normal force (N)")
        ax[1].legend(fontsize=7)
    tu = np.arange(len(res.solve_ms)) * sc.reference.h
    ax[2].plot(tu, res.solve_ms, ".", ms=2)
    ax[2].axhline(sc.reference.h * 1e3, color="r", lw=0.8, label="period")
    ax[2].set_ylabel("solve time (ms)")
    ax[2].set_xlabel("time (s)")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _run(args) -> int:
    from cimpc_drake.diagrams import SCENARIOS, run_scenario

    if args.scenario not in SCENARIOS:
        print(f"unknown scenario {args.scenario!r}; known: {', '.join(SCENARIOS)}", file=sys.stderr)
        return 2
    meshcat = None
    if args.record:
        from pydrake.geometry import Meshcat, MeshcatParams

        meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    try:
        sc = SCENARIOS[args.scenario](plant=args.plant, meshcat=meshcat, substeps=args.substeps)
    except ValueError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    res = run_scenario(sc, args.duration, record=args.record)
    summary = res.summary(sc.reference, sc.reference.h * 1e3)
    if args.plot:
        _plot(res, sc, args.plot)
    text = json.dumps(summary, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text + "\n")
    if args.record:
        print(f"recording: {args.record}", file=sys.stderr)
    return 0 if summary["success"] else 1


def _reference(args) -> int:
    """``cimpc reference list | generate NAME [--out FILE] | check NAME [--json FILE]``."""
    from cimpc_drake.planning import motions

    if args.action == "list":
        for name in motions.motion_names():
            m = motions.get_motion(name)
            path = motions.reference_path(name)
            state = "shipped" if path.is_file() else "not generated"
            print(f"{name:18s} {m.robot:10s} T={m.T:4d} h={m.h:g}  [{state}]  {m.description}")
        return 0
    if not args.name:
        print(f"reference {args.action}: a reference NAME is required", file=sys.stderr)
        return 2
    try:
        m = motions.get_motion(args.name)
    except ValueError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    from cimpc_drake.planning.trajopt import check_motion, make_model, optimize, replay

    if args.action == "show":  # a replay of the shipped (or --file) reference on the full robot
        return _reference_show(args, m)
    if args.action == "generate":
        res = optimize(m, progress=not args.quiet)
        out = args.out or motions.reference_path(args.name)
        res.reference.save(out)
        summary = {"name": args.name, "file": str(out), "success": res.success, "status": res.status,
                   "iterations": res.iterations, "wall_time_s": round(res.wall_time_s, 2), **res.residuals}
        print(json.dumps(summary, indent=2))
        return 0 if res.success else 1
    # check
    from cimpc_drake.planning.reference import Reference

    try:
        ref = Reference.load(args.file, robot=m.robot) if args.file else motions.load_reference(args.name)
    except ValueError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    _, model = make_model(m)
    out = check_motion(m, ref, model, name=args.name)
    if not args.no_replay:  # a motion may limit the open-loop replay (e.g. to its first segment)
        out["replay"] = replay(ref, model)
    text = json.dumps(out, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text + "\n")
    return 0


def _reference_show(args, m) -> int:
    """``cimpc reference show NAME --record FILE.html``: the point-foot plan replayed on the full Go1."""
    from cimpc_drake.planning import motions
    from cimpc_drake.planning.reference import Reference
    from cimpc_drake.planning.trajopt import make_model

    if not args.record:
        print("reference show: --record FILE.html is required", file=sys.stderr)
        return 2
    if m.robot != "go1_point_foot":
        print(f"reference show: only Go1 point-foot references can be replayed on the full Go1, "
              f"{args.name!r} is for robot {m.robot!r}", file=sys.stderr)
        return 2
    try:
        ref = Reference.load(args.file, robot=m.robot) if args.file else motions.load_reference(args.name)
    except ValueError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    from cimpc_drake.diagrams.go1_replay import record_reference

    _, model = make_model(m)
    out = record_reference(ref, args.record, terrain=model.terrain, cycles=args.cycles)
    print(json.dumps(out, indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="cimpc", description="Contact-implicit MPC on Drake")
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("info", help="versions and the LCP backend in use").set_defaults(fn=_info)
    sub.add_parser("robots", help="list the robot registry").set_defaults(fn=_robots)
    sub.add_parser("list", help="list the scenarios").set_defaults(fn=_list)
    run = sub.add_parser("run", help="run a scenario in Drake's Simulator")
    run.add_argument("scenario")
    run.add_argument("--plant", choices=("lcp", "drake"), default="lcp")
    run.add_argument("--duration", type=float, default=12.0, help="simulated seconds")
    run.add_argument("--substeps", type=int, default=None,
                     help="LcpSimulator steps per controller period (default: the robot's)")
    run.add_argument("--record", metavar="FILE.html", help="save a static Meshcat recording")
    run.add_argument("--plot", metavar="FILE.png", help="plot tracking, contact forces, solve times")
    run.add_argument("--json", metavar="FILE", help="write the summary JSON here")
    run.set_defaults(fn=_run)
    ref = sub.add_parser("reference", help="reference motions: list, generate, check")
    ref.add_argument("action", choices=("list", "generate", "check", "show"))
    ref.add_argument("name", nargs="?", help="reference name (see `cimpc reference list`)")
    ref.add_argument("--out", metavar="FILE", help="generate: write here (default: the shipped file)")
    ref.add_argument("--json", metavar="FILE", help="check: also write the residuals JSON here")
    ref.add_argument("--file", metavar="FILE", help="check: a reference file instead of the shipped one")
    ref.add_argument("--no-replay", action="store_true", help="check: skip the open-loop replay")
    ref.add_argument("--quiet", action="store_true", help="generate: no progress bar")
    ref.add_argument("--record", metavar="FILE.html", help="show: write a static Meshcat replay here")
    ref.add_argument("--cycles", type=int, default=1, help="show: periods to replay (periodic references)")
    ref.set_defaults(fn=_reference)
    args = ap.parse_args(argv)
    return args.fn(args)


if __name__ == "__main__":
    raise SystemExit(main())
