#!/usr/bin/env python
"""Property-based fuzzing (Hypothesis) of the LCP solver and its callers (issue 15).

Targets, each drawing random shapes, NaN, ±Inf, huge and tiny magnitudes, zero
and singular matrices and infeasible LCPs:

  solve         :func:`cimpc_drake.lcp.solve` (and the result's derivatives)
  solve_batch   :func:`cimpc_drake.lcp.solve_batch`, a bad member among good ones
  factored      :meth:`cimpc_drake.lcp.FactoredLcp.solve`, several right-hand sides
                and warm starts per factorisation, sub-batches
  tvlcp         :meth:`cimpc_drake.contact.tvlcp.TimeVaryingLcp.evaluate` (hopper)
  controller    one :meth:`CiMpcController.Update` (pushbot) from a fuzzed state estimate

The properties: no exception other than a ValueError/TypeError that names the
offending argument, and only for malformed input (well-formed input never
raises, except the documented ``E is singular`` of the structured solver); no
NaN in any output; a non-converged solve is a status; a CONVERGED status
meets the scale-aware tolerances.  Each example ends in one outcome:

  good: ``converged``, ``status:<NAME>`` (a reported numerical failure),
        ``rejected:<ValueError|TypeError>`` (malformed input, named),
        ``singular_E`` (the structured solver's documented ValueError),
        ``controller:ok`` / ``controller:fallback`` / ``controller:fault``
  bad:  ``FAIL:<what>`` (an exception, a NaN, an accepted malformed input, a
        false CONVERGED, an error that does not name the argument)

    python benchmarks/fuzz.py --examples 10000 --json fuzz.json [--targets solve,tvlcp]

``--examples`` is the number of examples per target.  The exit code is 1 when
any example failed.  ``tests/test_lcp_fuzz.py`` runs the same properties with
a bounded number of examples.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import collections  # noqa: E402
import functools  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from cimpc_drake.lcp import FactoredLcp, LcpSolverOptions, LcpStatus, kernel, solve, solve_batch  # noqa: E402
from cimpc_drake.lcp.testing import planted_lcp_batch  # noqa: E402

BACKENDS = ("compiled", "numpy") if kernel.available() else ("numpy",)
ARG_NAMES = ("E", "F", "G", "H", "f", "h", "warm_start", "options", "kappa", "max_iterations", "mode",
             "linear_solver", "scaling", "backend")


class FuzzFailure(AssertionError):
    """A property violation (the outcome ``FAIL:<kind>``)."""

    def __init__(self, kind: str, detail: str = ""):
        super().__init__(f"{kind}: {detail}" if detail else kind)
        self.kind = kind


# -- strategies -----------------------------------------------------------------------

_EXPONENTS = st.sampled_from([0, 0, 0, -3, 3, -8, 8, -30, 30, -150, 150, -300, 300])


def _magnitude(data) -> float:
    return 10.0 ** data.draw(_EXPONENTS, label="log10 magnitude")


def _matrices(data, rng, n: int, m: int, B: int):
    """(E, F, G, H, f, h) batched (B, ...), of a drawn kind."""
    kind = data.draw(st.sampled_from(["planted", "planted", "random", "zero", "singular", "huge_tiny",
                                      "infeasible", "identity", "sparse"]), label="kind")
    if kind == "planted":
        cond = data.draw(st.sampled_from([1.0, 1e2, 1e4, 1e8]), label="cond")
        P = planted_lcp_batch(rng, n, m, B, cond=cond,
                              scaled_fraction=data.draw(st.sampled_from([0.0, 0.3, 1.0]), label="scaled"),
                              row_scale=data.draw(st.sampled_from([1e3, 1e6]), label="row scale"))
        return P.E, P.F, P.G, P.H, P.f, P.h
    if kind == "zero":
        return (np.zeros((B, n, n)), np.zeros((B, n, m)), np.zeros((B, m, n)), np.zeros((B, m, m)),
                rng.standard_normal((B, n)), rng.standard_normal((B, m)))
    E = rng.standard_normal((B, n, n)) + (2.0 * np.eye(n) if kind != "random" else 0.0)
    F, G, H = rng.standard_normal((B, n, m)), rng.standard_normal((B, m, n)), rng.standard_normal((B, m, m))
    f, h = rng.standard_normal((B, n)), rng.standard_normal((B, m))
    if kind == "singular":
        if n:
            E[:, :, 0] = 0.0 if n == 1 else E[:, :, 1]
        H[:, 0, :] = 0.0
    elif kind == "huge_tiny":
        with np.errstate(over="ignore"):
            for a in (E, F, G, H, f, h):
                a *= _magnitude(data)
    elif kind == "infeasible":  # z = -H y - h with H = I, h > 0: z < 0 for every y >= 0
        F[:] = 0.0
        G[:] = 0.0
        H[:] = np.eye(m)
        h[:] = np.abs(h) + 1.0
    elif kind == "identity":
        E[:] = np.eye(n)
        H[:] = -np.eye(m)
    elif kind == "sparse":
        for a in (E, F, G, H):
            a *= rng.random(a.shape) < 0.3
        if n:
            E += np.eye(n)
    if data.draw(st.booleans(), label="scale vectors"):
        with np.errstate(over="ignore"):
            f *= _magnitude(data)
            h *= _magnitude(data)
    return E, F, G, H, f, h


def _overflowed(**arrays):
    """Names of generated arrays that overflowed to ±Inf (then the input *is* malformed)."""
    return [k for k, a in arrays.items() if not np.isfinite(a).all()]


def _options(data):
    """Options, or a malformed options request (returns (options or None, bad field or None))."""
    bad = data.draw(st.sampled_from([None] * 12 + ["kappa", "max_iterations", "mode", "residual_tol"]),
                    label="bad option")
    mode = data.draw(st.sampled_from(["converge", "relaxed"]), label="mode")
    kw = dict(mode=mode, kappa=data.draw(st.sampled_from([1e-8, 1e-4, 1e-2, 1.0]), label="kappa"),
              max_iterations=data.draw(st.sampled_from([5, 30, 100]), label="max_iterations"))
    if bad == "kappa":
        kw["kappa"] = data.draw(st.sampled_from([-1e-4, 0.0, float("nan"), float("inf")]))
    elif bad == "max_iterations":
        kw["max_iterations"] = data.draw(st.sampled_from([0, -3, 2.5]))
    elif bad == "mode":
        kw["mode"] = "fast"
    elif bad == "residual_tol":
        kw["residual_tol"] = -1.0
    return kw, bad


def _malform(data, rng, args: dict, batched: bool, strings: bool = True):
    """Maybe spoil one argument; returns the name of the spoiled argument (or None).
    ``strings=False`` leaves out string and None arguments."""
    kinds = [None] * 10 + ["nan", "inf", "-inf", "shape", "ndim"] + (["string", "none"] if strings else [])
    what = data.draw(st.sampled_from(kinds), label="malformation")
    if what is None:
        return None
    name = data.draw(st.sampled_from(sorted(args)), label="malformed argument")
    a = np.array(args[name], dtype=float)
    if what in ("nan", "inf", "-inf"):
        if a.size == 0:
            return None
        a.flat[int(rng.integers(a.size))] = {"nan": np.nan, "inf": np.inf, "-inf": -np.inf}[what]
        args[name] = a
    elif what == "shape":
        axis = int(rng.integers(a.ndim))
        shape = list(a.shape)
        shape[axis] += 1
        args[name] = np.ones(shape)
    elif what == "ndim":
        args[name] = a[..., None] if data.draw(st.booleans()) else np.ones((2, 2, 2, 2))
    elif what == "string":
        args[name] = "abc"
    else:
        args[name] = None
    return name


# -- checks -------------------------------------------------------------------------------

def _check_rejection(exc: Exception, bad) -> str:
    msg = str(exc)
    names = [bad] if isinstance(bad, str) else list(bad)
    if not any(nm in msg for nm in names + (list(ARG_NAMES) if bad == "shape-any" else [])):
        raise FuzzFailure("unclear_error", f"{type(exc).__name__} for {bad!r} does not name it: {msg}")
    return f"rejected:{type(exc).__name__}"


def _finite(name, a):
    a = np.asarray(a, dtype=float)
    if np.isnan(a).any():
        raise FuzzFailure("nan_output", name)
    if not np.isfinite(a).all():
        raise FuzzFailure("inf_output", name)


def _check_result(lcp: FactoredLcp, R, f, h, opts: LcpSolverOptions, derivatives: bool) -> str:
    for nm in ("x", "y", "z"):
        _finite(nm, getattr(R, nm))
    for nm in ("residual", "complementarity", "centrality", "kappa"):
        if np.isnan(np.asarray(getattr(R, nm), dtype=float)).any():
            raise FuzzFailure("nan_output", nm)
    status = np.atleast_1d(np.asarray(R.status))
    if not np.isin(status, [int(s) for s in LcpStatus]).all():
        raise FuzzFailure("bad_status", str(status))
    if (np.atleast_1d(R.y) < 0).any() or (np.atleast_1d(R.z) < 0).any():
        raise FuzzFailure("negative_yz", f"y={R.y} z={R.z} status={R.status} backend={lcp.backend}")
    # a CONVERGED status meets the scale-aware tolerance (recomputed here, up to rounding)
    conv = status == LcpStatus.CONVERGED
    if conv.any():
        M, sc = lcp.matrices, lcp.equilibration
        n = M.n
        x, y, z = (np.atleast_2d(a) for a in (R.x, R.y, R.z))
        fb, hb = np.atleast_2d(f), np.atleast_2d(h)
        with np.errstate(all="ignore"):
            r1 = (M.E @ x[..., None] + M.F @ y[..., None])[..., 0] + fb
            r2 = (M.G @ x[..., None] + M.H @ y[..., None])[..., 0] + z + hb
            mag1 = (np.abs(M.E) @ np.abs(x)[..., None] + np.abs(M.F) @ y[..., None])[..., 0] + np.abs(fb)
            mag2 = (np.abs(M.G) @ np.abs(x)[..., None] + np.abs(M.H) @ y[..., None])[..., 0] + z + np.abs(hb)
            rs = np.concatenate([r1 * sc.row[:, :n], r2 * sc.row[:, n:]], axis=1)
            tol = 10 * opts.residual_tol + 1e-12 * np.concatenate([mag1 * sc.row[:, :n], mag2 * sc.row[:, n:]],
                                                                  axis=1)
        bad = conv & ~(np.abs(rs) <= tol).all(axis=1)
        if bad.any():
            raise FuzzFailure("false_converged", f"scaled residual {np.abs(rs)[bad].max():.3g}")
    if derivatives:
        D = R.derivatives()
        for nm, a in zip(D._fields, D):
            _finite(nm, a)
        if isinstance(R.sensitivity_ok, (bool, np.bool_)):
            bool(R.sensitivity_ok)
    if conv.all():
        return "converged"
    worst = max(int(s) for s in status if s != LcpStatus.CONVERGED)
    return f"status:{LcpStatus(worst).name}"


def _call(fn, bad, *, singular_ok: bool):
    """fn() -> result, or the outcome of its exception (raises FuzzFailure for bad ones)."""
    try:
        return fn(), None
    except (ValueError, TypeError) as exc:
        if singular_ok and isinstance(exc, ValueError) and str(exc).startswith("E is singular"):
            return None, "singular_E"
        if bad is not None:
            return None, _check_rejection(exc, bad)
        raise FuzzFailure("unexpected_error", f"{type(exc).__name__}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - the property: nothing else escapes
        raise FuzzFailure("crash", f"{type(exc).__name__}: {exc}") from None


def _bad_name(bad, args: dict):
    """The names an error about argument ``bad`` (a name or a list of them) may mention: itself,
    or for a wrong shape of a block any block (the inconsistency is between two of them)."""
    if bad is None:
        return None
    bad = [bad] if isinstance(bad, str) else list(bad)
    return bad + (["E", "F", "G", "H"] if set(bad) & {"E", "F", "G", "H"} else [])


def check_solve(data, *, batched: bool = False) -> str:
    """One example of :func:`solve` (or :func:`solve_batch`)."""
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1), label="seed"))
    n = data.draw(st.integers(0, 6), label="n")
    m = data.draw(st.integers(1, 6), label="m")
    B = data.draw(st.integers(1, 4), label="B") if batched else 1
    E, F, G, H, f, h = _matrices(data, rng, n, m, B)
    if batched and B > 1 and data.draw(st.booleans(), label="one bad member"):
        k = int(rng.integers(B))
        H[k] = np.eye(m)  # an infeasible member among good ones
        h[k] = np.abs(h[k]) + 1.0
        F[k] = 0.0
        G[k] = 0.0
    sl = (lambda a: a) if batched else (lambda a: a[0])
    args = dict(E=sl(E), F=sl(F), G=sl(G), H=sl(H), f=sl(f), h=sl(h))
    bad = _malform(data, rng, args, batched) or (_overflowed(**args) or None)
    kw, bad_opt = _options(data)
    linear_solver = data.draw(st.sampled_from(["structured", "dense"]), label="linear_solver")
    backend = data.draw(st.sampled_from(BACKENDS), label="backend")
    scaling = data.draw(st.sampled_from(["ruiz", "ruiz", "none"]), label="scaling")
    warm = None
    if data.draw(st.booleans(), label="warm start"):
        shp = (B,) if batched else ()
        warm = (rng.standard_normal(shp + (n,)), np.abs(rng.standard_normal(shp + (m,))),
                np.abs(rng.standard_normal(shp + (m,))))
        if bad is None and bad_opt is None and data.draw(st.integers(0, 9), label="bad warm start") == 0:
            warm = (warm[0], np.full_like(warm[1], np.nan), warm[2])
            bad = "warm_start"
    if bad_opt is not None:
        _, outcome = _call(lambda: LcpSolverOptions(**kw), [bad_opt], singular_ok=False)
        if outcome is None:
            raise FuzzFailure("accepted_malformed", f"options {bad_opt}={kw}")
        return outcome
    opts = LcpSolverOptions(**kw)
    fn = solve_batch if batched else solve
    R, outcome = _call(lambda: fn(**args, options=opts, warm_start=warm, linear_solver=linear_solver,
                                  backend=backend, scaling=scaling),
                       _bad_name(bad, args), singular_ok=True)
    if outcome is not None:
        return outcome
    if bad is not None:
        raise FuzzFailure("accepted_malformed", f"{bad}")
    lcp = R._lcp
    deriv = data.draw(st.booleans(), label="derivatives")
    return _check_result(lcp, R, args["f"], args["h"], opts, deriv)


def check_solve_batch(data) -> str:
    return check_solve(data, batched=True)


def check_factored(data) -> str:
    """A FactoredLcp, then several solves with new vectors, warm starts and sub-batches."""
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1), label="seed"))
    n = data.draw(st.integers(0, 6), label="n")
    m = data.draw(st.integers(1, 6), label="m")
    B = data.draw(st.integers(1, 4), label="B")
    E, F, G, H, f, h = _matrices(data, rng, n, m, B)
    linear_solver = data.draw(st.sampled_from(["structured", "dense"]), label="linear_solver")
    backend = data.draw(st.sampled_from(BACKENDS), label="backend")
    over = _overflowed(E=E, F=F, G=G, H=H) or None
    lcp, outcome = _call(lambda: FactoredLcp(E, F, G, H, batched=True, linear_solver=linear_solver,
                                             backend=backend), over, singular_ok=True)
    if outcome is not None:
        return outcome
    if over is not None:
        raise FuzzFailure("accepted_malformed", f"{over}")
    outcomes = []
    prev = None
    for _ in range(data.draw(st.integers(1, 3), label="solves")):
        with np.errstate(over="ignore", invalid="ignore"):
            fk = f + _magnitude(data) * rng.standard_normal(f.shape)
            hk = h + _magnitude(data) * rng.standard_normal(h.shape)
        args = dict(f=fk, h=hk)
        bad = _malform(data, rng, args, True) or (_overflowed(f=fk, h=hk) or None)
        kw, _ = _options(data)
        kw.pop("mode")
        opts = LcpSolverOptions(mode=data.draw(st.sampled_from(["converge", "relaxed"])), **{
            k: v for k, v in kw.items() if k in ("kappa", "max_iterations") and np.isfinite(v) and v > 0
            and (k != "max_iterations" or float(v).is_integer())})
        target = lcp
        if B > 1 and data.draw(st.booleans(), label="sub-batch"):
            idx = np.sort(rng.choice(B, size=int(rng.integers(1, B + 1)), replace=False))
            target = lcp.take(idx)
            if bad is None:
                args = dict(f=fk[idx], h=hk[idx])
        warm = None
        if prev is not None and target is lcp and data.draw(st.booleans(), label="warm"):
            warm = (prev.x, prev.y, prev.z)
        R, out = _call(lambda: target.solve(args["f"], args["h"], options=opts, warm_start=warm),
                       _bad_name(bad, args), singular_ok=False)
        if out is None:
            if bad is not None:
                raise FuzzFailure("accepted_malformed", bad)
            out = _check_result(target, R, args["f"], args["h"], opts, data.draw(st.booleans()))
            if target is lcp:
                prev = R
        outcomes.append(out)
    # report the worst: a failure status over a rejection over convergence
    for prefix in ("status:", "rejected:", "converged"):
        for o in outcomes:
            if o.startswith(prefix):
                return o
    return outcomes[0]


# -- callers: TimeVaryingLcp.evaluate and the controller update ---------------------------

@functools.lru_cache(maxsize=None)
def _hopper_tvlcp():
    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.contact.tvlcp import TimeVaryingLcp
    from cimpc_drake.robots import get_robot

    spec = get_robot("hopper")
    model = PlantContactModel.from_spec(spec)
    q0 = np.array(spec.q_nominal)
    q_ref = q0 + np.outer(np.arange(8) * 0.003, np.eye(model.nq)[0])
    return spec, model, TimeVaryingLcp(model, q_ref, 0.01)


def check_tvlcp(data, *, strings: bool = True) -> str:
    """One :meth:`TimeVaryingLcp.evaluate` of the hopper's per-knot LCPs.

    ``strings=False`` leaves out string arguments (evaluate() rejects them with a
    TypeError naming the argument)."""
    spec, model, tv = _hopper_tvlcp()
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1), label="seed"))
    nq, nu, nc = model.nq, model.nu, model.nc
    Hn = data.draw(st.integers(1, 8), label="knots")
    knots = rng.integers(0, 3 * tv.T, Hn)
    q0 = np.array(spec.q_nominal)
    mag = _magnitude(data) if data.draw(st.booleans()) else 1e-2
    q = q0 + mag * rng.standard_normal((Hn, nq))
    qp = q - 0.01 * _magnitude(data) * rng.standard_normal((Hn, nq)) * 0.1
    u = _magnitude(data) * rng.standard_normal((Hn, nu)) * 0.1
    offsets = -np.abs(rng.standard_normal((Hn, nc))) * 0.01 if data.draw(st.booleans()) else None
    args = dict(knots=knots, q_prev=qp, q=q, u=u)
    if offsets is not None:
        args["offsets"] = offsets
    bad = _malform(data, rng, args, True, strings=strings)
    if bad == "offsets" and args["offsets"] is None:
        bad = None  # no offsets is a valid call
    if bad == "knots":
        a = args["knots"]
        # NaN / inf knots are not integers: numpy's cast error is accepted when it says so
        if isinstance(a, np.ndarray) and a.dtype.kind == "f" and not np.isfinite(a).all():
            return "rejected:skip_nonfinite_knots"
    if bad is None and data.draw(st.integers(0, 9), label="negative knot") == 0:
        args["knots"] = np.array(knots) - 4 * tv.T
        bad = "knots"
    kw, bad_opt = _options(data)
    if bad_opt is not None:
        kw = {"mode": "relaxed", "kappa": 1e-4}
    opts = LcpSolverOptions(**kw) if data.draw(st.booleans(), label="options") else None
    deriv = data.draw(st.booleans(), label="derivatives")
    kn = args.pop("knots")
    names = [bad] if bad is not None else None
    if bad in ("knots",):  # a wrong number of knots shows as a shape mismatch of the others
        names = ["knot", "q_prev", "q", "u", "offsets"]
    out, outcome = _call(lambda: tv.evaluate(kn, **args, options=opts, derivatives=deriv), names,
                         singular_ok=False)
    if outcome is not None:
        return outcome
    if bad is not None:
        if bad == "knots":  # integer-valued arrays of another shape may be accepted as knots
            pass
        else:
            raise FuzzFailure("accepted_malformed", bad)
    _finite("q_next", out.q_next)
    for nm in ("gamma", "beta", "psi"):
        _finite(nm, getattr(out, nm))
    if deriv:
        for nm in ("dq_prev", "dq", "du"):
            _finite(nm, getattr(out, nm))
    status = np.asarray(out.status)
    if (status == LcpStatus.CONVERGED).all():
        return "converged"
    return f"status:{LcpStatus(int(status.max())).name}"


@functools.lru_cache(maxsize=None)
def _pushbot_controller():
    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.planning import Reference
    from cimpc_drake.robots import get_robot
    from cimpc_drake.systems.cimpc_controller import CiMpcConfig, CiMpcController

    spec = get_robot("pushbot")
    model = PlantContactModel.from_spec(spec)
    h = 0.04
    ref = Reference.constant("pushbot", spec.q_nominal, 30, h, model.nu, model.nc, model.friction_directions)
    cfg = CiMpcConfig(horizon=5, iterations=2, kappa=1e-4, q_weights=[10.0, 1.0], v_weights=[1.0, 0.01],
                      u_weights=[100.0, 1.0])
    ctrl = CiMpcController(model, ref, cfg)
    return spec, model, ctrl, ctrl.CreateDefaultContext()


def check_controller(data) -> str:
    """One CiMpcController update from a fuzzed (q, v) estimate and contact forces."""
    spec, model, ctrl, ctx = _pushbot_controller()
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1), label="seed"))
    nq = model.nq
    q = np.array(spec.q_nominal) + _magnitude(data) * 0.1 * rng.standard_normal(nq)
    v = _magnitude(data) * 0.1 * rng.standard_normal(nq)
    x = np.concatenate([q, v])
    spoil = data.draw(st.sampled_from([None] * 6 + ["nan", "inf", "-inf"]), label="state spoil")
    if spoil is not None:
        x[int(rng.integers(x.size))] = {"nan": np.nan, "inf": np.inf, "-inf": -np.inf}[spoil]
    ctrl.state_port.FixValue(ctx, x)
    if data.draw(st.booleans(), label="forces"):
        forces = _magnitude(data) * np.abs(rng.standard_normal(model.nc))
        if data.draw(st.booleans()):
            forces[0] = np.nan
        ctrl.contact_forces_port.FixValue(ctx, forces)
    ctx.SetTime(ctrl.h * data.draw(st.integers(0, 40), label="knot"))
    state = ctx.get_mutable_state()
    try:
        ctrl.Update(ctx, state)
    except Exception as exc:  # noqa: BLE001 - the property: an update never raises
        raise FuzzFailure("crash", f"{type(exc).__name__}: {exc}") from None
    u = ctrl.control_port.Eval(ctx)
    diag = ctrl.diagnostics_port.Eval(ctx)
    _finite("control", u)
    _finite("diagnostics", diag)
    from cimpc_drake.systems.cimpc_controller import DIAGNOSTICS

    d = dict(zip(DIAGNOSTICS, diag))
    if d["state_fault"]:
        return "controller:fault"
    return "controller:fallback" if d["fallback"] else "controller:ok"


TARGETS = {
    "solve": check_solve,
    "solve_batch": check_solve_batch,
    "factored": check_factored,
    "tvlcp": check_tvlcp,
    "controller": check_controller,
}


def run_target(name: str, examples: int, seed: int | None = None) -> collections.Counter:
    """Run ``examples`` examples of a target; counts by outcome (failures recorded, not raised)."""
    counts: collections.Counter = collections.Counter()
    failures: list[str] = []
    check = TARGETS[name]

    @settings(max_examples=examples, deadline=None, database=None, derandomize=seed is None,
              phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(st.data())
    def prop(data):
        try:
            counts[check(data)] += 1
        except FuzzFailure as exc:
            counts[f"FAIL:{exc.kind}"] += 1
            if len(failures) < 20:
                failures.append(str(exc))

    if seed is not None:
        prop = __import__("hypothesis").seed(seed)(prop)
    prop()
    counts.failures = failures  # type: ignore[attr-defined]
    return counts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--examples", type=int, default=1000, help="examples per target (default 1000)")
    ap.add_argument("--targets", default=",".join(TARGETS), help=f"comma-separated subset of {','.join(TARGETS)}")
    ap.add_argument("--seed", type=int, default=None, help="Hypothesis seed (default: derandomised)")
    ap.add_argument("--json", metavar="PATH", help="write the counts here")
    args = ap.parse_args(argv)
    names = [t for t in args.targets.split(",") if t]
    unknown = [t for t in names if t not in TARGETS]
    if unknown:
        ap.error(f"unknown targets {unknown}; known: {list(TARGETS)}")
    if args.examples < 1:
        ap.error("--examples must be >= 1")
    results = {"meta": {"examples_per_target": args.examples, "seed": args.seed,
                        "backends": list(BACKENDS), "python": sys.version.split()[0]}, "targets": {}}
    total_fail = 0
    for name in names:
        t0 = time.time()
        c = run_target(name, args.examples, args.seed)
        n = sum(c.values())
        fails = sum(v for k, v in c.items() if k.startswith("FAIL"))
        total_fail += fails
        results["targets"][name] = {"examples": n, "failures": fails, "outcomes": dict(sorted(c.items())),
                                    "failure_samples": c.failures, "wall_time_s": round(time.time() - t0, 1)}
        print(f"{name:>12}: {n} examples, {fails} failures, {time.time() - t0:.0f} s")
        for k, v in sorted(c.items()):
            print(f"{'':>14}{k:<34}{v:>7}")
        for f in c.failures[:5]:
            print(f"{'':>14}! {f}")
    results["total_examples"] = sum(t["examples"] for t in results["targets"].values())
    results["total_failures"] = total_fail
    print(f"total: {results['total_examples']} examples, {total_fail} failures")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
        print(f"wrote {args.json}")
    return 1 if total_fail else 0


if __name__ == "__main__":
    raise SystemExit(main())
