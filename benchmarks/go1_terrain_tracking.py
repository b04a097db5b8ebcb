#!/usr/bin/env python
"""Preliminary check (issue 14): does the existing CI-MPC controller track the Go1 terrain references?

The planner and the "plant" are the same point-foot model (``go1_point_foot`` on the
reference's terrain: the box step or the wall); the plant is the LcpSimulator at
h / ``--substeps``, the controller is :class:`~cimpc_drake.systems.cimpc_controller.CiMpcController`
as it is, updated at the reference's h with the horizon of the paper's Table V (step
0.10 s, wall stand 0.15 s at h = 0.05 s).  No model mismatch but the simulator's finer
time step: a first look at whether the terrain motions are trackable before the full Go1
diagram of issue 14 exists.

Per reference, the run starts at rest at the reference's first knot and lasts the
reference plus ``--hold`` seconds.  Reported: the feet's and the body's final
positions against the reference's last knot, the largest foot and body error along
the run, the wall (or step-top) contacts' normal forces at the end against the
reference's, the controller's fallbacks and its solve time (thread CPU, ms).

    python benchmarks/go1_terrain_tracking.py --json out/go1_terrain.json [--only go1_step] [--hold 1]
"""

from __future__ import annotations

import argparse
import json
import os
import platform

import numpy as np

from cimpc_drake.planning.config import CiMpcConfig
from cimpc_drake.planning.trajopt import make_model
from cimpc_drake.tasks import registry as motions

HORIZON = {"go1_step": 2, "go1_wall_stand": 3}  # Table V: 0.10 s and 0.15 s at h = 0.05 s


def controller_config(horizon: int) -> CiMpcConfig:
    """Tracking weights for the point-foot model: body pose and feet alike, small velocity
    and input weights (impulse units)."""
    return CiMpcConfig(
        horizon=horizon, iterations=5, kappa=2e-4,
        q_weights=[10.0, 10.0, 10.0, 10.0, 10.0, 10.0] + [10.0] * 12,
        v_weights=[0.1] * 18,
        u_weights=[1e-2] * 12,
        terminal=1.0,
    )


def run(name: str, *, substeps: int, hold: float, horizon: int | None = None) -> dict:
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from cimpc_drake.systems.cimpc_controller import AddCiMpcController, diagnostic
    from cimpc_drake.systems.lcp_simulator import AddLcpSimulator

    m = motions.get_motion(name)
    ref = motions.load_reference(name)
    _, model = make_model(m)
    h = ref.h
    cfg = controller_config(horizon or HORIZON.get(name, 3))
    b = DiagramBuilder()
    sim = AddLcpSimulator(b, model, h / substeps, q0=ref.q[1], v0=(ref.q[1] - ref.q[0]) / h)
    ctrl = AddCiMpcController(b, model, ref, cfg)
    b.Connect(sim.state_port, ctrl.state_port)
    b.Connect(sim.normal_forces_port, ctrl.contact_forces_port)
    b.Connect(ctrl.control_port, sim.u_port)
    x_log = LogVectorOutput(sim.state_port, b, h)
    f_log = LogVectorOutput(sim.normal_forces_port, b, h)
    d_log = LogVectorOutput(ctrl.diagnostics_port, b, h)
    diagram = b.Build()
    simulator = Simulator(diagram)
    duration = ref.T * h + hold
    simulator.AdvanceTo(duration)
    ctx = simulator.get_context()
    X = x_log.FindLog(ctx).data().T  # (K, 36)
    t = x_log.FindLog(ctx).sample_times()
    F = f_log.FindLog(ctx).data().T
    D = d_log.FindLog(ctx).data().T
    knots = np.round(t / h).astype(int)
    q_ref = ref.q_at(knots + 1)
    q = X[:, :18]
    feet = q[:, 6:].reshape(-1, 4, 3)
    feet_ref = q_ref[:, 6:].reshape(-1, 4, 3)
    foot_err = np.linalg.norm(feet - feet_ref, axis=2)  # (K, 4)
    body_err = np.linalg.norm(q[:, :3] - q_ref[:, :3], axis=1)
    names = list(model.contact_names)
    out = {
        "reference": name, "T": ref.T, "h": h, "horizon": cfg.horizon, "substeps": substeps,
        "duration_s": duration,
        "final_foot_error_m": dict(zip(("FL", "FR", "RL", "RR"), map(float, foot_err[-1]))),
        "max_foot_error_m": float(foot_err.max()),
        "final_body_error_m": float(body_err[-1]),
        "max_body_error_m": float(body_err.max()),
        "final_pitch_error_rad": float(q[-1, 4] - q_ref[-1, 4]),
        "final_body_m": q[-1, :3].round(4).tolist(),
        "reference_final_body_m": ref.q[-1, :3].round(4).tolist(),
        "body_error_at_reference_end_m": float(body_err[min(ref.T, len(body_err) - 1)]),
        "body_error_after_end_m": {f"{s:g}": float(body_err[min(ref.T + int(round(s / h)), len(body_err) - 1)])
                                   for s in np.arange(0.25, hold + 1e-9, 0.25)},
        "final_feet_m": q[-1, 6:].reshape(4, 3).round(4).tolist(),
        "reference_final_feet_m": ref.q[-1, 6:].reshape(4, 3).round(4).tolist(),
        "q_rms": float(np.sqrt(np.mean((q - q_ref) ** 2))),
        "fallbacks": int(diagnostic(D, "fallback").sum()),
        "solve_cpu_ms_mean": float(diagnostic(D, "cpu_ms")[1:].mean()),
        "solve_cpu_ms_p95": float(np.percentile(diagnostic(D, "cpu_ms")[1:], 95)),
    }
    ref_force = ref.gamma[-1] / h
    if "FL_wall" in names:  # the wall contacts: force at the end (mean of the last 0.25 s) vs the reference's
        idx = [names.index("FL_wall"), names.index("FR_wall")]
        tail = F[t >= duration - 0.25 - 1e-9][:, idx]
        out["wall_force_final_n"] = tail.mean(axis=0).round(2).tolist()
        out["wall_force_reference_n"] = ref_force[idx].round(2).tolist()
        out["wall_contact_fraction_last_0.5s"] = float(np.mean(F[t >= duration - 0.5 - 1e-9][:, idx] > 1.0))
    else:  # the step: the front feet's normal forces (on the box top) at the end
        idx = [names.index("FL_ground"), names.index("FR_ground")]
        tail = F[t >= duration - 0.25 - 1e-9][:, idx]
        out["front_feet_force_final_n"] = tail.mean(axis=0).round(2).tolist()
        out["front_feet_force_reference_n"] = ref_force[idx].round(2).tolist()
    out["fell"] = bool(q[:, 2].min() < 0.15)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", metavar="PATH", required=True)
    ap.add_argument("--only", nargs="*", default=None, help="reference names (default: go1_step go1_wall_stand)")
    ap.add_argument("--substeps", type=int, default=5, help="simulator steps per controller period")
    ap.add_argument("--hold", type=float, default=1.0, help="seconds simulated after the reference's end")
    ap.add_argument("--horizon", type=int, default=None, help="planning knots (default: Table V's)")
    args = ap.parse_args(argv)
    names = args.only or ["go1_step", "go1_wall_stand"]
    out = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform()}, "runs": {}}
    for name in names:
        if not motions.reference_path(name).is_file():
            out["runs"][name] = {"skipped": "not generated"}
            continue
        out["runs"][name] = run(name, substeps=args.substeps, hold=args.hold, horizon=args.horizon)
        print(json.dumps({name: out["runs"][name]}), flush=True)
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, "w") as fh:
        json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
