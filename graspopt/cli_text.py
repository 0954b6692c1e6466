"""What the commands print and write: the text summaries, report.md, the result and certificate documents, and
the figure lists each command asks :mod:`graspopt.plot` for. Pure functions of the objects they describe; part
of the command line (:mod:`graspopt.cli` imports them).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .problem_file import (
    ProblemFile,
)
from .results_io import (
    SCHEMA_VERSION,
    UNITS,
    wrap_angle,
)


def _table(headers: Sequence[str], rows: Sequence[Sequence[str]], *, markdown: bool = False) -> str:
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) if rows else len(str(h))
              for i, h in enumerate(headers)]
    if markdown:
        lines = ["| " + " | ".join(str(h) for h in headers) + " |",
                 "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
        lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
        return "\n".join(lines)
    lines = ["  ".join(str(h).ljust(w) for h, w in zip(headers, widths, strict=True)).rstrip()]
    lines += ["  ".join(str(c).ljust(w) for c, w in zip(row, widths, strict=True)).rstrip() for row in rows]
    return "\n".join(lines)


def _g(value: Any, digits: int = 4) -> str:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return "-"
    if math.isnan(value):
        return "nan"
    return f"{value:.{digits}g}"


def _describe_problem(problem) -> list[list[str]]:
    rows = []
    for i, f in enumerate(problem.fingers):
        if f.location is not None:
            where = _variable_text(f.location, "")
        else:
            (px, py), angle, kappa_o = f.frame
            where = f"p=({_g(px * 1e3)}, {_g(py * 1e3)}) mm, theta={_g(angle)} rad, kappa_o={_g(kappa_o)} 1/m"
        rows.append([str(i), f.mode, where, _variable_text(f.stiffness, "N/m"), _variable_text(f.force, "N"),
                     f"{_g(f.tip_curvature)} 1/m", _g(f.friction, 3)])
    return rows


def _variable_text(var, unit: str) -> str:
    def vec(values):
        return _g(values[0]) if len(values) == 1 else "(" + ", ".join(_g(v) for v in values) + ")"

    text = vec(var.value)
    if var.is_free:
        text = f"{text} in [{vec(var.lower)}, {vec(var.upper)}]"
    return f"{text} {unit}".rstrip()


def _count_free(problem) -> int:
    n = 0
    for f in problem.fingers:
        for var in (f.location, f.stiffness, f.force, f.stiffness_angle):
            if var is not None and var.is_free:
                n += sum(1 for lo, hi in zip(var.lower, var.upper, strict=True) if hi > lo)
    return n


def _problem_summary(pf: ProblemFile) -> dict[str, Any]:
    p = pf.problem
    shape = None if p.shape is None else getattr(p.shape, "kind", type(p.shape).__name__)
    return {"name": p.name, "source": pf.source, "description": p.description, "shape": shape,
            "n_fingers": len(p.fingers), "modes": [f.mode for f in p.fingers], "n_free": _count_free(p),
            "load": p.load.to_dict(), "constraints": p.constraints.to_dict(), "solver": p.solver.to_dict(),
            "has_study": pf.study is not None}


def _problem_text(pf: ProblemFile) -> str:
    p = pf.problem
    s = _problem_summary(pf)
    lines = [f"{p.name}: {p.description}".rstrip(": ") if p.description else p.name]
    lines.append(f"  object: {s['shape'] or 'none (contact frames given directly)'}; "
                 f"{len(p.fingers)} finger(s); {s['n_free']} free design variable(s)")
    load = p.load
    if any(load.force) or load.moment:
        lines.append(f"  load: F = ({_g(load.force[0])}, {_g(load.force[1])}) N at q = ({_g(load.point[0] * 1e3)}, "
                     f"{_g(load.point[1] * 1e3)}) mm, M = {_g(load.moment)} N m")
    lines.append("")
    lines.append(_table(["fingers[i]", "mode", "location / frame", "stiffness (s_x, s_y)", "force (f_x, f_y)",
                         "tip kappa_f", "mu"], _describe_problem(p)))
    cons = {k: v for k, v in p.constraints.to_dict().items() if v is not None}
    units = {"min_normal_force": "N", "stiffness_budget": "N/m", "force_budget": "N", "sliding_margin": "N/m",
             "min_contact_distance": "m"}
    lines.append("")
    lines.append("  constraints: " + ", ".join(f"{k} = {_g(v)} {units.get(k, '')}".rstrip() for k, v in cons.items()))
    lines.append(f"  solver: multistart = {p.solver.multistart}, seed = {p.solver.seed}")
    return "\n".join(lines)


@dataclass(frozen=True)
class _FigureKit:
    """What a figure list needs: the plot module and the drawing options of the command line."""

    plot: Any
    units: str = "auto"


def _result_figures(kit: _FigureKit, result) -> list[tuple[str, Callable[[], Any]]]:
    """(file stem, drawing function) of the figures of a solve result: each drawn from the result itself."""
    plot = kit.plot
    return [("grasp", lambda: plot.plot_grasp(result, units=kit.units)),
            ("modes", lambda: plot.plot_modes(result, units=kit.units)),
            ("energy", lambda: plot.plot_energy_landscape(result, units=kit.units))]


def _problem_figures(kit: _FigureKit, problem) -> list[tuple[str, Callable[[], Any]]]:
    """Figures of a problem at its initial (or fixed) values, with its load and L_c."""
    from .problem import characteristic_length, initial_contacts

    contacts = initial_contacts(problem)
    plot = kit.plot
    common = dict(shape=problem.shape, load=problem.load, units=kit.units)
    return [("grasp", lambda: plot.plot_grasp(contacts, **common)),
            ("modes", lambda: plot.plot_modes(contacts, characteristic_length=characteristic_length(problem),
                                              **common))]


def _report_figures(kit: _FigureKit, report, problem) -> list[tuple[str, Callable[[], Any]]]:
    """The grasp and modes of an analysis report (it carries contacts, load, L_c and eigen-decomposition)."""
    if getattr(report, "contacts", None):
        plot = kit.plot
        return [("grasp", lambda: plot.plot_grasp(report, shape=problem.shape, units=kit.units)),
                ("modes", lambda: plot.plot_modes(report, shape=problem.shape, units=kit.units))]
    return _problem_figures(kit, problem)


def _contact_rows(result) -> list[list[str]]:
    rows = []
    for v in result.finger_values():
        t = v["location"]
        rows.append([str(v["finger"]), v["mode"], "-" if t is None else f"{_g(t, 6)} {v['location_unit']}",
                     f"({_g(v['position'][0] * 1e3)}, {_g(v['position'][1] * 1e3)})", _g(v["angle"]),
                     _g(v["stiffness_angle"]), _g(v["stiffness"][0]), _g(v["stiffness"][1]), _g(v["force"][0]),
                     _g(v["force"][1]), _g(v["sliding_margin"])])
    return rows


_CONTACT_HEADERS = ["fingers[i]", "mode", "location t", "position (mm)", "theta (rad)", "phi (rad)", "s_x (N/m)",
                    "s_y (N/m)", "f_x (N)", "f_y (N)", "s'22 (N/m)"]


def _result_quality(result) -> Any:
    """Wrench-space quality (:func:`graspopt.quality.grasp_quality`) of the result's contacts, or None."""
    if not result.contacts or not math.isfinite(result.characteristic_length):
        return None
    from .quality import grasp_quality

    try:
        return grasp_quality(result.contacts, [f.friction for f in result.problem.fingers],
                             characteristic_length=result.characteristic_length)
    except (ValueError, ArithmeticError):
        return None


def _quality_line(quality: Any) -> str:
    if quality is None:
        return "wrench-space quality: not computed"
    closure = "force closure" if quality.force_closure else "NOT in force closure"
    return (f"wrench-space quality: {closure}; Q1 = {_g(quality.epsilon_l1)}, Q-infinity = "
            f"{_g(quality.epsilon_linf)} (dimensionless, docs/quality.md)")


def _solve_text(result, *, markdown: bool = False, quality: Any = None, certificate: Any = None) -> str:
    ms = result.multistart
    if not result.success:
        verdict = " (NOT successful); " + ("stable" if result.stable else "not stable")
    elif result.stable:
        verdict = " (success); stable"
    else:
        verdict = (", NOT STABLE: the NLP converged but its optimum is not a stable grasp (equilibrium, s'22 > 0 and "
                   "H positive definite by the scale-free rule, docs/analysis.md)")
    lines = [f"status: {result.status}{verdict}",
             f"seed {result.seed}, multistart {ms.n_starts}: {ms.summary_line()}",
             f"min eigenvalue of D H D: {_g(result.min_eigenvalue, 6)} N/m"]
    eig = ", ".join(_g(v, 6) for v in result.eigenvalues)
    lc = result.characteristic_length
    lines.append(f"eigenvalues: {eig} N/m" + (f" (L_c = {_g(lc * 1e3)} mm)" if lc else ""))
    lines.append(f"equilibrium residual max|G|: {_g(result.equilibrium_residual, 3)} N")
    lines.append(_quality_line(quality))
    if certificate is not None:
        lines.append(_certificate_line(certificate))
    if "total" in result.timings:
        lines.append(f"time: {_g(result.timings['total'], 3)} s")
    if result.diagnosis:
        lines.append(f"diagnosis: {result.diagnosis}")
    if getattr(result, "robust", None) is not None:
        lines.append(result.robust.to_text())
    if markdown:
        lines = [f"- {line}" for line in lines]
    lines.append("")
    if result.contacts:
        lines.append(_table(_CONTACT_HEADERS, _contact_rows(result), markdown=markdown))
        lines.append("")
    active = result.active_multipliers()
    if active:
        lines.append("active constraints and bounds (multipliers in scaled NLP units, docs/optimizer.md):")
        lines.append("")
        lines.append(_table(["constraint", "multiplier"], [[k, _g(v)] for k, v in active.items()],
                            markdown=markdown))
    else:
        lines.append("active constraints: none")
    return "\n".join(lines)


def _report_md(title: str, pf: ProblemFile, body: str, files: Sequence[Path], metadata: dict[str, Any]) -> str:
    p = pf.problem
    lines = [f"# {title}: {p.name}", ""]
    if p.description:
        lines += [p.description, ""]
    lines += [f"Problem file: `{pf.source}`  ", f"Written: {metadata['timestamp']} by graspopt "
              f"{metadata['versions'].get('graspopt')}", "", "## Result", "", body, ""]
    figures = [f for f in files if f.suffix in (".png", ".svg")]
    if figures:
        lines += ["## Figures", ""] + [f"![{f.stem}]({f.name})" for f in figures] + [""]
    lines += ["## Files", ""] + [f"- `{f.name}`" for f in files] + [""]
    return "\n".join(lines)


def result_document(result, *, metadata: dict[str, Any], quality: Any = None,
                    study: dict[str, Any] | None = None) -> dict[str, Any]:
    """What result.json holds: ``result.to_dict()`` (schema version, units, per-finger values, active constraints
    with multipliers), the graspopt version, seed and multistart, the wrench-space quality and the run metadata.
    :meth:`graspopt.result.SolveResult.from_dict` reads it back."""
    from .version import __version__

    return {**result.to_dict(), "units": UNITS, "graspopt_version": __version__,
            "multistart_starts": result.multistart.n_starts,
            "quality": None if quality is None else quality.to_dict(), "metadata": metadata, "study": study}


def certificate_document(certificate, *, metadata: dict[str, Any] | None = None) -> dict[str, Any]:
    """What certificate.json holds: the SDP optimum t* (N/m) at the fixed locations and stiffness angles, its
    stiffnesses and forces, the NLP value it is compared with and the relative gap (keys as in result.json)."""
    return {"schema_version": SCHEMA_VERSION, "units": UNITS, "status": str(certificate.status),
            "success": bool(certificate.success), "min_eigenvalue": certificate.min_eigenvalue,
            "nlp_value": certificate.nlp_value, "gap": certificate.gap,
            "locations": list(certificate.locations),
            "stiffness_angle": [wrap_angle(a) for a in certificate.stiffness_angles],
            "stiffness": [list(s) for s in certificate.stiffness], "force": [list(f) for f in certificate.forces],
            "solver_status": certificate.solver_status, "solve_time": certificate.solve_time,
            "message": certificate.message, "metadata": metadata}


def _certificate_line(certificate) -> str:
    gap = "no NLP value to compare" if certificate.gap is None else f"gap (t* - NLP) / t* = {_g(certificate.gap, 3)}"
    return (f"SDP certificate at the fixed locations and stiffness angles: {certificate.status}, t* = "
            f"{_g(certificate.min_eigenvalue, 6)} N/m; {gap}")


def _report_text(report) -> str:
    for name in ("to_text", "summary"):
        func = getattr(report, name, None)
        if callable(func):
            return str(func())
    return str(report)


def _report_dict(report) -> Any:
    to_dict = getattr(report, "to_dict", None)
    return to_dict() if callable(to_dict) else {"text": _report_text(report)}


def _analysis_figures(kit: _FigureKit, mod, report, problem) -> list[tuple[str, Callable[[], Any]]]:
    """The grasp and its modes, the change of lambda_min per typical parameter change, and the error budget."""
    figures = _report_figures(kit, report, problem)
    if getattr(report, "sensitivities", None) is not None:
        figures.append(("sensitivities", lambda: kit.plot.plot_sensitivities(report, top=20)))
    budget = getattr(report, "error_budget", None)
    if budget is not None:
        figures.append(("error_budget", lambda: kit.plot.plot_error_budget(budget)))
    return figures


def _comparison_figures(kit: _FigureKit, mod, report, problem) -> list[tuple[str, Callable[[], Any]]]:
    return [("designs", lambda: kit.plot.plot_comparison(report, units=kit.units))]


