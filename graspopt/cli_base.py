"""What every command of the command line shares: the registry of subcommands (:data:`COMMANDS`,
:func:`register_command`), exit statuses, argument types, output that honours ``--json``/``--quiet``, reading
problem files and result.json inputs, the SIGTERM handling, and drawing figures. The commands themselves live in
:mod:`graspopt.cli_solve` (check, solve), :mod:`graspopt.cli_results` (analyze, compare, certify, plot) and
:mod:`graspopt.cli_study` (batch, export); :mod:`graspopt.cli` builds the parser and runs them.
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
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import results_io
from .cli_text import (
    _certificate_line,
    _FigureKit,
    _g,
    _table,
    certificate_document,
)
from .keypaths import KeyPathError, parse_path
from .model import GraspInputError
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
    location_unit,
    read_json,
    results_dir,
    run_metadata,
    wrap_angle,
    write_json_atomic,
    write_text_atomic,
)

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


# ---------------------------------------------------------------------------------------------- certificates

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
