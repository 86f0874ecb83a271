"""The forms of dummy derivatives (:mod:`servodae.reductions.dummy`) solved
directly, for any problem: its exact inverse by the dummy-derivative form
(:func:`dummy_inverse`, the same numbers as today's forms where both run)
and backward Euler on its index-3 form (:func:`dummy_time_stepping`).  A
model that asks for it (``exact_by_structure``: the ropes from three
segments on) gets the same form as its ``"flat"`` one, so
:func:`servodae.solve` runs it; these functions compare the two routes on
the models where both exist.
"""

from __future__ import annotations

import numpy as np

from ..reductions.dummy import dummy_guess
from ..symbolic import derivative, symbol
from ..symbolic.jets import base_of, order_of

__all__ = ["dummy_inverse", "dummy_solution", "dummy_time_stepping"]


def dummy_inverse(problem, t) -> dict[str, np.ndarray]:
    """The exact inverse of ``problem`` at the sorted times ``t`` (from
    ``t0``) by the compiled dummy-derivative form: every quantity by name
    (coordinates and their derivatives, controls, multipliers), and ``"t"``."""
    from ..formulations import formulation
    from ..integrators.block import BlockSolve

    form = formulation(problem, "dummy")
    t = np.atleast_1d(np.asarray(t, dtype=float))
    gam = form.jets(t)
    Y = BlockSolve().solve(form, t, dummy_guess(problem, form), gam, what="exact inverse by dummy derivatives")[0]
    out = form.named(Y, gam)
    out["t"] = t
    return out


def dummy_solution(problem, dt: float = 0.01):
    """:func:`dummy_inverse` on the grid of step ``dt`` over the reference's
    span, as a :class:`~servodae.Solution` (for :func:`servodae.verify`, the
    CSV writer and the plots)."""
    from ..solution import Solution
    from ..solving import time_grid

    t = time_grid(problem.reference, dt)
    return Solution(t, dummy_inverse(problem, t), problem)


def dummy_time_stepping(problem, dt: float, integrator: str = "be") -> dict[str, np.ndarray]:
    """``integrator`` (``"be"``, ...) on :func:`dummy_index3_form` with step
    ``dt`` over the reference's span, started from the dummy-derivative
    exact inverse at ``t0``: every quantity by name, and ``"t"``."""
    from ..formulations import formulation
    from ..integrators import get_integrator
    from ..solving import time_grid

    t = time_grid(problem.reference, dt)
    exact = dummy_inverse(problem, t[:1])
    one = formulation(problem, "dummy").dae
    value = {one.meaning(symbol(n)): float(v[0]) for n, v in exact.items() if n != "t" and symbol(n) in set(one.variables)}
    form = formulation(problem, "dummy3")
    dae = form.dae
    y0 = []
    for y in dae.variables:
        base, k = base_of(y), order_of(y)
        m = dae.meaning(base)
        y0.append(value[derivative(m, k) if k else m])
    Y, _ = get_integrator(integrator).integrate(form, t, np.array(y0))
    out = form.named(Y, form.jets(t))
    out["t"] = t
    return out
