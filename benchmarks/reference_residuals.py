#!/usr/bin/env python
"""Residuals of the Julia CI-MPC reference motions in our discrete contact dynamics.

For the planar references ``hopper_2D__gait_forward``, ``quadruped__gait2`` and
``flamingo__gait_forward_36_4`` (``../shared/references/*.npz``, validation data
from ContactImplicitMPC.jl, not part of this repository) this script

1. converts the reference to our coordinates: q with the robot module's
   ``from_julia``; the input impulses u through the fixed matrix ``U`` with
   ``B U = A⁻ᵀ B_jᵀ`` (A = ∂q/∂q_julia, the Jacobian of the coordinate change,
   since generalised forces transform with its inverse transpose; ``B_j`` is
   the Julia input map, copied below from the Julia model files); the normal
   impulses γ unchanged (the Julia contact order is ours); the friction
   impulses b unchanged (Julia's ``friction_mapping = [1 -1]`` pairs (+x, −x)
   exactly as our P rows [t, −t] with t = ŷ × n = +x on flat ground);
2. evaluates, for every step t (q_t, q_{t+1}, u_t, γ_t, b_t → q_{t+2}), our momentum
   residual of eq. 5' in the nonlinear form (every term at q⁺ = q_{t+2}, C at
   (q⁺, v⁺), see :mod:`cimpc_drake.contact.dynamics`)::

       r_t = M(q⁺) (v⁺ − v) + h C(q⁺, v⁺) − Jn(q⁺)ᵀ γ − P(q⁺)ᵀ β − B(q⁺) u

   and the same with the Julia discretisation (variational midpoint: M and C
   at the midpoints q_{m1} = (q_t + q_{t+1})/2, q_{m2} = (q_{t+1} + q_{t+2})/2, C
   averaged, B at q_{m2}, contact Jacobians at q⁺, and Julia's joint damping
   −h μ_joint v_{m2} on its absolute link angles, which only the quadruped has);
3. reports max_t ‖r_t‖∞ / (m_total g h), its rms over t, the maxima over flight
   (every γ ≤ 1e-4 N·s) and stance steps, the worst step's per-coordinate
   breakdown, the contact gaps φ(q⁺) where γ > 1e-3 and the complementarity
   violations (with the reference's own μ and friction duals ψ).

Conventions found in the data (they matter for the conversion):

* ``from_julia`` of hopper / quadruped / biped adds ``CONTACT_RADIUS`` to z (our
  feet are 1 mm spheres, Julia's points).
* The hopper file's packed ``z`` is ``[q⁺, γ, b, ψ, η, s_φ, s_ψ]`` (Julia's
  ``unpack_z``; s_φ matches φ(q⁺)), not the order the references README gives.

    python benchmarks/reference_residuals.py --json residuals.json [--references DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cimpc_drake.constants import GRAVITY

FLIGHT_GAMMA = 1e-4  # N·s: a step is in flight when every normal impulse is below this
CONTACT_GAMMA = 1e-3  # N·s: contacts with larger impulses must be closed (|φ| small)
DEFAULT_REFERENCES = Path(__file__).resolve().parents[1].parent / "shared" / "references"


# ----------------------------------------------------------------------------- Julia models
# The conversion (Julia input maps, coordinate Jacobian, .npz loading) lives in the package:
# cimpc_drake.tasks.published (published_reference builds a Reference from it).
from cimpc_drake.tasks.published import PUBLISHED as REFERENCES  # noqa: E402
from cimpc_drake.tasks.published import PublishedInfo as ReferenceInfo  # noqa: E402,F401
from cimpc_drake.tasks.published import _julia_hopper_B, _robot_module, coordinate_jacobian, load_published  # noqa: E402


def julia_hopper_residual(data: dict) -> np.ndarray:
    """Residual (T, 4) of the Julia hopper_2D's own model (midpoint rule, Julia coordinates):
    M = diag(m_b + m_l, m_b + m_l, J_b + J_l, m_l), C = (0, m g, 0, 0), B as above. A check of
    how the data are read (impulses, friction order), independent of our plant."""
    mb, ml, Jb, Jl = 3.0, 0.3, 0.75, 0.075
    M = np.diag([mb + ml, mb + ml, Jb + Jl, ml])
    C = np.array([0.0, (mb + ml) * GRAVITY, 0.0, 0.0])
    q, u, g, b, h = data["q"], data["u"], data["gamma"], data["b"], float(data["h"])
    r = np.zeros((len(u), 4))
    for t in range(len(u)):
        v1 = (q[t + 1] - q[t]) / h
        v2 = (q[t + 2] - q[t + 1]) / h
        q2 = q[t + 2]
        J = np.array([[1.0, 0.0, q2[3] * math.cos(q2[2]), math.sin(q2[2])],
                      [0.0, 1.0, q2[3] * math.sin(q2[2]), -math.cos(q2[2])]])
        lam = np.array([b[t, 0] - b[t, 1], g[t, 0]])
        r[t] = M @ (v2 - v1) + h * C - _julia_hopper_B(0.5 * (q[t + 1] + q2)).T @ u[t] - J.T @ lam
    return r


# ----------------------------------------------------------------------------- conversion
def load_reference(name: str, references: Path = DEFAULT_REFERENCES) -> dict:
    """The .npz arrays of reference ``name`` as a dict (:func:`cimpc_drake.tasks.published.load_published`)."""
    return load_published(name, references)


def convert_q(module, q_julia: np.ndarray) -> np.ndarray:
    """Our plant q for Julia configurations (``module.from_julia``)."""
    return np.array(module.from_julia(q_julia), dtype=float)


# ----------------------------------------------------------------------------- analysis
@dataclass
class Analysis:
    """Per-step results of one reference (arrays over steps t = 0..T−1)."""

    name: str
    robot: str
    h: float
    scale: float  # m_total g h (N·s)
    position_names: tuple[str, ...]
    q: np.ndarray  # (T+2, nq) our coordinates
    u: np.ndarray  # (T, nu) our input impulses
    gamma: np.ndarray
    beta: np.ndarray
    flight: np.ndarray  # (T,) bool
    r_implicit: np.ndarray  # (T, nq)
    r_midpoint: np.ndarray  # (T, nq)
    phi: np.ndarray  # (T, nc) φ(q_{t+2})
    eta: np.ndarray  # (T, nc·d) P(q⁺) v⁺ + E ψ
    cone: np.ndarray  # (T, nc) μ γ − Eᵀ β
    psi: np.ndarray | None
    mu: float
    input_map: np.ndarray  # U: u_ours = U u_julia
    input_unrepresented: float  # max_t ‖A⁻ᵀ B_jᵀ − B U‖ (Julia input forces our B cannot apply)
    terms: dict  # implicit − midpoint split at the worst implicit step
    data: dict = field(repr=False, default_factory=dict)

    def rel(self, r: np.ndarray) -> np.ndarray:
        return np.abs(r).max(axis=1) / self.scale


def analyse(name: str, references: Path = DEFAULT_REFERENCES) -> Analysis:
    """Convert reference ``name`` and evaluate both residual forms at every step."""
    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.robots import get_robot

    info = REFERENCES[name]
    module = _robot_module(info.robot)
    spec = get_robot(info.robot)
    model = PlantContactModel.from_spec(spec)
    data = load_reference(name, references)
    h = float(data["h"])
    qj = np.asarray(data["q"], dtype=float)
    T = data["u"].shape[0]
    q = convert_q(module, qj)
    nq = q.shape[1]
    scale = model.plant.CalcTotalMass(model.context) * GRAVITY * h

    # Coordinate change and input map.
    A = coordinate_jacobian(module, qj[0])
    AinvT = np.linalg.inv(A).T
    B0 = model.evaluate(q[2]).B
    tau_per_u = AinvT @ info.julia_B(qj[2]).T  # generalised impulse (ours) per unit Julia input
    U = np.linalg.lstsq(B0, tau_per_u, rcond=None)[0]
    U[np.abs(U) < 1e-9] = 0.0
    u = data["u"] @ U.T
    gamma = np.asarray(data["gamma"], dtype=float)  # same contact order
    beta = np.asarray(data["b"], dtype=float)  # same (+t, −t) order and sign
    damping = np.zeros(nq) if not info.julia_joint_damping else np.asarray(info.julia_joint_damping)

    nc, nb = gamma.shape[1], beta.shape[1]
    d = nb // nc
    E = np.kron(np.eye(nc), np.ones((d, 1)))
    mu = float(data.get("mu", spec.friction))
    psi = data.get("psi")

    r_imp = np.zeros((T, nq))
    r_mid = np.zeros((T, nq))
    phi = np.zeros((T, nc))
    eta = np.zeros((T, nb))
    unrep = 0.0
    split = []
    for t in range(T):
        q0, q1, q2 = q[t], q[t + 1], q[t + 2]
        v1, v2 = (q1 - q0) / h, (q2 - q1) / h
        t2 = model.evaluate(q2, v2)
        tm1 = model.evaluate(0.5 * (q0 + q1), v1)
        tm2 = model.evaluate(0.5 * (q1 + q2), v2)
        contact = t2.Jn.T @ gamma[t] + t2.P.T @ beta[t]
        mom_imp = t2.M @ (v2 - v1) + h * t2.C
        mom_mid = tm2.M @ v2 - tm1.M @ v1 + 0.5 * h * (tm1.C + tm2.C)
        vj2 = (qj[t + 2] - qj[t + 1]) / h
        damp = AinvT @ (-h * damping * vj2)
        r_imp[t] = mom_imp - contact - t2.B @ u[t]
        r_mid[t] = mom_mid - contact - tm2.B @ u[t] - damp
        tau = AinvT @ info.julia_B(0.5 * (qj[t + 1] + qj[t + 2])).T @ data["u"][t]
        unrep = max(unrep, float(np.abs(tau - tm2.B @ u[t]).max() / max(np.abs(data["u"][t]).max(), 1e-12)))
        phi[t] = t2.phi
        eta[t] = t2.P @ v2 + (E @ psi[t] if psi is not None else 0.0)
        split.append({
            "mass_matrix": (t2.M - tm2.M) @ v2 - (t2.M - tm1.M) @ v1,
            "bias": h * t2.C - 0.5 * h * (tm1.C + tm2.C),
            "input_map": -(t2.B - tm2.B) @ u[t],
            "julia_joint_damping": damp,
        })
    cone = mu * gamma - beta @ E
    flight = gamma.max(axis=1) <= FLIGHT_GAMMA
    k = int(np.argmax(np.abs(r_imp).max(axis=1)))
    terms = {key: val / scale for key, val in split[k].items()}
    terms["step"] = k
    return Analysis(
        name=name, robot=info.robot, h=h, scale=scale, position_names=tuple(model.position_names),
        q=q, u=u, gamma=gamma, beta=beta, flight=flight, r_implicit=r_imp, r_midpoint=r_mid,
        phi=phi, eta=eta, cone=cone, psi=psi, mu=mu, input_map=U, input_unrepresented=unrep,
        terms=terms, data=data,
    )


def _stats(a: Analysis, r: np.ndarray) -> dict:
    rel = a.rel(r)
    k = int(np.argmax(rel))
    c = int(np.argmax(np.abs(r[k])))
    event = None
    if k > 0 and np.any((a.gamma[k] > CONTACT_GAMMA) & (a.gamma[k - 1] <= FLIGHT_GAMMA)):
        event = "touchdown"
    elif k > 0 and np.any((a.gamma[k] <= FLIGHT_GAMMA) & (a.gamma[k - 1] > CONTACT_GAMMA)):
        event = "liftoff"
    return {
        "max_rel_residual": float(rel.max()),
        "rms_rel_residual": float(np.sqrt(np.mean(rel**2))),
        "flight_max_rel": float(rel[a.flight].max()) if a.flight.any() else None,
        "stance_max_rel": float(rel[~a.flight].max()) if (~a.flight).any() else None,
        "worst": {
            "step": k,
            "coordinate": a.position_names[c],
            "phase": "flight" if a.flight[k] else "stance",
            "contact_event": event,  # a contact closing / opening at this step
            "residual_rel": {n: float(v) for n, v in zip(a.position_names, r[k] / a.scale)},
        },
        "per_coordinate_max_rel": {n: float(v) for n, v in zip(a.position_names, np.abs(r).max(axis=0) / a.scale)},
    }


def summary(a: Analysis) -> dict:
    """The JSON record of one reference."""
    out = _stats(a, a.r_implicit)
    closed = a.gamma > CONTACT_GAMMA
    out["max_gap_in_contact_m"] = float(np.abs(a.phi[closed]).max()) if closed.any() else None
    out["midpoint"] = _stats(a, a.r_midpoint)
    out["implicit_minus_midpoint_at_worst"] = {
        "step": a.terms["step"],
        **{key: {n: float(v) for n, v in zip(a.position_names, a.terms[key])}
           for key in ("mass_matrix", "bias", "input_map", "julia_joint_damping")},
    }
    comp = {
        "min_phi_m": float(a.phi.min()),
        "max_gamma_phi": float(np.max(a.gamma * np.maximum(a.phi, 0.0))),
        "min_cone_slack": float(a.cone.min()),
        "mu": a.mu,
    }
    if a.psi is not None:
        # η = P(q⁺) v⁺ + E ψ with the reference's ψ. On open contacts (γ ≈ 0, β ≈ 0) the
        # reference's ψ need not bound the sliding speed (the hopper's does not), so η ≥ 0 is
        # checked on closed contacts, where it decides stick / slip.
        d = a.beta.shape[1] // a.gamma.shape[1]
        closed_b = np.repeat(closed, d, axis=1)
        comp["min_eta_closed"] = float(a.eta[closed_b].min()) if closed_b.any() else None
        comp["min_eta_open"] = float(a.eta[~closed_b].min()) if (~closed_b).any() else None
        comp["max_beta_eta"] = float(np.max(a.beta * np.maximum(a.eta, 0.0)))
        comp["max_psi_cone"] = float(np.max(a.psi * np.maximum(a.cone, 0.0)))
        if "eta" in a.data:
            dev = np.abs(a.eta - a.data["eta"])
            comp["max_eta_vs_reference_closed"] = float(dev[closed_b].max()) if closed_b.any() else None
        comp["friction_directions"] = d
    out["complementarity"] = comp
    out["steps"] = int(a.gamma.shape[0])
    out["flight_steps"] = int(a.flight.sum())
    out["scale_m_g_h"] = a.scale
    out["input_map"] = a.input_map.tolist()
    out["input_unrepresented_per_unit_u"] = a.input_unrepresented
    if a.robot == "hopper":
        out["julia_own_model_max_rel"] = float(np.abs(julia_hopper_residual(a.data)).max() / a.scale)
        out["sum_gamma_over_T_m_g_h"] = float(a.gamma.sum() / (len(a.gamma) * a.scale))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--json", type=Path, help="write the results to this file")
    p.add_argument("--references", type=Path, default=DEFAULT_REFERENCES)
    args = p.parse_args(argv)
    if not args.references.is_dir():
        print(f"{args.references} is absent: nothing to do", file=sys.stderr)
        return 1
    results = {}
    for name in REFERENCES:
        if not (args.references / f"{name}.npz").is_file():
            print(f"{name}: missing, skipped", file=sys.stderr)
            continue
        s = summary(analyse(name, args.references))
        results[name] = s
        fl = "n/a" if s["flight_max_rel"] is None else f"{s['flight_max_rel']:.4f}"
        w = s["worst"]
        print(f"{name:30s} implicit max {s['max_rel_residual']:.4f} rms {s['rms_rel_residual']:.4f} "
              f"flight {fl} stance {s['stance_max_rel']:.4f} worst t={w['step']} {w['coordinate']} "
              f"{w['phase']}{' (' + w['contact_event'] + ')' if w['contact_event'] else ''} | midpoint max "
              f"{s['midpoint']['max_rel_residual']:.2e} | gap {s['max_gap_in_contact_m']:.2e} m")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
