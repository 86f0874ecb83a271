"""Round trip: computed controls fed into a forward simulation of a crane,
in minimal coordinates (seed eqs. (1a), (15), (22a)-(22c)) and in redundant
coordinates (2a)-(2b), with and without a coordinate map.

The flat controls must keep the load on its path to within 1e-6 m, backward
Euler controls within a deviation that shrinks like dt, and wrong controls
must be seen to be wrong.  Both coordinates simulate the same motion.  The
cost is linear in the number of samples of the reference.
"""

from __future__ import annotations

import runpy
import warnings
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import example, given
from hypothesis import strategies as st

import servodae
from servodae import Solution
from servodae.symbolic.jets import derivative
from servodae.verification import INTERPOLATIONS, Verification, forward_model, verify

FLAT_TOL = 1e-6  # m
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "user_crane.py"
from _strategies import PROPERTY, SLOW_PLANAR  # noqa: E402


def _flat(crane, n: int = 30) -> Solution:
    ref = crane.reference
    return servodae.solve(crane, "flat", dt=(ref.tf - ref.t0) / n)


@pytest.fixture(scope="module", params=["planar", "rotary"])
def catalogue_crane(request):
    return servodae.models.get(request.param)


# --- flat controls -------------------------------------------------------------------


def test_flat_round_trip_catalogue(catalogue_crane):
    sol = _flat(catalogue_crane)
    v = verify(sol)
    assert isinstance(v, Verification)
    assert v.interpolation == "exact"
    assert v.coordinates == "minimal" and v.constraint_drift is None  # the catalogue cranes have a map
    assert v.deviation.shape == (v.t.size, catalogue_crane.a)
    assert np.all(np.isin(sol.t, v.t))
    assert v.t[0] == sol.t[0] and v.t[-1] == sol.t[-1]
    assert np.all(np.isfinite(v.deviation))
    assert v.max_deviation < FLAT_TOL
    assert v.max_deviation == pytest.approx(np.max(np.linalg.norm(v.deviation, axis=1)))
    assert str(v).startswith("max load deviation: ") and str(v).endswith(" m")


@PROPERTY
@given(**SLOW_PLANAR)
def test_flat_round_trip_planar_random(x0, z0, x1, z1, tf):
    # |z''_d| <= 4.5 * 9.37 / 2.5**2 = 6.7 < g: the cable stays taut
    crane = servodae.models.planar(start=(x0, z0), end=(x1, z1), tf=tf)
    v = verify(_flat(crane))
    assert v.max_deviation < FLAT_TOL


@PROPERTY
@given(
    r0=st.floats(2.5, 6),
    a0=st.floats(-1, 1),
    z0=st.floats(-6, -1.5),
    r1=st.floats(2.5, 6),
    a1=st.floats(-1, 1),
    z1=st.floats(-6, -1.5),
    tf=st.floats(10, 25),
)
@example(r0=3.0, a0=0.0, z0=-2.0, r1=3.0, a1=0.0, z1=-2.0, tf=13.294371800914776)  # t0 + 20 dt ends after tf
@example(r0=3.0, a0=0.0, z0=-2.0, r1=2.5, a1=2.225073858507e-311, z1=-2.0, tf=16.0)  # a subnormal displacement is not a jump
def test_flat_round_trip_rotary_random(r0, a0, z0, r1, a1, z1, tf):
    # start and end at x >= 1.35 m: the straight path keeps clear of the slewing axis
    start = (r0 * np.cos(a0), r0 * np.sin(a0), z0)
    end = (r1 * np.cos(a1), r1 * np.sin(a1), z1)
    crane = servodae.models.rotary(start=start, end=end, tf=tf)
    v = verify(_flat(crane, 20))
    assert v.max_deviation < FLAT_TOL


def test_flat_samples_interpolated_converge():
    """The flat samples themselves, interpolated, also verify (with the
    interpolation error of the spline): the two paths agree."""
    crane = servodae.models.planar()
    sol = _flat(crane, 300)
    v = verify(sol, "quintic")
    assert v.interpolation == "quintic"
    assert v.max_deviation < 1e-5


# --- backward Euler controls: deviation O(dt) ------------------------------------------


@pytest.mark.parametrize(
    "name, steps, method",
    [("planar", (0.05, 0.025, 0.0125, 0.00625), "linear"), ("planar", (0.05, 0.025, 0.0125), "hold"), ("rotary", (0.5, 0.25, 0.125), "linear")],
)
def test_backward_euler_deviation_first_order(name, steps, method):
    crane = servodae.models.get(name)
    dev = []
    for dt in steps:
        sol = servodae.solve(crane, "be-redundant", dt)
        v = verify(sol, method)
        assert v.interpolation == method
        dev.append(v.max_deviation)
    slope = np.polyfit(np.log(steps), np.log(dev), 1)[0]
    assert abs(slope - 1.0) < 0.15, (steps, dev, slope)
    assert np.all(np.diff(dev) < 0)


def test_backward_euler_default_is_linear():
    sol = servodae.solve(servodae.models.planar(), "be-redundant", 0.05)
    assert verify(sol).interpolation == "linear"
    assert verify(sol, "be-minimal").interpolation == "linear"


@pytest.mark.parametrize("method, expected", [("flat", "exact"), ("bdf2", "cubic"), ("bdf3", "cubic"), ("radau", "cubic"), ("bdf5", "quintic")])
def test_interpolation_follows_method_order(method, expected):
    sol = _flat(servodae.models.planar())
    assert verify(sol, method).interpolation == expected


# --- wrong controls are seen ------------------------------------------------------------


@pytest.mark.parametrize("name, factor", [("M_w", 1.001), ("F_t", -1.0)])
def test_perturbed_controls_deviate(name, factor):
    crane = servodae.models.planar()
    sol = _flat(crane, 300)
    values = dict(sol.values)
    values[name] = factor * values[name]
    wrong = Solution(sol.t, values, crane, sol.formulation)
    assert verify(wrong, "cubic").max_deviation > 1e-3


def test_non_finite_controls_rejected():
    crane = servodae.models.planar()
    sol = servodae.solve(crane, "be-redundant", 0.1)
    values = dict(sol.values)
    values["F_t"] = values["F_t"].copy()
    values["F_t"][7] = np.nan
    with pytest.raises(ValueError, match=r"F_t = nan at t = 0\.7 s"):
        verify(Solution(sol.t, values, crane, sol.formulation, sol.method), "linear")


def test_unknown_interpolation():
    sol = _flat(servodae.models.planar())
    with pytest.raises(servodae.ParameterError, match="unknown interpolation 'spline'.*linear.*be-redundant"):
        verify(sol, "spline")
    assert set(INTERPOLATIONS) == {"exact", "linear", "hold", "cubic", "quintic"}


# --- the compiled forward model agrees with the symbolic one ----------------------------------


def _symbolic(servo, point):
    rhs = servo.f + servo.B.T * sp.Matrix(servo.u)
    return [np.array(sp.N(e.xreplace(point)), dtype=float) for e in (servo.M, rhs, servo.s)]


def _compiled(model, crane, y):
    out = np.empty(model.nf**2 + model.nf + model.a)
    model.module._outputs(y, np.zeros(5 * crane.a), crane.param_values(), out)
    nf = model.nf
    return out[: nf * nf].reshape(nf, nf), out[nf * nf : nf * nf + nf], out[nf * nf + nf :]


@pytest.mark.parametrize("name", ["planar", "rotary"])
def test_forward_kernel_matches_symbolic(name):
    crane = servodae.models.get(name)
    model = forward_model(crane)
    assert forward_model(servodae.models.get(name, tf=7.0)) is model  # memoized per structure
    servo = crane.to_minimal()
    mu = servo.mu
    rng = np.random.default_rng(7)
    for _ in range(3):
        y = rng.uniform(0.3, 1.5, 2 * len(mu) + crane.a) * rng.choice([-1, 1], 2 * len(mu) + crane.a)
        point = dict(zip(list(mu) + [derivative(s) for s in mu] + list(crane.u), y))
        point.update(crane.params)
        for got, want in zip(_compiled(model, crane, y), _symbolic(servo, point)):
            np.testing.assert_allclose(got, want.reshape(got.shape), rtol=1e-11, atol=1e-9)


def test_rest_is_kept_with_rest_controls():
    """At rest the winch torque -r m g holds the load (the errata of the
    seed's transcription): holding the t = 0 controls of a maneuver that
    starts at rest keeps it there briefly."""
    crane = servodae.models.planar()
    sol = servodae.solve(crane, "flat", dt=0.001, t_end=0.05)
    assert sol["M_w"][0] == pytest.approx(-98.1)
    values = {n: np.full_like(sol.t, sol[n][0]) if n in ("F_t", "M_w") else sol[n] for n in sol.values}
    still = Solution(sol.t, values, crane, sol.formulation)
    v = verify(still, "hold")
    # the maneuver starts with gamma - gamma(0) = O(t^5): tiny after 0.05 s
    assert v.max_deviation < 1e-5


# --- plot ------------------------------------------------------------------------------


def test_plot_writes_png_atomically(tmp_path):
    v = verify(servodae.solve(servodae.models.planar(), "be-redundant", 0.1))
    out = v.plot(tmp_path / "sub" / "deviation.png")
    assert out.exists() and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in out.parent.iterdir()) == ["deviation.png"]


# --- redundant coordinates (2a)-(2b): the index-1 form with Baumgarte stabilization ------------


def test_redundant_round_trip_catalogue(catalogue_crane):
    """The constrained system (2a)-(2b) driven by the flat controls keeps
    the load on its path and the constraints to the integrator's tolerance,
    and agrees with the simulation in minimal coordinates."""
    sol = _flat(catalogue_crane)
    v = verify(sol, coordinates="redundant")
    w = verify(sol)
    assert v.coordinates == "redundant" and v.interpolation == "exact"
    assert v.max_deviation < FLAT_TOL
    assert 0.0 <= v.constraint_drift < 1e-8 and 0.0 <= v.velocity_drift < 1e-7
    assert np.all(np.isin(["x", "z", "x_dot", "z_dot", "l", "l_dot"], list(v.states)))
    np.testing.assert_allclose(v.deviation, w.deviation, atol=5e-10)
    # the redundant load coordinates are the map of the minimal ones (15)
    np.testing.assert_allclose(v.states["l"], w.states["l"], atol=1e-9)


@pytest.mark.parametrize("name, steps", [("planar", (0.05, 0.025, 0.0125)), ("rotary", (0.5, 0.25, 0.125))])
def test_redundant_backward_euler_matches_minimal(name, steps):
    """Backward Euler controls: both coordinates see the same O(dt) deviation."""
    crane = servodae.models.get(name)
    dev = []
    for dt in steps:
        sol = servodae.solve(crane, "be-redundant", dt)
        v, w = verify(sol, coordinates="redundant"), verify(sol, coordinates="minimal")
        assert v.max_deviation == pytest.approx(w.max_deviation, rel=1e-7)
        assert v.constraint_drift < 1e-9
        dev.append(v.max_deviation)
    slope = np.polyfit(np.log(steps), np.log(dev), 1)[0]
    assert abs(slope - 1.0) < 0.15, (steps, dev, slope)


def test_unknown_coordinates():
    sol = _flat(servodae.models.planar())
    with pytest.raises(servodae.ParameterError, match="unknown coordinates 'cartesian'.*minimal, redundant"):
        verify(sol, coordinates="cartesian")


# --- a user's crane: the luffing boom of examples/user_crane.py, without and with a map --------------


def _boom(with_map: bool) -> servodae.CraneProblem:
    """The example's crane as users write it (no map), or the same crane
    with the map ``q = phi(beta, l, theta)`` (15) through the boom tip, which
    contains the parameter ``L_b``."""
    crane = runpy.run_path(str(EXAMPLE), run_name="user_crane")["boom_crane"]()
    if not with_map:
        return crane
    beta, l, theta, L_b = (servodae.symbol(n) for n in ("beta", "l", "theta", "L_b"))
    phi = sp.Matrix([beta, l, L_b * sp.cos(beta) + l * sp.sin(theta), L_b * sp.sin(beta) - l * sp.cos(theta)])
    return servodae.CraneProblem(
        crane.p, crane.x, crane.M, crane.f, crane.B1, crane.g, crane.u, lam=crane.lam, gamma=crane.gamma,
        params=crane.params, reference=crane.reference, minimal=((beta, l, theta), phi),
        initial_guess=crane.initial_guess, conditions=crane.conditions, name="boom-mapped",
    )


@pytest.fixture(scope="module", params=[False, True], ids=["no-map", "map"])
def boom(request):
    return _boom(request.param)


BOOM_STEPS = (0.04, 0.02, 0.01)


@pytest.fixture(scope="module")
def boom_backward_euler(boom):
    return [servodae.solve(boom, "be-redundant", dt) for dt in BOOM_STEPS]


def test_boom_flat_round_trip(boom):
    v = verify(_flat(boom, 40))
    assert v.coordinates == ("redundant" if boom.minimal is None else "minimal")
    assert v.interpolation == "exact"
    assert v.max_deviation < FLAT_TOL
    if boom.minimal is None:
        assert v.constraint_drift < 1e-7  # g = (|x - tip|^2 - l^2)/2 in m^2, l about 8 m
    else:
        assert verify(_flat(boom, 40), coordinates="redundant").max_deviation < FLAT_TOL


def test_boom_backward_euler_first_order(boom, boom_backward_euler):
    """Backward Euler controls of the boom crane, linear in time: the
    deviation halves with dt (measured 1.94, 0.994, 0.503 m: the boom is
    driven open loop, a 2 % torque error moves the tip by metres)."""
    dev = [verify(sol).max_deviation for sol in boom_backward_euler]
    slope = np.polyfit(np.log(BOOM_STEPS), np.log(dev), 1)[0]
    assert abs(slope - 1.0) < 0.1, (dev, slope)
    assert dev == pytest.approx([1.94, 0.994, 0.503], rel=0.02)


def test_boom_map_and_redundant_agree(boom_backward_euler):
    """With the map (which contains L_b) the crane can be simulated both
    ways: the same motion."""
    crane = boom_backward_euler[0].problem
    if crane.minimal is None:
        with pytest.raises(servodae.ModelError, match="needs a coordinate map.*coordinates='redundant'"):
            verify(boom_backward_euler[0], coordinates="minimal")
        return
    for sol in boom_backward_euler:
        v, w = verify(sol, coordinates="redundant"), verify(sol)
        np.testing.assert_allclose(v.deviation, w.deviation, atol=1e-8)
        np.testing.assert_allclose(v.states["beta"], w.states["beta"], atol=1e-9)


# --- cost: linear in the number of samples ---------------------------------------------------------


def test_sampled_reference_cost_is_linear():
    """A reference from 1001 samples has 996 pieces; exact controls are
    sampled with a few intervals per piece and a bounded refinement, counted
    by ``control_samples``.  (A
    floor of 32 per piece, doubled up to 8192 wherever the round-off at the
    joins stopped the error from falling, took 3 GB for 401 samples and
    > 6 GB for 2001.)"""
    crane = servodae.models.planar()
    ref = crane.reference
    t = np.linspace(ref.t0, ref.tf, 1001)
    start = ref.evaluate(ref.t0, 0)[0][:, 0]
    path = servodae.from_samples(t, np.c_[start[0] + 0.5 * np.sin(0.5 * t), start[1] + 0.2 * np.sin(0.3 * t)])
    sol = servodae.solve(crane.with_reference(path), "flat", dt=0.06)
    pieces = path.breakpoints.size - 1
    v = verify(sol)
    assert v.interpolation == "exact" and v.segments == pieces
    # the flat points evaluated bound the memory (one row of the flat form each)
    assert v.control_samples < 20 * t.size
    assert v.max_deviation < FLAT_TOL
    lin = verify(servodae.solve(crane.with_reference(path), "be-redundant", dt=0.06))
    assert lin.segments == sol.t.size - 1 and lin.control_samples == 0


# --- errors -------------------------------------------------------------------------------------


def test_simulation_failure_names_time_and_remedy():
    """A trolley force of 1e200 N from t = 1 s on overflows the
    accelerations: the error names the time and the remedy, with no
    traceback or warning from inside SciPy and no NaN result."""
    crane = servodae.models.planar()
    sol = servodae.solve(crane, "be-redundant", 0.1)
    values = dict(sol.values)
    values["F_t"] = np.where(sol.t > 1.0, 1e200, values["F_t"])
    wrong = Solution(sol.t, values, crane, sol.formulation, sol.method)
    for coordinates in ("minimal", "redundant"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with pytest.raises(servodae.ConvergenceError, match=r"forward simulation of 'planar'.*failed at t = 1(\.\d+)? s.*finer dt.*interpolation"):
                verify(wrong, coordinates=coordinates)


def test_bad_arguments():
    sol = servodae.solve(servodae.models.planar(), "be-redundant", 0.1)
    with pytest.raises(servodae.ParameterError, match="unknown integrator 'Euler'.*DOP853"):
        verify(sol, integrator="Euler")
    with pytest.raises(servodae.ParameterError, match="tolerances must be positive"):
        verify(sol, rtol=0.0)
    values = {k: v for k, v in sol.values.items() if k != "M_w"}
    with pytest.raises(servodae.ModelError, match="no control.*M_w"):
        verify(Solution(sol.t, values, sol.problem, sol.formulation, sol.method))
    with pytest.raises(servodae.ParameterError, match="quintic interpolation needs at least 6 time points.*smaller dt"):
        short = servodae.solve(servodae.models.planar(), "be-redundant", 0.1, t_end=0.3)
        verify(short, "quintic")
