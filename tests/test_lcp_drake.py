"""Agreement with Drake's UnrevisedLemkeSolver on standard LCPs w = M y + q."""

import numpy as np
import pytest

from cimpc_drake.lcp import LcpSolverOptions, LcpStatus, solve
from cimpc_drake.lcp.testing import standard_lcp_to_form13

pytest.importorskip("pydrake")
from pydrake.solvers import MathematicalProgram, UnrevisedLemkeSolver  # noqa: E402


def _p_matrix(rng, m):
    L = rng.standard_normal((m, m)) / np.sqrt(m)
    K = rng.standard_normal((m, m)) / np.sqrt(m)
    return L @ L.T + 0.1 * np.eye(m) + 0.5 * (K - K.T)  # positive definite => P-matrix


@pytest.mark.parametrize("m", [4, 8, 16, 24])
def test_matches_lemke(m):
    rng = np.random.default_rng(m)
    lemke = UnrevisedLemkeSolver()
    opts = LcpSolverOptions(kappa_tol=1e-13, residual_tol=1e-12)
    compared = 0
    for _ in range(60):
        M, q = _p_matrix(rng, m), rng.standard_normal(m)
        prog = MathematicalProgram()
        y = prog.NewContinuousVariables(m, "y")
        prog.AddLinearComplementarityConstraint(M, q, y)
        res = lemke.Solve(prog)
        R = solve(*standard_lcp_to_form13(M, q), options=opts)
        assert R.status == LcpStatus.CONVERGED
        if res.is_success():
            compared += 1
            np.testing.assert_allclose(R.y, res.GetSolution(y), atol=1e-6, rtol=0)
    assert compared >= 50
