"""The Go1 in closed loop (issue 13, paper §V-B / Table V): stand and trot under pushes."""

from __future__ import annotations

import functools

import numpy as np

from cimpc_drake.systems.state_map import AddStateMap

__all__ = ["AddGo1StateMap"]


def AddGo1StateMap(builder, *, name: str = "go1_state_map", com_offset=None):
    """A :class:`~cimpc_drake.systems.state_map.StateMap` from the full Go1 plant state (37, port
    ``plant_state``) to the point-foot planning state (36, port ``point_foot_state``),
    :func:`cimpc_drake.robots.go1_state.point_foot_state` (``com_offset``: the body CoM in the
    trunk frame; None: the shipped Go1's)."""
    from cimpc_drake.robots.go1_state import NX_FULL, NX_POINT_FOOT, _com_offset, point_foot_state

    c = _com_offset(com_offset)
    return AddStateMap(builder, functools.partial(point_foot_state, com_offset=c), NX_FULL, NX_POINT_FOOT,
                       name=name, input_name="plant_state", output_name="point_foot_state")
