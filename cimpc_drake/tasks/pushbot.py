"""Pushbot task: upright, arm centred, no contact (reference ``pushbot_upright``)."""

from __future__ import annotations

import numpy as np

from cimpc_drake.planning.guesses import constant_guess
from cimpc_drake.planning.trajopt import MotionSpec, TrajOptOptions
from cimpc_drake.robots import get_robot

__all__ = ["pushbot_upright", "UPRIGHT_T"]

UPRIGHT_T = 50  # steps (2 s at the pushbot's 0.04 s)


def pushbot_upright() -> MotionSpec:
    """Pushbot upright, arm centred, no contact (Reference.constant style): an
    equilibrium, so no optimisation (an empty stage schedule; the impulses are the
    least-squares fit of the guess, all zero)."""
    spec = get_robot("pushbot")
    q0 = np.array(spec.q_nominal, dtype=float)
    return MotionSpec(
        name="pushbot_upright",
        robot="pushbot",
        spec=spec,
        T=UPRIGHT_T,
        h=spec.defaults.time_step,
        guess=constant_guess,
        q_start=np.tile(q0, (2, 1)),
        stride=np.zeros(q0.shape[0]),
        w_effort=1.0,
        terrain_name="walls",
        forward_index=spec.index("pole_pivot"),  # no forward coordinate: stride_m reports the pole's (0)
        options=TrajOptOptions(stages=()),
        description="pushbot upright, arm centred, no contact (constant, 2 s)",
    )
