"""Solutions for the usual tools: pandas DataFrames and xarray Datasets with
units, Parquet and netCDF files written atomically, and the HTML display of
a notebook -- on real pandas/xarray objects."""

from __future__ import annotations

import base64
import io
import sys

import numpy as np
import pytest

import servodae
from servodae.models.chain import chain

pd = pytest.importorskip("pandas")
xr = pytest.importorskip("xarray")


@pytest.fixture(scope="module")
def be():
    return servodae.solve(servodae.models.planar(), "be-redundant", dt=0.1)


@pytest.fixture(scope="module")
def servo():
    return servodae.solve(chain(2), "be-minimal", dt=0.05)


def test_to_pandas_is_indexed_by_time_with_units(be):
    df = be.to_pandas()
    assert df.index.name == "t" and np.array_equal(df.index.to_numpy(), be.t)
    assert list(df.columns) == be.columns()[1:]
    for n in df.columns:
        assert np.array_equal(df[n].to_numpy(), be[n])
    units = df.attrs["units"]
    assert (units["t"], units["F_t"], units["M_w"], units["s"], units["s_dot"]) == ("s", "N", "N m", "m", "m/s")
    assert df.attrs["problem"] == "planar" and df.attrs["method"] == "backward Euler"
    # pandas does the work: the time of the largest trolley force, a value by label
    assert df["F_t"].idxmax() == be.t[np.argmax(be["F_t"])]
    assert df.loc[1.0, "M_w"] == be["M_w"][10]
    named = be.to_pandas(["F_t", "lambda"], units_in_names=True)
    assert list(named.columns) == ["F_t [N]", "lambda"]


def test_to_xarray_carries_units_and_interpolates(be):
    ds = be.to_xarray()
    assert ds["F_t"].attrs["units"] == "N" and ds["t"].attrs["units"] == "s"
    assert "units" not in ds["lambda"].attrs  # no unit known: none claimed
    assert ds.attrs["formulation"] == be.formulation.name
    assert set(ds.data_vars) == set(be.columns()[1:])
    # xarray's interpolation against NumPy's on the same samples
    assert float(ds["F_t"].interp(t=1.05)) == pytest.approx(np.interp(1.05, be.t, be["F_t"]), rel=1e-12)


def test_servo_problem_units_are_inferred(servo):
    df = servo.to_pandas()
    assert df.attrs["units"]["F"] == "N" and df.attrs["units"]["x1_dot"] == "m/s"
    assert df.attrs["method"] == "backward Euler"


def test_parquet_round_trip_is_atomic(be, tmp_path):
    pytest.importorskip("pyarrow")
    path = tmp_path / "planar.parquet"
    assert be.to_parquet(path) == path
    back = pd.read_parquet(path)
    pd.testing.assert_frame_equal(back, be.to_pandas())
    assert back.attrs["units"]["M_w"] == "N m"
    before = path.read_bytes()
    with pytest.raises(KeyError, match="no quantity 'nope'"):
        be.to_parquet(path, columns=["F_t", "nope"])
    assert path.read_bytes() == before  # the user's file is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["planar.parquet"]  # no temporaries left


def test_netcdf_round_trip(be, tmp_path):
    path = tmp_path / "planar.nc"
    be.to_netcdf(path, columns=["t", "s", "F_t", "M_w"])
    with xr.open_dataset(path) as back:
        xr.testing.assert_identical(back.load(), be.to_xarray(["s", "F_t", "M_w"]))
        assert back["M_w"].attrs["units"] == "N m"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["planar.nc"]


def test_html_display_shows_problem_method_errors_and_a_plot(be):
    from PIL import Image

    page = be._repr_html_()
    assert "<b>planar</b>" in page and "backward Euler" in page and "dt = 0.1 s" in page
    assert f"<td>{be.errors()['F_t']:.3g}</td>" in page  # 70 N against REF, as in the seed's Fig. 3
    assert "max |NUM &minus; REF|" in page
    png = base64.b64decode(page.split("base64,")[1].split('"')[0])
    img = Image.open(io.BytesIO(png))
    assert img.format == "PNG" and 300 < img.width < 700 and 100 < img.height < 300
    assert len(page) < 40_000  # compact


def test_html_display_of_the_exact_inverse_and_a_servo_problem(servo):
    ref = servodae.solve(chain(2), "flat", dt=0.05)
    page = ref._repr_html_()
    assert "flat reference" in page and "the exact inverse (REF) itself" in page and "NUM &minus; REF" not in page
    page = servo._repr_html_()
    assert "<code>F</code> [N]" in page and f"<td>{servo.errors()['F']:.3g}</td>" in page


def test_missing_pandas_says_how_to_install(be, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r"servodae\[data\]"):
        be.to_pandas()


def test_readme_pandas_example_runs(tmp_path):
    import re
    import subprocess
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", readme, flags=re.DOTALL) if "to_pandas()" in b)
    res = subprocess.run([sys.executable, "-c", block], cwd=tmp_path, capture_output=True, text=True, timeout=600, check=False)
    assert res.returncode == 0, res.stderr
    first, second = res.stdout.strip().splitlines()
    assert first.split()[1] == "N" and 0 < float(first.split()[0]) < 3
    assert -146 < float(second) < -79  # M_w stays between its extremes of the maneuver
    assert {p.name for p in tmp_path.iterdir()} == {"planar.parquet", "planar.nc"}
    assert pd.read_parquet(tmp_path / "planar.parquet").attrs["units"]["M_w"] == "N m"
