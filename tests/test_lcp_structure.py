"""The structured (Schur-complement) Newton solve against the dense LU reference."""

import numpy as np
import pytest

from cimpc_drake.lcp import DenseKkt, FactoredLcp, LcpSolverOptions, StructuredKkt
from cimpc_drake.lcp.testing import random_lcp_batch


@pytest.mark.parametrize("mode", ["converge", "relaxed"])
@pytest.mark.parametrize("n,m", [(2, 8), (4, 4), (7, 6), (9, 16), (11, 16), (18, 24)])
def test_structured_equals_dense_at_every_iteration(n, m, mode):
    rng = np.random.default_rng(n * 100 + m)
    P = random_lcp_batch(rng, n, m, 40, degenerate_probability=0.2)
    lcp = FactoredLcp(P.E, P.F, P.G, P.H, batched=True)
    trace = []
    lcp.solve(P.f, P.h, options=LcpSolverOptions(mode=mode), trace=trace)
    checked = 0
    for idx, w in trace:
        mats = lcp.matrices.take(idx)
        y, z = w[:, n : n + m], w[:, n + m :]
        sk, dk = StructuredKkt(mats), DenseKkt(mats)
        k = len(idx)
        a = [rng.standard_normal((k, s, 3)) for s in (n, m, m)]
        ds = np.concatenate(sk.factor(y, z).solve(*a), axis=1)
        dd = np.concatenate(dk.factor(y, z).solve(*a), axis=1)
        cond = np.linalg.cond(sk.condensed_matrix(y, z))
        rel = np.linalg.norm(ds - dd, axis=(1, 2)) / np.linalg.norm(dd, axis=(1, 2))
        sel = cond < 1e8
        checked += sel.sum()
        assert np.all(rel[sel] <= 1e-10), rel[sel].max()
    assert checked > 100


def test_newton_step_is_the_dense_newton_step():
    """The solver's fused predictor/corrector path (prepare/step) equals the general solve."""
    rng = np.random.default_rng(0)
    n, m = 5, 7
    P = random_lcp_batch(rng, n, m, 6)
    sk = StructuredKkt(FactoredLcp(P.E, P.F, P.G, P.H, batched=True).matrices)
    y, z = rng.uniform(1e-6, 2, (6, m)), rng.uniform(1e-6, 2, (6, m))
    r1, r2, a3 = rng.standard_normal((6, n)), rng.standard_normal((6, m)), rng.standard_normal((6, m))
    fac = sk.factor(y, z)
    fac.prepare(r1, r2)
    fast = np.concatenate(fac.step(a3), axis=1)
    ref = np.concatenate(fac.solve(-r1[..., None], -r2[..., None], a3[..., None]), axis=1)[..., 0]
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-12)
