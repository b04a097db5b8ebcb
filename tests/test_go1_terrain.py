"""The Go1 on the box step and against the wall (issue 14): the first seconds of each motion in closed
loop on the full Drake Go1 (sensors, estimator, force controller; the box and the wall as collision
geometry) and on the point-foot LcpSimulator, the success checks on synthetic logs, and bad input."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("pydrake")


def _run(kind, plant, seconds, **kw):
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.go1_terrain import build_go1_terrain

    sc = build_go1_terrain(kind, plant=plant, **kw)
    return sc, run_scenario(sc, seconds)


def test_step_first_foot_on_the_box_drake_with_estimator():
    """1.6 s (FR's swing ends at 1.1 s, FL's starts at 1.7 s): the right front foot is on top of the box
    (beyond its edge, at its height, loaded), the other feet on the ground, no knee or trunk contact."""
    from cimpc_drake.tasks import go1 as task

    sc, res = _run("step", "drake", 1.6)
    assert sc.extra["estimator"] == "on" and sc.extra["heuristic"] and sc.extra["horizon"] == 2
    q = res.x[-1, :18]
    fr = q[9:12]
    assert fr[0] > task.STEP_X + 0.02 and abs(fr[2] - (task.STEP_HEIGHT + 0.02)) < 0.015
    for i in (0, 2, 3):
        assert q[8 + 3 * i] < 0.035
    assert res.x[:, 2].min() > 0.2
    nf = sc.extra["handles"].non_foot_log.FindLog(sc.extra["running_context"]).data()[0]
    assert np.all(nf == 0)
    assert res.forces[-20:, 1].mean() > 10.0  # FR loaded on the box top


def test_wall_first_foot_on_the_wall_lcp():
    """2.0 s on the point-foot plant: the left front foot on the wall, pushing, the hind feet down."""
    from cimpc_drake.tasks import go1 as task

    sc, res = _run("wall", "lcp", 2.0)
    assert sc.extra["horizon"] == 3 and not sc.extra["heuristic"]
    q = res.x[-1, :18]
    assert q[6] > task.WALL_X - 0.03 and q[8] > 0.25  # FL up on the wall face
    assert res.forces[-10:, 4].mean() > 0.1 * 9.81 * 12.0  # FL_wall normal force above 10 % of the weight
    assert q[14] < 0.03 and q[17] < 0.03


def test_wall_both_front_feet_on_the_wall_drake_with_estimator():
    """2.4 s on the full Go1 with sensors and the estimator (FR reaches the wall at 1.85 s): both front
    feet held on the wall face in stance on the wall, each pushing above 10 % of the weight over the
    last 0.25 s, the hind feet on the ground, no knee or trunk contact, the force controller in
    normal mode throughout (after its first tick, before the first plan)."""
    from cimpc_drake.systems.go1_force_controller import status_entry
    from cimpc_drake.tasks import go1 as task

    sc, res = _run("wall", "drake", 2.4)
    assert sc.extra["estimator"] == "on" and sc.extra["horizon"] == 3
    q = res.x[-1, :18]
    for i in (0, 1):
        assert q[6 + 3 * i] > task.WALL_X - 0.03 and q[8 + 3 * i] > 0.27  # up on the wall face
    assert q[14] < 0.035 and q[17] < 0.035 and res.x[:, 2].min() > 0.2
    nf = sc.extra["handles"].non_foot_log.FindLog(sc.extra["running_context"]).data()[0]
    assert np.all(nf == 0)
    fig = sc.extra["checks"]  # the wall-stand checks ran on the plant's per-surface forces
    weight = fig["wall_force_threshold_n"] / 0.1
    assert fig["final_wall_force_n"]["FL"] > 0.1 * weight and fig["final_wall_force_n"]["FR"] > 0.1 * weight
    assert min(fig["final_hind_ground_force_n"].values()) > 0.25 * weight
    st = sc.extra["handles"].force_status_log.FindLog(sc.extra["running_context"]).data().T
    assert np.all(status_entry(st, "mode")[1:] == 0)


def test_checks_on_synthetic_logs():
    """The success checks pass on the reference's own end pose and fail when a foot is off."""
    from cimpc_drake.diagrams.go1_terrain import step_checks, wall_checks
    from cimpc_drake.tasks import go1 as task
    from cimpc_drake.tasks import load_reference

    ref = load_reference("go1_step")
    t = np.arange(0, 400) * 0.01
    x = np.tile(np.concatenate([ref.q[-1], np.zeros(18)]), (len(t), 1))
    res = SimpleNamespace(t=t, x=x, diagnostics=np.zeros((0, 12)))
    F = np.tile([30.0, 30.0, 35.0, 35.0], (len(t), 1))
    kw = dict(step_x=task.STEP_X, step_height=task.STEP_HEIGHT, fall_height=0.14, foot_radius=0.02)
    ok, why, fig = step_checks(res, ref, np.zeros(len(t)), F, t, **kw)
    assert ok, why
    assert fig["front_feet_final_contact_s"]["FL"] == pytest.approx(t[-1])
    F2 = F.copy()
    F2[-30:, 0] = 0.0
    ok, why, _ = step_checks(res, ref, np.zeros(len(t)), F2, t, **kw)
    assert not ok and "FL" in why
    ok, why, _ = step_checks(res, ref, np.ones(len(t)), F, t, **kw)
    assert not ok and "knee" in why

    wref = load_reference("go1_wall_stand")
    xw = np.tile(np.concatenate([wref.q[-1], np.zeros(18)]), (len(t), 1))
    resw = SimpleNamespace(t=t, x=xw, diagnostics=np.zeros((0, 12)))
    Fw = np.tile([0.0, 0.0, 45.0, 45.0, 25.0, 25.0, 0.0, 0.0], (len(t), 1))
    ok, why, fig = wall_checks(resw, wref, None, Fw, t, weight=128.0, fall_height=0.14, foot_radius=0.02)
    assert ok, why
    Fw[-100:, 5] = 5.0  # FR below 10 % of the weight for the last second
    ok, why, fig = wall_checks(resw, wref, None, Fw, t, weight=128.0, fall_height=0.14, foot_radius=0.02)
    assert not ok and fig["both_front_feet_on_wall_final_s"] < 2.0


@pytest.mark.parametrize("kw, field", [
    (dict(kind="stairs"), "kind"),
    (dict(kind="step", offset=0.5), "offset"),
    (dict(kind="step", offset=float("nan")), "offset"),
    (dict(kind="wall", friction_scale=0.0), "friction_scale"),
    (dict(kind="wall", friction_scale="1"), "friction_scale"),
    (dict(kind="wall", heuristic=True), "heuristic"),
    (dict(kind="step", plant="mujoco"), "plant"),
    (dict(kind="step", plant="lcp", estimator="on"), "estimator"),
    (dict(kind="wall", estimator="maybe"), "estimator"),
])
def test_bad_input(kw, field):
    from cimpc_drake.diagrams.go1_terrain import build_go1_terrain

    kind = kw.pop("kind")
    with pytest.raises(ValueError, match=field):
        build_go1_terrain(kind, **kw)


def test_scenarios_registered():
    from cimpc_drake.diagrams import SCENARIOS

    assert "go1-step" in SCENARIOS and "go1-wall-stand" in SCENARIOS
