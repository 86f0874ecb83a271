"""A reference from sampled data, accepted only with a measured bound on
each derivative the problem needs: least-squares splines of increasing
resolution, the one whose derivatives agree best with its neighbours'."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError, TrajectorySmoothnessError
from .base import _as_grid, _as_samples, _check_order, _ordinal
from .polynomial import PiecewisePolynomial

__all__ = ["from_samples"]

#: Degree of the splines above the highest derivative needed: degree
#: ``m + EXTRA_DEGREE`` is C^(m+2), and its m-th derivative converges like
#: ``H^(EXTRA_DEGREE + 1)`` in the knot spacing H.
EXTRA_DEGREE = 3

#: Growth factor of the number of pieces from one fit to the next.
GROWTH = 1.5

#: The stated bound is this multiple of the measured disagreement.
SAFETY = 2.0
#: The round-off of evaluating a derivative of the fit, in units of
#: ``eps max|y| (k M / T)^j``, added to the bound: smooth data fitted by
#: neighbouring splines that agree to a few ulps gave a bound of 40 eps on
#: the values of ``exp(-t)``, whose evaluation (the spline in monomial form
#: against NumPy's ``exp``) is off by 43 eps (NumPy 2.4).
EVAL_ROUNDOFF = 100.0

#: Fewest samples per spline coefficient (a fit, not an interpolation).
SAMPLES_PER_PIECE = 2

#: At most this many check points (samples and midpoints, thinned evenly).
CHECK_POINTS = 20001


def _lsq(t, y, k, pieces):
    from scipy.interpolate import make_lsq_spline  # lazy, as in waypoint_path

    inner = np.quantile(t, np.arange(1, pieces) / pieces)
    knots = np.r_[[t[0]] * (k + 1), inner, [t[-1]] * (k + 1)]
    return make_lsq_spline(t, y, knots, k=k)


def from_samples(
    t: ArrayLike,
    values: ArrayLike,
    order_needed: int = 4,
    rtol: float = 1e-2,
) -> PiecewisePolynomial:
    """Reference from samples, with a measured error bound on each derivative.

    Derivatives of order ``m = order_needed`` cannot be taken from samples
    by interpolation: the round-off of the data (or its noise) grows like
    ``eps / h^m`` in the m-th derivative (1e5 N of error in the crane's
    trolley force from 30001 exact samples of its path).  Instead the samples
    are fitted in the least-squares sense by splines of degree
    ``k = m + 3`` on ``M`` pieces (knots at quantiles of ``t``), for
    ``M = 1, 2, 3, 5, 8, ...`` (factor 1.5) up to two samples per
    coefficient.  The truncation error of the j-th derivative falls like
    ``M^-(k+1-j)`` as ``M`` grows, the propagated noise grows like
    ``M^(j+1/2)``; so the error of fit ``M_i`` is measured by its
    disagreement with both neighbours, ``e_i = max(|S_i - S_(i-1)|, |S_i -
    S_(i+1)|)`` (the coarser one is worse by truncation, the finer by noise),
    for every derivative ``j = 0..m`` and component, at the samples and the
    midpoints.  The fit with the smallest relative disagreement is returned,
    with the bound ``2 e`` on each derivative plus the round-off of
    evaluating it, ``100 eps max|y_i| (k M / T)^j`` (:attr:`error_bound`;
    on smooth data the fits can agree to a few ulps, closer than the
    monomial form of the spline evaluates).

    It is accepted only if, for every ``j <= m`` and component ``i``,
    ::

        error_bound[j, i] <= rtol * max_t |S^(j)_i| + 1e3 eps max|y_i| (k M / T)^j

    (the last term is the round-off level of a j-th derivative of that
    spline, so that constant components are not refused).  The bound is an
    estimate from the data, not a proof: it cannot see features narrower
    than the sample spacing (aliasing); tests find the true error below it.

    Parameters
    ----------
    t : array_like, shape (N,)
        Strictly increasing sample times, ``N >= 3 (m + 4)``.
    values : array_like, shape (N, dim)
        Samples; a 1-D array of length N is a scalar path.
    order_needed : int, optional
        Derivatives the problem needs (default 4, the cranes').
    rtol : float, optional
        Largest error of each derivative, relative to its peak (default 1e-2).

    Returns
    -------
    PiecewisePolynomial
        Degree ``m + 3``, ``smoothness = m + 2``, with the attributes
        ``rtol``, ``error_bound`` (ndarray, shape (m + 1, dim): bound on the error of
        derivative j of component i) and ``fit_pieces`` (``M``).  Generally
        not at rest at the ends, so evaluating outside ``[t0, tf]`` raises.

    Raises
    ------
    TrajectorySmoothnessError
        If the samples are too few, or the measured bound exceeds the
        allowed error; the message names the derivative, the component,
        the time, the bound and the allowed error.
    DimensionError
        If ``t`` is not 1-D or ``values`` is not (N, dim).
    ParameterError
        If times are not strictly increasing or data are not finite.

    References
    ----------
    C. de Boor, *A Practical Guide to Splines*, rev. ed., Springer 2001,
    Ch. XIV (least-squares spline approximation) and Ch. XII (the error of
    the derivatives of a spline approximation, ``O(H^(k+1-j))``).

    Examples
    --------
    >>> t = np.linspace(0.0, 3.0, 301)
    >>> gamma = from_samples(t, np.sin(t)[:, None])
    >>> round(float(gamma.evaluate(1.0, order=4)[4, 0, 0]), 3)
    0.841
    >>> bool(gamma.error_bound[4, 0] < 1e-2 * 1.0)
    True
    """
    m = _check_order(order_needed, "order_needed")
    k = m + EXTRA_DEGREE
    minimum = 3 * (k + 1)
    grid = np.asarray(t, dtype=float)
    if grid.ndim == 1 and grid.size < minimum:
        raise TrajectorySmoothnessError(
            f"{grid.size} samples cannot determine derivatives up to order {m}: the least-squares "
            f"splines of degree {k} and their check need {minimum}; pass more samples"
        )
    grid = _as_grid(grid, "t", minimum=minimum)
    data = _as_samples(values, "values", grid.size)
    if not rtol > 0:
        raise ParameterError(f"rtol must be positive, got {rtol!r}")
    n, dim = data.shape
    span = grid[-1] - grid[0]

    check = np.empty(2 * n - 1)
    check[0::2], check[1::2] = grid, 0.5 * (grid[1:] + grid[:-1])
    if check.size > CHECK_POINTS:
        check = check[np.unique(np.linspace(0, check.size - 1, CHECK_POINTS).round().astype(int))]
    magnitude = np.abs(data).max(axis=0)
    eps = np.finfo(float).eps

    def derivs(spline):
        return np.stack([spline(check, nu=j) for j in range(m + 1)])  # (m+1, P, dim)

    counts = [1]
    while True:
        nxt = max(counts[-1] + 1, int(round(counts[-1] * GROWTH)))
        if SAMPLES_PER_PIECE * (nxt + k) > n:
            break
        counts.append(nxt)
    if len(counts) < 3:  # minimum guarantees 1, 2, 3 pieces
        counts = [1, 2, 3]

    best = None  # (score, pieces, spline, error, allowed, where)
    window = []  # the last three fits: (pieces, spline, derivatives)
    rising = 0
    for pieces in counts:
        spline = _lsq(grid, data, k, pieces)
        window.append((pieces, spline, derivs(spline)))
        if len(window) < 3:
            continue
        window = window[-3:]
        (_, _, d0), (p1, s1, d1), (_, _, d2) = window
        gap = np.maximum(np.abs(d1 - d0), np.abs(d1 - d2))  # (m+1, P, dim)
        error = SAFETY * gap.max(axis=1)
        where = gap.argmax(axis=1)
        orders = np.arange(m + 1)[:, None]
        floor = 1e3 * eps * magnitude[None, :] * (k * p1 / span) ** orders
        allowed = rtol * np.abs(d1).max(axis=1) + floor
        ratio = np.where(allowed > 0, error / np.where(allowed > 0, allowed, 1.0), np.where(error > 0, np.inf, 0.0))
        score = float(ratio.max())
        if best is None or score < best[0]:
            best, rising = (score, p1, s1, error, allowed, where), 0
        else:
            rising += 1
            if rising >= 3 and p1 >= 4 * best[1]:  # well past the balance of truncation and noise
                break
    score, pieces, spline, error, allowed, where = best
    if score > 1:
        # locate the defect by the finest fits, where a kink or noise dominates
        (_, _, d0), (_, _, d1), (_, _, d2) = window
        where = np.maximum(np.abs(d1 - d0), np.abs(d1 - d2)).argmax(axis=1)
        ratio = error / np.where(allowed > 0, allowed, np.inf)
        j, i = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        what = "value" if j == 0 else f"{_ordinal(int(j))} derivative"
        raise TrajectorySmoothnessError(
            f"samples do not determine derivatives up to order {m}: the {what} of component {i} is "
            f"known only to within {error[j, i]:.3g} (by the best of least-squares splines of degree "
            f"{k}, {pieces} pieces, against its neighbours; the finest fits disagree most near "
            f"t = {check[where[j, i]]:.6g} s), more than the allowed {allowed[j, i]:.3g} (rtol = {rtol:g} of its peak "
            "plus round-off); the samples are too coarse or noisy, or the sampled path is not "
            f"C^{m} -- sample more densely or with less noise, raise rtol, or use an analytic path "
            "(rest_to_rest, waypoint_path)"
        )
    path = PiecewisePolynomial.from_bspline(spline)
    orders = np.arange(m + 1)[:, None]
    path.error_bound = error + EVAL_ROUNDOFF * eps * magnitude[None, :] * (k * pieces / span) ** orders
    path.fit_pieces = pieces
    path.rtol = float(rtol)  # what the controls' bound is checked against (servodae.analysis.bounds)
    return path
