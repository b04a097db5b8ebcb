#!/usr/bin/env python
"""Residuals of the published point-foot references in our point-foot discrete dynamics.

For the four point-foot references published with the original implementation
(``../shared/references/*.npz``; validation data, not part of this repository)
this script evaluates, for every step t (q_t, q_{t+1}, u_t, γ_t, b_t → q_{t+2}),
the momentum residual of eq. 5' in its nonlinear form (every term at q⁺):

    r_t = M (v⁺ − v) + h C(q⁺, v⁺) − Jn(q⁺)ᵀ γ − P(q⁺)ᵀ β − B(q⁺) u

of :class:`cimpc_drake.contact.point_foot.PointFootModel` with the reference
implementation's parameters (:func:`~cimpc_drake.contact.point_foot.reference_params`:
body 13.5 kg, inertia diag(0.178533, 0.377999, 0.456542), feet 0.2 kg, μ 0.3),
and reports max_t ‖r_t‖∞ / (m g h), the median over steps and the worst step's
per-coordinate breakdown.  It also reports the same with the reference's
joint damping (10 N·s/m, 30 N·m·s, 10 N·s/m) in C, and a least-squares fit of
(m_b, I_xx, I_yy, I_zz, m_f, d_p, d_θ, d_f) to the data (the residual is affine
in them), which shows which parameters each file was made with.

Data conventions (found from the data): the coordinates are ours (body p,
Euler angles, feet FL, FR, RL, RR in the world); u is the force on the body at
each foot (world frame); b's four friction directions per contact are
(+t1, +t2, −t1, −t2) (converted to our (+t1, −t1, +t2, −t2)); the wall stand's
contacts are the four feet on the ground, then the four against a wall at
x = 0.25 facing −x; the box step's box top is at z = 0.1 (front feet at x = 0.33).

    python benchmarks/point_foot_residuals.py --json point_foot_residuals.json [--references DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from cimpc_drake.contact import terrain as T
from cimpc_drake.contact.dynamics import _momentum_residual
from cimpc_drake.contact.point_foot import FootContact, PointFootModel, reference_params

GRAVITY = 9.81
DEFAULT_REFERENCES = Path(__file__).resolve().parents[1].parent / "shared" / "references"
NAMES = ("point_foot_quadruped__inplace_trot_v1", "centroidal_quadruped__inplace_trot_v7",
         "centroidal_quadruped__wall_stand_FL_4", "centroidal_quadruped_box__step_over_box_v2")
FIT_NAMES = ("body_mass", "Ixx", "Iyy", "Izz", "foot_mass", "damping_body", "damping_orientation", "damping_feet")


def model_for(name: str, params) -> PointFootModel:
    """The point-foot model with the terrain of reference ``name``."""
    if "wall" in name:
        terrain = T.combine(T.flat(0.0), T.wall(0.25, "-x"))
        contacts = [FootContact(i) for i in range(4)] + [FootContact(i, "wall") for i in range(4)]
        return PointFootModel(params, terrain, contacts)
    if "box" in name:
        return PointFootModel(params, T.box_step(0.15, 0.1, smoothing=0.02))
    return PointFootModel(params, T.flat(0.0))


def load(name: str, references: Path) -> dict:
    with np.load(Path(references) / f"{name}.npz") as f:
        d = {k: f[k] for k in f.files}
    T_, nb = d["b"].shape
    d["beta"] = d["b"].reshape(T_, nb // 4, 4)[:, :, [0, 2, 1, 3]].reshape(T_, nb)  # (t1,t2,-t1,-t2) -> ours
    return d


def residuals(model, d: dict) -> np.ndarray:
    """(T, 18) momentum residuals (impulses)."""
    h = float(d["h"])
    out = np.empty((d["u"].shape[0], 18))
    for t in range(d["u"].shape[0]):
        lam = np.concatenate([d["gamma"][t], d["beta"][t]])
        out[t] = _momentum_residual(model, d["q"][t], d["q"][t + 1], d["q"][t + 2], d["u"][t], lam, h, 4)
    return out


def _with(params, theta):
    mb, ixx, iyy, izz, mf, dp, dth, df = theta
    return replace(params, body_mass=mb, body_inertia=(ixx, iyy, izz), foot_mass=mf, damping=(dp, dth, df))


def fit(name: str, d: dict) -> dict:
    """Least-squares (m_b, I, m_f, damping) making the residual smallest (it is affine in them)."""
    p0 = reference_params()
    th0 = np.array([13.5, 0.178533, 0.377999, 0.456542, 0.2, 1.0, 1.0, 1.0])
    r0 = residuals(model_for(name, _with(p0, th0)), d).ravel()
    cols = []
    for i in range(len(th0)):
        th = th0.copy()
        th[i] += 1.0
        cols.append(residuals(model_for(name, _with(p0, th)), d).ravel() - r0)
    A = np.array(cols).T
    dth, *_ = np.linalg.lstsq(A, -r0, rcond=None)
    th = th0 + dth
    try:
        r = residuals(model_for(name, _with(p0, np.maximum(th, 1e-9))), d)
        scale = (th[0] + 4 * th[4]) * GRAVITY * float(d["h"])
        rel = float(np.abs(r).max() / scale)
    except ValueError:
        rel = float("nan")
    return {"parameters": dict(zip(FIT_NAMES, [round(float(x), 6) for x in th])), "max_residual": rel}


def analyse(name: str, references: Path = DEFAULT_REFERENCES, *, with_fit: bool = True) -> dict:
    d = load(name, references)
    p = reference_params()
    scale = p.total_mass * GRAVITY * float(d["h"])
    out = {"T": int(d["u"].shape[0]), "h": float(d["h"])}
    for label, params in (("no_damping", replace(p, damping=(0.0, 0.0, 0.0))), ("with_damping", p)):
        r = residuals(model_for(name, params), d)
        rel = np.abs(r).max(axis=1) / scale
        worst = int(np.argmax(rel))
        out[label] = {"max": float(rel.max()), "median": float(np.median(rel)), "worst_step": worst,
                      "worst_rows": [round(float(x), 5) for x in np.abs(r[worst]) / scale]}
    if with_fit:
        out["fit"] = fit(name, d)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--references", type=Path, default=DEFAULT_REFERENCES)
    args = ap.parse_args(argv)
    if not args.references.is_dir():
        print(f"no published references at {args.references}", file=sys.stderr)
        return 2
    out = {}
    for name in NAMES:
        if (args.references / f"{name}.npz").is_file():
            out[name] = analyse(name, args.references)
    print(f"{'reference':45s} {'max (no damping)':>17s} {'median':>9s} {'max (damping)':>14s} {'median':>9s}"
          "  best-fit max")
    for name, e in out.items():
        a, b = e["no_damping"], e["with_damping"]
        print(f"{name:45s} {a['max']:17.2e} {a['median']:9.2e} {b['max']:14.2e} {b['median']:9.2e}"
              f"  {e['fit']['max_residual']:.2e} {e['fit']['parameters']}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
