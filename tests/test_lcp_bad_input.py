"""Bad input is rejected with errors naming the argument; numerical trouble is a status."""

import numpy as np
import pytest

from cimpc_drake.lcp import FactoredLcp, LcpSolverOptions, LcpStatus, solve, solve_batch
from cimpc_drake.lcp.testing import random_lcp, random_lcp_batch


@pytest.fixture
def P():
    return random_lcp(np.random.default_rng(0), 3, 4)


def _args(P, **over):
    d = dict(E=P.E, F=P.F, G=P.G, H=P.H, f=P.f, h=P.h)
    d.update(over)
    return d


@pytest.mark.parametrize("name", ["E", "F", "G", "H", "f", "h"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_data_names_argument(P, name, bad):
    arr = np.array(getattr(P, name), dtype=float)
    arr.flat[0] = bad
    with pytest.raises(ValueError, match=rf"^{name} "):
        solve(**_args(P, **{name: arr}))


@pytest.mark.parametrize(
    "name,shape",
    [("E", (3, 4)), ("H", (4, 3)), ("F", (3, 5)), ("G", (5, 3)), ("f", (4,)), ("h", (3,)), ("E", (3,))],
)
def test_wrong_shapes_name_argument(P, name, shape):
    with pytest.raises(ValueError, match=rf"^{name} "):
        solve(**_args(P, **{name: np.ones(shape)}))


def test_non_numeric_is_type_error(P):
    with pytest.raises(TypeError, match="^E "):
        solve(**_args(P, E="abc"))
    with pytest.raises(TypeError, match="options"):
        solve(**_args(P), options={"mode": "relaxed"})


@pytest.mark.parametrize(
    "field,value",
    [("kappa", -1e-4), ("kappa_tol", 0.0), ("residual_tol", -1.0), ("centrality_tol", np.nan),
     ("max_iterations", 0), ("undercut", -5.0), ("step_fraction", 1.5), ("max_iterations", 2.5)],
)
def test_bad_options_name_field(field, value):
    with pytest.raises(ValueError, match=field):
        LcpSolverOptions(**{field: value})


def test_bad_mode_and_solver_names(P):
    with pytest.raises(ValueError, match="mode"):
        LcpSolverOptions(mode="fast")
    with pytest.raises(ValueError, match="linear_solver"):
        solve(**_args(P), linear_solver="qr")


def test_batched_shapes_checked():
    Pb = random_lcp_batch(np.random.default_rng(1), 3, 4, 5)
    with pytest.raises(ValueError, match="^f "):
        solve_batch(Pb.E, Pb.F, Pb.G, Pb.H, Pb.f[:4], Pb.h)
    with pytest.raises(ValueError, match="^G "):
        solve_batch(Pb.E, Pb.F, Pb.G[:4], Pb.H, Pb.f, Pb.h)
    with pytest.raises(ValueError, match="^E "):
        solve_batch(Pb.E[0], Pb.F, Pb.G, Pb.H, Pb.f, Pb.h)


def test_singular_E_rejected_by_structured_but_dense_works(P):
    E = P.E.copy()
    E[0] = 0.0
    with pytest.raises(ValueError, match="E is singular"):
        FactoredLcp(E, P.F, P.G, P.H)
    R = solve(E, P.F, P.G, P.H, P.f, P.h, linear_solver="dense")
    assert np.isfinite(R.x).all()  # the full KKT may still be regular


def test_infeasible_lcp_reports_non_converged_without_nan():
    # z = M y + q with M = -I, q = -1: z = -y - 1 < 0 for every y >= 0: infeasible
    m = 3
    for solver in ("structured", "dense"):
        R = solve(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((m, 0)), np.eye(m), np.zeros(0),
                  np.ones(m), options=LcpSolverOptions(max_iterations=60), linear_solver=solver)
        assert R.status != LcpStatus.CONVERGED
        assert R.iterations <= 60
        assert np.isfinite(R.y).all() and np.isfinite(R.z).all() and np.isfinite(R.residual)


def test_singular_newton_matrix_is_a_status_not_an_exception():
    # E = F = G = H = 0 with n = 1: the x column of the Newton matrix is zero
    R = solve(np.zeros((1, 1)), np.zeros((1, 2)), np.zeros((2, 1)), np.zeros((2, 2)),
              np.ones(1), np.ones(2), linear_solver="dense")
    assert R.status == LcpStatus.NUMERICAL_FAILURE
    assert np.isfinite(R.x).all() and np.isfinite(R.y).all()


def test_batch_with_one_bad_problem_keeps_the_others():
    Pb = random_lcp_batch(np.random.default_rng(2), 0, 3, 4)
    H = Pb.H.copy()
    h = Pb.h.copy()
    H[1] = np.eye(3)
    h[1] = 1.0  # infeasible member
    R = solve_batch(Pb.E, Pb.F, Pb.G, H, Pb.f, h, options=LcpSolverOptions(max_iterations=50))
    assert R.status[1] != LcpStatus.CONVERGED
    assert np.all(R.status[[0, 2, 3]] == LcpStatus.CONVERGED)
    np.testing.assert_allclose(R.y[[0, 2, 3]], Pb.y[[0, 2, 3]], atol=1e-6)
