"""The text summary of a crane problem that ``servodae analyze`` prints:
sizes, differentiation indices of the unreduced and reduced forms, the
realization type and Assumption 1 along the reference.

References
----------
Seed paper, Sect. 2 (realization), Remark 2 and Proposition 1 (indices of
(2a)-(2c) and the extended forms), Assumption 1 (Sect. 3.2.1), Sect. 3.3
and (13a)-(13d) (the flat index-1 form), (25a)-(25c).
"""

from __future__ import annotations

from ..formulations import formulation
from ..problems import CraneProblem
from ..reductions import index5_form, redundant_form
from .assumption1 import check_assumption1
from .index import differentiation_index
from .realization import realization

__all__ = ["analyze"]


def analyze(crane: CraneProblem) -> str:
    """Text summary of a crane problem: sizes, differentiation indices of the
    unreduced and reduced forms, realization type, Assumption 1.

    This is what ``servodae analyze`` prints.

    Parameters
    ----------
    crane : CraneProblem
        Assumption 1 is checked along its reference, when it has one and
        ``a = n - a`` (else ``p(t)`` needs a solve, Remark 6).

    Returns
    -------
    str
        One line per item, no trailing newline.

    Examples
    --------
    >>> import servodae
    >>> print(analyze(servodae.models.planar()))  # doctest: +ELLIPSIS
    planar: ...
    """
    lines = [f"{crane.name}: {crane.description}" if crane.description else crane.name]
    lines.append(
        f"  n = {crane.n} redundant coordinates (p = {', '.join(s.name for s in crane.p)}; x = {', '.join(s.name for s in crane.x)}), "
        f"m = {crane.m} holonomic constraint(s), a = {crane.a} controls ({', '.join(s.name for s in crane.u)})"
    )
    idx = [f"(2a)-(2c): {differentiation_index(index5_form(crane))}", f"(25a)-(25c): {differentiation_index(redundant_form(crane))}"]
    flat = None
    if crane.a == len(crane.p):
        flat = formulation(crane, "flat")
        idx.append(f"(13a)-(13d): {differentiation_index(flat.dae)}")
    lines.append("  differentiation index " + ", ".join(idx))
    lines.append(f"  realization (Sect. 2): {realization(crane)}")
    if crane.reference is None:
        lines.append("  Assumption 1: no reference trajectory to check it on")
    elif flat is None:
        lines.append("  Assumption 1: needs p along the trajectory; call check_assumption1(crane, path=...)")
    else:
        rep = check_assumption1(crane)
        lines += ["  " + ln for ln in str(rep).splitlines()]
    return "\n".join(lines)

