"""PNGs of the surface experiment: the encoded surface and force field (as the paper's Fig. 17)
and the planned passes over the part. matplotlib with the Agg backend (no display needed)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..core.demonstration import Demonstration
from ..core.parts import FreeFormPart
from ..core.surface_model import SurfaceModel
from .plotting import pyplot


def _field_grid(part: FreeFormPart, model: SurfaceModel, n: int = 121):
    """World (x, y) grid over the part, the encoded surface/force there, NaN off the support."""
    xc, yc, _ = part.center
    hx, hy = part.half_size
    gx, gy = np.meshgrid(np.linspace(xc - hx, xc + hx, n), np.linspace(yc - hy, yc + hy, n))
    pts = part.point(gx.ravel(), gy.ravel())
    uv, _ = model.frame.to_uvh(pts)
    inside = model.support.contains(uv)
    surf, _ = model.lift(uv)
    z = np.where(inside, surf[:, 2], np.nan).reshape(gx.shape)
    f = np.where(inside, model.force(uv), np.nan).reshape(gx.shape)
    z_design = part.height(gx, gy)
    return gx, gy, z, f, z_design


def plot_fields(path: str | Path, part: FreeFormPart, model: SurfaceModel, demos: Sequence[Demonstration]) -> None:
    """(a) encoded surface height, (b) encoded force field, (c) height error vs the design."""
    plt = pyplot()
    gx, gy, z, f, z_design = _field_grid(part, model)
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8), constrained_layout=True)
    xs, ys = 1e3 * (gx - part.center[0]), 1e3 * (gy - part.center[1])
    panels = [
        (1e3 * (z - part.center[2]), "viridis", "(a) encoded surface, height above base (mm)"),
        (f, "magma", "(b) encoded normal force (N)"),
        (1e3 * (z - z_design), "coolwarm", "(c) encoded minus design height (mm)"),
    ]
    for ax, (val, cmap, title) in zip(axes, panels):
        if cmap == "coolwarm":
            lim = float(np.nanmax(np.abs(val))) or 1e-3
            cs = ax.contourf(xs, ys, val, levels=np.linspace(-lim, lim, 21), cmap=cmap)
        else:
            cs = ax.contourf(xs, ys, val, levels=20, cmap=cmap)
        fig.colorbar(cs, ax=ax, shrink=0.85)
        for d in demos:
            ax.plot(1e3 * (d.p[:, 0] - part.center[0]), 1e3 * (d.p[:, 1] - part.center[1]), color="w", lw=0.4, alpha=0.6)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("x (mm)")
        ax.set_aspect("equal")
    axes[0].set_ylabel("y (mm)")
    m = model.info["methods"]
    fig.suptitle(f"{part.name}: {part.description}  |  surface {m['surface']}, force {m['force']}, orientation {m['orientation']}",
                 fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_passes(path: str | Path, part: FreeFormPart, demos: Sequence[Demonstration], refs: Sequence[Demonstration],
                names: Sequence[str]) -> None:
    """The planned passes (arrows, labelled) over the design surface and the demonstrations,
    and the tool axis of every planned pass as seen from above (scaled)."""
    plt = pyplot()
    xc, yc, _ = part.center
    hx, hy = part.half_size
    gx, gy = np.meshgrid(np.linspace(xc - hx, xc + hx, 121), np.linspace(yc - hy, yc + hy, 121))
    fig, ax = plt.subplots(figsize=(7.5, 6.5), constrained_layout=True)
    cs = ax.contourf(1e3 * (gx - xc), 1e3 * (gy - yc), 1e3 * (part.height(gx, gy) - part.center[2]), levels=20, cmap="Greys")
    fig.colorbar(cs, ax=ax, label="design height (mm)", shrink=0.85)
    for d in demos:
        ax.plot(1e3 * (d.p[:, 0] - xc), 1e3 * (d.p[:, 1] - yc), color="tab:green", lw=0.5, alpha=0.7)
    colors = plt.get_cmap("tab10")
    for k, (ref, name) in enumerate(zip(refs, names)):
        x, y = 1e3 * (ref.p[:, 0] - xc), 1e3 * (ref.p[:, 1] - yc)
        ax.plot(x, y, color=colors(k % 10), lw=2.0)
        ax.annotate("", xy=(x[-1], y[-1]), xytext=(x[-8], y[-8]), arrowprops=dict(arrowstyle="->", color=colors(k % 10), lw=2))
        ax.text(x[0], y[0], name, color=colors(k % 10), fontsize=9, fontweight="bold")
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"{part.name}: planned passes (colour) over the demonstrated raster (green)", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
