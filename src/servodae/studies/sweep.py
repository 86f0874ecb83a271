"""Design studies: one problem solved for many parameter sets and maneuvers.

:func:`sweep` derives and compiles once and checks what depends on the model
alone once.  A case is the problem with the case's parameters and reference
(:func:`servodae.solving.case`, bound to the same compiled kernels, which
take both as arguments), solved by the function :func:`servodae.solve`
runs: the same consistent start, the same continuation of the exact
inverse, so a case gives what ``solve`` gives for it, bit for bit.  The
checks that depend on the case are vectorized (mass matrix at the initial
guess, the reference-only factors of ``det H_bar`` of Assumption 1) or
compiled (the model's conditions at every computed point, by the loops
themselves).  Cases run in chunks on a thread pool (the compiled loops
release the GIL) or as tasks on a Dask cluster, where each worker loads the
compiled kernels from the disk cache once.  A case that fails is recorded
with its status and reason; the others go on.

The result is an :class:`xarray.Dataset` with dimensions ``(case, time)``
(:func:`to_dataset`); :func:`plot_sweep` draws the envelope of every control
and, for a two-parameter grid, the map of its peak.

Varying the maneuver needs a rest-to-rest reference
(:func:`servodae.rest_to_rest`, seed eq. (28)): a case's reference is the
same maneuver between its end points (:meth:`~servodae.trajectories.RestToRest.moved`),
the reference that the problem built for those end points has.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import math
import os
import pickle
import threading
import warnings
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor, as_completed

import numpy as np
import sympy as sp

from ..errors import (
    AssumptionError,
    InfeasibleTrajectoryError,
    ModelError,
    ParameterError,
    ServoDAEError,
    Status,
)
from ..formulations import formulation
from ..integrators import IntegrationFailure, get_integrator
from ..reference import FlatReference, exact_reference
from ..solving import METHOD_SPECS, _check_reference_once, _integrate_on, case, default_method, time_grid
from ..symbolic import matrix_function

__all__ = ["sweep", "SweepResult", "STATUSES", "estimate"]

#: Per-case status values (``status`` of the result): ``ok`` and the reasons a case fails.
STATUSES = ("ok", "parameter", "infeasible", "assumption", "newton", "singular", "nonfinite", "error")



# -- cases --------------------------------------------------------------------------


def _values(name: str, v) -> np.ndarray:
    try:
        a = np.atleast_1d(np.asarray(v, dtype=float))
    except (TypeError, ValueError):
        raise ParameterError(f"sweep values of {name} must be real numbers, got {v!r}") from None
    if a.ndim != 1 or a.size == 0:
        raise ParameterError(f"sweep values of {name} must be a non-empty 1-d sequence, got shape {np.shape(v)}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise ParameterError(f"sweep value {name}[{bad[0]}] = {a[bad[0]]} is not finite; give finite values")
    return a


def _component_names(problem) -> list[str]:
    """Names of the reference components: the problem's outputs (the load
    coordinates of a crane, the servo outputs of a servo problem)."""
    return list(problem.output_names)


def _axes(problem, params, maneuvers) -> list[tuple[str, str, object]]:
    """The swept axes ``(kind, name, values)``: a parameter, a component of
    the start or end point, or explicit paired start/end points."""
    axes = []
    known = [s.name for s in problem.param_symbols]
    for k, v in (params or {}).items():
        k = getattr(k, "name", k)  # a parameter symbol stands for its name
        if not isinstance(k, str) or k not in known:
            raise ParameterError(f"unknown parameter {k!r} in the sweep; the parameters of {problem.name!r} are {', '.join(known)}")
        axes.append(("param", k, _values(k, v)))
    comps = _component_names(problem)
    aliases = dict(zip((s.name for s in problem.gamma), comps))  # a component also by its reference symbol (y1_d)
    man = dict(maneuvers or {})
    unknown = set(man) - {"start", "end"}
    if unknown:
        raise ParameterError(f"maneuvers takes the keys 'start' and 'end', got {sorted(unknown)}")
    pairs = {}
    for end in ("start", "end"):
        spec = man.get(end)
        if spec is None:
            continue
        if isinstance(spec, Mapping):
            for c, v in spec.items():
                c = aliases.get(c, c)
                if c not in comps:
                    raise ParameterError(f"maneuvers[{end!r}] names {c!r}; the components of the reference of {problem.name!r} are {', '.join(comps)}")
                axes.append((end, c, _values(f"{c}_{end}", v)))
        else:
            pts = np.asarray(spec, dtype=float)
            if pts.ndim != 2 or pts.shape[1] != len(comps):
                raise ParameterError(f"maneuvers[{end!r}] must have shape (K, {len(comps)}) ({', '.join(comps)}), got {pts.shape}")
            if not np.all(np.isfinite(pts)):
                raise ParameterError(f"maneuvers[{end!r}] contains NaN or inf; give finite points")
            pairs[end] = pts
    if pairs:
        k = {v.shape[0] for v in pairs.values()}
        if len(k) > 1:
            raise ParameterError(f"maneuvers['start'] and ['end'] have different numbers of points {sorted(k)}")
        axes.append(("points", "maneuver", pairs))
    return axes


def _axis_len(ax) -> int:
    kind, _, v = ax
    return next(iter(v.values())).shape[0] if kind == "points" else v.size


def _cases(problem, axes, grid: bool):
    """Parameter matrix (K, npar) and start/end points (K, a) of every case."""
    ref = problem.reference
    g0 = ref.evaluate(ref.t0, 0)[0, :, 0]
    gf = ref.evaluate(ref.tf, 0)[0, :, 0]
    names = [s.name for s in problem.param_symbols]
    comps = _component_names(problem)
    sizes = [_axis_len(a) for a in axes]
    if grid:
        K = int(np.prod(sizes)) if axes else 1
        idx = np.array(list(itertools.product(*[range(n) for n in sizes]))) if axes else np.zeros((1, 0), dtype=int)
    else:
        if len(set(sizes)) > 1:
            raise ParameterError(f"grid=False pairs the swept values case by case: they need equal lengths, got {sizes}")
        K = sizes[0] if axes else 1
        idx = np.repeat(np.arange(K)[:, None], len(axes), axis=1)
    par = np.tile(problem.param_values(), (K, 1))
    start = np.tile(g0, (K, 1))
    end = np.tile(gf, (K, 1))
    for j, (kind, name, v) in enumerate(axes):
        if kind == "param":
            par[:, names.index(name)] = v[idx[:, j]]
        elif kind == "points":
            for e, pts in v.items():
                (start if e == "start" else end)[:] = pts[idx[:, j]]
        else:
            (start if kind == "start" else end)[:, comps.index(name)] = v[idx[:, j]]
    return par, start, end, idx, sizes


# -- the engine: everything that is done once ---------------------------------------


@dataclasses.dataclass
class _Plan:
    """What a worker needs to rebuild the engine: the problem without its
    caches (picklable), the method, the grid, what to keep."""

    problem: object
    method: str
    t: np.ndarray
    keep: tuple | None
    errors: bool
    vary_reference: bool

    def key(self) -> str:
        return hashlib.sha256(pickle.dumps((self.method, self.t.tobytes(), self.keep, self.errors, self.vary_reference, _problem_bytes(self.problem)))).hexdigest()


def _portable(problem):
    """A copy of ``problem`` without caches (they hold compiled code)."""
    new = copy.copy(problem)
    for k in tuple(problem._DERIVED_CACHES) + tuple(problem._MODEL_CACHES):
        new.__dict__.pop(k, None)
    new.__dict__.pop("_feasible_reference", None)
    if new.__dict__.get("guess_from") is not None:  # the problem whose start the exact inverse continues from
        new.guess_from = _portable(new.guess_from)
    return new


def _problem_bytes(problem) -> bytes:
    try:
        return pickle.dumps(_portable(problem))
    except (pickle.PicklingError, TypeError, AttributeError):  # e.g. a lambda on a user's problem: this process only
        return f"object {id(problem)}".encode()


class _Engine:
    """The symbolic work, compilation and model-only checks of a sweep, done
    once per process; :meth:`run` solves a chunk of cases.

    A case is :func:`servodae.solving.case` of the problem, with its
    parameters and its reference, solved by the function that
    :func:`servodae.solve` calls (``_integrate_on``): the same consistent
    start, the same continuation of the exact inverse, the same numbers.
    """

    def __init__(self, plan: _Plan):
        self.plan = plan
        problem = self.problem = plan.problem
        spec = METHOD_SPECS[plan.method]
        self.integ = get_integrator(spec.integrator)
        self.form_name = spec.form
        self.form = formulation(problem, spec.form)
        self.flat = formulation(problem, "flat")
        ref = exact_reference(problem)
        if not isinstance(ref, FlatReference):
            raise ModelError(f"sweep needs a differentially flat problem (its exact inverse on the grid); {problem.name!r} has internal dynamics")
        self.t = plan.t
        self.a = problem.a
        self.param_names = [s.name for s in problem.param_symbols]
        ref0 = problem.reference
        if plan.vary_reference and not callable(getattr(ref0, "moved", None)):
            raise ModelError(
                f"the reference of {problem.name!r} is not a rest-to-rest maneuver of servodae.rest_to_rest; "
                "a sweep over maneuvers moves its end points (with_reference(rest_to_rest(...)))"
            )
        self.g0 = ref0.evaluate(ref0.t0, 0)[0, :, 0]
        self.gf = ref0.evaluate(ref0.tf, 0)[0, :, 0]
        # the problem's own start, from which a case with a moved start is continued
        t0 = np.array([self.t[0]])
        _, Y0, gam0 = ref.solve(t0)
        self.origin = (gam0[0], Y0[0])
        self.names = self.form.names
        self.keep = list(plan.keep) if plan.keep is not None else list(self.names)
        missing = [n for n in self.keep if n not in self.names]
        if missing:
            raise ModelError(f"sweep cannot keep {', '.join(missing)}: the quantities of {plan.method} on {problem.name!r} are {', '.join(self.names)}")
        flat_names = set(self.flat.names)
        self.err_names = [n for n in self.names if n in flat_names] if plan.errors else []
        self._mass_checks()
        self._factor_checks()

    # -- the reference of a case ----------------------------------------------------
    def reference(self, start, end):
        """The case's reference: the problem's own, or the same maneuver moved to ``start``, ``end``."""
        if np.array_equal(start, self.g0) and np.array_equal(end, self.gf):
            return self.problem.reference
        return self.problem.reference.moved(start, end)

    # -- model-only work for the vectorized per-case checks ---------------------
    def _mass_checks(self):
        """Mass matrices at the initial guess as vectorized functions of the parameters."""
        p = self.problem
        pt = {s: p.initial_guess.get(s, 1.0) for s in p.coordinates}
        self.mass = [(label, matrix_function(p.param_symbols, blk.xreplace(pt))) for label, blk in p._mass_blocks()]

    def _factor_checks(self):
        """The reference-only factors of det H_bar (Assumption 1), vectorized."""
        self.factors = []
        self.factor_params = np.zeros(0, dtype=int)
        self._factor_seen = {}
        p = self.problem
        self.ngam = len(p.gamma_symbols)
        if not p.multipliers:  # Assumption 1's det H_bar is of the constraint forces
            return
        from ..analysis.assumption1 import det_factors
        from ..analysis.feasibility import _force_condition

        self.force = _force_condition(p)
        args = list(p.gamma_symbols) + list(p.param_symbols)
        used = set()
        for fac in det_factors(p):
            if fac.reference_only:
                self.factors.append((fac, matrix_function(args, sp.Matrix([fac.expr]))))
                used |= fac.expr.free_symbols
        self.factor_params = np.array([i for i, s in enumerate(p.param_symbols) if s in used], dtype=int)

    def check_params(self, par: np.ndarray) -> list[str | None]:
        """Per case: why its parameters are not physical, or ``None``."""
        out = [None] * par.shape[0]
        for label, fn in self.mass:
            M = np.asarray(fn(*par.T), dtype=float)
            M = np.broadcast_to(M, (par.shape[0],) + M.shape[-2:])
            finite = np.all(np.isfinite(M), axis=(1, 2))
            ev = np.full(par.shape[0], -np.inf)
            ev[finite] = np.linalg.eigvalsh((M[finite] + np.swapaxes(M[finite], 1, 2)) / 2)[:, 0]
            for k in np.flatnonzero(~(ev > 0)):
                if out[k] is None:
                    vals = ", ".join(f"{n} = {v:g}" for n, v in zip(self.param_names, par[k]))
                    what = "is not finite (a zero denominator)" if not finite[k] else f"is not positive definite (eigenvalue {ev[k]:.3g})"
                    out[k] = f"mass matrix {label} at the initial guess {what}; masses and inertias must be positive ({vals})"
        return out

    def check_factors(self, gam: np.ndarray, par: np.ndarray) -> tuple[str, str] | None:
        """The reference-only factors of det H_bar must keep their sign of t0."""
        n = self.ngam
        for fac, fn in self.factors:
            v = fn(*gam[:, :n].T, *par)[:, 0, 0]
            v0 = v[0]
            wrong = np.flatnonzero(~(np.sign(v) == np.sign(v0))) if v0 != 0 else np.array([0])
            if not wrong.size:
                continue
            k = int(wrong[0])
            t = float(self.t[k])
            if fac.component is not None and self.force is not None:
                return "infeasible", (
                    f"{self.force.quantity} would turn negative at t = {t:.6g} s: {fac.text} = {v[k]:.3g} "
                    f"({fac.force_text} is a component of the cable force on the load); {self.force.remedy}"
                )
            return "assumption", f"Assumption 1 fails at t = {t:.6g} s: det H_bar has the factor {fac.text} = {v[k]:.3g}, which changes sign"
        return None

    # -- one chunk of cases -------------------------------------------------------
    def run(self, par: np.ndarray, start: np.ndarray, end: np.ndarray, out: dict | None = None, stop=None) -> dict:
        """Solve the cases ``par[k], start[k], end[k]``; arrays by name, with
        ``status``, ``reason``, ``newton`` and ``err_<name>`` per case
        (``out``: arrays (K, T) by name to write the values into; ``stop``:
        a :class:`threading.Event` that ends the chunk before its next case)."""
        K, T = par.shape[0], self.t.size
        if out is None:
            out = {n: np.empty((K, T)) for n in self.keep}
        status = np.array(["ok"] * K, dtype=object)
        reason = np.array([""] * K, dtype=object)
        newton = np.zeros(K, dtype=np.int64)
        errs = {n: np.full(K, np.nan) for n in self.err_names}
        bad_par = self.check_params(par)
        for k in range(K):
            if stop is not None and stop.is_set():
                raise _Stopped()
            try:
                if bad_par[k] is not None:
                    raise ParameterError(bad_par[k])
                stats = self._case(par[k], start[k], end[k], out, errs, k)
                newton[k] = stats.newton_iterations if stats is not None else 0
            except _CaseFailure as f:
                status[k], reason[k] = f.status, str(f)
            except IntegrationFailure as f:
                status[k] = {Status.SINGULAR: "singular", Status.NONFINITE: "nonfinite", Status.CONDITION_FAILED: "newton"}.get(f.status, "newton")
                reason[k] = str(f)
            except InfeasibleTrajectoryError as f:
                status[k], reason[k] = "infeasible", str(f)
            except AssumptionError as f:
                status[k], reason[k] = "assumption", str(f)
            except ParameterError as f:
                status[k], reason[k] = "parameter", str(f)
            except (ServoDAEError, ArithmeticError, np.linalg.LinAlgError) as f:
                status[k], reason[k] = "error", f"{type(f).__name__}: {f}"
            if status[k] != "ok":
                for n in self.keep:
                    out[n][k] = np.nan
                for n in self.err_names:
                    errs[n][k] = np.nan
        res = dict(values=out, status=status, reason=reason, newton=newton, errors=errs)
        return res

    def _case(self, par, start, end, out, errs, k):
        reference = self.reference(start, end)
        hit = None
        if self.factors:  # they depend on the maneuver and a few parameters: once per distinct pair
            key = (start.tobytes(), end.tobytes(), par[self.factor_params].tobytes())
            hit = self._factor_seen.get(key, False)
            if hit is False:
                gam = reference.jets(self.t, max(self.ngam // self.a - 1, 0))
                hit = self._factor_seen[key] = self.check_factors(gam, par)
        if hit is not None:
            raise _CaseFailure(*hit)
        moved = not np.array_equal(start, self.g0)
        problem = case(self.problem, par, None if reference is self.problem.reference else reference, self.origin if moved else None)
        sol = _integrate_on(problem, self.integ, self.form_name, self.t)  # what solve runs
        for n in self.keep:
            v = sol[n]
            if not np.all(np.isfinite(v)):
                i = int(np.flatnonzero(~np.isfinite(v))[0])
                raise _CaseFailure("nonfinite", f"{n} is not finite at t = {self.t[i]:.6g} s; reduce dt")
            out[n][k] = v
        if self.err_names:
            ref = sol.reference() if sol.method.kind == "algebraic" else sol._exact(self.t)
            for n in self.err_names:
                errs[n][k] = float(np.max(np.abs(sol[n] - ref[n])))
        return sol.stats


class _Stopped(Exception):
    """The sweep was interrupted: the remaining cases of a chunk are not started."""


class _CaseFailure(Exception):
    def __init__(self, status: str, message: str):
        super().__init__(message)
        self.status = status


# -- process-level engine cache (threads and Dask workers) --------------------------

_ENGINES: dict[str, _Engine] = {}
#: Engines kept per process (each holds its problem and compiled formulations).
MAX_ENGINES = 8
_ENGINES_LOCK = threading.Lock()


def _engine(plan: _Plan, key: str | None = None) -> _Engine:
    key = key or plan.key()
    with _ENGINES_LOCK:
        eng = _ENGINES.get(key)
        if eng is None:
            while len(_ENGINES) >= MAX_ENGINES:  # the oldest first
                _ENGINES.pop(next(iter(_ENGINES)))
            eng = _ENGINES[key] = _Engine(plan)
        return eng


def _remote_chunk(plan_bytes: bytes, key: str, par, start, end) -> dict:
    """A Dask task: the engine of this worker (built once, kernels from the
    disk cache), then one chunk of cases."""
    with _ENGINES_LOCK:
        eng = _ENGINES.get(key)
    if eng is None:
        eng = _engine(pickle.loads(plan_bytes), key)
    return eng.run(par, start, end)


# -- the public call ------------------------------------------------------------------


@dataclasses.dataclass
class SweepResult:
    """The solved cases (see :func:`sweep`); :meth:`to_dataset` gives the
    :class:`xarray.Dataset`.

    Attributes
    ----------
    t : ndarray, shape (T,)
    params : ndarray, shape (K, len(param_names))
        Every case's parameter vector (kernel order, :attr:`param_names`).
    start, end : ndarray, shape (K, a)
        Start and end of every case's maneuver (components :attr:`components`).
    axes : list of (kind, name)
        The swept axes: ``("param", "m")``, ``("start", "z")``, ``("points", "maneuver")``.
    grid_shape : tuple or None
        Lengths of the axes for a grid (``grid=True``), the first slowest.
    values : dict of str -> ndarray, shape (K, T)
        The kept quantities; NaN for a failed case.
    status, reason : ndarray of str, shape (K,)
        One of :data:`STATUSES`, and the message of a failed case.
    newton : ndarray of int, shape (K,)
        Newton iterations of the method.
    errors : dict of str -> ndarray, shape (K,)
        ``max_t |NUM - REF|`` against the exact inverse (with ``errors=True``).
    """

    problem: object
    method: str
    t: np.ndarray
    params: np.ndarray
    param_names: list
    start: np.ndarray
    end: np.ndarray
    components: list
    axes: list
    grid_shape: tuple | None
    values: dict
    status: np.ndarray
    reason: np.ndarray
    newton: np.ndarray
    errors: dict

    @property
    def ok(self) -> np.ndarray:
        return self.status == "ok"

    def to_dataset(self):
        return to_dataset(self)


def estimate(problem, method: str, dt: float, ncases: int, keep=None, t_end=None, *, errors: bool = True, workers: int | None = None,
             measure: bool = False) -> dict:
    """Memory of the result and arithmetic of a sweep, before it runs:
    ``{"points": T, "bytes": ..., "steps": ...}`` (Python integers: a grid
    of any size is counted, never enumerated).

    With ``measure=True`` also ``"seconds"``: the wall time of the sweep on
    ``workers`` threads (default: the cores), from one solve of the problem
    itself timed by the path every case takes (after a first, untimed solve
    that loads the kernels), with its exact inverse on the grid when
    ``errors``.  The cases of a sweep differ in their values only, so they
    cost about the same; the threads scale by :data:`THREAD_EFFICIENCY`.
    """
    t = time_grid(problem.reference, dt, t_end)
    spec = METHOD_SPECS[method]
    n = len(formulation(problem, spec.form).names) if keep is None else len(keep)
    ncases = int(ncases)
    out = {"points": int(t.size), "bytes": 8 * ncases * int(t.size) * n, "steps": ncases * (int(t.size) - 1)}
    if measure:
        import time

        integ = get_integrator(spec.integrator)
        best = math.inf
        for k in range(3):
            t_start = time.perf_counter()
            sol = _integrate_on(case(problem), integ, spec.form, t)  # as a case: nothing of the problem's own solves kept
            if errors and integ.kind != "algebraic":
                sol._exact(t)
            if k:
                best = min(best, time.perf_counter() - t_start)
        nw = max(1, int(workers or os.cpu_count() or 1))
        out["seconds"] = best * ncases / (1 + (nw - 1) * THREAD_EFFICIENCY)
    return out


#: What a second thread adds to the first (measured: 10,000 rotary cases on
#: two cores ran 1.8x faster than on one, bench/sweep.py).
THREAD_EFFICIENCY = 0.8


def sweep(
    problem,
    method: str | None = None,
    dt: float = 0.1,
    params: Mapping | None = None,
    maneuvers: Mapping | None = None,
    *,
    grid: bool = True,
    t_end: float | None = None,
    keep=None,
    errors: bool = True,
    workers: int | None = None,
    chunk: int | None = None,
    scheduler=None,
    progress=None,
    max_memory: float | None = None,
) -> SweepResult:
    """Solve ``problem`` with ``method`` for many parameter sets and maneuvers.

    Parameters
    ----------
    problem : CraneProblem or ServoProblem
        Differentially flat, with a reference; for a sweep over maneuvers a
        straight-line :func:`~servodae.rest_to_rest` reference (its profile
        is kept, the start and end points vary).
    method : str, optional
        A key of :data:`servodae.METHOD_SPECS`; default as for
        :func:`~servodae.solve` (be-redundant for a crane, be-minimal for a
        servo problem).
    dt : float
        Step size.
    params : mapping, optional
        Parameter name -> 1-d values, e.g. ``{"m": np.linspace(50, 200, 16)}``.
    maneuvers : mapping, optional
        ``{"start": ..., "end": ...}``, each either a mapping component name
        (``x``, ``y``, ``z`` for a crane) -> 1-d values (an axis of the
        grid; the other components as in the problem), or an array of
        points, shape (K, a) (start and end arrays paired row by row).
    grid : bool
        ``True``: every combination of the swept values (Cartesian product,
        the first axis slowest); ``False``: the values taken together, case
        by case (all of the same length, e.g. Monte-Carlo samples).
    t_end : float, optional
    keep : sequence of str, optional
        The quantities to store (default: all of the method's); the memory
        is ``8 * cases * len(t) * len(keep)`` bytes.
    errors : bool
        Also solve the exact inverse on the grid per case and store the
        max-norm errors ``err_<name>``.
    workers : int, optional
        Threads (default: the number of cores), or Dask workers of the local cluster.
    chunk : int, optional
        Cases per thread task or Dask task.
    scheduler : None, "local", str or distributed.Client
        ``None``: threads in this process; ``"local"``: an embedded
        ``distributed.LocalCluster`` with ``workers`` processes of one
        thread; an address ``"tcp://..."``: that scheduler; or a client.
    progress : callable or bool, optional
        ``progress(n)`` is called with the number of cases done after each
        chunk; ``True`` shows a tqdm progress bar.
    max_memory : float, optional
        Refuse (:class:`~servodae.ParameterError`, before any case is made)
        a sweep whose result needs more bytes; default: 80 % of the
        machine's memory.

    Returns
    -------
    SweepResult
        ``values[name]`` of shape (cases, len(t)); ``status``, ``reason``,
        ``newton`` and ``errors[name]`` per case (NaN for a failed case).

    Examples
    --------
    >>> import numpy as np, servodae
    >>> res = servodae.sweep(servodae.models.planar(), "be-redundant", 0.1, params={"m": [50.0, 100.0]},
    ...                      maneuvers={"start": {"z": [-4.0, -3.0]}})
    >>> res.status.tolist(), res.values["M_w"].shape
    (['ok', 'ok', 'ok', 'ok'], (4, 31))
    """
    if method is None:
        method = default_method(problem)
    if method not in METHOD_SPECS:
        raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHOD_SPECS)}")
    t = time_grid(problem.reference, dt, t_end)
    if isinstance(keep, str):
        keep = [keep]  # one name, not its characters
    for name, value in (("workers", workers), ("chunk", chunk)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1):
            raise ParameterError(f"{name} = {value!r} must be a positive integer (or None for the default)")
    if scheduler is not None and not isinstance(scheduler, str) and not hasattr(scheduler, "submit"):
        raise ParameterError(
            f"scheduler = {scheduler!r} is not a scheduler: give None (threads), 'local', an address 'tcp://host:port' or a distributed.Client"
        )
    _check_reference_once(problem)  # model and reference checks, once
    axes = _axes(problem, params, maneuvers)
    _check_size(problem, method, t, axes, grid, keep, max_memory)
    par, start, end, _, sizes = _cases(problem, axes, grid)
    vary = any(kind != "param" for kind, _, _ in axes)
    plan = _Plan(problem, method, t, None if keep is None else tuple(keep), bool(errors), vary)
    K = par.shape[0]
    nw = max(1, int(workers or os.cpu_count() or 1))
    size = int(chunk or max(1, min(256, math.ceil(K / (4 * nw)))))
    bounds = [(a, min(a + size, K)) for a in range(0, K, size)]
    bar = None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=K, unit="case", desc=f"sweep {problem.name}")
        report = bar.update
    elif callable(progress):
        done = [0]

        def report(n):
            done[0] += n
            progress(done[0])

    else:

        def report(n):
            return None

    try:
        if scheduler is None:
            eng = _engine(plan)
            parts = _run_threads(eng, par, start, end, bounds, nw, report)
        else:
            parts = _run_dask(plan, par, start, end, bounds, scheduler, nw, report)
    finally:
        if bar is not None:
            bar.close()
    if parts[0].get("whole"):
        values = parts[0]["values"]
    else:
        values = {n: np.concatenate([p["values"][n] for p in parts]) for n in parts[0]["values"]}
    errs = {n: np.concatenate([p["errors"][n] for p in parts]) for n in parts[0]["errors"]}
    status = np.concatenate([p["status"] for p in parts]).astype(str)
    reason = np.concatenate([p["reason"] for p in parts]).astype(str)
    newton = np.concatenate([p["newton"] for p in parts])
    return SweepResult(
        problem, method, t, par, [s.name for s in problem.param_symbols], start, end, _component_names(problem),
        [(kind, name) for kind, name, _ in axes], tuple(sizes) if grid else None, values, status, reason, newton, errs,
    )


def _physical_memory() -> float:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 16e9


def _check_size(problem, method, t, axes, grid, keep, max_memory) -> None:
    """Count the cases with Python integers (four axes of 65536 values are
    2^64 cases, which int64 takes for 0) and refuse a result that cannot fit
    before anything is enumerated."""
    sizes = [_axis_len(a) for a in axes]
    ncases = math.prod(sizes) if grid else (sizes[0] if sizes else 1)
    spec = METHOD_SPECS[method]
    nkeep = len(formulation(problem, spec.form).names) if keep is None else len(keep)
    need = 8 * ncases * (int(t.size) * nkeep + len(problem.param_symbols) + 2 * problem.a)
    limit = 0.8 * _physical_memory() if max_memory is None else float(max_memory)
    if need > limit:
        gb = need / 1e9
        raise ParameterError(
            f"the sweep has {ncases} cases x {t.size} points x {nkeep} quantities: its result needs "
            f"{gb:.3g} GB, more than the {limit / 1e9:.3g} GB allowed (max_memory); sweep fewer values, "
            "a larger dt, or keep fewer quantities (keep=[...])"
        )


def _run_threads(eng, par, start, end, bounds, nw, report) -> list:
    # every chunk writes into its rows of the result: no copy of the whole at the end
    values = {n: np.empty((par.shape[0], eng.t.size)) for n in eng.keep}
    parts = [None] * len(bounds)

    stop = threading.Event()

    def run(a, b):
        return eng.run(par[a:b], start[a:b], end[a:b], {n: v[a:b] for n, v in values.items()}, stop)

    if nw == 1 or len(bounds) == 1:
        for i, (a, b) in enumerate(bounds):
            parts[i] = run(a, b)
            report(b - a)
    else:
        pool = ThreadPoolExecutor(nw)
        try:
            futs = {pool.submit(run, a, b): i for i, (a, b) in enumerate(bounds)}
            for fut in as_completed(futs):
                i = futs[fut]
                parts[i] = fut.result()
                report(bounds[i][1] - bounds[i][0])
        except BaseException:
            # Ctrl-C, SIGTERM (raised like it by the command line), a failure:
            # the queued chunks are dropped and the running ones end after
            # their current case, instead of the pool waiting for every chunk
            stop.set()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
    parts[0] = dict(parts[0], values=values, whole=True)
    return parts


def _run_dask(plan, par, start, end, bounds, scheduler, nw, report) -> list:
    try:
        from distributed import Client, LocalCluster, as_completed as dask_completed
    except ImportError:  # pragma: no cover - the dependency is declared
        raise ModelError("scheduler= needs dask.distributed: pip install 'dask[distributed]'") from None
    own = []
    if scheduler == "local":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cluster = LocalCluster(n_workers=nw, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
        own = [client, cluster]
    elif isinstance(scheduler, str):
        client = Client(scheduler)
        own = [client]
    else:
        client = scheduler
    try:
        blob = pickle.dumps(dataclasses.replace(plan, problem=_portable(plan.problem)))
        key = plan.key()
        blob_f = client.scatter(blob, broadcast=True, hash=False)
        futs = [client.submit(_remote_chunk, blob_f, key, par[a:b], start[a:b], end[a:b], pure=False) for a, b in bounds]
        index = {f.key: i for i, f in enumerate(futs)}
        parts = [None] * len(bounds)
        for fut, part in dask_completed(futs, with_results=True):  # gathered in batches
            i = index[fut.key]
            parts[i] = part
            report(bounds[i][1] - bounds[i][0])
        return parts
    finally:
        for obj in own:
            obj.close()


# -- results ----------------------------------------------------------------------------


def _unit(problem, name: str) -> str:
    units = problem.units  # the presentation's, else inferred from the equations: servo problems too
    if name in units:
        return units[name]
    for suffix, per in (("_dot", "/s"), ("_hat", "/s"), ("_tilde", "/s^2")):
        if name.endswith(suffix) and name[: -len(suffix)] in units:
            return units[name[: -len(suffix)]] + per
    return ""


def to_dataset(res: SweepResult):
    """The result as an :class:`xarray.Dataset`: dimensions ``(case, time)``,
    every quantity by name with its unit, the swept parameters and the
    maneuvers' start and end points as coordinates of ``case``, per case
    ``status``, ``reason``, ``newton`` and ``err_<name>``."""
    try:
        import xarray as xr
    except ImportError:
        raise ModelError("the Dataset of a sweep needs xarray: pip install 'servodae[data]'") from None

    p = res.problem
    coords = {"time": ("time", res.t, {"units": "s"}), "case": ("case", np.arange(res.status.size))}
    swept = {name for kind, name in res.axes if kind == "param"}
    for j, n in enumerate(res.param_names):
        if n in swept:
            coords[n] = ("case", res.params[:, j], {"units": _unit(p, n), "long_name": f"parameter {n}"})
    for j, c in enumerate(res.components):
        u = _unit(p, c)
        coords[f"{c}_start"] = ("case", res.start[:, j], {"units": u, "long_name": f"{c} at the start of the maneuver"})
        coords[f"{c}_end"] = ("case", res.end[:, j], {"units": u, "long_name": f"{c} at the end of the maneuver"})
    data = {}
    for n, v in res.values.items():
        data[n] = (("case", "time"), v, {"units": _unit(p, n)})
    for n, v in res.errors.items():
        data[f"err_{n}"] = ("case", v, {"units": _unit(p, n), "long_name": f"max |{n} - {n}_REF| over time"})
    data["status"] = ("case", res.status.astype(str), {"values": " ".join(STATUSES)})
    data["reason"] = ("case", res.reason.astype(str))
    data["newton"] = ("case", res.newton, {"long_name": "Newton iterations"})
    controls = [s.name for s in p.u]
    attrs = {
        "model": p.name,
        "method": res.method,
        "dt": float(res.t[1] - res.t[0]) if res.t.size > 1 else 0.0,
        "controls": " ".join(controls),
        "axes": " ".join(f"{name}_{kind}" if kind in ("start", "end") else name for kind, name in res.axes),
        "grid_shape": list(res.grid_shape) if res.grid_shape else [],
        "cases_ok": int(np.sum(res.ok)),
        "source": "servodae.sweep",
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


def write_dataset(ds, path) -> None:
    """Write the dataset atomically: netCDF (``.nc``, scipy engine) or Zarr (``.zarr``)."""
    from ..io import atomic_path

    path = os.fspath(path)
    if path.endswith(".zarr"):
        raise ModelError(f"{path}: Zarr output needs the zarr package, which servodae does not install; write a .nc file")
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="scipy")
