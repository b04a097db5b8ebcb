"""Reference motions from contact-implicit trajectory optimisation (issue 4)."""

import json
from dataclasses import replace

import numpy as np
import pytest

from cimpc_drake.planning import Reference
from cimpc_drake.tasks import registry as motions
from cimpc_drake.contact.dynamics import _momentum_residual
from cimpc_drake.planning.trajopt import (Stage, TrajectoryOptimizer, _StepConstraint, check_reference,
                                          make_model, replay)

SHIPPED = [n for n in motions.motion_names() if motions.reference_path(n).is_file()]


@pytest.fixture(scope="module")
def hopper_model():
    return make_model(motions.get_motion("hopper_in_place"))[1]


def test_something_is_shipped():
    assert "hopper_in_place" in SHIPPED
    assert "hopper_forward" in SHIPPED


def test_step_rows_are_the_simulator_residual(hopper_model):
    """The optimiser's dynamics rows are eq. 11 exactly as the simulator and the checker
    evaluate it (both momenta with M(q⁺)); the M⁺v⁺ − M v form leaves a defect of
    (M(q⁺) − M(q)) v in the x and pitch rows of a moving, tilting hopper."""
    m = motions.get_motion("hopper_forward")
    st = _StepConstraint(hopper_model, m.h, 1e-6)
    rng = np.random.default_rng(0)
    nq, nu, nc, nd = 4, 2, 1, 2
    q0 = np.array([0.0, 0.5, 0.0, 0.5])
    for _ in range(5):
        qm = q0 + 0.05 * rng.standard_normal(nq)
        q = qm + np.array([0.01, 0.02, 0.02, 0.03]) * rng.standard_normal(nq)
        qp = q + np.array([0.01, 0.02, 0.02, 0.03]) * rng.standard_normal(nq)
        u, gam, beta = rng.standard_normal(nu), rng.random(nc), rng.random(nd)
        x = np.concatenate([qm, q, qp, u, gam, beta, np.zeros(nc), np.zeros(nc), np.zeros(nd)])
        want = _momentum_residual(hopper_model, qm, q, qp, u, np.concatenate([gam, beta]), m.h, nd // nc)
        np.testing.assert_allclose(st.value(x)[:nq], want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_reference_satisfies_the_dynamics(name):
    m = motions.get_motion(name)
    ref = motions.load_reference(name)
    _, model = make_model(m)
    r = check_reference(ref, model, name=name)
    assert r["dynamics_defect"] <= 1e-6
    assert r["complementarity"] <= 1e-4
    assert r["friction_cone"] <= 1e-6
    if m.stride is not None:
        assert r["periodicity"] <= 1e-4
        assert r["stride_m"] == pytest.approx(float(np.asarray(m.stride)[m.forward_index]), abs=1e-6)
    assert r["period_s"] == pytest.approx(m.T * m.h)
    assert ref.metadata["model_hash"] and ref.metadata["robot"] == m.robot
    # the planner's dynamics are the simulator's: open-loop replay follows the reference for a cycle
    rep = replay(ref, model)
    assert rep["position_error_m"] <= 0.01, rep


def test_step_jacobian_matches_finite_differences(hopper_model):
    m = motions.get_motion("hopper_in_place")
    opt = TrajectoryOptimizer(m, model=hopper_model)
    g = opt.initial_guess()
    st = _StepConstraint(hopper_model, m.h, 1e-6)
    t = 14
    x = np.concatenate([g["q"][t], g["q"][t + 1], g["q"][t + 2], g["u"][t], g["gamma"][t], g["beta"][t],
                        g["psi"][t], g["sphi"][t], g["eta"][t]])
    x[2 * 4:3 * 4] += 0.01 * np.sin(np.arange(4))  # off the guess
    _, J = st.value_and_jacobian(x)
    fd = np.empty_like(J)
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = 1e-6
        fd[:, i] = (st.value(x + e) - st.value(x - e)) / 2e-6
    np.testing.assert_allclose(J, fd, atol=1e-6)


def test_short_regeneration_of_hopper_in_place(hopper_model):
    """The polishing stage (contact mode fixed, SNOPT) with a short budget from the shipped
    solution returns it (feasible, complementary, same q)."""
    m = motions.get_motion("hopper_in_place")
    m = replace(m, options=replace(m.options, progress=False))
    ref = motions.load_reference("hopper_in_place")
    opt = TrajectoryOptimizer(m, model=hopper_model)
    guess = opt._complete(ref.q, ref.u, ref.gamma, ref.beta)
    res = opt.solve(guess, stages=(Stage(1e3, None, 20, fix_mode=True, solver="snopt"),))
    assert res.residuals["dynamics_defect"] <= 1e-6
    assert res.residuals["complementarity"] <= 1e-4
    assert np.abs(res.reference.q - ref.q).max() <= 1e-4


def test_bad_input(tmp_path):
    with pytest.raises(ValueError, match="unknown reference 'nope'"):
        motions.get_motion("nope")
    with pytest.raises(ValueError, match="unknown reference"):
        motions.load_reference("nope")
    # a file made for another robot
    other = Reference.constant("pushbot", [0.0, 0.0], 5, 0.04, 2, 2, 2)
    p = other.save(tmp_path / "pushbot.npz")
    with pytest.raises(ValueError, match="made for robot 'pushbot', not 'hopper'"):
        Reference.load(p, robot="hopper")
    # truncated file
    src = motions.reference_path("hopper_in_place").read_bytes()
    bad = tmp_path / "truncated.npz"
    bad.write_bytes(src[: len(src) // 2])
    with pytest.raises(ValueError, match="truncated.npz: not a readable reference file"):
        Reference.load(bad, robot="hopper")
    # non-finite data
    d = dict(np.load(motions.reference_path("hopper_in_place")))
    d["q"] = d["q"].copy()
    d["q"][5, 1] = np.nan
    nan = tmp_path / "nan.npz"
    np.savez(nan, **d)
    with pytest.raises(ValueError, match="nan.npz: invalid reference data: q contains NaN"):
        Reference.load(nan, robot="hopper")


def test_cli_reference_check(tmp_path, capsys):
    from cimpc_drake.cli import main

    out = tmp_path / "r.json"
    assert main(["reference", "check", "hopper_in_place", "--json", str(out), "--no-replay"]) == 0
    r = json.loads(out.read_text())
    assert set(r) >= {"name", "dynamics_defect", "complementarity", "friction_cone", "periodicity",
                      "stride_m", "period_s"}
    assert main(["reference", "check", "nope"]) == 2
    assert "unknown reference" in capsys.readouterr().err
    assert main(["reference", "list"]) == 0


def test_pushbot_upright_regenerates_exactly():
    """The constant motion needs no solve (empty stage schedule) and reproduces the shipped file."""
    from cimpc_drake.planning.trajopt import optimize

    m = motions.get_motion("pushbot_upright")
    res = optimize(m, progress=False)
    assert res.success and res.reference.metadata["kind"] == "constant"
    assert res.residuals["dynamics_defect"] == 0.0 and res.residuals["periodicity"] == 0.0
    if motions.reference_path("pushbot_upright").is_file():
        np.testing.assert_array_equal(res.reference.q, motions.load_reference("pushbot_upright").q)


def test_quadruped_gait_guess_is_periodic_and_follows_the_schedule():
    """The hand-written trot: periodic with the stride, feet on the ground in stance and
    lifted mid-swing, and the least-squares impulses explain it (the only violated
    conditions before the solve are the complementarity ones)."""
    m = motions.get_motion("quadruped_gait")
    opt = TrajectoryOptimizer(m)
    g = opt.initial_guess()
    q = g["q"]
    s = np.asarray(m.stride, float)
    assert np.abs(q[m.T] - q[0] - s).max() < 1e-12 and np.abs(q[m.T + 1] - q[1] - s).max() < 1e-12
    for w in m.waypoints:
        phis = [opt.model.evaluate(q[k]).phi[w.index] for k in range(w.knots[0], w.knots[1] + 1)]
        if w.upper == 0.0:  # stance: the foot stands on the ground
            assert max(abs(p) for p in phis) <= 1e-9
        else:  # swing: the guess's arc clears the bound mid-swing (the solve enforces it throughout)
            assert max(phis) >= w.lower
    ref = opt.to_reference(g, success=False, status=[], iterations=[], wall_time=0.0)
    r = check_reference(ref, opt.model)
    assert r["dynamics_defect"] <= 1e-6 and r["periodicity"] <= 1e-12
