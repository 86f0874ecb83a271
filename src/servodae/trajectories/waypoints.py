"""A path through several waypoints, at rest at the first and the last: an
interpolating spline of odd degree with vanishing end derivatives."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError
from .base import _as_grid, _as_samples, _check_order
from .polynomial import PiecewisePolynomial

__all__ = ["waypoint_path", "derivative_path"]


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
    waypoints; check the path if the spacing varies a lot.  Above
    ``continuity = 4`` every interval is held in ``continuity`` Chebyshev-spaced
    pieces, as the profiles of :func:`rest_to_rest` are: one monomial of degree
    ``2c + 1`` per interval cancels badly (4e-9 of each derivative's peak at
    c = 8, 1e-4 at c = 12); with the pieces the error is that of scipy's
    collocation solve, 1e-13 at c = 8 and 1e-11 at c = 12 (measured for two
    waypoints against the exact smoothstep).

    Parameters
    ----------
    times : array_like, shape (K,)
        Strictly increasing waypoint times, ``K >= 2``.
    waypoints : array_like, shape (K, dim)
        Positions; a 1-D array of length K is a scalar path.
    continuity : int, optional
        Order up to which the path is continuous and at rest at the ends: the
        relative degree of the servo constraints (default 4, the cranes';
        ``2n`` for a chain of ``n`` masses).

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
    from scipy.interpolate import make_interp_spline  # lazy: about a second to import

    # The collocation system of a high degree is ill-conditioned: solve for the
    # displacements from the first waypoint, so that its error scales with them
    # and not with the coordinates (2e-10 of the derivatives at continuity 12).
    offset = points[0]
    spline = make_interp_spline(grid, points - offset, k=2 * continuity + 1, bc_type=(rest, rest))
    path = PiecewisePolynomial.from_bspline(spline, pieces=1 if continuity <= 4 else continuity)
    return path._shifted(offset)


def derivative_path(times: ArrayLike, derivatives) -> PiecewisePolynomial:
    """Path with prescribed derivatives at its waypoints (Hermite interpolation).

    On each interval the polynomial of least degree that takes the given
    value and derivatives at both ends, in Bernstein form
    (:meth:`scipy.interpolate.BPoly.from_derivatives`), converted to a
    :class:`PiecewisePolynomial` (:meth:`~PiecewisePolynomial.from_ppoly`).
    With ``k`` derivatives given at every waypoint the path is ``C^k``; with
    derivatives 1..k zero at the ends it is at rest to order ``k`` there, as
    ``rest_to_rest`` is.

    Parameters
    ----------
    times : array_like, shape (K,)
        Strictly increasing waypoint times, ``K >= 2``.
    derivatives : sequence of K array_like, each of shape (r_i, dim) or (r_i,)
        At waypoint ``i``: the position and its first ``r_i - 1``
        derivatives (a 1-D row for a scalar path).

    Returns
    -------
    PiecewisePolynomial

    Raises
    ------
    DimensionError
        If the number of rows of ``derivatives`` is not ``K`` or the
        components differ between waypoints.

    Examples
    --------
    Through (0, 0) at rest, (1, 1) with speed 1, (2, 3) at rest, C^1:

    >>> path = derivative_path([0.0, 1.0, 2.0], [[0.0, 0.0], [1.0, 1.0], [3.0, 0.0]])
    >>> path.smoothness >= 1, path.jets([1.0], 1).tolist()
    (True, [[1.0, 1.0]])
    """
    from ..errors import DimensionError

    grid = _as_grid(times, "times", minimum=2)
    rows = [np.asarray(d, dtype=float) for d in derivatives]
    if len(rows) != grid.size:
        raise DimensionError(f"derivatives must give one row per waypoint ({grid.size}), got {len(rows)}")
    rows = [r[:, None] if r.ndim == 1 else r for r in rows]
    dims = {r.shape[1] for r in rows}
    if len(dims) != 1 or any(r.ndim != 2 or r.shape[0] < 1 for r in rows):
        raise DimensionError(f"every waypoint needs an array (derivatives, dim) of the same dim, got shapes {[r.shape for r in rows]}")
    if not all(np.all(np.isfinite(r)) for r in rows):
        raise ParameterError("derivatives contain NaN or inf; give finite values")
    from scipy.interpolate import BPoly

    return PiecewisePolynomial.from_ppoly(BPoly.from_derivatives(grid, rows))
