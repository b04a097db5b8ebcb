"""The Go1 sensors (issue 13 §1): exact samples with the noise off, seeded noise of the
configured size, motion capture at its rate with its latency, bad settings name the field."""

import math

import numpy as np
import pytest

from cimpc_drake.systems.go1_sensors import Go1SensorConfig, counter_normals
from cimpc_drake.systems.legged_estimator import LeggedEstimatorConfig, _rotation

from go1_estimation_rig import DT, build

G = np.array([0.0, 0.0, -9.81])


def _pushed(cfg, duration=1.0):
    v0 = np.zeros(18)
    v0[0:3] = [0.4, -0.3, 0.5]
    v0[3:6] = [0.2, 0.2, 0.0]
    return build(cfg, LeggedEstimatorConfig(), v0=v0).run(duration)


def _ideal_imu(T):
    """(gyro, accelerometer) of the true states: R_BW ω_W and R_BW (a_W − g), a_W the
    plant's step acceleration (v_k − v_{k−1})/dt (row k ≥ 1)."""
    R = np.array([_rotation(q) for q in T[:, :4]])
    gyro = np.einsum("kji,kj->ki", R, T[:, 19:22])
    a = np.vstack([np.zeros(3), np.diff(T[:, 22:25], axis=0) / DT])
    acc = np.einsum("kji,kj->ki", R, a - G)
    return gyro, acc


def test_noise_off_samples_are_exact():
    """Gyro, accelerometer and encoders (raw differences) equal the plant's quantities
    to rounding; the encoder velocity filter is the first-order filter of those differences."""
    out = _pushed(Go1SensorConfig(noise=False, velocity_cutoff_hz=0.0), 0.6)
    T = out["truth"]
    gyro, acc = _ideal_imu(T)
    assert np.max(np.abs(out["gyro"] - gyro)) < 1e-12
    assert np.max(np.abs(out["accel"][1:] - acc[1:])) < 1e-9
    assert np.max(np.abs(out["enc_q"] - T[:, 7:19])) == 0.0
    assert np.max(np.abs(out["enc_v"][1:] - T[1:, 25:])) < 1e-9
    assert np.max(np.abs(T[:, 25:])) > 0.5  # the legs moved

    cutoff = 50.0
    out = _pushed(Go1SensorConfig(noise=False, velocity_cutoff_hz=cutoff), 0.3)
    T = out["truth"]
    alpha = DT / (DT + 1.0 / (2 * math.pi * cutoff))
    vf = np.zeros(12)
    expected = [vf.copy()]
    for k in range(1, len(T)):
        vf = alpha * (T[k, 7:19] - T[k - 1, 7:19]) / DT + (1 - alpha) * vf
        expected.append(vf.copy())
    assert np.max(np.abs(out["enc_v"] - np.array(expected))) < 1e-9


def test_mocap_frames_rate_latency_and_pose():
    """Frames at the configured rate, delivered ``latency`` after capture, carrying the pose of
    their capture time."""
    cfg = Go1SensorConfig(noise=False, mocap_rate_hz=250.0, mocap_latency=0.012)
    out = _pushed(cfg, 0.5)
    T, M, t = out["truth"], out["mocap"], out["t"]
    assert np.all(M[t < cfg.mocap_latency - 1e-9, 0] < 0)  # nothing before the first delivery
    caps = np.unique(M[M[:, 0] >= 0, 0])
    assert abs(len(caps) - 250 * (0.5 - cfg.mocap_latency)) <= 2
    assert np.allclose(np.diff(caps), 0.004, atol=DT + 1e-9)
    for tc in caps:
        k_cap = int(round(tc / DT))
        first = np.flatnonzero(M[:, 0] == tc)[0]
        assert abs(t[first] - (tc + cfg.mocap_latency)) < 1e-9
        assert np.max(np.abs(M[first, 5:8] - T[k_cap, 4:7])) < 1e-12
        assert abs(abs(M[first, 1:5] @ T[k_cap, :4]) - 1.0) < 1e-12


def test_noise_has_the_configured_size_and_is_seeded():
    cfg = Go1SensorConfig(seed=7)
    out = _pushed(cfg, 2.0)
    T = out["truth"]
    gyro, acc = _ideal_imu(T)
    n_g = out["gyro"] - gyro
    n_a = out["accel"][1:] - acc[1:]
    n_q = out["enc_q"] - T[:, 7:19]
    for n, sigma in ((n_g, cfg.gyro_std), (n_a, cfg.accelerometer_std),
                     (n_q, math.hypot(cfg.encoder_std, cfg.encoder_resolution / math.sqrt(12)))):
        assert abs(np.std(n) / sigma - 1.0) < 0.05, (np.std(n), sigma)
        assert abs(np.mean(n)) < 4 * sigma / math.sqrt(n.size)
    # quantised encoder counts
    counts = out["enc_q"] / cfg.encoder_resolution
    assert np.max(np.abs(counts - np.round(counts))) < 1e-6
    # motion capture noise
    M = out["mocap"]
    caps, first = np.unique(M[:, 0], return_index=True)
    keep = caps >= 0
    k = np.round(caps[keep] / DT).astype(int)
    n_p = M[first[keep], 5:8] - T[k, 4:7]
    assert abs(np.std(n_p) / cfg.mocap_position_std - 1.0) < 0.15
    ang = 2 * np.arccos(np.clip(np.abs(np.sum(M[first[keep], 1:5] * T[k, :4], axis=1)), 0, 1))
    # the angle of a 3-D normal rotation vector with per-axis σ has RMS σ√3
    assert abs(np.sqrt(np.mean(ang ** 2)) / (cfg.mocap_rotation_std * math.sqrt(3)) - 1.0) < 0.15
    # seeded: the same seed repeats the noise exactly
    again = _pushed(Go1SensorConfig(seed=7), 0.2)
    assert np.array_equal(again["gyro"], out["gyro"][: len(again["gyro"])])


def test_counter_normals_are_standard_and_reproducible():
    x = np.concatenate([counter_normals(1, k, 24) for k in range(4000)])
    assert abs(np.mean(x)) < 0.02 and abs(np.std(x) - 1.0) < 0.02
    assert abs(np.corrcoef(x[:-1], x[1:])[0, 1]) < 0.02
    assert np.array_equal(counter_normals(1, 5, 24), counter_normals(1, 5, 24))
    assert not np.allclose(counter_normals(1, 5, 24), counter_normals(2, 5, 24))
    assert not np.allclose(counter_normals(1, 5, 24), counter_normals(1, 6, 24))


@pytest.mark.parametrize("field,value", [
    ("gyro_std", -0.1), ("accelerometer_std", math.inf), ("encoder_std", "x"), ("seed", -1), ("seed", 1.5),
    ("mocap_rate_hz", 50.0), ("mocap_rate_hz", 400.0), ("mocap_latency", 0.0), ("mocap_latency", 0.5),
    ("noise", 1), ("velocity_cutoff_hz", -1.0), ("encoder_resolution", -1e-3), ("period", 0.0)])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        Go1SensorConfig(**{field: value})


def test_config_yaml_and_plant_step():
    from pydrake.systems.framework import DiagramBuilder

    from cimpc_drake.contact.plant import add_robot_plant
    from cimpc_drake.robots import go1
    from cimpc_drake.systems.go1_sensors import AddGo1Sensors

    cfg = Go1SensorConfig.from_yaml("noise: false\nmocap_rate_hz: 360\nseed: 4\n")
    assert cfg.noise is False and cfg.mocap_rate_hz == 360 and cfg.seed == 4
    with pytest.raises(ValueError, match="gyro_std"):
        Go1SensorConfig.from_yaml("gyro_std: -1.0\n")
    b = DiagramBuilder()
    plant, _, _ = add_robot_plant(b, go1.SPEC, time_step=2e-3, discrete_contact_approximation="sap")
    with pytest.raises(ValueError, match="period"):
        AddGo1Sensors(b, plant, Go1SensorConfig())
    with pytest.raises(TypeError, match="config"):
        AddGo1Sensors(b, plant, {"noise": False})
