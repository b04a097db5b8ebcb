"""hopper-parkour: the planar hopper hops up three stairs and front-flips on the top tread
(reference ``hopper_parkour``) under CI-MPC; the planner, the simulated plant (LcpSimulator
or MultibodyPlant) and the Meshcat view all see the staircase."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cimpc_drake.constants import GRAVITY
from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.robots import get_robot
from cimpc_drake.tasks.parkour import STAIR_COUNT, parkour_terrain

from .common import Scenario
from .gait import build_gait

__all__ = ["build_hopper_parkour", "parkour_success"]

STAND_WINDOW = 0.15  # s before each reference stand knot in which the foot must stand on the tread
SUPPORT = 0.5  # fraction of the robot's weight the stance must carry on average
GAP_TOL = 0.02  # m: foot above its tread within this
FLIP_PITCH_TOL = 0.5  # rad: |pitch − 2π| at the end
DEVIATION_MAX = 1.0  # rad: |pitch − reference pitch| beyond this is a fall
HEIGHT_MIN = 0.2  # m: base height above the terrain under it
IMPACT_THRESHOLD = 0.05  # N·s: the contact-height heuristic (eq. 38) re-seats the planner's ground at landings


def parkour_success(res, ref, model, *, stairs: int | None = None) -> tuple[bool, str]:
    """Landed on each stair top and completed the flip without falling.

    From the logged state and normal forces: (1) no fall: the base stays ``HEIGHT_MIN``
    above the terrain under it and within ``DEVIATION_MAX`` of the reference's pitch;
    (2) for each of the first ``stairs`` stairs (default: all) the foot stands on the tread in
    the ``STAND_WINDOW`` before the reference's stand knot: inside the tread, within
    ``GAP_TOL`` of it, carrying on average ``SUPPORT`` of the weight; (3) when the log covers
    the reference's end: the pitch ended within ``FLIP_PITCH_TOL`` of 2π, standing (as in 2)
    on the top tread over the last ``STAND_WINDOW``.
    """
    spec = get_robot("hopper")
    nq = model.nq
    q = res.x[:, :nq]
    t = res.t
    ix, iz, ip = spec.index("base_x"), spec.index("base_z"), spec.index("base_pitch")
    foot = spec.contact_index("foot")
    levels = parkour_terrain()["ground"].levels()
    surface = model.terrain["ground"]
    ground_z = surface.height(q[:, ix])
    if np.any(q[:, iz] - ground_z < HEIGHT_MIN):
        k = int(np.argmax(q[:, iz] - ground_z < HEIGHT_MIN))
        return False, f"fell: base {HEIGHT_MIN} m above the terrain at t = {t[k]:.2f} s"
    knots = np.round(t / ref.h).astype(int)
    dev = np.abs(q[:, ip] - ref.q_at(knots + 1)[:, ip])
    if np.any(dev > DEVIATION_MAX):
        k = int(np.argmax(dev > DEVIATION_MAX))
        return False, f"fell: pitch {dev[k]:.2f} rad off the reference at t = {t[k]:.2f} s"
    weight = float(model.plant.CalcTotalMass(model.context)) * GRAVITY
    fn = res.forces[:, foot] if res.forces is not None else None

    def stands(t_end: float, tread) -> str:
        a, b, z = tread
        sel = (t >= t_end - STAND_WINDOW) & (t <= t_end + 1e-9)
        if not sel.any():
            return f"no samples before t = {t_end:.2f} s"
        feet = np.array([model.contact_positions(qk)[foot] for qk in q[sel]])
        gaps = np.array([model.evaluate(qk).phi[foot] for qk in q[sel]])
        if not np.all((feet[:, 0] > a) & (feet[:, 0] < b)):
            return f"foot off the tread [{a}, {b}] (x in [{feet[:, 0].min():.3f}, {feet[:, 0].max():.3f}])"
        if np.max(gaps) > GAP_TOL:
            return f"foot {np.max(gaps):.3f} m above the tread at z = {z}"
        if fn is not None and np.mean(fn[sel]) < SUPPORT * weight:
            return f"stance carries {np.mean(fn[sel]):.1f} N < {SUPPORT} x weight"
        return ""

    ends = [int(s["first_knot"]) + int(s["T"]) for s in ref.metadata["segments"]]
    n = STAIR_COUNT if stairs is None else int(stairs)
    for k in range(n):
        t_stand = ends[k] * ref.h
        if t[-1] < t_stand:
            return False, f"the run ended before the stand on stair {k + 1} (t = {t_stand:.2f} s)"
        why = stands(t_stand, levels[k + 1])
        if why:
            return False, f"stair {k + 1}: {why}"
    if stairs is None:
        if t[-1] < ref.T * ref.h:
            return False, f"the run ended before the flip landing (t = {ref.T * ref.h:.2f} s)"
        rot = float(q[-1, ip] - q[0, ip])
        if abs(rot - 2 * math.pi) > FLIP_PITCH_TOL:
            return False, f"flip incomplete: rotation {rot:.2f} rad (2π ± {FLIP_PITCH_TOL})"
        why = stands(float(t[-1]), levels[-1])
        if why:
            return False, f"flip landing: {why}"
    return True, ""


def build_hopper_parkour(*, plant: str = "lcp", meshcat=None, config=None, substeps=None,
                         stairs: int | None = None) -> Scenario:
    """The hopper climbing three 0.25 m stairs and front-flipping on the top (~4.3 s reference).

    ``stairs``: judge only the first ``stairs`` stair landings (a short run); None: the whole task.
    Success: :func:`parkour_success`.
    """
    spec = get_robot("hopper")
    model = PlantContactModel.from_spec(spec, terrain=parkour_terrain())
    if config is None:  # the hopper's weights (the pitch weight tracks the flip) and eq. 38 at landings
        config = dataclasses.replace(spec.defaults.controller, impact_threshold=IMPACT_THRESHOLD)

    def success(res, ref):
        return parkour_success(res, ref, model, stairs=stairs)

    return build_gait(robot=spec, reference="hopper_parkour", name="hopper-parkour", plant=plant,
                      meshcat=meshcat, config=config, substeps=substeps, terrain=parkour_terrain,
                      success=success, render_box=(-0.8, 2.8, -0.2, 2.4))
