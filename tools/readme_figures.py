"""Regenerate the figures the README shows (results/figures/): the flagship grasp, its modes, its energy
landscape and the rolling-vs-sliding comparison.

    python tools/readme_figures.py
"""

from __future__ import annotations

from pathlib import Path

import graspopt
from graspopt.compare import plot_comparison
from graspopt.plot import render_example_figures, save_figure

OUT = Path(__file__).resolve().parent.parent / "results" / "figures"


def main() -> None:
    problem = graspopt.load_problem(Path(__file__).resolve().parent.parent / "problems" / "flagship.toml")
    result = graspopt.solve(problem)
    written = render_example_figures(OUT, result)
    comparison = graspopt.compare(problem)
    written["compare"] = save_figure(plot_comparison(comparison), OUT / "compare.png", dpi=80)
    for name, path in written.items():
        print(f"{name}: {path}")


if __name__ == "__main__":
    main()
