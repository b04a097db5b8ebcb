"""Published motions (ContactImplicitMPC.jl's gaits) converted by the package and tracked (issue 11).

Validation data in ../shared/references (not part of the repository): skipped when absent.
Measured over 10 s (robot defaults): quadruped__gait2 on MultibodyPlant q_rms 0.015, progress
1.970 m of 1.986 m; on the LcpSimulator 0.012, 1.973 m; flamingo__gait_forward_36_4 0.011,
2.110 m of 2.117 m (MultibodyPlant) and 0.0075, 2.114 m (LcpSimulator).  The tests run 4 s on
MultibodyPlant, where with Drake's default discrete approximation (kLagged) the quadruped's
rear foot slid 14 cm at its first touchdown and the robot fell at about 1 s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cimpc_drake.diagrams import build_gait, run_scenario
from cimpc_drake.robots import get_robot
from cimpc_drake.tasks.published import PUBLISHED, published_reference

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "references"

pytestmark = pytest.mark.skipif(not SHARED.is_dir(), reason=f"{SHARED} is absent (validation data)")


def _ref(name):
    if not (SHARED / f"{name}.npz").is_file():
        pytest.skip(f"{name}.npz is not in {SHARED}")
    return published_reference(name, SHARED)


@pytest.mark.parametrize("name", ["quadruped__gait2", "flamingo__gait_forward_36_4"])
def test_published_reference_converts_to_a_periodic_reference(name):
    ref = _ref(name)
    spec = get_robot(PUBLISHED[name].robot)
    assert ref.robot == spec.name and ref.q.shape == (ref.T + 2, spec.nq)
    assert ref.periodic and ref.stride[spec.index("base_x")] > 0.1
    np.testing.assert_allclose(ref.q[ref.T], ref.q[0] + ref.stride, atol=1e-6)  # one gait cycle
    assert ref.u.shape == (ref.T, len(spec.inputs)) and np.all(np.isfinite(ref.u))


def test_published_reference_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="name"):
        published_reference("no_such_motion", SHARED)
    with pytest.raises(ValueError, match="references"):
        published_reference("quadruped__gait2", tmp_path)


@pytest.mark.parametrize("name", ["quadruped__gait2", "flamingo__gait_forward_36_4"])
def test_published_gait_tracks_on_multibody_plant(name):
    ref = _ref(name)
    spec = get_robot(ref.robot)
    sc = build_gait(robot=spec, reference=ref, name=name, plant="drake", progress_tol=0.03, q_rms_max=0.02)
    res = run_scenario(sc, 4.0)  # progress lags ~1.4 cm at the start: 3.4 % of 2 s, 1.7 % of 4 s
    assert res.success, res.failure_reason
