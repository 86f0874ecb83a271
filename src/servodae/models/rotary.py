"""Rotary crane of the seed paper (Sect. 7, Fig. 6), with its drawing (3D
view of mast, bridge, trolley, rope and load) and its study in the report
(Sect. 7.4, Figs. 7-9)."""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

from ..problems import CraneProblem
from ..report.presentation import Presentation, Scene, Study
from ..symbolic import derivative as _d
from ..symbolic import symbol as _s
from ._common import GRAVITY, TROLLEY_ANIMATION, cable_conditions

__all__ = ["rotary", "RotaryScene", "PRESENTATION"]


def rotary(
    *,
    start=(5.0, 0.0, -5.0),
    end=(-2.0, 2.0, -2.0),
    t0: float = 0.0,
    tf: float = 20.0,
    profile: str = "three_phase",
    **params: float,
) -> CraneProblem:
    """Rotary crane of Sect. 7 (Fig. 6).

    ``p = (phi, s, l)`` bridge angle, trolley position on the girder and rope
    length, ``x = (x, y, z)`` load, ``u = (M_b, F_t, M_w)``.  Data of
    Sect. 7.4: ``m = 100, m_t = 10, J_w = 0.1, r_w = 0.1, J_b = 480``;
    three-phase rest-to-rest maneuver (as corrected in the errata of the
    seed's transcription) from ``(5, 0, -5)`` to ``(-2, 2, -2)`` in 20 s.
    Minimal coordinates ``(phi, s, l, theta1, theta2)`` (31).
    """
    from ..trajectories import rest_to_rest

    ph, s, l, x, y, z = map(_s, "phi s l x y z".split())
    th1, th2 = _s("theta1"), _s("theta2")
    m_t, m, J_b, J_w, r_w, g = map(_s, "m_t m J_b J_w r_w g".split())
    T = sp.Rational(1, 2) * (
        (J_b + m_t * s**2) * _d(ph) ** 2 + m_t * _d(s) ** 2 + J_w / r_w**2 * _d(l) ** 2 + m * (_d(x) ** 2 + _d(y) ** 2 + _d(z) ** 2)
    )
    V = m * g * z
    M_b, F_t, M_w, lam = _s("M_b"), _s("F_t"), _s("M_w"), _s("lambda")
    # load = suspension point - l * t(phi, theta1, theta2), Sect. 7.3
    t_vec = sp.Matrix(
        [
            -(sp.sin(th2) * sp.cos(ph) + sp.cos(th2) * sp.sin(th1) * sp.sin(ph)),
            sp.cos(th2) * sp.sin(th1) * sp.cos(ph) - sp.sin(th2) * sp.sin(ph),
            sp.cos(th2) * sp.cos(th1),
        ]
    )
    load = sp.Matrix([s * sp.cos(ph), s * sp.sin(ph), 0]) - l * t_vec
    values = dict(m_t=10.0, m=100.0, J_b=480.0, J_w=0.1, r_w=0.1, g=GRAVITY)
    values.update(params)
    r0 = (start[0] ** 2 + start[1] ** 2) ** 0.5
    problem = CraneProblem.from_energies(
        [ph, s, l],
        [x, y, z],
        T,
        V,
        constraints=[sp.Rational(1, 2) * ((x - s * sp.cos(ph)) ** 2 + (y - s * sp.sin(ph)) ** 2 + z**2 - l**2)],
        controls=[M_b, F_t, M_w],
        generalized_forces=[M_b, F_t, M_w / r_w],
        lam=[lam],
        params=values,
        reference=rest_to_rest(start, end, t0, tf, profile=profile),
        minimal=([ph, s, l, th1, th2], [ph, s, l, *load]),
        minimal_split=[l, th1, th2],  # the seed's split, Sect. 7.3
        initial_guess={
            "phi": math.atan2(start[1], start[0]),
            "s": r0,
            "l": -start[2],
            "x": start[0],
            "y": start[1],
            "z": start[2],
            "theta1": 0.0,
            "theta2": 0.0,
        },
        conditions=cable_conditions(l, lam),
        name="rotary",
        description="rotary crane (seed Sect. 7): bridge angle phi, trolley s, rope l, load (x, y, z)",
    )
    problem.presentation = PRESENTATION
    return problem


class RotaryScene(Scene):
    """3D view: the mast on the slewing axis, the bridge at angle ``phi``,
    the trolley at ``s`` on it, the rope down to the load ``(x, y, z)``, the
    circle the bridge tip sweeps (on the ground) and the load path (dotted)."""

    three_d = True
    figsize = (7.2, 5.6)

    def __init__(self, ax, problem, values):
        super().__init__(ax, problem, values)
        v = self.values
        x, y, z = v["x"], v["y"], v["z"]
        self.bridge = 1.15 * max(v["s"].max(), 1.0)
        self.ground = min(z.min(), 0.0) - 0.6
        ax.plot([0, 0], [0, 0], [self.ground, 0.35], color="0.2", linewidth=4, zorder=1)
        ax.plot(x, y, z, color="0.6", linestyle=":", linewidth=1, label="load path")
        r = self.bridge
        th = np.linspace(0, 2 * np.pi, 120)
        ax.plot(r * np.cos(th), r * np.sin(th), np.full_like(th, self.ground), color="0.85", linewidth=0.8)
        lim = r * 1.05
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_zlim(self.ground, 0.5)
        ax.set_box_aspect((2 * lim, 2 * lim, 0.5 - self.ground))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.view_init(elev=24, azim=-58)

    def add(self, color, alpha=1.0, label=None):
        ax = self.ax
        kw = dict(color=color, alpha=alpha)
        (bridge,) = ax.plot([], [], [], linewidth=3, **kw)
        (trolley,) = ax.plot([], [], [], "s", markersize=7, markeredgecolor="k", **kw)
        (rope,) = ax.plot([], [], [], linewidth=1.2, **kw)
        (load,) = ax.plot([], [], [], "o", markersize=9, markeredgecolor="k", label=label, **kw)
        return {"bridge": bridge, "trolley": trolley, "rope": rope, "load": load}

    def move(self, parts, at):
        c, sn = np.cos(at["phi"]), np.sin(at["phi"])
        s, x, y, z = at["s"], at["x"], at["y"], at["z"]
        parts["bridge"].set_data_3d([0, self.bridge * c], [0, self.bridge * sn], [0, 0])
        parts["trolley"].set_data_3d([s * c], [s * sn], [0])
        parts["rope"].set_data_3d([s * c, x], [s * sn, y], [0, z])
        parts["load"].set_data_3d([x], [y], [z])
        return list(parts.values())


def _snapshot_caption(v, n: int) -> str:
    t = v["t"]
    tilt = max(float(np.max(np.abs(v[k]))) for k in ("theta1", "theta2") if k in v)
    return (
        f"The rotary crane at {n} instants from t = {t[0]:g} to {t[-1]:g} s (dark to yellow): the bridge turns "
        f"from phi = {v['phi'][0]:.3g} to {v['phi'][-1]:.3g} rad about the mast, the trolley (square) moves "
        f"between s = {v['s'].min():.3g} and {v['s'].max():.3g} m so that the load (dot) follows the straight "
        f"line (dotted), and the rope stays almost vertical (rope angles at most {tilt:.3f} rad) because the "
        f"maneuver is slow."
    )


PRESENTATION = Presentation(
    scene=RotaryScene,
    units={
        "phi": "rad",
        "s": "m",
        "l": "m",
        "x": "m",
        "y": "m",
        "z": "m",
        "theta1": "rad",
        "theta2": "rad",
        "M_b": "N m",
        "F_t": "N",
        "M_w": "N m",
    },
    study=Study(
        title="Rotary crane",
        section="Sect. 7.4",
        figure_dts=(1.0, 0.1),
        paper_figures=(7, 8),
        snapshot_figure=9,
        convergence_dts=tuple(1.0 / 2**k for k in range(6)),
        fine_points=801,
        snapshot_caption=_snapshot_caption,
        animation_caption=TROLLEY_ANIMATION,
        convergence_note="The three-phase reference is only C^4 at t = 5 and 15 s, which can cap the orders of the high-order methods.",
    ),
)
