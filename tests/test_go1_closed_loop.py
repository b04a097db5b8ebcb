"""The Go1 closed loop (issue 13): the policy at 100 Hz on phase-shifted references, the planner state
from measured configurations, and short closed-loop runs on both plants with asserted outcomes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cimpc_drake.planning.phases import phase_count, phase_references, resample, shift_fraction


@pytest.fixture(scope="module")
def trot():
    from cimpc_drake.tasks import load_reference

    return load_reference("go1_trot")


# ----------------------------------------------------------------------------- fractional time
def test_phase_count_and_bad_periods():
    assert phase_count(0.05, None) == 1
    assert phase_count(0.05, 0.01) == 5
    assert phase_count(0.05, 0.05) == 1
    for bad in (0.03, 0.0, -0.01, float("nan"), True, "0.01"):
        with pytest.raises(ValueError, match="update_period"):
            phase_count(0.05, bad)


def test_resampled_reference_interpolates_the_knots(trot):
    assert resample(trot, 0.0) is trot
    half = resample(trot, 0.5)
    T = trot.T
    i = np.arange(T + 2)
    np.testing.assert_allclose(half.q, 0.5 * (trot.q_at(i) + trot.q_at(i + 1)), atol=1e-15)
    np.testing.assert_allclose(half.u[:-1], 0.5 * (trot.u[:-1] + trot.u[1:]), atol=1e-15)
    np.testing.assert_allclose(half.u[-1], 0.5 * (trot.u[-1] + trot.u[0]), atol=1e-15)  # periodic wrap
    assert half.T == T and np.array_equal(half.stride, trot.stride) and half.h == trot.h
    refs = phase_references(trot, 5)
    assert len(refs) == 5 and refs[0] is trot
    np.testing.assert_allclose(refs[2].q[3], 0.6 * trot.q[3] + 0.4 * trot.q[4], atol=1e-15)
    with pytest.raises(ValueError, match="offset"):
        resample(trot, 1.0)
    x = np.arange(6.0).reshape(3, 2)
    np.testing.assert_allclose(shift_fraction(x, 0.25, [10.0, 11.0])[-1], [0.75 * 4 + 2.5, 0.75 * 5 + 2.75])


def test_controller_period_and_knots(trot):
    from cimpc_drake.robots import get_robot
    from cimpc_drake.systems.cimpc_controller import CiMpcController

    spec = get_robot("go1_point_foot")
    model = spec.contact_model()
    cfg = spec.defaults.controller
    c = CiMpcController(model, trot, cfg)
    assert c.n_phases == 5 and c.period == pytest.approx(0.01) and len(c.optimizers) == 5
    assert [c.knot_at(t) for t in (0.0, 0.04, 0.05, 0.12)] == [0, 0, 1, 2]
    assert c.update_at(0.12) == 12
    one = CiMpcController(model, trot, dataclasses.replace(cfg, update_period=None))
    assert one.n_phases == 1 and one.period == trot.h and len(one.optimizers) == 1
    with pytest.raises(ValueError, match="config.update_period"):
        CiMpcController(model, trot, dataclasses.replace(cfg, update_period=0.02))


def test_default_period_is_the_old_controller():
    """update_period = h runs exactly as no update_period (the knot-rate policy)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import VectorLogSink

    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.planning import Reference
    from cimpc_drake.robots import get_robot
    from cimpc_drake.systems import AddCiMpcController, AddLcpSimulator

    spec = get_robot("pushbot")
    model = PlantContactModel.from_spec(spec)
    h = spec.defaults.time_step
    ref = Reference.constant("pushbot", spec.q_nominal, 30, h, model.nu, model.nc, model.friction_directions)
    logs = []
    for period in (None, h):
        b = DiagramBuilder()
        sim = AddLcpSimulator(b, model, h / 2, q0=np.array([0.2, 0.0]))
        ctrl = AddCiMpcController(b, model, ref, dataclasses.replace(spec.defaults.controller, update_period=period))
        b.Connect(sim.state_port, ctrl.state_port)
        b.Connect(ctrl.control_port, sim.u_port)
        log = b.AddSystem(VectorLogSink(4, h / 2))
        b.Connect(sim.state_port, log.get_input_port())
        s = Simulator(b.Build())
        s.AdvanceTo(0.5)
        logs.append(log.FindLog(s.get_context()).data())
    assert np.array_equal(logs[0], logs[1])


def test_knot_difference():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import VectorLogSink

    from cimpc_drake.systems.knot_difference import AddKnotDifference, KnotDifference
    from pydrake.systems.framework import LeafSystem

    class Parabola(LeafSystem):  # q(t) = (t², −t), v = (2t, −1)
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("x", 4, lambda c, o: o.SetFromVector(
                [c.get_time() ** 2, -c.get_time(), 2 * c.get_time(), -1.0]))

    b = DiagramBuilder()
    src = b.AddSystem(Parabola())
    kd = AddKnotDifference(b, 2, 0.05, 0.01)
    b.Connect(src.get_output_port(), kd.input_port)
    log = b.AddSystem(VectorLogSink(4, 0.01))
    b.Connect(kd.output_port, log.get_input_port())
    s = Simulator(b.Build())
    s.AdvanceTo(0.2)
    L = log.FindLog(s.get_context())
    t, x = L.sample_times(), L.data().T
    early, late = t < 0.05 - 1e-9, t > 0.05 + 1e-9
    np.testing.assert_allclose(x[early, 2], 2 * t[early])  # before h has passed: the input's velocity
    np.testing.assert_allclose(x[late, 2], (t[late] ** 2 - (t[late] - 0.05) ** 2) / 0.05, atol=1e-12)
    np.testing.assert_allclose(x[late, 3], -1.0, atol=1e-12)
    for kw in ({"period": 0.03}, {"h": -1.0}, {"nq": 0}):
        args = {"nq": 2, "h": 0.05, "period": 0.01, **kw}
        with pytest.raises(ValueError, match=next(iter(kw))):
            KnotDifference(**args)


# ----------------------------------------------------------------------------- closed loop
def _run(plant, motion, duration, **kw):
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.go1 import build_go1

    sc = build_go1(motion=motion, name="test", plant=plant, **kw)
    res = run_scenario(sc, duration)
    return sc, res


def test_stand_on_the_lcp_plant_recovers_from_a_push():
    sc, res = _run("lcp", "go1_stand", 2.0, pushes=([0.5], [[0.0, 3.0, 0.0]]))
    assert res.success, res.failure_reason
    y = res.x[:, 1]
    assert y.max() > 0.01  # the push moved the body sideways ...
    assert abs(y[-1]) < 0.5 * y.max()  # ... and the policy brought it back
    assert sc.controller.period == pytest.approx(0.01) and len(res.solve_ms) == 200


def test_trot_on_the_lcp_plant():
    sc, res = _run("lcp", "go1_trot", 2.0)
    assert res.success, res.failure_reason
    assert sc.extra["checks"]["end_foot_error_m"] < 0.05
    assert res.x[:, 8::3].max() > 0.08  # the feet swing


def test_stand_on_drake_with_the_estimator():
    sc, res = _run("drake", "go1_stand", 2.0, estimator="on", pushes=([1.0], [[3.0, 0.0, 0.0]]))
    assert res.success, res.failure_reason
    ctx = sc.extra["running_context"]
    est = sc.extra["handles"].estimate_log.FindLog(ctx).data().T
    true = sc.extra["handles"].true_full_log.FindLog(ctx).data().T
    assert np.sqrt(np.mean((est[:, 4:7] - true[:, 4:7]) ** 2)) < 0.01  # trunk position
    assert res.x[:, 0].max() > 0.005  # pushed forward


def test_trot_on_drake_true_state_with_a_push():
    sc, res = _run("drake", "go1_trot", 2.5, estimator="off", pushes=([1.0], [[0.0, 3.0, 0.0]]))
    assert res.success, res.failure_reason
    figs = sc.extra["checks"]
    assert figs["non_foot_contact_samples"] == 0 and figs["max_abs_roll_rad"] < 0.5
    assert res.x[:, 8::3].max() > 0.08  # trotting: the feet swing
    assert res.diagnostic("fallback").sum() == 0


def test_bad_scenario_options():
    from cimpc_drake.diagrams.go1 import build_go1_stand, push_schedule

    with pytest.raises(ValueError, match="estimator"):
        build_go1_stand(plant="drake", estimator="maybe")
    with pytest.raises(ValueError, match="estimator"):
        build_go1_stand(plant="lcp", estimator="on")
    with pytest.raises(ValueError, match="latency"):
        build_go1_stand(plant="drake", latency="fast")
    with pytest.raises(ValueError, match="latency"):
        build_go1_stand(plant="lcp", latency=0.01)
    with pytest.raises(ValueError, match="plant"):
        build_go1_stand(plant="mujoco")
    with pytest.raises(ValueError, match="push_size"):
        push_schedule("trot", size=-1.0)
    times, imp = push_schedule("trot", size=3.0, duration=20.0)
    assert len(times) == 9 and np.allclose(np.linalg.norm(imp, axis=1), 3.0)
    assert np.allclose(imp[0], [0, 3, 0]) and np.allclose(imp[1], [3, 0, 0])


def test_cli_scenario_options_name_the_field(capsys):
    from cimpc_drake.cli import main

    assert main(["run", "pushbot-push", "--estimator", "off", "--duration", "0.1"]) == 2
    assert "--estimator" in capsys.readouterr().err
    assert main(["run", "go1-stand", "--estimator", "maybe", "--duration", "0.1"]) == 2
    assert "estimator" in capsys.readouterr().err
    assert main(["run", "go1-stand", "--latency", "soon", "--duration", "0.1"]) == 2
    assert "latency" in capsys.readouterr().err
