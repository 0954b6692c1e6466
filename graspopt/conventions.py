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
    "DEFINITENESS_RTOL",
    "EQUILIBRIUM_RTOL",
    "definiteness_margin",
    "definiteness_noise",
    "ROUNDING_RTOL",
    "is_positive_definite",
    "force_scale",
]

#: a stiffness matrix is positive definite when lambda_min(S H S) > DEFINITENESS_RTOL, S = diag(H_ii)^(-1/2)
DEFINITENESS_RTOL = 1e-9
#: bound on the rounding error of a computed H entry relative to the magnitude of the terms it sums (H is a sum of
#: ~20-operation products per finger: ~1e-15; 1e-13 leaves a wide margin)
ROUNDING_RTOL = 1e-13
#: equilibrium holds when max |G_i| (G_zeta / L_c) <= EQUILIBRIUM_RTOL times the grasp's force scale (N)
EQUILIBRIUM_RTOL = 1e-6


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


#: Largest magnitude of any number of a problem file (integers included): products and squares of such values stay
#: finite; also the largest L_c (m) of a :class:`graspopt.problem.Problem`.
MAX_MAGNITUDE = 1e50
#: Smallest non-zero magnitude of a number in a problem file's [object] table (lengths whose reciprocals are
#: curvatures); also the smallest L_c (m) of a :class:`graspopt.problem.Problem`: with positions up to
#: MAX_MAGNITUDE the scaled moments p x f / L_c stay below 1e100, their squares finite.
MIN_OBJECT_MAGNITUDE = 1e-50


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


def definiteness_margin(H: Any) -> float:
    """lambda_min of the dimensionless ``S H S`` with ``S = diag(H_ii)^(-1/2)`` (unit diagonal).

    Independent of units, of L_c and of a common scale of stiffnesses and forces (``D H D`` has the same ``S H S``
    for every diagonal D > 0). Returns ``-inf`` when a diagonal entry is <= 0 (H is then not positive definite) and
    NaN when H has a non-finite entry.
    """
    H = np.asarray(H, dtype=float)
    if H.shape == (3, 3):
        return _margin_3x3(H.tolist())
    if not np.all(np.isfinite(H)):
        return float("nan")
    diag = np.diag(H)
    if np.any(diag <= 0):
        return float("-inf")
    s = 1.0 / np.sqrt(diag)
    A = H * s[:, None] * s[None, :]
    return float(_eigvalsh(0.5 * (A + A.T))[0])


def definiteness_noise(H: Any, magnitude: Any) -> float:
    """How far rounding can move :func:`definiteness_margin`: ``ROUNDING_RTOL * ||S M S||_2`` (dimensionless), M the
    magnitude of the terms summed into H (:func:`graspopt.mechanics.grasp_hessian_magnitude`).

    The scale-free margin divides by the diagonal: a diagonal entry that cancelled to rounding noise (three
    frictionless fingers on a circle: H_33 ~ 1e-16 N m/rad, a rotation no finger resists) has unit weight in
    S H S and can make the margin look like 1. Such an entry makes ``S M S`` (and so this bound) huge.
    Returns inf when a diagonal entry is <= 0 or M is not finite.
    """
    H = np.asarray(H, dtype=float)
    M = np.abs(np.asarray(magnitude, dtype=float))
    if H.shape == (3, 3) and M.shape == (3, 3):
        return _noise_3x3(H.tolist(), M.tolist())
    diag = np.diag(H)
    if not (np.all(np.isfinite(M)) and np.all(np.isfinite(diag))) or np.any(diag <= 0):
        return float("inf")
    s = 1.0 / np.sqrt(diag)
    A = M * s[:, None] * s[None, :]
    return float(ROUNDING_RTOL * _eigvalsh(0.5 * (A + A.T))[-1])


def _scaled_symmetric(A: list, s: list) -> np.ndarray:
    """``0.5 (B + B^T)`` with ``B = A * s[:, None] * s[None, :]`` of a 3x3 nested list (the numpy expression's
    operations on floats, entry by entry: the same bits)."""
    B = [[A[i][j] * s[i] * s[j] for j in range(3)] for i in range(3)]
    return np.array([[0.5 * (B[i][j] + B[j][i]) for j in range(3)] for i in range(3)])


def _margin_3x3(H: list) -> float:
    """:func:`definiteness_margin` of a 3x3 float matrix given as nested lists."""
    if not all(math.isfinite(v) for row in H for v in row):
        return float("nan")
    diag = (H[0][0], H[1][1], H[2][2])
    if any(d <= 0 for d in diag):
        return float("-inf")
    s = [1.0 / math.sqrt(d) for d in diag]
    return float(_eigvalsh(_scaled_symmetric(H, s))[0])


def _noise_3x3(H: list, M: list) -> float:
    """:func:`definiteness_noise` of 3x3 float matrices given as nested lists (M: the absolute magnitudes)."""
    diag = (H[0][0], H[1][1], H[2][2])
    if not (all(math.isfinite(v) for row in M for v in row) and all(math.isfinite(d) for d in diag)) or any(
            d <= 0 for d in diag):
        return float("inf")
    s = [1.0 / math.sqrt(d) for d in diag]
    return float(ROUNDING_RTOL * _eigvalsh(_scaled_symmetric(M, s))[-1])


def _eigvalsh(A: np.ndarray) -> np.ndarray:
    """``np.linalg.eigvalsh(A)``: the same LAPACK routine without numpy's wrapper for a float matrix
    (:func:`graspopt.fastcalls.eigvalsh`, the same bits), numpy's own call otherwise."""
    if A.dtype == np.float64 and A.ndim == 2:
        if not _FAST:
            from .fastcalls import eigvalsh

            _FAST.append(eigvalsh)
        return _FAST[0](A)
    return np.linalg.eigvalsh(A)


_FAST: list = []  # fastcalls.eigvalsh, imported on first use (fastcalls imports CasADi)


def is_positive_definite(H: Any, rtol: float = DEFINITENESS_RTOL, magnitude: Any = None) -> bool:
    """The stability rule for a grasp stiffness matrix: :func:`definiteness_margin` > ``rtol`` (dimensionless),
    and, when the ``magnitude`` of H's terms is given, above the rounding noise :func:`definiteness_noise`."""
    margin = definiteness_margin(H)
    if not (math.isfinite(margin) and margin > rtol):
        return False
    return magnitude is None or margin > definiteness_noise(H, magnitude)


def force_scale(forces: Iterable[Iterable[float]], load_force: Iterable[float] = (0.0, 0.0)) -> float:
    """The grasp's force scale (N): the largest contact or load force component, at least 1e-300."""
    values = [abs(float(v)) for f in forces for v in f] + [abs(float(v)) for v in load_force]
    return max(values + [1e-300])
