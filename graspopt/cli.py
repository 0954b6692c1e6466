"""The ``graspopt`` command line (also ``python -m graspopt``).

Subcommands live in a registry (:data:`COMMANDS`, :mod:`graspopt.cli_base`); :func:`build_parser` turns it into
an argparse parser. The commands are in :mod:`graspopt.cli_solve` (check, solve), :mod:`graspopt.cli_results`
(analyze, compare, certify, plot) and :mod:`graspopt.cli_study` (batch, export), registered at the end of this
module. To add one, write a ``run(args) -> int`` function and register it::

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
import json
import os
import signal
import sys
import traceback
from collections.abc import Sequence

from . import cli_results, cli_solve, cli_study
from .cli_base import (  # noqa: F401 - part of graspopt.cli's names
    _SIGNALLED,
    COMMANDS,
    EXIT_FAILURE,
    EXIT_INPUT,
    EXIT_NOT_STABLE,
    EXIT_OK,
    PROG,
    Command,
    CommandError,
    _assignment,
    _error,
    _integer,
    _on_sigterm,
    _out_path,
    _positive_int,
    _SolverKey,
    _stop_repeating,
    _Terminated,
    check_out_dir,
    emit,
    info,
    load_input_args,
    load_problem_args,
    read_result,
    register_command,
    warn,
)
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
from .problem import SOLVER_METHODS
from .problem_file import (
    ProblemFileError,
)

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



# ---------------------------------------------------------------------------------------------------- registry

cli_solve.register()
cli_results.register()
cli_study.register(register_command, positive_int=_positive_int)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
