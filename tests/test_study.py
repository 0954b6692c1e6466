"""The study plan: the [study] table, key paths, cases and their ids (graspopt.study). No solves here."""

from __future__ import annotations

import copy
import datetime
import hashlib
import itertools
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from graspopt.problem_file import ProblemFileError
from graspopt.study import (
    STUDY_MODES,
    StudyError,
    case_id,
    case_problem,
    case_problem_dict,
    format_key_path,
    get_at_path,
    load_study,
    parse_key_path,
    parse_study,
    plan_study,
    set_at_path,
)

ROOT = Path(__file__).resolve().parents[1]

# Three fingers on an ellipse, finger 0 frictionless; stiffness and force in [finger_defaults], finger 2 has its
# own stiffness table. SI units.
PROBLEM = """
name = "plan-test"
[object]
shape = "ellipse"
semi_axes = [0.05, 0.03]
[load]
force = [0.0, -2.0]
[finger_defaults]
friction = 0.5
tip_radius = 0.01
stiffness = { init = [500.0, 500.0], min = [100.0, 100.0], max = [2000.0, 2000.0] }
force = { init = [-3.0, 0.0], min = [-10.0, -5.0], max = [-0.1, 5.0] }
[[fingers]]
mode = "sliding"
location = { init = 1.6, min = 0.8, max = 2.4 }
[[fingers]]
location = { init = 3.7, min = 3.0, max = 4.4 }
[[fingers]]
location = { init = 5.8, min = 5.1, max = 6.5 }
stiffness = { min = [100.0, 100.0], max = [2000.0, 2000.0] }
[constraints]
stiffness_budget = 3000.0
"""


@pytest.fixture()
def raw():
    return tomllib.loads(PROBLEM)


def plan(raw, **study):
    return plan_study(raw, study=study, source="test.toml")


# ----------------------------------------------------------------------------------------------------- key paths

def test_parse_key_path_examples():
    assert parse_key_path("finger_defaults.friction") == ("finger_defaults", "friction")
    assert parse_key_path("object.semi_axes[1]") == ("object", "semi_axes", 1)
    assert parse_key_path("fingers[1].stiffness.max[0]") == ("fingers", 1, "stiffness", "max", 0)
    assert parse_key_path("a[0][2]") == ("a", 0, 2)


@pytest.mark.parametrize("bad", ["", "a..b", "a.", ".a", "a[x]", "a[-1]", "1a", "a b", "a[0]b", "[0]"])
def test_parse_key_path_rejects(bad):
    with pytest.raises(ValueError, match="key"):
        parse_key_path(bad)


_names = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,6}", fullmatch=True)


@given(st.lists(st.tuples(_names, st.lists(st.integers(0, 20), max_size=2)), min_size=1, max_size=5))
def test_key_path_round_trip(parts):
    tokens = tuple(itertools.chain.from_iterable([name, *indices] for name, indices in parts))
    assert parse_key_path(format_key_path(tokens)) == tokens


def test_get_and_set_at_path(raw):
    assert get_at_path(raw, "object.semi_axes[1]") == 0.03
    data = case_problem_dict(raw, {"object.semi_axes[1]": 0.04, "fingers[2].stiffness.max[0]": 1500.0,
                                   "constraints.force_budget": 12.0})
    assert data["object"]["semi_axes"] == [0.05, 0.04]
    assert data["fingers"][2]["stiffness"]["max"] == [1500.0, 2000.0]
    assert data["constraints"] == {"stiffness_budget": 3000.0, "force_budget": 12.0}
    # the original is untouched (copy on write along the paths)
    assert raw["object"]["semi_axes"] == [0.05, 0.03]
    assert raw["fingers"][2]["stiffness"]["max"] == [2000.0, 2000.0]
    assert "force_budget" not in raw["constraints"]
    with pytest.raises(ValueError, match=r"fingers has 3 entries"):
        set_at_path(dict(raw), "fingers[3].friction", 0.2)
    with pytest.raises(KeyError, match="not in the problem file"):
        get_at_path(raw, "finger_defaults.mode")


# ----------------------------------------------------------------------------------------------------- ids

def test_case_id_matches_the_documented_canonical_form():
    # sha1 of the canonical JSON {"mode": ..., "params": {...}}: keys sorted, no spaces, numbers as floats.
    text = '{"mode":"rolling","params":{"a.b":0.5,"c[0]":2.0}}'
    expected = hashlib.sha1(text.encode()).hexdigest()[:16]
    assert case_id({"c[0]": 2, "a.b": 0.5}, "rolling") == expected
    assert len(expected) == 16


@given(st.dictionaries(_names, st.one_of(st.floats(-1e6, 1e6), st.integers(-1000, 1000),
                                         st.lists(st.floats(-10, 10), max_size=3)), max_size=5),
       st.sampled_from(STUDY_MODES), st.randoms())
def test_case_id_is_independent_of_parameter_order(params, mode, rnd):
    items = list(params.items())
    rnd.shuffle(items)
    assert case_id(dict(items), mode) == case_id(params, mode)
    other = next(m for m in STUDY_MODES if m != mode)
    assert case_id(params, other) != case_id(params, mode)


def test_case_id_distinguishes_values_not_spelling():
    assert case_id({"x": 1}, "rolling") == case_id({"x": 1.0}, "rolling")
    assert case_id({"x": 0.0}, "rolling") == case_id({"x": -0.0}, "rolling")
    assert case_id({"x": 0.1}, "rolling") != case_id({"x": 0.1 + 1e-15}, "rolling")
    assert case_id({"x": 1.0}, "rolling") != case_id({"y": 1.0}, "rolling")


# ----------------------------------------------------------------------------------------------------- generators

def test_linspace_values_and_grid_order(raw):
    p = plan(raw, parameters=[{"path": "finger_defaults.friction", "linspace": [0.2, 1.0, 5]},
                              {"path": "object.semi_axes[1]", "values": [0.025, 0.035]}],
             modes=["rolling", "sliding"])
    friction = p.study.parameters[0].values
    assert friction == tuple(float(v) for v in np.linspace(0.2, 1.0, 5))
    assert friction[0] == 0.2 and friction[-1] == 1.0
    assert len(p.cases) == 5 * 2 * 2
    # modes outermost, then the grid with the last parameter fastest
    expected = [(m, f, b) for m in ("rolling", "sliding") for f in friction for b in (0.025, 0.035)]
    got = [(c.mode, c.params["finger_defaults.friction"], c.params["object.semi_axes[1]"]) for c in p.cases]
    assert got == expected
    assert [c.index for c in p.cases] == list(range(20))
    assert len({c.id for c in p.cases}) == 20
    for c in p.cases:
        assert c.id == case_id(c.params, c.mode)


def test_zip_pairs_values(raw):
    p = plan(raw, combine="zip", parameters=[{"path": "load.force[1]", "values": [-1.0, -2.0, -3.0]},
                                             {"path": "load.moment", "linspace": [0.0, 0.02, 3]}])
    assert [(c.params["load.force[1]"], c.params["load.moment"]) for c in p.cases] == \
        [(-1.0, 0.0), (-2.0, 0.01), (-3.0, 0.02)]
    assert all(c.mode == "as_given" for c in p.cases)


def test_zip_needs_equal_lengths(raw):
    with pytest.raises(StudyError, match=r"study.combine: zip needs the same number.*load.force\[1\]: 3"):
        plan(raw, combine="zip", parameters=[{"path": "load.force[1]", "values": [-1.0, -2.0, -3.0]},
                                             {"path": "load.moment", "values": [0.0, 0.01]}])


@given(st.floats(-5.0, 5.0), st.floats(0.01, 5.0), st.integers(1, 40), st.integers(0, 2**31))
def test_uniform_samples_are_in_range_and_reproducible(lo, width, n, seed):
    table = {"seed": seed, "parameters": [{"path": "load.moment", "uniform": [lo, lo + width], "samples": n}]}
    a = parse_study(table, default_name="s").parameters[0].values
    b = parse_study(table, default_name="s").parameters[0].values
    assert a == b and len(a) == n
    assert all(lo <= v <= lo + width for v in a)


def test_uniform_samples_depend_on_seed_and_path_only(raw):
    def values(seed, extra=()):
        table = {"seed": seed, "parameters": [{"path": "load.moment", "uniform": [0.0, 1.0], "samples": 2000},
                                              *extra]}
        return np.array(parse_study(table, default_name="s").parameters[0].values)

    base = values(7)
    assert np.array_equal(base, values(7, [{"path": "load.force[0]", "uniform": [0.0, 1.0], "samples": 3}]))
    assert not np.array_equal(base, values(8))
    # uniform on [0, 1): Kolmogorov-Smirnov against U(0, 1) (a deterministic sample; p > 1e-3 by far)
    from scipy import stats

    assert stats.kstest(base, "uniform").pvalue > 1e-3
    other = np.array(parse_study({"seed": 7, "parameters": [{"path": "load.point[0]", "uniform": [0.0, 1.0],
                                                             "samples": 2000}]}, default_name="s")
                     .parameters[0].values)
    assert abs(np.corrcoef(base, other)[0, 1]) < 0.1  # another path, another stream


# ----------------------------------------------------------------------------------------------------- errors

@pytest.mark.parametrize(("study", "match"), [
    ({"combin": "zip"}, r"study.combin: unknown key in \[study\]; did you mean 'combine'"),
    ({"modes": ["rolling", "slidng"]}, r"study.modes\[1\]: .*did you mean 'sliding'"),
    ({"modes": ["rolling", "rolling"]}, r"study.modes\[1\]: 'rolling' is listed twice"),
    ({"modes": []}, r"study.modes: expected a non-empty array"),
    ({"combine": "product"}, r"study.combine: must be 'grid'"),
    ({"multistart": 0}, r"study.multistart: expected an integer >= 1"),
    ({"seed": 1.5}, r"study.seed: expected an integer"),
    ({"name": "a/b"}, r"study.name: 'a/b' cannot name a results folder"),
    ({"parameters": [{"path": "load.moment"}]}, r"give exactly one of values.*got none"),
    ({"parameters": [{"path": "load.moment", "values": [1], "linspace": [0, 1, 2]}]}, r"got values, linspace"),
    ({"parameters": [{"path": "load.moment", "values": []}]}, r"values: expected a non-empty array"),
    ({"parameters": [{"path": "load.moment", "values": [1, 1.0]}]}, r"values\[1\]: 1.0 appears twice"),
    ({"parameters": [{"path": "load.moment", "linspace": [0, 1]}]}, r"linspace: expected \[start, stop, num\]"),
    ({"parameters": [{"path": "load.moment", "linspace": [0, 1, 2.5]}]}, r"linspace: expected"),
    ({"parameters": [{"path": "load.moment", "linspace": [1, 1, 3]}]}, r"every case must differ"),
    ({"parameters": [{"path": "load.moment", "uniform": [0, 1]}]}, r"samples: missing"),
    ({"parameters": [{"path": "load.moment", "uniform": [1, 0], "samples": 3}]}, r"lo must be below hi"),
    ({"parameters": [{"path": "load.moment", "values": [1], "samples": 3}]}, r"samples goes with uniform"),
    ({"parameters": [{"path": "load.moment", "values": [1], "step": 3}]}, r"parameters\[0\].step: unknown key"),
    ({"parameters": [{"values": [1]}]}, r"parameters\[0\].path: missing"),
    ({"parameters": [{"path": "load..moment", "values": [1]}]}, r"parameters\[0\].path: '' in 'load..moment'"),
    ({"parameters": [{"path": "study.name", "values": ["x"]}]}, r"a study cannot vary 'study'"),
    ({"parameters": [{"path": "load.force", "values": [[0, -1]]}, {"path": "load.force[1]", "values": [1]}]},
     r"'load.force' and 'load.force\[1\]' overlap"),
    ({"parameters": [{"path": "load.moment", "values": [1]}, {"path": "load.moment", "values": [2]}]},
     r"'load.moment' is varied twice"),
    ({"parameters": "load.moment"}, r"study.parameters: expected an array of tables"),
])
def test_study_table_errors_name_the_key(raw, study, match):
    with pytest.raises(StudyError, match=match) as info:
        plan_study(raw, study=study, source="test.toml")
    assert str(info.value).startswith("test.toml: ")
    assert all(issue.key.startswith("study") for issue in info.value.errors)


@pytest.mark.parametrize(("path", "value", "match"), [
    ("fingers[3].friction", 0.2, r"parameters\[0\].path: 'fingers\[3\].friction': fingers has 3 entries"),
    ("object.semi_axes[2]", 0.2, r"object.semi_axes has 2 entries, so index \[2\] does not exist"),
    ("object.semi_axes[1].x", 0.2, r"object.semi_axes\[1\] is a number, not a table"),
    ("load.force[0][1]", 0.2, r"load.force\[0\] is a number, not an array"),
    ("load.moment[0]", 0.2, r"load.moment is not in the problem file, so load.moment\[0\] cannot be set"),
    ("fingers[1].stiffness.max[0]", 900.0,
     r"fingers\[1\].stiffness.max is not in the problem file.*inherits stiffness from \[finger_defaults\]: "
     r"vary finger_defaults.stiffness.max\[0\]"),
    ("finger_defaults.fricton", 0.2, r"did you mean 'friction'"),
    ("objekt.semi_axes", [0.04, 0.03], r"unknown key in the top level"),
    ("finger_defaults.friction", -0.1, r"parameters\[0\]: finger_defaults.friction = -0.1 is rejected: must be >= 0"),
    ("fingers[0].mode", "slide", r"fingers\[0\].mode = 'slide' is rejected: .*did you mean 'sliding'"),
    ("fingers[0].location.init", 3.0, r"fingers\[0\].location.init = 3.0 is rejected: .*outside"),
])
def test_bad_key_paths_and_values_name_the_path(raw, path, value, match):
    with pytest.raises(StudyError, match=match):
        plan(raw, parameters=[{"path": path, "values": [value]}])


def test_an_invalid_base_problem_is_a_problem_file_error(raw):
    raw["finger_defaults"]["friction"] = -1.0
    with pytest.raises(ProblemFileError, match="friction") as info:
        plan(raw)
    assert not isinstance(info.value, StudyError)


def test_missing_keys_may_be_added_when_the_reader_knows_them(raw):
    p = plan(raw, parameters=[{"path": "constraints.force_budget", "values": [12.0, 20.0]},
                              {"path": "fingers[1].friction", "values": [0.3]}])
    problem = p.problem_for(p.cases[0])
    assert problem.constraints.force_budget == 12.0
    assert problem.fingers[1].friction == 0.3 and problem.fingers[2].friction == 0.5


# ----------------------------------------------------------------------------------------------------- cases

def test_case_problems_carry_the_substituted_values(raw):
    p = plan(raw, parameters=[{"path": "finger_defaults.friction", "values": [0.25]},
                              {"path": "object.semi_axes[1]", "values": [0.035]},
                              {"path": "load.force[1]", "values": [-4.0]},
                              {"path": "fingers[0].location.init", "values": [1.9]},
                              {"path": "fingers[2].stiffness.max[0]", "values": [1200.0]}],
             modes=["as_given", "rolling", "sliding"])
    assert len(p.cases) == 3
    for case in p.cases:
        problem = p.problem_for(case)
        assert [f.friction for f in problem.fingers] == [0.25, 0.25, 0.25]
        assert tuple(problem.shape.semi_axes) == (0.05, 0.035)
        assert problem.load.force == (0.0, -4.0)
        assert problem.fingers[0].location.value == (1.9,)
        assert problem.fingers[2].stiffness.upper == (1200.0, 2000.0)
        assert problem.fingers[1].stiffness.upper == (2000.0, 2000.0)
        modes = [f.mode for f in problem.fingers]
        assert modes == {"as_given": ["sliding", "rolling", "rolling"], "rolling": ["rolling"] * 3,
                         "sliding": ["sliding"] * 3}[case.mode]
    assert p.base.fingers[0].mode == "sliding" and p.base.load.force == (0.0, -2.0)


def test_vector_and_string_values(raw):
    p = plan(raw, parameters=[{"path": "load.force", "values": [[0.0, -1.0], [0.5, -2.0]]},
                              {"path": "fingers[1].mode", "values": ["rolling", "sliding"]}])
    assert len(p.cases) == 4
    problems = [p.problem_for(c) for c in p.cases]
    assert [q.load.force for q in problems] == [(0.0, -1.0)] * 2 + [(0.5, -2.0)] * 2
    assert [q.fingers[1].mode for q in problems] == ["rolling", "sliding"] * 2


def test_a_rejected_combination_is_left_to_the_run(raw):
    # each value alone is valid; min s_x = 1500 with max s_x = 1000 is not: planned, rejected when built
    p = plan(raw, parameters=[{"path": "fingers[2].stiffness.min[0]", "values": [100.0, 1500.0]},
                              {"path": "fingers[2].stiffness.max[0]", "values": [1000.0, 2000.0]}])
    assert len(p.cases) == 4
    bad = next(c for c in p.cases if c.params["fingers[2].stiffness.min[0]"] == 1500.0
               and c.params["fingers[2].stiffness.max[0]"] == 1000.0)
    with pytest.raises(ProblemFileError, match=r"fingers\[2\].stiffness.min: min s_x = 1500 N/m is above max"):
        case_problem(p.problem, bad)
    for c in p.cases:
        if c is not bad:
            p.problem_for(c)


def test_no_study_table_is_one_case(raw):
    p = plan_study(raw)
    assert len(p.cases) == 1 and p.cases[0].mode == "as_given" and p.cases[0].params == {}
    assert p.study.name == "plan-test"
    assert p.study.multistart is None


def test_fingerprint_tracks_the_problem_and_multistart(raw):
    a = plan(raw, multistart=2, parameters=[{"path": "load.moment", "values": [0.0, 0.01]}])
    b = plan(raw, multistart=2, parameters=[{"path": "load.moment", "values": [0.0, 0.01, 0.02]}])
    c = plan(raw, multistart=3, parameters=[{"path": "load.moment", "values": [0.0, 0.01]}])
    raw2 = tomllib.loads(PROBLEM)
    raw2["load"]["force"] = [0.0, -2.5]
    d = plan(raw2, multistart=2, parameters=[{"path": "load.moment", "values": [0.0, 0.01]}])
    assert a.fingerprint() == b.fingerprint()  # a larger sweep of the same problem resumes the smaller one
    assert a.fingerprint() != c.fingerprint()
    assert a.fingerprint() != d.fingerprint()
    assert {x.id for x in a.cases} <= {x.id for x in b.cases}


def test_load_study_with_overrides(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(PROBLEM + '\n[study]\nmultistart = 2\n[[study.parameters]]\npath = "load.moment"\n'
                              'values = [0.0, 0.01]\n', encoding="utf-8")
    p = load_study(path, overrides={"constraints.stiffness_budget": 2500.0}, multistart=5)
    assert p.study.multistart == 5
    assert p.base.constraints.stiffness_budget == 2500.0
    assert p.problem_for(p.cases[1]).constraints.stiffness_budget == 2500.0
    assert p.study.name == "plan-test" and p.source == str(path)
    assert "study" not in p.problem


@pytest.mark.parametrize("path", sorted((ROOT / "problems").glob("study-*.toml")), ids=lambda p: p.name)
def test_example_study_files_plan(path):
    p = load_study(path)
    assert p.cases
    assert len({c.id for c in p.cases}) == len(p.cases)
    for case in (p.cases[0], p.cases[-1]):
        problem = p.problem_for(case)
        assert math.isfinite(problem.fingers[0].friction)


def test_study_example_files_exist():
    assert len(list((ROOT / "problems").glob("study-*.toml"))) >= 2


# ----------------------------------------------------------------------------------------- the key-path module

def test_format_path_examples_and_inverse():
    from graspopt.keypaths import format_path, parse_path

    assert format_path("fingers", 1, "stiffness", 0) == "fingers[1].stiffness[0]"
    assert format_path("constraints", "stiffness_budget") == "constraints.stiffness_budget"
    assert format_path("object", "semi_axes", 1) == "object.semi_axes[1]"
    assert format_path("fingers[1]", "force", "max", 0) == "fingers[1].force.max[0]"
    assert format_path("a", 0, 2) == "a[0][2]" and format_path("", "a") == "a"
    assert parse_path("fingers[1].stiffness[0]") == ("fingers", 1, "stiffness", 0)
    # the study module's names are the same functions' spelling
    assert parse_key_path("fingers[1].stiffness[0]") == parse_path("fingers[1].stiffness[0]")
    assert format_key_path(("fingers", 1, "stiffness", 0)) == format_path("fingers", 1, "stiffness", 0)


@given(st.lists(st.tuples(_names, st.lists(st.integers(0, 10**6), max_size=3)), min_size=1, max_size=6))
def test_format_path_and_parse_path_are_inverse(parts):
    from graspopt.keypaths import format_path, parse_path

    tokens = tuple(itertools.chain.from_iterable([name, *indices] for name, indices in parts))
    text = format_path(*tokens)
    assert parse_path(text) == tokens
    assert format_path(*parse_path(text)) == text


def test_key_path_errors_are_one_type():
    from graspopt.keypaths import KeyPathError, format_path, get_path, parse_path, set_path
    from graspopt.model import GraspInputError

    assert issubclass(KeyPathError, GraspInputError) and issubclass(KeyPathError, KeyError)
    for call in (lambda: parse_path("a..b"), lambda: parse_path(None), lambda: parse_path("x" * 2000),
                 lambda: format_path("a", -1), lambda: format_path(0, "a"),
                 lambda: get_path({"a": [1]}, "a[1]"), lambda: get_path({"a": 1}, "a.b"),
                 lambda: set_path({"a": [1]}, "a.b", 2), lambda: get_path({}, "a")):
        with pytest.raises(KeyPathError) as info:
            call()
        assert str(info.value) and "Traceback" not in str(info.value)
    with pytest.raises(TypeError, match="str or an int"):
        format_path("a", 1.5)
    with pytest.raises(KeyPathError, match=r"a has 1 entry, so index \[1\] does not exist"):
        get_path({"a": [1]}, "a[1]")


def test_problem_file_messages_use_the_key_path_spelling(raw):
    """Every key in an error is the same spelling the parser reads back: fingers[k] (0-based), dots."""
    from graspopt.keypaths import parse_path

    data = copy.deepcopy(raw)
    data["fingers"][2]["stiffness"] = {"min": [100.0, -1.0], "max": [2000.0, 2000.0]}
    data["fingers"][1]["friction"] = "high"
    with pytest.raises(ProblemFileError) as info:
        case_problem(data, plan(raw).cases[0])
    keys = [e.key for e in info.value.errors]
    assert "fingers[1].friction" in keys and "fingers[2].stiffness.min" in keys
    for key in keys:
        parse_path(key)


# ------------------------------------------------------------------------------ hardening of the [study] table

@pytest.mark.parametrize(("study", "key", "fragment"), [
    ({"parameters": [{"path": "load.moment", "values": [0.0, math.nan]}]}, "study.parameters[0].values[1]",
     "must be finite"),
    ({"parameters": [{"path": "load.force", "values": [[0.0, math.inf]]}]}, "study.parameters[0].values[0][1]",
     "must be finite"),
    ({"parameters": [{"path": "load.moment", "linspace": [0.0, -math.inf, 3]}]}, "study.parameters[0].linspace[1]",
     "must be finite"),
    ({"parameters": [{"path": "load.moment", "values": [datetime.date(1979, 5, 27)]}]},
     "study.parameters[0].values[0]", "date/time"),
    ({"seed": datetime.time(7, 32)}, "study.seed", "date/time"),
    ({"parameters": [{"path": "load.moment", "values": [10**400]}]}, "study.parameters[0].values[0]",
     "out of range"),
    ({"parameters": [{"path": "load.moment", "linspace": [0.0, 1.0, 10**9]}]}, "study.parameters[0].linspace",
     "1000000000 values is more than the 100000"),
    ({"parameters": [{"path": "load.moment", "uniform": [0.0, 1.0], "samples": 10**9}]},
     "study.parameters[0].samples", "more than the 100000"),
    ({"modes": ["rolling", "sliding"],
      "parameters": [{"path": "load.moment", "linspace": [0.0, 1.0, 400]},
                     {"path": "finger_defaults.friction", "linspace": [0.1, 1.0, 200]}]}, "study",
     "the plan has 160000 cases"),
    ({"combin": "grid"}, "study.combin", "did you mean 'combine'"),
    ({"name": "sweep\n"}, "study.name", "cannot name a results folder"),
])
def test_bad_study_tables_are_refused_before_planning(raw, study, key, fragment):
    with pytest.raises(StudyError) as info:
        plan(raw, **study)
    assert key in [e.key for e in info.value.errors], info.value
    assert fragment in str(info.value)


def test_the_case_limit_can_be_raised_and_counts_modes(raw):
    study = {"modes": ["rolling", "sliding"], "parameters": [{"path": "load.moment", "linspace": [0.0, 1.0, 30]}]}
    with pytest.raises(StudyError, match="the plan has 60 cases, more than the 59"):
        plan_study(raw, study=study, max_cases=59)
    assert len(plan_study(raw, study=study, max_cases=60).cases) == 60
    zipped = {"combine": "zip", "parameters": [{"path": "load.moment", "linspace": [0.0, 1.0, 30]},
                                              {"path": "finger_defaults.friction", "linspace": [0.1, 1.0, 30]}]}
    assert len(plan_study(raw, study=zipped, max_cases=30).cases) == 30


def test_deeply_nested_study_tables_are_refused(raw):
    deep: object = 1.0
    for _ in range(2000):
        deep = [deep]
    with pytest.raises(StudyError, match="nested too deeply"):
        plan(raw, parameters=[{"path": "load.moment", "values": deep}])
