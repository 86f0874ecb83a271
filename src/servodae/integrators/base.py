"""The integrator contract.

An integrator steps a *formulation* -- a DAE with its compiled kernels, its
parameter values and its exogenous inputs (:class:`~servodae.formulations.Formulation`)
-- from a given consistent state along a given time grid.  It knows
equations, never the application: where the grid and the start come from
(the servo constraints and their hidden constraints at ``t0``) is the
caller's business (:func:`servodae.solving.solve`), as Assimulo keeps its
problem classes apart from its solvers.

A new integrator is one file in this package and one entry in
:data:`servodae.integrators.INTEGRATORS`.  It subclasses :class:`Integrator`
and

* sets ``name`` (for messages) and ``orders``: the global orders it is
  expected to reach on an index-3 Hessenberg DAE for ``"positions"``,
  ``"velocities"`` and ``"index3"`` (controls, multipliers) -- measured for
  every registered integrator by ``tests/integrators/test_contract.py``;
* sets ``kind``: ``"stepping"`` (DAEs with differential variables) or
  ``"algebraic"`` (purely algebraic DAEs, solved pointwise);
* sets ``interpolation``: how the computed values are to be read between
  grid points (``"linear"`` for one-step-per-point methods);
* implements ``_integrate(form, t, y0, gam, stats) -> Y`` returning the
  unknowns at ``t[1:]``, shape ``(len(t) - 1, form.n)``, by one call of a
  compiled loop, and passes the loop's status arrays to :func:`check_status`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import ConvergenceError, InfeasibleTrajectoryError, Status

__all__ = ["Integrator", "RunStats", "check_status", "IntegrationFailure"]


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
    become exceptions that name the time, the equation (with the seed's
    label, e.g. ``(25b)[z]``) and the remedy.
    """
    status = Status(int(info[0]))
    if status is Status.SUCCESS:
        return
    step = int(info[1])
    t = float(times[step]) if step < len(times) else float("nan")
    if status is Status.CONDITION_FAILED:
        k = int(info[3])
        name = form.condition_names[k]
        if form.index > 1:
            raise IntegrationFailure(
                f"{what}: Newton's method jumped to the mirror branch at t = {t:.6g} s ({name} became negative, "
                "while the exact solution keeps it positive); reduce dt",
                status,
                t,
                condition=k,
            )
        raise InfeasibleTrajectoryError(f"{what}: {name} is not positive at t = {t:.6g} s; {form.condition_remedies[k]}")
    eq = form.equation_name(int(info[2]))
    if status is Status.NONFINITE:
        msg = (
            f"{what}: the Newton iterate became non-finite at t = {t:.6g} s (in {eq}, e.g. a division by a rope "
            "length l = 0); reduce dt or check the trajectory's feasibility"
        )
    elif status is Status.SINGULAR:
        msg = (
            f"{what}: singular Newton matrix at t = {t:.6g} s (largest residual in {eq}); "
            "Assumption 1 may fail there (check with servodae analyze), or reduce dt"
        )
    else:
        msg = (
            f"{what}: Newton's method did not converge at t = {t:.6g} s (residual {finfo[0]:.3g}, largest in {eq}); "
            "reduce dt or check the trajectory's feasibility"
        )
    raise IntegrationFailure(msg, status, t, equation=eq)


class Integrator:
    """Base class: fixed-step integration of a formulation (see the module docstring)."""

    name: ClassVar[str] = ""
    kind: ClassVar[str] = "stepping"
    orders: ClassVar[dict[str, int]] = {}
    interpolation: ClassVar[str] = "linear"
    tol: float = 1e-10
    maxit: int = 25

    def integrate(self, form, t, y0, gam: np.ndarray | None = None) -> tuple[np.ndarray, RunStats]:
        """Step ``form`` along the grid ``t`` from the consistent state ``y0``.

        Parameters
        ----------
        form : Formulation
            Compiled DAE with ``n`` unknowns, its parameters and inputs.
        t : ndarray, shape (T,)
            Increasing, equidistant for the stepping methods.
        y0 : ndarray, shape (n,)
            Consistent values at ``t[0]``.
        gam : ndarray, shape (T, n_inputs), optional
            The inputs (reference jets) at ``t`` if the caller has them.

        Returns
        -------
        Y : ndarray, shape (T, n)
            The unknowns at every time, ``Y[0] = y0``.
        stats : RunStats
        """
        t = np.asarray(t, dtype=float)
        y0 = np.asarray(y0, dtype=float)
        if y0.shape != (form.n,):
            raise ValueError(f"{self.name}: y0 has shape {y0.shape}, the formulation {form.name} has {form.n} unknowns")
        if t.ndim != 1 or t.size < 1:
            raise ValueError(f"{self.name}: the time grid must be a non-empty 1-d array")
        gam = form.jets(t) if gam is None else gam
        stats = RunStats()
        if t.size == 1:
            return y0[None, :].copy(), stats
        Y = self._integrate(form, t, y0, gam, stats)
        return np.vstack([y0[None, :], Y]), stats

    def _integrate(self, form, t, y0, gam, stats) -> np.ndarray:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"
