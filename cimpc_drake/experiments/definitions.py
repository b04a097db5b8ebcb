"""The paper's simulation experiments as job lists (§V-A: Fig. 7, Figs. 3-6, Tables II-III).

An :class:`Experiment` plans its jobs from the options and the records finished so
far (``plan(options, records) -> [Job]``): static experiments always plan the
same list; ``pushes`` plans each bisection step from the previous step's outcome.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from .jobs import PLANTS, Job

__all__ = ["Options", "Experiment", "EXPERIMENTS", "get_experiment"]


@dataclass(frozen=True)
class Options:
    """What the user chose; ``None`` fields take the experiment's defaults."""

    samples: int | None = None
    scale: float = 1.0
    duration: float | None = None
    seed: int = 0
    plants: tuple[str, ...] = PLANTS
    controller: str = "cimpc"  # a baseline of cimpc_drake.diagrams.baselines in place of CI-MPC (issue 17)
    robots: tuple[str, ...] | None = None  # only these robots' jobs (None: all the experiment's)

    def __post_init__(self):
        if not isinstance(self.controller, str) or not self.controller:
            raise ValueError(f"controller must be a controller name, got {self.controller!r}")
        if self.samples is not None and (isinstance(self.samples, bool) or not isinstance(self.samples, int)
                                         or self.samples < 1):
            raise ValueError(f"samples must be a positive integer, got {self.samples!r}")
        if not (isinstance(self.scale, (int, float)) and math.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"scale must be positive, got {self.scale!r}")
        if self.duration is not None and not (isinstance(self.duration, (int, float))
                                              and math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be positive, got {self.duration!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if self.robots is not None:
            if isinstance(self.robots, str) or not self.robots or \
                    not all(isinstance(r, str) and r for r in self.robots):
                raise ValueError(f"robots must be a non-empty tuple of robot names, got {self.robots!r}")
        bad = [p for p in self.plants if p not in PLANTS]
        if bad or not self.plants:
            raise ValueError(f"plants must be a non-empty subset of {PLANTS}, got {self.plants!r}")


@dataclass(frozen=True)
class Experiment:
    """An experiment: its name, its job planner and defaults, the paper's figures to compare with."""

    name: str
    description: str
    plan: Callable[[Options, dict], list[Job]]
    default_samples: int
    default_duration: float | None  # None: per job (terrains: long enough for 100 hops or steps)
    samples_meaning: str
    adaptive: bool = False
    paper: dict = field(default_factory=dict)

    def samples(self, opts: Options) -> int:
        """``--samples`` or the experiment's default."""
        return self.default_samples if opts.samples is None else opts.samples

    def duration(self, opts: Options) -> float | None:
        """``--duration`` or the experiment's default (None: each job's own)."""
        return self.default_duration if opts.duration is None else float(opts.duration)


# ----------------------------------------------------------------------------- monte-carlo (Fig. 7)
MC_SCENARIOS = {"hopper": "hopper-in-place", "quadruped": "quadruped-forward"}
#: the tracking bounds of the scenarios' own success criteria (diagrams/hopper.py, quadruped.py)
MC_Q_RMS_MAX = {"hopper": 0.05, "quadruped": 0.03}
#: CiMpcConfig fields of the Monte Carlo runs that differ from the robots' defaults. Issue 20:
#: with the defaults 3 of 20 quadruped starts fell on the MultibodyPlant (7 of 20 at 1.5x): a
#: front knee driven onto its -0.3 rad stop while the base error is caught up, held there by
#: plans that do not know the stop (line-search and LCP failures) until the robot nose-dives.
#: With the plant's joint limits in the planner's model those 3 recover (16 of 20 at 1.5x); the
#: solve time per update grows 1.8x (thread CPU p95 2.4 -> 4.3 ms at a 15.6 ms period), so it
#: is not the default. The reference code's Monte Carlo joint weights (3x) did as well on the
#: MultibodyPlant (0 and 1 of 20) but pitched the robot past 0.5 rad on the LcpSimulator (2 of 4).
#: Then (this session) the starts up to 0.2 m (0.3 m at 1.5x) off the reference's x were traced to
#: the x weight (4x the joint weights) chasing the offset: the plan extends the legs to catch up,
#: the knees reach their stop within 0.14 s. Capping the x error the cost sees at 5 cm
#: (CiMpcConfig.track_error_max: the reference re-anchored towards the start, the rest caught
#: up at the gait's pace) took the 1.5x set from 18 to 20 of 20 on the MultibodyPlant.
MC_X_ERROR_MAX = 0.05  # m
#: The hopper's 1.5x falls (drops of 0.8-0.94 m, a leg drawn to its stop): at t = 0 the reference
#: is at the bottom of its stance, so the plan pushes the leg out in the air, the hopper lands out of
#: phase while the reference is in flight (its leg force ~0) and the leg-force weight (1.0 on
#: impulses, against 0.3 on the height) makes bracing dearer than collapsing onto the stop. With the
#: leg-force weight at 0.01 the 4 failing starts of the 20 recover on both plants (20 of 20 on the
#: MultibodyPlant at 1.5x, and at 1x); the hopper's defaults are unchanged.
MC_CONFIG = {"hopper": {"u_weights": [1e-3, 1e-2]},
             "quadruped": {"joint_limits": True, "track_error_max": [MC_X_ERROR_MAX] + [math.inf] * 10}}


#: robots whose Monte Carlo runs track the reference from the knot nearest the start
#: (planning.startup.nearest_knot; the scenario's reference is then the phase-shifted gait).
#: Measured on the hopper's 4 failing 1.5x starts: the two high drops then start at the apex
#: knots 51-52 and no longer fall, but still hop out of phase after 6 s (end rms 0.09-0.13);
#: 0 of 4 recovered, so it is off (the leg-force weight above recovers all 4 without it).
MC_START_NEAREST = {"hopper": False, "quadruped": False}


def _mc_plan(opts: Options, records: dict) -> list[Job]:
    from cimpc_drake.contact.model import PlantContactModel
    from .compat import load_reference
    from cimpc_drake.robots import get_robot

    from .perturb import hopper_start, quadruped_start

    exp = EXPERIMENTS["monte-carlo"]
    n, duration = exp.samples(opts), exp.duration(opts)
    jobs = []
    refs = {"hopper": load_reference("hopper_in_place"), "quadruped": load_reference("quadruped_gait")}
    qmodel = PlantContactModel.from_spec(get_robot("quadruped"))
    hplant = PlantContactModel.from_spec(get_robot("hopper")).plant
    hlimits = (hplant.GetPositionLowerLimits(), hplant.GetPositionUpperLimits())  # starts inside the stops
    for r, robot in enumerate(("hopper", "quadruped")):
        for i in range(n):  # (--robots: for_robots keeps the robots asked for)
            # one draw per (seed, robot, sample): both plants start from the same state
            rng = np.random.default_rng([opts.seed, r, i])
            if robot == "hopper":
                q0, v0, off = hopper_start(refs[robot], rng, opts.scale, hlimits)
            else:
                q0, v0, off = quadruped_start(refs[robot], qmodel, rng, opts.scale)
            pert = {"kind": "initial", "q0": q0.tolist(), "v0": v0.tolist(), "offsets": off,
                    "scale": opts.scale, "q_rms_max": MC_Q_RMS_MAX[robot]}
            if MC_CONFIG[robot]:
                pert["config"] = MC_CONFIG[robot]
            if MC_START_NEAREST[robot]:
                from cimpc_drake.planning.startup import nearest_knot

                pert["start_knot"] = nearest_knot(refs[robot], q0, v0)
            for plant in opts.plants:
                jobs.append(Job(f"{robot}-{plant}-{i:04d}", "monte-carlo", MC_SCENARIOS[robot], plant,
                                opts.seed, duration, pert, group=f"{robot}/{plant}"))
    return jobs


# ----------------------------------------------------------------------------- terrains (Figs. 3-6, Table II)
TERRAIN_SCENARIOS = {"hopper": "hopper-forward", "quadruped": "quadruped-forward", "biped": "biped-walk"}
#: largest amplitude (m) per terrain kind; ``samples`` levels a_max * k / samples
TERRAIN_AMPLITUDE_MAX = {"sinusoid": 0.04, "steps": 0.04}


#: touchdowns per gait cycle (hopper: one hop; biped: two steps; quadruped: four feet)
TOUCHDOWNS_PER_CYCLE = {"hopper": 1, "biped": 2, "quadruped": 4}
TERRAIN_TOUCHDOWNS = 100  # the paper's "up to 100" hops or steps


def terrain_duration(robot: str) -> float:
    """Simulated seconds for 100 hops or steps of ``robot`` on its reference gait (plus 1 s)."""
    from .compat import load_reference

    ref = load_reference({"hopper": "hopper_forward", "biped": "biped_walk", "quadruped": "quadruped_gait"}[robot])
    return round(TERRAIN_TOUCHDOWNS / TOUCHDOWNS_PER_CYCLE[robot] * ref.T * ref.h + 1.0, 2)


def _terrains_plan(opts: Options, records: dict) -> list[Job]:
    exp = EXPERIMENTS["terrains"]
    n = exp.samples(opts)
    terrains = [{"terrain": "flat"}]
    for kind, amax in TERRAIN_AMPLITUDE_MAX.items():
        for k in range(1, n + 1):
            terrains.append({"terrain": kind, "amplitude": round(amax * opts.scale * k / n, 4)})
    jobs = []
    for robot, scenario in TERRAIN_SCENARIOS.items():
        duration = exp.duration(opts) or terrain_duration(robot)
        for t in terrains:
            label = t["terrain"] + (f"-{t['amplitude']:g}" if "amplitude" in t else "")
            for plant in opts.plants:
                jobs.append(Job(f"{robot}-{label}-{plant}", "terrains", scenario, plant, opts.seed, duration,
                                {"kind": "terrain", **t}, group=f"{robot}/{label}"))
    return jobs


# ----------------------------------------------------------------------------- payload (Fig. 5)
PAYLOADS_KG = (0.0, 1.0, 3.0, 5.0)


def _payload_plan(opts: Options, records: dict) -> list[Job]:
    exp = EXPERIMENTS["payload"]
    duration = exp.duration(opts)
    return [Job(f"quadruped-{m:g}kg-{plant}", "payload", "quadruped-forward", plant, opts.seed, duration,
                {"kind": "payload", "mass_kg": m * opts.scale, "body": "torso"}, group=f"{m * opts.scale:g} kg")
            for m in PAYLOADS_KG for plant in opts.plants]


# ----------------------------------------------------------------------------- incline (Table III)
INCLINE_STEP_DEG = 2.5


def _incline_plan(opts: Options, records: dict) -> list[Job]:
    exp = EXPERIMENTS["incline"]
    n, duration = exp.samples(opts), exp.duration(opts)
    return [Job(f"biped-{k * INCLINE_STEP_DEG:g}deg-{plant}", "incline", "biped-walk", plant, opts.seed, duration,
                {"kind": "incline", "degrees": k * INCLINE_STEP_DEG, "x0": 0.3}, group=f"{k * INCLINE_STEP_DEG:g} deg")
            for k in range(n) for plant in opts.plants]


# ----------------------------------------------------------------------------- pushes (bisection)
#: scenario, pushed coordinate, push time (s), first impulse tried (N s, or N m s on the pushbot's pole)
PUSH_ROBOTS = {
    "pushbot": ("pushbot-push", "theta", 0.4, 2.0),
    "hopper": ("hopper-in-place", "base_x", 1.0, 1.0),
    "quadruped": ("quadruped-forward", "base_x", 1.0, 4.0),
    "biped": ("biped-walk", "base_x", 1.0, 4.0),
}
#: the Go1 chains (when its scenarios are present): scenario, direction
#: (diagrams.go1_push.GO1_PUSH_DIRECTIONS), push time (s), first impulse (N s); each job
#: lasts push time + 2 s (issue 13's resume window) unless --duration is given
GO1_PUSH_CHAINS = {
    "go1-trot-lateral": ("go1-trot", "lateral", 1.2, 4.0),
    "go1-trot-forward": ("go1-trot", "forward", 1.2, 4.0),
    "go1-stand-lateral": ("go1-stand", "lateral", 1.2, 4.0),
    "go1-stand-forward": ("go1-stand", "forward", 1.2, 4.0),
}
GO1_PUSH_SETTLE_S = 2.0
PUSH_EXPANSIONS = 8  # doublings of the first impulse while it is survived (up to 256x)
#: the bisection stops once the bracket (largest survived, smallest failed) is this narrow,
#: relative to the smallest failed impulse (or after --samples steps)
PUSH_RESOLUTION = 0.1


def push_chain(first: float, steps: int, outcomes: list[bool], *, expansions: int | None = None,
               resolution: float | None = None) -> tuple[list[float], float, float | None]:
    """The impulses of a bisection given the outcomes so far: the next impulse to try is
    ``values[len(outcomes)]`` when more are due. The first impulse doubles while survived
    (``expansions`` times at most, default :data:`PUSH_EXPANSIONS`), then the bracket is
    halved until it is narrower than ``resolution`` x the smallest failed impulse (None: no
    such stop) or ``steps`` impulses were tried. Returns (values, largest survived, smallest failed)."""
    expansions = PUSH_EXPANSIONS if expansions is None else expansions
    lo, hi = 0.0, None
    values = [first]
    for k, ok in enumerate(outcomes):
        v = values[k]
        if ok:
            lo = max(lo, v)
        else:
            hi = v if hi is None else min(hi, v)
        if len(values) >= steps:
            break
        if hi is None:
            if k + 1 > expansions:
                break
            values.append(2.0 * v)
        else:
            if resolution is not None and hi - lo <= resolution * hi:
                break
            values.append(0.5 * (lo + hi))
    return values[:steps], lo, hi


def push_chains(robots: tuple[str, ...] | None = None) -> dict[str, tuple]:
    """name -> (scenario, pushed coordinate or Go1 direction, push time, first impulse) of the
    chains ``pushes`` runs: the planar robots' and, when the Go1 scenarios are present, the Go1's
    (``robots``: the names to keep, a robot name keeping all its chains; None: all)."""
    from cimpc_drake.diagrams import SCENARIOS

    chains = dict(PUSH_ROBOTS)
    chains.update({k: v for k, v in GO1_PUSH_CHAINS.items() if v[0] in SCENARIOS})
    if robots is None:
        return chains
    return {k: v for k, v in chains.items() if k in robots or chain_robot(k) in robots}


def chain_robot(name: str) -> str:
    """The robot of a push chain (``go1-trot-lateral`` -> ``go1``)."""
    return name.split("-")[0]


def _pushes_plan(opts: Options, records: dict) -> list[Job]:
    exp = EXPERIMENTS["pushes"]
    steps, duration = exp.samples(opts), exp.duration(opts)
    jobs = []
    for robot, (scenario, coord, t_push, first) in push_chains().items():  # for_robots keeps --robots'
        go1 = scenario.startswith("go1-")
        dur = duration if opts.duration is not None or not go1 else t_push + GO1_PUSH_SETTLE_S
        selected = opts.robots is None or robot in opts.robots or chain_robot(robot) in opts.robots
        if selected and dur <= t_push:
            raise ValueError(f"--duration {dur:g} s ends before the push of {robot} at {t_push:g} s; "
                             f"give more than {t_push:g} s")
        for plant in opts.plants:
            outcomes = []
            k = 0
            while True:
                values, _, _ = push_chain(first * opts.scale, steps, outcomes, resolution=PUSH_RESOLUTION)
                if k >= len(values):
                    break
                key = f"{robot}-{plant}-step{k}"
                pert = {"kind": "push", "coordinate": coord, "time": t_push, "impulse": round(values[k], 4), "step": k}
                if go1:
                    pert = {"kind": "push", "direction": coord, "time": t_push, "impulse": round(values[k], 4),
                            "step": k}
                jobs.append(Job(key, "pushes", scenario, plant, opts.seed, dur, pert, group=f"{robot}/{plant}"))
                rec = records.get(key)
                if rec is not None and rec.get("perturbation") and rec["perturbation"].get("impulse") != pert["impulse"]:
                    raise ValueError(f"--out holds {key} with impulse {rec['perturbation'].get('impulse')!r}, "
                                     f"not the {pert['impulse']!r} this chain plans (made with other push settings); "
                                     "choose another folder")
                if rec is None or rec.get("status") != "done":
                    break  # the next step waits for this one (a failed job ends the chain)
                outcomes.append(bool(rec["outcome"]["ok"]))
                k += 1
    return jobs


EXPERIMENTS: dict[str, Experiment] = {
    "monte-carlo": Experiment(
        "monte-carlo", "perturbed starts of the hopper (in place) and the planar quadruped (Fig. 7)", _mc_plan,
        100, 6.0, "perturbed starts per robot and plant",
        paper={"hopper": "100 / 100 recover", "quadruped": "100 / 100 recover"}),
    "terrains": Experiment(
        "terrains", "hopper, quadruped, biped on unmodelled sinusoidal and piecewise-flat ground (Figs. 3-6, Table II)",
        _terrains_plan, 2, None, "amplitude levels per terrain kind",
        paper={"hopper": "0-24 cm surface heights, recovers from slips", "quadruped": "flat, sinusoid, piecewise",
               "biped": "+100 steps on flat and all terrains"}),
    "payload": Experiment(
        "payload", "the planar quadruped carrying 1, 3, 5 kg the planner does not know (Fig. 5)", _payload_plan,
        1, 6.0, "unused", paper={"quadruped": "3 kg (25 % of its mass) tracked with good performance"}),
    "incline": Experiment(
        "incline", "the biped on inclines from 0 deg in 2.5 deg steps, 20 s each (Table III)", _incline_plan,
        6, 20.0, "incline levels (0, 2.5, ... deg)", paper={"biped": "CI-MPC 10 deg; Pratt's state machine 5 deg"}),
    "pushes": Experiment(
        "pushes", "the largest push survived, by bisection (pushbot, hopper, quadruped, biped; the Go1 trot and "
        "stand, lateral and forward)", _pushes_plan,
        14, 4.0, "bisection steps per robot and plant (at most)", adaptive=True,
        paper={"pushbot": "recovers from pushes with wall contact (§V-B)",
               "go1": "hardware: robust to large disturbances (§V-B, no figure)"}),
}


def for_controller(plan: Callable[[Options, dict], list[Job]]) -> Callable[[Options, dict], list[Job]]:
    """``plan`` restricted to the jobs whose scenario offers ``opts.controller`` (a baseline of
    :data:`cimpc_drake.diagrams.baselines.BASELINES`), each job run by it; ValueError naming
    ``--controller`` when none does (issue 17)."""

    def planned(opts: Options, records: dict) -> list[Job]:
        jobs = plan(opts, records)
        if opts.controller == "cimpc":
            return jobs
        from cimpc_drake.diagrams.baselines import BASELINES, CONTROLLERS

        if opts.controller not in CONTROLLERS:
            raise ValueError(f"--controller {opts.controller!r} is not known; known: {', '.join(CONTROLLERS)}")
        kept = [replace(j, controller=opts.controller) for j in jobs
                if (j.scenario, opts.controller) in BASELINES]
        if jobs and not kept:
            scenarios = sorted({j.scenario for j in jobs})
            offered = sorted(c for s, c in BASELINES if s in scenarios)
            raise ValueError(f"--controller {opts.controller!r} does not apply to this experiment (its scenarios: "
                             f"{', '.join(scenarios)}); offered here: {', '.join(['cimpc'] + offered)}")
        return kept

    return planned


def job_robot(job: Job) -> str:
    """The robot a job simulates (``go1`` for the Go1 scenarios)."""
    from .jobs import SCENARIO_ROBOT

    return SCENARIO_ROBOT.get(job.scenario) or job.scenario.split("-")[0]


def for_robots(plan: Callable[[Options, dict], list[Job]]) -> Callable[[Options, dict], list[Job]]:
    """``plan`` restricted to the jobs of ``opts.robots`` (robot names, or ``pushes`` chain names
    such as ``go1-trot-lateral``); ValueError naming ``--robots`` when a name matches no job."""

    def planned(opts: Options, records: dict) -> list[Job]:
        jobs = plan(opts, records)
        if opts.robots is None:
            return jobs
        names = [{job_robot(j)} | ({j.group.split("/")[0]} if "/" in j.group else set()) for j in jobs]
        known = sorted(set().union(*names)) if names else []
        unknown = [r for r in opts.robots if r not in known]
        if jobs and unknown:
            raise ValueError(f"--robots {','.join(unknown)}: not in this experiment; its robots: {', '.join(known)}")
        return [j for j, n in zip(jobs, names) if n & set(opts.robots)]

    return planned


for _name, _exp in list(EXPERIMENTS.items()):  # every experiment runs a baseline with --controller
    EXPERIMENTS[_name] = replace(_exp, plan=for_robots(for_controller(_exp.plan)))


def get_experiment(name: str) -> Experiment:
    """The experiment called ``name`` (ValueError listing the known names otherwise)."""
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; known: {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name]
