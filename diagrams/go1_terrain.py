"""The Go1 on a box step and against a wall (issue 14, paper Fig. 1 centre/right, Table V).

``go1-step``: the front feet onto a 0.1 m box step (right, then left) tracking ``go1_step``;
horizon 0.10 s (2 knots at h = 0.05 s), policy 100 Hz, the contact-height heuristic (eq. 38)
on. ``go1-wall-stand``: from the stand to standing on the hind feet with both front feet on a
vertical wall, tracking ``go1_wall_stand``; horizon 0.15 s (3 knots), policy 100 Hz.

Both reuse :func:`diagrams.go1.build_go1` (full Drake Go1 with sensors, Kalman filter and force
controller, or the point-foot LcpSimulator) through its terrain hooks: the box and the wall are
collision and visual geometry of the MultibodyPlant (drawn in Meshcat), the planner's point-foot
model is on the terrain the reference was planned on, the plant's terrain may be moved
(``offset``: the step edge or the wall face moved along x) and its friction scaled
(``friction_scale``: the plant's μ over the planned μ) for the robustness runs.
"""

from __future__ import annotations

import copy
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from .common import add_logger

__all__ = ["build_go1_terrain", "build_go1_step", "build_go1_wall_stand", "step_checks", "wall_checks",
           "FootSurfaceForces", "MOTIONS", "HORIZONS", "IMPACT_THRESHOLD"]

MOTIONS = {"step": "go1_step", "wall": "go1_wall_stand"}
#: Table V: the planning horizons in knots of h = 0.05 s (step 0.10 s, wall stand 0.15 s)
HORIZONS = {"step": 2, "wall": 3}
#: eq. 38: a contact whose normal impulse over one policy period (0.01 s) exceeds this (N·s) is
#: taken as touching down; its planned surface moves to where the foot is (5 N sustained)
IMPACT_THRESHOLD = 0.05
#: the wall stand's force-controller settings: the defaults with a stiffer yaw (150 N·m/rad, 10 N·m·s/rad
#: instead of 50, 5; measured with the true state: at 50 the body yawed to -0.38 rad after FR reached the
#: wall and the feet lost it, at 150 |yaw| < 0.02 rad) and the ground feet's forces kept in a cone of
#: 0.45 (3/4 of the planned 0.6: a hind foot carries the wall push by friction; with 0.6 RL slid back
#: and the robot fell at 0.8 of the planned μ)
WALL_FORCE_CONTROLLER = {"attitude_kp": [150.0, 150.0, 150.0], "attitude_kd": [8.0, 12.0, 10.0], "friction": 0.45}
HOLD = {"step": 2.0, "wall": 2.5}  # seconds simulated after the reference's end (default duration)
FEET = ("FL", "FR", "RL", "RR")


def _terrains(kind: str, offset: float):
    """(planned terrain, actual terrain) of the point-foot model: the step edge / wall face moved by
    ``offset`` metres along x in the actual one."""
    from cimpc_drake.robots.go1_point_foot import make_terrain
    from cimpc_drake.tasks import go1 as task

    if kind == "step":
        return (make_terrain("step", step_x=task.STEP_X, step_height=task.STEP_HEIGHT),
                make_terrain("step", step_x=task.STEP_X + offset, step_height=task.STEP_HEIGHT))
    return make_terrain("wall", wall_x=task.WALL_X), make_terrain("wall", wall_x=task.WALL_X + offset)


class FootSurfaceForces(LeafSystem):
    """Normal force (N) of each foot on each terrain surface, from the plant's ContactResults, in the
    point-foot model's contact order (``FL_ground`` .. ``RR_ground``, then ``FL_wall`` .. ``RR_wall``
    when the terrain has a wall): the surface is told by the terrain geometry's name
    (``terrain_<surface>_<k>``)."""

    def __init__(self, plant, scene_graph, surfaces=("ground",)):
        from pydrake.common.value import AbstractValue
        from pydrake.multibody.plant import ContactResults

        super().__init__()
        self._insp = scene_graph.model_inspector()
        self._feet = {plant.GetBodyByName(f"{f}_foot").index(): i for i, f in enumerate(FEET)}
        self._surfaces = tuple(surfaces)
        self._cache: dict = {}
        self.results_port = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self.DeclareVectorOutputPort("normal_forces", 4 * len(self._surfaces), self.Calc)

    def _surface(self, gid):
        if gid not in self._cache:
            name = self._insp.GetName(gid).split("::")[-1]
            self._cache[gid] = next((j for j, s in enumerate(self._surfaces) if name.startswith(f"terrain_{s}_")),
                                    None)
        return self._cache[gid]

    def Calc(self, context, output) -> None:
        """Normal force (N) of each foot on each surface, summed over its point pairs."""
        r = self.results_port.Eval(context)
        f = np.zeros(4 * len(self._surfaces))
        for i in range(r.num_point_pair_contacts()):
            info = r.point_pair_contact_info(i)
            pp = info.point_pair()
            foot = self._feet.get(info.bodyA_index(), self._feet.get(info.bodyB_index()))
            if foot is None:
                continue
            s = self._surface(pp.id_A)
            s = self._surface(pp.id_B) if s is None else s
            if s is not None:
                f[4 * s + foot] += abs(float(info.contact_force() @ pp.nhat_BA_W))
        output.SetFromVector(f)


def _allow_feet_on(surface: str):
    """A ``plant_setup`` hook: the feet collide with ``surface`` too (``add_robot_plant`` pairs each
    foot with its one contact surface, the ground, and filters the others out)."""

    def setup(builder, plant, scene_graph, mi):
        from pydrake.geometry import CollisionFilterDeclaration, GeometrySet

        insp = scene_graph.model_inspector()
        world = [g for g in plant.GetCollisionGeometriesForBody(plant.world_body())
                 if insp.GetName(g).split("::")[-1].startswith(f"terrain_{surface}_")]
        feet = [g for f in FEET for g in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(f"{f}_foot"))]
        if world and feet:
            scene_graph.collision_filter_manager().Apply(
                CollisionFilterDeclaration().AllowBetween(GeometrySet(feet), GeometrySet(world)))

    return setup


# ----------------------------------------------------------------------------------- checks
def _tail_mask(t, seconds):
    return t >= t[-1] - seconds - 1e-9


def _fall(q, qref, fall_height, nfc):
    """The no-fall part shared by both checks: body height, attitude off the reference's by < 0.5 rad,
    no trunk, hip, thigh or knee contact."""
    if not np.all(np.isfinite(q)):
        return "fell: the state is not finite"
    if q[:, 2].min() <= fall_height:
        return f"fell: body height {q[:, 2].min():.3f} m <= {fall_height:.3f} m"
    att = np.abs(q[:, 4:6] - qref[:, 4:6]).max()
    if att >= 0.5:
        return f"fell: pitch or roll {att:.2f} rad off the reference's"
    if nfc is not None and np.any(nfc > 0):
        return f"a trunk, hip, thigh or knee touched the terrain ({int(np.sum(nfc > 0))} log samples)"
    return ""


def _common_figures(res, ref, q, qref):
    fig = {"q_rms": float(np.sqrt(np.mean((q - qref) ** 2))),
           "min_body_height_m": float(q[:, 2].min()),
           "max_pitch_error_rad": float(np.abs(q[:, 4] - qref[:, 4]).max()),
           "final_feet_m": {f: q[-1, 6 + 3 * i:9 + 3 * i].round(4).tolist() for i, f in enumerate(FEET)},
           "final_foot_error_m": {f: float(np.linalg.norm(q[-1, 6 + 3 * i:9 + 3 * i] - qref[-1, 6 + 3 * i:9 + 3 * i]))
                                  for i, f in enumerate(FEET)}}
    d = res.diagnostics
    if len(d):
        from cimpc_drake.systems.cimpc_controller import diagnostic

        fig["fallbacks"] = int(diagnostic(d, "fallback").sum())
        cpu = diagnostic(d, "cpu_ms")
        fig["solve_cpu_ms_mean"] = float(cpu.mean())
        fig["solve_cpu_ms_p95"] = float(np.percentile(cpu, 95))
        fig["solve_cpu_ms_max"] = float(cpu.max())
    return fig


def step_checks(res, ref, nfc, forces, ft, *, step_x: float, step_height: float, fall_height: float,
                foot_radius: float, tail: float = 0.25):
    """Issue 14's step success: at the end (mean of the last ``tail`` s) both front feet on top of
    the box (x beyond its edge, height at the top within 2 cm, normal force > 1 N), hind feet on
    the ground (below 2 cm, loaded), no fall (:func:`_fall`). ``forces``/``ft``: per-foot normal
    forces on the ground surface (4 columns, FL FR RL RR) and their times."""
    q = res.x[:, :18]
    qref = ref.q_at(np.round(res.t / ref.h).astype(np.int64) + 1)
    fig = _common_figures(res, ref, q, qref)
    end = _tail_mask(res.t, tail)
    fend = forces[_tail_mask(ft, tail)].mean(axis=0)
    fig["final_normal_force_n"] = dict(zip(FEET, fend.round(2).tolist()))
    reason = _fall(q, qref, fall_height, nfc)
    for i, f in enumerate(FEET):
        x, z = q[end, 6 + 3 * i].mean(), q[end, 8 + 3 * i].mean()
        if reason:
            break
        if i < 2:
            if x < step_x + foot_radius or abs(z - (step_height + foot_radius)) > 0.02 or fend[i] <= 1.0:
                reason = (f"{f} foot not on the box top at the end (x {x:.3f} m, edge {step_x:.3f} m; z {z:.3f} m, "
                          f"top {step_height + foot_radius:.3f} m; force {fend[i]:.1f} N)")
        elif z > foot_radius + 0.02 or fend[i] <= 1.0:
            reason = f"{f} foot not on the ground at the end (z {z:.3f} m, force {fend[i]:.1f} N)"
    # contact durations: how long each front foot has been on the box top at the end
    on_top = (forces[:, :2] > 1.0)
    fig["front_feet_final_contact_s"] = dict(zip(FEET[:2], [float(_final_run(ft, on_top[:, k])) for k in range(2)]))
    return not reason, reason, fig


def _final_run(t, flag):
    """Length (s) of the final run of ``flag`` true (0 if false at the end)."""
    if not len(flag) or not flag[-1]:
        return 0.0
    off = np.nonzero(~flag)[0]
    first = off[-1] + 1 if len(off) else 0
    return float(t[-1] - t[first])


def wall_checks(res, ref, nfc, forces, ft, *, weight: float, fall_height: float, foot_radius: float,
                hold: float = 2.0):
    """Issue 14's wall-stand success: both front feet pushing on the wall with a normal force above
    10 % of the weight each for the last ``hold`` s (every log sample), hind feet on the ground
    (below 2 cm, loaded, at the end), no trunk or knee contact, no fall. ``forces``: 8 columns
    (FL..RR on the ground, FL..RR on the wall) and their times ``ft``."""
    q = res.x[:, :18]
    qref = ref.q_at(np.round(res.t / ref.h).astype(np.int64) + 1)
    fig = _common_figures(res, ref, q, qref)
    wall = forces[:, 4:6]
    thr = 0.1 * weight
    both = np.all(wall > thr, axis=1)
    fig["wall_force_threshold_n"] = float(thr)
    fig["both_front_feet_on_wall_final_s"] = _final_run(ft, both)
    fig["front_feet_wall_final_contact_s"] = {f: _final_run(ft, wall[:, k] > thr) for k, f in enumerate(FEET[:2])}
    tl = _tail_mask(ft, 0.25)
    fig["final_wall_force_n"] = dict(zip(FEET[:2], wall[tl].mean(axis=0).round(2).tolist()))
    fig["final_hind_ground_force_n"] = dict(zip(FEET[2:], forces[tl][:, 2:4].mean(axis=0).round(2).tolist()))
    fig["min_wall_force_last_2s_n"] = float(wall[_tail_mask(ft, hold)].min())
    reason = _fall(q, qref, fall_height, nfc)
    end = _tail_mask(res.t, 0.25)
    if not reason and fig["both_front_feet_on_wall_final_s"] < hold - 1e-6:
        reason = (f"both front feet above {thr:.1f} N on the wall only for the last "
                  f"{fig['both_front_feet_on_wall_final_s']:.2f} s (< {hold:g} s)")
    for i in (2, 3):
        z = q[end, 8 + 3 * i].mean()
        if not reason and (z > foot_radius + 0.02 or forces[tl][:, i].mean() <= 1.0):
            reason = f"{FEET[i]} foot not on the ground at the end (z {z:.3f} m)"
    return not reason, reason, fig


# ----------------------------------------------------------------------------------- builder
def build_go1_terrain(kind: str, *, plant: str = "drake", meshcat=None, substeps=None, config=None,
                      estimator: str | None = None, latency=None, offset: float = 0.0,
                      friction_scale: float = 1.0, duration: float | None = None, heuristic: bool | None = None,
                      force_controller_config=None, controller_factory=None):
    """The Go1 tracking ``go1_step`` (``kind="step"``) or ``go1_wall_stand`` (``"wall"``).

    Args:
        kind: ``"step"`` or ``"wall"``.
        plant, meshcat, substeps, estimator, latency: as :func:`diagrams.go1.build_go1`.
        config: CiMpcConfig (None: the Go1 defaults with Table V's horizon for ``kind``).
        offset: the plant's step edge / wall face moved by this many metres along x from where the
            reference was planned (|offset| ≤ 0.1).
        friction_scale: the plant's μ over the planned μ, in (0, 2].
        duration: the default run length (None: the reference plus :data:`HOLD`).
        heuristic: the contact-height heuristic of eq. 38 (None: on for the step, off for the wall).
        force_controller_config: the Go1 force controller's config (None: its defaults, for the wall stand
            with :data:`WALL_FORCE_CONTROLLER`).
        controller_factory: a baseline in place of CI-MPC (:func:`diagrams.go1.build_go1`).
    """
    from cimpc_drake.robots import get_robot
    from cimpc_drake.robots.go1_point_foot import go1_params
    from cimpc_drake.tasks import go1 as task
    from cimpc_drake.tasks import load_reference

    from .go1 import build_go1

    if kind not in MOTIONS:
        raise ValueError(f"kind must be 'step' or 'wall', got {kind!r}")
    for nm, val, lo, hi in (("offset", offset, -0.1, 0.1), ("friction_scale", friction_scale, 1e-6, 2.0),
                            ):
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val) or not lo <= val <= hi:
            raise ValueError(f"{nm} must be a number in [{lo:g}, {hi:g}], got {val!r}")
    spec = get_robot("go1_point_foot")
    if config is None:
        config = copy.deepcopy(spec.defaults.controller)
        config.horizon = HORIZONS[kind]
    use_heuristic = (kind == "step") if heuristic is None else bool(heuristic)
    if use_heuristic and kind == "wall":
        raise ValueError("heuristic: the contact-height heuristic takes the four foot forces; the wall stand has eight "
                         "contacts (use it on the step)")
    if use_heuristic and config.impact_threshold is None:
        config = copy.copy(config)
        config.impact_threshold = IMPACT_THRESHOLD
    planned, actual = _terrains(kind, float(offset))
    mu = spec.friction * float(friction_scale)
    planner_model = spec.contact_model(terrain=planned)
    plant_model = spec.contact_model(terrain=actual, friction=mu)
    ref = load_reference(MOTIONS[kind])
    if duration is None:
        duration = ref.T * ref.h + HOLD[kind]
    params = go1_params()
    r = params.params.foot_radius
    fall_height = spec.defaults.fall.height_min
    surfaces = ("ground", "wall") if kind == "wall" else ("ground",)
    if force_controller_config is None and kind == "wall" and plant == "drake":
        from cimpc_drake.systems.go1_force_controller import Go1ForceControllerConfig

        force_controller_config = Go1ForceControllerConfig(**WALL_FORCE_CONTROLLER)
    holder: dict = {}

    def setup(builder, mbp, sg, mi):
        if kind == "wall":
            _allow_feet_on("wall")(builder, mbp, sg, mi)
        fs = builder.AddSystem(FootSurfaceForces(mbp, sg, surfaces))
        fs.set_name("go1_foot_surface_forces")
        builder.Connect(mbp.get_contact_results_output_port(), fs.results_port)
        holder["log"] = add_logger(builder, fs.get_output_port(), 0.005)

    def checks(res, ref_, nfc):
        sc = holder["scenario"]
        if "log" in holder:
            L = holder["log"].FindLog(sc.extra["running_context"])
            F, ft = L.data().T, L.sample_times()
        else:  # lcp plant: the simulator's normal forces, in the model's contact order
            F, ft = res.forces, res.t
        if kind == "step":
            return step_checks(res, ref_, nfc, F[:, :4], ft, step_x=task.STEP_X + offset,
                               step_height=task.STEP_HEIGHT, fall_height=fall_height, foot_radius=r)
        return wall_checks(res, ref_, nfc, F, ft, weight=weight, fall_height=fall_height, foot_radius=r)

    weight = 9.81 * _total_mass()
    sc = build_go1(motion=MOTIONS[kind], name=f"go1-{'step' if kind == 'step' else 'wall-stand'}", plant=plant,
                   meshcat=meshcat, config=config, substeps=substeps, estimator=estimator, latency=latency,
                   duration=duration, planner_model=planner_model, plant_model=plant_model,
                   plant_terrain=actual, plant_friction=mu, plant_setup=setup, checks=checks,
                   contact_forces=use_heuristic, force_controller_config=force_controller_config,
                   controller_factory=controller_factory)
    holder["scenario"] = sc
    sc.extra["surface_force_log"] = holder.get("log")  # drake plant: FootSurfaceForces, 200 Hz
    sc.extra.update(terrain_kind=kind, offset_m=float(offset), friction_scale=float(friction_scale),
                    plant_friction=mu, heuristic=use_heuristic, horizon=config.horizon)
    return sc


def _total_mass() -> float:
    from cimpc_drake.robots import go1

    plant, _ = go1.make_go1_plant()
    return float(plant.CalcTotalMass(plant.CreateDefaultContext()))


def build_go1_step(*, plant: str = "drake", meshcat=None, substeps=None, config=None, estimator: str | None = None,
                   latency=None):
    """The Go1 puts its right, then its left front foot onto a 0.1 m box step and holds (5 s)."""
    return build_go1_terrain("step", plant=plant, meshcat=meshcat, substeps=substeps, config=config,
                             estimator=estimator, latency=latency)


def build_go1_wall_stand(*, plant: str = "drake", meshcat=None, substeps=None, config=None,
                         estimator: str | None = None, latency=None):
    """The Go1 rears up and stands on its hind feet with both front feet on a wall (4.8 s)."""
    return build_go1_terrain("wall", plant=plant, meshcat=meshcat, substeps=substeps, config=config,
                             estimator=estimator, latency=latency)
