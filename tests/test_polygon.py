"""Polygons with rounded corners: perimeter and area against independent formulas, normal and curvature against
finite differences of the point, numpy against CasADi, validation, problem files and the L-bracket catalog problem.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from graspopt import Polygon, ShapeError, grasp_quality, shape_from_dict, solve
from graspopt.conventions import is_positive_definite
from graspopt.mechanics import grasp_gradient_hessian
from graspopt.problem_file import ProblemFileError, load_problem, problem_from_dict, problem_to_file_dict

ROOT = Path(__file__).resolve().parents[1]
# an L (non-convex): outer 60 x 60 mm, arms 20 mm wide; five convex corners and one reflex corner at (0.02, 0.02)
L_SHAPE = [[0.0, 0.0], [0.06, 0.0], [0.06, 0.02], [0.02, 0.02], [0.02, 0.06], [0.0, 0.06]]


def exterior_angles(vertices):
    """Signed turning angle at each vertex of a counter-clockwise polygon (rad), from the edge directions."""
    v = np.asarray(vertices, dtype=float)
    e_in = v - np.roll(v, 1, axis=0)
    e_out = np.roll(v, -1, axis=0) - v
    return np.array([math.atan2(a[0] * b[1] - a[1] * b[0], a @ b) for a, b in zip(e_in, e_out, strict=True)])


def perimeter_formula(vertices, r):
    """Polygon perimeter - sum 2 r tan(|a_i|/2) + sum r |a_i| over the exterior angles, reflex corners included."""
    v = np.asarray(vertices, dtype=float)
    a = np.abs(exterior_angles(v))
    return float(np.sum(np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1)) - np.sum(2 * r * np.tan(a / 2))
                 + np.sum(r * a))


def green_area(shape, nodes=24):
    """1/2 of the integral of x y' - y x' over the boundary, Gauss-Legendre on each piece (exact to rounding for
    lines and circular arcs), from the shape's point and tangent only."""
    x_gl, w_gl = np.polynomial.legendre.leggauss(nodes)
    total = 0.0
    for a, b, _ in shape.pieces:
        t = 0.5 * (a + b) + 0.5 * (b - a) * x_gl
        (x, y), (dx, dy) = shape.point(t), shape.tangent(t)
        total += 0.5 * (b - a) * np.sum(w_gl * (x * dy - y * dx))
    return 0.5 * total


def star_polygon(draw_radii, angles):
    return [[r * math.cos(a), r * math.sin(a)] for r, a in zip(draw_radii, angles, strict=True)]


@st.composite
def rounded_polygons(draw):
    """Star-shaped (hence simple) polygons with 3..9 vertices, convex or not, CCW or CW, and a fitting radius."""
    n = draw(st.integers(3, 9))
    gaps = np.array(draw(st.lists(st.floats(0.3, 1.0), min_size=n, max_size=n)))
    angles = np.cumsum(gaps) / gaps.sum() * 2 * math.pi
    radii = draw(st.lists(st.floats(0.02, 0.06), min_size=n, max_size=n))
    vertices = star_polygon(radii, angles)
    if draw(st.booleans()):
        vertices = vertices[::-1]
    ccw = vertices if _signed_area(vertices) > 0 else [vertices[0]] + vertices[:0:-1]
    a = np.abs(exterior_angles(ccw))
    assume(np.all(a > 1e-3) and np.all(a < math.pi - 1e-3))
    v = np.asarray(ccw)
    lengths = np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1)
    tangent = np.tan(a / 2)
    r_max = float(np.min(lengths / (tangent + np.roll(tangent, -1))))
    r = r_max * draw(st.floats(0.05, 0.95))
    assume(r > 1e-4)
    try:
        shape = Polygon(vertices, r)
    except ShapeError as exc:  # only the rounded boundary reaching another edge may still be refused
        assume("rounded boundary intersects itself" not in str(exc))
        raise
    return shape, ccw, r


def _signed_area(v):
    v = np.asarray(v, dtype=float)
    return 0.5 * float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))


# ------------------------------------------------------------------------------------------ hand case: the L


def test_l_shape_by_hand():
    r = 0.004
    p = Polygon(L_SHAPE, r)
    # polygon: perimeter 0.06 + 0.02 + 0.04 + 0.04 + 0.02 + 0.06 = 0.24 m, area 0.06*0.02 + 0.02*0.04 = 0.002 m^2;
    # six right-angle corners: each shortens the perimeter by 2r and adds the arc r pi/2; the five convex corners
    # each remove r^2 (1 - pi/4) of area, the reflex one adds it back
    assert p.perimeter == pytest.approx(0.24 - 12 * r + 3 * math.pi * r, rel=1e-14)
    assert p.area == pytest.approx(0.002 - 4 * r * r * (1 - math.pi / 4), rel=1e-14)
    assert [kind for *_, kind in p.pieces] == ["line", "arc"] * 2 + ["line", "concave_arc"] + ["line", "arc"] * 3
    # t = 0 where the fillet of vertex 0 meets edge 0: (r, 0), normal pointing down (-pi/2)
    np.testing.assert_allclose(p.point(0.0), [r, 0.0], atol=1e-15)
    assert p.normal_angle(0.0) == pytest.approx(-math.pi / 2, abs=1e-15)
    # the concave fillet: centre (0.02 + r, 0.02 + r) outside the part, radius r, curvature -1/r; its midpoint
    # lies on the diagonal with the outward normal along (1, 1)/sqrt 2
    lo, hi, kind = p.pieces[5]
    assert kind == "concave_arc"
    mid = 0.5 * (lo + hi)
    np.testing.assert_allclose(p.point(mid), [0.02 + r - r / math.sqrt(2)] * 2, atol=1e-15)
    assert p.normal_angle(mid) % (2 * math.pi) == pytest.approx(math.pi / 4, abs=1e-14)
    assert p.curvature(mid) == pytest.approx(-1 / r, rel=1e-14)
    assert p.curvature(0.5 * sum(p.pieces[1][:2])) == pytest.approx(1 / r, rel=1e-14)
    assert p.curvature(0.01) == 0.0
    assert p.characteristic_length == pytest.approx(math.sqrt(p.area / math.pi), rel=1e-15)


def test_clockwise_vertices_are_normalized_keeping_the_first():
    ccw = Polygon(L_SHAPE, 0.004)
    cw = Polygon([L_SHAPE[0]] + L_SHAPE[:0:-1], 0.004)
    assert cw == ccw and cw.vertices == tuple(tuple(v) for v in L_SHAPE)
    assert Polygon(L_SHAPE[::-1], 0.004).area == pytest.approx(ccw.area, rel=1e-14)


def test_fillets_that_meet_leave_no_line_piece():
    p = Polygon(L_SHAPE, 0.01)  # the 20 mm edges are filled by their two fillets
    kinds = [kind for *_, kind in p.pieces]
    assert len(kinds) == 10 and kinds.count("line") == 4
    assert p.perimeter == pytest.approx(perimeter_formula(L_SHAPE, 0.01), rel=1e-14)


# --------------------------------------------------------------------------------- independent formulas


@settings(max_examples=60, deadline=None)
@given(rounded_polygons())
def test_perimeter_and_area_against_independent_formulas(case):
    shape, ccw, r = case
    assert shape.perimeter == pytest.approx(perimeter_formula(ccw, r), rel=1e-12)
    assert shape.area == pytest.approx(green_area(shape), rel=1e-11)
    # the shoelace formula on a dense sampling converges to the area (second order in the spacing)
    xy = shape.outline(20000)
    shoelace = 0.5 * np.sum(xy[0] * np.roll(xy[1], -1) - np.roll(xy[0], -1) * xy[1])
    assert shoelace == pytest.approx(shape.area, rel=1e-5)
    assert sum(shape.exterior_angles) == pytest.approx(2 * math.pi, rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(rounded_polygons(), st.floats(0.02, 0.98))
def test_normal_and_curvature_against_finite_differences_of_the_point(case, fraction):
    shape, _, _ = case
    h = 1e-4 * shape.fillet_radius  # truncation (h/r)^2/6 ~ 2e-9, rounding eps |p| / h < 1e-9
    for lo, hi, kind in shape.pieces:
        if hi - lo < 4 * h:
            continue
        t = lo + 2 * h + fraction * (hi - lo - 4 * h)
        tangent = (shape.point(t + h) - shape.point(t - h)) / (2 * h)
        # arc length: a unit tangent; the outward normal is the tangent turned by -90 degrees
        assert np.linalg.norm(tangent) == pytest.approx(1.0, abs=1e-8)
        np.testing.assert_allclose(shape.normal(t), [tangent[1], -tangent[0]], atol=1e-8)
        np.testing.assert_allclose(shape.tangent(t), tangent, atol=1e-8)
        # curvature = d(normal angle)/ds, and from the second difference of the point
        dphi = (shape.normal_angle(t + h) - shape.normal_angle(t - h)) / (2 * h)
        kappa = shape.curvature(t)
        assert dphi == pytest.approx(kappa, rel=1e-7, abs=1e-6 / shape.fillet_radius)
        second = (shape.point(t + h) - 2 * shape.point(t) + shape.point(t - h)) / h**2
        assert tangent[0] * second[1] - tangent[1] * second[0] == pytest.approx(kappa, rel=1e-3,
                                                                              abs=1e-3 / shape.fillet_radius)
        assert kappa == {"line": 0.0, "arc": 1 / shape.fillet_radius, "concave_arc": -1 / shape.fillet_radius}[kind]


@settings(max_examples=30, deadline=None)
@given(rounded_polygons())
def test_the_boundary_is_closed_and_tangent_continuous_at_every_joint(case):
    shape, _, _ = case
    for lo, _, _ in shape.pieces:
        before = shape.piece_expression((shape.piece_index(lo) - 1) % len(shape.pieces), lo if lo > 0 else shape.period)
        after = shape.piece_expression(shape.piece_index(lo), lo)
        np.testing.assert_allclose(before.point, after.point, atol=1e-14)
        assert math.cos(before.normal_angle - after.normal_angle) == pytest.approx(1.0, abs=1e-14)
    assert shape.normal_angle(shape.period * (1 - 1e-12)) - shape.normal_angle(0.0) == pytest.approx(2 * math.pi,
                                                                                                   abs=1e-9)
    # periodic
    np.testing.assert_allclose(shape.point(0.3 * shape.period + shape.period), shape.point(0.3 * shape.period),
                               atol=1e-14)


@settings(max_examples=20, deadline=None)
@given(rounded_polygons())
def test_numpy_and_casadi_forms_agree(case):
    shape, _, _ = case
    t = ca.SX.sym("t")
    geo = shape.geometry(t)
    f = ca.Function("g", [t], [geo.point, geo.tangent, geo.normal_angle, geo.curvature,
                               ca.jacobian(geo.point, t), ca.jacobian(geo.normal_angle, t)])
    for tv in np.linspace(0.0, shape.period, 37, endpoint=False) + 0.37 * shape.period / 37:
        p, d, phi, kappa, dp, dphi = (np.asarray(v).ravel() for v in f(tv))
        g = shape.geometry(float(tv))
        np.testing.assert_allclose(p, g.point, atol=1e-14)
        np.testing.assert_allclose(d, g.tangent, atol=1e-14)
        assert phi[0] == pytest.approx(g.normal_angle, abs=1e-13)
        assert kappa[0] == g.curvature
        # exact derivatives of the CasADi form: dp/dt is the tangent, d(normal angle)/dt the curvature
        np.testing.assert_allclose(dp, g.tangent, atol=1e-13)
        assert dphi[0] == pytest.approx(g.curvature, rel=1e-12)
        i = shape.piece_index(float(tv))
        piece = shape.piece_expression(i, t)
        fp = ca.Function("p", [t], [piece.point, piece.curvature])
        pp, pk = (np.asarray(v).ravel() for v in fp(tv))
        np.testing.assert_allclose(pp, g.point, atol=1e-14)
        assert pk[0] == g.curvature
    # arrays agree with scalars
    ts = np.linspace(0.0, shape.period, 11, endpoint=False)
    np.testing.assert_allclose(shape.point(ts), np.stack([shape.point(float(v)) for v in ts], axis=1), atol=0)


def test_piece_bounds_and_expression_limits():
    p = Polygon(L_SHAPE, 0.004)
    lo, hi, kind = p.pieces[5]
    mid = 0.5 * (lo + hi)
    assert p.piece_bounds(mid) == (lo, hi)
    assert p.piece_bounds(mid + 3 * p.period) == (lo, hi)
    with pytest.raises(ShapeError, match=r"outside piece 5 \(concave_arc\)"):
        p.piece_expression(5, hi + 0.01)
    with pytest.raises(ShapeError, match="index"):
        p.piece_expression(12, 0.0)


# --------------------------------------------------------------------------------------------- validation


@pytest.mark.parametrize("vertices, radius, field, match", [
    ([[0, 0], [1, 0]], 0.1, "vertices", "at least 3 vertices, got 2"),
    ([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], 0.1, r"vertices\[4\]",
     r"repeats vertices\[0\] \(do not repeat the first vertex at the end\)"),
    ([[0, 0], [1, 0], [1, 1], [0.5, 0.5], [1, 0], [0, 1]], 0.01, r"vertices\[4\]", r"repeats vertices\[1\]"),
    ([[0, 0], [1, 1], [1, 0], [0, 1]], 0.01, "vertices",
     r"intersects itself: edge 0 \(vertices\[0\] -> vertices\[1\]\) meets edge 2 \(vertices\[2\] -> vertices\[3\]\)"),
    ([[0, 0], [0.5, 0], [1, 0], [0, 1]], 0.01, r"vertices\[1\]", "straight line through its neighbours"),
    ([[0, 0], [1, 0], [float("nan"), 1]], 0.1, "vertices", "finite"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], 0.1, "vertices", "pairs"),
    ("square", 0.1, "vertices", "pairs"),
    (L_SHAPE, 0.0, "fillet_radius", "must be > 0"),
    (L_SHAPE, 0.012, "fillet_radius",
     r"too large for edge 1 \(vertices\[1\] -> vertices\[2\], length 0.02 m\): its two fillets need 0.024 m; "
     r"the largest radius that fits this edge is 0.01 m \(every edge: 0.01 m\)"),
])
def test_invalid_polygons_are_refused_naming_the_field(vertices, radius, field, match):
    with pytest.raises(ShapeError, match=match) as info:
        Polygon(vertices, radius)
    assert info.value.field == field.replace("\\", "")


def test_the_largest_radius_of_a_triangle_is_its_inradius():
    # the two fillets of an edge meet when both touch the edge at the same point, i.e. at the incircle's point:
    # for the 3-4-5 right triangle (legs 0.03 and 0.04 m) every edge fits at most the inradius (3 + 4 - 5)/2 cm
    tri = [[0.0, 0.0], [0.04, 0.0], [0.0, 0.03]]
    p = Polygon(tri, 0.01 * (1 - 1e-9))
    assert p.area == pytest.approx(math.pi * 0.01**2, rel=1e-6)  # the rounded triangle is almost its incircle
    with pytest.raises(ShapeError, match=r"too large for edge \d .*every edge: 0.01 m\)"):
        Polygon(tri, 0.0101)


def test_to_dict_round_trip_and_shape_from_dict():
    p = Polygon(L_SHAPE, 0.004)
    d = p.to_dict()
    assert d == {"shape": "polygon", "vertices": L_SHAPE, "fillet_radius": 0.004}
    assert shape_from_dict(d) == p
    with pytest.raises(ShapeError, match="missing key 'fillet_radius'"):
        shape_from_dict({"shape": "polygon", "vertices": L_SHAPE})


# ------------------------------------------------------------------------------------------- problem files


def problem_dict(**object_changes):
    return {
        "name": "poly",
        "object": {"shape": "polygon", "vertices": L_SHAPE, "fillet_radius": 0.004, **object_changes},
        "finger_defaults": {"stiffness": [500.0, 500.0], "force": [-2.0, 0.0], "tip_radius": 0.003},
        "fingers": [{"location": 0.01}, {"location": 0.1}],
    }


def test_problem_files_read_polygons():
    problem = problem_from_dict(problem_dict())
    assert problem.shape == Polygon(L_SHAPE, 0.004)
    again = problem_from_dict(problem_to_file_dict(problem))
    assert dataclasses.replace(again, source=None) == dataclasses.replace(problem, source=None)


@pytest.mark.parametrize("changes, key, match", [
    ({"vertices": [[0, 0], [1, 0]]}, "object.vertices", "at least 3 vertices"),
    ({"fillet_radius": 0.02}, "object.fillet_radius", "too large for edge 1"),
    ({"vertices": [[0, 0], [0.06, 0], [0.06, 0.06], [0.06, 0]]}, "object.vertices[3]", "repeats vertices[1]"),
    ({"corner_radius": 0.004}, "object.corner_radius", ""),
])
def test_problem_file_errors_name_the_key(changes, key, match):
    with pytest.raises(ProblemFileError) as info:
        problem_from_dict(problem_dict(**changes))
    assert [e.key for e in info.value.errors] == [key]
    assert match in info.value.errors[0].message


# --------------------------------------------------------------------------------------- catalog: L bracket


def test_l_bracket_catalog_problem_solves_with_a_finger_on_the_concave_fillet():
    problem = load_problem(ROOT / "problems" / "l_bracket.toml")
    shape = problem.shape
    assert isinstance(shape, Polygon) and shape.exterior_angles.count(min(shape.exterior_angles)) == 1
    kinds = [shape.pieces[shape.piece_index(f.location.value[0])][2] for f in problem.fingers]
    assert kinds.count("concave_arc") == 1
    result = solve(problem)
    assert result.success, result.message
    concave = [c for c in result.contacts if c.object_curvature < 0]
    assert len(concave) == 1 and concave[0].object_curvature == pytest.approx(-1 / shape.fillet_radius, rel=1e-12)
    G, H = grasp_gradient_hessian(result.contacts, problem.load)
    scale = max(abs(v) for c in result.contacts for v in c.force)
    lc = shape.characteristic_length
    assert np.max(np.abs(G * [1, 1, 1 / lc])) <= 1e-6 * scale  # equilibrium, from the contacts alone
    assert is_positive_definite(H)
    assert result.min_eigenvalue < problem.constraints.stiffness_budget / 2  # the sliding finger: a trade-off
    # the wrench-space view of the same contacts: two fingers with friction and one frictionless close the part
    quality = grasp_quality(result.contacts, [f.friction for f in problem.fingers], characteristic_length=lc)
    assert quality.force_closure and quality.epsilon_l1 > 0
    assert quality.finger_of_wrench == (0, 0, 1, 1, 2)  # the sliding finger contributes its normal only
    # every finger stayed inside the piece it started on
    for c, f, kind in zip(result.contacts, problem.fingers, kinds, strict=True):
        expected = {"line": 0.0, "arc": 1 / shape.fillet_radius, "concave_arc": -1 / shape.fillet_radius}[kind]
        assert c.object_curvature == pytest.approx(expected, abs=1e-9 / shape.fillet_radius)
        assert f.location is not None
