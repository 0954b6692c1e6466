"""The definiteness verdict against rounding noise (graspopt.conventions.definiteness_noise,
graspopt.mechanics.grasp_hessian_magnitude).

The scale-free margin lambda_min(S H S), S = diag(H_ii)^(-1/2), divides by the diagonal. Where an entry of H cancels
exactly in exact arithmetic (three frictionless fingers on a circle: no finger resists the rotation about the
centre, docs/conventions.md), the computed entry is rounding noise of either sign, and a positive noise entry gets
unit weight in S H S: without the noise bound the verdict said "positive definite" for 858 of 2000 such random
grasps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import contacts as random_contacts
from hypothesis import given, settings
from hypothesis import strategies as st

from graspopt import Contact, Load, analyze, grasp_gradient_hessian
from graspopt.conventions import ROUNDING_RTOL, definiteness_margin, definiteness_noise, is_positive_definite
from graspopt.mechanics import contact_gradient_hessian, contact_hessian_magnitude, grasp_hessian_magnitude
from graspopt.optimize import solve
from graspopt.problem import FingerSpec, Problem, SolverOptions, Variable


@st.composite
def frictionless_circle_grasps(draw):
    """n >= 2 sliding fingers on a circle of radius R about the object's origin (random angles, tips, stiffnesses,
    stiffness angles and forces): every contact normal passes through the centre, so a rotation about it moves
    every contact along the surface without compressing any finger: H e_zeta = 0 exactly (docs/conventions.md)."""
    n = draw(st.integers(2, 4))
    R = draw(st.floats(0.005, 0.5))
    offset = draw(st.floats(0.0, 2 * math.pi))
    grasp = []
    for k in range(n):
        a = offset + 2 * math.pi * k / n + draw(st.floats(-0.3, 0.3))
        s = draw(st.floats(50.0, 3000.0))
        grasp.append(Contact(position=(R * math.cos(a), R * math.sin(a)), angle=a + math.pi,
                             object_curvature=1.0 / R, finger_curvature=draw(st.floats(5.0, 500.0)),
                             stiffness=(s, draw(st.floats(50.0, 3000.0))), force=(-draw(st.floats(0.1, 20.0)), 0.0),
                             stiffness_angle=draw(st.floats(0.0, 2 * math.pi)), mode="sliding", friction=0.5))
    return grasp


@settings(max_examples=300, deadline=None)
@given(frictionless_circle_grasps())
def test_a_rotation_no_finger_resists_is_never_called_positive_definite(grasp):
    load = Load()
    _, H = grasp_gradient_hessian(grasp, load)
    # the zero column is rounding noise: tiny next to the magnitude of the terms that cancelled into it
    M = grasp_hessian_magnitude(grasp, load)
    assert np.all(np.abs(H[:, 2]) <= 1e-12 * np.max(M))
    assert not is_positive_definite(H, magnitude=M)


@settings(max_examples=300, deadline=None)
@given(random_contacts())
def test_the_magnitude_bounds_every_entry_of_a_contact_hessian(contact):
    """|H_k| <= M_k entry by entry (up to rounding): the magnitude sums the absolute values of H_k's terms."""
    _, H = contact_gradient_hessian(contact)
    M = contact_hessian_magnitude(contact)
    assert np.all(M >= 0)
    assert np.all(np.abs(H) <= M * (1 + 1e-12) + 1e-300)


def test_magnitude_of_the_block_hand_derived():
    """Block (tests/test_verdicts.py): fingers at (+-w, 0), angles pi and 0, phi = pi, flat faces, f = (-fn, 0):
    finger 1 has W columns w1 = (-1, 0, 0), w2 = (0, -1, -w), finger 2 w1 = (1, 0, 0), w2 = (0, 1, -w), and
    S_L = diag(s_x, s_y). H_yz = sum of s_y w2_y w2_z = s_y w - s_y w = 0 cancels between the fingers, so its
    magnitude is 2 s_y w; the geometric term fx (lpo1 - 1/K) with lpo1 = -w adds fn (w + r) per finger to the
    magnitude (H_zz = 2 s_y w^2 + 2 fn (r - w), M_zz = 2 s_y w^2 + 2 fn (w + r))."""
    w, r, sx, sy, fn = 0.03, 0.05, 1200.0, 300.0, 4.0
    common = dict(object_curvature=0.0, finger_curvature=1 / r, stiffness=(sx, sy), friction=0.5,
                  stiffness_angle=math.pi)
    grasp = [Contact(position=(w, 0.0), angle=math.pi, force=(-fn, 0.0), **common),
             Contact(position=(-w, 0.0), angle=0.0, force=(-fn, 0.0), **common)]
    M = grasp_hessian_magnitude(grasp, Load())
    expected = np.array([[2 * sx, 0.0, 0.0], [0.0, 2 * sy, 2 * sy * w],
                         [0.0, 2 * sy * w, 2 * sy * w**2 + 2 * fn * (w + r)]])
    np.testing.assert_allclose(M, expected, rtol=1e-14, atol=1e-9)  # sin(pi) = 1.2e-16 leaves ~5e-13 off-diagonal
    _, H = grasp_gradient_hessian(grasp, Load())
    assert H[1, 2] == pytest.approx(0.0, abs=1e-12) and H[2, 2] == pytest.approx(2 * sy * w**2 + 2 * fn * (r - w))


def test_a_load_adds_its_moment_arm_terms():
    """H_e = (F . q) v_z v_z^T: the magnitude adds |F_x q_x| + |F_y q_y| to the rotation entry."""
    load = Load(force=(2.0, -3.0), point=(0.01, 0.02))
    M = grasp_hessian_magnitude([], load)
    expected = np.zeros((3, 3))
    expected[2, 2] = 2.0 * 0.01 + 3.0 * 0.02
    np.testing.assert_array_equal(M, expected)


def test_the_noise_bound_leaves_ordinary_grasps_alone():
    """For a grasp without cancellation the bound is ~ROUNDING_RTOL, far below the definiteness threshold: the
    catalog's optima stay stable, with the bound below 1e-11."""
    from pathlib import Path

    from graspopt import load_problem

    root = Path(__file__).resolve().parents[1] / "problems"
    for name in ("flagship", "block", "paper_two_fingers"):
        result = solve(load_problem(root / f"{name}.toml"), multistart=2)
        noise = definiteness_noise(result.H, grasp_hessian_magnitude(result.contacts, result.problem.load))
        assert ROUNDING_RTOL <= noise < 1e-11 < definiteness_margin(result.H)
        assert result.stable


def test_noise_bound_is_infinite_where_a_diagonal_entry_is_not_positive():
    assert definiteness_noise(np.diag([1.0, 1.0, 0.0]), np.eye(3)) == math.inf
    assert definiteness_noise(np.eye(3), np.full((3, 3), np.nan)) == math.inf


def _circle_problem():
    R = 0.04
    fingers = []
    for k in range(3):
        a = 2 * math.pi * k / 3 + 0.3
        fingers.append(FingerSpec(stiffness=Variable.free((400.0, 400.0), (50.0, 50.0), (2000.0, 2000.0)),
                                  force=Variable.free((-1.5, 0.0), (-10.0, -1.0), (-0.1, 1.0)),
                                  frame=((R * math.cos(a), R * math.sin(a)), a + math.pi, 1 / R), mode="sliding",
                                  tip_curvature=100.0, friction=0.5))
    return Problem(fingers=tuple(fingers), characteristic_length=R, solver=SolverOptions(multistart=3, seed=0),
                   name="circle_sliding")


@pytest.mark.parametrize("method", ["ipopt", "sqp", "auto"])
def test_the_degenerate_circle_is_not_stable_whatever_the_method(method):
    result = solve(_circle_problem(), method=method)
    assert result.status == "degenerate" and not result.success
    assert not result.stable


def test_analyze_calls_the_frictionless_circle_not_stable():
    R = 0.04
    contacts = [Contact(position=(R * math.cos(a), R * math.sin(a)), angle=a + math.pi, object_curvature=1 / R,
                        finger_curvature=100.0, stiffness=(500.0, 500.0), force=(-3.0, 0.0), stiffness_angle=phi,
                        mode="sliding", friction=0.5)
                for a, phi in ((0.1, math.pi), (0.1 + 2 * math.pi / 3, 3.0), (0.1 + 4 * math.pi / 3, 3.3))]
    report = analyze(contacts, Load(), characteristic_length=R)
    check = next(c for c in report.checks if c.name == "positive_definite")
    assert not check.passed and not report.stable
