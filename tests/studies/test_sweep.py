"""servodae.sweep: many cases in one call, each as servodae.solve would give it.

Every case of a sweep is checked against ``servodae.solve`` on the problem
with that case's parameters and maneuver: a case is that problem solved by
the same function, so the numbers agree bit for bit (a maneuver's reference
is the problem's ``rest_to_rest`` moved to the case's end points, the very
path a problem built for them has).  A case whose start moved continues the
exact inverse at t0 from the problem's start, which ``solve`` of a problem
built for the new start reaches from its own initial guess: the same
solution to Newton's tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest

import servodae
from servodae.models.chain import chain
from servodae.studies.sweep import sweep, write_dataset


def _case_problem(problem, res, k):
    ref = problem.reference
    par = dict(zip(res.param_names, res.params[k]))
    q = problem.with_params(**par)
    if not (np.array_equal(res.start[k], ref.evaluate(ref.t0, 0)[0, :, 0]) and np.array_equal(res.end[k], ref.evaluate(ref.tf, 0)[0, :, 0])):
        q = q.with_reference(ref.moved(res.start[k], res.end[k]))
    return q


def _relative(sol, res, k):
    return max(float(np.max(np.abs(sol[n] - res.values[n][k]))) / (1 + float(np.max(np.abs(sol[n])))) for n in res.values)


@pytest.fixture(scope="module")
def planar_sweep(planar):
    return sweep(planar, "be-redundant", 0.1, params={"m": [60.0, 140.0]}, maneuvers={"start": {"z": [-4.5, -3.0]}, "end": {"x": [4.0, 6.0]}})


def test_planar_cases_as_solve(planar, planar_sweep):
    res = planar_sweep
    assert res.status.tolist() == ["ok"] * 8
    assert res.values["F_t"].shape == (8, 31)
    # the grid: the first axis slowest
    assert res.params[:, res.param_names.index("m")].tolist() == [60.0] * 4 + [140.0] * 4
    assert res.start[:, 1].tolist() == [-4.5, -4.5, -3.0, -3.0] * 2
    for k in (0, 3, 6):
        sol = servodae.solve(_case_problem(planar, res, k), "be-redundant", dt=0.1)
        assert _relative(sol, res, k) < 1e-10
        err = sol.errors()
        for n in ("F_t", "M_w", "s"):
            assert res.errors[n][k] == pytest.approx(err[n], rel=1e-6, abs=1e-9)
    # the cases differ (the sweep does vary them): heavier load, larger winch torque
    assert np.max(np.abs(res.values["M_w"][4])) > 2 * np.max(np.abs(res.values["M_w"][0]))


def test_parameter_sweep_is_solve_bit_for_bit(rotary):
    res = sweep(rotary, "be-redundant", 0.5, params={"m": [80.0, 170.0], "J_b": [300.0, 600.0]}, workers=2, chunk=1)
    assert res.ok.all()
    for k in (1, 2):
        par = dict(zip(res.param_names, res.params[k]))
        sol = servodae.solve(rotary.with_params(m=par["m"], J_b=par["J_b"]), "be-redundant", dt=0.5)
        for n in res.values:
            np.testing.assert_array_equal(res.values[n][k], sol[n])
    import ctypes

    from servodae.codegen import runtime

    # threads run in parallel: the loops of runtime.c are called through ctypes.CDLL, which releases the GIL
    # for the call (not ctypes.PyDLL; measured in tests/test_runtime.py::test_the_loops_release_the_gil)
    assert type(runtime.loops()) is ctypes.CDLL
    one = sweep(rotary, "be-redundant", 0.5, params={"m": [80.0, 170.0], "J_b": [300.0, 600.0]}, workers=1)
    for n in res.values:  # threads and chunks do not change a number
        np.testing.assert_array_equal(res.values[n], one.values[n])


@pytest.mark.parametrize("method", ["be-minimal", "radau-minimal", "flat"])
def test_servo_chain_not_a_crane(method):
    prob = chain(2)  # index 5, minimal coordinates
    res = sweep(prob, method, 0.05, params={"m1": [0.5, 2.0]}, maneuvers={"end": {"y1_d": [1.0, 2.0]}})
    assert res.ok.all()
    # radau: the round-off of the jets at the stage times, amplified by the index-3 form (1e-9 measured)
    tol = 1e-8 if method.startswith("radau") else 1e-10
    for k in (0, 3):
        sol = servodae.solve(_case_problem(prob, res, k), method, dt=0.05)
        assert _relative(sol, res, k) < tol
    # twice the way, twice the force (the chain is linear)
    F = res.values["F"]
    np.testing.assert_allclose(F[1], 2 * F[0], rtol=1e-7, atol=1e-9)


def test_failed_cases_named_and_the_others_solved(planar):
    # m < 0: no mass matrix; z_end > 0: the load above the rail (l through 0);
    # x_end = 25 in 3 s with z_end = -30: the load falls faster than g (slack cable)
    res = sweep(
        planar,
        "be-redundant",
        0.1,
        params={"m": [-1.0, 100.0, 100.0, 100.0]},
        maneuvers={"end": np.array([[5.0, -1.0], [5.0, 0.5], [5.0, -30.0], [5.0, -1.0]])},
        grid=False,
    )
    assert res.status.tolist() == ["parameter", "infeasible", "infeasible", "ok"]
    assert "mass matrix" in res.reason[0] and "m = -1" in res.reason[0]
    assert "rope length l" in res.reason[1] and "t = " in res.reason[1]
    assert "cable force" in res.reason[2] and "g + z''_d" in res.reason[2]
    assert np.isnan(res.values["F_t"][:3]).all() and np.isnan(res.errors["F_t"][:3]).all()
    sol = servodae.solve(planar, "be-redundant", dt=0.1)  # the same maneuver (its end point given as numbers)
    assert _relative(sol, res, 3) < 1e-10
    # without the exact inverse per case, the loop's own check finds the rope length, and solve's diagnosis names it
    res2 = sweep(planar, "be-redundant", 0.1, maneuvers={"end": np.array([[5.0, 0.5]])}, errors=False)
    assert res2.status.tolist() == ["infeasible"] and "rope length l" in res2.reason[0]


def test_bad_input_is_refused(planar):
    with pytest.raises(servodae.ParameterError, match="unknown parameter 'mass'"):
        sweep(planar, "be-redundant", 0.1, params={"mass": [1.0]})
    with pytest.raises(servodae.ParameterError, match="'q'.*x, z"):
        sweep(planar, "be-redundant", 0.1, maneuvers={"start": {"q": [1.0]}})
    with pytest.raises(servodae.ParameterError, match="not finite"):
        sweep(planar, "be-redundant", 0.1, params={"m": [1.0, np.nan]})
    with pytest.raises(servodae.ParameterError, match="equal lengths"):
        sweep(planar, "be-redundant", 0.1, params={"m": [1.0, 2.0], "m_t": [1.0]}, grid=False)
    with pytest.raises(ValueError, match="unknown method"):
        sweep(planar, "euler", 0.1)
    with pytest.raises(servodae.ModelError, match="cannot keep F_x.*F_t"):
        sweep(planar, "be-redundant", 0.1, keep=["F_x"])
    waypoints = servodae.waypoint_path([0.0, 1.5, 3.0], [[0, -4], [2, -3], [5, -1]], continuity=4)
    with pytest.raises(servodae.ModelError, match="not a rest-to-rest maneuver"):
        sweep(planar.with_reference(waypoints), "be-redundant", 0.1, maneuvers={"end": {"x": [4.0]}})


def test_dataset_netcdf_and_figure(planar, planar_sweep, tmp_path):
    import xarray as xr
    from servodae.report.sweep_figures import plot_sweep

    ds = planar_sweep.to_dataset()
    assert dict(ds.sizes) == {"case": 8, "time": 31}
    assert ds["F_t"].dims == ("case", "time") and ds["F_t"].attrs["units"] == "N" and ds["s_dot"].attrs["units"] == "m/s"
    for c in ("m", "z_start", "x_end", "x_start", "z_end"):
        assert ds[c].dims == ("case",)
    assert ds.attrs["axes"] == "m z_start x_end" and list(ds.attrs["grid_shape"]) == [2, 2, 2]
    assert (ds["status"].values == "ok").all() and ds["err_F_t"].attrs["units"] == "N"
    path = tmp_path / "study.nc"
    write_dataset(ds, path)
    back = xr.open_dataset(path, engine="scipy")
    np.testing.assert_array_equal(back["M_w"].values, ds["M_w"].values)
    assert back["z_start"].values.tolist() == ds["z_start"].values.tolist() and back["status"].values.tolist() == ["ok"] * 8
    back.close()
    png = plot_sweep(ds, tmp_path / "study.png")
    assert png.stat().st_size > 20_000
    two = sweep(planar, "be-redundant", 0.1, params={"m": [60.0, 100.0, 140.0]}, maneuvers={"start": {"z": [-4.5, -3.5, -3.0, -2.5]}}, keep=["F_t", "M_w"])
    assert set(two.values) == {"F_t", "M_w"}
    plot_sweep(two.to_dataset(), tmp_path / "map.png")


def test_progress_reports_every_case(planar):
    seen = []
    sweep(planar, "be-redundant", 0.1, params={"m": np.linspace(60, 140, 5)}, chunk=2, workers=1, progress=seen.append)
    assert seen == [2, 4, 5]


def test_dask_local_cluster_identical(planar, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    kw = dict(params={"m": [60.0, 140.0]}, maneuvers={"start": {"z": [-4.5, -3.0]}}, keep=["F_t", "M_w", "s"])
    local = sweep(planar, "be-redundant", 0.1, **kw)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None, processes=True) as cluster, distributed.Client(cluster) as client:
        res = sweep(planar, "be-redundant", 0.1, scheduler=client, chunk=1, **kw)
        where = set(client.run(lambda: __import__("os").getpid()).values())
    assert len(where) == 2
    assert res.status.tolist() == local.status.tolist() == ["ok"] * 4
    for n in local.values:
        np.testing.assert_array_equal(res.values[n], local.values[n])
    for n in local.errors:
        np.testing.assert_array_equal(res.errors[n], local.errors[n])


def test_readme_design_study_example(monkeypatch, tmp_path, capsys):
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", readme, flags=re.S) if "servodae.sweep(" in b)
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "README.md", "exec"), {})
    ok, peak = capsys.readouterr().out.split()
    # |M_w| is largest for the heaviest load (200 kg): r m g = 196 N m at rest, a little more when it accelerates
    assert int(ok) == 64 and 196.0 < float(peak) < 210.0


def test_a_case_is_the_solve_of_that_case_on_a_coarse_grid(planar):
    # on a coarse grid the exact inverse needs the adaptive continuation of
    # solve (Newton jumps to the mirror branch l -> -l without it): the sweep
    # used to refuse all three cases ("rope length l is not positive at t = 3 s")
    masses = [50.0, 100.0, 150.0]
    servodae.solve(planar, "be-redundant", dt=0.5)  # the problem's own start is kept: not the cases'
    for dt, method in ((0.5, "be-redundant"), (1.0, "be-redundant"), (0.5, "flat")):
        res = sweep(planar, method, dt, params={"m": masses})
        assert res.status.tolist() == ["ok"] * 3, res.reason
        for k, m in enumerate(masses):
            sol = servodae.solve(planar.with_params(m=m), method, dt=dt)
            for n in res.values:
                np.testing.assert_array_equal(res.values[n][k], sol[n])
            assert res.errors["F_t"][k] == sol.errors()["F_t"]


def test_a_maneuver_case_is_the_solve_of_the_factory_maneuver():
    # the chain's reference is a four-piece smoothstep: the sweep moves that
    # path, it does not fit another profile to it (3.6e-7 apart at dt = 1e-3 before)
    res = sweep(chain(2), "be-minimal", 0.001, maneuvers={"end": {"y1_d": [-2.0, 0.5]}})
    assert res.ok.all()
    for k, end in enumerate((-2.0, 0.5)):
        sol = servodae.solve(chain(2, end=(end,)), "be-minimal", dt=0.001)
        for n in res.values:
            np.testing.assert_array_equal(res.values[n][k], sol[n])
    # a moved start: the exact inverse continued from the problem's start, as
    # solve reaches it from the factory's guess for that start
    res = sweep(servodae.models.planar(), "be-redundant", 0.01, maneuvers={"start": {"x": [1.0]}, "end": {"x": [4.0]}})
    sol = servodae.solve(servodae.models.planar(start=(1.0, -4.0), end=(4.0, -1.0)), "be-redundant", dt=0.01)
    assert _relative(sol, res, 0) < 1e-10
