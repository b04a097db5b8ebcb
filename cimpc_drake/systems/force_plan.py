"""ForcePlan: the low-level force controller's input contract (issue 13 §3), and its sources.

A :class:`ForcePlan` is a point-foot plan (paper §V-B) as the 1 kHz low-level loop
uses it: knots q_0 … q_H of the point-foot configuration (body CoM, Euler angles
yaw/pitch/roll, four world foot points) from ``time`` on, one model step ``h``
apart; per step k the leg forces f_k (N, world frame, the force each leg exerts
on the body: the point-foot model's u_k / h, :class:`PointFootModel` input
matrix B: +f on the body, −f on the foot) and which feet are in stance.

Between knots the plan is sampled as IDTO's interpolator does (vincekurtz/idto,
``examples/mpc_controller``): configurations piecewise linear, velocities the
knot differences, forces and stance held over a step (zero-order hold, as the
planner's step applies them, eq. 11).

Sources:

* :func:`force_plan_from_plan`: a :class:`~cimpc_drake.planning.tracking.Plan`
  of the CI-MPC tracking optimiser (knots q_{−1}, q_0, …, q_H; input and contact
  impulses) planned at ``time``;
* :func:`force_plan_from_reference` and the :class:`ReferencePlanSource`
  LeafSystem: windows of a point-foot reference sampled at fractional time (the
  reference's feed-forward, no MPC: stand tests, push tests);
* :class:`PlanToForcePlan`: a LeafSystem converting a controller's ``plan``
  output.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

__all__ = ["ForcePlan", "force_plan_from_plan", "force_plan_from_reference", "ReferencePlanSource",
           "AddReferencePlanSource", "PlanToForcePlan", "NQ", "NU", "NFEET"]

NQ, NU, NFEET = 18, 12, 4


def _finite_number(name: str, value, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}")
    x = float(value)
    if not math.isfinite(x) or (positive and x <= 0.0):
        raise ValueError(f"{name} must be a {'positive ' if positive else ''}finite number, got {value!r}")
    return x


def _array(name: str, value, shape: tuple, dtype=float) -> np.ndarray:
    try:
        a = np.array(value, dtype=dtype)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of shape {shape}, got {type(value).__name__}") from None
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    a.setflags(write=False)
    return a


class ForcePlan:
    """A point-foot plan for the low-level controller (module docstring).

    Args:
        time: simulation time of knot q_0 (s): when the plan was made, from the state then.
        h: model step between knots (s).
        q: (H + 1, 18) point-foot knots q_0 … q_H (H ≥ 1).
        forces: (H, 12) leg forces on the body (N, world), step k from q_k to q_{k+1}.
        stance: (H, 4) bool, foot i in stance during step k (legs FL, FR, RL, RR).
        normals: (H, 4, 3) unit normal (world) of the surface each stance foot is on in step k
            (None: +z, the ground, for every foot); a wall contact's points along the wall's normal.

    Values of ``q`` and ``forces`` may be non-finite (a failed solve): the controller
    checks :attr:`finite` and falls back to its safe mode; shapes, ``time`` and ``h``
    are validated here (ValueError/TypeError naming the field). Immutable (arrays
    read-only, a cheap ``__deepcopy__`` for Drake's abstract state).
    """

    __slots__ = ("time", "h", "q", "forces", "stance", "finite", "normals")

    def __init__(self, time, h, q, forces, stance, normals=None):
        t = _finite_number("time", time)
        hh = _finite_number("h", h, positive=True)
        try:
            qa = np.array(q, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"q must be an (H + 1, {NQ}) array, got {type(q).__name__}") from None
        if qa.ndim != 2 or qa.shape[1] != NQ or qa.shape[0] < 2:
            raise ValueError(f"q must have shape (H + 1, {NQ}) with H >= 1, got {qa.shape}")
        H = qa.shape[0] - 1
        qa.setflags(write=False)
        f = _array("forces", forces, (H, NU))
        st = np.asarray(stance)
        if st.dtype != bool:
            if st.shape == (H, NFEET) and np.isin(st, (0, 1)).all():
                st = st.astype(bool)
            else:
                raise ValueError(f"stance must be a boolean array of shape {(H, NFEET)}, got {st.dtype} {st.shape}")
        st = _array("stance", st, (H, NFEET), dtype=bool)
        for name, value in (("time", t), ("h", hh), ("q", qa), ("forces", f), ("stance", st),
                            ("finite", bool(np.isfinite(qa).all() and np.isfinite(f).all()))):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "normals", _normals(normals, H))

    def __setattr__(self, name, value):
        raise AttributeError("ForcePlan is immutable")

    def __deepcopy__(self, memo):
        return self

    def __copy__(self):
        return self

    def __repr__(self) -> str:
        return f"ForcePlan(time={self.time:.4f}, h={self.h}, horizon={self.horizon}, finite={self.finite})"

    @property
    def horizon(self) -> int:
        """H, the number of steps."""
        return self.forces.shape[0]

    @property
    def duration(self) -> float:
        """H h (s)."""
        return self.horizon * self.h

    def step_at(self, t: float) -> tuple[int, float]:
        """(k, α): the step containing time ``t`` and the fraction of it elapsed, clamped to
        [0, H h] (before ``time``: knot 0; after the end: the last knot, α = 1)."""
        s = (float(t) - self.time) / self.h
        if not s > 0.0:  # also NaN
            return 0, 0.0
        k = int(math.floor(s))
        if k >= self.horizon:
            return self.horizon - 1, 1.0
        return k, s - k

    def sample(self, t: float):
        """(q, v, forces, stance) at time ``t``: q piecewise linear, v = (q_{k+1} − q_k)/h,
        forces and stance of step k (zero-order hold); past the end q = q_H, v = 0."""
        k, a = self.step_at(t)
        q0, q1 = self.q[k], self.q[k + 1]
        v = (q1 - q0) / self.h
        if (float(t) - self.time) >= self.duration:
            v = np.zeros(NQ)
        return q0 + a * (q1 - q0), v, self.forces[k], self.stance[k]


def _normals(normals, H: int):
    """``normals`` validated as (H, 4, 3) unit vectors (read-only), or None (all +z)."""
    if normals is None:
        return None
    n = _array("normals", normals, (H, NFEET, 3))
    if not np.isfinite(n).all() or np.any(np.abs(np.linalg.norm(n, axis=-1) - 1.0) > 1e-6):
        raise ValueError("normals must be finite unit vectors")
    return n


# ---------------------------------------------------------------------- conversions
def _check_model(model):
    for name, n in (("nq", NQ), ("nu", NU)):
        if getattr(model, name, None) != n:
            raise ValueError(f"model must be a point-foot model (nq = {NQ}, nu = {NU}), got {name} = "
                             f"{getattr(model, name, None)!r}")
    contacts = getattr(model, "contacts", None)
    if contacts is None or len(contacts) != model.nc:
        raise ValueError("model must be a PointFootModel (its contacts name the feet)")
    return np.array([c.foot for c in contacts], dtype=int)


def _stance(model, feet, q_next, normal_forces, force_threshold, gap_tolerance) -> np.ndarray:
    """(H, 4): a foot is in stance in step k when one of its contacts carries a normal force
    above ``force_threshold`` (N) or is within ``gap_tolerance`` (m) of its surface at q_{k+1}."""
    H = normal_forces.shape[0]
    st = np.zeros((H, NFEET), dtype=bool)
    loaded = normal_forces > force_threshold
    for c, f in enumerate(feet):
        st[:, f] |= loaded[:, c]
    if gap_tolerance is not None:
        q_next = np.asarray(q_next, dtype=float)
        ok = np.flatnonzero(np.isfinite(q_next).all(axis=1))
        if len(ok):
            near = _gaps(model, feet, q_next[ok]) <= gap_tolerance  # (k, nc)
            for c, f in enumerate(feet):
                st[ok, f] |= near[:, c]
    return st


def _gaps(model, feet, q) -> np.ndarray:
    """(K, nc) gaps φ of every contact at K point-foot configurations at once (as
    ``model.evaluate(q_k).phi``: the surface's φ at the foot point minus the foot radius)."""
    p = q[:, 6:18].reshape(-1, NFEET, 3)[:, feet]  # (K, nc, 3)
    phi = np.empty(p.shape[:2])
    for c, contact in enumerate(model.contacts):
        phi[:, c] = model.terrain.surface(contact.surface).phi(p[:, c])
    return phi - model.params.foot_radius


def _stance_normals(model, feet, q_next, normal_forces, stance):
    """(H, 4, 3) the surface normal of each stance foot (+z for the others), or None when the model's
    contacts are all on horizontal ground. A foot with contacts on several surfaces takes the one with
    the largest planned normal force (ties: the smaller gap at q_{k+1})."""
    from cimpc_drake.contact.terrain import FlatGround

    terrain = model.terrain
    if all(isinstance(terrain.surface(c.surface), FlatGround) for c in model.contacts):
        return None
    H = normal_forces.shape[0]
    out = np.zeros((H, NFEET, 3))
    out[..., 2] = 1.0
    q_next = np.asarray(q_next, dtype=float)
    gaps = _gaps(model, feet, np.where(np.isfinite(q_next), q_next, 0.0))
    for k in range(H):
        if not np.isfinite(q_next[k]).all() or not stance[k].any():
            continue
        phi = gaps[k]
        pts = np.asarray(q_next[k][6:18]).reshape(4, 3)
        for f in np.nonzero(stance[k])[0]:
            cs = [c for c in range(len(feet)) if feet[c] == f]
            if not cs:
                continue
            best = max(cs, key=lambda c: (normal_forces[k, c], -phi[c]))
            n = terrain.surface(model.contacts[best].surface).normal(pts[f][None])[0]
            out[k, f] = n / np.linalg.norm(n)
    return out


def _check_thresholds(force_threshold, gap_tolerance):
    ft = _finite_number("force_threshold", force_threshold)
    if ft < 0:
        raise ValueError(f"force_threshold must be >= 0 N, got {force_threshold!r}")
    if gap_tolerance is not None:
        gt = _finite_number("gap_tolerance", gap_tolerance)
        if gt < 0:
            raise ValueError(f"gap_tolerance must be >= 0 m (or None), got {gap_tolerance!r}")
        gap_tolerance = gt
    return ft, gap_tolerance


def force_plan_from_plan(plan, time: float, h: float, model, *, force_threshold: float = 1.0,
                         gap_tolerance: float | None = 1e-3) -> ForcePlan:
    """The :class:`ForcePlan` of a tracking-optimiser ``plan`` made at ``time`` with model step ``h``.

    ``plan.q`` is (H + 2, 18): q_{−1}, q_0 (the state planned from), …, q_H; ``plan.u`` (H, 12)
    and ``plan.gamma`` (H, nc) are impulses over a step (divided by ``h`` here). Stance: a foot
    whose planned normal force exceeds ``force_threshold`` N, or which is within
    ``gap_tolerance`` m of its surface at the step's end (None: forces only). A plan holding
    non-finite numbers gives a ForcePlan with :attr:`ForcePlan.finite` False.
    """
    feet = _check_model(model)
    hh = _finite_number("h", h, positive=True)
    ft, gt = _check_thresholds(force_threshold, gap_tolerance)
    try:
        q, u, gamma = (np.asarray(getattr(plan, n), dtype=float) for n in ("q", "u", "gamma"))
    except AttributeError as exc:
        raise TypeError(f"plan must have q, u and gamma arrays (a planning Plan), got {type(plan).__name__}") from exc
    if u.ndim != 2 or u.shape[1] != NU or q.shape != (u.shape[0] + 2, NQ):
        raise ValueError(f"plan: q must be (H + 2, {NQ}) and u (H, {NU}), got {q.shape} and {u.shape}")
    if gamma.shape != (u.shape[0], len(feet)):
        raise ValueError(f"plan: gamma must be (H, nc) = {(u.shape[0], len(feet))}, got {gamma.shape}")
    knots = q[1:]
    stance = _stance(model, feet, knots[1:], gamma / hh, ft, gt)
    return ForcePlan(time, hh, knots, u / hh, stance, _stance_normals(model, feet, knots[1:], gamma / hh, stance))


def _reference_window(reference, time: float, horizon: int, h: float):
    """Knots q(time + k h), k = 0..H, of a reference at fractional time (linear between its
    knots; its knot j + 1 is the configuration at time j h), the step forces and normal forces
    of the reference step containing each model step's start."""
    hr = reference.h
    tk = time + h * np.arange(horizon + 1)
    j = 1.0 + tk / hr
    j0 = np.floor(j + 1e-9).astype(np.int64)
    a = np.clip(j - j0, 0.0, 1.0)[:, None]
    q = (1.0 - a) * reference.q_at(j0) + a * reference.q_at(j0 + 1)
    steps = np.floor(tk[:-1] / hr + 1e-9).astype(np.int64)
    u = reference.u_at(steps) / hr
    T = reference.gamma.shape[0]
    g_idx = steps % T if reference.periodic else np.minimum(steps, T - 1)
    return q, u, reference.gamma[g_idx] / hr


def force_plan_from_reference(reference, model, time: float, horizon: int, *, h: float | None = None,
                              force_threshold: float = 1.0, gap_tolerance: float | None = 1e-3) -> ForcePlan:
    """A :class:`ForcePlan` of ``horizon`` steps of ``h`` (default the reference's) from a point-foot
    ``reference`` sampled from simulation time ``time`` on (time 0 = the reference's q_0, its
    second row; periodic references wrap with their stride). Stance as :func:`force_plan_from_plan`."""
    feet = _check_model(model)
    t = _finite_number("time", time)
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
    hh = reference.h if h is None else _finite_number("h", h, positive=True)
    ft, gt = _check_thresholds(force_threshold, gap_tolerance)
    if reference.q.shape[1] != NQ or reference.u.shape[1] != NU:
        raise ValueError(f"reference: a point-foot reference has q (T + 2, {NQ}) and u (T, {NU}), got "
                         f"{reference.q.shape} and {reference.u.shape}")
    if reference.gamma.shape[1] != len(feet):
        raise ValueError(f"reference: gamma has {reference.gamma.shape[1]} contacts, the model {len(feet)}")
    q, u, normal = _reference_window(reference, t, int(horizon), hh)
    stance = _stance(model, feet, q[1:], normal, ft, gt)
    return ForcePlan(t, hh, q, u, stance, _stance_normals(model, feet, q[1:], normal, stance))


# ---------------------------------------------------------------------- systems
class ReferencePlanSource(LeafSystem):
    """Feed-forward ForcePlans from a point-foot reference (no MPC), renewed every ``period``.

    Every ``period`` s a periodic update stores :func:`force_plan_from_reference` (``horizon``
    steps of ``h``, from the update time on) in abstract state; output ``plan`` (abstract
    :class:`ForcePlan`) holds it. Stands in for the CI-MPC controller where a test or a push
    experiment wants the reference's forces as they are.
    """

    def __init__(self, reference, model, *, period: float = 0.01, horizon: int = 2, h: float | None = None,
                 start_time: float = 0.0):
        super().__init__()
        self._period = _finite_number("period", period, positive=True)
        self._start = _finite_number("start_time", start_time)
        self._args = (reference, model, int(horizon) if isinstance(horizon, (int, np.integer)) else horizon, h)
        first = force_plan_from_reference(reference, model, self._start, horizon, h=h)  # validates everything
        self._plan = self.DeclareAbstractState(AbstractValue.Make(first))
        self.plan_port = self.DeclareStateOutputPort("plan", self._plan)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self.Update)

    def Update(self, context, state) -> None:
        """The periodic update: the ForcePlan of the reference at the current time."""
        reference, model, horizon, h = self._args
        plan = force_plan_from_reference(reference, model, self._start + context.get_time(), horizon, h=h)
        state.get_mutable_abstract_state(self._plan).set_value(plan)


def AddReferencePlanSource(builder, reference, model, *, name: str = "reference_plan", **kwargs) -> ReferencePlanSource:
    """Add a :class:`ReferencePlanSource` called ``name`` to ``builder`` and return it."""
    src = builder.AddSystem(ReferencePlanSource(reference, model, **kwargs))
    src.set_name(name)
    return src


class PlanToForcePlan(LeafSystem):
    """Input ``plan`` (abstract: a planning Plan or None) → output ``force_plan`` (abstract:
    :class:`ForcePlan` or None) by :func:`force_plan_from_plan`.

    Args:
        model: the point-foot model the plan was made with.
        h: the model step (s).
        plan_time: callable plan → the simulation time it was planned at (s) (the
            controller's plan start time).
    """

    def __init__(self, model, h: float, plan_time, *, force_threshold: float = 1.0,
                 gap_tolerance: float | None = 1e-3):
        super().__init__()
        _check_model(model)
        if not callable(plan_time):
            raise TypeError("plan_time must be a callable plan -> time (s)")
        self._model, self._h, self._time = model, _finite_number("h", h, positive=True), plan_time
        self._kw = dict(zip(("force_threshold", "gap_tolerance"), _check_thresholds(force_threshold, gap_tolerance)))
        self.plan_port = self.DeclareAbstractInputPort("plan", AbstractValue.Make(None))
        self.force_plan_port = self.DeclareAbstractOutputPort(
            "force_plan", lambda: AbstractValue.Make(None), self.CalcForcePlan,
            prerequisites_of_calc={self.input_port_ticket(self.plan_port.get_index())})

    def CalcForcePlan(self, context, output) -> None:
        """The ForcePlan of the input plan (None without one)."""
        plan = self.plan_port.Eval(context) if self.plan_port.HasValue(context) else None
        output.set_value(None if plan is None else
                         force_plan_from_plan(plan, self._time(plan), self._h, self._model, **self._kw))
