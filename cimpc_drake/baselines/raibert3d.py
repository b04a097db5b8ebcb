"""Raibert's hopping controller for the 3-D hopper (paper §V-C, Table II; Raibert 1986, ch. 3).

The planar controller (:mod:`.raibert`) in both horizontal directions: the same thrust for
height (leg spring-damper plus the bottom-to-lift-off thrust F_t, per-hop apex correction), the
foot placed in flight at x_f = ẋ T_s / 2 + k_ẋ (ẋ − ẋ*) ahead and y_f = ẏ T_s / 2 + k_ẋ (ẏ − ẏ*)
aside of the body, and the attitude servo on pitch and roll with the two body torques.

For q = (x, y, z, yaw, pitch, roll, r) the foot is at p + R (0, 0, −r), R = Rz Ry Rx, so at zero
yaw its offset is (−r cos(roll) sin(pitch), r sin(roll)): the leg angles for (x_f, y_f) are
roll_d = asin(y_f / r), pitch_d = −asin(x_f / (r cos roll_d)). Yaw has no actuator and is left
alone; the body torques (about the body x and y axes) servo roll and pitch.
"""


import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from .raibert import RaibertConfig

__all__ = ["Raibert3dConfig", "Raibert3dHopperController", "AddRaibert3dHopperController", "HOPS"]

HOPS = 9  # diagnostics entry counting lift-offs


@dataclass
class Raibert3dConfig(RaibertConfig):
    """:class:`~.raibert.RaibertConfig` plus the lateral speed ẏ* (m/s) (YAML-loadable)."""

    lateral_speed: float = 0.0

    def __post_init__(self):
        lateral = self.lateral_speed
        self.lateral_speed = 0.0  # signed: the base check wants non-negative values
        super().__post_init__()
        if isinstance(lateral, bool) or not isinstance(lateral, (int, float)) or not np.isfinite(lateral):
            raise ValueError(f"lateral_speed must be a finite number, got {lateral!r}")
        self.lateral_speed = float(lateral)


class Raibert3dHopperController(LeafSystem):
    """Raibert hopping for the 3-D hopper, u = (body torque x, body torque y, leg force).

    Ports (as :class:`~cimpc_drake.systems.cimpc_controller.CiMpcController`): input ``state``
    (14) plant-style (q, v); output ``control`` (3); output ``diagnostics`` (12, CiMpcController's
    layout, plan_status always 0): [compute ms, phase, 0, 0, 0, update count, apex height of the
    last flight, state fault, cpu ms, hops, 0, 0]. The command is held between updates.
    """

    def __init__(self, config: Raibert3dConfig | None = None):
        super().__init__()
        cfg = Raibert3dConfig() if config is None else config
        if not isinstance(cfg, Raibert3dConfig):
            raise TypeError(f"config must be Raibert3dConfig, got {type(cfg).__name__}")
        self.config = cfg
        self.state_port = self.DeclareVectorInputPort("state", 14)
        # memory: [phase, touchdown t, stance duration, touchdown pitch, touchdown roll, lift-off z,
        #          apex z, thrust force, energy correction, hops, updates, last apex height]
        self._mem = self.DeclareDiscreteState(np.array([0, 0, 0.2, 0, 0, np.nan, -np.inf, 0, 0, 0, 0, 0], float))
        self._u = self.DeclareDiscreteState(3)
        self._diag = self.DeclareDiscreteState(12)
        self.h = cfg.period
        self.DeclarePeriodicDiscreteUpdateEvent(cfg.period, 0.0, self.Update)
        self.control_port = self.DeclareStateOutputPort("control", self._u)
        self.diagnostics_port = self.DeclareStateOutputPort("diagnostics", self._diag)

    def Update(self, context, discrete_state):
        """One step of the 3-D hopping state machine: new inputs (held), memory and diagnostics."""
        c0, w0 = time.thread_time(), time.perf_counter()
        cfg = self.config
        x = np.asarray(self.state_port.Eval(context), float)
        m = context.get_discrete_state(self._mem).get_value().copy()
        t = context.get_time()
        diag = np.zeros(12)
        if not np.all(np.isfinite(x)):
            discrete_state.get_mutable_vector(self._u).SetFromVector(np.zeros(3))
            diag[7] = 1.0
            discrete_state.get_mutable_vector(self._diag).SetFromVector(diag)
            return
        z, pitch, roll, r = x[2], x[4], x[5], x[6]
        xd, yd, pitch_d_, roll_d_, rd = x[7], x[8], x[11], x[12], x[13]
        phase = int(m[0])
        comp = cfg.rest_length - r
        if phase == 0:  # flight: apex tracking, touchdown when the leg is compressed
            m[6] = max(m[6], z)
            if comp > cfg.touchdown_compression:
                phase, m[1], m[3], m[4] = 1, t, pitch, roll
                if np.isfinite(m[5]):
                    m[11] = m[6] - m[5]
                    m[8] = float(np.clip(m[8] + cfg.height_gain * (cfg.hop_height - m[11]), -20.0, 20.0))
        elif phase == 1 and rd >= 0.0:  # bottom of the stance: thrust to lift-off
            phase = 2
            w = cfg.mass * cfg.gravity * (cfg.hop_height + comp) - 0.5 * cfg.k_leg * comp ** 2 + m[8]
            m[7] = max(0.0, w) / max(comp, 1e-3)
        elif phase == 2 and comp < cfg.liftoff_compression:
            phase, m[2], m[5], m[6] = 0, max(t - m[1], 0.05), z, z
            m[9] += 1
        if phase == 0:
            f = cfg.k_flight * (cfg.rest_length - r) - cfg.b_flight * rd
            lim = np.sin(cfg.max_leg_angle)
            rr = max(r, 1e-3)
            xf = xd * m[2] / 2.0 + cfg.k_speed * (xd - cfg.forward_speed)
            yf = yd * m[2] / 2.0 + cfg.k_speed * (yd - cfg.lateral_speed)
            roll_t = np.arcsin(np.clip(yf / rr, -lim, lim))
            pitch_t = -np.arcsin(np.clip(xf / (rr * np.cos(roll_t)), -lim, lim))
            tau_y = -cfg.kp_flight * (pitch - pitch_t) - cfg.kd_flight * pitch_d_
            tau_x = -cfg.kp_flight * (roll - roll_t) - cfg.kd_flight * roll_d_
        else:  # stance: sweep the leg symmetrically about the vertical (mirror of the touchdown angles)
            f = cfg.k_leg * comp - cfg.b_leg * rd + (m[7] if phase == 2 else 0.0)
            tau_y = -cfg.kp_stance * (pitch + m[3]) - cfg.kd_stance * pitch_d_
            tau_x = -cfg.kp_stance * (roll + m[4]) - cfg.kd_stance * roll_d_
        tl, fl = cfg.max_torque, cfg.max_leg_force
        u = np.array([np.clip(tau_x, -tl, tl), np.clip(tau_y, -tl, tl), np.clip(f, -fl, fl)])
        m[0] = phase
        m[10] += 1
        discrete_state.get_mutable_vector(self._mem).SetFromVector(m)
        discrete_state.get_mutable_vector(self._u).SetFromVector(u)
        cpu, wall = time.thread_time() - c0, time.perf_counter() - w0
        diag[:] = [1e3 * wall, phase, 0.0, 0.0, 0.0, m[10], m[11], 0.0, 1e3 * cpu, m[9], 0.0, 0.0]
        discrete_state.get_mutable_vector(self._diag).SetFromVector(diag)


def AddRaibert3dHopperController(builder, config: Raibert3dConfig | None = None) -> Raibert3dHopperController:
    """Add a :class:`Raibert3dHopperController`; returns it."""
    return builder.AddSystem(Raibert3dHopperController(config))
