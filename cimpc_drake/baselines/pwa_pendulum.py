"""The pendulum between two stiff walls as a piecewise-affine (PWA) system (paper §V-B, Table I).

The MIQP baseline's model: an inverted pendulum (mass m at length l, gravity g,
torque u) linearised about upright, with a linear spring of stiffness k pushing
back when the tip passes a wall at ±d.  State x = (θ, θ̇); three modes:

    free   (|l θ| ≤ d):  θ̈ = (g/l) θ + u / (m l²)
    left   (l θ ≤ −d):   θ̈ = (g/l − k/m) θ + u / (m l²) − k d / (m l)
    right  (l θ ≥ d):    θ̈ = (g/l − k/m) θ + u / (m l²) + k d / (m l)

each discretised exactly (zero-order hold on u, matrix exponential) at dt:
x⁺ = A_i x + B_i u + c_i.  Mode i's domain is a box-bounded polytope in (x, u):
its θ interval, |θ̇| ≤ θ̇_max, |u| ≤ u_max (6 inequalities per mode).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

__all__ = ["PendulumWallsParams", "PwaPendulum", "MODE_NAMES"]

MODE_NAMES = ("free", "left", "right")


@dataclass
class PendulumWallsParams:
    """Parameters of the pendulum between walls (the issue's Table I values).

    Attributes:
        mass, length, gravity: m (kg), l (m), g (m/s²).
        stiffness: k of the walls (N/m).
        wall: d, distance of each wall from the upright tip (m).
        dt: discretisation step (s).
        theta_dot_max: |θ̇| bound (rad/s); u_max: |u| bound (N·m).
        theta_max: outer bound of the wall modes' θ interval (rad; the domains must be bounded
            for the big-M formulation).
    """

    mass: float = 1.0
    length: float = 1.0
    gravity: float = 10.0
    stiffness: float = 1e4
    wall: float = 0.1
    dt: float = 0.04
    theta_dot_max: float = 1.5
    u_max: float = 4.0
    theta_max: float = 0.3

    def __post_init__(self):
        for name in ("mass", "length", "gravity", "stiffness", "wall", "dt", "theta_dot_max", "u_max", "theta_max"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise TypeError(f"{name} must be a number, got {type(value).__name__}")
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        if self.theta_max * self.length <= self.wall:
            raise ValueError(f"theta_max must put the tip beyond the wall (l theta_max > d), got {self.theta_max!r}")


class PwaPendulum:
    """The discrete PWA map of :class:`PendulumWallsParams`: ``A[i], B[i], c[i]`` and the domains
    ``H[i] [x; u] <= h[i]`` of the modes free, left, right."""

    nx, nu, n_modes = 2, 1, 3

    def __init__(self, params: PendulumWallsParams | None = None):
        p = PendulumWallsParams() if params is None else params
        if not isinstance(p, PendulumWallsParams):
            raise TypeError(f"params must be PendulumWallsParams, got {type(p).__name__}")
        self.params = p
        m, l, g, k, d = p.mass, p.length, p.gravity, p.stiffness, p.wall
        b = 1.0 / (m * l * l)
        wall_a, wall_c = g / l - k / m, k * d / (m * l)
        continuous = [(g / l, 0.0), (wall_a, -wall_c), (wall_a, wall_c)]  # (θ̈ per θ, constant)
        self.A, self.B, self.c = [], [], []
        for a, c0 in continuous:
            # augmented [x; u; 1]: exact ZOH discretisation of x' = F x + G u + e
            M = np.zeros((4, 4))
            M[0, 1] = 1.0
            M[1, 0], M[1, 2], M[1, 3] = a, b, c0
            E = expm(M * p.dt)
            self.A.append(E[:2, :2])
            self.B.append(E[:2, 2:3])
            self.c.append(E[:2, 3])
        th_wall, th_max = d / l, p.theta_max
        intervals = [(-th_wall, th_wall), (-th_max, -th_wall), (th_wall, th_max)]
        self.H, self.h = [], []
        for lo, hi in intervals:
            # rows: θ ≤ hi, −θ ≤ −lo, θ̇ ≤ max, −θ̇ ≤ max, u ≤ max, −u ≤ max
            self.H.append(np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float))
            self.h.append(np.array([hi, -lo, p.theta_dot_max, p.theta_dot_max, p.u_max, p.u_max]))

    def mode(self, x) -> int:
        """The mode of state ``x`` by its θ alone (ties on a wall go to ``free``; outside the
        bounded domains the nearest wall mode)."""
        th = float(np.asarray(x, float)[0]) * self.params.length
        if th > self.params.wall:
            return 2
        if th < -self.params.wall:
            return 1
        return 0

    def step(self, x, u, mode: int | None = None) -> np.ndarray:
        """x⁺ of the PWA map (in ``mode``, default the mode of x)."""
        x = np.asarray(x, float).reshape(2)
        i = self.mode(x) if mode is None else int(mode)
        return self.A[i] @ x + self.B[i][:, 0] * float(u) + self.c[i]

    def in_domain(self, x, u, mode: int, tol: float = 1e-6) -> bool:
        """Whether (x, u) lies in the domain of ``mode`` (H z <= h + tol, z = (x, u))."""
        z = np.concatenate([np.asarray(x, float).reshape(2), [float(u)]])
        return bool(np.all(self.H[mode] @ z <= self.h[mode] + tol))
