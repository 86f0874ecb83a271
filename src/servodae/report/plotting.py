"""Figures of servodae solutions.

* :func:`plot_comparison` -- numerical solution (NUM, markers) against the
  flat reference (REF, line) for every control and driven coordinate, as in
  Figs. 3, 4, 7 and 8 of the seed paper;
* :func:`plot_snapshots` -- the model at a few instants (Figs. 5 and 9);
* :func:`animate` -- the same drawing as a GIF (Pillow) or MP4 (ffmpeg);
* :func:`plot_convergence` -- error versus step size on log-log axes.

What a crane looks like is the model's business: the drawings come from its
``presentation`` (:mod:`servodae.report.presentation`; the catalogue models
define theirs in :mod:`servodae.models`), and a model without one is drawn
as the path of its outputs (a crane's load).  Units of axis labels come from there too.

Every file is written atomically (:func:`servodae.io.atomic_path`), so an
interrupted run leaves either the old file or the new one.  Matplotlib runs
on the non-interactive Agg backend; nothing here opens a window.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..io import atomic_path
from .presentation import _keys, scene_for, unit, units

__all__ = [
    "unit",
    "axis_label",
    "comparison_panels",
    "plot_comparison",
    "plot_snapshots",
    "animate",
    "animation_formats",
    "plot_convergence",
]

NUM_STYLE = dict(color="C3", marker="o", markersize=3.5, markerfacecolor="none", markeredgewidth=0.9)
REF_STYLE = dict(color="k", linewidth=1.3)
#: Instants drawn by :func:`plot_snapshots` by default.
SNAPSHOTS = 7


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def tight_layout(fig, **kw) -> None:
    """``fig.tight_layout(**kw)``, once: matplotlib leaves a placeholder
    layout engine behind, and for it ``savefig`` traverses the whole
    figure a second time (a draw with rendering disabled) before the draw
    that renders, although nothing moves.  Without the placeholder the
    pixels are the same, byte for byte, and a figure costs a third less
    (the rotary crane's convergence figure: 1.58 s -> 0.87 s)."""
    fig.tight_layout(**kw)
    fig.set_layout_engine(None)


def _below(fig, head: float, nrows: int) -> None:
    """:func:`tight_layout` of the panels below a band of height ``head``
    (a figure fraction) at the top, for the title and the legend.

    ``tight_layout(rect=...)`` does this with two layout passes, the second
    for the rectangle; here one pass fits the panels to the figure and the
    top edge is lowered by ``head``, keeping every margin and the gaps
    between rows in inches (the space their tick labels and axis labels
    need).  Half the layout time of a comparison figure."""
    tight_layout(fig)
    sp = fig.subplotpars
    top, bottom, hspace = sp.top, sp.bottom, sp.hspace
    height = (top - bottom) / (nrows + (nrows - 1) * hspace)  # of one row of panels
    gap = hspace * height
    new_top = top - head
    new_height = (new_top - bottom - (nrows - 1) * gap) / nrows
    fig.subplots_adjust(top=new_top, hspace=gap / new_height if nrows > 1 else hspace)


def _save(fig, path, dpi: int = 110) -> Path:
    plt = _pyplot()
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=fmt, dpi=dpi)
    finally:
        plt.close(fig)
    return path


# -- names and units -----------------------------------------------------------
def axis_label(crane, name: str, table: Mapping[str, str] | None = None) -> str:
    """``"name [unit]"``, or ``name`` for a quantity without a unit
    (:func:`servodae.report.presentation.unit`)."""
    u = unit(crane, name, table)
    return f"{name} [{u}]" if u else name


def comparison_panels(problem, available: Sequence[str]) -> list[list[str]]:
    """Rows of panels for a NUM/REF figure: the controls, then the driven
    coordinates (a crane's ``p``, a servo problem's ``mu``), then minimal
    coordinates that are not among them (``phi`` of the planar crane,
    ``theta1, theta2`` of the rotary crane)."""
    avail = set(available)
    driven = [s.name for s in problem.driven_coordinates]
    rows = [[s.name for s in problem.controls if s.name in avail], [n for n in driven if n in avail]]
    if problem.minimal is not None:
        rows.append([s.name for s in problem.minimal[0] if s.name in avail and s.name not in driven])
    return [r for r in rows if r]


# -- NUM versus REF ----------------------------------------------------------------
def plot_comparison(
    num: Mapping[str, Any],
    ref: Mapping[str, Any],
    crane,
    path,
    *,
    names: Sequence[Sequence[str]] | None = None,
    title: str = "",
    num_label: str = "NUM",
    ref_label: str = "REF",
) -> Path:
    """NUM (markers) against REF (line), one panel per quantity.

    Parameters
    ----------
    num, ref : Solution or mapping of str -> ndarray
        Both must have ``"t"``; ``ref`` is usually the flat reference on a
        fine grid so that it draws as a smooth curve.
    crane : CraneProblem or ServoProblem
        For the axis labels and the default panels.
    path : path-like
        Output file (PNG, SVG or PDF by its suffix).
    names : list of lists of str, optional
        Panel rows; default :func:`comparison_panels` (controls, then driven
        coordinates, then extra minimal coordinates).
    """
    plt = _pyplot()
    if names is None:
        have = [n for n in _keys(num) if n in _keys(ref)] if ref is not None else list(_keys(num))
        names = comparison_panels(crane, have)
    ncols = max(2, max(len(r) for r in names))
    ncols = min(ncols, 3)
    layout: list[list[str]] = []
    for r in names:
        for i in range(0, len(r), ncols):
            layout.append(list(r[i : i + ncols]))
    nrows = len(layout)
    table = units(crane)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.6 * ncols, 2.55 * nrows + 0.7), squeeze=False)
    t = np.asarray(num["t"])
    dense = t.size > 80
    every = max(1, t.size // 45) if dense else 1
    for i, row in enumerate(layout):
        for j in range(ncols):
            ax = axes[i][j]
            if j >= len(row):
                ax.set_visible(False)
                continue
            name = row[j]
            if ref is not None:
                ax.plot(ref["t"], ref[name], label=ref_label, zorder=2, **REF_STYLE)
            style = dict(NUM_STYLE)
            if dense:
                ax.plot(t, num[name], color=style["color"], linewidth=0.8, linestyle="--", zorder=3)
            ax.plot(t, num[name], linestyle="none", markevery=every, label=num_label, zorder=4, **style)
            ax.set_ylabel(axis_label(crane, name, table))
            ax.set_xlabel("t [s]")
            ax.grid(True, alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    if dense:
        from matplotlib.lines import Line2D

        handles = [h for h, lab in zip(handles, labels) if lab != num_label]
        labels = [lab for lab in labels if lab != num_label]
        handles.append(Line2D([], [], linestyle="--", linewidth=0.8, **NUM_STYLE))
        labels.append(num_label + f" (every {every}th step marked)")
    height = fig.get_figheight()
    head = (0.62 if title else 0.32) / height  # figure fraction for title and legend lines
    if title:
        fig.suptitle(title, x=0.01, y=1 - 0.06 / height, ha="left", va="top", fontsize=10)
    fig.legend(handles, labels, loc="upper left", bbox_to_anchor=(0.0, 1 - (0.32 if title else 0.02) / height), ncol=2, frameon=False, fontsize=9)
    _below(fig, head, nrows)
    return _save(fig, path)


# -- drawings ------------------------------------------------------------------------
def _scene(crane, values):
    """Figure, axes and the problem's :class:`~servodae.report.presentation.Scene`
    (its presentation's, or the generic load drawing)."""
    plt = _pyplot()
    cls = scene_for(crane)
    fig = plt.figure(figsize=cls.figsize)
    ax = fig.add_subplot(projection="3d") if cls.three_d else fig.add_subplot()
    return fig, cls(ax, crane, values)


def plot_snapshots(values: Mapping[str, Any], crane, path, times: Sequence[float] | None = None, title: str = "") -> Path:
    """The crane at a few instants in one picture (seed Figs. 5 and 9).

    Parameters
    ----------
    values : Solution or mapping of str -> ndarray
        Positions over time (``t`` and the crane and load coordinates),
        usually the flat reference on a fine grid.
    times : sequence of float, optional
        Instants to draw; default :data:`SNAPSHOTS` evenly spaced over the
        maneuver.
    """
    plt = _pyplot()
    t = np.asarray(values["t"])
    if times is None:
        times = np.linspace(t[0], t[-1], SNAPSHOTS)
    idx = [int(np.argmin(np.abs(t - tk))) for tk in times]
    fig, scene = _scene(crane, values)
    ax = scene.ax
    cmap = plt.get_cmap("viridis")
    for i, k in enumerate(idx):
        color = cmap(i / max(len(idx) - 1, 1))
        parts = scene.add(color, alpha=0.9, label=f"t = {t[k]:.3g} s")
        scene.move(parts, scene.at(k))
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    tight_layout(fig)
    return _save(fig, path)


def animation_formats() -> dict[str, str]:
    """Available animation file suffixes -> matplotlib writer name."""
    _pyplot()  # selects the Agg backend before matplotlib.animation is imported
    from matplotlib import animation

    out = {".gif": "pillow"}
    if animation.writers.is_available("ffmpeg"):
        out[".mp4"] = "ffmpeg"
    return out


def animate(
    values: Mapping[str, Any],
    crane,
    path,
    *,
    fps: int = 15,
    max_frames: int = 90,
    title: str = "",
    dpi: int = 72,
) -> Path:
    """Animation of a maneuver: GIF (Pillow) or MP4 (needs ffmpeg), by suffix.

    Frames are evenly spaced in time; the playback runs in real time when
    ``duration * fps <= max_frames`` and faster otherwise (the speed-up is
    written in the frame).
    """
    plt = _pyplot()
    from matplotlib import animation

    path = Path(path)
    formats = animation_formats()
    suffix = path.suffix.lower()
    if suffix not in formats:
        raise ValueError(
            f"cannot write an animation to {path.name!r}: use a file name ending in "
            + " or ".join(sorted(formats))
            + ("" if ".mp4" in formats else " (.mp4 needs ffmpeg, which is not installed)")
        )
    t = np.asarray(values["t"])
    duration = float(t[-1] - t[0])
    nframes = int(min(max(duration * fps, 2), max_frames))
    frame_t = np.linspace(t[0], t[-1], nframes)
    idx = np.searchsorted(t, frame_t).clip(0, t.size - 1)
    speed = duration / (nframes / fps) if duration > 0 else 1.0
    fig, scene = _scene(crane, values)
    ax = scene.ax
    parts = scene.add("C0")
    label = f"   ({speed:.2g}x speed)" if speed > 1.05 else ""
    if scene.three_d:
        text = ax.text2D(0.02, 0.95, "", transform=ax.transAxes)
    else:
        text = ax.text(0.02, 0.93, "", transform=ax.transAxes)
    if title:
        ax.set_title(title, fontsize=10)
    tight_layout(fig)

    def update(i):
        text.set_text(f"t = {t[idx[i]]:5.2f} s{label}")
        return scene.move(parts, scene.at(idx[i])) + [text]

    try:
        if formats[suffix] == "pillow":
            frames = _blitted_frames(fig, update, nframes, dpi)
            with atomic_path(path) as tmp:
                _write_gif(frames, tmp, fps)
        else:
            anim = animation.FuncAnimation(fig, update, frames=nframes, blit=False)
            with atomic_path(path) as tmp:
                anim.save(str(tmp), writer=animation.FFMpegWriter(fps=fps), dpi=dpi)
    finally:
        plt.close(fig)
    return path


def _blitted_frames(fig, update, nframes: int, dpi: int) -> list:
    """The frames of an animation as RGB images, drawing the static scene
    once: a full redraw per frame (what ``FuncAnimation`` does) spends 80% of
    its time on the axes, ticks and labels that never change (9 s for the
    rotary crane's 90 frames, 1.5 s this way).  The moving artists (what
    ``update`` returns) are hidden for the one full draw, then drawn onto a
    copy of that background in every frame; 3D collections are projected
    first, as ``Axes3D.draw`` would."""
    from PIL import Image

    fig.set_dpi(dpi)
    canvas = fig.canvas
    moving = update(0)
    for a in moving:
        a.set_visible(False)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    for a in moving:
        a.set_visible(True)
    frames = []
    for i in range(nframes):
        canvas.restore_region(background)
        for a in update(i):
            if hasattr(a, "do_3d_projection"):
                a.do_3d_projection()
            (a.axes or fig).draw_artist(a)
        rgba = np.asarray(canvas.buffer_rgba())
        frames.append(Image.fromarray(np.ascontiguousarray(rgba[..., :3])))
    return frames


def _write_gif(frames: list, path, fps: int) -> None:
    """A looping GIF with one palette for all frames (the first frame's,
    which holds every static colour): no per-frame median-cut quantization,
    and no palette flicker between frames."""
    from PIL import Image

    palette = frames[0].quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    images = [palette] + [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames[1:]]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0, optimize=False)


# -- convergence -------------------------------------------------------------------
def plot_convergence(
    study: Mapping[str, Mapping[str, Any]],
    path,
    *,
    groups: Sequence[tuple[str, str]] = (("controls", "controls u"), ("velocities", "crane velocities p'"), ("positions", "positions p, x")),
    ncols: int = 2,
    title: str = "",
) -> Path:
    """Error versus step size on log-log axes, one panel per group.

    Parameters
    ----------
    study : mapping method -> {"dt": array, "errors": {group: array}, "orders": {group: float or None}}
        Errors are relative max-norm errors against the flat reference.
    groups : sequence of (key, label)
    """
    plt = _pyplot()
    ncols = min(ncols, len(groups))
    nrows = -(-len(groups) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.6 * ncols, 4.6 * nrows), squeeze=False)
    for k in range(len(groups), nrows * ncols):
        axes[k // ncols][k % ncols].set_visible(False)
    markers = "osD^v<>ph*XP8d"
    for j, (key, label) in enumerate(groups):
        ax = axes[j // ncols][j % ncols]
        for i, (method, res) in enumerate(study.items()):
            dt = np.asarray(res["dt"], dtype=float)
            err = np.asarray(res["errors"][key], dtype=float)
            ok = np.isfinite(err)
            if not ok.any():
                continue
            p = res["orders"].get(key)
            lab = f"{method}: {p:.2f}" if p is not None else f"{method}: -"
            ax.loglog(
                dt[ok],
                np.maximum(err[ok], 1e-16),
                marker=markers[i % len(markers)],
                markersize=4,
                linewidth=1,
                linestyle="-" if i < 10 else "--",  # the colour cycle has 10 entries
                label=lab,
                color=f"C{i % 10}",
            )
        ax.set_xlabel("dt [s]")
        ax.set_ylabel(f"relative max error, {label}")
        lo, hi = ax.get_ylim()
        ax.set_ylim(min(lo, 1e-16), max(hi, 1.0))
        ax.axhspan(1e-17, 1e-12, color="0.93", zorder=0)
        ax.text(0.98, 0.02, "round-off", transform=ax.transAxes, ha="right", va="bottom", fontsize=7, color="0.45")
        all_dt = sorted({float(d) for res in study.values() for d in res["dt"]})
        if all_dt:
            from matplotlib.ticker import FixedLocator, NullLocator

            ax.xaxis.set_major_locator(FixedLocator(all_dt))
            ax.xaxis.set_minor_locator(NullLocator())
            ax.set_xticklabels([f"{d:.3g}" for d in all_dt], rotation=45, fontsize=7)
        ax.grid(True, which="both", alpha=0.25)
        ax.legend(fontsize=7, title="method: fitted order", title_fontsize=7, loc="best", framealpha=0.85)
    if title:
        fig.suptitle(title, x=0.01, ha="left", fontsize=10)
    tight_layout(fig)
    return _save(fig, path)
