"""The one place that composes problem -> formulation -> consistent start ->
integrator -> :class:`~servodae.Solution`.

The method names users type (``--method``) are derived from the two
registries, :data:`servodae.reductions.REDUCTIONS` (each reduction names the
integrators it is meant for) and :data:`servodae.integrators.INTEGRATORS`:
:data:`METHOD_SPECS` is computed from them, never kept by hand.
"""

from __future__ import annotations

import copy
import math
import numbers
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .errors import ConvergenceError, InconsistentInitialValuesError, ModelError, ParameterError, ServoDAEError, Status
from .formulations import Formulation, formulation
from .integrators import INTEGRATORS, IntegrationFailure, Integrator, get_integrator
from .reference import InternalDynamicsReference, StableInverse, exact_reference
from .solution import Solution

__all__ = [
    "MethodSpec",
    "METHOD_SPECS",
    "RoundoffFloor",
    "RoundoffWarning",
    "solve",
    "integrate",
    "flat_solution",
    "roundoff_floor",
    "default_method",
    "time_grid",
    "case",
]


@dataclass(frozen=True)
class MethodSpec:
    """A method users can name: an integrator (key of
    :data:`~servodae.integrators.INTEGRATORS`) on a formulation (key of
    :data:`~servodae.reductions.REDUCTIONS`)."""

    name: str
    integrator: str
    form: str
    description: str


def _describe(integrator: Integrator, form: str) -> str:
    from .reductions import REDUCTIONS

    red = REDUCTIONS[form]
    if integrator.kind == "algebraic":
        return f"exact inverse from the {red.description} (REF)"
    o = integrator.orders
    orders = f"orders {o['positions']}/{o['velocities']}/{o['index3']} (positions/velocities/controls on index 3)"
    return f"{integrator.name} on the {red.description}; {orders}"


_SPECS: dict = {}


def _method_specs() -> dict[str, MethodSpec]:
    from .reductions import REDUCTIONS

    # made again when a registry changes (a reduction or integrator registered at run time)
    key = (tuple((form, id(red), len(red.methods)) for form, red in REDUCTIONS.items()), tuple((k, id(v)) for k, v in INTEGRATORS.items()))
    if _SPECS.get("key") != key:
        _SPECS["key"], _SPECS["specs"] = key, _build_specs(REDUCTIONS)
    return _SPECS["specs"]


def _build_specs(REDUCTIONS) -> dict[str, MethodSpec]:
    specs = {}
    for form, red in REDUCTIONS.items():
        for key, name in red.methods.items():
            if key not in INTEGRATORS:
                raise ValueError(f"reduction {form!r} names an unknown integrator {key!r}")
            specs[name] = MethodSpec(name, key, form, _describe(get_integrator(key), form))
    return specs


class _MethodTable(Mapping):
    """A live view of the registries: a reduction or integrator registered at
    run time appears here at once."""

    def __getitem__(self, name: str) -> MethodSpec:
        return _method_specs()[name]

    def __iter__(self):
        return iter(_method_specs())

    def __len__(self) -> int:
        return len(_method_specs())

    def __repr__(self) -> str:
        return f"METHOD_SPECS({list(self)})"


#: Method name -> what it runs; derived from the registries.
METHOD_SPECS: Mapping[str, MethodSpec] = _MethodTable()


def time_grid(reference, dt: float, t_end: float | None = None) -> np.ndarray:
    """The fixed-step grid ``t0, t0 + dt, ..., t_end`` (default ``t_end``:
    the end of the reference); ``t_end - t0`` must be a multiple of ``dt``."""
    if isinstance(dt, bool) or not (isinstance(dt, numbers.Real) and math.isfinite(dt) and dt > 0):
        shown = f"{float(dt):g}" if isinstance(dt, numbers.Real) and not isinstance(dt, bool) else repr(dt)
        raise ValueError(f"step size dt = {shown} must be a positive number")
    if isinstance(dt, np.floating) and np.finfo(dt).bits < 64:
        dt = float(str(dt))  # np.float32(0.1) means 0.1, not 0.100000001490116
    dt = float(dt)
    if reference is None:
        raise ModelError("the problem has no reference trajectory; give it one (reference=servodae.rest_to_rest(...)) or use with_reference()")
    t0 = reference.t0
    t_end = reference.tf if t_end is None else float(t_end)
    span = t_end - t0
    if not span > 0:
        raise ValueError(f"t_end = {t_end} must be after t0 = {t0}")
    nsteps = int(round(span / dt))
    if nsteps < 1 or abs(nsteps * dt - span) > 1e-9 * max(span, 1.0):
        raise ValueError(f"t_end - t0 = {span:g} s is not a multiple of dt = {dt:g} s; choose dt = {span / max(nsteps, 1):.6g}")
    return t0 + dt * np.arange(nsteps + 1)


def _check_reference_once(problem) -> None:
    """Cheap checks on the reference alone (cable tension, smoothness,
    masses), once per problem, reference, parameters and guess: they give the
    right message before Newton could wander to the mirror branch."""
    if getattr(problem, "planned", False):
        return  # a plan exists only for a problem whose checks passed (servodae.plan)
    from .analysis import check_feasibility

    key = (tuple(problem.param_values()), tuple(sorted((s.name, v) for s, v in problem.initial_guess.items())))
    seen = getattr(problem, "_feasible_reference", None)
    if seen is None or seen[0] is not problem.reference or seen[1] != key:
        check_feasibility(problem, reference_only=True)
        if getattr(problem.reference, "error_bound", None) is not None:  # a sampled path: its bound in the controls
            from .analysis.bounds import check_control_bounds

            check_control_bounds(problem)
        problem._feasible_reference = (problem.reference, key)


def integrate(problem, integrator: str | Integrator, form: str | Formulation, dt: float, t_end: float | None = None, initial=None) -> Solution:
    """Integrate formulation ``form`` of ``problem`` with ``integrator``.

    The exact inverse gives the consistent initial values at ``t0``; on the
    whole grid it is the solution's reference ("REF"), solved once, when the
    solution is first asked for it (``Solution.reference()``, ``errors()``).

    Parameters
    ----------
    problem : CraneProblem
    integrator : str or Integrator
        A key of :data:`~servodae.integrators.INTEGRATORS` or an instance.
    form : str or Formulation
        A key of :data:`~servodae.reductions.REDUCTIONS` or a formulation of ``problem``.
    dt : float
        Step size; ``t_end - t0`` must be a multiple of it.
    t_end : float, optional
        Default: the end of the reference.
    initial : dict, optional
        Initial values ``name -> value``; checked against the consistent
        values computed from the servo constraints and hidden constraints.
    """
    return _integrate_on(problem, integrator, form, time_grid(problem.reference, dt, t_end), initial)


def _explain_failure(problem) -> None:
    """After a failed solve of a crane: raise the clearer error of
    :func:`~servodae.check_feasibility` if the path is infeasible (a rope
    length through zero, Assumption 1 failing); not for a servo problem, nor
    for a plan's problem, whose checks passed (:mod:`servodae.plan`)."""
    if not getattr(problem, "planned", False):
        from .analysis import check_feasibility

        check_feasibility(problem)


def _integrate_on(problem, integrator, form, t: np.ndarray, initial=None) -> Solution:
    integ = get_integrator(integrator) if isinstance(integrator, str) else integrator
    f = formulation(problem, form) if isinstance(form, str) else form
    ref = exact_reference(problem)
    if isinstance(ref, InternalDynamicsReference) and initial:
        # the internal states are free: the user's values set them, the rest is checked
        ref.initial = {k: v for k, v in initial.items() if k in ref.form.variable_names[: 2 * ref.nq]}
        initial = {k: v for k, v in initial.items() if k not in ref.initial}
    if isinstance(ref, StableInverse) and not (integ.kind == "algebraic" and f is ref.form):
        # non-minimum phase: the method's discretization over the extended horizon as one
        # boundary-value problem (stepping from t0 diverges), against the bounded solution
        from .stable_stepping import TABLEAUS, time_stepping_on

        offered = [k for k, v in METHOD_SPECS.items() if v.integrator in TABLEAUS]
        return time_stepping_on(problem, integ, f, t, method=integ.name.lower(), methods=offered)
    try:
        if integ.kind == "algebraic" and f is ref.form:
            # the reference is this method's result: one solve on the grid (the extended one of a stable inverse)
            t, Y, gam = ref.solve(t)
            values = ref.form.named(Y, gam)
            if initial:
                _check_initial(f, Y[0], initial)
            return Solution(t, values, problem, f, integ, None, reference=values)
        y0 = ref.start(f, t[0])  # the consistent start; the whole reference only when asked for
    except IntegrationFailure:
        _explain_failure(problem)
        raise
    if initial:
        _check_initial(f, y0, initial)
    gam = f.jets(t)
    try:
        # an algebraic solver on a form of its own: pointwise from the consistent start
        Y, stats = integ.solve(f, t, y0, gam) if integ.kind == "algebraic" else integ.integrate(f, t, y0, gam)
    except IntegrationFailure as failure:
        if failure.status is Status.CONDITION_FAILED:
            # the exact solution decides: an infeasible path or a Newton jump
            ref.solve([failure.time])
        raise
    return Solution(t, f.named(Y, gam), problem, f, integ, stats, exact=ref)


# --- the round-off floor ----------------------------------------------------------

#: Grids with fewer steps are not checked for the round-off floor: their
#: truncation error dominates it by far on any reasonably scaled problem.
FLOOR_MIN_STEPS = 1000
#: Steps of the coarse solve that measures the truncation constant.
FLOOR_COARSE_STEPS = 400
#: Grid points at which the requested solve is compared with the exact inverse.
FLOOR_SAMPLES = 2001
#: The requested step is "below the floor" when a coarser one would at least
#: divide the error by this factor.
FLOOR_GAIN = 2.0


class RoundoffWarning(RuntimeWarning):
    """The requested step size is below the round-off floor: a coarser step
    gives more accurate controls."""


@dataclass(frozen=True)
class RoundoffFloor:
    """The error model ``E(dt) = C_trunc dt^p + C_round eps / dt^k`` of one
    quantity, fitted to a solve, and the step ``best_dt`` that minimizes it.

    Attributes
    ----------
    quantity : str
        The control (or multiplier) the figures are for.
    dt : float
        The step of the solve.
    error : float
        Its max error against the exact inverse, measured at ``samples``
        grid points.
    order, k : int
        ``p``, the integrator's order in the index-3 variables, and ``k =
        index - 1``, the power of ``1/dt`` by which the formulation amplifies
        round-off.
    c_trunc, c_round : float
        The fitted constants.
    best_dt, best_error : float
        ``argmin E`` and ``E(best_dt)``.
    """

    quantity: str
    dt: float
    error: float
    order: int
    k: int
    c_trunc: float
    c_round: float
    best_dt: float
    best_error: float
    samples: int = 0

    @property
    def below(self) -> bool:
        """Whether ``dt`` is below the floor: a coarser step would divide the
        error by at least :data:`FLOOR_GAIN`."""
        return self.dt < self.best_dt and self.error > FLOOR_GAIN * self.best_error

    def model(self, dt: float) -> float:
        """The fitted ``E(dt)``."""
        return self.c_trunc * dt**self.order + self.c_round * float(np.finfo(float).eps) / dt**self.k

    def suggested_dt(self, span: float) -> float:
        """A round step near :attr:`best_dt` (1, 2, 2.5 or 5 times a power of
        ten) that divides ``span``, else ``span / n`` for the nearest ``n``."""
        j = math.floor(math.log10(self.best_dt))
        cands = [m * 10.0**e for e in (j - 1, j, j + 1) for m in (1.0, 2.0, 2.5, 5.0)]
        fits = [c for c in cands if abs(round(span / c) * c - span) <= 1e-9 * span]
        if fits:
            return float(f"{min(fits, key=self.model):.12g}")
        return span / max(1, round(span / self.best_dt))

    def message(self, problem, method: str, span: float) -> str:
        h = self.suggested_dt(span)
        return (
            f"dt = {self.dt:g} s is below the round-off floor of {method} on {problem.name!r}: {self.quantity} has the error "
            f"{self.error:.3g} at this step (at {self.samples} grid points), against about {self.model(h):.2g} at dt = {h:.12g} s "
            f"(round-off in the index-{self.k + 1} variables grows like eps/dt^{self.k}, the truncation error like "
            f"{'dt' if self.order == 1 else f'dt^{self.order}'}); use dt = {h:.12g} s"
        )


def roundoff_floor(sol: Solution, coarse_steps: int = FLOOR_COARSE_STEPS, samples: int = FLOOR_SAMPLES) -> RoundoffFloor | None:
    r"""Fit the error model of a time-stepping solve and find its best step.

    The error of a quantity of differentiation index 3 (controls,
    multipliers) computed with step ``dt`` by a method of order ``p`` is

    .. math:: E(dt) \approx C_\mathrm{trunc} \, dt^p + C_\mathrm{round} \, \varepsilon / dt^{k},

    ``k = index - 1``: the discrete equations recover them from the
    positions by ``k`` divided differences, which amplify the rounding
    errors ``eps |q|`` of the positions -- and those of the reference
    ``gamma(t)`` itself, which fix the positions -- by ``dt^-k`` (Hairer, Lubich, Roche,
    *The Numerical Solution of Differential-Algebraic Systems by Runge-Kutta
    Methods*, Lecture Notes in Math. 1409, 1989, Sect. 7; Hairer & Wanner,
    *Solving ODEs II*, Sect. VII.3).  ``C_trunc`` is measured by a cheap solve
    on ``coarse_steps`` steps, where round-off is negligible, and the error
    of ``sol`` against the exact inverse gives ``C_round``; ``E`` is smallest
    at

    .. math:: dt^* = \left(\frac{k C_\mathrm{round} \varepsilon}{p C_\mathrm{trunc}}\right)^{1/(p + k)}.

    Parameters
    ----------
    sol : Solution
        Of a time-stepping method, with a flat (pointwise exact) reference.
    coarse_steps : int, optional
        Steps of the calibration solve.
    samples : int, optional
        Grid points of ``sol`` compared with the exact inverse.

    Returns
    -------
    RoundoffFloor or None
        For the control whose error is furthest above its floor; ``None``
        when the check does not apply (algebraic method, index-1
        formulation, internal dynamics, a grid not finer than the
        calibration) or the calibration solve fails.
    """
    integ, f, problem, t = sol.method, sol.formulation, sol.problem, sol.t
    if integ is None or integ.kind == "algebraic" or f is None or t.size - 1 <= 2 * coarse_steps:
        return None
    k = int(getattr(f, "index", 1)) - 1
    p = int(integ.orders.get("index3", 0))
    if k < 1 or p < 1:
        return None
    exact = getattr(sol, "_exact", None) or exact_reference(problem)
    if isinstance(exact, InternalDynamicsReference):
        return None  # its reference is itself integrated: no pointwise exact values
    names = [s.name for s in problem.u]
    calibration = _calibration(sol, exact, coarse_steps)
    if calibration is None:
        return None
    dt_c, coarse_errors = calibration
    try:
        idx = np.unique(np.linspace(0, t.size - 1, min(samples, t.size)).round().astype(int))
        ref = exact(t[idx])
    except ServoDAEError:
        return None
    eps = float(np.finfo(float).eps)
    dt = float(t[1] - t[0])
    worst = None
    for n in names:
        e_c = coarse_errors[n]
        e = float(np.max(np.abs(sol[n][idx] - ref[n])))
        if not (np.isfinite(e) and np.isfinite(e_c)) or e_c == 0.0:
            continue
        c_trunc = e_c / dt_c**p
        trunc = c_trunc * dt**p
        # round-off shows only where the error exceeds the truncation model
        c_round = max(e - trunc, 0.0) * dt**k / eps if e > FLOOR_GAIN * trunc else 0.0
        if c_round > 0:
            best = (k * c_round * eps / (p * c_trunc)) ** (1.0 / (p + k))
            best_error = c_trunc * best**p + c_round * eps / best**k
        else:
            best, best_error = dt, e
        floor = RoundoffFloor(n, dt, e, p, k, c_trunc, c_round, best, best_error, int(idx.size))
        if worst is None or floor.error / floor.best_error > worst.error / worst.best_error:
            worst = floor
    return worst


def _calibration(sol: Solution, exact, coarse_steps: int):
    """``(dt_c, errors)``: the step and the max control errors against the
    exact inverse of the same method on ``coarse_steps`` steps over the same
    interval; computed once per formulation, method and interval."""
    integ, f, t = sol.method, sol.formulation, sol.t
    key = (integ.name, tuple(sorted(integ.orders.items())), float(t[0]), float(t[-1]), coarse_steps)
    cache = f.__dict__.setdefault("_floor_calibration", {})
    if key not in cache:
        try:
            tc = np.linspace(t[0], t[-1], coarse_steps + 1)
            coarse = _integrate_on(sol.problem, integ, f, tc)
            ref_c = exact(tc)
            cache[key] = float(tc[1] - tc[0]), {s.name: float(np.max(np.abs(coarse[s.name] - ref_c[s.name]))) for s in sol.problem.u}
        except ServoDAEError:
            cache[key] = None
    return cache[key]


#: The largest error of the round-off in the controls is at most about this
#: multiple of its white-noise level (measured: about 130 on the planar crane
#: for backward Euler, dt = 1e-6 ... 1e-5).
_NOISE_TO_MAX = 1000.0


def _roundoff_possible(sol: Solution, coarse_steps: int = FLOOR_COARSE_STEPS) -> bool:
    """Cheap test, ``O(N)``: whether the round-off in the controls can reach
    the truncation error at all.  The noise level ``sigma`` of a control is
    estimated from its fourth differences (a smooth control contributes
    ``dt^4 u^(4)`` to them, white round-off ``sqrt(70) sigma``), an upper
    bound; round-off matters only if ``_NOISE_TO_MAX * sigma`` exceeds the
    truncation error ``C_trunc dt^p`` of the calibration."""
    integ, f, t = sol.method, sol.formulation, sol.t
    if integ is None or integ.kind == "algebraic" or f is None or t.size - 1 <= 2 * coarse_steps or t.size < 6:
        return False
    p = int(integ.orders.get("index3", 0))
    if int(getattr(f, "index", 1)) < 2 or p < 1:
        return False
    exact = getattr(sol, "_exact", None) or exact_reference(sol.problem)
    if isinstance(exact, InternalDynamicsReference):
        return False
    calibration = _calibration(sol, exact, coarse_steps)
    if calibration is None:
        return False
    dt_c, coarse_errors = calibration
    dt = float(t[1] - t[0])
    for s in sol.problem.u:
        d4 = np.diff(np.asarray(sol[s.name], dtype=float), 4)
        sigma = float(np.sqrt(np.median(d4**2) / 70.0))
        if _NOISE_TO_MAX * sigma > coarse_errors[s.name] * (dt / dt_c) ** p / FLOOR_GAIN:
            return True
    return False


def default_method(problem) -> str:
    """Backward Euler on the index-3 form the problem has: ``be-redundant``
    (25) for a crane in redundant coordinates, ``be-minimal`` (21) for a
    servo problem in minimal coordinates."""
    return problem.default_method


def solve(problem, method: str | None = None, dt: float = 0.1, t_end: float | None = None, initial=None, strict: bool = False) -> Solution:
    """Solve the servo-constraint problem with a named method.

    Parameters
    ----------
    problem : CraneProblem or ServoProblem
    method : str, optional
        A key of :data:`METHOD_SPECS` (``flat``, ``be-redundant``,
        ``be-minimal``, ``bdf2``...``bdf5``, ``radau``, ...); default
        :func:`default_method`: ``be-redundant`` for a crane, ``be-minimal``
        for a servo problem.
    dt : float
        Step size (for ``flat`` the spacing of the output grid).
    t_end : float, optional
        Default: end of the reference.
    initial : dict, optional
        Initial values ``name -> value``, checked for consistency.
    strict : bool, optional
        Refuse (:class:`~servodae.ParameterError`) instead of warning
        (:class:`RoundoffWarning`) when ``dt`` is below the round-off floor
        (:func:`roundoff_floor`; grids of at least :data:`FLOOR_MIN_STEPS`
        steps are checked).

    Returns
    -------
    Solution

    Examples
    --------
    >>> import servodae
    >>> sol = servodae.solve(servodae.models.planar(), "be-redundant", dt=0.1)
    >>> round(sol.errors()["F_t"], 1)
    70.0
    """
    if method is None:
        method = default_method(problem)
    if method not in METHOD_SPECS:
        raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHOD_SPECS)}")
    spec = METHOD_SPECS[method]
    t = time_grid(problem.reference, dt, t_end)  # dt and t_end first: the cheapest message
    _check_reference_once(problem)
    try:
        sol = _integrate_on(problem, spec.integrator, spec.form, t, initial)
    except ConvergenceError as failure:
        # a Newton failure is often an infeasible path in disguise (rope
        # length through zero, Assumption 1 failing): say so if it is one
        _explain_failure(problem)
        raise failure
    _check_roundoff(sol, method, strict, stacklevel=3)
    return sol


def _check_roundoff(sol: Solution, method: str, strict: bool, stacklevel: int = 2) -> None:
    """Warn (``strict``: refuse) when the step of ``sol`` is below the
    round-off floor of ``method`` (:func:`roundoff_floor`)."""
    t = sol.t
    if t.size - 1 >= FLOOR_MIN_STEPS and _roundoff_possible(sol):
        floor = roundoff_floor(sol)
        if floor is not None and floor.below:
            msg = floor.message(sol.problem, method, float(t[-1] - t[0]))
            if strict:
                raise ParameterError(msg)
            warnings.warn(msg, RoundoffWarning, stacklevel=stacklevel)


def flat_solution(problem, t) -> Solution:
    """The flat reference at times ``t`` (any order) as a :class:`Solution`."""
    ref = exact_reference(problem)
    vals = ref(np.asarray(t, dtype=float))
    return Solution(vals["t"], vals, problem, ref.form, get_integrator("block"), reference=vals)


def case(problem, params=None, reference=None, origin=None):
    """``problem`` with other parameter values and another reference, bound
    to the same compiled formulations: what a sweep solves per case.

    The kernels take the parameters and the reference jets as arguments, so
    a case derives and compiles nothing; its formulations are the root
    problem's with the case's values (:meth:`Formulation.bound`), and
    :func:`solve` and :func:`integrate` run on it as on any problem.  The
    structure (pivots, the index, the branch of the reduced forms) is the
    root problem's; the checks that depend on the values are the caller's
    (:func:`servodae.sweep` runs them vectorized over all cases).

    Parameters
    ----------
    problem : CraneProblem or ServoProblem
        The root problem (or a case of it).
    params : array_like or mapping, optional
        The parameter vector in the order of ``problem.param_symbols``, or
        name -> value for some of them; default: the problem's.
    reference : Trajectory, optional
        Default: the problem's.
    origin : tuple (jets, y), optional
        The jets at ``t0`` and the flat solution there of the problem whose
        initial guess is kept; given when ``reference`` moves the start, the
        exact inverse continues from it to the new start
        (:meth:`~servodae.reference.FlatReference._guess`).
    """
    root = getattr(problem, "case_of", None) or problem
    new = copy.copy(problem)
    new._drop_caches()
    new.case_of = root
    if params is not None:
        values = dict(problem.params)
        if isinstance(params, Mapping):
            for k, v in params.items():
                values[next(s for s in problem.param_symbols if s.name == getattr(k, "name", k))] = float(v)
        else:
            vec = np.asarray(params, dtype=float)
            values = dict(zip(problem.param_symbols, map(float, vec)))
        new.params = values
    if reference is not None:
        new.reference = reference
    new.guess_origin = origin
    return new


def _check_initial(f: Formulation, y0: np.ndarray, initial: dict) -> None:
    names = f.variable_names
    for k, v in initial.items():
        if k not in names:
            raise InconsistentInitialValuesError(f"initial value for unknown variable {k!r}; the variables are {names}")
        i = names.index(k)
        if abs(y0[i] - float(v)) > 1e-8 * (1 + abs(y0[i])):
            raise InconsistentInitialValuesError(
                f"initial value {k} = {v} is inconsistent with the servo constraints at t0 "
                f"(the constraints and hidden constraints give {k} = {y0[i]:.10g}); omit it to use the consistent value"
            )
