"""Baselines (issue 17): the MIQP hybrid MPC of the pendulum between walls, Raibert hopping."""

import json

import numpy as np
import pytest

from cimpc_drake.baselines.miqp import (HybridMpcProblem, ScipMiqpSolver, gurobi_available, scip_available,
                                        solve_by_enumeration)
from cimpc_drake.baselines.miqp_controller import MiqpConfig
from cimpc_drake.baselines.pwa_pendulum import PendulumWallsParams, PwaPendulum

needs_scip = pytest.mark.skipif(not scip_available(), reason="PySCIPOpt not installed (pip install '.[baselines]')")

# post-push states: the first two reach a wall within the short horizon
STATES = ([0.05, 1.0], [0.09, 0.6], [-0.02, -1.2], [0.0, -0.62])


def test_problem_size_is_the_papers():
    p = HybridMpcProblem(PwaPendulum(), 40)
    assert (p.n_vars, p.n_binary, p.n_constraints) == (482, 120, 1802)


def test_pwa_modes_and_wall_force():
    pwa = PwaPendulum()
    assert [pwa.mode([th, 0.0]) for th in (0.0, 0.1, 0.11, -0.11)] == [0, 0, 2, 1]
    # the free mode is the unstable linearised pendulum: an eigenvalue above 1
    assert np.max(np.abs(np.linalg.eigvals(pwa.A[0]))) > 1.0
    # in contact the wall dominates: |eigenvalues| = 1 (undamped spring, exact discretisation)
    assert np.allclose(np.abs(np.linalg.eigvals(pwa.A[2])), 1.0, atol=1e-9)
    # the wall pushes back: from the tip beyond a wall at rest, theta_dot turns towards upright
    # (a short step: at dt = 0.04 s the 100 rad/s wall oscillation turns through 4 rad per step)
    fine = PwaPendulum(PendulumWallsParams(dt=1e-3))
    assert fine.step([0.12, 0.0], 0.0)[1] < 0 and fine.step([-0.12, 0.0], 0.0)[1] > 0
    with pytest.raises(ValueError, match="stiffness"):
        PendulumWallsParams(stiffness=-1.0)


@needs_scip
@pytest.mark.parametrize("x0", STATES)
def test_scip_plan_is_optimal_and_matches_the_pwa_simulation(x0):
    p = HybridMpcProblem(PwaPendulum(), 4)
    sol = ScipMiqpSolver(p).solve(x0)
    brute = solve_by_enumeration(p, x0)
    assert sol.status == "optimal" and brute.has_plan
    assert sol.cost == pytest.approx(brute.cost, rel=1e-5, abs=1e-8)
    # the plan's states are the PWA map of its inputs, each step in its mode's domain
    x = np.asarray(x0, float)
    for t in range(p.T):
        assert p.pwa.in_domain(sol.x[t], sol.u[t, 0], sol.modes[t])
        x = p.pwa.step(x, sol.u[t, 0], sol.modes[t])
        assert np.allclose(x, sol.x[t + 1], atol=1e-6)
    if abs(sol.x[1:, 0]).max() > 0.1 + 1e-6:  # a wall in the plan: the enumeration found it too
        assert np.any(brute.modes != 0)


@needs_scip
def test_scip_and_gurobi_agree():
    if not gurobi_available():
        pytest.skip("gurobipy not installed (or no licence)")
    from cimpc_drake.baselines.miqp import GurobiMiqpSolver

    p = HybridMpcProblem(PwaPendulum(), 6)
    s, g = ScipMiqpSolver(p), GurobiMiqpSolver(p)
    for x0 in STATES[:2]:
        a, b = s.solve(x0), g.solve(x0)
        assert a.status == b.status == "optimal"
        assert a.cost == pytest.approx(b.cost, rel=1e-4)


@needs_scip
def test_miqp_closed_loop_is_the_pwa_map_of_optimal_plans():
    """A short horizon (T = 4, 0.16 s) keeps the test fast; it is too short to regulate the
    unstable pendulum back upright (the T = 40 policy is measured in benchmarks/baselines.py)."""
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import build_pendulum_miqp

    sc = build_pendulum_miqp(config=MiqpConfig(horizon=4, time_limit=30.0), push_steps=(3,),
                             push_torques=(-15.5,))
    res = run_scenario(sc, 25 * 0.04)
    assert all(s.status == "optimal" for s in sc.controller.solutions)
    th = res.x[:, 0]
    assert th.min() < -0.1 + 1e-3  # the push sent it to the left wall
    assert np.abs(th).max() < sc.controller.pwa.params.theta_max
    # each command is the first input of the optimal plan from the measured state
    sol = ScipMiqpSolver(HybridMpcProblem(PwaPendulum(), 4)).solve(res.x[5])
    assert sc.controller.solutions[5].u[0, 0] == pytest.approx(sol.u[0, 0], abs=1e-5)
    # the closed loop is the PWA map of the applied commands: replay it
    pwa = sc.controller.pwa
    u = np.array([s.u[0, 0] for s in sc.controller.solutions])
    x = res.x[0].copy()
    for k in range(len(res.x) - 1):
        x = pwa.step(x, u[k] + (-15.5 if k == 3 else 0.0))
        assert np.allclose(x, res.x[k + 1], atol=1e-9)


def test_raibert_hops_20_times_on_flat_ground():
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import build_hopper_raibert

    sc = build_hopper_raibert(plant="lcp", min_hops=20)
    res = run_scenario(sc, 9.5)
    assert res.success, res.failure_reason
    hops = int(res.diagnostics[-1, 9])
    assert hops >= 20
    # upright, in place, hopping near the commanded height (0.1 m) at the end
    assert np.abs(res.x[:, 2]).max() < 0.05 and abs(res.x[-1, 0]) < 0.05
    apex = res.diagnostics[-1, 6]
    assert 0.07 < apex < 0.13
    # lift-offs are real: the foot force drops to zero between stances
    f = res.forces[:, 0]
    liftoffs = np.sum((f[:-1] > 1e-6) & (f[1:] <= 1e-6))
    assert liftoffs >= 20


def test_raibert_on_drakes_plant_hops():
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import build_hopper_raibert

    sc = build_hopper_raibert(plant="drake", min_hops=3)
    res = run_scenario(sc, 1.6)
    assert res.success, res.failure_reason


def test_cli_runs_a_baseline(tmp_path, capsys):
    from cimpc_drake.cli import main

    out = tmp_path / "s.json"
    assert main(["run", "hopper-in-place", "--controller", "raibert", "--plant", "lcp", "--duration", "1.0",
                 "--quiet", "--json", str(out)]) == 0
    s = json.loads(out.read_text())
    assert s["controller"]["k_leg"] > 0 and s["success"]
    assert main(["run", "biped-walk", "--controller", "miqp", "--quiet"]) == 2
    assert "not offered" in capsys.readouterr().err
