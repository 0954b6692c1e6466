"""The independent check of a design: every constraint evaluated at physical contacts, apart from the NLP.

:func:`constraint_rows` evaluates the rows of :data:`graspopt.constraints.CONSTRAINTS` (equilibrium (12), normal
forces (16), friction cones, sliding margins (20), budgets, contact distances) and the variables' own bounds on
floats; the optimizer downgrades a point that violates one of them to "infeasible" (docs/optimizer.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import constraints as cons
from .mechanics import contact_parameters, grasp_gradient_hessian
from .problem import Problem
from .structure import _location_bounds, _Scales, _scales

__all__ = ["ConstraintRow", "constraint_rows", "FEASIBILITY_RTOL", "ACTIVE_RTOL"]

#: A constraint counts as satisfied when its violation is at most this times the size of its bound.
FEASIBILITY_RTOL = 1e-6
#: Constraints within this relative distance of a bound are reported active.
ACTIVE_RTOL = 1e-6


def _diagnosis(rows, status: str) -> str:
    bad = [r for r in rows if r.relative_violation > FEASIBILITY_RTOL]
    if not bad:
        return f"status {status}; no constraint is violated at the returned point"
    groups: dict[str, ConstraintRow] = {}
    for r in bad:
        if r.group not in groups or r.relative_violation > groups[r.group].relative_violation:
            groups[r.group] = r
    parts = [f"{g} (worst {r.name}: violated by {r.violation:.3g} {r.unit})" for g, r in groups.items()]
    text = "violated at the least-infeasible point: " + "; ".join(parts)
    active = [r.name for r in rows if r.active]
    if active:
        text += "; active there: " + ", ".join(active)
    return text


# ------------------------------------------------------------------------------------ constraint check

@dataclass(frozen=True)
class ConstraintRow:
    """One constraint evaluated at contacts: ``lower <= value <= upper`` (units ``unit``).

    ``scale`` is the bound's size used for relative violations and activity.
    """

    name: str
    group: str
    value: float
    lower: float
    upper: float
    scale: float
    unit: str

    @property
    def violation(self) -> float:
        return max(self.lower - self.value, self.value - self.upper, 0.0)

    @property
    def relative_violation(self) -> float:
        return self.violation / self.scale

    @property
    def active(self) -> bool:
        if self.lower == self.upper:
            return False  # equalities are always active: not reported
        gap = min(abs(self.value - self.lower), abs(self.value - self.upper))
        return gap <= ACTIVE_RTOL * self.scale


def _row(name: str, group: str, value: float, lower: float, upper: float, scale: float, unit: str) -> ConstraintRow:
    """``ConstraintRow(...)`` without the frozen dataclass's per-field ``object.__setattr__`` (an equal object)."""
    row = object.__new__(ConstraintRow)
    row.__dict__.update(name=name, group=group, value=value, lower=lower, upper=upper, scale=scale, unit=unit)
    return row


def constraint_rows(problem: Problem, contacts, locations=None, *, scales: _Scales | None = None, G=None
                    ) -> list[ConstraintRow]:
    """Every constraint of the design problem evaluated at physical contacts (independent of the NLP).

    Rows: "bounds" (each free variable within its own bounds), then every declared constraint of
    :data:`graspopt.constraints.CONSTRAINTS` present in ``problem.constraints`` ("equilibrium": G_x, G_y in N,
    G_zeta / L_c in N, eq. (12); "min_normal_force", "max_normal_force", "friction_cone" (rolling, the most
    binding of its two rows), "sliding_margin" (sliding, eq. (20)), "stiffness_budget", "force_budget",
    "min_contact_distance"), evaluated on floats. ``locations``: per finger the location parameter (None for
    frame fingers). ``G``: the grasp's G at ``contacts`` when the caller has computed it already
    (:func:`graspopt.mechanics.grasp_gradient_hessian`).
    """
    return [_row(*t) for t in _row_tuples(problem, contacts, locations, scales=scales, G=G)]


def _row_tuples(problem: Problem, contacts, locations=None, *, scales: _Scales | None = None, G=None) -> list[tuple]:
    """The rows of :func:`constraint_rows` as tuples ``(name, group, value, lower, upper, scale, unit)`` (the
    optimizer reads them without making the row objects)."""
    sc = _scales(problem) if scales is None else scales
    c = problem.constraints
    refs = {"force": sc.f_ref, "stiffness": sc.s_ref, "length": sc.L_c}
    rows: list[tuple] = []
    append = rows.append
    fingers = problem.fingers
    locations = locations if locations is not None else [None] * len(contacts)
    params = [contact_parameters(contact) for contact in contacts]
    if G is None:
        G, _ = grasp_gradient_hessian(contacts, problem.load)

    # "bounds": each free variable within its own bounds (scale: the larger bound's size, at least 1e-12)
    for k, (contact, finger) in enumerate(zip(contacts, fingers, strict=True)):
        tag = f"fingers[{k}]"  # format_path("fingers", k)
        if finger.location is not None and finger.location.is_free and locations[k] is not None:
            lo, hi = _location_bounds(problem, k)
            append((f"{tag}.location", "bounds", float(locations[k]), lo, hi, max(abs(lo), abs(hi), 1e-12), ""))
        if finger.stiffness.is_free:
            (l0, l1), (u0, u1), (s0, s1) = finger.stiffness.lower, finger.stiffness.upper, contact.stiffness
            append((f"{tag}.stiffness_x", "bounds", float(s0), l0, u0, max(abs(l0), abs(u0), 1e-12), "N/m"))
            append((f"{tag}.stiffness_y", "bounds", float(s1), l1, u1, max(abs(l1), abs(u1), 1e-12), "N/m"))
        if finger.force.is_free:
            (l0, l1), (u0, u1), (f0, f1) = finger.force.lower, finger.force.upper, contact.force
            append((f"{tag}.force_x", "bounds", float(f0), l0, u0, max(abs(l0), abs(u0), 1e-12), "N"))
            if finger.mode == "rolling":
                append((f"{tag}.force_y", "bounds", float(f1), l1, u1, max(abs(l1), abs(u1), 1e-12), "N"))
        if finger.stiffness_angle.is_free:
            lo, hi = finger.stiffness_angle.lower[0], finger.stiffness_angle.upper[0]
            append((f"{tag}.stiffness_angle", "bounds", float(contact.stiffness_angle), lo, hi,
                        max(abs(lo), abs(hi), 1e-12), "rad"))

    def add(spec, name, value, lo, hi, scale):
        floor = 1e-9 * refs[spec.reference]
        if spec.squared:
            value, lo, hi, scale = (math.sqrt(max(a, 0.0)) for a in (value, lo, hi, scale))
        append((name, spec.name, float(value), lo, hi, max(scale, floor), spec.unit))

    for spec in cons.CONSTRAINTS:
        if not spec.present(c):
            continue
        lo, hi = spec.bounds(c)
        finite_lo, finite_hi = math.isfinite(lo), math.isfinite(hi)
        # the larger finite bound's size, 0 without one: max((abs(b) for b in (lo, hi) if isfinite(b)), default=0)
        if finite_lo and finite_hi:
            size = max(abs(lo), abs(hi))
        else:
            size = abs(lo) if finite_lo else abs(hi) if finite_hi else 0.0
        most_binding = max if finite_hi else min  # graspopt.constraints.check_value
        scope = spec.scope
        if scope == cons.GRASP:
            for label, value in zip(spec.labels, spec.pieces(G, sc.L_c, 1.0), strict=True):
                append((f"{spec.name}{label}", spec.name, float(value), lo, hi, sc.f_ref, spec.unit))
        elif scope == cons.FINGER:
            modes, scale_of, pieces = spec.modes, spec.scale, spec.pieces
            for k, (v, finger) in enumerate(zip(params, fingers, strict=True)):
                if finger.mode in modes:  # cons.applies
                    scale = scale_of(v, finger, c) if scale_of is not None else size
                    values = pieces(v, finger)
                    value = float(values[0]) if len(values) == 1 else most_binding([float(p) for p in values])
                    add(spec, f"fingers[{k}].{spec.name}", value, lo, hi, scale)
        elif scope == cons.TOTAL:
            terms = [spec.pieces(v, f) for v, f in zip(params, fingers, strict=True) if cons.applies(spec, f)]
            total = [sum(float(t[i]) for t in terms) for i in range(len(spec.labels))]
            add(spec, spec.name, most_binding([float(p) for p in total]), lo, hi, size)
        elif scope == cons.PAIR:
            for i in range(len(contacts)):
                for j in range(i + 1, len(contacts)):
                    value = cons.check_value(spec, spec.pieces(contacts[i].position, contacts[j].position), c)
                    add(spec, f"{spec.name}.{i}-{j}", value, lo, hi, size)
    return rows
