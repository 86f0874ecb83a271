"""A reduced DAE bound to its data: compiled kernels, parameter values, the
exogenous inputs (the reference jets), named outputs and admissibility
conditions.

A :class:`Formulation` is what an integrator steps.  It comes either from a
problem and a registered reduction (:func:`formulation`, cached in the
process and on disk: a second process neither derives nor compiles again) or
from any :class:`~servodae.DAE` with its parameter values and inputs
(:meth:`Formulation.from_dae`), so the integrators can be run and tested on
DAEs that do not come from a crane.
"""

from __future__ import annotations

import copy
import json
import warnings
from typing import TYPE_CHECKING, Callable, Mapping

import numpy as np

from .cachedir import CacheWarning, cache_dir, write_entry
from .codegen.loader import load_kernels
from .io import write_text
from .errors import ModelError

if TYPE_CHECKING:
    from .problems import ServoProblem
    from .symbolic import DAE

# SymPy, the problems and the reductions are imported where a formulation is
# derived, not to bind a cached one: a planned solve (servodae.plan) binds
# formulations from their records without them.

__all__ = ["Formulation", "formulation"]


def formulation(problem, name: str) -> "Formulation":
    """The compiled formulation ``name`` (a key of
    :data:`servodae.reductions.REDUCTIONS`) of ``problem`` (memoized per
    process, and on disk: a second process neither derives nor compiles
    again)."""
    if getattr(problem, "planned", False):  # a problem of a solve plan: its formulations are records
        return problem.formulation(name)
    from .reductions import get_reduction

    cache = problem.cache("_formulations", dict)
    if name not in cache:
        root = getattr(problem, "case_of", None)
        if root is not None:  # a case (servodae.solving.case): the root's kernels, the case's values
            cache[name] = formulation(root, name).bound(problem)
        else:
            reduction = get_reduction(name)
            reduction.check(problem)
            cache[name] = Formulation(problem, form=name)
    return cache[name]


def _model_key(crane, form: str) -> str:
    """Hash of everything the derivation of ``form`` depends on
    (:func:`servodae.symbolic.store.model_key`), the parameter values
    included: the pivots of Remark 1 and of the minimal extension are chosen
    numerically at ``t0`` with them, so another parameter set may give
    another DAE (the planar crane with reversed gravity does), and a record
    derived for one set must not serve another."""
    from .symbolic.store import model_key

    return model_key(crane, form, with_params=True)


def _in_minimal_coordinates(problem) -> bool:
    """Every coordinate driven, no multipliers: a servo problem (1), not a
    crane's redundant coordinates (2) or a mechanism's loop closures."""
    return not tuple(problem.multipliers) and tuple(problem.driven_coordinates) == tuple(problem.coordinates)


#: What a formulation keeps of its problem's values (found with them): the
#: round-off floor's calibration, the consistent starts and the Newton start
#: of the exact inverse (:mod:`servodae.reference`).  A view bound to other
#: values (:meth:`Formulation.bound`) starts without them.
_VALUE_CACHES = ("_floor_calibration", "_starts", "_newton_guess")


class Formulation:
    """A DAE with compiled kernels, its parameter values and its inputs.

    Built from a problem and either a :class:`DAE` or a registered
    reduction name; in the latter case the metadata (variable and equation
    names, outputs) is cached on disk beside the kernels, and :attr:`dae` is
    derived only when it is asked for.  :meth:`from_dae` binds a DAE that
    does not come from a problem.

    Attributes
    ----------
    variable_names : list of str
        Step unknowns ``(q, q_dot, z)``.
    names : list of str
        Names of all reported quantities: the step unknowns followed by the
        derived outputs (load coordinates, multipliers, velocities).
    params : ndarray
        Parameter values in kernel order.
    jets : callable
        ``jets(t) -> ndarray (len(t), n_inputs)``: the inputs in kernel
        layout (for a problem: its reference and derivatives).
    """

    def __init__(self, crane, dae: DAE | None = None, *, form: str | None = None):
        self.crane = self.problem = crane
        self.form = form
        self._dae = dae
        if crane is not None:
            self.params = crane.param_values()
        meta_path = None
        meta = None
        if dae is None:
            if form is None:
                raise ValueError("give a DAE or a formulation name")
            meta_path = cache_dir() / f"m_{_model_key(crane, form)}.json"
            if meta_path.exists():
                try:
                    meta = json.loads(meta_path.read_text())
                    if not isinstance(meta, dict):
                        raise ValueError(f"not a metadata record: {type(meta).__name__}")
                    self.kernels = load_kernels(meta["kernel"], meta["outputs"], meta["conditions"])
                except (OSError, ValueError, KeyError, TypeError) as damaged:
                    warnings.warn(f"servodae: the cached metadata {meta_path.name} is damaged ({damaged}); rebuilding it", CacheWarning, stacklevel=2)
                    meta = None
        if meta is None:
            meta = self._derive()
            if meta_path is not None:
                write_entry(meta_path, lambda p: write_text(p, json.dumps(meta)))  # a full cache falls back with a warning
        self._bind(meta)

    @classmethod
    def from_record(cls, problem, form: str, record: dict) -> "Formulation":
        """The formulation ``form`` of ``problem`` bound from its metadata
        ``record`` (:attr:`record`, what is kept beside the kernels), without
        deriving anything: a planned solve (:mod:`servodae.plan`)."""
        self = cls.__new__(cls)
        self.crane = self.problem = problem
        self.form = form
        self._dae = None
        self.params = problem.param_values()
        self.kernels = load_kernels(record["kernel"], record["outputs"], record["conditions"])
        self._bind(record)
        return self

    @property
    def dae(self) -> "DAE":
        """The symbolic DAE (derived on first access after a cache hit)."""
        if self._dae is None:
            from .reductions import REDUCTIONS

            self._dae = REDUCTIONS[self.form].build(self.crane)
        return self._dae

    @property
    def servo(self) -> "ServoProblem | None":
        """The problem in minimal coordinates this DAE is written in (every
        coordinate driven, no multipliers: a servo problem (1), or a crane's
        :meth:`~servodae.CraneProblem.to_minimal`), or ``None``."""
        p = self.dae.problem
        return p if p is not None and _in_minimal_coordinates(p) else None

    @property
    def meanings(self) -> list:
        """Per step unknown, the physical quantity it stands for (a symbol:
        ``s``, ``s'``, a dummy's meaning)."""
        if self._meanings is None:
            from .symbolic import symbol

            self._meanings = [symbol(n) for n in self.record["meanings"]]
        return self._meanings

    @classmethod
    def from_dae(cls, dae: DAE, params: Mapping | None = None, jets: Callable | None = None) -> "Formulation":
        """Bind a DAE that does not come from a problem.

        Parameters
        ----------
        dae : DAE
            With ``dae.inputs`` (the exogenous symbols in kernel layout) and
            ``dae.params`` (parameter symbols) set.
        params : mapping, optional
            Parameter symbol or name -> value, for every symbol of ``dae.params``.
        jets : callable, optional
            ``jets(t) -> ndarray (len(t), len(dae.inputs))``; required when
            the DAE has inputs.

        Examples
        --------
        A unit mass pushed along a prescribed path ``x = sin t`` (index 3):

        >>> import numpy as np, sympy as sp
        >>> from servodae import DAE, Equation, derivative, symbol
        >>> from servodae.formulations import Formulation
        >>> from servodae.integrators import get_integrator
        >>> x, u, g, g2 = symbol("x"), symbol("u"), symbol("g"), symbol("g2")
        >>> dae = DAE("pushed mass", (x,), (u,), [Equation("(a)", derivative(x, 2) - u), Equation("(b)", x - g)],
        ...           3, roles={u: "control"}, inputs=(g, g2))
        >>> form = Formulation.from_dae(dae, jets=lambda t: np.stack([np.sin(t), -np.sin(t)], axis=1))
        >>> t = np.linspace(0, 1, 101)
        >>> Y, stats = get_integrator("be").integrate(form, t, np.array([0.0, 1.0, 0.0]))
        >>> bool(np.max(np.abs(Y[:, 0] - np.sin(t))) < 1e-12)
        True
        """
        self = cls.__new__(cls)
        self.crane = self.problem = None
        self.form = None
        self._dae = dae
        from .symbolic import symbol

        values = {symbol(k) if isinstance(k, str) else k: float(v) for k, v in (params or {}).items()}
        missing = [s.name for s in dae.param_symbols if s not in values]
        if missing:
            raise ModelError(f"{dae.name}: no value for the parameter(s) {missing}")
        self.params = np.array([values[s] for s in dae.param_symbols], dtype=float)
        if dae.input_symbols and jets is None:
            raise ModelError(f"{dae.name} has inputs {[s.name for s in dae.input_symbols]}: give jets(t)")
        self.jets = jets if jets is not None else (lambda t: np.zeros((np.size(t), 0)))
        self._bind(self._meta([], []))
        return self

    def _meta(self, outputs, conditions, remedies=()) -> dict:
        """Compile the kernels and describe them (names, labels, outputs)."""
        from .codegen.kernels import compile_dae

        dae = self.dae
        self.kernels = compile_dae(dae, outputs, conditions)
        nq = len(dae.q)
        kin = [f"kinematic relation {s.name}' = {s.name}_dot" for s in dae.q]
        return dict(
            kernel=self.kernels.key,
            gamma_order=dae.gamma_order,
            name=dae.name,
            index=dae.index,
            nq=nq,
            variables=[s.name for s in dae.variables],
            meanings=[dae.meaning(s).name for s in dae.variables],
            equations=kin + [e.name for e in dae.equations],
            labels=[""] * nq + [e.label for e in dae.equations],
            outputs=[n for n, _ in outputs],
            conditions=[n for n, _ in conditions],
            remedies=list(remedies),
        )

    def _bind(self, meta: dict) -> None:
        self.record = meta
        self._meanings = None
        self.gamma_order = meta.get("gamma_order", 4)
        self.name = meta["name"]
        self.index = meta["index"]
        self.nq = meta["nq"]
        self.variable_names = meta["variables"]
        self.equation_names = meta["equations"]
        self.equation_labels = meta["labels"]
        self.output_names = meta["outputs"]
        self.condition_names = meta["conditions"]
        self.condition_remedies = meta["remedies"]
        self.names = self.variable_names + self.output_names

    def _derive(self) -> dict:
        """Outputs and conditions of the problem in this DAE's unknowns, then compile."""
        from .symbolic import derivative

        crane, dae = self.crane, self.dae
        rel = self._relations()
        known = set(dae.variables)
        wanted = list(crane.coordinates) + list(crane.controls) + list(crane.multipliers)
        wanted += [derivative(s) for s in crane.coordinates]
        minimal = self.servo
        if minimal is not None and not _in_minimal_coordinates(crane):  # a crane's form in its minimal coordinates
            wanted += [derivative(s) for s in minimal.coordinates]
        outputs = []
        for s in wanted:
            if s in known or s.name in [n for n, _ in outputs]:
                continue
            outputs.append((s.name, self._resolve(s, rel)))
        conds = getattr(crane, "conditions", ())
        conditions = [(c.quantity, self._resolve(c.expr, rel)) for c in conds]
        return self._meta(outputs, conditions, [c.remedy for c in conds])

    # -- symbolic relations ----------------------------------------------------
    def _relations(self) -> dict:
        import sympy as sp

        from .reductions import crane_blocks
        from .symbolic import derivative

        crane, dae = self.crane, self.dae
        rel: dict = {}
        for dummy, meaning in dae.dummies.items():
            rel[meaning] = dummy
        known = set(dae.variables)
        if _in_minimal_coordinates(crane):  # the problem's own minimal coordinates: nothing to express
            return rel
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
            lam_bar = crane_blocks(crane)["lambda_bar"]
            for s, e in zip(crane.lam, lam_bar):
                rel[s] = e
        return rel

    @staticmethod
    def _resolve(expr, rel: dict):
        import sympy as sp

        e = sp.sympify(expr)
        for _ in range(4):
            new = e.xreplace(rel)
            if new == e:
                break
            e = new
        return e

    # -- values ------------------------------------------------------------------
    def jets(self, t) -> np.ndarray:
        """The inputs at times ``t`` in kernel layout, ``(len(t), n_inputs)``:
        the problem's reference and its derivatives up to :attr:`gamma_order`
        (a formulation of :meth:`from_dae` has the ``jets`` it was given)."""
        return self.problem.reference_jets(t, self.gamma_order)

    def bound(self, problem) -> "Formulation":
        """This formulation with the values of ``problem``: its parameters
        and reference, the same compiled kernels (they take both as
        arguments).  ``problem`` must have the structure of this one's: a
        case of it (:func:`servodae.solving.case`)."""
        view = copy.copy(self)
        for kept in _VALUE_CACHES:  # found with the other values
            view.__dict__.pop(kept, None)
        view.crane = view.problem = problem
        view.params = problem.param_values()
        return view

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
            self.kernels.module.outputs_run(Y, gam, self.params, O)
        out = {n: Y[:, i] for i, n in enumerate(self.variable_names)}
        out.update({n: O[:, k] for k, n in enumerate(self.output_names)})
        return out

    def condition_values(self, Y: np.ndarray, gam: np.ndarray) -> np.ndarray:
        V = np.empty((Y.shape[0], max(len(self.condition_names), 1)))
        self.kernels.module.adm_values_run(Y, gam, self.params, V)
        return V[:, : len(self.condition_names)]

    def equation_name(self, row: int) -> str:
        """Name of kernel residual row ``row`` (the first ``len(q)`` rows are ``q' = q_dot``)."""
        return self.equation_names[row]
