"""cimpc_drake: fast contact-implicit model predictive control as Drake systems.

Layers (lower never import higher): ``lcp`` (interior-point LCP solver),
``contact`` (contact dynamics from a MultibodyPlant), ``robots``,
``planning``, ``systems``.
"""

__version__ = "0.1.0"
