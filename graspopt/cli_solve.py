"""The ``check`` and ``solve`` commands of the command line (registered by :mod:`graspopt.cli` through
:func:`register`): validate a problem file; optimize it and write result.json, problem.toml, design.toml,
report.md and the figures (docs/problem_files.md).
"""


from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .cli_base import (
    _SIGNALLED,
    EXIT_FAILURE,
    EXIT_INPUT,
    EXIT_NOT_STABLE,
    EXIT_OK,
    CommandError,
    _add_figure_options,
    _certify,
    _configure_file,
    _figures,
    _positive_int,
    _rel,
    _stdout_to_stderr,
    _Terminated,
    _write_certificate,
    _write_design_toml,
    _write_problem_toml,
    check_out_dir,
    emit,
    info,
    load_problem_args,
    register_command,
)
from .cli_text import (
    _count_free,
    _problem_summary,
    _problem_text,
    _report_md,
    _result_figures,
    _result_quality,
    _solve_text,
    result_document,
)
from .model import GraspInputError
from .results_io import (
    results_dir,
    run_metadata,
    write_json_atomic,
    write_text_atomic,
)
from .study import MAX_CASES, load_study


def _configure_check(parser: argparse.ArgumentParser) -> None:
    _configure_file(parser)
    parser.add_argument("--max-cases", type=_positive_int, metavar="N", default=MAX_CASES,
                        help=f"largest [study] plan accepted (default {MAX_CASES})")


def _run_check(args) -> int:
    pf = load_problem_args(args)
    if pf.study is not None:  # exactly what `batch` validates
        overrides = dict(getattr(args, "overrides", None) or [])
        if getattr(args, "seed", None) is not None:
            overrides["solver.seed"] = args.seed
        load_study(Path(args.file), overrides=overrides or None, multistart=getattr(args, "multistart", None),
                   max_cases=getattr(args, "max_cases", MAX_CASES))
    info(args, f"{pf.source}: OK\n")
    info(args, _problem_text(pf))
    emit(args, {"ok": True, "command": "check", **_problem_summary(pf)})
    return EXIT_OK


# ---------------------------------------------------------------------------------------------------- solve

def _configure_solve(parser: argparse.ArgumentParser) -> None:
    _configure_file(parser)
    parser.add_argument("--no-plot", action="store_true", help="do not draw figures")
    parser.add_argument("--certify", action="store_true",
                        help="also run the SDP certificate at the optimum's locations and report its gap "
                             "(writes certificate.json and certificate.md)")
    parser.add_argument("--no-sdp-check", action="store_true",
                        help="skip the check of the optimum by the fixed-location SDP at its locations (run by "
                             "default: the summary and report.md say whether the SDP agrees)")
    _add_figure_options(parser)


def _stop_on_sigterm(bar):
    """A ``progress(done, total)`` that stops the solve after the start in which SIGTERM arrived (native code may
    have swallowed the handler's exception) and draws ``bar`` (when not None)."""

    def progress(done: int, total: int) -> None:
        if _SIGNALLED:
            raise _Terminated()
        if bar is not None:
            bar(done, total)

    return progress


class _StartsBar:
    """A tqdm bar over the starts of a solve (``progress(done, total)``; the total grows with adaptive starts)."""

    def __init__(self) -> None:
        self.bar = None

    @classmethod
    def for_args(cls, args) -> _StartsBar | None:
        """A bar on a terminal's stderr; None with --quiet, --json or when stderr is not a terminal."""
        if getattr(args, "quiet", False) or getattr(args, "json", False) or not sys.stderr.isatty():
            return None
        return cls()

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="start", file=sys.stderr, leave=False, dynamic_ncols=True)
        self.bar.total = total
        self.bar.n = done
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _run_solve(args) -> int:
    pf = load_problem_args(args)
    from . import solving

    problem = pf.problem
    directory = results_dir(problem, args.out)
    check_out_dir(directory)
    info(args, f"solving {problem.name} ({len(problem.fingers)} fingers, {_count_free(problem)} free variables, "
               f"{problem.solver.multistart} starts, seed {problem.solver.seed}) ...")
    bar = _StartsBar.for_args(args)
    try:
        with _stdout_to_stderr():
            result = solving.solve(problem, multistart=problem.solver.multistart, seed=problem.solver.seed,
                                   progress=_stop_on_sigterm(bar))
    except GraspInputError as exc:  # the problem file was valid, but the optimizer cannot take it
        raise CommandError(f"{pf.source}: cannot solve: {exc}", EXIT_INPUT) from None
    finally:
        if bar is not None:
            bar.close()
    if not args.no_sdp_check and result.robust is None:
        # how sure the search is: the fixed-location SDP (global over stiffnesses and forces) at the returned
        # locations agrees with the optimum or not (one SDP, ~0.1-0.3 s; the summary line and report.md say it)
        from .search import check_sdp

        with _stdout_to_stderr():
            result = check_sdp(result)
    metadata = run_metadata(command="solve", source=pf.source, seed=problem.solver.seed,
                            multistart=problem.solver.multistart)
    quality = _result_quality(result)
    files = [write_json_atomic(directory / "result.json",
                               result_document(result, metadata=metadata, quality=quality, study=pf.study))]
    for path in (_write_problem_toml(directory, pf, args), _write_design_toml(directory, result, args)):
        if path is not None:
            files.append(path)
    certificate = None
    if args.certify:
        certificate = _certify(result)
        files += _write_certificate(directory, certificate, result, pf.source)
    if not args.no_plot and result.contacts:
        files += _figures(args, directory, args.format, lambda plot: _result_figures(plot, result))
    report = directory / "report.md"
    files.append(report)
    body = _solve_text(result, markdown=True, quality=quality, certificate=certificate)
    write_text_atomic(report, _report_md("Solve", pf, body, files, metadata))
    info(args, "")
    info(args, _solve_text(result, quality=quality, certificate=certificate))
    info(args, "")
    info(args, f"files in {_rel(directory)}/: " + ", ".join(f.name for f in files))
    summary = {"ok": bool(result.success and result.stable), "command": "solve", "name": problem.name,
               "status": result.status, "success": bool(result.success), "stable": bool(result.stable),
               "min_eigenvalue": result.min_eigenvalue, "eigenvalues": result.eigenvalues,
               "out": str(directory), "files": [str(f) for f in files]}
    ms = result.multistart
    if ms is not None:
        summary["search"] = {"starts": ms.n_starts, "reached_best": ms.n_reached_best,
                             "local_optima": len(ms.local_optima), "sdp_value": ms.sdp_value,
                             "sdp_agrees": ms.sdp_agrees, "summary": ms.summary_line()}
    if certificate is not None:
        summary["certificate"] = {"status": certificate.status, "min_eigenvalue": certificate.min_eigenvalue,
                                  "gap": certificate.gap}
    emit(args, summary)
    if not result.success:
        return EXIT_FAILURE
    return EXIT_OK if result.stable else EXIT_NOT_STABLE



def register() -> None:
    """Register ``check`` and ``solve``."""
    register_command(
        "check", help="validate a problem file (writes nothing)", run=_run_check, configure=_configure_check,
        description="Read and validate a problem file; report every problem found (exit 2), or summarize it (exit 0).",
        examples="""
            graspopt check problems/flagship.toml
            graspopt check problems/flagship.toml --json
            graspopt check problems/flagship.toml --set constraints.stiffness_budget=3000
        """)
    register_command(
        "solve", help="optimize the free design variables (max min eigenvalue)", run=_run_solve,
        configure=_configure_solve,
        description="Maximize the smallest eigenvalue of the scaled grasp stiffness matrix D H D over the free "
                    "variables of a problem file. Writes result.json, problem.toml (the problem as solved), "
                    "design.toml (the optimized design, every value fixed), report.md and figures to results/<name>/ "
                    "(or --out); with --certify also certificate.json and certificate.md. Exit 0 when the solve "
                    "succeeded, 1 when not (the files are still written).",
        examples="""
            graspopt solve problems/flagship.toml
            graspopt solve problems/flagship.toml --multistart 50 --seed 3 --out /tmp/flagship
            graspopt solve problems/flagship.toml --certify --json --quiet
        """)
