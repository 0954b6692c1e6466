"""Eigen-decomposition of the 3x3 stiffness matrices (``D H D``, N/m) with high relative accuracy.

The stability margin is the smallest eigenvalue of ``D H D`` (H positive definite, eq. (13); D as in
docs/conventions.md), and its eigenvalues can span many decades: a block held by flat fingertips has ``D H D`` =
diag(2400, 800, 8.9e12) N/m up to rounding-level coupling. LAPACK's ``dsyevd`` (``numpy.linalg.eigh``)
guarantees the eigenvalues only to ``eps * ||A||`` absolutely (here 1e-3 N/m), and what it returns depends on the
CPU's BLAS kernels: on one machine 800 N/m, on another 800.000122 N/m for the same matrix.

:func:`symmetric_eigen` uses cyclic Jacobi rotations instead (Rutishauser's formulas) on plain Python floats, with
the stopping rule of Demmel and Veselic (1992): an off-diagonal entry is set to zero once
``|a_pq| <= eps * sqrt(|a_pp a_qq|)``. Each eigenvalue is then accurate to a few ulps relative to itself whenever
the matrix is well conditioned after a diagonal scaling (the graded matrices of grasps whose stiffnesses span
decades), and to ``eps * ||A||`` in any case, as LAPACK's. The result is the same to the last bit on every machine
(only IEEE-754 additions, multiplications, divisions and square roots, each correctly rounded) and costs about what
numpy's call does on a 3x3 matrix (7-14 us).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["symmetric_eigen"]

_EPS = 2.220446049250313e-16  # 2^-52
_MAX_SWEEPS = 60  # cyclic Jacobi converges quadratically: 3-6 sweeps for a 3x3 matrix, 1-2 when nearly diagonal
_PAIRS = ((0, 1, 2), (0, 2, 1), (1, 2, 0))  # (p, q, r): the rotated pair and the third index


def symmetric_eigen(A) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending, shape (3,)) and unit eigenvectors (columns of a (3, 3) array) of a real symmetric
    3x3 matrix ``A`` (units of ``A``; the vectors are dimensionless), by cyclic Jacobi rotations (module
    docstring). ``A`` is symmetrized as ``(A + A^T) / 2``. Each eigenvector's sign is fixed: its entry of largest
    magnitude is positive (the first such entry on a tie). A matrix of another shape or with a non-finite entry
    goes to ``numpy.linalg.eigh`` (and its errors)."""
    a = _matrix(A)
    if a is None:
        return np.linalg.eigh(A)
    result = _jacobi(a)
    if result is None:  # pragma: no cover - no convergence in 60 sweeps: never seen; LAPACK's answer then
        return np.linalg.eigh(np.asarray(A, dtype=float))
    w, v = result
    order = sorted(range(3), key=w.__getitem__)
    columns = []
    for i in order:
        col = [v[0][i], v[1][i], v[2][i]]
        big = max(range(3), key=lambda k: abs(col[k]))
        if col[big] < 0.0:
            col = [-x for x in col]
        columns.append(col)
    return np.array([w[i] for i in order]), np.ascontiguousarray(np.array(columns).T)


def _matrix(A) -> list[list[float]] | None:
    """``(A + A^T) / 2`` as nested float lists, or None when A is not a finite 3x3 real matrix."""
    try:
        rows = np.asarray(A).tolist()
    except (TypeError, ValueError):
        return None
    if len(rows) != 3 or any(not isinstance(r, list) or len(r) != 3 for r in rows):
        return None
    try:
        a = [[float(x) for x in r] for r in rows]
    except (TypeError, ValueError):
        return None
    if not all(math.isfinite(x) for r in a for x in r):
        return None
    for i, j in ((0, 1), (0, 2), (1, 2)):
        a[i][j] = a[j][i] = 0.5 * (a[i][j] + a[j][i])
    return a


def _jacobi(a: list[list[float]]):
    """Cyclic Jacobi on the symmetric 3x3 ``a`` (changed in place): (diagonal, V as nested lists), or None without
    convergence."""
    v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    for _ in range(_MAX_SWEEPS):
        rotated = False
        for p, q, r in _PAIRS:
            apq = a[p][q]
            if apq == 0.0:
                continue
            app, aqq = a[p][p], a[q][q]
            if abs(apq) <= _EPS * (math.sqrt(abs(app)) * math.sqrt(abs(aqq))):  # two roots: no overflow
                a[p][q] = a[q][p] = 0.0  # below the relative rounding of both diagonal entries
                continue
            rotated = True
            theta = (aqq - app) / (2.0 * apq)
            if abs(theta) > 1e150:  # theta^2 would overflow: t ~ 1 / (2 theta)
                t = 0.5 / theta
            else:
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
            c = 1.0 / math.sqrt(t * t + 1.0)
            s = t * c
            arp, arq = a[r][p], a[r][q]
            a[r][p] = a[p][r] = c * arp - s * arq
            a[r][q] = a[q][r] = s * arp + c * arq
            a[p][p] = app - t * apq
            a[q][q] = aqq + t * apq
            a[p][q] = a[q][p] = 0.0
            for row in v:
                vp, vq = row[p], row[q]
                row[p] = c * vp - s * vq
                row[q] = s * vp + c * vq
        if not rotated:
            return [a[0][0], a[1][1], a[2][2]], v
    return None  # pragma: no cover
