"""The force plan's stance from batched contact gaps equals the per-knot model.evaluate one
(flat ground, the wall and the box step; non-finite knots skipped)."""

import numpy as np
import pytest

from cimpc_drake.robots.go1_point_foot import make_model
from cimpc_drake.systems.force_plan import _check_model, _gaps, _stance
from cimpc_drake.tasks import load_reference


@pytest.mark.parametrize("terrain", ["flat", "wall", "step"])
def test_batched_gaps_equal_the_model_and_give_the_same_stance(terrain):
    model = make_model(terrain)
    feet = _check_model(model)
    q = load_reference("go1_trot").q[:24].copy()
    q += np.random.default_rng(1).normal(0.0, 0.01, q.shape)
    if terrain == "wall":
        q[::3, 6] = 0.44  # the front-left foot at the wall
    phi = np.array([model.evaluate(qk).phi for qk in q])
    np.testing.assert_allclose(_gaps(model, feet, q), phi, rtol=0, atol=1e-15)
    q[5] = np.nan
    forces = np.zeros((len(q), model.nc))
    st = _stance(model, feet, q, forces, 1.0, 5e-3)
    expect = np.zeros((len(q), 4), dtype=bool)
    for k in range(len(q)):
        if k != 5:
            for c, f in enumerate(feet):
                expect[k, f] |= phi[k, c] <= 5e-3
    np.testing.assert_array_equal(st, expect)
    assert st.any()
