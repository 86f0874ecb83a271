"""Error figures that do not look better than the solution is (issue 12,
item 5): the controls are compared with the exact inverse between the grid
points too, as the method's interpolation delivers them."""

import re

import numpy as np
import pytest

import servodae
from servodae.cli.main import main
from servodae.verification import control_errors


@pytest.fixture(scope="module")
def planar():
    return servodae.models.planar()


def _brute_force_between(sol, name, kind="linear", n=20001):
    """Max |u_h - u| on a uniform fine grid, u_h the linear interpolant of the grid values."""
    tt = np.linspace(sol.t[0], sol.t[-1], n)
    ref = servodae.flat_solution(sol.problem, tt)
    assert kind == "linear"
    return float(np.max(np.abs(np.interp(tt, sol.t, sol[name]) - ref[name])))


def test_three_grid_points_hide_an_error_of_hundreds_of_newtons(planar):
    sol = servodae.solve(planar, "be-redundant", dt=1.5)
    ce = control_errors(sol)
    assert (ce.grid_points, ce.interpolation, ce.implied) == (3, "linear", "linear")
    assert ce.at_grid["F_t"] == pytest.approx(4.24, abs=0.01)  # what the grid alone shows
    # what a drive fed with these controls receives between the grid points
    brute = _brute_force_between(sol, "F_t")
    assert 400 < brute < 600  # max |F_t| of the exact inverse is 509 N
    assert ce.between["F_t"] == pytest.approx(brute, rel=0.02)
    name, ratio = ce.worst_ratio()
    assert name == "F_t" and ratio > 100


def test_a_resolving_grid_has_the_same_error_between_its_points(planar):
    be = control_errors(servodae.solve(planar, "be-redundant", dt=0.01))
    for n in ("F_t", "M_w"):
        assert be.between[n] == pytest.approx(be.at_grid[n], rel=0.05)
    radau = control_errors(servodae.solve(planar, "radau", dt=0.1))
    assert radau.interpolation == "cubic"
    assert radau.worst_ratio()[1] < 3


def test_too_few_points_for_the_implied_spline_lower_its_degree(planar):
    ce = control_errors(servodae.solve(planar, "radau", dt=1.5))
    assert (ce.interpolation, ce.implied) == ("quadratic", "cubic")
    assert ce.between["F_t"] > 3 * ce.at_grid["F_t"]


def test_solve_prints_the_error_between_grid_points_and_warns(capsys):
    assert main(["solve", "planar", "--dt", "1.5", "--verify"]) == 0
    out, err = capsys.readouterr()
    at_grid = re.search(r"F_t 4.24 N, M_w 6.19 N m, s ([0-9.e+-]+) m, l ([0-9.e+-]+) m \(at the 3 grid points\)", out)
    assert at_grid and max(map(float, at_grid.groups())) < 1e-14  # the coordinates exact to round-off
    between = re.search(r"between the grid points \(linear interpolation, as the method implies; at \d+ times\): F_t ([0-9.e+]+) N", out)
    assert between and float(between.group(1)) > 400
    assert "max load deviation: 5.62 m" in out
    warnings = [ln for ln in err.splitlines() if ln.startswith("servodae: warning:")]
    assert len(warnings) == 2
    assert re.search(r"between the grid points F_t is off by 5\d\d N, 1\d\d times its error at the 3 grid points: dt = 1.5 s", warnings[0])
    assert "leaves the path by 5.62 m, 96% of the path's extent 5.83 m" in warnings[1]


def test_a_resolving_step_prints_no_warning(capsys):
    assert main(["solve", "planar", "--dt", "0.01", "--verify"]) == 0
    out, err = capsys.readouterr()
    assert "(at the 301 grid points)" in out and "between the grid points" in out
    assert "warning" not in err
