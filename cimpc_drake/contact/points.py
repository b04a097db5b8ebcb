"""Contact points and idealised body-torque inputs (plain data, no Drake objects)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = ["ContactPoint", "BodyTorqueInput"]


def _name(field: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{field} must be a non-empty string, got {value!r}")
    return value


def _vec3(field: str, value: Any) -> tuple[float, float, float]:
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{field} must be 3 finite numbers, got {value!r}") from None
    if len(out) != 3 or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{field} must be 3 finite numbers, got {value!r}")
    return out  # type: ignore[return-value]


@dataclass(frozen=True)
class ContactPoint:
    """A contact sphere fixed on a robot frame, paired with one terrain surface.

    Attributes:
        name: contact name (also the name of its collision geometry in the model file).
        frame: name of the frame (a body frame) the point is fixed to.
        offset: sphere centre in that frame (m).
        radius: sphere radius (m, >= 0); the planner uses
            ``phi_point = surface.phi(centre) - radius``.
        surface: name of the terrain surface this point touches.
    """

    name: str
    frame: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    surface: str = "ground"

    def __post_init__(self):
        _name("name", self.name)
        _name("frame", self.frame)
        object.__setattr__(self, "offset", _vec3("offset", self.offset))
        try:
            r = float(self.radius)
        except (TypeError, ValueError):
            raise ValueError(f"radius must be a finite number >= 0, got {self.radius!r}") from None
        if not math.isfinite(r) or r < 0.0:
            raise ValueError(f"radius must be a finite number >= 0, got {self.radius!r}")
        object.__setattr__(self, "radius", r)
        _name("surface", self.surface)


@dataclass(frozen=True)
class BodyTorqueInput:
    """An idealised control input: a pure torque on ``body`` about a body-fixed axis.

    The input value (N m) times the unit ``axis`` (expressed in the body frame) is
    the torque applied to the body (as an external spatial force, e.g. through
    ``ExternallyAppliedSpatialForce``). The axis is normalised on construction.

    Attributes:
        name: input name.
        body: name of the body the torque acts on.
        axis: torque direction in the body frame (normalised).
    """

    name: str
    body: str
    axis: tuple[float, float, float]

    def __post_init__(self):
        _name("name", self.name)
        _name("body", self.body)
        a = _vec3("axis", self.axis)
        n = math.sqrt(sum(v * v for v in a))
        if n < 1e-12:
            raise ValueError(f"axis must be a non-zero vector, got {self.axis!r}")
        object.__setattr__(self, "axis", tuple(v / n for v in a))
