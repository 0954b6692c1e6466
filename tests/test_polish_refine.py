"""The "auto" polish's Newton refinement (graspopt.multistart.Search._refine) and IPOPT's verification of it
(GraspOptimizer.confirm_solver): the KKT terms against finite differences, IPOPT accepting the refined point with
no iteration, refusing a perturbed one, and the fallback to the warm IPOPT polish being the earlier path exactly."""

from __future__ import annotations

import numpy as np
import pytest

from graspopt import multistart as ms
from graspopt.examples import flagship_problem
from graspopt.optimize import GraspOptimizer, _scales


def _strip(result) -> dict:
    d = result.to_dict()
    d.pop("timings"), d.pop("timestamp")
    d["multistart"].pop("solve_times")
    return d


@pytest.fixture(scope="module")
def flagship():
    problem = flagship_problem(multistart=1, seed=0)
    return problem, GraspOptimizer(problem)


def test_kkt_values_are_the_derivatives_of_the_constraints(flagship):
    """J = dg/dx and H = the Hessian of f + lam' g, checked by central differences of g (the optimizer's own
    constraint function) and of grad f + J' lam; grad f = -e_t (the objective is -t)."""
    problem, opt = flagship
    rng = np.random.default_rng(3)
    p = opt._parameters(problem, _scales(problem))
    order = (2, 0, 1)
    n = len(opt.x_names)
    x = rng.uniform(0.2, 1.2, n)
    g0, J, grad, H = opt.kkt_values(x, p, np.zeros(len(opt.g_names)), order)
    m = len(g0)
    lam = rng.normal(size=m)
    g, J, grad, H = opt.kkt_values(x, p, lam, order)
    assert np.array_equal(g, g0)
    expected_grad = np.zeros(n)
    expected_grad[opt.x_names.index("t")] = -1.0
    assert np.array_equal(grad, expected_grad)
    h = 1e-6
    J_fd = np.empty((m, n))
    H_fd = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        gp, Jp, _, _ = opt.kkt_values(x + e, p, lam, order)
        gm, Jm, _, _ = opt.kkt_values(x - e, p, lam, order)
        J_fd[:, j] = (gp - gm) / (2 * h)
        H_fd[:, j] = (lam @ Jp - lam @ Jm) / (2 * h)
    scale_J, scale_H = np.abs(J).max(), np.abs(H).max()
    assert np.abs(J - J_fd).max() <= 1e-7 * scale_J
    assert np.abs(H - H_fd).max() <= 1e-7 * scale_H
    assert np.array_equal(H, H.T)


def _refined_points(monkeypatch):
    """Record (search, run, order, refined point) of every refinement."""
    seen = []
    original = ms.Search._refine

    def recording(self, run, order):
        point = original(self, run, order)
        seen.append((self, run, order, point))
        return point

    monkeypatch.setattr(ms.Search, "_refine", recording)
    return seen


def test_the_refined_flagship_optimum_passes_ipopts_test_without_an_iteration(flagship, monkeypatch):
    problem, opt = flagship
    seen = _refined_points(monkeypatch)
    result = opt.solve(problem, multistart=1, method="auto", strategy="multistart")
    assert result.success and str(result.status) == "optimal"
    assert len(seen) == 1
    search, run, order, point = seen[0]
    assert point is not None
    assert result.multistart.iterations[result.multistart.best_index] == 0  # IPOPT's test passed at once
    x, lam_x, lam_g = point
    ctx = search.context
    # the point is feasible to the bounds, and its KKT residual (the refinement's own terms) is at rounding level
    assert np.all(x >= ctx.lo) and np.all(x <= ctx.hi)
    g, J, grad, _ = opt.kkt_values(x, ctx.p, lam_g, order)
    assert np.abs(grad + lam_g @ J + lam_x).max() <= 1e-10
    assert max(float(np.maximum(ctx.lbg - g, g - ctx.ubg).max()), 0.0) <= 1e-10
    # a point moved off it by 1e-5 is refused by the same IPOPT test
    moved = x.copy()
    moved[0] += 1e-5 * (ctx.hi[0] - ctx.lo[0])
    refused = ctx.with_multipliers(lam_x, lam_g).run(moved, opt.confirm_solver(order))
    assert str(refused.status) == "iteration_limit"


def test_a_refused_or_impossible_refinement_falls_back_to_the_warm_polish(flagship, monkeypatch):
    """No refinement (None) gives the earlier path's result; a refinement IPOPT refuses (no Newton step: the raw SQP
    point, ~1e-6 from the optimum) gives that same result, its time counted in the polish."""
    problem, opt = flagship
    problem4 = flagship_problem(multistart=4, seed=5)
    opt4 = GraspOptimizer(problem4)
    with monkeypatch.context() as m:
        m.setattr(ms.Search, "_refine", lambda self, run, order: None)
        earlier = opt4.solve(problem4, method="auto", strategy="multistart")
    with monkeypatch.context() as m:
        m.setattr(ms, "REFINE_STEPS", 0)
        refused = opt4.solve(problem4, method="auto", strategy="multistart")
    assert _strip(refused) == _strip(earlier)
    assert refused.multistart.iterations[refused.multistart.best_index] > 0
    default = opt4.solve(problem4, method="auto", strategy="multistart")
    assert default.multistart.iterations[default.multistart.best_index] == 0
    assert default.min_eigenvalue == pytest.approx(earlier.min_eigenvalue, rel=1e-8)
