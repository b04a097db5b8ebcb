"""Robot registry: one small data module per robot, each defining ``SPEC``.

    >>> from cimpc_drake.robots import get_robot, robot_names
    >>> get_robot("hopper").nq
    4

A user's own robot (its SDF/URDF at an absolute path) joins the registry with
:func:`register_robot`; every scenario helper then finds it by name.
"""

from __future__ import annotations

from cimpc_drake.robots import biped, hopper, hopper3d, pushbot, quadruped
from cimpc_drake.robots import go1, go1_point_foot  # the Go1: full plant and its point-foot planning model
from cimpc_drake.robots.spec import FallCriterion, RobotDefaults, RobotSpec

__all__ = ["ROBOTS", "FallCriterion", "RobotDefaults", "RobotSpec", "get_robot", "register_robot", "robot_names"]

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


def register_robot(spec: RobotSpec, *, replace: bool = False) -> RobotSpec:
    """Add ``spec`` to the registry under ``spec.name`` and return it.

    ``spec.model_file`` may be an absolute path to the user's own SDF/URDF.  The file
    is parsed once here (a MultibodyPlant of the robot and its terrain), so a wrong
    joint, body or contact name fails now, with the plant's message, and not inside a
    scenario.  ``replace``: allow re-registering a name (otherwise ValueError).
    """
    if not isinstance(spec, RobotSpec):
        raise TypeError(f"spec must be a RobotSpec, got {type(spec).__name__}")
    if spec.name in ROBOTS and not replace and ROBOTS[spec.name] is not spec:
        raise ValueError(f"spec.name: a robot called {spec.name!r} is registered already (replace=True to override)")
    from cimpc_drake.contact.plant import make_plant

    try:
        spec.model_path
    except ValueError as exc:
        raise ValueError(f"spec.model_file: {exc}") from None
    make_plant(spec)  # validates the model against the spec (joints, bodies, inputs, q_nominal)
    spec.check_defaults()
    ROBOTS[spec.name] = spec
    return spec
