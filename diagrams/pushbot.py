"""pushbot-push: an upright reference without contact; pushes on the pole (paper §V-B).

The policy is never told about the walls' role: recovering from the larger
pushes needs the arm to push on a wall, which the planner discovers through
the complementarity constraints of its time-varying LCP.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from cimpc_drake.contact.model import PlantContactModel
import copy

from cimpc_drake.planning import Reference
from cimpc_drake.robots import get_robot
from cimpc_drake.systems.cimpc_controller import AddCiMpcController

from .common import AddPushes, AddSimulatedRobot, Scenario, add_logger, simulator_step

# pushes on the pole: generalised impulses on theta (N·m·s) at these times (s)
PUSH_TIMES = (0.4, 3.4, 6.4, 9.4)
PUSH_IMPULSES = (-2.0, 2.0, 2.2, -1.5)
DRAKE_TIME_STEP = 1e-3  # s


def build_pushbot_push(*, plant: str = "lcp", meshcat=None, config=None, push_times=PUSH_TIMES,
                       push_impulses=PUSH_IMPULSES, substeps: int | None = None, planner_contact: bool = True) -> Scenario:
    """Build the pushbot push-recovery diagram.

    Args:
        plant: ``"lcp"`` (the LcpSimulator at h / substeps) or ``"drake"``
            (MultibodyPlant, point contact, SAP, 1 ms, from the same model file).
        meshcat: a Meshcat instance for visualisation (None: no visualiser).
        config: :class:`~cimpc_drake.planning.config.CiMpcConfig` (default: the robot's
            ``spec.defaults.controller``).
        push_times, push_impulses: the disturbances (impulses on the pole angle, N·m·s).
        substeps: simulator steps per controller update (None: ``spec.defaults.substeps``).
        planner_contact: False gives the planner a model whose walls are out of
            reach (the contrast experiment: without contact in the model the
            policy cannot use the walls).
    """
    spec = get_robot("pushbot")
    defaults = spec.defaults
    cfg = config if config is not None else copy.deepcopy(defaults.controller)
    h = defaults.time_step
    ipole = spec.index("pole_pivot")
    walls = [spec.contact_index(c) for c in ("arm_end_left", "arm_end_right")]
    model = PlantContactModel.from_spec(spec)
    planner = model
    if not planner_contact:
        from cimpc_drake.contact import terrain as _terrain

        planner = PlantContactModel.from_spec(spec, terrain=_terrain.walls(-1e3, 1e3, x_range=(-1.5e3, 1.5e3), width=1.0))
    T = 50
    ref = Reference.constant("pushbot", spec.q_nominal, T, h, model.nu, model.nc, model.friction_directions)
    b = DiagramBuilder()
    ctrl = AddCiMpcController(b, planner, ref, cfg)
    sim_h = simulator_step(h, substeps, defaults.substeps)
    robot = AddSimulatedRobot(b, spec, model, plant, step=sim_h, q0=spec.q_nominal, meshcat=meshcat,
                              drake_time_step=DRAKE_TIME_STEP)
    b.Connect(robot.state_port, ctrl.state_port)
    b.Connect(ctrl.control_port, robot.command_port)
    pushes = np.zeros((len(push_times), model.nq))
    pushes[:, ipole] = push_impulses
    AddPushes(b, robot, model.nq, push_times, pushes)
    slog = add_logger(b, robot.state_port, sim_h)
    dlog = add_logger(b, ctrl.diagnostics_port, h)
    flog = add_logger(b, robot.force_port, sim_h)
    diagram = b.Build()

    def success(res):
        th = res.x[:, ipole]
        t = res.t
        if np.any(np.abs(th) > 1.2):
            return False, "the pole fell (|theta| > 1.2 rad)"
        for tp in push_times:
            after = (t > tp + 2.0) & (t < tp + 2.05)
            if after.any() and np.abs(th[after]).max() > 0.05 and tp + 2.0 < t[-1]:
                return False, f"not within 0.05 rad of upright 2 s after the push at {tp} s"
        for tp in push_times:  # the recovery from every push uses a wall
            during = (t >= tp) & (t < tp + 2.0)
            if during.any() and res.forces[during][:, walls].max() <= 1e-6:
                return False, f"the arm never touched a wall while recovering from the push at {tp} s"
        return True, ""

    return Scenario("pushbot-push", plant, diagram, ctrl, slog, dlog, flog, robot.visualizer, meshcat, ref,
                    success, extra={"push_times": push_times, "initial_plant_state": robot.initial_state},
                    spec=spec, forward_index=None)
