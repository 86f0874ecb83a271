"""A reduced DAE bound to its problem: compiled kernels, named outputs,
admissibility conditions and consistent initial values.

The flat reference (13a)-(13d) lives here too, because every other
formulation takes its consistent initial values from it.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import sympy as sp

import hashlib
import json
from pathlib import Path

from .codegen.kernels import _atomic_write, cache_dir, compile_dae, load_kernels
from .symbolic import DAE
from .errors import ModelError
from .symbolic import derivative, symbol
from .problems import CraneProblem, ServoProblem
from .reductions import projection as P
from .reductions import extension as R

__all__ = ["Formulation", "FORMS", "formulation"]

#: Formulation names -> constructor taking a CraneProblem.
FORMS: dict[str, Callable[[CraneProblem], DAE]] = {
    "index5": R.index5_form,
    "extended": R.extended_form,
    "redundant": R.redundant_form,
    "hessenberg": R.hessenberg_form,
    "minimal": lambda c: R.minimal_form(c.to_minimal(), split=c.minimal_split),
    "minimal-index5": lambda c: R.minimal_index5_form(c.to_minimal()),
    "flat": R.flat_form,
    "projection": lambda c: P.projection_form(c.to_minimal(), split=c.minimal_split),
}

def formulation(crane: CraneProblem, name: str) -> "Formulation":
    """The compiled formulation ``name`` of ``crane`` (memoized per process,
    and on disk: a second process neither derives nor compiles again)."""
    if name not in FORMS:
        raise ValueError(f"unknown formulation {name!r}; choose one of {sorted(FORMS)}")
    cache = crane.__dict__.setdefault("_formulations", {})
    if name not in cache:
        cache[name] = Formulation(crane, form=name)
    return cache[name]


#: The code a derivation depends on (a change in it invalidates the cache).
DERIVATION_SOURCES = ("reductions", "problems", "symbolic", "codegen", "formulations.py")


def _model_key(crane: CraneProblem, form: str) -> str:
    """Hash of everything a derivation depends on: the symbolic blocks, the
    names, the values that steer pivoting (initial guess, reference at t0)
    and the source of the derivation code."""
    here = Path(__file__).parent
    parts = [form, crane.name]
    parts += [sp.srepr(e) for e in (crane.M, crane.f, crane.B1, crane.g)]
    parts += [repr([s.name for s in seq]) for seq in (crane.p, crane.x, crane.u, crane.lam, crane.gamma, crane.param_symbols)]
    parts += [sp.srepr(c.expr) + c.quantity + c.remedy for c in crane.conditions]
    if crane.minimal is not None:
        parts += [repr([s.name for s in crane.minimal[0]]), sp.srepr(crane.minimal[1]), repr(crane.minimal_split)]
    parts.append(repr(sorted((k.name, round(v, 12)) for k, v in crane.initial_guess.items())))
    if crane.reference is not None:
        parts.append(repr(np.round(crane.reference_jets([crane.reference.t0])[0], 10).tolist()))
    for sub in DERIVATION_SOURCES:
        for f in sorted((here / sub).glob("*.py")) if (here / sub).is_dir() else [here / sub]:
            parts.append(f.read_text())
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:20]


class Formulation:
    """A DAE of ``crane`` with compiled kernels.

    Built either from a :class:`DAE` or from a formulation name of
    :data:`FORMS`; in the latter case the metadata (variable and equation
    names, outputs) is cached on disk beside the kernels, and :attr:`dae` is
    derived only when it is asked for.

    Attributes
    ----------
    variable_names : list of str
        Step unknowns ``(q, q_dot, z)``.
    names : list of str
        Names of all reported quantities: the step unknowns followed by the
        derived outputs (load coordinates, multipliers, velocities).
    """

    def __init__(self, crane: CraneProblem, dae: DAE | None = None, *, form: str | None = None):
        self.crane = crane
        self.form = form
        self._dae = dae
        meta_path = None
        meta = None
        if dae is None:
            if form is None:
                raise ValueError("give a DAE or a formulation name")
            meta_path = cache_dir() / f"m_{_model_key(crane, form)}.json"
            if meta_path.exists():
                try:
                    meta = json.loads(meta_path.read_text())
                    self.kernels = load_kernels(meta["kernel"], meta["outputs"], meta["conditions"])
                except (OSError, ValueError, KeyError):
                    meta = None
        if meta is None:
            meta = self._derive()
            if meta_path is not None:
                _atomic_write(meta_path, json.dumps(meta))
        self.name = meta["name"]
        self.index = meta["index"]
        self.nq = meta["nq"]
        self.variable_names = meta["variables"]
        self.meanings = [symbol(n) for n in meta["meanings"]]
        self.equation_names = meta["equations"]
        self.equation_labels = meta["labels"]
        self.output_names = meta["outputs"]
        self.condition_names = meta["conditions"]
        self.condition_remedies = meta["remedies"]
        self.names = self.variable_names + self.output_names

    @property
    def dae(self) -> DAE:
        """The symbolic DAE (derived on first access after a cache hit)."""
        if self._dae is None:
            self._dae = FORMS[self.form](self.crane)
        return self._dae

    @property
    def servo(self) -> ServoProblem | None:
        return self.dae.problem if isinstance(self.dae.problem, ServoProblem) else None

    def _derive(self) -> dict:
        crane, dae = self.crane, self.dae
        rel = self._relations()
        known = set(dae.variables)
        wanted = list(crane.p) + list(crane.x) + list(crane.u) + list(crane.lam)
        wanted += [derivative(s) for s in crane.p] + [derivative(s) for s in crane.x]
        if self.servo is not None:
            wanted += [derivative(s) for s in self.servo.mu]
        outputs = []
        for s in wanted:
            if s in known or s.name in [n for n, _ in outputs]:
                continue
            outputs.append((s.name, self._resolve(s, rel)))
        conditions = [(c.quantity, self._resolve(c.expr, rel)) for c in crane.conditions]
        self.kernels = compile_dae(dae, outputs, conditions)
        nq = len(dae.q)
        kin = [f"kinematic relation {s.name}' = {s.name}_dot" for s in dae.q]
        return dict(
            kernel=self.kernels.key,
            name=dae.name,
            index=dae.index,
            nq=nq,
            variables=[s.name for s in dae.variables],
            meanings=[dae.meaning(s).name for s in dae.variables],
            equations=kin + [e.name for e in dae.equations],
            labels=[""] * nq + [e.label for e in dae.equations],
            outputs=[n for n, _ in outputs],
            conditions=[n for n, _ in conditions],
            remedies=[c.remedy for c in crane.conditions],
        )

    # -- symbolic relations ----------------------------------------------------
    def _relations(self) -> dict:
        crane, dae = self.crane, self.dae
        rel: dict = {}
        for dummy, meaning in dae.dummies.items():
            rel[meaning] = dummy
        known = set(dae.variables)
        if self.servo is not None:
            mu, phi = crane.minimal
            mud = sp.Matrix([rel.get(derivative(s), derivative(s)) for s in mu])
            Dphi = phi.jacobian(sp.Matrix(mu))
            qd = Dphi * mud
            for s, e, ed in zip(crane.q, phi, qd):
                rel[s] = e
                rel[derivative(s)] = ed
        else:
            gam = crane.gamma_jet
            for i, s in enumerate(crane.x):
                for k in range(3):
                    d = derivative(s, k)
                    if d not in known and d not in rel:
                        rel[d] = gam[k][i]
        if not set(crane.lam) <= known:
            lam_bar = R.crane_blocks(crane)["lambda_bar"]
            for s, e in zip(crane.lam, lam_bar):
                rel[s] = e
        return rel

    @staticmethod
    def _resolve(expr, rel: dict):
        e = sp.sympify(expr)
        for _ in range(4):
            new = e.xreplace(rel)
            if new == e:
                break
            e = new
        return e

    # -- numerics --------------------------------------------------------------
    @property
    def n(self) -> int:
        return self.kernels.n

    def y_from_state(self, state: dict) -> np.ndarray:
        """Step unknowns from a dict ``symbol -> value`` of physical quantities."""
        y = np.empty(self.n)
        for i, (name, key) in enumerate(zip(self.variable_names, self.meanings)):
            if key not in state:
                raise ModelError(f"no initial value for {name} ({key})")
            y[i] = state[key]
        return y

    def named(self, Y: np.ndarray, gam: np.ndarray) -> dict[str, np.ndarray]:
        """All quantities by name for unknowns ``Y`` (shape (T, n))."""
        O = np.empty((Y.shape[0], len(self.output_names)))
        if self.output_names:
            self.kernels.module.outputs_run(Y, gam, self.crane.param_values(), O)
        out = {n: Y[:, i] for i, n in enumerate(self.variable_names)}
        out.update({n: O[:, k] for k, n in enumerate(self.output_names)})
        return out

    def condition_values(self, Y: np.ndarray, gam: np.ndarray) -> np.ndarray:
        V = np.empty((Y.shape[0], max(len(self.condition_names), 1)))
        self.kernels.module.adm_values_run(Y, gam, self.crane.param_values(), V)
        return V[:, : len(self.condition_names)]

    def equation_name(self, row: int) -> str:
        """Name of kernel residual row ``row`` (the first ``len(q)`` rows are ``q' = q_dot``)."""
        return self.equation_names[row]
