"""Solutions: every quantity by name, the flat reference at the same times,
error norms, atomic CSV export."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .formulations import formulation
from .io import write_csv
from .problems import ServoProblem
from .reference import exact_reference, minimal_coordinates

__all__ = ["Solution", "write_csv"]


class Solution:
    """Result of a time integration or of the flat reference.

    Attributes
    ----------
    t : ndarray, shape (T,)
    values : dict of str -> ndarray, shape (T,)
        Every quantity by its model name (``s, l, x, z, F_t, M_w, lambda``,
        velocities ``s_dot``, dummies ``x_hat``, minimal ``phi``, ...).
    problem : CraneProblem
    formulation : Formulation or None
    method : Integrator or None (``None`` for the flat reference)
    stats : RunStats or None
    """

    def __init__(self, t, values, problem, formulation=None, method=None, stats=None, reference=None, exact=None):
        self.t = np.asarray(t, dtype=float)
        self.values = dict(values)
        self.values.pop("t", None)
        self.problem = problem
        self.formulation = formulation
        self.method = method
        self.stats = stats
        self._ref = None
        self._exact = exact  # the reference object that gave the start (FlatReference, InternalDynamicsReference)
        if reference is not None:
            self._ref = dict(reference)
            self._ref["t"] = self.t
            self._ref_complete = False

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self.t
        try:
            return self.values[name]
        except KeyError:
            raise KeyError(f"no quantity {name!r}; available: {self.columns()}") from None

    def __contains__(self, name: str) -> bool:
        return name == "t" or name in self.values

    def columns(self) -> list[str]:
        """Column order: ``t``, crane and load coordinates, controls,
        multipliers, velocities, then the rest (dummies, minimal coordinates)."""
        c = self.problem
        if isinstance(c, ServoProblem):
            head = [s.name for s in c.mu + c.u] + [f"{s.name}_dot" for s in c.mu]
        else:
            head = [s.name for s in c.p + c.x + c.u + c.lam] + [f"{s.name}_dot" for s in c.p + c.x]
        head = [n for n in head if n in self.values]
        rest = [n for n in self.values if n not in head]
        return ["t"] + head + rest

    def reference(self) -> dict[str, np.ndarray]:
        """The flat (exact) solution at the same times, by name."""
        if self._ref is None:
            self._ref = (self._exact or exact_reference(self.problem))(self.t)
            self._ref_complete = False
        if not self._ref_complete:  # minimal coordinates of the reference: on first use only
            self._complete_reference()
            self._ref_complete = True
        return self._ref

    def _complete_reference(self) -> None:
        ref = self._ref
        if getattr(self.problem, "minimal", None) is not None and any(s.name not in ref for s in self.problem.minimal[0]):
            ref.update(_minimal_reference(self, ref))

    def errors(self, names=None) -> dict[str, float]:
        """Max-norm errors against :meth:`reference` for the quantities both have."""
        ref = self.reference()
        names = names or [n for n in self.columns()[1:] if n in ref]
        return {n: float(np.max(np.abs(self[n] - ref[n]))) for n in names}

    def constraint_residuals(self) -> dict[str, float]:
        """Max residuals of the constraints on position level ``(13b)``
        (``g(p, gamma) = 0``, ``z_bar = 0``) and of the hidden constraints on
        velocity level ``(13c)``, evaluated with this solution's ``p, p'``."""
        flat = formulation(self.problem, "flat")
        c = self.problem
        st = {s.name: self[s.name] for s in c.p}
        st.update({s.name + "_hat": self[s.name + "_dot"] for s in c.p})
        T = self.t.size
        Y = np.zeros((T, flat.n))
        for i, name in enumerate(flat.variable_names):
            if name in st:
                Y[:, i] = st[name]
        gam = flat.jets(self.t)
        r = np.zeros(flat.n)
        out = {}
        mod = flat.kernels.module
        R = np.zeros((T, flat.n))
        Jy = np.zeros((flat.n, flat.n))
        Jyp = np.zeros((flat.n, 0))
        par = c.param_values()
        for k in range(T):
            mod._resjac(Y[k], np.zeros(0), gam[k], par, r, Jy, Jyp)
            R[k] = r
        for lab in ("(13b)", "(13c)"):
            rows = [i for i, e in enumerate(flat.equation_labels) if e == lab]
            out[lab] = float(np.max(np.abs(R[:, rows])))
        return out

    def to_csv(self, path, columns=None) -> Path:
        """Write ``columns`` (default :meth:`columns`) as CSV: to a file
        atomically, or to an open text stream (:func:`servodae.io.write_csv`)."""
        cols = columns or self.columns()
        return write_csv(path, {n: self[n] for n in cols})

    def __repr__(self) -> str:
        m = "flat reference" if self.method is None or self.method.kind == "algebraic" else self.method.name
        f = "" if self.formulation is None else f" on {self.formulation.name}"
        return f"<Solution {self.problem.name}: {m}{f}, {self.t.size} points, t in [{self.t[0]:g}, {self.t[-1]:g}]>"


def _minimal_reference(sol: Solution, ref: dict) -> dict:
    """Minimal coordinates of the reference through ``phi(mu) = q``, started
    from the numerical solution where it has them (so the branch is the one
    the solver followed)."""
    crane = sol.problem
    mu, _ = crane.minimal
    Q = np.array([ref[s.name] for s in crane.q])[None]  # (1, n, T)
    T = Q.shape[2]
    guess = np.array([sol.values[s.name] if s.name in sol.values else np.full(T, crane.initial_guess.get(s, 0.0)) for s in mu])
    M = minimal_coordinates(crane, Q, guess)[0]
    return {s.name: M[i] for i, s in enumerate(mu)}
