"""The Go1's point-foot planning model (paper §V-B, Table V), derived from the full Go1 plant.

Parameters (:func:`derive_params`, computed from ``models/go1/go1.urdf``, not typed):

* foot mass m_f = calf + foot link of one leg (0.195862 kg: the lumped lower leg);
* body mass m_b = total − 4 m_f (everything else: trunk, hips, thighs, the rotors,
  sensors);
* body inertia I_b = the composite rotational inertia of those bodies at the
  nominal stand (hip 0, thigh 0.9, calf −1.8 rad), about their centre of mass, in
  the trunk frame;
* the body coordinate p_b is that centre of mass; :data:`Go1PointFootParams.com_offset`
  is its position in the trunk frame (for the leg kinematics).

Damping: none (the Go1's joint damping is 0.01 N·m·s; the reference implementation's
10 / 30 / 10 are numerical regularisation we do not need, and the planned forces
stay the physical ones). Friction μ = 0.6 (rubber feet on a floor; the paper's
Table V value for the Go1 experiments is not given; the published point-foot
references use 0.3).

:data:`SPEC` is the registered robot ``go1_point_foot``; :func:`make_model` builds
the :class:`~cimpc_drake.contact.point_foot.PointFootModel` for one of the terrains
``flat``, ``wall`` (a vertical wall facing −x at ``wall_x``: the feet's ground
contacts plus four against the wall) or ``step`` (a box step of ``step_height``
starting at ``step_x``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from cimpc_drake.contact import terrain as _terrain
from cimpc_drake.contact.point_foot import FEET, FootContact, PointFootModel, PointFootParams
from cimpc_drake.planning.config import CiMpcConfig
from cimpc_drake.resources import model_path
from cimpc_drake.robots import go1
from cimpc_drake.robots.spec import FallCriterion, RobotDefaults

__all__ = ["derive_params", "go1_params", "PointFootSpec", "SPEC", "DEFAULTS", "make_model", "make_terrain",
           "TERRAINS", "stand_configuration", "POLICY_PERIOD"]

TERRAINS = ("flat", "wall", "step")
FRICTION = 0.6


@dataclass(frozen=True)
class DerivedParams:
    """Point-foot parameters of the Go1 plus the body CoM in the trunk frame at the stand."""

    params: PointFootParams
    com_offset: tuple[float, float, float]
    lumped_leg_mass: float


def derive_params(plant=None, *, friction: float = FRICTION) -> DerivedParams:
    """The point-foot parameters computed from the full Go1 plant (module docstring)."""
    if plant is None:
        plant, _ = go1.make_go1_plant()
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, go1.stand_configuration(0.0))
    trunk = plant.GetBodyByName("trunk").body_frame()
    from pydrake.multibody.tree import BodyIndex

    lower = {plant.GetBodyByName(f"{leg}_{part}").index() for leg in FEET for part in ("calf", "foot")}
    rest = [BodyIndex(i) for i in range(1, plant.num_bodies()) if BodyIndex(i) not in lower]  # 0: world
    S = plant.CalcSpatialInertia(ctx, trunk, rest)  # about the trunk origin, trunk frame
    m_b = S.get_mass()
    com = S.get_com()
    I_cm = S.Shift(com).CalcRotationalInertia().CopyToFullMatrix3()
    I_cm = 0.5 * (I_cm + I_cm.T)
    masses = {plant.GetBodyByName(f"{leg}_calf").default_mass() + plant.GetBodyByName(f"{leg}_foot").default_mass()
              for leg in FEET}
    if len(masses) != 1:
        raise ValueError(f"plant: the four lower legs must have equal masses, got {sorted(masses)}")
    m_f = masses.pop()
    params = PointFootParams(body_mass=m_b, body_inertia=I_cm, foot_mass=m_f, friction=friction,
                             damping=(0.0, 0.0, 0.0), foot_radius=go1.FOOT_RADIUS)
    return DerivedParams(params, tuple(float(x) for x in com), m_f)


@lru_cache(maxsize=1)
def go1_params() -> DerivedParams:
    """:func:`derive_params` of the shipped Go1 (cached)."""
    return derive_params()


def stand_configuration(x: float = 0.0, y: float = 0.0, height: float | None = None) -> np.ndarray:
    """Point-foot q (18) at the nominal stand: body level, feet under the hips on z = 0 (sphere
    centres at z = foot radius); ``height``: the body CoM height (default: the stand's)."""
    d = go1_params()
    c = np.array(d.com_offset)
    trunk_z = go1.stand_configuration()[6] if height is None else float(height) - c[2]
    q = np.zeros(18)
    q[:3] = (x + c[0], y + c[1], trunk_z + c[2])
    for k, leg in enumerate(FEET):
        hip = go1.HIP_OFFSET[leg]
        q[6 + 3 * k:9 + 3 * k] = (x + hip[0], y + hip[1] + go1.THIGH_OFFSET[leg], go1.FOOT_RADIUS)
    return q


def make_terrain(name: str = "flat", *, wall_x: float = 0.45, step_x: float = 0.32,
                 step_height: float = 0.1, step_length: float | None = None) -> _terrain.Terrain:
    """One of :data:`TERRAINS` (ValueError naming ``terrain`` otherwise)."""
    if name == "flat":
        return _terrain.flat(0.0)
    if name == "wall":
        if not (isinstance(wall_x, (int, float)) and math.isfinite(wall_x) and 0.25 < wall_x < 1.0):
            raise ValueError(f"wall_x must be between 0.25 and 1.0 m (reachable by the front feet from the "
                             f"stand), got {wall_x!r}")
        return _terrain.combine(_terrain.flat(0.0), _terrain.wall(float(wall_x), "-x"))
    if name == "step":
        if not (isinstance(step_height, (int, float)) and 0.0 < step_height <= 0.2):
            raise ValueError(f"step_height must be in (0, 0.2] m (the Go1's legs reach about 0.2 m up), "
                             f"got {step_height!r}")
        if not (isinstance(step_x, (int, float)) and 0.2 < step_x < 0.6):
            raise ValueError(f"step_x must be between 0.2 and 0.6 m (ahead of the front feet), got {step_x!r}")
        return _terrain.box_step(float(step_x), float(step_height), length=step_length)
    raise ValueError(f"terrain: unknown terrain name {name!r}; known: {', '.join(TERRAINS)}")


def make_model(terrain: str | _terrain.Terrain = "flat", *, friction: float | None = None,
               params: PointFootParams | None = None) -> PointFootModel:
    """The Go1 point-foot model on ``terrain`` (a name of :data:`TERRAINS` or a Terrain; a terrain
    with a surface called "wall" gets the four wall contacts after the four ground contacts)."""
    ter = make_terrain(terrain) if isinstance(terrain, str) else terrain
    if not isinstance(ter, _terrain.Terrain):
        raise ValueError(f"terrain must be a terrain name or a Terrain, got {type(terrain).__name__}")
    p = go1_params().params if params is None else params
    if friction is not None:
        p = replace(p, friction=friction)
    contacts = [FootContact(i) for i in range(4)]
    if "wall" in ter:
        contacts += [FootContact(i, "wall") for i in range(4)]
    lo = np.full(18, -np.inf)
    hi = np.full(18, np.inf)
    lo[3:6], hi[3:6] = -math.pi / 2, math.pi / 2  # Euler angles away from the gimbal lock
    return PointFootModel(p, ter, contacts, position_lower=lo, position_upper=hi)


@dataclass(frozen=True)
class PointFootSpec:
    """Registry entry of a point-foot planning model (the fields ``cimpc robots`` and the
    trajectory optimiser use; duck-compatible with RobotSpec where they overlap)."""

    name: str
    model_file: str  # the full description the parameters are derived from
    description: str
    friction: float = FRICTION
    planar: bool = False
    position_names: tuple[str, ...] = field(default_factory=tuple)
    input_names: tuple[str, ...] = field(default_factory=tuple)
    contact_names: tuple[str, ...] = ("FL_ground", "FR_ground", "RL_ground", "RR_ground")
    defaults: RobotDefaults | None = field(default=None, compare=False)

    def index(self, name: str) -> int:
        """q index of the coordinate ``name`` (ValueError naming the known ones otherwise)."""
        try:
            return self.position_names.index(name)
        except ValueError:
            raise ValueError(f"name: unknown coordinate {name!r}; known: {', '.join(self.position_names)}") from None

    def check_defaults(self) -> None:
        """Check that ``defaults`` fits the model (coordinate names, weight counts), as
        :meth:`RobotSpec.check_defaults <cimpc_drake.robots.spec.RobotSpec.check_defaults>`."""
        from cimpc_drake.robots.spec import RobotSpec

        RobotSpec.check_defaults(self)

    @property
    def q_nominal(self) -> tuple[float, ...]:
        """The nominal stand (:func:`stand_configuration`)."""
        return tuple(stand_configuration())

    @property
    def model_path(self):
        """Path of the model file."""
        return model_path(self.model_file)

    @property
    def contacts(self) -> tuple:
        """The flat-ground contacts as ContactPoints on the full plant's foot frames (documentation
        of what the point feet stand for; the model itself is not a plant)."""
        from cimpc_drake.contact.points import ContactPoint

        return tuple(ContactPoint(f"{f}_ground", f"{f}_foot", (0.0, 0.0, 0.0), go1.FOOT_RADIUS, "ground")
                     for f in FEET)

    @property
    def nq(self) -> int:
        """Configuration size: 18 (body CoM, Euler angles, four 3-D foot points)."""
        return 18

    @property
    def nu(self) -> int:
        """Input size: 12 (a 3-D force per foot)."""
        return 12

    @property
    def nc(self) -> int:
        """Number of contacts."""
        return len(self.contact_names)

    def terrain(self) -> _terrain.Terrain:
        """The terrain of the spec: flat ground."""
        return make_terrain("flat")

    def contact_model(self, terrain=None, friction=None) -> PointFootModel:
        """The :class:`PointFootModel` on ``terrain`` (default flat) with μ ``friction`` (default the spec's)."""
        return make_model("flat" if terrain is None else terrain,
                          friction=self.friction if friction is None else friction)


#: the policy's update period on the Go1 (Table V: 100 Hz on the model step h = 0.05 s)
POLICY_PERIOD = 0.01
_STAND_Z = float(stand_configuration()[2])

#: Go1 scenario defaults (``go1-stand``, ``go1-trot``): the policy at 100 Hz on h = 0.05 s with
#: Table V's horizon of 0.10 s = 2 knots, the last knot's q and v weights 100 times the others'
#: (``terminal``: the cost-to-go a 2-knot horizon leaves out). Measured on the go1_trot reference
#: (LcpSimulator at 5 ms, 20 s with pushes): with terminal 1 the 2-knot trot fell after 4.5 s (3 knots
#: held only 5 s, 4 knots passed: the former default) with no LCP failure and no fallback before the
#: fall; neither 10x the attitude weights, 6 Gauss-Newton iterations nor a reference with its Euler
#: angles zeroed (off its optimiser's 0.1 rad bounds) saved it; terminal 3 fell after 5.3 s, 10, 30
#: and 100 passed. For a body coordinate as a double integrator with these weights the
#: infinite-horizon LQR cost-to-go is 12-18 times the stage weight (body x, z), and the 2-knot
#: closed loop's spectral radius per step is 0.92 with terminal 1 (0.73 for LQR, 0.48 with 100);
#: on the full Go1 terminal 10 and 30 let a foot stop lifting after some pushes, 100 did not, and the
#: feet's height weight 30 (was 10) keeps them lifting after a 6 N·s forward push (true state:
#: with 10 a foot stopped lifting after it; 5.25 N·s was survived).
#: Weights per coordinate (body position, Euler angles yaw/pitch/roll, then the four feet x y z);
#: the fall criterion of issue 13 (trunk below half its nominal height, |pitch| or |roll| off by 0.5 rad)
DEFAULTS = RobotDefaults(
    time_step=0.05,
    substeps=10,  # LcpSimulator: 5 ms steps, two per policy update
    controller=CiMpcConfig(
        horizon=2, iterations=3, kappa=2e-4,
        q_weights=[100.0, 100.0, 30.0] + [10.0, 30.0, 30.0] + [10.0, 10.0, 30.0] * 4,
        v_weights=[0.1, 0.1, 0.1] + [0.03, 0.03, 0.03] + [0.01, 0.01, 0.01] * 4,
        u_weights=[0.1, 0.1, 0.03] * 4,
        terminal=100.0,
        update_period=POLICY_PERIOD,
    ),
    fall=FallCriterion(height_min=0.5 * _STAND_Z, attitude_max=0.5, height="body_z",
                       attitude=("body_pitch", "body_roll")),
    forward="body_x",
    camera=((1.2, -1.4, 0.8), (0.1, 0.0, 0.2)),
)

SPEC = PointFootSpec(
    name="go1_point_foot",
    model_file=go1.MODEL_FILE,
    description="Go1 point-foot planning model (body + 4 point feet, parameters from the Go1 plant), 12 foot forces",
    position_names=("body_x", "body_y", "body_z", "body_yaw", "body_pitch", "body_roll")
    + tuple(f"{f}_{a}" for f in FEET for a in "xyz"),
    input_names=tuple(f"{f}_f{a}" for f in FEET for a in "xyz"),
    defaults=DEFAULTS,
)
