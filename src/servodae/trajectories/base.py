"""The contract of a reference trajectory ``gamma(t)`` (:class:`Trajectory`)
and the validation of the arguments that the constructors share."""

from __future__ import annotations

import abc

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import DimensionError, ParameterError, TrajectorySmoothnessError

__all__ = ["ANALYTIC", "Trajectory"]

#: Smoothness reported for a path that is C^infinity on [t0, tf].
ANALYTIC: int = 10**6


def _ordinal(j: int) -> str:
    suffix = "th" if 10 <= j % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(j % 10, "th")
    return f"{j}{suffix}"


def _check_order(order: int, name: str = "order") -> int:
    if isinstance(order, bool) or int(order) != order or order < 0:
        raise ParameterError(f"{name} must be a non-negative integer, got {order!r}")
    return int(order)


def _check_interval(t0: float, tf: float) -> tuple[float, float]:
    t0, tf = float(t0), float(tf)
    if not (np.isfinite(t0) and np.isfinite(tf)):
        raise ParameterError(f"t0 = {t0} and tf = {tf} must be finite times")
    if tf <= t0:
        raise ParameterError(
            f"the final time tf = {tf} s must exceed the initial time t0 = {t0} s; "
            "swap them or lengthen the maneuver"
        )
    return t0, tf


def _as_vector(value: ArrayLike, name: str, dim: int | None = None) -> NDArray[np.float64]:
    vec = np.atleast_1d(np.asarray(value, dtype=float))
    expected = "(dim,)" if dim is None else f"({dim},)"
    if vec.ndim != 1 or (dim is not None and vec.shape[0] != dim):
        raise DimensionError(f"{name} must have shape {expected}, got shape {np.shape(value)}")
    if not np.all(np.isfinite(vec)):
        raise ParameterError(f"{name} = {vec} contains NaN or inf; pass finite coordinates")
    return vec


def _as_grid(times: ArrayLike, name: str, minimum: int) -> NDArray[np.float64]:
    """Validate a strictly increasing, finite 1-D time grid."""
    grid = np.asarray(times, dtype=float)
    if grid.ndim != 1:
        raise DimensionError(f"{name} must have shape (K,), got shape {grid.shape}")
    if grid.size < minimum:
        raise DimensionError(f"{name} needs at least {minimum} entries, got {grid.size}")
    bad = np.flatnonzero(~np.isfinite(grid))
    if bad.size:
        raise ParameterError(f"{name}[{bad[0]}] = {grid[bad[0]]}; all times must be finite")
    steps = np.flatnonzero(np.diff(grid) <= 0)
    if steps.size:
        k = steps[0]
        raise ParameterError(
            f"{name} must be strictly increasing, but {name}[{k + 1}] = {grid[k + 1]} s "
            f"does not exceed {name}[{k}] = {grid[k]} s; sort the samples and drop duplicates"
        )
    return grid


def _as_samples(values: ArrayLike, name: str, count: int) -> NDArray[np.float64]:
    """Validate point data of shape (K, dim); a 1-D array is a scalar path."""
    data = np.asarray(values, dtype=float)
    if data.ndim == 1:
        data = data[:, None]
    if data.ndim != 2 or data.shape[0] != count:
        raise DimensionError(
            f"{name} must have shape ({count}, dim) to match the {count} times, "
            f"got shape {np.shape(values)}"
        )
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        k, c = bad[0]
        raise ParameterError(f"{name}[{k}, {c}] is {data[k, c]}; all values must be finite")
    return data


class Trajectory(abc.ABC):
    """A reference path gamma : [t0, tf] -> R^dim with exact derivatives.

    The problems and solvers use :meth:`jets` (derivatives 0..order in the
    kernels' layout), :attr:`smoothness` and :meth:`require` (is the path
    C^order?), and :attr:`t0`, :attr:`tf`, :attr:`dim`.  :meth:`evaluate` and
    ``__call__`` give the same numbers in a layout for readers.

    To implement a new trajectory, subclass this class and keep its contract:

    * ``__init__`` sets the attributes below: ``t0 < tf``, ``dim >= 1``,
      ``smoothness`` and, when derivatives 1..r vanish at an end,
      ``rest_start`` / ``rest_end`` (default 0).  They are promises the
      solvers rely on: ``smoothness`` must not overstate the continuity, and
      a rest order is what lets the path be held at its end value outside
      ``[t0, tf]``.
    * ``_evaluate(t, order)`` returns the exact derivatives 0..order, shape
      ``(order+1, dim, len(t))``, for finite times inside ``[t0, tf]`` and
      any ``order >= 0``; the base class has already validated ``t`` and
      ``order``, absorbed round-off at the ends and handles times outside.
      Derivatives above the degree are zero; at a breakpoint the right-hand
      piece is used.  No finite differences: a servo problem of relative
      degree ``rho`` uses derivatives up to order ``rho`` (the flat solution
      (13) of the cranes the 4th, a chain of ``n`` masses the ``2n``-th).
    * Optionally ``_smoothness_detail()``, where the continuity is lost (for
      the message of :meth:`require`), and a faster :meth:`jets` that returns
      the same numbers in the same layout (as :class:`PiecewisePolynomial`
      does with a compiled kernel).

    Attributes
    ----------
    t0, tf : float
        Start and end of the maneuver, ``t0 < tf``.
    dim : int
        Number of components of gamma.
    smoothness : int
        ``k`` such that gamma is C^k on ``[t0, tf]`` (:data:`ANALYTIC` for
        C^infinity, -1 for a discontinuous path).
    rest_start, rest_end : int
        Number ``r`` of derivatives 1..r that vanish at ``t0`` / ``tf``
        (0 if the path moves there).  Outside ``[t0, tf]`` the path is held at
        its end value, which is only consistent up to that order.
    """

    t0: float
    tf: float
    dim: int
    smoothness: int
    rest_start: int = 0
    rest_end: int = 0

    @abc.abstractmethod
    def _evaluate(self, t: NDArray[np.float64], order: int) -> NDArray[np.float64]:
        """Derivatives 0..order, shape (order+1, dim, len(t)), for t in [t0, tf]."""

    def jets(self, t: ArrayLike, order: int = 4) -> NDArray[np.float64]:
        """Derivatives 0..order in the solvers' layout, shape (N, (order+1)*dim):
        ``out[n, j*dim + i]`` is the j-th derivative of component i at ``t[n]``.
        Any ``order >= 0``; the default 4 is the cranes' relative degree."""
        order = _check_order(order)
        ev = self.evaluate(t, order)
        return np.ascontiguousarray(ev.reshape((order + 1) * self.dim, -1).T)

    def evaluate(self, t: ArrayLike, order: int = 4) -> NDArray[np.float64]:
        """Evaluate gamma and its derivatives.

        Parameters
        ----------
        t : array_like, shape (N,) or scalar
            Times; a scalar is treated as ``N = 1``.
        order : int, optional
            Highest derivative wanted, any ``order >= 0`` (default 4, the
            relative degree of the cranes' servo constraints).

        Returns
        -------
        ndarray, shape (order+1, dim, N)
            ``out[j, :, n]`` is the j-th derivative of gamma at ``t[n]``.  At a
            breakpoint the right-hand piece is used (one-sided derivatives of
            order above :attr:`smoothness`).

        Raises
        ------
        TrajectorySmoothnessError
            If some ``t`` lies outside ``[t0, tf]`` and the path is not at rest
            at that end up to ``max(order, 1)`` (a ``ValueError``).
        ParameterError
            If ``t`` contains NaN or ``order`` is negative.
        DimensionError
            If ``t`` is not scalar or 1-D.
        """
        order = _check_order(order)
        times = np.atleast_1d(np.asarray(t, dtype=float))
        if times.ndim != 1:
            raise DimensionError(f"t must be a scalar or have shape (N,), got shape {np.shape(t)}")
        if not np.all(np.isfinite(times)):
            k = int(np.flatnonzero(~np.isfinite(times))[0])
            raise ParameterError(f"t[{k}] = {times[k]}; evaluation times must be finite")
        # Absorb round-off in the caller's time grid (e.g. t0 + n*h overshooting tf).
        slack = 8 * np.finfo(float).eps * max(abs(self.t0), abs(self.tf), self.tf - self.t0)
        before = times < self.t0 - slack
        after = times > self.tf + slack
        inside = ~(before | after)
        out = np.zeros((order + 1, self.dim, times.size))
        out[:, :, inside] = self._evaluate(np.clip(times[inside], self.t0, self.tf), order)
        for mask, end, rest, word in (
            (before, self.t0, self.rest_start, "before t0"),
            (after, self.tf, self.rest_end, "after tf"),
        ):
            if not mask.any():
                continue
            needed = max(order, 1)
            if rest < needed:
                state = "moves" if rest == 0 else f"is at rest only up to order {rest}"
                raise TrajectorySmoothnessError(
                    f"gamma is requested at t = {times[mask][0]:.6g} s, {word} = {end:.6g} s, "
                    f"where the path {state} (rest up to order {needed} needed), so it "
                    "cannot be held at its end value; evaluate inside [t0, tf] or use a path "
                    f"at rest to order {needed} at both ends: {_remedy(needed, at_rest=True)}"
                )
            out[0][:, mask] = self._evaluate(np.array([end]), 0)[0]
        return out

    def __call__(self, t: ArrayLike) -> NDArray[np.float64]:
        """Positions gamma(t): shape (dim, N) for t of shape (N,), (dim,) for a scalar."""
        positions = self.evaluate(t, order=0)[0]
        return positions[:, 0] if np.ndim(t) == 0 else positions

    def _smoothness_detail(self) -> str:
        """Where the smoothness is lost, for error messages (may be empty)."""
        return ""

    def require(self, order: int, name: str = "the problem", *, at_rest: bool = False) -> None:
        """Check that the path has continuous derivatives up to ``order``.

        Parameters
        ----------
        order : int
            Derivatives needed, usually the relative degree ``rho`` of the
            servo constraints (4 for the cranes of the seed, ``2n`` for a
            chain of ``n`` masses).
        name : str, optional
            Who needs them, for the message.
        at_rest : bool, optional
            Also require derivatives 1..order to vanish at ``t0`` and ``tf``
            (``rest_start, rest_end >= order``): the system then starts and
            ends in equilibrium and the path may be held outside ``[t0, tf]``.

        Raises
        ------
        TrajectorySmoothnessError
            If ``smoothness < order`` (or, with ``at_rest``, a rest order is
            below ``order``); the message names the order needed, the order
            the path has, the time where it is lost (when known) and a path
            that has it.
        """
        order = _check_order(order)
        if self.smoothness < order:
            have = "discontinuous" if self.smoothness < 0 else f"only C^{self.smoothness}"
            raise TrajectorySmoothnessError(
                f"reference is {have}{self._smoothness_detail()} but {name} needs derivatives "
                f"up to order {order}; use a C^{order} path: {_remedy(order)}"
            )
        if not at_rest:
            return
        for rest, end, word in ((self.rest_start, self.t0, "t0"), (self.rest_end, self.tf, "tf")):
            if rest < order:
                size = np.abs(self.evaluate(end, rest + 1)[rest + 1, :, 0]).max()
                raise TrajectorySmoothnessError(
                    f"reference is at rest only up to order {rest} at {word} = {end:.6g} s (its "
                    f"{_ordinal(rest + 1)} derivative is {size:.3g} there) but {name} needs rest up "
                    f"to order {order} at both ends; use a path at rest to order {order}: "
                    f"{_remedy(order, at_rest=True)}"
                )


def _remedy(order: int, at_rest: bool = False) -> str:
    """The constructors that give a path of the order needed, for messages."""
    paths = f"rest_to_rest(..., rest_order={order}) or waypoint_path(..., continuity={order})"
    return paths if at_rest else f"{paths} (or from_samples(..., order_needed={order}) for sampled data)"
