"""Published reference motions (ContactImplicitMPC.jl's ``*.npz`` files) as :class:`Reference` s.

The conversion to this project's conventions (also used by
``benchmarks/reference_residuals.py``, which checks it: the converted motions
satisfy Julia's own discretisation to round-off):

* q with the robot module's ``from_julia`` (absolute link angles → relative
  joint angles; ``CONTACT_RADIUS`` added to z);
* the input impulses through the fixed matrix ``U`` with ``B U = A⁻ᵀ B_jᵀ``
  (A = ∂q/∂q_julia, generalised forces transform with its inverse transpose;
  ``B_j`` is Julia's input map);
* the normal impulses γ and friction impulses b unchanged (same contact order;
  Julia's ``friction_mapping = [1 -1]`` pairs (+x, −x) as our P rows [t, −t]).

    >>> ref = published_reference("quadruped__gait2", "/work/shared/references")  # doctest: +SKIP
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cimpc_drake.planning.reference import Reference

__all__ = ["PUBLISHED", "PublishedInfo", "published_reference", "load_published", "coordinate_jacobian",
           "input_map"]


def _julia_hopper_B(qj: np.ndarray) -> np.ndarray:
    """Julia hopper_2D ``B_func`` (nu × nq): u1 torque on θ, u2 leg force acting on the
    leg length r AND, as a reaction, on the body position (−sin θ, cos θ)."""
    th = qj[2]
    return np.array([[0.0, 0.0, 1.0, 0.0], [-math.sin(th), math.cos(th), 0.0, 1.0]])


def _relative_torques(pairs, nq: int) -> np.ndarray:
    """Julia B for torques on relative angles: row k is +1 on the child, −1 on the parent."""
    B = np.zeros((len(pairs), nq))
    for k, (parent, child) in enumerate(pairs):
        B[k, parent] = -1.0
        B[k, child] = 1.0
    return B


# Julia q (0-based): quadruped (x, z, torso, thigh1, calf1, thigh2, calf2, thigh3, calf3, thigh4, calf4)
_QUADRUPED_BJ = _relative_torques([(2, 3), (3, 4), (2, 5), (5, 6), (2, 7), (7, 8), (2, 9), (9, 10)], 11)
# flamingo (x, z, torso, thigh1, calf1, thigh2, calf2, foot1, foot2); u = (hip1, knee1, hip2, knee2, ankle1, ankle2)
_FLAMINGO_BJ = _relative_torques([(2, 3), (3, 4), (2, 5), (5, 6), (4, 7), (6, 8)], 9)


@dataclass(frozen=True)
class PublishedInfo:
    """How one published reference maps onto one of our robots."""

    robot: str  # our registry name
    julia_B: object  # callable q_julia -> (nu, nq) Julia input map
    julia_joint_damping: tuple[float, ...] = field(default=())  # μ_joint per Julia coordinate


#: the published references this module converts, by file stem
PUBLISHED: dict[str, PublishedInfo] = {
    "hopper_2D__gait_forward": PublishedInfo("hopper", _julia_hopper_B),
    "quadruped__gait2": PublishedInfo("quadruped", lambda qj: _QUADRUPED_BJ, (0.0, 0.0, 0.0) + (0.1,) * 8),
    "flamingo__gait_forward_36_4": PublishedInfo("biped", lambda qj: _FLAMINGO_BJ),
}


def _robot_module(robot: str):
    from cimpc_drake.robots import biped, hopper, quadruped

    return {"hopper": hopper, "quadruped": quadruped, "biped": biped}[robot]


def load_published(name: str, references) -> dict:
    """The .npz arrays of published reference ``name`` in directory ``references``, with
    ``psi``/``eta`` unpacked from ``z`` and ``mu`` from ``theta`` when needed."""
    path = Path(references) / f"{name}.npz"
    if not path.is_file():
        raise ValueError(f"references: no file {path}")
    with np.load(path) as f:
        data = {k: f[k] for k in f.files}
    if "psi" not in data and "z" in data:
        nq, nc, nb = data["q"].shape[1], data["gamma"].shape[1], data["b"].shape[1]
        o = nq + nc + nb  # z = [q⁺, γ, b, ψ, η, s_φ, s_ψ]
        data["psi"] = data["z"][:, o : o + nc]
        data["eta"] = data["z"][:, o + nc : o + nc + nb]
    if "mu" not in data and "theta" in data:
        data["mu"] = data["theta"][0, -2]  # θ = [q⁻, q, u, w, μ, h]
    return data


def coordinate_jacobian(module, q_julia: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """A = ∂ from_julia / ∂ q_julia at ``q_julia`` (central differences; exact for affine maps)."""
    n = q_julia.shape[0]
    A = np.zeros((n, n))
    for i in range(n):
        d = np.zeros(n)
        d[i] = eps
        A[:, i] = (np.asarray(module.from_julia(q_julia + d)) - np.asarray(module.from_julia(q_julia - d))) / (2 * eps)
    return A


def input_map(model, info: PublishedInfo, q_julia: np.ndarray, q: np.ndarray) -> np.ndarray:
    """U with u_ours = U u_julia: least squares of B U = A⁻ᵀ B_jᵀ at q[2] (B, A constant for
    the planar multibody robots)."""
    A = coordinate_jacobian(_robot_module(info.robot), q_julia[0])
    U = np.linalg.lstsq(model.evaluate(q[2]).B, np.linalg.inv(A).T @ info.julia_B(q_julia[2]).T, rcond=None)[0]
    U[np.abs(U) < 1e-9] = 0.0
    return U


def published_reference(name: str, references, *, periodic: bool = True) -> Reference:
    """Published reference ``name`` (a key of :data:`PUBLISHED`) from directory
    ``references`` as a :class:`Reference` of our robot.

    ``periodic``: give the reference a stride along ``base_x`` (q[T] − q[0]), so that it
    repeats as a gait (the published gaits are one cycle); False: held at its end.
    """
    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.robots import get_robot

    if name not in PUBLISHED:
        raise ValueError(f"name must be one of {sorted(PUBLISHED)}, got {name!r}")
    info = PUBLISHED[name]
    spec = get_robot(info.robot)
    model = PlantContactModel.from_spec(spec)
    data = load_published(name, references)
    qj = np.asarray(data["q"], dtype=float)
    q = np.array(_robot_module(info.robot).from_julia(qj), dtype=float)
    u = np.asarray(data["u"], dtype=float) @ input_map(model, info, qj, q).T
    T = u.shape[0]
    stride = None
    if periodic:
        stride = np.zeros(q.shape[1])
        ix = spec.index("base_x")
        stride[ix] = q[T, ix] - q[0, ix]
    meta = {"kind": "published", "source": name, "mu": float(data.get("mu", spec.friction))}
    return Reference(info.robot, float(data["h"]), q, u, np.asarray(data["gamma"], dtype=float),
                     np.asarray(data["b"], dtype=float), stride=stride, metadata=meta)
