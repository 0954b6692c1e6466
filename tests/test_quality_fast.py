"""The fast path of the wrench-space quality (no qhull, up to FAST_MAX_WRENCHES primitive wrenches) against the
qhull path (the reference) over random and degenerate planar grasps, and against hand-derived cases."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from graspopt import Contact, grasp_quality, load_problem, quality
from graspopt.quality import _TAIL, FAST_MAX_WRENCHES, _qhull_quality, primitive_wrenches

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
R = 0.05  # disk radius (m)
SHAPES = [s for s in (load_problem(p).shape for p in sorted((ROOT / "problems").glob("*.toml"))) if s is not None]
FAMILIES = ("shape", "parallel", "one_point", "through_origin", "duplicates", "regular", "random")


def contact(position, angle, mode="rolling"):
    return Contact(position=tuple(float(v) for v in position), angle=float(angle), object_curvature=0.0,
                   finger_curvature=100.0, stiffness=(100.0, 100.0), force=(-1.0, 0.0), mode=mode)


def on_disk(angles, mode="rolling", radius=R):
    """Fingers at polar angles ``angles`` on a disk, pushing towards its centre (angle = polar angle + pi)."""
    return [contact((radius * math.cos(a), radius * math.sin(a)), a + math.pi, mode) for a in angles]


def placements(rng, family, n):
    """n (position, angle) pairs of one family; most families are degenerate on purpose."""
    if family == "shape":  # on a catalog object, pushing along its inward normal
        shape = SHAPES[rng.integers(len(SHAPES))]
        return [(shape.point(t), float(shape.normal_angle(t)) + math.pi) for t in rng.uniform(0, shape.period, n)]
    if family == "parallel":  # every normal along one line direction (either sense)
        a = rng.uniform(-3, 3)
        return [(rng.normal(0, 0.05, 2), a + math.pi * rng.integers(2)) for _ in range(n)]
    if family == "one_point":  # all contacts at one point: the wrenches span a plane through the origin
        p = rng.normal(0, 0.05, 2)
        return [(p, rng.uniform(-4, 4)) for _ in range(n)]
    if family == "through_origin":  # every normal passes through the origin (no moment without friction)
        out = []
        for a, r in zip(rng.uniform(-4, 4, n), rng.uniform(0.01, 0.1, n), strict=True):
            out.append(((r * math.cos(a), r * math.sin(a)), a + math.pi))
        return out
    if family == "duplicates":  # repeated contacts (coincident wrenches)
        base = [(rng.normal(0, 0.05, 2), rng.uniform(-4, 4)) for _ in range(max(1, n // 2))]
        return [base[rng.integers(len(base))] for _ in range(n)]
    if family == "regular":  # fingers at regular polar angles, towards the centre or all turned alike
        a0, r, tilt = rng.uniform(0, 6), rng.uniform(0.01, 0.1), float(rng.choice([0.0, 0.3]))
        return [((r * math.cos(a0 + 2 * math.pi * k / n), r * math.sin(a0 + 2 * math.pi * k / n)),
                 a0 + 2 * math.pi * k / n + math.pi + tilt) for k in range(n)]
    return [(rng.normal(0, 0.05, 2), rng.uniform(-4, 4)) for _ in range(n)]


def random_case(rng, family, n, perturbation):
    """Contacts, per-finger friction (0..1, some exactly 0, some sliding fingers) and L_c (m)."""
    places = placements(rng, family, n)
    if perturbation is not None:  # near-degenerate: the origin near the hull's boundary, almost flat sets
        places = [(np.asarray(p, float) + perturbation * rng.normal(0, 0.05, 2), a + perturbation * rng.normal())
                  for p, a in places]
    modes = ["sliding" if rng.random() < 0.3 else "rolling" for _ in range(n)]
    frictionless = rng.random() < 0.25
    mus = [0.0 if frictionless or rng.random() < 0.2 else
           float(rng.choice([rng.uniform(0.0, 1.0), 1.0, 1e-3, math.tan(math.pi / 6)])) for _ in range(n)]
    lc = float(rng.choice([R, rng.uniform(0.005, 0.2)]))
    return [contact(p, a, mode) for (p, a), mode in zip(places, modes, strict=True)], mus, lc


def _fast_quality(wrenches, owner, n):
    """The fast path on the wrenches (its rows: the wrenches, then the origin and the unit axes)."""
    return quality._fast_quality(np.vstack([wrenches, _TAIL]), owner, n)


def assert_same(fast, ref):
    """Same rank and verdicts; Q1 and Q-infinity to 1e-12 relative (1e-14 absolute near zero)."""
    assert fast[0] == ref[0]
    assert (fast[1] > 0) == (ref[1] > 0) and (fast[2] > 0) == (ref[2] > 0)
    assert fast[1] == pytest.approx(ref[1], rel=1e-12, abs=1e-14)
    assert fast[2] == pytest.approx(ref[2], rel=1e-12, abs=1e-14)


# ------------------------------------------------------------------------------------- against the qhull path


@settings(max_examples=400, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), family=st.sampled_from(FAMILIES), n=st.integers(1, 8),
       perturbation=st.none() | st.floats(-13, -4).map(lambda e: 10.0**e))
def test_the_fast_path_equals_the_qhull_path(seed, family, n, perturbation):
    contacts, mus, lc = random_case(np.random.default_rng(seed), family, n, perturbation)
    wrenches, owner = primitive_wrenches(contacts, mus, characteristic_length=lc)
    assert len(wrenches) <= FAST_MAX_WRENCHES
    ref = _qhull_quality(wrenches, owner, n)
    fast = _fast_quality(wrenches, owner, n)
    event("closure" if ref[1] > 0 else "no closure")
    if fast is None:  # within a factor 2 of a closure threshold: left to qhull (grasp_quality returns ref)
        event("left to qhull")
        fast = ref
    assert_same(fast, ref)
    q = grasp_quality(contacts, mus, characteristic_length=lc)
    assert (q.grasp_matrix_rank, q.epsilon_l1, q.epsilon_linf) == fast
    assert q.force_closure == (fast[1] > 0)


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), family=st.sampled_from(FAMILIES), n=st.integers(2, 8),
       lc=st.floats(-5, 2).map(lambda e: 10.0**e), perturbation=st.none() | st.floats(-13, -4).map(lambda e: 10.0**e))
def test_the_fast_path_equals_the_qhull_path_at_extreme_characteristic_lengths(seed, family, n, lc, perturbation):
    """L_c from 10 um to 100 m: the moments reach ~1e4 times the forces, and qhull's own rounding (about 1e-14
    times the largest component, e.g. a nearest facet plane that cuts the set by 1e-11 when the moments are
    ~700) exceeds 1e-12 relative; the paths then agree to that scale."""
    contacts, mus, _ = random_case(np.random.default_rng(seed), family, n, perturbation)
    wrenches, owner = primitive_wrenches(contacts, mus, characteristic_length=lc)
    if len(wrenches) > FAST_MAX_WRENCHES:
        wrenches, owner = wrenches[:FAST_MAX_WRENCHES], owner[:FAST_MAX_WRENCHES]
        n = owner[-1] + 1
    ref = _qhull_quality(wrenches, owner, n)
    fast = _fast_quality(wrenches, owner, n)
    if fast is None:
        event("left to qhull")
        fast = ref
    scale = float(np.abs(wrenches).max())
    assert fast[0] == ref[0]
    assert (fast[1] > 0) == (ref[1] > 0) and (fast[2] > 0) == (ref[2] > 0)
    assert fast[1] == pytest.approx(ref[1], rel=1e-12, abs=1e-13 * scale)
    assert fast[2] == pytest.approx(ref[2], rel=1e-12, abs=1e-13 * n * scale)


def test_the_fast_path_decides_almost_every_case_and_both_verdicts():
    """The property above is not vacuous: the fast path answers (not None) nearly always, in and out of closure,
    on every family, and the catalog's optima go through it."""
    rng = np.random.default_rng(7)
    answered, outcomes = 0, set()
    total = 0
    for family in FAMILIES:
        for _ in range(150):
            contacts, mus, lc = random_case(rng, family, int(rng.integers(1, 9)), None)
            wrenches, owner = primitive_wrenches(contacts, mus, characteristic_length=lc)
            fast = _fast_quality(wrenches, owner, len(contacts))
            total += 1
            if fast is not None:
                answered += 1
                outcomes.add((family, fast[1] > 0))
    assert answered >= 0.99 * total
    assert {closure for _, closure in outcomes} == {True, False}
    assert {family for family, closure in outcomes if closure} >= {"shape", "random", "regular", "duplicates"}


@pytest.mark.parametrize("seed", range(6))
def test_nine_or_more_frictional_fingers_take_the_qhull_path(seed, monkeypatch):
    rng = np.random.default_rng(seed)
    fingers = on_disk(np.sort(rng.uniform(0, 2 * math.pi, 9)))
    calls = []
    monkeypatch.setattr(quality, "_fast_quality", lambda *args: calls.append(args))
    q = grasp_quality(fingers, 0.4, characteristic_length=R)
    assert calls == []  # 18 wrenches > FAST_MAX_WRENCHES: never offered to the fast path
    wrenches, owner = primitive_wrenches(fingers, 0.4, characteristic_length=R)
    assert (q.grasp_matrix_rank, q.epsilon_l1, q.epsilon_linf) == _qhull_quality(wrenches, owner, 9)


def test_a_radius_near_the_closure_threshold_is_left_to_qhull():
    """Frictionless pinwheel on a box with offset e: the moments are +-e / L_c, so Q1 is proportional to e for
    small e. Scaled to 1.3 CLOSURE_TOLERANCE (inside the factor-2 band) the fast path declines and grasp_quality
    returns the qhull path's values."""
    w, h, lc = 0.03, 0.02, 0.03

    def pinwheel(e):
        return [contact((w, e), math.pi), contact((-w, -e), 0.0), contact((-e, -h), math.pi / 2),
                contact((e, h), -math.pi / 2)]

    q_ref = grasp_quality(pinwheel(1e-6), 0.0, characteristic_length=lc)
    assert q_ref.force_closure
    scale = 1.0  # the wrenches' largest component is a unit force component for small e
    e = 1e-6 * 1.3 * quality.CLOSURE_TOLERANCE * scale / q_ref.epsilon_l1
    fingers = pinwheel(e)
    wrenches, owner = primitive_wrenches(fingers, 0.0, characteristic_length=lc)
    assert float(np.abs(wrenches).max()) == pytest.approx(scale, rel=1e-12)
    ref = _qhull_quality(wrenches, owner, 4)
    assert ref[1] == pytest.approx(1.3 * quality.CLOSURE_TOLERANCE, rel=1e-3)  # Q1 is linear in e
    assert _fast_quality(wrenches, owner, 4) is None
    q = grasp_quality(fingers, 0.0, characteristic_length=lc)
    assert (q.grasp_matrix_rank, q.epsilon_l1, q.epsilon_linf) == ref


def test_non_finite_wrenches_are_left_to_qhull(monkeypatch):
    # L_c so small that the moments overflow: never offered to the fast path, the qhull path's answer stands
    fingers = on_disk([0.0, 2.0, 4.0])
    wrenches, owner = primitive_wrenches(fingers, 0.5, characteristic_length=1e-320)
    assert not np.isfinite(wrenches).all()
    calls = []
    monkeypatch.setattr(quality, "_fast_quality", lambda *args: calls.append(args))
    q = grasp_quality(fingers, 0.5, characteristic_length=1e-320)
    assert calls == []
    np.testing.assert_array_equal(q.wrenches, wrenches)
    # no rank to speak of (and no LAPACK call, which printed DLASCL errors on stderr): not in force closure
    assert (q.grasp_matrix_rank, q.force_closure, q.epsilon_l1, q.epsilon_linf) == (0, False, 0.0, 0.0)


@pytest.mark.parametrize("lc", [1e-320, 1e-300, 1e-200, 1e-150, 1e-120, 1e-100, 1e-50])
def test_huge_scaled_moments_give_a_verdict_silently(capfd, lc):
    """L_c far too small for the positions (0.05 m here): the scaled moments reach 1e298 or overflow. The Gram
    matrix's overflow warned (an error under this suite's warning filter), ``trace**3`` of a finite trace above
    ~5.6e102 raised OverflowError (L_c 1e-150 to 1e-100), and LAPACK printed DLASCL errors on the process's
    stderr for infinite moments. Now: a verdict (the moment column dominates every other by far more than the rank
    tolerance 1e-12: rank below 3, not in force closure), nothing printed."""
    fingers = on_disk([0.0, 2.0, 4.0])
    q = grasp_quality(fingers, 0.5, characteristic_length=lc)
    assert q.grasp_matrix_rank < 3 and not q.force_closure and q.epsilon_l1 == q.epsilon_linf == 0.0
    captured = capfd.readouterr()
    assert "DLASCL" not in captured.err and "DLASCL" not in captured.out


def supporting_plane_radius(points):
    """Signed distance of the origin to the nearest supporting plane of conv(points), enumerating every triple
    and keeping the planes with all points on one side (no qhull, no support-function minimum)."""
    best = math.inf
    scale = np.abs(points).max()
    for i, j, k in itertools.combinations(range(len(points)), 3):
        n = np.cross(points[j] - points[i], points[k] - points[i])
        length = np.linalg.norm(n)
        if length < 1e-9 * scale**2:
            continue
        side = points @ n - points[i] @ n
        if np.all(side <= 1e-12 * length * scale):
            best = min(best, points[i] @ n / length)
        elif np.all(side >= -1e-12 * length * scale):
            best = min(best, -points[i] @ n / length)
    return best


@pytest.mark.parametrize("seed", range(30))
def test_the_fast_path_equals_a_facet_enumeration(seed):
    """Independent of qhull: Q1 is the nearest supporting plane of the wrenches, Q-infinity that of every sum
    of one point of {0, w_k1, w_k2} per finger (3^n points; up to 3 fingers)."""
    rng = np.random.default_rng(1000 + seed)
    for _ in range(200):  # the first grasp in force closure
        contacts, mus, lc = random_case(rng, ("shape", "random", "regular")[seed % 3], int(rng.integers(2, 5)), None)
        wrenches, owner = primitive_wrenches(contacts, mus, characteristic_length=lc)
        fast = _fast_quality(wrenches, owner, len(contacts))
        if fast is not None and fast[1] > 0:
            break
    assert fast is not None and fast[1] > 0
    assert fast[1] == pytest.approx(supporting_plane_radius(wrenches), rel=1e-12)
    if len(contacts) <= 3:  # (4 fingers: 81 sums, too many triples for this enumeration)
        per_finger = [[np.zeros(3)] + [wrenches[j] for j in range(len(owner)) if owner[j] == k]
                      for k in range(len(contacts))]
        sums = np.array([sum(choice) for choice in itertools.product(*per_finger)])
        assert fast[2] == pytest.approx(supporting_plane_radius(sums), rel=1e-12)


# ------------------------------------------------------------------------------------------------ hand cases


def fast_of(fingers, friction, lc):
    wrenches, owner = primitive_wrenches(fingers, friction, characteristic_length=lc)
    fast = _fast_quality(wrenches, owner, len(fingers))
    assert fast is not None
    return fast


def test_two_opposed_frictionless_fingers_are_not_in_force_closure():
    # wrenches +-(1, 0, 0): rank 1, the origin on the segment between them, no interior
    assert fast_of(on_disk([0.0, math.pi]), 0.0, R) == (1, 0.0, 0.0)
    # four of them (two on each side, at the same points): still the same segment, every triple collinear
    assert fast_of(on_disk([0.0, math.pi, 0.0, math.pi]), 0.0, R) == (1, 0.0, 0.0)


def test_two_opposed_frictional_fingers_q1_and_q_infinity_by_hand():
    """Fingers at (R, 0) and (-R, 0), b = atan mu, c = cos b, s = sin b, rho = R s / L_c: the wrenches
    A+- = (-c, +-s, +-rho) and B+- = (c, +-s, -+rho).

    Q1: the tetrahedron A+ A- B+ B- has the four faces +-x/c +-y/s +-z/rho = 1, Q1 = 1/sqrt(1/c^2 + 1/s^2 + 1/rho^2).

    Q-infinity: conv{0, A+, A-} + conv{0, B+, B-} is the hull of the segment A-A+ (x = -c), the rhombus
    A+-  + B+- = (0, +-2s, 0), (0, 0, +-2 rho) (x = 0) and the segment B-B+ (x = c). Its facets: four
    quadrilaterals, e.g. through A+, A-, (0, 2s, 0), (0, 0, -2 rho): s u_y + rho u_z = 0 (A+ and A- on it),
    2 s u_y = -2 rho u_z = -c u_x = 1, so u = (-1/c, 1/(2s), -1/(2 rho)) and u . B+ = 0, u . B- = -2 <= 1;
    and four triangles, e.g. y/(2s) + z/(2 rho) = 1 through A+, (0, 2s, 0), (0, 0, 2 rho). The quadrilaterals
    are nearer: Q-infinity = 1/sqrt(1/c^2 + 1/(4 s^2) + 1/(4 rho^2)).
    """
    for mu, lc in ((0.5, 0.03), (1.0, 0.05), (0.1, 0.2)):
        b = math.atan(mu)
        c, s, rho = math.cos(b), math.sin(b), R * math.sin(b) / lc
        rank, q1, qinf = fast_of(on_disk([0.0, math.pi]), mu, lc)
        assert rank == 3
        assert q1 == pytest.approx(1 / math.sqrt(1 / c**2 + 1 / s**2 + 1 / rho**2), rel=1e-14)
        assert qinf == pytest.approx(1 / math.sqrt(1 / c**2 + 1 / (4 * s**2) + 1 / (4 * rho**2)), rel=1e-14)
        assert min(2 / math.sqrt(1 / s**2 + 1 / rho**2), 1 / c) > qinf  # the triangles, the x extent: farther


@pytest.mark.parametrize("lc_over_r", [1.0, 0.5])
def test_three_fingers_at_120_degrees_q1_by_hand(lc_over_r):
    """mu = tan 30 deg (b = 30 deg), L_c = lc_over_r * R, s = R sin b / L_c.

    A finger at polar angle a pushes along n = -(cos a, sin a) from p = -R n; its edges Rot(+-b) n have moments
    p x Rot(+-b) n = -R sin(+-b), i.e. heights -+s after dividing by L_c. The "+" edges sit at the directions
    theta_k + 30 deg, the "-" edges at theta_k - 30 deg, with theta_k 120 deg apart: six points at 60 deg spacing
    on the unit circle with alternating heights -s, +s, a triangular antiprism. Its faces: the top and bottom
    triangles (distance s) and six lateral triangles; by symmetry take the one through the top vertices at +-60
    deg and the bottom vertex at 0 deg: normal (a, 0, c) with a/2 + c s = d (top) and a - c s = d (bottom), so
    c = a / (4 s), d = 3a/4 and the distance is d / |(a, 0, c)| = (3/4) / sqrt(1 + 1/(16 s^2)). Q1 is the smaller:
    L_c = R gives s = 1/2 and Q1 = 1/2 (top/bottom; the lateral faces are at 3/(4 sqrt(5/4)) = 0.67); L_c = R/2
    gives s = 1 and Q1 = (3/4) / sqrt(17/16) = 3/sqrt(17) (lateral).
    """
    expected = 0.5 if lc_over_r == 1.0 else 3 / math.sqrt(17)
    rank, q1, qinf = fast_of(on_disk([0.3, 0.3 + 2 * math.pi / 3, 0.3 + 4 * math.pi / 3]),
                             math.tan(math.radians(30)), lc_over_r * R)
    assert rank == 3
    assert q1 == pytest.approx(expected, rel=1e-14)
    assert qinf > q1


def test_parallel_normals_are_not_in_force_closure():
    # every finger pushes along +x (friction 0.8): every wrench has f_x = cos(b) > 0, so h(-e_x) < 0
    fingers = [contact((0.0, y), 0.0) for y in (-0.03, 0.0, 0.02)]
    rank, q1, qinf = fast_of(fingers, 0.8, R)
    assert (rank, q1, qinf) == (3, 0.0, 0.0)


def test_all_contacts_at_one_point_span_a_plane_only():
    # moments (p x f) / L_c are linear in f at a common p: the wrenches lie in a plane through the origin
    fingers = [contact((0.02, -0.01), a) for a in (0.0, 2.0, 4.0)]
    assert fast_of(fingers, 0.7, R) == (2, 0.0, 0.0)


def test_the_origin_on_the_boundary_is_not_force_closure():
    """A frictional finger pushing along +x at the origin, and two frictionless fingers pushing along +y and -y
    on one line x = 0.01: every wrench has f_x >= 0, and the two f_x = 0 wrenches (0, 1, 0.01/L_c) and
    (0, -1, -0.01/L_c) are opposite, so the origin is the midpoint of a hull edge: rank 3, no closure."""
    fingers = [contact((0.0, 0.0), 0.0), contact((0.01, -0.02), math.pi / 2), contact((0.01, 0.02), -math.pi / 2)]
    assert fast_of(fingers, [0.5, 0.0, 0.0], R) == (3, 0.0, 0.0)
    # moving one frictionless finger off that line breaks the opposition: still no closure (f_x >= 0)
    fingers[2] = contact((0.015, 0.02), -math.pi / 2)
    assert fast_of(fingers, [0.5, 0.0, 0.0], R) == (3, 0.0, 0.0)


def test_the_catalog_optima_take_the_fast_path(monkeypatch):
    """The grasp_quality of every catalog problem's starting contacts is the fast path's answer."""
    import graspopt

    seen = []
    original = quality._fast_quality
    monkeypatch.setattr(quality, "_fast_quality", lambda *args: seen.append(original(*args)) or seen[-1])
    for path in sorted((ROOT / "problems").glob("*.toml")):
        report = graspopt.analyze(load_problem(path), sensitivities=False)
        if report.quality is not None:
            assert seen and seen[-1] is not None
            assert (report.quality.grasp_matrix_rank, report.quality.epsilon_l1,
                    report.quality.epsilon_linf) == seen[-1]
    assert len(seen) >= 5
