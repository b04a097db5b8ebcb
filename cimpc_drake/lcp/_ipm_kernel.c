/*
 * Compiled inner loop of the batched interior-point LCP solver.
 *
 * The same algorithm as FactoredLcp._run_numpy in solver.py (Mehrotra
 * predictor-corrector, fraction to the boundary, backtracking on the
 * residual norms, per-problem convergence), written as a plain loop over
 * the problems of a batch so that the small dense linear algebra of contact
 * LCPs is not dominated by per-call interpreter overhead.  A CPython
 * extension (arrays through the buffer protocol, the GIL released while it
 * runs); the numpy implementation stays the reference and the fallback.
 *
 * Problem (paper eq. 13): E x + F y + f = 0, G x + H y + z + h = 0,
 * y o z = 0, y, z >= 0; w = (x, y, z), N = n + 2m.
 *
 * linear solver 1 ("structured", eqs. 23-30): x eliminated with the
 * pre-computed E^-1, G E^-1, E^-1 F, S0 = H - G E^-1 F; one of (dy_i, dz_i)
 * eliminated per pair (the one whose partner is larger), leaving
 * (S0 diag(c) + diag(e)) u = rho - S0 p - q, an m x m LU per iteration
 * (column-major, size-specialised for the robots' m).  rho = G E^-1 r1 - r2 and
 * -E^-1 r1 are scaled with the residual between iterations instead of recomputed.
 * linear solver 0 ("dense"): LU of the full N x N Newton matrix (row-major).
 *
 * gn_search: the tracking optimiser's trial points (planning/tracking.py, eqs. 21, 32, 33) and
 * its backtracking line search on the exact-penalty merit, each trial one batched solve of the
 * loop above, so that a Gauss-Newton iteration costs one call (the Python iteration on the numpy
 * path is its reference).
 *
 * All arrays are C-contiguous doubles.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* a corrector step shorter than this is retried without the second-order term */
#define CORRECTOR_MIN_STEP 0.1

enum { ST_CONVERGED = 0, ST_ITERATION_LIMIT = 1, ST_LINE_SEARCH = 2, ST_NUMERICAL = 3, ST_DIVERGED = 4 };

/* options vector layout (must match solver.py) */
enum {
    O_RELAXED = 0, O_KAPPA, O_KAPPA_TOL, O_RESIDUAL_TOL, O_CENTRALITY_TOL, O_MAX_ITER,
    O_UNDERCUT, O_MAX_BACKTRACKS, O_STEP_FRACTION, O_MIN_STEP, O_MAX_NORM, O_COUNT
};


/* dot product with four independent accumulators: a single accumulator makes every
   multiply-add wait for the previous one (latency bound); four chains run in parallel */
static inline double dot(const double *restrict a, const double *restrict b, int k) {
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    int c = 0;
    for (; c + 4 <= k; c += 4) {
        s0 += a[c] * b[c];
        s1 += a[c + 1] * b[c + 1];
        s2 += a[c + 2] * b[c + 2];
        s3 += a[c + 3] * b[c + 3];
    }
    for (; c < k; ++c) s0 += a[c] * b[c];
    return (s0 + s1) + (s2 + s3);
}

/* LU with partial pivoting of a k x k matrix stored COLUMN-major (a[c * k + r]), in place:
 * P K = L U with L unit lower (below the diagonal) and U upper; dinv receives the
 * reciprocals of U's diagonal (the solves multiply instead of divide).  Column-major
 * storage makes the pivot search, the elimination and both triangular solves run over
 * contiguous columns (axpy form: no dependent dot-product chains).
 * Returns 0, or -1 if singular. */
static inline __attribute__((always_inline)) int lu_factor(double *restrict a, int k, int *restrict piv,
                                                           double *restrict dinv) {
    for (int j = 0; j < k; ++j) {
        double *restrict cj = a + (size_t)j * k;
        int p = j;
        double best = fabs(cj[j]);
        for (int i = j + 1; i < k; ++i) {
            double v = fabs(cj[i]);
            if (v > best) { best = v; p = i; }
        }
        piv[j] = p;
        if (!(best > 0.0) || !isfinite(best)) return -1;
        if (p != j)
            for (int c = 0; c < k; ++c) {
                double *col = a + (size_t)c * k;
                double t = col[j]; col[j] = col[p]; col[p] = t;
            }
        double inv = 1.0 / cj[j];
        dinv[j] = inv;
        for (int i = j + 1; i < k; ++i) cj[i] *= inv;
        for (int c = j + 1; c < k; ++c) {
            double *restrict cc = a + (size_t)c * k;
            double u = cc[j];
            if (u != 0.0)  /* the dense Newton matrix has many zeros */
                for (int i = j + 1; i < k; ++i) cc[i] -= u * cj[i];
        }
    }
    return 0;
}

/* x <- K^-1 x with the factors of lu_factor */
static inline __attribute__((always_inline)) void lu_solve(const double *restrict a, int k,
                                                           const int *restrict piv,
                                                           const double *restrict dinv, double *restrict x) {
    for (int j = 0; j < k; ++j) {
        int p = piv[j];
        if (p != j) { double t = x[j]; x[j] = x[p]; x[p] = t; }
    }
    for (int j = 0; j < k - 1; ++j) {
        const double xj = x[j];
        const double *restrict cj = a + (size_t)j * k;
        if (xj != 0.0)
            for (int i = j + 1; i < k; ++i) x[i] -= xj * cj[i];
    }
    for (int j = k - 1; j >= 0; --j) {
        const double xj = x[j] * dinv[j];
        x[j] = xj;
        const double *restrict cj = a + (size_t)j * k;
        for (int i = 0; i < j; ++i) x[i] -= xj * cj[i];
    }
}

/* The same factorisation for a ROW-major matrix (a[r * k + c]), used by the dense
 * reference solver: at its sizes (N = n + 2m) this layout measured faster than the
 * column-major one (its zero multipliers skip whole row updates). */
static inline __attribute__((always_inline)) int lu_factor_rm(double *restrict a, int k, int *restrict piv, double *restrict dinv) {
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
        dinv[j] = inv;
        const double *rowj = a + j * k;
        for (int i = j + 1; i < k; ++i) {
            double *rowi = a + i * k;
            double l = rowi[j] * inv;
            rowi[j] = l;
            if (l != 0.0)  /* the dense Newton matrix has many zero multipliers */
                for (int c = j + 1; c < k; ++c) rowi[c] -= l * rowj[c];
        }
    }
    return 0;
}

static inline __attribute__((always_inline)) void lu_solve_rm(const double *restrict a, int k, const int *restrict piv, const double *restrict dinv,
                     double *restrict x) {
    for (int j = 0; j < k; ++j) {
        int p = piv[j];
        if (p != j) { double t = x[j]; x[j] = x[p]; x[p] = t; }
    }
    for (int i = 1; i < k; ++i) {
        x[i] -= dot(a + i * k, x, i);
    }
    for (int i = k - 1; i >= 0; --i) {
        const double *row = a + i * k;
        x[i] = (x[i] - dot(row + i + 1, x + i + 1, k - i - 1)) * dinv[i];
    }
}

/* size-specialised copies for the contact-LCP sizes (the loop bounds become constants,
   so the compiler unrolls and schedules them); other sizes take the generic path */
#define CIMPC_SIZES(X) X(4) X(6) X(8) X(16) X(24)                  /* m of the robots' LCPs */
#define CIMPC_DENSE_SIZES(X) X(12) X(18) X(19) X(41) X(43) X(66)  /* their N = n + 2m */
#define LU_F(K) static int lu_factor_##K(double *a, int *p, double *d) { return lu_factor(a, K, p, d); }
#define LU_S(K) static void lu_solve_##K(const double *a, const int *p, const double *d, double *x) { lu_solve(a, K, p, d, x); }
CIMPC_SIZES(LU_F)
CIMPC_SIZES(LU_S)
static int lu_factor_any(double *a, int k, int *p, double *d) { return lu_factor(a, k, p, d); }
static void lu_solve_any(const double *a, int k, const int *p, const double *d, double *x) { lu_solve(a, k, p, d, x); }
#define LU_FR(K) static int lu_factor_rm_##K(double *a, int *p, double *d) { return lu_factor_rm(a, K, p, d); }
#define LU_SR(K) static void lu_solve_rm_##K(const double *a, const int *p, const double *d, double *x) { lu_solve_rm(a, K, p, d, x); }
CIMPC_DENSE_SIZES(LU_FR)
CIMPC_DENSE_SIZES(LU_SR)
static int lu_factor_rm_any(double *a, int k, int *p, double *d) { return lu_factor_rm(a, k, p, d); }
static void lu_solve_rm_any(const double *a, int k, const int *p, const double *d, double *x) { lu_solve_rm(a, k, p, d, x); }
#define CASE_FR(K) case K: return lu_factor_rm_##K(a, p, d);
#define CASE_SR(K) case K: lu_solve_rm_##K(a, p, d, x); return;
static int lu_factor_rm_n(double *a, int k, int *p, double *d) {
    switch (k) { CIMPC_DENSE_SIZES(CASE_FR) default: return lu_factor_rm_any(a, k, p, d); }
}
static void lu_solve_rm_n(const double *a, int k, const int *p, const double *d, double *x) {
    switch (k) { CIMPC_DENSE_SIZES(CASE_SR) default: lu_solve_rm_any(a, k, p, d, x); }
}
#define CASE_F(K) case K: return lu_factor_##K(a, p, d);
#define CASE_S(K) case K: lu_solve_##K(a, p, d, x); return;
static int lu_factor_n(double *a, int k, int *p, double *d) {
    switch (k) { CIMPC_SIZES(CASE_F) default: return lu_factor_any(a, k, p, d); }
}
static void lu_solve_n(const double *a, int k, const int *p, const double *d, double *x) {
    switch (k) { CIMPC_SIZES(CASE_S) default: lu_solve_any(a, k, p, d, x); }
}

/* solve for nc right-hand sides stored as the row-major k x nc matrix X with the factors of
 * lu_factor (rs = 1, cs = k: column-major) or lu_factor_rm (rs = k, cs = 1): entry (i, j)
 * of the factors is a[i * rs + j * cs] */
static void lu_solve_multi(const double *a, int k, size_t rs, size_t cs, const int *piv, const double *dinv,
                           double *X, int nc) {
    for (int j = 0; j < k; ++j) {
        int p = piv[j];
        if (p != j) {
            double *xj = X + (size_t)j * nc, *xp = X + (size_t)p * nc;
            for (int c = 0; c < nc; ++c) { double t = xj[c]; xj[c] = xp[c]; xp[c] = t; }
        }
    }
    for (int j = 0; j < k; ++j) {
        const double *xj = X + (size_t)j * nc;
        for (int i = j + 1; i < k; ++i) {
            double l = a[i * rs + j * cs];
            if (l == 0.0) continue;
            double *xi = X + (size_t)i * nc;
            for (int c = 0; c < nc; ++c) xi[c] -= l * xj[c];
        }
    }
    for (int j = k - 1; j >= 0; --j) {
        double *xj = X + (size_t)j * nc;
        double inv = dinv[j];
        for (int c = 0; c < nc; ++c) xj[c] *= inv;
        for (int i = 0; i < j; ++i) {
            double u = a[i * rs + j * cs];
            if (u == 0.0) continue;
            double *xi = X + (size_t)i * nc;
            for (int c = 0; c < nc; ++c) xi[c] -= u * xj[c];
        }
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

/* Y (m x nc) -= M X for M given by its transpose MT (m x m, row-major) */
static void matmul_sub_t(const double *MT, int m, const double *X, int nc, double *Y) {
    for (int j = 0; j < m; ++j) {
        const double *mj = MT + (size_t)j * m, *xj = X + (size_t)j * nc;
        for (int i = 0; i < m; ++i) {
            const double v = mj[i];
            if (v == 0.0) continue;
            double *yi = Y + (size_t)i * nc;
            for (int c = 0; c < nc; ++c) yi[c] -= v * xj[c];
        }
    }
}

/* out = M v (+ add), M rows x cols */
static void matvec(const double *M, int rows, int cols, const double *v, double *out) {
    for (int i = 0; i < rows; ++i) {
        out[i] = dot(M + (size_t)i * cols, v, cols);
    }
}

typedef struct {
    int n, m, N, structured;
    /* per-problem data pointers */
    const double *A, *f, *h, *Einv, *GEinv, *EinvF, *S0;
    /* workspace */
    double *K;            /* factorised matrix: m*m column-major (structured) or N*N row-major (dense) */
    const double *S0T;    /* transpose of S0 (structured), precomputed by the caller */
    int *piv;
    int *zidx, nz;        /* pairs that keep dz (y_i < z_i), from factor() */
    double *c, *e, *iy, *iz, *rho, *ex, *rhs;
    double *dya, *dza, *d, *wn, *rn, *r, *a3, *tmp, *tmp2, *dinv;
    /* equilibration (scaling.py): row factors rs = [D1, D2], column factors cs = [Cx, Cy]
       (NULL: unscaled); scaled data fs = D1 f, hs = D2 h; pair weights om = D2 / Cy;
       per-pair complementarity targets kt (relaxed mode: kappa om) */
    const double *rs, *cs, *irs, *ics, *om, *iom;  /* and their reciprocals (scaling.py) */
    double *fs, *hs, *kt, *d2, *ones;
} ctx_t;

/* converge mode: max y_i z_i (scaled units); relaxed mode: max |y_i z_i - kt_i| / om_i, the
   distance to the central path in the caller's units */
static double comp_violation(const double *y, const double *z, int m, int relaxed, const double *kt,
                             const double *iom) {
    double v = 0.0;
    for (int i = 0; i < m; ++i) {
        double t = y[i] * z[i];
        if (relaxed) t = fabs(t - kt[i]) * iom[i];
        if (t > v) v = t;
    }
    return v;
}

/* largest alpha <= 1 with (y, z) + alpha (dy, dz) >= (1 - tau) (y, z); -1 if d is not finite */
static double boundary_step(const double *w, const double *d, int n, int m, double tau) {
    double smax = -INFINITY;
    for (int i = 0; i < n + 2 * m; ++i)
        if (!isfinite(d[i])) return -1.0;
    for (int i = 0; i < 2 * m; ++i) {
        double t = -d[n + i] / w[n + i];
        if (t > smax) smax = t;
    }
    return smax > 0.0 ? (tau / smax < 1.0 ? tau / smax : 1.0) : 1.0;
}

/* r = [E F 0; G H I] w + b, skipping the zero block and the identity */
static double residual(const ctx_t *cx, const double *w, double *r) {
    const int n = cx->n, m = cx->m, nr = n + m, N = cx->N;
    for (int i = 0; i < nr; ++i) {
        r[i] = dot(cx->A + (size_t)i * N, w, nr);
    }
    for (int i = 0; i < m; ++i) r[n + i] += w[nr + i];
    double v = 0.0;
    for (int i = 0; i < nr; ++i) {
        r[i] += i < n ? cx->f[i] : cx->h[i - n];
        double a = fabs(r[i]);
        if (!(a <= v)) v = isnan(a) ? INFINITY : a;
    }
    return v;
}

/* factorise at (y, z); returns 0 on success */
static int factor(ctx_t *cx, const double *y, const double *z) {
    int m = cx->m, n = cx->n, N = cx->N;
    if (cx->structured) {
        cx->nz = 0;
        for (int i = 0; i < m; ++i) {
            int keep_y = y[i] >= z[i];
            if (!keep_y) cx->zidx[cx->nz++] = i;
            double t = keep_y ? z[i] / y[i] : y[i] / z[i];
            cx->c[i] = keep_y ? 1.0 : -t;
            cx->e[i] = keep_y ? -t : 1.0;
            cx->iy[i] = keep_y ? 1.0 / y[i] : 0.0;
            cx->iz[i] = keep_y ? 0.0 : 1.0 / z[i];
        }
        /* K = S0 diag(c) + diag(e), column-major: column j is c_j S0[:, j] (S0T row j) */
        for (int j = 0; j < m; ++j) {
            const double *s0 = cx->S0T + (size_t)j * m;
            double *k = cx->K + (size_t)j * m;
            const double cj = cx->c[j];
            for (int i = 0; i < m; ++i) k[i] = s0[i] * cj;
            k[j] += cx->e[j];
        }
        return lu_factor_n(cx->K, m, cx->piv, cx->dinv);
    }
    /* dense (row-major): rows of A, then [0, diag(z), diag(y)] */
    memcpy(cx->K, cx->A, sizeof(double) * (size_t)(n + m) * N);
    double *C = cx->K + (size_t)(n + m) * N;
    memset(C, 0, sizeof(double) * (size_t)m * N);
    for (int i = 0; i < m; ++i) {
        C[(size_t)i * N + n + i] = z[i];
        C[(size_t)i * N + n + m + i] = y[i];
    }
    return lu_factor_rm_n(cx->K, N, cx->piv, cx->dinv);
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
        for (int i = 0; i < m; ++i) {
            p[i] = a3[i] * cx->iz[i];
            u[i] = cx->rho[i] - a3[i] * cx->iy[i];
        }
        /* u -= S0 p: p is zero where y_i >= z_i (dy_i kept), so only the columns of the
           pairs that keep dz_i contribute (contiguous columns of S0^T) */
        for (int q = 0; q < cx->nz; ++q) {
            const int j = cx->zidx[q];
            const double pj = p[j];
            const double *restrict col = cx->S0T + (size_t)j * m;
            for (int i = 0; i < m; ++i) u[i] -= pj * col[i];
        }
        lu_solve_n(cx->K, m, cx->piv, cx->dinv, u);
        for (int i = 0; i < m; ++i) {
            dy[i] = p[i] + cx->c[i] * u[i];
            dz[i] = a3[i] * cx->iy[i] + cx->e[i] * u[i];
        }
        if (want_x && n) {
            for (int i = 0; i < n; ++i) {
                dx[i] = cx->ex[i] - dot(cx->EinvF + i * m, dy, m);
            }
        }
        return;
    }
    double *x = cx->rhs;
    for (int i = 0; i < n + m; ++i) x[i] = -r[i];
    for (int i = 0; i < m; ++i) x[n + m + i] = a3[i];
    lu_solve_rm_n(cx->K, N, cx->piv, cx->dinv, x);
    if (want_x) memcpy(dx, x, sizeof(double) * n);
    memcpy(dy, x + n, sizeof(double) * m);
    memcpy(dz, x + n + m, sizeof(double) * m);
}

static void solve_core(ctx_t *cx, double *w, const double *o, int64_t *status, int64_t *iters,
                       double *res_out) {
    const int n = cx->n, m = cx->m, N = cx->N;
    const int relaxed = o[O_RELAXED] != 0.0;
    const double *kt = cx->kt, *iom = cx->iom;
    const double kappa_floor = o[O_KAPPA_TOL] / o[O_UNDERCUT];  /* converge mode */
    const double comp_tol = relaxed ? o[O_CENTRALITY_TOL] * o[O_KAPPA] : o[O_KAPPA_TOL];
    const double rtol = o[O_RESIDUAL_TOL];
    const int max_iter = (int)o[O_MAX_ITER], max_bt = (int)o[O_MAX_BACKTRACKS];
    double *r = cx->r, *rn = cx->rn, *wn = cx->wn, *d = cx->d, *a3 = cx->a3;
    double *dya = cx->dya, *dza = cx->dza;

    double eqv = residual(cx, w, r);
    int prepared = 0; /* rho, ex are up to date for the current r */
    double cv = comp_violation(w + n, w + n + m, m, relaxed, kt, iom);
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
            if (!prepared) prepare(cx, r);
            for (int i = 0; i < m; ++i) a3[i] = kt[i] - y[i] * z[i];
            step(cx, r, a3, 0, NULL, dya, dza);
            double s = 1.0;
            for (int i = 0; i < m; ++i) {
                double t = -dya[i] / y[i];
                if (t > s) s = t;
                t = -dza[i] / z[i];
                if (t > s) s = t;
            }
            /* mu: mean excess of the products over their targets kt (0 in converge mode);
               relaxed mode follows the shifted central path y o z = kt + sigma mu 1 */
            double aa = 1.0 / s, mu = 0.0, mu_aff = 0.0;
            for (int i = 0; i < m; ++i) {
                mu += y[i] * z[i] - kt[i];
                mu_aff += (y[i] + aa * dya[i]) * (z[i] + aa * dza[i]) - kt[i];
            }
            mu /= m;
            mu_aff /= m;
            double ratio = mu_aff / mu;
            if (!(ratio > 0.0)) ratio = 0.0;
            if (ratio > 1.0) ratio = 1.0;
            double kap = ratio * ratio * ratio * mu;
            if (relaxed) {
                if (!(kap > 0.0)) kap = 0.0;
                for (int i = 0; i < m; ++i) a3[i] = kt[i] + kap - y[i] * z[i] - dya[i] * dza[i];
            } else {
                if (kap < kappa_floor) kap = kappa_floor;
                for (int i = 0; i < m; ++i) a3[i] = kap - y[i] * z[i] - dya[i] * dza[i];
            }
            step(cx, r, a3, 1, d, d + n, d + n + m);
            /* relaxed mode: the distance to the central point relative to kappa (a
               point far from it must not step to within 1 - tau of the boundary) */
            double tau = 1.0 - (relaxed ? cv / o[O_KAPPA] : cv);
            if (tau < o[O_STEP_FRACTION]) tau = o[O_STEP_FRACTION];
            alpha = boundary_step(w, d, n, m, tau);
            if (!(alpha >= 0.0)) bad = 1;
            else if (alpha < CORRECTOR_MIN_STEP) {
                /* safeguard: the second-order term can cancel the centring of a pair far
                   below its target; try the plain centred Newton step */
                double *d2 = cx->d2;
                for (int i = 0; i < m; ++i) a3[i] += dya[i] * dza[i];
                step(cx, r, a3, 1, d2, d2 + n, d2 + n + m);
                double alpha2 = boundary_step(w, d2, n, m, tau);
                if (alpha2 > alpha) { memcpy(d, d2, sizeof(double) * N); alpha = alpha2; }
            }
        }
        if (bad) { for (int i = 0; i < N; ++i) d[i] = 0.0; alpha = 0.0; }
        /* the equality rows are linear and the Newton step solves them: A d = -r, so
           r(w + a d) = (1 - a) r up to rounding; the exact residual is recomputed
           whenever this estimate says the iterate has converged */
        double *ad = cx->tmp2;
        if (bad) { for (int i = 0; i < n + m; ++i) ad[i] = 0.0; }
        else { for (int i = 0; i < n + m; ++i) ad[i] = -r[i]; }
        double eq_new = eqv, cv_new = cv;
        int exact = 0;
        for (int k = 0; k <= max_bt; ++k) {
            for (int i = 0; i < n; ++i) wn[i] = w[i] + alpha * d[i];
            /* (y, z) stay >= 0 also when rounding undercuts the fraction to the boundary */
            for (int i = n; i < N; ++i) { double t = w[i] + alpha * d[i]; wn[i] = t > 0.0 ? t : 0.0; }
            eq_new = 0.0;
            for (int i = 0; i < n + m; ++i) {
                rn[i] = r[i] + alpha * ad[i];
                double a = fabs(rn[i]);
                if (!(a <= eq_new)) eq_new = isnan(a) ? INFINITY : a;
            }
            cv_new = comp_violation(wn + n, wn + n + m, m, relaxed, kt, iom);
            /* confirm with the exact residual only when the estimate says "converged" */
            exact = eq_new <= 10.0 * rtol && cv_new <= comp_tol;
            if (exact) eq_new = residual(cx, wn, rn);
            int ok = (eq_new < eqv) || (cv_new < cv);
            if (k == max_bt || ok) break;
            alpha *= 0.5;
        }
        memcpy(w, wn, sizeof(double) * N);
        memcpy(r, rn, sizeof(double) * (n + m));
        /* rho and ex are linear in r: while r is the (1 - alpha) scaling of the previous
           residual they scale with it; an exactly recomputed residual needs prepare() */
        if (cx->structured && !exact && !bad) {
            const double s = 1.0 - alpha;
            for (int i = 0; i < m; ++i) cx->rho[i] *= s;
            for (int i = 0; i < n; ++i) cx->ex[i] *= s;
            prepared = 1;
        } else {
            prepared = 0;
        }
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

/* w (caller units) <-> scaled units: x / Cx, y / Cy, D2 z */
static void to_scaled(const ctx_t *cx, double *w) {
    const int k = cx->n + cx->m, m = cx->m;
    if (!cx->rs) return;
    for (int i = 0; i < k; ++i) w[i] *= cx->ics[i];
    for (int i = 0; i < m; ++i) w[k + i] *= cx->rs[cx->n + i];
}

static void to_caller(const ctx_t *cx, double *w) {
    const int k = cx->n + cx->m, m = cx->m;
    if (!cx->rs) return;
    for (int i = 0; i < k; ++i) w[i] *= cx->cs[i];
    for (int i = 0; i < m; ++i) w[k + i] *= cx->irs[cx->n + i];
}

/* one problem: w in the caller's units on entry and exit; res_out the caller-unit residual */
static void solve_one(ctx_t *cx, double *w, const double *o, int64_t *status, int64_t *iters,
                      double *res_out) {
    const int m = cx->m, nr = cx->n + cx->m;
    const int relaxed = o[O_RELAXED] != 0.0;
    for (int i = 0; i < m; ++i) cx->kt[i] = relaxed ? o[O_KAPPA] * cx->om[i] : 0.0;
    to_scaled(cx, w);
    solve_core(cx, w, o, status, iters, res_out);
    to_caller(cx, w);
    if (cx->rs) {
        double v = 0.0;
        for (int i = 0; i < nr; ++i) {
            double a = fabs(cx->r[i] * cx->irs[i]);
            if (!(a <= v)) v = isnan(a) ? INFINITY : a;
        }
        *res_out = v;
    }
}

static int make_ctx(ctx_t *cx, int n, int m, int structured, double **buf, int **piv) {
    const int N = n + 2 * m;
    const int k = structured ? m : N;
    const size_t kt = structured ? (size_t)m * m : 0;  /* S0T */
    size_t nd = (size_t)k * k + kt + 17 * (size_t)N + 12 * (size_t)m + 16;
    *buf = (double *)malloc(sizeof(double) * nd);
    *piv = (int *)malloc(sizeof(int) * (size_t)(k + m + 1));
    if (!*buf || !*piv) { free(*buf); free(*piv); return -1; }
    cx->n = n; cx->m = m; cx->N = N; cx->structured = structured;
    double *p = *buf;
    cx->K = p; p += (size_t)k * k;
    cx->S0T = NULL;
    p += kt;
    cx->c = p; p += m; cx->e = p; p += m; cx->iy = p; p += m; cx->iz = p; p += m;
    cx->rho = p; p += m; cx->dya = p; p += m; cx->dza = p; p += m; cx->a3 = p; p += m;
    cx->ex = p; p += N; cx->rhs = p; p += N; cx->d = p; p += N; cx->wn = p; p += N;
    cx->rn = p; p += N; cx->r = p; p += N; cx->tmp = p; p += N; cx->tmp2 = p; p += N;
    cx->dinv = p; p += N;
    cx->fs = p; p += N; cx->hs = p; p += m; cx->ones = p; p += m; cx->kt = p; p += m; cx->d2 = p; p += N;
    for (int i = 0; i < m; ++i) cx->ones[i] = 1.0;
    cx->rs = cx->cs = cx->irs = cx->ics = NULL;
    cx->om = cx->iom = cx->ones;
    cx->piv = *piv;
    cx->zidx = *piv + k;
    cx->nz = 0;
    return 0;
}

static void bind(ctx_t *cx, int i, const double *A, const double *f, const double *h, const double *Einv,
                 const double *GEinv, const double *EinvF, const double *S0, const double *sc) {
    const int n = cx->n, m = cx->m, N = cx->N;
    const size_t nr = (size_t)(n + m);
    cx->A = A + (size_t)i * nr * N;
    cx->f = f ? f + (size_t)i * n : NULL;
    cx->h = h ? h + (size_t)i * m : NULL;
    if (sc) {
        /* per problem: [D1 D2 | Cx Cy | 1/D1 1/D2 | 1/Cx 1/Cy | om | 1/om] (scaling.py) */
        cx->rs = sc + (size_t)i * (4 * nr + 2 * (size_t)m);
        cx->cs = cx->rs + nr;
        cx->irs = cx->cs + nr;
        cx->ics = cx->irs + nr;
        cx->om = cx->ics + nr;
        cx->iom = cx->om + m;
        if (cx->f) {
            for (int j = 0; j < n; ++j) cx->fs[j] = cx->rs[j] * cx->f[j];
            for (int j = 0; j < m; ++j) cx->hs[j] = cx->rs[n + j] * cx->h[j];
            cx->f = cx->fs;
            cx->h = cx->hs;
        }
    } else {
        cx->rs = cx->cs = cx->irs = cx->ics = NULL;
        cx->om = cx->iom = cx->ones;
    }
    if (cx->structured) {
        cx->Einv = Einv + (size_t)i * n * n;
        cx->GEinv = GEinv + (size_t)i * m * n;
        cx->EinvF = EinvF + (size_t)i * n * m;
        cx->S0T = S0 + (size_t)i * m * m;  /* the caller passes S0 transposed (kernel.py) */
    }
}

/* Implicit derivatives (eq. 17): for each problem, factorise at its (y, z) in w and solve
 * the Newton system for the k right-hand-side columns (a1; a2; a3) (a3 may be NULL = 0).
 * a1: (B, n, k), a2: (B, m, k), a3: (B, m, k), out: (B, N, k); ok[i] = 0 if singular. */
static int ipm_sensitivity(int B, int n, int m, int structured, const double *A,
                          const double *Einv, const double *GEinv, const double *EinvF,
                          const double *S0, const double *sc, const double *w, int k, const double *a1,
                          const double *a2, const double *a3, double *out, int64_t *ok) {
    const int N = n + 2 * m;
    ctx_t cx;
    double *buf;
    int *piv;
    if (make_ctx(&cx, n, m, structured, &buf, &piv)) return -1;
    double *P = (double *)malloc(sizeof(double) * ((size_t)m * k + (sc ? (size_t)N * k : 0) + 1));
    if (!P) { free(buf); free(piv); return -1; }
    double *SA = P + (size_t)m * k;  /* scaled right-hand sides (sc only) */
    for (int i = 0; i < B; ++i) {
        bind(&cx, i, A, NULL, NULL, Einv, GEinv, EinvF, S0, sc);
        const double *wi = w + (size_t)i * N;
        const double *A1 = a1 + (size_t)i * n * k, *A2 = a2 + (size_t)i * m * k;
        const double *A3 = a3 ? a3 + (size_t)i * m * k : NULL;
        if (sc) {
            /* the Newton system in scaled units: rows times (D1, D2, om), unknowns
               (x / Cx, y / Cy, D2 z), at the scaled point */
            memcpy(cx.wn, wi, sizeof(double) * N);
            to_scaled(&cx, cx.wn);
            wi = cx.wn;
            double *S1 = SA, *S2 = SA + (size_t)n * k, *S3 = SA + (size_t)(n + m) * k;
            for (int r = 0; r < n; ++r)
                for (int c = 0; c < k; ++c) S1[(size_t)r * k + c] = A1[(size_t)r * k + c] * cx.rs[r];
            for (int r = 0; r < m; ++r)
                for (int c = 0; c < k; ++c) S2[(size_t)r * k + c] = A2[(size_t)r * k + c] * cx.rs[n + r];
            if (A3)
                for (int r = 0; r < m; ++r)
                    for (int c = 0; c < k; ++c) S3[(size_t)r * k + c] = A3[(size_t)r * k + c] * cx.om[r];
            A1 = S1; A2 = S2; A3 = A3 ? S3 : NULL;
        }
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
            lu_solve_multi(cx.K, N, N, 1, cx.piv, cx.dinv, oi, k);
        } else {
            /* U (in DY) = A2 - GEinv A1 - S0 P - A3 iy,  P = A3 iz */
            memcpy(DY, A2, sizeof(double) * (size_t)m * k);
            if (n) matmul_sub(cx.GEinv, m, n, A1, k, DY);
            if (A3) {
                for (int r = 0; r < m; ++r)
                    for (int c = 0; c < k; ++c) P[(size_t)r * k + c] = A3[(size_t)r * k + c] * cx.iz[r];
                matmul_sub_t(cx.S0T, m, P, k, DY);
                for (int r = 0; r < m; ++r)
                    for (int c = 0; c < k; ++c) DY[(size_t)r * k + c] -= A3[(size_t)r * k + c] * cx.iy[r];
            }
            lu_solve_multi(cx.K, m, 1, m, cx.piv, cx.dinv, DY, k);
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
        if (sc) {
            for (int r = 0; r < n + m; ++r) {
                const double s = cx.cs[r];
                for (int c = 0; c < k; ++c) oi[(size_t)r * k + c] *= s;
            }
            for (int r = 0; r < m; ++r) {
                const double s = cx.irs[n + r];
                for (int c = 0; c < k; ++c) DZ[(size_t)r * k + c] *= s;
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

/* The derivatives of eq. 17 w.r.t. theta = (f, h) (caller units) at the points w: per problem
 * out (N x k, k = n + m, row-major) = dw/d(f, h), columns [f | h].  In scaled units the
 * right-hand sides are a1 = -[D1 0], a2 = -[0 D2], a3 = 0, so the structured solve needs no
 * products with them: rho = a2 - G E^-1 a1 = [G E^-1 D1, -D2], U = K^-1 rho, dy = c U,
 * dz = e U, dx = [-E^-1 D1, 0] - E^-1 F dy; then the rows are unscaled (Cx, Cy, 1 / D2). */
static int ipm_derivatives(int B, int n, int m, int structured, const double *A,
                           const double *Einv, const double *GEinv, const double *EinvF,
                           const double *S0, const double *sc, const double *w, double *out, int64_t *ok) {
    const int N = n + 2 * m, k = n + m;
    ctx_t cx;
    double *buf;
    int *piv;
    if (make_ctx(&cx, n, m, structured, &buf, &piv)) return -1;
    for (int i = 0; i < B; ++i) {
        bind(&cx, i, A, NULL, NULL, Einv, GEinv, EinvF, S0, sc);
        const double *wi = w + (size_t)i * N;
        if (sc) {
            memcpy(cx.wn, wi, sizeof(double) * N);
            to_scaled(&cx, cx.wn);
            wi = cx.wn;
        }
        const double *rs = cx.rs, *cs = cx.cs;
        double *oi = out + (size_t)i * N * k;
        double *DX = oi, *DY = oi + (size_t)n * k, *DZ = oi + (size_t)(n + m) * k;
        ok[i] = factor(&cx, wi + n, wi + n + m) == 0;
        if (!ok[i]) {
            memset(oi, 0, sizeof(double) * (size_t)N * k);
            continue;
        }
        if (!structured) {
            memset(oi, 0, sizeof(double) * (size_t)N * k);
            for (int c = 0; c < k; ++c) oi[(size_t)c * k + c] = rs ? -rs[c] : -1.0;
            lu_solve_multi(cx.K, N, N, 1, cx.piv, cx.dinv, oi, k);
        } else {
            for (int r = 0; r < m; ++r) {
                double *dy = DY + (size_t)r * k;
                const double *ge = cx.GEinv + (size_t)r * n;
                for (int c = 0; c < n; ++c) dy[c] = rs ? ge[c] * rs[c] : ge[c];
                for (int c = 0; c < m; ++c) dy[n + c] = 0.0;
                dy[n + r] = rs ? -rs[n + r] : -1.0;
            }
            lu_solve_multi(cx.K, m, 1, m, cx.piv, cx.dinv, DY, k);
            for (int r = 0; r < m; ++r) {
                double *dz = DZ + (size_t)r * k, *dy = DY + (size_t)r * k;
                const double cr = cx.c[r], er = cx.e[r];
                for (int c = 0; c < k; ++c) {
                    const double u = dy[c];
                    dz[c] = er * u;
                    dy[c] = cr * u;
                }
            }
            if (n) {
                for (int r = 0; r < n; ++r) {
                    double *dx = DX + (size_t)r * k;
                    const double *ei = cx.Einv + (size_t)r * n;
                    for (int c = 0; c < n; ++c) dx[c] = rs ? -ei[c] * rs[c] : -ei[c];
                    for (int c = n; c < k; ++c) dx[c] = 0.0;
                }
                matmul_sub(cx.EinvF, n, m, DY, k, DX);
            }
        }
        if (sc) {
            for (int r = 0; r < n + m; ++r) {
                const double s = cs[r];
                for (int c = 0; c < k; ++c) oi[(size_t)r * k + c] *= s;
            }
            for (int r = 0; r < m; ++r) {
                const double s = cx.irs[n + r];
                for (int c = 0; c < k; ++c) DZ[(size_t)r * k + c] *= s;
            }
        }
        for (size_t q = 0; q < (size_t)N * k; ++q)
            if (!isfinite(oi[q])) { ok[i] = 0; memset(oi, 0, sizeof(double) * (size_t)N * k); break; }
    }
    free(buf);
    free(piv);
    return 0;
}

/* The batch loop.  Einv, GEinv, EinvF, S0 may be NULL for the dense solver.
 * Returns 0, or -1 if the workspace could not be allocated. */
static int ipm_solve(int B, int n, int m, int structured, const double *A, const double *f, const double *h,
                    const double *Einv, const double *GEinv, const double *EinvF, const double *S0,
                    const double *sc, double *w, int64_t *status, int64_t *iters, const double *opts,
                    double *res) {
    const int N = n + 2 * m;
    ctx_t cx;
    double *buf;
    int *piv;
    if (make_ctx(&cx, n, m, structured, &buf, &piv)) return -1;
    for (int i = 0; i < B; ++i) {
        bind(&cx, i, A, f, h, Einv, GEinv, EinvF, S0, sc);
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

/* ---------------------------------------------------------------- Gauss-Newton trial points
 * The tracking optimiser's evaluation of trial points (planning/tracking.py, paper eqs. 21, 32,
 * 33) and its backtracking line search on the exact-penalty merit J + mu |k|_1, in one call:
 * for alpha = 1, 1/2, ... (at most max_halvings halvings; no search when dz is NULL):
 *   z_t = z + alpha dz = [u_0, q_1, ..., u_{H-1}, q_H] (s = nu + nq entries per knot),
 *   theta_t = (q_{t-1}, q_t, u_t) - (shift_t, shift_t, 0) (q_{-1}, q_0 given; shift: the
 *   periodic reference's whole periods, NULL for none),
 *   f = f0 + Df theta, h = h0 + Dh theta, h[0:nc] -= offsets (eq. 38, (nc,) held over the
 *   horizon; NULL for none),
 *   the batched LCP solve (ipm_solve) from the warm start (x - shift, max(y, floor),
 *   max(z, floor)) or the cold start (0, slack, slack),
 *   k_t = q_{t+1} - (x_t + shift_t) (eq. 32),
 *   J = 1/2 (|cq q - rq|^2 + |cv (q_{t+1} - q_t) - rv|^2 + |su u - ru|^2)
 *       + 1/2 w sum max(0, |u| - umax)^2 and its gradient (eq. 33; umax NULL: unbounded),
 *   accepted when m_t = J + mu |k|_1 is finite and m_t <= merit + 1e-4 alpha min(D, 0).
 * The same arithmetic as TrackingOptimizer's Python path (its reference). */
static int all_finite(const double *a, size_t k);

typedef struct {
    int H, nq, nu, nc, m, s, nth, structured;
    const double *A, *Einv, *GEinv, *EinvF, *S0T, *sc;  /* the window's factored LCPs */
    const double *f0, *Df, *h0, *Dh, *shift, *offs, *qm1, *q0, *warm, *opts;
    const double *cq, *cv, *su, *umax;
    double *rq, *rv, *ru;  /* the cost's targets, from the reference (gn_targets) */
    const double *refq, *refu, *stride, *tsv;  /* reference q (T + 2, nq), u (T, nu), stride or NULL, term sv */
    int t0, T;
    double floor_, slack, ulw, hstep;
    int clock;  /* 0: CLOCK_MONOTONIC (time.perf_counter), 1: CLOCK_THREAD_CPUTIME_ID (time.thread_time) */
    double *theta, *f, *h;  /* workspace (H nth, H nq, H m) */
} gn_t;

/* r of the cost for the horizon from absolute knot t0 at q_0 (TrackingOptimizer._targets):
 * q̄_j = q[j mod T] + (j div T) stride (periodic) or q[min(j, T + 1)], ū_k = u[k mod T] or
 * u[min(k, T - 1)]; rq = cq q̄_{t+1}, rv = tsv (q̄_{t+1} − q̄_t) / h (plus tsv_0 q_0 / h at t = 0),
 * ru = su ū_t */
static void gn_targets(gn_t *g) {
    const int H = g->H, nq = g->nq, nu = g->nu, T = g->T;
    const double h = g->hstep;
    for (int t = 0; t < H; ++t) {
        for (int i = 0; i < nq; ++i) {
            double qb[2];
            for (int a = 0; a < 2; ++a) {  /* q̄ of absolute configuration index t0 + 1 + t + a */
                const long j = (long)g->t0 + 1 + t + a;
                if (g->stride) qb[a] = g->refq[(size_t)(j % T) * nq + i] + (double)(j / T) * g->stride[i];
                else qb[a] = g->refq[(size_t)(j < T + 1 ? j : T + 1) * nq + i];
            }
            const size_t idx = (size_t)t * nq + i;
            g->rq[idx] = g->cq[idx] * qb[1];
            g->rv[idx] = g->tsv[idx] * ((qb[1] - qb[0]) / h);
            if (t == 0) g->rv[idx] += g->tsv[idx] * g->q0[i] / h;
        }
        const long k = (long)g->t0 + t;
        const double *ub = g->refu + (size_t)(g->stride ? k % T : (k < T - 1 ? k : T - 1)) * nu;
        for (int i = 0; i < nu; ++i) g->ru[(size_t)t * nu + i] = g->su[(size_t)t * nu + i] * ub[i];
    }
}

static double gn_now(int clock) {
    struct timespec ts;
    clock_gettime(clock ? CLOCK_THREAD_CPUTIME_ID : CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* one trial point zt: W, status, iters, summ, k, grad and out = [J, |k|_1, |k|_inf];
 * returns 0, -1 (no memory), 2 / 3 (f / h not finite), 4 (z_t not finite), 5 (warm start not finite) */
static int gn_eval(gn_t *g, const double *zt, double *W, int64_t *status, int64_t *iters, double *summ,
                   double *k, double *grad, double *out, double *lcp_time) {
    const int H = g->H, nq = g->nq, nu = g->nu, s = g->s, nth = g->nth, m = g->m, N = nq + 2 * m;
    for (int t = 0; t < H; ++t) {
        const double *qp = t == 0 ? g->qm1 : (t == 1 ? g->q0 : zt + (size_t)(t - 2) * s + nu);
        const double *qc = t == 0 ? g->q0 : zt + (size_t)(t - 1) * s + nu;
        double *th = g->theta + (size_t)t * nth;
        memcpy(th, qp, sizeof(double) * nq);
        memcpy(th + nq, qc, sizeof(double) * nq);
        memcpy(th + 2 * nq, zt + (size_t)t * s, sizeof(double) * nu);
    }
    if (!all_finite(g->theta, (size_t)H * nth)) return 4;
    if (g->shift)
        for (int t = 0; t < H; ++t) {
            double *th = g->theta + (size_t)t * nth;
            const double *sh = g->shift + (size_t)t * nq;
            for (int i = 0; i < nq; ++i) { th[i] -= sh[i]; th[nq + i] -= sh[i]; }
        }
    for (int t = 0; t < H; ++t) {
        const double *th = g->theta + (size_t)t * nth;
        double *ft = g->f + (size_t)t * nq, *ht = g->h + (size_t)t * m;
        const double *Dft = g->Df + (size_t)t * nq * nth, *Dht = g->Dh + (size_t)t * m * nth;
        for (int i = 0; i < nq; ++i) ft[i] = g->f0[(size_t)t * nq + i] + dot(Dft + (size_t)i * nth, th, nth);
        for (int i = 0; i < m; ++i) ht[i] = g->h0[(size_t)t * m + i] + dot(Dht + (size_t)i * nth, th, nth);
        if (g->offs)
            for (int i = 0; i < g->nc; ++i) ht[i] -= g->offs[i];  /* held over the horizon */
    }
    if (!all_finite(g->f, (size_t)H * nq)) return 2;
    if (!all_finite(g->h, (size_t)H * m)) return 3;
    if (g->warm) {
        if (!all_finite(g->warm, (size_t)H * N)) return 5;
        for (int t = 0; t < H; ++t) {
            const double *wt = g->warm + (size_t)t * N;
            double *Wt = W + (size_t)t * N;
            for (int i = 0; i < nq; ++i) Wt[i] = g->shift ? wt[i] - g->shift[(size_t)t * nq + i] : wt[i];
            for (int i = nq; i < N; ++i) Wt[i] = wt[i] > g->floor_ ? wt[i] : g->floor_;
        }
    } else {
        for (int t = 0; t < H; ++t) {
            double *Wt = W + (size_t)t * N;
            for (int i = 0; i < nq; ++i) Wt[i] = 0.0;
            for (int i = nq; i < N; ++i) Wt[i] = g->slack;
        }
    }
    const double t_start = gn_now(g->clock);
    int rc = ipm_solve(H, nq, m, g->structured, g->A, g->f, g->h, g->Einv, g->GEinv, g->EinvF, g->S0T, g->sc,
                       W, status, iters, g->opts, summ);
    *lcp_time += gn_now(g->clock) - t_start;
    if (rc) return -1;
    for (int t = 0; t < H; ++t) {  /* a non-finite iterate: a numerical failure at a finite point */
        double *Wt = W + (size_t)t * N;
        if (!all_finite(Wt, (size_t)N)) {
            for (int i = 0; i < N; ++i) if (!isfinite(Wt[i])) Wt[i] = 0.0;
            status[t] = ST_NUMERICAL;
        }
    }
    double k1 = 0.0, kinf = 0.0;
    for (int t = 0; t < H; ++t) {
        const double *qf = zt + (size_t)t * s + nu, *x = W + (size_t)t * N;
        for (int i = 0; i < nq; ++i) {
            const double qn = g->shift ? x[i] + g->shift[(size_t)t * nq + i] : x[i];
            const double v = qf[i] - qn;
            k[(size_t)t * nq + i] = v;
            const double a = fabs(v);
            k1 += a;
            if (!(a <= kinf)) kinf = a;
        }
    }
    /* cost by blocks of S (tracking.py's _cost) */
    double jq = 0.0, jv = 0.0, ju = 0.0, jl = 0.0;
    for (int t = 0; t < H; ++t) {
        const double *u = zt + (size_t)t * s, *qf = u + nu;
        const double *qprev = t > 0 ? zt + (size_t)(t - 1) * s + nu : NULL;
        double *gt = grad + (size_t)t * s;
        for (int i = 0; i < nq; ++i) {
            const size_t j = (size_t)t * nq + i;
            const double eq = g->cq[j] * qf[i] - g->rq[j];
            const double dq = qprev ? qf[i] - qprev[i] : qf[i];
            const double ev = g->cv[j] * dq - g->rv[j];
            jq += eq * eq;
            jv += ev * ev;
            const double gv = g->cv[j] * ev;
            gt[nu + i] = g->cq[j] * eq + gv;
            if (t > 0) gt[nu + i - s] -= gv;  /* the previous knot's q_t enters this velocity */
        }
        for (int i = 0; i < nu; ++i) {
            const size_t j = (size_t)t * nu + i;
            const double eu = g->su[j] * u[i] - g->ru[j];
            ju += eu * eu;
            gt[i] = g->su[j] * eu;
        }
    }
    double J = 0.5 * (jq + jv + ju);
    if (g->umax) {
        for (int t = 0; t < H; ++t) {
            const double *u = zt + (size_t)t * s;
            double *gt = grad + (size_t)t * s;
            for (int i = 0; i < nu; ++i) {
                const double a = fabs(u[i]) - g->umax[i];
                const double over = a > 0.0 ? a : 0.0;
                jl += over * over;
                const double sg = u[i] > 0.0 ? 1.0 : (u[i] < 0.0 ? -1.0 : 0.0);
                gt[i] += g->ulw * over * sg;
            }
        }
        J += 0.5 * g->ulw * jl;
    }
    out[0] = J; out[1] = k1; out[2] = kinf;
    return 0;
}

/* The line search from the Newton solution sol = [dz; nu] of the KKT system (eq. 37), or, with
 * sol NULL, the one evaluation at z.  mu = max(mu, 1.1 |nu|_inf), merit = J + mu |k|_1 and
 * D = grad . dz - mu |k|_1 at the current point (J, |k|_1, grad); returns 6 when sol is not
 * finite (nothing evaluated).  scal = [J, |k|_1, |k|_inf, merit_t, alpha, accepted, LCP seconds,
 * trials, mu, merit, alpha |dz|_inf]; the outputs hold the last trial point. */
static int gn_search(gn_t *g, const double *z, const double *sol, const double *gcur, double J, double k1,
                     double mu, int max_halvings, double *zt, double *W, int64_t *status, int64_t *iters,
                     double *summ, double *k, double *grad, double *scal) {
    const int H = g->H, s = g->s, nq = g->nq, nth = g->nth, m = g->m;
    const int nu = g->nu;
    const size_t nz = (size_t)H * s;
    const double *dz = sol;
    double merit = 0.0, D = 0.0, dzmax = 0.0;
    if (sol) {
        if (!all_finite(sol, nz + (size_t)H * nq)) return 6;
        double numax = 0.0;
        for (size_t i = nz; i < nz + (size_t)H * nq; ++i) { double a = fabs(sol[i]); if (a > numax) numax = a; }
        if (1.1 * numax > mu) mu = 1.1 * numax;
        merit = J + mu * k1;
        D = dot(gcur, dz, (int)nz) - mu * k1;
        for (size_t i = 0; i < nz; ++i) { double a = fabs(dz[i]); if (a > dzmax) dzmax = a; }
    }
    double *buf = (double *)malloc(sizeof(double) * ((size_t)H * (nth + 3 * nq + m + nu) + 1));
    if (!buf) return -1;
    g->theta = buf;
    g->f = buf + (size_t)H * nth;
    g->h = g->f + (size_t)H * nq;
    g->rq = g->h + (size_t)H * m;
    g->rv = g->rq + (size_t)H * nq;
    g->ru = g->rv + (size_t)H * nq;
    gn_targets(g);
    double alpha = 1.0, out[3] = {0.0, 0.0, 0.0}, lcp_time = 0.0, mt = INFINITY;
    int accepted = 0, trials = 0, rc = 0;
    for (int j = 0; j <= (dz ? max_halvings : 0); ++j) {
        if (dz) for (size_t i = 0; i < nz; ++i) zt[i] = z[i] + alpha * dz[i];
        else memcpy(zt, z, sizeof(double) * nz);
        trials += 1;
        rc = gn_eval(g, zt, W, status, iters, summ, k, grad, out, &lcp_time);
        if (rc) break;
        mt = out[0] + mu * out[1];
        if (!dz || (isfinite(mt) && mt <= merit + 1e-4 * alpha * (D < 0.0 ? D : 0.0))) { accepted = 1; break; }
        alpha *= 0.5;
    }
    free(buf);
    scal[0] = out[0]; scal[1] = out[1]; scal[2] = out[2]; scal[3] = mt;
    scal[4] = alpha; scal[5] = accepted; scal[6] = lcp_time; scal[7] = trials;
    scal[8] = mu; scal[9] = merit; scal[10] = alpha * dzmax;
    return rc;
}

/* ---------------------------------------------------------------- Python entry points
 * Arrays arrive through the buffer protocol (C-contiguous, 8-byte items; the caller,
 * kernel.py, guarantees the dtypes and shapes); None stands for an absent array. */
typedef struct { Py_buffer v[16]; int count; } bufs_t;

static void release(bufs_t *b) {
    for (int i = 0; i < b->count; ++i) PyBuffer_Release(&b->v[i]);
    b->count = 0;
}

/* pointer of o's buffer (NULL for None); returns -1 with a Python error set on failure */
static int getbuf(bufs_t *b, PyObject *o, int writable, void **out) {
    if (o == Py_None) { *out = NULL; return 0; }
    Py_buffer *v = &b->v[b->count];
    if (PyObject_GetBuffer(o, v, PyBUF_C_CONTIGUOUS | (writable ? PyBUF_WRITABLE : 0)) != 0) return -1;
    b->count += 1;
    if (v->itemsize != 8) {
        PyErr_SetString(PyExc_TypeError, "_ipm_kernel: arrays must have 8-byte items");
        return -1;
    }
    *out = v->buf;
    return 0;
}

static int all_finite(const double *a, size_t k) {
    double s = 0.0;
    for (size_t i = 0; i < k; ++i) s += a[i] * 0.0;  /* NaN for any NaN or Inf entry */
    return s == 0.0;
}

/* solve(structured, B, n, m, A, f, h, Einv, GEinv, EinvF, S0, sc, w, status, iters, opts, res) -> code
 * code: 0 done; 1 done, some iterate not finite; 2 f not finite; 3 h not finite (nothing solved). */
static PyObject *py_solve(PyObject *self, PyObject *args) {
    int structured, B, n, m;
    PyObject *o[13];
    if (!PyArg_ParseTuple(args, "iiiiOOOOOOOOOOOOO", &structured, &B, &n, &m, &o[0], &o[1], &o[2], &o[3],
                          &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12]))
        return NULL;
    bufs_t b = {.count = 0};
    void *p[13];
    static const int writable[13] = {0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 0, 1};
    for (int i = 0; i < 13; ++i)
        if (getbuf(&b, o[i], writable[i], &p[i])) { release(&b); return NULL; }
    const int N = n + 2 * m;
    long code = 0;
    int rc = 0;
    Py_BEGIN_ALLOW_THREADS
    if (!all_finite((const double *)p[1], (size_t)B * n)) code = 2;
    else if (!all_finite((const double *)p[2], (size_t)B * m)) code = 3;
    else {
        rc = ipm_solve(B, n, m, structured, p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9],
                       p[10], p[11], p[12]);
        if (!all_finite((const double *)p[8], (size_t)B * N)) code = 1;
    }
    Py_END_ALLOW_THREADS
    release(&b);
    if (rc != 0) return PyErr_NoMemory();
    return PyLong_FromLong(code);
}

/* sensitivity(structured, B, n, m, A, Einv, GEinv, EinvF, S0, sc, w, k, a1, a2, a3, out, ok) -> None */
static PyObject *py_sensitivity(PyObject *self, PyObject *args) {
    int structured, B, n, m, k;
    PyObject *o[12];
    if (!PyArg_ParseTuple(args, "iiiiOOOOOOOiOOOOO", &structured, &B, &n, &m, &o[0], &o[1], &o[2], &o[3],
                          &o[4], &o[5], &o[6], &k, &o[7], &o[8], &o[9], &o[10], &o[11]))
        return NULL;
    bufs_t b = {.count = 0};
    void *p[12];
    static const int writable[12] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1};
    for (int i = 0; i < 12; ++i)
        if (getbuf(&b, o[i], writable[i], &p[i])) { release(&b); return NULL; }
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = ipm_sensitivity(B, n, m, structured, p[0], p[1], p[2], p[3], p[4], p[5], p[6], k, p[7], p[8], p[9],
                         p[10], p[11]);
    Py_END_ALLOW_THREADS
    release(&b);
    if (rc != 0) return PyErr_NoMemory();
    Py_RETURN_NONE;
}

/* derivatives(structured, B, n, m, A, Einv, GEinv, EinvF, S0, sc, w, out, ok) -> None */
static PyObject *py_derivatives(PyObject *self, PyObject *args) {
    int structured, B, n, m;
    PyObject *o[9];
    if (!PyArg_ParseTuple(args, "iiiiOOOOOOOOO", &structured, &B, &n, &m, &o[0], &o[1], &o[2], &o[3],
                          &o[4], &o[5], &o[6], &o[7], &o[8]))
        return NULL;
    bufs_t b = {.count = 0};
    void *p[9];
    static const int writable[9] = {0, 0, 0, 0, 0, 0, 0, 1, 1};
    for (int i = 0; i < 9; ++i)
        if (getbuf(&b, o[i], writable[i], &p[i])) { release(&b); return NULL; }
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = ipm_derivatives(B, n, m, structured, p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]);
    Py_END_ALLOW_THREADS
    release(&b);
    if (rc != 0) return PyErr_NoMemory();
    Py_RETURN_NONE;
}

/* gn_search(ints, arrays, par, scal) -> code (see gn_search / gn_eval; 0 done, -1 never returned:
 * MemoryError).  ints = (structured, H, nq, nu, nc, m, max_halvings, clock, t0, T); arrays, NGN of
 * them: A, Einv, GEinv, EinvF, S0T, sc, f0, Df, h0, Dh, shift, offsets, qm1, q0, z, sol, warm, opts,
 * cq, cv, su, umax, reference q, reference u, stride, tsv, gradient at z (None allowed where gn_t
 * and gn_search allow NULL), then the outputs zt, W, status, iters, summ, k, grad;
 * par = [warm floor, cold slack, limit weight, J, |k|_1, mu, h]. */
#define NGN 34
static PyObject *py_gn_search(PyObject *self, PyObject *args) {
    int ints[10];
    PyObject *arr, *opar, *oscal;
    if (!PyArg_ParseTuple(args, "(iiiiiiiiii)OOO", &ints[0], &ints[1], &ints[2], &ints[3], &ints[4], &ints[5],
                          &ints[6], &ints[7], &ints[8], &ints[9], &arr, &opar, &oscal))
        return NULL;
    if (!PyTuple_Check(arr) || PyTuple_GET_SIZE(arr) != NGN) {
        PyErr_SetString(PyExc_TypeError, "_ipm_kernel.gn_search: 33 arrays expected");
        return NULL;
    }
    struct { Py_buffer v[NGN + 2]; int count; } b = {.count = 0};
    void *p[NGN + 2];
    for (int i = 0; i < NGN + 2; ++i) {
        PyObject *o = i < NGN ? PyTuple_GET_ITEM(arr, i) : (i == NGN ? opar : oscal);
        int writable = i >= NGN - 7 && i != NGN;
        if (o == Py_None) { p[i] = NULL; continue; }
        Py_buffer *v = &b.v[b.count];
        if (PyObject_GetBuffer(o, v, PyBUF_C_CONTIGUOUS | (writable ? PyBUF_WRITABLE : 0)) != 0) {
            for (int j = 0; j < b.count; ++j) PyBuffer_Release(&b.v[j]);
            return NULL;
        }
        b.count += 1;
        if (v->itemsize != 8) {
            for (int j = 0; j < b.count; ++j) PyBuffer_Release(&b.v[j]);
            PyErr_SetString(PyExc_TypeError, "_ipm_kernel.gn_search: arrays must have 8-byte items");
            return NULL;
        }
        p[i] = v->buf;
    }
    const double *par = p[NGN];
    gn_t g = {.structured = ints[0], .H = ints[1], .nq = ints[2], .nu = ints[3], .nc = ints[4], .m = ints[5],
              .clock = ints[7], .t0 = ints[8], .T = ints[9]};
    g.s = g.nu + g.nq;
    g.nth = 2 * g.nq + g.nu;
    g.A = p[0]; g.Einv = p[1]; g.GEinv = p[2]; g.EinvF = p[3]; g.S0T = p[4]; g.sc = p[5];
    g.f0 = p[6]; g.Df = p[7]; g.h0 = p[8]; g.Dh = p[9]; g.shift = p[10]; g.offs = p[11];
    g.qm1 = p[12]; g.q0 = p[13]; g.warm = p[16]; g.opts = p[17];
    g.cq = p[18]; g.cv = p[19]; g.su = p[20]; g.umax = p[21];
    g.refq = p[22]; g.refu = p[23]; g.stride = p[24]; g.tsv = p[25];
    g.floor_ = par[0]; g.slack = par[1]; g.ulw = par[2]; g.hstep = par[6];
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = gn_search(&g, p[14], p[15], p[26], par[3], par[4], par[5], ints[6], p[27], p[28], p[29], p[30], p[31],
                   p[32], p[33], p[NGN + 1]);
    Py_END_ALLOW_THREADS
    for (int j = 0; j < b.count; ++j) PyBuffer_Release(&b.v[j]);
    if (rc == -1) return PyErr_NoMemory();
    return PyLong_FromLong(rc);
}

static PyMethodDef kernel_methods[] = {
    {"solve", py_solve, METH_VARARGS, "Run the interior-point iteration on a batch in place (see kernel.py)."},
    {"sensitivity", py_sensitivity, METH_VARARGS, "Newton solves at given points (see kernel.py)."},
    {"derivatives", py_derivatives, METH_VARARGS, "d(x, y, z)/d(f, h) at given points (see kernel.py)."},
    {"gn_search", py_gn_search, METH_VARARGS, "Gauss-Newton trial points and line search (see kernel.py)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef kernel_module = {PyModuleDef_HEAD_INIT, "_ipm_kernel",
                                           "Compiled interior-point LCP loop.", -1, kernel_methods};

/* interface version, checked by kernel.py (2: equilibration arrays; 3: derivatives; 4: reciprocals in sc; 5: S0 passed transposed;
   6: gn_search) */
PyMODINIT_FUNC PyInit__ipm_kernel(void) {
    PyObject *mod = PyModule_Create(&kernel_module);
    if (mod && PyModule_AddIntConstant(mod, "ABI", 6) != 0) { Py_DECREF(mod); return NULL; }
    return mod;
}
