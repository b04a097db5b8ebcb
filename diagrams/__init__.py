"""Scenario builders: each returns a Diagram (and its Meshcat) ready for Drake's Simulator.

Installed as ``cimpc_drake.diagrams``; :data:`SCENARIOS` maps names to builders.
"""

from .biped import build_biped_walk
from .common import Scenario, ScenarioResult, run_scenario
from .common import AddSimulatedRobot, SimulatedRobot
from .gait import build_gait
from .hopper import build_hopper_forward, build_hopper_in_place
from .parkour import build_hopper_parkour
from .hopper3d import build_hopper3d_forward
from .quadruped import build_quadruped_forward
from .pushbot import build_pushbot_push
from .go1 import build_go1_stand, build_go1_trot
from .go1_terrain import build_go1_step, build_go1_wall_stand

SCENARIOS = {
    "pushbot-push": build_pushbot_push,
    "hopper-in-place": build_hopper_in_place,
    "hopper-forward": build_hopper_forward,
    "hopper-parkour": build_hopper_parkour,
    "hopper3d-forward": build_hopper3d_forward,
    "quadruped-forward": build_quadruped_forward,
    "biped-walk": build_biped_walk,
    "go1-stand": build_go1_stand,
    "go1-trot": build_go1_trot,
    "go1-step": build_go1_step,
    "go1-wall-stand": build_go1_wall_stand,
}

__all__ = ["SCENARIOS", "Scenario", "ScenarioResult", "build_biped_walk", "build_gait", "build_hopper_forward", "build_hopper_in_place",
           "build_hopper_parkour",
           "build_hopper3d_forward",
           "build_pushbot_push", "build_quadruped_forward", "run_scenario"]
__all__ += ["AddSimulatedRobot", "SimulatedRobot"]
__all__ += ["build_go1_stand", "build_go1_trot"]
__all__ += ["build_go1_step", "build_go1_wall_stand"]
