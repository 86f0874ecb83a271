"""What a sampled reference's error does to the controls.

:func:`servodae.from_samples` states a bound on the error of each
derivative of the fitted path (``path.error_bound[j, i]``, derivative ``j``
of component ``i``), and refuses the samples when one exceeds ``rtol`` of
that derivative's peak.  The controls of a servo problem depend on the
highest derivatives of the path (the fourth for the seed's cranes, through
the hidden constraints), so a derivative known to 1 % of its peak may give
controls off by far more where the exact inverse amplifies it: the rotary
crane's three-phase path from 40001 exact samples gave M_b off by 11 % of
its peak at t = 20 s.  So the bound is carried through the exact inverse:
to first order the error of a control is

.. math:: |\\delta u(t)| \\le \\sum_{j, i} |\\partial u / \\partial \\gamma^{(j)}_i (t)| \\, e_{j i},

the sensitivities measured by solving the index-1 form with each jet
component moved by its bound ``e_ji`` (its linearization by differences of
the bound's own size), at :data:`BOUND_POINTS` times.  The bound is stated
in the control's units and checked against ``rtol`` of the control's peak.
"""

from __future__ import annotations

import numpy as np

from ..errors import TrajectorySmoothnessError

__all__ = ["control_bounds", "check_control_bounds", "BOUND_POINTS"]

#: Times at which the sensitivities are measured (uniform on [t0, tf], with both ends).
BOUND_POINTS = 401


def control_bounds(problem, times=None) -> dict[str, tuple[float, float, float]]:
    """``name -> (bound, time, peak)`` for every control of ``problem``: the
    first-order bound of its error from the reference's ``error_bound``,
    where it is largest, and the control's peak; empty when the reference
    states no bound or the problem is not flat (its exact inverse is
    integrated, not solved pointwise)."""
    from ..formulations import formulation
    from ..integrators import BlockSolve
    from ..reference import FlatReference, exact_reference

    path = problem.reference
    bound = getattr(path, "error_bound", None)
    if bound is None:
        return {}
    ref = exact_reference(problem)
    if not isinstance(ref, FlatReference):
        return {}
    flat = formulation(problem, "flat")
    t = np.linspace(path.t0, path.tf, BOUND_POINTS) if times is None else np.asarray(times, dtype=float)
    _, Y, gam = ref.solve(t)
    base = flat.named(Y, gam)
    a = problem.a
    orders = min(bound.shape[0] - 1, gam.shape[1] // a - 1)
    total = {s.name: np.zeros(t.size) for s in problem.controls}
    block = BlockSolve()
    for j in range(orders + 1):
        for i in range(a):
            h = float(bound[j, i])
            if not h > 0:
                continue
            moved = gam.copy()
            moved[:, j * a + i] += h
            Ym, _ = block.solve(flat, t, Y[0], moved, what="exact inverse with the reference moved by its error bound")
            vals = flat.named(Ym, moved)
            for n in total:
                total[n] += np.abs(vals[n] - base[n])
    out = {}
    for n, b in total.items():
        k = int(np.argmax(b))
        out[n] = (float(b[k]), float(t[k]), float(np.max(np.abs(base[n]))))
    return out


def check_control_bounds(problem) -> None:
    """Refuse a sampled reference whose error bound, carried to the
    controls (:func:`control_bounds`), exceeds ``rtol`` (the path's, as
    :func:`~servodae.from_samples` was given it) of a control's peak."""
    path = problem.reference
    rtol = getattr(path, "rtol", None)
    bounds = control_bounds(problem)
    if rtol is None or not bounds:
        return
    units = problem.units
    for n, (b, t, peak) in bounds.items():
        if b > rtol * peak:
            u = units.get(n, "")
            u = f" {u}" if u else ""
            raise TrajectorySmoothnessError(
                f"the samples of the reference of {problem.name!r} determine {n} only to within {b:.3g}{u} "
                f"(at t = {t:.6g} s, their error bound carried through the exact inverse), more than rtol = {rtol:g} "
                f"of its peak {peak:.4g}{u}: sample more densely or with less noise, raise rtol in from_samples, "
                "or use an analytic path (rest_to_rest, waypoint_path)"
            )
