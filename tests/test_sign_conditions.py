"""Sign conditions derived from the model (issue 12, item 3): the README's
crane without declared conditions cannot land on its mirror branch."""

import warnings

import numpy as np
import sympy as sp
import pytest

import servodae
from servodae import CraneProblem, symbol
from servodae import derivative as d
from servodae.models._common import cable_conditions
from servodae.problems.crane import NoConditionsWarning, rope_conditions

s, l, x, z = (symbol(n) for n in "s l x z".split())
m_t, m, J, r, g = (symbol(n) for n in "m_t m J r g".split())
F_t, M_w, lam = symbol("F_t"), symbol("M_w"), symbol("lambda")
KINETIC = (m_t * d(s) ** 2 + J / r**2 * d(l) ** 2 + m * (d(x) ** 2 + d(z) ** 2)) / 2


def readme_crane(l0=4.0, gravity=9.81, constraint=None, **kw):
    """The crane of the README's example, no conditions declared."""
    return CraneProblem.from_energies(
        [s, l], [x, z], kinetic=KINETIC, potential=m * g * z,
        constraints=[constraint if constraint is not None else ((x - s) ** 2 + z**2 - l**2) / 2],
        controls=[F_t, M_w], generalized_forces=[F_t, M_w / r],
        params=dict(m_t=10.0, m=100.0, J=0.1, r=0.1, g=gravity),
        reference=servodae.rest_to_rest([0, -4], [5, -1], 0.0, 3.0),
        initial_guess={"s": 0.0, "l": l0, "x": 0.0, "z": -4.0}, name="my_crane", **kw,
    )


def test_rope_constraint_implies_rope_length_and_pulling_cable():
    with warnings.catch_warnings():
        warnings.simplefilter("error", NoConditionsWarning)
        crane = readme_crane()
    assert crane.declared_conditions == ()
    assert [c.expr for c in crane.conditions] == [l, lam * l]  # 2 c lambda l with c = 1/2
    assert [c.quantity for c in crane.conditions] == ["rope length l", "cable force l*lambda"]
    # the derived cable force is the force in newtons: at rest it carries the weight m g
    ref = servodae.solve(crane, "flat", dt=0.5)
    force = ref["lambda"] * ref["l"]
    assert force[0] == pytest.approx(100.0 * 9.81, rel=1e-12)
    assert np.all(force > 0)


def test_expanded_and_scaled_rope_constraints_are_recognized():
    expanded = 3 * (x**2 - 2 * x * s + s**2 + z**2 - l**2)  # c = 3, not written as a square
    crane = readme_crane(constraint=expanded)
    assert [c.expr for c in crane.conditions] == [l, 6 * lam * l]


def test_mirror_guess_is_refused_naming_the_rope_length():
    with pytest.raises(servodae.ParameterError, match=r"initial guess \(l = -4\).*rope length l = -4 < 0.*initial_guess with l > 0"):
        readme_crane(l0=-4.0)
    # the same guess given later, with another reference
    crane = readme_crane()
    with pytest.raises(servodae.ParameterError, match="rope length l"):
        crane.with_reference(crane.reference, initial_guess={"s": 0.0, "l": -4.0})


def test_upward_gravity_is_refused_as_a_pushing_cable():
    crane = readme_crane(gravity=-9.81)
    with pytest.raises(servodae.InfeasibleTrajectoryError, match=r"cable force l\*lambda is not positive at t = 0 s.*sign of gravity"):
        servodae.solve(crane, "be-redundant", dt=0.1)


def test_catalogue_cranes_keep_exactly_their_declared_conditions():
    from servodae.models.absorber import absorber_crane

    for crane in (servodae.models.planar(), servodae.models.rotary(), absorber_crane()):
        lam_ = crane.lam[0]
        l_ = symbol("l")
        assert crane.conditions == crane.declared_conditions == tuple(cable_conditions(l_, lam_))
        # what would be derived states the same conditions, up to a positive factor
        assert [c.expr for c in rope_conditions(crane)] == [l_, lam_ * l_]


def test_a_constraint_that_is_not_a_distance_warns_that_no_conditions_are_declared():
    not_a_distance = ((x - s) ** 2 - z**2 - l**2) / 2  # indefinite: no rope, no sign follows
    with pytest.warns(NoConditionsWarning, match="declares no sign conditions.*mirror solution"):
        crane = readme_crane(constraint=not_a_distance)
    assert crane.conditions == ()
    with warnings.catch_warnings():
        warnings.simplefilter("error", NoConditionsWarning)
        declared = readme_crane(constraint=not_a_distance, conditions=[servodae.Condition(l, "rope length l", "keep l > 0")])
    assert len(declared.conditions) == 1


def test_a_rope_written_with_a_square_root_gives_its_cable_force():
    import sympy as sp

    crane = readme_crane(constraint=3 * (sp.sqrt((x - s) ** 2 + z**2) - l))  # l = sqrt(D) >= 0 by itself
    assert [(c.expr, c.quantity) for c in crane.conditions] == [(3 * lam, "cable force 3*lambda")]
    not_a_root = readme_crane(constraint=sp.sqrt((x - s) ** 2 - z**2) - l, conditions=[servodae.Condition(l, "l", "")])
    assert [c.expr for c in not_a_root.conditions] == [l]  # sqrt of an indefinite form: nothing derived


def test_a_square_root_rope_solves_to_the_same_controls():
    """``sqrt(D) - l = 0`` instead of ``(D - l^2) / 2 = 0``: the same crane, so
    the same exact controls; its determinant is rational in the radical, and
    Assumption 1's factors come from its numerator and denominator."""
    squared = servodae.solve(readme_crane(), "flat", dt=0.05)
    root = servodae.solve(readme_crane(constraint=sp.sqrt((x - s) ** 2 + z**2) - l), "flat", dt=0.05)
    for name in ("F_t", "M_w", "s", "l"):
        np.testing.assert_allclose(root[name], squared[name], rtol=1e-9, atol=1e-9)
