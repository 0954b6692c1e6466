"""Object boundary shapes: curvature, normals, periodicity, numpy/CasADi agreement, fitting, validation,
figure.

Tolerances are stated where they are used, with the error actually measured when they were set.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math

import casadi as ca
import matplotlib
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspopt.shape_plots import plot_shapes
from graspopt.shapes import (
    SHAPE_KEYS,
    Circle,
    Ellipse,
    Fingertip,
    FourierCurve,
    LocalGeometry,
    RoundedRectangle,
    ShapeError,
    Superellipse,
    concave_tip,
    curve_through_points,
    flat_tip,
    hemispherical_tip,
    shape_from_dict,
)

matplotlib.use("Agg")

TWO_PI = 2.0 * math.pi

# ----------------------------------------------------------------------------------------------------------
# test shapes (built once: fitting a curve takes a few tens of ms)

A, B = 0.05, 0.03  # ellipse semi-axes (m)
ROT, SHIFT = 0.4, np.array([0.01, -0.02])  # pose of the fitted ellipse (rad, m)


def ellipse_samples(n: int = 60, jitter: float = 0.04, seed: int = 3) -> np.ndarray:
    """n points (m) of the rotated, shifted ellipse at unevenly spaced eccentric anomalies (+-jitter rad)."""
    rng = np.random.default_rng(seed)
    e = np.linspace(0.0, TWO_PI, n, endpoint=False) + rng.uniform(-jitter, jitter, n)
    c, s = math.cos(ROT), math.sin(ROT)
    local = np.stack([A * np.cos(e), B * np.sin(e)], axis=1)
    return local @ np.array([[c, -s], [s, c]]).T + SHIFT


def bean_radius(theta, r0: float = 0.04, depth: float = 0.3):
    """Peanut r(theta) = r0 (1 + depth cos 2 theta) (m); concave at its waist when depth > 0.2."""
    return r0 * (1.0 + depth * np.cos(2.0 * theta))


def bean_samples(n: int = 40) -> np.ndarray:
    theta = np.linspace(0.0, TWO_PI, n, endpoint=False)
    r = bean_radius(theta)
    return np.stack([r * np.cos(theta), r * np.sin(theta)], axis=1)


ELLIPSE_FIT = curve_through_points(ellipse_samples())
BEAN = curve_through_points(bean_samples())
RR = RoundedRectangle(half_size=(0.05, 0.03), corner_radius=0.01)

SMOOTH = {
    "circle": Circle(radius=0.04),
    "ellipse": Ellipse(semi_axes=(A, B)),
    "superellipse4": Superellipse(semi_axes=(0.05, 0.03), exponent=4),
    "superellipse8": Superellipse(semi_axes=(0.04, 0.03), exponent=8),
    "ellipse_fit": ELLIPSE_FIT,
    "bean": BEAN,
}
ALL = {**SMOOTH, "rounded_rectangle": RR}
SPECIAL_T = [0.0, math.pi / 4, math.pi / 2, math.pi, 1.5 * math.pi, 5.0, -1.0]  # axis points included


def shoelace(xy: np.ndarray) -> float:
    """Signed polygon area (m^2); > 0 for counter-clockwise vertices xy (2, N)."""
    x, y = xy
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def inside(polygon: np.ndarray, q: np.ndarray) -> bool:
    """Even-odd ray casting: is point q (2,) inside the closed polygon (2, M)?"""
    x, y = polygon
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    crosses = (y > q[1]) != (y1 > q[1])
    dy = np.where(crosses, y1 - y, 1.0)
    x_at = x + (q[1] - y) * (x1 - x) / dy
    return bool(np.count_nonzero(crosses & (q[0] < x_at)) % 2)


@functools.cache
def polygon(name: str) -> np.ndarray:
    return ALL[name].outline(4000)


@functools.cache
def casadi_function(name: str, symbol: str = "SX") -> ca.Function:
    """Point, tangent, normal angle, curvature, dkappa/dt, d2kappa/dt2, d2p/dt2, d2angle/dt2, dp/dt (AD)."""
    shape = ALL[name]
    t = getattr(ca, symbol).sym("t")
    g = shape.geometry(t)
    outputs = [g.point, g.tangent, g.normal_angle, g.curvature, ca.jacobian(g.curvature, t),
               ca.jacobian(ca.jacobian(g.curvature, t), t), ca.jacobian(ca.jacobian(g.point, t), t),
               ca.jacobian(ca.jacobian(g.normal_angle, t), t), ca.jacobian(g.point, t)]
    return ca.Function(f"geometry_{name}", [t], outputs)


def casadi_eval(name: str, t: np.ndarray, symbol: str = "SX") -> list[np.ndarray]:
    return [np.array(v) for v in casadi_function(name, symbol)(ca.DM(np.atleast_1d(t)).T)]


def central_curvature(shape, t, h):
    """Curvature from independent central differences of shape.point (step h in units of t)."""
    pp, p0, pm = shape.point(t + h), shape.point(t), shape.point(t - h)
    d = (pp - pm) / (2.0 * h)
    dd = (pp - 2.0 * p0 + pm) / h**2
    return (d[0] * dd[1] - d[1] * dd[0]) / np.hypot(d[0], d[1]) ** 3


def richardson_curvature(shape, t, h):
    """Richardson-extrapolated central-difference curvature, error O(h^4)."""
    return (4.0 * central_curvature(shape, t, h / 2) - central_curvature(shape, t, h)) / 3.0


def curvature_scale(shape, kappa):
    """Relative-error scale max(|kappa|, 1/L): near inflection points and on flat sides kappa ~ 0."""
    return np.maximum(np.abs(kappa), 1.0 / shape.characteristic_length)


smooth_names = st.sampled_from(sorted(SMOOTH))
locations = st.floats(-TWO_PI, 2 * TWO_PI, allow_nan=False, allow_infinity=False)


@st.composite
def rr_locations(draw, margin: float = 0.1):
    """(piece index, t) with t inside a RoundedRectangle piece, margin * piece length from its joints."""
    index = draw(st.integers(0, len(RR.pieces) - 1))
    lo, hi, _ = RR.pieces[index]
    return index, lo + (hi - lo) * draw(st.floats(margin, 1.0 - margin))


# ----------------------------------------------------------------------------------------------------------
# curvature against finite differences of the point


@settings(max_examples=150, deadline=None)
@given(name=smooth_names, t=locations)
def test_curvature_matches_finite_differences(name, t):
    shape = SMOOTH[name]
    kappa = shape.curvature(t)
    # Richardson extrapolation of central differences with h = 5e-3 rad: truncation O(h^4); measured worst
    # case 3e-8 (superellipse n = 8, whose high derivatives are largest). Round-off ~ eps |p| / h^2 relative
    # to |p''| is ~1e-10. Hence 1e-7 relative to max(|kappa|, 1/L).
    err = abs(richardson_curvature(shape, t, 5e-3) - kappa) / curvature_scale(shape, kappa)
    assert err < 1e-7


@settings(max_examples=100, deadline=None)
@given(loc=rr_locations())
def test_rounded_rectangle_curvature_matches_finite_differences(loc):
    index, t = loc
    kappa = RR.curvature(t)
    assert kappa == (0.0 if RR.pieces[index][2] == "line" else 1.0 / RR.corner_radius)
    # Step 5e-3 r (m) inside the piece (margin 0.1 piece length >> 2h): on arcs this is a 5e-3 rad step on a
    # circle (Richardson error measured 3e-10); on lines the difference quotients are exact up to round-off.
    err = abs(richardson_curvature(RR, t, 5e-3 * RR.corner_radius) - kappa) / curvature_scale(RR, kappa)
    assert err < 1e-8


@pytest.mark.parametrize("name", sorted(SMOOTH))
def test_finite_difference_step_study(name):
    """Plain central differences converge to the analytic curvature at second order (error / 4 per h / 2)."""
    shape = SMOOTH[name]
    t = np.linspace(0.0, TWO_PI, 97)
    kappa = shape.curvature(t)
    scale = curvature_scale(shape, kappa)
    steps = (4e-2, 2e-2, 1e-2, 5e-3)
    errors = [np.max(np.abs(central_curvature(shape, t, h) - kappa) / scale) for h in steps]
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    # Measured ratios 3.98-4.00; truncation dominates round-off by > 1e3 at these steps.
    assert np.all((ratios > 3.8) & (ratios < 4.2)), ratios
    assert errors[-1] < 1e-3


# ----------------------------------------------------------------------------------------------------------
# normals


@settings(max_examples=120, deadline=None)
@given(name=st.sampled_from(sorted(ALL)), t=locations)
def test_normal_is_unit_orthogonal_and_outward(name, t):
    shape = ALL[name]
    n = shape.normal(t)
    assert abs(np.hypot(*n) - 1.0) < 1e-14
    angle = shape.normal_angle(t)
    np.testing.assert_allclose(n, [math.cos(angle), math.sin(angle)], rtol=0, atol=1e-15)
    # the tangent turned by -90 deg, using an independent FD tangent (h = 1e-6 rad / 1e-6 r m inside a piece:
    # truncation ~h^2 ~ 1e-12, round-off ~ eps / h ~ 1e-10 relative); measured < 1e-9.
    h = 1e-6 if not shape.is_piecewise else 1e-6 * RR.corner_radius
    if shape.is_piecewise:
        lo, hi = shape.piece_bounds(t)
        t = min(max(shape.wrap(t), lo + 2 * h), hi - 2 * h)
        n = shape.normal(t)
    d = (shape.point(t + h) - shape.point(t - h)) / (2 * h)
    d /= np.hypot(*d)
    assert abs(n @ d) < 1e-8
    np.testing.assert_allclose(n, [d[1], -d[0]], rtol=0, atol=1e-8)
    # outward: a small step along n leaves the enclosed region, a step against it enters it
    eps = 1e-3 * shape.characteristic_length
    p = shape.point(t)
    assert not inside(polygon(name), p + eps * n)
    assert inside(polygon(name), p - eps * n)


@pytest.mark.parametrize("name", sorted(ALL))
def test_counter_clockwise_and_area(name):
    shape = ALL[name]
    area = shoelace(shape.outline(20000))
    # The inscribed polygon misses ~ kappa^2 ds^2 / 12 of the area per unit length: with 20000 vertices the
    # relative deficit is < 1e-7 for all shapes (measured <= 2.4e-8); the sign proves counter-clockwise order.
    assert area > 0
    assert area == pytest.approx(shape.area, rel=1e-7)
    assert shape.characteristic_length == pytest.approx(math.sqrt(shape.area / math.pi), rel=1e-15)


@pytest.mark.parametrize("n", [12, 400, 5000])
def test_circle_and_ellipse_area_from_shoelace(n):
    """Exactly: an inscribed regular n-gon has area (n/2) r^2 sin(2 pi/n); the ellipse is its affine image."""
    r = 0.04
    polygon_factor = n / 2 * math.sin(TWO_PI / n) / math.pi  # -> 1 as n -> inf (deficit ~ (2 pi/n)^2 / 6)
    assert shoelace(Circle(radius=r).outline(n)) == pytest.approx(math.pi * r**2 * polygon_factor, rel=1e-12)
    assert shoelace(Ellipse(semi_axes=(A, B)).outline(n)) == pytest.approx(math.pi * A * B * polygon_factor,
                                                                          rel=1e-12)
    assert abs(polygon_factor - 1.0) <= (TWO_PI / n) ** 2 / 6
    assert Circle(radius=r).area == math.pi * r**2
    assert Ellipse(semi_axes=(A, B)).area == math.pi * A * B


# ----------------------------------------------------------------------------------------------------------
# periodicity and continuity


@settings(max_examples=120, deadline=None)
@given(name=st.sampled_from(sorted(ALL)), t=locations)
def test_closed_curves_are_periodic(name, t):
    shape = ALL[name]
    period = shape.period
    length = shape.characteristic_length
    # adding one period to t rounds it by ~1 ulp of 4 pi (2e-15); the point moves by ~|p'| * 2e-15
    np.testing.assert_allclose(shape.point(t + period), shape.point(t), rtol=0, atol=1e-12 * length)
    np.testing.assert_allclose(shape.point(t - 2 * period), shape.point(t), rtol=0, atol=1e-12 * length)
    assert shape.normal_angle(t + period) - shape.normal_angle(t) == pytest.approx(TWO_PI, abs=1e-12)
    near_joint = shape.is_piecewise and min(
        abs(shape.wrap(t) - lo) for lo, _, _ in shape.pieces + [(period, 0, "")]) < 1e-9
    if not near_joint:  # the curvature of a RoundedRectangle jumps at joints
        kappa = shape.curvature(t)
        assert shape.curvature(t + period) == pytest.approx(kappa, rel=1e-9, abs=1e-9 / length)


@pytest.mark.parametrize("name", sorted(ALL))
def test_normal_angle_is_continuous(name):
    shape = ALL[name]
    t = np.linspace(-shape.period, 2 * shape.period, 30001)
    angle = shape.normal_angle(t)
    if name == "bean":
        assert np.diff(angle).min() < 0  # the normal turns back in the concave waist
    else:
        assert np.all(np.diff(angle) > -1e-12)  # convex: the normal angle increases monotonically
    assert np.abs(np.diff(angle)).max() < 0.05  # no 2 pi jump anywhere
    assert angle[-1] - angle[0] == pytest.approx(3 * TWO_PI, abs=1e-12)


def test_normal_angle_rate_is_curvature_times_speed():
    t = np.linspace(0, TWO_PI, 20001)
    ds = np.hypot(*BEAN.tangent(t))
    # d(angle)/dt = kappa |p'|; compare with the FD derivative of normal_angle (step 3e-4 rad, error ~1e-7)
    rate = np.gradient(BEAN.normal_angle(t), t)
    np.testing.assert_allclose(rate[1:-1], (BEAN.curvature(t) * ds)[1:-1], rtol=0, atol=1e-5)


# ----------------------------------------------------------------------------------------------------------
# numpy (float and array) and CasADi agree


@pytest.mark.parametrize("symbol", ["SX", "MX"])
@pytest.mark.parametrize("name", sorted(ALL))
def test_numpy_and_casadi_agree(name, symbol):
    shape = ALL[name]
    t = np.concatenate([SPECIAL_T, np.linspace(-3.0, 9.0, 41) * shape.period / TWO_PI])
    point, tangent, angle, kappa, *_ = casadi_eval(name, t, symbol)
    length = shape.characteristic_length
    # numpy arrays vs the SX/MX expression evaluated through a ca.Function: same formulas, so agreement is at
    # round-off (measured <= 3e-15 relative); tolerance 1e-12.
    np.testing.assert_allclose(point, shape.point(t), rtol=0, atol=1e-12 * length)
    np.testing.assert_allclose(tangent, shape.tangent(t), rtol=0, atol=1e-12 * np.abs(shape.tangent(t)).max())
    np.testing.assert_allclose(angle.ravel(), shape.normal_angle(t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(kappa.ravel(), shape.curvature(t), rtol=1e-12, atol=1e-12 / length)
    for i, ti in enumerate(t):  # float evaluation
        ti = float(ti)
        np.testing.assert_allclose(shape.point(ti), point[:, i], rtol=0, atol=1e-12 * length)
        assert shape.normal_angle(ti) == pytest.approx(angle[0, i], abs=1e-12)
        assert shape.curvature(ti) == pytest.approx(kappa[0, i], rel=1e-12, abs=1e-12 / length)


@pytest.mark.parametrize("name", sorted(ALL))
def test_return_conventions(name):
    shape = ALL[name]
    p = shape.point(0.3)
    assert isinstance(p, np.ndarray) and p.shape == (2,)
    assert isinstance(shape.normal_angle(0.3), float) and isinstance(shape.curvature(0.3), float)
    t = np.linspace(0.0, 1.0, 7)
    for value in (shape.point(t), shape.tangent(t), shape.normal(t)):
        assert isinstance(value, np.ndarray) and value.shape == (2, 7)
    for value in (shape.normal_angle(t), shape.curvature(t)):
        assert isinstance(value, np.ndarray) and value.shape == (7,)
    assert shape.point([0.1, 0.2]).shape == (2, 2)
    ts = ca.SX.sym("t")
    for value in (shape.point(ts), shape.tangent(ts), shape.normal(ts)):
        assert isinstance(value, ca.SX) and value.shape == (2, 1)
    for value in (shape.normal_angle(ts), shape.curvature(ts)):
        assert isinstance(value, ca.SX) and value.shape == (1, 1)
    assert isinstance(shape.point(ca.MX.sym("t")), ca.MX)
    assert isinstance(shape.point(ca.DM(0.3)), ca.DM)
    assert shape.outline(50).shape == (2, 50)
    g = shape.geometry(0.3)
    assert isinstance(g, LocalGeometry)
    position, angle, kappa = shape.contact_frame(0.3)
    np.testing.assert_array_equal(position, p)
    assert angle == shape.normal_angle(0.3) + math.pi and kappa == shape.curvature(0.3)
    position, angle, kappa = shape.contact_frame(ts)
    assert position.shape == (2, 1) and isinstance(angle, ca.SX) and isinstance(kappa, ca.SX)


@pytest.mark.parametrize("name", sorted(ALL))
def test_casadi_derivatives_are_exact_and_finite(name):
    """The NLP differentiates twice through point / normal angle / curvature: check them and their limits."""
    shape = ALL[name]
    if shape.is_piecewise:  # evaluate inside pieces (joints excluded)
        t = np.array([lo + f * (hi - lo) for lo, hi, _ in shape.pieces for f in (0.2, 0.5, 0.8)])
    else:
        t = np.array(SPECIAL_T + list(np.linspace(0.1, 6.2, 23)))
    _, tangent, _, kappa, dkappa, ddkappa, ddpoint, ddangle, jac_point = casadi_eval(name, t)
    for value in (dkappa, ddkappa, ddpoint, ddangle):
        assert np.all(np.isfinite(value))
    length = shape.characteristic_length
    # AD of the point reproduces the hand-written tangent (round-off only)
    np.testing.assert_allclose(jac_point, tangent, rtol=0, atol=1e-12 * np.abs(tangent).max())
    # AD derivatives of the curvature vs Richardson-extrapolated central differences of the numpy curvature
    # and of the AD first derivative (h = 1e-3 rad, or 1e-3 r m on the rectangle's arcs): truncation O(h^4),
    # round-off ~ eps kappa / h; measured <= 2e-9 relative (superellipse n = 8). Tolerance 1e-7 relative.
    h = 1e-3 * (RR.corner_radius if shape.is_piecewise else 1.0)

    def richardson(f):
        def central(step):
            return (f(t + step) - f(t - step)) / (2 * step)
        return (4 * central(h / 2) - central(h)) / 3

    fd1 = richardson(shape.curvature)
    fd2 = richardson(lambda tt: casadi_eval(name, tt)[4].ravel())
    scale1 = np.abs(dkappa).max() + 1.0 / length**2
    scale2 = np.abs(ddkappa).max() + 1.0 / length**3
    np.testing.assert_allclose(dkappa.ravel(), fd1, rtol=0, atol=1e-7 * scale1)
    np.testing.assert_allclose(ddkappa.ravel(), fd2, rtol=0, atol=1e-7 * scale2)


# ----------------------------------------------------------------------------------------------------------
# closed forms


def test_circle_curvature_is_exactly_inverse_radius():
    r = 0.037
    circle = Circle(radius=r)
    assert circle.curvature(1.234) == 1.0 / r
    assert np.all(circle.curvature(np.linspace(-7, 7, 11)) == 1.0 / r)
    t = ca.SX.sym("t")
    assert float(ca.Function("k", [t], [circle.curvature(t)])(0.7)) == 1.0 / r
    assert circle.normal_angle(0.8) == 0.8  # the outward normal of a circle is radial
    assert circle.characteristic_length == pytest.approx(r, rel=1e-15)
    np.testing.assert_allclose(circle.point(math.pi / 2), [0.0, r], rtol=0, atol=1e-17)


def test_ellipse_curvature_by_hand():
    """x' = -a sin t, y' = b cos t, x'' = -a cos t, y'' = -b sin t, so x'y'' - y'x'' = ab and
    kappa = ab / (a^2 sin^2 t + b^2 cos^2 t)^(3/2): a / b^2 at t = 0 (end of the long axis), b / a^2 at
    t = pi/2."""
    a, b = 0.06, 0.02
    ellipse = Ellipse(semi_axes=(a, b))
    assert ellipse.curvature(0.0) == pytest.approx(a / b**2, rel=1e-15)
    assert ellipse.curvature(math.pi / 2) == pytest.approx(b / a**2, rel=1e-15)
    t = np.linspace(-4, 4, 17)
    exact = a * b / (a**2 * np.sin(t) ** 2 + b**2 * np.cos(t) ** 2) ** 1.5
    np.testing.assert_allclose(ellipse.curvature(t), exact, rtol=1e-14)
    np.testing.assert_allclose(ellipse.normal_angle(0.0), 0.0, atol=1e-16)
    assert ellipse.normal_angle(math.pi / 2) == pytest.approx(math.pi / 2, abs=1e-15)
    assert ellipse.characteristic_length == pytest.approx(math.sqrt(a * b), rel=1e-15)


@settings(max_examples=60, deadline=None)
@given(n=st.sampled_from([2, 4, 6, 10, 20]), t=locations,
       a=st.floats(0.01, 0.1), b=st.floats(0.01, 0.1))
def test_superellipse_lies_on_its_implicit_curve(n, t, a, b):
    shape = Superellipse(semi_axes=(a, b), exponent=n)
    x, y = shape.point(t)
    assert abs(x / a) ** n + abs(y / b) ** n == pytest.approx(1.0, abs=1e-13)
    if n == 2:
        ellipse = Ellipse(semi_axes=(a, b))
        np.testing.assert_allclose(shape.point(t), ellipse.point(t), rtol=0, atol=1e-16)
        assert shape.curvature(t) == pytest.approx(ellipse.curvature(t), rel=1e-14)


def test_superellipse_approaches_its_bounding_box():
    shape = Superellipse(semi_axes=(0.05, 0.03), exponent=20)
    assert shape.area == pytest.approx(4 * 0.05 * 0.03, rel=0.06)
    assert shape.curvature(0.0) == pytest.approx(0.0, abs=1e-9)  # flat sides: kappa ~ |y|^(n-2)
    assert shape.curvature(np.linspace(0, TWO_PI, 2001)).min() > -1e-9  # convex


# ----------------------------------------------------------------------------------------------------------
# fitted curves


def test_fitted_ellipse_reproduces_curvature():
    curve = ELLIPSE_FIT
    # orthogonal-distance fit of 60 exact points: measured RMS 6e-13 m (the parameter correction stalls there)
    assert curve.harmonics == 10 and curve.fit_rms < 1e-11
    t = np.linspace(0.0, TWO_PI, 3000, endpoint=False)
    c, s = math.cos(ROT), math.sin(ROT)
    q = np.array([[c, s], [-s, c]]) @ (curve.point(t) - SHIFT[:, None])  # back to the ellipse's own frame
    assert np.max(np.abs(np.hypot(q[0] / A, q[1] / B) - 1.0)) < 1e-9  # measured 5e-11 (also between points)
    e = np.arctan2(q[1] / B, q[0] / A)  # eccentric anomaly of the fitted point
    exact = A * B / (A**2 * np.sin(e) ** 2 + B**2 * np.cos(e) ** 2) ** 1.5
    # Stated tolerance: curvature within 1e-7 of the maximum curvature (measured 6e-9 for 60 jittered,
    # rotated, shifted points and 10 harmonics; curvature is a second derivative, so it amplifies the fit
    # residual by ~K^2). The outward normal direction agrees to 1e-8 rad (measured 7e-10).
    assert np.max(np.abs(curve.curvature(t) - exact)) < 1e-7 * exact.max()
    normal = np.arctan2(A * np.sin(e), B * np.cos(e)) + ROT
    assert np.max(np.abs(np.angle(np.exp(1j * (curve.normal_angle(t) - normal))))) < 1e-8
    assert curve.area == pytest.approx(math.pi * A * B, rel=1e-10)  # measured 3e-13


def test_evenly_sampled_ellipse_is_fitted_exactly():
    """Chord lengths of the affinely normalized polygon are the exact angles: the series is the ellipse."""
    e = np.linspace(0.0, TWO_PI, 30, endpoint=False)
    curve = curve_through_points(np.stack([A * np.cos(e), B * np.sin(e)], axis=1), n_harmonics=4)
    t = np.linspace(0, TWO_PI, 50)
    np.testing.assert_allclose(curve.curvature(t), Ellipse(semi_axes=(A, B)).curvature(t), rtol=1e-12)


def test_fitted_bean_is_non_convex_and_accurate():
    t = np.linspace(0.0, TWO_PI, 4000, endpoint=False)
    kappa = BEAN.curvature(t)
    # exact curvature of the polar curve r(theta): (r^2 + 2 r'^2 - r r'') / (r^2 + r'^2)^(3/2)
    p = BEAN.point(t)
    theta = np.arctan2(p[1], p[0])
    r = bean_radius(theta)
    r1, r2 = -0.04 * 0.6 * np.sin(2 * theta), -0.04 * 1.2 * np.cos(2 * theta)
    exact = (r * r + 2 * r1 * r1 - r * r2) / (r * r + r1 * r1) ** 1.5
    assert kappa.min() < -20.0  # concave waist: exact minimum -25.4 1/m at theta = pi/2
    # 40 points, 6 harmonics: measured 2e-6 relative to max |kappa|; stated tolerance 1e-5
    assert np.max(np.abs(kappa - exact)) < 1e-5 * np.abs(exact).max()
    assert np.max(np.abs(np.hypot(*p) - r)) < 1e-8
    t_waist = t[np.argmin(kappa)]
    position, angle, kappa_o = BEAN.contact_frame(t_waist)
    assert kappa_o < 0 and abs(position[0]) < 1e-3  # at the waist, on the y axis
    assert math.cos(angle - math.pi / 2) ** 2 > 0.999  # L_f points into the object (along -y or +y)
    assert BEAN.area == pytest.approx(math.pi * 0.04**2 * (1 + 0.3**2 / 2), rel=1e-7)


@st.composite
def star_shaped_points(draw):
    """(points (N, 2) in m, noise in m) of a random smooth star-shaped outline, unevenly sampled."""
    n = draw(st.integers(10, 80))
    r0 = draw(st.floats(0.01, 0.1))
    amplitudes = [draw(st.floats(-0.12, 0.12)) for _ in range(3)]
    phases = [draw(st.floats(0.0, TWO_PI)) for _ in range(3)]
    stretch, rotation = draw(st.floats(0.4, 1.0)), draw(st.floats(0.0, math.pi))
    seed = draw(st.integers(0, 2**31))
    noise = draw(st.sampled_from([0.0, 1e-4])) * r0
    rng = np.random.default_rng(seed)
    theta = np.linspace(0.0, TWO_PI, n, endpoint=False) + rng.uniform(-0.3, 0.3, n) * TWO_PI / n
    r = r0 * (1 + sum(a * np.cos((j + 2) * theta + f) for j, (a, f) in enumerate(zip(amplitudes, phases,
                                                                                      strict=True))))
    xy = np.stack([r * np.cos(theta), stretch * r * np.sin(theta)], axis=1)
    c, s = math.cos(rotation), math.sin(rotation)
    return xy @ np.array([[c, -s], [s, c]]).T + rng.normal(0.0, 1.0, xy.shape) * noise, noise


@settings(max_examples=25, deadline=None)
@given(data=star_shaped_points())
def test_fitted_random_outlines_are_valid_smooth_curves(data):
    points, noise = data
    curve = curve_through_points(points)
    length = curve.characteristic_length
    if len(points) >= 36:  # >= 6 default harmonics resolve the outline (harmonics <= 5 in x, y)
        assert curve.fit_rms <= 3 * noise + 2e-3 * length
    assert shoelace(curve.outline(4000)) == pytest.approx(curve.area, rel=1e-6)
    t = np.linspace(0.0, TWO_PI, 7, endpoint=False) + 0.1
    kappa = curve.curvature(t)
    # Richardson FD with h = 1e-3 rad (K <= 13 harmonics: truncation ~(K h)^4 ~ 3e-8); measured < 1e-8
    err = np.abs(richardson_curvature(curve, t, 1e-3) - kappa) / curvature_scale(curve, kappa)
    assert np.all(err < 1e-6)
    angle = curve.normal_angle(np.linspace(0.0, TWO_PI, 4001))
    assert np.abs(np.diff(angle)).max() < 0.1 and angle[-1] - angle[0] == pytest.approx(TWO_PI, abs=1e-9)
    speed = np.hypot(*curve.tangent(np.linspace(0.0, TWO_PI, 1000)))
    assert speed.min() > 0.1 * speed.mean()  # regular parameterization, no cusp


def test_clockwise_and_closed_input_is_normalized():
    pts = bean_samples(40)
    reversed_closed = np.concatenate([pts[:1], pts[:0:-1], pts[:1]])  # clockwise, first point repeated
    curve = curve_through_points(reversed_closed, n_harmonics=6)
    assert curve.area > 0
    t = np.linspace(0, TWO_PI, 200)
    np.testing.assert_allclose(curve.outline(200), BEAN.outline(200), rtol=0, atol=1e-8)
    np.testing.assert_allclose(curve.curvature(t), BEAN.curvature(t), rtol=0, atol=1e-4)
    np.testing.assert_allclose(curve.point(0.0), pts[0], atol=1e-8)


# ----------------------------------------------------------------------------------------------------------
# rounded rectangle pieces


def test_rounded_rectangle_pieces():
    w, h, r = 0.05, 0.03, 0.01
    pieces = RR.pieces
    assert [kind for _, _, kind in pieces] == ["line", "arc"] * 4
    assert pieces[0][0] == 0.0 and pieces[-1][1] == RR.period
    assert RR.period == pytest.approx(4 * (w + h) - 8 * r + TWO_PI * r, rel=1e-15)
    for (_, hi, _), (lo, _, _) in zip(pieces[:-1], pieces[1:], strict=True):
        assert hi == lo
    np.testing.assert_allclose(RR.point(0.0), [w, -(h - r)], atol=1e-17)
    for index, (lo, hi, kind) in enumerate(pieces):
        mid = 0.5 * (lo + hi)
        assert RR.piece_index(mid) == index and RR.piece_bounds(mid) == (lo, hi)
        assert RR.piece_bounds(mid + 3 * RR.period) == (lo, hi)  # numeric t is wrapped into [0, perimeter)
        ts = np.linspace(lo, hi, 9)[:-1]
        expected = 0.0 if kind == "line" else 1 / r
        assert np.all(RR.curvature(ts) == expected)
        g = RR.piece_expression(index, np.linspace(lo, hi, 9))  # closed range, no if_else
        np.testing.assert_allclose(g.point[:, :-1], RR.point(ts), rtol=0, atol=1e-16)
        np.testing.assert_allclose(g.normal_angle[:-1], RR.normal_angle(ts), rtol=0, atol=1e-15)
        # at the joints point, tangent and normal angle are continuous; the curvature jumps
        g_next = RR.piece_expression((index + 1) % len(pieces), pieces[(index + 1) % len(pieces)][0])
        np.testing.assert_allclose(g.point[:, -1], g_next.point, rtol=0, atol=1e-16)
        np.testing.assert_allclose(g.tangent[:, -1], g_next.tangent, rtol=0, atol=1e-14)
        assert math.cos(g.normal_angle[-1] - g_next.normal_angle) == pytest.approx(1.0, abs=1e-15)
        assert g.curvature[-1] != g_next.curvature
    assert RR.area == pytest.approx(4 * w * h - (4 - math.pi) * r**2)
    assert RR.is_piecewise and not Circle(radius=1.0).is_piecewise
    assert Circle(radius=1.0).piece_bounds(2.0) == (-math.inf, math.inf)
    assert Circle(radius=1.0).pieces == [(0.0, TWO_PI, "smooth")]


def test_rounded_rectangle_piece_expression_for_the_optimizer():
    t = ca.SX.sym("t")
    index = 3  # top-left arc
    lo, hi, kind = RR.pieces[index]
    g = RR.piece_expression(index, t)
    assert kind == "arc" and g.point.shape == (2, 1)
    outputs = [g.point, g.curvature, ca.hessian(g.curvature, t)[0], ca.jacobian(g.normal_angle, t)]
    point, kappa, hess, rate = (np.array(v) for v in ca.Function("f", [t], outputs)(0.5 * (lo + hi)))
    np.testing.assert_allclose(point.ravel(), RR.point(0.5 * (lo + hi)), atol=1e-17)
    assert kappa.item() == 1.0 / RR.corner_radius and hess.item() == 0.0
    assert rate.item() == pytest.approx(1.0 / RR.corner_radius, rel=1e-15)  # d(angle)/ds = kappa on an arc
    with pytest.raises(ShapeError, match="t"):
        RR.piece_expression(index, hi + 1e-6)
    with pytest.raises(ShapeError, match="t"):
        RR.piece_expression(index, np.array([lo, lo - 1e-6]))
    with pytest.raises(ShapeError, match="index"):
        RR.piece_expression(len(RR.pieces), t)
    with pytest.raises(ShapeError, match="index"):
        Circle(radius=1.0).piece_expression(1, t)


def test_rounded_rectangle_degenerate_corners():
    only_arcs = RoundedRectangle(half_size=(0.02, 0.02), corner_radius=0.02)  # a circle made of 4 arcs
    assert [kind for _, _, kind in only_arcs.pieces] == ["arc"] * 4
    t = np.linspace(0, only_arcs.period, 50)
    np.testing.assert_allclose(np.hypot(*only_arcs.point(t)), 0.02, rtol=1e-15)
    assert only_arcs.area == pytest.approx(math.pi * 0.02**2, rel=1e-15)
    stadium = RoundedRectangle(half_size=(0.05, 0.02), corner_radius=0.02)  # vertical sides have length 0
    assert [kind for _, _, kind in stadium.pieces] == ["arc", "line", "arc", "arc", "line", "arc"]


# ----------------------------------------------------------------------------------------------------------
# validation


FIGURE_EIGHT = [[math.cos(a), 0.5 * math.sin(2 * a)] for a in np.linspace(0, TWO_PI, 40, endpoint=False)]

INVALID = [
    (lambda: Circle(radius=0.0), "radius"),
    (lambda: Circle(radius=-0.01), "radius"),
    (lambda: Circle(radius=float("nan")), "radius"),
    (lambda: Circle(radius=float("inf")), "radius"),
    (lambda: Circle(radius="0.1"), "radius"),
    (lambda: Circle(radius=True), "radius"),
    (lambda: Ellipse(semi_axes=(0.05, 0.0)), "semi_axes"),
    (lambda: Ellipse(semi_axes=(0.05,)), "semi_axes"),
    (lambda: Ellipse(semi_axes=(0.05, float("nan"))), "semi_axes"),
    (lambda: Ellipse(semi_axes=0.05), "semi_axes"),
    (lambda: Superellipse(semi_axes=(0.05, -0.03), exponent=4), "semi_axes"),
    (lambda: Superellipse(semi_axes=(0.05, 0.03), exponent=1.5), "exponent"),
    (lambda: Superellipse(semi_axes=(0.05, 0.03), exponent=3), "exponent"),
    (lambda: Superellipse(semi_axes=(0.05, 0.03), exponent=float("inf")), "exponent"),
    (lambda: Superellipse(semi_axes=(0.05, 0.03), exponent=102), "exponent"),
    (lambda: RoundedRectangle(half_size=(0.05, -0.03), corner_radius=0.01), "half_size"),
    (lambda: RoundedRectangle(half_size=(0.05, 0.03), corner_radius=0.031), "corner_radius"),
    (lambda: RoundedRectangle(half_size=(0.05, 0.03), corner_radius=0.0), "corner_radius"),
    (lambda: RoundedRectangle(half_size=(0.05, 0.03), corner_radius=float("nan")), "corner_radius"),
    (lambda: curve_through_points([[0, 0], [1, 0], [1, 1], [0, 1]]), "points"),
    (lambda: curve_through_points([[0, 0], [1, 0], [1, 1], [0, 1], [0, 1], [0, 0]]), "points"),  # duplicates
    (lambda: curve_through_points([[0, 0], [1, 0], [1, 1], [0, 1], [float("nan"), 0.5]]), "points"),
    (lambda: curve_through_points([0.0, 1.0, 2.0, 3.0, 4.0]), "points"),
    (lambda: curve_through_points(FIGURE_EIGHT), "points"),
    (lambda: curve_through_points(bean_samples(40), n_harmonics=20), "harmonics"),
    (lambda: curve_through_points(bean_samples(40), n_harmonics=0), "harmonics"),
    (lambda: curve_through_points(bean_samples(40), n_harmonics=2.5), "harmonics"),
    (lambda: Circle(radius=0.1).point(float("nan")), "t"),
    (lambda: Circle(radius=0.1).curvature(np.array([0.0, np.inf])), "t"),
    (lambda: Circle(radius=0.1).point(ca.SX.sym("t", 2)), "t"),
    (lambda: Circle(radius=0.1).point("0.3"), "t"),
    (lambda: Circle(radius=0.1).outline(2), "n"),
    (lambda: hemispherical_tip(0.0), "radius"),
    (lambda: concave_tip(-0.01), "radius"),
    (lambda: hemispherical_tip(float("nan")), "radius"),
]


@pytest.mark.parametrize(("make", "field"), INVALID)
def test_invalid_input_raises_shape_error(make, field):
    with pytest.raises(ShapeError, match=field) as info:
        make()
    assert info.value.field == field
    assert isinstance(info.value, ValueError)


def test_self_intersection_message():
    with pytest.raises(ShapeError, match="self-intersecting"):
        curve_through_points(FIGURE_EIGHT)


# ----------------------------------------------------------------------------------------------------------
# problem files and fingertips


@pytest.mark.parametrize("name", sorted(ALL))
def test_dict_round_trip(name):
    shape = ALL[name]
    d = json.loads(json.dumps(shape.to_dict()))
    again = shape_from_dict(d)
    assert again == shape and type(again) is type(shape)
    np.testing.assert_allclose(again.outline(64), shape.outline(64), rtol=0, atol=1e-15)


def test_shape_from_dict_examples_and_errors():
    assert shape_from_dict({"shape": "circle", "radius": 0.03}) == Circle(radius=0.03)
    assert shape_from_dict({"shape": "ellipse", "semi_axes": [0.05, 0.03]}) == Ellipse(semi_axes=(0.05, 0.03))
    superellipse = shape_from_dict({"shape": "superellipse", "semi_axes": [0.05, 0.03], "exponent": 4.0})
    assert superellipse.exponent == 4 and isinstance(superellipse.exponent, int)
    curve = shape_from_dict({"shape": "curve", "points": bean_samples(40).tolist()})
    assert isinstance(curve, FourierCurve) and curve.harmonics == 6
    with pytest.raises(ShapeError, match="colour"):
        shape_from_dict({"shape": "circle", "radius": 0.03, "colour": "red"})
    with pytest.raises(ShapeError, match="radius"):
        shape_from_dict({"shape": "circle"})
    with pytest.raises(ShapeError, match="corner_radius"):
        shape_from_dict({"shape": "rounded_rectangle", "half_size": [0.05, 0.03]})
    with pytest.raises(ShapeError, match="shape"):
        shape_from_dict({"shape": "triangle"})
    with pytest.raises(ShapeError, match="shape"):
        shape_from_dict({"radius": 0.03})
    with pytest.raises(ShapeError, match="shape"):
        shape_from_dict([("shape", "circle")])


@pytest.mark.parametrize("name", ["circle", "ellipse", "superellipse4"])
def test_symbolic_sizes(name):
    """The optimizer copies Circle/Ellipse/Superellipse with CasADi symbols as sizes (validation bypassed)."""
    shape = ALL[name]
    size_field = "radius" if name == "circle" else "semi_axes"
    proxy = object.__new__(type(shape))
    for f in dataclasses.fields(shape):
        object.__setattr__(proxy, f.name, getattr(shape, f.name))
    sizes = [ca.SX.sym(f"s{i}") for i in range(1 if name == "circle" else 2)]
    object.__setattr__(proxy, size_field, sizes[0] if name == "circle" else tuple(sizes))
    t = ca.SX.sym("t")
    position, angle, kappa = proxy.contact_frame(t)
    outputs = [position, angle, kappa, ca.hessian(kappa, t)[0], proxy.characteristic_length]
    f = ca.Function("f", [t, *sizes], outputs)
    values = [shape.radius] if name == "circle" else list(shape.semi_axes)
    for ti in SPECIAL_T:
        out = [np.array(v) for v in f(ti, *values)]
        ref = shape.contact_frame(ti)
        np.testing.assert_allclose(out[0].ravel(), ref[0], rtol=0, atol=1e-15)
        assert out[1].item() == pytest.approx(ref[1], abs=1e-14)
        assert out[2].item() == pytest.approx(ref[2], rel=1e-13)
        assert np.isfinite(out[3].item())
        assert out[4].item() == pytest.approx(shape.characteristic_length, rel=1e-14)


def test_shape_keys_table():
    for name, shape in ALL.items():
        d = shape.to_dict()
        required, optional = SHAPE_KEYS[d["shape"]]
        assert set(d) - {"shape"} <= set(required) | set(optional), name
        assert set(required) <= set(d), name


def test_fingertips():
    assert hemispherical_tip(0.01) == pytest.approx(100.0)
    assert flat_tip() == 0.0
    assert concave_tip(0.02) == pytest.approx(-50.0)
    assert Fingertip.hemispherical_tip(0.01) == hemispherical_tip(0.01)
    assert Fingertip.concave_tip(0.02) == concave_tip(0.02) and Fingertip.flat_tip() == 0.0


def test_shapes_are_frozen_and_hashable():
    circle = Circle(radius=0.04)
    with pytest.raises(AttributeError):
        circle.radius = 0.05  # type: ignore[misc]
    assert len({circle, Circle(radius=0.04), RR, BEAN}) == 3
    assert Ellipse(semi_axes=[0.05, 0.03]).semi_axes == (0.05, 0.03)


# ----------------------------------------------------------------------------------------------------------
# figure


def test_shapes_figure(tmp_path):
    figure = tmp_path / "figures" / "shapes.png"  # the suite writes only into temporary directories
    shapes = {
        "Circle(radius=0.04)": SMOOTH["circle"],
        "Ellipse(semi_axes=(0.05, 0.03))": SMOOTH["ellipse"],
        "Superellipse((0.05, 0.03), n=4)": SMOOTH["superellipse4"],
        "RoundedRectangle((0.05, 0.03), r=0.01)": RR,
        "curve through 60 ellipse points": ELLIPSE_FIT,
        "curve through 40 bean points (concave)": BEAN,
    }
    path = plot_shapes(shapes, figure)
    assert path == figure and figure.stat().st_size > 20_000
    image = matplotlib.image.imread(figure)
    assert image.ndim == 3 and image.shape[0] > 500 and image.shape[1] > 1000
