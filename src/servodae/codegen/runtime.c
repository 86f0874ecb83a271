/* The compiled time loops of servodae: the one implementation of each
 * time loop and of the Newton iteration (why C, measured: runtime.py).
 *
 * The loops take a model's generated kernels (kernels.py) as function
 * pointers, with the model's sizes and tables as arguments, so one library,
 * compiled once per machine (runtime.py) with -O2 -ffp-contract=off and no
 * fast-math, serves every model: IEEE arithmetic, no fused multiply-adds.
 * Loaded with ctypes, which releases the GIL during the call, so the
 * threads of a sweep run it on all cores.
 *
 * Kernels (data pointers of C-contiguous float64 arrays, matrices
 * row-major): resjac(y, yp, gam, par, r, Jy, Jyp) the residual F and its
 * Jacobians dF/dy, dF/dyp; newton(y, yp, gam, par, c0, r, A, d) F and the
 * Newton system of a BDF step with the velocities eliminated; adm(y, gam,
 * par, v) the first violated admissibility condition or -1 (v a work array
 * of NCOND); blk(k, y, gam, par, r, J) block k of a block lower-triangular
 * algebraic system.  ND is the number of differential components
 * y[:ND] = (q, q_dot), HPOW the powers of h that scale the Newton
 * increments before the convergence test (kernels.newton_powers).
 * Matrices are row-major; ``lda`` is a row stride.
 *
 * Status: info[0] one of servodae.errors.Status (success is the caller's
 * zero), info[1] the step, info[2] the equation with the largest residual,
 * info[3] the condition index; finfo[0] the residual norm, finfo[1] the
 * last scaled increment; stats[0..2] the Newton iterations, Jacobian
 * evaluations and LU factorizations (added to).  Decoded in one place, servodae.integrators.base.check_status.
 * runtime.py puts one "#define STATUS_<NAME> <code>" line per member of
 * Status before this file when it compiles it (and the codes are part of
 * the library's name), so there is no number here to keep in step.
 * A loop returns 0, or -1 when its work arrays cannot be allocated.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#ifndef STATUS_SUCCESS
#error "compile runtime.c through servodae.codegen.runtime, which defines the status codes from servodae.errors.Status"
#endif

typedef int64_t (*resjac_t)(double *, double *, double *, double *, double *, double *, double *);
typedef int64_t (*newton_t)(double *, double *, double *, double *, double, double *, double *, double *);
typedef int64_t (*pointwise_t)(double *, double *, double *, double *);
typedef int64_t (*block_t)(int64_t, double *, double *, double *, double *, double *);

/* The ABI version: runtime.py refuses a library of another. */
int64_t servodae_runtime_version(void) { return 1; }

/* Gaussian elimination with row equilibration and partial pivoting on the
 * leading n x n block of A (row stride lda); 0 for a (numerically) singular
 * matrix.  Small dense systems (n <= ~60): cheaper in-line than LAPACK. */
static int solve_dense(double *A, int64_t lda, double *b, int64_t n) {
    for (int64_t i = 0; i < n; ++i) {
        double s = 0.0;
        for (int64_t j = 0; j < n; ++j) {
            double v = fabs(A[i * lda + j]);
            if (v > s) s = v;
        }
        if (s == 0.0) return 0;
        double inv = 1.0 / s;
        for (int64_t j = 0; j < n; ++j) A[i * lda + j] *= inv;
        b[i] *= inv;
    }
    for (int64_t k = 0; k < n; ++k) {
        int64_t p = k;
        double amax = fabs(A[k * lda + k]);
        for (int64_t i = k + 1; i < n; ++i) {
            double v = fabs(A[i * lda + k]);
            if (v > amax) {
                amax = v;
                p = i;
            }
        }
        if (amax < 1e-300) return 0;
        if (p != k) {
            for (int64_t j = 0; j < n; ++j) {
                double t = A[k * lda + j];
                A[k * lda + j] = A[p * lda + j];
                A[p * lda + j] = t;
            }
            double t = b[k];
            b[k] = b[p];
            b[p] = t;
        }
        double piv = A[k * lda + k];
        for (int64_t i = k + 1; i < n; ++i) {
            double f = A[i * lda + k] / piv;
            if (f != 0.0) {
                for (int64_t j = k + 1; j < n; ++j) A[i * lda + j] -= f * A[k * lda + j];
                b[i] -= f * b[k];
            }
        }
    }
    for (int64_t i = n - 1; i >= 0; --i) {
        double s = b[i];
        for (int64_t j = i + 1; j < n; ++j) s -= A[i * lda + j] * b[j];
        b[i] = s / A[i * lda + i];
    }
    return 1;
}

/* Newton has converged (scaled increment below tol), or stalled at the
 * round-off floor of an ill-conditioned (index 3/5, small h) matrix. */
static int stop(double err, double errp, int64_t it, double tol) {
    return err < tol || (it >= 2 && err < 1e-5 && err > 0.25 * errp);
}

/* The index of the largest |r_i| (the first NaN). */
static int64_t worst(const double *r, int64_t n) {
    int64_t k = 0;
    double v = 0.0;
    for (int64_t i = 0; i < n; ++i) {
        if (fabs(r[i]) > v || r[i] != r[i]) {
            v = fabs(r[i]);
            k = i;
        }
    }
    return k;
}

/* sqrt(sum r_i^2), summed in order */
static double norm2(const double *r, int64_t n) {
    double s = 0.0;
    for (int64_t i = 0; i < n; ++i) s += r[i] * r[i];
    return sqrt(s);
}

/* The status of a stopped loop (info[0..3], finfo[0]); the caller sets
 * finfo[1]. */
static void newton_status(int64_t *info, double *finfo, int64_t status, int64_t n, int64_t eq, double norm) {
    info[0] = status;
    info[1] = n;
    info[2] = eq;
    finfo[0] = norm;
}

static void condition_status(int64_t *info, int64_t n, int64_t c) {
    info[0] = STATUS_CONDITION_FAILED;
    info[1] = n;
    info[3] = c;
}

/* Work arrays of a loop in one allocation; NULL if out of memory. */
static double *work(int64_t n) { return (double *)calloc((size_t)(n > 0 ? n : 1), sizeof(double)); }

/* Fixed-step BDF (backward Euler for nalpha == 2):
 * y'_{n+1} ~ (alpha[0] y_{n+1} + sum_j alpha[j] y_{n+1-j}) / h for the
 * differential components y[:ND]; hist[j] is y_{n-j}.  Y has nsteps rows
 * of N, hist nh rows of N, gam rows of gs (row n: the reference at step n + 1). */
int64_t bdf_run(newton_t newton, pointwise_t adm, const double *HPOW, int64_t ND, int64_t NCOND,
                const double *alpha, int64_t nalpha, double h, const double *hist, int64_t nh, int64_t N,
                double *gam, int64_t gs, double *par, double tol, int64_t maxit,
                double *Y, int64_t nsteps, int64_t *info, double *finfo, int64_t *stats) {
    int64_t k = nalpha - 1;
    double *mem = work(nh * N + 2 * N + 2 * ND + N * N + N + NCOND + N);
    if (!mem) return -1;
    double *H = mem, *y = H + nh * N, *yp = y + N, *base = yp + ND, *r = base + ND;
    double *A = r + N, *d = A + N * N, *vbuf = d + N, *wt = vbuf + NCOND;
    memcpy(H, hist, sizeof(double) * (size_t)(nh * N));
    double c0 = alpha[0] / h;
    int64_t NQ = ND / 2;
    for (int64_t i = 0; i < N; ++i) wt[i] = pow(h, HPOW[i]);
    for (int64_t n = 0; n < nsteps; ++n) {
        double *g = gam + n * gs;
        if (nh >= 2 && (n > 0 || k > 1)) {
            for (int64_t i = 0; i < N; ++i) y[i] = 2.0 * H[i] - H[N + i];
        } else {
            for (int64_t i = 0; i < N; ++i) y[i] = H[i];
        }
        for (int64_t i = 0; i < ND; ++i) {
            double s = 0.0;
            for (int64_t j = 1; j <= k; ++j) s += alpha[j] * H[(j - 1) * N + i];
            base[i] = s / h;
        }
        int ok = 0;
        double err = 0.0, errp = 1e300;
        for (int64_t it = 0; it < maxit; ++it) {
            for (int64_t i = 0; i < ND; ++i) yp[i] = c0 * y[i] + base[i];
            newton(y, yp, g, par, c0, r, A, d);
            stats[1] += 1;
            stats[2] += 1;
            if (!solve_dense(A, N, d, N - NQ)) {
                newton_status(info, finfo, STATUS_SINGULAR, n, worst(r, N), norm2(r, N));
                goto done;
            }
            for (int64_t i = N - 1; i > ND - 1; --i) d[i] = d[i - NQ];
            for (int64_t j = 0; j < NQ; ++j) d[NQ + j] = c0 * d[j] + r[j];
            err = 0.0;
            for (int64_t i = 0; i < N; ++i) {
                y[i] += d[i];
                double e = wt[i] * fabs(d[i]) / (1.0 + fabs(y[i]));
                if (e > err || e != e) err = e;
            }
            stats[0] += 1;
            if (err != err) break;
            if (stop(err, errp, it, tol)) {
                ok = 1;
                break;
            }
            errp = err;
        }
        if (!ok) {
            for (int64_t i = 0; i < ND; ++i) yp[i] = c0 * y[i] + base[i];
            newton(y, yp, g, par, c0, r, A, d);
            newton_status(info, finfo, err == err ? STATUS_NEWTON_FAILED : STATUS_NONFINITE, n, worst(r, N), norm2(r, N));
            finfo[1] = err;
            goto done;
        }
        int64_t c = adm(y, g, par, vbuf);
        if (c >= 0) {
            condition_status(info, n, c);
            goto done;
        }
        for (int64_t j = nh - 1; j > 0; --j)
            for (int64_t i = 0; i < N; ++i) H[j * N + i] = H[(j - 1) * N + i];
        for (int64_t i = 0; i < N; ++i) {
            H[i] = y[i];
            Y[n * N + i] = y[i];
        }
    }
done:
    free(mem);
    return 0;
}

/* 3-stage Radau IIA, Y_i' = (1/h) sum_j W_ij (Y_j - y_n) with W = A^-1;
 * stiffly accurate, y_{n+1} = Y_3.  gam row 3n + s is stage s of step n. */
int64_t radau_run(resjac_t resjac, pointwise_t adm, const double *HPOW, int64_t ND, int64_t NCOND, double h,
                  const double *y0, int64_t N, double *gam, int64_t gs, double *par, const double *W,
                  const double *cc, double tol, int64_t maxit, double *Y, int64_t nsteps,
                  int64_t *info, double *finfo, int64_t *stats) {
    const int64_t S = 3;
    int64_t M = S * N;
    double *mem = work(2 * N + S * N + S * ND + N + M + N * N + N * ND + M * M + M + NCOND + N);
    if (!mem) return -1;
    double *yn = mem, *yo = yn + N, *Ys = yo + N, *yp = Ys + S * N, *r = yp + S * ND, *R = r + N;
    double *Jy = R + M, *Jyp = Jy + N * N, *A = Jyp + N * ND, *d = A + M * M, *vbuf = d + M, *wt = vbuf + NCOND;
    memcpy(yn, y0, sizeof(double) * (size_t)N);
    memcpy(yo, y0, sizeof(double) * (size_t)N);
    int have_prev = 0;
    for (int64_t i = 0; i < N; ++i) wt[i] = pow(h, HPOW[i]);
    for (int64_t n = 0; n < nsteps; ++n) {
        for (int64_t s = 0; s < S; ++s)
            for (int64_t i = 0; i < N; ++i) Ys[s * N + i] = have_prev ? yn[i] + cc[s] * (yn[i] - yo[i]) : yn[i];
        int ok = 0;
        double err = 0.0, errp = 1e300;
        for (int64_t it = 0; it < maxit; ++it) {
            for (int64_t s = 0; s < S; ++s)
                for (int64_t i = 0; i < ND; ++i) {
                    double acc = 0.0;
                    for (int64_t j = 0; j < S; ++j) acc += W[s * S + j] * (Ys[j * N + i] - yn[i]);
                    yp[s * ND + i] = acc / h;
                }
            for (int64_t s = 0; s < S; ++s) {
                resjac(Ys + s * N, yp + s * ND, gam + (S * n + s) * gs, par, r, Jy, Jyp);
                stats[1] += 1;
                for (int64_t i = 0; i < N; ++i) {
                    R[s * N + i] = r[i];
                    for (int64_t j = 0; j < S; ++j) {
                        for (int64_t jj = 0; jj < N; ++jj) A[(s * N + i) * M + j * N + jj] = j == s ? Jy[i * N + jj] : 0.0;
                        double w = W[s * S + j] / h;
                        for (int64_t jj = 0; jj < ND; ++jj) A[(s * N + i) * M + j * N + jj] += w * Jyp[i * ND + jj];
                    }
                }
            }
            for (int64_t i = 0; i < M; ++i) d[i] = -R[i];
            stats[2] += 1;
            if (!solve_dense(A, M, d, M)) {
                newton_status(info, finfo, STATUS_SINGULAR, n, worst(R, M) % N, norm2(R, M));
                goto done;
            }
            err = 0.0;
            for (int64_t s = 0; s < S; ++s)
                for (int64_t i = 0; i < N; ++i) {
                    Ys[s * N + i] += d[s * N + i];
                    double e = wt[i] * fabs(d[s * N + i]) / (1.0 + fabs(Ys[s * N + i]));
                    if (e > err || e != e) err = e;
                }
            stats[0] += 1;
            if (err != err) break;
            if (stop(err, errp, it, tol)) {
                ok = 1;
                break;
            }
            errp = err;
        }
        if (!ok) {
            newton_status(info, finfo, err == err ? STATUS_NEWTON_FAILED : STATUS_NONFINITE, n, worst(R, M) % N, norm2(R, M));
            finfo[1] = err;
            goto done;
        }
        int64_t c = adm(Ys + (S - 1) * N, gam + (S * n + S - 1) * gs, par, vbuf);
        if (c >= 0) {
            condition_status(info, n, c);
            goto done;
        }
        for (int64_t i = 0; i < N; ++i) {
            yo[i] = yn[i];
            yn[i] = Ys[(S - 1) * N + i];
            Y[n * N + i] = yn[i];
        }
        have_prev = 1;
    }
done:
    free(mem);
    return 0;
}

/* kernel(Y[n], gam[n], par, O[n]) at every point: the derived outputs
 * (multipliers, load coordinates, ...) or the admissibility values. */
int64_t pointwise_run(pointwise_t kernel, double *Y, int64_t ys, int64_t npts, double *gam, int64_t gs,
                      double *par, double *O, int64_t os) {
    for (int64_t n = 0; n < npts; ++n) kernel(Y + n * ys, gam + n * gs, par, O + n * os);
    return 0;
}

/* Pointwise solution of a purely algebraic, block lower-triangular system
 * (the flat form (13)): Newton's method on the nonlinear blocks, one exact
 * step on the linear ones; continued from the previous point with a linear
 * extrapolation in time (so Newton stays on the branch).  BLK_ROWS,
 * BLK_COLS are NBLK x BLK_SIZE, -1 padded. */
int64_t block_run(block_t blk, pointwise_t adm, int64_t NCOND, int64_t NBLK, int64_t BLK_SIZE,
                  const int64_t *BLK_ROWS, const int64_t *BLK_COLS, const uint8_t *BLK_LINEAR,
                  const double *ts, double *gam, int64_t gs, double *par, const double *y0, int64_t N,
                  double tol, int64_t maxit, double *Y, int64_t npts, int64_t *info, double *finfo, int64_t *stats) {
    int64_t B = BLK_SIZE;
    double *mem = work(3 * N + B + 2 * B * B + B + NCOND);
    if (!mem) return -1;
    double *y = mem, *yo = y + N, *yoo = yo + N, *r = yoo + N, *J = r + B, *A = J + B * B, *d = A + B * B, *vbuf = d + B;
    memcpy(y, y0, sizeof(double) * (size_t)N);
    memcpy(yo, y0, sizeof(double) * (size_t)N);
    memcpy(yoo, y0, sizeof(double) * (size_t)N);
    for (int64_t n = 0; n < npts; ++n) {
        double *g = gam + n * gs;
        if (n >= 2 && ts[n - 1] > ts[n - 2]) {
            double w = (ts[n] - ts[n - 1]) / (ts[n - 1] - ts[n - 2]);
            if (w > 2.0) w = 0.0;
            for (int64_t i = 0; i < N; ++i) y[i] = yo[i] + w * (yo[i] - yoo[i]);
        }
        for (int64_t k = 0; k < NBLK; ++k) {
            const int64_t *rows = BLK_ROWS + k * B, *cols = BLK_COLS + k * B;
            int64_t m = 0;
            while (m < B && rows[m] >= 0) ++m;
            int ok = 0;
            double err = 0.0, errp = 1e300;
            int64_t its = BLK_LINEAR[k] ? 1 : maxit;
            for (int64_t it = 0; it < its; ++it) {
                for (int64_t i = 0; i < m; ++i)
                    for (int64_t j = 0; j < m; ++j) J[i * B + j] = 0.0;
                blk(k, y, g, par, r, J);
                stats[1] += 1;
                for (int64_t i = 0; i < m; ++i) {
                    for (int64_t j = 0; j < m; ++j) A[i * B + j] = J[i * B + j];
                    d[i] = -r[i];
                }
                stats[2] += 1;
                if (!solve_dense(A, B, d, m)) {
                    newton_status(info, finfo, STATUS_SINGULAR, n, rows[worst(r, m)], norm2(r, m));
                    goto done;
                }
                err = 0.0;
                for (int64_t j = 0; j < m; ++j) {
                    int64_t c = cols[j];
                    y[c] += d[j];
                    double e = fabs(d[j]) / (1.0 + fabs(y[c]));
                    if (e > err || e != e) err = e;
                }
                stats[0] += 1;
                if (err != err) break;
                if (BLK_LINEAR[k] || stop(err, errp, it, tol)) {
                    ok = 1;
                    break;
                }
                errp = err;
            }
            if (!ok) {
                blk(k, y, g, par, r, J);
                newton_status(info, finfo, err == err ? STATUS_NEWTON_FAILED : STATUS_NONFINITE, n, rows[worst(r, m)], norm2(r, m));
                finfo[1] = err;
                goto done;
            }
        }
        int64_t c = adm(y, g, par, vbuf);
        if (c >= 0) {
            condition_status(info, n, c);
            goto done;
        }
        for (int64_t i = 0; i < N; ++i) {
            yoo[i] = yo[i];
            yo[i] = y[i];
            Y[n * N + i] = y[i];
        }
    }
done:
    free(mem);
    return 0;
}

/* trajectories/polynomial.py _pp_jets_serial_py: the jets of a piecewise
 * polynomial at times t (inside [breaks[0], breaks[nb - 1]]) by Horner, all
 * derivatives at once; packed is (nb - 1) x (deg + 1) x width, out has rows
 * of os entries, zero on entry. */
int64_t pp_jets(const double *breaks, int64_t nb, const double *packed, int64_t deg, int64_t width,
                const double *t, int64_t nt, int64_t order, int64_t dim, double *out, int64_t os) {
    int64_t last = nb - 2;
    for (int64_t n = 0; n < nt; ++n) {
        double tn = t[n];
        /* numpy.searchsorted(breaks, tn, side="right") - 1 */
        int64_t lo = 0, hi = nb;
        while (lo < hi) {
            int64_t mid = lo + (hi - lo) / 2;
            if (breaks[mid] <= tn) lo = mid + 1;
            else hi = mid;
        }
        int64_t k = lo - 1;
        if (k < 0) k = 0;
        if (k > last) k = last;
        double x = tn - breaks[k];
        double *row = out + n * os;
        for (int64_t p = deg; p >= 0; --p) {
            const double *coef = packed + (k * (deg + 1) + p) * width;
            int64_t top = (order < deg - p ? order : deg - p) + 1;
            for (int64_t m = 0; m < top * dim; ++m) row[m] = row[m] * x + coef[m];
        }
    }
    return 0;
}
