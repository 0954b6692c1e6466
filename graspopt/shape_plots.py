"""Figures of object boundaries: outline coloured by curvature, with a few outward normals.

Uses matplotlib's object-oriented API on a plain :class:`~matplotlib.figure.Figure` (no pyplot, no global
backend change), so it runs headless; drawn in the style of :mod:`graspopt.style`. Save the figure with
:func:`graspopt.plot.save_figure`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from .model import GraspInputError
from .shapes import Shape
from .style import length_unit, set_length_axes, styled

__all__ = ["plot_shapes"]


def _label(shape: Shape) -> str:
    d = shape.to_dict()
    if d["shape"] == "curve":
        return f"curve ({len(d['points'])} points, {d['harmonics']} harmonics)"
    fields = ", ".join(f"{k}={v}" for k, v in d.items() if k != "shape")
    return f"{d['shape']} ({fields})"


@styled
def plot_shapes(
    shapes: Iterable[Shape] | Mapping[str, Shape],
    *,
    n_points: int = 600,
    n_normals: int = 12,
    cmap: str = "viridis",
    ncols: int = 3,
    units: str = "auto",
    axes=None,
) -> Figure:
    """Each shape in its own panel: the outline coloured by curvature, outward normals and ``t = 0``.

    Each panel shows the outline (equal aspect; data in m, tick labels in ``units``: "auto" = mm below 1 m)
    coloured by the signed curvature (1/m, colour-blind-safe ``cmap``, one colour bar per panel, gid
    ``curvature-<i>``), ``n_normals`` outward normals (arrows of 0.3 characteristic lengths) and the location
    ``t = 0`` (dot). A shape of constant curvature (a circle) gets a colour bar with its one value as the only
    tick (gid of the bar's axes ``colorbar-<i>``). ``shapes`` may be a mapping of panel titles to shapes;
    ``axes`` a sequence of axes, one per shape (no figure legend is added then). Returns the figure.
    """
    items = list(shapes.items()) if isinstance(shapes, Mapping) else [(_label(s), s) for s in shapes]
    if not items:
        raise GraspInputError("shapes", items, "plot_shapes needs at least one shape")
    own_figure = axes is None
    if own_figure:
        ncols = max(1, min(ncols, len(items)))
        nrows = math.ceil(len(items) / ncols)
        fig = Figure(figsize=(3.2 * ncols, 2.8 * nrows + 0.3), layout="constrained")
        axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    else:
        axes = list(axes)
        if len(axes) != len(items) or not all(isinstance(a, Axes) for a in axes):
            raise GraspInputError("axes", axes, f"expected {len(items)} matplotlib Axes, one per shape")
        fig = axes[0].get_figure(root=True)
    for i, (ax, (title, shape)) in enumerate(zip(axes, items, strict=False)):
        t = np.linspace(0.0, shape.period, n_points + 1)
        xy = shape.point(t)
        t_mid = 0.5 * (t[:-1] + t[1:])
        kappa = shape.curvature(t_mid)
        segments = np.stack([xy[:, :-1].T, xy[:, 1:].T], axis=1)
        lo, hi = float(kappa.min()), float(kappa.max())
        constant = hi - lo <= 1e-9 * max(1.0, abs(hi))
        if constant:  # one value: centre it in a range that reads as "constant", its value the only tick
            mid = 0.5 * (lo + hi)
            pad = max(abs(mid), 1.0)
            lo, hi = mid - pad, mid + pad
        lines = LineCollection(segments, cmap=cmap, norm=Normalize(lo, hi), linewidths=2.5, capstyle="round")
        lines.set_array(kappa)
        lines.set_gid(f"curvature-{i}")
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
        set_length_axes(ax, length_unit(units, float(max(np.ptp(xs), np.ptp(ys)))))
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.yaxis.set_major_locator(MaxNLocator(5))
        ax.set_title(title, fontsize=8)
        ax.grid(True, linewidth=0.3, alpha=0.5)
        bar = fig.colorbar(lines, ax=ax, shrink=0.85)
        bar.ax.set_gid(f"colorbar-{i}")
        if constant:
            bar.set_ticks([float(np.mean(kappa))], labels=[f"{float(np.mean(kappa)):.4g}"])
            bar.set_label("curvature (1/m), constant")
        else:
            bar.set_label("curvature (1/m)")
    if own_figure:
        for ax in axes[len(items):]:
            ax.set_visible(False)
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), frameon=False)
    return fig
