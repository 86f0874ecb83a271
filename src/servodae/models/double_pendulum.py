"""A planar overhead crane whose load hangs below a hook on a second rope:
the double-pendulum crane.  Trolley ``s`` (force ``F_t``), winch rope ``l``
to the hook (torque ``M_w``), hook angle ``phi1``, and a load on a rope of
fixed length ``L2`` at angle ``phi2``; the load position is prescribed.  In
minimal coordinates (1a)-(1b) the servo constraints have relative degree 6:
index 7, three rounds of minimal extension, differentially flat.  (As a crane
of form (2) it does not fit: the hook is neither a crane coordinate driven by
a control nor a prescribed load coordinate.)"""

from __future__ import annotations

import sympy as sp

from ..problems import ServoProblem
from ..symbolic import derivative as _d
from ..symbolic import diff_t
from ..symbolic import symbol as _s
from ._common import GRAVITY

__all__ = ["double_pendulum_crane"]


def double_pendulum_crane(
    *,
    start=(0.0, -4.0),
    end=(3.0, -2.0),
    t0: float = 0.0,
    tf: float = 5.0,
    profile: str = "smoothstep",
    rest_order: int = 6,
    **params: float,
) -> ServoProblem:
    """The double-pendulum crane (index 7).

    Defaults: trolley ``m_t = 10``, winch ``J = 0.1, r = 0.1``, hook
    ``m_h = 20``, load ``m = 100`` on ``L2 = 1`` m, ``g = 9.81``; a smoothstep
    maneuver at rest to order 6 (the relative degree) at both ends.
    """
    from ..trajectories import rest_to_rest

    s, l, p1, p2 = map(_s, "s l phi1 phi2".split())
    m_t, J, r, m_h, m, L2, g = map(_s, "m_t J r m_h m L2 g".split())
    xh, zh = s + l * sp.sin(p1), -l * sp.cos(p1)
    xl, zl = xh + L2 * sp.sin(p2), zh - L2 * sp.cos(p2)
    coords = [s, l, p1, p2]

    def dt(e):
        return diff_t(e, coords)

    T = (m_t * _d(s) ** 2 + J / r**2 * _d(l) ** 2 + m_h * (dt(xh) ** 2 + dt(zh) ** 2) + m * (dt(xl) ** 2 + dt(zl) ** 2)) / 2
    V = g * (m_h * zh + m * zl)
    F_t, M_w = _s("F_t"), _s("M_w")
    values = dict(m_t=10.0, J=0.1, r=0.1, m_h=20.0, m=100.0, L2=1.0, g=GRAVITY)
    values.update(params)
    hook_depth = -float(start[1]) - values["L2"]
    problem = ServoProblem.from_energies(
        coords,
        T,
        V,
        outputs=[xl, zl],
        controls=[F_t, M_w],
        generalized_forces=[F_t, M_w / r, 0, 0],
        params=values,
        reference=rest_to_rest(start, end, t0, tf, profile=profile, **({"rest_order": rest_order} if profile == "smoothstep" else {})),
        initial_guess={"s": start[0], "l": hook_depth, "phi1": 0.0, "phi2": 0.0},
        gamma=["x_d", "z_d"],
        name="double_pendulum",
    )
    problem.description = "planar crane with a hook and the load on a second rope (double pendulum): index 7, load (x, z) prescribed"
    return problem
