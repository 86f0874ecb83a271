"""Assumption 1 of the seed paper along a trajectory (Sect. 3.2.1).

Assumption 1 asks, at every time of the maneuver, for

* ``M1(p)`` positive definite and ``G2`` (2a) of full rank ``m``, so that a
  null-space basis ``P2`` (5) of rank ``a - m`` exists;
* ``H_bar = d h_bar / dp`` (8) of full rank ``a``, with ``h_bar`` (7) built
  from ``g`` and ``z_bar`` (6);
* ``P_bar = H_bar M1^-1 B1^T`` (9) invertible.

:func:`check_assumption1` is the one implementation of these checks: the
text report of ``servodae analyze`` shows its :class:`Assumption1Report`,
and :func:`~servodae.check_feasibility` raises its first failure before
solving.  A matrix counts as singular when its condition number exceeds
:data:`COND_LIMIT` (or the ``cond_max`` given), and ``P_bar`` also where a
factor of its determinant (:func:`det_factors`) changes sign between two
sample times.

References
----------
Seed paper, Assumption 1 and Proposition 1 (Sect. 3.2.1), eqs. (5)-(9),
(10) (``lambda_bar``), (13a)-(13d) (the flat solution giving ``p(t)``),
(25b) (the force on the load); Sects. 6.1 and 7.1 (``l > 0`` and
``g + z''_d > 0`` for both cranes).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import sympy as sp

from ..errors import AssumptionError, InfeasibleTrajectoryError, ModelError, ServoDAEError, SplitError
from ..problems import CraneProblem
from ..reductions import crane_blocks
from ..reference import FlatReference
from ..symbolic import derivative
from ..symbolic import matrix_function as _matrix_function
from ..symbolic import pretty as _pretty

__all__ = ["COND_LIMIT", "DetFactor", "det_factors", "Failure", "Assumption1Report", "check_assumption1"]

#: Condition number above which ``H_bar`` (8) or ``P_bar`` (9) counts as
#: singular; ``1 / COND_LIMIT`` (relative to the largest singular value) is
#: the rank tolerance of ``G2``, ``P2`` and ``H_bar``.  Why 1e10: ``P_bar``
#: determines the controls from the hidden constraints (12b), and a
#: condition number kappa costs about ``log10(kappa)`` of the 16 digits of
#: double precision, so at 1e10 the controls keep about six significant
#: digits, still more than the reports print (3-4); a sample beyond it is
#: within a relative distance 1e-10 of a singular matrix.  The catalogue's
#: maneuvers stay below 1e4.  (A singular ``P_bar`` between two samples is
#: found by the sign changes of the factors of its determinant, not by this
#: limit.)
COND_LIMIT = 1e10


# --- factors of det H_bar ------------------------------------------------------------


@dataclass(frozen=True)
class DetFactor:
    """An irreducible factor of ``det H_bar(t, p)`` (8).

    Attributes
    ----------
    expr : sympy expression
        In the crane coordinates ``p``, the reference jets and the
        parameters, e.g. ``g + z_d_ddot`` or ``l``.
    text : str
        ``expr`` as written in messages (``g + z''_d``).
    reference_only : bool
        True if ``expr`` does not depend on ``p``: then its sign along the
        maneuver is known before solving.
    component : int or None
        Index of the load coordinate whose component of the force on the
        load, ``M2 gamma'' - f2`` (25b), is a constant multiple of ``expr``.
    force_text : str
        That component, e.g. ``m*(g + z''_d)`` (empty if ``component`` is None).
    """

    expr: sp.Expr
    text: str
    reference_only: bool
    component: int | None = None
    force_text: str = ""


def _load_force(crane: CraneProblem) -> sp.Matrix:
    """``M2 gamma'' - f2(gamma, gamma')``: the force the constraints (the cable)
    exert on the load, by the load equation (25b); reference only."""
    gam = crane.gamma_jet
    sub = dict(zip(crane.x, gam[0]))
    sub.update(zip([derivative(s) for s in crane.x], gam[1]))
    return (crane.M2 * gam[2] - crane.f2.xreplace(sub)).applyfunc(sp.expand)


def _vanishing_factors(det: sp.Expr, crane: CraneProblem) -> list[sp.Expr]:
    """The irreducible factors of a determinant that can vanish: those with
    a crane coordinate or a reference jet, other than +-1."""
    jets, p = set(crane.gamma_symbols), set(crane.p)
    # A constraint with a square root (a rope written sqrt(D) - l) makes the
    # determinant rational in radicals: the factors of its numerator, and of
    # its denominator (where the model itself is singular), each as a whole
    # when SymPy cannot factor it.
    num, den = sp.fraction(sp.together(sp.expand(det)))
    factors = []
    for part in (num, den):
        try:
            factors += sp.factor_list(sp.expand(part))[1]
        except sp.PolynomialError:
            factors.append((part, 1))
    out = []
    for fac, _mult in factors:
        if not (fac.free_symbols & (jets | p)):
            continue  # a constant (parameters only)
        if sp.simplify(fac - 1) == 0 or sp.simplify(fac + 1) == 0:
            continue  # e.g. sin(phi)**2 + cos(phi)**2
        out.append(fac)
    return out


_FACTORS: dict[str, list] = {}


def det_factors(crane: CraneProblem) -> list[DetFactor]:
    """The irreducible factors of ``det H_bar(t, p)`` (8) that can vanish.

    Assumption 1 needs ``H_bar`` nonsingular, i.e. every factor nonzero
    along the maneuver.  Constants are left out.  Only for ``a = n - a``
    (square ``H_bar``); otherwise an empty list.  Memoized per model
    structure, in the process and on disk beside the compiled kernels
    (``det_<sha>.pkl`` in :func:`servodae.codegen.kernels.cache_dir`, with
    its SHA-256; a damaged file is derived again), so a second process runs
    no SymPy for them.

    Parameters
    ----------
    crane : CraneProblem

    Returns
    -------
    list of DetFactor

    References
    ----------
    Seed paper, eq. (8); Sects. 6.1 and 7.1 (``det H_bar`` of the cranes).

    Examples
    --------
    >>> import servodae
    >>> [(f.text, f.reference_only) for f in det_factors(servodae.models.planar())]
    [('l', False), ("g + z''_d", True)]
    """
    key = _factors_key(crane)
    hit = _FACTORS.get(key)
    if hit is None:
        hit = _load_factors(key)
    if hit is None:
        hit = _derive_factors(crane)
        _store_factors(key, hit)
    _FACTORS[key] = hit
    return hit


def _factors_key(crane: CraneProblem) -> str:
    """SHA-256 of what the factors depend on, without deriving anything: the
    model and the derivation code (the key of the compiled formulations),
    and this module's code."""
    from pathlib import Path

    from ..formulations import _model_key

    here = Path(__file__).read_text()
    return hashlib.sha256(f"det_factors\n{_model_key(crane, 'det_factors')}\n{here}".encode()).hexdigest()[:20]


def _factors_path(key: str):
    from ..cachedir import cache_dir

    return cache_dir() / f"det_{key}.pkl"


def _load_factors(key: str) -> list[DetFactor] | None:
    """The factors cached on disk beside the kernels (SymPy expressions,
    pickled by :func:`servodae.cachedir.write_pickle`), or ``None`` when
    missing or damaged (then derived again)."""
    from ..cachedir import read_pickle

    out, why = read_pickle(_factors_path(key))
    return out if why is None and isinstance(out, list) and all(isinstance(f, DetFactor) for f in out) else None


def _store_factors(key: str, factors: list[DetFactor]) -> None:
    from ..cachedir import write_pickle

    try:
        write_pickle(_factors_path(key), factors)
    except OSError:
        pass  # a cache that cannot be written only costs the derivation next time


def _derive_factors(crane: CraneProblem) -> list[DetFactor]:
    """:func:`det_factors` by SymPy: the determinant of ``H_bar``, factored."""
    H = crane_blocks(crane)["H_bar"]
    if H.rows != H.cols:
        return []
    F = _load_force(crane)
    params, p = set(crane.params), set(crane.p)
    out = []
    for fac in _vanishing_factors(H.det(method="berkowitz"), crane):
        reference_only = not (fac.free_symbols & p)
        comp = None
        if reference_only:
            for i, Fi in enumerate(F):
                if Fi != 0 and not (sp.cancel(Fi / fac).free_symbols - params):
                    comp = i
                    break
        force = "" if comp is None else _pretty(sp.factor(F[comp]), crane)
        out.append(DetFactor(fac, _pretty(fac, crane), reference_only, comp, force))
    return out


def _p_bar_factors(crane: CraneProblem, blocks: dict) -> list[sp.Expr]:
    """The factors of ``det P_bar`` (9) that can vanish.  For ``a = n - a``,
    ``det P_bar = det H_bar det B1 / det M1`` with ``M1`` positive definite
    (checked on its own): the factors of ``det H_bar`` and ``det B1``.
    Otherwise those of the numerator of ``det P_bar`` itself."""
    def numerator(mat):
        return sp.fraction(sp.together(mat.det(method="berkowitz")))[0]

    if crane.a == len(crane.p):
        return [f.expr for f in det_factors(crane)] + _vanishing_factors(numerator(crane.B1), crane)
    try:
        return _vanishing_factors(numerator(blocks["P_bar"]), crane)
    except (sp.PolynomialError, NotImplementedError, ValueError):
        return []


# --- the report -----------------------------------------------------------------------


@dataclass(frozen=True)
class Failure:
    """Where and why a check fails along the trajectory.

    Attributes
    ----------
    time : float
    quantity : str
        What fails, with its value.
    remedy : str
    check : str
        Which part of Assumption 1: ``"p"`` (no solution of (13b)), ``"M1"``,
        ``"G2"``, ``"P2"``, ``"H_bar"`` or ``"P_bar"``; empty for a
        condition of the model.
    """

    time: float
    quantity: str
    remedy: str
    check: str = ""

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
    eig_M1 : ndarray, shape (T,) or None
        Smallest eigenvalue of ``M1`` (``nan`` where ``p`` is unknown).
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
    eig_M1: np.ndarray | None = None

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


# --- p along the trajectory -------------------------------------------------------------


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
        name=crane.name, description=crane.description, minimal_split=crane.minimal_split, derive_conditions=False,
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
            vals = {name: np.concatenate([part.get(name, []), np.full(times.size - n, np.nan)]) for name in names}
    Y = np.column_stack([vals[name] for name in names])
    return Y[:, : len(crane.p)], Y[:, len(crane.p) :]


# --- the check --------------------------------------------------------------------------


def _svals(A: np.ndarray) -> np.ndarray:
    """Singular values of a stack of matrices, shape (T, min(r, c))."""
    if A.shape[-1] == 0 or A.shape[-2] == 0:
        return np.zeros(A.shape[:-2] + (0,))
    return np.linalg.svd(A, compute_uv=False)


def check_assumption1(crane: CraneProblem, times=None, cond_max: float = COND_LIMIT, path: Mapping | None = None) -> Assumption1Report:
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
    cond_max : float, optional
        Condition number above which ``H_bar`` or ``P_bar`` counts as
        singular; ``1 / cond_max`` is the rank tolerance of ``G2``, ``P2``
        and ``H_bar``.  Default :data:`COND_LIMIT`.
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
    ModelError
        Without a reference trajectory, or for ``a < n - a`` without
        ``path`` (``p`` is not algebraic in ``t``, Remark 6).

    References
    ----------
    Seed paper, Assumption 1, eqs. (5)-(9), (13a)-(13d); Sects. 6.1, 7.1.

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
    sym_M1 = np.where(known[:, None, None], (M1 + np.swapaxes(M1, 1, 2)) / 2, 1.0)
    eig_M1 = np.where(known, np.linalg.eigvalsh(sym_M1)[:, 0], np.nan)
    a, m = crane.a, crane.m
    failures: list[tuple[float, int, Failure]] = []  # (time, rank of the check, failure)

    def check(bad: np.ndarray, rank: int, what: str, quantity, remedy: str) -> None:
        idx = np.flatnonzero(bad)
        if idx.size:
            k = int(idx[0])
            failures.append((times[k], rank, Failure(float(times[k]), quantity(k), remedy, what)))

    check(~known, 0, "p", lambda k: "h̄(t, p) = 0 (13b) has no regular solution p near the previous one",
          "the trajectory passes a singularity of (13); check H̄ and P̄ before this time")
    check(known & (eig_M1 <= 0), 1, "M1", lambda k: "M1 is not positive definite",
          "masses and inertias must be positive")
    check(known & (rank_G2 < m), 2, "G2", lambda k: f"G2 has rank {rank_G2[k]} < m = {m}",
          "the constraint forces on the load are not determined; check g(p, x) and the trajectory")
    check(known & (rank_P2 < a - m), 3, "P2", lambda k: f"the null-space basis P2 (5) has rank {rank_P2[k]} < a - m = {a - m}",
          "z̄ (6) loses an equation there; the trajectory passes a degenerate configuration")
    check(known & ((rank_H < a) | ~(cond_H <= cond_max)), 5, "H_bar",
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
        fail_P = Failure(float(times[k]), f"P̄ (9) is singular (cond {cond_Pb[k]:.3g} > {cond_max:.3g})",
                         _remedy(crane, None, violations), "P_bar")
    for f, t_star, val, v0 in _sign_changes(crane, blocks, P, jets, par, times, known):
        if fail_P is None or t_star < fail_P.time:
            rel = "<=" if v0 > 0 else ">="
            quantity = f"P̄ singular: {_pretty(f, crane)} = {val:.3g} {rel} 0 (it is {v0:.3g} at t = {times[0]:g} s)"
            fail_P = Failure(t_star, quantity, _remedy(crane, f, violations), "P_bar")
            singular_at = t_star
    if fail_P is not None:
        failures.append((fail_P.time, 4, fail_P))
    failures.sort(key=lambda x: (x[0], x[1]))
    return Assumption1Report(
        crane.name, times, cond_Pb, cond_H, rank_G2, rank_H, det_Pb, [f for *_, f in failures], violations, cond_max, notes,
        singular_at, eig_M1,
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
    facs = _p_bar_factors(crane, blocks)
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
        from scipy.optimize import brentq  # lazy: scipy costs 0.3 s at import, and only a failing check needs it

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
    (``x -> gamma``, ``lambda -> lambda_bar`` (10))."""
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
