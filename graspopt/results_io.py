"""The results folder: where a command's output goes, and atomic writes so that no file is ever half-written.

Every file is written to a temporary file in the same directory and moved into place with ``os.replace`` (atomic
on POSIX and Windows within one file system): a reader sees the old file or the new one, never a mix, and a crash
or an exception leaves the old file untouched. Every command writes its own files (:data:`COMMAND_FILES`), so no
command overwrites another's; the layout of a results folder is documented in docs/problem_files.md.

The JSON files share one spelling: quantities by their plain name (``min_eigenvalue``, ``eigenvalues``,
``characteristic_length``, ``stiffness``, ``force``), their SI units in a ``units`` block (:data:`UNITS`), and
variables of a problem in the problem-file schema (``init``/``min``/``max``).
"""

from __future__ import annotations

import datetime as _dt
import html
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
    "SCHEMA_VERSION",
    "UNITS",
    "COMMAND_FILES",
    "ARC_LENGTH_SHAPES",
    "location_unit",
    "wrap_angle",
    "html_table",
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
    "json_number",
    "number_from_json",
    "json_number",
    "number_from_json",
    "run_metadata",
    "versions",
]

#: Root of the default results folders, relative to the working directory.
DEFAULT_RESULTS_ROOT = Path("results")

#: Version of the layout of result.json, analysis.json, compare.json and certificate.json (2: plain key names with a
#: ``units`` block, per-finger design values, active constraints with multipliers).
SCHEMA_VERSION = 2

#: SI units of the keys used in the JSON files (one spelling for every file). ``location`` is rad on smooth
#: parametric shapes and m (arc length) on :data:`ARC_LENGTH_SHAPES`; each finger states its ``location_unit``.
UNITS: dict[str, Any] = {
    "min_eigenvalue": "N/m", "eigenvalues": "N/m", "eigenvectors": "1 (unit vectors in (x, y, L_c zeta))",
    "scaled_H": "N/m", "H": [["N/m", "N/m", "N"], ["N/m", "N/m", "N"], ["N", "N", "N m/rad"]],
    "G": ["N", "N", "N m"], "characteristic_length": "m", "equilibrium_residual": "N", "force_scale": "N",
    "epigraph": "N/m", "position": "m", "angle": "rad", "stiffness_angle": "rad", "stiffness": "N/m",
    "force": "N", "normal_force": "N", "sliding_margin": "N/m", "sliding_margins": "N/m",
    "location": "rad (smooth shapes) or m (arc length: rounded_rectangle, polygon)", "timings": "s",
    "solve_time": "s", "multipliers": "scaled NLP units (docs/optimizer.md)", "gap": "1 (relative)",
    "epsilon_l1": "1", "epsilon_linf": "1", "contribution": "N/m", "worst_case_loss": "N/m",
    "worst_case_min_eigenvalue": "N/m", "predicted_std": "N/m", "loss_max": "N/m", "loss_mean": "N/m",
    "loss_std": "N/m", "loss_quantiles": "N/m", "linearization_error": "N/m",
}

#: The files each command writes into a results folder (figures besides): none writes another's.
COMMAND_FILES: dict[str, tuple[str, ...]] = {
    "solve": ("result.json", "problem.toml", "design.toml", "report.md"),
    "analyze": ("analysis.json", "analysis_problem.toml", "analysis.md"),
    "compare": ("compare.json", "compare_problem.toml", "compare.md"),
    "certify": ("certificate.json", "certificate.md"),
}

#: Shape kinds whose location parameter is an arc length (m); the others use an angle-like parameter (rad).
ARC_LENGTH_SHAPES = ("rounded_rectangle", "polygon")


def location_unit(shape: Any) -> str | None:
    """Unit of a finger's location parameter on ``shape``: "m" (arc length), "rad", or None without a shape."""
    if shape is None:
        return None
    return "m" if getattr(shape, "kind", "") in ARC_LENGTH_SHAPES else "rad"


def html_table(headers: list[str], rows: list[list[str]]) -> str:
    """A small HTML table (cells escaped), for the ``_repr_html_`` of results."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def wrap_angle(angle: float) -> float:
    """``angle`` (rad) wrapped to (-pi, pi]."""
    wrapped = math.remainder(float(angle), 2.0 * math.pi)  # in [-pi, pi]
    return math.pi if wrapped <= -math.pi else wrapped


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


def json_number(value: Any) -> float | str | None:
    """A float for JSON: NaN -> None, +-inf -> "inf"/"-inf" (strict JSON has neither).

    Inverse: :func:`number_from_json`."""
    value = float(value)
    if math.isnan(value):
        return None
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value


def number_from_json(value: Any) -> float:
    """Inverse of :func:`json_number`: None -> NaN, "inf"/"-inf" -> +-inf."""
    if value is None:
        return math.nan
    if value == "inf":
        return math.inf
    if value == "-inf":
        return -math.inf
    return float(value)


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
        return json_number(value)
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
