"""Raibert's hopping controller for the planar hopper (paper §V-C, Table II; Raibert 1986).

The three decoupled parts, mapped onto this hopper (leg rigid with the body, an
idealised body torque, a force-controlled prismatic leg):

* **thrust (hopping height)**: the leg force is a virtual spring-damper about the rest
  length r₀ — stiff in flight, k_leg in stance — plus, from the bottom of the stance
  (ṙ ≥ 0) to lift-off, a thrust F_t. F_t is the work needed for a vertical lift-off speed
  √(2 g h*) given the spring energy at the bottom, plus a per-hop integral correction on
  the measured apex height above the lift-off height.
* **foot placement (forward speed)**: in flight the foot goes to x_f = ẋ T_s / 2 +
  k_ẋ (ẋ − ẋ*) ahead of the body (T_s: the last stance duration, the neutral point), i.e.
  the leg angle θ_d = −asin(x_f / r) (foot at x − r sin θ).
* **attitude servo**: the body torque is a PD servo of the pitch θ to θ_d in flight; in
  stance a PD on the pitch about the mirror of the touchdown angle sweeps the leg
  symmetrically (the hip servo's role when the leg is not jointed to the body).

Phases (flight → compression → thrust → flight) are detected from the leg
compression r₀ − r alone (Raibert's leg-length sensing), so the controller needs
only the ``state`` input.
"""


import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

__all__ = ["RaibertConfig", "RaibertHopperController", "AddRaibertHopperController", "PHASES"]

PHASES = ("flight", "compression", "thrust")


@dataclass
class RaibertConfig:
    """Gains and targets (loadable from YAML with pydrake's ``yaml_load_typed``).

    Attributes:
        period: controller update period (s).
        rest_length: r₀ (m); hop_height: apex height h* above the lift-off height (m);
        forward_speed: ẋ* (m/s).
        k_leg, b_leg: stance spring (N/m) and damping (N s/m) of the leg;
        k_flight, b_flight: the leg's position servo in flight.
        k_speed: foot-placement gain k_ẋ (s); max_leg_angle: |θ_d| bound (rad).
        kp_flight, kd_flight: pitch servo in flight; kp_stance, kd_stance: in stance.
        height_gain: per-hop correction of the thrust work per m of apex error (J/m).
        touchdown_compression, liftoff_compression: phase thresholds on r₀ − r (m).
        max_leg_force, max_torque: input limits (N, N m).
        mass: total mass (kg); gravity (m/s²).
    """

    period: float = 0.002
    rest_length: float = 0.5
    hop_height: float = 0.1
    forward_speed: float = 0.0
    k_leg: float = 1500.0
    b_leg: float = 5.0
    k_flight: float = 2000.0
    b_flight: float = 40.0
    k_speed: float = 0.1
    max_leg_angle: float = 0.4
    kp_flight: float = 60.0
    kd_flight: float = 8.0
    kp_stance: float = 0.0
    kd_stance: float = 2.0
    height_gain: float = 10.0
    touchdown_compression: float = 0.01
    liftoff_compression: float = 0.002
    max_leg_force: float = 400.0
    max_torque: float = 40.0
    mass: float = 3.3
    gravity: float = 9.81

    def __post_init__(self):
        for name, value in vars(self).items():
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise TypeError(f"{name} must be a number, got {type(value).__name__}")
            if not np.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
            if name not in ("forward_speed", "kp_stance") and value < 0:
                raise ValueError(f"{name} must be non-negative, got {value!r}")
        if self.period <= 0 or self.rest_length <= 0 or self.mass <= 0:
            raise ValueError("period, rest_length and mass must be positive")


class RaibertHopperController(LeafSystem):
    """Raibert hopping for the planar hopper q = (x, z, θ, r), u = (body torque, leg force).

    Ports (as :class:`~cimpc_drake.systems.cimpc_controller.CiMpcController`): input ``state``
    (8) plant-style (q, v); output ``control`` (2); output ``diagnostics`` (12, CiMpcController's
    layout, plan_status always 0): [compute ms, phase, 0, 0, 0, update count, apex height of the
    last flight, state fault, cpu ms, hops, 0, 0].
    ``hops`` counts lift-offs. The command is held between updates (no direct feedthrough).
    """

    def __init__(self, config: RaibertConfig | None = None):
        super().__init__()
        cfg = RaibertConfig() if config is None else config
        if not isinstance(cfg, RaibertConfig):
            raise TypeError(f"config must be RaibertConfig, got {type(cfg).__name__}")
        self.config = cfg
        self.state_port = self.DeclareVectorInputPort("state", 8)
        # memory: [phase, touchdown t, stance duration, touchdown pitch, lift-off z, apex z,
        #          thrust force, energy correction, hops, updates, last apex height]
        self._mem = self.DeclareDiscreteState(np.array([0, 0, 0.2, 0, np.nan, -np.inf, 0, 0, 0, 0, 0], float))
        self._u = self.DeclareDiscreteState(2)
        self._diag = self.DeclareDiscreteState(12)
        self.h = cfg.period  # update period (s)
        self.DeclarePeriodicDiscreteUpdateEvent(cfg.period, 0.0, self.Update)
        self.control_port = self.DeclareStateOutputPort("control", self._u)
        self.diagnostics_port = self.DeclareStateOutputPort("diagnostics", self._diag)

    def Update(self, context, discrete_state):
        """One step of the hopping state machine: new inputs (held), memory and diagnostics."""
        c0, w0 = time.thread_time(), time.perf_counter()
        cfg = self.config
        x = np.asarray(self.state_port.Eval(context), float)
        m = context.get_discrete_state(self._mem).get_value().copy()
        t = context.get_time()
        diag = np.zeros(12)
        if not np.all(np.isfinite(x)):
            discrete_state.get_mutable_vector(self._u).SetFromVector(np.zeros(2))
            diag[7] = 1.0
            discrete_state.get_mutable_vector(self._diag).SetFromVector(diag)
            return
        _, z, th, r, xd, zd, thd, rd = x
        phase = int(m[0])
        comp = cfg.rest_length - r
        if phase == 0:  # flight: apex tracking, touchdown when the leg is compressed
            m[5] = max(m[5], z)
            if comp > cfg.touchdown_compression:
                phase, m[1], m[3] = 1, t, th
                if np.isfinite(m[4]):  # apex of the flight that just ended, above its lift-off
                    m[10] = m[5] - m[4]
                    m[7] += cfg.height_gain * (cfg.hop_height - m[10])
                    m[7] = float(np.clip(m[7], -20.0, 20.0))
        elif phase == 1 and rd >= 0.0:  # bottom of the stance: thrust from here to lift-off
            phase = 2
            w = cfg.mass * cfg.gravity * (cfg.hop_height + comp) - 0.5 * cfg.k_leg * comp ** 2 + m[7]
            m[6] = max(0.0, w) / max(comp, 1e-3)
        elif phase == 2 and comp < cfg.liftoff_compression:
            phase, m[2], m[4], m[5] = 0, max(t - m[1], 0.05), z, z
            m[8] += 1
        if phase == 0:
            f = cfg.k_flight * (cfg.rest_length - r) - cfg.b_flight * rd
            xf = xd * m[2] / 2.0 + cfg.k_speed * (xd - cfg.forward_speed)
            th_d = -np.arcsin(np.clip(xf / max(r, 1e-3), -np.sin(cfg.max_leg_angle), np.sin(cfg.max_leg_angle)))
            tau = -cfg.kp_flight * (th - th_d) - cfg.kd_flight * thd
        else:
            f = cfg.k_leg * comp - cfg.b_leg * rd + (m[6] if phase == 2 else 0.0)
            tau = -cfg.kp_stance * (th + m[3]) - cfg.kd_stance * thd
        u = np.array([np.clip(tau, -cfg.max_torque, cfg.max_torque), np.clip(f, -cfg.max_leg_force,
                                                                              cfg.max_leg_force)])
        m[0] = phase
        m[9] += 1
        discrete_state.get_mutable_vector(self._mem).SetFromVector(m)
        discrete_state.get_mutable_vector(self._u).SetFromVector(u)
        cpu, wall = time.thread_time() - c0, time.perf_counter() - w0
        diag[:] = [1e3 * wall, phase, 0.0, 0.0, 0.0, m[9], m[10], 0.0, 1e3 * cpu, m[8], 0.0, 0.0]
        discrete_state.get_mutable_vector(self._diag).SetFromVector(diag)


def AddRaibertHopperController(builder, config: RaibertConfig | None = None) -> RaibertHopperController:
    """Add a :class:`RaibertHopperController`; returns it."""
    return builder.AddSystem(RaibertHopperController(config))
