"""Compiled kernels generated from a symbolic DAE.

Backend choice (measured, see ``bench/README.md``): generated C for the
kernels, compiled by the system's C compiler into a shared library, with
Numba functions of the same code as the second backend
(:func:`~servodae.codegen.loader.kernel_backend`); the time loops are the
one C runtime of :mod:`.runtime` for both.  The generated module holds the
residual and its two Jacobians, the BDF Newton system and the admissibility
conditions and outputs, with common subexpressions eliminated once (in
SymEngine, or SymPy when SymEngine cannot print the expressions:
:mod:`.algebra`), as Numba functions on data pointers and as their C twin
(``C_SOURCE``, built into ``k_<key>.so`` beside the module).  With the C
twin an empty cache costs a compiler run per model (0.05-0.2 s for a
crane's form) instead of Numba's typing and lowering (about 1 s a function,
20 s for the double pendulum's exact form), a cached one a ``dlopen``
instead of a Numba cache load per function, and the results are the same
bit for bit (both IEEE, no fast-math, the same expressions in the same
order; ``tests/test_runtime.py`` on every catalogue model).  The
time loops are not in it: they live in one library (``runtime.c``,
:mod:`.runtime`), compiled once per machine, and take a model's kernels as
function pointers (the C twin's functions, or the C wrappers of the Numba
functions); with the C kernels a process never imports Numba, the module's
Numba functions being deferred (:mod:`.lazyjit`).  Each generated module
gets ``bdf_run``, ``radau_run``, ``block_run``, ``outputs_run`` and
``adm_values_run`` with its kernels bound, and ``_resjac``, ``_outputs``,
``_adm_values``, ``_adm`` on arrays for Python callers
(:func:`~servodae.codegen.loader._attach_loops`).

Why this design, by measurement (2 shared cores, ``bench/README.md``):

* Before, the loops' source was appended to every generated module so that
  Numba inlined the kernels; it then compiled the loops again for every
  model and form, about 1.3 s each.  Shared, they are compiled once.
* Through a function pointer, array arguments cost 23 ns a call (seven
  Numba arrays); data pointers 2.6 ns (``bench/first_class.py``).
  Assembling the Newton matrix in the shared loop, where the sizes are not
  compile-time constants, made the rotary crane's step 17 % slower;
  generated per model (:func:`_newton_targets`) the step costs 0.93 to 1.04
  times what it cost with the inlined loops, and the flat block solve,
  whose blocks no longer bloat the loop, 0.71 to 0.84 times.
* Against CasADi's JIT the same Newton iteration was as fast or faster per
  step (the kernels are a few hundred flops and the hand-written
  elimination avoids LAPACK call overhead).  The kernels in C are
  generated, and the compiler round trip per model is cheaper than Numba's
  compilation of the same code.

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
ends with a line holding its file name (its key) and the SHA-256 of name
and text, written last (atomically, :func:`servodae.io.write_text`), and a
module whose line is missing or does not match -- truncated, emptied,
edited, moved or swapped with another entry -- is removed and generated
again, as are unreadable Numba cache files (``__pycache__/*.nbi``,
``*.nbc``) of a module and a shared library that does not match the
SHA-256 kept beside it (``k_<key>.so.sha256``), does not carry its own
name and source hash (``servodae_library_id``) or does not load; the same
holds for the loops' library (``runtime_<sha>.so``); each repair is
announced by one :class:`CacheWarning`.  A cache
directory that cannot be written, at the start or when an entry is written
(a full disk), is replaced by a private temporary one, with a warning that
names it and says what to set (:func:`servodae.cachedir.write_entry`).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Sequence

import numpy as np
import sympy as sp

from ..cachedir import CacheWarning, cache_dir, loops_dir  # noqa: F401 (CacheWarning, loops_dir: re-exported)
from ..cachedir import sealed as _sealed, write_entry
from .cbuild import C_OPT_LIMIT, c_compiler  # noqa: F401 (re-exported)
from .loader import (  # noqa: F401 (re-exported: the loading half of this module)
    _LOADED,
    Kernels,
    _attach_loops,
    _check_entry,
    _check_numba_files,
    _exec_module,
    _import,
    _numba_files,
    kernel_backend,
    load_kernels,
)
from ..io import write_text
from ..symbolic import DAE
from ..symbolic import derivative, order_of, symbol
from .algebra import Algebra, NoC, algebra_for

__all__ = ["Kernels", "compile_dae", "cache_dir", "CacheWarning"]


_VERSION = "1"


def _function(
    name: str,
    args: Sequence[str],
    unpack: list[str],
    targets: list[tuple[str, object]],
    alg: Algebra,
    ret: str | None = None,
    inline: bool = False,
    c: list | None = None,
) -> str:
    """The Numba function ``name``; with ``c`` (a list), its C twin is
    appended to it (the same common subexpressions, printed by the
    algebra's C printer)."""
    exprs = [e for _, e in targets]
    reps, red = alg.cse(exprs)
    deco = "@njit(cache=True, error_model='numpy', inline='always')" if inline else "@njit(cache=True, error_model='numpy')"
    lines = [deco, f"def {name}({', '.join(args)}):"]
    lines += [f"    {u}" for u in unpack]
    for lhs, e in _assigned(reps, targets, red):
        temps, text = alg.statements(e, _spill_name(lhs))
        lines += [f"    {t} = {v}" for t, v in temps]
        lines.append(f"    {lhs} = {text}")
    lines.append(f"    return {ret}" if ret else "    return 0")
    if c is not None:
        c.append(_c_function(name, args, unpack, targets, reps, red, ret, inline, alg))
    return "\n".join(lines)


# -- the C twin of a kernel module ------------------------------------------------------
# Why generated C for the kernels (measured on this 2-core machine, bench/README.md):
# Numba spends seconds typing and lowering the long straight-line kernels
# (the double pendulum's exact form: 20 s; a crane's index-3 form about 1 s
# a function), gcc -O2 compiles the same code in a fraction of that, and a
# shared library loads in a millisecond where each Numba function loads
# from its cache in 3-5 ms; a step costs 2-5 % more (200,000 rotary steps:
# 133-136 ms against 130 ms).  The C and Numba kernels have the same
# signatures (data pointers, loader.KERNEL_ARGS), so the loops of runtime.c
# call either through the same function pointer type.  With
# SERVODAE_KERNELS=numba, a C twin that does not build or an expression
# without a C form, the Numba functions of the same module are used; both
# are generated from one elimination of common subexpressions.
_C_TYPES = {"c0": "double", "k": "int64_t"}


def _c_signature(name: str, args: Sequence[str], static: bool = False) -> str:
    params = ", ".join(f"{_C_TYPES[a]} {a}" if a in _C_TYPES else f"double *{a}" for a in args)
    return f"{'static inline int64_t' if static else 'int64_t'} {name}({params})"


def _c_function(name, args, unpack, targets, reps, red, ret, inline, alg: Algebra) -> str:
    lines = [_c_signature(name, args, static=inline) + " {"]
    lines += [f"    const double {u};" for u in unpack]
    names = {s for s, _ in reps}
    for lhs, e in _assigned(reps, targets, red):
        temps, text = alg.statements(e, _spill_name(lhs), c=True)
        lines += [f"    const double {t} = {v};" for t, v in temps]
        lines.append(f"    const double {lhs} = {text};" if lhs in names else f"    {lhs} = {text};")
    lines.append(f"    return {ret};" if ret else "    return 0;")
    lines.append("}")
    return "\n".join(lines)


def _assigned(reps, targets, red) -> list[tuple[str, object]]:
    """The statements of a kernel: its common subexpressions, then its
    targets (``r[0]``, ``Jy[12]``, ...), as ``(left side, expression)``."""
    return list(reps) + [(tgt, e) for (tgt, _), e in zip(targets, red)]


def _spill_name(lhs: str) -> str:
    """The prefix of the temporaries of a long statement (:meth:`.Algebra.statements`):
    ``_c12`` -> ``_c12_``, ``Jy[184]`` -> ``_Jy184_``; unique in a kernel,
    the index being followed by ``_``."""
    return "_" + "".join(ch for ch in lhs if ch.isalnum()) + "_" if "[" in lhs else f"{lhs}_"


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
    except NoC:
        return _kernel_source(dae, outputs, conditions, None), None
    return py, "\n\n".join(c) + "\n"


def _kernel_source(dae: DAE, outputs, conditions, c: list | None) -> str:
    nq = len(dae.q)
    y = list(dae.variables)
    qp = [symbol(f"_qp_{s.name}") for s in dae.q]
    yp = qp + list(dae.a_)
    F = [qp[i] - derivative(s) for i, s in enumerate(dae.q)] + [e.expr for e in dae.equations]
    subs = {}
    unpack = []
    for syms, pre, arr in ((y, "_y", "y"), (yp, "_yp", "yp"), (dae.input_symbols, "_g", "gam"), (dae.param_symbols, "_p", "par")):
        s, u = _local_names(syms, pre, arr)
        subs.update(s)
        unpack += u
    used = set().union(*(sp.sympify(e).free_symbols for e in F)) if F else set()
    unknown = used - set(subs)
    if unknown:
        raise ValueError(f"{dae.name}: symbols {sorted(map(str, unknown))} are not variables, references or parameters")
    alg = algebra_for(F + [e for _, e in outputs] + list(conditions), list(subs))
    F = alg.convert(F)
    Jy = alg.jacobian(F, y)
    Jyp = alg.jacobian(F, yp)
    loc = alg.local(subs)

    targets = [(f"r[{i}]", loc(e)) for i, e in enumerate(F)]
    # the kernels take data pointers (loader.KERNEL_ARGS): row-major flat indices
    targets += [(f"Jy[{i * len(y) + j}]", loc(e)) for i, row in enumerate(Jy) for j, e in enumerate(row) if e != 0]
    targets += [(f"Jyp[{i * 2 * nq + j}]", loc(e)) for i, row in enumerate(Jyp) for j, e in enumerate(row) if e != 0]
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
        _function("_resjac_p", ["y", "yp", "gam", "par", "r", "Jy", "Jyp"], unpack, targets, alg, c=c),
        _newton_source(F, Jy, Jyp, nq, loc, unpack, alg, c),
    ]
    cond_lines = []
    for k, cond in enumerate(conditions):
        cond_lines.append((f"_v{k}", loc(cond)))
    adm = _function("_adm_values_p", ["y", "gam", "par", "v"], unpack_for(unpack, ("y", "gam", "par")), [(f"v[{k}]", e) for k, (_, e) in enumerate(cond_lines)], alg, c=c)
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
    parts.append(_function("_outputs_p", ["y", "gam", "par", "o"], unpack_for(unpack, ("y", "gam", "par")), [(f"o[{k}]", loc(e)) for k, (_, e) in enumerate(outputs)], alg, c=c))
    parts.append(_block_source(dae, y, F, loc, unpack_for(unpack, ("y", "gam", "par")), alg, c))
    return "\n\n\n".join(parts) + "\n"


def _newton_source(F, Jy, Jyp, nq: int, loc, unpack, alg: Algebra, c: list | None = None) -> str:
    """``_newton_p(y, yp, gam, par, c0, r, A, d)`` (see :func:`_newton_targets`);
    for a purely algebraic DAE ``A = Jy`` and ``d = -r``: a call of
    ``_resjac_p`` then, not a second elimination of common subexpressions."""
    if nq:
        return _function("_newton_p", ["y", "yp", "gam", "par", "c0", "r", "A", "d"], unpack, _newton_targets(F, Jy, Jyp, nq, loc, alg), alg, c=c)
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


def _newton_targets(F, Jy, Jyp, nq: int, loc, alg: Algebra) -> list[tuple[str, object]]:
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
    c0 = alg.symbol("c0")
    out = [(f"r[{i}]", loc(e)) for i, e in enumerate(F)]
    for ii, i in enumerate(range(nq, n)):
        dv = [Jy[i][nq + j] + c0 * Jyp[i][nq + j] for j in range(nq)]
        row = [Jy[i][j] + c0 * Jyp[i][j] + c0 * dv[j] for j in range(nq)] + [Jy[i][j] for j in range(2 * nq, n)]
        out += [(f"A[{ii * n + jj}]", loc(e)) for jj, e in enumerate(row)]
        out.append((f"d[{ii}]", loc(-F[i] - sum((dv[j] * F[j] for j in range(nq)), alg.zero))))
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


def _block_source(dae: DAE, y, F, loc, unpack, alg: Algebra, c: list | None = None) -> str:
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
        R = [F[i] for i in rr]
        J = alg.jacobian(R, [y[j] for j in cc])
        unknowns = {y[j].name for j in cc}
        linear.append(not any(alg.free_names(e) & unknowns for row in J for e in row))
        tg = [(f"r[{a}]", loc(e)) for a, e in enumerate(R)]
        tg += [(f"J[{a * size + b}]", loc(e)) for a, row in enumerate(J) for b, e in enumerate(row) if e != 0]
        # inlined: a call per block per point otherwise costs more than the block
        funcs.append(_function(f"_blk{k}", ["y", "gam", "par", "r", "J"], unpack, tg, alg, inline=True, c=c))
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


def _srepr(e) -> str:
    """``srepr(e)`` with the terms in the order of ``e.args`` (SymPy's
    canonical order, the same in every process) instead of sorted for
    reading: sorting the 3,500 monomials of a long sum took 10 s."""
    return sp.srepr(e, order="none")


def compile_dae(dae: DAE, outputs: Sequence[tuple[str, sp.Expr]] = (), conditions: Sequence[tuple[str, sp.Expr]] = ()) -> Kernels:
    """Generate (or load from the disk cache) the compiled kernels of ``dae``.

    The cache key hashes the printed equations, variable order, outputs,
    conditions and the generator's source, so a changed model never picks
    up stale code.
    """
    cond_exprs = [e for _, e in conditions]
    key_src = "\n".join(
        [
            _VERSION,
            dae.name,
            repr([s.name for s in dae.variables]),
            repr([_srepr(e.expr) for e in dae.equations]),
            repr([(n, _srepr(e)) for n, e in outputs]),
            repr([_srepr(e) for e in cond_exprs]),
            repr([s.name for s in dae.input_symbols]),
            repr([s.name for s in dae.param_symbols]),
            (Path(__file__).parent / "algebra.py").read_text(),
            Path(__file__).read_text(),
        ]
    )
    key = hashlib.sha256(key_src.encode()).hexdigest()[:20]
    if key in _LOADED:
        return _LOADED[key]
    path = cache_dir() / f"k_{key}.py"
    if not (path.exists() and _check_entry(path)):
        text = kernel_source(dae, outputs, cond_exprs)
        path = write_entry(path, lambda p: write_text(p, _sealed(text, p.name)))
    return _import(key, path, [n for n, _ in outputs], [n for n, _ in conditions])
