"""Pratt's walking state machine (issue 17, Table III) and the experiments' --controller."""

import numpy as np
import pytest

from cimpc_drake.baselines.pratt import (STEPS, PrattConfig, PrattWalkingController, ankle_position, leg_ik,
                                         stance_jacobian)
from cimpc_drake.robots import get_robot


def _hip_from_fixed_foot(joints, ankle, foot_angle):
    """(x, z, θ) of the hip with the foot fixed at ``ankle``, at ``foot_angle`` (the closed chain)."""
    from cimpc_drake.baselines.pratt import L1, L2

    hip, knee, ank = joints
    p2 = foot_angle - ank
    p1 = p2 - knee
    pos = ankle + L2 * np.array([np.sin(p2), np.cos(p2)]) + L1 * np.array([np.sin(p1), np.cos(p1)])
    return np.array([pos[0], pos[1], p1 - hip])


def test_stance_jacobian_is_the_derivative_of_the_closed_chain():
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = np.array(get_robot("biped").q_nominal) + rng.normal(0, 0.2, 9)
        for leg in (0, 1):
            a = ankle_position(q, leg)
            psi = q[2] + q[3 + 3 * leg: 6 + 3 * leg].sum()
            j0 = q[3 + 3 * leg: 6 + 3 * leg]
            assert np.allclose(_hip_from_fixed_foot(j0, a, psi), q[:3], atol=1e-12)
            num = np.column_stack([(_hip_from_fixed_foot(j0 + e, a, psi) - _hip_from_fixed_foot(j0 - e, a, psi))
                                   / 2e-6 for e in 1e-6 * np.eye(3)])
            assert np.allclose(stance_jacobian(q, leg), num, atol=1e-7)


def test_leg_ik_reaches_the_target_with_the_knee_backwards():
    q = np.array(get_robot("biped").q_nominal)
    for rel, foot, pitch in (((0.0, -0.771), 0.0, 0.0), ((0.15, -0.7), -0.1, 0.05), ((-0.1, -0.65), 0.2, -0.1)):
        j = leg_ik(np.array(rel), foot, pitch)
        q[2], q[3:6] = pitch, j
        assert j[1] <= 0.0
        assert np.allclose(ankle_position(q, 0) - q[:2], rel, atol=1e-12)
        assert q[2] + j.sum() == pytest.approx(foot)
    z_hip = get_robot("biped").q_nominal[1] - 0.001  # the ankle 1 mm above the ground (contact radius)
    assert np.allclose(leg_ik(np.array([0.0, -z_hip]), 0.0, 0.0), get_robot("biped").q_nominal[3:6], atol=1e-9)


def test_config_checks_name_the_field():
    with pytest.raises(ValueError, match="cop_margin"):
        PrattConfig(cop_margin=1.5)
    with pytest.raises(TypeError, match="speed"):
        PrattConfig(speed="fast")
    with pytest.raises(ValueError, match="height"):
        PrattConfig(height=0.9)
    with pytest.raises(TypeError, match="PrattConfig"):
        PrattWalkingController(config=object())


def _steps_and_feet(res):
    f = res.forces
    on = [(f[:, 2 * i] + f[:, 2 * i + 1]) > 1.0 for i in (0, 1)]
    lifts = [int(np.sum(o[:-1] & ~o[1:])) for o in on]
    return int(res.diagnostics[-1, STEPS]), lifts


def test_pratt_walks_10_steps_on_flat_ground():
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import build_biped_pratt

    sc = build_biped_pratt(plant="drake", min_steps=10)
    res = run_scenario(sc, 7.0)
    assert res.success, res.failure_reason
    steps, lifts = _steps_and_feet(res)
    assert steps >= 10 and min(lifts) >= 4  # both feet really leave the ground, alternately
    assert np.abs(res.x[:, 2]).max() < 0.1  # trunk upright
    x, xd = res.x[:, 0], res.x[:, 9]
    assert x[-1] > 0.9  # walked forward ...
    assert 0.1 < np.mean(xd[res.t > 2.0]) < 0.3  # ... near the commanded 0.2 m/s
    z = res.x[res.t > 1.0, 1]
    assert np.all(np.abs(z - PrattConfig().height - 0.001) < 0.03)  # the virtual spring holds the hip height
    # double support moved the weight first: at each lift-off the trailing foot carries < 10 % of it
    d = res.diagnostics
    lift = np.flatnonzero((d[:-1, 1] == 0) & (d[1:, 1] == 1)) + 1
    assert len(lift) >= 10
    weight = PrattConfig().mass * 9.81
    for k in lift:
        t_k = k * sc.controller.h
        j = int(np.searchsorted(res.t, t_k)) - 1
        trailing = 1 - int(d[k, 2])
        assert res.forces[j, 2 * trailing: 2 * trailing + 2].sum() < 0.1 * weight


def test_pratt_steps_on_the_lcp_simulator_and_up_an_incline():
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import build_biped_pratt
    from cimpc_drake.experiments.jobs import make_terrain

    res = run_scenario(build_biped_pratt(plant="lcp", min_steps=2), 1.6)
    assert res.success, res.failure_reason
    ramp = make_terrain({"kind": "incline", "degrees": 10.0, "x0": 0.2})
    res = run_scenario(build_biped_pratt(plant="drake", terrain=lambda: ramp, min_steps=8), 6.0)
    assert res.success, res.failure_reason
    assert res.x[-1, 1] > 0.76 + 0.5 * np.tan(np.radians(10.0)) * (res.x[-1, 0] - 0.2)  # climbed


def test_experiments_take_a_baseline_controller():
    from cimpc_drake.experiments.definitions import EXPERIMENTS, Options
    from cimpc_drake.experiments.jobs import run_job

    jobs = EXPERIMENTS["terrains"].plan(Options(samples=1, controller="pratt"), {})
    assert jobs and {j.scenario for j in jobs} == {"biped-walk"} and {j.controller for j in jobs} == {"pratt"}
    assert {j.scenario for j in EXPERIMENTS["terrains"].plan(Options(samples=1, controller="raibert"), {})} == \
        {"hopper-forward"}
    with pytest.raises(ValueError, match="--controller 'pratt' does not apply"):
        EXPERIMENTS["payload"].plan(Options(controller="pratt"), {})
    job = EXPERIMENTS["incline"].plan(Options(samples=2, duration=1.5, plants=("drake",), controller="pratt"), {})[1]
    rec = run_job(job.to_dict())
    assert rec["status"] == "done", rec.get("error")
    assert rec["controller"] == "pratt" and rec["outcome"]["fell_at_s"] is None
    assert rec["outcome"]["touchdowns"] >= 1


def test_cli_controller_errors_name_the_option(capsys):
    from cimpc_drake.cli import main

    assert main(["experiment", "payload", "--controller", "pratt", "--out", "/nonexistent/x"]) == 2
    assert "--controller" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["run", "biped-walk", "--controller", "nosuch"])
    assert "--controller" in capsys.readouterr().err


@pytest.mark.parametrize("module, name, text, field, value", [
    ("pratt", "PrattConfig", "speed: 0.3\n", "speed", 0.3),
    ("raibert", "RaibertConfig", "k_leg: 1200.0\n", "k_leg", 1200.0),
    ("raibert3d", "Raibert3dConfig", "lateral_speed: -0.1\n", "lateral_speed", -0.1),
    ("convex_mpc", "ConvexMpcConfig", "solver: osqp\nhorizon: 10\n", "horizon", 10),
    ("miqp_controller", "MiqpConfig", "time_limit: null\n", "time_limit", None),
])
def test_baseline_configs_load_from_yaml(module, name, text, field, value):
    import importlib

    from pydrake.common.yaml import yaml_load_typed

    schema = getattr(importlib.import_module(f"cimpc_drake.baselines.{module}"), name)
    cfg = yaml_load_typed(schema=schema, data=text)
    assert getattr(cfg, field) == value
    assert yaml_load_typed(data=text, defaults=schema()) == cfg


def test_cli_runs_pratt_with_a_yaml_config(tmp_path):
    import json

    from cimpc_drake.cli import main

    cfg, out = tmp_path / "pratt.yaml", tmp_path / "s.json"
    cfg.write_text("speed: 0.25\n")
    assert main(["run", "biped-walk", "--controller", "pratt", "--plant", "drake", "--duration", "1.0",
                 "--config", str(cfg), "--quiet", "--json", str(out)]) == 0
    s = json.loads(out.read_text())
    assert s["success"] and s["controller"]["speed"] == 0.25 and s["controller"]["k_height"] == PrattConfig().k_height
