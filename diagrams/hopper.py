"""Hopper scenarios: the planar hopper tracking its generated hopping references on flat ground."""

from __future__ import annotations

from .common import Scenario
from .gait import build_gait


def build_hopper_in_place(*, plant: str = "lcp", meshcat=None, config=None, substeps=None, **hooks) -> Scenario:
    """The hopper hopping in place (0.5 m hops, 0.92 s period) under CI-MPC."""
    return build_gait(robot="hopper", reference="hopper_in_place", name="hopper-in-place", plant=plant,
                      meshcat=meshcat, config=config, substeps=substeps, **hooks)


def build_hopper_forward(*, plant: str = "lcp", meshcat=None, config=None, substeps=None, **hooks) -> Scenario:
    """The hopper hopping forward (0.1 m per 0.92 s hop) under CI-MPC."""
    return build_gait(robot="hopper", reference="hopper_forward", name="hopper-forward", plant=plant,
                      meshcat=meshcat, config=config, substeps=substeps, **hooks)
