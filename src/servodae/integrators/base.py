"""Fixed-step integrators for the (reduced) servo-constraint DAEs.

One skeleton (:class:`Integrator`) for all methods: the public
:meth:`Integrator.solve` prepares the grid, the consistent initial values and
the reference jets, and calls the method's compiled loop once
(``_step_impl``); Newton counters and failures come back through status
arrays and are raised as :class:`~servodae.ConvergenceError` or
:class:`~servodae.InfeasibleTrajectoryError` naming the time, the equation
and the remedy.

Every method declares the order it is expected to reach on an index-3
Hessenberg DAE such as (12), (25) or (21) for positions, velocities and the
index-3 variables (controls, multipliers); ``tests/test_convergence.py``
measures them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import InconsistentInitialValuesError
from ..formulations import Formulation, formulation
from ..reference import FlatReference, _raise
from ..problems import CraneProblem

__all__ = ["Integrator", "BDF", "BackwardEuler", "RadauIIA", "METHODS", "get_method"]

_SQ6 = math.sqrt(6.0)
RADAU_C = np.array([(4 - _SQ6) / 10, (4 + _SQ6) / 10, 1.0])
RADAU_A = np.array(
    [
        [(88 - 7 * _SQ6) / 360, (296 - 169 * _SQ6) / 1800, (-2 + 3 * _SQ6) / 225],
        [(296 + 169 * _SQ6) / 1800, (88 + 7 * _SQ6) / 360, (-2 - 3 * _SQ6) / 225],
        [(16 - _SQ6) / 36, (16 + _SQ6) / 36, 1 / 9],
    ]
)
RADAU_W = np.linalg.inv(RADAU_A)

BDF_ALPHA = {
    1: [1.0, -1.0],
    2: [3 / 2, -2.0, 1 / 2],
    3: [11 / 6, -3.0, 3 / 2, -1 / 3],
    4: [25 / 12, -4.0, 3.0, -4 / 3, 1 / 4],
    5: [137 / 60, -5.0, 5.0, -10 / 3, 5 / 4, -1 / 5],
}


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


def time_grid(reference, dt: float, t_end: float | None = None) -> np.ndarray:
    """The fixed-step grid ``t0, t0 + dt, ..., t_end`` (default ``t_end``:
    the end of the reference); ``t_end - t0`` must be a multiple of ``dt``."""
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"step size dt = {dt!r} must be a positive number")
    t0 = reference.t0
    t_end = reference.tf if t_end is None else float(t_end)
    span = t_end - t0
    if not span > 0:
        raise ValueError(f"t_end = {t_end} must be after t0 = {t0}")
    nsteps = int(round(span / dt))
    if nsteps < 1 or abs(nsteps * dt - span) > 1e-9 * max(span, 1.0):
        raise ValueError(f"t_end - t0 = {span:g} s is not a multiple of dt = {dt:g} s; choose dt = {span / max(nsteps, 1):.6g}")
    return t0 + dt * np.arange(nsteps + 1)


class Integrator:
    """Base class: fixed-step integration of a :class:`Formulation`.

    Subclasses set ``name``, ``orders`` (declared orders for
    ``"positions"``, ``"velocities"``, ``"index3"``) and implement
    ``_step_impl(form, t, y0, stats, gam) -> Y`` (``gam``: reference jets at
    ``t``; returns the unknowns at ``t[1:]``, shape (len(t) - 1, n)).
    """

    name: ClassVar[str] = ""
    orders: ClassVar[dict[str, int]] = {}
    tol: float = 1e-10
    maxit: int = 25

    def solve(self, crane: CraneProblem, form: str | Formulation, dt: float, t_end: float | None = None, initial=None):
        """Integrate ``form`` of ``crane`` from ``t0`` to ``t_end`` with step ``dt``.

        Parameters
        ----------
        crane : CraneProblem
        form : str or Formulation
            ``"redundant"`` (25), ``"minimal"`` (21), ``"index5"`` (2), ...
        dt : float
            Step size; ``t_end - t0`` must be a multiple of it.
        t_end : float, optional
            Default: the end of the reference.
        initial : dict, optional
            Initial values ``name -> value``; checked against the consistent
            values computed from the servo constraints and hidden constraints.

        Returns
        -------
        Solution
        """
        from ..solution import Solution

        t = time_grid(crane.reference, dt, t_end)
        f = formulation(crane, form) if isinstance(form, str) else form
        state = FlatReference(crane).state(t[0])
        y0 = f.y_from_state(state)
        if initial:
            _check_initial(f, y0, initial)
        stats = RunStats()
        gam = crane.reference_jets(t)  # once: the loop and the outputs share it
        Y = np.vstack([y0[None, :], self._step_impl(f, t, y0, stats, gam)])
        return Solution(t, f.named(Y, gam), crane, f, self, stats)

    def _run_bdf(self, f: Formulation, k: int, t: np.ndarray, hist: np.ndarray, stats: RunStats, gam: np.ndarray | None = None) -> np.ndarray:
        """``gam``: the reference jets at ``t`` if the caller has them."""
        crane = f.crane
        h = t[1] - t[0]
        n = t.size - 1
        Y = np.empty((n, f.n))
        gam = crane.reference_jets(t[1:]) if gam is None else gam[1:]
        info = np.zeros(4, dtype=np.int64)
        finfo = np.zeros(2)
        st = np.zeros(3, dtype=np.int64)
        f.kernels.module.bdf_run(np.array(BDF_ALPHA[k]), h, hist, gam, crane.param_values(), self.tol, self.maxit, Y, info, finfo, st)
        stats.add(st, n)
        if info[0] != 0:
            _raise(f, info, finfo, t[1:], f"{self.name} on {f.name}")
        return Y

    def _run_radau(self, f: Formulation, t: np.ndarray, y0: np.ndarray, stats: RunStats, count_steps: bool = True) -> np.ndarray:
        crane = f.crane
        h = t[1] - t[0]
        n = t.size - 1
        Y = np.empty((n, f.n))
        ts = (t[:-1, None] + h * RADAU_C[None, :]).ravel()
        gam = crane.reference_jets(ts)
        info = np.zeros(4, dtype=np.int64)
        finfo = np.zeros(2)
        st = np.zeros(3, dtype=np.int64)
        f.kernels.module.radau_run(h, y0, gam, crane.param_values(), RADAU_W, RADAU_C, self.tol, self.maxit, Y, info, finfo, st)
        stats.add(st, n if count_steps else 0)
        if info[0] != 0:
            _raise(f, info, finfo, t[1:], f"Radau IIA on {f.name}")
        return Y

    def _step_impl(self, f: Formulation, t: np.ndarray, y0: np.ndarray, stats: RunStats, gam: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class BDF(Integrator):
    """Fixed-step BDF of order ``k`` (1 <= k <= 5).

    Expected orders on index-3 Hessenberg DAEs: ``k`` for positions,
    velocities and the index-3 variables *after an initial layer* of a few
    steps (Lötstedt & Petzold 1986; Brenan, Campbell & Petzold, *Numerical
    Solution of Initial-Value Problems in DAEs*, 1989, Thm. 3.2.2).  Inside
    the layer the index-3 variables are only ``O(h^(k-1))``: the difference
    quotient of the velocities sees the jump from the start values to the
    BDF's own ``O(h^k)`` error, divided by ``h``; it decays with the
    parasitic roots of the BDF.  So the max-norm of the controls over the
    whole interval shows order ``k - 1``, and order ``k`` away from ``t0``
    (``tests/test_convergence.py`` measures both).  The start-up keeps the
    order of the positions and velocities: the first ``k - 1`` steps are
    taken by Radau IIA on a sub-grid fine enough that its velocity error
    ``O(h_sub^3)`` is ``O(h^k)``.
    """

    def __init__(self, k: int = 2):
        if k not in BDF_ALPHA:
            raise ValueError(f"BDF order {k} not available; choose 1 to 5")
        self.k = k
        self.name = "backward Euler" if k == 1 else f"BDF{k}"
        self.orders = {"positions": k, "velocities": k, "index3": k}

    def _step_impl(self, f, t, y0, stats, gam):
        k = self.k
        if k == 1:
            # two rows of history: the loop then starts each step from the
            # extrapolation 2 y_n - y_{n-1} (one Newton iteration less)
            return self._run_bdf(f, 1, t, np.array([y0, y0]), stats, gam)
        h = t[1] - t[0]
        span = t[-1] - t[0]
        h_sub = span * (h / span) ** (k / 3.0) if k > 3 else h
        m = int(min(max(math.ceil(h / h_sub - 1e-9), 1), 400))
        nstart = min(k - 1, t.size - 1)
        ts = t[0] + (h / m) * np.arange(nstart * m + 1)
        Ys = self._run_radau(f, ts, y0, stats, count_steps=False)  # start-up sub-steps
        stats.steps += nstart
        start = [y0] + [Ys[m * (j + 1) - 1] for j in range(nstart)]
        if nstart == t.size - 1:
            return np.array(start[1:])
        hist = np.array(start[::-1])  # hist[0] = y_{k-1}
        Yb = self._run_bdf(f, k, t[nstart:], hist, stats, gam[nstart:])
        return np.vstack([np.array(start[1:]), Yb])


class BackwardEuler(BDF):
    """Backward Euler, (26a)-(26d) on (25) and (27a)-(27f) on (21).

    Order 1 in positions, velocities and controls on index-3 DAEs (Ascher &
    Petzold, *Computer Methods for ODEs and DAEs*, 1998, Sect. 10.1.1).
    """

    def __init__(self):
        super().__init__(1)


class RadauIIA(Integrator):
    """3-stage Radau IIA (order 5 for ODEs).

    On index-3 Hessenberg DAEs the global errors are ``O(h^5)`` in positions,
    ``O(h^3)`` in velocities and ``O(h^2)`` in the index-3 variables
    (Hairer, Lubich & Roche, *The Numerical Solution of DAE Systems by
    Runge-Kutta Methods*, LNM 1409, 1989; Hairer & Wanner II, Sect. VII.4).
    On the unreduced index-5 form it does not converge in the controls
    (seed Sect. 2).
    """

    name = "Radau IIA"
    orders = {"positions": 5, "velocities": 3, "index3": 2}

    def _step_impl(self, f, t, y0, stats, gam):
        return self._run_radau(f, t, y0, stats)


METHODS = {
    "be": BackwardEuler,
    "bdf2": lambda: BDF(2),
    "bdf3": lambda: BDF(3),
    "bdf4": lambda: BDF(4),
    "bdf5": lambda: BDF(5),
    "radau": RadauIIA,
}


def get_method(name: str) -> Integrator:
    try:
        return METHODS[name]()
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}; choose one of {sorted(METHODS)}") from None


def _check_initial(f: Formulation, y0: np.ndarray, initial: dict) -> None:
    names = f.variable_names
    for k, v in initial.items():
        if k not in names:
            raise InconsistentInitialValuesError(f"initial value for unknown variable {k!r}; the variables are {names}")
        i = names.index(k)
        if abs(y0[i] - float(v)) > 1e-8 * (1 + abs(y0[i])):
            raise InconsistentInitialValuesError(
                f"initial value {k} = {v} is inconsistent with the servo constraints at t0 "
                f"(the constraints and hidden constraints give {k} = {y0[i]:.10g}); omit it to use the consistent value"
            )
