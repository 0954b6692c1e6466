"""Figure of robust design: the lambda_min distributions of the nominal and the robust optimum (docs/robust.md).

Plot contract: ``ax=`` accepted, the Figure returned, every number drawn read from the
:class:`graspopt.compare.RobustComparison` it shows.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["plot_robust_distributions"]

_COLORS = {"nominal": "tab:red", "robust": "tab:blue"}


def plot_robust_distributions(comparison: Any, *, ax: Any = None, bins: int = 40):
    """Histograms of lambda_min of D H D (N/m) over the sampled deviations for both designs, with each design's
    nominal value (dotted) and verified worst case (dashed). Returns the Figure."""
    if ax is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7.0, 4.2), constrained_layout=True)
        ax = fig.add_subplot(1, 1, 1)
    fig = ax.figure
    rows = comparison.rows()
    values = [v for v in comparison.samples.values() if v.size]
    finite = [r[k] for r in rows.values() for k in ("min_eigenvalue", "worst_case_min_eigenvalue")
              if np.isfinite(r[k])]
    lo = min([float(v.min()) for v in values] + finite)
    hi = max([float(v.max()) for v in values] + finite)
    edges = np.linspace(lo, hi, bins + 1) if hi > lo else bins
    for name in ("nominal", "robust"):
        lam = comparison.samples[name]
        row = rows[name]
        color = _COLORS[name]
        if lam.size:
            ax.hist(lam, bins=edges, histtype="stepfilled", alpha=0.35, color=color,
                    label=f"{name} optimum: {lam.size} samples", gid=f"hist-{name}")
        ax.axvline(row["min_eigenvalue"], color=color, linestyle=":", gid=f"nominal-{name}",
                   label=f"{name}: nominal {row['min_eigenvalue']:.4g} N/m")
        if np.isfinite(row["worst_case_min_eigenvalue"]):
            ax.axvline(row["worst_case_min_eigenvalue"], color=color, linestyle="--", gid=f"worst-{name}",
                       label=f"{name}: worst case {row['worst_case_min_eigenvalue']:.4g} N/m")
    ax.set_xlabel("lambda_min of D H D over the tolerance box (N/m)")
    ax.set_ylabel("samples")
    ax.set_title(f"{comparison.problem.name}: nominal against robust optimum ({comparison.n_samples} deviations)")
    ax.legend(fontsize=8)
    return fig
