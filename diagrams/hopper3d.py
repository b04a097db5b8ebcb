"""hopper3d-forward: the 3-D hopper tracking its generated forward-hopping reference on flat ground."""

from __future__ import annotations

from .common import Scenario
from .gait import build_gait


def build_hopper3d_forward(*, plant: str = "lcp", meshcat=None, config=None, substeps=None) -> Scenario:
    """The 3-D hopper hopping forward along x (0.1 m per 0.92 s hop) under CI-MPC.

    A fall is by pitch or roll (FALL of robots/hopper3d.py); forward progress within 25 %
    of the reference's; a perspective 3-D Meshcat view."""
    return build_gait(robot="hopper3d", reference="hopper3d_forward", name="hopper3d-forward", plant=plant,
                      meshcat=meshcat, config=config, substeps=substeps, progress_tol=0.25)
