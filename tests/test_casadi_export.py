"""servodae.casadi: the reduced forms and the exact inverse as CasADi functions.

The exported residual must vanish at servodae's exact solution for every
reduced form, its Jacobian must match finite differences and servodae's
compiled kernels, and the exported exact inverse must equal servodae's flat
solution -- on the seed's cranes and on chains of masses (servo problems in
minimal coordinates).
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

ca = pytest.importorskip("casadi", reason="CasADi is not installed (pip install 'servodae[casadi]')")

import servodae
import servodae.casadi as sc
from servodae import DAE, Equation, derivative, symbol
from servodae.models.chain import chain
from servodae.reference import FlatReference


def _y_yp(ex, state: dict):
    """Step unknowns and their derivatives of the exported form from a consistent state."""
    dae = ex.dae
    y = np.array([state[dae.meaning(s)] for s in dae.variables])
    yp = np.array([state[derivative(s)] for s in dae.q] + [state[derivative(s, 2)] for s in dae.q])
    return y, yp


@pytest.fixture(scope="module")
def planar_flat(planar):
    return sc.export(planar, "flat")


@pytest.mark.parametrize("form", ["flat", "redundant", "minimal", "projection", "index5", "extended", "hessenberg", "minimal-index5"])
def test_residual_vanishes_at_the_exact_solution(planar, form):
    ex = sc.export(planar, form)
    ref = FlatReference(planar)
    for t in (0.7, 1.6, 2.4):  # in motion: every term of the equations is at work
        state = ref.state(t)
        y, yp = _y_yp(ex, state)
        gam = ex.jets([t])[0]
        r = ex.residual(y, yp, gam, ex.params).full().ravel()
        scale = 1.0 + np.max(np.abs(y))
        assert r.shape == (len(ex.equation_names),)
        assert np.max(np.abs(r)) < 1e-12 * scale, (form, t, dict(zip(ex.equation_names, r)))


def test_residual_is_not_zero_off_the_solution(planar):
    """The check above can fail: a perturbed state violates the equations."""
    ex = sc.export(planar, "redundant")
    state = FlatReference(planar).state(1.6)
    y, yp = _y_yp(ex, state)
    y[ex.y_names.index("l")] += 1e-3
    r = ex.residual(y, yp, ex.jets([1.6])[0], ex.params).full().ravel()
    assert np.max(np.abs(r)) > 1e-4


@pytest.mark.parametrize("model, form", [("rotary", "redundant"), ("planar", "minimal"), ("chain", "minimal")])
def test_jacobian_matches_finite_differences(request, model, form):
    problem = chain(2) if model == "chain" else request.getfixturevalue(model)
    ex = sc.export(problem, form)
    rng = np.random.default_rng(5)
    y = rng.uniform(0.5, 1.5, len(ex.y_names))
    yp = rng.uniform(-1, 1, len(ex.yp_names))
    gam = ex.jets([1.3])[0]
    Jy, Jyp = (m.full() for m in ex.jacobian(y, yp, gam, ex.params))
    h = 1e-6

    def F(yy, pp):
        return ex.residual(yy, pp, gam, ex.params).full().ravel()

    fd_y = np.array([(F(y + h * e, yp) - F(y - h * e, yp)) / (2 * h) for e in np.eye(y.size)]).T
    fd_yp = np.array([(F(y, yp + h * e) - F(y, yp - h * e)) / (2 * h) for e in np.eye(yp.size)]).T
    scale = 1.0 + np.max(np.abs(Jy))
    assert np.max(np.abs(Jy - fd_y)) < 1e-6 * scale
    assert np.max(np.abs(Jyp - fd_yp)) < 1e-6 * scale
    assert np.count_nonzero(Jyp) > 0


def test_jacobian_equals_the_compiled_kernels(planar):
    """Two backends from one derivation: CasADi's AD against servodae's Numba kernels."""
    ex = sc.export(planar, "redundant")
    form = servodae.formulation(planar, "redundant")
    assert form.variable_names == ex.y_names
    rng = np.random.default_rng(7)
    y, yp = rng.uniform(0.5, 1.5, form.n), rng.uniform(-1, 1, 2 * form.nq)
    gam = form.jets([0.9])[0]
    r, Jy, Jyp = np.empty(form.n), np.zeros((form.n, form.n)), np.zeros((form.n, 2 * form.nq))
    form.kernels.module._resjac(y, yp, gam, form.params, r, Jy, Jyp)
    cr = ex.residual(y, yp, gam, ex.params).full().ravel()
    cJy, cJyp = (m.full() for m in ex.jacobian(y, yp, gam, ex.params))
    np.testing.assert_allclose(cr, r, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(cJy, Jy, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(cJyp, Jyp, rtol=1e-12, atol=1e-10)


def _inverse_error(problem, ex) -> float:
    sol = servodae.solve(problem, "flat", dt=0.05)
    G = ex.jets(sol.t)
    fn = ex.inverse.map(len(sol.t))
    q, qd, qdd, u = (m.full() for m in fn(G.T, np.repeat(ex.params[:, None], len(sol.t), axis=1)))
    err = 0.0
    for rows, names in ((q, ex.coordinate_names), (u, ex.control_names), (qd, [n + "_dot" for n in ex.coordinate_names])):
        for i, n in enumerate(names):
            scale = 1.0 + np.max(np.abs(sol[n]))
            err = max(err, np.max(np.abs(rows[i] - sol[n])) / scale)
    return err


def test_exact_inverse_planar_equals_flat_solution(planar, planar_flat):
    ex = planar_flat
    assert ex.coordinate_names == ["s", "l"] and ex.control_names == ["F_t", "M_w"]
    assert _inverse_error(planar, ex) < 1e-10
    # the cable force lambda*l, from the problem's admissibility conditions
    sol = servodae.solve(planar, "flat", dt=0.5)
    c = np.array([ex.conditions(g, ex.params).full().ravel() for g in ex.jets(sol.t)])
    assert ex.condition_names == ["rope length l", "cable force lambda*l"]
    np.testing.assert_allclose(c[:, 0], sol["l"], rtol=1e-12)
    np.testing.assert_allclose(c[:, 1], sol["lambda"] * sol["l"], rtol=1e-10)


def test_exact_inverse_rotary_with_an_angle(rotary):
    """The slewing angle phi: cos/sin on the unit circle, recovered by atan2."""
    ex = sc.export(rotary, "flat")
    assert ex.coordinate_names == ["phi", "s", "l"]
    assert _inverse_error(rotary, ex) < 1e-10


def test_exact_inverse_of_a_chain():
    """A servo problem in minimal coordinates (two masses, index 5), not a crane."""
    prob = chain(2)
    ex = sc.export(prob, "flat")
    assert ex.control_names == ["F"]
    assert _inverse_error(prob, ex) < 1e-10


def test_exact_inverse_is_differentiable(planar_flat):
    """Embedded in an OCP, the inverse is differentiated by CasADi's AD."""
    ex = planar_flat
    g = ca.SX.sym("g", len(ex.gamma_names))
    _, _, _, u = ex.inverse(g, ex.params)
    J = ca.Function("J", [g], [ca.jacobian(u, g)])
    g0 = ex.jets([1.1])[0]
    h = 1e-6
    fd = np.array([(ex.inverse(g0 + h * e, ex.params)[3] - ex.inverse(g0 - h * e, ex.params)[3]).full().ravel() / (2 * h) for e in np.eye(g0.size)]).T
    np.testing.assert_allclose(J(g0).full(), fd, rtol=1e-5, atol=1e-4)


def test_form_with_internal_dynamics_has_no_inverse():
    from servodae.models.absorber import absorber_crane

    crane = absorber_crane()
    ex = sc.export(crane, "flat")
    assert ex.inverse is None and ex.conditions is None
    assert ex.dae.q and len(ex.yp_names) == 2 * len(ex.dae.q)


def test_dae_without_a_problem():
    """A pushed mass x'' = u, x = g(t) (index 3), written by hand."""
    x, u, g, g2 = symbol("x"), symbol("u"), symbol("g"), symbol("g2")
    c = symbol("c")
    dae = DAE("pushed mass", (x,), (u,), [Equation("(a)", derivative(x, 2) - c * u), Equation("(b)", x - g)], 3, roles={u: "control"}, inputs=(g, g2), params=(c,))
    ex = sc.export(None, dae)
    assert ex.y_names == ["x", "x_dot", "u"] and ex.gamma_names == ["g", "g2"] and ex.param_names == ["c"]
    r = ex.residual([0.5, 0.1, 2.0], [0.1, 4.0], [0.5, 0.0], [2.0]).full().ravel()
    np.testing.assert_allclose(r, [0.0, 0.0, 0.0], atol=1e-15)
    assert ex.inverse is None


def test_untranslatable_function_is_refused():
    x = sp.Symbol("x")
    with pytest.raises(servodae.ModelError, match="cannot translate"):
        sc.to_sx([sp.gamma(x)], {x: ca.SX.sym("x")})
    with pytest.raises(servodae.ModelError, match="has no value"):
        sc.to_sx([x + 1], {})


def test_readme_casadi_example_runs(tmp_path, planar):
    """The README's CasADi example prints the exact controls at t = 1 s."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", readme, flags=re.DOTALL) if "servodae.casadi" in b)
    res = subprocess.run([sys.executable, "-c", block], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    names, values = res.stdout.split("]", 1)
    assert names == "['F_t', 'M_w'"
    printed = np.array(values.strip(" []\n").split(), dtype=float)
    sol = servodae.solve(planar, "flat", dt=0.5)
    k = int(np.argmin(np.abs(sol.t - 1.0)))
    np.testing.assert_allclose(printed, [sol["F_t"][k], sol["M_w"][k]], rtol=1e-6)


def test_position_level_without_closed_form_is_refused():
    """Two masses whose output is x2 + x2^5: no closed-form inverse, a clear
    error naming the remedy (not a hang, not a wrong branch); the residual
    of the index-3 round still exports."""
    x1, x2, F = symbol("x1"), symbol("x2"), symbol("F")
    prob = servodae.ServoProblem.from_energies(
        [x1, x2], (derivative(x1) ** 2 + derivative(x2) ** 2) / 2, (x2 - x1) ** 2 / 2,
        outputs=[x2 + x2**5], controls=[F], generalized_forces=[F, 0],
        reference=servodae.rest_to_rest(0.0, 1.0, 0.0, 1.0), initial_guess={"x1": 0.0, "x2": 0.0}, name="quintic",
    )
    with pytest.raises(servodae.ModelError, match="rootfinder"):
        sc.export(prob, "flat")
    ex = sc.export(prob, "minimal")
    assert ex.inverse is None and len(ex.equation_names) == len(ex.y_names)


# -- issue 22 -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def through_pi():
    """A slewing maneuver through phi = pi at t = 10 s: from (-5, 1) to (-5, -1)."""
    crane = servodae.models.rotary(start=(-5.0, 1.0, -5.0), end=(-5.0, -1.0, -5.0))
    t = np.round(np.arange(0.0, 20.0 + 1e-9, 0.1), 12)
    return crane, sc.export(crane, "flat"), t, servodae.flat_solution(crane, t)


def test_inverse_is_continuous_through_phi_pi(through_pi):
    """The exported inverse jumped by 2 pi between t = 10 and 10.1 s, where
    phi passes pi (atan2's cut); it follows servodae's exact inverse (item 7)."""
    crane, ex, t, ref = through_pi
    assert ex.angle_names == ["phi"]
    q = np.array([ex.inverse(g, ex.params)[0].full().ravel() for g in ex.jets(t)])
    assert np.max(np.abs(np.diff(q[:, 0]))) < 0.01  # the bridge turns by 0.4 rad in 20 s
    np.testing.assert_allclose(q[:, 0], ref["phi"], rtol=0, atol=1e-12)
    assert ref["phi"][0] < np.pi < ref["phi"][-1]


def test_inverse_near_takes_the_turn_of_its_branch_argument(through_pi):
    crane, ex, t, ref = through_pi
    g = ex.jets([10.1])[0]
    for turns in (-2, 0, 1, 3):
        q_ref = np.array([ref["phi"][101] + 2 * np.pi * turns + 2.5, 0.0, 0.0])  # within pi of that turn
        q, _, _, u = (np.asarray(v.full()).ravel() for v in ex.inverse_near(g, ex.params, q_ref))
        assert q[0] == pytest.approx(ref["phi"][101] + 2 * np.pi * turns, abs=1e-12)
        assert q[1:] == pytest.approx([ref["s"][101], ref["l"][101]], abs=1e-12)
        np.testing.assert_allclose(u, [ref["M_b"][101], ref["F_t"][101], ref["M_w"][101]], rtol=0, atol=1e-10 * 98.1)


def test_inverse_along_the_path_equals_the_exact_inverse(through_pi):
    crane, ex, t, ref = through_pi
    q, qd, qdd, u = ex.along(t)
    assert q.shape == (t.size, 3) and u.shape == (t.size, 3)
    for i, n in enumerate(ex.coordinate_names):
        np.testing.assert_allclose(q[:, i], ref[n], rtol=0, atol=1e-10 * (1 + np.max(np.abs(ref[n]))))
    for i, n in enumerate(ex.control_names):
        np.testing.assert_allclose(u[:, i], ref[n], rtol=0, atol=1e-9 * np.max(np.abs(ref[n])))
    with pytest.raises(ValueError, match="increasing"):
        ex.along([1.0, 0.5])


def test_export_of_something_that_is_not_a_problem_is_a_clear_error():
    """``export(None, "flat")`` was an AttributeError (item 10)."""
    for bad, shown in ((None, "got None"), ("planar", "got str 'planar'")):
        with pytest.raises(servodae.ModelError, match="needs a servodae.CraneProblem or ServoProblem") as err:
            sc.export(bad, "flat")
        assert shown in str(err.value) and "servodae.models.planar()" in str(err.value)
