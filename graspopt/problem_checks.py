"""The checks between values of a problem file that no single key shows: consistency of the fingers
with the shape (kappa_o + kappa_f > 0, sliding margins), budgets against the bounds, location ranges.

Each check reports through the reader of :mod:`graspopt.problem_file` (its ``error`` method) under the key
path the user wrote. Part of :mod:`graspopt.problem_file`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .conventions import MAX_MAGNITUDE  # defined with the conventions (also bounds L_c), used and re-exported here
from .keypaths import format_path
from .model import GraspInputError
from .problem import (
    Constraints,
    FingerSpec,
    Problem,
    finger_contact,
)


def _fmt(value: float, unit: str = "") -> str:
    text = f"{value:.6g}"
    return f"{text} {unit}" if unit and not unit.startswith("(") else text


def _finger_key(prefix: str, paths: dict[str, str], name: str) -> str:
    """Key path of a finger's value: where the finger sets it, else ``fingers[i].<key>`` even when inherited."""
    path = paths.get(name, "<default>")
    if _within(path, prefix):
        return path
    return format_path(prefix, path.rsplit('.', 1)[-1] if path != '<default>' else name)


def _within(path: str, prefix: str) -> bool:
    """Whether key path ``path`` is ``prefix`` or below it (``fingers[1].x`` is below ``fingers[1]``,
    ``fingers[10].x`` is not)."""
    return path == prefix or path.startswith(prefix + ".") or path.startswith(prefix + "[")


def _check_consistency(reader: Any, problem: Problem, paths: list[dict[str, str]]) -> None:
    """Contradictions between fingers, shape and constraints, checked at the initial (or fixed) values."""
    cons = problem.constraints
    contacts: list[Any] = []
    for i, finger in enumerate(problem.fingers):
        prefix = format_path("fingers", i)
        try:
            contact = finger_contact(problem, i)
        except (GraspInputError, ValueError, ArithmeticError) as exc:
            field_name = getattr(exc, "field", "")
            if field_name == "object_curvature + finger_curvature":
                kappa_o = _initial_kappa_o(problem, i)
                message = f"kappa_o + kappa_f = {_fmt(exc.value, '1/m')} must be > 0 (eq. (4)): the fingertip would " \
                          "not touch the object at a single point"
                if kappa_o is not None:
                    message += (f"; the object's curvature here is kappa_o = {_fmt(kappa_o, '1/m')}, so the tip "
                                f"curvature must exceed {_fmt(-kappa_o, '1/m')}")
                    if kappa_o < 0:
                        message += f" (a tip radius below {_fmt(1 / -kappa_o, 'm')})"
                reader.error(_finger_key(prefix, paths[i], "tip_curvature"), message)
            else:
                key = format_path(prefix, "location") if finger.location is not None else prefix
                reader.from_exception(prefix, exc, default_key=key)
            contacts.append(None)
            continue
        contacts.append(contact)
        if contact.total_curvature * MAX_MAGNITUDE < 1.0:
            reader.error(_finger_key(prefix, paths[i], "tip_curvature"),
                         f"out of range: kappa_o + kappa_f = {contact.total_curvature!r} 1/m is too small (the "
                         f"relative radius 1/(kappa_o + kappa_f) must be at most {MAX_MAGNITUDE:g} m)")
        _check_location_range(reader, problem, i, paths[i])

        if finger.mode == "sliding" and cons.sliding_margin > 0 and _all_fixed(finger):
            from .mechanics import sliding_margin

            margin = sliding_margin(contact)
            if margin < cons.sliding_margin:
                reader.error(_finger_key(prefix, paths[i], "stiffness"),
                             f"this sliding finger's s'22 = {_fmt(margin, 'N/m')} (eq. (20), all values fixed) is "
                             f"below constraints.sliding_margin = {_fmt(cons.sliding_margin, 'N/m')}")

    if cons.min_contact_distance is not None:
        fixed = [i for i, f in enumerate(problem.fingers)
                 if contacts[i] is not None and (f.frame is not None or not f.location.is_free)]
        for a_pos, a in enumerate(fixed):
            for b in fixed[a_pos + 1:]:
                d = math.dist(contacts[a].position, contacts[b].position)
                if d < cons.min_contact_distance:
                    reader.error("constraints.min_contact_distance",
                                 f"fingers[{a}] and fingers[{b}] are fixed {_fmt(d, 'm')} apart, closer than "
                                 f"{_fmt(cons.min_contact_distance, 'm')}")


def _check_budgets(reader: Any, cons: Constraints, n_fingers: int) -> None:
    """Budgets and the minimum normal force against what the fingers' fixed values and bounds already need."""
    values = reader.finger_values
    for i, (_, f, paths) in sorted(values.items()):
        fmin = cons.min_normal_force
        strongest = -(f.lower or f.value)[0]
        if fmin > 0 and strongest < fmin:
            where = _finger_key(format_path("fingers", i), paths, "force") + (".min" if f.is_free else "")
            reader.error(where, f"the normal force -f_x can be at most {_fmt(strongest, 'N')}, below "
                                f"constraints.min_normal_force = {_fmt(fmin, 'N')}")
    if len(values) != n_fingers:
        return  # a finger without a valid stiffness/force: its error is reported, the sums would be wrong
    if cons.stiffness_budget is not None:
        least = sum(sum(s.lower or s.value) for s, _, _ in values.values())
        if least > cons.stiffness_budget:
            reader.error("constraints.stiffness_budget",
                         f"{_fmt(cons.stiffness_budget, 'N/m')} is below the {_fmt(least, 'N/m')} (sum of s_x + s_y) "
                         f"that the fingers' fixed stiffnesses and lower bounds already use")
    if cons.force_budget is not None:
        least = sum(max(cons.min_normal_force, -(f.upper or f.value)[0]) for _, f, _ in values.values())
        if least > cons.force_budget:
            reader.error("constraints.force_budget",
                         f"{_fmt(cons.force_budget, 'N')} is below the {_fmt(least, 'N')} (sum of normal forces -f_x) "
                         f"that the fingers' fixed forces, bounds and min_normal_force already need")


def same_check_inputs(a: FingerSpec, b: FingerSpec) -> bool:
    """Whether :func:`_check_consistency` reads the same values of fingers ``a`` and ``b`` (so that a finger that
    passed passes again). It reads everything but two things:

    - the friction coefficient, which only reaches the checks through the finger's contact, whose validation
      (finite, >= 0) is the FingerSpec's own;
    - the bounds of stiffness, force and stiffness_angle, of which it reads only whether each is free (the
      budget checks, which always run, read the bounds)."""
    if a is b:
        return True
    return (a.frame == b.frame and a.location == b.location and a.mode == b.mode
            and a.tip_curvature == b.tip_curvature
            and all(va.value == vb.value and va.is_free == vb.is_free
                    for va, vb in ((a.stiffness, b.stiffness), (a.force, b.force),
                                   (a.stiffness_angle, b.stiffness_angle))))


def _all_fixed(finger: FingerSpec) -> bool:
    return not (finger.stiffness.is_free or finger.force.is_free or finger.stiffness_angle.is_free
                or (finger.location is not None and finger.location.is_free))


def _initial_kappa_o(problem: Problem, i: int) -> float | None:
    finger = problem.fingers[i]
    if finger.frame is not None:
        return finger.frame[2]
    try:
        return float(problem.shape.curvature(finger.location.value[0]))
    except (GraspInputError, ValueError, ArithmeticError):  # only used to improve a message
        return None


def _check_location_range(reader: Any, problem: Problem, i: int, paths: dict[str, str]) -> None:
    """A free location must keep kappa_o + kappa_f > 0 over its whole range (checked on a fine grid)."""
    finger = problem.fingers[i]
    if finger.location is None or not finger.location.is_free:
        return
    lo, hi = finger.location.lower[0], finger.location.upper[0]
    shape = problem.shape
    if getattr(shape, "is_piecewise", False):
        t0, t1 = shape.piece_bounds(lo)
        start = shape.wrap(lo)
        if start + (hi - lo) > t1 + 1e-12 * shape.period:
            pieces = ", ".join(f"[{_fmt(a)}, {_fmt(b)}] {kind}" for a, b, kind in shape.pieces)
            reader.error(format_path("fingers", i, "location.max"),
                         f"the free location range [{_fmt(lo)}, {_fmt(hi)}] crosses a joint of the shape's pieces "
                         f"(min lies in [{_fmt(t0)}, {_fmt(t1)}]); the curvature jumps at a joint, so keep [min, max] "
                         f"inside one piece: {pieces}")
            return
    t = np.linspace(lo, hi, 201)
    try:
        kappa = np.asarray(problem.shape.curvature(t), dtype=float).reshape(-1)
    except (TypeError, ValueError):  # a shape that evaluates one parameter at a time
        kappa = np.array([float(problem.shape.curvature(float(v))) for v in t])
    if kappa.shape != t.shape:
        kappa = np.array([float(problem.shape.curvature(float(v))) for v in t])
    K = kappa + finger.tip_curvature
    if np.any(K <= 0):
        j = int(np.argmin(K))
        reader.error(format_path("fingers", i, "location"),
                     f"over [min, max] = [{_fmt(lo)}, {_fmt(hi)}] the object curvature reaches "
                     f"{_fmt(kappa[j], '1/m')} (at t = {_fmt(t[j])}), where kappa_o + kappa_f = {_fmt(K[j], '1/m')} "
                     f"<= 0: the fingertip (curvature {_fmt(finger.tip_curvature, '1/m')}) would not touch at one "
                     "point; narrow the range or use a more curved tip")


