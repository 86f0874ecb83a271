"""Reference trajectories gamma(t) for servo constraints, with exact derivatives.

A servo constraint ``x_load(q) = gamma(t)`` of relative degree ``r`` needs
``gamma`` and its time derivatives up to order ``r`` (4 for the cranes of the
seed paper, more for some reductions).  Every trajectory here is an exact
piecewise polynomial, so its derivatives are obtained by differentiating
coefficients, never by finite differences, and are evaluated vectorised over
time:

* :func:`rest_to_rest` -- the seed's rest-to-rest maneuvers, the degree-9
  polynomial of eqs. (28)-(29) and the three-phase profile of Sect. 7.4
  (as corrected in the errata);
* :func:`waypoint_path` -- a path through several waypoints, at rest at both
  ends;
* :func:`from_samples` -- a sampled reference, accepted only when the samples
  determine the derivatives the problem needs;
* :class:`PiecewisePolynomial` -- the common representation, which measures
  its own smoothness at the breakpoints.

References
----------
.. [1] "Index reduction by minimal extension for the inverse dynamics
   simulation of cranes" (the seed paper): eqs. (28)-(29) (overhead crane),
   Sect. 7.4 (rotary crane); corrections in the seed's ERRATA.md.
"""

from __future__ import annotations

import abc
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from scipy.interpolate import BSpline

from ..errors import DimensionError, ParameterError, TrajectorySmoothnessError

__all__ = [
    "ANALYTIC",
    "Trajectory",
    "PiecewisePolynomial",
    "poly9_profile",
    "three_phase_profile",
    "rest_to_rest",
    "waypoint_path",
    "from_samples",
]

#: Smoothness reported for a path that is C^infinity on [t0, tf].
ANALYTIC: int = 10**6

# Relative tolerance for "this derivative is continuous / vanishes", measured
# against the size of the Horner terms that make up the derivative on the
# piece (plus the round-off floor of _roundoff_floor): well above round-off,
# well below any genuine jump.
_RTOL_CONTINUITY = 1e-9

_POLY9 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0])


def _roundoff_floor(
    magnitude: ArrayLike, width: ArrayLike, degree: int, j: int
) -> NDArray[np.float64]:
    """Round-off level of a j-th derivative of a degree-``degree`` piecewise
    polynomial with values of size ``magnitude`` on pieces of width ``width``.

    Each differentiation multiplies by at most the degree and divides by the
    width; 1e3 is a safety factor on the unit round-off.
    """
    falling = math.perm(degree, j) if j <= degree else 0
    return 1e3 * np.finfo(float).eps * falling * np.asarray(magnitude) / np.asarray(width) ** j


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

    Subclasses set the attributes below and implement ``_evaluate`` for times
    inside ``[t0, tf]``; the base class validates input, handles times outside
    the interval and checks smoothness requirements.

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
        ``out[n, j*dim + i]`` is the j-th derivative of component i at ``t[n]``."""
        ev = self.evaluate(t, order)
        return np.ascontiguousarray(ev.reshape((order + 1) * self.dim, -1).T)

    def evaluate(self, t: ArrayLike, order: int = 4) -> NDArray[np.float64]:
        """Evaluate gamma and its derivatives.

        Parameters
        ----------
        t : array_like, shape (N,) or scalar
            Times; a scalar is treated as ``N = 1``.
        order : int, optional
            Highest derivative wanted (default 4).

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
            if rest < max(order, 1):
                state = "moves" if rest == 0 else f"is at rest only up to order {rest}"
                raise TrajectorySmoothnessError(
                    f"gamma is requested at t = {times[mask][0]:.6g} s, {word} = {end:.6g} s, "
                    f"where the path {state} (rest up to order {max(order, 1)} needed), so it "
                    "cannot be held at its end value; evaluate inside [t0, tf] or use a path "
                    "that starts and ends at rest (rest_to_rest, waypoint_path)"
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

    def require(self, order: int, name: str = "the problem") -> None:
        """Check that the path has continuous derivatives up to ``order``.

        Parameters
        ----------
        order : int
            Derivatives needed, usually the relative degree of the servo
            constraints (4 for the cranes of the seed).
        name : str, optional
            Who needs them, for the message.

        Raises
        ------
        TrajectorySmoothnessError
            If ``smoothness < order``; the message names the order, the time
            where continuity is lost (when known) and a remedy.
        """
        order = _check_order(order)
        if self.smoothness < order:
            raise TrajectorySmoothnessError(
                f"reference is only C^{self.smoothness}{self._smoothness_detail()} but {name} "
                f"needs derivatives up to order {order}; use a C^{order} path such as "
                f"rest_to_rest(...) or waypoint_path(..., continuity={order})"
            )


class PiecewisePolynomial(Trajectory):
    """Piecewise polynomial path with exact derivatives and measured smoothness.

    On piece ``k``, ``t_k <= t < t_{k+1}`` (the last piece includes ``tf``),
    component ``i`` is ``sum_p coefficients[k, i, p] * (t - t_k)**p``, the
    ascending convention of :mod:`numpy.polynomial` in local time.

    Parameters
    ----------
    breakpoints : array_like, shape (n+1,)
        Strictly increasing times ``t_0 < ... < t_n``; ``t0 = t_0``, ``tf = t_n``.
    coefficients : array_like, shape (n, dim, degree+1)
        Polynomial coefficients per piece and component.

    Attributes
    ----------
    smoothness : int
        Largest ``k`` such that derivatives 0..k agree at every interior
        breakpoint to relative tolerance 1e-9 (relative to the size of the
        terms that make up each derivative); :data:`ANALYTIC` when the pieces
        join into one polynomial, -1 when the path jumps.
    rest_start, rest_end : int
        Number of leading derivatives 1..r vanishing at ``t0`` / ``tf`` (same
        tolerance; :data:`ANALYTIC` for a constant path).

    Examples
    --------
    A ramp whose slope changes from 1 to 2 at t = 1 is C^0:

    >>> path = PiecewisePolynomial([0.0, 1.0, 2.0], [[[0.0, 1.0]], [[1.0, 2.0]]])
    >>> path.smoothness, path(1.5)
    (0, array([2.]))
    """

    def __init__(self, breakpoints: ArrayLike, coefficients: ArrayLike) -> None:
        breaks = _as_grid(breakpoints, "breakpoints", minimum=2)
        coefs = np.asarray(coefficients, dtype=float)
        n = breaks.size - 1
        if coefs.ndim != 3 or coefs.shape[0] != n or coefs.shape[1] < 1 or coefs.shape[2] < 1:
            raise DimensionError(
                f"coefficients must have shape ({n}, dim, degree+1) for {n} pieces, "
                f"got shape {coefs.shape}"
            )
        if not np.all(np.isfinite(coefs)):
            raise ParameterError("coefficients contain NaN or inf; pass finite coefficients")
        self._breaks = breaks
        self.t0, self.tf = float(breaks[0]), float(breaks[-1])
        self.dim = coefs.shape[1]
        self.degree = coefs.shape[2] - 1
        # _derivs[j][k, i, p]: coefficient of x**p in the j-th derivative.
        self._derivs = [coefs]
        for _ in range(self.degree):
            prev = self._derivs[-1]
            self._derivs.append(prev[..., 1:] * np.arange(1, prev.shape[-1]))
        self._measure_smoothness()

    def jets(self, t: ArrayLike, order: int = 4) -> NDArray[np.float64]:
        """As :meth:`Trajectory.jets`; inside ``[t0, tf]`` a compiled Horner
        loop writes the solvers' layout directly (the reference jets were the
        largest cost of the flat reference on long grids)."""
        times = np.atleast_1d(np.asarray(t, dtype=float))
        if times.ndim != 1 or order < 0 or times.size == 0 or not (times.min() >= self.t0 and times.max() <= self.tf):
            return super().jets(t, order)
        if getattr(self, "_packed", None) is None:
            deg = self.degree
            packed = np.zeros((deg + 1, self._breaks.size - 1, self.dim, deg + 1))
            for j, c in enumerate(self._derivs):
                packed[j, :, :, : c.shape[-1]] = c
            self._packed = packed
        out = np.zeros((times.size, (order + 1) * self.dim))
        _pp_kernel()(self._breaks, self._packed, times, min(order, self.degree), self.dim, out)
        return out

    @classmethod
    def from_bspline(cls, spline: "BSpline") -> "PiecewisePolynomial":
        """Convert a (vector-valued) :class:`scipy.interpolate.BSpline`.

        Taylor coefficients are taken at the left end of every knot interval
        inside the base interval, which is what ``PPoly.from_spline`` does;
        that function rejects vector-valued splines in current SciPy.

        Parameters
        ----------
        spline : BSpline
            Spline with coefficients of shape (n, dim) or (n,).
        """
        k = spline.k
        breaks = np.unique(spline.t[k : spline.t.size - k])
        left = breaks[:-1]
        coefs = [spline(left, nu=j) / math.factorial(j) for j in range(k + 1)]
        coefs = np.stack([c.reshape(left.size, -1) for c in coefs], axis=-1)
        return cls(breaks, coefs)

    @property
    def breakpoints(self) -> NDArray[np.float64]:
        """Breakpoints, shape (n+1,)."""
        return self._breaks.copy()

    @property
    def coefficients(self) -> NDArray[np.float64]:
        """Coefficients in local time, shape (n, dim, degree+1)."""
        return self._derivs[0].copy()

    def _horner(
        self, j: int, piece: NDArray[np.intp], x: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """j-th derivative on the given pieces at local times x, shape (len(x), dim)."""
        coef = self._derivs[j][piece]
        result = coef[..., -1]
        for p in range(coef.shape[-1] - 2, -1, -1):
            result = result * x[:, None] + coef[..., p]
        return result

    def _term_scale(
        self, j: int, piece: NDArray[np.intp], x: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Largest |term| of the j-th derivative at local times x, shape (len(x), dim)."""
        coef = np.abs(self._derivs[j][piece])
        powers = np.abs(x)[:, None, None] ** np.arange(coef.shape[-1])
        return (coef * powers).max(axis=-1)

    def _evaluate(self, t: NDArray[np.float64], order: int) -> NDArray[np.float64]:
        last = self._breaks.size - 2
        piece = np.clip(np.searchsorted(self._breaks, t, side="right") - 1, 0, last)
        x = t - self._breaks[piece]
        out = np.zeros((order + 1, self.dim, t.size))
        pieces = np.unique(piece)
        if pieces.size > 32:
            for j in range(min(order, self.degree) + 1):
                out[j] = self._horner(j, piece, x).T
            return out
        # Few pieces (the maneuvers): Horner with each piece's coefficients
        # broadcast instead of gathering a (len(t), dim, degree+1) array per
        # derivative, which dominated long grids (4x faster at 10^5 points).
        for k in pieces:
            sel = np.flatnonzero(piece == k)
            whole = sel.size == t.size
            xs = x if whole else x[sel]
            for j in range(min(order, self.degree) + 1):
                coef = self._derivs[j][k]  # (dim, degree + 1 - j)
                r = np.repeat(coef[:, -1:], xs.size, axis=1)
                for p in range(coef.shape[-1] - 2, -1, -1):
                    r *= xs
                    r += coef[:, p : p + 1]
                if whole:
                    out[j] = r
                else:
                    out[j][:, sel] = r
        return out

    def _measure_smoothness(self) -> None:
        """Set smoothness (with the first jump) and the rest orders at both ends."""
        n = self._breaks.size - 1
        widths = np.diff(self._breaks)
        pieces, left, right = np.arange(n), np.arange(n - 1), np.arange(1, n)
        magnitude = self._term_scale(0, pieces, widths).max(axis=0)
        # tolerance[j][k, i]: how far the j-th derivative on piece k may be from
        # "equal" or "zero".  The term scale stays meaningful where the derivative
        # itself vanishes (rest, cruise phase); the floor covers components whose
        # derivatives are pure round-off (a constant sampled by a spline).
        # The floor is taken on the largest component: a component whose
        # coefficients are round-off of the others (a displacement of 1e-311 m
        # beside metres) must not be judged on its own, subnormal, scale.
        tolerance = [
            _RTOL_CONTINUITY * self._term_scale(j, pieces, widths)
            + _roundoff_floor(np.full_like(magnitude, magnitude.max(initial=0.0)), widths[:, None], self.degree, j)
            for j in range(self.degree + 1)
        ]
        self.smoothness, self._jump = ANALYTIC, None
        for j in range(self.degree + 1):
            gap = np.abs(
                self._horner(j, left, widths[:-1]) - self._horner(j, right, np.zeros(n - 1))
            )
            allowed = np.maximum(tolerance[j][left], tolerance[j][right])
            broken = np.flatnonzero((gap > allowed).any(axis=1))
            if broken.size:
                self.smoothness, self._jump = j - 1, (float(self._breaks[broken[0] + 1]), j)
                break

        def rest(piece: int, x: float) -> int:
            for j in range(1, self.degree + 1):
                value = np.abs(self._horner(j, np.array([piece]), np.array([x])))[0]
                if (value > tolerance[j][piece]).any():
                    return j - 1
            return ANALYTIC

        self.rest_start = rest(0, 0.0)
        self.rest_end = rest(n - 1, float(widths[-1]))

    def _smoothness_detail(self) -> str:
        if self._jump is None:
            return ""
        time, j = self._jump
        what = "value" if j == 0 else f"{_ordinal(j)} derivative"
        return f" (its {what} jumps at t = {time:.6g} s)"

    def __repr__(self) -> str:
        return (
            f"PiecewisePolynomial(t0={self.t0:g}, tf={self.tf:g}, dim={self.dim}, "
            f"pieces={self._breaks.size - 1}, degree={self.degree}, smoothness={self.smoothness})"
        )


def poly9_profile(t0: float = 0.0, tf: float = 1.0) -> PiecewisePolynomial:
    """Degree-9 rest-to-rest profile s(t) of seed eq. (29).

    ``s = 70 tau^9 - 315 tau^8 + 540 tau^7 - 420 tau^6 + 126 tau^5`` with
    ``tau = (t - t0) / (tf - t0)`` (the seed prints ``t / (tf - t0)``, which
    is the same for its ``t0 = 0``).  ``s(t0) = 0``, ``s(tf) = 1`` and
    derivatives 1..4 vanish at both ends.

    Parameters
    ----------
    t0, tf : float
        Start and end time, ``t0 < tf``.

    Returns
    -------
    PiecewisePolynomial
        One piece, ``dim = 1``, ``smoothness = ANALYTIC``, rest order 4 at
        both ends.

    References
    ----------
    Seed paper, eq. (29).
    """
    t0, tf = _check_interval(t0, tf)
    coefs = _POLY9 / (tf - t0) ** np.arange(_POLY9.size)
    return PiecewisePolynomial([t0, tf], coefs[None, None, :])


def three_phase_profile(
    t0: float = 0.0, tf: float = 20.0, tau0: float | None = None
) -> PiecewisePolynomial:
    """Three-phase profile s(t) of seed Sect. 7.4, as corrected in the errata.

    With ``T = tf - t0`` and local time ``t' = t - t0``:

    * acceleration, ``0 <= t' < tau0``:
      ``s_I = (-5 t'^8/(2 tau0^7) + 10 t'^7/tau0^6 - 14 t'^6/tau0^5 + 7 t'^5/tau0^4) / (T - tau0)``;
    * constant speed ``1/(T - tau0)``, ``tau0 <= t' < T - tau0``:
      ``s_II = (t' - tau0/2) / (T - tau0)``;
    * deceleration, ``T - tau0 <= t' <= T``: ``s_III = 1 - s_I(T - t')``.

    The printed seed formulas (halved t'^6 and t'^5 terms, ``1 + ...`` in
    s_III) are not even continuous; the corrected ones are C^4 at both phase
    boundaries (the 5th derivative jumps), which :attr:`smoothness` confirms.

    Parameters
    ----------
    t0, tf : float
        Start and end time, ``t0 < tf``; the seed has 0 and 20.
    tau0 : float, optional
        Length of the acceleration (and deceleration) phase,
        ``0 < tau0 <= (tf - t0)/2``; default ``(tf - t0)/4`` (5 s in the seed).
        ``tau0 = (tf - t0)/2`` drops the constant-speed phase.

    Returns
    -------
    PiecewisePolynomial
        ``dim = 1``, degree 8, three pieces (two if ``2 tau0 = tf - t0``),
        ``smoothness = 4`` (5 if ``2 tau0 = tf - t0``), rest order 4 at both ends.

    References
    ----------
    Seed paper, Sect. 7.4; ERRATA.md rows on Sect. 7.4.
    """
    t0, tf = _check_interval(t0, tf)
    span = tf - t0
    tau0 = span / 4 if tau0 is None else float(tau0)
    if not (0 < tau0 <= span / 2):
        raise ParameterError(
            f"tau0 = {tau0} s must satisfy 0 < tau0 <= (tf - t0)/2 = {span / 2:g} s, "
            "so that acceleration and deceleration fit into the maneuver"
        )
    cruise = span - tau0
    accel = np.zeros(9)
    accel[5:] = np.array([7 / tau0**4, -14 / tau0**5, 10 / tau0**6, -5 / (2 * tau0**7)]) / cruise
    pieces = [accel]
    breaks = [t0, t0 + tau0]
    if 2 * tau0 < span:
        pieces.append(np.pad([tau0 / (2 * cruise), 1 / cruise], (0, 7)))
        breaks.append(tf - tau0)
    # s_III(x) = 1 - s_I(w - x) in the local time x of the last piece.  Reflecting
    # about its floating-point width w (not tau0) makes gamma rest exactly at t = tf.
    width = tf - breaks[-1]
    decel = -np.polynomial.Polynomial(accel)(np.polynomial.Polynomial([width, -1.0])).coef
    decel[0] += 1.0
    pieces.append(np.pad(decel, (0, 9 - decel.size)))
    breaks.append(tf)
    return PiecewisePolynomial(breaks, np.array(pieces)[:, None, :])


def rest_to_rest(
    start: ArrayLike,
    end: ArrayLike,
    t0: float,
    tf: float,
    profile: str = "poly9",
    tau0: float | None = None,
) -> PiecewisePolynomial:
    """Straight-line rest-to-rest maneuver ``gamma = g0 + (gf - g0) s(t)``, seed eq. (28).

    Parameters
    ----------
    start, end : array_like, shape (dim,)
        ``g0 = gamma(t0)`` and ``gf = gamma(tf)``; a scalar means ``dim = 1``.
    t0, tf : float
        Start and end time, ``t0 < tf``.
    profile : {"poly9", "three_phase"}, optional
        ``"poly9"``: the degree-9 polynomial of eq. (29) (analytic on
        ``[t0, tf]``); ``"three_phase"``: accelerate, cruise, decelerate as in
        Sect. 7.4 (C^4, constant speed in the middle phase).  Both are at rest
        to order 4 at the ends; see :func:`poly9_profile`,
        :func:`three_phase_profile`.
    tau0 : float, optional
        Acceleration-phase length for ``"three_phase"`` (default ``(tf - t0)/4``).

    Returns
    -------
    PiecewisePolynomial
        Path of dimension ``dim``; held at its end values outside ``[t0, tf]``.

    Raises
    ------
    DimensionError
        If ``start`` and ``end`` are not vectors of the same shape.
    ParameterError
        If ``tf <= t0``, a value is not finite, ``profile`` is unknown, or
        ``tau0`` is out of range or given for ``"poly9"``.

    References
    ----------
    Seed paper, eqs. (28)-(29) and Sect. 7.4.

    Examples
    --------
    >>> gamma = rest_to_rest([5, 0, -5], [-2, 2, -2], 0.0, 20.0, "three_phase")
    >>> gamma.evaluate(10.0, order=1)[1, :, 0] * 15
    array([-7.,  2.,  3.])
    """
    g0 = _as_vector(start, "start")
    gf = _as_vector(end, "end", dim=g0.size)
    if profile == "poly9":
        if tau0 is not None:
            raise ParameterError("tau0 applies only to profile='three_phase'; drop it for 'poly9'")
        s = poly9_profile(t0, tf)
    elif profile == "three_phase":
        s = three_phase_profile(t0, tf, tau0)
    else:
        raise ParameterError(f"profile must be 'poly9' or 'three_phase', got {profile!r}")
    coefs = s.coefficients * (gf - g0)[None, :, None]
    coefs[:, :, 0] += g0
    return PiecewisePolynomial(s.breakpoints, coefs)


def waypoint_path(
    times: ArrayLike, waypoints: ArrayLike, continuity: int = 4
) -> PiecewisePolynomial:
    """Path through waypoints, at rest at the first and last one.

    Each component is the interpolating spline of odd degree
    ``2*continuity + 1`` with knots at the waypoint times and end conditions
    "derivatives 1..continuity vanish" at both ends
    (:func:`scipy.interpolate.make_interp_spline`).  Odd degree makes those
    ``2*continuity`` end conditions exactly the ones the spline needs, and
    gives continuity ``2*continuity >= continuity`` at interior waypoints.
    With two waypoints and ``continuity = 4`` it is the poly9 maneuver of seed
    eq. (29).  High-degree splines can overshoot between unevenly spaced
    waypoints; check the path if the spacing varies a lot.

    Parameters
    ----------
    times : array_like, shape (K,)
        Strictly increasing waypoint times, ``K >= 2``.
    waypoints : array_like, shape (K, dim)
        Positions; a 1-D array of length K is a scalar path.
    continuity : int, optional
        Order up to which the path is continuous and at rest at the ends
        (default 4, the relative degree of the crane servo constraints).

    Returns
    -------
    PiecewisePolynomial
        ``smoothness >= continuity`` and rest order ``>= continuity`` at both ends.

    Raises
    ------
    DimensionError
        If ``times`` is not 1-D with ``K >= 2`` or ``waypoints`` is not (K, dim).
    ParameterError
        If times are not strictly increasing, data are not finite, or
        ``continuity < 1``.

    Examples
    --------
    >>> path = waypoint_path([0.0, 1.0, 3.0], [[0.0, 0.0], [1.0, 2.0], [0.0, 3.0]])
    >>> bool(path.smoothness >= 4), path(1.0)
    (True, array([1., 2.]))
    """
    grid = _as_grid(times, "times", minimum=2)
    points = _as_samples(waypoints, "waypoints", grid.size)
    continuity = _check_order(continuity, "continuity")
    if continuity < 1:
        raise ParameterError("continuity must be at least 1 for a path that is at rest at its ends")
    rest = [(j, np.zeros(points.shape[1])) for j in range(1, continuity + 1)]
    from scipy.interpolate import make_interp_spline  # lazy: scipy costs 0.3 s at import

    spline = make_interp_spline(grid, points, k=2 * continuity + 1, bc_type=(rest, rest))
    return PiecewisePolynomial.from_bspline(spline)


def from_samples(
    t: ArrayLike,
    values: ArrayLike,
    order_needed: int = 4,
    rtol: float = 1e-2,
) -> PiecewisePolynomial:
    """Reference from samples, accepted only if they determine its derivatives.

    The path is the not-a-knot interpolating spline ``S_all`` of degree
    ``k = m + 1`` (``m = order_needed``) through all samples, so it is C^m.

    Acceptance criterion (a Richardson-type self-consistency check): a second
    spline ``S_half`` of the same degree is built from every other sample
    (even indices, plus the last sample).  At all sample times and the
    midpoints between them, for every derivative order ``j = 0..m`` and
    component ``i``, the two must agree::

        |S_all_i^(j) - S_half_i^(j)| <= rtol * max_t |S_all_i^(j)|
                                        + 1e3 eps max|y_i| k!/(k-j)! / h^j

    For samples of a smooth function with spacing h the error of the j-th
    derivative of a degree-k spline is ``C h^(k+1-j)``, so the difference is
    about ``2^(k+1-j) - 1 >= 3`` times the error of ``S_all``: accepted
    samples have derivative errors up to order m of about ``rtol/3`` of each
    derivative's peak or less (it is an estimate, not a bound; the tests find
    the true error below ``rtol``).  The last term is the round-off level of
    a j-th derivative computed from data of that size and local spacing h; it keeps
    constant components from being refused.  Samples that are too coarse or
    noisy, or of a path that is not C^m, make the two splines disagree at
    order m by a large fraction of the derivative itself (the disagreement
    near a kink grows like ``h^-(m-c)`` for a C^c path).  The check cannot see
    features narrower than the sample spacing that both grids miss
    (aliasing), and the not-a-knot ends make the highest derivatives least
    accurate near ``t0`` and ``tf``, which is usually where a refusal points.

    Parameters
    ----------
    t : array_like, shape (N,)
        Strictly increasing sample times.  ``N >= 2*order_needed + 2`` so that
        the half grid still determines a spline of degree ``m + 1``.
    values : array_like, shape (N, dim)
        Samples; a 1-D array of length N is a scalar path.
    order_needed : int, optional
        Derivatives the problem needs (default 4).
    rtol : float, optional
        Relative tolerance of the check (default 1e-2).

    Returns
    -------
    PiecewisePolynomial
        Degree ``m + 1``, ``smoothness = m``; generally not at rest at the
        ends, so evaluating outside ``[t0, tf]`` raises.

    Raises
    ------
    TrajectorySmoothnessError
        If the samples are too few, or fail the check; the message names the
        time, the derivative order and the size of the disagreement.
    DimensionError
        If ``t`` is not 1-D or ``values`` is not (N, dim).
    ParameterError
        If times are not strictly increasing or data are not finite.

    Examples
    --------
    >>> t = np.linspace(0.0, 3.0, 301)
    >>> gamma = from_samples(t, np.sin(t)[:, None])
    >>> round(float(gamma.evaluate(1.0, order=4)[4, 0, 0]), 3)
    0.841
    """
    m = _check_order(order_needed, "order_needed")
    minimum = 2 * m + 2
    grid = np.asarray(t, dtype=float)
    if grid.ndim == 1 and grid.size < minimum:
        raise TrajectorySmoothnessError(
            f"{grid.size} samples cannot determine derivatives up to order {m}: the spline "
            f"needs {m + 2} and the check of its derivatives {minimum}; pass more samples"
        )
    grid = _as_grid(grid, "t", minimum=minimum)
    data = _as_samples(values, "values", grid.size)
    if not rtol > 0:
        raise ParameterError(f"rtol must be positive, got {rtol!r}")
    k = m + 1
    from scipy.interpolate import make_interp_spline

    full = make_interp_spline(grid, data, k=k)
    keep = np.union1d(np.arange(0, grid.size, 2), [grid.size - 1])
    half = make_interp_spline(grid[keep], data[keep], k=k)

    # Check at the samples and the midpoints, each with its local spacing for
    # the round-off floor (a global minimum spacing would let one close pair
    # of samples switch the check off everywhere).
    steps = np.diff(grid)
    check = np.empty(2 * grid.size - 1)
    check[0::2], check[1::2] = grid, 0.5 * (grid[1:] + grid[:-1])
    spacing = np.empty_like(check)
    spacing[1::2] = steps
    spacing[0::2] = np.minimum(np.r_[steps[0], steps], np.r_[steps, steps[-1]])
    magnitude = np.abs(data).max(axis=0)
    worst = (0.0, 0, 0, 0, 0.0, 0.0)  # ratio, order, check index, component, gap, allowed
    for j in range(m + 1):
        ref = full(check, nu=j)
        gap = np.abs(half(check, nu=j) - ref)
        allowed = rtol * np.abs(ref).max(axis=0)
        allowed = allowed + _roundoff_floor(magnitude, spacing[:, None], k, j)
        ratio = gap / np.where(allowed > 0, allowed, np.inf)
        n, i = np.unravel_index(np.argmax(ratio), ratio.shape)
        if ratio[n, i] > worst[0]:
            worst = (float(ratio[n, i]), j, int(n), int(i), float(gap[n, i]), float(allowed[n, i]))
    ratio, j, n, i, gap, allowed = worst
    if ratio > 1:
        what = "value" if j == 0 else f"{_ordinal(j)} derivative"
        raise TrajectorySmoothnessError(
            f"samples do not determine derivatives up to order {m}: near t = {check[n]:.6g} s "
            f"the {what} of component {i} changes by {gap:.3g} when every other sample is "
            f"dropped (allowed: {allowed:.3g}, rtol = {rtol:g} of its peak plus round-off); "
            f"the samples are too coarse or noisy, or the sampled path is not C^{m} -- sample "
            "more densely, smooth the data, or use an analytic path (rest_to_rest, waypoint_path)"
        )
    return PiecewisePolynomial.from_bspline(full)


_PP = None
_prange = range  # numba.prange once the kernel is compiled


def _pp_jets_py(breaks, packed, t, order, dim, out):  # compiled by _pp_kernel
    last = breaks.size - 2
    deg = packed.shape[-1] - 1
    for n in _prange(t.size):
        k = np.searchsorted(breaks, t[n], side="right") - 1
        if k < 0:
            k = 0
        if k > last:
            k = last
        x = t[n] - breaks[k]
        for j in range(order + 1):
            for i in range(dim):
                acc = 0.0
                for p in range(deg - j, -1, -1):
                    acc = acc * x + packed[j, k, i, p]
                out[n, j * dim + i] = acc


def _pp_kernel():
    """The compiled Horner loop (Numba imported on first use only)."""
    global _PP
    if _PP is None:
        import numba

        global _prange
        _prange = numba.prange
        # pointwise independent: both cores share the work on long grids
        _PP = numba.njit(cache=True, parallel=True)(_pp_jets_py)
    return _PP
