"""Hopper stair parkour: goal constraints, segmented (stitched) motions, the parkour check
fields and a short closed-loop run onto the first stair."""

import math
from dataclasses import replace

import numpy as np
import pytest

from cimpc_drake.tasks import registry as motions
from cimpc_drake.tasks.parkour import parkour_checks
from cimpc_drake.planning.segmented import SegmentedMotion, Shifted, stitch
from cimpc_drake.planning.trajopt import Stage, TrajectoryOptimizer, check_motion, make_model

PARKOUR = "hopper_parkour"
shipped = pytest.mark.skipif(not motions.reference_path(PARKOUR).is_file(), reason="hopper_parkour not generated")


@pytest.fixture(scope="module")
def parkour():
    m = motions.get_motion(PARKOUR)
    return m, make_model(m)[1]


def _bounds_of(prog, var):
    """(lower, upper) of the bounding boxes on decision variable ``var``."""
    lo, hi = -np.inf, np.inf
    for b in prog.bounding_box_constraints():
        for i, v in enumerate(b.variables()):
            if v.get_id() == var.get_id():
                lo = max(lo, b.evaluator().lower_bound()[i])
                hi = min(hi, b.evaluator().upper_bound()[i])
    return lo, hi


def test_goal_constraint_fixes_the_last_pair(parkour):
    m, model = parkour
    hop = m.segments[0]
    opt = TrajectoryOptimizer(hop, model=model)
    prog, V = opt._build(Stage(10.0))
    goal = np.asarray(hop.q_goal)
    for j in (0, 1):
        for i in range(4):
            lo, hi = _bounds_of(prog, V["q"][hop.T + j, i])
            assert lo == hi == pytest.approx(goal[j, i])
    # the free middle is not fixed
    lo, hi = _bounds_of(prog, V["q"][hop.T // 2, 0])
    assert lo < hi


def test_goal_constraint_bad_input(parkour):
    m, model = parkour
    bad = replace(m.segments[0], q_goal=np.zeros((3, 4)))
    with pytest.raises(ValueError, match="q_goal"):
        TrajectoryOptimizer(bad, model=model)._build(Stage(10.0))


def test_segments_must_join_at_rest(parkour):
    m, _ = parkour
    hop = m.segments[0]
    with pytest.raises(ValueError, match="segments\\[1\\] must start"):
        SegmentedMotion("x", "hopper", (hop, hop))
    with pytest.raises(ValueError, match="source"):
        SegmentedMotion("x", "hopper", (hop, Shifted(1, (0.5, 0.25, 0.0, 0.0))))
    ok = SegmentedMotion("x", "hopper", (hop, Shifted(0, (0.5, 0.25, 0.0, 0.0))))
    assert ok.T == 2 * hop.T and ok.segment_knots() == [0, hop.T, 2 * hop.T]


@shipped
def test_stitched_reference_joins_exactly_at_rest(parkour):
    m, model = parkour
    ref = motions.load_reference(PARKOUR)
    assert ref.T == m.T and ref.stride is None
    for k, seg in enumerate(ref.metadata["segments"][1:], start=1):
        j = seg["first_knot"]
        np.testing.assert_array_equal(ref.q[j], ref.q[j + 1])  # rest pair
        np.testing.assert_allclose(ref.q[j:j + 2], m.segment_start(k), atol=0)
    # re-stitching the stored segments reproduces the reference
    parts = []
    for seg in ref.metadata["segments"]:
        a, T = seg["first_knot"], seg["T"]
        parts.append(replace(ref, q=ref.q[a:a + T + 2], u=ref.u[a:a + T], gamma=ref.gamma[a:a + T],
                             beta=ref.beta[a:a + T],
                             metadata={"psi": np.asarray(ref.metadata["psi"])[a:a + T].tolist()}))
    again = stitch(parts, {})
    np.testing.assert_array_equal(again.q, ref.q)
    np.testing.assert_array_equal(again.u, ref.u)


@shipped
def test_parkour_check_fields(parkour):
    m, model = parkour
    ref = motions.load_reference(PARKOUR)
    out = check_motion(m, ref, model)
    assert out["stair_tops_ok"] and len(out["stair_tops"]) == 3
    for k, s in enumerate(out["stair_tops"], start=1):
        assert s["stair"] == k and s["on_top"]
        assert s["tread"][2] == pytest.approx(0.25 * k)
    assert out["flip_landing"]["on_top"]
    assert abs(out["rotation_rad"] - 2 * math.pi) <= 0.1 and out["rotation_ok"]
    # the checks can fail: stand knots moved into the flights, no rotation
    moved = [dict(s, first_knot=s["first_knot"] + 40) for s in ref.metadata["segments"]]
    bad = replace(ref, q=ref.q.copy(), metadata={**ref.metadata, "segments": moved})
    bad.q[:, 2] = 0.0
    out = parkour_checks(bad, model)
    assert not out["stair_tops_ok"] and not any(s["on_top"] for s in out["stair_tops"])
    assert not out["rotation_ok"]


@shipped
def test_closed_loop_first_stair():
    """CI-MPC on the LcpSimulator lands the hopper on the first stair top (the first hop only)."""
    from cimpc_drake.diagrams import run_scenario
    from cimpc_drake.diagrams.parkour import build_hopper_parkour

    sc = build_hopper_parkour(plant="lcp", stairs=1)
    ends = [s["first_knot"] + s["T"] for s in sc.reference.metadata["segments"]]
    res = run_scenario(sc, ends[0] * sc.reference.h + 0.02)
    assert res.success, res.failure_reason
