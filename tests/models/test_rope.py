"""The n-segment rope crane (models/rope.py): the seed's planar crane at
n = 1, the double-pendulum crane at n = 2, and the forward check of the
exact inverse by dummy derivatives for n = 3 (index 9), which the repeated
minimal extension does not reach."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import servodae
from servodae.models.rope import rope
from servodae.reductions.dummy import offsets, structure
from servodae.studies.dummy import dummy_inverse, dummy_solution
from servodae.symbolic import symbol


def _close(a, b, rtol=1e-9):
    """Equal to round-off relative to the size of the signal."""
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b))) <= rtol * max(float(np.max(np.abs(b))), 1.0)


def _at_random_points(exprs_a, exprs_b, symbols, count=3):
    rng = np.random.default_rng(7)
    for _ in range(count):
        pt = {s: float(rng.uniform(0.2, 1.2)) for s in symbols}
        a = np.array(sp.Matrix(exprs_a).xreplace(pt).evalf(), dtype=float)
        b = np.array(sp.Matrix(exprs_b).xreplace(pt).evalf(), dtype=float)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_index_is_two_n_plus_three(n):
    """Structural analysis of the Cartesian form: the load path is
    differentiated 2n + 2 times, the controls are not (index 2n + 3)."""
    st = structure(rope(n))
    sigma, c, d, T = offsets(st)
    path = [i for i, e in enumerate(st.equations) if e.label == "(path)"]
    controls = [j for j, v in enumerate(st.variables) if st.roles.get(v) == "control"]
    assert set(c[path]) == {2 * n + 2}
    assert set(d[controls]) == {0}
    assert int(d.sum() - c.sum()) == 0  # flat: no internal dynamics


def test_rope1_is_the_planar_crane_in_minimal_coordinates():
    """Same (1a)-(1b) as planar().to_minimal() (phi1 for phi) at random points."""
    r1 = rope(1)
    pm = servodae.models.planar().to_minimal()
    ren = {symbol("phi"): symbol("phi1"), symbol("phi_dot"): symbol("phi1_dot"), symbol("phi_ddot"): symbol("phi1_ddot")}
    syms = sorted(r1.M.free_symbols | r1.forcing.free_symbols | r1.outputs.free_symbols, key=str)
    _at_random_points(list(r1.M) + list(r1.forcing) + list(r1.outputs),
                      [e.xreplace(ren) for e in list(pm.M) + list(pm.forcing) + list(pm.outputs)], syms)


def test_rope1_exact_inverse_equals_the_planar_cranes_controls():
    """The dummy-derivative exact inverse of rope(1) on the seed's maneuver
    (28)-(29) equals the flat reference (13) of the planar crane."""
    r1 = rope(1, start=(0.0, -4.0), end=(5.0, -1.0), tf=3.0, profile="poly9")
    ref = servodae.solve(servodae.models.planar(), "flat", dt=0.05)
    got = dummy_inverse(r1, ref.t)
    for k in ("F_t", "M_w", "s", "l", "lambda"):
        assert _close(got[k if k != "lambda" else "lambda1"], ref[k]), k
    assert _close(got["x1"], ref["x"]) and _close(got["z1"], ref["z"])
    assert _close(np.sin(got["phi1"]), (ref["x"] - ref["s"]) / ref["l"])


@pytest.mark.slow  # 24 s on an empty cache (the double pendulum's and rope2's minimal extensions); rope1 against the planar crane stays in the suite
def test_rope2_is_the_double_pendulum_crane():
    """With L = 1 and a 20 kg hook, rope(2) is the double-pendulum crane: the
    same model at random points, and the same controls and angles from the
    dummy derivatives as from three rounds of minimal extension."""
    r2 = rope(2, start=(0.0, -4.0), end=(3.0, -2.0), L=1.0, m1=20.0)
    dp = servodae.models.double_pendulum_crane()
    ren = {symbol("L2"): symbol("L"), symbol("m_h"): symbol("m1")}
    syms = sorted(r2.M.free_symbols | r2.forcing.free_symbols | r2.outputs.free_symbols, key=str)
    _at_random_points(list(r2.M) + list(r2.forcing) + list(r2.outputs),
                      [e.xreplace(ren) for e in list(dp.M) + list(dp.forcing) + list(dp.outputs)], syms)
    ref = servodae.solve(dp, "flat", dt=0.05)
    got = dummy_inverse(r2, ref.t)
    for k in ("F_t", "M_w", "s", "l", "phi1", "phi2", "phi1_dot", "phi2_dot"):
        assert _close(got[k], ref[k]), k


def test_forward_simulation_of_rope3_follows_the_load_path():
    """Round trip at index 9: the controls of the dummy-derivative inverse,
    interpolated (quintic) and fed to (1a) in the angles, keep the load on
    its path to well below a micrometre."""
    sol = dummy_solution(rope(3), dt=0.05)
    check = servodae.verify(sol)
    assert check.max_deviation < 1e-6
    # at rest at both ends: the winch holds the whole weight, the trolley force vanishes
    g, masses = 9.81, 100.0 + 2 * 20.0
    assert sol["M_w"][0] == pytest.approx(-masses * g * 0.1, rel=1e-12)
    assert abs(sol["F_t"][-1]) < 1e-8


def _heavy_chain_error(n: int, Lc=2.0, g=9.81, A=1e-3, tf=4.0) -> float:
    """Largest trolley deviation, relative to the load's displacement ``A``,
    of the uniform n-segment rope (equal masses, segments ``Lc / n``, load
    moved by ``A`` horizontally: linear to ``A^2``) from the heavy chain of
    Petit and Rouchon (2001), ``x(z, t) = 1/(2 pi) int y(t + 2 sqrt(z/g) sin th) dth``
    at the suspension ``z = Lc`` (``y`` the free end's path; the wave
    equation ``x_tt = (g z x_z)_z`` of the linearized chain)."""
    masses = dict(masses=[1.0] * (n - 1), L=Lc / n) if n > 1 else {}
    prob = rope(n, start=(0.0, -Lc), end=(A, -Lc), tf=tf, rest_order=10, m=1.0, m_t=1.0, **masses)
    t = np.linspace(0.0, tf, 201)
    s = dummy_inverse(prob, t)["s"]
    theta = np.linspace(-np.pi, np.pi, 401)[:-1]  # periodic: the trapezoidal rule is spectrally accurate
    shifted = np.clip(t[:, None] + 2 * np.sqrt(Lc / g) * np.sin(theta)[None, :], 0.0, tf)  # at rest outside [0, tf]
    y = prob.reference.evaluate(shifted.ravel(), 0)[0][0].reshape(shifted.shape)
    return float(np.max(np.abs(s - y.mean(axis=1)))) / A


def test_uniform_rope_converges_to_the_heavy_chain_at_order_one_over_n():
    """The lumped masses carry the tension of the segment's upper end: an
    error of order 1/n in the trolley's motion (measured n e(n) = 0.061,
    0.055, 0.053, 0.051 for n = 2, 3, 4, 6: the order between 3 and 4 is 1.15)."""
    e3, e4 = _heavy_chain_error(3), _heavy_chain_error(4)
    order = np.log(e3 / e4) / np.log(4 / 3)
    assert 0.9 < order < 1.4
    assert 0.045 < 4 * e4 < 0.07


def test_a_rope_of_three_segments_solves_through_solve():
    """Index 9: servodae.solve(rope(3), "flat") takes the form of dummy
    derivatives (the repeated minimal extension does not finish there), the
    same numbers as the form solved directly, and its controls drive the
    load along its path."""
    prob = rope(3)
    sol = servodae.solve(prob, "flat", dt=0.05)
    direct = dummy_inverse(prob, sol.t)
    for n in ("F_t", "M_w", "s", "l"):  # to Newton's tolerance: the two start Newton differently
        np.testing.assert_allclose(sol[n], direct[n], rtol=0, atol=1e-10 * np.max(np.abs(direct[n])))
    assert servodae.verify(sol).max_deviation < 1e-6  # the controls interpolated between points 0.05 s apart (8e-12 m at dt = 0.01)
    assert sol["M_w"][0] == pytest.approx(-prob.params[servodae.symbol("r")] * 9.81 * (100.0 + 2 * 20.0), rel=1e-9)
