"""Messages of issue 22 (items 15, 16) in the command line and the file
writers: what a user reads names the quantity, the value and the fix, with
no empty list entry, no " -> None", no traceback."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess

import pytest


def run_here(*args: str) -> subprocess.CompletedProcess:
    from servodae.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(list(args))
        except SystemExit as e:
            rc = e.code if isinstance(e.code, int) else 1
    return subprocess.CompletedProcess(args, rc, out.getvalue(), err.getvalue())


def one_line(res) -> str:
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    return lines[0]


@pytest.mark.parametrize("out", ["-", "study.csv"])
def test_a_single_suffix_is_named_without_an_empty_entry(tmp_path, out):
    """``give a file name ending in  or .nc``: one suffix, no list (item 15)."""
    target = out if out == "-" else str(tmp_path / out)
    line = one_line(run_here("sweep", "planar", "--param", "m=50:60:2", "--out", target))
    assert "ending in .nc" in line and "in  or" not in line and ", or" not in line, line
    assert "plot" not in line  # the netCDF file is not a plot


def test_several_suffixes_read_as_a_list(tmp_path):
    line = one_line(run_here("solve", "planar", "--method", "flat", "--plot", str(tmp_path / "p.bmp")))
    assert line.endswith("ending in .png, .svg or .pdf"), line
    line = one_line(run_here("solve", "planar", "--method", "flat", "--plot", "-"))
    assert "a plot cannot go to stdout" in line and line.endswith(".png, .svg or .pdf"), line


def test_an_unwritable_output_in_the_command_line_names_one_file(tmp_path, monkeypatch):
    """The rewritten OS error names the user's file once, with no trailing
    ``-> None`` (item 15), also where its text is shown whole."""
    import tempfile

    real = tempfile.mkstemp

    def mkstemp(*args, dir=None, prefix="", suffix="", **kw):
        if dir is not None and os.path.samefile(dir, tmp_path):
            raise PermissionError(13, "Permission denied", os.path.join(dir, f"{prefix}abcdefgh{suffix}"), "/elsewhere")
        return real(*args, dir=dir, prefix=prefix, suffix=suffix, **kw)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    import servodae

    sol = servodae.solve(servodae.models.planar(), "flat", dt=0.5)
    with pytest.raises(PermissionError) as err:
        sol.to_csv(tmp_path / "result.csv")
    assert "None" not in str(err.value) and "elsewhere" not in str(err.value), str(err.value)
    assert str(err.value).endswith(f"'{tmp_path / 'result.csv'}'")


def test_no_numpy_reprs_in_messages():
    import numpy as np

    import servodae

    with pytest.raises(ValueError) as err:
        servodae.solve(servodae.models.planar(), "flat", dt=np.float64(-1.0))
    assert str(err.value) == "step size dt = -1 must be a positive number"
    with pytest.raises(servodae.ParameterError) as err:
        servodae.models.planar().with_params(m=np.array([1.0, 2.0]))
    assert "array(" not in str(err.value) and "an array of shape (2,)" in str(err.value) and "servodae.sweep" in str(err.value)


def test_end_points_near_the_float_limits_are_refused_without_warnings():
    import warnings

    import servodae

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an overflow RuntimeWarning with its source line came first
        with pytest.raises(servodae.ParameterError, match="not finite|NaN or inf"):
            servodae.rest_to_rest([-1e308], [1e308], 0.0, 1.0)


def test_a_chain_of_one_mass_is_refused_by_its_factory():
    from servodae.models.chain import chain

    with pytest.raises(ValueError, match="n >= 2 masses.*fully actuated"):
        chain(1)


def test_a_sweep_of_a_servo_problem_has_units():
    import servodae
    from servodae.models.chain import chain

    ds = servodae.sweep(chain(2), "be-minimal", 0.1, params={"m1": [1.0, 2.0]}).to_dataset()
    assert ds["F"].attrs["units"] == "N" and ds["x1"].attrs["units"] == "m" and ds["x1_dot"].attrs["units"] == "m/s"


def test_the_between_grid_ratio_counts_round_off_at_its_level():
    """An error at the grid points of 1e-13 N is round-off: the ratio of the
    error between the grid points to it (3e12 before) is taken against the
    round-off level of the control instead."""
    from servodae.verification import ROUNDOFF_FLOOR, ControlErrors

    ce = ControlErrors({"F": 1e-13}, {"F": 0.3}, "cubic", 11, 2000, 10, "cubic", {"F": 500.0})
    name, ratio = ce.worst_ratio()
    assert name == "F" and ratio == pytest.approx(0.3 / (ROUNDOFF_FLOOR * 500.0))
    assert ControlErrors({"F": 1e-3}, {"F": 0.3}, "cubic", 11, 2000, 10, "cubic", {"F": 500.0}).worst_ratio()[1] == pytest.approx(300.0)


def test_the_open_loop_warning_says_why_and_what_a_smaller_step_gives():
    boom = os.path.join(os.path.dirname(__file__), "..", "examples", "user_crane.py")
    res = run_here("solve", boom, "--method", "be-redundant", "--dt", "0.01", "--verify")
    assert res.returncode == 0, res.stderr
    assert "open loop" in res.stderr and "order 1 in dt" in res.stderr and "10x smaller --dt" in res.stderr


def test_a_new_reference_keeps_the_branch_of_the_guess():
    """with_reference keeps the initial guess, given near the old start; the
    exact inverse continues from there (it named 'rope length l is not
    positive at t = 0 s' for a load 4 m below the trolley: Newton had jumped
    to the mirror branch l -> -l)."""
    import servodae

    planar = servodae.models.planar()
    moved = planar.with_reference(servodae.rest_to_rest([20.0, -4.0], [25.0, -1.0], 0.0, 3.0))
    sol = servodae.solve(moved, "be-redundant", dt=0.01)
    assert sol["l"][0] == pytest.approx(4.0, rel=1e-12) and sol["s"][0] == pytest.approx(20.0, rel=1e-12)
    given = planar.with_reference(servodae.rest_to_rest([20.0, -4.0], [25.0, -1.0], 0.0, 3.0), initial_guess={"s": 20.0, "l": 4.0, "x": 20.0, "z": -4.0})
    assert servodae.solve(given, "be-redundant", dt=0.01)["F_t"] == pytest.approx(sol["F_t"], rel=1e-9, abs=1e-9)
    above = planar.with_reference(servodae.rest_to_rest([0.0, 0.5], [3.0, -1.0], 0.0, 3.0))
    with pytest.raises(servodae.ServoDAEError, match="rope length l"):  # a load above the rail: the real cause
        servodae.solve(above, "be-redundant", dt=0.01)
