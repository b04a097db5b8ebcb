# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 01 · The LCP solver
#
# CI-MPC solves, many times per control period, linear complementarity problems of the paper's form (13):
#
# $$E x + F y + f = 0,\quad G x + H y + z + h = 0,\quad y \circ z = 0,\quad y, z \ge 0.$$
#
# `cimpc_drake.lcp` solves them with a Mehrotra predictor-corrector interior point (Algorithm 1), one at a time
# or a whole batch at once, stops either at convergence or on the *central path* ($y \circ z = \kappa$, the
# relaxed problems of §IV-B), and differentiates the solution implicitly (eqs. 15-17).
#
# Set `CIMPC_NOTEBOOK_SHORT=1` for a quick run (smaller batches, fewer timing repeats).

# %%
import os
import time

import matplotlib.pyplot as plt
import numpy as np

from cimpc_drake.lcp import FactoredLcp, LcpSolverOptions, LcpStatus, solve, solve_batch
from cimpc_drake.lcp.testing import random_lcp, random_lcp_batch

SHORT = os.environ.get("CIMPC_NOTEBOOK_SHORT", "") not in ("", "0")
rng = np.random.default_rng(0)

# %% [markdown]
# ## One problem
#
# A random problem with a known complementary solution (`cimpc_drake.lcp.testing` builds it; $n = 6$ free
# variables, $m = 8$ complementarity pairs).  The default options converge to $y \circ z \le 10^{-8}$.

# %%
p = random_lcp(rng, 6, 8)
res = solve(p.E, p.F, p.G, p.H, p.f, p.h)
print(LcpStatus(int(res.status)).name, "in", int(res.iterations), "iterations, residual", float(res.residual))
print("max |y - y*| =", np.abs(res.y - p.y).max(), " max |z - z*| =", np.abs(res.z - p.z).max())
assert res.converged and np.allclose(res.y, p.y, atol=1e-6)

# %% [markdown]
# ## A batch
#
# CI-MPC solves one LCP per time step of its horizon, all at once: `solve_batch` takes every array with a leading
# batch axis, and each problem keeps its own step lengths and convergence flag.  `FactoredLcp` factorises the
# fixed matrices once and takes new vectors per call (the pattern of the controller).

# %%
B = 10 if SHORT else 40
batch = random_lcp_batch(rng, 6, 8, B)
res_b = solve_batch(batch.E, batch.F, batch.G, batch.H, batch.f, batch.h)
print(f"{B} problems: all converged = {bool(np.all(res_b.converged))}, iterations per problem:",
      np.asarray(res_b.iterations))
assert np.all(res_b.converged) and np.allclose(res_b.y, batch.y, atol=1e-6)

lcp = FactoredLcp(batch.E, batch.F, batch.G, batch.H, batched=True)
again = lcp.solve(batch.f, batch.h, warm_start=(res_b.x, res_b.y, res_b.z))
print("warm-started from the solution:", np.asarray(again.iterations).max(), "iterations at most")

# %% [markdown]
# ## Relaxed vs converged: the central path
#
# In relaxed mode the solver stops on the central path at $y_i z_i \approx \kappa$.  CI-MPC plans with a
# relaxed problem ($\kappa = 10^{-4}$ here): its solution is smooth in the data, so the implicit derivatives
# carry information about contact modes that are *about* to change.  Below, a problem with two pairs, one
# active ($y > 0$) and one inactive ($z > 0$), solved for a range of $\kappa$: the relaxed solutions trace the
# central path to the converged one.

# %%
small = random_lcp(np.random.default_rng(3), 2, 2)
kappas = np.logspace(0, -8, 33)
path = []
for k in kappas:
    r = solve(small.E, small.F, small.G, small.H, small.f, small.h, options=LcpSolverOptions.relaxed(kappa=k))
    path.append(np.concatenate([r.y, r.z]))
path = np.array(path)
conv = solve(small.E, small.F, small.G, small.H, small.f, small.h)

fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
for i in range(2):
    ax[0].loglog(path[:, i], path[:, 2 + i], ".-", label=f"pair {i}: (y{i}, z{i})")
    ax[0].loglog(max(conv.y[i], 1e-9), max(conv.z[i], 1e-9), "k*")
ax[0].set_xlabel("y"); ax[0].set_ylabel("z"); ax[0].set_title("central path (κ = 1 … 1e-8), ★ converged")
ax[0].legend(fontsize=8)
ax[1].loglog(kappas, path[:, 0] * path[:, 2], label="y0 z0")
ax[1].loglog(kappas, path[:, 1] * path[:, 3], "--", label="y1 z1")
ax[1].set_xlabel("κ"); ax[1].set_ylabel("y ∘ z"); ax[1].set_title("relaxed solutions sit at y ∘ z ≈ κ")
ax[1].legend(fontsize=8)
fig.tight_layout()
plt.show()
assert np.allclose(path[:, :2] * path[:, 2:], kappas[:, None], rtol=0.5)

# %% [markdown]
# ## Implicit derivatives vs finite differences
#
# `res.derivatives()` returns $\partial(x, y, z)/\partial(f, h)$ from one linear solve with the factorised
# Newton matrix at the solution (eq. 17).  On the central path the solution map is smooth, so central finite
# differences of relaxed solves agree with it.

# %%
opts = LcpSolverOptions.relaxed(kappa=1e-4)
r0 = solve(p.E, p.F, p.G, p.H, p.f, p.h, options=opts)
d = r0.derivatives()
eps = 1e-6
fd_dy_dh = np.zeros_like(d.dy_dh)
for j in range(len(p.h)):
    e = np.zeros(len(p.h)); e[j] = eps
    yp = solve(p.E, p.F, p.G, p.H, p.f, p.h + e, options=opts).y
    ym = solve(p.E, p.F, p.G, p.H, p.f, p.h - e, options=opts).y
    fd_dy_dh[:, j] = (yp - ym) / (2 * eps)
err = np.abs(d.dy_dh - fd_dy_dh).max() / np.abs(fd_dy_dh).max()
print(f"max relative difference, implicit vs finite differences (dy/dh): {err:.1e}")
assert err < 1e-3

# %% [markdown]
# ## Structured vs dense Newton solve
#
# The structured solve (eqs. 23-30) eliminates $x$ with pre-computed $E^{-1}$ products and factors one
# $m \times m$ matrix per iteration; `linear_solver="dense"` factors the full $(n + 2m)$ Newton matrix.
# A small timing (a hopper-sized horizon; `benchmarks/lcp_solver.py` is the real benchmark).

# %%
def cpu_time(fn, repeats):
    best = np.inf
    for _ in range(repeats):
        t0 = time.thread_time()
        fn()
        best = min(best, time.thread_time() - t0)
    return best

sizes = random_lcp_batch(rng, 4, 16, B)
timings = {}
for kind in ("structured", "dense"):
    fl = FactoredLcp(sizes.E, sizes.F, sizes.G, sizes.H, batched=True, linear_solver=kind)
    timings[kind] = cpu_time(lambda: fl.solve(sizes.f, sizes.h, options=opts), 3 if SHORT else 10)
    print(f"{kind:10s}: {timings[kind] * 1e3:7.2f} ms for {B} problems (n = 4, m = 16), thread CPU time")
plt.figure(figsize=(4, 2.5))
plt.bar(list(timings), [v * 1e3 for v in timings.values()])
plt.ylabel("ms per batch")
plt.title(f"relaxed solve of {B} LCPs")
plt.show()
