"""Internal dynamics, a < n - a (seed Remark 6): the absorber crane.

The index-1 form (13) keeps the absorber ``y`` differential; servodae's
reference integrates it by Radau IIA on fine steps, from rest at ``t0``.
It is checked against an independent ``solve_ivp`` integration of the internal
ODE; the methods converge to it with their orders; unstable internal dynamics
(negative damping: non-minimum phase) are refused naming the mode.
"""

from __future__ import annotations

import numpy as np
import pytest

import servodae
from servodae.models.absorber import absorber_crane
from servodae.reference import InternalDynamicsReference

DTS = (0.04, 0.02, 0.01, 0.005)


@pytest.fixture(scope="module")
def crane():
    return absorber_crane()


def _slope(errs) -> float:
    return float(np.polyfit(np.log(DTS[: len(errs)]), np.log(errs), 1)[0])


def test_flat_form_keeps_the_absorber_differential(crane):
    dae = servodae.flat_form(crane)
    assert [s.name for s in dae.q] == ["y"] and dae.index == 1


def test_reference_equals_an_independent_scipy_integration(crane):
    t = np.linspace(0.0, 4.0, 11)
    ours = InternalDynamicsReference(crane)(t)
    other = InternalDynamicsReference(crane)
    other.method, other.rtol, other.atol = "scipy", 1e-9, 1e-11
    theirs = other(t)
    for name in ("F_t", "M_w", "y", "y_dot", "s", "l"):
        assert np.max(np.abs(ours[name] - theirs[name])) <= 1e-7 * (1 + np.max(np.abs(theirs[name]))), name


def test_start_at_rest_and_given_internal_state(crane):
    sol = servodae.solve(crane, "flat", dt=0.01)
    assert sol["y"][0] == pytest.approx(0.0, abs=1e-14) and sol["y_dot"][0] == pytest.approx(0.0, abs=1e-14)
    assert abs(sol["F_t"][0]) < 1e-9 and sol["M_w"][0] == pytest.approx(-98.1, abs=1e-9)
    moved = servodae.solve(crane, "flat", dt=0.01, initial={"y": 0.01})
    assert moved["y"][0] == pytest.approx(0.01) and abs(moved["F_t"][0]) > 1.0  # the spring pulls the trolley
    with pytest.raises(servodae.ModelError, match="not internal states"):
        InternalDynamicsReference(crane, {"s": 1.0}).rest_state()


@pytest.mark.parametrize("method, order", [("be-index1", 1.0), ("be-redundant", 1.0), ("radau", 2.0)])
def test_methods_converge_to_the_reference(crane, method, order):
    errs = [servodae.solve(crane, method, dt=dt).errors()["F_t"] for dt in DTS]
    assert _slope(errs) == pytest.approx(order, abs=0.25), errs


def test_radau_on_the_index1_form_is_high_order(crane):
    errs = [servodae.solve(crane, "radau-index1", dt=dt).errors()["F_t"] for dt in DTS[:3]]
    assert _slope(errs) > 4.0, errs


def test_non_minimum_phase_is_not_stepped_from_t0():
    """Unstable internal dynamics (negative damping): stepping from t0 is
    refused naming the mode; solve discretizes the method over the extended
    horizon of the stable inverse instead (servodae.stable_stepping)."""
    unstable = absorber_crane(c_a=-20.0)
    ref = servodae.reference.exact_reference(unstable)
    with pytest.raises(servodae.ModelError, match=r"unstable \(non-minimum phase\): eigenvalue 2\+6j .*mode \(y: .*y_dot: 1\)"):
        ref.start(servodae.formulations.formulation(unstable, "redundant"), 0.0)
    sol = servodae.solve(unstable, "be-redundant", dt=0.01)
    assert sol.maneuver == (0.0, 4.0) and sol.t[0] < 0.0


def test_analyze_reports_the_internal_dynamics_and_their_stability(crane):
    text = servodae.analyze(crane)
    assert "internal dynamics (Remark 6, a = 2 < n - a = 3): y, y_dot" in text
    assert "stable along the reference (minimum phase): largest real part of the eigenvalues -2 1/s" in text
    assert "unstable (non-minimum phase)" in servodae.analyze(absorber_crane(c_a=-20.0))


def test_an_equidistant_grid_is_integrated_in_one_call_with_the_same_values(crane):
    """A solution's grid goes through one compiled call; any other grid one
    call per interval: the two agree to round-off at the common times."""
    t = np.linspace(0.0, 4.0, 41)
    uneven = t.copy()
    uneven[7] += 0.013
    _, Y, _ = InternalDynamicsReference(crane).solve(t)
    _, Yu, _ = InternalDynamicsReference(crane).solve(uneven)
    keep = np.arange(t.size) != 7
    assert np.max(np.abs(Y[keep] - Yu[keep])) <= 1e-12 * np.max(np.abs(Y))


def test_a_grid_asked_for_again_is_not_integrated_again(crane, monkeypatch):
    t = np.linspace(0.0, 4.0, 23)
    first = InternalDynamicsReference(crane)(t)
    monkeypatch.setattr(InternalDynamicsReference, "_radau", lambda self, t, y0: 1 / 0)
    again = InternalDynamicsReference(crane)(t)
    assert all(np.array_equal(first[k], again[k]) for k in first)
    again["F_t"][:] = 0.0  # the caller's copy: the kept one stays
    assert np.array_equal(InternalDynamicsReference(crane)(t)["F_t"], first["F_t"])
    with pytest.raises(ZeroDivisionError):  # another grid, another parameter set: integrated
        InternalDynamicsReference(crane)(t[:-1])
    with pytest.raises(ZeroDivisionError):
        InternalDynamicsReference(crane.with_params(m=1.1 * crane.params[servodae.symbol("m")]))(t)


def test_internal_dynamics_with_a_coordinate_map_start_in_every_form():
    """The absorber crane with minimal coordinates (s, l, y, phi): the
    coordinate map needs y'' at the start, which the index-1 form keeps
    differential (KeyError: y_ddot before); the minimal form then gives the
    redundant form's controls."""
    import copy

    import sympy as sp

    from servodae import symbol as S
    from servodae.models.absorber import absorber_crane

    crane = absorber_crane()
    s, l, y, phi = (S(n) for n in "s l y phi".split())
    mapped = copy.copy(crane)
    mapped._drop_caches()
    mapped.minimal = ([s, l, y, phi], sp.Matrix([s, l, y, s + l * sp.sin(phi), -l * sp.cos(phi)]))
    mapped.initial_guess = {**crane.initial_guess, phi: 0.0}
    red = servodae.solve(mapped, "be-redundant", dt=0.05)
    coarse, fine = (servodae.solve(mapped, "be-minimal", dt=dt).errors() for dt in (0.05, 0.025))
    for n in ("F_t", "M_w"):
        # backward Euler on (21), order 1 against the integrated index-1 form, as on (25)
        assert 1.6 < coarse[n] / fine[n] < 2.4, (n, coarse[n], fine[n])
        assert coarse[n] < 3 * red.errors()[n]
    assert red["F_t"][0] == pytest.approx(servodae.solve(crane, "be-redundant", dt=0.05)["F_t"][0], rel=1e-12)
