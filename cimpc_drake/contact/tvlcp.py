"""Time-varying LCP about a reference trajectory (paper eqs. 19-21).

For each knot t of a reference q̄ (T + 2 configurations, inputs ū as impulses)
the terms of the step (q̄_t, q̄_{t+1}) → q̄_{t+2} are evaluated once, offline,
at the reference's next configuration q̄_{t+2} (see
:mod:`cimpc_drake.contact.dynamics`), and the solver's structure is
pre-factorised for every knot.  Online, a horizon of knots is one batched
interior-point solve

    q_{t+1} = LCP_t(q_{t−1}, q_t, u_t)                                         (21)

with its implicit derivatives ∂q_{t+1}/∂q_{t−1}, ∂q_{t+1}/∂q_t, ∂q_{t+1}/∂u_t
(eq. 17) and the contact impulses.  Nothing is re-linearised online.  The
per-contact height offsets a of eq. 38 are data of every evaluation.

Periodic references: a knot index k ≥ T maps to knot k mod T, with the
configurations shifted by −(k // T)·stride before the solve and the result
shifted back; exact when the dynamics are invariant to that shift (flat or
x-periodic terrain).
"""

from __future__ import annotations

import time
from dataclasses import dataclass


import numpy as np

from cimpc_drake.lcp import FactoredLcp, LcpSolverOptions
from cimpc_drake.lcp import kernel as _kernel

from .dynamics import ContactLayout, build_step_lcp, linearize_step

__all__ = ["TimeVaryingLcp", "HorizonStep"]



def _float_array(name: str, value) -> np.ndarray:
    """``value`` as a float array; a TypeError naming ``name`` when it is not numeric."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name} must be a numeric array ({e})") from None

@dataclass
class HorizonStep:
    """One batched evaluation of LCP_t over a horizon (leading axis H).

    Attributes:
        q_next: (H, nq) next configurations.
        dq_prev, dq, du: (H, nq, nq), (H, nq, nq), (H, nq, nu) Jacobians of
            q_next with respect to q_{t−1}, q_t and u_t.
        gamma, beta, psi: (H, nc), (H, nc·d), (H, nc) contact impulses and
            sliding speeds.
        status, iterations: per-knot solver status and iteration counts.
        result: the underlying batched :class:`~cimpc_drake.lcp.LcpResult`.
        knot_index: the wrapped knot indices of the evaluation (for
            :meth:`TimeVaryingLcp.differentiate`).
    """

    q_next: np.ndarray
    dq_prev: np.ndarray | None
    dq: np.ndarray | None
    du: np.ndarray | None
    gamma: np.ndarray
    beta: np.ndarray
    psi: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    result: object
    knot_index: np.ndarray | None = None


class TimeVaryingLcp:
    """Per-knot LCPs about a reference, pre-factorised (the offline part of §IV-B).

    Args:
        model: a ContactModel (e.g. :class:`PlantContactModel`).
        q_ref: (T + 2, nq) reference configurations; knot t maps
            (q_ref[t], q_ref[t+1], u_t) to q_ref[t+2].
        h: time step (s).
        friction: μ used by the planner (default: the model's), with either
            linearization (a friction margin: μ_plan < μ).
        stride: (nq,) shift of the configuration per period for periodic
            references (None: not periodic; knots past the end repeat the last).
        linear_solver: passed to :class:`~cimpc_drake.lcp.FactoredLcp`.
        u_ref, gamma_ref, beta_ref: (T, ·) reference input and contact impulses
            (zeros if None), the expansion point of the first-order model.
        linearization: ``"first_order"`` (default: the nonlinear step expanded
            to first order about the reference, :func:`linearize_step`, which
            keeps e.g. the gravity-torque gradient) or ``"frozen"`` (terms
            evaluated at the reference and held constant, :func:`build_step_lcp`).
    """

    def __init__(self, model, q_ref, h: float, *, friction: float | None = None, stride=None,
                 linear_solver: str = "structured", u_ref=None, gamma_ref=None, beta_ref=None,
                 linearization: str = "first_order"):
        q_ref = np.asarray(q_ref, dtype=float)
        nq, nu = model.nq, model.nu
        if q_ref.ndim != 2 or q_ref.shape[1] != nq or q_ref.shape[0] < 3:
            raise ValueError(f"q_ref must have shape (T + 2, {nq}) with T >= 1, got {q_ref.shape}")
        if not np.all(np.isfinite(q_ref)):
            raise ValueError("q_ref contains NaN or Inf")
        if not (np.isfinite(h) and h > 0):
            raise ValueError(f"h must be a positive time step, got {h!r}")
        mu = model.friction if friction is None else float(friction)
        if not (np.isfinite(mu) and mu > 0):
            raise ValueError(f"friction must be positive, got {friction!r}")
        if stride is not None:
            stride = np.asarray(stride, dtype=float)
            if stride.shape != (nq,) or not np.all(np.isfinite(stride)):
                raise ValueError(f"stride must be a finite vector of shape ({nq},)")
        if linearization not in ("first_order", "frozen"):
            raise ValueError(f"linearization must be 'first_order' or 'frozen', got {linearization!r}")
        self.model, self.h, self.friction, self.stride = model, float(h), mu, stride
        self.linearization = linearization
        self.nq, self.nu, self.nc = nq, nu, model.nc
        self.layout = ContactLayout(model.nc, model.friction_directions, getattr(model, "nl", 0))
        self.q_ref = q_ref
        T = q_ref.shape[0] - 2
        self.T = T
        m = self.layout.m
        nth = 2 * nq + nu
        E, F, G, H = (np.empty((T, nq, nq)), np.empty((T, nq, m)), np.empty((T, m, nq)), np.empty((T, m, m)))
        self.f0, self.Df = np.empty((T, nq)), np.empty((T, nq, nth))
        self.h0, self.Dh = np.empty((T, m)), np.empty((T, m, nth))
        d = model.friction_directions
        refs = {}
        for name, val, cols in (("u_ref", u_ref, nu), ("gamma_ref", gamma_ref, model.nc),
                                ("beta_ref", beta_ref, model.nc * d)):
            a = np.zeros((T, cols)) if val is None else np.asarray(val, dtype=float)
            if a.shape != (T, cols) or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be finite with shape ({T}, {cols})")
            refs[name] = a
        for t in range(T):
            q_lin = q_ref[t + 2]
            if linearization == "first_order":
                s = linearize_step(model, q_ref[t], q_ref[t + 1], q_lin, refs["u_ref"][t],
                                   refs["gamma_ref"][t], refs["beta_ref"][t], h, friction=mu)
            else:
                terms = model.evaluate(q_lin, (q_lin - q_ref[t + 1]) / h)
                s = build_step_lcp(terms, h, mu, q_lin, d)
            E[t], F[t], G[t], H[t] = s.E, s.F, s.G, s.H
            self.f0[t], self.Df[t], self.h0[t], self.Dh[t] = s.f0, s.Df, s.h0, s.Dh
        self.lcp = FactoredLcp(E, F, G, H, batched=True, linear_solver=linear_solver)
        self._window_key = None
        self._window = None
        self._ext = None  # (indices, batch, f0, Df, h0, Dh) of the extended batch (see _take_window)
        self._windows: dict = {}
        self._window_idx = None
        self._knots_key = None  # the last evaluation's knots and their (index, periods, shift)
        self._knots_val = None
        self._ext_kernel = None  # the extended batch as the kernel reads it (see kernel_horizon)
        self._horizons: dict = {}  # (first wrapped knot, H) -> the knots' kernel data (see kernel_horizon)

    def knot_index(self, knots) -> tuple[np.ndarray, np.ndarray]:
        """(knot in [0, T), number of whole periods) for absolute knot indices."""
        try:
            k = np.asarray(knots, dtype=np.int64)
        except (TypeError, ValueError) as e:
            raise TypeError(f"knots must be an array of integer knot indices ({e})") from None
        if k.ndim != 1:
            raise ValueError(f"knots must be a 1-D array of knot indices, got shape {k.shape}")
        if np.any(k < 0):
            raise ValueError("knots must be non-negative")
        if self.stride is None:
            return np.minimum(k, self.T - 1), np.zeros_like(k)
        return k % self.T, k // self.T

    def _sub(self, idx: np.ndarray) -> tuple:
        """The sub-batch of the knots ``idx`` and their data (f0, Df, h0, Dh), cached: every
        evaluation of one horizon (Gauss-Newton iterations, line search) shares the knots."""
        if idx is self._window_idx:  # the cached knot indices of the horizon being solved
            return self._window
        self._window_idx = idx
        key = idx.tobytes()
        if key != self._window_key:
            self._window = self._take_window(idx)
            self._window_key = key
        return self._window

    def _extended(self, H: int) -> tuple:
        """(indices, batch, f0, Df, h0, Dh) of the extended batch: the T knots followed by the
        H − 1 a horizon of H knots can run past the end (wrapped, or the last held)."""
        if self._ext is None or self._ext[0].shape[0] < self.T + H - 1:
            j = np.arange(self.T + H - 1)
            ext_idx = j % self.T if self.stride is not None else np.minimum(j, self.T - 1)
            self._ext = (ext_idx, self.lcp.take(ext_idx), self.f0[ext_idx], self.Df[ext_idx],
                         self.h0[ext_idx], self.Dh[ext_idx])
            self._windows = {}
        return self._ext

    def _take_window(self, idx: np.ndarray) -> tuple:
        """The knots ``idx`` as views of an extended batch (the T knots followed by the
        H − 1 a horizon can run past the end: wrapped, or the last held) when they are a
        horizon of consecutive knots, the usual case; such windows are kept (they share
        the extended batch's arrays, nothing is copied).  Any other set is taken anew."""
        H = idx.shape[0]
        ext_idx, lcp, f0, Df, h0, Dh = self._extended(H)
        s = int(idx[0])
        if s + H <= ext_idx.shape[0] and np.array_equal(ext_idx[s : s + H], idx):
            win = self._windows.get((s, H))
            if win is None:
                sl = slice(s, s + H)
                win = self._windows[(s, H)] = (lcp.take(sl), f0[sl], Df[sl], h0[sl], Dh[sl])
            return win
        return (self.lcp.take(idx), self.f0[idx], self.Df[idx], self.h0[idx], self.Dh[idx])

    def _knot_data(self, knots) -> tuple:
        """(wrapped index, periods, shift (H, nq) or None, shift of θ or None) of ``knots``,
        cached: every evaluation of one horizon has the same knots."""
        knots = np.asarray(knots)
        kkey = (knots.dtype.str, knots.tobytes())
        if kkey != self._knots_key:
            idx, periods = self.knot_index(knots)
            shift0 = shift_theta = None
            if self.stride is not None and np.any(periods):
                shift0 = periods[:, None] * self.stride[None, :]
                shift_theta = np.concatenate([shift0, shift0, np.zeros((shift0.shape[0], self.nu))], axis=1)
            self._knots_key, self._knots_val = kkey, (idx, periods, shift0, shift_theta)
        return self._knots_val

    def kernel_horizon(self, t0: int, H: int) -> tuple:
        """The data of the H consecutive knots from absolute knot ``t0`` (a horizon) as the
        compiled kernel reads them (``gn_search``, ``sensitivity``; compiled backend only):
        (shift, structured, constants, f0, Df, h0, Dh, −Df, −Dh, m) with shift (H, nq) the
        configuration shift of the knots' whole periods or None, the others views of the
        extended knot batch, cached by the first wrapped knot (f = f0 + Df θ, h = h0 + Dh θ, eq. 20)."""
        T = self.T
        t0 = int(t0)
        if t0 < 0:
            raise ValueError("knots must be non-negative")
        s, p0 = (t0 % T, t0 // T) if self.stride is not None else (min(t0, T - 1), 0)
        base = self._horizons.get((s, H))
        if base is None:
            # the knots from s have the wrapped indices of those from t0, in period 0: in the
            # extended batch (j mod T, or min(j, T − 1)) they are the consecutive rows s … s + H − 1
            ext = self._ext_kernel
            if ext is None or ext[0].shape[0] < T + H - 1:
                ext_idx, lcp, f0, Df, h0, Dh = self._extended(H)
                structured, consts = lcp.kernel_data()
                ext = self._ext_kernel = (ext_idx, structured, consts, f0, Df, h0, Dh, -Df, -Dh, lcp.m)
            ext_idx, structured, consts = ext[:3]
            sl = slice(s, s + H)
            periods = (s + np.arange(H)) // T if self.stride is not None else None
            base = self._horizons[(s, H)] = (
                periods, periods is not None and bool(periods[-1]), structured,
                tuple(None if a is None else a[sl] for a in consts)) + tuple(a[sl] for a in ext[3:9]) + (ext[9],)
        periods, wraps = base[0], base[1]
        shift = None
        if self.stride is not None and (p0 or wraps):
            shift = (p0 + periods)[:, None] * self.stride[None, :]
        return (shift,) + base[2:]

    def kernel_jacobians(self, horizon: tuple, W: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """∂q⁺/∂q_{t−1}, ∂q⁺/∂q_t, ∂q⁺/∂u_t (eqs. 15-17, 19) at the LCP solutions W (H, N) of
        the knots of a :meth:`kernel_horizon` (the caller's units, before the periodic shift is
        added back); what :meth:`differentiate` does for a HorizonStep."""
        _, structured, consts, _, _, _, _, nDf, nDh, _ = horizon
        A, pre, sc = consts[0], consts[1:5] if structured else None, consts[5]
        dx, _ = _kernel.sensitivity(structured, A, pre, sc, W, nDf, nDh, None)
        nq = self.nq
        return dx[:, :nq, :nq], dx[:, :nq, nq : 2 * nq], dx[:, :nq, 2 * nq :]

    def evaluate(self, knots, q_prev, q, u, *, offsets=None, options: LcpSolverOptions | None = None,
                 warm_start=None, derivatives: bool = True, timing: dict | None = None) -> HorizonStep:
        """LCP_t for each knot in ``knots`` (H,), in one batched solve (eq. 21).

        Args:
            knots: absolute knot indices (H,) (wrapped for periodic references).
            q_prev, q: (H, nq) configurations q_{t−1}, q_t.
            u: (H, nu) input impulses u_t.
            offsets: (H, nc) contact height offsets a (eq. 38), or None.
            options: solver options (default: relaxed, κ = 1e-4).
            warm_start: (x, y, z) of a previous solve of the same knots.
            derivatives: compute the Jacobians.
            timing: optional dict; seconds of the batched LCP solve and of the implicit
                derivatives are added to its ``"lcp_solve"`` and ``"derivatives"`` entries.
        """
        idx, periods, shift0, shift_theta = self._knot_data(knots)
        Hn = idx.shape[0]
        nq, nu = self.nq, self.nu
        q_prev, q, u = _float_array("q_prev", q_prev), _float_array("q", q), _float_array("u", u)
        for name, a, cols in (("q_prev", q_prev, nq), ("q", q, nq), ("u", u, nu)):
            if a.shape != (Hn, cols):
                raise ValueError(f"{name} must have shape ({Hn}, {cols}), got {a.shape}")
        theta = np.concatenate([q_prev, q, u], axis=1)
        if not np.isfinite(theta.sum()):  # one check; name the culprit only on failure
            for name, a in (("q_prev", q_prev), ("q", q), ("u", u)):
                if not np.all(np.isfinite(a)):
                    raise ValueError(f"{name} contains NaN or Inf")
        shift = shift0
        if shift is not None:  # (q_prev, q) − periods·stride; u unchanged
            theta -= shift_theta
        lcp, f0, Df, h0, Dh = self._sub(idx)
        f = f0 + np.matmul(Df, theta[:, :, None])[:, :, 0]
        hv = h0 + np.matmul(Dh, theta[:, :, None])[:, :, 0]
        if offsets is not None:
            a = _float_array("offsets", offsets)
            if a.shape != (Hn, self.nc) or not np.all(np.isfinite(a)):
                raise ValueError(f"offsets must be finite with shape ({Hn}, {self.nc})")
            hv[:, self.layout.gamma] -= a
        opts = options if options is not None else LcpSolverOptions.relaxed(1e-4)
        if warm_start is not None and shift is not None:
            x, y, z = warm_start
            warm_start = (np.asarray(x) - shift, y, z)
        t_solve = time.perf_counter()
        res = lcp.solve(f, hv, options=opts, warm_start=warm_start)
        if timing is not None:
            timing["lcp_solve"] = timing.get("lcp_solve", 0.0) + (time.perf_counter() - t_solve)
        q_next = res.x + shift if shift is not None else res.x.copy()
        lay = self.layout
        step = HorizonStep(q_next, None, None, None, res.y[:, lay.gamma], res.y[:, lay.beta],
                           res.y[:, lay.psi], res.status, res.iterations, res, idx)
        return self.differentiate(step, timing=timing) if derivatives else step

    def differentiate(self, step: HorizonStep, *, timing: dict | None = None) -> HorizonStep:
        """``step`` with its Jacobians (eqs. 15-17 through the chain rule of eq. 19), from the
        factorisation point of its LCP solve; a no-op when they are there already.  Lets a
        caller evaluate trial points without derivatives and differentiate only the
        accepted one."""
        if step.dq is not None:
            return step
        if step.knot_index is None:
            raise ValueError("differentiate: the step has no knot_index (not made by evaluate)")
        t0 = time.perf_counter()
        idx, nq = step.knot_index, self.nq
        if idx.tobytes() == self._window_key:
            _, _, Df, _, Dh = self._window
        else:
            Df, Dh = self.Df[idx], self.Dh[idx]
        dx, _, _ = step.result.sensitivity(Df, Dh)
        step.dq_prev, step.dq, step.du = dx[:, :, :nq], dx[:, :, nq : 2 * nq], dx[:, :, 2 * nq :]
        if timing is not None:
            timing["derivatives"] = timing.get("derivatives", 0.0) + (time.perf_counter() - t0)
        return step
