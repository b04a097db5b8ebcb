"""Friction sweep (issue 15): every robot's time-varying LCPs (eqs. 19-21) and the
LcpSimulator's step (eq. 11) converge for μ from 0.1 to 2, sliding and sticking."""

import numpy as np
import pytest

from cimpc_drake.contact.dynamics import nonlinear_step
from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.contact.tvlcp import TimeVaryingLcp
from cimpc_drake.lcp import LcpSolverOptions, LcpStatus
from cimpc_drake.robots import get_robot, robot_names

FRICTIONS = (0.1, 0.3, 1.0, 2.0)
H = 0.01
G = 9.81


def _states(model, spec, rng, count):
    """(q_prev, q, u) around the nominal stance: the base sliding along x at up to 1 m/s
    (sticks or slips depending on μ), configurations perturbed, random inputs up to the
    weight, some states slightly sunk into the terrain."""
    nq, nu = model.nq, model.nu
    q_nom = np.array(spec.q_nominal)
    M = model.evaluate(q_nom).M
    weight = float(np.trace(M)) / nq * G
    qp, q, u = [], [], []
    for k in range(count):
        v = np.zeros(nq)
        v[0] = rng.uniform(-1.0, 1.0)
        qk = q_nom + 1e-2 * rng.standard_normal(nq)
        if k % 2:
            qk = qk - 2e-3 * np.abs(rng.standard_normal(nq))
        qp.append(qk - H * v)
        q.append(qk)
        u.append(weight * rng.uniform(-1.0, 1.0, nu))
    return np.array(qp), np.array(q), np.array(u)


# every planning model; "go1" is the full quaternion-base plant, which only Drake simulates
# (its planning model is go1_point_foot)
PLANNING_ROBOTS = tuple(n for n in robot_names() if n != "go1")


def _model(spec, mu):
    if hasattr(spec, "contact_model"):  # a planning model that is not a plant (go1_point_foot)
        return spec.contact_model(friction=mu)
    return PlantContactModel.from_spec(spec, friction=mu)


@pytest.fixture(scope="module", params=PLANNING_ROBOTS)
def robot(request):
    spec = get_robot(request.param)
    return spec, {mu: _model(spec, mu) for mu in FRICTIONS}


@pytest.mark.parametrize("mu", FRICTIONS)
def test_time_varying_lcps_converge(robot, mu):
    spec, models = robot
    model = models[mu]
    rng = np.random.default_rng(int(mu * 10))
    T = 6
    q_nom = np.array(spec.q_nominal)
    # a reference sliding along x at 0.3 m/s
    q_ref = q_nom + np.outer(np.arange(T + 2) * H * 0.3, np.eye(model.nq)[0])
    tv = TimeVaryingLcp(model, q_ref, H)
    qp, q, u = _states(model, spec, rng, 4 * T)
    knots = np.arange(4 * T) % T
    shift = q_ref[knots + 1] - q_nom
    for opts in (None, LcpSolverOptions.relaxed(1e-4), LcpSolverOptions(kappa_tol=1e-8)):
        out = tv.evaluate(knots, qp + shift, q + shift, u * H, options=opts, derivatives=opts is None)
        assert np.all(out.status == LcpStatus.CONVERGED), (spec.name, mu, out.status)
        assert np.isfinite(out.q_next).all()
        if opts is None:
            assert np.isfinite(out.dq).all() and np.isfinite(out.du).all()
        # Coulomb cone: |β| summed per contact <= μ γ (to the relaxation)
        beta = out.beta.reshape(len(knots), model.nc, -1)
        assert np.all(beta.sum(axis=2) <= mu * out.gamma + 1e-3 * max(1.0, out.gamma.max()))


@pytest.mark.parametrize("mu", FRICTIONS)
def test_simulator_step_converges(robot, mu):
    spec, models = robot
    model = models[mu]
    rng = np.random.default_rng(100 + int(mu * 10))
    qp, q, u = _states(model, spec, rng, 6)
    for k in range(len(q)):
        r = nonlinear_step(model, qp[k], q[k], u[k], H)
        assert r.converged and r.status == LcpStatus.CONVERGED, (spec.name, mu, k, r.status, r.fallback)
        assert np.isfinite(r.q_next).all()
