"""The map between the full Go1 plant state and the point-foot planning state (paper §V-B).

Full plant state x = (q, v), 37 entries (:mod:`cimpc_drake.robots.go1`): q = (trunk
quaternion w x y z, trunk origin in the world, 12 joint angles), v = (ω_W: trunk
angular velocity in the world, v_W: trunk origin velocity in the world, 12 joint
rates) — MultibodyPlant's quaternion floating-body layout.

Point-foot state x_pf = (q_pf, q̇_pf), 36 entries
(:mod:`cimpc_drake.contact.point_foot`): q_pf = (body CoM p_b, Euler angles
θ = (yaw, pitch, roll) with R = R_z R_y R_x, four foot-sphere centres in the world),
and its time derivative (the Euler *rates* θ̇, not ω: the planning model's
velocities are dq/dt).

* body: p_b = p_t + R c with c = ``com_offset`` (the composite CoM of the body part
  in the trunk frame at the stand, :func:`~cimpc_drake.robots.go1_point_foot.go1_params`),
  ṗ_b = v_t + ω × R c;
* Euler rates: ω_W = E(θ) θ̇ with E = [e_z, R_z e_y, R_z R_y e_x];
* feet (the foot sphere centres, where the point-foot model puts its feet, the foot
  body's origin in the plant): p_i = p_t + R f_i(q_leg) (:func:`leg_fk`),
  ṗ_i = v_t + ω × R f_i + R J_i(q_leg) q̇_leg (:func:`leg_jacobian`).

:func:`full_state` is the inverse (trunk from the body pose, legs by the analytic
IK, joint rates through J_i⁻¹); :func:`~cimpc_drake.robots.go1_kinematics.full_configuration`
is its configuration part. numpy only: the map runs inside a LeafSystem.
"""

from __future__ import annotations

import math

import numpy as np

from cimpc_drake.robots.go1_kinematics import leg_fk, leg_ik, leg_jacobian

__all__ = ["NX_FULL", "NX_POINT_FOOT", "quaternion_rotation", "rotation_quaternion", "euler_angles",
           "euler_rate_matrix", "point_foot_state", "full_state"]

NX_FULL = 37
NX_POINT_FOOT = 36


def _leg_constants():
    from cimpc_drake.robots import go1

    legs = ("FL", "FR", "RL", "RR")
    return np.array([go1.HIP_OFFSET[k] for k in legs]), np.array([go1.THIGH_OFFSET[k] for k in legs])


_HIPS, _LY = _leg_constants()
_HIPS_L, _LY_L = _HIPS.tolist(), _LY.tolist()


def _com_offset(com_offset) -> np.ndarray:
    if com_offset is None:
        from cimpc_drake.robots.go1_point_foot import go1_params

        com_offset = go1_params().com_offset
    c = np.asarray(com_offset, dtype=float)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ValueError(f"com_offset must be 3 finite numbers, got {com_offset!r}")
    return c


def quaternion_rotation(wxyz) -> np.ndarray:
    """Rotation matrix of a quaternion (w, x, y, z), normalised first (as the plant does)."""
    w, x, y, z = np.asarray(wxyz, dtype=float).tolist()  # Python floats: cheaper than numpy scalars
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rotation_quaternion(R) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w ≥ 0, of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    k = int(np.argmax([tr, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def euler_angles(R) -> np.ndarray:
    """θ = (yaw, pitch, roll) with R = R_z(yaw) R_y(pitch) R_x(roll), pitch in [−π/2, π/2]
    (the convention of :func:`~cimpc_drake.contact.point_foot.euler_rotation`)."""
    R = np.asarray(R, dtype=float)
    pitch = math.asin(min(1.0, max(-1.0, -R[2, 0])))
    return np.array([math.atan2(R[1, 0], R[0, 0]), pitch, math.atan2(R[2, 1], R[2, 2])])


def euler_rate_matrix(theta) -> np.ndarray:
    """E(θ) with ω_W = E(θ) θ̇ for θ = (yaw, pitch, roll), R = R_z R_y R_x."""
    a, b = float(theta[0]), float(theta[1])
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    return np.array([[0.0, -sa, ca * cb],
                     [0.0, ca, sa * cb],
                     [1.0, 0.0, -sb]])


def _check(name: str, x, n: int) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (n,):
        raise ValueError(f"{name} must have {n} entries, got shape {x.shape}")
    return x


def point_foot_state(x_full, com_offset=None) -> np.ndarray:
    """The point-foot state (36) of a full Go1 plant state (37) (module docstring).

    Non-finite input gives a non-finite output (no exception): the estimator's faults
    reach the controller, which reports them.
    """
    x = _check("x_full", x_full, NX_FULL)
    c = _com_offset(com_offset)
    out = np.empty(NX_POINT_FOOT)
    if not np.all(np.isfinite(x)) or np.linalg.norm(x[:4]) == 0.0:
        out[:] = np.nan
        return out
    q, v = x[:19], x[19:]
    R = quaternion_rotation(q[:4])
    pt, w, vt = q[4:7], v[:3], v[3:6]
    rc = R @ c
    out[0:3] = pt + rc
    th = euler_angles(R)
    out[3:6] = th
    out[18:21] = vt + _cross(w, rc)
    out[21:24] = _euler_rates(th, w) if abs(math.cos(th[1])) > 1e-9 else np.nan
    f, df = _legs(q[7:19], v[6:18])  # trunk-frame foot centres and their rates, (4, 3)
    rf = f @ R.T
    out[6:18] = (pt + rf).ravel()
    out[24:36] = (vt + _cross(w, rf) + df @ R.T).ravel()
    return out


def _cross(w, r) -> np.ndarray:
    """w × r for one 3-vector w and r (3,) or (k, 3) (np.cross's per-call overhead is ~10x this)."""
    wx, wy, wz = np.asarray(w, dtype=float).tolist()
    r = np.asarray(r, dtype=float)
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    return np.stack([wy * z - wz * y, wz * x - wx * z, wx * y - wy * x], axis=-1)


def _euler_rates(theta, w) -> np.ndarray:
    """θ̇ = E(θ)⁻¹ ω_W for :func:`euler_rate_matrix` (closed form; cos(pitch) ≠ 0)."""
    ca, sa = math.cos(theta[0]), math.sin(theta[0])
    cb, sb = math.cos(theta[1]), math.sin(theta[1])
    wx, wy, wz = np.asarray(w, dtype=float).tolist()
    roll = (ca * wx + sa * wy) / cb
    return np.array([wz + sb * roll, ca * wy - sa * wx, roll])


def _legs(joints, rates) -> tuple[np.ndarray, np.ndarray]:
    """:func:`leg_fk` and :func:`leg_jacobian` · rates of the four legs at once, (4, 3) each
    (scalar maths: for four legs cheaper than numpy's per-call overhead)."""
    from cimpc_drake.robots import go1

    a = np.asarray(joints, dtype=float).reshape(12).tolist()
    d = np.asarray(rates, dtype=float).reshape(12).tolist()
    L1, L2 = go1.THIGH_LENGTH, go1.CALF_LENGTH
    f, df = [], []
    for k in range(4):
        q1, q2, q3 = a[3 * k:3 * k + 3]
        d1, d2, d3 = d[3 * k:3 * k + 3]
        s2, c2, s23, c23 = math.sin(q2), math.cos(q2), math.sin(q2 + q3), math.cos(q2 + q3)
        c, s = math.cos(q1), math.sin(q1)
        xp = -L1 * s2 - L2 * s23
        zp = -L1 * c2 - L2 * c23
        ly = _LY_L[k]
        hx, hy, hz = _HIPS_L[k]
        f.append((hx + xp, hy + ly * c - zp * s, hz + ly * s + zp * c))
        # the leg Jacobian's rows (leg_jacobian): x' rate and the hip-frame rotation by q1
        dxp = zp * d2 - L2 * c23 * d3
        dzp = -xp * d2 + L2 * s23 * d3
        df.append((dxp, (-ly * s - zp * c) * d1 - s * dzp, (ly * c - zp * s) * d1 + c * dzp))
    return np.array(f), np.array(df)


def full_state(x_pf, com_offset=None) -> tuple[np.ndarray, bool]:
    """The full Go1 plant state (37) of a point-foot state (36): the inverse of
    :func:`point_foot_state` (legs by the analytic IK, knee bent backwards). Returns
    (x_full, reachable); joint rates of a foot at a singular leg are least-squares."""
    x = _check("x_pf", x_pf, NX_POINT_FOOT)
    if not np.all(np.isfinite(x)):
        raise ValueError("x_pf must be finite")
    c = _com_offset(com_offset)
    q, qd = x[:18], x[18:]
    from cimpc_drake.contact.point_foot import euler_rotation

    R = euler_rotation(q[3:6])
    rc = R @ c
    pt = q[:3] - rc
    w = euler_rate_matrix(q[3:6]) @ qd[3:6]
    vt = qd[:3] - np.cross(w, rc)
    joints, rates, ok = np.empty(12), np.empty(12), True
    for k in range(4):
        pf = q[6 + 3 * k:9 + 3 * k]
        ang, r = leg_ik(k, R.T @ (pf - pt))
        ok &= r
        joints[3 * k:3 * k + 3] = ang
        rf = R @ leg_fk(k, ang)
        rel = R.T @ (qd[6 + 3 * k:9 + 3 * k] - vt - np.cross(w, rf))
        rates[3 * k:3 * k + 3] = np.linalg.lstsq(leg_jacobian(k, ang), rel, rcond=None)[0]
    qf = np.concatenate([rotation_quaternion(R), pt, joints])
    return np.concatenate([qf, w, vt, rates]), bool(ok)
