"""The few robot and reference look-ups the experiments need (typed robot defaults,
references from :mod:`cimpc_drake.tasks`)."""

from __future__ import annotations

import copy
import dataclasses

__all__ = ["load_reference", "controller_config", "fall_limits"]


def load_reference(name: str):
    """The shipped reference ``name``."""
    from cimpc_drake.tasks import load_reference as load

    return load(name)


def _defaults(robot: str):
    from cimpc_drake.robots import get_robot

    defaults = getattr(get_robot(robot), "defaults", None)
    if defaults is None:
        raise ValueError(f"robot: {robot!r} has no scenario defaults (RobotDefaults)")
    return defaults


def controller_config(robot: str, **overrides):
    """The robot's CiMpcConfig with ``overrides`` (e.g. ``impact_threshold``) applied."""
    cfg = copy.deepcopy(_defaults(robot).controller)
    return dataclasses.replace(cfg, **overrides) if overrides else cfg


def fall_limits(robot: str) -> dict | None:
    """{"height": coordinate, "height_min": m, "attitude": coordinates, "attitude_max": rad} (None: no limits)."""
    fall = _defaults(robot).fall
    if fall is None:
        return None
    return {"height": fall.height, "height_min": fall.height_min, "attitude": tuple(fall.attitude),
            "attitude_max": fall.attitude_max}
