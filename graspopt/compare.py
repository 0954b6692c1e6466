"""Rolling against sliding designs (paper Section III.A, eqs. (23)-(29)).

:func:`compare` optimizes one problem three times — every finger rolling, every finger sliding, and with the
modes the problem gives — and evaluates each optimum under the other contact model where that is meaningful:
a design whose tangential forces are all zero can be held by rolling or by sliding fingers, and
``H^fr - H^fs = sum_k X_k X_k^T / s'22_k`` (24), (28) is positive semi-definite, so rolling never loses
stability against sliding. The all-sliding design is the "stable even if friction is lost" design; its
rolling margin is reported as a bonus.

All eigenvalues are those of the scaled stiffness ``D H D``, ``D = diag(1, 1, 1/L_c)`` (N/m).
"""

from __future__ import annotations

import html
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .conventions import scaled_stiffness, scaling_matrix
from .eigen import symmetric_eigen
from .mechanics import friction_direction, grasp_gradient_hessian, sliding_margin
from .model import SLIDING_FY_TOLERANCE, Contact, GraspInputError
from .problem import Problem, characteristic_length
from .results_io import SCHEMA_VERSION, UNITS, html_table, json_ready

__all__ = ["ModelEvaluation", "DesignComparison", "Comparison", "compare", "evaluate_design_modes",
           "friction_loss", "RobustComparison", "compare_robust"]

#: The three designs of a comparison, in report order.
DESIGNS = ("rolling", "sliding", "as_given")

_RANK_RTOL = 1e-9


def _scaled(H: np.ndarray, L_c: float) -> np.ndarray:
    return scaled_stiffness(H, L_c)


@dataclass(frozen=True, eq=False)
class ModelEvaluation:
    """One design evaluated under one contact model (all fingers "rolling" or all "sliding").

    Attributes:
        model: "rolling" or "sliding".
        meaningful: False when the design cannot be held this way (sliding needs f_y = 0 at every finger,
            eq. (19)); the numbers are then NaN and ``reason`` says why.
        reason: why the evaluation is not meaningful, or "".
        eigenvalues: ascending eigenvalues of D H D (N/m). eigenvectors: columns, scaled coordinates.
        min_eigenvalue: the stability margin (N/m).
        sliding_margins: s'22 of every finger (N/m), eq. (20); a sliding evaluation is feasible only where all
            are > 0.
        feasible: the model's own conditions hold (sliding: every s'22 > 0).
    """

    model: str
    meaningful: bool
    reason: str
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    min_eigenvalue: float
    sliding_margins: tuple[float, ...]
    feasible: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (eigenvalues and margins in N/m)."""
        return {
            "model": self.model, "meaningful": self.meaningful, "reason": self.reason,
            "eigenvalues": _json(self.eigenvalues), "eigenvectors": _json(self.eigenvectors),
            "min_eigenvalue": _json(self.min_eigenvalue), "sliding_margins": _json(self.sliding_margins),
            "feasible": self.feasible,
        }


@dataclass(frozen=True, eq=False)
class FrictionLoss:
    """What losing friction costs a design with f_y = 0 everywhere: ``H^fd = H^fr - H^fs`` (24), (28).

    Attributes:
        H_fd: D H^fd D (N/m), the scaled difference, positive semi-definite.
        rank: its numerical rank (at most the number of fingers, at most 3).
        null_space: columns spanning the displacement directions (scaled coordinates) whose stiffness does not
            depend on friction ((26)-(27)).
        lossy_directions: columns: eigenvectors of D H^fd D with non-zero eigenvalue, largest loss first.
        losses: the matching eigenvalues (N/m): stiffness lost along each lossy direction.
        unstable_without_friction: eigenvectors of the sliding D H^fs D with eigenvalue <= 0 while the
            rolling design is stable: directions that lose stability when friction is lost.
        directions: per finger, X_k of eq. (25) (N/m, N/m, N) and the scaled D X_k.
    """

    H_fd: np.ndarray
    rank: int
    null_space: np.ndarray
    lossy_directions: np.ndarray
    losses: np.ndarray
    unstable_without_friction: np.ndarray
    directions: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (N/m; directions in scaled coordinates)."""
        return {name: _json(getattr(self, name)) for name in self.__dataclass_fields__}


@dataclass(frozen=True, eq=False)
class DesignComparison:
    """One optimized design and its evaluation under both contact models.

    Attributes:
        design: "rolling", "sliding" or "as_given" (the modes the optimization used).
        modes: the modes of the fingers during the optimization.
        result: the :class:`graspopt.result.SolveResult` of the optimization.
        evaluations: {"rolling": ModelEvaluation, "sliding": ModelEvaluation} of the optimum.
        friction_loss: :class:`FrictionLoss` when both evaluations are meaningful, else None.
        active_sliding_margins: fingers (indices) whose constraint s'22 >= margin (20) is active at the
            optimum (within 1e-6 relative), for the fingers that slid in the optimization.
    """

    design: str
    modes: tuple[str, ...]
    result: Any
    evaluations: dict[str, ModelEvaluation]
    friction_loss: FrictionLoss | None
    active_sliding_margins: tuple[int, ...]

    @property
    def status(self) -> str:
        """The optimization's status."""
        return self.result.status

    @property
    def min_eigenvalue(self) -> float:
        """The optimum's lambda_min(D H D) (N/m)."""
        return float(self.result.min_eigenvalue)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values, the optimization's result included."""
        return {
            "design": self.design, "modes": list(self.modes), "status": self.status,
            "success": bool(self.result.success), "min_eigenvalue": _json(self.min_eigenvalue),
            "diagnosis": getattr(self.result, "diagnosis", ""),
            "evaluations": {k: v.to_dict() for k, v in self.evaluations.items()},
            "friction_loss": None if self.friction_loss is None else self.friction_loss.to_dict(),
            "active_sliding_margins": list(self.active_sliding_margins),
            "result": self.result.to_dict(),
        }


@dataclass(frozen=True, eq=False)
class Comparison:
    """Result of :func:`compare`: the designs side by side.

    Attributes:
        problem: the problem compared.
        designs: {"rolling": ..., "sliding": ..., "as_given": ...} :class:`DesignComparison`.
        characteristic_length: L_c (m) of the scaling.
    """

    problem: Problem
    designs: dict[str, DesignComparison]
    characteristic_length: float
    notes: tuple[str, ...] = field(default=())

    def __repr__(self) -> str:
        cells = ", ".join(f"{name}={d.min_eigenvalue:.6g}" for name, d in self.designs.items())
        return f"Comparison({self.problem.name!r}, min_eigenvalue N/m: {cells})"

    def _repr_html_(self) -> str:
        """A compact table for Jupyter: one row per design, its value and its evaluation under both models."""
        rows = []
        for name, d in self.designs.items():
            ev = [d.evaluations[m] for m in ("rolling", "sliding")]
            rows.append([name, str(d.status), f"{d.min_eigenvalue:.6g}",
                         *(f"{e.min_eigenvalue:.6g}" if e.meaningful else "n/a" for e in ev)])
        return (f"<p><b>Comparison</b> {html.escape(self.problem.name)} (eigenvalues of D H D in N/m, L_c = "
                f"{self.characteristic_length * 1e3:.4g} mm)</p>"
                + html_table(["design", "status", "lambda_min", "as rolling", "as sliding"], rows))

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible dict, keys spelled as in result.json (units in the ``units`` block)."""
        from .result import problem_to_dict

        return {
            "schema_version": SCHEMA_VERSION,
            "units": UNITS,
            "problem": problem_to_dict(self.problem),
            "characteristic_length": self.characteristic_length,
            "designs": {k: v.to_dict() for k, v in self.designs.items()},
            "notes": list(self.notes),
        }

    def to_text(self) -> str:
        """A side-by-side table (N/m) with the friction-loss findings."""
        lines = [f"Rolling vs sliding: {self.problem.name}   (eigenvalues of D H D, L_c = "
                 f"{self.characteristic_length * 1e3:.2f} mm)", ""]
        header = f"{'design':<10} {'status':<16} {'lambda_min':>14} {'as rolling':>14} {'as sliding':>14}"
        lines += [header, "-" * len(header)]
        for name, d in self.designs.items():
            ev = {m: d.evaluations[m] for m in ("rolling", "sliding")}
            cells = [f"{e.min_eigenvalue:14.4f}" if e.meaningful else f"{'n/a':>14}" for e in ev.values()]
            lines.append(f"{name:<10} {d.status:<16} {d.min_eigenvalue:14.4f} {cells[0]} {cells[1]}   N/m")
        lines.append("")
        for name, d in self.designs.items():
            if not d.result.success:
                lines.append(f"{name}: {d.status}. {getattr(d.result, 'diagnosis', '')}".rstrip())
                continue
            if d.active_sliding_margins:
                lines.append(f"{name}: sliding margin (20) active at finger(s) "
                             f"{', '.join(str(k) for k in d.active_sliding_margins)}")
            loss = d.friction_loss
            if loss is None:
                reason = d.evaluations["sliding"].reason
                lines.append(f"{name}: cannot be evaluated as sliding ({reason})")
                continue
            lines.append(f"{name}: H^fd rank {loss.rank}; largest loss {loss.losses[0]:.4f} N/m along "
                         f"{_vec(loss.lossy_directions[:, 0])}" if loss.rank else f"{name}: H^fd = 0")
            if loss.unstable_without_friction.shape[1]:
                dirs = "; ".join(_vec(v) for v in loss.unstable_without_friction.T)
                lines.append(f"{name}: loses stability without friction along {dirs}")
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


def _vec(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:+.3f}" for x in v) + ")"


def _json(value: Any) -> Any:
    """numpy values as strict JSON (NaN -> None), the convention of :func:`graspopt.results_io.json_ready`."""
    return json_ready(np.asarray(value, dtype=float))


def _evaluate(contacts: list[Contact], load, L_c: float, model: str) -> ModelEvaluation:
    margins = tuple(sliding_margin(c) for c in contacts)
    nan = np.full(3, np.nan)
    if model == "sliding":
        bad = [k for k, c in enumerate(contacts)
               if abs(c.force[1]) > SLIDING_FY_TOLERANCE * max(1.0, abs(c.force[0]))]
        if bad:
            reason = (f"f_y != 0 at finger(s) {', '.join(map(str, bad))}: a sliding contact cannot hold a "
                      "tangential force (eq. (19))")
            return ModelEvaluation(model, False, reason, nan, np.full((3, 3), np.nan), np.nan, margins, False)
    switched = [c.replace(mode=model, force=(c.force[0], 0.0) if model == "sliding" else c.force)
                for c in contacts]
    _, H = grasp_gradient_hessian(switched, load)
    w, v = symmetric_eigen(_scaled(H, L_c))
    feasible = model == "rolling" or all(m > 0 for m in margins)
    return ModelEvaluation(model, True, "", w, v, float(w[0]), margins, feasible)


def friction_loss(contacts: list[Contact], load, L_c: float,
                  evaluations: dict[str, ModelEvaluation] | None = None) -> FrictionLoss:
    """``H^fd = sum_k X_k X_k^T / s'22_k`` (28) of a design with f_y = 0, its rank and directions.

    ``evaluations`` (from :func:`evaluate_design_modes`) saves re-evaluating the design under both models.
    """
    D = scaling_matrix(L_c)
    X = np.column_stack([friction_direction(c) for c in contacts])
    margins = np.array([sliding_margin(c) for c in contacts])
    H_fd = D @ (X / margins) @ X.T @ D
    w, v = np.linalg.eigh(H_fd)
    order = np.argsort(w)[::-1]
    w, v = w[order], v[:, order]
    scale = max(abs(w[0]), 1e-300)
    nonzero = np.abs(w) > _RANK_RTOL * scale
    if evaluations is None:
        evaluations = {m: _evaluate(contacts, load, L_c, m) for m in ("rolling", "sliding")}
    rolling, sliding = evaluations["rolling"], evaluations["sliding"]
    unstable = (sliding.eigenvectors[:, sliding.eigenvalues <= 0] if rolling.min_eigenvalue > 0
                else np.zeros((3, 0)))
    return FrictionLoss(H_fd=H_fd, rank=int(nonzero.sum()), null_space=v[:, ~nonzero],
                        lossy_directions=v[:, nonzero], losses=w[nonzero],
                        unstable_without_friction=unstable, directions=(D @ X).T)


def evaluate_design_modes(contacts, load, L_c: float) -> tuple[dict[str, ModelEvaluation], FrictionLoss | None]:
    """Evaluate a design (its contacts) as all-rolling and as all-sliding, plus the friction loss."""
    contacts = list(contacts)
    evaluations = {m: _evaluate(contacts, load, L_c, m) for m in ("rolling", "sliding")}
    loss = friction_loss(contacts, load, L_c, evaluations) if evaluations["sliding"].meaningful else None
    return evaluations, loss


def _active_margins(result, problem: Problem) -> tuple[int, ...]:
    bound = problem.constraints.sliding_margin
    active = []
    for k, (finger, margin) in enumerate(zip(problem.fingers, result.sliding_margins, strict=False)):
        if finger.mode == "sliding" and np.isfinite(margin) and margin - bound <= 1e-6 * max(1.0, abs(bound)):
            active.append(k)
    return tuple(active)


def compare(problem: Problem, *, multistart: int | None = None, seed: int | None = None) -> Comparison:
    """Optimize ``problem`` all-rolling, all-sliding and as given; evaluate each optimum under both models.

    A failed or infeasible optimization (e.g. sliding where condition (20) cannot hold: sharp convex object
    and convex fingertips, Figure 7(a)) is reported with its status and diagnosis, never raised.
    """
    from .solving import solve

    if not isinstance(problem, Problem):
        raise TypeError(f"problem: expected a graspopt Problem, got {type(problem).__name__}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise GraspInputError("seed", seed, "must be an integer >= 0")
    given = tuple(f.mode for f in problem.fingers)
    runs = {"rolling": ("rolling",) * len(given), "sliding": ("sliding",) * len(given), "as_given": given}
    L_c = characteristic_length(problem)
    designs: dict[str, DesignComparison] = {}
    solved: dict[tuple[str, ...], Any] = {}
    notes = []
    for name in DESIGNS:
        modes = runs[name]
        variant = problem.with_modes(modes).replace(robust=None)  # nominal designs (compare_robust: robust ones)
        if modes not in solved:
            solved[modes] = solve(variant, multistart=multistart, seed=seed)
        elif name == "as_given":
            notes.append(f"the problem's own modes are all {modes[0]}: as_given repeats that design")
        result = solved[modes]
        if result.contacts:
            evaluations, loss = evaluate_design_modes(result.contacts, problem.load, L_c)
        else:
            nan3 = np.full(3, np.nan)
            missing = ModelEvaluation("rolling", False, f"no solution ({result.status})", nan3,
                                      np.full((3, 3), np.nan), np.nan, (), False)
            evaluations = {"rolling": missing,
                           "sliding": ModelEvaluation("sliding", False, missing.reason, nan3,
                                                      np.full((3, 3), np.nan), np.nan, (), False)}
            loss = None
        designs[name] = DesignComparison(name, modes, result, evaluations, loss, _active_margins(result, variant))
    return Comparison(problem=problem, designs=designs, characteristic_length=L_c, notes=tuple(notes))


# ------------------------------------------------------------------------------------------- robust design

@dataclass(frozen=True, eq=False)
class RobustComparison:
    """The nominal optimum and the robust optimum of one problem under the same tolerance box (docs/robust.md).

    Attributes:
        problem: the problem (with its ``robust`` spec). nominal, robust: the two :class:`SolveResult`.
        nominal_worst, robust_worst: :class:`graspopt.robust.WorstCase` of each design, searched the same way
            (vertices, samples with seed + 1, local minimizations).
        samples: {"nominal", "robust"}: lambda_min of D H D (N/m) of each design at the same ``n_samples``
            independent uniform deviations (seed + 2; invalid deviated contacts left out).
        n_invalid: {"nominal", "robust"}: sampled deviations where a contact of that design became invalid.
        n_samples, seed: the sampling.
    """

    problem: Problem
    nominal: Any
    robust: Any
    nominal_worst: Any
    robust_worst: Any
    samples: dict[str, np.ndarray]
    n_invalid: dict[str, int]
    n_samples: int
    seed: int

    def rows(self) -> dict[str, dict[str, float]]:
        """Per design: nominal lambda_min, worst case, sample quantiles (N/m)."""
        out = {}
        for name, result, worst in (("nominal", self.nominal, self.nominal_worst),
                                    ("robust", self.robust, self.robust_worst)):
            lam = self.samples[name]
            row = {"min_eigenvalue": float(result.min_eigenvalue), "worst_case_min_eigenvalue": worst.min_eigenvalue}
            if lam.size:
                row.update({"sample_min": float(lam.min()), "sample_5%": float(np.quantile(lam, 0.05)),
                            "sample_median": float(np.median(lam)), "sample_mean": float(lam.mean())})
            out[name] = row
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values: per design the nominal and worst-case lambda_min and sample quantiles (N/m)."""
        return json_ready({"designs": self.rows(), "n_samples": self.n_samples, "seed": self.seed,
                      "n_invalid": dict(self.n_invalid),
                      "worst_deviation": {"nominal": self.nominal_worst.deviation,
                                          "robust": self.robust_worst.deviation},
                      "robust": None if self.robust.robust is None else self.robust.robust.to_dict()})

    def to_text(self) -> str:
        """A few lines for humans: both designs side by side (N/m)."""
        rows = self.rows()
        lines = [f"Nominal against robust optimum under the tolerance box ({self.n_samples} samples, seed "
                 f"{self.seed}; lambda_min of D H D in N/m):"]
        for name, row in rows.items():
            lines.append(f"  {name:8s} nominal {row['min_eigenvalue']:.6g}, worst case "
                         f"{row['worst_case_min_eigenvalue']:.6g}, samples: min {row.get('sample_min', np.nan):.6g},"
                         f" 5 % {row.get('sample_5%', np.nan):.6g}, median {row.get('sample_median', np.nan):.6g}"
                         f" ({self.n_invalid[name]} invalid)")
        if self.robust.robust is not None:
            lines.append("  " + self.robust.robust.to_text())
        return "\n".join(lines)


def compare_robust(problem: Problem, *, multistart: int | None = None, seed: int | None = None,
                   n_samples: int | None = None) -> RobustComparison:
    """Solve ``problem`` nominally and robustly (its ``robust`` spec) and evaluate both optima over the same box."""
    from .model import GraspInputError
    from .robust import design_values, deviated_stiffness, worst_case
    from .solving import solve
    from .tolerances import tolerance_box

    spec = problem.robust
    if spec is None:
        raise GraspInputError("robust", None, "the problem has no [robust] table (tolerances) to compare under")
    nominal = solve(problem.replace(robust=None), multistart=multistart, seed=seed)
    robust = solve(problem, multistart=multistart, seed=seed)
    modes = tuple(f.mode for f in problem.fingers)
    box = tolerance_box(spec, modes)
    n = spec.n_samples if n_samples is None else n_samples
    rng = np.random.default_rng(spec.seed + 2)
    U = rng.uniform(-1.0, 1.0, size=(n, len(box)))
    load = (*problem.load.force, *problem.load.point, problem.load.moment)
    samples, invalid, worst = {}, {}, {}
    for name, result in (("nominal", nominal), ("robust", robust)):
        if not result.contacts:
            samples[name], invalid[name] = np.zeros(0), n
            worst[name] = None
            continue
        M, _, valid = deviated_stiffness(design_values(result.contacts), modes, load, result.characteristic_length,
                                         box, U)
        samples[name] = np.linalg.eigvalsh(M[valid])[:, 0] if np.any(valid) else np.zeros(0)
        invalid[name] = int(np.count_nonzero(~valid))
        if name == "robust" and result.robust is not None:
            worst[name] = result.robust.verification
        else:
            worst[name] = worst_case(problem, result.contacts, box, seed=spec.seed + 1)
    return RobustComparison(problem=problem, nominal=nominal, robust=robust, nominal_worst=worst["nominal"],
                            robust_worst=worst["robust"], samples=samples, n_invalid=invalid, n_samples=n,
                            seed=spec.seed + 2)
