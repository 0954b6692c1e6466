"""Regenerate the figures the README shows (results/figures/): the flagship grasp, its modes, its energy
landscape, the rolling-vs-sliding comparison and the shapes of the catalog.

    python tools/readme_figures.py
"""

from __future__ import annotations

from pathlib import Path

import graspopt
from graspopt.plot import plot_comparison, render_example_figures, save_figure
from graspopt.shape_plots import plot_shapes
from graspopt.shapes import Circle, Ellipse, RoundedRectangle, Superellipse

OUT = Path(__file__).resolve().parent.parent / "results" / "figures"


def main() -> None:
    problem = graspopt.load_problem(Path(__file__).resolve().parent.parent / "problems" / "flagship.toml")
    result = graspopt.solve(problem)
    written = render_example_figures(OUT, result)
    comparison = graspopt.compare(problem)
    written["compare"] = save_figure(plot_comparison(comparison), OUT / "compare.png", dpi=110)
    shapes = {"Circle(radius=0.04)": Circle(radius=0.04),
              "Ellipse(semi_axes=(0.05, 0.03))": Ellipse(semi_axes=(0.05, 0.03)),
              "Superellipse((0.05, 0.03), n=4)": Superellipse(semi_axes=(0.05, 0.03), exponent=4.0),
              "RoundedRectangle((0.05, 0.03), r=0.01)": RoundedRectangle(half_size=(0.05, 0.03),
                                                                         corner_radius=0.01)}
    written["shapes"] = save_figure(plot_shapes(shapes, ncols=2), OUT / "shapes.png", dpi=110)
    for name, path in written.items():
        print(f"{name}: {path}")


if __name__ == "__main__":
    main()
