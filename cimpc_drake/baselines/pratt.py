"""Pratt's virtual-model-control walking state machine for the planar biped (paper §V-C, Table III;
Pratt, Chew, Torres, Dilworth, Pratt, "Virtual model control: an intuitive approach for bipedal
locomotion", IJRR 2001).

Virtual components on the torso, q = (x, z, θ) of the hip:

* a vertical spring-damper holding the hip ``height`` above the stance foot (feet weighted by
  their share of the weight) plus the weight feed-forward;
* a rotational spring-damper holding the trunk pitch θ at ``pitch``;
* a horizontal damper towards the walking speed ẋ* ("dog-track bunny").

The virtual wrench F = (F_x, F_z, M_θ) is made by the stance legs' joints through the
transpose of the stance Jacobian, τ_i = J_iᵀ F_i, J_i = ∂(x, z, θ)/∂(hip, knee, ankle) with the
foot fixed. Each leg's share F_i = α_i F (α: the weight share). The ankle torque is kept
inside the foot (centre of pressure within ``cop_margin`` of toe and heel for the leg's normal
force α_i F_z); F_x gives way first, so in single support the speed is set by foot placement.

States (one support leg ``lead``): **double support** — the weight moves from the trailing leg
to ``lead`` over ``double_support`` s (smooth ramp of α), so the trailing foot is unloaded
before it lifts; **single support** on ``lead`` — the other leg swings: its ankle follows a
lift / carry / lower profile (``clearance``) to x_f = x_hip + ẋ T/2 + k_ẋ (ẋ − ẋ*) (T: the
step period), its foot parallel to the ground (slope from the stance foot), joint PD by
analytic inverse kinematics; it keeps lowering past the nominal swing time until the foot
touches down (foot switches: the measured normal forces), which starts double support with
the swung leg as ``lead``.
"""


import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from cimpc_drake.constants import GRAVITY
from cimpc_drake.robots.biped import CALF_LENGTH, HEEL, THIGH_LENGTH, TOE

__all__ = ["PrattConfig", "PrattWalkingController", "AddPrattWalkingController", "stance_jacobian",
           "leg_ik", "ankle_position", "PHASES", "STEPS"]

PHASES = ("double_support", "single_support")
STEPS = 9  # diagnostics entry counting touchdowns (steps)
L1, L2 = THIGH_LENGTH, CALF_LENGTH


@dataclass
class PrattConfig:
    """Gains and targets (loadable from YAML with pydrake's ``yaml_load_typed``).

    Attributes:
        period: controller update period (s).
        speed: walking speed ẋ* (m/s); height: hip height above the stance ankle (m);
        pitch: trunk pitch target (rad).
        k_height, b_height: vertical spring (N/m) and damper (N s/m);
        k_pitch, b_pitch: rotational spring (N m/rad) and damper (N m s/rad);
        b_speed: horizontal damper towards ẋ* (N s/m).
        single_support, double_support: phase durations (s) (the swing's nominal time and
        the weight transfer); start_support: the first double support (s).
        clearance: swing foot lift (m); lower_speed: descent past the nominal swing (m/s).
        k_step: foot-placement speed gain k_ẋ (s); step_min, step_max: bounds of the foot
        target ahead of the hip (m).
        cop_margin: fraction of toe and heel the centre of pressure may use.
        kp_hip, kd_hip, kp_knee, kd_knee, kp_ankle, kd_ankle: swing-leg joint PD (N m/rad,
        N m s/rad; held over a period: kd dt / I well below 2 for each joint's inertia).
        touchdown_force: foot-switch threshold (N); max_torque: joint torque bound (N m).
        mass: total mass (kg); torso_mass, torso_com: trunk mass (kg) and centre above the hip (m).
    """

    period: float = 0.0032
    speed: float = 0.2
    height: float = 0.76
    pitch: float = 0.0
    k_height: float = 2000.0
    b_height: float = 200.0
    k_pitch: float = 200.0
    b_pitch: float = 15.0
    b_speed: float = 80.0
    single_support: float = 0.4
    double_support: float = 0.16
    start_support: float = 0.4
    clearance: float = 0.04
    lower_speed: float = 0.2
    k_step: float = 0.1
    step_min: float = -0.05
    step_max: float = 0.3
    cop_margin: float = 0.7
    kp_hip: float = 150.0
    kd_hip: float = 3.0
    kp_knee: float = 80.0
    kd_knee: float = 1.5
    kp_ankle: float = 5.0
    kd_ankle: float = 0.1
    touchdown_force: float = 5.0
    max_torque: float = 200.0
    mass: float = 14.2248
    torso_mass: float = 12.0
    torso_com: float = 0.2

    def __post_init__(self):
        for name, value in vars(self).items():
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise TypeError(f"{name} must be a number, got {type(value).__name__}")
            if not np.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        for name in ("period", "height", "single_support", "double_support", "mass", "max_torque"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not 0 < self.cop_margin <= 1:
            raise ValueError(f"cop_margin must be in (0, 1], got {self.cop_margin!r}")
        if self.step_min >= self.step_max:
            raise ValueError(f"step_min must be below step_max, got {self.step_min!r} >= {self.step_max!r}")
        if self.height >= L1 + L2:
            raise ValueError(f"height must be below the leg length {L1 + L2} m, got {self.height!r}")


def _down(phi):
    """Unit vector along a link at absolute angle ``phi`` (0: straight down; + moves the end to −x)."""
    return np.array([-np.sin(phi), -np.cos(phi)])


def ankle_position(q, leg: int) -> np.ndarray:
    """(x, z) of ``leg``'s ankle (0 or 1) for the plant q (9)."""
    th, hip, knee = q[2], q[3 + 3 * leg], q[4 + 3 * leg]
    p1 = th + hip
    return np.array([q[0], q[1]]) + L1 * _down(p1) + L2 * _down(p1 + knee)


def stance_jacobian(q, leg: int) -> np.ndarray:
    """J = ∂(x_hip, z_hip, θ)/∂(hip, knee, ankle) of ``leg`` with its foot fixed on the ground (3x3)."""
    th, hip, knee = q[2], q[3 + 3 * leg], q[4 + 3 * leg]
    p1 = th + hip
    p2 = p1 + knee
    c1 = -L1 * np.array([np.cos(p1), -np.sin(p1)])  # ∂hip/∂φ... as the knee / ankle turn
    c2 = -L2 * np.array([np.cos(p2), -np.sin(p2)])
    J = np.zeros((3, 3))
    J[2, :] = -1.0
    J[:2, 1] = c1
    J[:2, 2] = c1 + c2
    return J


def leg_ik(rel, foot_angle: float, pitch: float) -> np.ndarray:
    """Joint angles (hip, knee, ankle) putting the ankle at ``rel`` = ankle − hip (x, z) with the
    foot at absolute angle ``foot_angle`` and the trunk at ``pitch``; knee ≤ 0 (the robot's);
    out-of-reach targets are pulled in to 99.5 % of the leg."""
    ux, uz = -float(rel[0]), -float(rel[1])
    d = float(np.hypot(ux, uz))
    d = float(np.clip(d, abs(L1 - L2) + 1e-3, 0.995 * (L1 + L2)))
    ck = (d * d - L1 * L1 - L2 * L2) / (2 * L1 * L2)
    knee = -float(np.arccos(np.clip(ck, -1.0, 1.0)))
    p1 = np.arctan2(ux, uz) + np.arctan2(L2 * np.sin(-knee), L1 + L2 * np.cos(knee))
    p2 = p1 + knee
    return np.array([p1 - pitch, knee, foot_angle - p2])


def _smooth(s):
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


class PrattWalkingController(LeafSystem):
    """Pratt's walking state machine for the planar biped q = (x, z, θ, hip_1, knee_1, ankle_1,
    hip_2, knee_2, ankle_2), u = the 6 joint torques.

    Ports (as :class:`~cimpc_drake.systems.cimpc_controller.CiMpcController`): input ``state``
    (18) plant-style (q, v); input ``contact_forces`` (4) the normal forces of toe_1, heel_1,
    toe_2, heel_2 (N; the foot switches); output ``control`` (6); output ``diagnostics`` (12,
    CiMpcController's layout, plan_status always 0): [compute ms, phase (0 double, 1 single
    support), support leg (0/1), weight share of leg 0, 0, update count, swing progress, state
    fault, cpu ms, steps, 0, 0]. ``steps`` counts touchdowns. The command is held between
    updates (no direct feedthrough).
    """

    def __init__(self, config: PrattConfig | None = None):
        super().__init__()
        cfg = PrattConfig() if config is None else config
        if not isinstance(cfg, PrattConfig):
            raise TypeError(f"config must be PrattConfig, got {type(cfg).__name__}")
        self.config = cfg
        self.state_port = self.DeclareVectorInputPort("state", 18)
        self.contact_forces_port = self.DeclareVectorInputPort("contact_forces", 4)
        # memory: [phase, lead leg, phase start t, previous lead's weight share at the start,
        #          swing start ankle x - hip x, swing start ankle z, ground slope, steps, updates,
        #          stance foot ankle z at the swing start, swing target x rel]
        m0 = np.array([0, 1, 0, 0.5, 0, 0, 0, 0, 0, 0, 0], float)
        self._mem = self.DeclareDiscreteState(m0)
        self._u = self.DeclareDiscreteState(6)
        self._diag = self.DeclareDiscreteState(12)
        self.h = cfg.period
        self.DeclarePeriodicDiscreteUpdateEvent(cfg.period, 0.0, self.Update)
        self.control_port = self.DeclareStateOutputPort("control", self._u)
        self.diagnostics_port = self.DeclareStateOutputPort("diagnostics", self._diag)

    # ------------------------------------------------------------------ virtual model
    def _virtual_wrench(self, q, v, stance_z):
        cfg = self.config
        fz = (cfg.mass * GRAVITY + cfg.k_height * (cfg.height - (q[1] - stance_z)) - cfg.b_height * v[1])
        m = (-cfg.k_pitch * (q[2] - cfg.pitch) - cfg.b_pitch * v[2]
             - cfg.torso_mass * GRAVITY * cfg.torso_com * np.sin(q[2]))
        fx = cfg.b_speed * (cfg.speed - v[0])
        return np.array([fx, max(fz, 0.0), m])

    def _leg_torques(self, q, leg: int, share: float, F) -> np.ndarray:
        """τ = Jᵀ (share F), F_x given up so the centre of pressure stays inside the foot."""
        cfg = self.config
        J = stance_jacobian(q, leg)
        f = share * F
        fn = max(f[1], 0.0)
        lo, hi = -cfg.cop_margin * HEEL * fn, cfg.cop_margin * TOE * fn
        c = J[0, 2]
        rest = J[1, 2] * f[1] + J[2, 2] * f[2]
        ta = c * f[0] + rest
        if (ta < lo or ta > hi) and abs(c) > 1e-6:
            f[0] = (np.clip(ta, lo, hi) - rest) / c
        return J.T @ f

    def Update(self, context, discrete_state):
        """One step of the walking state machine: new torques (held), memory and diagnostics."""
        c0, w0 = time.thread_time(), time.perf_counter()
        cfg = self.config
        x = np.asarray(self.state_port.Eval(context), float)
        fc = np.asarray(self.contact_forces_port.Eval(context), float)
        m = context.get_discrete_state(self._mem).get_value().copy()
        t = context.get_time()
        diag = np.zeros(12)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(fc))):
            discrete_state.get_mutable_vector(self._u).SetFromVector(np.zeros(6))
            diag[7] = 1.0
            discrete_state.get_mutable_vector(self._diag).SetFromVector(diag)
            return
        q, v = x[:9], x[9:]
        phase, lead = int(m[0]), int(m[1])
        other = 1 - lead
        ankles = [ankle_position(q, 0), ankle_position(q, 1)]
        foot_angle = [q[2] + q[3 + 3 * i] + q[4 + 3 * i] + q[5 + 3 * i] for i in (0, 1)]
        touching = [fc[2 * i] + fc[2 * i + 1] > cfg.touchdown_force for i in (0, 1)]
        step_T = cfg.single_support + cfg.double_support

        if phase == 0:  # double support: weight from `other` to `lead`
            dur = cfg.start_support if m[7] == 0 else cfg.double_support
            s = _smooth((t - m[2]) / dur)
            if t - m[2] >= dur:  # trailing leg unloaded: lift it
                phase, m[2] = 1, t
                m[4], m[5] = ankles[other][0] - q[0], ankles[other][1]
                m[6] = foot_angle[lead]
                m[9] = ankles[lead][1]
        if phase == 0:
            share_lead = m[3] + (1.0 - m[3]) * s
            stance_z = share_lead * ankles[lead][1] + (1 - share_lead) * ankles[other][1]
            F = self._virtual_wrench(q, v, stance_z)
            tau = np.zeros(6)
            tau[3 * lead: 3 * lead + 3] = self._leg_torques(q, lead, share_lead, F)
            tau[3 * other: 3 * other + 3] = self._leg_torques(q, other, 1.0 - share_lead, F)
            progress = s
        else:
            share_lead = 1.0  # single support on `lead`, `other` swings
            sw = (t - m[2]) / cfg.single_support
            F = self._virtual_wrench(q, v, ankles[lead][1])
            tau = np.zeros(6)
            tau[3 * lead: 3 * lead + 3] = self._leg_torques(q, lead, 1.0, F)
            # foot placement: ahead of the hip by the neutral point plus the speed correction
            xt = float(np.clip(v[0] * step_T / 2 + cfg.k_step * (v[0] - cfg.speed), cfg.step_min, cfg.step_max))
            a = _smooth(sw / 0.8)
            x_rel = (1 - a) * m[4] + a * xt
            z_ground = m[9]
            if sw < 1.0:
                z_abs = z_ground + cfg.clearance * np.sin(np.pi * min(sw, 1.0)) ** 0.7
            else:
                z_abs = z_ground - cfg.lower_speed * (sw - 1.0) * cfg.single_support
            rel = np.array([x_rel, z_abs - q[1]])
            q_des = leg_ik(rel, m[6], q[2])
            js = slice(3 + 3 * other, 6 + 3 * other)
            kp = np.array([cfg.kp_hip, cfg.kp_knee, cfg.kp_ankle])
            kd = np.array([cfg.kd_hip, cfg.kd_knee, cfg.kd_ankle])
            tau[3 * other: 3 * other + 3] = kp * (q_des - q[js]) - kd * v[js]
            progress = sw
            if sw > 0.5 and touching[other]:  # touchdown: double support, weight to the swung leg
                phase, lead, m[2], m[3] = 0, other, t, 0.0
                share_lead = 0.0
                m[7] += 1
        u = np.clip(tau, -cfg.max_torque, cfg.max_torque)
        m[0], m[1] = phase, lead
        m[8] += 1
        discrete_state.get_mutable_vector(self._mem).SetFromVector(m)
        discrete_state.get_mutable_vector(self._u).SetFromVector(u)
        cpu, wall = time.thread_time() - c0, time.perf_counter() - w0
        share0 = share_lead if lead == 0 else 1.0 - share_lead
        diag[:] = [1e3 * wall, phase, lead, share0, 0.0, m[8], progress, 0.0, 1e3 * cpu, m[7], 0.0, 0.0]
        discrete_state.get_mutable_vector(self._diag).SetFromVector(diag)


def AddPrattWalkingController(builder, config: PrattConfig | None = None) -> PrattWalkingController:
    """Add a :class:`PrattWalkingController`; returns it."""
    return builder.AddSystem(PrattWalkingController(config))
