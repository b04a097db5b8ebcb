"""Drake systems: the LCP simulator (and, later, the CI-MPC controller, estimator, low-level control)."""

from .lcp_simulator import AddLcpSimulator, LcpSimulator

__all__ = ["AddLcpSimulator", "LcpSimulator"]
