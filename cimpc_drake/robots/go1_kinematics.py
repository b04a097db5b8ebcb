"""Go1 leg kinematics: analytic hip-thigh-calf inverse kinematics, and the kinematic
feasibility + effort check of a point-foot plan on the real legs (issue 12 §3).

Leg geometry (official description, :mod:`cimpc_drake.robots.go1`): the hip joint at
H (trunk frame) turns about the trunk x axis by q₁; the thigh joint sits at
(0, ±0.08, 0) in the hip frame and turns about y by q₂; the calf joint at
(0, 0, −0.213) in the thigh frame about y by q₃; the foot centre at (0, 0, −0.213)
in the calf frame. In the hip frame before q₁ the foot is

    x' = −L₁ sin q₂ − L₂ sin(q₂ + q₃),   y' = ±0.08,   z' = −L₁ cos q₂ − L₂ cos(q₂ + q₃),

and the trunk-frame foot is H + R_x(q₁)(x', y', z'). The inverse takes the solution
with the foot below the hip (z' < 0) and the knee bent backwards (q₃ < 0, the
Go1's way).
"""

from __future__ import annotations

import math

import numpy as np

from cimpc_drake.contact.point_foot import FEET, euler_rotation
from cimpc_drake.robots import go1

__all__ = ["leg_fk", "leg_jacobian", "leg_ik", "trunk_pose", "full_configuration", "leg_feasibility"]

L1, L2 = go1.THIGH_LENGTH, go1.CALF_LENGTH


def _leg_index(leg) -> int:
    if isinstance(leg, str) and leg in FEET:
        return FEET.index(leg)
    if isinstance(leg, (int, np.integer)) and 0 <= leg < 4:
        return int(leg)
    raise ValueError(f"leg must be one of {FEET} or an index 0..3, got {leg!r}")


def leg_fk(leg, q_leg) -> np.ndarray:
    """Foot centre in the trunk frame for leg angles (hip, thigh, calf)."""
    name = FEET[_leg_index(leg)]
    q1, q2, q3 = (float(x) for x in q_leg)
    ly = go1.THIGH_OFFSET[name]
    xp = -L1 * math.sin(q2) - L2 * math.sin(q2 + q3)
    zp = -L1 * math.cos(q2) - L2 * math.cos(q2 + q3)
    c, s = math.cos(q1), math.sin(q1)
    return go1.HIP_OFFSET[name] + np.array([xp, ly * c - zp * s, ly * s + zp * c])


def leg_jacobian(leg, q_leg) -> np.ndarray:
    """∂ foot (trunk frame) / ∂ (hip, thigh, calf), (3, 3)."""
    name = FEET[_leg_index(leg)]
    q1, q2, q3 = (float(x) for x in q_leg)
    ly = go1.THIGH_OFFSET[name]
    zp = -L1 * math.cos(q2) - L2 * math.cos(q2 + q3)
    dx2, dz2 = -L1 * math.cos(q2) - L2 * math.cos(q2 + q3), L1 * math.sin(q2) + L2 * math.sin(q2 + q3)
    dx3, dz3 = -L2 * math.cos(q2 + q3), L2 * math.sin(q2 + q3)
    c, s = math.cos(q1), math.sin(q1)
    return np.array([
        [0.0, dx2, dx3],
        [-ly * s - zp * c, -dz2 * s, -dz3 * s],
        [ly * c - zp * s, dz2 * c, dz3 * c],
    ])


def leg_ik(leg, p_trunk) -> tuple[np.ndarray, bool]:
    """Leg angles (hip, thigh, calf) placing the foot centre at ``p_trunk`` (trunk frame).

    Returns (angles, reachable): ``reachable`` is False when the point is out of the
    leg's workspace (then the angles are those of the nearest stretched leg). Joint
    limits are not applied here (see :func:`leg_feasibility`).
    """
    name = FEET[_leg_index(leg)]
    p = np.asarray(p_trunk, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"p_trunk must be 3 finite numbers, got {p_trunk!r}")
    ly = go1.THIGH_OFFSET[name]
    d = p - go1.HIP_OFFSET[name]
    reachable = True
    r2 = d[1] ** 2 + d[2] ** 2 - ly ** 2
    if r2 < 0.0:
        reachable, r2 = False, 0.0
    zp = -math.sqrt(r2)
    q1 = math.atan2(d[2], d[1]) - math.atan2(zp, ly)
    q1 = (q1 + math.pi) % (2 * math.pi) - math.pi
    xp = d[0]
    D2 = xp ** 2 + zp ** 2
    c3 = (D2 - L1 ** 2 - L2 ** 2) / (2 * L1 * L2)
    if c3 > 1.0 or c3 < -1.0:
        reachable = False
        c3 = min(max(c3, -1.0), 1.0)
    q3 = -math.acos(c3)
    a, b = L1 + L2 * math.cos(q3), L2 * math.sin(q3)
    q2 = math.atan2(-xp, -zp) - math.atan2(b, a)
    return np.array([q1, q2, q3]), reachable


def trunk_pose(q_pf, com_offset) -> tuple[np.ndarray, np.ndarray]:
    """(R, p_trunk) of the trunk for a point-foot configuration (body = the CoM at ``com_offset``)."""
    R = euler_rotation(q_pf[3:6])
    return R, np.asarray(q_pf[:3], float) - R @ np.asarray(com_offset, float)


def full_configuration(q_pf, com_offset=None) -> tuple[np.ndarray, bool]:
    """The full Go1 plant's q (19: quaternion, trunk position, 12 joints) for a point-foot
    configuration: trunk from the body pose, legs by :func:`leg_ik`. Returns (q, reachable)."""
    from pydrake.math import RotationMatrix

    if com_offset is None:
        from cimpc_drake.robots.go1_point_foot import go1_params

        com_offset = go1_params().com_offset
    q_pf = np.asarray(q_pf, dtype=float)
    if q_pf.shape != (18,) or not np.all(np.isfinite(q_pf)):
        raise ValueError(f"q must be 18 finite numbers, got shape {q_pf.shape}")
    R, pt = trunk_pose(q_pf, com_offset)
    quat = RotationMatrix(R).ToQuaternion().wxyz()
    joints, ok = [], True
    for k in range(4):
        ang, r = leg_ik(k, R.T @ (q_pf[6 + 3 * k:9 + 3 * k] - pt))
        joints.append(ang)
        ok &= r
    return np.concatenate([quat, pt, np.concatenate(joints)]), bool(ok)


def leg_feasibility(q, u, h: float, com_offset=None, *, limit_margin: float = 0.0) -> dict:
    """Kinematic feasibility and effort of a point-foot plan on the Go1's legs.

    At every knot: each foot reachable with the knee bent backwards and every joint
    within its position limits; for every step t, the joint torques τ = J_legᵀ f of
    the leg force on the foot, f = −u_t/h in the trunk frame (the leg pushes the foot
    with −u and the body with +u), at the leg configuration of q_{t+2}, within the
    effort limits.

    Returns ``{"reachable": bool, "within_limits": bool, "max_limit_violation_rad",
    "max_effort_ratio": max |τ| / τ_max, "worst_knot", "worst_effort_step", "feasible"}``.
    """
    if com_offset is None:
        from cimpc_drake.robots.go1_point_foot import go1_params

        com_offset = go1_params().com_offset
    q = np.asarray(q, dtype=float)
    u = np.asarray(u, dtype=float)
    if q.ndim != 2 or q.shape[1] != 18 or u.ndim != 2 or u.shape[1] != 12 or u.shape[0] != q.shape[0] - 2:
        raise ValueError(f"q must be (T + 2, 18) and u (T, 12), got {q.shape} and {u.shape}")
    lo, hi = go1.POSITION_LOWER + limit_margin, go1.POSITION_UPPER - limit_margin
    reach, viol, worst_knot = True, 0.0, 0
    angles = np.empty((q.shape[0], 12))
    for t in range(q.shape[0]):
        R, pt = trunk_pose(q[t], com_offset)
        for k in range(4):
            ang, ok = leg_ik(k, R.T @ (q[t, 6 + 3 * k:9 + 3 * k] - pt))
            reach &= ok
            angles[t, 3 * k:3 * k + 3] = ang
        v = float(np.max(np.maximum(lo - angles[t], 0.0) + np.maximum(angles[t] - hi, 0.0)))
        if v > viol:
            viol, worst_knot = v, t
    ratio, worst_step = 0.0, 0
    for t in range(u.shape[0]):
        R, _ = trunk_pose(q[t + 2], com_offset)
        for k in range(4):
            J = leg_jacobian(k, angles[t + 2, 3 * k:3 * k + 3])
            f = -R.T @ u[t, 3 * k:3 * k + 3] / h
            tau = J.T @ f
            r = float(np.max(np.abs(tau) / go1.EFFORT_LIMITS[3 * k:3 * k + 3]))
            if r > ratio:
                ratio, worst_step = r, t
    return {"reachable": bool(reach), "within_limits": viol <= 1e-9, "max_limit_violation_rad": viol,
            "worst_knot": worst_knot, "max_effort_ratio": ratio, "worst_effort_step": worst_step,
            "feasible": bool(reach and viol <= 1e-9 and ratio <= 1.0)}
