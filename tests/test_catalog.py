"""The problem catalog (problems/*.toml): every file loads, and the expectation its header documents holds.

Hand formulas are evaluated from the numbers read out of the files themselves (the raw TOML), and compared with
the closed forms (graspopt.grasp_gradient_hessian) at the initial contacts and with the energy reference (AD of
the potential energy). Optimized problems are solved and the result checked from its contacts alone.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from graspopt.energy import grasp_energy_derivatives
from graspopt.mechanics import grasp_gradient_hessian, sliding_margin
from graspopt.optimize import FEASIBILITY_RTOL, solve
from graspopt.problem import characteristic_length, initial_contacts
from graspopt.problem_file import ProblemFileError, load_problem, load_problem_file, problem_from_dict, with_overrides

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
CATALOG = sorted(PROBLEMS.glob("*.toml"))
V_X, V_Z = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])


def raw(name: str) -> dict:
    return tomllib.loads((PROBLEMS / f"{name}.toml").read_text())


def rot(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def scaled_eigenvalues(contacts, problem) -> np.ndarray:
    _, H = grasp_gradient_hessian(contacts, problem.load)
    D = np.diag([1.0, 1.0, 1.0 / characteristic_length(problem)])
    return np.linalg.eigvalsh(D @ H @ D)


def is_study(path: Path) -> bool:
    """Batch-study files (a problem plus a [study] table, docs/batch.md) share the folder; their problem part
    must load too, their study is checked by the batch tests."""
    return "study" in tomllib.loads(path.read_text())


def test_catalog_holds_the_documented_problems():
    problems = [p for p in CATALOG if not is_study(p)]
    names = [load_problem(p).name for p in problems]
    assert {"paper-two-fingers", "block", "flagship", "flagship-sliding", "bean", "four-fingers"} <= set(names)
    assert len(set(names)) == len(names)  # unique names: one results folder each


@pytest.mark.parametrize("path", CATALOG, ids=lambda p: p.stem)
def test_every_catalog_file_loads_and_documents_itself(path):
    pf = load_problem_file(path)
    assert path.read_text().startswith("# "), "each file states in a comment what it demonstrates"
    assert pf.problem.description
    if is_study(path):
        assert isinstance(pf.study, dict)
        return
    assert pf.study is None
    assert pf.problem.name == path.stem.replace("_", "-")
    header = path.read_text().split("\nname = ")[0]
    assert "Expectation" in header, "each problem file states its expectation (checked below)"


# ------------------------------------------------------------------------------------------ paper, Figure 3

def paper_numbers():
    data = raw("paper_two_fingers")
    d, f1 = data["finger_defaults"], data["fingers"][0]
    return dict(s_x=d["stiffness"][0], s_y=d["stiffness"][1], f_x=d["force"][0], kappa_f=d["tip_curvature"],
                kappa_o=f1["object_curvature"], l_x=f1["position"][0])


def test_paper_two_fingers_frames_are_eq_30():
    n = paper_numbers()
    problem = load_problem(PROBLEMS / "paper_two_fingers.toml")
    c1, c2 = initial_contacts(problem)
    np.testing.assert_allclose(rot(c1.angle), -np.eye(2), atol=1e-15)
    np.testing.assert_allclose(rot(c2.angle), np.eye(2), atol=1e-15)
    assert c1.position == (n["l_x"], 0.0) and c2.position == (-n["l_x"], 0.0)
    for c in (c1, c2):
        assert c.stiffness_angle == math.pi and c.stiffness == (n["s_x"], n["s_y"])


def test_paper_two_fingers_stiffness_and_friction_effect():
    """H^fr by hand (eqs. (15), (17) summed over the two mirror contacts) and H^fd = H^fr - H^fs, eq. (31) as
    corrected in docs/conventions.md; its null space is v_x."""
    n = paper_numbers()
    s_x, s_y, f_x, kf, ko, l_x = (n[k] for k in ("s_x", "s_y", "f_x", "kappa_f", "kappa_o", "l_x"))
    K, f_n = ko + kf, -f_x
    s22 = s_y + ko * kf / K * f_x  # eq. (20) with phi = pi
    problem = load_problem(PROBLEMS / "paper_two_fingers.toml")
    rolling = initial_contacts(problem)
    sliding = initial_contacts(problem.with_modes("sliding"))
    G_r, H_r = grasp_gradient_hessian(rolling)
    G_s, H_s = grasp_gradient_hessian(sliding)
    H_r_hand = np.diag([2 * s_x, 2 * s_y, 2 * s_y * l_x**2 + 2 * f_n * (1 / K - l_x)])
    H_fd_hand = (2 / s22) * np.diag([0.0, s_y**2, (kf * f_x / K + s_y * l_x) ** 2])
    scale = np.abs(H_r_hand).max()
    np.testing.assert_allclose(H_r, H_r_hand, rtol=1e-13, atol=1e-13 * scale)
    np.testing.assert_allclose(H_r - H_s, H_fd_hand, rtol=1e-12, atol=1e-12 * scale)
    # the energy reference agrees (AD of the potential, sliding via the slide's Schur complement)
    for contacts, H in ((rolling, H_r), (sliding, H_s)):
        G_e, H_e = grasp_energy_derivatives(contacts)
        np.testing.assert_allclose(H_e, H, rtol=1e-10, atol=1e-10 * scale)
        np.testing.assert_allclose(G_e, 0.0, atol=1e-12 * f_n)
    np.testing.assert_allclose(G_r, 0.0, atol=1e-15 * f_n)
    np.testing.assert_allclose(G_s, 0.0, atol=1e-15 * f_n)
    # null space of H^fd: exactly v_x (s_y l_x != -kappa_f f_x / K for these numbers)
    w, V = np.linalg.eigh(H_r - H_s)
    assert abs(w[0]) < 1e-12 * w[-1] and w[1] > 1e-3 * w[-1]
    np.testing.assert_allclose(np.abs(V[:, 0]), V_X, atol=1e-12)
    # documented: the rolling grasp is stable
    assert np.all(np.linalg.eigvalsh(H_r) > 0)


def test_paper_two_fingers_on_a_disc_turns_freely_when_sliding():
    """With kappa_o = 1/l_x the contacts lie on a disc about the origin: frictionless fingers cannot resist its
    rotation (the energy does not change), so v_z is in the null space of H^fs; rolling keeps it stiff."""
    data = raw("paper_two_fingers")
    l_x = data["fingers"][0]["position"][0]
    disc = with_overrides(data, {"fingers[0].object_curvature": 1 / l_x, "fingers[1].object_curvature": 1 / l_x})
    problem = problem_from_dict(disc)
    _, H_s = grasp_gradient_hessian(initial_contacts(problem.with_modes("sliding")))
    _, H_r = grasp_gradient_hessian(initial_contacts(problem))
    np.testing.assert_allclose(H_s @ V_Z, 0.0, atol=1e-13 * np.abs(H_s).max())
    assert H_r[2, 2] > 0.1 * np.abs(H_r).max() * l_x**2


# ------------------------------------------------------------------------------------------ block (docs/conventions.md)

def block_numbers():
    data = raw("block")
    d = data["finger_defaults"]
    return dict(w=data["object"]["half_size"][0], r=d["tip_radius"], s_x=d["stiffness"][0], s_y=d["stiffness"][1],
                f_n=-d["force"][0])


def test_block_matches_the_cutkosky_kao_formula():
    n = block_numbers()
    w, r, s_x, s_y, f_n = (n[k] for k in ("w", "r", "s_x", "s_y", "f_n"))
    problem = load_problem(PROBLEMS / "block.toml")
    contacts = initial_contacts(problem)
    np.testing.assert_allclose([c.position for c in contacts], [[w, 0.0], [-w, 0.0]], atol=1e-15)
    assert [c.object_curvature for c in contacts] == [0.0, 0.0]  # flat faces
    G, H = grasp_gradient_hessian(contacts, problem.load)
    H_hand = np.diag([2 * s_x, 2 * s_y, 2 * s_y * w**2 + 2 * f_n * (r - w)])
    np.testing.assert_allclose(H, H_hand, rtol=1e-13, atol=1e-13 * 2 * s_x)
    np.testing.assert_allclose(G, 0.0, atol=1e-15 * f_n)
    np.testing.assert_allclose(grasp_energy_derivatives(contacts)[1], H_hand, rtol=1e-10, atol=1e-10 * 2 * s_x)
    assert H_hand[2, 2] > 0 and np.all(np.linalg.eigvalsh(H) > 0)  # documented: stable


def test_block_without_tangential_springs_is_unstable_since_r_lt_w():
    """Cutkosky & Kao: as s_y -> 0 only 2 f_n (r - w) < 0 remains (r = 10 mm < w = 30 mm)."""
    n = block_numbers()
    soft = problem_from_dict(with_overrides(raw("block"), {"finger_defaults.stiffness": [n["s_x"], 1e-3]}))
    _, H = grasp_gradient_hessian(initial_contacts(soft))
    expected = 2 * 1e-3 * n["w"] ** 2 + 2 * n["f_n"] * (n["r"] - n["w"])
    assert expected < 0
    np.testing.assert_allclose(H[2, 2], expected, rtol=1e-12)
    assert np.linalg.eigvalsh(H)[0] < 0


# ------------------------------------------------------------------------------------------ optimized problems

def check_solved(result, problem):
    """Success, and what the result claims checked from its contacts alone."""
    assert result.success and result.status in ("optimal", "acceptable"), result.message
    contacts = result.contacts
    assert [c.mode for c in contacts] == [f.mode for f in problem.fingers]
    G, _ = grasp_gradient_hessian(contacts, problem.load)
    L = characteristic_length(problem)
    force_scale = sum(math.hypot(*c.force) for c in contacts) + math.hypot(*problem.load.force)
    assert np.max(np.abs(G * [1, 1, 1 / L])) <= 1e-6 * force_scale  # equilibrium
    eig = scaled_eigenvalues(contacts, problem)
    np.testing.assert_allclose(eig, result.eigenvalues, rtol=1e-9, atol=1e-9 * np.abs(eig).max())
    assert eig[0] > 0  # stable
    cons = problem.constraints
    s_total = sum(sum(c.stiffness) for c in contacts)
    # lambda_min <= (H11 + H22)/2 = sum(s_x + s_y)/2: forces and load only enter H_33
    assert eig[0] <= s_total / 2 * (1 + 1e-9)
    # constraints hold to the optimizer's documented feasibility tolerance, relative to the bound
    rtol = FEASIBILITY_RTOL
    if cons.stiffness_budget is not None:
        assert s_total <= cons.stiffness_budget * (1 + rtol)
    if cons.force_budget is not None:
        assert sum(-c.force[0] for c in contacts) <= cons.force_budget * (1 + rtol)
    for c, finger in zip(contacts, problem.fingers, strict=True):
        assert -c.force[0] >= cons.min_normal_force * (1 - rtol)
        if c.mode == "sliding":
            assert c.force[1] == 0.0
            assert sliding_margin(c) >= cons.sliding_margin * (1 - rtol)
        else:
            assert abs(c.force[1]) <= finger.friction * -c.force[0] * (1 + rtol)
    return eig[0]


@pytest.fixture(scope="module")
def flagship_results():
    out = {}
    for name in ("flagship", "flagship_sliding"):
        problem = load_problem(PROBLEMS / f"{name}.toml")
        out[name] = (problem, solve(problem))
    return out


def test_flagship_is_the_optimizers_flagship():
    examples = pytest.importorskip("graspopt.examples")
    problem = load_problem(PROBLEMS / "flagship.toml")
    reference = examples.flagship_problem()
    assert dataclasses.replace(problem, source=None) == reference
    twin = load_problem(PROBLEMS / "flagship_sliding.toml")
    assert dataclasses.replace(twin, source=None, name=reference.name, description=reference.description) \
        == reference.with_modes("sliding")


def test_flagship(flagship_results):
    problem, result = flagship_results["flagship"]
    lam = check_solved(result, problem)
    budget = problem.constraints.stiffness_budget
    assert lam <= budget / 2 * (1 + 1e-9)
    # documented: the frictionless finger makes it a trade-off, below the all-rolling bound budget / 2
    assert lam < budget / 2 * (1 - 1e-3)
    assert sum(sum(c.stiffness) for c in result.contacts) == pytest.approx(budget, rel=1e-6)  # budget active


def test_flagship_sliding_twin_does_no_better(flagship_results):
    problem_r, result_r = flagship_results["flagship"]
    problem_s, result_s = flagship_results["flagship_sliding"]
    lam_s = check_solved(result_s, problem_s)
    lam_r = result_r.min_eigenvalue
    assert lam_s <= lam_r * (1 + 1e-6)
    # eq. (24): the same design with its fingers rolling is at least as stiff (H^fr - H^fs = X X^T / s'22 >= 0)
    rolled = [c.replace(mode="rolling") for c in result_s.contacts]
    assert scaled_eigenvalues(rolled, problem_s)[0] >= lam_s * (1 - 1e-9)


def test_bean_has_a_concave_contact_and_a_stable_optimum():
    problem = load_problem(PROBLEMS / "bean.toml")
    kappa_o = problem.shape.curvature(problem.fingers[0].location.value[0])
    assert kappa_o < 0 and kappa_o + problem.fingers[0].tip_curvature > 0
    contact = initial_contacts(problem)[0]
    assert contact.object_curvature == pytest.approx(kappa_o, rel=1e-12)
    # a 40 mm tip (kappa_f = 25 1/m) cannot touch the dent at one point: rejected, naming the finger's key
    with pytest.raises(ProblemFileError) as info:
        problem_from_dict(with_overrides(raw("bean"), {"finger_defaults.tip_radius": 0.04}))
    assert [e.key for e in info.value.errors] == ["fingers[0].tip_radius"]
    assert 1 / 0.04 < -kappa_o
    result = solve(problem)
    check_solved(result, problem)
    assert result.contacts[0].object_curvature < 0


def test_four_fingers():
    problem = load_problem(PROBLEMS / "four_fingers.toml")
    assert [f.mode for f in problem.fingers] == ["rolling", "sliding", "rolling", "sliding"]
    # the weight above the centre destabilizes: H_e,33 = F . q < 0
    assert np.dot(problem.load.force, problem.load.point) < 0
    check_solved(solve(problem), problem)
