"""Index reduction by minimal extension (seed Sects. 3-4).

One mechanism, :func:`extend`, does every minimal extension of the paper
(Sect. 3.1 and [Kunkel-Mehrmann]): for position-level constraints
``c(t, q) = 0`` of a second-order DAE it

1. finds a partition ``q = (q1, q2)`` with ``dc/dq2`` nonsingular by
   Gaussian elimination with complete pivoting at a sample point (Remark 1),
2. appends ``c' = 0`` and ``c'' = 0`` (total time derivatives),
3. replaces ``q2_dot``, ``q2_ddot`` by dummy variables ``q2_hat``,
   ``q2_tilde`` everywhere; ``q2`` becomes algebraic.

The crane reductions are this mechanism applied to the right constraints:

=====================  ===============================  =================
reduction              constraints extended             result
=====================  ===============================  =================
:func:`index5_form`    --                               (2a)-(2c), index 5
:func:`extended_form`  servo constraints (2c)           (4a)-(4e), index 3
:func:`redundant_form` (4) with x eliminated            (25a)-(25c), index 3
:func:`hessenberg_form` (2) with lambda eliminated      (12a)-(12b), index 3
:func:`flat_form`      hidden constraints (12b)         (13a)-(13d), index 1
:func:`minimal_form`   servo constraints (23b)          (21a)-(21e), index 3
=====================  ===============================  =================
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import sympy as sp

from ..symbolic import DAE, Equation
from ..errors import ModelError, SplitError
from ..symbolic import derivative, diff_t, symbol, tidy
from ..problems import CraneProblem, ServoProblem

__all__ = [
    "extend",
    "pivot_split",
    "index5_form",
    "extended_form",
    "redundant_form",
    "hessenberg_form",
    "flat_form",
    "minimal_index5_form",
    "minimal_form",
    "minimal_form_from_extended",
    "null_space_basis",
]


def _hat(s: sp.Symbol) -> sp.Symbol:
    return symbol(s.name + "_hat")


def _tilde(s: sp.Symbol) -> sp.Symbol:
    return symbol(s.name + "_tilde")


def sample_point(problem, symbols: Sequence[sp.Symbol], t: float | None = None, seed: int = 1) -> dict:
    """Numeric values for ``symbols``: the problem's initial guess where it
    has one, the reference jets at ``t`` (default ``t0``), random otherwise."""
    rng = np.random.default_rng(seed)
    pt: dict = dict(problem.params)
    if problem.reference is not None:
        tt = problem.reference.t0 if t is None else t
        jets = problem.reference_jets([tt])[0]
        pt.update(dict(zip(problem.gamma_symbols, jets)))
    for s in symbols:
        if s not in pt:
            pt[s] = problem.initial_guess.get(s, float(rng.uniform(0.5, 1.5)))
    return pt


def pivot_split(C: sp.Matrix, q: Sequence[sp.Symbol], point: dict, what: str) -> list[int]:
    """Columns of ``C`` forming a nonsingular block (Remark 1).

    Gaussian elimination with complete pivoting on ``C`` evaluated at
    ``point``; returns the chosen column indices in their original order.
    """
    A = np.array(C.subs(point).evalf(), dtype=float)
    k, n = A.shape
    if k > n:
        raise SplitError(f"{what}: {k} constraints for only {n} coordinates")
    A = A.copy()
    rows, cols = list(range(k)), list(range(n))
    chosen = []
    scale = max(np.max(np.abs(A)), 1e-300)
    for _ in range(k):
        sub = np.abs(A[np.ix_(rows, cols)])
        i, j = np.unravel_index(np.argmax(sub), sub.shape)
        if sub[i, j] <= 1e-10 * scale:
            raise SplitError(
                f"{what} has rank {len(chosen)} < {k} at {({str(s): round(v, 6) for s, v in point.items() if s in q})}: "
                "no split of the coordinates gives a nonsingular block (condition (16)); check the constraints, "
                "or pass another initial_guess"
            )
        r, c = rows[i], cols[j]
        chosen.append(c)
        for rr in rows:
            if rr != r:
                A[rr, :] -= A[rr, c] / A[r, c] * A[r, :]
        rows.remove(r)
        cols.remove(c)
    return sorted(chosen)


def extend(
    dae: DAE,
    constraints: Sequence[str],
    *,
    name: str,
    index: int,
    labels: tuple[str, str],
    relabel: dict | None = None,
    split: Sequence[sp.Symbol] | None = None,
    order: Sequence[str] | None = None,
) -> DAE:
    """Minimal extension of ``dae`` with respect to position-level constraints.

    Parameters
    ----------
    dae : DAE
    constraints : sequence of str
        Labels of the constraint equations ``c(t, q) = 0`` to differentiate.
    name, index : str, int
        Name and index of the result.
    labels : (str, str)
        Labels of the added equations ``c' = 0`` and ``c'' = 0``.
    relabel : dict, optional
        Old label -> new label for the equations kept.
    split : sequence of Symbol, optional
        Coordinates ``q2`` to turn into dummies (overrides the pivoting).
    order : sequence of str, optional
        Label order of the result.

    Returns
    -------
    DAE
        With ``len(c)`` coordinates moved to the algebraic part and
        ``2 len(c)`` dummy variables.
    """
    prob = dae.problem
    cons = [e for e in dae.equations if e.label in constraints]
    if not cons:
        raise ModelError(f"{dae.name} has no equations labelled {list(constraints)}")
    c = sp.Matrix([e.expr for e in cons])
    lower = set(dae.v) | set(dae.a_) | set(dae.z)
    bad = c.free_symbols & lower
    if bad:
        raise ModelError(f"constraints {list(constraints)} must be on position level; they contain {sorted(map(str, bad))}")
    q = list(dae.q)
    C = c.jacobian(sp.Matrix(q))
    if split is None:
        cols = pivot_split(C, q, sample_point(prob, q), f"Jacobian of {', '.join(constraints)} w.r.t. ({', '.join(map(str, q))})")
        q2 = [q[i] for i in cols]
    else:
        q2 = list(split)
        if set(q2) - set(q) or len(q2) != c.shape[0]:
            raise SplitError(f"split {q2} must be {c.shape[0]} of the differential coordinates {q}")
        A = np.array(c.jacobian(sp.Matrix(q2)).subs(sample_point(prob, q)).evalf(), dtype=float)
        if np.linalg.matrix_rank(A) < len(q2):
            raise SplitError(f"the block of the Jacobian of {list(constraints)} for the split {q2} is singular (condition (16))")
    tdep = set(q) | set(prob.gamma)
    c1 = diff_t(c, tdep)
    c2 = diff_t(c1, tdep)
    dummies = {}
    sub = {}
    for s in q2:
        sub[derivative(s)] = _hat(s)
        sub[derivative(s, 2)] = _tilde(s)
        dummies[_hat(s)] = derivative(s)
        dummies[_tilde(s)] = derivative(s, 2)
    relabel = relabel or {}
    eqs = [Equation(relabel.get(e.label, e.label), tidy(e.expr.xreplace(sub)), e.row) for e in dae.equations]
    for lab, block in zip(labels, (c1, c2)):
        for e, expr in zip(cons, block):
            eqs.append(Equation(lab, tidy(expr.xreplace(sub)), e.row))
    if order:
        rank = {lab: i for i, lab in enumerate(order)}
        eqs.sort(key=lambda e: rank.get(e.label, len(rank)))
    q1 = tuple(s for s in q if s not in q2)
    z = tuple(q2) + tuple(_hat(s) for s in q2) + tuple(_tilde(s) for s in q2) + dae.z
    roles = dict(dae.roles)
    for s in q2:
        roles[s] = "coordinate"
        roles[_hat(s)] = roles[_tilde(s)] = "dummy"
    all_dummies = dict(dae.dummies)
    all_dummies.update(dummies)
    return DAE(name, q1, z, eqs, index, all_dummies, tuple(labels), roles, prob, key=f"{dae.key}|ext{labels}{[s.name for s in q2]}")


def _rows(label: str, exprs, names) -> list[Equation]:
    return [Equation(label, tidy(e), str(n)) for e, n in zip(exprs, names)]


def _roles(problem) -> dict:
    r = {s: "control" for s in problem.u}
    for s in getattr(problem, "lam", ()):
        r[s] = "multiplier"
    return r


# --- redundant coordinates ---------------------------------------------------


def index5_form(crane: CraneProblem) -> DAE:
    """The unreduced index-5 DAEs (2a)-(2c) in redundant coordinates."""
    qdd = sp.Matrix([derivative(s, 2) for s in crane.q])
    BT = sp.Matrix.vstack(crane.B1.T, sp.zeros(len(crane.x), crane.a))
    lam = sp.Matrix(crane.lam)
    res = crane.M * qdd - crane.f - BT * sp.Matrix(crane.u) + crane.G.T * lam
    gam = crane.gamma_jet[0]
    eqs = (
        _rows("(2a)", res, crane.q)
        + _rows("(2b)", crane.g, [f"g{i + 1}" for i in range(crane.m)])
        + _rows("(2c)", sp.Matrix(crane.x) - gam, crane.x)
    )
    return DAE("index-5 form (2a)-(2c)", crane.q, crane.u + crane.lam, eqs, 5, roles=_roles(crane), problem=crane, key=f"{crane.name}|2")


def extended_form(crane: CraneProblem) -> DAE:
    """Minimally extended index-3 form (4a)-(4e): dummies ``x_hat``, ``x_tilde``."""
    d5 = index5_form(crane)
    return extend(
        d5,
        ["(2c)"],
        name="minimally extended index-3 form (4a)-(4e)",
        index=3,
        labels=("(4d)", "(4e)"),
        relabel={"(2a)": "(4a)", "(2b)": "(4b)", "(2c)": "(4c)"},
        split=crane.x,
    )


def _eliminate(dae: DAE, labels: Sequence[str]) -> tuple[dict, list[Equation]]:
    """Solve equations ``var - expr(t) = 0`` for their algebraic variable."""
    sub, keep = {}, []
    for e in dae.equations:
        if e.label in labels:
            var = [s for s in e.expr.free_symbols if s in dae.z]
            if len(var) != 1:
                raise ModelError(f"{e.name} is not explicit in one algebraic variable")
            (v,) = var
            sub[v] = sp.solve(e.expr, v)[0]
        else:
            keep.append(e)
    return sub, keep


def redundant_form(crane: CraneProblem) -> DAE:
    """Index-3 form (25a)-(25c): (4a)-(4e) with ``x, x_hat, x_tilde`` eliminated."""
    d4 = extended_form(crane)
    sub, keep = _eliminate(d4, ["(4c)", "(4d)", "(4e)"])
    load = {str(s) for s in crane.x}
    eqs = []
    for e in keep:
        lab = {"(4a)": "(25b)" if e.row in load else "(25a)", "(4b)": "(25c)"}[e.label]
        eqs.append(Equation(lab, sp.expand(e.expr.xreplace(sub)), e.row))
    eqs.sort(key=lambda e: e.label)
    z = tuple(s for s in d4.z if s not in sub)
    return DAE("index-3 form (25a)-(25c)", d4.q, z, eqs, 3, {}, (), d4.roles, crane, key=f"{crane.name}|25")


def null_space_basis(G2: sp.Matrix, point: dict) -> sp.Matrix:
    """A fraction-free basis ``P2`` of the null space of ``G2`` (5).

    With pivot columns ``b`` chosen at ``point`` (largest entries) and free
    columns ``f``, ``P2[f] = -det(G2_b) I`` and ``P2[b] = adj(G2_b) G2_f``;
    then ``G2 P2 = -det G2_f + G2_b adj(G2_b) G2_f = 0``.  For the cranes this
    reproduces the seed's choice, e.g. ``P2 = [-z_d, x_d - s]`` (Sect. 6.1).
    """
    m, a = G2.shape
    cols = pivot_split(G2, [s for s in point if s in G2.free_symbols], point, "G2 = dg/dx (Assumption 1 needs full rank m)")
    free = [j for j in range(a) if j not in cols]
    Gb = G2[:, cols]
    Gf = G2[:, free]
    det = sp.expand(Gb.det())
    adj = Gb.adjugate()
    P2 = sp.zeros(a, a - m)
    for k, j in enumerate(free):
        P2[j, k] = -det
    top = (adj * Gf).applyfunc(sp.expand)
    for i, j in enumerate(cols):
        P2[j, :] = top[i, :]
    return P2


def hessenberg_form(crane: CraneProblem) -> DAE:
    """Index-3 form (12a)-(12b) after eliminating the multipliers.

    ``lambda_bar = (G2 G2^T)^-1 G2 (f2 - M2 gamma'')`` (proof of Prop. 1),
    ``f1_bar = f1 - G1^T lambda_bar``, ``h_bar = [g; z_bar]`` (7) with
    ``z_bar = P2^T (f2 - M2 gamma'')`` (6).
    """
    parts = crane_blocks(crane)
    pdd = sp.Matrix([derivative(s, 2) for s in crane.p])
    res = crane.M1 * pdd - parts["f1_bar"] - crane.B1.T * sp.Matrix(crane.u)
    names = [f"g{i + 1}" for i in range(crane.m)] + [f"z{i + 1}" for i in range(crane.a - crane.m)]
    eqs = _rows("(12a)", res, crane.p) + _rows("(12b)", parts["h_bar"], names)
    return DAE("index-3 form (12a)-(12b)", crane.p, crane.u, eqs, 3, roles=_roles(crane), problem=crane, key=f"{crane.name}|12")


def crane_blocks(crane: CraneProblem) -> dict:
    """The quantities of Assumption 1 and Prop. 1 along the reference.

    Returns a dict with ``G1, G2, P2, z_bar, h_bar, H_bar, P_bar, lambda_bar,
    f1_bar`` (all with ``x`` replaced by ``gamma``), eqs. (5)-(9), (12).
    """
    cached = getattr(crane, "_blocks_cache", None)
    if cached is not None:
        return cached
    gam = crane.gamma_jet
    sub = dict(zip(crane.x, gam[0]))
    sub.update(dict(zip([derivative(s) for s in crane.x], gam[1])))
    G1 = crane.G1.xreplace(sub)
    G2 = crane.G2.xreplace(sub)
    f2 = crane.f2.xreplace(sub)
    rhs = f2 - crane.M2 * gam[2]
    P2 = null_space_basis(G2, sample_point(crane, crane.p))
    z_bar = (P2.T * rhs).applyfunc(sp.expand)
    h_bar = sp.Matrix.vstack(crane.g.xreplace(sub).applyfunc(sp.expand), z_bar)
    p = sp.Matrix(crane.p)
    H_bar = h_bar.jacobian(p)
    # No simplify(): it costs seconds on the rotary crane and the kernels
    # are CSE-optimized anyway.  For m = 1, (G2 G2^T)^-1 is a scalar division.
    M1inv = crane.M1.inv() if crane.M1.is_diagonal() else crane.M1.inv(method="LU")
    P_bar = (H_bar * M1inv * crane.B1.T).applyfunc(sp.cancel)
    GG = G2 * G2.T
    GGinv = sp.Matrix([[1 / GG[0, 0]]]) if GG.shape == (1, 1) else GG.inv(method="LU")
    lam_bar = GGinv * G2 * rhs
    f1_bar = crane.f1 - G1.T * lam_bar
    out = dict(G1=G1, G2=G2, P2=P2, z_bar=z_bar, h_bar=h_bar, H_bar=H_bar, P_bar=P_bar, lambda_bar=lam_bar, f1_bar=f1_bar)
    crane._blocks_cache = out
    return out


def flat_form(crane: CraneProblem) -> DAE:
    """Second minimal extension (13a)-(13d): index 1.

    Purely algebraic in ``p, p_hat, p_tilde, u`` when ``a = n - a``
    (Sect. 3.3.1, differentially flat); otherwise the index-1 DAE that keeps
    the internal dynamics (Remark 6).
    """
    d12 = hessenberg_form(crane)
    split = crane.p if crane.a == len(crane.p) else None
    return extend(
        d12,
        ["(12b)"],
        name="index-1 form (13a)-(13d)",
        index=1,
        labels=("(13c)", "(13d)"),
        relabel={"(12a)": "(13a)", "(12b)": "(13b)"},
        split=split,
    )


# --- minimal coordinates -------------------------------------------------------


def minimal_index5_form(servo: ServoProblem) -> DAE:
    """The index-5 DAEs (23a)-(23b) (= (1a)-(1b)) in minimal coordinates."""
    mdd = sp.Matrix([derivative(s, 2) for s in servo.mu])
    res = servo.M * mdd - servo.f - servo.B.T * sp.Matrix(servo.u)
    gam = servo.gamma_jet[0]
    eqs = _rows("(23a)", res, servo.mu) + _rows("(23b)", servo.s - gam, servo.gamma)
    return DAE("index-5 form (23a)-(23b)", servo.mu, servo.u, eqs, 5, roles=_roles(servo), problem=servo, key=f"{servo.name}|23")


def _minimal_split(servo: ServoProblem, split) -> list:
    if split is not None:
        return list(split)
    C = servo.S
    cols = pivot_split(C, servo.mu, sample_point(servo, servo.mu), "D phi2 (condition (16))")
    return [servo.mu[i] for i in cols]


def minimal_form(servo: ServoProblem, split: Sequence[sp.Symbol] | None = None) -> DAE:
    """Minimally extended index-3 form (21a)-(21e) in minimal coordinates.

    The split ``mu = (mu1, mu2)`` with ``D2 phi2`` nonsingular (16) is found
    by pivoting (Remark 1) unless ``split`` (the symbols of ``mu2``) is given.
    """
    d23 = minimal_index5_form(servo)
    mu2 = _minimal_split(servo, split)
    d = extend(
        d23,
        ["(23b)"],
        name="minimally extended index-3 form (21a)-(21e)",
        index=3,
        labels=("(21d)", "(21c)"),
        relabel={"(23b)": "(21e)"},
        split=mu2,
    )
    rows2 = {str(s) for s in mu2}
    eqs = [Equation(("(21b)" if e.row in rows2 else "(21a)") if e.label == "(23a)" else e.label, e.expr, e.row) for e in d.equations]
    eqs.sort(key=lambda e: e.label)
    return d.replace(equations=eqs, key=f"{servo.name}|21|{[s.name for s in mu2]}")


def minimal_form_from_extended(crane: CraneProblem, split: Sequence[sp.Symbol] | None = None) -> DAE:
    """The other path of Fig. 1: minimal extension (4a)-(4e) first, then the
    coordinate map (15) with (18)-(20), and (4a) premultiplied by
    ``Dphi^T`` to eliminate the multipliers."""
    servo = crane.to_minimal()
    mu = list(servo.mu)
    mu2 = _minimal_split(servo, split)
    mu1 = [s for s in mu if s not in mu2]
    _, phi = crane.minimal
    d4 = extended_form(crane)
    Dphi = phi.jacobian(sp.Matrix(mu))
    md = sp.Matrix([_hat(s) if s in mu2 else derivative(s) for s in mu])
    mdd = sp.Matrix([_tilde(s) if s in mu2 else derivative(s, 2) for s in mu])
    gterm = diff_t(Dphi, mu) * sp.Matrix([derivative(s) for s in mu])  # (20)
    gterm = gterm.xreplace({derivative(s): _hat(s) for s in mu2})
    qd = Dphi * md  # (18a), (19a)
    qdd = Dphi * mdd + gterm  # (18b), (19b)
    k = len(crane.p)
    sub = dict(zip(crane.q, phi))
    sub.update(dict(zip([derivative(s) for s in crane.p], qd[:k, :])))
    sub.update(dict(zip([derivative(s, 2) for s in crane.p], qdd[:k, :])))
    sub.update(dict(zip(crane.x, phi[k:, :])))
    sub.update(dict(zip([_hat(s) for s in crane.x], qd[k:, :])))
    sub.update(dict(zip([_tilde(s) for s in crane.x], qdd[k:, :])))
    a4 = d4.block("(4a)").xreplace(sub)
    # G Dphi = 0 on the constraint manifold, so the multipliers drop out.
    GD = (crane.G.xreplace(dict(zip(crane.q, phi))) * Dphi).applyfunc(sp.simplify)
    if GD != sp.zeros(*GD.shape):
        raise ModelError("G(phi(mu)) Dphi(mu) is not zero: phi does not parametrize the constraint manifold")
    proj = (Dphi.T * a4).xreplace({s: 0 for s in crane.lam})
    eqs = []
    for i, s in enumerate(mu):
        eqs.append(Equation("(21b)" if s in mu2 else "(21a)", sp.expand(proj[i]), str(s)))
    for lab_src, lab in (("(4e)", "(21c)"), ("(4d)", "(21d)"), ("(4c)", "(21e)")):
        blk = d4.block(lab_src).xreplace(sub)
        for e, g in zip(blk, crane.gamma):
            eqs.append(Equation(lab, sp.expand(e), str(g)))
    z = tuple(mu2) + tuple(_hat(s) for s in mu2) + tuple(_tilde(s) for s in mu2) + crane.u
    dummies = {}
    for s in mu2:
        dummies[_hat(s)] = derivative(s)
        dummies[_tilde(s)] = derivative(s, 2)
    roles = {s: "control" for s in crane.u}
    roles.update({s: "coordinate" for s in mu2})
    roles.update({d: "dummy" for d in dummies})
    return DAE(
        "minimally extended index-3 form (21a)-(21e), via (4) and (15)",
        tuple(mu1),
        z,
        eqs,
        3,
        dummies,
        ("(21c)", "(21d)"),
        roles,
        servo,
        key=f"{crane.name}|21A|{[s.name for s in mu2]}",
    )
