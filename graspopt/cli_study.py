"""The study commands of the command line: ``graspopt batch FILE`` and ``graspopt export DB_OR_DIR``.

Face layer: parses, calls :func:`graspopt.study_runner.run_study` / :func:`graspopt.study_export.export_csv`,
prints, and asks :mod:`graspopt.plot` for the study's figures (:func:`write_sweep_figures`). :mod:`graspopt.cli`
registers these commands (:func:`register`); nothing here is registered at import time. See docs/batch.md.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .conventions import Status
from .keypaths import parse_path
from .problem_file import ProblemFileError
from .results_io import OutDirError, check_out_dir, results_dir, save_figure_atomic
from .study import MAX_CASES, StudyPlan, load_study
from .study_export import export_csv, sweep_grid, sweep_series
from .study_runner import run_study
from .study_store import DATABASE_NAME, BatchError, ResultStore

__all__ = ["register", "write_sweep_figures"]

_UNITS = {"friction": "-", "semi_axes": "m", "radius": "m", "half_size": "m", "corner_radius": "m", "exponent": "-",
          "force": "N", "point": "m", "moment": "N m", "stiffness": "N/m", "location": "shape parameter",
          "stiffness_angle": "rad", "angle": "rad", "position": "m", "object_curvature": "1/m",
          "tip_curvature": "1/m", "tip_radius": "m", "min_normal_force": "N", "max_normal_force": "N",
          "stiffness_budget": "N/m", "force_budget": "N", "sliding_margin": "N/m", "min_contact_distance": "m",
          "characteristic_length": "m", "multistart": "-", "seed": "-", "tol": "-", "max_iter": "-"}


def _axis_label(label: str, path: str) -> str:
    names = [t for t in parse_path(path) if isinstance(t, str)]
    for name in reversed(names):
        if name in _UNITS:
            return f"{label} ({_UNITS[name]})"
    return label


def _file_stem(label: str) -> str:
    stem = "".join(c if c.isalnum() or c in "._-" else "_" for c in label).strip("_.")
    return stem or "parameter"


def write_sweep_figures(plan: StudyPlan, rows: Sequence[Mapping[str, Any]], directory: str | Path) -> list[Path]:
    """The study's figures in ``directory``, drawn from its stored rows and written atomically; returns the files.

    - a grid over exactly two numeric parameters (:func:`graspopt.study_export.sweep_grid`):
      ``sweep_grid_<x>_<y>.png``, a heat map per mode, and ``sweep_lines_<x>_<y>.png``, lambda_min against x with
      one line per value of y (:func:`graspopt.plot.plot_sweep_grid`);
    - otherwise ``sweep_<parameter>.png`` for every numeric swept parameter with a successful case
      (:func:`graspopt.study_export.sweep_series`, :func:`graspopt.plot.plot_sweep`; modes without data left out);
    - ``quality_scatter.png``: lambda_min against Q1 over the cases (:func:`graspopt.plot.plot_quality_scatter`)
      when some case has both.
    """
    from . import plot
    from .plot_charts import quality_class

    ids = {c.id for c in plan.cases}
    rows = [r for r in rows if r["id"] in ids]
    figures: list[tuple[Any, str]] = []
    grid = sweep_grid(plan, rows)
    if grid is not None:
        values = {m: v for m, v in grid.values.items() if any(math.isfinite(x) for line in v for x in line)}
        if values:
            labels = {"xlabel": _axis_label(grid.x_label, grid.x_path),
                      "ylabel": _axis_label(grid.y_label, grid.y_path)}
            stem = f"{_file_stem(grid.x_label)}_{_file_stem(grid.y_label)}"
            figures.append((plot.plot_sweep_grid(grid.x, grid.y, values, kind="heatmap", **labels),
                            f"sweep_grid_{stem}.png"))
            figures.append((plot.plot_sweep_grid(grid.x, grid.y, values, kind="lines", **labels),
                            f"sweep_lines_{stem}.png"))
    else:
        by_label = {p.label: p for p in plan.study.parameters}
        for label, series in sweep_series(plan, rows).items():
            series = {m: s for m, s in series.items() if not all(math.isnan(b) for b in s[1])}
            if series:
                figures.append((plot.plot_sweep(None, series, xlabel=_axis_label(label, by_label[label].path)),
                                f"sweep_{_file_stem(label)}.png"))
    if any(quality_class(r) is not None and r.get("epsilon_l1") is not None for r in rows):
        figures.append((plot.plot_quality_scatter(rows), "quality_scatter.png"))
    files = []
    for fig, name in figures:  # Figures built without pyplot: nothing to close
        files.append(save_figure_atomic(fig, Path(directory) / name))
    return files


# ------------------------------------------------------------------------------------------------- arguments

def _configure_batch(parser, *, positive_int: Callable[[str], int]) -> None:
    parser.add_argument("file", metavar="FILE", help="problem file (TOML) with a [study] table (docs/batch.md)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, metavar="N",
                       help="local worker processes (default: all cores)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:8786)")
    where.add_argument("--dask-local", type=positive_int, metavar="N",
                       help="start a Dask LocalCluster of N single-threaded worker processes for the run")
    parser.add_argument("--chunk-size", type=positive_int, metavar="N", help="cases per task (default: automatic)")
    parser.add_argument("--retry-failed", action="store_true", help="re-run the cases stored as failed")
    parser.add_argument("--fresh", action="store_true",
                        help="move the folder's study.sqlite aside (kept as study.sqlite.broken-<time>) and start "
                             "the study afresh: for a damaged database or one of another problem")
    parser.add_argument("--no-plots", action="store_true", help="do not draw the sweep_<parameter>.png figures")
    parser.add_argument("--dry-run", action="store_true", help="plan and count the cases, run nothing")
    parser.add_argument("--max-cases", type=positive_int, metavar="N", default=MAX_CASES,
                        help=f"largest [study] plan accepted (default {MAX_CASES})")
    helps = {"out": "the study's folder (default: results/<study name>)",
             "multistart": "starts per case (overrides [study] multistart)",
             "seed": "multi-start seed of every case ([solver] seed)"}
    for action in parser._actions:
        if action.dest in helps:
            action.help = helps[action.dest]


def _configure_export(parser) -> None:
    parser.add_argument("database", metavar="DB_OR_DIR", help="study.sqlite or the study's folder")
    for action in parser._actions:  # the registry's common --out is a folder; here it is the CSV file
        if action.dest == "out":
            action.metavar, action.type = "CSV", str
            action.help = ("CSV file (default: study.csv next to the database; '-': stdout); an existing one is "
                           "replaced only if it is a regular file")


# ------------------------------------------------------------------------------------------------- output

def _say(args, text: str, *, err: bool = False) -> None:
    if not getattr(args, "quiet", False) and not (getattr(args, "json", False) and not err):
        print(text, file=sys.stderr if err else sys.stdout)


def _emit(args, data: Mapping[str, Any]) -> None:
    if getattr(args, "json", False):
        from .results_io import json_ready

        print(json.dumps(json_ready(dict(data)), indent=2, allow_nan=False))


def _fail(args, command: str, exc: BatchError) -> int:
    print(f"graspopt: error: {exc}", file=sys.stderr)
    _emit(args, {"ok": False, "command": command, "error": str(exc)})
    return exc.exit_status


# ------------------------------------------------------------------------------------------------- commands

def _dry_run(args, plan: StudyPlan, directory: Path) -> int:
    stored: dict[str, str] = {}
    if (directory / DATABASE_NAME).exists():
        with ResultStore(directory / DATABASE_NAME, readonly=True) as store:
            stored = store.statuses()
    n_stored = sum(c.id in stored for c in plan.cases)
    n_failed = sum(stored.get(c.id) == Status.FAILED for c in plan.cases)
    _say(args, f"study {plan.study.name}: {len(plan.cases)} cases ({len(plan.study.parameters)} parameters, "
               f"{plan.study.combine}, modes {', '.join(plan.study.modes)}); {n_stored} stored in "
               f"{directory / DATABASE_NAME} ({n_failed} failed)")
    _emit(args, {"ok": True, "command": "batch", "dry_run": True, "study": plan.study.name,
                 "cases": [c.to_dict() for c in plan.cases], "stored": n_stored, "failed": n_failed})
    return 0


def _run_batch(args) -> int:
    overrides = dict(getattr(args, "overrides", None) or [])
    if getattr(args, "seed", None) is not None:
        overrides["solver.seed"] = args.seed
    try:
        plan = load_study(args.file, overrides=overrides or None, multistart=getattr(args, "multistart", None),
                          max_cases=args.max_cases)
    except ProblemFileError as exc:
        print(f"graspopt: error: {exc}", file=sys.stderr)
        _emit(args, {"ok": False, "command": "batch", **exc.to_dict()})
        return 2
    directory = results_dir(plan.study.name, args.out)
    try:
        if not args.dry_run:  # as solve's --out: refused before any case runs, exit 2 naming the path
            check_out_dir(directory)
    except OutDirError as exc:
        return _fail(args, "batch", BatchError(str(exc)))
    try:
        if args.dry_run:
            return _dry_run(args, plan, directory)
        summary = run_study(plan, out=directory, workers=args.workers, scheduler=args.scheduler,
                            dask_local=args.dask_local, retry_failed=args.retry_failed, fresh=args.fresh,
                            chunk_size=args.chunk_size, quiet=args.quiet or args.json)
    except BatchError as exc:
        return _fail(args, "batch", exc)
    s = summary
    if s.moved_aside is not None:
        _say(args, f"graspopt: the previous database was moved to {s.moved_aside}", err=True)
    figures: list[Path] = []
    if not args.no_plots and not s.interrupted:
        try:
            # read-write (this run just wrote the folder): the last connection to close removes the journal files
            # (study.sqlite-wal, -shm), which a read-only one leaves behind
            with ResultStore(s.database) as store:
                rows = store.rows()
            figures = write_sweep_figures(plan, rows, directory)
        except (BatchError, OSError, ValueError) as exc:  # the stored results matter more than a figure
            s.warnings.append(f"sweep figures not drawn: {type(exc).__name__}: {exc}")
    for text in s.warnings:
        _say(args, f"graspopt: warning: {text}", err=True)
    if s.interrupted:
        _say(args, f"interrupted: {s.stored} cases stored by this run are kept in {s.database}; run the same "
                   "command again to resume", err=True)
    _say(args, f"study {s.study}: {s.planned} cases; {s.skipped} already stored, {s.stored} run now "
               f"({s.succeeded} succeeded, {s.unsuccessful} unsuccessful, {s.failed} failed) in {s.elapsed:.1f} s "
               f"({s.rate:.1f} cases/s, {s.backend or 'nothing to run'})")
    if s.failed_total:
        _say(args, f"{s.failed_total} cases are failed (see the error column); re-run them with --retry-failed")
    _say(args, f"results: {s.database}" + (f"; figures: {', '.join(f.name for f in figures)}" if figures else ""))
    _emit(args, {"ok": s.exit_status == 0, "command": "batch", **s.to_dict(), "figures": [str(f) for f in figures]})
    return s.exit_status


def _run_export(args) -> int:
    try:
        target = export_csv(args.database, args.out)
    except BatchError as exc:
        return _fail(args, "export", exc)
    if target is not None:
        _say(args, f"wrote {target}")
    _emit(args, {"ok": True, "command": "export", "out": None if target is None else str(target)})
    return 0


_BATCH_HELP = "run a batch study (the [study] table of a problem file), resumable"
_BATCH_DESCRIPTION = (
    "Run every case of the [study] table of a problem file on a local process pool (default: all cores) or a Dask "
    "cluster. Results go to results/<study>/study.sqlite (or --out DIR); re-running resumes (stored cases are "
    "skipped). Exit 0 when every case finished, 1 when some failed, 2 on invalid input or an unreadable database, "
    "130 when interrupted.")
_BATCH_EXAMPLES = """
    graspopt batch problems/study-flagship.toml
    graspopt batch problems/study-flagship.toml --workers 2 --out /tmp/weights
    graspopt batch problems/study-flagship.toml --dask-local 4
    graspopt batch problems/study-flagship.toml --scheduler tcp://10.0.0.5:8786 --retry-failed
"""
_EXPORT_HELP = "export the cases of a batch study's database as CSV"
_EXPORT_EXAMPLES = "graspopt export results/flagship-weight-tip --out weights.csv"


def register(register_command: Callable[..., Any], *, positive_int: Callable[[str], int]) -> None:
    """Register ``batch`` and ``export`` with the command line's ``register_command`` (called by
    :mod:`graspopt.cli`); ``positive_int`` is its argparse type for counts."""
    register_command("batch", help=_BATCH_HELP, run=_run_batch,
                     configure=lambda parser: _configure_batch(parser, positive_int=positive_int),
                     description=_BATCH_DESCRIPTION, examples=_BATCH_EXAMPLES)
    register_command("export", help=_EXPORT_HELP, run=_run_export, configure=_configure_export,
                     problem_options=False, description=_EXPORT_HELP, examples=_EXPORT_EXAMPLES)
