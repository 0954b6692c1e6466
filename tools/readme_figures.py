"""Regenerate the gallery of docs/figures.md and the figures the README shows (docs/figures/).

Runs every command and Python block of the gallery section of docs/figures.md (``OUT`` is the output
directory) and copies the images the gallery shows into docs/figures/. The test suite runs the same
gallery into a temporary directory (``render_gallery``).

    python tools/readme_figures.py
"""

from __future__ import annotations

import re
import shlex
import shutil
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GALLERY = ROOT / "docs" / "figures.md"
OUT = ROOT / "docs" / "figures"
#: files the commands write under another name than the gallery (and the README) show them
RENAMED = {"compare_designs.png": "compare.png"}


def gallery_section(text: str) -> str:
    """The text of the "## Gallery" section."""
    match = re.search(r"^## Gallery\n(.*?)(?=^## )", text, flags=re.S | re.M)
    if match is None:
        raise ValueError("docs/figures.md has no '## Gallery' section")
    return match.group(1)


def gallery_steps(text: str) -> list[tuple[str, str, list[str]]]:
    """``("sh", command, files written)`` and ``("python", code, [])`` of the gallery, in order."""
    steps = []
    for kind, body in re.findall(r"^```(sh|python)\n(.*?)^```", gallery_section(text), flags=re.S | re.M):
        if kind == "python":
            steps.append(("python", body, []))
            continue
        for line in body.splitlines():
            command, _, comment = line.partition("#")
            if command.strip().startswith("graspopt "):
                files = comment.split("writes", 1)[1].split() if "writes" in comment else []
                steps.append(("sh", command.strip(), files))
    return steps


def gallery_images(text: str) -> list[str]:
    """The file names of the images the gallery shows (from docs/figures/)."""
    return re.findall(r"!\[[^\]]*\]\(figures/([^)]+)\)", gallery_section(text))


def render_gallery(out: Path) -> list[Path]:
    """Run the gallery into ``out``; return the images it shows, as written there."""
    from graspopt import cli

    out = Path(out)
    text = GALLERY.read_text()
    for kind, body, files in gallery_steps(text):
        if kind == "python":
            code = body.replace('Path("docs/figures")', f"Path({str(out)!r})")
            exec(compile(code, f"{GALLERY}:gallery", "exec"), {"__name__": "__gallery__"})  # noqa: S102
            continue
        run = out / "runs" / str(abs(hash(body)))
        args = [str(run) if word == "OUT" else word for word in shlex.split(body)[1:]]
        status = cli.main([*args, "--quiet"])
        if status not in (cli.EXIT_OK, cli.EXIT_NOT_STABLE):  # exit 3: a grasp drawn but not stable (files written)
            raise RuntimeError(f"{body!r} exited with {status}")
        for name in files:
            shutil.copyfile(run / name, out / RENAMED.get(name, name))
    return [out / name for name in gallery_images(text)]


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        for image in render_gallery(Path(tmp)):
            OUT.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(image, OUT / image.name)
            print(f"{OUT / image.name}")


if __name__ == "__main__":
    main()
