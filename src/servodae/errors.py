"""Package exceptions.

Every exception names the quantity at fault, the time where it applies and
what to do about it.  They subclass the built-in exception a caller would
catch anyway (``ValueError`` for bad input, ``ArithmeticError`` for a
numerical failure), so ``except ValueError`` keeps working.
"""

from __future__ import annotations

import enum

__all__ = [
    "ServoDAEError",
    "ModelError",
    "DimensionError",
    "ParameterError",
    "AssumptionError",
    "InfeasibleTrajectoryError",
    "TrajectorySmoothnessError",
    "InconsistentInitialValuesError",
    "ConvergenceError",
    "SplitError",
    "Status",
    "MESSAGES",
]


class ServoDAEError(Exception):
    """Base class of all servodae errors."""


class ModelError(ServoDAEError, ValueError):
    """A model definition is malformed (wrong symbols, missing blocks)."""


class DimensionError(ModelError):
    """Blocks of a model do not have matching dimensions."""


class ParameterError(ModelError):
    """A physical parameter is missing or non-physical (e.g. a negative mass)."""


class SplitError(ModelError):
    """No coordinate split gives a nonsingular block (condition (16), Remark 1)."""


class AssumptionError(ServoDAEError, ValueError):
    """Assumption 1 of the seed paper fails (rank of G2, H-bar or P-bar)."""


class InfeasibleTrajectoryError(ServoDAEError, ValueError):
    """The prescribed trajectory cannot be followed (e.g. slack cable)."""


class TrajectorySmoothnessError(ServoDAEError, ValueError):
    """The reference lacks the derivatives the problem needs."""


class InconsistentInitialValuesError(ServoDAEError, ValueError):
    """User initial values violate the constraints or hidden constraints."""


class ConvergenceError(ServoDAEError, ArithmeticError):
    """Newton's method failed to converge in a time step."""


class Status(enum.IntEnum):
    """Status of a compiled loop, written to ``info[0]`` (``info[1]``: the
    step, ``info[2]``: the equation with the largest residual, ``info[3]``:
    the failed condition; ``finfo[0]``: the residual norm).

    The one table of the codes: the loops of ``runtime.c`` get them as
    ``#define STATUS_<NAME>`` lines generated from it
    (:mod:`servodae.codegen.runtime`).  Each member has one message in
    :data:`MESSAGES`, filled in by :meth:`message` in one place,
    :func:`servodae.integrators.base.check_status` (as scipy's ``MESSAGES``
    table and diffrax's ``RESULTS`` do).

    Examples
    --------
    >>> Status.SINGULAR.message(what="BDF2 on (25)", t=1.5, equation="(25b)[z]")
    'BDF2 on (25): singular Newton matrix at t = 1.5 s (largest residual in (25b)[z]); Assumption 1 may fail there (check with servodae analyze), or reduce dt'
    """

    SUCCESS = 0
    NEWTON_FAILED = 1
    CONDITION_FAILED = 2
    SINGULAR = 3
    NONFINITE = 4

    def message(self, **fields) -> str:
        """The message of this status, ``what: ...``, with ``fields`` filled
        in: ``what`` (the method and the form), ``t`` (s), ``equation`` (the
        worst residual row), ``residual`` (its norm), ``condition`` and
        ``remedy`` (of a failed admissibility condition)."""
        text = MESSAGES[self].format(**fields)
        return f"{fields['what']}: {text}" if "what" in fields else text


#: One message per status: what happened, where, and what to do.
MESSAGES = {
    Status.SUCCESS: "success",
    Status.NEWTON_FAILED: (
        "Newton's method did not converge at t = {t:.6g} s (residual {residual:.3g}, largest in {equation}); "
        "reduce dt or check the trajectory's feasibility"
    ),
    Status.CONDITION_FAILED: "{condition} is not positive at t = {t:.6g} s; {remedy}",
    Status.SINGULAR: (
        "singular Newton matrix at t = {t:.6g} s (largest residual in {equation}); "
        "Assumption 1 may fail there (check with servodae analyze), or reduce dt"
    ),
    Status.NONFINITE: (
        "the Newton iterate became non-finite at t = {t:.6g} s (in {equation}, e.g. a division by a rope length l = 0); "
        "reduce dt or check the trajectory's feasibility"
    ),
}

#: The message of :attr:`Status.CONDITION_FAILED` after a step of a
#: time-stepping method on a form of index > 1: the method cannot tell an
#: infeasible path from a Newton jump to the mirror branch, and the exact
#: solution is known to keep the condition (the caller checked it).
MIRROR_BRANCH = (
    "{what}: Newton's method jumped to the mirror branch at t = {t:.6g} s ({condition} became negative, "
    "while the exact solution keeps it positive); reduce dt"
)
