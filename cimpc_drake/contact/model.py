"""Terms of the discrete contact dynamics (paper eqs. 4-12) evaluated on a MultibodyPlant.

A :class:`ContactModel` maps a configuration ``q`` (and optionally a velocity
``v``) to the :class:`ContactTerms` the one-step contact dynamics need::

    M(q) v_dot + C(q, v) = B(q) u + Jn(q)^T gamma + P(q)^T beta
    phi(q) >= 0,  N(q) = d phi / d q

with, per contact point ``i`` at world position ``p_i`` paired with surface ``S_i``:

* ``phi_i = S_i.phi(p_i) - radius_i`` (gap of the contact sphere),
* ``N_i = S_i.grad(p_i)^T J_i`` (exact derivative of ``phi_i``, not normalised),
* ``Jn_i = n_i^T J_i`` with the unit normal ``n_i = S_i.normal(p_i)``, so
  ``Jn_i^T gamma_i`` is the generalised force of a normal force ``gamma_i``,
* ``P`` rows ``[t1, -t1]`` (planar, d = 2) or ``[t1, -t1, t2, -t2]`` (3-D, d = 4)
  times ``J_i``, with ``(t1, t2) = S_i.tangents(p_i)``; contact-major, so
  ``beta[d*i : d*(i+1)]`` belongs to contact ``i``,

where ``J_i`` is the translational Jacobian of the sphere centre (world frame,
w.r.t. v). Every robot here has ``q_dot = v`` (joint-chain bases, no
quaternions), so Jacobians w.r.t. v are derivatives w.r.t. q;
:class:`PlantContactModel` checks this on construction.

``C`` is Drake's ``CalcBiasTerm - CalcGravityGeneralizedForces`` (Coriolis,
centripetal and gyroscopic terms minus gravity); other applied forces (joint
damping, springs) are not included. ``B`` columns are the generalised force per
unit of each input, in input order: an actuated joint's actuation-matrix
column, or for a :class:`BodyTorqueInput` the column ``J_w^T (R_WB a)``.

:class:`ContactModel` is the protocol the planners and simulators use;
:class:`PlantContactModel` implements it on a finalized double MultibodyPlant
(no SceneGraph; the terrain is analytic). pydrake is imported lazily.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from cimpc_drake.contact.points import BodyTorqueInput, ContactPoint
from cimpc_drake.contact.terrain import Surface, Terrain

__all__ = ["ContactTerms", "ContactModel", "PlantContactModel"]


@dataclass(frozen=True)
class ContactTerms:
    """Terms of the contact dynamics at one configuration (paper eqs. 4-12).

    Sizes: nq configurations (= velocities), nu inputs, nc contacts, d friction
    directions per contact. The arrays are freshly allocated by each
    ``evaluate`` call and owned by the caller.

    Attributes:
        M: (nq, nq) mass matrix.
        C: (nq,) bias ``C(q, v) v - tau_g(q)``, so ``M v_dot + C = B u + J^T lambda``.
        B: (nq, nu) input map, one column per input in input order.
        phi: (nc,) gap of each contact sphere to its surface, ``surface.phi(p) - radius``.
        N: (nc, nq) ``d phi / d q``.
        Jn: (nc, nq) unit-normal rows ``n^T J_p`` (generalised force of a unit normal force).
        P: (nc * d, nq) friction rows, per contact ``[t1, -t1]`` (d = 2) or
            ``[t1, -t1, t2, -t2]`` (d = 4), each ``t^T J_p``.
        Jp: (nc, 3, nq) translational Jacobians of the contact points (world frame).
        p: (nc, 3) contact point positions (world).
        limit_phi: (nl,) joint-limit gaps (q_i − lower or upper − q_i), when the
            model enforces joint limits (else empty).
        limit_N: (nl, nq) their gradients (±e_i rows).
    """

    M: np.ndarray
    C: np.ndarray
    B: np.ndarray
    phi: np.ndarray
    N: np.ndarray
    Jn: np.ndarray
    P: np.ndarray
    Jp: np.ndarray
    p: np.ndarray
    limit_phi: np.ndarray = field(default_factory=lambda: np.zeros(0))
    limit_N: np.ndarray | None = None


@runtime_checkable
class ContactModel(Protocol):
    """What planners and simulators need from a robot-with-terrain model.

    Implemented by :class:`PlantContactModel`; other models (e.g. a point-foot
    quadruped written by hand) implement the same attributes and methods.
    """

    nq: int
    nu: int
    nc: int
    friction_directions: int  # d per contact: 2 planar, 4 in 3-D
    friction: float

    def evaluate(self, q: np.ndarray, v: np.ndarray | None = None) -> ContactTerms:
        """Terms at configuration ``q`` and velocity ``v`` (zeros when None)."""
        ...

    def contact_positions(self, q: np.ndarray) -> np.ndarray:
        """World positions (nc, 3) of the contact points at ``q``."""
        ...


# ----------------------------------------------------------------------------- helpers
def _vector(name: str, value: Any, n: int) -> np.ndarray:
    """``value`` as a finite float vector of shape (n,), ValueError naming ``name`` otherwise."""
    try:
        x = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a vector of {n} finite numbers, got {value!r}") from None
    if x.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError(f"{name} must be finite, got {x}")
    return x


def _find(plant, kind: str, name: str, label: str):
    """The unique frame/body/joint called ``name`` in any model instance of ``plant``."""
    from pydrake.multibody.tree import ModelInstanceIndex

    has, get = {
        "frame": (plant.HasFrameNamed, plant.GetFrameByName),
        "body": (plant.HasBodyNamed, plant.GetBodyByName),
        "joint": (plant.HasJointNamed, plant.GetJointByName),
    }[kind]
    found = [
        ModelInstanceIndex(i)
        for i in range(plant.num_model_instances())
        if has(name, ModelInstanceIndex(i))
    ]
    if not found:
        raise ValueError(f"{label}: {kind} {name!r} not found in the plant")
    if len(found) > 1:
        models = ", ".join(plant.GetModelInstanceName(m) for m in found)
        raise ValueError(f"{label}: {kind} name {name!r} is ambiguous (models {models})")
    return get(name, found[0])


def _index(idx: list[int]) -> slice | np.ndarray:
    """A slice when ``idx`` is contiguous (cheaper numpy indexing), else an index array."""
    if idx == list(range(idx[0], idx[-1] + 1)):
        return slice(idx[0], idx[-1] + 1)
    return np.array(idx)


def _position_names(plant) -> tuple[str, ...]:
    """Names of all plant positions in q order (1-DoF joints: the joint name)."""
    from pydrake.multibody.tree import JointIndex

    names: dict[int, str] = {}
    for j in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(j))
        n = joint.num_positions()
        for k in range(n):
            names[joint.position_start() + k] = (
                joint.name() if n == 1 else f"{joint.name()}_{joint.position_suffix(k)}"
            )
    return tuple(names.get(i, f"q{i}") for i in range(plant.num_positions()))


def _surface_rows(surface, ps, phi, W, idx: tuple, nt: int) -> None:
    """phi[idx] and the direction rows W[idx] = [grad, normal, t1(, t2)] of ``surface`` at the
    points ``ps`` (``idx`` a tuple index of the leading axes).  For a surface with the default
    normal and tangents (``Surface.normal``, ``Surface.tangents``) the gradient is evaluated
    once and they are formed from it exactly as those methods do."""
    phi[idx] = surface.phi(ps)
    cls = type(surface)
    if cls.normal is Surface.normal and cls.tangents is Surface.tangents:
        g = surface.grad(ps)
        n = g / np.linalg.norm(g, axis=-1, keepdims=True)
        t = np.zeros(n.shape + (2,))
        t[..., 0, 0] = n[..., 2]
        t[..., 2, 0] = -n[..., 0]
        t[..., 1, 1] = 1.0
    else:
        g, n, t = surface.grad(ps), surface.normal(ps), surface.tangents(ps)
    W[idx + (0,)] = g
    W[idx + (1,)] = n
    W[idx + (slice(2, None),)] = np.swapaxes(t[..., :nt], -1, -2)


# ----------------------------------------------------------------------------- plant model
class PlantContactModel:
    """:class:`ContactModel` on a finalized double MultibodyPlant plus an analytic terrain.

    Args:
        plant: a finalized ``MultibodyPlant`` (double), e.g. from ``make_plant``; no
            SceneGraph needed. Its generalised velocities must satisfy ``q_dot = v``.
        contacts: the :class:`ContactPoint` s, in contact order. Their frames are
            looked up by name in the plant (unique across model instances).
        terrain: :class:`Terrain` holding every contact's surface.
        friction: Coulomb friction coefficient (> 0).
        inputs: in input order, names of actuated joints (str) or :class:`BodyTorqueInput`.
        planar: True for robots in the world x-z plane (d = 2 friction
            directions per contact, the in-plane tangent only), else d = 4.
        joint_limits: also report the plant's finite joint position limits as
            frictionless unilateral constraints (``limit_phi``, ``limit_N``);
            the LCP simulator then enforces them.  Off by default: the
            paper's planning problems have none.

    Attributes:
        plant, context (this model's own context; ``evaluate`` overwrites its
        state, so one model must not be used from two threads), nq, nv, nu,
        nc, friction, friction_directions, contacts, terrain, input_names,
        position_names, planar.

    Raises:
        ValueError: a contact frame, input joint or body is not in the plant, an
            input joint has no actuator, a contact's surface is not in the
            terrain, ``friction <= 0``, or the plant is unsuitable.
    """

    def __init__(
        self,
        plant,
        contacts: Sequence[ContactPoint],
        terrain: Terrain,
        friction: float,
        inputs: Sequence[str | BodyTorqueInput],
        *,
        planar: bool,
        joint_limits: bool = False,
    ):
        from pydrake.multibody.plant import MultibodyPlant
        from pydrake.multibody.tree import JacobianWrtVariable

        if not isinstance(plant, MultibodyPlant):
            raise ValueError(f"plant must be a double MultibodyPlant, got {type(plant).__name__}")
        if not plant.is_finalized():
            raise ValueError("plant must be finalized")
        if not isinstance(planar, bool):
            raise ValueError(f"planar must be a bool, got {planar!r}")
        try:
            mu = float(friction)
        except (TypeError, ValueError):
            raise ValueError(f"friction must be a positive number, got {friction!r}") from None
        if not math.isfinite(mu) or mu <= 0.0:
            raise ValueError(f"friction must be a positive number, got {friction!r}")
        if not isinstance(terrain, Terrain):
            raise ValueError(f"terrain must be a Terrain, got {type(terrain).__name__}")
        if isinstance(contacts, (str, bytes)):
            raise ValueError("contacts must be a sequence of ContactPoint")
        contacts = tuple(contacts)
        for c in contacts:
            if not isinstance(c, ContactPoint):
                raise ValueError(f"contacts must be ContactPoint objects, got {type(c).__name__}")
        seen: set[str] = set()
        for c in contacts:
            if c.name in seen:
                raise ValueError(f"contacts: duplicate contact name {c.name!r}")
            seen.add(c.name)
            if c.surface not in terrain:
                raise ValueError(
                    f"contact {c.name!r}: surface {c.surface!r} is not in the terrain "
                    f"(surfaces: {', '.join(terrain.names)})"
                )
        if isinstance(inputs, (str, bytes)):
            raise ValueError("inputs must be a sequence of joint names or BodyTorqueInput")
        inputs = tuple(inputs)
        for u in inputs:
            if not (isinstance(u, BodyTorqueInput) or (isinstance(u, str) and u)):
                raise ValueError(f"inputs: expected joint names or BodyTorqueInput, got {u!r}")
        input_names = tuple(u.name if isinstance(u, BodyTorqueInput) else u for u in inputs)
        dup = sorted({n for n in input_names if input_names.count(n) > 1})
        if dup:
            raise ValueError(f"inputs: duplicate input name(s) {', '.join(dup)}")

        nq, nv = plant.num_positions(), plant.num_velocities()
        if nq != nv:
            raise ValueError(
                f"plant must have q_dot = v (nq == nv), got nq = {nq}, nv = {nv} "
                "(quaternion floating bases are not supported)"
            )
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        # q_dot = v check at a generic configuration (catches e.g. rpy floating joints).
        q_test = 0.3 + 0.1 * np.sin(1.0 + np.arange(nq))
        plant.SetPositions(self.context, q_test)
        for i in range(nv):
            e = np.zeros(nv)
            e[i] = 1.0
            if not np.allclose(plant.MapVelocityToQDot(self.context, e), e, rtol=0.0, atol=1e-12):
                raise ValueError(
                    f"plant must have q_dot = v; velocity {i} maps to a different q_dot"
                )

        self.nq = nq
        self.nv = nv
        self.nu = len(inputs)
        self.nc = len(contacts)
        self.friction = mu
        self.planar = planar
        self.friction_directions = 2 if planar else 4
        # joint position limits as unilateral constraints: rows +e_i (lower) and −e_i (upper)
        rows, offs = [], []
        if joint_limits:
            lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
            for i in range(nq):
                if np.isfinite(lo[i]):
                    e = np.zeros(nq)
                    e[i] = 1.0
                    rows.append(e)
                    offs.append(-lo[i])
                if np.isfinite(hi[i]):
                    e = np.zeros(nq)
                    e[i] = -1.0
                    rows.append(e)
                    offs.append(hi[i])
        self._limit_N = np.array(rows).reshape(len(rows), nq)
        self._limit_off = np.array(offs, dtype=float)
        self.nl = len(rows)
        self.contacts = contacts
        self.terrain = terrain
        self.input_names = input_names
        self._inputs = inputs
        self.position_names = _position_names(plant)

        self._kV = JacobianWrtVariable.kV
        self._world = plant.world_frame()
        self._v_zero = np.zeros(nv)

        # Contacts grouped by frame: (frame, contact indices, k, offsets as a 3 x k matrix).
        frames: dict[str, list[int]] = {}
        for i, c in enumerate(contacts):
            frames.setdefault(c.frame, []).append(i)
        self._frame_groups = []
        for fname, idx in frames.items():
            frame = _find(plant, "frame", fname, f"contact {contacts[idx[0]].name!r}")
            offsets = np.array([contacts[i].offset for i in idx], dtype=float).T.copy()
            self._frame_groups.append((frame, _index(idx), len(idx), offsets))
        # Contacts grouped by surface: (surface, contact indices).
        surfaces: dict[str, list[int]] = {}
        for i, c in enumerate(contacts):
            surfaces.setdefault(c.surface, []).append(i)
        self._surface_groups = [(terrain.surface(s), _index(idx)) for s, idx in surfaces.items()]
        self._radii = np.array([c.radius for c in contacts], dtype=float)

        # Input map: constant actuation columns, q-dependent body-torque columns.
        actuators = {}
        for a in plant.GetJointActuatorIndices():
            act = plant.get_joint_actuator(a)
            actuators.setdefault(act.joint().name(), []).append(act)
        A = plant.MakeActuationMatrix() if plant.num_actuators() else np.zeros((nv, 0))
        self._B_const = np.zeros((nv, self.nu))
        self._torques = []  # (input column, body frame, body-frame axis)
        for k, u in enumerate(inputs):
            if isinstance(u, BodyTorqueInput):
                body = _find(plant, "body", u.body, f"input {u.name!r}")
                self._torques.append((k, body.body_frame(), np.array(u.axis, dtype=float)))
                continue
            _find(plant, "joint", u, f"input {u!r}")
            acts = actuators.get(u, [])
            if len(acts) != 1:
                what = "has no actuator" if not acts else "has more than one actuator"
                raise ValueError(f"input joint {u!r} {what}")
            self._B_const[:, k] = A[:, acts[0].input_start()]

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_spec(cls, spec, *, terrain: Terrain | None = None, friction: float | None = None,
                  joint_limits: bool = False):
        """Model of a robot description (``robots.RobotSpec`` or any ``PlantSpec``).

        Builds its plant with :func:`cimpc_drake.contact.plant.make_plant`;
        ``terrain`` defaults to ``spec.terrain()`` and ``friction`` to ``spec.friction``.
        """
        from cimpc_drake.contact.plant import make_plant

        plant = make_plant(spec)
        return cls(
            plant,
            spec.contacts,
            spec.terrain() if terrain is None else terrain,
            spec.friction if friction is None else friction,
            spec.inputs,
            planar=spec.planar,
            joint_limits=joint_limits,
        )

    def mechanical_energy(self, q, v) -> float:
        """Kinetic plus potential (gravity) energy of the plant at (q, v), in J."""
        plant, context = self.plant, self.context
        plant.SetPositionsAndVelocities(context, np.concatenate((_vector("q", q, self.nq), _vector("v", v, self.nv))))
        return float(plant.CalcKineticEnergy(context) + plant.CalcPotentialEnergy(context))

    def has_joint_limits(self) -> bool:
        """Whether the plant has any finite joint position limit."""
        lo, hi = self.plant.GetPositionLowerLimits(), self.plant.GetPositionUpperLimits()
        return bool(np.any(np.isfinite(lo)) or np.any(np.isfinite(hi)))

    def with_joint_limits(self) -> "PlantContactModel":
        """A model of the same plant, contacts, terrain and friction that also reports the
        plant's joint limits (``joint_limits=True``); ``self`` when it already does."""
        if self.nl or not self.has_joint_limits():
            return self
        return PlantContactModel(self.plant, self.contacts, self.terrain, self.friction, self._inputs,
                                 planar=self.planar, joint_limits=True)

    def __repr__(self) -> str:
        return (
            f"PlantContactModel(nq={self.nq}, nu={self.nu}, nc={self.nc}, "
            f"friction={self.friction}, planar={self.planar})"
        )

    # ----------------------------------------------------------------- evaluation
    def _positions(self) -> np.ndarray:
        """Contact positions (nc, 3) at the context's configuration."""
        p = np.empty((self.nc, 3))
        for frame, idx, _, offsets in self._frame_groups:
            p[idx] = self.plant.CalcPointsPositions(self.context, frame, offsets, self._world).T
        return p

    def contact_positions(self, q) -> np.ndarray:
        """World positions (nc, 3) of the contact sphere centres at ``q``."""
        q = _vector("q", q, self.nq)
        self.plant.SetPositions(self.context, q)
        return self._positions()

    def evaluate(self, q, v=None) -> ContactTerms:
        """All :class:`ContactTerms` at configuration ``q`` and velocity ``v`` (zeros when None).

        Only ``C`` depends on ``v``.
        """
        q = _vector("q", q, self.nq)
        v = self._v_zero if v is None else _vector("v", v, self.nv)
        plant, context, nq, nc = self.plant, self.context, self.nq, self.nc
        plant.SetPositionsAndVelocities(context, np.concatenate((q, v)))

        M = plant.CalcMassMatrix(context)
        C = plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)

        B = self._B_const.copy()
        for k, frame, axis in self._torques:
            Jw = plant.CalcJacobianAngularVelocity(
                context, self._kV, frame, self._world, self._world
            )
            R = frame.CalcRotationMatrixInWorld(context).matrix()
            B[:, k] = Jw.T @ (R @ axis)

        p = np.empty((nc, 3))
        Jp = np.empty((nc, 3, nq))
        for frame, idx, k, offsets in self._frame_groups:
            p[idx] = plant.CalcPointsPositions(context, frame, offsets, self._world).T
            Jp[idx] = plant.CalcJacobianTranslationalVelocity(
                context, self._kV, frame, offsets, self._world, self._world
            ).reshape(k, 3, nq)

        # Directions per contact: rows [grad, normal, t1(, t2)], then one batched product.
        nt = 1 if self.planar else 2
        W = np.empty((nc, 2 + nt, 3))
        phi = np.empty(nc)
        for surface, idx in self._surface_groups:
            _surface_rows(surface, p[idx], phi, W, (idx,), nt)
        phi -= self._radii
        R = W @ Jp  # (nc, 2 + nt, nq)
        P = np.empty((nc, 2 * nt, nq))
        P[:, 0::2] = R[:, 2:]
        P[:, 1::2] = -R[:, 2:]
        return ContactTerms(
            M=M,
            C=C,
            B=B,
            phi=phi,
            N=R[:, 0].copy(),
            Jn=R[:, 1].copy(),
            P=P.reshape(nc * 2 * nt, nq),
            Jp=Jp,
            p=p,
            limit_phi=self._limit_N @ q + self._limit_off,
            limit_N=self._limit_N.copy(),
        )

    def evaluate_many(self, qs, vs) -> list[ContactTerms]:
        """:meth:`evaluate` at each row of ``qs`` (K, nq) with the velocities ``vs`` (K, nv),
        as a list of K :class:`ContactTerms`, equal to K calls of :meth:`evaluate`.  The plant
        calls run per configuration; the terrain and the direction products once for all
        K·nc contact points (the finite-difference Jacobians of the simulator's Newton step
        evaluate 2 nq configurations at a time)."""
        qs = np.asarray(qs, dtype=float)
        vs = np.asarray(vs, dtype=float)
        nq, nc = self.nq, self.nc
        if qs.ndim != 2 or qs.shape[1] != nq or vs.shape != (qs.shape[0], self.nv):
            raise ValueError(f"qs and vs must have shapes (K, {nq}) and (K, {self.nv}), got {qs.shape}, {vs.shape}")
        if not (np.isfinite(qs).all() and np.isfinite(vs).all()):
            raise ValueError("qs and vs must be finite")
        K = qs.shape[0]
        plant, context = self.plant, self.context
        M = []  # as the plant returns them (their memory order decides the rounding of products)
        C = np.empty((K, nq))
        B = np.broadcast_to(self._B_const, (K,) + self._B_const.shape).copy()
        p = np.empty((K, nc, 3))
        Jp = np.empty((K, nc, 3, nq))
        for i in range(K):
            plant.SetPositionsAndVelocities(context, np.concatenate((qs[i], vs[i])))
            M.append(plant.CalcMassMatrix(context))
            C[i] = plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)
            for k, frame, axis in self._torques:
                Jw = plant.CalcJacobianAngularVelocity(context, self._kV, frame, self._world, self._world)
                R = frame.CalcRotationMatrixInWorld(context).matrix()
                B[i, :, k] = Jw.T @ (R @ axis)
            for frame, idx, k, offsets in self._frame_groups:
                p[i, idx] = plant.CalcPointsPositions(context, frame, offsets, self._world).T
                Jp[i, idx] = plant.CalcJacobianTranslationalVelocity(
                    context, self._kV, frame, offsets, self._world, self._world
                ).reshape(k, 3, nq)
        nt = 1 if self.planar else 2
        W = np.empty((K, nc, 2 + nt, 3))
        phi = np.empty((K, nc))
        for surface, idx in self._surface_groups:
            _surface_rows(surface, p[:, idx], phi, W, (slice(None), idx), nt)
        phi -= self._radii
        R = W @ Jp  # (K, nc, 2 + nt, nq)
        P = np.empty((K, nc, 2 * nt, nq))
        P[:, :, 0::2] = R[:, :, 2:]
        P[:, :, 1::2] = -R[:, :, 2:]
        P = P.reshape(K, nc * 2 * nt, nq)
        limit_phi = qs @ self._limit_N.T + self._limit_off
        return [ContactTerms(M=M[i], C=C[i], B=B[i], phi=phi[i], N=R[i, :, 0].copy(), Jn=R[i, :, 1].copy(),
                             P=P[i], Jp=Jp[i], p=p[i], limit_phi=limit_phi[i], limit_N=self._limit_N.copy())
                for i in range(K)]

    def bias_many(self, q, vs) -> np.ndarray:
        """The bias C of :meth:`evaluate` at one configuration ``q`` for each velocity row of
        ``vs`` (K, nv): (K, nq), equal to ``evaluate(q, vs[k]).C`` (gravity evaluated once)."""
        q = _vector("q", q, self.nq)
        vs = np.asarray(vs, dtype=float)
        if vs.ndim != 2 or vs.shape[1] != self.nv or not np.isfinite(vs).all():
            raise ValueError(f"vs must be finite with shape (K, {self.nv}), got {vs.shape}")
        plant, context = self.plant, self.context
        plant.SetPositionsAndVelocities(context, np.concatenate((q, vs[0] if len(vs) else self._v_zero)))
        g = plant.CalcGravityGeneralizedForces(context)
        out = np.empty((vs.shape[0], self.nq))
        for i in range(vs.shape[0]):
            plant.SetVelocities(context, vs[i])
            out[i] = plant.CalcBiasTerm(context) - g
        return out

    def gaps(self, q) -> np.ndarray:
        """φ of :meth:`evaluate` at ``q`` alone, (nc,): the contact positions and the surfaces'
        gaps, none of the dynamics terms (equal to ``evaluate(q).phi``)."""
        p = self.contact_positions(q)
        phi = np.empty(self.nc)
        for surface, idx in self._surface_groups:
            phi[idx] = surface.phi(p[idx])
        phi -= self._radii
        return phi
