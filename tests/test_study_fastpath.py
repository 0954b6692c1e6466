"""The fast paths of a study run: a case's problem with only its own values scanned, and the guided chunk sizes.

Each fast path is checked against the path it shortens (the full problem-file reader; a fixed chunk size), on
problems and errors alike. No solves here.
"""

from __future__ import annotations

import datetime
import tomllib

import pytest
from test_study import PROBLEM as PLAN_PROBLEM

from graspopt.problem_file import ProblemFileError, problem_file_from_dict, problem_from_dict
from graspopt.problem_writer import problem_to_dict
from graspopt.study import Case, base_scan_clean, case_problem, case_problem_dict, parse_key_path, plan_study
from graspopt.study_runner import CHUNK_SECONDS, MAX_CHUNK, default_chunk_size, guided_chunk_size, timed_chunk_size

# The problem of tests/test_study.py (three fingers on an ellipse, finger 0 frictionless, finger 2 with its own
# stiffness table; SI units), under its own name.
PROBLEM = PLAN_PROBLEM.replace('name = "plan-test"', 'name = "fastpath-test"')


@pytest.fixture()
def raw():
    return tomllib.loads(PROBLEM)


def nested(levels: int) -> list:
    """``[[...[1.0]...]]``, ``levels`` arrays deep."""
    value: list | float = 1.0
    for _ in range(levels):
        value = [value]
    return value


def full_reader(plan, case):
    """The case's problem by the full reader (every value of the dict scanned)."""
    return case_problem(plan.problem, case, source=plan.source, default_name=plan.base.name, base_scanned=False)


def test_fast_case_problems_equal_the_full_readers(raw):
    plan = plan_study(raw, source="t.toml", study={
        "modes": ["as_given", "rolling", "sliding"],
        "parameters": [{"path": "object.semi_axes[1]", "values": [0.02, 0.035]},
                       {"path": "fingers[2].stiffness.max[0]", "values": [1500.0, 2500.0]},
                       {"path": "finger_defaults.friction", "values": [0.2, 0.9]},
                       {"path": "load.force", "values": [[0.0, -1.0], [0.3, -4.0]]},
                       {"path": "constraints.stiffness_budget", "values": [2500.0, 4000.0]}]})
    assert plan._base_scanned and len(plan.cases) == 3 * 2 ** 5
    for case in plan.cases:
        fast, full = plan.problem_for(case), full_reader(plan, case)
        assert problem_to_dict(fast) == problem_to_dict(full)
        assert fast.source == full.source == "t.toml" and fast.name == full.name == "fastpath-test"
        assert [f.mode for f in fast.fingers] == [f.mode for f in full.fingers]
    # and the values really are the case's (not the base's): one case read back by hand
    case = next(c for c in plan.cases if c.mode == "as_given" and c.params["object.semi_axes[1]"] == 0.02
                and c.params["constraints.stiffness_budget"] == 4000.0)
    problem = plan.problem_for(case)
    assert problem.constraints.stiffness_budget == 4000.0
    assert problem_to_dict(problem)["object"]["semi_axes"] == [0.05, 0.02]


def test_a_rejected_combination_gives_the_full_readers_errors(raw):
    # each value alone is valid; min s_x = 1500 with max s_x = 1000 is not
    plan = plan_study(raw, study={"parameters": [{"path": "fingers[2].stiffness.min[0]", "values": [100.0, 1500.0]},
                                                 {"path": "fingers[2].stiffness.max[0]", "values": [1000.0, 2000.0]}]})
    bad = next(c for c in plan.cases if c.params == {"fingers[2].stiffness.min[0]": 1500.0,
                                                     "fingers[2].stiffness.max[0]": 1000.0})
    with pytest.raises(ProblemFileError) as fast:
        plan.problem_for(bad)
    with pytest.raises(ProblemFileError) as full:
        full_reader(plan, bad)
    assert str(fast.value) == str(full.value)
    assert "fingers[2].stiffness.min: min s_x = 1500 N/m is above max" in str(fast.value)


@pytest.mark.parametrize("value, message", [
    (datetime.date(2024, 1, 1), "got the TOML date/time 2024-01-01"),
    (1e300, "out of range: 1e+300"),
    (10 ** 400, "out of range: an integer of 401 digits"),
    (nested(30), "nested too deeply"),
])
def test_a_substituted_value_that_fails_the_scan_gives_the_full_readers_error(raw, value, message):
    """A case built by hand (not planned: a plan refuses such values) with a value only the structural scan
    rejects: the fast path scans the substituted values and reports exactly what the full reader reports."""
    path = "constraints.stiffness_budget"
    case = Case("x", 0, {path: value}, "as_given")
    with pytest.raises(ProblemFileError) as fast:
        case_problem(raw, case, base_scanned=True)
    with pytest.raises(ProblemFileError) as full:
        case_problem(raw, case)
    assert str(fast.value) == str(full.value)
    assert message in str(fast.value)


def test_substituted_values_are_scanned_at_their_key_path(raw):
    """The scan of a substituted value uses its key path: a tiny non-zero number is refused in [object] only."""
    tiny = 1e-60
    data = case_problem_dict(raw, {"object.semi_axes[1]": tiny})
    with pytest.raises(ProblemFileError, match=r"object.semi_axes\[1\]") as fast:
        problem_file_from_dict(data, substituted={parse_key_path("object.semi_axes[1]"): tiny})
    with pytest.raises(ProblemFileError) as full:
        problem_from_dict(data)
    assert str(fast.value) == str(full.value)


def test_base_scan_clean(raw):
    assert base_scan_clean(raw)
    raw["load"]["when"] = datetime.date(2024, 1, 1)
    assert not base_scan_clean(raw)
    assert not base_scan_clean(None) and not base_scan_clean([raw])


def test_a_base_that_fails_the_scan_is_read_in_full(raw):
    """The worker scans the study's raw problem once a chunk: a base with a date in it is not taken as scanned,
    and every case of it is refused with the full reader's message."""
    from graspopt.study_worker import run_chunk

    raw["object"]["made"] = datetime.date(2024, 1, 1)
    case = Case("c0", 0, {"constraints.stiffness_budget": 2500.0}, "as_given")
    [row] = run_chunk({"problem": raw, "multistart": 1}, [case.to_dict()])
    assert row["status"] == "invalid" and "object.made: expected a number" in row["error"]
    assert "TOML date/time 2024-01-01" in row["error"]


# ----------------------------------------------------------------------------------------------------- chunks

def test_guided_chunk_size_by_hand():
    # 2 workers, at most 16 a chunk: ceil(queued / 4) below 64 queued cases, 16 above
    assert [guided_chunk_size(16, q, 2) for q in (500, 64, 63, 40, 13, 5, 4, 3, 1)] == [16, 16, 16, 10, 4, 2, 1,
                                                                                      1, 1]
    assert guided_chunk_size(16, 7, 1) == 4 and guided_chunk_size(3, 1000, 8) == 3


@pytest.mark.parametrize("pending, workers", [(1, 1), (7, 2), (100, 2), (500, 2), (1000, 3), (33, 8)])
def test_guided_chunks_cover_the_queue_and_end_small(pending, workers):
    """The chunks of a run (the runner takes each from the front of the queue): every case once, in order, never
    above the run's chunk size, never growing, and one case a chunk once at most 2 per worker are queued (so the
    workers finish within a case of each other)."""
    size = default_chunk_size(pending, workers)
    queued, chunks = pending, []
    while queued:
        n = min(guided_chunk_size(size, queued, workers), queued)
        chunks.append((queued, n))
        queued -= n
    sizes = [n for _, n in chunks]
    assert sum(sizes) == pending and all(1 <= n <= size for n in sizes)
    assert all(a >= b for a, b in zip(sizes, sizes[1:], strict=False))
    assert all(n == 1 for q, n in chunks if q <= 2 * workers)


def test_timed_chunk_size_by_hand():
    # about 0.15 s of work a chunk, at most 32 cases and ceil(pending / (8 workers)), at least 1
    assert timed_chunk_size(0.005, 500, 2) == 30  # ceil(0.15 / 0.005)
    assert timed_chunk_size(0.010, 500, 2) == 15
    assert timed_chunk_size(0.001, 500, 2) == 32  # MAX_CHUNK
    assert timed_chunk_size(0.001, 40, 2) == 3  # ceil(40 / 16): short studies stay balanced
    assert timed_chunk_size(1.6, 500, 2) == 1  # a robust case: one a chunk
    assert timed_chunk_size(0.0, 10_000, 2) == MAX_CHUNK == 32
    assert CHUNK_SECONDS == 0.15
