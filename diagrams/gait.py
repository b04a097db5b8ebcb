"""Tracking scenarios: a robot tracking a reference (a shipped one or the user's own) under CI-MPC.

One builder for every robot; what differs per robot (controller settings,
simulator sub-steps, what counts as a fall, the forward coordinate, the view)
is the typed :class:`~cimpc_drake.robots.spec.RobotDefaults` of its spec
(``spec.defaults``).  A user's robot registered with
:func:`cimpc_drake.robots.register_robot` runs through the same builder:

    spec = register_robot(RobotSpec(name="my_robot", model_file="/abs/path/robot.sdf", ...,
                                    defaults=RobotDefaults(...)))
    sc = build_gait(robot=spec, reference=my_reference, name="my-robot-walk", plant="drake")
    res = run_scenario(sc, 2.0)
"""

from __future__ import annotations

import copy

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.planning.reference import Reference
from cimpc_drake.robots import RobotSpec, get_robot
from cimpc_drake.systems.cimpc_controller import AddCiMpcController

from .common import AddSimulatedRobot, Scenario, add_logger, simulator_step

__all__ = ["build_gait", "fall_check", "DRAKE_TIME_STEP"]

DRAKE_TIME_STEP = 1e-3  # s


def fall_check(spec: RobotSpec, reference: Reference | None = None):
    """(q, t=None) -> reason or "" from the robot's :class:`~cimpc_drake.robots.spec.FallCriterion`
    (coordinates by name).

    Without ``reference`` (or ``t``): base height at or below ``height_min``, or an attitude
    coordinate ``attitude_max`` or more away from its nominal value.  With ``reference`` and
    the sample times ``t`` (s; row i of ``q`` is at reference index 1 + round(t_i / h), as in
    :func:`build_gait`): the height more than ``height_drop`` below the reference's at the
    same time, or an attitude ``attitude_max`` or more away from the reference's, with the
    absolute floor min(``height_min``, half the reference's lowest height) as a safety net.
    """
    fall = spec.defaults.fall if spec.defaults is not None else None
    if fall is None:
        return lambda q, t=None: ""
    iz = spec.index(fall.height)
    ia = [spec.index(a) for a in fall.attitude]
    q_nom = np.asarray(spec.q_nominal, dtype=float)
    att0 = q_nom[ia]
    drop = fall.height_drop if fall.height_drop is not None else max(q_nom[iz] - fall.height_min, 1e-3)
    floor = fall.height_min
    if reference is not None:
        floor = min(fall.height_min, 0.5 * float(np.min(reference.q[:, iz])))

    def check(q, t=None) -> str:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        relative = reference is not None and t is not None
        if relative:
            qref = reference.q_at(np.round(np.asarray(t, dtype=float) / reference.h).astype(np.int64) + 1)
        if ia:
            dev = np.abs(q[:, ia] - (qref[:, ia] if relative else att0))
            if np.any(dev >= fall.attitude_max):
                worst = fall.attitude[int(np.argmax(dev.max(axis=0)))].removeprefix("base_")
                what = "reference" if relative else "nominal"
                return f"fell: |{worst} - {what}| >= {fall.attitude_max} rad"
        if relative and np.any(q[:, iz] < qref[:, iz] - drop):
            return f"fell: base height more than {drop:.3g} m below the reference's"
        if np.any(q[:, iz] <= floor):
            return f"fell: base height <= {floor:.3g} m"
        return ""

    return check


def build_gait(*, robot, reference, name: str, plant: str = "lcp", meshcat=None, config=None,
               substeps: int | None = None, q_rms_max: float = 0.05, render_box=None,
               progress_tol: float = 0.2, camera=None, terrain=None, success=None,
               controller_name: str = "cimpc_controller", q0=None, v0=None, plant_spec=None, plant_terrain=None,
               pushes=None, start_knot: int = 0) -> Scenario:
    """Build a diagram of ``robot`` tracking ``reference`` with CI-MPC.

    Args:
        robot: registry name or a :class:`~cimpc_drake.robots.RobotSpec` (with ``defaults``).
        reference: name of a shipped reference (``cimpc reference list``) or a
            :class:`~cimpc_drake.planning.Reference` made for the robot.
        name: the scenario's name.
        plant: ``"lcp"`` (LcpSimulator at h / substeps) or ``"drake"`` (MultibodyPlant, SAP, 1 ms).
        meshcat: a Meshcat instance (None: no visualiser).
        config: :class:`~cimpc_drake.planning.config.CiMpcConfig` (default: ``spec.defaults.controller``).
        substeps: LcpSimulator steps per reference step (None: ``spec.defaults.substeps``); the
            paper's sampling-rate study (§V-A) runs 5 and 10.
        q_rms_max: the tracking bound of the success criterion.
        render_box: 2-D view (planar robots; None: ``spec.defaults.render_box``); camera:
            (eye, target) of the 3-D view (None: ``spec.defaults.camera`` or a view of the base).
        progress_tol: allowed relative deviation of the forward progress from the reference's.
        terrain: zero-argument callable returning the Terrain seen by the planner's model,
            the simulated plant (either kind) and the Meshcat view (None: the robot's).
        success: callable(result, reference) -> (bool, reason) replacing the default criterion.
        controller_name: the controller system's name in the diagram.
        q0, v0: the simulated robot's initial state (None: the reference's first knot; v0 None
            with q0 given: at rest).
        plant_spec: the simulated robot's description when it differs from the planner's
            (e.g. an unmodelled payload; None: the planner's).
        plant_terrain: zero-argument callable returning the Terrain of the simulated plant
            and the view only (the planner keeps ``terrain``; None: the same as the planner's).
        pushes: (times, impulses (k, nq)) generalised impulses on the simulated robot (None: none).
        start_knot: a periodic reference is tracked from this knot (phase-shifted,
            :func:`cimpc_drake.planning.startup.phase_shifted`; the scenario's reference is the
            shifted one), e.g. the knot nearest a perturbed start (issue 20).
    With ``impact_threshold`` set in the controller settings the measured normal contact
    forces feed the contact-height heuristic (eq. 38).
    Default success: no fall (``spec.defaults.fall``), forward progress along
    ``spec.defaults.forward`` within ``progress_tol`` of the reference's, q_rms <= ``q_rms_max``.
    """
    if not (np.isfinite(progress_tol) and progress_tol > 0):
        raise ValueError(f"progress_tol must be positive, got {progress_tol!r}")
    spec = robot if isinstance(robot, RobotSpec) else get_robot(robot)
    defaults = spec.defaults
    if defaults is None and (config is None or substeps is None):
        raise ValueError(f"robot: {spec.name!r} has no defaults (RobotSpec.defaults); give config and substeps")
    if isinstance(reference, Reference):
        ref = reference
    elif isinstance(reference, str):
        from cimpc_drake.tasks import load_reference

        ref = load_reference(reference)
    else:
        raise TypeError(f"reference must be a Reference or a shipped reference name, got {type(reference).__name__}")
    if ref.robot != spec.name:
        raise ValueError(f"reference: made for {ref.robot!r}, not {spec.name!r}")
    if start_knot:
        from cimpc_drake.planning.startup import phase_shifted

        ref = phase_shifted(ref, start_knot)
    cfg = config if config is not None else copy.deepcopy(defaults.controller)
    h = ref.h
    terr = None if terrain is None else terrain()
    model = PlantContactModel.from_spec(spec, terrain=terr)
    b = DiagramBuilder()
    ctrl = AddCiMpcController(b, model, ref, cfg, name=controller_name)
    sim_h = simulator_step(h, substeps, None if defaults is None else defaults.substeps)
    if render_box is None:
        render_box = (-1.5, 1.5, -0.2, 1.6) if defaults is None else defaults.render_box
    if camera is None and defaults is not None:
        camera = defaults.camera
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
    if cfg.impact_threshold is not None:  # measured normal forces (N, per contact) drive eq. 38
        b.Connect(sim.force_port, ctrl.contact_forces_port)
    b.Connect(ctrl.control_port, sim.command_port)
    log_h = sim_h if plant == "lcp" else 0.005
    slog = add_logger(b, sim.state_port, log_h)
    dlog = add_logger(b, ctrl.diagnostics_port, h)
    flog = add_logger(b, sim.force_port, log_h)
    diagram = b.Build()
    fell = fall_check(spec, ref)

    def default_success(res):
        why = fell(res.x[:, : spec.nq], res.t)
        if why:
            return False, why
        s = res.summary(ref, h * 1e3)
        prog, ref_prog = s["tracking"]["x_progress_m"], s["tracking"]["reference_x_progress_m"]
        if prog is not None and abs(ref_prog) > 1e-6 and abs(prog - ref_prog) > progress_tol * abs(ref_prog):
            return False, (f"forward progress {prog:.3f} m vs reference {ref_prog:.3f} m "
                           f"(> {100 * progress_tol:g} % off)")
        if s["tracking"]["q_rms"] > q_rms_max:
            return False, f"q_rms {s['tracking']['q_rms']:.3f} > {q_rms_max}"
        return True, ""

    judge = default_success if success is None else (lambda res: success(res, ref))
    forward = None if defaults is None or defaults.forward is None else spec.index(defaults.forward)
    return Scenario(name, plant, diagram, ctrl, slog, dlog, flog, sim.visualizer, meshcat, ref, judge,
                    extra={"initial_plant_state": sim.initial_state}, spec=spec, forward_index=forward)
