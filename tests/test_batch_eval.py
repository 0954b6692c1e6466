"""Batched evaluation (graspopt.batch_eval) against the single-contact numpy wrappers and numpy's eigvalsh."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import contacts
from hypothesis import given, settings
from hypothesis import strategies as st

import graspopt
from graspopt import Contact, Load
from graspopt.batch_eval import (
    evaluate_contacts,
    evaluate_grasps,
    stack_contacts,
    stack_grasps,
    symmetric_eigenvalues_3x3,
)


def rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)


@settings(max_examples=30)
@given(batch=st.lists(contacts(), min_size=1, max_size=40), chunk=st.integers(1, 50))
def test_contacts_match_single_evaluations(batch, chunk):
    """Mixed modes, any chunking: every entry equals contact_gradient_hessian of its Contact."""
    result = evaluate_contacts(**stack_contacts(batch), chunk=chunk, eigenvalues="eigvalsh")
    assert result.G.shape == (len(batch), 3) and result.H.shape == (len(batch), 3, 3)
    for k, c in enumerate(batch):
        G, H = graspopt.contact_gradient_hessian(c)
        assert rel(result.G[k], G) <= 1e-13 or np.abs(result.G[k] - G).max() <= 1e-13 * np.abs(G).max()
        assert np.abs(result.H[k] - H).max() <= 1e-13 * np.abs(H).max()
        assert result.sliding_margin[k] == pytest.approx(graspopt.sliding_margin(c), rel=1e-13,
                                                         abs=1e-13 * max(c.stiffness))
        assert result.valid[k] == (c.mode == "rolling" or graspopt.sliding_margin(c) > 0)
        L = math.hypot(*c.position) or 1.0
        assert result.characteristic_length[k] == pytest.approx(L, rel=1e-15)


def test_grasps_with_loads_match_grasp_gradient_hessian():
    rng = np.random.default_rng(11)
    grasps, loads = [], []
    for _ in range(25):
        grasp = []
        for k in range(3):
            mode = "sliding" if k == 1 else "rolling"
            grasp.append(Contact(position=rng.uniform(-0.05, 0.05, 2), angle=rng.uniform(-3, 3),
                                 object_curvature=rng.uniform(-5, 30), finger_curvature=rng.uniform(30, 100),
                                 stiffness=rng.uniform(100, 3000, 2), stiffness_angle=rng.uniform(-3, 3),
                                 force=(rng.uniform(-9, -1), 0.0 if mode == "sliding" else rng.uniform(-2, 2)),
                                 mode=mode))
        grasps.append(grasp)
        loads.append(Load(force=tuple(rng.normal(size=2)), point=tuple(0.01 * rng.normal(size=2)),
                          moment=0.01 * rng.normal()))
    for workers in (1, 2):
        result = evaluate_grasps(**stack_grasps(grasps, loads), chunk=7, workers=workers)
        for k, (grasp, load) in enumerate(zip(grasps, loads, strict=True)):
            G, H = graspopt.grasp_gradient_hessian(grasp, load)
            assert np.abs(result.G[k] - G).max() <= 1e-13 * np.abs(G).max()
            assert np.abs(result.H[k] - H).max() <= 1e-13 * np.abs(H).max()
            L = math.sqrt(np.mean([c.position[0] ** 2 + c.position[1] ** 2 for c in grasp]))
            D = np.diag([1, 1, 1 / L])
            w = np.linalg.eigvalsh(D @ H @ D)
            assert np.abs(result.eigenvalues[k] - w).max() <= 1e-12 * np.abs(w).max()
            assert result.min_eigenvalue[k] == result.eigenvalues[k, 0]
            assert np.abs(result.scaled_H[k] - D @ H @ D).max() <= 1e-12 * np.abs(w).max()


def test_broadcasting_sweep_and_given_characteristic_length():
    """A sweep of the Cutkosky-Kao block (docs/conventions.md): tip radius r on one axis, fingers on the last axis.
    H = diag(2 s_x, 2 s_y, 2 s_y w^2 + 2 f (r - w)), so with L_c = w the eigenvalues are
    {2 s_x, 2 s_y, 2 s_y + 2 f (r - w) / w^2}."""
    w, sx, sy, f = 0.03, 1200.0, 300.0, 4.0
    r = np.linspace(0.005, 0.08, 31)[:, None]
    result = evaluate_grasps(position=[[w, 0.0], [-w, 0.0]], angle=[math.pi, 0.0], object_curvature=0.0,
                             finger_curvature=1 / r, stiffness=(sx, sy), force=(-f, 0.0),
                             characteristic_length=w)
    assert result.H.shape == (31, 3, 3) and result.min_eigenvalue.shape == (31,)
    expected = np.sort(np.stack([np.full(31, 2 * sx), np.full(31, 2 * sy), 2 * sy + 2 * f * (r[:, 0] - w) / w**2],
                                axis=1), axis=1)
    assert np.abs(result.eigenvalues - expected).max() <= 1e-12 * 2 * sx
    assert np.all(result.valid) and np.allclose(result.characteristic_length, w)


@pytest.mark.parametrize("method", ["auto", "closed_form"])
def test_closed_form_eigenvalues_against_eigvalsh(method):
    rng = np.random.default_rng(2)
    n = 20000
    Q = np.linalg.qr(rng.normal(size=(n, 3, 3)))[0]
    lam = rng.normal(size=(n, 3)) * 10 ** rng.uniform(-3, 3, size=(n, 1))
    half = n // 2
    lam[half:, 1] = lam[half:, 0] * (1 + 10 ** rng.uniform(-16, -2, n - half))  # nearly repeated
    lam[-100:, :] = lam[-100:, :1]  # exactly repeated (triple): scalar matrices
    A = np.einsum("nij,nj,nkj->nik", Q, lam, Q)
    A = 0.5 * (A + A.transpose(0, 2, 1))
    w = symmetric_eigenvalues_3x3(A[:, 0, 0], A[:, 1, 1], A[:, 2, 2], A[:, 0, 1], A[:, 0, 2], A[:, 1, 2],
                                  method=method)
    ref = np.linalg.eigvalsh(A)
    err = np.abs(w - ref).max(axis=1) / np.abs(ref).max(axis=1)
    # auto: LAPACK where the closed form would lose accuracy; closed_form: ~sqrt(eps) near repeated eigenvalues
    assert err.max() <= (1e-12 if method == "auto" else 1e-7)
    assert err[:half].max() <= 1e-12


def test_valid_mask_instead_of_errors_and_shape_errors():
    kw = dict(position=[[0.01, 0], [0.01, 0], [0.01, 0], [0.01, 0]], angle=0.0,
              object_curvature=[10.0, -60.0, 10.0, 10.0], finger_curvature=50.0,
              stiffness=[[100, 100], [100, 100], [100, -1], [100, 100]], force=[[-1, 0], [-1, 0], [-1, 0], [1, 0]])
    result = evaluate_contacts(**kw)
    assert result.valid.tolist() == [True, False, False, False]
    sliding = evaluate_contacts(position=(0, 0), angle=0.0, object_curvature=50.0, finger_curvature=50.0,
                                stiffness=(100, 50), force=[(-1, 0), (-100, 0), (-1, 0.5)], sliding=True)
    # phi = pi: s'22 = s_y + (kappa_o kappa_f / K) f_x = 50 + 25 f_x: 25 > 0, then -2450 < 0; the third has f_y != 0
    assert sliding.valid.tolist() == [True, False, False]
    assert sliding.sliding_margin.tolist() == pytest.approx([25.0, -2450.0, 25.0], rel=1e-14)
    with pytest.raises(graspopt.GraspInputError, match="position"):
        evaluate_contacts(position=[1, 2, 3], angle=0, object_curvature=1, finger_curvature=1, stiffness=(1, 1),
                          force=(-1, 0))
    with pytest.raises(graspopt.GraspInputError, match="broadcast"):
        evaluate_contacts(position=np.zeros((3, 2)), angle=np.zeros(4), object_curvature=1, finger_curvature=1,
                          stiffness=(1, 1), force=(-1, 0))
    with pytest.raises(graspopt.GraspInputError, match="eigenvalues"):
        evaluate_contacts(**kw, eigenvalues="qr")
    with pytest.raises(graspopt.GraspInputError, match="workers"):
        evaluate_contacts(**kw, workers=0)
    with pytest.raises(graspopt.GraspInputError, match="characteristic_length"):
        evaluate_contacts(**kw, characteristic_length=-1.0)
    with pytest.raises(graspopt.GraspInputError, match="same number"):
        stack_grasps([[Contact((0, 0), 0, 1, 1, (1, 1), (-1, 0))], []])
    with pytest.raises(graspopt.GraspInputError, match="load"):
        evaluate_grasps(position=np.zeros((3, 2, 2)), angle=0.0, object_curvature=1, finger_curvature=1,
                        stiffness=(1, 1), force=(-1, 0), load_moment=np.zeros(5))


def test_no_eigenvalues_requested():
    result = evaluate_contacts(position=(0.01, 0), angle=0.0, object_curvature=1, finger_curvature=1,
                               stiffness=(1, 1), force=(-1, 0), eigenvalues=None)
    assert result.eigenvalues is None and result.min_eigenvalue is None and result.H.shape == (3, 3)
