"""The fast paths of one solve call (issue 16 item 2) give exactly what the paths they replace give.

Each shortcut is checked against the computation it replaces, written out here: the pre-checks run after the search
only when its result cannot prove them unnecessary, and that proof never holds for a degenerate or a
constant-infeasible problem; LAPACK gufuncs called without numpy's wrappers return numpy's bits; the one-call start
completion equals the per-slack rule; ``Contact.checked`` equals the constructor and raises its errors; cached DMs
never leak one call's bounds into another.
"""

from __future__ import annotations

import math
import pickle
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import graspopt.optimize as optimize
from graspopt.checks import ConstraintRow, constraint_rows
from graspopt.examples import flagship_problem
from graspopt.mechanics import grasp_gradient_hessian
from graspopt.model import Contact, GraspInputError, Load
from graspopt.optimize import GraspOptimizer, solve
from graspopt.problem import FingerSpec, Problem, SolverOptions, Variable
from graspopt.result import SolveResult


def _circle_fingers(modes, R=0.04):
    """Fingers given by their frames on a circle of radius R about the origin (tests/test_verdicts.py): three
    frictionless ones there are degenerate (the rotation about the centre has zero stiffness)."""
    fingers = []
    for k, mode in enumerate(modes):
        a = 2 * math.pi * k / len(modes) + 0.3
        p = (R * math.cos(a), R * math.sin(a))
        fingers.append(FingerSpec(stiffness=Variable.free((400.0, 400.0), (50.0, 50.0), (2000.0, 2000.0)),
                                  force=Variable.free((-1.5, 0.0), (-10.0, -1.0), (-0.1, 1.0)),
                                  frame=(p, a + math.pi, 1 / R), mode=mode, tip_curvature=100.0, friction=0.5))
    return tuple(fingers)


def _degenerate():
    return Problem(fingers=_circle_fingers(["sliding"] * 3), characteristic_length=0.04,
                   solver=SolverOptions(multistart=3, seed=0), name="circle_sliding")


def _constant_infeasible():
    """Forces fixed, so equilibrium cannot change, and the load breaks it."""
    base = Problem(fingers=_circle_fingers(["rolling"] * 3), characteristic_length=0.04, name="fixed_forces")
    fingers = tuple(replace(f, force=Variable.fixed((-1.0, 0.0))) for f in base.fingers)
    return base.replace(fingers=fingers, load=Load(force=(0.0, -0.5)))


@pytest.mark.parametrize("method", ["ipopt", "sqp", "auto"])
@pytest.mark.parametrize("make", [_degenerate, _constant_infeasible])
def test_a_search_of_a_pre_check_problem_never_rules_the_pre_checks_out(monkeypatch, make, method):
    """The premise of running the pre-checks after the search: on a problem they reject, the search's own result
    is never a success with a clearly positive definite H, so the pre-checks always run there."""
    problem = make()
    eager = _eager_prechecks(problem)  # what checking before the search returns
    assert eager is not None and eager.status in ("degenerate", "infeasible") and eager.multistart.n_starts == 0
    seen = []
    original = optimize._rules_out_prechecks

    def spy(result):
        seen.append(original(result))
        return seen[-1]

    monkeypatch.setattr(optimize, "_rules_out_prechecks", spy)
    result = GraspOptimizer(problem).solve(problem, multistart=3, method=method)
    assert seen in ([], [False])  # [] when the search's result could not even be evaluated
    for name in ("status", "message", "diagnosis", "null_directions", "min_eigenvalue", "contacts"):
        a, b = getattr(result, name), getattr(eager, name)
        assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), name


def _eager_prechecks(problem):
    """The pre-checks evaluated before any search, as solve did before they moved behind it."""
    opt = GraspOptimizer(problem)
    sc = optimize._scales(problem)
    p = opt._parameters(problem, sc)
    lo, hi, _ = opt._design_bounds(problem, sc)
    lbg, ubg = opt._row_bounds(problem, sc)
    context = optimize._Context(opt, problem, sc, p, lo, hi, lbg, ubg, problem.solver.seed, 0.0)
    return opt._prechecks(context, opt._start_stream(problem, lo, hi, problem.solver.seed, None))


def test_a_stable_optimum_rules_out_the_pre_checks_and_they_would_pass():
    problem = flagship_problem()
    opt = GraspOptimizer(problem)
    result = opt.solve(problem, multistart=1, method="ipopt", strategy="multistart")
    assert optimize._rules_out_prechecks(result)
    # what the skipped checks would have said, evaluated here the eager way
    from graspopt.degeneracy import null_directions

    assert null_directions(problem) == ()
    assert _eager_prechecks(problem) is None


def test_a_degenerate_design_can_pass_the_scale_free_rule_but_not_the_pre_check_rule():
    """Why the pre-checks are not ruled out by the scale-free definiteness margin: H of a degenerate design with
    a rotational entry of rounding noise has unit-diagonal form ~I (margin ~1); lambda_min(D H D) relative to the
    largest diagonal entry sees the zero direction."""
    from graspopt.conventions import definiteness_margin

    H = np.array([[552.0, 1e-12, -7e-15], [1e-12, 552.0, 9e-16], [-7e-15, 9e-16, 1.1e-16]])
    assert definiteness_margin(H) > 0.5
    result = solve(flagship_problem(), multistart=1)
    noisy = replace(result, H=H, scaled_H=H, eigenvalues=np.linalg.eigvalsh(H))
    assert optimize._rules_out_prechecks(result) and not optimize._rules_out_prechecks(noisy)


# ------------------------------------------------------------------------------- numbers equal to numpy's

def test_lapack_shortcuts_return_numpys_bits():
    rng = np.random.default_rng(2)
    for _ in range(1000):
        A = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-6, 6)
        A = 0.5 * (A + A.T)
        assert np.array_equal(optimize._eigvalsh(A), np.linalg.eigvalsh(A))
        M = rng.normal(size=(3, int(rng.integers(1, 7))))
        b = rng.normal(size=3) * 1e-9
        assert np.array_equal(optimize._lstsq(M, b), np.linalg.lstsq(M, b, rcond=None)[0])


def test_lapack_shortcuts_fall_back_to_numpys_errors():
    with pytest.raises(np.linalg.LinAlgError):
        optimize._eigvalsh(np.full((3, 3), np.nan))
    with pytest.raises(np.linalg.LinAlgError):
        optimize._cholesky(np.diag([1.0, -1.0, 1.0]))


def test_cholesky_shortcut_returns_numpys_bits():
    rng = np.random.default_rng(3)
    for _ in range(1000):
        B = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-4, 4)
        A = B @ B.T + 1e-3 * np.eye(3)
        assert np.array_equal(optimize._cholesky(A), np.linalg.cholesky(A))


def test_the_gradient_alone_equals_the_mechanics_gradient():
    result = solve(flagship_problem(), multistart=2)
    G = optimize._grasp_gradient(result.contacts, result.problem.load)
    assert np.array_equal(G, grasp_gradient_hessian(result.contacts, result.problem.load)[0])


def test_start_completion_in_one_call_equals_the_per_slack_rule():
    """Margin slack = s'22 / s_ref where that exceeds 1.5 lo + 1e-3 and is finite, else that floor; M at the
    filled point: bit for bit what the two ``_aux`` evaluations and the Python rule give."""
    problem = flagship_problem()
    opt = GraspOptimizer(problem)
    assert opt._margin_slots  # the flagship has a sliding finger
    sc = optimize._scales(problem)
    p = opt._parameters(problem, sc)
    lo, hi, _ = opt._design_bounds(problem, sc)
    for z in opt._start_stream(problem, lo, hi, 5, None)(40):
        x0 = z.copy()
        margins = np.asarray(opt._aux(x0, p)[1], dtype=float).ravel()
        for i, j in opt._margin_slots:
            value = margins[j] / p[opt._s_ref_slot]
            floor = lo[i] * 1.5 + 1e-3
            x0[i] = value if value > floor and math.isfinite(value) else floor
        M0 = np.asarray(opt._aux(x0, p)[0], dtype=float)
        x_fast, M_fast = opt._start_point(z, p, lo)
        assert np.array_equal(np.asarray(x_fast, dtype=float).ravel(), x0)
        assert np.array_equal(np.asarray(M_fast, dtype=float), M0)


def test_constraint_rows_with_a_given_gradient_equal_the_rows_computed_alone():
    result = solve(flagship_problem(), multistart=2)
    rows = constraint_rows(result.problem, result.contacts, result.locations)
    G = grasp_gradient_hessian(result.contacts, result.problem.load)[0]
    assert constraint_rows(result.problem, result.contacts, result.locations, G=G) == rows
    row = rows[0]
    assert row == ConstraintRow(row.name, row.group, row.value, row.lower, row.upper, row.scale, row.unit)
    assert pickle.loads(pickle.dumps(row)) == row


# ------------------------------------------------------------------------------------------ Contact.checked

_VALID = dict(position=(0.01, -0.02), angle=1.0, object_curvature=20.0, finger_curvature=100.0,
              stiffness=(300.0, 200.0), force=(-1.0, 0.2), stiffness_angle=math.pi, mode="rolling", friction=0.5)


@settings(max_examples=200, deadline=None)
@given(px=st.floats(-1, 1), fx=st.floats(-10, 10), fy=st.floats(-10, 10), sx=st.floats(-10, 1000),
       kappa_o=st.floats(-200, 200), mode=st.sampled_from(["rolling", "sliding", "other"]),
       friction=st.one_of(st.none(), st.floats(-1, 2)), special=st.sampled_from([None, math.nan, math.inf, 3]))
def test_checked_contact_equals_the_constructor_or_raises_its_error(px, fx, fy, sx, kappa_o, mode, friction,
                                                                    special):
    values = dict(_VALID, position=(px, special if special is not None else -0.02), force=(fx, fy),
                  stiffness=(sx, 200.0), object_curvature=kappa_o, mode=mode, friction=friction)
    try:
        expected = Contact(**values)
    except GraspInputError as exc:
        with pytest.raises(GraspInputError) as caught:
            Contact.checked(**values)
        assert str(caught.value) == str(exc)
        return
    got = Contact.checked(**values)
    assert got == expected and repr(got) == repr(expected) and pickle.loads(pickle.dumps(got)) == expected
    assert all(type(v) is float for v in (*got.position, *got.force, *got.stiffness, got.angle))


def test_checked_replace_equals_replace():
    contact = Contact(**_VALID)
    assert contact.replace_checked(force=(-2.0, 0.1)) == contact.replace(force=(-2.0, 0.1))
    with pytest.raises(GraspInputError):
        contact.replace_checked(force=(2.0, 0.1))
    with pytest.raises(TypeError):
        contact.replace_checked(speed=1.0)


# --------------------------------------------------------------------------------------- results and caches

def test_cached_bounds_never_leak_into_another_call():
    """One optimizer solving problems whose bounds differ, in turn, gives each the result a fresh optimizer gives."""
    problem = flagship_problem()
    tight = problem.replace(constraints=replace(problem.constraints, stiffness_budget=2000.0))
    shared = GraspOptimizer(problem)
    for case in (problem, tight, problem, tight):
        got = shared.solve(case, multistart=2, method="ipopt", strategy="multistart")
        fresh = GraspOptimizer(case).solve(case, multistart=2, method="ipopt", strategy="multistart")
        assert got.min_eigenvalue == fresh.min_eigenvalue and got.contacts == fresh.contacts
        assert got.multipliers == fresh.multipliers and got.residuals == fresh.residuals


def test_the_result_survives_pickling_and_json():
    result = solve(flagship_problem(), multistart=3, method="auto")
    back = pickle.loads(pickle.dumps(result))
    assert back.to_dict() == result.to_dict()
    again = SolveResult.from_dict(result.to_dict())
    assert again.contacts == result.contacts and again.multipliers == result.multipliers
    assert again.multistart.to_dict() == result.multistart.to_dict()
    assert set(result.multipliers) == (set(result.problem and GraspOptimizer(result.problem).g_names)
                                       | {f"bound:{n}" for n in GraspOptimizer(result.problem).x_names})


def test_the_timestamp_is_the_iso_second_of_now():
    import datetime as dt
    import time

    for _ in range(3):
        before = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
        stamp = optimize._timestamp()
        after = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
        assert stamp in (before, after)
        assert dt.datetime.fromisoformat(stamp).tzinfo is not None
        time.sleep(0.4)
    versions = optimize._versions()
    versions["numpy"] = "changed"
    assert optimize._versions()["numpy"] == np.__version__
