"""The round-off floor (issue 12, item 4): below it a smaller step gives worse
controls, and solve says so, naming the step that is best."""

import re
import warnings

import numpy as np
import pytest

import servodae
from servodae.models.chain import chain
from servodae.solving import RoundoffWarning, roundoff_floor


@pytest.fixture(scope="module")
def planar():
    return servodae.models.planar()


@pytest.fixture(scope="module")
def tiny_step(planar):
    """Backward Euler on the planar crane with dt = 1e-6 (on [0, 0.6] s: 6e5 steps)."""
    with pytest.warns(RoundoffWarning) as record:
        sol = servodae.solve(planar, "be-redundant", dt=1e-6, t_end=0.6)
    return sol, [str(w.message) for w in record if issubclass(w.category, RoundoffWarning)]


def _error(sol, name, samples=2001):
    """Max error of ``name`` against the exact inverse at ``samples`` grid points."""
    idx = np.unique(np.linspace(0, sol.t.size - 1, samples).round().astype(int))
    ref = servodae.flat_solution(sol.problem, sol.t[idx])
    return float(np.max(np.abs(sol[name][idx] - ref[name])))


def _suggested(message):
    return float(re.search(r"use dt = ([0-9.e+-]+) s", message).group(1))


def test_a_step_below_the_floor_warns_and_names_a_better_step(planar, tiny_step):
    sol, messages = tiny_step
    assert len(messages) == 1
    msg = messages[0]
    assert re.match(r"dt = 1e-06 s is below the round-off floor of be-redundant on 'planar': (F_t|M_w) has the error", msg)
    assert "eps/dt^2" in msg
    best = _suggested(msg)
    assert 2e-6 < best < 1e-4
    # the named step really is better, by the measured errors against the exact inverse
    with warnings.catch_warnings():
        warnings.simplefilter("error", RoundoffWarning)
        better = servodae.solve(planar, "be-redundant", dt=best, t_end=0.6)
    floor = roundoff_floor(sol)
    e_tiny, e_best = _error(sol, floor.quantity), _error(better, floor.quantity)
    assert e_best < e_tiny / 2


def test_the_fitted_error_model_predicts_another_step(planar, tiny_step):
    sol, _ = tiny_step
    floor = roundoff_floor(sol)
    assert (floor.order, floor.k) == (1, 2)
    other = servodae.solve(planar, "be-redundant", dt=1e-5, t_end=0.6)
    measured = _error(other, floor.quantity)
    assert floor.model(1e-5) / 4 < measured < 4 * floor.model(1e-5)


def test_no_warning_at_a_step_above_the_floor(planar):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RoundoffWarning)
        sol = servodae.solve(planar, "be-redundant", dt=1e-3)
    floor = roundoff_floor(sol)
    assert not floor.below
    assert floor.best_dt >= 1e-3  # the truncation error dominates: no smaller optimum seen


def test_strict_refuses_a_step_below_the_floor(planar):
    with pytest.raises(servodae.ParameterError, match=r"dt = 1e-05 s is below the round-off floor of radau on 'planar'.*use dt = "):
        servodae.solve(planar, "radau", dt=1e-5, t_end=0.5, strict=True)


def test_floor_of_a_system_that_is_not_a_crane():
    prob = chain(2)  # two masses, index 5, Radau IIA on its index-3 round
    with pytest.warns(RoundoffWarning, match="radau-minimal on 'chain2': F has the error") as record:
        servodae.solve(prob, "radau-minimal", dt=1e-5, t_end=0.5)
    best = _suggested(str(record[0].message))
    assert best > 1e-4
    with warnings.catch_warnings():
        warnings.simplefilter("error", RoundoffWarning)
        servodae.solve(prob, "radau-minimal", dt=1e-3)


def test_algebraic_and_coarse_solves_are_not_checked(planar):
    flat = servodae.solve(planar, "flat", dt=1e-3)
    assert roundoff_floor(flat) is None
    coarse = servodae.solve(planar, "be-redundant", dt=0.01)
    assert roundoff_floor(coarse) is None  # 300 steps: not finer than the calibration
    assert np.isfinite(coarse["F_t"]).all()


def test_command_line_strict_refuses_in_one_line(capsys):
    from servodae.cli.main import main

    assert main(["solve", "planar", "--method", "radau", "--dt", "1e-5", "--t-end", "0.5", "--strict"]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("servodae solve: error: dt = 1e-05 s is below the round-off floor of radau")
    assert out == ""
