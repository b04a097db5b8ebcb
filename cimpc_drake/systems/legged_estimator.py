"""LeggedKalmanFilter: a 1 kHz state estimator for a legged robot on a floating base (issue 13 §2).

The estimate of the plant state (q, v) from the sensors of :mod:`.go1_sensors` (IMU, joint
encoders, optional motion capture), written as a LeafSystem (Drake's
``SteadyStateKalmanFilter`` aborts the process on a MultibodyPlant, see drake-notes).

Structure (as the MIT Cheetah 3 estimator: an attitude filter feeding a linear Kalman
filter on the translational states):

* **Attitude**: the trunk quaternion integrated from the gyroscope, q ← q ⊗ (1, ½ dt ω_B) —
  exactly the update a discrete MultibodyPlant makes for its quaternion joint, so with
  ideal sensors the attitude is exact — and corrected by the motion-capture orientation
  through a multiplicative error-state Kalman filter on the 3-vector attitude error
  (isotropic covariance; process noise from the gyro noise, measurement noise from the
  mocap). Chosen over a full attitude EKF because it keeps the translational filter
  linear with a constant measurement matrix (small per-axis solves per tick), and
  because with a gyro of 0.005 rad/s white noise the uncorrected attitude drifts only
  ~1e-3 rad in 20 s — the mocap correction matters only for yaw over long runs. Without
  mocap the attitude is gyro integration alone (no gravity-direction correction).
* **Translation**: a linear Kalman filter on x = (p, v, f₁…f₄) ∈ R¹⁸ in the world frame
  (trunk origin position and velocity, the four foot centres). Process: the accelerometer
  rotated by the attitude estimate, minus gravity, a_W = R a_B + g, integrated as the
  plant integrates (v ← v + dt a_W, p ← p + dt v); stance feet held still (small
  process noise, ``stance_foot_drift``; the centre of a foot sphere moves as it rolls,
  ω × r e_z, from the gyro and the encoder rates), swing feet free (large,
  ``swing_foot_drift``).
  Measurements every tick: the foot positions relative to the trunk from leg kinematics
  of the encoders, f_i − p = R fk_i(q_enc) (all feet; the swing ones follow it); for
  stance feet the height of a foot centre on the flat ground (``stance_height_std``,
  optional); the mocap position when a frame arrives.
  Every noise is isotropic and each measurement row involves one world axis, so the 18×18
  covariance is block diagonal by axis (exactly, from the diagonal initial covariance on),
  with equal x and y blocks: the filter keeps two 6×6 blocks (x/y, z), one gain for the x
  and y axes, and updates both blocks in one batched solve (the same estimates as the
  full filter, to rounding: measured 5e-15 over a 1.5 s fall and stand).
* **Leg kinematics**: the plant's (a private Context) or a closed form handed in as
  ``kinematics`` (the Go1's, :mod:`cimpc_drake.robots.go1_legs`, as the Go1 diagram does),
  checked against the plant's to 1e-9 when the filter is built.
* **Motion capture latency**: a frame carries its capture time; its innovation is taken
  against the estimate of that time (a history of the last ``mocap_max_delay`` s) and the
  correction applied to the present state with the present gain (the dynamics are
  translation invariant, so a position offset in the past is the same offset now).
* **Contact**: from the ``contact`` input (4 flags, ≥ 0.5 = stance; the plan's schedule)
  when it is connected, else estimated from the predicted foot-centre height above the
  ground (``contact_height``, with hysteresis).
* **Joints**: positions and velocities are the encoders' (the velocity filter is theirs).
* **Faults**: a non-finite IMU or encoder sample holds the last good estimate (status
  HOLDING; more than ``max_bad_samples`` in a row: DIVERGED); a non-finite mocap frame is
  dropped (HOLDING for that tick); an innovation above ``max_innovation``, a position
  standard deviation above ``max_position_std`` or a non-finite result latches DIVERGED
  with the last good estimate held. Outputs are never NaN.

Timing: sensors and filter run at the plant's time step; the outputs are direct
feedthrough of the current sample (one Kalman step from the posterior in the Context,
computed once in a cache entry that the periodic update then commits), so the estimate
describes the plant's current state, with no step of delay.
"""


import math
from dataclasses import asdict, dataclass
from enum import IntEnum
from typing import Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from cimpc_drake.planning.config import load_yaml
from cimpc_drake.systems.go1_sensors import MOCAP_SIZE, _number, _quat_exp, _quat_mul, floating_base_indices

__all__ = ["EstimatorStatus", "LeggedEstimatorConfig", "LeggedKalmanFilter", "PlantLegKinematics", "Go1StateEstimator",
           "AddGo1StateEstimator", "GO1_FEET"]

GO1_FEET = ("FL_foot", "FR_foot", "RL_foot", "RR_foot")


class EstimatorStatus(IntEnum):
    """The ``status`` output."""

    OK = 0
    HOLDING = 1  # a non-finite sample this tick: the last good estimate is held
    DIVERGED = 2  # latched: innovation or covariance blow-up, too many bad samples, non-finite result


@dataclass
class LeggedEstimatorConfig:
    """Estimator settings (loadable from YAML with pydrake's ``yaml_load_typed``).

    Noise levels default to the sensors' (:class:`~.go1_sensors.Go1SensorConfig`);
    :meth:`ideal` is the filter for noise-free sensors (exact dead reckoning).

    Attributes:
        period: filter period (s), the plant's and the sensors' (1 ms).
        gyro_std: gyroscope white noise per sample (rad/s).
        accelerometer_std: accelerometer white noise per sample (m/s²).
        acceleration_model_std: further white acceleration uncertainty (m/s²): attitude
            error times g, unmodelled effects.
        position_drift: process noise on the trunk position (m/√s).
        stance_foot_drift: process noise of a stance foot (m/√s; rolling of the foot
            sphere, slip).
        swing_foot_drift: process noise of a swing foot (m/√s; large: the foot follows
            the kinematics).
        foot_kinematics_std: noise of a relative foot position from the leg kinematics (m).
        stance_height_std: noise of the pseudo-measurement "a stance foot centre is at
            ground_height + foot_radius" (m); None: not used.
        ground_height, foot_radius: the flat ground (m) and the foot sphere radius (m).
        rolling_feet: a stance foot's centre moves as its sphere rolls on the ground,
            ṗ_i = ω_i × (foot_radius e_z), ω_i the foot body's angular velocity from the gyro
            and the encoder rates (else the centre is held still).
        contact_height: foot-centre clearance above the ground below which a foot is in
            contact when contact is estimated (m); it leaves contact above
            contact_height + contact_hysteresis.
        contact_hysteresis: see contact_height (m).
        use_mocap: fuse motion-capture frames when they arrive.
        mocap_position_std, mocap_rotation_std: motion-capture noise (m, rad).
        mocap_max_delay: oldest frame that can be fused (s; the history's length).
        initial_position_std, initial_velocity_std, initial_foot_std, initial_attitude_std:
            the initial estimate's standard deviations (m, m/s, m, rad).
        max_innovation: a foot or mocap innovation above this (m) means divergence.
        max_position_std: a position standard deviation above this (m) means divergence.
        max_bad_samples: consecutive non-finite samples tolerated before DIVERGED.
    """

    period: float = 1e-3
    gyro_std: float = 0.005
    accelerometer_std: float = 0.05
    acceleration_model_std: float = 0.5
    position_drift: float = 1e-3
    stance_foot_drift: float = 0.01
    swing_foot_drift: float = 10.0
    foot_kinematics_std: float = 0.002
    stance_height_std: Optional[float] = 0.003
    ground_height: float = 0.0
    foot_radius: float = 0.02
    rolling_feet: bool = True
    contact_height: float = 0.005
    contact_hysteresis: float = 0.005
    use_mocap: bool = True
    mocap_position_std: float = 0.001
    mocap_rotation_std: float = 0.005
    mocap_max_delay: float = 0.05
    initial_position_std: float = 0.001
    initial_velocity_std: float = 0.01
    initial_foot_std: float = 0.002
    initial_attitude_std: float = 0.005
    max_innovation: float = 0.25
    max_position_std: float = 10.0
    max_bad_samples: int = 50

    def __post_init__(self):
        self.validate()

    def validate(self) -> "LeggedEstimatorConfig":
        """Check every field; ValueError naming the field."""
        _number("period", self.period, lo=1e-5, hi=0.1)
        for name in ("gyro_std", "accelerometer_std", "acceleration_model_std", "position_drift",
                     "mocap_position_std", "mocap_rotation_std", "initial_position_std", "initial_velocity_std",
                     "initial_foot_std", "initial_attitude_std", "foot_radius", "contact_hysteresis"):
            _number(name, getattr(self, name), lo=0.0)
        for name in ("stance_foot_drift", "swing_foot_drift", "foot_kinematics_std", "max_innovation",
                     "max_position_std", "mocap_max_delay"):
            if _number(name, getattr(self, name), lo=0.0) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.stance_height_std is not None and _number("stance_height_std", self.stance_height_std, lo=0.0) <= 0:
            raise ValueError(f"stance_height_std must be positive or None, got {self.stance_height_std!r}")
        _number("ground_height", self.ground_height)
        _number("contact_height", self.contact_height)
        for name in ("use_mocap", "rolling_feet"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
        if (not isinstance(self.max_bad_samples, (int, np.integer)) or isinstance(self.max_bad_samples, bool)
                or self.max_bad_samples < 0):
            raise ValueError(f"max_bad_samples must be an integer >= 0, got {self.max_bad_samples!r}")
        return self

    @classmethod
    def ideal(cls, **overrides) -> "LeggedEstimatorConfig":
        """The filter for noise-free sensors: no IMU or initial uncertainty, so the trunk
        state is dead reckoning (exact on a discrete plant) and the measurements only
        place the feet; no flat-ground pseudo-measurement."""
        base = dict(gyro_std=0.0, accelerometer_std=0.0, acceleration_model_std=0.0, position_drift=0.0,
                    foot_kinematics_std=1e-9, stance_height_std=None, mocap_position_std=1e-9,
                    mocap_rotation_std=1e-9, initial_position_std=0.0, initial_velocity_std=0.0,
                    initial_attitude_std=0.0, initial_foot_std=0.0)
        base.update(overrides)
        return cls(**base)

    @classmethod
    def from_yaml(cls, source: str) -> "LeggedEstimatorConfig":
        """Load from a YAML file path or YAML text; fields left out keep their defaults."""
        return load_yaml(cls, source).validate()

    def as_dict(self) -> dict:
        """The config's fields as a dict."""
        return asdict(self)


def _rotation(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=float).tolist()
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _quat_log(q) -> np.ndarray:
    """Rotation vector of a unit quaternion (shortest)."""
    q = q if q[0] >= 0 else -q
    s = float(np.linalg.norm(q[1:]))
    if s < 1e-12:
        return 2.0 * q[1:]
    return 2.0 * math.atan2(s, q[0]) / s * q[1:]


class PlantLegKinematics:
    """Foot kinematics relative to the floating base from a MultibodyPlant (a private Context:
    the base at the world origin, so world = base frame): the default of
    :class:`LeggedKalmanFilter`; a closed-form object with the same two methods can replace it
    (:class:`~cimpc_drake.robots.go1_legs.Go1LegKinematics` for the Go1)."""

    def __init__(self, plant, base_body: str, feet):
        self._plant = plant
        self._qb, self._vb, self._qj, self._vj = floating_base_indices(plant, plant.GetBodyByName(base_body))
        self._ctx = plant.CreateDefaultContext()
        self._q = plant.GetPositions(self._ctx).copy()
        self._q[self._qb] = [1, 0, 0, 0, 0, 0, 0]
        self._v = np.zeros(plant.num_velocities())
        self._feet = [plant.GetFrameByName(f) for f in feet]

    def foot_offsets(self, qj) -> np.ndarray:
        """(nf, 3) foot centres in the base frame at joint angles ``qj``."""
        self._q[self._qj] = qj
        self._plant.SetPositions(self._ctx, self._q)
        return np.array([f.CalcPoseInWorld(self._ctx).translation() for f in self._feet])

    def foot_spin(self, qj, vj, w_b) -> np.ndarray:
        """(nf, 3) angular velocities of the foot bodies in the base frame (base turning at
        ``w_b``, base frame; joints at ``qj`` moving at ``vj``)."""
        self._q[self._qj] = qj
        self._plant.SetPositions(self._ctx, self._q)
        self._v[self._vb[:3]] = w_b
        self._v[self._vj] = vj
        self._plant.SetVelocities(self._ctx, self._v)
        return np.array([self._plant.EvalBodySpatialVelocityInWorld(self._ctx, f.body()).rotational()
                         for f in self._feet])


def _check_kinematics(kin, reference, plant, qj, *, samples: int = 8, tol: float = 1e-9) -> None:
    """ValueError naming ``kinematics`` unless ``kin`` agrees with ``reference`` (the plant's) to
    ``tol`` (m, rad/s) at ``samples`` random joint states within the plant's position limits."""
    lo = np.asarray(plant.GetPositionLowerLimits())[qj]
    hi = np.asarray(plant.GetPositionUpperLimits())[qj]
    lo, hi = np.where(np.isfinite(lo), lo, -math.pi), np.where(np.isfinite(hi), hi, math.pi)
    rng = np.random.default_rng(0)
    for _ in range(samples):
        q = rng.uniform(lo, hi)
        v = rng.uniform(-10.0, 10.0, len(qj))
        w = rng.uniform(-3.0, 3.0, 3)
        try:
            err = max(float(np.max(np.abs(np.asarray(kin.foot_offsets(q)) - reference.foot_offsets(q)))),
                      float(np.max(np.abs(np.asarray(kin.foot_spin(q, v, w)) - reference.foot_spin(q, v, w)))))
        except (ValueError, IndexError, TypeError) as exc:
            raise ValueError(f"kinematics: does not evaluate on this plant's joints ({exc})") from None
        if not err <= tol:
            raise ValueError(f"kinematics: disagrees with the plant's leg kinematics by {err:.3g} (tolerance {tol:g})")


class LeggedKalmanFilter(LeafSystem):
    """The estimator (see the module docstring).

    Inputs: ``imu_acceleration`` (3), ``imu_angular_velocity`` (3), ``joint_positions``
    (nj), ``joint_velocities`` (nj), ``mocap`` (8, optional), ``contact`` (nf flags,
    optional: estimated when not connected). Outputs: ``estimated_state`` (the plant's
    state layout, nq + nv), ``contact`` (nf, 1 = stance), ``foot_positions`` (3 nf, world),
    ``status`` (1, :class:`EstimatorStatus`).

    Args:
        plant: the finalized MultibodyPlant whose state is estimated (its kinematics give
            the foot positions relative to the base; a private Context is used).
        config: :class:`LeggedEstimatorConfig`.
        base_body: the floating base (the IMU sits at its origin).
        feet: frames of the foot centres.
        initial_state: the plant state of the initial estimate (None: the plant's default).
        kinematics: the feet relative to the base, an object with ``foot_offsets(qj)`` and
            ``foot_spin(qj, vj, w_b)`` (base frame, see :class:`PlantLegKinematics`), e.g. a
            closed form (checked against the plant's to 1e-9 here: ValueError otherwise); None:
            the plant's.
    """

    def __init__(self, plant, config: LeggedEstimatorConfig | None = None, *, base_body: str = "trunk",
                 feet=GO1_FEET, initial_state=None, kinematics=None):
        super().__init__()
        cfg = LeggedEstimatorConfig() if config is None else config
        if not isinstance(cfg, LeggedEstimatorConfig):
            raise TypeError(f"config must be a LeggedEstimatorConfig, got {type(cfg).__name__}")
        cfg.validate()
        if abs(plant.time_step() - cfg.period) > 1e-12:
            raise ValueError(f"period: the filter runs at the plant's time step; period = {cfg.period:g} s, "
                             f"plant time step = {plant.time_step():g} s")
        if not plant.HasBodyNamed(base_body):
            raise ValueError(f"base_body {base_body!r} is not a body of the plant")
        feet = tuple(feet)
        for f in feet:
            if not plant.HasFrameNamed(f):
                raise ValueError(f"feet: frame {f!r} is not a frame of the plant")
        self.config = cfg
        self._plant = plant
        self._qb, self._vb, self._qj, self._vj = floating_base_indices(plant, plant.GetBodyByName(base_body))
        self._nq, self._nv = plant.num_positions(), plant.num_velocities()
        self._nj, self._nf = len(self._qj), len(feet)
        self._kinematics = PlantLegKinematics(plant, base_body, feet)
        if kinematics is not None:
            for name in ("foot_offsets", "foot_spin"):
                if not callable(getattr(kinematics, name, None)):
                    raise TypeError(f"kinematics must have foot_offsets(qj) and foot_spin(qj, vj, w_b) methods, "
                                    f"got {type(kinematics).__name__}")
            _check_kinematics(kinematics, self._kinematics, plant, self._qj)
            self._kinematics = kinematics
        self._gravity = np.array(plant.gravity_field().gravity_vector())
        self._patterns = {}  # contact pattern -> (H, z tail, R diagonal, Q) of the tick
        self._base = plant.GetBodyByName(base_body).body_frame()
        self._feet = [plant.GetFrameByName(f) for f in feet]
        nf, n = self._nf, 6 + 3 * len(feet)
        self._n = n
        m = self._m = 2 + nf  # states per axis: position, velocity, the feet
        # per axis (every noise is isotropic, so the covariance is block diagonal by axis and
        # the x and y blocks are equal): relative foot measurement H (nf × m), trunk Q
        self._H = np.zeros((nf, m))
        self._H[:, 0] = -1.0
        self._H[:, 2:] = np.eye(nf)
        dt = cfg.period
        sa2 = cfg.accelerometer_std ** 2 + cfg.acceleration_model_std ** 2
        self._Qtrunk = np.zeros((m, m))  # G = (dt², dt): sa2 G Gᵀ, plus the position drift
        self._Qtrunk[0:2, 0:2] = sa2 * np.outer([dt * dt, dt], [dt * dt, dt])
        self._Qtrunk[0, 0] += cfg.position_drift ** 2 * dt
        self._q_stance, self._q_swing = cfg.stance_foot_drift ** 2 * dt, cfg.swing_foot_drift ** 2 * dt
        self._nhist = int(math.ceil(cfg.mocap_max_delay / dt)) + 2
        # discrete state layout
        lay, k = {}, 0
        for name, size in (("primed", 1), ("stamp", 1), ("status", 1), ("bad", 1), ("mocap_t", 1), ("Pth", 1),
                           ("quat", 4), ("x", n), ("P", 2 * m * m), ("contact", nf), ("out", self._nq + self._nv),
                           ("hist", 8 * self._nhist)):
            lay[name] = slice(k, k + size)
            k += size
        self._lay, self._size = lay, k
        self._default = self._initial_vector(plant.GetPositionsAndVelocities(plant.CreateDefaultContext())
                                             if initial_state is None else initial_state)
        self._state = self.DeclareDiscreteState(self._default)
        self.DeclarePeriodicUnrestrictedUpdateEvent(dt, 0.0, self.Update)

        self.imu_acceleration_port = self.DeclareVectorInputPort("imu_acceleration", 3)
        self.imu_angular_velocity_port = self.DeclareVectorInputPort("imu_angular_velocity", 3)
        self.joint_positions_port = self.DeclareVectorInputPort("joint_positions", self._nj)
        self.joint_velocities_port = self.DeclareVectorInputPort("joint_velocities", self._nj)
        self.mocap_port = self.DeclareVectorInputPort("mocap", MOCAP_SIZE)
        self.contact_input_port = self.DeclareVectorInputPort("contact", nf)
        self._step = self.DeclareCacheEntry(
            "kalman step", ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(k)), calc=self._CalcStep),
            {self.xd_ticket(), self.all_input_ports_ticket()})
        pre = {self._step.ticket()}
        self.estimated_state_port = self.DeclareVectorOutputPort(
            "estimated_state", self._nq + self._nv, self.CalcEstimatedState, prerequisites_of_calc=pre)
        self.contact_port = self.DeclareVectorOutputPort("contact", nf, self.CalcContact, prerequisites_of_calc=pre)
        self.foot_positions_port = self.DeclareVectorOutputPort(
            "foot_positions", 3 * nf, self.CalcFootPositions, prerequisites_of_calc=pre)
        self.status_port = self.DeclareVectorOutputPort("status", 1, self.CalcStatus, prerequisites_of_calc=pre)

    # -- initial estimate --------------------------------------------------------------------
    @property
    def kinematics(self):
        """The leg kinematics in use (:class:`PlantLegKinematics` or the one given)."""
        return self._kinematics

    def _initial_vector(self, x0) -> np.ndarray:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (self._nq + self._nv,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"initial_state must be {self._nq + self._nv} finite numbers (the plant state), "
                             f"got shape {x0.shape}")
        cfg, L, n, nf = self.config, self._lay, self._n, self._nf
        s = np.zeros(self._size)
        quat = x0[self._qb[:4]] / np.linalg.norm(x0[self._qb[:4]])
        R = _rotation(quat)
        p, v = x0[self._qb[4:]], x0[self._nq + self._vb[3:]]
        feet = p + self._kinematics.foot_offsets(x0[self._qj]) @ R.T
        s[L["quat"]] = quat
        s[L["x"]] = np.concatenate([p, v, feet.ravel()])
        P0 = np.diag(np.concatenate([[cfg.initial_position_std ** 2, cfg.initial_velocity_std ** 2],
                                     np.full(nf, cfg.initial_foot_std ** 2)])).ravel()
        s[L["P"]] = np.concatenate([P0, P0])
        s[L["Pth"]] = cfg.initial_attitude_std ** 2
        s[L["mocap_t"]] = -1.0
        s[L["contact"]] = 1.0
        s[L["out"]] = x0
        s[L["out"]][self._qb[:4]] = quat
        s[L["hist"]][0::8] = -1e9
        assert n == len(s[L["x"]])
        return s

    def SetInitialEstimate(self, context, x0) -> None:  # noqa: N802 - pydrake style
        """Reset ``context`` (this system's) to the initial estimate of plant state ``x0``
        (status OK; the next update starts the filter there)."""
        context.get_mutable_discrete_state(self._state).SetFromVector(self._initial_vector(x0))

    # -- the Kalman step (cache) -------------------------------------------------------------
    def _CalcStep(self, context, value) -> None:  # noqa: N802
        s = context.get_discrete_state(self._state).value().copy()
        value.set_value(self._step_vector(context, s))

    def _inputs(self, context):
        acc = self.imu_acceleration_port.Eval(context)
        gyr = self.imu_angular_velocity_port.Eval(context)
        qj = self.joint_positions_port.Eval(context)
        vj = self.joint_velocities_port.Eval(context)
        return acc, gyr, qj, vj

    def _step_vector(self, context, s) -> np.ndarray:
        cfg, L, nf, m = self.config, self._lay, self._nf, self._m
        acc, gyr, qj, vj = self._inputs(context)
        good = math.isfinite(float(acc.sum() + gyr.sum() + qj.sum() + vj.sum()))  # inf − inf is NaN
        if s[L["primed"].start] == 0.0:  # the initial estimate describes this sample
            if good:
                self._write_output(s, s[L["quat"]], s[L["x"]], qj, vj, gyr)
            return s
        i_stamp = L["stamp"].start
        s[i_stamp] += cfg.period
        if s[L["status"].start] == EstimatorStatus.DIVERGED:
            return s
        if not good:
            return self._hold(s)
        dt = cfg.period
        w, a, b, c = s[L["quat"]].tolist()  # q ⊗ (1, ½ dt ω), in Python floats
        gx, gy, gz = (0.5 * dt * gyr).tolist()
        qw, qx, qy, qz = (w - a * gx - b * gy - c * gz, w * gx + a + b * gz - c * gy,
                          w * gy - a * gz + b + c * gx, w * gz + a * gy - b * gx + c)
        nrm = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        quat = np.array([qw * nrm, qx * nrm, qy * nrm, qz * nrm])
        R = _rotation(quat)
        Pth = s[L["Pth"].start] + (cfg.gyro_std * dt) ** 2
        X = s[L["x"]].reshape(m, 3).copy()  # rows: p, v, feet; columns: world x, y, z
        x = X.reshape(-1)  # the same numbers in the (p, v, f_1 … f_nf) layout
        P = s[L["P"]].reshape(2, m, m).copy()  # covariances of an axis' (p, v, f): x and y (equal), z
        # prediction: a_W = R a_B + g, integrated as the plant does
        X[1] += dt * (R @ acc + self._gravity)
        X[0] += dt * X[1]
        r = self._kinematics.foot_offsets(qj) @ R.T  # (nf, 3) feet relative to the trunk, world frame
        contact = self._contact(context, s, x, r)
        if cfg.rolling_feet and cfg.foot_radius > 0:  # a stance sphere rolls: ṗ_centre = ω × r e_z
            w = self._kinematics.foot_spin(qj, vj, gyr) @ R.T
            st = (contact > 0.5) * (dt * cfg.foot_radius)
            X[2:, 0] += st * w[:, 1]
            X[2:, 1] -= st * w[:, 0]
        Q, H, Rm, z_tail, st_idx = self._pattern(contact)
        # P ← F P Fᵀ + Q, F = I + dt e_p e_vᵀ (in place: rows, then columns)
        P[:, 0] += dt * P[:, 1]
        P[:, :, 0] += dt * P[:, :, 1]
        P += Q
        # leg kinematics f_i − p = R fk_i(q) (+ stance foot heights on the ground, z)
        y = r - (X[2:] - X[0])  # (nf, 3) innovations of the relative foot positions
        y_tail = z_tail - X[2 + st_idx, 2]
        if not np.abs(y).max() <= cfg.max_innovation:  # also NaN (a non-finite y_tail: caught below)
            return self._diverged(s)
        # one batched update of the two blocks (H, R padded to 2 nf rows: a zero row with R = 1
        # changes nothing); x and y share one gain (the same H, R and covariance)
        PHt = P @ H.transpose(0, 2, 1)
        K = np.linalg.solve(H @ PHt + Rm, PHt.transpose(0, 2, 1)).transpose(0, 2, 1)  # (2, m, 2 nf)
        X[:, :2] += K[0, :, :nf] @ y[:, :2]
        X[:, 2] += K[1, :, :nf] @ y[:, 2] + K[1][:, nf + st_idx] @ y_tail
        P -= K @ PHt.transpose(0, 2, 1)
        P = 0.5 * (P + P.transpose(0, 2, 1))
        bad = False
        # motion capture
        frame = self.mocap_port.Eval(context) if cfg.use_mocap and self.mocap_port.HasValue(context) else None
        if frame is not None and (not np.isfinite(frame[0]) or frame[0] > s[L["mocap_t"].start]):
            s[L["mocap_t"]] = frame[0] if np.isfinite(frame[0]) else s[L["mocap_t"].start]
            if not np.all(np.isfinite(frame)):
                bad = True
            elif frame[0] >= 0:
                past = self._history(s, frame[0])
                if past is not None:
                    ym = frame[5:8] - past[1:4]
                    if np.max(np.abs(ym)) > cfg.max_innovation:
                        return self._diverged(s)
                    rm = cfg.mocap_position_std ** 2  # per axis: H = e_p
                    k = P[:, :, 0] / (P[:, :1, 0] + rm)  # (2, m)
                    X[:, :2] += np.outer(k[0], ym[:2])
                    X[:, 2] += k[1] * ym[2]
                    P -= k[:, :, None] * P[:, None, 0, :]
                    qz = frame[1:5] / np.linalg.norm(frame[1:5])
                    dth = _quat_log(_quat_mul(past[4:8] * np.array([1, -1, -1, -1]), qz))
                    K = Pth / (Pth + cfg.mocap_rotation_std ** 2) if Pth > 0 else 0.0
                    quat = _quat_mul(quat, _quat_exp(K * dth))
                    quat /= np.linalg.norm(quat)
                    Pth = (1.0 - K) * Pth
                    R = None  # the attitude moved: the output's rotation is recomputed
        if (not math.isfinite(float(x.sum() + P.sum()))  # inf − inf is NaN
                or max(P[0, 0, 0], P[1, 0, 0]) > cfg.max_position_std ** 2):
            return self._diverged(s)
        s[L["quat"]], s[L["x"]], s[L["P"]], s[L["Pth"]] = quat, x, P.ravel(), Pth
        s[L["contact"]] = contact
        s[L["status"]] = EstimatorStatus.HOLDING if bad else EstimatorStatus.OK
        s[L["bad"]] = 0.0
        self._write_output(s, quat, x, qj, vj, gyr, R)
        self._push_history(s, quat, x)
        return s

    def _pattern(self, contact):
        """(Q, H, R, z tail, stance feet) of the per-axis filter for a contact pattern (cached:
        2^nf patterns): Q of every axis; H (2, 2 nf, m) and R (2, 2 nf, 2 nf) of the x/y block
        (the relative feet) and of the z block (the relative feet, then the stance foot heights),
        padded with zero rows of unit noise; the heights of the stance feet."""
        key = tuple(contact > 0.5)
        got = self._patterns.get(key)
        if got is None:
            cfg, m, nf = self.config, self._m, self._nf
            stance = np.array(key)
            Q = self._Qtrunk.copy()
            Q[2:, 2:] += np.diag(np.where(stance, self._q_stance, self._q_swing))
            H = np.zeros((2, 2 * nf, m))
            H[:, :nf] = self._H
            Rm = np.tile(np.eye(2 * nf), (2, 1, 1))
            Rm[:, :nf, :nf] *= cfg.foot_kinematics_std ** 2
            z_tail, st = np.zeros(0), np.zeros(0, int)
            if cfg.stance_height_std is not None and stance.any():
                st = np.flatnonzero(stance)
                H[1, nf + st, 2 + st] = 1.0
                Rm[1, nf + st, nf + st] = cfg.stance_height_std ** 2
                z_tail = np.full(len(st), cfg.ground_height + cfg.foot_radius)
            got = self._patterns[key] = (Q, H, Rm, z_tail, st)
        return got

    def _contact(self, context, s, x, r) -> np.ndarray:
        cfg = self.config
        if self.contact_input_port.HasValue(context):
            c = self.contact_input_port.Eval(context)
            if np.all(np.isfinite(c)):
                return (c >= 0.5).astype(float)
        clearance = x[2] + r[:, 2] - cfg.ground_height - cfg.foot_radius
        prev = s[self._lay["contact"]]
        return np.where(prev > 0.5, clearance < cfg.contact_height + cfg.contact_hysteresis,
                        clearance < cfg.contact_height).astype(float)

    def _write_output(self, s, quat, x, qj, vj, gyr, R=None):
        if not hasattr(self, "_o_idx"):  # indices into s of the output's parts
            o = self._lay["out"].start
            self._o_idx = (o + self._qb[:4], o + self._qb[4:], o + self._qj, o + self._nq + self._vb[:3],
                           o + self._nq + self._vb[3:], o + self._nq + self._vj)
        i_quat, i_p, i_qj, i_w, i_v, i_vj = self._o_idx
        s[i_quat] = quat
        s[i_p] = x[0:3]
        s[i_qj] = qj
        s[i_w] = (_rotation(quat) if R is None else R) @ gyr
        s[i_v] = x[3:6]
        s[i_vj] = vj

    def _push_history(self, s, quat, x):
        h = s[self._lay["hist"]].reshape(self._nhist, 8)
        h[:-1] = h[1:].copy()
        h[-1] = np.concatenate([[s[self._lay["stamp"].start]], x[0:3], quat])

    def _history(self, s, t):
        h = s[self._lay["hist"]].reshape(self._nhist, 8)
        k = int(np.argmin(np.abs(h[:, 0] - t)))
        return h[k] if abs(h[k, 0] - t) < 0.5 * self.config.period else None

    def _hold(self, s):
        L = self._lay
        s[L["bad"]] += 1
        s[L["status"]] = (EstimatorStatus.DIVERGED if s[L["bad"].start] > self.config.max_bad_samples
                          else EstimatorStatus.HOLDING)
        return s

    def _diverged(self, s):
        s[self._lay["status"]] = EstimatorStatus.DIVERGED
        return s

    # -- outputs and the update --------------------------------------------------------------
    def CalcEstimatedState(self, context, out):
        """The estimated plant state (q, v)."""
        out.SetFromVector(self._step.Eval(context)[self._lay["out"]])

    def CalcContact(self, context, out):
        """The contact pattern the filter uses."""
        out.SetFromVector(self._step.Eval(context)[self._lay["contact"]])

    def CalcFootPositions(self, context, out):
        """The estimated foot positions (the filter's states after the trunk's six)."""
        out.SetFromVector(self._step.Eval(context)[self._lay["x"]][6:])

    def CalcStatus(self, context, out):
        """The filter's status vector."""
        out.SetFromVector(self._step.Eval(context)[self._lay["status"]])

    def Update(self, context, state):
        """The 1 kHz update: stores this tick's filter step (primed on the first tick)."""
        s = self._step.Eval(context).copy()
        L = self._lay
        if s[L["primed"].start] == 0.0:
            s[L["primed"]] = 1.0
            s[L["stamp"]] = context.get_time()
            self._push_history(s, s[L["quat"]], s[L["x"]])
        state.get_mutable_discrete_state(self._state).SetFromVector(s)


def Go1StateEstimator(plant, config: LeggedEstimatorConfig | None = None, *, initial_state=None,
                      kinematics=None) -> LeggedKalmanFilter:
    """The :class:`LeggedKalmanFilter` of the Go1 (base ``trunk``, feet FL FR RL RR); ``kinematics``:
    e.g. the closed form :class:`~cimpc_drake.robots.go1_legs.Go1LegKinematics` (None: the plant's)."""
    return LeggedKalmanFilter(plant, config, base_body="trunk", feet=GO1_FEET, initial_state=initial_state,
                              kinematics=kinematics)


def AddGo1StateEstimator(builder, plant, sensors, config: LeggedEstimatorConfig | None = None, *,
                         initial_state=None, contact_port=None, name: str = "go1_estimator",
                         kinematics=None) -> LeggedKalmanFilter:
    """Add a :func:`Go1StateEstimator` to ``builder`` fed by ``sensors`` (a
    :class:`~.go1_sensors.Go1Sensors`); ``contact_port``: an output port of 4 contact
    flags (the plan's schedule), None: contact is estimated; ``kinematics``: see
    :class:`LeggedKalmanFilter` (None: the plant's)."""
    est = Go1StateEstimator(plant, config, initial_state=initial_state, kinematics=kinematics)
    scfg = getattr(sensors, "config", None)
    if scfg is not None and scfg.mocap and est.config.use_mocap and scfg.mocap_latency > est.config.mocap_max_delay:
        raise ValueError(f"mocap_max_delay ({est.config.mocap_max_delay:g} s) must cover the sensors' mocap_latency "
                         f"({scfg.mocap_latency:g} s), else no frame could be fused")
    est = builder.AddSystem(est)
    est.set_name(name)
    pairs = [(sensors.imu_acceleration_port, est.imu_acceleration_port),
             (sensors.imu_angular_velocity_port, est.imu_angular_velocity_port),
             (sensors.joint_positions_port, est.joint_positions_port),
             (sensors.joint_velocities_port, est.joint_velocities_port),
             (sensors.mocap_port, est.mocap_port)]
    for src, dst in pairs:
        if src.size() != dst.size():
            raise ValueError(f"sensors: port {src.get_name()!r} has size {src.size()}, the estimator's "
                             f"{dst.get_name()!r} needs {dst.size()}")
        builder.Connect(src, dst)
    if contact_port is not None:
        if contact_port.size() != est.contact_input_port.size():
            raise ValueError(f"contact_port must have size {est.contact_input_port.size()} (one flag per foot), "
                             f"got {contact_port.size()}")
        builder.Connect(contact_port, est.contact_input_port)
    return est
