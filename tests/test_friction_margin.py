"""The planner's friction margin (issue 11): CiMpcConfig.friction_scale with the default
first-order expansion about the reference."""

import dataclasses

import numpy as np
import pytest

from cimpc_drake.contact.dynamics import ContactLayout, linearize_step
from cimpc_drake.contact.model import PlantContactModel
from cimpc_drake.contact.tvlcp import TimeVaryingLcp
from cimpc_drake.robots import get_robot
from cimpc_drake.systems.cimpc_controller import CiMpcController
from cimpc_drake.tasks import load_reference


@pytest.fixture(scope="module")
def hopper():
    spec = get_robot("hopper")
    return spec, PlantContactModel.from_spec(spec), load_reference("hopper_forward")


def test_first_order_expansion_takes_a_planner_friction(hopper):
    spec, model, ref = hopper
    t = 40  # a stance knot
    args = (model, ref.q[t], ref.q[t + 1], ref.q[t + 2], ref.u[t], ref.gamma[t], ref.beta[t], ref.h)
    full, low = linearize_step(*args), linearize_step(*args, friction=0.7 * model.friction)
    lay = ContactLayout(model.nc, model.friction_directions, 0)
    # the friction-cone row ψ ⟂ μγ − Σβ (eq. 10) is the only difference: −μ on (ψ, γ)
    np.testing.assert_allclose(low.H[lay.psi][:, lay.gamma], 0.7 * full.H[lay.psi][:, lay.gamma])
    np.testing.assert_allclose(full.H[lay.psi][:, lay.gamma], -model.friction * np.eye(model.nc))
    d = low.H - full.H
    d[np.ix_(np.arange(d.shape[0])[lay.psi], np.arange(d.shape[1])[lay.gamma])] = 0.0
    assert not d.any()
    for name in ("E", "F", "G", "f0", "Df", "h0", "Dh"):
        np.testing.assert_array_equal(getattr(low, name), getattr(full, name))
    # the time-varying LCP of the default first-order expansion accepts it (it used to need "frozen")
    tv = TimeVaryingLcp(model, ref.q[:5], ref.h, friction=0.7 * model.friction, u_ref=ref.u[:3],
                        gamma_ref=ref.gamma[:3], beta_ref=ref.beta[:3])
    assert tv.friction == pytest.approx(0.7 * model.friction) and tv.linearization == "first_order"


def test_controller_validates_and_applies_friction_scale(hopper):
    spec, model, ref = hopper
    cfg = dataclasses.replace(spec.defaults.controller, friction_scale=0.7)
    ctrl = CiMpcController(model, ref, cfg)
    assert ctrl.tvlcp.friction == pytest.approx(0.7 * model.friction)
    assert CiMpcController(model, ref, spec.defaults.controller).tvlcp.friction == model.friction
    for bad in (0.0, 1.5, -0.3, "x"):
        with pytest.raises(ValueError, match="friction_scale"):
            CiMpcController(model, ref, dataclasses.replace(cfg, friction_scale=bad))
