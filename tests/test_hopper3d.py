"""3-D hopper: the trajectory optimiser on a non-planar model, the forward reference, the
scenario's fall criterion (pitch or roll) and its 3-D Meshcat view."""

import base64
import re

import numpy as np
import pytest

from cimpc_drake.tasks import registry as motions
from cimpc_drake.planning.trajopt import TrajectoryOptimizer, _StepConstraint, make_model

MOTION = "hopper3d_forward"


@pytest.fixture(scope="module")
def model3d():
    return make_model(motions.get_motion(MOTION))[1]


def test_step_jacobian_matches_finite_differences_in_3d(model3d):
    """7 dof, 4 friction directions: the block Jacobian of one step at a tilted, yawed,
    sliding configuration (every attitude angle non-zero) matches central differences."""
    m = motions.get_motion(MOTION)
    assert model3d.friction_directions == 4 and model3d.nq == 7
    g = TrajectoryOptimizer(m, model=model3d).initial_guess()
    st = _StepConstraint(model3d, m.h, 1e-6)
    t = 8
    x = np.concatenate([g["q"][t], g["q"][t + 1], g["q"][t + 2], g["u"][t], g["gamma"][t], g["beta"][t],
                        g["psi"][t], g["sphi"][t], g["eta"][t]])
    rng = np.random.default_rng(1)
    x = x + 1e-3 * rng.standard_normal(x.shape)
    for k in range(3):  # yaw, pitch, roll of q⁻, q, q⁺
        x[7 * k + 3:7 * k + 6] += (0.1, 0.12, -0.08)
    val, J = st.value_and_jacobian(x)
    Jn = np.empty_like(J)
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = 1e-6
        Jn[:, i] = (st.value(x + e) - st.value(x - e)) / 2e-6
    np.testing.assert_allclose(J, Jn, rtol=0, atol=1e-6 * max(1.0, np.abs(J).max()))


def test_hop_guess_in_3d_uses_the_named_coordinates(model3d):
    """The generalised hop guess moves x and z (and the leg) only, 0.1 m along x per cycle."""
    from cimpc_drake.robots import get_robot

    m = motions.get_motion(MOTION)
    spec = get_robot("hopper3d")
    q = m.guess(spec, model3d, m)
    assert q.shape == (m.T + 2, 7)
    np.testing.assert_allclose(q[:, [1, 3, 4, 5]], 0.0)  # y, yaw, pitch, roll
    np.testing.assert_allclose(q[-2:, 0] - q[:2, 0], 0.1, atol=1e-12)  # the x stride
    assert q[:, 2].max() > 0.9  # a hop


@pytest.fixture(scope="module")
def scenario():
    from cimpc_drake.diagrams import SCENARIOS

    return SCENARIOS["hopper3d-forward"](plant="lcp")


def _result_along_reference(sc, dq=None):
    """A synthetic ScenarioResult that follows the reference for one cycle (plus ``dq``)."""
    from cimpc_drake.diagrams.common import ScenarioResult

    ref = sc.reference
    k = np.arange(ref.T)
    q = ref.q_at(k + 1) + (0.0 if dq is None else dq)
    v = (ref.q_at(k + 1) - ref.q_at(k)) / ref.h
    return ScenarioResult(sc.name, "lcp", ref.T * ref.h, 1.0, k * ref.h, np.hstack([q, v]),
                          np.zeros((ref.T, 8)), None, np.ones(ref.T))


def test_fall_criterion_catches_roll_and_pitch(scenario):
    ok, why = scenario.success(_result_along_reference(scenario))
    assert ok, why
    for index, name in ((5, "roll"), (4, "pitch")):
        dq = np.zeros(7)
        dq[index] = -0.6  # beyond the fall criterion (attitude_max = 0.5 rad)
        ok, why = scenario.success(_result_along_reference(scenario, dq))
        assert not ok and "fell" in why and name in why, why


def test_3d_robot_gets_a_perspective_view(tmp_path):
    """The recording of a 3-D robot has a perspective camera looking at it (not the 2-D mode)."""
    from pydrake.geometry import Meshcat, MeshcatParams

    from cimpc_drake.diagrams import SCENARIOS, run_scenario
    from cimpc_drake.diagrams.common import Set3dView

    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    sc = SCENARIOS["hopper3d-forward"](plant="lcp", meshcat=meshcat)
    path = tmp_path / "h3d.html"
    run_scenario(sc, 0.05, record=str(path))
    html = path.read_text()
    # the recorded Meshcat commands (msgpack, base64 data URIs; the three.js bundle names both cameras)
    cmds = [base64.b64decode(b) for b in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)]
    cams = [c for c in cmds if b"/Cameras/default/rotated" in c and b"set_object" in c]
    assert cams and all(b"PerspectiveCamera" in c and b"OrthographicCamera" not in c for c in cams)
    assert any(b"set_target" in c for c in cmds)
    assert any(b"hopper3d" in c for c in cmds)  # the robot's geometry is in the scene
    with pytest.raises(ValueError, match="camera"):
        Set3dView(meshcat, (0.0, 0.0, 1.0), (0.0, 0.0, 1.0))
