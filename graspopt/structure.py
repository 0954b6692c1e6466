"""The structure of a problem's NLP and the scales of its numbers (see docs/optimizer.md, "Build once, solve many").

:func:`structure_key` says which problems one :class:`graspopt.optimize.GraspOptimizer` can solve (everything
else is a parameter or a bound); :func:`_scales` gives the reference stiffness s_ref (N/m), force f_ref (N) and
the characteristic length L_c (m) the NLP is scaled by; :func:`_location_bounds` the bounds of a free location
(on piecewise shapes intersected with the piece of its initial value).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from . import constraints as cons
from .problem import Problem, characteristic_length

__all__ = ["StructureError", "FingerStructure", "structure_key"]


class StructureError(ValueError):
    """A problem given to :meth:`GraspOptimizer.solve` does not have the optimizer's structure."""


# ----------------------------------------------------------------------------------------------- structure

class FingerStructure(NamedTuple):
    """What one finger contributes to the NLP's structure."""

    location: str  # "free", "fixed" or "frame" (frame given directly)
    stiffness_free: bool
    force_free: bool
    angle_free: bool
    mode: str  # "rolling" or "sliding"

    @property
    def free_kinds(self) -> frozenset:
        """The free-variable kinds of the finger (see :data:`graspopt.constraints.KINDS`)."""
        flags = {"location": self.location == "free", "stiffness": self.stiffness_free, "force": self.force_free,
                 "angle": self.angle_free}
        return frozenset(kind for kind, free in flags.items() if free)


class _XSlot(NamedTuple):
    """What one NLP variable is: kind ("location", "stiffness", "force", "angle", "slack", "t", "L"), finger
    (None for t and L) and component."""

    kind: str
    finger: int | None
    component: int


def _finger_structure(finger) -> FingerStructure:
    if finger.frame is not None:
        location = "frame"
    else:
        location = "free" if finger.location.is_free else "fixed"
    return FingerStructure(location, finger.stiffness.is_free, finger.force.is_free, finger.stiffness_angle.is_free,
                           finger.mode)


#: optional constraints that add NLP rows: their presence is part of the structure
_ROW_MAKING = tuple(spec for spec in cons.CONSTRAINTS if spec.variable_bound is None)


#: Shapes whose size fields enter the NLP as parameters (exact types only; their formulas are plain arithmetic
#: on these fields). Other shapes are part of the structure key with all their numbers.
_SIZE_FIELDS: dict[str, tuple[str, ...]] = {"circle": ("radius",), "ellipse": ("semi_axes",),
                                            "superellipse": ("semi_axes",)}


def _parametric_shape(shape) -> bool:
    from . import shapes

    return type(shape) in (shapes.Circle, shapes.Ellipse, shapes.Superellipse)


def _shape_sizes(shape) -> dict[str, float]:
    """Size parameters of a parametric shape, flattened: {"shape.radius": r} or {"shape.semi_axes0": a, ...}."""
    values = {}
    for name in _SIZE_FIELDS[shape.kind]:
        value = getattr(shape, name)
        if isinstance(value, (tuple, list)):
            values.update({f"shape.{name}{i}": float(v) for i, v in enumerate(value)})
        else:
            values[f"shape.{name}"] = float(value)
    return values


def _shape_key(shape) -> Any:
    if shape is None:
        return None
    to_dict = getattr(shape, "to_dict", None)
    if to_dict is None:  # a shape without to_dict: identity (an AttributeError inside to_dict propagates)
        return (type(shape).__name__, id(shape))
    data = dict(to_dict())
    if _parametric_shape(shape):
        for name in _SIZE_FIELDS[shape.kind]:
            data.pop(name, None)
        return (type(shape).__name__, "sizes are parameters", _freeze(data))
    return (type(shape).__name__, _freeze(data))


def _piece_indices(problem: Problem) -> tuple:
    shape = problem.shape
    if shape is None or not getattr(shape, "is_piecewise", False):
        return ()
    return tuple(shape.piece_index(f.location.value[0]) if f.location is not None and f.location.is_free
                 else None for f in problem.fingers)


def _freeze(value: Any) -> Any:
    if isinstance(value, dict):
        return tuple(sorted((k, _freeze(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(v) for v in value)
    if isinstance(value, np.ndarray):
        return tuple(_freeze(v) for v in value.tolist())
    return value


def structure_key(problem: Problem) -> tuple:
    """Hashable key of what the NLP's *structure* depends on (cheap: no CasADi).

    Per finger: location free/fixed/frame-given, stiffness/force/stiffness-angle free or fixed, mode; the shape
    (type and size: shape sizes are not NLP parameters); which optional constraints exist (stiffness budget,
    force budget, minimum contact distance); IPOPT's tol and max_iter. Circle, Ellipse and Superellipse sizes are
    NLP parameters (only the superellipse exponent is structure); other shapes enter with all their numbers, and
    for piecewise shapes (RoundedRectangle) the piece of each free location's initial value. Two problems with the
    same key are solved by the same :class:`GraspOptimizer`; every other number is a parameter or a bound.
    """
    c = problem.constraints
    return (
        tuple(_finger_structure(f) for f in problem.fingers),
        _shape_key(problem.shape),
        _piece_indices(problem),
        tuple(spec.present(c) for spec in _ROW_MAKING),
        problem.solver.tol,
        problem.solver.max_iter,
    )


def _describe_key_difference(a: tuple, b: tuple) -> str:
    labels = ("fingers (location/stiffness/force/angle free, mode)", "shape", "pieces of free locations",
              "constraints present", "solver.tol", "solver.max_iter")
    diffs = []
    for label, x, y in zip(labels, a, b, strict=True):
        if x == y:
            continue
        if label == "constraints present":
            diffs.extend(f"{spec.name} present" for spec, u, v in zip(_ROW_MAKING, x, y, strict=True) if u != v)
        else:
            diffs.append(label)
    return ", ".join(diffs)


# ------------------------------------------------------------------------------------------------- scales

@dataclass(frozen=True)
class _Scales:
    s_ref: float  # N/m
    f_ref: float  # N
    L_c: float  # m


def _scales(problem: Problem) -> _Scales:
    L_c = characteristic_length(problem)
    stiff = []
    forces = [problem.constraints.min_normal_force]
    for f in problem.fingers:
        stiff.extend(f.stiffness.value)
        if f.stiffness.is_free:
            stiff.extend(f.stiffness.upper)
        forces.extend(abs(v) for v in f.force.value)
        if f.force.is_free:
            forces.extend(abs(v) for v in f.force.lower + f.force.upper)
    s_ref = max(stiff)
    if problem.constraints.stiffness_budget is not None:
        s_ref = min(s_ref, problem.constraints.stiffness_budget)
    load = problem.load
    forces.extend([abs(load.force[0]), abs(load.force[1]), abs(load.moment) / L_c])
    f_ref = max(max(forces), 1e-6)
    return _Scales(s_ref=float(s_ref), f_ref=float(f_ref), L_c=float(L_c))


# ---------------------------------------------------------------------------------------- piece bounds

def _piece_offset(problem: Problem, index: int) -> float:
    """Whole periods between a free location's initial value and the shape's base range ``[0, period)``."""
    shape = problem.shape
    t0 = problem.fingers[index].location.value[0]
    return math.floor(t0 / shape.period) * shape.period


def _location_bounds(problem: Problem, index: int) -> tuple[float, float]:
    """Bounds of a free location, intersected with the shape piece of its initial value (piecewise shapes)."""
    finger = problem.fingers[index]
    lo, hi = finger.location.lower[0], finger.location.upper[0]
    shape = problem.shape
    if getattr(shape, "is_piecewise", False):
        a, b = shape.piece_bounds(finger.location.value[0])
        offset = _piece_offset(problem, index)
        lo, hi = max(lo, float(a) + offset), min(hi, float(b) + offset)
    return lo, hi
