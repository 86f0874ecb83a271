"""Analysis (Sect. 2, Assumption 1): differentiation index, realization type,
Assumption 1 along the trajectory, the text summary."""

from __future__ import annotations

import re

import numpy as np
import pytest

import servodae
from servodae import AssumptionError, CraneProblem, SplitError, derivative, symbol
from servodae.analysis import (
    Assumption1Report,
    analyze,
    check_assumption1,
    differentiation_index,
    realization,
)

# --- differentiation index ---------------------------------------------------------------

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


# --- realization (Sect. 2) -----------------------------------------------------------------


@pytest.mark.parametrize("crane_name", ["planar", "rotary"])
def test_cranes_have_a_mixed_realization(crane_name, request):
    """rank P = 1 < a for both cranes: index above 3 (Sect. 2)."""
    crane = request.getfixturevalue(crane_name)
    rz = realization(crane)
    assert (rz.rank, rz.a, rz.kind) == (1, crane.a, "mixed")
    assert "mixed" in str(rz)


def test_realization_in_minimal_coordinates(planar):
    """The same type from the ServoProblem (23), and P = S M^-1 B^T symbolically."""
    servo = planar.to_minimal()
    rz = realization(servo, point={"phi": 0.3, "l": 2.0})
    assert rz.kind == "mixed" and rz.P.shape == (2, 2)
    pt = dict(rz.point)
    P_num = np.array(rz.P.xreplace(pt).evalf(), dtype=float)
    S, M, BT = (np.array(X.xreplace(pt).evalf(), dtype=float) for X in (servo.S, servo.M, servo.B.T))
    np.testing.assert_allclose(P_num, S @ np.linalg.solve(M, BT), atol=1e-12)
    assert np.linalg.matrix_rank(P_num) == 1
    with pytest.raises(servodae.ModelError, match="not a coordinate"):
        realization(servo, point={"nonsense": 1.0})


def test_realization_without_coordinate_map(planar):
    """Without a map (15) the null space of G gives the minimal velocities."""
    bare = CraneProblem(planar.p, planar.x, planar.M, planar.f, planar.B1, planar.g, planar.u, params=planar.params)
    rz = realization(bare)
    assert rz.kind == "mixed" and rz.rank == 1
    g_val = float(planar.g[0].xreplace(rz.point))
    assert abs(g_val) < 1e-10  # the rank is taken on the constraint manifold


# --- Assumption 1 -------------------------------------------------------------------------------


@pytest.mark.parametrize("crane_name", ["planar", "rotary"])
def test_assumption1_holds_along_the_paper_trajectories(crane_name, request):
    """Sects. 6.1 and 7.1: l > 0 and g + z''_d > 0, so H_bar has full rank and P_bar is invertible."""
    crane = request.getfixturevalue(crane_name)
    rep = check_assumption1(crane)
    assert isinstance(rep, Assumption1Report)
    assert rep.ok and not rep.failures and not rep.violations
    assert rep.raise_if_failed() is rep
    assert np.all(rep.rank_H_bar == crane.a) and np.all(rep.rank_G2 == crane.m)
    assert 1 < rep.worst_cond < 1e4 and rep.times[0] <= rep.worst_time <= rep.times[-1]
    assert np.all(np.sign(rep.det_P_bar) == np.sign(rep.det_P_bar[0]))
    assert "holds" in str(rep)


def _push_crossing(crane) -> float:
    """First time where g + z''_d = 0 (computed here from the reference alone)."""
    t = np.linspace(crane.reference.t0, crane.reference.tf, 20001)
    zdd = crane.reference.evaluate(t, 2)[2, -1]
    k = int(np.flatnonzero(9.81 + zdd <= 0)[0])
    return float(t[k])


@pytest.mark.parametrize(
    "make",
    [
        lambda: servodae.models.planar(start=(0, -1), end=(0, -9), tf=1.0),
        lambda: servodae.models.rotary(start=(5, 0, -1), end=(5, 0, -12), tf=2.0),
    ],
    ids=["planar", "rotary"],
)
def test_assumption1_fails_where_the_cable_would_push(make):
    """Lowering the load faster than free fall: g + z''_d changes sign, P_bar is
    singular there (the flat solver refuses the trajectory, p comes from (13b))."""
    crane = make()
    with pytest.raises(servodae.InfeasibleTrajectoryError):
        servodae.FlatReference(crane)(np.linspace(0.0, crane.reference.tf, 11))
    rep = check_assumption1(crane)
    assert not rep.ok
    f = rep.first_failure
    t_cross = _push_crossing(crane)
    assert f.time == pytest.approx(t_cross, abs=1e-3)
    assert "g + z''_d" in f.quantity and "<= 0" in f.quantity
    assert "slower" in f.remedy
    assert rep.violations and "cable force" in rep.violations[0].quantity
    assert rep.worst_cond == np.inf and rep.worst_time == f.time
    with pytest.raises(AssumptionError) as err:
        rep.raise_if_failed()
    msg = str(err.value)
    assert re.search(r"t = 0\.\d+ s", msg) and "P̄ singular: g + z''_d = -" in msg


def test_assumption1_at_given_times_and_path(planar):
    """``times`` picks the grid, ``path`` takes p from elsewhere (here the flat solution)."""
    t = np.array([0.0, 0.7, 1.5, 3.0])
    ref = servodae.FlatReference(planar)(t)
    rep = check_assumption1(planar, times=t, path={"s": ref["s"], "l": ref["l"]})
    assert rep.ok and rep.times.tolist() == t.tolist()
    rep2 = check_assumption1(planar, times=t)
    np.testing.assert_allclose(rep.cond_P_bar, rep2.cond_P_bar, rtol=1e-12)
    # det P_bar = l r m (g + z''_d) / (J m_t), Sect. 6.1
    jets = planar.reference_jets(t)
    det = (ref["l"] * 0.1 / 0.1) * (100.0 / 10.0) * (9.81 + jets[:, 2 * 2 + 1])
    np.testing.assert_allclose(rep.det_P_bar, det, rtol=1e-10)


def test_assumption1_cond_max_is_the_threshold(planar):
    rep = check_assumption1(planar, cond_max=10.0)  # worst cond(P_bar) is 98.1 at rest
    assert not rep.ok and "P̄ (9) is singular" in rep.first_failure.quantity
    assert rep.first_failure.time == pytest.approx(0.0)


def test_g2_without_full_rank_is_rejected():
    """A 'constraint' that does not involve the load: G2 = 0, no P2 exists (5)."""
    s, l, x, z = (symbol(n) for n in "s l x z".split())
    T = (derivative(s) ** 2 + derivative(l) ** 2 + derivative(x) ** 2 + derivative(z) ** 2) / 2
    bad = CraneProblem.from_energies(
        [s, l], [x, z], T, constraints=[s - l], controls=["F", "M"], generalized_forces=["F", "M"],
        reference=servodae.rest_to_rest([0, -1], [1, -1], 0.0, 1.0),
    )
    with pytest.raises(SplitError, match="G2"):
        servodae.crane_blocks(bad)
    with pytest.raises(AssumptionError, match="G2 = dg/dx does not have full rank"):
        check_assumption1(bad)


# --- summary ------------------------------------------------------------------------------------


@pytest.mark.parametrize("crane_name", ["planar", "rotary"])
def test_analyze_summary(crane_name, request):
    text = analyze(request.getfixturevalue(crane_name))
    assert "(2a)-(2c): 5" in text and "(25a)-(25c): 3" in text and "(13a)-(13d): 1" in text
    assert "mixed orthogonal-tangential realization: rank P = 1" in text
    assert "Assumption 1 holds" in text and "worst cond(P̄)" in text
