"""Terrain: analytic derivatives, frames, Drake geometry agreement, validation."""

import math

import numpy as np
import pytest

from cimpc_drake.contact import terrain as T

RNG_SEED = 1234


def _surfaces():
    """(id, surface, x-interval to sample) with points concentrated where it bends."""
    return [
        ("flat", T.FlatGround(0.1), (-2.0, 2.0)),
        ("sinusoid", T.SinusoidalGround(0.05, 0.8, 0.3, z0=0.02), (-2.0, 2.0)),
        ("ramp", T.PiecewiseLinearGround((0.5, 1.5), (0.0, 0.3, -0.1), smoothing=0.1), (0.3, 1.7)),
        ("stairs", T.stairs(0.1, 0.3, 3, 0.5, smoothing=0.05)["ground"], (0.4, 1.2)),
        ("box_step", T.box_step(0.2, 0.15, length=0.5, smoothing=0.04)["ground"], (0.1, 0.8)),
        ("left_wall", T.Wall(-0.5, "+x"), (-1.0, 1.0)),
        ("right_wall", T.Wall(0.5, "-x"), (-1.0, 1.0)),
    ]


SURFACES = _surfaces()
IDS = [s[0] for s in SURFACES]


def _sample(xr, n=400, seed=RNG_SEED):
    rng = np.random.default_rng(seed)
    p = rng.uniform([xr[0], -1.0, -0.5], [xr[1], 1.0, 1.0], size=(n, 3))
    return p


@pytest.mark.parametrize("name,surface,xr", SURFACES, ids=IDS)
def test_grad_matches_central_differences(name, surface, xr):
    p = _sample(xr)
    h = 1e-6
    fd = np.stack(
        [(surface.phi(p + h * e) - surface.phi(p - h * e)) / (2 * h) for e in np.eye(3)], axis=-1
    )
    np.testing.assert_allclose(surface.grad(p), fd, atol=1e-6, rtol=1e-7)


@pytest.mark.parametrize("name,surface,xr", SURFACES, ids=IDS)
def test_hessian_matches_central_differences(name, surface, xr):
    p = _sample(xr, n=200)
    h = 1e-6
    fd = np.stack(
        [(surface.grad(p + h * e) - surface.grad(p - h * e)) / (2 * h) for e in np.eye(3)], axis=-1
    )
    hess = surface.hessian(p)
    scale = max(1.0, np.abs(hess).max())
    np.testing.assert_allclose(hess, fd, atol=1e-5 * scale)
    np.testing.assert_allclose(hess, np.swapaxes(hess, -1, -2))


@pytest.mark.parametrize("name,surface,xr", SURFACES, ids=IDS)
def test_normal_and_tangent_frame(name, surface, xr):
    p = _sample(xr).reshape(20, 20, 3)  # any leading shape
    phi, g = surface.phi(p), surface.grad(p)
    n, t = surface.normal(p), surface.tangents(p)
    assert phi.shape == (20, 20) and g.shape == (20, 20, 3)
    assert n.shape == (20, 20, 3) and t.shape == (20, 20, 3, 2)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(n, g / np.linalg.norm(g, axis=-1, keepdims=True), atol=1e-12)
    gram = np.einsum("...ia,...ib->...ab", t, t)
    np.testing.assert_allclose(gram, np.broadcast_to(np.eye(2), gram.shape), atol=1e-12)
    np.testing.assert_allclose(np.einsum("...ia,...i->...a", t, n), 0.0, atol=1e-12)
    # (t1, t2, n) right-handed; t1 in the x-z plane, t2 = +y
    np.testing.assert_allclose(np.cross(t[..., 0], t[..., 1]), n, atol=1e-12)
    np.testing.assert_allclose(t[..., 1, 0], 0.0, atol=0)
    np.testing.assert_allclose(t[..., :, 1], np.broadcast_to([0.0, 1.0, 0.0], n.shape))


def test_height_field_values():
    assert T.FlatGround(0.1).phi([0.3, 5.0, 0.4]) == pytest.approx(0.3)
    s = T.SinusoidalGround(0.05, 0.8, 0.3)
    x = 0.37
    assert s.phi([x, 0.0, 0.2]) == pytest.approx(0.2 - 0.05 * math.sin(2 * math.pi * x / 0.8 + 0.3))
    st = T.stairs(0.1, 0.3, 3, 0.5, smoothing=0.05)["ground"]
    # tread centres are exact (outside the smoothing bands)
    xs = np.array([0.0, 0.65, 0.95, 1.25, 3.0])
    np.testing.assert_allclose(st.height(xs), [0.0, 0.1, 0.2, 0.3, 0.3], atol=1e-15)
    ramp = T.PiecewiseLinearGround((0.5, 1.5), (0.0, 0.3, -0.1), z0=0.2, smoothing=0.1)
    np.testing.assert_allclose(ramp.height(np.array([0.0, 1.0, 2.0])), [0.2, 0.35, 0.5 - 0.05], atol=1e-15)
    w = T.Wall(0.5, "-x")
    assert w.phi([0.2, 0.0, 1.0]) == pytest.approx(0.3)
    assert T.Wall(-0.5, "+x").phi([0.2, 0.0, 1.0]) == pytest.approx(0.7)
    # descending stairs
    down = T.stairs(-0.1, 0.3, 2, 0.0)["ground"]
    np.testing.assert_allclose(down.height(np.array([-1.0, 0.15, 1.0])), [0.0, -0.1, -0.2], atol=1e-15)


# ----------------------------------------------------------------------------- Drake agreement
PROBE_RADIUS = 0.01


def _probe_scene(terrain):
    from pydrake.geometry import Sphere
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
    from pydrake.multibody.tree import SpatialInertia
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
    body = plant.AddRigidBody("probe", SpatialInertia.SolidSphereWithMass(0.1, PROBE_RADIUS))
    plant.RegisterCollisionGeometry(
        body, RigidTransform(), Sphere(PROBE_RADIUS), "probe", CoulombFriction(1.0, 1.0)
    )
    ids = terrain.add_to_plant(plant, 0.7)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    sg_context = sg.GetMyContextFromRoot(context)

    def distances(p):
        """surface name -> Drake distance from the probe centre to the surface's geometry."""
        plant.SetFreeBodyPose(plant_context, body, RigidTransform(np.asarray(p, dtype=float)))
        query = sg.get_query_output_port().Eval(sg_context)
        out = {name: math.inf for name in ids}
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(10.0):
            other = pair.id_B if pair.id_A not in _flat_ids(ids) else pair.id_A
            for name, gids in ids.items():
                if other in gids:
                    out[name] = min(out[name], pair.distance + PROBE_RADIUS)
        return out

    return distances, ids


def _flat_ids(ids):
    return {g for gids in ids.values() for g in gids}


def test_flat_phi_matches_drake():
    terrain = T.flat(0.1)
    distances, ids = _probe_scene(terrain)
    assert len(ids["ground"]) == 1
    rng = np.random.default_rng(0)
    for p in rng.uniform([-2, -1, 0.13], [2, 1, 0.8], size=(10, 3)):
        assert distances(p)["ground"] == pytest.approx(terrain["ground"].phi(p), abs=1e-9)


def test_walls_phi_matches_drake():
    terrain = T.walls(-0.5, 0.5)
    distances, _ = _probe_scene(terrain)
    rng = np.random.default_rng(1)
    for p in rng.uniform([-0.45, -1, 0.0], [0.45, 1, 2.0], size=(10, 3)):
        d = distances(p)
        for name in ("left_wall", "right_wall"):
            assert d[name] == pytest.approx(terrain[name].phi(p), abs=1e-9)


@pytest.mark.parametrize(
    "terrain",
    [T.box_step(0.2, 0.15, smoothing=0.04), T.box_step(0.2, 0.15, length=0.6), T.stairs(0.1, 0.4, 3, 0.5)],
    ids=["endless_step", "box", "stairs"],
)
def test_steps_phi_matches_drake_away_from_edges(terrain):
    surface = terrain["ground"]
    edges = np.array(surface.edges)
    distances, _ = _probe_scene(terrain)
    rng = np.random.default_rng(2)
    checked = 0
    for x in rng.uniform(-0.5, 2.0, size=60):
        phi_gap = rng.uniform(0.02, 0.1)
        # nearest edge farther than the gap (+ smoothing band): Drake's nearest feature is the tread
        if np.min(np.abs(x - edges)) < phi_gap + surface.smoothing + 0.02:
            continue
        p = np.array([x, rng.uniform(-1, 1), surface.height(np.array(x)) + phi_gap])
        assert surface.phi(p) == pytest.approx(phi_gap)
        assert distances(p)["ground"] == pytest.approx(phi_gap, abs=1e-9)
        checked += 1
    assert checked >= 10


def test_ramp_drake_geometry_matches_profile():
    terrain = T.piecewise_linear((0.5, 1.5), (0.0, 0.3, -0.1), smoothing=0.1)
    surface = terrain["ground"]
    distances, ids = _probe_scene(terrain)
    assert len(ids["ground"]) == 3  # one tilted box per linear piece
    for x, slope in [(0.0, 0.0), (0.8, 0.3), (1.1, 0.3), (2.3, -0.1)]:
        gap = 0.03
        p = np.array([x, 0.0, surface.height(np.array(x)) + gap])
        # perpendicular distance to a plane of slope s is the vertical gap / sqrt(1 + s^2)
        assert distances(p)["ground"] == pytest.approx(gap / math.sqrt(1 + slope**2), abs=1e-9)


def test_sinusoid_drake_geometry_close_to_profile():
    terrain = T.sinusoid(0.05, 1.0, 0.0, segments_per_wavelength=64, x_range=(-2.0, 2.0))
    surface = terrain["ground"]
    distances, ids = _probe_scene(terrain)
    assert len(ids["ground"]) == 4 * 64
    for x in np.linspace(-1.5, 1.5, 7):
        p = np.array([x, 0.0, surface.height(np.array(x)) + 0.05])
        n = surface.normal(p)
        # distance along the normal ~ vertical gap * n_z (chord error < A (pi/64)^2 / 2 ~ 6e-5)
        assert distances(p)["ground"] == pytest.approx(0.05 * n[2], abs=3e-4)


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "make,field",
    [
        (lambda: T.flat(float("nan")), "z0"),
        (lambda: T.sinusoid(0.1, 0.0), "wavelength"),
        (lambda: T.sinusoid(float("inf"), 1.0), "amplitude"),
        (lambda: T.sinusoid(0.1, 1.0, segments_per_wavelength=2), "segments_per_wavelength"),
        (lambda: T.piecewise_linear((0.5,), (0.0,)), "slopes"),
        (lambda: T.piecewise_linear((0.5, 0.52), (0.0, 1.0, 0.0), smoothing=0.05), "breakpoints"),
        (lambda: T.piecewise_linear((0.5,), (0.0, 1.0), smoothing=-1.0), "smoothing"),
        (lambda: T.piecewise_linear(("a",), (0.0, 1.0)), "breakpoints"),
        (lambda: T.stairs(0.1, -0.3, 3, 0.5), "depth"),
        (lambda: T.stairs(0.1, 0.3, 0, 0.5), "count"),
        (lambda: T.stairs(0.0, 0.3, 3, 0.5), "height"),
        (lambda: T.stairs(0.1, 0.3, 3, float("nan")), "x_start"),
        (lambda: T.box_step(0.2, 0.1, length=-1.0), "length"),
        (lambda: T.wall(0.5, "up"), "facing"),
        (lambda: T.wall(0.5, "+x", thickness=0.0), "thickness"),
        (lambda: T.walls(0.5, -0.5), "x_right"),
        (lambda: T.flat(0.0, width=-1.0), "width"),
        (lambda: T.flat(0.0, x_range=(1.0, -1.0)), "x_range"),
        (lambda: T.Terrain({}), "surfaces"),
        (lambda: T.Terrain({"ground": 3.0}), "surfaces"),
        (lambda: T.combine(T.flat(), T.flat()), "ground"),
        (lambda: T.flat().surface("stairs"), "stairs"),
        (lambda: T.flat()["nope"], "nope"),
    ],
)
def test_bad_arguments_raise_value_error_naming_field(make, field):
    with pytest.raises(ValueError, match=field):
        make()


def test_bad_points_shape():
    with pytest.raises(ValueError, match="p must have shape"):
        T.FlatGround().phi(np.zeros((4, 2)))


def test_combine_and_add_to_plant_validation():
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
    from pydrake.systems.framework import DiagramBuilder

    both = T.combine(T.flat(0.0), T.wall(1.0, "-x", name="wall"))
    assert both.names == ("ground", "wall")
    assert both.phi("wall", [0.4, 0.0, 0.0]) == pytest.approx(0.6)
    with pytest.raises(ValueError, match="SceneGraph"):
        both.add_to_plant(MultibodyPlant(0.0), 0.5)
    plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    with pytest.raises(ValueError, match="friction"):
        both.add_to_plant(plant, -0.5)
    ids = both.add_to_plant(plant, 0.5, point_stiffness=1e5, hunt_crossley_dissipation=1.0)
    assert set(ids) == {"ground", "wall"} and all(len(v) == 1 for v in ids.values())
