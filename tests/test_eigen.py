"""graspopt.eigen: the eigen-decomposition of D H D, checked against hand derivations and against an independent
high-precision computation (eigenvalue counts by Sylvester's law of inertia in 80-digit decimal arithmetic)."""

from __future__ import annotations

import math
from decimal import Decimal, localcontext

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from graspopt.eigen import symmetric_eigen

EPS = 2.0**-52


def _count_below(A: np.ndarray, x: float) -> int:
    """How many eigenvalues of ``A`` are below ``x``: the negative pivots of the LDL^T factorization of A - x I
    (Sylvester's law of inertia), in 80-digit decimals, where the 3x3 factorization of doubles is exact far beyond
    double precision. An independent computation: no iteration, no eigenvalue routine."""
    with localcontext() as ctx:
        ctx.prec = 80
        m = [[Decimal(float(v)) for v in row] for row in A]
        xd = Decimal(float(x))
        for i in range(3):
            m[i][i] -= xd
        d1 = m[0][0]
        s11 = m[1][1] - m[1][0] * m[0][1] / d1
        s12 = m[1][2] - m[1][0] * m[0][2] / d1
        s22 = m[2][2] - m[2][0] * m[0][2] / d1
        d2 = s11
        d3 = s22 - s12 * s12 / d2
        return sum(1 for d in (d1, d2, d3) if d < 0)


def _check_relative(A: np.ndarray, w: np.ndarray, rtol: float) -> None:
    """Every value of ``w`` (positive) is an eigenvalue of A to ``rtol`` relative, multiplicities included: each
    group of overlapping intervals [v (1 - rtol), v (1 + rtol)] holds as many eigenvalues of A as values of w."""
    intervals = sorted((v * (1 - rtol), v * (1 + rtol)) for v in w.tolist())
    groups: list[list[float]] = []
    for lo, hi in intervals:
        if groups and lo <= groups[-1][1]:
            groups[-1][1] = max(groups[-1][1], hi)
            groups[-1][2] += 1
        else:
            groups.append([lo, hi, 1])
    for lo, hi, n in groups:
        assert _count_below(A, hi) - _count_below(A, lo) == n, (lo, hi, n)


def test_the_flat_tip_block_gives_800_N_per_m_to_the_last_bits():
    """D H D of two flat fingertips on a block (tests/test_verdicts.py): diag(2400, 800, 8.9e12) N/m with rounding
    couplings 2.9e-13 and 9.8e-14 N/m. Second-order perturbation: each eigenvalue moves by (coupling)^2 / (gap),
    below 1e-28 N/m, so the eigenvalues are the diagonal entries. LAPACK returned 800.000122 on one machine."""
    A = np.array([[2400.0, -2.9391523179536476e-13, -9.7971743931788257e-14],
                  [-2.9391523179536476e-13, 800.0, 0.0],
                  [-9.7971743931788257e-14, 0.0, 8.8888888894222227e12]])
    w, V = symmetric_eigen(A)
    assert w.tolist() == [800.0, 2400.0, 8.8888888894222227e12]
    assert np.abs(V - np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])).max() < 1e-15


def test_a_diagonal_matrix_is_its_own_decomposition():
    w, V = symmetric_eigen(np.diag([3.0, -1.0, 2.0]))
    assert w.tolist() == [-1.0, 2.0, 3.0]
    assert V.tolist() == [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]


def test_a_rotated_pair_hand_derived():
    """[[a, b, 0], [b, a, 0], [0, 0, c]] has the eigenvalues a - b, a + b, c with the vectors (1, -1, 0)/sqrt 2,
    (1, 1, 0)/sqrt 2 and (0, 0, 1); a = 3, b = 1, c = 10: 2, 4, 10 (one Jacobi rotation by pi/4)."""
    w, V = symmetric_eigen([[3.0, 1.0, 0.0], [1.0, 3.0, 0.0], [0.0, 0.0, 10.0]])
    assert w == pytest.approx([2.0, 4.0, 10.0], rel=2 * EPS)
    r = 1 / math.sqrt(2)
    # sign convention: each vector's entry of largest magnitude is positive (the first one on a tie)
    assert V == pytest.approx(np.array([[r, r, 0.0], [-r, r, 0.0], [0.0, 0.0, 1.0]]), abs=2 * EPS)


def test_the_sign_of_each_vector_is_fixed():
    rng = np.random.default_rng(3)
    for _ in range(200):
        B = rng.normal(size=(3, 3))
        _, V = symmetric_eigen(B + B.T)
        for i in range(3):
            k = int(np.argmax(np.abs(V[:, i])))
            assert V[k, i] > 0


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=6, max_size=6), st.floats(-6, 6))
def test_random_symmetric_matrices_match_lapack_to_its_own_bound(entries, exponent):
    """For any symmetric matrix both methods are backward stable: the eigenvalues agree within a few eps ||A||,
    V is orthonormal and A V = V diag(w) to the same bound."""
    a, b, c, d, e, f = entries
    A = np.array([[a, b, c], [b, d, e], [c, e, f]]) * 10.0**exponent
    norm = np.abs(A).sum()
    assume(norm > 0)
    w, V = symmetric_eigen(A)
    assert np.abs(w - np.linalg.eigvalsh(A)).max() <= 16 * EPS * norm
    assert np.abs(V.T @ V - np.eye(3)).max() <= 16 * EPS
    assert np.abs(A @ V - V * w).max() <= 16 * EPS * norm
    assert np.all(np.diff(w) >= 0)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-0.45, 0.45), min_size=3, max_size=3),
       st.lists(st.floats(-6.0, 6.0), min_size=3, max_size=3))
def test_graded_matrices_keep_every_eigenvalue_to_relative_accuracy(couplings, exponents):
    """A = S B S with B a unit-diagonal matrix whose off-diagonal entries are below 0.45 (positive definite, and
    its condition number bounded: Gershgorin keeps its eigenvalues in [0.1, 1.9]) and S = diag(10^k), k in
    [-6, 6]: the eigenvalues span up to 24 decades. Demmel and Veselic's bound for Jacobi gives each eigenvalue to
    a relative error ~ eps cond(B); checked by inertia counts in 80 digits, each
    to 1e-13 relative (LAPACK's eps ||A|| bound allows relative errors up to ~1 for the smallest)."""
    p, q, r = couplings
    B = np.array([[1.0, p, q], [p, 1.0, r], [q, r, 1.0]])
    s = 10.0 ** np.array(exponents)
    A = B * s[:, None] * s[None, :]
    A = 0.5 * (A + A.T)
    w = symmetric_eigen(A)[0]
    assert np.all(w > 0)
    _check_relative(A, w, 1e-13)


def test_other_shapes_and_non_finite_entries_go_to_numpy():
    w, V = symmetric_eigen(np.array([[2.0, 1.0], [1.0, 2.0]]))
    assert w == pytest.approx([1.0, 3.0])
    assert symmetric_eigen(np.eye(4))[0].tolist() == [1.0] * 4
    with pytest.raises(np.linalg.LinAlgError):
        symmetric_eigen(np.full((3, 3), np.nan))


@pytest.mark.parametrize("scale", [1e-300, 1e-150, 1e150, 1e300])
def test_entries_near_overflow_and_underflow(scale):
    """The stopping rule's sqrt(|a_pp| |a_qq|) is taken as two roots: the product of two entries of 1e300 would
    overflow to inf and drop every off-diagonal entry at once (an eigenvalue then wrong by ~100 %, seen before the
    fix). The eigenvalues of c A are c times those of A, checked against LAPACK's on A itself (entries ~1)."""
    A = np.array([[0.0761402304, 1.10910305, 0.226635934],
                  [1.10910305, 0.119354026, 0.0603946590],
                  [0.226635934, 0.0603946590, -1.19928890]])
    w = symmetric_eigen(A * scale)[0]
    assert np.abs(w / scale - np.linalg.eigvalsh(A)).max() <= 16 * EPS * np.abs(A).sum()
