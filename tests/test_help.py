"""Every example of every ``--help`` names files that exist and runs.

The help texts are parsed (the ``examples:`` section of ``graspopt --help`` and of each ``graspopt COMMAND --help``)
and each example is run in a scratch folder holding a copy of ``problems/``, in the order the commands are listed
(so ``graspopt solve problems/flagship.toml`` writes the ``results/flagship/result.json`` later examples read).
To stay fast, every ``--multistart`` is 2, ``--out`` folders are moved into the scratch folder, and commands that
draw add ``--no-plot`` (the ``plot`` examples draw).
"""

from __future__ import annotations

import io
import re
import shlex
import shutil
from contextlib import redirect_stdout
from pathlib import Path

import pytest

from graspopt import cli
from graspopt.results_io import COMMAND_FILES

ROOT = Path(__file__).resolve().parents[1]

#: Commands whose examples live in modules this test does not cover yet (graspopt.batch is being restructured;
#: its examples still name problems/study-friction.toml and results/friction-sweep, which do not exist).
KNOWN_BROKEN: set[str] = set()  # commands whose help examples are known not to run (none)


def help_text(*args: str) -> str:
    buffer = io.StringIO()
    with redirect_stdout(buffer), pytest.raises(SystemExit) as exit_info:
        cli.build_parser().parse_args([*args, "--help"])
    assert exit_info.value.code == 0
    return buffer.getvalue()


def examples(text: str) -> list[list[str]]:
    """The example command lines of a help text (comments after two spaces dropped)."""
    section = text.split("\nexamples:\n", 1)
    assert len(section) == 2, "no examples section"
    lines = []
    for line in section[1].splitlines():
        if not line.strip():
            break
        command = re.split(r"\s{2,}", line.strip())[0]
        words = shlex.split(command)
        assert words[0] == "graspopt", line
        if "COMMAND" not in words:
            lines.append(words[1:])
    return lines


def commands() -> list[str]:
    cli.build_parser()
    return list(cli.COMMANDS)


def test_the_help_texts_parse():
    top = examples(help_text())
    assert top and all(words[0] in commands() for words in top)
    for name in commands():
        assert examples(help_text(name)), name


def _fast(words: list[str], scratch: Path, n: int) -> list[str]:
    words = list(words)
    command = cli.COMMANDS[words[0]]
    for i, word in enumerate(words):
        if word == "--multistart":
            words[i + 1] = "2"
        if word == "--out":
            words[i + 1] = str(scratch / "out" / str(n))
    if command.problem_options and "--multistart" not in words and words[0] != "certify":
        words += ["--multistart", "2"]
    if words[0] in ("solve", "analyze", "compare"):
        words.append("--no-plot")
    return words


def _files(words: list[str]) -> list[str]:
    return [w for w in words if re.search(r"\.(toml|json|csv)$", w) or w.startswith(("problems/", "results/"))]


@pytest.mark.slow
def test_every_example_names_existing_files_and_runs(tmp_path, monkeypatch, capsys):
    shutil.copytree(ROOT / "problems", tmp_path / "problems")
    monkeypatch.chdir(tmp_path)
    todo = [(name, words) for name in commands() if name not in KNOWN_BROKEN for words in examples(help_text(name))]
    todo += [(words[0], words) for words in examples(help_text()) if words[0] not in KNOWN_BROKEN]
    failures = []
    for n, (_name, words) in enumerate(todo):
        inputs = [f for f in _files(words[1:]) if words[words.index(f) - 1] not in ("--out",)]
        missing = [f for f in inputs if not (tmp_path / f).exists()]
        if missing:
            failures.append(f"graspopt {shlex.join(words)}: names missing {missing}")
            continue
        status = cli.main(_fast(words, tmp_path, n))
        if status != 0:
            failures.append(f"graspopt {shlex.join(words)}: exit {status}: {capsys.readouterr().err[-300:]}")
        capsys.readouterr()
    assert not failures, "\n".join(failures)


def test_compare_help_names_the_file_it_writes(tmp_path):
    text = help_text("compare")
    assert "compare.json" in text and "comparison.json" not in text
    assert "analysis_problem.toml" in help_text("analyze") and "design.toml" in help_text("solve")


# ------------------------------------------------------------------------------------------------ docstrings

#: Modules whose public methods this test does not cover yet: graspopt.batch is being restructured.
UNDOCUMENTED_MODULES: set[str] = set()  # modules allowed undocumented public methods (none)


def undocumented() -> dict[str, list[str]]:
    """Public functions and classes of ``graspopt.__all__`` and the public methods and properties of the exported
    classes (defined in graspopt, inherited docstrings count) without a docstring, by module."""
    import inspect

    import graspopt

    found: dict[str, list[str]] = {}
    for name in graspopt.__all__:
        obj = getattr(graspopt, name)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and not inspect.getdoc(obj):
            found.setdefault(obj.__module__, []).append(name)
        if not inspect.isclass(obj):
            continue
        for attr in dir(obj):
            if attr.startswith("_"):
                continue
            member = inspect.getattr_static(obj, attr)
            if isinstance(member, (staticmethod, classmethod)):
                member = member.__func__
            if not (isinstance(member, property) or inspect.isfunction(member)):
                continue
            owner = next(c for c in obj.__mro__ if attr in vars(c))
            if not owner.__module__.startswith("graspopt"):
                continue
            documented = any((getattr(vars(c).get(attr), "__doc__", None) or "").strip() for c in obj.__mro__
                             if attr in vars(c) and not isinstance(vars(c)[attr], (str, int, float)))
            if not documented:
                found.setdefault(owner.__module__, []).append(f"{owner.__name__}.{attr}")
    return {module: sorted(set(names)) for module, names in found.items()}


def test_every_public_method_has_a_docstring():
    missing = {m: names for m, names in undocumented().items() if m not in UNDOCUMENTED_MODULES}
    assert not missing, missing


def test_the_walker_sees_a_missing_docstring(monkeypatch):
    from graspopt.result import SolveResult

    monkeypatch.setattr(SolveResult.summary, "__doc__", None)
    assert "SolveResult.summary" in undocumented()["graspopt.result"]


# ------------------------------------------------------------------------------------- command lines in the docs

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def documented_command_lines() -> list[tuple[str, list[str]]]:
    """``$ graspopt ...`` lines of the README and docs/*.md (comments after ``#`` dropped)."""
    found = []
    for path in DOCS:
        for line in path.read_text(encoding="utf-8").splitlines():
            match = re.match(r"^\$ graspopt (.*)$", line.strip())
            if match:
                found.append((f"{path.name}: {line.strip()}", shlex.split(match.group(1), comments=True)))
    return found


def test_documented_command_lines_parse_and_name_existing_problem_files():
    lines = documented_command_lines()
    assert len(lines) >= 10
    parser = cli.build_parser()
    bad = []
    for where, words in lines:
        if words[0] in KNOWN_BROKEN:
            continue
        try:
            parser.parse_args(words)
        except SystemExit:
            bad.append(f"{where}: does not parse")
        bad += [f"{where}: {w} does not exist" for w in words if w.startswith("problems/") and not (ROOT / w).exists()]
        # a results path is one an earlier documented command writes: results/<problem name>/<file of a command>
        for w in words:
            if w.startswith("results/") and w.endswith((".json", ".toml")):
                assert Path(w).name in {f for files in COMMAND_FILES.values() for f in files}, f"{where}: {w}"
    assert not bad, "\n".join(bad)
