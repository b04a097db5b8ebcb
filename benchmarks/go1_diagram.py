#!/usr/bin/env python
"""Real-time factor of the whole Go1 diagram (issue 13) and its split by system.

The full Drake Go1 (SAP, 1 ms) with sensors, the Kalman filter, the state map, CI-MPC at
100 Hz and the 1 kHz force controller, trotting (go1_trot, no pushes, no recording). Every
Python LeafSystem's callbacks (Calc*/Update methods) are timed in thread CPU time,
exclusively (time spent evaluating an upstream system inside a callback is that system's);
the rest of the step — the MultibodyPlant and SceneGraph, Drake's IMU systems, the loggers
and the Simulator itself, all C++ — is reported as ``plant_and_drake``.

    {"sim_time_s", "wall_s", "cpu_s", "real_time_factor" (sim / wall), "cpu_real_time_factor"
     (sim / thread CPU), "per_sim_second_ms": {"<system>": CPU ms per simulated second, ...,
     "plant_and_drake"}, "share": {...}}

With ``--plant-floor`` it also times the plant by itself (the same MultibodyPlant, Drake's IMU
systems and eight 5 ms loggers, the Go1 held in its stand by Drake's C++ PidController: no
Python system at all), ``plant_floor_ms_per_sim_s``: the part of the diagram's cost no
Python speed-up removes.

    python benchmarks/go1_diagram.py --json go1_diagram.json [--duration 4] [--estimator off] [--plant-floor]

Measured (issue 13, s3 w13b; the shared 2-core machine under load ~11, so absolute figures are
~3x a quiet machine's: main and the branch run interleaved, 6 runs each of 2-3 s, medians;
ratio = median of the paired ratios), CPU ms per simulated second:

    system                  main  branch  ratio
    total (thread CPU)      1954    1550   0.79   (RTF thread CPU 0.51 -> 0.65, wall 0.15 -> 0.19)
    plant_and_drake          574     505   0.87
    estimator                468     330   0.70
    force_controller         286     268   0.92
    sensors                  212     139   0.65
    cimpc_controller         208     200   0.96
    state_maps                78      44   0.57
    plan_conversion           77      15   0.19

The plant alone (``--plant-floor``, standing): 176 ms per simulated second; in the trot the
plant step (SAP, contact, dynamics) is ~24 % of the whole diagram's samples (py-spy --native),
~370 ms, and the rest of the C++ (framework, events, copies) ~9 %, ~140 ms.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import functools  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402

_ACC: dict = defaultdict(float)
_STACK: list = []


def _timed(name: str, fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        now = time.thread_time()
        if _STACK:
            _ACC[_STACK[-1][0]] += now - _STACK[-1][1]
        _STACK.append([name, now])
        try:
            return fn(*args, **kwargs)
        finally:
            end = time.thread_time()
            _ACC[name] += end - _STACK[-1][1]
            _STACK.pop()
            if _STACK:
                _STACK[-1][1] = end

    return wrapper


def instrument() -> list[str]:
    """Wrap the callbacks of the diagram's Python LeafSystems (before they are constructed:
    the Declare* calls bind the class attributes)."""
    from cimpc_drake.diagrams import go1 as dgo1
    from cimpc_drake.systems import cimpc_controller, contact_forces, force_plan, go1_force_controller
    from cimpc_drake.systems import go1_sensors, knot_difference, latency, legged_estimator, state_map

    classes = {"cimpc_controller": cimpc_controller.CiMpcController,
               "force_controller": go1_force_controller.Go1ForceController,
               "estimator": legged_estimator.LeggedKalmanFilter, "sensors": go1_sensors.Go1Sensors,
               "state_maps": state_map.StateMap, "knot_difference": knot_difference.KnotDifference,
               "plan_conversion": force_plan.PlanToForcePlan, "plan_latency": latency.PlanLatency,
               "contact_force_reporter": contact_forces.ContactForceReporter, "pushes": dgo1.Go1Pushes,
               "contact_check": dgo1._NonFootContacts}
    for label, cls in classes.items():
        for attr in list(vars(cls)):
            if attr.startswith(("Calc", "Update", "_Calc", "Draw")) and callable(getattr(cls, attr)):
                setattr(cls, attr, _timed(label, getattr(cls, attr)))
    return list(classes)


def plant_floor(duration: float) -> float:
    """Thread CPU ms per simulated second of the Go1 plant with no Python system (module docstring)."""
    import numpy as np
    from pydrake.math import RigidTransform
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.controllers import PidController
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, MatrixGain, VectorLogSink
    from pydrake.systems.sensors import Accelerometer, Gyroscope

    from cimpc_drake.contact.plant import add_robot_plant
    from cimpc_drake.diagrams.go1 import DRAKE_TIME_STEP, LOG_PERIOD
    from cimpc_drake.robots import go1

    b = DiagramBuilder()
    plant, _, mi = add_robot_plant(b, go1.SPEC, time_step=DRAKE_TIME_STEP, discrete_contact_approximation="sap")
    nq, nx = plant.num_positions(), plant.num_multibody_states()
    pid = b.AddSystem(PidController(60.0 * np.ones(12), np.zeros(12), 2.0 * np.ones(12)))
    S = np.zeros((24, nx))
    S[:12, nq - 12:nq] = np.eye(12)
    S[12:, nx - 12:] = np.eye(12)
    sel = b.AddSystem(MatrixGain(S))
    b.Connect(plant.get_state_output_port(), sel.get_input_port())
    b.Connect(sel.get_output_port(), pid.get_input_port_estimated_state())
    des = b.AddSystem(ConstantVectorSource(np.concatenate([go1.STAND_JOINTS, np.zeros(12)])))
    b.Connect(des.get_output_port(), pid.get_input_port_desired_state())
    b.Connect(pid.get_output_port_control(), plant.get_actuation_input_port(mi))
    body = plant.GetBodyByName("trunk")
    acc = b.AddSystem(Accelerometer(body, RigidTransform(), plant.gravity_field().gravity_vector()))
    gyr = b.AddSystem(Gyroscope(body, RigidTransform()))
    for sensor in (acc, gyr):
        b.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
        b.Connect(plant.get_body_spatial_velocities_output_port(), sensor.get_body_velocities_input_port())
    b.Connect(plant.get_body_spatial_accelerations_output_port(), acc.get_body_accelerations_input_port())
    for port in [acc.get_measurement_output_port(), gyr.get_measurement_output_port()] + \
            [plant.get_state_output_port()] * 6:
        log = b.AddSystem(VectorLogSink(port.size(), LOG_PERIOD))
        b.Connect(port, log.get_input_port())
    sim = Simulator(b.Build())
    plant.SetPositions(plant.GetMyMutableContextFromRoot(sim.get_mutable_context()), mi, go1.stand_configuration())
    sim.Initialize()
    c0 = time.thread_time()
    sim.AdvanceTo(duration)
    return 1e3 * (time.thread_time() - c0) / duration


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--duration", type=float, default=4.0, help="simulated seconds")
    ap.add_argument("--estimator", choices=("on", "off"), default="on")
    ap.add_argument("--latency", default="off", help="off, measured or a delay in seconds")
    ap.add_argument("--plant-floor", action="store_true", help="also time the plant alone (no Python systems)")
    args = ap.parse_args(argv)
    if not args.duration > 0:
        ap.error("--duration must be positive")
    labels = instrument()
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.go1 import build_go1

    sc = build_go1(motion="go1_trot", name="go1-diagram", plant="drake", estimator=args.estimator,
                   latency=args.latency)
    _ACC.clear()
    c0 = time.thread_time()
    res = run_scenario(sc, args.duration)
    cpu = time.thread_time() - c0
    per = {k: 1e3 * _ACC.get(k, 0.0) / args.duration for k in labels}
    per["plant_and_drake"] = 1e3 * (cpu - sum(_ACC.values())) / args.duration
    out = {"sim_time_s": args.duration, "wall_s": res.wall_time_s, "cpu_s": cpu,
           "real_time_factor": args.duration / res.wall_time_s, "cpu_real_time_factor": args.duration / cpu,
           "estimator": args.estimator, "latency": args.latency, "scenario_success": bool(res.success),
           "per_sim_second_ms": per, "share": {k: v / (1e3 * cpu / args.duration) for k, v in per.items()}}
    if args.plant_floor:
        out["plant_floor_ms_per_sim_s"] = plant_floor(args.duration)
        print(f"plant alone (stand, C++ PD, no Python systems): {out['plant_floor_ms_per_sim_s']:.0f} CPU ms per "
              "simulated s")
    print(f"RTF {out['real_time_factor']:.3f} (wall), {out['cpu_real_time_factor']:.3f} (thread CPU); "
          "CPU ms per simulated s: " + ", ".join(f"{k} {v:.0f}" for k, v in sorted(per.items(), key=lambda kv: -kv[1])))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
