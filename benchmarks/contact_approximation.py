#!/usr/bin/env python
"""Foot slide under CI-MPC on Drake's MultibodyPlant by discrete contact approximation (issue 11).

Measures, on MultibodyPlant (1 ms, point contact) with the robot's default controller:

* ``quadruped__gait2`` (ContactImplicitMPC.jl's published gait, converted by
  :func:`cimpc_drake.tasks.published.published_reference`; needs ../shared/references):
  the range of each foot's x over its first rear touchdown (0.44-0.62 s), whether the
  robot falls within 1.5 s and q_rms, for each approximation (Drake 1.51's default is
  kLagged; the scenarios now use SAP);
* the shipped ``hopper-parkour``: the foot's slide after the flip landing (largest
  |x − x at touchdown| while the normal force exceeds 1 N), per approximation and
  planner friction margin ``friction_scale``.

    python benchmarks/contact_approximation.py --json out.json [--plot docs/img/contact_approximation.png]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "references"
APPROXIMATIONS = ("lagged", "sap", "similar", "tamsi")


def _with_approximation(approx):
    """Context: AddSimulatedRobot's MultibodyPlant built with ``approx``."""
    import contextlib

    import cimpc_drake.contact.plant as cp

    @contextlib.contextmanager
    def ctx():
        orig = cp.add_robot_plant

        def patched(*a, **k):
            k["discrete_contact_approximation"] = approx
            return orig(*a, **k)

        cp.add_robot_plant = patched
        try:
            yield
        finally:
            cp.add_robot_plant = orig

    return ctx()


def quadruped_published(approx: str, duration: float = 1.5) -> dict:
    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.diagrams import build_gait, run_scenario
    from cimpc_drake.robots import get_robot
    from cimpc_drake.tasks.published import published_reference

    ref = published_reference("quadruped__gait2", SHARED)
    spec = get_robot("quadruped")
    model = PlantContactModel.from_spec(spec)
    with _with_approximation(approx):
        sc = build_gait(robot=spec, reference=ref, name="quadruped-gait2", plant="drake", progress_tol=0.03,
                        q_rms_max=0.02)
    res = run_scenario(sc, duration)
    t, q = res.t, res.x[:, : spec.nq]
    feet = np.array([model.contact_positions(r)[:, 0] for r in q])
    w = (t > 0.44) & (t < 0.62)
    ref_feet = np.array([model.contact_positions(r)[:, 0] for r in ref.q_at(np.round(t / ref.h).astype(int) + 1)])
    return {"approximation": approx, "fell": res.failure_reason.startswith("fell"), "reason": res.failure_reason,
            "q_rms": res.summary(ref, ref.h * 1e3)["tracking"]["q_rms"],
            "foot_x_range_touchdown_m": np.ptp(feet[w], axis=0).tolist(),
            "_t": t, "_feet": feet, "_ref_feet": ref_feet, "_forces": res.forces}


def parkour_landing(approx: str, friction_scale: float) -> dict:
    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.parkour import IMPACT_THRESHOLD, build_hopper_parkour
    from cimpc_drake.robots import get_robot
    from cimpc_drake.tasks.parkour import parkour_terrain

    spec = get_robot("hopper")
    model = PlantContactModel.from_spec(spec, terrain=parkour_terrain())
    cfg = dataclasses.replace(spec.defaults.controller, impact_threshold=IMPACT_THRESHOLD,
                              friction_scale=friction_scale)
    with _with_approximation(approx):
        sc = build_hopper_parkour(plant="drake", config=cfg)
    ref = sc.reference
    res = run_scenario(sc, ref.T * ref.h + 0.2)
    t = res.t
    foot = np.array([model.contact_positions(r)[0] for r in res.x[:, : spec.nq]])
    on = res.forces[:, 0] > 1.0
    t_flip = ref.metadata["segments"][-1]["first_knot"] * ref.h
    idx = np.where(on[1:] & ~on[:-1])[0] + 1
    idx = idx[t[idx] > t_flip + 0.1]
    k = int(idx[0]) if len(idx) else None
    slide = None if k is None else float(np.max(np.abs(foot[k:][on[k:]][:, 0] - foot[k, 0])))
    return {"approximation": approx, "friction_scale": friction_scale, "success": bool(res.success),
            "reason": res.failure_reason, "landing_time_s": None if k is None else float(t[k]),
            "landing_slide_m": slide, "_t": t, "_foot": foot}


def plot(quad: list, park: list, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    for r in quad:
        if r["approximation"] in ("lagged", "sap"):
            ax[0].plot(r["_t"], r["_feet"][:, 1], label=f"foot 2, {r['approximation']}")
    if quad:
        ax[0].plot(quad[0]["_t"], quad[0]["_ref_feet"][:, 1], "k--", label="reference")
        ax[0].set_xlim(0.3, 0.9)
    ax[0].set(xlabel="t (s)", ylabel="foot x (m)", title="quadruped__gait2, first rear touchdown")
    ax[0].legend()
    for r in park:
        if r["friction_scale"] == 1.0:
            ax[1].plot(r["_t"], r["_foot"][:, 0], label=f"{r['approximation']}: slide {100 * r['landing_slide_m']:.1f} cm")
    ax[1].set(xlim=(3.7, 4.5), xlabel="t (s)", ylabel="foot x (m)", title="hopper-parkour flip landing")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", required=True)
    ap.add_argument("--plot", default=None)
    ap.add_argument("--approximations", default="lagged,sap")
    ap.add_argument("--friction-scales", default="1.0,0.7")
    a = ap.parse_args(argv)
    approx = a.approximations.split(",")
    scales = [float(s) for s in a.friction_scales.split(",")]
    quad = [quadruped_published(x) for x in approx] if SHARED.is_dir() else []
    park = [parkour_landing(x, s) for x in approx for s in scales]
    out = {"quadruped__gait2": [{k: v for k, v in r.items() if not k.startswith("_")} for r in quad],
           "hopper_parkour_landing": [{k: v for k, v in r.items() if not k.startswith("_")} for r in park]}
    Path(a.json).write_text(json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))
    if a.plot:
        plot(quad, park, a.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
