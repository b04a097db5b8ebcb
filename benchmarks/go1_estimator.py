"""Estimation errors of the Go1 state estimator with the default sensor noise (issue 13 figures).

Measured on the full Go1 (Drake MultibodyPlant, SAP, 1 ms, point contact) with the Go1
sensors and the LeggedKalmanFilter, against the plant's true state, in two motions that do
not need the CI-MPC closed loop:

* ``stand_pushes``: the Go1 held in its stand by a joint PD on the true joint state, with
  four trunk pushes (forward, backward, left, right, ``--push`` N·s each) at 2 s intervals,
  10 s;
* ``trot_replay``: the ``go1_trot`` reference's joint trajectory (its knots through the leg
  IK, :func:`~cimpc_drake.robots.go1_kinematics.full_configuration`, linear in time between
  knots, repeated) tracked by the joint PD, 20 s — the legs trot as in the plan, the trunk
  moves as the contacts make it (not the closed-loop CI-MPC trot);

each with motion capture (default 200 Hz, 10 ms latency) and without (the drift).

Figures (RMS over the run, of the error norm): trunk position (m), trunk velocity (m/s),
attitude (rotation angle, rad), foot position (m, over the four feet), joint velocity
(rad/s, per joint), and the estimator's and sensors' thread CPU time per tick.

    python benchmarks/go1_estimator.py --json out/go1_estimator.json [--duration-scale 0.2]
"""

import argparse
import dataclasses
import json
import math
import sys
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink

from cimpc_drake.contact.plant import add_robot_plant
from cimpc_drake.robots import go1
from cimpc_drake.systems.go1_sensors import AddGo1Sensors, Go1SensorConfig
from cimpc_drake.systems.legged_estimator import AddGo1StateEstimator, EstimatorStatus, LeggedEstimatorConfig

DT = 1e-3


class JointPd(LeafSystem):
    """τ = Kp (q_d(t) − q) + Kd (q̇_d(t) − q̇) on the true joint state, clipped to the effort limits;
    q_d piecewise linear through ``knots`` (K, 12) every ``h`` s, periodic (None: the stand)."""

    def __init__(self, kp, kd, knots=None, h=0.05):
        super().__init__()
        self.kp, self.kd, self.h = kp, kd, h
        self.knots = np.asarray(go1.STAND_JOINTS if knots is None else knots, float).reshape(-1, 12)
        self.x = self.DeclareVectorInputPort("plant_state", 37)
        self.DeclareVectorOutputPort("tau", 12, self.Calc, prerequisites_of_calc={self.x.ticket(), self.time_ticket()})

    def target(self, t):
        K = len(self.knots)
        if K == 1:
            return self.knots[0], np.zeros(12)
        s = t / self.h
        j = int(math.floor(s))
        a = s - j
        q0, q1 = self.knots[j % K], self.knots[(j + 1) % K]
        return (1 - a) * q0 + a * q1, (q1 - q0) / self.h

    def Calc(self, context, out):
        x = self.x.Eval(context)
        qd, vd = self.target(context.get_time())
        tau = self.kp * (qd - x[7:19]) + self.kd * (vd - x[25:37])
        out.SetFromVector(np.clip(tau, -go1.EFFORT_LIMITS, go1.EFFORT_LIMITS))


class Pushes(LeafSystem):
    """Generalised force on the trunk's translational velocities: impulse/dt during one step."""

    def __init__(self, times, impulses):
        super().__init__()
        self.times, self.impulses = np.asarray(times, float), np.asarray(impulses, float).reshape(-1, 3)
        self.DeclareVectorOutputPort("force", 18, self.Calc, prerequisites_of_calc={self.time_ticket()})

    def Calc(self, context, out):
        t = context.get_time()
        f = np.zeros(18)
        hit = (t >= self.times - 1e-9) & (t < self.times + DT - 1e-9)
        if hit.any():
            f[3:6] = self.impulses[hit].sum(axis=0) / DT
        out.SetFromVector(f)


def trot_knots():
    from cimpc_drake.robots.go1_kinematics import full_configuration
    from cimpc_drake.tasks.registry import load_reference

    ref = load_reference("go1_trot")
    q = np.array([full_configuration(ref.q[k])[0][7:19] for k in range(ref.T)])
    return q, ref.h


def run(motion: str, mocap: bool, duration: float, push: float, seed: int, debug: dict | None = None,
        overrides: str | None = None) -> dict:
    b = DiagramBuilder()
    plant, _, mi = add_robot_plant(b, go1.SPEC, time_step=DT, discrete_contact_approximation="sap")
    sensors = AddGo1Sensors(b, plant, Go1SensorConfig(seed=seed, mocap=mocap))
    if motion == "trot_replay":
        knots, h = trot_knots()
        pd = b.AddSystem(JointPd(80.0, 2.0, knots, h))
        q0 = go1.stand_configuration()
        q0[7:19] = knots[0]
        q0[6] = go1.stand_configuration()[6] + 0.005
    else:
        pd = b.AddSystem(JointPd(60.0, 2.0))
        q0 = go1.stand_configuration()
    x0 = np.concatenate([q0, np.zeros(18)])
    est = AddGo1StateEstimator(b, plant, sensors, _estimator_config(mocap, overrides), initial_state=x0)
    b.Connect(plant.get_state_output_port(), pd.x)
    b.Connect(pd.get_output_port(), plant.get_actuation_input_port(mi))
    times = np.arange(1, 5) * 2.0 if motion == "stand_pushes" else np.arange(2.0, duration, 2.0)
    dirs = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], float)
    pushes = b.AddSystem(Pushes(times, push * dirs[np.arange(len(times)) % 4]))
    b.Connect(pushes.get_output_port(), plant.get_applied_generalized_force_input_port())
    logs = {}
    for name, port in (("truth", plant.get_state_output_port()), ("estimate", est.estimated_state_port),
                       ("feet", est.foot_positions_port), ("status", est.status_port),
                       ("contact", est.contact_port)):
        logs[name] = b.AddSystem(VectorLogSink(port.size(), DT))
        b.Connect(port, logs[name].get_input_port())
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    plant.SetPositionsAndVelocities(plant.GetMyMutableContextFromRoot(ctx), mi, x0)
    t0 = time.thread_time()
    sim.AdvanceTo(duration)
    cpu = time.thread_time() - t0
    d = {k: v.FindLog(ctx).data().T.copy() for k, v in logs.items()}
    T, E = d["truth"], d["estimate"]
    T[:, :4] /= np.linalg.norm(T[:, :4], axis=1, keepdims=True)
    feet = _true_feet(plant, T)
    att = 2 * np.arccos(np.clip(np.abs(np.sum(T[:, :4] * E[:, :4], axis=1)), 0, 1))
    ep = np.linalg.norm(T[:, 4:7] - E[:, 4:7], axis=1)
    ev = np.linalg.norm(T[:, 22:25] - E[:, 22:25], axis=1)
    ef = np.linalg.norm((feet - d["feet"]).reshape(-1, 4, 3), axis=2)
    ej = T[:, 25:] - E[:, 25:]
    rms = lambda e: float(np.sqrt(np.mean(e ** 2)))  # noqa: E731
    fell = bool(np.min(T[:, 6]) < 0.5 * go1.stand_configuration()[6])
    # how still the feet really are in stance (the filter's model): horizontal speed of the
    # foot centres while touching (centre below radius + 0.5 mm); it includes rolling
    stance_speed, touch = stance_foot_speed(feet, DT)
    contact_agree = float(np.mean((d["contact"] > 0.5) == touch))
    # per-tick cost of the sensors and the estimator: their calc methods timed in isolation
    if debug is not None:
        debug.update(d, T=T, E=E, feet_true=feet)
    return {"motion": motion, "mocap": mocap, "duration_s": duration, "push_Ns": push, "seed": seed,
            "trunk_height_min_m": float(np.min(T[:, 6])), "fell": fell,
            "trunk_xy_travel_m": float(np.linalg.norm(T[-1, 4:6] - T[0, 4:6])),
            "rms": {"trunk_position_m": rms(ep), "trunk_velocity_mps": rms(ev), "attitude_rad": rms(att),
                    "foot_position_m": rms(ef), "joint_velocity_radps": rms(ej)},
            "max": {"trunk_position_m": float(ep.max()), "trunk_velocity_mps": float(ev.max()),
                    "attitude_rad": float(att.max()), "foot_position_m": float(ef.max())},
            "final_trunk_position_error_m": float(ep[-1]),
            "final_trunk_position_error_xyz_m": (E[-1, 4:7] - T[-1, 4:7]).tolist(),
            "status_ok_fraction": float(np.mean(d["status"][:, 0] == EstimatorStatus.OK)),
            "stance_fraction": float(np.mean(d["contact"])),
            "contact_estimate_agreement": contact_agree,
            "true_stance_foot_speed_mps": stance_speed,
            "cpu_s_per_sim_s_whole_diagram": cpu / duration}


def errors(plant, T, E, feet_est=None) -> dict:
    """RMS and max error norms of estimates E against true plant states T (N, 37); the feet
    are ``feet_est`` (N, 12) or, None, the kinematic feet of E (what a state map gives)."""
    T = T.copy()
    T[:, :4] /= np.linalg.norm(T[:, :4], axis=1, keepdims=True)
    feet = _true_feet(plant, T)
    fe = _true_feet(plant, E) if feet_est is None else feet_est
    att = 2 * np.arccos(np.clip(np.abs(np.sum(T[:, :4] * E[:, :4], axis=1) / np.linalg.norm(E[:, :4], axis=1)), 0, 1))
    e = {"trunk_position_m": np.linalg.norm(T[:, 4:7] - E[:, 4:7], axis=1),
         "trunk_velocity_mps": np.linalg.norm(T[:, 22:25] - E[:, 22:25], axis=1), "attitude_rad": att,
         "foot_position_m": np.linalg.norm((feet - fe).reshape(-1, 4, 3), axis=2)}
    return {"rms": {k: float(np.sqrt(np.mean(v ** 2))) for k, v in e.items()},
            "max": {k: float(np.max(v)) for k, v in e.items()},
            "final_trunk_position_error_m": float(e["trunk_position_m"][-1])}


def _estimator_config(mocap: bool, overrides: str | None) -> LeggedEstimatorConfig:
    base = LeggedEstimatorConfig.from_yaml(overrides) if overrides else LeggedEstimatorConfig()
    return dataclasses.replace(base, use_mocap=mocap and base.use_mocap)


def cimpc_trot(duration: float, mocap: bool, seed: int, overrides: str | None = None) -> dict:
    """The closed-loop CI-MPC trot (``diagrams.go1``, issue 13 integration) with the sensors and
    this estimator in the loop, errors of the logged estimate (5 ms log) against the plant."""
    from cimpc_drake.diagrams.common import run_scenario
    from cimpc_drake.diagrams.go1 import build_go1, push_schedule

    sc = build_go1(motion="go1_trot", name="go1-trot", plant="drake", estimator="on",
                   pushes=push_schedule("trot", size=3.0, duration=20.0), duration=20.0,
                   sensor_config=Go1SensorConfig(seed=seed, mocap=mocap),
                   estimator_config=_estimator_config(mocap, overrides))
    t0 = time.perf_counter()
    res = run_scenario(sc, duration)
    wall = time.perf_counter() - t0
    ctx = sc.extra["running_context"]
    h = sc.extra["handles"]
    T = h.true_full_log.FindLog(ctx).data().T.copy()
    E = h.estimate_log.FindLog(ctx).data().T.copy()
    plant = sc.extra["estimator_system"]._plant
    out = {"motion": "cimpc_trot", "mocap": mocap, "duration_s": res.sim_time_s, "seed": seed,
           "scenario_success": bool(res.success), "failure_reason": res.failure_reason, "wall_s": wall,
           "trunk_height_min_m": float(np.min(T[:, 6])), "fell": bool(np.min(T[:, 6]) < 0.5 * go1.stand_configuration()[6]),
           "feet_from": "kinematic feet of the estimated state (what the planner's state map sees)"}
    low = np.flatnonzero(T[:, 6] < 0.5 * go1.stand_configuration()[6])
    out["fall_time_s"] = float(low[0] * duration / max(len(T) - 1, 1)) if len(low) else None
    up = slice(0, low[0]) if len(low) else slice(None)  # the errors while standing or trotting
    out.update(errors(plant, T[up], E[up]))
    out["true_stance_foot_speed_mps"] = stance_foot_speed(_true_feet(plant, T[up]),
                                                          duration / max(len(T) - 1, 1))[0]
    out["errors_over"] = "the run" if not len(low) else "the run until the fall"
    return out


def stance_foot_speed(feet, dt):
    """Statistics of the true horizontal speed of the foot centres while touching the ground
    (centre below radius + 0.5 mm; rolling included), and the touching flags (N, 4)."""
    touch = feet[:, 2::3] < go1.FOOT_RADIUS + 5e-4
    vxy = np.linalg.norm(np.diff(feet.reshape(-1, 4, 3)[:, :, :2], axis=0), axis=2) / dt
    v = vxy[touch[1:] & touch[:-1]]
    return {"median": float(np.median(v)), "mean": float(np.mean(v)), "p95": float(np.percentile(v, 95))}, touch


def _true_feet(plant, X):
    ctx = plant.CreateDefaultContext()
    frames = [plant.GetFrameByName(f"{leg}_foot") for leg in go1.LEGS]
    out = np.empty((len(X), 12))
    for k, x in enumerate(X):
        plant.SetPositions(ctx, x[:19])
        for i, f in enumerate(frames):
            out[k, 3 * i:3 * i + 3] = plant.CalcPointsPositions(ctx, f, np.zeros(3), plant.world_frame())[:, 0]
    return out


def tick_cost(n: int = 300) -> dict:
    """Thread CPU time (µs) per tick of the estimator's Kalman step and the sensors' update,
    measured in isolation on a standing Go1."""
    b = DiagramBuilder()
    plant, _, _ = add_robot_plant(b, go1.SPEC, time_step=DT, discrete_contact_approximation="sap")
    sensors = AddGo1Sensors(b, plant)
    est = AddGo1StateEstimator(b, plant, sensors, initial_state=np.concatenate([go1.stand_configuration(),
                                                                                 np.zeros(18)]))
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(0.01)
    ctx = sim.get_context()
    ec = est.GetMyContextFromRoot(ctx)
    sc = sensors.GetMyContextFromRoot(ctx)
    s = ec.get_discrete_state(0).value().copy()
    t0 = time.thread_time()
    for _ in range(n):
        est._step_vector(ec, s.copy())
    t_est = (time.thread_time() - t0) / n
    t0 = time.thread_time()
    for _ in range(n):
        sensors.Update(sc, sc.get_mutable_state())  # advances the context's sensor state
    t_sens = (time.thread_time() - t0) / n
    return {"estimator_step_us": 1e6 * t_est, "sensors_update_us": 1e6 * t_sens}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", metavar="PATH", help="write the figures here")
    ap.add_argument("--duration-scale", type=float, default=1.0, help="scale the 10 s / 20 s runs (quick checks)")
    ap.add_argument("--push", type=float, default=3.0, help="push impulse (N·s)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cimpc-trot", action="store_true",
                    help="also the closed-loop CI-MPC go1-trot (needs diagrams/go1.py of the integration)")
    ap.add_argument("--estimator-config", metavar="YAML", help="estimator settings (file or YAML text)")
    ap.add_argument("--no-mocap-only", action="store_true", help="only the runs without motion capture")
    ap.add_argument("--only-cimpc-trot", action="store_true", help="only the closed-loop CI-MPC go1-trot")
    args = ap.parse_args(argv)
    rows = []
    args.cimpc_trot |= args.only_cimpc_trot
    for motion, dur in (() if args.only_cimpc_trot else (("stand_pushes", 10.0), ("trot_replay", 20.0))):
        for mocap in ((False,) if args.no_mocap_only else (True, False)):
            r = run(motion, mocap, dur * args.duration_scale, args.push, args.seed, overrides=args.estimator_config)
            rows.append(r)
            print(f"{motion:13s} mocap={str(mocap):5s} pos {1e3 * r['rms']['trunk_position_m']:6.2f} mm  "
                  f"vel {r['rms']['trunk_velocity_mps']:.4f} m/s  att {r['rms']['attitude_rad']:.5f} rad  "
                  f"feet {1e3 * r['rms']['foot_position_m']:5.2f} mm  final pos err "
                  f"{1e3 * r['final_trunk_position_error_m']:6.2f} mm  fell={r['fell']}  stance-foot speed mean "
                  f"{r['true_stance_foot_speed_mps']['mean']:.3f} m/s  contact agreement "
                  f"{r['contact_estimate_agreement']:.2f}", flush=True)
    if args.cimpc_trot:
        for mocap in ((False,) if args.no_mocap_only else (True, False)):
            r = cimpc_trot(20.0 * args.duration_scale, mocap, args.seed, args.estimator_config)
            rows.append(r)
            print(f"cimpc_trot    mocap={str(mocap):5s} pos {1e3 * r['rms']['trunk_position_m']:6.2f} mm  "
                  f"vel {r['rms']['trunk_velocity_mps']:.4f} m/s  att {r['rms']['attitude_rad']:.5f} rad  "
                  f"feet {1e3 * r['rms']['foot_position_m']:5.2f} mm  final pos err "
                  f"{1e3 * r['final_trunk_position_error_m']:6.2f} mm  stance-foot speed mean "
                  f"{r['true_stance_foot_speed_mps']['mean']:.3f} m/s  fall {r['fall_time_s']}  success={r['scenario_success']} "
                  f"{r['failure_reason']}", flush=True)
    cost = tick_cost()
    print(f"per tick: estimator {cost['estimator_step_us']:.0f} us, sensors update {cost['sensors_update_us']:.0f} us")
    out = {"benchmark": "go1_estimator", "sensor_config": Go1SensorConfig().as_dict(),
           "estimator_config": _estimator_config(True, args.estimator_config).as_dict(), "runs": rows, "tick_cost": cost,
           "note": "stand_pushes and trot_replay are joint-PD motions on the true state (no CI-MPC); "
                   "RMS of error norms against the plant's true state"}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
