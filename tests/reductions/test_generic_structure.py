"""Structure decided at generic points with rows and columns scaled (issue 22
items 1 and 2): the double pendulum with a long lower rope, a crane in SI
units with an elastic winch shaft, and the scaled pivoting itself."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import servodae
from servodae.reductions import pivot_split, servo_forms
from servodae.reductions.generic import generic_rank, scaled_rank
from servodae.symbolic import derivative as _d
from servodae.symbolic import diff_t, symbol as _s
from servodae.trajectories import rest_to_rest


def shaft_crane(**values) -> servodae.ServoProblem:
    """A planar crane whose motor drives the rope drum through a torsion
    spring ``k``: trolley ``s`` (force ``F_t``), motor angle ``theta`` (torque
    ``M_w``), rope ``l`` on a drum of radius ``r``, load angle ``phi``; the
    load position prescribed.  Index 7 (the spring adds two to the rope's
    relative degree), flat."""
    s, th, l, phi = map(_s, "s theta l phi".split())
    m_t, J_m, J_d, r, m, k, g = map(_s, "m_t J_m J_d r m k g".split())
    coords = [s, th, l, phi]
    x, z = s + l * sp.sin(phi), -l * sp.cos(phi)
    T = (m_t * _d(s) ** 2 + J_m * _d(th) ** 2 + J_d / r**2 * _d(l) ** 2 + m * (diff_t(x, coords) ** 2 + diff_t(z, coords) ** 2)) / 2
    V = m * g * z + k * (th - l / r) ** 2 / 2
    p = dict(m_t=1.0, J_m=1.0, J_d=1.0, r=1.0, m=1.0, k=1.0, g=1.0)
    p.update(values)
    l0 = 4.0
    return servodae.ServoProblem.from_energies(
        coords,
        T,
        V,
        outputs=[x, z],
        controls=[_s("F_t"), _s("M_w")],
        generalized_forces=[_s("F_t"), _s("M_w"), 0, 0],
        params=p,
        reference=rest_to_rest((0.0, -l0), (3.0, -2.0), 0.0, 5.0, profile="smoothstep", rest_order=6),
        initial_guess={"s": 0.0, "theta": l0 / p["r"] - p["m"] * p["g"] * p["r"] / p["k"], "l": l0, "phi": 0.0},
        gamma=["x_d", "z_d"],
        name="shaft_crane",
    )


#: SI values spanning 1e-3 (drum inertia, kg m^2) to 1e6 (load, kg).
SI = dict(m_t=1e3, J_m=1e-2, J_d=1e-3, r=0.1, m=1e6, k=5e3, g=9.81)


def test_double_pendulum_with_a_long_lower_rope_has_index_7():
    # at rest (phi1 = phi2 = 0) the pivots picked a block whose determinant
    # -L2 cos(phi1 - phi2) stayed a factor of the first hidden constraint:
    # [5, 3, 1] and a false "internal dynamics" verdict for every L2 > 1
    prob = servodae.models.double_pendulum_crane(L2=1.5)
    forms = servo_forms(prob)
    assert [f.index for f in forms] == [7, 5, 3, 1]
    assert forms[-1].q == ()  # flat: purely algebraic
    sol = servodae.solve(prob, "flat", dt=0.1)
    assert np.all(np.isfinite(sol["F_t"])) and np.all(np.isfinite(sol["M_w"]))
    # at rest at the end the winch holds hook and load: M_w = -r (m_h + m) g
    assert abs(sol["M_w"][-1] + 0.1 * 120.0 * 9.81) < 1e-6


@pytest.mark.slow  # 20 s on an empty cache; the scaled pivoting itself: test_pivot_split_scales_rows_and_columns
def test_si_crane_with_an_elastic_winch_shaft_reduces():
    # the Jacobian's singular values span 4.7e14 .. 0.1: an unscaled
    # tolerance refused it ("rank 1 < 4") or dropped rows of the combination
    prob = shaft_crane(**SI)
    assert [f.index for f in servo_forms(prob)] == [7, 5, 3, 1]
    sol = servodae.solve(prob, "flat", dt=0.1)
    g, m, r = SI["g"], SI["m"], SI["r"]
    assert abs(sol["M_w"][0] + r * m * g) < 1e-6 * r * m * g  # at rest the motor holds the load
    assert abs(sol["F_t"][0]) < 1e-6 * m * g


def test_pivot_split_scales_rows_and_columns():
    a, b = _s("a"), _s("b")
    C = sp.Matrix([[4.7e14 * a, 0, 1e3], [0, 981 * b, 0], [0, 0, 0.099 * a * b]])
    point = {a: 1.0, b: 1.0}
    assert pivot_split(C, [a, b], point, "C") == [0, 1, 2]
    assert scaled_rank(np.diag([4.7e14, 981.0, 1.0, 0.099])) == 4


def test_rank_is_the_generic_one_not_the_one_at_the_operating_point():
    phi = _s("phi")
    M = sp.Matrix([[sp.sin(phi), 1], [0, 1]])
    rank, ranks = generic_rank(M, [{phi: 0.0}, {phi: 0.4}, {phi: -0.9}])
    assert ranks[0] == 1 and rank == 2
    # the split is found although the block is singular at phi = 0
    assert pivot_split(M, [phi], {phi: 0.0}, "M") == [0, 1]
