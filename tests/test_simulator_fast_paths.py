"""The LcpSimulator step's fast paths give the results of the plain ones: batched plant
evaluations, the reduced and least-squares active-set polish, and the active set carried
from step to step."""

from types import SimpleNamespace

import numpy as np
import pytest

from cimpc_drake.contact import terrain
from cimpc_drake.contact.dynamics import ContactLayout, linearize_step, nonlinear_step
from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.lcp import polish
from cimpc_drake.robots import get_robot


@pytest.fixture(scope="module")
def biped():
    spec = get_robot("biped")
    return spec, PlantContactModel.from_spec(spec, joint_limits=True)


def test_evaluate_many_and_bias_many_equal_evaluate_bitwise():
    spec = get_robot("hopper")
    stairs = terrain.stairs(0.1, 0.3, 3, 0.2)
    model = PlantContactModel(PlantContactModel.from_spec(spec).plant, spec.contacts, stairs, spec.friction,
                              spec.inputs, planar=True)
    rng = np.random.default_rng(3)
    qs = np.array(spec.q_nominal) + 0.2 * rng.standard_normal((6, model.nq))
    qs[:, 0] = rng.uniform(0.0, 1.4, 6)  # across the stair edges
    vs = rng.standard_normal((6, model.nq))
    many = model.evaluate_many(qs, vs)
    for q, v, t in zip(qs, vs, many):
        ref = model.evaluate(q, v)
        for name in ("M", "C", "B", "phi", "N", "Jn", "P", "Jp", "p", "limit_phi"):
            np.testing.assert_array_equal(getattr(t, name), getattr(ref, name), err_msg=name)
    C = model.bias_many(qs[0], vs)
    for v, c in zip(vs, C):
        np.testing.assert_array_equal(c, model.evaluate(qs[0], v).C)
    with pytest.raises(ValueError, match="qs and vs"):
        model.evaluate_many(qs, vs[:2])


def test_linearize_step_with_batched_evaluations_is_bitwise_the_loop(biped):
    spec, model = biped

    class Plain:  # the model without its batched evaluations: the per-column loop
        def __init__(self, m):
            self._m = m

        def __getattr__(self, name):
            if name in ("evaluate_many", "bias_many"):
                raise AttributeError(name)
            return getattr(self._m, name)

    q = np.array(spec.q_nominal)
    h = 0.0032
    qp, qn = q - h * 0.1, q + h * 0.2
    u = np.full(model.nu, 0.01)
    g, b = np.full(model.nc, 0.05), np.full(2 * model.nc, 0.01)
    a = linearize_step(model, qp, q, qn, u, g, b, h, limit_impulse=np.zeros(model.nl))
    c = linearize_step(Plain(model), qp, q, qn, u, g, b, h, limit_impulse=np.zeros(model.nl))
    for name in ("E", "F", "G", "H", "f0", "Df", "h0", "Dh"):
        np.testing.assert_array_equal(getattr(a, name), getattr(c, name), err_msg=name)


def test_reduced_polish_equals_the_full_system():
    rng = np.random.default_rng(0)
    n, m = 4, 6
    A = rng.standard_normal((n, n))
    E = A @ A.T + n * np.eye(n)
    F, G = rng.standard_normal((n, m)), rng.standard_normal((m, n))
    Hm = rng.standard_normal((m, m))
    H = Hm @ Hm.T + np.eye(m)
    f = rng.standard_normal(n)
    # a solution with pairs 0-2 basic (y > 0, z = 0) and 3-5 not (y = 0, z > 0)
    y = np.r_[rng.uniform(0.5, 1.0, 3), np.zeros(3)]
    z = np.r_[np.zeros(3), rng.uniform(0.5, 1.0, 3)]
    x = np.linalg.solve(E, -(F @ y + f))
    h = -(G @ x + H @ y + z)
    yi, zi = y + 1e-3, z + 1e-3  # an interior point near it
    full = polish(E, F, G, H, f, h, yi, zi)
    red = polish(E, F, G, H, f, h, yi, zi, reduced=True)
    assert full[3] and red[3]
    for a, b, ref in zip(full[:3], red[:3], (x, y, z)):
        np.testing.assert_allclose(a, ref, atol=1e-12)
        np.testing.assert_allclose(b, ref, atol=1e-12)


def test_least_squares_polish_solves_a_redundant_active_set():
    """Two identical constraints (a free split of their impulses): the LU system is singular,
    the least-squares path returns a non-negative solution with the given point's split."""
    E = np.eye(1)
    f = np.array([1.0])  # pushes x below 0: x + 1 = y1 + y2, z_i = x
    F = -np.ones((1, 2))
    G = np.ones((2, 1))
    H = np.zeros((2, 2))
    h = np.zeros(2)
    y0, z0 = np.array([0.3, 0.7]), np.array([1e-4, 1e-4])
    assert not polish(E, F, G, H, f, h, y0, z0, reduced=True)[3]
    x, y, z, ok = polish(E, F, G, H, f, h, y0, z0, reduced=True, least_squares=True)
    assert ok
    assert x == pytest.approx([0.0], abs=1e-12)
    np.testing.assert_allclose(y, [0.3, 0.7], atol=1e-12)  # the split of (y0) kept, sum 1
    np.testing.assert_allclose(z, 0.0, atol=1e-12)


def test_the_last_steps_active_set_gives_the_same_steps(biped):
    """Carrying (y, z) from step to step (the LcpSimulator's warm start) gives the steps of
    the plain warm start to 1e-9 over a short standing-and-pushed sequence."""
    spec, model = biped
    h = 0.0032
    q = np.array(spec.q_nominal)
    lay = ContactLayout(model.nc, model.friction_directions, model.nl)
    states = {}
    for carry in (False, True):
        qp, qc, warm = q.copy(), q.copy(), None
        out = []
        for k in range(40):
            j = np.zeros(model.nq)
            if k == 10:
                j[0] = 0.5  # a push on the base
            r = nonlinear_step(model, qp, qc, np.zeros(model.nu), h, impulse=j, warm=warm,
                               energy_guard="always", picard_iterations=6)
            assert r.converged
            assert r.y.shape == (lay.m,) and r.z.shape == (lay.m,)
            warm = SimpleNamespace(q_next=r.q_next, y=r.y, z=r.z) if carry else SimpleNamespace(q_next=r.q_next)
            qp, qc = qc, r.q_next
            out.append(np.concatenate([r.q_next, r.gamma]))
        states[carry] = np.array(out)
    np.testing.assert_allclose(states[True], states[False], rtol=0, atol=1e-9)


def test_gaps_equal_the_evaluated_phi():
    spec = get_robot("hopper")
    model = PlantContactModel(PlantContactModel.from_spec(spec).plant, spec.contacts, terrain.stairs(0.1, 0.3, 3, 0.2),
                              spec.friction, spec.inputs, planar=True)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = np.array(spec.q_nominal) + 0.2 * rng.standard_normal(model.nq)
        np.testing.assert_array_equal(model.gaps(q), model.evaluate(q).phi)
