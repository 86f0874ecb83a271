"""Assumption 1 along the trajectory (Sect. 3.2.1; Sects. 6.1, 7.1)."""

from __future__ import annotations

import re

import numpy as np
import pytest

import servodae
from servodae import AssumptionError, CraneProblem, SplitError, derivative, symbol
from servodae.analysis import Assumption1Report, check_assumption1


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
