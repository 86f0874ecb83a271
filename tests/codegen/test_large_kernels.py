"""Large kernels compile (issue 22, item 9).

``servodae solve double_pendulum --from 0,-2 --to 3,-2`` stopped with
``RecursionError: maximum recursion depth exceeded during compilation``:
the generated module had sums of 7,000 terms in one statement, which
Python compiles into a tree 7,000 levels deep.  The printers now cut a
chain every :data:`~servodae.codegen.algebra.MAX_DEPTH` operations into
temporaries that continue the same left fold, so the numbers are those of
the single expression bit for bit.

A synthetic DAE of that size goes through :func:`compile_dae` (SymEngine,
the C twin and the Python module), and its kernels are checked against
SymPy's evaluation at random points.
"""

from __future__ import annotations

import ast
import math

import numpy as np
import pytest
import sympy as sp

from servodae import DAE, Equation, derivative, symbol
from servodae.codegen import algebra, kernels

se = pytest.importorskip("symengine")

#: Terms of the long sums: more than Python's compiler takes in one chain (about 3,000).
TERMS = 4000

x, u, g, p = symbol("x"), symbol("u"), symbol("g"), symbol("p")


def _long_dae() -> tuple[DAE, sp.Expr]:
    """``x'' = u``, ``0 = x - g + S(g, p)`` with ``S`` a sum of
    :data:`TERMS` different terms, in the residual and in the Newton
    system of a BDF step."""
    S = sp.Add(*[(g + k * p) * g**k / k for k in range(1, TERMS + 1)])
    dae = DAE(
        "long sums",
        (x,),
        (u,),
        [Equation("(a)", derivative(x, 2) - u), Equation("(b)", x - g + S)],
        3,
        roles={u: "control"},
        inputs=(g,),
        params=(p,),
    )
    return dae, S


def _depth(node: ast.AST) -> int:
    """The nesting of expression nodes under ``node`` (iteratively: the
    tree of an uncut chain is too deep for recursion)."""
    best, todo = 0, [(node, 0)]
    while todo:
        n, d = todo.pop()
        d += isinstance(n, ast.expr)
        best = max(best, d)
        todo += [(c, d) for c in ast.iter_child_nodes(n)]
    return best


def test_a_kernel_of_sums_longer_than_python_compiles_and_matches_sympy(tmp_path, monkeypatch):
    monkeypatch.setenv("SERVODAE_CACHE", str(tmp_path))
    dae, S = _long_dae()
    k = kernels.compile_dae(dae)  # RecursionError during compilation before
    src = k.path.read_text()
    assert _depth(ast.parse(src)) <= algebra.MAX_DEPTH + 10
    plain: dict = {}  # the Numba twin's source run as Python
    exec(src.replace("from servodae.codegen.lazyjit import njit", "njit = lambda *a, **k: (lambda f: f)"), plain)

    rng = np.random.default_rng(22)
    for xv, xd, uv, gv, pv in rng.uniform(-0.9, 0.9, (2, 5)):
        want = float((x - g + S).xreplace({x: sp.Float(xv, 30), g: sp.Float(gv, 30), p: sp.Float(pv, 30)}).evalf(20))
        y, yp, gam, par = np.array([xv, xd, uv]), np.array([xd, uv]), np.array([gv]), np.array([pv])
        r, Jy, Jyp = np.zeros(3), np.zeros((3, 3)), np.zeros((3, 2))
        k.module._resjac(y, yp, gam, par, r, Jy, Jyp)  # the C twin (or Numba without a compiler)
        assert r[2] == pytest.approx(want, abs=TERMS * 1e-15), k.module._KERNELS
        assert Jy[2].tolist() == [1.0, 0.0, 0.0]
        r1, J1, J1p = np.zeros(3), np.zeros(9), np.zeros(6)
        plain["_resjac_p"](y, yp, gam, par, r1, J1, J1p)
        assert r1.tolist() == r.tolist()  # Python and C: the same operations, bit for bit
        # the Newton system of a BDF step: d = -F on the algebraic row
        r2, A, d = np.zeros(3), np.zeros(2 * 3), np.zeros(2)
        plain["_newton_p"](y, yp, gam, par, 7.0, r2, A, d)
        assert d[1] == -r[2] and A[3] == 1.0


def _python(temps, text) -> float:
    ns = {"math": math, "x": 0.7, "y": 1.9, "z": 0.35}
    for name, value in temps:
        ns[name] = eval(value, ns)
    return eval(text, ns)


# sums, products, denominators and powers long enough to be cut, short
# enough that Python still compiles the uncut expression to compare with
X, Y, Z = sp.symbols("x y z", real=True)
LONG = {
    "sum": sp.Add(*[sp.sin(k * X) / k - Y**2 * Z / (k + 2) for k in range(1, 400)]),
    "product": sp.Mul(*[(1 + X * Y / k) for k in range(1, 300)]) / sp.Mul(*[(1 + Z / k) for k in range(1, 250)]),
    "nested": sp.Mul(*[sp.Add(*[sp.cos(k * X + j * Y) for j in range(150)]) for k in range(1, 4)]) - sp.sqrt(
        sp.Add(*[X**j * Z for j in range(1, 200)])
    ),
}


@pytest.mark.parametrize("case", list(LONG))
@pytest.mark.parametrize("which", ["symengine", "sympy"])
def test_cut_statements_compute_the_uncut_expression_bit_for_bit(case, which):
    alg = algebra.SymEngineAlgebra(se) if which == "symengine" else algebra.SymPyAlgebra()
    (E,) = alg.convert([LONG[case]])
    temps, text = alg.statements(E, "_t")
    if which == "symengine" or case != "product":  # SymPy's printer cuts sums only
        assert temps, "nothing was cut"
    # SymPy's printers cut the sums (the terms of a sum nested in a product add up)
    bound = algebra.MAX_DEPTH + 4 if which == "symengine" else 2 * algebra.MAX_DEPTH
    if which == "symengine" or case != "product":
        for _, v in temps + [(None, text)]:
            assert _depth(ast.parse(v, mode="eval")) <= bound, v[:200]
    whole = eval(alg.python(E), {"math": math, "x": 0.7, "y": 1.9, "z": 0.35})
    assert _python(temps, text) == whole
    assert whole == pytest.approx(float(LONG[case].evalf(30, subs={X: 0.7, Y: 1.9, Z: 0.35})), rel=1e-10)


def test_the_c_statements_are_cut_where_the_python_ones_are():
    alg = algebra.SymEngineAlgebra(se)
    (E,) = alg.convert([LONG["nested"]])
    py, c = alg.statements(E, "_t"), alg.statements(E, "_t", c=True)
    assert [n for n, _ in py[0]] == [n for n, _ in c[0]]
    assert len(py[0]) == len(c[0]) > 0
