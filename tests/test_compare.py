"""Rolling against sliding designs (issue 7): H^fr - H^fs = sum X X^T / s'22 >= 0, eqs. (24)-(29)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import graspopt
import graspopt.plot
from graspopt.compare import compare, evaluate_design_modes, friction_loss
from graspopt.energy import grasp_energy_derivatives
from graspopt.examples import flagship_problem
from graspopt.model import Contact, Load
from graspopt.problem import Constraints, FingerSpec, Problem, Variable


def frame_problem(rng, n_fingers=3, mode="rolling"):
    """Fingers at fixed random frames around the origin with free stiffness and forces, gravity load."""
    fingers = []
    for k in range(n_fingers):
        theta = 2 * math.pi * k / n_fingers + rng.uniform(-0.4, 0.4)
        radius = rng.uniform(0.02, 0.05)
        position = (radius * math.cos(theta), radius * math.sin(theta))
        fingers.append(FingerSpec(
            stiffness=Variable.free((400.0, 400.0), (50.0, 50.0), (1500.0, 1500.0)),
            force=Variable.free((-2.0, 0.0), (-10.0, -3.0), (-0.2, 3.0)),
            frame=(position, theta + math.pi, rng.uniform(-5.0, 40.0)),
            tip_curvature=rng.uniform(50.0, 150.0), mode=mode, friction=0.6))
    return Problem(fingers=tuple(fingers), load=Load(force=(0.0, -1.0)),
                   constraints=Constraints(stiffness_budget=3000.0, min_normal_force=0.2), name="random")


def check_comparison(comparison):
    """Every design against independent references: both evaluations' eigenvalues against the energy reference
    (CasADi AD of the potential energy, sliding by the Schur complement), H^fd against the difference of the two
    energy Hessians, and the optimized rolling design at least as stiff as the optimized sliding one (same
    constraints; a sliding design is feasible for rolling fingers, and rolling never loses stiffness)."""
    L_c = comparison.characteristic_length
    D = np.diag([1.0, 1.0, 1.0 / L_c])
    load = comparison.problem.load
    checked = 0
    for design in comparison.designs.values():
        if not design.result.contacts:
            continue
        contacts = list(design.result.contacts)
        H_ref = {}
        for model in ("rolling", "sliding"):
            evaluation = design.evaluations[model]
            if not evaluation.meaningful:
                continue
            H = grasp_energy_derivatives([c.replace(mode=model) for c in contacts], load)[1]
            H_ref[model] = D @ H @ D
            expected = np.linalg.eigvalsh(0.5 * (H_ref[model] + H_ref[model].T))
            assert np.abs(evaluation.eigenvalues - expected).max() <= 1e-8 * np.abs(expected).max()
        if len(H_ref) == 2:
            checked += 1
            expected = H_ref["rolling"] - H_ref["sliding"]
            H_fd = design.friction_loss.H_fd
            assert np.abs(H_fd - expected).max() <= 1e-8 * np.abs(H_ref["rolling"]).max()
            assert np.linalg.eigvalsh(H_fd).min() >= -1e-9 * np.abs(H_fd).max()
    rolling, sliding = comparison.designs["rolling"], comparison.designs["sliding"]
    if rolling.result.success and sliding.result.success:
        assert rolling.min_eigenvalue >= sliding.min_eigenvalue * (1 - 1e-6)
    return checked


def test_flagship_comparison_and_outputs(tmp_path):
    comparison = compare(flagship_problem(multistart=4))
    assert set(comparison.designs) == {"rolling", "sliding", "as_given"}
    sliding = comparison.designs["sliding"]
    assert sliding.result.success and sliding.friction_loss is not None
    # the "stable even if friction is lost" design: its rolling margin is a bonus, never a loss
    assert sliding.evaluations["rolling"].min_eigenvalue >= sliding.evaluations["sliding"].min_eigenvalue
    # the sliding evaluation of the sliding design is the optimization's own value
    assert sliding.evaluations["sliding"].min_eigenvalue == pytest.approx(sliding.min_eigenvalue, rel=1e-9)
    # rolling designs are at least as stiff as sliding ones (same bounds, a larger feasible set of H)
    assert comparison.designs["rolling"].min_eigenvalue >= sliding.min_eigenvalue - 1e-6
    assert check_comparison(comparison) >= 1
    text = comparison.to_text()
    assert "lambda_min" in text and "N/m" in text
    json.dumps(comparison.to_dict(), allow_nan=False)


@pytest.mark.parametrize("seed", range(6))
def test_random_problems_rolling_never_below_sliding(seed):
    rng = np.random.default_rng(seed)
    comparison = compare(frame_problem(rng, n_fingers=3 + seed % 2, mode="rolling"), multistart=2, seed=seed)
    assert comparison.designs["rolling"].result.success
    check_comparison(comparison)
    assert comparison.designs["sliding"].friction_loss is not None or not comparison.designs["sliding"].result.success


def test_paper_two_finger_null_space_is_v_x():
    """Eq. (31): fingers at (+-l_x, 0) with frames [-I, l_x u1], [I, -l_x u1]: every X_k has zero x component,
    so v_x spans the null space of H^fd (s_y l_x != -kappa_f f_x / K here)."""
    common = dict(object_curvature=20.0, finger_curvature=80.0, stiffness=(900.0, 400.0), force=(-3.0, 0.0))
    contacts = [Contact(position=(0.04, 0.0), angle=math.pi, **common),
                Contact(position=(-0.04, 0.0), angle=0.0, **common)]
    evaluations, loss = evaluate_design_modes(contacts, None, 0.04)
    assert loss.rank == 2 and loss.null_space.shape == (3, 1)
    assert abs(abs(loss.null_space[0, 0]) - 1.0) <= 1e-12
    # and through the optimizer: free stiffness on the same frames keeps v_x in the null space
    fingers = tuple(FingerSpec(stiffness=Variable.free((400.0, 400.0), (100.0, 100.0), (1000.0, 1000.0)),
                               force=(-3.0, 0.0), frame=(c.position, c.angle, 20.0), tip_curvature=80.0)
                    for c in contacts)
    comparison = compare(Problem(fingers=fingers, characteristic_length=0.04,
                                 constraints=Constraints(stiffness_budget=2000.0)), multistart=2)
    for design in comparison.designs.values():
        if design.friction_loss is not None:
            assert np.abs(design.friction_loss.H_fd @ [1.0, 0.0, 0.0]).max() <= 1e-12 * np.abs(
                design.friction_loss.H_fd).max()
    check_comparison(comparison)


def test_sharp_convex_vertex_is_infeasible_for_sliding_not_an_error():
    """Figure 7(a): a sharp convex object point (kappa_o = 1000 1/m) under convex tips (100 1/m):
    s'22 = s22 + (kappa_o kappa_f / K) f_x <= 800 - 90.9 * 10 < 0 for every allowed design (f_n >= 10 N,
    s <= 800 N/m), so condition (20) cannot hold; rolling is fine."""
    fingers = tuple(
        FingerSpec(stiffness=Variable.free((400.0, 400.0), (100.0, 100.0), (800.0, 800.0)),
                   force=Variable.free((-12.0, 0.0), (-20.0, -5.0), (-10.0, 5.0)),
                   frame=((sign * 0.03, 0.0), math.pi if sign > 0 else 0.0, 1000.0), tip_curvature=100.0)
        for sign in (1, -1))
    problem = Problem(fingers=fingers, characteristic_length=0.03, constraints=Constraints(min_normal_force=10.0))
    comparison = compare(problem, multistart=2)
    sliding = comparison.designs["sliding"]
    assert sliding.status == "infeasible" and not sliding.result.success
    assert "sliding" in sliding.result.diagnosis.lower() or "20" in sliding.result.diagnosis
    assert comparison.designs["rolling"].result.status in ("optimal", "acceptable")
    assert "infeasible" in comparison.to_text()


def test_friction_loss_directions_of_a_single_finger():
    """One finger: H^fd = X X^T / s'22 has rank 1, lossy direction D X / |D X| and null space orthogonal to it."""
    c = Contact(position=(0.02, -0.01), angle=0.7, object_curvature=10.0, finger_curvature=60.0,
                stiffness=(700.0, 300.0), stiffness_angle=2.5, force=(-4.0, 0.0))
    L_c = 0.03
    loss = friction_loss([c], None, L_c)
    DX = np.diag([1, 1, 1 / L_c]) @ graspopt.friction_direction(c)
    assert loss.rank == 1 and loss.null_space.shape == (3, 2)
    assert abs(abs(loss.lossy_directions[:, 0] @ DX) / np.linalg.norm(DX) - 1.0) <= 1e-12
    assert loss.losses[0] == pytest.approx(DX @ DX / graspopt.sliding_margin(c), rel=1e-12)
    assert np.abs(loss.null_space.T @ DX).max() <= 1e-12 * np.linalg.norm(DX)


CATALOG = sorted((__import__("pathlib").Path(__file__).resolve().parent.parent / "problems").glob("*.toml"))


@pytest.mark.parametrize("path", CATALOG, ids=[p.stem for p in CATALOG])
def test_every_catalog_problem_rolling_never_below_sliding(path):
    problem = graspopt.load_problem(path)
    comparison = compare(problem, multistart=2, seed=0)
    check_comparison(comparison)
    for design in comparison.designs.values():
        assert design.status in graspopt.STATUSES
    sliding = comparison.designs["sliding"]
    # a successful all-sliding design has f_y = 0 everywhere, so it is always cross-evaluated (and checked above)
    assert not sliding.result.success or sliding.friction_loss is not None


def test_compare_honours_max_normal_force():
    """Every design of a comparison respects the declared max_normal_force (without it the rolling design pushes
    with up to 5.8 N and the sliding one with 1.4 N), and its check rows are reported."""
    from dataclasses import replace

    rng = np.random.default_rng(0)
    problem = frame_problem(rng, n_fingers=3)
    X = 1.0
    problem = problem.replace(constraints=replace(problem.constraints, max_normal_force=X))
    comparison = compare(problem, multistart=2, seed=0)
    for design in comparison.designs.values():
        if not design.result.contacts:
            continue
        assert max(-c.force[0] for c in design.result.contacts) <= X * (1 + 1e-9)
        assert {f"fingers[{k}].max_normal_force" for k in range(3)} <= set(design.result.residuals)
    assert comparison.designs["rolling"].result.success
