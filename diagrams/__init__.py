"""Scenario builders: each returns a Diagram (and its Meshcat) ready for Drake's Simulator.

Installed as ``cimpc_drake.diagrams``; :data:`SCENARIOS` maps names to builders.
"""

from .common import Scenario, ScenarioResult, run_scenario
from .gait import build_gait
from .hopper import build_hopper_forward, build_hopper_in_place
from .quadruped import build_quadruped_forward
from .pushbot import build_pushbot_push

SCENARIOS = {
    "pushbot-push": build_pushbot_push,
    "hopper-in-place": build_hopper_in_place,
    "hopper-forward": build_hopper_forward,
    "quadruped-forward": build_quadruped_forward,
}

__all__ = ["SCENARIOS", "Scenario", "ScenarioResult", "build_gait", "build_hopper_forward", "build_hopper_in_place",
           "build_pushbot_push", "build_quadruped_forward", "run_scenario"]
