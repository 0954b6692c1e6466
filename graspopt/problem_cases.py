"""The problems of a study's cases, read fast: dicts that differ from one valid problem dict at a few key paths.

:class:`CaseReader` reads the base dict once, section by section with the reader of :mod:`graspopt.problem_file`,
and a case re-reads only the sections its substituted values touch; whenever it finds an issue or cannot tell that
it builds the full reader's problem, the caller reads the case in full (:func:`graspopt.study.case_problem`), so a
case's problem and errors are always the full reader's. Part of :mod:`graspopt.problem_file`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from .problem import Constraints, FingerSpec, Problem
from .problem_checks import same_check_inputs
from .problem_errors import FileIssue, ProblemFileError, _describe, _scan
from .problem_file import (
    _BAD,
    _assemble,
    _n_fingers,
    _read_constraints,
    _read_defaults,
    _read_finger,
    _read_load,
    _read_object_section,
    _read_parts,
    _read_robust,
    _read_section,
    _read_solver,
    _Reader,
)

__all__ = ["CaseReader"]

#: The top-level tables a :class:`CaseReader` re-reads on their own (a key path starting elsewhere, e.g. at
#: ``name`` or ``description``, is read by the full reader).
_CASE_SECTIONS = ("object", "load", "finger_defaults", "constraints", "solver", "robust")


class CaseReader:
    """Reads the problems of a study's cases fast: dicts that differ from one valid base dict only at a few key
    paths (:func:`graspopt.study.case_problem_dict`).

    The base dict is read once, section by section. A case re-reads only the sections its key paths touch, with
    the reader's own functions (the same values, coercions, defaults inherited from [finger_defaults]: a finger
    whose table or defaults changed is read again), reuses the base's parts for the rest, and builds the
    :class:`Problem` with its validation; the consistency checks (:mod:`graspopt.problem_checks`) run again unless
    their inputs (the fingers but their friction and bounds, the shape, ``sliding_margin``,
    ``min_contact_distance``) are the base's. :meth:`read` returns
    None, and the caller reads the case in full, whenever the fast path finds an issue (the full reader then reports
    it: the same errors, in its order) or cannot tell that it builds the full reader's problem (a key path outside
    :data:`_CASE_SECTIONS` and ``fingers[k]``, a changed number of fingers, a shape that appears or goes away).
    """

    def __init__(self, data: Mapping[str, Any], *, source: str | None = None, default_name: str = "problem"):
        """Read the base dict ``data``; raises :class:`ProblemFileError` when it is not a valid problem (or its
        structural scan finds something: only values a case substitutes are scanned)."""
        if not isinstance(data, Mapping):
            raise ProblemFileError(source, [FileIssue("", f"expected a table of keys, got {_describe(data)}")])
        issues = _scan(data)
        if issues:
            raise ProblemFileError(source, issues)
        reader = _Reader(source)
        self.source = source
        self.parts = _read_parts(reader, data, default_name)
        self.problem = _assemble(reader, self.parts, source, consistency=True, n_fingers=_n_fingers(data))
        self.finger_values = dict(reader.finger_values)
        self._moded: dict[str, tuple[FingerSpec, ...]] = {}

    def read(self, data: Mapping[str, Any], substituted: Mapping[tuple[str | int, ...], Any],
             mode: str = "as_given") -> Problem | None:
        """The problem of ``data`` (the base dict with ``substituted``: key path tokens -> value), every finger in
        ``mode`` unless "as_given" (:meth:`Problem.with_modes`); None: read it with the full reader."""
        sections: set[str] = set()
        changed: set[int] = set()
        for tokens, value in substituted.items():
            head = tokens[0] if tokens else None
            if head in _CASE_SECTIONS:
                sections.add(head)
            elif head == "fingers" and len(tokens) >= 2 and isinstance(tokens[1], int):
                changed.add(tokens[1])
            else:
                return None
            if _scan(value, tuple(tokens)):
                return None
        base = self.parts
        fingers_raw = data.get("fingers")
        if (not isinstance(fingers_raw, (list, tuple)) or len(fingers_raw) != len(base["fingers"])
                or not changed <= set(range(len(fingers_raw)))):
            return None
        reader = _Reader(self.source)
        parts = dict(base)
        if "object" in sections:
            parts["shape"], parts["lc"] = _read_object_section(reader, data)
            if (parts["shape"] is None) != (base["shape"] is None):
                return None
        if "load" in sections:
            parts["load"] = _read_section(reader, data, "load", _read_load)
        if "finger_defaults" in sections:
            parts["defaults"] = _read_defaults(reader, data)
            changed = set(range(len(fingers_raw)))
        if changed:
            reader.finger_values = {i: v for i, v in self.finger_values.items() if i not in changed}
            fingers, paths = list(base["fingers"]), list(base["paths"])
            for i in sorted(changed):
                result = _read_finger(reader, fingers_raw[i], i, parts["defaults"], parts["shape"] is not None)
                if result is _BAD:
                    return None
                fingers[i], paths[i] = result
            parts["fingers"], parts["paths"] = fingers, paths
            # in finger order, as the full reader fills it (the budgets sum over it: the same rounding)
            reader.finger_values = dict(sorted(reader.finger_values.items()))
        else:
            reader.finger_values = self.finger_values
        for name, read in (("constraints", _read_constraints), ("solver", _read_solver), ("robust", _read_robust)):
            if name in sections:
                parts[name] = _read_section(reader, data, name, read)
        if reader.issues:
            return None
        cons, cons0 = parts["constraints"], base["constraints"]
        # the consistency checks read the fingers (not their friction or bounds: same_check_inputs), the shape,
        # sliding_margin and min_contact_distance: when those are the base's, which passed, they pass again
        same = (parts["shape"] is base["shape"] and isinstance(cons, Constraints)
                and cons.sliding_margin == cons0.sliding_margin
                and cons.min_contact_distance == cons0.min_contact_distance
                and all(same_check_inputs(parts["fingers"][i], base["fingers"][i]) for i in changed))
        try:
            problem = _assemble(reader, parts, self.source, consistency=True, n_fingers=len(fingers_raw),
                                check_consistency=not same)
        except ProblemFileError:
            return None
        if mode == "as_given":
            return problem
        if changed:
            return problem.with_modes(mode)
        moded = self._moded.get(mode)
        if moded is None:
            moded = self._moded[mode] = self.problem.with_modes(mode).fingers
        return dataclasses.replace(problem, fingers=moded)
