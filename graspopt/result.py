"""Typed results of the grasp optimizer and JSON (de)serialization of problems.

:class:`SolveResult` is what :func:`graspopt.solve` returns: never ``None``, never a solver-dependent dict. It
carries the status (one small vocabulary, see :data:`graspopt.optimize.STATUS_TABLE`), the optimal contacts, the
grasp's force/moment vector G and stiffness matrix H (eq. (12)), the eigen-decomposition of the scaled matrix
``D H D`` (D = diag(1, 1, 1/L_c), eigenvalues in N/m), constraint residuals, multipliers, statistics, the
multi-start summary, and the problem it solved. ``to_dict``/``from_dict`` round-trip through JSON.

:func:`problem_to_dict` / :func:`problem_from_dict` serialize a :class:`graspopt.problem.Problem` (the shape
through ``shape.to_dict()`` and :func:`graspopt.shapes.shape_from_dict`).
"""

from __future__ import annotations

import functools
import html
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from . import problem_file as _problem_file
from .conventions import EQUILIBRIUM_RTOL, Status, force_scale, is_positive_definite, is_success
from .mechanics import grasp_hessian_magnitude, sliding_margin
from .model import Contact
from .problem import Problem, Variable
from .results_io import SCHEMA_VERSION, html_table, json_number, location_unit, number_from_json, wrap_angle

__all__ = ["SolveResult", "MultistartSummary", "LocalOptimum", "problem_to_dict", "problem_from_dict",
           "design_problem", "DESIGN_RTOL", "STATUSES"]

#: The status vocabulary of :class:`SolveResult` (mapped from IPOPT by ``graspopt.optimize.STATUS_TABLE``): the
#: solver outcomes of :class:`graspopt.conventions.Status` (the study-only "invalid"/"failed" excluded).
STATUSES = tuple(s.value for s in (Status.OPTIMAL, Status.ACCEPTABLE, Status.INFEASIBLE, Status.ITERATION_LIMIT,
                                   Status.DEGENERATE, Status.ERROR))


#: The problem in the problem-file schema (re-exported from :mod:`graspopt.problem_file`).
problem_to_dict = _problem_file.problem_to_dict


def problem_from_dict(data: dict[str, Any]) -> Problem:
    """Rebuild a :class:`Problem` from :func:`problem_to_dict` output, validated again
    (:func:`graspopt.problem_file.problem_from_dict`; a result may be of an infeasible problem, so the checks
    between values are not repeated). The dataclass-field layout of results written before the file schema (a
    top-level ``shape``, fingers with ``frame`` and ``{value, lower, upper}`` variables) is read too."""
    fingers = data.get("fingers") if isinstance(data, dict) else None
    legacy = isinstance(data, dict) and ("shape" in data or (
        isinstance(fingers, list) and any(isinstance(f, dict) and "frame" in f for f in fingers)))
    if not legacy:
        return _problem_file.problem_from_dict(data, consistency=False)

    def variable(v: dict[str, Any], scalar: bool) -> Any:
        def simplify(values):
            return values[0] if scalar else list(values)

        if v.get("lower") is None:
            return simplify(v["value"])
        return {"init": simplify(v["value"]), "min": simplify(v["lower"]), "max": simplify(v["upper"])}

    out: dict[str, Any] = {"name": data.get("name", "problem"), "description": data.get("description", "")}
    obj = dict(data["shape"]) if data.get("shape") else {}
    if data.get("characteristic_length") is not None:
        obj["characteristic_length"] = data["characteristic_length"]
    if obj:
        out["object"] = obj
    if data.get("load") is not None:
        out["load"] = data["load"]
    out["fingers"] = []
    for f in fingers or []:
        entry: dict[str, Any] = {}
        if f.get("location") is not None:
            entry["location"] = variable(f["location"], True)
        else:
            (px, py), angle, kappa_o = f["frame"]
            entry.update(position=[px, py], angle=angle, object_curvature=kappa_o)
        entry.update(mode=f["mode"], friction=f["friction"], tip_curvature=f["tip_curvature"],
                     stiffness_angle=variable(f["stiffness_angle"], True), stiffness=variable(f["stiffness"], False),
                     force=variable(f["force"], False))
        out["fingers"].append(entry)
    out["constraints"] = {k: v for k, v in (data.get("constraints") or {}).items() if v is not None}
    out["solver"] = dict(data.get("solver") or {})
    if data.get("robust") is not None:
        out["robust"] = data["robust"]
    return _problem_file.problem_from_dict(out, source=data.get("source"), consistency=False)


def design_problem(result: SolveResult, *, name: str | None = None) -> Problem:
    """The problem of ``result`` with every design value fixed at the returned point (location, stiffness angle,
    stiffness, force of each finger): a problem that can be analyzed, compared or solved again. Named
    ``<name>_design`` unless ``name`` is given. Raises ValueError when the result has no contacts."""
    problem = result.problem
    if not result.contacts:
        raise ValueError(f"the result (status {result.status}) has no contacts: there is no design to fix")
    fingers = []
    for finger, contact, t in zip(problem.fingers, result.contacts, result.locations, strict=True):
        changes: dict[str, Any] = {"stiffness": Variable.fixed(contact.stiffness),
                                   "force": Variable.fixed(contact.force),
                                   "stiffness_angle": Variable.fixed(contact.stiffness_angle)}
        if finger.location is not None:
            changes["location"] = Variable.fixed(t)
        fingers.append(replace(finger, **changes))
    constraints, relaxed = _design_constraints(result)
    description = f"The optimized design of '{problem.name}' (status {result.status}), every value fixed"
    if relaxed:
        description += (f"; {', '.join(relaxed)} set to the design's own value (met within the solver's "
                         f"tolerance, {DESIGN_RTOL:g} relative)")
    return replace(problem, fingers=tuple(fingers), constraints=constraints, name=name or f"{problem.name}_design",
                   description=description, source=None)


#: A constraint the returned point misses by at most this much (relative) is met within the solver's tolerance:
#: :func:`design_problem` sets it to the design's own value, so that the fixed design is a valid problem file.
DESIGN_RTOL = 1e-6


_ABOVE, _BELOW = 1 + 1e-12, 1 - 1e-12  # clear of the design's value by more than a recomputation's rounding


def _design_constraints(result: SolveResult):
    """The problem's constraints, with those the design meets only within :data:`DESIGN_RTOL` (an active budget,
    normal force, sliding margin or distance, a rounding error over its bound) set to the design's value."""
    cons = result.problem.constraints
    contacts = result.contacts
    changes: dict[str, float] = {}

    def near(value: float, bound: float, above: bool) -> bool:  # value misses the bound by rounding only
        miss = value - bound if above else bound - value
        return 0 < miss <= DESIGN_RTOL * max(abs(bound), abs(value))

    normal = [-c.force[0] for c in contacts]
    if normal and near(cons.min_normal_force, min(normal), above=True):
        changes["min_normal_force"] = min(normal) * _BELOW
    fmin = changes.get("min_normal_force", cons.min_normal_force)
    if cons.stiffness_budget is not None:
        total = sum(c.stiffness[0] + c.stiffness[1] for c in contacts)
        if near(total, cons.stiffness_budget, above=True):
            changes["stiffness_budget"] = total * _ABOVE
    if cons.force_budget is not None:
        total = sum(max(fmin, f) for f in normal)
        if near(total, cons.force_budget, above=True):
            changes["force_budget"] = total * _ABOVE
    if cons.max_normal_force is not None and normal and near(max(normal), cons.max_normal_force, above=True):
        changes["max_normal_force"] = max(normal) * _ABOVE
    margins = [sliding_margin(c) for c in contacts if c.mode == "sliding"]
    if margins and near(cons.sliding_margin, min(margins), above=True):
        changes["sliding_margin"] = min(margins) - abs(min(margins)) * (1 - _BELOW)
    if cons.min_contact_distance is not None and len(contacts) > 1:
        closest = min(math.dist(a.position, b.position) for i, a in enumerate(contacts) for b in contacts[i + 1:])
        if near(cons.min_contact_distance, closest, above=True):
            changes["min_contact_distance"] = closest * _BELOW
    return (replace(cons, **changes) if changes else cons), tuple(f"constraints.{k}" for k in changes)


def _array_to_json(array: np.ndarray) -> Any:
    array = np.asarray(array, dtype=float)
    if array.ndim == 0:
        return json_number(array)
    if array.ndim == 1:
        return [_number(v) for v in array.tolist()]
    return [_array_to_json(a) for a in array]


def _number(value: Any) -> float | str | None:
    """:func:`graspopt.results_io.json_number` (a finite float is itself)."""
    if type(value) is float and math.isfinite(value):
        return value
    return json_number(value)


def _numbers(mapping: Mapping[str, Any]) -> dict[str, Any]:
    """``{k: _number(v)}`` of a mapping (a copy of it when every value is a finite float, the common case: one pass
    over the values instead of a call a value)."""
    values = mapping.values()
    if all(type(v) is float for v in values) and all(map(math.isfinite, values)):
        return dict(mapping)
    return {k: _number(v) for k, v in mapping.items()}


def _array_from_json(data: Any) -> np.ndarray:
    def conv(d):
        return [conv(x) for x in d] if isinstance(d, list) else number_from_json(d)

    return np.array(conv(data), dtype=float)


@dataclass(frozen=True)
class LocalOptimum:
    """One distinct local optimum a multi-start search reached.

    Attributes:
        value: min eigenvalue (N/m) of the scaled grasp stiffness ``D H D`` there (IPOPT's value where a start
            of it was polished, the fast method's otherwise).
        locations: per finger the contact-location parameter (shape units; None for frame-given fingers).
        n_starts: how many starts ended there.
    """

    value: float
    locations: tuple[float | None, ...]
    n_starts: int

    def to_dict(self) -> dict[str, Any]:
        return {"value": json_number(self.value), "locations": list(self.locations), "n_starts": self.n_starts}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LocalOptimum:
        return cls(value=number_from_json(data["value"]), n_starts=int(data["n_starts"]),
                   locations=tuple(None if v is None else float(v) for v in data["locations"]))


@dataclass(frozen=True, eq=False)
class MultistartSummary:
    """Summary of a multi-start solve.

    Attributes:
        n_starts: number of starts (the first is the problem's own initial guess).
        n_reached_best: starts whose min eigenvalue is within ``rtol`` (relative) of the best successful one.
        values: per start, the min eigenvalue (N/m) of the scaled H at the start's end point (NaN when it failed
            to produce a point).
        statuses: per start, the status (vocabulary :data:`STATUSES`).
        iterations: per start, the IPOPT iteration count.
        solve_times: per start, wall time (s) of the IPOPT call.
        best_index: index of the start reported (the best successful one; the least infeasible if none).
        rtol: relative tolerance used for ``n_reached_best``.
        method: "ipopt", "sqp" or "auto" (SQP screening, IPOPT polish; see docs/optimizer.md).
        strategy: "multistart" (exactly the requested starts), "adaptive" or "global" (more starts while the
            stopping rule expects unseen optima, up to a budget).
        local_optima: the distinct optima reached, best first (:class:`LocalOptimum`).
        sdp_value: the fixed-location SDP's optimum (N/m) at the returned locations (None when not computed).
        sdp_agrees: whether that SDP value equals the returned one within ``rtol`` (None when not computed).
    """

    n_starts: int
    n_reached_best: int
    values: tuple[float, ...]
    statuses: tuple[str, ...]
    iterations: tuple[int, ...]
    solve_times: tuple[float, ...]
    best_index: int
    rtol: float = 1e-6
    method: str = "ipopt"
    strategy: str = "multistart"
    local_optima: tuple[LocalOptimum, ...] = ()
    sdp_value: float | None = None
    sdp_agrees: bool | None = None

    @property
    def fraction_reached_best(self) -> float:
        """``n_reached_best / n_starts`` (0 without starts)."""
        return self.n_reached_best / self.n_starts if self.n_starts else 0.0

    def summary_line(self) -> str:
        """"best of 3 local optima, reached from 9 of 20 starts" (and the SDP check when it ran)."""
        n = len(self.local_optima)
        text = (f"best of {n} local optim{'um' if n == 1 else 'a'}, " if n else "") + \
            f"reached from {self.n_reached_best} of {self.n_starts} start{'' if self.n_starts == 1 else 's'}"
        if self.sdp_agrees is not None:
            text += "; the fixed-location SDP there " + ("agrees" if self.sdp_agrees else
                                                          f"disagrees ({self.sdp_value:.10g} N/m)")
        return text

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible dict (NaN -> None)."""
        return {
            "n_starts": self.n_starts,
            "n_reached_best": self.n_reached_best,
            "values": [json_number(v) for v in self.values],
            "statuses": list(self.statuses),
            "iterations": list(self.iterations),
            "solve_times": list(self.solve_times),
            "best_index": self.best_index,
            "rtol": self.rtol,
            "method": self.method,
            "strategy": self.strategy,
            "local_optima": [o.to_dict() for o in self.local_optima],
            "sdp_value": json_number(self.sdp_value) if self.sdp_value is not None else None,
            "sdp_agrees": self.sdp_agrees,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MultistartSummary:
        """Inverse of :meth:`to_dict`."""
        return cls(
            n_starts=int(data["n_starts"]),
            n_reached_best=int(data["n_reached_best"]),
            values=tuple(number_from_json(v) for v in data["values"]),
            statuses=tuple(data["statuses"]),
            iterations=tuple(int(i) for i in data["iterations"]),
            solve_times=tuple(float(t) for t in data["solve_times"]),
            best_index=int(data["best_index"]),
            rtol=float(data.get("rtol", 1e-6)),
            method=str(data.get("method", "ipopt")),
            strategy=str(data.get("strategy", "multistart")),
            local_optima=tuple(LocalOptimum.from_dict(o) for o in data.get("local_optima", ())),
            sdp_value=None if data.get("sdp_value") is None else float(data["sdp_value"]),
            sdp_agrees=data.get("sdp_agrees"),
        )


_ARRAY_FIELDS = ("G", "H", "scaled_H", "eigenvalues", "eigenvectors")


#: id(finger spec) -> (the spec, finger index, its free key paths): a study's cases share the finger specs their key
#: paths do not touch, so the paths are built once per spec (the spec is kept, so its id is not reused)
_FREE_PATHS: dict[int, tuple[Any, int, tuple[str, ...]]] = {}


def _free_paths(i: int, finger: Any) -> tuple[str, ...]:
    """The key paths of finger ``i``'s free design components (bounds that differ), in the order of
    :meth:`SolveResult.finger_values`."""
    known = _FREE_PATHS.get(id(finger))
    if known is not None and known[0] is finger and known[1] == i:
        return known[2]
    free = []
    for name in ("location", "stiffness_angle", "stiffness", "force"):
        var = getattr(finger, name)
        if var is None or not var.is_free:
            continue
        for k, (lo, hi) in enumerate(zip(var.lower, var.upper, strict=True)):
            if hi > lo:
                free.append(f"fingers[{i}].{name}" + (f"[{k}]" if var.size > 1 else ""))
    if len(_FREE_PATHS) >= 256:
        _FREE_PATHS.clear()
    _FREE_PATHS[id(finger)] = (finger, i, tuple(free))
    return tuple(free)


@dataclass(frozen=True, eq=False)
class SolveResult:
    """Result of :func:`graspopt.solve` / :meth:`graspopt.optimize.GraspOptimizer.solve`.

    Attributes:
        status: one of :data:`STATUSES` ("optimal", "acceptable", "infeasible", "iteration_limit", "degenerate",
            "error").
        min_eigenvalue: lambda_min of the scaled stiffness matrix ``D H D`` (N/m) at the returned contacts,
            computed from the contacts (not the NLP's epigraph variable); NaN when there is no point.
        contacts: the optimal contacts (:class:`graspopt.model.Contact`), one per finger; empty when no contact
            could be built (status "error").
        locations: per finger, the contact-location parameter on the shape, or None (frame given directly).
        G: (3,) force/moment vector ``G_e + sum G_k`` (N, N, N m), eq. (12); zero at equilibrium.
        H: (3, 3) grasp stiffness matrix ``H_e + sum H_k`` (unscaled: N/m, N, N m/rad), eq. (12).
        scaled_H: ``D H D`` with ``D = diag(1, 1, 1/L_c)`` (all entries N/m).
        eigenvalues: ascending eigenvalues of ``scaled_H`` (N/m).
        eigenvectors: columns = unit eigenvectors of ``scaled_H`` (in scaled coordinates (x, y, L_c zeta)).
        characteristic_length: L_c (m).
        epigraph: the NLP's epigraph variable t (N/m) at the returned point (= min_eigenvalue at an optimum).
        residuals: constraint name -> violation (>= 0; 0 when satisfied), evaluated from the returned contacts
            (independent of the NLP). Units: those of the constraint (N, N m, N/m, m, ...).
        residual_groups: constraint group -> largest violation relative to the bound's size.
        equilibrium_residual: max |G_i| over (G_x, G_y, G_zeta / L_c) (N).
        active_constraints: names of constraints and bounds active (within 1e-6 relative) at the solution.
        multipliers: NLP constraint name -> Lagrange multiplier (IPOPT sign convention, scaled NLP units:
            stiffness rows per s_ref, force rows per f_ref; see docs/optimizer.md).
        sliding_margins: per finger, s'22 of eq. (20) (N/m) at the solution (any mode).
        iterations: IPOPT iterations of the reported start.
        timings: wall times (s): "build" (NLP construction of the optimizer used), "solve" (all starts),
            "best_start", "total".
        multistart: :class:`MultistartSummary`.
        message: IPOPT's return_status of the reported start, or an error message.
        diagnosis: for non-successful statuses, which constraint groups are violated at the best point.
        problem: the :class:`graspopt.problem.Problem` that was solved.
        versions: {"graspopt", "casadi", "ipopt", "numpy"} versions.
        seed: the multi-start seed.
        timestamp: ISO 8601 UTC time of the solve.
        robust: a :class:`graspopt.robust.RobustResult` when the problem has a ``robust`` spec, else None.
        null_directions: for status "degenerate", the unit directions in (x, y, L_c zeta) (the coordinates of
            ``eigenvectors``) of zero stiffness for every admissible design (:mod:`graspopt.degeneracy`); else ().
        traceback: for status "error" raised by CasADi/IPOPT or by evaluating the solution, the formatted
            traceback of the exception (``message`` has its one-line summary); else "".
    """

    status: str
    min_eigenvalue: float
    contacts: tuple[Contact, ...]
    locations: tuple[float | None, ...]
    G: np.ndarray
    H: np.ndarray
    scaled_H: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    characteristic_length: float
    epigraph: float
    residuals: dict[str, float]
    residual_groups: dict[str, float]
    equilibrium_residual: float
    active_constraints: tuple[str, ...]
    multipliers: dict[str, float]
    sliding_margins: tuple[float, ...]
    iterations: int
    timings: dict[str, float]
    multistart: MultistartSummary
    message: str
    diagnosis: str | None
    problem: Problem
    versions: dict[str, str | None] = field(default_factory=dict)
    seed: int | None = None
    timestamp: str = ""
    robust: Any = None
    null_directions: tuple[tuple[float, float, float], ...] = ()
    traceback: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "null_directions", tuple(tuple(float(v) for v in d) for d in self.null_directions))
        if self.status not in STATUSES:
            raise ValueError(f"status = {self.status!r}: must be one of {STATUSES}")
        object.__setattr__(self, "status", Status(self.status))
        for name in _ARRAY_FIELDS:
            value = np.array(getattr(self, name), dtype=float)
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def success(self) -> bool:
        """``status`` is optimal or acceptable (the optimizer downgrades a point that violates a constraint to
        "infeasible", so success also means every constraint holds at the returned point)."""
        return is_success(self.status)

    @functools.cached_property
    def stable(self) -> bool:
        """True when the returned grasp is a stable equilibrium: G = 0 (relative to the grasp's force scale,
        :data:`graspopt.conventions.EQUILIBRIUM_RTOL`), s'22 > 0 for every sliding finger (eq. (20)) and H
        positive definite by the dimensionless rule :func:`graspopt.conventions.is_positive_definite`, above the
        rounding noise of H's terms (:func:`graspopt.conventions.definiteness_noise`).

        Computed once per result (every field it reads is immutable: frozen dataclasses, read-only arrays); a study
        row and the result's ``to_dict`` both read it."""
        if not self.contacts or not np.all(np.isfinite(self.H)):
            return False
        scale = force_scale([c.force for c in self.contacts], self.problem.load.force)
        if not self.equilibrium_residual <= EQUILIBRIUM_RTOL * scale:
            return False
        for c, margin in zip(self.contacts, self.sliding_margins, strict=True):
            if c.mode == "sliding" and not margin > 0:
                return False
        # the rounding noise of H's terms too: a diagonal entry that cancelled to noise is no stiffness
        return is_positive_definite(self.H, magnitude=grasp_hessian_magnitude(self.contacts, self.problem.load))

    @property
    def stiffnesses(self) -> tuple[tuple[float, float], ...]:
        """(s_x, s_y) (N/m) per finger."""
        return tuple(c.stiffness for c in self.contacts)

    @property
    def forces(self) -> tuple[tuple[float, float], ...]:
        """(f_x, f_y) (N) in L_f per finger."""
        return tuple(c.force for c in self.contacts)

    @property
    def local_optima(self) -> tuple[LocalOptimum, ...]:
        """The distinct local optima the multi-start search reached, best first (``multistart.local_optima``)."""
        return self.multistart.local_optima

    def summary(self) -> str:
        """A few lines for humans."""
        lines = [f"status {self.status} ({self.message}); min eigenvalue {self.min_eigenvalue:.6g} N/m; "
                 f"{self.multistart.summary_line()}"]
        for i, c in enumerate(self.contacts):
            loc = "" if self.locations[i] is None else f"t={self.locations[i]:.6g} "
            lines.append(f"  finger {i} ({c.mode}): {loc}p=({c.position[0]:.6g}, {c.position[1]:.6g}) m, "
                         f"s=({c.stiffness[0]:.6g}, {c.stiffness[1]:.6g}) N/m, "
                         f"f=({c.force[0]:.6g}, {c.force[1]:.6g}) N")
        if self.diagnosis:
            lines.append(f"  diagnosis: {self.diagnosis}")
        return "\n".join(lines)

    def finger_values(self) -> list[dict[str, Any]]:
        """Per finger, every design value at the returned point (angles wrapped to (-pi, pi]): mode, location
        (rad or m, see ``location_unit``), position (m), contact angle theta (rad), stiffness angle phi (rad),
        stiffness (N/m), force (N), sliding margin s'22 (N/m), and the key paths of the free variables."""
        unit = location_unit(self.problem.shape)
        out = []
        for i, (finger, c) in enumerate(zip(self.problem.fingers, self.contacts, strict=False)):
            t = self.locations[i] if i < len(self.locations) else None
            margin = self.sliding_margins[i] if i < len(self.sliding_margins) else math.nan
            free = list(_free_paths(i, finger))
            out.append({"finger": i, "mode": c.mode, "location": None if t is None else float(t),
                        "location_unit": None if t is None else unit,
                        "position": [float(c.position[0]), float(c.position[1])], "angle": wrap_angle(c.angle),
                        "stiffness_angle": wrap_angle(c.stiffness_angle),
                        "stiffness": [float(v) for v in c.stiffness], "force": [float(v) for v in c.force],
                        "sliding_margin": json_number(margin), "free": free})
        return out

    def active_multipliers(self) -> dict[str, float | None]:
        """Active constraint or bound name -> its Lagrange multiplier (scaled NLP units, docs/optimizer.md), None
        when the NLP reports none under that name."""
        out: dict[str, float | None] = {}
        for name in self.active_constraints:
            value = self.multipliers.get(name, self.multipliers.get(f"bound:{name}"))
            out[name] = None if value is None else json_number(value)
        return out

    def __repr__(self) -> str:
        name = getattr(self.problem, "name", "?")
        return (f"SolveResult({name!r}, status={str(self.status.value)!r}, stable={self.stable}, "
                f"min_eigenvalue={self.min_eigenvalue:.6g} N/m, fingers={len(self.contacts)}, "
                f"starts={self.multistart.n_reached_best}/{self.multistart.n_starts})")

    def _repr_html_(self) -> str:
        """A compact table for Jupyter: the verdict and one row per finger."""
        head = (f"<p><b>SolveResult</b> {html.escape(str(getattr(self.problem, 'name', '')))}: status "
                f"<b>{html.escape(str(self.status.value))}</b>, stable {self.stable}, min eigenvalue "
                f"{self.min_eigenvalue:.6g} N/m, {self.multistart.n_reached_best}/{self.multistart.n_starts} starts "
                f"reached the best</p>")
        return head + html_table(
            ["finger", "mode", "location", "s_x (N/m)", "s_y (N/m)", "f_x (N)", "f_y (N)", "phi (rad)"],
            [[str(v["finger"]), v["mode"],
              "-" if v["location"] is None else f"{v['location']:.6g} {v['location_unit']}",
              *(f"{x:.6g}" for x in (*v["stiffness"], *v["force"], v["stiffness_angle"]))]
             for v in self.finger_values()])

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible dict (numpy arrays -> nested lists, NaN -> None, inf -> "inf"), with the schema
        version, per finger every design value (:meth:`finger_values`), the active constraints' multipliers
        (:meth:`active_multipliers`) and ``stable``; :meth:`from_dict` ignores these derived keys. The units of the
        keys (:data:`graspopt.results_io.UNITS`) are added to result.json by the command line, not to every stored
        case of a study."""
        data: dict[str, Any] = {"schema_version": SCHEMA_VERSION, "success": self.success,
                                "stable": self.stable, "fingers": self.finger_values(),
                                "active_multipliers": self.active_multipliers()}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "status":
                value = str(value.value)
            elif f.name in _ARRAY_FIELDS:
                value = _array_to_json(value)
            elif f.name == "contacts":
                value = [c.to_dict() for c in value]
            elif f.name == "locations":
                value = [None if v is None else float(v) for v in value]
            elif f.name == "multistart":
                value = value.to_dict()
            elif f.name == "problem":
                value = problem_to_dict(value)
            elif f.name in ("residuals", "residual_groups", "multipliers", "timings"):
                value = _numbers(value)
            elif f.name in ("min_eigenvalue", "characteristic_length", "epigraph", "equilibrium_residual"):
                value = json_number(value)
            elif f.name in ("sliding_margins",):
                value = [json_number(v) for v in value]
            elif f.name in ("active_constraints",):
                value = list(value)
            elif f.name == "versions":
                value = dict(value)
            elif f.name == "robust":
                value = None if value is None else value.to_dict()
            elif f.name == "null_directions":
                value = [list(d) for d in value]
            data[f.name] = value
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SolveResult:
        """Inverse of :meth:`to_dict`."""
        values: dict[str, Any] = {}
        for f in fields(cls):
            if f.name not in data:
                continue
            value = data[f.name]
            if f.name in _ARRAY_FIELDS:
                value = _array_from_json(value)
            elif f.name == "contacts":
                value = tuple(Contact.from_dict(c) for c in value)
            elif f.name == "locations":
                value = tuple(None if v is None else float(v) for v in value)
            elif f.name == "multistart":
                value = MultistartSummary.from_dict(value)
            elif f.name == "problem":
                value = problem_from_dict(value)
            elif f.name in ("residuals", "residual_groups", "multipliers", "timings"):
                value = {k: number_from_json(v) for k, v in value.items()}
            elif f.name in ("min_eigenvalue", "characteristic_length", "epigraph", "equilibrium_residual"):
                value = number_from_json(value)
            elif f.name == "sliding_margins":
                value = tuple(number_from_json(v) for v in value)
            elif f.name == "active_constraints":
                value = tuple(value)
            elif f.name == "robust" and value is not None:
                from .robust_result import RobustResult

                value = RobustResult.from_dict(value)
            values[f.name] = value
        return cls(**values)
