"""The error budget of a grasp (paper Section III): how much lambda_min of ``D H D`` (N/m) the tolerances of the
grasp parameters can cost, to first order (sensitivity x tolerance, worst case and RSS) and by Monte Carlo over the
tolerance box. Part of :mod:`graspopt.analysis`, which re-exports :func:`error_budget`, :class:`ErrorBudget` and
:class:`BudgetItem`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from .batch_eval import evaluate_grasps
from .model import Contact, GraspInputError, Load
from .sensitivity import (
    LOAD_PARAMETERS,
    PARAMETERS,
    GraspSensitivity,
    _num,
    deviated_frame_terms,
    grasp_sensitivities,
)

#: Default tolerances of :func:`error_budget`: a float is absolute (in the parameter's unit), a string "p%" is
#: relative to the nominal value. Locations +-1 mm, stiffness +-10 %, curvature +-20 %, force +-0.5 N,
#: stiffness angle +-2 deg. Frame deviations and the load are not toleranced by default.
DEFAULT_TOLERANCES: Mapping[str, float | str] = MappingProxyType({
    "location_object": 1e-3,
    "location_finger": 1e-3,
    "stiffness_x": "10%",
    "stiffness_y": "10%",
    "object_curvature": "20%",
    "finger_curvature": "20%",
    "force_x": 0.5,
    "force_y": 0.5,
    "stiffness_angle": math.radians(2.0),
})


def _fmt(value: float, unit: str = "", digits: int = 4) -> str:
    if value is None or not math.isfinite(value):
        text = "nan" if value is None or math.isnan(value) else ("inf" if value > 0 else "-inf")
    else:
        text = f"{value:.{digits}g}"
    return f"{text} {unit}".rstrip()


def _vec(values, units) -> str:
    return "(" + ", ".join(_fmt(float(v), u) for v, u in zip(values, units, strict=True)) + ")"


_G_UNITS = ("N", "N", "N m")
_H_UNITS = (("N/m", "N/m", "N/rad"), ("N/m", "N/m", "N/rad"), ("N/rad", "N/rad", "N m/rad"))


# ------------------------------------------------------------------------------------------------ error budget


@dataclass(frozen=True)
class BudgetItem:
    """One parameter's share of the error budget.

    Attributes:
        label: ``fingers[k].<name>`` or ``load.<name>``. finger: index (None for the load). parameter: name.
        unit: the parameter's unit. value: nominal value. tolerance: absolute half-width (parameter unit).
        derivative: d lambda_min / dp (N/m per unit; NaN when lambda_min is repeated).
        gain: |first-order change of lambda_min| per unit (= |derivative| for a simple lambda_min).
        contribution: gain * tolerance (N/m). share: contribution / total first-order loss.
    """

    label: str
    finger: int | None
    parameter: str
    unit: str
    value: float
    tolerance: float
    derivative: float
    gain: float
    contribution: float
    share: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (the contribution in N/m)."""
        return {"label": self.label, "finger": self.finger, "parameter": self.parameter, "unit": self.unit,
                "value": _num(self.value), "tolerance": _num(self.tolerance), "derivative": _num(self.derivative),
                "gain": _num(self.gain), "contribution": _num(self.contribution),
                "share": _num(self.share)}


@dataclass(frozen=True)
class ErrorBudget:
    """First-order worst-case loss of the stability margin and its Monte Carlo check.

    Attributes:
        min_eigenvalue: nominal lambda_min of D H D (N/m). characteristic_length: L_c (m).
        repeated: True if lambda_min is a repeated eigenvalue (then the first-order loss is an upper bound from
            the cluster-projected derivatives, and the linear predictions below are not defined).
        items: the toleranced parameters, sorted by decreasing contribution.
        worst_case_loss: ``sum_j gain_j tol_j`` (N/m), first-order worst case over the tolerance box.
        worst_case_min_eigenvalue: min_eigenvalue - worst_case_loss (N/m).
        predicted_std: first-order standard deviation of lambda_min under independent uniform errors,
            ``sqrt(sum_j (d lambda/dp_j tol_j)^2 / 3)`` (N/m; NaN if repeated).
        worst_case_G_change: ``sum_j |dG/dp_j| tol_j`` (N, N, N m), first-order bound on the equilibrium error.
        n_samples, seed: the Monte Carlo run. n_invalid: samples in which some contact became invalid
            (K <= 0, f_x >= 0, s <= 0, a sliding finger with s'22 <= 0); they are excluded from the statistics.
        mc_loss_max, mc_loss_mean, mc_loss_std: statistics of ``lambda_min - lambda_min(sample)`` (N/m).
        mc_loss_quantiles: {"5%", "50%", "95%"} of the loss (N/m).
        mc_min_eigenvalue: smallest lambda_min over the samples (N/m).
        mc_fraction_unstable: fraction of valid samples with lambda_min <= 0.
        mc_linearization_error: max over samples of |exact change - first-order change| (N/m; NaN if repeated).
        tolerances: the tolerance specification used (name or label -> float or "p%"), and scale.
    """

    min_eigenvalue: float
    characteristic_length: float
    repeated: bool
    items: tuple[BudgetItem, ...]
    worst_case_loss: float
    worst_case_min_eigenvalue: float
    predicted_std: float
    worst_case_G_change: np.ndarray
    n_samples: int
    seed: int
    n_invalid: int
    mc_loss_max: float
    mc_loss_mean: float
    mc_loss_std: float
    mc_loss_quantiles: dict[str, float]
    mc_min_eigenvalue: float
    mc_fraction_unstable: float
    mc_linearization_error: float
    tolerances: dict[str, Any] = field(default_factory=dict)
    scale: float = 1.0

    @property
    def dominant(self) -> tuple[str, ...]:
        """Labels of the largest contributions that together make up at least 80 % of the first-order loss."""
        out, total = [], 0.0
        for item in self.items:
            if item.contribution <= 0 or total >= 0.8:
                break
            out.append(item.label)
            total += item.share
        return tuple(out)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (keys spelled as in result.json; N/m unless stated)."""
        return {
            "min_eigenvalue": _num(self.min_eigenvalue),
            "characteristic_length": self.characteristic_length,
            "repeated_min_eigenvalue": self.repeated,
            "worst_case_loss": _num(self.worst_case_loss),
            "worst_case_min_eigenvalue": _num(self.worst_case_min_eigenvalue),
            "predicted_std": _num(self.predicted_std),
            "worst_case_G_change": _num(self.worst_case_G_change),
            "dominant": list(self.dominant),
            "items": [item.to_dict() for item in self.items],
            "monte_carlo": {
                "n_samples": self.n_samples,
                "seed": self.seed,
                "n_invalid": self.n_invalid,
                "loss_max": _num(self.mc_loss_max),
                "loss_mean": _num(self.mc_loss_mean),
                "loss_std": _num(self.mc_loss_std),
                "loss_quantiles": {k: _num(v) for k, v in self.mc_loss_quantiles.items()},
                "min_eigenvalue": _num(self.mc_min_eigenvalue),
                "fraction_unstable": _num(self.mc_fraction_unstable),
                "linearization_error": _num(self.mc_linearization_error),
            },
            "tolerances": {k: (v if isinstance(v, str) else float(v)) for k, v in self.tolerances.items()},
            "scale": self.scale,
        }

    def to_text(self, top: int = 8) -> str:
        """The budget as text: the worst-case loss and the ``top`` largest contributions (N/m)."""
        lines = [
            f"Error budget (first order, tolerances x {self.scale:g}): worst-case loss of lambda_min = "
            f"{_fmt(self.worst_case_loss, 'N/m')} (lambda_min {_fmt(self.min_eigenvalue, 'N/m')} -> "
            f"{_fmt(self.worst_case_min_eigenvalue, 'N/m')})"
            + ("; lambda_min is repeated: the loss is an upper bound" if self.repeated else ""),
            f"  predicted std {_fmt(self.predicted_std, 'N/m')}; worst-case equilibrium error "
            f"{_vec(self.worst_case_G_change, _G_UNITS)}",
            "  largest contributions (parameter: tolerance x |d lambda_min/dp| = contribution):",
        ]
        for item in self.items[:top]:
            lines.append(f"    {item.label}: +-{_fmt(item.tolerance, item.unit)} x "
                         f"{_fmt(item.gain, 'N/m per ' + item.unit)} = {_fmt(item.contribution, 'N/m')} "
                         f"({_fmt(100 * item.share, '%', 3)})")
        valid = self.n_samples - self.n_invalid
        q = self.mc_loss_quantiles
        lines.append(
            f"  Monte Carlo ({self.n_samples} uniform samples, seed {self.seed}, {self.n_invalid} invalid): loss "
            f"max {_fmt(self.mc_loss_max, 'N/m')}, mean {_fmt(self.mc_loss_mean, 'N/m')}, std "
            f"{_fmt(self.mc_loss_std, 'N/m')}, 5/50/95 % {_fmt(q.get('5%', math.nan), 'N/m')} / "
            f"{_fmt(q.get('50%', math.nan), 'N/m')} / {_fmt(q.get('95%', math.nan), 'N/m')}; "
            f"min lambda_min {_fmt(self.mc_min_eigenvalue, 'N/m')}; unstable in "
            f"{_fmt(100 * self.mc_fraction_unstable, '%', 3)} of {valid} valid samples"
        )
        return "\n".join(lines)


_OLD_LABEL = re.compile(r"^finger\[(\d+)\]\.")


def _resolve_tolerances(sens: GraspSensitivity, tolerances: Mapping[str, Any], scale: float) -> np.ndarray:
    # row labels are key paths, fingers[k].<name>; the older spelling finger[k].<name> is read as the same row
    tolerances = {_OLD_LABEL.sub(r"fingers[\1].", k) if isinstance(k, str) else k: v for k, v in tolerances.items()}
    known = set(PARAMETERS) | set(LOAD_PARAMETERS) | set(sens.labels)
    for key in tolerances:
        if key not in known:
            raise GraspInputError("tolerances", key, "unknown parameter name or row label; expected one of "
                                  f"{PARAMETERS + LOAD_PARAMETERS} or a label such as 'fingers[0].force_x'")
    tol = np.zeros(len(sens.labels))
    for i, (label, name) in enumerate(zip(sens.labels, sens.names, strict=True)):
        spec = tolerances.get(label, tolerances.get(name))
        if spec is None:
            continue
        key = label if label in tolerances else name
        if isinstance(spec, str):
            text = spec.strip()
            if not text.endswith("%"):
                raise GraspInputError(f"tolerances[{key!r}]", spec,
                                      "a string tolerance must be a percentage, e.g. '10%'")
            try:
                rel = float(text[:-1]) / 100.0
            except ValueError:
                raise GraspInputError(f"tolerances[{key!r}]", spec, "not a percentage") from None
            value = rel * abs(sens.values[i])
        elif isinstance(spec, (int, float)) and not isinstance(spec, bool):
            value = float(spec)
        else:
            raise GraspInputError(f"tolerances[{key!r}]", spec, "expected a number (absolute) or 'p%' (relative)")
        if not (math.isfinite(value) and value >= 0):
            raise GraspInputError(f"tolerances[{key!r}]", spec, "must be finite and >= 0")
        tol[i] = value * scale
    return tol


def _sample_min_eigenvalues(contacts: Sequence[Contact], load: Load, sens: GraspSensitivity, deltas: np.ndarray):
    """Exact lambda_min(D H D) for parameter deviations ``deltas`` (S, P) (rows of ``sens``)."""
    S = deltas.shape[0]
    n = len(contacts)
    if n == 0:
        raise GraspInputError("contacts", contacts, "a grasp needs at least one contact")
    cols = {name: np.zeros((S, n)) for name in PARAMETERS}
    load_cols = {name: np.zeros(S) for name in LOAD_PARAMETERS}
    for k, c in enumerate(contacts):
        nominal = dict(zip(PARAMETERS, [c.object_curvature, c.finger_curvature, *c.stiffness, c.stiffness_angle,
                                        *c.force, 0.0, 0.0, 0.0, 0.0, 0.0], strict=True))
        for name, value in nominal.items():
            cols[name][:, k] = value
    for i, (k, name) in enumerate(zip(sens.fingers, sens.names, strict=True)):
        if k >= 0:
            cols[name][:, k] += deltas[:, i]
        else:
            load_cols[name] += deltas[:, i]
    base = {name: v for name, v in zip(LOAD_PARAMETERS, [*load.force, *load.point, load.moment], strict=True)}
    for name in LOAD_PARAMETERS:
        load_cols[name] += base[name]
    px0 = np.array([c.position[0] for c in contacts])
    py0 = np.array([c.position[1] for c in contacts])
    th0 = np.array([c.angle for c in contacts])
    px, py, th = deviated_frame_terms(px0[None, :], py0[None, :], th0[None, :], cols["object_curvature"],
                                      cols["finger_curvature"], cols["frame_x"], cols["frame_y"],
                                      cols["frame_angle"], cols["location_object"], cols["location_finger"])
    sliding = np.array([c.mode == "sliding" for c in contacts])[None, :]
    result = evaluate_grasps(
        position=np.stack([px, py], axis=-1), angle=th, object_curvature=cols["object_curvature"],
        finger_curvature=cols["finger_curvature"],
        stiffness=np.stack([cols["stiffness_x"], cols["stiffness_y"]], axis=-1),
        force=np.stack([cols["force_x"], np.where(sliding, 0.0, cols["force_y"])], axis=-1),
        stiffness_angle=cols["stiffness_angle"], sliding=np.broadcast_to(sliding, (S, n)),
        load_force=np.stack([load_cols["load_force_x"], load_cols["load_force_y"]], axis=-1),
        load_point=np.stack([load_cols["load_point_x"], load_cols["load_point_y"]], axis=-1),
        load_moment=load_cols["load_moment"], characteristic_length=sens.characteristic_length,
    )
    return result.min_eigenvalue, result.valid


def error_budget(contacts: Sequence[Contact], load: Load | None = None, *,
                 tolerances: Mapping[str, float | str] | None = None, scale: float = 1.0, n_samples: int = 2000,
                 seed: int = 0, characteristic_length: float | None = None,
                 sensitivities: GraspSensitivity | None = None) -> ErrorBudget:
    """First-order worst-case loss of the stability margin lambda_min(D H D), with a Monte Carlo check.

    Args:
        contacts, load: the grasp.
        tolerances: half-widths per parameter: keys are parameter names (applied to every finger, see
            :data:`graspopt.sensitivity.PARAMETERS` and ``LOAD_PARAMETERS``) or row labels
            (``"fingers[1].force_x"``, ``"load.force_y"``) which override the name; values are absolute (float, in
            the parameter's unit) or relative ("10%" of the nominal value). Default :data:`DEFAULT_TOLERANCES`.
            Parameters not named are held exactly.
        scale: multiplies every tolerance (for studies of small tolerances).
        n_samples: Monte Carlo samples (uniform, independent, within the tolerances); 0 skips the run.
        seed: seed of ``numpy.random.default_rng``.
        characteristic_length: L_c (m); default the RMS contact distance.
        sensitivities: precomputed :func:`graspopt.sensitivity.grasp_sensitivities` of the same grasp and L_c.

    Returns:
        :class:`ErrorBudget`.
    """
    contacts = list(contacts)
    if not contacts:
        raise GraspInputError("contacts", contacts, "a grasp needs at least one contact")
    load = Load() if load is None else load
    if isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 0:
        raise GraspInputError("n_samples", n_samples, "expected an integer >= 0")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise GraspInputError("seed", seed, "expected an integer")
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (math.isfinite(scale) and scale >= 0):
        raise GraspInputError("scale", scale, "expected a finite number >= 0")
    tolerances = dict(DEFAULT_TOLERANCES if tolerances is None else tolerances)
    sens = grasp_sensitivities(contacts, load, characteristic_length=characteristic_length) \
        if sensitivities is None else sensitivities
    tol = _resolve_tolerances(sens, tolerances, float(scale))
    lam = float(sens.eigenvalues[0])
    repeated = sens.min_eigenvalue_repeated
    deriv = sens.d_eigenvalues[:, 0]
    contrib = sens.min_eigenvalue_gain * tol
    total = float(contrib.sum())
    order = np.argsort(-contrib, kind="stable")
    items = tuple(
        BudgetItem(label=sens.labels[i], finger=sens.fingers[i] if sens.fingers[i] >= 0 else None,
                   parameter=sens.names[i], unit=sens.units[i], value=float(sens.values[i]),
                   tolerance=float(tol[i]), derivative=float(deriv[i]), gain=float(sens.min_eigenvalue_gain[i]),
                   contribution=float(contrib[i]), share=float(contrib[i] / total) if total > 0 else 0.0)
        for i in order if tol[i] > 0
    )
    predicted_std = math.nan if repeated else float(math.sqrt(np.sum((deriv * tol) ** 2) / 3.0))
    dG_change = np.abs(sens.dG).T @ tol

    stats: dict[str, Any] = dict(n_invalid=0, mc_loss_max=math.nan, mc_loss_mean=math.nan, mc_loss_std=math.nan,
                                 mc_loss_quantiles={}, mc_min_eigenvalue=math.nan, mc_fraction_unstable=math.nan,
                                 mc_linearization_error=math.nan)
    if n_samples > 0:
        rng = np.random.default_rng(seed)
        deltas = rng.uniform(-1.0, 1.0, size=(n_samples, len(tol))) * tol
        lam_s, valid = _sample_min_eigenvalues(contacts, load, sens, deltas)
        stats["n_invalid"] = int(np.count_nonzero(~valid))
        if np.any(valid):
            loss = lam - lam_s[valid]
            stats.update(
                mc_loss_max=float(loss.max()), mc_loss_mean=float(loss.mean()), mc_loss_std=float(loss.std()),
                mc_loss_quantiles={k: float(np.quantile(loss, p)) for k, p in
                                   (("5%", 0.05), ("50%", 0.5), ("95%", 0.95))},
                mc_min_eigenvalue=float(lam_s[valid].min()),
                mc_fraction_unstable=float(np.mean(lam_s[valid] <= 0)),
            )
            if not repeated:
                linear = deltas[valid] @ np.nan_to_num(deriv)
                stats["mc_linearization_error"] = float(np.max(np.abs((lam_s[valid] - lam) - linear)))
    return ErrorBudget(
        min_eigenvalue=lam, characteristic_length=sens.characteristic_length, repeated=repeated, items=items,
        worst_case_loss=total, worst_case_min_eigenvalue=lam - total, predicted_std=predicted_std,
        worst_case_G_change=dG_change, n_samples=n_samples, seed=seed, tolerances=tolerances, scale=float(scale),
        **stats,
    )


