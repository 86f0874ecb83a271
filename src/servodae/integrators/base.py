"""The integrator contract.

An integrator steps a *formulation* -- a DAE with its compiled kernels
(:class:`~servodae.formulations.Formulation`) -- from a given consistent
state along a given time grid, for given parameter values and exogenous
inputs.  It knows equations, never the application: where the grid, the
start and the values come from (the servo constraints and their hidden
constraints at ``t0``) is the caller's business
(:func:`servodae.solving.solve`), as Assimulo keeps its problem classes
apart from its solvers.

Two bases, two meanings:

* :class:`Integrator` (``kind = "stepping"``): ``integrate(form, t, y0,
  gam=None, par=None)`` steps a DAE with differential variables from the
  *consistent* ``y0`` at ``t[0]``; the result has a discretization error of
  the declared ``orders``.
* :class:`AlgebraicSolver` (``kind = "algebraic"``): ``solve(form, t, guess,
  gam=None, par=None, what=None)`` solves a purely algebraic DAE at every
  time, exactly (to Newton's tolerance); ``guess`` is Newton's start at
  ``t[0]``, not a solution.

A new time-stepping method is one file in this package and one entry in
:data:`servodae.integrators.INTEGRATORS` (or one call of
:func:`servodae.integrators.register` from anywhere).  It subclasses
:class:`Integrator` (or :class:`~servodae.integrators.rk.RungeKutta`, which
needs only a Butcher tableau) and

* sets ``name`` (for messages) and ``orders``: the global orders it is
  expected to reach on an index-3 Hessenberg DAE for ``"positions"``,
  ``"velocities"`` and ``"index3"`` (controls, multipliers) -- measured for
  every registered integrator by ``tests/integrators/test_contract.py``,
  shown in the method table and used for the round-off floor and the
  control interpolation of :func:`servodae.verify`;
* may set ``tol`` and ``maxit`` (Newton's tolerance on the scaled
  increments and its iteration limit in each step);
* implements ``_integrate(form, t, y0, gam, par, stats) -> Y`` returning the
  unknowns at ``t[1:]``, shape ``(len(t) - 1, form.n)``, by one call of a
  compiled loop, and passes the loop's status arrays to :func:`check_status`.

Parameters are arguments of the call (``par``, default ``form.params``), as
in scipy's ``solve_ivp(..., args=)`` and pydy's ``rhs(x, t, r, p)``: one
compiled formulation serves every parameter set of the same structure.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import MIRROR_BRANCH, ConvergenceError, InfeasibleTrajectoryError, Status

__all__ = ["Integrator", "AlgebraicSolver", "RunStats", "check_status", "IntegrationFailure"]


@dataclass
class RunStats:
    """Work counters of one integration."""

    steps: int = 0
    newton_iterations: int = 0
    jacobian_evaluations: int = 0
    lu_factorizations: int = 0

    def add(self, arr: np.ndarray, steps: int) -> None:
        self.newton_iterations += int(arr[0])
        self.jacobian_evaluations += int(arr[1])
        self.lu_factorizations += int(arr[2])
        self.steps += steps


class IntegrationFailure(ConvergenceError):
    """A compiled loop stopped: ``status`` (:class:`~servodae.errors.Status`),
    ``time`` (s), ``equation`` (the name of the worst residual row) and
    ``condition`` (the index of a failed admissibility condition or -1).

    For an admissibility condition that fails in a time-stepping method the
    integrator cannot tell an infeasible path from a Newton jump to the
    mirror branch; the caller, who knows the exact solution, decides
    (:func:`servodae.solving.solve`).
    """

    def __init__(self, message: str, status: Status, time: float, equation: str = "", condition: int = -1):
        super().__init__(message)
        self.status = status
        self.time = time
        self.equation = equation
        self.condition = condition


def check_status(form, info: np.ndarray, finfo: np.ndarray, times: np.ndarray, what: str) -> None:
    """Decode a compiled loop's status arrays; raise if it did not succeed.

    The one place where the numbers of :class:`~servodae.errors.Status`
    become exceptions, with the status's message from
    :data:`~servodae.errors.MESSAGES` naming the time, the equation (with
    the seed's label, e.g. ``(25b)[z]``) and the remedy.
    """
    code = int(info[0])
    try:
        status = Status(code)
    except ValueError:
        raise RuntimeError(f"{what}: the compiled loop returned status {code}, not a member of servodae.errors.Status") from None
    if status is Status.SUCCESS:
        return
    step = int(info[1])
    t = float(times[step]) if step < len(times) else float("nan")
    if status is Status.CONDITION_FAILED:
        k = int(info[3])
        name = form.condition_names[k]
        if form.index > 1:
            raise IntegrationFailure(MIRROR_BRANCH.format(what=what, t=t, condition=name), status, t, condition=k)
        raise InfeasibleTrajectoryError(status.message(what=what, t=t, condition=name, remedy=form.condition_remedies[k]))
    eq = form.equation_name(int(info[2]))
    raise IntegrationFailure(status.message(what=what, t=t, equation=eq, residual=float(finfo[0])), status, t, equation=eq)


class _Method:
    """What both kinds share: a name for messages, Newton's settings, and
    the checks of the arguments."""

    name: ClassVar[str] = ""
    kind: ClassVar[str] = ""
    #: Newton's tolerance on the scaled increments, and its iteration limit.
    tol: float = 1e-10
    maxit: int = 25

    def _arguments(self, form, t, y0, par, what: str = "y0"):
        t = np.asarray(t, dtype=float)
        y0 = np.asarray(y0, dtype=float)
        if y0.shape != (form.n,):
            raise ValueError(f"{self.name}: {what} has shape {y0.shape}, the formulation {form.name} has {form.n} unknowns")
        if t.ndim != 1 or t.size < 1:
            raise ValueError(f"{self.name}: the time grid must be a non-empty 1-d array")
        if par is None:
            par = form.params
        else:
            par = np.ascontiguousarray(par, dtype=float)
            if par.shape != form.params.shape:
                raise ValueError(
                    f"{self.name}: par has shape {par.shape}, the formulation {form.name} takes {form.params.size} parameters "
                    "in kernel order (as form.params)"
                )
        return t, y0, par

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


class Integrator(_Method):
    """Base class: fixed-step integration of a formulation (see the module docstring)."""

    kind: ClassVar[str] = "stepping"
    orders: ClassVar[dict[str, int]] = {}

    def integrate(self, form, t, y0, gam: np.ndarray | None = None, par: np.ndarray | None = None) -> tuple[np.ndarray, RunStats]:
        """Step ``form`` along the grid ``t`` from the consistent state ``y0``.

        Parameters
        ----------
        form : Formulation
            Compiled DAE with ``n`` unknowns.
        t : ndarray, shape (T,)
            Increasing, equidistant.
        y0 : ndarray, shape (n,)
            Consistent values at ``t[0]``.
        gam : ndarray, shape (T, n_inputs), optional
            The inputs (reference jets) at ``t``; default ``form.jets(t)``.
            A method with stages between the grid points evaluates
            ``form.jets`` there itself.
        par : ndarray, shape (n_params,), optional
            Parameter values in kernel order; default ``form.params``.

        Returns
        -------
        Y : ndarray, shape (T, n)
            The unknowns at every time, ``Y[0] = y0``.
        stats : RunStats
        """
        t, y0, par = self._arguments(form, t, y0, par)
        gam = form.jets(t) if gam is None else gam
        stats = RunStats()
        if t.size == 1:
            return y0[None, :].copy(), stats
        Y = self._integrate(form, t, y0, gam, par, stats)
        return np.vstack([y0[None, :], Y]), stats

    def _integrate(self, form, t, y0, gam, par, stats) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} must implement _integrate(form, t, y0, gam, par, stats)")


class AlgebraicSolver(_Method):
    """Base class: the pointwise, exact solution of a purely algebraic DAE
    along a time grid (see the module docstring)."""

    kind: ClassVar[str] = "algebraic"

    def solve(self, form, t, guess, gam: np.ndarray | None = None, par: np.ndarray | None = None, what: str | None = None) -> tuple[np.ndarray, RunStats]:
        """Solve ``form`` at every time of ``t``, continued from ``guess``.

        Parameters
        ----------
        form : Formulation
            Compiled DAE with ``n`` unknowns and no differential variables.
        t : ndarray, shape (T,)
            Increasing: the continuation path.
        guess : ndarray, shape (n,)
            Newton's start at ``t[0]``.
        gam : ndarray, shape (T, n_inputs), optional
            The inputs at ``t``; default ``form.jets(t)``.
        par : ndarray, shape (n_params,), optional
            Parameter values in kernel order; default ``form.params``.
        what : str, optional
            What is solved, for messages (default: the method and the form).

        Returns
        -------
        Y : ndarray, shape (T, n)
            The solution at every time, ``t[0]`` included.
        stats : RunStats
        """
        t, guess, par = self._arguments(form, t, guess, par, what="guess")
        if form.nq:
            raise ValueError(f"{self.name} needs a purely algebraic DAE; {form.name} has differential variables")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise ValueError(f"{self.name}: the time grid must be increasing (it is the continuation path)")
        gam = form.jets(t) if gam is None else gam
        stats = RunStats()
        Y = self._solve(form, t, guess, gam, par, stats, what or f"{self.name} of {form.name}")
        return Y, stats

    def _solve(self, form, t, guess, gam, par, stats, what) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} must implement _solve(form, t, guess, gam, par, stats, what)")
