"""What a problem file can get wrong, and the first pass that finds it: :class:`FileIssue` (one issue at a key
path), :class:`ProblemFileError` (all issues of a file) and the structural scan (nesting depth, TOML dates and
times, numbers out of range) that runs before any value is read. Part of :mod:`graspopt.problem_file`.
"""

from __future__ import annotations

import datetime
import json
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .conventions import MAX_MAGNITUDE, MIN_OBJECT_MAGNITUDE  # defined with the conventions (they bound L_c too)
from .keypaths import format_path


def _describe(value: Any) -> str:
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if isinstance(value, str):
        return f"a string {json.dumps(value)}"
    if isinstance(value, numbers.Real):
        return f"the number {value!r}"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, (list, tuple)):
        return f"an array of {len(value)} item(s)"
    return f"a {type(value).__name__}"



# --------------------------------------------------------------------------------------------------------- errors

@dataclass(frozen=True)
class FileIssue:
    """One problem found in a problem file.

    Attributes:
        key: key path in the file, e.g. ``fingers[2].stiffness.min`` (0-based indices); ``""`` for the whole file.
        message: what is wrong and what was expected.
        line, column: position in the file (1-based) when known (TOML syntax errors).
    """

    key: str
    message: str
    line: int | None = None
    column: int | None = None

    def __str__(self) -> str:
        where = self.key
        if self.line is not None:
            where = f"line {self.line}" + (f", column {self.column}" if self.column is not None else "")
        return f"{where}: {self.message}" if where else self.message

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values: key path, message, line and column."""
        return {"key": self.key, "message": self.message, "line": self.line, "column": self.column}


class ProblemFileError(ValueError):
    """A problem file (or dict) was rejected. ``errors`` lists every :class:`FileIssue` found, ``source`` names
    the file."""

    def __init__(self, source: str | None, errors: Sequence[FileIssue]):
        self.source = source
        self.errors = list(errors)
        super().__init__(self.format())

    def format(self) -> str:
        """Every problem found, one per line, under a heading naming the file."""
        where = self.source or "problem"
        n = len(self.errors)
        if n == 1:
            return f"{where}: {self.errors[0]}"
        lines = [f"{where}: {n} problems:"] + [f"  {issue}" for issue in self.errors]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values: the file and its issues."""
        return {"source": self.source, "errors": [e.to_dict() for e in self.errors]}



#: Deepest nesting of tables and arrays accepted (a real problem file nests at most about 6 levels).
MAX_DEPTH = 24
_MAX_SCAN_ISSUES = 20


def _scan(data: Any, root: tuple[str | int, ...] = ()) -> list[FileIssue]:
    """Structural checks of raw file data before it is read, without recursion: nesting depth, TOML dates and
    times (never valid in a problem file), numbers beyond :data:`MAX_MAGNITUDE` (integers beyond the float range
    included), and tiny non-zero numbers in [object]. Each issue names the key path."""
    issues: list[FileIssue] = []
    stack: list[tuple[tuple[str | int, ...], Any]] = [(root, data)]
    while stack and len(issues) < _MAX_SCAN_ISSUES:
        path, value = stack.pop()
        if len(path) > MAX_DEPTH:
            issues.append(FileIssue(format_path(*path[:4]), f"nested too deeply (more than {MAX_DEPTH} levels of "
                                                            "tables and arrays)"))
            break
        if isinstance(value, Mapping):
            stack.extend((path + (str(k),), v) for k, v in reversed(list(value.items())))
        elif isinstance(value, (list, tuple)):
            stack.extend((path + (i,), v) for i, v in reversed(list(enumerate(value))))
        elif isinstance(value, (datetime.date, datetime.time)):
            issues.append(FileIssue(format_path(*path), f"expected a number (or a string or table where the "
                                                        f"schema says so), got the TOML date/time {value}"))
        elif value is None or isinstance(value, (bool, str, np.ndarray)):
            continue
        elif not isinstance(value, numbers.Real):
            issues.append(FileIssue(format_path(*path), f"expected a TOML value (number, string, boolean, array or "
                                                        f"table), got {_describe(value)}"))
        elif isinstance(value, numbers.Integral):
            if abs(int(value)) > MAX_MAGNITUDE:
                digits = len(str(abs(int(value))))
                issues.append(FileIssue(format_path(*path), f"out of range: an integer of {digits} digits; numbers "
                                                            f"must be at most {MAX_MAGNITUDE:g} in magnitude"))
        else:
            number = float(value)
            if math.isfinite(number) and abs(number) > MAX_MAGNITUDE:
                issues.append(FileIssue(format_path(*path), f"out of range: {number!r}; numbers must be at most "
                                                            f"{MAX_MAGNITUDE:g} in magnitude"))
            elif path[:1] == ("object",) and number != 0.0 and abs(number) < MIN_OBJECT_MAGNITUDE:
                issues.append(FileIssue(format_path(*path), f"out of range: {number!r} is too small to describe "
                                                            f"the object (non-zero magnitudes in [object] must be at "
                                                            f"least {MIN_OBJECT_MAGNITUDE:g})"))
    return issues


