r"""The exact inverse by structural analysis and dummy derivatives (any index).

:func:`~.servo.servo_forms` eliminates every hidden constraint explicitly:
each round multiplies the equations by a symbolic determinant and an
adjugate, and the expressions grow with every round (the double pendulum's
exact inverse has 1738 operations; a rope of three segments, index 9, does
not finish).  This module keeps every derivative of every variable as an
unknown of its own and every derivative of every equation as an equation of
its own, so that each equation stays of the size of the model's, and the
numerical system at a time point is larger and sparse (block triangular):

1. *Structural analysis* (Pryce 2001).  For equations ``F_i`` in variables
   ``v_j`` the signature ``sigma_ij`` is the highest derivative of ``v_j``
   in ``F_i`` (``-inf`` when absent).  A transversal ``T`` of largest value
   (an assignment problem) and the smallest offsets ``c_i, d_j >= 0`` with
   ``d_j - c_i >= sigma_ij``, equality on ``T``, are found by Pryce's
   fixed-point iteration.  The method applies when the *system Jacobian*
   ``J_ij = dF_i / dv_j^(d_j - c_i)`` is nonsingular (decided at random
   points, rows and columns scaled, :mod:`.generic`); its number of degrees
   of freedom is ``sum d - sum c = val T``.
2. *Dummy derivatives* (Mattsson and Soederlind 1993).  With ``val T = 0``
   (differentially flat: the exact inverse is pointwise) the equations
   ``F_i^(k), k = 0..c_i`` (total time derivatives, each one derivative of
   the last: a product of two factors gives ``k + 1`` terms) in the
   unknowns ``v_j^(k), k = 0..d_j`` form a square algebraic system, of index
   1 where ``J`` is nonsingular: every derivative ``v_j^(k)`` is a dummy
   variable, none is differentiated.  Its block lower-triangular form
   (Dulmage-Mendelsohn: a perfect matching and the strong components of the
   dependency graph, Tarjan 1972) labels the equations ``(dd1)``,
   ``(dd2)``, ... in solution order, so that the compiled block solve
   (:func:`servodae.codegen.kernels.block_triangular`) solves small blocks
   one after another -- Pryce's stages, in the order a hand derivation
   would take (the load's segment first, the trolley force last).

3. *An index-3 form* for time stepping (:func:`dummy_index3_form`):
   every offset lowered by two, ``F_i^(k), k <= max(c_i - 2, 0)`` in
   ``v_j^(k), k <= max(d_j - 2, 0)``; a variable whose next two
   derivatives still appear becomes a differential coordinate.  For the
   chains this is the seed's (21), for the planar crane in ``(p, x)`` its
   (25): backward Euler gives today's controls to round-off
   (:func:`servodae.studies.dummy.dummy_time_stepping`), and on a rope of three segments (index 9)
   it converges at order 1.

Structural analysis sees the true index only where the model shows its
structure: in minimal coordinates a crane's rope force is eliminated and
``J`` is singular (the planar crane in ``(s, l, phi)`` shows 2 degrees of
freedom; it has none).  So the reduction takes the problem's structure from
its redundant form where it has one: a :class:`~servodae.CraneProblem` in
``(p, x)`` with its multipliers; a crane's minimal form with the minimal
coordinates defined by rows of the coordinate map ``q = phi(mu)`` (15); a
model that supplies its own (:func:`servodae.models.rope.rope_structure`:
the rope in Cartesian coordinates with one multiplier per segment); a
:class:`~servodae.ServoProblem` as (1a)-(1b) otherwise (the chains).  A
structurally singular problem (the double-pendulum crane in its angles) is
refused, naming :func:`~.servo.servo_forms` (``"flat"``) instead.

References
----------
J. D. Pryce, "A simple structural analysis method for DAEs", BIT 41 (2001)
364-394 (signature matrix, offsets, system Jacobian, Griewank's lemma
``dF_i^(c_i)/dv_j^(d_j) = dF_i/dv_j^(d_j - c_i)``).
S. E. Mattsson, G. Soederlind, "Index reduction in differential-algebraic
equations using dummy derivatives", SIAM J. Sci. Comput. 14 (1993) 677-692.
N. S. Nedialkov, J. D. Pryce, "Solving DAEs by Taylor series (III): the
DAETS code", JNAIAM 3 (2008) 61-80 (the stages of the solve).
R. Tarjan, "Depth-first search and linear graph algorithms", SIAM J. Comput.
1 (1972) 146-160.  Seed paper, Sect. 3.3 (the index-1 form (13) the result
equals for the cranes).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from ..errors import ModelError
from ..problems import CraneProblem, ServoProblem
from ..symbolic import DAE, Equation, derivative, diff_t, symbol
from ..symbolic.jets import base_of, order_of
from .generic import evaluate, scaled_rank

__all__ = ["Structure", "structure", "offsets", "dummy_form", "dummy_guess", "dummy_index3_form", "refusal"]

_NONE = -(10**6)  # sigma of an absent variable (-inf of Pryce's signature)


@dataclass(frozen=True)
class Structure:
    """A problem's equations for structural analysis.

    Attributes
    ----------
    variables : tuple of Symbol
        Base symbols (coordinates, controls, multipliers, defined quantities).
    equations : tuple of Equation
        ``0 = F_i`` in the jets of ``variables`` and of the reference.
    roles : dict
        Variable -> ``"control"``, ``"multiplier"`` (else a coordinate).
    least : dict
        Variable -> the lowest derivative the reduced form must carry (1 for
        the minimal coordinates: their velocities are reported).
    guess : dict
        Variable -> value at rest at ``t0`` (Newton's start; the multipliers
        and controls come from statics, :func:`dummy_guess`).
    problem : ProblemBase
    """

    variables: tuple
    equations: tuple
    roles: dict
    least: dict = field(default_factory=dict)
    guess: dict = field(default_factory=dict)
    problem: object = None


def structure(problem) -> Structure:
    """The equations :func:`dummy_form` analyses (see the module docstring)."""
    own = problem.__dict__.get("_dummy_structure")
    if own is not None:
        return own(problem)
    if isinstance(problem, CraneProblem):
        return _crane_structure(problem)
    if isinstance(problem, ServoProblem) and problem.crane is not None and problem.crane.minimal is not None:
        return _minimal_of_crane(problem)
    if isinstance(problem, ServoProblem):
        return _servo_structure(problem)
    return _redundant_structure(problem)  # a servo problem with constraints in redundant coordinates


def _gamma_rows(problem, outputs, label):
    return [Equation(label, sp.expand(o - g), g.name) for o, g in zip(outputs, problem.gamma)]


def _redundant_structure(problem, labels=("(a)", "(b)", "(c)")) -> Structure:
    """From the problem interface: ``M q'' - f - B^T u + G^T lambda = 0``,
    ``g(q) = 0``, ``s(q) - gamma = 0`` (the sign of (2a); without
    constraints (1a)-(1b))."""
    q, lam = list(problem.coordinates), list(problem.multipliers)
    res = problem.mass_matrix * sp.Matrix([derivative(s, 2) for s in q]) - problem.forcing
    if lam:
        res += problem.constraints.jacobian(sp.Matrix(q)).T * sp.Matrix(lam)
    eqs = [Equation(labels[0], sp.expand(e), s.name) for e, s in zip(res, q)]
    if lam:
        eqs += [Equation(labels[1], sp.expand(g), str(k + 1)) for k, g in enumerate(problem.constraints)]
    eqs += _gamma_rows(problem, problem.outputs, labels[2])
    roles = {u: "control" for u in problem.controls} | {m: "multiplier" for m in lam}
    guess = {s: float(problem.initial_guess.get(s, 0.0)) for s in q}
    return Structure(tuple(q) + tuple(problem.controls) + tuple(lam), tuple(eqs), roles, {s: 1 for s in q}, guess, problem)


def _servo_structure(servo: ServoProblem) -> Structure:
    return _redundant_structure(servo, ("(1a)", "", "(1b)"))


def _crane_structure(crane: CraneProblem) -> Structure:
    return _redundant_structure(crane, ("(2a)", "(2b)", "(2c)"))


def _minimal_of_crane(servo: ServoProblem) -> Structure:
    """The crane's structure with the minimal coordinates that are not crane
    coordinates defined by rows ``q_i - phi_i(mu) = 0`` of the coordinate map,
    chosen by pivoting at the initial guess (``x - s - l sin(phi)`` for the
    planar crane's rope angle)."""
    crane = servo.crane
    base = _crane_structure(crane)
    mu, phi = crane.minimal
    extra = [s for s in mu if s not in crane.q]
    rows = [sp.expand(qi - ph) for qi, ph in zip(crane.q, phi) if qi not in mu]
    guess = {**base.guess, **{s: float(crane.initial_guess.get(s, 0.0)) for s in mu}}
    A = np.abs(np.array(sp.Matrix(rows).jacobian(sp.Matrix(extra)).subs(crane.params).subs(guess).evalf(), dtype=float))
    chosen = []
    for j in range(len(extra)):
        order = [i for i in np.argsort(-A[:, j], kind="stable") if i not in chosen]
        chosen.append(order[0])
    eqs = base.equations + tuple(Equation("(15)", rows[i], s.name) for i, s in zip(chosen, extra))
    return Structure(base.variables + tuple(extra), eqs, base.roles, {s: 1 for s in mu}, guess, servo)


# -- structural analysis ---------------------------------------------------------------
def _signature(st: Structure) -> np.ndarray:
    index = {v: j for j, v in enumerate(st.variables)}
    sigma = np.full((len(st.equations), len(st.variables)), _NONE, dtype=int)
    for i, e in enumerate(st.equations):
        for s in e.expr.free_symbols:
            j = index.get(base_of(s))
            if j is not None:
                sigma[i, j] = max(sigma[i, j], order_of(s))
    return sigma


def offsets(st: Structure) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(sigma, c, d, T)``: the signature matrix, the smallest offsets that
    carry ``st.least`` and a transversal of largest value (``T[i]`` the
    variable of equation ``i``).

    Raises :class:`~servodae.ModelError` when the equations are not square
    or have no transversal (a variable in no equation)."""
    from scipy.optimize import linear_sum_assignment

    sigma = _signature(st)
    N = sigma.shape[0]
    if sigma.shape[1] != N:
        raise ModelError(f"{st.problem.name}: {N} equations for {sigma.shape[1]} variables; structural analysis needs a square system")
    rows, T = linear_sum_assignment(sigma, maximize=True)
    if np.any(sigma[rows, T] == _NONE):
        raise ModelError(f"{st.problem.name}: the equations have no transversal (structurally singular); check the model")
    c = np.zeros(N, dtype=int)
    index = {v: j for j, v in enumerate(st.variables)}
    inverse = np.empty(N, dtype=int)
    inverse[T] = rows
    for _ in range(2):  # Pryce's fixed point, then again from the offsets the reported velocities need
        while True:
            d = np.max(np.where(sigma > _NONE, sigma + c[:, None], _NONE), axis=0)
            new = d[T] - sigma[rows, T]
            if np.array_equal(new, c):
                break
            c = new
        for v, k in st.least.items():
            j = index[v]
            if d[j] < k:
                c[inverse[j]] += k - d[j]
    return sigma, c, d, T


def _system_jacobian(st: Structure, c, d) -> sp.Matrix:
    N = len(st.variables)
    J = sp.zeros(N, N)
    for i, e in enumerate(st.equations):
        for j, v in enumerate(st.variables):
            k = d[j] - c[i]
            if k >= 0:
                J[i, j] = sp.diff(e.expr, derivative(v, k))
    return J


def _random_point(st: Structure, exprs, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    pt = dict(st.problem.params)
    for s in sorted(set().union(*(sp.sympify(e).free_symbols for e in exprs)) - set(pt), key=str):
        pt[s] = float(rng.uniform(0.5, 1.5))
    return pt


def refusal(problem) -> str:
    """Why :func:`dummy_form` does not apply to ``problem`` (``""`` when it does)."""
    try:
        _analysed(problem)
    except ModelError as e:
        return str(e)
    return ""


def _analysed(problem):
    def build():
        st = structure(problem)
        sigma, c, d, T = offsets(st)
        J = _system_jacobian(st, c, d)
        # block by block (the system Jacobian is block triangular: its rank
        # on the whole would mix the scales of the blocks, a rope's
        # conditioning grows like 10^n at random points)
        inc = [[j for j in range(J.cols) if J[i, j] != 0] for i in range(J.rows)]
        try:
            blocks = _blt(inc)
        except ModelError:
            blocks = [(list(range(J.rows)), list(range(J.cols)))]
        deficit = 0
        for rows, cols in blocks:
            B = J.extract(rows, cols)
            deficit += len(rows) - max(scaled_rank(evaluate(B, _random_point(st, B, seed))) for seed in (3, 4))
        if deficit:
            rank = J.rows - deficit
            raise ModelError(
                f"{problem.name}: Pryce's structural analysis of its equations is singular (system Jacobian of rank {rank} < {J.rows}): "
                "the structure hides the true index (as minimal coordinates hide a rope's force); use the form 'flat' "
                "(repeated minimal extension) or give the model its redundant form"
            )
        dof = int(d.sum() - c.sum())
        if dof:
            raise ModelError(
                f"{problem.name}: {dof} degree(s) of freedom left after structural analysis (internal dynamics, Remark 6): "
                "the dummy-derivative form is the pointwise exact inverse of flat problems only; use the form 'flat'"
            )
        return st, sigma, c, d
    return problem.cache("_dummy_analysis", build)  # symbolic; a copy (another guess, reference) analyses again


# -- the reduced form -------------------------------------------------------------------
def dummy_form(problem) -> DAE:
    """The index-1 form of a flat problem by dummy derivatives: purely
    algebraic, in block lower-triangular order (module docstring).

    Examples
    --------
    >>> from servodae.models.chain import chain
    >>> dae = dummy_form(chain(3))
    >>> dae.index, len(dae.z), dae.purely_algebraic
    (1, 16, True)
    """
    st, sigma, c, d = _analysed(problem)
    tdep = frozenset(st.variables) | frozenset(st.problem.gamma)
    rows = []
    memo: dict = {}
    for i, e in enumerate(st.equations):
        for k, expr in enumerate(_derivatives(e.expr, int(c[i]), tdep, memo)):
            rows.append((f"{e.label}" + (f"^({k})" if k else ""), expr, e.row))
    jets = {derivative(v, k): _dummy(v, k) for j, v in enumerate(st.variables) for k in range(1, d[j] + 1)}
    unknowns = [_dummy(v, k) for j, v in enumerate(st.variables) for k in range(d[j] + 1)]
    exprs = [r[1].xreplace(jets) for r in rows]
    blocks = _block_triangular(exprs, unknowns)
    eqs, z = [], []
    for b, (ri, ci) in enumerate(blocks):
        eqs += [Equation(f"(dd{b + 1})", exprs[i], f"{rows[i][0]}[{rows[i][2]}]") for i in ri]
        z += [unknowns[j] for j in ci]
    dummies = {s: m for m, s in jets.items()}
    roles = {s: st.roles.get(s) or ("dummy" if s in dummies else "coordinate") for s in z}
    return DAE(
        f"index-1 form by dummy derivatives of a problem of index {int(c.max()) + int(d.min() == 0)} ({len(z)} unknowns, {len(blocks)} blocks)",
        (),
        tuple(z),
        eqs,
        1,
        dummies,
        tuple(sorted({e.label for e in eqs})),
        roles,
        st.problem,
        key=f"{problem.name}|dummy",
    )


def _dummy(v: sp.Symbol, k: int) -> sp.Symbol:
    """The unknown that stands for ``v^(k)``: ``v`` itself, then minimal
    extension's names ``v_hat``, ``v_tilde`` (Sect. 3.1), then ``v_hat3``,
    ... -- never the jet symbol ``v_dot``, which stands for the derivative
    of the unknown ``v`` (a purely algebraic form has none)."""
    return v if k == 0 else symbol(v.name + ("_hat" if k == 1 else "_tilde" if k == 2 else f"_hat{k}"))


def _derivatives(expr: sp.Expr, order: int, tdep: frozenset, memo: dict) -> list[sp.Expr]:
    """``[expr, expr', ..., expr^(order)]``, total time derivatives in the jets.

    In SymEngine when it can (:func:`servodae.symbolic.jets.diff_t`'s
    functions and by-name matching), each derivative from the last without
    converting back in between, and converted back with one ``memo`` for
    all equations (the conversion is most of the cost: a rope of 8
    segments spent 16 of 19 s in it, one equation and order at a time).
    """
    from ..symbolic import jets

    se = jets._symengine()
    if se is None or not jets._se_safe(expr):
        out = [expr]
        for _ in range(order):
            out.append(diff_t(out[-1], tdep))
        return out
    by_name = {s.name: s for s in expr.free_symbols}
    E, out = se.sympify(expr), [expr]
    for _ in range(order):
        free = [s for s in E.free_symbols if base_of(by_name[s.name]) in tdep]
        dE = se.Integer(0)
        for s in sorted(free, key=str):
            d = derivative(by_name[s.name], 1)
            by_name[d.name] = d
            dE = dE + E.diff(s) * se.Symbol(d.name)
        E = dE
        out.append(jets._from_se(E, by_name, memo))
    return out


def _block_triangular(exprs, unknowns) -> list[tuple[list[int], list[int]]]:
    """Rows and columns of the diagonal blocks in solution order: a perfect
    matching (Hopcroft-Karp) and the strong components of the graph
    ``row -> row whose matched unknown it contains`` (Tarjan)."""
    col = {s: j for j, s in enumerate(unknowns)}
    if len(unknowns) != len(exprs):
        raise ModelError(f"dummy derivatives: {len(exprs)} equations for {len(unknowns)} unknowns")
    return _blt([sorted({col[s] for s in e.free_symbols if s in col}) for e in exprs])


def _blt(inc: list[list[int]]) -> list[tuple[list[int], list[int]]]:
    """:func:`_block_triangular` of a square incidence (``inc[i]``: the columns of row ``i``)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components, maximum_bipartite_matching

    n = len(inc)
    ri = [i for i, cs in enumerate(inc) for _ in cs]
    ci = [j for cs in inc for j in cs]
    A = csr_matrix((np.ones(len(ri)), (ri, ci)), shape=(n, n))
    match = maximum_bipartite_matching(A, perm_type="column")  # match[i]: the column of row i
    if np.any(match < 0):
        raise ModelError("dummy derivatives: the equations have no perfect matching with their unknowns (structurally singular)")
    row_of = np.empty(n, dtype=int)
    row_of[match] = np.arange(n)
    src = [i for i, cs in enumerate(inc) for j in cs if row_of[j] != i]
    dst = [row_of[j] for i, cs in enumerate(inc) for j in cs if row_of[j] != i]
    G = csr_matrix((np.ones(len(src)), (src, dst)), shape=(n, n))  # i needs the unknown of dst
    ncomp, label = connected_components(G, directed=True, connection="strong")
    deps = [set() for _ in range(ncomp)]
    for a, b in zip(src, dst):
        if label[a] != label[b]:
            deps[label[a]].add(label[b])
    order, done = [], set()
    pending = list(range(ncomp))
    while pending:  # components whose dependencies are solved, in a stable order
        rest = []
        for k in pending:
            (order.append(k), done.add(k)) if deps[k] <= done else rest.append(k)
        if len(rest) == len(pending):  # pragma: no cover - a condensation is acyclic
            raise ModelError("dummy derivatives: cyclic block structure")
        pending = rest
    members = [[] for _ in range(ncomp)]
    for i in range(n):
        members[label[i]].append(i)
    return [(members[k], sorted(int(match[i]) for i in members[k])) for k in order]


# -- the exact inverse -------------------------------------------------------------------
def dummy_guess(problem, form) -> np.ndarray:
    """Newton's start of the compiled dummy-derivative form at ``t0``: the
    structure's rest configuration, every derivative zero, the multipliers
    and controls from the statics of the undifferentiated equations (linear
    in them, least squares)."""
    st = structure(problem)  # of this problem's reference and guess (the analysis is shared by copies)
    value = {s: float(v) for s, v in st.guess.items()}
    linear = [v for v in st.variables if st.roles.get(v) in ("control", "multiplier")]
    pt = dict(st.problem.params)
    pt.update({s: 0.0 for e in st.equations for s in e.expr.free_symbols if order_of(s) > 0})
    pt.update({s: value.get(s, 0.0) for s in st.variables if s not in linear})
    jets0 = problem.reference_jets([problem.reference.t0], 0)[0]
    pt.update(dict(zip(problem.gamma, jets0)))
    rows = sp.Matrix([e.expr for e in st.equations if e.expr.free_symbols & set(linear)])
    if linear and rows.rows:
        A = np.array(rows.jacobian(sp.Matrix(linear)).xreplace(pt).evalf(), dtype=float)
        b = np.array(rows.xreplace({**pt, **{s: 0.0 for s in linear}}).evalf(), dtype=float).ravel()
        value.update(zip(linear, np.linalg.lstsq(A, -b, rcond=None)[0]))
    return np.array([value.get(s, 0.0) for s in form.meanings])


# -- an index-3 form for time stepping ---------------------------------------------------
def dummy_index3_form(problem) -> DAE:
    """The form of index 3 by dummy derivatives: every offset lowered by two.

    The equations ``F_i^(k), k <= max(c_i - 2, 0)`` in the unknowns
    ``v_j^(k), k <= max(d_j - 2, 0)``, the last two derivative levels of
    the index-1 form left out: a variable whose next derivatives appear in
    what is kept (a crane's trolley ``s`` in its equation of motion, where
    ``d_s - 2 = 0``) becomes a differential coordinate ``q_j = v_j^(d_j - 2)``
    whose velocity and acceleration the integrator forms; every other
    derivative is a dummy.  Differentiating the left-out levels twice gives
    the index-1 form back: index 3, as the seed's (25) and (21), whose
    hidden constraints stay implicit in the same way (for the planar crane
    in ``(p, x)``: the load's equations and ``g = 0`` at position level fix
    ``(s, l, lambda)``, ``s''`` and ``l''`` come from the integrator and give
    the controls).  The definitions of reported quantities (``st.least``,
    the rope angles) keep their levels.
    """
    st, sigma, c, d = _analysed(problem)
    N = len(st.variables)
    T = _transversal(sigma)
    partner = np.empty(N, dtype=int)
    partner[T] = np.arange(N)
    # reported quantities defined by one equation each (leaves: in no other equation) keep their levels
    defined = {j for j, v in enumerate(st.variables) if v in st.least and all(sigma[i, j] == _NONE for i in range(N) if i != partner[j])}
    c3 = np.array([c[i] if T[i] in defined else max(c[i] - 2, 0) for i in range(N)])
    d3 = np.array([d[j] if j in defined else max(d[j] - 2, 0) for j in range(N)])
    tdep = frozenset(st.variables) | frozenset(st.problem.gamma)
    memo: dict = {}
    rows = []
    for i, e in enumerate(st.equations):
        for k, expr in enumerate(_derivatives(e.expr, int(c3[i]), tdep, memo)):
            rows.append((f"{e.label}" + (f"^({k})" if k else ""), expr, e.row))
    index = {v: j for j, v in enumerate(st.variables)}
    top = {}
    for _, expr, _ in rows:
        for s in expr.free_symbols:
            j = index.get(base_of(s))
            if j is not None and order_of(s) > d3[j]:
                top[j] = max(top.get(j, 0), order_of(s) - d3[j])
    if any(k > 2 for k in top.values()):  # pragma: no cover - sigma <= 2 for mechanical systems
        raise ModelError(f"{problem.name}: an index-3 form by dummy derivatives needs equations of at most second order")
    q, sub, dummies = [], {}, {}
    for j, v in enumerate(st.variables):
        for k in range(1, d3[j] + 1):
            sub[derivative(v, k)] = _dummy(v, k)
            dummies[_dummy(v, k)] = derivative(v, k)
        if j in top:
            qj = _dummy(v, int(d3[j]))
            q.append(qj)
            for k in (1, 2):
                sub[derivative(v, int(d3[j]) + k)] = derivative(qj, k)
            if d3[j]:
                dummies.pop(qj)  # a differential coordinate standing for v^(d - 2)
    exprs = [r[1].xreplace(sub) for r in rows]
    z = [_dummy(v, k) for j, v in enumerate(st.variables) for k in range(d3[j] + 1) if _dummy(v, k) not in q]
    eqs = [Equation("(dd3)", e, f"{r[0]}[{r[2]}]") for e, r in zip(exprs, rows)]
    roles = {s: st.roles.get(s) or ("dummy" if s in dummies else "coordinate") for s in z + q}
    meaning = {qj: derivative(base_of_dummy, k) for qj, (base_of_dummy, k) in _dummy_meanings(st, d3, q).items()}
    return DAE(
        f"index-3 form by dummy derivatives ({len(q)} differential, {len(z)} algebraic)",
        tuple(q),
        tuple(z),
        eqs,
        3,
        {**dummies, **{k: v for k, v in meaning.items() if k != v}},
        ("(dd3)",),
        roles,
        st.problem,
        key=f"{problem.name}|dummy3",
    )


def _dummy_meanings(st: Structure, d3, q) -> dict:
    out = {}
    for j, v in enumerate(st.variables):
        qj = _dummy(v, int(d3[j]))
        if qj in q:
            out[qj] = (v, int(d3[j]))
    return out


def _transversal(sigma: np.ndarray) -> np.ndarray:
    from scipy.optimize import linear_sum_assignment

    return linear_sum_assignment(sigma, maximize=True)[1]


