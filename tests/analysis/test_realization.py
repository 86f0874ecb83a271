"""The matrix P = S M^-1 B^T and the realization type (Sect. 2)."""

from __future__ import annotations

import numpy as np
import pytest

import servodae
from servodae import CraneProblem
from servodae.analysis import realization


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
