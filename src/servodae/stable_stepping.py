"""Time-stepping methods on a non-minimum-phase problem (issue 23 item 2):
backward Euler or Radau IIA on a method's form over the extended horizon of
the stable inverse, as one sparse nonlinear system with its boundary
conditions (Taylor and Li 2002; the collocation of :mod:`servodae.stable`),
instead of stepping from ``t0``, which diverges.

:func:`servodae.solve` of a time-stepping method on such a problem runs
:func:`time_stepping_on` (from ``solving._integrate_on``, the one path):
the method's form, its integrator's tableau, the extended grid.

Examples
--------
>>> import servodae
>>> sol = servodae.solve(servodae.models.nmp_chain(), "radau-minimal", dt=0.1)
>>> sol.maneuver, round(float(sol.t[0]), 2)
((0.0, 5.0), -7.2)
"""

from __future__ import annotations

import numpy as np

from .errors import ModelError
from .formulations import formulation
from .integrators import INTEGRATORS, get_integrator
from .reference import StableInverse, _selection, exact_reference, state_from
from .solution import Solution
from .stable import collocation

__all__ = ["TABLEAUS", "time_stepping_on"]


#: Integrators whose discretization :func:`time_stepping_on` sets up over the extended horizon.
TABLEAUS = {"be": "backward Euler", "radau": "3-stage Radau IIA"}


def _tableau(integrator: str):
    from .integrators import RadauIIA

    if integrator == "be":
        return np.array([1.0]), np.array([[1.0]])
    return RadauIIA.c, RadauIIA.W


def _converter(problem, flat, form):
    """Unknowns of (13) (``(T, n)``, with their jets) -> unknowns of ``form``: the consistent
    start of :meth:`~servodae.reference._Reference.start` at every row."""
    cols = _selection(problem, flat, form)
    a3 = 3 * problem.a

    def convert(Y1: np.ndarray, gam: np.ndarray) -> np.ndarray:
        vals = flat.named(Y1, gam)
        if cols is None:
            return np.array([form.y_from_state(state_from(problem, vals, gam[k, :a3], k)) for k in range(Y1.shape[0])])
        names, idx = cols
        return np.concatenate([np.column_stack([vals[n] for n in names]), gam[:, :a3]], axis=1)[:, idx]

    return convert


def time_stepping_on(problem, integrator, form, t: np.ndarray, method: str | None = None, methods=()):
    """A time-stepping method's discretization of the stable inverse: the
    integrator (name or instance; backward Euler or Radau IIA, :data:`TABLEAUS`)
    on the form (name or formulation) over the grid ``t`` of a solve,
    extended to ``[t0 - T_pre, tf + T_post]``, as one sparse nonlinear
    system with the boundary conditions of the stable inverse (Taylor and
    Li's route): the left end the consistent state of the form at
    ``t0 - T_pre`` made from an internal state ``x_0 + Zu c`` (only the
    unstable directions free), the right end without a component along the
    unstable subspace of the end equilibrium.  What
    :func:`servodae.solving._integrate_on` runs for a :class:`StableInverse`;
    ``methods``: the method names to offer when the integrator has no
    discretization here.  Errors are measured against the bounded solution
    (``Solution.errors()``)."""
    if isinstance(integrator, str):
        key = integrator
    else:  # an instance: the registry's key of its class (BDF and the block solve have none here)
        key = next((k for k in TABLEAUS if type(integrator) is INTEGRATORS.get(k)), None)
    if key not in TABLEAUS:
        raise ModelError(
            f"method {method or key!r} has no boundary-value discretization for the stable inverse of "
            f"{problem.name!r}; choose one of {', '.join(methods)}, or 'flat'"
        )
    ref = exact_reference(problem)
    if not isinstance(ref, StableInverse):
        raise ModelError(f"{problem.name!r} is not non-minimum phase: its time stepping starts at t0 (servodae.solve)")
    out = ref._grid(np.asarray(t, dtype=float))
    form = formulation(problem, form) if isinstance(form, str) else form
    spec_integrator = key
    flat, nq = ref.form, ref.nq
    m1 = 2 * nq
    convert = _converter(problem, flat, form)
    names = form.variable_names
    missing = [v for v in flat.variable_names[:m1] if v not in names]
    if missing:
        raise ModelError(f"{problem.name!r}: the internal states {missing} are not unknowns of the form {form.name!r}")
    right_cols = np.array([names.index(v) for v in flat.variable_names[:m1]])
    m3 = form.kernels.module.ND if hasattr(form.kernels.module, "ND") else 2 * form.nq
    Zu, xe0, R, xe1 = ref._boundary()
    ta = float(out[0])
    gam_a = form.jets([ta])
    z0 = ref.eq.states[0][m1:].copy()

    def start(cvec):
        x = xe0 + Zu @ cvec
        z, _ = ref._algebraic(ta, x[:nq], x[nq:], z0, np.zeros(nq), gam_a[0])
        return convert(np.concatenate([x, z])[None, :], gam_a)[0]

    def left(cvec):
        y = start(cvec)
        D = np.empty((m3, cvec.size))
        for k in range(cvec.size):  # forward differences: c is of the size of the cut-off
            e = np.zeros(cvec.size)
            e[k] = 1e-6 * max(1.0, float(np.max(np.abs(xe0))))
            D[:, k] = (start(cvec + e)[:m3] - y[:m3]) / e[k]
        return y[:m3], D

    c, W = _tableau(spec_integrator)
    # Newton from the bounded solution on the grid (the one errors() compares with), linear in each step
    Yg = convert(ref.solve(out, extend=False)[1], form.jets(out))
    guess = ((1 - c)[None, :, None] * Yg[:-1, None, :] + c[None, :, None] * Yg[1:, None, :]).reshape(-1, form.n)
    cvec, Y = collocation(ref, form, c, W, out, left, np.zeros(Zu.shape[1]), right_cols, R, xe1, guess)
    Yout = np.empty((out.size, form.n))
    Yout[0] = start(cvec)
    Yout[1:] = Y[c.size - 1 :: c.size]
    sol = Solution(out, form.named(Yout, form.jets(out)), problem, form, get_integrator(spec_integrator), None, exact=ref)
    sol.maneuver = (float(problem.reference.t0), float(problem.reference.tf))
    return sol
