"""Minimal extension (Sects. 3-4): the mechanism on a pendulum (Sect. 3.1),
the crane forms, the commutative diagram of Fig. 1, bad splits."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import sympy as sp

import servodae
from servodae import DAE, Equation, SplitError, derivative, symbol
from servodae.analysis import differentiation_index

x, y, lam = symbol("x"), symbol("y"), symbol("lambda")
m, g, L = symbol("m"), symbol("g"), symbol("L")


def pendulum(guess) -> DAE:
    """Sect. 3.1 for a pendulum in Cartesian coordinates:
    M q'' = f - G^T lambda, g(q) = (x^2 + y^2 - L^2)/2 = 0, index 3."""
    problem = SimpleNamespace(params={m: 2.0, g: 9.81, L: 1.0}, reference=None, initial_guess=guess, gamma=())
    eqs = [
        Equation("(M)", m * derivative(x, 2) + x * lam, "x"),
        Equation("(M)", m * derivative(y, 2) + m * g + y * lam, "y"),
        Equation("(g)", (x**2 + y**2 - L**2) / 2, "g"),
    ]
    return DAE("pendulum", (x, y), (lam,), eqs, 3, roles={lam: "multiplier"}, problem=problem)


def extend_pendulum(dae, **kw) -> DAE:
    return servodae.extend(dae, ["(g)"], name="pendulum, minimally extended", index=1, labels=("(g')", "(g'')"), **kw)


def test_pendulum_is_index_3():
    assert differentiation_index(pendulum({x: 0.6, y: -0.8})) == 3


@pytest.mark.parametrize(
    ("guess", "dependent", "free"),
    [({x: 0.6, y: -0.8}, y, x), ({x: 0.95, y: -0.3}, x, y)],
    ids=["near the bottom: y", "near horizontal: x"],
)
def test_pendulum_minimal_extension(guess, dependent, free):
    """Remark 1: pivoting picks the coordinate with the larger entry of G = (x, y);
    it becomes algebraic with dummies for its velocity and acceleration; index 1."""
    ext = extend_pendulum(pendulum(guess))
    hat, tilde = symbol(f"{dependent.name}_hat"), symbol(f"{dependent.name}_tilde")
    assert ext.q == (free,)
    assert ext.z[:3] == (dependent, hat, tilde)
    assert ext.dummies == {hat: derivative(dependent), tilde: derivative(dependent, 2)}
    assert ext.added == ("(g')", "(g'')")
    assert len(ext.equations) == 5
    # the dummies replace the derivatives everywhere
    used = set().union(*(e.expr.free_symbols for e in ext.equations))
    assert not used & {derivative(dependent), derivative(dependent, 2)}
    # G Q [q1'; q2_hat] = 0, the velocity-level constraint of Sect. 3.1
    vel = ext.block("(g')")[0]
    assert sp.expand(vel - (free * derivative(free) + dependent * hat)) == 0
    assert differentiation_index(ext) == 1 == ext.index


def test_pendulum_given_split_and_singular_split():
    dae = pendulum({x: 0.0, y: -1.0})
    assert extend_pendulum(dae, split=[y]).q == (x,)
    with pytest.raises(SplitError, match="singular"):
        extend_pendulum(dae, split=[x])  # dg/dx = x = 0 at the hanging position
    with pytest.raises(SplitError):
        extend_pendulum(dae, split=[x, y])  # one constraint, one coordinate to split off


# --- crane forms ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["planar", "rotary"])
def test_crane_forms_structure(name, request):
    crane = request.getfixturevalue(name)
    a, n, mm = crane.a, crane.n, crane.m
    d5 = servodae.index5_form(crane)
    assert (len(d5.q), len(d5.z), d5.index) == (n, a + mm, 5)
    d4 = servodae.extended_form(crane)
    hats = {symbol(s.name + "_hat") for s in crane.x} | {symbol(s.name + "_tilde") for s in crane.x}
    assert set(d4.dummies) == hats
    assert d4.q == crane.p and d4.index == 3 and d4.added == ("(4d)", "(4e)")
    d25 = servodae.redundant_form(crane)
    assert d25.q == crane.p and set(d25.z) == set(crane.u) | set(crane.lam)
    assert sorted({e.label for e in d25.equations}) == ["(25a)", "(25b)", "(25c)"]
    d13 = servodae.formulation(crane, "flat").dae
    assert d13.purely_algebraic and len(d13.equations) == 4 * a  # Sect. 3.3.1: 4a equations
    assert set(d13.dummies) == {symbol(s.name + suf) for s in crane.p for suf in ("_hat", "_tilde")}


def test_minimal_split_by_pivoting(planar):
    """Without a given split the pivoting finds a nonsingular D2 phi2 (16)."""
    servo = planar.to_minimal()
    dae = servodae.minimal_form(servo)
    mu2 = [s for s in servo.mu if s not in dae.q]
    D2 = servo.S[:, [servo.mu.index(s) for s in mu2]]
    pt = {s: planar.initial_guess.get(s, 0.0) for s in servo.mu}
    pt.update(planar.params)
    assert abs(float(D2.det().xreplace(pt))) > 1e-3
    assert len(dae.equations) == servo.nf + 3 * servo.a  # f + 3a equations (21a)-(21e)


def test_singular_minimal_split(planar):
    """mu2 = (s, phi): D2 phi2 = [[1, l cos phi], [0, l sin phi]] is singular at phi = 0."""
    servo = planar.to_minimal()
    with pytest.raises(SplitError, match=r"\(16\)"):
        servodae.minimal_form(servo, split=[symbol("s"), symbol("phi")])


# --- Fig. 1: minimal extension and minimal coordinates commute ---------------------------------


def _equations(dae) -> dict:
    return {(e.label, e.row): e.expr for e in dae.equations}


@pytest.mark.parametrize("name", ["planar", "rotary"])
def test_fig1_commutes(name, request):
    """(23) -> minimal extension equals (4) -> coordinate map (15), equation by equation."""
    crane = request.getfixturevalue(name)
    via_minimal = servodae.minimal_form(crane.to_minimal(), split=crane.minimal_split)
    via_extended = servodae.minimal_form_from_extended(crane, split=crane.minimal_split)
    assert via_minimal.q == via_extended.q and via_minimal.z == via_extended.z
    assert set(via_minimal.dummies.items()) == set(via_extended.dummies.items())
    A, B = _equations(via_minimal), _equations(via_extended)
    assert set(A) == set(B)
    assert len(A) == crane.to_minimal().nf + 3 * crane.a
    free = set().union(*(e.free_symbols for e in list(A.values()) + list(B.values()))) - set(crane.params)
    rng = np.random.default_rng(0)
    for _ in range(3):
        pt = dict(crane.params)
        pt.update({s: rng.uniform(0.2, 1.2) for s in free})
        for key in A:
            a, b = float(A[key].xreplace(pt)), float(B[key].xreplace(pt))
            assert a == pytest.approx(b, rel=1e-9, abs=1e-9 * (1 + abs(a))), key
    if name == "planar":
        assert all(sp.simplify(A[k] - B[k]) == 0 for k in A)


def test_second_extension_keeps_internal_dynamics_when_a_lt_n_minus_a():
    """Remark 6: a sprung mass w riding on the trolley is a crane coordinate
    that no servo constraint fixes; the index-1 form keeps it differential."""
    from servodae import CraneProblem, derivative as d, flat_form, symbol

    s, l, w, x, z = (symbol(n) for n in "s l w x z".split())
    m_t, m_w, k, m, J, r, g = (symbol(n) for n in "m_t m_w k m J r g".split())
    T = (m_t * d(s) ** 2 + m_w * d(w) ** 2 + J / r**2 * d(l) ** 2 + m * (d(x) ** 2 + d(z) ** 2)) / 2
    V = m * g * z + k * (w - s) ** 2 / 2
    crane = CraneProblem.from_energies(
        [s, l, w], [x, z], T, V,
        constraints=[((x - s) ** 2 + z**2 - l**2) / 2],
        controls=["F_t", "M_w"], generalized_forces=["F_t", "M_w / r", 0],
        params=dict(m_t=10.0, m_w=5.0, k=100.0, m=100.0, J=0.1, r=0.1, g=9.81),
        reference=servodae.rest_to_rest([0, -4], [5, -1], 0.0, 3.0),
        initial_guess={"s": 0.0, "l": 4.0, "w": 0.0, "x": 0.0, "z": -4.0},
    )
    dae = flat_form(crane)
    assert dae.index == 1
    assert dae.q == (w,)  # pivoting on H_bar picks s and l; w keeps its dynamics
    assert not dae.purely_algebraic
    dyn = [e.expr for e in dae.equations if e.row == "w"]
    assert len(dyn) == 1
    assert sp.expand(dyn[0] - (m_w * d(w, 2) + k * (w - s))) == 0
