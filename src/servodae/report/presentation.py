"""How a model is shown: its drawing, its units, and what the report says.

A problem may carry ``problem.presentation``, a :class:`Presentation`; the
catalogue models (:mod:`servodae.models`) set one in their factories, a
user's model may.  The figures (:mod:`servodae.report.plotting`), the report
(:mod:`servodae.report.html`) and the command line read it and never look
at a model's name or its coordinate names:

* :attr:`Presentation.scene` -- a :class:`Scene` subclass: what to draw for
  given coordinate values (snapshots, animations);
* :attr:`Presentation.units` -- units of quantities by name (axis labels,
  the error summary of ``servodae solve``);
* :attr:`Presentation.study` -- a :class:`Study`: what ``servodae
  reproduce`` computes for a catalogue model and the captions saying what
  to see.

Without a presentation a problem gets :class:`LoadScene` (the load path and
the load) and the units of :func:`inferred_units`.

Examples
--------
A drawing of a load hanging from a fixed point, for a model with load
coordinates ``(x, z)``:

>>> class Pendulum(Scene):
...     def __init__(self, ax, problem, values):
...         super().__init__(ax, problem, values)
...         ax.plot(self.values["x"], self.values["z"], ":", color="0.6", label="load path")
...         ax.set_aspect("equal")
...     def add(self, color, alpha=1.0, label=None):
...         (rope,) = self.ax.plot([], [], color=color, alpha=alpha)
...         (load,) = self.ax.plot([], [], "o", color=color, alpha=alpha, label=label)
...         return {"rope": rope, "load": load}
...     def move(self, parts, at):
...         parts["rope"].set_data([0.0, at["x"]], [0.0, at["z"]])
...         parts["load"].set_data([at["x"]], [at["z"]])
...         return list(parts.values())
>>> look = Presentation(scene=Pendulum, units={"x": "m", "z": "m"})

``problem.presentation = look`` in the model's ``problem()`` then draws it in
``servodae animate`` and the snapshots.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Mapping

import numpy as np
import sympy as sp

__all__ = [
    "Presentation",
    "Study",
    "Scene",
    "LoadScene",
    "LoadScene3D",
    "presentation_of",
    "scene_for",
    "units",
    "inferred_units",
    "unit",
]


# -- the drawing -----------------------------------------------------------------------
class Scene:
    """What to draw of a problem for a given motion: the parts that stay and
    the parts that move.

    The contract a drawing keeps (the figures call nothing else):

    * class attributes :attr:`three_d` (3D axes) and :attr:`figsize`;
    * ``__init__(ax, problem, values)`` draws the static parts for the whole
      motion (rails, masts, the load path) and sets up the axes (limits,
      labels, aspect); call ``super().__init__`` first, it stores the values
      as :attr:`values`;
    * :meth:`add` creates one set of moving parts in one colour and returns
      them as a dict of artists (empty: :meth:`move` places them);
    * :meth:`move` puts them at one instant and returns the artists changed.

    Parameters
    ----------
    ax : matplotlib Axes (``Axes3D`` when :attr:`three_d`)
    problem : CraneProblem or ServoProblem
    values : Solution or mapping of str -> ndarray, shape (T,)
        ``t`` and the coordinates over time, usually the flat reference.
    """

    three_d: ClassVar[bool] = False
    figsize: ClassVar[tuple[float, float]] = (7.2, 4.4)

    def __init__(self, ax, problem, values: Mapping[str, Any]):
        self.ax = ax
        self.problem = problem
        self.values = {k: np.asarray(values[k]) for k in _keys(values)}

    def add(self, color, alpha: float = 1.0, label: str | None = None) -> dict:
        """New moving parts drawn in ``color``; ``label`` goes into the legend."""
        raise NotImplementedError

    def move(self, parts: dict, at: Mapping[str, float]) -> list:
        """Place ``parts`` (from :meth:`add`) at one instant; ``at`` maps every
        name of :attr:`values` to its value then.  Returns the artists."""
        raise NotImplementedError

    def at(self, k: int) -> dict[str, float]:
        """The values at time index ``k``."""
        return {n: v[k] for n, v in self.values.items()}


class LoadScene(Scene):
    """The generic drawing of a problem without a presentation: the path of
    its outputs (dotted) and the outputs (dot) in the plane of the first two
    (one output: on a line) -- a crane's load ``x``, a servo problem's
    ``s(mu)`` evaluated on its coordinates."""

    NOTE = "load only: the model has no drawing (problem.presentation)"

    def __init__(self, ax, problem, values):
        super().__init__(ax, problem, values)
        self.load_names = list(problem.output_names)
        missing = [n for n in self.load_names if n not in self.values]
        if missing:  # outputs that are functions of the coordinates, s(mu)
            self.values.update({n: v for n, v in problem.output_values(self.values).items() if n in missing})
        pts = [self.values[n] for n in self.load_names]
        if self.three_d:
            ax.text2D(0.98, 0.02, self.NOTE, transform=ax.transAxes, ha="right", fontsize=7, color="0.4")
            ax.plot(*pts[:3], color="0.6", linestyle=":", linewidth=1, label="load path")
            ax.set_zlabel(f"{self.load_names[2]} [{unit(problem, self.load_names[2])}]")
        else:
            ax.text(0.98, 0.02, self.NOTE, transform=ax.transAxes, ha="right", fontsize=7, color="0.4")
            ax.plot(pts[0], pts[1] if len(pts) > 1 else np.zeros_like(pts[0]), color="0.6", linestyle=":", label="load path")
            ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"{self.load_names[0]} [{unit(problem, self.load_names[0])}]")
        if len(pts) > 1:
            ax.set_ylabel(f"{self.load_names[1]} [{unit(problem, self.load_names[1])}]")

    def add(self, color, alpha=1.0, label=None):
        kw = dict(color=color, alpha=alpha, markersize=9, markeredgecolor="k", label=label)
        if self.three_d:
            (load,) = self.ax.plot([], [], [], "o", **kw)
        else:
            (load,) = self.ax.plot([], [], "o", **kw)
        return {"load": load}

    def move(self, parts, at):
        pts = [[at[n]] for n in self.load_names]
        if self.three_d:
            parts["load"].set_data_3d(*pts[:3])
        else:
            parts["load"].set_data(pts[0], pts[1] if len(pts) > 1 else [0.0])
        return list(parts.values())


class LoadScene3D(LoadScene):
    """:class:`LoadScene` in 3D, for three load coordinates."""

    three_d = True
    figsize = (7.2, 5.6)


# -- the report's settings ---------------------------------------------------------------
def _load_snapshots(values: Mapping[str, np.ndarray], n: int) -> str:
    return f"The load at {n} instants of the maneuver."


@dataclass(frozen=True)
class Study:
    """What ``servodae reproduce`` computes and says for one catalogue model.

    Parameters
    ----------
    title : str
        Section title, e.g. ``"Planar overhead crane"``.
    section : str
        The paper's section of the study, e.g. ``"Sect. 6.4"``.
    figure_dts : tuple of float
        Step sizes of the NUM-against-REF figures.
    paper_figures : tuple of int
        The paper's figure for each of ``figure_dts``.
    snapshot_figure : int or None
        The paper's figure of the snapshots.
    convergence_dts : tuple of float
        Step sizes of the convergence study (halved from the largest).
    fine_points : int
        Time points of the flat reference (REF) in the figures.
    snapshot_caption : callable (values, n) -> str
        What to see in the snapshots: ``values`` is the flat reference
        (name -> array), ``n`` the number of instants drawn.
    animation_caption : str
        What to see in the animation (completes "Animation of the same
        maneuver ...: ").
    convergence_note : str
        A sentence appended to the caption of the convergence figure
        (e.g. where the reference is less smooth).
    """

    title: str
    section: str
    figure_dts: tuple[float, ...]
    paper_figures: tuple[int, ...]
    snapshot_figure: int | None
    convergence_dts: tuple[float, ...]
    fine_points: int
    snapshot_caption: Callable[[Mapping[str, np.ndarray], int], str] = _load_snapshots
    animation_caption: str = "watch the load follow its path and come to rest at the target."
    convergence_note: str = ""


@dataclass(frozen=True)
class Presentation:
    """How a problem is shown; set as ``problem.presentation``.

    Parameters
    ----------
    scene : Scene subclass, optional
        The drawing; default :class:`LoadScene` (or :class:`LoadScene3D`).
    units : mapping of str -> str
        Units of quantities by name (coordinates, minimal coordinates,
        controls, multipliers), e.g. ``{"phi": "rad", "M_w": "N m"}``;
        ``<name>_dot`` gets ``<unit>/s``.  Names not given get
        :func:`inferred_units`.
    study : Study, optional
        Settings and captions of ``servodae reproduce``; catalogue models
        with a study get a section of the report.
    """

    scene: type[Scene] | None = None
    units: Mapping[str, str] = field(default_factory=dict)
    study: Study | None = None


def presentation_of(problem) -> Presentation | None:
    """``problem.presentation``, or ``None`` for a problem without one."""
    return getattr(problem, "presentation", None)


def scene_for(problem) -> type[Scene]:
    """The problem's drawing, or the generic :class:`LoadScene`."""
    pres = presentation_of(problem)
    if pres is not None and pres.scene is not None:
        return pres.scene
    return LoadScene3D if len(problem.output_names) == 3 else LoadScene


# -- units ------------------------------------------------------------------------------
def inferred_units(problem) -> dict[str, str]:
    """SI units of coordinates and controls, from the model's equations.

    A coordinate (crane, load or minimal) that appears in the argument of a
    trigonometric function of the mass matrix, the forces, the constraints
    or the coordinate map is an angle (rad), any other is a length (m).  A
    control that acts only on angles, or is named as a moment in the paper's
    notation (``M_...``, ``T_...``), is a torque (N m), any other a force (N).
    """
    driven, B, coords = list(problem.driven_coordinates), problem.input_matrix, list(problem.coordinates)
    exprs = [problem.mass_matrix, problem.forcing, problem.constraints, problem.outputs]
    minimal = problem.minimal
    if minimal is not None:
        coords += [s for s in minimal[0] if s not in coords]
        exprs.append(minimal[1])
    args: set = set()
    for e in exprs:
        if isinstance(e, sp.MatrixBase):
            for a in e.atoms(sp.sin, sp.cos, sp.tan):
                args |= a.free_symbols
    out = {s.name: ("rad" if s in args else "m") for s in coords}
    for i, c in enumerate(problem.u):
        acts_on = [driven[j].name for j in range(B.shape[1]) if B[i, j] != 0]
        torque = c.name[:1] in ("M", "T") or (bool(acts_on) and all(out[n] == "rad" for n in acts_on))
        out[c.name] = "N m" if torque else "N"
    return out


def units(problem) -> dict[str, str]:
    """Units of the problem's quantities by name: the presentation's, then
    :func:`inferred_units` for the rest."""
    if getattr(problem, "planned", False):  # a plan keeps the table (servodae.plan: no equations)
        return dict(problem.units)
    out = inferred_units(problem)
    pres = presentation_of(problem)
    if pres is not None:
        out.update(pres.units)
    return out


def unit(problem, name: str, table: Mapping[str, str] | None = None) -> str:
    """Unit of quantity ``name`` of ``problem`` (``""`` if unknown).

    ``t`` is in s; ``<name>_dot`` has the unit of ``<name>`` per second.
    ``table`` is :func:`units` of the problem, if the caller has it.
    """
    if name == "t":
        return "s"
    table = units(problem) if table is None else table
    if name in table:
        return table[name]
    if name.endswith("_dot") and name[:-4] in table and table[name[:-4]]:
        return table[name[:-4]] + "/s"
    return ""


def _keys(obj) -> list[str]:
    if hasattr(obj, "columns") and callable(obj.columns):
        return list(obj.columns())
    return list(obj.keys())
