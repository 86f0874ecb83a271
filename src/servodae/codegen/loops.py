"""The compiled time loops, shared by every model (Numba).

These run the Numba kernels; with the kernels in C the C twin of this file,
``runtime.c`` (:mod:`.runtime`), runs them instead, statement for statement
the same (the same numbers bit for bit, ``tests/test_runtime.py``): a change
here is a change there.

The loops take the generated kernels of a model (:mod:`.kernels`) as
Numba first-class functions (``types.FunctionType``) and the model's sizes
and tables as arguments, and each is compiled once, for the one signature
in :data:`SIGNATURES`, and cached on disk (``cache=True``): a new model or
form costs the compilation of its own kernels only.  This file is copied,
sealed like a kernel module, into the machine's loop cache
(:func:`servodae.cachedir.loops_dir`, ``~/.cache/servodae/loops`` or
``$SERVODAE_LOOPS_CACHE``; :func:`servodae.codegen.loader.generic_loops`),
so its Numba files are checked and healed like a kernel's, and a new kernel
cache (``SERVODAE_CACHE``) finds the loops compiled.

Why first-class functions (measured, ``bench/README.md``): before, the
loops' source was appended to every generated module so that Numba inlined
the kernels into them; Numba then compiled the loops again for every model
and form, about 1.3 s each (two modules for a ``be-redundant`` solve, a
dozen for ``servodae reproduce``).  A call through the function pointer
costs a few nanoseconds more than an inlined one, a few per cent of a
Newton iteration; the step cost measured by ``bench/run.py`` stays within
that (figures in ``bench/README.md``).

Kernel arguments: ``_resjac(y, yp, gam, par, r, Jy, Jyp)`` (residual and
Jacobians), ``_adm(y, gam, par, v)`` (first violated admissibility
condition or -1, ``v`` a work array of length ``NCOND``), ``_blk(k, y, gam,
par, r, J)`` (block ``k`` of a block lower-triangular algebraic system),
each given the data pointers of its arrays (:func:`_ptr`; matrices
row-major).  Through a first-class function an array costs a reference
count and a struct of seven words: with seven arrays a call took 23 ns,
with pointers 2.6 ns (``bench/first_class.py``).  ``ND`` is the number
of differential components, ``HPOW`` the powers of ``h`` that scale the
Newton increments (:func:`.kernels.newton_powers`).

Status codes written to ``info[0]`` are the members of
:class:`servodae.errors.Status`, read from it into the module constants
below (Numba compiles them in as constants; the sealed copy's name carries
their values, :func:`servodae.codegen.runtime.loops_source`); ``info[1]``
the step, ``info[2]`` the equation with the largest residual, ``info[3]``
the condition index; ``finfo[0]`` the residual norm, ``finfo[1]`` the last
scaled increment.  They are decoded in one place,
:func:`servodae.integrators.base.check_status`.
"""

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

from servodae.errors import Status

#: The codes a loop writes to ``info[0]`` (success is the caller's zero).
NEWTON_FAILED = int(Status.NEWTON_FAILED)
CONDITION_FAILED = int(Status.CONDITION_FAILED)
SINGULAR = int(Status.SINGULAR)
NONFINITE = int(Status.NONFINITE)

_A1 = types.float64[::1]
_A2 = types.float64[:, ::1]
_I1 = types.int64[::1]
_I2 = types.int64[:, ::1]
_F, _I = types.float64, types.int64
_P = types.CPointer(types.float64)

#: The kernels' types: they take the data pointers of C-contiguous float64
#: arrays (matrices row-major), every generated kernel one of these.
RESJAC = types.int64(_P, _P, _P, _P, _P, _P, _P)  # (y, yp, gam, par, r, Jy, Jyp)
POINTWISE = types.int64(_P, _P, _P, _P)  # (y, gam, par, out): _adm, _adm_values, _outputs
NEWTON = types.int64(_P, _P, _P, _P, _F, _P, _P, _P)  # (y, yp, gam, par, c0, r, A, d)
BLOCK = types.int64(_I, _P, _P, _P, _P, _P)  # (k, y, gam, par, r, J)
_RJ, _NW, _PW, _BK = (types.FunctionType(s) for s in (RESJAC, NEWTON, POINTWISE, BLOCK))

#: Loop name -> its one signature: the kernels enter as first-class
#: functions, so one compiled specialisation serves every model.
SIGNATURES = {
    "bdf_run": types.void(_NW, _PW, _A1, _I, _I, _A1, _F, _A2, _A2, _A1, _F, _I, _A2, _I1, _A1, _I1),
    "radau_run": types.void(_RJ, _PW, _A1, _I, _I, _F, _A1, _A2, _A1, _A2, _A1, _F, _I, _A2, _I1, _A1, _I1),
    "pointwise_run": types.void(_PW, _A2, _A2, _A1, _A2),
    "block_run": types.void(_BK, _PW, _I, _I, _I, _I2, _I2, types.boolean[::1], _A1, _A2, _A1, _A1, _F, _I, _A2, _I1, _A1, _I1),
    "call_resjac": types.int64(_RJ, _A1, _A1, _A1, _A1, _A1, _A2, _A2),
    "call_pointwise": types.int64(_PW, _A1, _A1, _A1, _A1),
}


@intrinsic
def _ptr(typingctx, arr):
    """The data pointer of an array (no reference counting, no copy)."""
    sig = types.CPointer(arr.dtype)(arr)

    def codegen(context, builder, sig, args):
        return context.make_array(sig.args[0])(context, builder, args[0]).data

    return sig, codegen


@njit(cache=True, error_model="numpy")
def call_resjac(_resjac, y, yp, gam, par, r, Jy, Jyp):
    """One call of a residual kernel on arrays (for Python callers)."""
    return _resjac(_ptr(y), _ptr(yp), _ptr(gam), _ptr(par), _ptr(r), _ptr(Jy), _ptr(Jyp))


@njit(cache=True, error_model="numpy")
def call_pointwise(kernel, y, gam, par, out):
    """One call of a pointwise kernel on arrays (for Python callers)."""
    return kernel(_ptr(y), _ptr(gam), _ptr(par), _ptr(out))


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


@njit(cache=True, error_model="numpy", nogil=True)
def bdf_run(_newton, _adm, HPOW, ND, NCOND, alpha, h, hist, gam, par, tol, maxit, Y, info, finfo, stats):
    """Fixed-step BDF (backward Euler for ``len(alpha) == 2``).

    ``y'_{n+1} ~ (alpha[0] y_{n+1} + sum_j alpha[j] y_{n+1-j}) / h`` for the
    differential components ``y[:ND]``; ``hist[j]`` is ``y_{n-j}``.
    """
    k = alpha.size - 1
    nsteps = Y.shape[0]
    N = hist.shape[1]
    H = hist.copy()
    y = np.empty(N)
    yp = np.zeros(ND)
    base = np.zeros(ND)
    r = np.empty(N)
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
            # the residual and the Newton matrix with the velocities
            # eliminated, (N - NQ) x (N - NQ) (kernels.py: _newton_targets)
            _newton(_ptr(y), _ptr(yp), _ptr(gam[n]), _ptr(par), c0, _ptr(r), _ptr(A), _ptr(d))
            stats[1] += 1
            stats[2] += 1
            if not _solve(A, d, N - NQ):
                info[0] = SINGULAR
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
            _newton(_ptr(y), _ptr(yp), _ptr(gam[n]), _ptr(par), c0, _ptr(r), _ptr(A), _ptr(d))
            info[0] = NEWTON_FAILED if err == err else NONFINITE
            info[1] = n
            info[2] = _worst(r)
            finfo[0] = np.sqrt(np.sum(r * r))
            finfo[1] = err
            return
        c = _adm(_ptr(y), _ptr(gam[n]), _ptr(par), _ptr(vbuf))
        if c >= 0:
            info[0] = CONDITION_FAILED
            info[1] = n
            info[3] = c
            return
        for j in range(nh - 1, 0, -1):
            for i in range(N):
                H[j, i] = H[j - 1, i]
        for i in range(N):
            H[0, i] = y[i]
            Y[n, i] = y[i]


@njit(cache=True, error_model="numpy", nogil=True)
def radau_run(_resjac, _adm, HPOW, ND, NCOND, h, y0, gam, par, W, cc, tol, maxit, Y, info, finfo, stats):
    """3-stage Radau IIA, ``Y_i' = (1/h) sum_j W_ij (Y_j - y_n)`` with
    ``W = A^-1``; stiffly accurate, ``y_{n+1} = Y_3``.  ``gam[3n + i]`` holds
    the reference at stage ``i`` of step ``n``."""
    S = 3
    nsteps = Y.shape[0]
    N = y0.size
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
                _resjac(_ptr(Ys[s]), _ptr(yp[s]), _ptr(gam[S * n + s]), _ptr(par), _ptr(r), _ptr(Jy), _ptr(Jyp))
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
                info[0] = SINGULAR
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
            info[0] = NEWTON_FAILED if err == err else NONFINITE
            info[1] = n
            info[2] = _worst(R) % N
            finfo[0] = np.sqrt(np.sum(R * R))
            finfo[1] = err
            return
        c = _adm(_ptr(Ys[S - 1]), _ptr(gam[S * n + S - 1]), _ptr(par), _ptr(vbuf))
        if c >= 0:
            info[0] = CONDITION_FAILED
            info[1] = n
            info[3] = c
            return
        for i in range(N):
            yo[i] = yn[i]
            yn[i] = Ys[S - 1, i]
            Y[n, i] = yn[i]
        have_prev = True


@njit(cache=True, error_model="numpy", nogil=True)
def pointwise_run(kernel, Y, gam, par, O):
    """``kernel(Y[n], gam[n], par, O[n])`` at every point: the derived
    outputs (multipliers, load coordinates, ...) or the values of the
    admissibility conditions."""
    for n in range(Y.shape[0]):
        kernel(_ptr(Y[n]), _ptr(gam[n]), _ptr(par), _ptr(O[n]))


@njit(cache=True, error_model="numpy", nogil=True)
def block_run(_blk, _adm, NCOND, NBLK, BLK_SIZE, BLK_ROWS, BLK_COLS, BLK_LINEAR, ts, gam, par, y0, tol, maxit, Y, info, finfo, stats):
    """Pointwise solution of a purely algebraic, block lower-triangular
    system (the flat form (13)): Newton's method on the nonlinear blocks,
    one exact step on the linear ones; continued from the previous point
    with a linear extrapolation in time (so Newton stays on the branch)."""
    npts = Y.shape[0]
    N = y0.size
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
                _blk(k, _ptr(y), _ptr(gam[n]), _ptr(par), _ptr(r), _ptr(J))
                stats[1] += 1
                for i in range(m):
                    for j in range(m):
                        A[i, j] = J[i, j]
                    d[i] = -r[i]
                stats[2] += 1
                if not _solve(A, d, m):
                    info[0] = SINGULAR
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
                _blk(k, _ptr(y), _ptr(gam[n]), _ptr(par), _ptr(r), _ptr(J))
                info[0] = NEWTON_FAILED if err == err else NONFINITE
                info[1] = n
                info[2] = BLK_ROWS[k, _worst(r[:m])]
                finfo[0] = np.sqrt(np.sum(r[:m] * r[:m]))
                finfo[1] = err
                return
        c = _adm(_ptr(y), _ptr(gam[n]), _ptr(par), _ptr(vbuf))
        if c >= 0:
            info[0] = CONDITION_FAILED
            info[1] = n
            info[3] = c
            return
        for i in range(N):
            yoo[i] = yo[i]
            yo[i] = y[i]
            Y[n, i] = y[i]
