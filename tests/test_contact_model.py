"""PlantContactModel: dynamics, kinematics, input map and contact derivatives vs Drake and FD."""

import subprocess
import sys

import numpy as np
import pytest

from cimpc_drake.contact import ContactModel, ContactTerms, PlantContactModel
from cimpc_drake.contact import terrain as T
from cimpc_drake.contact.plant import contact_gaps, contact_positions, make_plant
from cimpc_drake.contact.points import BodyTorqueInput, ContactPoint
from cimpc_drake.robots import get_robot, robot_names

STATES = 100
FD_STEP = 1e-6


def random_states(spec, n, seed, *, spread=0.2, x_range=None):
    """n pairs (q, v): q near q_nominal (uniform perturbation), v standard normal."""
    rng = np.random.default_rng(seed)
    q0 = np.array(spec.q_nominal)
    out = []
    for _ in range(n):
        q = q0 + rng.uniform(-spread, spread, spec.nq)
        if x_range is not None:
            q[spec.position_names.index("base_x")] = rng.uniform(*x_range)
        out.append((q, rng.standard_normal(spec.nq)))
    return out


def reference(spec):
    plant = make_plant(spec)
    return plant, plant.CreateDefaultContext()


def central_difference(f, q, h=FD_STEP):
    """d f / d q by central differences; f returns an array, result (*f.shape, nq)."""
    cols = []
    for i in range(q.size):
        e = np.zeros_like(q)
        e[i] = h
        cols.append((np.asarray(f(q + e)) - np.asarray(f(q - e))) / (2.0 * h))
    return np.stack(cols, axis=-1)


def check_against_finite_differences(model, spec, terrain, q, plant, context):
    """phi, N, Jp, Jn, P of model.evaluate(q) vs central differences of the reference plant."""
    t = model.evaluate(q)

    def gaps(qq):
        plant.SetPositions(context, qq)
        return contact_gaps(plant, context, spec, terrain)

    def positions(qq):
        plant.SetPositions(context, qq)
        return contact_positions(plant, context, spec)

    np.testing.assert_allclose(t.phi, gaps(q), rtol=0, atol=1e-12)
    np.testing.assert_allclose(t.p, positions(q), rtol=0, atol=1e-12)
    dphi = central_difference(gaps, q)  # (nc, nq)
    dp = central_difference(positions, q)  # (nc, 3, nq)
    np.testing.assert_allclose(t.N, dphi, rtol=0, atol=1e-6)
    np.testing.assert_allclose(t.Jp, dp, rtol=0, atol=1e-6)
    d = model.friction_directions
    for i, c in enumerate(spec.contacts):
        surface = terrain.surface(c.surface)
        n = surface.normal(t.p[i])
        tangents = surface.tangents(t.p[i])
        np.testing.assert_allclose(t.Jn[i], n @ dp[i], rtol=0, atol=1e-6)
        rows = [tangents[:, 0]] if d == 2 else [tangents[:, 0], tangents[:, 1]]
        for k, tk in enumerate(rows):
            np.testing.assert_allclose(t.P[d * i + 2 * k], tk @ dp[i], rtol=0, atol=1e-6)
            np.testing.assert_allclose(t.P[d * i + 2 * k + 1], -(tk @ dp[i]), rtol=0, atol=1e-6)


# the Go1 models have their own tests (a quaternion base; a planning model that is not a plant)
@pytest.fixture(scope="module", params=sorted(set(robot_names()) - {"go1", "go1_point_foot"}))
def robot(request):
    spec = get_robot(request.param)
    return spec, PlantContactModel.from_spec(spec)


# ----------------------------------------------------------------------------- attributes
def test_attributes_and_protocol(robot):
    spec, model = robot
    assert isinstance(model, ContactModel)
    assert (model.nq, model.nv, model.nu, model.nc) == (spec.nq, spec.nq, spec.nu, spec.nc)
    assert model.friction == spec.friction
    assert model.friction_directions == (2 if spec.planar else 4)
    assert model.position_names == spec.position_names
    assert model.input_names == spec.input_names
    assert model.contacts == spec.contacts
    assert model.terrain.names == spec.terrain().names
    assert model.context is not None and model.plant.is_finalized()
    t = model.evaluate(np.array(spec.q_nominal))
    assert isinstance(t, ContactTerms)
    nq, nu, nc, d = model.nq, model.nu, model.nc, model.friction_directions
    shapes = dict(M=(nq, nq), C=(nq,), B=(nq, nu), phi=(nc,), N=(nc, nq), Jn=(nc, nq),
                  P=(nc * d, nq), Jp=(nc, 3, nq), p=(nc, 3))
    for name, shape in shapes.items():
        assert getattr(t, name).shape == shape, name
    # the stance contacts touch the default terrain at q_nominal
    for i, c in enumerate(spec.contacts):
        if c in spec.stance_contacts:
            assert abs(t.phi[i]) < 1e-6


def test_evaluate_returns_fresh_arrays(robot):
    spec, model = robot
    q0 = np.array(spec.q_nominal)
    a = model.evaluate(q0)
    b = model.evaluate(q0 + 0.1)
    assert not np.shares_memory(a.M, b.M) and not np.shares_memory(a.Jp, b.Jp)
    np.testing.assert_array_equal(a.M, model.evaluate(q0).M)


# ----------------------------------------------------------------------------- vs Drake
def test_dynamics_and_point_velocities_match_drake(robot):
    spec, model = robot
    plant, context = reference(spec)
    world = plant.world_frame()
    frames = [plant.GetFrameByName(c.frame) for c in spec.contacts]
    for q, v in random_states(spec, STATES, seed=1):
        t = model.evaluate(q, v)
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        np.testing.assert_allclose(t.M, plant.CalcMassMatrix(context), rtol=0, atol=1e-10)
        C = plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)
        np.testing.assert_allclose(t.C, C, rtol=0, atol=1e-10)
        for i, (c, frame) in enumerate(zip(spec.contacts, frames)):
            X_WF = frame.CalcPoseInWorld(context)
            np.testing.assert_allclose(t.p[i], X_WF @ np.array(c.offset), rtol=0, atol=1e-12)
            p_FoP_W = X_WF.rotation() @ np.array(c.offset)
            v_WP = frame.CalcSpatialVelocity(context, world, world).Shift(p_FoP_W).translational()
            np.testing.assert_allclose(t.Jp[i] @ v, v_WP, rtol=0, atol=1e-10)


def test_zero_velocity_default(robot):
    spec, model = robot
    plant, context = reference(spec)
    q, v = random_states(spec, 1, seed=2)[0]
    model.evaluate(q, v)  # leave a non-zero v in the model's context
    t = model.evaluate(q)
    plant.SetPositions(context, q)
    tau_g = plant.CalcGravityGeneralizedForces(context)
    np.testing.assert_allclose(t.C, -tau_g, rtol=0, atol=1e-10)


def test_input_map_matches_drake(robot):
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.tree import MultibodyForces

    spec, model = robot
    plant, context = reference(spec)
    for q, _ in random_states(spec, 20, seed=3):
        B = model.evaluate(q).B
        plant.SetPositions(context, q)
        for k, u in enumerate(spec.inputs):
            if isinstance(u, BodyTorqueInput):
                body = plant.GetBodyByName(u.body)
                R_WB = body.EvalPoseInWorld(context).rotation().matrix()
                forces = MultibodyForces(plant)
                torque = SpatialForce(R_WB @ np.array(u.axis), np.zeros(3))
                body.AddInForce(context, np.zeros(3), torque, plant.world_frame(), forces)
                expected = plant.CalcGeneralizedForces(context, forces)
            else:
                expected = np.zeros(spec.nq)
                expected[plant.GetJointByName(u).velocity_start()] = 1.0
            np.testing.assert_allclose(B[:, k], expected, rtol=0, atol=1e-12, err_msg=str(u))


def test_hopper_input_columns_are_pitch_and_leg():
    spec = get_robot("hopper")
    model = PlantContactModel.from_spec(spec)
    names = spec.position_names
    e_theta = np.eye(spec.nq)[names.index("base_pitch")]
    e_r = np.eye(spec.nq)[names.index("leg_extension")]
    assert model.input_names == ("body_torque", "leg_extension")
    for q, v in random_states(spec, STATES, seed=4, spread=0.5):
        B = model.evaluate(q, v).B
        np.testing.assert_allclose(B[:, 0], e_theta, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(B[:, 1], e_r)


# ----------------------------------------------------------------------------- vs finite diff.
def test_contact_terms_match_finite_differences(robot):
    spec, model = robot
    plant, context = reference(spec)
    terrain = spec.terrain()
    for q, _ in random_states(spec, STATES, seed=5):
        check_against_finite_differences(model, spec, terrain, q, plant, context)


TERRAINS = {
    "flat": lambda: T.flat(0.1),
    "sinusoid": lambda: T.sinusoid(0.05, 0.4, 0.3),
    "piecewise_linear": lambda: T.piecewise_linear((-0.1, 0.1), (0.0, 0.4, -0.3), smoothing=0.05),
    "stairs": lambda: T.stairs(0.05, 0.1, 3, -0.15, smoothing=0.04),
    "box_step": lambda: T.box_step(-0.05, 0.08, length=0.1, smoothing=0.04),
    "wall": lambda: T.wall(0.3, "-x", name="ground"),
}


@pytest.mark.parametrize("robot_name", ["hopper", "hopper3d"])
@pytest.mark.parametrize("terrain_name", sorted(TERRAINS))
def test_terrains_match_finite_differences(robot_name, terrain_name):
    spec = get_robot(robot_name)
    terrain = TERRAINS[terrain_name]()
    model = PlantContactModel.from_spec(spec, terrain=terrain)
    assert model.terrain is terrain
    plant, context = reference(spec)
    states = random_states(spec, 40, seed=6, spread=0.3, x_range=(-0.3, 0.3))
    slopes = []
    for q, _ in states:
        check_against_finite_differences(model, spec, terrain, q, plant, context)
        slopes.append(terrain.surface("ground").grad(model.contact_positions(q))[0, 0])
    if terrain_name not in ("flat", "wall"):  # the states exercise the non-flat parts
        assert np.ptp(slopes) > 0.1


def test_planar_friction_rows_use_in_plane_tangent():
    spec = get_robot("hopper")
    terrain = T.piecewise_linear((0.0,), (0.0, 0.5), smoothing=0.05)
    model = PlantContactModel.from_spec(spec, terrain=terrain)
    q = np.array(spec.q_nominal)
    q[0] = 0.5  # foot on the 0.5 slope: t1 = (1, 0, 0.5) / |.|
    t = model.evaluate(q)
    t1 = np.array([1.0, 0.0, 0.5]) / np.hypot(1.0, 0.5)
    np.testing.assert_allclose(t.P[0], t1 @ t.Jp[0], atol=1e-12)
    np.testing.assert_allclose(t.P[1], -t.P[0], atol=0)
    np.testing.assert_allclose(t.N[0], np.array([-0.5, 0.0, 1.0]) @ t.Jp[0], atol=1e-12)
    np.testing.assert_allclose(t.Jn[0], t.N[0] / np.hypot(1.0, 0.5), atol=1e-12)


# ----------------------------------------------------------------------------- bad input
@pytest.fixture(scope="module")
def hopper():
    spec = get_robot("hopper")
    return spec, PlantContactModel.from_spec(spec)


@pytest.mark.parametrize(
    "q",
    [np.zeros(3), np.zeros(5), np.zeros((4, 1)), [0.0, np.nan, 0.0, 0.5], [0, 0, np.inf, 0.5],
     "abcd", None],
)
def test_bad_q_raises_naming_q(hopper, q):
    _, model = hopper
    with pytest.raises(ValueError, match=r"\bq\b"):
        model.evaluate(q)
    with pytest.raises(ValueError, match=r"\bq\b"):
        model.contact_positions(q)


@pytest.mark.parametrize(
    "v", [np.zeros(3), np.zeros(7), [0.0, np.nan, 0.0, 0.0], [np.inf, 0, 0, 0], "abcd"]
)
def test_bad_v_raises_naming_v(hopper, v):
    spec, model = hopper
    with pytest.raises(ValueError, match=r"\bv\b"):
        model.evaluate(np.array(spec.q_nominal), v)


def _build(spec, *, plant=None, **changes):
    """PlantContactModel of ``spec`` with some constructor arguments replaced."""
    args = dict(
        contacts=spec.contacts, terrain=spec.terrain(), friction=spec.friction, inputs=spec.inputs
    )
    args.update(changes)
    planar = args.pop("planar", spec.planar)
    plant = make_plant(spec) if plant is None else plant
    return PlantContactModel(
        plant, args["contacts"], args["terrain"], args["friction"], args["inputs"], planar=planar
    )


def test_unknown_contact_frame_raises_naming_it(hopper):
    spec, _ = hopper
    with pytest.raises(ValueError, match="no_such_frame"):
        _build(spec, contacts=(ContactPoint("foot", "no_such_frame"),))


def test_unknown_input_joint_and_body_raise_naming_them(hopper):
    spec, _ = hopper
    with pytest.raises(ValueError, match="no_such_joint"):
        _build(spec, inputs=("no_such_joint",))
    with pytest.raises(ValueError, match="no_such_body"):
        _build(spec, inputs=(BodyTorqueInput("tau", "no_such_body", (0, 1, 0)),))


def test_unactuated_input_joint_raises_naming_it(hopper):
    spec, _ = hopper
    with pytest.raises(ValueError, match="base_pitch.*actuator"):
        _build(spec, inputs=("base_pitch", "leg_extension"))


@pytest.mark.parametrize("friction", [0.0, -0.5, np.nan, np.inf, "high"])
def test_bad_friction_raises(hopper, friction):
    spec, _ = hopper
    with pytest.raises(ValueError, match="friction"):
        _build(spec, friction=friction)
    if isinstance(friction, float) and np.isfinite(friction):
        with pytest.raises(ValueError, match="friction"):
            PlantContactModel.from_spec(spec, friction=friction)


def test_other_bad_arguments(hopper):
    from pydrake.multibody.plant import MultibodyPlant

    spec, _ = hopper
    with pytest.raises(ValueError, match="moon"):
        _build(spec, contacts=(ContactPoint("foot", "leg", surface="moon"),))
    with pytest.raises(ValueError, match="terrain"):
        _build(spec, terrain="flat")
    with pytest.raises(ValueError, match="planar"):
        _build(spec, planar=1)
    with pytest.raises(ValueError, match="duplicate"):
        _build(spec, inputs=("leg_extension", "leg_extension"))
    with pytest.raises(ValueError, match="finalized"):
        _build(spec, plant=MultibodyPlant(0.0))


def test_contact_package_does_not_import_robots():
    code = (
        "import sys, cimpc_drake.contact.model, cimpc_drake.contact; "
        "bad = [m for m in sys.modules if m.startswith('cimpc_drake.robots')]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
