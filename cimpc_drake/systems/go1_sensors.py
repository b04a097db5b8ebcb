"""Go1Sensors: the Go1's sensors on a discrete MultibodyPlant (issue 13 §1, the paper's §V-B setup).

What the hardware gives, sampled at 1 kHz:

* an IMU on the trunk: Drake's :class:`~pydrake.systems.sensors.Accelerometer` (proper
  acceleration, ``R_BW (a_WB − g)``, in the trunk frame) and
  :class:`~pydrake.systems.sensors.Gyroscope` (``R_BW ω_WB``), at the trunk origin, plus
  white noise;
* joint encoders: positions with white noise, quantised to the encoder resolution;
  velocities by first-order low-pass filtered finite differences of the measured
  positions (the hardware has no tachometers);
* optional motion capture: the trunk pose (quaternion wxyz, position) at ``mocap_rate_hz``
  with ``mocap_latency``, position and small-rotation noise. Its output is
  ``(t_capture, qw, qx, qy, qz, x, y, z)``, ``t_capture < 0`` before the first frame.

Sampling: the sensors' periodic discrete update runs at ``period``, which must be the
plant's time step. The plant's state (and its body accelerations, which a discrete plant
reports for the step just taken, without feedthrough from the actuation) is itself
piecewise constant at that rate, so the outputs — the plant quantity plus the noise
drawn for this sample, held in the Context — are zero-order held 1 kHz samples
without a step of delay. Encoder filter states and motion-capture frames in flight are
discrete state too.

Noise: a counter-based generator (SplitMix64 of ``seed`` and the sample counter, normals
by Box-Muller); its state is the counter in the Context, so a run is reproducible from
the seed and a copied Context continues the same stream. ``noise = False`` turns every
noise and the quantisation off (exact samples).
"""


import math
from dataclasses import asdict, dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem, ValueProducer
from pydrake.systems.sensors import Accelerometer, Gyroscope

from cimpc_drake.planning.config import load_yaml

__all__ = ["Go1SensorConfig", "Go1Sensors", "AddGo1Sensors", "MOCAP_SIZE", "counter_normals", "counter_normals_block",
           "floating_base_indices"]

#: size of the motion-capture output: (t_capture, quaternion wxyz, position)
MOCAP_SIZE = 8
_NOISE = 24  # gyro 3, accelerometer 3, encoders 12, mocap position 3 and rotation 3
_NOISE_BLOCK = 1000  # noise samples generated at once (a pure function of the counter: memoised per block)


@dataclass
class Go1SensorConfig:
    """Sensor settings (loadable from YAML with pydrake's ``yaml_load_typed``).

    Attributes:
        period: sample period (s); must equal the plant's time step (default 1 ms, 1 kHz).
        noise: False: no noise and no quantisation anywhere (exact samples).
        seed: seed of the noise stream (integer ≥ 0).
        gyro_std: gyroscope white noise per axis (rad/s), default 0.005.
        accelerometer_std: accelerometer white noise per axis (m/s²), default 0.05.
        encoder_std: joint encoder white noise (rad), default 1e-3.
        encoder_resolution: quantisation step of the joint encoders (rad), default
            2π/65536 (a 16-bit joint-side count); 0: none.
        velocity_cutoff_hz: cut-off of the first-order low-pass filter on the encoder
            finite differences (Hz), default 100; 0: raw differences (exact on a
            discrete plant with ``noise`` off).
        mocap: whether the motion capture is present.
        mocap_rate_hz: motion-capture frame rate, 100-360 Hz (frames are taken on the
            sensor clock at this average rate), default 200.
        mocap_latency: delay from capture to delivery (s), one ``period`` to 0.1 s,
            default 0.010.
        mocap_position_std: position noise per axis (m), default 0.001.
        mocap_rotation_std: rotation noise per axis (rad, a small rotation applied in the
            trunk frame), default 0.005.
    """

    period: float = 1e-3
    noise: bool = True
    seed: int = 0
    gyro_std: float = 0.005
    accelerometer_std: float = 0.05
    encoder_std: float = 1e-3
    encoder_resolution: float = 2.0 * math.pi / 65536
    velocity_cutoff_hz: float = 100.0
    mocap: bool = True
    mocap_rate_hz: float = 200.0
    mocap_latency: float = 0.010
    mocap_position_std: float = 0.001
    mocap_rotation_std: float = 0.005

    def __post_init__(self):
        self.validate()

    def validate(self) -> "Go1SensorConfig":
        """Check every field; ValueError naming the field."""
        for name in ("noise", "mocap"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
        if not isinstance(self.seed, (int, np.integer)) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        _number("period", self.period, lo=1e-5, hi=0.1)
        for name in ("gyro_std", "accelerometer_std", "encoder_std", "encoder_resolution", "velocity_cutoff_hz",
                     "mocap_position_std", "mocap_rotation_std"):
            _number(name, getattr(self, name), lo=0.0)
        _number("mocap_rate_hz", self.mocap_rate_hz, lo=100.0, hi=360.0)
        _number("mocap_latency", self.mocap_latency, lo=0.0, hi=0.1)
        if self.mocap_latency < self.period - 1e-12:
            raise ValueError(f"mocap_latency must be at least one period ({self.period:g} s), "
                             f"got {self.mocap_latency!r}")
        return self

    @classmethod
    def from_yaml(cls, source: str) -> "Go1SensorConfig":
        """Load from a YAML file path or YAML text; fields left out keep their defaults."""
        return load_yaml(cls, source).validate()

    def as_dict(self) -> dict:
        """The config's fields as a dict."""
        return asdict(self)


def _number(name: str, value, *, lo: float | None = None, hi: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x) or (lo is not None and x < lo) or (hi is not None and x > hi):
        rng = ("" if lo is None and hi is None else f" in [{lo:g}, {hi:g}]" if lo is not None and hi is not None
               else f" >= {lo:g}" if lo is not None else f" <= {hi:g}")
        raise ValueError(f"{name} must be a finite number{rng}, got {value!r}")
    return x


_U64 = np.uint64
_GOLDEN, _M1, _M2 = _U64(0x9E3779B97F4A7C15), _U64(0xBF58476D1CE4E5B9), _U64(0x94D049BB133111EB)


def _mix(z: np.ndarray) -> np.ndarray:
    z = (z ^ (z >> _U64(30))) * _M1
    z = (z ^ (z >> _U64(27))) * _M2
    return z ^ (z >> _U64(31))


def counter_normals(seed: int, counter: int, n: int) -> np.ndarray:
    """``n`` standard normals, a pure function of (seed, counter): SplitMix64 of the sample
    index (seed-keyed), Box-Muller on pairs of 53-bit uniforms."""
    return counter_normals_block(seed, counter, 1, n)[0]


def counter_normals_block(seed: int, counter: int, count: int, n: int) -> np.ndarray:
    """(count, n): row j is :func:`counter_normals` ``(seed, counter + j, n)``, generated at once
    (the sample indices of consecutive counters are contiguous)."""
    m = 2 * ((n + 1) // 2)
    key = _mix(np.array([seed], dtype=_U64) * _GOLDEN + _U64(1))
    idx = np.arange(m * int(count), dtype=_U64) + _U64(int(counter) * m)
    z = _mix(key + (idx + _U64(1)) * _GOLDEN)
    u = ((z >> _U64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)).reshape(int(count), m)
    u1, u2 = 1.0 - u[:, 0::2], u[:, 1::2]
    r = np.sqrt(-2.0 * np.log(u1))
    return np.concatenate([r * np.cos(2 * math.pi * u2), r * np.sin(2 * math.pi * u2)], axis=1)[:, :n]


def floating_base_indices(plant, base_body):
    """(q indices of the base quaternion+position (7), v indices of ω, v (6), joint q indices,
    joint v indices) of a plant whose only floating body is ``base_body``."""
    if not base_body.is_floating_base_body():
        raise ValueError(f"base_body: {base_body.name()!r} is not a floating body of the plant")
    q0, v0 = base_body.floating_positions_start(), base_body.floating_velocities_start_in_v()
    qb, vb = np.arange(q0, q0 + 7), np.arange(v0, v0 + 6)
    qj = np.setdiff1d(np.arange(plant.num_positions()), qb)
    vj = np.setdiff1d(np.arange(plant.num_velocities()), vb)
    if len(qj) != len(vj):
        raise ValueError("plant: only the base may be a floating body (joint positions and velocities "
                         f"differ in number: {len(qj)} vs {len(vj)})")
    return qb, vb, qj, vj


def _quat_mul(a, b):
    w1, x1, y1, z1 = np.asarray(a, dtype=float).tolist()  # Python floats: cheaper than numpy scalars
    w2, x2, y2, z2 = np.asarray(b, dtype=float).tolist()
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _quat_exp(theta):
    a = float(np.linalg.norm(theta))
    if a < 1e-12:
        return np.array([1.0, *(0.5 * np.asarray(theta))])
    return np.concatenate([[math.cos(0.5 * a)], math.sin(0.5 * a) / a * np.asarray(theta)])


class Go1Sensors(LeafSystem):
    """Noise, quantisation, encoder differencing and motion capture on top of the plant.

    Inputs: ``plant_state`` (the plant's full state, nq + nv), ``accelerometer`` (3, the
    Drake Accelerometer's measurement), ``gyroscope`` (3). Outputs: ``imu_acceleration``
    (3, m/s², trunk frame), ``imu_angular_velocity`` (3, rad/s, trunk frame),
    ``joint_positions`` (nj, rad), ``joint_velocities`` (nj, rad/s), ``mocap``
    (:data:`MOCAP_SIZE`; all zeros with t_capture = −1 when the motion capture is off or
    has not delivered a frame). :func:`AddGo1Sensors` builds and wires it.
    """

    def __init__(self, plant, config: Go1SensorConfig | None = None, *, base_body: str = "trunk"):
        super().__init__()
        cfg = Go1SensorConfig() if config is None else config
        if not isinstance(cfg, Go1SensorConfig):
            raise TypeError(f"config must be a Go1SensorConfig, got {type(cfg).__name__}")
        cfg.validate()
        if abs(plant.time_step() - cfg.period) > 1e-12:
            raise ValueError(f"period: the sensors sample at the plant's time step; period = {cfg.period:g} s, "
                             f"plant time step = {plant.time_step():g} s")
        if not plant.HasBodyNamed(base_body):
            raise ValueError(f"base_body {base_body!r} is not a body of the plant")
        self.config = cfg
        self._qb, self._vb, self._qj, self._vj = floating_base_indices(plant, plant.GetBodyByName(base_body))
        nj = len(self._qj)
        self._nj = nj
        self._nx = plant.num_positions() + plant.num_velocities()
        dt = cfg.period
        self._alpha = 1.0 if cfg.velocity_cutoff_hz == 0 else dt / (dt + 1.0 / (2 * math.pi * cfg.velocity_cutoff_hz))
        on = 1.0 if cfg.noise else 0.0
        self._std = on * np.concatenate([
            np.full(3, cfg.gyro_std), np.full(3, cfg.accelerometer_std), np.full(nj, cfg.encoder_std),
            np.full(3, cfg.mocap_position_std), np.full(3, cfg.mocap_rotation_std)])
        self._res = cfg.encoder_resolution if cfg.noise else 0.0
        self._ncap = int(math.ceil(cfg.mocap_latency / dt)) + 2 if cfg.mocap else 0
        # discrete state: counter | noise | encoder q, v of the last sample | has last | next capture | frames | delivered
        self._i_noise = 1
        self._nn = 12 + nj
        self._i_q = self._i_noise + self._nn
        self._i_v = self._i_q + nj
        self._i_has = self._i_v + nj
        self._i_next = self._i_has + 1
        self._i_buf = self._i_next + 1
        self._i_del = self._i_buf + MOCAP_SIZE * self._ncap
        n = self._i_del + MOCAP_SIZE
        x0 = np.zeros(n)
        x0[self._i_noise:self._i_q] = self._noise(0)
        x0[self._i_buf:self._i_del:MOCAP_SIZE] = -1.0
        x0[self._i_del] = -1.0
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicUnrestrictedUpdateEvent(dt, 0.0, self.Update)

        self.plant_state_port = self.DeclareVectorInputPort("plant_state", self._nx)
        self.accelerometer_port = self.DeclareVectorInputPort("accelerometer", 3)
        self.gyroscope_port = self.DeclareVectorInputPort("gyroscope", 3)
        xd = {self.xd_ticket()}
        # this tick's encoder sample (q, v), computed once for both outputs and the update
        self._encoder_cache = self.DeclareCacheEntry(
            "encoder sample", ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(2 * nj)),
                                            calc=self._CalcEncoder),
            xd | {self.input_port_ticket(self.plant_state_port.get_index())})
        self.imu_acceleration_port = self.DeclareVectorOutputPort(
            "imu_acceleration", 3, self.CalcAcceleration,
            prerequisites_of_calc=xd | {self.input_port_ticket(self.accelerometer_port.get_index())})
        self.imu_angular_velocity_port = self.DeclareVectorOutputPort(
            "imu_angular_velocity", 3, self.CalcAngularVelocity,
            prerequisites_of_calc=xd | {self.input_port_ticket(self.gyroscope_port.get_index())})
        state_in = {self.input_port_ticket(self.plant_state_port.get_index())}
        self.joint_positions_port = self.DeclareVectorOutputPort(
            "joint_positions", nj, self.CalcJointPositions, prerequisites_of_calc=xd | state_in)
        self.joint_velocities_port = self.DeclareVectorOutputPort(
            "joint_velocities", nj, self.CalcJointVelocities, prerequisites_of_calc=xd | state_in)
        self.mocap_port = self.DeclareVectorOutputPort("mocap", MOCAP_SIZE, self.CalcMocap, prerequisites_of_calc=xd)

    # -- noise -------------------------------------------------------------------------------
    def _noise(self, counter: int) -> np.ndarray:
        if not self.config.noise:
            return np.zeros(self._nn)
        b = counter // _NOISE_BLOCK
        if getattr(self, "_block_index", None) != b:  # memo of a pure function of (seed, counter)
            self._block = self._std * counter_normals_block(self.config.seed, b * _NOISE_BLOCK, _NOISE_BLOCK, self._nn)
            self._block_index = b
        return self._block[counter - b * _NOISE_BLOCK]

    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).value()

    def _CalcEncoder(self, context, value) -> None:  # noqa: N802 - pydrake style
        x = self._x(context)
        q = self.plant_state_port.Eval(context)[self._qj] + x[self._i_noise + 6:self._i_noise + 6 + self._nj]
        if self._res > 0:
            q = self._res * np.round(q / self._res)
        if x[self._i_has] > 0:
            dq = (q - x[self._i_q:self._i_v]) / self.config.period
            v = self._alpha * dq + (1.0 - self._alpha) * x[self._i_v:self._i_has]
        else:
            v = x[self._i_v:self._i_has]
        value.set_value(np.concatenate([q, v]))

    def _encoder(self, context):
        qv = self._encoder_cache.Eval(context)
        return qv[:self._nj], qv[self._nj:]

    # -- outputs -----------------------------------------------------------------------------
    def CalcAcceleration(self, context, out):
        """Accelerometer reading (m/s², trunk frame) plus its noise."""
        x = self._x(context)
        out.SetFromVector(self.accelerometer_port.Eval(context) + x[self._i_noise + 3:self._i_noise + 6])

    def CalcAngularVelocity(self, context, out):
        """Gyroscope reading (rad/s, trunk frame) plus its noise."""
        x = self._x(context)
        out.SetFromVector(self.gyroscope_port.Eval(context) + x[self._i_noise:self._i_noise + 3])

    def CalcJointPositions(self, context, out):
        """Joint encoder positions (rad)."""
        out.SetFromVector(self._encoder(context)[0])

    def CalcJointVelocities(self, context, out):
        """Joint encoder velocities (rad/s)."""
        out.SetFromVector(self._encoder(context)[1])

    def CalcMocap(self, context, out):
        """The motion-capture sample delivered last."""
        out.SetFromVector(self._x(context)[self._i_del:])

    # -- sampling ----------------------------------------------------------------------------
    def Update(self, context, state):
        """The 1 kHz update: samples the encoders, captures and delivers mocap, draws new noise."""
        cfg = self.config
        x = self._x(context).copy()
        t = context.get_time()
        q, v = self._encoder(context)
        if cfg.mocap:
            if t >= x[self._i_next] - 1e-9:
                self._capture(context, x, t)
                nxt = x[self._i_next] + 1.0 / cfg.mocap_rate_hz
                while nxt <= t + 1e-9:
                    nxt += 1.0 / cfg.mocap_rate_hz
                x[self._i_next] = nxt
            self._deliver(x, t)
        x[self._i_q:self._i_v], x[self._i_v:self._i_has], x[self._i_has] = q, v, 1.0
        x[0] += 1.0
        x[self._i_noise:self._i_q] = self._noise(int(x[0]))
        state.get_mutable_discrete_state(self._state).SetFromVector(x)

    def _capture(self, context, x, t):
        s = self.plant_state_port.Eval(context)
        quat = s[self._qb[:4]] / np.linalg.norm(s[self._qb[:4]])
        pos = s[self._qb[4:]].copy()
        n = x[self._i_noise + 6 + self._nj:self._i_q]
        if self.config.noise:
            pos = pos + n[:3]
            quat = _quat_mul(quat, _quat_exp(n[3:6]))
            quat /= np.linalg.norm(quat)
        if quat[0] < 0:
            quat = -quat
        buf = x[self._i_buf:self._i_del].reshape(self._ncap, MOCAP_SIZE)
        free = np.flatnonzero(buf[:, 0] < 0)
        slot = free[0] if len(free) else int(np.argmin(buf[:, 0]))  # full: drop the oldest
        buf[slot] = np.concatenate([[t], quat, pos])

    def _deliver(self, x, t):
        stamps = x[self._i_buf:self._i_del:MOCAP_SIZE].tolist()  # capture times of the frames in flight (−1: free)
        # a frame delivered in this update is first seen by the sample of the next tick
        lat, now = self.config.mocap_latency, t + self.config.period + 1e-9
        due = [k for k, tc in enumerate(stamps) if tc >= 0 and tc + lat <= now]
        if due:
            newest = max(due, key=stamps.__getitem__)
            i = self._i_buf + MOCAP_SIZE * newest
            x[self._i_del:] = x[i:i + MOCAP_SIZE]
            for k in due:
                x[self._i_buf + MOCAP_SIZE * k] = -1.0


def AddGo1Sensors(builder, plant, config: Go1SensorConfig | None = None, *, base_body: str = "trunk",
                  name: str = "go1_sensors") -> Go1Sensors:
    """Add Drake's Accelerometer and Gyroscope on ``base_body`` (at its origin, axes of the
    body) and a :class:`Go1Sensors` to ``builder``, wired to ``plant`` (a finalized discrete
    MultibodyPlant in ``builder``). Returns the Go1Sensors; the Drake sensors are its
    ``accelerometer`` and ``gyroscope`` attributes."""
    sensors = builder.AddSystem(Go1Sensors(plant, config, base_body=base_body))
    sensors.set_name(name)
    body = plant.GetBodyByName(base_body)
    acc = builder.AddSystem(Accelerometer(body, RigidTransform(), plant.gravity_field().gravity_vector()))
    gyr = builder.AddSystem(Gyroscope(body, RigidTransform()))
    acc.set_name(f"{name}_accelerometer")
    gyr.set_name(f"{name}_gyroscope")
    builder.Connect(plant.get_body_poses_output_port(), acc.get_body_poses_input_port())
    builder.Connect(plant.get_body_spatial_velocities_output_port(), acc.get_body_velocities_input_port())
    builder.Connect(plant.get_body_spatial_accelerations_output_port(), acc.get_body_accelerations_input_port())
    builder.Connect(plant.get_body_poses_output_port(), gyr.get_body_poses_input_port())
    builder.Connect(plant.get_body_spatial_velocities_output_port(), gyr.get_body_velocities_input_port())
    builder.Connect(plant.get_state_output_port(), sensors.plant_state_port)
    builder.Connect(acc.get_measurement_output_port(), sensors.accelerometer_port)
    builder.Connect(gyr.get_measurement_output_port(), sensors.gyroscope_port)
    sensors.accelerometer, sensors.gyroscope = acc, gyr
    return sensors
