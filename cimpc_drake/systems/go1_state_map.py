"""Go1StateMap: the full Go1 plant state to the point-foot planning state, as a LeafSystem.

Ports:
    input  ``plant_state``       (37) the full plant layout (q 19, v 18), e.g. the
                                 MultibodyPlant's state or the estimator's ``estimated_state``.
    output ``point_foot_state``  (36) (q_pf, q̇_pf) of
                                 :func:`cimpc_drake.robots.go1_state.point_foot_state`
                                 (NaN when the input is not finite: the controller
                                 reports a state fault and holds its safe command).

Stateless; direct feedthrough (the output depends only on the input port).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from cimpc_drake.robots.go1_state import NX_FULL, NX_POINT_FOOT, point_foot_state

__all__ = ["Go1StateMap", "AddGo1StateMap"]


class Go1StateMap(LeafSystem):
    """Full Go1 state (37) -> point-foot state (36) (module docstring).

    Args:
        com_offset: the body CoM in the trunk frame (None: the shipped Go1's,
            :func:`cimpc_drake.robots.go1_point_foot.go1_params`).
    """

    def __init__(self, com_offset=None):
        super().__init__()
        if com_offset is None:
            from cimpc_drake.robots.go1_point_foot import go1_params

            com_offset = go1_params().com_offset
        c = np.asarray(com_offset, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"com_offset must be 3 finite numbers, got {com_offset!r}")
        self.com_offset = c
        self.plant_state_port = self.DeclareVectorInputPort("plant_state", NX_FULL)
        self.point_foot_state_port = self.DeclareVectorOutputPort(
            "point_foot_state", NX_POINT_FOOT, self.CalcPointFootState,
            prerequisites_of_calc={self.plant_state_port.ticket()})

    def CalcPointFootState(self, context, output) -> None:
        output.SetFromVector(point_foot_state(self.plant_state_port.Eval(context), self.com_offset))


def AddGo1StateMap(builder, *, name: str = "go1_state_map", com_offset=None) -> Go1StateMap:
    """Add a :class:`Go1StateMap` called ``name`` to ``builder`` and return it."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    sys = builder.AddSystem(Go1StateMap(com_offset))
    sys.set_name(name)
    return sys
