"""Stability report (graspopt.analysis.analyze) and error budget, on hand-derived grasps."""

from __future__ import annotations

import glob
import json
import math
import os
import re

import numpy as np
import pytest

import graspopt
from graspopt import Contact, Load
from graspopt.analysis import DEFAULT_TOLERANCES, analyze, error_budget
from graspopt.conventions import is_positive_definite
from graspopt.energy import grasp_energy_derivatives
from graspopt.problem import FingerSpec, Problem, Variable
from graspopt.shapes import Ellipse, RoundedRectangle


def block(w=0.03, r=0.05, sx=1200.0, sy=300.0, fn=4.0, fy=0.0, mu=0.5, modes=("rolling", "rolling"),
          kappa_o=0.0):
    """Two hemispherical tips (radius r) on opposite faces x = +-w of a block (docs/conventions.md worked check), with
    tangential forces f_y carrying a load F = (0, -2 f_y) at the origin.

    Finger 1 at (w, 0), L_f angle pi (R = -I); finger 2 at (-w, 0), angle 0 (R = I). G_k = W f_L:
    G_1 = (fn, -fy, -w fy), G_2 = (-fn, -fy, w fy) for f_1 = (-fn, fy), f_2 = (-fn, -fy): sum (0, -2 fy, 0),
    balanced by G_e = -F = (0, 2 fy, 0). H = diag(2 s_x, 2 s_y, 2 s_y w^2 + 2 fn (r - w)) (flat faces, phi = pi;
    the f_y terms vanish because ^{L}p_o . u2 = 0 for both)."""
    common = dict(object_curvature=kappa_o, finger_curvature=1 / r, stiffness=(sx, sy), friction=mu)
    grasp = [Contact(position=(w, 0.0), angle=math.pi, force=(-fn, fy), mode=modes[0], **common),
             Contact(position=(-w, 0.0), angle=0.0, force=(-fn, -fy), mode=modes[1], **common)]
    return grasp, Load(force=(0.0, -2 * fy))


def test_block_report_matches_hand_derivation():
    w, r, sx, sy, fn, fy = 0.03, 0.05, 1200.0, 300.0, 4.0, 1.0
    grasp, load = block(w, r, sx, sy, fn, fy)
    report = analyze(grasp, load)
    assert report.characteristic_length == pytest.approx(w) and report.characteristic_length_source.startswith("RMS")
    expected = sorted([2 * sx, 2 * sy, 2 * sy + 2 * fn * (r - w) / w**2])  # D H D with L_c = w
    assert np.allclose(report.eigenvalues, expected, rtol=1e-13)
    assert report.min_eigenvalue == pytest.approx(expected[0], rel=1e-13) == report.stability_margin
    assert np.allclose(report.H, np.diag([2 * sx, 2 * sy, 2 * sy * w**2 + 2 * fn * (r - w)]), rtol=1e-13, atol=1e-12)
    assert report.stable and report.in_equilibrium and report.positive_definite
    assert report.equilibrium_residual <= 1e-14
    assert report.force_scale == pytest.approx(2 * math.hypot(fn, fy) + 2 * fy)
    assert [c.name for c in report.checks] == ["equilibrium", "positive_definite", "pushing[0]", "friction_cone[0]",
                                               "pushing[1]", "friction_cone[1]"]
    assert len(report.reasons) == len(report.checks)
    f0 = report.fingers[0]
    assert f0.normal_force == fn and f0.friction_ratio == pytest.approx(fy / fn) and f0.in_cone
    assert report.sensitivities is None and report.error_budget is None
    # eigenvectors: lambda_min = 2 s_y belongs to v_y here
    assert abs(abs(report.eigenvectors[1, 0]) - 1) <= 1e-12


def test_report_text_prints_the_block_modes_as_unit_axes():
    """H is diagonal up to rounding couplings (block, f_y = 0): the modes are the axes, each printed with its
    largest entry positive and the rounding-level entries as +0.0000 (never -0.0000)."""
    grasp, load = block()
    txt = analyze(grasp, load).to_text()
    # D H D = diag(2 s_x, 2 s_y, 2 s_y + 2 fn (r - w) / w^2) = (2400, 600, 600 + 8 * 0.02 / 9e-4 = 777.8) N/m
    assert "lambda_1 = 600 N/m: v = (+0.0000, +1.0000, +0.0000)" in txt
    assert "lambda_2 = 777.8 N/m: v = (+0.0000, +0.0000, +1.0000)" in txt
    assert "lambda_3 = 2400 N/m: v = (+1.0000, +0.0000, +0.0000)" in txt
    assert "-0.0000" not in txt


def test_cutkosky_kao_tip_smaller_than_block_is_unstable():
    """r < w with little tangential stiffness: 2 s_y w^2 + 2 f (r - w) < 0 -> not positive definite."""
    grasp, load = block(w=0.03, r=0.01, sy=10.0)
    report = analyze(grasp, load)
    assert not report.stable and report.in_equilibrium and not report.positive_definite
    assert report.min_eigenvalue == pytest.approx(2 * 10.0 + 2 * 4.0 * (0.01 - 0.03) / 0.03**2, rel=1e-12)
    assert report.min_eigenvalue < 0
    assert len(report.reasons) == 1 and "not positive definite" in report.reasons[0]
    assert "unstable direction" in report.reasons[0]


def test_each_failure_is_reported_with_its_reason():
    # out of equilibrium: the load is missing
    grasp, _ = block(fy=1.0)
    report = analyze(grasp)
    assert not report.stable and [c.name for c in report.checks if c.passed is False] == ["equilibrium"]
    assert "equilibrium" in report.reasons[0] and "G = (" in report.reasons[0]
    # friction cone: |f_y| / (-f_x) = 0.25 > mu = 0.2
    grasp, load = block(fy=1.0, mu=0.2)
    report = analyze(grasp, load)
    failed = [c.name for c in report.checks if c.passed is False]
    assert failed == ["friction_cone[0]", "friction_cone[1]"] and not report.stable
    # unknown friction: not checked, not a failure
    grasp, load = block(fy=1.0, mu=None)
    report = analyze(grasp, load)
    assert report.stable and [c.passed for c in report.checks if c.name.startswith("friction")] == [None, None]
    assert any("not checked" in reason for reason in report.reasons)
    # sliding on a convex object: s'22 = s_y - (kappa_o kappa_f / K) f_n = 10 - (50 100 / 150) 4 < 0 (eq. (20))
    grasp, load = block(sy=10.0, kappa_o=50.0, r=0.01, modes=("sliding", "sliding"))
    report = analyze(grasp, load)
    assert [c.name for c in report.checks if c.passed is False][-2:] == ["sliding_margin[0]", "sliding_margin[1]"]
    assert report.fingers[0].sliding_margin == pytest.approx(10.0 - 50 * 100 / 150 * 4.0, rel=1e-13)
    assert any("(20)" in c.equation and "s'22" in c.message for c in report.checks if c.passed is False)


def test_positive_but_numerically_singular_is_not_stable():
    """s_y w^2 + f (r - w) = 0 exactly: lambda_min of D H D is ~0 (rounding), reported as not definite."""
    w, sy, fn = 0.03, 100.0, 4.0
    r = w - sy * w**2 / fn  # 2 s_y w^2 + 2 f_n (r - w) = 0
    grasp, load = block(w=w, r=r, sy=sy, fn=fn)
    report = analyze(grasp, load)
    assert abs(report.min_eigenvalue) <= 1e-9 * 2 * 1200.0
    assert not report.positive_definite and not report.stable


def test_report_serializes_to_strict_json_and_text_has_units():
    grasp, _ = block(fy=1.0)
    grasp[1] = grasp[1].replace(force=(-4.0, 0.0), mode="sliding")
    load = Load(force=(0.0, -1.0))  # not in equilibrium: only finger 0 carries f_y = 1 N, the load is 1 N
    report = analyze(grasp, load, sensitivities=True, error_budget_samples=200)
    data = report.to_dict()
    text = json.dumps(data, allow_nan=False)
    back = json.loads(text)
    assert back["stable"] is False and back["min_eigenvalue"] == pytest.approx(report.min_eigenvalue)
    assert back["characteristic_length"] == pytest.approx(0.03)
    assert back["sensitivities"]["rows"][0]["label"] == "fingers[0].object_curvature"
    assert back["error_budget"]["monte_carlo"]["n_samples"] == 200
    assert len(back["fingers"]) == 2 and back["fingers"][1]["sliding_ok"] is True
    txt = report.to_text()
    assert "NOT STABLE" in txt and f"L_c = {0.03:.4g} m" in txt
    assert f"lambda_min(D H D) = {report.min_eigenvalue:.4g} N/m" in txt
    assert "N m/rad" in txt and "N/rad" in txt
    assert "Error budget" in txt and "Monte Carlo" in txt and "Sensitivities" in txt
    # every "= number" carries a unit, except the dimensionless ones: friction ratio, mu, "x force scale"
    for match in re.finditer(r"= (-?[0-9.]+(?:e[-+]?\d+)?)( ?)([^\s,)]*)", txt):
        before = txt[max(0, match.start() - 8):match.start()]
        if before.endswith(("(-f_x) ", "mu ")) or match.group(3) == "x":
            continue
        assert match.group(2) == " " and match.group(3), txt[match.start() - 30:match.end() + 10]


def problems_to_check():
    ellipse = Ellipse(semi_axes=(0.05, 0.03))
    free = tuple(FingerSpec(stiffness=Variable.free((800, 400), (100, 100), (2000, 2000)),
                            force=Variable.free((-3, 0), (-10, -2), (-0.1, 2)),
                            location=Variable.free((t,), (t - 0.5,), (t + 0.5,)), mode=m)
                 for t, m in ((0.0, "rolling"), (2.1, "sliding"), (4.2, "rolling")))
    yield Problem(fingers=free, shape=ellipse, load=Load(force=(0, -1.962)), name="free-ellipse")
    frames = tuple(FingerSpec(stiffness=(900, 300), force=(-2, 0), frame=((x, 0.0), a, 0.0), tip_curvature=80.0)
                   for x, a in ((0.02, math.pi), (-0.02, 0.0)))
    yield Problem(fingers=frames, name="frames")
    rect = RoundedRectangle(half_size=(0.04, 0.02), corner_radius=0.005)
    fixed = tuple(FingerSpec(stiffness=(700, 700), force=(-2, 0), location=(t,), mode="sliding")
                  for t in (0.01, 0.01 + rect.perimeter / 2))
    yield Problem(fingers=fixed, shape=rect, characteristic_length=0.05, name="rect")


@pytest.mark.parametrize("problem", list(problems_to_check()), ids=lambda p: p.name)
def test_analyze_every_problem_at_initial_values(problem):
    report = analyze(problem)
    assert report.problem_name == problem.name and report.evaluated_at == "initial values"
    assert report.sensitivities is not None and report.error_budget is not None
    json.dumps(report.to_dict(), allow_nan=False)
    text = report.to_text()
    has_free = any(v is not None and v.is_free for f in problem.fingers
                   for v in (f.stiffness, f.force, f.location, f.stiffness_angle))
    assert ("INITIAL values" in text) == has_free and (len(report.free_variables) > 0) == has_free
    if problem.characteristic_length is not None:
        assert report.characteristic_length == problem.characteristic_length
        assert report.characteristic_length_source == "problem.characteristic_length"
    elif problem.shape is not None:
        assert report.characteristic_length == pytest.approx(problem.shape.characteristic_length)
        assert report.characteristic_length_source == "shape sqrt(area/pi)"
    else:
        assert report.characteristic_length == pytest.approx(0.02)
    # the Problem's own load and friction are used
    assert report.load == problem.load
    assert all(c.friction == f.friction for c, f in zip(report.contacts, problem.fingers, strict=True))


def test_problem_catalog_files_analyze():
    """Every problem file in problems/ loads and analyzes (at initial values) to strict JSON and text."""
    from graspopt.problem_file import load_problem

    root = os.path.join(os.path.dirname(__file__), "..", "problems")
    files = sorted(glob.glob(os.path.join(root, "*.toml")))
    assert files, "no problem files found"
    for path in files:
        report = analyze(load_problem(path), error_budget_samples=50)
        json.dumps(report.to_dict(), allow_nan=False)
        check_report_text(report)


def _number(pattern: str, text: str) -> float:
    match = re.search(pattern, text)
    assert match, pattern
    return float(match.group(1))


def check_report_text(report):
    """The report's text states the values of an independent evaluation of the same grasp: lambda_min of D H D
    and the equilibrium residual |D G| from the energy reference (AD), L_c, and the verdict by the
    conventions' rule; printed with 4 significant digits."""
    text = report.to_text()
    G, H = grasp_energy_derivatives(report.contacts, report.load)
    L = report.characteristic_length
    d = np.array([1.0, 1.0, 1.0 / L])
    lam = np.linalg.eigvalsh(H * d[:, None] * d[None, :])[0]
    number = r"(-?[0-9.]+(?:e[-+]?\d+)?)"
    assert _number(r"lambda_min\(D H D\) = " + number + " N/m", text) == pytest.approx(lam, rel=6e-4, abs=1e-9)
    assert _number(r"L_c = " + number + " m", text) == pytest.approx(L, rel=6e-4)
    residual = np.linalg.norm(d * G)
    assert _number(r"\|D G\| = " + number + " N", text) == pytest.approx(residual, rel=6e-4, abs=1e-9 *
                                                                           report.force_scale)
    verdict = re.search(r"Verdict: (NOT STABLE|STABLE);", text).group(1)
    scale = sum(math.hypot(*c.force) for c in report.contacts) + math.hypot(*report.load.force) + abs(
        report.load.moment) / L
    independent = (is_positive_definite(H) and residual <= 1e-6 * scale
                   and all(m > 0 for c, m in zip(report.contacts, (graspopt.sliding_margin(c)
                                                                   for c in report.contacts), strict=True)
                           if c.mode == "sliding")
                   and all(c.force[0] < 0 for c in report.contacts)
                   and all(abs(c.force[1]) <= c.friction * -c.force[0] * (1 + 1e-6) for c in report.contacts
                           if c.mode == "rolling"))
    assert (verdict == "STABLE") == report.stable == independent


def test_analyze_input_errors():
    grasp, load = block()
    problem = next(iter(problems_to_check()))
    with pytest.raises(graspopt.GraspInputError, match="load"):
        analyze(problem, load)
    with pytest.raises(graspopt.GraspInputError, match=r"contacts\[1\]"):
        analyze([grasp[0], "x"])
    with pytest.raises(graspopt.GraspInputError, match="contacts"):
        analyze([])
    with pytest.raises(graspopt.GraspInputError, match="problem_or_contacts"):
        analyze(42)
    with pytest.raises(graspopt.GraspInputError, match="characteristic_length"):
        analyze(grasp, load, characteristic_length=0.0)
    single = analyze(grasp[0])
    assert not single.stable and single.characteristic_length == pytest.approx(0.03)
    assert analyze(grasp, load, characteristic_length=0.1).characteristic_length_source == "given"


# ------------------------------------------------------------------------------------------------ error budget


def test_error_budget_hand_case():
    """Block with s_x = 200 N/m, s_y = 300 N/m, r > w: D H D = diag(2 s_x, 2 s_y, ...) with the x direction
    decoupled (X_1 = W Rot(pi) u1 = (1, 0, 0) for both fingers), so lambda_min = 2 s_x = 400 N/m with eigenvector
    v_x and, exactly, lambda_min(s_x0 + delta) = 400 + delta while x stays the minimum. A +-10 % tolerance on
    finger 0's s_x (20 N/m) therefore loses exactly 20 N/m in the worst case, linearly."""
    grasp, load = block(sx=200.0, sy=300.0)
    budget = error_budget(grasp, load, tolerances={"fingers[0].stiffness_x": "10%"}, n_samples=500, seed=3)
    assert budget.min_eigenvalue == pytest.approx(400.0, rel=1e-13)
    assert len(budget.items) == 1 and budget.items[0].label == "fingers[0].stiffness_x"
    assert budget.items[0].tolerance == pytest.approx(20.0) and budget.items[0].derivative == pytest.approx(1.0)
    assert budget.worst_case_loss == pytest.approx(20.0, rel=1e-12)
    assert budget.predicted_std == pytest.approx(20.0 / math.sqrt(3), rel=1e-12)
    assert budget.mc_loss_max <= 20.0 * (1 + 1e-12) and budget.mc_loss_max >= 19.0
    assert budget.mc_linearization_error <= 1e-9
    assert budget.n_invalid == 0 and budget.dominant == ("fingers[0].stiffness_x",)


@pytest.mark.parametrize("modes", [("rolling", "rolling", "rolling"), ("rolling", "sliding", "rolling")])
def test_first_order_prediction_within_monte_carlo_spread_for_small_tolerances(modes):
    """With tolerances x 1e-3 the exact lambda_min of every sample differs from the first-order prediction by
    O(tol^2): the Monte Carlo std matches the predicted std, no sample loses more than the worst case, and the
    largest sampled loss approaches the worst case from below."""
    shape = Ellipse(semi_axes=(0.05, 0.03))
    grasp = []
    for t, mode in zip((0.3, 2.4, 4.3), modes, strict=True):
        p, angle, kappa = shape.contact_frame(t)
        grasp.append(Contact(position=p, angle=angle, object_curvature=kappa, finger_curvature=80.0,
                             stiffness=(900.0, 400.0), stiffness_angle=math.pi + 0.1, force=(-3.0, 0.0), mode=mode,
                             friction=0.5))
    load = Load(force=(0.0, -1.962), point=(0.0, 0.005))
    budget = error_budget(grasp, load, scale=1e-3, n_samples=4000, seed=1, characteristic_length=0.04)
    assert not budget.repeated and budget.n_invalid == 0
    assert budget.worst_case_loss > 0
    assert budget.mc_loss_max <= budget.worst_case_loss * (1 + 1e-3)
    assert budget.mc_linearization_error <= 1e-2 * budget.worst_case_loss
    # the sampled std of a sum of independent uniforms: standard error ~ 1.2 % for 4000 samples
    assert budget.mc_loss_std == pytest.approx(budget.predicted_std, rel=0.06)
    assert abs(budget.mc_loss_mean) <= 4 * budget.predicted_std / math.sqrt(4000)
    total = sum(item.contribution for item in budget.items)
    assert total == pytest.approx(budget.worst_case_loss, rel=1e-12)
    assert sum(item.share for item in budget.items) == pytest.approx(1.0, rel=1e-12)
    assert all(a.contribution >= b.contribution for a, b in zip(budget.items, budget.items[1:], strict=False))
    # the first-order budget scales linearly with the tolerances
    full = error_budget(grasp, load, n_samples=0, characteristic_length=0.04)
    assert full.worst_case_loss == pytest.approx(1e3 * budget.worst_case_loss, rel=1e-12)
    assert math.isnan(full.mc_loss_max) and full.n_samples == 0


def test_error_budget_repeated_minimum_is_a_bound():
    """s_x = s_y: lambda_min = 2 s (x and y) is double; the budget flags it and the first-order loss (from the
    cluster-projected derivatives) still bounds every sample."""
    grasp, load = block(sx=300.0, sy=300.0)
    budget = error_budget(grasp, load, tolerances={"stiffness_x": "5%", "stiffness_y": "5%"}, n_samples=1000,
                          seed=2)
    assert budget.repeated and math.isnan(budget.predicted_std) and math.isnan(budget.mc_linearization_error)
    # D dH D of each finger's s_x is v_x v_x^T, of its s_y (0, 1, 1)(0, 1, 1)^T: each projects onto the double
    # pair (x, y) with spectral norm 1, so the bound is sum_j tol_j x 1 = 4 x 15 N/m.
    assert budget.worst_case_loss == pytest.approx(60.0, rel=1e-12)
    assert budget.mc_loss_max <= budget.worst_case_loss


def test_error_budget_invalid_samples_and_tolerance_specs():
    grasp, load = block(fn=0.3)  # force tolerance 0.5 N flips some normal forces
    budget = error_budget(grasp, load, n_samples=300, seed=0)
    assert 0 < budget.n_invalid < 300
    assert budget.tolerances == dict(DEFAULT_TOLERANCES)
    override = error_budget(grasp, load, tolerances={"force_x": 0.1, "fingers[1].force_x": 0.2}, n_samples=0)
    tol = {item.label: item.tolerance for item in override.items}
    assert tol == {"fingers[0].force_x": 0.1, "fingers[1].force_x": 0.2}
    with pytest.raises(graspopt.GraspInputError, match="tolerances"):
        error_budget(grasp, load, tolerances={"stiffness": 1.0})
    with pytest.raises(graspopt.GraspInputError, match="percentage"):
        error_budget(grasp, load, tolerances={"force_x": "0.5 N"})
    with pytest.raises(graspopt.GraspInputError, match=">= 0"):
        error_budget(grasp, load, tolerances={"force_x": -1.0})
    with pytest.raises(graspopt.GraspInputError, match="n_samples"):
        error_budget(grasp, load, n_samples=-1)
    with pytest.raises(graspopt.GraspInputError, match="scale"):
        error_budget(grasp, load, scale=float("nan"))
    data = json.loads(json.dumps(budget.to_dict(), allow_nan=False))
    assert data["monte_carlo"]["n_invalid"] == budget.n_invalid
    assert "Monte Carlo" in budget.to_text()


def test_tolerance_labels_read_the_key_path_and_the_older_spelling_alike():
    """Row labels are key paths (fingers[k].name); a tolerance keyed finger[k].name means the same row."""
    from graspopt.problem import initial_contacts
    from graspopt.problem_file import load_problem

    problem = load_problem(os.path.join(os.path.dirname(__file__), "..", "problems", "block.toml"))
    contacts = initial_contacts(problem)
    new = error_budget(contacts, problem.load, tolerances={"fingers[0].force_x": 0.3}, n_samples=0)
    old = error_budget(contacts, problem.load, tolerances={"finger[0].force_x": 0.3}, n_samples=0)
    assert new.worst_case_loss == old.worst_case_loss > 0
    with pytest.raises(graspopt.GraspInputError, match=r"fingers\[0\]\.force_x"):
        error_budget(contacts, problem.load, tolerances={"fingers[0].nonsense": 0.3}, n_samples=0)
