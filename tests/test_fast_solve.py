"""The fast path (graspopt.fast_solve): SQP screening of the multi-start starts, IPOPT polish of the best.

The reference is the IPOPT path itself (graspopt.solve on the same problem, multistart and seed): the fast path
must return the same optimum (1e-8 relative), an IPOPT status and a point that passes the independent constraint
check, with at least as many starts reaching the best value.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import graspopt
from graspopt import fast_solve as fs
from graspopt.conventions import is_success
from graspopt.mechanics import grasp_gradient_hessian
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
        problem = graspopt.load_problem(path)
        refs = {seed: graspopt.solve(problem, multistart=MULTISTART, seed=seed) for seed in SEEDS}
        out[path.stem] = (problem, GraspOptimizer(problem), refs)
    return out


def lambda_min_from_contacts(result) -> float:
    """lambda_min of D H D (N/m) recomputed from the result's contacts, D = diag(1, 1, 1/L_c)."""
    _, H = grasp_gradient_hessian(result.contacts, result.problem.load)
    D = np.diag([1.0, 1.0, 1.0 / characteristic_length(result.problem)])
    return float(np.linalg.eigvalsh(D @ H @ D)[0])


@pytest.mark.parametrize("name", [p.stem for p in CATALOG])
def test_auto_reaches_ipopt_optimum_from_at_least_as_many_starts(catalog, name):
    """Per seed the same optimum as the IPOPT path (1e-8 relative), IPOPT's status, a feasible point; over the
    seeds together (60 starts: one seed's 20 are too few to compare two methods) at least as many starts
    reaching the best."""
    problem, opt, refs = catalog[name]
    n_auto = n_ipopt = 0
    for seed, ref in refs.items():
        assert ref.success
        auto = fs.screen_and_polish(opt, problem, MULTISTART, seed)
        assert auto.success and auto.status == ref.status
        assert auto.message in STATUS_TABLE  # an IPOPT return status: the polish's
        assert abs(auto.min_eigenvalue - ref.min_eigenvalue) <= 1e-8 * abs(ref.min_eigenvalue)
        # the reported value is the contacts' own, every constraint holds there (independent of the NLP)
        assert auto.min_eigenvalue == pytest.approx(lambda_min_from_contacts(auto), rel=1e-12)
        rows = constraint_rows(problem, auto.contacts, auto.locations)
        assert max(r.relative_violation for r in rows) <= FEASIBILITY_RTOL
        assert auto.multistart.n_starts == MULTISTART
        # the summary's count is what its values say
        top = auto.min_eigenvalue
        counted = sum(1 for v, s in zip(auto.multistart.values, auto.multistart.statuses, strict=True)
                      if is_success(s) and abs(v - top) <= auto.multistart.rtol * abs(top))
        assert counted == auto.multistart.n_reached_best
        assert set(auto.multipliers) == set(ref.multipliers)
        n_auto += auto.multistart.n_reached_best
        n_ipopt += ref.multistart.n_reached_best
    assert n_auto >= n_ipopt


def test_screen_with_ipopt_reproduces_the_ipopt_path(catalog):
    """Same starts, same pivot-order rule: screening with the IPOPT plugin and the optimizer's own options gives
    the IPOPT path's value at every start."""
    problem, opt, refs = catalog["flagship"]
    ref = refs[0]
    screening = fs.screen(opt, problem, multistart=MULTISTART, seed=0, plugin="ipopt", plugin_options=opt._opts)
    values = np.array([r.value for r in screening.runs])
    np.testing.assert_allclose(values, np.array(ref.multistart.values), rtol=1e-10)
    assert tuple(r.status for r in screening.runs) == ref.multistart.statuses


def test_sqp_end_points_are_feasible_and_not_above_the_optimum(catalog):
    problem, opt, refs = catalog["flagship"]
    ref = refs[0]
    screening = fs.screen(opt, problem, multistart=MULTISTART, seed=0)
    ok = [r for r in screening.runs if is_success(r.status)]
    assert len(ok) >= MULTISTART // 2
    for run in ok:
        # scaled NLP rows and bounds: within the SQP tolerance
        assert run.violation <= 10 * fs.DEFAULT_OPTIONS.tol
        assert run.value <= ref.min_eigenvalue * (1 + 1e-6)
    sqp = fs.sqp_solve(opt, problem, multistart=MULTISTART, seed=0)
    assert sqp.success
    assert sqp.min_eigenvalue == pytest.approx(ref.min_eigenvalue, rel=1e-6)


def test_fallback_to_ipopt_when_every_sqp_start_fails(catalog):
    problem, opt, _ = catalog["flagship"]
    hopeless = fs.FastOptions(max_iter=1, rerun_failures=False)
    screening = fs.screen(opt, problem, multistart=5, seed=0, options=hopeless)
    assert not any(is_success(r.status) for r in screening.runs)
    auto = fs.screen_and_polish(opt, problem, 5, 0, options=hopeless)
    direct = opt.solve(problem, multistart=5, seed=0)
    assert auto.multistart.values == direct.multistart.values
    assert auto.min_eigenvalue == direct.min_eigenvalue


def test_failed_sqp_starts_are_rerun_by_ipopt(catalog):
    """With one SQP iteration every start fails and is rerun by IPOPT from the same start."""
    problem, opt, _ = catalog["flagship"]
    short = fs.FastOptions(max_iter=1)
    auto = fs.screen_and_polish(opt, problem, 5, 0, options=short)
    direct = opt.solve(problem, multistart=5, seed=0)
    # start 0 is solved in M's own order on both paths: identical IPOPT runs
    assert auto.multistart.values[0] == pytest.approx(direct.multistart.values[0], rel=1e-12)
    assert auto.min_eigenvalue == pytest.approx(direct.min_eigenvalue, rel=1e-8)


@pytest.mark.parametrize(("field", "value"), [("qpsol", "gurobi"), ("hessian", "bfgs"), ("convexify", "clip"),
                                              ("max_iter", 0), ("polish", 1.5), ("lbfgs_memory", True),
                                              ("tol", -1.0), ("tol", math.nan)])
def test_options_name_the_bad_field(field, value):
    with pytest.raises(ValueError, match=f"^{field} = "):
        fs.FastOptions(**{field: value})


def test_solvers_are_built_once_per_order(catalog):
    problem, opt, _ = catalog["block"]
    options = fs.DEFAULT_OPTIONS.nlpsol_options()
    assert fs.build_solver(opt, "sqpmethod", options) is fs.build_solver(opt, "sqpmethod", options)
    with pytest.raises(TypeError, match="GraspOptimizer"):
        fs.build_solver(problem, "sqpmethod", options)


def test_infeasible_before_solving_is_the_ipopt_paths_verdict(catalog):
    problem, opt, _ = catalog["block"]
    bad = problem.replace(constraints=dataclasses.replace(problem.constraints, min_normal_force=1e4))  # > |f_x| max
    auto = fs.screen_and_polish(opt, bad, 3, 0)
    direct = graspopt.solve(bad, multistart=3, seed=0)
    assert direct.status == "infeasible"
    assert (auto.status, auto.diagnosis, auto.multistart.n_starts) == (direct.status, direct.diagnosis, 0)
