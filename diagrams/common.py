"""Shared scenario plumbing: visualisation of planner-model states, pushes, running, summaries."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator, SimulatorStatus
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import VectorLogSink
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from cimpc_drake.planning.tracking import PlanStatus

from cimpc_drake.systems.cimpc_controller import diagnostic

__all__ = ["ImpulseSchedule", "AddPushes", "AddSimulatedRobot", "AddStateVisualizer", "LiveSolveTimes", "Scenario",
           "ScenarioResult", "SimulatedRobot", "run_scenario", "simulator_step"]


class ImpulseSchedule(LeafSystem):
    """Outputs generalised impulses ``impulses[i]`` during [times[i], times[i] + width), else 0.

    With ``width`` = the simulator's step, each impulse lands in exactly one step.
    """

    def __init__(self, size: int, times, impulses, width: float):
        super().__init__()
        self.times = np.asarray(times, dtype=float)
        self.impulses = np.asarray(impulses, dtype=float).reshape(len(self.times), size)
        self.width = float(width)
        self.DeclareVectorOutputPort("impulse", size, self.Calc, prerequisites_of_calc={self.time_ticket()})

    def Calc(self, context, out):
        """The sum of the impulses whose window holds the current time (zero outside every window)."""
        t = context.get_time()
        hit = (t >= self.times - 1e-9) & (t < self.times + self.width - 1e-9)
        out.SetFromVector(self.impulses[hit].sum(axis=0) if hit.any() else np.zeros(self.impulses.shape[1]))


def AddStateVisualizer(builder, spec, terrain, state_port, meshcat: Meshcat, *, planar: bool):
    """Show a (q, v) state of the robot's model in Meshcat (for simulators that are not MultibodyPlants).

    A MultibodyPlant is built only for its geometry (never simulated) and the
    positions are mapped to geometry poses.  Returns the MeshcatVisualizer.
    """
    from cimpc_drake.contact.plant import _parse  # the same parser setup as add_robot_plant

    scene_graph = builder.AddSystem(SceneGraph())
    plant = MultibodyPlant(0.0)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    _parse(plant, spec)
    terrain.add_to_plant(plant, friction=spec.friction)
    plant.Finalize()
    to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(plant, input_multibody_state=True))
    builder.Connect(state_port, to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id()))
    vis = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    if planar:
        meshcat.Set2dRenderMode(xmin=-1.5, xmax=1.5, ymin=-0.2, ymax=1.6)
    return vis, plant


@dataclass
class Scenario:
    """A built scenario: the diagram and the handles a run needs."""

    name: str
    plant_kind: str
    diagram: object
    controller: object
    state_log: object
    diag_log: object
    force_log: object | None
    visualizer: object | None
    meshcat: object | None
    reference: object
    success: callable  # (ScenarioResult) -> (bool, reason)
    extra: dict = field(default_factory=dict)
    spec: object = None  # the RobotSpec
    forward_index: int | None = None  # q index of the forward coordinate (progress), None: none

    @property
    def live_solve_times(self) -> "LiveSolveTimes":
        """The controller's solve times (s) of the run in progress (:class:`LiveSolveTimes`)."""
        return LiveSolveTimes(self)


class LiveSolveTimes:
    """A live, read-only sequence of the controller's solve times (s, wall clock) in the run
    :func:`run_scenario` is making of ``scenario``, read from the diagnostics log in that run's
    context (for progress displays; the controller itself keeps no lists)."""

    def __init__(self, scenario: Scenario):
        self._sc = scenario

    def _values(self) -> np.ndarray:
        ctx = self._sc.extra.get("running_context")
        if ctx is None:
            return np.zeros(0)
        rows = updates_of(self._sc.diag_log.FindLog(ctx), getattr(self._sc.controller, "period", self._sc.controller.h))
        return 1e-3 * diagnostic(rows, "solve_ms") if len(rows) else np.zeros(0)

    def __len__(self) -> int:
        return len(self._values())

    def __getitem__(self, i):
        return self._values()[i]

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self._values(), dtype=dtype)


@dataclass
class ScenarioResult:
    """The logs of one run (times, states, controller diagnostics, contact forces, solve times) and its verdict."""

    scenario: str
    plant: str
    sim_time_s: float
    wall_time_s: float
    t: np.ndarray
    x: np.ndarray
    diagnostics: np.ndarray
    forces: np.ndarray | None
    solve_ms: np.ndarray
    success: bool = False
    failure_reason: str = ""
    interrupted: bool = False  # a monitor ended the run before ``duration`` (sim_time_s says where)
    forward_index: int | None = None

    def diagnostic(self, name: str) -> np.ndarray:
        """The controller's diagnostic ``name`` (see ``DIAGNOSTICS``), one entry per update."""
        return diagnostic(self.diagnostics, name) if len(self.diagnostics) else np.zeros(0)

    def summary(self, reference, period_ms: float) -> dict:
        """Summary dict of the run (timing, success, tracking of ``reference``), policy period ``period_ms``."""
        s = self.solve_ms
        d = self.diagnostics
        nq = self.x.shape[1] // 2
        q = self.x[:, :nq]
        knots = np.round(self.t / reference.h).astype(int)
        qref = reference.q_at(knots + 1)
        f = self.forward_index
        return {
            "scenario": self.scenario, "plant": self.plant, "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "real_time_factor": self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else None,
            "success": bool(self.success), "failure_reason": self.failure_reason,
            "interrupted": bool(self.interrupted),
            "policy": {
                "period_ms": period_ms, "updates": int(len(s)),
                "solve_ms": {"mean": float(np.mean(s)), "p50": float(np.percentile(s, 50)),
                             "p95": float(np.percentile(s, 95)), "max": float(np.max(s))} if len(s) else {},
                "overruns": int(np.sum(s > period_ms)),
                "lcp_failures": int(np.sum(self.diagnostic("lcp_failures") > 0)),
                "newton_failures": int(np.sum(self.diagnostic("plan_status") == int(PlanStatus.NEWTON_FAILURE))),
                "fallbacks": int(np.sum(self.diagnostic("fallback") > 0)),
            },
            "tracking": {
                "q_rms": float(np.sqrt(np.mean((q - qref) ** 2))),
                # along the robot's forward coordinate (None: the robot has none, e.g. the pushbot)
                "x_progress_m": None if f is None else float(q[-1, f] - q[0, f]),
                "reference_x_progress_m": None if f is None else float(qref[-1, f] - qref[0, f]),
            },
        }


def run_scenario(sc: Scenario, duration: float, *, record: str | None = None, monitor=None,
                 realtime_rate: float = 0.0) -> ScenarioResult:
    """Run the Simulator for ``duration`` seconds (optionally recording Meshcat to a static HTML file).

    ``monitor``: a Simulator monitor called after every step (e.g.
    :class:`cimpc_drake.progress.SimulationProgress`); when it returns ``ReachedTermination``
    the run ends there and the result covers what was simulated (``interrupted``, not a
    success). ``realtime_rate``: the Simulator's target real-time rate (0: as fast as possible).
    """
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be positive, got {duration!r}")
    simulator = Simulator(sc.diagram)
    init = sc.extra.get("initial_plant_state")
    if init is not None:  # a MultibodyPlant starting away from its default state
        plant, mi, q0, v0 = init
        pctx = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
        plant.SetPositions(pctx, mi, q0)
        plant.SetVelocities(pctx, mi, v0)
    if record and sc.visualizer is not None:
        sc.visualizer.StartRecording()
    if monitor is not None:
        simulator.set_monitor(monitor)
    simulator.set_target_realtime_rate(realtime_rate)
    sc.extra["running_context"] = simulator.get_context()  # for LiveSolveTimes (progress displays)
    t0 = time.perf_counter()
    status = simulator.AdvanceTo(duration)
    wall = time.perf_counter() - t0
    ctx = simulator.get_context()
    stopped = status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition
    slog = sc.state_log.FindLog(ctx)
    dlog = sc.diag_log.FindLog(ctx)
    flog = sc.force_log.FindLog(ctx) if sc.force_log is not None else None
    if record and sc.visualizer is not None:
        sc.visualizer.StopRecording()
        sc.visualizer.PublishRecording()
        with open(record, "w") as fh:
            fh.write(sc.meshcat.StaticHtml())
    diag = updates_of(dlog, getattr(sc.controller, "period", sc.controller.h))
    res = ScenarioResult(sc.name, sc.plant_kind, ctx.get_time() if stopped else duration, wall,
                         slog.sample_times(), slog.data().T,
                         diag, None if flog is None else flog.data().T, diagnostic(diag, "solve_ms"),
                         forward_index=sc.forward_index)
    if stopped:
        res.interrupted, res.success = True, False
        res.failure_reason = f"stopped at {ctx.get_time():.3f} s of {duration:g} s: {status.message()}"
    else:
        res.success, res.failure_reason = sc.success(res)
    return res


def updates_of(diag_log, period: float) -> np.ndarray:
    """The controller's per-update diagnostics rows from its log (a VectorLogSink publishing
    every ``period``): the sample at t = k·period (k ≥ 1) holds the update made at
    (k − 1)·period (publishing ends a step, the update at that time starts the next),
    the sample at t = 0, before any update, is dropped."""
    t = diag_log.sample_times()
    return diag_log.data().T[t > 0.5 * period]


def simulator_step(h: float, substeps, default: int) -> float:
    """The simulator's time step: ``substeps`` (None: ``default``) steps per policy period ``h``."""
    substeps = default if substeps is None else substeps
    if not isinstance(substeps, (int, np.integer)) or isinstance(substeps, bool) or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    return h / int(substeps)


def add_logger(builder, port, period: float):
    log = builder.AddSystem(VectorLogSink(port.size(), period))
    builder.Connect(port, log.get_input_port())
    return log


@dataclass
class SimulatedRobot:
    """The plant side of a scenario: the ports a controller and the loggers connect to."""

    kind: str  # "lcp" or "drake"
    state_port: object  # plant-style (q, v)
    force_port: object  # normal forces (N), one per contact in contact order (both plants)
    command_port: object  # inputs as forces/torques, in the robot's input order
    step: float  # simulator time step (s)
    visualizer: object | None
    initial_state: tuple | None  # (plant, model_instance, q0, v0) for a MultibodyPlant
    impulse_port: object | None = None  # LcpSimulator: generalised impulse input
    force_input_port: object | None = None  # MultibodyPlant: applied generalised force input


def AddSimulatedRobot(builder, spec, model, plant: str, *, step: float, q0, v0=None, meshcat=None,
                      render_box=(-1.5, 1.5, -0.2, 1.6), camera=None,
                      drake_time_step: float = 1e-3, terrain=None, name: str | None = None) -> SimulatedRobot:
    """Add the robot's simulator to ``builder``: the LcpSimulator on ``model`` at ``step``, or
    Drake's MultibodyPlant (point contact, SAP, ``drake_time_step``) from the same model file,
    with a Meshcat visualiser when ``meshcat`` is given: a 2-D view of ``render_box``
    (xmin, xmax, zmin, zmax) for planar robots, else a perspective 3-D view from
    ``camera`` = (eye, target) in world coordinates (None: :func:`default_camera` of q0).
    ``terrain``: the Terrain of the MultibodyPlant and the Meshcat view (None: the robot's;
    the LcpSimulator simulates ``model``, with its own terrain).  ``name``: the simulator
    system's name (the LcpSimulator; None: its default), for several robots in one diagram.
    ``force_port`` of the result is the normal contact forces (nc, N) on both plants: it
    connects to the controller's ``contact_forces`` input as is."""
    from cimpc_drake.contact.plant import add_robot_plant
    from cimpc_drake.systems import AddContactForceReporter, AddLcpSimulator, AddRobotInputs

    if plant not in ("lcp", "drake"):
        raise ValueError(f"plant must be 'lcp' or 'drake', got {plant!r}")
    q0 = np.asarray(q0, dtype=float)
    v0 = np.zeros_like(q0) if v0 is None else np.asarray(v0, dtype=float)
    vis = None
    if plant == "lcp":
        sim = AddLcpSimulator(builder, model, step, q0=q0, v0=v0, **({} if name is None else {"name": name}))
        if meshcat is not None:
            vis, _ = AddStateVisualizer(builder, spec, spec.terrain() if terrain is None else terrain,
                                        sim.state_port, meshcat, planar=spec.planar)
        robot = SimulatedRobot("lcp", sim.state_port, sim.normal_forces_port, sim.u_port, step, vis, None,
                               impulse_port=sim.impulse_port)
    else:
        # SAP explicitly: Drake's default discrete approximation (kLagged in Drake 1.51) lets a
        # touching-down foot slide under large joint torques (issue 11: quadruped__gait2's rear foot
        # slides 14 cm at t = 0.47 s with kLagged, 2 cm with SAP)
        mbp, scene_graph, mi = add_robot_plant(builder, spec, terrain=terrain, time_step=drake_time_step,
                                               discrete_contact_approximation="sap")
        inputs = AddRobotInputs(builder, mbp, spec, mi)
        forces = AddContactForceReporter(builder, mbp, scene_graph, spec.contact_names)
        if meshcat is not None:
            vis = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
        robot = SimulatedRobot("drake", mbp.get_state_output_port(mi), forces.get_output_port(), inputs.u_port,
                               step, vis, (mbp, mi, q0, v0),
                               force_input_port=mbp.get_applied_generalized_force_input_port())
    if meshcat is not None and spec.planar:
        x0, x1, z0, z1 = render_box
        meshcat.Set2dRenderMode(xmin=x0, xmax=x1, ymin=z0, ymax=z1)
    elif meshcat is not None:
        Set3dView(meshcat, *(default_camera(spec, q0) if camera is None else camera))
    return robot


def default_camera(spec, q0, distance: float = 3.0):
    """(eye, target) of a 3-D view: looking at the base of ``q0`` from the front-left
    (−y side, slightly ahead in +x and above), ``distance`` m away."""
    names = spec.position_names
    p = np.array([q0[names.index(n)] if n in names else 0.0 for n in ("base_x", "base_y", "base_z")])
    target = p + np.array([0.5, 0.0, 0.0])
    eye = target + distance * np.array([0.35, -0.9, 0.25])
    return eye, target


def Set3dView(meshcat: Meshcat, eye, target, fov: float = 45.0) -> None:
    """A perspective camera at ``eye`` looking at ``target`` (Drake world frame, z up)."""
    eye, target = np.asarray(eye, dtype=float), np.asarray(target, dtype=float)
    if eye.shape != (3,) or target.shape != (3,) or np.allclose(eye, target):
        raise ValueError(f"camera must be two distinct 3-vectors (eye, target), got {eye}, {target}")
    meshcat.SetCamera(Meshcat.PerspectiveCamera(fov=fov))
    meshcat.SetCameraPose(eye, target)


def AddPushes(builder, robot: SimulatedRobot, nq: int, times, impulses) -> ImpulseSchedule:
    """Generalised impulses ``impulses`` (k, nq) at ``times``, each landing in one simulator step
    (the LcpSimulator's impulse input, or a force impulse / step on the MultibodyPlant)."""
    impulses = np.asarray(impulses, dtype=float)
    if robot.kind == "lcp":
        sched = builder.AddSystem(ImpulseSchedule(nq, times, impulses, robot.step))
        builder.Connect(sched.get_output_port(), robot.impulse_port)
    else:
        sched = builder.AddSystem(ImpulseSchedule(nq, times, impulses / robot.step, robot.step))
        builder.Connect(sched.get_output_port(), robot.force_input_port)
    return sched
