"""Drake systems: the LCP simulator, robot inputs on a MultibodyPlant (and, later, the CI-MPC controller, estimator, low-level control)."""

from .body_torques import AddRobotInputs, BodyTorqueApplier
from .lcp_simulator import AddLcpSimulator, LcpSimulator

__all__ = ["AddLcpSimulator", "AddRobotInputs", "BodyTorqueApplier", "LcpSimulator"]
