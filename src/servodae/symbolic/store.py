"""Symbolic derivations kept on disk between processes.

The repeated minimal extension of a servo problem (:func:`servodae.reductions.servo_forms`)
is pure SymPy work: 7 s for the double-pendulum crane in every process that
asks for it, although its kernels are compiled once and cached.  :func:`stored`
keeps such a result in the kernel cache (``sym_<sha>.pkl``) under a key that
hashes everything the derivation depends on (:func:`model_key`: the model's
symbolic blocks and names, the values that steer its pivots, and the source of
the derivation code), so that a second process loads it (0.2 s) instead.

A file holds the SHA-256 of its pickle before the pickle
(:func:`servodae.cachedir.write_pickle`); a file that does not match, or
does not unpickle, is removed with one
:class:`~servodae.cachedir.CacheWarning` and derived again.  The DAEs
of a result are stored without their ``problem`` (it is the problem the
caller passes, attached again on load); a result that refers to another
problem is not stored.
"""

from __future__ import annotations

import contextlib
import hashlib
import pickle
import warnings
from pathlib import Path
from typing import Callable, TypeVar

import numpy as np
import sympy as sp

__all__ = ["model_key", "stored", "DERIVATION_SOURCES"]

_T = TypeVar("_T")

#: The code a derivation depends on (a change in it invalidates the cache),
#: relative to the package directory.
DERIVATION_SOURCES = ("reductions", "problems", "symbolic", "codegen", "formulations.py")
_FORMAT = "servodae symbolic store 2"
_SOURCES: str | None = None


def _sources() -> str:
    global _SOURCES
    if _SOURCES is None:
        here = Path(__file__).resolve().parent.parent
        parts = []
        for sub in DERIVATION_SOURCES:
            for f in sorted((here / sub).glob("*.py")) if (here / sub).is_dir() else [here / sub]:
                parts.append(f.read_text())
        _SOURCES = "\n".join(parts)
    return _SOURCES


def model_key(problem, what: str, *, with_params: bool = False) -> str:
    """Hash of everything a derivation ``what`` of ``problem`` depends on:
    the symbolic blocks, the names, the values that steer pivoting (initial
    guess, reference at t0; with ``with_params`` the parameter values too)
    and the source of the derivation code."""
    parts = [what, type(problem).__name__, problem.name, sp.__version__]
    # the one problem interface (servodae.problems.ProblemBase), whatever the kind
    parts += [sp.srepr(sp.Matrix(e)) for e in (problem.mass_matrix, problem.forcing, problem.input_matrix, problem.constraints, problem.outputs)]
    groups = (problem.coordinates, problem.driven_coordinates, problem.controls, problem.multipliers, problem.gamma, problem.param_symbols)
    parts += [repr([s.name for s in seq]) for seq in groups]
    parts.append(repr(bool(getattr(problem, "exact_by_structure", False))))  # which reduction gives "flat"
    parts += [sp.srepr(c.expr) + c.quantity + c.remedy for c in getattr(problem, "conditions", ())]
    if getattr(problem, "minimal", None) is not None:
        parts += [repr([s.name for s in problem.minimal[0]]), sp.srepr(problem.minimal[1]), repr(problem.minimal_split)]
    parts.append(repr(sorted((k.name, round(v, 12)) for k, v in problem.initial_guess.items())))
    if with_params:
        parts.append(repr([(s.name, float(problem.params[s]).hex()) for s in problem.param_symbols]))
    if problem.reference is not None:
        parts.append(repr(np.round(problem.reference_jets([problem.reference.t0])[0], 10).tolist()))
    parts.append(_sources())
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:20]


def _detach(value, problem):
    """``value`` with the DAEs' ``problem`` removed, or ``None`` when it
    refers to a problem other than ``problem``."""
    from .dae import DAE

    items = value if isinstance(value, list) else [value]
    if not all(isinstance(d, DAE) and d.problem in (None, problem) for d in items):
        return None
    from .jets import _REGISTRY

    out = [d.replace(problem=None) if d.problem is problem else d for d in items]
    owned = [d.problem is problem for d in items]
    # the jet registry says which symbol is which derivative (x_d_d5 is the
    # fifth of x_d); a fresh process knows only the ones it has made
    return (isinstance(value, list), out, owned, dict(_REGISTRY))


def _attach(record, problem):
    from .jets import _REGISTRY

    is_list, items, owned, registry = record
    for sym, entry in registry.items():
        _REGISTRY.setdefault(sym, entry)
    out = [d.replace(problem=problem) if own else d for d, own in zip(items, owned)]
    return out if is_list else out[0]


def stored(problem, what: str, build: Callable[[], _T], *, with_params: bool = False) -> _T:
    """``build()``, or what an earlier process stored for the same key.

    Parameters
    ----------
    problem : CraneProblem or ServoProblem
    what : str
        Names the derivation (part of the key).
    build : callable
        Returns a :class:`~servodae.DAE` or a list of them.
    with_params : bool
        The derivation depends on the parameter values (pivots chosen at
        sample points).
    """
    from ..cachedir import CacheWarning, cache_dir, read_pickle, write_pickle

    try:
        path = cache_dir() / f"sym_{model_key(problem, what, with_params=with_params)}.pkl"
    except Exception:  # a reference that cannot be evaluated at t0 says so elsewhere
        return build()
    record, why = read_pickle(path)
    if why is None:
        try:
            return _attach(record, problem)
        except Exception as e:  # a record of another shape
            why = f"{type(e).__name__}: {e}"
    if why != "missing":
        warnings.warn(f"cached derivation {path} is damaged ({why}); it is derived again", CacheWarning, stacklevel=2)
        with contextlib.suppress(OSError):  # a read-only cache: written elsewhere (write_pickle)
            path.unlink(missing_ok=True)
    value = build()
    record = _detach(value, problem)
    if record is not None:
        try:
            write_pickle(path, record)
        except (OSError, pickle.PicklingError, TypeError, AttributeError):
            pass  # no writable cache (write_pickle warned), or an expression that does not pickle: derived again next time
    return value
