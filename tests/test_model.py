"""Validation of the physical description: every bad input names its field."""

from __future__ import annotations

import math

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
