"""Baseline controllers side by side with CI-MPC (issue 17; paper Tables I-III).

* :mod:`.pwa_pendulum`, :mod:`.miqp`, :mod:`.miqp_controller`: hybrid MPC by MIQP (big-M) of the
  pendulum between stiff walls (Table I); SCIP via PySCIPOpt (``pip install 'cimpc_drake[baselines]'``),
  Gurobi when ``gurobipy`` is installed and its licence takes the problem.
* :mod:`.raibert`: Raibert's hopping controller for the planar hopper (Table II).

Scenarios using them: ``cimpc_drake.diagrams.baselines`` (``cimpc run SCENARIO --controller NAME``).

* :mod:`.pratt`: Pratt's virtual-model-control walking state machine for the planar biped (Table III).
* :mod:`.registry`: the controller names (``--controller``), importable without pydrake.
* :mod:`.convex_mpc`: convex MPC (Di Carlo et al. 2018) of the Go1's single rigid body on a fixed
  contact schedule, the point-foot controller; :mod:`.convex_mpc_plan`: the same QP as a planner
  whose Plan drives the full Go1 through the low-level force controller.

The names below load their modules on first use (``cimpc --help`` does not import pydrake).
"""

import importlib

_WHERE = {
    "HybridMpcProblem": "miqp", "MiqpSolution": "miqp", "make_solver": "miqp", "solve_by_enumeration": "miqp",
    "MiqpConfig": "miqp_controller", "MiqpController": "miqp_controller", "PwaPendulumSimulator": "miqp_controller",
    "PendulumWallsParams": "pwa_pendulum", "PwaPendulum": "pwa_pendulum",
    "RaibertConfig": "raibert", "RaibertHopperController": "raibert",
    "PrattConfig": "pratt", "PrattWalkingController": "pratt",
    "ConvexMpcConfig": "convex_mpc", "ConvexMpcController": "convex_mpc", "ConvexMpcQp": "convex_mpc",
    "ConvexMpcPlanner": "convex_mpc_plan",
}

__all__ = list(_WHERE)


def __getattr__(name):
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
