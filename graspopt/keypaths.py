"""Key paths: the one spelling of a place in a problem file, e.g. ``fingers[1].stiffness[0]``.

A key path is what a user sees in every error message and label, what ``--set KEY=VALUE`` and ``[study]``
parameters take, and what is written in results tables. Keys are TOML bare keys (letters, digits, ``_``; not
starting with a digit) joined by ``.``; array indices are written ``[k]``, numbered from 0 as in Python and in the
order of the file (``fingers[0]`` is the first ``[[fingers]]`` table). Examples::

    constraints.stiffness_budget      object.semi_axes[1]      fingers[2].stiffness.min[0]

:func:`format_path` writes one, :func:`parse_path` reads one back (its inverse); :func:`get_path` /
:func:`set_path` read and write a raw problem dict (plain dicts and lists) at a key path. Every failure is a
:class:`KeyPathError`.
"""

from __future__ import annotations

import copy
import numbers
import re
from collections.abc import Mapping, Sequence
from typing import Any

from .model import GraspInputError

__all__ = ["KeyPathError", "format_path", "parse_path", "get_path", "set_path", "walk", "MAX_PATH_LENGTH"]

#: Longest key path accepted (characters): far beyond any real one, short enough to keep messages readable.
MAX_PATH_LENGTH = 1000

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")
_INDEX = re.compile(r"\[(\d+)\]")


class KeyPathError(GraspInputError, KeyError):
    """A key path is malformed, or does not lead anywhere in the data. ``path`` is the key path (as given),
    ``reason`` says what is wrong. A :class:`graspopt.model.GraspInputError` (so a ``ValueError``) and a
    ``KeyError``."""

    def __init__(self, path: Any, reason: str):
        self.path = path
        super().__init__("key path", path, reason)
        named = isinstance(path, str) and path and path not in reason
        self.args = (f"{path}: {reason}" if named else reason,)

    def __str__(self) -> str:
        return str(self.args[0])


def format_path(*parts: str | int) -> str:
    """The key path of ``parts``: strings are keys (or key paths) joined by ``.``, integers are 0-based indices.

    ``format_path("fingers", 1, "stiffness", 0) == "fingers[1].stiffness[0]"``;
    ``format_path("fingers[1]", "force") == "fingers[1].force"``.
    """
    out = ""
    for part in parts:
        if isinstance(part, bool) or not isinstance(part, (str, numbers.Integral)):
            raise TypeError(f"format_path: a key path part must be a str or an int, got {type(part).__name__}")
        if isinstance(part, numbers.Integral):
            if part < 0:
                raise KeyPathError(out, f"index {part} is negative (indices count from 0)")
            if not out:
                raise KeyPathError(str(part), "a key path starts with a key, not an index")
            out += f"[{int(part)}]"
        elif part:
            out = f"{out}.{part}" if out else part
    return out


def parse_path(path: Any) -> tuple[str | int, ...]:
    """``"fingers[1].stiffness.max[0]"`` -> ``("fingers", 1, "stiffness", "max", 0)``; the inverse of
    :func:`format_path`. Raises :class:`KeyPathError` naming the first malformed part."""
    if not isinstance(path, str) or not path:
        raise KeyPathError(path, f"expected a key path such as 'fingers[0].location.init', got {path!r}")
    if len(path) > MAX_PATH_LENGTH:
        raise KeyPathError(path[:40] + "...",
                           f"a key path of {len(path)} characters is too long (at most {MAX_PATH_LENGTH})")
    tokens: list[str | int] = []
    for part in path.split("."):
        match = _PART.fullmatch(part)
        if not match:
            raise KeyPathError(path, f"{part!r} in {path!r} is not a key: expected name or name[index] "
                                     "(0-based), parts separated by '.'")
        tokens.append(match.group(1))
        tokens.extend(int(k) for k in _INDEX.findall(match.group(2)))
    return tuple(tokens)


def _tokens(path: str | Sequence[str | int]) -> tuple[str | int, ...]:
    return parse_path(path) if isinstance(path, str) else parse_path(format_path(*path))


def _kind(value: Any) -> str:
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list):
        return f"an array of {len(value)}"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, numbers.Real):
        return "a number"
    return f"a {type(value).__name__}"


def walk(data: Any, path: str | Sequence[str | int], *, create: bool) -> tuple[Any, str | int]:
    """The container holding the last part of ``path`` and that part. With ``create``, missing tables on the way
    are created in place (a missing last key is always allowed). Raises :class:`KeyPathError`."""
    tokens = _tokens(path)
    text = format_path(*tokens)
    node = data
    for n, token in enumerate(tokens):
        here = format_path(*tokens[:n]) or "the top level"
        last = n == len(tokens) - 1
        if isinstance(token, int):
            if not isinstance(node, list):
                raise KeyPathError(text, f"{here} is {_kind(node)}, not an array: [{token}] cannot index it")
            if token >= len(node):
                raise KeyPathError(text, f"{here} has {len(node)} entr{'y' if len(node) == 1 else 'ies'}, so "
                                         f"index [{token}] does not exist ({format_path(*tokens[:n + 1])} does "
                                         "not exist; indices are 0-based)")
        else:
            if not isinstance(node, Mapping):
                raise KeyPathError(text, f"{here} is {_kind(node)}, not a table: it has no key {token!r}")
            if token not in node and not last:
                following = tokens[n + 1]
                if isinstance(following, int) or not create:
                    raise KeyPathError(text, f"{format_path(*tokens[:n + 1])} is not in the problem file, so "
                                             f"{format_path(*tokens[:n + 2])} cannot be set")
                node[token] = {}
        if last:
            return node, token
        node = node[token]
    raise KeyPathError(text, "empty key path")  # pragma: no cover - parse_path never returns ()


def get_path(data: Any, path: str | Sequence[str | int]) -> Any:
    """The value at a key path of a raw dict. Raises :class:`KeyPathError` naming the path."""
    node, token = walk(data, path, create=False)
    if isinstance(token, str) and token not in node:
        raise KeyPathError(format_path(*_tokens(path)), "is not in the problem file")
    return node[token]


def set_path(data: dict[str, Any], path: str | Sequence[str | int], value: Any) -> None:
    """Set ``value`` (deep-copied) at a key path of a raw dict, in place; missing tables on the way are created.
    Raises :class:`KeyPathError` when an array index is out of range or a non-table is in the way."""
    node, token = walk(data, path, create=True)
    node[token] = copy.deepcopy(value)
