"""Names of the baseline controllers (no pydrake import: the CLI's ``--controller`` choices).

The (scenario, controller) pairs offered are :data:`cimpc_drake.diagrams.baselines.BASELINES`.
"""

#: controller name -> what it is and where it runs (``cimpc`` is CI-MPC itself)
CONTROLLERS = {
    "cimpc": "contact-implicit MPC (every scenario)",
    "miqp": "hybrid MPC by MIQP on the PWA pendulum between walls (pushbot-push; Table I)",
    "raibert": "Raibert hopping (hopper-in-place, hopper-forward, hopper3d-forward; Table II)",
    "pratt": "Pratt's virtual-model-control walking state machine (biped-walk; Table III)",
    "convex-mpc": "convex MPC of a single rigid body, fixed contact schedule (go1-trot, go1-stand, go1-step; Di Carlo 2018)",
}

__all__ = ["CONTROLLERS", "controller_help"]


def controller_help() -> str:
    """One line per controller for ``--help``."""
    return "; ".join(f"{k}: {v}" for k, v in CONTROLLERS.items())
