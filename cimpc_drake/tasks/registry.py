"""Registry of the reference motions the project generates and ships.

Each entry is a :class:`~cimpc_drake.planning.trajopt.MotionSpec` (or a
:class:`~cimpc_drake.planning.segmented.SegmentedMotion`) built by its task
module on first use: robot, horizon, task constraints, cost weights, the
solver schedule and a hand-written initial guess.  The shipped files live in
``models/references/<name>.npz`` (package data ``cimpc_drake.models``) and are
regenerated with ``cimpc reference generate NAME``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from cimpc_drake.planning.reference import Reference
from cimpc_drake.resources import models_dir
from cimpc_drake.tasks import biped, go1, hopper, parkour, pushbot, quadruped

__all__ = ["get_motion", "load_reference", "motion_names", "reference_path", "references_dir", "register_motion"]

#: name -> zero-argument builder of the motion (built lazily, once)
_BUILDERS: dict[str, Callable] = {
    "pushbot_upright": pushbot.pushbot_upright,
    "hopper_in_place": hopper.hopper_in_place,
    "hopper_forward": hopper.hopper_forward,
    "hopper3d_forward": hopper.hopper3d_forward,
    "quadruped_gait": quadruped.quadruped_gait,
    "biped_walk": biped.biped_walk,
    "hopper_parkour": parkour.hopper_parkour,  # a SegmentedMotion (stitched rest-to-rest segments)
    "go1_stand": go1.go1_stand,  # Go1 point-foot model (paper §V-B)
    "go1_trot": go1.go1_trot,
    "go1_step": go1.go1_step,
    "go1_wall_stand": go1.go1_wall_stand,
}
_BUILT: dict[str, object] = {}


def register_motion(name: str, builder: Callable) -> None:
    """Add a motion: ``builder()`` returns its MotionSpec (called on first use)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    if not callable(builder):
        raise TypeError("builder must be a zero-argument callable returning a MotionSpec")
    _BUILDERS[name] = builder
    _BUILT.pop(name, None)


def motion_names() -> tuple[str, ...]:
    """Names of the registered motions."""
    return tuple(_BUILDERS)


def get_motion(name: str):
    """The registered motion ``name`` (ValueError naming the known ones otherwise)."""
    if name not in _BUILT:
        try:
            builder = _BUILDERS[name]
        except (KeyError, TypeError):
            raise ValueError(f"unknown reference {name!r}; known references: {', '.join(_BUILDERS)}") from None
        motion = builder()
        if motion.name != name:
            raise ValueError(f"name: the builder of {name!r} made a motion called {motion.name!r}")
        _BUILT[name] = motion
    return _BUILT[name]


def references_dir() -> Path:
    """The folder of the shipped reference files (``models/references``)."""
    return models_dir() / "references"


def reference_path(name: str) -> Path:
    """File of the shipped reference ``name``."""
    get_motion(name)
    return references_dir() / f"{name}.npz"


def load_reference(name: str) -> Reference:
    """The shipped reference ``name``, validated for its robot."""
    m = get_motion(name)
    path = reference_path(name)
    if not path.is_file():
        raise ValueError(f"reference {name!r} has no shipped file ({path}); run `cimpc reference generate {name}`")
    return Reference.load(path, robot=m.robot)
