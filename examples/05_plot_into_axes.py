"""Draw graspopt results into your own matplotlib figure.

Every plot function of `graspopt.plot` takes `ax=` (or `axes=` for one panel per mode), so results can be
composed into a figure of your own layout: the optimized flagship grasp, its three modes, and a small sweep of
the optimum over the fingertip radius for the design as given and all-sliding.

    python examples/05_plot_into_axes.py [--out FILE.png] [--multistart N]
"""

from __future__ import annotations

import argparse
import dataclasses

import matplotlib

matplotlib.use("Agg")  # headless; remove to show the figure in a window

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import graspopt  # noqa: E402
from graspopt import plot  # noqa: E402


def sweep_tip_radius(problem, radii, multistart):
    """Best and range over starts of lambda_min (N/m) for each tip radius (m), per mode."""
    out = {}
    for mode, modes in (("as given", None), ("sliding", "sliding")):
        base = problem if modes is None else problem.with_modes(modes)
        best, lo, hi = [], [], []
        for r in radii:
            fingers = tuple(dataclasses.replace(f, tip_curvature=1.0 / r) for f in base.fingers)
            result = graspopt.solve(base.replace(fingers=fingers), multistart=multistart, seed=0)
            values = np.array([v for v in result.multistart.values if v is not None], dtype=float)
            best.append(result.min_eigenvalue if result.success else np.nan)
            lo.append(np.nanmin(values) if values.size else np.nan)
            hi.append(np.nanmax(values) if values.size else np.nan)
        out[mode] = (best, lo, hi)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="flagship-panels.png")
    parser.add_argument("--multistart", type=int, default=6)
    args = parser.parse_args(argv)

    problem = graspopt.flagship_problem()
    result = graspopt.solve(problem, multistart=args.multistart, seed=0)

    fig = plt.figure(figsize=(12, 7), layout="constrained")
    grid = fig.add_gridspec(2, 3)
    grasp_ax = fig.add_subplot(grid[0, 0])
    plot.plot_grasp(result, ax=grasp_ax)
    grasp_ax.set_title(f"optimized: lambda_min = {result.min_eigenvalue:.1f} N/m")
    sweep_ax = fig.add_subplot(grid[0, 1:])
    radii = np.array([0.005, 0.01, 0.02])
    plot.plot_sweep(radii, sweep_tip_radius(problem, radii, args.multistart), xlabel="fingertip radius (m)",
                    ax=sweep_ax)
    mode_axes = [fig.add_subplot(grid[1, j]) for j in range(3)]
    plot.plot_modes(result, axes=mode_axes)
    fig.savefig(args.out, dpi=120)
    plt.close(fig)
    print(f"wrote {args.out}: the grasp, a sweep over the tip radius, the modes of D H D "
          f"(eigenvalues {', '.join(f'{v:.1f}' for v in result.eigenvalues)} N/m)")
    return 0 if result.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
