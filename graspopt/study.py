"""Batch studies, the plan: the ``[study]`` table of a problem file, its cases and their stable ids.

A study varies values of a problem file at key paths (``finger_defaults.friction``, ``object.semi_axes[1]``,
``fingers[0].location.init``, ...) and runs every combination in one or more contact modes. A *case* is the raw
problem dict with the study's values substituted at the key paths, read by
:func:`graspopt.problem_file.problem_from_dict`, then (for the modes ``rolling``/``sliding``) turned into all
fingers rolling or all sliding with :meth:`graspopt.problem.Problem.with_modes`. The schema is documented in
``docs/batch.md``::

    [study]
    name = "friction-sweep"          # names results/<name>/; default the problem's name
    combine = "grid"                 # "grid" (cartesian product) or "zip" (element-wise)
    modes = ["rolling", "sliding"]   # any of "rolling", "sliding", "as_given"; default ["as_given"]
    multistart = 1                   # starts per case; default the problem's [solver] multistart
    seed = 0                         # seed of the uniform samples

    [[study.parameters]]
    path = "finger_defaults.friction"
    linspace = [0.2, 1.0, 5]         # or values = [...], or uniform = [lo, hi] with samples = N

Every case has an id derived from its values and mode only (:func:`case_id`), so a study resumes case by case and
a larger sweep reuses the cases it shares with a smaller one. This module only plans; :mod:`graspopt.batch` runs.
"""

from __future__ import annotations

import copy
import difflib
import functools
import hashlib
import itertools
import json
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .keypaths import KeyPathError, _kind, format_path, get_path, parse_path, set_path, walk
from .problem import Problem
from .problem_cases import CaseReader
from .problem_file import (
    NAME_PATTERN,
    FileIssue,
    ProblemFileError,
    _scan,
    load_problem_file,
    problem_file_from_dict,
)

__all__ = [
    "STUDY_MODES",
    "MAX_CASES",
    "StudyError",
    "StudyParameter",
    "Study",
    "Case",
    "StudyPlan",
    "parse_key_path",
    "format_key_path",
    "get_at_path",
    "set_at_path",
    "parse_study",
    "plan_cases",
    "case_id",
    "case_problem_dict",
    "case_problem",
    "case_reader",
    "base_scan_clean",
    "plan_study",
    "load_study",
]

#: Largest number of cases a study may plan unless the caller allows more (``max_cases``, ``--max-cases``).
MAX_CASES = 100_000

#: The modes a study can run: every finger rolling, every finger sliding, or each finger as in the file.
STUDY_MODES = ("rolling", "sliding", "as_given")
_COMBINE = ("grid", "zip")
_STUDY_KEYS = ("name", "description", "combine", "modes", "multistart", "seed", "parameters")
_PARAMETER_KEYS = ("path", "label", "values", "linspace", "uniform", "samples")
_GENERATORS = ("values", "linspace", "uniform")


class StudyError(ProblemFileError):
    """The ``[study]`` table (or a case it generates) was rejected. ``errors`` lists :class:`FileIssue` entries
    whose ``key`` is the key path in the file (``study.parameters[1].linspace``)."""


# ----------------------------------------------------------------------------------------------------- key paths

def parse_key_path(path: str) -> tuple[str | int, ...]:
    """``"fingers[1].stiffness.max[0]"`` -> ``("fingers", 1, "stiffness", "max", 0)``
    (:func:`graspopt.keypaths.parse_path`; a string's tokens are cached: a study parses its few paths per case)."""
    return _parse_cached(path) if isinstance(path, str) else parse_path(path)


@functools.lru_cache(maxsize=4096)
def _parse_cached(path: str) -> tuple[str | int, ...]:
    return parse_path(path)


def format_key_path(tokens: Sequence[str | int]) -> str:
    """Inverse of :func:`parse_key_path` (:func:`graspopt.keypaths.format_path`)."""
    return format_path(*tokens)


get_at_path = get_path
set_at_path = set_path


# ----------------------------------------------------------------------------------------------------- the spec

@dataclass(frozen=True)
class StudyParameter:
    """One varied value of a study.

    Attributes:
        path: key path in the problem file (``fingers[0].location.init``).
        values: the values it takes, in order (numbers, or any TOML value such as an array ``[0.0, -2.0]``).
        label: short name for CSV columns and figure files (default: ``path``).
        kind: how the values were given: "values", "linspace" or "uniform".
    """

    path: str
    values: tuple[Any, ...]
    label: str
    kind: str

    @property
    def tokens(self) -> tuple[str | int, ...]:
        return parse_key_path(self.path)


@dataclass(frozen=True)
class Study:
    """A parsed ``[study]`` table.

    Attributes:
        name: names the results folder ``results/<name>/``.
        parameters: the varied values (:class:`StudyParameter`), in file order.
        combine: "grid" (cartesian product, the last parameter varies fastest) or "zip" (element-wise).
        modes: modes to run, each of :data:`STUDY_MODES`.
        multistart: starts per case, or None for the problem's ``[solver] multistart``.
        seed: seed of the ``uniform`` samples (the solves use the problem's ``[solver] seed``).
        description: free text.
        spec: the table as given (for the results database).
    """

    name: str
    parameters: tuple[StudyParameter, ...] = ()
    combine: str = "grid"
    modes: tuple[str, ...] = ("as_given",)
    multistart: int | None = None
    seed: int = 0
    description: str = ""
    spec: dict[str, Any] = field(default_factory=dict, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The study table as plain values."""
        return {
            "name": self.name,
            "description": self.description,
            "combine": self.combine,
            "modes": list(self.modes),
            "multistart": self.multistart,
            "seed": self.seed,
            "parameters": [{"path": p.path, "label": p.label, "kind": p.kind, "values": list(p.values)}
                           for p in self.parameters],
            "spec": self.spec,
        }


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _is_integer(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _unknown_keys(issues: list[FileIssue], data: Mapping[str, Any], allowed: Sequence[str], prefix: str,
                  what: str) -> None:
    for name in data:
        if name in allowed:
            continue
        message = f"unknown key in {what}"
        close = difflib.get_close_matches(str(name), list(allowed), n=1, cutoff=0.6)
        message += f"; did you mean {close[0]!r}?" if close else f"; allowed keys: {', '.join(allowed)}"
        issues.append(FileIssue(format_path(prefix, name), message))


def _uniform_sample(seed: int, path: str, i: int) -> float:
    """A number in [0, 1) determined by (seed, path, i) alone: SHA-256 based, the same on every platform and
    numpy version, and independent of the other parameters of the study."""
    digest = hashlib.sha256(f"graspopt-study|{seed}|{path}|{i}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2.0**64


def _parse_parameter(issues: list[FileIssue], data: Any, key: str, seed: int,
                     max_cases: int = MAX_CASES) -> StudyParameter | None:
    if not isinstance(data, Mapping):
        issues.append(FileIssue(key, f"expected a table ([[study.parameters]]) with path and values, "
                                     f"got {_kind(data)}"))
        return None
    start = len(issues)
    _unknown_keys(issues, data, _PARAMETER_KEYS, key, "[[study.parameters]]")
    path = data.get("path")
    if path is None:
        issues.append(FileIssue(format_path(key, "path"),
                                "missing: the key path to vary, e.g. 'finger_defaults.friction'"))
    elif not isinstance(path, str):
        issues.append(FileIssue(format_path(key, "path"), f"expected a key path string, got {_kind(path)}"))
        path = None
    else:
        try:
            tokens = parse_key_path(path)
        except KeyPathError as exc:
            issues.append(FileIssue(format_path(key, "path"), exc.reason))
            path = None
        else:
            if tokens[0] in ("study", "name"):
                issues.append(FileIssue(format_path(key, "path"), f"{path!r}: a study cannot vary {tokens[0]!r}"))
                path = None
    label = data.get("label", path)
    if "label" in data and (not isinstance(label, str) or not label):
        issues.append(FileIssue(format_path(key, "label"), f"expected a non-empty string, got {_kind(label)}"))
    given = [g for g in _GENERATORS if g in data]
    if len(given) != 1:
        issues.append(FileIssue(key, "give exactly one of values = [...], linspace = [start, stop, num] or "
                                     f"uniform = [lo, hi] (with samples = N); got {', '.join(given) or 'none'}"))
        return None
    kind = given[0]
    spec = data[kind]
    if "samples" in data and kind != "uniform":
        issues.append(FileIssue(format_path(key, "samples"), "samples goes with uniform = [lo, hi] only"))
    values: list[Any] = []
    if kind == "values":
        if not isinstance(spec, list) or not spec:
            issues.append(FileIssue(format_path(key, "values"),
                                    f"expected a non-empty array of values, got {_kind(spec)}"))
        else:
            values = list(spec)
            seen: list[str] = []
            for i, v in enumerate(values):
                canon = _canonical(v)
                if canon in seen:
                    issues.append(FileIssue(format_path(key, "values", i),
                                            f"{v!r} appears twice: every case must differ"))
                seen.append(canon)
                if _is_number(v) and not math.isfinite(float(v)):
                    issues.append(FileIssue(format_path(key, "values", i), f"must be finite, got {v!r}"))
    elif kind == "linspace":
        ok = (isinstance(spec, list) and len(spec) == 3 and _is_number(spec[0]) and _is_number(spec[1])
              and _is_integer(spec[2]))
        if not ok:
            issues.append(FileIssue(format_path(key, "linspace"),
                                    f"expected [start, stop, num] (two numbers and an integer "
                                                       f"num >= 1), got {spec!r}"))
        elif not (math.isfinite(spec[0]) and math.isfinite(spec[1])) or spec[2] < 1:
            issues.append(FileIssue(format_path(key, "linspace"),
                                    f"start and stop must be finite and num >= 1, got {spec!r}"))
        elif spec[2] > max_cases:
            issues.append(FileIssue(format_path(key, "linspace"),
                                    f"num = {spec[2]} values is more than the {max_cases} cases a study may have "
                                    "(raise the limit with --max-cases)"))
        elif spec[2] > 1 and spec[0] == spec[1]:
            issues.append(FileIssue(format_path(key, "linspace"), f"start = stop = {spec[0]!r} with num = {spec[2]}: "
                                                       "every case must differ"))
        else:
            values = [float(v) for v in np.linspace(float(spec[0]), float(spec[1]), int(spec[2]))]
    else:
        samples = data.get("samples")
        ok = isinstance(spec, list) and len(spec) == 2 and all(_is_number(v) and math.isfinite(v) for v in spec)
        if not ok:
            issues.append(FileIssue(format_path(key, "uniform"),
                                    f"expected [lo, hi] (two finite numbers), got {spec!r}"))
        elif spec[0] >= spec[1]:
            issues.append(FileIssue(format_path(key, "uniform"), f"lo must be below hi, got {spec!r}"))
        if samples is None:
            issues.append(FileIssue(format_path(key, "samples"),
                                    "missing: uniform = [lo, hi] needs samples = N (N >= 1)"))
        elif not _is_integer(samples) or samples < 1:
            issues.append(FileIssue(format_path(key, "samples"), f"expected an integer >= 1, got {samples!r}"))
        elif samples > max_cases:
            issues.append(FileIssue(format_path(key, "samples"),
                                    f"samples = {samples} is more than the {max_cases} cases a study may have "
                                    "(raise the limit with --max-cases)"))
        elif ok and spec[0] < spec[1] and path is not None:
            lo, hi = float(spec[0]), float(spec[1])
            values = [lo + (hi - lo) * _uniform_sample(seed, path, i) for i in range(int(samples))]
    if len(issues) > start or path is None:
        return None
    return StudyParameter(path=path, values=tuple(values), label=label or path, kind=kind)


def _non_finite(table: Any) -> list[FileIssue]:
    """Every NaN or infinity anywhere in the [study] table (no study value may be non-finite)."""
    issues = []
    stack: list[tuple[tuple[str | int, ...], Any]] = [(("study",), table)]
    while stack:
        path, value = stack.pop()
        if isinstance(value, Mapping):
            stack.extend((path + (str(k),), v) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((path + (i,), v) for i, v in enumerate(value))
        elif _is_number(value) and not _is_integer(value) and not math.isfinite(value):
            issues.append(FileIssue(format_path(*path), f"must be finite, got {value!r}"))
    return sorted(issues, key=lambda issue: issue.key)


def parse_study(table: Mapping[str, Any] | None, *, default_name: str, source: str | None = None,
                max_cases: int = MAX_CASES) -> Study:
    """Validate a raw ``[study]`` table (``None``: a study of the problem as given, one case per mode).

    Checks the table itself (keys, types, generators, duplicate or overlapping paths); whether each path exists in
    the problem and accepts the values is checked by :func:`plan_study`. Raises :class:`StudyError` listing every
    issue found.
    """
    table = {} if table is None else table
    if not isinstance(table, Mapping):
        raise StudyError(source, [FileIssue("study", f"expected a table ([study]), got {_kind(table)}")])
    issues = _scan(table, ("study",))  # nesting, dates and times, numbers beyond range
    if issues:
        raise StudyError(source, issues)
    issues = _non_finite(table)
    if issues:
        raise StudyError(source, issues)
    _unknown_keys(issues, table, _STUDY_KEYS, "study", "[study]")

    name = table.get("name", default_name)
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        issues.append(FileIssue("study.name", f"{name!r} cannot name a results folder: use letters, digits, '.', "
                                              "'_' and '-' only, starting with a letter or digit"))
    description = table.get("description", "")
    if not isinstance(description, str):
        issues.append(FileIssue("study.description", f"expected a string, got {_kind(description)}"))
    combine = table.get("combine", "grid")
    if combine not in _COMBINE:
        issues.append(FileIssue("study.combine", f"must be 'grid' (cartesian product) or 'zip' (element-wise), "
                                                 f"got {combine!r}"))
    modes = table.get("modes", ["as_given"])
    if isinstance(modes, str):
        modes = [modes]
    if not isinstance(modes, list) or not modes:
        issues.append(FileIssue("study.modes", f"expected a non-empty array of {', '.join(map(repr, STUDY_MODES))}, "
                                               f"got {modes!r}"))
        modes = []
    for i, mode in enumerate(modes):
        if mode not in STUDY_MODES:
            close = difflib.get_close_matches(str(mode), list(STUDY_MODES), n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            issues.append(FileIssue(format_path("study.modes", i),
                                    f"must be one of {', '.join(map(repr, STUDY_MODES))}, "
                                    f"got {mode!r}{hint}"))
        elif mode in modes[:i]:
            issues.append(FileIssue(format_path("study.modes", i), f"{mode!r} is listed twice"))
    multistart = table.get("multistart")
    if multistart is not None and (not _is_integer(multistart) or multistart < 1):
        issues.append(FileIssue("study.multistart", f"expected an integer >= 1 (starts per case), got {multistart!r}"))
    seed = table.get("seed", 0)
    if not _is_integer(seed):
        issues.append(FileIssue("study.seed", f"expected an integer, got {seed!r}"))
        seed = 0

    raw_parameters = table.get("parameters", [])
    if isinstance(raw_parameters, Mapping):
        raw_parameters = [raw_parameters]
    parameters: list[StudyParameter] = []
    if not isinstance(raw_parameters, list):
        issues.append(FileIssue("study.parameters", f"expected an array of tables ([[study.parameters]]), got "
                                                    f"{_kind(raw_parameters)}"))
    else:
        for i, data in enumerate(raw_parameters):
            parameter = _parse_parameter(issues, data, format_path("study.parameters", i), int(seed), max_cases)
            if parameter is not None:
                parameters.append(parameter)
    for i, p in enumerate(parameters):
        for q in parameters[:i]:
            a, b = p.tokens, q.tokens
            if a == b:
                issues.append(FileIssue("study.parameters", f"{p.path!r} is varied twice"))
            elif a[:len(b)] == b or b[:len(a)] == a:
                issues.append(FileIssue("study.parameters", f"{q.path!r} and {p.path!r} overlap (one contains the "
                                                            "other)"))
        if p.label in [q.label for q in parameters[:i]]:
            issues.append(FileIssue("study.parameters", f"two parameters have the label {p.label!r}"))
    if combine == "zip" and parameters:
        lengths = {p.path: len(p.values) for p in parameters}
        if len(set(lengths.values())) > 1:
            issues.append(FileIssue("study.combine", "zip needs the same number of values for every parameter, "
                                                     f"got {', '.join(f'{k}: {v}' for k, v in lengths.items())}"))
    if parameters and not issues:
        counts = [len(p.values) for p in parameters]
        n_cases = (counts[0] if combine == "zip" else math.prod(counts)) * max(1, len(modes))
        if n_cases > max_cases:
            issues.append(FileIssue("study", f"the plan has {n_cases} cases, more than the {max_cases} a study may "
                                             "have (raise the limit with --max-cases)"))
    if issues:
        raise StudyError(source, issues)
    return Study(name=name, parameters=tuple(parameters), combine=combine, modes=tuple(modes),
                 multistart=None if multistart is None else int(multistart), seed=int(seed), description=description,
                 spec=_plain(dict(table)))


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "isoformat"):  # TOML dates and times
        return value.isoformat()
    return value


# ----------------------------------------------------------------------------------------------------- cases

def _canonical_value(value: Any) -> Any:
    """Numbers as floats (1 and 1.0 are the same value), -0.0 as 0.0, containers recursively."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if _is_number(value):
        value = float(value)
        return 0.0 if value == 0.0 else value
    if isinstance(value, Mapping):
        return {str(k): _canonical_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_canonical_value(v) for v in value]
    return _plain(value)


def _canonical(value: Any) -> str:
    return json.dumps(_canonical_value(value), sort_keys=True, separators=(",", ":"), allow_nan=False)


def case_id(params: Mapping[str, Any], mode: str) -> str:
    """The stable id of a case: the first 16 hex digits of the SHA-1 of the canonical JSON of its values (keyed by
    key path, sorted) and mode. It does not depend on the order of the parameters or on the rest of the study."""
    text = _canonical({"mode": mode, "params": dict(params)})
    return hashlib.sha1(text.encode()).hexdigest()[:16]


@dataclass(frozen=True, eq=False)
class Case:
    """One case of a study.

    Attributes:
        id: :func:`case_id` of ``params`` and ``mode``.
        index: position in the plan (0-based).
        params: key path -> value substituted into the problem file.
        mode: "rolling", "sliding" or "as_given".
    """

    id: str
    index: int
    params: dict[str, Any]
    mode: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values: id, index, the varied parameters and the mode."""
        return {"id": self.id, "index": self.index, "params": dict(self.params), "mode": self.mode}


def plan_cases(study: Study) -> list[Case]:
    """Every case of a study, modes outermost: for each mode, the value combinations (grid: cartesian product with
    the last parameter fastest; zip: element-wise). Without parameters there is one case per mode."""
    paths = [p.path for p in study.parameters]
    if not study.parameters:
        combos: list[tuple[Any, ...]] = [()]
    elif study.combine == "zip":
        combos = list(zip(*(p.values for p in study.parameters), strict=True))
    else:
        combos = list(itertools.product(*(p.values for p in study.parameters)))
    cases = []
    for mode in study.modes:
        for combo in combos:
            params = dict(zip(paths, combo, strict=True))
            cases.append(Case(id=case_id(params, mode), index=len(cases), params=params, mode=mode))
    return cases


def case_problem_dict(problem: Mapping[str, Any], params: Mapping[str, Any]) -> dict[str, Any]:
    """The raw problem dict with ``params`` (key path -> value) substituted; ``problem`` is left unchanged.

    Copy on write: only the tables and arrays on the substituted paths are copied (shallowly), the rest is shared
    with ``problem`` (the problem-file reader does not modify its input).
    """
    data = dict(problem)
    for path, value in params.items():
        tokens = parse_key_path(path)
        node: Any = data
        for n, token in enumerate(tokens[:-1]):
            if isinstance(token, int):
                if not (isinstance(node, list) and token < len(node)):
                    break  # set_at_path below reports it
                child = node[token]
            else:
                if not isinstance(node, dict):
                    break
                child = node.get(token)
            if isinstance(child, Mapping):
                child = dict(child)
            elif isinstance(child, list):
                child = list(child)
            elif child is None and isinstance(token, str) and isinstance(tokens[n + 1], str):
                child = {}
            else:
                break
            node[token] = child
            node = child
        set_at_path(data, tokens, value)
    return data


def case_problem(problem: Mapping[str, Any], case: Case, *, source: str | None = None,
                 default_name: str = "problem", base_scanned: bool = False,
                 reader: CaseReader | None = None) -> Problem:
    """The validated :class:`Problem` of a case: values substituted, read by the problem-file reader, and for the
    modes "rolling"/"sliding" every finger put in that mode (:meth:`Problem.with_modes`).

    ``base_scanned``: the caller has checked that the structural scan of ``problem`` finds nothing
    (:func:`base_scan_clean`); then only the case's values are scanned (``substituted`` of
    :func:`graspopt.problem_file.problem_file_from_dict`: the same problem and errors, ~0.1 ms less a case).
    ``reader``: a :class:`graspopt.problem_cases.CaseReader` of ``problem`` (with the same ``source`` and
    ``default_name``; implies ``base_scanned``): only the sections the case's values touch are read again, the full
    reader being the fallback (the same problem and errors, ~0.1 ms a case instead of ~0.7 on the flagship).
    """
    data = case_problem_dict(problem, case.params)
    values = ({parse_key_path(path): value for path, value in case.params.items()}
              if base_scanned or reader is not None else None)
    if reader is not None:
        built = reader.read(data, values, case.mode)
        if built is not None:
            return built
    built = problem_file_from_dict(data, source=source, default_name=default_name, substituted=values).problem
    return built if case.mode == "as_given" else built.with_modes(case.mode)


def case_reader(problem: Any, *, source: str | None = None, default_name: str = "problem") -> CaseReader | None:
    """The :class:`graspopt.problem_cases.CaseReader` of a study's raw problem dict for :func:`case_problem`, or
    None when the dict is not a valid problem by itself (then every case is read in full, and whatever the reader
    raises is raised, or recorded by the worker, case by case as without a reader)."""
    try:
        return CaseReader(problem, source=source, default_name=default_name)
    except Exception:  # noqa: BLE001 - each case's full read reports it
        return None


def base_scan_clean(problem: Any) -> bool:
    """Whether the problem-file reader's structural scan (nesting, dates, magnitudes) finds nothing in the raw
    problem dict ``problem`` (then :func:`case_problem` may take ``base_scanned=True`` while it is unchanged)."""
    return isinstance(problem, Mapping) and not _scan(problem)


# ----------------------------------------------------------------------------------------------------- the plan

@dataclass(frozen=True, eq=False)
class StudyPlan:
    """A validated study, ready to run.

    Attributes:
        study: the parsed :class:`Study`.
        problem: the raw problem dict without its ``[study]`` table (what every case starts from).
        base: the problem as given in the file (validated).
        cases: every case (each value was validated on its own; a rejected combination is run as "invalid").
        source: the problem file, or None.
    """

    study: Study
    problem: dict[str, Any]
    base: Problem
    cases: tuple[Case, ...]
    source: str | None = None

    @property
    def default_name(self) -> str:
        """The base problem's name (names the study's results folder)."""
        return self.base.name

    def fingerprint(self) -> str:
        """SHA-1 of what a case's result depends on besides its own values: the raw problem and the multistart
        count. A results database made for another fingerprint is not resumed."""
        text = _canonical({"problem": _plain(self.problem), "multistart": self.study.multistart})
        return hashlib.sha1(text.encode()).hexdigest()

    @functools.cached_property
    def _base_scanned(self) -> bool:
        """The structural scan of :attr:`problem` finds nothing (checked once per plan; a plan's problem dict is
        not changed after planning)."""
        return base_scan_clean(self.problem)

    @functools.cached_property
    def _case_reader(self) -> CaseReader | None:
        """The fast reader of the cases' problems (built once per plan), or None."""
        return case_reader(self.problem, source=self.source, default_name=self.base.name)

    def problem_for(self, case: Case) -> Problem:
        """The problem of one case: the base problem with the case's values applied."""
        return case_problem(self.problem, case, source=self.source, default_name=self.base.name,
                            base_scanned=self._base_scanned, reader=self._case_reader)


def _reissue(key: str, path: str, value: Any, exc: ProblemFileError) -> list[FileIssue]:
    """The problem-file reader's issues with a substituted value, as issues of the study parameter."""
    out = []
    for issue in exc.errors:
        where = "" if issue.key in ("", path) else f"{issue.key}: "
        out.append(FileIssue(key, f"{path} = {value!r} is rejected: {where}{issue.message}"))
    return out


def _inherited_hint(raw: Mapping[str, Any], tokens: Sequence[str | int]) -> str:
    """For ``fingers[i].name...`` where the finger has no ``name`` of its own but [finger_defaults] has it."""
    if len(tokens) >= 3 and tokens[0] == "fingers" and isinstance(tokens[1], int) and isinstance(tokens[2], str):
        fingers = raw.get("fingers")
        defaults = raw.get("finger_defaults")
        if (isinstance(fingers, list) and tokens[1] < len(fingers) and isinstance(fingers[tokens[1]], Mapping)
                and tokens[2] not in fingers[tokens[1]] and isinstance(defaults, Mapping) and tokens[2] in defaults):
            rest = format_key_path(["finger_defaults", *tokens[2:]])
            return (f"; fingers[{tokens[1]}] inherits {tokens[2]} from [finger_defaults]: vary {rest} (every "
                    f"finger), or give fingers[{tokens[1]}] its own {tokens[2]} in the file")
    return ""


def plan_study(raw: Mapping[str, Any], *, source: str | None = None, default_name: str = "problem",
               study: Mapping[str, Any] | None = None, max_cases: int = MAX_CASES) -> StudyPlan:
    """Validate a study against its problem and plan its cases.

    ``raw`` is the whole problem-file dict; its ``[study]`` table is used unless ``study`` is given. Every key path
    must reach into the problem (array indices must exist; a missing table key is allowed when the problem-file
    reader knows it, e.g. ``finger_defaults.friction``), and every value, substituted alone, must give a valid
    problem. Raises :class:`StudyError` naming the key path and the value.
    """
    raw = copy.deepcopy(dict(raw))
    table = raw.pop("study", None) if study is None else study
    raw.pop("study", None)
    base = problem_file_from_dict(raw, source=source, default_name=default_name).problem
    spec = parse_study(table, default_name=base.name, source=source, max_cases=max_cases)

    issues: list[FileIssue] = []
    for i, p in enumerate(spec.parameters):
        try:
            walk(copy.deepcopy(raw), p.tokens, create=True)
        except KeyPathError as exc:
            issues.append(FileIssue(format_path("study.parameters", i, "path"),
                                    f"{p.path!r}: {exc.reason}{_inherited_hint(raw, p.tokens)}"))
    if issues:
        raise StudyError(source, issues)

    # Each value on its own (the others as in the file): a clear message naming the parameter. Combinations are
    # not checked here (a study may have many): a case whose combination is rejected runs as status "invalid".
    for i, p in enumerate(spec.parameters):
        for value in p.values:
            try:
                problem_file_from_dict(case_problem_dict(raw, {p.path: value}), source=source,
                                       default_name=base.name)
            except ProblemFileError as exc:
                issues.extend(_reissue(format_path("study.parameters", i), p.path, value, exc))
                break
    if issues:
        raise StudyError(source, issues)
    cases = plan_cases(spec)
    return StudyPlan(study=spec, problem=raw, base=base, cases=tuple(cases), source=source)


def load_study(path: str | Path, *, overrides: Mapping[str, Any] | None = None,
               multistart: int | None = None, max_cases: int = MAX_CASES) -> StudyPlan:
    """Read a problem file with a ``[study]`` table and plan the study (:func:`plan_study`).

    ``overrides`` (key path -> value) change the problem before the study is applied (the ``--set`` of the command
    line); ``multistart`` replaces the study's starts per case. A file without a ``[study]`` table is a study of
    its problem as given, one case. Raises :class:`ProblemFileError` (the file) or :class:`StudyError` (the
    study), both ``ValueError`` naming the key path.
    """
    parsed = load_problem_file(path, overrides=overrides)
    study = parsed.raw.get("study")
    if multistart is not None:
        study = {**(study if isinstance(study, Mapping) else {}), "multistart": multistart}
    return plan_study(parsed.raw, source=parsed.source, default_name=parsed.problem.name, study=study,
                      max_cases=max_cases)
