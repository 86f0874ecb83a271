"""Planar overhead crane of the seed paper (Sect. 6, Fig. 2), with its
drawing (side view of rail, trolley, rope and load) and its study in the
report (Sect. 6.4, Figs. 3-5)."""

from __future__ import annotations

import numpy as np
import sympy as sp

from ..problems import CraneProblem
from ..report.presentation import Presentation, Scene, Study
from ..symbolic import derivative as _d
from ..symbolic import symbol as _s
from ._common import GRAVITY, TROLLEY_ANIMATION, cable_conditions

__all__ = ["planar", "PlanarScene", "PRESENTATION"]


def planar(
    *, start=(0.0, -4.0), end=(5.0, -1.0), t0: float = 0.0, tf: float = 3.0, profile: str = "poly9", **params: float
) -> CraneProblem:
    """Planar overhead crane of Sect. 6 (Fig. 2).

    ``p = (s, l)`` trolley position and rope length, ``x = (x, z)`` load,
    ``u = (F_t, M_w)`` trolley force and winch torque.  Data of Sect. 6.4:
    ``m_t = 10, m = 100, J = 0.1, r = 0.1, g = 9.81``, rest-to-rest maneuver
    (28)-(29) from ``(0, -4)`` to ``(5, -1)`` in 3 s.  Minimal coordinates
    ``(s, l, phi)``, ``phi`` the rope angle (Sect. 6.3).
    """
    from ..trajectories import rest_to_rest

    s, l, x, z = map(_s, "s l x z".split())
    m_t, m, J, r, g = map(_s, "m_t m J r g".split())
    T = sp.Rational(1, 2) * (m_t * _d(s) ** 2 + J / r**2 * _d(l) ** 2 + m * (_d(x) ** 2 + _d(z) ** 2))
    V = m * g * z
    F_t, M_w, lam = _s("F_t"), _s("M_w"), _s("lambda")
    phi = _s("phi")
    values = dict(m_t=10.0, m=100.0, J=0.1, r=0.1, g=GRAVITY)
    values.update(params)
    problem = CraneProblem.from_energies(
        [s, l],
        [x, z],
        T,
        V,
        constraints=[sp.Rational(1, 2) * ((x - s) ** 2 + z**2 - l**2)],
        controls=[F_t, M_w],
        generalized_forces=[F_t, M_w / r],
        lam=[lam],
        params=values,
        reference=rest_to_rest(start, end, t0, tf, profile=profile),
        minimal=([s, l, phi], [s, l, s + l * sp.sin(phi), -l * sp.cos(phi)]),
        minimal_split=[l, phi],  # the seed's split, Sect. 6.3
        initial_guess={"s": start[0], "l": -start[1], "x": start[0], "z": start[1], "phi": 0.0},
        conditions=cable_conditions(l, lam),
        name="planar",
        description="planar overhead crane (seed Sect. 6): trolley s, rope l, load (x, z)",
    )
    problem.presentation = PRESENTATION
    return problem


class PlanarScene(Scene):
    """Side view: the rail (``z = 0``), the trolley (box at ``s``), the rope
    from the trolley to the load ``(x, z)``, the load path (dotted)."""

    def __init__(self, ax, problem, values):
        super().__init__(ax, problem, values)
        v = self.values
        xs = np.concatenate([v["s"], v["x"]])
        lo, hi = xs.min(), xs.max()
        span = max(hi - lo, 1.0)
        self.box_w = 0.07 * span + 0.15
        self.box_h = 0.45 * self.box_w
        zmin = min(v["z"].min(), 0.0)
        ax.plot([lo - 0.15 * span, hi + 0.15 * span], [0, 0], color="0.35", linewidth=3, solid_capstyle="butt", zorder=1)
        ax.plot(v["x"], v["z"], color="0.6", linestyle=":", linewidth=1, zorder=1, label="load path")
        ax.set_xlim(lo - 0.18 * span, hi + 0.18 * span)
        ax.set_ylim(zmin - 0.1 * span, 0.25 * span)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("z [m]")
        ax.grid(True, alpha=0.25)

    def add(self, color, alpha=1.0, label=None):
        from matplotlib.patches import Rectangle

        ax = self.ax
        kw = dict(color=color, alpha=alpha)
        box = Rectangle((0, 0), self.box_w, self.box_h, facecolor=color, edgecolor="k", linewidth=0.8, alpha=alpha, zorder=4)
        ax.add_patch(box)
        (rope,) = ax.plot([], [], linewidth=1.2, zorder=3, **kw)
        (load,) = ax.plot([], [], "o", markersize=11, markeredgecolor="k", zorder=5, label=label, **kw)
        return {"box": box, "rope": rope, "load": load}

    def move(self, parts, at):
        s, x, z = at["s"], at["x"], at["z"]
        parts["box"].set_xy((s - self.box_w / 2, 0.0))
        parts["rope"].set_data([s, x], [0.0, z])
        parts["load"].set_data([x], [z])
        return list(parts.values())


def _snapshot_caption(v, n: int) -> str:
    t = v["t"]
    lead = float(np.max(v["s"] - v["x"]))
    lag = float(np.max(v["x"] - v["s"]))
    return (
        f"The crane at {n} instants from t = {t[0]:g} to {t[-1]:g} s (dark to yellow): the load (dot) moves on the "
        f"prescribed straight line (dotted) from ({v['x'][0]:.3g}, {v['z'][0]:.3g}) to ({v['x'][-1]:.3g}, "
        f"{v['z'][-1]:.3g}) m while the trolley (box on the rail) runs up to {lead:.2f} m ahead of it when "
        f"accelerating and up to {lag:.2f} m behind it when braking, and the rope is hoisted from "
        f"{v['l'][0]:.3g} to {v['l'][-1]:.3g} m."
    )


PRESENTATION = Presentation(
    scene=PlanarScene,
    units={"s": "m", "l": "m", "x": "m", "z": "m", "phi": "rad", "F_t": "N", "M_w": "N m"},
    study=Study(
        title="Planar overhead crane",
        section="Sect. 6.4",
        figure_dts=(0.1, 0.01),
        paper_figures=(3, 4),
        snapshot_figure=5,
        convergence_dts=tuple(0.1 / 2**k for k in range(6)),
        fine_points=601,
        snapshot_caption=_snapshot_caption,
        animation_caption=TROLLEY_ANIMATION,
    ),
)
