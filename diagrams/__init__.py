"""Scenario builders: each returns a Diagram (and its Meshcat) ready for Drake's Simulator.

Installed as ``cimpc_drake.diagrams``; :data:`SCENARIOS` maps names to builders.
"""

from .common import Scenario, ScenarioResult, run_scenario
from .pushbot import build_pushbot_push

SCENARIOS = {
    "pushbot-push": build_pushbot_push,
}

__all__ = ["SCENARIOS", "Scenario", "ScenarioResult", "build_pushbot_push", "run_scenario"]
