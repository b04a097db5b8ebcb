/*
 * Compiled inner loop of the batched interior-point LCP solver.
 *
 * The same algorithm as FactoredLcp._run_numpy in solver.py (Mehrotra
 * predictor-corrector, fraction to the boundary, backtracking on the
 * residual norms, per-problem convergence), written as a plain loop over
 * the problems of a batch so that the small dense linear algebra of contact
 * LCPs is not dominated by per-call interpreter overhead.  Loaded with
 * ctypes; the numpy implementation stays the reference and the fallback.
 *
 * Problem (paper eq. 13): E x + F y + f = 0, G x + H y + z + h = 0,
 * y o z = 0, y, z >= 0; w = (x, y, z), N = n + 2m.
 *
 * linear solver 1 ("structured", eqs. 23-30): x eliminated with the
 * pre-computed E^-1, G E^-1, E^-1 F, S0 = H - G E^-1 F; one of (dy_i, dz_i)
 * eliminated per pair (the one whose partner is larger), leaving
 * (S0 diag(c) + diag(e)) u = rho - S0 p - q, an m x m LU per iteration.
 * linear solver 0 ("dense"): LU of the full N x N Newton matrix.
 *
 * All arrays are C-contiguous doubles.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

enum { ST_CONVERGED = 0, ST_ITERATION_LIMIT = 1, ST_LINE_SEARCH = 2, ST_NUMERICAL = 3, ST_DIVERGED = 4 };

/* options vector layout (must match solver.py) */
enum {
    O_RELAXED = 0, O_KAPPA, O_KAPPA_TOL, O_RESIDUAL_TOL, O_CENTRALITY_TOL, O_MAX_ITER,
    O_UNDERCUT, O_MAX_BACKTRACKS, O_STEP_FRACTION, O_MIN_STEP, O_MAX_NORM, O_COUNT
};

/* LU with partial pivoting of a k x k row-major matrix, in place. Returns 0 or -1 if singular. */
static int lu_factor(double *a, int k, int *piv) {
    for (int j = 0; j < k; ++j) {
        int p = j;
        double best = fabs(a[j * k + j]);
        for (int i = j + 1; i < k; ++i) {
            double v = fabs(a[i * k + j]);
            if (v > best) { best = v; p = i; }
        }
        piv[j] = p;
        if (!(best > 0.0) || !isfinite(best)) return -1;
        if (p != j) {
            double *rj = a + j * k, *rp = a + p * k;
            for (int c = 0; c < k; ++c) { double t = rj[c]; rj[c] = rp[c]; rp[c] = t; }
        }
        double inv = 1.0 / a[j * k + j];
        const double *rowj = a + j * k;
        for (int i = j + 1; i < k; ++i) {
            double *rowi = a + i * k;
            double l = rowi[j] * inv;
            rowi[j] = l;
            if (l != 0.0)
                for (int c = j + 1; c < k; ++c) rowi[c] -= l * rowj[c];
        }
    }
    return 0;
}

static void lu_solve(const double *a, int k, const int *piv, double *x) {
    for (int j = 0; j < k; ++j) {
        int p = piv[j];
        if (p != j) { double t = x[j]; x[j] = x[p]; x[p] = t; }
    }
    for (int i = 1; i < k; ++i) {
        const double *row = a + i * k;
        double s = x[i];
        for (int c = 0; c < i; ++c) s -= row[c] * x[c];
        x[i] = s;
    }
    for (int i = k - 1; i >= 0; --i) {
        const double *row = a + i * k;
        double s = x[i];
        for (int c = i + 1; c < k; ++c) s -= row[c] * x[c];
        x[i] = s / row[i];
    }
}

/* solve for nc right-hand sides stored as the rows-major k x nc matrix X */
static void lu_solve_multi(const double *a, int k, const int *piv, double *X, int nc) {
    for (int j = 0; j < k; ++j) {
        int p = piv[j];
        if (p != j) {
            double *xj = X + (size_t)j * nc, *xp = X + (size_t)p * nc;
            for (int c = 0; c < nc; ++c) { double t = xj[c]; xj[c] = xp[c]; xp[c] = t; }
        }
    }
    for (int i = 1; i < k; ++i) {
        double *xi = X + (size_t)i * nc;
        for (int r = 0; r < i; ++r) {
            double l = a[i * k + r];
            if (l == 0.0) continue;
            const double *xr = X + (size_t)r * nc;
            for (int c = 0; c < nc; ++c) xi[c] -= l * xr[c];
        }
    }
    for (int i = k - 1; i >= 0; --i) {
        double *xi = X + (size_t)i * nc;
        for (int r = i + 1; r < k; ++r) {
            double u = a[i * k + r];
            if (u == 0.0) continue;
            const double *xr = X + (size_t)r * nc;
            for (int c = 0; c < nc; ++c) xi[c] -= u * xr[c];
        }
        double inv = 1.0 / a[i * k + i];
        for (int c = 0; c < nc; ++c) xi[c] *= inv;
    }
}

/* Y (rows x nc) -= M (rows x inner) X (inner x nc), all row-major */
static void matmul_sub(const double *M, int rows, int inner, const double *X, int nc, double *Y) {
    for (int i = 0; i < rows; ++i) {
        double *yi = Y + (size_t)i * nc;
        const double *mi = M + (size_t)i * inner;
        for (int j = 0; j < inner; ++j) {
            double v = mi[j];
            if (v == 0.0) continue;
            const double *xj = X + (size_t)j * nc;
            for (int c = 0; c < nc; ++c) yi[c] -= v * xj[c];
        }
    }
}

/* out = M v (+ add), M rows x cols */
static void matvec(const double *M, int rows, int cols, const double *v, double *out) {
    for (int i = 0; i < rows; ++i) {
        const double *r = M + (size_t)i * cols;
        double s = 0.0;
        for (int c = 0; c < cols; ++c) s += r[c] * v[c];
        out[i] = s;
    }
}

typedef struct {
    int n, m, N, structured;
    /* per-problem data pointers */
    const double *A, *b, *Einv, *GEinv, *EinvF, *S0;
    /* workspace */
    double *K;            /* factorised matrix: m*m (structured) or N*N (dense) */
    int *piv;
    double *c, *e, *iy, *iz, *rho, *ex, *rhs;
    double *dya, *dza, *d, *wn, *rn, *r, *a3, *tmp, *tmp2;
} ctx_t;

static double comp_violation(const double *y, const double *z, int m, int relaxed, double kappa) {
    double v = 0.0;
    for (int i = 0; i < m; ++i) {
        double t = y[i] * z[i];
        if (relaxed) t = fabs(t - kappa);
        if (t > v) v = t;
    }
    return v;
}

/* r = [E F 0; G H I] w + b, skipping the zero block and the identity */
static double residual(const ctx_t *cx, const double *w, double *r) {
    const int n = cx->n, m = cx->m, nr = n + m, N = cx->N;
    for (int i = 0; i < nr; ++i) {
        const double *row = cx->A + (size_t)i * N;
        double s = 0.0;
        for (int c = 0; c < nr; ++c) s += row[c] * w[c];
        r[i] = s;
    }
    for (int i = 0; i < m; ++i) r[n + i] += w[nr + i];
    double v = 0.0;
    for (int i = 0; i < nr; ++i) {
        r[i] += cx->b[i];
        double a = fabs(r[i]);
        if (!(a <= v)) v = isnan(a) ? INFINITY : a;
    }
    return v;
}

/* factorise at (y, z); returns 0 on success */
static int factor(ctx_t *cx, const double *y, const double *z) {
    int m = cx->m, n = cx->n, N = cx->N;
    if (cx->structured) {
        for (int i = 0; i < m; ++i) {
            int keep_y = y[i] >= z[i];
            double t = keep_y ? z[i] / y[i] : y[i] / z[i];
            cx->c[i] = keep_y ? 1.0 : -t;
            cx->e[i] = keep_y ? -t : 1.0;
            cx->iy[i] = keep_y ? 1.0 / y[i] : 0.0;
            cx->iz[i] = keep_y ? 0.0 : 1.0 / z[i];
        }
        for (int i = 0; i < m; ++i) {
            const double *s0 = cx->S0 + i * m;
            double *k = cx->K + i * m;
            for (int j = 0; j < m; ++j) k[j] = s0[j] * cx->c[j];
            k[i] += cx->e[i];
        }
        return lu_factor(cx->K, m, cx->piv);
    }
    /* dense: rows of A, then [0, diag(z), diag(y)] */
    memcpy(cx->K, cx->A, sizeof(double) * (size_t)(n + m) * N);
    double *C = cx->K + (size_t)(n + m) * N;
    memset(C, 0, sizeof(double) * (size_t)m * N);
    for (int i = 0; i < m; ++i) {
        C[(size_t)i * N + n + i] = z[i];
        C[(size_t)i * N + n + m + i] = y[i];
    }
    return lu_factor(cx->K, N, cx->piv);
}

/* cache the parts of the right-hand side shared by predictor and corrector */
static void prepare(ctx_t *cx, const double *r) {
    int n = cx->n, m = cx->m;
    if (cx->structured) {
        /* rho = G E^-1 r1 - r2, ex = -E^-1 r1 */
        if (n) {
            matvec(cx->GEinv, m, n, r, cx->rho);
            matvec(cx->Einv, n, n, r, cx->ex);
        } else {
            for (int i = 0; i < m; ++i) cx->rho[i] = 0.0;
        }
        for (int i = 0; i < m; ++i) cx->rho[i] -= r[n + i];
        for (int i = 0; i < n; ++i) cx->ex[i] = -cx->ex[i];
    }
}

/* Newton step for a1 = -r1, a2 = -r2, complementarity rhs a3; writes dx (if want_x), dy, dz */
static void step(ctx_t *cx, const double *r, const double *a3, int want_x, double *dx, double *dy, double *dz) {
    int n = cx->n, m = cx->m, N = cx->N;
    if (cx->structured) {
        double *p = cx->tmp, *u = cx->rhs;
        for (int i = 0; i < m; ++i) p[i] = a3[i] * cx->iz[i];
        for (int i = 0; i < m; ++i) {
            const double *s0 = cx->S0 + i * m;
            double s = 0.0;
            for (int j = 0; j < m; ++j) s += s0[j] * p[j];
            u[i] = cx->rho[i] - s - a3[i] * cx->iy[i];
        }
        lu_solve(cx->K, m, cx->piv, u);
        for (int i = 0; i < m; ++i) {
            dy[i] = p[i] + cx->c[i] * u[i];
            dz[i] = a3[i] * cx->iy[i] + cx->e[i] * u[i];
        }
        if (want_x && n) {
            for (int i = 0; i < n; ++i) {
                const double *row = cx->EinvF + i * m;
                double s = 0.0;
                for (int j = 0; j < m; ++j) s += row[j] * dy[j];
                dx[i] = cx->ex[i] - s;
            }
        }
        return;
    }
    double *x = cx->rhs;
    for (int i = 0; i < n + m; ++i) x[i] = -r[i];
    for (int i = 0; i < m; ++i) x[n + m + i] = a3[i];
    lu_solve(cx->K, N, cx->piv, x);
    if (want_x) memcpy(dx, x, sizeof(double) * n);
    memcpy(dy, x + n, sizeof(double) * m);
    memcpy(dz, x + n + m, sizeof(double) * m);
}

static void solve_one(ctx_t *cx, double *w, const double *o, int64_t *status, int64_t *iters,
                      double *res_out) {
    const int n = cx->n, m = cx->m, N = cx->N;
    const int relaxed = o[O_RELAXED] != 0.0;
    const double kappa_target = relaxed ? o[O_KAPPA] : 0.0;
    const double kappa_floor = relaxed ? o[O_KAPPA] : o[O_KAPPA_TOL] / o[O_UNDERCUT];
    const double comp_tol = relaxed ? o[O_CENTRALITY_TOL] * o[O_KAPPA] : o[O_KAPPA_TOL];
    const double rtol = o[O_RESIDUAL_TOL];
    const int max_iter = (int)o[O_MAX_ITER], max_bt = (int)o[O_MAX_BACKTRACKS];
    double *r = cx->r, *rn = cx->rn, *wn = cx->wn, *d = cx->d, *a3 = cx->a3;
    double *dya = cx->dya, *dza = cx->dza;

    double eqv = residual(cx, w, r);
    double cv = comp_violation(w + n, w + n + m, m, relaxed, kappa_target);
    *status = ST_ITERATION_LIMIT;
    *iters = 0;
    for (int it = 0; it <= max_iter; ++it) {
        *res_out = eqv;
        if (eqv <= rtol && cv <= comp_tol) { *status = ST_CONVERGED; return; }
        if (it == max_iter) return;
        const double *y = w + n, *z = w + n + m;
        int bad = factor(cx, y, z) != 0;
        double alpha = 0.0;
        if (!bad) {
            prepare(cx, r);
            for (int i = 0; i < m; ++i) a3[i] = kappa_target - y[i] * z[i];
            step(cx, r, a3, 0, NULL, dya, dza);
            double s = 1.0;
            for (int i = 0; i < m; ++i) {
                double t = -dya[i] / y[i];
                if (t > s) s = t;
                t = -dza[i] / z[i];
                if (t > s) s = t;
            }
            double aa = 1.0 / s, mu = 0.0, mu_aff = 0.0;
            for (int i = 0; i < m; ++i) {
                mu += y[i] * z[i];
                mu_aff += (y[i] + aa * dya[i]) * (z[i] + aa * dza[i]);
            }
            mu /= m;
            mu_aff /= m;
            double ratio = mu_aff / mu;
            if (!(ratio > 0.0)) ratio = 0.0;
            if (ratio > 1.0) ratio = 1.0;
            double kap = ratio * ratio * ratio * mu;
            if (kap < kappa_floor) kap = kappa_floor;
            for (int i = 0; i < m; ++i) a3[i] = kap - y[i] * z[i] - dya[i] * dza[i];
            step(cx, r, a3, 1, d, d + n, d + n + m);
            double smax = -INFINITY;
            for (int i = 0; i < N; ++i)
                if (!isfinite(d[i])) { bad = 1; break; }
            if (!bad) {
                for (int i = 0; i < 2 * m; ++i) {
                    double t = -d[n + i] / w[n + i];
                    if (t > smax) smax = t;
                }
                double tau = 1.0 - cv;
                if (tau < o[O_STEP_FRACTION]) tau = o[O_STEP_FRACTION];
                alpha = smax > 0.0 ? (tau / smax < 1.0 ? tau / smax : 1.0) : 1.0;
            }
        }
        if (bad) { for (int i = 0; i < N; ++i) d[i] = 0.0; alpha = 0.0; }
        /* the equality rows are linear and the Newton step solves them: A d = -r, so
           r(w + a d) = (1 - a) r up to rounding; the exact residual is recomputed
           whenever this estimate says the tolerance is near */
        double *ad = cx->tmp2;
        if (bad) { for (int i = 0; i < n + m; ++i) ad[i] = 0.0; }
        else { for (int i = 0; i < n + m; ++i) ad[i] = -r[i]; }
        double eq_new = eqv, cv_new = cv;
        for (int k = 0; k <= max_bt; ++k) {
            for (int i = 0; i < N; ++i) wn[i] = w[i] + alpha * d[i];
            eq_new = 0.0;
            for (int i = 0; i < n + m; ++i) {
                rn[i] = r[i] + alpha * ad[i];
                double a = fabs(rn[i]);
                if (!(a <= eq_new)) eq_new = isnan(a) ? INFINITY : a;
            }
            if (eq_new <= 10.0 * rtol) eq_new = residual(cx, wn, rn);
            cv_new = comp_violation(wn + n, wn + n + m, m, relaxed, kappa_target);
            int ok = (eq_new < eqv) || (cv_new < cv);
            if (k == max_bt || ok) break;
            alpha *= 0.5;
        }
        memcpy(w, wn, sizeof(double) * N);
        memcpy(r, rn, sizeof(double) * (n + m));
        eqv = eq_new;
        cv = cv_new;
        *iters += 1;
        double wmax = 0.0;
        for (int i = 0; i < N; ++i) { double a = fabs(w[i]); if (a > wmax) wmax = a; }
        int ls = alpha < o[O_MIN_STEP];
        int big = wmax > o[O_MAX_NORM];
        *res_out = eqv;
        if (bad || ls || big) {
            if (eqv <= rtol && cv <= comp_tol) *status = ST_CONVERGED;
            else if (bad) *status = ST_NUMERICAL;
            else if (ls) *status = ST_LINE_SEARCH;
            else *status = ST_DIVERGED;
            return;
        }
    }
}

static int make_ctx(ctx_t *cx, int n, int m, int structured, double **buf, int **piv) {
    const int N = n + 2 * m;
    const int k = structured ? m : N;
    size_t nd = (size_t)k * k + 14 * (size_t)N + 8 * (size_t)m + 16;
    *buf = (double *)malloc(sizeof(double) * nd);
    *piv = (int *)malloc(sizeof(int) * (size_t)(k + 1));
    if (!*buf || !*piv) { free(*buf); free(*piv); return -1; }
    cx->n = n; cx->m = m; cx->N = N; cx->structured = structured;
    double *p = *buf;
    cx->K = p; p += (size_t)k * k;
    cx->c = p; p += m; cx->e = p; p += m; cx->iy = p; p += m; cx->iz = p; p += m;
    cx->rho = p; p += m; cx->dya = p; p += m; cx->dza = p; p += m; cx->a3 = p; p += m;
    cx->ex = p; p += N; cx->rhs = p; p += N; cx->d = p; p += N; cx->wn = p; p += N;
    cx->rn = p; p += N; cx->r = p; p += N; cx->tmp = p; p += N; cx->tmp2 = p; p += N;
    cx->piv = *piv;
    return 0;
}

static void bind(ctx_t *cx, int i, const double *A, const double *b, const double *Einv,
                 const double *GEinv, const double *EinvF, const double *S0) {
    const int n = cx->n, m = cx->m, N = cx->N;
    const size_t nr = (size_t)(n + m);
    cx->A = A + (size_t)i * nr * N;
    cx->b = b ? b + (size_t)i * nr : NULL;
    if (cx->structured) {
        cx->Einv = Einv + (size_t)i * n * n;
        cx->GEinv = GEinv + (size_t)i * m * n;
        cx->EinvF = EinvF + (size_t)i * n * m;
        cx->S0 = S0 + (size_t)i * m * m;
    }
}

/* Implicit derivatives (eq. 17): for each problem, factorise at its (y, z) in w and solve
 * the Newton system for the k right-hand-side columns (a1; a2; a3) (a3 may be NULL = 0).
 * a1: (B, n, k), a2: (B, m, k), a3: (B, m, k), out: (B, N, k); ok[i] = 0 if singular. */
int cimpc_ipm_sensitivity(int B, int n, int m, int structured, const double *A,
                          const double *Einv, const double *GEinv, const double *EinvF,
                          const double *S0, const double *w, int k, const double *a1,
                          const double *a2, const double *a3, double *out, int64_t *ok) {
    const int N = n + 2 * m;
    ctx_t cx;
    double *buf;
    int *piv;
    if (make_ctx(&cx, n, m, structured, &buf, &piv)) return -1;
    double *P = (double *)malloc(sizeof(double) * ((size_t)m * k + 1));
    if (!P) { free(buf); free(piv); return -1; }
    for (int i = 0; i < B; ++i) {
        bind(&cx, i, A, NULL, Einv, GEinv, EinvF, S0);
        const double *wi = w + (size_t)i * N;
        const double *A1 = a1 + (size_t)i * n * k, *A2 = a2 + (size_t)i * m * k;
        const double *A3 = a3 ? a3 + (size_t)i * m * k : NULL;
        double *oi = out + (size_t)i * N * k;
        double *DX = oi, *DY = oi + (size_t)n * k, *DZ = oi + (size_t)(n + m) * k;
        ok[i] = factor(&cx, wi + n, wi + n + m) == 0;
        if (!ok[i]) {
            memset(oi, 0, sizeof(double) * (size_t)N * k);
            continue;
        }
        if (!structured) {
            memcpy(DX, A1, sizeof(double) * (size_t)n * k);
            memcpy(DY, A2, sizeof(double) * (size_t)m * k);
            if (A3) memcpy(DZ, A3, sizeof(double) * (size_t)m * k);
            else memset(DZ, 0, sizeof(double) * (size_t)m * k);
            lu_solve_multi(cx.K, N, cx.piv, oi, k);
        } else {
            /* U (in DY) = A2 - GEinv A1 - S0 P - A3 iy,  P = A3 iz */
            memcpy(DY, A2, sizeof(double) * (size_t)m * k);
            if (n) matmul_sub(cx.GEinv, m, n, A1, k, DY);
            if (A3) {
                for (int r = 0; r < m; ++r)
                    for (int c = 0; c < k; ++c) P[(size_t)r * k + c] = A3[(size_t)r * k + c] * cx.iz[r];
                matmul_sub(cx.S0, m, m, P, k, DY);
                for (int r = 0; r < m; ++r)
                    for (int c = 0; c < k; ++c) DY[(size_t)r * k + c] -= A3[(size_t)r * k + c] * cx.iy[r];
            }
            lu_solve_multi(cx.K, m, cx.piv, DY, k);
            /* DZ = A3 iy + e U, DY = P + c U */
            for (int r = 0; r < m; ++r) {
                double *dz = DZ + (size_t)r * k, *dy = DY + (size_t)r * k;
                for (int c = 0; c < k; ++c) {
                    double u = dy[c];
                    dz[c] = (A3 ? A3[(size_t)r * k + c] * cx.iy[r] : 0.0) + cx.e[r] * u;
                    dy[c] = (A3 ? P[(size_t)r * k + c] : 0.0) + cx.c[r] * u;
                }
            }
            /* DX = Einv A1 - EinvF DY */
            if (n) {
                memset(DX, 0, sizeof(double) * (size_t)n * k);
                matmul_sub(cx.Einv, n, n, A1, k, DX);
                for (size_t q = 0; q < (size_t)n * k; ++q) DX[q] = -DX[q];
                matmul_sub(cx.EinvF, n, m, DY, k, DX);
            }
        }
        for (size_t q = 0; q < (size_t)N * k; ++q)
            if (!isfinite(oi[q])) { ok[i] = 0; memset(oi, 0, sizeof(double) * (size_t)N * k); break; }
    }
    free(P);
    free(buf);
    free(piv);
    return 0;
}

/* Entry point (ctypes).  Einv, GEinv, EinvF, S0 may be NULL for the dense solver.
 * Returns 0, or -1 if the workspace could not be allocated. */
int cimpc_ipm_solve(int B, int n, int m, int structured, const double *A, const double *b,
                    const double *Einv, const double *GEinv, const double *EinvF, const double *S0,
                    double *w, int64_t *status, int64_t *iters, const double *opts, double *res) {
    const int N = n + 2 * m;
    ctx_t cx;
    double *buf;
    int *piv;
    if (make_ctx(&cx, n, m, structured, &buf, &piv)) return -1;
    for (int i = 0; i < B; ++i) {
        bind(&cx, i, A, b, Einv, GEinv, EinvF, S0);
        double *wi = w + (size_t)i * N, *ri = res + 4 * (size_t)i;
        solve_one(&cx, wi, opts, status + i, iters + i, ri);
        /* summary: [residual, max y∘z, mean y∘z, max |y∘z − κ|] */
        double mx = 0.0, sum = 0.0, cen = 0.0;
        for (int j = 0; j < m; ++j) {
            double t = wi[n + j] * wi[n + m + j];
            if (t > mx) mx = t;
            sum += t;
            double c = fabs(t - opts[O_KAPPA]);
            if (c > cen) cen = c;
        }
        ri[1] = mx; ri[2] = sum / m; ri[3] = cen;
    }
    free(buf);
    free(piv);
    return 0;
}

/* A module object so that the shared library is importable (and locatable) as a Python extension. */
static struct PyModuleDef kernel_module = {PyModuleDef_HEAD_INIT, "_ipm_kernel",
                                           "Compiled interior-point LCP loop (used through ctypes).", -1, NULL};

PyMODINIT_FUNC PyInit__ipm_kernel(void) { return PyModule_Create(&kernel_module); }
