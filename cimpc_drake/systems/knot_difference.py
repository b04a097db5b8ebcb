"""KnotDifference: the planner's state from measured configurations one model step apart.

CI-MPC's state is a pair of configurations one model step h apart, x_t = (q_{t−1}, q_t)
(eq. 31); the controller builds it from a plant-style (q, v) as (q − h v, q). With a
policy faster than its model step (Table V: 100 Hz on h = 0.05 s) the configuration
measured h ago is at hand, and (q(t − h), q(t)) is the pair the discrete model means:
v_t = (q_t − q_{t−1})/h is a backward difference over the step, not the instantaneous
velocity (which a touchdown or a push makes jump). This system keeps the samples of the
last h (every ``period``, in the Context) and outputs (q, (q − q(t − h))/h), so that the
controller's q − h v is the measured q(t − h). Until h has passed since the start it
falls back to the input's own velocity.

Ports:
    input  ``state``  (2 nq) plant-style (q, v), e.g. a point-foot state.
    output ``state``  (2 nq) (q, (q − q(t − h))/h); direct feedthrough of q.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

__all__ = ["KnotDifference", "AddKnotDifference"]


class KnotDifference(LeafSystem):
    """(q, v) → (q, (q − q(t − h))/h) (module docstring).

    Args:
        nq: configuration size.
        h: the model step (s).
        period: the sampling period (s), dividing h (the policy's update period).
    """

    def __init__(self, nq: int, h: float, period: float):
        super().__init__()
        if not isinstance(nq, (int, np.integer)) or isinstance(nq, bool) or nq < 1:
            raise ValueError(f"nq must be a positive integer, got {nq!r}")
        for name, v in (("h", h), ("period", period)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a positive number of seconds, got {v!r}")
        n = h / period
        if abs(n - round(n)) > 1e-6 * n or round(n) < 1:
            raise ValueError(f"period must divide h = {h:g} s, got {period!r}")
        self.nq, self.h, self.period, self.n = int(nq), float(h), float(period), int(round(n))
        # samples q(t − period), …, q(t − h) (newest first) and how many are valid
        self._buf = self.DeclareDiscreteState(np.zeros(self.n * self.nq + 1))
        self.input_port = self.DeclareVectorInputPort("state", 2 * self.nq)
        self.output_port = self.DeclareVectorOutputPort(
            "state", 2 * self.nq, self.CalcState,
            prerequisites_of_calc={self.input_port.ticket(), self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self.Update)

    def Update(self, context, discrete_state) -> None:
        """The periodic update: pushes the measured q into the buffer of past configurations."""
        b = context.get_discrete_state(self._buf).get_value()
        q = self.input_port.Eval(context)[: self.nq]
        new = np.empty_like(b)
        new[: self.nq] = q
        new[self.nq: -1] = b[: (self.n - 1) * self.nq]
        new[-1] = min(b[-1] + 1, self.n)
        discrete_state.get_mutable_vector(self._buf).SetFromVector(new)

    def CalcState(self, context, output) -> None:
        """(q, v), v replaced by (q(t) − q(t − h)) / h once q(t − h) is sampled."""
        x = self.input_port.Eval(context)
        b = context.get_discrete_state(self._buf).get_value()
        nq = self.nq
        out = x.copy()
        if b[-1] >= self.n:  # q(t − h) sampled
            out[nq:] = (x[:nq] - b[(self.n - 1) * nq: self.n * nq]) / self.h
        output.SetFromVector(out)


def AddKnotDifference(builder, nq: int, h: float, period: float, *, name: str = "knot_difference") -> KnotDifference:
    """Add a :class:`KnotDifference` called ``name`` to ``builder`` and return it."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    sys = builder.AddSystem(KnotDifference(nq, h, period))
    sys.set_name(name)
    return sys
