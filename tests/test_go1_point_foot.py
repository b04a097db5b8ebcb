"""The Go1 point-foot planning model: analytic terms, parameters derived from the full plant,
one-step dynamics, terrains, and the residuals of the published point-foot references."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from cimpc_drake.contact.dynamics import nonlinear_step
from cimpc_drake.contact.model import ContactModel, ContactTerms
from cimpc_drake.contact.point_foot import (FootContact, PointFootModel, PointFootParams, euler_rotation,
                                            reference_params)
from cimpc_drake.robots import get_robot, go1, go1_point_foot

REFERENCES = Path(__file__).resolve().parents[1].parent / "shared" / "references"
_SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "point_foot_residuals.py"


def _cd(f, x, eps=1e-6):
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = eps
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * eps))
    return np.stack(cols, axis=-1)


def _random_q(rng):
    q = go1_point_foot.stand_configuration()
    q[:3] += rng.normal(scale=0.03, size=3)
    q[3:6] = rng.normal(scale=0.2, size=3)
    q[6:] += rng.normal(scale=0.03, size=12)
    return q


# ----------------------------------------------------------------------------- parameters
def test_parameters_derived_from_the_full_plant():
    """Recompute the body's mass and composite inertia body by body from the full plant."""
    from pydrake.multibody.tree import BodyIndex

    plant, _ = go1.make_go1_plant()
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, go1.stand_configuration(0.0))  # trunk frame = world
    m_total = plant.CalcTotalMass(ctx)
    lower = [f"{leg}_{b}" for leg in go1.LEGS for b in ("calf", "foot")]
    m_leg = plant.GetBodyByName("FL_calf").default_mass() + plant.GetBodyByName("FL_foot").default_mass()
    m = 0.0
    first = np.zeros(3)
    second = np.zeros((3, 3))  # Σ (I_cm,W + m (|c|² I − c cᵀ)) about the trunk origin
    for i in range(1, plant.num_bodies()):
        body = plant.get_body(BodyIndex(i))
        if body.name() in lower:
            continue
        X = body.EvalPoseInWorld(ctx)
        M = body.default_spatial_inertia()
        mb, c_B = M.get_mass(), M.get_com()
        G_B = M.CalcRotationalInertia().CopyToFullMatrix3()  # about the body origin
        I_cm_B = G_B - mb * (c_B @ c_B * np.eye(3) - np.outer(c_B, c_B))
        R = X.rotation().matrix()
        c = X.translation() + R @ c_B
        m += mb
        first += mb * c
        second += R @ I_cm_B @ R.T + mb * (c @ c * np.eye(3) - np.outer(c, c))
    com = first / m
    I_cm = second - m * (com @ com * np.eye(3) - np.outer(com, com))
    d = go1_point_foot.derive_params(plant)
    assert m_leg == pytest.approx(0.195862)
    assert d.params.foot_mass == pytest.approx(m_leg, abs=1e-12)
    assert d.params.body_mass == pytest.approx(m_total - 4 * m_leg, abs=1e-9)
    assert d.params.body_mass == pytest.approx(m, abs=1e-9)
    assert d.params.body_mass == pytest.approx(12.317, abs=1e-3)
    np.testing.assert_allclose(d.com_offset, com, atol=1e-12)
    np.testing.assert_allclose(d.params.inertia, I_cm, atol=1e-10)
    assert d.params.total_mass == pytest.approx(m_total, abs=1e-9)
    assert d.params.damping == (0.0, 0.0, 0.0) and d.params.foot_radius == go1.FOOT_RADIUS


def test_reference_parameters():
    p = reference_params()
    assert (p.body_mass, p.foot_mass, p.friction, p.damping) == (13.5, 0.2, 0.3, (10.0, 30.0, 10.0))
    np.testing.assert_allclose(np.diag(p.inertia), [0.178533, 0.377999, 0.456542])


# ----------------------------------------------------------------------------- terms
@pytest.fixture(scope="module")
def model():
    return go1_point_foot.make_model("flat")


def test_protocol_sizes_and_stand(model):
    assert isinstance(model, ContactModel)
    assert (model.nq, model.nu, model.nc, model.friction_directions) == (18, 12, 4, 4)
    t = model.evaluate(go1_point_foot.stand_configuration())
    assert isinstance(t, ContactTerms)
    np.testing.assert_allclose(t.phi, 0.0, atol=1e-12)
    assert t.P.shape == (16, 18) and t.B.shape == (18, 12) and t.Jp.shape == (4, 3, 18)
    spec = get_robot("go1_point_foot")
    assert (spec.nq, spec.nu, spec.nc) == (18, 12, 4) and spec.model_path.name == "go1.urdf"


def test_analytic_terms(model):
    rng = np.random.default_rng(3)
    p = model.params
    for _ in range(5):
        q, v = _random_q(rng), rng.normal(size=18)
        t = model.evaluate(q, v)
        np.testing.assert_allclose(t.N, _cd(lambda x: model.evaluate(x).phi, q), atol=1e-8)
        np.testing.assert_allclose(t.Jp, _cd(model.contact_positions, q), atol=1e-8)
        M = np.diag(np.r_[[p.body_mass] * 3, [0] * 3, [p.foot_mass] * 12])
        M[3:6, 3:6] = p.inertia
        np.testing.assert_allclose(t.M, M)
        w = v[3:6]
        C = np.zeros(18)
        C[2], C[8::3] = p.body_mass * 9.81, p.foot_mass * 9.81
        C[3:6] = np.cross(w, p.inertia @ w)
        np.testing.assert_allclose(t.C, C, atol=1e-12)
        # B u: the forces on the body at the feet (net force, body-frame torque about the CoM), −f on the feet
        f = rng.normal(size=(4, 3))
        R = euler_rotation(q[3:6])
        g = t.B @ f.ravel()
        np.testing.assert_allclose(g[:3], f.sum(axis=0), atol=1e-12)
        torque = sum(np.cross(q[6 + 3 * k:9 + 3 * k] - q[:3], f[k]) for k in range(4))
        np.testing.assert_allclose(g[3:6], R.T @ torque, atol=1e-12)
        np.testing.assert_allclose(g[6:], -f.ravel(), atol=1e-12)
    # R = Rz(θ1) Ry(θ2) Rx(θ3)
    a, b, c = 0.3, -0.2, 0.1
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    Ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    Rx = np.array([[1, 0, 0], [0, np.cos(c), -np.sin(c)], [0, np.sin(c), np.cos(c)]])
    np.testing.assert_allclose(euler_rotation((a, b, c)), Rz @ Ry @ Rx, atol=1e-15)


def test_wall_and_step_terrains():
    wall = go1_point_foot.make_model("wall")
    assert wall.nc == 8 and wall.contact_names[4:] == ("FL_wall", "FR_wall", "RL_wall", "RR_wall")
    q = go1_point_foot.stand_configuration()
    q[6] = 0.45 - 0.02  # FL foot sphere touching the wall at x = 0.45
    t = wall.evaluate(q)
    assert t.phi[4] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(t.Jn[4, 6:9], [-1.0, 0.0, 0.0])
    step = go1_point_foot.make_model("step")
    q = go1_point_foot.stand_configuration()
    q[6], q[8] = 0.4, 0.1 + 0.02
    assert step.evaluate(q).phi[0] == pytest.approx(0.0, abs=1e-9)


def test_bad_input():
    with pytest.raises(ValueError, match="terrain"):
        go1_point_foot.make_model("lava")
    with pytest.raises(ValueError, match="wall_x"):
        go1_point_foot.make_terrain("wall", wall_x=3.0)
    with pytest.raises(ValueError, match="step_height"):
        go1_point_foot.make_terrain("step", step_height=0.5)
    m = go1_point_foot.make_model()
    q = go1_point_foot.stand_configuration()
    q[2] = np.nan
    with pytest.raises(ValueError, match="q"):
        m.evaluate(q)
    with pytest.raises(ValueError, match="body_mass"):
        PointFootParams(body_mass=-1, body_inertia=(1, 1, 1), foot_mass=0.2, friction=0.3)
    with pytest.raises(ValueError, match="foot"):
        FootContact(4)
    with pytest.raises(ValueError, match="surface"):
        PointFootModel(reference_params(), go1_point_foot.make_terrain("flat"), [FootContact(0, "wall")])


def test_static_stand_and_drop_in_the_nonlinear_step(model):
    """Holding forces keep the stand (γ = weight share); with none the body falls onto the feet."""
    p, h = model.params, 0.05
    q = go1_point_foot.stand_configuration()
    r = q[6:].reshape(4, 3) - q[:3]  # vertical forces with no net torque about the CoM
    A = np.vstack([np.ones(4), r[:, 1], r[:, 0]])
    fz = np.linalg.lstsq(A, [p.body_mass * 9.81, 0.0, 0.0], rcond=None)[0]
    u = np.zeros((4, 3))
    u[:, 2] = fz
    u = u.ravel()
    qp, qc = q.copy(), q.copy()
    for _ in range(10):
        r = nonlinear_step(model, qp, qc, u, h)
        assert r.converged
        qp, qc = qc, r.q_next
    np.testing.assert_allclose(qc, q, atol=1e-8)
    np.testing.assert_allclose(r.gamma, (fz + p.foot_mass * 9.81) * h, rtol=1e-6)
    qp, qc = q.copy(), q.copy()
    for _ in range(6):  # no leg forces: the body drops freely, the feet stay on the ground
        r = nonlinear_step(model, qp, qc, np.zeros(12), h)
        qp, qc = qc, r.q_next
    assert qc[2] < q[2] - 0.5 * 9.81 * (6 * h) ** 2 * 0.9
    np.testing.assert_allclose(qc[8::3], go1.FOOT_RADIUS, atol=1e-8)


# ----------------------------------------------------------------------------- published references
@pytest.mark.skipif(not REFERENCES.is_dir(), reason=f"{REFERENCES} is absent (validation data)")
def test_published_point_foot_references_residuals():
    spec = importlib.util.spec_from_file_location("_pf_residuals", _SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = {}
    for name in mod.NAMES:
        if (REFERENCES / f"{name}.npz").is_file():
            out[name] = mod.analyse(name, REFERENCES, with_fit=False)
    print({k: (f"{v['no_damping']['max']:.2e}", f"{v['no_damping']['median']:.2e}") for k, v in out.items()})
    if "centroidal_quadruped__inplace_trot_v7" in out:  # made with exactly these terms and parameters
        assert out["centroidal_quadruped__inplace_trot_v7"]["no_damping"]["max"] < 1e-5
    # the others were made with other parameters or not at a dynamic solution everywhere (see the
    # benchmark's fit); bounds on the median residual, measured 2.0e-4, 0.12 and 0.021
    bounds = {"point_foot_quadruped__inplace_trot_v1": 1e-3, "centroidal_quadruped__wall_stand_FL_4": 0.15,
              "centroidal_quadruped_box__step_over_box_v2": 0.03}
    for name, bound in bounds.items():
        if name in out:
            assert out[name]["no_damping"]["median"] < bound, name


def test_trajopt_step_jacobian_analytic_equals_finite_differences():
    """The optimiser's step-constraint Jacobian through the model's analytic derivatives equals
    the finite-difference path (the same model without ``step_jacobian``)."""
    from cimpc_drake.planning.trajopt import _StepConstraint

    rng = np.random.default_rng(5)
    base = go1_point_foot.make_model("step")
    p = go1_point_foot.go1_params().params
    from dataclasses import replace

    model = PointFootModel(replace(p, damping=(1.0, 2.0, 3.0)), base.terrain, base.contacts)

    class NoJacobian:  # the same terms, no analytic derivatives
        def __init__(self, m):
            self._m = m
            self.nq, self.nu, self.nc, self.friction_directions = m.nq, m.nu, m.nc, m.friction_directions
            self.evaluate = m.evaluate

    q = go1_point_foot.stand_configuration() + rng.normal(scale=0.03, size=18)
    q[6] = 0.31  # FL foot on the smoothed step edge (curved surface)
    x = np.concatenate([q - rng.normal(scale=0.01, size=18), q, q + rng.normal(scale=0.01, size=18),
                        rng.normal(size=12), rng.random(4), rng.random(16), rng.random(4), rng.random(4),
                        rng.random(16)])
    va, Ja = _StepConstraint(model, 0.05, 1e-6).value_and_jacobian(x)
    vf, Jf = _StepConstraint(NoJacobian(model), 0.05, 1e-6).value_and_jacobian(x)
    np.testing.assert_allclose(va, vf, atol=0)
    np.testing.assert_allclose(Ja, Jf, atol=1e-6)
