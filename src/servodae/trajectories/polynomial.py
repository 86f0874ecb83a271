"""Piecewise polynomial paths: exact derivatives from the coefficients,
smoothness and rest orders measured at the breakpoints, and a compiled Horner
kernel that writes the solvers' layout."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import DimensionError, ParameterError
from .base import ANALYTIC, Trajectory, _as_grid, _check_order, _ordinal

if TYPE_CHECKING:
    from scipy.interpolate import BSpline

__all__ = ["PiecewisePolynomial"]

# Relative tolerance for "this derivative is continuous / vanishes", measured
# against the size of the Horner terms that make up the derivative on the
# piece (plus the round-off floor of _roundoff_floor): well above round-off,
# well below any genuine jump.
_RTOL_CONTINUITY = 1e-9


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


def _chebyshev_cuts(start: float, end: float, pieces: int) -> NDArray[np.float64]:
    """Left ends of ``pieces`` pieces of ``[start, end]``, Chebyshev-spaced (dense
    at both ends), strictly increasing; pieces narrower than the float spacing vanish."""
    cuts = start + (end - start) * (1.0 - np.cos(np.pi * np.arange(pieces) / pieces)) / 2.0
    keep = np.r_[True, np.diff(cuts) > 0] & (cuts < end)
    keep[0] = True
    return cuts[keep]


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
    exact : bool, optional
        True if the coefficients are correctly rounded values of exact ones
        (the profiles of :mod:`.profiles`); then "equal" and "zero" are judged
        against the round-off of the coefficients themselves.  Default False:
        the coefficients may come from data (splines through samples), whose
        round-off is amplified by ``degree!/(degree-j)!/width^j`` in the
        j-th derivative.  That bound is far above the true derivatives of a
        high-degree polynomial cut into narrow pieces, so it would report rest
        orders that are not there.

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

    def __init__(self, breakpoints: ArrayLike, coefficients: ArrayLike, *, exact: bool = False) -> None:
        self._init(breakpoints, coefficients, exact, resolution=None)

    def _init(
        self, breakpoints: ArrayLike, coefficients: ArrayLike, exact: bool, resolution: NDArray[np.float64] | None
    ) -> None:
        """``__init__``; ``resolution`` (shape (n,)) is the width of the data
        interval behind each piece, for the round-off floor (default: the piece)."""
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
        self._exact = bool(exact)
        self._resolution = resolution
        self.t0, self.tf = float(breaks[0]), float(breaks[-1])
        self.dim = coefs.shape[1]
        self.degree = coefs.shape[2] - 1
        # _derivs[j][k, i, p]: coefficient of x**p in the j-th derivative.
        self._derivs = [coefs]
        for _ in range(self.degree):
            prev = self._derivs[-1]
            self._derivs.append(prev[..., 1:] * np.arange(1, prev.shape[-1]))
        for k in _MEASURED:
            self.__dict__.pop("_m" + k, None)
        self._measure_at = np.diff(breaks) if resolution is None else resolution

    # Smoothness and rest orders are measured when first asked for: a sweep
    # over maneuvers makes a path per case and never asks.
    def _measured(name: str):  # noqa: N805 - a property factory in the class body
        def get(self):
            if "_m" + name not in self.__dict__:
                self._measure_smoothness(self._measure_at)
            return self.__dict__["_m" + name]

        def put(self, value):
            self.__dict__["_m" + name] = value

        return property(get, put)

    smoothness = _measured("smoothness")
    rest_start = _measured("rest_start")
    rest_end = _measured("rest_end")
    _jump = _measured("_jump")
    del _measured

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_last_jets", None)  # a cache of the last grid's jets
        return state

    def jets(self, t: ArrayLike, order: int = 4) -> NDArray[np.float64]:
        """As :meth:`Trajectory.jets`; inside ``[t0, tf]`` a compiled Horner
        loop writes the solvers' layout directly (the reference jets were the
        largest cost of the flat reference on long grids; against SciPy's
        ``PPoly`` and its ``derivative()`` on the same path it is 1.7x to 3.7x
        faster, ``bench/trajectory_jets.py``).  Any ``order``:
        the columns of derivatives above :attr:`degree` are exact zeros."""
        order = _check_order(order)
        times = np.atleast_1d(np.asarray(t, dtype=float))
        if times.ndim != 1 or times.size == 0 or not (times.min() >= self.t0 and times.max() <= self.tf):
            return super().jets(t, order)
        # one solve asks for the jets of the same grid several times (the
        # method's form, the exact inverse on the grid, at several orders):
        # the last grid's jets are kept, and a lower order is their first columns
        key = (times.size, times.tobytes()) if times.size > 1 else None
        last = self.__dict__.get("_last_jets")
        if key is not None and last is not None and last[0] == key and last[1] >= order:
            return last[2][:, : (order + 1) * self.dim].copy()
        if getattr(self, "_packed", None) is None:
            # packed[k, p, j*dim + i]: coefficient of x**p in the j-th derivative of
            # component i on piece k, so that one power p updates all derivatives
            # with one contiguous (vectorizable) loop.
            deg = self.degree
            packed = np.zeros((self._breaks.size - 1, deg + 1, deg + 1, self.dim))
            for j, c in enumerate(self._derivs):
                packed[:, : c.shape[-1], j, :] = c.transpose(0, 2, 1)
            self._packed = packed.reshape(self._breaks.size - 1, deg + 1, (deg + 1) * self.dim)
        out = np.zeros((times.size, (order + 1) * self.dim))
        from ..codegen import runtime

        lib = runtime.runtime()
        if lib is not None and times.size < PARALLEL_C_MAX:  # the C loop (no Numba in the process)
            self._breaks = np.ascontiguousarray(self._breaks, dtype=float)
            runtime.pp_jets(lib, self._breaks, self._packed, np.ascontiguousarray(times), min(order, self.degree), self.dim, out)
        else:
            _pp_kernel(times.size)(self._breaks, self._packed, times, min(order, self.degree), self.dim, out)
        if key is not None and times.size <= _KEEP_JETS:
            self._last_jets = (key, order, out.copy())
        return out

    @classmethod
    def from_bspline(cls, spline: BSpline, pieces: int = 1) -> PiecewisePolynomial:
        """Convert a (vector-valued) :class:`scipy.interpolate.BSpline`.

        Taylor coefficients are taken at the left end of every knot interval
        inside the base interval, which is what ``PPoly.from_spline`` does;
        that function rejects vector-valued splines in current SciPy.

        Parameters
        ----------
        spline : BSpline
            Spline with coefficients of shape (n, dim) or (n,).
        pieces : int, optional
            Cut every knot interval into this many Chebyshev-spaced pieces
            (Taylor coefficients from the spline at each cut), which keeps the
            monomial form of a high degree accurate (see :mod:`.profiles`).
        """
        k = spline.k
        knots = np.unique(spline.t[k : spline.t.size - k])
        cuts = [_chebyshev_cuts(a, b, pieces) for a, b in zip(knots[:-1], knots[1:])]
        left = np.concatenate(cuts)
        breaks = np.append(left, knots[-1])
        resolution = np.repeat(np.diff(knots), [c.size for c in cuts])
        coefs = [spline(left, nu=j) / math.factorial(j) for j in range(k + 1)]
        coefs = np.stack([c.reshape(left.size, -1) for c in coefs], axis=-1)
        path = cls.__new__(cls)
        path._init(breaks, coefs, exact=False, resolution=resolution)
        # A spline of degree k is C^(k - multiplicity) at a knot; more measured
        # continuity is a jump below the tolerance (a fit of smooth data), not
        # derivatives that may be used.
        inner = spline.t[k + 1 : spline.t.size - k - 1]
        if inner.size:
            path._cap_smoothness(k - int(np.unique(inner, return_counts=True)[1].max()))
        return path

    @classmethod
    def from_ppoly(cls, pp, *, exact: bool = False) -> PiecewisePolynomial:
        """A path from SciPy's piecewise polynomial.

        Parameters
        ----------
        pp : scipy.interpolate.PPoly or scipy.interpolate.BPoly
            Coefficients ``c`` of shape ``(degree+1, n)`` (scalar) or
            ``(degree+1, n, dim)``; a ``BPoly`` (Bernstein basis, e.g. from
            :meth:`BPoly.from_derivatives`) is converted to the power basis
            first.
        exact : bool, optional
            As in :class:`PiecewisePolynomial`.

        Examples
        --------
        >>> from scipy.interpolate import BPoly
        >>> bp = BPoly.from_derivatives([0.0, 2.0], [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])  # C^2, at rest to order 2
        >>> path = PiecewisePolynomial.from_ppoly(bp)
        >>> path.degree, path.rest_start, float(path(1.0)[0])
        (5, 2, 0.5)
        """
        from scipy.interpolate import BPoly, PPoly

        if isinstance(pp, BPoly):
            pp = PPoly.from_bernstein_basis(pp)
        if not isinstance(pp, PPoly):
            raise ParameterError(f"from_ppoly needs a scipy.interpolate.PPoly or BPoly, got {type(pp).__name__}")
        c = np.asarray(pp.c, dtype=float)
        if c.ndim == 2:
            c = c[:, :, None]
        if c.ndim != 3:
            raise DimensionError(f"PPoly coefficients must have shape (degree+1, n) or (degree+1, n, dim), got {pp.c.shape}")
        x = np.asarray(pp.x, dtype=float)
        if x.size >= 2 and x[0] > x[-1]:
            raise ParameterError("the PPoly's breakpoints decrease; servodae paths run forward in time")
        # PPoly: sum_m c[m, k] (t - x_k)^(degree - m); here ascending powers per piece
        return cls(x, c[::-1].transpose(1, 2, 0), exact=exact)

    def to_ppoly(self):
        """The same path as a :class:`scipy.interpolate.PPoly` (coefficients
        of shape ``(degree+1, n, dim)``): its ``roots``, ``solve``,
        ``integrate`` and ``derivative`` apply.

        Examples
        --------
        >>> import numpy as np
        >>> path = PiecewisePolynomial([0.0, 1.0, 2.0], [[[0.0, 1.0]], [[1.0, 2.0]]])
        >>> pp = path.to_ppoly()
        >>> float(pp(1.5)[0]), float(pp.derivative()(1.5)[0])
        (2.0, 2.0)
        """
        from scipy.interpolate import PPoly

        return PPoly(self._derivs[0].transpose(2, 0, 1)[::-1].copy(), self._breaks.copy(), extrapolate=True)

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

    def _measure_smoothness(self, resolution: NDArray[np.float64]) -> None:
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
        # Exact coefficients carry only their own rounding: the floor is the
        # round-off of the largest component's terms on the same piece.
        tolerance = []
        for j in range(self.degree + 1):
            scale = self._term_scale(j, pieces, widths)
            if self._exact:
                floor = 1e3 * np.finfo(float).eps * scale.max(axis=1, keepdims=True)
            else:
                floor = _roundoff_floor(np.full_like(magnitude, magnitude.max(initial=0.0)), resolution[:, None], self.degree, j)
            tolerance.append(_RTOL_CONTINUITY * scale + floor)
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

    def _shifted(self, offset: NDArray[np.float64]) -> PiecewisePolynomial:
        """``self + offset`` (shape (dim,)), judged with the same round-off floor."""
        coefs = self.coefficients
        coefs[:, :, 0] += offset
        path = type(self).__new__(type(self))
        path._init(self._breaks, coefs, self._exact, self._resolution)
        if path.smoothness > self.smoothness:  # keep a cap of from_bspline
            path.smoothness, path._jump = self.smoothness, self._jump
        return path

    def _cap_smoothness(self, order: int) -> None:
        """Lower a measured smoothness that the construction does not support to
        ``order``, locating the largest jump of the next derivative."""
        if self.smoothness <= order or self._breaks.size < 3:
            return
        n = self._breaks.size - 1
        j = order + 1
        gap = np.abs(
            self._horner(j, np.arange(n - 1), np.diff(self._breaks)[:-1])
            - self._horner(j, np.arange(1, n), np.zeros(n - 1))
        ).max(axis=1)
        self.smoothness, self._jump = order, (float(self._breaks[1 + int(np.argmax(gap))]), j)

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


_MEASURED = ("smoothness", "rest_start", "rest_end", "_jump")

#: Grids up to this many points keep their jets (:meth:`PiecewisePolynomial.jets`).
_KEEP_JETS = 100_000

_PP: dict = {}
_prange = range  # numba.prange once the kernels are compiled
_point = None  # the compiled _pp_point, once the kernels are compiled
#: Grids of fewer points are evaluated on one thread: starting the threads
#: costs about 160 us a call (OpenMP, 2 cores), the serial loop 1 us for a
#: few points, and step-by-step callers (the Radau reference of a problem
#: with internal dynamics) call it ten thousand times.
PARALLEL_MIN = 4096
#: With the C loops (:mod:`servodae.codegen.runtime`) grids of fewer points
#: are evaluated by their serial C loop, which needs no Numba in the process;
#: longer ones by Numba's threads on both cores.
PARALLEL_C_MAX = 200_000


def _pp_point(breaks, packed, tn, order, dim, row):  # compiled by _pp_kernel
    last = breaks.size - 2
    deg = packed.shape[1] - 1
    k = np.searchsorted(breaks, tn, side="right") - 1
    if k < 0:
        k = 0
    if k > last:
        k = last
    x = tn - breaks[k]
    # Horner for all derivatives at once: the j-th, of degree deg - j, enters
    # at p = deg - j (row starts at zero).  Independent chains side by side
    # instead of one latency-bound chain per derivative.
    for p in range(deg, -1, -1):
        coef = packed[k, p]
        for m in range((min(order, deg - p) + 1) * dim):
            row[m] = row[m] * x + coef[m]


def _pp_jets_py(breaks, packed, t, order, dim, out):  # compiled by _pp_kernel, threads
    for n in _prange(t.size):
        _point(breaks, packed, t[n], order, dim, out[n])


def _pp_jets_serial_py(breaks, packed, t, order, dim, out):  # compiled by _pp_kernel, one thread
    for n in range(t.size):
        _point(breaks, packed, t[n], order, dim, out[n])


def _pp_kernel(points: int = PARALLEL_MIN):
    """The compiled Horner loop for a grid of ``points`` (Numba, about a
    second to import, on first use only): on threads from
    :data:`PARALLEL_MIN` points on (pointwise independent: both cores share
    the work on long grids)."""
    parallel = points >= PARALLEL_MIN
    if parallel not in _PP:
        import numba

        global _prange, _point
        _prange = numba.prange
        if _point is None:
            _point = numba.njit(cache=True, inline="always")(_pp_point)
        _PP[parallel] = numba.njit(cache=True, parallel=parallel)(_pp_jets_py if parallel else _pp_jets_serial_py)
    return _PP[parallel]
