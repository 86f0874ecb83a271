"""3-stage Radau IIA, fixed step (order 5 for ODEs).

On index-3 Hessenberg DAEs the global errors are ``O(h^5)`` in positions,
``O(h^3)`` in velocities and ``O(h^2)`` in the index-3 variables (Hairer,
Lubich & Roche, *The Numerical Solution of DAE Systems by Runge-Kutta
Methods*, LNM 1409, 1989; Hairer & Wanner II, Sect. VII.4).  On the
unreduced index-5 form it does not converge in the controls (seed Sect. 2).
The stage equations are solved by Newton's method in the compiled loop
``radau_run`` (:mod:`.rk`, :mod:`servodae.codegen.runtime`).
"""

from __future__ import annotations

import math

import numpy as np

from .base import RunStats
from .rk import RungeKutta, rk_steps

__all__ = ["RadauIIA", "RADAU_A", "RADAU_C", "radau_steps"]

_SQ6 = math.sqrt(6.0)


class RadauIIA(RungeKutta):
    """3-stage Radau IIA (see the module docstring for its orders)."""

    name = "Radau IIA"
    orders = {"positions": 5, "velocities": 3, "index3": 2}
    c = np.array([(4 - _SQ6) / 10, (4 + _SQ6) / 10, 1.0])
    A = np.array(
        [
            [(88 - 7 * _SQ6) / 360, (296 - 169 * _SQ6) / 1800, (-2 + 3 * _SQ6) / 225],
            [(296 + 169 * _SQ6) / 1800, (88 + 7 * _SQ6) / 360, (-2 - 3 * _SQ6) / 225],
            [(16 - _SQ6) / 36, (16 + _SQ6) / 36, 1 / 9],
        ]
    )


RADAU_A, RADAU_C = RadauIIA.A, RadauIIA.c


def radau_steps(newton, form, t: np.ndarray, y0: np.ndarray, stats: RunStats, count_steps: bool = True, par=None) -> np.ndarray:
    """Radau IIA steps along the equidistant grid ``t``; the unknowns at
    ``t[1:]`` (for the start-up of BDF and the internal dynamics, with the
    Newton settings of ``newton``)."""
    return rk_steps(RadauIIA.W, RadauIIA.c, RadauIIA.name, newton, form, t, y0, stats, par, count_steps)
