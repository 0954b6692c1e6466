"""The fast reader of a study case's problem (:class:`graspopt.problem_cases.CaseReader`) against the full reader.

For the catalog problems and a grid of substituted values at every key path of each file (numbers scaled, negated,
zeroed, made huge; arrays, tables, strings and booleans in their place; keys the reader knows that the file does
not give), the fast path must either build the full reader's problem (dataclass equality) or hand the case to the
full reader. For the key paths it handles (the tables of ``_CASE_SECTIONS`` and ``fingers[k]``) it must hand over
exactly the cases the full reader rejects, so a rejected case always gets the full reader's error. No solves here
except the check that equal problems solve alike.
"""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspopt.keypaths import format_path
from graspopt.problem import Problem
from graspopt.problem_cases import CaseReader
from graspopt.problem_file import ProblemFileError, problem_file_from_dict
from graspopt.problem_writer import problem_to_dict
from graspopt.study import Case, case_problem, case_problem_dict, case_reader, parse_key_path, plan_study

ROOT = Path(__file__).resolve().parents[1]
CATALOG = sorted([*ROOT.glob("problems/*.toml"), *ROOT.glob("problems/hard/*.toml")])
#: The sections the fast path re-reads on their own (every other key path goes to the full reader).
HANDLED = ("object", "load", "finger_defaults", "constraints", "solver", "robust", "fingers")
#: Keys the reader knows that a file may leave out: substituted where the file has no such key.
ABSENT = {"finger_defaults": ("friction", "tip_radius", "tip_curvature", "mode", "stiffness_angle"),
          "constraints": ("stiffness_budget", "force_budget", "min_contact_distance", "max_normal_force",
                          "sliding_margin", "min_normal_force"),
          "solver": ("multistart", "tol", "max_iter", "max_starts", "method", "strategy"),
          "load": ("moment", "point", "force"),
          "object": ("characteristic_length",)}


def base_of(path: Path) -> dict:
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    raw.pop("study", None)
    return raw


def leaves(node, prefix=()):
    """(tokens, value) of every value in a raw problem dict: tables, arrays and scalars alike."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield (*prefix, key), value
            yield from leaves(value, (*prefix, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield (*prefix, i), value
            yield from leaves(value, (*prefix, i))


def variants(value):
    """Substitutes for a value: the valid and the invalid alike."""
    if isinstance(value, bool):
        return [not value, 1]
    if isinstance(value, (int, float)):
        return [value * 0.5, value * 1.1 + 0.01, -value, 0.0, 1e6 * (value or 1.0), int(value) if
                math.isfinite(value) else 1, "x", [value]]
    if isinstance(value, str):
        return ["rolling", "sliding", "auto", "ipopt", "nonsense", 3.0]
    if isinstance(value, list):
        out = [list(reversed(value)), value[:-1], 0.5]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            out.append([v * 1.5 for v in value])
        return out
    if isinstance(value, dict):
        out = [{}, 1.0]
        if "min" in value and "max" in value:
            out.append({k: v for k, v in value.items() if k != "init"})
            out.append({"min": value["max"], "max": value["min"]})
        return out
    return [None]


def substitutions(raw):
    """(key path, value) pairs of a grid over a problem's key paths."""
    out = []
    for tokens, value in leaves(raw):
        if tokens[0] == "name" or (tokens[0] == "fingers" and len(tokens) == 1):
            continue
        if tokens[0] == "object" and any(isinstance(t, int) and t > 0 for t in tokens):
            continue  # the first entry of a shape's arrays (a Fourier curve has dozens of points, each read ~20 ms)
        path = format_path(*tokens)
        out.extend((path, v) for v in variants(value))
    for table, keys in ABSENT.items():
        for key in keys:
            if key not in raw.get(table, {}):
                sample = {"mode": "sliding", "method": "sqp", "strategy": "multistart", "multistart": 2,
                          "max_iter": 50, "max_starts": 7, "point": [0.001, 0.002], "force": [0.0, -1.0]}
                out.append((f"{table}.{key}", sample.get(key, 0.8)))
                out.append((f"{table}.{key}", -1.0))
    out.append(("fingers[0].tip_radius", 0.02))
    out.append(("fingers[0].friction", 0.3))
    out.append(("description", "another"))
    return out


def full_read(data, source, default_name):
    """The full reader's problem, or its error."""
    try:
        return problem_file_from_dict(data, source=source, default_name=default_name).problem
    except ProblemFileError as exc:
        return exc


def check(reader: CaseReader, raw, params: dict, source: str, default_name: str, mode: str = "as_given") -> bool:
    """The fast path against the full reader for one case; whether the fast path built it."""
    data = case_problem_dict(raw, params)
    values = {parse_key_path(p): v for p, v in params.items()}
    fast = reader.read(data, values, mode)
    full = full_read(data, source, default_name)
    if isinstance(full, Problem) and mode != "as_given":
        full = full.with_modes(mode)
    handled = all(parse_key_path(p)[0] in HANDLED and parse_key_path(p) != ("fingers",) for p in params)
    same_shape = isinstance(full, Problem) and (full.shape is None) == (reader.problem.shape is None)
    if fast is None:
        # handed over: only a case the full reader rejects, or one the fast path does not handle
        assert isinstance(full, ProblemFileError) or not handled or not same_shape, params
        # and the study's reader then reports exactly the full reader's error
        case = Case("x", 0, params, mode)
        if isinstance(full, ProblemFileError):
            with pytest.raises(ProblemFileError) as got:
                case_problem(raw, case, source=source, default_name=default_name, reader=reader)
            assert str(got.value) == str(full) and got.value.errors == full.errors
        return False
    assert isinstance(full, Problem), (params, full)
    assert fast == full, params
    assert problem_to_dict(fast) == problem_to_dict(full)
    assert fast.source == full.source == source
    return True


@pytest.mark.parametrize("path", CATALOG, ids=lambda p: p.stem)
def test_every_key_path_of_the_catalog_reads_as_the_full_reader(path):
    raw = base_of(path)
    source = str(path)
    default_name = path.stem
    reader = CaseReader(raw, source=source, default_name=default_name)
    assert reader.problem == problem_file_from_dict(raw, source=source, default_name=default_name).problem
    fast = total = 0
    subs = substitutions(raw)
    if raw.get("object", {}).get("shape") == "curve":
        subs = subs[::4]  # a Fourier curve is fitted anew by each full read (~20 ms)
    for param, value in subs:
        total += 1
        fast += check(reader, raw, {param: value}, source, default_name)
    assert fast >= total // 4, (fast, total)  # the fast path really runs (not every case handed over)
    # a case leaves the base untouched: the same problem as before
    assert reader.read(case_problem_dict(raw, {}), {}) == reader.problem


@pytest.mark.parametrize("path", [p for p in CATALOG if p.stem in ("flagship", "four_fingers", "l_bracket",
                                                                     "robust_top_heavy", "paper_two_fingers")],
                         ids=lambda p: p.stem)
@pytest.mark.parametrize("mode", ["rolling", "sliding"])
def test_pairs_of_key_paths_and_modes(path, mode):
    raw = base_of(path)
    reader = CaseReader(raw, source=None, default_name=path.stem)
    subs = [s for s in substitutions(raw) if isinstance(s[1], (int, float)) and not isinstance(s[1], bool)]
    built = 0
    for (p1, v1), (p2, v2) in zip(subs[::3], subs[1::3], strict=False):
        if p1 == p2 or p1.startswith(p2) or p2.startswith(p1):
            continue
        built += check(reader, raw, {p1: v1, p2: v2}, None, path.stem, mode)
    assert built > 0


def test_the_fast_path_is_taken_for_the_flagship_sweep_and_skips_nothing_it_needs():
    """The flagship sweep (budget x load) reads by the fast path; a budget below what the lower bounds use, a
    pulling force, a negative stiffness and kappa_o + kappa_f <= 0 are handed to the full reader, whose errors the
    study reports."""
    raw = base_of(ROOT / "problems" / "flagship.toml")
    reader = CaseReader(raw, source="f.toml", default_name="flagship")
    for budget in (1500.0, 4000.0):
        for fy in (-0.5, -5.0):
            assert check(reader, raw, {"constraints.stiffness_budget": budget, "load.force[1]": fy}, "f.toml",
                         "flagship")
    rejected = [({"constraints.stiffness_budget": 200.0}, "constraints.stiffness_budget: 200 N/m is below the 300 N/m"),
                ({"finger_defaults.force.max[0]": 0.5}, "f_x must be < 0 N (a finger can only push"),
                ({"finger_defaults.stiffness.min[1]": -5.0}, "stiffnesses must be > 0 N/m"),
                ({"finger_defaults.tip_radius": -0.01}, "finger_defaults.tip_radius: must be > 0 m"),
                # a concave tip, kappa_f = -50 1/m, against the ellipse's kappa_o of 12 to 56 1/m
                ({"fingers[1].tip_curvature": -50.0}, "kappa_o + kappa_f"),
                ({"load.force": [0.0]}, "load.force: expected an array of 2 numbers")]
    for params, message in rejected:
        assert not check(reader, raw, params, "f.toml", "flagship")
        with pytest.raises(ProblemFileError, match=r"f\.toml") as got:
            case_problem(raw, Case("x", 0, params, "as_given"), source="f.toml", default_name="flagship",
                         reader=reader)
        assert message in str(got.value)


def test_friction_and_bound_sweeps_skip_the_consistency_checks_they_cannot_change(monkeypatch):
    """The consistency checks read neither a finger's friction coefficient nor its stiffness and force bounds (only
    whether each is free): a case that changes only those reads without them, the full reader's problem all the
    same; a case that changes what they read (the tip, an initial location, a fixed value) runs them."""
    from graspopt import problem_file

    raw = base_of(ROOT / "problems" / "flagship.toml")
    reader = CaseReader(raw, source="f.toml", default_name="flagship")
    calls = []
    checks = problem_file._check_consistency
    monkeypatch.setattr(problem_file, "_check_consistency", lambda *a: calls.append(1) or checks(*a))
    skipped = [{"finger_defaults.friction": 0.9}, {"fingers[1].friction": 0.2},
               {"finger_defaults.stiffness.max[0]": 1800.0}, {"finger_defaults.force.min[0]": -9.0},
               {"finger_defaults.friction": 0.3, "constraints.stiffness_budget": 2500.0}]
    run = [{"finger_defaults.tip_radius": 0.02}, {"fingers[0].location.init": 1.9},
           {"finger_defaults.stiffness.init[0]": 700.0}]
    for params, expected in [(p, 0) for p in skipped] + [(p, 1) for p in run]:
        assert check(reader, raw, params, "f.toml", "flagship"), params  # the fast path, the full reader's problem
        calls.clear()
        assert reader.read(case_problem_dict(raw, params), {parse_key_path(k): v for k, v in params.items()})
        assert len(calls) == expected, params


def test_equal_problems_solve_alike():
    """The fast path's problem of a case solves to the full reader's result (the same optimum, bit for bit)."""
    from graspopt.optimize import GraspOptimizer

    raw = base_of(ROOT / "problems" / "flagship.toml")
    reader = CaseReader(raw, source=None, default_name="flagship")
    opt = None
    for params in ({"constraints.stiffness_budget": 2000.0, "load.force[1]": -3.0},
                   {"finger_defaults.friction": 0.3}, {"fingers[2].location.init": 6.2}):
        data = case_problem_dict(raw, params)
        fast = reader.read(data, {parse_key_path(p): v for p, v in params.items()})
        full = problem_file_from_dict(data, default_name="flagship").problem
        assert fast is not None and fast == full
        opt = opt or GraspOptimizer(full)
        a, b = opt.solve(fast, multistart=1), opt.solve(full, multistart=1)
        da, db = a.to_dict(), b.to_dict()
        for d in (da, db):  # the clock's readings differ, nothing else may
            d.pop("timings", None), d.pop("timestamp", None)
            d["multistart"].pop("solve_times", None)
        assert a.status == b.status and a.min_eigenvalue == b.min_eigenvalue and da == db


def test_a_plan_reads_its_cases_by_the_fast_path():
    raw = base_of(ROOT / "problems" / "flagship.toml")
    plan = plan_study(raw, source="f.toml", default_name="flagship", study={
        "modes": ["as_given", "sliding"],
        "parameters": [{"path": "constraints.stiffness_budget", "values": [2000.0, 3500.0]},
                       {"path": "finger_defaults.friction", "values": [0.3, 0.8]}]})
    assert plan._case_reader is not None
    for case in plan.cases:
        full = case_problem(plan.problem, case, source=plan.source, default_name=plan.base.name)
        assert plan.problem_for(case) == full


def test_an_invalid_base_has_no_case_reader_and_reads_every_case_in_full():
    raw = base_of(ROOT / "problems" / "flagship.toml")
    raw["constraints"]["stiffness_budget"] = 10.0  # below the lower bounds' 300 N/m
    assert case_reader(raw, default_name="flagship") is None
    with pytest.raises(ProblemFileError, match="stiffness_budget"):
        CaseReader(raw)
    case = Case("x", 0, {"constraints.stiffness_budget": 3000.0}, "as_given")
    assert case_problem(raw, case, default_name="flagship").constraints.stiffness_budget == 3000.0


def test_worker_caches_one_reader_per_exact_problem():
    """A chunk's context arrives as a new copy: the worker's reader is found again for an equal problem, and not
    for one that differs only by an integer where a float was (the reader tells them apart)."""
    from graspopt import study_worker

    raw = base_of(ROOT / "problems" / "flagship.toml")
    study_worker._READERS.clear()
    a = study_worker.chunk_reader({"problem": raw, "default_name": "flagship"})
    b = study_worker.chunk_reader({"problem": copy.deepcopy(raw), "default_name": "flagship"})
    assert a is b and a is not None
    other = copy.deepcopy(raw)
    other["solver"]["multistart"] = 20.0  # a float: the reader refuses it (an integer is required)
    assert study_worker.chunk_reader({"problem": other, "default_name": "flagship"}) is None
    assert study_worker.chunk_reader({"problem": raw, "default_name": "other"}) is not a
    [row] = study_worker.run_chunk({"problem": other, "default_name": "flagship", "multistart": 1},
                                   [Case("c", 0, {"load.moment": 0.0}, "as_given").to_dict()])
    assert row["status"] == "invalid" and "solver.multistart: expected an integer" in row["error"]


# ----------------------------------------------------------------------------------------------------- hypothesis

_PATHS = ["constraints.stiffness_budget", "constraints.min_normal_force", "constraints.sliding_margin",
          "constraints.min_contact_distance", "constraints.force_budget", "constraints.max_normal_force",
          "load.force[0]", "load.force[1]", "load.moment", "load.point", "finger_defaults.friction",
          "finger_defaults.tip_radius", "finger_defaults.tip_curvature", "finger_defaults.stiffness.max[0]",
          "finger_defaults.stiffness.min[1]", "finger_defaults.force.max[0]", "finger_defaults.force.init",
          "finger_defaults.mode", "fingers[0].location.init", "fingers[1].location.max", "fingers[2].stiffness",
          "fingers[1].friction", "fingers[0].mode", "object.semi_axes[1]", "object.characteristic_length",
          "solver.multistart", "solver.tol", "solver.method", "solver.seed"]
#: The flagship's reader, built once for all the examples.
_FLAGSHIP_READER: dict = {}
_VALUES = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False, min_value=-1e4, max_value=1e4),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-5, 5000),
    st.booleans(),
    st.sampled_from(["rolling", "sliding", "auto", "sqp", "x"]),
    st.lists(st.floats(-20.0, 3000.0), min_size=0, max_size=3),
    st.fixed_dictionaries({"min": st.floats(-10.0, 3000.0), "max": st.floats(-10.0, 3000.0)}),
)


@settings(max_examples=300)
@given(st.dictionaries(st.sampled_from(_PATHS), _VALUES, min_size=1, max_size=3),
       st.sampled_from(["as_given", "rolling", "sliding"]))
def test_hypothesis_swept_values_read_as_the_full_reader(params, mode):
    tokens = [parse_key_path(p) for p in params]
    if any(a != b and (a[:len(b)] == b or b[:len(a)] == a) for a in tokens for b in tokens):
        return  # overlapping paths: a study refuses them
    raw = base_of(ROOT / "problems" / "flagship.toml")
    if "r" not in _FLAGSHIP_READER:
        _FLAGSHIP_READER["r"] = CaseReader(raw, source="f.toml", default_name="flagship")
    reader = _FLAGSHIP_READER["r"]
    check(reader, raw, params, "f.toml", "flagship", mode)

