"""The Go1 in closed loop (issue 13, paper §V-B / Table V): stand and trot under pushes.

``--plant drake`` (the hardware stand-in, :func:`build_go1`):

    MultibodyPlant (full Go1, SAP, 1 ms, point contact, flat ground)
      → sensors (IMU, encoders, motion capture; :mod:`cimpc_drake.systems.go1_sensors`)
      → Kalman filter at 1 kHz (:mod:`cimpc_drake.systems.legged_estimator`; ``estimator="off"``:
        the plant's true state instead)
      → state map (full state → point-foot state, :func:`AddGo1StateMap`)
      → KnotDifference (the planner's configuration pair from measured configurations)
      → CI-MPC at 100 Hz on the point-foot model (h = 0.05 s)
      → plan (→ ``latency``: delayed by the measured solve time or a fixed delay)
      → low-level force controller at 1 kHz (planned foot forces → joint torques)
      → the plant's actuation.

``--plant lcp``: the point-foot model simulated by the LcpSimulator (5 ms), the controller's
foot forces applied as they are (no sensors, estimator or force controller: the planner's
own model, for fast checks), drawn on the full Go1 through the leg IK.

Pushes: horizontal impulses at the body's centre of mass, spread over ``push_duration``
(0.1 s: a shove, as on the hardware); drawn in the Meshcat recording as a red arrow at the
trunk while they act.
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from cimpc_drake.systems.state_map import AddStateMap

from .common import Scenario, Set3dView, add_logger

__all__ = ["AddGo1StateMap", "go1_leg_data", "build_go1", "build_go1_stand", "build_go1_trot", "Go1Pushes",
           "push_schedule", "go1_checks", "plot_go1", "DRAKE_TIME_STEP", "ESTIMATOR_CHOICES"]

DRAKE_TIME_STEP = 1e-3
ESTIMATOR_CHOICES = ("on", "off")
#: where the estimator's stance flags come from: the plan's contact schedule or its own estimate
CONTACT_CHOICES = ("plan", "estimated")
LOG_PERIOD = 0.005


def AddGo1StateMap(builder, *, name: str = "go1_state_map", com_offset=None):
    """A :class:`~cimpc_drake.systems.state_map.StateMap` from the full Go1 plant state (37, port
    ``plant_state``) to the point-foot planning state (36, port ``point_foot_state``),
    :func:`cimpc_drake.robots.go1_state.point_foot_state` (``com_offset``: the body CoM in the
    trunk frame; None: the shipped Go1's)."""
    from cimpc_drake.robots.go1_state import NX_FULL, NX_POINT_FOOT, _com_offset, point_foot_state

    c = _com_offset(com_offset)
    return AddStateMap(builder, functools.partial(point_foot_state, com_offset=c), NX_FULL, NX_POINT_FOOT,
                       name=name, input_name="plant_state", output_name="point_foot_state")


def go1_leg_data():
    """The Go1's :class:`~cimpc_drake.systems.go1_force_controller.LegData`: the trunk, the four
    foot frames and leg joints of ``robots.go1``, its nominal stand, and the point-foot model's
    foot mass and body coordinate (``robots.go1_point_foot``)."""
    from cimpc_drake.robots import go1
    from cimpc_drake.robots.go1_point_foot import go1_params
    from cimpc_drake.systems.go1_force_controller import LegData

    d = go1_params()
    return LegData("trunk", tuple(f"{leg}_foot" for leg in go1.LEGS), go1.JOINTS, tuple(go1.STAND_JOINTS),
                   d.params.foot_mass, tuple(d.com_offset))


def _full_positions(x_pf):
    """Full-plant (q, v) of a point-foot state for drawing (non-finite: the stand)."""
    from cimpc_drake.robots import go1
    from cimpc_drake.robots.go1_state import full_state

    if not np.all(np.isfinite(x_pf)):
        return np.concatenate([go1.stand_configuration(), np.zeros(18)])
    return full_state(x_pf)[0]


# ----------------------------------------------------------------------------------- options
def push_schedule(kind: str, *, size: float, start: float = 2.0, interval: float = 2.0,
                  duration: float = 20.0):
    """(times, impulses (k, 3) in N·s, world frame) of a scenario's pushes: ``stand`` four
    pushes forward, backward, left, right; ``trot`` alternating lateral and forward pushes
    (left, forward, right, backward, ...) every ``interval`` until ``duration``."""
    if not (isinstance(size, (int, float)) and math.isfinite(size) and size >= 0):
        raise ValueError(f"push_size must be a number of N·s >= 0, got {size!r}")
    if kind == "stand":
        dirs = [(1, 0), (-1, 0), (0, 1), (0, -1)]
    elif kind == "trot":
        dirs = [(0, 1), (1, 0), (0, -1), (-1, 0)]
    else:
        raise ValueError(f"kind must be 'stand' or 'trot', got {kind!r}")
    times, imp = [], []
    t, k = start, 0
    while t < duration - 1e-9 and (kind == "trot" or k < 4):
        d = dirs[k % 4]
        times.append(t)
        imp.append((size * d[0], size * d[1], 0.0))
        t += interval
        k += 1
    return np.array(times), np.array(imp).reshape(-1, 3)


class Go1Pushes(LeafSystem):
    """Horizontal pushes at the body CoM of the full Go1: ``impulses[i]`` (N·s, world) spread
    evenly over [times[i], times[i] + width), as an ExternallyAppliedSpatialForce list for the
    plant's ``applied_spatial_force`` input. With ``meshcat``, a red arrow at the trunk shows
    each push while it acts (recorded with the run)."""

    def __init__(self, plant, body_name: str, com_offset, times, impulses, width: float, *, meshcat=None,
                 path: str = "/pushes"):
        from pydrake.common.value import AbstractValue
        from pydrake.multibody.plant import ExternallyAppliedSpatialForce

        super().__init__()
        self.times = np.asarray(times, dtype=float)
        self.impulses = np.asarray(impulses, dtype=float).reshape(len(self.times), 3)
        if not (math.isfinite(width) and width > 0):
            raise ValueError(f"push_duration must be positive, got {width!r}")
        self.width = float(width)
        self._body = plant.GetBodyByName(body_name)
        self._c = np.asarray(com_offset, dtype=float)
        self._cls = ExternallyAppliedSpatialForce
        self.state_port = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self.force_port = self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), self.CalcForces,
            prerequisites_of_calc={self.time_ticket()})
        self.meshcat, self.path = meshcat, path
        if meshcat is not None and len(self.times):
            from pydrake.geometry import Cylinder, Rgba, Sphere
            from pydrake.math import RigidTransform

            red = Rgba(0.9, 0.1, 0.1, 1.0)
            meshcat.SetObject(f"{path}/arrow/shaft", Cylinder(0.012, 0.3), red)
            meshcat.SetTransform(f"{path}/arrow/shaft", RigidTransform([0.0, 0.0, -0.15]))
            meshcat.SetObject(f"{path}/arrow/tip", Sphere(0.03), red)
            meshcat.SetProperty(path, "visible", False)
            self.DeclarePeriodicPublishEvent(1.0 / 32.0, 0.0, self.Draw)

    def _active(self, t: float):
        return (t >= self.times - 1e-9) & (t < self.times + self.width - 1e-9)

    def _force(self, F):
        from pydrake.multibody.math import SpatialForce

        f = self._cls()
        f.body_index = self._body.index()
        f.p_BoBq_B = self._c
        f.F_Bq_W = SpatialForce(np.zeros(3), F)
        return [f]

    def CalcForces(self, context, output) -> None:
        """The spatial forces of the pushes acting now: impulse / width at the body CoM (zero when none)."""
        hit = self._active(context.get_time())
        if not hit.any():  # no push: the same zero force every step (built once)
            if not hasattr(self, "_zero"):
                self._zero = self._force(np.zeros(3))
            output.set_value(self._zero)
            return
        output.set_value(self._force(self.impulses[hit].sum(axis=0) / self.width))

    def Draw(self, context) -> None:
        """The arrow: pointing along the push, its tip at the trunk (recorded at this time)."""
        from pydrake.math import RigidTransform, RotationMatrix

        t = context.get_time()
        hit = self._active(t)
        mc = self.meshcat
        if not hit.any():
            mc.SetProperty(self.path, "visible", False, time_in_recording=t)
            return
        F = self.impulses[hit].sum(axis=0)
        x = self.state_port.Eval(context)
        from cimpc_drake.robots.go1_state import quaternion_rotation

        p = x[4:7] + quaternion_rotation(x[:4]) @ self._c
        d = F / max(np.linalg.norm(F), 1e-9)
        # the arrow's local −z axis (shaft from the tip) points against the push: z along d
        z = d
        xaxis = np.cross([0.0, 0.0, 1.0], z)
        xaxis = xaxis / np.linalg.norm(xaxis) if np.linalg.norm(xaxis) > 1e-9 else np.array([1.0, 0.0, 0.0])
        R = RotationMatrix(np.column_stack([xaxis, np.cross(z, xaxis), z]))
        mc.SetTransform(self.path, RigidTransform(R, p - 0.12 * d), time_in_recording=t)
        mc.SetProperty(self.path, "visible", True, time_in_recording=t)


class _NonFootContacts(LeafSystem):
    """Number of contacts with the ground that involve a body other than the four feet."""

    def __init__(self, plant, feet):
        from pydrake.common.value import AbstractValue
        from pydrake.multibody.plant import ContactResults

        super().__init__()
        self._feet = {plant.GetBodyByName(f).index() for f in feet}
        self.results_port = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self.DeclareVectorOutputPort("count", 1, self.Calc)

    def Calc(self, context, output) -> None:
        r = self.results_port.Eval(context)
        n = 0
        for i in range(r.num_point_pair_contacts()):
            info = r.point_pair_contact_info(i)
            if info.bodyA_index() not in self._feet and info.bodyB_index() not in self._feet:
                n += 1
        output.SetFromVector([float(n)])


# ----------------------------------------------------------------------------------- checks
def go1_checks(res, ref, *, trot: bool, push_times=(), fall_height: float, end_foot_tol: float = 0.15,
               resume_window: float = 2.0, non_foot_contacts=None) -> tuple[bool, str, dict]:
    """Issue 13's success criteria on a run's true point-foot states ``res.x`` (36 per row).

    No fall: body height above ``fall_height`` (half the nominal), |pitch|, |roll| < 0.5 rad,
    no trunk or knee contact (``non_foot_contacts``: logged counts); trot resumed within
    ``resume_window`` after each push (the last 0.8 s cycle of the window: every foot's height
    within 0.03 m RMS of the reference's and each foot lifting at least half its reference
    swing height); every foot within ``end_foot_tol`` of its reference position at the end.
    Returns (success, reason, figures).
    """
    t, x = res.t, res.x
    q = x[:, :18]
    knots = np.round(t / ref.h).astype(np.int64) + 1
    qref = ref.q_at(knots)
    fig = {}
    fig["min_body_height_m"] = float(q[:, 2].min())
    fig["max_abs_pitch_rad"] = float(np.abs(q[:, 4]).max())
    fig["max_abs_roll_rad"] = float(np.abs(q[:, 5]).max())
    feet_end = np.linalg.norm((q[-1, 6:] - qref[-1, 6:]).reshape(4, 3), axis=1)
    fig["end_foot_error_m"] = float(feet_end.max())
    reason = ""
    if non_foot_contacts is not None and len(non_foot_contacts):
        fig["non_foot_contact_samples"] = int(np.sum(non_foot_contacts > 0))
    if not np.all(np.isfinite(q)):
        reason = "fell: the state is not finite"
    elif fig["min_body_height_m"] <= fall_height:
        reason = f"fell: body height {fig['min_body_height_m']:.3f} m <= {fall_height:.3f} m"
    elif fig["max_abs_pitch_rad"] >= 0.5 or fig["max_abs_roll_rad"] >= 0.5:
        reason = "fell: |pitch| or |roll| >= 0.5 rad"
    elif fig.get("non_foot_contact_samples", 0) > 0:
        reason = "fell: a trunk, hip, thigh or knee touched the ground"
    resumed = []
    if trot and not reason:
        apex = ref.q[:, 8::3].max(axis=0) - ref.q[:, 8::3].min(axis=0)  # each foot's swing height
        for tp in push_times:
            w = (t >= tp + resume_window - 0.8) & (t <= tp + resume_window)
            if not np.any(w) or t[-1] < tp + resume_window - 1e-6:
                continue
            ez = q[w][:, 8::3] - qref[w][:, 8::3]
            rms = float(np.sqrt(np.mean(ez ** 2)))
            lift = (q[w][:, 8::3].max(axis=0) - q[w][:, 8::3].min(axis=0)) / apex
            ok = rms <= 0.03 and bool(np.all(lift >= 0.5))
            resumed.append({"push_time_s": float(tp), "foot_height_rms_m": rms,
                            "min_lift_fraction": float(lift.min()), "resumed": ok})
            if not ok and not reason:
                reason = (f"trot not resumed within {resume_window:g} s of the push at {tp:g} s "
                          f"(foot height RMS {rms:.3f} m, smallest lift {lift.min():.2f} of the reference's)")
        fig["resumed"] = resumed
    if not reason and fig["end_foot_error_m"] > end_foot_tol:
        reason = f"a foot ends {fig['end_foot_error_m']:.3f} m from its reference position (> {end_foot_tol} m)"
    return not reason, reason, fig


def estimation_errors(estimate, true, com_offset) -> dict:
    """RMS errors of logged full-state estimates (rows of 37) against the plant's true states:
    trunk position (m), trunk velocity (m/s), attitude (rad, the rotation angle between the
    estimated and true trunk orientations), foot positions (m, the point-foot map's foot
    centres), and the largest trunk position error (m)."""
    from cimpc_drake.robots.go1_state import point_foot_state, quaternion_rotation

    e, x = np.asarray(estimate, float), np.asarray(true, float)
    n = min(len(e), len(x))
    e, x = e[:n], x[:n]
    dp = e[:, 4:7] - x[:, 4:7]
    dv = e[:, 22:25] - x[:, 22:25]
    ang = np.empty(n)
    feet = np.empty((n, 12))
    for i in range(n):
        R = quaternion_rotation(e[i, :4]).T @ quaternion_rotation(x[i, :4])
        ang[i] = math.acos(min(1.0, max(-1.0, 0.5 * (np.trace(R) - 1.0))))
        feet[i] = point_foot_state(e[i], com_offset)[6:18] - point_foot_state(x[i], com_offset)[6:18]

    def rms(a):
        return float(np.sqrt(np.mean(np.sum(np.reshape(a, (n, -1, 3)) ** 2, axis=-1)))) if a.ndim > 1 else \
            float(np.sqrt(np.mean(a ** 2)))

    return {"samples": int(n), "trunk_position_rms_m": rms(dp), "trunk_position_max_m": float(np.abs(dp).max()),
            "trunk_velocity_rms_mps": rms(dv), "attitude_rms_rad": rms(ang), "foot_position_rms_m": rms(feet)}


# ----------------------------------------------------------------------------------- builder
@dataclass
class _Handles:
    planned_force_log: object = None
    estimate_log: object = None
    true_full_log: object = None
    non_foot_log: object = None
    force_status_log: object = None
    estimator_status_log: object = None


def build_go1(*, motion: str, name: str, plant: str = "drake", meshcat=None, config=None, substeps=None,
              estimator: str | None = None, latency=None, pushes=None, push_duration: float = 0.1,
              sensor_config=None, estimator_config=None, force_controller_config=None,
              duration: float = 10.0, feedforward_only: bool = False, knot_difference: bool = True,
              planner_model=None, plant_model=None, plant_terrain=None, plant_friction=None, plant_setup=None,
              checks=None, contact_forces: bool = False, force_plan_filter=None,
              controller_factory=None, estimator_contact: str = "estimated") -> Scenario:
    """Build the Go1 closed loop tracking the shipped ``motion`` (``go1_stand`` / ``go1_trot``).

    Args:
        motion: reference name.
        name: the scenario's name.
        plant: ``"drake"`` (full Go1 on MultibodyPlant) or ``"lcp"`` (point-foot LcpSimulator).
        meshcat: a Meshcat (None: no visualiser).
        config: :class:`~cimpc_drake.planning.config.CiMpcConfig` (None: the go1_point_foot defaults).
        substeps: LcpSimulator steps per model step h (None: the defaults').
        estimator: ``"on"`` (sensors and Kalman filter) or ``"off"`` (the plant's true state);
            None: on for the drake plant, off (the only choice) for the lcp plant.
        latency: ``"off"`` / None, ``"measured"`` or a delay in seconds
            (:func:`cimpc_drake.systems.latency.parse_latency`; drake plant only).
        pushes: (times, impulses (k, 3) N·s) at the body CoM (None: none).
        push_duration: seconds each push is spread over.
        sensor_config, estimator_config, force_controller_config: the sensors', the filter's
            and the force controller's configs (None: their defaults).
        duration: the scenario's default duration (s).
        feedforward_only: drive the force controller with the reference's own plan (no MPC in
            the loop; the controller still runs, its plan unused): the low-level loop alone.
        knot_difference: give the planner (q(t − h), q(t)) from measured configurations
            (:class:`~cimpc_drake.systems.knot_difference.KnotDifference`) rather than
            (q − h v, q) (drake plant, policy faster than h; measured with earlier weights, the
            trot at 100 Hz fell after 2.0 s without it and after 2.6 s with it).
        planner_model: the planner's point-foot model (None: flat ground, the spec's μ).
        plant_model: the lcp plant's point-foot model (None: ``planner_model``).
        plant_terrain, plant_friction: the drake plant's terrain and μ (None: flat, the Go1's).
        plant_setup: called as ``plant_setup(builder, plant, scene_graph, model_instance)`` after the
            drake plant is built (extra collision filters, ...).
        checks: ``checks(res, ref, non_foot_contacts) -> (ok, reason, figures)`` replacing
            :func:`go1_checks`.
        contact_forces: feed the measured normal foot forces to the controller's
            ``contact_forces`` input (the contact-height heuristic, eq. 38).
        force_plan_filter: ``force_plan_filter(builder, port) -> port`` between the (delayed) force
            plan and the force controller (drake plant).
        controller_factory: ``controller_factory(builder, model, reference, config) -> system`` in
            place of CI-MPC (a baseline with CiMpcController's ports: ``state``, ``plan``,
            ``control``, ``diagnostics``, ``contact_forces``, and ``period``, ``n_phases``).
        estimator_contact: the estimator's stance flags: ``"plan"`` the contact schedule of the
            plan the force controller executes (:mod:`cimpc_drake.systems.plan_contact`),
            ``"estimated"`` the filter's own estimate from the predicted foot heights.

    With the estimator on, its ``status`` drives the force controller's safe mode (its
    ``estimator_status`` input: DIVERGED → joint PD to the stand, reason ESTIMATOR_FAULT on the
    controller's ``status``); the summary's ``checks.safe_mode`` counts the logged samples.
    """
    from cimpc_drake.robots import get_robot
    from cimpc_drake.robots.go1_point_foot import go1_params
    from cimpc_drake.robots.go1_state import full_state
    from cimpc_drake.systems import AddCiMpcController
    from cimpc_drake.tasks import load_reference

    if plant not in ("drake", "lcp"):
        raise ValueError(f"plant must be 'drake' or 'lcp', got {plant!r}")
    if estimator is None:
        estimator = "on" if plant == "drake" else "off"
    if estimator not in ESTIMATOR_CHOICES:
        raise ValueError(f"estimator must be 'on' or 'off', got {estimator!r}")
    if estimator_contact not in CONTACT_CHOICES:
        raise ValueError(f"estimator_contact must be 'plan' or 'estimated', got {estimator_contact!r}")
    if plant == "lcp" and estimator == "on":
        raise ValueError("estimator: the lcp plant is the planner's own point-foot model, without sensors "
                         "or estimator; use --plant drake for --estimator on")
    from cimpc_drake.systems.latency import parse_latency

    lat = parse_latency("off" if latency is None else latency)
    if plant == "lcp" and lat != "off":
        raise ValueError("latency: the lcp plant applies the planner's forces directly; latency needs --plant drake")
    spec = get_robot("go1_point_foot")
    defaults = spec.defaults
    cfg = copy.deepcopy(defaults.controller) if config is None else config
    ref = load_reference(motion)
    h = ref.h
    model = spec.contact_model() if planner_model is None else planner_model
    com = np.array(go1_params().com_offset)
    x_pf0 = np.concatenate([ref.q[1], (ref.q[1] - ref.q[0]) / h])
    b = DiagramBuilder()
    ctrl = AddCiMpcController(b, model, ref, cfg) if controller_factory is None else controller_factory(b, model, ref, cfg)
    handles = _Handles()
    times, imps = (np.zeros(0), np.zeros((0, 3))) if pushes is None else (np.asarray(pushes[0], float),
                                                                        np.asarray(pushes[1], float).reshape(-1, 3))
    extra = {"duration": float(duration), "push_times": times, "push_impulses": imps,
             "push_duration": float(push_duration), "estimator": estimator if plant == "drake" else "off",
             "latency": lat, "handles": handles}
    if plant == "lcp":
        from cimpc_drake.systems import AddLcpSimulator

        from .common import AddStateVisualizer, ImpulseSchedule

        n_sub = defaults.substeps if substeps is None else substeps
        if not isinstance(n_sub, (int, np.integer)) or isinstance(n_sub, bool) or n_sub < 1:
            raise ValueError(f"substeps must be a positive integer, got {n_sub!r}")
        step = h / int(n_sub)
        sim = AddLcpSimulator(b, model if plant_model is None else plant_model, step, q0=x_pf0[:18], v0=x_pf0[18:])
        b.Connect(sim.state_port, ctrl.state_port)
        b.Connect(ctrl.control_port, sim.u_port)
        if len(times):
            J = np.zeros((len(times), 18))
            J[:, :3] = imps  # body translation
            sched = b.AddSystem(ImpulseSchedule(18, times, J, step))
            b.Connect(sched.get_output_port(), sim.impulse_port)
        true_pf = sim.state_port
        forces_port = sim.normal_forces_port
        vis = None
        if meshcat is not None:
            full = AddStateMap(b, _full_positions, 36, 37, name="go1_full_state", input_name="point_foot_state",
                               output_name="plant_state")
            b.Connect(sim.state_port, full.GetInputPort("point_foot_state"))
            vis, _ = AddStateVisualizer(b, get_robot("go1"), plant_terrain or get_robot("go1").terrain(),
                                        full.GetOutputPort("plant_state"), meshcat, planar=False)
        log_h = step
    else:
        from pydrake.geometry import MeshcatVisualizer

        from cimpc_drake.contact.plant import add_robot_plant
        from cimpc_drake.systems import AddContactForceReporter

        full_spec = get_robot("go1")
        mbp, sg, mi = add_robot_plant(b, full_spec, time_step=DRAKE_TIME_STEP, discrete_contact_approximation="sap",
                                      terrain=plant_terrain, friction=plant_friction)
        if plant_setup is not None:
            plant_setup(b, mbp, sg, mi)
        x_full0, _ = full_state(x_pf0, com)
        extra["initial_plant_state"] = (mbp, mi, x_full0[:19], x_full0[19:])
        forces = AddContactForceReporter(b, mbp, sg, full_spec.contact_names)
        forces_port = forces.get_output_port()
        tmap = AddGo1StateMap(b, name="go1_true_state_map", com_offset=com)
        b.Connect(mbp.get_state_output_port(mi), tmap.GetInputPort("plant_state"))
        true_pf = tmap.GetOutputPort("point_foot_state")
        planner_in = ctrl.state_port
        if knot_difference and ctrl.n_phases > 1:
            from cimpc_drake.systems.knot_difference import AddKnotDifference

            kd = AddKnotDifference(b, 18, h, ctrl.period)
            b.Connect(kd.output_port, ctrl.state_port)
            planner_in = kd.input_port
        if estimator == "on":
            from cimpc_drake.systems.go1_sensors import AddGo1Sensors
            from cimpc_drake.systems.legged_estimator import AddGo1StateEstimator

            sensors = AddGo1Sensors(b, mbp, sensor_config)
            from cimpc_drake.robots.go1_legs import Go1LegKinematics  # closed-form legs: no plant round trip

            est = AddGo1StateEstimator(b, mbp, sensors, estimator_config, initial_state=x_full0,
                                       kinematics=Go1LegKinematics())
            state_full = est.estimated_state_port
            emap = AddGo1StateMap(b, name="go1_state_map", com_offset=com)
            b.Connect(state_full, emap.GetInputPort("plant_state"))
            b.Connect(emap.GetOutputPort("point_foot_state"), planner_in)
            handles.estimate_log = add_logger(b, state_full, LOG_PERIOD)
            handles.true_full_log = add_logger(b, mbp.get_state_output_port(mi), LOG_PERIOD)
            extra["estimator_system"] = est
        else:
            state_full = mbp.get_state_output_port(mi)
            b.Connect(true_pf, planner_in)
        from cimpc_drake.systems.force_plan import PlanToForcePlan
        from cimpc_drake.systems.go1_force_controller import AddGo1ForceController
        from cimpc_drake.systems.latency import AddPlanLatency

        to_force = b.AddSystem(PlanToForcePlan(model, h, lambda plan: plan.start_time))
        to_force.set_name("go1_force_plan")
        b.Connect(ctrl.plan_port, to_force.plan_port)
        plan_port = AddPlanLatency(b, to_force.force_plan_port, lat, diagnostics_port=ctrl.diagnostics_port)
        if feedforward_only:  # the reference's own forces, no MPC (the low-level loop alone, for comparison)
            from cimpc_drake.systems.force_plan import AddReferencePlanSource

            plan_port = AddReferencePlanSource(b, ref, model, period=ctrl.period, horizon=cfg.horizon).plan_port
        if force_plan_filter is not None:
            plan_port = force_plan_filter(b, plan_port)
        low = AddGo1ForceController(b, mbp, go1_leg_data(), force_controller_config, model_instance=mi,
                                    state_port=state_full, plan_port=plan_port)
        extra["force_controller"] = low
        handles.force_status_log = add_logger(b, low.status_port, LOG_PERIOD)
        if estimator == "on":  # the estimator's status drives the safe mode; the plan's stance its contacts
            b.Connect(est.status_port, low.estimator_status_port)
            b.Connect(sensors.joint_positions_port, low.joint_positions_port)  # the safe mode's joint PD
            b.Connect(sensors.joint_velocities_port, low.joint_velocities_port)
            handles.estimator_status_log = add_logger(b, est.status_port, LOG_PERIOD)
            if estimator_contact == "plan":
                from cimpc_drake.systems.plan_contact import AddPlanStanceSchedule

                b.Connect(AddPlanStanceSchedule(b, plan_port).contact_port, est.contact_input_port)
        pusher = b.AddSystem(Go1Pushes(mbp, "trunk", com, times, imps, push_duration, meshcat=meshcat))
        pusher.set_name("go1_pushes")
        b.Connect(mbp.get_state_output_port(mi), pusher.state_port)
        b.Connect(pusher.force_port, mbp.get_applied_spatial_force_input_port())
        nf = b.AddSystem(_NonFootContacts(mbp, [f"{leg}_foot" for leg in ("FL", "FR", "RL", "RR")]))
        b.Connect(mbp.get_contact_results_output_port(), nf.get_input_port())
        handles.non_foot_log = add_logger(b, nf.get_output_port(), LOG_PERIOD)
        vis = MeshcatVisualizer.AddToBuilder(b, sg, meshcat) if meshcat is not None else None
        log_h = LOG_PERIOD
    if meshcat is not None:
        Set3dView(meshcat, *defaults.camera)
    slog = add_logger(b, true_pf, log_h)
    dlog = add_logger(b, ctrl.diagnostics_port, ctrl.period)
    flog = add_logger(b, forces_port, log_h)
    handles.planned_force_log = add_logger(b, ctrl.control_port, ctrl.period)
    if contact_forces:
        b.Connect(forces_port, ctrl.contact_forces_port)
    diagram = b.Build()
    fall_height = defaults.fall.height_min
    trot = motion == "go1_trot"

    def success(res):
        nfc = None
        if handles.non_foot_log is not None and "running_context" in extra:
            nfc = handles.non_foot_log.FindLog(extra["running_context"]).data()[0]
        if checks is not None:
            ok, why, figs = checks(res, ref, nfc)
        else:
            ok, why, figs = go1_checks(res, ref, trot=trot, push_times=times, fall_height=fall_height,
                                       non_foot_contacts=nfc)
        if handles.estimate_log is not None and "running_context" in extra:
            ctx = extra["running_context"]
            figs["estimation"] = estimation_errors(handles.estimate_log.FindLog(ctx).data().T,
                                                   handles.true_full_log.FindLog(ctx).data().T, com)
        if handles.force_status_log is not None and "running_context" in extra:
            figs["safe_mode"] = _safe_mode_figures(handles, extra["running_context"])
        cpu = res.diagnostic("cpu_ms")
        if len(cpu):  # the policy's thread CPU time per update (the wall-clock solve_ms suffers the load)
            figs["policy_cpu_ms"] = {"mean": float(np.mean(cpu)), "p95": float(np.percentile(cpu, 95)),
                                     "max": float(np.max(cpu))}
        extra["checks"] = figs
        return ok, why

    extra["plot"] = plot_go1
    return Scenario(name, plant, diagram, ctrl, slog, dlog, flog, vis, meshcat, ref, success, extra=extra,
                    spec=spec, forward_index=None)


def _safe_mode_figures(handles, ctx) -> dict:
    """The force controller's safe-mode samples (of the 5 ms log), the reasons seen (names of
    :class:`~cimpc_drake.systems.go1_force_controller.Reason`, counts) and the estimator's
    status counts (with the estimator on)."""
    from cimpc_drake.systems.go1_force_controller import Reason, status_entry

    st = handles.force_status_log.FindLog(ctx).data().T
    mode, why = status_entry(st, "mode"), status_entry(st, "reason").astype(int)
    out = {"samples": int(len(st)), "safe_samples": int(np.sum(mode > 0)),
           "reasons": {Reason(int(r)).name: int(np.sum(why == r)) for r in np.unique(why[mode > 0])}}
    if handles.estimator_status_log is not None:
        from cimpc_drake.systems.legged_estimator import EstimatorStatus

        es = handles.estimator_status_log.FindLog(ctx).data()[0].astype(int)
        out["estimator_status"] = {EstimatorStatus(int(v)).name: int(np.sum(es == v)) for v in np.unique(es)}
    return out


def _pushes(kind, push_size, duration):
    return push_schedule(kind, size=push_size, duration=duration)


def build_go1_stand(*, plant: str = "drake", meshcat=None, substeps=None, config=None, estimator: str | None = None,
                    latency=None, push_size: float = 3.0) -> Scenario:
    """The Go1 standing for 10 s, pushed forward, backward, left and right (3 N·s
    each by default) at 2, 4, 6, 8 s."""
    return build_go1(motion="go1_stand", name="go1-stand", plant=plant, meshcat=meshcat, config=config,
                     substeps=substeps, estimator=estimator, latency=latency,
                     pushes=_pushes("stand", push_size, 10.0), duration=10.0)


def build_go1_trot(*, plant: str = "drake", meshcat=None, substeps=None, config=None, estimator: str | None = None,
                   latency=None, push_size: float = 3.0) -> Scenario:
    """The Go1 trotting in place for 20 s, pushed sideways and forward in turn (3 N·s
    each by default) every 2 s from 2 s on."""
    return build_go1(motion="go1_trot", name="go1-trot", plant=plant, meshcat=meshcat, config=config,
                     substeps=substeps, estimator=estimator, latency=latency,
                     pushes=_pushes("trot", push_size, 20.0), duration=20.0)


# ----------------------------------------------------------------------------------- plot
def plot_go1(res, sc, path: str) -> None:
    """Planned vs measured foot forces (vertical: planned leg force f_z, measured normal force)
    and the trunk trajectory (body position and attitude vs the reference), with the pushes."""
    from matplotlib.figure import Figure  # no pyplot: leaves a notebook's backend alone

    ref = sc.reference
    ctx = sc.extra.get("running_context")
    h = sc.extra["handles"]
    qref = ref.q_at(np.round(res.t / ref.h).astype(np.int64) + 1)
    fig = Figure(figsize=(10, 11))
    ax = fig.subplots(4, 1, sharex=True)
    for i, nm in enumerate(("x", "y", "z")):
        line, = ax[0].plot(res.t, res.x[:, i], label=f"body {nm}")
        ax[0].plot(res.t, qref[:, i], "--", color=line.get_color(), lw=0.8)
    ax[0].set_ylabel("body CoM (m)\nsolid: measured, dashed: reference")
    ax[0].legend(fontsize=7, ncol=3)
    for i, nm in zip((3, 4, 5), ("yaw", "pitch", "roll")):
        line, = ax[1].plot(res.t, res.x[:, i], label=nm)
        ax[1].plot(res.t, qref[:, i], "--", color=line.get_color(), lw=0.8)
    ax[1].set_ylabel("attitude (rad)")
    ax[1].legend(fontsize=7, ncol=3)
    feet = ("FL", "FR", "RL", "RR")
    if ctx is not None and h.planned_force_log is not None:
        L = h.planned_force_log.FindLog(ctx)
        tp, up = L.sample_times(), L.data().T
        for k in range(4):
            line, = ax[2].plot(res.t, res.forces[:, k], lw=0.8, label=f"{feet[k]} measured")
            ax[2].step(tp, up[:, 3 * k + 2], where="post", color=line.get_color(), ls="--", lw=0.8,
                       label=f"{feet[k]} planned")
    ax[2].set_ylim(-10.0, 150.0)  # touchdown impacts (1 ms spikes) clipped
    ax[2].set_ylabel("vertical foot force (N)\nsolid: measured normal, dashed: planned")
    ax[2].legend(fontsize=6, ncol=4)
    for k in range(4):
        line, = ax[3].plot(res.t, res.x[:, 8 + 3 * k], label=feet[k])
        ax[3].plot(res.t, qref[:, 8 + 3 * k], "--", color=line.get_color(), lw=0.8)
    ax[3].set_ylabel("foot height (m)")
    ax[3].set_xlabel("time (s)")
    ax[3].legend(fontsize=7, ncol=4)
    t_end = float(res.t[-1]) if len(res.t) else 0.0
    for tpush in sc.extra.get("push_times", ()):
        if tpush > t_end:  # a shortened run: later pushes never happened
            continue
        for a in ax:
            a.axvline(tpush, color="r", lw=0.6, alpha=0.5)
    fig.suptitle(f"{sc.name} ({sc.plant_kind}): point-foot plan vs the robot; red lines: pushes")
    fig.tight_layout()
    ax[3].set_xlim(float(res.t[0]) if len(res.t) else 0.0, t_end)
    fig.savefig(path, dpi=100)
