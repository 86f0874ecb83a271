"""Template of the compiled time loops.

This file is not imported as it stands: its source is appended to each
model's generated kernel module (see ``_codegen``), where the globals
``_resjac``, ``_adm``, ``_outputs``, ``_blk`` and the constants ``N``,
``ND``, ``NCOND``, ``HPOW``, ``NBLK``, ``BLK_SIZE``, ``BLK_ROWS``,
``BLK_COLS``, ``BLK_LINEAR`` are defined.  Each model
thus gets its own loops, compiled by Numba with the kernels inlined and
cached on disk next to the generated file (``cache=True``): no Python runs
per step and no recompilation happens in a second process.

Status codes written to ``info[0]`` are the members of
:class:`servodae.errors.Status` (0 success, 1 Newton failed, 2 an
admissibility condition failed after the step, 3 singular Newton matrix, 4
non-finite values); ``info[1]`` the step, ``info[2]`` the equation with the
largest residual, ``info[3]`` the condition index; ``finfo[0]`` the residual
norm, ``finfo[1]`` the last scaled increment.  They are decoded in one place,
:func:`servodae.integrators.base.check_status`.
"""

# ruff: noqa: F821  (globals are provided by the generated module)
import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def _solve(A, b, n):
    """Gaussian elimination with row equilibration and partial pivoting.

    Small dense systems (n <= ~60): cheaper in-line than a LAPACK call.
    Returns False for a (numerically) singular matrix.
    """
    for i in range(n):
        s = 0.0
        for j in range(n):
            v = abs(A[i, j])
            if v > s:
                s = v
        if s == 0.0:
            return False
        inv = 1.0 / s
        for j in range(n):
            A[i, j] *= inv
        b[i] *= inv
    for k in range(n):
        p = k
        amax = abs(A[k, k])
        for i in range(k + 1, n):
            v = abs(A[i, k])
            if v > amax:
                amax = v
                p = i
        if amax < 1e-300:
            return False
        if p != k:
            for j in range(n):
                t = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = t
            t = b[k]
            b[k] = b[p]
            b[p] = t
        piv = A[k, k]
        for i in range(k + 1, n):
            f = A[i, k] / piv
            if f != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
                b[i] -= f * b[k]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= A[i, j] * b[j]
        b[i] = s / A[i, i]
    return True


@njit(cache=True, error_model="numpy")
def _stop(err, errp, it, tol):
    """Newton has converged (scaled increment below ``tol``), or stalled at
    the round-off floor of an ill-conditioned (index 3/5, small h) matrix."""
    return err < tol or (it >= 2 and err < 1e-5 and err > 0.25 * errp)


@njit(cache=True, error_model="numpy")
def _worst(r):
    k = 0
    v = 0.0
    for i in range(r.size):
        if abs(r[i]) > v or r[i] != r[i]:
            v = abs(r[i])
            k = i
    return k


@njit(cache=True, error_model="numpy")
def bdf_run(alpha, h, hist, gam, par, tol, maxit, Y, info, finfo, stats):
    """Fixed-step BDF (backward Euler for ``len(alpha) == 2``).

    ``y'_{n+1} ~ (alpha[0] y_{n+1} + sum_j alpha[j] y_{n+1-j}) / h`` for the
    differential components ``y[:ND]``; ``hist[j]`` is ``y_{n-j}``.
    """
    k = alpha.size - 1
    nsteps = Y.shape[0]
    H = hist.copy()
    y = np.empty(N)
    yp = np.zeros(ND)
    base = np.zeros(ND)
    r = np.empty(N)
    Jy = np.zeros((N, N))
    Jyp = np.zeros((N, ND))
    A = np.empty((N, N))
    d = np.empty(N)
    c0 = alpha[0] / h
    nh = H.shape[0]
    vbuf = np.empty(NCOND)
    NQ = ND // 2
    wt = np.empty(N)
    for i in range(N):
        wt[i] = h ** HPOW[i]
    for n in range(nsteps):
        if nh >= 2 and (n > 0 or k > 1):
            for i in range(N):
                y[i] = 2.0 * H[0, i] - H[1, i]
        else:
            for i in range(N):
                y[i] = H[0, i]
        for i in range(ND):
            s = 0.0
            for j in range(1, k + 1):
                s += alpha[j] * H[j - 1, i]
            base[i] = s / h
        ok = False
        err = 0.0
        errp = 1e300
        for it in range(maxit):
            for i in range(ND):
                yp[i] = c0 * y[i] + base[i]
            _resjac(y, yp, gam[n], par, r, Jy, Jyp)
            stats[1] += 1
            # The first NQ rows are q' - v = 0, i.e. c0 dq - dv = -r: put
            # dv = c0 dq + r into the other rows and factor the reduced
            # (N - NQ) x (N - NQ) matrix only (7 x 7 instead of 10 x 10
            # for the rotary crane).
            for i in range(NQ, N):
                ii = i - NQ
                s = -r[i]
                for j in range(NQ):
                    av = Jy[i, NQ + j] + c0 * Jyp[i, NQ + j]
                    A[ii, j] = Jy[i, j] + c0 * Jyp[i, j] + c0 * av
                    s -= av * r[j]
                for j in range(ND, N):
                    A[ii, j - NQ] = Jy[i, j]
                d[ii] = s
            stats[2] += 1
            if not _solve(A, d, N - NQ):
                info[0] = 3
                info[1] = n
                info[2] = _worst(r)
                finfo[0] = np.sqrt(np.sum(r * r))
                return
            for i in range(N - 1, ND - 1, -1):  # (dq, dz) -> (dq, dv, dz)
                d[i] = d[i - NQ]
            for j in range(NQ):
                d[NQ + j] = c0 * d[j] + r[j]
            err = 0.0
            for i in range(N):
                y[i] += d[i]
                e = wt[i] * abs(d[i]) / (1.0 + abs(y[i]))
                if e > err or e != e:
                    err = e
            stats[0] += 1
            if err != err:
                break
            if _stop(err, errp, it, tol):
                ok = True
                break
            errp = err
        if not ok:
            for i in range(ND):
                yp[i] = c0 * y[i] + base[i]
            _resjac(y, yp, gam[n], par, r, Jy, Jyp)
            info[0] = 1 if err == err else 4
            info[1] = n
            info[2] = _worst(r)
            finfo[0] = np.sqrt(np.sum(r * r))
            finfo[1] = err
            return
        c = _adm(y, gam[n], par, vbuf)
        if c >= 0:
            info[0] = 2
            info[1] = n
            info[3] = c
            return
        for j in range(nh - 1, 0, -1):
            for i in range(N):
                H[j, i] = H[j - 1, i]
        for i in range(N):
            H[0, i] = y[i]
            Y[n, i] = y[i]


@njit(cache=True, error_model="numpy")
def radau_run(h, y0, gam, par, W, cc, tol, maxit, Y, info, finfo, stats):
    """3-stage Radau IIA, ``Y_i' = (1/h) sum_j W_ij (Y_j - y_n)`` with
    ``W = A^-1``; stiffly accurate, ``y_{n+1} = Y_3``.  ``gam[3n + i]`` holds
    the reference at stage ``i`` of step ``n``."""
    S = 3
    nsteps = Y.shape[0]
    M = S * N
    yn = y0.copy()
    yo = y0.copy()
    have_prev = False  # no previous step to extrapolate the stages from
    Ys = np.empty((S, N))
    yp = np.zeros((S, ND))
    r = np.empty(N)
    R = np.empty(M)
    Jy = np.zeros((N, N))
    Jyp = np.zeros((N, ND))
    A = np.zeros((M, M))
    d = np.empty(M)
    vbuf = np.empty(NCOND)
    wt = np.empty(N)
    for i in range(N):
        wt[i] = h ** HPOW[i]
    for n in range(nsteps):
        for s in range(S):
            for i in range(N):
                Ys[s, i] = yn[i] + cc[s] * (yn[i] - yo[i]) if have_prev else yn[i]
        ok = False
        err = 0.0
        errp = 1e300
        for it in range(maxit):
            for s in range(S):
                for i in range(ND):
                    acc = 0.0
                    for j in range(S):
                        acc += W[s, j] * (Ys[j, i] - yn[i])
                    yp[s, i] = acc / h
            for s in range(S):
                _resjac(Ys[s], yp[s], gam[S * n + s], par, r, Jy, Jyp)
                stats[1] += 1
                for i in range(N):
                    R[s * N + i] = r[i]
                    for j in range(S):
                        for jj in range(N):
                            A[s * N + i, j * N + jj] = Jy[i, jj] if j == s else 0.0
                        w = W[s, j] / h
                        for jj in range(ND):
                            A[s * N + i, j * N + jj] += w * Jyp[i, jj]
            for i in range(M):
                d[i] = -R[i]
            stats[2] += 1
            if not _solve(A, d, M):
                info[0] = 3
                info[1] = n
                info[2] = _worst(R) % N
                finfo[0] = np.sqrt(np.sum(R * R))
                return
            err = 0.0
            for s in range(S):
                for i in range(N):
                    Ys[s, i] += d[s * N + i]
                    e = wt[i] * abs(d[s * N + i]) / (1.0 + abs(Ys[s, i]))
                    if e > err or e != e:
                        err = e
            stats[0] += 1
            if err != err:
                break
            if _stop(err, errp, it, tol):
                ok = True
                break
            errp = err
        if not ok:
            info[0] = 1 if err == err else 4
            info[1] = n
            info[2] = _worst(R) % N
            finfo[0] = np.sqrt(np.sum(R * R))
            finfo[1] = err
            return
        c = _adm(Ys[S - 1], gam[S * n + S - 1], par, vbuf)
        if c >= 0:
            info[0] = 2
            info[1] = n
            info[3] = c
            return
        for i in range(N):
            yo[i] = yn[i]
            yn[i] = Ys[S - 1, i]
            Y[n, i] = yn[i]
        have_prev = True


@njit(cache=True, error_model="numpy")
def outputs_run(Y, gam, par, O):
    """Derived outputs (multipliers, load coordinates, ...) at every point."""
    for n in range(Y.shape[0]):
        _outputs(Y[n], gam[n], par, O[n])


@njit(cache=True, error_model="numpy", nogil=True)
def block_run(ts, gam, par, y0, tol, maxit, Y, info, finfo, stats):
    """Pointwise solution of a purely algebraic, block lower-triangular
    system (the flat form (13)): Newton's method on the nonlinear blocks,
    one exact step on the linear ones; continued from the previous point
    with a linear extrapolation in time (so Newton stays on the branch)."""
    npts = Y.shape[0]
    y = y0.copy()
    yo = y0.copy()
    yoo = y0.copy()
    r = np.empty(BLK_SIZE)
    J = np.zeros((BLK_SIZE, BLK_SIZE))
    A = np.empty((BLK_SIZE, BLK_SIZE))
    d = np.empty(BLK_SIZE)
    vbuf = np.empty(NCOND)
    for n in range(npts):
        if n >= 2 and ts[n - 1] > ts[n - 2]:
            w = (ts[n] - ts[n - 1]) / (ts[n - 1] - ts[n - 2])
            if w > 2.0:  # after a tiny gap (merged grids) extrapolation is noise
                w = 0.0
            for i in range(N):
                y[i] = yo[i] + w * (yo[i] - yoo[i])
        for k in range(NBLK):
            m = 0
            while m < BLK_SIZE and BLK_ROWS[k, m] >= 0:
                m += 1
            ok = False
            err = 0.0
            errp = 1e300
            its = 1 if BLK_LINEAR[k] else maxit
            for it in range(its):
                for i in range(m):
                    for j in range(m):
                        J[i, j] = 0.0  # blocks share J: clear the last one's entries
                _blk(k, y, gam[n], par, r, J)
                stats[1] += 1
                for i in range(m):
                    for j in range(m):
                        A[i, j] = J[i, j]
                    d[i] = -r[i]
                stats[2] += 1
                if not _solve(A, d, m):
                    info[0] = 3
                    info[1] = n
                    info[2] = BLK_ROWS[k, _worst(r[:m])]
                    finfo[0] = np.sqrt(np.sum(r[:m] * r[:m]))
                    return
                err = 0.0
                for j in range(m):
                    c = BLK_COLS[k, j]
                    y[c] += d[j]
                    e = abs(d[j]) / (1.0 + abs(y[c]))
                    if e > err or e != e:
                        err = e
                stats[0] += 1
                if err != err:
                    break
                if BLK_LINEAR[k] or _stop(err, errp, it, tol):
                    ok = True
                    break
                errp = err
            if not ok:
                _blk(k, y, gam[n], par, r, J)
                info[0] = 1 if err == err else 4
                info[1] = n
                info[2] = BLK_ROWS[k, _worst(r[:m])]
                finfo[0] = np.sqrt(np.sum(r[:m] * r[:m]))
                finfo[1] = err
                return
        c = _adm(y, gam[n], par, vbuf)
        if c >= 0:
            info[0] = 2
            info[1] = n
            info[3] = c
            return
        for i in range(N):
            yoo[i] = yo[i]
            yo[i] = y[i]
            Y[n, i] = y[i]
