"""A chain of masses coupled by springs, the textbook servo problem (Blajer
and Kolodziejczyk; Altmann and Heiland 2017): a force on the first mass, the
position of the last one prescribed.  Purely tangential realization: the
servo constraint of ``n`` masses has relative degree ``2n`` and the DAE (1)
index ``2n + 1``; it is differentially flat, with the exact inverse given by
the recursion ``x_n = y``, ``x_(k-1) = x_k + (m_k x_k'' + k (x_k - x_(k+1))) / k``,
``F = m_1 x_1'' + k (x_1 - x_2)`` (``F = (m1 m2 / k) y'''' + (m1 + m2) y''``
for two masses)."""

from __future__ import annotations

import numpy as np

from ..problems import ServoProblem
from ..report.presentation import Presentation, Scene
from ..symbolic import derivative as _d
from ..symbolic import symbol as _s

__all__ = ["chain", "two_mass_chain", "ChainScene", "PRESENTATION"]


def chain(
    n: int = 3,
    *,
    start: tuple = (0.0,),
    end: tuple = (1.0,),
    t0: float = 0.0,
    tf: float = 5.0,
    profile: str = "smoothstep",
    rest_order: int | None = None,
    masses=None,
    k: float = 4.0,
) -> ServoProblem:
    """``n`` masses on a line, springs of stiffness ``k`` between neighbours.

    Minimal coordinates ``x1 .. xn`` (positions, measured from the rest
    positions), control ``F`` on mass 1, output ``y = xn``.  Default masses
    ``1, 1.5, 2, ...``.  The reference moves the last mass from ``start`` to
    ``end``; by default a smoothstep at rest to the order ``2n`` of the
    servo constraint's relative degree, so that every mass is at rest at
    both ends (``profile="poly9"`` gives the seed's (29), at rest to order 4
    only: the force then jumps at t0 for n >= 3).
    """
    from ..trajectories import rest_to_rest

    if isinstance(n, bool) or int(n) != n or n < 2:
        raise ValueError(
            f"a chain needs n >= 2 masses, got n = {n!r}: one mass driven by F with its own position prescribed is "
            "fully actuated (F = m y''), not a servo problem"
        )
    n = int(n)
    x = [_s(f"x{i + 1}") for i in range(n)]
    m = [_s(f"m{i + 1}") for i in range(n)]
    ks = _s("k")
    T = sum(mi * _d(xi) ** 2 for mi, xi in zip(m, x)) / 2
    V = sum(ks * (x[i + 1] - x[i]) ** 2 for i in range(n - 1)) / 2
    F = _s("F")
    masses = [1.0 + 0.5 * i for i in range(n)] if masses is None else [float(v) for v in masses]
    if len(masses) != n:
        raise ValueError(f"give {n} masses, got {len(masses)}")
    params = {f"m{i + 1}": v for i, v in enumerate(masses)}
    params["k"] = float(k)
    if rest_order is None and profile == "smoothstep":
        rest_order = 2 * n  # the relative degree of x_n
    kw = {} if rest_order is None else {"rest_order": rest_order}
    problem = ServoProblem.from_energies(
        x,
        T,
        V,
        outputs=[x[-1]],
        controls=[F],
        generalized_forces=[F] + [0] * (n - 1),
        params=params,
        reference=rest_to_rest(start, end, t0, tf, profile=profile, **kw),
        initial_guess={xi.name: float(start[0]) for xi in x},
        name=f"chain{n}",
    )
    problem.description = f"{n} masses coupled by springs, force F on mass 1, position of mass {n} prescribed (index {2 * n + 1})"
    problem.presentation = PRESENTATION
    return problem


def two_mass_chain(
    *,
    start: tuple = (0.0,),
    end: tuple = (1.0,),
    t0: float = 0.0,
    tf: float = 5.0,
    profile: str = "smoothstep",
    rest_order: int | None = None,
    masses=None,
    k: float = 4.0,
) -> ServoProblem:
    """The two-mass chain (index 5): :func:`chain` with ``n = 2``; its exact
    inverse is ``F = (m1 m2 / k) y'''' + (m1 + m2) y''``."""
    return chain(2, start=start, end=end, t0=t0, tf=tf, profile=profile, rest_order=rest_order, masses=masses, k=k)


class ChainScene(Scene):
    """The masses as blocks on a line, each at its rest position plus its
    coordinate, springs between neighbours, the control's force as an arrow
    above the mass it drives (from the input matrix, its length scaled to the
    largest force of the motion) and the start and target
    of the prescribed mass (dashed).  Snapshots are drawn one row below the
    other, so that the rows read as a time line from top to bottom."""

    figsize = (7.2, 4.4)

    def __init__(self, ax, problem, values):
        super().__init__(ax, problem, values)
        self.names = [s.name for s in problem.coordinates]
        x = np.array([self.values[n] for n in self.names])
        span = float(np.max(x.max(axis=1) - x.min(axis=1)))
        self.gap = 1.6 * max(span, 0.5)  # rest distance between neighbours: the blocks never touch
        self.w = 0.38 * self.gap
        self.rows = 0
        B = problem.input_matrix
        self.driven = [(i, j) for i in range(B.shape[0]) for j in range(B.shape[1]) if B[i, j] != 0]
        self.gain = [float(B[i, j].subs(problem.params)) for i, j in self.driven]  # generalized force per unit control
        self.controls = [s.name for s in problem.controls]
        F = [np.abs(self.values[c]) for c in self.controls if c in self.values]
        self.f_scale = 0.55 * self.gap / max(float(np.max(F)) if F else 0.0, 1e-12)
        prescribed = [k for k, n in enumerate(self.names) if n in problem.output_names]
        lo = x.min() - self.gap
        hi = x.max() + (len(self.names) - 1) * self.gap + self.gap
        for k in prescribed:
            for v in (x[k, 0], x[k, -1]):  # start and target
                ax.axvline(k * self.gap + v, color="0.55", linestyle="--", linewidth=0.8, zorder=1)
        ax.set_xlim(lo, hi)
        ax.set_ylim(-0.8 * self.w, 1.8 * self.w)
        ax.set_aspect("equal")
        ax.set_yticks([])
        ax.set_xlabel(f"position [{self._unit()}]: mass i at (i - 1) * {self.gap:.3g} + x_i")
        ax.grid(True, axis="x", alpha=0.25)

    def _unit(self) -> str:
        from ..report.presentation import unit

        return unit(self.problem, self.names[0]) or "-"

    def add(self, color, alpha=1.0, label=None):
        from matplotlib.patches import Rectangle

        ax = self.ax
        y0 = -self.rows * 1.5 * self.w
        self.rows += 1
        ax.set_ylim(y0 - 0.8 * self.w, 1.8 * self.w)
        blocks = []
        for k in range(len(self.names)):
            r = Rectangle((0, y0), self.w, self.w, facecolor=color, edgecolor="k", linewidth=0.8, alpha=alpha, zorder=4,
                          label=label if k == 0 else None)
            ax.add_patch(r)
            blocks.append(r)
        springs = [ax.plot([], [], color="0.3", linewidth=0.9, alpha=alpha, zorder=3)[0] for _ in self.names[1:]]
        forces = [ax.plot([], [], color="C3", linewidth=1.6, alpha=alpha, zorder=5)[0] for _ in self.driven]
        tips = [ax.plot([], [], color="C3", linestyle="none", markersize=5, alpha=alpha, zorder=5)[0] for _ in self.driven]
        return {"y0": y0, "blocks": blocks, "springs": springs, "forces": forces, "tips": tips}

    def move(self, parts, at):
        y0, w = parts["y0"], self.w
        left = [k * self.gap + at[n] - w / 2 for k, n in enumerate(self.names)]
        for r, x in zip(parts["blocks"], left):
            r.set_xy((x, y0))
        zig = np.array([0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
        amp = np.array([0, 0, 1, -1, 1, -1, 1, -1, 1, 0, 0]) * 0.12 * w
        for k, line in enumerate(parts["springs"]):
            a, b = left[k] + w, left[k + 1]
            line.set_data(a + zig * (b - a), y0 + w / 2 + amp)
        for (i, j), gain, line, tip in zip(self.driven, self.gain, parts["forces"], parts["tips"]):
            f = float(at.get(self.controls[i], 0.0)) * self.f_scale * gain
            c, y = left[j] + w / 2, y0 + 1.25 * w
            line.set_data([c, c + f], [y, y])
            tip.set_data([c + f], [y])
            tip.set_marker(">" if f >= 0 else "<")
        return parts["blocks"] + parts["springs"] + parts["forces"] + parts["tips"]


#: How a chain is shown: the blocks on a line.
PRESENTATION = Presentation(scene=ChainScene)
