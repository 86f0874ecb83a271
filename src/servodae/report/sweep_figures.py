"""Figures of a design study (:func:`servodae.sweep`): the envelope of every
control over all cases against time, and the peak of each control over
the swept values -- a map (pcolormesh) for a two-parameter grid."""

from __future__ import annotations

import numpy as np

from .plotting import _pyplot, _save, tight_layout

__all__ = ["plot_sweep", "grid_axes"]


def grid_axes(ds) -> list[tuple[str, int]]:
    """The swept axes of a grid study with more than one value, ``(coordinate, length)``."""
    names = str(ds.attrs.get("axes", "")).split()
    shape = list(ds.attrs.get("grid_shape", []) or [])
    if len(shape) != len(names):
        return []
    return [(n, int(s)) for n, s in zip(names, shape) if int(s) > 1 and n in ds.coords]


def _label(ds, name: str) -> str:
    u = ds[name].attrs.get("units", "")
    return f"{name} [{u}]" if u else name


def plot_sweep(ds, path, title: str | None = None):
    """Envelope of each control against time, and its peak over the cases.

    Parameters
    ----------
    ds : xarray.Dataset
        From :meth:`servodae.studies.sweep.SweepResult.to_dataset`.
    path : path-like
        ``.png``, ``.svg`` or ``.pdf``; written atomically.

    Left column: the band between the smallest and largest value over the
    solved cases at each time, the median and the two extreme cases (the
    smallest and largest peak).  Right column: the peak ``max_t |u|`` of each
    case, as a map over a two-parameter grid, against the one swept value
    otherwise.
    """
    plt = _pyplot()
    controls = [c for c in str(ds.attrs.get("controls", "")).split() if c in ds]
    if not controls:
        raise ValueError("the study keeps no control; sweep with keep including the controls")
    ok = np.asarray(ds["status"].values == "ok")
    axes = grid_axes(ds)
    fig, grid = plt.subplots(len(controls), 2, figsize=(11, max(3.8, 2.9 * len(controls))), squeeze=False, gridspec_kw=dict(width_ratios=(1.35, 1)))
    t = ds["time"].values
    for row, c in zip(grid, controls):
        U = ds[c].values
        Uok = U[ok]
        ax = row[0]
        peak = np.full(U.shape[0], np.nan)
        peak[ok] = np.max(np.abs(Uok), axis=1) if Uok.size else np.nan
        if Uok.shape[0]:
            lo, hi, med = np.nanmin(Uok, axis=0), np.nanmax(Uok, axis=0), np.nanmedian(Uok, axis=0)
            ax.fill_between(t, lo, hi, color="C0", alpha=0.25, linewidth=0, label=f"envelope of {Uok.shape[0]} cases")
            ax.plot(t, med, color="C0", linewidth=1.2, label="median")
            pk = np.where(ok, peak, np.nan)
            for k, style, what in ((int(np.nanargmin(pk)), dict(color="C2", linestyle="--"), "smallest peak"), (int(np.nanargmax(pk)), dict(color="C3"), "largest peak")):
                ax.plot(t, U[k], linewidth=0.9, label=f"case {k} ({what})", **style)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(_label(ds, c))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        ax = row[1]
        unit = ds[c].attrs.get("units", "")
        plabel = f"max |{c}|" + (f" [{unit}]" if unit else "")
        shown = np.where(ok, peak, np.nan)
        if len(axes) == 2:
            (a, na), (b, nb) = axes
            A = ds[a].values.reshape(na, nb) if na * nb == ds.sizes["case"] else None
            if A is not None:
                B = ds[b].values.reshape(na, nb)
                P = shown.reshape(na, nb)
                mesh = ax.pcolormesh(B, A, P, shading="nearest", cmap="viridis")
                fig.colorbar(mesh, ax=ax, label=plabel)
                bad = ~np.isfinite(P)
                if bad.any():
                    ax.plot(B[bad], A[bad], "x", color="k", markersize=4, label="failed case")
                    ax.legend(fontsize=7)
                ax.set_xlabel(_label(ds, b))
                ax.set_ylabel(_label(ds, a))
                continue
        x = ds[axes[0][0]].values if axes else np.arange(shown.size)
        ax.plot(x, shown, ".", color="C0", markersize=3)
        ax.set_xlabel(_label(ds, axes[0][0]) if axes else "case")
        ax.set_ylabel(plabel)
        ax.grid(alpha=0.3)
    nfail = int((~ok).sum())
    head = title or f"{ds.attrs.get('model', '')}: {ds.attrs.get('method', '')}, dt = {ds.attrs.get('dt', 0):g} s"
    fig.suptitle(f"{head}; {int(ok.sum())} cases solved" + (f", {nfail} failed" if nfail else ""), fontsize=10)
    tight_layout(fig)
    return _save(fig, path)
