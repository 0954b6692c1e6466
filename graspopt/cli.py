"""The ``graspopt`` command line (also ``python -m graspopt``).

Subcommands live in a registry (:data:`COMMANDS`); :func:`build_parser` turns it into an argparse parser. To add
one, write a ``run(args) -> int`` function and register it here (the study commands ``batch`` and ``export`` come
from :mod:`graspopt.cli_study`, registered at the end of this module)::

    from graspopt.cli import register_command

    def _configure(parser):                      # subcommand-specific arguments
        parser.add_argument("file", help="problem file (TOML) with a [study] table")

    def _run(args) -> int:                        # return the exit status
        ...
        return EXIT_OK

    register_command("batch", help="run a batch study", run=_run, configure=_configure,
                     examples="graspopt batch problems/flagship.toml --out results/study")

Common options (``--out``, ``--json``, ``--quiet``; ``--seed``, ``--multistart``, ``--set`` for commands that read a
problem file) are added by the registry, see :func:`register_command`. Helpers for commands: :func:`load_problem_args`
(reads the file, applies ``--set``/``--seed``/``--multistart``), :func:`emit`/:func:`info` (output honouring
``--json``/``--quiet``).

Exit status: 0 success; 1 the command ran but did not succeed (e.g. the solve failed: results are still written);
2 invalid input (a rejected problem file, bad arguments): nothing is written.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
import signal
import sys
import tomllib
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import cli_study, results_io
from .cli_text import (  # noqa: F401 - part of graspopt.cli's names
    _CONTACT_HEADERS,
    _analysis_figures,
    _certificate_line,
    _comparison_figures,
    _contact_rows,
    _count_free,
    _describe_problem,
    _FigureKit,
    _g,
    _problem_figures,
    _problem_summary,
    _problem_text,
    _quality_line,
    _report_dict,
    _report_figures,
    _report_md,
    _report_text,
    _result_figures,
    _result_quality,
    _solve_text,
    _table,
    _variable_text,
    certificate_document,
    result_document,
)
from .keypaths import KeyPathError, parse_path
from .model import GraspInputError
from .problem import SOLVER_METHODS
from .problem_file import (
    ProblemFile,
    ProblemFileError,
    load_problem_file,
    problem_file_from_dict,
    problem_to_dict,
    problem_to_toml,
    with_overrides,
)
from .results_io import (
    SCHEMA_VERSION,
    location_unit,
    read_json,
    results_dir,
    run_metadata,
    wrap_angle,
    write_json_atomic,
    write_text_atomic,
)
from .study import MAX_CASES, load_study

__all__ = [
    "main",
    "build_parser",
    "register_command",
    "Command",
    "COMMANDS",
    "CommandError",
    "load_problem_args",
    "emit",
    "info",
    "EXIT_OK",
    "EXIT_FAILURE",
    "EXIT_INPUT",
]

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_INPUT = 2
#: the command ran, but the grasp it reports (the optimum of solve, the grasp of analyze) is not stable
EXIT_NOT_STABLE = 3

PROG = "graspopt"


class CommandError(Exception):
    """A clean failure of a command: the message is printed (no traceback) and the command exits with ``status``."""

    def __init__(self, message: str, status: int = EXIT_FAILURE):
        super().__init__(message)
        self.status = status


# --------------------------------------------------------------------------------------------------- registry

@dataclass(frozen=True)
class Command:
    """A registered subcommand.

    Attributes:
        name: the subcommand (``graspopt NAME``).
        help: one line for ``graspopt --help``.
        run: ``run(args) -> exit status``.
        configure: adds the subcommand's own arguments to its parser, or None.
        description: the paragraph at the top of ``graspopt NAME --help`` (default: ``help``).
        examples: example command lines shown at the end of ``--help``.
        problem_options: add ``--seed``, ``--multistart`` and ``--set`` (commands that read a problem file).
    """

    name: str
    help: str
    run: Callable[[argparse.Namespace], int]
    configure: Callable[[argparse.ArgumentParser], None] | None = None
    description: str = ""
    examples: str = ""
    problem_options: bool = True


#: Registered subcommands, in the order shown by ``--help``.
COMMANDS: dict[str, Command] = {}


def register_command(name: str, *, help: str, run: Callable[[argparse.Namespace], int],
                     configure: Callable[[argparse.ArgumentParser], None] | None = None, description: str = "",
                     examples: str = "", problem_options: bool = True, replace: bool = False) -> Command:
    """Register subcommand ``name``. Every subcommand gets ``--out``, ``--json``, ``--quiet`` and ``--debug``;
    with ``problem_options`` also ``--seed``, ``--multistart`` and ``--set``. Re-registering a name needs
    ``replace=True``."""
    if name in COMMANDS and not replace:
        raise ValueError(f"command {name!r} is already registered")
    command = Command(name=name, help=help, run=run, configure=configure, description=description,
                      examples=examples, problem_options=problem_options)
    COMMANDS[name] = command
    return command


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _assignment(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE (e.g. constraints.stiffness_budget=3000), got {text!r}")
    try:
        parse_path(key)
    except KeyPathError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except RecursionError:
        raise argparse.ArgumentTypeError(f"{key}: the value is nested too deeply") from None
    except tomllib.TOMLDecodeError:
        parsed = value.strip()  # a bare word: a string (e.g. fingers[0].mode=sliding)
    return key, parsed


class _SolverKey(argparse.Action):
    """``--method X`` / ``--global``: a ``--set solver.KEY=VALUE`` override (so every command that reads
    overrides, batch included, honours it)."""

    def __init__(self, option_strings, dest, key, const=None, **kwargs):
        super().__init__(option_strings, dest, const=const, **kwargs)
        self.key = key

    def __call__(self, parser, namespace, values, option_string=None):
        items = list(getattr(namespace, self.dest, None) or [])
        items.append((self.key, self.const if self.const is not None else values))
        setattr(namespace, self.dest, items)


def _out_path(text: str) -> Path:
    if not text:
        raise argparse.ArgumentTypeError("expected a folder path, got ''")
    return Path(text)


def check_out_dir(directory: Path) -> None:
    """Refuse (exit 2, naming the path) an output folder that cannot be written, before anything is solved
    (:func:`graspopt.results_io.check_out_dir`)."""
    try:
        results_io.check_out_dir(directory)
    except results_io.OutDirError as exc:
        raise CommandError(str(exc), EXIT_INPUT) from None


class _Terminated(BaseException):
    """Raised by the SIGTERM handler so that temporary files are removed on the way out (exit 143)."""


_SIGNALLED: list[int] = []  # SIGTERM seen during the current command (CasADi may swallow the exception)


def _on_sigterm(signum, frame) -> None:
    """SIGTERM: raise :class:`_Terminated`, and keep raising it every 50 ms (SIGALRM) until it reaches
    :func:`main`: native code (CasADi calls) can swallow one exception raised inside it."""
    if signum == signal.SIGTERM:
        _SIGNALLED.append(signum)
        with contextlib.suppress(ValueError, OSError):
            signal.signal(signal.SIGALRM, _on_sigterm)
            signal.setitimer(signal.ITIMER_REAL, 0.05, 0.05)
    raise _Terminated()


def _stop_repeating() -> None:
    with contextlib.suppress(ValueError, OSError):
        signal.setitimer(signal.ITIMER_REAL, 0)


@contextlib.contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """Send whatever native code (IPOPT) prints on file descriptor 1 to stderr, so stdout stays clean (JSON)."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)  # native code writes to the descriptors themselves, whatever sys.stdout is
    except OSError:  # no stdout at all: nothing to protect
        yield
        return
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _common_parent(problem_options: bool) -> argparse.ArgumentParser:
    parent = argparse.ArgumentParser(add_help=False)
    group = parent.add_argument_group("output options")
    group.add_argument("--out", metavar="DIR", type=_out_path,
                       help="folder for the files written (default: results/<name>)")
    group.add_argument("--json", action="store_true",
                       help="print a machine-readable JSON summary on stdout (and nothing else)")
    group.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    group.add_argument("--debug", action="store_true", help="show a traceback on internal errors")
    if problem_options:
        group = parent.add_argument_group("problem options (override the file)")
        group.add_argument("--seed", type=_integer, metavar="N", help="multi-start seed ([solver] seed)")
        group.add_argument("--multistart", type=_positive_int, metavar="N",
                           help="number of starts ([solver] multistart)")
        group.add_argument("--method", dest="overrides", action=_SolverKey, key="solver.method",
                           choices=SOLVER_METHODS, help="solver method ([solver] method; default auto)")
        group.add_argument("--global", dest="overrides", action=_SolverKey, key="solver.strategy", nargs=0,
                           const="global", help="exhaustive budgeted search ([solver] strategy = \"global\")")
        group.add_argument("--set", dest="overrides", action="append", type=_assignment, default=[],
                           metavar="KEY=VALUE",
                           help="override a value of the file by its key path (TOML value), e.g. "
                                "--set constraints.stiffness_budget=3000 --set 'fingers[1].friction=0.3'; "
                                "repeatable")
    return parent


#: The examples of ``graspopt --help``: the workflow, each step reading the files of the one before.
_TOP_EXAMPLES = (
    ("graspopt check problems/flagship.toml", "validate a problem file"),
    ("graspopt solve problems/flagship.toml", "optimize it, write results/flagship/"),
    ("graspopt analyze results/flagship/result.json", "stability and error budget of the optimum"),
    ("graspopt certify results/flagship/result.json", "SDP certificate of the optimum, its gap"),
    ("graspopt compare results/flagship/design.toml", "the design rolling and sliding"),
    ("graspopt plot results/flagship/result.json", "redraw the figures of a result"),
    ("graspopt analyze problems/block.toml", "stability of a grasp as given"),
    ("graspopt COMMAND --help", "options of a command"),
)


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of every registered subcommand."""
    from .version import __version__

    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Stability analysis and optimization of planar grasps held by finger springs "
                    "(potential-energy method). Describe a problem in a TOML file (docs/problem_files.md), "
                    "run one command, find everything in results/<name>/.",
        epilog="examples:\n" + "".join(f"  {line:<46}  {what}\n" for line, what in _TOP_EXAMPLES)
               + "\nexit status: 0 success, 1 failure (solve not successful), 2 invalid input, "
               "3 NOT STABLE (solve's optimum or analyze's grasp is not a stable grasp)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for command in COMMANDS.values():
        epilog = ""
        if command.examples:
            lines = [line.strip() for line in command.examples.strip().splitlines() if line.strip()]
            epilog = "examples:\n" + "\n".join(f"  {line}" for line in lines)
        p = sub.add_parser(command.name, help=command.help, description=command.description or command.help,
                           epilog=epilog or None, formatter_class=argparse.RawDescriptionHelpFormatter,
                           parents=[_common_parent(command.problem_options)])
        if command.configure is not None:
            command.configure(p)
        p.set_defaults(_command=command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 1 failure, 2 invalid input, 3 not stable)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else EXIT_INPUT
    command: Command | None = getattr(args, "_command", None)
    if command is None:
        parser.print_help(sys.stderr)
        return EXIT_INPUT
    previous = None
    _SIGNALLED.clear()
    with contextlib.suppress(ValueError):  # not the main thread: no handler
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        try:
            status = int(command.run(args))
        finally:
            _stop_repeating()
        if _SIGNALLED:  # the command ended although a SIGTERM arrived (an exception swallowed on the way)
            raise _Terminated()
        return status
    except _Terminated:
        _error("terminated (SIGTERM); temporary files were removed")
        return 143
    except ProblemFileError as exc:
        if getattr(args, "json", False):
            print(json.dumps({"ok": False, "command": command.name, **exc.to_dict()}, indent=2))
        _error(f"{exc}\n(nothing was written)" if command.name in ("solve", "analyze", "compare", "certify")
               else str(exc))
        return EXIT_INPUT
    except CommandError as exc:
        if getattr(args, "json", False):
            print(json.dumps({"ok": False, "command": command.name, "error": str(exc)}, indent=2))
        _error(str(exc))
        return exc.status
    except KeyboardInterrupt:
        if _SIGNALLED:  # SIGTERM arrived inside IPOPT: CasADi turned it into an interrupted solve
            _error("terminated (SIGTERM); temporary files were removed")
            return 143
        _error("interrupted")
        return 130
    except BrokenPipeError:  # e.g. `graspopt solve ... | head`: the reader went away
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_FAILURE
    except Exception as exc:  # noqa: BLE001 - last resort: a message, not a traceback (unless --debug)
        if _SIGNALLED:  # native code turned the SIGTERM exception into its own error
            _error("terminated (SIGTERM); temporary files were removed")
            return 143
        if getattr(args, "debug", False):
            traceback.print_exc()
        if getattr(args, "json", False):
            print(json.dumps({"ok": False, "command": command.name, "error": f"{type(exc).__name__}: {exc}"}))
        _error(f"internal error in '{PROG} {command.name}': {type(exc).__name__}: {exc}"
               + ("" if getattr(args, "debug", False) else "\n(run again with --debug for the traceback)"))
        return EXIT_FAILURE
    finally:
        _stop_repeating()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
            with contextlib.suppress(ValueError, OSError):
                signal.signal(signal.SIGALRM, signal.SIG_DFL)


# ---------------------------------------------------------------------------------------------------- output

def _error(message: str) -> None:
    print(f"{PROG}: error: {message}", file=sys.stderr)


def info(args: argparse.Namespace, text: str = "") -> None:
    """Human-readable output: suppressed by ``--quiet`` and ``--json`` (stdout is then JSON only)."""
    if not (getattr(args, "quiet", False) or getattr(args, "json", False)):
        print(text)


def warn(args: argparse.Namespace, text: str) -> None:
    """A warning on stderr (suppressed by ``--quiet``)."""
    if not getattr(args, "quiet", False):
        print(f"{PROG}: warning: {text}", file=sys.stderr)


def emit(args: argparse.Namespace, summary: dict[str, Any]) -> None:
    """Print the JSON summary when ``--json`` was given (even with ``--quiet``)."""
    if getattr(args, "json", False):
        from .results_io import json_ready

        print(json.dumps(json_ready(summary), indent=2, allow_nan=False))


def _rel(path: Path) -> str:
    """The path relative to the working directory when it is inside it, else absolute."""
    try:
        rel = os.path.relpath(path)
    except ValueError:
        return str(Path(path).resolve())
    return str(Path(path).resolve()) if rel.startswith("..") else rel


# ---------------------------------------------------------------------------------------------------- problems

def load_problem_args(args: argparse.Namespace) -> ProblemFile:
    """Read ``args.file`` (a problem file), with ``--set`` overrides and ``--seed``/``--multistart`` applied.

    Raises :class:`graspopt.problem_file.ProblemFileError` (exit 2) listing every problem.
    """
    return load_problem_file(Path(args.file), overrides=_overrides(args) or None)


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    overrides = dict(getattr(args, "overrides", None) or [])
    if getattr(args, "seed", None) is not None:
        overrides["solver.seed"] = args.seed
    if getattr(args, "multistart", None) is not None:
        overrides["solver.multistart"] = args.multistart
    return overrides


def _is_result_path(path: Any) -> bool:
    """A ``.json`` input is a saved result (``result.json`` of ``graspopt solve``), anything else a problem file."""
    return Path(path).suffix.lower() == ".json"


def _read_json_file(path: Path) -> Any:
    try:
        return read_json(path)
    except FileNotFoundError:
        raise CommandError(f"{path}: file not found", EXIT_INPUT) from None
    except IsADirectoryError:
        raise CommandError(f"{path}: is a folder, expected a JSON file", EXIT_INPUT) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CommandError(f"{path}: cannot read: {exc}", EXIT_INPUT) from None
    except json.JSONDecodeError as exc:
        raise CommandError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}): {exc.msg}",
                           EXIT_INPUT) from None


def _result_from_data(path: Path, data: Any):
    if not isinstance(data, dict) or "status" not in data or "contacts" not in data:
        raise CommandError(f"{path}: not a graspopt result (expected the result.json of 'graspopt solve')",
                           EXIT_INPUT)
    from .result import SolveResult

    try:
        return SolveResult.from_dict(data)
    except (KeyError, TypeError, ValueError, ProblemFileError) as exc:
        raise CommandError(f"{path}: not a readable graspopt result: {type(exc).__name__}: {exc}",
                           EXIT_INPUT) from None


def read_result(path: str | os.PathLike) -> Any:
    """The :class:`graspopt.result.SolveResult` stored in a result.json; a clear :class:`CommandError` (exit 2)
    naming the file when it is missing, not JSON or not a result."""
    path = Path(path)
    return _result_from_data(path, _read_json_file(path))


def load_input_args(args: argparse.Namespace) -> tuple[ProblemFile, Any]:
    """``args.file`` as a problem: a problem file (:func:`load_problem_args`), or a result.json whose design is
    fixed (:func:`graspopt.result.design_problem`), with ``--set``/``--seed``/``--multistart`` applied to it.
    Returns ``(problem file, the SolveResult or None)``."""
    if not _is_result_path(args.file):
        return load_problem_args(args), None
    from .result import design_problem

    result = read_result(args.file)
    try:
        problem = design_problem(result)
    except ValueError as exc:
        raise CommandError(f"{args.file}: {exc}", EXIT_INPUT) from None
    data = with_overrides(problem_to_dict(problem), _overrides(args))
    return problem_file_from_dict(data, source=str(args.file), consistency=False), result


def _input_dir(args: argparse.Namespace, problem) -> Path:
    """--out, else the folder of an input result.json, else results/<name>."""
    if args.out is None and _is_result_path(args.file):
        return Path(args.file).parent
    return results_dir(problem, args.out)


def _write_problem_toml(directory: Path, pf: ProblemFile, args, name: str = "problem.toml") -> Path | None:
    """The problem as the command read it (overrides applied), re-readable by every command. Each command
    writes its own file (``problem.toml`` by solve, ``analysis_problem.toml``, ``compare_problem.toml``)."""
    try:
        text = problem_to_toml(pf.problem, study=pf.study)
    except TypeError as exc:
        warn(args, f"{name} not written: {exc}")
        return None
    header = f"# The problem as read by graspopt {args.command}, from {pf.source}\n" if pf.source else ""
    return write_text_atomic(directory / name, header + text)


def _write_design_toml(directory: Path, result, args) -> Path | None:
    """design.toml: the problem with every optimized value fixed (:func:`graspopt.result.design_problem`), a
    valid problem file to edit, solve again, analyze or compare."""
    from .result import design_problem

    if not result.contacts:
        return None
    try:
        text = problem_to_toml(design_problem(result))
    except (TypeError, ValueError) as exc:
        warn(args, f"design.toml not written: {exc}")
        return None
    header = (f"# The design found by graspopt solve (status {result.status}), every optimized value fixed.\n"
              f"# Solve, analyze or compare it: graspopt analyze design.toml\n")
    return write_text_atomic(directory / "design.toml", header + text)


def _figure_size(text: str) -> tuple[float, float]:
    try:
        width, height = (float(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in inches, e.g. 6.4x4, got {text!r}") from None
    if not (0 < width <= 50 and 0 < height <= 50):
        raise argparse.ArgumentTypeError(f"width and height must be in (0, 50] inches, got {text!r}")
    return width, height


def _add_figure_options(parser: argparse.ArgumentParser) -> None:
    """--format, --dpi, --figsize and --units of every command that draws figures."""
    parser.add_argument("--format", default="png", choices=("png", "pdf", "svg"), help="figure format (png)")
    parser.add_argument("--dpi", type=_positive_int, default=150, help="resolution of PNG figures (150)")
    parser.add_argument("--figsize", type=_figure_size, default=None, metavar="WxH",
                        help="figure size in inches, e.g. 3.4x2.6 for one paper column (default: per figure)")
    parser.add_argument("--units", default="auto", choices=("auto", "m", "mm"),
                        help="length unit of the drawings (auto: mm for objects under 1 m)")


def _figures(args, directory: Path, fmt: str, make: Callable[[Any], list[tuple[str, Callable[[], Any]]]],
             *, prefix: str = "") -> list[Path]:
    """Draw the figures ``make(kit)`` lists and save them atomically; a failed figure is a warning."""
    from . import plot

    kit = _FigureKit(plot=plot, units=getattr(args, "units", "auto"))
    written = []
    for stem, draw in make(kit):
        name = f"{prefix}{stem}.{fmt}"
        try:
            written.append(plot.save_figure(draw(), directory / name, dpi=getattr(args, "dpi", 150),
                                            size=getattr(args, "figsize", None)))
        except Exception as exc:  # noqa: BLE001 - one failed figure must not lose the results already written
            warn(args, f"figure {name} not drawn: {type(exc).__name__}: {exc}")
    return written


# ---------------------------------------------------------------------------------------------------- check

def _configure_file(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE", help="problem file (TOML), see docs/problem_files.md")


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


# ---------------------------------------------------------------------------------------------------- certify

def _certify(result_or_problem):
    certify = importlib.import_module("graspopt.certify")
    try:
        with _stdout_to_stderr():
            return certify.certify(result_or_problem)
    except GraspInputError as exc:
        raise CommandError(f"cannot certify: {exc}", EXIT_INPUT) from None


def _write_certificate(directory: Path, certificate, result, source: str | None) -> list[Path]:
    metadata = run_metadata(command="certify", source=source, seed=result.seed if result is not None else None)
    files = [write_json_atomic(directory / "certificate.json", certificate_document(certificate, metadata=metadata))]
    rows = [[str(k), "-" if t is None else _g(t, 6), _g(wrap_angle(phi)), _g(s[0]), _g(s[1]), _g(f[0]), _g(f[1])]
            for k, (t, phi, s, f) in enumerate(zip(certificate.locations, certificate.stiffness_angles,
                                                   certificate.stiffness, certificate.forces, strict=False))]
    unit = location_unit(result.problem.shape) if result is not None else None
    lines = [f"# Certificate: {result.problem.name if result is not None else ''}".rstrip(": "), "",
             f"- {_certificate_line(certificate)}", f"- solver: {certificate.solver_status}, "
             f"{_g(certificate.solve_time, 3)} s", ""]
    if certificate.message:
        lines += [f"Note: {certificate.message}", ""]
    lines += [_table(["fingers[i]", f"location ({unit or '-'})", "phi (rad)", "s_x (N/m)", "s_y (N/m)", "f_x (N)",
                      "f_y (N)"], rows, markdown=True), "", "## Files", "", "- `certificate.json`",
              "- `certificate.md`", ""]
    files.append(write_text_atomic(directory / "certificate.md", "\n".join(lines)))
    return files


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


# ---------------------------------------------------------------------------------------------------- registry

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
    description="Maximize the smallest eigenvalue of the scaled grasp stiffness matrix D H D over the free variables "
                "of a problem file. Writes result.json, problem.toml (the problem as solved), design.toml (the "
                "optimized design, every value fixed), report.md and figures to results/<name>/ (or --out); "
                "with --certify also certificate.json and certificate.md. Exit 0 when the solve succeeded, 1 "
                "when not (the files are still written).",
    examples="""
        graspopt solve problems/flagship.toml
        graspopt solve problems/flagship.toml --multistart 50 --seed 3 --out /tmp/flagship
        graspopt solve problems/flagship.toml --certify --json --quiet
    """)
register_command(
    "analyze", help="stability analysis of a grasp (a problem's initial values, or a result's optimum)",
    run=_run_analyze, configure=_configure_analyze,
    description="Analyze a grasp: G, H, eigenvalues, effects of the contact condition, curvatures, stiffness and "
                "force (paper Section III), sensitivities and the error budget. FILE is a problem file (analyzed at "
                "its initial or fixed values) or a result.json (its optimized design). Writes analysis.json, "
                "analysis_problem.toml, analysis.md and figures (next to a result.json, else results/<name>/).",
    examples="""
        graspopt analyze problems/block.toml
        graspopt analyze results/flagship/result.json
        graspopt analyze problems/paper_two_fingers.toml --json
    """)
register_command(
    "compare", help="compare rolling and sliding versions of a problem", run=_run_compare,
    configure=_configure_compare,
    description="Optimize the problem with every finger rolling, every finger sliding and with its own modes, and "
                "evaluate each design under the other contact model (paper Section III.A, eq. (24)). FILE is a "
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
    description="Solve the semidefinite program of stiffnesses and forces at the result's fixed contact locations "
                "and stiffness angles (docs/optimizer.md) and report its value t* and the relative gap to the "
                "NLP's min eigenvalue. Writes certificate.json and certificate.md next to the result (or --out). "
                "Exit 0 when the SDP was solved, 1 when not.",
    examples="""
        graspopt certify results/flagship/result.json
        graspopt certify results/flagship/result.json --json
    """)
register_command(
    "plot", help="redraw the figures of a result.json, analysis.json, compare.json or a study folder", run=_run_plot,
    configure=_configure_plot, problem_options=False,
    description="Redraw the figures of a solve result, an analysis, a comparison (next to the file) or a batch "
                "study (in its folder), or in --out.",
    examples="""
        graspopt plot results/flagship/result.json
        graspopt plot results/flagship/result.json --format pdf --out /tmp/figs
        graspopt plot results/flagship/analysis.json
        graspopt plot results/flagship/compare.json
    """)


cli_study.register(register_command, positive_int=_positive_int)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
