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
   ``cable force lambda*l would turn negative at t = 0.093 s: g + z''_d = -0.0389 <= 0 ...``;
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


def _check_reference(crane: CraneProblem) -> None:
    if crane.reference is None:
        raise ModelError(f"problem {crane.name!r} has no reference trajectory; set one with with_reference()")
    crane.reference.require(
        GAMMA_ORDER,
        f"the servo constraints of {crane.name!r} (relative degree {GAMMA_ORDER}, used by the flat solution (13))",
    )


def _force_condition(crane: CraneProblem) -> Condition | None:
    """The model's condition on a constraint force (the one involving the multipliers)."""
    for c in crane.conditions:
        if sp.sympify(c.expr).free_symbols & set(crane.lam):
            return c
    return None


def _check_reference_factors(crane: CraneProblem, t: np.ndarray, jets: np.ndarray) -> None:
    """Reference-only factors of det H_bar must keep their sign at t0 (no solve needed)."""
    t0 = crane.reference.t0
    jets0 = crane.reference_jets([t0])
    for fac in det_factors(crane):
        if not fac.reference_only:
            continue
        v0 = float(_evaluate(crane, fac.expr, {}, jets0)[0])
        if v0 == 0.0:
            t_bad, v_bad, rel = t0, 0.0, "="
        else:
            v = _evaluate(crane, fac.expr, {}, jets)
            wrong = np.flatnonzero(~(np.sign(v) == np.sign(v0)))
            if not wrong.size:
                continue
            t_bad, v_bad = float(t[wrong[0]]), float(v[wrong[0]])
            rel = "<=" if v0 > 0 else ">="
        cond = _force_condition(crane)
        if fac.component is not None and cond is not None:
            x = crane.x[fac.component].name
            raise InfeasibleTrajectoryError(
                f"{cond.quantity} would turn negative at {_at(t_bad)}: {fac.text} = {v_bad:.3g} {rel} 0 "
                f"({fac.force_text} is the {x}-component of the force the cable exerts on the load, "
                f"M2 gamma'' - f2, and a factor of det H_bar); {cond.remedy}"
            )
        raise AssumptionError(
            f"Assumption 1 fails at {_at(t_bad)}: det H_bar (8) has the factor {fac.text} = {v_bad:.3g}, "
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


def _check_conditions(crane: CraneProblem, t: np.ndarray, jets: np.ndarray, vals: dict) -> None:
    for c in crane.conditions:
        v = _evaluate(crane, c.expr, vals, jets)
        bad = np.flatnonzero(~(v > 0))
        if bad.size:
            k = int(bad[0])
            raise InfeasibleTrajectoryError(f"{c.quantity} is not positive at {_at(t[k])}: {c.quantity} = {v[k]:.3g} <= 0; {c.remedy}")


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
        breakpoints of the reference.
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
    servodae.errors.InfeasibleTrajectoryError: cable force lambda*l would turn negative at t = 0.093 s: g + z''_d = ...
    """
    if not isinstance(crane, CraneProblem):
        raise ModelError(f"check_feasibility needs a CraneProblem, got {type(crane).__name__}")
    crane._check_physical()  # mass matrices at the initial guess (ParameterError)
    _check_reference(crane)
    t = _times(crane, times)
    jets = crane.reference_jets(t)
    _check_reference_factors(crane, t, jets)
    if reference_only or crane.a != len(crane.p):
        return  # no algebraic flat solution (Remark 6): the remaining checks need p(t)
    vals = _flat_along(crane, t, jets)
    _check_conditions(crane, t, jets, vals)
    _raise_assumption1(crane, check_assumption1(crane, t, cond_max=cond_limit, path=vals), vals)
