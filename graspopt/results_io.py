"""The results folder: where a command's output goes, and atomic writes so that no file is ever half-written.

Every file is written to a temporary file in the same directory and moved into place with ``os.replace`` (atomic
on POSIX and Windows within one file system): a reader sees the old file or the new one, never a mix, and a crash
or an exception leaves the old file untouched. Layout (``graspopt solve``)::

    results/<problem name>/
        result.json      SolveResult.to_dict() + "metadata" (command, source file, versions, seed, timestamp)
        report.md        a short human-readable report
        grasp.png ...    figures (when graspopt.plot is available)
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import platform
import sys
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = [
    "DEFAULT_RESULTS_ROOT",
    "OutDirError",
    "check_out_dir",
    "results_dir",
    "atomic_open",
    "write_bytes_atomic",
    "write_text_atomic",
    "write_json_atomic",
    "save_figure_atomic",
    "read_json",
    "json_ready",
    "run_metadata",
    "versions",
]

#: Root of the default results folders, relative to the working directory.
DEFAULT_RESULTS_ROOT = Path("results")


def results_dir(problem: Any, out: str | os.PathLike | None = None) -> Path:
    """The folder for a problem's results: ``out`` if given, else ``results/<problem.name>``. Not created here.

    ``problem`` is a :class:`graspopt.problem.Problem` (or anything with a ``name``) or a name string.
    """
    if out is not None:
        return Path(out)
    name = problem if isinstance(problem, str) else getattr(problem, "name", None)
    if not name or Path(name).name != name or name in (".", ".."):
        raise ValueError(f"problem name {name!r} cannot name a results folder")
    return DEFAULT_RESULTS_ROOT / name


class OutDirError(ValueError):
    """An output folder that cannot be written; the message names the path (``--out <path>: <reason>``)."""


def check_out_dir(directory: str | os.PathLike) -> None:
    """Refuse (:class:`OutDirError`, naming the path) an output folder that cannot be written, before anything is
    solved: ``''``, an existing non-folder, a path below a file, a dangling symlink, a name component too long, a
    folder (or the nearest existing parent) that is not writable or on a read-only file system. Creates nothing
    (a probe folder is made and removed again)."""
    text = os.fspath(directory)

    def fail(reason: str) -> None:
        raise OutDirError(f"--out {text}: {reason}")

    if not text:
        fail("expected a folder path, got ''")
    directory = Path(directory)
    for part in directory.parts:
        if len(os.fsencode(part)) > 255:
            fail(f"the name {part[:20]!r}... is {len(os.fsencode(part))} bytes long, more than a file system "
                 "allows (255)")
    node = directory
    while not os.path.exists(node):
        if os.path.islink(node):
            fail(f"{node} is a symbolic link to {os.readlink(node)!r}, which does not exist")
        if node.parent == node:
            break
        node = node.parent
    if not node.is_dir():
        fail("exists and is not a folder" if node == directory else f"{node} is a file, not a folder")
    where = "the folder" if node == directory else str(node)
    if not os.access(node, os.W_OK | os.X_OK):
        fail(f"{where} is not writable (permissions or a read-only file system)")
    try:  # access() says yes to root even where nothing can be created: try it
        os.rmdir(tempfile.mkdtemp(dir=node, prefix=".graspopt-probe-"))
    except OSError as exc:
        fail(f"cannot create anything in {where}: {exc.strerror or exc}")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", *, encoding: str | None = "utf-8") -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path`` for writing; on success it replaces ``path`` atomically.

    ``mode`` is ``"w"`` (text) or ``"wb"``. Parent directories are created. If the block raises, the
    temporary file is removed and ``path`` is left as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, mode, **({"encoding": encoding, "newline": ""} if mode == "w" else {})) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically. Returns the path."""
    with atomic_open(path, "wb") as handle:
        handle.write(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically. Returns the path."""
    with atomic_open(path, "w") as handle:
        handle.write(text)
    return Path(path)


def json_ready(value: Any) -> Any:
    """A JSON-compatible copy: numpy arrays/scalars to lists/numbers, tuples to lists, Paths to strings,
    NaN to None and +-inf to "inf"/"-inf" (the convention of :mod:`graspopt.result`; strict JSON has neither)."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        if math.isnan(value):
            return None
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if value is None or isinstance(value, (str, int, bool)):
        return value
    to_dict = getattr(value, "to_dict", None)
    if callable(to_dict):
        return json_ready(to_dict())
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def write_json_atomic(path: str | os.PathLike, data: Any, *, indent: int = 2) -> Path:
    """Write ``data`` as strict JSON (see :func:`json_ready`) to ``path`` atomically. Returns the path.

    The data is converted before the temporary file is created, so unserializable data leaves nothing behind.
    """
    text = json.dumps(json_ready(data), indent=indent, allow_nan=False, ensure_ascii=False) + "\n"
    return write_text_atomic(path, text)


def read_json(path: str | os.PathLike) -> Any:
    """Read a JSON file (UTF-8)."""
    return json.loads(Path(path).read_text(encoding="utf-8"))


def save_figure_atomic(fig: Any, path: str | os.PathLike, **savefig_kwargs: Any) -> Path:
    """``fig.savefig`` to ``path`` atomically; the format comes from the suffix (``.png``, ``.pdf``, ``.svg``).

    Extra keyword arguments go to ``savefig`` (default ``dpi=150``, ``bbox_inches="tight"``).
    """
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if not fmt:
        raise ValueError(f"{path}: give the figure file a suffix (.png, .pdf, .svg)")
    options = {"dpi": 150, "bbox_inches": "tight", **savefig_kwargs, "format": fmt}
    with atomic_open(path, "wb") as handle:
        fig.savefig(handle, **options)
    return path


def versions() -> dict[str, str | None]:
    """Versions of graspopt, Python and the numerical libraries (None when one is not installed)."""
    from importlib import metadata

    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in ("graspopt", "numpy", "casadi", "scipy", "matplotlib", "cvxpy"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    from .version import __version__  # the one definition (installed metadata can be stale in an editable install)

    out["graspopt"] = __version__
    return out


def run_metadata(*, command: str, source: str | None = None, seed: int | None = None,
                 multistart: int | None = None, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Metadata stored with every result: command, problem file, seed, versions, UTC timestamp, argv."""
    data: dict[str, Any] = {
        "command": command,
        "source": source,
        "seed": seed,
        "multistart": multistart,
        "versions": versions(),
        "timestamp": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "argv": list(sys.argv),
        "platform": platform.platform(),
    }
    if extra:
        data.update(extra)
    return data
