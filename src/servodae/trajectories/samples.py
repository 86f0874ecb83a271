"""A reference from sampled data, accepted only when the samples determine
the derivatives the problem needs (a Richardson-type check of the spline
through all samples against the one through every other sample)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError, TrajectorySmoothnessError
from .base import _as_grid, _as_samples, _check_order, _ordinal
from .polynomial import PiecewisePolynomial, _roundoff_floor

__all__ = ["from_samples"]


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
    from scipy.interpolate import make_interp_spline  # lazy, as in waypoint_path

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
