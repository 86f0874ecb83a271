"""Catalogue of example systems with the seed paper's data.

``planar()`` -- planar overhead crane (Sect. 6), ``rotary()`` -- rotary crane
(Sect. 7).  Both are derived from their kinetic and potential energies by
Lagrange's equations, with the minimal coordinates of Sects. 6.3 and 7.3 as
coordinate maps.  ``get(name)`` looks a model up by name; ``CATALOGUE`` lists
them for the command line.
"""

from __future__ import annotations

from typing import Callable

import sympy as sp

from ..symbolic import derivative as _d
from ..symbolic import symbol as _s
from ..problems import Condition, CraneProblem

__all__ = ["planar", "rotary", "get", "CATALOGUE"]

GRAVITY = 9.81


def _cable_conditions(l, lam) -> list[Condition]:
    return [
        Condition(l, "rope length l", "keep the load below the suspension point"),
        Condition(
            lam * l,
            "cable force lambda*l",
            "the cable would have to push: lower the load more slowly (g + z''_d must stay positive) or lengthen the maneuver",
        ),
    ]


def planar(
    *, start=(0.0, -4.0), end=(5.0, -1.0), t0: float = 0.0, tf: float = 3.0, profile: str = "poly9", **params: float
) -> CraneProblem:
    """Planar overhead crane of Sect. 6 (Fig. 2).

    ``p = (s, l)`` trolley position and rope length, ``x = (x, z)`` load,
    ``u = (F_t, M_w)`` trolley force and winch torque.  Data of Sect. 6.4:
    ``m_t = 10, m = 100, J = 0.1, r = 0.1, g = 9.81``, rest-to-rest maneuver
    (28)-(29) from ``(0, -4)`` to ``(5, -1)`` in 3 s.
    """
    from ..trajectories import rest_to_rest

    s, l, x, z = map(_s, "s l x z".split())
    m_t, m, J, r, g = map(_s, "m_t m J r g".split())
    T = sp.Rational(1, 2) * (m_t * _d(s) ** 2 + J / r**2 * _d(l) ** 2 + m * (_d(x) ** 2 + _d(z) ** 2))
    V = m * g * z
    F_t, M_w, lam = _s("F_t"), _s("M_w"), _s("lambda")
    phi = _s("phi")
    values = dict(m_t=10.0, m=100.0, J=0.1, r=0.1, g=GRAVITY)
    values.update(params)
    return CraneProblem.from_energies(
        [s, l],
        [x, z],
        T,
        V,
        constraints=[sp.Rational(1, 2) * ((x - s) ** 2 + z**2 - l**2)],
        controls=[F_t, M_w],
        generalized_forces=[F_t, M_w / r],
        lam=[lam],
        params=values,
        reference=rest_to_rest(start, end, t0, tf, profile=profile),
        minimal=([s, l, phi], [s, l, s + l * sp.sin(phi), -l * sp.cos(phi)]),
        minimal_split=[l, phi],  # the seed's split, Sect. 6.3
        initial_guess={"s": start[0], "l": -start[1], "x": start[0], "z": start[1], "phi": 0.0},
        conditions=_cable_conditions(l, lam),
        name="planar",
        description="planar overhead crane (seed Sect. 6): trolley s, rope l, load (x, z)",
    )


def rotary(
    *,
    start=(5.0, 0.0, -5.0),
    end=(-2.0, 2.0, -2.0),
    t0: float = 0.0,
    tf: float = 20.0,
    profile: str = "three_phase",
    **params: float,
) -> CraneProblem:
    """Rotary crane of Sect. 7 (Fig. 6).

    ``p = (phi, s, l)`` bridge angle, trolley position on the girder and rope
    length, ``x = (x, y, z)`` load, ``u = (M_b, F_t, M_w)``.  Data of
    Sect. 7.4: ``m = 100, m_t = 10, J_w = 0.1, r_w = 0.1, J_b = 480``;
    three-phase rest-to-rest maneuver (as corrected in ERRATA.md) from
    ``(5, 0, -5)`` to ``(-2, 2, -2)`` in 20 s.  Minimal coordinates
    ``(phi, s, l, theta1, theta2)`` (31).
    """
    from ..trajectories import rest_to_rest

    ph, s, l, x, y, z = map(_s, "phi s l x y z".split())
    th1, th2 = _s("theta1"), _s("theta2")
    m_t, m, J_b, J_w, r_w, g = map(_s, "m_t m J_b J_w r_w g".split())
    T = sp.Rational(1, 2) * (
        (J_b + m_t * s**2) * _d(ph) ** 2 + m_t * _d(s) ** 2 + J_w / r_w**2 * _d(l) ** 2 + m * (_d(x) ** 2 + _d(y) ** 2 + _d(z) ** 2)
    )
    V = m * g * z
    M_b, F_t, M_w, lam = _s("M_b"), _s("F_t"), _s("M_w"), _s("lambda")
    # load = suspension point - l * t(phi, theta1, theta2), Sect. 7.3
    t_vec = sp.Matrix(
        [
            -(sp.sin(th2) * sp.cos(ph) + sp.cos(th2) * sp.sin(th1) * sp.sin(ph)),
            sp.cos(th2) * sp.sin(th1) * sp.cos(ph) - sp.sin(th2) * sp.sin(ph),
            sp.cos(th2) * sp.cos(th1),
        ]
    )
    load = sp.Matrix([s * sp.cos(ph), s * sp.sin(ph), 0]) - l * t_vec
    values = dict(m_t=10.0, m=100.0, J_b=480.0, J_w=0.1, r_w=0.1, g=GRAVITY)
    values.update(params)
    r0 = (start[0] ** 2 + start[1] ** 2) ** 0.5
    import math

    return CraneProblem.from_energies(
        [ph, s, l],
        [x, y, z],
        T,
        V,
        constraints=[sp.Rational(1, 2) * ((x - s * sp.cos(ph)) ** 2 + (y - s * sp.sin(ph)) ** 2 + z**2 - l**2)],
        controls=[M_b, F_t, M_w],
        generalized_forces=[M_b, F_t, M_w / r_w],
        lam=[lam],
        params=values,
        reference=rest_to_rest(start, end, t0, tf, profile=profile),
        minimal=([ph, s, l, th1, th2], [ph, s, l, *load]),
        minimal_split=[l, th1, th2],  # the seed's split, Sect. 7.3
        initial_guess={
            "phi": math.atan2(start[1], start[0]),
            "s": r0,
            "l": -start[2],
            "x": start[0],
            "y": start[1],
            "z": start[2],
            "theta1": 0.0,
            "theta2": 0.0,
        },
        conditions=_cable_conditions(l, lam),
        name="rotary",
        description="rotary crane (seed Sect. 7): bridge angle phi, trolley s, rope l, load (x, y, z)",
    )


CATALOGUE: dict[str, Callable[..., CraneProblem]] = {"planar": planar, "rotary": rotary}


def get(name: str, **kw) -> CraneProblem:
    """A catalogue model by name (``"planar"``, ``"rotary"``)."""
    try:
        return CATALOGUE[name](**kw)
    except KeyError:
        raise KeyError(f"unknown model {name!r}; the catalogue has {sorted(CATALOGUE)}") from None
