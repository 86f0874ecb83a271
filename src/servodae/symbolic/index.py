"""The differentiation index of a servodae DAE, computed from its derivative
array (Brenan, Campbell, Petzold [11], Sect. 2.2), not looked up.

:func:`dae_index` writes the DAE in first order and finds the
smallest ``nu`` for which the derivative array determines ``y'``; the total
time derivatives it needs come from truncated Taylor arithmetic on a random
polynomial path (the ``_ts_*`` functions below).

References
----------
Seed paper, Remark 2 (index 5 of (2a)-(2c)), Proposition 1 (index 3 of the
minimally extended forms), Sect. 3.3 (index 1 of (13a)-(13d)).
K. E. Brenan, S. L. Campbell, L. R. Petzold, *Numerical Solution of
Initial-Value Problems in Differential-Algebraic Equations*, SIAM 1996,
Sect. 2.2 (derivative array, 1-fullness).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..errors import ModelError
from .dae import DAE
from .jets import base_of, derivative, jacobian, order_of

__all__ = ["dae_index"]


# --- truncated Taylor series --------------------------------------------------
#
# The derivative array needs total time derivatives of the Jacobians F_y and
# F_y' up to order nu.  Differentiating symbolically blows up (six derivatives
# of trigonometric products); instead the Jacobians are evaluated on a random
# polynomial path with truncated Taylor arithmetic, which gives all the
# derivatives at t = 0 exactly up to round-off.


def _ts_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.convolve(a, b)[: a.size]


def _ts_pow(a: np.ndarray, r) -> np.ndarray:
    K = a.size
    if float(r).is_integer() and abs(r) <= 8:
        n = int(r)
        out = np.zeros(K)
        out[0] = 1.0
        for _ in range(abs(n)):
            out = _ts_mul(out, a)
        return _ts_recip(out) if n < 0 else out
    r = float(r)
    if a[0] == 0.0:
        raise ZeroDivisionError("non-integer power of a series with zero value")
    # u v' = r u' v for v = u^r
    v = np.zeros(K)
    v[0] = a[0] ** r
    for k in range(1, K):
        j = np.arange(1, k + 1)
        v[k] = np.sum((r * j - (k - j)) * a[j] * v[k - j]) / (k * a[0])
    return v


def _ts_recip(a: np.ndarray) -> np.ndarray:
    K = a.size
    if a[0] == 0.0:
        raise ZeroDivisionError("reciprocal of a series with zero value")
    b = np.zeros(K)
    b[0] = 1.0 / a[0]
    for k in range(1, K):
        b[k] = -np.dot(a[1 : k + 1], b[k - 1 :: -1][:k]) / a[0]
    return b


def _ts_sincos(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    K = a.size
    s, c = np.zeros(K), np.zeros(K)
    s[0], c[0] = math.sin(a[0]), math.cos(a[0])
    for k in range(1, K):
        j = np.arange(1, k + 1)
        s[k] = np.sum(j * a[j] * c[k - j]) / k
        c[k] = -np.sum(j * a[j] * s[k - j]) / k
    return s, c


def _ts_exp(a: np.ndarray) -> np.ndarray:
    K = a.size
    e = np.zeros(K)
    e[0] = math.exp(a[0])
    for k in range(1, K):
        j = np.arange(1, k + 1)
        e[k] = np.sum(j * a[j] * e[k - j]) / k
    return e


def _ts_log(a: np.ndarray) -> np.ndarray:
    K = a.size
    out = np.zeros(K)
    out[0] = math.log(a[0])
    for k in range(1, K):
        j = np.arange(1, k)
        out[k] = (k * a[k] - np.sum(a[j] * (k - j) * out[k - j])) / (k * a[0])
    return out


def _ts_eval(expr: sp.Expr, env: dict, K: int, cache: dict) -> np.ndarray:
    """Taylor coefficients (length ``K``) of ``expr`` on the path ``env``."""
    hit = cache.get(expr)
    if hit is not None:
        return hit
    if expr.is_Symbol:
        if expr not in env:
            raise ModelError(f"symbol {expr} is neither a variable, a reference derivative nor a parameter")
        out = env[expr]
    elif expr.is_number:
        out = np.zeros(K)
        out[0] = float(expr)
    elif expr.is_Add:
        out = sum((_ts_eval(a, env, K, cache) for a in expr.args), np.zeros(K))
    elif expr.is_Mul:
        out = np.zeros(K)
        out[0] = 1.0
        for a in expr.args:
            out = _ts_mul(out, _ts_eval(a, env, K, cache))
    elif expr.is_Pow:
        b, e = expr.args
        if not e.is_number:
            out = _ts_exp(_ts_mul(_ts_eval(e, env, K, cache), _ts_log(_ts_eval(b, env, K, cache))))
        else:
            out = _ts_pow(_ts_eval(b, env, K, cache), float(e))
    elif isinstance(expr, (sp.sin, sp.cos)):
        s, c = _ts_sincos(_ts_eval(expr.args[0], env, K, cache))
        out = s if isinstance(expr, sp.sin) else c
    elif isinstance(expr, sp.tan):
        s, c = _ts_sincos(_ts_eval(expr.args[0], env, K, cache))
        out = _ts_mul(s, _ts_recip(c))
    elif isinstance(expr, sp.exp):
        out = _ts_exp(_ts_eval(expr.args[0], env, K, cache))
    elif isinstance(expr, sp.log):
        out = _ts_log(_ts_eval(expr.args[0], env, K, cache))
    else:
        raise ModelError(f"the index computation cannot evaluate {type(expr).__name__} in {expr}")
    cache[expr] = out
    return out


# --- differentiation index ----------------------------------------------------


@dataclass
class _FirstOrder:
    """A DAE written as ``F(t, y, y') = 0`` with ``y`` of size ``N``."""

    F: list  # N expressions
    y: list  # state symbols
    yp: list  # their derivatives
    start: dict  # state symbol -> (base symbol, order): the jet it stands for
    gamma: tuple
    params: dict


def _first_order(dae: DAE) -> _FirstOrder:
    """``y`` = every variable with its derivatives below the highest one that
    occurs (``q`` at least to first order, as in the kernels ``y = (q, q_dot, z)``),
    ``F`` = the equations plus the kinematic relations ``(w^(k))' = w^(k+1)``."""
    bases = list(dae.q) + list(dae.z)
    is_base = set(bases)
    top = {w: (2 if w in set(dae.q) else 0) for w in bases}
    for e in dae.equations:
        for s in e.expr.free_symbols:
            b = base_of(s)
            if b in is_base:
                top[b] = max(top[b], order_of(s))
    states, primes, start, rename = [], [], {}, {}
    kinematic = []
    for w in bases:
        r = top[w]
        n_states = max(r, 1)
        ys = [sp.Dummy(f"{w.name}_{k}") for k in range(n_states)]
        ps = [sp.Dummy(f"{w.name}_{k}_prime") for k in range(n_states)]
        for k in range(n_states):
            rename[derivative(w, k)] = ys[k]
            start[ys[k]] = (w, k)
        if r >= 1:
            rename[derivative(w, r)] = ps[-1]
        kinematic += [ps[k] - ys[k + 1] for k in range(n_states - 1)]
        states += ys
        primes += ps
    F = kinematic + [e.expr.xreplace(rename) for e in dae.equations]
    prob = dae.problem
    return _FirstOrder(F, states, primes, start, tuple(getattr(prob, "gamma", ())), dict(getattr(prob, "params", {}) or {}))


def _random_path(fo: _FirstOrder, dae: DAE, K: int, rng: np.random.Generator) -> dict:
    """Taylor coefficients of a random polynomial path for every symbol."""
    prob = dae.problem
    guess = dict(getattr(prob, "initial_guess", {}) or {})
    env: dict = {}
    L = K + max([k for _, k in fo.start.values()] + [0]) + 2
    for s, v in fo.params.items():
        c = np.zeros(K)
        c[0] = float(v)
        env[s] = c
    # derivatives w^(k)(0) random, positions near the initial guess (branch l > 0)
    fact = np.array([math.factorial(k) for k in range(L)], dtype=float)
    series = {}
    for y, (w, k) in fo.start.items():
        if w not in series:
            d = rng.uniform(-1.0, 1.0, L)
            d[0] = guess.get(w, 0.0) + rng.uniform(0.3, 1.0)
            series[w] = d / fact
        c = series[w]
        for _ in range(k):
            c = c[1:] * np.arange(1, c.size)
        env[y] = np.concatenate([c, np.zeros(L)])[:K]
        cp = c[1:] * np.arange(1, c.size)
        env[fo.yp[fo.y.index(y)]] = np.concatenate([cp, np.zeros(L)])[:K]
    # reference: a random polynomial, its jets are the derivatives of that series
    used = set().union(*(sp.sympify(e).free_symbols for e in fo.F))
    gam = set(fo.gamma)
    top = max([order_of(s) for s in used if base_of(s) in gam] + [0])
    Lg = K + top + 1
    factg = np.array([math.factorial(k) for k in range(Lg)], dtype=float)
    for g in fo.gamma:
        c = rng.uniform(-1.0, 1.0, Lg)
        c[0] = rng.uniform(0.5, 1.5)
        c = c / factg
        for k in range(top + 1):
            env[derivative(g, k)] = c[:K].copy()
            c = c[1:] * np.arange(1, c.size)
    t = sp.Symbol("t", real=True)
    env[t] = np.zeros(K)
    env[t][1] = 1.0
    for s in used:
        if s not in env and s.name == "t":
            env[s] = env[t]
    return env


def _derivatives(M: sp.Matrix, env: dict, K: int, cache: dict) -> np.ndarray:
    """``D^k M`` at t = 0 for k < K, shape (K, rows, cols)."""
    out = np.zeros((K,) + M.shape)
    for i in range(M.rows):
        for j in range(M.cols):
            e = M[i, j]
            if e != 0:
                out[:, i, j] = _ts_eval(e, env, K, cache)
    fact = np.array([math.factorial(k) for k in range(K)], dtype=float)
    return out * fact[:, None, None]


def _rank(A: np.ndarray, rtol: float = 1e-10) -> int:
    """Numerical rank after row and column equilibration."""
    if A.size == 0:
        return 0
    B = A.copy()
    r = np.max(np.abs(B), axis=1)
    B[r > 0] /= r[r > 0, None]
    c = np.max(np.abs(B), axis=0)
    B[:, c > 0] /= c[c > 0]
    sv = np.linalg.svd(B, compute_uv=False)
    return int(np.sum(sv > rtol * sv[0])) if sv.size and sv[0] > 0 else 0


def _index_at(Fy: np.ndarray, Fyp: np.ndarray, N: int, max_index: int) -> int | None:
    """Smallest nu <= max_index with the derivative array 1-full in y'."""
    for nu in range(max_index + 1):
        J = np.zeros(((nu + 1) * N, (nu + 1) * N))
        # d(D^j F)/d y^(i) = C(j, i) D^(j-i) F_y + C(j, i-1) D^(j-i+1) F_y'
        for j in range(nu + 1):
            for i in range(1, nu + 2):
                blk = np.zeros((N, N))
                if i <= j:
                    blk += math.comb(j, i) * Fy[j - i]
                if i - 1 <= j:
                    blk += math.comb(j, i - 1) * Fyp[j - i + 1]
                J[j * N : (j + 1) * N, (i - 1) * N : i * N] = blk
        if _rank(J) - _rank(J[:, N:]) == N:
            return nu
    return None


def dae_index(dae: DAE, max_index: int = 7, seed: int = 0) -> int:
    """Differentiation index of a DAE, from its derivative array.

    The DAE is written in first order, ``F(t, y, y') = 0`` with
    ``y = (q, q_dot, z)`` (the kernels' unknowns), and the index is the
    smallest ``nu`` for which the derivative array
    ``F_nu = (F, dF/dt, ..., d^nu F/dt^nu)`` determines ``y'`` uniquely:
    its Jacobian with respect to ``(y', y'', ..., y^(nu+1))`` is 1-full in
    ``y'``, i.e. ``rank J = N + rank J[:, N:]`` ([11], Sect. 2.2).  The
    Jacobian blocks follow from ``d(D^j F)/dy^(i) = C(j,i) D^(j-i) F_y +
    C(j,i-1) D^(j-i+1) F_y'``; the total derivatives ``D^k`` are evaluated
    by Taylor arithmetic on a random polynomial path (parameters at their
    values), and the ranks numerically.  The index is taken at two random
    points (a third if they disagree), so a non-generic point does not
    decide it.

    It lives beside the DAE, not in the analysis, so that a reduction can
    store the index it computes (:func:`servodae.reductions.projection_form`
    for a servo problem) without a cycle of imports;
    :func:`servodae.analysis.differentiation_index` also takes a problem.

    Parameters
    ----------
    dae : DAE
    max_index : int
        Largest index looked for.
    seed : int
        Seed of the random points.

    Returns
    -------
    int

    Raises
    ------
    ModelError
        If no ``nu <= max_index`` works: the index is higher, or the DAE is
        not uniquely solvable (singular).

    Examples
    --------
    >>> import servodae
    >>> dae_index(servodae.redundant_form(servodae.models.planar()))
    3
    """
    if not isinstance(dae, DAE):
        raise TypeError(f"dae_index needs a DAE, got {type(dae).__name__}")
    fo = _first_order(dae)
    N = len(fo.y)
    Fy, Fyp = jacobian(fo.F, fo.y), jacobian(fo.F, fo.yp)
    K = max_index + 2
    rng = np.random.default_rng(seed)
    found: list = []
    for _ in range(3):
        env = _random_path(fo, dae, K, rng)
        cache: dict = {}
        nu = _index_at(_derivatives(Fy, env, K, cache), _derivatives(Fyp, env, K, cache), N, max_index)
        found.append(nu)
        if len(found) >= 2 and found[-1] == found[-2]:
            break
    nu = max(found, key=found.count) if len(set(found)) < len(found) else found[-1]
    if nu is None:
        raise ModelError(
            f"{dae.name}: the derivative array up to order {max_index} does not determine y' "
            "(index higher than max_index, or the DAE is singular); raise max_index or check the model"
        )
    return nu

