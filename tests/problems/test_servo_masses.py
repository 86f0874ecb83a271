"""Masses of servo problems are checked as a crane's are (issue 22, item 5):
a mass matrix that is not positive definite at the start is refused, in
one line naming the block, its eigenvalue, the coordinate and the
parameters, for the catalogue chain, a ``from_mechanics`` model and
``with_params`` copies; the check is the one the cranes run."""

from __future__ import annotations

import pytest
import sympy as sp
from sympy.physics.mechanics import LagrangesMethod, Lagrangian, Particle, Point, ReferenceFrame, dynamicsymbols

import servodae
from servodae import ParameterError, from_mechanics
from servodae.models import get


@pytest.mark.parametrize(
    "masses, eigenvalue, along",
    [((-1.0, 1.5), "-1", "x1"), ((0.0, 0.0), "0", "x1"), ((1.0, -2.0), "-2", "x2")],
)
def test_chain_with_a_nonpositive_mass_is_refused(masses, eigenvalue, along):
    with pytest.raises(ParameterError) as exc:
        get("chain2", masses=masses)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(f"mass matrix M of 'chain2' is not positive definite at the initial guess (eigenvalue {eigenvalue}, along {along})")
    assert f"m1 = {masses[0]:g}, m2 = {masses[1]:g}" in msg and "give positive values" in msg


def test_with_params_refuses_a_negative_mass():
    chain = get("chain2")
    with pytest.raises(ParameterError, match=r"mass matrix M of 'chain2' .*eigenvalue -1, along x1.*\(m1 = -1, m2 = 1.5\)"):
        chain.with_params(m1=-1.0)
    assert chain.with_params(m1=2.0).params[servodae.symbol("m1")] == 2.0


def test_a_positive_chain_still_solves():
    """The closed form F = (m1 m2 / k) y'''' + (m1 + m2) y'' with other masses."""
    chain = get("chain2", masses=(0.5, 3.0))
    sol = servodae.solve(chain, "flat", dt=0.05)
    j = chain.reference.jets(sol.t, 4)
    F = 0.5 * 3.0 / 4.0 * j[:, 4] + 3.5 * j[:, 2]
    assert abs(sol["F"] - F).max() < 1e-9 * abs(F).max()


def _two_particles(m1_value, m2_value):
    x1, x2, F = dynamicsymbols("x1 x2 F")
    m1, m2, k = sp.symbols("m1 m2 k")
    N, O = ReferenceFrame("N"), Point("O")
    O.set_vel(N, 0)
    P1, P2 = O.locatenew("P1", x1 * N.x), O.locatenew("P2", x2 * N.x)
    P1.set_vel(N, x1.diff() * N.x)
    P2.set_vel(N, x2.diff() * N.x)
    a, b = Particle("a", P1, m1), Particle("b", P2, m2)
    a.potential_energy = k * (x2 - x1) ** 2 / 2
    lm = LagrangesMethod(Lagrangian(N, a, b), [x1, x2], forcelist=[(P1, F * N.x)], frame=N)
    lm.form_lagranges_equations()
    return from_mechanics(
        lm, outputs=[x2], params=dict(m1=m1_value, m2=m2_value, k=4.0),
        reference=servodae.rest_to_rest([0.0], [1.0], 0.0, 5.0), initial_guess={x1: 0.0, x2: 0.0}, name="pair",
    )


def test_from_mechanics_servo_model_checks_its_masses():
    assert _two_particles(1.0, 1.5).M == sp.diag(servodae.symbol("m1"), servodae.symbol("m2"))
    with pytest.raises(ParameterError, match=r"mass matrix M of 'pair' is not positive definite .*eigenvalue -1, along x1"):
        _two_particles(-1.0, 1.5)
    with pytest.raises(ParameterError, match=r"mass matrix M of 'pair' .*eigenvalue 0"):
        _two_particles(0.0, 0.0)


def test_a_configuration_dependent_mass_matrix_is_checked_where_the_guess_is():
    """M = diag(1 + m x1, 1): positive definite at the guess x1 = 0 for any m,
    refused at a guess x1 = -2 for m = 1 (1 - 2 < 0) -- the guess is the start."""
    x1, x2, F, m = map(servodae.symbol, "x1 x2 F m".split())
    kw = dict(reference=servodae.rest_to_rest([0.0], [1.0], 0.0, 3.0), params={"m": 1.0}, name="varying")
    M = sp.diag(1 + m * x1, 1)
    servodae.ServoProblem([x1, x2], M, sp.zeros(2, 1), sp.Matrix([[1, 0]]), sp.Matrix([x2]), [F], initial_guess={"x1": 0.0, "x2": 0.0}, **kw)
    with pytest.raises(ParameterError, match=r"eigenvalue -1, along x1"):
        servodae.ServoProblem([x1, x2], M, sp.zeros(2, 1), sp.Matrix([[1, 0]]), sp.Matrix([x2]), [F], initial_guess={"x1": -2.0, "x2": 0.0}, **kw)


def test_crane_check_is_the_same_check():
    """The crane's message comes from the same place, with its block's name."""
    with pytest.raises(ParameterError, match=r"^mass matrix M1 of 'planar' is not positive definite at the initial guess \(eigenvalue -10, along s\)"):
        get("planar", m_t=-10.0)
    with pytest.raises(ParameterError, match=r"^mass matrix M2 of 'planar' .*along x"):
        get("planar", m=-100.0)
