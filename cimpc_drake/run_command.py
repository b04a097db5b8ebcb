"""``cimpc run SCENARIO``: build, simulate with progress, write the outputs, pick the exit code.

The order keeps a run from being lost: every argument and output path is checked
before the (possibly long) simulation; Ctrl-C ends the simulation cleanly after the
current step and the summary (``"interrupted": true``) and the recording of what was
simulated are still written; at the end each output is written on its own, so one
failing output does not lose the others (:class:`~cimpc_drake.outputs.Outputs`).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import random
import sys

import numpy as np

from .cli_args import EXIT_FAILED, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, UsageError, choice_of
from .outputs import Outputs
from .progress import SimulationProgress, StopOnSigint

__all__ = ["run", "load_controller_config", "check_plot_path", "seed_everything"]

PROG = "cimpc run"


def seed_everything(seed: int) -> None:
    """Seed Python's and NumPy's global random generators (the built-in scenarios are deterministic;
    the seed makes any randomness in a scenario or controller reproducible)."""
    random.seed(seed)
    np.random.seed(seed)


def load_controller_config(path: str, base):
    """The controller settings ``base`` (a CiMpcConfig) with the fields given in the YAML file ``path``
    replaced (pydrake's ``yaml_load_typed`` with ``defaults=base``); a UsageError on ``--config`` otherwise."""
    from pydrake.common.yaml import yaml_load_typed

    if not os.path.isfile(path):
        raise UsageError("--config", f"no such file: {path}")
    try:
        with open(path) as fh:
            text = fh.read()
    except OSError as exc:
        raise UsageError("--config", f"cannot read {path}: {exc.strerror or exc}") from None
    if not text.strip() or text.strip() in ("{}", "---"):
        return copy.deepcopy(base)  # an empty document overrides nothing
    try:
        return yaml_load_typed(data=text, defaults=copy.deepcopy(base))
    except Exception as exc:  # noqa: BLE001 - yaml, schema and type errors all mean a bad file
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UsageError("--config", f"{path}: {first}") from None


def check_plot_path(path: str) -> None:
    """--plot needs matplotlib and a file type it writes."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.figure import Figure
    except ImportError:
        raise UsageError("--plot", "needs matplotlib (pip install 'cimpc_drake[plot]')") from None
    kinds = Figure().canvas.get_supported_filetypes()
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if ext not in kinds:
        raise UsageError("--plot", f"unknown image type {ext!r} of {path}; known: {', '.join(sorted(kinds))}")


#: scenario options of ``cimpc run`` passed only to builders that take them (the Go1 scenarios)
SCENARIO_OPTIONS = ("estimator", "latency")


def _scenario_options(builder, args) -> dict:
    """The scenario options given on the command line; a UsageError naming the option when the
    scenario has no such option."""
    import inspect

    given = {k: getattr(args, k) for k in SCENARIO_OPTIONS if getattr(args, k, None) is not None}
    params = inspect.signature(builder).parameters
    for k in given:
        if k not in params:
            raise UsageError(f"--{k}", f"scenario {args.scenario!r} has no {k} option")
    return given


def _build(builder, args, config, meshcat):
    try:
        return builder(plant=args.plant, meshcat=meshcat, substeps=args.substeps, config=config,
                       **_scenario_options(builder, args))
    except ValueError as exc:
        if args.config:
            raise UsageError("--config", f"{args.config}: {exc}") from None
        raise UsageError(None, str(exc)) from None


def run(args, *, plot=None) -> int:
    """Run ``args.scenario`` (the parsed ``cimpc run`` arguments); returns the exit code.

    ``plot(result, scenario, path)`` draws ``--plot``.
    """
    from cimpc_drake.diagrams import SCENARIOS, run_scenario

    choice_of("scenario", args.scenario, SCENARIOS, "scenario")
    builder = SCENARIOS[args.scenario]
    if getattr(args, "controller", "cimpc") != "cimpc":  # a baseline in place of CI-MPC (issue 17)
        from cimpc_drake.diagrams.baselines import baseline_builder

        try:
            builder = baseline_builder(args.scenario, args.controller)
        except ValueError as exc:
            raise UsageError("--controller", str(exc)) from None
    outputs = Outputs(PROG)
    outputs.add("--json", args.json)
    outputs.add("--record", args.record)
    if args.plot:
        check_plot_path(args.plot)
    outputs.add("--plot", args.plot)
    seed_everything(args.seed)
    config = None
    if args.config:  # the scenario's own settings, overridden field by field
        base = _build(builder, argparse_copy(args, config=None), None, None).controller.config
        config = load_controller_config(args.config, base)

    meshcat = None
    if args.record or args.live:
        from pydrake.geometry import Meshcat, MeshcatParams

        # localhost only; --live on the usual ports (7000...), a recording on any free one
        meshcat = Meshcat(MeshcatParams(host="localhost", port=None if args.live else 0))
    sc = _build(builder, args, config, meshcat)
    if args.live:
        print(f"meshcat: {meshcat.web_url()}  (open in a browser; the run is paced at real time)",
              file=sys.stderr, flush=True)
    if meshcat is not None:  # live: the transforms go to the browser as they happen, and the replay after
        sc.visualizer.StartRecording(set_transforms_while_recording=bool(args.live))

    if args.duration is None:  # the scenario's own duration (Go1: 10 s stand, 20 s trot), else 12 s
        args.duration = float(sc.extra.get("duration", 12.0))
    progress = SimulationProgress(args.duration, solve_times=sc.live_solve_times,
                                  desc=f"{args.scenario} ({args.plant})", quiet=args.quiet)
    with StopOnSigint(progress), progress:
        res = run_scenario(sc, args.duration, monitor=progress, realtime_rate=1.0 if args.live else 0.0)

    summary = res.summary(sc.reference, getattr(sc.controller, "period", sc.reference.h) * 1e3)
    cfg = sc.controller.config
    if "checks" in sc.extra:  # a scenario's own figures (the Go1's success checks)
        summary["checks"] = sc.extra["checks"]
    summary.update({"duration_s": args.duration, "seed": args.seed, "config": args.config,
                    "controller": dataclasses.asdict(cfg) if dataclasses.is_dataclass(cfg) else None})
    text = json.dumps(summary, indent=2)
    outputs.print_stdout(text)
    outputs.write_text("--json", text + "\n")
    if args.plot and plot is not None:
        plot = sc.extra.get("plot", plot)  # a scenario's own plot (the Go1's)
        outputs.write("--plot", lambda path: plot(res, sc, str(path)))
    if meshcat is not None:
        sc.visualizer.StopRecording()
        sc.visualizer.PublishRecording()
        if args.record:
            outputs.write("--record", lambda path: path.write_text(meshcat.StaticHtml()))
    for option, path in outputs.written.items():
        if option != "--json":
            print(f"{option[2:]}: {path}", file=sys.stderr)
    if args.live and not res.interrupted and sys.stdin is not None and sys.stdin.isatty():
        try:
            input("the run is over (replay it in the browser); press Enter to close the viewer ")
        except (EOFError, KeyboardInterrupt):
            pass

    if outputs.failures:
        return EXIT_INTERNAL
    if res.interrupted:
        print(f"{PROG}: interrupted at {res.sim_time_s:.3f} s of {args.duration:g} s; "
              "the outputs cover the simulated part", file=sys.stderr)
        return EXIT_INTERRUPTED
    if not res.success:
        print(f"{PROG}: {args.scenario} failed its success criterion: {res.failure_reason}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def argparse_copy(args, **changes):
    """A copy of the parsed arguments with ``changes``."""
    out = copy.copy(args)
    for key, value in changes.items():
        setattr(out, key, value)
    return out
