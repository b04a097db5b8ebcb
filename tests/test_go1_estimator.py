"""The Go1 state estimator (issue 13 §2): exact with ideal sensors, within statistical bounds
with the default noise, faults give a status and no NaN, bad input names the field."""

import math

import numpy as np
import pytest

from cimpc_drake.robots import go1
from cimpc_drake.systems.go1_sensors import Go1SensorConfig
from cimpc_drake.systems.legged_estimator import (
    AddGo1StateEstimator,
    EstimatorStatus,
    Go1StateEstimator,
    LeggedEstimatorConfig,
)

from go1_estimation_rig import attitude_error, build

IDEAL = Go1SensorConfig(noise=False, velocity_cutoff_hz=0.0)


def _state_errors(out):
    T, E = out["truth"], out["estimate"]
    return {"attitude": attitude_error(T, E), "position": np.abs(T[:, 4:7] - E[:, 4:7]),
            "joints": np.abs(T[:, 7:19] - E[:, 7:19]), "omega": np.abs(T[:, 19:22] - E[:, 19:22]),
            "velocity": np.abs(T[:, 22:25] - E[:, 22:25]), "joint_rates": np.abs(T[:, 25:] - E[:, 25:]),
            "feet": np.abs(out["true_feet"] - out["feet"])}


@pytest.mark.parametrize("case", ["stand_push", "drop"])
def test_ideal_sensors_give_the_exact_state(case):
    """Noise off: the estimate is the plant state to 1e-6 on a stand pushed sideways (initial
    trunk velocity and spin) and on a drop from 4 cm that settles on the feet."""
    if case == "stand_push":
        v0 = np.zeros(18)
        v0[0:3] = [0.3, -0.2, 0.4]
        v0[3:6] = [0.1, 0.3, 0.0]
        rig = build(IDEAL, LeggedEstimatorConfig.ideal(), v0=v0)
    else:
        rig = build(IDEAL, LeggedEstimatorConfig.ideal(), height=go1.stand_configuration()[6] + 0.04)
    out = rig.run(1.0)
    assert np.all(out["status"] == EstimatorStatus.OK)
    err = _state_errors(out)
    for name, e in err.items():
        assert np.max(e) <= 1e-6, (name, np.max(e))
    T = out["truth"]
    assert np.ptp(T[:, 6]) > 0.01  # it did move (fell / bounced)
    if case == "drop":
        assert np.all(out["contact"][-100:] == 1.0)  # settled on four feet (estimated contact)
        assert np.any(out["contact"][:20] == 0.0)  # in the air at the start


def test_default_noise_meets_the_accuracy_targets_with_mocap():
    """Default sensor noise, seeded, 2 s of a pushed stand: RMS trunk position ≤ 5 mm,
    velocity ≤ 0.05 m/s, attitude ≤ 0.01 rad, feet ≤ 5 mm; the filter stays OK."""
    v0 = np.zeros(18)
    v0[3:6] = [0.3, -0.3, 0.2]
    rig = build(Go1SensorConfig(seed=3), LeggedEstimatorConfig(), v0=v0)
    out = rig.run(2.0)
    assert np.all(out["status"] == EstimatorStatus.OK)
    err = _state_errors(out)
    # RMS of the error norms (the position of each foot a 3-vector)
    rms = {k: float(np.sqrt(np.mean(v ** 2 if k == "attitude" else np.sum(v ** 2, axis=1)
                                    / (1 if k != "feet" else 4)))) for k, v in err.items()}
    assert rms["position"] <= 5e-3 and rms["velocity"] <= 0.05, rms
    assert rms["attitude"] <= 0.01 and rms["feet"] <= 5e-3, rms
    assert rms["position"] > 1e-5  # the noise is really there


def test_without_mocap_the_position_drifts_slowly():
    """No motion capture: trunk position from the IMU and leg kinematics alone (drift bounded
    over 2 s), velocity and attitude still within the targets."""
    rig = build(Go1SensorConfig(seed=5, mocap=False), LeggedEstimatorConfig())
    out = rig.run(2.0)
    err = _state_errors(out)
    assert np.all(out["status"] == EstimatorStatus.OK)
    assert np.max(err["position"]) < 0.02
    assert np.sqrt(np.mean(err["velocity"] ** 2)) < 0.05
    assert np.sqrt(np.mean(err["attitude"] ** 2)) < 0.01


def test_same_seed_same_estimate_other_seed_differs():
    a = build(Go1SensorConfig(seed=11), LeggedEstimatorConfig()).run(0.2)["estimate"]
    b = build(Go1SensorConfig(seed=11), LeggedEstimatorConfig()).run(0.2)["estimate"]
    c = build(Go1SensorConfig(seed=12), LeggedEstimatorConfig()).run(0.2)["estimate"]
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_contact_from_the_input_port_is_used():
    """A connected contact schedule overrides the estimate (here: all feet in swing)."""
    rig = build(IDEAL, LeggedEstimatorConfig.ideal(), contact=[0.0, 1.0, 0.0, 1.0])
    out = rig.run(0.05)
    assert np.all(out["contact"][1:] == [0.0, 1.0, 0.0, 1.0])


def test_nan_sample_holds_the_last_good_estimate():
    """A NaN gyro sample for 5 ms: status HOLDING, the output held (finite), then OK again
    and back within the accuracy targets."""
    rig = build(Go1SensorConfig(seed=2), LeggedEstimatorConfig(),
                inject=("imu_angular_velocity", dict(t0=0.3, t1=0.305, value=np.nan)))
    out = rig.run(0.8)
    st, E, t = out["status"][:, 0], out["estimate"], out["t"]
    assert np.all(np.isfinite(E))
    bad = np.flatnonzero(st == EstimatorStatus.HOLDING)
    assert len(bad) >= 4 and np.all((t[bad] >= 0.299) & (t[bad] < 0.306))
    assert np.all(E[bad] == E[bad[0] - 1])  # held
    assert np.all(st[t > 0.31] == EstimatorStatus.OK)
    err = _state_errors(out)
    assert np.max(err["position"][t > 0.5]) < 0.01


def test_divergence_latches_and_holds():
    """An encoder fault (1 rad on every joint from t = 0.2 s) makes the kinematic innovation
    impossible: DIVERGED, latched, the last good estimate held, no NaN."""
    rig = build(IDEAL, LeggedEstimatorConfig(),
                inject=("joint_positions", dict(t0=0.2, t1=10.0, offset=np.ones(12))))
    out = rig.run(0.4)
    st, E, t = out["status"][:, 0], out["estimate"], out["t"]
    assert np.all(np.isfinite(E))
    first = np.flatnonzero(st == EstimatorStatus.DIVERGED)[0]
    assert 0.199 <= t[first] <= 0.202
    assert np.all(st[first:] == EstimatorStatus.DIVERGED)
    assert np.all(E[first:] == E[first - 1])


def test_too_many_bad_samples_diverge():
    rig = build(IDEAL, LeggedEstimatorConfig(max_bad_samples=10),
                inject=("imu_acceleration", dict(t0=0.05, t1=10.0, value=np.inf)))
    out = rig.run(0.1)
    st = out["status"][:, 0]
    assert st[-1] == EstimatorStatus.DIVERGED and np.any(st == EstimatorStatus.HOLDING)
    assert np.all(np.isfinite(out["estimate"]))


def test_covariance_blow_up_diverges():
    """Without mocap the position variance grows; past ``max_position_std`` the filter reports
    DIVERGED and holds its estimate."""
    rig = build(Go1SensorConfig(seed=1, mocap=False),
                LeggedEstimatorConfig(use_mocap=False, position_drift=0.1, max_position_std=0.003))
    out = rig.run(0.3)
    st, E = out["status"][:, 0], out["estimate"]
    first = np.flatnonzero(st == EstimatorStatus.DIVERGED)[0]
    assert 0 < first < len(st) - 10 and np.all(st[first:] == EstimatorStatus.DIVERGED)
    assert np.all(np.isfinite(E)) and np.all(E[first:] == E[first - 1])


@pytest.mark.parametrize("field,value", [
    ("accelerometer_std", -1.0), ("foot_kinematics_std", 0.0), ("stance_height_std", 0.0),
    ("period", 0.0), ("max_bad_samples", -1), ("use_mocap", "yes"), ("contact_height", math.nan),
    ("swing_foot_drift", "big")])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        LeggedEstimatorConfig(**{field: value})


def test_config_from_yaml():
    cfg = LeggedEstimatorConfig.from_yaml("stance_foot_drift: 0.02\nstance_height_std: null\n")
    assert cfg.stance_foot_drift == 0.02 and cfg.stance_height_std is None
    with pytest.raises(ValueError, match="mocap_max_delay"):
        LeggedEstimatorConfig.from_yaml("mocap_max_delay: -1.0\n")


def test_bad_ports_and_arguments_name_the_field():
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from cimpc_drake.contact.plant import add_robot_plant
    from cimpc_drake.systems.go1_sensors import AddGo1Sensors

    b = DiagramBuilder()
    plant, _, _ = add_robot_plant(b, go1.SPEC, time_step=1e-3, discrete_contact_approximation="sap")
    sensors = AddGo1Sensors(b, plant)
    three = b.AddSystem(ConstantVectorSource(np.ones(3)))
    with pytest.raises(ValueError, match="contact_port"):
        AddGo1StateEstimator(b, plant, sensors, contact_port=three.get_output_port())
    with pytest.raises(ValueError, match="initial_state"):
        Go1StateEstimator(plant, initial_state=np.zeros(30))
    with pytest.raises(TypeError, match="config"):
        Go1StateEstimator(plant, {"period": 1e-3})
    with pytest.raises(ValueError, match="period"):
        Go1StateEstimator(plant, LeggedEstimatorConfig(period=2e-3))
    late = AddGo1Sensors(b, plant, Go1SensorConfig(mocap_latency=0.08), name="late_sensors")
    with pytest.raises(ValueError, match="mocap_max_delay"):
        AddGo1StateEstimator(b, plant, late)
    est = b.AddSystem(Go1StateEstimator(plant))
    with pytest.raises(Exception, match="contact"):  # Drake's own size check names the port
        b.Connect(three.get_output_port(), est.contact_input_port)
