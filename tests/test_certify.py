"""Fixed-location SDP certificate (graspopt.certify): its affine pieces against the closed forms, and the NLP
optimum against the SDP global optimum on random problems."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import contacts
from hypothesis import given, settings

import graspopt.mechanics as mech
from graspopt.certify import FixedLocationSDP, certify, global_search
from graspopt.examples import flagship_problem
from graspopt.model import Load
from graspopt.optimize import solve
from graspopt.problem import Constraints, FingerSpec, Problem, SolverOptions, Variable, characteristic_length
from graspopt.shapes import Ellipse


@settings(max_examples=150)
@given(contact=contacts())
def test_affine_pieces_reproduce_closed_forms(contact):
    """G, H^fr, X and s'22 rebuilt from the SDP's coefficients (read at s = f = 0 and unit values) equal the closed
    forms at the contact's own s, f: they are affine in (s, f), so the SDP is exact; the LMI's Schur complement
    is H^fs."""
    from graspopt.certify import _coefficients, _contact_GH, _contact_X
    from graspopt.constraints import BY_NAME

    v = mech.contact_parameters(contact)
    z = np.array([1.0, v.stiffness_x, v.stiffness_y, v.force_x, v.force_y])
    GH = _coefficients(_contact_GH, v) @ z
    G, H = mech.contact_gradient_hessian(contact.replace(mode="rolling"))
    H_aff = np.zeros((3, 3))
    for e, (i, j) in enumerate([(a, b) for a in range(3) for b in range(a + 1)]):
        H_aff[i, j] = H_aff[j, i] = GH[3 + e]
    scale = np.max(np.abs(H))
    assert np.max(np.abs(H_aff - H)) <= 1e-12 * scale
    assert np.max(np.abs(GH[:3] - G)) <= 1e-12 * max(np.max(np.abs(G)), 1e-300)
    X = _coefficients(_contact_X, v) @ z
    X_ref = mech.friction_direction(contact)
    assert np.max(np.abs(X - X_ref)) <= 1e-12 * max(np.max(np.abs(X_ref)), 1.0)
    spec = BY_NAME["sliding_margin"]
    (m,) = _coefficients(lambda w: spec.pieces(w, None), v) @ z
    assert m == pytest.approx(mech.sliding_margin(contact), rel=1e-12, abs=1e-12 * (v.stiffness_x + v.stiffness_y))
    if contact.mode == "sliding" and m > 1e-3 * (v.stiffness_x + v.stiffness_y):
        # Schur complement of the LMI block = H^fs (22, corrected)
        _, H_fs = mech.contact_gradient_hessian(contact)
        assert np.max(np.abs(H - np.outer(X, X) / m - H_fs)) <= 1e-9 * np.max(np.abs(H_fs))


def random_problem(rng: np.random.Generator) -> Problem:
    """3 fingers at fixed random locations on a random ellipse (or given frames), random modes, tilted
    stiffness frames, free stiffnesses and forces, random load, optional budgets."""
    a = rng.uniform(0.03, 0.06)
    shape = Ellipse((a, rng.uniform(0.6, 1.0) * a))
    base = rng.uniform(0, 2 * math.pi)
    n_sliding = rng.integers(0, 4)
    modes = ["sliding"] * n_sliding + ["rolling"] * (3 - n_sliding)
    rng.shuffle(modes)
    fingers = []
    for k in range(3):
        t = base + 2 * math.pi * k / 3 + rng.uniform(-0.4, 0.4)
        lo = rng.uniform(20, 200, size=2)
        hi = lo + rng.uniform(100, 2000, size=2)
        phi = math.pi if rng.random() < 0.5 else rng.uniform(-math.pi, math.pi)
        common = dict(stiffness=Variable.free(tuple(lo + 1), tuple(lo), tuple(hi)),
                      force=Variable.free((-1.0, 0.0), (-rng.uniform(5, 15), -4.0), (-0.05, 4.0)),
                      stiffness_angle=Variable.fixed(phi), mode=modes[k], friction=rng.uniform(0.2, 0.8),
                      tip_curvature=rng.choice([0.0, 50.0, 100.0, 200.0]))
        if k == 2 and rng.random() < 0.3:  # a frame-given finger (no shape location)
            position, angle, kappa = shape.contact_frame(t)
            fingers.append(FingerSpec(frame=(tuple(position), float(angle), float(kappa)), **common))
        else:
            fingers.append(FingerSpec(location=Variable.fixed(t), **common))
    budget = rng.uniform(500, 3000) if rng.random() < 0.6 else None
    force_budget = rng.uniform(3, 20) if rng.random() < 0.3 else None
    load = Load(force=tuple(rng.uniform(-1, 1, size=2)), point=tuple(rng.uniform(-0.005, 0.005, size=2)),
                moment=rng.uniform(-0.01, 0.01))
    return Problem(fingers=tuple(fingers), shape=shape, load=load,
                   constraints=Constraints(min_normal_force=0.05, stiffness_budget=budget, force_budget=force_budget,
                                           sliding_margin=rng.uniform(0.5, 20)),
                   solver=SolverOptions(multistart=2, seed=1, tol=1e-10))


def test_nlp_optimum_equals_sdp_global_optimum_on_random_problems():
    rng = np.random.default_rng(20240611)
    feasible, modes_seen, tried = 0, set(), 0
    while feasible < 24 and tried < 80:
        tried += 1
        problem = random_problem(rng)
        cert = certify(problem)
        res = solve(problem)
        if cert.status == "infeasible":
            assert not res.success, (tried, res.status, res.min_eigenvalue)
            continue
        assert cert.status == "optimal", (tried, cert.solver_status)
        assert res.status in ("optimal", "acceptable"), (tried, res.status, res.message)
        t_star = cert.min_eigenvalue
        assert res.min_eigenvalue == pytest.approx(t_star, rel=1e-6), (tried, res.min_eigenvalue, t_star)
        # the certificate's own point attains t* and is (up to the 1e-6 N relaxation) in equilibrium
        G, H = mech.grasp_gradient_hessian(cert.contacts, problem.load)
        D = np.diag([1, 1, 1 / characteristic_length(problem)])
        assert np.linalg.eigvalsh(D @ H @ D)[0] == pytest.approx(t_star, rel=1e-6)
        assert np.max(np.abs(np.diag(D) * G)) <= 1e-5
        feasible += 1
        modes_seen.update(f.mode for f in problem.fingers)
    assert feasible >= 20, f"only {feasible} feasible random problems of {tried}"
    assert modes_seen == {"rolling", "sliding"}


def test_certify_a_result_reports_its_gap():
    res = solve(flagship_problem(multistart=4))
    cert = certify(res)
    assert cert.status == "optimal"
    assert cert.locations == res.locations
    assert cert.nlp_value == res.min_eigenvalue
    assert abs(cert.gap) <= 1e-6


def test_certify_detects_infeasible_load():
    problem = flagship_problem()
    heavy = problem.replace(load=Load(force=(0.0, -100.0)))
    cert = certify(heavy)
    assert cert.status == "infeasible" and not cert.success
    assert math.isnan(cert.min_eigenvalue)


def test_sdp_resolves_with_new_locations():
    problem = flagship_problem()
    sdp = FixedLocationSDP(problem)
    first = sdp.solve()
    moved = sdp.solve([f.location.value[0] + 0.1 for f in problem.fingers])
    fresh = certify(problem, locations=[f.location.value[0] + 0.1 for f in problem.fingers])
    assert first.success and moved.success
    assert moved.min_eigenvalue == pytest.approx(fresh.min_eigenvalue, rel=1e-7)
    assert moved.min_eigenvalue != pytest.approx(first.min_eigenvalue, rel=1e-3)


def test_global_search_refines_grid_points():
    problem = flagship_problem()
    out = global_search(problem, points_per_finger=3, refine=2)
    assert out.grid.shape == (27, 3)
    assert out.best is not None and out.best.success
    finite = out.values[np.isfinite(out.values)]
    assert out.best_certificate.min_eigenvalue == pytest.approx(finite.max())
    # started from the SDP optimum at the best grid point, the NLP can only improve on it
    assert out.best.min_eigenvalue >= out.best_certificate.min_eigenvalue * (1 - 1e-6)


def test_free_stiffness_angles_certified_at_the_returned_angles():
    # The NLP optimizes phi too; at its returned angles and locations it must equal the SDP's global optimum.
    base = flagship_problem(multistart=3)
    fingers = tuple(replace(f, stiffness_angle=Variable.free((math.pi,), (math.pi - 0.6,), (math.pi + 0.6,)))
                    for f in base.fingers)
    problem = base.replace(fingers=fingers, solver=SolverOptions(multistart=3, tol=1e-10))
    res = solve(problem)
    assert res.status == "optimal"
    assert res.min_eigenvalue >= solve(base).min_eigenvalue * (1 - 1e-7)  # more freedom cannot hurt
    cert = certify(res)
    assert cert.stiffness_angles == tuple(c.stiffness_angle for c in res.contacts)
    assert abs(cert.gap) <= 1e-6


def test_status_table_covers_every_cvxpy_status():
    """Every status cvxpy can report (its own lists in cvxpy.settings) maps to the right graspopt status."""
    from cvxpy import settings as st

    from graspopt.certify import CVXPY_STATUS
    from graspopt.conventions import Status

    every = set(st.SOLUTION_PRESENT) | set(st.INF_OR_UNB) | set(st.ERROR) | set(st.INACCURATE)
    assert set(CVXPY_STATUS) == every
    assert CVXPY_STATUS[st.OPTIMAL] == Status.OPTIMAL and CVXPY_STATUS[st.OPTIMAL_INACCURATE] == "acceptable"
    assert CVXPY_STATUS[st.USER_LIMIT] == Status.ITERATION_LIMIT
    assert {CVXPY_STATUS[s] for s in (st.INFEASIBLE, st.INFEASIBLE_INACCURATE)} == {Status.INFEASIBLE}
    assert {CVXPY_STATUS[s] for s in st.ERROR} == {Status.ERROR}
    assert all(isinstance(v, Status) for v in CVXPY_STATUS.values())
