"""Scenario builders: each returns a Diagram (and its Meshcat) ready for Drake's Simulator.

Installed as ``cimpc_drake.diagrams``; :data:`SCENARIOS` maps names to builders.
"""

from .common import Scenario, ScenarioResult, run_scenario
from .hopper import build_hopper, build_hopper_forward, build_hopper_in_place
from .pushbot import build_pushbot_push

SCENARIOS = {
    "pushbot-push": build_pushbot_push,
    "hopper-in-place": build_hopper_in_place,
    "hopper-forward": build_hopper_forward,
}

__all__ = ["SCENARIOS", "Scenario", "ScenarioResult", "build_hopper", "build_hopper_forward", "build_hopper_in_place",
           "build_pushbot_push", "run_scenario"]
