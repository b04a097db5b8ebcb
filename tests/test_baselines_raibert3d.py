"""Raibert hopping for the 3-D hopper (issue 17, Table II)."""

import json

import numpy as np
import pytest

from cimpc_drake.baselines.raibert3d import HOPS, Raibert3dConfig, Raibert3dHopperController


def test_config_checks_name_the_field():
    assert Raibert3dConfig(lateral_speed=-0.2).lateral_speed == -0.2  # signed
    with pytest.raises(ValueError, match="lateral_speed"):
        Raibert3dConfig(lateral_speed=float("nan"))
    with pytest.raises(ValueError, match="k_leg"):
        Raibert3dConfig(k_leg=-1.0)
    with pytest.raises(TypeError, match="Raibert3dConfig"):
        Raibert3dHopperController(config=object())


def test_raibert3d_hops_20_times_and_holds_its_lateral_speed():
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import build_hopper3d_raibert

    q0 = np.array([0.0, 0.0, 0.551, 0.0, 0.0, 0.0, 0.5])
    v0 = np.zeros(7)
    v0[1] = 0.3  # a sideways start: the foot placement in y brings ẏ to 0
    sc = build_hopper3d_raibert(plant="drake", min_hops=20, q0=q0, v0=v0)
    res = run_scenario(sc, 9.5)
    assert res.success, res.failure_reason
    assert res.diagnostics[-1, HOPS] >= 20
    f = res.forces[:, 0]
    assert np.sum((f[:-1] > 1e-6) & (f[1:] <= 1e-6)) >= 20  # real lift-offs
    late = res.t > 5.0
    assert abs(np.mean(res.x[late, 8])) < 0.02  # lateral speed regulated to 0
    assert np.mean(res.x[late, 7]) > 0.02  # hopping forward (x* = 0.109 m/s; it settles below)
    assert np.abs(res.x[late, 4]).max() < 0.05 and np.abs(res.x[late, 5]).max() < 0.05  # upright
    assert 0.07 < res.diagnostics[-1, 6] < 0.13  # apex near the commanded 0.1 m


def test_raibert3d_on_the_lcp_simulator_and_the_cli(tmp_path):
    from cimpc_drake.cli import main
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.baselines import build_hopper3d_raibert

    res = run_scenario(build_hopper3d_raibert(plant="lcp", min_hops=3), 2.0)
    assert res.success, res.failure_reason
    out = tmp_path / "s.json"
    assert main(["run", "hopper3d-forward", "--controller", "raibert", "--plant", "drake", "--duration", "1.0",
                 "--quiet", "--json", str(out)]) == 0
    s = json.loads(out.read_text())
    assert s["success"] and s["controller"]["lateral_speed"] == 0.0
