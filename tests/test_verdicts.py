"""Verdicts that do not depend on units or L_c, degenerate problems, and errors that are never swallowed.

Every expected value here is derived by hand in the test (or by a second, independent computation), never read
back from the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from graspopt import Contact, Load
from graspopt.analysis import analyze
from graspopt.conventions import DEFINITENESS_RTOL, definiteness_margin
from graspopt.mechanics import grasp_gradient_hessian, sliding_margin
from graspopt.optimize import solve
from graspopt.problem import Constraints, FingerSpec, Problem, SolverOptions, Variable

# ------------------------------------------------------------------------------------------------- grasps


def block(w=0.03, r=0.05, sx=1200.0, sy=300.0, fn=4.0, kappa_o=0.0, mode="rolling", mu=0.5):
    """Two tips of radius r on the faces x = +-w of a block (docs/conventions.md worked check), no load.

    Finger 1 at (w, 0) with L_f angle pi (R = -I), finger 2 at (-w, 0) with angle 0 (R = I), f = (-fn, 0) each:
    G = 0 and H = diag(2 s_x, 2 s_y, 2 s_y w^2 + 2 fn (r - w)) for flat faces and phi = pi (eq. (17)).
    """
    common = dict(object_curvature=kappa_o, finger_curvature=1 / r, stiffness=(sx, sy), friction=mu, mode=mode)
    return [Contact(position=(w, 0.0), angle=math.pi, force=(-fn, 0.0), **common),
            Contact(position=(-w, 0.0), angle=0.0, force=(-fn, 0.0), **common)]


def to_millimetres(c: Contact) -> Contact:
    """The same contact in (mm, N, N/mm): lengths x 1000, curvatures (1/m) / 1000, stiffness (N/m = 1e-3 N/mm)
    / 1000, forces (N) unchanged, angles unchanged."""
    return c.replace(position=(1e3 * c.position[0], 1e3 * c.position[1]), object_curvature=c.object_curvature / 1e3,
                     finger_curvature=c.finger_curvature / 1e3,
                     stiffness=(c.stiffness[0] / 1e3, c.stiffness[1] / 1e3))


def scaled(c: Contact, factor: float) -> Contact:
    """All stiffnesses and forces times ``factor`` (geometry unchanged)."""
    return c.replace(stiffness=(factor * c.stiffness[0], factor * c.stiffness[1]),
                     force=(factor * c.force[0], factor * c.force[1]))


@st.composite
def random_grasps(draw):
    """Two or three rolling or sliding contacts around the origin (not necessarily in equilibrium)."""
    n = draw(st.integers(2, 3))
    contacts = []
    for k in range(n):
        angle = 2 * math.pi * k / n + draw(st.floats(-0.4, 0.4))
        radius = draw(st.floats(0.01, 0.1))
        position = (radius * math.cos(angle), radius * math.sin(angle))
        kappa_o = draw(st.floats(0.0, 50.0))
        kappa_f = draw(st.floats(5.0, 200.0))
        mode = draw(st.sampled_from(["rolling", "sliding"]))
        fx = -draw(st.floats(0.1, 10.0))
        fy = 0.0 if mode == "sliding" else draw(st.floats(-2.0, 2.0))
        c = Contact(position=position, angle=angle + math.pi, object_curvature=kappa_o, finger_curvature=kappa_f,
                    stiffness=(draw(st.floats(10.0, 3000.0)), draw(st.floats(10.0, 3000.0))), force=(fx, fy),
                    stiffness_angle=draw(st.floats(0.0, 2 * math.pi)), mode=mode, friction=1.0)
        assume(mode == "rolling" or abs(sliding_margin(c)) > 1e-6 * max(c.stiffness))
        contacts.append(c)
    return contacts


def _pd(report) -> bool:
    return next(c.passed for c in report.checks if c.name == "positive_definite")


# --------------------------------------------------------------------------------- invariance of the verdict


def test_block_verdict_and_margin_hand_derived_for_two_characteristic_lengths():
    """H = diag(2400, 600, 2 * 300 * 0.03^2 + 2 * 4 * 0.02 = 0.7) (N/m, N/m, N m/rad): D H D has the eigenvalue
    0.7 / L_c^2 = 280 N/m at L_c = 0.05 m and 2.8 N/m at L_c = 0.5 m, the verdict is stable for both."""
    grasp = block()
    for L_c, expected in ((0.05, 0.7 / 0.05**2), (0.5, 0.7 / 0.5**2)):
        report = analyze(grasp, Load(), characteristic_length=L_c)
        assert report.stable and _pd(report)
        assert report.min_eigenvalue == pytest.approx(expected, rel=1e-12)


def test_weak_rotation_is_stable_for_every_characteristic_length():
    """A grasp whose rotational stiffness is tiny next to the translational ones: H_zz = 2 s_y w^2 + 2 fn (r - w)
    with r = w + 1e-6 m, s_y = 1e-3 N/m: H_zz = 1.8e-9 + 8e-6 N m/rad, lambda_min(D H D) / lambda_max ranges over
    four decades for L_c in [0.05, 5] m. H is diagonal, so S H S = I and the margin is 1 for every L_c."""
    grasp = block(r=0.03 + 1e-6, sy=1e-3)
    margins = []
    for L_c in (0.05, 0.5, 5.0):
        report = analyze(grasp, Load(), characteristic_length=L_c)
        assert report.stable
        expected_zz = 2 * 1e-3 * 0.03**2 + 2 * 4.0 * 1e-6
        assert report.H[2, 2] == pytest.approx(expected_zz, rel=1e-9)
        margins.append(definiteness_margin(report.H))
    assert margins == pytest.approx([1.0] * 3, rel=1e-12)


def test_block_with_flat_tips_and_800_N_per_m_is_stable():
    """Tip curvature 1e-9 1/m (r = 1e9 m): H_zz = 2 s_y w^2 + 2 fn (r - w) = 8e9 N m/rad, so with L_c = w the
    eigenvalues of D H D are 2 s_y = 800, 2 s_x = 2400 and 8e9 / 9e-4 = 8.9e12 N/m; lambda_min = 800 N/m is a
    stiff, stable grasp however large lambda_max."""
    sy, sx, fn, w = 400.0, 1200.0, 4.0, 0.03
    grasp = block(w=w, r=1e9, sx=sx, sy=sy, fn=fn)
    report = analyze(grasp, Load())
    assert report.characteristic_length == pytest.approx(w, rel=1e-15)
    assert report.min_eigenvalue == pytest.approx(2 * sy, rel=1e-10)
    assert report.eigenvalues[2] == pytest.approx((2 * sy * w**2 + 2 * fn * (1e9 - w)) / w**2, rel=1e-10)
    assert report.eigenvalues[2] / report.eigenvalues[0] > 1e10
    assert report.stable and _pd(report)


def test_block_in_millimetres_hand_derived():
    """m -> mm with N/mm: lengths x 1000, curvatures / 1000, stiffness / 1000, forces unchanged. Then
    H_xx (N/mm) = H_xx (N/m) / 1000, H_xzeta (N) unchanged, H_zetazeta (N mm/rad) = 1000 H_zetazeta (N m/rad), i.e.
    H_mm = A H A with A = diag(10^-1.5, 10^-1.5, 10^1.5); D H D with L_c in mm is (D H D in N/m) / 1000."""
    grasp = block()
    _, H = grasp_gradient_hessian(grasp)
    _, H_mm = grasp_gradient_hessian([to_millimetres(c) for c in grasp])
    a = np.array([10**-1.5, 10**-1.5, 10**1.5])
    assert np.allclose(H_mm, a[:, None] * H * a[None, :], rtol=1e-12, atol=1e-12 * np.abs(H_mm).max())
    report = analyze(grasp, Load(), characteristic_length=0.03)
    report_mm = analyze([to_millimetres(c) for c in grasp], Load(), characteristic_length=30.0)
    assert report.stable and report_mm.stable
    assert report_mm.min_eigenvalue == pytest.approx(report.min_eigenvalue / 1e3, rel=1e-12)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(grasp=random_grasps(), factor=st.sampled_from([1e-8, 1e-3, 1e3, 1e6]))
def test_definiteness_verdict_is_invariant_under_L_c_units_and_common_scale(grasp, factor):
    """The positive-definiteness check is decided on S H S, S = diag(H_ii)^-1/2, which is the same matrix for H,
    D H D (any L_c), A H A (m -> mm) and c H (stiffnesses and forces times c, H linear in (s, f))."""
    _, H = grasp_gradient_hessian(grasp)
    margin = definiteness_margin(H)
    assume(math.isfinite(margin) and abs(margin - DEFINITENESS_RTOL) > 1e-6)
    reference = _pd(analyze(grasp, Load(), characteristic_length=0.05))
    assert reference == (margin > DEFINITENESS_RTOL)
    assert _pd(analyze(grasp, Load(), characteristic_length=0.5)) == reference
    assert _pd(analyze(grasp, Load(), characteristic_length=50.0)) == reference
    mm = [to_millimetres(c) for c in grasp]
    assert _pd(analyze(mm, Load(), characteristic_length=50.0)) == reference
    big = [scaled(c, factor) for c in grasp]
    assert _pd(analyze(big, Load(), characteristic_length=0.05)) == reference
    # the margin itself is the same number (S H S is exactly the same matrix up to rounding)
    _, H_mm = grasp_gradient_hessian(mm)
    _, H_c = grasp_gradient_hessian(big)
    assert definiteness_margin(H_mm) == pytest.approx(margin, rel=1e-9, abs=1e-12)
    assert definiteness_margin(H_c) == pytest.approx(margin, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("factor", [1e-8, 1e6])
def test_whole_verdict_is_invariant_under_common_scale_and_units(factor):
    """Equilibrium (relative to the force scale), cones (relative to -f_x), sliding (sign) and definiteness
    together: a block with tangential forces carrying a load, scaled, and in millimetres, keeps every check."""
    fy = 1.0
    grasp = [c.replace(force=(c.force[0], fy if k == 0 else -fy)) for k, c in enumerate(block(mu=0.25 + 1e-7))]
    load = Load(force=(0.0, -2 * fy))  # G_e = -F balances the contacts' (0, -2 f_y, 0): see test_analysis.block
    base = analyze(grasp, load)
    assert base.stable
    outcomes = [tuple(c.passed for c in base.checks)]
    big = analyze([scaled(c, factor) for c in grasp], Load(force=(0.0, -2 * fy * factor)))
    mm = analyze([to_millimetres(c) for c in grasp], load)
    for report in (big, mm):
        outcomes.append(tuple(c.passed for c in report.checks))
        assert report.relative_residual == pytest.approx(base.relative_residual, abs=1e-15)
    assert outcomes[1:] == [outcomes[0]] * 2
    # the cone at mu = |f_y| / (-f_x) - 1e-5 fails in every unit system (relative slack 1e-6 of -f_x only)
    tight = [c.replace(friction=0.25 - 1e-5) for c in grasp]
    for contacts, ld in ((tight, load), ([scaled(c, factor) for c in tight], Load(force=(0.0, -2 * fy * factor)))):
        assert not analyze(contacts, ld).stable


def _block_problem(L_c: float, sy_max: float = 400.0, r: float = 0.05, mm: bool = False) -> Problem:
    """The block of :func:`block` as a problem: free s_y in [5, sy_max] N/m, everything else fixed, no load.
    ``mm``: the same problem in (mm, N, N/mm): lengths x 1000, tip curvature / 1000, stiffnesses / 1000."""
    u = 1e3 if mm else 1.0
    fingers = tuple(FingerSpec(stiffness=Variable.free((1200.0 / u, 0.5 * (5.0 + sy_max) / u), (1200.0 / u, 5.0 / u),
                                                       (1200.0 / u, sy_max / u)),
                               force=Variable.fixed((-4.0, 0.0)), frame=((u * x, 0.0), angle, 0.0),
                               tip_curvature=1 / (u * r))
                    for x, angle in ((0.03, math.pi), (-0.03, 0.0)))
    return Problem(fingers=fingers, characteristic_length=u * L_c, constraints=Constraints(min_normal_force=0.1),
                   solver=SolverOptions(multistart=1, seed=0), name="block_free_sy")


def test_solve_result_stable_does_not_depend_on_L_c():
    """The optimum s_y = 400 N/m (both lambda's grow with s_y) gives H = diag(2400, 800, 0.72 + 0.16 = 0.88): stable
    with L_c = 0.05 m and with 0.5 m."""
    for L_c in (0.05, 0.5):
        result = solve(_block_problem(L_c))
        assert result.success and result.stable
        sy = result.contacts[0].stiffness[1]
        assert sy == pytest.approx(400.0, rel=1e-5)  # IPOPT stops within its tolerance of the active bound
        assert result.H[2, 2] == pytest.approx(2 * sy * 0.03**2 + 2 * 4.0 * 0.02, rel=1e-12)


def test_solve_result_stable_is_the_same_in_millimetres():
    """In (mm, N, N/mm) the optimum is the same grasp: s_y = 0.4 N/mm, and lambda_min(D H D) in N/mm is the value in
    N/m / 1000 (D H D is a stiffness); stable in both unit systems, and not stable in both for the weak block."""
    for sy_max, r, stable in ((400.0, 0.05, True), (10.0, 0.01, False)):
        si, mm = solve(_block_problem(0.03, sy_max, r)), solve(_block_problem(0.03, sy_max, r, mm=True))
        assert si.success and mm.success
        assert si.stable is stable and mm.stable is stable
        assert mm.min_eigenvalue == pytest.approx(si.min_eigenvalue / 1e3, rel=1e-6)


def test_solve_result_not_stable_when_optimum_has_negative_margin():
    """r = 10 mm < w = 30 mm and s_y <= 10 N/m: H_zz = 2 s_y w^2 + 2 fn (r - w) <= 0.018 - 0.16 < 0 for every
    admissible s_y: the optimum is a solution of the NLP (success) but not a stable grasp."""
    result = solve(_block_problem(0.03, sy_max=10.0, r=0.01))
    assert result.success and not result.stable
    sy = result.contacts[0].stiffness[1]
    assert sy == pytest.approx(10.0, rel=1e-5)
    assert result.min_eigenvalue == pytest.approx((2 * sy * 0.03**2 + 2 * 4.0 * (0.01 - 0.03)) / 0.03**2, rel=1e-12)


# ----------------------------------------------------------------------------------- s'22 = 0 exactly


def _zero_margin_grasp():
    """Finger 0 slides with kappa_o = kappa_f = 10 1/m (K = 20, kappa_o kappa_f / K = 5 1/m), phi = 0 (S_L = S,
    u2^T S_L u2 = s_y = 20 N/m) and f_x = -4 N: s'22 = 20 + 5 * (-4) = 0 exactly (eq. (20))."""
    common = dict(object_curvature=10.0, finger_curvature=10.0, stiffness_angle=0.0)
    return [Contact(position=(0.03, 0.0), angle=math.pi, stiffness=(1000.0, 20.0), force=(-4.0, 0.0),
                    mode="sliding", **common),
            Contact(position=(-0.03, 0.0), angle=0.0, stiffness=(1000.0, 300.0), force=(-4.0, 0.0),
                    mode="rolling", friction=0.5, **common)]


def test_zero_sliding_margin_is_not_stable_and_names_the_finger():
    grasp = _zero_margin_grasp()
    assert sliding_margin(grasp[0]) == 0.0
    report = analyze(grasp, Load())
    assert not report.stable
    failed = {c.name: c.message for c in report.checks if c.passed is False}
    assert set(failed) == {"positive_definite", "sliding_margin[0]"}
    assert "fingers[0]" in failed["positive_definite"] and "(20)" in failed["positive_definite"]
    assert "fingers[0]" in failed["sliding_margin[0]"]
    assert any("(20)" in c.equation for c in report.checks if c.name == "sliding_margin[0]")
    assert math.isnan(report.min_eigenvalue)
    assert "NOT STABLE" in report.to_text()


def test_zero_sliding_margin_problem_analyzes_without_error():
    grasp = _zero_margin_grasp()
    fingers = tuple(FingerSpec(stiffness=c.stiffness, force=c.force, frame=(c.position, c.angle, c.object_curvature),
                               stiffness_angle=c.stiffness_angle, tip_curvature=c.finger_curvature, mode=c.mode)
                    for c in grasp)
    report = analyze(Problem(fingers=fingers, name="zero_margin"))
    assert not report.stable and report.sensitivities is None
    assert any("fingers[0]" in reason for reason in report.reasons)


# --------------------------------------------------------------------------- certify under a common scale


def _scaled_variable(v: Variable, c: float) -> Variable:
    if v.is_free:
        return Variable(tuple(c * x for x in v.value), tuple(c * x for x in v.lower), tuple(c * x for x in v.upper))
    return Variable(tuple(c * x for x in v.value))


def scaled_problem(problem: Problem, c: float) -> Problem:
    """Every stiffness (N/m) and force (N, N m) of the problem times c: values, bounds, budgets, f_min, the sliding
    margin bound (N/m) and the load. Geometry unchanged, so G and H (linear in (s, f)) and t* scale by c."""
    from dataclasses import replace

    fingers = tuple(replace(f, stiffness=_scaled_variable(f.stiffness, c), force=_scaled_variable(f.force, c))
                    for f in problem.fingers)
    k = problem.constraints

    def opt(v):
        return None if v is None else c * v

    constraints = Constraints(min_normal_force=c * k.min_normal_force, stiffness_budget=opt(k.stiffness_budget),
                              force_budget=opt(k.force_budget), sliding_margin=c * k.sliding_margin,
                              min_contact_distance=k.min_contact_distance, max_normal_force=opt(k.max_normal_force))
    load = Load(force=(c * problem.load.force[0], c * problem.load.force[1]), point=problem.load.point,
                moment=c * problem.load.moment)
    return problem.replace(fingers=fingers, constraints=constraints, load=load)


@pytest.fixture(scope="module")
def flagship_solution():
    from graspopt.examples import flagship_problem

    return solve(flagship_problem(multistart=4))


@pytest.mark.parametrize("c", [1e-8, 1e6])
def test_certificate_scales_with_stiffnesses_and_forces(flagship_solution, c):
    """t*(c) = c t*(1): the SDP's constraints are homogeneous of degree 1 in (s, f, bounds, load), so with relative
    tolerances the certified value and the gap to the NLP value (reachable: the NLP attains it at scale 1, and
    its scaled point attains c times it) do not depend on c."""
    from graspopt.certify import certify

    res = flagship_solution
    assert res.success
    base = certify(res)
    angles = [ct.stiffness_angle for ct in res.contacts]
    cert = certify(scaled_problem(res.problem, c), locations=res.locations, stiffness_angles=angles)
    assert base.success and cert.success
    assert cert.min_eigenvalue / c == pytest.approx(base.min_eigenvalue, rel=1e-8)
    gap = (cert.min_eigenvalue - c * res.min_eigenvalue) / abs(cert.min_eigenvalue)
    assert abs(gap) <= 1e-6 and abs(base.gap) <= 1e-6


def test_certify_force_rtol_is_validated():
    from graspopt.certify import certify
    from graspopt.examples import flagship_problem
    from graspopt.model import GraspInputError

    for bad in (-1e-9, 1.0, math.nan, "1e-9", True):
        with pytest.raises(GraspInputError, match="force_rtol"):
            certify(flagship_problem(), force_rtol=bad)


# ------------------------------------------------------------------------------------ the CLI's stable flag

_WEAK_BLOCK = """
name = "weak_block"
[object]
shape = "rounded_rectangle"
half_size = [0.03, 0.02]
corner_radius = 0.005
[finger_defaults]
mode = "rolling"
friction = 0.5
tip_radius = 0.01
stiffness_angle = 3.141592653589793
stiffness = {STIFFNESS}
force = [-5.0, 0.0]
[[fingers]]
location = 0.015
[[fingers]]
location = 0.11070796326794897
[solver]
multistart = 1
"""


def _cli(tmp_path, *argv):
    import contextlib
    import io
    import json

    from graspopt.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main([*map(str, argv), "--json", "--no-plot"])
    return code, json.loads(out.getvalue())


def test_cli_solve_exits_3_when_the_optimum_is_not_stable(tmp_path):
    """Block of problems/block.toml with r = 10 mm < w = 30 mm and s_y <= 10 N/m: H_zz = 2 s_y w^2 + 2 f_n (r - w)
    <= 0.018 - 0.2 < 0 N m/rad at every admissible design; the solve converges (optimal) to a grasp that is not
    stable."""
    path = tmp_path / "weak.toml"
    path.write_text(_WEAK_BLOCK.replace("{STIFFNESS}", "{ init = [1000.0, 8.0], min = [1000.0, 5.0], "
                                                     "max = [1000.0, 10.0] }"))
    code, summary = _cli(tmp_path, "solve", path, "--out", tmp_path / "solve")
    assert code == 3
    assert summary["success"] is True and summary["stable"] is False and summary["ok"] is False
    assert summary["min_eigenvalue"] < 0
    from graspopt.cli import _solve_text
    from graspopt.result import SolveResult
    from graspopt.results_io import read_json

    data = read_json(tmp_path / "solve" / "result.json")
    assert data["success"] is True and data["stable"] is False
    result = SolveResult.from_dict(data)
    assert not result.stable and "NOT STABLE" in _solve_text(result)
    assert "(success)" not in _solve_text(result)


def test_cli_analyze_exits_3_on_not_stable_and_0_on_stable(tmp_path):
    path = tmp_path / "weak.toml"
    path.write_text(_WEAK_BLOCK.replace("{STIFFNESS}", "[1000.0, 10.0]"))
    code, summary = _cli(tmp_path, "analyze", path, "--out", tmp_path / "weak")
    assert code == 3 and summary["ok"] is False and summary["analysis"]["stable"] is False
    path.write_text(_WEAK_BLOCK.replace("{STIFFNESS}", "[1000.0, 400.0]"))  # 0.72 - 0.2 > 0: stable
    code, summary = _cli(tmp_path, "analyze", path, "--out", tmp_path / "strong")
    assert code == 0 and summary["ok"] is True and summary["analysis"]["stable"] is True


# ---------------------------------------------------------------------------------- degenerate problems


def _circle_fingers(modes, centre=(0.0, 0.0), R=0.04, free=True):
    """Fingers on a circle of radius R about ``centre``, given by their frames (p, theta, kappa_o = 1/R)."""
    fingers = []
    for k, mode in enumerate(modes):
        a = 2 * math.pi * k / len(modes) + 0.3
        p = (centre[0] + R * math.cos(a), centre[1] + R * math.sin(a))
        stiffness = Variable.free((400.0, 400.0), (50.0, 50.0), (2000.0, 2000.0)) if free else (400.0, 400.0)
        force = Variable.free((-1.5, 0.0), (-10.0, -1.0), (-0.1, 1.0)) if free else (-1.5, 0.0)
        fingers.append(FingerSpec(stiffness=stiffness, force=force, frame=(p, a + math.pi, 1 / R), mode=mode,
                                  tip_curvature=100.0, friction=0.5))
    return tuple(fingers)


def test_three_frictionless_fingers_on_a_circle_cannot_resist_rotation_about_its_centre():
    """Why (hand derivation): on a circle of radius R about the origin, at angle a, p = R (cos a, sin a) and L_f's
    x axis points to the centre, theta = a + pi. Then W^T v_z = (p_x sin(theta) - p_y cos(theta),
    p_x cos(theta) + p_y sin(theta)) = (0, -R), ^{L}p_o = (R, 0) and, with K = 1/R + kappa_f,
    R - 1/K = R kappa_f / K. Writing a = u2^T S_L u2 and b = kappa_f f_x / K:
    v_z^T H^fr v_z = R^2 a + f_x (R - 1/K) = R^2 a + R b, X . v_z = -R a - b, s'22 = a + b / R, and
    v_z^T H^fs v_z = R^2 a + R b - (R a + b)^2 / (a + b / R) = 0 for every s, f, phi and tip. The load is zero,
    so lambda_min(D H D) <= 0 for every design: the rotation about the centre is a null direction."""
    problem = Problem(fingers=_circle_fingers(["sliding"] * 3), characteristic_length=0.04,
                      solver=SolverOptions(multistart=3, seed=0), name="circle_sliding")
    # the hand derivation, checked on the closed forms at random designs within the bounds
    rng = np.random.default_rng(1)
    for _ in range(20):
        contacts = []
        for f in problem.fingers:
            (p, theta, kappa_o) = f.frame
            contacts.append(Contact(position=p, angle=theta, object_curvature=kappa_o, finger_curvature=100.0,
                                    stiffness=tuple(rng.uniform(50, 2000, 2)), force=(rng.uniform(-10, -0.1), 0.0),
                                    stiffness_angle=rng.uniform(0, 2 * math.pi), mode="sliding"))
        _, H = grasp_gradient_hessian(contacts)
        assert abs(H[2, 2]) <= 1e-12 * np.abs(H).max()
    result = solve(problem)
    assert result.status == "degenerate" and not result.success and not result.stable
    assert len(result.null_directions) == 1
    assert np.allclose(result.null_directions[0], (0.0, 0.0, 1.0), atol=1e-12)
    assert "rotation about (0, 0) m" in result.diagnosis
    assert all(f"fingers[{k}]" in result.diagnosis for k in range(3)) and "(22)" in result.diagnosis
    assert result.multistart.n_starts == 0  # detected before any IPOPT start
    # serialized and read back
    from graspopt.result import SolveResult

    back = SolveResult.from_dict(result.to_dict())
    assert back.status == "degenerate" and back.null_directions == result.null_directions


def test_off_centre_circle_null_direction_is_rotation_about_its_centre():
    """Rotation about c: the object origin moves by zeta (c_y, -c_x), eps = zeta (c_y, -c_x, 1); in the scaled
    coordinates (x, y, L_c zeta) the unit vector is (c_y, -c_x, L_c) / |(c_y, -c_x, L_c)|. At an equilibrium
    design (equal normal forces at 120 degrees: the forces cancel and all pass through c) eps^T H eps = 0."""
    from graspopt.degeneracy import null_directions

    c, L_c = (0.02, -0.01), 0.05
    problem = Problem(fingers=_circle_fingers(["sliding"] * 3, centre=c), characteristic_length=L_c)
    (null,) = null_directions(problem)
    expected = np.array([c[1], -c[0], L_c]) / math.hypot(c[1], c[0], L_c)
    assert np.allclose(null.direction, expected, rtol=0, atol=1e-12)
    assert null.kind == "rotation" and null.centre == pytest.approx(c, abs=1e-12)
    fixed = Problem(fingers=_circle_fingers(["sliding"] * 3, centre=c, free=False), characteristic_length=L_c)
    from graspopt.problem import initial_contacts

    G, H = grasp_gradient_hessian(initial_contacts(fixed))
    assert np.abs(G).max() <= 1e-14
    eps = np.array([c[1], -c[0], 1.0])
    assert abs(eps @ H @ eps) <= 1e-12 * np.abs(H).max()
    # the load's energy along the rotation is F . (q - c) zeta^2 / 2: zero for F perpendicular to q - c
    arm = Problem(fingers=problem.fingers, characteristic_length=L_c, load=Load(force=(0.0, 1.0), point=(0.02, 0.0)))
    at_c = Problem(fingers=problem.fingers, characteristic_length=L_c, load=Load(force=(0.0, 1.0), point=c))
    assert null_directions(arm) == () and len(null_directions(at_c)) == 1


def test_two_frictionless_fingers_on_parallel_flat_faces_cannot_resist_sliding_along_them():
    """Flat faces x = +-w (kappa_o = 0): the candidate direction is the face tangent (0, 1, 0); for a sliding
    contact on a flat face W S_L W^T (0, 1, 0) = W S_L (u . e_y) and X X^T / s'22 with s'22 = u2^T S_L u2 remove
    exactly this form, so a translation along y costs no energy: the block of test_analysis without friction."""
    from graspopt.degeneracy import null_directions

    fingers = tuple(FingerSpec(stiffness=Variable.free((1000.0, 400.0), (100.0, 100.0), (2000.0, 2000.0)),
                               force=(-5.0, 0.0), frame=(p, a, 0.0), mode="sliding")
                    for p, a in (((0.03, 0.0), math.pi), ((-0.03, 0.0), 0.0)))
    problem = Problem(fingers=fingers, characteristic_length=0.03)
    (null,) = null_directions(problem)
    assert null.kind == "translation" and np.allclose(null.direction, (0.0, 1.0, 0.0), atol=1e-12)
    result = solve(problem)
    assert result.status == "degenerate" and "translation along (+0.0000, +1.0000)" in result.diagnosis


def test_friction_or_a_load_moment_of_stiffness_removes_the_degeneracy():
    """A rolling finger on the circle resists the rotation: W^T v_z = (0, -R) != 0 and S_L is positive definite, so
    its form R^2 a + ... > 0 at some design. A load at q with F . q != 0 adds (F . q) zeta^2 (H_e)."""
    from graspopt.degeneracy import null_directions

    assert null_directions(Problem(fingers=_circle_fingers(["sliding", "sliding", "rolling"]))) == ()
    loaded = Problem(fingers=_circle_fingers(["sliding"] * 3), load=Load(force=(0.5, 0.0), point=(0.01, 0.0)))
    assert null_directions(loaded) == ()
    # a load with F . q = 0 adds nothing along the rotation: still degenerate
    perpendicular = Problem(fingers=_circle_fingers(["sliding"] * 3), load=Load(force=(0.0, 0.5), point=(0.01, 0.0)))
    assert len(null_directions(perpendicular)) == 1


def test_no_catalog_problem_is_degenerate():
    import glob
    import os

    import graspopt
    from graspopt.degeneracy import null_directions

    root = os.path.join(os.path.dirname(__file__), "..", "problems")
    paths = sorted(glob.glob(os.path.join(root, "*.toml")) + glob.glob(os.path.join(root, "hard", "*.toml")))
    assert paths
    for path in paths:
        assert null_directions(graspopt.load_problem(path)) == (), path
    from graspopt.examples import flagship_problem

    assert null_directions(flagship_problem()) == ()


# ------------------------------------------------------------------------------ errors are never swallowed


def _failing_solver(exc: BaseException):
    def solver(**kwargs):
        raise exc

    solver.stats = lambda: {}
    return solver


def test_a_casadi_runtime_error_becomes_status_error_with_its_traceback(monkeypatch):
    from graspopt.optimize import GraspOptimizer

    problem = _block_problem(0.05)
    opt = GraspOptimizer(problem)
    monkeypatch.setattr(opt, "_solver_for", lambda order: _failing_solver(RuntimeError("Error in Function::call")))
    result = opt.solve(problem, method="ipopt")  # the IPOPT path, whose solver the test replaces
    assert result.status == "error" and not result.success
    assert result.message == "RuntimeError: Error in Function::call"
    assert "Traceback (most recent call last)" in result.traceback and "_failing_solver" not in result.message
    assert "in solver" in result.traceback and "RuntimeError: Error in Function::call" in result.traceback
    from graspopt.result import SolveResult

    assert SolveResult.from_dict(result.to_dict()).traceback == result.traceback


@pytest.mark.parametrize("exc", [TypeError("bad argument"), AttributeError("no attribute"), NameError("x"),
                                 KeyError("k")])
def test_programming_errors_are_raised_not_turned_into_a_status(monkeypatch, exc):
    from graspopt.optimize import GraspOptimizer

    problem = _block_problem(0.05)
    opt = GraspOptimizer(problem)
    monkeypatch.setattr(opt, "_solver_for", lambda order: _failing_solver(exc))
    with pytest.raises(type(exc)):
        opt.solve(problem, method="ipopt")  # the IPOPT path, whose solver the test replaces


def test_a_successful_solve_has_no_traceback_and_no_null_directions():
    result = solve(_block_problem(0.05))
    assert result.success and result.traceback == "" and result.null_directions == ()


@pytest.mark.parametrize("c", [1e-8, 1e6])
def test_solve_verdict_and_optimum_scale_with_stiffnesses_and_forces(flagship_solution, c):
    """The NLP of the scaled flagship: its optimum is c times the unscaled one (the objective and every constraint
    are homogeneous of degree 1 in (s, f)), and it is stable at both scales."""
    result = solve(scaled_problem(flagship_solution.problem, c))
    assert result.success and result.stable and flagship_solution.stable
    assert result.min_eigenvalue / c == pytest.approx(flagship_solution.min_eigenvalue, rel=1e-7)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 5), R=st.floats(0.005, 0.2), cx=st.floats(-0.1, 0.1), cy=st.floats(-0.1, 0.1),
       L_c=st.floats(0.01, 1.0), tip=st.floats(-20.0, 300.0), data=st.data())
def test_frictionless_fingers_on_any_circle_are_degenerate_unless_one_rolls(n, R, cx, cy, L_c, tip, data):
    """Any number of sliding fingers anywhere on a circle (normals through its centre c), any stiffness, force and
    tip (K = 1/R + kappa_f > 0): the rotation about c, (c_y, -c_x, L_c) / |.| in (x, y, L_c zeta). One rolling finger
    (W^T eps != 0 at p != c, S_L positive definite) removes it."""
    assume(1 / R + tip > 1.0)
    angles = sorted(data.draw(st.lists(st.floats(0, 2 * math.pi), min_size=n, max_size=n)))
    fingers = []
    for a in angles:
        p = (cx + R * math.cos(a), cy + R * math.sin(a))
        lo = data.draw(st.floats(10.0, 500.0))
        fingers.append(FingerSpec(stiffness=Variable.free((lo, lo), (lo, lo), (4 * lo, 4 * lo)),
                                  force=Variable.free((-1.0, 0.0), (-5.0, 0.0), (-0.2, 0.0)),
                                  frame=(p, a + math.pi, 1 / R), mode="sliding", tip_curvature=tip,
                                  stiffness_angle=data.draw(st.floats(0, 2 * math.pi))))
    from graspopt.degeneracy import null_directions

    problem = Problem(fingers=tuple(fingers), characteristic_length=L_c)
    found = null_directions(problem)
    expected = np.array([cy, -cx, L_c]) / math.hypot(cy, cx, L_c)
    assert len(found) == 1
    assert abs(abs(float(np.dot(found[0].direction, expected))) - 1.0) <= 1e-12  # unit, up to the sign rule
    assert found[0].centre == pytest.approx((cx, cy), abs=1e-9 * R)
    rolling = problem.replace(fingers=(fingers[0].with_mode("rolling"), *fingers[1:]))
    assert null_directions(rolling) == ()


def test_a_bug_inside_a_shapes_to_dict_is_not_mistaken_for_a_shape_without_one():
    from graspopt.optimize import structure_key
    from graspopt.shapes import Circle

    class Broken(Circle):
        def to_dict(self):
            return self.no_such_attribute  # a programming error

    problem = Problem(fingers=_circle_fingers(["rolling"] * 2), shape=Broken(0.04))
    with pytest.raises(AttributeError, match="no_such_attribute"):
        structure_key(problem)


_ZERO_MARGIN = """
name = "zero_margin"
[constraints]
sliding_margin = 0.0
[[fingers]]
position = [0.03, 0.0]
angle = 3.141592653589793
object_curvature = 10.0
tip_curvature = 10.0
stiffness_angle = 0.0
mode = "sliding"
stiffness = [1000.0, 20.0]
force = [-4.0, 0.0]
[[fingers]]
position = [-0.03, 0.0]
angle = 0.0
object_curvature = 10.0
tip_curvature = 10.0
stiffness_angle = 0.0
stiffness = [1000.0, 300.0]
force = [-4.0, 0.0]
"""


def test_cli_analyze_of_a_zero_sliding_margin_file_exits_3_naming_the_finger(tmp_path):
    """The file of _zero_margin_grasp: s'22 = 20 + 5 (-4) = 0 N/m at fingers[0]; with the margin bound 0 it passes
    validation (s'22 >= 0), and the analysis reports it instead of failing in an eigenvalue routine."""
    path = tmp_path / "zero.toml"
    path.write_text(_ZERO_MARGIN)
    code, summary = _cli(tmp_path, "analyze", path, "--out", tmp_path / "zero")
    assert code == 3 and summary["analysis"]["stable"] is False
    reasons = " ".join(summary["analysis"]["reasons"])
    assert "fingers[0]" in reasons and "(20)" in reasons
