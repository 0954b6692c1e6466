"""What a robust solve returns: :class:`RobustResult` (``SolveResult.robust``) and :class:`WorstCase` (a
worst-case search over the tolerance box at one design). Plain data with JSON round trips (docs/robust.md);
the solver is :mod:`graspopt.robust`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .results_io import json_number as _num  # NaN -> None, +-inf -> strings
from .results_io import number_from_json as _float

__all__ = ["RobustResult", "WorstCase"]


@dataclass(frozen=True)
class WorstCase:
    """The smallest lambda_min (N/m) of D H D found over the box at one design, and how it was searched.

    Attributes:
        min_eigenvalue: the smallest value found (N/m). u: its normalized deviation in [-1, 1]^P.
        deviation: label -> delta (parameter units) of that deviation.
        n_samples, n_vertices: sampled points (vertices included in n_samples's count separately), seed.
        n_refined: local minimizations run; refined: their minima (N/m), sorted, with their u.
        min_sliding_margin: smallest deviated s'22 (N/m) over the points (NaN without sliding fingers).
        min_force_slack: smallest slack (N) of the force constraints (cone, normal-force bounds) at the corners of
            the force deviations (inf when none applies); < 0 means violated.
        n_invalid: points where a deviated contact is invalid (K <= 0, f_x >= 0, s'22 <= 0).
        sampled_min_eigenvalue: smallest lambda_min among the sampled points only (N/m).
    """

    min_eigenvalue: float
    u: np.ndarray
    deviation: dict[str, float]
    n_samples: int
    n_vertices: int
    seed: int
    n_refined: int
    refined: tuple[tuple[float, tuple[float, ...]], ...]
    min_sliding_margin: float
    min_force_slack: float
    n_invalid: int
    sampled_min_eigenvalue: float
    sliding_u: np.ndarray | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (N/m, N; NaN -> None, inf -> "inf")."""
        return {"min_eigenvalue_N_per_m": _num(self.min_eigenvalue), "u": [float(x) for x in self.u],
                "deviation": {k: float(v) for k, v in self.deviation.items()}, "n_samples": self.n_samples,
                "n_vertices": self.n_vertices, "seed": self.seed, "n_refined": self.n_refined,
                "min_sliding_margin_N_per_m": _num(self.min_sliding_margin),
                "min_force_slack_N": _num(self.min_force_slack), "n_invalid": self.n_invalid,
                "sampled_min_eigenvalue_N_per_m": _num(self.sampled_min_eigenvalue)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> WorstCase:
        """Inverse of :meth:`to_dict` (the refined minima are not stored)."""
        return cls(min_eigenvalue=_float(data["min_eigenvalue_N_per_m"]), u=np.array(data["u"], dtype=float),
                   deviation=dict(data["deviation"]), n_samples=data["n_samples"], n_vertices=data["n_vertices"],
                   seed=data["seed"], n_refined=data["n_refined"], refined=(),
                   min_sliding_margin=_float(data["min_sliding_margin_N_per_m"]),
                   min_force_slack=_float(data["min_force_slack_N"]), n_invalid=data["n_invalid"],
                   sampled_min_eigenvalue=_float(data["sampled_min_eigenvalue_N_per_m"]))




@dataclass(frozen=True)
class RobustResult:
    """What a robust solve guarantees and how it was verified (``SolveResult.robust``).

    Attributes:
        worst_case_min_eigenvalue: lambda_min of D H D (N/m) that the design keeps over the whole box: the smaller
            of the scenario epigraph value and the verification's smallest value.
        nominal_min_eigenvalue: lambda_min (N/m) of the returned design without deviation.
        epigraph: the final scenario NLP's value t (N/m).
        worst_deviation: label -> delta (parameter unit) of the worst deviation found.
        verification: the independent :class:`WorstCase` search at the returned design (seed + 1).
        n_scenarios: scenarios of the final NLP (the center is the nominal epigraph, not counted).
        rounds: exchange rounds; history: per round (epigraph value, worst found, scenarios), N/m.
        converged: the last round found no deviation worse than its epigraph value (relative rtol).
        nominal_design: the ordinary optimum's {"min_eigenvalue", "worst_case_min_eigenvalue"} (N/m) over the
            same box (its own verification search).
        box: label -> half-width at the returned design (parameter unit).
        solve_time: wall time (s) of the whole robust solve (nominal solve, rounds, verification);
            timings: its parts (s).
        message: how the design was chosen.
    """

    worst_case_min_eigenvalue: float
    nominal_min_eigenvalue: float
    epigraph: float
    worst_deviation: dict[str, float]
    verification: WorstCase
    n_scenarios: int
    rounds: int
    history: tuple[tuple[float, float, int], ...]
    converged: bool
    nominal_design: dict[str, float]
    box: dict[str, float]
    solve_time: float
    timings: dict[str, float] = field(default_factory=dict)
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (N/m, s; NaN -> None, inf -> "inf")."""
        return {"worst_case_min_eigenvalue_N_per_m": _num(self.worst_case_min_eigenvalue),
                "nominal_min_eigenvalue_N_per_m": _num(self.nominal_min_eigenvalue),
                "epigraph_N_per_m": _num(self.epigraph),
                "worst_deviation": dict(self.worst_deviation), "verification": self.verification.to_dict(),
                "n_scenarios": self.n_scenarios, "rounds": self.rounds,
                "history": [[_num(a), _num(b), n] for a, b, n in self.history], "converged": self.converged,
                "nominal_design": {k: _num(v) for k, v in self.nominal_design.items()}, "box": dict(self.box),
                "solve_time_s": self.solve_time, "timings_s": dict(self.timings), "message": self.message}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RobustResult:
        """Inverse of :meth:`to_dict`."""
        return cls(worst_case_min_eigenvalue=_float(data["worst_case_min_eigenvalue_N_per_m"]),
                   nominal_min_eigenvalue=_float(data["nominal_min_eigenvalue_N_per_m"]),
                   epigraph=_float(data["epigraph_N_per_m"]), worst_deviation=dict(data["worst_deviation"]),
                   verification=WorstCase.from_dict(data["verification"]), n_scenarios=data["n_scenarios"],
                   rounds=data["rounds"], history=tuple((_float(a), _float(b), int(n)) for a, b, n in data["history"]),
                   converged=bool(data["converged"]),
                   nominal_design={k: _float(v) for k, v in data["nominal_design"].items()}, box=dict(data["box"]),
                   solve_time=float(data["solve_time_s"]), timings=dict(data.get("timings_s", {})),
                   message=data.get("message", ""))

    def to_text(self) -> str:
        """One line for humans: the guarantee, the scenarios and the verification."""
        v = self.verification
        return (f"robust: worst-case lambda_min {self.worst_case_min_eigenvalue:.6g} N/m over the box "
                f"(nominal {self.nominal_min_eigenvalue:.6g} N/m; the ordinary optimum: "
                f"{self.nominal_design.get('min_eigenvalue', math.nan):.6g} N/m nominal, "
                f"{self.nominal_design.get('worst_case_min_eigenvalue', math.nan):.6g} N/m worst case); "
                f"{self.n_scenarios} scenarios, {self.rounds} rounds, {self.solve_time:.3g} s; verified by "
                f"{v.n_samples} samples + {v.n_vertices} vertices + {v.n_refined} local searches: smallest "
                f"{v.min_eigenvalue:.6g} N/m" + (f" ({v.n_invalid} points with an invalid contact: -inf)"
                                                  if v.n_invalid else "")
                + ("" if self.message == "robust optimum" else f"; {self.message}"))
