"""Compiled kernels generated from a symbolic DAE.

Backend choice (measured, see ``bench/README.md``): Numba.  The generated
module holds the residual and its two Jacobians with common subexpressions
eliminated (``sympy.cse``) *and* the time loops of ``loops.py``, so Numba
inlines the kernels into the loops and a whole fixed-step integration runs
as one compiled call.  Against CasADi's JIT the same Newton iteration was as
fast or faster per step (the kernels are a few hundred flops and the
hand-written elimination avoids LAPACK call overhead), and Numba's on-disk
cache makes a second process start in well under a second, while generated C
would need a compiler round trip per model plus hand-written loops in C.

Layout of a step's unknowns ``y = (q, q_dot, z)`` with ``ND = 2 len(q)``
differential components, derivatives ``yp = (q', q_dot')``, the reference
jets ``gam = (gamma, gamma', ..., gamma'''')`` and the parameter vector
``par`` (sorted by name).  Kernels:

* ``_resjac(y, yp, gam, par, r, Jy, Jyp)`` -- ``F``, ``dF/dy``, ``dF/dyp``;
* ``_adm(y, gam, par, v)`` -- first violated admissibility condition or -1
  (``v`` a work array of length ``NCOND``, allocated once per loop);
* ``_outputs(y, gam, par, o)`` -- derived quantities.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from ..io import write_text
from ..symbolic import DAE
from ..symbolic import derivative, order_of, symbol

__all__ = ["Kernels", "compile_dae", "cache_dir"]

_VERSION = "1"


class _Printer(PythonCodePrinter):
    """Python printer that expands small integer powers into products
    (LLVM does not do it for ``pow`` without fastmath)."""

    def _print_Pow(self, expr, rational=False):
        b, e = expr.as_base_exp()
        if e.is_Integer and 1 < abs(int(e)) <= 6:
            base = self.parenthesize(b, sp.printing.precedence.PRECEDENCE["Mul"] + 1)
            prod = "*".join([base] * abs(int(e)))
            return f"({prod})" if e > 0 else f"(1.0/({prod}))"
        if e == -1:
            return f"(1.0/{self.parenthesize(b, sp.printing.precedence.PRECEDENCE['Mul'] + 1)})"
        if e == sp.Rational(1, 2):
            return f"math.sqrt({self._print(b)})"
        return super()._print_Pow(expr, rational=rational)

    def _print_Rational(self, expr):
        return f"({float(expr.p)}/{float(expr.q)})"


def cache_dir() -> Path:
    """Where generated kernels live: ``$SERVODAE_CACHE`` or ``~/.cache/servodae``."""
    d = Path(os.environ.get("SERVODAE_CACHE", Path.home() / ".cache" / "servodae"))
    d.mkdir(parents=True, exist_ok=True)
    return d


def _function(
    name: str, args: Sequence[str], unpack: list[str], targets: list[tuple[str, sp.Expr]], ret: str | None = None, inline: bool = False
) -> str:
    printer = _Printer({"fully_qualified_modules": True})
    exprs = [e for _, e in targets]
    reps, red = sp.cse(exprs, symbols=sp.numbered_symbols("_c")) if exprs else ([], [])
    deco = "@njit(cache=True, error_model='numpy', inline='always')" if inline else "@njit(cache=True, error_model='numpy')"
    lines = [deco, f"def {name}({', '.join(args)}):"]
    lines += [f"    {u}" for u in unpack]
    for s, e in reps:
        lines.append(f"    {s} = {printer.doprint(e)}")
    for (tgt, _), e in zip(targets, red):
        lines.append(f"    {tgt} = {printer.doprint(e)}")
    lines.append(f"    return {ret}" if ret else "    return 0")
    return "\n".join(lines)


@dataclass
class Kernels:
    """Compiled kernels and loops of one DAE (see module docstring)."""

    module: object
    n: int
    nd: int
    output_names: tuple
    condition_names: tuple
    path: Path
    key: str = ""


def _local_names(syms: Sequence[sp.Symbol], prefix: str, array: str) -> tuple[dict, list[str]]:
    sub, unpack = {}, []
    for i, s in enumerate(syms):
        loc = sp.Symbol(f"{prefix}{i}", real=True)
        sub[s] = loc
        unpack.append(f"{loc} = {array}[{i}]")
    return sub, unpack


def kernel_source(dae: DAE, outputs: Sequence[tuple[str, sp.Expr]], conditions: Sequence[sp.Expr]) -> str:
    """Source text of the generated module for ``dae``."""
    nq = len(dae.q)
    y = list(dae.variables)
    qp = [symbol(f"_qp_{s.name}") for s in dae.q]
    yp = qp + list(dae.a_)
    F = [qp[i] - derivative(s) for i, s in enumerate(dae.q)] + [e.expr for e in dae.equations]
    Fm = sp.Matrix(F)
    Jy = Fm.jacobian(sp.Matrix(y)) if y else sp.zeros(len(F), 0)
    Jyp = Fm.jacobian(sp.Matrix(yp)) if yp else sp.zeros(len(F), 0)
    subs = {}
    unpack = []
    for syms, pre, arr in ((y, "_y", "y"), (yp, "_yp", "yp"), (dae.input_symbols, "_g", "gam"), (dae.param_symbols, "_p", "par")):
        s, u = _local_names(syms, pre, arr)
        subs.update(s)
        unpack += u
    used = set().union(*(sp.sympify(e).free_symbols for e in F + list(Jy) + list(Jyp))) if F else set()
    unknown = used - set(subs)
    if unknown:
        raise ValueError(f"{dae.name}: symbols {sorted(map(str, unknown))} are not variables, references or parameters")

    def loc(e):
        return sp.sympify(e).xreplace(subs)

    targets = [(f"r[{i}]", loc(e)) for i, e in enumerate(F)]
    targets += [(f"Jy[{i}, {j}]", loc(Jy[i, j])) for i in range(Jy.rows) for j in range(Jy.cols) if Jy[i, j] != 0]
    targets += [(f"Jyp[{i}, {j}]", loc(Jyp[i, j])) for i in range(Jyp.rows) for j in range(Jyp.cols) if Jyp[i, j] != 0]
    # Jyp is stored with ND = 2 nq columns (q', q_dot'), the same as yp.
    parts = [
        "# generated by servodae from " + dae.name.replace("\n", " "),
        "import math",
        "import numpy as np",
        "from numba import njit",
        f"N = {len(y)}",
        f"ND = {2 * nq}",
        f"NCOND = {max(len(conditions), 1)}",
        f"HPOW = np.array({newton_powers(dae)!r})",
        _function("_resjac", ["y", "yp", "gam", "par", "r", "Jy", "Jyp"], unpack, targets),
    ]
    cond_lines = []
    for k, c in enumerate(conditions):
        cond_lines.append((f"_v{k}", loc(c)))
    adm = _function("_adm_values", ["y", "gam", "par", "v"], unpack_for(unpack, ("y", "gam", "par")), [(f"v[{k}]", e) for k, (_, e) in enumerate(cond_lines)])
    parts.append(adm)
    parts.append(
        "\n".join(
            [
                "@njit(cache=True, error_model='numpy')",
                "def _adm(y, gam, par, v):",
                "    _adm_values(y, gam, par, v)",
                f"    for k in range({len(conditions)}):",
                "        if not v[k] > 0.0:",
                "            return k",
                "    return -1",
            ]
        )
    )
    parts.append(_function("_outputs", ["y", "gam", "par", "o"], unpack_for(unpack, ("y", "gam", "par")), [(f"o[{k}]", loc(e)) for k, (_, e) in enumerate(outputs)]))
    parts.append(
        "\n".join(
            [
                "@njit(cache=True, error_model='numpy')",
                "def adm_values_run(Y, gam, par, V):",
                "    for n in range(Y.shape[0]):",
                "        _adm_values(Y[n], gam[n], par, V[n])",
            ]
        )
    )
    parts.append(_block_source(dae, y, F, loc, unpack_for(unpack, ("y", "gam", "par"))))
    loops = (Path(__file__).parent / "loops.py").read_text()
    parts.append(loops.split('"""', 2)[2])  # drop the template's docstring
    return "\n\n\n".join(parts) + "\n"


def block_triangular(dae: DAE) -> list[tuple[list[int], list[int]]] | None:
    """Block lower-triangular structure of a purely algebraic DAE.

    The label groups of the flat form (13) are solved one after another:
    (13b) ``h_bar(t, p) = 0`` for ``p`` (nonlinear), then (13c) for
    ``p_hat``, (13d) for ``p_tilde`` and (13a) for ``u`` (each linear in its
    unknowns).  Returns ``[(rows, cols), ...]`` in solution order, or
    ``None`` when the equations have no such structure.
    """
    if dae.q:
        return None
    var_index = {s: i for i, s in enumerate(dae.z)}
    groups: dict[str, list[int]] = {}
    for i, e in enumerate(dae.equations):
        groups.setdefault(e.label, []).append(i)
    incid = {lab: {var_index[v] for i in rows for v in dae.equations[i].expr.free_symbols if v in var_index} for lab, rows in groups.items()}
    done: set[int] = set()
    blocks = []
    todo = dict(groups)
    while todo:
        for lab, rows in todo.items():
            new = incid[lab] - done
            if len(new) == len(rows):
                blocks.append((rows, sorted(new)))
                done |= new
                del todo[lab]
                break
        else:
            return None
    return blocks


def _block_source(dae: DAE, y, F, loc, unpack) -> str:
    """Kernels ``_blk(k, y, gam, par, r, J)`` (residual rows of block ``k``
    and their Jacobian in the block's unknowns) and the block tables used by
    ``block_run``; an empty table when the DAE has no block structure."""
    blocks = block_triangular(dae) or []
    lines = [f"NBLK = {len(blocks)}"]
    size = max([len(r) for r, _ in blocks] + [1])
    lines.append(f"BLK_SIZE = {size}")
    rows = np.full((max(len(blocks), 1), size), -1, dtype=int)
    cols = np.full((max(len(blocks), 1), size), -1, dtype=int)
    linear = []
    funcs = []
    for k, (rr, cc) in enumerate(blocks):
        rows[k, : len(rr)] = rr
        cols[k, : len(cc)] = cc
        R = sp.Matrix([F[i] for i in rr])
        J = R.jacobian(sp.Matrix([y[j] for j in cc]))
        linear.append(not (J.free_symbols & {y[j] for j in cc}))
        tg = [(f"r[{a}]", loc(R[a])) for a in range(R.rows)]
        tg += [(f"J[{a}, {b}]", loc(J[a, b])) for a in range(J.rows) for b in range(J.cols) if J[a, b] != 0]
        # inlined: a call per block per point otherwise costs more than the block
        funcs.append(_function(f"_blk{k}", ["y", "gam", "par", "r", "J"], unpack, tg, inline=True))
    lines.append(f"BLK_ROWS = np.array({rows.tolist()!r}, dtype=np.int64)")
    lines.append(f"BLK_COLS = np.array({cols.tolist()!r}, dtype=np.int64)")
    lines.append(f"BLK_LINEAR = np.array({[bool(v) for v in linear] or [False]!r})")
    disp = ["@njit(cache=True, error_model='numpy', inline='always')", "def _blk(k, y, gam, par, r, J):"]
    for k in range(len(blocks)):
        disp.append(f"    {'if' if k == 0 else 'elif'} k == {k}:")
        disp.append(f"        _blk{k}(y, gam, par, r, J)")
    disp.append("    return 0")
    return "\n".join(lines) + "\n\n\n" + "\n\n\n".join(funcs + ["\n".join(disp)])


def newton_powers(dae: DAE) -> list[float]:
    """Per step unknown, the power of ``h`` by which its round-off error
    grows in a step of the index-``k`` DAE: 0 for positions, 1 for
    velocities and their dummies, 2 for accelerations and multipliers,
    ``k - 1`` for the controls.  The loops scale the Newton increments by
    ``h**HPOW`` before the convergence test (as RADAU5 scales the error of
    index-2 and index-3 components; Hairer & Wanner II, Sect. VII.8), so
    the test never asks for digits that double precision does not have:
    the controls of (26) carry ~400 eps / h^2 of round-off (measured)."""
    out = [0.0] * len(dae.q) + [1.0] * len(dae.q)
    for s in dae.z:
        role = dae.roles.get(s)
        if role == "coordinate":
            out.append(0.0)
        elif role == "dummy":
            out.append(float(order_of(dae.meaning(s))))
        elif role == "multiplier":
            out.append(float(min(2, dae.index - 1)))
        else:
            out.append(float(max(dae.index - 1, 0)))
    return out


def unpack_for(unpack: list[str], arrays: tuple[str, ...]) -> list[str]:
    return [u for u in unpack if u.split("=")[1].strip().split("[")[0] in arrays]


_LOADED: dict[str, Kernels] = {}


def compile_dae(dae: DAE, outputs: Sequence[tuple[str, sp.Expr]] = (), conditions: Sequence[tuple[str, sp.Expr]] = ()) -> Kernels:
    """Generate (or load from the disk cache) the compiled kernels of ``dae``.

    The cache key hashes the printed equations, variable order, outputs,
    conditions and the loop template, so a changed model never picks up
    stale code.
    """
    cond_exprs = [e for _, e in conditions]
    key_src = "\n".join(
        [
            _VERSION,
            dae.name,
            repr([s.name for s in dae.variables]),
            repr([sp.srepr(e.expr) for e in dae.equations]),
            repr([(n, sp.srepr(e)) for n, e in outputs]),
            repr([sp.srepr(e) for e in cond_exprs]),
            repr([s.name for s in dae.input_symbols]),
            repr([s.name for s in dae.param_symbols]),
            (Path(__file__).parent / "loops.py").read_text(),
            Path(__file__).read_text(),
        ]
    )
    key = hashlib.sha256(key_src.encode()).hexdigest()[:20]
    if key in _LOADED:
        return _LOADED[key]
    path = cache_dir() / f"k_{key}.py"
    if not path.exists():
        write_text(path, kernel_source(dae, outputs, cond_exprs))
    return load_kernels(key, [n for n, _ in outputs], [n for n, _ in conditions])


def load_kernels(key: str, output_names, condition_names) -> Kernels:
    """Import the generated module ``k_<key>.py`` from the cache."""
    if key in _LOADED:
        return _LOADED[key]
    path = cache_dir() / f"k_{key}.py"
    if not path.exists():
        raise OSError(f"kernel module {path} is missing")
    modname = f"servodae_kernels_{key}"
    spec = importlib.util.spec_from_file_location(modname, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[modname] = mod
    spec.loader.exec_module(mod)
    k = Kernels(mod, mod.N, mod.ND, tuple(output_names), tuple(condition_names), path, key)
    _LOADED[key] = k
    return k
