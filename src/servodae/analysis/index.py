"""Analysis of servo-constraint problems (seed Sects. 2 and 3.2).

* :func:`realization` -- the matrix ``P = S M^-1 B^T`` of Sect. 2, its rank
  and Blajer's realization type (orthogonal / mixed / tangential);
* :func:`differentiation_index` -- the differentiation index of any
  servodae :class:`~servodae.DAE`, computed from the derivative array
  (Brenan, Campbell, Petzold [11], Sect. 2.2), not looked up;
* :func:`check_assumption1` -- Assumption 1 (``G2`` full rank, ``P2`` (5),
  ``z_bar`` (6), ``h_bar`` (7), ``H_bar`` (8), ``P_bar`` (9)) evaluated along
  the flat solution, with the first time where it fails and why;
* :func:`analyze` -- all of it as a text summary (``servodae analyze``).

References
----------
Seed paper, Sect. 2 (matrix P and the realization types), Assumption 1 and
Proposition 1 (Sect. 3.2.1), eqs. (5)-(9), (13).  K. E. Brenan,
S. L. Campbell, L. R. Petzold, *Numerical Solution of Initial-Value Problems
in Differential-Algebraic Equations*, SIAM 1996, Sect. 2.2 (derivative array,
1-fullness).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Mapping

import numpy as np
import sympy as sp

from ..symbolic import DAE
from ..errors import AssumptionError, InfeasibleTrajectoryError, ModelError, SplitError
from ..symbolic import matrix_function as _matrix_function
from ..symbolic import pretty as _pretty
from ..symbolic import base_of, derivative, order_of
from ..problems import CraneProblem, ServoProblem

__all__ = [
    "Realization",
    "realization",
    "differentiation_index",
    "Failure",
    "Assumption1Report",
    "check_assumption1",
    "analyze",
]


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
        raise ModelError(f"differentiation_index cannot evaluate {type(expr).__name__} in {expr}")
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


def differentiation_index(dae_or_problem: DAE | CraneProblem | ServoProblem, max_index: int = 7, seed: int = 0) -> int:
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

    Parameters
    ----------
    dae_or_problem : DAE, CraneProblem or ServoProblem
        A problem means its unreduced form, (2a)-(2c) resp. (23a)-(23b).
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
    >>> differentiation_index(servodae.models.planar())
    5
    >>> differentiation_index(servodae.redundant_form(servodae.models.planar()))
    3
    """
    from ..reductions import index5_form, minimal_index5_form

    if isinstance(dae_or_problem, CraneProblem):
        dae = index5_form(dae_or_problem)
    elif isinstance(dae_or_problem, ServoProblem):
        dae = minimal_index5_form(dae_or_problem)
    elif isinstance(dae_or_problem, DAE):
        dae = dae_or_problem
    else:
        raise TypeError(f"differentiation_index needs a DAE, CraneProblem or ServoProblem, got {type(dae_or_problem).__name__}")
    fo = _first_order(dae)
    N = len(fo.y)
    Fm = sp.Matrix(fo.F)
    Fy, Fyp = Fm.jacobian(sp.Matrix(fo.y)), Fm.jacobian(sp.Matrix(fo.yp))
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


# --- numeric helpers ------------------------------------------------------------


def _svals(A: np.ndarray) -> np.ndarray:
    """Singular values of a stack of matrices, shape (T, min(r, c))."""
    if A.shape[-1] == 0 or A.shape[-2] == 0:
        return np.zeros(A.shape[:-2] + (0,))
    return np.linalg.svd(A, compute_uv=False)


# --- realization (Sect. 2) --------------------------------------------------------

_KINDS = {"orthogonal": "orthogonal realization", "mixed": "mixed orthogonal-tangential realization", "tangential": "purely tangential realization"}


@dataclass
class Realization:
    """The matrix ``P = S M^-1 B^T`` of Sect. 2 and the realization type.

    Attributes
    ----------
    P : Matrix, shape (a, a)
        Symbolic ``P`` in the problem's (minimal) coordinates (built on
        first access: it can be large).
    rank : int
        Numerical rank of ``P`` at ``point``.
    a : int
        Number of servo constraints (= controls).
    kind : {"orthogonal", "mixed", "tangential"}
        ``rank = a`` (index 3, like holonomic constraints), ``0 < rank < a``
        or ``rank = 0`` (index above 3 in both cases) [Blajer].
    point : dict
        Coordinates and parameters where the rank was taken.
    singular_values : ndarray, shape (a,)
    """

    rank: int
    a: int
    kind: str
    point: dict
    singular_values: np.ndarray
    blocks: tuple = field(repr=False, default=())  # (S, M, B^T)

    @cached_property
    def P(self) -> sp.Matrix:
        S, M, BT = self.blocks
        P = S * M.LUsolve(BT)
        # simplification pays only for small models (planar: a 2 x 2 rational matrix)
        if sum(sp.count_ops(X) for X in self.blocks) < 300:
            P = P.applyfunc(sp.simplify)
        return P

    def __str__(self) -> str:
        return f"{_KINDS[self.kind]}: rank P = {self.rank} of a = {self.a}"


def _servo_blocks(problem):
    """``(coordinates, M, B^T, S, constraints)`` of Sect. 2 for either problem form."""
    if isinstance(problem, ServoProblem):
        return list(problem.mu), problem.M, problem.B.T, problem.S, None
    if not isinstance(problem, CraneProblem):
        raise TypeError(f"realization needs a ServoProblem or CraneProblem, got {type(problem).__name__}")
    k = len(problem.p)
    BT = sp.Matrix.vstack(problem.B1.T, sp.zeros(len(problem.x), problem.a))
    if problem.minimal is not None:
        # minimal velocities through the map (15), without the (slow) simplification of to_minimal()
        mu, phi = problem.minimal
        D = phi.jacobian(sp.Matrix(mu))
        M = D.T * problem.M.xreplace(dict(zip(problem.q, phi))) * D
        return list(mu), M, D.T * BT.xreplace(dict(zip(problem.q, phi))), D[k:, :], None
    # null-space basis N of G: q' = N w; P = S N (N^T M N)^-1 N^T B^T does not depend on the basis
    from ..reductions import null_space_basis, sample_point

    N = null_space_basis(problem.G, sample_point(problem, problem.q))
    S = sp.Matrix.hstack(sp.zeros(problem.a, k), sp.eye(problem.a)) * N
    return list(problem.q), N.T * problem.M * N, N.T * BT, S, problem.g


def _consistent_point(coords, g, point: dict, params: dict, rng) -> dict:
    pt = {s: point.get(s, float(rng.uniform(0.3, 1.3))) for s in coords}
    if g is None or g.shape[0] == 0:
        return pt
    f_g = _matrix_function(list(coords) + list(params), g)
    f_G = _matrix_function(list(coords) + list(params), g.jacobian(sp.Matrix(coords)))
    x = np.array([pt[s] for s in coords])
    pv = [params[s] for s in params]
    for _ in range(50):  # Gauss-Newton onto g = 0 (minimum-norm steps)
        r = f_g(*x, *pv).ravel()
        if np.max(np.abs(r)) < 1e-13:
            break
        x = x - np.linalg.lstsq(f_G(*x, *pv), r, rcond=None)[0]
    return dict(zip(coords, x))


def realization(servo: ServoProblem | CraneProblem, point: Mapping | None = None, seed: int = 0) -> Realization:
    """The matrix ``P = S M^-1 B^T`` (Sect. 2), its rank and the realization type.

    Parameters
    ----------
    servo : ServoProblem or CraneProblem
        A crane is taken in minimal coordinates through its map (15), or,
        without one, in minimal velocities ``q' = N w`` from a null-space
        basis ``N`` of ``G`` (``P`` does not depend on the basis).
    point : mapping, optional
        Coordinate values (symbols or names) for the numerical rank; the
        others are random (a generic point).  For a crane without a map the
        point is projected onto ``g = 0``.
    seed : int
        Seed of the random coordinates.

    Returns
    -------
    Realization

    References
    ----------
    Seed paper, Sect. 2: ``rank P = a`` orthogonal (index 3), ``rank P < a``
    mixed or tangential (index above 3).

    Examples
    --------
    >>> import servodae
    >>> str(realization(servodae.models.planar()))
    'mixed orthogonal-tangential realization: rank P = 1 of a = 2'
    """
    coords, M, BT, S, g = _servo_blocks(servo)
    byname = {s.name: s for s in coords}
    given = {}
    for k, v in (point or {}).items():
        key = byname.get(k, k) if isinstance(k, str) else k
        if key not in set(coords):
            raise ModelError(f"point: {k} is not a coordinate of the problem; coordinates are {[s.name for s in coords]}")
        given[key] = float(v)
    params = dict(servo.params)
    pt = _consistent_point(coords, g, given, params, np.random.default_rng(seed))
    args = list(coords) + list(params)
    vals = [pt[s] for s in coords] + [params[s] for s in params]
    Sn, Mn, Bn = (_matrix_function(args, X)(*vals) for X in (S, M, BT))
    Pn = Sn @ np.linalg.solve(Mn, Bn)
    sv = np.linalg.svd(Pn, compute_uv=False)
    scale = max(np.linalg.norm(Sn) * np.linalg.norm(np.linalg.inv(Mn)) * np.linalg.norm(Bn), 1e-300)
    rank = int(np.sum(sv > 1e-10 * scale))
    a = servo.a
    kind = "orthogonal" if rank == a else ("tangential" if rank == 0 else "mixed")
    pt.update(params)
    return Realization(rank, a, kind, pt, sv, (S, M, BT))


# --- Assumption 1 (Sect. 3.2.1) ----------------------------------------------------


@dataclass(frozen=True)
class Failure:
    """Where and why a check fails along the trajectory."""

    time: float
    quantity: str
    remedy: str

    @property
    def message(self) -> str:
        return f"at t = {self.time:.6g} s: {self.quantity}; {self.remedy}"


@dataclass
class Assumption1Report:
    """Assumption 1 of the seed paper along a trajectory.

    Attributes
    ----------
    crane : str
        Problem name.
    times : ndarray, shape (T,)
    cond_P_bar, cond_H_bar : ndarray, shape (T,)
        Condition numbers of ``P_bar`` (9) and ``H_bar`` (8); ``inf`` where
        singular, ``nan`` where ``p`` could not be computed.
    rank_G2, rank_H_bar : ndarray of int, shape (T,)
    det_P_bar : ndarray, shape (T,)
    failures : list of Failure
        Assumption 1 failures, first in time first.
    violations : list of Failure
        Admissibility conditions of the model (cable force, rope length)
        that are not positive, first in time first.
    cond_max : float
        Threshold above which a matrix counts as singular.
    notes : list of str
        E.g. why the flat solver could not give ``p``.
    singular_at : float or None
        First time where ``P_bar`` is singular between two sample times (a
        factor of its determinant crosses zero there).
    """

    crane: str
    times: np.ndarray
    cond_P_bar: np.ndarray
    cond_H_bar: np.ndarray
    rank_G2: np.ndarray
    rank_H_bar: np.ndarray
    det_P_bar: np.ndarray
    failures: list
    violations: list
    cond_max: float
    notes: list = field(default_factory=list)
    singular_at: float | None = None

    @property
    def ok(self) -> bool:
        """True when Assumption 1 holds at every time."""
        return not self.failures

    @property
    def first_failure(self) -> Failure | None:
        return self.failures[0] if self.failures else None

    @property
    def worst_cond(self) -> float:
        """Largest condition number of ``P_bar``: ``inf`` if it is singular somewhere."""
        if self.singular_at is not None:
            return float("inf")
        c = self.cond_P_bar[~np.isnan(self.cond_P_bar)]
        return float(c.max()) if c.size else float("nan")

    @property
    def worst_time(self) -> float:
        """Time of :attr:`worst_cond`."""
        if self.singular_at is not None:
            return self.singular_at
        c = np.where(np.isnan(self.cond_P_bar), -1.0, self.cond_P_bar)
        return float(self.times[int(np.argmax(c))])

    def raise_if_failed(self) -> "Assumption1Report":
        """Raise :class:`~servodae.AssumptionError` at the first failure; return self otherwise."""
        f = self.first_failure
        if f is not None:
            raise AssumptionError(f"{self.crane}: Assumption 1 fails {f.message}")
        return self

    def __str__(self) -> str:
        t0, t1 = self.times[0], self.times[-1]
        if self.ok:
            head = f"Assumption 1 holds at {self.times.size} times in [{t0:g}, {t1:g}] s"
        else:
            head = f"Assumption 1 FAILS {self.first_failure.message}"
        lines = [head, f"  worst cond(P̄) = {self.worst_cond:.3g} at t = {self.worst_time:.6g} s"]
        told = self.first_failure.remedy if self.failures else ""
        lines += [f"  condition violated {v.message}" for v in self.violations[:1] if v.quantity not in told]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _det_factors(P_bar: sp.Matrix, params) -> list:
    """Non-constant factors of the numerator of ``det P_bar``: where one of them
    vanishes, ``P_bar`` is singular -- they say *why*."""
    try:
        num, _ = sp.fraction(sp.together(P_bar.det(method="berkowitz")))
        _, facs = sp.factor_list(sp.trigsimp(num))
    except (sp.PolynomialError, NotImplementedError, ValueError):
        return []
    return [f for f, _ in facs if not f.free_symbols <= set(params)]


def _solve_h_bar(crane: CraneProblem, blocks: dict, times: np.ndarray):
    """``p`` from (13b) ``h_bar(t, p) = 0`` by Newton's method continued in time
    (used when the flat solver refuses the trajectory); ``nan`` where it fails."""
    args = list(crane.p) + crane.gamma_symbols + crane.param_symbols
    f_h = _matrix_function(args, blocks["h_bar"])
    f_H = _matrix_function(args, blocks["H_bar"])
    ref = crane.reference
    grid = np.union1d(np.linspace(ref.t0, max(times.max(), ref.t0), 401), times)
    jets = crane.reference_jets(grid)
    par = list(crane.param_values())
    p = np.array([crane.initial_guess.get(s, 1.0) for s in crane.p])
    out = np.full((grid.size, p.size), np.nan)
    prev = None
    for k in range(grid.size):
        x = p if prev is None else 2 * p - prev  # linear extrapolation keeps the branch
        ok = False
        for _ in range(30):
            r = f_h(*x, *jets[k], *par).ravel()
            dx = np.linalg.lstsq(f_H(*x, *jets[k], *par), -r, rcond=None)[0]
            x = x + dx
            if np.max(np.abs(dx)) < 1e-12 * (1 + np.max(np.abs(x))):
                ok = np.max(np.abs(f_h(*x, *jets[k], *par))) < 1e-8 * (1 + np.max(np.abs(x)))
                break
        if ok and np.all(np.isfinite(x)):
            out[k] = x
            prev, p = p, x
    idx = np.searchsorted(grid, times)
    return out[idx]


def check_assumption1(crane: CraneProblem, times=None, cond_max: float = 1e12, path: Mapping | None = None) -> Assumption1Report:
    """Evaluate Assumption 1 along the flat solution.

    At each time the crane coordinates ``p(t)`` of the flat solution
    (13a)-(13d) are inserted into the symbolic blocks of
    :func:`~servodae.crane_blocks` and checked: ``M1`` positive definite,
    ``G2`` of full rank ``m``, the null-space basis ``P2`` (5) of full rank
    ``a - m``, ``H_bar`` (8) of full rank ``a`` and ``P_bar`` (9) invertible
    (condition number below ``cond_max``, and no factor of ``det P_bar``
    changing sign between two times -- ``P_bar`` is singular in between).
    The model's admissibility conditions (cable force, rope length) are
    evaluated too and reported as violations.

    Parameters
    ----------
    crane : CraneProblem
    times : array_like, shape (T,), optional
        Default: 201 points on the reference interval.
    cond_max : float
        Condition number above which ``H_bar`` or ``P_bar`` counts as singular.
    path : mapping, optional
        Crane coordinates by name at ``times`` (e.g. a :class:`Solution`'s
        values); default: the flat solution.  When the flat solver refuses
        the trajectory (a cable that would push), ``p`` is solved from
        (13b) alone.

    Returns
    -------
    Assumption1Report
        Call ``.raise_if_failed()`` to turn a failure into an
        :class:`~servodae.AssumptionError`.

    Raises
    ------
    AssumptionError
        If ``G2`` does not have full rank symbolically (no ``P2`` exists).

    Examples
    --------
    >>> import servodae
    >>> check_assumption1(servodae.models.planar()).ok
    True
    """
    from ..reference import FlatReference
    from ..reductions import crane_blocks

    if crane.reference is None:
        raise ModelError(f"problem {crane.name!r} has no reference trajectory; set one with with_reference()")
    if path is None and crane.a != len(crane.p):
        raise ModelError(
            f"{crane.name}: a = {crane.a} < n - a = {len(crane.p)}, p is not algebraic in t (internal dynamics, Remark 6); "
            "pass path= with p along the trajectory, e.g. servodae.solve(crane, 'be-redundant', dt).values"
        )
    try:
        blocks = crane_blocks(crane)
    except SplitError as err:
        raise AssumptionError(
            f"{crane.name}: Assumption 1 fails: G2 = dg/dx does not have full rank m = {crane.m} ({err}); "
            "the holonomic constraints must involve the load coordinates x so that the multipliers follow from (10)"
        ) from err
    ref = crane.reference
    times = np.linspace(ref.t0, ref.tf, 201) if times is None else np.atleast_1d(np.asarray(times, dtype=float))
    times = np.sort(times)
    T = times.size
    notes: list[str] = []
    pdot = None
    if path is not None:
        P = np.column_stack([np.asarray(path[s.name], dtype=float) for s in crane.p])
        if all(s.name + "_dot" in path for s in crane.p):
            pdot = np.column_stack([np.asarray(path[s.name + "_dot"], dtype=float) for s in crane.p])
    else:
        try:
            vals = FlatReference(crane)(times)
            P = np.column_stack([vals[s.name] for s in crane.p])
            pdot = np.column_stack([vals[s.name + "_hat"] for s in crane.p])
        except (InfeasibleTrajectoryError, ArithmeticError) as err:
            notes.append(f"the flat solver refused the trajectory ({str(err).split(';')[0]}); p solved from (13b) alone")
            P = _solve_h_bar(crane, blocks, times)
    jets = crane.reference_jets(times)
    par = crane.param_values()
    args = list(crane.p) + crane.gamma_symbols + crane.param_symbols

    def ev(mat: sp.Matrix) -> np.ndarray:
        return _matrix_function(args, sp.Matrix(mat))(*P.T, *jets.T, *par)

    M1 = ev(crane.M1)
    G2, P2, H, Pb = (ev(blocks[k]) for k in ("G2", "P2", "H_bar", "P_bar"))
    known = np.all(np.isfinite(P), axis=1)
    inf = np.full(T, np.inf)
    sv_G2, sv_P2, sv_H, sv_Pb = (_svals(np.where(known[:, None, None], X, 0.0)) for X in (G2, P2, H, Pb))

    def ranks(sv):
        if sv.shape[1] == 0:
            return np.zeros(T, dtype=int)
        return np.sum(sv > sv[:, :1] / cond_max, axis=1)

    def conds(sv):
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(sv[:, -1] > 0, sv[:, 0] / sv[:, -1], inf)
        return np.where(known, c, np.nan)

    rank_G2, rank_P2, rank_H = ranks(sv_G2), ranks(sv_P2), ranks(sv_H)
    cond_H, cond_Pb = conds(sv_H), conds(sv_Pb)
    det_Pb = np.where(known, np.linalg.det(np.where(known[:, None, None], Pb, 0.0)), np.nan)
    a, m = crane.a, crane.m
    failures: list[tuple[float, int, Failure]] = []  # (time, rank of the check, failure)

    def check(bad: np.ndarray, rank: int, quantity, remedy: str) -> None:
        idx = np.flatnonzero(bad)
        if idx.size:
            k = int(idx[0])
            failures.append((times[k], rank, Failure(float(times[k]), quantity(k), remedy)))

    psd = np.where(known[:, None, None], (M1 + np.swapaxes(M1, 1, 2)) / 2, 1.0)
    check(~known, 0, lambda k: "h̄(t, p) = 0 (13b) has no regular solution p near the previous one",
          "the trajectory passes a singularity of (13); check H̄ and P̄ before this time")
    check(known & (np.linalg.eigvalsh(psd)[:, 0] <= 0), 1, lambda k: "M1 is not positive definite",
          "masses and inertias must be positive")
    check(known & (rank_G2 < m), 2, lambda k: f"G2 has rank {rank_G2[k]} < m = {m}",
          "the constraint forces on the load are not determined; check g(p, x) and the trajectory")
    check(known & (rank_P2 < a - m), 3, lambda k: f"the null-space basis P2 (5) has rank {rank_P2[k]} < a - m = {a - m}",
          "z̄ (6) loses an equation there; the trajectory passes a degenerate configuration")
    check(known & ((rank_H < a) | ~(cond_H <= cond_max)), 5,
          lambda k: f"H̄ (8) is rank deficient (rank {rank_H[k]} < a = {a}, cond {cond_H[k]:.3g})",
          "the hidden constraints (12b) do not determine p; change the trajectory")
    violations = []
    for (name, remedy), vals in _condition_values(crane, blocks, P, pdot, jets, par):
        idx = np.flatnonzero(known & (vals <= 0))
        if idx.size:
            violations.append(Failure(float(times[idx[0]]), f"{name} = {vals[idx[0]]:.3g} <= 0", remedy))
    violations.sort(key=lambda f: f.time)
    # P_bar is singular where it is ill-conditioned at a time, or between two
    # times where a factor of its determinant changes sign
    fail_P, singular_at = None, None
    idx = np.flatnonzero(known & ~(cond_Pb <= cond_max))
    if idx.size:
        k = int(idx[0])
        fail_P = Failure(float(times[k]), f"P̄ (9) is singular (cond {cond_Pb[k]:.3g} > {cond_max:.3g})", _remedy(crane, None, violations))
    for f, t_star, val, v0 in _sign_changes(crane, blocks, P, jets, par, times, known):
        if fail_P is None or t_star < fail_P.time:
            rel = "<=" if v0 > 0 else ">="
            quantity = f"P̄ singular: {_pretty(f, crane)} = {val:.3g} {rel} 0 (it is {v0:.3g} at t = {times[0]:g} s)"
            fail_P = Failure(t_star, quantity, _remedy(crane, f, violations))
            singular_at = t_star
    if fail_P is not None:
        failures.append((fail_P.time, 4, fail_P))
    failures.sort(key=lambda x: (x[0], x[1]))
    return Assumption1Report(
        crane.name, times, cond_Pb, cond_H, rank_G2, rank_H, det_Pb, [f for *_, f in failures], violations, cond_max, notes,
        singular_at,
    )


def _remedy(crane: CraneProblem, factor, violations) -> str:
    if factor is not None and not (factor.free_symbols & set(crane.p)):
        text = (f"the reference makes {_pretty(factor, crane)} change sign; choose a slower maneuver "
                "(longer t_f, smaller accelerations) along which it keeps its sign")
    elif factor is not None:
        text = f"the crane passes a singular configuration ({_pretty(factor, crane)} = 0); change the trajectory"
    else:
        text = "the controls are not determined by the hidden constraints; change the trajectory"
    if violations:
        text += f" ({violations[0].quantity} at t = {violations[0].time:.6g} s: {violations[0].remedy})"
    return text


def _sign_changes(crane, blocks, P, jets, par, times, known):
    """Factors of ``det P_bar`` that change sign between consecutive times:
    ``(factor, time of the zero, value after it, value at the first time)``."""
    facs = _det_factors(blocks["P_bar"], crane.params)
    if not facs:
        return []
    args = list(crane.p) + crane.gamma_symbols + crane.param_symbols
    out = []
    for f in facs:
        fn = _matrix_function(args, sp.Matrix([f]))
        vals = fn(*P.T, *jets.T, *par)[:, 0, 0]
        vals = np.where(known, vals, np.nan)
        good = np.flatnonzero(np.isfinite(vals))
        if good.size < 2:
            continue
        s0 = np.sign(vals[good[0]])
        flips = [k for k in good[1:] if np.sign(vals[k]) != s0]
        if not flips:
            continue
        k = flips[0]
        j = good[good < k][-1]
        t_star = _zero_between(crane, f, fn, times[j], times[k], vals[j], vals[k], par)
        out.append((f, t_star, float(vals[k]), float(vals[good[0]])))
    return out


def _zero_between(crane, f, fn, ta, tb, fa, fb, par) -> float:
    """The zero of a sign-changing factor in ``[ta, tb]``: exact (Brent) when
    it depends on the reference only, linear interpolation otherwise."""
    if not (f.free_symbols & set(crane.p)) and fa != fb:
        from scipy.optimize import brentq

        def g(t):
            jt = crane.reference_jets([t])[0]
            return float(fn(*np.zeros(len(crane.p)), *jt, *par)[0, 0])

        try:
            return float(brentq(g, ta, tb, xtol=1e-12))
        except ValueError:
            pass
    return float(ta + (tb - ta) * fa / (fa - fb)) if fa != fb else float(tb)


def _condition_values(crane, blocks, P, pdot, jets, par):
    """The model's :class:`~servodae.Condition` expressions along the path
    (``x -> gamma``, ``lambda -> lambda_bar``)."""
    sub = dict(zip(crane.x, crane.gamma_jet[0]))
    sub.update(dict(zip([derivative(s) for s in crane.x], crane.gamma_jet[1])))
    sub.update(dict(zip(crane.lam, blocks["lambda_bar"])))
    pd = [derivative(s) for s in crane.p]
    args = list(crane.p) + pd + crane.gamma_symbols + crane.param_symbols
    Pd = np.zeros_like(P) if pdot is None else pdot
    out = []
    for c in crane.conditions:
        e = sp.sympify(c.expr).xreplace(sub)
        if pdot is None and e.free_symbols & set(pd):
            continue
        vals = _matrix_function(args, sp.Matrix([e]))(*P.T, *Pd.T, *jets.T, *par)[:, 0, 0]
        out.append(((c.quantity, c.remedy), vals))
    return out


# --- summary ------------------------------------------------------------------------


def analyze(crane: CraneProblem) -> str:
    """Text summary of a crane problem: sizes, differentiation indices of the
    unreduced and reduced forms, realization type, Assumption 1.

    This is what ``servodae analyze`` prints.

    Examples
    --------
    >>> import servodae
    >>> print(analyze(servodae.models.planar()))  # doctest: +ELLIPSIS
    planar: ...
    """
    from ..formulations import formulation
    from ..reductions import index5_form, redundant_form

    lines = [f"{crane.name}: {crane.description}" if crane.description else crane.name]
    lines.append(
        f"  n = {crane.n} redundant coordinates (p = {', '.join(s.name for s in crane.p)}; x = {', '.join(s.name for s in crane.x)}), "
        f"m = {crane.m} holonomic constraint(s), a = {crane.a} controls ({', '.join(s.name for s in crane.u)})"
    )
    idx = [f"(2a)-(2c): {differentiation_index(index5_form(crane))}", f"(25a)-(25c): {differentiation_index(redundant_form(crane))}"]
    flat = None
    if crane.a == len(crane.p):
        flat = formulation(crane, "flat")
        idx.append(f"(13a)-(13d): {differentiation_index(flat.dae)}")
    lines.append("  differentiation index " + ", ".join(idx))
    lines.append(f"  realization (Sect. 2): {realization(crane)}")
    if crane.reference is None:
        lines.append("  Assumption 1: no reference trajectory to check it on")
    elif flat is None:
        lines.append("  Assumption 1: needs p along the trajectory; call check_assumption1(crane, path=...)")
    else:
        rep = check_assumption1(crane)
        lines += ["  " + ln for ln in str(rep).splitlines()]
    return "\n".join(lines)
