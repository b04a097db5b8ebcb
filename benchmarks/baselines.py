#!/usr/bin/env python
"""Baselines side by side with CI-MPC (issue 17; paper Tables I-III).

Table I: CI-MPC on the pushbot (``pushbot-push``, LcpSimulator) vs hybrid MPC by MIQP on the
pendulum between stiff walls (PWA model, the reference code's push schedule), planning time
per step in thread CPU time (mean ± std, max) and success:
  * ``miqp_time_limited``: 1 s CPU per step, the whole 380-step run;
  * ``miqp_optimal``: to optimality (relative gap 1e-6) but capped at ``--optimal-cap`` s per
    step, for the first ``--optimal-steps`` steps (the cap and the partial run are reported).
Table II: Raibert hopping vs CI-MPC on the planar hopper (hops before failure).
Table II, 3-D (``raibert3d``): Raibert hopping vs CI-MPC on the 3-D hopper, the terrains experiment's grounds.
Convex MPC (``convex_mpc``): the Go1 point-foot trot, pushes survived, stepping onto the box.
Convex MPC on the full Go1 (``convex_mpc_go1``): side by side with CI-MPC on the full Drake Go1
(sensors, Kalman filter, force controller): the 10 s trot (update CPU time), the largest lateral and
forward push survived (bisection as ``benchmarks/go1_push.py``), and go1-step.
Table III (``pratt``): Pratt's walking state machine vs CI-MPC on the planar biped: steps before
failure on flat ground and on inclines, and the largest incline walked (the incline experiment's jobs).

    python benchmarks/baselines.py --json baselines.json [--parts miqp,cimpc,raibert]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

PARTS = ("miqp", "miqp_optimal", "cimpc", "raibert", "pratt", "raibert3d", "convex_mpc", "convex_mpc_go1")


def _stats_ms(seconds) -> dict:
    s = 1e3 * np.asarray(seconds, float)
    if not len(s):
        return {}
    return {"mean": float(s.mean()), "std": float(s.std()), "max": float(s.max()), "p50": float(np.median(s)),
            "n": int(len(s))}


def miqp_run(time_limit, steps: int, solver: str = "scip") -> dict:
    from cimpc_drake.baselines.miqp_controller import MiqpConfig
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import build_pendulum_miqp

    cfg = MiqpConfig(time_limit=time_limit, solver=solver)
    sc = build_pendulum_miqp(config=cfg)
    p = sc.controller.problem
    t0 = time.perf_counter()
    res = run_scenario(sc, steps * cfg_dt(sc))
    sols = sc.controller.solutions
    status = [s.status for s in sols]
    return {
        "solver": sc.controller.solver.name, "time_limit_s": time_limit, "steps": steps,
        "variables": p.n_vars, "binary": p.n_binary, "constraints": p.n_constraints,
        "planning_ms": _stats_ms(sc.controller.solve_times),
        "status_counts": {k: status.count(k) for k in sorted(set(status))},
        "steps_over_budget_0.04s": int(np.sum(np.asarray(sc.controller.solve_times) > 0.04)),
        "fallbacks": int(np.sum(res.diagnostics[:, 4] > 0)),
        "success": bool(res.success), "failure_reason": res.failure_reason,
        "max_abs_theta": float(np.abs(res.x[:, 0]).max()),
        "final_state": res.x[-1].tolist(),
        "wall_time_s": time.perf_counter() - t0,
    }


def cfg_dt(sc) -> float:
    return sc.reference.h


def cimpc_pushbot(duration: float = 12.0) -> dict:
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.pushbot import build_pushbot_push

    sc = build_pushbot_push(plant="lcp")
    res = run_scenario(sc, duration)
    cpu = 1e-3 * res.diagnostic("cpu_ms")  # the controller's thread CPU time per update (s)
    return {"scenario": "pushbot-push", "plant": "lcp", "duration_s": duration,
            "period_ms": sc.reference.h * 1e3, "planning_ms": _stats_ms(cpu),
            "steps_over_budget": int(np.sum(np.asarray(cpu) > sc.reference.h)),
            "success": bool(res.success), "failure_reason": res.failure_reason}


def rough_terrain():
    """The rough terrain of the hopping comparison: a 3 cm sinusoid of 1 m wavelength."""
    from cimpc_drake.contact import terrain

    return terrain.sinusoid(0.03, 1.0, x_range=(-2.0, 6.0))


def count_hops(res) -> dict:
    """Lift-offs (foot normal force > 0 then 0) before the first fall (the hopper's FALL limits)."""
    from cimpc_drake.diagrams.baselines import HOPPER_FALL, hopper_fall

    ok, why, k = hopper_fall(res.x, *HOPPER_FALL)
    f = res.forces[: (len(res.forces) if k is None else k), 0]
    hops = int(np.sum((f[:-1] > 1e-6) & (f[1:] <= 1e-6)))
    return {"hops": hops, "fell": not ok, "fall": why, "x_progress_m": float(res.x[-1, 0] - res.x[0, 0]),
            "simulated_s": float(res.sim_time_s)}


def hops_table(duration: float) -> dict:
    """Table II: hops before failure of Raibert's controller and CI-MPC (hopper-forward), on flat
    ground and on :func:`rough_terrain`, LcpSimulator. CI-MPC's planner model has the terrain;
    Raibert's controller knows nothing of it."""
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import BASELINES, build_hopper_raibert
    from cimpc_drake.diagrams.gait import build_gait

    out = {}
    for terrain_name, terrain in (("flat", None), ("sinusoid_3cm", rough_terrain)):
        raibert_forward = BASELINES[("hopper-forward", "raibert")]
        runs = {
            "raibert": lambda: raibert_forward(plant="lcp", terrain=terrain) if terrain else raibert_forward(plant="lcp"),
            "cimpc": lambda: build_gait(robot="hopper", reference="hopper_forward", name="hopper-forward",
                                        plant="lcp", terrain=terrain),
        }
        for policy, build in runs.items():
            sc = build()
            res = run_scenario(sc, duration)
            out[f"{policy}/{terrain_name}"] = count_hops(res)
            print(policy, terrain_name, out[f"{policy}/{terrain_name}"], flush=True)
    del build_hopper_raibert
    return out


def experiment_job(controller: str, plant: str, degrees: float, duration: float) -> dict:
    """One job of the ``incline`` experiment (0 deg: flat) run by ``controller``, as ``cimpc experiment
    incline --controller NAME`` runs it: touchdowns before failure, fall time, progress."""
    from cimpc_drake.experiments.jobs import Job, run_job

    job = Job(f"biped-{degrees:g}deg-{plant}", "incline", "biped-walk", plant, 0, duration,
              {"kind": "incline", "degrees": float(degrees), "x0": 0.3}, group=f"{degrees:g} deg", controller=controller)
    t0 = time.thread_time()
    rec = run_job(job.to_dict())
    out = {"status": rec["status"], "cpu_s": round(time.thread_time() - t0, 1)}
    if rec["status"] == "done":
        o = rec["outcome"]
        out.update(ok=o["ok"], touchdowns=o["touchdowns"], fell_at_s=o["fell_at_s"], progress_m=round(o["progress_m"], 3),
                   reason=o["reason"])
    else:
        out["error"] = rec.get("error")
    return out


def walking_table(duration: float, inclines_cimpc, inclines_pratt, flat_plants) -> dict:
    """Table III: steps before failure on flat ground (each plant) and on inclines (Drake's plant),
    Pratt's state machine vs CI-MPC, through the incline experiment's jobs; each incline sweep
    stops at its first failure; the largest incline walked (all smaller ones too)."""
    out = {"duration_s": duration, "flat": {}, "incline": {}, "largest_incline_deg": {}}
    for controller in ("pratt", "cimpc"):
        for plant in flat_plants:
            r = experiment_job(controller, plant, 0.0, duration)
            out["flat"][f"{controller}/{plant}"] = r
            print("flat", controller, plant, r, flush=True)
        largest = 0.0
        for deg in (inclines_pratt if controller == "pratt" else inclines_cimpc):
            r = experiment_job(controller, "drake", deg, duration)
            out["incline"][f"{controller}/{deg:g}"] = r
            print("incline", controller, deg, r, flush=True)
            if not r.get("ok"):
                break
            largest = deg
        out["largest_incline_deg"][controller] = largest
    return out


#: the terrains experiment's ground (cimpc_drake.experiments.jobs.make_terrain), its two amplitude levels
TERRAINS_3D = ({"terrain": "flat"}, {"terrain": "sinusoid", "amplitude": 0.02}, {"terrain": "sinusoid", "amplitude": 0.04},
               {"terrain": "steps", "amplitude": 0.02}, {"terrain": "steps", "amplitude": 0.04})


def hopper3d_run(controller: str, plant: str, terrain: dict, duration: float) -> dict:
    """The 3-D hopper on one of the terrains experiment's grounds (features from x0 = 0.2 m, ahead of
    the foot), hopping forward: Raibert's controller, or CI-MPC on hopper3d_forward with the terrain
    jobs' settings (planner on flat ground, contact-height heuristic eq. 38, start lifted onto the
    ground). Hops (touchdowns) before the first fall, as the experiments count them."""
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import build_hopper3d_raibert
    from cimpc_drake.diagrams.gait import build_gait
    from cimpc_drake.experiments.compat import controller_config
    from cimpc_drake.experiments.jobs import IMPACT_THRESHOLD, fall_time, make_terrain, touchdowns
    from cimpc_drake.robots import get_robot
    from cimpc_drake.tasks import load_reference

    spec = get_robot("hopper3d")
    terr = make_terrain({**terrain, "x0": 0.2})
    lift = max(0.0, float(np.ravel(terr.surface("ground").height(np.array([0.0])))[0]))
    if controller == "raibert":
        sc = build_hopper3d_raibert(plant=plant, terrain=lambda: terr)
    else:
        ref = load_reference("hopper3d_forward")
        q0 = np.array(ref.q[1], float)
        q0[2] += lift
        sc = build_gait(robot="hopper3d", reference=ref, name="hopper3d-forward", plant=plant,
                        plant_terrain=lambda: terr, q0=q0, v0=(ref.q[1] - ref.q[0]) / ref.h,
                        config=controller_config("hopper3d", impact_threshold=IMPACT_THRESHOLD))
    t0 = time.thread_time()
    res = run_scenario(sc, duration)
    res.plant_terrain = terr
    t_fall, why = fall_time(res, "hopper3d")
    return {"hops": touchdowns(res, spec, t_fall), "fell_at_s": t_fall, "fall": why,
            "x_progress_m": round(float(res.x[-1, 0] - res.x[0, 0]), 3),
            "max_abs_roll": round(float(np.abs(res.x[:, 5]).max()), 4), "cpu_s": round(time.thread_time() - t0, 1)}


def hops3d_table(duration: float, plants) -> dict:
    """Table II, 3-D: hops before failure of Raibert's controller and CI-MPC on each terrain."""
    out = {"duration_s": duration}
    for plant in plants:
        for terrain in TERRAINS_3D:
            label = terrain["terrain"] + (f"-{terrain['amplitude']:g}" if "amplitude" in terrain else "")
            for controller in ("raibert", "cimpc"):
                r = hopper3d_run(controller, plant, terrain, duration)
                out[f"{controller}/{label}/{plant}"] = r
                print("hopper3d", controller, label, plant, r, flush=True)
    return out


def convex_mpc_table(trot_s: float, push_steps: int, push_duration: float) -> dict:
    """Convex MPC on the Go1 point-foot model (LcpSimulator): the go1_trot trot (update thread CPU
    time per 25 ms QP, success), the largest body push survived (no fall; the drift it causes is
    recorded) at t = 1 s in x and in y (the pushes experiment's bisection: doubling from 4 N s, then
    halving the bracket), and go1_step (front feet onto the 0.1 m box) on the box terrain."""
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import build_go1_point_foot_convex_mpc
    from cimpc_drake.experiments.definitions import push_chain

    def run(duration, **kw):
        sc = build_go1_point_foot_convex_mpc(**kw)
        t0 = time.thread_time()
        res = run_scenario(sc, duration)
        return sc, res, time.thread_time() - t0

    sc, res, cpu = run(trot_s)
    d = res.diagnostics
    out = {"trot": {"duration_s": trot_s, "success": bool(res.success), "reason": res.failure_reason,
                    "period_ms": sc.controller.config.period * 1e3, "solver": sc.controller.config.solver,
                    "update_cpu_ms": _stats_ms(d[:, 8] / 1e3), "qp_cpu_ms": _stats_ms(d[:, 9] / 1e3),
                    "qp_failures": int(d[:, 2].sum()), "run_cpu_s": round(cpu, 1)}}
    print("convex mpc trot", out["trot"], flush=True)
    for axis, index in (("x", 0), ("y", 1)):
        outcomes, tried = [], []
        while True:
            values, lo, hi = push_chain(4.0, push_steps, outcomes)
            if len(outcomes) >= len(values):
                break
            imp = np.zeros((1, 18))
            imp[0, index] = values[len(outcomes)]
            _, r, _ = run(push_duration, pushes=((1.0,), imp), max_drift=None)  # survived: no fall
            outcomes.append(bool(r.success))
            drift = float(np.hypot(*(r.x[-1, :2] - r.x[0, :2])))
            tried.append({"impulse_Ns": values[len(outcomes) - 1], "ok": bool(r.success), "reason": r.failure_reason,
                          "end_drift_m": round(drift, 3)})
            print("convex mpc push", axis, tried[-1], flush=True)
        _, lo, hi = push_chain(4.0, push_steps, outcomes)
        out[f"push_{axis}"] = {"largest_survived_Ns": lo, "smallest_failed_Ns": hi, "runs": tried}
    _, r, _ = run(3.2, reference="go1_step", terrain="step")
    out["step_onto_box"] = {"success": bool(r.success), "reason": r.failure_reason,
                            "front_feet_z_end_m": np.round(r.x[-1, [8, 11]], 3).tolist()}
    print("convex mpc step", out["step_onto_box"], flush=True)
    return out


def _go1_builder(controller: str, **kw):
    """The Go1 trot under ``controller`` ("cimpc" or "convex-mpc") with build_go1's keywords."""
    from cimpc_drake.diagrams.go1 import build_go1

    if controller == "cimpc":
        return build_go1(motion="go1_trot", name="go1-trot", **kw)
    from cimpc_drake.diagrams.baselines import build_go1_convex_mpc

    return build_go1_convex_mpc(motion="go1_trot", **kw)


def go1_side_by_side(controllers, estimator: str, trot_s: float, push_max: float, push_iterations: int,
                     push_time: float, save, sections=("trot", "push", "step"), push_above=()) -> dict:
    """CI-MPC and convex MPC on the full Drake Go1 (module docstring); ``save(out)`` after each run.
    ``sections``: which of the trot, push and step runs; ``push_above``: impulses tried in
    ascending order (until one fails) when a bisection's upper end ``push_max`` survives."""
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import build_go1_step_convex_mpc
    from cimpc_drake.diagrams.go1_terrain import build_go1_step

    out = {"settings": {"estimator": estimator, "trot_s": trot_s, "push_max_Ns": push_max,
                        "push_iterations": push_iterations, "push_time_s": push_time, "push_duration_s": 0.1,
                        "plant": "drake SAP 1 ms", "clock": "thread CPU"}}
    for c in (controllers if "trot" in sections else ()):
        sc = _go1_builder(c, plant="drake", estimator=estimator, duration=trot_s)
        t0 = time.perf_counter()
        res = run_scenario(sc, trot_s)
        d = res.diagnostics
        out[f"{c}_trot"] = {"success": bool(res.success), "reason": res.failure_reason,
                            "period_ms": sc.controller.period * 1e3, "updates": int(len(d)),
                            "update_cpu_ms": _stats_ms(d[:, 8] / 1e3), "failures": int(d[:, 4].sum()),
                            "wall_s": round(time.perf_counter() - t0, 1)}
        print(c, "trot", out[f"{c}_trot"], flush=True)
        save(out)
    for c in (controllers if "push" in sections else ()):
        for name, direction in (("lateral", (0.0, 1.0, 0.0)), ("forward", (1.0, 0.0, 0.0))):
            cache = {}

            def trial(imp):
                if imp not in cache:
                    sc = _go1_builder(c, plant="drake", estimator=estimator,
                                      pushes=([push_time], [np.asarray(direction) * imp]))
                    r = run_scenario(sc, push_time + 2.0)
                    cache[imp] = {"impulse_Ns": float(imp), "survived": bool(r.success), "reason": r.failure_reason,
                                  "end_foot_error_m": sc.extra.get("checks", {}).get("end_foot_error_m")}
                    print(c, name, cache[imp], flush=True)
                return cache[imp]

            # strict: issue 13's criteria (no fall, trot resumed, feet within 0.15 m of the reference at
            # the end); no_fall: the same without the end-position check (a drift allowed)
            for crit, ok in (("strict", lambda r: r["survived"]),
                             ("no_fall", lambda r: r["survived"] or r["reason"].startswith("a foot ends"))):
                lo, hi = 0.0, push_max
                if ok(trial(hi)):
                    lo, hi = hi, None
                    for above in sorted(a for a in push_above if a > push_max):
                        if not ok(trial(above)):
                            hi = above
                            break
                        lo = above
                else:
                    for _ in range(push_iterations):
                        mid = 0.5 * (lo + hi)
                        lo, hi = (mid, hi) if ok(trial(mid)) else (lo, mid)
                out[f"{c}_push_{name}_{crit}"] = {"survived_Ns": lo, "failed_Ns": hi}
            out[f"{c}_push_{name}_trials"] = [cache[k] for k in sorted(cache)]
            save(out)
    for label, build in (("cimpc", build_go1_step), ("convex-mpc_trot_schedule", build_go1_step_convex_mpc),
                         ("convex-mpc_step_schedule", lambda **kw: build_go1_step_convex_mpc(schedule="go1_step", **kw))):
        if label.split("_")[0] not in controllers or "step" not in sections:
            continue
        sc = build(plant="drake", estimator=estimator)
        res = run_scenario(sc, float(sc.extra.get("duration", 5.0)))
        fig = sc.extra.get("checks", {})
        out[f"{label}_step"] = {"success": bool(res.success), "reason": res.failure_reason,
                                "final_feet_m": fig.get("final_feet_m"), "min_body_height_m": fig.get("min_body_height_m"),
                                "max_pitch_error_rad": fig.get("max_pitch_error_rad"),
                                "duration_s": float(res.sim_time_s)}
        print(label, "step", out[f"{label}_step"], flush=True)
        save(out)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH", help="write the results here (merged into the file when it exists)")
    ap.add_argument("--parts", default=",".join(PARTS), help=f"comma-separated subset of {', '.join(PARTS)}")
    ap.add_argument("--optimal-steps", type=int, default=30, help="steps of the solve-to-optimality run")
    ap.add_argument("--optimal-cap", type=float, default=60.0, help="CPU s cap per step of that run")
    ap.add_argument("--hop-duration", type=float, default=10.0, help="simulated s of each hopping run")
    ap.add_argument("--miqp-steps", type=int, default=380, help="steps of the time-limited run")
    ap.add_argument("--walk-duration", type=float, default=20.0, help="simulated s of each walking run")
    ap.add_argument("--inclines-cimpc", default="2.5,5,7.5,10", help="incline sweep of CI-MPC (deg)")
    ap.add_argument("--inclines-pratt", default="2.5,5,10,15,20,25,30,35", help="incline sweep of Pratt (deg)")
    ap.add_argument("--flat-plants", default="drake,lcp", help="plants of the flat walking runs")
    ap.add_argument("--push-steps", type=int, default=6, help="bisection steps of each convex MPC push")
    ap.add_argument("--hop3d-plants", default="drake", help="plants of the 3-D hopping runs")
    ap.add_argument("--go1-controllers", default="convex-mpc,cimpc", help="convex_mpc_go1: controllers compared")
    ap.add_argument("--go1-estimator", default="on", help="convex_mpc_go1: the estimator (on/off)")
    ap.add_argument("--go1-push-max", type=float, default=16.0, help="convex_mpc_go1: bisection's upper end (N s)")
    ap.add_argument("--go1-push-iterations", type=int, default=5, help="convex_mpc_go1: bisection steps")
    ap.add_argument("--go1-sections", default="trot,push,step", help="convex_mpc_go1: runs (trot,push,step)")
    ap.add_argument("--go1-push-above", default="18,20,24,32",
                    help="convex_mpc_go1: impulses (N s) tried upwards when the bisection's upper end survives")
    args = ap.parse_args(argv)
    parts = args.parts.split(",")
    unknown = [p for p in parts if p not in PARTS]
    if unknown:
        ap.error(f"unknown part(s) {', '.join(unknown)}; known: {', '.join(PARTS)}")
    out = {}
    if "miqp" in parts:
        out["miqp_time_limited"] = miqp_run(1.0, args.miqp_steps)
        print("miqp 1 s/step:", json.dumps(out["miqp_time_limited"]), flush=True)
    if "miqp_optimal" in parts:
        out["miqp_optimal"] = miqp_run(args.optimal_cap, args.optimal_steps)
        print("miqp to optimality:", json.dumps(out["miqp_optimal"]), flush=True)
    if "cimpc" in parts:
        out["cimpc_pushbot"] = cimpc_pushbot()
        print("cimpc pushbot:", json.dumps(out["cimpc_pushbot"]), flush=True)
    if "raibert" in parts:
        out["raibert"] = hops_table(args.hop_duration)
        print("raibert:", json.dumps(out["raibert"]), flush=True)
    if "pratt" in parts:
        floats = lambda text: [float(v) for v in text.split(",") if v]  # noqa: E731
        out["walking"] = walking_table(args.walk_duration, floats(args.inclines_cimpc), floats(args.inclines_pratt),
                                       [p for p in args.flat_plants.split(",") if p])
        print("walking:", json.dumps(out["walking"]), flush=True)
    if "raibert3d" in parts:
        out["raibert3d"] = hops3d_table(args.hop_duration, [p for p in args.hop3d_plants.split(",") if p])
        print("raibert3d:", json.dumps(out["raibert3d"]), flush=True)
    if "convex_mpc" in parts:
        out["convex_mpc"] = convex_mpc_table(10.0, args.push_steps, 4.0)
        print("convex_mpc:", json.dumps(out["convex_mpc"]), flush=True)
    if "convex_mpc_go1" in parts:
        def save(part):
            if args.json:
                with open(args.json + ".partial", "w") as fh:
                    json.dump(part, fh, indent=2)

        out["convex_mpc_go1"] = go1_side_by_side(args.go1_controllers.split(","), args.go1_estimator, 10.0,
                                                 args.go1_push_max, args.go1_push_iterations, 1.2, save,
                                                 sections=args.go1_sections.split(","),
                                                 push_above=[float(v) for v in args.go1_push_above.split(",") if v])
    if args.json:
        if os.path.isfile(args.json):  # runs of other parts kept
            with open(args.json) as fh:
                out = {**json.load(fh), **out}
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
