"""One figure style for every graspopt figure: an rcParams context, never global state.

:func:`figure_style` is a :func:`matplotlib.rc_context` with :data:`STYLE` (fonts readable when a figure is
printed at single-column width, about 8.5 cm), and :func:`styled` wraps a plot function so that everything it
creates is made inside that context. Nothing here touches ``matplotlib.rcParams`` outside a ``with`` block.

Drawing units: every plot keeps its data in SI units (m) and only its tick labels and scale bars show the
chosen unit; :func:`length_unit` picks mm for objects smaller than about 1 m.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.ticker import FuncFormatter

from .model import GraspInputError

__all__ = ["OKABE_ITO", "SERIES_COLOURS", "SERIES_LINESTYLES", "SERIES_HATCHES", "SERIES_MARKERS", "STYLE",
           "figure_style", "styled", "LENGTH_UNITS", "length_unit", "set_length_axes", "format_length"]

#: Okabe & Ito (2008) colour-blind-safe palette.
OKABE_ITO = {
    "black": "#000000",
    "orange": "#E69F00",
    "sky_blue": "#56B4E9",
    "green": "#009E73",
    "yellow": "#F0E442",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "purple": "#CC79A7",
}
#: Colour cycle for series (modes, designs, finger groups), in order.
SERIES_COLOURS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#D55E00", "#56B4E9", "#000000", "#F0E442")
SERIES_LINESTYLES = ("-", "--", "-.", ":")
SERIES_HATCHES = ("", "//", "..", "xx", "\\\\", "++", "oo", "--")
SERIES_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")

#: rcParams of every graspopt figure.
STYLE: dict[str, Any] = {
    "font.size": 9.0,
    "axes.titlesize": 9.0,
    "axes.labelsize": 9.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 8.0,
    "figure.titlesize": 9.5,
    "axes.linewidth": 0.8,
    "lines.linewidth": 1.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.frameon": False,
    "savefig.dpi": 150,
    "svg.hashsalt": "graspopt",
    "mathtext.default": "regular",
}

#: Length units of the drawings: name -> metres per unit.
LENGTH_UNITS = {"m": 1.0, "mm": 1e-3}

F = TypeVar("F", bound=Callable[..., Any])


@contextmanager
def figure_style(**overrides: Any) -> Iterator[None]:
    """``with figure_style(): ...`` draws with :data:`STYLE` (and ``overrides``, rcParams names)."""
    with rc_context({**STYLE, **overrides}):
        yield


def styled(func: F) -> F:
    """Decorator: run a plot function inside :func:`figure_style`."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with figure_style():
            return func(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def length_unit(units: str, size: float) -> str:
    """The drawing unit: ``units`` if "m" or "mm"; for "auto", mm when ``size`` (m) is below 1 m."""
    if units == "auto":
        return "mm" if size < 1.0 else "m"
    if units not in LENGTH_UNITS:
        raise GraspInputError("units", units, f'expected "auto" or one of {sorted(LENGTH_UNITS)}')
    return units


def format_length(value_m: float, unit: str, digits: int = 6) -> str:
    """A length in metres written in ``unit`` with at most ``digits`` significant digits."""
    value = value_m / LENGTH_UNITS[unit]
    return f"{value:.{digits}g}" if value != 0 else "0"


def set_length_axes(ax: Axes, unit: str, *, x: str = "x", y: str | None = "y") -> None:
    """Label both axes (data in m) in ``unit``: tick labels scaled, labels "x (mm)"."""
    formatter = FuncFormatter(lambda value, _pos: format_length(round(value / LENGTH_UNITS[unit], 9)
                                                                * LENGTH_UNITS[unit], unit))
    ax.xaxis.set_major_formatter(formatter)
    ax.set_xlabel(f"{x} ({unit})")
    if y is not None:
        ax.yaxis.set_major_formatter(formatter)
        ax.set_ylabel(f"{y} ({unit})")
