"""Falls judged against the reference (issue 11): crouched starts and flips are not falls."""

import math

import numpy as np
import pytest

from cimpc_drake.diagrams.gait import fall_check
from cimpc_drake.planning import Reference
from cimpc_drake.robots import FallCriterion, get_robot

H = 0.05


def _reference(spec, q):
    T = len(q) - 2
    return Reference(spec.name, H, np.asarray(q, float), np.zeros((T, 8)), np.zeros((T, 4)), np.zeros((T, 8)))


def _crouch_and_flip(spec, T=40):
    """A reference that starts crouched below the absolute floor, rises, and pitches through 2π."""
    iz, ip = spec.index("base_z"), spec.index("base_pitch")
    q = np.tile(np.asarray(spec.q_nominal, float), (T + 2, 1))
    s = np.linspace(0.0, 1.0, T + 2)
    q[:, iz] = 0.1 + 0.3 * s  # 0.1 m: below half the nominal height (0.142 m)
    q[:, ip] = 2 * math.pi * s
    return _reference(spec, q)


def test_reference_relative_fall_check_judges_crouches_and_flips_fairly():
    spec = get_robot("quadruped")
    ref = _crouch_and_flip(spec)
    t = np.arange(ref.T) * H
    q = ref.q_at(np.arange(ref.T) + 1).copy()
    absolute, relative = fall_check(spec), fall_check(spec, ref)
    assert absolute(q).startswith("fell")  # the absolute criterion calls the crouch and the flip falls
    assert relative(q, t) == ""  # tracking the reference exactly is no fall
    q_off = q.copy()
    q_off[20:, spec.index("base_pitch")] += 0.6  # pitched 0.6 rad away from the reference's
    assert "pitch - reference" in relative(q_off, t)
    q_low = q.copy()
    q_low[25:, spec.index("base_z")] -= 0.2  # 0.2 m below the reference (drop 0.142 m by default)
    assert "below the reference" in relative(q_low, t)
    q_floor = q.copy()
    q_floor[5, spec.index("base_z")] = 0.04  # the safety net: half the lowest reference height (0.05 m)
    assert "<=" in relative(q_floor, t)
    assert relative(q) == absolute(q)  # without times: the absolute criterion


def test_fall_criterion_height_drop_validated():
    with pytest.raises(ValueError, match="height_drop"):
        FallCriterion(height_min=0.1, height_drop=-1.0)
    assert FallCriterion(height_min=0.1, height_drop=0.05).height_drop == 0.05
