"""``servodae sweep``: grids from the command line, netCDF and figure, one-line errors."""

from __future__ import annotations

import numpy as np
import pytest

import servodae
from test_cli import assert_user_error, run_here


def test_sweep_writes_study_and_figure(tmp_path):
    out, png = tmp_path / "study.nc", tmp_path / "study.png"
    res = run_here("sweep", "planar", "--param", "m=50:150:3", "--from", "0,-4.5:-3:2", "--dt", "0.1", "--out", str(out), "--plot", str(png))
    assert res.returncode == 0, res.stderr
    assert "6 cases x 31 points" in res.stdout and "estimate at most" in res.stdout  # before the work
    assert "solved 6 of 6 cases" in res.stdout and "peak |M_w|" in res.stdout
    import xarray as xr

    ds = xr.open_dataset(out, engine="scipy")
    assert dict(ds.sizes) == {"case": 6, "time": 31}
    assert ds["m"].values.tolist() == [50.0, 50.0, 100.0, 100.0, 150.0, 150.0]
    assert ds["z_start"].values.tolist() == [-4.5, -3.0] * 3 and ds["x_start"].values.tolist() == [0.0] * 6
    # case 3 is the planar crane with m = 100 from (0, -3): as solve computes it
    crane = servodae.models.planar(start=(0.0, -3.0))
    sol = servodae.solve(crane, "be-redundant", dt=0.1)
    assert np.max(np.abs(ds["M_w"].values[3] - sol["M_w"])) < 1e-9 * np.max(np.abs(sol["M_w"]))
    ds.close()
    assert png.stat().st_size > 20_000


def test_sweep_mistakes_are_one_line(tmp_path):
    assert_user_error(run_here("sweep", "planar", "--param", "m=50:150:x"), "positive integer", "--param m")
    assert_user_error(run_here("sweep", "planar", "--param", "mass=1:2:2", "--out", str(tmp_path / "a.nc")), "unknown parameter 'mass'", "m_t")
    assert_user_error(run_here("sweep", "planar", "--param", "m"), "NAME=START:STOP:COUNT")
    assert_user_error(run_here("sweep", "planar", "--param", "m=1", "--param", "m=2"), "given twice")
    assert_user_error(run_here("sweep", "planar", "--from", "0,-4,1", "--out", str(tmp_path / "a.nc")), "--from needs 2 components", "x, z")
    assert_user_error(run_here("sweep", "planar", "--out", str(tmp_path / "a.csv")), "--out", ".nc")
    assert_user_error(run_here("sweep", "planar", "--method", "euler"), "unknown method")
    assert_user_error(run_here("sweep", "planar", "--scheduler", "nowhere"), "--scheduler", "tcp://")
    line = assert_user_error(run_here("sweep", "planar", "--param", "m=50:150:2000", "--param", "m_t=1:2:2000", "--dt", "0.001"), "cases")
    assert "limits" in line and "--keep" in line
    assert not list(tmp_path.iterdir())  # nothing written


def test_sweep_help_lists_examples():
    res = run_here("sweep", "--help")
    assert res.returncode == 0 and "--param m=50:200:16" in res.stdout and "--scheduler" in res.stdout


@pytest.mark.parametrize("text, values", [("2", [2.0]), ("1:2:3", [1.0, 1.5, 2.0]), ("-1:1:2", [-1.0, 1.0])])
def test_parse_range(text, values):
    from servodae.cli.sweep import parse_range

    assert parse_range(text, "x") == values


def test_sweep_without_xarray_is_refused_before_the_solves(tmp_path, monkeypatch, capsys):
    """``--out`` needs xarray (the ``data`` extra): said in one line before any
    case is solved, not after them."""
    import importlib.util

    from servodae.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "xarray" else real(name, *a))
    assert main(["sweep", "planar", "--param", "m=50:150:3", "--dt", "0.1", "--out", str(tmp_path / "s.nc")]) == 2
    captured = capsys.readouterr()
    assert "needs xarray: pip install 'servodae[data]'" in captured.err and "cases x" not in captured.out
    assert list(tmp_path.iterdir()) == []
