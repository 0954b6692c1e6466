"""Wrench-space quality: hand cases, rotation invariance, and independent computations (a brute-force facet
enumeration without qhull and linear programs with scipy.optimize.linprog)."""

from __future__ import annotations

import itertools
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from graspopt import Contact, GraspInputError, GraspQuality, analyze, grasp_quality, load_problem

R = 0.05  # disk radius (m)


def contact(position, angle, mode="rolling"):
    return Contact(position=position, angle=angle, object_curvature=0.0, finger_curvature=100.0,
                   stiffness=(100.0, 100.0), force=(-1.0, 0.0), mode=mode)


def on_disk(angles, mode="rolling", radius=R):
    """Fingers at polar angles ``angles`` on a disk, pushing towards its centre (angle = polar angle + pi)."""
    return [contact((radius * math.cos(a), radius * math.sin(a)), a + math.pi, mode) for a in angles]


# ------------------------------------------------------------------------------------------------ hand cases


def test_two_opposing_frictionless_fingers_are_not_in_force_closure():
    q = grasp_quality(on_disk([0.0, math.pi]), 0.0, characteristic_length=R)
    assert q.force_closure is False
    assert q.epsilon_l1 == 0.0 and q.epsilon_linf == 0.0
    assert q.grasp_matrix_rank == 1  # both wrenches are +-(1, 0, 0)
    assert q.wrenches.shape == (2, 3)


def test_three_frictionless_fingers_through_the_centre_are_degenerate_without_a_qhull_error():
    # every normal passes through the centre: no moment, rank 2, a flat wrench set
    q = grasp_quality(on_disk([0.1, 2.0, 4.0]), 0.0, characteristic_length=R)
    assert (q.force_closure, q.epsilon_l1, q.epsilon_linf, q.grasp_matrix_rank) == (False, 0.0, 0.0, 2)
    # with friction the same fingers are in force closure
    assert grasp_quality(on_disk([0.1, 2.0, 4.0]), 0.3, characteristic_length=R).force_closure


def test_two_opposing_fingers_with_friction_q1_by_hand():
    """Fingers at (R, 0) and (-R, 0), cone half-angle b = atan(mu), c = cos b, s = sin b, rho = R s / L_c.

    Finger at (R, 0) pushes along (-1, 0): edges (-c, +-s), moments R (+-s): A+ = (-c, s, rho), A- = (-c, -s, -rho).
    Finger at (-R, 0) pushes along (1, 0): edges (c, +-s), moments -R (+-s): B+ = (c, s, -rho), B- = (c, -s, rho).
    These are the four corners with x y z < 0 of the box [+-c] x [+-s] x [+-rho]: a tetrahedron whose four faces
    are the planes +-x/c +-y/s +-z/rho = 1 (e.g. x/c - y/s - z/rho = 1 through A-, B+, B-). All are at distance
    1 / sqrt(1/c^2 + 1/s^2 + 1/rho^2) from the origin: that is Q1.
    """
    mu, lc = 0.5, 0.03
    b = math.atan(mu)
    c, s, rho = math.cos(b), math.sin(b), R * math.sin(b) / lc
    q = grasp_quality(on_disk([0.0, math.pi]), mu, characteristic_length=lc)
    assert q.force_closure and q.grasp_matrix_rank == 3
    assert q.epsilon_l1 == pytest.approx(1.0 / math.sqrt(1 / c**2 + 1 / s**2 + 1 / rho**2), rel=1e-10)
    expected = np.array([[-c, -s, -rho], [-c, s, rho], [c, s, -rho], [c, -s, rho]])  # edge Rot(+b) n first: A-, A+
    np.testing.assert_allclose(q.wrenches, expected, atol=1e-15)


@pytest.mark.parametrize("lc_over_r", [1.0, 0.5])
def test_three_fingers_at_120_degrees_with_friction_q1_by_hand(lc_over_r):
    """mu = tan 30 deg (b = 30 deg), L_c = lc_over_r * R, s = R sin b / L_c.

    A finger at polar angle a pushes along n = -(cos a, sin a) from p = -R n; its edges Rot(+-b) n have moments
    p x Rot(+-b) n = -R sin(+-b), i.e. heights -+s. The "+" edges (height -s) sit at the directions
    theta_k + 30, the "-" edges (height +s) at theta_k - 30, with theta_k 120 deg apart: six points at 60 deg
    spacing on the unit circle with alternating heights, a triangular antiprism. Its faces: top and bottom
    triangles (distance s) and six lateral triangles. By symmetry take a lateral face through two top vertices
    at +-60 deg and the bottom vertex at 0 deg: normal (a, 0, c) with a/2 + c s = d and a - c s = d, so
    c = a / (4 s), d = 3a/4, distance d / |n| = (3/4) / sqrt(1 + 1/(16 s^2)). Q1 = the smaller of the two.
    """
    lc = lc_over_r * R
    s = R * math.sin(math.radians(30)) / lc
    expected = min(s, 0.75 / math.sqrt(1 + 1 / (16 * s * s)))
    # with lc = R: s = 1/2 (the top/bottom faces are nearest); with lc = R/2: s = 1, Q1 = 3/sqrt(17) (lateral)
    assert expected == pytest.approx(0.5 if lc_over_r == 1.0 else 3 / math.sqrt(17), rel=1e-15)
    q = grasp_quality(on_disk([0.3, 0.3 + 2 * math.pi / 3, 0.3 + 4 * math.pi / 3]), math.tan(math.radians(30)),
                      characteristic_length=lc)
    assert q.force_closure and q.grasp_matrix_rank == 3
    assert q.epsilon_l1 == pytest.approx(expected, rel=1e-10)
    assert q.epsilon_linf >= q.epsilon_l1


def test_wrench_rows_are_the_cone_edges_with_the_moment_over_lc():
    # finger at p = (0.02, 0.01) pushing along angle 2.0 rad with mu = 0.4 (b = atan 0.4), L_c = 0.04:
    # edge directions 2.0 +- b, moment p_x f_y - p_y f_x
    b = math.atan(0.4)
    q = grasp_quality([contact((0.02, 0.01), 2.0)], 0.4, characteristic_length=0.04)
    for row, angle in zip(q.wrenches, (2.0 + b, 2.0 - b), strict=True):
        fx, fy = math.cos(angle), math.sin(angle)
        np.testing.assert_allclose(row, [fx, fy, (0.02 * fy - 0.01 * fx) / 0.04], rtol=1e-14, atol=1e-16)
    assert q.finger_of_wrench == (0, 0)
    assert not q.force_closure  # one finger never closes


def test_four_frictionless_fingers_in_a_pinwheel_close_a_box():
    # box faces x = +-w, y = +-h; normals offset so their moments alternate in sign (a classic frictionless closure)
    w, h, e = 0.03, 0.02, 0.01
    fingers = [contact((w, e), math.pi), contact((-w, -e), 0.0), contact((e, -h), math.pi / 2),
               contact((-e, h), -math.pi / 2)]
    q = grasp_quality(fingers, 0.0, characteristic_length=0.03)
    assert q.wrenches.shape == (4, 3) and q.grasp_matrix_rank == 3
    # moments: (w, e) x (-1, 0) = e; (-w, -e) x (1, 0) = e; (e, -h) x (0, 1) = e; (-e, h) x (0, -1) = e:
    # all the same sign, so no closure
    np.testing.assert_allclose(q.wrenches[:, 2], [e / 0.03] * 4, rtol=1e-12)
    assert not q.force_closure
    # moving the y fingers' offsets to the other side gives them moments -e: the pairs sum to (0, 0, 2e/L_c) and
    # (0, 0, -2e/L_c), so all four with equal weights sum to 0 with rank 3: closure
    fingers[2] = contact((-e, -h), math.pi / 2)
    fingers[3] = contact((e, h), -math.pi / 2)
    q = grasp_quality(fingers, 0.0, characteristic_length=0.03)
    np.testing.assert_allclose(q.wrenches[:, 2], np.array([e, e, -e, -e]) / 0.03, rtol=1e-12)
    assert q.force_closure and q.epsilon_l1 > 0
    # keeping one y finger's offset, the moments of the y pair cancel: the four wrenches are coplanar
    fingers[3] = contact((-e, h), -math.pi / 2)
    assert not grasp_quality(fingers, 0.0, characteristic_length=0.03).force_closure


# ------------------------------------------------------------------------------ per-finger friction, sliding


def test_per_finger_friction_sequences():
    fingers = on_disk([0.2, 2.3, 4.1])
    same = grasp_quality(fingers, [0.4, 0.4, 0.4], characteristic_length=R)
    scalar = grasp_quality(fingers, 0.4, characteristic_length=R)
    assert same == scalar
    np.testing.assert_array_equal(same.wrenches, scalar.wrenches)
    mixed = grasp_quality(fingers, (0.4, 0.0, 0.25), characteristic_length=R)
    assert mixed.finger_of_wrench == (0, 0, 1, 2, 2)
    np.testing.assert_allclose(mixed.wrenches[2], [math.cos(2.3 + math.pi), math.sin(2.3 + math.pi), 0.0],
                               atol=1e-15)
    b = math.atan(0.25)
    np.testing.assert_allclose(mixed.wrenches[3, :2], [math.cos(4.1 + math.pi + b), math.sin(4.1 + math.pi + b)],
                               rtol=1e-14)
    assert 0 < mixed.epsilon_l1 < scalar.epsilon_l1  # less friction, a smaller hull


def test_a_sliding_contact_contributes_its_normal_only_whatever_its_coefficient():
    angles = [0.2, 2.3, 4.1]
    rolling = on_disk(angles)
    sliding = rolling[:1] + [contact(rolling[1].position, rolling[1].angle, "sliding")] + rolling[2:]
    q_slide = grasp_quality(sliding, 0.8, characteristic_length=R)
    q_zero = grasp_quality(rolling, [0.8, 0.0, 0.8], characteristic_length=R)
    assert q_slide.finger_of_wrench == (0, 0, 1, 2, 2)
    np.testing.assert_array_equal(q_slide.wrenches, q_zero.wrenches)
    assert q_slide == q_zero
    assert q_slide.epsilon_l1 < grasp_quality(rolling, 0.8, characteristic_length=R).epsilon_l1


# ----------------------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("kwargs, match", [
    ({"friction": [0.3, 0.3]}, r"friction .*one coefficient per finger \(3\), got 2"),
    ({"friction": -0.1}, r"friction = -0\.1.*>= 0"),
    ({"friction": [0.3, float("nan"), 0.3]}, r"friction\[1\].*finite"),
    ({"friction": "high"}, r"friction"),
    ({"characteristic_length": 0.0}, r"characteristic_length = 0\.0: must be > 0"),
])
def test_bad_input_names_the_field(kwargs, match):
    args = {"friction": 0.3, "characteristic_length": R, **kwargs}
    with pytest.raises(GraspInputError, match=match):
        grasp_quality(on_disk([0.0, 2.0, 4.0]), args["friction"], characteristic_length=args["characteristic_length"])


def test_bad_contacts_name_the_field():
    with pytest.raises(GraspInputError, match="contacts .*at least one"):
        grasp_quality([], 0.3, characteristic_length=R)
    with pytest.raises(GraspInputError, match=r"contacts\[1\]"):
        grasp_quality([on_disk([0.0])[0], 42], 0.3, characteristic_length=R)


# ----------------------------------------------------------------------------------- independent computations


def brute_force_ball(points):
    """(radius, unit normal) of the nearest supporting plane, enumerating every triple (no qhull).

    A plane through three points is a supporting plane when every point lies on one side, n . w <= d; oriented
    that way its signed distance from the origin is d / |n|. The largest origin-centred ball in the hull has the
    smallest such distance as radius (negative: the origin is outside).
    """
    best = (math.inf, None)
    scale = np.abs(points).max()
    for i, j, k in itertools.combinations(range(len(points)), 3):
        n = np.cross(points[j] - points[i], points[k] - points[i])
        if np.linalg.norm(n) < 1e-9 * scale**2:
            continue
        side = points @ n - points[i] @ n
        tol = 1e-10 * np.linalg.norm(n) * scale
        if np.all(side <= tol):
            pass
        elif np.all(side >= -tol):
            n = -n
        else:
            continue
        distance = points[i] @ n / np.linalg.norm(n)
        if distance < best[0]:
            best = (distance, n / np.linalg.norm(n))
    return best


def gauge_l1(points, u):
    """max s with s u in conv(points) (an LP over convex weights)."""
    m = len(points)
    a_eq = np.zeros((4, m + 1))
    a_eq[:3, :m], a_eq[:3, m] = points.T, -u
    a_eq[3, :m] = 1.0
    res = linprog(np.r_[np.zeros(m), -1.0], A_eq=a_eq, b_eq=[0, 0, 0, 1], bounds=[(0, None)] * m + [(None, None)],
                  method="highs")
    assert res.status == 0
    return -res.fun


def gauge_linf(points, owner, u):
    """max s with s u in the Minkowski sum of conv({0} + finger k's wrenches): weights >= 0, per finger sum <= 1."""
    m, n = len(points), max(owner) + 1
    a_eq = np.zeros((3, m + 1))
    a_eq[:, :m], a_eq[:, m] = points.T, -u
    a_ub = np.zeros((n, m + 1))
    for j, k in enumerate(owner):
        a_ub[k, j] = 1.0
    res = linprog(np.r_[np.zeros(m), -1.0], A_ub=a_ub, b_ub=np.ones(n), A_eq=a_eq, b_eq=np.zeros(3),
                  bounds=[(0, None)] * m + [(None, None)], method="highs")
    assert res.status == 0
    return -res.fun


def closure_lp(points):
    """max t with sum lambda w = 0, sum lambda = 1, lambda_j >= t: > 0 iff the origin is strictly inside."""
    m = len(points)
    a_eq = np.zeros((4, m + 1))
    a_eq[:3, :m] = points.T
    a_eq[3, :m] = 1.0
    a_ub = np.hstack([-np.eye(m), np.ones((m, 1))])  # t - lambda_j <= 0
    res = linprog(np.r_[np.zeros(m), -1.0], A_ub=a_ub, b_ub=np.zeros(m), A_eq=a_eq, b_eq=[0, 0, 0, 1],
                  bounds=[(0, None)] * m + [(None, 1.0)], method="highs")
    assert res.status in (0, 2)
    return -res.fun if res.status == 0 else -math.inf  # infeasible: the origin is not in the hull at all


def random_grasp(rng, n):
    """n fingers near a disk of radius R, pushing roughly inwards, with random friction (some 0)."""
    fingers = []
    for _ in range(n):
        a = rng.uniform(0, 2 * math.pi)
        r = R * rng.uniform(0.6, 1.2)
        fingers.append(contact((r * math.cos(a), r * math.sin(a)), a + math.pi + rng.uniform(-0.6, 0.6)))
    mus = [0.0 if rng.random() < 0.2 else float(rng.uniform(0.1, 1.0)) for _ in range(n)]
    return fingers, mus


@pytest.mark.parametrize("seed", range(24))
def test_q1_and_closure_agree_with_linear_programs_and_a_brute_force_hull(seed):
    rng = np.random.default_rng(seed)
    fingers, mus = random_grasp(rng, int(rng.integers(2, 5)))
    lc = R * rng.uniform(0.5, 2.0)
    q = grasp_quality(fingers, mus, characteristic_length=lc)
    w = np.asarray(q.wrenches)
    assert q.force_closure == (closure_lp(w) > 1e-9)
    if not q.force_closure:
        assert q.epsilon_l1 == 0.0 and q.epsilon_linf == 0.0
        return
    radius, normal = brute_force_ball(w)
    assert q.epsilon_l1 == pytest.approx(radius, rel=1e-8)
    # the ball touches the boundary along the nearest facet's normal, and stays inside along random directions
    assert gauge_l1(w, normal) == pytest.approx(q.epsilon_l1, rel=1e-8)
    for u in rng.normal(size=(20, 3)):
        assert gauge_l1(w, u / np.linalg.norm(u)) >= q.epsilon_l1 * (1 - 1e-9)


@pytest.mark.parametrize("seed", range(12))
def test_q_infinity_agrees_with_a_linear_program_and_a_brute_force_minkowski_sum(seed):
    rng = np.random.default_rng(100 + seed)
    for _ in range(100):  # the first grasp in force closure (Q-infinity is 0 otherwise, tested elsewhere)
        fingers, mus = random_grasp(rng, 3)
        q = grasp_quality(fingers, mus, characteristic_length=R)
        if q.force_closure:
            break
    assert q.force_closure
    w, owner = np.asarray(q.wrenches), q.finger_of_wrench
    per_finger = [[np.zeros(3)] + [w[j] for j in range(len(w)) if owner[j] == k] for k in range(3)]
    sums = np.array([sum(choice) for choice in itertools.product(*per_finger)])
    radius, normal = brute_force_ball(sums)
    assert q.epsilon_linf == pytest.approx(radius, rel=1e-8)
    assert gauge_linf(w, owner, normal) == pytest.approx(q.epsilon_linf, rel=1e-8)
    for u in rng.normal(size=(20, 3)):
        assert gauge_linf(w, owner, u / np.linalg.norm(u)) >= q.epsilon_linf * (1 - 1e-9)


def test_random_grasps_include_closures_and_non_closures():
    # the two tests above exercise both branches
    outcomes = set()
    for seed in range(24):
        rng = np.random.default_rng(seed)
        fingers, mus = random_grasp(rng, int(rng.integers(2, 5)))
        outcomes.add(grasp_quality(fingers, mus, characteristic_length=R * rng.uniform(0.5, 2.0)).force_closure)
    assert outcomes == {True, False}


# ------------------------------------------------------------------------------------------------ properties


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), gamma=st.floats(-math.pi, math.pi), n=st.integers(2, 5))
def test_invariant_under_rotating_the_grasp(seed, gamma, n):
    rng = np.random.default_rng(seed)
    fingers, mus = random_grasp(rng, n)
    c, s = math.cos(gamma), math.sin(gamma)
    turned = [contact((c * f.position[0] - s * f.position[1], s * f.position[0] + c * f.position[1]),
                      f.angle + gamma) for f in fingers]
    a = grasp_quality(fingers, mus, characteristic_length=R)
    b = grasp_quality(turned, mus, characteristic_length=R)
    assert a.grasp_matrix_rank == b.grasp_matrix_rank
    if a.epsilon_l1 > 1e-6 or b.epsilon_l1 > 1e-6:  # away from the closure boundary the verdict is robust
        assert a.force_closure and b.force_closure
    assert b.epsilon_l1 == pytest.approx(a.epsilon_l1, rel=1e-9, abs=1e-9)
    assert b.epsilon_linf == pytest.approx(a.epsilon_linf, rel=1e-9, abs=1e-9)
    # the moments do not change; the forces turn by gamma
    np.testing.assert_allclose(b.wrenches[:, 2], a.wrenches[:, 2], atol=1e-12)
    np.testing.assert_allclose(b.wrenches[:, 0], c * a.wrenches[:, 0] - s * a.wrenches[:, 1], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 5))
def test_q_infinity_is_at_least_q1(seed, n):
    # every primitive wrench lies in the Minkowski sum (the other fingers at 0), so conv(W) is inside it
    rng = np.random.default_rng(seed)
    fingers, mus = random_grasp(rng, n)
    q = grasp_quality(fingers, mus, characteristic_length=R)
    assert q.epsilon_linf >= q.epsilon_l1 * (1 - 1e-12)
    assert q.force_closure == (q.epsilon_l1 > 0) == (q.epsilon_linf > 0)


def test_quality_is_frozen_and_to_dict_is_json_ready():
    q = grasp_quality(on_disk([0.0, 2.0, 4.0]), 0.3, characteristic_length=R)
    assert isinstance(q, GraspQuality)
    with pytest.raises(AttributeError):
        q.epsilon_l1 = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        q.wrenches[0, 0] = 2.0
    data = json.loads(json.dumps(q.to_dict()))
    assert data["epsilon_l1"] == q.epsilon_l1 and data["force_closure"] is True
    assert np.array_equal(np.array(data["wrenches"]), q.wrenches)


def test_the_python_blocks_of_docs_quality_run():
    text = (Path(__file__).resolve().parents[1] / "docs" / "quality.md").read_text()
    blocks = [b.split("```", 1)[0] for b in text.split("```python\n")[1:]]
    assert blocks
    for block in blocks:
        exec(compile(block, "docs/quality.md", "exec"), {})


# ----------------------------------------------------------------------------------------- in the analysis


def test_analyze_reports_the_quality_of_the_block():
    """block.toml: fingers at (+-w, 0) on flat faces, mu from the file, L_c = sqrt(area / pi) of the rounded
    rectangle: the two-opposing-fingers case above with R = w, Q1 = 1 / sqrt(1/c^2 + 1/s^2 + (L_c / (w s))^2)."""
    path = Path(__file__).resolve().parents[1] / "problems" / "block.toml"
    data = tomllib.loads(path.read_text())
    w, h = data["object"]["half_size"]
    rc = data["object"]["corner_radius"]
    b = math.atan(data["finger_defaults"]["friction"])
    lc = math.sqrt((4 * w * h - (4 - math.pi) * rc**2) / math.pi)
    report = analyze(load_problem(path), sensitivities=False)
    assert report.characteristic_length == pytest.approx(lc, rel=1e-14)
    q = report.quality
    assert q.force_closure
    assert q.epsilon_l1 == pytest.approx(1 / math.sqrt(1 / math.cos(b) ** 2 + 1 / math.sin(b) ** 2
                                                       + (lc / (w * math.sin(b))) ** 2), rel=1e-10)
    assert report.to_dict()["quality"]["epsilon_l1"] == q.epsilon_l1
    text = report.to_text()
    assert (f"force closure; Q1 = {q.epsilon_l1:.4g} (dimensionless), Q-infinity = {q.epsilon_linf:.4g} "
            "(dimensionless); grasp matrix rank 3") in text


def test_analyze_without_friction_coefficients_does_not_guess_the_quality():
    fingers = on_disk([0.0, 2.0, 4.0])  # friction None: unknown
    report = analyze_contacts(fingers)
    assert report.quality is None and report.to_dict()["quality"] is None
    assert "not computed" in report.to_text()
    known = [f.replace(friction=0.4) for f in fingers]
    assert analyze_contacts(known).quality == grasp_quality(known, 0.4, characteristic_length=R)


def analyze_contacts(fingers):
    return analyze(fingers, characteristic_length=R)
