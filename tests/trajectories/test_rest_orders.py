"""References with as many exact derivatives as the problem needs: smoothstep
profiles of any order of rest (seed eq. (29) is k = 4), three-phase profiles
of any order (Sect. 7.4 with errata is k = 4), jets of any order, and the
refusals of :meth:`Trajectory.require`.

Exact values come from sympy: ``S_k`` as the normalized integral of
``v^k (1 - v)^k`` (not the binomial sum the package uses), evaluated in
rational arithmetic at the exact values of the floating-point times.
"""

from __future__ import annotations

from fractions import Fraction
from math import factorial

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from servodae.errors import ParameterError, TrajectorySmoothnessError
from servodae.trajectories import (
    ANALYTIC,
    PiecewisePolynomial,
    Trajectory,
    from_samples,
    poly9_profile,
    rest_to_rest,
    smoothstep_profile,
    three_phase_profile,
    waypoint_path,
)

_TAU = sp.Symbol("tau")


def exact_smoothstep(k: int) -> sp.Poly:
    """S_k = (2k+1)!/k!^2 int_0^tau v^k (1-v)^k dv, exactly."""
    v = sp.Symbol("v")
    integral = sp.integrate(v**k * (1 - v) ** k, (v, 0, _TAU))
    return sp.Poly(sp.expand(integral * sp.factorial(2 * k + 1) / sp.factorial(k) ** 2), _TAU)


def exact_jets(poly: sp.Poly, t0: float, tf: float, times: np.ndarray, order: int) -> np.ndarray:
    """d^j/dt^j poly((t - t0)/(tf - t0)), j = 0..order, at the exact values of the float times;
    shape (order+1, len(times)), each entry rounded once."""
    span = sp.Rational(tf) - sp.Rational(t0)
    taus = [(sp.Rational(t) - sp.Rational(t0)) / span for t in times]
    out = np.zeros((order + 1, times.size))
    d = poly
    for j in range(order + 1):
        coefs = [Fraction(int(c.p), int(c.q)) for c in reversed(d.all_coeffs())]  # ascending
        for n, tau in enumerate(taus):
            x, acc = Fraction(int(tau.p), int(tau.q)), Fraction(0)
            for c in reversed(coefs):
                acc = acc * x + c
            out[j, n] = acc / Fraction(int(span.p), int(span.q)) ** j
        d = d.diff(_TAU)
    return out


def rational_grid(t0: float, tf: float, count: int = 97) -> np.ndarray:
    """t0 + (tf - t0) i / count as floats: the exact references use their exact values."""
    return np.clip(t0 + (tf - t0) * np.arange(count + 1) / count, t0, tf)


def one_sided(path: PiecewisePolynomial, t: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Left and right limits of derivatives 0..order at breakpoint t from the public
    coefficients (numpy.polynomial), each (order+1, dim)."""
    k = int(np.flatnonzero(path.breakpoints == t)[0])
    width = path.breakpoints[k] - path.breakpoints[k - 1]
    P = np.polynomial.polynomial
    left = [[P.polyval(width, P.polyder(c, j)) for c in path.coefficients[k - 1]] for j in range(order + 1)]
    right = [[P.polyval(0.0, P.polyder(c, j)) for c in path.coefficients[k]] for j in range(order + 1)]
    return np.array(left), np.array(right)


def peaks(path: Trajectory, order: int) -> np.ndarray:
    """max |gamma^(j)| over a dense grid and the breakpoints, shape (order+1, dim)."""
    t = np.linspace(path.t0, path.tf, 4001)
    t = np.union1d(t, getattr(path, "breakpoints", []))
    return np.abs(path.evaluate(t, order)).max(axis=2)


# --- smoothstep profiles ------------------------------------------------------------------------


@pytest.mark.parametrize("k", [0, 1, 2, 4, 7, 12])
def test_smoothstep_coefficients_are_the_exact_integers(k):
    s = smoothstep_profile(k, 0.0, 1.0, pieces=1)
    assert s.degree == 2 * k + 1 and s.breakpoints.tolist() == [0.0, 1.0]
    expected = [int(c) for c in reversed(exact_smoothstep(k).all_coeffs())]
    assert s.coefficients[0, 0].tolist() == expected


def test_smoothstep_4_is_seed_eq_29_and_poly9():
    # (29): 126 t^5 - 420 t^6 + 540 t^7 - 315 t^8 + 70 t^9, typed in from the paper.
    seed = [0, 0, 0, 0, 0, 126, -420, 540, -315, 70]
    assert smoothstep_profile(4, pieces=1).coefficients[0, 0].tolist() == seed
    assert poly9_profile(0.0, 3.0).coefficients[0, 0].tolist() == [c / 3.0**p for p, c in enumerate(seed)]
    assert smoothstep_profile(1, pieces=1).coefficients[0, 0].tolist() == [0, 0, 3, -2]


@pytest.mark.parametrize("k", [4, 8, 12])
@pytest.mark.parametrize("t0, tf", [(0.0, 1.0), (-3.0, 5.0), (1000.0, 1000.5), (0.0, 1e-3), (-2.0, 1e3)])
def test_smoothstep_matches_sympy_at_rational_points(k, t0, tf):
    s = smoothstep_profile(k, t0, tf)
    t = rational_grid(t0, tf)
    exact = exact_jets(exact_smoothstep(k), t0, tf, t, 2 * k + 1)
    got = s.jets(t, 2 * k + 3)
    assert got.shape == (t.size, 2 * k + 4)
    assert np.all(got[:, 2 * k + 2 :] == 0.0)  # above the degree: exactly zero
    assert got[0, 0] == 0.0 and got[-1, 0] == 1.0
    for j in range(2 * k + 2):
        peak = np.abs(exact[j]).max()
        err = np.abs(got[:, j] - exact[j]).max()
        assert err <= 1e-12 * peak, (j, err / peak)


@pytest.mark.parametrize("k", [4, 8, 12])
def test_single_monomial_form_is_what_the_pieces_avoid(k):
    """pieces=1 evaluates the same polynomial in the monomial form of (29): its
    round-off grows with k (measured 2e-13, 8e-10, 5e-6 of the peaks)."""
    t = rational_grid(0.0, 1.0)
    exact = exact_jets(exact_smoothstep(k), 0.0, 1.0, t, 2 * k + 1)
    got = smoothstep_profile(k, pieces=1).jets(t, 2 * k + 1)
    worst = max(np.abs(got[:, j] - exact[j]).max() / np.abs(exact[j]).max() for j in range(2 * k + 2))
    assert worst > {4: 1e-14, 8: 1e-11, 12: 1e-8}[k]


def horner_condition(path: PiecewisePolynomial) -> float:
    """max over pieces and derivative orders of sum |terms| / the derivative's peak."""
    width = np.diff(path.breakpoints)
    top = peaks(path, path.degree)
    worst = 0.0
    for k, piece in enumerate(path.coefficients):
        for i, c in enumerate(piece):
            for j in range(path.degree + 1):
                if top[j, i] > 0:
                    worst = max(worst, np.sum(np.abs(c) * width[k] ** np.arange(c.size)) / top[j, i])
                c = c[1:] * np.arange(1, c.size)
    return worst


def test_pieces_keep_the_horner_terms_near_each_derivative():
    """The module's claim: a factor <= 40 for the profiles of explicit rest order."""
    for k in range(1, 17):
        assert horner_condition(smoothstep_profile(k, -3.0, 5.0)) <= 40, k
    for k in range(1, 13):
        assert horner_condition(three_phase_profile(-3.0, 5.0, rest_order=k)) <= 40, k
    assert horner_condition(poly9_profile()) > 6000  # the seed's form, kept as printed
    assert 600 < horner_condition(three_phase_profile()) < 700


@pytest.mark.parametrize("k", [1, 3, 6, 12])
def test_smoothstep_is_analytic_and_at_rest_to_order_k(k):
    t0, tf = -1.5, 2.25
    s = smoothstep_profile(k, t0, tf)
    assert (s.smoothness, s.rest_start, s.rest_end) == (ANALYTIC, k, k)
    top = peaks(s, 2 * k + 1)[:, 0]
    # The pieces are one polynomial: every derivative is continuous at every breakpoint.
    for b in s.breakpoints[1:-1]:
        left, right = one_sided(s, b, 2 * k + 1)
        np.testing.assert_allclose(left[:, 0], right[:, 0], rtol=0, atol=1e-12 * top.max())
        assert np.all(np.abs(left[:, 0] - right[:, 0]) <= 1e-12 * top)
    # s^(k+1) at the ends: (2k+1)!/k! / T^(k+1), with sign (-1)^k at tf.
    ends = s.evaluate([t0, tf], k + 1)[:, 0, :]
    np.testing.assert_allclose(ends[1 : k + 1], 0.0, rtol=0, atol=1e-13 * top.max())
    first = factorial(2 * k + 1) / factorial(k) / (tf - t0) ** (k + 1)
    np.testing.assert_allclose(ends[k + 1], [first, (-1) ** k * first], rtol=1e-12)


def test_smoothstep_arguments():
    with pytest.raises(ParameterError, match="k must be a non-negative integer"):
        smoothstep_profile(-1)
    with pytest.raises(ParameterError, match="pieces must be at least 1"):
        smoothstep_profile(3, pieces=0)
    with pytest.raises(ParameterError, match="too short"):
        smoothstep_profile(12, 0.0, 1e-20)
    assert smoothstep_profile(0, 2.0, 4.0)(3.0).tolist() == [0.5]  # the ramp


# --- three-phase profiles of any order of rest -------------------------------------------------


@pytest.mark.parametrize("k", [1, 2, 4, 6, 9])
def test_three_phase_of_rest_order_k_is_c_k_with_the_exact_jump(k):
    t0, tf, tau0 = 1.0, 21.0, 5.0
    s = three_phase_profile(t0, tf, tau0, rest_order=k)
    assert (s.smoothness, s.rest_start, s.rest_end) == (k, k, k)
    assert s.degree == 2 * k
    speed = 1 / (tf - t0 - tau0)
    # Acceleration: s' = speed * S_{k-1}((t - t0)/tau0), so the (k+1)-th derivative
    # jumps at the phase limits by speed * S_{k-1}^(k)(1) / tau0^k.
    jump = speed * float(exact_smoothstep(k - 1).diff((_TAU, k)).eval(1)) / tau0**k
    top = peaks(s, k + 1)[:, 0]
    # s_III(t) = 1 - s_I(tf - t): the deceleration's jump has the sign (-1)^k.
    for t_b, expected in ((t0 + tau0, [jump, 0.0]), (tf - tau0, [0.0, (-1) ** k * jump])):
        left, right = one_sided(s, t_b, k + 1)
        assert np.all(np.abs(left[: k + 1, 0] - right[: k + 1, 0]) <= 1e-12 * top[: k + 1])
        np.testing.assert_allclose([left[k + 1, 0], right[k + 1, 0]], expected, rtol=1e-12, atol=1e-12 * top[k + 1])
    # Cruise at the exact speed, s(t0 + tau0) = speed * tau0 / 2, ends at 0 and 1.
    mid = s.evaluate([t0 + tau0, 11.0, tf - tau0], 2)[:, 0, :]
    np.testing.assert_allclose(mid[0], [speed * tau0 / 2, 0.5, 1 - speed * tau0 / 2], rtol=1e-14)
    np.testing.assert_allclose(mid[1], speed, rtol=1e-13)
    assert s(tf)[0] == 1.0 and s(t0)[0] == 0.0


def test_three_phase_rest_order_4_is_the_seed_profile_in_pieces():
    seed, cut = three_phase_profile(0.0, 20.0, 5.0), three_phase_profile(0.0, 20.0, 5.0, rest_order=4)
    assert seed.breakpoints.tolist() == [0.0, 5.0, 15.0, 20.0]
    assert cut.breakpoints.size == 8 and {5.0, 15.0} <= set(cut.breakpoints)
    t = np.linspace(0.0, 20.0, 801)
    top = peaks(seed, 8)
    assert np.all(np.abs(seed.evaluate(t, 8) - cut.evaluate(t, 8)).max(axis=2) <= 1e-13 * top)


# --- rest_to_rest and jets of any order ---------------------------------------------------------


def test_rest_to_rest_default_is_unchanged_and_rest_order_4_agrees():
    g0, gf = [0.0, -4.0], [5.0, -1.0]  # the overhead crane of Sect. 6.4
    seed = rest_to_rest(g0, gf, 0.0, 3.0)
    assert seed.breakpoints.tolist() == [0.0, 3.0] and seed.degree == 9
    for profile in ("poly9", "smoothstep"):
        cut = rest_to_rest(g0, gf, 0.0, 3.0, profile, rest_order=4)
        t = np.linspace(0.0, 3.0, 301)
        assert np.all(np.abs(cut.evaluate(t, 9) - seed.evaluate(t, 9)).max(axis=2) <= 1e-12 * peaks(seed, 9))


def test_four_mass_chain_reference_has_eight_exact_derivatives():
    # A chain of 4 masses has index 9 and relative degree 8.
    g0, gf, t0, tf = np.array([0.0, 1.0]), np.array([2.0, 1.0]), 0.0, 6.0
    gamma = rest_to_rest(g0, gf, t0, tf, rest_order=8)
    gamma.require(8, "the 4-mass chain", at_rest=True)
    assert (gamma.smoothness, gamma.rest_start, gamma.rest_end, gamma.degree) == (ANALYTIC, 8, 8, 17)
    t = np.array([t0, 1.0, 3.0, 4.5, tf])
    jets = gamma.jets(t, order=10)
    assert jets.shape == (5, 22)
    exact = exact_jets(exact_smoothstep(8), t0, tf, t, 10)
    for j in range(11):
        expected = g0[0] * (j == 0) + (gf - g0)[0] * exact[j]
        scale = np.abs((gf - g0)[0] * exact[j]).max() + abs(g0[0]) * (j == 0)
        assert np.abs(jets[:, 2 * j] - expected).max() <= 1e-12 * scale, j
        assert np.all(jets[:, 2 * j + 1] == g0[1] * (j == 0))  # the component at rest
    # Held outside [t0, tf] up to order 8, not 9.
    outside = gamma.evaluate([-1.0, 7.0], order=8)
    assert np.all(outside[1:] == 0.0) and outside[0, :, 1].tolist() == gf.tolist()
    with pytest.raises(TrajectorySmoothnessError, match=r"rest up to order 9 needed.*rest_order=9"):
        gamma.evaluate(7.0, order=9)


@settings(max_examples=40, deadline=None)
@given(
    k=st.integers(1, 12),
    profile=st.sampled_from(["poly9", "smoothstep", "three_phase"]),
    t0=st.floats(-50.0, 50.0),
    duration=st.floats(0.01, 1000.0),
    start=st.lists(st.integers(-10**8, 10**8).map(lambda n: n * 1e-6), min_size=1, max_size=3),
    data=st.data(),
)
def test_rest_to_rest_property_rest_order_k(k, profile, t0, duration, start, data):
    end = data.draw(st.lists(st.integers(-10**8, 10**8).map(lambda n: n * 1e-6), min_size=len(start), max_size=len(start)))
    tf = t0 + duration
    gamma = rest_to_rest(start, end, t0, tf, profile, rest_order=k)
    moving = not np.array_equal(start, end)
    rest = k if moving else ANALYTIC
    assert (gamma.rest_start, gamma.rest_end) == (rest, rest)
    assert gamma.smoothness == (k if profile == "three_phase" and moving else ANALYTIC)
    d = gamma.evaluate([t0, tf], order=k)
    size = max(1.0, np.abs(start).max(), np.abs(end).max())
    np.testing.assert_allclose(d[0, :, 0], start, rtol=0, atol=1e-12 * size)
    np.testing.assert_allclose(d[0, :, 1], end, rtol=0, atol=1e-12 * size)
    top = peaks(gamma, k).max(axis=1)
    for j in range(1, k + 1):
        assert np.abs(d[j]).max() <= 1e-12 * top[j] + 1e-300, j
    gamma.require(k, "the property", at_rest=True)


def test_jets_of_any_order_from_every_trajectory_class():
    t = np.linspace(0.0, 3.0, 161)
    paths = {
        "ramp": PiecewisePolynomial([0.0, 1.0, 3.0], [[[0.0, 1.0]], [[1.0, 2.0]]]),
        "smoothstep": rest_to_rest([0.0, 1.0], [1.0, -1.0], 0.0, 3.0, rest_order=10),
        "three_phase": rest_to_rest([0.0], [1.0], 0.0, 3.0, "three_phase", rest_order=9),
        "waypoints": waypoint_path([0.0, 1.0, 2.0, 3.0], [[0.0], [1.0], [0.5], [2.0]], continuity=8),
        "samples": from_samples(t, np.c_[np.sin(t), np.cos(2 * t)], order_needed=8),
    }
    many = PiecewisePolynomial(np.linspace(0.0, 3.0, 41), np.random.default_rng(0).normal(size=(40, 2, 6)))
    paths["40 pieces"] = many  # the numpy path of _evaluate for many pieces
    times = np.linspace(0.0, 3.0, 57)
    for name, path in paths.items():
        for order in (0, 1, 8, path.degree, path.degree + 3):
            jets = path.jets(times, order)
            ev = path.evaluate(times, order)
            assert jets.shape == (times.size, (order + 1) * path.dim), name
            # compiled kernel and numpy Horner agree (STYLE.md 7)
            np.testing.assert_allclose(jets, ev.reshape((order + 1) * path.dim, -1).T, rtol=1e-13, atol=1e-13 * np.abs(ev).max())
            assert np.all(ev[path.degree + 1 :] == 0.0), name
    assert paths["waypoints"].rest_start >= 8 and paths["samples"].smoothness >= 8


@pytest.mark.parametrize("order", [-1, 2.5, True])
def test_jets_refuse_a_bad_order(order):
    with pytest.raises(ParameterError, match="order must be a non-negative integer"):
        poly9_profile().jets([0.5], order)


# --- refusals ------------------------------------------------------------------------------------


def test_require_names_order_needed_order_available_place_and_fix():
    three_phase = rest_to_rest([5.0, 0.0, -5.0], [-2.0, 2.0, -2.0], 0.0, 20.0, "three_phase")
    three_phase.require(4, "the rotary crane")
    with pytest.raises(TrajectorySmoothnessError) as info:
        three_phase.require(6, "a 3-mass chain")
    message = str(info.value)
    for part in ("only C^4", "5th derivative jumps at t = 5 s", "a 3-mass chain needs derivatives up to order 6",
                 "rest_to_rest(..., rest_order=6)"):
        assert part in message, part
    three_phase_6 = rest_to_rest([5.0, 0.0, -5.0], [-2.0, 2.0, -2.0], 0.0, 20.0, "three_phase", rest_order=6)
    three_phase_6.require(6, "a 3-mass chain", at_rest=True)
    with pytest.raises(TrajectorySmoothnessError, match=r"only C\^6 \(its 7th derivative jumps at t = 5 s\)"):
        three_phase_6.require(7)


def test_require_at_rest_names_the_end_and_the_first_derivative_that_moves():
    crane = rest_to_rest([0.0, -4.0], [5.0, -1.0], 0.0, 3.0)  # the seed's (29): rest to order 4
    crane.require(20, "any problem")  # analytic inside [t0, tf]
    crane.require(4, "the crane", at_rest=True)
    with pytest.raises(TrajectorySmoothnessError) as info:
        crane.require(6, "a 3-mass chain", at_rest=True)
    # s^(5)(0) = 9!/4! / 3^5 = 62.2 per unit of |gf - g0|: 5 * 62.2 = 311 in x.
    message = str(info.value)
    for part in ("at rest only up to order 4 at t0 = 0 s", "5th derivative is 311 there",
                 "needs rest up to order 6", "rest_to_rest(..., rest_order=6)"):
        assert part in message, part
    assert "from_samples" not in message  # sampled paths are not at rest
    parabola = PiecewisePolynomial([0.0, 1.0], [[[0.0, 0.0, 1.0]]])  # t^2: rests at t0, moves at tf
    assert (parabola.rest_start, parabola.rest_end) == (1, 0)
    with pytest.raises(TrajectorySmoothnessError, match=r"order 0 at tf = 1 s \(its 1st derivative is 2 there\)"):
        parabola.require(1, at_rest=True)


def test_sampled_paths_do_not_claim_more_than_their_spline_degree():
    """A spline of degree m+3 fitted to dense smooth samples has tiny jumps of its
    (m+3)-th derivative, below the tolerance; the knots, not the measurement, decide."""
    t = np.linspace(0.0, 3.0, 401)
    path = from_samples(t, np.sin(t), order_needed=4)
    assert path.degree == 7 and path.smoothness == 6
    with pytest.raises(TrajectorySmoothnessError, match=r"only C\^6 \(its 7th derivative jumps at t = .* order 8"):
        path.require(8, "a 4-mass chain")
    assert waypoint_path([0.0, 1.0, 2.0], [0.0, 1.0, 0.0], continuity=6).smoothness == 12


@pytest.mark.parametrize("continuity", [6, 8, 12])
def test_waypoint_path_of_high_continuity_keeps_its_derivatives(continuity):
    # Two waypoints: the smoothstep of degree 2c + 1, here beside a coordinate offset of -4.
    g0, gf = [0.0, -4.0], [5.0, -1.0]
    path = waypoint_path([0.0, 3.0], [g0, gf], continuity=continuity)
    exact = rest_to_rest(g0, gf, 0.0, 3.0, rest_order=continuity)
    t = np.linspace(0.0, 3.0, 301)
    order = 2 * continuity + 1
    top = peaks(exact, order)
    err = np.abs(path.evaluate(t, order) - exact.evaluate(t, order)).max(axis=2)
    # limited by the collocation solve of scipy (measured 3e-14, 1e-13, 1e-11 of the peaks)
    assert np.all(err <= {6: 1e-12, 8: 1e-12, 12: 1e-10}[continuity] * top)
    assert (path.rest_start, path.rest_end) == (continuity, continuity)
    # Four waypoints: C^(2c) at the waypoints (the spline's knots), not more.
    times, points = np.array([0.0, 1.0, 2.5, 4.0]), np.array([[0.0, 1.0], [2.0, 0.5], [1.0, -1.0], [4.0, 4.0]])
    path = waypoint_path(times, points, continuity=continuity)
    np.testing.assert_allclose(path(times).T, points, rtol=0, atol=1e-12)
    assert (path.smoothness, path.rest_start, path.rest_end) == (2 * continuity, continuity, continuity)
    top = peaks(path, 2 * continuity + 1)
    for t_k in times[1:-1]:
        left, right = one_sided(path, t_k, 2 * continuity + 1)
        assert np.all(np.abs(left - right)[: 2 * continuity + 1] <= 1e-9 * top[: 2 * continuity + 1])
        assert np.any(np.abs(left - right)[2 * continuity + 1] > 1e-3 * top[2 * continuity + 1])
