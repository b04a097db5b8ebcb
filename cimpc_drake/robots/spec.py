"""The robot description type: a model file plus contact points, inputs and typed defaults."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from cimpc_drake.contact.points import BodyTorqueInput, ContactPoint
from cimpc_drake.contact.terrain import Terrain
from cimpc_drake.planning.config import CiMpcConfig
from cimpc_drake.resources import model_path

__all__ = ["FallCriterion", "RobotDefaults", "RobotSpec"]


def _positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return v


@dataclass(frozen=True)
class FallCriterion:
    """What counts as a fall in a scenario.  Coordinates are position names of the robot.

    Judged against a reference (``diagrams.gait.fall_check`` with a reference): the
    ``height`` coordinate more than ``height_drop`` (m) below the reference's at the same
    time, or an ``attitude`` coordinate ``attitude_max`` (rad) or more away from the
    reference's at the same time; with an absolute safety net, the height at or below
    min(``height_min``, half the reference's lowest height), so crouched starts and flips
    are judged fairly.  Without a reference: the height at or below ``height_min``, or an
    attitude coordinate ``attitude_max`` or more away from its value in ``q_nominal``.
    ``height_drop`` None: the nominal height minus ``height_min``.
    """

    height_min: float
    attitude_max: float = 0.5
    height: str = "base_z"
    attitude: tuple[str, ...] = ("base_pitch",)
    height_drop: float | None = None

    def __post_init__(self):
        try:
            z = float(self.height_min)
        except (TypeError, ValueError):
            raise ValueError(f"fall.height_min must be a number, got {self.height_min!r}") from None
        object.__setattr__(self, "height_min", z)
        object.__setattr__(self, "attitude_max", _positive("fall.attitude_max", self.attitude_max))
        if not isinstance(self.height, str) or not self.height:
            raise ValueError(f"fall.height must be a coordinate name, got {self.height!r}")
        object.__setattr__(self, "attitude", _names("fall.attitude", self.attitude, allow_empty=True))
        if self.height_drop is not None:
            object.__setattr__(self, "height_drop", _positive("fall.height_drop", self.height_drop))


@dataclass(frozen=True)
class RobotDefaults:
    """Per-robot defaults of the scenarios (typed; replaces the CONTROLLER/SUBSTEPS/FALL dicts).

    Attributes:
        time_step: the policy period h (s) of the robot's references (paper Table IV).
        substeps: LcpSimulator steps per policy period.
        controller: the CI-MPC settings (:class:`~cimpc_drake.planning.config.CiMpcConfig`).
        fall: the fall criterion of the tracking scenarios (None: no fall check).
        forward: name of the forward coordinate (progress is measured along it; None: none).
        render_box: (xmin, xmax, zmin, zmax) of the 2-D Meshcat view of planar robots.
        camera: (eye, target) of the 3-D Meshcat view (None: looking at the base).
    """

    time_step: float
    substeps: int
    controller: CiMpcConfig
    fall: FallCriterion | None = None
    forward: str | None = "base_x"
    render_box: tuple[float, float, float, float] = (-1.5, 1.5, -0.2, 1.6)
    camera: tuple | None = None

    def __post_init__(self):
        object.__setattr__(self, "time_step", _positive("defaults.time_step", self.time_step))
        if not isinstance(self.substeps, int) or isinstance(self.substeps, bool) or self.substeps < 1:
            raise ValueError(f"defaults.substeps must be a positive integer, got {self.substeps!r}")
        if not isinstance(self.controller, CiMpcConfig):
            raise TypeError(f"defaults.controller must be a CiMpcConfig, got {type(self.controller).__name__}")
        if self.fall is not None and not isinstance(self.fall, FallCriterion):
            raise TypeError(f"defaults.fall must be a FallCriterion or None, got {type(self.fall).__name__}")
        if self.forward is not None and (not isinstance(self.forward, str) or not self.forward):
            raise ValueError(f"defaults.forward must be a coordinate name or None, got {self.forward!r}")
        box = tuple(float(v) for v in self.render_box)
        if len(box) != 4 or not (box[0] < box[1] and box[2] < box[3]):
            raise ValueError(f"defaults.render_box must be (xmin, xmax, zmin, zmax), got {self.render_box!r}")
        object.__setattr__(self, "render_box", box)


def _names(field: str, values, *, allow_empty: bool = False) -> tuple[str, ...]:
    if isinstance(values, str) or not isinstance(values, (tuple, list)):
        raise ValueError(f"{field} must be a tuple of names, got {values!r}")
    out = tuple(values)
    if not out and not allow_empty:
        raise ValueError(f"{field} must not be empty")
    for v in out:
        if not isinstance(v, str) or not v:
            raise ValueError(f"{field}: names must be non-empty strings, got {v!r}")
    dup = sorted({v for v in out if out.count(v) > 1})
    if dup:
        raise ValueError(f"{field}: duplicate name(s) {', '.join(dup)}")
    return out


@dataclass(frozen=True)
class RobotSpec:
    """Everything the algorithms need to know about one robot (data only).

    Attributes:
        name: registry name (also the model name inside ``model_file``).
        model_file: file name under ``models/`` (see :attr:`model_path`).
        planar: True for robots moving in the world x-z plane.
        contacts: contact points, in the order the planner stacks them.
        inputs: control inputs in input order; each the name of an actuated
            joint (str) or an idealised :class:`BodyTorqueInput`.
        friction: Coulomb friction coefficient for the robot on its terrain.
        terrain: zero-argument callable returning the default :class:`Terrain`.
        q_nominal: a configuration (plant q order) with every ``stance``
            contact on the default terrain (|phi| <= 1e-6).
        base_body: name of the floating (or root) body.
        position_names: names of q entries in plant order (joint names).
        description: one-line description.
        stance: names of the contacts touching the terrain at ``q_nominal``
            (None: all contacts).
        defaults: the scenarios' :class:`RobotDefaults` (None: the robot has no
            tracking scenario defaults; give a config and substeps explicitly).

    ``model_file`` is a file name under the package's ``models/`` folder or an
    absolute path (a user's own SDF/URDF; see :func:`cimpc_drake.robots.register_robot`).
    """

    name: str
    model_file: str
    planar: bool
    contacts: tuple[ContactPoint, ...]
    inputs: tuple[str | BodyTorqueInput, ...]
    friction: float
    terrain: Callable[[], Terrain]
    q_nominal: tuple[float, ...]
    base_body: str
    position_names: tuple[str, ...]
    description: str = ""
    stance: tuple[str, ...] | None = None
    defaults: RobotDefaults | None = field(default=None, compare=False)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.model_file, str) or not self.model_file:
            raise ValueError(f"model_file must be a non-empty file name, got {self.model_file!r}")
        if not isinstance(self.planar, bool):
            raise ValueError(f"planar must be a bool, got {self.planar!r}")
        contacts = tuple(self.contacts)
        if not contacts or not all(isinstance(c, ContactPoint) for c in contacts):
            raise ValueError("contacts must be a non-empty tuple of ContactPoint")
        _names("contacts", [c.name for c in contacts])
        object.__setattr__(self, "contacts", contacts)
        inputs = tuple(self.inputs)
        for u in inputs:
            if not (isinstance(u, BodyTorqueInput) or (isinstance(u, str) and u)):
                raise ValueError(f"inputs: expected joint names or BodyTorqueInput, got {u!r}")
        _names("inputs", [u.name if isinstance(u, BodyTorqueInput) else u for u in inputs], allow_empty=True)
        object.__setattr__(self, "inputs", inputs)
        try:
            mu = float(self.friction)
        except (TypeError, ValueError):
            raise ValueError(f"friction must be a positive number, got {self.friction!r}") from None
        if not math.isfinite(mu) or mu <= 0.0:
            raise ValueError(f"friction must be a positive number, got {self.friction!r}")
        object.__setattr__(self, "friction", mu)
        if not callable(self.terrain):
            raise ValueError("terrain must be a zero-argument callable returning a Terrain")
        if not isinstance(self.base_body, str) or not self.base_body:
            raise ValueError(f"base_body must be a non-empty string, got {self.base_body!r}")
        names = _names("position_names", self.position_names)
        object.__setattr__(self, "position_names", names)
        try:
            q = tuple(float(v) for v in self.q_nominal)
        except (TypeError, ValueError):
            raise ValueError(f"q_nominal must be a tuple of numbers, got {self.q_nominal!r}") from None
        if len(q) != len(names) or not all(math.isfinite(v) for v in q):
            raise ValueError(
                f"q_nominal must have {len(names)} finite entries (one per position name), got {q!r}"
            )
        object.__setattr__(self, "q_nominal", q)
        if not isinstance(self.description, str):
            raise ValueError("description must be a string")
        if self.stance is not None:
            stance = _names("stance", self.stance, allow_empty=True)
            known = {c.name for c in contacts}
            for s in stance:
                if s not in known:
                    raise ValueError(f"stance: unknown contact name {s!r}")
            object.__setattr__(self, "stance", stance)
        if self.defaults is not None:
            if not isinstance(self.defaults, RobotDefaults):
                raise TypeError(f"defaults must be a RobotDefaults or None, got {type(self.defaults).__name__}")

    def check_defaults(self) -> None:
        """Check that ``defaults`` fits this robot (coordinate names, weight counts); ValueError
        naming the field otherwise.  :func:`~cimpc_drake.robots.register_robot` calls it."""
        d = self.defaults
        if d is None:
            return
        names = self.position_names
        used = ([d.forward] if d.forward else []) + ([d.fall.height, *d.fall.attitude] if d.fall else [])
        for n in used:
            if n not in names:
                raise ValueError(f"defaults: unknown coordinate {n!r}; known: {', '.join(names)}")
        c = d.controller
        for name, w, n in (("q_weights", c.q_weights, self.nq), ("v_weights", c.v_weights, self.nq),
                           ("u_weights", c.u_weights, self.nu)):
            if len(w) != n:
                raise ValueError(f"defaults.controller.{name} must have {n} entries, got {len(w)}")

    def index(self, name: str) -> int:
        """q index of the coordinate ``name`` (ValueError naming the known ones otherwise)."""
        try:
            return self.position_names.index(name)
        except ValueError:
            raise ValueError(f"name: unknown coordinate {name!r}; known: {', '.join(self.position_names)}") from None

    def contact_index(self, name: str) -> int:
        """Contact index of the contact ``name``."""
        try:
            return self.contact_names.index(name)
        except ValueError:
            raise ValueError(f"name: unknown contact {name!r}; known: {', '.join(self.contact_names)}") from None

    # ----------------------------------------------------------------- conveniences
    @property
    def model_path(self) -> Path:
        """Absolute path of the model file."""
        return model_path(self.model_file)

    @property
    def nq(self) -> int:
        """Number of configuration coordinates (= number of velocities)."""
        return len(self.position_names)

    @property
    def nu(self) -> int:
        """Number of control inputs."""
        return len(self.inputs)

    @property
    def nc(self) -> int:
        """Number of contact points."""
        return len(self.contacts)

    @property
    def input_names(self) -> tuple[str, ...]:
        """Input names in input order."""
        return tuple(u.name if isinstance(u, BodyTorqueInput) else u for u in self.inputs)

    @property
    def contact_names(self) -> tuple[str, ...]:
        """Contact names in contact order."""
        return tuple(c.name for c in self.contacts)

    @property
    def stance_contacts(self) -> tuple[ContactPoint, ...]:
        """Contacts touching the terrain at ``q_nominal``."""
        if self.stance is None:
            return self.contacts
        return tuple(c for c in self.contacts if c.name in self.stance)

    def contact(self, name: str) -> ContactPoint:
        """The contact point called ``name`` (ValueError otherwise)."""
        for c in self.contacts:
            if c.name == name:
                return c
        raise ValueError(f"name: unknown contact {name!r}; known: {', '.join(self.contact_names)}")
