"""One experiment job: built and simulated inside a Dask worker, returned as a JSON-able record.

A :class:`Job` names a scenario of :data:`cimpc_drake.diagrams.SCENARIOS`, the
plant (``"lcp"`` or ``"drake"``), a perturbation (a JSON dict whose ``kind``
selects the scenario hooks, see :func:`scenario_hooks`), a seed and a duration.
:func:`run_job` never raises: an exception or the per-job timeout becomes a
record with ``status = "failed"`` and the error.
"""

from __future__ import annotations

import ctypes
import math
import os
import socket
import threading
import time
import traceback
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field

import numpy as np

__all__ = ["Job", "JobTimeout", "run_job", "scenario_hooks", "is_go1_push", "evaluate", "end_progress", "SCENARIO_ROBOT", "PLANTS"]

PLANTS = ("lcp", "drake")
#: the robot of each scenario the experiments use
SCENARIO_ROBOT = {"hopper-in-place": "hopper", "hopper-forward": "hopper", "quadruped-forward": "quadruped",
                  "biped-walk": "biped", "pushbot-push": "pushbot"}
#: normal impulse threshold (N s per period) of the contact-height heuristic (eq. 38) in the
#: terrain and incline jobs (the hopper parkour scenario's setting)
IMPACT_THRESHOLD = 0.05
#: trajectory samples kept per simulated second in a record (for the figures)
TRAJECTORY_HZ = 50.0
CONTACT_FORCE_MIN = 1.0  # N: a contact carrying more is "in contact" (touchdown counting)
MIN_AIR_S = 0.05  # s: a foot must be off the ground this long before its next touchdown counts
#: Monte Carlo recovery: forward progress over the last gait period within
#: max(MC_PROGRESS_REL x |the reference's|, MC_PROGRESS_ABS) of the reference's progress
MC_PROGRESS_REL, MC_PROGRESS_ABS = 0.2, 0.02


class JobTimeout(Exception):
    """The job ran longer than its time limit."""


@dataclass(frozen=True)
class Job:
    """One simulation of an experiment; ``key`` is unique within the experiment."""

    key: str
    experiment: str
    scenario: str
    plant: str
    seed: int
    duration: float
    perturbation: dict = field(default_factory=dict)
    group: str = ""  # the row of the experiment's table this job belongs to
    controller: str = "cimpc"  # or a baseline (cimpc_drake.diagrams.baselines.BASELINES, issue 17)

    def __post_init__(self):
        if self.plant not in PLANTS:
            raise ValueError(f"plant must be one of {PLANTS}, got {self.plant!r}")
        if not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be positive, got {self.duration!r}")

    def to_dict(self) -> dict:
        """The job's fields as a dict (``dataclasses.asdict``)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Job":
        """A job from the dict of :meth:`to_dict`."""
        return cls(**d)


@contextmanager
def _deadline(seconds: float | None):
    """Raise :class:`JobTimeout` in this thread after ``seconds`` of wall time.

    The exception is delivered asynchronously (``PyThreadState_SetAsyncExc``) at the
    next Python bytecode; the CI-MPC controller is a Python system, so a running
    Drake Simulator sees it within one controller period and AdvanceTo unwinds."""
    if not seconds:
        yield
        return
    tid = threading.get_ident()
    finished = threading.Event()

    def fire():
        if not finished.wait(seconds):
            ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(tid), ctypes.py_object(JobTimeout))

    watchdog = threading.Thread(target=fire, daemon=True)
    watchdog.start()
    try:
        yield
    finally:
        finished.set()
        watchdog.join()


# ----------------------------------------------------------------------------- hooks
def _heuristic_config(robot: str):
    """The robot's CI-MPC settings with the contact-height heuristic (eq. 38) on."""
    from .compat import controller_config

    cfg = controller_config(robot)
    if cfg.impact_threshold is None:
        cfg = controller_config(robot, impact_threshold=IMPACT_THRESHOLD)
    return cfg


def make_terrain(p: dict):
    """The simulated terrain of a ``terrain`` / ``incline`` perturbation (the planner keeps flat ground).

    ``sinusoid``: z = a sin(2 pi (x - x0) / wavelength) (everywhere; the start is lifted so no foot
    is below it);
    ``steps``: piecewise-flat, blocks of height a and length ``length`` every ``2 length``
    from x0; ``incline``: a ramp of ``degrees`` from x0; ``flat``."""
    from cimpc_drake.contact import terrain as T

    kind = p.get("terrain", "incline" if p.get("kind") == "incline" else "flat")
    x0 = float(p.get("x0", 0.3))  # scenario_hooks: 0.2 m ahead of the foremost foot
    xr = (-6.0, 12.0)
    if kind == "flat":
        return T.flat(0.0, x_range=xr)
    if kind == "sinusoid":
        a, w = float(p["amplitude"]), float(p.get("wavelength", 1.0))
        # zero at x0, rising after it
        return T.sinusoid(a, w, phase=-2 * math.pi * x0 / w, x_range=xr)
    if kind == "steps":
        a, length = float(p["amplitude"]), float(p.get("length", 0.4))
        n = int(p.get("count", 8))
        edges, jumps = [], []
        for k in range(n):
            edges += [x0 + 2 * k * length, x0 + (2 * k + 1) * length]
            jumps += [a, -a]
        return T.Terrain({"ground": T.StepGround(tuple(edges), tuple(jumps))}, x_range=xr)
    if kind == "incline":
        slope = math.tan(math.radians(float(p["degrees"])))
        if slope == 0.0:
            return T.flat(0.0, x_range=xr)
        return T.piecewise_linear((x0,), (0.0, slope), smoothing=0.1, x_range=xr)
    raise ValueError(f"perturbation terrain must be flat, sinusoid, steps or incline, got {kind!r}")


def payload_spec(robot: str, mass_kg: float, body: str = "torso"):
    """The robot description with ``mass_kg`` added to ``body`` at its centre of mass (the
    inertia about the centre unchanged: a point payload there). Written to a private
    model file; the planner keeps the nominal description."""
    import dataclasses
    import tempfile
    import xml.etree.ElementTree as ET

    from cimpc_drake.resources import model_path
    from cimpc_drake.robots import get_robot

    if not (math.isfinite(mass_kg) and mass_kg >= 0):
        raise ValueError(f"payload mass_kg must be >= 0, got {mass_kg!r}")
    spec = get_robot(robot)
    source = model_path(spec.model_file)
    for _, (prefix, uri) in ET.iterparse(source, events=("start-ns",)):  # keep e.g. drake: elements as they are
        ET.register_namespace(prefix, uri)
    tree = ET.parse(source)
    link = [e for e in tree.iter("link") if e.get("name") == body]
    if len(link) != 1:
        raise ValueError(f"payload body {body!r} is not a link of {spec.model_file}")
    mass = link[0].find("inertial/mass")
    mass.text = repr(float(mass.text) + mass_kg)
    folder = tempfile.mkdtemp(prefix="cimpc_payload_")
    path = os.path.join(folder, f"{robot}_payload.sdf")
    tree.write(path)
    # model_path(name) joins name to the models folder; an absolute name stays absolute
    return dataclasses.replace(spec, model_file=path)


#: the shipped reference of each scenario the experiments use
SCENARIO_REFERENCE = {"hopper-in-place": "hopper_in_place", "hopper-forward": "hopper_forward",
                      "quadruped-forward": "quadruped_gait", "biped-walk": "biped_walk"}


def _robot_spec(robot: str):
    from cimpc_drake.robots import get_robot

    return get_robot(robot)


def _reference_start(scenario: str):
    """(q0, v0, x of the contact points) of the scenario's reference start (knot 1, as build_gait)."""
    from cimpc_drake.contact.model import PlantContactModel
    from .compat import load_reference

    ref = load_reference(SCENARIO_REFERENCE[scenario])
    model = PlantContactModel.from_spec(_robot_spec(SCENARIO_ROBOT[scenario]))
    q0 = np.array(ref.q[1], dtype=float)
    return q0, (q0 - ref.q[0]) / ref.h, model.contact_positions(q0)[:, 0]


def is_go1_push(job: Job) -> bool:
    """A push of the Go1 (built by :func:`cimpc_drake.diagrams.go1_push.build_go1_push`)."""
    from cimpc_drake.diagrams.go1_push import GO1_PUSH_MOTIONS

    return job.scenario in GO1_PUSH_MOTIONS and job.perturbation.get("kind") == "push"


def go1_fall_time(res) -> float | None:
    """First time the Go1's point-foot state ``res.x`` crosses issue 13's fall limits (body
    height at most half the nominal, |pitch| or |roll| >= 0.5 rad; None: never)."""
    from cimpc_drake.robots import get_robot

    q = res.x[:, :18]
    bad = (q[:, 2] <= get_robot("go1_point_foot").defaults.fall.height_min) | (np.abs(q[:, 4]) >= 0.5) | \
        (np.abs(q[:, 5]) >= 0.5) | ~np.all(np.isfinite(q), axis=1)
    return float(res.t[np.argmax(bad)]) if bad.any() else None


def scenario_hooks(job: Job) -> dict:
    """Keyword arguments of the scenario builder for the job's perturbation."""
    p = job.perturbation
    kind = p.get("kind", "none")
    robot = SCENARIO_ROBOT.get(job.scenario)
    if kind == "none":
        return {}
    if kind == "initial":
        hooks = {"q0": np.asarray(p["q0"], dtype=float), "v0": np.asarray(p["v0"], dtype=float)}
        if p.get("start_knot"):  # the reference tracked from the knot nearest the start (issue 20)
            hooks["start_knot"] = int(p["start_knot"])
        if p.get("config"):  # CiMpcConfig fields replacing the robot's defaults
            from .compat import controller_config

            hooks["config"] = controller_config(robot, **p["config"])
        return hooks
    if kind in ("terrain", "incline"):
        q0, v0, x_feet = _reference_start(job.scenario)
        p = dict(p)
        p.setdefault("x0", round(float(x_feet.max()) + 0.2, 3))  # terrain features start ahead of the feet
        terr = make_terrain(p)
        ground = terr.surface(_robot_spec(robot).contacts[0].surface)
        lift = max(0.0, float(np.max(ground.height(x_feet))))  # no foot starts below the ground
        if lift > 0:
            q0 = q0.copy()
            q0[_robot_spec(robot).position_names.index("base_z")] += lift
        return {"plant_terrain": lambda: terr, "config": _heuristic_config(robot), "q0": q0, "v0": v0,
                "_record": {"terrain_x0": p["x0"], "start_lift_m": lift}}
    if kind == "payload":
        return {"plant_spec": payload_spec(robot, float(p["mass_kg"]), p.get("body", "torso"))}
    if kind == "push":
        if is_go1_push(job):  # diagrams.go1_push.build_go1_push's arguments
            return {"direction": p.get("direction", "lateral"), "impulse": float(p["impulse"]),
                    "push_time": float(p["time"]), "settle": job.duration - float(p["time"])}
        if job.scenario == "pushbot-push":
            return {"push_times": (float(p["time"]),), "push_impulses": (float(p["impulse"]),)}
        from cimpc_drake.robots import get_robot

        names = get_robot(robot).position_names
        imp = np.zeros((1, len(names)))
        imp[0, names.index(p.get("coordinate", "base_x"))] = float(p["impulse"])
        return {"pushes": ((float(p["time"]),), imp)}
    raise ValueError(f"perturbation kind must be none, initial, terrain, incline, payload or push, got {kind!r}")


# ----------------------------------------------------------------------------- stop at the fall
#: perturbation kinds whose runs end at the fall (the verdict is then fixed; simulating a fallen
#: robot on, often the slowest part of a run, changes nothing but the progress after the fall)
STOP_AT_FALL_KINDS = ("terrain", "incline", "push")
FALL_CHECK_PERIOD = 0.05  # s of simulated time between the monitor's fall checks


class FallMonitor:
    """A Simulator monitor ending the run (``ReachedTermination``) once the robot has fallen:
    every :data:`FALL_CHECK_PERIOD` s it reads the logged state port and applies
    :func:`fall_time` (the Go1: :func:`go1_fall_time`). ``fell_at`` keeps the time."""

    def __init__(self, sc, job: Job, terrain=None):
        self.sc, self.job, self.terrain = sc, job, terrain
        self.go1 = is_go1_push(job)
        self.robot = SCENARIO_ROBOT.get(job.scenario, getattr(sc.reference, "robot", None))
        self.next_check = FALL_CHECK_PERIOD
        self.fell_at = None
        self.reason = ""

    def __call__(self, context):
        from types import SimpleNamespace

        from pydrake.systems.framework import EventStatus

        t = float(context.get_time())
        if t < self.next_check:
            return EventStatus.DidNothing()
        self.next_check = t + FALL_CHECK_PERIOD
        log = self.sc.state_log
        x = np.asarray(log.get_input_port().Eval(log.GetMyContextFromRoot(context)), dtype=float)
        row = SimpleNamespace(t=np.array([t]), x=x[None, :], plant_terrain=self.terrain)
        if self.go1:
            fell, why = go1_fall_time(row), "fell (body height, |pitch| or |roll| >= 0.5 rad)"
        else:
            fell, why = fall_time(row, self.robot)
        if fell is None:
            return EventStatus.DidNothing()
        self.fell_at, self.reason = fell, why
        return EventStatus.ReachedTermination(None, f"{why}; the run was ended at the fall")


# ----------------------------------------------------------------------------- outcomes
def fall_time(res, robot: str, reference=None) -> tuple[float | None, str]:
    """First time the robot's FALL limits are crossed (None: never), and why.

    The attitude is judged against the nominal pose, or with ``reference`` against the
    reference's at the same time (as the scenarios' ``diagrams.gait.fall_check`` does; the
    Monte Carlo, issue 20). The height always against the absolute floor ``height_min``."""
    from cimpc_drake.robots import get_robot

    spec = get_robot(robot)
    q = res.x[:, : spec.nq]
    if robot == "pushbot":
        bad = np.abs(q[:, 0]) > 1.2
        return (float(res.t[np.argmax(bad)]), "pole fell (|theta| > 1.2 rad)") if bad.any() else (None, "")
    from .compat import fall_limits

    fall = fall_limits(robot)
    if fall is None:
        return None, ""
    names = spec.position_names
    att = [names.index(a) for a in fall["attitude"]]
    if att:
        if reference is not None:
            target = reference.q_at(np.round(np.asarray(res.t, dtype=float) / reference.h).astype(np.int64) + 1)[:, att]
        else:
            target = np.asarray(spec.q_nominal, dtype=float)[att]
        dev = np.abs(q[:, att] - target).max(axis=1)
        bad_att = dev >= fall["attitude_max"]
    else:
        bad_att = np.zeros(len(q), dtype=bool)
    bad_z = q[:, names.index(fall["height"])] <= fall["height_min"] + _ground_under(res, spec, q)
    bad = bad_att | bad_z
    if not bad.any():
        return None, ""
    k = int(np.argmax(bad))
    return float(res.t[k]), ("fell: attitude" if bad_att[k] else "fell: base height")


def _ground_under(res, spec, q) -> np.ndarray:
    """Height of the simulated ground under the base (0 on flat ground)."""
    terrain = getattr(res, "plant_terrain", None)
    if terrain is None:
        return 0.0
    x = q[:, spec.position_names.index("base_x")]
    surf = terrain.surface(spec.contacts[0].surface)
    return surf.height(x) if hasattr(surf, "height") else 0.0


def touchdowns(res, spec, until: float | None = None, min_air: float = MIN_AIR_S) -> int:
    """Touchdowns of the robot's feet (contacts grouped by frame) up to ``until`` s: a foot
    carrying > CONTACT_FORCE_MIN after at least ``min_air`` s without (contact chatter is one)."""
    if res.forces is None:
        return 0
    nc = len(spec.contacts)
    f = res.forces[:, :nc]
    t = res.t[: len(f)]
    if until is not None:
        f, t = f[t < until], t[t < until]
    frames = sorted({c.frame for c in spec.contacts})
    count = 0
    for fr in frames:
        idx = [i for i, c in enumerate(spec.contacts) if c.frame == fr]
        on = (f[:, idx] > CONTACT_FORCE_MIN).any(axis=1)
        last_on = -np.inf
        was_on = False
        for k in range(len(on)):  # post-processing of a logged run, not the online path
            if on[k] and not was_on and t[k] - last_on >= min_air:
                count += 1
            if on[k]:
                last_on = t[k]
            was_on = bool(on[k])
    return count


def end_tracking(res, reference, window: float) -> dict:
    """q rms over the last ``window`` s against the reference (all coordinates, and without base_x)."""
    nq = res.x.shape[1] // 2
    sel = res.t >= res.t[-1] - window
    knots = np.round(res.t[sel] / reference.h).astype(int)
    err = res.x[sel, :nq] - reference.q_at(knots + 1)
    return {"window_s": window, "q_rms": float(np.sqrt(np.mean(err ** 2))),
            "q_rms_without_x": float(np.sqrt(np.mean(err[:, 1:] ** 2))),
            "x_error_m": float(np.mean(err[:, 0]))}


def end_progress(t, q, q_ref, window: float, forward: int = 0) -> dict:
    """Forward progress (coordinate ``forward``) over the last ``window`` s of a run (times ``t``,
    configurations ``q``) against the reference's (``q_ref`` at the same times), and whether it
    is within max(:data:`MC_PROGRESS_REL` x |reference's|, :data:`MC_PROGRESS_ABS` m) of it."""
    t, q, q_ref = np.asarray(t, float), np.asarray(q, float), np.asarray(q_ref, float)
    sel = np.flatnonzero(t >= t[-1] - window)
    prog = float(q[sel[-1], forward] - q[sel[0], forward])
    ref = float(q_ref[sel[-1], forward] - q_ref[sel[0], forward])
    tol = max(MC_PROGRESS_REL * abs(ref), MC_PROGRESS_ABS)
    return {"window_s": window, "progress_m": prog, "reference_progress_m": ref, "tolerance_m": tol,
            "ok": bool(np.isfinite(prog) and abs(prog - ref) <= tol)}


def evaluate(job: Job, res, sc) -> dict:
    """The experiment's verdict on one run (``ok``, ``reason`` and the measured quantities)."""
    from cimpc_drake.robots import get_robot

    p = job.perturbation
    kind = p.get("kind", "none")
    if is_go1_push(job):  # issue 13's criteria (diagrams.go1.go1_checks), judged by the scenario
        figs = sc.extra.get("checks", {})
        if getattr(res, "interrupted", False):  # FallMonitor ended the run at the fall
            return {"ok": False, "reason": res.failure_reason.split(": ", 1)[-1], "fell_at_s": go1_fall_time(res),
                    "touchdowns": None, "checks": {}, "resumed": None, "stopped_at_fall": True}
        return {"ok": bool(res.success), "reason": res.failure_reason, "fell_at_s": go1_fall_time(res),
                "touchdowns": None,
                "checks": {k: v for k, v in figs.items() if k != "resumed"}, "resumed": figs.get("resumed")}
    robot = SCENARIO_ROBOT.get(job.scenario, sc.reference.robot)
    spec = get_robot(robot)
    # Monte Carlo: the attitude against the reference at the same time, as the scenarios judge it
    t_fall, why = fall_time(res, robot, sc.reference if kind == "initial" else None)
    out = {"fell_at_s": t_fall, "touchdowns": touchdowns(res, spec, t_fall) if robot != "pushbot" else None}
    period = sc.reference.T * sc.reference.h
    if kind == "initial":  # Monte Carlo: recovered = no fall and the reference gait tracked at the end
        tr = end_tracking(res, sc.reference, period)
        bound = float(p.get("q_rms_max", 0.05))
        nq = res.x.shape[1] // 2
        pr = end_progress(res.t, res.x[:, :nq], sc.reference.q_at(np.round(res.t / sc.reference.h).astype(int) + 1),
                          period)
        out["end_tracking"], out["end_progress"] = tr, pr
        ok = t_fall is None and tr["q_rms_without_x"] <= bound and pr["ok"]
        if t_fall is not None:
            reason = why
        elif tr["q_rms_without_x"] > bound:
            reason = f"end q_rms (without x) {tr['q_rms_without_x']:.3f} > {bound}"
        else:
            reason = "" if ok else (f"end progress {pr['progress_m']:.3f} m vs the reference's "
                                    f"{pr['reference_progress_m']:.3f} m (> {pr['tolerance_m']:.3f} m off)")
    elif kind in ("terrain", "incline", "none"):
        prog = float(res.x[-1, 0] - res.x[0, 0])
        knots = np.round(res.t[[0, -1]] / sc.reference.h).astype(int)
        ref_prog = float(np.diff(sc.reference.q_at(knots + 1)[:, 0])[0])
        out.update(progress_m=prog, reference_progress_m=ref_prog,
                   survived_s=float(res.t[-1]) if t_fall is None else t_fall)
        ok = t_fall is None and (abs(ref_prog) < 1e-6 or prog >= 0.5 * ref_prog)
        reason = why if t_fall is not None else ("" if ok else f"progress {prog:.2f} m < half the reference's {ref_prog:.2f} m")
    elif kind == "push":
        ok = t_fall is None
        reason = why
        if robot == "pushbot":  # upright again at the end
            end = np.abs(res.x[res.t >= res.t[-1] - 0.1, 0]).max()
            out["end_abs_theta"] = float(end)
            ok = ok and end <= 0.05
            reason = reason or ("" if ok else f"not back upright (|theta| {end:.3f} > 0.05 rad at the end)")
    else:  # payload: the scenario's own criterion
        ok, reason = bool(res.success), res.failure_reason
    out.update(ok=bool(ok), reason=reason)
    return out


def _trajectory(res, nq: int) -> dict:
    if len(res.t) < 2:
        return {"t": res.t.tolist(), "q": res.x[:, :nq].tolist()}
    dt = float(np.median(np.diff(res.t)))
    every = max(1, int(round(1.0 / (TRAJECTORY_HZ * dt))))
    return {"t": np.round(res.t[::every], 4).tolist(), "q": np.round(res.x[::every, :nq], 4).tolist()}


def _execute(job: Job) -> dict:
    from cimpc_drake.diagrams import SCENARIOS, run_scenario

    if job.scenario not in SCENARIOS:
        raise ValueError(f"scenario {job.scenario!r} is not known; known: {', '.join(SCENARIOS)}")
    hooks = scenario_hooks(job)
    extra = hooks.pop("_record", {})
    builder = SCENARIOS[job.scenario]
    if is_go1_push(job):
        import functools

        from cimpc_drake.diagrams.go1_push import build_go1_push

        builder = functools.partial(build_go1_push, scenario=job.scenario)
    if job.controller != "cimpc":  # a baseline: CI-MPC's settings and its reference's start do not apply
        from cimpc_drake.diagrams.baselines import baseline_builder

        builder = baseline_builder(job.scenario, job.controller)
        hooks.pop("config", None)
        if job.perturbation.get("kind") in ("terrain", "incline"):
            hooks.pop("q0", None)
            hooks.pop("v0", None)
    sc = builder(plant=job.plant, **hooks)
    monitor = None
    if job.perturbation.get("kind") in STOP_AT_FALL_KINDS and (is_go1_push(job) or job.scenario in SCENARIO_ROBOT):
        monitor = FallMonitor(sc, job, hooks["plant_terrain"]() if "plant_terrain" in hooks else None)
    res = run_scenario(sc, job.duration, monitor=monitor)
    if "plant_terrain" in hooks:
        res.plant_terrain = hooks["plant_terrain"]()
    if monitor is not None and monitor.fell_at is not None:
        extra["stopped_at_fall_s"] = monitor.fell_at
    summary = res.summary(sc.reference, getattr(sc.controller, "period", sc.reference.h) * 1e3)  # as cimpc run
    nq = res.x.shape[1] // 2
    traj = _trajectory(res, nq)
    ref_t = np.asarray(traj["t"])
    ref_q = sc.reference.q_at(np.round(ref_t / sc.reference.h).astype(int) + 1)
    return {"summary": summary, "outcome": {**evaluate(job, res, sc), **extra}, "trajectory": traj,
            "reference": np.round(ref_q, 4).tolist()}


def run_job(job: dict, timeout: float | None = None) -> dict:
    """Run one job (a :meth:`Job.to_dict`) and return its record; never raises.

    The record: the job, ``status`` ("done" or "failed"), ``error`` (failed jobs),
    ``summary`` (the ``cimpc run`` summary), ``perturbation``, ``outcome``,
    ``trajectory`` (subsampled q) and where and how long it ran."""
    t0 = time.perf_counter()
    rec = {"key": job.get("key"), "job": job, "perturbation": job.get("perturbation"),
           "host": socket.gethostname(), "pid": os.getpid(), "controller": job.get("controller", "cimpc")}
    try:
        j = Job.from_dict(job)
        with _deadline(timeout):
            rec.update(_execute(j))
        rec["status"] = "done"
    except JobTimeout:
        rec.update(status="failed", error=f"timeout: the job ran longer than {timeout:g} s")
    except Exception as exc:  # noqa: BLE001 - any failure becomes the job's record
        tb = traceback.format_exc(limit=4)
        rec.update(status="failed", error=f"{type(exc).__name__}: {exc}", traceback=tb[-2000:])
    rec["elapsed_s"] = round(time.perf_counter() - t0, 3)
    return rec
