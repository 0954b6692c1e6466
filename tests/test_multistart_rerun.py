""""auto": the IPOPT rerun of SQP end points stopped on a location bound, and the options of the extra starts
(graspopt.multistart)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import graspopt
from graspopt import multistart as ms
from graspopt.conventions import is_success
from graspopt.optimize import GraspOptimizer

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def spy_search(monkeypatch):
    """The Search objects of the solves that follow (in call order)."""
    searches = []
    original = ms.Search.execute

    def execute(self):
        searches.append(self)
        return original(self)

    monkeypatch.setattr(ms.Search, "execute", execute)
    return searches


@pytest.mark.parametrize(("field", "value"), [("extra_tol", -1.0), ("extra_tol", math.nan), ("extra_tol", True),
                                              ("extra_lbfgs_memory", 0), ("extra_lbfgs_memory", 2.5)])
def test_extra_options_name_the_bad_field(field, value):
    with pytest.raises(ValueError, match=f"^{field} = "):
        ms.SQPOptions(**{field: value})


def test_extra_options_change_only_tol_and_memory():
    base = ms.SQPOptions(max_iter=70, line_search=0)
    extra = base.for_extras()
    assert (extra.tol, extra.lbfgs_memory) == (1e-4, 40)
    assert extra.nlpsol_options()["tol_pr"] == extra.nlpsol_options()["tol_du"] == 1e-4
    assert extra.nlpsol_options()["lbfgs_memory"] == 40
    assert (extra.max_iter, extra.line_search, extra.polish) == (70, 0, base.polish)


@pytest.mark.parametrize(("method", "strategy", "extras_expected"),
                         [("auto", "adaptive", True), ("auto", "multistart", False), ("sqp", "adaptive", False)])
def test_only_the_extra_starts_of_auto_use_the_extra_options(monkeypatch, method, strategy, extras_expected):
    """flagship_sliding runs more than its 20 requested starts under "adaptive": the starts after the 20th are
    screened with ``for_extras()``; the requested starts, every start of "multistart", and every start of "sqp"
    (whose values are the result) with the given options."""
    problem = graspopt.load_problem(PROBLEMS / "flagship_sliding.toml")
    opt = GraspOptimizer(problem)
    used = []
    original = opt.sqp_solver

    def sqp_solver(order=ms.IDENTITY_ORDER, options=ms.DEFAULT_SQP):
        used.append(options)
        return original(order, options)

    monkeypatch.setattr(opt, "sqp_solver", sqp_solver)
    result = opt.solve(problem, multistart=20, seed=0, method=method, strategy=strategy)
    assert result.success
    assert len(used) >= result.multistart.n_starts  # (a retry would add a call; none with line_search 3)
    assert all(o == ms.DEFAULT_SQP for o in used[:20])
    if extras_expected:
        assert result.multistart.n_starts > 20
        assert all(o == ms.DEFAULT_SQP.for_extras() for o in used[20:])
    else:
        assert all(o == ms.DEFAULT_SQP for o in used)


def test_l_bracket_reruns_reach_the_best_from_as_many_starts_as_ipopt(monkeypatch):
    """l_bracket, multistart 20, seeds 0-2: the SQP stops on location bounds at 1199.3, 1056.1, 409.0 N/m from
    starts where IPOPT reaches 1425.55; rerun by IPOPT from their starts, "auto" reaches the best from at least as
    many starts as the IPOPT path, every kept rerun started from an SQP end point on a location bound below the
    best value, and every rerun start is counted at the best."""
    problem = graspopt.load_problem(PROBLEMS / "l_bracket.toml")
    opt = GraspOptimizer(problem)
    searches = spy_search(monkeypatch)
    n_auto = n_ipopt = 0
    for seed in range(3):
        ref = opt.solve(problem, multistart=20, seed=seed, method="ipopt", strategy="multistart")
        auto = opt.solve(problem, multistart=20, seed=seed, method="auto", strategy="multistart")
        assert abs(auto.min_eigenvalue - ref.min_eigenvalue) <= 1e-8 * abs(ref.min_eigenvalue)
        n_ipopt += ref.multistart.n_reached_best
        n_auto += auto.multistart.n_reached_best
        search = searches[-1]
        assert search.reruns, "no start was rerun"
        top = auto.min_eigenvalue
        for i in search.reruns:
            assert is_success(auto.multistart.statuses[i])
            assert abs(auto.multistart.values[i] - top) <= 1e-6 * abs(top)
    assert n_auto >= n_ipopt >= 55


def test_reruns_stop_when_they_do_not_pay(monkeypatch):
    """hard superellipse_heavy: IPOPT from the SQP's bound-stopped starts rarely reaches the best value, so after
    the first misses no more reruns are tried (misses never exceed hits + 1)."""
    problem = graspopt.load_problem(PROBLEMS / "hard" / "superellipse_heavy.toml")
    opt = GraspOptimizer(problem)
    searches = spy_search(monkeypatch)
    result = opt.solve(problem, multistart=20, seed=0)
    assert result.success
    search = searches[-1]
    assert search._rerun_misses >= 1
    assert search._rerun_misses <= search._rerun_hits + 1
    assert result.timings["rerun"] > 0
    assert result.timings["screen"] > 0
