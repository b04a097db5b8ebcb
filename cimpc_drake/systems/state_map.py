"""StateMap: a stateless map from one state layout to another, as a LeafSystem.

The robot-specific map is data handed in (systems never import robot modules):
e.g. the full Go1 plant state (37) to the point-foot planning state (36),
:func:`cimpc_drake.robots.go1_state.point_foot_state`, which
``diagrams.go1.AddGo1StateMap`` wires up.

Ports:
    input  ``<input_name>``   (input_size) the source state, e.g. a MultibodyPlant's
                              state or an estimator's ``estimated_state``.
    output ``<output_name>``  (output_size) ``fn(input)``; direct feedthrough, no state.
                              A map should return NaN for non-finite input (the CI-MPC
                              controller then reports a state fault and holds its safe
                              command) rather than raise.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pydrake.systems.framework import LeafSystem

__all__ = ["StateMap", "AddStateMap"]


def _size(name: str, n) -> int:
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
        raise ValueError(f"{name} must be a positive integer, got {n!r}")
    return int(n)


def _port_name(name: str, s) -> str:
    if not isinstance(s, str) or not s:
        raise ValueError(f"{name} must be a non-empty string, got {s!r}")
    return s


class StateMap(LeafSystem):
    """``output = fn(input)`` (module docstring).

    Args:
        fn: callable (input_size,) array -> (output_size,) array.
        input_size, output_size: port sizes.
        input_name, output_name: port names.
    """

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray], input_size: int, output_size: int, *,
                 input_name: str = "state", output_name: str = "mapped_state"):
        super().__init__()
        if not callable(fn):
            raise TypeError(f"fn must be callable, got {type(fn).__name__}")
        self.fn = fn
        self.input_port = self.DeclareVectorInputPort(_port_name("input_name", input_name),
                                                      _size("input_size", input_size))
        self.output_size = _size("output_size", output_size)
        self.output_port = self.DeclareVectorOutputPort(
            _port_name("output_name", output_name), self.output_size, self.CalcOutput,
            prerequisites_of_calc={self.input_port.ticket()})

    def CalcOutput(self, context, output) -> None:
        """``fn`` of the input; ValueError if its shape is not (output_size,)."""
        y = np.asarray(self.fn(self.input_port.Eval(context)), dtype=float)
        if y.shape != (self.output_size,):
            raise ValueError(f"fn returned shape {y.shape}, expected ({self.output_size},)")
        output.SetFromVector(y)


def AddStateMap(builder, fn, input_size: int, output_size: int, *, name: str = "state_map",
                input_name: str = "state", output_name: str = "mapped_state") -> StateMap:
    """Add a :class:`StateMap` called ``name`` to ``builder`` and return it."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    sys = builder.AddSystem(StateMap(fn, input_size, output_size, input_name=input_name, output_name=output_name))
    sys.set_name(name)
    return sys
