"""Gait scenarios: a robot tracking a generated periodic (or in-place) reference on flat ground.

One builder for every legged robot; what differs per robot (controller
settings, simulator sub-steps, what counts as a fall) is data in its robot
module: ``CONTROLLER``, ``SUBSTEPS`` and ``FALL`` (minimum base height
``height_min``, maximum |angle − nominal| ``pitch_max`` of each coordinate named
in ``attitude``, default ``("base_pitch",)``; a 3-D robot falls by pitch or roll).
"""

from __future__ import annotations

import importlib

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.robots import get_robot
from cimpc_drake.systems.cimpc_controller import AddCiMpcController, CiMpcConfig

from .common import AddSimulatedRobot, Scenario, add_logger, simulator_step

DRAKE_TIME_STEP = 1e-3  # s


def build_gait(*, robot: str, reference: str, name: str, plant: str = "lcp", meshcat=None, config=None,
               substeps: int | None = None, q_rms_max: float = 0.05, render_box=(-1.0, 3.0, -0.2, 1.4),
               progress_tol: float = 0.2, camera=None, terrain=None, controller: str = "CONTROLLER",
               success=None, q0=None, v0=None, plant_spec=None, plant_terrain=None, pushes=None) -> Scenario:
    """Build a diagram of ``robot`` tracking the shipped reference ``reference`` with CI-MPC.

    Args:
        robot: registry name.
        reference: name of a shipped reference (``cimpc reference list``).
        name: the scenario's name.
        plant: ``"lcp"`` (LcpSimulator at h / SUBSTEPS) or ``"drake"`` (MultibodyPlant, SAP, 1 ms).
        meshcat: a Meshcat instance (None: no visualiser).
        config: :class:`~cimpc_drake.systems.cimpc_controller.CiMpcConfig` (default: the robot's).
        substeps: LcpSimulator steps per reference step (None: the robot's SUBSTEPS); the
            paper's sampling-rate study (§V-A) runs 5 and 10.
        q_rms_max: the tracking bound of the success criterion.
        render_box: 2-D view (planar robots); camera: (eye, target) of the 3-D view
            (other robots; None: the default of AddSimulatedRobot).
        progress_tol: allowed relative deviation of the forward progress from the reference's.
        terrain: zero-argument callable returning the Terrain seen by the planner's model,
            the simulated plant (either kind) and the Meshcat view (None: the robot's).
        controller: name of the CiMpcConfig data dict in the robot module (when ``config`` is None).
        success: callable(result, reference) -> (bool, reason) replacing the default criterion.
        q0, v0: the simulated robot's initial state (None: the reference's first knot; v0 None
            with q0 given: at rest).
        plant_spec: the simulated robot's description when it differs from the planner's
            (e.g. an unmodelled payload; None: the planner's).
        plant_terrain: zero-argument callable returning the Terrain of the simulated plant
            and the view only (the planner keeps ``terrain``; None: the same as the planner's).
        pushes: (times, impulses (k, nq)) generalised impulses on the simulated robot (None: none).
    With ``impact_threshold`` set in the controller settings the measured contact forces
    feed the contact-height heuristic (eq. 38).
    Default success: no fall (base height and attitude within the robot's FALL limits), forward
    progress within ``progress_tol`` of the reference's, q_rms <= ``q_rms_max``.
    """
    from cimpc_drake.planning.motions import load_reference

    if not (np.isfinite(progress_tol) and progress_tol > 0):
        raise ValueError(f"progress_tol must be positive, got {progress_tol!r}")
    spec = get_robot(robot)
    defaults = importlib.import_module(f"cimpc_drake.robots.{robot}")
    ref = load_reference(reference)
    if ref.robot != robot:
        raise ValueError(f"reference {reference!r} was made for {ref.robot!r}, not {robot!r}")
    cfg = config or CiMpcConfig(**getattr(defaults, controller))
    h = ref.h
    terr = None if terrain is None else terrain()
    model = PlantContactModel.from_spec(spec, terrain=terr)
    b = DiagramBuilder()
    ctrl = AddCiMpcController(b, model, ref, cfg)
    sim_h = simulator_step(h, substeps, defaults.SUBSTEPS)
    sim_spec = spec if plant_spec is None else plant_spec
    sim_terr = terr if plant_terrain is None else plant_terrain()
    sim_model = model if plant_spec is None and plant_terrain is None else PlantContactModel.from_spec(
        sim_spec, terrain=sim_terr)
    if q0 is None:
        q0, v0 = ref.q[1], (ref.q[1] - ref.q[0]) / h
    sim = AddSimulatedRobot(b, sim_spec, sim_model, plant, step=sim_h, q0=q0, v0=v0,
                            meshcat=meshcat, render_box=render_box, camera=camera,
                            drake_time_step=DRAKE_TIME_STEP, terrain=sim_terr)
    if pushes is not None:
        from .common import AddPushes

        AddPushes(b, sim, model.nq, *pushes)
    b.Connect(sim.state_port, ctrl.state_port)
    if cfg.impact_threshold is not None:  # measured normal forces (the first nc entries) drive eq. 38
        from pydrake.systems.primitives import MatrixGain

        normal = b.AddSystem(MatrixGain(np.eye(model.nc, sim.force_port.size())))
        b.Connect(sim.force_port, normal.get_input_port())
        b.Connect(normal.get_output_port(), ctrl.contact_forces_port)
    b.Connect(ctrl.control_port, sim.command_port)
    log_h = sim_h if plant == "lcp" else 0.005
    slog = add_logger(b, sim.state_port, log_h)
    dlog = add_logger(b, ctrl.diagnostics_port, h)
    flog = add_logger(b, sim.force_port, log_h)
    diagram = b.Build()
    iz = spec.position_names.index("base_z")
    attitude = tuple(defaults.FALL.get("attitude", ("base_pitch",)))
    unknown = [a for a in attitude if a not in spec.position_names]
    if unknown or not attitude:
        raise ValueError(f"FALL attitude of {robot!r} must name coordinates of {spec.position_names}, got {attitude}")
    ia = [spec.position_names.index(a) for a in attitude]
    z_min, pitch_max = defaults.FALL["height_min"], defaults.FALL["pitch_max"]
    att0 = np.asarray(spec.q_nominal, dtype=float)[ia]

    def default_success(res):
        q = res.x[:, : spec.nq]
        dev = np.abs(q[:, ia] - att0)
        if np.any(dev >= pitch_max):
            worst = attitude[int(np.argmax(dev.max(axis=0)))].removeprefix("base_")
            return False, f"fell: |{worst} - nominal| >= {pitch_max} rad"
        if np.any(q[:, iz] <= z_min):
            return False, f"fell: base height <= {z_min} m"
        s = res.summary(ref, h * 1e3)
        prog, ref_prog = s["tracking"]["x_progress_m"], s["tracking"]["reference_x_progress_m"]
        if abs(ref_prog) > 1e-6 and abs(prog - ref_prog) > progress_tol * abs(ref_prog):
            return False, (f"forward progress {prog:.3f} m vs reference {ref_prog:.3f} m "
                           f"(> {100 * progress_tol:g} % off)")
        if s["tracking"]["q_rms"] > q_rms_max:
            return False, f"q_rms {s['tracking']['q_rms']:.3f} > {q_rms_max}"
        return True, ""

    judge = default_success if success is None else (lambda res: success(res, ref))
    return Scenario(name, plant, diagram, ctrl, slog, dlog, flog, sim.visualizer, meshcat, ref, judge,
                    extra={"initial_plant_state": sim.initial_state})
