"""The shapes figure (graspopt.shape_plots): its artists carry each shape's own curvature and geometry."""

from __future__ import annotations

import math

import matplotlib.image as mpimg
import numpy as np
import pytest
from matplotlib.figure import Figure

from graspopt.model import GraspInputError
from graspopt.plot import save_figure
from graspopt.shape_plots import plot_shapes
from graspopt.shapes import Circle, Ellipse, RoundedRectangle, curve_through_points


def by_gid(fig, gid):
    found = [a for a in fig.findobj() if a.get_gid() == gid]
    assert len(found) == 1, gid
    return found[0]


def test_shapes_figure_draws_each_shapes_curvature(tmp_path):
    theta = np.linspace(0.0, 2 * math.pi, 40, endpoint=False)
    r = 0.04 * (1 + 0.25 * np.cos(2 * theta))
    bean = curve_through_points(np.stack([r * np.cos(theta), r * np.sin(theta)], axis=1))
    shapes = {"circle": Circle(radius=0.04), "ellipse": Ellipse(semi_axes=(0.05, 0.03)),
              "rounded rectangle": RoundedRectangle(half_size=(0.05, 0.03), corner_radius=0.01), "curve": bean}
    fig = plot_shapes(shapes, n_points=300)
    assert isinstance(fig, Figure)
    for i, (title, shape) in enumerate(shapes.items()):
        lines = by_gid(fig, f"curvature-{i}")
        t = np.linspace(0.0, shape.period, 301)
        mid = 0.5 * (t[:-1] + t[1:])
        # the colours are the shape's curvature (1/m) at the segment midpoints, the segments its outline
        np.testing.assert_allclose(lines.get_array(), shape.curvature(mid), rtol=1e-12, atol=1e-12)
        segments = np.array(lines.get_segments())
        np.testing.assert_allclose(segments[:, 0, :].T, shape.point(t[:-1]), atol=1e-15)
        ax = [a for a in fig.axes if a.get_title() == title][0]
        assert ax.get_xlabel() == "x (mm)" and ax.get_ylabel() == "y (mm)"  # objects under 1 m: mm
    # a circle of radius 40 mm has the constant curvature 25 1/m: its colour bar says that one value
    bar = by_gid(fig, "colorbar-0")
    ticks = [t.get_text() for t in bar.get_yticklabels() if t.get_text()]
    assert ticks == ["25"] and bar.get_ylabel() == "curvature (1/m), constant"
    lo, hi = by_gid(fig, "curvature-0").norm.vmin, by_gid(fig, "curvature-0").norm.vmax
    assert math.isclose((lo + hi) / 2, 25.0, rel_tol=1e-12) and hi - lo >= 25.0  # 25 in the middle, a wide range
    assert by_gid(fig, "colorbar-1").get_ylabel() == "curvature (1/m)"
    written = save_figure(fig, tmp_path / "shapes.png")
    image = mpimg.imread(written)
    assert image.ndim == 3 and np.ptp(image[..., :3]) > 0


def test_shapes_figure_into_given_axes_and_bad_input():
    fig = Figure()
    axes = [fig.add_subplot(1, 2, i + 1) for i in range(2)]
    assert plot_shapes([Circle(radius=0.5), Circle(radius=2.0)], axes=axes, units="auto") is fig
    assert axes[0].get_xlabel() == "x (m)"  # objects of 1 m and more: m
    assert not fig.legends  # the caller's figure: no legend added
    with pytest.raises(GraspInputError, match="shapes"):
        plot_shapes([])
    with pytest.raises(GraspInputError, match="axes"):
        plot_shapes([Circle(radius=0.04)], axes=axes)
