"""The lambdify wrapper shared by the analysis, feasibility and reference
code, and the pretty-printer of reference derivatives (not the fast path:
that is generated and compiled in :mod:`servodae.codegen`)."""

from __future__ import annotations

from functools import lru_cache
from typing import Sequence

import numpy as np
import sympy as sp

from .jets import base_of, order_of

__all__ = ["matrix_function", "pretty"]


def matrix_function(args: Sequence[sp.Symbol], mat: sp.Matrix):
    """Vectorized ``mat(args)``, memoized on ``(args, mat)``.

    Parameters
    ----------
    args : sequence of Symbol
        The arguments, in call order.
    mat : Matrix, shape (rows, cols)
        A scalar expression is wrapped as ``Matrix([expr])`` by the caller.

    Returns
    -------
    callable
        ``call(*vals)``: array arguments broadcasting to shape (T,) give an
        array of shape (T, rows, cols); scalars give (rows, cols).

    Examples
    --------
    >>> x, y = sp.symbols("x y")
    >>> f = matrix_function([x, y], sp.Matrix([[x + y, x * y]]))
    >>> f(np.array([1.0, 2.0]), 3.0).shape
    (2, 1, 2)
    >>> f(1.0, 3.0).tolist()
    [[4.0, 3.0]]
    """
    return _compiled(tuple(args), sp.ImmutableMatrix(mat))


@lru_cache(maxsize=512)
def _compiled(args: tuple, mat: sp.ImmutableMatrix):
    # the same blocks are evaluated again and again (every check of every
    # maneuver of a model): lambdify with CSE costs far more than a call
    fn = sp.lambdify(list(args), list(mat), "numpy", cse=True)
    shape = mat.shape

    def call(*vals):
        ent = fn(*vals)
        T = np.broadcast_shapes(*[np.shape(v) for v in vals]) if vals else ()
        arr = np.array([np.broadcast_to(np.asarray(e, dtype=float), T) for e in ent])
        return np.moveaxis(arr.reshape(shape + T), [0, 1], [-2, -1]) if T else arr.reshape(shape)

    return call


def pretty(expr, problem) -> str:
    """``expr`` with reference derivatives written as in the seed, ``z''_d``."""
    gam = set(getattr(problem, "gamma", ()))
    rename = {}
    for s in sp.sympify(expr).free_symbols:
        b, k = base_of(s), order_of(s)
        if k == 0 or b not in gam:
            continue
        stem, tail = (b.name[:-2], "_d") if b.name.endswith("_d") else (b.name, "")
        mark = "'" * k if k <= 3 else f"^({k})"
        rename[s] = sp.Symbol(f"{stem}{mark}{tail}")
    return str(sp.sympify(expr).xreplace(rename))
