"""Writing problems in the problem-file schema: :func:`problem_to_dict` (the inverse of
:func:`graspopt.problem_file.problem_from_dict`) and :func:`problem_to_toml` (a valid problem file).

Part of :mod:`graspopt.problem_file`, which re-exports both.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from .problem import (
    Problem,
    Variable,
)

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
    if problem.robust is not None:
        data["robust"] = problem.robust.to_dict()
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
    for section in ("constraints", "solver", "robust"):
        if section in data:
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
