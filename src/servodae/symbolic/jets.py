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

from collections.abc import Iterable

import sympy as sp

__all__ = ["symbol", "derivative", "base_of", "order_of", "diff_t", "jet_symbols", "tidy"]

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


def base_of(sym: sp.Symbol) -> sp.Symbol:
    return _REGISTRY.get(sym, (sym, 0))[0]


def order_of(sym: sp.Symbol) -> int:
    return _REGISTRY.get(sym, (sym, 0))[1]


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
    out = sp.S.Zero
    for s in expr.free_symbols:
        if base_of(s) in bases:
            out += sp.diff(expr, s) * derivative(s, 1)
    return out


def tidy(expr):
    """Expand and use ``sin^2 = 1 - cos^2``: a cheap canonical form that
    cancels the Pythagorean terms of rotations (``simplify`` costs seconds
    to minutes on the rotary crane)."""
    e = sp.expand(expr)
    pyth = {p: 1 - sp.cos(p.base.args[0]) ** 2 for p in e.atoms(sp.Pow) if p.exp == 2 and isinstance(p.base, sp.sin)}
    return sp.expand(e.xreplace(pyth)) if pyth else e
