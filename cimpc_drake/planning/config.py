"""CiMpcConfig: the settings of the CI-MPC policy (paper §IV, Table IV), as data.

Lives below the systems layer so that robot descriptions (their typed defaults,
:class:`~cimpc_drake.robots.spec.RobotDefaults`) can carry a controller
configuration without importing Drake systems; re-exported by
:mod:`cimpc_drake.systems.cimpc_controller`.
"""

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from cimpc_drake.planning.tracking import TrackingCost, TrackingOptions

__all__ = ["CiMpcConfig", "load_yaml"]



def load_yaml(schema: type, source: str):
    """An instance of the dataclass ``schema`` from a YAML file path or YAML text (pydrake's
    ``yaml_load_typed``); fields left out keep their defaults."""
    import os

    from pydrake.common.yaml import yaml_load_typed

    if "\n" not in source and os.path.isfile(source):
        return yaml_load_typed(schema=schema, filename=source)
    return yaml_load_typed(schema=schema, data=source)

@dataclass
class CiMpcConfig:
    """Controller settings (loadable from YAML with pydrake's ``yaml_load_typed``).

    Attributes:
        horizon: H, knots planned.
        iterations: Gauss-Newton iterations per update.
        kappa: central-path value of the planner's LCP solves.
        q_weights, v_weights, u_weights: diagonal tracking weights, one value per
            coordinate (nq, nq, nu).
        q_ramp_power: the configuration weights of knot t (1..H) are scaled by
            (t/H)^p — deviations early in the horizon are cheap, at its end
            they are not (0: uniform).
        terminal: multiplier of the last knot's q and v weights.
        residual_tol: constraint tolerance of the optimiser.
        input_limits: (nu,) bounds on |u| as forces/torques; the planner keeps
            its inputs inside them (penalty) and the command is clipped to them.
            None: unbounded.
        expansion: the point the time-varying LCP is expanded about (eqs. 19-21):
            ``"reference"`` (q̄, ū, γ̄, β̄: the reference's configurations, inputs and
            contact impulses, as in the paper) or ``"zero_impulses"`` (q̄ with zero
            impulses: drops ∂(Bū)/∂q and ∂(Jᵀλ̄)/∂q).
        impact_threshold: normal impulse (N·s over one period) above which a
            contact counts as an impact for the contact-height heuristic
            (eq. 38); None disables it (the reference code uses 0.02-0.1).
        friction_scale: the planner's friction margin μ_plan / μ in (0, 1]: the
            time-varying LCP's friction cone (eq. 10) uses μ_plan = friction_scale · μ,
            so planned contact forces keep away from the plant's cone (1: none).
        update_period: the policy's update period (s); None: the reference's h (one update
            per knot). A divisor h/n of h runs the policy n times per knot (Table V: 100 Hz on
            h = 0.05 s) on the reference resampled at the fractional time of each update
            (:mod:`cimpc_drake.planning.phases`).
        joint_limits: the planner's model also enforces the plant's finite joint
            position limits (frictionless unilateral constraints in the LCP, after the
            contacts): plans then never rely on a joint moving past its stop. Adds
            one complementarity pair per finite limit to every knot's LCP.
        track_error_max: (nq,) caps on the configuration tracking error the cost sees
            (issue 20, recovery from far starts): at each update the reference is shifted,
            over the whole horizon, by the part of the measured error q − q̄ beyond the cap,
            so a start 0.2 m behind chases at most the cap (the reference re-anchored
            towards the state) instead of the whole offset. inf (or None for the list):
            uncapped. The tracking of states within the caps is unchanged.
    """

    horizon: int = 10
    iterations: int = 5
    kappa: float = 2e-4
    q_weights: list[float] = field(default_factory=list)
    v_weights: list[float] = field(default_factory=list)
    u_weights: list[float] = field(default_factory=list)
    q_ramp_power: float = 0.0
    terminal: float = 1.0
    residual_tol: float = 3e-4
    impact_threshold: Optional[float] = None
    input_limits: Optional[list[float]] = None
    expansion: str = "reference"
    friction_scale: float = 1.0
    update_period: Optional[float] = None
    joint_limits: bool = False
    track_error_max: Optional[list[float]] = None

    @classmethod
    def from_yaml(cls, source: str) -> "CiMpcConfig":
        """Load from a YAML file path or YAML text (pydrake's ``yaml_load_typed``); fields
        left out keep their defaults."""
        return load_yaml(cls, source)

    def cost(self, h: float) -> TrackingCost:
        """The tracking cost for model step ``h`` (input limits as impulses, limit times h)."""
        u_max = None if self.input_limits is None else tuple(np.asarray(self.input_limits, float) * h)
        q = np.asarray(self.q_weights, float)
        if self.q_ramp_power:
            ramp = (np.arange(1, self.horizon + 1) / self.horizon) ** self.q_ramp_power
            q = ramp[:, None] * q[None, :]
        return TrackingCost(q=q, v=np.asarray(self.v_weights, float),
                            u=np.asarray(self.u_weights, float), terminal=self.terminal, u_max=u_max)

    def options(self) -> TrackingOptions:
        """The tracking options (horizon, iterations, kappa, residual tolerance)."""
        return TrackingOptions(horizon=self.horizon, iterations=self.iterations, kappa=self.kappa,
                               residual_tol=self.residual_tol)
