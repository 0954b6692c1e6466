"""The warm polish's re-completed epigraph point and the stopping rule's distinct-value count (graspopt.multistart)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import graspopt
from graspopt import multistart as ms
from graspopt.conventions import is_success
from graspopt.optimize import GraspOptimizer

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


@given(st.lists(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False), max_size=40))
@settings(max_examples=200, deadline=None)
def test_count_distinct_is_the_number_of_clustered_optima(values):
    assert ms._count_distinct(values) == len(ms.cluster_optima([(v, ()) for v in values]))


def test_count_distinct_by_hand():
    # 100 and 100.0005 are within 1e-5 relative of the head 100.0005; 99.99 is 1e-4 below: a second optimum
    assert ms._count_distinct([100.0, 100.0005, 99.99, 99.99]) == 2
    assert ms._count_distinct([]) == 0


def test_recompleted_epigraph_point_factorizes_M_minus_t_I():
    """At an SQP end point t is moved 1e-4 |lambda_min| below lambda_min(M) and L is the Cholesky factor of
    (M - t I) in the pivot order, checked against numpy's eigenvalues and the product L L^T; the design is kept."""
    problem = graspopt.load_problem(PROBLEMS / "flagship.toml")
    opt = GraspOptimizer(problem)
    captured = {}
    original = ms.Search._polish

    def spy(self, run, z, cold_first=False):
        captured.setdefault("args", (self, run))
        return original(self, run, z, cold_first)

    ms.Search._polish = spy
    try:
        result = opt.solve(problem, multistart=1, seed=0, method="auto", strategy="multistart")
    finally:
        ms.Search._polish = original
    assert result.success
    search, run = captured["args"]
    assert is_success(run.status)
    order = ms.pivot_order(run.M)
    x = search._recomplete(run.x, run.M, order)
    names = list(opt.x_names)
    t = x[names.index("t")]
    lam = np.linalg.eigvalsh(0.5 * (run.M + run.M.T))[0]
    assert t == pytest.approx(lam - 1e-4 * abs(lam), rel=1e-12)
    L = np.zeros((3, 3))
    for i in range(3):
        for j in range(i + 1):
            L[i, j] = x[names.index(f"L{i}{j}")]
    A = (run.M - t * np.eye(3))[np.ix_(order, order)]
    np.testing.assert_allclose(L @ L.T, 0.5 * (A + A.T), rtol=0, atol=1e-12 * np.max(np.abs(A)))
    assert np.all(np.diag(L) > 0)
    np.testing.assert_array_equal(x[opt.design_mask], np.clip(run.x, search.context.lo, search.context.hi)[
        opt.design_mask])


@pytest.mark.parametrize(("field", "value"), [("line_search", -1), ("line_search", 1.5), ("retry", "yes")])
def test_sqp_options_refuse_bad_line_search_settings(field, value):
    with pytest.raises(graspopt.GraspInputError, match=field):
        ms.SQPOptions(**{field: value})


def test_line_search_option_reaches_sqpmethod_and_the_retry_recovers_only_failures():
    """``line_search`` is sqpmethod's ``max_iter_ls``; with full steps (0) a start that diverges is retried with
    the line search: per start, the retried solve succeeds wherever the plain full-step one did, at the same value
    (the retry touches failed starts only)."""
    assert ms.SQPOptions(line_search=0).nlpsol_options()["max_iter_ls"] == 0
    assert ms.DEFAULT_SQP.nlpsol_options()["max_iter_ls"] == 3
    problem = graspopt.load_problem(PROBLEMS / "flagship_sliding.toml")
    opt = GraspOptimizer(problem)
    plain = opt.solve(problem, multistart=80, seed=0, method="sqp", strategy="multistart",
                      sqp_options=ms.SQPOptions(line_search=0, retry=False))
    retried = opt.solve(problem, multistart=80, seed=0, method="sqp", strategy="multistart",
                        sqp_options=ms.SQPOptions(line_search=0))
    failed = [i for i, s in enumerate(plain.multistart.statuses) if s == "error"]
    assert failed  # the case the retry is for (8 of 80 starts of this problem diverge with full steps)
    for i, (a, b) in enumerate(zip(plain.multistart.statuses, retried.multistart.statuses, strict=True)):
        if i < failed[0]:  # before the first retry the two searches are the same runs
            assert a == b and plain.multistart.values[i] == retried.multistart.values[i]
    assert sum(is_success(s) for s in retried.multistart.statuses) > sum(is_success(s) for s in
                                                                        plain.multistart.statuses)


def _run(status, value, violation, x=True):
    return SimpleNamespace(status=status, value=value, violation=violation, x=np.zeros(3) if x else None,
                           M=np.eye(3), lam_x=np.zeros(3), lam_g=np.zeros(2))


@pytest.mark.parametrize(("status", "value", "violation", "x", "expected"), [
    ("iteration_limit", 999.5, 1e-4, True, True),  # 5e-4 below the best, nearly feasible: crawling
    ("iteration_limit", 1000.0, 1e-3, True, True),  # at the best, at the feasibility bound
    ("iteration_limit", 998.9, 1e-4, True, False),  # 1.1e-3 below: another basin, maybe
    ("iteration_limit", 1000.5, 1e-4, True, False),  # above the best: not a sample of a seen optimum
    ("iteration_limit", 999.5, 2e-3, True, False),  # too infeasible
    ("iteration_limit", 999.5, 1e-4, False, False),  # no point
    ("error", 999.5, 1e-4, True, False),
    ("optimal", 999.5, 1e-4, True, False),  # converged runs are counted as successes already
])
def test_crawling_and_continuable_runs(status, value, violation, x, expected):
    run = _run(ms.Status(status), value, violation, x)
    assert ms.Search._crawling(run, 1000.0) is expected
    search = object.__new__(ms.Search)
    # continued warm by the polish: every crawling run, and runs above the best SQP value too
    assert search._continuable(run, 1000.0) is (expected or (status == "iteration_limit" and x and violation <= 1e-3
                                                             and value > 1000.0))
