"""Differentiable interior-point solver for linear complementarity problems.

Problems of the paper's form (13):

    E x + F y + f = 0,   G x + H y + z + h = 0,   y ∘ z = 0,   y, z >= 0.

Main entry points: :func:`solve` (one problem), :func:`solve_batch` (a stack
with a leading batch axis), :class:`FactoredLcp` (fixed matrices factorised
once, new vectors per call: the CI-MPC pattern), and
:meth:`LcpResult.sensitivity` / :meth:`LcpResult.derivatives` for implicit
derivatives (eqs. 15-17).  Every data set is equilibrated once (Ruiz scaling,
:mod:`cimpc_drake.lcp.scaling`); results are in the caller's units.
"""

from .data import LcpMatrices, residual
from .kkt import DenseKkt, StructuredKkt
from .polish import polish
from .scaling import LcpScaling, ruiz_scaling
from .solver import (
    FactoredLcp,
    LcpDerivatives,
    LcpResult,
    LcpSolverOptions,
    LcpStatus,
    solve,
    solve_batch,
)

__all__ = [
    "DenseKkt",
    "FactoredLcp",
    "LcpDerivatives",
    "LcpMatrices",
    "LcpResult",
    "LcpScaling",
    "LcpSolverOptions",
    "LcpStatus",
    "StructuredKkt",
    "polish",
    "residual",
    "ruiz_scaling",
    "solve",
    "solve_batch",
]
