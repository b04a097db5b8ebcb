"""Drake systems: the LCP simulator, the CI-MPC controller, robot inputs and contact forces on a MultibodyPlant."""

from .body_torques import AddRobotInputs, BodyTorqueApplier
from .cimpc_controller import AddCiMpcController, CiMpcConfig, CiMpcController
from .contact_forces import AddContactForceReporter, ContactForceReporter
from .lcp_simulator import AddLcpSimulator, LcpSimulator

__all__ = ["AddCiMpcController", "AddContactForceReporter", "AddLcpSimulator", "AddRobotInputs",
           "BodyTorqueApplier", "CiMpcConfig", "CiMpcController", "ContactForceReporter", "LcpSimulator"]
