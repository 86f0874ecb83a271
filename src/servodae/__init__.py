"""servodae: inverse dynamics of underactuated systems through servo constraints.

The workflow follows the seed paper (Altmann, Betsch, Yang: "Index reduction
by minimal extension for the inverse dynamics simulation of cranes"), one
package per stage:

1. **Problems** (:mod:`servodae.problems`) -- a :class:`CraneProblem`
   (redundant coordinates, (2a)-(2c)) or :class:`ServoProblem` (minimal
   coordinates, (1a)-(1b)) derived from energies by Lagrange's equations;
   :func:`from_mechanics` takes a model of ``sympy.physics.mechanics``;
   :mod:`servodae.models` has the planar and rotary cranes of the paper and
   :mod:`servodae.trajectories` the reference paths.
2. **Reductions** (:mod:`servodae.reductions`) -- :func:`extended_form` (4),
   :func:`redundant_form` (25), :func:`hessenberg_form` (12),
   :func:`flat_form` (13), :func:`minimal_form` (21),
   :func:`projection_form`: each returns a :class:`DAE` that knows its
   index, variables, dummy variables and labelled equations.
3. **Compiled numerics** -- :func:`formulation` binds a DAE to generated
   Numba kernels (:mod:`servodae.codegen`); the integrators
   (:mod:`servodae.integrators`: backward Euler, BDF, Radau IIA, the block
   solve) step any formulation from a consistent state.
4. **Solve** -- :func:`solve` with a named method composes the above and
   gives a :class:`Solution` with every quantity by name, the exact
   reference and CSV export; :func:`verify`, :func:`analyze` and
   :func:`compare_projection` check and study it.

>>> import servodae
>>> crane = servodae.models.planar()
>>> sol = servodae.solve(crane, "be-redundant", dt=0.1)
>>> round(sol.errors()["F_t"], 1)  # max |F_t - F_t,REF| in N (seed Fig. 3)
70.0
"""

# The public names, imported on first use (PEP 562): ``import servodae``
# costs NumPy alone, and a command that finds its work planned
# (:mod:`servodae.plan`) never imports SymPy (0.3-0.4 s of a cached solve).
_LAZY = {
    "AssumptionError": ".errors",
    "ConvergenceError": ".errors",
    "DimensionError": ".errors",
    "InconsistentInitialValuesError": ".errors",
    "InfeasibleTrajectoryError": ".errors",
    "ModelError": ".errors",
    "ParameterError": ".errors",
    "ServoDAEError": ".errors",
    "SplitError": ".errors",
    "Status": ".errors",
    "TrajectorySmoothnessError": ".errors",
    "DAE": ".symbolic",
    "Equation": ".symbolic",
    "derivative": ".symbolic",
    "diff_t": ".symbolic",
    "symbol": ".symbolic",
    "Condition": ".problems",
    "CraneProblem": ".problems",
    "ServoProblem": ".problems",
    "ConstrainedServoProblem": ".problems",
    "lagrange_equations": ".problems",
    "NoConditionsWarning": ".problems.crane",
    "rope_conditions": ".problems.crane",
    "from_mechanics": ".problems.mechanics",
    "PiecewisePolynomial": ".trajectories",
    "Trajectory": ".trajectories",
    "derivative_path": ".trajectories",
    "from_samples": ".trajectories",
    "rest_to_rest": ".trajectories",
    "waypoint_path": ".trajectories",
    "REDUCTIONS": ".reductions",
    "Reduction": ".reductions",
    "crane_blocks": ".reductions",
    "extend": ".reductions",
    "extended_form": ".reductions",
    "flat_form": ".reductions",
    "hessenberg_form": ".reductions",
    "index5_form": ".reductions",
    "minimal_form": ".reductions",
    "minimal_form_from_extended": ".reductions",
    "minimal_index5_form": ".reductions",
    "projection_form": ".reductions",
    "redundant_form": ".reductions",
    "Formulation": ".formulations",
    "formulation": ".formulations",
    "BDF": ".integrators",
    "INTEGRATORS": ".integrators",
    "BackwardEuler": ".integrators",
    "BlockSolve": ".integrators",
    "Integrator": ".integrators",
    "RadauIIA": ".integrators",
    "FlatReference": ".reference",
    "Solution": ".solution",
    "METHOD_SPECS": ".solving",
    "MethodSpec": ".solving",
    "RoundoffWarning": ".solving",
    "default_method": ".solving",
    "flat_solution": ".solving",
    "integrate": ".solving",
    "roundoff_floor": ".solving",
    "solve": ".solving",
    "Assumption1Report": ".analysis",
    "Realization": ".analysis",
    "analyze": ".analysis",
    "check_assumption1": ".analysis",
    "check_feasibility": ".analysis",
    "differentiation_index": ".analysis",
    "realization": ".analysis",
    "Verification": ".verification",
    "control_errors": ".verification",
    "verify": ".verification",
    "compare_projection": ".studies",
    "sweep": ".studies.sweep",
    "models": ".models",
}


def __getattr__(name: str):
    import importlib
    import importlib.util

    where = _LAZY.get(name)
    if where is None:  # a subpackage, as ``servodae.reductions`` was after ``import servodae``
        if name.startswith("_") or importlib.util.find_spec(f"{__name__}.{name}") is None:
            raise AttributeError(f"module 'servodae' has no attribute {name!r}")
        where = "." + name
    mod = importlib.import_module(where, __name__)
    value = mod if where == "." + name else getattr(mod, name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__version__ = "0.1.0"

__all__ = [
    # errors
    "ServoDAEError",
    "ModelError",
    "DimensionError",
    "ParameterError",
    "SplitError",
    "AssumptionError",
    "InfeasibleTrajectoryError",
    "TrajectorySmoothnessError",
    "InconsistentInitialValuesError",
    "ConvergenceError",
    "Status",
    # symbolic building blocks and problems
    "symbol",
    "derivative",
    "diff_t",
    "DAE",
    "Equation",
    "Condition",
    "CraneProblem",
    "ServoProblem",
    "ConstrainedServoProblem",
    "lagrange_equations",
    "from_mechanics",
    "Trajectory",
    "PiecewisePolynomial",
    "rest_to_rest",
    "derivative_path",
    "waypoint_path",
    "from_samples",
    # reductions
    "REDUCTIONS",
    "Reduction",
    "extend",
    "index5_form",
    "extended_form",
    "redundant_form",
    "hessenberg_form",
    "crane_blocks",
    "flat_form",
    "minimal_index5_form",
    "minimal_form",
    "minimal_form_from_extended",
    "projection_form",
    # compiled formulations and integrators
    "Formulation",
    "formulation",
    "INTEGRATORS",
    "Integrator",
    "BackwardEuler",
    "BDF",
    "RadauIIA",
    "BlockSolve",
    "FlatReference",
    # solving and results
    "METHOD_SPECS",
    "MethodSpec",
    "solve",
    "default_method",
    "RoundoffWarning",
    "roundoff_floor",
    "control_errors",
    "NoConditionsWarning",
    "rope_conditions",
    "integrate",
    "flat_solution",
    "Solution",
    # analysis, verification, studies
    "analyze",
    "differentiation_index",
    "realization",
    "Realization",
    "check_assumption1",
    "Assumption1Report",
    "check_feasibility",
    "verify",
    "Verification",
    "compare_projection",
    "sweep",
    "models",
]
