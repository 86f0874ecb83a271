"""servodae's paths and SciPy's piecewise polynomials: the same path both
ways, SciPy's roots on it, and paths with prescribed derivatives at their
waypoints (``BPoly.from_derivatives``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import BPoly, PPoly

import servodae
from servodae.errors import DimensionError, ParameterError
from servodae.trajectories import PiecewisePolynomial, derivative_path, rest_to_rest


def test_ppoly_round_trip_keeps_every_derivative():
    path = rest_to_rest([0.0, -4.0], [5.0, -1.0], 0.0, 3.0, profile="three_phase")
    pp = path.to_ppoly()
    assert isinstance(pp, PPoly) and pp.c.shape[1:] == (path.breakpoints.size - 1, 2)
    t = np.linspace(0.0, 3.0, 301)
    jets = path.jets(t, 4)
    for j in range(5):
        np.testing.assert_allclose(pp.derivative(j)(t) if j else pp(t), jets[:, 2 * j : 2 * j + 2], rtol=1e-11, atol=1e-11 * np.abs(jets[:, 2 * j : 2 * j + 2]).max())
    back = PiecewisePolynomial.from_ppoly(pp, exact=True)
    np.testing.assert_array_equal(back.coefficients, path.coefficients)
    assert (back.smoothness, back.rest_start, back.rest_end) == (path.smoothness, path.rest_start, path.rest_end)


def test_scipy_roots_on_a_path():
    """The symmetric poly9 profile passes its midpoint at half time: the root
    of z(t) + 3 found by PPoly.solve on the converted path."""
    path = rest_to_rest([0.0, -4.0], [5.0, -2.0], 1.0, 4.0)
    pp = path.to_ppoly()
    z = PPoly(pp.c[:, :, 1], pp.x)
    roots = z.solve(-3.0, extrapolate=False)
    assert roots.tolist() == pytest.approx([2.5], abs=1e-12)


def test_derivative_path_with_rest_at_both_ends_is_the_seeds_poly9():
    """Value and derivatives 1..4 prescribed (zero) at both ends: the unique
    polynomial of degree 9, i.e. the seed's (29)."""
    hermite = derivative_path([0.0, 3.0], [[[0.0, -4.0]] + [[0.0, 0.0]] * 4, [[5.0, -1.0]] + [[0.0, 0.0]] * 4])
    poly9 = rest_to_rest([0.0, -4.0], [5.0, -1.0], 0.0, 3.0, profile="poly9")
    t = np.linspace(0.0, 3.0, 201)
    np.testing.assert_allclose(hermite.jets(t, 4), poly9.jets(t, 4), atol=1e-10)
    assert hermite.degree == 9 and hermite.rest_start >= 4 and hermite.rest_end >= 4
    a = servodae.solve(servodae.models.planar().with_reference(hermite), "flat", dt=0.05)
    b = servodae.solve(servodae.models.planar(), "flat", dt=0.05)
    np.testing.assert_allclose(a["F_t"], b["F_t"], rtol=1e-9, atol=1e-9)


def test_derivative_path_takes_the_prescribed_derivatives():
    times = [0.0, 1.0, 2.5]
    rows = [[0.0, 0.0, 0.0], [1.0, 0.8, -0.3], [3.0, 0.0, 0.0]]  # position, speed, acceleration
    path = derivative_path(times, rows)
    np.testing.assert_allclose(path.jets(times, 2), np.array(rows), atol=1e-12)
    assert path.smoothness == 2 and path.rest_start == 2 and path.rest_end == 2


def test_bad_input_is_refused():
    with pytest.raises(DimensionError, match="one row per waypoint"):
        derivative_path([0.0, 1.0, 2.0], [[0.0], [1.0]])
    with pytest.raises(ParameterError, match="NaN"):
        derivative_path([0.0, 1.0], [[0.0, np.nan], [1.0, 0.0]])
    with pytest.raises(ParameterError, match="PPoly or BPoly"):
        PiecewisePolynomial.from_ppoly(np.zeros((3, 2)))
    assert PiecewisePolynomial.from_ppoly(BPoly.from_derivatives([0.0, 1.0], [[0.0, 0.0], [1.0, 0.0]])).degree == 3
