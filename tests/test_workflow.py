"""The workflow of the command line on every catalog problem: solve -> design.toml -> analyze -> certify -> compare
-> plot, each command reading the files of the one before and writing only its own.

The checks are independent of the code that wrote the files: the stored design is evaluated again with the closed
forms of :mod:`graspopt.mechanics` (G, H, eigenvalues of D H D), the certificate is a global optimum at the same
locations (its value is >= the NLP's), and no command changes a file another command wrote.
"""

from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path

import numpy as np
import pytest

from graspopt import cli, load_problem
from graspopt.conventions import scaled_stiffness
from graspopt.mechanics import grasp_gradient_hessian
from graspopt.problem import characteristic_length, initial_contacts
from graspopt.result import SolveResult
from graspopt.results_io import COMMAND_FILES, SCHEMA_VERSION, UNITS, read_json

ROOT = Path(__file__).resolve().parents[1]
CATALOG = sorted((ROOT / "problems").glob("*.toml"))

PNG = b"\x89PNG\r\n\x1a\n"


def graspopt(*args) -> int:
    return cli.main([str(a) for a in args])


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def keys(data, prefix=""):
    """Every key path of a JSON document (dict keys; list items as [])."""
    if isinstance(data, dict):
        for k, v in data.items():
            yield f"{prefix}.{k}" if prefix else k
            yield from keys(v, f"{prefix}.{k}" if prefix else k)
    elif isinstance(data, list):
        for v in data:
            yield from keys(v, f"{prefix}[]")


def test_the_catalog_is_there():
    assert len(CATALOG) >= 7 and all("hard" not in p.parts for p in CATALOG)


@pytest.mark.slow
@pytest.mark.parametrize("source", CATALOG, ids=[p.stem for p in CATALOG])
def test_solve_design_analyze_certify_compare_plot(source, tmp_path, capsys):
    out = tmp_path / "run"
    assert graspopt("solve", source, "--out", out, "--multistart", 2, "--no-plot", "--quiet") in (0, 1)
    result = SolveResult.from_dict(read_json(out / "result.json"))
    assert result.success, (source.name, result.status, result.diagnosis)
    written = {name: digest(out / name) for name in COMMAND_FILES["solve"]}

    # design.toml: a valid problem file, every value fixed at the optimum
    design = load_problem(out / "design.toml")
    assert design.name == f"{result.problem.name}_design"
    for finger, contact, t in zip(design.fingers, result.contacts, result.locations, strict=True):
        for var in (finger.location, finger.stiffness_angle, finger.stiffness, finger.force):
            assert var is None or not var.is_free
        assert finger.stiffness.value == contact.stiffness and finger.force.value == contact.force
        assert finger.stiffness_angle.value == (contact.stiffness_angle,)
        assert (finger.location is None and t is None) or finger.location.value == (t,)
    # ... whose grasp, evaluated by the closed forms, is the optimum's
    contacts = initial_contacts(design)
    G, H = grasp_gradient_hessian(contacts, design.load)
    L = characteristic_length(design)
    assert L == pytest.approx(result.characteristic_length, rel=1e-12)
    np.testing.assert_allclose(np.linalg.eigvalsh(scaled_stiffness(H, L)), result.eigenvalues, rtol=1e-8,
                               atol=1e-8 * abs(result.eigenvalues).max())

    # analyze the saved result: the optimized design (next to the result)
    assert graspopt("analyze", out / "result.json", "--no-plot", "--quiet") == 0
    analysis = read_json(out / "analysis.json")
    assert analysis["analysis"]["problem"] == design.name
    assert analysis["analysis"]["free_variables"] == []  # the design, not the problem's initial values
    assert analysis["analysis"]["min_eigenvalue"] == pytest.approx(result.min_eigenvalue, rel=1e-8)
    assert analysis["analysis"]["sensitivities"] is not None and analysis["analysis"]["error_budget"] is not None

    # the SDP certificate at the optimum's locations: a global optimum, so not below the NLP's value
    status = graspopt("certify", out / "result.json", "--quiet")
    certificate = read_json(out / "certificate.json")
    assert status == (0 if certificate["success"] else 1)
    if certificate["success"]:
        assert certificate["nlp_value"] == pytest.approx(result.min_eigenvalue, rel=1e-12)
        assert certificate["gap"] >= -1e-5
        assert certificate["min_eigenvalue"] >= result.min_eigenvalue * (1 - 1e-5)

    # compare the design (every value fixed: the design as given keeps its value)
    assert graspopt("compare", out / "design.toml", "--out", out / "cmp", "--no-plot", "--quiet") == 0
    comparison = read_json(out / "cmp" / "compare.json")
    as_given = comparison["compare"]["designs"]["as_given"]
    if as_given["success"]:
        assert as_given["min_eigenvalue"] == pytest.approx(result.min_eigenvalue, rel=1e-6)

    # plot redraws every file
    for name, stem in (("result.json", "grasp"), ("analysis.json", "analysis_grasp"),
                       ("cmp/compare.json", "compare_designs")):
        assert graspopt("plot", out / name, "--out", out / "figs", "--quiet") == 0, name
        assert (out / "figs" / f"{stem}.png").read_bytes()[:8] == PNG

    # no command changed another's files
    assert {name: digest(out / name) for name in COMMAND_FILES["solve"]} == written
    assert (out / "analysis_problem.toml").exists() and (out / "certificate.md").exists()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    capsys.readouterr()


def solved(tmp_path: Path, source: Path = ROOT / "problems" / "flagship.toml", *extra) -> Path:
    out = tmp_path / "run"
    assert graspopt("solve", source, "--out", out, "--multistart", 2, "--no-plot", "--quiet", *extra) == 0
    return out


def test_one_spelling_across_result_analysis_and_compare(tmp_path):
    out = solved(tmp_path)
    assert graspopt("analyze", out / "result.json", "--no-plot", "--quiet") == 0
    assert graspopt("compare", out / "design.toml", "--out", out, "--no-plot", "--quiet") == 0
    documents = {"result": read_json(out / "result.json"), "analysis": read_json(out / "analysis.json")["analysis"],
                 "compare": read_json(out / "compare.json")["compare"]}
    unit_suffix = re.compile(r"_(N_per_m|N|m|rad|s|Nm)$")
    for name, doc in documents.items():
        assert doc["schema_version"] == SCHEMA_VERSION, name
        assert doc["units"] == UNITS, name
        all_keys = set(keys(doc))
        assert not {k for k in all_keys if unit_suffix.search(k.rsplit(".", 1)[-1])}, name
        # a problem is always in the problem-file schema: init/min/max, never value/lower/upper
        assert not {k for k in all_keys if k.rsplit(".", 1)[-1] in ("lower", "upper")}, name
    # the same quantities under the same keys
    result, analysis, compare = documents["result"], documents["analysis"], documents["compare"]
    for key in ("min_eigenvalue", "eigenvalues", "characteristic_length", "equilibrium_residual", "scaled_H", "H"):
        assert key in result and key in analysis, key
    assert "characteristic_length" in compare
    assert {"min_eigenvalue", "eigenvalues", "sliding_margins"} <= set(
        compare["designs"]["as_given"]["evaluations"]["rolling"])
    finger_keys = {"finger", "mode", "position", "angle", "stiffness", "force", "sliding_margin"}
    assert finger_keys <= set(result["fingers"][0]) and finger_keys <= set(analysis["fingers"][0])
    for a, b in zip(result["fingers"], analysis["fingers"], strict=True):
        for key in ("position", "stiffness", "force"):
            np.testing.assert_allclose(a[key], b[key], rtol=1e-12, atol=1e-15)
        assert a["angle"] == pytest.approx(b["angle"], abs=1e-12)
    assert all(k in UNITS for k in finger_keys - {"finger", "mode"})


def test_result_json_carries_what_a_user_looks_for(tmp_path):
    source = ROOT / "problems" / "flagship.toml"
    out = solved(tmp_path, source, "--seed", 4)
    data = read_json(out / "result.json")
    from graspopt import __version__

    assert data["graspopt_version"] == __version__ and data["seed"] == 4 and data["multistart_starts"] == 2
    assert data["multistart"]["n_starts"] == 2 and {"total", "solve"} <= set(data["timings"])
    problem = load_problem(source)
    assert len(data["fingers"]) == len(problem.fingers)
    for i, (v, c) in enumerate(zip(data["fingers"], data["contacts"], strict=True)):
        assert -math.pi < v["angle"] <= math.pi and -math.pi < v["stiffness_angle"] <= math.pi
        # the wrapped angles are the contact's angles up to whole turns
        for wrapped, raw in ((v["angle"], c["angle"]), (v["stiffness_angle"], c["stiffness_angle"])):
            turns = (raw - wrapped) / (2 * math.pi)
            assert turns == pytest.approx(round(turns), abs=1e-12)
        assert v["location_unit"] == "rad"  # an ellipse: angle-like parameter
        free = set(v["free"])
        spec = problem.fingers[i]
        assert (f"fingers[{i}].location" in free) == spec.location.is_free
        assert (f"fingers[{i}].stiffness_angle" in free) == spec.stiffness_angle.is_free
    # the active constraints with their multipliers (the same numbers as the NLP's table)
    assert list(data["active_multipliers"]) == data["active_constraints"]
    for name, value in data["active_multipliers"].items():
        assert value == data["multipliers"].get(name, data["multipliers"].get(f"bound:{name}"))
    # the wrench-space quality of the optimum, from the stored contacts and the fingers' coefficients
    from graspopt.model import Contact
    from graspopt.quality import grasp_quality

    q = grasp_quality([Contact.from_dict(c) for c in data["contacts"]], [f.friction for f in problem.fingers],
                      characteristic_length=data["characteristic_length"])
    assert data["quality"]["epsilon_l1"] == pytest.approx(q.epsilon_l1, rel=1e-12)
    assert data["quality"]["force_closure"] == q.force_closure


def test_a_free_stiffness_angle_and_arc_length_locations(tmp_path):
    """block.toml on a rounded rectangle (location in m), with a free stiffness angle set on the command line."""
    out = tmp_path / "run"
    status = graspopt("solve", ROOT / "problems" / "block.toml", "--out", out, "--no-plot", "--quiet",
                      "--set", "fingers[0].stiffness_angle={init = 3.0, min = 2.5, max = 3.5}")
    assert status == 0
    data = read_json(out / "result.json")
    assert [v["location_unit"] for v in data["fingers"]] == ["m", "m"]
    assert "fingers[0].stiffness_angle" in data["fingers"][0]["free"]
    assert 2.5 - 1e-9 <= data["contacts"][0]["stiffness_angle"] <= 3.5 + 1e-9
    report = (out / "report.md").read_text()
    assert f"{data['fingers'][0]['location']:.6g} m" in report
    assert "phi (rad)" in report and "stable" in report and "seed 0, multistart 1" in report
    design = load_problem(out / "design.toml")
    assert design.fingers[0].stiffness_angle.value == (data["contacts"][0]["stiffness_angle"],)


def test_solve_certify_reports_the_gap(tmp_path, capsys):
    out = tmp_path / "run"
    assert graspopt("solve", ROOT / "problems" / "paper_two_fingers.toml", "--out", out, "--no-plot",
                    "--certify", "--json") == 0
    import json

    summary = json.loads(capsys.readouterr().out)
    certificate = read_json(out / "certificate.json")
    assert summary["certificate"]["gap"] == certificate["gap"]
    assert certificate["gap"] == pytest.approx(
        (certificate["min_eigenvalue"] - certificate["nlp_value"]) / abs(certificate["min_eigenvalue"]), rel=1e-9)
    assert "SDP certificate" in (out / "report.md").read_text()


def test_inputs_that_are_not_results_are_refused(tmp_path, capsys):
    bad = tmp_path / "r.json"
    bad.write_text('{"a": 1}')
    for command in ("analyze", "compare", "certify"):
        assert graspopt(command, bad, "--out", tmp_path / "o") == 2
        assert "not a graspopt result" in capsys.readouterr().err
    assert graspopt("certify", tmp_path / "missing.json") == 2
    assert "file not found" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
