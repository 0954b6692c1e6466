"""Robust design (graspopt.robust, graspopt.tolerances, docs/robust.md).

The independent reference of every check here is the energy reference (:mod:`graspopt.energy`, CasADi AD of the
potential energy built from the frames): the deviated contacts are written by hand in this file (a location
deviation moves the contact along the object's local circle, eq. (3)), their H comes from the energy, and the
worst case over the box is searched here by dense sampling (all box vertices plus uniform samples, seeds the
solver never uses).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import contacts
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import graspopt
from graspopt import energy
from graspopt.compare import compare_robust
from graspopt.energy import grasp_energy_derivatives
from graspopt.model import Contact, GraspInputError, Load
from graspopt.problem import Constraints, FingerSpec, Problem, SolverOptions, Variable
from graspopt.problem_file import (
    ProblemFileError,
    load_problem_file,
    problem_from_dict,
    problem_from_toml,
    problem_to_toml,
)
from graspopt.robust import design_values, deviated_stiffness
from graspopt.robust_plots import plot_robust_distributions
from graspopt.shapes import Ellipse
from graspopt.tolerances import RobustSpec, tolerance_box

ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent
CATALOG = ROOT / "problems" / "robust_top_heavy.toml"
FIELDS = ("object_curvature", "finger_curvature", "stiffness_x", "stiffness_y", "stiffness_angle", "force_x",
          "force_y", "location_object")


# ------------------------------------------------------------------------------ the reference, written here

def nominal_value(c: Contact, name: str) -> float:
    return {"object_curvature": c.object_curvature, "finger_curvature": c.finger_curvature,
            "stiffness_x": c.stiffness[0], "stiffness_y": c.stiffness[1], "stiffness_angle": c.stiffness_angle,
            "force_x": c.force[0], "force_y": c.force[1], "location_object": 0.0}[name]


def half_widths(tolerances: dict, contacts) -> list[tuple[int, str, float]]:
    """(finger, name, signed half-width) of every toleranced parameter: "p%" of the nominal value or absolute
    (name-level tolerances only, as in the problems of this file). The deviation at u in [-1, 1] is width * u (the
    interval nominal +- |width|; a negative nominal value flips u, the convention of graspopt.tolerances)."""
    rows = []
    for k, c in enumerate(contacts):
        for name in FIELDS:
            if name not in tolerances or (name == "force_y" and c.mode == "sliding"):
                continue
            spec = tolerances[name]
            width = float(spec[:-1]) / 100 * nominal_value(c, name) if isinstance(spec, str) else float(spec)
            if (float(spec[:-1]) if isinstance(spec, str) else width) > 0:  # a relative row stays at nominal 0
                rows.append((k, name, width))
    return rows


def deviated_contact(c: Contact, d: dict[str, float]) -> Contact:
    """The contact after deviations d (name -> delta). A location deviation a moves the contact point along the
    object's local circle of curvature kappa_o (L_o = L_f turned by pi, eq. (3)) and turns the frame by
    kappa_o a; the curvature used is the deviated one."""
    ko = c.object_curvature + d.get("object_curvature", 0.0)
    kf = c.finger_curvature + d.get("finger_curvature", 0.0)
    a = d.get("location_object", 0.0)
    if ko != 0.0:
        local = np.array([(math.cos(ko * a) - 1.0) / ko, math.sin(ko * a) / ko])
    else:
        local = np.array([0.0, a])
    th = c.angle + math.pi
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    position = np.asarray(c.position) + R @ local
    fy = 0.0 if c.mode == "sliding" else c.force[1] + d.get("force_y", 0.0)
    return Contact(position=(float(position[0]), float(position[1])), angle=c.angle + ko * a, object_curvature=ko,
                   finger_curvature=kf, stiffness=(c.stiffness[0] + d.get("stiffness_x", 0.0),
                                                   c.stiffness[1] + d.get("stiffness_y", 0.0)),
                   force=(c.force[0] + d.get("force_x", 0.0), fy),
                   stiffness_angle=c.stiffness_angle + d.get("stiffness_angle", 0.0), mode=c.mode,
                   friction=c.friction)


def energy_min_eigenvalue(contacts, load, L_c: float) -> float:
    _, H = grasp_energy_derivatives(contacts, load)
    D = np.diag([1.0, 1.0, 1.0 / L_c])
    return float(np.linalg.eigvalsh(D @ H @ D)[0])


def batched_energy_min_eigenvalues(contact_rows, load, L_c: float) -> np.ndarray:
    """lambda_min(D H D) of many grasps (a list over samples of lists of contacts) from the energy reference,
    evaluated in one batched call of its CasADi function (rolling: U_ee; sliding: U_ee - U_es U_se / U_ss at the
    contact, s = 0 and f_y = 0; load: U_e's AD Hessian, F . q in H_33)."""
    _, derivs = energy._energy_functions()
    n_samples, n = len(contact_rows), len(contact_rows[0])
    params = np.array([[*c.position, c.angle, c.object_curvature, c.finger_curvature, *c.stiffness,
                        c.stiffness_angle, *c.force] for row in contact_rows for c in row]).T
    batch = derivs.map(params.shape[1])
    _, _, hess = batch(np.zeros((3, params.shape[1])), np.zeros((1, params.shape[1])), params)
    hess = np.asarray(hess).reshape(4, params.shape[1], 4).transpose(1, 0, 2)  # 4 x (4 N) -> N x 4 x 4
    sliding = np.array([c.mode == "sliding" for row in contact_rows for c in row])
    H = hess[:, :3, :3].copy()
    Ues, Uss = hess[:, :3, 3], hess[:, 3, 3]
    H[sliding] -= Ues[sliding, :, None] * Ues[sliding, None, :] / Uss[sliding, None, None]
    H = H.reshape(n_samples, n, 3, 3).sum(axis=1)
    _, He = energy.grasp_energy_derivatives([], load)
    D = np.diag([1.0, 1.0, 1.0 / L_c])
    return np.linalg.eigvalsh(D @ (H + He) @ D)[:, 0]


def reference_worst_case(problem, result, *, n_uniform=400, seed=12345, max_vertices=4096):
    """Smallest energy-reference lambda_min over the box's vertices (all when <= max_vertices, else random ones) and
    uniform samples; returns (value, number of points)."""
    rows = half_widths(dict(problem.robust.tolerances), result.contacts)
    P = len(rows)
    rng = np.random.default_rng(seed)
    if 2 ** P <= max_vertices:
        V = np.array(np.meshgrid(*[[-1.0, 1.0]] * P, indexing="ij")).reshape(P, -1).T
    else:
        V = rng.choice((-1.0, 1.0), size=(max_vertices, P))
    U = np.vstack([V, rng.uniform(-1.0, 1.0, size=(n_uniform, P))])
    grasps = []
    for u in U:
        deltas = [dict() for _ in result.contacts]
        for (k, name, width), x in zip(rows, u, strict=True):
            deltas[k][name] = width * x
        grasps.append([deviated_contact(c, d) for c, d in zip(result.contacts, deltas, strict=True)])
    lam = batched_energy_min_eigenvalues(grasps, problem.load, result.characteristic_length)
    return float(lam.min()), len(U)


def random_problem(seed: int, tolerances=None) -> Problem:
    """A random 3-finger ellipse problem (a frictionless finger half of the time), free locations, stiffnesses and
    forces, gravity with a random load point, a random stiffness budget."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.03, 0.06)
    b = rng.uniform(0.02, a)
    base = rng.uniform(0, 2 * math.pi)
    modes = ["sliding" if rng.random() < 0.5 else "rolling", "rolling", "rolling"]
    fingers = []
    for k in range(3):
        t0 = base + 2 * math.pi * k / 3
        fingers.append(FingerSpec(stiffness=Variable.free((400.0, 400.0), (50.0, 50.0), (2000.0, 2000.0)),
                                  force=Variable.free((-1.5, 0.0), (-10.0, -5.0), (-0.1, 5.0)),
                                  location=Variable.free(t0, t0 - 1.0, t0 + 1.0), mode=modes[k],
                                  tip_curvature=float(rng.uniform(50, 200))))
    mass = rng.uniform(0.1, 1.0)
    tolerances = tolerances or {"stiffness_x": "10%", "stiffness_y": "10%", "finger_curvature": "20%",
                                "location_object": 0.001}
    return Problem(fingers=tuple(fingers), shape=Ellipse(semi_axes=(a, b)),
                   load=Load(force=(0.0, -9.81 * mass), point=(0.0, float(rng.uniform(-0.02, 0.08)))),
                   constraints=Constraints(min_normal_force=0.1, stiffness_budget=float(rng.uniform(1500, 4000))),
                   solver=SolverOptions(multistart=4, seed=0), name=f"random-{seed}",
                   robust=RobustSpec(tolerances=tolerances, n_samples=500))


# ----------------------------------------------------------------------------- the code's deviated mechanics

@pytest.mark.parametrize("seed", range(4))
def test_deviated_stiffness_is_the_energy_reference(seed):
    """D H D of the deviated grasp (the scalar code the NLPs use) = energy reference at hand-deviated contacts."""
    rng = np.random.default_rng(seed)
    contacts = []
    for k in range(3):
        mode = "sliding" if k == seed % 3 else "rolling"
        th = rng.uniform(-math.pi, math.pi)
        contacts.append(Contact(position=tuple(rng.uniform(-0.05, 0.05, 2)), angle=th,
                                object_curvature=float(rng.choice([0.0, rng.uniform(5, 60), -rng.uniform(5, 20)])),
                                finger_curvature=float(rng.uniform(50, 150)),
                                stiffness=tuple(rng.uniform(100, 2000, 2)), force=(float(rng.uniform(-8, -0.5)),
                                                                                   0.0 if mode == "sliding" else
                                                                                   float(rng.uniform(-2, 2))),
                                stiffness_angle=float(rng.uniform(-math.pi, math.pi)), mode=mode))
    load = Load(force=(0.3, -4.0), point=(0.01, 0.03), moment=0.02)
    tolerances = {"stiffness_x": "10%", "stiffness_y": 50.0, "finger_curvature": "20%", "object_curvature": 3.0,
                  "stiffness_angle": 0.05, "force_x": 0.2, "force_y": "30%", "location_object": 0.002}
    modes = tuple(c.mode for c in contacts)
    box = tolerance_box(RobustSpec(tolerances=tolerances), modes)
    rows = half_widths(tolerances, contacts)
    assert [(r.finger, r.name) for r in box] == [(k, n) for k, n, _ in rows]
    U = rng.uniform(-1, 1, size=(6, len(box)))
    L_c = 0.04
    M, margins, valid = deviated_stiffness(design_values(contacts), modes, (*load.force, *load.point, load.moment),
                                           L_c, box, U)
    for s, u in enumerate(U):
        deltas = [dict() for _ in contacts]
        for (k, name, width), x in zip(rows, u, strict=True):
            deltas[k][name] = width * x
        dev = [deviated_contact(c, d) for c, d in zip(contacts, deltas, strict=True)]
        _, H = grasp_energy_derivatives(dev, load)
        D = np.diag([1.0, 1.0, 1.0 / L_c])
        ref = D @ H @ D
        assert np.max(np.abs(M[s] - ref)) <= 1e-8 * np.max(np.abs(ref))
        # s'22 (eq. (20)) of the sliding finger, by hand
        (c,) = [c for c in dev if c.mode == "sliding"]
        phi = c.stiffness_angle
        s22 = (c.stiffness[0] * math.sin(phi) ** 2 + c.stiffness[1] * math.cos(phi) ** 2
               + c.object_curvature * c.finger_curvature / (c.object_curvature + c.finger_curvature) * c.force[0])
        assert margins[s, 0] == pytest.approx(s22, rel=1e-10, abs=1e-9)


def test_batched_reference_is_the_one_by_one_reference(catalog):
    problem, robust, _ = catalog
    grasps = [robust.contacts, [deviated_contact(c, {"location_object": 0.002, "stiffness_angle": -0.01})
                                for c in robust.contacts]]
    lam = batched_energy_min_eigenvalues(grasps, problem.load, robust.characteristic_length)
    for value, grasp in zip(lam, grasps, strict=True):
        assert value == pytest.approx(energy_min_eigenvalue(grasp, problem.load, robust.characteristic_length),
                                      rel=1e-12)
    assert lam[0] == pytest.approx(robust.min_eigenvalue, rel=1e-9)


@given(st.lists(contacts(), min_size=1, max_size=3),
       st.lists(st.floats(-1.0, 1.0), min_size=24, max_size=24))
@settings(max_examples=40)
def test_deviated_stiffness_property(grasp, u):
    """Any grasp, any deviation in the box: the code's D H D = the energy reference at hand-deviated contacts."""
    tolerances = {"stiffness_x": "10%", "stiffness_y": 20.0, "finger_curvature": "5%", "stiffness_angle": 0.03,
                  "force_x": "10%", "force_y": 0.1, "location_object": 0.001}
    modes = tuple(c.mode for c in grasp)
    box = tolerance_box(RobustSpec(tolerances=tolerances), modes)
    rows = half_widths(tolerances, grasp)
    U = np.array(u[:len(box)])[None, :]
    load = Load(force=(0.0, -2.0), point=(0.0, 0.01))
    M, margins, valid = deviated_stiffness(design_values(grasp), modes, (*load.force, *load.point, load.moment),
                                           0.05, box, U)
    deltas = [dict() for _ in grasp]
    for (k, name, width), x in zip(rows, U[0], strict=True):
        deltas[k][name] = width * x
    try:
        dev = [deviated_contact(c, d) for c, d in zip(grasp, deltas, strict=True)]
    except GraspInputError:  # the deviation leaves the contact model (K <= 0 or f_x >= 0): the code says invalid
        assert not valid[0]
        return
    assume(all(c.object_curvature + c.finger_curvature > 0.5 and c.force[0] < 0 for c in dev))
    assume(all(m > 1e-6 * max(c.stiffness) for m, c in zip(margins[0], [c for c in dev if c.mode == "sliding"],
                                                             strict=True)))
    assert valid[0]
    _, H = grasp_energy_derivatives(dev, load)
    D = np.diag([1.0, 1.0, 1.0 / 0.05])
    ref = D @ H @ D
    scale = np.max(np.abs(ref)) + max(max(c.stiffness) for c in dev)
    assert np.max(np.abs(M[0] - ref)) <= 1e-8 * scale


# ------------------------------------------------------------------------------------------- the catalog case

@pytest.fixture(scope="module")
def catalog():
    problem = graspopt.load_problem(CATALOG)
    robust = graspopt.solve(problem)
    nominal = graspopt.solve(problem.replace(robust=None))
    return problem, robust, nominal


def test_catalog_robust_optimum_keeps_a_clear_margin(catalog):
    problem, robust, nominal = catalog
    assert robust.success and nominal.success and robust.robust is not None and nominal.robust is None
    info = robust.robust
    ref_robust, n = reference_worst_case(problem, robust)
    ref_nominal, _ = reference_worst_case(problem, nominal)
    assert n == 4096 + 400
    # honest guarantee and better than the ordinary optimum, on the energy reference
    assert ref_robust >= info.worst_case_min_eigenvalue - 1e-6 * abs(info.worst_case_min_eigenvalue)
    assert ref_robust >= ref_nominal
    # the point of the problem: the ordinary optimum loses most of its margin, the robust one keeps a clear margin
    # at a small nominal cost
    assert ref_nominal < 0.5 * nominal.min_eigenvalue
    assert ref_robust > 1.2 * ref_nominal
    assert robust.min_eigenvalue > 0.8 * nominal.min_eigenvalue
    assert info.nominal_design["min_eigenvalue"] == pytest.approx(nominal.min_eigenvalue, rel=1e-9)
    # the verification: every vertex of the 12-parameter box and the samples
    v = info.verification
    assert (v.n_vertices, v.n_samples, v.seed) == (4096, 2000, problem.robust.seed + 1)
    assert info.worst_case_min_eigenvalue <= v.min_eigenvalue <= v.sampled_min_eigenvalue
    assert info.worst_case_min_eigenvalue <= info.epigraph
    assert info.converged and info.n_scenarios >= 1


def test_catalog_worst_deviation_is_real_and_inside_the_box(catalog):
    """At the reported worst deviation the energy reference gives the reported smallest lambda_min."""
    problem, robust, _ = catalog
    info = robust.robust
    rows = half_widths(dict(problem.robust.tolerances), robust.contacts)
    deltas = [dict() for _ in robust.contacts]
    for k, name, width in rows:
        delta = info.worst_deviation[f"fingers[{k}].{name}"]
        assert abs(delta) <= abs(width) * (1 + 1e-12)
        assert info.box[f"fingers[{k}].{name}"] == pytest.approx(abs(width), rel=1e-12)
        deltas[k][name] = delta
    contacts = [deviated_contact(c, d) for c, d in zip(robust.contacts, deltas, strict=True)]
    lam = energy_min_eigenvalue(contacts, problem.load, robust.characteristic_length)
    assert lam == pytest.approx(info.verification.min_eigenvalue, rel=1e-8)


def test_catalog_result_round_trips_through_json(catalog):
    _, robust, _ = catalog
    again = graspopt.SolveResult.from_dict(json.loads(json.dumps(robust.to_dict())))
    assert again.robust.worst_case_min_eigenvalue == robust.robust.worst_case_min_eigenvalue
    assert again.robust.worst_deviation == robust.robust.worst_deviation
    assert again.robust.verification.n_vertices == 4096
    assert again.problem.robust == robust.problem.robust


# ------------------------------------------------------------------------------------------ random problems

@pytest.mark.parametrize("seed", [0, 3, 4, 7])
def test_random_problems_robust_worst_case_is_honest_and_no_worse(seed):
    problem = random_problem(seed)
    robust = graspopt.solve(problem)
    nominal = graspopt.solve(problem.replace(robust=None))
    assert robust.success and nominal.success
    ref_robust, _ = reference_worst_case(problem, robust, n_uniform=500, seed=seed + 100, max_vertices=1024)
    ref_nominal, _ = reference_worst_case(problem, nominal, n_uniform=500, seed=seed + 100, max_vertices=1024)
    reported = robust.robust.worst_case_min_eigenvalue
    assert ref_robust >= reported - 1e-6 * abs(reported)
    assert ref_robust >= ref_nominal - 1e-6 * abs(ref_nominal)
    # the design is still a design of the problem: equilibrium and every constraint at the nominal parameters
    assert max(robust.residual_groups.values()) <= 1e-6


def test_force_tolerances_keep_cones_and_normal_forces_over_the_box():
    """With force tolerances the friction cone and f_min hold at every corner of the force box (hand check)."""
    tol = {"force_x": 0.3, "force_y": 0.3, "stiffness_x": "10%"}
    problem = random_problem(1, tolerances=tol)
    problem = problem.replace(constraints=replace(problem.constraints, min_normal_force=0.2))
    result = graspopt.solve(problem)
    assert result.success
    f_min = problem.constraints.min_normal_force
    for c in result.contacts:
        for sx in (-1, 1):
            fx = c.force[0] + 0.3 * sx
            assert -fx >= f_min - 1e-8
            if c.mode == "rolling":
                for sy in (-1, 1):
                    assert abs(c.force[1] + 0.3 * sy) <= c.friction * -fx + 1e-8
    assert result.robust.verification.min_force_slack >= -1e-8


def test_sliding_margin_holds_over_the_box():
    problem = graspopt.load_problem(CATALOG)
    problem = problem.replace(constraints=replace(problem.constraints, sliding_margin=50.0),
                              robust=replace(problem.robust, tolerances={"stiffness_x": "10%", "stiffness_y": "10%",
                                                                         "stiffness_angle": 0.05}, vertex_limit=10))
    result = graspopt.solve(problem)
    assert result.success
    (k,) = [i for i, f in enumerate(problem.fingers) if f.mode == "sliding"]
    c = result.contacts[k]
    worst = math.inf
    for a in (-1, 1):
        for b in (-1, 1):
            for g in np.linspace(-1, 1, 21):
                sx, sy = c.stiffness[0] * (1 + 0.1 * a), c.stiffness[1] * (1 + 0.1 * b)
                phi = c.stiffness_angle + 0.05 * g
                K = c.object_curvature + c.finger_curvature
                worst = min(worst, sx * math.sin(phi) ** 2 + sy * math.cos(phi) ** 2
                            + c.object_curvature * c.finger_curvature / K * c.force[0])
    assert worst >= 50.0 * (1 - 1e-6)


def test_empty_box_returns_the_nominal_optimum():
    problem = random_problem(3, tolerances={"stiffness_x": 0.0})
    result = graspopt.solve(problem)
    nominal = graspopt.solve(problem.replace(robust=None))
    assert result.robust.n_scenarios == 0 and result.robust.box == {}
    assert result.min_eigenvalue == nominal.min_eigenvalue == result.robust.worst_case_min_eigenvalue


# ------------------------------------------------------------------------------------------- comparison

def test_compare_robust_and_its_figure():
    problem = random_problem(7)
    problem = problem.replace(robust=replace(problem.robust, n_samples=300))
    comparison = compare_robust(problem, multistart=2, seed=0)
    rows = comparison.rows()
    assert rows["robust"]["worst_case_min_eigenvalue"] >= rows["nominal"]["worst_case_min_eigenvalue"]
    for name in ("nominal", "robust"):
        lam = comparison.samples[name]
        assert lam.size + comparison.n_invalid[name] == 300
        assert rows[name]["sample_min"] == lam.min() >= rows[name]["worst_case_min_eigenvalue"] - 1e-9
    data = json.loads(json.dumps(comparison.to_dict()))
    assert data["designs"]["robust"]["worst_case_min_eigenvalue"] == rows["robust"]["worst_case_min_eigenvalue"]
    assert "worst case" in comparison.to_text()
    fig = plot_robust_distributions(comparison)
    (ax,) = fig.axes
    for name in ("nominal", "robust"):
        patches = [p for p in ax.patches if p.get_gid() == f"hist-{name}"]
        assert len(patches) == 1
        lam = comparison.samples[name]
        finite = [r[k] for r in rows.values() for k in ("min_eigenvalue", "worst_case_min_eigenvalue")]
        everything = np.concatenate([comparison.samples["nominal"], comparison.samples["robust"], finite])
        counts = np.histogram(lam, bins=np.linspace(everything.min(), everything.max(), 41))[0]
        xy = patches[0].get_xy()  # the step outline (x edges, y counts), each count on two vertices
        assert np.array_equal(xy[1:2 * len(counts):2, 1], counts) and counts.sum() == lam.size
        lines = {line.get_gid(): line.get_xdata()[0] for line in ax.lines}
        assert lines[f"nominal-{name}"] == rows[name]["min_eigenvalue"]
        assert lines[f"worst-{name}"] == rows[name]["worst_case_min_eigenvalue"]
    import matplotlib.pyplot as plt

    fig2, ax2 = plt.subplots()
    assert plot_robust_distributions(comparison, ax=ax2) is fig2
    plt.close(fig2)


def test_compare_robust_needs_tolerances():
    with pytest.raises(GraspInputError, match="robust"):
        compare_robust(random_problem(0).replace(robust=None))


# --------------------------------------------------------------------------------- specs and problem files

def test_tolerance_box_labels_override_names_and_relative_widths():
    spec = RobustSpec(tolerances={"stiffness_x": "10%", "fingers[1].stiffness_x": 5.0, "finger[2].force_y": 0.1,
                                  "force_y": 0.2, "load.force_y": "1%"})
    box = {r.label: r for r in tolerance_box(spec, ("rolling", "rolling", "sliding"))}
    assert (box["fingers[0].stiffness_x"].absolute, box["fingers[0].stiffness_x"].relative) == (0.0, 0.1)
    assert (box["fingers[1].stiffness_x"].absolute, box["fingers[1].stiffness_x"].relative) == (5.0, 0.0)
    assert box["fingers[0].force_y"].absolute == 0.2 and "fingers[2].force_y" not in box  # sliding: f_y = 0
    assert box["load.force_y"].relative == 0.01
    assert box["fingers[0].stiffness_x"].half_width(-800.0) == pytest.approx(80.0)


@pytest.mark.parametrize("tolerances, key, fragment", [
    ({"stifness_x": "10%"}, "robust.tolerances.stifness_x", "unknown parameter"),
    ({"stiffness_x": "ten%"}, "robust.tolerances.stiffness_x", "not a percentage"),
    ({"stiffness_x": "10"}, "robust.tolerances.stiffness_x", "percentage"),
    ({"force_x": -0.1}, "robust.tolerances.force_x", ">= 0"),
    ({"location_object": "5%"}, "robust.tolerances.location_object", "absolute"),
    ({"fingers[9].force_x": 0.1}, "robust.tolerances.fingers[9].force_x", "does not exist"),
])
def test_bad_tolerances_name_the_key(tolerances, key, fragment):
    data = problem_to_dict_for_file()
    data["robust"] = {"tolerances": tolerances}
    with pytest.raises(ProblemFileError) as info:
        problem_from_dict(data)
    issues = {i.key: i.message for i in info.value.errors}
    assert key in issues and fragment in issues[key], issues


def test_bad_robust_settings_name_the_key():
    data = problem_to_dict_for_file()
    data["robust"] = {"tolerances": {"force_x": 0.1}, "n_samples": -1, "verbose": True}
    with pytest.raises(ProblemFileError) as info:
        problem_from_dict(data)
    keys = {i.key for i in info.value.errors}
    assert {"robust.n_samples", "robust.verbose"} <= keys
    with pytest.raises(GraspInputError, match="robust.tolerances.force_x"):
        RobustSpec(tolerances={"force_x": math.nan})


def problem_to_dict_for_file() -> dict:
    import tomllib

    return tomllib.loads(problem_to_toml(random_problem(0).replace(robust=None)))


def test_robust_table_reads_writes_and_overrides(tmp_path):
    pf = load_problem_file(CATALOG, overrides={"robust.tolerances.stiffness_x": "7%", "robust.n_samples": 100})
    spec = pf.problem.robust
    assert spec.tolerances["stiffness_x"] == "7%" and spec.tolerances["stiffness_y"] == "5%"
    assert spec.n_samples == 100 and spec.vertex_limit == 12
    again = problem_from_toml(problem_to_toml(pf.problem)).problem
    assert again.robust == spec
    path = tmp_path / "p.toml"
    path.write_text(problem_to_toml(pf.problem))
    assert load_problem_file(path).problem.robust == spec


def test_cli_compare_robust_and_solve(tmp_path):
    import os
    import subprocess
    import sys

    problem = random_problem(7)
    problem = problem.replace(robust=replace(problem.robust, n_samples=200),
                              solver=replace(problem.solver, multistart=2))
    path = tmp_path / "robust-case.toml"
    path.write_text(problem_to_toml(problem))
    env = {**os.environ, "MPLBACKEND": "Agg"}

    def run(*args):
        return subprocess.run([sys.executable, "-m", "graspopt", *map(str, args)], capture_output=True, text=True,
                              env=env, timeout=300, cwd=tmp_path)

    proc = run("compare", path, "--robust", "--out", tmp_path / "cmp", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert {p.split("/")[-1] for p in summary["files"]} == {"robust.json", "robust.md", "robust_problem.toml",
                                                              "robust_distributions.png"}
    designs = summary["robust"]["designs"]
    assert designs["robust"]["worst_case_min_eigenvalue"] >= designs["nominal"]["worst_case_min_eigenvalue"]
    proc = run("solve", path, "--out", tmp_path / "solve", "--no-plot", "--set", "robust.tolerances.stiffness_x=5%")
    assert proc.returncode == 0, proc.stderr
    assert "robust: worst-case lambda_min" in proc.stdout
    saved = graspopt.SolveResult.from_dict(json.loads((tmp_path / "solve" / "result.json").read_text()))
    assert saved.robust is not None and saved.problem.robust.tolerances["stiffness_x"] == "5%"
    proc = run("check", path, "--set", "robust.tolerances.stiffness_q=5%")
    assert proc.returncode == 2 and "robust.tolerances.stiffness_q" in proc.stderr and "Traceback" not in proc.stderr
