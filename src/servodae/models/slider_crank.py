"""Slider-crank mechanism driven by a crank torque, the slider position
prescribed: a closed kinematic loop in redundant coordinates
(:class:`~servodae.problems.ConstrainedServoProblem`), fully actuated
(one degree of freedom, one control), index 3 and flat."""

from __future__ import annotations

import numpy as np
import sympy as sp

from ..errors import ParameterError
from ..problems.constrained import ConstrainedServoProblem
from ..report.presentation import Presentation
from ..symbolic import derivative as _dq
from ..symbolic import symbol as _s
from ._common import GRAVITY

__all__ = ["slider_crank", "PRESENTATION"]


def slider_crank(
    *,
    start: tuple = (0.35,),
    end: tuple = (0.25,),
    t0: float = 0.0,
    tf: float = 1.0,
    profile: str = "poly9",
    **params: float,
) -> ConstrainedServoProblem:
    """Slider-crank in the vertical plane: crank ``r`` about the origin
    (angle ``theta`` from the x axis), rod ``L`` from the crank pin to the
    slider at ``(x, 0)`` (angle ``phi`` below the x axis), torque ``tau`` on
    the crank, the slider position ``x`` prescribed.

    Coordinates ``q = (theta, phi, x)`` with the loop closures
    ``r cos(theta) + L cos(phi) - x = 0``, ``r sin(theta) - L sin(phi) = 0``
    (multipliers ``lambda1``, ``lambda2``: the horizontal and vertical
    joint force at the slider, in N).  Data: ``r = 0.1 m``, ``L = 0.3 m``,
    crank inertia ``J1 = 0.002 kg m^2`` about its pivot with mass
    ``m1 = 0.5 kg`` (centre at ``r/2``), rod ``m2 = 1 kg`` (centre at its
    middle, ``J2 = m2 L^2 / 12``), slider ``m3 = 2 kg``, gravity along
    ``-y``.  The reference moves the slider from ``start`` to ``end`` (m),
    with the crank on the upper half-turn (``0 < theta < pi``); it must stay
    strictly between ``L - r`` and ``L + r`` (the dead centres, where the
    slider position does not determine the crank).
    """
    from ..trajectories import rest_to_rest

    th, ph, x = _s("theta"), _s("phi"), _s("x")
    r, L, m1, m2, m3, J1, g = map(_s, "r L m1 m2 m3 J1 g".split())
    values = dict(r=0.1, L=0.3, m1=0.5, m2=1.0, m3=2.0, J1=0.002, g=GRAVITY)
    values.update(params)
    lo, hi = values["L"] - values["r"], values["L"] + values["r"]
    for what, t, v in (("start", t0, start[0]), ("end", tf, end[0])):
        if not lo < v < hi:
            raise ParameterError(
                f"slider position x = {v:g} m at t = {t:g} s (the {what} of the maneuver) is beyond the reach of the "
                f"slider-crank: x must stay strictly between L - r = {lo:g} m and L + r = {hi:g} m (the dead centres); "
                "give a start and end inside, or change r and L"
            )
    # rod centre
    xc = r * sp.cos(th) + L / 2 * sp.cos(ph)
    yc = r * sp.sin(th) - L / 2 * sp.sin(ph)
    T = (J1 * _d(th) ** 2 + m2 * (_d(xc, th, ph) ** 2 + _d(yc, th, ph) ** 2) + m2 * L**2 / 12 * _d(ph) ** 2 + m3 * _d(x) ** 2) / 2
    V = g * (m1 * r / 2 * sp.sin(th) + m2 * yc)
    tau = _s("tau")
    x0 = float(start[0])
    th0 = _crank_angle(x0, values["r"], values["L"])
    ph0 = float(np.arcsin(values["r"] * np.sin(th0) / values["L"]))
    problem = ConstrainedServoProblem.from_energies(
        [th, ph, x],
        T,
        V,
        constraints=[r * sp.cos(th) + L * sp.cos(ph) - x, r * sp.sin(th) - L * sp.sin(ph)],
        outputs=[x],
        controls=[tau],
        generalized_forces=[tau, 0, 0],
        params=values,
        reference=rest_to_rest(start, end, t0, tf, profile=profile),
        initial_guess={"theta": th0, "phi": ph0, "x": x0},
        name="slider_crank",
        description="slider-crank (closed loop): crank torque tau, slider position x prescribed",
    )
    problem.presentation = PRESENTATION
    return problem


def _crank_angle(x: float, r: float, L: float) -> float:
    """The crank angle on the upper half-turn with the slider at ``x``: the
    law of cosines ``L^2 = r^2 + x^2 - 2 r x cos(theta)``."""
    return float(np.arccos((x**2 + r**2 - L**2) / (2 * r * x)))


def _d(e, *coords):
    """Velocity of ``e(coords)``, or the velocity symbol of a coordinate itself."""
    if not coords:
        return _dq(e)
    return sum((sp.diff(e, c) * _dq(c) for c in coords), sp.S.Zero)


PRESENTATION = Presentation(units={"theta": "rad", "phi": "rad", "x": "m", "tau": "N m", "lambda1": "N", "lambda2": "N"})
