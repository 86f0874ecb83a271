"""Reductions of the servo problem in minimal coordinates (1a)-(1b) = (23a)-(23b)
(seed Sect. 4): the unreduced index-5 form and the minimally extended index-3
form (21a)-(21e), by both paths of Fig. 1."""

from __future__ import annotations

from typing import Sequence

import sympy as sp

from ..errors import ModelError
from ..problems import CraneProblem, ServoProblem
from ..symbolic import DAE, Equation, derivative, diff_t
from .crane import extended_form
from .extension import _hat, _tilde, extend, pivot_split, roles as _roles, rows as _rows, sample_point

__all__ = ["minimal_index5_form", "minimal_form", "minimal_form_from_extended", "minimal_split"]


def minimal_index5_form(servo: ServoProblem) -> DAE:
    """The index-5 DAEs (23a)-(23b) (= (1a)-(1b)) in minimal coordinates."""
    mdd = sp.Matrix([derivative(s, 2) for s in servo.mu])
    res = servo.M * mdd - servo.f - servo.B.T * sp.Matrix(servo.u)
    gam = servo.gamma_jet[0]
    eqs = _rows("(23a)", res, servo.mu) + _rows("(23b)", servo.s - gam, servo.gamma)
    return DAE("index-5 form (23a)-(23b)", servo.mu, servo.u, eqs, 5, roles=_roles(servo), problem=servo, key=f"{servo.name}|23")


def minimal_split(servo: ServoProblem, split) -> list:
    if split is not None:
        return list(split)
    C = servo.S
    cols = pivot_split(C, servo.mu, sample_point(servo, servo.mu), "D phi2 (condition (16))", fixed=servo.params)
    return [servo.mu[i] for i in cols]


def minimal_form(servo: ServoProblem, split: Sequence[sp.Symbol] | None = None) -> DAE:
    """Minimally extended index-3 form (21a)-(21e) in minimal coordinates.

    The split ``mu = (mu1, mu2)`` with ``D2 phi2`` nonsingular (16) is found
    by pivoting (Remark 1) unless ``split`` (the symbols of ``mu2``) is given.
    """
    d23 = minimal_index5_form(servo)
    mu2 = minimal_split(servo, split)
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
    mu2 = minimal_split(servo, split)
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
