"""The design constraints, each declared once (paper eqs. (12), (16), (19), (20); docs/optimizer.md).

Every entry of :data:`CONSTRAINTS` gives a constraint's name, its scope, its expression written once in the
scalar style of :mod:`graspopt.mechanics` (so it evaluates on floats, numpy arrays, CasADi symbols and, where it
is affine in stiffnesses and forces at fixed locations, on cvxpy expressions), its bounds from
:class:`graspopt.problem.Constraints`, its unit and the reference that scales it. From this one table come:

* the CasADi NLP rows and bounds (:mod:`graspopt.optimize`),
* the independent numeric check of a returned point (:func:`graspopt.optimize.constraint_rows`),
* the SDP's affine rows at fixed locations (:mod:`graspopt.certify`),
* the SciPy model of ``benchmarks/bench_optimize.py``.

Scopes: ``"finger"`` (one value per finger, ``pieces(v, finger)`` with ``v`` the finger's
:class:`graspopt.mechanics.ContactParameters`), ``"total"`` (a sum over fingers of ``pieces(v, finger)``),
``"pair"`` (one value per pair of contacts, ``pieces(p_i, p_j)`` of two positions) and ``"grasp"``
(``pieces(G, L_c, ref)`` from the grasp totals G, L_c and the reference the rows are divided by, 1 for physical
units). ``pieces`` returns a tuple of smooth scalars that must each lie within the bounds (the
friction cone ``|f_y| <= mu (-f_x)`` is two smooth rows). A constraint with ``variable_bound = (field, sign)`` is
``sign * field`` of one variable, so solvers apply it as a bound of that variable when it is free.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["ConstraintSpec", "CONSTRAINTS", "FINGER", "TOTAL", "PAIR", "GRASP", "variable_bounds", "applies",
           "affine_coefficients", "check_value"]

#: scope names
FINGER, TOTAL, PAIR, GRASP = "finger", "total", "pair", "grasp"
#: the free-variable kinds of a finger
KINDS = frozenset({"location", "stiffness", "force", "angle"})

_INF = math.inf


def _none_is(value: float | None, default: float) -> float:
    return default if value is None else float(value)


@dataclass(frozen=True)
class ConstraintSpec:
    """One design constraint: ``lower(c) <= piece <= upper(c)`` for every piece (units ``unit``).

    Attributes:
        name: the constraint's name (the group of its rows, the ``[constraints]`` key for the optional ones).
        scope: FINGER, TOTAL, PAIR or GRASP (see the module docstring).
        unit: SI unit of the value and its bounds.
        reference: "force", "stiffness" or "length": the NLP and the SDP divide the rows by f_ref, s_ref or L_c.
        pieces: the expression (scalar style; see the module docstring for the arguments per scope).
        lower, upper: bounds from a :class:`graspopt.problem.Constraints` (+-inf when unbounded).
        present: whether a :class:`Constraints` asks for this constraint.
        modes: finger modes it applies to (FINGER and TOTAL scopes).
        changes_with: the free-variable kinds that can change its value.
        labels: suffixes of the NLP rows of the pieces (one per piece).
        variable_bound: ``(ContactParameters field, sign)`` when the value is ``sign * field``.
        strict: a positive lower bound the physics needs strictly: solvers raise it to >= 1e-9 times the reference.
        nlp_slack: the NLP carries the value as a variable (the sliding H^fs divides by s'22).
        scale: ``scale(v, finger, c)``: the size that relative violations are measured against (default: the
            largest finite bound).
        squared: PAIR: ``pieces`` returns squared distances, the numeric check reports the distance.
    """

    name: str
    scope: str
    unit: str
    reference: str
    pieces: Callable[..., tuple]
    lower: Callable[[Any], float]
    upper: Callable[[Any], float]
    present: Callable[[Any], bool] = lambda c: True
    modes: frozenset = frozenset({"rolling", "sliding"})
    changes_with: frozenset = KINDS
    labels: tuple[str, ...] = ("",)
    variable_bound: tuple[str, float] | None = None
    strict: bool = False
    nlp_slack: bool = False
    scale: Callable[..., float] | None = None
    squared: bool = False

    def bounds(self, constraints: Any, ref: float | None = None) -> tuple[float, float]:
        """(lower, upper) in ``unit``; with ``ref`` (the reference value) a strict lower bound is floored."""
        lo, hi = float(self.lower(constraints)), float(self.upper(constraints))
        if self.strict and ref is not None:
            lo = max(lo, 1e-9 * ref)
        return lo, hi


def _cone(v, finger):
    # |f_y| <= mu (-f_x) as two smooth rows, each <= 0 (N)
    mu = finger.friction
    return (v.force_y + mu * v.force_x, -v.force_y + mu * v.force_x)


def _cone_scale(v, finger, c):
    return finger.friction * -float(v.force_x)


def _sliding_margin(v, finger):
    from .mechanics import sliding_margin_terms

    return (sliding_margin_terms(v.object_curvature, v.finger_curvature, v.stiffness_x, v.stiffness_y,
                                 v.stiffness_angle, v.force_x),)


def _sliding_margin_scale(v, finger, c):
    # s'22 is a difference of u2^T S_L u2 and (kappa_o kappa_f / K) f_x: relative to the size of both terms
    from .mechanics import sliding_margin_terms

    ko, kf = float(v.object_curvature), float(v.finger_curvature)
    curvature_term = ko * kf / (ko + kf) * float(v.force_x)
    s22 = float(sliding_margin_terms(ko, kf, v.stiffness_x, v.stiffness_y, v.stiffness_angle, v.force_x))
    return max(c.sliding_margin, s22 - curvature_term + abs(curvature_term))


def _distance2(p, q):
    dx, dy = p[0] - q[0], p[1] - q[1]
    return (dx * dx + dy * dy,)


def _equilibrium(G, L_c, ref):
    # D G / ref (ref = f_ref in the NLP, 1 for physical units): one expression, so the NLP's rounding is fixed
    return (G[0] / ref, G[1] / ref, G[2] / (L_c * ref))


#: The design constraints (bounds of single free variables, from the FingerSpec, are not listed: they are the
#: variables' domains).
CONSTRAINTS: tuple[ConstraintSpec, ...] = (
    ConstraintSpec("equilibrium", GRASP, "N", "force", _equilibrium, lambda c: 0.0, lambda c: 0.0,
                   labels=(".x", ".y", ".zeta")),
    ConstraintSpec("min_normal_force", FINGER, "N", "force", lambda v, f: (-v.force_x,),
                   lambda c: c.min_normal_force, lambda c: _INF, changes_with=frozenset({"force"}),
                   variable_bound=("force_x", -1.0), strict=True),
    ConstraintSpec("max_normal_force", FINGER, "N", "force", lambda v, f: (-v.force_x,),
                   lambda c: -_INF, lambda c: _none_is(c.max_normal_force, _INF),
                   present=lambda c: c.max_normal_force is not None, changes_with=frozenset({"force"}),
                   variable_bound=("force_x", -1.0)),
    ConstraintSpec("friction_cone", FINGER, "N", "force", _cone, lambda c: -_INF, lambda c: 0.0,
                   modes=frozenset({"rolling"}), changes_with=frozenset({"force"}), labels=("+", "-"),
                   scale=_cone_scale),
    ConstraintSpec("sliding_margin", FINGER, "N/m", "stiffness", _sliding_margin, lambda c: c.sliding_margin,
                   lambda c: _INF, modes=frozenset({"sliding"}), strict=True, nlp_slack=True,
                   scale=_sliding_margin_scale),
    ConstraintSpec("stiffness_budget", TOTAL, "N/m", "stiffness", lambda v, f: (v.stiffness_x + v.stiffness_y,),
                   lambda c: -_INF, lambda c: _none_is(c.stiffness_budget, _INF),
                   present=lambda c: c.stiffness_budget is not None, changes_with=frozenset({"stiffness"})),
    ConstraintSpec("force_budget", TOTAL, "N", "force", lambda v, f: (-v.force_x,),
                   lambda c: -_INF, lambda c: _none_is(c.force_budget, _INF),
                   present=lambda c: c.force_budget is not None, changes_with=frozenset({"force"})),
    ConstraintSpec("min_contact_distance", PAIR, "m", "length", _distance2,
                   lambda c: _none_is(c.min_contact_distance, 0.0) ** 2, lambda c: _INF,
                   present=lambda c: c.min_contact_distance is not None, changes_with=frozenset({"location"}),
                   squared=True),
)

#: by name
BY_NAME = {spec.name: spec for spec in CONSTRAINTS}


def applies(spec: ConstraintSpec, finger: Any) -> bool:
    """Whether a FINGER/TOTAL constraint has a term for ``finger`` (a :class:`graspopt.problem.FingerSpec`)."""
    return finger.mode in spec.modes


def variable_bounds(finger: Any, constraints: Any, field: str, ref: float | None = None) -> tuple[float, float]:
    """Physical bounds of the free variable ``field`` ("force_x", ...) of ``finger``: its own bounds intersected
    with every present constraint that is a bound of that variable (strict ones floored by ``ref``)."""
    var, comp = {"stiffness_x": ("stiffness", 0), "stiffness_y": ("stiffness", 1), "force_x": ("force", 0),
                 "force_y": ("force", 1), "stiffness_angle": ("stiffness_angle", 0)}[field]
    variable = getattr(finger, var)
    lo, hi = (variable.lower[comp], variable.upper[comp]) if variable.is_free else (variable.value[comp],) * 2
    for spec in CONSTRAINTS:
        if spec.variable_bound is None or spec.variable_bound[0] != field or not spec.present(constraints):
            continue
        if not applies(spec, finger):
            continue
        a, b = spec.bounds(constraints, ref)
        sign = spec.variable_bound[1]
        a, b = (a / sign, b / sign) if sign > 0 else (b / sign, a / sign)
        lo, hi = max(lo, a), min(hi, b)
    return float(lo), float(hi)


def affine_coefficients(function: Callable[..., tuple], base: Any, fields: tuple[str, ...]) -> list[list[float]]:
    """Coefficients of a function affine in some fields of a NamedTuple ``base`` (exact for affine functions).

    Returns, per output of ``function``, ``[constant, d/d field_1, ...]``: the value at the fields set to 0
    and the differences at each field set to 1.
    """
    zero = base._replace(**{f: 0.0 for f in fields})
    f0 = [float(x) for x in function(zero)]
    rows = [[c] for c in f0]
    for field in fields:
        f1 = function(zero._replace(**{field: 1.0}))
        for row, a, b in zip(rows, f1, f0, strict=True):
            row.append(float(a) - b)
    return rows


def check_value(spec: ConstraintSpec, pieces: tuple, constraints: Any) -> float:
    """The one value the numeric check reports for a FINGER/TOTAL/PAIR constraint: its most binding piece."""
    values = [float(p) for p in pieces]
    _, hi = spec.bounds(constraints)
    return max(values) if math.isfinite(hi) else min(values)
