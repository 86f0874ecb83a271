"""The differentiation index from the derivative array (Remark 2,
Proposition 1, Sect. 3.3): computed, not looked up."""

from __future__ import annotations

import pytest

import servodae
from servodae import derivative, symbol
from servodae.analysis import differentiation_index, realization


FORMS = [
    ("index5", servodae.index5_form, 5),
    ("extended", servodae.extended_form, 3),
    ("redundant", servodae.redundant_form, 3),
    ("hessenberg", servodae.hessenberg_form, 3),
]


@pytest.mark.parametrize("crane_name", ["planar", "rotary"])
@pytest.mark.parametrize(("form", "build", "expected"), FORMS, ids=[f[0] for f in FORMS])
def test_index_of_redundant_forms(crane_name, form, build, expected, request):
    """(2a)-(2c) has index 5 (Remark 2), the minimally extended forms index 3 (Prop. 1)."""
    crane = request.getfixturevalue(crane_name)
    dae = build(crane)
    assert differentiation_index(dae) == expected == dae.index


@pytest.mark.parametrize("crane_name", ["planar", "rotary"])
def test_index_of_flat_form(crane_name, request):
    """(13a)-(13d) is purely algebraic with a regular Jacobian: index 1."""
    dae = servodae.formulation(request.getfixturevalue(crane_name), "flat").dae
    assert differentiation_index(dae) == 1


def test_index_of_problems_and_minimal_forms(planar, rotary):
    assert differentiation_index(planar) == 5  # a problem means its unreduced form
    servo = planar.to_minimal()
    assert differentiation_index(servo) == 5  # (23a)-(23b)
    assert differentiation_index(servodae.minimal_form(servo, split=planar.minimal_split)) == 3
    rservo = rotary.to_minimal()
    assert differentiation_index(servodae.minimal_form(rservo, split=rotary.minimal_split)) == 3


def test_index_is_computed_not_declared(planar):
    """A DAE that declares a wrong index still gets the right one."""
    dae = servodae.index5_form(planar).replace(index=1)
    assert differentiation_index(dae) == 5


def test_index_ode_and_fully_actuated():
    """An ODE has index 0; a fully actuated servo problem (orthogonal
    realization, B = S) has index 3 like a holonomic constraint."""
    q = symbol("q")
    u = symbol("u")
    ode = servodae.DAE("ode", (q,), (), [servodae.Equation("(o)", derivative(q, 2) + q)], 2)
    assert differentiation_index(ode) == 0
    th, s = symbol("theta"), symbol("s")
    T = (derivative(th) ** 2 + derivative(s) ** 2) / 2
    servo = servodae.ServoProblem.from_energies(
        [th, s], T, outputs=[th + s], controls=[u], generalized_forces=[u, u], params={}
    )
    assert realization(servo).kind == "orthogonal"
    assert differentiation_index(servo) == 3


def test_index_too_high_is_reported(planar):
    with pytest.raises(servodae.ModelError, match="max_index"):
        differentiation_index(servodae.index5_form(planar), max_index=4)
