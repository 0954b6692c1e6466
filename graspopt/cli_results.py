"""The commands of the command line that read a problem or a result: ``analyze``, ``compare``, ``certify`` and
``plot`` (registered by :mod:`graspopt.cli` through :func:`register`).
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from . import cli_study
from .cli_base import (
    EXIT_FAILURE,
    EXIT_INPUT,
    EXIT_NOT_STABLE,
    EXIT_OK,
    CommandError,
    _add_figure_options,
    _certify,
    _figures,
    _input_dir,
    _is_result_path,
    _read_json_file,
    _rel,
    _result_from_data,
    _stdout_to_stderr,
    _write_certificate,
    _write_problem_toml,
    check_out_dir,
    emit,
    info,
    load_input_args,
    load_problem_args,
    read_result,
    register_command,
)
from .cli_text import (
    _analysis_figures,
    _certificate_line,
    _comparison_figures,
    _report_dict,
    _report_md,
    _report_text,
    _result_figures,
    certificate_document,
)
from .model import GraspInputError
from .problem_file import (
    ProblemFileError,
    problem_to_dict,
)
from .results_io import (
    SCHEMA_VERSION,
    results_dir,
    run_metadata,
    write_json_atomic,
    write_text_atomic,
)

# ---------------------------------------------------------------------------------------------------- certify

def _configure_certify(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="RESULT.json", type=Path,
                        help="a result.json written by graspopt solve (or a problem file: its initial locations)")


def _run_certify(args) -> int:
    if _is_result_path(args.file):
        result = read_result(args.file)
        subject, name, source = result, result.problem.name, str(args.file)
        directory = args.out if args.out is not None else Path(args.file).parent
    else:
        pf = load_problem_args(args)
        result, subject, name, source = None, pf.problem, pf.problem.name, pf.source
        directory = results_dir(pf.problem, args.out)
    check_out_dir(directory)
    certificate = _certify(subject)
    if result is None:
        metadata = run_metadata(command="certify", source=source)
        files = [write_json_atomic(directory / "certificate.json",
                                   certificate_document(certificate, metadata=metadata))]
    else:
        files = _write_certificate(directory, certificate, result, source)
    info(args, f"{name}: {_certificate_line(certificate)}")
    info(args, f"files in {_rel(directory)}/: " + ", ".join(f.name for f in files))
    emit(args, {"ok": bool(certificate.success), "command": "certify", "name": name,
                "status": certificate.status, "min_eigenvalue": certificate.min_eigenvalue,
                "nlp_value": certificate.nlp_value, "gap": certificate.gap, "out": str(directory),
                "files": [str(f) for f in files]})
    return EXIT_OK if certificate.success else EXIT_FAILURE


# ---------------------------------------------------------------------------------------------------- analyze


def _configure_analyze(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE",
                        help="problem file (TOML, docs/problem_files.md) or a result.json of graspopt solve (its "
                             "optimized design, every value fixed)")
    parser.add_argument("--no-plot", action="store_true", help="do not draw figures")
    _add_figure_options(parser)


def _run_report_command(args, *, command: str, module: str, what: str, stem: str, title: str,
                        call: Callable[[Any, Any], Any],
                        figures: Callable[[Any, Any, Any, Any], list[tuple[str, Callable[[], Any]]]]) -> int:
    """Shared body of analyze/compare: ``call(module, problem) -> report`` with ``to_dict``/``to_text``; writes
    ``<stem>.json``, ``<stem>.md``, ``<stem>_problem.toml`` and ``figures(plot, module, report, problem)``. The
    input is a problem file or a result.json (its design fixed; the files then go next to it by default)."""
    pf, _ = load_input_args(args)
    mod = importlib.import_module(module)
    problem = pf.problem
    directory = _input_dir(args, problem)
    check_out_dir(directory)
    try:
        with _stdout_to_stderr():
            report = call(mod, problem)
    except GraspInputError as exc:
        raise CommandError(f"{pf.source}: cannot {command}: {exc}", EXIT_INPUT) from None
    metadata = run_metadata(command=command, source=pf.source, seed=problem.solver.seed,
                            multistart=problem.solver.multistart)
    text = _report_text(report)
    files = [write_json_atomic(directory / f"{stem}.json",
                               {"schema_version": SCHEMA_VERSION, stem: _report_dict(report),
                                "problem": problem_to_dict(problem), "metadata": metadata, "study": pf.study})]
    toml_path = _write_problem_toml(directory, pf, args, name=f"{stem}_problem.toml")
    if toml_path is not None:
        files.append(toml_path)
    if not args.no_plot:
        files += _figures(args, directory, args.format, lambda plot: figures(plot, mod, report, problem),
                          prefix=f"{stem}_")
    md = directory / f"{stem}.md"
    files.append(md)
    write_text_atomic(md, _report_md(title, pf, f"```\n{text}\n```", files, metadata))
    info(args, text)
    info(args, "")
    info(args, f"files in {_rel(directory)}/: " + ", ".join(f.name for f in files))
    not_stable = command == "analyze" and getattr(report, "stable", None) is False
    summary = {"ok": not not_stable, "command": command, "name": problem.name, "out": str(directory),
               "files": [str(f) for f in files], stem: _report_dict(report)}
    emit(args, summary)
    return EXIT_NOT_STABLE if not_stable else EXIT_OK


def _run_analyze(args) -> int:
    return _run_report_command(
        args, command="analyze", module="graspopt.analysis", what="the analysis (graspopt analyze)",
        stem="analysis", title="Analysis", call=lambda mod, problem: mod.analyze(problem),
        figures=_analysis_figures)


def _configure_compare(parser: argparse.ArgumentParser) -> None:
    _configure_analyze(parser)
    parser.add_argument("--robust", action="store_true",
                        help="compare the nominal and the robust optimum under the problem's [robust] tolerances "
                             "(writes robust.json, robust.md, robust_distributions.png)")


def _run_compare(args) -> int:
    if getattr(args, "robust", False):
        return _run_report_command(
            args, command="compare", module="graspopt.compare", what="the comparison (graspopt compare)",
            stem="robust", title="Robust design",
            call=lambda mod, problem: mod.compare_robust(problem, multistart=problem.solver.multistart,
                                                         seed=problem.solver.seed),
            figures=lambda plot, mod, report, problem: [("distributions", lambda: __import__(
                "graspopt.robust_plots", fromlist=["x"]).plot_robust_distributions(report))])
    return _run_report_command(
        args, command="compare", module="graspopt.compare", what="the comparison (graspopt compare)",
        stem="compare", title="Comparison",
        call=lambda mod, problem: mod.compare(problem, multistart=problem.solver.multistart,
                                              seed=problem.solver.seed),
        figures=_comparison_figures)


# ---------------------------------------------------------------------------------------------------- plot

def _configure_plot(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("result", metavar="FILE", type=Path,
                        help="a result.json (graspopt solve), analysis.json (graspopt analyze), compare.json "
                             "(graspopt compare) or a study folder (graspopt batch: its sweep figures, PNG)")
    _add_figure_options(parser)


def _comparison_from_data(path: Path, data: dict[str, Any]):
    """A :class:`graspopt.compare.Comparison` rebuilt from compare.json: the stored optimized designs, evaluated
    again under both contact models (closed forms, no solve)."""
    compare = importlib.import_module("graspopt.compare")
    from .result import problem_from_dict

    body = data["compare"]
    try:
        problem = problem_from_dict(body["problem"])
        designs = {}
        for name, d in body["designs"].items():
            result = _result_from_data(path, d["result"])
            evaluations, loss = compare.evaluate_design_modes(list(result.contacts), problem.load,
                                                              body["characteristic_length"]) \
                if result.contacts else ({}, None)
            if not evaluations:
                continue
            designs[name] = compare.DesignComparison(
                design=d["design"], modes=tuple(d["modes"]), result=result, evaluations=evaluations,
                friction_loss=loss, active_sliding_margins=tuple(d.get("active_sliding_margins", ())))
    except (KeyError, TypeError, ValueError, ProblemFileError) as exc:
        raise CommandError(f"{path}: not a readable compare.json: {type(exc).__name__}: {exc}", EXIT_INPUT) from None
    if not designs:
        raise CommandError(f"{path}: no design of the comparison has contacts to draw")
    return compare.Comparison(problem=problem, designs=designs,
                              characteristic_length=float(body["characteristic_length"]),
                              notes=tuple(body.get("notes", ())))


def _plot_sources(path: Path, data: Any) -> tuple[str, Callable[[Any], list[tuple[str, Callable[[], Any]]]]]:
    """(file prefix, figure list) for a result.json, analysis.json or compare.json."""
    if isinstance(data, dict) and "analysis" in data and "problem" in data:
        analysis = importlib.import_module("graspopt.analysis")
        from .result import problem_from_dict

        try:
            problem = problem_from_dict(data["problem"])
        except (KeyError, TypeError, ValueError, ProblemFileError) as exc:
            raise CommandError(f"{path}: not a readable analysis.json: {type(exc).__name__}: {exc}",
                               EXIT_INPUT) from None
        with _stdout_to_stderr():
            report = analysis.analyze(problem)  # deterministic (seeded): the report the file was written from
        return "analysis_", lambda kit: _analysis_figures(kit, analysis, report, problem)
    if isinstance(data, dict) and "compare" in data:
        comparison = _comparison_from_data(path, data)
        return "compare_", lambda kit: _comparison_figures(kit, None, comparison, comparison.problem)
    result = _result_from_data(path, data)
    if not result.contacts:
        raise CommandError(f"{path}: the result has no contacts to draw (status {result.status})")
    return "", lambda kit: _result_figures(kit, result)


def _study_figures(args, folder: Path, directory: Path) -> list[Path]:
    """The figures of a study folder (:func:`graspopt.cli_study.write_sweep_figures`), from its results database:
    the plan is rebuilt from the problem and the ``[study]`` table the database records."""
    batch = importlib.import_module("graspopt.batch")
    from .study import plan_study

    database = folder / batch.DATABASE_NAME
    if not database.is_file():
        raise CommandError(f"{folder}: a folder without a study's results database ({batch.DATABASE_NAME})",
                           EXIT_INPUT)
    try:
        with batch.ResultStore(database, readonly=True) as store:
            meta, rows = store.meta(), store.rows()
        plan = plan_study(meta["problem"], source=meta.get("source"), study=meta["study"]["spec"])
    except (KeyError, TypeError, ValueError, OSError) as exc:
        raise CommandError(f"{database}: cannot read the study: {type(exc).__name__}: {exc}", EXIT_INPUT) from None
    check_out_dir(directory)
    return cli_study.write_sweep_figures(plan, rows, directory)


def _run_plot(args) -> int:
    path = args.result
    directory = args.out if args.out is not None else (path if path.is_dir() else path.parent)
    if path.is_dir():
        files = _study_figures(args, path, directory)
        if not files:
            raise CommandError(f"{path}: the study has no numeric swept parameter with results to draw")
        info(args, f"files in {_rel(directory)}/: " + ", ".join(f.name for f in files))
        emit(args, {"ok": True, "command": "plot", "out": str(directory), "files": [str(f) for f in files]})
        return EXIT_OK
    prefix, make = _plot_sources(path, _read_json_file(path))
    files = _figures(args, directory, args.format, make, prefix=prefix)
    if not files:
        raise CommandError("no figure could be drawn")
    info(args, f"files in {_rel(directory)}/: " + ", ".join(f.name for f in files))
    emit(args, {"ok": True, "command": "plot", "out": str(directory), "files": [str(f) for f in files]})
    return EXIT_OK



def register() -> None:
    """Register ``analyze``, ``compare``, ``certify`` and ``plot``."""
    register_command(
        "analyze", help="stability analysis of a grasp (a problem's initial values, or a result's optimum)",
        run=_run_analyze, configure=_configure_analyze,
        description="Analyze a grasp: G, H, eigenvalues, effects of the contact condition, curvatures, stiffness and "
                    "force (paper Section III), sensitivities and the error budget. FILE is a problem file (analyzed "
                    "at its initial or fixed values) or a result.json (its optimized design). Writes analysis.json, "
                    "analysis_problem.toml, analysis.md and figures (next to a result.json, else results/<name>/).",
        examples="""
            graspopt analyze problems/block.toml
            graspopt analyze results/flagship/result.json
            graspopt analyze problems/paper_two_fingers.toml --json
        """)
    register_command(
        "compare", help="compare rolling and sliding versions of a problem", run=_run_compare,
        configure=_configure_compare,
        description="Optimize the problem with every finger rolling, every finger sliding and with its own modes, and"
                    " evaluate each design under the other contact model (paper Section III.A, eq. (24)). FILE is a "
                    "problem file or a result.json (its design fixed). Writes compare.json, compare_problem.toml, "
                    "compare.md and compare_designs.png.",
        examples="""
            graspopt compare problems/flagship.toml
            graspopt compare problems/robust_top_heavy.toml --robust
            graspopt compare results/flagship/result.json
        """)
    register_command(
        "certify", help="SDP certificate of a result: the global optimum at its contact locations, and the gap",
        run=_run_certify, configure=_configure_certify,
        description="Solve the semidefinite program of stiffnesses and forces at the result's fixed contact locations"
                    " and stiffness angles (docs/optimizer.md) and report its value t* and the relative gap to the "
                    "NLP's min eigenvalue. Writes certificate.json and certificate.md next to the result (or --out). "
                    "Exit 0 when the SDP was solved, 1 when not.",
        examples="""
            graspopt certify results/flagship/result.json
            graspopt certify results/flagship/result.json --json
        """)
    register_command(
        "plot", help="redraw the figures of a result.json, analysis.json, compare.json or a study folder",
        run=_run_plot, configure=_configure_plot, problem_options=False,
        description="Redraw the figures of a solve result, an analysis, a comparison (next to the file) or a batch "
                    "study (in its folder), or in --out.",
        examples="""
            graspopt plot results/flagship/result.json
            graspopt plot results/flagship/result.json --format pdf --out /tmp/figs
            graspopt plot results/flagship/analysis.json
            graspopt plot results/flagship/compare.json
        """)

