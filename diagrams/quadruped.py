"""quadruped-forward: the planar quadruped (A1 proportions) on its generated forward gait."""

from __future__ import annotations

from .common import Scenario
from .gait import build_gait


def build_quadruped_forward(*, plant: str = "lcp", meshcat=None, config=None, substeps=None, **hooks) -> Scenario:
    """The planar quadruped walking forward (0.185 m per 0.94 s gait cycle) under CI-MPC."""
    return build_gait(robot="quadruped", reference="quadruped_gait", name="quadruped-forward", plant=plant,
                      meshcat=meshcat, config=config, substeps=substeps, q_rms_max=0.03, **hooks)
