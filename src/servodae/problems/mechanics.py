"""Problems from ``sympy.physics.mechanics``: a model built with
``LagrangesMethod``, ``KanesMethod`` or ``System`` becomes a
:class:`~servodae.problems.CraneProblem` (redundant coordinates with
holonomic constraints, Lagrange's equations of the first kind) or a
:class:`~servodae.problems.ServoProblem` (minimal coordinates).

The mass matrix and the forcing are taken from the mechanics object, never
retyped: for Lagrange's method ``M q'' = F - G^T lambda`` with
``G = Dg`` of the holonomic constraints ``g`` (the multipliers of SymPy and
of servodae agree); for Kane's method with kinematic differential equations
``q' = K(q) u``, the generalized speeds ``u = W q'`` (``W = K^-1``) are
substituted and the equations multiplied by ``W^T``, which gives Lagrange's
equations in ``q``:

    (W^T M_K W) q'' = W^T (F_K - M_K W' q').

(Kane's generalized active and inertia forces are those of Lagrange's
equations projected onto the partial velocities of ``u``; ``W^T`` undoes
that projection, so the mass matrix is symmetric again and the generalized
forces of the controls act on the coordinates ``q``.)  Functions of time
(``dynamicsymbols``) become servodae's jet symbols, ``s(t) -> s``,
``s'(t) -> s_dot``; the controls are read off the forcing, in which they
must appear linearly.

References
----------
T. R. Kane, D. A. Levinson, *Dynamics: Theory and Applications*,
McGraw-Hill 1985, Sect. 6 (Kane's equations and generalized speeds);
the documentation of ``sympy.physics.mechanics`` (``LagrangesMethod``,
``KanesMethod``, ``System``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import sympy as sp

from ..errors import ModelError
from ..symbolic import tidy
from .base import _as_symbol, _as_symbols, _real, _time_function_name
from .crane import CraneProblem
from .servo import ServoProblem

__all__ = ["from_mechanics"]


@dataclass
class _Equations:
    """Equations of motion ``M q'' = F - G^T lambda``, ``g(q) = 0`` in
    functions of time (SymPy's dynamic symbols)."""

    q: list
    M: sp.Matrix
    F: sp.Matrix
    g: sp.Matrix


def from_mechanics(
    model,
    *,
    outputs=None,
    load=None,
    controls=None,
    params=None,
    reference=None,
    initial_guess=None,
    name: str = "mechanics",
    **kw,
) -> CraneProblem | ServoProblem:
    """A servo-constraint problem from a ``sympy.physics.mechanics`` model.

    Parameters
    ----------
    model : LagrangesMethod, KanesMethod or System
        With its equations of motion formed (``form_lagranges_equations()``,
        ``kanes_equations(...)``, ``form_eoms()``); a ``System`` whose
        equations are not formed yet is formed here, by Lagrange's method
        when it has holonomic constraints and by Kane's method otherwise.
    outputs : sequence of expressions, length a, optional
        The servo outputs ``s(q)`` in the model's coordinates (functions of
        time or names): gives a :class:`ServoProblem` (1a)-(1b), or, for a
        model with holonomic constraints (``hol_coneqs``: closed loops), a
        :class:`~servodae.problems.ConstrainedServoProblem`.  One
        expression alone is one output (as are one coordinate for ``load``
        and one control for ``controls``).
    load : sequence of coordinates, length a, optional
        The load coordinates ``x`` (Cartesian, constant mass): gives a
        :class:`CraneProblem` (2a)-(2c) whose servo constraints are
        ``x = gamma(t)``; the other coordinates are the crane's ``p`` and the
        model's holonomic constraints are ``g(p, x)``.  Give ``outputs`` or
        ``load``.
    controls : sequence, length a, optional
        The controls among the specified symbols of the loads: functions of
        time (``dynamicsymbols``), symbols or names, in the order of the
        problem's controls.  Default: every function of time in the forcing
        that is not a coordinate, sorted by name.
    params : mapping, optional
        Parameter (symbol or name) -> value, for every constant of the model.
    reference, initial_guess, name
        As for :class:`CraneProblem` and :class:`ServoProblem`; keys may be
        functions of time.
    **kw
        Passed to the problem (``gamma``, ``lam``, ``minimal``,
        ``minimal_split``, ``conditions``, ``description``, ...), with
        functions of time accepted wherever a coordinate is expected.

    Returns
    -------
    CraneProblem or ServoProblem

    Raises
    ------
    ModelError
        For a model servodae cannot take (nonholonomic constraints,
        dependent or auxiliary speeds with Kane's method, kinematic
        differential equations that are not linear in the speeds, a
        ``System`` whose speeds are not the coordinates' derivatives formed
        by Lagrange's method), controls that do not enter linearly or act on
        the load, functions of time that are neither coordinates nor
        controls, ``params`` that is not a mapping.

    Examples
    --------
    A cart on a rail with a spring to a second cart, the force ``F`` on the
    first and the position of the second prescribed (the two-mass chain):

    >>> import sympy as sp
    >>> from sympy.physics.mechanics import (
    ...     dynamicsymbols, Particle, Point, ReferenceFrame, LagrangesMethod, Lagrangian)
    >>> import servodae
    >>> x1, x2, F = dynamicsymbols("x1 x2 F")
    >>> m1, m2, k = sp.symbols("m1 m2 k")
    >>> N, O = ReferenceFrame("N"), Point("O")
    >>> P1, P2 = O.locatenew("P1", x1 * N.x), O.locatenew("P2", x2 * N.x)
    >>> P1.set_vel(N, x1.diff() * N.x); P2.set_vel(N, x2.diff() * N.x)
    >>> carts = Particle("c1", P1, m1), Particle("c2", P2, m2)
    >>> carts[1].potential_energy = k * (x2 - x1) ** 2 / 2
    >>> lm = LagrangesMethod(Lagrangian(N, *carts), [x1, x2], forcelist=[(P1, F * N.x)], frame=N)
    >>> _ = lm.form_lagranges_equations()
    >>> prob = servodae.from_mechanics(lm, outputs=[x2], params=dict(m1=1.0, m2=1.5, k=4.0))
    >>> prob.M, prob.B
    (Matrix([
    [m1,  0],
    [ 0, m2]]), Matrix([[1, 0]]))
    """
    outputs, load, controls = (_listed(v, what) for v, what in ((outputs, "outputs"), (load, "load"), (controls, "controls")))
    if params is not None and not isinstance(params, Mapping):
        raise ModelError(
            f"params must map each constant of the model to its value, e.g. params={{'m': 1.0}}, got {type(params).__name__} {params!r:.60}"
        )
    eqs = _equations(model)
    qs = _as_symbols(eqs.q, "coordinates of the mechanics model")
    coord_names = {s.name for s in qs}
    timed = {_time_function_name(e) for e in _time_functions(eqs.F)} - coord_names - {None}
    if controls is None:
        u = tuple(_as_symbol(n, "controls") for n in sorted(timed))
    else:
        u = _as_symbols(controls, "controls u")
    if not u:
        raise ModelError(
            "the mechanics model has no controls: add the actuator forces or torques as loads whose magnitudes "
            "are dynamicsymbols (or symbols named in controls=...)"
        )
    stray = timed - {s.name for s in u}
    stray |= {_time_function_name(e) for e in _time_functions(eqs.M) | _time_functions(eqs.g)} - coord_names - {None}
    if stray:
        raise ModelError(
            f"the functions of time {sorted(stray)} in the equations of motion are neither coordinates "
            f"({sorted(coord_names)}) nor controls ({[s.name for s in u]}); name them in controls=... or make them "
            "constant symbols with values in params"
        )
    M = _real(eqs.M).applyfunc(tidy)
    F = _real(eqs.F).applyfunc(tidy)
    g = _real(eqs.g)
    BT = F.jacobian(sp.Matrix(u))
    if any(s in BT.free_symbols for s in u):
        raise ModelError("the controls must enter the forcing linearly (no products of controls, no functions of them)")
    missing = [s.name for j, s in enumerate(u) if all(e == 0 for e in BT[:, j])]
    if missing:
        raise ModelError(f"the controls {missing} do not appear in the forcing of the mechanics model; check the loads")
    f = F.xreplace(dict.fromkeys(u, 0)).applyfunc(tidy)
    common = dict(params=params, reference=reference, initial_guess=initial_guess, name=name)
    if load is None:
        if outputs is None:
            raise ModelError("give outputs=[...] (a ServoProblem in minimal coordinates) or load=[...] (a CraneProblem)")
        s = sp.Matrix([_real(e) for e in outputs])
        rates = {str(v) for v in s.free_symbols if v.name.endswith(("_dot", "_ddot"))}
        if rates:
            raise ModelError(f"the outputs must depend on the coordinates only, they contain {sorted(rates)}")
        if g.shape[0]:  # closed loops: redundant coordinates, outputs s(q)
            from .constrained import ConstrainedServoProblem

            return ConstrainedServoProblem(qs, M, f, BT.T, g, s, u, **common, **kw)
        return ServoProblem(qs, M, f, BT.T, s, u, **common, **kw)
    x = _as_symbols(load, "load coordinates")
    unknown = [s.name for s in x if s not in qs]
    if unknown:
        raise ModelError(f"load coordinates {unknown} are not coordinates of the mechanics model ({sorted(coord_names)})")
    if outputs is not None and [_real(e) for e in outputs] != list(x):
        raise ModelError("a crane's servo outputs are its load coordinates: give load=[...] and leave outputs out")
    p = tuple(s for s in qs if s not in x)
    order = [qs.index(s) for s in p + x]
    M, f, BT = M.extract(order, order), f.extract(order, [0]), BT.extract(order, list(range(len(u))))
    acting = [s.name for i, s in enumerate(x) if any(e != 0 for e in BT[len(p) + i, :])]
    if acting:
        raise ModelError(
            f"the controls act on the load coordinates {acting}; in the crane form (2a) the actuators drive "
            "the crane coordinates only"
        )
    return CraneProblem(p, x, M, f, BT[: len(p), :].T, g, u, **common, **kw)


def _listed(value, what: str):
    """``value`` as a list: one expression (coordinate, control, name) alone
    is a list of one."""
    if value is None:
        return None
    if isinstance(value, (str, sp.Basic)) and not isinstance(value, sp.MatrixBase):
        return [value]
    try:
        return list(value)
    except TypeError:
        raise ModelError(f"{what} must be an expression or a list of them, got {type(value).__name__} {value!r:.60}") from None


def _time_functions(expr) -> set:
    return set(sp.sympify(expr).atoms(sp.core.function.AppliedUndef))


def _equations(model) -> _Equations:
    """``M q'' = F - G^T lambda`` and ``g = 0`` from a mechanics object."""
    from sympy.physics.mechanics import KanesMethod, LagrangesMethod, System

    if isinstance(model, System):
        lagrange = isinstance(model.eom_method, LagrangesMethod) or (model.eom_method is None and len(model.holonomic_constraints))
        if lagrange:
            _check_speeds_for_lagrange(model)
        if model.eom_method is None:
            model.form_eoms(LagrangesMethod if lagrange else KanesMethod)
        if isinstance(model.eom_method, KanesMethod) and (len(model.q_dep) or len(model.u_dep)):
            raise ModelError(
                "Kane's method eliminated the dependent coordinates of the holonomic constraints; "
                "form the equations with system.form_eoms(LagrangesMethod) for a crane in redundant coordinates"
            )
        model = model.eom_method
    if isinstance(model, LagrangesMethod):
        return _lagrange(model)
    if isinstance(model, KanesMethod):
        return _kane(model)
    raise ModelError(
        f"from_mechanics takes a LagrangesMethod, a KanesMethod or a System of sympy.physics.mechanics, "
        f"got {type(model).__name__}"
    )


def _check_speeds_for_lagrange(system) -> None:
    """Lagrange's method differentiates the kinetic energy and the virtual
    work by the coordinates' rates ``q'``: written in other generalized
    speeds (Kane's style), both come out zero in them, and so the controls."""
    t = _time()
    rates = {q.diff(t) for q in system.q}
    others = [u for u in system.u if u not in rates]
    if others:
        names = ", ".join(_time_function_name(u) or str(u) for u in others)
        raise ModelError(
            f"the System's generalized speeds ({names}) are not the time derivatives of its coordinates, and Lagrange's "
            "method (used for its holonomic constraints) needs velocities in those derivatives: set u_ind and u_dep to "
            "[q.diff() for q in ...] and the velocities of points and frames in q.diff(), or write the model in "
            "minimal coordinates without constraints for Kane's method"
        )


def _time():
    from sympy.physics.mechanics import dynamicsymbols

    return dynamicsymbols._t


def _lagrange(lm) -> _Equations:
    if lm.eom is None:
        lm.form_lagranges_equations()
    q = list(lm.q)
    n = len(q)
    # ``LagrangesMethod`` keeps the position-level constraints it was given
    # (``coneqs`` holds their time derivatives and the nonholonomic ones).
    g = sp.Matrix(getattr(lm, "_hol_coneqs", sp.Matrix()))
    if lm.coneqs.shape[0] > g.shape[0]:
        raise ModelError("nonholonomic constraints are outside the crane form (2a)-(2c); servodae takes holonomic ones")
    # eom = M q'' - F + G^T lambda (lam_coeffs = -G): servodae's sign of (2a).
    M = sp.Matrix(lm.mass_matrix[:, :n])
    return _Equations(q, M, sp.Matrix(lm.forcing), g if g.shape[0] else sp.zeros(0, 1))


def _kane(km) -> _Equations:
    try:
        M_K, F_K = sp.Matrix(km.mass_matrix), sp.Matrix(km.forcing)
    except (AttributeError, ValueError, TypeError):
        raise ModelError("form Kane's equations first: km.kanes_equations(bodies, loads)") from None
    q, u = list(km.q), list(km.u)
    dependent = [*getattr(km, "_qdep", ()), *getattr(km, "_udep", ()), *getattr(km, "_uaux", ())]
    if dependent:
        names = ", ".join(_time_function_name(v) or str(v) for v in dependent)
        raise ModelError(
            f"Kane's method with dependent or auxiliary coordinates or speeds ({names}) is not supported; use as many "
            "independent generalized speeds as coordinates (or LagrangesMethod with holonomic constraints for a crane)"
        )
    if M_K.shape != (len(u), len(u)) or len(q) != len(u):
        raise ModelError(
            "Kane's method with dependent or auxiliary speeds is not supported; use as many independent "
            "generalized speeds as coordinates (or LagrangesMethod with holonomic constraints)"
        )
    from sympy.physics.mechanics import dynamicsymbols

    t = dynamicsymbols._t
    qd = sp.Matrix([s.diff(t) for s in q])
    kd = km.kindiffdict()
    rates = sp.Matrix([kd[v] for v in qd])  # q' = K u + k0
    K = rates.jacobian(sp.Matrix(u))
    if any(e != 0 for e in rates.xreplace(dict.fromkeys(u, 0))) or (K.free_symbols & set(u)):
        raise ModelError("the kinematic differential equations must be q' = K(q) u (linear in the speeds, no offset)")
    W = sp.eye(len(q)) if K == sp.eye(len(q)) else K.inv()  # u = W q'
    speeds = dict(zip(u, W * qd))
    M_K, F_K = M_K.xreplace(speeds), F_K.xreplace(speeds)
    M = W.T * M_K * W
    F = W.T * (F_K - M_K * W.diff(t) * qd)
    return _Equations(q, M, F, sp.zeros(0, 1))
