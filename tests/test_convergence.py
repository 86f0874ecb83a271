"""Time stepping: the seed's figures, fitted orders, index 5 vs index 3.

Reference numbers for backward Euler come from an independent implementation
of the same scheme (issue "Time stepping of the reduced DAEs"); orders are
fitted over four step sizes and compared with each method's declared order.
"""

import numpy as np
import pytest

import servodae
from servodae import models
from servodae.integrators import BDF, RadauIIA
from servodae.solving import integrate


def fitted_order(dts, errors) -> float:
    return float(np.polyfit(np.log(dts), np.log(errors), 1)[0])


def max_errors(sol, window: float = 0.0) -> dict:
    """Max errors after ``t0 + window`` for controls, velocities, positions."""
    ref = sol.reference()
    c = sol.problem
    mask = sol.t >= sol.t[0] + window - 1e-12

    def err(names):
        return max(float(np.max(np.abs(sol[n] - ref[n])[mask])) for n in names)

    return {
        "controls": err([s.name for s in c.u]),
        "velocities": err([s.name + "_dot" for s in c.p]),
        "positions": err([s.name for s in c.p]),
    }


@pytest.fixture(scope="module")
def planar():
    return models.planar()


@pytest.fixture(scope="module")
def rotary():
    return models.rotary()


def test_backward_euler_planar_matches_independent_figures(planar):
    err = servodae.solve(planar, "be-redundant", dt=0.1).errors()
    assert err["F_t"] == pytest.approx(70.0, rel=0.01)
    assert err["M_w"] == pytest.approx(3.84, rel=0.01)


def test_backward_euler_rotary_matches_independent_figure(rotary):
    err = servodae.solve(rotary, "be-redundant", dt=1.0).errors()
    assert err["M_b"] == pytest.approx(38.6, rel=0.01)


@pytest.mark.parametrize("method", ["be-redundant", "be-minimal"])
def test_backward_euler_order_one_planar(planar, method):
    dts = [0.1, 0.05, 0.025, 0.0125]
    errs = [max_errors(servodae.solve(planar, method, dt)) for dt in dts]
    for key in ("controls", "velocities"):
        assert fitted_order(dts, [e[key] for e in errs]) == pytest.approx(1.0, abs=0.25)
    # a = n - a: (25b)-(25c) fix p pointwise, so positions are exact
    assert max(e["positions"] for e in errs) < 1e-10
    res = [servodae.solve(planar, method, dt).constraint_residuals() for dt in dts]
    assert max(r["(13b)"] for r in res) < 1e-9
    assert fitted_order(dts, [r["(13c)"] for r in res]) == pytest.approx(1.0, abs=0.25)


@pytest.mark.parametrize("method", ["be-redundant", "be-minimal"])
def test_backward_euler_order_one_rotary(rotary, method):
    dts = [1.0, 0.5, 0.25, 0.125]
    errs = [max_errors(servodae.solve(rotary, method, dt)) for dt in dts]
    for key in ("controls", "velocities"):
        assert fitted_order(dts, [e[key] for e in errs]) == pytest.approx(1.0, abs=0.25)
    assert max(e["positions"] for e in errs) < 1e-9


def test_redundant_and_minimal_give_practically_the_same_controls(planar, rotary):
    for crane, dt in ((planar, 0.01), (rotary, 0.1)):
        red = servodae.solve(crane, "be-redundant", dt)
        mini = servodae.solve(crane, "be-minimal", dt)
        ref = red.reference()
        for s in crane.u:
            scale = np.max(np.abs(ref[s.name]))
            diff = np.max(np.abs(red[s.name] - mini[s.name]))
            err = np.max(np.abs(red[s.name] - ref[s.name]))
            # the two coordinate choices differ by less than 1 % of the
            # control's range and by no more than twice the discretization error
            assert diff <= 0.01 * scale
            assert diff <= 2 * err + 1e-9


@pytest.mark.parametrize(
    "method, dts",
    [
        (BDF(2), [0.05, 0.025, 0.0125, 0.00625]),
        (BDF(3), [0.05, 0.025, 0.0125, 0.00625]),
        (BDF(4), [0.05, 0.025, 0.0125, 0.00625]),
        (BDF(5), [0.06, 0.05, 0.04, 0.03]),
        (RadauIIA(), [0.05, 0.025, 0.0125, 0.00625]),
    ],
    ids=["bdf2", "bdf3", "bdf4", "bdf5", "radau"],
)
def test_higher_order_methods_reach_declared_orders(planar, method, dts):
    # BDF on index-3 DAEs: order k after an initial layer of a few steps
    # (Brenan-Campbell-Petzold Thm. 3.2.2); measured after t0 + 0.5 s.
    errs = [max_errors(integrate(planar, method, "redundant", dt), window=0.5) for dt in dts]
    for key, declared in (("controls", method.orders["index3"]), ("velocities", method.orders["velocities"])):
        assert fitted_order(dts, [e[key] for e in errs]) == pytest.approx(declared, abs=0.25), key


def test_bdf_on_smooth_rotary_maneuver():
    crane = models.rotary(profile="poly9")
    dts = [0.5, 0.25, 0.125, 0.0625]
    errs = [max_errors(integrate(crane, BDF(3), "redundant", dt), window=3.0) for dt in dts]
    assert fitted_order(dts, [e["controls"] for e in errs]) == pytest.approx(3.0, abs=0.25)


def test_radau_on_index5_form_does_not_converge_in_u(planar):
    dts = [0.1, 0.05, 0.025, 0.0125]
    errs = [servodae.solve(planar, "radau-index5", dt).errors()["F_t"] for dt in dts]
    # the independent run: 878, 762, 757, 756 N
    assert errs == pytest.approx([878, 762, 757, 756], abs=1.0)
    assert errs[-1] > 0.8 * errs[0]  # halving dt three times gains nothing


def test_backward_euler_on_index5_form_converges_with_larger_errors(planar):
    dts = [0.1, 0.05, 0.025, 0.0125]
    errs = [servodae.solve(planar, "be-index5", dt).errors()["F_t"] for dt in dts]
    assert errs == pytest.approx([116, 78, 47, 27], abs=1.0)
    reduced = servodae.solve(planar, "be-redundant", 0.1).errors()["F_t"]
    assert reduced < errs[0]


def test_newton_counters_and_consistent_start(planar):
    sol = servodae.solve(planar, "be-redundant", dt=0.1)
    st = sol.stats
    assert st.steps == 30
    assert st.steps <= st.newton_iterations <= 10 * st.steps
    assert st.lu_factorizations == st.newton_iterations
    ref = sol.reference()
    for n in ("s", "l", "F_t", "M_w", "lambda"):
        assert sol[n][0] == pytest.approx(ref[n][0], abs=1e-9)
    assert sol["M_w"][0] == pytest.approx(-98.1, abs=1e-9)


def test_inconsistent_initial_values_are_rejected(planar):
    with pytest.raises(servodae.InconsistentInitialValuesError, match="l = 4"):
        integrate(planar, "be", "redundant", 0.1, initial={"l": 3.5})


def test_bad_step_sizes(planar):
    with pytest.raises(ValueError, match="dt"):
        servodae.solve(planar, "be-redundant", dt=-0.1)
    with pytest.raises(ValueError, match="multiple of dt"):
        servodae.solve(planar, "be-redundant", dt=0.7)


def test_solution_csv_is_complete(planar, tmp_path):
    sol = servodae.solve(planar, "be-redundant", dt=0.25)
    path = sol.to_csv(tmp_path / "out.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header[:8] == ["t", "s", "l", "x", "z", "F_t", "M_w", "lambda"]
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (13, len(header))
    for k, name in enumerate(header):
        np.testing.assert_allclose(data[:, k], sol[name], rtol=1e-10, atol=1e-10)


def test_mirror_branch_jump_is_reported_not_returned(planar):
    # with dt = 0.6 Newton lands on (l, phi) -> (-l, phi + pi); never return it
    with pytest.raises(servodae.ConvergenceError, match="mirror branch"):
        servodae.solve(planar, "be-redundant", dt=0.6)


@pytest.mark.parametrize("k", [2, 3, 4])
def test_bdf_initial_layer_costs_one_order_in_the_controls(planar, k):
    # over the whole interval (initial layer included) the controls show k - 1
    dts = [0.05, 0.025, 0.0125, 0.00625]
    errs = [max_errors(integrate(planar, BDF(k), "redundant", dt))["controls"] for dt in dts]
    assert fitted_order(dts, errs) == pytest.approx(k - 1, abs=0.25)


def test_step_size_types(planar):
    """dt=True is not a step size; a float32 0.1 is 0.1."""
    with pytest.raises(ValueError, match="positive number"):
        servodae.solve(planar, "be-redundant", dt=True)
    a = servodae.solve(planar, "be-redundant", dt=np.float32(0.1))
    assert a.t.size == 31 and a.errors()["F_t"] == pytest.approx(70.043, abs=1e-3)
