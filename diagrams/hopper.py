"""Hopper scenarios: the planar hopper tracking a generated hopping reference on flat ground.

``hopper-in-place`` uses the shipped ``hopper_in_place`` reference; the same
builder runs ``hopper_forward`` once that reference is generated.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.robots import get_robot
from cimpc_drake.robots import hopper as hopper_defaults
from cimpc_drake.systems.cimpc_controller import AddCiMpcController, CiMpcConfig

from .common import AddSimulatedRobot, Scenario, add_logger

DRAKE_TIME_STEP = 1e-3  # s


def build_hopper_in_place(*, plant: str = "lcp", meshcat=None, config=None) -> Scenario:
    """The hopper hopping in place (0.5 m hops, 0.92 s period) under CI-MPC."""
    return build_hopper(plant=plant, meshcat=meshcat, config=config, reference="hopper_in_place",
                        name="hopper-in-place")


def build_hopper_forward(*, plant: str = "lcp", meshcat=None, config=None) -> Scenario:
    """The hopper hopping forward (0.1 m per 0.92 s hop) under CI-MPC."""
    return build_hopper(plant=plant, meshcat=meshcat, config=config, reference="hopper_forward",
                        name="hopper-forward")


def build_hopper(*, plant: str = "lcp", meshcat=None, config=None, reference: str = "hopper_forward",
                 substeps: int = hopper_defaults.SUBSTEPS, name: str = "hopper-forward") -> Scenario:
    """Build a hopper diagram tracking the shipped reference ``reference``.

    Args:
        plant: ``"lcp"`` (LcpSimulator at h / substeps) or ``"drake"`` (MultibodyPlant, SAP, 1 ms).
        meshcat: a Meshcat instance (None: no visualiser).
        config: :class:`~cimpc_drake.systems.cimpc_controller.CiMpcConfig` (default: the robot's).
        reference: name of a shipped reference (``cimpc reference list``).
        substeps: simulator steps per controller update (LCP plant).
    """
    from cimpc_drake.planning.motions import load_reference

    spec = get_robot("hopper")
    ref = load_reference(reference)
    if ref.robot != "hopper":
        raise ValueError(f"reference {reference!r} was made for {ref.robot!r}, not the hopper")
    cfg = config or CiMpcConfig(**hopper_defaults.CONTROLLER)
    h = ref.h
    model = PlantContactModel.from_spec(spec)
    b = DiagramBuilder()
    ctrl = AddCiMpcController(b, model, ref, cfg)
    sim_h = h / substeps
    robot = AddSimulatedRobot(b, spec, model, plant, step=sim_h, q0=ref.q[1], v0=(ref.q[1] - ref.q[0]) / h,
                              meshcat=meshcat, render_box=(-1.0, 3.0, -0.2, 1.4), drake_time_step=DRAKE_TIME_STEP)
    b.Connect(robot.state_port, ctrl.state_port)
    b.Connect(ctrl.control_port, robot.command_port)
    log_h = sim_h if plant == "lcp" else 0.005
    slog = add_logger(b, robot.state_port, log_h)
    dlog = add_logger(b, ctrl.diagnostics_port, h)
    flog = add_logger(b, robot.force_port, log_h)
    diagram = b.Build()

    def success(res):
        q = res.x[:, :4]
        if np.any(np.abs(q[:, 2]) >= 0.5):
            return False, "fell: |theta| >= 0.5 rad"
        if np.any(q[:, 1] <= 0.2):
            return False, "fell: body height <= 0.2 m"
        s = res.summary(ref, h * 1e3)
        prog, ref_prog = s["tracking"]["x_progress_m"], s["tracking"]["reference_x_progress_m"]
        if ref_prog > 0 and abs(prog - ref_prog) > 0.2 * abs(ref_prog):
            return False, f"forward progress {prog:.3f} m vs reference {ref_prog:.3f} m (> 20 % off)"
        if s["tracking"]["q_rms"] > 0.05:
            return False, f"q_rms {s['tracking']['q_rms']:.3f} > 0.05"
        return True, ""

    return Scenario(name, plant, diagram, ctrl, slog, dlog, flog, robot.visualizer, meshcat, ref, success,
                    extra={"initial_plant_state": robot.initial_state})
