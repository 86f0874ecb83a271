"""The lambdify wrapper shared by the analysis, feasibility and reference
code, and the pretty-printer of reference derivatives (not the fast path:
that is generated and compiled in :mod:`servodae.codegen`)."""

from __future__ import annotations

import builtins
import contextlib
import functools
import hashlib
import inspect
import warnings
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
    fn = _lambdified(args, mat)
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


# -- the disk cache of lambdified functions ---------------------------------------------------
# lambdify with CSE is the slow part of every check that is not compiled
# (Assumption 1, the feasibility factors, the coordinate map of the exact
# inverse): 0.3-0.5 s each on the rotary crane, in every process.  The printed
# source is kept in the kernel cache (``lam_<sha>.py``, sealed like a kernel
# module) and executed in a NumPy namespace on the next run: about a
# millisecond.  The key is the srepr of the arguments and the matrix (so the
# symbols' assumptions count) with the SymPy and NumPy versions and
# :data:`_FORMAT`.  A source is kept only when every global name it uses
# resolves, in that namespace, to the very object lambdify gave it; anything
# else (a SymPy object in the code) is lambdified in every process, as before.
_FORMAT = "lambdify-cache 1"
_NAMESPACE: dict | None = None


def _namespace() -> dict:
    global _NAMESPACE
    if _NAMESPACE is None:
        ns = dict(vars(np))
        ns["reduce"] = functools.reduce  # Max and Min print as reduce(maximum, ...)
        ns["__builtins__"] = builtins
        _NAMESPACE = ns
    return _NAMESPACE


def _global_names(code) -> set[str]:
    names = set(code.co_names)
    for c in code.co_consts:
        if inspect.iscode(c):
            names |= _global_names(c)
    return names


_MISSING = object()


def _resolve(ns: dict, name: str):
    return ns.get(name, getattr(builtins, name, _MISSING))


def _portable(fn) -> bool:
    """Whether ``fn``'s source runs the same in :func:`_namespace`."""
    ns = _namespace()
    return all(
        _resolve(ns, n) is not _MISSING and _resolve(ns, n) is _resolve(fn.__globals__, n)
        for n in _global_names(fn.__code__)
    )


def _lambdified(args: tuple, mat: sp.ImmutableMatrix):
    """``lambdify(args, list(mat), "numpy", cse=True)``, through the disk cache."""
    from ..cachedir import STALE, CacheWarning, cache_dir, damage, sealed, write_entry
    from ..io import write_text

    key_src = "\n".join([_FORMAT, sp.__version__, np.__version__, sp.srepr(args), sp.srepr(mat)])
    path = cache_dir() / f"lam_{hashlib.sha256(key_src.encode()).hexdigest()[:20]}.py"
    if path.exists():
        why = damage(path)
        if why is None:
            try:
                env = dict(_namespace())
                exec(compile(path.read_bytes(), str(path), "exec", dont_inherit=True), env)
                return env["_lambdifygenerated"]
            except Exception as e:  # a sealed file that does not run
                why = f"it does not run: {type(e).__name__}"
        if why != STALE:
            warnings.warn(f"cached function {path} is damaged ({why}); it is generated again", CacheWarning, stacklevel=4)
        with contextlib.suppress(OSError):  # a read-only cache: written elsewhere (write_entry)
            path.unlink(missing_ok=True)
    fn = sp.lambdify(list(args), list(mat), "numpy", cse=True)
    if _portable(fn):
        text = inspect.getsource(fn)
        try:
            write_entry(path, lambda p: write_text(p, sealed(text, p.name)))
        except OSError:  # the temporary cache cannot be written either: the function works all the same
            pass
    return fn
