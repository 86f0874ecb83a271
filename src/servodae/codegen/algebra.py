"""The algebra of kernel generation: Jacobians, common subexpressions and
printing, in SymEngine (C++) when the expressions allow it, else in SymPy.

:func:`servodae.codegen.kernels.kernel_sources` builds every kernel of a
generated module from the residual ``F`` of a DAE: its Jacobians, the
Newton system of a BDF step, the blocks of the flat form, and for each
kernel one elimination of common subexpressions printed twice, as Python
for Numba and as C.  An :class:`Algebra` is what that construction needs of
a computer algebra system: conversion, substitution of the local names,
differentiation, elimination of common subexpressions and the two printers.

Why two (measured on this 2-core machine, ``bench/README.md``): for the
exact inverse of the double-pendulum crane (14 equations of about 30,000
operations, a 412 kB module) SymPy took 30 s in a slow hour -- its
``cse`` 46 % of it (the search for common argument subsets of sums and
products, ``opt_cse``, most of that), converting SymEngine's derivatives
back 18 %, substituting the local names 12 % and printing 18 % -- and
SymEngine's conversion, derivatives, ``cse`` and the printers below a
fraction of it.  That form is the longest single task of a fresh
``servodae reproduce``.  :class:`SymEngineAlgebra` never converts back:
the expressions stay in SymEngine from the residual to the printed text.

SymEngine has no assumptions and matches symbols by name, and it knows
fewer functions than SymPy; :func:`algebra_for` takes it only when every
symbol name is unique and every function is one its printers know
(:data:`_SE_FUNCTIONS`), and SymPy otherwise (with the printers that
expand small integer powers, as SymPy's own do not).  Either way both
twins of a kernel print the same tree in the same order, so the C and
Numba kernels give the same numbers.

Long expressions are printed as several statements (:meth:`Algebra.statements`):
Python compiles ``a + b + c + ...`` into a left-nested tree and gives up
at about 3,000 levels (``RecursionError: maximum recursion depth exceeded
during compilation``; the double pendulum's maneuver from ``(0, -2)`` to
``(3, -2)`` has sums of 7,000 terms), and its tokenizer at 200 nested
parentheses.  A chain is cut every :data:`MAX_DEPTH` operations into
temporaries that continue the same left fold (``_t0 = a + b``, then
``_t0 + c``): the same operations on the same operands in the same order,
so the numbers are those of the single expression, bit for bit.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Sequence

import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.pycode import PythonCodePrinter

from ..symbolic.jets import _SE_FUNCTIONS as _SE_SYMPY_FUNCTIONS
from ..symbolic.jets import _se_safe, _symengine, jacobian

__all__ = ["Algebra", "SymPyAlgebra", "SymEngineAlgebra", "algebra_for", "NoC", "MAX_DEPTH"]

#: Operations nested in one printed statement at most (a chain of sums or
#: products, parentheses, calls): far below what Python's compiler (3,000
#: levels in 3.11, 1,500 in some 3.12 builds) and its tokenizer (200
#: parentheses) accept, and long enough that the kernels of the catalogue's
#: crane forms print as before.
MAX_DEPTH = 100


class NoC(Exception):
    """An expression the C printer does not know: the module has no C twin."""


class Algebra:
    """What kernel generation needs of a computer algebra system.

    ``convert(exprs)`` takes SymPy expressions into the algebra;
    ``local(mapping)`` returns a function that renames symbols (SymPy
    symbol to SymPy symbol) in the algebra's expressions;
    ``jacobian(exprs, variables)`` a list of rows; ``cse(exprs)`` the pairs
    ``(name, expression)`` in order and the reduced expressions;
    ``python(e)`` and ``c(e)`` the printed expression;
    ``statements(e, spill, c)`` the same as temporaries ``[(name, text),
    ...]`` (named ``spill`` + a number, each to be assigned before the
    next) and the text of ``e``, none with more than :data:`MAX_DEPTH`
    nested operations.  The Python and C statements of one expression
    have the same temporaries.
    """

    zero: object

    def symbol(self, name: str):
        raise NotImplementedError

    def convert(self, exprs: Sequence) -> list:
        raise NotImplementedError

    def local(self, mapping: dict):
        raise NotImplementedError

    def jacobian(self, exprs: Sequence, variables: Sequence) -> list[list]:
        raise NotImplementedError

    def free_names(self, e) -> set[str]:
        raise NotImplementedError

    def cse(self, exprs: list) -> tuple[list[tuple[str, object]], list]:
        raise NotImplementedError

    def python(self, e) -> str:
        raise NotImplementedError

    def c(self, e) -> str:
        raise NotImplementedError

    def statements(self, e, spill: str, c: bool = False) -> tuple[list[tuple[str, str]], str]:
        raise NotImplementedError


# precedence of a printed subexpression: a sum, a product (or a negation), an atom
_ADD, _MUL, _ATOM = 1, 2, 3


def _rational(p: int, q: int) -> tuple[str, int, int]:
    """The fraction ``p/q`` as printed: a float division when both are
    doubles exactly (the quotient then rounds once), else the nearest
    double (``1/H`` of a long harmonic sum would be ``inf/inf``)."""
    if max(abs(p), q) <= 2**53:
        return f"({float(p)!r}/{float(q)!r})", _ATOM, 1
    return f"({float(Fraction(p, q))!r})", _ATOM, 1


# -- SymPy ----------------------------------------------------------------------------------


class _Expanded:
    """Printer mixin: small integer powers as products (LLVM does not do it
    for ``pow`` without fastmath, nor gcc), ``x**-1`` as a division, square
    roots by :attr:`_SQRT`, rationals as float divisions."""

    _SQRT = "math.sqrt"
    #: Where a long sum spills its partial sums (``statements``), or ``None``.
    _temps: list | None = None
    _spill = "_t"

    def _print_Add(self, expr, order=None):
        """A sum as SymPy prints it; with more than :data:`MAX_DEPTH` terms
        while ``statements`` prints, every :data:`MAX_DEPTH` terms the
        partial sum is a temporary that the rest continues."""
        terms = self._as_ordered_terms(expr, order=order)
        if self._temps is None or len(terms) <= MAX_DEPTH:
            return super()._print_Add(expr, order=order)
        prec = sp.printing.precedence.precedence(expr)
        out = ""
        for k, term in enumerate(terms):
            t = self._print(term)
            sign = "+"
            if t.startswith("-") and not term.is_Add:  # as StrPrinter._print_Add
                sign, t = "-", t[1:]
            if sp.printing.precedence.precedence(term) < prec or term.is_Add:
                t = f"({t})"
            if k == 0:
                out = f"-{t}" if sign == "-" else t
                continue
            if k % MAX_DEPTH == 0:
                name = f"{self._spill}{len(self._temps)}"
                self._temps.append((name, out))
                out = name
            out += f" {sign} {t}"
        return out

    def _print_Pow(self, expr, **kw):
        b, e = expr.as_base_exp()
        if e.is_Integer and 1 < abs(int(e)) <= 6:
            base = self.parenthesize(b, sp.printing.precedence.PRECEDENCE["Mul"] + 1)
            prod = "*".join([base] * abs(int(e)))
            return f"({prod})" if e > 0 else f"(1.0/({prod}))"
        if e == -1:
            return f"(1.0/{self.parenthesize(b, sp.printing.precedence.PRECEDENCE['Mul'] + 1)})"
        if e == sp.Rational(1, 2):
            return f"{self._SQRT}({self._print(b)})"
        return super()._print_Pow(expr, **kw)

    def _print_Rational(self, expr):
        return _rational(int(expr.p), int(expr.q))[0]


class _Printer(_Expanded, PythonCodePrinter):
    """The Python (Numba) kernels' printer."""


class _CPrinter(_Expanded, C99CodePrinter):
    """The C twin's printer: the same expansions as :class:`_Printer`, and
    numbers printed as doubles that round-trip."""

    _SQRT = "sqrt"

    def _print_Integer(self, expr):
        return f"{float(expr)!r}" if abs(int(expr)) < 2**53 else super()._print_Integer(expr)

    def _print_Float(self, expr):
        return repr(float(expr))


class SymPyAlgebra(Algebra):
    """Kernel generation in SymPy (any expression SymPy can print)."""

    zero = sp.S.Zero

    def __init__(self):
        # order="none": the terms of a sum in SymPy's canonical order (deterministic)
        # instead of sorted for reading: sorting took 40 % of the printing of the
        # double pendulum's exact form (kernel_sources 25 s -> 16.6 s, bench/README.md)
        self._py = _Printer({"fully_qualified_modules": True, "order": "none"})
        self._c = _CPrinter({"order": "none"})

    def symbol(self, name: str):
        return sp.Symbol(name, real=True)

    def convert(self, exprs):
        return [sp.sympify(e) for e in exprs]

    def local(self, mapping):
        return lambda e: sp.sympify(e).xreplace(mapping)

    def jacobian(self, exprs, variables):
        J = jacobian(list(exprs), list(variables))
        return [[J[i, j] for j in range(J.cols)] for i in range(J.rows)]

    def free_names(self, e):
        return {s.name for s in sp.sympify(e).free_symbols}

    def cse(self, exprs):
        reps, red = sp.cse(exprs, symbols=sp.numbered_symbols("_c")) if exprs else ([], [])
        return [(str(s), e) for s, e in reps], list(red)

    def python(self, e):
        return self._py.doprint(e)

    def c(self, e):
        text = self._c.doprint(e)
        if self._c._not_supported:
            raise NoC(", ".join(sorted(map(str, self._c._not_supported)))[:200])
        return text

    def statements(self, e, spill, c=False):
        printer = self._c if c else self._py
        printer._temps, printer._spill = [], spill
        try:
            text = self.c(e) if c else self.python(e)
            return printer._temps, text
        finally:
            printer._temps = None


# -- SymEngine ------------------------------------------------------------------------------

#: SymEngine functions by name: (Python, C) of the printed call.
_SE_FUNCTIONS = {
    "sin": ("math.sin", "sin"),
    "cos": ("math.cos", "cos"),
    "tan": ("math.tan", "tan"),
    "exp": ("math.exp", "exp"),
    "log": ("math.log", "log"),
}


def _negative(x) -> bool:
    """Whether ``x`` is a negative real number."""
    if not x.is_Number:
        return False
    try:
        return float(x) < 0.0
    except (TypeError, ValueError):  # complex
        return False


def _negative_rational(x) -> bool:
    """Whether ``x`` is a negative integer or fraction (an exponent that
    puts its power in a denominator)."""
    return x.is_Rational and float(x) < 0.0


class _SEPrinter:
    """Prints a SymEngine expression as Python (``c=False``) or C: the same
    operations in the same order in both, numbers as doubles that
    round-trip, small integer powers as products, ``x**-n`` and ``x**-1/2``
    in a denominator, square roots by ``sqrt``.

    Each printed piece is ``(text, precedence, depth)``, ``depth`` the
    operations nested in it (counted from the tree, not the text, so that
    the Python and the C printer cut at the same places).  With ``temps``
    (a list), a piece that would nest more than :data:`MAX_DEPTH`
    operations is cut: the deeper operand is appended to ``temps`` as
    ``(name, text)`` and the piece goes on with its name."""

    def __init__(self, se, c: bool, names: dict[str, str], temps: list | None = None, spill: str = "_t"):
        self.se = se
        self.c = c
        self.names = names  # symbol renames (common subexpressions)
        self.sqrt = "sqrt" if c else "math.sqrt"
        self.pow = "pow" if c else "math.pow"
        self.temps = temps
        self.spill = spill

    def doprint(self, e) -> str:
        return self._p(e)[0]

    def _cut(self, t: tuple[str, int, int]) -> tuple[str, int, int]:
        """``t`` as a temporary (depth 0), when temporaries are kept."""
        if self.temps is None:
            return t
        name = f"{self.spill}{len(self.temps)}"
        self.temps.append((name, t[0]))
        return name, _ATOM, 0

    def _fit(self, left, right):
        """``left`` and ``right`` cut until an operation on both nests at
        most :data:`MAX_DEPTH` operations: the deeper one first."""
        while self.temps is not None and max(left[2], right[2]) + 1 > MAX_DEPTH:
            if left[2] >= right[2]:
                left = self._cut(left)
            else:
                right = self._cut(right)
        return left, right

    def _number(self, e) -> tuple[str, int, int]:
        if e.is_Integer:
            v = int(e)
            text = repr(float(v)) if abs(v) < 2**53 else f"{v}.0"
        elif e.is_Rational:
            return _rational(int(e.p), int(e.q))
        else:
            v = complex(e)
            if v.imag != 0.0:
                raise ValueError(f"complex number {e} in a kernel")
            text = repr(float(v.real))
        return (text, _ATOM, 0) if not text.startswith("-") else (text, _MUL, 1)

    def _p(self, e) -> tuple[str, int, int]:
        if e.is_Symbol:
            name = e.name
            return self.names.get(name, name), _ATOM, 0
        if e.is_Number or e.is_number:
            return self._number(e)
        if e.is_Add:
            return self._add(e)
        if e.is_Mul:
            return self._mul(e)
        if e.is_Pow:
            return self._pow(e)
        if e.is_Function:
            name = type(e).__name__
            if name not in _SE_FUNCTIONS:
                raise ValueError(f"no printer for the function {name}")
            fn = _SE_FUNCTIONS[name][1 if self.c else 0]
            return self._call(fn, [self._p(a) for a in e.args])
        raise ValueError(f"no printer for {type(e).__name__}: {e}")

    def _call(self, fn: str, args: list) -> tuple[str, int, int]:
        # a call and its attribute (math.sin) nest two operations
        args = [a if a[2] + 2 <= MAX_DEPTH else self._cut(a) for a in args]
        return f"{fn}({', '.join(a[0] for a in args)})", _ATOM, 2 + max(a[2] for a in args)

    @staticmethod
    def _factor(t: tuple[str, int, int]) -> tuple[str, int, int]:
        """``t`` as a factor of a product: an atom, or in parentheses."""
        return t if t[1] == _ATOM else (f"({t[0]})", _ATOM, t[2])

    def _chain(self, first, rest: list[tuple[str, tuple]], prec: int) -> tuple[str, int, int]:
        """The left fold ``first op1 rest1 op2 rest2 ...``, cut where it
        nests too deep (``_t0 = first op1 rest1``, then ``_t0 op2 rest2``)."""
        acc = first
        for op, t in rest:
            acc, t = self._fit(acc, t)
            acc = (f"{acc[0]}{op}{t[0]}", prec, max(acc[2], t[2]) + 1)
        return acc

    def _add(self, e) -> tuple[str, int, int]:
        first, rest = None, []
        for term in e.args:
            neg, mag = self._split_sign(term)
            t = self._p(mag)
            if neg and t[1] == _ADD:
                t = self._factor(t)
            if first is None:
                first = (f"-{t[0]}", _ADD, t[2] + 1) if neg else (t[0], _ADD, t[2])
            else:
                rest.append((" - " if neg else " + ", t))
        return self._chain(first, rest, _ADD)

    def _split_sign(self, term):
        """``(True, -term)`` when ``term`` prints with a leading minus (a
        negative number, or a product with a negative coefficient), else
        ``(False, term)``."""
        if _negative(term):
            return True, -term
        if term.is_Mul and _negative(term.args[0]):
            c, rest = term.args[0], term.args[1:]
            if c == -1:
                return True, rest[0] if len(rest) == 1 else self.se.Mul(*rest)
            return True, self.se.Mul(-c, *rest)
        return False, term

    def _mul(self, e) -> tuple[str, int, int]:
        args = list(e.args)
        sign = ""
        if args[0].is_Number and args[0] == -1:
            sign, args = "-", args[1:]
        num, den = [], []
        for a in args:
            if a.is_Pow and _negative_rational(a.args[1]):
                den.append(self._factor(self._pow_parts(a.args[0], -a.args[1])))
            else:
                num.append(self._factor(self._p(a)))
        if not num:
            num = [("1.0", _ATOM, 0)]
        # the sign belongs to the first factor: -a*b is (-a)*b in Python and C
        first = (sign + num[0][0], _MUL, num[0][2] + 1) if sign else num[0]
        out = self._chain(first, [("*", t) for t in num[1:]], _MUL)
        if den:
            d = den[0] if len(den) == 1 else self._factor(self._chain(den[0], [("*", t) for t in den[1:]], _MUL))
            out = self._chain(out, [("/", d)], _MUL)
        return out

    def _pow_parts(self, b, n) -> tuple[str, int, int]:
        """``b**n`` for a positive exponent ``n`` (a SymEngine number)."""
        if n.is_Integer and int(n) == 1:
            return self._p(b)
        if n.is_Integer and int(n) <= 6:
            base = self._factor(self._p(b))
            return self._factor(self._chain(base, [("*", base)] * (int(n) - 1), _MUL))
        if n.is_Rational and not n.is_Integer and n.p == 1 and n.q == 2:
            return self._call(self.sqrt, [self._p(b)])
        return self._call(self.pow, [self._p(b), self._p(n)])

    def _pow(self, e) -> tuple[str, int, int]:
        b, n = e.args
        if _negative_rational(n):
            return self._chain(("1.0", _ATOM, 0), [("/", self._factor(self._pow_parts(b, -n)))], _MUL)
        if n.is_Number:
            return self._pow_parts(b, n)
        return self._call(self.pow, [self._p(b), self._p(n)])


class SymEngineAlgebra(Algebra):
    """Kernel generation in SymEngine: the expressions are converted once
    and never converted back (symbols matched by name)."""

    def __init__(self, se):
        self.se = se
        self.zero = se.Integer(0)
        # SymEngine names the common subexpressions x0, x1, ...; printed as
        # _c0, _c1, ... (renamed while printing: renaming the trees would
        # reorder their sums and products, and the arithmetic with them)
        self._names: dict[str, str] = {}

    def symbol(self, name: str):
        return self.se.Symbol(name)

    def convert(self, exprs):
        return [self.se.sympify(e) for e in exprs]

    def local(self, mapping):
        se = self.se
        m = {se.Symbol(a.name): se.Symbol(b.name) for a, b in mapping.items()}
        return lambda e: (e if isinstance(e, se.Basic) else se.sympify(e)).xreplace(m)

    def jacobian(self, exprs, variables):
        V = [self.se.Symbol(v.name) if isinstance(v, sp.Basic) else v for v in variables]
        return [[e.diff(v) for v in V] for e in exprs]

    def free_names(self, e):
        return {s.name for s in e.free_symbols}

    def cse(self, exprs):
        if not exprs:
            return [], []
        reps, red = self.se.cse(list(exprs))
        self._names = {s.name: f"_c{k}" for k, (s, _) in enumerate(reps)}
        return [(self._names[s.name], e) for s, e in reps], list(red)

    def python(self, e):
        return _SEPrinter(self.se, False, self._names).doprint(e)

    def c(self, e):
        return _SEPrinter(self.se, True, self._names).doprint(e)

    def statements(self, e, spill, c=False):
        temps: list = []
        return temps, _SEPrinter(self.se, c, self._names, temps, spill).doprint(e)


_SE_NODES = (sp.Add, sp.Mul, sp.Pow, sp.Symbol, sp.Integer, sp.Rational, sp.Float, sp.NumberSymbol)
assert {f.__name__ for f in _SE_SYMPY_FUNCTIONS} == set(_SE_FUNCTIONS)


def _se_printable(e: sp.Expr) -> bool:
    """Whether every node of ``e`` is one the SymEngine printers know: sums,
    products, powers, symbols, finite numbers and the functions of
    :data:`_SE_FUNCTIONS` (no ``Abs``, ``Max``, ``Piecewise``, relations
    or infinities)."""
    for node in sp.preorder_traversal(e):
        if isinstance(node, _SE_SYMPY_FUNCTIONS):
            continue
        if not isinstance(node, _SE_NODES) or (node.is_Number and not node.is_finite):
            return False
    return _se_safe(e)


def algebra_for(exprs: Sequence, extra_symbols: Sequence = ()) -> Algebra:
    """:class:`SymEngineAlgebra` when SymEngine is installed, every function
    in ``exprs`` is one it prints and no two of their symbols (and
    ``extra_symbols``) share a name; else :class:`SymPyAlgebra`."""
    se = _symengine()
    if se is None:  # pragma: no cover - SymEngine is a dependency
        return SymPyAlgebra()
    exprs = [sp.sympify(e) for e in exprs]
    if not all(_se_printable(e) for e in exprs):
        return SymPyAlgebra()
    by_name: dict = {}
    for s in set().union(*(e.free_symbols for e in exprs)) | set(extra_symbols) if exprs else set(extra_symbols):
        if not isinstance(s, sp.Symbol) or by_name.setdefault(s.name, s) != s:
            return SymPyAlgebra()
    return SymEngineAlgebra(se)
