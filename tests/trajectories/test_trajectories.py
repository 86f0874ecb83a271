"""Tests of the reference trajectories (seed eqs. (28)-(29), Sect. 7.4 with errata)."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from servodae.errors import DimensionError, TrajectorySmoothnessError
from servodae.trajectories import (
    ANALYTIC,
    PiecewisePolynomial,
    Trajectory,
    from_samples,
    poly9_profile,
    rest_to_rest,
    three_phase_profile,
    waypoint_path,
)

ROTARY_START = np.array([5.0, 0.0, -5.0])  # seed Sect. 7.4
ROTARY_END = np.array([-2.0, 2.0, -2.0])
WAYPOINT_TIMES = np.array([0.0, 1.0, 2.5, 4.0])
WAYPOINTS = np.array([[0.0, 1.0, -1.0], [2.0, 0.5, 0.0], [1.0, -1.0, 3.0], [4.0, 0.0, 1.0]])


def one_sided(path: PiecewisePolynomial, t: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact left and right limits of derivatives 0..order at breakpoint t, each (order+1, dim).

    Computed with numpy.polynomial from the public coefficients, independently of evaluate().
    """
    k = int(np.flatnonzero(np.isclose(path.breakpoints, t))[0])
    width = path.breakpoints[k] - path.breakpoints[k - 1]
    left_c, right_c = path.coefficients[k - 1], path.coefficients[k]
    P = np.polynomial.polynomial
    left = [[P.polyval(width, P.polyder(c, j)) for c in left_c] for j in range(order + 1)]
    right = [[P.polyval(0.0, P.polyder(c, j)) for c in right_c] for j in range(order + 1)]
    return np.array(left), np.array(right)


def test_poly9_profile_endpoints_midpoint_and_rest():
    s = poly9_profile(0.0, 1.0)
    d = s.evaluate([0.0, 0.5, 1.0], order=5)[:, 0, :]
    np.testing.assert_allclose(d[0], [0.0, 0.5, 1.0], atol=1e-14)
    np.testing.assert_allclose(d[1:5, [0, 2]], 0.0, atol=1e-10)
    # s'(1/2) = 630/256 (peak speed); s^(5)(0) = 126 * 5!: coefficients taken literally from (29).
    assert d[1, 1] == pytest.approx(630 / 256, rel=1e-13)
    assert d[5, 0] == pytest.approx(126 * 120, rel=1e-13)
    assert (s.smoothness, s.rest_start, s.rest_end) == (ANALYTIC, 4, 4)


def test_rest_to_rest_poly9_scales_with_duration():
    # Overhead crane data of Sect. 6.4: gamma0 = (0, -4), gammaf = (5, -1), tf = 3.
    gamma = rest_to_rest([0.0, -4.0], [5.0, -1.0], 0.0, 3.0)
    d = gamma.evaluate(1.5, order=1)[:, :, 0]
    np.testing.assert_allclose(d[0], [2.5, -2.5], atol=1e-13)
    np.testing.assert_allclose(d[1], np.array([5.0, 3.0]) * (630 / 256) / 3.0, rtol=1e-13)


def _paths():
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 3.0, 161)
    return {
        "poly9": rest_to_rest(ROTARY_START, ROTARY_END, 0.0, 20.0),
        "three_phase": rest_to_rest(ROTARY_START, ROTARY_END, 0.0, 20.0, "three_phase"),
        "waypoints": waypoint_path(WAYPOINT_TIMES, WAYPOINTS),
        "samples": from_samples(t, np.c_[np.sin(2 * t), np.cos(t)]),
    }, rng


@pytest.mark.parametrize("name", ["poly9", "three_phase", "waypoints", "samples"])
def test_derivatives_match_central_differences(name):
    paths, rng = _paths()
    path = paths[name]
    span = path.tf - path.t0
    breaks = path.breakpoints
    t = rng.uniform(path.t0 + 0.01 * span, path.tf - 0.01 * span, 40)
    # Stay clear of breakpoints, where derivatives above the smoothness jump.
    t = t[np.min(np.abs(t[:, None] - breaks[None, :]), axis=1) > 1e-3 * span]
    h = 1e-5 * span
    d = path.evaluate(t, order=5)
    plus, minus = path.evaluate(t + h, order=4), path.evaluate(t - h, order=4)
    peaks = np.abs(path.evaluate(np.linspace(path.t0, path.tf, 2001), order=5)).max(axis=2)
    for j in range(1, 6):
        fd = (plus[j - 1] - minus[j - 1]) / (2 * h)
        # Truncation h^2/6 |d^(j+2)| plus round-off eps |d^(j-1)| / h, both far below 1e-5 * peak.
        assert np.all(np.abs(fd - d[j]) <= 1e-5 * peaks[j][:, None] + 1e-12), (name, j)


def _errata_s(t, tau=20.0, tau0=5.0):
    """s(t) of Sect. 7.4 exactly as corrected in the errata of the seed's transcription (typed in independently)."""

    def s_one(t):
        poly = -5 * t**8 / (2 * tau0**7) + 10 * t**7 / tau0**6
        poly += -14 * t**6 / tau0**5 + 7 * t**5 / tau0**4
        return poly / (tau - tau0)

    s_two = (t - tau0 / 2) / (tau - tau0)
    return np.where(t < tau0, s_one(t), np.where(t < tau - tau0, s_two, 1 - s_one(tau - t)))


def test_three_phase_matches_errata_and_is_c4_at_phase_limits():
    s = three_phase_profile(0.0, 20.0, 5.0)
    t = np.linspace(0.0, 20.0, 81)
    np.testing.assert_allclose(s(t)[0], _errata_s(t), atol=1e-14)
    np.testing.assert_allclose(s([0.0, 5.0, 15.0, 20.0])[0], [0.0, 1 / 6, 5 / 6, 1.0], atol=1e-14)
    # s_I^(5)(tau0) = (7*5! - 14*6!/1 + 10*7!/2 - 5/2*8!/6) / (tau0^4 (tau - tau0)) = -840 / 9375.
    for t_b, fifth_left, fifth_right in ((5.0, -840 / 9375, 0.0), (15.0, 0.0, -840 / 9375)):
        left, right = one_sided(s, t_b, order=5)
        np.testing.assert_allclose(left[:5], right[:5], rtol=1e-12, atol=1e-14)
        assert left[5, 0] == pytest.approx(fifth_left, abs=1e-12)
        assert right[5, 0] == pytest.approx(fifth_right, abs=1e-12)
    assert s.smoothness == 4 and s.rest_start == 4 and s.rest_end == 4


def test_three_phase_cruise_phase_and_rotary_data():
    gamma = rest_to_rest(ROTARY_START, ROTARY_END, 0.0, 20.0, "three_phase")
    t = np.random.default_rng(2).uniform(5.0, 15.0, 25)
    d = gamma.evaluate(t, order=4)
    speed = (ROTARY_END - ROTARY_START) / 15.0  # = [-7, 2, 3] / 15
    np.testing.assert_allclose(d[1], np.repeat(speed[:, None], t.size, axis=1), rtol=1e-12)
    np.testing.assert_allclose(d[2:], 0.0, atol=1e-12)
    np.testing.assert_allclose(gamma(10.0), [1.5, 1.0, -3.5], atol=1e-13)
    np.testing.assert_allclose(gamma(20.0), ROTARY_END, atol=1e-13)
    ends = gamma.evaluate([0.0, 20.0], order=4)
    np.testing.assert_allclose(ends[1:], 0.0, atol=1e-12)


def test_three_phase_generalizes_to_any_interval_and_default_tau0():
    s = three_phase_profile(3.0, 11.0)  # default tau0 = 2
    np.testing.assert_allclose(s([3.0, 5.0, 7.0, 11.0])[0], [0.0, 1 / 6, 0.5, 1.0], atol=1e-14)
    assert s.evaluate(6.0, order=1)[1, 0, 0] == pytest.approx(1 / 6, rel=1e-13)
    no_cruise = three_phase_profile(0.0, 2.0, 1.0)
    assert no_cruise.breakpoints.tolist() == [0.0, 1.0, 2.0] and no_cruise.smoothness >= 4


# Coordinates on a micrometre grid in [-100, 100]: realistic, and free of subnormal
# differences whose polynomial coefficients would underflow.
coordinates = st.integers(-10**8, 10**8).map(lambda k: k * 1e-6)
vectors = st.lists(coordinates, min_size=1, max_size=3)


@settings(max_examples=40, deadline=None)
@given(
    data=st.data(),
    start=vectors,
    t0=st.floats(-50.0, 50.0),
    duration=st.floats(0.01, 1000.0),
    profile=st.sampled_from(["poly9", "three_phase"]),
)
def test_rest_to_rest_property_endpoints_and_rest(data, start, t0, duration, profile):
    end = data.draw(st.lists(coordinates, min_size=len(start), max_size=len(start)))
    tf = t0 + duration
    gamma = rest_to_rest(start, end, t0, tf, profile)
    d = gamma.evaluate([t0, tf], order=4)
    size = max(1.0, np.abs(start).max(), np.abs(end).max())
    np.testing.assert_allclose(d[0, :, 0], start, atol=1e-12 * size)
    np.testing.assert_allclose(d[0, :, 1], end, atol=1e-12 * size)
    for j in range(1, 5):
        np.testing.assert_allclose(d[j], 0.0, atol=1e-9 * size / duration**j)
    assert gamma.smoothness >= 4 and min(gamma.rest_start, gamma.rest_end) >= 4
    outside = gamma.evaluate([t0 - 1.0, tf + 1.0], order=4)
    np.testing.assert_allclose(outside[0], d[0], atol=1e-12 * size)
    assert np.all(outside[1:] == 0.0)


def test_waypoint_path_passes_waypoints_and_is_c4():
    path = waypoint_path(WAYPOINT_TIMES, WAYPOINTS)
    np.testing.assert_allclose(path(WAYPOINT_TIMES).T, WAYPOINTS, atol=1e-12)
    assert path.smoothness >= 4 and path.rest_start >= 4 and path.rest_end >= 4
    for t_k in WAYPOINT_TIMES[1:-1]:
        left, right = one_sided(path, t_k, order=4)
        np.testing.assert_allclose(left, right, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(path.evaluate(WAYPOINT_TIMES[[0, -1]], order=4)[1:], 0.0, atol=1e-9)


def test_waypoint_path_with_two_waypoints_is_poly9():
    path = waypoint_path([0.0, 3.0], [[0.0, -4.0], [5.0, -1.0]])
    reference = rest_to_rest([0.0, -4.0], [5.0, -1.0], 0.0, 3.0)
    t = np.linspace(0.0, 3.0, 13)
    np.testing.assert_allclose(path.evaluate(t, 4), reference.evaluate(t, 4), atol=1e-9)


def test_from_samples_accepts_dense_smooth_samples_with_accurate_derivatives():
    t = np.linspace(0.0, 3.0, 161)
    gamma = from_samples(t, np.c_[np.sin(2 * t), np.cos(t), np.full(t.size, 5.0)])
    tt = np.linspace(0.0, 3.0, 301)
    exact = np.array(
        [[2**j * np.sin(2 * tt + j * np.pi / 2), np.cos(tt + j * np.pi / 2)] for j in range(5)]
    )
    d = gamma.evaluate(tt, order=4)
    # Acceptance means a stated bound <= rtol of each derivative's peak (rtol = 1e-2);
    # the true error is below the bound, hence below rtol times the peak.
    for j in range(5):
        true = np.abs(d[j, :2] - exact[j]).max(axis=1)
        assert np.all(true <= gamma.error_bound[j, :2]), j
        assert np.all(gamma.error_bound[j, :2] <= 1e-2 * np.abs(exact[j]).max(axis=1) * 1.01), j
    np.testing.assert_allclose(d[1:, 2], 0.0, atol=1e-6)
    assert gamma.smoothness == 6  # degree m + 3 = 7 with simple knots


def _refusal_time(error: TrajectorySmoothnessError) -> float:
    return float(re.search(r"t = ([-+0-9.e]+) s", str(error)).group(1))


def test_from_samples_refuses_coarse_noisy_and_kinked_samples():
    coarse = np.linspace(0.0, 10.0, 12)
    with pytest.raises(TrajectorySmoothnessError, match="order 4"):
        from_samples(coarse, np.sin(coarse))
    t = np.linspace(0.0, 3.0, 161)
    noise = 1e-6 * np.random.default_rng(3).standard_normal(t.size)
    with pytest.raises(TrajectorySmoothnessError, match="order 4"):
        from_samples(t, np.sin(2 * t) + noise)
    t = np.linspace(0.0, 2.0, 401)
    kink = np.maximum(t - 1.0123, 0.0) ** 2  # C^1: the second derivative jumps at 1.0123
    with pytest.raises(TrajectorySmoothnessError, match="order 4") as info:
        from_samples(t, kink)
    assert abs(_refusal_time(info.value) - 1.0123) < 0.02
    assert from_samples(t, kink, order_needed=1).smoothness >= 1  # a C^1 problem may use it


def test_from_samples_rejects_bad_sample_data():
    t = np.linspace(0.0, 1.0, 40)
    with pytest.raises(TrajectorySmoothnessError, match="pass more samples"):
        from_samples(t[:23], t[:23])
    with pytest.raises(ValueError, match="strictly increasing"):
        from_samples(t[::-1], t)
    with pytest.raises(ValueError, match="finite"):
        from_samples(t, np.where(t > 0.5, np.nan, t))
    with pytest.raises(DimensionError, match=r"\(40, dim\)"):
        from_samples(t, np.ones((39, 2)))


def test_require_names_the_order_and_the_jump():
    rest_to_rest([0.0], [1.0], 0.0, 1.0).require(4, "the crane servo problem")
    t = np.linspace(0.0, 3.0, 101)
    with pytest.raises(TrajectorySmoothnessError, match=r"only C\^3 .*order 4"):
        from_samples(t, np.sin(t), order_needed=1).require(4, "the crane servo problem")  # degree 4: C^3
    ramp = PiecewisePolynomial([0.0, 1.0, 2.0], [[[0.0, 1.0]], [[1.0, 2.0]]])
    assert ramp.smoothness == 0
    with pytest.raises(TrajectorySmoothnessError, match=r"1st derivative jumps at t = 1 s"):
        ramp.require(4)


def test_shapes_and_outside_of_interval():
    gamma = rest_to_rest(ROTARY_START, ROTARY_END, 0.0, 20.0)
    assert gamma.evaluate(3.0).shape == (5, 3, 1)
    assert gamma(3.0).shape == (3,) and gamma([1.0, 2.0]).shape == (3, 2)
    before = gamma.evaluate([-5.0], order=4)[:, :, 0]
    np.testing.assert_allclose(before[0], ROTARY_START)
    assert np.all(before[1:] == 0.0)
    with pytest.raises(ValueError, match="t = 25"):  # poly9 is at rest only to order 4
        gamma.evaluate(25.0, order=5)
    moving = PiecewisePolynomial([0.0, 1.0], [[[0.0, 1.0]]])
    with pytest.raises(ValueError, match=r"t = 1\.5 s, after tf"):
        moving(1.5)
    np.testing.assert_allclose(moving(1.0 + 1e-16), [1.0])  # round-off in t is absorbed


def test_input_validation():
    with pytest.raises(DimensionError, match=r"end must have shape \(3,\)"):
        rest_to_rest(ROTARY_START, [1.0, 2.0], 0.0, 1.0)
    with pytest.raises(ValueError, match="tf = 0.0 s must exceed"):
        rest_to_rest(ROTARY_START, ROTARY_END, 1.0, 0.0)
    with pytest.raises(ValueError, match="NaN"):
        rest_to_rest([np.nan], [1.0], 0.0, 1.0)
    with pytest.raises(ValueError, match="tau0"):
        rest_to_rest([0.0], [1.0], 0.0, 1.0, "three_phase", tau0=0.6)
    with pytest.raises(ValueError, match="profile"):
        rest_to_rest([0.0], [1.0], 0.0, 1.0, "cubic")
    with pytest.raises(DimensionError, match=r"waypoints must have shape \(4, dim\)"):
        waypoint_path(WAYPOINT_TIMES, WAYPOINTS[:3])
    with pytest.raises(DimensionError, match=r"coefficients must have shape \(1, dim"):
        PiecewisePolynomial([0.0, 1.0], [[1.0, 2.0]])
    with pytest.raises(DimensionError, match=r"shape \(N,\)"):
        poly9_profile().evaluate(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        poly9_profile().evaluate([0.1, np.nan])


# --- the contract of a new trajectory ---------------------------------------------------------


class _Sine(Trajectory):
    """gamma = sin(t) on [0, pi], only what Trajectory's contract asks for."""

    def __init__(self):
        self.t0, self.tf, self.dim, self.smoothness = 0.0, np.pi, 1, ANALYTIC

    def _evaluate(self, t, order):
        return np.array([np.sin(t + j * np.pi / 2) for j in range(order + 1)])[:, None, :]


def test_a_trajectory_keeping_the_contract_gets_jets_and_checks():
    sine = _Sine()
    t = np.linspace(0.0, np.pi, 7)
    jets = sine.jets(t, order=4)
    assert jets.shape == (7, 5)
    np.testing.assert_allclose(jets[:, 4], np.sin(t), atol=1e-15)  # 4th derivative, kernel layout
    np.testing.assert_allclose(sine(t[1]), [np.sin(t[1])])
    sine.require(4, "the flat solution")
    with pytest.raises(TrajectorySmoothnessError, match="moves"):  # rest_end = 0: not held after tf
        sine.evaluate(4.0, order=1)


@pytest.mark.parametrize(
    "module",
    [f"servodae.trajectories.{name}" for name in ("base", "polynomial", "profiles", "waypoints", "samples")],
)
def test_module_imports_alone(module):
    """No import cycle: each module imports first in a fresh interpreter."""
    done = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
