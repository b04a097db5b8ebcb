"""Robot registry: one small data module per robot, each defining ``SPEC``.

    >>> from cimpc_drake.robots import get_robot, robot_names
    >>> get_robot("hopper").nq
    4
"""

from __future__ import annotations

from cimpc_drake.robots import biped, hopper, hopper3d, pushbot, quadruped
from cimpc_drake.robots import go1, go1_point_foot  # the Go1: full plant and its point-foot planning model
from cimpc_drake.robots.spec import RobotSpec

__all__ = ["ROBOTS", "RobotSpec", "get_robot", "robot_names"]

ROBOTS: dict[str, RobotSpec] = {
    m.SPEC.name: m.SPEC for m in (pushbot, hopper, hopper3d, quadruped, biped)
}
ROBOTS.update({m.SPEC.name: m.SPEC for m in (go1, go1_point_foot)})


def robot_names() -> tuple[str, ...]:
    """Names of the registered robots."""
    return tuple(ROBOTS)


def get_robot(name: str) -> RobotSpec:
    """The RobotSpec registered as ``name``."""
    try:
        return ROBOTS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"name: unknown robot {name!r}; known robots: {', '.join(robot_names())}"
        ) from None
