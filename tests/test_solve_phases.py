"""A solve in phases (``GraspOptimizer.begin``, ``solve_many``) gives exactly what ``solve`` gives.

``solve_many`` runs each phase (set-up, search, result) for every problem in turn, and a study's chunk does the same
(``graspopt.study_worker.run_chunk``): the same Python code case after case, with warm CPU caches. The reference is
``solve`` (and ``run_case``) called problem by problem: every field of the result but its timings and time stamp is
compared, bit for bit, including failed and pre-check results; the timings leave out the time between phases.
"""

from __future__ import annotations

import dataclasses
import time
import tomllib
from pathlib import Path

import pytest
from test_optimize import block_problem
from test_overhead import _constant_infeasible, _degenerate

from graspopt import load_problem, study_worker
from graspopt import multistart as ms
from graspopt.model import GraspInputError
from graspopt.optimize import GraspOptimizer, PendingSolve, StructureError
from graspopt.study import plan_study

ROOT = Path(__file__).resolve().parents[1]

_UNTIMED = ("timings", "timestamp")


def _comparable(result) -> dict:
    """The result's dict without its timings and time stamp (the multi-start summary without its solve times)."""
    data = result.to_dict()
    for key in _UNTIMED:
        data.pop(key)
    data["multistart"].pop("solve_times")
    if data.get("robust"):  # a robust result's own times
        data["robust"] = {k: v for k, v in data["robust"].items() if k not in ("solve_time_s", "timings_s")}
    return data


def _sweep(name: str, n: int):
    """``n`` variants of a catalog problem: its stiffness budget and load swept (one structure)."""
    base = load_problem(ROOT / "problems" / f"{name}.toml")
    budget = base.constraints.stiffness_budget or 3000.0
    out = []
    for i in range(n):
        load = dataclasses.replace(base.load, force=(base.load.force[0], base.load.force[1] * (0.6 + 0.1 * i)))
        constraints = dataclasses.replace(base.constraints, stiffness_budget=budget * (0.8 + 0.05 * i))
        out.append(base.replace(load=load, constraints=constraints, name=f"{name}_{i}"))
    return out


@pytest.mark.parametrize("method", ["ipopt", "sqp", "auto"])
@pytest.mark.parametrize("name", ["flagship", "flagship_sliding", "four_fingers"])
def test_solve_many_equals_solve_one_by_one(name, method):
    problems = _sweep(name, 4)
    opt = GraspOptimizer(problems[0])
    one_by_one = [opt.solve(p, multistart=2, method=method) for p in problems]
    together = opt.solve_many(problems, multistart=2, method=method)
    assert len(together) == len(problems)
    for a, b in zip(one_by_one, together, strict=True):
        assert _comparable(a) == _comparable(b)
    again = opt.solve_many(reversed(problems), multistart=2, method=method)  # the order does not matter either
    for a, b in zip(reversed(one_by_one), again, strict=True):
        assert _comparable(a) == _comparable(b)


@pytest.mark.parametrize("make", [_degenerate, _constant_infeasible])
def test_pre_check_results_in_phases_equal_solves(make):
    """Problems the pre-checks reject (after their search): the same status, diagnosis and fields."""
    problem = make()
    opt = GraspOptimizer(problem)
    reference = opt.solve(problem, multistart=3)
    assert reference.status in ("degenerate", "infeasible")
    [together] = opt.solve_many([problem], multistart=3)
    assert _comparable(together) == _comparable(reference)


def test_contradictory_bounds_are_ready_without_a_search(monkeypatch):
    """A problem whose bounds contradict each other ends while it is set up: no search runs."""
    bad = block_problem(f_min=20.0)  # -f_x >= 20 N but f_x >= -10 N (tests/test_optimize.py)
    opt = GraspOptimizer(bad)
    reference = opt.solve(bad, multistart=1)
    assert reference.status == "infeasible" and "bounds" in reference.diagnosis

    def no_search(self):
        raise AssertionError("a search ran")

    monkeypatch.setattr(ms.Search, "execute", no_search)
    pending = opt.begin(bad, multistart=1)
    pending.search()
    assert _comparable(pending.result()) == _comparable(reference)


def test_a_structure_mismatch_raises_before_any_search(monkeypatch):
    flagship = load_problem(ROOT / "problems" / "flagship.toml")
    other = load_problem(ROOT / "problems" / "four_fingers.toml")
    runs = []
    monkeypatch.setattr(ms.Search, "execute", lambda self: runs.append(self) or pytest.fail("a search ran"))
    with pytest.raises(StructureError):
        GraspOptimizer(flagship).solve_many([flagship, other], multistart=1)
    assert runs == []


def test_phases_run_once_and_their_waits_are_not_timed():
    problem = load_problem(ROOT / "problems" / "flagship.toml")
    opt = GraspOptimizer(problem)
    pending = opt.begin(problem, multistart=1)
    assert isinstance(pending, PendingSolve)
    time.sleep(0.5)
    pending.search()
    pending.search()  # a second call runs nothing
    time.sleep(0.5)
    result = pending.result()
    assert pending.result() is result
    # the solve itself: a few ms of a 1 s wall; the two waits of 0.5 s are not in it
    assert result.timings["solve"] <= result.timings["total"] < 0.5
    assert _comparable(result) == _comparable(opt.solve(problem, multistart=1))


def _chunk_context_and_cases():
    raw = tomllib.loads((ROOT / "problems" / "flagship.toml").read_text(encoding="utf-8"))
    # each value alone is valid; init 1.0 below min 1.5 is not (an invalid case)
    plan = plan_study(raw, study={"multistart": 1, "modes": ["as_given", "sliding"], "parameters": [
        {"path": "constraints.stiffness_budget", "values": [1500.0, 3000.0]},
        {"path": "fingers[0].location.init", "values": [1.8, 1.0]},
        {"path": "fingers[0].location.min", "values": [0.7, 1.5]}]})
    context = {"problem": plan.problem, "default_name": plan.base.name, "multistart": 1}
    return context, [c.to_dict() for c in plan.cases]


_TIMES = ("started_at", "finished_at", "case_time", "cpu_time", "solve_time", "build_time")


def _row_values(row: dict) -> dict:
    out = {k: v for k, v in row.items() if k not in _TIMES}
    if "result" in out:  # the result's JSON without its timings
        import json

        data = json.loads(out["result"])
        for key in _UNTIMED:
            data.pop(key)
        data["multistart"].pop("solve_times")
        out["result"] = data
    return out


def test_a_chunk_in_phases_gives_the_rows_of_its_cases_one_by_one(monkeypatch):
    """run_chunk (each phase for every case) against run_case (each case whole): the same rows, the same keys in
    the same order, for optimal, invalid and failed cases; a case that fails in its search leaves the others."""
    context, cases = _chunk_context_and_cases()
    reference = [study_worker.run_case(context, case) for case in cases]
    rows = study_worker.run_chunk(context, cases)
    assert [list(r) for r in rows] == [list(r) for r in reference]
    assert [_row_values(r) for r in rows] == [_row_values(r) for r in reference]
    statuses = [r["status"] for r in rows]
    assert "invalid" in statuses and "optimal" in statuses

    # a failure in one case's search: that case failed with its traceback, every other row as before
    calls = {"n": 0}
    search = study_worker._search_step

    def failing_search(run):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("injected failure in a search")
        search(run)

    monkeypatch.setattr(study_worker, "_search_step", failing_search)
    rows = study_worker.run_chunk(context, cases)
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) == 1
    assert "injected failure in a search" in failed[0]["error"] and "Traceback" in failed[0]["error"]
    assert "result" not in failed[0] and "stable" not in failed[0]
    for row, ref in zip(rows, reference, strict=True):
        if row["status"] != "failed":
            assert _row_values(row) == _row_values(ref)


def test_graspopt_solve_many_groups_by_structure_and_keeps_the_order():
    """Problems of three structures and a robust one, interleaved: each result is graspopt.solve's."""
    import graspopt

    flagship = _sweep("flagship", 3)
    four = _sweep("four_fingers", 2)
    robust = load_problem(ROOT / "problems" / "robust_top_heavy.toml")
    problems = [flagship[0], four[0], robust, flagship[1], four[1], flagship[2]]
    reference = [graspopt.solve(p, multistart=2, seed=3) for p in problems]
    calls = []
    together = graspopt.solve_many(problems, multistart=2, seed=3, progress=lambda d, t: calls.append((d, t)))
    assert calls == [(k, 6) for k in range(1, 7)]
    assert [r.problem.name for r in together] == [p.name for p in problems]
    for a, b in zip(reference, together, strict=True):
        assert _comparable(a) == _comparable(b)
    assert together[2].robust is not None


def test_solve_many_in_chunks_reports_progress():
    """Chunks of 2 over 5 problems: the results of one chunk of 5, progress after each result."""
    problems = _sweep("flagship", 5)
    opt = GraspOptimizer(problems[0])
    reference = opt.solve_many(problems, multistart=1)
    calls = []
    chunked = opt.solve_many(problems, multistart=1, chunk=2, progress=lambda done, total: calls.append((done, total)))
    assert calls == [(k, 5) for k in range(1, 6)]
    for a, b in zip(reference, chunked, strict=True):
        assert _comparable(a) == _comparable(b)
    for bad in (0, 1.5, True):
        with pytest.raises(GraspInputError, match="chunk"):
            opt.solve_many(problems, chunk=bad)
    with pytest.raises(GraspInputError, match="progress"):
        opt.solve_many(problems, progress="yes")


def test_graspopt_solve_many_refuses_what_is_no_problem():
    import graspopt

    with pytest.raises(TypeError, match=r"problems\[1\] is a dict"):
        graspopt.solve_many([load_problem(ROOT / "problems" / "flagship.toml"), {"fingers": []}])
