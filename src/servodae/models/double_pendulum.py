"""A planar overhead crane whose load hangs below a hook on a second rope:
the double-pendulum crane.  Trolley ``s`` (force ``F_t``), winch rope ``l``
to the hook (torque ``M_w``), hook angle ``phi1``, and a load on a rope of
fixed length ``L2`` at angle ``phi2``; the load position is prescribed.  In
minimal coordinates (1a)-(1b) the servo constraints have relative degree 6:
index 7, three rounds of minimal extension, differentially flat.  (As a crane
of form (2) it does not fit: the hook is neither a crane coordinate driven by
a control nor a prescribed load coordinate.)"""

from __future__ import annotations

import numpy as np
import sympy as sp

from ..problems import ServoProblem
from ..report.presentation import Presentation, Scene
from ..symbolic import derivative as _d
from ..symbolic import diff_t
from ..symbolic import symbol as _s
from ._common import GRAVITY

__all__ = ["double_pendulum_crane", "DoublePendulumScene", "PRESENTATION"]

_S, _L, _PHI1, _PHI2, _L2 = map(_s, "s l phi1 phi2 L2".split())
#: The hook below the trolley and the load below the hook, in the plane (x, z).
HOOK = (_S + _L * sp.sin(_PHI1), -_L * sp.cos(_PHI1))
LOAD = (HOOK[0] + _L2 * sp.sin(_PHI2), HOOK[1] - _L2 * sp.cos(_PHI2))


def double_pendulum_crane(
    *,
    start=(0.0, -4.0),
    end=(3.0, -2.0),
    t0: float = 0.0,
    tf: float = 5.0,
    profile: str = "smoothstep",
    rest_order: int = 6,
    **params: float,
) -> ServoProblem:
    """The double-pendulum crane (index 7).

    Defaults: trolley ``m_t = 10``, winch ``J = 0.1, r = 0.1``, hook
    ``m_h = 20``, load ``m = 100`` on ``L2 = 1`` m, ``g = 9.81``; a smoothstep
    maneuver at rest to order 6 (the relative degree) at both ends.
    """
    from ..trajectories import rest_to_rest

    s, l, p1, p2 = _S, _L, _PHI1, _PHI2
    m_t, J, r, m_h, m, g = map(_s, "m_t J r m_h m g".split())
    (xh, zh), (xl, zl) = HOOK, LOAD
    coords = [s, l, p1, p2]

    def dt(e):
        return diff_t(e, coords)

    T = (m_t * _d(s) ** 2 + J / r**2 * _d(l) ** 2 + m_h * (dt(xh) ** 2 + dt(zh) ** 2) + m * (dt(xl) ** 2 + dt(zl) ** 2)) / 2
    V = g * (m_h * zh + m * zl)
    F_t, M_w = _s("F_t"), _s("M_w")
    values = dict(m_t=10.0, J=0.1, r=0.1, m_h=20.0, m=100.0, L2=1.0, g=GRAVITY)
    values.update(params)
    hook_depth = -float(start[1]) - values["L2"]
    problem = ServoProblem.from_energies(
        coords,
        T,
        V,
        outputs=[xl, zl],
        controls=[F_t, M_w],
        generalized_forces=[F_t, M_w / r, 0, 0],
        params=values,
        reference=rest_to_rest(start, end, t0, tf, profile=profile, **({"rest_order": rest_order} if profile == "smoothstep" else {})),
        initial_guess={"s": start[0], "l": hook_depth, "phi1": 0.0, "phi2": 0.0},
        gamma=["x_d", "z_d"],
        name="double_pendulum",
    )
    problem.description = "planar crane with a hook and the load on a second rope (double pendulum): index 7, load (x, z) prescribed"
    problem.presentation = PRESENTATION
    return problem


class DoublePendulumScene(Scene):
    """Side view: the rail (``z = 0``), the trolley (box at ``s``), the
    rope to the hook (:data:`HOOK`, small dot), the second rope to the load
    (the outputs ``s(mu)``, large dot) and the load path (dotted)."""

    def __init__(self, ax, problem, values):
        super().__init__(ax, problem, values)
        v = self.values
        args = [v[c.name] for c in problem.coordinates]
        hook = sp.lambdify([*problem.coordinates, *problem.param_symbols], list(HOOK), modules="numpy")(*args, *problem.param_values())
        self.values["x_hook"], self.values["z_hook"] = (np.broadcast_to(np.asarray(h, dtype=float), args[0].shape) for h in hook)
        self.load = list(problem.output_names)  # the load (x, z): the prescribed outputs
        self.values.update(problem.output_values(v))
        x, z = self.values[self.load[0]], self.values[self.load[1]]
        xs = np.concatenate([v["s"], x, self.values["x_hook"]])
        lo, hi = xs.min(), xs.max()
        span = max(hi - lo, 1.0, -z.min())
        self.box_w = 0.07 * span + 0.15
        self.box_h = 0.45 * self.box_w
        ax.plot([lo - 0.15 * span, hi + 0.15 * span], [0, 0], color="0.35", linewidth=3, solid_capstyle="butt", zorder=1)
        ax.plot(x, z, color="0.6", linestyle=":", linewidth=1, zorder=1, label="load path")
        ax.set_xlim(lo - 0.18 * span, hi + 0.18 * span)
        ax.set_ylim(min(z.min(), 0.0) - 0.1 * span, 0.25 * span)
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
        (ropes,) = ax.plot([], [], linewidth=1.2, zorder=3, **kw)
        (hook,) = ax.plot([], [], "o", markersize=5, markeredgecolor="k", zorder=5, **kw)
        (load,) = ax.plot([], [], "o", markersize=11, markeredgecolor="k", zorder=5, label=label, **kw)
        return {"box": box, "ropes": ropes, "hook": hook, "load": load}

    def move(self, parts, at):
        s, xh, zh = at["s"], at["x_hook"], at["z_hook"]
        x, z = at[self.load[0]], at[self.load[1]]
        parts["box"].set_xy((s - self.box_w / 2, 0.0))
        parts["ropes"].set_data([s, xh, x], [0.0, zh, z])
        parts["hook"].set_data([xh], [zh])
        parts["load"].set_data([x], [z])
        return list(parts.values())


#: How the double-pendulum crane is shown: its side view; its outputs are
#: the load's position in metres.
PRESENTATION = Presentation(scene=DoublePendulumScene, units={"s1": "m", "s2": "m"})
