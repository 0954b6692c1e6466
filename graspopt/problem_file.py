"""Problem files: a grasp design problem described once in TOML, read into a :class:`graspopt.problem.Problem`.

The schema is documented key by key in ``docs/problem_files.md``; the catalog in ``problems/`` holds examples.
In short (SI units throughout: m, rad, N, N/m, 1/m)::

    name = "ellipse-three-fingers"            # names the results folder
    [object]                                  # the shape (graspopt.shapes.shape_from_dict) + characteristic_length
    [load]                                    # dead load: force (N), point (m), moment (N m)
    [finger_defaults]                         # mode, friction, tip_curvature | tip_radius, stiffness_angle, ...
    [[fingers]]                               # location (shape parameter) or position/angle/object_curvature
    [constraints]                             # min_normal_force, budgets, sliding_margin, min_contact_distance
    [solver]                                  # multistart, seed, tol, max_iter
    [study]                                   # reserved for batch studies: kept raw, not validated here

A number (or an array of numbers) is a fixed value; a table ``{ init = ..., min = ..., max = ... }`` is a free
design variable (``init`` defaults to the midpoint of the bounds).

Bad input never produces a traceback: every problem found in a file is collected and reported together in one
:class:`ProblemFileError` (a ``ValueError``) whose ``errors`` list holds :class:`FileIssue` entries, each naming the
key path (``fingers[2].stiffness``, 0-based like Python) and what was expected.
"""

from __future__ import annotations

import copy
import datetime
import difflib
import json
import math
import numbers
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .keypaths import KeyPathError, format_path, set_path
from .model import MODES, GraspInputError, Load
from .problem import (
    MAX_ITER_LIMIT,
    NAME_PATTERN,
    Constraints,
    FingerSpec,
    Problem,
    SolverOptions,
    Variable,
    finger_contact,
)

__all__ = [
    "FileIssue",
    "ProblemFileError",
    "ProblemFile",
    "load_problem",
    "load_problem_file",
    "problem_from_dict",
    "problem_file_from_dict",
    "problem_from_toml",
    "problem_to_dict",
    "problem_to_file_dict",
    "problem_to_toml",
    "with_overrides",
    "NAME_PATTERN",
]



_TOP_KEYS = ("name", "description", "object", "load", "finger_defaults", "fingers", "constraints", "solver", "study")
_LOAD_KEYS = ("force", "point", "moment")
_FINGER_SHARED_KEYS = ("mode", "friction", "tip_curvature", "tip_radius", "stiffness_angle", "stiffness", "force")
_FINGER_KEYS = ("location", "position", "angle", "object_curvature", *_FINGER_SHARED_KEYS)
_CONSTRAINT_KEYS = tuple(Constraints.__dataclass_fields__)
_SOLVER_KEYS = tuple(SolverOptions.__dataclass_fields__)
_VARIABLE_KEYS = ("init", "min", "max")
_SHAPES = ("circle", "ellipse", "superellipse", "rounded_rectangle", "polygon", "curve")

#: Where each known key belongs, for "belongs in [...]" hints on misplaced keys.
_HOME = {
    **{k: "the top level" for k in _TOP_KEYS},
    **{k: "[load]" for k in _LOAD_KEYS},
    **{k: "[finger_defaults] or [[fingers]]" for k in _FINGER_SHARED_KEYS},
    **{k: "[[fingers]]" for k in ("location", "position", "angle", "object_curvature")},
    **{k: "[constraints]" for k in _CONSTRAINT_KEYS},
    **{k: "[solver]" for k in _SOLVER_KEYS},
    "shape": "[object]",
    "characteristic_length": "[object]",
}

#: (unit, component names) of each vector/scalar quantity, for messages.
_QUANTITY = {
    "stiffness": ("N/m", ("s_x", "s_y")),
    "force": ("N", ("f_x", "f_y")),
    "location": ("(shape parameter)", ("t",)),
    "stiffness_angle": ("rad", ("phi",)),
}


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


# ----------------------------------------------------------------------------------------------------- the result

@dataclass(frozen=True)
class ProblemFile:
    """A parsed problem file.

    Attributes:
        problem: the validated :class:`graspopt.problem.Problem`.
        study: the raw ``[study]`` table (for batch studies; not validated here), or None.
        raw: the whole file as read (a deep copy; plain dicts/lists).
        source: the file path (str), or None for a dict.
    """

    problem: Problem
    study: dict[str, Any] | None = None
    raw: dict[str, Any] = field(default_factory=dict)
    source: str | None = None


# ----------------------------------------------------------------------------------------------------- reading

class _Bad:
    """Sentinel for a value that failed validation (its error is already recorded)."""

    def __repr__(self) -> str:
        return "<invalid>"


_BAD = _Bad()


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


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _fmt(value: float, unit: str = "") -> str:
    text = f"{value:.6g}"
    return f"{text} {unit}" if unit and not unit.startswith("(") else text


#: Deepest nesting of tables and arrays accepted (a real problem file nests at most about 6 levels).
MAX_DEPTH = 24
#: Largest magnitude of any number (integers included): products and squares of such values stay finite.
MAX_MAGNITUDE = 1e50
#: Smallest non-zero magnitude of a number in [object] (lengths whose reciprocals are curvatures).
MIN_OBJECT_MAGNITUDE = 1e-50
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


class _Reader:
    """Collects issues while converting a raw dict into a Problem."""

    def __init__(self, source: str | None):
        self.source = source
        self.issues: list[FileIssue] = []
        #: finger index -> (stiffness, force, key paths) of every finger whose stiffness and force are valid, for
        #: the checks that need only those (budgets, min_normal_force) even when the finger has other errors.
        self.finger_values: dict[int, tuple[Variable, Variable, dict[str, str]]] = {}

    # -- recording
    def error(self, key: str, message: str) -> _Bad:
        issue = FileIssue(key, message)
        if issue not in self.issues:
            self.issues.append(issue)
        return _BAD

    def from_exception(self, prefix: str, exc: Exception, default_key: str | None = None) -> _Bad:
        """Turn a GraspInputError/ShapeError raised by a dataclass into an issue at the right key path."""
        field_name = getattr(exc, "field", None) or getattr(exc, "key", None)
        reason = getattr(exc, "reason", None)
        if field_name:
            field_name = {"t": "location", "load.force": "force", "load.point": "point",
                          "load.moment": "moment"}.get(field_name, field_name)
            key = field_name if field_name.startswith("fingers[") or not prefix else format_path(prefix, field_name)
            text = repr(getattr(exc, "value", None))
            text = text if len(text) <= 80 else text[:77] + "..."
            message = f"{reason} (got {text})" if reason else str(exc)
        else:
            key = default_key if default_key is not None else prefix
            message = str(exc)
        return self.error(key, message)

    # -- structure
    def table(self, data: Any, key: str, *, required: bool = False) -> Mapping[str, Any] | None | _Bad:
        if data is None:
            if required:
                return self.error(key, "missing (a table is required)")
            return None
        if not isinstance(data, Mapping):
            return self.error(key, f"expected a table, got {_describe(data)}")
        return data

    def check_keys(self, data: Mapping[str, Any], allowed: Sequence[str], prefix: str, what: str) -> None:
        for name in data:
            if name in allowed:
                continue
            key = format_path(prefix, name) if prefix else str(name)
            message = f"unknown key in {what}"
            close = difflib.get_close_matches(str(name), list(allowed), n=1, cutoff=0.6)
            if close:
                message += f"; did you mean {close[0]!r}?"
            elif name in _HOME:
                message += f"; {name!r} belongs in {_HOME[name]}"
            else:
                message += f"; allowed keys: {', '.join(allowed)}"
            self.error(key, message)

    # -- scalars
    def number(self, value: Any, key: str, unit: str = "", *, minimum: float | None = None,
               strict_minimum: bool = False, what: str = "a number") -> float | _Bad:
        if not _is_number(value):
            return self.error(key, f"expected {what}{f' ({unit})' if unit else ''}, got {_describe(value)}")
        value = float(value)
        if not math.isfinite(value):
            return self.error(key, f"must be finite, got {value!r}")
        if minimum is not None and (value <= minimum if strict_minimum else value < minimum):
            op = ">" if strict_minimum else ">="
            return self.error(key, f"must be {op} {_fmt(minimum, unit) if unit else minimum}, got {_fmt(value, unit)}")
        return value

    def integer(self, value: Any, key: str, *, minimum: int | None = None,
                maximum: int | None = None) -> int | _Bad:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            return self.error(key, f"expected an integer, got {_describe(value)}")
        value = int(value)
        if minimum is not None and value < minimum:
            return self.error(key, f"must be an integer >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            return self.error(key, f"must be an integer <= {maximum}, got {value}")
        return value

    def string(self, value: Any, key: str, *, choices: Sequence[str] | None = None) -> str | _Bad:
        if not isinstance(value, str):
            expected = f"one of {', '.join(repr(c) for c in choices)}" if choices else "a string"
            return self.error(key, f"expected {expected}, got {_describe(value)}")
        if choices is not None and value not in choices:
            message = f"must be one of {', '.join(repr(c) for c in choices)}, got {value!r}"
            close = difflib.get_close_matches(value, list(choices), n=1, cutoff=0.6)
            if close:
                message += f"; did you mean {close[0]!r}?"
            return self.error(key, message)
        return value

    def vector(self, value: Any, key: str, size: int, unit: str, names: Sequence[str] | None = None, *,
               broadcast: bool = False) -> tuple[float, ...] | _Bad:
        """``size`` numbers. A single number is accepted for size 1, or (``broadcast``) repeated for every
        component."""
        if _is_number(value) and (size == 1 or broadcast):
            result = self.number(value, key, unit)
            return _BAD if result is _BAD else (result,) * size
        if isinstance(value, np.ndarray):
            value = value.tolist()
        label = f"[{', '.join(names)}]" if names and size > 1 else ""
        expected = f"{'a number' if size == 1 else f'an array of {size} numbers {label}'.rstrip()}" \
                   f"{f' ({unit})' if unit and not unit.startswith('(') else ''}"
        if not isinstance(value, (list, tuple)) or len(value) != size:
            return self.error(key, f"expected {expected}, got {_describe(value)}")
        out = []
        ok = True
        for i, item in enumerate(value):
            number = self.number(item, format_path(key, i), unit)
            ok = ok and number is not _BAD
            out.append(number)
        return tuple(out) if ok else _BAD

    # -- design variables
    def variable(self, value: Any, key: str, quantity: str, size: int) -> Variable | _Bad:
        unit, names = _QUANTITY[quantity]
        if isinstance(value, Mapping):
            self.check_keys(value, _VARIABLE_KEYS, key, "a free-variable table { init, min, max }")
            missing = [k for k in ("min", "max") if k not in value]
            if missing:
                return self.error(key, f"a free variable needs both min and max ({' and '.join(missing)} missing); "
                                       "give a plain value to fix it")
            lo = self.vector(value["min"], format_path(key, "min"), size, unit, names, broadcast=True)
            hi = self.vector(value["max"], format_path(key, "max"), size, unit, names, broadcast=True)
            init = (self.vector(value["init"], format_path(key, "init"), size, unit, names, broadcast=True)
                    if "init" in value else None)
            if _BAD in (lo, hi, init):
                return _BAD
            ok = True
            for i in range(size):
                name = names[i] if size > 1 else quantity
                if lo[i] > hi[i]:
                    self.error(format_path(key, "min"), f"min {name} = {_fmt(lo[i], unit)} is above max {name} = "
                                             f"{_fmt(hi[i], unit)}")
                    ok = False
                elif init is not None and not lo[i] <= init[i] <= hi[i]:
                    self.error(format_path(key, "init"), f"init {name} = {_fmt(init[i], unit)} is outside "
                                              f"[min, max] = [{_fmt(lo[i])}, {_fmt(hi[i], unit)}]")
                    ok = False
            if not ok:
                return _BAD
            if init is None:
                init = tuple(0.5 * (a + b) for a, b in zip(lo, hi, strict=True))
            return Variable(init, lo, hi)
        if isinstance(value, (list, tuple, np.ndarray)) or _is_number(value):
            fixed = self.vector(value, key, size, unit, names)
            return _BAD if fixed is _BAD else Variable(fixed)
        plain = "a number" if size == 1 else f"an array of {size} numbers [{', '.join(names)}]"
        units = f" ({unit})" if not unit.startswith("(") else ""
        return self.error(key, f"expected {plain}{units} (fixed) or a table {{ init, min, max }} (free), "
                               f"got {_describe(value)}")


# Shared per-finger values (finger_defaults or the finger itself), parsed once per table.
def _read_shared(reader: _Reader, data: Mapping[str, Any], prefix: str) -> dict[str, tuple[Any, str]]:
    """Parse the keys that a finger may inherit. Returns {field: (value, key path)} for keys present."""
    out: dict[str, tuple[Any, str]] = {}

    def key(name: str) -> str:
        return format_path(prefix, name)

    if "mode" in data:
        out["mode"] = (reader.string(data["mode"], key("mode"), choices=MODES), key("mode"))
    if "friction" in data:
        out["friction"] = (reader.number(data["friction"], key("friction"), "-", minimum=0.0,
                                         what="a friction coefficient"), key("friction"))
    if "tip_curvature" in data and "tip_radius" in data:
        reader.error(key("tip_radius"), "give tip_radius (m) or tip_curvature (1/m), not both")
        out["tip_curvature"] = (_BAD, key("tip_curvature"))
    elif "tip_curvature" in data:
        out["tip_curvature"] = (reader.number(data["tip_curvature"], key("tip_curvature"), "1/m"),
                                key("tip_curvature"))
    elif "tip_radius" in data:
        r = reader.number(data["tip_radius"], key("tip_radius"), "m", minimum=0.0, strict_minimum=True)
        if r is not _BAD and not 1.0 / r <= MAX_MAGNITUDE:
            r = reader.error(key("tip_radius"), f"out of range: {r!r} m is too small (its curvature 1/r must be at "
                                                f"most {MAX_MAGNITUDE:g} 1/m)")
        out["tip_curvature"] = (_BAD if r is _BAD else 1.0 / r, key("tip_radius"))
    if "stiffness_angle" in data:
        out["stiffness_angle"] = (reader.variable(data["stiffness_angle"], key("stiffness_angle"),
                                                  "stiffness_angle", 1), key("stiffness_angle"))
    for name in ("stiffness", "force"):
        if name in data:
            out[name] = (reader.variable(data[name], key(name), name, 2), key(name))
    # Ranges that do not depend on the rest of the finger.
    stiffness = out.get("stiffness", (_BAD,))[0]
    if isinstance(stiffness, Variable):
        low = stiffness.lower or stiffness.value
        where = key("stiffness") + (".min" if stiffness.is_free else "")
        if min(low) <= 0:
            reader.error(where, f"stiffnesses must be > 0 N/m, got [{', '.join(_fmt(v) for v in low)}] N/m")
            out["stiffness"] = (_BAD, key("stiffness"))
    force = out.get("force", (_BAD,))[0]
    if isinstance(force, Variable):
        high = force.upper or force.value
        where = key("force") + (".max" if force.is_free else "")
        if high[0] >= 0:
            reader.error(where, f"f_x must be < 0 N (a finger can only push, eq. (16)), got f_x = {_fmt(high[0], 'N')}"
                         + ("" if not force.is_free else " as the upper bound"))
            out["force"] = (_BAD, key("force"))
    return out


def _read_object(reader: _Reader, data: Mapping[str, Any] | None):
    """The shape (or None) and the characteristic length (or None)."""
    if data is None:
        return None, None
    lc = None
    if "characteristic_length" in data:
        lc = reader.number(data["characteristic_length"], "object.characteristic_length", "m", minimum=0.0,
                           strict_minimum=True)
    shape_data = {k: v for k, v in data.items() if k != "characteristic_length"}
    if not shape_data:
        return None, lc
    if "shape" not in shape_data:
        reader.error("object.shape", f"missing: the [object] table needs shape = one of "
                                     f"{', '.join(repr(s) for s in _SHAPES)}")
        return _BAD, lc
    kind = reader.string(shape_data["shape"], "object.shape", choices=_SHAPES)
    if kind is _BAD:
        return _BAD, lc
    try:
        from . import shapes
    except ImportError as exc:  # pragma: no cover - only while graspopt.shapes is being written
        reader.error("object.shape", f"shapes are not available ({exc})")
        return _BAD, lc
    keys = _shape_keys(shapes, kind)
    if keys is not None:
        required, optional = keys
        allowed = ("shape", *required, *optional, "characteristic_length")
        unknown = [k for k in shape_data if k not in allowed]
        reader.check_keys({k: shape_data[k] for k in unknown}, allowed, "object", f"[object] (shape = {kind!r})")
        missing = [k for k in required if k not in shape_data]
        for k in missing:
            reader.error(f"object.{k}", f"missing: shape {kind!r} needs {', '.join(required)}")
        if unknown or missing:
            return _BAD, lc
    try:
        shape = shapes.shape_from_dict(dict(shape_data))
    except (shapes.ShapeError, GraspInputError, TypeError, ValueError) as exc:
        return reader.from_exception("object", exc, default_key="object"), lc
    return shape, lc


def _shape_keys(shapes_module, kind: str) -> tuple[tuple[str, ...], tuple[str, ...]] | None:
    """(required, optional) keys of ``shape_from_dict`` for a shape kind, when the shapes module says so."""
    table = getattr(shapes_module, "SHAPE_KEYS", None)
    if isinstance(table, Mapping) and kind in table:
        entry = table[kind]
        if len(entry) == 2 and all(isinstance(e, (tuple, list)) for e in entry):
            return tuple(entry[0]), tuple(entry[1])
        return tuple(entry), ()
    specs = getattr(shapes_module, "_SPECS", None)
    if isinstance(specs, Mapping) and kind in specs:
        _, required, optional = specs[kind]
        return tuple(required), tuple(optional)
    return None


def _read_load(reader: _Reader, data: Mapping[str, Any] | None) -> Load | _Bad:
    if data is None:
        return Load()
    reader.check_keys(data, _LOAD_KEYS, "load", "[load]")
    force = reader.vector(data.get("force", (0.0, 0.0)), "load.force", 2, "N", ("F_x", "F_y"))
    point = reader.vector(data.get("point", (0.0, 0.0)), "load.point", 2, "m", ("q_x", "q_y"))
    moment = reader.number(data.get("moment", 0.0), "load.moment", "N m")
    if _BAD in (force, point, moment):
        return _BAD
    return Load(force=force, point=point, moment=moment)


def _read_constraints(reader: _Reader, data: Mapping[str, Any] | None) -> Constraints | _Bad:
    if data is None:
        return Constraints()
    reader.check_keys(data, _CONSTRAINT_KEYS, "constraints", "[constraints]")
    units = {"min_normal_force": "N", "stiffness_budget": "N/m", "force_budget": "N", "sliding_margin": "N/m",
             "min_contact_distance": "m", "max_normal_force": "N"}
    values: dict[str, Any] = {}
    for name, unit in units.items():
        if name in data:
            strict = name in ("stiffness_budget", "force_budget", "min_contact_distance", "max_normal_force")
            values[name] = reader.number(data[name], f"constraints.{name}", unit, minimum=0.0, strict_minimum=strict)
    if _BAD in values.values():
        return _BAD
    try:
        return Constraints(**values)
    except GraspInputError as exc:
        return reader.from_exception("constraints", exc)


def _read_solver(reader: _Reader, data: Mapping[str, Any] | None) -> SolverOptions | _Bad:
    if data is None:
        return SolverOptions()
    reader.check_keys(data, _SOLVER_KEYS, "solver", "[solver]")
    values: dict[str, Any] = {}
    if "multistart" in data:
        values["multistart"] = reader.integer(data["multistart"], "solver.multistart", minimum=1)
    if "seed" in data:
        values["seed"] = reader.integer(data["seed"], "solver.seed", minimum=0)
    if "max_iter" in data:
        values["max_iter"] = reader.integer(data["max_iter"], "solver.max_iter", minimum=1,
                                            maximum=MAX_ITER_LIMIT)
    if "tol" in data:
        values["tol"] = reader.number(data["tol"], "solver.tol", minimum=0.0, strict_minimum=True)
    if _BAD in values.values():
        return _BAD
    try:
        return SolverOptions(**values)
    except GraspInputError as exc:
        return reader.from_exception("solver", exc)


_DEFAULT_SHARED = {
    "mode": "rolling",
    "friction": 0.5,
    "tip_curvature": 100.0,
    "stiffness_angle": Variable.fixed(math.pi),
}


def _read_finger(reader: _Reader, data: Any, i: int, defaults: dict[str, tuple[Any, str]], has_shape: bool):
    """One [[fingers]] entry -> (FingerSpec kwargs with their key paths) or _BAD."""
    prefix = format_path("fingers", i)
    if not isinstance(data, Mapping):
        return reader.error(prefix, f"expected a table ([[fingers]]), got {_describe(data)}")
    reader.check_keys(data, _FINGER_KEYS, prefix, "[[fingers]]")
    own = _read_shared(reader, data, prefix)
    merged: dict[str, tuple[Any, str]] = {name: (value, "<default>") for name, value in _DEFAULT_SHARED.items()}
    merged.update(defaults)
    merged.update(own)
    ok = True
    for name in ("stiffness", "force"):
        if name not in merged:
            reader.error(format_path(prefix, name), f"missing: give {name} here or in [finger_defaults] "
                                             f"({_QUANTITY[name][0]})")
            ok = False
    if any(value is _BAD for value, _ in merged.values()):
        ok = False
    if isinstance(merged.get("stiffness", (None,))[0], Variable) and isinstance(merged.get("force", (None,))[0],
                                                                                 Variable):
        reader.finger_values[i] = (merged["stiffness"][0], merged["force"][0],
                                   {name: path for name, (_, path) in merged.items()})

    # Where is the contact: a location on the shape, or a direct frame.
    location = frame = None
    frame_keys = [k for k in ("position", "angle", "object_curvature") if k in data]
    if "location" in data and frame_keys:
        reader.error(format_path(prefix, "location"), f"give either location (on the shape) or a contact frame "
                                           f"({', '.join(frame_keys)}), not both")
        ok = False
    elif "location" in data:
        if not has_shape:
            reader.error(format_path(prefix, "location"),
                         "a location needs an object shape ([object] shape = ...); without "
                                               "a shape give the contact frame: position, angle, object_curvature")
            ok = False
        else:
            location = reader.variable(data["location"], format_path(prefix, "location"), "location", 1)
            ok = ok and location is not _BAD
    elif frame_keys:
        missing = [k for k in ("position", "angle") if k not in data]
        if missing:
            reader.error(format_path(prefix, missing[0]), "missing: a contact frame needs position (m) and angle (rad) "
                                                   "(and optionally object_curvature, 1/m, default 0)")
            ok = False
        else:
            position = reader.vector(data["position"], format_path(prefix, "position"), 2, "m", ("x", "y"))
            angle = reader.number(data["angle"], format_path(prefix, "angle"), "rad")
            kappa_o = reader.number(data.get("object_curvature", 0.0), format_path(prefix, "object_curvature"), "1/m")
            if _BAD in (position, angle, kappa_o):
                ok = False
            else:
                frame = (position, angle, kappa_o)
    else:
        reader.error(format_path(prefix, "location"),
                     "missing: give location (a parameter on the object's shape) or the "
                                           "contact frame (position, angle, object_curvature)")
        ok = False
    if not ok:
        return _BAD

    values = {name: value for name, (value, _) in merged.items()}
    paths = {name: path for name, (_, path) in merged.items()}
    # A sliding (frictionless) contact carries no tangential force (eq. (19)).
    force: Variable = values["force"]
    if values["mode"] == "sliding":
        where = paths["force"] if _within(paths["force"], prefix) else format_path(prefix, "force")
        inherited = "" if _within(paths["force"], prefix) else f" (inherited from {paths['force']})"
        mode_from = "" if _within(paths["mode"], prefix) else f" (mode from {paths['mode']})"
        if not force.is_free and force.value[1] != 0.0:
            reader.error(where, f"a sliding (frictionless) finger{mode_from} cannot carry a tangential force: "
                                f"f_y = {_fmt(force.value[1], 'N')}{inherited}; set f_y = 0 (eq. (19))")
            ok = False
        elif force.is_free and (not force.lower[1] <= 0.0 <= force.upper[1] or force.value[1] != 0.0):
            reader.error(where, f"a sliding (frictionless) finger{mode_from} cannot carry a tangential force: "
                                f"f_y must be 0 (eq. (19)); use init f_y = 0 and bounds containing 0, got init "
                                f"{_fmt(force.value[1])}, [min, max] = [{_fmt(force.lower[1])}, "
                                f"{_fmt(force.upper[1], 'N')}]{inherited}")
            ok = False
    if not ok:
        return _BAD
    spec = dict(stiffness=values["stiffness"], force=force, location=location, frame=frame,
                stiffness_angle=values["stiffness_angle"], mode=values["mode"], friction=values["friction"],
                tip_curvature=values["tip_curvature"])
    try:
        finger = FingerSpec(**spec)
    except GraspInputError as exc:
        return reader.from_exception(prefix, exc)
    return finger, paths


def _finger_key(prefix: str, paths: dict[str, str], name: str) -> str:
    """Key path of a finger's value: where the finger sets it, else ``fingers[i].<key>`` even when inherited."""
    path = paths.get(name, "<default>")
    if _within(path, prefix):
        return path
    return format_path(prefix, path.rsplit('.', 1)[-1] if path != '<default>' else name)


def _within(path: str, prefix: str) -> bool:
    """Whether key path ``path`` is ``prefix`` or below it (``fingers[1].x`` is below ``fingers[1]``,
    ``fingers[10].x`` is not)."""
    return path == prefix or path.startswith(prefix + ".") or path.startswith(prefix + "[")


def _check_consistency(reader: _Reader, problem: Problem, paths: list[dict[str, str]]) -> None:
    """Contradictions between fingers, shape and constraints, checked at the initial (or fixed) values."""
    cons = problem.constraints
    contacts: list[Any] = []
    for i, finger in enumerate(problem.fingers):
        prefix = format_path("fingers", i)
        try:
            contact = finger_contact(problem, i)
        except (GraspInputError, ValueError, ArithmeticError) as exc:
            field_name = getattr(exc, "field", "")
            if field_name == "object_curvature + finger_curvature":
                kappa_o = _initial_kappa_o(problem, i)
                message = f"kappa_o + kappa_f = {_fmt(exc.value, '1/m')} must be > 0 (eq. (4)): the fingertip would " \
                          "not touch the object at a single point"
                if kappa_o is not None:
                    message += (f"; the object's curvature here is kappa_o = {_fmt(kappa_o, '1/m')}, so the tip "
                                f"curvature must exceed {_fmt(-kappa_o, '1/m')}")
                    if kappa_o < 0:
                        message += f" (a tip radius below {_fmt(1 / -kappa_o, 'm')})"
                reader.error(_finger_key(prefix, paths[i], "tip_curvature"), message)
            else:
                key = format_path(prefix, "location") if finger.location is not None else prefix
                reader.from_exception(prefix, exc, default_key=key)
            contacts.append(None)
            continue
        contacts.append(contact)
        if contact.total_curvature * MAX_MAGNITUDE < 1.0:
            reader.error(_finger_key(prefix, paths[i], "tip_curvature"),
                         f"out of range: kappa_o + kappa_f = {contact.total_curvature!r} 1/m is too small (the "
                         f"relative radius 1/(kappa_o + kappa_f) must be at most {MAX_MAGNITUDE:g} m)")
        _check_location_range(reader, problem, i, paths[i])

        if finger.mode == "sliding" and cons.sliding_margin > 0 and _all_fixed(finger):
            from .mechanics import sliding_margin

            margin = sliding_margin(contact)
            if margin < cons.sliding_margin:
                reader.error(_finger_key(prefix, paths[i], "stiffness"),
                             f"this sliding finger's s'22 = {_fmt(margin, 'N/m')} (eq. (20), all values fixed) is "
                             f"below constraints.sliding_margin = {_fmt(cons.sliding_margin, 'N/m')}")

    if cons.min_contact_distance is not None:
        fixed = [i for i, f in enumerate(problem.fingers)
                 if contacts[i] is not None and (f.frame is not None or not f.location.is_free)]
        for a_pos, a in enumerate(fixed):
            for b in fixed[a_pos + 1:]:
                d = math.dist(contacts[a].position, contacts[b].position)
                if d < cons.min_contact_distance:
                    reader.error("constraints.min_contact_distance",
                                 f"fingers[{a}] and fingers[{b}] are fixed {_fmt(d, 'm')} apart, closer than "
                                 f"{_fmt(cons.min_contact_distance, 'm')}")


def _check_budgets(reader: _Reader, cons: Constraints, n_fingers: int) -> None:
    """Budgets and the minimum normal force against what the fingers' fixed values and bounds already need."""
    values = reader.finger_values
    for i, (_, f, paths) in sorted(values.items()):
        fmin = cons.min_normal_force
        strongest = -(f.lower or f.value)[0]
        if fmin > 0 and strongest < fmin:
            where = _finger_key(format_path("fingers", i), paths, "force") + (".min" if f.is_free else "")
            reader.error(where, f"the normal force -f_x can be at most {_fmt(strongest, 'N')}, below "
                                f"constraints.min_normal_force = {_fmt(fmin, 'N')}")
    if len(values) != n_fingers:
        return  # a finger without a valid stiffness/force: its error is reported, the sums would be wrong
    if cons.stiffness_budget is not None:
        least = sum(sum(s.lower or s.value) for s, _, _ in values.values())
        if least > cons.stiffness_budget:
            reader.error("constraints.stiffness_budget",
                         f"{_fmt(cons.stiffness_budget, 'N/m')} is below the {_fmt(least, 'N/m')} (sum of s_x + s_y) "
                         f"that the fingers' fixed stiffnesses and lower bounds already use")
    if cons.force_budget is not None:
        least = sum(max(cons.min_normal_force, -(f.upper or f.value)[0]) for _, f, _ in values.values())
        if least > cons.force_budget:
            reader.error("constraints.force_budget",
                         f"{_fmt(cons.force_budget, 'N')} is below the {_fmt(least, 'N')} (sum of normal forces -f_x) "
                         f"that the fingers' fixed forces, bounds and min_normal_force already need")


def _all_fixed(finger: FingerSpec) -> bool:
    return not (finger.stiffness.is_free or finger.force.is_free or finger.stiffness_angle.is_free
                or (finger.location is not None and finger.location.is_free))


def _initial_kappa_o(problem: Problem, i: int) -> float | None:
    finger = problem.fingers[i]
    if finger.frame is not None:
        return finger.frame[2]
    try:
        return float(problem.shape.curvature(finger.location.value[0]))
    except (GraspInputError, ValueError, ArithmeticError):  # only used to improve a message
        return None


def _check_location_range(reader: _Reader, problem: Problem, i: int, paths: dict[str, str]) -> None:
    """A free location must keep kappa_o + kappa_f > 0 over its whole range (checked on a fine grid)."""
    finger = problem.fingers[i]
    if finger.location is None or not finger.location.is_free:
        return
    lo, hi = finger.location.lower[0], finger.location.upper[0]
    shape = problem.shape
    if getattr(shape, "is_piecewise", False):
        t0, t1 = shape.piece_bounds(lo)
        start = shape.wrap(lo)
        if start + (hi - lo) > t1 + 1e-12 * shape.period:
            pieces = ", ".join(f"[{_fmt(a)}, {_fmt(b)}] {kind}" for a, b, kind in shape.pieces)
            reader.error(format_path("fingers", i, "location.max"),
                         f"the free location range [{_fmt(lo)}, {_fmt(hi)}] crosses a joint of the shape's pieces "
                         f"(min lies in [{_fmt(t0)}, {_fmt(t1)}]); the curvature jumps at a joint, so keep [min, max] "
                         f"inside one piece: {pieces}")
            return
    t = np.linspace(lo, hi, 201)
    try:
        kappa = np.asarray(problem.shape.curvature(t), dtype=float).reshape(-1)
    except (TypeError, ValueError):  # a shape that evaluates one parameter at a time
        kappa = np.array([float(problem.shape.curvature(float(v))) for v in t])
    if kappa.shape != t.shape:
        kappa = np.array([float(problem.shape.curvature(float(v))) for v in t])
    K = kappa + finger.tip_curvature
    if np.any(K <= 0):
        j = int(np.argmin(K))
        reader.error(format_path("fingers", i, "location"),
                     f"over [min, max] = [{_fmt(lo)}, {_fmt(hi)}] the object curvature reaches "
                     f"{_fmt(kappa[j], '1/m')} (at t = {_fmt(t[j])}), where kappa_o + kappa_f = {_fmt(K[j], '1/m')} "
                     f"<= 0: the fingertip (curvature {_fmt(finger.tip_curvature, '1/m')}) would not touch at one "
                     "point; narrow the range or use a more curved tip")


def problem_file_from_dict(data: Mapping[str, Any], *, source: str | None = None,
                           default_name: str = "problem", consistency: bool = True) -> ProblemFile:
    """Validate a problem given as a dict (the TOML schema) and build a :class:`ProblemFile`.

    Raises :class:`ProblemFileError` listing every problem found.
    """
    reader = _Reader(source)
    if not isinstance(data, Mapping):
        raise ProblemFileError(source, [FileIssue("", f"expected a table of keys, got {_describe(data)}")])
    issues = _scan(data)
    if issues:
        raise ProblemFileError(source, issues)
    raw = copy.deepcopy(dict(data))
    reader.check_keys(data, _TOP_KEYS, "", "the top level")

    name = default_name
    if "name" not in data and not (isinstance(default_name, str) and NAME_PATTERN.match(default_name)):
        reader.error("name", f"missing, and the default {str(default_name)[:40]!r}"
                             f"{'...' if len(str(default_name)) > 40 else ''} (from the file name) cannot name a "
                             "results folder: give name = \"...\" (letters, digits, '.', '_' and '-', starting "
                             "with a letter or digit, at most 100 characters)")
        name = _BAD
    if "name" in data:
        name = reader.string(data["name"], "name")
        if name is not _BAD and not NAME_PATTERN.match(name):
            reader.error("name", f"{name!r} cannot name a results folder: use letters, digits, '.', '_' and '-' "
                                 "only, starting with a letter or digit (at most 100 characters)")
            name = _BAD
    description = reader.string(data.get("description", ""), "description")

    obj = reader.table(data.get("object"), "object")
    shape, lc = (None, None) if obj in (None, _BAD) else _read_object(reader, obj)
    load = reader.table(data.get("load"), "load")
    load = load if load is _BAD else _read_load(reader, load)

    defaults_table = reader.table(data.get("finger_defaults"), "finger_defaults")
    defaults: dict[str, tuple[Any, str]] = {}
    if isinstance(defaults_table, Mapping):
        reader.check_keys(defaults_table, _FINGER_SHARED_KEYS, "finger_defaults", "[finger_defaults]")
        defaults = _read_shared(reader, defaults_table, "finger_defaults")

    fingers_raw = data.get("fingers")
    fingers: list[Any] = []
    paths: list[dict[str, str]] = []
    if fingers_raw is None:
        reader.error("fingers", "missing: a problem needs at least one [[fingers]] table")
    elif not isinstance(fingers_raw, (list, tuple)) or not fingers_raw:
        reader.error("fingers", f"expected an array of tables ([[fingers]]), at least one, got "
                                f"{_describe(fingers_raw)}")
    else:
        has_shape = shape is not None  # a _BAD shape counts as present: no extra "needs a shape" errors
        for i, finger_data in enumerate(fingers_raw):
            result = _read_finger(reader, finger_data, i, defaults, has_shape)
            if result is _BAD:
                fingers.append(_BAD)
                paths.append({})
            else:
                fingers.append(result[0])
                paths.append(result[1])

    constraints = reader.table(data.get("constraints"), "constraints")
    constraints = constraints if constraints is _BAD else _read_constraints(reader, constraints)
    solver = reader.table(data.get("solver"), "solver")
    solver = solver if solver is _BAD else _read_solver(reader, solver)
    study = data.get("study")
    if study is not None and not isinstance(study, Mapping):
        reader.error("study", f"expected a table ([study]), got {_describe(study)}")

    if consistency and isinstance(constraints, Constraints) and isinstance(fingers_raw, (list, tuple)):
        _check_budgets(reader, constraints, len(fingers_raw))

    parts = [name, description, shape, lc, load, constraints, solver, *fingers]
    if reader.issues or any(p is _BAD for p in parts) or not fingers:
        raise ProblemFileError(source, reader.issues or [FileIssue("", "invalid problem")])
    try:
        problem = Problem(fingers=tuple(fingers), shape=shape, load=load, characteristic_length=lc,
                          constraints=constraints, solver=solver, name=name, description=description,
                          source=source)
    except GraspInputError as exc:
        reader.from_exception("", exc)
        raise ProblemFileError(source, reader.issues) from None
    if consistency:
        _check_consistency(reader, problem, paths)
    if reader.issues:
        raise ProblemFileError(source, reader.issues)
    return ProblemFile(problem=problem, study=None if study is None else copy.deepcopy(dict(study)), raw=raw,
                       source=source)


def problem_from_dict(data: Mapping[str, Any], *, source: str | None = None, default_name: str = "problem",
                      consistency: bool = True) -> Problem:
    """A :class:`Problem` from a dict in the problem-file schema (e.g. ``tomllib.loads(text)``); the inverse of
    :func:`problem_to_dict`.

    ``consistency=False`` skips the checks that relate values to each other (budgets, minimum normal force and
    contact distance against the fixed values and bounds, a fixed sliding finger's s'22, the tip curvature along
    the shape): a stored result may be of a problem that is infeasible by them. Every value is still validated.
    Raises :class:`ProblemFileError` (a ``ValueError``) listing every problem found.
    """
    return problem_file_from_dict(data, source=source, default_name=default_name, consistency=consistency).problem


_TOML_POSITION = re.compile(r"\(at line (\d+), column (\d+)\)")


def _read_toml_text(text: str, source: str | None) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise ProblemFileError(source, [FileIssue("", "not valid TOML here: arrays or inline tables nested too "
                                                      f"deeply (more than {MAX_DEPTH} levels are never needed)")]) \
            from None
    except tomllib.TOMLDecodeError as exc:
        message = str(exc)
        match = _TOML_POSITION.search(message)
        line = column = None
        if match:
            line, column = int(match.group(1)), int(match.group(2))
            message = message[:match.start()].rstrip()
            lines = text.splitlines()
            if 1 <= line <= len(lines):
                message += f": {lines[line - 1].strip()!r}"
        elif "end of document" in message:
            message = message.replace("(at end of document)", "").rstrip() + " (at the end of the file)"
        issue = FileIssue("", f"not valid TOML: {message}", line, column)
        raise ProblemFileError(source, [issue]) from None


def problem_from_toml(text: str, *, source: str | None = None, default_name: str = "problem") -> ProblemFile:
    """Parse TOML text in the problem-file schema into a :class:`ProblemFile`."""
    return problem_file_from_dict(_read_toml_text(text, source), source=source, default_name=default_name)


def _read_file(path: str | Path) -> tuple[dict[str, Any], str]:
    path = Path(path)
    source = str(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ProblemFileError(source, [FileIssue("", "file not found")]) from None
    except IsADirectoryError:
        raise ProblemFileError(source, [FileIssue("", "is a directory, expected a .toml problem file")]) from None
    except OSError as exc:
        raise ProblemFileError(source, [FileIssue("", f"cannot read the file: {exc.strerror or exc}")]) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise ProblemFileError(source, [FileIssue("", "not valid TOML: the file is not UTF-8 text", line)]) from None
    return _read_toml_text(text, source), source


def load_problem_file(path: str | Path, *, overrides: Mapping[str, Any] | None = None) -> ProblemFile:
    """Read a TOML problem file: the :class:`Problem`, the raw ``[study]`` table and the raw file.

    ``name`` defaults to the file's stem. ``overrides`` sets values by key path before validation (see
    :func:`with_overrides`), e.g. ``{"solver.seed": 3}``. Raises :class:`ProblemFileError` (``ValueError``) listing
    every problem.
    """
    data, source = _read_file(path)
    issues = _scan(data)  # before anything copies the data (nesting)
    if issues:
        raise ProblemFileError(source, issues)
    if overrides:
        try:
            data = with_overrides(data, overrides)
        except KeyPathError as exc:
            key = exc.path if isinstance(exc.path, str) else ""
            raise ProblemFileError(source, [FileIssue(key, f"override: {exc.reason}")]) from None
    stem = re.sub(r"[^A-Za-z0-9._-]", "_", Path(path).stem).lstrip("._-") or "problem"
    return problem_file_from_dict(data, source=source, default_name=stem)


def load_problem(path: str | Path) -> Problem:
    """Read a TOML problem file into a :class:`Problem` (see :func:`load_problem_file`)."""
    return load_problem_file(path).problem


# ----------------------------------------------------------------------------------------------------- overrides

def with_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of a raw problem dict with values set at key paths (:mod:`graspopt.keypaths`), e.g.
    ``{"constraints.stiffness_budget": 3000.0, "fingers[1].friction": 0.3}``.

    Missing tables on the way are created (a finger index must exist). Raises
    :class:`graspopt.keypaths.KeyPathError` (a ``KeyError`` and a ``ValueError``) naming a bad path.
    """
    out = copy.deepcopy(dict(data))
    for path, value in overrides.items():
        set_path(out, path, value)
    return out


# ----------------------------------------------------------------------------------------------------- writing

def _variable_to_toml(var: Variable, scalar: bool) -> Any:
    def simplify(values):
        return values[0] if scalar else list(values)

    if not var.is_free:
        return simplify(var.value)
    return {"init": simplify(var.value), "min": simplify(var.lower), "max": simplify(var.upper)}


def problem_to_dict(problem: Problem) -> dict[str, Any]:
    """The problem in the problem-file schema (plain dicts, lists and numbers, as ``tomllib`` reads the file):
    the inverse of :func:`problem_from_dict` (``problem_from_dict(problem_to_dict(p)) == p``; ``source`` is not
    part of the schema). Needs ``shape.to_dict()`` for a problem with a shape."""
    if not isinstance(problem, Problem):
        raise TypeError(f"problem_to_dict: expected a graspopt Problem, got {type(problem).__name__}")
    data: dict[str, Any] = {"name": problem.name}
    if problem.description:
        data["description"] = problem.description
    obj: dict[str, Any] = {}
    if problem.shape is not None:
        to_dict = getattr(problem.shape, "to_dict", None)
        if to_dict is None:
            raise TypeError(f"cannot write the shape {type(problem.shape).__name__}: it has no to_dict()")
        obj.update(_plain(to_dict()))
    if problem.characteristic_length is not None:
        obj["characteristic_length"] = problem.characteristic_length
    if obj:
        data["object"] = obj
    data["load"] = problem.load.to_dict()
    fingers = []
    for finger in problem.fingers:
        entry: dict[str, Any] = {}
        if finger.location is not None:
            entry["location"] = _variable_to_toml(finger.location, scalar=True)
        else:
            (px, py), angle, kappa_o = finger.frame
            entry.update(position=[px, py], angle=angle, object_curvature=kappa_o)
        entry["mode"] = finger.mode
        entry["friction"] = finger.friction
        entry["tip_curvature"] = finger.tip_curvature
        entry["stiffness_angle"] = _variable_to_toml(finger.stiffness_angle, scalar=True)
        entry["stiffness"] = _variable_to_toml(finger.stiffness, scalar=False)
        entry["force"] = _variable_to_toml(finger.force, scalar=False)
        fingers.append(entry)
    data["fingers"] = fingers
    data["constraints"] = {k: v for k, v in problem.constraints.to_dict().items() if v is not None}
    data["solver"] = problem.solver.to_dict()
    return data


#: The former name of :func:`problem_to_dict`.
problem_to_file_dict = problem_to_dict


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        value = float(value)
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


_TOML_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _toml_string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped (TOML 1.0, section String)."""
    out = []
    for char in text:
        if char in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[char])
        elif ord(char) < 0x20 or ord(char) == 0x7F:
            out.append(f"\\u{ord(char):04X}")
        else:
            out.append(char)
    return '"' + "".join(out) + '"'


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else _toml_string(key)


def _dump_table(lines: list[str], data: Mapping[str, Any]) -> None:
    for key, value in data.items():
        lines.append(f"{_toml_key(key)} = {_toml_value(value)}")


def problem_to_toml(problem: Problem, *, study: Mapping[str, Any] | None = None) -> str:
    """The problem as TOML text in the problem-file schema (read back by :func:`problem_from_toml`)."""
    data = problem_to_dict(problem)
    lines = ["# graspopt problem file, written by graspopt.problem_file.problem_to_toml"]
    scalars = {k: v for k, v in data.items() if not isinstance(v, (Mapping, list))}
    _dump_table(lines, scalars)
    for section in ("object", "load"):
        if section in data:
            lines += ["", f"[{section}]"]
            _dump_table(lines, data[section])
    for finger in data["fingers"]:
        lines += ["", "[[fingers]]"]
        _dump_table(lines, finger)
    for section in ("constraints", "solver"):
        lines += ["", f"[{section}]"]
        _dump_table(lines, data[section])
    if study:
        _dump_nested(lines, "study", _plain(study))
    return "\n".join(lines) + "\n"


def _dump_nested(lines: list[str], name: str, data: Mapping[str, Any]) -> None:
    lines += ["", f"[{name}]"]
    nested = {}
    for key, value in data.items():
        if isinstance(value, Mapping):
            nested[key] = value
        else:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, value in nested.items():
        _dump_nested(lines, f"{name}.{_toml_key(key)}", value)
