"""Reference-only conditions decided exactly on piecewise polynomials, and a
continuation that does not jump branches on a coarse grid (issue 12, items 2
and 10)."""

from __future__ import annotations

import re

import numpy as np
import pytest

import servodae
from servodae import InfeasibleTrajectoryError, rest_to_rest
from servodae.analysis import check_feasibility
from servodae.reference import FlatReference

G = servodae.models.GRAVITY
TIME = re.compile(r"at t = ([-+0-9.e]+) s")


def _g_plus_zdd(crane, t):
    return G + crane.reference.evaluate(np.atleast_1d(t), 2)[2, -1]


def _short_acceleration():
    """Lower the load 50 m in 100 s with a 40 ms acceleration phase: g + z''_d
    = -17.5 m/s^2 for a few ms, between two of 2001 check times."""
    gamma = rest_to_rest([0.0, -4.0], [0.0, -54.0], 0.0, 100.0, "three_phase", tau0=0.04)
    return servodae.models.planar().with_reference(gamma)


def _three_phase_tau0():
    gamma = rest_to_rest([0.0, -4.0], [5.0, -1.0], 0.0, 3.0, "three_phase", tau0=1e-3)
    return servodae.models.planar().with_reference(gamma)


@pytest.mark.parametrize("make, worst", [(_short_acceleration, -17.5), (_three_phase_tau0, -2178.0)])
def test_a_slack_cable_between_check_times_is_found(make, worst):
    crane = make()
    dense = np.linspace(crane.reference.t0, crane.reference.tf, 2001)
    assert np.all(_g_plus_zdd(crane, dense) > 0)  # every check time of the old test passes
    with pytest.raises(InfeasibleTrajectoryError) as err:
        check_feasibility(crane, reference_only=True)
    msg = str(err.value)
    t_cross = float(TIME.search(msg).group(1))
    # the crossing is the root of g + z''_d (6 digits printed), the value its minimum
    d = 2e-5 * abs(t_cross)  # a few units of the 6th digit printed
    assert _g_plus_zdd(crane, t_cross - d)[0] > 0 >= _g_plus_zdd(crane, t_cross + d)[0]
    value = float(re.search(r"g \+ z''_d = ([-+0-9.e]+) <= 0", msg).group(1))
    assert value == pytest.approx(worst, rel=2e-3)


@pytest.mark.parametrize("make", [_short_acceleration, _three_phase_tau0])
@pytest.mark.parametrize("method", ["flat", "be-redundant"])
@pytest.mark.parametrize("dt", [0.2, 0.04, 0.02, 0.001])
def test_a_slack_cable_between_grid_points_is_refused_at_every_dt(make, method, dt):
    with pytest.raises(InfeasibleTrajectoryError, match=r"^cable force lambda\*l would turn negative"):
        servodae.solve(make(), method, dt=dt)


def test_sign_loss_of_a_polynomial_factor_is_exact():
    """A factor that dips below zero on a window of 1e-7 s (no sampling finds
    it) and one that only touches zero (a double root) are both found; a
    factor that stays positive passes."""
    from servodae.analysis.feasibility import _sign_loss

    crane = servodae.models.planar()
    z, zdd = crane.gamma_symbols[1], crane.gamma_symbols[5]
    # gamma_z = (t - 1)^2 / 2 on [0, 2]: z'' = 1; the factor (z - c) has roots at 1 +- sqrt(2c)
    gamma = servodae.PiecewisePolynomial([0.0, 2.0], [[[0.0, 0.0, 0.0], [0.5, -1.0, 0.5]]])
    c = crane.with_reference(gamma)
    loss = _sign_loss(c, z - 1e-16, 1, 1.0)  # dips below zero for |t - 1| < 1.4e-8
    assert loss is not None and abs(loss[0] - 1) < 3e-8 and loss[2] < 0  # a near-double root: to sqrt(eps)
    assert _sign_loss(c, z, 1, 1.0) is not None  # touches zero at t = 1
    assert _sign_loss(c, z + 1e-6, 1, 1.0) is None
    assert _sign_loss(c, zdd, 1, 1.0) is None


def test_three_phase_of_high_rest_order_ending_at_zero_is_smooth():
    """Near the end the path is built from the exactly rounded 1 - s, not as
    the round-off of g0 + (gf - g0) s (which measured as a jump: smoothness -1)."""
    for start, end in ((1e-6, 0.0), (1.0, 0.0), (-5.0, 1e-300)):
        for profile in ("three_phase", "poly9"):
            for k in (12, 16):
                gamma = rest_to_rest([start], [end], 0.0, 20.0, profile, rest_order=k)
                assert gamma.smoothness >= k and gamma.rest_start == gamma.rest_end == k, (start, end, profile, k)
                assert abs(gamma(20.0)[0] - end) <= 1e-15 * abs(start - end)


# --- item 10: the continuation of the flat solution ----------------------------------


@pytest.fixture(scope="module")
def fast_traverse():
    """100 m in 1 s at constant height: the rope length goes from 4 m to 382 m and back."""
    return servodae.models.planar(start=(0, -4), end=(100, -4), tf=1)


def test_coarse_grid_continuation_stays_on_the_branch(fast_traverse):
    coarse = FlatReference(fast_traverse)(np.linspace(0, 1, 101))
    fine = FlatReference(fast_traverse)(np.linspace(0, 1, 20001))
    assert coarse["l"].min() == pytest.approx(4.0) and coarse["l"].max() == pytest.approx(382.1477, rel=1e-6)
    for q in ("s", "l", "F_t", "M_w"):
        assert np.max(np.abs(coarse[q] - fine[q][::200])) <= 1e-8 * np.max(np.abs(fine[q])), q


def test_coarse_grid_solve_and_feasibility(fast_traverse):
    check_feasibility(fast_traverse)
    sol = servodae.solve(fast_traverse, "flat", dt=0.0025)
    assert np.all(sol["l"] > 0)


def test_conditions_between_check_times_are_bounded():
    """A condition that dips below zero between two check times is not
    certified by the samples: the bound between them is not positive."""
    from servodae.analysis.feasibility import _lower_bounds

    t = np.linspace(0.0, 1.0, 11)
    dip = (t - 0.55) ** 2 - 1e-3  # negative only on (0.518, 0.582), between 0.5 and 0.6
    assert np.all(dip > 0)
    bound = _lower_bounds(t, dip)
    assert not bound[5] > 0 and np.all(bound[np.r_[0:4, 7:10]] > 0)
    assert np.all(_lower_bounds(t, 1.5 + np.sin(3 * t)) > 0)
