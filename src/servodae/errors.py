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

    The loops of :mod:`servodae.codegen.loops` write these numbers;
    :func:`servodae.integrators.base.check_status` decodes them, in one
    place, into the exceptions above (as scipy's ``MESSAGES`` table and
    diffrax's ``RESULTS`` do).
    """

    SUCCESS = 0
    NEWTON_FAILED = 1
    CONDITION_FAILED = 2
    SINGULAR = 3
    NONFINITE = 4

    @property
    def message(self) -> str:
        return MESSAGES[self]


#: One message per status; the decoder adds the time, the equation and the remedy.
MESSAGES = {
    Status.SUCCESS: "success",
    Status.NEWTON_FAILED: "Newton's method did not converge",
    Status.CONDITION_FAILED: "an admissibility condition (a rope length, a cable force) is not positive",
    Status.SINGULAR: "singular Newton matrix",
    Status.NONFINITE: "the Newton iterate became non-finite",
}
