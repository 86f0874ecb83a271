"""Solve plans: ``servodae solve`` of a catalogue model without SymPy once it
has run before.

A whole ``servodae solve rotary --method be-redundant --dt 1e-3`` with every
kernel cached took 1.4 s, of which importing SymPy and building the model
and its checks took two thirds (``bench/startup.py``): the model is
symbolic, and so are the checks that depend on the model and the maneuver
alone (feasibility, Assumption 1, the consistent start).  None of that
depends on the step size.  So the first solve of a *recipe* -- a catalogue
model, the options that make its maneuver (``--from``, ``--to``,
``--duration``) and the method -- keeps what the step-size-dependent part
needs, as plain numbers and names, in a sealed pickle ``plan_<sha>.pkl`` in
the kernel cache (:func:`servodae.cachedir.cache_dir`):

* the problem's names (coordinates, controls, multipliers), description,
  parameter values, reference trajectory and the units of its quantities;
* the metadata records of the formulations it ran (the method's and the
  flat form of the exact inverse), which name their compiled kernels;
* the consistent start of the method's formulation at ``t0`` and the Newton
  start of the exact inverse.

A later solve of the same recipe, at any step size and end time, runs the
same code -- :func:`servodae.solving._integrate_on`, the round-off floor
check, the exact inverse on the grid, the errors between the grid points,
the CSV -- on a :class:`PlannedProblem` that stands in for the model, and
prints what the first run would print, byte for byte
(``tests/test_plan.py``).  What it skips are the checks whose outcome the
recipe decides: a plan is written only after the full path has passed them
and solved, and its key hashes the package's source, so that a change of
the code makes a new plan.  Whatever goes wrong in a planned solve (a step
size at which Newton fails, a damaged plan) sends the command down the full
path, which says what is wrong as before.  ``SERVODAE_PLANS=0`` turns plans
off.

Nothing here imports SymPy (or Numba, with the C kernels).
"""

from __future__ import annotations

import hashlib
import os
import pickle
import sys
import warnings
from pathlib import Path

import numpy as np

from .cachedir import CacheWarning, cache_dir, read_pickle, write_pickle
from .reference import FlatReference

__all__ = ["PlannedProblem", "PlannedReference", "SolvePlan", "recipe_key", "load_plan", "record_plan", "planned_solve", "plans_enabled"]

FORMAT = "servodae solve plan 1"
_SOURCE_HASH: str | None = None


def plans_enabled() -> bool:
    """Plans are used and written unless ``SERVODAE_PLANS=0``."""
    return os.environ.get("SERVODAE_PLANS", "1").strip() not in ("0", "no", "off", "false")


def _source_hash() -> str:
    """SHA-256 of every source file of the package: a plan is valid for the
    code that wrote it only."""
    global _SOURCE_HASH
    if _SOURCE_HASH is None:
        h = hashlib.sha256()
        root = Path(__file__).resolve().parent
        for f in sorted(root.rglob("*")):
            if f.suffix in (".py", ".c") and "__pycache__" not in f.parts:
                h.update(str(f.relative_to(root)).encode())
                h.update(f.read_bytes())
        _SOURCE_HASH = h.hexdigest()
    return _SOURCE_HASH


def recipe_key(model: str, start, end, duration, method: str | None) -> str:
    """The key of a recipe: everything that decides the problem and its
    method, the package's source and the versions of Python and NumPy (the
    plan is a pickle)."""
    parts = [FORMAT, model, repr(start), repr(end), repr(duration), repr(method), _source_hash(), sys.version, np.__version__]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:24]


def _path(key: str) -> Path:
    return cache_dir() / f"plan_{key}.pkl"


class _Named:
    """A quantity's name where the numerical code asks for ``symbol.name``."""

    __slots__ = ("name",)

    def __init__(self, name: str):
        self.name = name

    def __repr__(self) -> str:
        return self.name


class PlannedProblem:
    """What a solve needs of a problem, without its symbolic model: names,
    parameter values, the reference, the formulations' records and the
    consistent starts (see the module docstring).  ``planned`` tells the
    numerical code (formulations, references, solving) to take them from
    here instead of deriving them."""

    planned = True
    minimal = None  # the reference's minimal coordinates are not completed (no output uses them)

    def __init__(self, crane, records: dict, starts: dict, flat_guess: np.ndarray, units: dict):
        self.kind = crane.kind
        self.name = crane.name
        self.description = getattr(crane, "description", "")
        self.a = crane.a
        for g in ("p", "x", "mu", "u", "lam"):  # the groups its kind has, by their own names
            if hasattr(crane, g):
                setattr(self, g, [_Named(s.name) for s in getattr(crane, g)])
        # the one problem interface (servodae.problems.ProblemBase), by name
        for g in ("coordinates", "driven_coordinates", "controls", "multipliers"):
            setattr(self, g, tuple(_Named(s.name) for s in getattr(crane, g)))
        self.output_names = tuple(crane.output_names)
        self.default_method = crane.default_method
        self.reference = crane.reference
        self._params = np.array(crane.param_values(), dtype=float)
        self.records = records
        self.starts = starts  # form -> (t0, y0)
        self.flat_guess = np.array(flat_guess, dtype=float)
        self.units = dict(units)
        self.__dict__["_runtime"] = {}

    # -- what ProblemBase provides -------------------------------------------------
    def param_values(self) -> np.ndarray:
        return self._params.copy()

    def reference_jets(self, t, order: int = 4) -> np.ndarray:
        return self.reference.jets(np.atleast_1d(np.asarray(t, dtype=float)), order)

    def cache(self, name: str, build):
        rt = self.__dict__["_runtime"]
        if name not in rt:
            rt[name] = build()
        return rt[name]

    # -- what the plan keeps -------------------------------------------------------
    def formulation(self, form: str):
        """The formulation ``form``, bound from its record (no derivation)."""
        from .formulations import Formulation

        forms = self.cache("_formulations", dict)
        if form not in forms:
            if form not in self.records:
                raise KeyError(f"the plan of {self.name!r} has no formulation {form!r}")
            forms[form] = Formulation.from_record(self, form, self.records[form])
        return forms[form]

    def exact_reference(self):
        """The flat reference (13) on the plan's flat formulation."""
        return self.cache("_exact_reference", lambda: PlannedReference(self))

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_runtime"] = {}  # formulations hold loaded libraries
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)


class PlannedReference(FlatReference):
    """:class:`~servodae.FlatReference` of a :class:`PlannedProblem`: the
    block solve on its flat formulation, from the Newton guess and the
    consistent starts the plan keeps (deriving them needs the symbolic
    model)."""

    def __init__(self, problem: PlannedProblem):  # FlatReference.__init__ checks a symbolic problem
        self.crane = problem
        self.form = problem.formulation("flat")

    def _guess(self) -> np.ndarray:
        return self.crane.flat_guess.copy()

    def start(self, form, t0: float) -> np.ndarray:
        t_rec, y0 = self.crane.starts[form.form]
        if t0 != t_rec:
            raise KeyError(f"the plan's start of {form.form!r} is at t = {t_rec}, not {t0}")
        return np.array(y0, dtype=float)


class SolvePlan:
    """A recipe's :class:`PlannedProblem` with its method (name, integrator,
    form, the description the command prints) and the size of a solution
    row (the memory estimate before a solve)."""

    def __init__(self, problem: PlannedProblem, method: str, integrator: str, form: str, description: str, unknowns: int):
        self.format = FORMAT
        self.problem = problem
        self.method = method
        self.integrator = integrator
        self.form = form
        self.description = description
        self.unknowns = unknowns


def load_plan(key: str) -> SolvePlan | None:
    """The plan of ``key``, or ``None`` (none yet, plans off, or a damaged
    plan: removed with one :class:`CacheWarning`, and the full path runs)."""
    if not plans_enabled():
        return None
    path = _path(key)
    if not path.exists():
        return None
    plan, why = read_pickle(path)
    if why is None and not (isinstance(plan, SolvePlan) and plan.format == FORMAT):
        why = f"not a solve plan of this version: {type(plan).__name__}"
    if why is not None:
        warnings.warn(f"solve plan {path} is damaged ({why}); it is made again", CacheWarning, stacklevel=2)
        path.unlink(missing_ok=True)
        return None
    return plan


def record_plan(key: str, crane, spec, unknowns: int, units: dict) -> None:
    """Keep the plan of a recipe whose full solve has just succeeded: only
    for a flat problem (its exact inverse a :class:`~servodae.FlatReference`);
    a cache that cannot be written keeps nothing (the next run takes the
    full path again)."""
    if not plans_enabled():
        return
    from .formulations import formulation
    from .reference import exact_reference

    ref = exact_reference(crane)
    if type(ref) is not FlatReference or getattr(crane, "planned", False):
        return
    forms = {spec.form, "flat"}
    records = {name: formulation(crane, name).record for name in forms}
    starts = {}
    if spec.form != "flat":
        f = formulation(crane, spec.form)
        t0 = float(crane.reference.t0)
        starts[spec.form] = (t0, ref.start(f, t0))
    problem = PlannedProblem(crane, records, starts, ref._guess(), units)
    plan = SolvePlan(problem, spec.name, spec.integrator, spec.form, spec.description, unknowns)
    try:
        write_pickle(_path(key), plan)
    except (OSError, TypeError, AttributeError, pickle.PicklingError):
        pass  # a read-only cache, a reference that does not pickle: the next run takes the full path


def planned_solve(plan: SolvePlan, dt: float, t_end: float | None = None, strict: bool = False):
    """The :class:`~servodae.Solution` of the plan's method at step ``dt``:
    what :func:`servodae.solve` computes for the recipe's problem, by the
    same functions, without the checks the recipe decided."""
    from .solving import _check_roundoff, _integrate_on, time_grid

    problem = plan.problem
    t = time_grid(problem.reference, dt, t_end)
    sol = _integrate_on(problem, plan.integrator, plan.form, t)
    _check_roundoff(sol, plan.method, strict)
    return sol
