"""Problem files (graspopt.problem_file): the schema, every class of bad input, the TOML writer."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspopt.model import GraspInputError, Load
from graspopt.problem import Constraints, FingerSpec, Problem, SolverOptions, Variable, initial_contacts
from graspopt.problem_file import (
    FileIssue,
    ProblemFile,
    ProblemFileError,
    load_problem,
    load_problem_file,
    problem_file_from_dict,
    problem_from_dict,
    problem_from_toml,
    problem_to_file_dict,
    problem_to_toml,
    with_overrides,
)
from graspopt.shapes import Ellipse

ROOT = Path(__file__).resolve().parents[1]

ELLIPSE_FILE = """
name = "ellipse-three-fingers"
description = "test"
[object]
shape = "ellipse"
semi_axes = [0.05, 0.03]
characteristic_length = 0.04
[load]
force = [0.0, -1.962]
point = [0.0, 0.0]
moment = 0.0
[finger_defaults]
mode = "rolling"
friction = 0.5
tip_curvature = 100.0
stiffness_angle = 3.141592653589793
[[fingers]]
location = 0.0
stiffness = [1000.0, 800.0]
force = [-5.0, 0.0]
[[fingers]]
location = { init = 2.1, min = 1.6, max = 2.6 }
stiffness = { init = [500, 500], min = [100, 100], max = [2000, 2000] }
force = { init = [-3, 0], min = [-20, -20], max = [-0.5, 20] }
[[fingers]]
location = 4.2
stiffness = [700.0, 600.0]
force = [-4.0, 1.0]
tip_radius = 0.02
friction = 0.8
stiffness_angle = { init = 3.0, min = 2.5, max = 3.5 }
[constraints]
min_normal_force = 0.5
stiffness_budget = 6000.0
force_budget = 30.0
sliding_margin = 10.0
min_contact_distance = 0.02
[solver]
multistart = 20
seed = 0
"""

FRAME_FILE = """
name = "frames"
[finger_defaults]
stiffness = [1000.0, 500.0]
force = [-5.0, 0.0]
[[fingers]]
position = [0.05, 0.0]
angle = 3.141592653589793
object_curvature = 10.0
[[fingers]]
position = [-0.05, 0.0]
angle = 0.0
"""


def parse(text: str, source: str = "test.toml") -> ProblemFile:
    return problem_from_toml(text, source=source)


def errors_of(text: str | dict) -> list[FileIssue]:
    with pytest.raises(ProblemFileError) as info:
        if isinstance(text, str):
            parse(text)
        else:
            problem_file_from_dict(text, source="test.toml")
    return info.value.errors


def keys_of(text: str | dict) -> list[str]:
    return [e.key for e in errors_of(text)]


def top(text: str, line: str) -> str:
    """Insert a top-level key (before the first table)."""
    return edit(text, 'name = "frames"', f'name = "frames"\n{line}')


def edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


# ----------------------------------------------------------------------------------------------- valid files

def test_ellipse_file_maps_every_key():
    problem = parse(ELLIPSE_FILE).problem
    assert problem.name == "ellipse-three-fingers" and problem.description == "test"
    assert problem.shape == Ellipse((0.05, 0.03))
    assert problem.characteristic_length == 0.04
    assert problem.load == Load((0.0, -1.962), (0.0, 0.0), 0.0)
    f0, f1, f2 = problem.fingers
    assert f0.location == Variable.fixed(0.0) and not f0.location.is_free
    assert f0.stiffness == Variable.fixed((1000.0, 800.0))
    assert f0.mode == "rolling" and f0.friction == 0.5 and f0.tip_curvature == 100.0
    assert f0.stiffness_angle == Variable.fixed(math.pi)
    assert f1.location == Variable.free(2.1, 1.6, 2.6)
    assert f1.stiffness == Variable.free((500, 500), (100, 100), (2000, 2000))
    assert f1.force == Variable.free((-3, 0), (-20, -20), (-0.5, 20))
    # finger overrides of finger_defaults; tip_radius r is the alias of tip_curvature 1/r
    assert f2.tip_curvature == 1 / 0.02 and f2.friction == 0.8
    assert f2.stiffness_angle == Variable.free(3.0, 2.5, 3.5)
    assert problem.constraints == Constraints(min_normal_force=0.5, stiffness_budget=6000.0, force_budget=30.0,
                                              sliding_margin=10.0, min_contact_distance=0.02)
    assert problem.solver == SolverOptions(multistart=20, seed=0)
    assert problem.source == "test.toml"


def test_frames_and_defaults():
    problem = parse(FRAME_FILE).problem
    assert problem.shape is None
    assert problem.fingers[0].frame == ((0.05, 0.0), math.pi, 10.0)
    assert problem.fingers[1].frame == ((-0.05, 0.0), 0.0, 0.0)  # object_curvature defaults to 0 (flat)
    # defaults of everything not given: FingerSpec/Constraints/SolverOptions defaults
    assert problem.fingers[1].mode == "rolling" and problem.fingers[1].tip_curvature == 100.0
    assert problem.constraints == Constraints() and problem.solver == SolverOptions()
    contacts = initial_contacts(problem)
    assert contacts[0].position == (0.05, 0.0) and contacts[0].angle == math.pi


def test_free_table_conveniences():
    text = edit(FRAME_FILE, "stiffness = [1000.0, 500.0]", "stiffness = { min = 100, max = [2000, 3000] }")
    s = parse(text).problem.fingers[0].stiffness
    assert s.lower == (100.0, 100.0) and s.upper == (2000.0, 3000.0)
    assert s.value == (1050.0, 1550.0)  # init defaults to the midpoint


def test_name_defaults_to_file_stem(tmp_path):
    path = tmp_path / "my grasp.toml"
    path.write_text(FRAME_FILE.replace('name = "frames"\n', ""))
    assert load_problem(path).name == "my_grasp"
    assert problem_from_dict(tomllib.loads(FRAME_FILE.replace('name = "frames"\n', ""))).name == "problem"


def test_study_table_is_kept_raw(tmp_path):
    text = FRAME_FILE + '\n[study]\nanything = { goes = [1, "two"] }\n[[study.parameters]]\npath = "x"\n'
    path = tmp_path / "s.toml"
    path.write_text(text)
    pf = load_problem_file(path)
    assert pf.study == {"anything": {"goes": [1, "two"]}, "parameters": [{"path": "x"}]}
    assert pf.raw == tomllib.loads(text) and pf.source == str(path)
    assert isinstance(pf.problem, Problem) and pf.problem.source == str(path)
    assert keys_of(top(FRAME_FILE, "study = 3")) == ["study"]


def test_problem_from_dict_does_not_modify_its_input():
    data = tomllib.loads(ELLIPSE_FILE)
    before = copy.deepcopy(data)
    problem_from_dict(data)
    assert data == before


def test_every_catalog_style_sliding_finger_with_free_fy_bounds_around_zero_is_accepted():
    text = edit(FRAME_FILE, 'angle = 0.0\n', 'angle = 0.0\nmode = "sliding"\n'
                                             'force = { init = [-3, 0], min = [-10, -5], max = [-1, 5] }\n')
    assert parse(text).problem.fingers[1].mode == "sliding"


# ------------------------------------------------------------------------------------------------ bad input

BAD_CASES = {
    # unknown keys, with a difflib suggestion
    "unknown top-level key": (edit(FRAME_FILE, 'name = "frames"', 'name = "frames"\nnmae = 1'), "nmae",
                              "did you mean 'name'"),
    "unknown finger key": (edit(FRAME_FILE, "angle = 0.0", "angle = 0.0\nstifness = [1, 2]"), "fingers[1].stifness",
                           "did you mean 'stiffness'"),
    "unknown constraint": (FRAME_FILE + "[constraints]\nstiffness_budjet = 3\n", "constraints.stiffness_budjet",
                           "did you mean 'stiffness_budget'"),
    "misplaced key": (FRAME_FILE + "[load]\nfriction = 0.3\n", "load.friction", "belongs in [finger_defaults]"),
    "unknown variable key": (edit(FRAME_FILE, "stiffness = [1000.0, 500.0]",
                                  "stiffness = { init = [1, 1], mn = [1, 1], max = [2, 2] }"),
                             "finger_defaults.stiffness.mn", "did you mean 'min'"),
    "unknown shape key": (ELLIPSE_FILE.replace("semi_axes = [0.05, 0.03]", "semi_axis = [0.05, 0.03]"),
                          "object.semi_axis", "did you mean 'semi_axes'"),
    "unknown shape": (ELLIPSE_FILE.replace('shape = "ellipse"', 'shape = "elipse"'), "object.shape",
                      "did you mean 'ellipse'"),
    "unknown mode": (edit(FRAME_FILE, "angle = 0.0", 'angle = 0.0\nmode = "slide"'), "fingers[1].mode",
                     "did you mean 'sliding'"),
    # wrong types
    "string for a number": (edit(FRAME_FILE, "angle = 0.0", 'angle = "zero"'), "fingers[1].angle",
                            "expected a number (rad)"),
    "boolean for a number": (edit(FRAME_FILE, "object_curvature = 10.0", "object_curvature = true"),
                             "fingers[0].object_curvature", "boolean"),
    "wrong vector length": (edit(FRAME_FILE, "position = [0.05, 0.0]", "position = [0.05]"), "fingers[0].position",
                            "array of 2 numbers"),
    "table expected": (top(FRAME_FILE, "constraints = 5"), "constraints", "expected a table"),
    "integer expected": (FRAME_FILE + "[solver]\nmultistart = 2.5\n", "solver.multistart", "integer"),
    "string for a vector": (edit(FRAME_FILE, "force = [-5.0, 0.0]", 'force = "push"'), "finger_defaults.force",
                            "{ init, min, max }"),
    "fingers not an array": (top(FRAME_FILE.split("[[fingers]]")[0], "fingers = 3"), "fingers", "array of tables"),
    "bad name": (edit(FRAME_FILE, 'name = "frames"', 'name = "../up"'), "name", "results folder"),
    # out of range
    "negative stiffness": (edit(FRAME_FILE, "stiffness = [1000.0, 500.0]", "stiffness = [1000.0, -5.0]"),
                           "finger_defaults.stiffness", "> 0 N/m"),
    "pulling force": (edit(FRAME_FILE, "force = [-5.0, 0.0]", "force = [5.0, 0.0]"), "finger_defaults.force",
                      "f_x must be < 0"),
    "free force may pull": (edit(FRAME_FILE, "force = [-5.0, 0.0]",
                                 "force = { init = [-1, 0], min = [-5, -1], max = [0.5, 1] }"),
                            "finger_defaults.force.max", "f_x must be < 0"),
    "negative friction": (edit(FRAME_FILE, "angle = 0.0", "angle = 0.0\nfriction = -0.1"), "fingers[1].friction",
                          ">= 0"),
    "zero tip radius": (edit(FRAME_FILE, "angle = 0.0", "angle = 0.0\ntip_radius = 0.0"), "fingers[1].tip_radius",
                        "> 0 m"),
    "negative budget": (FRAME_FILE + "[constraints]\nforce_budget = -1.0\n", "constraints.force_budget", "> 0"),
    "zero multistart": (FRAME_FILE + "[solver]\nmultistart = 0\n", "solver.multistart", ">= 1"),
    "infinite value": (edit(FRAME_FILE, "object_curvature = 10.0", "object_curvature = inf"),
                       "fingers[0].object_curvature", "finite"),
    "bad semi-axes (ShapeError)": (ELLIPSE_FILE.replace("semi_axes = [0.05, 0.03]", "semi_axes = [0.05, -0.03]"),
                                   "object.semi_axes", "> 0"),
    "too few curve points (ShapeError)": (
        ELLIPSE_FILE.replace('shape = "ellipse"\nsemi_axes = [0.05, 0.03]',
                             'shape = "curve"\npoints = [[0, 0], [1, 0], [0, 1]]'), "object.points", "at least"),
    "missing shape key": (ELLIPSE_FILE.replace("semi_axes = [0.05, 0.03]\n", ""), "object.semi_axes", "missing"),
    # contradictions
    "location without a shape": (edit(FRAME_FILE, "position = [-0.05, 0.0]\nangle = 0.0", "location = 1.0"),
                                 "fingers[1].location", "needs an object shape"),
    "location and frame": (edit(FRAME_FILE, "angle = 0.0", "angle = 0.0\nlocation = 1.0"), "fingers[1].location",
                           "not both"),
    "neither location nor frame": (FRAME_FILE + "[[fingers]]\nmode = 'rolling'\n", "fingers[2].location",
                                   "missing"),
    "sliding finger with tangential force": (
        edit(FRAME_FILE, "angle = 0.0", 'angle = 0.0\nmode = "sliding"\nforce = [-5.0, 1.0]'), "fingers[1].force",
        "tangential force"),
    "sliding (from defaults) with free f_y away from 0": (
        edit(FRAME_FILE, "force = [-5.0, 0.0]",
             'mode = "sliding"\nforce = { init = [-5, 1], min = [-9, 0.5], max = [-1, 2] }'),
        "fingers[0].force", "inherited from finger_defaults.force"),
    "min above max": (edit(FRAME_FILE, "stiffness = [1000.0, 500.0]",
                           "stiffness = { init = [500, 500], min = [600, 100], max = [550, 900] }"),
                      "finger_defaults.stiffness.min", "above max s_x"),
    "init outside bounds": (edit(ELLIPSE_FILE, "location = { init = 2.1, min = 1.6, max = 2.6 }",
                                 "location = { init = 2.7, min = 1.6, max = 2.6 }"),
                            "fingers[1].location.init", "outside"),
    "free variable without max": (edit(FRAME_FILE, "angle = 0.0",
                                       "angle = 0.0\nstiffness_angle = { init = 3.0, min = 2.0 }"),
                                  "fingers[1].stiffness_angle", "needs both min and max"),
    "stiffness budget below fixed values": (FRAME_FILE + "[constraints]\nstiffness_budget = 2999.0\n",
                                            "constraints.stiffness_budget", "3000 N/m"),
    "force budget below fixed values": (FRAME_FILE + "[constraints]\nforce_budget = 9.0\n",
                                        "constraints.force_budget", "10 N"),
    "fixed force below min_normal_force": (FRAME_FILE + "[constraints]\nmin_normal_force = 6.0\n",
                                           "fingers[0].force", "min_normal_force"),
    "fixed contacts too close": (FRAME_FILE + "[constraints]\nmin_contact_distance = 0.2\n",
                                 "constraints.min_contact_distance", "0.1 m apart"),
    "tip_radius and tip_curvature": (edit(FRAME_FILE, "angle = 0.0", "angle = 0.0\ntip_radius = 0.01\n"
                                                                    "tip_curvature = 100.0"),
                                     "fingers[1].tip_radius", "not both"),
    "concave contact, too flat a tip": (edit(FRAME_FILE, "object_curvature = 10.0",
                                             "object_curvature = -30.0\ntip_radius = 0.05"),
                                        "fingers[0].tip_radius", "tip radius below 0.0333"),
    "fixed sliding finger below the sliding margin": (
        edit(FRAME_FILE, "angle = 0.0", 'angle = 0.0\nmode = "sliding"\nstiffness = [1000.0, 5.0]')
        + "[constraints]\nsliding_margin = 10.0\n", "fingers[1].stiffness", "s'22"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_input_names_the_key(case):
    text, key, fragment = BAD_CASES[case]
    issues = errors_of(text)
    matching = [e for e in issues if e.key == key]
    assert matching, f"no error at {key!r}: {[str(e) for e in issues]}"
    assert any(fragment in e.message for e in matching), [str(e) for e in matching]


def test_error_message_names_file_key_and_expectation():
    with pytest.raises(ProblemFileError, match=r"bad\.toml: fingers\[1\]\.angle: expected a number \(rad\)"):
        problem_from_toml(edit(FRAME_FILE, "angle = 0.0", 'angle = "x"'), source="bad.toml")
    assert issubclass(ProblemFileError, ValueError)


def test_all_problems_are_reported_together():
    text = (edit(edit(edit(FRAME_FILE, 'name = "frames"', 'name = "frames"\ncolour = "red"'),
                      "angle = 0.0", 'angle = "west"'), "object_curvature = 10.0", "object_curvature = [1]")
            + "[solver]\nseed = 1.5\n[constraints]\nmin_normal_force = -1\n")
    with pytest.raises(ProblemFileError) as info:
        parse(text, "many.toml")
    keys = [e.key for e in info.value.errors]
    assert set(keys) == {"colour", "fingers[1].angle", "fingers[0].object_curvature", "solver.seed",
                         "constraints.min_normal_force"}
    assert str(info.value).startswith("many.toml: 5 problems:")


def test_budget_checks_run_even_when_a_finger_has_other_errors():
    text = edit(FRAME_FILE, "angle = 0.0", 'angle = 0.0\nmode = "sliding"\nforce = [-5.0, 1.0]')
    assert keys_of(text + "[constraints]\nstiffness_budget = 500.0\n") == ["fingers[1].force",
                                                                        "constraints.stiffness_budget"]
    # but not when a finger's stiffness itself is unknown (the sum would be wrong)
    text = edit(FRAME_FILE, "angle = 0.0", 'angle = 0.0\nstiffness = "stiff"')
    assert keys_of(text + "[constraints]\nstiffness_budget = 500.0\n") == ["fingers[1].stiffness"]


def docs_blocks() -> list[str]:
    text = (ROOT / "docs" / "problem_files.md").read_text()
    return [block.split("```", 1)[0] for block in text.split("```toml\n")[1:]]


def test_the_documented_examples_behave_as_documented():
    complete, bad = docs_blocks()[:2]
    problem = parse(complete).problem
    assert problem.name == "ellipse-three-fingers" and problem.fingers[1].location.is_free
    docs = (ROOT / "docs" / "problem_files.md").read_text()
    shown = docs.split("$ graspopt check bad.toml\n", 1)[1].split("\n$ echo", 1)[0]
    with pytest.raises(ProblemFileError) as info:
        parse(bad, "bad.toml")
    assert f"graspopt: error: {info.value}" == shown


def test_a_free_location_range_where_the_tip_cannot_touch_is_rejected():
    # ellipse curvature ranges over [b/a^2, a/b^2] = [12, 55.6] 1/m; a concave tip of curvature -20 1/m needs
    # kappa_o > 20, which holds near t = 0 (55.6) but fails near t = pi/2 (12)
    text = edit(ELLIPSE_FILE, "location = { init = 2.1, min = 1.6, max = 2.6 }",
                "location = { init = 2.6, min = 1.6, max = 2.6 }\ntip_curvature = -20.0")
    text = edit(text, "min_contact_distance = 0.02", "")
    issues = errors_of(text)
    assert [e.key for e in issues] == ["fingers[1].location"]
    assert "kappa_o + kappa_f" in issues[0].message


def test_a_free_location_must_stay_within_one_piece_of_a_rounded_rectangle():
    base = """
    [object]
    shape = "rounded_rectangle"
    half_size = [0.03, 0.02]
    corner_radius = 0.005
    [[fingers]]
    stiffness = [500, 500]
    force = [-1, 0]
    """
    ok = base + "location = { init = 0.015, min = 0.005, max = 0.025 }\n"  # inside the right side [0, 0.03]
    assert problem_from_toml(ok).problem.fingers[0].location.is_free
    bad = base + "location = { init = 0.015, min = 0.005, max = 0.032 }\n"  # into the corner arc
    issues = errors_of(bad)
    assert [e.key for e in issues] == ["fingers[0].location.max"] and "one piece" in issues[0].message


def test_not_toml_reports_line_and_column(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "x"\n[object\nshape = "circle"\n')
    with pytest.raises(ProblemFileError) as info:
        load_problem(path)
    (issue,) = info.value.errors
    assert issue.line == 2 and issue.column is not None
    assert str(info.value).startswith(f"{path}: line 2, column") and "not valid TOML" in str(info.value)


def test_unreadable_files(tmp_path):
    with pytest.raises(ProblemFileError, match="file not found"):
        load_problem(tmp_path / "missing.toml")
    with pytest.raises(ProblemFileError, match="is a directory"):
        load_problem(tmp_path)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b'name = "x"\n\xff\xfe\n')
    with pytest.raises(ProblemFileError, match="not UTF-8"):
        load_problem(binary)


# ------------------------------------------------------------------------------------------------ overrides

def test_with_overrides():
    data = tomllib.loads(ELLIPSE_FILE)
    out = with_overrides(data, {"constraints.stiffness_budget": 5000.0, "fingers[1].friction": 0.3,
                                "solver.seed": 4, "new.table.key": 1})
    assert out["constraints"]["stiffness_budget"] == 5000.0 and out["fingers"][1]["friction"] == 0.3
    assert out["solver"]["seed"] == 4 and out["new"] == {"table": {"key": 1}}
    assert data == tomllib.loads(ELLIPSE_FILE)  # input untouched
    with pytest.raises(KeyError, match=r"fingers\[7\] does not exist"):
        with_overrides(data, {"fingers[7].friction": 0.3})
    with pytest.raises(KeyError, match="not an array"):
        with_overrides(data, {"solver[0].seed": 1})


def test_load_problem_file_with_overrides(tmp_path):
    path = tmp_path / "e.toml"
    path.write_text(ELLIPSE_FILE)
    pf = load_problem_file(path, overrides={"solver.seed": 7, "fingers[0].location": 0.5})
    assert pf.problem.solver.seed == 7 and pf.problem.fingers[0].location.value == (0.5,)
    with pytest.raises(ProblemFileError) as info:
        load_problem_file(path, overrides={"fingers[0].friction": "high"})
    assert [e.key for e in info.value.errors] == ["fingers[0].friction"]


# ------------------------------------------------------------------------------------------------ writing

def test_toml_round_trip_of_the_examples():
    for text in (ELLIPSE_FILE, FRAME_FILE):
        problem = parse(text, None).problem
        again = problem_from_toml(problem_to_toml(problem)).problem
        assert again == problem
        assert problem_from_dict(problem_to_file_dict(problem)) == problem


def test_toml_writer_keeps_the_study():
    problem = parse(FRAME_FILE, None).problem
    study = {"name": "s", "modes": ["rolling"], "parameters": [{"path": "x", "values": [1, 2]}],
             "nested": {"a": 1.5, "deeper": {"b": "c"}}}
    text = problem_to_toml(problem, study=study)
    pf = problem_from_toml(text)
    assert pf.study == study and pf.problem == problem


finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@st.composite
def problems(draw):
    """Random valid problems (fixed and free values, frames or ellipse locations, both modes)."""
    use_shape = draw(st.booleans())
    fingers = []
    for _ in range(draw(st.integers(1, 4))):
        mode = draw(st.sampled_from(["rolling", "sliding"]))
        s = draw(st.tuples(st.floats(1.0, 5e3), st.floats(1.0, 5e3)))
        fx = draw(st.floats(-50.0, -0.5))
        fy = 0.0 if mode == "sliding" else draw(st.floats(-5.0, 5.0))
        stiffness = Variable.fixed(s) if draw(st.booleans()) else Variable.free(s, (s[0] / 2, s[1] / 2),
                                                                                 (2 * s[0], 2 * s[1]))
        force = Variable.fixed((fx, fy)) if draw(st.booleans()) else Variable.free(
            (fx, fy), (2 * fx, -abs(fy) - 1.0), (fx / 2, abs(fy) + 1.0))
        phi = draw(st.floats(-math.pi, math.pi))
        common = dict(stiffness=stiffness, force=force, mode=mode, friction=draw(st.floats(0.0, 2.0)),
                      tip_curvature=draw(st.floats(60.0, 500.0)),
                      stiffness_angle=draw(st.sampled_from([Variable.fixed(phi), Variable.free(phi, -4.0, 4.0)])))
        if use_shape:
            t = draw(st.floats(-3.0, 3.0))
            location = draw(st.sampled_from([Variable.fixed(t), Variable.free(t, t - 0.5, t + 0.5)]))
            fingers.append(FingerSpec(location=location, **common))
        else:
            frame = ((draw(finite) / 1e4, draw(finite) / 1e4), draw(st.floats(-4.0, 4.0)), draw(st.floats(-50, 50)))
            fingers.append(FingerSpec(frame=frame, **common))
    return Problem(
        fingers=tuple(fingers),
        shape=Ellipse((draw(st.floats(0.02, 0.1)), draw(st.floats(0.02, 0.1)))) if use_shape else None,
        load=Load((draw(finite), draw(finite)), (draw(finite) / 1e4, draw(finite) / 1e4), draw(finite)),
        characteristic_length=draw(st.one_of(st.none(), st.floats(0.001, 1.0))),
        # every |f_x| >= 0.5 N > min_normal_force; sliding_margin 0 (the file check of a fully fixed sliding
        # finger's s'22 is tested above), so every drawn problem is a valid file
        constraints=Constraints(min_normal_force=draw(st.floats(0.0, 0.4)), sliding_margin=0.0),
        solver=SolverOptions(multistart=draw(st.integers(1, 50)), seed=draw(st.integers(0, 10 ** 6)),
                             tol=draw(st.floats(1e-12, 1e-3)), max_iter=draw(st.integers(1, 5000))),
        name=draw(st.from_regex(r"[A-Za-z0-9][A-Za-z0-9._-]{0,20}", fullmatch=True)),
        description=draw(st.text(max_size=30)),
    )


@settings(max_examples=60)
@given(problems())
def test_toml_round_trip_of_random_problems(problem):
    text = problem_to_toml(problem)
    again = problem_from_toml(text).problem
    assert again == problem  # exact: floats are written with repr


def test_problem_file_dict_is_plain_data():
    problem = parse(ELLIPSE_FILE, None).problem
    data = problem_to_file_dict(problem)
    assert data["object"] == {"shape": "ellipse", "semi_axes": [0.05, 0.03], "characteristic_length": 0.04}
    assert data["fingers"][1]["location"] == {"init": 2.1, "min": 1.6, "max": 2.6}
    assert dataclasses.is_dataclass(problem) and not any(dataclasses.is_dataclass(v) for v in data.values())


# --------------------------------------------------------------------- one schema: problem_to_dict is the inverse

CATALOG = sorted((ROOT / "problems").glob("*.toml"))


@pytest.mark.parametrize("path", CATALOG, ids=lambda p: p.stem)
def test_problem_to_dict_round_trips_every_catalog_problem(path):
    from graspopt import result
    from graspopt.problem_file import problem_to_dict

    problem = load_problem(path)
    for variant in (problem, problem.with_modes("rolling"), problem.with_modes("sliding")):
        data = problem_to_dict(variant)
        # the file schema: what tomllib reads back from the TOML text of the same problem
        assert data == tomllib.loads(problem_to_toml(variant))
        assert problem_from_dict(data, consistency=False) == variant
        assert result.problem_from_dict(json.loads(json.dumps(data, allow_nan=False))) == variant
        assert result.problem_to_dict is problem_to_dict
    # the file itself reads as the schema says: every key the writer emits is one the reader knows
    assert problem_from_dict(problem_to_dict(problem)) == problem


@settings(max_examples=60)
@given(problems())
def test_problem_to_dict_round_trips_random_problems(problem):
    from graspopt.problem_file import problem_to_dict

    assert problem_from_dict(problem_to_dict(problem)) == problem
    assert problem_from_dict(json.loads(json.dumps(problem_to_dict(problem)))) == problem


def test_a_sliding_finger_holds_f_y_at_zero_so_the_dict_is_a_valid_file():
    """with_modes("sliding") of a rolling finger with f_y != 0: the optimizer holds f_y = 0 (eq. (19)); the
    FingerSpec says so too, so its dict is a file the reader accepts."""
    from graspopt.problem_file import problem_to_dict

    rolling = parse(ELLIPSE_FILE).problem.replace(constraints=Constraints())
    fixed = FingerSpec(stiffness=(900.0, 700.0), force=(-4.0, 1.5), location=0.3)
    free = FingerSpec(stiffness=(900.0, 700.0), force=Variable.free((-4.0, 1.5), (-9.0, 0.5), (-1.0, 3.0)),
                      location=0.5)
    sliding = rolling.replace(fingers=(fixed, free)).with_modes("sliding")
    assert sliding.fingers[0].force == Variable.fixed((-4.0, 0.0))
    assert sliding.fingers[1].force == Variable.free((-4.0, 0.0), (-9.0, 0.0), (-1.0, 3.0))
    assert problem_from_dict(problem_to_dict(sliding)) == sliding


# ----------------------------------------------------------------------- hardening: ranges, nesting, dates, names

BLOCK = (ROOT / "problems" / "block.toml").read_text()


def file_errors(tmp_path, text: str, name: str = "bad.toml") -> ProblemFileError:
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ProblemFileError) as info:
        load_problem_file(path)
    assert info.value.source == str(path)
    return info.value


@pytest.mark.parametrize(("old", "new", "key", "fragment"), [
    # an integer literal beyond the float range
    ("multistart = 1", "multistart = 1" + "0" * 400, "solver.multistart", "out of range"),
    ("corner_radius = 0.005", "corner_radius = 1" + "0" * 400, "object.corner_radius", "out of range"),
    # values that overflow or underflow in use
    ("location = 0.015", "position = [1e300, 0.0]\nangle = 3.14", "fingers[0].position[0]", "out of range"),
    ("corner_radius = 0.005", "corner_radius = 5e-324", "object.corner_radius", "too small"),
    ("tip_radius = 0.01", "tip_radius = 5e-324", "finger_defaults.tip_radius", "out of range"),
    # TOML dates and times where a number is expected
    ("corner_radius = 0.005", "corner_radius = 1979-05-27", "object.corner_radius", "date/time"),
    ("force = [-5.0, 0.0]", "force = [-5.0, 07:32:00]", "finger_defaults.force[1]", "date/time"),
    ("multistart = 1", "multistart = 1\nseed = 1979-05-27T07:32:00Z", "solver.seed", "date/time"),
    # [solver] values IPOPT or the start generator cannot take
    ("multistart = 1", "multistart = 1\nseed = -1", "solver.seed", ">= 0"),
    ("multistart = 1", "multistart = 1\nmax_iter = 2147483648", "solver.max_iter", "<= 2147483647"),
])
def test_range_date_and_solver_errors_name_the_key_the_user_wrote(tmp_path, old, new, key, fragment):
    text = BLOCK.replace(old, new, 1)
    assert text != BLOCK
    error = file_errors(tmp_path, text)
    assert [e.key for e in error.errors] == [key], error
    assert fragment in str(error)


def test_max_iter_at_ipopts_limit_is_accepted():
    problem = parse(edit(FRAME_FILE, '[[fingers]]', '[solver]\nmax_iter = 2147483647\nseed = 0\n[[fingers]]')).problem
    assert problem.solver.max_iter == 2**31 - 1


@pytest.mark.parametrize("deep", [
    "x = " + "[" * 1200 + "]" * 1200,                          # arrays (tomllib recursion)
    "x = " + "{ a = " * 1200 + "1" + " }" * 1200,              # inline tables (tomllib recursion)
    "[study]\nx" + ".a" * 1200 + " = 1",                       # dotted keys: parsed, then refused
    "[load]\nx" + ".a" * 40 + " = 1",                          # just above the depth limit
])
def test_nesting_too_deep_is_refused(tmp_path, deep):
    error = file_errors(tmp_path, BLOCK.replace("[object]", deep + "\n[object]", 1) if deep.startswith("x")
                        else BLOCK + "\n" + deep + "\n")
    assert "nested too deeply" in str(error)


def test_names_with_a_trailing_newline_or_too_long_are_refused(tmp_path):
    assert keys_of(top(FRAME_FILE, 'name = "frames\\n"').replace('name = "frames"\n', "", 1)) == ["name"]
    assert keys_of(edit(FRAME_FILE, 'name = "frames"', 'name = "' + "a" * 101 + '"')) == ["name"]
    # from the file stem: a name that cannot name a folder is refused like a written one
    stem = "s" * 150
    error = file_errors(tmp_path, FRAME_FILE.replace('name = "frames"\n', ""), name=f"{stem}.toml")
    assert [e.key for e in error.errors] == ["name"] and "from the file name" in str(error)
    ok = tmp_path / ("s" * 100 + ".toml")
    ok.write_text(FRAME_FILE.replace('name = "frames"\n', ""))
    assert load_problem_file(ok).problem.name == "s" * 100


def test_the_range_limits_are_inclusive():
    from graspopt.problem_file import MAX_MAGNITUDE, MIN_OBJECT_MAGNITUDE

    text = edit(FRAME_FILE, "object_curvature = 10.0", f"object_curvature = {MAX_MAGNITUDE!r}")
    assert parse(text).problem.fingers[0].frame[2] == MAX_MAGNITUDE
    assert keys_of(edit(FRAME_FILE, "object_curvature = 10.0", f"object_curvature = {MAX_MAGNITUDE * 2!r}")) \
        == ["fingers[0].object_curvature"]
    circle = edit(FRAME_FILE, 'name = "frames"', f'name = "frames"\n[object]\nshape = "circle"\nradius = '
                                                f'{MIN_OBJECT_MAGNITUDE * 0.5!r}')
    assert keys_of(circle) == ["object.radius"]


def test_a_problem_in_code_has_the_files_range_of_characteristic_length():
    """The file reader accepts L_c in [1e-50, 1e50] m (numbers at most 1e50, non-zero [object] numbers at least
    1e-50); a Problem built in code now has the same range, with an error naming the field, instead of solves
    whose scaled moments overflow (status "error" after CasADi's Inf warnings at 1e-300)."""
    from graspopt.problem_file import MAX_MAGNITUDE, MIN_OBJECT_MAGNITUDE

    problem = parse(FRAME_FILE).problem
    for inside in (MIN_OBJECT_MAGNITUDE, 0.04, MAX_MAGNITUDE):
        assert problem.replace(characteristic_length=inside).characteristic_length == inside
        text = edit(FRAME_FILE, 'name = "frames"', f'name = "frames"\n[object]\ncharacteristic_length = {inside!r}')
        assert parse(text).problem.characteristic_length == inside
    for outside in (MIN_OBJECT_MAGNITUDE / 2, MAX_MAGNITUDE * 2, 1e-300):
        with pytest.raises(GraspInputError, match=r"characteristic_length = .*out of range: must be within "
                                                  r"\[1e-50, 1e\+50\] m"):
            problem.replace(characteristic_length=outside)
        text = edit(FRAME_FILE, 'name = "frames"', f'name = "frames"\n[object]\ncharacteristic_length = {outside!r}')
        assert keys_of(text) == ["object.characteristic_length"]


def test_override_key_paths_are_checked(tmp_path):
    path = tmp_path / "block.toml"
    path.write_text(BLOCK)
    for bad, fragment in (("fingers[5].friction", "does not exist"), ("fingers.0", "is not a key"),
                          ("solver[0]", "not an array")):
        with pytest.raises(ProblemFileError, match="override") as info:
            load_problem_file(path, overrides={bad: 1.0})
        assert fragment in str(info.value)


def test_a_relative_curvature_too_small_to_invert_is_refused_at_the_tip():
    text = edit(FRAME_FILE, "object_curvature = 10.0", "object_curvature = -1e-300\ntip_curvature = 2e-300")
    errors = errors_of(text)
    assert [e.key for e in errors] == ["fingers[0].tip_curvature"] and "out of range" in errors[0].message
    # 1/K = 1e50 m is the limit itself: accepted
    ok = edit(FRAME_FILE, "object_curvature = 10.0", "object_curvature = 0.0\ntip_curvature = 1e-50")
    assert parse(ok).problem.fingers[0].tip_curvature == 1e-50


def test_results_written_in_the_old_dataclass_layout_are_still_read():
    """result.json files written before the file schema: the layout of the dataclasses' own to_dict()."""
    from graspopt import result

    for problem in [load_problem(path) for path in CATALOG] + [parse(FRAME_FILE).problem]:
        legacy = {"name": problem.name, "description": problem.description, "source": problem.source,
                  "fingers": [finger.to_dict() for finger in problem.fingers],
                  "shape": None if problem.shape is None else problem.shape.to_dict(),
                  "load": problem.load.to_dict(), "characteristic_length": problem.characteristic_length,
                  "constraints": problem.constraints.to_dict(), "solver": problem.solver.to_dict()}
        back = result.problem_from_dict(json.loads(json.dumps(legacy)))
        old = problem.replace(robust=None)  # the old layout predates [robust]: it cannot carry one
        assert back == old and back.source == problem.source
