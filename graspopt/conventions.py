"""Conventions shared by every layer: the status vocabulary, the characteristic length rule and the scaling.

Nothing here depends on another graspopt module, so the core, the analysis, the design layer, the studies and the
command line all read these rules from one place.

- :class:`Status`: the one status vocabulary of :class:`graspopt.result.SolveResult`,
  :class:`graspopt.certify.Certificate`, the study store and the command line. It is a ``str`` enum, so
  ``Status.OPTIMAL == "optimal"`` and JSON writes the plain string.
- :func:`default_characteristic_length`: L_c (m), the length that makes the rotational stiffness comparable with
  the translational ones.
- :func:`scaling_matrix` / :func:`scaled_stiffness`: ``D = diag(1, 1, 1/L_c)`` and ``D H D`` (all entries N/m).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from enum import StrEnum
from typing import Any

import numpy as np

__all__ = [
    "Status",
    "SUCCESS_STATUSES",
    "is_success",
    "default_characteristic_length",
    "scaling_matrix",
    "scaling_diagonal",
    "scaled_stiffness",
]


class Status(StrEnum):
    """Outcome of a solve, a certificate or a study case (a ``str``: compares equal to its value)."""

    #: converged to the requested tolerance and every constraint holds at the returned point
    OPTIMAL = "optimal"
    #: converged to the solver's "acceptable" (looser) tolerance
    ACCEPTABLE = "acceptable"
    #: the constraints cannot be met (locally, for a nonlinear solver)
    INFEASIBLE = "infeasible"
    #: the iteration limit was reached first
    ITERATION_LIMIT = "iteration_limit"
    #: every admissible design has a zero-stiffness direction
    DEGENERATE = "degenerate"
    #: the solver or the evaluation failed (the message says why)
    ERROR = "error"
    #: a study case whose own input is invalid (finished, never retried)
    INVALID = "invalid"
    #: a study case whose run raised or whose worker died (retried by ``--retry-failed``)
    FAILED = "failed"

    @property
    def success(self) -> bool:
        """True for the converged statuses (optimal, acceptable)."""
        return self in SUCCESS_STATUSES


#: statuses that count as a successful solve
SUCCESS_STATUSES = frozenset({Status.OPTIMAL, Status.ACCEPTABLE})


def is_success(status: Any) -> bool:
    """True when ``status`` (a :class:`Status` or its string) is optimal or acceptable."""
    try:
        return Status(status) in SUCCESS_STATUSES
    except ValueError:
        return False


def default_characteristic_length(explicit: float | None, shape: Any = None,
                                  positions: Iterable[Iterable[float]] | None = None) -> float:
    """L_c (m) used in ``D = diag(1, 1, 1/L_c)``.

    The rule: the problem's own value when it gives one; else the shape's ``characteristic_length``
    (sqrt(area / pi)); else the RMS distance of the contact positions from the origin; 1 m when that is zero.
    """
    if explicit is not None:
        return float(explicit)
    if shape is not None:
        return float(shape.characteristic_length)
    points = [tuple(float(v) for v in p) for p in (positions or ())]
    if not points:
        return 1.0
    rms = math.sqrt(sum(x * x + y * y for x, y in points) / len(points))
    return rms if rms > 0 else 1.0


def scaling_diagonal(characteristic_length: Any) -> tuple[Any, Any, Any]:
    """The diagonal ``(1, 1, 1/L_c)`` of D (works on floats and CasADi symbols)."""
    return (1.0, 1.0, 1.0 / characteristic_length)


def scaling_matrix(characteristic_length: float) -> np.ndarray:
    """``D = diag(1, 1, 1/L_c)`` (L_c in m) as a 3x3 array."""
    return np.diag(scaling_diagonal(float(characteristic_length)))


def scaled_stiffness(H: Any, characteristic_length: float) -> np.ndarray:
    """``D H D`` for a 3x3 (or stacked ...x3x3) stiffness H: every entry in N/m."""
    H = np.asarray(H, dtype=float)
    d = np.array(scaling_diagonal(float(characteristic_length)))
    return H * d[:, None] * d[None, :]
