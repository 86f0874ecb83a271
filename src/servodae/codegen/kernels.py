"""Compiled kernels generated from a symbolic DAE.

Backend choice (measured, see ``bench/README.md``): generated C for the
kernels, compiled by the system's C compiler into a shared library, with
Numba functions of the same code as the fallback; the time loops in C
(:mod:`.runtime`) with the C kernels, in Numba (:mod:`.loops`) with the
Numba kernels.  The generated module holds the residual and its two Jacobians, the
BDF Newton system and the admissibility conditions and outputs, with common
subexpressions eliminated (``sympy.cse``) once, as Numba functions on data
pointers and as their C twin (``C_SOURCE``, built into ``k_<key>.so``
beside the module).  With the C twin an empty cache costs a compiler run
per model (0.05-0.2 s for a crane's form) instead of Numba's typing and
lowering (about 1 s a function, 20 s for the double pendulum's exact
form), a cached one a ``dlopen`` instead of a Numba cache load per
function, and the results are the same bit for bit on the rotary crane's
``servodae solve`` (both IEEE, no fast-math, the same expressions in the
same order).  The time loops are not in it: they live in one library
(``runtime.c``, :mod:`.runtime`) and its Numba twin (:mod:`.loops`), each
compiled once per machine, and take a model's kernels as function pointers
(Numba's as first-class functions of the same type); with the C kernels and
the C loops a process never imports Numba, the module's Numba functions
being deferred (:mod:`.lazyjit`)
(:func:`generic_loops`, :func:`loop`; each generated module gets
``bdf_run``, ``radau_run``, ``block_run``, ``outputs_run`` and
``adm_values_run`` with its kernels bound, and ``_resjac``, ``_outputs``,
``_adm_values``, ``_adm`` on arrays for Python callers).

Why this design, by measurement (2 shared cores, ``bench/README.md``):

* Before, the loops' source was appended to every generated module so that
  Numba inlined the kernels; it then compiled the loops again for every
  model and form, about 1.3 s each.  Shared, they are compiled once.
* Through a first-class function, array arguments cost 23 ns a call (seven
  arrays); data pointers 2.6 ns (``bench/first_class.py``).  Assembling the Newton matrix in the shared
  loop, where the sizes are not compile-time constants, made the rotary
  crane's step 17 % slower; generated per model (:func:`_newton_targets`)
  the step costs 0.93 to 1.04 times what it cost with the inlined loops,
  and the flat block solve, whose blocks no longer bloat the loop, 0.71 to
  0.84 times.
* Against CasADi's JIT the same Newton iteration was as fast or faster per
  step (the kernels are a few hundred flops and the hand-written
  elimination avoids LAPACK call overhead).  Loops in C would have to be
  written by hand; the kernels in C are generated, and the compiler round
  trip per model is cheaper than Numba's compilation of the same code.

Layout of a step's unknowns ``y = (q, q_dot, z)`` with ``ND = 2 len(q)``
differential components, derivatives ``yp = (q', q_dot')``, the reference
jets ``gam = (gamma, gamma', ..., gamma'''')`` and the parameter vector
``par`` (sorted by name).  Kernels (each on the data pointers of
C-contiguous float64 arrays, matrices row-major):

* ``_resjac_p(y, yp, gam, par, r, Jy, Jyp)`` -- ``F``, ``dF/dy``, ``dF/dyp``;
* ``_newton_p(y, yp, gam, par, c0, r, A, d)`` -- ``F`` and the Newton
  system of a BDF step with the velocities eliminated;
* ``_adm_p(y, gam, par, v)`` -- first violated admissibility condition or
  -1 (``v`` a work array of length ``NCOND``); ``_adm_values_p`` their values;
* ``_outputs_p(y, gam, par, o)`` -- derived quantities;
* ``_blk_p(k, y, gam, par, r, J)`` -- block ``k`` of the flat form.

The disk cache (:func:`cache_dir`) heals itself: every generated module
ends with a line holding the SHA-256 of the text before it, written last
(atomically, :func:`servodae.io.write_text`), and a module whose line is
missing or does not match -- truncated, emptied, edited -- is removed and
generated again, as are unreadable Numba cache files (``__pycache__/*.nbi``,
``*.nbc``) of a module and a shared library that does not match the
SHA-256 kept beside it (``k_<key>.so.sha256``); the same holds for the sealed copy of the loops
(``loops_<sha>.py``) and its Numba files; each repair is announced by one
:class:`CacheWarning`.  A cache directory that cannot be written is replaced
by a private temporary one, with a warning that says what to set.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import importlib.util
import os
import pickle
import shutil
import sys
import tempfile
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.pycode import PythonCodePrinter

from ..cachedir import CacheWarning, cache_dir, loops_dir  # noqa: F401 (CacheWarning: re-exported)
from ..cachedir import damage as _damage, sealed as _sealed
from .lazyjit import Deferred
from .cbuild import C_OPT_LIMIT, c_compiler, load_library  # noqa: F401 (C_OPT_LIMIT, c_compiler: re-exported)
from ..io import write_text
from ..symbolic import DAE
from ..symbolic import derivative, order_of, symbol
from ..symbolic.jets import jacobian

__all__ = ["Kernels", "compile_dae", "cache_dir", "CacheWarning"]


_VERSION = "1"


class _Expanded:
    """Printer mixin: small integer powers as products (LLVM does not do it
    for ``pow`` without fastmath, nor gcc), ``x**-1`` as a division, square
    roots by :attr:`_SQRT`, rationals as float divisions."""

    _SQRT = "math.sqrt"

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
        return f"({float(expr.p)!r}/{float(expr.q)!r})"


class _Printer(_Expanded, PythonCodePrinter):
    """The Python (Numba) kernels' printer."""


def _numba_files(path: Path) -> list[Path]:
    return sorted((path.parent / "__pycache__").glob(f"{path.stem}.*.nb[ic]"))


def _numba_damage(path: Path) -> str | None:
    """The first Numba cache file of the imported module ``path`` that Numba
    could not read (an index ``.nbi`` and the data ``.nbc`` it lists), or
    ``None``."""
    import numba

    for nbi in (f for f in _numba_files(path) if f.suffix == ".nbi"):
        at = nbi
        try:
            with open(nbi, "rb") as fh:
                version = pickle.load(fh)
                rest = fh.read()
            if version != numba.__version__:
                continue  # Numba ignores (and rewrites) another version's index
            _stamp, overloads = pickle.loads(rest)
            for name in overloads.values():
                at = nbi.parent / name
                if at.exists():
                    pickle.loads(at.read_bytes())
        except Exception:  # whatever garbled bytes make pickle raise
            return at.name
    return None


def _check_entry(path: Path) -> bool:
    """Whether the cached module ``path`` may be imported; a damaged one is
    removed with its Numba files, with one :class:`CacheWarning`
    (``False``: generate it again)."""
    why = _damage(path)
    if why is None:
        return True
    warnings.warn(f"kernel cache entry {path} is damaged ({why}); it is generated again", CacheWarning, stacklevel=3)
    for f in [path, *_numba_files(path), path.with_suffix(".so"), path.with_suffix(".so.sha256")]:
        f.unlink(missing_ok=True)
    return False


def _check_numba_files(path: Path) -> None:
    """Remove the Numba cache files of the imported module ``path`` when one
    cannot be read (Numba compiles again), with one :class:`CacheWarning`.
    Numba reads them only at a function's first call, after this.  Numba's
    own temporaries of a killed process (``*.nbi.tmp.<uid>``) are removed
    once they are older than a minute."""
    from ..io import STALE_AFTER

    for tmp in (path.parent / "__pycache__").glob(f"{path.stem}.*.nb[ic].tmp.*"):
        with contextlib.suppress(OSError):
            if time.time() - tmp.stat().st_mtime > STALE_AFTER:
                tmp.unlink()
    bad = _numba_damage(path)
    if bad is not None:
        warnings.warn(
            f"Numba cache of {path.name} is damaged ({path.parent / '__pycache__' / bad} cannot be read); it is compiled again",
            CacheWarning,
            stacklevel=3,
        )
        for f in _numba_files(path):
            f.unlink(missing_ok=True)


def _function(
    name: str,
    args: Sequence[str],
    unpack: list[str],
    targets: list[tuple[str, sp.Expr]],
    ret: str | None = None,
    inline: bool = False,
    c: list | None = None,
) -> str:
    """The Numba function ``name``; with ``c`` (a list), its C twin is
    appended to it (the same common subexpressions, printed by
    :class:`_CPrinter`)."""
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
    if c is not None:
        c.append(_c_function(name, args, unpack, targets, reps, red, ret, inline))
    return "\n".join(lines)


# -- the C twin of a kernel module ------------------------------------------------------
# Why generated C for the kernels (measured on this 2-core machine, bench/README.md):
# Numba spends seconds typing and lowering the long straight-line kernels
# (the double pendulum's exact form: 20 s; a crane's index-3 form about 1 s
# a function), gcc -O2 compiles the same code in a fraction of that, and a
# shared library loads in a millisecond where each Numba function loads
# from its cache in 3-5 ms; a step costs 2-5 % more (200,000 rotary steps:
# 133-136 ms against 130 ms).  The kernels keep the signatures of
# :mod:`.loops` (data pointers), so the compiled loops call a C function
# through the same first-class function type.  Without a C compiler (or
# with SERVODAE_KERNELS=numba) the Numba functions of the same module are
# used; both are generated from one elimination of common subexpressions.
_C_TYPES = {"c0": "double", "k": "int64_t"}


class _CPrinter(_Expanded, C99CodePrinter):
    """The C twin's printer: the same expansions as :class:`_Printer`, and
    numbers printed as doubles that round-trip."""

    _SQRT = "sqrt"

    def _print_Integer(self, expr):
        return f"{float(expr)!r}" if abs(int(expr)) < 2**53 else super()._print_Integer(expr)

    def _print_Float(self, expr):
        return repr(float(expr))


class _NoC(Exception):
    """An expression the C printer does not know: the module has no C twin."""


def _c_print(printer: _CPrinter, e) -> str:
    text = printer.doprint(e)
    if printer._not_supported:
        raise _NoC(", ".join(sorted(map(str, printer._not_supported)))[:200])
    return text


def _c_signature(name: str, args: Sequence[str], static: bool = False) -> str:
    params = ", ".join(f"{_C_TYPES[a]} {a}" if a in _C_TYPES else f"double *{a}" for a in args)
    return f"{'static inline int64_t' if static else 'int64_t'} {name}({params})"


def _c_function(name, args, unpack, targets, reps, red, ret, inline) -> str:
    printer = _CPrinter()
    lines = [_c_signature(name, args, static=inline) + " {"]
    lines += [f"    const double {u};" for u in unpack]
    for s, e in reps:
        lines.append(f"    const double {s} = {_c_print(printer, e)};")
    for (tgt, _), e in zip(targets, red):
        lines.append(f"    {tgt} = {_c_print(printer, e)};")
    lines.append(f"    return {ret};" if ret else "    return 0;")
    lines.append("}")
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
    """Source text of the generated module for ``dae`` (with its C twin,
    ``C_SOURCE``, when every expression prints as C)."""
    py, c = kernel_sources(dae, outputs, conditions)
    return py + (f"\n\nC_SOURCE = {c!r}\n" if c is not None else "\n\nC_SOURCE = None\n")


def kernel_sources(dae: DAE, outputs: Sequence[tuple[str, sp.Expr]], conditions: Sequence[sp.Expr]) -> tuple[str, str | None]:
    """The Numba module for ``dae`` and the C source of the same kernels
    (``None`` when an expression has no C form)."""
    c: list | None = ["#include <math.h>", "#include <stdint.h>"]
    try:
        py = _kernel_source(dae, outputs, conditions, c)
    except _NoC:
        return _kernel_source(dae, outputs, conditions, None), None
    return py, "\n\n".join(c) + "\n"


def _kernel_source(dae: DAE, outputs, conditions, c: list | None) -> str:
    nq = len(dae.q)
    y = list(dae.variables)
    qp = [symbol(f"_qp_{s.name}") for s in dae.q]
    yp = qp + list(dae.a_)
    F = [qp[i] - derivative(s) for i, s in enumerate(dae.q)] + [e.expr for e in dae.equations]
    Jy = jacobian(F, y)
    Jyp = jacobian(F, yp)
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
    # the kernels take data pointers (see loops.py): row-major flat indices
    targets += [(f"Jy[{i * Jy.cols + j}]", loc(Jy[i, j])) for i in range(Jy.rows) for j in range(Jy.cols) if Jy[i, j] != 0]
    targets += [(f"Jyp[{i * 2 * nq + j}]", loc(Jyp[i, j])) for i in range(Jyp.rows) for j in range(Jyp.cols) if Jyp[i, j] != 0]
    # Jyp is stored with ND = 2 nq columns (q', q_dot'), the same as yp.
    parts = [
        "# generated by servodae from " + dae.name.replace("\n", " "),
        "import math",
        "import numpy as np",
        "from servodae.codegen.lazyjit import njit  # Numba on first use only",
        f"N = {len(y)}",
        f"ND = {2 * nq}",
        f"NCOND = {max(len(conditions), 1)}",
        f"NIN = {len(dae.input_symbols)}",
        f"NPAR = {len(dae.param_symbols)}",
        f"NOUT = {len(outputs)}",
        f"HPOW = np.array({newton_powers(dae)!r})",
        _function("_resjac_p", ["y", "yp", "gam", "par", "r", "Jy", "Jyp"], unpack, targets, c=c),
        _newton_source(F, Jy, Jyp, nq, loc, unpack, c),
    ]
    cond_lines = []
    for k, cond in enumerate(conditions):
        cond_lines.append((f"_v{k}", loc(cond)))
    adm = _function("_adm_values_p", ["y", "gam", "par", "v"], unpack_for(unpack, ("y", "gam", "par")), [(f"v[{k}]", e) for k, (_, e) in enumerate(cond_lines)], c=c)
    parts.append(adm)
    if c is not None:
        c.append(
            _c_signature("_adm_p", ["y", "gam", "par", "v"])
            + f" {{\n    _adm_values_p(y, gam, par, v);\n    for (int64_t k = 0; k < {len(conditions)}; ++k) {{\n"
            + "        if (!(v[k] > 0.0)) return k;\n    }\n    return -1;\n}"
        )
    parts.append(
        "\n".join(
            [
                "@njit(cache=True, error_model='numpy')",
                "def _adm_p(y, gam, par, v):",
                "    _adm_values_p(y, gam, par, v)",
                f"    for k in range({len(conditions)}):",
                "        if not v[k] > 0.0:",
                "            return k",
                "    return -1",
            ]
        )
    )
    parts.append(_function("_outputs_p", ["y", "gam", "par", "o"], unpack_for(unpack, ("y", "gam", "par")), [(f"o[{k}]", loc(e)) for k, (_, e) in enumerate(outputs)], c=c))
    parts.append(_block_source(dae, y, F, loc, unpack_for(unpack, ("y", "gam", "par")), c))
    return "\n\n\n".join(parts) + "\n"


def _newton_source(F, Jy, Jyp, nq: int, loc, unpack, c: list | None = None) -> str:
    """``_newton_p(y, yp, gam, par, c0, r, A, d)`` (see :func:`_newton_targets`);
    for a purely algebraic DAE ``A = Jy`` and ``d = -r``: a call of
    ``_resjac_p`` then, not a second elimination of common subexpressions."""
    if nq:
        return _function("_newton_p", ["y", "yp", "gam", "par", "c0", "r", "A", "d"], unpack, _newton_targets(F, Jy, Jyp, nq, loc), c=c)
    n = len(F)
    if c is not None:
        c.append(
            _c_signature("_newton_p", ["y", "yp", "gam", "par", "c0", "r", "A", "d"])
            + f" {{\n    for (int64_t i = 0; i < {n * n}; ++i) A[i] = 0.0;\n    _resjac_p(y, yp, gam, par, r, A, d);\n"
            + f"    for (int64_t i = 0; i < {n}; ++i) d[i] = -r[i];\n    return 0;\n}}"
        )
    return "\n".join(
        [
            "@njit(cache=True, error_model='numpy')",
            "def _newton_p(y, yp, gam, par, c0, r, A, d):",
            f"    for i in range({n * n}):",
            "        A[i] = 0.0",
            "    _resjac_p(y, yp, gam, par, r, A, d)  # no differential components: Jyp has no columns",
            f"    for i in range({n}):",
            "        d[i] = -r[i]",
            "    return 0",
        ]
    )


def _newton_targets(F, Jy, Jyp, nq: int, loc) -> list[tuple[str, sp.Expr]]:
    """The Newton system of a step in which ``yp[:ND] = c0 y[:ND] + base``
    (BDF), with the velocities eliminated: the first ``nq`` rows are
    ``q' - v = 0``, so ``dv = c0 dq + r[:nq]``, and the other rows give the
    ``(N - nq) x (N - nq)`` system ``A (dq, dz) = d`` (7 x 7 instead of
    10 x 10 for the rotary crane).  ``A`` is stored with row stride ``N``.

    Generated per model rather than assembled in the shared loop from
    ``Jy`` and ``Jyp``: there the sizes are not known to the compiler, and
    the step cost of the rotary crane rose by 17 % (measured,
    ``bench/README.md``); here the zeros drop out symbolically."""
    n = len(F)
    c0 = sp.Symbol("c0", real=True)
    out = [(f"r[{i}]", loc(e)) for i, e in enumerate(F)]
    for ii, i in enumerate(range(nq, n)):
        dv = [Jy[i, nq + j] + c0 * Jyp[i, nq + j] for j in range(nq)]
        row = [Jy[i, j] + c0 * Jyp[i, j] + c0 * dv[j] for j in range(nq)] + [Jy[i, j] for j in range(2 * nq, n)]
        out += [(f"A[{ii * n + jj}]", loc(e)) for jj, e in enumerate(row)]
        out.append((f"d[{ii}]", loc(-F[i] - sum((dv[j] * F[j] for j in range(nq)), sp.S.Zero))))
    return out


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


def _block_source(dae: DAE, y, F, loc, unpack, c: list | None = None) -> str:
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
        J = jacobian(list(R), [y[j] for j in cc])
        linear.append(not (J.free_symbols & {y[j] for j in cc}))
        tg = [(f"r[{a}]", loc(R[a])) for a in range(R.rows)]
        tg += [(f"J[{a * size + b}]", loc(J[a, b])) for a in range(J.rows) for b in range(J.cols) if J[a, b] != 0]
        # inlined: a call per block per point otherwise costs more than the block
        funcs.append(_function(f"_blk{k}", ["y", "gam", "par", "r", "J"], unpack, tg, inline=True, c=c))
    lines.append(f"BLK_ROWS = np.array({rows.tolist()!r}, dtype=np.int64)")
    lines.append(f"BLK_COLS = np.array({cols.tolist()!r}, dtype=np.int64)")
    lines.append(f"BLK_LINEAR = np.array({[bool(v) for v in linear] or [False]!r})")
    disp = ["@njit(cache=True, error_model='numpy')", "def _blk_p(k, y, gam, par, r, J):"]
    for k in range(len(blocks)):
        disp.append(f"    {'if' if k == 0 else 'elif'} k == {k}:")
        disp.append(f"        _blk{k}(y, gam, par, r, J)")
    disp.append("    return 0")
    if c is not None:
        body = [_c_signature("_blk_p", ["k", "y", "gam", "par", "r", "J"]) + " {"]
        for k in range(len(blocks)):
            body.append(f"    {'if' if k == 0 else 'else if'} (k == {k}) _blk{k}(y, gam, par, r, J);")
        body += ["    return 0;", "}"]
        c.append("\n".join(body))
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
    if not (path.exists() and _check_entry(path)):
        write_text(path, _sealed(kernel_source(dae, outputs, cond_exprs)))
    return _import(key, path, [n for n, _ in outputs], [n for n, _ in conditions])


def load_kernels(key: str, output_names, condition_names) -> Kernels:
    """Import the generated module ``k_<key>.py`` from the cache.

    Raises
    ------
    OSError
        If the module is missing, or was damaged (it is then removed, with a
        :class:`CacheWarning`, so that :func:`compile_dae` writes it again).
    """
    if key in _LOADED:
        return _LOADED[key]
    path = cache_dir() / f"k_{key}.py"
    if not path.exists():
        raise OSError(f"kernel module {path} is missing")
    if not _check_entry(path):
        raise OSError(f"kernel module {path} was damaged and is removed")
    return _import(key, path, output_names, condition_names)


def _exec_module(modname: str, path: Path):
    """Import a sealed cache file as module ``modname``: compiled from the
    checked source, not through a .pyc (which is not checked); then its
    Numba cache files are checked (their data refers to the module)."""
    spec = importlib.util.spec_from_file_location(modname, path)
    mod = importlib.util.module_from_spec(spec)
    code = compile(path.read_bytes(), str(path), "exec", dont_inherit=True)
    sys.modules[modname] = mod
    exec(code, mod.__dict__)
    if any(isinstance(v, Deferred) for v in mod.__dict__.values()):
        mod._BEFORE_NUMBA = lambda: _check_numba_files(path)  # when the deferred functions are first used
    else:
        _check_numba_files(path)
    return mod


def _import(key: str, path: Path, output_names, condition_names) -> Kernels:
    mod = _exec_module(f"servodae_kernels_{key}", path)
    mod._CLIB = _c_library(mod, path)
    _attach_loops(mod)
    k = Kernels(mod, mod.N, mod.ND, tuple(output_names), tuple(condition_names), path, key)
    _LOADED[key] = k
    return k


# -- the shared loops ------------------------------------------------------------------------
_TEMPLATE = Path(__file__).with_name("loops.py")
#: The imported loop module per cache directory, and its compiled loops by name.
_GENERIC: dict[Path, object] = {}
_COMPILED: dict[tuple[Path, str], object] = {}
#: Threads of a sweep import and bind the loops at the same time.
_LOOP_LOCK = threading.RLock()


def generic_loops():
    """The module of the shared loops (:mod:`servodae.codegen.loops`),
    imported from its sealed copy ``loops_<sha>.py`` in
    :func:`~servodae.cachedir.loops_dir` (written when missing or damaged),
    so that Numba compiles and caches the loops once per machine."""
    d = loops_dir()
    with _LOOP_LOCK:
        if d not in _GENERIC:
            _GENERIC[d] = _import_loops(d)
    return _GENERIC[d]


def _import_loops(d: Path):
    text = _TEMPLATE.read_text()
    tag = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = d / f"loops_{tag}.py"
    if not (path.exists() and _check_entry(path)):
        write_text(path, _sealed(text))
    return _exec_module(f"servodae_loops_{tag}", path)


def loop(name: str):
    """The shared loop ``name``, compiled (or loaded from the cache) for its
    one signature on first use; further compilation is disabled, so that no
    argument can make Numba specialise it again."""
    mod = generic_loops()
    k = (Path(mod.__file__), name)
    with _LOOP_LOCK:
        if k not in _COMPILED:
            disp = getattr(mod, name)
            disp.compile(mod.SIGNATURES[name])
            disp.disable_compile()
            _COMPILED[k] = disp
    return _COMPILED[k]


#: Why the last C twin could not be built (``None``: it was, or none was asked for).
C_BUILD_ERROR: str | None = None


def _c_library(mod, path: Path):
    """The shared library of ``mod``'s C twin (``k_<key>.so`` beside the
    module, built when missing or damaged), loaded; ``None`` (the Numba
    kernels are used) without a C twin or a compiler, or when the build
    fails.  The library's SHA-256 is kept in ``k_<key>.so.sha256``, written
    before it is moved into place: a library that does not match is built
    again, with a :class:`CacheWarning` (:func:`.cbuild.load_library`)."""
    global C_BUILD_ERROR
    src = getattr(mod, "C_SOURCE", None)
    if src is None or c_compiler() is None:
        return None
    lib, error = load_library(src, path.with_suffix(".so"), "kernel library", stacklevel=5)
    if error is not None:
        C_BUILD_ERROR = error
    return lib


def _f1(a):
    return np.ascontiguousarray(a, dtype=np.float64)


def _first_class(mod, name: str, sig):
    """The kernel ``mod.<name>`` as a first-class function value for the
    loops: compiled (or loaded from the cache) for ``sig`` once, then passed
    by its address (Numba's wrapper address protocol).  Passing the
    dispatcher itself makes Numba resolve the conversion and look the
    address up again on every call: 80 us a call."""
    cache = mod.__dict__.setdefault("_FIRST_CLASS", {})
    if name not in cache:
        from numba.core.types import WrapperAddressProtocol

        clib = getattr(mod, "_CLIB", None)
        if clib is not None:  # the C twin: the same signature, compiled by the C compiler
            import ctypes

            disp = clib  # the library stays loaded with it
            addr = ctypes.cast(getattr(clib, name), ctypes.c_void_p).value
        else:
            disp = getattr(mod, name)
            disp.compile(sig)
            cres = disp.overloads[sig.args]
            addr = cres.library.get_pointer_to_function(cres.fndesc.llvm_cfunc_wrapper_name)

        class FirstClass(WrapperAddressProtocol):
            kernel = disp  # the compiled library stays alive with it

            def __wrapper_address__(self):
                return addr

            def signature(self):
                return sig

        cache[name] = FirstClass()
    return cache[name]


def _out(a, dtype, ndim: int, what: str):
    """``a`` if it can be written by a loop (the compiled entry point does
    not check types), else a TypeError."""
    if not (isinstance(a, np.ndarray) and a.dtype == dtype and a.ndim == ndim and a.flags.c_contiguous and a.flags.writeable):
        raise TypeError(f"{what} must be a writable C-contiguous {np.dtype(dtype).name} array with {ndim} dimension(s)")
    return a


def _sized(a, size: int, what: str, exact: bool = False):
    """``a`` as float64 C-contiguous if it has at least (``exact``: just)
    ``size`` entries per row: the kernels read and write fixed offsets of
    raw pointers, and the loops take the number of unknowns from ``hist``
    and ``y0``."""
    a = _f1(a)
    have = a.shape[-1] if a.ndim else 1
    if have < size or (exact and have != size):
        raise ValueError(f"{what} has {have} entries per row; the kernels need {size}")
    return a


_F8, _I8 = np.dtype(np.float64), np.dtype(np.int64)


def _attach_loops(mod) -> None:
    """Give a generated module the loops with its kernels bound:
    ``bdf_run``, ``radau_run``, ``block_run``, ``outputs_run``,
    ``adm_values_run`` (their arguments as documented in
    :mod:`servodae.codegen.loops`, without the kernels and the tables),
    and the kernels on arrays for Python callers: ``_resjac(y, yp, gam,
    par, r, Jy, Jyp)``, ``_outputs(y, gam, par, o)``, ``_adm_values(y, gam,
    par, v)``, ``_adm(y, gam, par, v)``.  Every array is checked against the
    module's sizes first: the kernels take raw pointers.

    On first use each binds the compiled entry point of its loop and the
    kernels' addresses, so a call costs a few microseconds: through the
    dispatcher, typing the first-class arguments alone took 20 us a call."""
    hpow = _f1(mod.HPOW)
    n, nd, ncond, nin, npar, nout = (int(getattr(mod, k)) for k in ("N", "ND", "NCOND", "NIN", "NPAR", "NOUT"))
    bound: dict = {}
    kinds = {"_resjac_p": "RESJAC", "_newton_p": "NEWTON", "_blk_p": "BLOCK"}

    def bind(name, *kernels):
        if name not in bound:
            generic = name if name in generic_loops().SIGNATURES else "call_pointwise" if name.startswith("call_") else "pointwise_run"
            disp = loop(generic)
            sig = generic_loops().SIGNATURES[generic]
            entry = disp.overloads[sig.args].entry_point
            bound[name] = entry, [_first_class(mod, k, getattr(generic_loops(), kinds.get(k, "POINTWISE"))) for k in kernels]
        return bound[name]

    def rows(Y, width, what):
        if _out(Y, _F8, 2, what).shape[1] != width:
            raise ValueError(f"{what} has {Y.shape[1]} columns; the kernels need {width}")
        return Y

    def status(Y, info, finfo, stats):
        return rows(Y, n, "Y"), _out(info, _I8, 1, "info"), _out(finfo, _F8, 1, "finfo"), _out(stats, _I8, 1, "stats")

    def inputs(gam, par, npts):
        gam, par = _sized(gam, nin, "gam"), _sized(par, npar, "par")
        if gam.ndim != 2 or gam.shape[0] < npts:
            raise ValueError(f"gam must have a row for each of the {npts} points")
        return gam, par

    def bdf_run(alpha, h, hist, gam, par, tol, maxit, Y, info, finfo, stats):
        run, (rj, adm) = bind("bdf_run", "_newton_p", "_adm_p")
        st = status(Y, info, finfo, stats)
        run(rj, adm, hpow, nd, ncond, _f1(alpha), float(h), _sized(hist, n, "hist", exact=True), *inputs(gam, par, Y.shape[0]), float(tol), int(maxit), *st)

    def radau_run(h, y0, gam, par, W, cc, tol, maxit, Y, info, finfo, stats):
        run, (rj, adm) = bind("radau_run", "_resjac_p", "_adm_p")
        st = status(Y, info, finfo, stats)
        gam, par = inputs(gam, par, 3 * Y.shape[0])
        run(rj, adm, hpow, nd, ncond, float(h), _sized(y0, n, "y0", exact=True), gam, par, _f1(W), _f1(cc), float(tol), int(maxit), *st)

    def block_run(ts, gam, par, y0, tol, maxit, Y, info, finfo, stats):
        run, (blk, adm) = bind("block_run", "_blk_p", "_adm_p")
        st = status(Y, info, finfo, stats)
        ts = _f1(ts)
        if ts.shape != (Y.shape[0],):
            raise ValueError(f"ts has shape {ts.shape}; Y has {Y.shape[0]} rows")
        gam, par = inputs(gam, par, Y.shape[0])
        run(blk, adm, ncond, int(mod.NBLK), int(mod.BLK_SIZE), mod.BLK_ROWS, mod.BLK_COLS, mod.BLK_LINEAR, ts, gam, par, _sized(y0, n, "y0", exact=True), float(tol), int(maxit), *st)

    def outputs_run(Y, gam, par, O):
        run, (out,) = bind("outputs_run", "_outputs_p")
        Y = _sized(Y, n, "Y", exact=True)
        run(out, Y, *inputs(gam, par, Y.shape[0]), rows(O, nout, "O"))

    def adm_values_run(Y, gam, par, V):
        run, (adm,) = bind("adm_values_run", "_adm_values_p")
        Y = _sized(Y, n, "Y", exact=True)
        run(adm, Y, *inputs(gam, par, Y.shape[0]), rows(V, ncond, "V"))

    def point(y, gam, par):
        return _sized(y, n, "y"), _sized(gam, nin, "gam"), _sized(par, npar, "par")

    def _resjac(y, yp, gam, par, r, Jy, Jyp):
        call, (rj,) = bind("call_resjac", "_resjac_p")
        y, gam, par = point(y, gam, par)
        for a, shape, what in ((r, (n,), "r"), (Jy, (n, n), "Jy"), (Jyp, (n, nd), "Jyp")):
            if _out(a, _F8, len(shape), what).shape != shape:
                raise ValueError(f"{what} has shape {a.shape}; the kernels need {shape}")
        return call(rj, y, _sized(yp, nd, "yp"), gam, par, r, Jy, Jyp)

    def pointwise(name, size):
        def kernel(y, gam, par, out):
            call, (k,) = bind("call_" + name, name + "_p")
            if _out(out, _F8, 1, "out").size < size:
                raise ValueError(f"out has {out.size} entries; the kernel writes {size}")
            return call(k, *point(y, gam, par), out)

        kernel.__name__ = name
        return kernel

    if getattr(mod, "_CLIB", None) is not None:
        from . import runtime as _rt

        lib = _rt.runtime()
        if lib is not None:
            # the C loops (runtime.c) with the C kernels: no Numba in the process
            clib = mod._CLIB
            addr = {k: ctypes.cast(getattr(clib, k), ctypes.c_void_p).value for k in ("_newton_p", "_resjac_p", "_adm_p", "_adm_values_p", "_outputs_p", "_blk_p")}
            P = _rt.ptr
            tables = (np.ascontiguousarray(mod.BLK_ROWS, dtype=np.int64), np.ascontiguousarray(mod.BLK_COLS, dtype=np.int64), np.ascontiguousarray(mod.BLK_LINEAR, dtype=np.uint8))

            def bdf_run(alpha, h, hist, gam, par, tol, maxit, Y, info, finfo, stats):  # noqa: F811
                Y, info, finfo, stats = status(Y, info, finfo, stats)
                alpha, hist = _f1(alpha), _sized(hist, n, "hist", exact=True)
                gam, par = inputs(gam, par, Y.shape[0])
                _rt.check(lib.bdf_run(addr["_newton_p"], addr["_adm_p"], P(hpow), nd, ncond, P(alpha), alpha.size, float(h), P(hist), hist.shape[0], n,
                                      P(gam), gam.shape[1], P(par), float(tol), int(maxit), P(Y), Y.shape[0], P(info), P(finfo), P(stats)), "bdf_run")

            def radau_run(h, y0, gam, par, W, cc, tol, maxit, Y, info, finfo, stats):  # noqa: F811
                Y, info, finfo, stats = status(Y, info, finfo, stats)
                gam, par = inputs(gam, par, 3 * Y.shape[0])
                y0, W, cc = _sized(y0, n, "y0", exact=True), _f1(W), _f1(cc)
                _rt.check(lib.radau_run(addr["_resjac_p"], addr["_adm_p"], P(hpow), nd, ncond, float(h), P(y0), n, P(gam), gam.shape[1], P(par), P(W), P(cc),
                                        float(tol), int(maxit), P(Y), Y.shape[0], P(info), P(finfo), P(stats)), "radau_run")

            def block_run(ts, gam, par, y0, tol, maxit, Y, info, finfo, stats):  # noqa: F811
                Y, info, finfo, stats = status(Y, info, finfo, stats)
                ts = _f1(ts)
                if ts.shape != (Y.shape[0],):
                    raise ValueError(f"ts has shape {ts.shape}; Y has {Y.shape[0]} rows")
                gam, par = inputs(gam, par, Y.shape[0])
                y0 = _sized(y0, n, "y0", exact=True)
                rows_, cols_, lin_ = tables
                _rt.check(lib.block_run(addr["_blk_p"], addr["_adm_p"], ncond, int(mod.NBLK), int(mod.BLK_SIZE), P(rows_), P(cols_), P(lin_), P(ts), P(gam), gam.shape[1], P(par),
                                        P(y0), n, float(tol), int(maxit), P(Y), Y.shape[0], P(info), P(finfo), P(stats)), "block_run")

            def c_pointwise_run(name, width, what):
                def run(Y, gam, par, O):
                    Y = _sized(Y, n, "Y", exact=True)
                    gam, par = inputs(gam, par, Y.shape[0])
                    O = rows(O, width, what)
                    if O.shape[0] < Y.shape[0]:
                        raise ValueError(f"{what} must have a row for each of the {Y.shape[0]} points")
                    lib.pointwise_run(addr[name], P(Y), n, Y.shape[0], P(gam), gam.shape[1], P(par), P(O), O.shape[1])

                return run

            outputs_run = c_pointwise_run("_outputs_p", nout, "O")  # noqa: F841
            outputs_run.__name__ = "outputs_run"
            adm_values_run = c_pointwise_run("_adm_values_p", ncond, "V")  # noqa: F841
            adm_values_run.__name__ = "adm_values_run"
            cfun = {k: getattr(clib, k) for k in addr}

            def _resjac(y, yp, gam, par, r, Jy, Jyp):  # noqa: F811
                y, gam, par = point(y, gam, par)
                for a, shape, what in ((r, (n,), "r"), (Jy, (n, n), "Jy"), (Jyp, (n, nd), "Jyp")):
                    if _out(a, _F8, len(shape), what).shape != shape:
                        raise ValueError(f"{what} has shape {a.shape}; the kernels need {shape}")
                yp = _sized(yp, nd, "yp")
                return int(cfun["_resjac_p"](*[ctypes.c_void_p(P(a)) for a in (y, yp, gam, par, r, Jy, Jyp)]))

            def pointwise(name, size):  # noqa: F811
                fn = cfun[name + "_p"]
                fn.restype = ctypes.c_int64

                def kernel(y, gam, par, out):
                    if _out(out, _F8, 1, "out").size < size:
                        raise ValueError(f"out has {out.size} entries; the kernel writes {size}")
                    arrays = (*point(y, gam, par), out)  # alive through the call
                    return int(fn(*[ctypes.c_void_p(P(a)) for a in arrays]))

                kernel.__name__ = name
                return kernel

            cfun["_resjac_p"].restype = ctypes.c_int64
            mod._LOOPS = "C"
    mod.__dict__.setdefault("_LOOPS", "Numba")
    mod._resjac = _resjac
    mod._outputs = pointwise("_outputs", nout)
    mod._adm_values = pointwise("_adm_values", ncond)
    mod._adm = pointwise("_adm", ncond)
    for f in (bdf_run, radau_run, block_run, outputs_run, adm_values_run):
        f.__doc__ = f"``{f.__name__}`` of :mod:`servodae.codegen.loops` with the kernels of this module."
        setattr(mod, f.__name__, f)
