"""Robot inputs on a MultibodyPlant: joint actuation plus idealised body torques.

A robot's inputs (``spec.inputs``) mix actuated joints and idealised
:class:`~cimpc_drake.contact.points.BodyTorqueInput` s (the planar hopper's body
torque: its pitch joint is unactuated). ``add_robot_plant`` only adds the
joint actuators, so a MultibodyPlant has no port for the body torques; the
:class:`BodyTorqueApplier` maps the robot's input vector onto the plant's two
input ports:

* ``spatial_forces`` -> ``plant.get_applied_spatial_force_input_port()``: one
  ``ExternallyAppliedSpatialForce`` per BodyTorqueInput, a pure torque
  ``u_k R_WB axis_k`` (world frame) on the body, no force;
* ``actuation`` -> ``plant.get_actuation_input_port(model_instance)``: the joint
  inputs reordered into the model instance's actuator order.

This is the same input map as ``PlantContactModel`` (``B`` column of a body
torque: ``J_w^T (R_WB axis)``), so one input vector drives both the
MultibodyPlant and the LcpSimulator identically.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from cimpc_drake.contact.points import BodyTorqueInput

__all__ = ["BodyTorqueApplier", "AddRobotInputs"]


class BodyTorqueApplier(LeafSystem):
    """Maps a robot input vector (``inputs`` order) to MultibodyPlant actuation and body torques.

    Args:
        plant: the finalized MultibodyPlant (double) the outputs are connected to.
        inputs: the robot's inputs in input order (``spec.inputs``): actuated joint
            names or :class:`BodyTorqueInput`.
        model_instance: the robot's model instance (bodies, joints and the
            actuation port are looked up there).

    Ports:
        input  ``u`` (nu): inputs as forces/torques (N, N m).
        input  ``body_poses`` (abstract): ``plant.get_body_poses_output_port()``.
        output ``spatial_forces`` (abstract list of ExternallyAppliedSpatialForce).
        output ``actuation`` (na): actuation of ``model_instance`` in actuator order.

    Raises:
        ValueError: an input joint/body is missing, a joint has no actuator, or an
            actuator of the model instance is not listed in ``inputs``.
    """

    def __init__(self, plant, inputs, model_instance):
        super().__init__()
        if not plant.is_finalized():
            raise ValueError("plant must be finalized")
        inputs = tuple(inputs)
        self.nu = len(inputs)
        act_idx = list(plant.GetJointActuatorIndices(model_instance))
        joint_to_slot = {plant.get_joint_actuator(a).joint().name(): k for k, a in enumerate(act_idx)}
        self.na = len(act_idx)
        model = plant.GetModelInstanceName(model_instance)
        self._joint_cols: list[tuple[int, int]] = []  # (input index, actuation slot)
        self._torques: list[tuple[int, object, np.ndarray]] = []  # (input index, BodyIndex, axis)
        for k, u in enumerate(inputs):
            if isinstance(u, BodyTorqueInput):
                if not plant.HasBodyNamed(u.body, model_instance):
                    raise ValueError(f"input {u.name!r}: body {u.body!r} not found in model {model!r}")
                body = plant.GetBodyByName(u.body, model_instance)
                self._torques.append((k, body.index(), np.array(u.axis, dtype=float)))
            elif isinstance(u, str):
                if u not in joint_to_slot:
                    raise ValueError(f"input joint {u!r} has no actuator in model {model!r}")
                self._joint_cols.append((k, joint_to_slot[u]))
            else:
                raise ValueError(f"inputs: expected joint names or BodyTorqueInput, got {u!r}")
        listed = {slot for _, slot in self._joint_cols}
        missing = [j for j, s in joint_to_slot.items() if s not in listed]
        if missing:
            raise ValueError(f"actuated joint(s) {', '.join(missing)} of model {model!r} are not in inputs")
        self._ju = np.array([k for k, _ in self._joint_cols], dtype=int)
        self._ja = np.array([s for _, s in self._joint_cols], dtype=int)

        self.u_port = self.DeclareVectorInputPort("u", self.nu)
        self.body_poses_port = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self.spatial_forces_port = self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self.CalcSpatialForces,
            prerequisites_of_calc={
                self.input_port_ticket(self.u_port.get_index()),
                self.input_port_ticket(self.body_poses_port.get_index()),
            },
        )
        self.actuation_port = self.DeclareVectorOutputPort(
            "actuation", self.na, self.CalcActuation,
            prerequisites_of_calc={self.input_port_ticket(self.u_port.get_index())},
        )

    def _u(self, context) -> np.ndarray:
        return self.u_port.Eval(context) if self.u_port.HasValue(context) else np.zeros(self.nu)

    def CalcSpatialForces(self, context, output) -> None:
        """The externally applied spatial forces: each body torque's input about its axis, world frame."""
        forces = []
        if self._torques:
            u = self._u(context)
            poses = self.body_poses_port.Eval(context)
            for k, body_index, axis in self._torques:
                f = ExternallyAppliedSpatialForce()
                f.body_index = body_index
                f.p_BoBq_B = np.zeros(3)
                tau_W = poses[int(body_index)].rotation().matrix() @ axis * float(u[k])
                f.F_Bq_W = SpatialForce(tau=tau_W, f=np.zeros(3))
                forces.append(f)
        output.set_value(forces)

    def CalcActuation(self, context, output) -> None:
        """The plant's actuation vector: the inputs of the actuated joints."""
        a = np.zeros(self.na)
        if self.na:
            a[self._ja] = self._u(context)[self._ju]
        output.SetFromVector(a)


def AddRobotInputs(builder, plant, spec, model_instance) -> BodyTorqueApplier:
    """Add a :class:`BodyTorqueApplier` for ``spec.inputs`` and wire it to ``plant``.

    Connects the plant's body poses to the applier and the applier's outputs to
    the plant's applied-spatial-force and actuation inputs (the actuation input
    only when the model instance has actuators). The applier's ``u`` input is
    left for the caller to connect (or export).
    """
    app = builder.AddSystem(BodyTorqueApplier(plant, spec.inputs, model_instance))
    app.set_name(f"{spec.name}_inputs")
    builder.Connect(plant.get_body_poses_output_port(), app.body_poses_port)
    builder.Connect(app.spatial_forces_port, plant.get_applied_spatial_force_input_port())
    if app.na:
        builder.Connect(app.actuation_port, plant.get_actuation_input_port(model_instance))
    return app
