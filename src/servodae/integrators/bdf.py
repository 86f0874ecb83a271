"""Fixed-step BDF of order 1 to 5; backward Euler is BDF1 ((26), (27) of the seed).

Expected orders on index-3 Hessenberg DAEs: ``k`` for positions, velocities
and the index-3 variables *after an initial layer* of a few steps (Lötstedt
& Petzold 1986; Brenan, Campbell & Petzold, *Numerical Solution of
Initial-Value Problems in DAEs*, 1989, Thm. 3.2.2).  Inside the layer the
index-3 variables are only ``O(h^(k-1))``: the difference quotient of the
velocities sees the jump from the start values to the BDF's own ``O(h^k)``
error, divided by ``h``; it decays with the parasitic roots of the BDF.  So
the max-norm of the controls over the whole interval shows order ``k - 1``,
and order ``k`` away from ``t0`` (``tests/test_convergence.py`` measures
both).  The start-up keeps the order of the positions and velocities: the
first ``k - 1`` steps are taken by Radau IIA on a sub-grid fine enough that
its velocity error ``O(h_sub^3)`` is ``O(h^k)``.
"""

from __future__ import annotations

import math

import numpy as np

from .base import Integrator, check_status
from .radau import radau_steps

__all__ = ["BDF", "BackwardEuler", "BDF_ALPHA"]

#: ``y'_{n+1} ~ (sum_j alpha[j] y_{n+1-j}) / h``.
BDF_ALPHA = {
    1: [1.0, -1.0],
    2: [3 / 2, -2.0, 1 / 2],
    3: [11 / 6, -3.0, 3 / 2, -1 / 3],
    4: [25 / 12, -4.0, 3.0, -4 / 3, 1 / 4],
    5: [137 / 60, -5.0, 5.0, -10 / 3, 5 / 4, -1 / 5],
}


class BDF(Integrator):
    """Fixed-step BDF of order ``k`` (1 <= k <= 5); see the module docstring."""

    def __init__(self, k: int = 2):
        if k not in BDF_ALPHA:
            raise ValueError(f"BDF order {k} not available; choose 1 to 5")
        self.k = k
        self.name = "backward Euler" if k == 1 else f"BDF{k}"
        self.orders = {"positions": k, "velocities": k, "index3": k}

    def _bdf_steps(self, form, k, t, hist, stats, gam, par):
        h = t[1] - t[0]
        n = t.size - 1
        Y = np.empty((n, form.n))
        info = np.zeros(4, dtype=np.int64)
        finfo = np.zeros(2)
        st = np.zeros(3, dtype=np.int64)
        form.kernels.module.bdf_run(np.array(BDF_ALPHA[k]), h, hist, gam[1:], par, self.tol, self.maxit, Y, info, finfo, st)
        stats.add(st, n)
        check_status(form, info, finfo, t[1:], f"{self.name} on {form.name}")
        return Y

    def _integrate(self, form, t, y0, gam, par, stats):
        k = self.k
        if k == 1:
            # two rows of history: the loop then starts each step from the
            # extrapolation 2 y_n - y_{n-1} (one Newton iteration less)
            return self._bdf_steps(form, 1, t, np.array([y0, y0]), stats, gam, par)
        h = t[1] - t[0]
        span = t[-1] - t[0]
        h_sub = span * (h / span) ** (k / 3.0) if k > 3 else h
        m = int(min(max(math.ceil(h / h_sub - 1e-9), 1), 400))
        nstart = min(k - 1, t.size - 1)
        ts = t[0] + (h / m) * np.arange(nstart * m + 1)
        Ys = radau_steps(self, form, ts, y0, stats, count_steps=False, par=par)  # start-up sub-steps
        stats.steps += nstart
        start = [y0] + [Ys[m * (j + 1) - 1] for j in range(nstart)]
        if nstart == t.size - 1:
            return np.array(start[1:])
        hist = np.array(start[::-1])  # hist[0] = y_{k-1}
        Yb = self._bdf_steps(form, k, t[nstart:], hist, stats, gam[nstart:], par)
        return np.vstack([np.array(start[1:]), Yb])


class BackwardEuler(BDF):
    """Backward Euler, (26a)-(26d) on (25) and (27a)-(27f) on (21).

    Order 1 in positions, velocities and controls on index-3 DAEs (Ascher &
    Petzold, *Computer Methods for ODEs and DAEs*, 1998, Sect. 10.1.1).
    """

    def __init__(self):
        super().__init__(1)
