"""The search's per-batch bookkeeping (graspopt.multistart): plain-float pivot order and the incremental
stopping-rule inputs, each checked against the direct computation it replaces."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import graspopt
from graspopt import multistart as ms
from graspopt.conventions import Status, is_success
from graspopt.optimize import GraspOptimizer

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def numpy_pivot_order(A: np.ndarray) -> tuple[int, ...]:
    """Diagonal pivoting of A - lambda_min(A) I written with numpy arrays (the reference)."""
    A = 0.5 * (A + A.T)
    B = A - np.linalg.eigvalsh(A)[0] * np.eye(len(A))
    order, remaining = [], list(range(len(A)))
    while remaining:
        k = max(remaining, key=lambda i: B[i, i])
        order.append(k)
        remaining.remove(k)
        if B[k, k] > 0:
            v = B[:, k] / math.sqrt(B[k, k])
            B = B - np.outer(v, v)
    return tuple(order)


@given(arrays(np.float64, (3, 3), elements=st.floats(-1e4, 1e4, allow_nan=False)))
@settings(max_examples=300, deadline=None)
def test_pivot_order_equals_the_numpy_elimination(A):
    assert ms.pivot_order(A) == numpy_pivot_order(A)


def test_pivot_order_by_hand():
    # diag(1, 1, 3) - 1 I = diag(0, 0, 2): finger coordinate 2 first, then the zero pivots in index order
    assert ms.pivot_order(np.diag([1.0, 1.0, 3.0])) == (2, 0, 1)


@given(st.lists(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False), max_size=40))
@settings(max_examples=200, deadline=None)
def test_count_distinct_of_an_ascending_list_equals_the_unsorted_count(values):
    assert ms._count_distinct(sorted(values), ascending=True) == ms._count_distinct(values)


@pytest.mark.parametrize(("name", "multistart"), [("l_bracket", 10), ("hard/rounded_rectangle", 5)])
def test_adaptive_search_stops_where_the_rescanning_rule_stops(name, multistart):
    """The stopping rule, evaluated from every run after each batch as it was before the bookkeeping became
    incremental, says "stop" exactly at the number of starts the adaptive search ran (and not one batch earlier)."""
    problem = graspopt.load_problem(PROBLEMS / f"{name}.toml")
    opt = GraspOptimizer(problem)
    runs_seen = []
    original = ms.Search.screen

    def spy(self, method):
        runs = original(self, method)
        runs_seen.append((runs, self.plan))
        return runs

    ms.Search.screen = spy
    try:
        opt.solve(problem, multistart=multistart, method="sqp", strategy="adaptive", seed=3)
    finally:
        ms.Search.screen = original
    (runs, plan), = runs_seen

    def rescanned_unseen(prefix):
        ok = [r.value for r in prefix if is_success(r.status) and math.isfinite(r.value) and r.x is not None]
        top = max(ok, default=math.nan)
        near = sum(1 for r in prefix if r.status == Status.ITERATION_LIMIT and r.x is not None
                   and math.isfinite(r.value) and r.violation <= ms.CONTINUE_VIOLATION
                   and top - ms.CONTINUE_RTOL * abs(top) <= r.value <= top) if ok else 0
        return ms.estimated_unseen(len(ok) + near, ms._count_distinct(ok))

    n = len(runs)
    assert plan.n_min < n < plan.budget  # the rule (not the budget) stopped this search
    assert rescanned_unseen(runs) < plan.unseen
    checks = range(plan.n_min, n, plan.batch)  # every earlier check said "go on"
    assert all(rescanned_unseen(runs[:k]) >= plan.unseen for k in checks)
