"""Scenarios of the baseline controllers (issue 17): the same robots, plants and pushes with a
baseline in place of CI-MPC. :data:`BASELINES` maps (scenario, controller) to a builder with the
scenario builders' keywords (plant, meshcat, config, substeps) and the experiments' hooks
(plant_terrain, q0, v0, pushes, plant_spec). The Go1 point-foot convex MPC
(:func:`build_go1_point_foot_convex_mpc`) has no CI-MPC scenario to stand in for yet."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from cimpc_drake.baselines.registry import CONTROLLERS as CONTROLLER_NAMES
from cimpc_drake.planning import Reference

from .common import ImpulseSchedule, Scenario, add_logger

__all__ = ["BASELINES", "CONTROLLERS", "baseline_builder", "build_pendulum_miqp", "build_hopper_raibert",
           "build_hopper_forward_raibert", "build_hopper3d_raibert", "build_biped_pratt",
           "build_go1_point_foot_convex_mpc", "hopper_fall", "PENDULUM_PUSH_STEPS", "PENDULUM_PUSH_TORQUES",
           "PENDULUM_STEPS", "HOPPER_FALL", "HOPS"]

# the reference code's push schedule: torques added to u at these steps of a 380-step run
PENDULUM_PUSH_STEPS = (20, 120, 160, 260, 320)
PENDULUM_PUSH_TORQUES = (-15.5, 15.5, 15.5, -11.5, -10.5)
PENDULUM_STEPS = 380

# the hopper scenarios' settings (as the CI-MPC hopper scenarios): reference step, LcpSimulator
# sub-steps per step, and the fall limits (base height, |pitch|)
HOPPER_TIME_STEP = 0.01
HOPPER_SUBSTEPS = 5
HOPPER_FALL = (0.2, 0.5)
HOPS = 9  # the Raibert controller's diagnostics entry counting lift-offs


def build_pendulum_miqp(*, plant: str = "pwa", meshcat=None, config=None, substeps=None,
                        push_steps=PENDULUM_PUSH_STEPS, push_torques=PENDULUM_PUSH_TORQUES,
                        params=None, x0=(0.0, 0.0), settle_tol=(0.01, 0.05)) -> Scenario:
    """Table I's MIQP policy: the pendulum between stiff walls (PWA model) under hybrid MPC by
    MIQP, torque pushes at ``push_steps``. ``plant`` and ``substeps`` do not apply (the plant is the
    PWA map itself); ``meshcat`` is not supported (no geometry).

    Success: |θ| never beyond the modelled range, and before each later push and at the end
    |θ| < settle_tol[0] rad and |θ̇| < settle_tol[1] rad/s (regulated back to upright).
    """
    from cimpc_drake.baselines.miqp_controller import AddMiqpController, MiqpConfig, PwaPendulumSimulator
    from cimpc_drake.baselines.pwa_pendulum import PendulumWallsParams, PwaPendulum

    if len(push_steps) != len(push_torques):
        raise ValueError(f"push_steps and push_torques must have the same length, got {len(push_steps)} "
                         f"and {len(push_torques)}")
    if meshcat is not None:
        raise ValueError("the MIQP pendulum is a PWA map without geometry: --record and --live do not apply")
    params = PendulumWallsParams() if params is None else params
    cfg = MiqpConfig() if config is None else config
    dt = params.dt
    b = DiagramBuilder()
    sim = b.AddSystem(PwaPendulumSimulator(PwaPendulum(params), x0))
    ctrl = AddMiqpController(b, params, cfg)
    b.Connect(sim.state_port, ctrl.state_port)
    b.Connect(ctrl.control_port, sim.u_port)
    if len(push_steps):
        pushes = b.AddSystem(ImpulseSchedule(1, np.asarray(push_steps) * dt, np.asarray(push_torques, float), dt))
        b.Connect(pushes.get_output_port(), sim.disturbance_port)
    slog = add_logger(b, sim.state_port, dt)
    dlog = add_logger(b, ctrl.diagnostics_port, dt)
    flog = add_logger(b, sim.contact_forces_port, dt)
    diagram = b.Build()
    ref = Reference.constant("pendulum_walls", [0.0], PENDULUM_STEPS, dt, 1, 2, 0)
    theta_max = params.theta_max

    def success(res):
        th, thd = res.x[:, 0], res.x[:, 1]
        if not np.all(np.isfinite(res.x)) or np.any(np.abs(th) > theta_max):
            return False, f"|theta| left the modelled range ({theta_max} rad)"
        steps = np.round(res.t / dt).astype(int)
        checks = [s for s in push_steps[1:] if s <= steps[-1]] + [int(steps[-1])]
        for s in checks:
            k = int(np.searchsorted(steps, s))
            k = min(k, len(th) - 1)
            if abs(th[k]) >= settle_tol[0] or abs(thd[k]) >= settle_tol[1]:
                return False, (f"not back upright at step {s} (theta {th[k]:.4f} rad, "
                               f"theta_dot {thd[k]:.4f} rad/s)")
        return True, ""

    return Scenario("pendulum-walls-miqp", "pwa", diagram, ctrl, slog, dlog, flog, None, None, ref, success,
                    extra={"push_steps": tuple(push_steps), "push_torques": tuple(push_torques)})


#: (scenario, controller) -> builder
BASELINES = {
    ("pushbot-push", "miqp"): build_pendulum_miqp,
}

#: the controller names (cimpc_drake.baselines.registry); BASELINES says which scenario offers which
CONTROLLERS = tuple(CONTROLLER_NAMES)


def baseline_builder(scenario: str, controller: str):
    """The builder of ``scenario`` under the baseline ``controller``; ValueError when not offered."""
    try:
        return BASELINES[(scenario, controller)]
    except KeyError:
        offered = sorted(f"{s} --controller {c}" for s, c in BASELINES)
        raise ValueError(f"controller {controller!r} is not offered for scenario {scenario!r}; offered: "
                         f"{'; '.join(offered)}") from None


def build_hopper_raibert(*, plant: str = "lcp", meshcat=None, config=None, substeps=None, terrain=None,
                         name: str = "hopper-raibert", min_hops: int = 0, x0: float = 0.0, plant_terrain=None,
                         q0=None, v0=None, pushes=None, plant_spec=None, reference: str | None = None,
                         **_unused) -> Scenario:
    """The planar hopper under Raibert's controller (Table II) on ``terrain`` (a zero-argument
    callable returning a Terrain; None: flat), the LcpSimulator or Drake's MultibodyPlant.
    ``reference``: the shipped CI-MPC reference the scenario stands in for (the experiments compare
    the forward progress with it; None: standing in place).
    The experiments' hooks: ``plant_terrain`` (a synonym of ``terrain``: the controller knows no
    terrain), ``q0``/``v0`` (start; None: nominal, dropped from 5 cm), ``pushes`` (times,
    impulses (k, 4)), ``plant_spec`` (the simulated description).

    Success: no fall (the hopper's FALL limits) and at least ``min_hops`` lift-offs.
    """
    from cimpc_drake.baselines.raibert import AddRaibertHopperController, RaibertConfig
    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.robots import get_robot

    from .common import AddSimulatedRobot, simulator_step

    spec = get_robot("hopper")
    if config is not None and not isinstance(config, RaibertConfig):
        raise TypeError(f"config must be RaibertConfig for the Raibert controller, got {type(config).__name__}")
    cfg = RaibertConfig() if config is None else config
    terrain = plant_terrain if plant_terrain is not None else terrain
    terr = None if terrain is None else terrain()
    model = PlantContactModel.from_spec(spec if plant_spec is None else plant_spec, terrain=terr)
    h = HOPPER_TIME_STEP
    sim_h = simulator_step(h, substeps, HOPPER_SUBSTEPS)
    q_given = q0
    q0 = np.array(spec.q_nominal, float)
    q0[0] = x0
    if terr is not None:
        q0[1] += float(np.ravel(terr.surface("ground").height(np.array([x0])))[0])  # start on the ground
    q0[1] += 0.05  # dropped from 5 cm
    q_start = q0 if q_given is None else np.asarray(q_given, float)
    b = DiagramBuilder()
    ctrl = AddRaibertHopperController(b, cfg)
    sim = AddSimulatedRobot(b, spec if plant_spec is None else plant_spec, model, plant, step=sim_h, q0=q_start,
                            v0=v0, meshcat=meshcat, render_box=(-1.0, 3.0, -0.2, 1.4), drake_time_step=1e-3,
                            terrain=terr)
    if pushes is not None:
        from .common import AddPushes

        AddPushes(b, sim, model.nq, *pushes)
    b.Connect(sim.state_port, ctrl.state_port)
    b.Connect(ctrl.control_port, sim.command_port)
    log_h = sim_h if plant == "lcp" else 0.005
    slog = add_logger(b, sim.state_port, log_h)
    dlog = add_logger(b, ctrl.diagnostics_port, cfg.period)
    flog = add_logger(b, sim.force_port, log_h)
    diagram = b.Build()
    if reference is None:
        ref = Reference.constant("hopper", spec.q_nominal, 100, h, model.nu, model.nc, model.friction_directions)
    else:
        from cimpc_drake.tasks import load_reference

        ref = load_reference(reference)
    z_min, pitch_max = HOPPER_FALL

    def success(res):
        ok, why, _ = hopper_fall(res.x, z_min, pitch_max)
        if not ok:
            return False, why
        hops = int(res.diagnostics[-1, HOPS]) if len(res.diagnostics) else 0
        if hops < min_hops:
            return False, f"{hops} hops < {min_hops}"
        return True, ""

    return Scenario(name, plant, diagram, ctrl, slog, dlog, flog, sim.visualizer, meshcat, ref, success,
                    extra={"initial_plant_state": sim.initial_state})


def hopper_fall(x, z_min: float, pitch_max: float):
    """(no fall, reason, index of the first fall sample or None) of logged hopper states."""
    q = np.asarray(x)[:, :4]
    bad = (np.abs(q[:, 2]) >= pitch_max) | (q[:, 1] <= z_min) | ~np.all(np.isfinite(q), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        return False, f"fell at sample {k}: z {q[k, 1]:.3f} m, pitch {q[k, 2]:.3f} rad", k
    return True, "", None


BASELINES[("hopper-in-place", "raibert")] = build_hopper_raibert
def build_hopper_forward_raibert(*, config=None, **kw) -> Scenario:
    """hopper-forward's speed (0.1 m per 0.92 s hop) under Raibert's controller."""
    kw.setdefault("reference", "hopper_forward")
    return build_hopper_raibert(config=config or _forward_raibert(), name="hopper-forward-raibert", **kw)


BASELINES[("hopper-forward", "raibert")] = build_hopper_forward_raibert


def _forward_raibert():
    from cimpc_drake.baselines.raibert import RaibertConfig

    return RaibertConfig(forward_speed=0.1 / 0.92)  # the hopper-forward reference's average speed



def _counting_scenario(b, name: str, plant: str, spec, sim, ctrl, period: float, sim_h: float, meshcat,
                       reference: str, counter: int, what: str, minimum: int) -> Scenario:
    """Log, build and return a baseline's Scenario (its ports already connected): success = no
    fall (the robot's fall criterion) and diagnostics entry ``counter`` (``what``: steps, hops)
    at least ``minimum``; ``reference`` is CI-MPC's motion its progress is compared with."""
    from cimpc_drake.tasks import load_reference

    from .gait import fall_check

    log_h = sim_h if plant == "lcp" else 0.005
    slog = add_logger(b, sim.state_port, log_h)
    dlog = add_logger(b, ctrl.diagnostics_port, period)
    flog = add_logger(b, sim.force_port, log_h)
    diagram = b.Build()
    ref = load_reference(reference)
    fell = fall_check(spec)

    def success(res):
        why = fell(res.x[:, : spec.nq])
        if why:
            return False, why
        count = int(res.diagnostics[-1, counter]) if len(res.diagnostics) else 0
        if count < minimum:
            return False, f"{count} {what} < {minimum}"
        return True, ""

    return Scenario(name, plant, diagram, ctrl, slog, dlog, flog, sim.visualizer, meshcat, ref, success,
                    extra={"initial_plant_state": sim.initial_state}, spec=spec, forward_index=0)


# ----------------------------------------------------------------------------- Pratt walking (Table III)
BIPED_SUBSTEPS = 5  # LcpSimulator steps per 0.016 s (the biped scenario's setting): 3.2 ms


def _biped_start(spec, terr, q0, v0):
    """The biped at rest on both feet (q_nominal) on ``terr``'s ground under the feet, or ``q0``."""
    if q0 is not None:
        return np.asarray(q0, float), (None if v0 is None else np.asarray(v0, float))
    q = np.array(spec.q_nominal, float)
    if terr is not None:
        q[1] += max(0.0, float(np.max(terr.surface("ground").height(np.array([q[0] - 0.06, q[0] + 0.18])))))
    return q, None


def build_biped_pratt(*, plant: str = "lcp", meshcat=None, config=None, substeps=None, terrain=None,
                      plant_terrain=None, q0=None, v0=None, pushes=None, plant_spec=None,
                      name: str = "biped-walk-pratt", min_steps: int = 0, **_unused) -> Scenario:
    """The planar biped under Pratt's walking state machine (Table III) on ``terrain`` (a
    zero-argument callable returning a Terrain; None: flat; ``plant_terrain`` is a synonym, the
    experiments' hook: the controller knows no terrain), the LcpSimulator (3.2 ms) or Drake's
    MultibodyPlant. ``q0``/``v0``: start (None: q_nominal at rest); ``pushes``: (times,
    impulses (k, 9)); ``plant_spec``: the simulated description.

    Success: no fall (the biped's fall criterion: hip below 0.386 m, |pitch| ≥ 0.5 rad) and at
    least ``min_steps`` touchdowns.
    """
    from cimpc_drake.baselines.pratt import STEPS, AddPrattWalkingController, PrattConfig
    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.robots import get_robot

    from .common import AddPushes, AddSimulatedRobot, simulator_step

    spec = get_robot("biped")
    if config is not None and not isinstance(config, PrattConfig):
        raise TypeError(f"config must be PrattConfig for the Pratt controller, got {type(config).__name__}")
    cfg = PrattConfig() if config is None else config
    make_terrain = plant_terrain if plant_terrain is not None else terrain
    terr = None if make_terrain is None else make_terrain()
    sim_spec = spec if plant_spec is None else plant_spec
    model = PlantContactModel.from_spec(sim_spec, terrain=terr)
    h = spec.defaults.time_step
    sim_h = simulator_step(h, substeps, BIPED_SUBSTEPS)
    q_start, v_start = _biped_start(spec, terr, q0, v0)
    b = DiagramBuilder()
    ctrl = AddPrattWalkingController(b, cfg)
    sim = AddSimulatedRobot(b, sim_spec, model, plant, step=sim_h, q0=q_start, v0=v_start, meshcat=meshcat,
                            render_box=spec.defaults.render_box, drake_time_step=1e-3, terrain=terr)
    if pushes is not None:
        AddPushes(b, sim, model.nq, *pushes)
    b.Connect(sim.state_port, ctrl.state_port)
    b.Connect(sim.force_port, ctrl.contact_forces_port)
    b.Connect(ctrl.control_port, sim.command_port)
    # CI-MPC's walk: the experiments compare the progress with it
    return _counting_scenario(b, name, plant, spec, sim, ctrl, cfg.period, sim_h, meshcat, "biped_walk",
                              STEPS, "steps", min_steps)


BASELINES[("biped-walk", "pratt")] = build_biped_pratt


# ----------------------------------------------------------------------------- 3-D Raibert hopping (Table II)
def build_hopper3d_raibert(*, plant: str = "lcp", meshcat=None, config=None, substeps=None, terrain=None,
                           plant_terrain=None, q0=None, v0=None, pushes=None, plant_spec=None,
                           name: str = "hopper3d-raibert", min_hops: int = 0, **_unused) -> Scenario:
    """The 3-D hopper under Raibert's controller (Table II) on ``terrain`` (zero-argument callable
    returning a Terrain; None: flat; ``plant_terrain`` a synonym: the controller knows no terrain),
    the LcpSimulator (2 ms) or Drake's MultibodyPlant; default config: hopper3d-forward's speed
    (0.1 m per 0.92 s hop) along x. Start: nominal dropped from 5 cm (or ``q0``/``v0``).

    Success: no fall (base height 0.2 m above the ground under it at the start, |pitch| or
    |roll| ≥ 0.5 rad) and at least ``min_hops`` lift-offs.
    """
    from cimpc_drake.baselines.raibert3d import HOPS as HOPS3D
    from cimpc_drake.baselines.raibert3d import AddRaibert3dHopperController, Raibert3dConfig
    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.robots import get_robot

    from .common import AddPushes, AddSimulatedRobot, simulator_step

    spec = get_robot("hopper3d")
    if config is not None and not isinstance(config, Raibert3dConfig):
        raise TypeError(f"config must be Raibert3dConfig for the 3-D Raibert controller, got {type(config).__name__}")
    cfg = Raibert3dConfig(forward_speed=0.1 / 0.92) if config is None else config
    make_terrain = plant_terrain if plant_terrain is not None else terrain
    terr = None if make_terrain is None else make_terrain()
    sim_spec = spec if plant_spec is None else plant_spec
    model = PlantContactModel.from_spec(sim_spec, terrain=terr)
    h = spec.defaults.time_step
    sim_h = simulator_step(h, substeps, spec.defaults.substeps)
    if q0 is None:
        q0 = np.array(spec.q_nominal, float)
        if terr is not None:
            q0[2] += max(0.0, float(np.ravel(terr.surface("ground").height(np.array([q0[0]])))[0]))
        q0[2] += 0.05
    b = DiagramBuilder()
    ctrl = AddRaibert3dHopperController(b, cfg)
    sim = AddSimulatedRobot(b, sim_spec, model, plant, step=sim_h, q0=q0, v0=v0, meshcat=meshcat,
                            render_box=spec.defaults.render_box, drake_time_step=1e-3, terrain=terr)
    if pushes is not None:
        AddPushes(b, sim, model.nq, *pushes)
    b.Connect(sim.state_port, ctrl.state_port)
    b.Connect(ctrl.control_port, sim.command_port)
    # CI-MPC's hop: progress is compared with it
    return _counting_scenario(b, name, plant, spec, sim, ctrl, cfg.period, sim_h, meshcat, "hopper3d_forward",
                              HOPS3D, "hops", min_hops)


BASELINES[("hopper3d-forward", "raibert")] = build_hopper3d_raibert


# ----------------------------------------------------------------------------- convex MPC, Go1 point feet
GO1_POINT_FOOT_STEP = 0.005  # LcpSimulator step of the point-foot Go1 (the convex MPC's servo period)


def build_go1_point_foot_convex_mpc(*, plant: str = "lcp", meshcat=None, config=None, substeps=None,
                                    reference: str = "go1_trot", terrain: str = "flat", q0=None, v0=None,
                                    pushes=None, name: str = "go1-point-foot-trot-convex-mpc",
                                    max_drift: float | None = 0.15, **_unused) -> Scenario:
    """The Go1's point-foot model (LcpSimulator at 5 ms, or ``substeps`` per reference step) under
    convex MPC (Di Carlo et al. 2018) on the contact schedule of ``reference`` (default go1_trot,
    trot in place). ``plant`` must be "lcp": the point-foot model is no MultibodyPlant (the full Go1
    needs the low-level force controller of issue 13). ``meshcat`` is not supported (no geometry).
    ``terrain``: a name of :data:`cimpc_drake.robots.go1_point_foot.TERRAINS` (the simulated ground;
    the MPC knows none). ``q0``/``v0``: start (None: the reference's knot 1); ``pushes``: (times,
    impulses (k, 18)).

    Success: no fall — the body CoM more than 0.1 m below the reference's, or |pitch|, |roll|
    beyond 0.5 rad of it — and the body within ``max_drift`` m of the reference horizontally
    (None: no drift limit, e.g. after a push).
    """
    from cimpc_drake.baselines.convex_mpc import AddConvexMpcController, ConvexMpcConfig
    from cimpc_drake.robots import go1_point_foot
    from cimpc_drake.systems import AddLcpSimulator
    from cimpc_drake.tasks import load_reference

    from .common import AddPushes, SimulatedRobot

    if plant != "lcp":
        raise ValueError(f"plant must be 'lcp' for the Go1 point-foot model (no MultibodyPlant of it), got {plant!r}")
    if meshcat is not None:
        raise ValueError("the Go1 point-foot model has no geometry: --record and --live do not apply")
    if config is not None and not isinstance(config, ConvexMpcConfig):
        raise TypeError(f"config must be ConvexMpcConfig for convex MPC, got {type(config).__name__}")
    cfg = ConvexMpcConfig() if config is None else config
    ref = load_reference(reference)
    model = go1_point_foot.make_model(terrain)
    step = GO1_POINT_FOOT_STEP if substeps is None else ref.h / int(substeps)
    if q0 is None:
        q0, v0 = ref.q[1], (ref.q[1] - ref.q[0]) / ref.h
    b = DiagramBuilder()
    sim = AddLcpSimulator(b, model, step, q0=q0, v0=v0)
    ctrl = AddConvexMpcController(b, ref, go1_point_foot.go1_params().params, cfg)
    if pushes is not None:
        AddPushes(b, SimulatedRobot("lcp", sim.state_port, sim.normal_forces_port, sim.u_port, step, None, None,
                                    impulse_port=sim.impulse_port), model.nq, *pushes)
    b.Connect(sim.state_port, ctrl.state_port)
    b.Connect(ctrl.control_port, sim.u_port)
    slog = add_logger(b, sim.state_port, step)
    dlog = add_logger(b, ctrl.diagnostics_port, cfg.period)
    flog = add_logger(b, sim.normal_forces_port, step)
    diagram = b.Build()

    def success(res):
        q = res.x[:, :18]
        qr = ref.q_at(np.round(res.t / ref.h).astype(np.int64) + 1)
        bad = ((q[:, 2] < qr[:, 2] - 0.1) | (np.abs(q[:, 4] - qr[:, 4]) > 0.5) | (np.abs(q[:, 5] - qr[:, 5]) > 0.5)
               | ~np.all(np.isfinite(q), axis=1))
        if bad.any():
            k = int(np.argmax(bad))
            return False, f"fell at t = {res.t[k]:.2f} s (CoM z {q[k, 2]:.3f} m, pitch {q[k, 4]:.2f}, roll {q[k, 5]:.2f})"
        drift = np.hypot(*(q[:, :2] - qr[:, :2]).T).max()
        if max_drift is not None and drift > max_drift:
            return False, f"drifted {drift:.3f} m from the reference (> {max_drift} m)"
        return True, ""

    return Scenario(name, "lcp", diagram, ctrl, slog, dlog, flog, None, None, ref, success, forward_index=0)


# ----------------------------------------------------------------------------- convex MPC, full Go1
def _convex_mpc_factory(config):
    """A ``controller_factory`` for :func:`diagrams.go1.build_go1`: the convex MPC planner
    (:class:`~cimpc_drake.baselines.convex_mpc_plan.ConvexMpcPlanner`) in CI-MPC's place."""
    from cimpc_drake.baselines.convex_mpc_plan import AddConvexMpcPlanner
    from cimpc_drake.robots.go1_point_foot import go1_params

    def factory(builder, model, reference, _cfg):
        return AddConvexMpcPlanner(builder, model, reference, go1_params().params, config)

    return factory


def _convex_mpc_config(config):
    from cimpc_drake.baselines.convex_mpc import ConvexMpcConfig

    if config is not None and not isinstance(config, ConvexMpcConfig):
        raise TypeError(f"config must be ConvexMpcConfig for convex MPC, got {type(config).__name__}")
    return ConvexMpcConfig(angular_model="rigid_body") if config is None else config


def build_go1_convex_mpc(*, motion: str = "go1_trot", name: str = "go1-trot-convex-mpc", plant: str = "drake",
                         meshcat=None, config=None, substeps=None, estimator: str | None = None, latency=None,
                         pushes=None, duration: float = 20.0, **kw) -> Scenario:
    """The Go1 closed loop of :func:`diagrams.go1.build_go1` (full Drake Go1, sensors, Kalman filter
    at 1 kHz, ``estimator="off"``: the true state; the 1 kHz force controller) with convex MPC
    (Di Carlo et al. 2018; ``ConvexMpcConfig``, default 40 Hz) planning in CI-MPC's place on the
    fixed contact schedule of ``motion``. ``plant="lcp"``: the point-foot LcpSimulator, the plan's
    forces applied directly (as CI-MPC's lcp plant). Success: :func:`diagrams.go1.go1_checks`."""
    from .go1 import build_go1

    cfg = _convex_mpc_config(config)
    return build_go1(motion=motion, name=name, plant=plant, meshcat=meshcat, config=cfg, substeps=substeps,
                     estimator=estimator, latency=latency, pushes=pushes, duration=duration,
                     controller_factory=_convex_mpc_factory(cfg), **kw)


def build_go1_trot_convex_mpc(*, plant: str = "drake", meshcat=None, substeps=None, config=None,
                              estimator: str | None = None, latency=None, push_size: float = 3.0,
                              pushes=None) -> Scenario:
    """go1-trot (20 s, pushed sideways and forward in turn, 3 N·s each, every 2 s from 2 s on) under
    convex MPC on go1_trot's contact schedule (``pushes``: (times, impulses (k, 3) N·s) in place of
    that schedule, as the experiments give them). ``plant="lcp"``: the point-foot model under the
    point-foot convex MPC (:func:`build_go1_point_foot_convex_mpc`, its swing feet by PD; the same
    pushes at the body; success: no fall, the drift not limited)."""
    from .go1 import push_schedule

    pushes = push_schedule("trot", size=push_size, duration=20.0) if pushes is None else pushes
    if plant == "lcp":
        return _point_foot_go1(config, substeps, meshcat, estimator, latency, pushes, "go1_trot")
    return build_go1_convex_mpc(motion="go1_trot", name="go1-trot-convex-mpc", plant=plant, meshcat=meshcat,
                                config=config, substeps=substeps, estimator=estimator, latency=latency,
                                pushes=pushes, duration=20.0)


def build_go1_stand_convex_mpc(*, plant: str = "drake", meshcat=None, substeps=None, config=None,
                               estimator: str | None = None, latency=None, push_size: float = 3.0,
                               pushes=None) -> Scenario:
    """go1-stand (10 s, pushed forward, backward, left, right at 2, 4, 6, 8 s) under convex MPC
    (``plant="lcp"``: as :func:`build_go1_trot_convex_mpc`)."""
    from .go1 import push_schedule

    pushes = push_schedule("stand", size=push_size, duration=10.0) if pushes is None else pushes
    if plant == "lcp":
        return _point_foot_go1(config, substeps, meshcat, estimator, latency, pushes, "go1_stand")
    return build_go1_convex_mpc(motion="go1_stand", name="go1-stand-convex-mpc", plant=plant, meshcat=meshcat,
                                config=config, substeps=substeps, estimator=estimator, latency=latency,
                                pushes=pushes, duration=10.0)


def _point_foot_go1(config, substeps, meshcat, estimator, latency, pushes, reference) -> Scenario:
    """The lcp plant of the Go1 convex-MPC scenarios: the point-foot model and controller."""
    if estimator not in (None, "off"):
        raise ValueError("estimator: the lcp plant is the planner's own point-foot model, without sensors "
                         "or estimator; use --plant drake for --estimator on")
    if latency not in (None, "off", False):
        raise ValueError("latency: the lcp plant applies the planner's forces directly; latency needs --plant drake")
    times, imps = pushes
    J = np.zeros((len(times), 18))
    J[:, :3] = imps  # at the body
    sc = build_go1_point_foot_convex_mpc(plant="lcp", meshcat=meshcat, config=config, substeps=substeps,
                                         reference=reference, pushes=(times, J), max_drift=None,
                                         name=f"{reference.replace('_', '-')}-convex-mpc")
    sc.extra["duration"] = 20.0 if reference == "go1_trot" else 10.0
    return sc


def build_go1_step_convex_mpc(*, plant: str = "drake", meshcat=None, substeps=None, config=None,
                              estimator: str | None = None, latency=None, schedule: str = "go1_trot") -> Scenario:
    """go1-step (the box 0.1 m high at the front feet; success: both front feet end on its top) under
    convex MPC on the fixed contact schedule and swing profile of ``schedule``: ``"go1_trot"`` (the
    default: the trot's footholds, which know no box) or ``"go1_step"`` (the step reference's own,
    which were planned with the box)."""
    from .go1_terrain import build_go1_terrain

    if schedule not in ("go1_trot", "go1_step"):
        raise ValueError(f"schedule must be 'go1_trot' or 'go1_step', got {schedule!r}")
    cfg = _convex_mpc_config(config)
    sc = build_go1_terrain("step", plant=plant, meshcat=meshcat, substeps=substeps, config=cfg,
                           estimator=estimator, latency=latency, heuristic=False,
                           controller_factory=_convex_mpc_step_factory(cfg, schedule))
    sc.extra["schedule"] = schedule
    return sc


def _convex_mpc_step_factory(config, schedule: str):
    """As :func:`_convex_mpc_factory` but planning on the reference ``schedule`` (not the scenario's)."""
    from cimpc_drake.baselines.convex_mpc_plan import AddConvexMpcPlanner
    from cimpc_drake.robots.go1_point_foot import go1_params
    from cimpc_drake.tasks import load_reference

    def factory(builder, model, reference, _cfg):
        return AddConvexMpcPlanner(builder, model, load_reference(schedule), go1_params().params, config)

    return factory


BASELINES[("go1-trot", "convex-mpc")] = build_go1_trot_convex_mpc
BASELINES[("go1-stand", "convex-mpc")] = build_go1_stand_convex_mpc
BASELINES[("go1-step", "convex-mpc")] = build_go1_step_convex_mpc
