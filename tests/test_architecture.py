"""The module layering of docs/architecture.md, enforced by walking the imports with ``ast``.

Every module of the package belongs to exactly one layer; a module may import modules of its own layer or of the
layers below, never above, and there are no import cycles (counting imports inside functions too: a lazy import is
still a dependency). ``import graspopt`` loads no command-line code.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "graspopt"
ARCHITECTURE = ROOT / "docs" / "architecture.md"
MAX_LINES = 800


def _layers() -> list[tuple[str, tuple[str, ...]]]:
    """The layer table of docs/architecture.md, bottom first: rows ``| n | layer | `a`, `b` | ... |``."""
    rows = []
    for line in ARCHITECTURE.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^\|\s*(\d+)\s*\|\s*([a-z ]+?)\s*\|([^|]*)\|", line)
        if m:
            modules = tuple(re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)`", m.group(3)))
            rows.append((int(m.group(1)), m.group(2), modules))
    rows.sort()
    assert [r[0] for r in rows] == list(range(1, len(rows) + 1)), "layers must be numbered 1..n from the bottom"
    return [(name, modules) for _, name, modules in rows]


def _modules() -> dict[str, Path]:
    return {p.stem: p for p in sorted(PACKAGE.glob("*.py")) if p.stem != "__init__"}


def _imports(path: Path, modules: set[str]) -> set[str]:
    """graspopt modules imported by ``path`` ("__init__" for the package itself), lazy imports included."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names: list[str] = []
        if isinstance(node, ast.ImportFrom):
            if node.level == 1 or (node.module or "").split(".")[0] == "graspopt":
                base = node.module or ""
                base = base.split(".", 1)[1] if base.startswith("graspopt.") else ("" if base == "graspopt" else base)
                if base:
                    names.append(base.split(".")[0])
                else:
                    names.extend(a.name if a.name in modules else "__init__" for a in node.names)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "graspopt":
                    names.append("__init__")
                elif alias.name.startswith("graspopt."):
                    names.append(alias.name.split(".")[1])
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module":
            if node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                target = node.args[0].value
                names.append(target.split(".")[1] if target.startswith("graspopt.") else target.lstrip("."))
        found.update(n for n in names if n in modules or n == "__init__")
    return found


def test_every_module_has_one_layer():
    seen: dict[str, str] = {}
    for layer, modules in _layers():
        for m in modules:
            assert m not in seen, f"{m} is in layers {seen[m]!r} and {layer!r}"
            seen[m] = layer
    missing = sorted(set(_modules()) - set(seen))
    assert not missing, f"modules without a layer in docs/architecture.md: {missing}"
    stale = sorted(set(seen) - set(_modules()))
    assert not stale, f"docs/architecture.md names modules that do not exist: {stale}"


def test_imports_point_down():
    layers = _layers()
    level = {m: i for i, (_, modules) in enumerate(layers) for m in modules}
    modules = set(_modules())
    bad = []
    for name, path in _modules().items():
        for dep in sorted(_imports(path, modules)):
            if dep == "__init__":
                bad.append(f"{name} imports the package facade graspopt/__init__.py")
            elif level[dep] > level[name]:
                bad.append(f"{name} ({layers[level[name]][0]}) imports {dep} ({layers[level[dep]][0]})")
    assert not bad, "\n".join(bad)


def test_no_import_cycles():
    modules = set(_modules())
    graph = {name: _imports(path, modules) - {"__init__"} for name, path in _modules().items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                cycle = stack[stack.index(dep):] + [dep]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if dep not in state:
                visit(dep)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)


def test_the_layer_walker_sees_lazy_and_relative_imports(tmp_path):
    source = tmp_path / "m.py"
    source.write_text("from .model import Contact\nfrom . import shapes, __version__\n"
                      "def f():\n    import graspopt.cli\n    from graspopt import plot\n"
                      "    importlib.import_module('graspopt.batch')\n", encoding="utf-8")
    found = _imports(source, {"model", "shapes", "cli", "plot", "batch"})
    assert found == {"model", "shapes", "__init__", "cli", "plot", "batch"}


def test_import_graspopt_loads_no_cli_code():
    code = ("import sys, graspopt; bad = sorted(m for m in sys.modules if m.startswith('graspopt.cli')); "
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == ""


def test_module_sizes():
    text = ARCHITECTURE.read_text(encoding="utf-8")
    allowed = set(re.findall(r"^- `([A-Za-z_]+)\.py` \(over \d+ lines\): \S", text, flags=re.M))
    too_long = {name: n for name, path in _modules().items()
                if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_LINES and name not in allowed}
    assert not too_long, f"modules over {MAX_LINES} lines without a stated reason in docs/architecture.md: {too_long}"
