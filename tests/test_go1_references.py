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
    for task in ("hind_feet_on_ground", "front_feet_on_wall"):  # the wall stand's task checks
        assert out.get(task, True), out
    rep = replay(ref, model, steps=min(ref.T, 20))
    assert rep["failed_steps"] == 0 and rep["position_error_m"] < 0.01


def test_wall_stand_contact_sequence():
    """Four feet on the ground, FL onto the wall, then FR, standing on the hind feet (issue 12 §4)."""
    if not motions.reference_path("go1_wall_stand").is_file():
        pytest.skip("go1_wall_stand not generated")
    m = motions.get_motion("go1_wall_stand")
    ref = motions.load_reference("go1_wall_stand")
    _, model = make_model(m)
    names = list(model.contact_names)
    assert names[4:6] == ["FL_wall", "FR_wall"] and ref.h == pytest.approx(0.05)
    loaded = ref.gamma > 1e-4  # (T, nc), step t ends at knot t + 2

    def first(c):
        return int(np.argmax(loaded[:, names.index(c)]))

    def last(c):
        return int(len(loaded) - 1 - np.argmax(loaded[::-1, names.index(c)]))

    assert loaded[:, [2, 3]].all()  # the hind feet carry the robot throughout
    assert last("FL_ground") < first("FL_wall") <= last("FR_ground") < first("FR_wall")
    assert loaded[-6:, 4:6].all() and not loaded[-6:, :2].any()  # standing on the wall and the hind feet
    phi = model.evaluate(ref.q[-1]).phi
    assert abs(phi[4]) < 1e-3 and abs(phi[5]) < 1e-3 and phi[0] > 0.2 and phi[1] > 0.2
    assert ref.q[-1, 4] < -0.3  # body pitched nose up
    wall_force = ref.gamma[-1, 4:6] / ref.h
    assert np.all(wall_force > 5.0)  # the front feet push on the wall (N)
    # stitched rest to rest: every segment boundary is at rest
    for k in m.segment_knots()[1:-1]:
        assert np.allclose(ref.q[k], ref.q[k + 1], rtol=0, atol=1e-9)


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


def test_show_draws_the_wall(tmp_path):
    """The wall stand's recording carries the wall's visual geometry (Meshcat commands are base64 msgpack)."""
    import base64
    import re

    from cimpc_drake.cli import main

    if not motions.reference_path("go1_wall_stand").is_file():
        pytest.skip("go1_wall_stand not generated")
    out = tmp_path / "wall.html"
    assert main(["reference", "show", "go1_wall_stand", "--record", str(out)]) == 0
    html = out.read_text()
    assert out.stat().st_size < 10e6
    objects = [base64.b64decode(b) for b in re.findall(r"base64,([A-Za-z0-9+/=]+)\"", html)]
    drawn = {p.decode() for d in objects if b"set_object" in d for p in re.findall(rb"/drake/[A-Za-z0-9_/]+", d)}
    assert any("terrain_wall" in p for p in drawn) and any("terrain_ground" in p for p in drawn), sorted(drawn)[:20]
