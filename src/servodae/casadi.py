"""Reduced forms and the exact inverse as CasADi functions.

For optimal control, MPC or a user's own solver, :func:`export` turns a
reduced form of a servo-constraint problem into CasADi ``Function`` objects
(SX graphs, so they can be embedded in an ``Opti`` problem, differentiated
by CasADi's AD and code-generated):

* ``residual(y, yp, gamma, par) -> F`` -- the DAE ``0 = F(y, y', t)`` in the
  layout of servodae's compiled kernels (:mod:`servodae.codegen.kernels`):
  ``y = (q, q_dot, z)``, ``yp = (q', q_dot')``, the first ``len(q)`` rows
  the kinematic relations ``q' - q_dot``, then the labelled equations of
  the form (e.g. (25a)-(25c));
* ``jacobian(y, yp, gamma, par) -> (dF/dy, dF/dyp)``, derived by CasADi from
  the residual;
* for a differentially flat problem and its index-1 form (13a)-(13d) (or
  the last minimal extension of a :class:`~servodae.ServoProblem`), the
  exact inverse ``inverse(gamma, par) -> (q, q_dot, q_ddot, u)``: the
  coordinates, their derivatives and the controls as closed-form functions
  of the t-jets of the reference, and ``conditions(gamma, par)``, the
  problem's admissibility conditions (positive when admissible, e.g. the
  cable force ``lambda*l``);
* ``inverse_near(gamma, par, q_ref)``, the same with each angle on the turn
  nearest ``q_ref`` (the previous value along a path, or a branch argument
  of an optimal control problem), and :meth:`CasadiExport.along`, the
  inverse along the reference, continuous in every angle.

The SymPy expressions servodae derives are translated node by node into SX
(no expression is retyped).  The exact inverse follows the block-triangular
structure of the flat form (:func:`servodae.codegen.kernels.block_triangular`):
the position level (13b) is solved in closed form by SymPy (polynomial
equations, with ``cos(phi), sin(phi)`` of an angle as unknowns on the unit
circle, recovered by ``atan2``), on the branch servodae's exact inverse
follows from the problem's initial guess at ``t0``; the levels (13c), (13d)
and (13a) are linear in their unknowns and solved in SX.  An angle is
``phi = c + atan2(sin(phi - c), cos(phi - c))`` about a centre ``c``: the
angle at ``t0`` for ``inverse`` (continuous while the angle stays within pi
of its start, e.g. through ``phi = pi`` on a slewing maneuver that starts
near it), ``q_ref`` for ``inverse_near`` (continuous along any path sampled
finely enough), never the cut of ``atan2`` at ``+-pi``.

CasADi is an optional dependency (``pip install 'servodae[casadi]'``),
imported when :func:`export` is called.

References
----------
J. A. E. Andersson, J. Gillis, G. Horn, J. B. Rawlings, M. Diehl, "CasADi: a
software framework for nonlinear optimization and optimal control",
*Math. Program. Comput.* 11 (2019) 1-36.

R. Altmann, P. Betsch, Y. Yang, "Index reduction by minimal extension for the
inverse dynamics simulation of cranes", *Multibody Syst. Dyn.* 36 (2016)
295-321, eqs. (13), (21), (25).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
import sympy as sp

from .codegen.kernels import block_triangular
from .errors import ModelError
from .formulations import Formulation
from .reductions import get_reduction
from .symbolic import DAE, derivative, symbol

__all__ = ["CLOSED_FORM_OPS", "CasadiExport", "export", "to_sx"]

#: Largest position level (SymPy operation count) whose closed-form solution
#: is attempted: the planar and rotary cranes' have a few tens, the
#: double-pendulum crane's thousands, which would keep SymPy busy for hours.
CLOSED_FORM_OPS = 400


def _casadi():
    try:
        import casadi
    except ImportError:  # pragma: no cover - exercised only without casadi
        raise ImportError("servodae.casadi needs CasADi: pip install 'servodae[casadi]' (or pip install casadi)") from None
    return casadi


@dataclass
class CasadiExport:
    """The CasADi functions of one reduced form.

    Attributes
    ----------
    dae : DAE
        The exported form.
    residual : casadi.Function
        ``(y, yp, gamma, par) -> F``, shapes ``(n,), (2 nq,), (n_gamma,),
        (n_par,) -> (n,)``; rows named in :attr:`equation_names`.
    jacobian : casadi.Function
        ``(y, yp, gamma, par) -> (Jy, Jyp)``, shapes ``(n, n)``, ``(n, 2 nq)``.
    inverse : casadi.Function or None
        Flat problems and their purely algebraic form only:
        ``(gamma, par) -> (q, q_dot, q_ddot, u)``, the coordinates (``p`` of
        a crane, ``mu`` of a servo problem), their first and second
        derivatives and the controls; an angle within pi of its value at
        ``t0``.
    inverse_near : casadi.Function or None
        With :attr:`inverse`: ``(gamma, par, q_ref) -> (q, q_dot, q_ddot,
        u)``, ``q_ref`` of shape ``(nq,)`` in the layout of ``q``: each
        angle on the turn nearest its entry of ``q_ref`` (the other entries
        are not used).
    conditions : casadi.Function or None
        With :attr:`inverse`: ``(gamma, par) -> c``, the problem's
        admissibility conditions (admissible where every ``c_i > 0``),
        named in :attr:`condition_names`.
    y_names, yp_names, gamma_names, param_names, equation_names : list of str
        The layouts.  ``gamma_names`` are the reference jets
        ``(gamma, gamma', ...)``, component-wise per order.
    coordinate_names, control_names, condition_names : list of str
        The outputs of :attr:`inverse` and :attr:`conditions`.
    angle_names : list of str
        The coordinates that are angles (recovered by ``atan2``): their
        branch is chosen by :attr:`inverse_near`.
    params : ndarray
        The problem's parameter values in the layout of ``par``.
    """

    dae: DAE
    residual: Any
    jacobian: Any
    y_names: list
    yp_names: list
    gamma_names: list
    param_names: list
    equation_names: list
    params: np.ndarray
    inverse: Any = None
    conditions: Any = None
    inverse_near: Any = None
    coordinate_names: list = field(default_factory=list)
    control_names: list = field(default_factory=list)
    condition_names: list = field(default_factory=list)
    angle_names: list = field(default_factory=list)

    def jets(self, t) -> np.ndarray:
        """The problem's reference jets at times ``t`` in the layout of ``gamma``, shape (len(t), n_gamma)."""
        problem = self.dae.problem
        if problem is None or problem.reference is None:
            raise ModelError(f"{self.dae.name} has no reference trajectory to take jets from")
        return problem.reference_jets(np.atleast_1d(np.asarray(t, dtype=float)), self.dae.gamma_order)

    def along(self, t) -> tuple:
        """The exact inverse along the reference at the times ``t``, each
        angle continued from the previous time (from its value at ``t0``
        before the first).

        Parameters
        ----------
        t : array_like, shape (N,)
            Increasing times, fine enough that an angle turns by less than
            pi from one to the next.

        Returns
        -------
        q, q_dot, q_ddot, u : ndarray, shapes (N, nq), (N, nq), (N, nq), (N, nu)
        """
        if self.inverse_near is None:
            raise ModelError(f"{self.dae.name} has no exact inverse to evaluate (only a purely algebraic form of a problem has one)")
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ValueError(f"t must be increasing finite times, got {np.array2string(t, threshold=6)}")
        jets = self.jets(t)
        outs = [[] for _ in range(4)]
        q_ref = np.asarray(self.inverse(jets[0], self.params)[0].full()).ravel()
        for g in jets:
            vals = [np.asarray(v.full()).ravel() for v in self.inverse_near(g, self.params, q_ref)]
            q_ref = vals[0]
            for acc, v in zip(outs, vals):
                acc.append(v)
        return tuple(np.array(acc).reshape(t.size, -1) for acc in outs)


# -- SymPy -> SX ---------------------------------------------------------------
_UNARY = {
    sp.sin: "sin",
    sp.cos: "cos",
    sp.tan: "tan",
    sp.exp: "exp",
    sp.log: "log",
    sp.asin: "asin",
    sp.acos: "acos",
    sp.atan: "atan",
    sp.sinh: "sinh",
    sp.cosh: "cosh",
    sp.tanh: "tanh",
    sp.Abs: "fabs",
    sp.sign: "sign",
}


def to_sx(exprs, values: dict):
    """Translate SymPy expressions into CasADi SX, node by node.

    Parameters
    ----------
    exprs : sequence of sympy.Expr
    values : dict
        Every free symbol -> the SX (or number) it stands for.

    Returns
    -------
    list of casadi.SX
        One scalar per expression; a subexpression shared by the SymPy trees
        is translated once and shared in the SX graph.

    Raises
    ------
    ModelError
        For a symbol without a value or a function CasADi has no counterpart of.

    Examples
    --------
    >>> import casadi as ca
    >>> x = sp.Symbol("x")
    >>> X = ca.SX.sym("x")
    >>> f = ca.Function("f", [X], to_sx([sp.sin(x) ** 2 + sp.Rational(1, 2)], {x: X}))
    >>> round(float(f(0.3)), 12) == round(math.sin(0.3) ** 2 + 0.5, 12)
    True
    """
    ca = _casadi()
    memo: dict = {}

    def go(e):
        if e in memo:
            return memo[e]
        if e.is_Symbol:
            if e not in values:
                raise ModelError(f"symbol {e} has no value in the CasADi export (not a variable, reference jet or parameter)")
            out = values[e]
        elif e.is_Number or e in (sp.pi, sp.E):
            out = float(e)
        elif e.is_Add:
            out = 0
            for a in e.args:
                out = out + go(a)
        elif e.is_Mul:
            out = 1
            for a in e.args:
                out = out * go(a)
        elif e.is_Pow:
            b, x = e.args
            if x == sp.Rational(1, 2):
                out = ca.sqrt(go(b))
            elif x.is_Integer and int(x) == -1:
                out = 1 / go(b)
            elif x.is_Integer:
                out = ca.constpow(go(b), int(x)) if int(x) > 0 else 1 / ca.constpow(go(b), -int(x))
            else:
                out = go(b) ** go(x)
        elif e.func in _UNARY:
            out = getattr(ca, _UNARY[e.func])(go(e.args[0]))
        elif e.func == sp.atan2:
            out = ca.atan2(go(e.args[0]), go(e.args[1]))
        elif e.func in (sp.Max, sp.Min):
            op = ca.fmax if e.func == sp.Max else ca.fmin
            out = go(e.args[0])
            for a in e.args[1:]:
                out = op(out, go(a))
        else:
            raise ModelError(f"the CasADi export cannot translate {e.func.__name__} (in {e}); write the model with elementary functions")
        memo[e] = out
        return out

    return [go(sp.sympify(e)) for e in exprs]


def _sym_vector(ca, name: str, names: list):
    return ca.SX.sym(name, len(names)) if names else ca.SX(0, 1)


def _entries(v, k: int) -> list:
    return [v[i] for i in range(k)]


# -- export ---------------------------------------------------------------------
def export(problem, form: str | DAE = "flat") -> CasadiExport:
    """CasADi functions of a reduced form of ``problem``.

    Parameters
    ----------
    problem : CraneProblem or ServoProblem or None
        The problem (its parameter values go to :attr:`CasadiExport.params`).
        When ``form`` is a DAE, the DAE's own problem is used (``None`` for a
        DAE that does not come from a problem; :attr:`CasadiExport.params`
        are then zeros, to be replaced by the caller's values).
    form : str or DAE, optional
        A key of :data:`servodae.reductions.REDUCTIONS` (``"flat"``,
        ``"redundant"``, ``"minimal"``, ``"projection"``, ``"index5"``, ...)
        or a :class:`~servodae.DAE`.  Default ``"flat"``.

    Returns
    -------
    CasadiExport
        With :attr:`~CasadiExport.inverse` for a purely algebraic form of a
        problem.

    Raises
    ------
    ModelError
        When ``problem`` is not a problem (and ``form`` not a DAE), when the
        problem lacks what the form needs, or the position level of
        the flat form has no closed-form solution, or is larger than
        :data:`CLOSED_FORM_OPS` (then use ``residual`` with a CasADi
        ``rootfinder``).

    Examples
    --------
    The exact controls of the planar crane at rest, holding the load:

    >>> import servodae, servodae.casadi
    >>> crane = servodae.models.planar()
    >>> ex = servodae.casadi.export(crane, "flat")
    >>> q, qd, qdd, u = ex.inverse(ex.jets([0.0])[0], ex.params)
    >>> [round(float(v), 6) for v in u.full().ravel()]   # F_t, M_w: -m g r = -98.1 N m
    [0.0, -98.1]
    """
    ca = _casadi()
    if isinstance(form, DAE):
        dae = form
    else:
        from .problems.base import ProblemBase

        if not isinstance(problem, ProblemBase):
            shown = "None" if problem is None else f"{type(problem).__name__} {problem!r:.40}"
            raise ModelError(
                f"casadi.export needs a servodae.CraneProblem or ServoProblem, got {shown}; pass the problem "
                "(e.g. servodae.models.planar()), or a DAE as form"
            )
        reduction = get_reduction(form)
        reduction.check(problem)
        dae = reduction.build(problem)
    y_syms = list(dae.variables)
    qp = [symbol(f"{s.name}_prime") for s in dae.q]
    yp_syms = qp + list(dae.a_)
    gam_syms = list(dae.input_symbols)
    par_syms = list(dae.param_symbols)
    y = _sym_vector(ca, "y", y_syms)
    yp = _sym_vector(ca, "yp", yp_syms)
    gam = _sym_vector(ca, "gamma", gam_syms)
    par = _sym_vector(ca, "par", par_syms)
    values = dict(zip(y_syms, _entries(y, len(y_syms))))
    values.update(zip(yp_syms, _entries(yp, len(yp_syms))))
    values.update(zip(gam_syms, _entries(gam, len(gam_syms))))
    values.update(zip(par_syms, _entries(par, len(par_syms))))
    F = [qp[i] - derivative(s) for i, s in enumerate(dae.q)] + [e.expr for e in dae.equations]
    r = ca.vertcat(*to_sx(F, values))
    args, names = [y, yp, gam, par], ["y", "yp", "gamma", "par"]
    residual = ca.Function("residual", args, [r], names, ["F"])
    jacobian = ca.Function("jacobian", args, [ca.jacobian(r, y), ca.jacobian(r, yp)], names, ["Jy", "Jyp"])
    prob = dae.problem
    params = np.asarray(prob.param_values(), dtype=float) if prob is not None else np.zeros(len(par_syms))
    out = CasadiExport(
        dae=dae,
        residual=residual,
        jacobian=jacobian,
        y_names=[s.name for s in y_syms],
        yp_names=[s.name for s in yp_syms],
        gamma_names=[s.name for s in gam_syms],
        param_names=[s.name for s in par_syms],
        equation_names=[f"kinematic relation {s.name}' = {s.name}_dot" for s in dae.q] + dae.labels(),
        params=params,
    )
    if dae.purely_algebraic and prob is not None:
        _add_inverse(out, ca, gam, par, values)
    return out


def _add_inverse(out: CasadiExport, ca, gam, par, values: dict) -> None:
    """The exact inverse of a flat form, block by block (13b), (13c), (13d), (13a)."""
    dae, problem = out.dae, out.dae.problem
    blocks = block_triangular(dae)
    if blocks is None:
        raise ModelError(f"{dae.name}: the equations have no block-triangular structure; the exact inverse is not exported")
    coords = list(problem.driven_coordinates)
    q_ref = _sym_vector(ca, "q_ref", coords)
    centres, angles = [], []  # q_ref entries -> their value at t0; the angles among the coordinates
    known = {s: values[s] for s in list(dae.input_symbols) + list(dae.param_symbols)}
    for rows, cols in blocks:
        unknowns = [dae.z[j] for j in cols]
        eqs = [dae.equations[i].expr for i in rows]
        jac = sp.Matrix(eqs).jacobian(sp.Matrix(unknowns))
        if not (jac.free_symbols & set(unknowns)):
            # linear in the block's unknowns: J w = -F(w = 0)
            zero = {s: 0.0 for s in unknowns}
            A = ca.vertcat(*[ca.horzcat(*to_sx(list(jac.row(i)), {**known, **zero})) for i in range(jac.rows)])
            b = ca.vertcat(*to_sx(eqs, {**known, **zero}))
            w = ca.solve(A, -b)
            known.update({s: w[k] for k, s in enumerate(unknowns)})
        else:
            for s, part in zip(unknowns, _closed_form(problem, dae, eqs, unknowns)):
                if not isinstance(part, _Angle):
                    known[s] = to_sx([part], known)[0]
                    continue
                C, S = to_sx([part.cos, part.sin], known)
                if s in coords:  # the turn nearest q_ref; inverse: nearest the angle at t0
                    c = q_ref[coords.index(s)]
                    centres.append((coords.index(s), part.at_t0))
                    angles.append(s)
                else:
                    c = part.at_t0
                known[s] = c + ca.atan2(S * ca.cos(c) - C * ca.sin(c), C * ca.cos(c) + S * ca.sin(c))
    # the physical quantities: dummies stand for the derivatives (minimal extension)
    rel = {meaning: dummy for dummy, meaning in dae.dummies.items()}

    def value(s):
        s = rel.get(s, s)
        if s not in known:
            raise ModelError(f"{dae.name}: {s} is not an unknown of the form")
        return known[s]

    q = ca.vertcat(*[value(s) for s in coords])
    qd = ca.vertcat(*[value(derivative(s)) for s in coords])
    qdd = ca.vertcat(*[value(derivative(s, 2)) for s in coords])
    u = ca.vertcat(*[value(s) for s in problem.u])
    names = ["q", "q_dot", "q_ddot", "u"]
    near = ca.Function("inverse_near", [gam, par, q_ref], [q, qd, qdd, u], ["gamma", "par", "q_ref"], names)
    at_t0 = np.zeros(len(coords))
    for k, v in centres:
        at_t0[k] = v
    out.inverse_near = near
    out.inverse = ca.Function("inverse", [gam, par], near(gam, par, ca.DM(at_t0)), ["gamma", "par"], names)
    out.angle_names = [s.name for s in angles]
    out.coordinate_names = [s.name for s in coords]
    out.control_names = [s.name for s in problem.u]
    # the admissibility conditions, resolved to this form's unknowns as for the compiled outputs
    conds = list(getattr(problem, "conditions", ()))
    ns = SimpleNamespace(crane=problem, dae=dae, servo=None)  # the flat form is in the problem's own coordinates
    rel_all = Formulation._relations(ns)
    exprs = [Formulation._resolve(c.expr, rel_all) for c in conds]
    vals = to_sx(exprs, known) if exprs else []
    c_near = ca.Function("conditions_near", [gam, par, q_ref], [ca.vertcat(*vals) if vals else ca.SX(0, 1)])
    out.conditions = ca.Function("conditions", [gam, par], [c_near(gam, par, ca.DM(at_t0))], ["gamma", "par"], ["c"])
    out.condition_names = [c.quantity for c in conds]


@dataclass
class _Angle:
    """An angle of the closed-form position level: its cosine and sine, and
    its value at ``t0`` on the branch of the initial guess."""

    cos: Any
    sin: Any
    at_t0: float


def _closed_form(problem, dae: DAE, eqs: list, unknowns: list) -> list:
    """Closed-form solution of the position level for ``unknowns``, on the
    branch nearest to the problem's initial guess at ``t0``: per unknown an
    expression, or an :class:`_Angle`."""
    # cos(phi), sin(phi) of an angle become unknowns on the unit circle
    rep, unk, circle, angles = {}, [], [], {}
    for s in unknowns:
        if any(e.has(sp.sin(s)) or e.has(sp.cos(s)) for e in eqs):
            C, S = sp.Dummy(f"cos_{s.name}", real=True), sp.Dummy(f"sin_{s.name}", real=True)
            rep[sp.cos(s)], rep[sp.sin(s)] = C, S
            unk += [C, S]
            circle.append(C**2 + S**2 - 1)
            angles[s] = (C, S)
        else:
            unk.append(s)
    system = [e.xreplace(rep) for e in eqs] + circle
    remedy = "use the exported residual with a CasADi rootfinder instead"
    size = sum(sp.count_ops(e) for e in system)
    if size > CLOSED_FORM_OPS:
        raise ModelError(
            f"{dae.name}: the position level in {[s.name for s in unknowns]} is too large for a closed-form "
            f"solution ({size} operations, more than {CLOSED_FORM_OPS}); {remedy}"
        )
    try:
        candidates = sp.solve(system, unk, dict=True)
    except NotImplementedError:
        candidates = []
    if not candidates:
        raise ModelError(f"{dae.name}: SymPy finds no closed-form solution of the position level for {[s.name for s in unknowns]}; {remedy}")
    sols = []
    for c in candidates:
        if any(v not in c for v in unk) or any(c[v].has(sp.RootOf) for v in unk):
            continue  # a family of solutions, or roots of a polynomial without a formula
        row = []
        for s in unknowns:
            if s in angles:
                C, S = angles[s]
                row.append((c[C], c[S]))
            else:
                row.append(c[s])
        sols.append(row)
    if not sols:
        raise ModelError(
            f"{dae.name}: the position level in {[s.name for s in unknowns]} has no closed-form solution "
            f"(SymPy gives only roots without a formula); {remedy}"
        )
    # servodae's exact inverse starts Newton from the initial guess at t0: take that branch
    point = {s: v for s, v in zip(problem.param_symbols, problem.param_values())}
    if problem.reference is None:
        raise ModelError(f"{dae.name}: the problem has no reference trajectory to choose the branch of the exact inverse at t0")
    point.update(zip(dae.input_symbols, problem.reference_jets([problem.reference.t0], dae.gamma_order)[0]))
    guess = np.array([problem.initial_guess.get(s, 1.0) for s in unknowns], dtype=float)
    best, best_dist = None, math.inf
    for row in sols:
        try:
            val = np.array([complex(sp.atan2(e[1], e[0]).xreplace(point).evalf() if isinstance(e, tuple) else sp.sympify(e).xreplace(point).evalf()) for e in row])
        except (TypeError, ValueError):
            continue
        if not np.all(np.isfinite(val)) or np.max(np.abs(val.imag)) > 1e-9 * (1 + np.max(np.abs(val))):
            continue
        val = val.real
        for k, s in enumerate(unknowns):  # an angle: the turn nearest to the guess
            if s in angles:
                val[k] += 2 * math.pi * round((guess[k] - val[k]) / (2 * math.pi))
        dist = float(np.max(np.abs(val - guess)))
        if dist < best_dist:
            best = [_Angle(e[0], e[1], float(v)) if isinstance(e, tuple) else e for e, v in zip(row, val)]
            best_dist = dist
    if best is None:
        raise ModelError(f"{dae.name}: no real solution of the position level at t0 = {problem.reference.t0:g} s; check the reference")
    return best

