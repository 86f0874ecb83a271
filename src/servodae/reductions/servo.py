"""Minimal extension repeated as often as the servo problem needs (any index).

The seed reduces the index-5 crane problem in two minimal extensions: the
servo constraints first (Sect. 3.1, giving (21) in minimal coordinates), then
the hidden constraints (12b) (Sect. 3.3, giving (13)).  A chain of ``n``
masses has index ``2n + 1`` and needs ``n`` extensions.  This module applies
the same step until the DAE has index 1, for a servo problem (1a)-(1b) in
minimal coordinates:

1. Extend the position-level constraints ``K`` found so far (the servo
   constraints ``s(mu) - gamma`` first) by :func:`~.extension.extend`: add
   ``K'`` and ``K''``, turn a pivoted subset ``mu2`` into algebraic
   coordinates with dummies ``mu2_hat``, ``mu2_tilde``.
2. The *top-level* unknowns of the result are the accelerations of the
   coordinates still differential, the dummies ``mu2_tilde`` and the controls
   ``u``.  The rows that contain them -- equations of motion (1a) and ``K''``
   -- number ``f + a``, as many as the top-level unknowns.  If their
   Jacobian ``J`` with respect to them is nonsingular, the DAE has index 1:
   stop.
3. Otherwise a left null vector ``w`` of ``J`` combines the rows into an
   equation free of top-level unknowns: a *hidden constraint*.  For the
   mechanical systems here its velocity terms cancel too (checked at random
   points; a constraint on velocity level is refused), so it is a new
   position-level constraint ``h(mu, gamma, ...)``.  It replaces one equation
   of motion of its combination (as (12b) replaces the load's equations in
   the seed) and joins ``K``; go to 1.

``w`` is built fraction-free from a nonsingular block ``J_b`` chosen by
pivoting at a sample point, ``w_b^T = J[d, c] adj(J_b)``, ``w_d = -det J_b``
(the same construction as the null-space basis ``P2`` (5)).  Each extension
lowers the index by two, so round ``k`` of ``R`` rounds has index
``2 (R - k) + 1``; round 0 is the unreduced form, index ``2R + 1``
(the crane: ``R = 2``, index 5; a chain of ``n`` masses: ``R = n``).  When
coordinates stay differential at the end, the index-1 form keeps internal
dynamics (Remark 6).

The structure (which hidden constraint, which pivots) is decided at sample
points; generic rank deficiencies of ``J`` are found, a rank drop only on
the constraint manifold is not.  The approach is the classical structure
algorithm (Silverman 1969) carried out with the dummy variables of minimal
extension (Kunkel & Mehrmann, *Differential-Algebraic Equations*, 2006,
Sect. 6; Altmann & Heiland, "Simulation of multibody systems with servo
constraints through optimal control", Multibody Syst. Dyn. 40, 2017).
"""

from __future__ import annotations

import re

import numpy as np
import sympy as sp

from ..errors import ModelError
from ..problems import ServoProblem
from ..symbolic import DAE, Equation, derivative, tidy
from ..symbolic.jets import expand, trig_normal
from ..symbolic.store import stored
from .extension import _tilde, extend, pivot_columns, roles as _roles, sample_point
from .minimal import minimal_form, minimal_index5_form, minimal_split

__all__ = ["servo_forms", "servo_index3_form", "servo_exact_form"]

#: Relative size below which a pivot, a singular value or a derivative
#: counts as zero at the sample points.
_RTOL = 1e-9


def servo_forms(servo: ServoProblem) -> list[DAE]:
    """All forms of ``servo`` from the unreduced one to index 1, with their true index.

    ``forms[0]`` is (1a)-(1b), ``forms[1]`` the minimally extended (21a)-(21e)
    (the seed's labels), later rounds extend the hidden constraints; the
    last has index 1 (purely algebraic when the problem is flat).
    """
    # pure SymPy work (7 s for the double-pendulum crane): kept on disk too;
    # the pivots are chosen at sample points, so the parameter values count
    return servo.cache("_servo_forms", lambda: stored(servo, "servo_forms", lambda: _rounds(servo), with_params=True))


def servo_index3_form(servo: ServoProblem) -> DAE:
    """The reduced form of index 3, for time stepping (index 1 if no round has index 3)."""
    forms = servo_forms(servo)
    for dae in forms:
        if dae.index == 3:
            return dae
    return forms[-1]


def servo_exact_form(servo: ServoProblem) -> DAE:
    """The index-1 form: purely algebraic (the exact inverse) when the problem is flat."""
    return servo_forms(servo)[-1]


def _points(servo: ServoProblem, symbols, count: int = 2) -> list[dict]:
    pts = []
    for k in range(count):
        pt = sample_point(servo, [], seed=11 + k)
        rng = np.random.default_rng(101 + k)
        for s in symbols:
            if s not in pt:
                pt[s] = float(rng.uniform(0.4, 1.3))
        pts.append(pt)
    return pts


def _num(expr_or_mat, pt: dict) -> np.ndarray:
    return np.array(sp.sympify(expr_or_mat).xreplace(pt).evalf(), dtype=float)


def _rounds(servo: ServoProblem) -> list[DAE]:
    mu, u = list(servo.mu), list(servo.u)
    f, a = len(mu), len(u)
    d5 = minimal_index5_form(servo)
    eom = {e.row: e for e in d5.equations if e.label == "(23a)"}  # (1a), one row per coordinate
    K = [Equation("(c)", e.expr, e.row) for e in d5.equations if e.label == "(23b)"]  # s(mu) - gamma
    forms: list[DAE] = [d5]
    for rnd in range(1, f + 1):
        if rnd == 1:
            # the seed's split when the problem comes from a crane (Sect. 6.3), else by pivoting
            split = getattr(servo.crane, "minimal_split", None) if servo.crane is not None else None
            dae = minimal_form(servo, split=minimal_split(servo, split))
        else:
            base = DAE(
                f"servo problem with {len(K) - a} hidden constraint(s)",
                tuple(mu),
                tuple(u),
                list(eom.values()) + K,
                0,
                roles=_roles(servo),
                problem=servo,
                key=f"{servo.name}|servo{rnd}",
            )
            dae = extend(
                base,
                ["(c)"],
                name=f"minimally extended form, round {rnd} ({len(K)} constraints: servo (1b) and hidden)",
                index=0,
                labels=("(c')", "(c'')"),
            )
        forms.append(dae)
        hidden = _hidden_constraint(servo, dae, rnd)
        if not hidden:
            break
        for j, (row, h) in enumerate(hidden):
            del eom[row]
            K.append(Equation("(c)", h, f"h{rnd}" + (f".{j + 1}" if len(hidden) > 1 else "")))
    else:  # pragma: no cover - every round adds a constraint, at most f
        raise ModelError(f"{servo.name}: no index-1 form after {f} minimal extensions")
    R = len(forms) - 1
    out = []
    for k, dae in enumerate(forms):
        index = 2 * (R - k) + 1
        # the names of (23) and (21) say index 5 and 3, the cranes' case: say the true one
        out.append(dae.replace(index=index, name=re.sub(r"index-\d+ form", f"index-{index} form", dae.name)))
    return out


def _hidden_constraint(servo: ServoProblem, dae: DAE, rnd: int):
    """``[(row, h), ...]``: the hidden position-level constraints of ``dae``
    and the equations of motion they replace; empty when ``dae`` has index 1."""
    tildes = [s for s in dae.z if dae.roles.get(s) == "dummy" and s in {_tilde(m) for m in servo.mu}]
    top = [derivative(s, 2) for s in dae.q] + tildes + list(servo.u)
    velocity = [derivative(s) for s in dae.q] + [s for s in dae.z if dae.roles.get(s) == "dummy" and s not in tildes]
    topset = set(top)
    idx = [i for i, e in enumerate(dae.equations) if e.expr.free_symbols & topset]
    rows = sp.Matrix([dae.equations[i].expr for i in idx])
    J = rows.jacobian(sp.Matrix(top))
    allsyms = sorted(J.free_symbols | rows.free_symbols, key=str)
    pts = _points(servo, allsyms)
    Jn = _num(J, pts[0])
    sv = np.linalg.svd(Jn, compute_uv=False)
    rank = int(np.sum(sv > _RTOL * max(sv.max(initial=0.0), 1e-300)))
    if rank == Jn.shape[0]:
        return []
    # a numeric basis of the left null space; pivot rows D among the equations of motion
    _, sv_all, Vt = np.linalg.svd(Jn.T)
    nu = Jn.shape[0] - rank
    N = Vt[-nu:].T  # (rows, nu), N^T J = 0
    motion = [k for k in range(len(idx)) if dae.equations[idx[k]].label in ("(21a)", "(21b)", "(23a)")]
    if len(motion) < nu:
        raise ModelError(
            f"{servo.name}: the constraints and their derivatives are dependent (round {rnd}); "
            "the servo constraints s(mu) = gamma must be independent (check the outputs s)"
        )
    D = [motion[i] for i in _pivot_columns(N[motion, :].T)]
    W = N @ np.linalg.inv(N[D, :])  # column j: 1 at D[j], 0 at the other pivots
    found = []
    for j, d in enumerate(D):
        b = [k for k in range(len(idx)) if k not in D and abs(W[k, j]) > 1e-8 * np.max(np.abs(W[:, j]))]
        found.append((dae.equations[idx[d]].row, _combination(servo, dae, rnd, J, rows, top, velocity, pts, Jn, d, b, idx)))
    return found


def _combination(servo, dae, rnd, J, rows, top, velocity, pts, Jn, d, b, idx) -> sp.Expr:
    """The fraction-free combination of row ``d`` with rows ``b`` free of the top-level unknowns."""
    if b:
        cols = _pivot_columns(Jn[b, :])
        Jb = J.extract(b, cols)
        Jd = J.extract([d], cols)
        det = expand(Jb.det(method="berkowitz"))
        wb = (Jd * Jb.adjugate(method="berkowitz")).applyfunc(expand)
        h = -det * rows[d] + sum((wb[0, j] * rows[b[j]] for j in range(len(b))), sp.S.Zero)
    else:
        det = sp.S.One
        h = rows[d]
    h = expand(h.xreplace({s: 0 for s in top}))
    h = _without_factors_of(tidy(h), tidy(det))
    hats = sorted(h.free_symbols & {s for s in velocity if s in dae.dummies}, key=str)
    if hats:
        # velocity dummies of algebraic coordinates (a double pendulum's upper
        # rope angle rate): their values from the first derivatives K' of the
        # constraints, so that what is left depends on the differential
        # velocities only where the constraint is truly on velocity level
        h = _eliminate_hats(dae, h, velocity)
    # velocity terms must cancel identically: compare with all velocities zeroed
    hv0 = h.xreplace({s: 0 for s in velocity})
    for pt in pts:
        scale = abs(float(_num(h, pt))) + abs(float(_num(hv0, pt))) + 1.0
        if abs(float(_num(h - hv0, pt))) > 1e-7 * scale:
            raise ModelError(
                f"{servo.name}: round {rnd} of minimal extension finds a hidden constraint on velocity level "
                f"(from the equation of motion for {dae.equations[idx[d]].row}); servodae extends position-level constraints only"
            )
    h = tidy(expand(hv0))
    if h == 0:  # pragma: no cover - a zero combination means a dependent system
        raise ModelError(f"{servo.name}: the equations of motion are dependent (round {rnd})")
    return h


def _eliminate_hats(dae: DAE, h: sp.Expr, velocity) -> sp.Expr:
    """``h`` with every velocity dummy replaced through ``K' = 0`` (linear in
    them): the numerator, without the factors of the determinant."""
    first = [e.expr for e in dae.equations if e.label in ("(21d)", "(c')")]
    hats = [s for s in velocity if s in dae.dummies]
    Kp = sp.Matrix(first)
    A = Kp.jacobian(sp.Matrix(hats))
    rest = Kp.xreplace({s: 0 for s in hats})
    det = expand(A.det(method="berkowitz"))
    adj = A.adjugate(method="berkowitz")
    # A hats + rest = 0  ->  det * hats = -adj rest
    scaled = (-adj * rest).applyfunc(expand)
    degree = max(sp.Poly(h, *hats).total_degree(), 1) if h.free_symbols & set(hats) else 0
    # h is polynomial in the hats: multiply by det^degree and substitute det * hat
    poly = sp.Poly(h, *hats)
    out = sp.S.Zero
    for monom, coeff in poly.terms():
        term = coeff * det ** (degree - sum(monom))
        for e, s in zip(monom, range(len(hats))):
            term *= scaled[s] ** e
        out += term
    return _without_factors_of(tidy(expand(out)), tidy(det))


def _without_factors_of(h: sp.Expr, det: sp.Expr) -> sp.Expr:
    """``h`` with the factors it shares with the fraction-free multiplier ``det``.

    ``h = det * (the combination with J_b^-1)``: a factor of ``det`` (the
    rotary crane's ``l sin(theta2) + s``, ``sin(theta2)``, ...) would make the
    hidden constraint degenerate where it vanishes, e.g. with the load at rest
    below the trolley.  Factored over the symbols and the trigonometric
    functions as generators.
    """
    if det.is_number:
        return h
    h, det = trig_normal(h, lower=sp.cos), trig_normal(det, lower=sp.cos)  # cos^k through sin
    try:
        _, dfac = sp.factor_list(det)
        coeff, hfac = sp.factor_list(h)
    except sp.PolynomialError:  # pragma: no cover - not polynomial in any generators
        return h
    spurious = {expand(f) for f, _ in dfac} | {expand(-f) for f, _ in dfac}
    kept = [f**k for f, k in hfac if expand(f) not in spurious]
    return expand(coeff * sp.Mul(*kept)) if kept else h


def _pivot_columns(A: np.ndarray) -> list[int]:
    """Columns of a full-row-rank numeric block (complete pivoting)."""
    cols, rank = pivot_columns(A, _RTOL)
    if rank < A.shape[0]:
        raise ModelError("singular block in the hidden-constraint combination")
    return cols
