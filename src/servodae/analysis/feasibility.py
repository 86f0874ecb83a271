"""Feasibility of a servo-constraint problem, checked before solving.

:func:`check_feasibility` raises the package exception that says what is
wrong, at which time, with the value at fault, in the order that gives the
clearest message:

1. **parameters** -- the mass matrix must be positive definite
   (:class:`~servodae.ParameterError`);
2. **reference smoothness** -- ``gamma`` needs continuous derivatives up to
   the relative degree 4 of the crane's servo constraints, which the flat
   solution (13a)-(13d) uses (:class:`~servodae.TrajectorySmoothnessError`);
3. **reference-only factors of det H_bar** -- the irreducible factors of
   ``det H_bar(t, p)`` (8) that depend on the reference alone, e.g.
   ``g + z''_d`` for both cranes of the seed (:func:`~servodae.analysis.det_factors`).
   Assumption 1 needs them nonzero, and being continuous in ``t`` they must
   keep the sign they have at ``t0``.  When such a factor is a constant
   multiple of a component of the force the cable exerts on the load,
   ``M2 gamma'' - f2(gamma, gamma')`` (load equation (25b)), its sign change
   turns that force around: the model's force condition (``lambda * l > 0``,
   the cable cannot push) fails (:class:`~servodae.InfeasibleTrajectoryError`);
   otherwise Assumption 1 fails (:class:`~servodae.AssumptionError`).  No
   solve is needed, so the message can give the reference quantity:
   ``cable force lambda*l would turn negative at t = 0.092851 s: g + z''_d = -65.2 <= 0 at t = 0.311018 s ...``
   (decided exactly, from the roots of the factor on each piece of a
   piecewise-polynomial reference, not at sample times);
4. **the model's conditions** (:attr:`CraneProblem.conditions`, e.g. rope
   length ``l > 0`` and cable force ``lambda * l > 0``) along the flat
   solution (:class:`~servodae.InfeasibleTrajectoryError`).  Where Newton's
   method breaks down on the way (a condition or a factor of ``det H_bar``
   reaching zero, e.g. the load rising to the rail or the trolley passing
   the slewing axis), the message names the quantity that went to zero;
5. **Assumption 1** along the flat solution, by the check that
   ``servodae analyze`` reports (:func:`~servodae.check_assumption1`):
   ``G2``, ``P2`` (5) and ``H_bar`` (8) of full rank, ``P_bar`` (9)
   invertible -- condition number below
   :data:`~servodae.analysis.assumption1.COND_LIMIT` and no factor of its
   determinant changing sign (:class:`~servodae.AssumptionError`);
6. **mass matrix** ``M1(p)`` positive definite along the motion, not only at
   the initial guess: the same check, but the remedy is in the parameters
   (:class:`~servodae.ParameterError`).

References
----------
Seed paper, Assumption 1 and Proposition 1 (Sect. 3.2.1), eqs. (5)-(9),
(13a)-(13d), (25b); Sect. 6.1 (``l > 0`` and ``g + z''_d > 0`` for the
overhead crane).
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from ..errors import AssumptionError, ConvergenceError, InfeasibleTrajectoryError, ModelError, ParameterError
from ..problems import GAMMA_ORDER, Condition, CraneProblem
from ..reference import FlatReference
from ..symbolic import matrix_function as _matrix_function
from .assumption1 import COND_LIMIT, Assumption1Report, _solved_prefix, check_assumption1, det_factors

__all__ = ["check_feasibility"]

#: Default number of check times on [t0, tf] (the breakpoints of gamma are added).
N_TIMES = 2001

#: A condition or factor counts as "going to zero" before a breakdown of the
#: flat solution when its last value is below this fraction of its largest.
_VANISHING = 0.05


# --- evaluation ---------------------------------------------------------------------


def _evaluate(crane: CraneProblem, expr, vals: dict, jets: np.ndarray):
    """``expr`` (in p, x, velocities, lambda, reference jets, parameters) at the
    times of ``jets`` (shape (T, 5a)), with solution quantities from ``vals`` by name."""
    gam = {s: jets[:, i] for i, s in enumerate(crane.gamma_symbols)}
    free = expr.free_symbols if isinstance(expr, sp.MatrixBase) else sp.sympify(expr).free_symbols
    args = sorted(free, key=lambda s: s.name)
    data = []
    for s in args:
        if s in gam:
            data.append(gam[s])
        elif s.name in vals:
            data.append(np.asarray(vals[s.name], dtype=float))
        elif s in crane.params:
            data.append(np.full(jets.shape[0], crane.params[s]))
        else:
            raise ModelError(f"{expr} contains {s}, which is neither a solution quantity, a reference jet nor a parameter")
    if not args:
        data = [np.zeros(jets.shape[0])]
        args = [sp.Dummy()]
    if isinstance(expr, sp.MatrixBase):
        return _matrix_function(args, expr)(*data)
    return _matrix_function(args, sp.Matrix([expr]))(*data)[:, 0, 0]


# --- the checks ---------------------------------------------------------------------


def _at(t: float) -> str:
    return f"t = {t:.6g} s"


def _times(crane: CraneProblem, times) -> np.ndarray:
    ref = crane.reference
    if times is None:
        bps = np.asarray(getattr(ref, "breakpoints", [ref.t0, ref.tf]), dtype=float)
        return np.union1d(np.linspace(ref.t0, ref.tf, N_TIMES), bps)
    t = np.atleast_1d(np.asarray(times, dtype=float))
    if t.ndim != 1 or t.size == 0:
        raise ParameterError(f"times must be a non-empty 1-D array, got shape {np.shape(times)}")
    if not np.all(np.isfinite(t)):
        raise ParameterError("times contain NaN or inf; pass finite times")
    return np.unique(t)


def _check_reference(crane) -> None:
    """The reference is as smooth as the exact inverse needs: the order of
    its jets in the index-1 form (the relative degree of the servo
    constraints, 4 for the seed's cranes (13))."""
    if crane.reference is None:
        raise ModelError(f"problem {crane.name!r} has no reference trajectory; set one with with_reference()")
    from ..formulations import formulation

    order = formulation(crane, "flat").gamma_order
    crane.reference.require(
        order,
        f"the servo constraints of {crane.name!r} (relative degree {order}, index {order + 1}, used by the exact inverse)",
    )


def _force_condition(crane: CraneProblem) -> Condition | None:
    """The model's condition on a constraint force (the one involving the multipliers)."""
    for c in crane.conditions:
        if sp.sympify(c.expr).free_symbols & set(crane.lam):
            return c
    return None


# --- reference-only factors, decided exactly on piecewise polynomials ----------------

#: A value of a factor within this fraction of its largest size on the
#: maneuver counts as zero (the round-off of evaluating it).
_ZERO = 1e-12

_PARTS: dict = {}


def _polynomial_parts(expr, jet_symbols) -> list[tuple[sp.Expr, int]] | None:
    """Numerator and denominator of ``expr`` that depend on the reference jets,
    each with its total degree in the jets; ``None`` if one is not a
    polynomial in them (memoized: SymPy, once per expression)."""
    key = (sp.srepr(expr), tuple(s.name for s in jet_symbols))
    if key in _PARTS:
        return _PARTS[key]
    jets = set(jet_symbols)
    parts: list | None = []
    for part in sp.fraction(sp.together(expr)):
        gens = sorted(part.free_symbols & jets, key=lambda s: s.name)
        if not gens:
            continue  # parameters only: a constant sign
        try:
            parts.append((part, sp.Poly(part, *gens).total_degree()))
        except sp.PolynomialError:
            parts = None
            break
    _PARTS[key] = parts
    return parts


def _chebyshev_matrix(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes ``x_j = cos(pi (j + 1/2) / n)`` (inside (-1, 1)) and the matrix
    taking values there to the coefficients of the interpolating Chebyshev
    series of degree ``n - 1`` (exact for polynomials of that degree)."""
    j = np.arange(n)
    x = np.cos(np.pi * (j + 0.5) / n)
    C = (2.0 / n) * np.cos(np.pi * np.outer(j, j + 0.5) / n)
    C[0] /= 2.0
    return x, C


def _sign_loss(crane: CraneProblem, part, degree: int, sign0: float, window: tuple[float, float] | None = None):
    """Where the polynomial ``part`` of the reference jets loses the sign
    ``sign0`` it has at t0, decided exactly on the pieces of a
    piecewise-polynomial reference: on each piece ``part(gamma(t))`` is a
    polynomial of degree at most ``degree * D`` (``D`` the reference's
    degree), interpolated exactly at Chebyshev nodes; pieces whose Chebyshev
    coefficients bound it away from zero are skipped, on the others it is
    evaluated at the real roots of the series, the roots of its derivative
    (the extremes), the ends and the points between them.

    Returns ``None`` if the sign is kept, else ``(t_cross, t_worst, v_worst)``:
    the first time it reaches zero and where it is farthest on the wrong side.
    ``window = (a, b)`` restricts the decision to ``[a, b]`` (default ``[t0, tf]``).
    """
    from numpy.polynomial import chebyshev as cheb

    ref = crane.reference
    breaks = ref.breakpoints
    if window is not None:
        a, b = max(window[0], ref.t0), min(window[1], ref.tf)
        if not b > a:
            return None
        breaks = np.unique(np.r_[a, breaks[(breaks > a) & (breaks < b)], b])
    n = max(degree * ref.degree, 0) + 1
    x, C = _chebyshev_matrix(n)
    lo, hi = breaks[:-1], breaks[1:]
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    nodes = (mid[:, None] + half[:, None] * x[None, :]).ravel()
    vals = _evaluate(crane, part, {}, crane.reference_jets(nodes)).reshape(lo.size, n)
    coefs = vals @ C.T  # (pieces, n)
    scale = max(float(np.abs(vals).max(initial=0.0)), float(np.abs(coefs).sum(axis=1).max(initial=0.0)))
    tol = _ZERO * scale
    margin = sign0 * coefs[:, 0] - np.abs(coefs[:, 1:]).sum(axis=1)
    suspect = np.flatnonzero(~(margin > tol))
    if not suspect.size:
        return None
    cand_t, cand_piece = [], []
    for k in suspect:
        c = np.trim_zeros(coefs[k], "b")
        pts = [-1.0, 1.0]
        for poly in (c, cheb.chebder(c) if c.size > 1 else c[:0]):
            if poly.size > 1:
                r = cheb.chebroots(poly)
                r = r.real[(np.abs(r.imag) <= 1e-7) & (np.abs(r.real) <= 1.0 + 1e-9)]
                pts.extend(np.clip(r, -1.0, 1.0).tolist())
        pts = np.unique(pts)
        pts = np.union1d(pts, (pts[1:] + pts[:-1]) / 2)
        cand_t.append(mid[k] + half[k] * pts)
        cand_piece.append(np.full(pts.size, k))
    tc = np.concatenate(cand_t)
    order = np.argsort(tc, kind="stable")
    tc = np.clip(tc[order], breaks[0], breaks[-1])
    vc = sign0 * _evaluate(crane, part, {}, crane.reference_jets(tc))
    wrong = np.flatnonzero(~(vc > tol))
    if not wrong.size:
        return None
    w = int(wrong[0])
    t_cross = float(tc[w])
    if w > 0 and vc[w] < -tol and vc[w - 1] > tol:  # the root between the last good and the first bad point
        from scipy.optimize import brentq

        def f(t):
            return float(_evaluate(crane, part, {}, crane.reference_jets([t]))[0])

        t_cross = brentq(f, float(tc[w - 1]), float(tc[w]), xtol=1e-14 * max(1.0, abs(ref.tf)))
    worst = int(np.argmin(vc))
    return t_cross, float(tc[worst]), float(sign0 * vc[worst])


def _exact_sign_loss(crane: CraneProblem, expr, v0: float, window: tuple[float, float]):
    """:func:`_sign_loss` of every part of ``expr``, or ``None`` where the
    exact decision does not apply (no piecewise-polynomial reference, or a
    factor not rational in the jets): then ``NotImplemented``."""
    from ..trajectories import PiecewisePolynomial

    if not isinstance(crane.reference, PiecewisePolynomial):
        return NotImplemented
    parts = _polynomial_parts(expr, crane.gamma_symbols)
    if parts is None:
        return NotImplemented
    jets0 = crane.reference_jets([crane.reference.t0])
    found = None
    for part, degree in parts:
        s0 = float(np.sign(_evaluate(crane, part, {}, jets0)[0]))
        loss = _sign_loss(crane, part, degree, s0, window) if s0 != 0 else (crane.reference.t0,) * 2 + (0.0,)
        if loss is not None and (found is None or loss[0] < found[0]):
            found = loss
    if found is None:
        return None
    t_cross, t_worst, _ = found
    v = _evaluate(crane, expr, {}, crane.reference_jets([t_cross, t_worst]))
    return t_cross, t_worst, float(v[1])


def _check_reference_factors(crane: CraneProblem, t: np.ndarray, jets: np.ndarray) -> None:
    """Reference-only factors of det H_bar must keep the sign they have at t0
    (no solve needed): decided exactly on ``[t0, max t]`` for a
    piecewise-polynomial reference (:func:`_sign_loss`), else at the check
    times ``t``."""
    t0 = crane.reference.t0
    jets0 = crane.reference_jets([t0])
    for fac in det_factors(crane):
        if not fac.reference_only:
            continue
        v0 = float(_evaluate(crane, fac.expr, {}, jets0)[0])
        rel = "<=" if v0 > 0 else ">="
        if v0 == 0.0:
            t_bad = t_worst = t0
            v_bad, rel = 0.0, "="
        else:
            loss = _exact_sign_loss(crane, fac.expr, v0, (t0, float(t.max())))
            if loss is NotImplemented:
                v = _evaluate(crane, fac.expr, {}, jets)
                wrong = np.flatnonzero(~(np.sign(v) == np.sign(v0)))
                if not wrong.size:
                    continue
                t_bad = t_worst = float(t[wrong[0]])
                v_bad = float(v[wrong[0]])
            elif loss is None:
                continue
            else:
                t_bad, t_worst, v_bad = loss
        where = "" if t_worst == t_bad else f" at {_at(t_worst)}"
        cond = _force_condition(crane)
        if fac.component is not None and cond is not None:
            x = crane.x[fac.component].name
            raise InfeasibleTrajectoryError(
                f"{cond.quantity} would turn negative at {_at(t_bad)}: {fac.text} = {v_bad:.3g} {rel} 0{where} "
                f"({fac.force_text} is the {x}-component of the force the cable exerts on the load, "
                f"M2 gamma'' - f2, and a factor of det H_bar); {cond.remedy}"
            )
        raise AssumptionError(
            f"Assumption 1 fails at {_at(t_bad)}: det H_bar (8) has the factor {fac.text} = {v_bad:.3g}{where}, "
            f"which must keep the sign it has at t0 = {t0:g} s ({v0:.3g}); H_bar is singular where it vanishes "
            "and the flat solution (13) does not exist; change the reference trajectory"
        )


def _explain_breakdown(crane: CraneProblem, flat, t: np.ndarray, jets: np.ndarray, err: Exception) -> None:
    """Newton broke down somewhere in the flat solve of ``t``: find the last
    time it works and name the condition or det H_bar factor that was going
    to zero there.  Returns without raising if nothing was."""
    lo = _solved_prefix(flat, t)
    if lo < 2:
        return
    vals = flat(t[:lo])
    J = jets[:lo]
    for c in crane.conditions:  # conditions first: they say more than a factor of det H_bar
        v = _evaluate(crane, c.expr, vals, J)
        if abs(v[-1]) < _VANISHING * np.max(np.abs(v)):
            raise InfeasibleTrajectoryError(
                f"{c.quantity} goes to zero at {_at(t[lo])} ({c.quantity} = {v[-1]:.3g} at {_at(t[lo - 1])}), "
                f"where the flat solution (13) breaks down; {c.remedy}"
            ) from err
    for f in det_factors(crane):
        v = _evaluate(crane, f.expr, vals, J)
        if not f.reference_only and abs(v[-1]) < _VANISHING * np.max(np.abs(v)):
            raise AssumptionError(
                f"Assumption 1 fails at {_at(t[lo])}: the factor {f.text} of det H_bar (8) goes to zero "
                f"({f.text} = {v[-1]:.3g} at {_at(t[lo - 1])}), where the flat solution (13) breaks down; "
                "change the reference trajectory"
            ) from err


def _flat_along(crane: CraneProblem, t: np.ndarray, jets: np.ndarray) -> dict:
    """The flat solution (13) at ``t`` (its own condition checks raise
    InfeasibleTrajectoryError); a breakdown of Newton's method is explained
    by the quantity that was going to zero."""
    flat = FlatReference(crane)
    try:
        return flat(t)
    except ConvergenceError as err:
        _explain_breakdown(crane, flat, t, jets, err)
        raise
    except ArithmeticError as err:  # e.g. a division by zero inside the compiled kernel
        _explain_breakdown(crane, flat, t, jets, err)
        raise ConvergenceError(f"flat reference (13a)-(13d): {type(err).__name__} ({err}) on [{t[0]:g}, {t[-1]:g}] s") from err


#: Between two check times a condition ``c`` is bounded below by
#: ``min(c_n, c_n+1) - BETWEEN_SAFETY * h^2/8 * max|c''|``, ``c''`` from the
#: second differences at both ends; where that bound is not positive the
#: interval is checked again at :data:`BETWEEN_POINTS` more times (at most
#: :data:`BETWEEN_ROUNDS` times).
BETWEEN_SAFETY = 4.0
BETWEEN_POINTS = 16
BETWEEN_ROUNDS = 3


def _lower_bounds(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Lower bound of a C^2 function between consecutive samples ``v`` at
    ``t`` (length ``len(t) - 1``), its curvature estimated from divided
    differences (exact for a quadratic, with :data:`BETWEEN_SAFETY`)."""
    h = np.diff(t)
    if t.size < 3:
        return np.minimum(v[:-1], v[1:])
    slope = np.diff(v) / h
    d2 = np.abs(np.diff(slope)) / ((h[:-1] + h[1:]) / 2)  # |c''| at the inner samples
    curv = np.maximum(np.r_[d2[:1], d2], np.r_[d2, d2[-1:]])
    return np.minimum(v[:-1], v[1:]) - BETWEEN_SAFETY * curv * h**2 / 8


def _check_conditions(crane: CraneProblem, t: np.ndarray, jets: np.ndarray, vals: dict) -> None:
    """The model's conditions at every check time, and between them by
    :func:`_lower_bounds`: where the bound is not positive, at more times."""
    for _ in range(BETWEEN_ROUNDS + 1):
        suspect = np.zeros(max(t.size - 1, 0), dtype=bool)
        for c in crane.conditions:
            v = _evaluate(crane, c.expr, vals, jets)
            bad = np.flatnonzero(~(v > 0))
            if bad.size:
                k = int(bad[0])
                raise InfeasibleTrajectoryError(f"{c.quantity} is not positive at {_at(t[k])}: {c.quantity} = {v[k]:.3g} <= 0; {c.remedy}")
            if t.size > 1:
                suspect |= ~(_lower_bounds(t, v) > 0)
        if not suspect.any():
            return
        k = np.flatnonzero(suspect)
        frac = np.arange(1, BETWEEN_POINTS + 1) / (BETWEEN_POINTS + 1)
        extra = (t[k, None] + (t[k + 1] - t[k])[:, None] * frac[None, :]).ravel()
        t = np.union1d(t, extra)
        jets = crane.reference_jets(t)
        vals = _flat_along(crane, t, jets)


def _raise_assumption1(crane: CraneProblem, rep: Assumption1Report, vals: dict) -> None:
    """The first failure of Assumption 1 along the flat solution: of ``G2``,
    ``P2``, ``H_bar`` or ``P_bar`` (:class:`~servodae.AssumptionError`), else
    of ``M1``, whose remedy is in the parameters (:class:`~servodae.ParameterError`)."""
    first = next((f for f in rep.failures if f.check != "M1"), None)
    if first is not None:
        raise AssumptionError(f"Assumption 1 fails {first.message}")
    if rep.failures:  # M1 alone
        f = rep.failures[0]
        k = int(np.searchsorted(rep.times, f.time))
        used = sorted(crane.M1.free_symbols & set(crane.params), key=lambda s: s.name)
        values = ", ".join(f"{s.name} = {crane.params[s]:g}" for s in used)
        at = ", ".join(f"{s.name} = {vals[s.name][k]:.4g}" for s in crane.p if s in crane.M1.free_symbols)
        raise ParameterError(
            f"mass matrix M1 is not positive definite at {_at(f.time)}{f' ({at})' if at else ''}, "
            f"eigenvalue {rep.eig_M1[k]:.3g}; masses and inertias must be positive ({values})"
        )


def check_feasibility(crane: CraneProblem, times=None, *, cond_limit: float = COND_LIMIT, reference_only: bool = False) -> None:
    """Check that the crane can follow its reference, before solving.

    Parameters
    ----------
    crane : CraneProblem
        With a reference trajectory.
    times : array_like, shape (T,), optional
        Where to check; default 2001 uniform times on ``[t0, tf]`` plus the
        breakpoints of the reference.  The model's conditions are checked at
        these times and between them by a bound (more times where it does not
        hold); the reference-only factors of a piecewise-polynomial
        reference are decided exactly on ``[t0, max(times)]``.
    cond_limit : float, optional
        Largest acceptable condition number of ``H_bar`` (8) and ``P_bar``
        (9), and the inverse rank tolerance of ``G2``, ``P2``, ``H_bar``
        (``cond_max`` of :func:`~servodae.check_assumption1`); default
        :data:`~servodae.analysis.assumption1.COND_LIMIT`.
    reference_only : bool, optional
        Only the checks that need no solve (parameters, smoothness,
        reference-only factors of ``det H_bar``): milliseconds, cheap enough
        to run before every solve.

    Returns
    -------
    None
        If every check passes.

    Raises
    ------
    ParameterError
        Mass matrix not positive definite (non-physical masses or inertias).
    TrajectorySmoothnessError
        Reference not C^4.
    InfeasibleTrajectoryError
        A condition of the model fails (slack cable, rope length), naming the
        time and the value.
    AssumptionError
        Assumption 1 fails (``G2``, ``P2`` or ``H_bar`` rank deficient,
        ``P_bar`` ill-conditioned or singular between two check times).
    ConvergenceError
        The flat solution (13) cannot be computed for another reason.

    References
    ----------
    Seed paper, Assumption 1, eqs. (5)-(9), (13), (25b); Sect. 6.1.

    Examples
    --------
    >>> import servodae
    >>> check_feasibility(servodae.models.planar())
    >>> check_feasibility(servodae.models.planar(start=(0, -1), end=(0, -9), tf=1))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    servodae.errors.InfeasibleTrajectoryError: cable force lambda*l would turn negative at t = 0.092851 s: g + z''_d = -65.2 <= 0 at t = 0.311018 s ...
    """
    if not hasattr(crane, "_check_physical") or not hasattr(crane, "driven_coordinates"):
        raise ModelError(f"check_feasibility needs a problem (CraneProblem, ServoProblem), got {type(crane).__name__}")
    crane._check_physical()  # mass matrices at the initial guess (ParameterError)
    _check_reference(crane)
    if not crane.multipliers:
        return  # Assumption 1 and the conditions below are of the constraint forces (2a)
    own = getattr(crane, "check_feasibility", None)
    if own is not None:  # a kind with checks of its own (closed loops: the path inside the workspace)
        own()
        return
    t = _times(crane, times)
    jets = crane.reference_jets(t)
    _check_reference_factors(crane, t, jets)
    if reference_only or crane.a != len(crane.p):
        return  # no algebraic flat solution (Remark 6): the remaining checks need p(t)
    vals = _flat_along(crane, t, jets)
    _check_conditions(crane, t, jets, vals)
    _raise_assumption1(crane, check_assumption1(crane, t, cond_max=cond_limit, path=vals), vals)
