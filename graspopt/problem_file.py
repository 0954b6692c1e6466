"""Problem files: a grasp design problem described once in TOML, read into a :class:`graspopt.problem.Problem`.

The schema is documented key by key in ``docs/problem_files.md``; the catalog in ``problems/`` holds examples.
In short (SI units throughout: m, rad, N, N/m, 1/m)::

    name = "ellipse-three-fingers"            # names the results folder
    [object]                                  # the shape (graspopt.shapes.shape_from_dict) + characteristic_length
    [load]                                    # dead load: force (N), point (m), moment (N m)
    [finger_defaults]                         # mode, friction, tip_curvature | tip_radius, stiffness_angle, ...
    [[fingers]]                               # location (shape parameter) or position/angle/object_curvature
    [constraints]                             # min_normal_force, budgets, sliding_margin, min_contact_distance
    [solver]                                  # multistart, seed, tol, max_iter, method, strategy, max_starts
    [robust]                                  # tolerances = { stiffness_x = "10%", ... }: robust design
    [study]                                   # reserved for batch studies: kept raw, not validated here

A number (or an array of numbers) is a fixed value; a table ``{ init = ..., min = ..., max = ... }`` is a free
design variable (``init`` defaults to the midpoint of the bounds).

Bad input never produces a traceback: every problem found in a file is collected and reported together in one
:class:`ProblemFileError` (a ``ValueError``) whose ``errors`` list holds :class:`FileIssue` entries, each naming the
key path (``fingers[2].stiffness``, 0-based like Python) and what was expected.
"""

from __future__ import annotations

import copy
import difflib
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
    SOLVER_METHODS,
    SOLVER_STRATEGIES,
    Constraints,
    FingerSpec,
    Problem,
    SolverOptions,
    Variable,
)
from .problem_checks import MAX_MAGNITUDE, _check_budgets, _check_consistency, _fmt, _within
from .problem_errors import MAX_DEPTH, MIN_OBJECT_MAGNITUDE, FileIssue, ProblemFileError, _describe, _scan  # noqa: F401
from .problem_writer import problem_to_dict, problem_to_file_dict, problem_to_toml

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



_TOP_KEYS = ("name", "description", "object", "load", "finger_defaults", "fingers", "constraints", "solver", "study",
             "robust")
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


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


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
    from . import shapes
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
    for name, choices in (("method", SOLVER_METHODS), ("strategy", SOLVER_STRATEGIES)):
        if name in data:
            values[name] = reader.string(data[name], f"solver.{name}", choices=choices)
    if "max_starts" in data:
        values["max_starts"] = reader.integer(data["max_starts"], "solver.max_starts", minimum=1)
    if _BAD in values.values():
        return _BAD
    try:
        return SolverOptions(**values)
    except GraspInputError as exc:
        return reader.from_exception("solver", exc)


def _read_robust(reader: _Reader, data: Mapping[str, Any] | None):
    """The ``[robust]`` table (docs/robust.md): ``tolerances = { name or "fingers[k].name" = number | "p%" }`` and
    the search settings of :class:`graspopt.tolerances.RobustSpec`; None without the table."""
    if data is None:
        return None
    from .tolerances import RobustSpec, _split_key, parse_tolerance

    settings = tuple(k for k in RobustSpec.__dataclass_fields__ if k != "tolerances")
    reader.check_keys(data, ("tolerances", *settings), "robust", "[robust]")
    values: dict[str, Any] = {}
    tolerances = reader.table(data.get("tolerances"), "robust.tolerances", required=True)
    if isinstance(tolerances, Mapping):
        ok = True
        for key, value in tolerances.items():
            try:
                _split_key(str(key))
                parse_tolerance(str(key), value)
            except GraspInputError as exc:
                reader.error(f"robust.tolerances.{key}", f"{exc.reason} (got {value!r})")
                ok = False
        if ok:
            values["tolerances"] = dict(tolerances)
    for name in settings:
        if name in data:
            if name == "rtol":
                values[name] = reader.number(data[name], "robust.rtol", minimum=0.0, strict_minimum=True)
            else:
                values[name] = reader.integer(data[name], f"robust.{name}",
                                              minimum=None if name == "seed" else (1 if name == "max_rounds" else 0))
    if _BAD in values.values() or tolerances is _BAD or "tolerances" not in values:
        return _BAD
    try:
        return RobustSpec(**values)
    except GraspInputError as exc:
        return reader.from_exception("", exc)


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


def _read_name(reader: _Reader, data: Mapping[str, Any], default_name: str):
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
    return name


def _read_object_section(reader: _Reader, data: Mapping[str, Any]):
    """(shape, characteristic length) of the [object] table of ``data``."""
    obj = reader.table(data.get("object"), "object")
    return (None, None) if obj in (None, _BAD) else _read_object(reader, obj)


def _read_section(reader: _Reader, data: Mapping[str, Any], name: str, read):
    """``read(reader, table)`` of the table ``data[name]`` (None when absent), or _BAD when it is not a table."""
    table = reader.table(data.get(name), name)
    return table if table is _BAD else read(reader, table)


def _read_defaults(reader: _Reader, data: Mapping[str, Any]) -> dict[str, tuple[Any, str]]:
    table = reader.table(data.get("finger_defaults"), "finger_defaults")
    if not isinstance(table, Mapping):
        return {}
    reader.check_keys(table, _FINGER_SHARED_KEYS, "finger_defaults", "[finger_defaults]")
    return _read_shared(reader, table, "finger_defaults")


def _read_fingers(reader: _Reader, fingers_raw: Any, defaults: dict[str, tuple[Any, str]], has_shape: bool):
    """(fingers, their key paths) of the [[fingers]] array: a finger that failed is _BAD with paths {}."""
    fingers: list[Any] = []
    paths: list[dict[str, str]] = []
    if fingers_raw is None:
        reader.error("fingers", "missing: a problem needs at least one [[fingers]] table")
    elif not isinstance(fingers_raw, (list, tuple)) or not fingers_raw:
        reader.error("fingers", f"expected an array of tables ([[fingers]]), at least one, got "
                                f"{_describe(fingers_raw)}")
    else:
        for i, finger_data in enumerate(fingers_raw):
            result = _read_finger(reader, finger_data, i, defaults, has_shape)
            fingers.append(_BAD if result is _BAD else result[0])
            paths.append({} if result is _BAD else result[1])
    return fingers, paths


def _assemble(reader: _Reader, parts: Mapping[str, Any], source: str | None, *, consistency: bool,
              n_fingers: int | None, check_consistency: bool = True) -> Problem:
    """The budgets, the :class:`Problem` of the parts read, and the consistency checks; raises
    :class:`ProblemFileError` with every issue of ``reader``. ``n_fingers``: the length of the [[fingers]] array
    (None when it is not an array)."""
    constraints = parts["constraints"]
    if consistency and isinstance(constraints, Constraints) and n_fingers is not None:
        _check_budgets(reader, constraints, n_fingers)
    fingers = parts["fingers"]
    values = [parts[k] for k in ("name", "description", "shape", "lc", "load", "constraints", "solver", "robust")]
    if reader.issues or any(p is _BAD for p in (*values, *fingers)) or not fingers:
        raise ProblemFileError(source, reader.issues or [FileIssue("", "invalid problem")])
    try:
        problem = Problem(fingers=tuple(fingers), shape=parts["shape"], load=parts["load"],
                          characteristic_length=parts["lc"], constraints=constraints, solver=parts["solver"],
                          name=parts["name"], description=parts["description"], source=source,
                          robust=parts["robust"])
    except GraspInputError as exc:
        reader.from_exception("", exc)
        raise ProblemFileError(source, reader.issues) from None
    if consistency and check_consistency:
        _check_consistency(reader, problem, parts["paths"])
    if reader.issues:
        raise ProblemFileError(source, reader.issues)
    return problem


def _read_parts(reader: _Reader, data: Mapping[str, Any], default_name: str) -> dict[str, Any]:
    """Every section of a problem dict, in the order the reader reports issues."""
    reader.check_keys(data, _TOP_KEYS, "", "the top level")
    parts: dict[str, Any] = {"name": _read_name(reader, data, default_name),
                             "description": reader.string(data.get("description", ""), "description")}
    parts["shape"], parts["lc"] = _read_object_section(reader, data)
    parts["load"] = _read_section(reader, data, "load", _read_load)
    parts["defaults"] = _read_defaults(reader, data)
    # a _BAD shape counts as present: no extra "needs a shape" errors
    parts["fingers"], parts["paths"] = _read_fingers(reader, data.get("fingers"), parts["defaults"],
                                                     parts["shape"] is not None)
    parts["constraints"] = _read_section(reader, data, "constraints", _read_constraints)
    parts["solver"] = _read_section(reader, data, "solver", _read_solver)
    parts["robust"] = _read_section(reader, data, "robust", _read_robust)
    study = data.get("study")
    if study is not None and not isinstance(study, Mapping):
        reader.error("study", f"expected a table ([study]), got {_describe(study)}")
    return parts


def _n_fingers(data: Mapping[str, Any]) -> int | None:
    fingers = data.get("fingers")
    return len(fingers) if isinstance(fingers, (list, tuple)) else None


def problem_file_from_dict(data: Mapping[str, Any], *, source: str | None = None, default_name: str = "problem",
                           consistency: bool = True,
                           substituted: Mapping[tuple[str | int, ...], Any] | None = None) -> ProblemFile:
    """Validate a problem given as a dict (the TOML schema) and build a :class:`ProblemFile`.

    ``substituted``, the fast path of a study's case (:func:`graspopt.study.case_problem`): ``data`` differs from a
    dict whose structural scan found nothing only by these values (key path tokens -> value), so only they are
    scanned, each at its key path, and ``raw`` is {} (no copy); the same problem and errors otherwise.
    Raises :class:`ProblemFileError` listing every problem found.
    """
    reader = _Reader(source)
    if not isinstance(data, Mapping):
        raise ProblemFileError(source, [FileIssue("", f"expected a table of keys, got {_describe(data)}")])
    issues = _scan(data) if substituted is None else [i for t, v in substituted.items() for i in _scan(v, tuple(t))]
    if issues:
        raise ProblemFileError(source, issues if substituted is None else _scan(data) or issues)  # full scan order
    raw = copy.deepcopy(dict(data)) if substituted is None else {}
    parts = _read_parts(reader, data, default_name)
    problem = _assemble(reader, parts, source, consistency=consistency, n_fingers=_n_fingers(data))
    study = data.get("study")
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


