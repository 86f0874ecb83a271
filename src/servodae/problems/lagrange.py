"""From energies to the blocks of a problem: Lagrange's equations give the
mass matrix and force vector, the generalized forces of the controls give
the input matrix.  Mass matrices and force vectors are never typed in."""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp

from ..errors import ModelError
from ..symbolic import derivative, symbol
from .base import _as_symbol, _column, _real

__all__ = ["lagrange_equations"]


def lagrange_equations(T, V, q: Sequence[sp.Symbol]) -> tuple[sp.Matrix, sp.Matrix]:
    """Mass matrix and force vector of Lagrange's equations.

    For kinetic energy ``T(q, q_dot)`` (quadratic in ``q_dot``) and potential
    energy ``V(q)`` (in servodae's jet symbols ``q, q_dot``, in plain SymPy
    symbols of those names, or in functions of time ``q(t), q'(t)``),
    Lagrange's equations ``d/dt dT/dq_dot - dT/dq + dV/dq = Q`` are written
    as ``M q'' = f + Q`` with

        M = d^2 T / dq_dot^2,
        f = dT/dq - (d/dq dT/dq_dot) q_dot - dV/dq.

    Returns
    -------
    M : Matrix, shape (n, n)
    f : Matrix, shape (n, 1)
    """
    q = [_as_symbol(s, "coordinates q") for s in q]
    qd = sp.Matrix([derivative(s) for s in q])
    T = _real(T)
    V = _real(V)
    p_mom = sp.Matrix([sp.diff(T, v) for v in qd])
    M = p_mom.jacobian(qd)
    if any(s in qd.free_symbols for s in M.free_symbols):
        raise ModelError("kinetic energy must be quadratic in the velocities (its Hessian depends on them)")
    dTdq = sp.Matrix([sp.diff(T, s) for s in q])
    dVdq = sp.Matrix([sp.diff(V, s) for s in q])
    if any(s in qd.free_symbols for s in V.free_symbols):
        raise ModelError("potential energy must not depend on velocities")
    f = dTdq - p_mom.jacobian(sp.Matrix(q)) * qd - dVdq
    return M.applyfunc(sp.expand), f.applyfunc(sp.expand)


def _input_matrix(generalized_forces, coords, driven, u, params) -> sp.Matrix:
    """``B^T`` from the generalized forces of the controls on ``driven``
    (expressions or strings in the coordinates, controls and parameters),
    which must be linear in ``u``."""
    names = {s.name: s for s in (*coords, *u)}
    names.update({str(k): symbol(str(k)) for k in (params or {})})
    Q = _real(_column([sp.sympify(e, locals=names) for e in generalized_forces], len(driven), "generalized_forces"))
    BT = Q.jacobian(sp.Matrix(u))
    rest = (Q - BT * sp.Matrix(u)).applyfunc(sp.expand)
    # expand decides the linear case; simplify (which imports sympy.physics,
    # a tenth of a cached solve) only confirms a refusal
    if any(e != 0 for e in rest) and sp.simplify(rest) != sp.zeros(len(driven), 1):
        raise ModelError("generalized_forces must be linear in the controls (no offsets, no products of controls)")
    return BT
