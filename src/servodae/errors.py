"""Package exceptions.

Every exception names the quantity at fault, the time where it applies and
what to do about it.  They subclass the built-in exception a caller would
catch anyway (``ValueError`` for bad input, ``ArithmeticError`` for a
numerical failure), so ``except ValueError`` keeps working.
"""

from __future__ import annotations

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
