"""The shipped Go1 point-foot references: residual checks, leg feasibility, open-loop replay,
and the replay on the full Go1 (Meshcat recording)."""

from __future__ import annotations

import numpy as np
import pytest

from cimpc_drake.tasks import registry as motions
from cimpc_drake.planning.trajopt import check_motion, make_model, replay

GO1 = [n for n in motions.motion_names() if n.startswith("go1_")]


@pytest.mark.parametrize("name", GO1)
def test_shipped_reference_passes_the_checks(name):
    if not motions.reference_path(name).is_file():
        pytest.skip(f"{name} not generated")
    m = motions.get_motion(name)
    ref = motions.load_reference(name)
    _, model = make_model(m)
    out = check_motion(m, ref, model, name=name)
    assert out["dynamics_defect"] <= 1e-6
    assert out["complementarity"] <= 1e-4
    assert out["friction_cone"] <= 1e-6
    assert out["periodicity"] <= 1e-4
    assert out["leg_feasible"], out
    assert out["leg_max_effort_ratio"] < 1.0
    rep = replay(ref, model, steps=min(ref.T, 20))
    assert rep["failed_steps"] == 0 and rep["position_error_m"] < 0.01


def test_trot_contact_pattern():
    if not motions.reference_path("go1_trot").is_file():
        pytest.skip("go1_trot not generated")
    ref = motions.load_reference("go1_trot")
    assert ref.T * ref.h == pytest.approx(0.8) and ref.h == pytest.approx(0.05)
    air = ref.gamma < 1e-4  # (T, 4): FL, FR, RL, RR
    # diagonal pairs move together (lift-off and touch-down knots are free: one step of slack),
    # the two pairs alternate and never fly together
    assert np.sum(air[:, 0] != air[:, 3]) <= 2 and np.sum(air[:, 1] != air[:, 2]) <= 2
    assert not np.any((air[:, 0] | air[:, 3]) & (air[:, 1] | air[:, 2]))
    assert air[:, 0].any() and air[:, 1].any()
    feet_z = ref.q[:, 8::3]
    assert feet_z.max() > 0.02 + 0.03  # swing clearance


def test_show_records_the_full_go1(tmp_path):
    from cimpc_drake.cli import main

    if not motions.reference_path("go1_stand").is_file():
        pytest.skip("go1_stand not generated")
    out = tmp_path / "stand.html"
    assert main(["reference", "show", "go1_stand", "--record", str(out), "--cycles", "20"]) == 0
    size = out.stat().st_size
    assert 1e5 < size < 10e6  # a 10 s recording with primitive visuals
    assert main(["reference", "show", "hopper_in_place", "--record", str(out)]) == 2  # wrong model
