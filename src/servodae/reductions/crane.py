"""Reductions of the crane form (2a)-(2c) in redundant coordinates (seed Sects. 3, 5).

==========================  ================================  ==================
reduction                   constraints extended              result
==========================  ================================  ==================
:func:`index5_form`         --                                (2a)-(2c), index 5
:func:`extended_form`       servo constraints (2c)            (4a)-(4e), index 3
:func:`redundant_form`      (4) with x eliminated             (25a)-(25c), index 3
:func:`hessenberg_form`     (2) with lambda eliminated        (12a)-(12b), index 3
:func:`flat_form`           hidden constraints (12b)          (13a)-(13d), index 1
==========================  ================================  ==================
"""

from __future__ import annotations

from typing import Sequence

import sympy as sp

from ..errors import ModelError
from ..problems import CraneProblem
from ..symbolic import DAE, Equation, derivative
from .extension import extend, null_space_basis, roles as _roles, rows as _rows, sample_point

__all__ = ["index5_form", "extended_form", "redundant_form", "hessenberg_form", "crane_blocks", "flat_form"]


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
    return crane.cache("_blocks_cache", lambda: _crane_blocks(crane))


def _crane_blocks(crane: CraneProblem) -> dict:
    gam = crane.gamma_jet
    sub = dict(zip(crane.x, gam[0]))
    sub.update(dict(zip([derivative(s) for s in crane.x], gam[1])))
    G1 = crane.G1.xreplace(sub)
    G2 = crane.G2.xreplace(sub)
    f2 = crane.f2.xreplace(sub)
    rhs = f2 - crane.M2 * gam[2]
    P2 = null_space_basis(G2, sample_point(crane, crane.p), fixed=crane.params)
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
    return dict(G1=G1, G2=G2, P2=P2, z_bar=z_bar, h_bar=h_bar, H_bar=H_bar, P_bar=P_bar, lambda_bar=lam_bar, f1_bar=f1_bar)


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


