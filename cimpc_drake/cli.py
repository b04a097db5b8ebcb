"""Command line: ``cimpc list``, ``cimpc run SCENARIO``, ``cimpc info``, ``cimpc robots``,
``cimpc reference list|generate|check``."""

from __future__ import annotations

import argparse
import json
import sys
import traceback

from cimpc_drake.cli_args import (EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_USAGE, CliParser, UsageError, choice_of,
                                  positive_float, positive_int, print_error, seed_int)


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

    width = max(len(name) for name in robot_names())
    for name in robot_names():
        s = get_robot(name)
        kind = "planar" if s.planar else "3-D"
        print(f"{name:{width}s} {kind:6s} nq={s.nq:2d} nu={s.nu:2d} contacts={s.nc}  {s.description}")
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
    from cimpc_drake.run_command import run

    return run(args, plot=_plot)


def _reference(args) -> int:
    """``cimpc reference list | generate NAME [--out FILE] | check NAME [--json FILE]``."""
    from cimpc_drake.tasks import registry as motions

    if args.action == "list":
        for name in motions.motion_names():
            m = motions.get_motion(name)
            path = motions.reference_path(name)
            state = "shipped" if path.is_file() else "not generated"
            print(f"{name:18s} {m.robot:14s} T={m.T:4d} h={m.h:g}  [{state}]  {m.description}")
        return 0
    if not args.name:
        raise UsageError("name", f"reference {args.action} needs a reference NAME (see `cimpc reference list`)")
    choice_of("name", args.name, motions.motion_names(), "reference")
    m = motions.get_motion(args.name)
    from cimpc_drake.outputs import Outputs
    from cimpc_drake.planning.trajopt import check_motion, make_model, optimize, replay
    from cimpc_drake.progress import progress_enabled

    outputs = Outputs(f"cimpc reference {args.action}")
    if args.action == "show":  # a replay of the shipped (or --file) reference on the full robot
        return _reference_show(args, m)
    if args.action == "generate":
        out = str(args.out or motions.reference_path(args.name))
        if not out.endswith(".npz"):
            raise UsageError("--out", f"a reference file ends in .npz, got {out}")
        outputs.add("--out", out)
        res = optimize(m, progress=progress_enabled(args.quiet))
        outputs.write("--out", lambda path: res.reference.save(path))
        summary = {"name": args.name, "file": str(out), "success": res.success, "status": res.status,
                   "iterations": res.iterations, "wall_time_s": round(res.wall_time_s, 2), **res.residuals}
        print(json.dumps(summary, indent=2))
        if outputs.failures:
            return EXIT_INTERNAL
        return 0 if res.success else 1
    # check
    from cimpc_drake.planning.reference import Reference

    outputs.add("--json", args.json)
    try:
        ref = Reference.load(args.file, robot=m.robot) if args.file else motions.load_reference(args.name)
    except (ValueError, OSError) as exc:
        raise UsageError("--file" if args.file else "name", str(exc)) from None
    _, model = make_model(m)
    out = check_motion(m, ref, model, name=args.name)
    if not args.no_replay:  # a motion may limit the open-loop replay (e.g. to its first segment)
        out["replay"] = replay(ref, model)
    text = json.dumps(out, indent=2)
    print(text)
    outputs.write_text("--json", text + "\n")
    return EXIT_INTERNAL if outputs.failures else 0


def _reference_show(args, m) -> int:
    """``cimpc reference show NAME --record FILE.html``: the point-foot plan replayed on the full Go1."""
    from cimpc_drake.planning.reference import Reference
    from cimpc_drake.planning.trajopt import make_model
    from cimpc_drake.tasks import registry as motions

    if not args.record:
        raise UsageError("--record", "reference show needs --record FILE.html")
    if m.robot != "go1_point_foot":
        raise UsageError("name", f"only Go1 point-foot references can be replayed on the full Go1, "
                                 f"{args.name!r} is for robot {m.robot!r}")
    try:
        ref = Reference.load(args.file, robot=m.robot) if args.file else motions.load_reference(args.name)
    except ValueError as exc:
        raise UsageError("--file" if args.file else "name", str(exc)) from None
    from cimpc_drake.diagrams.go1_replay import record_reference

    _, model = make_model(m)
    out = record_reference(ref, args.record, terrain=model.terrain, cycles=args.cycles)
    print(json.dumps(out, indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    """The ``cimpc`` command; returns its exit code (0 ok, 1 failed its criterion, 2 usage, 3 internal, 130 Ctrl-C)."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show the traceback of an internal error")
    ap = CliParser(prog="cimpc", description="Contact-implicit MPC on Drake", parents=[common])
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("info", help="versions and the LCP backend in use", parents=[common]).set_defaults(fn=_info)
    sub.add_parser("robots", help="list the robot registry", parents=[common]).set_defaults(fn=_robots)
    sub.add_parser("list", help="list the scenarios", parents=[common]).set_defaults(fn=_list)
    run = sub.add_parser("run", help="run a scenario in Drake's Simulator", parents=[common])
    run.add_argument("scenario")
    run.add_argument("--plant", choices=("drake", "lcp"), default="drake",
                     help="drake: Drake's MultibodyPlant (default); lcp: the LcpSimulator on the planner's model")
    run.add_argument("--duration", type=positive_float, default=None,
                     help="simulated seconds (default: the scenario's, 12 s for most)")
    run.add_argument("--substeps", type=positive_int, default=None,
                     help="LcpSimulator steps per controller period (default: the robot's)")
    run.add_argument("--record", metavar="FILE.html", help="save a static Meshcat recording")
    run.add_argument("--plot", metavar="FILE.png", help="plot tracking, contact forces, solve times")
    run.add_argument("--json", metavar="FILE", help="write the summary JSON here")
    run.add_argument("--config", metavar="FILE.yaml",
                     help="controller settings (CiMpcConfig fields) replacing the scenario's own")
    run.add_argument("--seed", type=seed_int, default=0, help="seed of Python's and NumPy's random generators")
    run.add_argument("--live", action="store_true",
                     help="watch in a browser: Meshcat on localhost (URL printed), paced at real time")
    run.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    from cimpc_drake.baselines.registry import CONTROLLERS, controller_help

    run.add_argument("--controller", default="cimpc", choices=tuple(CONTROLLERS),
                     help="cimpc (default) or a baseline where the scenario offers it: " + controller_help())
    run.add_argument("--estimator", default=None, metavar="on|off",
                     help="Go1 scenarios: sensors and Kalman filter (on, the default) or the true state (off)")
    run.add_argument("--latency", default=None, metavar="off|measured|SECONDS",
                     help="Go1 scenarios: delay the plan by the measured solve time or a fixed delay")
    run.set_defaults(fn=_run)
    ref = sub.add_parser("reference", help="reference motions: list, generate, check, show", parents=[common])
    ref.add_argument("action", choices=("list", "generate", "check", "show"))
    ref.add_argument("name", nargs="?", help="reference name (see `cimpc reference list`)")
    ref.add_argument("--out", metavar="FILE.npz", help="generate: write here (default: the shipped file)")
    ref.add_argument("--json", metavar="FILE", help="check: also write the residuals JSON here")
    ref.add_argument("--file", metavar="FILE", help="check: a reference file instead of the shipped one")
    ref.add_argument("--no-replay", action="store_true", help="check: skip the open-loop replay")
    ref.add_argument("--quiet", "-q", action="store_true", help="generate: no progress bar")
    ref.add_argument("--record", metavar="FILE.html", help="show: write a static Meshcat replay here")
    ref.add_argument("--cycles", type=positive_int, default=1, help="show: periods to replay (periodic references)")
    ref.set_defaults(fn=_reference)
    from cimpc_drake.experiment_command import add_subparser as _add_experiment  # issue 16: cimpc experiment

    _add_experiment(sub)
    args = ap.parse_args(argv)
    prog = f"cimpc {args.command}"
    try:
        return args.fn(args)
    except UsageError as exc:
        print_error(prog, str(exc))
        return EXIT_USAGE
    except KeyboardInterrupt:
        print_error(prog, "interrupted")
        return EXIT_INTERRUPTED
    except Exception as exc:  # noqa: BLE001 - one line (or the traceback with --debug), exit code 3
        if getattr(args, "debug", False):  # `cimpc --debug run ...` or `cimpc run ... --debug`
            traceback.print_exc()
        else:
            print_error(prog, f"internal error: {type(exc).__name__}: {exc} (--debug shows the traceback)")
        return EXIT_INTERNAL


if __name__ == "__main__":
    raise SystemExit(main())
