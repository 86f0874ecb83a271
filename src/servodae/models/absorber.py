"""A planar overhead crane whose trolley carries a passive vibration absorber:
a mass on a spring and damper that moves along the rail relative to the
trolley.  Three crane coordinates ``(s, l, y)`` and two load coordinates:
``a = 2 < n - a = 3``, so the index-1 form (13) keeps the absorber as internal
dynamics (seed Remark 6).  With positive damping they are stable (minimum
phase); a negative damping coefficient makes them unstable and the inverse
problem non-minimum phase."""

from __future__ import annotations

import sympy as sp

from ..problems import CraneProblem, lagrange_equations
from ..symbolic import derivative as _d
from ..symbolic import symbol as _s
from ._common import GRAVITY, cable_conditions

__all__ = ["absorber_crane"]


def absorber_crane(
    *, start=(0.0, -4.0), end=(3.0, -2.0), t0: float = 0.0, tf: float = 4.0, profile: str = "poly9", **params: float
) -> CraneProblem:
    """Planar crane of Sect. 6 with an absorber of mass ``m_a`` on the trolley.

    ``y`` is the absorber's displacement from its rest position on the
    trolley (spring ``k_a``, damper ``c_a``); the trolley force ``F_t`` acts
    on the trolley, the winch torque ``M_w`` on the rope.  Defaults: the
    seed's planar data and ``m_a = 5, k_a = 200, c_a = 20``.
    """
    from ..trajectories import rest_to_rest

    s, l, y, x, z = map(_s, "s l y x z".split())
    m_t, m, J, r, g, m_a, k_a, c_a = map(_s, "m_t m J r g m_a k_a c_a".split())
    T = sp.Rational(1, 2) * (m_t * _d(s) ** 2 + m_a * (_d(s) + _d(y)) ** 2 + J / r**2 * _d(l) ** 2 + m * (_d(x) ** 2 + _d(z) ** 2))
    V = m * g * z + k_a * y**2 / 2
    q = [s, l, y, x, z]
    M, f = lagrange_equations(T, V, q)
    f = f - sp.Matrix([0, 0, c_a * _d(y), 0, 0])  # the damper, a non-conservative force on y
    F_t, M_w, lam = _s("F_t"), _s("M_w"), _s("lambda")
    B1 = sp.Matrix([[1, 0, 0], [0, 1 / r, 0]])  # B1^T u = (F_t, M_w / r, 0)
    values = dict(m_t=10.0, m=100.0, J=0.1, r=0.1, g=GRAVITY, m_a=5.0, k_a=200.0, c_a=20.0)
    values.update(params)
    return CraneProblem(
        [s, l, y],
        [x, z],
        M,
        f,
        B1,
        sp.Matrix([sp.Rational(1, 2) * ((x - s) ** 2 + z**2 - l**2)]),
        [F_t, M_w],
        lam=[lam],
        params=values,
        reference=rest_to_rest(start, end, t0, tf, profile=profile),
        initial_guess={"s": start[0], "l": -start[1], "y": 0.0, "x": start[0], "z": start[1]},
        conditions=cable_conditions(l, lam),
        name="absorber",
        description="planar crane with a spring-damper absorber on the trolley: internal dynamics (Remark 6)",
    )
