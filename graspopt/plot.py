"""Figures of grasps, their stiffness modes and design studies (matplotlib, headless).

Every function here only *consumes* data: contacts, a load, a shape, eigen-decompositions, study values, or a
result-like object (anything with ``.contacts``, ``.problem`` (``.shape``, ``.load``), ``.eigenvalues``,
``.eigenvectors``, ``.characteristic_length``, such as the optimizer's ``SolveResult``). Nothing is solved or
optimized; the only computations are closed forms (:func:`graspopt.mechanics.grasp_gradient_hessian`), the
energy reference (:func:`graspopt.energy.grasp_energy`) and, where no eigen-decomposition is given, a 3x3
``numpy.linalg.eigh`` of the scaled stiffness matrix.

Conventions (docs/conventions.md): the base frame is the initial object frame; a displacement
``eps = (x, y, zeta)`` (m, m, rad) moves an object point ``q`` to ``Rot(zeta) q + (x, y)``. Eigenvalues and
eigenvectors are those of the scaled matrix ``D H D`` with ``D = diag(1, 1, 1/L_c)`` (N/m), eigenvectors as
the *columns* of a (3, m) array (``numpy.linalg.eigh`` layout); the eigenvector ``v`` corresponds to the
displacement ``eps = D v = (v_x, v_y, v_zeta / L_c)``.

The figures are :class:`matplotlib.figure.Figure` objects built without ``pyplot``, so they render on any
machine without a display and never touch the global pyplot state. The plot contract: every function takes the
result or report it draws (bare contacts need ``load=``), accepts ``ax`` (or ``axes``) to draw into, returns
the Figure, and adds no figure title over axes the caller gave. Every function draws inside the one style of
:mod:`graspopt.style` (an rcParams context, no global state). Colours are the Okabe-Ito colour-blind-safe
palette, and line styles/hatches double the colour cue. Drawn data are in SI units (m); tick labels show mm
for objects under 1 m (``units="auto"``) or the unit asked for. :func:`save_figure` writes PNG by default, SVG
or PDF by suffix, atomically.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .model import Contact, GraspInputError
from .plot_charts import (
    plot_comparison,
    plot_eigenvalues,
    plot_error_budget,
    plot_quality_scatter,
    plot_sensitivities,
    plot_sweep,
    plot_sweep_grid,
)
from .plot_modes import energy_along_mode, mode_displacement, plot_energy_landscape, plot_modes
from .plot_scene import GraspData, _grasp_data, _scaled_eigen, force_on_object, plot_grasp
from .style import (  # noqa: F401 - the palette is part of graspopt.plot's public names
    OKABE_ITO,
    SERIES_COLOURS,
    SERIES_HATCHES,
    SERIES_LINESTYLES,
    SERIES_MARKERS,
    figure_style,
)

__all__ = [
    "OKABE_ITO",
    "GraspData",
    "plot_grasp",
    "plot_modes",
    "plot_energy_landscape",
    "plot_eigenvalues",
    "plot_sensitivities",
    "plot_error_budget",
    "plot_sweep",
    "plot_sweep_grid",
    "plot_quality_scatter",
    "plot_comparison",
    "save_figure",
    "figure_style",
    "render_example_figures",
    "block_example",
    "force_on_object",
    "mode_displacement",
    "energy_along_mode",
]

_FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}


# ----------------------------------------------------------------------------------------------------------
# Output
# ----------------------------------------------------------------------------------------------------------


def save_figure(fig: Figure, path, *, dpi: int = 150, size: tuple[float, float] | None = None) -> Path:
    """Write a figure atomically; the format follows the suffix (.png, .svg, .pdf; none means .png).

    ``dpi`` is the resolution of PNG files (dots per inch, > 0); ``size`` = (width, height) in inches resizes
    the figure first (its layout adapts).

    The file is rendered to a temporary file in the same directory and moved into place with
    :func:`os.replace`, so a reader never sees a half-written figure. Creation dates are left out of SVG and
    PDF files and SVG ids are salted with a fixed string, so that unchanged figures give unchanged files.

    Returns:
        The path written.
    """
    if not isinstance(fig, Figure):
        raise GraspInputError("fig", fig, "expected a matplotlib Figure")
    path = Path(path)
    if path.suffix == "":
        path = path.with_suffix(".png")
    fmt = _FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise GraspInputError("path", str(path), f"unsupported figure format; use one of {sorted(_FORMATS)}")
    if isinstance(dpi, bool) or not isinstance(dpi, (int, float)) or not (math.isfinite(dpi) and dpi > 0):
        raise GraspInputError("dpi", dpi, "expected a resolution > 0 (dots per inch)")
    if size is not None:
        try:
            width, height = (float(v) for v in size)
        except (TypeError, ValueError):
            raise GraspInputError("size", size, "expected (width, height) in inches") from None
        if not (0 < width <= 50 and 0 < height <= 50):
            raise GraspInputError("size", size, "width and height must be in (0, 50] inches")
        fig.set_size_inches(width, height)
    path.parent.mkdir(parents=True, exist_ok=True)
    metadata = {"png": {"Software": None}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}[fmt]
    from .results_io import atomic_open

    # a fixed hash salt makes SVG element ids, hence the file, reproducible
    with atomic_open(path, "wb") as stream, figure_style():
        fig.savefig(stream, format=fmt, dpi=dpi, metadata=metadata, bbox_inches="tight", pad_inches=0.1)
    return path


# ----------------------------------------------------------------------------------------------------------
# Example
# ----------------------------------------------------------------------------------------------------------


class _Rectangle:
    """Axis-aligned rectangle centred at the origin: a minimal shape with ``outline(n)`` (m) for the example."""

    def __init__(self, half_width: float, half_height: float):
        self.half_width, self.half_height = float(half_width), float(half_height)
        self.area = 4 * self.half_width * self.half_height
        self.characteristic_length = math.sqrt(self.area / math.pi)

    def outline(self, n: int) -> np.ndarray:
        """n points counter-clockwise from (w, -h), corners included."""
        w, h = self.half_width, self.half_height
        corners = np.array([[w, -h], [w, h], [-w, h], [-w, -h], [w, -h]])
        sides = np.linalg.norm(np.diff(corners, axis=0), axis=1)
        counts = np.maximum(1, np.round(n * sides / sides.sum()).astype(int))
        counts[-1] = max(1, n - counts[:-1].sum())
        pts = [corners[i] + np.outer(np.arange(c) / c, corners[i + 1] - corners[i]) for i, c in enumerate(counts)]
        return np.vstack(pts).T


def block_example(half_width: float = 0.03, half_height: float = 0.04, tip_radius: float = 0.02,
                  stiffness=(2000.0, 800.0), normal_force: float = 10.0, friction: float | None = 0.5):
    """The block grasp of the Cutkosky-Kao check (as problems/block.toml): two rolling fingers on opposite faces.

    Fingers at ``(+-w, 0)``, pointing into the block (angles pi and 0), kappa_o = 0, hemispherical tips of
    radius r, phi = pi, normal force f_n: ``H = diag(2 s_x, 2 s_y, 2 s_y w^2 + 2 f_n (r - w))``.

    Returns:
        ``(contacts, shape)``: the two contacts and a rectangle outline of half-sizes (w, h) (m).
    """
    common = dict(object_curvature=0.0, finger_curvature=1.0 / tip_radius, stiffness=stiffness,
                  force=(-normal_force, 0.0), stiffness_angle=math.pi, mode="rolling", friction=friction)
    contacts = (Contact(position=(half_width, 0.0), angle=math.pi, **common),
                Contact(position=(-half_width, 0.0), angle=0.0, **common))
    return contacts, _Rectangle(half_width, half_height)


def render_example_figures(out_dir, result=None, *, suffix: str = ".png", dpi: int = 150) -> dict[str, Path]:
    """Draw the grasp, its modes and its energy landscape and save them into ``out_dir``.

    Args:
        out_dir: directory (created if needed).
        result: contacts or a result-like object; default the block example (:func:`block_example`).
        suffix: file format (.png, .svg or .pdf).
        dpi: resolution of PNG files.

    Returns:
        name -> path for ``grasp``, ``modes`` and ``energy``.
    """
    out_dir = Path(out_dir)
    if result is None:
        contacts, shape = block_example()
        data = _grasp_data(contacts, shape=shape, load=None)
    else:
        data = _grasp_data(result)
    values, vectors = _scaled_eigen(data)
    common = dict(load=data.load, characteristic_length=data.characteristic_length)
    figures = {
        "grasp": plot_grasp(data.contacts, shape=data.shape, load=data.load),
        "modes": plot_modes(data.contacts, values, vectors, shape=data.shape, **common),
        "energy": plot_energy_landscape(data.contacts, eigenvalues=values, eigenvectors=vectors, **common),
    }
    return {name: save_figure(fig, out_dir / f"{name}{suffix}", dpi=dpi) for name, fig in figures.items()}
