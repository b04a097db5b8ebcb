"""LcpSimulator: the paper's simulator as a Drake LeafSystem (§V-A).

Discrete state (q_prev, q); every ``time_step`` it steps the nonlinear
contact dynamics of eq. 11 (:func:`cimpc_drake.contact.dynamics.nonlinear_step`)
to complementarity ``kappa`` (1e-6 by default).

Ports:
    input  ``u``        (nu)  inputs as forces/torques, held over the step.
    input  ``impulse``  (nq)  external generalised impulse applied in the step
                              (disturbances, pushes); optional.
    output ``state``    (2 nq) plant-style (q, v), v = (q − q_prev)/h.
    output ``contact_forces`` (nc (1 + d)) normal then friction forces (N)
                              (impulses of the last step / h).
    output ``normal_forces`` (nc) the normal forces alone (N), one per contact
                              in contact order: what the controller's
                              ``contact_forces`` input takes, and what the
                              MultibodyPlant's ContactForceReporter outputs.
    output ``diagnostics`` (4) named by :data:`SIM_DIAGNOSTICS`: status of the
                              last step (0 = converged; a negative value: the
                              nonlinear iteration failed and the partially
                              linearised step of eq. 12 was taken; 3: no
                              solution, the configuration was held), LCP
                              iterations, fixed-point iterations, energy_scale
                              (1: the step as solved; α < 1: shortened so that
                              it creates no energy).

The whole memory of the simulator is its discrete state (including the warm
start of the next step: whether the last step converged, in which case the next
nonlinear solve starts from the current configuration and first tries the last
step's active set, whose LCP iterate (y, z) is kept there too), so several
contexts of one diagram run independently.
A failed step (no convergence) keeps the finite iterate the solver returned
(or holds the state if it has none) and is reported on ``diagnostics``; it
never raises inside a Simulator run.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from cimpc_drake.contact.dynamics import ContactLayout, nonlinear_step

__all__ = ["LcpSimulator", "AddLcpSimulator", "SIM_DIAGNOSTICS"]

#: names of the ``diagnostics`` output entries, in order
SIM_DIAGNOSTICS = ("step_status", "lcp_iterations", "fixed_point_iterations", "energy_scale")


class LcpSimulator(LeafSystem):
    """Nonlinear complementarity simulator of a ContactModel.

    Args:
        model: a ContactModel (e.g. ``PlantContactModel.from_spec(spec)``).
        time_step: h (s).
        kappa: complementarity tolerance of each step.
        q0, v0: default initial configuration and velocity.
        joint_limits: enforce the model's joint position limits (a
            ``PlantContactModel`` built without them is rebuilt with them by
            ``with_joint_limits``; the planner's model keeps its own setting).
        energy_guard: ``"always"`` (default): no step creates mechanical energy
            beyond the work of the inputs (:func:`~cimpc_drake.contact.dynamics.limit_energy`;
            the fraction of the step kept is the ``energy_scale`` diagnostic);
            ``"fallback"``: only failed steps are guarded; ``"off"``.
        picard_iterations: fixed-point iterations with the terms held at the iterate before
            the Newton (first-order) ones (:func:`~cimpc_drake.contact.dynamics.nonlinear_step`).
            Six by default: on the scenarios a step that needs a fifth or sixth iteration
            converges as well with it as with a Newton one, which costs 2 nq plant
            evaluations (same iteration counts, 1.5× fewer CPU seconds per step on the
            biped and quadruped, results equal to 1e-10).
    """

    def __init__(self, model, time_step: float, *, kappa: float = 1e-6, q0=None, v0=None,
                 joint_limits: bool = True, energy_guard: str = "always", picard_iterations: int = 6):
        super().__init__()
        if not (isinstance(time_step, (int, float)) and np.isfinite(time_step) and time_step > 0):
            raise ValueError(f"time_step must be positive, got {time_step!r}")
        if not (np.isfinite(kappa) and kappa > 0):
            raise ValueError(f"kappa must be positive, got {kappa!r}")
        if not isinstance(joint_limits, bool):
            raise ValueError(f"joint_limits must be a bool, got {joint_limits!r}")
        if energy_guard not in ("off", "fallback", "always"):
            raise ValueError(f"energy_guard must be 'off', 'fallback' or 'always', got {energy_guard!r}")
        if isinstance(picard_iterations, bool) or not isinstance(picard_iterations, int) or picard_iterations < 0:
            raise ValueError(f"picard_iterations must be a non-negative integer, got {picard_iterations!r}")
        self.picard_iterations = picard_iterations
        if joint_limits and hasattr(model, "with_joint_limits"):
            model = model.with_joint_limits()
        self.model = model
        self.energy_guard = energy_guard
        self.h = float(time_step)
        self.kappa = float(kappa)
        nq, nu, nc = model.nq, model.nu, model.nc
        self.layout = ContactLayout(nc, model.friction_directions)
        self._nf = nc * (1 + model.friction_directions)
        q0 = np.zeros(nq) if q0 is None else self._vec("q0", q0, nq)
        v0 = np.zeros(nq) if v0 is None else self._vec("v0", v0, nq)
        # discrete state: [q_prev, q, contact impulses (γ, β), diagnostics (4), warm (0/1), y, z]
        nf, nd = self._nf, len(SIM_DIAGNOSTICS)
        self._q_prev, self._q = slice(0, nq), slice(nq, 2 * nq)
        self._lam = slice(2 * nq, 2 * nq + nf)
        self._dg = slice(2 * nq + nf, 2 * nq + nf + nd)
        self._warm = 2 * nq + nf + nd  # 1: the last step converged, warm-start the next from q
        # the last step's LCP iterate (y, z) (full layout, m each): its active set is tried first
        ml = ContactLayout(nc, model.friction_directions, getattr(model, "nl", 0)).m
        self._y = slice(self._warm + 1, self._warm + 1 + ml)
        self._z = slice(self._warm + 1 + ml, self._warm + 1 + 2 * ml)
        x0 = np.concatenate([q0 - self.h * v0, q0, np.zeros(nf + nd + 1 + 2 * ml)])
        self._xd = self.DeclareDiscreteState(BasicVector(x0))
        self.u_port = self.DeclareVectorInputPort("u", nu)
        self.impulse_port = self.DeclareVectorInputPort("impulse", nq)
        xd = {self.xd_ticket()}
        self.state_port = self.DeclareVectorOutputPort("state", 2 * nq, self.CalcState, prerequisites_of_calc=xd)
        self.contact_forces_port = self.DeclareVectorOutputPort(
            "contact_forces", self._nf, self.CalcContactForces, prerequisites_of_calc=xd)
        self.normal_forces_port = self.DeclareVectorOutputPort(
            "normal_forces", nc, self.CalcNormalForces, prerequisites_of_calc=xd)
        self.diagnostics_port = self.DeclareVectorOutputPort(
            "diagnostics", nd, self.CalcDiagnostics, prerequisites_of_calc=xd)
        self.DeclarePeriodicDiscreteUpdateEvent(self.h, 0.0, self.Update)

    @staticmethod
    def _vec(name, v, n):
        a = np.asarray(v, dtype=float)
        if a.shape != (n,) or not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be a finite vector of shape ({n},), got {np.shape(v)}")
        return a

    def SetInitialState(self, context, q, v=None) -> None:
        """Set (q, v) in ``context`` (this system's context)."""
        nq = self.model.nq
        q = self._vec("q", q, nq)
        v = np.zeros(nq) if v is None else self._vec("v", v, nq)
        x = context.get_mutable_discrete_state(self._xd).get_mutable_value()
        x[self._q_prev] = q - self.h * v
        x[self._q] = q
        x[2 * nq :] = 0.0  # impulses, diagnostics, no warm start

    def Update(self, context, discrete_state) -> None:
        """One step of the nonlinear contact dynamics (eq. 11) with the held inputs and impulse."""
        nq, nu = self.model.nq, self.model.nu
        x = context.get_discrete_state(self._xd).get_value()
        q_prev, q = x[self._q_prev], x[self._q]
        warm = (SimpleNamespace(q_next=q, y=x[self._y], z=x[self._z])  # the last step's result
                if x[self._warm] > 0 else None)
        u = self.u_port.Eval(context) if self.u_port.HasValue(context) else np.zeros(nu)
        j = self.impulse_port.Eval(context) if self.impulse_port.HasValue(context) else None
        out = x.copy()
        if not np.all(np.isfinite(u)):
            u = np.zeros(nu)  # a non-finite command is treated as zero; reported below
        try:
            r = nonlinear_step(self.model, q_prev, q, u, self.h, impulse=j, kappa=self.kappa, warm=warm,
                               energy_guard=self.energy_guard, picard_iterations=self.picard_iterations)
        except ValueError:
            r = None
        if r is not None and np.all(np.isfinite(r.q_next)):
            out[self._q_prev], out[self._q] = q, r.q_next
            out[self._lam] = np.concatenate([r.gamma, r.beta])
            code = 0 if r.converged else (-(int(r.status) or 1) if r.fallback else (int(r.status) or 1))
            out[self._dg] = (code, r.lcp_iterations, r.fixed_point_iterations, r.energy_scale)
            out[self._warm] = 1.0 if r.converged else 0.0
            if r.converged and r.y is not None:
                out[self._y], out[self._z] = r.y, r.z
        else:  # hold the configuration (zero velocity) and report the failure
            out[self._q_prev], out[self._q] = q, q
            out[self._lam] = 0.0
            out[self._dg] = (3, 0, 0, 0.0)
            out[self._warm] = 0.0
        discrete_state.get_mutable_vector(self._xd).SetFromVector(out)

    def CalcState(self, context, output) -> None:
        """(q, v), v = (q − q_prev) / h."""
        x = context.get_discrete_state(self._xd).get_value()
        output.SetFromVector(np.concatenate([x[self._q], (x[self._q] - x[self._q_prev]) / self.h]))

    def CalcContactForces(self, context, output) -> None:
        """Contact impulses of the last step divided by h (N)."""
        x = context.get_discrete_state(self._xd).get_value()
        output.SetFromVector(x[self._lam] / self.h)

    def CalcNormalForces(self, context, output) -> None:
        """Normal contact forces of the last step (N): γ / h."""
        x = context.get_discrete_state(self._xd).get_value()
        output.SetFromVector(x[self._lam][: self.model.nc] / self.h)  # (γ, β): γ first

    def CalcDiagnostics(self, context, output) -> None:
        """Diagnostics of the last step (:data:`SIM_DIAGNOSTICS`)."""
        output.SetFromVector(context.get_discrete_state(self._xd).get_value()[self._dg])


def AddLcpSimulator(builder, model, time_step: float, *, name: str = "lcp_simulator", **kwargs) -> LcpSimulator:
    """Add an :class:`LcpSimulator` called ``name`` to ``builder`` and return it."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    sim = builder.AddSystem(LcpSimulator(model, time_step, **kwargs))
    sim.set_name(name)
    return sim
