"""3-stage Radau IIA, fixed step (order 5 for ODEs).

On index-3 Hessenberg DAEs the global errors are ``O(h^5)`` in positions,
``O(h^3)`` in velocities and ``O(h^2)`` in the index-3 variables (Hairer,
Lubich & Roche, *The Numerical Solution of DAE Systems by Runge-Kutta
Methods*, LNM 1409, 1989; Hairer & Wanner II, Sect. VII.4).  On the
unreduced index-5 form it does not converge in the controls (seed Sect. 2).
The stage equations are solved by a simplified Newton iteration in the
compiled loop ``radau_run`` (:mod:`servodae.codegen.loops`).
"""

from __future__ import annotations

import math

import numpy as np

from .base import Integrator, RunStats, check_status

__all__ = ["RadauIIA", "RADAU_A", "RADAU_C"]

_SQ6 = math.sqrt(6.0)
RADAU_C = np.array([(4 - _SQ6) / 10, (4 + _SQ6) / 10, 1.0])
RADAU_A = np.array(
    [
        [(88 - 7 * _SQ6) / 360, (296 - 169 * _SQ6) / 1800, (-2 + 3 * _SQ6) / 225],
        [(296 + 169 * _SQ6) / 1800, (88 + 7 * _SQ6) / 360, (-2 - 3 * _SQ6) / 225],
        [(16 - _SQ6) / 36, (16 + _SQ6) / 36, 1 / 9],
    ]
)
RADAU_W = np.linalg.inv(RADAU_A)


def radau_steps(integrator: Integrator, form, t: np.ndarray, y0: np.ndarray, stats: RunStats, count_steps: bool = True) -> np.ndarray:
    """Radau IIA steps along the equidistant grid ``t``; the unknowns at ``t[1:]``.

    The inputs are evaluated at the stage times ``t_n + c_i h``.
    """
    h = t[1] - t[0]
    n = t.size - 1
    Y = np.empty((n, form.n))
    ts = (t[:-1, None] + h * RADAU_C[None, :]).ravel()
    gam = form.jets(ts)
    info = np.zeros(4, dtype=np.int64)
    finfo = np.zeros(2)
    st = np.zeros(3, dtype=np.int64)
    form.kernels.module.radau_run(h, y0, gam, form.params, RADAU_W, RADAU_C, integrator.tol, integrator.maxit, Y, info, finfo, st)
    stats.add(st, n if count_steps else 0)
    check_status(form, info, finfo, t[1:], f"Radau IIA on {form.name}")
    return Y


class RadauIIA(Integrator):
    """3-stage Radau IIA (see the module docstring for its orders)."""

    name = "Radau IIA"
    orders = {"positions": 5, "velocities": 3, "index3": 2}

    def _integrate(self, form, t, y0, gam, stats):
        return radau_steps(self, form, t, y0, stats)
