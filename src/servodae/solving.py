"""Named solution methods: what the command line, the report and the
benchmarks call ``--method``.  Each is an integrator on a formulation, or the
flat reference."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["MethodSpec", "METHOD_SPECS", "solve", "flat_solution"]


@dataclass(frozen=True)
class MethodSpec:
    name: str
    integrator: str  # key of servodae.integrators.METHODS, or "flat"
    form: str  # key of servodae._formulation.FORMS
    description: str


METHOD_SPECS: dict[str, MethodSpec] = {
    s.name: s
    for s in [
        MethodSpec("flat", "flat", "flat", "exact inverse from the index-1 form (13a)-(13d) (REF)"),
        MethodSpec("be-redundant", "be", "redundant", "backward Euler (26a)-(26d) on the index-3 form (25), redundant coordinates; order 1"),
        MethodSpec("be-minimal", "be", "minimal", "backward Euler (27a)-(27f) on the index-3 form (21), minimal coordinates; order 1"),
        MethodSpec("bdf2", "bdf2", "redundant", "BDF order 2 on (25); order 2 after an initial layer (controls 1 over the whole interval)"),
        MethodSpec("bdf3", "bdf3", "redundant", "BDF order 3 on (25); order 3 after an initial layer (controls 2 over the whole interval)"),
        MethodSpec("bdf4", "bdf4", "redundant", "BDF order 4 on (25); order 4 after an initial layer (controls 3 over the whole interval)"),
        MethodSpec("bdf5", "bdf5", "redundant", "BDF order 5 on (25); order 5 after an initial layer (controls 4 over the whole interval)"),
        MethodSpec("radau", "radau", "redundant", "3-stage Radau IIA on (25); controls order 2, positions 5"),
        MethodSpec("radau-minimal", "radau", "minimal", "3-stage Radau IIA on (21); controls order 2, velocities 3"),
        MethodSpec(
            "projection",
            "be",
            "projection",
            "backward Euler on the projected index-3 form (P1)-(P3) of Blajer and Kolodziejczyk (Remark 7), f + a equations; order 1",
        ),
        MethodSpec("radau-projection", "radau", "projection", "3-stage Radau IIA on the projected form (P1)-(P3); controls order 2, velocities 3"),
        MethodSpec("be-index5", "be", "index5", "backward Euler on the unreduced index-5 form (2a)-(2c)"),
        MethodSpec("radau-index5", "radau", "index5", "Radau IIA on the unreduced index-5 form (2a)-(2c): does not converge in u"),
    ]
}


def flat_solution(problem, t):
    """The flat reference at times ``t`` as a :class:`Solution`."""
    import numpy as np

    from .formulations import formulation
    from .reference import FlatReference
    from .solution import Solution

    flat = FlatReference(problem)
    vals = flat(np.asarray(t, dtype=float))
    sol = Solution(vals["t"], vals, problem, formulation(problem, "flat"))
    return sol


def solve(problem, method: str = "be-redundant", dt: float = 0.1, t_end: float | None = None, initial=None):
    """Solve the servo-constraint problem with a named method.

    Parameters
    ----------
    problem : CraneProblem
    method : str
        A key of :data:`METHOD_SPECS` (``flat``, ``be-redundant``,
        ``be-minimal``, ``bdf2``...``bdf5``, ``radau``, ...).
    dt : float
        Step size (for ``flat`` the spacing of the output grid).
    t_end : float, optional
        Default: end of the reference.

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
    from .errors import ConvergenceError
    from .integrators.base import get_method, time_grid

    if method not in METHOD_SPECS:
        raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHOD_SPECS)}")
    spec = METHOD_SPECS[method]
    grid = time_grid(problem.reference, dt, t_end)  # checks dt and t_end first
    from .analysis.feasibility import check_feasibility

    # cheap checks on the reference alone (cable tension, smoothness, masses)
    # give the right message before Newton could wander to the mirror branch
    # (SymPy substitutions, ~4 ms: once per problem, reference, parameters and guess)
    key = (tuple(problem.param_values()), tuple(sorted((s.name, v) for s, v in problem.initial_guess.items())))
    seen = getattr(problem, "_feasible_reference", None)
    if seen is None or seen[0] is not problem.reference or seen[1] != key:
        check_feasibility(problem, reference_only=True)
        problem._feasible_reference = (problem.reference, key)
    try:
        if spec.integrator == "flat":
            return flat_solution(problem, grid)
        return get_method(spec.integrator).solve(problem, spec.form, dt, t_end, initial)
    except ConvergenceError as failure:
        # a Newton failure is often an infeasible path in disguise (rope
        # length through zero, Assumption 1 failing): say so if it is one
        check_feasibility(problem)
        raise failure
