"""Servo problems in minimal coordinates (1a)-(1b) of any index: repeated
minimal extension, the exact inverse, time stepping on the index-3 form."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import servodae
from servodae.analysis import differentiation_index
from servodae.models.chain import chain
from servodae.reductions import servo_forms

DTS = (0.05, 0.025, 0.0125, 0.00625)


def _slope(dts, errs) -> float:
    return float(np.polyfit(np.log(dts), np.log(errs), 1)[0])


@pytest.mark.parametrize("n", [2, 3, 4])
def test_chain_index_is_2n_plus_1_and_every_round_has_its_true_index(n):
    forms = servo_forms(chain(n))
    assert [f.index for f in forms] == list(range(2 * n + 1, 0, -2))
    assert [len(f.q) for f in forms] == list(range(n, -1, -1))  # flat: nothing differential at the end
    assert forms[-1].purely_algebraic
    for f in forms if n < 4 else forms[-3:]:
        assert differentiation_index(f, max_index=2 * n + 2) == f.index, f.name


@pytest.mark.parametrize("m1, m2, k", [(1.0, 1.5, 4.0), (3.0, 0.2, 50.0), (0.5, 7.0, 0.3)])
def test_two_mass_chain_exact_inverse(m1, m2, k):
    """F = (m1 m2 / k) y'''' + (m1 + m2) y'' (Blajer; Altmann & Heiland)."""
    prob = chain(2, masses=(m1, m2), k=k)
    sol = servodae.solve(prob, "flat", dt=0.01)
    y = prob.reference.jets(sol.t, 4)
    F = m1 * m2 / k * y[:, 4] + (m1 + m2) * y[:, 2]
    assert np.max(np.abs(sol["F"] - F)) <= 1e-8 * np.max(np.abs(F))
    assert np.max(np.abs(sol["x1"] - (y[:, 0] + m2 / k * y[:, 2]))) <= 1e-10


def _chain_recursion(n, masses, k, t):
    """The exact inverse by hand: x_n = y, then each mass's equation of motion
    gives the position of its left neighbour, exactly differentiated (SymPy)."""
    tt = sp.Symbol("t")
    y = 126 * (tt / 5) ** 5 - 420 * (tt / 5) ** 6 + 540 * (tt / 5) ** 7 - 315 * (tt / 5) ** 8 + 70 * (tt / 5) ** 9  # (29), 0 -> 1 in 5 s
    x = {n: y}
    for j in range(n, 1, -1):
        right = x[j + 1] if j < n else x[j]
        x[j - 1] = x[j] + (masses[j - 1] * sp.diff(x[j], tt, 2) + k * (x[j] - right)) / k
    F = masses[0] * sp.diff(x[1], tt, 2) + k * (x[1] - x[2])
    return sp.lambdify(tt, F, "numpy")(t)


@pytest.mark.parametrize("n", [3, 4])
def test_longer_chains_exact_inverse_equals_the_recursion(n):
    masses, k = [1.0 + 0.5 * i for i in range(n)], 4.0
    sol = servodae.solve(chain(n, profile="poly9"), "flat", dt=0.01)
    want = _chain_recursion(n, masses, k, sol.t)
    assert np.max(np.abs(sol["F"] - want)) <= 1e-8 * np.max(np.abs(want))


def test_two_mass_chain_time_stepping_orders():
    prob = chain(2)
    for method, declared in (("be-minimal", 1.0), ("radau-minimal", 2.0), ("projection", 1.0)):
        errs = [servodae.solve(prob, method, dt=dt).errors()["F"] for dt in DTS]
        assert _slope(DTS, errs) == pytest.approx(declared, abs=0.25), (method, errs)


@pytest.mark.parametrize("n", [3, 4])
def test_longer_chains_backward_euler_order_one(n):
    """On the index-3 round, over the whole maneuver: the default reference is
    at rest to the order 2n, so the chain starts at rest."""
    prob = chain(n)
    errs = [servodae.solve(prob, "be-minimal", dt=dt).errors()["F"] for dt in DTS[:3]]
    assert _slope(DTS[:3], errs) == pytest.approx(1.0, abs=0.25), errs


def test_seed_profile_on_a_three_mass_chain_starts_with_a_force_jump():
    """poly9 is at rest to order 4 only: F(t0) != 0 for three masses, and
    backward Euler's first step carries an O(1) error in F (index 3), while it
    converges with order 1 after t0 + 1 s."""
    prob = chain(3, profile="poly9")
    errs = []
    for dt in DTS[:3]:
        sol = servodae.solve(prob, "be-minimal", dt=dt)
        assert abs(sol.reference()["F"][0]) > 1.0
        late = sol.t >= 1.0
        errs.append(np.max(np.abs(sol["F"][late] - sol.reference()["F"][late])))
    assert _slope(DTS[:3], errs) == pytest.approx(1.0, abs=0.25), errs


@pytest.mark.parametrize("name, dt", [("planar", 0.1), ("rotary", 1.0)])
def test_servo_problem_from_a_crane_solves_to_the_cranes_controls(name, dt):
    crane = servodae.models.get(name)
    servo = crane.to_minimal()
    for method in ("be-minimal", "flat"):
        a, b = servodae.solve(crane, method, dt=dt), servodae.solve(servo, method, dt=dt)
        for u in crane.u:
            scale = np.max(np.abs(a[u.name])) + 1.0
            assert np.max(np.abs(a[u.name] - b[u.name])) <= 1e-9 * scale, (method, u.name)
    assert [f.index for f in servo_forms(servo)] == [5, 3, 1]


def test_a_servo_problem_without_reference_is_refused():
    prob = chain(2).with_reference(None)
    with pytest.raises(servodae.ModelError, match="no reference"):
        servodae.solve(prob, "flat", dt=0.1)


def test_analyze_a_servo_problem():
    text = servodae.analyze(chain(3))
    assert "minimal extension in 3 round(s)" in text and "purely tangential realization" in text
    assert "(23a)-(23b): 7;" in text and "differentially flat" in text


def test_double_pendulum_crane_has_index_seven():
    """Hook and load on two ropes: relative degree 6, three rounds, flat.
    (Its exact inverse and forward check run in the report: the first solve
    compiles large kernels.)"""
    from servodae.models.double_pendulum import double_pendulum_crane

    forms = servo_forms(double_pendulum_crane())
    assert [f.index for f in forms] == [7, 5, 3, 1]
    assert [len(f.q) for f in forms] == [4, 2, 1, 0] and forms[-1].purely_algebraic
