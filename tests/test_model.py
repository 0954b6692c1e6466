"""Validation of the physical description: every bad input names its field."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspopt import Contact, GraspInputError, Load

GOOD = dict(position=(0.05, 0.0), angle=math.pi, object_curvature=20.0, finger_curvature=100.0,
            stiffness=(1000.0, 800.0), force=(-5.0, 0.0))


def make(**changes):
    return Contact(**{**GOOD, **changes})


def test_good_contact_and_defaults():
    c = make()
    assert c.stiffness_angle == math.pi and c.mode == "rolling" and c.normal_force == 5.0
    assert c.total_curvature == 120.0
    assert Contact.from_dict(c.to_dict()) == c


def test_from_surface_turns_the_normal_into_the_object():
    c = Contact.from_surface((0.05, 0.0), 0.0, 20.0, 100.0, (1000, 800), (-5, 0))
    assert c.angle == pytest.approx(math.pi)


@pytest.mark.parametrize(
    "changes, field",
    [
        (dict(object_curvature=-100.0), "object_curvature \\+ finger_curvature"),
        (dict(object_curvature=-50.0, finger_curvature=50.0), "object_curvature \\+ finger_curvature"),
        (dict(stiffness=(0.0, 800.0)), "stiffness"),
        (dict(stiffness=(1000.0, -1.0)), "stiffness"),
        (dict(force=(0.0, 0.0)), "force"),
        (dict(force=(2.0, 0.0)), "force"),
        (dict(mode="sliding", force=(-5.0, 0.1)), "force"),
        (dict(mode="stuck"), "mode"),
        (dict(position=(math.nan, 0.0)), "position"),
        (dict(angle=math.inf), "angle"),
        (dict(object_curvature=math.nan), "object_curvature"),
        (dict(finger_curvature="big"), "finger_curvature"),
        (dict(stiffness=(1.0, 2.0, 3.0)), "stiffness"),
        (dict(position=0.1), "position"),
        (dict(force="(-1, 0)"), "force"),
        (dict(stiffness_angle=math.nan), "stiffness_angle"),
        (dict(friction=-0.1), "friction"),
    ],
)
def test_contact_validation_names_the_field(changes, field):
    with pytest.raises(GraspInputError, match=f"^{field}") as info:
        make(**changes)
    assert isinstance(info.value, ValueError)


def test_error_message_carries_the_value():
    with pytest.raises(GraspInputError, match=r"stiffness = \(0.0, 800.0\)"):
        make(stiffness=(0.0, 800.0))


@pytest.mark.parametrize(
    "kwargs, field",
    [(dict(force=(0.0, math.inf)), "load.force"), (dict(point=(1.0,)), "load.point"),
     (dict(moment=math.nan), "load.moment")],
)
def test_load_validation(kwargs, field):
    with pytest.raises(GraspInputError, match=f"^{field}"):
        Load(**kwargs)


def test_contacts_are_immutable():
    c = make()
    with pytest.raises(AttributeError):
        c.angle = 0.0  # type: ignore[misc]
    assert c.replace(angle=0.0).angle == 0.0


# ------------------------------------------------------------------- the Python API validates at construction

def _finger(**changes):
    from graspopt.problem import FingerSpec

    return FingerSpec(**{"stiffness": (500.0, 400.0), "force": (-2.0, 0.0), "frame": ((0.05, 0.0), math.pi, 0.0),
                         **changes})


@pytest.mark.parametrize(("build", "error", "field"), [
    (lambda: _finger(stiffness=None), GraspInputError, "stiffness"),
    (lambda: _finger(stiffness="500"), GraspInputError, "stiffness"),
    (lambda: _finger(stiffness=(500.0,)), GraspInputError, "stiffness"),
    (lambda: _finger(stiffness=Contact(**GOOD)), GraspInputError, "stiffness"),
    (lambda: _finger(force=("-2", "0")), GraspInputError, "force"),
    (lambda: _finger(friction=None), GraspInputError, "friction"),
    (lambda: _finger(friction="0.5"), GraspInputError, "friction"),
    (lambda: _finger(mode=None), GraspInputError, "mode"),
    (lambda: _finger(tip_curvature="100"), GraspInputError, "tip_curvature"),
    (lambda: _finger(frame=Contact(**GOOD)), GraspInputError, "frame"),
])
def test_finger_spec_refuses_bad_values_naming_the_field(build, error, field):
    with pytest.raises(error) as info:
        build()
    assert field in str(info.value)


def test_variable_refuses_none_strings_empty_and_an_initial_value_outside_its_bounds():
    from graspopt.problem import Variable

    for bad in (None, "1.0", (), ("1",)):
        with pytest.raises(GraspInputError, match="value"):
            Variable(bad)
    with pytest.raises(GraspInputError, match=r"value\[1\].*outside \[min, max\]"):
        Variable.free((1.0, 5.0), (0.0, 0.0), (2.0, 4.0))
    assert Variable.free(2.0, 2.0, 2.0).value == (2.0,)  # the bounds themselves are inside


def test_problem_refuses_wrong_types_naming_the_field():
    from graspopt.problem import Constraints, Problem, SolverOptions

    finger = _finger()
    for kwargs, error, field in (
        ({"fingers": None}, GraspInputError, "fingers"),
        ({"fingers": (Contact(**GOOD),)}, TypeError, "fingers[0]"),
        ({"fingers": finger}, GraspInputError, "fingers"),
        ({"fingers": (finger,), "load": ((0.0, -1.0), (0.0, 0.0), 0.0)}, TypeError, "load"),
        ({"fingers": (finger,), "constraints": {"min_normal_force": 1.0}}, TypeError, "constraints"),
        ({"fingers": (finger,), "solver": 3}, TypeError, "solver"),
        ({"fingers": (finger,), "shape": "circle"}, TypeError, "shape"),
        ({"fingers": (finger,), "name": "two words"}, GraspInputError, "name"),
        ({"fingers": (finger,), "name": "trailing\n"}, GraspInputError, "name"),
        ({"fingers": (finger,), "description": None}, GraspInputError, "description"),
    ):
        with pytest.raises(error) as info:
            Problem(**kwargs)
        assert field in str(info.value), (kwargs, info.value)
    problem = Problem(fingers=[finger], load=None, constraints=None, solver=None)
    assert problem.constraints == Constraints() and problem.solver == SolverOptions() and problem.load == Load()


def test_solver_options_refuse_what_ipopt_or_the_start_generator_cannot_take():
    from graspopt.problem import SolverOptions

    for kwargs, field in (({"seed": -1}, "seed"), ({"seed": 1.0}, "seed"), ({"max_iter": 2**31}, "max_iter"),
                          ({"multistart": "3"}, "multistart"), ({"tol": "1e-8"}, "tol"), ({"tol": None}, "tol")):
        with pytest.raises(GraspInputError, match=field):
            SolverOptions(**kwargs)
    assert SolverOptions(max_iter=2**31 - 1, seed=np.int64(3)).seed == 3


def test_with_modes_needs_one_mode_per_finger():
    from graspopt.problem import Problem

    problem = Problem(fingers=(_finger(), _finger(frame=((-0.05, 0.0), 0.0, 0.0))))
    with pytest.raises(GraspInputError, match="expected 2 modes"):
        problem.with_modes(("rolling",) * 3)
    with pytest.raises(GraspInputError, match=r"mode\[1\]"):
        problem.with_modes(("rolling", "slide"))
    with pytest.raises(GraspInputError, match="mode"):
        problem.with_modes(None)
    assert [f.mode for f in problem.with_modes(("sliding", "rolling")).fingers] == ["sliding", "rolling"]


def test_entry_points_name_their_argument():
    from graspopt.analysis import analyze
    from graspopt.compare import compare
    from graspopt.mechanics import contact_gradient_hessian
    from graspopt.problem import Problem

    problem = Problem(fingers=(_finger(), _finger(frame=((-0.05, 0.0), 0.0, 0.0))))
    with pytest.raises(TypeError, match="contact"):
        contact_gradient_hessian(None)
    with pytest.raises(TypeError, match="problem"):
        compare(None)
    with pytest.raises(GraspInputError, match="seed"):
        compare(problem, seed=-1)
    with pytest.raises(TypeError, match="tolerances"):
        analyze(problem, tolerances="x")
