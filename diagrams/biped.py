"""biped-walk: the planar biped (Spring Flamingo) on its generated forward walk."""

from __future__ import annotations

from .common import Scenario
from .gait import build_gait


def build_biped_walk(*, plant: str = "lcp", meshcat=None, config=None, substeps=None, **hooks) -> Scenario:
    """The planar biped walking forward (0.224 m per 1.12 s gait cycle, 0.2 m/s) under CI-MPC."""
    return build_gait(robot="biped", reference="biped_walk", name="biped-walk", plant=plant, meshcat=meshcat,
                      config=config, substeps=substeps, q_rms_max=0.03, **hooks)
