"""Small numeric helpers shared by the analysis, feasibility and solution
code (not the fast path: that is generated and compiled in ``_codegen``)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import sympy as sp

from .jets import base_of, order_of

__all__ = ["matrix_function", "pretty"]


def matrix_function(args: Sequence[sp.Symbol], mat: sp.Matrix):
    """Vectorized ``mat(args)``: array arguments of shape (T,) give an array
    of shape (T, rows, cols); scalars give (rows, cols)."""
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
