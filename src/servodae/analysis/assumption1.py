"""Assumption 1 of the seed paper along a trajectory (Sect. 3.2.1).

:func:`check_assumption1` evaluates ``M1`` positive definite, ``G2`` of full
rank, ``P2`` (5), ``z_bar`` (6), ``h_bar`` (7), ``H_bar`` (8) and ``P_bar``
(9) along the flat solution, with the first time where it fails and why.

References
----------
Seed paper, Assumption 1 and Proposition 1 (Sect. 3.2.1), eqs. (5)-(9),
(13a)-(13d).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import sympy as sp

from ..errors import AssumptionError, InfeasibleTrajectoryError, ModelError, ServoDAEError, SplitError
from ..problems import CraneProblem
from ..reductions.extension import crane_blocks
from ..reference import FlatReference
from ..symbolic import derivative
from ..symbolic import matrix_function as _matrix_function
from ..symbolic import pretty as _pretty

__all__ = ["Failure", "Assumption1Report", "check_assumption1"]



def _svals(A: np.ndarray) -> np.ndarray:
    """Singular values of a stack of matrices, shape (T, min(r, c))."""
    if A.shape[-1] == 0 or A.shape[-2] == 0:
        return np.zeros(A.shape[:-2] + (0,))
    return np.linalg.svd(A, compute_uv=False)



# --- Assumption 1 (Sect. 3.2.1) ----------------------------------------------------


@dataclass(frozen=True)
class Failure:
    """Where and why a check fails along the trajectory."""

    time: float
    quantity: str
    remedy: str

    @property
    def message(self) -> str:
        return f"at t = {self.time:.6g} s: {self.quantity}; {self.remedy}"


@dataclass
class Assumption1Report:
    """Assumption 1 of the seed paper along a trajectory.

    Attributes
    ----------
    crane : str
        Problem name.
    times : ndarray, shape (T,)
    cond_P_bar, cond_H_bar : ndarray, shape (T,)
        Condition numbers of ``P_bar`` (9) and ``H_bar`` (8); ``inf`` where
        singular, ``nan`` where ``p`` could not be computed.
    rank_G2, rank_H_bar : ndarray of int, shape (T,)
    det_P_bar : ndarray, shape (T,)
    failures : list of Failure
        Assumption 1 failures, first in time first.
    violations : list of Failure
        Admissibility conditions of the model (cable force, rope length)
        that are not positive, first in time first.
    cond_max : float
        Threshold above which a matrix counts as singular.
    notes : list of str
        E.g. why the flat solver could not give ``p``.
    singular_at : float or None
        First time where ``P_bar`` is singular between two sample times (a
        factor of its determinant crosses zero there).
    """

    crane: str
    times: np.ndarray
    cond_P_bar: np.ndarray
    cond_H_bar: np.ndarray
    rank_G2: np.ndarray
    rank_H_bar: np.ndarray
    det_P_bar: np.ndarray
    failures: list
    violations: list
    cond_max: float
    notes: list = field(default_factory=list)
    singular_at: float | None = None

    @property
    def ok(self) -> bool:
        """True when Assumption 1 holds at every time."""
        return not self.failures

    @property
    def first_failure(self) -> Failure | None:
        return self.failures[0] if self.failures else None

    @property
    def worst_cond(self) -> float:
        """Largest condition number of ``P_bar``: ``inf`` if it is singular somewhere."""
        if self.singular_at is not None:
            return float("inf")
        c = self.cond_P_bar[~np.isnan(self.cond_P_bar)]
        return float(c.max()) if c.size else float("nan")

    @property
    def worst_time(self) -> float:
        """Time of :attr:`worst_cond`."""
        if self.singular_at is not None:
            return self.singular_at
        c = np.where(np.isnan(self.cond_P_bar), -1.0, self.cond_P_bar)
        return float(self.times[int(np.argmax(c))])

    def raise_if_failed(self) -> "Assumption1Report":
        """Raise :class:`~servodae.AssumptionError` at the first failure; return self otherwise."""
        f = self.first_failure
        if f is not None:
            raise AssumptionError(f"{self.crane}: Assumption 1 fails {f.message}")
        return self

    def __str__(self) -> str:
        t0, t1 = self.times[0], self.times[-1]
        if self.ok:
            head = f"Assumption 1 holds at {self.times.size} times in [{t0:g}, {t1:g}] s"
        else:
            head = f"Assumption 1 FAILS {self.first_failure.message}"
        lines = [head, f"  worst cond(P̄) = {self.worst_cond:.3g} at t = {self.worst_time:.6g} s"]
        told = self.first_failure.remedy if self.failures else ""
        lines += [f"  condition violated {v.message}" for v in self.violations[:1] if v.quantity not in told]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _det_factors(P_bar: sp.Matrix, params) -> list:
    """Non-constant factors of the numerator of ``det P_bar``: where one of them
    vanishes, ``P_bar`` is singular -- they say *why*."""
    try:
        num, _ = sp.fraction(sp.together(P_bar.det(method="berkowitz")))
        _, facs = sp.factor_list(sp.trigsimp(num))
    except (sp.PolynomialError, NotImplementedError, ValueError):
        return []
    return [f for f, _ in facs if not f.free_symbols <= set(params)]


def _solved_prefix(flat: FlatReference, t: np.ndarray) -> int:
    """The largest ``n`` for which ``flat(t[:n])`` works, given that
    ``flat(t)`` does not (bisection; 0 if not even ``t[0]`` works)."""
    lo, hi = 0, t.size
    while hi - lo > 1:
        mid = (lo + hi) // 2
        try:
            flat(t[:mid])
            lo = mid
        except (ServoDAEError, ArithmeticError):
            hi = mid
    return lo


def _without_conditions(crane: CraneProblem) -> CraneProblem:
    """The same model without its admissibility conditions (the compiled flat
    solve stops at the first time one of them fails)."""
    return CraneProblem(
        crane.p, crane.x, crane.M, crane.f, crane.B1, crane.g, crane.u, lam=crane.lam, gamma=crane.gamma,
        params=crane.params, reference=crane.reference, minimal=crane.minimal, initial_guess=crane.initial_guess,
        name=crane.name, description=crane.description, minimal_split=crane.minimal_split,
    )


def _flat_path(crane: CraneProblem, times: np.ndarray, notes: list) -> tuple[np.ndarray, np.ndarray]:
    """``p`` and ``p'`` of the flat solution (13a)-(13d) at ``times``, shape (T, n - a) each.

    When the flat solver refuses the trajectory because a condition of the
    model fails (a cable that would push), (13) is solved again without the
    conditions, so that the report can say where Assumption 1 fails and
    why; ``nan`` from the first time where even that breaks down.
    """
    names = [s.name for s in crane.p] + [s.name + "_hat" for s in crane.p]
    try:
        vals = FlatReference(crane)(times)
    except (InfeasibleTrajectoryError, ArithmeticError) as err:
        notes.append(f"the flat solver refused the trajectory ({str(err).split(';')[0]}); p solved from (13b) alone")
        flat = FlatReference(_without_conditions(crane))
        try:
            vals = flat(times)
        except (ServoDAEError, ArithmeticError):
            n = _solved_prefix(flat, times)
            part = flat(times[:n]) if n else {}
            vals = {k: np.concatenate([part.get(k, []), np.full(times.size - n, np.nan)]) for k in names}
    k = len(crane.p)
    Y = np.column_stack([vals[n] for n in names])
    return Y[:, :k], Y[:, k:]


def check_assumption1(crane: CraneProblem, times=None, cond_max: float = 1e12, path: Mapping | None = None) -> Assumption1Report:
    """Evaluate Assumption 1 along the flat solution.

    At each time the crane coordinates ``p(t)`` of the flat solution
    (13a)-(13d) are inserted into the symbolic blocks of
    :func:`~servodae.crane_blocks` and checked: ``M1`` positive definite,
    ``G2`` of full rank ``m``, the null-space basis ``P2`` (5) of full rank
    ``a - m``, ``H_bar`` (8) of full rank ``a`` and ``P_bar`` (9) invertible
    (condition number below ``cond_max``, and no factor of ``det P_bar``
    changing sign between two times -- ``P_bar`` is singular in between).
    The model's admissibility conditions (cable force, rope length) are
    evaluated too and reported as violations.

    Parameters
    ----------
    crane : CraneProblem
    times : array_like, shape (T,), optional
        Default: 201 points on the reference interval.
    cond_max : float
        Condition number above which ``H_bar`` or ``P_bar`` counts as singular.
    path : mapping, optional
        Crane coordinates by name at ``times`` (e.g. a :class:`Solution`'s
        values; with ``s_dot``, ... also their velocities); default: the
        flat solution.  When the flat solver refuses the trajectory (a
        cable that would push), (13) is solved without the model's
        conditions.

    Returns
    -------
    Assumption1Report
        Call ``.raise_if_failed()`` to turn a failure into an
        :class:`~servodae.AssumptionError`.

    Raises
    ------
    AssumptionError
        If ``G2`` does not have full rank symbolically (no ``P2`` exists).

    Examples
    --------
    >>> import servodae
    >>> check_assumption1(servodae.models.planar()).ok
    True
    """
    if crane.reference is None:
        raise ModelError(f"problem {crane.name!r} has no reference trajectory; set one with with_reference()")
    if path is None and crane.a != len(crane.p):
        raise ModelError(
            f"{crane.name}: a = {crane.a} < n - a = {len(crane.p)}, p is not algebraic in t (internal dynamics, Remark 6); "
            "pass path= with p along the trajectory, e.g. servodae.solve(crane, 'be-redundant', dt).values"
        )
    try:
        blocks = crane_blocks(crane)
    except SplitError as err:
        raise AssumptionError(
            f"{crane.name}: Assumption 1 fails: G2 = dg/dx does not have full rank m = {crane.m} ({err}); "
            "the holonomic constraints must involve the load coordinates x so that the multipliers follow from (10)"
        ) from err
    ref = crane.reference
    times = np.linspace(ref.t0, ref.tf, 201) if times is None else np.atleast_1d(np.asarray(times, dtype=float))
    times = np.sort(times)
    T = times.size
    notes: list[str] = []
    pdot = None
    if path is not None:
        P = np.column_stack([np.asarray(path[s.name], dtype=float) for s in crane.p])
        if all(s.name + "_dot" in path for s in crane.p):
            pdot = np.column_stack([np.asarray(path[s.name + "_dot"], dtype=float) for s in crane.p])
    else:
        P, pdot = _flat_path(crane, times, notes)
    jets = crane.reference_jets(times)
    par = crane.param_values()
    args = list(crane.p) + crane.gamma_symbols + crane.param_symbols

    def ev(mat: sp.Matrix) -> np.ndarray:
        return _matrix_function(args, sp.Matrix(mat))(*P.T, *jets.T, *par)

    M1 = ev(crane.M1)
    G2, P2, H, Pb = (ev(blocks[k]) for k in ("G2", "P2", "H_bar", "P_bar"))
    known = np.all(np.isfinite(P), axis=1)
    inf = np.full(T, np.inf)
    sv_G2, sv_P2, sv_H, sv_Pb = (_svals(np.where(known[:, None, None], X, 0.0)) for X in (G2, P2, H, Pb))

    def ranks(sv):
        if sv.shape[1] == 0:
            return np.zeros(T, dtype=int)
        return np.sum(sv > sv[:, :1] / cond_max, axis=1)

    def conds(sv):
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(sv[:, -1] > 0, sv[:, 0] / sv[:, -1], inf)
        return np.where(known, c, np.nan)

    rank_G2, rank_P2, rank_H = ranks(sv_G2), ranks(sv_P2), ranks(sv_H)
    cond_H, cond_Pb = conds(sv_H), conds(sv_Pb)
    det_Pb = np.where(known, np.linalg.det(np.where(known[:, None, None], Pb, 0.0)), np.nan)
    a, m = crane.a, crane.m
    failures: list[tuple[float, int, Failure]] = []  # (time, rank of the check, failure)

    def check(bad: np.ndarray, rank: int, quantity, remedy: str) -> None:
        idx = np.flatnonzero(bad)
        if idx.size:
            k = int(idx[0])
            failures.append((times[k], rank, Failure(float(times[k]), quantity(k), remedy)))

    psd = np.where(known[:, None, None], (M1 + np.swapaxes(M1, 1, 2)) / 2, 1.0)
    check(~known, 0, lambda k: "h̄(t, p) = 0 (13b) has no regular solution p near the previous one",
          "the trajectory passes a singularity of (13); check H̄ and P̄ before this time")
    check(known & (np.linalg.eigvalsh(psd)[:, 0] <= 0), 1, lambda k: "M1 is not positive definite",
          "masses and inertias must be positive")
    check(known & (rank_G2 < m), 2, lambda k: f"G2 has rank {rank_G2[k]} < m = {m}",
          "the constraint forces on the load are not determined; check g(p, x) and the trajectory")
    check(known & (rank_P2 < a - m), 3, lambda k: f"the null-space basis P2 (5) has rank {rank_P2[k]} < a - m = {a - m}",
          "z̄ (6) loses an equation there; the trajectory passes a degenerate configuration")
    check(known & ((rank_H < a) | ~(cond_H <= cond_max)), 5,
          lambda k: f"H̄ (8) is rank deficient (rank {rank_H[k]} < a = {a}, cond {cond_H[k]:.3g})",
          "the hidden constraints (12b) do not determine p; change the trajectory")
    violations = []
    for (name, remedy), vals in _condition_values(crane, blocks, P, pdot, jets, par):
        idx = np.flatnonzero(known & (vals <= 0))
        if idx.size:
            violations.append(Failure(float(times[idx[0]]), f"{name} = {vals[idx[0]]:.3g} <= 0", remedy))
    violations.sort(key=lambda f: f.time)
    # P_bar is singular where it is ill-conditioned at a time, or between two
    # times where a factor of its determinant changes sign
    fail_P, singular_at = None, None
    idx = np.flatnonzero(known & ~(cond_Pb <= cond_max))
    if idx.size:
        k = int(idx[0])
        fail_P = Failure(float(times[k]), f"P̄ (9) is singular (cond {cond_Pb[k]:.3g} > {cond_max:.3g})", _remedy(crane, None, violations))
    for f, t_star, val, v0 in _sign_changes(crane, blocks, P, jets, par, times, known):
        if fail_P is None or t_star < fail_P.time:
            rel = "<=" if v0 > 0 else ">="
            quantity = f"P̄ singular: {_pretty(f, crane)} = {val:.3g} {rel} 0 (it is {v0:.3g} at t = {times[0]:g} s)"
            fail_P = Failure(t_star, quantity, _remedy(crane, f, violations))
            singular_at = t_star
    if fail_P is not None:
        failures.append((fail_P.time, 4, fail_P))
    failures.sort(key=lambda x: (x[0], x[1]))
    return Assumption1Report(
        crane.name, times, cond_Pb, cond_H, rank_G2, rank_H, det_Pb, [f for *_, f in failures], violations, cond_max, notes,
        singular_at,
    )


def _remedy(crane: CraneProblem, factor, violations) -> str:
    if factor is not None and not (factor.free_symbols & set(crane.p)):
        text = (f"the reference makes {_pretty(factor, crane)} change sign; choose a slower maneuver "
                "(longer t_f, smaller accelerations) along which it keeps its sign")
    elif factor is not None:
        text = f"the crane passes a singular configuration ({_pretty(factor, crane)} = 0); change the trajectory"
    else:
        text = "the controls are not determined by the hidden constraints; change the trajectory"
    if violations:
        text += f" ({violations[0].quantity} at t = {violations[0].time:.6g} s: {violations[0].remedy})"
    return text


def _sign_changes(crane, blocks, P, jets, par, times, known):
    """Factors of ``det P_bar`` that change sign between consecutive times:
    ``(factor, time of the zero, value after it, value at the first time)``."""
    facs = _det_factors(blocks["P_bar"], crane.params)
    if not facs:
        return []
    args = list(crane.p) + crane.gamma_symbols + crane.param_symbols
    out = []
    for f in facs:
        fn = _matrix_function(args, sp.Matrix([f]))
        vals = fn(*P.T, *jets.T, *par)[:, 0, 0]
        if f.free_symbols & set(crane.p):
            vals = np.where(known, vals, np.nan)  # a factor of the reference alone is known everywhere
        good = np.flatnonzero(np.isfinite(vals))
        if good.size < 2:
            continue
        s0 = np.sign(vals[good[0]])
        flips = [k for k in good[1:] if np.sign(vals[k]) != s0]
        if not flips:
            continue
        k = flips[0]
        j = good[good < k][-1]
        t_star = _zero_between(crane, f, fn, times[j], times[k], vals[j], vals[k], par)
        out.append((f, t_star, float(vals[k]), float(vals[good[0]])))
    return out


def _zero_between(crane, f, fn, ta, tb, fa, fb, par) -> float:
    """The zero of a sign-changing factor in ``[ta, tb]``: exact (Brent) when
    it depends on the reference only, linear interpolation otherwise."""
    if not (f.free_symbols & set(crane.p)) and fa != fb:
        from scipy.optimize import brentq

        def g(t):
            jt = crane.reference_jets([t])[0]
            return float(fn(*np.zeros(len(crane.p)), *jt, *par)[0, 0])

        try:
            return float(brentq(g, ta, tb, xtol=1e-12))
        except ValueError:
            pass
    return float(ta + (tb - ta) * fa / (fa - fb)) if fa != fb else float(tb)


def _condition_values(crane, blocks, P, pdot, jets, par):
    """The model's :class:`~servodae.Condition` expressions along the path
    (``x -> gamma``, ``lambda -> lambda_bar``)."""
    sub = dict(zip(crane.x, crane.gamma_jet[0]))
    sub.update(dict(zip([derivative(s) for s in crane.x], crane.gamma_jet[1])))
    sub.update(dict(zip(crane.lam, blocks["lambda_bar"])))
    pd = [derivative(s) for s in crane.p]
    args = list(crane.p) + pd + crane.gamma_symbols + crane.param_symbols
    Pd = np.zeros_like(P) if pdot is None else pdot
    out = []
    for c in crane.conditions:
        e = sp.sympify(c.expr).xreplace(sub)
        if pdot is None and e.free_symbols & set(pd):
            continue
        vals = _matrix_function(args, sp.Matrix([e]))(*P.T, *Pd.T, *jets.T, *par)[:, 0, 0]
        out.append(((c.quantity, c.remedy), vals))
    return out

