"""The symbolic DAE object that every reduction returns.

A :class:`DAE` is semi-explicit of second order: differential coordinates
``q`` (with velocities ``q_dot`` and accelerations ``q_ddot``, symbols made
by :func:`servodae.derivative`) and algebraic variables ``z`` (controls,
multipliers, dummy variables, coordinates turned algebraic), and a square
list of labelled equations ``0 = F_i(q, q_dot, q_ddot, z, gamma jets)``.
The labels are the seed paper's equation numbers, e.g. ``(25a)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from ..errors import ModelError
from .jets import base_of, derivative, order_of

__all__ = ["Equation", "DAE"]


@dataclass(frozen=True)
class Equation:
    """One scalar equation ``0 = expr`` with the paper's label."""

    label: str
    expr: sp.Expr
    row: str = ""  # which coordinate/constraint this row belongs to

    @property
    def name(self) -> str:
        return f"{self.label}[{self.row}]" if self.row else self.label


@dataclass
class DAE:
    """A semi-explicit DAE of second order with labelled equations.

    Attributes
    ----------
    name : str
        e.g. ``"index-3 form (25a)-(25c)"``.
    q : tuple of Symbol
        Differential (second-order) coordinates.
    z : tuple of Symbol
        Algebraic variables.
    equations : list of Equation
        ``len(q) + len(z)`` equations.
    index : int
        Differentiation index of the DAE.
    dummies : dict
        Dummy variable -> the derivative symbol it stands for
        (``x_hat -> x_dot``), minimal extension (Sect. 3.1).
    added : tuple of str
        Labels of the equations this reduction added.
    roles : dict
        Variable -> ``"control"``, ``"multiplier"``, ``"dummy"``,
        ``"coordinate"``.
    problem : CraneProblem or ServoProblem, optional
        The problem the DAE was derived from (parameters, reference).
    inputs : tuple of Symbol
        For a DAE that does not come from a problem: the exogenous
        time-dependent symbols in kernel layout (e.g. a forcing and its
        derivatives); with a problem, the jets of its reference ``gamma``.
    params : tuple of Symbol
        For a DAE that does not come from a problem: its parameter symbols.
    """

    name: str
    q: tuple
    z: tuple
    equations: list
    index: int
    dummies: dict = field(default_factory=dict)
    added: tuple = ()
    roles: dict = field(default_factory=dict)
    problem: Any = None
    key: str = ""
    inputs: tuple = ()
    params: tuple = ()

    def __post_init__(self) -> None:
        n_eq, n_var = len(self.equations), len(self.q) + len(self.z)
        if n_eq != n_var:
            raise ModelError(
                f"{self.name}: {n_eq} equations for {n_var} unknowns "
                f"(q = {[s.name for s in self.q]}, z = {[s.name for s in self.z]}); the DAE must be square"
            )

    @property
    def gamma_order(self) -> int:
        """Highest derivative of the reference the equations use (at least 4,
        the layout of the seed's forms); 0 for a DAE without a problem."""
        if self.problem is None:
            return 0
        bases = set(self.problem.gamma)
        used = [order_of(s) for e in self.equations for s in e.expr.free_symbols if base_of(s) in bases]
        return max([4] + used)

    @property
    def input_symbols(self) -> list:
        """Exogenous symbols in kernel layout (the ``gam`` array of the kernels):
        with a problem, its reference jets up to :attr:`gamma_order`."""
        return list(self.problem.gamma_symbols_to(self.gamma_order)) if self.problem is not None else list(self.inputs)

    @property
    def param_symbols(self) -> list:
        """Parameter symbols in kernel layout (the ``par`` array of the kernels)."""
        return list(self.problem.param_symbols) if self.problem is not None else list(self.params)

    # -- variables ------------------------------------------------------------
    @property
    def v(self) -> tuple:
        """Velocities of the differential coordinates."""
        return tuple(derivative(s) for s in self.q)

    @property
    def a_(self) -> tuple:
        return tuple(derivative(s, 2) for s in self.q)

    @property
    def variables(self) -> tuple:
        """Unknowns of a time step in kernel order ``(q, q_dot, z)``."""
        return self.q + self.v + self.z

    @property
    def differential(self) -> tuple:
        return self.q

    @property
    def algebraic(self) -> tuple:
        return self.z

    @property
    def purely_algebraic(self) -> bool:
        """True when no differential variable is left (flat case, Sect. 3.3.1)."""
        return len(self.q) == 0

    @property
    def controls(self) -> tuple:
        return tuple(s for s in self.z if self.roles.get(s) == "control")

    @property
    def multipliers(self) -> tuple:
        return tuple(s for s in self.z if self.roles.get(s) == "multiplier")

    def meaning(self, s: sp.Symbol) -> sp.Symbol:
        """The physical quantity a variable stands for (dummies resolved)."""
        return self.dummies.get(s, s)

    def residuals(self) -> sp.Matrix:
        return sp.Matrix([e.expr for e in self.equations])

    def labels(self) -> list[str]:
        return [e.name for e in self.equations]

    def block(self, label: str) -> sp.Matrix:
        """All rows with one label as a column matrix."""
        rows = [e.expr for e in self.equations if e.label == label]
        if not rows:
            raise KeyError(f"{self.name} has no equation {label}; it has {sorted({e.label for e in self.equations})}")
        return sp.Matrix(rows)

    # -- printing ---------------------------------------------------------------
    def __str__(self) -> str:
        return self.to_text()

    def to_text(self) -> str:
        lines = [f"{self.name}  (index {self.index})"]
        lines.append(f"  differential: {', '.join(s.name for s in self.q) or '-'}")
        lines.append(f"  algebraic:    {', '.join(s.name for s in self.z) or '-'}")
        if self.dummies:
            lines.append("  dummies:      " + ", ".join(f"{d.name} = {s.name}" for d, s in self.dummies.items()))
        for e in self.equations:
            lines.append(f"  {e.name:>14}  0 = {e.expr}")
        return "\n".join(lines)

    def to_latex(self) -> str:
        rows = [rf"0 &= {sp.latex(e.expr)} && \text{{{e.name}}}" for e in self.equations]
        return "\\begin{aligned}\n" + " \\\\\n".join(rows) + "\n\\end{aligned}"

    def replace(self, **kw) -> "DAE":
        from dataclasses import replace

        return replace(self, **kw)
