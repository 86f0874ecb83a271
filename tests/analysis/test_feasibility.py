"""Feasibility checks before solving: each failure is the right package
exception, names the time and the quantity, and is never a NaN or a result."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import servodae
from servodae import (
    AssumptionError,
    InfeasibleTrajectoryError,
    ParameterError,
    TrajectorySmoothnessError,
)
from servodae.analysis import check_feasibility, det_factors

G = servodae.models.GRAVITY
POLY9_MAX_ACC = 9.372  # max |s''| of the degree-9 profile (29) on [0, 1]
from _strategies import PROPERTY, SLOW_PLANAR  # noqa: E402
TIME = re.compile(r"at t = ([-+0-9.e]+) s")


def _one_line(err: pytest.ExceptionInfo) -> str:
    msg = str(err.value)
    assert "\n" not in msg
    return msg


def _g_plus_zdd(crane, t: float) -> float:
    return G + float(crane.reference.evaluate(t, 2)[2, -1, 0])


@pytest.mark.parametrize("name", ["planar", "rotary"])
def test_catalogue_maneuvers_are_feasible(name):
    assert check_feasibility(servodae.models.get(name)) is None


def test_det_factors_of_the_cranes():
    assert [(f.text, f.reference_only) for f in det_factors(servodae.models.planar())] == [("l", False), ("g + z''_d", True)]
    rotary = {f.text: f for f in det_factors(servodae.models.rotary())}
    assert set(rotary) == {"l", "s", "g + z''_d"}
    cable = rotary["g + z''_d"]
    assert cable.reference_only and cable.component == 2 and cable.force_text == "m*(g + z''_d)"


# --- the slack cable ----------------------------------------------------------------


def test_free_fall_example_check():
    crane = servodae.models.planar(start=(0, -1), end=(0, -9), tf=1)
    with pytest.raises(InfeasibleTrajectoryError) as err:
        check_feasibility(crane)
    msg = _one_line(err)
    assert msg.startswith("cable force lambda*l would turn negative at t = 0.092851 s")  # the exact root
    assert "g + z''_d = -" in msg
    assert "<= 0" in msg and "lower the load more slowly" in msg


def test_reference_only_checks():
    """Without the flat solve: the slack cable is found, the rope length is not."""
    with pytest.raises(InfeasibleTrajectoryError, match=r"^cable force lambda\*l would turn negative at t = 0.092851 s"):
        check_feasibility(servodae.models.planar(start=(0, -1), end=(0, -9), tf=1), reference_only=True)
    assert check_feasibility(servodae.models.planar(start=(0, -1), end=(3, 1), tf=3), reference_only=True) is None


def test_free_fall_example_solve():
    crane = servodae.models.planar(start=(0, -1), end=(0, -9), tf=1)
    with pytest.raises(InfeasibleTrajectoryError) as err:
        servodae.solve(crane, "flat", dt=0.01)
    msg = _one_line(err)
    assert "cable" in msg
    t = float(TIME.search(msg).group(1))
    assert 0.08 < t < 0.11  # g + z''_d crosses zero at t = 0.092851 s


@PROPERTY
@given(
    x0=st.floats(-2, 2),
    dx=st.floats(-2, 2),
    near=st.floats(-2.5, -0.5),
    tf=st.floats(0.5, 1.5),
    excess=st.floats(1.3, 3.0),
    lowering=st.booleans(),
)
def test_faster_than_free_fall_is_infeasible(x0, dx, near, tf, excess, lowering):
    """Lowering (or stopping a hoist) faster than free fall: g + z''_d < 0 somewhere."""
    depth = excess * G * tf**2 / POLY9_MAX_ACC  # max |z''_d| = excess * g
    z = (near, near - depth) if lowering else (near - depth, near)
    crane = servodae.models.planar(start=(x0, z[0]), end=(x0 + dx, z[1]), tf=tf)
    with pytest.raises(InfeasibleTrajectoryError) as err:
        check_feasibility(crane)
    msg = _one_line(err)
    assert msg.startswith("cable force lambda*l would turn negative at t = ")
    t = float(TIME.search(msg).group(1))
    worst = re.search(r"g \+ z''_d = ([-+0-9.e]+) <= 0 at t = ([0-9.e+-]+) s", msg)
    value, t_worst = float(worst.group(1)), float(worst.group(2))
    # the reported time is the exact root of g + z''_d (to the 6 digits printed),
    # the value its most negative one
    assert value < 0 and _g_plus_zdd(crane, t_worst) == pytest.approx(value, rel=6e-3)
    assert value == pytest.approx(min(_g_plus_zdd(crane, s) for s in np.linspace(0, tf, 4001)), rel=6e-3)
    assert _g_plus_zdd(crane, t - 1e-5 * tf) > 0 >= _g_plus_zdd(crane, t + 1e-5 * tf)
    for method in ("flat", "be-redundant"):  # the solvers refuse it too, never a result
        with pytest.raises(InfeasibleTrajectoryError):
            servodae.solve(crane, method, dt=tf / 50)


@PROPERTY
@given(**SLOW_PLANAR)
def test_slow_maneuvers_are_feasible(x0, z0, x1, z1, tf):
    assert check_feasibility(servodae.models.planar(start=(x0, z0), end=(x1, z1), tf=tf)) is None


def test_rotary_free_fall():
    crane = servodae.models.rotary(start=(4, 0, -1), end=(4, 0, -9), tf=1.5)
    with pytest.raises(InfeasibleTrajectoryError) as err:
        check_feasibility(crane)
    msg = _one_line(err)
    assert msg.startswith("cable force lambda*l would turn negative at t = ")
    t = float(TIME.search(msg).group(1))
    assert _g_plus_zdd(crane, t + 1e-5) <= 0 < _g_plus_zdd(crane, t - 1e-5)  # the exact root


def test_negative_gravity():
    with pytest.raises(InfeasibleTrajectoryError, match=r"cable force lambda\*l is not positive at t = 0 s"):
        check_feasibility(servodae.models.planar(g=-G))


# --- geometry and Assumption 1 --------------------------------------------------------


def test_load_above_the_rail():
    crane = servodae.models.planar(start=(0, -1), end=(3, 1), tf=3)
    with pytest.raises(InfeasibleTrajectoryError) as err:
        check_feasibility(crane)
    msg = _one_line(err)
    assert "rope length l" in msg and "t = 1.5 s" in msg


def test_trolley_through_the_slewing_axis():
    crane = servodae.models.rotary(start=(3, 0, -1), end=(-3, 0, -1), tf=20)
    with pytest.raises(AssumptionError) as err:
        check_feasibility(crane)
    msg = _one_line(err)
    assert msg.startswith("Assumption 1 fails at t = 10 s: the factor s of det H_bar (8) goes to zero")


def test_condition_number_limit():
    """The limit of check_assumption1 (cond(P_bar) is 24.5 at rest); it is also
    the inverse rank tolerance, so a limit of 1 would make every matrix rank deficient."""
    with pytest.raises(AssumptionError, match=r"^Assumption 1 fails at t = 0 s: P̄ \(9\) is singular \(cond 24.5 > 10\)"):
        check_feasibility(servodae.models.planar(), cond_limit=10.0)


# --- reference, parameters, times ------------------------------------------------------


def test_reference_not_smooth_enough():
    crane = servodae.models.planar()
    path = servodae.waypoint_path([0.0, 1.5, 3.0], [[0.0, -4.0], [2.0, -3.0], [5.0, -1.0]], continuity=1)
    with pytest.raises(TrajectorySmoothnessError, match="relative degree 4"):
        check_feasibility(crane.with_reference(path))


def test_mass_matrix_along_the_motion():
    # J_b + m_t s^2 > 0 at the initial guess s = 5 but not at s = 4.47
    with pytest.raises(ParameterError) as err:
        check_feasibility(servodae.models.rotary(J_b=-200.0))
    msg = _one_line(err)
    assert msg.startswith("mass matrix M1 is not positive definite at t = ")
    assert "J_b = -200" in msg


def test_times_argument():
    crane = servodae.models.planar(start=(0, -1), end=(0, -9), tf=1)
    assert check_feasibility(crane, times=[0.0, 0.05]) is None  # before the cable goes slack
    with pytest.raises(InfeasibleTrajectoryError):
        check_feasibility(crane, times=np.linspace(0, 1, 11))
    with pytest.raises(ParameterError, match="NaN"):
        check_feasibility(crane, times=[0.0, np.nan])
