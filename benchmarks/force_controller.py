#!/usr/bin/env python
"""The Go1 low-level force controller on the full Drake Go1 (SAP, 1 ms), fed by a reference's
plans (no MPC), true state: force reproduction at rest, pushes, saturation, tick cost.

Measured (``--json PATH`` writes them):

* ``stand``: after 1.5 s on the go1_stand forces, per foot |λ_measured − λ_commanded| / |λ_commanded|
  (Drake's contact results vs the controller's ``commanded_forces``) and vs the plan's own
  λ = f + m_f g; trunk height and attitude drift;
* ``push``: the largest trunk impulse (N·s, over 20 ms at 0.5 s) survived forward (+x) and
  lateral (+y) on the stand, found by bisection (survived: trunk above half its height, |roll|,
  |pitch| < 0.5 rad throughout, back within 2 cm and level to 0.05 rad after 2.5 s), and the
  share of saturated joint-ticks (|τ| clipped at the effort limit) in the runs at 3 N·s and at
  the largest survived impulse;
* ``trot``: the go1_trot reference's plans played open loop (no MPC) for ``--trot-duration`` s:
  fell or not, saturation share, trunk drift;
* ``tick_ms``: mean and p95 of the controller's update thread CPU time (status ``cpu_ms``).

    python benchmarks/force_controller.py --json force_controller.json [--quick]
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from pydrake.systems.analysis import Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder, LeafSystem  # noqa: E402
from pydrake.systems.primitives import LogVectorOutput  # noqa: E402

from cimpc_drake.contact.plant import add_robot_plant  # noqa: E402
from cimpc_drake.robots import go1  # noqa: E402
from cimpc_drake.robots.go1_kinematics import full_configuration  # noqa: E402
from cimpc_drake.robots.go1_point_foot import go1_params, make_model  # noqa: E402
from cimpc_drake.systems.force_plan import AddReferencePlanSource, force_plan_from_reference  # noqa: E402
from cimpc_drake.systems.go1_force_controller import AddGo1ForceController, LegData, status_entry  # noqa: E402
from cimpc_drake.tasks.registry import load_reference  # noqa: E402
from cimpc_drake.diagrams.go1 import go1_leg_data  # noqa: E402

G = 9.81


class TrunkPush(LeafSystem):
    """Generalised force on the trunk's translational velocity entries: ``impulse`` (3, N·s, world)
    spread over [t0, t0 + duration)."""

    def __init__(self, nv: int, v_start: int, t0: float, duration: float, impulse):
        super().__init__()
        self._a = (t0, duration, np.asarray(impulse, float), v_start)
        self._nv = nv
        self.DeclareVectorOutputPort("generalized_force", nv, self.Calc)

    def Calc(self, context, out):
        t0, dur, J, vs = self._a
        f = np.zeros(self._nv)
        if t0 <= context.get_time() < t0 + dur - 1e-9:
            f[vs + 3:vs + 6] = J / dur
        out.SetFromVector(f)


def legs() -> LegData:
    return go1_leg_data()


def attitude(x):
    w, i, j, k = x[:, 0], x[:, 1], x[:, 2], x[:, 3]
    return np.stack([np.arctan2(2 * (w * i + j * k), 1 - 2 * (i * i + j * j)),
                     np.arcsin(np.clip(2 * (w * j - k * i), -1, 1))], axis=1)


def simulate(ref, duration: float, impulse=None, t_push: float = 0.5, push_time: float = 0.02):
    b = DiagramBuilder()
    plant, sg, mi = add_robot_plant(b, go1.SPEC, time_step=1e-3, discrete_contact_approximation="sap")
    model = make_model()
    src = AddReferencePlanSource(b, ref, model, period=0.01, horizon=2)
    fc = AddGo1ForceController(b, plant, legs(), state_port=plant.get_state_output_port(mi), plan_port=src.plan_port)
    if impulse is not None:
        trunk = plant.GetBodyByName("trunk")
        push = b.AddSystem(TrunkPush(plant.num_velocities(), trunk.floating_velocities_start_in_v(), t_push,
                                     push_time, impulse))
        b.Connect(push.get_output_port(), plant.get_applied_generalized_force_input_port())
    lx = LogVectorOutput(plant.get_state_output_port(mi), b, 0.005)
    ls = LogVectorOutput(fc.status_port, b, 1e-3)
    lc = LogVectorOutput(fc.commanded_forces_port, b, 0.005)
    sim = Simulator(b.Build())
    ctx = sim.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), mi, full_configuration(ref.q[1])[0])
    sim.AdvanceTo(duration)
    x = lx.FindLog(ctx).data().T
    st = ls.FindLog(ctx).data().T
    return plant, sim, x, st, lc.FindLog(ctx).data().T


def foot_forces(plant, context):
    res = plant.get_contact_results_output_port().Eval(context)
    feet = {plant.GetBodyByName(f"{leg}_foot").index(): i for i, leg in enumerate(go1.LEGS)}
    out = np.zeros((4, 3))
    for n in range(res.num_point_pair_contacts()):
        info = res.point_pair_contact_info(n)
        if info.bodyB_index() in feet:
            out[feet[info.bodyB_index()]] += info.contact_force()
        if info.bodyA_index() in feet:
            out[feet[info.bodyA_index()]] -= info.contact_force()
    return out


def verdict(x):
    att = attitude(x)
    fell = bool((x[:, 6] < 0.5 * x[0, 6]).any() or (np.abs(att) > 0.5).any())
    back = float(np.linalg.norm(x[-1, 4:6] - x[0, 4:6]))
    return {"fell": fell, "survived": (not fell) and back < 0.02 and float(np.abs(att[-10:]).max()) < 0.05,
            "max_deviation_m": float(np.abs(x[:, 4:6] - x[0, 4:6]).max()), "final_offset_m": back,
            "max_attitude_rad": float(np.abs(att).max())}


def saturation_share(st):
    return float(status_entry(st, "saturated").sum() / (12 * len(st)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--quick", action="store_true", help="fewer bisection steps (4 instead of 7)")
    ap.add_argument("--trot-duration", type=float, default=5.0)
    args = ap.parse_args(argv)
    out: dict = {}
    ticks = []
    stand = load_reference("go1_stand")

    t0 = time.time()
    plant, sim, x, st, cmd = simulate(stand, 1.5)
    meas = foot_forces(plant, plant.GetMyContextFromRoot(sim.get_context()))
    c = cmd[-1].reshape(4, 3)
    plan = force_plan_from_reference(stand, make_model(), 1.5, 1)
    lam = plan.forces[0].reshape(4, 3) + np.array([0, 0, go1_params().params.foot_mass * G])
    out["stand"] = {
        "force_error_vs_commanded": (np.linalg.norm(meas - c, axis=1) / np.linalg.norm(c, axis=1)).tolist(),
        "force_error_vs_plan": (np.linalg.norm(meas - lam, axis=1) / np.linalg.norm(lam, axis=1)).tolist(),
        "height_drift_m": float(np.abs(x[:, 6] - x[0, 6]).max()),
        "max_attitude_rad": float(np.abs(attitude(x)).max()),
        "saturation_share": saturation_share(st)}
    out["stand"]["max_force_error_vs_commanded"] = max(out["stand"]["force_error_vs_commanded"])
    out["stand"]["max_force_error_vs_plan"] = max(out["stand"]["force_error_vs_plan"])
    ticks.append(status_entry(st[1:], "cpu_ms"))
    print("stand", json.dumps(out["stand"]), f"({time.time() - t0:.0f} s)", flush=True)

    out["push"] = {}
    steps = 4 if args.quick else 7
    for name, axis in (("forward", 0), ("lateral", 1)):
        e = np.zeros(3)
        e[axis] = 1.0
        _, _, x, st, _ = simulate(stand, 2.5, 3.0 * e)
        r3 = dict(verdict(x), saturation_share=saturation_share(st))
        ticks.append(status_entry(st[1:], "cpu_ms"))
        lo, hi, best = 0.0, 30.0, None
        for _ in range(steps):
            mid = 0.5 * (lo + hi)
            _, _, x, st, _ = simulate(stand, 2.5, mid * e)
            v = verdict(x)
            if v["survived"]:
                lo, best = mid, dict(v, impulse_Ns=mid, saturation_share=saturation_share(st))
            else:
                hi = mid
        out["push"][name] = {"at_3Ns": r3, "largest_survived_Ns": lo, "first_failed_Ns": hi, "at_largest": best}
        print("push", name, json.dumps(out["push"][name]), f"({time.time() - t0:.0f} s)", flush=True)

    trot = load_reference("go1_trot")
    _, _, x, st, _ = simulate(trot, args.trot_duration)
    out["trot_open_loop"] = dict(verdict(x), duration_s=args.trot_duration, saturation_share=saturation_share(st),
                                 safe_mode_ticks=int(np.count_nonzero(status_entry(st[1:], "mode"))))
    ticks.append(status_entry(st[1:], "cpu_ms"))
    print("trot", json.dumps(out["trot_open_loop"]), flush=True)
    tk = np.concatenate(ticks)
    out["tick_ms"] = {"mean": float(tk.mean()), "p95": float(np.percentile(tk, 95)), "n": int(tk.size),
                      "clock": "thread CPU time of the update"}
    print("tick_ms", json.dumps(out["tick_ms"]))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
