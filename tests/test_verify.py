"""Round trip: computed controls fed into a forward simulation (seed eqs. (1a), (15), (22a)-(22c)).

The flat controls must keep the load on its path to within 1e-6 m, backward
Euler controls within a deviation that shrinks like dt, and wrong controls
must be seen to be wrong.
"""

from __future__ import annotations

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


def test_unknown_method():
    sol = _flat(servodae.models.planar())
    with pytest.raises(ValueError, match="unknown method 'spline'"):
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
