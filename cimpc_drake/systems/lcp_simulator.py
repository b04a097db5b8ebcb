"""LcpSimulator: the paper's simulator as a Drake LeafSystem (§V-A).

Discrete state (q_prev, q); every ``time_step`` it steps the nonlinear
contact dynamics of eq. 11 (:func:`cimpc_drake.contact.dynamics.nonlinear_step`)
to complementarity ``kappa`` (1e-6 by default).

Ports:
    input  ``u``        (nu)  inputs as forces/torques, held over the step.
    input  ``impulse``  (nq)  external generalised impulse applied in the step
                              (disturbances, pushes); optional.
    output ``state``    (2 nq) plant-style (q, v), v = (q − q_prev)/h.
    output ``contact_forces`` (nc (1 + d)) normal then friction forces
                              (impulses of the last step / h).
    output ``diagnostics`` (3) [status of the last step (0 = converged; a
                              negative value: the nonlinear iteration failed and
                              the partially linearised step of eq. 12 was taken),
                              LCP iterations, fixed-point iterations].
A failed step (no convergence) keeps the finite iterate the solver returned
(or holds the state if it has none) and is reported on ``diagnostics``; it
never raises inside a Simulator run.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from cimpc_drake.contact.dynamics import ContactLayout, nonlinear_step

__all__ = ["LcpSimulator", "AddLcpSimulator"]


class LcpSimulator(LeafSystem):
    """Nonlinear complementarity simulator of a ContactModel.

    Args:
        model: a ContactModel (e.g. ``PlantContactModel.from_spec(spec)``).
        time_step: h (s).
        kappa: complementarity tolerance of each step.
        q0, v0: default initial configuration and velocity.
    """

    def __init__(self, model, time_step: float, *, kappa: float = 1e-6, q0=None, v0=None):
        super().__init__()
        if not (isinstance(time_step, (int, float)) and np.isfinite(time_step) and time_step > 0):
            raise ValueError(f"time_step must be positive, got {time_step!r}")
        if not (np.isfinite(kappa) and kappa > 0):
            raise ValueError(f"kappa must be positive, got {kappa!r}")
        self.model = model
        self.h = float(time_step)
        self.kappa = float(kappa)
        nq, nu, nc = model.nq, model.nu, model.nc
        self.layout = ContactLayout(nc, model.friction_directions)
        self._nf = nc * (1 + model.friction_directions)
        q0 = np.zeros(nq) if q0 is None else self._vec("q0", q0, nq)
        v0 = np.zeros(nq) if v0 is None else self._vec("v0", v0, nq)
        x0 = np.concatenate([q0 - self.h * v0, q0, np.zeros(self._nf + 3)])
        # discrete state: [q_prev, q, contact impulses (γ, β), diagnostics (3)]
        self._xd = self.DeclareDiscreteState(BasicVector(x0))
        self.u_port = self.DeclareVectorInputPort("u", nu)
        self.impulse_port = self.DeclareVectorInputPort("impulse", nq)
        xd = {self.xd_ticket()}
        self.state_port = self.DeclareVectorOutputPort("state", 2 * nq, self.CalcState, prerequisites_of_calc=xd)
        self.contact_forces_port = self.DeclareVectorOutputPort(
            "contact_forces", self._nf, self.CalcContactForces, prerequisites_of_calc=xd)
        self.diagnostics_port = self.DeclareVectorOutputPort(
            "diagnostics", 3, self.CalcDiagnostics, prerequisites_of_calc=xd)
        self.DeclarePeriodicDiscreteUpdateEvent(self.h, 0.0, self.Update)
        self._warm = None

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
        x[:nq] = q - self.h * v
        x[nq : 2 * nq] = q
        x[2 * nq :] = 0.0
        self._warm = None

    def Update(self, context, discrete_state) -> None:
        nq, nu = self.model.nq, self.model.nu
        x = context.get_discrete_state(self._xd).get_value()
        q_prev, q = x[:nq], x[nq : 2 * nq]
        u = self.u_port.Eval(context) if self.u_port.HasValue(context) else np.zeros(nu)
        j = self.impulse_port.Eval(context) if self.impulse_port.HasValue(context) else None
        out = x.copy()
        if not np.all(np.isfinite(u)):
            u = np.zeros(nu)  # a non-finite command is treated as zero; reported below
        try:
            r = nonlinear_step(self.model, q_prev, q, u, self.h, impulse=j, kappa=self.kappa, warm=self._warm)
        except ValueError:
            r = None
        if r is not None and np.all(np.isfinite(r.q_next)):
            out[:nq], out[nq : 2 * nq] = q, r.q_next
            out[2 * nq : 2 * nq + self._nf] = np.concatenate([r.gamma, r.beta])
            code = 0 if r.converged else (-(int(r.status) or 1) if r.fallback else (int(r.status) or 1))
            out[-3:] = (code, r.lcp_iterations, r.fixed_point_iterations)
            self._warm = r if r.converged else None
        else:  # hold the configuration (zero velocity) and report the failure
            out[:nq], out[nq : 2 * nq] = q, q
            out[2 * nq : 2 * nq + self._nf] = 0.0
            out[-3:] = (3, 0, 0)
            self._warm = None
        discrete_state.get_mutable_vector(self._xd).SetFromVector(out)

    def CalcState(self, context, output) -> None:
        nq = self.model.nq
        x = context.get_discrete_state(self._xd).get_value()
        output.SetFromVector(np.concatenate([x[nq : 2 * nq], (x[nq : 2 * nq] - x[:nq]) / self.h]))

    def CalcContactForces(self, context, output) -> None:
        nq = self.model.nq
        x = context.get_discrete_state(self._xd).get_value()
        output.SetFromVector(x[2 * nq : 2 * nq + self._nf] / self.h)

    def CalcDiagnostics(self, context, output) -> None:
        output.SetFromVector(context.get_discrete_state(self._xd).get_value()[-3:])


def AddLcpSimulator(builder, model, time_step: float, **kwargs) -> LcpSimulator:
    """Add an :class:`LcpSimulator` to ``builder`` and return it."""
    sim = builder.AddSystem(LcpSimulator(model, time_step, **kwargs))
    sim.set_name("lcp_simulator")
    return sim
