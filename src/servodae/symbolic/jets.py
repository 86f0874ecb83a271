"""Time derivatives on jet space.

All symbolic work in servodae uses plain SymPy symbols for a quantity and its
time derivatives (``s``, ``s_dot``, ``s_ddot``, ``s_d3``, ...) instead of
``Function('s')(t)``.  A total time derivative is then the chain rule over the
registered jets,

    d/dt e(s, s_dot, ...) = sum_k  de/ds^(k) * s^(k+1),

which keeps every expression polynomial/trigonometric in ordinary symbols:
cheap to differentiate, to substitute dummy variables into (minimal
extension replaces ``l_dot`` by ``l_hat``) and to generate code from.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

import sympy as sp

__all__ = ["symbol", "derivative", "base_of", "order_of", "diff_t", "jacobian", "jet_symbols", "tidy"]

_SUFFIX = {1: "_dot", 2: "_ddot"}
# symbol -> (base symbol, derivative order); filled as derivatives are made.
_REGISTRY: dict[sp.Symbol, tuple[sp.Symbol, int]] = {}


def symbol(name: str) -> sp.Symbol:
    """A real SymPy symbol; every servodae symbol is made through this."""
    return sp.Symbol(name, real=True)


def _suffix(k: int) -> str:
    return _SUFFIX.get(k, f"_d{k}")


def derivative(sym: sp.Symbol, k: int = 1) -> sp.Symbol:
    """The symbol of the ``k``-th time derivative of ``sym``.

    ``derivative(s, 2)`` is ``s_ddot``; derivatives of derivatives are
    resolved through the registry, so ``derivative(s_dot) == s_ddot``.
    """
    base, k0 = base_of(sym), order_of(sym)
    base = symbol(base.name)  # a plain sympy.Symbol stands for servodae's real symbol of its name
    n = k0 + k
    if n == 0:
        return base
    out = symbol(base.name + _suffix(n))
    _REGISTRY[out] = (base, n)
    return out


# A derivative's name says what it is (s_dot, s_ddot, s_d3, ...): a symbol the
# registry has not seen -- unpickled with a problem that a worker process
# received, read back from a cache, made by symbol("x_d_ddot") -- is read
# from its name.  Without that, diff_t took such a symbol for a constant and
# dropped the terms of the next derivative: a process that received a
# pickled crane derived its flat form (13) without the reference's third
# and fourth derivatives, silently wrong.
_NAMED = re.compile(r"^(?P<base>.+?)(?:_(?P<dd>d?)dot|_d(?P<k>[3-9]|[1-9][0-9]+))$")


def _entry(sym) -> tuple:
    hit = _REGISTRY.get(sym)
    if hit is not None:
        return hit
    m = _NAMED.match(sym.name) if isinstance(sym, sp.Symbol) else None
    if m is None:
        return (sym, 0)
    k = int(m.group("k")) if m.group("k") else (2 if m.group("dd") else 1)
    hit = _REGISTRY[sym] = (symbol(m.group("base")), k)
    return hit


def base_of(sym: sp.Symbol) -> sp.Symbol:
    return _entry(sym)[0]


def order_of(sym: sp.Symbol) -> int:
    return _entry(sym)[1]


def jet_symbols(sym: sp.Symbol, order: int) -> list[sp.Symbol]:
    """``[sym, sym_dot, ..., sym^(order)]``."""
    return [derivative(sym, k) for k in range(order + 1)]


def diff_t(expr, time_dependent: Iterable[sp.Symbol]):
    """Total time derivative of ``expr`` (scalar or Matrix).

    Parameters
    ----------
    expr : sympy expression or Matrix
    time_dependent : iterable of Symbol
        Base symbols that depend on time (coordinates, references, inputs).
        Their registered derivatives are time dependent too; every other
        symbol is a constant parameter.
    """
    bases = {base_of(s) for s in time_dependent}
    if isinstance(expr, sp.MatrixBase):
        return expr.applyfunc(lambda e: diff_t(e, bases))
    expr = sp.sympify(expr)
    free = sorted((s for s in expr.free_symbols if base_of(s) in bases), key=str)
    if not free:
        return sp.S.Zero
    if _symengine() is not None and _se_safe(expr):
        return _diff_t_se(expr, free)
    out = sp.S.Zero
    for s in free:
        out += sp.diff(expr, s) * derivative(s, 1)
    return out


# Differentiation in SymEngine (C++), measured: the servo forms of the
# rotary crane in minimal coordinates take 4.0 s instead of 10.9 s, with
# identical expressions (the results are converted back and SymPy's
# constructors put them in its canonical form).  For the large hidden
# constraints of the double-pendulum crane the conversion back costs about
# what it saves.  SymEngine knows no assumptions: symbols are matched back
# by name.  Without SymEngine, or for functions outside the elementary ones
# below, SymPy differentiates.
_se = False  # imported on first use (0.15 s): not on the path of a cached solve


def _symengine():
    global _se
    if _se is False:
        try:
            import symengine

            _se = symengine
        except ImportError:  # pragma: no cover - the import is environment-dependent
            _se = None
    return _se


_SE_FUNCTIONS = (sp.sin, sp.cos, sp.tan, sp.exp, sp.log)


def _se_safe(expr: sp.Expr) -> bool:
    if not all(isinstance(f, _SE_FUNCTIONS) for f in expr.atoms(sp.Function)):
        return False
    names = [s.name for s in expr.free_symbols]
    return len(names) == len(set(names))  # symbols are matched back by name


def _diff_t_se(expr: sp.Expr, free: list[sp.Symbol]) -> sp.Expr:
    E = _se.sympify(expr)
    by_name = {s.name: s for s in expr.free_symbols}
    out = _se.Integer(0)
    for s in free:
        d = derivative(s, 1)
        by_name[d.name] = d
        out = out + E.diff(_se.Symbol(s.name)) * _se.Symbol(d.name)
    return _from_se(out, by_name, {})


def jacobian(exprs, variables) -> sp.Matrix:
    """``Matrix(exprs).jacobian(variables)``, differentiated in SymEngine when
    it can be (the same functions and the same by-name matching as
    :func:`diff_t`), else by SymPy.

    Measured on the exact inverse of the double-pendulum crane (14 equations
    of 30,000 operations): SymPy 13.9 s, SymEngine 0.13 s and 1.5 s to
    convert back, with every entry structurally identical (SymPy's
    constructors put the converted expressions in its canonical form), so
    generated kernels and their cache keys do not change.
    """
    exprs = [sp.sympify(e) for e in (exprs if not isinstance(exprs, sp.MatrixBase) else list(exprs))]
    variables = list(variables)
    if not exprs or not variables:
        return sp.zeros(len(exprs), len(variables))
    if _symengine() is None or not all(_se_safe(e) for e in exprs):
        return sp.Matrix(exprs).jacobian(sp.Matrix(variables))
    by_name: dict = {}
    for s in set().union(*(e.free_symbols for e in exprs)) | set(variables):
        if not isinstance(s, sp.Symbol) or by_name.setdefault(sp.Symbol(s.name), s) != s:
            return sp.Matrix(exprs).jacobian(sp.Matrix(variables))  # two symbols of one name
    V = [_se.Symbol(v.name) for v in variables]
    names = {s.name: s for s in by_name.values()}
    memo: dict = {}
    rows = []
    for e in exprs:
        E = _se.sympify(e)
        rows.append([_from_se(E.diff(v), names, memo) for v in V])
    return sp.Matrix(rows)


def _from_se(E, by_name: dict, memo: dict):
    """The SymPy expression of the SymEngine expression ``E``, its symbols
    taken from ``by_name`` (SymPy's constructors: the canonical form that
    ``sympify`` would give, without a second pass to put the assumptions
    back)."""
    r = memo.get(E)
    if r is not None:
        return r
    if E.is_Symbol:
        r = by_name[E.name]
    elif E.is_Integer:
        r = sp.Integer(int(E))
    elif E.is_Rational:
        r = sp.Rational(int(E.p), int(E.q))
    elif E.is_Add:
        r = sp.Add(*[_from_se(a, by_name, memo) for a in E.args])
    elif E.is_Mul:
        r = sp.Mul(*[_from_se(a, by_name, memo) for a in E.args])
    elif E.is_Pow:
        r = sp.Pow(_from_se(E.args[0], by_name, memo), _from_se(E.args[1], by_name, memo))
    elif E.is_Function and type(E).__name__ in _SE_NAMES:
        r = _SE_NAMES[type(E).__name__](*[_from_se(a, by_name, memo) for a in E.args])
    else:
        r = sp.sympify(E).xreplace({sp.Symbol(n): s for n, s in by_name.items()})
    memo[E] = r
    return r


_SE_NAMES = {f.__name__: f for f in _SE_FUNCTIONS}


def expand(expr):
    """``sympy.expand(expr)`` for a polynomial in symbols and elementary
    functions, expanded by SymEngine when it can be (the by-name matching
    of :func:`diff_t`): the same expression, e.g. the double-pendulum
    crane's third-round constraints (1,800 terms) in 0.5 s instead of 1.8 s."""
    expr = sp.sympify(expr)
    if expr.is_Atom or _symengine() is None or not _se_safe(expr):
        return sp.expand(expr)
    by_name = {s.name: s for s in expr.free_symbols}
    return _from_se(_se.expand(_se.sympify(expr)), by_name, {})


def tidy(expr):
    """Expand and use ``sin^2 = 1 - cos^2``: a cheap canonical form that
    cancels the Pythagorean terms of rotations (``simplify`` costs seconds
    to minutes on the rotary crane)."""
    e = expand(expr)
    pyth = {p: 1 - sp.cos(p.base.args[0]) ** 2 for p in e.atoms(sp.Pow) if p.exp == 2 and isinstance(p.base, sp.sin)}
    return expand(e.xreplace(pyth)) if pyth else e


def trig_normal(expr, lower=sp.sin):
    """``expr`` expanded with every ``lower(x)^k`` (``k >= 2``) written
    through the other of sine and cosine, e.g. ``sin(x)^k`` as
    ``sin(x)^(k mod 2) (1 - cos(x)^2)^(k div 2)``: a polynomial in sines and
    cosines has one such form (at most linear in each ``lower(x)``), so that
    ``cancel`` on it finds the common factors that ``simplify``'s
    trigonometric search would (the rotary crane's projection blocks:
    0.03 s against 1.7 s, the same entries), and factors compare equal."""
    other = sp.cos if lower is sp.sin else sp.sin

    def is_power(x):
        return x.is_Pow and isinstance(x.base, lower) and x.exp.is_Integer and x.exp >= 2

    def rewrite(x):
        arg, k = x.base.args[0], int(x.exp)
        return lower(arg) ** (k % 2) * (1 - other(arg) ** 2) ** (k // 2)

    e = expand(expr)
    return expand(e.replace(is_power, rewrite)) if e.has(lower) else e


def trig_cancel(expr):
    """``expr`` as a factored fraction of :func:`trig_normal` polynomials
    with their common factors cancelled: a cheap ``simplify`` for rational
    functions of coordinates and their sines and cosines."""
    return sp.factor(sp.cancel(trig_normal(expr)))
