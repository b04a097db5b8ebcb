"""Go1ForceController: the 1 kHz low-level loop turning point-foot plans into joint torques (issue 13 §3).

The paper's Go1 runs CI-MPC on the point-foot model at 100 Hz and "a pre-tuned
low-level controller [that] generates joint torques that aim to match the forces
specified by the policy that should be applied by each leg at the foot" at 1 kHz
(§V-B, Table V). This is that controller, on the full Go1 MultibodyPlant.

Sign convention (the point-foot model's input matrix B, :mod:`cimpc_drake.contact.point_foot`):
u_i/h = f_i is the force leg i exerts on the body; the leg pushes its foot with −f_i.
The point foot (mass m_f, the lumped lower leg) is in balance in stance when the
ground pushes it with λ_i = f_i + m_f g e_z. On the full robot, leg i's joints hold
the ground force λ_i statically when

    τ_i = −J_iᵀ λ_i − g_i(q),

J_i the joint columns of the foot point's world-frame translational Jacobian and
g_i the leg's rows of the gravity generalised force (Drake's sign: M v̇ + C = g + τ).
Every leg gets this feed-forward with λ_i = f_i + m_f g e_z (stance: the ground
force it asks for; swing: the plan's foot acceleration m_f p̈ = −f − m_f g e_z, with
``swing_feedforward``), plus feedback between policy updates:

* stance legs, balance: a PD on the body CoM position and attitude towards the
  plan's gives a corrective body wrench (F, M), distributed over the stance feet
  by least squares (min ‖Δλ‖ subject to Σ Δλ_i = F, Σ r_i × Δλ_i = M, as the
  MIT Cheetah's balance controller); the corrected λ_i is kept in the friction
  cone. Optionally (``stance_kp``, default off) a Cartesian spring on each stance
  foot's position relative to the trunk. With the feedback gains at zero the
  stance torque is exactly τ = −J_iᵀ(f_i + m_f g) − g_i, the paper's J_legᵀ f;
* swing legs: a Cartesian spring-damper in the world frame towards the planned
  foot position and velocity.

Stance is per contact surface: the plan's ``normals`` give each stance foot's surface normal
n_i (a foot on a wall is in stance on the wall, λ_i = f_i + m_f g e_z its wall force; the plan
has no normals on flat ground: all +z). Every stance force is kept in the friction cone about its
own n_i. A *wall* foot (n_i · e_z < ``wall_normal_z``) additionally (:meth:`_wall_forces`):

* keeps a margin to the wall's friction cone by pressing harder, not by dropping its tangential
  (weight-carrying) force: λ_n ≥ |λ_t| / ``wall_friction`` (the planner's minimum-effort forces
  sit on its cone's edge: the wall stand's plan holds each front foot with 9.3 N up on 15.4 N);
* gets the paper's hardware scheme, the planned force feed-forward plus a Cartesian PD on the
  planned foot position in the contact frame (tangents and normal, ``wall_kp`` / ``wall_kd``),
  its normal target ``wall_preload`` m into the surface, so the foot neither slides along the
  wall nor loses it;
* shares the balance wrench as a ground foot does (``wall_balance``; off: the ground feet carry it).

The plan (:class:`~cimpc_drake.systems.force_plan.ForcePlan`) is sampled at the
controller's time: positions linear between knots, forces and stance held over a
model step. Torques are clipped to the actuators' effort limits.

Safe mode — joint PD to the nominal stand plus the stand's static torques — when
the plan is missing, stale (older than ``stale_after``), non-finite, or the state
estimate is non-finite (joints whose own readings are non-finite get the static
torque only) or implausible (a diverged estimator: a speed above ``max_speed``, a
non-unit quaternion), or the estimator reports a fault on the optional ``estimator_status``
input (DIVERGED). The safe mode's PD acts on the joint encoders when the optional
``joint_positions`` / ``joint_velocities`` inputs are connected (a diverged estimator holds
its last estimate, frozen joints included), else on the estimate's joints. The mode and its
reason are on ``status``; the torques are never NaN.

Ports:
    input  ``estimated_state`` (plant states: q, v of the plant's layout, 37 for the Go1).
    input  ``plan``            abstract :class:`ForcePlan` (or None: no plan yet).
    input  ``estimator_status`` (1, optional) the estimator's status (safe mode at or above
                               ``estimator_fault_status``); not connected: not checked.
    input  ``joint_positions``, ``joint_velocities`` (nj each, optional) the joint encoders in
                               the plant's joint order (Go1Sensors' outputs), for the safe mode.
    output ``torques``         (na) actuation in the model instance's actuator order
                               (connects to ``plant.get_actuation_input_port(instance)``).
    output ``commanded_forces`` (12) the ground force λ_i asked of each foot (world, N;
                               zero for swing legs; the stand's in safe mode).
    output ``status``          (6) named by :data:`STATUS`: mode (0 normal, 1 safe),
                               reason (:class:`Reason`), plan age (s, −1 without a plan),
                               saturated joints, stance legs, update CPU time (ms).

All three outputs are read from discrete state (zero-order hold of the last 1 kHz update:
no direct feedthrough; as on hardware, the torques of a tick go out until the next).

Robot data the plant does not carry (the foot frames, the stand, the point-foot
model's foot mass and body CoM offset) is handed in as :class:`LegData` (systems
never import robot modules).
"""


import enum
import math
import time as _time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from cimpc_drake.contact.point_foot import GRAVITY, euler_rotation
from cimpc_drake.planning.config import load_yaml
from cimpc_drake.systems.force_plan import ForcePlan
from cimpc_drake.systems.go1_sensors import floating_base_indices

__all__ = ["Go1ForceControllerConfig", "LegData", "Go1ForceController", "AddGo1ForceController", "Reason",
           "STATUS", "Status", "status_entry"]

#: names of the ``status`` output entries, in order
STATUS = ("mode", "reason", "plan_age", "saturated", "stance", "cpu_ms")
Status = namedview("Go1ForceControllerStatus", STATUS)
NORMAL, SAFE = 0, 1


class Reason(enum.IntEnum):
    """Why the controller is in safe mode (``status`` entry ``reason``)."""

    OK = 0
    NO_PLAN = 1
    STALE_PLAN = 2
    NONFINITE_PLAN = 3
    NONFINITE_ESTIMATE = 4
    NUMERICAL = 5  # the normal-mode torques came out non-finite (or their kinematics failed)
    IMPLAUSIBLE_ESTIMATE = 6  # finite but impossible: a speed above max_speed, a non-unit quaternion
    ESTIMATOR_FAULT = 7  # the ``estimator_status`` input at or above ``estimator_fault_status`` (DIVERGED)


def status_entry(data, name: str) -> np.ndarray:
    """Entry ``name`` of status ``data`` ((n, 6) logged rows or one (6,) vector)."""
    try:
        i = STATUS.index(name)
    except ValueError:
        raise ValueError(f"name: unknown status entry {name!r}; known: {', '.join(STATUS)}") from None
    return np.asarray(data)[..., i]


def _gains(name: str, value, n: int = 3) -> np.ndarray:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise TypeError(f"{name} must be a list of {n} numbers, got {type(value).__name__}")
    if len(value) != n:
        raise ValueError(f"{name} must have {n} entries, got {len(value)}")
    out = []
    for x in value:
        if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
            raise TypeError(f"{name} must be numbers, got {type(x).__name__}")
        if not math.isfinite(float(x)) or float(x) < 0:
            raise ValueError(f"{name} must be finite and >= 0, got {list(value)!r}")
        out.append(float(x))
    return np.array(out)


def _number(name: str, value, *, low: float = 0.0, open_low: bool = True, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}")
    x = float(value)
    if not math.isfinite(x) or x > high or x < low or (open_low and x == low):
        raise ValueError(f"{name} must be in {'(' if open_low else '['}{low}, {high}], got {value!r}")
    return x


@dataclass
class Go1ForceControllerConfig:
    """Gains and limits (loadable from YAML with pydrake's ``yaml_load_typed``).

    Attributes:
        period: update period (s); 1 kHz as the Go1's low-level loop.
        stale_after: a plan older than this (s, now − its ``time``) sends the controller to safe
            mode; default 3 policy periods at 100 Hz.
        body_kp, body_kd: balance feedback on the body CoM position (N/m) and velocity (N·s/m),
            world x, y, z, towards the plan's (distributed over the stance feet).
        attitude_kp, attitude_kd: balance feedback on the body attitude (N·m/rad) and angular
            velocity (N·m·s/rad), about the trunk's x, y, z axes.
        friction: the corrected stance forces are kept in this friction cone (and pushing).
        stance_kp, stance_kd: stance-leg spring (N/m) and damper (N·s/m) on the foot position
            relative to the trunk (trunk-frame x, y, z), towards the plan's.
        swing_kp, swing_kd: swing-leg spring (N/m) and damper (N·s/m) on the world foot position.
        safe_kp, safe_kd: safe-mode joint PD (N·m/rad, N·m·s/rad) per (hip, thigh, calf).
        swing_feedforward: also apply the plan's leg force to swing feet (m_f p̈ = −f − m_f g).
        effort_scale: torques are clipped to effort_scale × the actuators' effort limits (0, 1].
        max_speed: an estimate with any velocity entry above this (m/s, rad/s) is implausible (a
            diverged estimator): safe mode. The Go1's joints reach 30 rad/s.
        wall_normal_z: a stance foot whose surface normal (the plan's ``normals``) has a z part below
            this is on a wall (module docstring).
        wall_friction: a wall foot's force is kept inside this friction cone by raising its normal part.
        wall_kp, wall_kd: wall feet's Cartesian spring (N/m) and damper (N·s/m) on the world foot position
            towards the plan's, in the contact frame (two tangents: horizontal along the wall, then up
            the wall; the normal).
        wall_preload: a wall foot's normal target is this far (m) into the surface.
        wall_balance: wall feet share the balance wrench, then kept in their cone with the margin (off:
            the ground stance feet carry it alone).
        estimator_fault_status: when the optional ``estimator_status`` input is connected, a
            value at or above this sends the controller to safe mode (the estimator's
            :class:`~cimpc_drake.systems.legged_estimator.EstimatorStatus`: 2 = DIVERGED, latched;
            1 would also stop on HOLDING, a single dropped sample whose estimate is held).
    """

    period: float = 0.001
    stale_after: float = 0.03
    body_kp: list[float] = field(default_factory=lambda: [1000.0, 1000.0, 1500.0])
    body_kd: list[float] = field(default_factory=lambda: [150.0, 150.0, 150.0])
    attitude_kp: list[float] = field(default_factory=lambda: [150.0, 150.0, 50.0])
    attitude_kd: list[float] = field(default_factory=lambda: [8.0, 12.0, 5.0])
    friction: float = 0.6
    stance_kp: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    stance_kd: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    swing_kp: list[float] = field(default_factory=lambda: [600.0, 600.0, 600.0])
    swing_kd: list[float] = field(default_factory=lambda: [15.0, 15.0, 15.0])
    safe_kp: list[float] = field(default_factory=lambda: [40.0, 40.0, 40.0])
    safe_kd: list[float] = field(default_factory=lambda: [1.5, 1.5, 1.5])
    swing_feedforward: bool = True
    effort_scale: float = 1.0
    max_speed: float = 50.0
    wall_normal_z: float = 0.5
    wall_friction: float = 0.4
    wall_kp: list[float] = field(default_factory=lambda: [400.0, 400.0, 400.0])
    wall_kd: list[float] = field(default_factory=lambda: [10.0, 10.0, 10.0])
    wall_preload: float = 0.01
    wall_balance: bool = True
    estimator_fault_status: float = 2.0

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """ValueError/TypeError naming the bad field."""
        _number("period", self.period, high=0.1)
        _number("stale_after", self.stale_after)
        for name in ("body_kp", "body_kd", "attitude_kp", "attitude_kd", "stance_kp", "stance_kd", "swing_kp",
                     "swing_kd", "safe_kp", "safe_kd"):
            _gains(name, getattr(self, name))
        if not isinstance(self.swing_feedforward, bool):
            raise TypeError(f"swing_feedforward must be a bool, got {type(self.swing_feedforward).__name__}")
        _number("effort_scale", self.effort_scale, high=1.0)
        _number("friction", self.friction, high=10.0)
        _number("max_speed", self.max_speed)
        _gains("wall_kp", self.wall_kp)
        _gains("wall_kd", self.wall_kd)
        _number("wall_normal_z", self.wall_normal_z, low=-1.0, high=1.0)
        _number("wall_friction", self.wall_friction, high=10.0)
        _number("wall_preload", self.wall_preload, open_low=False, high=0.1)
        if not isinstance(self.wall_balance, bool):
            raise TypeError(f"wall_balance must be a bool, got {type(self.wall_balance).__name__}")
        _number("estimator_fault_status", self.estimator_fault_status)
        if self.stale_after < self.period:
            raise ValueError(f"stale_after must be at least one period ({self.period} s), got {self.stale_after!r}")

    @classmethod
    def from_yaml(cls, source: str) -> "Go1ForceControllerConfig":
        """Load from a YAML file path or YAML text (pydrake's ``yaml_load_typed``)."""
        cfg = load_yaml(cls, source)
        cfg.validate()  # yaml_load_typed fills the fields after construction
        return cfg


@dataclass(frozen=True)
class LegData:
    """The robot data the controller needs besides its plant (legs in the plan's foot order).

    Attributes:
        trunk_body: the floating base body.
        foot_frames: 4 frames at the foot centres (the point-foot model's foot points).
        leg_joints: 12 joint names, 3 per leg in foot order (hip, thigh, calf).
        stand_joints: 12 joint angles of the nominal stand (the safe mode's target).
        foot_mass: m_f of the point-foot model (kg).
        com_offset: the point-foot body coordinate (its CoM) in the trunk frame (m).

    For the Go1 (``robots.go1``, ``robots.go1_point_foot``)::

        d = go1_params()
        LegData("trunk", tuple(f"{leg}_foot" for leg in go1.LEGS), go1.JOINTS,
                tuple(go1.STAND_JOINTS), d.params.foot_mass, d.com_offset)
    """

    trunk_body: str
    foot_frames: tuple
    leg_joints: tuple
    stand_joints: tuple
    foot_mass: float
    com_offset: tuple

    def __post_init__(self):
        if not isinstance(self.trunk_body, str) or not self.trunk_body:
            raise ValueError(f"trunk_body must be a body name, got {self.trunk_body!r}")
        for name, n in (("foot_frames", 4), ("leg_joints", 12)):
            v = getattr(self, name)
            if isinstance(v, str) or len(tuple(v)) != n or not all(isinstance(s, str) and s for s in v):
                raise ValueError(f"{name} must be {n} names, got {v!r}")
            object.__setattr__(self, name, tuple(v))
        for name, n in (("stand_joints", 12), ("com_offset", 3)):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n,) or not np.isfinite(a).all():
                raise ValueError(f"{name} must be {n} finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(float(x) for x in a))
        object.__setattr__(self, "foot_mass", _number("foot_mass", self.foot_mass))


class _Active:
    """The plan in use and what was derived from it once (the stance targets)."""

    __slots__ = ("plan", "r_trunk")

    def __init__(self, plan: ForcePlan, r_trunk):
        self.plan, self.r_trunk = plan, r_trunk

    def __deepcopy__(self, memo):
        return self


class Go1ForceController(LeafSystem):
    """The low-level force controller (module docstring).

    Args:
        plant: the finalized MultibodyPlant the torques drive (its state layout is the
            ``estimated_state`` layout).
        legs: :class:`LegData`.
        config: :class:`Go1ForceControllerConfig` (default gains when None).
        model_instance: the robot's model instance (None: the trunk body's).
    """

    def __init__(self, plant, legs: LegData, config: Go1ForceControllerConfig | None = None, *,
                 model_instance=None):
        super().__init__()
        cfg = Go1ForceControllerConfig() if config is None else config
        if not isinstance(cfg, Go1ForceControllerConfig):
            raise TypeError(f"config must be a Go1ForceControllerConfig, got {type(cfg).__name__}")
        cfg.validate()
        if not isinstance(legs, LegData):
            raise TypeError(f"legs must be LegData, got {type(legs).__name__}")
        if not hasattr(plant, "is_finalized") or not plant.is_finalized():
            raise ValueError("plant must be a finalized MultibodyPlant")
        if not plant.HasBodyNamed(legs.trunk_body):
            raise ValueError(f"legs.trunk_body: the plant has no body {legs.trunk_body!r}")
        trunk = plant.GetBodyByName(legs.trunk_body)
        if not trunk.is_floating_base_body():
            raise ValueError(f"legs.trunk_body: {legs.trunk_body!r} is not a floating base body")
        mi = trunk.model_instance() if model_instance is None else model_instance
        self.config, self.legs, self._plant = cfg, legs, plant
        self.nx = plant.num_multibody_states()
        self._nq = plant.num_positions()
        self._quat = trunk.floating_positions_start()
        self._trunk = trunk
        for f in legs.foot_frames:
            if not plant.HasFrameNamed(f):
                raise ValueError(f"legs.foot_frames: the plant has no frame {f!r}")
        self._feet = [plant.GetFrameByName(f) for f in legs.foot_frames]
        acts = list(plant.GetJointActuatorIndices(mi))
        joint_slot = {plant.get_joint_actuator(a).joint().name(): k for k, a in enumerate(acts)}
        self.na = len(acts)
        pj, vj, slots, limits = [], [], [], []
        for name in legs.leg_joints:
            if not plant.HasJointNamed(name, mi):
                raise ValueError(f"legs.leg_joints: the model instance has no joint {name!r}")
            j = plant.GetJointByName(name, mi)
            if j.num_velocities() != 1 or name not in joint_slot:
                raise ValueError(f"legs.leg_joints: {name!r} must be an actuated 1-DoF joint")
            pj.append(j.position_start())
            vj.append(j.velocity_start())
            slots.append(joint_slot[name])
            lim = plant.get_joint_actuator(acts[joint_slot[name]]).effort_limit()
            limits.append(lim if math.isfinite(lim) and lim > 0 else np.inf)
        if self.na != 12:
            raise ValueError(f"plant: the model instance must have 12 actuators (the leg joints), has {self.na}")
        self._pj, self._vj, self._slots = np.array(pj), np.array(vj), np.array(slots)
        self._vj_leg = self._vj.reshape(4, 3)
        self.effort_limits = cfg.effort_scale * np.array(limits)
        self._kst, self._dst = np.asarray(cfg.stance_kp, float), np.asarray(cfg.stance_kd, float)
        self._vfloat = trunk.floating_velocities_start_in_v()
        self._leg_rows = np.arange(4)[:, None]
        self._kb_l, self._db_l = [float(v) for v in cfg.body_kp], [float(v) for v in cfg.body_kd]
        self._ka_l, self._da_l = [float(v) for v in cfg.attitude_kp], [float(v) for v in cfg.attitude_kd]
        self._com_list = [float(v) for v in legs.com_offset]
        self._ksw, self._dsw = np.asarray(cfg.swing_kp, float), np.asarray(cfg.swing_kd, float)
        self._ksafe = np.tile(np.asarray(cfg.safe_kp, float), 4)
        self._dsafe = np.tile(np.asarray(cfg.safe_kd, float), 4)
        self._stand = np.array(legs.stand_joints)
        self._com = np.array(legs.com_offset)
        self._mfg = np.array([0.0, 0.0, legs.foot_mass * GRAVITY])
        self._kwall, self._dwall = np.asarray(cfg.wall_kp, float), np.asarray(cfg.wall_kd, float)
        self._ctx = plant.CreateDefaultContext()  # scratch for kinematics (never state)
        self._zero3 = np.zeros(3)
        self._tau_stand, self._lambda_stand = self._stand_feedforward(mi)

        self.state_port = self.DeclareVectorInputPort("estimated_state", self.nx)
        self.plan_port = self.DeclareAbstractInputPort("plan", AbstractValue.Make(None))
        self.estimator_status_port = self.DeclareVectorInputPort("estimator_status", 1)  # optional
        # optional: the joint encoders (plant joint order, as Go1Sensors outputs them), which the safe
        # mode's joint PD uses in place of the estimate's joints (a diverged estimator holds them frozen)
        _, _, qj_all, vj_all = floating_base_indices(plant, trunk)
        self._enc_p, self._enc_v = np.searchsorted(qj_all, self._pj), np.searchsorted(vj_all, self._vj)
        self.joint_positions_port = self.DeclareVectorInputPort("joint_positions", len(qj_all))  # optional
        self.joint_velocities_port = self.DeclareVectorInputPort("joint_velocities", len(vj_all))  # optional
        # one discrete group (torques, commanded forces, status): one state write per tick
        self._sl_tau, self._sl_lam = slice(0, self.na), slice(self.na, self.na + 12)
        self._sl_status = slice(self.na + 12, self.na + 12 + len(STATUS))
        out0 = np.concatenate([self._to_actuation(self._tau_stand), np.tile(self._lambda_stand, 4),
                               [SAFE, Reason.NO_PLAN, -1, 0, 0, 0]])
        self._out = self.DeclareDiscreteState(BasicVector(out0))
        self._active = self.DeclareAbstractState(AbstractValue.Make(None))
        ticket = {self.discrete_state_ticket(self._out)}
        self.torques_port = self.DeclareVectorOutputPort("torques", self.na, self._output(self._sl_tau),
                                                         prerequisites_of_calc=ticket)
        self.commanded_forces_port = self.DeclareVectorOutputPort("commanded_forces", 12, self._output(self._sl_lam),
                                                                  prerequisites_of_calc=ticket)
        self.status_port = self.DeclareVectorOutputPort("status", len(STATUS), self._output(self._sl_status),
                                                        prerequisites_of_calc=ticket)
        self.DeclarePeriodicUnrestrictedUpdateEvent(cfg.period, 0.0, self.Update)

    # ------------------------------------------------------------------ helpers
    def _output(self, sl: slice):
        def calc(context, output):
            output.SetFromVector(context.get_discrete_state(self._out).get_value()[sl])
        return calc

    def _to_actuation(self, tau_legs: np.ndarray) -> np.ndarray:
        out = np.zeros(self.na)
        out[self._slots] = tau_legs
        return out

    def _stand_feedforward(self, mi):
        """Static torques of the nominal stand, trunk level, each foot carrying a quarter of the weight."""
        p = self._plant
        ctx = self._ctx
        q = p.GetPositions(ctx)
        q[self._pj] = self._stand
        p.SetPositions(ctx, q)
        p.SetFreeBodyPose(ctx, self._trunk, RigidTransform())
        weight = p.CalcTotalMass(ctx, [mi]) * GRAVITY
        lam = np.array([0.0, 0.0, weight / 4.0])
        tau = -p.CalcGravityGeneralizedForces(ctx)[self._vj]
        W = p.world_frame()
        for i, frame in enumerate(self._feet):
            J = p.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, frame, self._zero3, W, W)
            tau[3 * i:3 * i + 3] -= J[:, self._vj_leg[i]].T @ lam
        return tau, lam

    def _trunk_frame_feet(self, plan: ForcePlan) -> np.ndarray:
        """(H + 1, 4, 3) planned foot positions relative to the trunk origin, trunk frame:
        R_kᵀ (p_foot − p_body) + c (the body coordinate is the CoM at c in the trunk frame)."""
        r = np.empty((plan.q.shape[0], 4, 3))
        for k, qk in enumerate(plan.q):
            R = euler_rotation(qk[3:6])
            r[k] = (qk[6:18].reshape(4, 3) - qk[:3]) @ R + self._com
        return r

    def _safe(self, x, context=None) -> np.ndarray:
        """Joint PD to the nominal stand plus the stand's feed-forward; on the encoders' joints
        where the ``joint_positions`` / ``joint_velocities`` inputs are connected and finite."""
        qj, vj = x[self._pj], x[self._nq + self._vj]
        if context is not None and self.joint_positions_port.HasValue(context):
            qe = np.asarray(self.joint_positions_port.Eval(context))[self._enc_p]
            qj = np.where(np.isfinite(qe), qe, qj)
        if context is not None and self.joint_velocities_port.HasValue(context):
            ve = np.asarray(self.joint_velocities_port.Eval(context))[self._enc_v]
            vj = np.where(np.isfinite(ve), ve, vj)
        pd = self._ksafe * (self._stand - qj) - self._dsafe * vj
        return self._tau_stand + np.where(np.isfinite(pd), pd, 0.0)

    def _balance(self, q_pf, v_pf, R, p_trunk, omega, v_trunk, feet_W, stance) -> np.ndarray:
        """(4, 3) ground-force corrections of the stance feet: the body wrench (F, M) of a PD on
        the CoM position and the attitude towards the plan's, distributed by least squares over
        the stance feet: Δλ = Gᵀ (G Gᵀ + εI)⁻¹ (F, M), G = [I … I; [r_1]× … [r_n]×] (min ‖Δλ‖
        with Σ Δλ_i = F, Σ r_i × Δλ_i = M); in floats, G Gᵀ solved by its 3x3 Schur complement."""
        idx = [i for i in range(4) if stance[i]]
        out = np.zeros((4, 3))
        if not idx:
            return out
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
        cx, cy, cz = self._com_list
        px, py, pz = p_trunk.tolist()
        wx, wy, wz = omega.tolist()
        vx, vy, vz = v_trunk.tolist()
        # CoM position and velocity (world)
        cwx, cwy, cwz = r00 * cx + r01 * cy + r02 * cz, r10 * cx + r11 * cy + r12 * cz, r20 * cx + r21 * cy + r22 * cz
        gx, gy, gz = px + cwx, py + cwy, pz + cwz
        gvx, gvy, gvz = vx + wy * cwz - wz * cwy, vy + wz * cwx - wx * cwz, vz + wx * cwy - wy * cwx
        qd, vd = q_pf.tolist(), v_pf.tolist()
        a, b, c = qd[3:6]
        da, db, dc = vd[3:6]
        ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
        # R_des = R_z(a) R_y(b) R_x(c) (euler_rotation) and its ω (world): e_z ȧ + R_z e_y ḃ + R_z R_y e_x ċ
        d00, d01, d02 = ca * cb, ca * sb * sc - sa * cc, ca * sb * cc + sa * sc
        d10, d11, d12 = sa * cb, sa * sb * sc + ca * cc, sa * sb * cc - ca * sc
        d20, d21, d22 = -sb, cb * sc, cb * cc
        odx, ody, odz = -sa * db + ca * cb * dc, ca * db + sa * cb * dc, da - sb * dc
        # attitude error: vee of the skew part of E = R_des Rᵀ (world)
        e01 = d00 * r10 + d01 * r11 + d02 * r12
        e02 = d00 * r20 + d01 * r21 + d02 * r22
        e10 = d10 * r00 + d11 * r01 + d12 * r02
        e12 = d10 * r20 + d11 * r21 + d12 * r22
        e20 = d20 * r00 + d21 * r01 + d22 * r02
        e21 = d20 * r10 + d21 * r11 + d22 * r12
        ex, ey, ez = 0.5 * (e21 - e12), 0.5 * (e02 - e20), 0.5 * (e10 - e01)
        kb, db_, ka, da_ = self._kb_l, self._db_l, self._ka_l, self._da_l
        Fx = kb[0] * (qd[0] - gx) + db_[0] * (vd[0] - gvx)
        Fy = kb[1] * (qd[1] - gy) + db_[1] * (vd[1] - gvy)
        Fz = kb[2] * (qd[2] - gz) + db_[2] * (vd[2] - gvz)
        # moment: gains about the trunk axes, τ_B = ka Rᵀe + da Rᵀ(ω_des − ω), M = R τ_B
        ox, oy, oz = odx - wx, ody - wy, odz - wz
        tb0 = ka[0] * (r00 * ex + r10 * ey + r20 * ez) + da_[0] * (r00 * ox + r10 * oy + r20 * oz)
        tb1 = ka[1] * (r01 * ex + r11 * ey + r21 * ez) + da_[1] * (r01 * ox + r11 * oy + r21 * oz)
        tb2 = ka[2] * (r02 * ex + r12 * ey + r22 * ez) + da_[2] * (r02 * ox + r12 * oy + r22 * oz)
        Mx = r00 * tb0 + r01 * tb1 + r02 * tb2
        My = r10 * tb0 + r11 * tb1 + r12 * tb2
        Mz = r20 * tb0 + r21 * tb1 + r22 * tb2
        # G Gᵀ + εI = [[n' I, Sᵀ], [S, B]], S = [s]×, s = Σ r_j, B = (Σ|r_j|² + ε) I − Σ r_j r_jᵀ
        feet = feet_W.tolist()
        rs = [(feet[i][0] - gx, feet[i][1] - gy, feet[i][2] - gz) for i in idx]
        sx = sum(r[0] for r in rs)
        sy = sum(r[1] for r in rs)
        sz = sum(r[2] for r in rs)
        xx = sum(r[0] * r[0] for r in rs)
        yy = sum(r[1] * r[1] for r in rs)
        zz = sum(r[2] * r[2] for r in rs)
        xy = sum(r[0] * r[1] for r in rs)
        xz = sum(r[0] * r[2] for r in rs)
        yz = sum(r[1] * r[2] for r in rs)
        eps = 1e-6
        n = len(rs) + eps
        tr = xx + yy + zz + eps
        ss = sx * sx + sy * sy + sz * sz
        # Schur complement C = B − S Sᵀ/n' = B + (s sᵀ − |s|² I)/n'; rhs = M − S F/n' = M − (s × F)/n'
        c00 = tr - xx + (sx * sx - ss) / n
        c11 = tr - yy + (sy * sy - ss) / n
        c22 = tr - zz + (sz * sz - ss) / n
        c01 = -xy + sx * sy / n
        c02 = -xz + sx * sz / n
        c12 = -yz + sy * sz / n
        bx = Mx - (sy * Fz - sz * Fy) / n
        by = My - (sz * Fx - sx * Fz) / n
        bz = Mz - (sx * Fy - sy * Fx) / n
        # symmetric 3x3 solve by the adjugate
        a00, a01, a02 = c11 * c22 - c12 * c12, c02 * c12 - c01 * c22, c01 * c12 - c02 * c11
        a11, a12, a22 = c00 * c22 - c02 * c02, c01 * c02 - c00 * c12, c00 * c11 - c01 * c01
        det = c00 * a00 + c01 * a01 + c02 * a02
        mx = (a00 * bx + a01 * by + a02 * bz) / det
        my = (a01 * bx + a11 * by + a12 * bz) / det
        mz = (a02 * bx + a12 * by + a22 * bz) / det
        # y_F = (F − Sᵀ y_M)/n' = (F + s × y_M)/n';  Δλ_j = y_F − r_j × y_M
        fx = (Fx + sy * mz - sz * my) / n
        fy = (Fy + sz * mx - sx * mz) / n
        fz = (Fz + sx * my - sy * mx) / n
        for i, (x, y, z) in zip(idx, rs):
            out[i] = (fx - (y * mz - z * my), fy - (z * mx - x * mz), fz - (x * my - y * mx))
        return out

    def _cone(self, lam: np.ndarray) -> np.ndarray:
        """(4, 3) forces projected into the friction cone (pushing, |λ_xy| ≤ μ λ_z), by scaling the
        tangential part (a force that pulls becomes zero)."""
        mu, rows = self.config.friction, []
        for lx, ly, lz in lam.tolist():  # four legs: Python floats beat numpy's per-call overhead
            lz = max(lz, 0.0)  # NaN stays NaN, as np.maximum
            t = math.hypot(lx, ly)
            cap = mu * lz
            sc = cap / max(t, 1e-300) if t > cap else 1.0
            rows.append((lx * sc, ly * sc, lz))
        return np.array(rows)

    def _cone_about(self, lam: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """(4, 3) forces projected into the friction cone about each foot's surface normal n_i
        (pushing, |λ_t| ≤ μ λ·n_i), by scaling the tangential part; with n_i = e_z as :meth:`_cone`."""
        ln = np.einsum("ij,ij->i", lam, normals)
        lt = lam - ln[:, None] * normals
        lnp = np.maximum(ln, 0.0)
        t = np.linalg.norm(lt, axis=1)
        cap = self.config.friction * lnp
        scale = np.where(t > cap, cap / np.maximum(t, 1e-300), 1.0)
        return lnp[:, None] * normals + scale[:, None] * lt

    def _wall_feet(self, stance: np.ndarray, normals) -> np.ndarray:
        """(4,) the stance feet on a wall (surface normal's z part below ``wall_normal_z``)."""
        if normals is None:
            return np.zeros(4, dtype=bool)
        return stance & (normals[:, 2] < self.config.wall_normal_z)

    @staticmethod
    def _contact_frames(normals: np.ndarray) -> np.ndarray:
        """(k, 3, 3) rows t_a, t_b, n per foot: t_a horizontal in the surface (n × e_z normalised;
        e_x when n is vertical), t_b = t_a × n (up the surface)."""
        ta = np.cross(normals, np.array([0.0, 0.0, 1.0]))
        nrm = np.linalg.norm(ta, axis=1)
        ta = np.where(nrm[:, None] > 1e-9, ta / np.maximum(nrm, 1e-300)[:, None], np.array([1.0, 0.0, 0.0]))
        tb = np.cross(ta, normals)
        return np.stack([ta, tb, normals], axis=1)

    def _wall_forces(self, lam_st, normals, wall, p_des, v_des, feet_W, feet_v):
        """(λ, F_pd): the wall feet's surface forces with the friction margin (λ_n ≥ |λ_t| / μ_wall) and
        the leg's extra push on each wall foot, a Cartesian PD in its contact frame towards the planned
        position (the normal target ``wall_preload`` m into the surface); other feet unchanged / zero."""
        lam = lam_st.copy()
        F = np.zeros((4, 3))
        n = normals[wall]
        lw = lam[wall]
        ln = np.einsum("ij,ij->i", lw, n)
        lt = lw - ln[:, None] * n
        ln_min = np.linalg.norm(lt, axis=1) / self.config.wall_friction
        lam[wall] = lw + np.maximum(ln_min - ln, 0.0)[:, None] * n
        C = self._contact_frames(n)  # (k, 3, 3)
        e = p_des[wall] - self.config.wall_preload * n - feet_W[wall]
        de = v_des[wall] - feet_v[wall]
        e_c = np.einsum("kij,kj->ki", C, e)
        de_c = np.einsum("kij,kj->ki", C, de)
        F[wall] = np.einsum("kji,kj->ki", C, self._kwall * e_c + self._dwall * de_c)
        return lam, F

    def _normal(self, x, active: _Active, t: float):
        """Torques (leg order), commanded ground forces (12), stance legs (vectorised over the legs)."""
        p, ctx = self._plant, self._ctx
        plan = active.plan
        k, a = plan.step_at(t)
        q_pf, v_pf, f, stance = plan.sample(t)
        r0, r1 = active.r_trunk[k], active.r_trunk[k + 1]
        p.SetPositionsAndVelocities(ctx, x)
        v = x[self._nq:]
        vs = self._vfloat
        omega, v_trunk = v[vs:vs + 3], v[vs + 3:vs + 6]
        tau = -p.CalcGravityGeneralizedForces(ctx)[self._vj]
        X = p.EvalBodyPoseInWorld(ctx, self._trunk)
        R, p_trunk = X.rotation().matrix(), X.translation()
        W, z3, kV = p.world_frame(), self._zero3, JacobianWrtVariable.kV
        J = np.array([p.CalcJacobianTranslationalVelocity(ctx, kV, fr, z3, W, W) for fr in self._feet])  # (4, 3, nv)
        feet_W = np.array([p.CalcPointsPositions(ctx, fr, z3, W)[:, 0] for fr in self._feet])
        Jj = J[self._leg_rows, :, self._vj_leg].transpose(0, 2, 1)  # (4, 3, 3): joint columns per leg
        lam = f.reshape(4, 3) + self._mfg
        normals = None if plan.normals is None else plan.normals[k]
        wall = self._wall_feet(stance, normals)
        on_ground = stance & ~wall
        bal = stance if (self.config.wall_balance or not on_ground.any()) else on_ground
        lam_bal = lam + self._balance(q_pf, v_pf, R, p_trunk, omega, v_trunk, feet_W, bal)
        lam_st = self._cone(lam_bal) if normals is None else self._cone_about(lam_bal, normals)
        if wall.any():
            lam_st, F_wall = self._wall_forces(lam_st, normals, wall, q_pf[6:18].reshape(4, 3),
                                               v_pf[6:18].reshape(4, 3), feet_W, J @ v)
        # force each leg applies to its foot (τ = Jᵀ F): stance −λ + trunk-frame spring; swing PD (− λ)
        qd_leg = v[self._vj_leg]  # (4, 3)
        foot_rel_v = (Jj @ qd_leg[:, :, None])[:, :, 0]  # foot velocity relative to the trunk, world
        F = np.zeros((4, 3))
        if stance.any():
            r_des = r0 + a * (r1 - r0)
            rd_des = (r1 - r0) / plan.h if (t - plan.time) < plan.duration else np.zeros((4, 3))
            r_B = (feet_W - p_trunk) @ R
            F_B = self._kst * (r_des - r_B) + self._dst * (rd_des - foot_rel_v @ R)
            F[stance] = (F_B @ R.T - lam_st)[stance]
            if wall.any():
                F[wall] += F_wall[wall]
        swing = ~stance
        if swing.any():
            p_des, v_des = q_pf[6:18].reshape(4, 3), v_pf[6:18].reshape(4, 3)
            F_sw = self._ksw * (p_des - feet_W) + self._dsw * (v_des - J @ v)
            if self.config.swing_feedforward:
                F_sw = F_sw - lam
            F[swing] = F_sw[swing]
        tau += (F[:, None, :] @ Jj).reshape(12)  # τ_k = J_kᵀ F_k
        lam_out = np.where(stance[:, None], lam_st, 0.0).reshape(12)
        return tau, lam_out, int(stance.sum())

    # ------------------------------------------------------------------ update
    def Update(self, context, state) -> None:
        """The 1 kHz update: joint torques from the active ForcePlan and the state, with diagnostics."""
        c0 = _time.thread_time()
        t = context.get_time()
        x = np.asarray(self.state_port.Eval(context), dtype=float)
        plan = self.plan_port.Eval(context) if self.plan_port.HasValue(context) else None
        if plan is not None and not isinstance(plan, ForcePlan):
            raise TypeError(f"plan input must hold a ForcePlan (or None), got {type(plan).__name__}")
        active: _Active | None = context.get_abstract_state(self._active).get_value()
        if plan is not None and (active is None or active.plan is not plan):
            active = _Active(plan, self._trunk_frame_feet(plan) if plan.finite else None)
            state.get_mutable_abstract_state(self._active).set_value(active)
        quat = x[self._quat:self._quat + 4]
        age = -1.0 if plan is None else t - plan.time
        if not np.isfinite(x).all():
            reason = Reason.NONFINITE_ESTIMATE
        elif abs(float(quat @ quat) - 1.0) > 0.1 or float(np.abs(x[self._nq:]).max()) > self.config.max_speed:
            reason = Reason.IMPLAUSIBLE_ESTIMATE
        elif (self.estimator_status_port.HasValue(context)
              and not float(self.estimator_status_port.Eval(context)[0]) < self.config.estimator_fault_status):
            reason = Reason.ESTIMATOR_FAULT  # also a NaN status
        elif plan is None:
            reason = Reason.NO_PLAN
        elif not plan.finite:
            reason = Reason.NONFINITE_PLAN
        elif age > self.config.stale_after + 1e-9:
            reason = Reason.STALE_PLAN
        else:
            reason = Reason.OK
        stance_legs = 0
        if reason == Reason.OK:
            try:
                tau, lam, stance_legs = self._normal(x, active, t)
                if not (np.isfinite(tau).all() and np.isfinite(lam).all()):
                    reason = Reason.NUMERICAL
            except (RuntimeError, ValueError, FloatingPointError, np.linalg.LinAlgError):
                reason, stance_legs = Reason.NUMERICAL, 0
        if reason != Reason.OK:
            tau, lam = self._safe(x, context), np.tile(self._lambda_stand, 4)
        lim = self.effort_limits
        saturated = int(np.count_nonzero(np.abs(tau) > lim))
        out = np.empty(self._sl_status.stop)
        out[self._slots] = np.minimum(np.maximum(tau, -lim), lim)  # np.clip, without its per-call overhead
        out[self._sl_lam] = lam
        out[self._sl_status] = (NORMAL if reason == Reason.OK else SAFE, int(reason), age if math.isfinite(age) else -1.0,
                                saturated, stance_legs, 1e3 * (_time.thread_time() - c0))
        state.get_mutable_discrete_state(self._out).SetFromVector(out)


def AddGo1ForceController(builder, plant, legs: LegData, config: Go1ForceControllerConfig | None = None, *,
                          model_instance=None, state_port=None, plan_port=None,
                          name: str = "go1_force_controller") -> Go1ForceController:
    """Add a :class:`Go1ForceController` called ``name``, its ``torques`` connected to the plant's
    actuation input; ``state_port`` / ``plan_port`` (output ports) are connected to its
    ``estimated_state`` / ``plan`` inputs when given. Returns the controller."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    ctrl = builder.AddSystem(Go1ForceController(plant, legs, config, model_instance=model_instance))
    ctrl.set_name(name)
    mi = ctrl._trunk.model_instance() if model_instance is None else model_instance
    builder.Connect(ctrl.torques_port, plant.get_actuation_input_port(mi))
    if state_port is not None:
        builder.Connect(state_port, ctrl.state_port)
    if plan_port is not None:
        builder.Connect(plan_port, ctrl.plan_port)
    return ctrl
