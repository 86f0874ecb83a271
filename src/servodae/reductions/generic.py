"""Structure decided where it is generic: ranks and pivots of symbolic matrices.

Every reduction takes structural decisions -- the rank of a Jacobian, a
nonsingular block of it (Remark 1), whether a combination of equations is
free of the top-level unknowns -- from numbers.  Taken at one point (the
initial guess, a load at rest below the trolley) they can be wrong: a matrix
whose rank is ``r`` almost everywhere can have a lower rank exactly there,
and an unscaled tolerance takes a small but nonzero pivot of a model in SI
units (a torsion spring of 5e3 N m beside a drum inertia of 1e-3 kg m^2)
for zero.  This module is the one place that decides them:

* :func:`generic_points` -- random points near an operating point: every
  coordinate, velocity, dummy and reference derivative moved by a random
  offset of its own size; the parameters keep the problem's values (a
  relation between them, such as two pendulums of equal length, can be a
  true degeneracy of that problem, and the problem is those values).
* :func:`evaluate` -- a matrix at a point with each entry's *magnitude*
  (the value with every sum replaced by the sum of the absolute values of
  its terms): an entry whose value is below ``1e-11`` of its magnitude is a
  cancellation to round-off and counts as zero.  Equilibration would
  otherwise blow such noise up to size one.
* :func:`equilibrate`, :func:`scaled_rank`, :func:`scaled_pivots` --
  rows and columns scaled to largest entry one before the rank (SVD) and
  before complete pivoting, so that the decisions do not depend on units.
* :func:`generic_rank` -- the largest rank at the points.

Why the largest: the rank of a matrix of analytic functions is maximal on
an open dense set and lower only on a proper analytic subset, which a
random point misses with probability one (the generic rank of Kunkel and
Mehrmann's analysis of DAEs with variable coefficients, Sect. 3-4;
Schwartz-Zippel for the polynomial case); with equilibration and the
cancellation test a numerical rank does not come out too high.  A purely
structural (Pantelides) count would ignore the numerical cancellations the
mechanical models are full of (the rope's ``sin^2 + cos^2``), so it is not
used.

References
----------
P. Kunkel, V. Mehrmann, *Differential-Algebraic Equations: Analysis and
Numerical Solution*, EMS 2006, Sects. 3.1-4.1 (constant rank, generic rank
assumptions).  A. van der Sluis, Condition numbers and equilibration of
matrices, Numer. Math. 14 (1969) 14-23 (row and column scaling).
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np
import sympy as sp

__all__ = [
    "generic_points",
    "evaluate",
    "equilibrate",
    "scaled_rank",
    "scaled_pivots",
    "generic_rank",
    "block_is_generic",
    "RTOL",
    "CANCELLATION",
]

#: Relative size (after equilibration) below which a singular value or a pivot counts as zero.
RTOL = 1e-9
#: An entry smaller than this fraction of its magnitude is a cancellation to round-off.
CANCELLATION = 1e-11
#: Number of random points at which a rank is taken.
COUNT = 3


def generic_points(base: dict, fixed: Iterable = (), count: int = COUNT, seed: int = 0, extra: Iterable = ()) -> list[dict]:
    """``count`` random points near ``base``.

    Parameters
    ----------
    base : dict
        Symbol -> value: the operating point (initial guess, reference at
        ``t0``, parameters).
    fixed : iterable of Symbol
        Symbols kept at their ``base`` value (the parameters).
    count, seed : int
    extra : iterable of Symbol
        Symbols missing from ``base``: random values of size one.

    Returns
    -------
    list of dict
        Every other symbol ``v`` of ``base`` moved to ``v +- U(0.2, 0.7) max(|v|, 1)``
        (an angle at rest, 0, to 0.2-0.7 rad; a velocity or a reference
        derivative at rest to a nonzero value).
    """
    fixed = set(fixed)
    rng = np.random.default_rng(7919 + seed)
    keys = sorted(base, key=str)
    more = sorted(set(extra) - set(base), key=str)
    out = []
    for _ in range(count):
        pt = {}
        for s in keys:
            v = float(base[s])
            if s in fixed:
                pt[s] = v
            else:
                pt[s] = v + rng.choice((-1.0, 1.0)) * rng.uniform(0.2, 0.7) * max(abs(v), 1.0)
        for s in more:
            pt[s] = rng.choice((-1.0, 1.0)) * rng.uniform(0.3, 1.0)
        out.append(pt)
    return out


def _value_magnitude(expr: sp.Expr, pt: dict, memo: dict) -> tuple[float, float]:
    """``(value, magnitude)`` of ``expr`` at ``pt``; sums give the sum of their terms' magnitudes."""
    hit = memo.get(expr)
    if hit is not None:
        return hit
    if expr.is_Symbol:
        v = float(pt[expr])
        out = (v, abs(v))
    elif expr.is_number:
        v = float(expr)
        out = (v, abs(v))
    elif expr.is_Add:
        v = m = 0.0
        for a in expr.args:
            av, am = _value_magnitude(a, pt, memo)
            v += av
            m += am
        out = (v, m)
    elif expr.is_Mul:
        v, m = 1.0, 1.0
        for a in expr.args:
            av, am = _value_magnitude(a, pt, memo)
            v *= av
            m *= am
        out = (v, m)
    elif expr.is_Pow and expr.exp.is_number:
        bv, bm = _value_magnitude(expr.base, pt, memo)
        e = float(expr.exp)
        v = bv**e
        if isinstance(v, complex):
            raise ValueError(f"{expr} is not real at the point")
        # a power of a cancelled base is as small as the base allows; its size from the value
        out = (v, bm**e if e > 0 else abs(v))
    else:
        args = [_value_magnitude(a, pt, memo)[0] for a in expr.args]
        v = float(expr.func(*[sp.Float(a) for a in args]).evalf()) if args else float(expr.evalf())
        out = (v, abs(v))
    memo[expr] = out
    return out


def evaluate(M, pt: dict) -> np.ndarray:
    """``M`` (a matrix or an expression) at ``pt`` as floats, with cancellations to round-off set to zero.

    Raises ``KeyError`` for a symbol missing from ``pt``.
    """
    M = sp.Matrix(M) if not isinstance(M, sp.MatrixBase) else M
    memo: dict = {}
    out = np.zeros(M.shape)
    for i in range(M.rows):
        for j in range(M.cols):
            e = M[i, j]
            if e == 0:
                continue
            v, m = _value_magnitude(sp.sympify(e), pt, memo)
            if not math.isfinite(v):
                raise ZeroDivisionError(f"entry ({i}, {j}) is not finite at the point")
            out[i, j] = 0.0 if abs(v) <= CANCELLATION * m else v
    return out


def magnitude(expr, pt: dict) -> tuple[float, float]:
    """``(value, magnitude)`` of one expression at ``pt`` (see the module docstring)."""
    return _value_magnitude(sp.sympify(expr), pt, {})


def equilibrate(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(D_r A D_c, d_r, d_c)``: rows, then columns, scaled to largest entry one.

    The scale factors are powers of two (no rounding), zero rows and columns stay zero.
    """
    B = np.array(A, dtype=float)
    dr = np.ones(B.shape[0])
    dc = np.ones(B.shape[1])
    r = np.max(np.abs(B), axis=1) if B.size else np.zeros(B.shape[0])
    nz = r > 0
    dr[nz] = 2.0 ** -np.round(np.log2(r[nz]))
    B = B * dr[:, None]
    c = np.max(np.abs(B), axis=0) if B.size else np.zeros(B.shape[1])
    nz = c > 0
    dc[nz] = 2.0 ** -np.round(np.log2(c[nz]))
    return B * dc[None, :], dr, dc


def scaled_rank(A: np.ndarray, rtol: float = RTOL) -> int:
    """Numerical rank of ``A`` after :func:`equilibrate`."""
    A = np.asarray(A, dtype=float)
    if A.size == 0:
        return 0
    B = equilibrate(A)[0]
    sv = np.linalg.svd(B, compute_uv=False)
    return int(np.sum(sv > rtol * sv[0])) if sv.size and sv[0] > 0 else 0


def pivot_columns(A: np.ndarray, rtol: float = 1e-10) -> tuple[list[int], int]:
    """Gaussian elimination with complete pivoting on a numeric ``k x n`` block.

    Returns the chosen pivot columns in their original order and the rank
    found (``< k`` when a pivot falls below ``rtol`` of the largest entry).
    """
    A = np.array(A, dtype=float)
    k, n = A.shape
    rows, cols = list(range(k)), list(range(n))
    chosen: list[int] = []
    scale = max(np.max(np.abs(A), initial=0.0), 1e-300)
    for _ in range(k):
        sub = np.abs(A[np.ix_(rows, cols)])
        i, j = np.unravel_index(np.argmax(sub), sub.shape)
        if sub[i, j] <= rtol * scale:
            break
        r, c = rows[i], cols[j]
        chosen.append(c)
        for rr in rows:
            if rr != r:
                A[rr, :] -= A[rr, c] / A[r, c] * A[r, :]
        rows.remove(r)
        cols.remove(c)
    return sorted(chosen), len(chosen)


def scaled_pivots(A: np.ndarray, rtol: float = RTOL) -> tuple[list[int], int]:
    """Complete pivoting on the equilibrated ``A`` (k x n): the pivot columns
    in their original order and the rank found."""
    return pivot_columns(equilibrate(A)[0], rtol)


def generic_rank(M, points: Sequence[dict], rtol: float = RTOL) -> tuple[int, list[int]]:
    """The largest :func:`scaled_rank` of ``M`` at ``points`` and the rank at each."""
    ranks = [scaled_rank(evaluate(M, pt), rtol) for pt in points]
    return max(ranks), ranks


def block_is_generic(M, points: Sequence[dict], rank: int | None = None, rtol: float = RTOL) -> bool:
    """Whether ``M`` has rank ``rank`` (default: its number of rows) at every one of ``points``."""
    M = sp.Matrix(M)
    k = M.rows if rank is None else rank
    return all(scaled_rank(evaluate(M, pt), rtol) == k for pt in points)
