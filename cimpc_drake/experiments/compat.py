"""The few robot and reference look-ups the experiments need, across the two layouts of the package.

The typed layout (``spec.defaults`` with ``controller`` and ``fall``, references in
``cimpc_drake.tasks``) and the earlier one (robot-module ``CONTROLLER`` / ``FALL``
dicts, references in ``cimpc_drake.planning.motions``) are both served, so this room
does not depend on when the two branches meet.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib

__all__ = ["load_reference", "controller_config", "fall_limits"]


def load_reference(name: str):
    """The shipped reference ``name``."""
    try:
        from cimpc_drake.tasks import load_reference as load
    except ImportError:
        from cimpc_drake.planning.motions import load_reference as load
    return load(name)


def controller_config(robot: str, **overrides):
    """The robot's CiMpcConfig with ``overrides`` (e.g. ``impact_threshold``) applied."""
    from cimpc_drake.robots import get_robot

    spec = get_robot(robot)
    defaults = getattr(spec, "defaults", None)
    if defaults is not None and getattr(defaults, "controller", None) is not None:
        cfg = copy.deepcopy(defaults.controller)
        return dataclasses.replace(cfg, **overrides) if overrides else cfg
    from cimpc_drake.systems.cimpc_controller import CiMpcConfig

    settings = dict(importlib.import_module(f"cimpc_drake.robots.{robot}").CONTROLLER)
    settings.update(overrides)
    return CiMpcConfig(**settings)


def fall_limits(robot: str) -> dict:
    """{"height": coordinate, "height_min": m, "attitude": coordinates, "attitude_max": rad} (None: no limits)."""
    from cimpc_drake.robots import get_robot

    spec = get_robot(robot)
    defaults = getattr(spec, "defaults", None)
    if defaults is not None:
        fall = getattr(defaults, "fall", None)
        if fall is None:
            return None
        return {"height": fall.height, "height_min": fall.height_min, "attitude": tuple(fall.attitude),
                "attitude_max": fall.attitude_max}
    fall = getattr(importlib.import_module(f"cimpc_drake.robots.{robot}"), "FALL", None)
    if fall is None:
        return None
    return {"height": "base_z", "height_min": fall["height_min"], "attitude": tuple(fall.get("attitude", ("base_pitch",))),
            "attitude_max": fall["pitch_max"]}
