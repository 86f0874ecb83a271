"""Servo-constraint problems, derived from energies by Lagrange's equations.

* :class:`CraneProblem` -- the crane form (2a)-(2c) in redundant coordinates;
* :class:`ServoProblem` -- the minimal-coordinate form (1a)-(1b);
* :class:`ConstrainedServoProblem` -- redundant coordinates with holonomic
  constraints and outputs ``s(q) = gamma(t)`` (closed kinematic loops);
* :func:`lagrange_equations` -- mass matrix and force vector from energies;
* :class:`Condition`, :data:`GAMMA_ORDER`, :func:`gamma_jets` -- feasibility
  conditions and the reference jets of the kernels.

The base class :class:`~servodae.problems.base.ProblemBase` holds what both
forms share, including the cache of derived quantities.
"""

from .base import GAMMA_ORDER, Condition, gamma_jets
from .constrained import ConstrainedServoProblem
from .crane import CraneProblem
from .lagrange import lagrange_equations
from .servo import ServoProblem

__all__ = ["GAMMA_ORDER", "Condition", "ConstrainedServoProblem", "CraneProblem", "ServoProblem", "gamma_jets", "lagrange_equations"]
