"""ContactForceReporter: per-contact normal forces of a MultibodyPlant, in a robot's contact order.

Makes a Drake-plant diagram log the same quantity as the LcpSimulator's
``contact_forces`` output (its first nc entries): the normal force magnitude
of each named contact point (the contact spheres carry the contact names).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

__all__ = ["ContactForceReporter", "AddContactForceReporter"]


class ContactForceReporter(LeafSystem):
    """Input ``contact_results`` (abstract ContactResults); output ``normal_forces`` (nc)."""

    def __init__(self, plant, scene_graph, contact_names):
        super().__init__()
        self._names = list(contact_names)
        self._index = {n: i for i, n in enumerate(self._names)}
        self._inspector = scene_graph.model_inspector()
        self._plant = plant
        self.results_port = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate())
        self.DeclareVectorOutputPort("normal_forces", len(self._names), self.Calc)
        self._cache = {}

    def _contact_of(self, geometry_id):
        key = geometry_id
        if key not in self._cache:
            name = self._inspector.GetName(geometry_id).split("::")[-1]
            self._cache[key] = self._index.get(name)
        return self._cache[key]

    def Calc(self, context, output) -> None:
        """Normal contact force (N) per contact, summed over its point pairs."""
        results = self.results_port.Eval(context)
        f = np.zeros(len(self._names))
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            pp = info.point_pair()
            n = abs(float(info.contact_force() @ pp.nhat_BA_W))
            for g in (pp.id_A, pp.id_B):
                k = self._contact_of(g)
                if k is not None:
                    f[k] += n
        output.SetFromVector(f)


def AddContactForceReporter(builder, plant, scene_graph, contact_names) -> ContactForceReporter:
    """Add a :class:`ContactForceReporter` connected to ``plant``'s contact results."""
    rep = builder.AddSystem(ContactForceReporter(plant, scene_graph, contact_names))
    builder.Connect(plant.get_contact_results_output_port(), rep.results_port)
    return rep
