"""The biped walk: the leg-swap half-cycle formulation (trajopt.Mirror) and its guess."""

from dataclasses import replace

import numpy as np
import pytest

from cimpc_drake.contact.dynamics import _momentum_residual
from cimpc_drake.tasks import registry as motions
from cimpc_drake.tasks.biped import LEG_SWAP, SWING, biped_walk
from cimpc_drake.planning.trajopt import Mirror, Stage, TrajectoryOptimizer, Waypoint, make_model


@pytest.fixture(scope="module")
def biped_model():
    return make_model(biped_walk())[1]


def test_mirror_rejects_bad_permutations():
    with pytest.raises(ValueError, match="mirror q must be a permutation"):
        Mirror(q=(0, 0, 1), u=(0,), contacts=(0,))
    with pytest.raises(ValueError, match="mirror u must be a permutation that is its own inverse"):
        Mirror(q=(0,), u=(1, 2, 0), contacts=(0,))
    with pytest.raises(ValueError, match="mirror contacts must have 4 entries"):
        Mirror(q=tuple(range(9)), u=tuple(range(6)), contacts=(1, 0)).check(9, 6, 4)


def test_mirrored_motion_needs_an_even_horizon_and_a_symmetric_stride(biped_model):
    m = biped_walk()
    with pytest.raises(ValueError, match="T must be even"):
        TrajectoryOptimizer(replace(m, T=71), model=biped_model)
    s = np.zeros(9)
    s[3] = 0.1  # hip_1 only: not invariant under the leg swap
    with pytest.raises(ValueError, match="stride must be invariant"):
        TrajectoryOptimizer(replace(m, stride=s), model=biped_model)


def test_leg_swap_is_a_symmetry_of_the_biped_dynamics(biped_model):
    """The mirrored step (legs, inputs and contacts swapped, shifted forward) has the swapped
    residual: a half cycle and its mirror image form a full-cycle trajectory."""
    rng = np.random.default_rng(1)
    p, pu, pc = list(LEG_SWAP.q), list(LEG_SWAP.u), list(LEG_SWAP.contacts)
    q0 = np.array(biped_model_nominal())
    shift = np.zeros(9)
    shift[0] = 0.3
    h, d = 0.016, biped_model.friction_directions
    for _ in range(3):
        qs = [q0 + 0.05 * rng.standard_normal(9) for _ in range(3)]
        u = rng.standard_normal(6)
        gam, beta = rng.random(4), rng.random(4 * d)
        r = _momentum_residual(biped_model, *qs, u, np.concatenate([gam, beta]), h, d)
        qm = [q[p] + shift for q in qs]
        beta_m = beta.reshape(4, d)[pc].reshape(-1)
        rm = _momentum_residual(biped_model, *qm, u[pu], np.concatenate([gam[pc], beta_m]), h, d)
        np.testing.assert_allclose(rm, r[p], atol=1e-10)


def test_full_cycle_of_a_half_solution():
    """Mirror.full_cycle: the second half is the first, permuted and shifted by the half stride."""
    T, nq = 4, 9
    rng = np.random.default_rng(2)
    x = {"q": rng.random((T + 2, nq)), "u": rng.random((T, 6)), "gamma": rng.random((T, 4)),
         "beta": rng.random((T, 8)), "psi": rng.random((T, 4))}
    s = np.zeros(nq)
    s[0] = 0.1
    x["q"][T:] = x["q"][:2][:, list(LEG_SWAP.q)] + s  # the half cycle's periodicity
    full = LEG_SWAP.full_cycle(x, s, 2)
    assert full["q"].shape == (2 * T + 2, nq) and full["u"].shape == (2 * T, 6)
    np.testing.assert_allclose(full["q"][:T + 2], x["q"])
    np.testing.assert_allclose(full["q"][2 * T:], x["q"][:2] + 2 * s)  # full-cycle periodicity
    np.testing.assert_allclose(full["gamma"][T:], x["gamma"][:, [2, 3, 0, 1]])
    np.testing.assert_allclose(full["beta"][T:], x["beta"][:, [4, 5, 6, 7, 0, 1, 2, 3]])
    np.testing.assert_allclose(full["u"][T:], x["u"][:, [3, 4, 5, 0, 1, 2]])


def test_guess_walks_with_flat_feet_on_the_ground_in_stance(biped_model):
    m = motions.get_motion("biped_walk")
    from cimpc_drake.robots import get_robot

    q = np.asarray(m.guess(get_robot("biped"), biped_model, m))
    assert q.shape == (m.T + 2, 9)
    phi = np.array([biped_model.evaluate(x).phi for x in q])
    (a1, b1), (a2, _b2) = SWING
    for k in (0, a1, b1, m.T + 1):
        np.testing.assert_allclose(phi[k, :2], 0.0, atol=1e-9)  # leg 1 flat on the ground
    assert phi[(a1 + b1) // 2, :2].min() > 0.03  # mid-swing clearance
    np.testing.assert_allclose(phi[: a2 + 1, 2:], 0.0, atol=1e-9)  # leg 2 in stance
    # the guess is (nearly) its own mirror image half a cycle later
    s = np.zeros(9)
    s[0] = 0.5 * m.stride[0]
    np.testing.assert_allclose(q[m.T // 2:m.T // 2 + 2], q[:2][:, list(LEG_SWAP.q)] + s, atol=1e-9)


def test_normal_impulse_waypoint_needs_knots_from_2(biped_model):
    m = replace(biped_walk(), waypoints=(Waypoint((1, 3), "normal", 0, lower=0.1),))
    with pytest.raises(ValueError, match="normal-impulse waypoint knots must be >= 2"):
        TrajectoryOptimizer(m, model=biped_model)._build(Stage(10.0))
    with pytest.raises(ValueError, match="waypoint kind must be 'q', 'gap' or 'normal'"):
        Waypoint((2, 3), "force", 0)


def test_shipped_walk_is_a_mirrored_cycle_with_loaded_stance_contacts():
    """Second half = first half with the legs swapped; every toe and heel carries at least
    the stance impulse where the schedule puts it on the ground."""
    from cimpc_drake.tasks.biped import STANCE_IMPULSE

    m = motions.get_motion("biped_walk")
    ref = motions.load_reference("biped_walk")
    half = m.T // 2
    s = np.zeros(9)
    s[0] = 0.5 * m.stride[0]
    np.testing.assert_allclose(ref.q[half:], ref.q[:half + 2][:, list(LEG_SWAP.q)] + s, atol=1e-12)
    np.testing.assert_allclose(ref.gamma[half:], ref.gamma[:half][:, list(LEG_SWAP.contacts)], atol=1e-12)
    for w in m.waypoints:
        if w.kind == "normal":
            a, b = w.knots
            assert ref.gamma[a - 2:b - 1, w.index].min() >= STANCE_IMPULSE - 1e-6, w
    (a1, b1), _ = SWING
    assert ref.gamma[a1 + 1:b1 - 4, :2].max() <= 1e-6  # leg 1 clear of the ground (knots a + 3 .. b - 3) carries nothing


def biped_model_nominal():
    from cimpc_drake.robots import get_robot

    return get_robot("biped").q_nominal


def test_shipped_walk_is_a_simulator_trajectory_step_by_step(biped_model):
    """Every step of the full cycle, from the reference's own two configurations, lands on the
    next one in the simulator's nonlinear step."""
    from cimpc_drake.contact.dynamics import nonlinear_step

    ref = motions.load_reference("biped_walk")
    err = 0.0
    for k in range(ref.T):
        r = nonlinear_step(biped_model, ref.q[k], ref.q[k + 1], ref.u[k] / ref.h, ref.h)
        assert r.converged, k
        err = max(err, float(np.abs(r.q_next - ref.q[k + 2]).max()))
    assert err <= 2e-9  # measured 2.8e-10: steps solved to complementarity 1e-11
