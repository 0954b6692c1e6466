"""Stability report and error budget of a grasp (paper Sections II.D and III).

:func:`analyze` takes a :class:`graspopt.problem.Problem` (analyzed at its initial values) or contacts and a
load, and returns a frozen :class:`StabilityReport`: G and its residual, H, the scaled stiffness ``D H D`` with
``D = diag(1, 1, 1/L_c)`` (all entries and eigenvalues in N/m; L_c always reported), its eigenvalues and
eigenvectors, and a verdict with reasons. The grasp is reported stable when

1. it is in equilibrium, ``|D G| <= equilibrium_tolerance * force scale`` (G = 0, eq. (13)); the force scale is
   ``sum_k |f_k| + |F| + |M|/L_c`` (N);
2. H is positive definite by the dimensionless rule ``lambda_min(S H S) > 1e-9``, ``S = diag(H_ii)^(-1/2)``
   (:func:`graspopt.conventions.is_positive_definite`: independent of L_c, of the unit system and of a common
   scale of stiffnesses and forces); the stability margin reported is lambda_min(D H D) (N/m). H is undefined
   (reported not stable, naming the finger) where a sliding finger has s'22 = 0;
3. every finger pushes, ``f_x < 0`` (16);
4. every sliding finger satisfies ``s'22 > 0`` (20);
5. every rolling finger with a known friction coefficient mu is inside its friction cone,
   ``|f_y| <= mu (-f_x)`` (with a relative slack of 1e-6 of ``-f_x``, since optimizers satisfy bounds only to
   about 1e-8 relative); mu = None means not checked (reported as such, not as a failure).

:func:`error_budget` is the paper's error analysis made quantitative: given tolerances on the parameters, the
first-order worst-case loss of the stability margin ``sum_j |d lambda_min / d p_j| tol_j`` with the
contributions sorted, checked against a seeded Monte Carlo run of the exact H over uniform samples within the
tolerances.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .conventions import (
    DEFINITENESS_RTOL,
    default_characteristic_length,
    definiteness_margin,
    definiteness_noise,
    is_positive_definite,
    scaled_stiffness,
    scaling_matrix,
)
from .eigen import symmetric_eigen
from .error_budget import _G_UNITS, _H_UNITS, DEFAULT_TOLERANCES, BudgetItem, ErrorBudget, _fmt, _vec, error_budget
from .mechanics import contact_gradient_hessian, grasp_hessian_magnitude, load_gradient_hessian, sliding_margin
from .model import Contact, GraspInputError, Load
from .quality import GraspQuality, grasp_quality
from .results_io import SCHEMA_VERSION, UNITS, html_table, wrap_angle
from .sensitivity import (
    REPEATED_TOLERANCE,
    GraspSensitivity,
    _num,
    grasp_sensitivities,
)

__all__ = [
    "analyze",
    "StabilityReport",
    "Check",
    "FingerReport",
    "error_budget",
    "ErrorBudget",
    "BudgetItem",
    "DEFAULT_TOLERANCES",
    "EQUILIBRIUM_TOLERANCE",
    "DEFINITENESS_TOLERANCE",
    "CONE_TOLERANCE",
]

#: Relative equilibrium tolerance: ``|D G| <= EQUILIBRIUM_TOLERANCE * force scale``.
EQUILIBRIUM_TOLERANCE = 1e-6
#: H counts as positive definite when the scale-free margin lambda_min(S H S) > DEFINITENESS_TOLERANCE
#: (:func:`graspopt.conventions.is_positive_definite`, the rule of ``SolveResult.stable`` too).
DEFINITENESS_TOLERANCE = DEFINITENESS_RTOL
#: Relative slack of the friction-cone check, as a fraction of the normal force.
CONE_TOLERANCE = 1e-6



# ------------------------------------------------------------------------------------------------ report


@dataclass(frozen=True)
class Check:
    """One stability condition. ``passed`` is None when it could not be checked (e.g. friction unknown)."""

    name: str
    passed: bool | None
    message: str
    equation: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values."""
        return {"name": self.name, "passed": self.passed, "message": self.message, "equation": self.equation}


@dataclass(frozen=True)
class FingerReport:
    """Per-finger quantities of the report.

    Attributes:
        index, mode: finger number and contact mode. position (m), angle (rad): the contact frame L_f.
        force: (f_x, f_y) in L_f (N). normal_force: -f_x (N). stiffness: (s_x, s_y) (N/m).
        sliding_margin: s'22 of eq. (20) (N/m), reported for every finger (it is the condition for sliding ones).
        friction: mu or None. friction_ratio: |f_y| / (-f_x) (-), compare with mu.
        pushing, sliding_ok, in_cone: the check results (None = not applicable / not checked).
    """

    index: int
    mode: str
    position: tuple[float, float]
    angle: float
    force: tuple[float, float]
    normal_force: float
    stiffness: tuple[float, float]
    sliding_margin: float
    friction: float | None
    friction_ratio: float
    pushing: bool
    sliding_ok: bool | None
    in_cone: bool | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values; units in :data:`graspopt.results_io.UNITS` (the angle wrapped to (-pi, pi])."""
        return {"finger": self.index, "mode": self.mode, "position": list(self.position),
                "angle": wrap_angle(self.angle), "force": list(self.force), "normal_force": self.normal_force,
                "stiffness": list(self.stiffness), "sliding_margin": _num(self.sliding_margin),
                "friction": self.friction, "friction_ratio": _num(self.friction_ratio), "pushing": self.pushing,
                "sliding_ok": self.sliding_ok, "in_cone": self.in_cone}


@dataclass(frozen=True)
class StabilityReport:
    """The stability analysis of one grasp (see the module docstring for the verdict's conditions).

    Attributes:
        stable: the verdict. reasons: why (the failed checks' messages if unstable, the passed ones if stable;
            unchecked conditions are listed too). checks: every condition checked.
        min_eigenvalue: stability margin lambda_min(D H D) (N/m).
        eigenvalues: (3,) of D H D ascending (N/m). eigenvectors: (3, 3) columns, unit vectors of D H D in the
            coordinates (x, y, L_c zeta) (dimensionless); the object displacement is D v.
        characteristic_length: L_c (m); characteristic_length_source: where it came from.
        G: (3,) (N, N, N m). equilibrium_residual: |D G| (N). force_scale: (N). relative_residual: their ratio.
        H: (3, 3) (N/m, N, N m/rad). scaled_H: D H D (N/m).
        fingers: per-finger :class:`FingerReport`. contacts, load: the grasp analyzed.
        problem_name: the Problem's name, or None. evaluated_at: "initial values" (Problem) or "given contacts".
        free_variables: descriptions of the Problem's free variables (analyzed at their initial values).
        sensitivities: :class:`graspopt.sensitivity.GraspSensitivity` or None.
        error_budget: :class:`ErrorBudget` or None.
        tolerances used: equilibrium_tolerance (relative).
        quality: wrench-space quality of the contacts (:func:`graspopt.quality.grasp_quality` with each contact's
            friction coefficient and L_c), or None when a rolling contact's coefficient is unknown.
    """

    stable: bool
    reasons: tuple[str, ...]
    checks: tuple[Check, ...]
    min_eigenvalue: float
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    characteristic_length: float
    characteristic_length_source: str
    G: np.ndarray
    equilibrium_residual: float
    force_scale: float
    relative_residual: float
    H: np.ndarray
    scaled_H: np.ndarray
    fingers: tuple[FingerReport, ...]
    contacts: tuple[Contact, ...]
    load: Load
    problem_name: str | None = None
    evaluated_at: str = "given contacts"
    free_variables: tuple[str, ...] = ()
    sensitivities: GraspSensitivity | None = None
    error_budget: ErrorBudget | None = None
    equilibrium_tolerance: float = EQUILIBRIUM_TOLERANCE
    quality: GraspQuality | None = None

    @property
    def stability_margin(self) -> float:
        """lambda_min(D H D) (N/m)."""
        return self.min_eigenvalue

    @property
    def in_equilibrium(self) -> bool:
        """The equilibrium check passed (|D G| within the tolerance, relative to the force scale)."""
        return bool(self.checks[0].passed)

    @property
    def positive_definite(self) -> bool:
        """The definiteness check passed (H positive definite by the scale-free rule)."""
        return bool(self.checks[1].passed)

    def __repr__(self) -> str:
        name = "" if self.problem_name is None else f"{self.problem_name!r}, "
        return (f"StabilityReport({name}stable={self.stable}, min_eigenvalue={self.min_eigenvalue:.6g} N/m, "
                f"fingers={len(self.fingers)}, evaluated_at={self.evaluated_at!r})")

    def _repr_html_(self) -> str:
        """A compact table for Jupyter: the verdict, the checks and one row per finger."""
        verdict = "STABLE" if self.stable else "NOT STABLE"
        head = (f"<p><b>StabilityReport</b> {html.escape(self.problem_name or '')}: <b>{verdict}</b>, "
                f"lambda_min(D H D) = {self.min_eigenvalue:.6g} N/m ({html.escape(self.evaluated_at)})</p>")
        checks = html_table(["check", "passed", "message"],
                            [[c.name, {True: "yes", False: "NO", None: "n/c"}[c.passed], c.message]
                             for c in self.checks])
        fingers = html_table(["finger", "mode", "s_x (N/m)", "s_y (N/m)", "f_x (N)", "f_y (N)", "s'22 (N/m)"],
                             [[str(f.index), f.mode, *(f"{x:.6g}" for x in (*f.stiffness, *f.force,
                                                                             f.sliding_margin))]
                              for f in self.fingers])
        return head + checks + fingers

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible dict (no NaN: non-finite numbers become None); the keys are spelled as in result.json,
        their units in the ``units`` block (:data:`graspopt.results_io.UNITS`)."""
        return {
            "schema_version": SCHEMA_VERSION,
            "units": UNITS,
            "problem": self.problem_name,
            "evaluated_at": self.evaluated_at,
            "free_variables": list(self.free_variables),
            "stable": self.stable,
            "reasons": list(self.reasons),
            "checks": [c.to_dict() for c in self.checks],
            "min_eigenvalue": _num(self.min_eigenvalue),
            "eigenvalues": _num(self.eigenvalues),
            "eigenvectors": _num(self.eigenvectors),
            "eigenvector_coordinates": ["x (m)", "y (m)", "L_c zeta (m)"],
            "characteristic_length": self.characteristic_length,
            "characteristic_length_source": self.characteristic_length_source,
            "G": _num(self.G),
            "G_units": list(_G_UNITS),
            "equilibrium_residual": _num(self.equilibrium_residual),
            "force_scale": _num(self.force_scale),
            "relative_residual": _num(self.relative_residual),
            "equilibrium_tolerance": self.equilibrium_tolerance,
            "H": _num(self.H),
            "H_units": [list(r) for r in _H_UNITS],
            "scaled_H": _num(self.scaled_H),
            "fingers": [f.to_dict() for f in self.fingers],
            "contacts": [c.to_dict() for c in self.contacts],
            "load": self.load.to_dict(),
            "sensitivities": None if self.sensitivities is None else _plain_keys(self.sensitivities.to_dict()),
            "error_budget": None if self.error_budget is None else self.error_budget.to_dict(),
            "quality": None if self.quality is None else self.quality.to_dict(),
        }

    def to_text(self) -> str:
        """A readable report; every number carries its unit."""
        title = "Stability report" + (f": problem '{self.problem_name}'" if self.problem_name else "")
        lines = [title]
        if self.problem_name is not None:
            if self.free_variables:
                lines.append("  Analyzed at the INITIAL values of the free variables (not an optimized grasp):")
                lines.extend(f"    {v}" for v in self.free_variables)
            else:
                lines.append("  All variables fixed; analyzed at their values.")
        verdict = "STABLE" if self.stable else "NOT STABLE"
        lines.append(f"Verdict: {verdict}; stability margin lambda_min(D H D) = {_fmt(self.min_eigenvalue, 'N/m')}")
        for check in self.checks:
            mark = {True: "ok  ", False: "FAIL", None: "n/c "}[check.passed]
            eq = f" [{check.equation}]" if check.equation else ""
            lines.append(f"  {mark} {check.message}{eq}")
        lines.append(f"Characteristic length L_c = {_fmt(self.characteristic_length, 'm')} "
                     f"({self.characteristic_length_source}); D = diag(1, 1, 1/L_c)")
        lines.append(f"G = {_vec(self.G, _G_UNITS)}; |D G| = {_fmt(self.equilibrium_residual, 'N')} "
                     f"= {_fmt(self.relative_residual, '', 3)} x force scale {_fmt(self.force_scale, 'N')}")
        lines.append("H (eps = (x m, y m, zeta rad)):")
        for i in range(3):
            lines.append("  [" + ", ".join(_fmt(float(self.H[i, j]), _H_UNITS[i][j]) for j in range(3)) + "]")
        lines.append("D H D:")
        for i in range(3):
            lines.append("  [" + ", ".join(_fmt(float(self.scaled_H[i, j]), "N/m") for j in range(3)) + "]")
        lines.append("Eigenvalues of D H D and unit eigenvectors in (x, y, L_c zeta) (dimensionless):")
        for i in range(3):
            v = [round(float(x), 4) + 0.0 for x in self.eigenvectors[:, i]]  # -1e-17 printed as +0.0000
            lines.append(f"  lambda_{i + 1} = {_fmt(float(self.eigenvalues[i]), 'N/m')}: v = "
                         f"({v[0]:+.4f}, {v[1]:+.4f}, {v[2]:+.4f})")
        lines.append("Fingers:")
        for f in self.fingers:
            mu = "mu unknown" if f.friction is None else f"mu = {_fmt(f.friction, '', 3)}"
            lines.append(
                f"  finger {f.index} ({f.mode}): p = {_vec(f.position, ('m', 'm'))}, theta = {_fmt(f.angle, 'rad')}, "
                f"f = {_vec(f.force, ('N', 'N'))}, s = {_vec(f.stiffness, ('N/m', 'N/m'))}, "
                f"s'22 = {_fmt(f.sliding_margin, 'N/m')}, |f_y|/(-f_x) = {_fmt(f.friction_ratio, '', 3)} ({mu})")
        lines.append(_quality_text(self.quality))
        if self.sensitivities is not None:
            lines.append(_sensitivity_text(self.sensitivities))
        if self.error_budget is not None:
            lines.append(self.error_budget.to_text())
        return "\n".join(lines)


#: Unit-suffixed keys of :meth:`graspopt.sensitivity.GraspSensitivity.to_dict` -> the one spelling of the files.
_PLAIN_KEYS = {"eigenvalues_N_per_m": "eigenvalues", "characteristic_length_m": "characteristic_length"}


def _plain_keys(data: dict[str, Any]) -> dict[str, Any]:
    return {_PLAIN_KEYS.get(k, k): v for k, v in data.items()}


def _quality_text(quality: GraspQuality | None) -> str:
    if quality is None:
        return "Wrench-space quality: not computed (a rolling contact's friction coefficient is unknown)"
    closure = "force closure" if quality.force_closure else "NOT in force closure"
    return (f"Wrench-space quality (docs/quality.md; wrenches (f_x, f_y, moment / L_c) per N of normal force): "
            f"{closure}; Q1 = {_fmt(quality.epsilon_l1, '', 4)} (dimensionless), "
            f"Q-infinity = {_fmt(quality.epsilon_linf, '', 4)} (dimensionless); grasp matrix rank "
            f"{quality.grasp_matrix_rank}")


def _reference_step(unit: str, value: float) -> tuple[float, str]:
    """A typical small change of a parameter, for ranking sensitivities in the text report."""
    if unit == "m":
        return 1e-3, "1 mm"
    if unit == "rad":
        return math.radians(1.0), "1 deg"
    if value != 0:
        return 0.01 * abs(value), "1 %"
    step = {"1/m": 1.0, "N": 0.1, "N/m": 1.0, "N m": 1e-3}.get(unit, 1.0)
    return step, _fmt(step, unit)


def _sensitivity_text(sens: GraspSensitivity, top: int = 10) -> str:
    lines = ["Sensitivities of lambda_min (AD of the closed forms; location_finger measured forward along the "
             "fingertip, see docs/analysis.md)"
             + (": lambda_min is REPEATED, one-sided derivatives shown" if sens.min_eigenvalue_repeated else ":")]
    steps = [_reference_step(u, float(v)) for u, v in zip(sens.units, sens.values, strict=True)]
    effect = sens.min_eigenvalue_gain * np.array([s for s, _ in steps])
    order = np.argsort(-effect, kind="stable")
    lines.append(f"  the {min(top, len(order))} largest effects of a typical small change (1 mm, 1 deg, 1 % of the "
                 "value, or the step shown when the value is 0):")
    for i in order[:top]:
        unit = sens.units[i]
        step, step_text = steps[i]
        if sens.min_eigenvalue_repeated:
            d = (f"up {_fmt(sens.d_min_eigenvalue_up[i], 'N/m per ' + unit)}, "
                 f"down {_fmt(sens.d_min_eigenvalue_down[i], 'N/m per ' + unit)}")
        else:
            d = _fmt(sens.d_eigenvalues[i, 0], "N/m per " + unit)
        lines.append(f"    {sens.labels[i]} = {_fmt(sens.values[i], unit)}: d lambda_min/dp = {d} "
                     f"(|change| {_fmt(effect[i], 'N/m')} per {step_text})")
    return "\n".join(lines)


def _free_variables(problem) -> tuple[str, ...]:
    out = []
    units = {"stiffness": "N/m", "force": "N", "location": "", "stiffness_angle": "rad"}
    for k, finger in enumerate(problem.fingers):
        for name in ("stiffness", "force", "location", "stiffness_angle"):
            var = getattr(finger, name)
            if var is not None and var.is_free:
                u = units[name]
                rng = ", ".join(f"[{_fmt(lo, u)}, {_fmt(hi, u)}]" for lo, hi in zip(var.lower, var.upper, strict=True))
                init = ", ".join(_fmt(v, u) for v in var.value)
                label = "location (shape parameter t)" if name == "location" else name
                out.append(f"fingers[{k}].{label}: initial ({init}) within {rng}")
    return tuple(out)


def _grasp_checks(contacts, G, H, L, load, equilibrium_tolerance):
    D = scaling_matrix(L)
    DG = D @ G
    residual = float(np.linalg.norm(DG))
    scale = sum(math.hypot(*c.force) for c in contacts) + math.hypot(*load.force) + abs(load.moment) / L
    rel = residual / scale if scale > 0 else residual
    checks = []
    ok = rel <= equilibrium_tolerance
    checks.append(Check("equilibrium", ok,
                        f"equilibrium: |D G| = {_fmt(residual, 'N')} is {_fmt(rel, '', 3)} of the force scale "
                        f"{_fmt(scale, 'N')} ({'<=' if ok else '>'} tolerance {equilibrium_tolerance:g})"
                        + ("" if ok else f"; G = {_vec(G, _G_UNITS)}"), "(13)"))
    with np.errstate(invalid="ignore"):  # an undefined H (s'22 = 0) stays non-finite
        DHD = scaled_stiffness(H, L)
        DHD = 0.5 * (DHD + DHD.T)
    singular = [k for k, c in enumerate(contacts) if c.mode == "sliding" and not sliding_margin(c) != 0]
    if np.all(np.isfinite(DHD)):
        w, V = symmetric_eigen(DHD)
        pd = is_positive_definite(H, DEFINITENESS_TOLERANCE, magnitude=grasp_hessian_magnitude(contacts, load))
    else:  # H^fs = H^fr - X X^T / s'22 is undefined where s'22 = 0 (eq. (22))
        w, V, pd = np.full(3, np.nan), np.full((3, 3), np.nan), False
    if not np.all(np.isfinite(DHD)):
        where = ", ".join(f"fingers[{k}]" for k in singular) or "a contact"
        msg = (f"H undefined: s'22 = 0 at {where} (eq. (20)), so H^fs = H^fr - X X^T / s'22 (eq. (22)) has no "
               "finite value and the grasp has no local energy minimum along the slide")
    elif pd:
        msg = f"H positive definite: lambda_min(D H D) = {_fmt(w[0], 'N/m')} > 0"
    elif w[0] > 0 and definiteness_margin(H) > DEFINITENESS_TOLERANCE:
        msg = (f"H numerically singular: lambda_min(D H D) = {_fmt(w[0], 'N/m')}; the scale-free margin "
               f"lambda_min(S H S) = {_fmt(definiteness_margin(H), '', 3)} is within the rounding noise "
               f"{_fmt(definiteness_noise(H, grasp_hessian_magnitude(contacts, load)), '', 3)} of H's terms (an "
               f"entry of H cancelled to rounding error)")
    elif w[0] > 0:
        msg = (f"H numerically singular: lambda_min(D H D) = {_fmt(w[0], 'N/m')}; the scale-free margin "
               f"lambda_min(S H S) = {_fmt(definiteness_margin(H), '', 3)} is below {DEFINITENESS_TOLERANCE:g}")
    else:
        v = V[:, 0]
        msg = (f"H not positive definite: lambda_min(D H D) = {_fmt(w[0], 'N/m')} <= 0, unstable direction "
               f"(x, y, L_c zeta) = ({v[0]:+.3f}, {v[1]:+.3f}, {v[2]:+.3f})")
    checks.append(Check("positive_definite", pd, msg, "(13)"))
    fingers = []
    for k, c in enumerate(contacts):
        fx, fy = c.force
        margin = sliding_margin(c)
        pushing = fx < 0
        checks.append(Check(f"pushing[{k}]", pushing, f"finger {k} pushes: f_x = {_fmt(fx, 'N')} "
                            f"{'<' if pushing else '>='} 0", "(16)"))
        sliding_ok = None
        if c.mode == "sliding":
            sliding_ok = bool(margin > 0)
            checks.append(Check(f"sliding_margin[{k}]", sliding_ok,
                                f"fingers[{k}] (sliding): s'22 = {_fmt(margin, 'N/m')} "
                                + ("> 0" if sliding_ok else "<= 0: no local energy minimum along the slide"),
                                "(20)"))
        ratio = abs(fy) / -fx if fx < 0 else math.inf
        in_cone = None
        if c.mode == "rolling":
            if c.friction is None:
                checks.append(Check(f"friction_cone[{k}]", None, f"finger {k} (rolling): friction coefficient "
                                    f"unknown, friction cone not checked (|f_y|/(-f_x) = {_fmt(ratio, '', 3)})",
                                    "|f_y| <= mu (-f_x)"))
            else:
                in_cone = bool(abs(fy) <= c.friction * -fx + CONE_TOLERANCE * -fx)
                checks.append(Check(f"friction_cone[{k}]", in_cone,
                                    f"finger {k} (rolling): |f_y| = {_fmt(abs(fy), 'N')} "
                                    f"{'<=' if in_cone else '>'} mu (-f_x) = {_fmt(c.friction * -fx, 'N')} "
                                    f"(mu = {_fmt(c.friction, '', 3)})", "|f_y| <= mu (-f_x)"))
        fingers.append(FingerReport(index=k, mode=c.mode, position=c.position, angle=c.angle, force=c.force,
                                    normal_force=-fx, stiffness=c.stiffness, sliding_margin=margin,
                                    friction=c.friction, friction_ratio=ratio, pushing=pushing,
                                    sliding_ok=sliding_ok, in_cone=in_cone))
    return checks, fingers, residual, scale, rel, w, V, DHD


def analyze(problem_or_contacts, load: Load | None = None, *, characteristic_length: float | None = None,
            sensitivities: bool | None = None, error_budget_samples: int | None = None,
            tolerances: Mapping[str, float | str] | None = None, seed: int = 0,
            equilibrium_tolerance: float = EQUILIBRIUM_TOLERANCE) -> StabilityReport:
    """Stability report of a grasp.

    Args:
        problem_or_contacts: a :class:`graspopt.problem.Problem` (analyzed at its initial values, with its own
            load, characteristic length and friction coefficients), a sequence of :class:`Contact`, or one
            :class:`Contact`.
        load: the external load for contacts (not allowed with a Problem, which carries its own).
        characteristic_length: L_c (m); default: the problem's (``problem.characteristic_length``, else the
            shape's sqrt(area/pi)), else the RMS contact distance from the origin.
        sensitivities: attach sensitivities and the error budget (default: True for a Problem, False for
            contacts).
        error_budget_samples: Monte Carlo samples of the error budget (default 1000; 0 = first order only).
        tolerances: error-budget tolerances (default :data:`DEFAULT_TOLERANCES`).
        seed: error-budget Monte Carlo seed.
        equilibrium_tolerance: relative equilibrium tolerance (default 1e-6).

    Returns:
        :class:`StabilityReport`.
    """
    from .problem import Problem, initial_contacts
    from .problem import characteristic_length as problem_length

    if tolerances is not None and not isinstance(tolerances, Mapping):
        raise TypeError(f"tolerances: expected a mapping of name -> tolerance, got {type(tolerances).__name__}")

    problem_name, evaluated_at, free = None, "given contacts", ()
    if isinstance(problem_or_contacts, Problem):
        problem = problem_or_contacts
        if load is not None:
            raise GraspInputError("load", load, "a Problem carries its own load (problem.load); do not pass one")
        contacts = initial_contacts(problem)
        load = problem.load
        problem_name, evaluated_at, free = problem.name, "initial values", _free_variables(problem)
        if characteristic_length is None:
            L = problem_length(problem, contacts)
            source = ("problem.characteristic_length" if problem.characteristic_length is not None else
                      "shape sqrt(area/pi)" if problem.shape is not None else "RMS contact distance")
        else:
            L, source = characteristic_length, "given"
        sensitivities = True if sensitivities is None else sensitivities
    else:
        if isinstance(problem_or_contacts, Contact):
            contacts = [problem_or_contacts]
        else:
            try:
                contacts = list(problem_or_contacts)
            except TypeError:
                raise GraspInputError("problem_or_contacts", problem_or_contacts,
                                      "expected a Problem, a Contact or a sequence of Contacts") from None
        for i, c in enumerate(contacts):
            if not isinstance(c, Contact):
                raise GraspInputError(f"contacts[{i}]", c, "expected a graspopt.Contact")
        if not contacts:
            raise GraspInputError("contacts", contacts, "a grasp needs at least one contact")
        if load is not None and not isinstance(load, Load):
            raise GraspInputError("load", load, "expected a graspopt.Load or None")
        load = Load() if load is None else load
        if characteristic_length is None:
            L = default_characteristic_length(None, None, [c.position for c in contacts])
            source = "RMS contact distance"
        else:
            L, source = characteristic_length, "given"
        sensitivities = False if sensitivities is None else sensitivities
    if isinstance(L, bool) or not isinstance(L, (int, float)) or not (math.isfinite(L) and L > 0):
        raise GraspInputError("characteristic_length", L, "must be a finite number > 0 (m)")
    L = float(L)
    if not (isinstance(equilibrium_tolerance, (int, float)) and equilibrium_tolerance > 0):
        raise GraspInputError("equilibrium_tolerance", equilibrium_tolerance, "must be > 0")

    G, H = load_gradient_hessian(load)
    for c in contacts:
        with np.errstate(divide="ignore", invalid="ignore"):  # s'22 = 0: H is reported undefined below
            Gk, Hk = contact_gradient_hessian(c)
        G, H = G + Gk, H + Hk
    checks, fingers, residual, scale, rel, w, V, DHD = _grasp_checks(contacts, G, H, L, load,
                                                                      equilibrium_tolerance)
    stable = all(c.passed is not False for c in checks)
    if stable:
        reasons = tuple(c.message for c in checks)
    else:
        reasons = tuple(c.message for c in checks if c.passed is False)

    sens = budget = None
    if sensitivities and np.all(np.isfinite(H)):  # no derivative of an undefined H
        sens = grasp_sensitivities(contacts, load, characteristic_length=L, repeated_tolerance=REPEATED_TOLERANCE)
        samples = 1000 if error_budget_samples is None else error_budget_samples
        budget = error_budget(contacts, load, tolerances=tolerances, n_samples=samples, seed=seed,
                              characteristic_length=L, sensitivities=sens)
    unknown = any(c.friction is None and c.mode != "sliding" for c in contacts)
    quality = None if unknown else grasp_quality(contacts, [c.friction or 0.0 for c in contacts],
                                                 characteristic_length=L)
    return StabilityReport(
        stable=stable, reasons=reasons, checks=tuple(checks), min_eigenvalue=float(w[0]), eigenvalues=w,
        eigenvectors=V, characteristic_length=L, characteristic_length_source=source, G=G,
        equilibrium_residual=residual, force_scale=scale, relative_residual=rel, H=H, scaled_H=DHD,
        fingers=tuple(fingers), contacts=tuple(contacts), load=load, problem_name=problem_name,
        evaluated_at=evaluated_at, free_variables=free, sensitivities=sens, error_budget=budget,
        equilibrium_tolerance=float(equilibrium_tolerance), quality=quality,
    )
