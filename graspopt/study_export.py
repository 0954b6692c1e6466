"""What a study's stored rows say: the CSV export, the sweep series that :func:`graspopt.plot.plot_sweep` draws
(one varied parameter) and the grid that :func:`graspopt.plot.plot_sweep_grid` draws (two).

CSV columns (one row per stored case, plan order): ``id``; one column per varied value (its label), written as
the user would write it (``0.3``, not ``0.30000000000000004``); ``mode``, ``status``, ``success``, ``stable``,
``min_eigenvalue`` and ``eigenvalues[0..2]`` (N/m, eigenvalues of D H D); ``worst_case_min_eigenvalue`` (N/m, the
guaranteed worst case of a ``[robust]`` case, else empty); the wrench-space quality of the design,
``force_closure`` (0/1), ``epsilon_l1`` and ``epsilon_linf`` (dimensionless); one column per free design variable
named by its key path (``fingers[1].stiffness[0]``, ``fingers[0].location``, ...; SI units); the multi-start
summary, timings, worker, attempts and the error's last line.
"""

from __future__ import annotations

import csv
import json
import math
import os
import stat
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .results_io import atomic_open
from .study import StudyPlan, _canonical_value
from .study_store import BatchError, ResultStore, database_path, unreadable

__all__ = ["SweepGrid", "export_csv", "export_rows", "sweep_grid", "sweep_series", "user_float"]

_LEADING = ("mode", "status", "success", "stable", "min_eigenvalue")
_QUALITY = ("worst_case_min_eigenvalue", "force_closure", "epsilon_l1", "epsilon_linf")
_TRAILING = ("n_starts", "n_reached_best", "starts_min", "starts_max", "solve_time", "build_time", "case_time",
             "worker", "finished_at", "attempts", "error")
_N_EIGENVALUES = 3


def user_float(value: float) -> str:
    """``value`` rounded to 15 significant digits, as ``repr`` writes that float: the value as a user would
    write it (``0.30000000000000004`` -> ``0.3``), within 1e-14 relative of ``value`` (``repr`` itself where the
    rounding would overflow to infinity)."""
    rounded = float(f"{value:.15g}")
    return repr(rounded if math.isfinite(rounded) else value)


def _varied_formatter(values: Sequence[Any]):
    """How to write one varied value's column: :func:`user_float` for its floats when that keeps the study's
    distinct values distinct (so every written value names exactly one value of the study), else ``repr``."""
    floats = [v for v in values if isinstance(v, float)]
    short = user_float if len({user_float(v) for v in floats}) == len(set(floats)) else repr

    def write(value: Any) -> Any:
        if isinstance(value, float):
            return short(value)
        if isinstance(value, (list, dict)):
            return json.dumps(_shorten(value, short))
        return _cell(value)

    return write


def _shorten(value: Any, short) -> Any:
    if isinstance(value, float):
        return float(short(value)) if math.isfinite(value) else value
    if isinstance(value, list):
        return [_shorten(v, short) for v in value]
    if isinstance(value, dict):
        return {k: _shorten(v, short) for k, v in value.items()}
    return value


def _cell(value: Any) -> Any:
    """A result value: exact (``repr`` of floats reads back the same float), empty for NULL."""
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return value


def export_rows(meta: Mapping[str, Any], rows: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """The CSV header and rows (cells as written) of a study's ``meta`` and stored rows (see the module doc)."""
    labels = {p["path"]: p["label"] for p in (meta.get("study") or {}).get("parameters", [])}
    paths = list(labels)
    design: list[str] = []
    for row in rows:
        paths.extend(k for k in row["params"] if k not in paths)
        design.extend(k for k in (row.get("design") or {}) if k not in design)
    formatters = {p: _varied_formatter([r["params"].get(p) for r in rows]) for p in paths}
    header = ["id", *[labels.get(p, p) for p in paths], *_LEADING,
              *[f"eigenvalues[{i}]" for i in range(_N_EIGENVALUES)], *_QUALITY, *design, *_TRAILING]
    out = []
    for row in rows:
        error = (row.get("error") or "").strip().splitlines()
        values = {**row, "error": error[-1] if error else None}
        eig = list(row.get("eigenvalues") or [])
        eig += [None] * (_N_EIGENVALUES - len(eig))
        out.append([row["id"], *[formatters[p](row["params"].get(p)) if p in row["params"] else "" for p in paths],
                    *[_cell(values.get(c)) for c in _LEADING], *[_cell(v) for v in eig[:_N_EIGENVALUES]],
                    *[_cell(values.get(c)) for c in _QUALITY],
                    *[_cell((row.get("design") or {}).get(k)) for k in design],
                    *[_cell(values.get(c)) for c in _TRAILING]])
    return header, out


def _check_target(target: Path) -> None:
    """``--out`` may name a new file in an existing folder or replace a regular file, nothing else."""
    try:
        info = os.lstat(target)
    except FileNotFoundError:
        info = None
    except OSError as exc:
        raise BatchError(f"{target}: cannot use it as the CSV file: {exc.strerror}") from None
    if info is not None:
        if stat.S_ISLNK(info.st_mode):
            raise BatchError(f"{target}: is a symbolic link; export replaces only a regular file (give the path of "
                             "the file itself, or another name)")
        if not stat.S_ISREG(info.st_mode):
            kind = ("a directory" if stat.S_ISDIR(info.st_mode) else "a FIFO" if stat.S_ISFIFO(info.st_mode)
                    else "a device" if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode)
                    else "a socket" if stat.S_ISSOCK(info.st_mode) else "not a regular file")
            raise BatchError(f"{target}: is {kind}; export replaces only a regular file (give a file name)")
    parent = target.parent
    if not parent.is_dir():
        raise BatchError(f"{target}: the folder {parent} does not exist (or is not a folder)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise BatchError(f"{target}: the folder {parent} is not writable")


def export_csv(db_or_dir: str | os.PathLike, out: str | os.PathLike | None = None) -> Path | None:
    """Write the cases of a results database as CSV (columns: see the module doc), atomically (a temporary file
    renamed over ``out``). ``out`` default: ``study.csv`` next to the database; ``"-"``: stdout (returns None).
    Raises :class:`graspopt.study_store.BatchError` when ``out`` is not a new or regular file in a writable folder
    or the database is missing or unreadable."""
    database = database_path(db_or_dir)
    target = None if out is not None and str(out) == "-" else (
        database.with_suffix(".csv") if out is None else Path(out))
    if target is not None:
        _check_target(target)
    with ResultStore(database, readonly=True) as store:
        meta, rows = store.meta(), store.rows()
    try:
        header, records = export_rows(meta, rows)
    except (KeyError, TypeError, AttributeError) as exc:  # the file's own data, not graspopt's
        raise unreadable(database, f"the stored study does not have the expected form ({type(exc).__name__}: "
                                   f"{exc})") from None
    if target is None:
        writer = csv.writer(sys.stdout, lineterminator="\n")
        writer.writerow(header)
        writer.writerows(records)
        return None
    try:
        with atomic_open(target, "w") as handle:
            writer = csv.writer(handle, lineterminator="\n")
            writer.writerow(header)
            writer.writerows(records)
    except OSError as exc:
        raise BatchError(f"{target}: cannot write the CSV file: {exc.strerror or exc}") from None
    return target


def _varied(plan: StudyPlan) -> list:
    """The study's parameters with at least two distinct values, in file order."""
    return [p for p in plan.study.parameters if len({json.dumps(_canonical_value(v)) for v in p.values}) >= 2]


def _numeric(parameter) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in parameter.values)


@dataclass(frozen=True)
class SweepGrid:
    """A two-parameter grid study's best ``lambda_min`` per cell, what :func:`graspopt.plot.plot_sweep_grid` draws.

    Attributes:
        x_label, x_path, y_label, y_path: the two varied parameters (first and second in the file).
        x, y: their distinct values, ascending.
        values: mode -> ``len(y)`` rows of ``len(x)`` values: the largest min eigenvalue (N/m) of the successful
            cases at ``(x[j], y[i])``, NaN where none succeeded.
    """

    x_label: str
    x_path: str
    y_label: str
    y_path: str
    x: tuple[float, ...]
    y: tuple[float, ...]
    values: dict[str, tuple[tuple[float, ...], ...]]


def sweep_grid(plan: StudyPlan, rows: Sequence[Mapping[str, Any]]) -> SweepGrid | None:
    """The :class:`SweepGrid` of a ``combine = "grid"`` study with exactly two varied parameters, both numeric,
    from the stored rows of the plan's cases; None for any other study (see :func:`sweep_series`)."""
    varied = _varied(plan)
    if plan.study.combine != "grid" or len(varied) != 2 or not all(_numeric(p) for p in varied):
        return None
    px, py = varied
    ids = {c.id for c in plan.cases}
    xs = tuple(sorted({float(v) for v in px.values}))
    ys = tuple(sorted({float(v) for v in py.values}))
    best: dict[tuple[str, float, float], float] = {}
    for r in rows:
        if r["id"] not in ids or not r.get("success") or r.get("min_eigenvalue") is None:
            continue
        key = (r["mode"], float(r["params"][px.path]), float(r["params"][py.path]))
        best[key] = max(best.get(key, -math.inf), float(r["min_eigenvalue"]))
    values = {mode: tuple(tuple(best.get((mode, x, y), math.nan) for x in xs) for y in ys)
              for mode in plan.study.modes}
    return SweepGrid(px.label, px.path, py.label, py.path, xs, ys, values)


def sweep_series(plan: StudyPlan, rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, tuple[list, ...]]]:
    """Per swept parameter (label) with numeric values, per mode: ``(x, best, lo, hi)`` lists over the parameter's
    values, from the stored rows of the plan's cases. At each x: ``best`` = the largest min eigenvalue (N/m) of the
    successful cases there (over the other parameters' values), ``lo``/``hi`` = the lowest/highest min eigenvalue
    reached by a successful start of any of those cases. NaN where no case at x succeeded.

    The series of a one-parameter (or ``zip``) study; in a grid over several parameters ``lo``/``hi`` span the
    other parameters' values too, so two-parameter grids are drawn from :func:`sweep_grid` instead."""
    ids = {c.id for c in plan.cases}
    rows = [r for r in rows if r["id"] in ids]
    series: dict[str, dict[str, tuple[list, ...]]] = {}
    for p in _varied(plan):
        if not _numeric(p):
            continue
        per_mode: dict[str, tuple[list, ...]] = {}
        for mode in plan.study.modes:
            xs, best, lo, hi = [], [], [], []
            for x in sorted({float(v) for v in p.values}):
                at = [r for r in rows if r["mode"] == mode and r["params"].get(p.path) is not None
                      and float(r["params"][p.path]) == x]
                ok = [r for r in at if r.get("success") and r.get("min_eigenvalue") is not None]
                xs.append(x)
                best.append(max((r["min_eigenvalue"] for r in ok), default=math.nan))
                lows = [r["starts_min"] for r in ok if r.get("starts_min") is not None]
                highs = [r["starts_max"] for r in ok if r.get("starts_max") is not None]
                lo.append(min(lows, default=best[-1]))
                hi.append(max(highs, default=best[-1]))
            per_mode[mode] = (xs, best, lo, hi)
        series[p.label] = per_mode
    return series
