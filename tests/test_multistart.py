"""The multi-start search (graspopt/multistart.py): methods "auto", "ipopt", "sqp"; strategies "multistart",
"adaptive", "global"; the stopping rule, the local optima and the summary line.

For "auto" the reference is the IPOPT path itself (method "ipopt" on the same problem, multistart and seed): it
must return an IPOPT status and a point that passes the independent constraint check, with at least as many starts
reaching the best value; its optimum must be the one IPOPT converges to at tol 1e-12 (1e-8 relative). (At the
default tol 1e-8, IPOPT's own value lies up to 2.2e-8 below that, the barrier's offset from the active bounds; the
polish's Newton-refined point sits on them: docs/performance.md.)
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import graspopt
from graspopt import multistart as ms
from graspopt import search
from graspopt.conventions import is_success
from graspopt.mechanics import grasp_gradient_hessian
from graspopt.model import GraspInputError
from graspopt.optimize import FEASIBILITY_RTOL, STATUS_TABLE, GraspOptimizer, constraint_rows
from graspopt.problem import characteristic_length

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
CATALOG = [p for p in sorted(PROBLEMS.glob("*.toml")) if "study" not in tomllib.loads(p.read_text())]
MULTISTART = 20


SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def catalog():
    """name -> (problem, optimizer, {seed: IPOPT-path result}) for every catalog problem."""
    out = {}
    for path in CATALOG:
        problem = graspopt.load_problem(path).replace(robust=None)  # the nominal NLP ([robust] is another objective)
        refs = {seed: graspopt.solve(problem, multistart=MULTISTART, seed=seed, method="ipopt",
                                     strategy="multistart") for seed in SEEDS}
        out[path.stem] = (problem, GraspOptimizer(problem), refs)
    return out


@pytest.fixture(scope="module")
def tight_optima(catalog):
    """name -> the best value IPOPT reaches at tol 1e-12 from the seed-0 starts (N/m): the optimum to ~1e-12."""
    out = {}
    for name, (problem, _, _) in catalog.items():
        tight = problem.replace(solver=dataclasses.replace(problem.solver, tol=1e-12))
        out[name] = graspopt.solve(tight, multistart=MULTISTART, seed=0, method="ipopt",
                                   strategy="multistart").min_eigenvalue
    return out


def lambda_min_from_contacts(result) -> float:
    """lambda_min of D H D (N/m) recomputed from the result's contacts, D = diag(1, 1, 1/L_c)."""
    _, H = grasp_gradient_hessian(result.contacts, result.problem.load)
    D = np.diag([1.0, 1.0, 1.0 / characteristic_length(result.problem)])
    return float(np.linalg.eigvalsh(D @ H @ D)[0])


@pytest.mark.parametrize("name", [p.stem for p in CATALOG])
def test_auto_reaches_ipopt_optimum_from_at_least_as_many_starts(catalog, tight_optima, name):
    """Per seed IPOPT's optimum (the tol-1e-12 one, 1e-8 relative), IPOPT's status, a feasible point; over the
    seeds together (60 starts: one seed's 20 are too few to compare two methods) the default search ("auto",
    adaptive) reaches the best from at least as many starts. (Start for start, SQP reaches the best less often
    than IPOPT on l_bracket; with the IPOPT reruns of its bound-stopped end points "auto" counts 60 vs 59 of 60
    at the fixed multistart, tests/test_multistart_rerun.py, docs/performance.md.)"""
    problem, opt, refs = catalog[name]
    n_auto = n_ipopt = 0
    for seed, ref in refs.items():
        assert ref.success
        auto = opt.solve(problem, multistart=MULTISTART, seed=seed, method="auto", strategy="multistart")
        assert auto.success and auto.status == ref.status
        assert auto.message in STATUS_TABLE  # an IPOPT return status: the polish's
        best = tight_optima[name]
        assert abs(ref.min_eigenvalue - best) <= 1e-7 * abs(best)  # the reference's optimum is the IPOPT path's
        assert abs(auto.min_eigenvalue - best) <= 1e-8 * abs(best)
        # the reported value is the contacts' own, every constraint holds there (independent of the NLP)
        assert auto.min_eigenvalue == pytest.approx(lambda_min_from_contacts(auto), rel=1e-12)
        rows = constraint_rows(problem, auto.contacts, auto.locations)
        assert max(r.relative_violation for r in rows) <= FEASIBILITY_RTOL
        assert auto.multistart.n_starts == MULTISTART
        assert (auto.multistart.method, auto.multistart.strategy) == ("auto", "multistart")
        # the summary's count is what its values say
        top = auto.min_eigenvalue
        counted = sum(1 for v, s in zip(auto.multistart.values, auto.multistart.statuses, strict=True)
                      if is_success(s) and abs(v - top) <= auto.multistart.rtol * abs(top))
        assert counted == auto.multistart.n_reached_best
        assert set(auto.multipliers) == set(ref.multipliers)
        default = opt.solve(problem, multistart=MULTISTART, seed=seed)
        assert default.multistart.strategy == "adaptive" and default.multistart.n_starts >= MULTISTART
        assert abs(default.min_eigenvalue - best) <= 1e-8 * abs(best)
        n_auto += default.multistart.n_reached_best
        n_ipopt += ref.multistart.n_reached_best
    assert n_auto >= n_ipopt


def test_adaptive_starts_extend_the_multistart_sequence(catalog):
    """The adaptive strategy's first starts are the fixed multistart's (one uniform stream per seed): with IPOPT on
    both, the same values start by start; it adds starts only while the stopping rule asks."""
    problem, opt, refs = catalog["flagship_sliding"]
    ref = refs[0]
    adaptive = opt.solve(problem, multistart=MULTISTART, seed=0, method="ipopt", strategy="adaptive",
                         sqp_options=None)
    n = adaptive.multistart.n_starts
    assert n >= MULTISTART
    np.testing.assert_allclose(adaptive.multistart.values[:MULTISTART], ref.multistart.values, rtol=1e-10)
    ok = [v for v, s in zip(adaptive.multistart.values, adaptive.multistart.statuses, strict=True) if is_success(s)]
    w = len(ms.cluster_optima([(v, ()) for v in ok]))
    assert ms.estimated_unseen(len(ok), w) < 1.0 or n == ms.make_plan(
        "ipopt", "adaptive", MULTISTART, None, free_locations=True, warm=False).budget


def test_sqp_end_points_are_feasible_and_not_above_the_optimum(catalog):
    problem, opt, refs = catalog["flagship"]
    ref = refs[0]
    sqp = opt.solve(problem, multistart=MULTISTART, seed=0, method="sqp", strategy="multistart")
    ok = [v for v, s in zip(sqp.multistart.values, sqp.multistart.statuses, strict=True) if is_success(s)]
    assert len(ok) >= MULTISTART // 2
    assert max(ok) <= ref.min_eigenvalue * (1 + 1e-6)
    assert sqp.success  # the independent constraint check at the returned point passed
    assert sqp.min_eigenvalue == pytest.approx(ref.min_eigenvalue, rel=1e-6)
    assert sqp.min_eigenvalue == pytest.approx(lambda_min_from_contacts(sqp), rel=1e-12)


def test_fallback_to_ipopt_when_every_sqp_start_fails(catalog):
    problem, opt, _ = catalog["flagship"]
    hopeless = ms.SQPOptions(max_iter=1, rerun_failures=False)
    sqp = opt.solve(problem, multistart=5, seed=0, method="sqp", strategy="multistart", sqp_options=hopeless)
    assert not any(is_success(s) for s in sqp.multistart.statuses)
    auto = opt.solve(problem, multistart=5, seed=0, method="auto", strategy="multistart", sqp_options=hopeless)
    direct = opt.solve(problem, multistart=5, seed=0, method="ipopt", strategy="multistart")
    assert auto.multistart.values == direct.multistart.values
    assert auto.min_eigenvalue == direct.min_eigenvalue


def test_failed_sqp_starts_are_rerun_by_ipopt(catalog):
    """With one SQP iteration every start fails and is rerun by IPOPT from the same start."""
    problem, opt, _ = catalog["flagship"]
    short = ms.SQPOptions(max_iter=1)
    auto = opt.solve(problem, multistart=5, seed=0, method="auto", strategy="multistart", sqp_options=short)
    direct = opt.solve(problem, multistart=5, seed=0, method="ipopt", strategy="multistart")
    # start 0 is solved in M's own order on both paths: identical IPOPT runs
    assert auto.multistart.values[0] == pytest.approx(direct.multistart.values[0], rel=1e-12)
    assert auto.min_eigenvalue == pytest.approx(direct.min_eigenvalue, rel=1e-8)


@pytest.mark.parametrize(("field", "value"), [("qpsol", "gurobi"), ("hessian", "bfgs"), ("convexify", "clip"),
                                              ("max_iter", 0), ("polish", 1.5), ("lbfgs_memory", True),
                                              ("tol", -1.0), ("tol", math.nan)])
def test_options_name_the_bad_field(field, value):
    with pytest.raises(ValueError, match=f"^{field} = "):
        ms.SQPOptions(**{field: value})


def test_solvers_are_built_once_per_order(catalog):
    _, opt, _ = catalog["block"]
    assert opt.sqp_solver() is opt.sqp_solver()
    assert opt.sqp_solver((2, 0, 1)) is not opt.sqp_solver()
    assert opt.sqp_solver(options=ms.SQPOptions(lbfgs_memory=10)) is not opt.sqp_solver()


def test_infeasible_before_solving_is_the_ipopt_paths_verdict(catalog):
    problem, opt, _ = catalog["block"]
    bad = problem.replace(constraints=dataclasses.replace(problem.constraints, min_normal_force=1e4))  # > |f_x| max
    auto = opt.solve(bad, multistart=3, seed=0, method="auto")
    direct = graspopt.solve(bad, multistart=3, seed=0, method="ipopt")
    assert direct.status == "infeasible"
    assert (auto.status, auto.diagnosis, auto.multistart.n_starts) == (direct.status, direct.diagnosis, 0)


# ------------------------------------------------------------------------------------------ stopping rule

def test_estimated_unseen_by_hand():
    # Boender & Rinnooy Kan: total W = w (n - 1) / (n - w - 2); unseen = W - w
    assert ms.estimated_unseen(6, 1) == pytest.approx(5 / 3 - 1)
    assert ms.estimated_unseen(20, 3) == pytest.approx(3 * 19 / 15 - 3)
    assert ms.estimated_unseen(3, 1) == math.inf  # n <= w + 2: no estimate
    assert ms.estimated_unseen(10, 0) == math.inf
    # the adaptive threshold 1: one optimum seen from 6 starts is enough, two need 11 starts (hand: n > w^2 + 2w + 2)
    assert ms.estimated_unseen(6, 1) < 1 <= ms.estimated_unseen(5, 1)
    assert ms.estimated_unseen(11, 2) < 1 <= ms.estimated_unseen(10, 2)


def test_cluster_optima_by_value():
    points = [(100.0, (1.0,)), (99.0, (2.0,)), (100.0 * (1 - 5e-6), (1.5,)), (99.0 * (1 + 2e-5), (3.0,))]
    optima = ms.cluster_optima(points, rtol=1e-5)
    assert [(o.value, o.locations, o.n_starts) for o in optima] == [
        (100.0, (1.0,), 2), (99.0 * (1 + 2e-5), (3.0,), 1), (99.0, (2.0,), 1)]


def test_plans():
    assert ms.make_plan("auto", "multistart", 7, None, free_locations=True, warm=False).budget == 7
    assert ms.make_plan("auto", "adaptive", 20, None, free_locations=True, warm=False).budget == 200
    assert ms.make_plan("auto", "adaptive", 3, None, free_locations=True, warm=False).budget == 100
    assert ms.make_plan("auto", "adaptive", 20, 50, free_locations=True, warm=False).budget == 50
    assert ms.make_plan("auto", "adaptive", 20, None, free_locations=False, warm=False).budget == 20
    assert ms.make_plan("auto", "adaptive", 20, None, free_locations=True, warm=True).budget == 20
    glob = ms.make_plan("sqp", "global", 20, None, free_locations=True, warm=False)
    assert glob.budget == 1000 and glob.unseen < 1.0
    with pytest.raises(GraspInputError, match="^solver.method = 'fast'"):
        ms.make_plan("fast", "adaptive", 20, None, free_locations=True, warm=False)
    with pytest.raises(GraspInputError, match="^solver.strategy = 'best'"):
        ms.make_plan("auto", "best", 20, None, free_locations=True, warm=False)


# ------------------------------------------------------------------------------- options, files, results

@pytest.mark.parametrize(("field", "value"), [("method", "fast"), ("strategy", "exhaustive"), ("max_starts", 0),
                                              ("max_starts", 2.5)])
def test_solver_options_name_the_bad_field(field, value):
    with pytest.raises(GraspInputError, match=f"^{field} = "):
        graspopt.problem.SolverOptions(**{field: value})


def test_problem_file_solver_keys(tmp_path):
    text = (PROBLEMS / "flagship.toml").read_text()
    good = tmp_path / "good.toml"
    good.write_text(text.replace("[solver]", '[solver]\nmethod = "sqp"\nstrategy = "global"\nmax_starts = 40'))
    solver = graspopt.load_problem(good).solver
    assert (solver.method, solver.strategy, solver.max_starts) == ("sqp", "global", 40)
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("[solver]", '[solver]\nmethod = "fast"'))
    with pytest.raises(ValueError, match="solver.method") as info:
        graspopt.load_problem(bad)
    assert "auto" in str(info.value) and "Traceback" not in str(info.value)
    # written back (design files, result.json): the keys round-trip
    from graspopt.problem_file import problem_from_toml, problem_to_toml

    again = problem_from_toml(problem_to_toml(graspopt.load_problem(good))).problem.solver
    assert again == solver


def test_progress_local_optima_and_summary_line(catalog):
    problem, opt, _ = catalog["four_fingers"]
    calls = []
    res = opt.solve(problem, multistart=12, seed=0, strategy="multistart", progress=lambda d, t: calls.append((d, t)))
    assert calls == [(i, 12) for i in range(1, 13)]
    optima = res.local_optima
    assert optima and optima[0].value == pytest.approx(res.min_eigenvalue, rel=1e-6)
    assert sum(o.n_starts for o in optima) == sum(is_success(s) for s in res.multistart.statuses)
    assert [o.value for o in optima] == sorted((o.value for o in optima), reverse=True)
    n = len(optima)
    line = res.multistart.summary_line()
    assert line == (f"best of {n} local optim{'um' if n == 1 else 'a'}, reached from "
                    f"{res.multistart.n_reached_best} of 12 starts")
    assert line in res.summary()
    back = graspopt.result.MultistartSummary.from_dict(res.multistart.to_dict())
    assert back.local_optima == optima and back.method == "auto"
    with pytest.raises(GraspInputError, match="^progress = "):
        opt.solve(problem, multistart=2, progress="tqdm")


def test_global_strategy_checks_the_sdp(catalog):
    problem, opt, refs = catalog["flagship"]
    res = opt.solve(problem, multistart=20, seed=0, strategy="global")
    assert res.multistart.strategy == "global" and res.multistart.sdp_agrees is None
    assert res.multistart.n_starts >= 20
    res = search.check_sdp(res)
    assert res.multistart.sdp_agrees is True
    # the SDP is global at fixed locations: its value is the returned one (1e-6, the SDP's own accuracy here)
    assert res.multistart.sdp_value == pytest.approx(res.min_eigenvalue, rel=1e-6)
    assert res.min_eigenvalue >= refs[0].min_eigenvalue * (1 - 1e-8)
    assert "the fixed-location SDP there agrees" in res.multistart.summary_line()
