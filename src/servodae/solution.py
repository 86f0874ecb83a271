"""Solutions: every quantity by name, the flat reference at the same times,
error norms; export to CSV, pandas, xarray, Parquet and netCDF (files
written atomically), and a compact display in Jupyter."""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np

from .errors import ServoDAEError
from .formulations import formulation
from .io import atomic_path, write_csv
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
    maneuver : (float, float) or None
        ``(t0, tf)`` of the maneuver when the grid extends before and after
        it: the non-causal stable inverse of a non-minimum-phase problem
        (:mod:`servodae.stable`), whose controls start ``maneuver[0] - t[0]``
        before the maneuver (pre-actuation); ``None`` otherwise.
    """

    def __init__(self, t, values, problem, formulation=None, method=None, stats=None, reference=None, exact=None):
        self.t = np.asarray(t, dtype=float)
        self.values = dict(values)
        self.values.pop("t", None)
        self.maneuver = None
        ref = getattr(problem, "reference", None)
        if ref is not None and self.t.size and self.t[0] < ref.t0:
            # a grid that starts before the maneuver: the stable inverse's pre-actuation (servodae.stable)
            self.maneuver = (float(ref.t0), float(ref.tf))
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
        coords, multipliers = tuple(c.coordinates), tuple(c.multipliers)
        head = [s.name for s in (*coords, *c.u, *multipliers)] + [f"{s.name}_dot" for s in coords]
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
            # only those the reference lacks: a crane coordinate that is also a
            # minimal one (the rotary crane's phi, s, l) keeps the flat
            # solution's own value, not its round trip through phi(mu) = q
            for k, v in _minimal_reference(self, ref).items():
                ref.setdefault(k, v)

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

    # -- pandas, xarray, Parquet, netCDF --------------------------------------------------
    def units(self, columns=None) -> dict[str, str]:
        """Unit of every column by name (``""`` where the model does not say):
        the problem's presentation, else units inferred from the equations
        (:func:`servodae.report.presentation.unit`); ``t`` in s, velocities
        ``_dot`` and dummies ``_hat`` per s, ``_tilde`` per s^2."""
        from .report.presentation import unit, units

        table = units(self.problem)
        out = {}
        for n in columns or self.columns():
            base, rate = n, ""
            for suffix, per in (("_dot", "/s"), ("_hat", "/s"), ("_ddot", "/s^2"), ("_tilde", "/s^2")):
                if n.endswith(suffix) and n != suffix:
                    base, rate = n[: -len(suffix)], per
                    break
            u = unit(self.problem, base, table)
            out[n] = u + rate if u else ""
        return out

    def _metadata(self) -> dict[str, str]:
        """What the exports carry besides the columns."""
        meta = {"problem": self.problem.name, "method": self.method_name}
        if self.formulation is not None:
            meta["formulation"] = self.formulation.name
        if getattr(self.problem, "description", ""):
            meta["description"] = self.problem.description
        return meta

    @property
    def method_name(self) -> str:
        """The integrator's name, or ``"flat reference"`` for the exact inverse."""
        return "flat reference" if self.method is None or self.method.kind == "algebraic" else self.method.name

    def to_pandas(self, columns=None, *, units_in_names: bool = False):
        """The solution as a :class:`pandas.DataFrame` indexed by time.

        Parameters
        ----------
        columns : sequence of str, optional
            Default :meth:`columns` (``t`` becomes the index).
        units_in_names : bool, optional
            Name the columns ``"F_t [N]"`` instead of ``"F_t"``.

        Returns
        -------
        DataFrame, shape (T, len(columns) - 1)
            Index ``t`` (s).  ``df.attrs["units"]`` maps every column to its
            unit; ``df.attrs`` also has ``problem``, ``method`` and
            ``formulation``.

        Examples
        --------
        >>> import servodae
        >>> df = servodae.solve(servodae.models.planar(), "flat", dt=0.5).to_pandas()
        >>> df.index.name, df.attrs["units"]["M_w"], round(float(df["M_w"].iloc[0]), 2)
        ('t', 'N m', -98.1)
        """
        pd = _need("pandas")
        names = [n for n in (columns or self.columns()) if n != "t"]
        units = self.units(names)
        df = pd.DataFrame({n: self[n] for n in names}, index=pd.Index(self.t, name="t"))
        if units_in_names:
            df.columns = [f"{n} [{units[n]}]" if units[n] else n for n in names]
        df.attrs.update(self._metadata())
        df.attrs["units"] = {"t": "s", **units}
        return df

    def to_xarray(self, columns=None):
        """The solution as an :class:`xarray.Dataset` on the time coordinate
        ``t`` (s): one variable per quantity with its ``units`` attribute,
        and ``problem``, ``method``, ``formulation`` as dataset attributes.

        Parameters
        ----------
        columns : sequence of str, optional
            Default :meth:`columns`.

        Returns
        -------
        Dataset with dimension ``t`` of length T
        """
        xr = _need("xarray")
        names = [n for n in (columns or self.columns()) if n != "t"]
        units = self.units(names)
        data = {n: ("t", self[n], {"units": units[n]} if units[n] else {}) for n in names}
        return xr.Dataset(data, coords={"t": ("t", self.t, {"units": "s", "long_name": "time"})}, attrs=self._metadata())

    def to_parquet(self, path, columns=None) -> Path:
        """Write :meth:`to_pandas` as a Parquet file (pyarrow), atomically; the
        units and the metadata travel in ``attrs`` (``pandas.read_parquet``
        gives them back)."""
        df = self.to_pandas(columns)
        _need("pyarrow")
        path = Path(path)
        with atomic_path(path) as tmp:
            df.to_parquet(tmp, engine="pyarrow")
        return path

    def to_netcdf(self, path, columns=None) -> Path:
        """Write :meth:`to_xarray` as a netCDF file, atomically (the engine
        xarray finds: netCDF4, h5netcdf, or SciPy's netCDF3 writer)."""
        ds = self.to_xarray(columns)
        path = Path(path)
        with atomic_path(path) as tmp:
            ds.to_netcdf(tmp)
        return path

    # -- display -------------------------------------------------------------------------
    def __repr__(self) -> str:
        f = "" if self.formulation is None else f" on {self.formulation.name}"
        return f"<Solution {self.problem.name}: {self.method_name}{f}, {self.t.size} points, t in [{self.t[0]:g}, {self.t[-1]:g}]>"

    def _repr_html_(self) -> str:
        """A compact summary for Jupyter: the problem, the method, the largest
        error of every control and coordinate against REF, and a small plot
        of the controls (NUM against REF)."""
        esc = html.escape
        c = self.problem
        units = self.units()
        dt = float(np.max(np.diff(self.t))) if self.t.size > 1 else 0.0
        exact = self.method_name == "flat reference"
        head = (
            f"<b>{esc(c.name)}</b>{(' &mdash; ' + esc(c.description)) if getattr(c, 'description', '') else ''}<br>"
            f"method <code>{esc(self.method_name)}</code>"
            f"{' on ' + esc(self.formulation.name) if self.formulation is not None else ''}, "
            f"{self.t.size} points, t = {self.t[0]:g} .. {self.t[-1]:g} s" + (f", dt = {dt:g} s" if dt else "")
        )
        if self.stats is not None and getattr(self.stats, "steps", 0):
            head += f", {self.stats.steps} steps, {self.stats.newton_iterations} Newton iterations"
        coords = [s.name for s in c.coordinates]
        names = [n for n in [s.name for s in c.u] + coords if n in self]
        try:
            ref = None if exact else self.reference()
            err = None if exact else self.errors([n for n in names if n in ref])
        except ServoDAEError as e:
            ref, err, head = None, None, head + f"<br>REF not available: {esc(str(e))}"
        rows = []
        for n in names:
            u = f" [{esc(units[n])}]" if units.get(n) else ""
            v = self[n]
            cell = f"{np.min(v):.4g} .. {np.max(v):.4g}"
            e = "" if err is None or n not in err else f"<td>{err[n]:.3g}</td>"
            rows.append(f"<tr><td><code>{esc(n)}</code>{u}</td><td>{cell}</td>{e}</tr>")
        title = "<th>range</th>" + ("<th>max |NUM &minus; REF|</th>" if err is not None else "")
        table = f"<table><tr><th>quantity</th>{title}</tr>{''.join(rows)}</table>"
        if exact:
            table += "<i>the exact inverse (REF) itself</i>"
        img = self._plot_png(None if ref is None else self._smooth_reference(ref))
        plot = f'<img alt="controls of {esc(c.name)}" src="data:image/png;base64,{img}">' if img else ""
        return f'<div class="servodae-solution">{head}{table}{plot}</div>'

    def _smooth_reference(self, ref: dict, points: int = 201) -> dict:
        """REF on a grid fine enough to draw as a curve (``ref`` itself when
        the solution's grid already is)."""
        if self.t.size >= points // 2:
            return ref
        try:
            return (self._exact or exact_reference(self.problem))(np.linspace(self.t[0], self.t[-1], points))
        except ServoDAEError:
            return ref

    def _plot_png(self, ref=None, dpi: int = 90) -> str:
        """The controls (NUM markers, REF line) as a base64 PNG, one small
        panel per control."""
        from matplotlib.figure import Figure

        from .report.plotting import NUM_STYLE, REF_STYLE, axis_label, tight_layout

        controls = [s.name for s in self.problem.u if s.name in self]
        if not controls:
            return ""
        fig = Figure(figsize=(2.7 * len(controls), 1.9))
        axes = fig.subplots(1, len(controls), squeeze=False)[0]
        every = max(1, self.t.size // 30)
        for ax, n in zip(axes, controls):
            if ref is not None and n in ref:
                ax.plot(ref["t"], ref[n], label="REF", **REF_STYLE)
                ax.plot(self.t, self[n], linestyle="none", markevery=every, label="NUM", **NUM_STYLE)
            else:
                ax.plot(self.t, self[n], **REF_STYLE)
            ax.set_xlabel("t [s]", fontsize=8)
            ax.set_ylabel(axis_label(self.problem, n), fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
        if ref is not None:
            axes[0].legend(fontsize=7, frameon=False)
        tight_layout(fig, pad=0.4)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        return base64.b64encode(buf.getvalue()).decode("ascii")


def _need(module: str):
    """Import an optional dependency, or say how to install it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"this export needs {module}; install it with: pip install 'servodae[data]' (pandas, xarray, pyarrow)"
        ) from None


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
