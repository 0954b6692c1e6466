"""Figures of object boundaries: outline coloured by curvature, with a few outward normals.

Uses matplotlib's object-oriented API on a plain :class:`~matplotlib.figure.Figure` (no pyplot, no global
backend change), so it runs headless.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from .shapes import Shape

__all__ = ["plot_shapes"]


def _label(shape: Shape) -> str:
    d = shape.to_dict()
    if d["shape"] == "curve":
        return f"curve ({len(d['points'])} points, {d['harmonics']} harmonics)"
    fields = ", ".join(f"{k}={v}" for k, v in d.items() if k != "shape")
    return f"{d['shape']} ({fields})"


def plot_shapes(
    shapes: Iterable[Shape] | Mapping[str, Shape],
    path: str | Path,
    *,
    n_points: int = 600,
    n_normals: int = 12,
    cmap: str = "viridis",
    ncols: int = 3,
    dpi: int = 130,
) -> Path:
    """Plot each shape in its own panel and save a PNG at ``path`` (parent folders are created).

    Each panel shows the outline (m, equal aspect) coloured by the signed curvature (1/m, colour-blind-safe
    ``cmap``, one colour bar per panel), ``n_normals`` outward normals (arrows of 0.3 characteristic lengths)
    and the location ``t = 0`` (dot). ``shapes`` may be a mapping of panel titles to shapes. Returns the path.
    """
    items = list(shapes.items()) if isinstance(shapes, Mapping) else [(_label(s), s) for s in shapes]
    if not items:
        raise ValueError("plot_shapes needs at least one shape")
    ncols = max(1, min(ncols, len(items)))
    nrows = math.ceil(len(items) / ncols)
    fig = Figure(figsize=(4.6 * ncols, 3.9 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax, (title, shape) in zip(axes, items, strict=False):
        t = np.linspace(0.0, shape.period, n_points + 1)
        xy = shape.point(t)
        t_mid = 0.5 * (t[:-1] + t[1:])
        kappa = shape.curvature(t_mid)
        segments = np.stack([xy[:, :-1].T, xy[:, 1:].T], axis=1)
        lo, hi = float(kappa.min()), float(kappa.max())
        if hi - lo < 1e-9 * max(1.0, abs(hi)):  # constant curvature (circle): give the colour bar a range
            pad = 0.05 * max(abs(hi), 1.0)
            lo, hi = lo - pad, hi + pad
        lines = LineCollection(segments, cmap=cmap, norm=Normalize(lo, hi), linewidths=3.0, capstyle="round")
        lines.set_array(kappa)
        ax.add_collection(lines)

        length = 0.3 * shape.characteristic_length
        t_n = (np.arange(n_normals) + 0.5) * shape.period / n_normals  # off the joints of piecewise shapes
        p_n = shape.point(t_n)
        angle = shape.normal_angle(t_n)
        u, v = length * np.cos(angle), length * np.sin(angle)
        ax.quiver(p_n[0], p_n[1], u, v, angles="xy", scale_units="xy", scale=1.0, width=0.006,
                  color="0.25", label="outward normal")
        p0 = shape.point(0.0)
        ax.plot(p0[0], p0[1], "o", color="black", markersize=4, label="t = 0")

        xs = np.concatenate([xy[0], p_n[0] + u])
        ys = np.concatenate([xy[1], p_n[1] + v])
        margin = 0.08 * max(np.ptp(xs), np.ptp(ys))
        ax.set_xlim(xs.min() - margin, xs.max() + margin)
        ax.set_ylim(ys.min() - margin, ys.max() + margin)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(title, fontsize=9)
        ax.grid(True, linewidth=0.3, alpha=0.5)
        bar = fig.colorbar(lines, ax=ax, shrink=0.85)
        bar.set_label("curvature (1/m)")
    for ax in axes[len(items):]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=8, frameon=False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
