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

# errors
from .errors import (
    AssumptionError,
    ConvergenceError,
    DimensionError,
    InconsistentInitialValuesError,
    InfeasibleTrajectoryError,
    ModelError,
    ParameterError,
    ServoDAEError,
    SplitError,
    Status,
    TrajectorySmoothnessError,
)

# symbolic building blocks and problems
from .symbolic import DAE, Equation, derivative, diff_t, symbol
from .problems import Condition, CraneProblem, ServoProblem, lagrange_equations
from .problems.crane import NoConditionsWarning, rope_conditions
from .problems.mechanics import from_mechanics
from .trajectories import PiecewisePolynomial, Trajectory, derivative_path, from_samples, rest_to_rest, waypoint_path

# reductions
from .reductions import (
    REDUCTIONS,
    Reduction,
    crane_blocks,
    extend,
    extended_form,
    flat_form,
    hessenberg_form,
    index5_form,
    minimal_form,
    minimal_form_from_extended,
    minimal_index5_form,
    projection_form,
    redundant_form,
)

# compiled formulations and integrators
from .formulations import Formulation, formulation
from .integrators import BDF, INTEGRATORS, BackwardEuler, BlockSolve, Integrator, RadauIIA
from .reference import FlatReference

# solving and results
from .solution import Solution
from .solving import METHOD_SPECS, MethodSpec, RoundoffWarning, default_method, flat_solution, integrate, roundoff_floor, solve

# analysis, verification, studies
from .analysis import Assumption1Report, Realization, analyze, check_assumption1, check_feasibility, differentiation_index, realization
from .verification import Verification, control_errors, verify
from .studies import compare_projection
from .studies.sweep import sweep

from . import models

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
