"""Building MultibodyPlants for a robot description plus a terrain.

The robot description is duck-typed (:class:`PlantSpec`), so this module does
not depend on ``cimpc_drake.robots`` (lower layers never import higher ones);
``cimpc_drake.robots.RobotSpec`` satisfies it.

Contact pairing: each contact point is paired with one terrain surface. Its
collision sphere in the model file carries the contact point's name, and
:func:`add_robot_plant` filters collisions between that sphere and every other
surface, so Drake's physics sees exactly the pairs the planner models (the
pushbot's two coincident arm-end spheres each touch one wall only), and the
robot's own collision geometries never collide with each other. The
friction of the terrain and of the contact spheres is set to the same value
``mu``, so Drake's combined coefficient 2 mu1 mu2 / (mu1 + mu2) is ``mu``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from cimpc_drake.contact.points import BodyTorqueInput, ContactPoint
from cimpc_drake.contact.terrain import Terrain
from cimpc_drake.resources import model_path

__all__ = [
    "PlantSpec",
    "add_robot_plant",
    "make_plant",
    "validate_plant",
    "plant_position_names",
    "contact_positions",
    "contact_gaps",
]


@runtime_checkable
class PlantSpec(Protocol):
    """What this module needs from a robot description (see ``robots.RobotSpec``)."""

    name: str
    model_file: str
    contacts: tuple[ContactPoint, ...]
    inputs: tuple[str | BodyTorqueInput, ...]
    friction: float
    terrain: Callable[[], Terrain]
    base_body: str
    position_names: tuple[str, ...]


def _parse(plant, spec: PlantSpec):
    from pydrake.multibody.parsing import Parser

    instances = Parser(plant).AddModels(str(model_path(spec.model_file)))
    if len(instances) != 1:
        raise ValueError(
            f"model_file: {spec.model_file!r} must define exactly one model, got {len(instances)}"
        )
    return instances[0]


def plant_position_names(plant, model_instance) -> tuple[str, ...]:
    """Names of the model instance's positions in plant q order.

    A 1-DoF joint's position is named after the joint; other joints use
    ``<joint>_<suffix>`` with Drake's position suffixes.
    """
    names: dict[int, str] = {}
    for j in plant.GetJointIndices(model_instance):
        joint = plant.get_joint(j)
        n = joint.num_positions()
        for k in range(n):
            names[joint.position_start() + k] = (
                joint.name() if n == 1 else f"{joint.name()}_{joint.position_suffix(k)}"
            )
    return tuple(names[i] for i in sorted(names))


def validate_plant(plant, model_instance, spec: PlantSpec) -> None:
    """Check that ``spec`` matches the finalized plant; ValueError naming what is missing."""
    model = plant.GetModelInstanceName(model_instance)
    if not plant.HasBodyNamed(spec.base_body, model_instance):
        raise ValueError(f"base_body {spec.base_body!r} is not a body of model {model!r}")
    for c in spec.contacts:
        if not plant.HasFrameNamed(c.frame, model_instance):
            raise ValueError(
                f"contact {c.name!r}: frame {c.frame!r} not found in model {model!r}"
            )
    actuated = {
        plant.get_joint_actuator(a).joint().name(): a
        for a in plant.GetJointActuatorIndices(model_instance)
    }
    listed = set()
    for u in spec.inputs:
        if isinstance(u, BodyTorqueInput):
            if not plant.HasBodyNamed(u.body, model_instance):
                raise ValueError(
                    f"input {u.name!r}: body {u.body!r} not found in model {model!r}"
                )
            continue
        if not plant.HasJointNamed(u, model_instance):
            raise ValueError(f"input joint {u!r} not found in model {model!r}")
        if u not in actuated:
            raise ValueError(f"input joint {u!r} has no actuator in model {model!r}")
        listed.add(u)
    missing = [j for j in actuated if j not in listed]
    if missing:
        raise ValueError(
            f"inputs: actuated joint(s) {', '.join(missing)} of model {model!r} are not listed"
        )
    names = plant_position_names(plant, model_instance)
    if tuple(spec.position_names) != names:
        raise ValueError(
            f"position_names {tuple(spec.position_names)} do not match the plant's q order {names}"
        )


def _check_terrain(spec: PlantSpec, terrain: Terrain) -> None:
    if not isinstance(terrain, Terrain):
        raise ValueError(f"terrain must be a Terrain, got {type(terrain).__name__}")
    for c in spec.contacts:
        if c.surface not in terrain:
            raise ValueError(
                f"contact {c.name!r}: surface {c.surface!r} is not in the terrain "
                f"(surfaces: {', '.join(terrain.names)})"
            )


def _contact_geometries(plant, scene_graph, model_instance, spec: PlantSpec) -> dict[str, list]:
    """contact name -> collision GeometryIds (on the contact's body) carrying that name."""
    inspector = scene_graph.model_inspector()
    out: dict[str, list] = {}
    for c in spec.contacts:
        body = plant.GetFrameByName(c.frame, model_instance).body()
        ids = [
            g
            for g in plant.GetCollisionGeometriesForBody(body)
            if inspector.GetName(g).split("::")[-1] == c.name
        ]
        out[c.name] = ids
    return out


def add_robot_plant(
    builder,
    spec: PlantSpec,
    *,
    terrain: Terrain | None = None,
    time_step: float = 1e-3,
    friction: float | None = None,
    discrete_contact_approximation: str | None = None,
    point_stiffness: float | None = None,
    hunt_crossley_dissipation: float | None = None,
):
    """Add a robot, its terrain and a SceneGraph to ``builder``; return the finalized plant.

    Args:
        builder: a DiagramBuilder.
        spec: robot description (``robots.RobotSpec`` or anything matching :class:`PlantSpec`).
        terrain: terrain to add; ``spec.terrain()`` when None.
        time_step: plant time step (s); 0 for a continuous plant.
        friction: Coulomb friction coefficient; ``spec.friction`` when None.
        discrete_contact_approximation: e.g. "sap", "lagged", "similar"; Drake's default when None.
        point_stiffness, hunt_crossley_dissipation: terrain contact material (Drake defaults when None).

    Returns:
        (plant, scene_graph, model_instance). Contact model: point contact (no hydroelastic).

    Raises:
        ValueError: a contact frame, input joint/body or terrain surface is missing.
    """
    from pydrake.geometry import (
        CollisionFilterDeclaration,
        GeometrySet,
        ProximityProperties,
        RoleAssign,
    )
    from pydrake.multibody.plant import (
        AddMultibodyPlantSceneGraph,
        ContactModel,
        CoulombFriction,
    )

    if time_step < 0.0 or not np.isfinite(time_step):
        raise ValueError(f"time_step must be finite and >= 0, got {time_step!r}")
    terrain = spec.terrain() if terrain is None else terrain
    _check_terrain(spec, terrain)
    mu = spec.friction if friction is None else friction
    if not np.isfinite(mu) or mu <= 0.0:
        raise ValueError(f"friction must be positive, got {mu!r}")

    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    model_instance = _parse(plant, spec)
    for c in spec.contacts:  # check frames before touching geometry
        if not plant.HasFrameNamed(c.frame, model_instance):
            raise ValueError(f"contact {c.name!r}: frame {c.frame!r} not found in model {spec.name!r}")
    surface_ids = terrain.add_to_plant(
        plant,
        mu,
        point_stiffness=point_stiffness,
        hunt_crossley_dissipation=hunt_crossley_dissipation,
    )
    contact_ids = _contact_geometries(plant, scene_graph, model_instance, spec)
    inspector = scene_graph.model_inspector()
    for ids in contact_ids.values():
        for g in ids:
            props = ProximityProperties(inspector.GetProximityProperties(g))
            fr = CoulombFriction(mu, mu)
            if props.HasProperty("material", "coulomb_friction"):
                props.UpdateProperty("material", "coulomb_friction", fr)
            else:
                props.AddProperty("material", "coulomb_friction", fr)
            scene_graph.AssignRole(plant.get_source_id(), g, props, RoleAssign.kReplace)

    plant.set_contact_model(ContactModel.kPoint)
    if discrete_contact_approximation is not None:
        approx = discrete_contact_approximation
        if isinstance(approx, str):
            from pydrake.multibody.plant import DiscreteContactApproximation

            table = {"sap": DiscreteContactApproximation.kSap, "lagged": DiscreteContactApproximation.kLagged,
                     "similar": DiscreteContactApproximation.kSimilar, "tamsi": DiscreteContactApproximation.kTamsi}
            if approx.lower() not in table:
                raise ValueError(f"discrete_contact_approximation must be one of {sorted(table)}, got {approx!r}")
            approx = table[approx.lower()]
        plant.set_discrete_contact_approximation(approx)
    plant.Finalize()
    validate_plant(plant, model_instance, spec)

    manager = scene_graph.collision_filter_manager()
    robot_ids = [
        g
        for b in plant.GetBodyIndices(model_instance)
        for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))
    ]
    if robot_ids:  # the robot never collides with itself (planar legs share a plane)
        manager.Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(robot_ids)))
    for c in spec.contacts:
        others = [g for name, ids in surface_ids.items() if name != c.surface for g in ids]
        if contact_ids[c.name] and others:
            manager.Apply(
                CollisionFilterDeclaration().ExcludeBetween(
                    GeometrySet(contact_ids[c.name]), GeometrySet(others)
                )
            )
    return plant, scene_graph, model_instance


def make_plant(spec: PlantSpec, *, time_step: float = 0.0):
    """A standalone finalized MultibodyPlant of the robot alone (no terrain, no SceneGraph).

    For planning computations (mass matrix, kinematics, Jacobians); the terrain
    enters the planner analytically. ``time_step`` 0 gives a continuous plant.
    """
    from pydrake.multibody.plant import MultibodyPlant

    if time_step < 0.0 or not np.isfinite(time_step):
        raise ValueError(f"time_step must be finite and >= 0, got {time_step!r}")
    plant = MultibodyPlant(time_step)
    model_instance = _parse(plant, spec)
    plant.Finalize()
    validate_plant(plant, model_instance, spec)
    return plant


def _model_instance(plant, spec: PlantSpec, model_instance):
    if model_instance is not None:
        return model_instance
    return plant.GetModelInstanceByName(spec.name)


def contact_positions(plant, context, spec: PlantSpec, model_instance=None) -> np.ndarray:
    """World positions (nc, 3) of the contact sphere centres at the context's configuration."""
    mi = _model_instance(plant, spec, model_instance)
    world = plant.world_frame()
    out = np.empty((len(spec.contacts), 3))
    for i, c in enumerate(spec.contacts):
        frame = plant.GetFrameByName(c.frame, mi)
        out[i] = plant.CalcPointsPositions(
            context, frame, np.asarray(c.offset, dtype=float).reshape(3, 1), world
        ).ravel()
    return out


def contact_gaps(
    plant, context, spec: PlantSpec, terrain: Terrain | None = None, model_instance=None
) -> np.ndarray:
    """phi_i = surface_i.phi(centre_i) - radius_i for every contact point, shape (nc,)."""
    terrain = spec.terrain() if terrain is None else terrain
    _check_terrain(spec, terrain)
    p = contact_positions(plant, context, spec, model_instance)
    return np.array(
        [terrain.surface(c.surface).phi(p[i]) - c.radius for i, c in enumerate(spec.contacts)]
    )

