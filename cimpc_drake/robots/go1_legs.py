"""Closed-form kinematics of the Go1's four legs at once, for the 1 kHz loops (issue 13).

The same hip-thigh-calf chain as :mod:`cimpc_drake.robots.go1_kinematics` (hip about the
trunk x axis at H, thigh and calf about the hip frame's y axis, foot centre at the calf's
end), evaluated for the four legs in one numpy pass instead of a MultibodyPlant context
round trip (set positions, evaluate the poses): the foot centres in the trunk frame, their
Jacobians, and the angular velocities of the foot bodies.

:class:`Go1LegKinematics` is what :class:`~cimpc_drake.systems.legged_estimator.LeggedKalmanFilter`
takes as ``kinematics``; :meth:`Go1LegKinematics.matches` checks it against a plant (the
estimator falls back to the plant's kinematics when it does not match, e.g. a modified model).
"""

from __future__ import annotations

import math

import numpy as np

from cimpc_drake.robots import go1

__all__ = ["foot_positions", "foot_jacobians", "foot_angular_velocities", "Go1LegKinematics"]

_L1, _L2 = go1.THIGH_LENGTH, go1.CALF_LENGTH
_HIPS = np.array([go1.HIP_OFFSET[k] for k in go1.LEGS])
_LY = np.array([go1.THIGH_OFFSET[k] for k in go1.LEGS])


_HIPS_L = _HIPS.tolist()
_LY_L = _LY.tolist()


def _angles(joints):
    a = np.asarray(joints, dtype=float).reshape(4, 3)
    q1, q2, q23 = a[:, 0], a[:, 1], a[:, 1] + a[:, 2]
    return np.cos(q1), np.sin(q1), np.sin(q2), np.cos(q2), np.sin(q23), np.cos(q23)


def foot_positions(joints) -> np.ndarray:
    """(4, 3) foot centres in the trunk frame for the 12 joint angles (legs FL, FR, RL, RR,
    each hip, thigh, calf): H + R_x(q₁)(x', ±0.08, z') as :func:`~.go1_kinematics.leg_fk`
    (scalar maths: for 4 legs it is several times faster than numpy's per-call overhead)."""
    q = np.asarray(joints, dtype=float).reshape(12).tolist()
    cos, sin = math.cos, math.sin
    out = []
    for i in range(4):
        q1, q2, q3 = q[3 * i:3 * i + 3]
        c, s = cos(q1), sin(q1)
        xp = -_L1 * sin(q2) - _L2 * sin(q2 + q3)
        zp = -_L1 * cos(q2) - _L2 * cos(q2 + q3)
        h, ly = _HIPS_L[i], _LY_L[i]
        out.append((h[0] + xp, h[1] + ly * c - zp * s, h[2] + ly * s + zp * c))
    return np.array(out)


def foot_jacobians(joints) -> np.ndarray:
    """(4, 3, 3): ∂ foot (trunk frame) / ∂ (hip, thigh, calf) of each leg, as
    :func:`~.go1_kinematics.leg_jacobian`."""
    c, s, s2, c2, s23, c23 = _angles(joints)
    zp = -_L1 * c2 - _L2 * c23
    dx2, dz2 = zp, _L1 * s2 + _L2 * s23
    dx3, dz3 = -_L2 * c23, _L2 * s23
    J = np.zeros((4, 3, 3))
    J[:, 0, 1], J[:, 0, 2] = dx2, dx3
    J[:, 1, 0], J[:, 1, 1], J[:, 1, 2] = -_LY * s - zp * c, -dz2 * s, -dz3 * s
    J[:, 2, 0], J[:, 2, 1], J[:, 2, 2] = _LY * c - zp * s, dz2 * c, dz3 * c
    return J


def foot_angular_velocities(joints, rates, omega_trunk) -> np.ndarray:
    """(4, 3) angular velocities of the foot bodies in the trunk frame: the trunk's
    ``omega_trunk`` (trunk frame) + q̇₁ e_x + (q̇₂ + q̇₃) R_x(q₁) e_y (the foot is welded to
    the calf; thigh and calf turn about the same hip-frame y axis)."""
    q = np.asarray(joints, dtype=float).reshape(12).tolist()
    d = np.asarray(rates, dtype=float).reshape(12).tolist()
    wx, wy, wz = np.asarray(omega_trunk, dtype=float).reshape(3).tolist()
    out = []
    for i in range(4):
        w23 = d[3 * i + 1] + d[3 * i + 2]
        q1 = q[3 * i]
        out.append((wx + d[3 * i], wy + w23 * math.cos(q1), wz + w23 * math.sin(q1)))
    return np.array(out)


class Go1LegKinematics:
    """The estimator's leg kinematics of the Go1 in closed form (joints in the plant's
    FL, FR, RL, RR × hip, thigh, calf order)."""

    def foot_offsets(self, joints) -> np.ndarray:
        """(4, 3) foot centres in the trunk frame."""
        return foot_positions(joints)

    def foot_spin(self, joints, rates, omega_trunk) -> np.ndarray:
        """(4, 3) foot-body angular velocities in the trunk frame."""
        return foot_angular_velocities(joints, rates, omega_trunk)

    def matches(self, reference, *, samples: int = 8, tol: float = 1e-9, seed: int = 0) -> bool:
        """Whether this agrees with ``reference`` (an object with the same two methods, e.g.
        the plant's kinematics) to ``tol`` at ``samples`` random joint states within the
        Go1's limits."""
        rng = np.random.default_rng(seed)
        for _ in range(int(samples)):
            q = rng.uniform(go1.POSITION_LOWER, go1.POSITION_UPPER)
            v = rng.uniform(-10.0, 10.0, 12)
            w = rng.uniform(-3.0, 3.0, 3)
            try:
                if not (np.allclose(self.foot_offsets(q), reference.foot_offsets(q), rtol=0.0, atol=tol)
                        and np.allclose(self.foot_spin(q, v, w), reference.foot_spin(q, v, w), rtol=0.0, atol=tol)):
                    return False
            except (ValueError, IndexError):
                return False
        return True
