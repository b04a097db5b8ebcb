"""A test rig for the Go1 sensors and estimator: the full Go1 on Drake's MultibodyPlant (SAP,
1 ms, point contact) held in a stand by a joint PD on the true joint state, with the sensors,
the estimator and loggers of the truth and the estimate (used by test_go1_sensors.py and
test_go1_estimator.py)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain, VectorLogSink

from cimpc_drake.contact.plant import add_robot_plant
from cimpc_drake.robots import go1
from cimpc_drake.systems.go1_sensors import AddGo1Sensors
from cimpc_drake.systems.legged_estimator import Go1StateEstimator

DT = 1e-3


class Injector(LeafSystem):
    """Passes a vector through; in [t0, t1) replaces it by ``value`` (e.g. NaN) or adds ``offset``."""

    def __init__(self, n, t0, t1, *, value=None, offset=None):
        super().__init__()
        self.t0, self.t1, self.value, self.offset = t0, t1, value, offset
        self.u = self.DeclareVectorInputPort("u", n)
        self.DeclareVectorOutputPort("y", n, self.Calc, prerequisites_of_calc={self.u.ticket(), self.time_ticket()})

    def Calc(self, context, out):
        u = self.u.Eval(context).copy()
        if self.t0 <= context.get_time() + 1e-9 < self.t1:
            u = np.full_like(u, self.value) if self.value is not None else u + self.offset
        out.SetFromVector(u)


@dataclass
class Rig:
    diagram: object
    plant: object
    instance: object
    sensors: object
    estimator: object
    logs: dict
    x0: np.ndarray
    extra: dict = field(default_factory=dict)

    def run(self, duration: float) -> dict:
        sim = Simulator(self.diagram)
        ctx = sim.get_mutable_context()
        pc = self.plant.GetMyMutableContextFromRoot(ctx)
        self.plant.SetPositionsAndVelocities(pc, self.instance, self.x0)
        sim.AdvanceTo(duration)
        out = {k: log.FindLog(ctx).data().T.copy() for k, log in self.logs.items()}
        out["t"] = self.logs["truth"].FindLog(ctx).sample_times().copy()
        T = out["truth"]
        T[:, :4] /= np.linalg.norm(T[:, :4], axis=1, keepdims=True)
        out["true_feet"] = true_feet(self.plant, T)
        return out


def true_feet(plant, X) -> np.ndarray:
    """(N, 12) world foot-centre positions of plant states X (N, 37)."""
    ctx = plant.CreateDefaultContext()
    frames = [plant.GetFrameByName(f"{leg}_foot") for leg in go1.LEGS]
    out = np.empty((len(X), 12))
    for k, x in enumerate(X):
        plant.SetPositions(ctx, x[:19])
        for i, f in enumerate(frames):
            out[k, 3 * i:3 * i + 3] = plant.CalcPointsPositions(ctx, f, np.zeros(3), plant.world_frame())[:, 0]
    return out


def build(sensor_config, estimator_config, *, height=None, v0=None, kp=60.0, kd=2.0, contact=None,
          inject=None, connect_mocap=True) -> Rig:
    """The stand rig. ``height``: initial trunk height (None: feet on the ground); ``v0``: initial
    plant velocities (18); ``contact``: a constant contact schedule (4) for the estimator's
    input, None: estimated; ``inject``: (port name, Injector kwargs) between the sensors and the
    estimator."""
    b = DiagramBuilder()
    plant, _, mi = add_robot_plant(b, go1.SPEC, time_step=DT, discrete_contact_approximation="sap")
    sensors = AddGo1Sensors(b, plant, sensor_config)
    q0 = go1.stand_configuration(height)
    x0 = np.concatenate([q0, np.zeros(18) if v0 is None else np.asarray(v0, float)])
    est = b.AddSystem(Go1StateEstimator(plant, estimator_config, initial_state=x0))
    pairs = {"imu_acceleration": (sensors.imu_acceleration_port, est.imu_acceleration_port),
             "imu_angular_velocity": (sensors.imu_angular_velocity_port, est.imu_angular_velocity_port),
             "joint_positions": (sensors.joint_positions_port, est.joint_positions_port),
             "joint_velocities": (sensors.joint_velocities_port, est.joint_velocities_port),
             "mocap": (sensors.mocap_port, est.mocap_port)}
    for name, (src, dst) in pairs.items():
        if name == "mocap" and not connect_mocap:
            continue
        if inject is not None and inject[0] == name:
            inj = b.AddSystem(Injector(src.size(), **inject[1]))
            b.Connect(src, inj.u)
            b.Connect(inj.get_output_port(), dst)
        else:
            b.Connect(src, dst)
    if contact is not None:
        c = b.AddSystem(ConstantVectorSource(np.asarray(contact, float)))
        b.Connect(c.get_output_port(), est.contact_input_port)
    pid = b.AddSystem(PidController(kp * np.ones(12), np.zeros(12), kd * np.ones(12)))
    S = np.zeros((24, 37))
    S[:12, 7:19] = np.eye(12)
    S[12:, 25:37] = np.eye(12)
    sel = b.AddSystem(MatrixGain(S))
    b.Connect(plant.get_state_output_port(), sel.get_input_port())
    b.Connect(sel.get_output_port(), pid.get_input_port_estimated_state())
    des = b.AddSystem(ConstantVectorSource(np.concatenate([go1.STAND_JOINTS, np.zeros(12)])))
    b.Connect(des.get_output_port(), pid.get_input_port_desired_state())
    b.Connect(pid.get_output_port_control(), plant.get_actuation_input_port(mi))
    logs = {}
    for name, port in (("truth", plant.get_state_output_port()), ("estimate", est.estimated_state_port),
                       ("status", est.status_port), ("contact", est.contact_port), ("feet", est.foot_positions_port),
                       ("gyro", sensors.imu_angular_velocity_port), ("accel", sensors.imu_acceleration_port),
                       ("enc_q", sensors.joint_positions_port), ("enc_v", sensors.joint_velocities_port),
                       ("mocap", sensors.mocap_port)):
        log = b.AddSystem(VectorLogSink(port.size(), DT))
        b.Connect(port, log.get_input_port())
        logs[name] = log
    return Rig(b.Build(), plant, mi, sensors, est, logs, x0)


def attitude_error(T, E) -> np.ndarray:
    """Rotation angle (rad) between the true and estimated trunk quaternions, per sample."""
    d = np.abs(np.sum(T[:, :4] * E[:, :4], axis=1) / np.linalg.norm(E[:, :4], axis=1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))
