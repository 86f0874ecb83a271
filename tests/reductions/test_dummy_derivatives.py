"""The exact inverse by structural analysis and dummy derivatives
(reductions/dummy.py) equals today's forms where both run, and refuses
what its structure cannot see."""

from __future__ import annotations

import numpy as np
import pytest

import servodae
from servodae.errors import ModelError
from servodae.formulations import formulation
from servodae.models.chain import chain
from servodae.models.rope import rope
from servodae.reductions import REDUCTIONS
from servodae.reductions.dummy import dummy_form
from servodae.studies.dummy import dummy_inverse


def _close(a, b, rtol=1e-9):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b))) <= rtol * max(float(np.max(np.abs(b))), 1.0)


@pytest.mark.parametrize("make", [lambda: chain(2), lambda: chain(3)], ids=["chain2", "chain3"])
def test_chains_equal_the_repeated_minimal_extension(make):
    prob = make()
    ref = servodae.solve(prob, "flat", dt=0.05)
    got = dummy_inverse(prob, ref.t)
    for name in ["F"] + [s.name for s in prob.mu] + [s.name + "_dot" for s in prob.mu]:
        assert _close(got[name], ref[name]), name


@pytest.mark.parametrize("minimal", [False, True], ids=["crane", "to_minimal"])
def test_planar_crane_equals_the_flat_form(planar, minimal):
    """In redundant coordinates (2) and as planar().to_minimal(), whose
    structure is its crane's with the rope angle defined by a row of (15)."""
    prob = planar.to_minimal() if minimal else planar
    ref = servodae.solve(planar, "flat", dt=0.05)
    got = dummy_inverse(prob, ref.t)
    for name in ("F_t", "M_w", "s", "l", "x", "z", "lambda", "s_dot", "l_dot"):
        assert _close(got[name], ref[name]), name


def test_rotary_crane_equals_the_flat_form(rotary):
    ref = servodae.solve(rotary, "flat", dt=0.1)
    got = dummy_inverse(rotary, ref.t)
    for s in rotary.u:
        assert _close(got[s.name], ref[s.name]), s.name


def test_structurally_singular_and_internal_dynamics_are_refused():
    """The double pendulum in its angles: the system Jacobian is singular (the
    rope forces are eliminated); the absorber crane keeps internal dynamics.
    Both refused by the registry's check, naming the form that applies."""
    dp = servodae.models.double_pendulum_crane()
    with pytest.raises(ModelError, match="structural analysis.*singular.*'flat'"):
        REDUCTIONS["dummy"].check(dp)
    with pytest.raises(ModelError, match="internal dynamics"):
        formulation(servodae.models.absorber_crane(), "dummy")


@pytest.mark.parametrize("n", [1, 2, 3])
def test_blocks_stay_small_and_equations_stay_quadratic(n):
    """The Newton system grows, its blocks do not: at most one segment's
    three unknowns (two coordinates and a multiplier) at a time; every
    equation is a polynomial of degree <= 2 in the unknowns of its block."""
    import sympy as sp

    dae = dummy_form(rope(n))
    sizes = {}
    for e in dae.equations:
        sizes[e.label] = sizes.get(e.label, 0) + 1
    assert max(sizes.values()) <= 3
    assert len(dae.z) == len(dae.equations) and dae.purely_algebraic and dae.index == 1
    unknowns = set(dae.z)
    for e in dae.equations:
        if not e.row.startswith("(angle)"):
            gens = sorted(e.expr.free_symbols & unknowns, key=str)
            assert sp.Poly(sp.expand(e.expr), *gens).total_degree() <= 2, e.name


# -- the index-3 form: backward Euler ------------------------------------------------------
@pytest.mark.parametrize(
    "make, method",
    [(lambda: chain(2), "be-minimal"), (lambda: chain(3), "be-minimal"), (servodae.models.planar, "be-redundant")],
    ids=["chain2", "chain3", "planar"],
)
def test_backward_euler_on_the_index3_form_equals_todays(make, method):
    """Offsets lowered by two give the seed's index-3 forms: the chain's
    (21) (x1 differential, the last mass's jets dummies) and the planar
    crane's (25) (s, l differential, the load's equations and g = 0 at
    position level): backward Euler gives today's controls to round-off."""
    from servodae.studies.dummy import dummy_time_stepping

    prob = make()
    got = dummy_time_stepping(prob, 0.05)
    ref = servodae.solve(prob, method, dt=0.05)
    for u in prob.controls:
        assert _close(got[u.name], ref[u.name], rtol=1e-11), u.name


def test_backward_euler_converges_at_order_one_on_rope3():
    """Index 9: the controls' error against the exact inverse halves with
    dt (measured 3.07, 1.54, 0.77 N in F_t at dt = 0.04, 0.02, 0.01); the
    crane coordinates are fixed algebraically, exact to round-off."""
    from servodae.studies.dummy import dummy_time_stepping

    prob = rope(3)
    errs = []
    for dt in (0.04, 0.02):
        got = dummy_time_stepping(prob, dt)
        exact = dummy_inverse(prob, got["t"])
        errs.append(float(np.max(np.abs(got["F_t"] - exact["F_t"]))))
        assert float(np.max(np.abs(got["s"] - exact["s"]))) < 1e-12
    assert np.log2(errs[0] / errs[1]) == pytest.approx(1.0, abs=0.05)
    assert REDUCTIONS["dummy3"].build(prob).index == 3
