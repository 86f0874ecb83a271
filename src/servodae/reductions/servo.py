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

The structure (the rank of ``J``, which hidden constraint, which pivots) is
decided at generic points (:mod:`.generic`: random coordinates, velocities
and reference derivatives, rows and columns scaled; the largest rank of
Kunkel and Mehrmann's generic-rank argument), not at the initial guess
alone; the choices at the initial guess are kept where they hold at the
random points too.  The random points are not on the constraint manifold: a
rank drop only there is not found.  The approach is the classical structure
algorithm (Silverman 1969) carried out with the dummy variables of minimal
extension (Kunkel & Mehrmann, *Differential-Algebraic Equations*, 2006,
Sect. 6; Altmann & Heiland, "Simulation of multibody systems with servo
constraints through optimal control", Multibody Syst. Dyn. 40, 2017).
"""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import sympy as sp

from ..errors import ModelError
from ..problems import ServoProblem
from ..symbolic import DAE, Equation, derivative, tidy
from ..symbolic.jets import expand, trig_normal
from ..symbolic.store import stored
from .extension import _tilde, extend, pivot_columns, roles as _roles, sample_point
from .generic import RTOL, block_is_generic, equilibrate, evaluate, generic_points, generic_rank, magnitude, scaled_pivots, scaled_rank
from .minimal import minimal_form, minimal_index5_form, minimal_split

__all__ = ["servo_forms", "servo_index3_form", "servo_exact_form"]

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
    and the equations of motion they replace; empty when ``dae`` has index 1.

    The rank of ``J`` is its generic rank (:mod:`.generic`: the largest at
    random points near the operating point, rows and columns scaled): at
    the operating point alone -- the load at rest below the trolley -- a
    double pendulum's ``J`` loses rank and two hidden constraints would be
    taken for one round's.  The combinations are chosen at the operating
    point when its rank is the generic one and each combination is a
    dependency at every random point too, else at a random point.
    """
    tildes = [s for s in dae.z if dae.roles.get(s) == "dummy" and s in {_tilde(m) for m in servo.mu}]
    top = [derivative(s, 2) for s in dae.q] + tildes + list(servo.u)
    velocity = [derivative(s) for s in dae.q] + [s for s in dae.z if dae.roles.get(s) == "dummy" and s not in tildes]
    topset = set(top)
    idx = [i for i, e in enumerate(dae.equations) if e.expr.free_symbols & topset]
    rows = sp.Matrix([dae.equations[i].expr for i in idx])
    J = rows.jacobian(sp.Matrix(top))
    allsyms = sorted(J.free_symbols | rows.free_symbols, key=str)
    pts = _points(servo, allsyms)
    gpts = generic_points(pts[0], servo.params, seed=rnd)
    rank, _ = generic_rank(J, gpts)
    if rank == J.rows:
        return []
    nu = J.rows - rank
    motion = [k for k in range(len(idx)) if dae.equations[idx[k]].label in ("(21a)", "(21b)", "(23a)")]
    if len(motion) < nu:
        raise ModelError(
            f"{servo.name}: the constraints and their derivatives are dependent (round {rnd}); "
            "the servo constraints s(mu) = gamma must be independent (check the outputs s)"
        )
    every = list(range(J.cols))
    # first the choice at the operating point without scaling (what servodae
    # always took: the catalogue's forms stay the same), then scaled ones
    for base, scaled in [(pts[0], False), (pts[0], True)] + [(pt, True) for pt in gpts]:
        Jn = evaluate(J, base) if scaled else np.array(J.xreplace(base).evalf(), dtype=float)
        if scaled_rank(Jn) != rank:
            continue  # a non-generic point: it would show more dependencies than there are
        choice = _dependencies(Jn, motion, nu, scaled)
        if choice and all(
            block_is_generic(J.extract(b, every), gpts, len(b)) and block_is_generic(J.extract(b + [d], every), gpts, len(b)) for d, b in choice
        ):
            break
    else:  # pragma: no cover - a generic rank is attained at a generic point
        raise ModelError(f"{servo.name}: no combination of the equations of round {rnd} is free of the accelerations at random points")
    found = []
    for d, b in choice:
        found.append((dae.equations[idx[d]].row, _combination(servo, dae, rnd, J, rows, top, velocity, gpts, Jn, d, b, idx)))
    return found


def _dependencies(Jn: np.ndarray, motion: list[int], nu: int, scaled: bool = True):
    """``[(d, b), ...]``: ``nu`` rows ``d`` among the equations of motion and
    the rows ``b`` each depends on, from a left null basis of ``Jn``
    (``scaled``: of the equilibrated ``Jn``, weights compared in scaled
    rows); ``None`` if the null basis does not pivot on the equations of
    motion."""
    Js = equilibrate(Jn)[0] if scaled else Jn
    _, _, Vt = np.linalg.svd(Js.T)
    N = Vt[Js.shape[0] - nu :].T  # (rows, nu), N^T Js = 0
    # the weights are compared as they are: scaling them would blow a weight of round-off up to one
    cols, r = pivot_columns(N[motion, :].T, RTOL)
    if r < nu:
        return None
    D = [motion[i] for i in cols]
    W = N @ np.linalg.inv(N[D, :])  # column j: 1 at D[j], 0 at the other pivots
    out = []
    for j, d in enumerate(D):
        b = [k for k in range(Jn.shape[0]) if k not in D and abs(W[k, j]) > 1e-8 * np.max(np.abs(W[:, j]))]
        out.append((d, b))
    return out


def _combination(servo, dae, rnd, J, rows, top, velocity, pts, Jn, d, b, idx) -> sp.Expr:
    """The fraction-free combination of row ``d`` with rows ``b`` free of the top-level unknowns."""
    if b:
        cols = _block_columns(J, b, Jn, pts)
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
    # velocity terms must cancel identically: their sum at random points is
    # round-off of the sum of their sizes (no absolute floor: units free)
    hv0 = h.xreplace({s: 0 for s in velocity})
    rest = expand(h - hv0)
    for pt in pts:
        value, size = magnitude(rest, _with(pt, rest))
        if abs(value) > 1e-7 * size:
            raise ModelError(
                f"{servo.name}: round {rnd} of minimal extension finds a hidden constraint on velocity level "
                f"(from the equation of motion for {dae.equations[idx[d]].row}); servodae extends position-level constraints only"
            )
    h = tidy(expand(hv0))
    if h == 0:  # pragma: no cover - a zero combination means a dependent system
        raise ModelError(f"{servo.name}: the equations of motion are dependent (round {rnd})")
    return h


def _with(pt: dict, expr) -> dict:
    """``pt`` with values of size one for the symbols of ``expr`` it lacks (dummies eliminated above)."""
    missing = sorted(sp.sympify(expr).free_symbols - set(pt), key=str)
    if not missing:
        return pt
    rng = np.random.default_rng(len(missing))
    return {**pt, **{s: float(rng.uniform(0.3, 1.0)) for s in missing}}


def _block_columns(J: sp.Matrix, b: list[int], Jn: np.ndarray, pts: list[dict]) -> list[int]:
    """Columns of a block of rows ``b`` of ``J`` nonsingular at every random
    point: complete pivoting on the equilibrated rows at the chosen point,
    else at the random points."""
    candidates = [pivot_columns(Jn[b, :], RTOL), scaled_pivots(Jn[b, :])]  # unscaled first: the forms of before
    candidates += [scaled_pivots(evaluate(J.extract(b, list(range(J.cols))), pt)) for pt in pts]
    for cols, rank in candidates:
        if rank == len(b) and block_is_generic(J.extract(b, cols), pts):
            return _atomic_determinant(J, b, cols, pts)
    raise ModelError("singular block in the hidden-constraint combination")  # pragma: no cover - checked by the caller


def _atomic_determinant(J: sp.Matrix, b: list[int], cols: list[int], pts: list[dict]) -> list[int]:
    """``cols``, or columns whose block of rows ``b`` has a determinant of
    atomic factors (symbols, sines, cosines) when that of ``cols`` has a
    compound one and such a block exists.

    The multiplier ``det J_b`` of the combination can bring a factor into
    the hidden constraint that :func:`_without_factors_of` cannot take out:
    the double pendulum's ``cos(phi1 - phi2) = cos cos + sin sin`` is a
    factor of no polynomial normal form in the sines and cosines (with
    ``L2 = 1.5`` the pivots at rest pick that block, and the next extension
    of the degenerate constraint finds no further hidden constraint); an
    atomic factor (``l``, ``sin(phi2)``) always comes out.
    """
    if _atomic(J.extract(b, cols)):
        return cols
    k = len(b)
    if math.comb(J.cols, k) > 120:
        return cols
    for alt in itertools.combinations(range(J.cols), k):
        block = J.extract(b, list(alt))
        if _atomic(block) and block_is_generic(block, pts):
            return list(alt)
    return cols


def _atomic(block: sp.Matrix) -> bool:
    det = trig_normal(block.det(method="berkowitz"), lower=sp.cos)
    if det == 0:
        return False
    try:
        _, factors = sp.factor_list(det)
    except sp.PolynomialError:  # pragma: no cover - not polynomial in any generators
        return False
    return all(f.is_Symbol or (isinstance(f, (sp.sin, sp.cos)) and f.args[0].is_Symbol) for f, _ in factors)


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
    out, removed = _strip(h, det, sp.cos)  # cos^k through sin
    # a factor such as cos(phi1 - phi2) = cos cos + sin sin of the double
    # pendulum's rope angles shows in only one of the two normal forms
    # (L2 = 1.5 with the other: a constraint degenerate where the ropes are
    # perpendicular, whose next extension finds no further hidden constraint)
    alt, more = _strip(h, det, sp.sin)
    return alt if more > removed else out


def _strip(h: sp.Expr, det: sp.Expr, lower) -> tuple[sp.Expr, int]:
    """``h`` in the trigonometric normal form of ``lower`` without the factors of ``det``, and the degree removed."""
    h, det = trig_normal(h, lower=lower), trig_normal(det, lower=lower)
    try:
        _, dfac = sp.factor_list(det)
        coeff, hfac = sp.factor_list(h)
    except sp.PolynomialError:  # pragma: no cover - not polynomial in any generators
        return h, 0
    spurious = {expand(f) for f, _ in dfac} | {expand(-f) for f, _ in dfac}
    kept = [f**k for f, k in hfac if expand(f) not in spurious]
    removed = sum(sp.Poly(f).total_degree() * k for f, k in hfac if expand(f) in spurious)
    return (expand(coeff * sp.Mul(*kept)) if kept else h), removed
