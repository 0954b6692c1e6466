"""The documentation runs: every TOML and Python block of README.md and docs/*.md is checked, the site builds.

A block is checked by its language:

- ``toml``: parsed by ``tomllib``; a complete problem file (it has ``[[fingers]]``) is loaded by
  ``graspopt.load_problem_file`` and solved (it must be feasible); a bare ``[study]`` table is validated on top of
  ``problems/flagship.toml`` by ``graspopt.load_study``.
- ``python``: executed in a temporary directory holding a copy of ``problems/`` (so the documented relative paths
  work and nothing is written into the repository).

An HTML comment on the line before a block changes that: ``<!-- fragment -->`` (deliberately partial: only parsed
or compiled) and ``<!-- invalid -->`` (a TOML problem file shown for its error messages: loading must fail with a
``ProblemFileError``).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import pytest
import yaml

import graspopt

ROOT = Path(__file__).resolve().parents[1]
DOC_FILES = [ROOT / "README.md", ROOT / "examples" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)\s*$")
MARKER = re.compile(r"^<!--\s*(fragment|invalid)\s*-->$")


@dataclass(frozen=True)
class Block:
    path: Path
    line: int  # 1-based line of the opening fence
    language: str
    marker: str | None
    text: str

    @property
    def id(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def code_blocks(path: Path) -> list[Block]:
    """Every fenced block of a markdown file, with its language and the marker on the line before it."""
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks, i = [], 0
    while i < len(lines):
        match = FENCE.match(lines[i])
        if not match:
            i += 1
            continue
        start, language = i, match.group(1)
        j = i + 1
        while j < len(lines) and lines[j].rstrip() != "```":
            j += 1
        assert j < len(lines), f"{path.name}:{start + 1}: unclosed code block"
        previous = next((lines[k].strip() for k in range(start - 1, -1, -1) if lines[k].strip()), "")
        marker = MARKER.match(previous)
        blocks.append(Block(path, start + 1, language, marker.group(1) if marker else None,
                            "\n".join(lines[start + 1:j]) + "\n"))
        i = j + 1
    return blocks


ALL_BLOCKS = [b for path in DOC_FILES for b in code_blocks(path)]
TOML_BLOCKS = [b for b in ALL_BLOCKS if b.language == "toml"]
PYTHON_BLOCKS = [b for b in ALL_BLOCKS if b.language == "python"]


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A temporary working directory with a copy of the catalog in problems/."""
    shutil.copytree(ROOT / "problems", tmp_path / "problems")
    monkeypatch.chdir(tmp_path)
    yield tmp_path
    plt.close("all")


def test_the_block_parser_finds_blocks_languages_and_markers(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("text\n\n```toml\na = 1\n```\n\n<!-- fragment -->\n\n```python\nx = (\n```\n```\nplain\n```\n")
    blocks = code_blocks(page)
    assert [(b.line, b.language, b.marker, b.text) for b in blocks] == [
        (3, "toml", None, "a = 1\n"), (9, "python", "fragment", "x = (\n"), (12, "", None, "plain\n")]


def test_every_documentation_file_has_checked_blocks():
    # the docs carry TOML and Python examples: an empty selection would make the parametrized tests vacuous
    assert len(TOML_BLOCKS) >= 3 and len(PYTHON_BLOCKS) >= 4
    for name in ("README.md", "optimizer.md", "analysis.md", "problem_files.md"):
        assert any(b.path.name == name and b.language == "python" for b in ALL_BLOCKS), name


@pytest.mark.parametrize("block", TOML_BLOCKS, ids=lambda b: b.id)
def test_toml_block(block, workdir):
    data = tomllib.loads(block.text)  # every TOML block is valid TOML
    if block.marker == "fragment":
        return
    path = workdir / "block.toml"
    if block.marker == "invalid":
        path.write_text(block.text, encoding="utf-8")
        with pytest.raises(graspopt.ProblemFileError) as error:
            graspopt.load_problem_file(path)
        page = block.path.read_text(encoding="utf-8")
        for line in str(error.value).splitlines()[1:]:  # the page shows the messages the loader gives
            assert line.strip() in page, (block.id, line)
        return
    if "fingers" in data:  # a complete problem file: loads, validates and is feasible
        path.write_text(block.text, encoding="utf-8")
        problem = graspopt.load_problem_file(path).problem
        result = graspopt.solve(problem, multistart=2, seed=0)
        assert result.success, (block.id, result.status, result.diagnosis)
        assert result.min_eigenvalue > 0
    elif set(data) == {"study"}:  # a [study] table: valid on top of the flagship problem
        flagship = (ROOT / "problems" / "flagship.toml").read_text(encoding="utf-8")
        path.write_text(flagship + "\n" + block.text, encoding="utf-8")
        plan = graspopt.load_study(path)
        assert len(plan.cases) > 0
    else:
        pytest.fail(f"{block.id}: neither a problem file nor a [study] table; mark it <!-- fragment -->")


@pytest.mark.parametrize("block", PYTHON_BLOCKS, ids=lambda b: b.id)
def test_python_block(block, workdir):
    code = compile(block.text, block.id, "exec")  # every Python block compiles
    if block.marker == "fragment":
        return
    assert block.marker is None, f"{block.id}: <!-- {block.marker} --> is for TOML blocks"
    exec(code, {"__name__": "__main__"})


def test_mkdocs_builds_strictly(tmp_path):
    """The API reference site (mkdocs + mkdocstrings) builds with warnings as errors."""
    site = tmp_path / "site"
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    run = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"),
                          "-d", str(site)], capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    # every page of the nav is built, and the reference pages carry the docstrings of the public API
    for page in ("conventions", "optimizer", "performance", "analysis", "reference/optimize"):
        assert (site / page / "index.html").is_file(), page
    reference = (site / "reference" / "optimize" / "index.html").read_text(encoding="utf-8")
    assert "GraspOptimizer" in reference and "SolveResult" in reference
    for obj in (graspopt.GraspOptimizer, graspopt.certify):  # first docstring lines, rendered from the source
        assert obj.__doc__.splitlines()[0] in reference, obj


def test_version_is_defined_once():
    """pyproject reads the version from graspopt.__version__; CITATION.cff and CHANGELOG.md agree with it."""
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "version" not in pyproject["project"] and "version" in pyproject["project"]["dynamic"]
    assert pyproject["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "graspopt.version.__version__"}
    assert re.fullmatch(r"\d+\.\d+\.\d+", graspopt.__version__)
    citation = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    assert re.search(r"^version: (.+)$", citation, re.M).group(1).strip() == graspopt.__version__
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert "## [Unreleased]" in changelog
    released = re.findall(r"^## \[(\d+\.\d+\.\d+)\]", changelog, re.M)
    assert released and released[0] == graspopt.__version__
    from importlib import metadata

    assert metadata.version("graspopt") == graspopt.__version__
    from graspopt.results_io import versions

    assert versions()["graspopt"] == graspopt.__version__  # what result files record


def test_license_and_citation():
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    # an SPDX expression and the license file (PEP 639; setuptools deprecates the {text = ...} table)
    assert pyproject["project"]["license"] == "MIT" and pyproject["project"]["license-files"] == ["LICENSE"]
    license_text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert license_text.startswith("MIT License") and "WITHOUT WARRANTY OF ANY KIND" in license_text
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert citation["cff-version"] == "1.2.0" and citation["type"] == "software"
    assert citation["license"] == "MIT" and citation["authors"] and citation["message"]
    (paper,) = citation["references"]
    assert paper["title"] == "Analysis of Grasp Parameter Effects for Static Stability of Planar Grasps"
    assert paper["type"] == "article" and paper["authors"]


def test_documented_files_exist():
    """Every problem file, example script and benchmark that the docs name is in the repository."""
    pattern = re.compile(r"\b((?:problems|examples|benchmarks|tools)/[\w.-]+\.(?:toml|py))\b")
    missing = []
    for path in DOC_FILES:
        for name in sorted(set(pattern.findall(path.read_text(encoding="utf-8")))):
            if not (ROOT / name).is_file():
                missing.append(f"{path.relative_to(ROOT)}: {name}")
    assert not missing, "\n".join(missing)


def test_docs_cite_only_files_in_the_repository():
    """No code, test or doc points at notes outside the repository (what they say lives in docs/)."""
    offenders = []
    files = [*DOC_FILES, *(ROOT / "graspopt").glob("*.py"), *(ROOT / "tests").glob("*.py"),
             *(ROOT / "problems").glob("*.toml"), *(ROOT / "benchmarks").glob("*.py")]
    pattern = re.compile(r"shared/|\bNOTES\.md|NLP_NOTES|\bNOTES\b")
    for path in files:
        if path == Path(__file__):
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if pattern.search(line):
                offenders.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


def test_relative_links_in_the_docs_point_to_existing_files():
    link = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
    missing = []
    for path in DOC_FILES:
        for target in link.findall(path.read_text(encoding="utf-8")):
            if "://" in target:
                continue
            if not (path.parent / target).exists():
                missing.append(f"{path.relative_to(ROOT)} -> {target}")
    assert not missing, "\n".join(missing)


def test_tests_named_in_the_docs_exist():
    """docs/conventions.md names the test that checks each formula: every such name is a test in tests/."""
    defined = {m for path in (ROOT / "tests").glob("test_*.py")
               for m in re.findall(r"^def (test_\w+)\(", path.read_text(encoding="utf-8"), re.M)}
    pattern = re.compile(r"\b(test_\w+)\b(?!\.py)")  # test names, not test modules
    named = {m for path in DOC_FILES for m in pattern.findall(path.read_text(encoding="utf-8")) if not m.endswith("_")}
    assert len(named) >= 10
    assert sorted(named - defined) == []
