"""Baseline controllers side by side with CI-MPC (issue 17; paper Tables I-III).

* :mod:`.pwa_pendulum`, :mod:`.miqp`, :mod:`.miqp_controller`: hybrid MPC by MIQP (big-M) of the
  pendulum between stiff walls (Table I); SCIP via PySCIPOpt (``pip install 'cimpc_drake[baselines]'``),
  Gurobi when ``gurobipy`` is installed and its licence takes the problem.
* :mod:`.raibert`: Raibert's hopping controller for the planar hopper (Table II).

Scenarios using them: ``cimpc_drake.diagrams.baselines`` (``cimpc run SCENARIO --controller NAME``).
"""

from .miqp import HybridMpcProblem, MiqpSolution, make_solver, solve_by_enumeration
from .miqp_controller import MiqpConfig, MiqpController, PwaPendulumSimulator
from .pwa_pendulum import PendulumWallsParams, PwaPendulum
from .raibert import RaibertConfig, RaibertHopperController

__all__ = ["HybridMpcProblem", "MiqpSolution", "make_solver", "solve_by_enumeration", "MiqpConfig",
           "MiqpController", "PwaPendulumSimulator", "PendulumWallsParams", "PwaPendulum", "RaibertConfig",
           "RaibertHopperController"]
