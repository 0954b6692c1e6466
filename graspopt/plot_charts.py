"""Charts: eigenvalue bars, sensitivities, error budget, sweeps (1-D bands, 2-D heat maps), stability against
wrench-space quality over a study, and the rolling-against-sliding comparison.

Part of :mod:`graspopt.plot`, which re-exports the public names; the conventions are stated there.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from .model import GraspInputError
from .plot_modes import plot_modes
from .plot_scene import _figure_and_axes, _number, _shown_eigenvalues, plot_grasp
from .style import (
    OKABE_ITO,
    SERIES_COLOURS,
    SERIES_HATCHES,
    SERIES_LINESTYLES,
    SERIES_MARKERS,
    format_length,
    styled,
)

# ----------------------------------------------------------------------------------------------------------
# Bar charts and sweeps
# ----------------------------------------------------------------------------------------------------------


@styled
def plot_eigenvalues(designs: Mapping[str, Any], *, ax: Axes | None = None, failed: Sequence[str] = ()) -> Figure:
    """Grouped bars of the eigenvalues of ``D H D`` (N/m) of several designs, e.g. rolling vs sliding.

    Args:
        designs: name -> eigenvalues (a sequence, N/m) or a result-like object with ``.eigenvalues``. Each
            design's eigenvalues are sorted ascending; group i holds every design's i-th smallest (bars in
            the order of the mapping, gid ``eigenvalues-<name>``), labelled with the value (a zero as 0).
        ax: axes to draw into.
        failed: names of designs with no eigenvalues to show (a failed solve): listed on the axes (gid
            ``failed-designs``) so their absence is not mistaken for a zero.

    The legend sits right of the axes, never over the bars.

    Returns:
        The figure.
    """
    if not isinstance(designs, Mapping) or (not designs and not failed):
        raise GraspInputError("designs", designs, "expected a non-empty mapping name -> eigenvalues")
    table = {}
    for name, value in designs.items():
        value = getattr(value, "eigenvalues", value)
        try:
            arr = np.sort(np.asarray(value, dtype=float).reshape(-1))
        except (TypeError, ValueError):
            raise GraspInputError(f"designs[{name!r}]", value, "expected eigenvalues (N/m)") from None
        if arr.size == 0 or not np.all(np.isfinite(arr)):
            raise GraspInputError(f"designs[{name!r}]", value, "expected finite eigenvalues (N/m)")
        table[str(name)] = arr
    m = max((arr.size for arr in table.values()), default=3)
    fig, ax = _figure_and_axes(ax, (6.4, 3.2))
    width = 0.8 / max(len(table), 1)
    for j, (name, arr) in enumerate(table.items()):
        x = np.arange(arr.size) + (j - (len(table) - 1) / 2) * width
        bars = ax.bar(x, arr, width=width * 0.95, color=SERIES_COLOURS[j % len(SERIES_COLOURS)],
                      hatch=SERIES_HATCHES[j % len(SERIES_HATCHES)], edgecolor="white", linewidth=0.5, label=name,
                      gid=f"eigenvalues-{name}")
        ax.bar_label(bars, labels=[_number(v) for v in _shown_eigenvalues(arr)], fontsize=6.5, padding=2,
                     rotation=90 if len(table) > 3 else 0)
    ax.set_xticks(np.arange(m), [f"$\\lambda_{i + 1}$" + (" (min)" if i == 0 else "") for i in range(m)])
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.set_ylabel("eigenvalue of $DHD$ (N/m)")
    ax.set_xlabel("mode (ascending eigenvalue)")
    ax.margins(y=0.25 if len(table) > 3 else 0.12)
    if failed:
        ax.text(0.01, 0.98, "no eigenvalues (failed): " + ", ".join(failed), transform=ax.transAxes, ha="left",
                va="top", fontsize=7.5, color=OKABE_ITO["vermillion"], gid="failed-designs")
    if table:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return fig


def _names_values(names, values, what: str, *, allow_nan: bool = False):
    names = [str(n) for n in names]
    try:
        values = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise GraspInputError(what, values, "expected numbers") from None
    if values.size != len(names) or not names:
        raise GraspInputError(what, values, f"expected one value per name ({len(names)})")
    if not np.all(np.isfinite(values) | (allow_nan & np.isnan(values))):
        raise GraspInputError(what, values, "must be finite" + (" or NaN" if allow_nan else ""))
    return names, values


def _sensitivity_of(obj):
    """The :class:`graspopt.sensitivity.GraspSensitivity` of a report (``.sensitivities``) or itself."""
    sens = getattr(obj, "sensitivities", None)
    sens = obj if sens is None else sens
    needed = ("labels", "units", "values", "fingers", "d_min_eigenvalue_up", "repeated")
    if not all(hasattr(sens, name) for name in needed):
        raise GraspInputError("sensitivity", type(obj).__name__,
                              "expected a GraspSensitivity or an analysis report with .sensitivities")
    return sens


#: The ways :func:`plot_sensitivities` states the effect of each parameter.
SENSITIVITY_CHANGES = ("typical", "elasticity", "per_unit")


@styled
def plot_sensitivities(sensitivity, *, change: str = "typical", top: int | None = None,
                       ax: Axes | None = None) -> Figure:
    """How ``lambda_min`` (N/m) responds to each parameter, in units that can share one axis.

    Args:
        sensitivity: a :class:`graspopt.sensitivity.GraspSensitivity` or an analysis report (its
            ``.sensitivities``). The bars use ``d_min_eigenvalue_up``, the derivative of lambda_min for an
            increase of the parameter (defined also when lambda_min is repeated; the figure then says so,
            gid ``repeated-note``).
        change: ``"typical"`` (default): the change of lambda_min (N/m) for a typical increase of each
            parameter, stated in its tick label (1 mm for lengths, 1 deg for angles, 1 % of the value, or a
            fixed step when the value is 0; the rule of the text report). ``"elasticity"``: the relative change
            ``(d lambda_min / dp) p / lambda_min`` (% per % of p; "n/a" where p = 0). ``"per_unit"``: the raw
            derivatives, one panel per unit (N/m per m, per N, ...), never mixed on one axis.
        top: show only the ``top`` rows of largest magnitude (the figure then says how many it leaves out,
            gid ``rows-left-out``); default every row.
        ax: axes to draw into (for ``per_unit`` the panels share its place).

    Bars are grouped and coloured by finger (``fingers[k]``, then ``load``); gid ``sensitivities-<group>``.

    Returns:
        The figure.
    """
    from .analysis import _reference_step

    sens = _sensitivity_of(sensitivity)
    if change not in SENSITIVITY_CHANGES:
        raise GraspInputError("change", change, f"expected one of {SENSITIVITY_CHANGES}")
    labels = [str(x) for x in sens.labels]
    units = [str(u) for u in sens.units]
    derivative = np.asarray(sens.d_min_eigenvalue_up, dtype=float)
    values = np.asarray(sens.values, dtype=float)
    groups = [f"fingers[{k}]" if k >= 0 else "load" for k in sens.fingers]
    lam = float(np.asarray(sens.eigenvalues, dtype=float)[0])
    if change == "typical":
        steps = [_reference_step(u, float(v)) for u, v in zip(units, values, strict=True)]
        bars = derivative * np.array([st for st, _ in steps])
        ticks = [f"{name} (+{text})" for name, (_, text) in zip(labels, steps, strict=True)]
        panels = [(list(range(len(labels))), r"change of $\lambda_{min}$ (N/m) for the increase shown")]
    elif change == "elasticity":
        with np.errstate(divide="ignore", invalid="ignore"):
            bars = np.where(values != 0, derivative * values / lam, np.nan) if lam != 0 else np.full_like(values,
                                                                                                       np.nan)
        ticks = labels
        panels = [(list(range(len(labels))), r"elasticity $(\partial\lambda_{min}/\partial p)\,p/\lambda_{min}$"
                                             " (% per %)")]
    else:
        bars = derivative
        ticks = [f"{name} ({u})" for name, u in zip(labels, units, strict=True)]
        by_unit = {}
        for i, u in enumerate(units):
            by_unit.setdefault(u, []).append(i)
        panels = [(idx, f"$\\partial\\lambda_{{min}}/\\partial p$ (N/m per {u})") for u, idx in by_unit.items()]
    left_out = 0
    if top is not None:
        if isinstance(top, bool) or not isinstance(top, int) or top < 1:
            raise GraspInputError("top", top, "expected an integer >= 1")
        keep = set(np.argsort(-np.nan_to_num(np.abs(bars), nan=-1.0), kind="stable")[:top].tolist())
        left_out = len(labels) - len(keep)
        panels = [([i for i in idx if i in keep], xlabel) for idx, xlabel in panels]
        panels = [(idx, xlabel) for idx, xlabel in panels if idx]
    rows = [len(idx) + len(dict.fromkeys(groups[i] for i in idx)) for idx, _ in panels]
    if ax is None:
        fig = Figure(figsize=(6.0, 1.0 + 0.2 * sum(rows) + 0.5 * len(panels)), layout="constrained")
        axes = fig.subplots(len(panels), 1, squeeze=False, height_ratios=[r + 2 for r in rows])[:, 0]
    else:
        fig, ax = _figure_and_axes(ax, None)
        if len(panels) == 1:
            axes = [ax]
        else:
            spec = ax.get_subplotspec().subgridspec(len(panels), 1, height_ratios=[r + 2 for r in rows])
            container = ax.figure
            ax.remove()
            axes = [container.add_subplot(spec[i]) for i in range(len(panels))]
    order = list(dict.fromkeys(groups))
    for panel_ax, (idx, xlabel) in zip(axes, panels, strict=True):
        y = 0.0
        tick_y, tick_text = [], []
        for group in order:
            members = [i for i in idx if groups[i] == group]
            if not members:
                continue
            g = order.index(group)
            ys = y - np.arange(len(members))
            panel_ax.barh(ys, np.nan_to_num(bars[members]), height=0.75, color=SERIES_COLOURS[g % len(SERIES_COLOURS)],
                          hatch=SERIES_HATCHES[g % len(SERIES_HATCHES)], edgecolor="white", linewidth=0.5,
                          label=group, gid=f"sensitivities-{group}")
            for yy, i in zip(ys, members, strict=True):
                if np.isnan(bars[i]):
                    panel_ax.text(0.0, yy, " n/a (p = 0)", va="center", ha="left", fontsize=6.5, color="0.3")
            tick_y += list(ys)
            tick_text += [ticks[i] for i in members]
            y = ys[-1] - 1.5
        panel_ax.set_yticks(tick_y, tick_text, fontsize=6.5)
        panel_ax.axvline(0.0, color="0.3", lw=0.8)
        panel_ax.set_xlabel(xlabel)
        panel_ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7)
    if left_out:
        axes[0].set_title(f"the {len(labels) - left_out} largest; {left_out} smaller rows not shown", loc="right",
                          fontsize=6.5, color="0.3", gid="rows-left-out")
    if bool(np.asarray(sens.repeated)[0]):
        axes[0].set_title(r"$\lambda_{min}$ = " + f"{_number(_shown_eigenvalues(np.asarray(sens.eigenvalues))[0])}"
                          " N/m is repeated: one-sided derivative for an increase", fontsize=7.5,
                          color=OKABE_ITO["vermillion"], gid="repeated-note")
    return fig


def _budget_items(budget) -> tuple[list[str], np.ndarray, float, str, float | None, dict | None]:
    """(names, contributions, total, total label, predicted std, Monte Carlo stats) of an ErrorBudget-like."""
    names = [str(item.label) for item in budget.items]
    values = np.array([float(item.contribution) for item in budget.items], dtype=float)
    std = getattr(budget, "predicted_std", None)
    std = float(std) if std is not None and math.isfinite(float(std)) else None
    stats = None
    quantiles = getattr(budget, "mc_loss_quantiles", None) or {}
    if getattr(budget, "n_samples", 0) and all(k in quantiles for k in ("5%", "50%", "95%")):
        valid = int(budget.n_samples) - int(getattr(budget, "n_invalid", 0))
        stats = {"lo": quantiles["5%"], "median": quantiles["50%"], "hi": quantiles["95%"],
                 "mean": float(budget.mc_loss_mean), "std": float(budget.mc_loss_std),
                 "max": float(budget.mc_loss_max), "n": valid}
    return names, values, float(budget.worst_case_loss), "worst case (sum)", std, stats


@styled
def plot_error_budget(contributions, monte_carlo_losses=None, *, total: str = "rss", top: int | None = None,
                      ax: Axes | None = None) -> Figure:
    """Error budget of ``lambda_min`` (N/m): first-order contributions, their total, and a Monte Carlo check.

    Args:
        contributions: mapping (or sequence of pairs) parameter -> the first-order loss of ``lambda_min``
            (N/m) caused by that parameter's tolerance, drawn as horizontal bars sorted by magnitude (gid
            ``contributions``); or an :class:`graspopt.analysis.ErrorBudget` (its items' ``contribution`` =
            ``|d lambda_min/dp| tol``, its ``worst_case_loss``, ``predicted_std`` and Monte Carlo statistics).
        monte_carlo_losses: optional sampled losses ``lambda_min(nominal) - lambda_min(perturbed)`` (N/m),
            drawn on the same axis as a bottom row: 5-95 % range (gid ``monte-carlo-range``), median, mean,
            maximum (gid ``monte-carlo-max``) and the standard deviation (gid ``monte-carlo-std``, ddof = 1).
        total: the total bar (gid ``total``) for plain contributions: ``"rss"`` = ``sqrt(sum c_i^2)``, the
            combined loss if the c_i are independent 1-sigma effects; ``"sum"`` = ``sum |c_i|``, the first-order
            worst case if the c_i are worst-case effects of tolerance half-widths. An ErrorBudget always shows
            its worst case (and its first-order standard deviation, gid ``predicted-std``).
        top: show only the ``top`` largest contributions and the remaining ones as one bar "k others"
            (combined like the total); the total always includes every contribution.
        ax: axes to draw into.

    Returns:
        The figure.
    """
    predicted_std = None
    stats = None
    if hasattr(contributions, "items") and hasattr(contributions, "worst_case_loss"):
        names, values, total_value, total_label, predicted_std, stats = _budget_items(contributions)
        if not names:
            raise GraspInputError("contributions", contributions, "the error budget has no toleranced parameter")
    else:
        if isinstance(contributions, Mapping):
            pairs = list(contributions.items())
        else:
            try:
                pairs = [tuple(p) for p in contributions]
            except TypeError:
                raise GraspInputError("contributions", contributions, "expected a mapping name -> loss (N/m)") \
                    from None
        if not pairs or any(len(p) != 2 for p in pairs):
            raise GraspInputError("contributions", contributions, "expected a mapping name -> loss (N/m)")
        names, values = _names_values([p[0] for p in pairs], [p[1] for p in pairs], "contributions")
        if total == "rss":
            total_value, total_label = float(np.sqrt(np.sum(values**2))), "root-sum-square"
        elif total == "sum":
            total_value, total_label = float(np.sum(np.abs(values))), "worst case (sum)"
        else:
            raise GraspInputError("total", total, 'expected "rss" or "sum"')
    order = np.argsort(-np.abs(values), kind="stable")
    names, values = [names[i] for i in order], values[order]
    if top is not None:
        if isinstance(top, bool) or not isinstance(top, int) or top < 1:
            raise GraspInputError("top", top, "expected an integer >= 1")
        if len(names) > top + 1:
            rest = values[top:]
            combined = float(np.sqrt(np.sum(rest**2))) if total_label == "root-sum-square" \
                else float(np.sum(np.abs(rest)))
            names = names[:top] + [f"{rest.size} others"]
            values = np.append(values[:top], combined)
    if monte_carlo_losses is not None:
        losses = np.asarray(monte_carlo_losses, dtype=float).reshape(-1)
        losses = losses[np.isfinite(losses)]
        if losses.size == 0:
            raise GraspInputError("monte_carlo_losses", monte_carlo_losses, "expected finite losses (N/m)")
        lo, median, hi = np.percentile(losses, [5, 50, 95])
        stats = {"lo": lo, "median": median, "hi": hi, "mean": float(losses.mean()),
                 "std": float(losses.std(ddof=1)) if losses.size > 1 else 0.0, "max": float(losses.max()),
                 "n": losses.size}
    rows = len(names) + 1 + (1 if stats is not None else 0)
    own_figure = ax is None
    fig, ax = _figure_and_axes(ax, (8.0, 1.5 + 0.3 * rows))
    y = -np.arange(len(names), dtype=float)
    ax.barh(y, values, height=0.7, color=SERIES_COLOURS[0], label="first-order contribution", gid="contributions")
    y_total = y[-1] - 1.3
    ax.barh([y_total], [total_value], height=0.7, color=SERIES_COLOURS[1], hatch="//", edgecolor="white",
            label=total_label, gid="total")
    ticks, labels = list(y) + [y_total], names + ["total"]
    if predicted_std is not None:
        ax.plot([predicted_std], [y_total], marker="^", ms=7, color=OKABE_ITO["black"], ls="none",
                label="first-order standard deviation", gid="predicted-std")
    if stats is not None:
        y_mc = y_total - 1.3
        (rng,) = ax.plot([stats["lo"], stats["hi"]], [y_mc, y_mc], color=SERIES_COLOURS[2], lw=5,
                         solid_capstyle="butt", label=f"Monte Carlo 5-95 % (n = {stats['n']})")
        rng.set_gid("monte-carlo-range")
        ax.plot([stats["median"]], [y_mc], marker="|", ms=14, mew=2, color=OKABE_ITO["black"], ls="none",
                label="Monte Carlo median")
        ax.plot([stats["mean"]], [y_mc], marker="D", ms=6, color=OKABE_ITO["vermillion"], ls="none",
                label="Monte Carlo mean")
        ax.plot([stats["max"]], [y_mc], marker="s", ms=6, color=OKABE_ITO["purple"], ls="none",
                label="Monte Carlo maximum", gid="monte-carlo-max")
        ax.plot([stats["std"]], [y_mc], marker="^", ms=7, color=SERIES_COLOURS[1], ls="none",
                label="Monte Carlo standard deviation", gid="monte-carlo-std")
        ticks.append(y_mc)
        labels.append("Monte Carlo")
    ax.set_yticks(ticks, labels, fontsize=8)
    ax.axvline(0.0, color="0.3", lw=0.8)
    ax.set_xlabel(r"loss of $\lambda_{min}$ (N/m)")
    if own_figure:
        fig.legend(loc="outside lower center", ncols=2, fontsize=7)
    else:
        ax.legend(fontsize=7, loc="best")
    return fig


@styled
def plot_sweep(x, values_by_mode: Mapping[str, Sequence], *, xlabel: str, ax: Axes | None = None,
               ylabel: str = r"minimum eigenvalue $\lambda_{min}$ of $DHD$ (N/m)") -> Figure:
    """Minimum eigenvalue against one swept parameter, one line per mode, the spread over starts as a band.

    For a 1-D study only: when a second parameter is varied too, use :func:`plot_sweep_grid` (a band here
    would also span the other parameter).

    Args:
        x: the swept parameter values shared by the modes (or None when every mode brings its own).
        values_by_mode: mode name -> ``(best, lo, hi)`` over ``x``, or ``(x, best, lo, hi)`` with its own x:
            the best ``lambda_min`` over the multistart runs (line, gid ``sweep-<mode>``) and the lowest and
            highest over the starts (band, gid ``sweep-band-<mode>``), in N/m. NaN (failed points) leave gaps;
            a mode without any finite value is left out of the plot and the legend.
        xlabel: the swept parameter's label with its unit, e.g. ``"fingertip curvature (1/m)"``.
        ax: axes to draw into.
        ylabel: the value axis label.

    Returns:
        The figure.
    """
    if not isinstance(values_by_mode, Mapping) or not values_by_mode:
        raise GraspInputError("values_by_mode", values_by_mode, "expected a mapping mode -> (x, best, lo, hi)")
    if not isinstance(xlabel, str) or not xlabel:
        raise GraspInputError("xlabel", xlabel, "give the swept parameter's name and unit")
    fig, ax = _figure_and_axes(ax, (5.0, 3.4))
    drawn = 0
    for j, (mode, series) in enumerate(values_by_mode.items()):
        series = list(series)
        if len(series) == 3:
            if x is None:
                raise GraspInputError(f"values_by_mode[{mode!r}]", "(best, lo, hi)", "needs the shared x")
            series = [x, *series]
        if len(series) != 4:
            raise GraspInputError(f"values_by_mode[{mode!r}]", len(series), "expected (x, best, lo, hi)")
        xs, best, lo, hi = (np.asarray(s, dtype=float).reshape(-1) for s in series)
        if not (xs.size == best.size == lo.size == hi.size) or xs.size == 0:
            raise GraspInputError(f"values_by_mode[{mode!r}]", (xs.size, best.size, lo.size, hi.size),
                                  "x, best, lo and hi must have the same length")
        if not np.any(np.isfinite(best)):
            continue  # no data: not drawn, not in the legend
        drawn += 1
        order = np.argsort(xs, kind="stable")
        xs, best, lo, hi = xs[order], best[order], lo[order], hi[order]
        colour = SERIES_COLOURS[j % len(SERIES_COLOURS)]
        band = ax.fill_between(xs, lo, hi, color=colour, alpha=0.2, linewidth=0, label=f"{mode}: range over starts")
        band.set_gid(f"sweep-band-{mode}")
        (line,) = ax.plot(xs, best, color=colour, lw=1.6, ls=SERIES_LINESTYLES[j % len(SERIES_LINESTYLES)],
                          marker=SERIES_MARKERS[j % len(SERIES_MARKERS)], ms=4, label=f"{mode}: best")
        line.set_gid(f"sweep-{mode}")
    ax.axhline(0.0, color="0.6", lw=0.8, zorder=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if drawn:
        ax.legend(loc="best")
    else:
        ax.text(0.5, 0.5, "no successful case", transform=ax.transAxes, ha="center", va="center",
                gid="no-data")
    return fig


def _grid_values(values, ny: int, nx: int, name: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise GraspInputError(name, values, "expected numbers (N/m), NaN where a case failed") from None
    if arr.shape != (ny, nx):
        raise GraspInputError(name, arr.shape, f"expected shape ({ny}, {nx}): one row per other value, one "
                                               "column per swept value")
    return arr


@styled
def plot_sweep_grid(x, y, values_by_mode: Mapping[str, Any], *, xlabel: str, ylabel: str, kind: str = "heatmap",
                    ax: Axes | None = None, value_label: str = r"$\lambda_{min}$ of $DHD$ (N/m)") -> Figure:
    """A study over two parameters: ``lambda_min`` (N/m) on the grid (x, y), per contact mode.

    Args:
        x: the values of the first swept parameter (n_x,); y: those of the second (n_y,).
        values_by_mode: mode -> (n_y, n_x) array of the best ``lambda_min`` (N/m) of the case at
            (x[j], y[i]), NaN where it failed. Modes without any finite value are left out.
        xlabel, ylabel: the parameters' names with units.
        kind: ``"heatmap"``: one panel per mode, cells coloured by value on one shared colour scale (gid
            ``sweep-grid-<mode>``) and labelled with the value when the grid has at most 64 cells, failed
            cells hatched grey; ``"lines"``: one axes, lambda_min against x with one curve per value of y
            (colour) and mode (line style), gid ``sweep-<mode>-<i>`` for y[i].
        ax: axes to draw into (a heat map of several modes shares its place).
        value_label: the colour bar / value axis label.

    Returns:
        The figure.
    """
    xs = np.asarray(x, dtype=float).reshape(-1)
    ys = np.asarray(y, dtype=float).reshape(-1)
    if xs.size == 0 or ys.size == 0:
        raise GraspInputError("x/y", (xs.size, ys.size), "expected at least one value of each parameter")
    for name, label in (("xlabel", xlabel), ("ylabel", ylabel)):
        if not isinstance(label, str) or not label:
            raise GraspInputError(name, label, "give the parameter's name and unit")
    if not isinstance(values_by_mode, Mapping) or not values_by_mode:
        raise GraspInputError("values_by_mode", values_by_mode, "expected a mapping mode -> (n_y, n_x) values")
    grids = {str(m): _grid_values(v, ys.size, xs.size, f"values_by_mode[{m!r}]") for m, v in values_by_mode.items()}
    grids = {m: g for m, g in grids.items() if np.any(np.isfinite(g))}
    if kind not in ("heatmap", "lines"):
        raise GraspInputError("kind", kind, 'expected "heatmap" or "lines"')
    if kind == "lines":
        fig, ax = _figure_and_axes(ax, (5.4, 3.6))
        ox, oy = np.argsort(xs, kind="stable"), np.argsort(ys, kind="stable")
        for j, (mode, grid) in enumerate(grids.items()):
            for c, i in enumerate(oy):
                if not np.any(np.isfinite(grid[i])):
                    continue
                (line,) = ax.plot(xs[ox], grid[i, ox], color=SERIES_COLOURS[c % len(SERIES_COLOURS)],
                                  ls=SERIES_LINESTYLES[j % len(SERIES_LINESTYLES)], marker=SERIES_MARKERS[j % 8],
                                  ms=4, lw=1.4, label=f"{mode}, {ylabel} = {ys[i]:g}")
                line.set_gid(f"sweep-{mode}-{i}")
        ax.axhline(0.0, color="0.6", lw=0.8, zorder=0)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(value_label)
        if grids:
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7)
        return fig
    n = max(len(grids), 1)
    if ax is None:
        fig = Figure(figsize=(2.9 * n + 1.0, 3.2), layout="constrained")
        axes = list(fig.subplots(1, n, squeeze=False)[0])
    else:
        fig, ax = _figure_and_axes(ax, None)
        if n == 1:
            axes = [ax]
        else:
            spec = ax.get_subplotspec().subgridspec(1, n)
            container = ax.figure
            ax.remove()
            axes = [container.add_subplot(spec[0, i]) for i in range(n)]
    finite = np.concatenate([g[np.isfinite(g)] for g in grids.values()]) if grids else np.zeros(1)
    lo, hi = float(finite.min()), float(finite.max())
    if hi - lo <= 1e-12 * max(abs(hi), 1.0):
        lo, hi = (lo - 1.0, hi + 1.0) if hi == 0 else (lo - 0.05 * abs(lo), hi + 0.05 * abs(hi))
    from matplotlib.colors import Normalize

    norm = Normalize(lo, hi)
    mesh = None
    for panel, (mode, grid) in zip(axes, grids.items(), strict=False):
        ox, oy = np.argsort(xs, kind="stable"), np.argsort(ys, kind="stable")
        g = grid[np.ix_(oy, ox)]
        mesh = panel.pcolormesh(np.arange(xs.size + 1) - 0.5, np.arange(ys.size + 1) - 0.5,
                                np.ma.masked_invalid(g), cmap="viridis", norm=norm, shading="flat")
        mesh.set_gid(f"sweep-grid-{mode}")
        panel.set_facecolor("0.85")
        for i in range(ys.size):
            for jx in range(xs.size):
                if not np.isfinite(g[i, jx]):
                    corners = [(jx - 0.5, i - 0.5), (jx + 0.5, i - 0.5), (jx + 0.5, i + 0.5), (jx - 0.5, i + 0.5)]
                    panel.add_patch(Polygon(corners, closed=True, facecolor="0.85", edgecolor="0.55", hatch="xx",
                                            lw=0, gid=f"sweep-failed-{mode}"))
                elif g.size <= 64:
                    bright = norm(g[i, jx]) > 0.6
                    panel.text(jx, i, _number(g[i, jx]), ha="center", va="center", fontsize=6.5,
                               color="black" if bright else "white", gid=f"sweep-value-{mode}")
        panel.set_xticks(np.arange(xs.size), [f"{v:g}" for v in xs[ox]])
        panel.set_yticks(np.arange(ys.size), [f"{v:g}" for v in ys[oy]])
        if xs.size > 6:
            panel.tick_params(axis="x", labelrotation=90)
        panel.set_xlabel(xlabel)
        panel.set_ylabel(ylabel)
        panel.set_title(mode)
    if mesh is not None:
        bar = fig.colorbar(mesh, ax=axes)
        bar.set_label(value_label)
    else:
        axes[0].text(0.5, 0.5, "no successful case", transform=axes[0].transAxes, ha="center", va="center",
                     gid="no-data")
    return fig


# ----------------------------------------------------------------------------------------------------------
# Rolling against sliding
# ----------------------------------------------------------------------------------------------------------


#: The classes of :func:`plot_quality_scatter`: name -> (legend text, colour, marker).
QUALITY_CLASSES = {
    "stable-closure": ("stable, force closure", OKABE_ITO["blue"], "o"),
    "stable-no-closure": ("stable, NOT force closure", OKABE_ITO["vermillion"], "^"),
    "unstable-closure": ("NOT stable, force closure", OKABE_ITO["orange"], "s"),
    "unstable-no-closure": ("NOT stable, NOT force closure", OKABE_ITO["purple"], "D"),
    "failed": ("solve unsuccessful", "0.45", "x"),
}
_EPSILON_LABELS = {"epsilon_l1": r"Ferrari-Canny $Q_1$ ($\epsilon_{L1}$, dimensionless)",
                   "epsilon_linf": r"$Q_\infty$ ($\epsilon_{L\infty}$, dimensionless)"}


def quality_class(row: Mapping[str, Any]) -> str | None:
    """The class of a study row in :func:`plot_quality_scatter` (a key of :data:`QUALITY_CLASSES`), or None
    when the row has no point to draw (no ``min_eigenvalue``, or no quality or stability stored)."""
    if row.get("min_eigenvalue") is None or row.get("force_closure") is None:
        return None
    if not row.get("success"):
        return "failed"
    if row.get("stable") is None:
        return None
    return (f"{'stable' if row['stable'] else 'unstable'}-"
            f"{'closure' if row['force_closure'] else 'no-closure'}")


@styled
def plot_quality_scatter(rows: Sequence[Mapping[str, Any]], *, metric: str = "epsilon_l1",
                         ax: Axes | None = None) -> Figure:
    """Stiffness stability against wrench-space quality over a study's cases: ``lambda_min`` of ``D H D`` (N/m,
    y) against the Ferrari-Canny epsilon of the same design (x), one point per case.

    Args:
        rows: the study's rows (:meth:`graspopt.study_store.ResultStore.rows`: ``min_eigenvalue``, ``success``,
            ``stable``, ``force_closure`` and ``metric`` read from each).
        metric: ``"epsilon_l1"`` (Q1) or ``"epsilon_linf"`` (Q-infinity).
        ax: axes to draw into.

    Points are drawn per class (:data:`QUALITY_CLASSES`, gid ``quality-<class>``, legend right of the axes with
    the count): successful cases by whether they are stable (:attr:`SolveResult.stable`) and in force closure,
    unsuccessful solves grey crosses. The two classes where the measures disagree (stable but not in force
    closure: the springs hold what friction alone cannot; in force closure but not stable) are named on the
    figure with their counts (gid ``quality-disagreement``); cases without a point are counted there too.

    Returns:
        The figure.
    """
    if metric not in _EPSILON_LABELS:
        raise GraspInputError("metric", metric, 'expected "epsilon_l1" or "epsilon_linf"')
    if isinstance(rows, (str, bytes, Mapping)) or not isinstance(rows, Sequence):
        raise GraspInputError("rows", type(rows).__name__, "expected a sequence of study rows")
    fig, ax = _figure_and_axes(ax, (5.6, 3.6))
    points: dict[str, list[tuple[float, float]]] = {name: [] for name in QUALITY_CLASSES}
    skipped = 0
    for row in rows:
        if not isinstance(row, Mapping):
            raise GraspInputError("rows", type(row).__name__, "expected mappings (study rows)")
        cls = quality_class(row)
        eps = row.get(metric)
        if cls is None or eps is None:
            skipped += 1
            continue
        points[cls].append((float(eps), float(row["min_eigenvalue"])))
    for name, (label, colour, marker) in QUALITY_CLASSES.items():
        if not points[name]:
            continue
        xy = np.asarray(points[name], dtype=float)
        collection = ax.scatter(xy[:, 0], xy[:, 1], c=colour, marker=marker, s=22,
                                linewidths=1.2 if marker == "x" else 0.4,
                                edgecolors=None if marker == "x" else "white",
                                label=f"{label} ({len(xy)})", zorder=3)
        collection.set_gid(f"quality-{name}")
    ax.axhline(0.0, color="0.6", lw=0.8, zorder=0)
    ax.axvline(0.0, color="0.6", lw=0.8, zorder=0)
    ax.set_xlabel(_EPSILON_LABELS[metric])
    ax.set_ylabel(r"$\lambda_{min}$ of $DHD$ (N/m)")
    n_stable_open, n_closed_unstable = len(points["stable-no-closure"]), len(points["unstable-closure"])
    note = (f"measures disagree: {n_stable_open} stable but not force closure, {n_closed_unstable} force "
            "closure but not stable")
    if skipped:
        note += f"; {skipped} cases without a point"
    ax.text(0.0, 1.02, note, transform=ax.transAxes, ha="left", va="bottom", fontsize=7,
            gid="quality-disagreement")
    if any(points.values()):
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7)
    else:
        ax.text(0.5, 0.5, "no case with a point", transform=ax.transAxes, ha="center", va="center",
                gid="no-data")
    return fig


def _comparison_designs(comparison):
    designs = getattr(comparison, "designs", None)
    if not isinstance(designs, Mapping) or not designs:
        raise GraspInputError("comparison", type(comparison).__name__,
                              "expected a graspopt.compare.Comparison (with .designs)")
    return designs


def _own_evaluation(design):
    """The evaluation under the model the design was optimized for (sliding if any finger slid)."""
    model = "rolling" if design.design == "rolling" or all(m == "rolling" for m in design.modes) else "sliding"
    e = design.evaluations[model]
    return e if e.meaningful else design.evaluations["rolling"]


@styled
def plot_comparison(comparison, *, units: str = "auto") -> Figure:
    """Rolling against sliding designs (paper Section III.A) of a :class:`graspopt.compare.Comparison`.

    Three rows: the eigenvalues of ``D H D`` (N/m) of every design under every meaningful contact model (bars,
    failed designs named on the axes, gid ``failed-designs``); each design's finger layout
    (:func:`plot_grasp`, title with its status and lambda_min, "FAILED" when the solve did not succeed);
    each design's weakest mode (:func:`plot_modes`) under its own model, with the displacement stated above
    that row only.

    Returns:
        The figure.
    """
    designs = _comparison_designs(comparison)
    L = float(comparison.characteristic_length)
    bars, failed = {}, []
    for name, d in designs.items():
        shown = False
        for model, e in d.evaluations.items():
            if e.meaningful:
                bars[f"{name} design as {model}"] = e.eigenvalues
                shown = True
        if not shown:
            failed.append(f"{name} ({d.status})")
    drawn = [d for d in designs.values() if d.result.contacts]
    n = max(len(drawn), 1)
    fig = Figure(figsize=(max(6.4, 2.6 * n + 0.6), 8.4), layout="constrained")
    top, middle, bottom = fig.subfigures(3, 1, height_ratios=[1.0, 1.15, 1.15])
    plot_eigenvalues(bars, ax=top.add_subplot(), failed=failed)
    layout_axes = middle.subplots(1, n, squeeze=False)[0]
    mode_axes = bottom.subplots(1, n, squeeze=False)[0]
    unit = "m"
    for j, d in enumerate(drawn):
        ok = bool(d.result.success)
        plot_grasp(d.result, ax=layout_axes[j], legend=False, units=units)
        unit = layout_axes[j].get_xlabel().split("(")[-1].rstrip(")")
        flag = "" if ok else "FAILED, "
        layout_axes[j].set_title(f"{d.design} design: {flag}{d.status}\n"
                                 f"$\\lambda_{{min}}$ = {_number(_shown_eigenvalues([d.min_eigenvalue])[0])} N/m",
                                 color="black" if ok else OKABE_ITO["vermillion"])
        e = _own_evaluation(d)
        plot_modes(d.result, e.eigenvalues, e.eigenvectors, characteristic_length=L, axes=[mode_axes[j]],
                   units=units, modes=[0])
        mode_axes[j].set_title(f"{d.design} design as {e.model}, weakest mode\n{mode_axes[j].get_title()}")
    for ax in list(layout_axes[len(drawn):]) + list(mode_axes[len(drawn):]):
        ax.set_visible(False)
    middle.suptitle("finger layouts (forces on the object, springs, numbered as fingers[k])")
    amplitude = 0.15 * L
    bottom.suptitle(f"weakest mode: displacement $\\varepsilon = a\\,(v_x, v_y, v_\\zeta/L_c)$, a = "
                    f"{format_length(amplitude, unit, 3)} {unit}, $L_c$ = {format_length(L, unit, 3)} {unit}")
    return fig


