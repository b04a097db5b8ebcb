"""One-step contact dynamics, the time-varying LCP (eqs. 19-21) and the LcpSimulator physics."""

import numpy as np
import pytest

from cimpc_drake.constants import GRAVITY
from cimpc_drake.contact import terrain
from cimpc_drake.contact.dynamics import nonlinear_step, step_lcp
from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.contact.tvlcp import TimeVaryingLcp
from cimpc_drake.lcp import LcpSolverOptions, LcpStatus, solve
from cimpc_drake.robots import get_robot
from cimpc_drake.robots import point_mass

G = GRAVITY


@pytest.fixture(scope="module")
def hopper():
    spec = get_robot("hopper")
    return spec, PlantContactModel.from_spec(spec)


def _leg_pd(q, v, r0=0.5, mass_body=3.0):
    return np.array([0.0, mass_body * G + 300.0 * (r0 - q[3]) - 30.0 * v[3]])


def _simulate(model, q0, steps, h, control=None, v0=None):
    nq = model.nq
    v0 = np.zeros(nq) if v0 is None else v0
    qs = [q0 - h * v0, q0.copy()]
    us, results = [], []
    warm = None
    for _ in range(steps):
        qp, q = qs[-2], qs[-1]
        u = np.zeros(model.nu) if control is None else control(q, (q - qp) / h)
        r = nonlinear_step(model, qp, q, u, h, warm=warm)
        assert r.converged, r.status
        warm = r
        qs.append(r.q_next)
        us.append(u)
        results.append(r)
    return np.array(qs), np.array(us), results


def test_point_mass_drop_rests_without_energy_gain():
    model = PlantContactModel.from_spec(point_mass.SPEC)
    h = 0.01
    q0 = np.array([0.0, 0.5])
    qs, _, res = _simulate(model, q0, 150, h)
    z, v = qs[1:, 1], np.diff(qs[:, 1]) / h
    energy = 0.5 * v**2 + G * z
    assert np.all(np.diff(energy) <= 1e-12), "energy never increases"
    phi = np.array([model.evaluate(q).phi[0] for q in qs])
    assert phi.min() >= -1e-3
    assert abs(qs[-1, 1] - point_mass.CONTACT_RADIUS) < 1e-6 and abs(v[-1]) < 1e-8
    assert res[-1].gamma[0] / h == pytest.approx(G, rel=1e-6)


def test_hopper_drop_rests(hopper):
    spec, model = hopper
    h = 0.01
    q0 = np.array(spec.q_nominal)
    q0[1] += 0.5
    qs, us, res = _simulate(model, q0, 300, h, control=_leg_pd)
    phi = np.array([model.evaluate(q).phi[0] for q in qs])
    assert phi.min() >= -1e-3
    np.testing.assert_allclose(qs[-1], spec.q_nominal, atol=1e-5)
    assert res[-1].gamma[0] / h == pytest.approx(3.3 * G, rel=1e-4)
    # mechanical energy plus the PD potential never increases
    v = np.diff(qs, axis=0)[1:] / h
    q = qs[2:]
    M = [model.evaluate(qq).M for qq in q]
    kin = np.array([0.5 * vv @ MM @ vv for vv, MM in zip(v, M)])
    body_z, foot_z = q[:, 1], q[:, 1] - q[:, 3] * np.cos(q[:, 2])
    pot = G * (3.0 * body_z + 0.3 * foot_z) - 3.0 * G * q[:, 3] + 150.0 * (0.5 - q[:, 3]) ** 2
    e = kin + pot
    assert np.max(np.diff(e)) <= 1e-9  # no energy gain at any step (measured max: -7.5e-14 J)
    assert e[-1] < e[0]


@pytest.mark.parametrize("angle_deg,slides", [(35.0, True), (20.0, False)])
def test_block_on_incline(angle_deg, slides):
    alpha = np.deg2rad(angle_deg)
    mu = 0.5
    ramp = terrain.piecewise_linear([50.0], [np.tan(alpha), np.tan(alpha)], z0=50.0 * np.tan(alpha))
    model = PlantContactModel(*_point_mass_plant(), ramp, mu, (), planar=True)
    h = 0.01
    r = point_mass.CONTACT_RADIUS
    q0 = np.array([0.0, r])
    qs, _, _ = _simulate(model, q0, 100, h)
    s = -qs[:, 0] / np.cos(alpha)  # distance travelled down the slope (towards -x)
    if slides:
        acc = np.diff(s, 2) / h**2
        expected = G * (np.sin(alpha) - mu * np.cos(alpha))
        np.testing.assert_allclose(acc[5:], expected, rtol=0.02)
    else:
        assert np.abs(s - s[0]).max() < 1e-4
    phi = np.array([model.evaluate(q).phi[0] for q in qs])
    assert np.abs(phi).max() < 1e-6


def _point_mass_plant():
    from cimpc_drake.contact.plant import make_plant

    plant = make_plant(point_mass.SPEC)
    return plant, point_mass.SPEC.contacts


def test_pushbot_against_wall_forces_in_cone():
    spec = get_robot("pushbot")
    model = PlantContactModel.from_spec(spec)
    h = 0.04
    mu = model.friction

    def push(q, v):  # lean right and extend the arm into the right wall
        return np.array([2.0 * (0.15 - q[0]) - 1.0 * v[0], 3.0])

    qs, _, res = _simulate(model, np.array(spec.q_nominal), 50, h, control=push)
    touched = False
    for r in res:
        gam, beta = r.gamma, r.beta.reshape(2, -1)
        assert np.all(gam >= -1e-9)
        assert np.all(beta >= -1e-9)
        assert np.all(beta.sum(axis=1) <= mu * gam + 1e-7)
        touched |= gam[1] > 1e-3
    assert touched, "the arm reached the right wall"


def test_step_lcp_matches_nonlinear_step_on_flat_ground(hopper):
    """On flat ground with the leg vertical, eq. 12 and eq. 11 differ only by M(q) vs M(q⁺)."""
    spec, model = hopper
    q = np.array(spec.q_nominal)
    lcp = step_lcp(model, q, q, np.array([0.0, 3.3 * G * 0.01]), 0.01)
    f, hv = lcp.vectors(q, q, np.array([0.0, 3.3 * G * 0.01]))
    r = solve(lcp.E, lcp.F, lcp.G, lcp.H, f, hv, options=LcpSolverOptions(kappa_tol=1e-12))
    assert r.status == LcpStatus.CONVERGED
    assert np.abs(r.x - q).max() < 1e-4


def _reference(model, spec, steps=40, h=0.01):
    q0 = np.array(spec.q_nominal)
    q0[1] += 0.15
    qs, us, _ = _simulate(model, q0, steps, h, control=_leg_pd)
    return qs, us * h  # inputs as impulses


def test_tvlcp_reproduces_reference_and_jacobians_match_fd(hopper):
    spec, model = hopper
    h = 0.01
    qs, us = _reference(model, spec, steps=40, h=h)
    tv = TimeVaryingLcp(model, qs, h)
    T = tv.T
    knots = np.arange(T)
    exact = LcpSolverOptions(kappa_tol=1e-10, residual_tol=1e-11)
    out = tv.evaluate(knots, qs[:-2], qs[1:-1], us, options=exact)
    assert np.all(out.status == LcpStatus.CONVERGED)
    np.testing.assert_allclose(out.q_next, qs[2:], atol=1e-6)
    assert out.gamma.max() > 0.01  # the reference does touch down
    # Jacobians vs central finite differences of the batched relaxed solve
    rel = LcpSolverOptions.relaxed(1e-4, centrality_tol=1e-12, residual_tol=1e-13)
    base = tv.evaluate(knots, qs[:-2], qs[1:-1], us, options=rel)
    eps = 1e-6
    theta = np.concatenate([qs[:-2], qs[1:-1], us], axis=1)
    J = np.concatenate([base.dq_prev, base.dq, base.du], axis=2)
    fd = np.empty_like(J)
    nq = model.nq
    for j in range(theta.shape[1]):
        tp, tm = theta.copy(), theta.copy()
        tp[:, j] += eps
        tm[:, j] -= eps
        ep = tv.evaluate(knots, tp[:, :nq], tp[:, nq:2 * nq], tp[:, 2 * nq:], options=rel, derivatives=False)
        em = tv.evaluate(knots, tm[:, :nq], tm[:, nq:2 * nq], tm[:, 2 * nq:], options=rel, derivatives=False)
        fd[:, :, j] = (ep.q_next - em.q_next) / (2 * eps)
    err = np.linalg.norm(J - fd, axis=(1, 2)) / np.linalg.norm(fd, axis=(1, 2))
    assert err.max() <= 1e-5, err.max()


def test_tvlcp_offsets_raise_the_contact(hopper):
    spec, model = hopper
    qs, us = _reference(model, spec, steps=30)
    tv = TimeVaryingLcp(model, qs, 0.01)
    knots = np.arange(tv.T)
    opts = LcpSolverOptions(kappa_tol=1e-10)
    a = np.full((tv.T, 1), 0.05)
    hi = tv.evaluate(knots, qs[:-2], qs[1:-1], us, offsets=-a, options=opts, derivatives=False)
    lo = tv.evaluate(knots, qs[:-2], qs[1:-1], us, options=opts, derivatives=False)
    # a negative offset (ground 5 cm higher): contact on more knots, the foot stays above it
    assert (hi.gamma > 1e-4).sum() > (lo.gamma > 1e-4).sum()
    gaps = np.array([model.evaluate(q).phi[0] for q in hi.q_next])
    assert gaps.min() >= 0.05 - 1e-6


def test_periodic_wrap_shifts_by_stride(hopper):
    spec, model = hopper
    qs, us = _reference(model, spec, steps=20)
    stride = np.array([0.3, 0, 0, 0])
    tv = TimeVaryingLcp(model, qs, 0.01, stride=stride)
    opts = LcpSolverOptions(kappa_tol=1e-10)
    k = np.array([3, 3 + tv.T])
    qp = np.stack([qs[3], qs[3] + stride])
    q = np.stack([qs[4], qs[4] + stride])
    out = tv.evaluate(k, qp, q, np.stack([us[3], us[3]]), options=opts, derivatives=False)
    np.testing.assert_allclose(out.q_next[1] - out.q_next[0], stride, atol=1e-9)


def test_bad_inputs(hopper):
    spec, model = hopper
    q = np.array(spec.q_nominal)
    with pytest.raises(ValueError, match="q_prev"):
        nonlinear_step(model, q[:3], q, np.zeros(2), 0.01)
    with pytest.raises(ValueError, match="^u "):
        nonlinear_step(model, q, q, np.array([np.nan, 0.0]), 0.01)
    with pytest.raises(ValueError, match="^h "):
        nonlinear_step(model, q, q, np.zeros(2), -0.01)
    with pytest.raises(ValueError, match="q_ref"):
        TimeVaryingLcp(model, np.zeros((2, 4)), 0.01)
    qs = np.tile(q, (5, 1))
    tv = TimeVaryingLcp(model, qs, 0.01)
    with pytest.raises(ValueError, match="^u "):
        tv.evaluate(np.arange(3), qs[:3], qs[:3], np.zeros((3, 3)))


def test_joint_limits_hold_the_collapsing_hopper_leg():
    """With joint_limits=True the SDF's leg range (0.1 .. 1.0 m) is a unilateral constraint:
    with no leg force the leg collapses onto its lower limit and the body rests on it."""
    spec = get_robot("hopper")
    model = PlantContactModel.from_spec(spec, joint_limits=True)
    assert model.nl == 2
    q0 = np.array(spec.q_nominal)
    qs, _, res = _simulate(model, q0, 150, 0.01, control=lambda q, v: np.zeros(2))
    r_final, z_final = qs[-1, 3], qs[-1, 1]
    assert r_final == pytest.approx(0.1, abs=1e-6)
    assert z_final == pytest.approx(0.1 + 0.001, abs=1e-5)
    lim = res[-1].y[res[-1].y.shape[0] - 2]  # lower-limit impulse carries the body (the exact LCP solution)
    assert lim / 0.01 == pytest.approx(3.0 * G, rel=1e-3)
    free = PlantContactModel.from_spec(spec)
    assert free.nl == 0 and free.evaluate(q0).limit_phi.shape == (0,)
