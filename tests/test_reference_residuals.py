"""The Julia CI-MPC reference motions in our discrete contact dynamics.

Validation data (../shared/references, not part of the repository; these tests
skip without it). The analysis lives in ``benchmarks/reference_residuals.py``
(conversion of q, u, γ, b to our conventions and the per-step momentum
residual of eq. 5); these tests pin what must hold if that conversion is right.

Measured (relative to m_total g h):

=============================  ========  ========  =======  ==============
reference                      implicit  midpoint  flight   gap in contact
=============================  ========  ========  =======  ==============
hopper_2D__gait_forward        4.86      4.86      0.077    1.0e-4 m
quadruped__gait2               0.070     5.6e-6    (none)   9.4e-9 m
flamingo__gait_forward_36_4    0.047     4.0e-7    (none)   1.1e-8 m
=============================  ========  ========  =======  ==============

* quadruped and biped: with Julia's own discretisation (variational midpoint,
  plus the quadruped's joint damping 0.1·h·v on its absolute link angles) the
  residual is round-off, so coordinates, input map, contact order and friction
  signs are exact; our implicit form (eq. 5, terms at q⁺) differs from it by
  at most 0.070 / 0.047, at liftoff / touchdown steps where the swing leg's
  joint velocities jump (mass-matrix and bias terms contribute equally).
* hopper: the Julia hopper_2D model is not a multibody system; its leg force
  acts on the leg length AND, as an external force, on the body (B row
  (−sin θ, cos θ, 0, 1)), and its mass matrix is diagonal. The reference
  satisfies that model (1.3 % of m g h) but its ground impulses carry only
  half the weight (Σγ = 0.49 T m g h). Our residual is exactly that mismatch:
  in stance z it equals γ cos²θ (to 0.13 %), in flight the leg-extension
  row equals −(m_leg/m_total)·u_leg (to 0.03 %); the other coordinates are
  small in flight (≤ 1.5 %).
"""

from __future__ import annotations

import importlib.util
import math
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

REFERENCES = Path(__file__).resolve().parents[1].parent / "shared" / "references"
_SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "reference_residuals.py"

HOPPER = "hopper_2D__gait_forward"
QUADRUPED = "quadruped__gait2"
BIPED = "flamingo__gait_forward_36_4"
ALL = (HOPPER, QUADRUPED, BIPED)
MULTIBODY = (QUADRUPED, BIPED)  # Julia models that are Lagrangian multibody systems like ours

pytestmark = pytest.mark.skipif(
    not REFERENCES.is_dir(),
    reason=f"{REFERENCES} is absent (validation data is not part of the repository)",
)


def _rr():
    spec = importlib.util.spec_from_file_location("_benchmark_reference_residuals", _SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


@lru_cache(maxsize=None)
def _module():
    return _rr()


@lru_cache(maxsize=None)
def _analysis(name: str):
    if not (REFERENCES / f"{name}.npz").is_file():
        pytest.skip(f"{name}.npz is not in {REFERENCES}")
    return _module().analyse(name, REFERENCES)


# ----------------------------------------------------------------------------- geometry, contacts
@pytest.mark.parametrize("name", ALL)
def test_contact_gaps_closed_where_impulses_act(name):
    """Where γ > 1e-3 N·s the contact sphere touches the ground: |φ(q⁺)| ≤ 1 mm
    (measured ≤ 1.0e-4 m for the hopper's touchdown step, ~1e-8 m otherwise)."""
    a = _analysis(name)
    closed = a.gamma > 1e-3
    assert closed.any()
    assert np.abs(a.phi[closed]).max() <= 1e-3
    assert a.phi.min() >= -1e-6  # no penetration anywhere


@pytest.mark.parametrize("name", ALL)
def test_friction_convention_matches_reference(name):
    """Our P rows [t, −t] (t = +x) with the reference's ψ reproduce its friction slacks η on
    closed contacts, and complementarity holds there (measured ≤ 1.5e-5)."""
    a = _analysis(name)
    d = a.beta.shape[1] // a.gamma.shape[1]
    closed = np.repeat(a.gamma > 1e-3, d, axis=1)
    assert np.abs(a.eta - a.data["eta"])[closed].max() < 1e-4
    assert a.eta[closed].min() > -1e-4
    assert np.max(a.beta * np.maximum(a.eta, 0.0)) < 1e-4
    assert a.cone.min() > -1e-6  # μγ − Σβ ≥ 0 with the reference's μ


@pytest.mark.parametrize("name, expected", [
    (QUADRUPED, -np.eye(8)),
    # ours (hip_1, knee_1, ankle_1, hip_2, knee_2, ankle_2) from Julia (hip1, knee1, hip2, knee2, ankle1, ankle2)
    (BIPED, -np.eye(6)[[0, 1, 4, 2, 3, 5]]),
    (HOPPER, np.diag([-1.0, 1.0])),
])
def test_input_map(name, expected):
    """u_ours = U u_julia with U from B U = A⁻ᵀ B_jᵀ: a signed permutation (our angles are the
    negated Julia ones, relative joint torques stay joint torques)."""
    a = _analysis(name)
    np.testing.assert_allclose(a.input_map, expected, atol=1e-9)
    if name in MULTIBODY:
        assert a.input_unrepresented < 1e-8  # every Julia input force is one of ours
    else:
        # Julia's leg force also pushes the body (−sin θ, cos θ): not an input of a real leg.
        assert a.input_unrepresented == pytest.approx(1.0, abs=1e-3)


# ----------------------------------------------------------------------------- momentum residuals
@pytest.mark.parametrize("name", MULTIBODY)
def test_midpoint_residual_is_roundoff(name):
    """With Julia's discretisation on our plant the residual vanishes (measured 5.6e-6 and
    4.0e-7 of m g h): masses, inertias, kinematics and every conversion agree."""
    a = _analysis(name)
    assert a.rel(a.r_midpoint).max() < 1e-4


@pytest.mark.parametrize("name, measured", [(QUADRUPED, 0.0821), (BIPED, 0.0637)])
def test_implicit_residual_bounded(name, measured):
    """Our eq. 5' (terms at q⁺) differs from the midpoint rule by O(h)·Δv; bound 0.15 m g h,
    about twice the measured maximum, at liftoff/touchdown steps; rms stays below 0.05."""
    a = _analysis(name)
    rel = a.rel(a.r_implicit)
    assert rel.max() < 0.15
    assert rel.max() == pytest.approx(measured, abs=0.01)  # a regression marker, not a bound
    assert np.sqrt(np.mean(rel**2)) < 0.05
    # The gap to the midpoint rule is the mass-matrix + bias split (no input/damping part).
    k = a.terms["step"]
    split = a.terms["mass_matrix"] + a.terms["bias"] + a.terms["input_map"] + a.terms["julia_joint_damping"]
    np.testing.assert_allclose(split, (a.r_implicit[k] - a.r_midpoint[k]) / a.scale, atol=1e-9)


def test_hopper_reference_satisfies_julia_model():
    """The hopper data satisfy the Julia hopper_2D's own (non-multibody) equations (measured
    1.3 % of m g h, in the leg-length row at touchdown), and its ground impulses support only
    half the weight (Σγ ≈ 0.49 T m g h): its leg force also lifts the body directly."""
    a = _analysis(HOPPER)
    r = _module().julia_hopper_residual(a.data)
    assert np.abs(r).max() / a.scale < 0.02
    assert a.gamma.sum() / (len(a.gamma) * a.scale) == pytest.approx(0.5, abs=0.03)


def test_hopper_flight_residual():
    """In flight our residual is < 5 % of m g h except in the leg-extension row, which is
    exactly −(m_leg/m_total)·u_leg (Julia's leg force also accelerates the body)."""
    a = _analysis(HOPPER)
    fl = a.flight
    assert fl.sum() >= 40
    r = a.r_implicit[fl] / a.scale
    leg = a.position_names.index("leg_extension")
    others = [i for i in range(r.shape[1]) if i != leg]
    assert np.abs(r[:, others]).max() < 0.05  # measured 0.015
    predicted = -(0.3 / 3.3) * a.u[fl, 1] / a.scale
    assert np.abs(r[:, leg] - predicted).max() < 0.005  # measured 2.6e-4


def test_hopper_stance_residual_is_the_leg_force_reaction():
    """In stance our vertical residual equals γ cos²θ: the share of the ground force that the
    Julia model lets the leg force apply to the body a second time (measured within 0.0013)."""
    a = _analysis(HOPPER)
    st = ~a.flight
    z = a.position_names.index("base_z")
    theta = a.q[2:, 2][st]
    predicted = a.gamma[st, 0] * np.cos(theta) ** 2 / a.scale
    assert np.abs(a.r_implicit[st, z] / a.scale - predicted).max() < 0.01
    assert math.isclose(a.rel(a.r_implicit).max(), 4.86, abs_tol=0.05)  # regression marker


# ----------------------------------------------------------------------------- script
def test_benchmark_writes_json(tmp_path):
    out = tmp_path / "residuals.json"
    assert _module().main(["--json", str(out), "--references", str(REFERENCES)]) == 0
    import json

    data = json.loads(out.read_text())
    for name in ALL:
        if not (REFERENCES / f"{name}.npz").is_file():
            continue
        rec = data[name]
        for key in ("max_rel_residual", "rms_rel_residual", "flight_max_rel", "stance_max_rel",
                    "worst", "max_gap_in_contact_m"):
            assert key in rec
        assert set(rec["worst"]) >= {"step", "coordinate", "phase"}
        assert rec["worst"]["phase"] in ("flight", "stance")
    assert data[QUADRUPED]["flight_max_rel"] is None  # never all feet in the air
