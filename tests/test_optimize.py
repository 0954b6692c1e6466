"""The grasp optimizer (graspopt.optimize): hand-derived optimum, feasibility, infeasibility, structure reuse,
determinism and JSON round trip. The NLP-vs-SDP global comparison is in test_certify.py."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from graspopt.energy import grasp_energy_derivatives
from graspopt.examples import flagship_problem
from graspopt.model import GraspInputError, Load
from graspopt.optimize import STATUS_TABLE, GraspOptimizer, StructureError, solve, structure_key
from graspopt.problem import Constraints, FingerSpec, Problem, SolverOptions, Variable, characteristic_length
from graspopt.result import STATUSES, SolveResult, problem_from_dict, problem_to_dict
from graspopt.shapes import Circle, Ellipse, RoundedRectangle, Superellipse

W, R = 0.03, 0.01  # block half-width (m), fingertip radius (m)


def block_problem(*, budget=2000.0, f_min=0.5, load=(0.0, 0.0), force_lower=-10.0, mode="rolling", phi=math.pi):
    """Two fingers on the opposite flat faces x = +-W of a block, hemispherical tips of radius R."""
    fingers = tuple(
        FingerSpec(stiffness=Variable.free((300.0, 300.0), (10.0, 10.0), (1000.0, 1000.0)),
                   force=Variable.free((-1.0, 0.0), (force_lower, -5.0), (-0.001, 5.0)),
                   frame=((px, 0.0), theta, 0.0), tip_curvature=1.0 / R, mode=mode, friction=0.5,
                   stiffness_angle=phi)
        for px, theta in ((W, math.pi), (-W, 0.0)))
    return Problem(fingers=fingers, characteristic_length=W, load=Load(force=load),
                   constraints=Constraints(min_normal_force=f_min, stiffness_budget=budget),
                   solver=SolverOptions(multistart=4, seed=0))


def test_two_finger_block_hand_derived_optimum():
    # Contacts at p = (+-W, 0) on flat faces (kappa_o = 0), tips kappa_f = 1/R, phi = pi (S_L = S).
    # Equilibrium without load: G = (f_x2 - f_x1, f_y2 - f_y1, -W (f_y1 + f_y2)) = 0, so f_y = 0 and both
    # normal forces equal f_n. Per finger W S W^T = s_x w1 w1^T + s_y w2 w2^T with w1 = (-+1, 0, 0),
    # w2 = (0, -+1, -W); the geometric term of (17) is f_x (^{L}p_o . u1 - 1/K) = -f_n (W - R). Summing, with
    # S_x = s_x1 + s_x2, S_y = s_y1 + s_y2, d = s_y1 - s_y2 and L_c = W:
    #     D H D = [[S_x, 0, 0], [0, S_y, d], [0, d, S_y - 2 f_n (W - R) / W^2]]   (N/m).
    # Rayleigh quotients with e_x and e_zeta: lambda_min <= S_x and lambda_min <= S_y - c_n,
    # c_n = 2 f_n (W - R)/W^2 >= c = 2 f_min (W - R)/W^2 (R < W, so pushing harder destabilizes). Hence
    #     lambda_min <= (S_x + S_y - c)/2 <= (B - c)/2          (budget S_x + S_y <= B),
    # attained with f_n = f_min, d = 0, S_x = (B - c)/2, S_y = (B + c)/2 (all within the per-finger bounds):
    # a double eigenvalue (x and zeta), y at S_y.
    B, f_min = 2000.0, 0.5
    c = 2 * f_min * (W - R) / W**2
    expected = (B - c) / 2
    res = solve(block_problem(budget=B, f_min=f_min), multistart=4, seed=0)
    assert res.status == "optimal" and res.success
    assert res.min_eigenvalue == pytest.approx(expected, rel=1e-7)
    assert res.epigraph == pytest.approx(expected, rel=1e-7)
    for contact in res.contacts:
        assert -contact.force[0] == pytest.approx(f_min, rel=1e-6)
        assert contact.force[1] == pytest.approx(0.0, abs=1e-7)
    s = np.array([ct.stiffness for ct in res.contacts])
    assert s[:, 0].sum() == pytest.approx((B - c) / 2, rel=1e-6)
    assert s[:, 1].sum() == pytest.approx((B + c) / 2, rel=1e-6)
    assert s[0, 1] == pytest.approx(s[1, 1], rel=1e-5)
    assert np.sort(res.eigenvalues) == pytest.approx([expected, expected, (B + c) / 2], rel=1e-6)
    assert "stiffness_budget" in res.active_constraints
    # KKT: d lambda*/dB = 1/2, and the scaled NLP (minimize -t/s_ref, budget row sum(s)/s_ref <= B/s_ref) has
    # d f*/d ubg = -lam_g, so the budget multiplier must be 1/2.
    assert res.multipliers["stiffness_budget"] == pytest.approx(0.5, rel=1e-5)
    assert res.multistart.n_reached_best == res.multistart.n_starts == 4


def check_solution(res: SolveResult, problem: Problem, rtol=1e-6):
    """Every constraint of the problem at the returned contacts, recomputed here from the definitions."""
    contacts = res.contacts
    # G and H from the independent energy reference (AD of the potential energy).
    G, H = grasp_energy_derivatives(contacts, problem.load)
    assert np.max(np.abs(G[:2])) <= 1e-9 and abs(G[2]) / characteristic_length(problem) <= 1e-9
    assert res.H == pytest.approx(H, rel=1e-8, abs=1e-8 * np.max(np.abs(H)))
    D = np.diag([1, 1, 1 / characteristic_length(problem)])
    assert res.min_eigenvalue == pytest.approx(np.linalg.eigvalsh(D @ H @ D)[0], rel=1e-8)
    c = problem.constraints

    def within(value, lo, hi):
        size = max(abs(lo), abs(hi))
        assert lo - rtol * size <= value <= hi + rtol * size, (value, lo, hi)

    for k, (ct, f) in enumerate(zip(contacts, problem.fingers, strict=True)):
        for comp in range(2):
            within(ct.stiffness[comp], f.stiffness.lower[comp], f.stiffness.upper[comp])
        within(ct.force[0], f.force.lower[0], min(f.force.upper[0], -c.min_normal_force))
        if f.mode == "rolling":
            within(ct.force[1], f.force.lower[1], f.force.upper[1])
            assert abs(ct.force[1]) <= f.friction * -ct.force[0] * (1 + rtol)
        else:
            assert ct.force[1] == 0.0
            # s'22 (20), recomputed: u2^T S_L u2 + kappa_o kappa_f / K f_x with phi = pi: s_y + ...
            phi = ct.stiffness_angle
            s22 = ct.stiffness[0] * math.sin(phi) ** 2 + ct.stiffness[1] * math.cos(phi) ** 2 \
                + ct.object_curvature * ct.finger_curvature / ct.total_curvature * ct.force[0]
            assert s22 >= c.sliding_margin * (1 - rtol)
        if f.location is not None:
            t = res.locations[k]
            within(t, f.location.lower[0], f.location.upper[0])
            position, angle, kappa = problem.shape.contact_frame(t)
            assert ct.position == pytest.approx(tuple(position), abs=1e-14)
            assert ct.object_curvature == pytest.approx(float(kappa), rel=1e-12)
            assert math.cos(ct.angle - float(angle)) == pytest.approx(1.0, abs=1e-14)
    if c.stiffness_budget is not None:
        assert sum(sum(ct.stiffness) for ct in contacts) <= c.stiffness_budget * (1 + rtol)
    if c.force_budget is not None:
        assert sum(-ct.force[0] for ct in contacts) <= c.force_budget * (1 + rtol)


def test_flagship_solution_satisfies_every_constraint():
    problem = flagship_problem(multistart=6)
    res = solve(problem)
    assert res.status == "optimal"
    assert res.equilibrium_residual <= 1e-9
    check_solution(res, problem)
    assert res.multistart.n_starts == 6 and 1 <= res.multistart.n_reached_best <= 6
    assert max(v for v in res.multistart.values if math.isfinite(v)) == pytest.approx(res.min_eigenvalue, rel=1e-9)
    # the flagship optimum is not "everything at the upper bound": 1474.45 < budget / 2 (all-rolling bound)
    assert res.min_eigenvalue < problem.constraints.stiffness_budget / 2 * (1 - 1e-3)
    assert all(r <= 1e-6 for r in res.residual_groups.values())


def test_sliding_and_tilted_frames_satisfy_constraints():
    base = flagship_problem(multistart=3)
    fingers = tuple(replace(f, mode="sliding" if k < 2 else "rolling",
                            stiffness_angle=Variable.fixed(math.pi - 0.3 * k)) for k, f in enumerate(base.fingers))
    problem = base.replace(fingers=fingers, load=Load(force=(0.3, -1.962), point=(0.005, 0.01), moment=0.01),
                           constraints=Constraints(min_normal_force=0.1, stiffness_budget=3000.0,
                                                   force_budget=12.0, sliding_margin=20.0,
                                                   min_contact_distance=0.03))
    res = solve(problem)
    assert res.status in ("optimal", "acceptable")
    assert res.equilibrium_residual <= 1e-9
    check_solution(res, problem)
    for i in range(3):
        for j in range(i + 1, 3):
            assert math.dist(res.contacts[i].position, res.contacts[j].position) >= 0.03 * (1 - 1e-6)


def test_load_too_heavy_is_infeasible_with_diagnosis():
    # Max tangential support: 2 fingers x mu 0.5 x 10 N = 10 N < 100 N load.
    res = solve(block_problem(load=(0.0, -100.0)), multistart=3)
    assert res.status == "infeasible" and not res.success
    assert "equilibrium" in res.diagnosis
    assert res.residual_groups["equilibrium"] > 1e-3
    json.dumps(res.to_dict(), allow_nan=False)


def test_contradictory_bounds_are_infeasible_without_solving():
    res = solve(block_problem(f_min=20.0), multistart=2)  # -f_x >= 20 N but f_x >= -10 N
    assert res.status == "infeasible"
    assert "bounds" in res.diagnosis and "force_x" in res.diagnosis
    assert res.multistart.n_starts == 0


def test_violated_fixed_constraint_is_infeasible():
    # Everything fixed except the stiffnesses: equilibrium cannot be changed and is violated by the load.
    base = block_problem()
    fingers = tuple(replace(f, force=Variable.fixed((-1.0, 0.0))) for f in base.fingers)
    res = solve(base.replace(fingers=fingers, load=Load(force=(0.0, -0.5))), multistart=1)
    assert res.status == "infeasible"
    assert "equilibrium" in res.diagnosis


def test_exception_inside_ipopt_gives_status_error():
    problem = block_problem()
    opt = GraspOptimizer(problem)

    def broken(**kwargs):
        raise RuntimeError("MUMPS exploded")

    opt._solver = broken
    res = opt.solve(problem, multistart=2, method="ipopt")  # the IPOPT solver (auto polishes in another order)
    assert res.status == "error" and not res.success
    assert "MUMPS exploded" in res.message


def test_a_signal_inside_ipopt_stops_the_multistart():
    """CasADi checks for signals inside IPOPT and reports a handler's exception as NonIpopt_Exception_Thrown: the
    solve must stop there (KeyboardInterrupt) instead of running the remaining starts."""
    problem = block_problem()
    opt = GraspOptimizer(problem)
    real = opt._solver
    calls = []

    class Interrupted:
        def __call__(self, **kwargs):
            calls.append(1)
            return real(**kwargs)

        def stats(self):
            return {**real.stats(), "return_status": "NonIpopt_Exception_Thrown"}

    opt._solver = Interrupted()
    opt._solver_for = lambda order: opt._solver
    with pytest.raises(KeyboardInterrupt):
        opt.solve(problem, multistart=5)
    assert len(calls) == 1


def test_same_seed_same_result_and_cache_reuse():
    problem = flagship_problem(multistart=4, seed=7)
    a = solve(problem).to_dict()
    b = GraspOptimizer(problem).solve(problem).to_dict()
    for d in (a, b):
        d.pop("timings"), d.pop("timestamp")
        d["multistart"].pop("solve_times")
    assert a == b
    c = solve(problem, seed=8)
    assert c.multistart.values != tuple(a["multistart"]["values"])


def test_reused_optimizer_equals_fresh_build():
    # numbers that are NLP parameters or bounds: load, bounds, budget, friction, tip curvature, shape size
    problem = flagship_problem(multistart=3)
    other_fingers = tuple(replace(f, friction=0.6, tip_curvature=80.0,
                                  stiffness=Variable.free((500.0, 300.0), (40.0, 60.0), (1800.0, 2200.0)))
                          for f in problem.fingers)
    other = problem.replace(fingers=other_fingers, shape=Ellipse((0.055, 0.028)),
                            load=Load(force=(0.2, -2.5), point=(0.0, 0.005)),
                            constraints=Constraints(min_normal_force=0.2, stiffness_budget=2500.0))
    assert structure_key(other) == structure_key(problem)
    opt = GraspOptimizer(problem)
    reused = opt.solve(other)
    fresh = GraspOptimizer(other).solve(other)
    assert reused.status == fresh.status == "optimal"
    assert reused.min_eigenvalue == pytest.approx(fresh.min_eigenvalue, rel=1e-12)
    assert reused.contacts == fresh.contacts
    check_solution(reused, other)


def test_structure_mismatch_raises():
    problem = flagship_problem()
    opt = GraspOptimizer(problem)
    other = problem.with_modes("rolling")
    assert structure_key(other) != structure_key(problem)
    with pytest.raises(StructureError, match="problem structure differs"):
        opt.solve(other)
    with pytest.raises(TypeError, match="Problem"):
        solve({"fingers": []})
    with pytest.raises(GraspInputError, match="multistart"):
        solve(problem, multistart=0)


def test_rounded_rectangle_location_stays_in_its_piece():
    shape = RoundedRectangle(half_size=(0.04, 0.025), corner_radius=0.008)
    pieces = shape.pieces
    # start each finger in the middle of a flat side; wide bounds would let t run over the corners
    lines = [p for p in pieces if p[2] == "line"]
    fingers = []
    for k, (t0, t1, _) in enumerate(lines[:3]):
        mid = 0.5 * (t0 + t1)
        fingers.append(FingerSpec(stiffness=Variable.free((300.0, 300.0), (50.0, 50.0), (1500.0, 1500.0)),
                                  force=Variable.free((-1.0, 0.0), (-8.0, -4.0), (-0.1, 4.0)),
                                  location=Variable.free((mid + (0.0 if k else shape.period),),
                                                         (mid - 0.1 + (0.0 if k else shape.period),),
                                                         (mid + 0.1 + (0.0 if k else shape.period),)),
                                  tip_curvature=100.0))
    problem = Problem(fingers=tuple(fingers), shape=shape, load=Load(force=(0.0, -1.0)),
                      constraints=Constraints(stiffness_budget=3000.0), solver=SolverOptions(multistart=3))
    res = solve(problem)
    assert res.status == "optimal"
    check_solution(res, problem)
    for k, (t0, t1, _) in enumerate(lines[:3]):
        offset = shape.period if k == 0 else 0.0
        assert t0 + offset - 1e-9 <= res.locations[k] <= t1 + offset + 1e-9
        assert res.contacts[k].object_curvature == 0.0


def test_json_round_trip():
    problem = flagship_problem(multistart=2)
    res = solve(problem)
    text = json.dumps(res.to_dict(), allow_nan=False)
    back = SolveResult.from_dict(json.loads(text))
    assert back.to_dict() == res.to_dict()
    assert back.problem == problem
    assert np.array_equal(back.H, res.H) and back.contacts == res.contacts
    assert problem_from_dict(json.loads(json.dumps(problem_to_dict(problem)))) == problem
    # NaN survives (as null) in a failed result
    failed = solve(block_problem(f_min=20.0), multistart=1)
    back = SolveResult.from_dict(json.loads(json.dumps(failed.to_dict(), allow_nan=False)))
    assert math.isnan(back.min_eigenvalue) and back.status == "infeasible"


def test_status_table_uses_the_vocabulary():
    assert set(STATUS_TABLE.values()) <= set(STATUSES)
    assert STATUS_TABLE["Solve_Succeeded"] == "optimal"
    assert STATUS_TABLE["Infeasible_Problem_Detected"] == "infeasible"
    assert STATUS_TABLE["Maximum_Iterations_Exceeded"] == "iteration_limit"


@pytest.mark.parametrize("shapes", [(Circle(0.04), Circle(0.03)),
                                    (Superellipse((0.05, 0.03), 4), Superellipse((0.045, 0.035), 4))])
def test_shape_sizes_are_parameters(shapes):
    first, second = shapes
    base = flagship_problem(multistart=2)
    a, b = base.replace(shape=first), base.replace(shape=second)
    assert structure_key(a) == structure_key(b)
    opt = GraspOptimizer(a)
    res = opt.solve(b)
    assert res.status == "optimal"
    check_solution(res, b)  # contact frames equal second.contact_frame(t): the sizes reached the NLP
    assert res.characteristic_length == pytest.approx(second.characteristic_length, rel=1e-15)


def test_fully_fixed_problem_reports_the_grasp_itself():
    # nothing free: the "optimum" is lambda_min(D H D) of the given grasp (energy reference for H)
    base = block_problem(budget=None)
    fingers = tuple(replace(f, stiffness=Variable.fixed((400.0, 250.0 + 100 * k)), force=Variable.fixed((-2.0, 0.0)))
                    for k, f in enumerate(base.fingers))
    problem = base.replace(fingers=fingers)
    res = solve(problem, multistart=1)
    assert res.status == "optimal"
    _, H = grasp_energy_derivatives(res.contacts, problem.load)
    D = np.diag([1, 1, 1 / W])
    assert res.min_eigenvalue == pytest.approx(np.linalg.eigvalsh(D @ H @ D)[0], rel=1e-9)
    assert res.epigraph == pytest.approx(res.min_eigenvalue, rel=1e-7)


def test_warm_start_reaches_the_same_optimum_quickly():
    problem = flagship_problem(multistart=4)
    opt = GraspOptimizer(problem)
    cold = opt.solve(problem, method="ipopt", strategy="multistart")  # IPOPT iteration counts per start
    warm = opt.solve(problem, multistart=1, warm_start=cold)
    assert warm.status == "optimal"
    assert warm.min_eigenvalue == pytest.approx(cold.min_eigenvalue, rel=1e-7)
    assert warm.iterations < min(cold.multistart.iterations)
    with pytest.raises(GraspInputError, match="warm_start"):
        opt.solve(problem, warm_start="previous")


def test_pivot_order_is_diagonal_pivoting_of_the_shifted_matrix():
    from graspopt.optimize import _pivot_order

    # M - lambda_min I = diag(0, 0, 2): the zeta pivot first, then the null directions in index order.
    assert _pivot_order(np.diag([1.0, 1.0, 3.0])) == (2, 0, 1)
    # A rotated double eigenvalue: M = 2 I + 3 v v^T with v = (1, 1, 0)/sqrt(2); M - 2 I = 3 v v^T has
    # diagonal (1.5, 1.5, 0): pivot 0 first; its Schur complement is exactly zero, ties go to the lower index.
    v = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    assert _pivot_order(2 * np.eye(3) + 3 * np.outer(v, v)) == (0, 1, 2)
    # Distinct eigenvalues: the (x, y) block [[5, 2], [2, 3]] has eigenvalues 4 +- sqrt(5), zeta has 2.5, so
    # lambda_min = 4 - sqrt(5) ~ 1.764 and B = M - lambda_min I has diagonal (3.236, 1.236, 0.736): pivot 0;
    # the (x, y) block of B is rank one, so the Schur complement leaves y at 0 and zeta at 0.736: then 2, then 1.
    M = np.array([[5.0, 2.0, 0.0], [2.0, 3.0, 0.0], [0.0, 0.0, 2.5]])
    lam = 4 - math.sqrt(5)
    B = M - lam * np.eye(3)
    assert B[0, 0] > B[1, 1] > B[2, 2]
    assert B[1, 1] - B[0, 1] ** 2 / B[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert _pivot_order(M) == (0, 2, 1)


@pytest.mark.parametrize("order", [(0, 1, 2), (1, 0, 2), (0, 2, 1), (1, 2, 0), (2, 1, 0), (2, 0, 1)])
def test_every_pivot_order_gives_the_hand_derived_optimum(order):
    # The epigraph rows in any factorization order: at the solution, M[order][:, order] - t I must equal L L^T
    # (reconstructed here in numpy from the returned L), and t the hand-derived optimum of the block problem.
    from graspopt.optimize import _Context, _scales

    B, f_min = 2000.0, 0.5
    expected = (B - 2 * f_min * (W - R) / W**2) / 2
    problem = block_problem(budget=B, f_min=f_min)
    opt = GraspOptimizer(problem)
    sc = _scales(problem)
    p = opt._parameters(problem, sc)
    lo, hi, _ = opt._design_bounds(problem, sc)
    lbg, ubg = opt._row_bounds(problem, sc)
    context = _Context(opt, problem, sc, p, lo, hi, lbg, ubg, 0, 0.0)
    z = opt._start_designs(problem, lo, hi, 2, 0, None)[1]
    run = context.run(opt._complete_start(z, p, lo, order), opt._solver_for(order))
    assert run.status == "optimal"
    assert run.value == pytest.approx(expected, rel=1e-7)
    ix = opt._x_index
    L = np.zeros((3, 3))
    for i, j in ((0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2)):
        L[i, j] = run.x[ix[f"L{i}{j}"]]
    M = np.asarray(opt._aux(run.x, p)[0], dtype=float)
    t = run.x[ix["t"]]
    assert M[np.ix_(order, order)] - t * np.eye(3) == pytest.approx(L @ L.T, abs=1e-8)
    assert t * sc.s_ref == pytest.approx(expected, rel=1e-7)


def test_multistart_switches_to_the_pivot_order_of_the_best_point():
    problem = flagship_problem(multistart=3, seed=0)
    opt = GraspOptimizer(problem)
    res = opt.solve(problem, method="ipopt")  # the IPOPT solvers per order (auto: test_multistart.py)
    assert res.success
    # start 0 in M's own order; a new order was built after it (zeta, the largest direction at the optimum, first)
    assert res.eigenvalues[2] > res.eigenvalues[1] * 1.05
    assert list(opt._solvers) == [(2, 0, 1)]
    assert res.timings["build_orders"] > 0
    again = opt.solve(problem, method="ipopt")
    assert again.timings["build_orders"] == 0.0  # reused
    assert again.min_eigenvalue == res.min_eigenvalue and again.contacts == res.contacts


# ------------------------------------------------------------------------------------------- max_normal_force

def _with_force_lower(problem: Problem, lower_x: float) -> Problem:
    """The same problem with every finger's f_x lower bound raised to ``lower_x`` (N) in its FingerSpec."""
    fingers = []
    for f in problem.fingers:
        lo = (max(f.force.lower[0], lower_x), f.force.lower[1])
        fingers.append(replace(f, force=Variable.free(f.force.value, lo, f.force.upper)))
    return problem.replace(fingers=tuple(fingers))


def _wide_tip_block(max_normal_force=None):
    """block_problem with tips wider than the block (R_f = 0.05 m > W): pushing harder stiffens the rotation."""
    problem = block_problem(budget=200.0)
    fingers = tuple(replace(f, tip_curvature=1 / 0.05) for f in problem.fingers)
    return problem.replace(fingers=fingers, characteristic_length=0.06,
                           constraints=replace(problem.constraints, max_normal_force=max_normal_force))


@pytest.mark.parametrize("X", [2.0, 5.0])
def test_max_normal_force_equals_per_finger_force_bounds(X):
    """max_normal_force = X (a declared constraint) and per-finger bounds f_x >= -X (the variables' own domains)
    describe one feasible set: same optimum, equal to the hand-derived one.

    Flat faces (kappa_o = 0), tips kappa_f = 1/R_f: the geometric term of (17) is f_x (W - R_f) per finger, so with
    both normal forces f_n: D H D = diag(S_x, S_y, (W^2 S_y + 2 f_n (R_f - W)) / L_c^2) (S = sums over the two
    fingers). With S_x + S_y = budget B, the optimum t = S_x = (W^2/L_c^2 S_y + 2 (R_f - W) X / L_c^2) and
    S_y = B - t give t = (W^2 B + 2 (R_f - W) X) / (L_c^2 + W^2): f_n = X binds (the unlimited optimum pushes
    with ~8.2 N and reaches t = B / 2).
    """
    B, R_f, L_c = 200.0, 0.05, 0.06
    expected = (W**2 * B + 2 * (R_f - W) * X) / (L_c**2 + W**2)
    unlimited = solve(_wide_tip_block())
    assert unlimited.min_eigenvalue == pytest.approx(B / 2, rel=1e-6)
    limited = solve(_wide_tip_block(X))
    bounded = solve(_with_force_lower(_wide_tip_block(), -X))
    assert limited.status == "optimal" and bounded.status == "optimal"
    assert limited.min_eigenvalue == pytest.approx(expected, rel=1e-6)
    assert limited.min_eigenvalue == pytest.approx(bounded.min_eigenvalue, rel=1e-6)
    assert [-f[0] for f in limited.forces] == pytest.approx([X, X], rel=1e-6)
    assert {"fingers[0].max_normal_force", "fingers[1].max_normal_force"} <= set(limited.active_constraints)
    assert max(limited.residuals[f"fingers[{k}].max_normal_force"] for k in range(2)) == 0.0


def test_max_normal_force_in_the_sdp_certificate():
    """The fixed-location SDP honours the limit: its global optimum equals the hand-derived value and the SDP of
    the per-finger bound formulation; the unlimited SDP is strictly better."""
    from graspopt.certify import FixedLocationSDP, certify

    X, B, R_f, L_c = 5.0, 200.0, 0.05, 0.06
    expected = (W**2 * B + 2 * (R_f - W) * X) / (L_c**2 + W**2)
    result = solve(_wide_tip_block(X))
    cert = certify(result)
    other = certify(_with_force_lower(_wide_tip_block(), -X))
    assert cert.success and other.success
    relax = FixedLocationSDP(result.problem).force_relaxation  # the SDP's documented relaxation of force rows (N)
    assert max(-f[0] for f in cert.forces) <= X + 2 * relax
    assert cert.min_eigenvalue == pytest.approx(expected, rel=1e-6)
    assert cert.min_eigenvalue == pytest.approx(other.min_eigenvalue, rel=1e-6)
    assert abs(cert.gap) <= 1e-6
    assert certify(_wide_tip_block()).min_eigenvalue == pytest.approx(B / 2, rel=1e-6)


def test_max_normal_force_violated_by_fixed_forces_is_infeasible():
    problem = block_problem()
    fixed = tuple(replace(f, force=Variable.fixed((-2.0, 0.0))) for f in problem.fingers)
    problem = problem.replace(fingers=fixed, constraints=replace(problem.constraints, max_normal_force=1.0))
    res = solve(problem, multistart=1)
    assert res.status == "infeasible"
    assert "fingers[0].max_normal_force violated by 1" in res.diagnosis


@pytest.mark.parametrize("kwargs, reason", [({"max_normal_force": 0.0}, "must be > 0"),
                                            ({"max_normal_force": -1.0}, "must be > 0"),
                                            ({"max_normal_force": 0.5, "min_normal_force": 1.0},
                                             "must be >= min_normal_force")])
def test_max_normal_force_validation(kwargs, reason):
    with pytest.raises(GraspInputError, match="max_normal_force") as info:
        Constraints(**kwargs)
    assert reason in str(info.value)


def test_max_normal_force_in_problem_files(tmp_path):
    from graspopt.problem_file import ProblemFileError, load_problem_file

    text = """
[object]
shape = "circle"
radius = 0.04
[constraints]
max_normal_force = VALUE
[[fingers]]
location = 0.0
stiffness = [300.0, 300.0]
force = [-1.0, 0.0]
[[fingers]]
location = 3.14
stiffness = [300.0, 300.0]
force = [-1.0, 0.0]
"""
    path = tmp_path / "p.toml"
    path.write_text(text.replace("VALUE", "3.0"))
    assert load_problem_file(path).problem.constraints.max_normal_force == 3.0
    for bad, reason in (("0.0", "> 0"), ("0.001", "min_normal_force")):
        path.write_text(text.replace("VALUE", bad))
        with pytest.raises(ProblemFileError, match=r"constraints\.max_normal_force") as info:
            load_problem_file(path)
        assert reason in str(info.value)


def test_an_ipopt_options_file_in_the_working_directory_changes_nothing(tmp_path, monkeypatch):
    """IPOPT reads ``ipopt.opt`` from the working directory as a solver is made, unless told not to. graspopt tells
    it not to: an optimizer built next to a file asking for a quasi-Newton Hessian (which takes the flagship from
    ~21 iterations to ~200, measured) gives the iterations and the optimum of every start that one built in a
    clean directory gives."""
    problem = flagship_problem()
    clean = GraspOptimizer(problem).solve(problem, multistart=3, method="ipopt", strategy="multistart")
    (tmp_path / "ipopt.opt").write_text("hessian_approximation limited-memory\nmax_iter 3\n", encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    stray = GraspOptimizer(problem).solve(problem, multistart=3, method="ipopt", strategy="multistart")
    assert stray.multistart.iterations == clean.multistart.iterations
    assert stray.multistart.values == clean.multistart.values
    assert stray.status == clean.status == "optimal"
