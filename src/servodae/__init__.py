"""servodae: inverse dynamics of underactuated systems through servo constraints.

The workflow follows the seed paper (Altmann, Betsch, Yang: "Index reduction
by minimal extension for the inverse dynamics simulation of cranes"):

1. **Model** -- a :class:`CraneProblem` (redundant coordinates, (2a)-(2c)) or
   :class:`ServoProblem` (minimal coordinates, (1a)-(1b)) derived from
   energies by Lagrange's equations; :mod:`servodae.models` has the planar
   and rotary cranes of the paper.
2. **Reduction** -- :func:`extended_form` (4), :func:`redundant_form` (25),
   :func:`hessenberg_form` (12), :func:`flat_form` (13),
   :func:`minimal_form` (21): each returns a :class:`DAE` that knows its
   index, variables, dummy variables and labelled equations.
3. **Solve** -- :func:`solve` with a named method (backward Euler, BDF,
   Radau IIA, the flat reference) on compiled kernels, giving a
   :class:`Solution` with every quantity by name, the exact reference and
   CSV export.

>>> import servodae
>>> crane = servodae.models.planar()
>>> sol = servodae.solve(crane, "be-redundant", dt=0.1)
>>> round(sol.errors()["F_t"], 1)  # max |F_t - F_t,REF| in N (seed Fig. 3)
70.0
"""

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
    TrajectorySmoothnessError,
)
from .symbolic import derivative, diff_t, symbol
from .problems import Condition, CraneProblem, ServoProblem, lagrange_equations
from .symbolic import DAE, Equation
from .reductions.extension import (
    crane_blocks,
    extend,
    extended_form,
    flat_form,
    hessenberg_form,
    index5_form,
    minimal_form,
    minimal_form_from_extended,
    minimal_index5_form,
    redundant_form,
)
from .trajectories import PiecewisePolynomial, Trajectory, from_samples, rest_to_rest, waypoint_path
from .formulations import formulation
from .reference import FlatReference
from .integrators.base import BDF, BackwardEuler, RadauIIA
from .solution import Solution
from .verification import Verification, verify
from .analysis.feasibility import check_feasibility
from .analysis import Assumption1Report, Realization, analyze, check_assumption1, differentiation_index, realization
from .reductions.projection import compare_projection, projection_form
from .solving import METHOD_SPECS, flat_solution, solve
from . import models

__version__ = "0.1.0"

__all__ = [name for name in dir() if not name.startswith("_")]
