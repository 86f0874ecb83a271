"""Index reduction by projection (Blajer and Kolodziejczyk), seed Remark 7.

The alternative to minimal extension named in the seed's Sect. 2 and
Remark 7: the equations of motion (1a) in minimal coordinates are split by
a projection into the ``f - a`` directions the servo constraints leave free
and the ``a`` directions they fix; in the latter the accelerations are
replaced by the servo constraints differentiated twice.  The result is a
system of ``f + a`` index-3 DAEs for ``mu`` and ``u`` that enforces the
servo constraints on position and acceleration level only, against the
``f + 3a`` equations (21a)-(21e) of minimal extension, which enforce them
on position, velocity and acceleration level.

What is reconstructed
---------------------
The original papers (Blajer and Kolodziejczyk 2004, 2011; refs. [6], [9] of
the seed) were not available; the form below is rebuilt from the seed's
Sect. 2 (the DAEs (1a)-(1b), the constrained and controlled subspaces), its
Remark 7 (``f + a`` equations, servo constraints on position and
acceleration level, index 3) and Prop. 1.  With ``C = D phi2`` the Jacobian
of the servo constraints (1b) (``phi2 = s`` after (24)) and ``D(mu)`` of
shape ``(f, f - a)`` with ``C D = 0``:

* (P1)  ``D^T (M mu'' - f - B^T u) = 0`` -- the dynamics projected onto the
  unconstrained directions (``f - a`` equations);
* (P2)  ``C M^-1 (f + B^T u) + C' mu' - gamma'' = 0`` -- the dynamics in the
  constrained directions with ``C mu''`` taken from the servo constraints on
  acceleration level (``a`` equations, algebraic: no ``mu''``);
* (P3)  ``phi2(mu) - gamma = 0`` -- (1b) on position level (``a`` equations).

Because ``[D^T; C M^-1] M = [D^T M; C]`` is nonsingular (``M`` positive
definite), (P1)-(P2) together are the full dynamics (1a) with ``C mu''``
replaced by ``gamma'' - C' mu'``; on solutions of (P3) that is an identity,
so (P1)-(P3) and (1a)-(1b) have the same solutions.

What is implemented differently (and why)
-----------------------------------------
The kernels are kept free of symbolic inverses:

* ``D = [-I; C2^-1 C1]`` (rows ordered as ``mu = (mu1, mu2)`` of (16),
  ``C1 = D1 phi2``, ``C2 = D2 phi2``), each column multiplied by the least
  common multiple of its denominators, which are factors of ``det C2``
  (nonzero by (16)).  For the planar crane ``D = [-l, l sin(phi), cos(phi)]^T``.
* ``C M^-1`` in (P2) is replaced by ``L = K C M^-1``: the rows of ``L``
  (shape ``(a, f)``) span the left null space of ``M D`` (``L M D = 0``),
  built fraction-free from an ``(f - a) x (f - a)`` block of ``M D`` found
  by pivoting (Remark 1), which is cheap where ``M^-1`` of the 5 x 5 rotary
  mass matrix is not.  Then ``L M = K C`` with ``K = (L M)_2 C2^-1``
  nonsingular, and (P2) is written multiplied by ``det C2`` (nonzero by
  (16)), with the adjugate instead of the inverse::

      (L M)_2 adj(C2) (gamma'' - C' mu') - det(C2) L (f + B^T u) = 0,

  i.e. ``-det(C2) K`` times the printed (P2).  Premultiplying by a
  nonsingular matrix function of ``mu`` changes neither the solutions of the
  DAE nor those of any time discretization of it (only Newton's
  intermediate iterates); (P1) is likewise insensitive to the scaling of
  the columns of ``D``.

References
----------
Seed paper (Altmann, Betsch, Yang), Sect. 2, Sect. 4 (16), (23a)-(24),
Remark 7.  W. Blajer, K. Kolodziejczyk, A geometric approach to solving
problems of control constraints: theory and a DAE framework, Multibody
Syst. Dyn. 11 (2004) 343-364; Improved DAE formulation for inverse dynamics
simulation of cranes, Multibody Syst. Dyn. 25 (2011) 131-143.
"""

from __future__ import annotations

from functools import reduce
from typing import Sequence

import sympy as sp

from ..symbolic import DAE, Equation
from ..errors import SplitError
from ..symbolic import derivative, diff_t
from ..symbolic.jets import trig_cancel
from ..problems import ServoProblem
from .extension import pivot_split, sample_point
from .generic import block_is_generic, generic_points
from .minimal import minimal_split as _minimal_split

__all__ = ["projection_blocks", "projection_form"]


def _clear_denominators(v: sp.Matrix) -> tuple[sp.Matrix, sp.Expr]:
    """``(d v, d)`` with ``d`` the lcm of the denominators of the entries of ``v``."""
    dens = [sp.fraction(sp.together(e))[1] for e in v]
    d = reduce(sp.lcm, dens, sp.S.One)
    return v.applyfunc(lambda e: trig_cancel(e * d)), d


def _null_space(A: sp.Matrix, pivots: Sequence[int]) -> sp.Matrix:
    """Fraction-free basis ``N`` (shape ``(n, n - k)``) of the null space of ``A`` (shape ``(k, n)``).

    ``A[:, pivots]`` must be nonsingular.  Column ``j`` is ``-e_j`` on the
    free columns and ``A_b^-1 A_j`` on the pivots, scaled by the lcm of its
    denominators; then ``A N = 0``.  The same construction as
    :func:`servodae.reductions.extension.null_space_basis`, with the denominators
    cleared per column instead of by ``det A_b``.
    """
    k, n = A.shape
    free = [j for j in range(n) if j not in pivots]
    Ab = A[:, list(pivots)]
    det = trig_cancel(Ab.det())
    sol = (Ab.adjugate() * A[:, free]).applyfunc(lambda e: trig_cancel(e / det))
    cols = []
    for c, j in enumerate(free):
        v = sp.zeros(n, 1)
        v[j] = -1
        for i, p in enumerate(pivots):
            v[p] = sol[i, c]
        cols.append(_clear_denominators(v)[0])
    return sp.Matrix.hstack(*cols) if cols else sp.zeros(n, 0)


def _check_split(servo: ServoProblem, mu2: Sequence[sp.Symbol]) -> None:
    mu = list(servo.mu)
    if set(mu2) - set(mu) or len(set(mu2)) != servo.a:
        raise SplitError(
            f"split {[str(s) for s in mu2]} must be {servo.a} distinct minimal coordinates out of {[s.name for s in mu]} (condition (16))"
        )
    C2 = servo.S[:, [mu.index(s) for s in mu2]]
    if not block_is_generic(C2, generic_points(sample_point(servo, mu), servo.params, extra=C2.free_symbols)):
        raise SplitError(
            f"D2 phi2 is singular for the split mu2 = {[str(s) for s in mu2]} at random points (condition (16)); "
            "choose other coordinates mu2 or pass split=None to pivot (Remark 1)"
        )


def projection_blocks(servo: ServoProblem, split: Sequence[sp.Symbol] | None = None) -> dict:
    """The matrices of the projection method, fraction-free.

    Parameters
    ----------
    servo : ServoProblem
        Minimal-coordinate problem (1a)-(1b), e.g. ``crane.to_minimal()``.
    split : sequence of Symbol, optional
        ``mu2`` of (16) (``a`` coordinates with ``D2 phi2`` nonsingular);
        default: found by pivoting (Remark 1).

    Returns
    -------
    dict
        ``mu1, mu2`` (lists of Symbol), ``C`` (a, f) ``= D phi2``,
        ``C_dot`` (a, f) its total time derivative, ``D`` (f, f - a) with
        ``C D = 0``, ``L`` (a, f) with ``L M D = 0``, ``d = det C2`` and
        ``dK`` (a, a) ``= (L M)_2 adj(C2)``, so that ``L M = (dK / d) C``
        (module docstring).

    Examples
    --------
    >>> import servodae
    >>> from servodae.reductions.projection import projection_blocks
    >>> crane = servodae.models.planar()
    >>> projection_blocks(crane.to_minimal(), split=crane.minimal_split)["D"].T
    Matrix([[-l, l*sin(phi), cos(phi)]])
    """
    mu2 = _minimal_split(servo, split)
    _check_split(servo, mu2)
    # Derived once per problem and split (the rotary crane needs seconds).
    cache = servo.cache("_projection_blocks_cache", dict)
    if tuple(mu2) not in cache:
        cache[tuple(mu2)] = _blocks(servo, mu2)
    return dict(cache[tuple(mu2)])


def _blocks(servo: ServoProblem, mu2: list) -> dict:
    mu = list(servo.mu)
    mu1 = [s for s in mu if s not in mu2]
    i1 = [mu.index(s) for s in mu1]
    i2 = [mu.index(s) for s in mu2]
    C = servo.S
    # Rows of D in the order (mu1, mu2), then permuted back to mu.
    D12 = _null_space(C[:, i1 + i2], list(range(len(i1), len(mu))))
    D = sp.zeros(*D12.shape)
    for r, i in enumerate(i1 + i2):
        D[i, :] = D12[r, :]
    MD = (servo.M * D).applyfunc(trig_cancel)
    A = MD.T
    pivots = pivot_split(
        A, mu, sample_point(servo, mu), "(M D)^T (the projected mass matrix D^T M D must be nonsingular)", fixed=servo.params
    )
    L = _null_space(A, pivots).T
    C2 = C[:, i2]
    return dict(
        mu1=mu1,
        mu2=mu2,
        C=C,
        C_dot=diff_t(C, mu),
        D=D,
        L=L,
        dK=(L * servo.M)[:, i2] * C2.adjugate(),
        d=trig_cancel(C2.det()),
    )


def projection_form(servo: ServoProblem, split: Sequence[sp.Symbol] | None = None) -> DAE:
    """Index-3 form (P1)-(P3) of the projection method, ``f + a`` equations.

    Differential variables: all minimal coordinates ``mu`` (f); algebraic:
    the controls ``u`` (a).  Equations (see the module docstring)::

        (P1)  0 = D^T (M mu'' - f - B^T u)                        f - a rows
        (P2)  0 = (L M)_2 adj(C2) (gamma'' - C' mu')
                  - det(C2) L (f + B^T u)                         a rows
        (P3)  0 = phi2(mu) - gamma   (= (1b), (21e))              a rows

    Parameters
    ----------
    servo : ServoProblem
        Minimal-coordinate problem (1a)-(1b) ((23a)-(23b)).
    split : sequence of Symbol, optional
        ``mu2`` of (16); it fixes the basis ``D`` (``D = [-I; C2^-1 C1]``
        up to column scaling), not which variables are differential.

    Returns
    -------
    DAE
        ``"projected index-3 form (P1)-(P3)"``, index 3, no dummy variables,
        ``added = ("(P2)",)``.

    References
    ----------
    Seed Remark 7 and Sect. 2; Blajer and Kolodziejczyk (2004), (2011).

    Examples
    --------
    >>> import servodae
    >>> from servodae.reductions.projection import projection_form
    >>> crane = servodae.models.planar()
    >>> dae = projection_form(crane.to_minimal(), split=crane.minimal_split)
    >>> len(dae.equations), dae.index, [e.label for e in dae.equations]
    (5, 3, ['(P1)', '(P2)', '(P2)', '(P3)', '(P3)'])
    """
    blk = projection_blocks(servo, split)
    mu = list(servo.mu)
    mud = sp.Matrix([derivative(s) for s in mu])
    mudd = sp.Matrix([derivative(s, 2) for s in mu])
    u = sp.Matrix(servo.u)
    forces = servo.f + servo.B.T * u
    gam = servo.gamma_jet
    p1 = blk["D"].T * (servo.M * mudd - forces)
    p2 = blk["dK"] * (gam[2] - blk["C_dot"] * mud) - blk["d"] * (blk["L"] * forces)
    p3 = servo.s - gam[0]
    # Not expanded: the products keep the kernels small (cse finds the rest).
    eqs = [Equation("(P1)", e, str(s)) for e, s in zip(p1, blk["mu1"])]
    eqs += [Equation("(P2)", e, str(g)) for e, g in zip(p2, servo.gamma)]
    eqs += [Equation("(P3)", e, str(g)) for e, g in zip(p3, servo.gamma)]
    return DAE(
        "projected index-3 form (P1)-(P3)",
        tuple(mu),
        tuple(servo.u),
        eqs,
        3,
        {},
        ("(P2)",),
        {s: "control" for s in servo.u},
        servo,
        key=f"{servo.name}|P|{[s.name for s in blk['mu2']]}",
    )
