"""Closed-form G and H (eqs. (15), (17), (21), (22 corrected)) against the independent energy reference."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from conftest import contacts
from hypothesis import assume, given, settings

import graspopt
from graspopt import Contact, Load
from graspopt.energy import contact_energy, energy_derivatives, grasp_energy, grasp_energy_derivatives
from graspopt.mechanics import contact_terms, load_terms, to_casadi, to_numpy

RTOL = 1e-8


def relative_error(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


def well_conditioned(contact):
    """Skip sliding contacts whose margin s'22 is nearly 0: H^fs then blows up (1/s'22) in both methods."""
    s22 = graspopt.sliding_margin(contact)
    scale = max(contact.stiffness) + abs(contact.force[0]) * abs(contact.object_curvature * contact.finger_curvature
                                                                 / contact.total_curvature)
    return contact.mode == "rolling" or abs(s22) > 1e-3 * scale


@settings(max_examples=250)
@given(contact=contacts(mode="rolling"))
def test_rolling_closed_form_equals_energy_hessian(contact):
    G, H = graspopt.contact_gradient_hessian(contact)
    G_ref, H_ref, _ = energy_derivatives(contact)
    assert relative_error(G, G_ref) <= RTOL
    assert relative_error(H, H_ref) <= RTOL


@settings(max_examples=250)
@given(contact=contacts(mode="sliding"))
def test_sliding_closed_form_equals_energy_schur_complement(contact):
    assume(well_conditioned(contact))
    G, H = graspopt.contact_gradient_hessian(contact)
    G_ref, H_ref, _ = energy_derivatives(contact)
    assert relative_error(G, G_ref) <= RTOL
    assert relative_error(H, H_ref) <= RTOL


@settings(max_examples=250)
@given(contact=contacts())
def test_sliding_margin_is_energy_curvature_along_slide(contact):
    # docs/conventions.md: d2U/ds2 at 0 = K^2 s'22 for every curvature, kappa_f = 0 included.
    _, _, U_ss = energy_derivatives(contact)
    K = contact.total_curvature
    expected = U_ss / K**2
    scale = max(abs(expected), max(contact.stiffness))
    assert abs(graspopt.sliding_margin(contact) - expected) <= RTOL * scale


@settings(max_examples=60)
@given(contact=contacts())
def test_friction_difference_is_rank_one_against_the_energy_reference(contact):
    """(24): H^fr - H^fs of the energy reference (AD Hessian minus its Schur complement) equals X X^T / s'22 from
    the closed forms X (25) and s'22 (20)."""
    assume(well_conditioned(contact))
    rolling = contact.replace(mode="rolling", force=(contact.force[0], 0.0))
    sliding = contact.replace(mode="sliding", force=(contact.force[0], 0.0))
    H_r, H_s = energy_derivatives(rolling)[1], energy_derivatives(sliding)[1]
    X = graspopt.friction_direction(contact)
    error = np.max(np.abs(H_r - H_s - np.outer(X, X) / graspopt.sliding_margin(contact)))
    assert error <= 1e-9 * np.max(np.abs(H_r))


def central_hessian(f, h):
    """Hessian of f: R^3 -> R at 0 by central differences with steps h (3,)."""
    H = np.zeros((3, 3))
    E = np.diag(h)
    for i in range(3):
        for j in range(3):
            H[i, j] = (f(E[i] + E[j]) - f(E[i] - E[j]) - f(-E[i] + E[j]) + f(-E[i] - E[j])) / (4 * h[i] * h[j])
    return H


@pytest.mark.parametrize("mode", ["rolling", "sliding"])
def test_finite_differences_of_the_minimized_energy(mode):
    """Step study on U(eps) itself: for sliding this includes the numeric minimization over the slide, so it
    checks the Schur-complement step of energy_derivatives independently of AD."""
    rng = np.random.default_rng(7 if mode == "rolling" else 8)
    for _ in range(5):
        contact = Contact(position=rng.uniform(-0.05, 0.05, 2), angle=rng.uniform(-3, 3),
                          object_curvature=rng.uniform(-5, 30), finger_curvature=rng.uniform(40, 100),
                          stiffness=rng.uniform(200, 2000, 2), stiffness_angle=rng.uniform(-3, 3),
                          force=(rng.uniform(-10, -1), 0.0 if mode == "sliding" else rng.uniform(-2, 2)), mode=mode)
        _, H = graspopt.contact_gradient_hessian(contact)
        errors = []
        for h in (1e-3, 3e-4, 1e-4):
            steps = np.array([h * 0.01, h * 0.01, h])  # m, m, rad
            H_fd = central_hessian(lambda e, c=contact: contact_energy(c, e), steps)
            errors.append(relative_error(H_fd, H))
        # second-order truncation: the error falls with h^2 until round-off; the best step is within 1e-6
        assert min(errors) <= 1e-6, errors


def test_energy_at_rest_is_spring_energy():
    c = Contact(position=(0.02, 0.01), angle=0.3, object_curvature=10, finger_curvature=50, stiffness=(800, 300),
                stiffness_angle=2.0, force=(-4, 1.5))
    Rphi_T = np.array([[math.cos(2.0), math.sin(2.0)], [-math.sin(2.0), math.cos(2.0)]])
    f_b = Rphi_T @ np.array(c.force)
    assert contact_energy(c, np.zeros(3)) == pytest.approx(0.5 * (f_b[0] ** 2 / 800 + f_b[1] ** 2 / 300), rel=1e-14)


def paper_two_finger(kappa_o, kappa_f, sx, sy, fx, lx, mode):
    """Figure 3 / eq. (30): ^oA_Lf1 = [-I_2, l_x u1], ^oA_Lf2 = [I_2, -l_x u1], ^{Lf}R_{bf} = -I_2."""
    common = dict(object_curvature=kappa_o, finger_curvature=kappa_f, stiffness=(sx, sy), stiffness_angle=math.pi,
                  force=(fx, 0.0), mode=mode)
    return [Contact(position=(lx, 0.0), angle=math.pi, **common), Contact(position=(-lx, 0.0), angle=0.0, **common)]


@pytest.mark.parametrize("kappa_o, kappa_f", [(20.0, 50.0), (0.0, 100.0), (-10.0, 60.0), (30.0, 0.0)])
def test_paper_two_finger_example(kappa_o, kappa_f):
    """Eqs. (30)-(31) as corrected in docs/conventions.md, derived by hand:
    with R_1 = -I, p_1 = (l_x, 0), R_2 = I, p_2 = (-l_x, 0) and S_L = S (phi = pi):
    X_1 = (0, -s_y, -s_y l_x - kappa_f f_x / K), X_2 = (0, s_y, -s_y l_x - kappa_f f_x / K), so
    H^fd = (2 / s'22) diag(0, s_y^2, (kappa_f f_x / K + s_y l_x)^2), null space v_x.
    H^fr = diag(2 s_x, 2 s_y, 2 s_y l_x^2 + 2 f_x (l_x - 1/K)) and G = 0.
    """
    sx, sy, fx, lx = 900.0, 400.0, -3.0, 0.04
    K = kappa_o + kappa_f
    margin = sy + kappa_o * kappa_f / K * fx
    G_r, H_r = graspopt.grasp_gradient_hessian(paper_two_finger(kappa_o, kappa_f, sx, sy, fx, lx, "rolling"))
    G_s, H_s = graspopt.grasp_gradient_hessian(paper_two_finger(kappa_o, kappa_f, sx, sy, fx, lx, "sliding"))
    c = kappa_f * fx / K + sy * lx
    assert np.allclose(G_r, 0, atol=1e-15) and np.allclose(G_s, 0, atol=1e-15)
    assert relative_error(H_r, np.diag([2 * sx, 2 * sy, 2 * sy * lx**2 + 2 * fx * (lx - 1 / K)])) <= 1e-14
    assert relative_error(H_r - H_s, (2 / margin) * np.diag([0.0, sy**2, c**2])) <= 1e-13
    # null space of H^fd is v_x
    w, v = np.linalg.eigh(H_r - H_s)
    assert abs(w[0]) <= 1e-12 * w[-1] and abs(abs(v[0, 0]) - 1) <= 1e-12


def test_paper_two_finger_degenerate_null_space():
    """When s_y l_x = -kappa_f f_x / K the null space of H^fd is span(v_x, v_z) (docs/conventions.md on (31))."""
    kappa_o, kappa_f, sx, sy, fx = 10.0, 50.0, 900.0, 400.0, -3.0
    lx = -kappa_f * fx / (kappa_o + kappa_f) / sy
    H_r = graspopt.grasp_gradient_hessian(paper_two_finger(kappa_o, kappa_f, sx, sy, fx, lx, "rolling"))[1]
    H_s = graspopt.grasp_gradient_hessian(paper_two_finger(kappa_o, kappa_f, sx, sy, fx, lx, "sliding"))[1]
    H_fd = H_r - H_s
    assert np.abs(H_fd @ [1, 0, 0]).max() <= 1e-12 * np.abs(H_fd).max()
    assert np.abs(H_fd @ [0, 0, 1]).max() <= 1e-12 * np.abs(H_fd).max()


@pytest.mark.parametrize("w, r", [(0.03, 0.01), (0.02, 0.05)])
def test_block_between_hemispherical_tips(w, r):
    """docs/conventions.md worked check (Cutkosky and Kao 1989): H = diag(2 s_x, 2 s_y, 2 s_y w^2 + 2 f_n (r - w))."""
    sx, sy, fn = 1200.0, 300.0, 4.0
    common = dict(object_curvature=0.0, finger_curvature=1 / r, stiffness=(sx, sy), force=(-fn, 0.0))
    fingers = [Contact(position=(w, 0.0), angle=math.pi, **common), Contact(position=(-w, 0.0), angle=0.0, **common)]
    G, H = graspopt.grasp_gradient_hessian(fingers)
    assert np.allclose(G, 0, atol=1e-15)
    assert relative_error(H, np.diag([2 * sx, 2 * sy, 2 * sy * w**2 + 2 * fn * (r - w)])) <= 1e-14
    G_ref, H_ref = grasp_energy_derivatives(fingers)
    assert relative_error(H, H_ref) <= RTOL


def test_load_gradient_hessian_hand_derivation_and_energy():
    """Gravity F = (0, -m g) at q = (0, h): G_e = (0, m g, 0), H_e,33 = F . q = -m g h (inverted pendulum).
    A general load is checked against AD of U_e = -F . (Rot(zeta) q + t - q) - M zeta."""
    mg, h = 1.962, 0.02
    G, H = graspopt.load_gradient_hessian(Load(force=(0.0, -mg), point=(0.0, h)))
    assert np.array_equal(G, [0.0, mg, 0.0])
    assert H[2, 2] == pytest.approx(-mg * h, rel=1e-15) and np.count_nonzero(H) == 1
    load = Load(force=(1.3, -2.1), point=(0.03, -0.02), moment=0.07)
    G_ref, H_ref = grasp_energy_derivatives([], load)
    G, H = graspopt.load_gradient_hessian(load)
    assert relative_error(G, G_ref) <= 1e-14 and np.abs(H - H_ref).max() <= 1e-15
    Gs, Hs = load_terms(1.3, -2.1, 0.03, -0.02, 0.07)
    assert np.allclose(Gs, G, rtol=0, atol=1e-15) and np.allclose(np.array(Hs, float), H, rtol=0, atol=1e-15)


@settings(max_examples=40)
@given(a=contacts(), b=contacts(), c=contacts())
def test_grasp_totals_with_load_equal_energy(a, b, c):
    grasp = [x for x in (a, b, c) if well_conditioned(x)]
    load = Load(force=(0.4, -1.9), point=(0.01, 0.02), moment=-0.01)
    G, H = graspopt.grasp_gradient_hessian(grasp, load)
    G_ref, H_ref = grasp_energy_derivatives(grasp, load)
    assert relative_error(G, G_ref) <= RTOL
    assert relative_error(H, H_ref) <= RTOL
    # the energy itself is additive
    eps = np.array([1e-4, -2e-4, 3e-3])
    total = grasp_energy(grasp, eps, load) if all(x.mode == "rolling" for x in grasp) else None
    if total is not None:
        parts = sum(contact_energy(x, eps) for x in grasp)
        assert total - parts == pytest.approx(-(np.array(load.force) @ (
            np.array([[math.cos(eps[2]), -math.sin(eps[2])], [math.sin(eps[2]), math.cos(eps[2])]])
            @ np.array(load.point) + eps[:2] - np.array(load.point))) - load.moment * eps[2], rel=1e-12)


@settings(max_examples=50)
@given(contact=contacts())
def test_numpy_and_casadi_evaluations_agree(contact):
    assume(well_conditioned(contact))
    sym = ca.SX.sym("q", 10)
    G, H = to_casadi(*contact_terms(*(sym[i] for i in range(10)), sliding=contact.mode == "sliding"))
    fn = ca.Function("GH", [sym], [G, H])
    args = [*contact.position, contact.angle, contact.object_curvature, contact.finger_curvature,
            *contact.stiffness, contact.stiffness_angle, *contact.force]
    G_ca, H_ca = (np.array(v) for v in fn(args))
    G_np, H_np = graspopt.contact_gradient_hessian(contact)
    assert relative_error(G_ca.ravel(), G_np) <= 1e-13
    assert relative_error(H_ca, H_np) <= 1e-13


def test_batched_numpy_evaluation_matches_single_contacts():
    rng = np.random.default_rng(3)
    n = 50
    args = [rng.uniform(-0.05, 0.05, n), rng.uniform(-0.05, 0.05, n), rng.uniform(-3, 3, n), rng.uniform(0, 20, n),
            rng.uniform(30, 90, n), rng.uniform(100, 900, n), rng.uniform(100, 900, n), rng.uniform(-3, 3, n),
            rng.uniform(-9, -1, n), np.zeros(n)]
    sliding = (np.arange(n) % 2).astype(float)
    G, H = to_numpy(*contact_terms(*args, sliding=sliding))
    assert G.shape == (n, 3) and H.shape == (n, 3, 3)
    for k in range(n):
        c = Contact(position=(args[0][k], args[1][k]), angle=args[2][k], object_curvature=args[3][k],
                    finger_curvature=args[4][k], stiffness=(args[5][k], args[6][k]), stiffness_angle=args[7][k],
                    force=(args[8][k], 0.0), mode="sliding" if sliding[k] else "rolling")
        Gk, Hk = graspopt.contact_gradient_hessian(c)
        assert relative_error(G[k], Gk) <= 1e-14 and relative_error(H[k], Hk) <= 1e-14


def test_contact_parameters_define_the_call_order_of_contact_terms():
    """The positional order of contact_terms is ContactParameters' field order, and contact_parameters(c) feeds
    it: the result equals the call with every argument by its own name from the Contact."""
    import inspect

    from graspopt.mechanics import ContactParameters, contact_parameters

    names = list(inspect.signature(contact_terms).parameters)[:10]
    assert names == ["px", "py", "theta", "kappa_o", "kappa_f", "sx", "sy", "phi", "fx", "fy"]
    assert len(ContactParameters._fields) == 10
    c = Contact(position=(0.02, -0.01), angle=1.0, object_curvature=12.0, finger_curvature=45.0,
                stiffness=(700.0, 250.0), stiffness_angle=2.5, force=(-3.0, 0.7))
    v = contact_parameters(c)
    assert (v.px, v.py, v.angle, v.object_curvature, v.finger_curvature) == (0.02, -0.01, 1.0, 12.0, 45.0)
    assert (v.stiffness_x, v.stiffness_y, v.stiffness_angle, v.force_x, v.force_y) == (700.0, 250.0, 2.5, -3.0, 0.7)
    by_name = contact_terms(px=0.02, py=-0.01, theta=1.0, kappa_o=12.0, kappa_f=45.0, sx=700.0, sy=250.0, phi=2.5,
                            fx=-3.0, fy=0.7)
    assert contact_terms(*v) == by_name


def test_sliding_margin_zero_is_energy_curvature_zero_without_a_warning():
    """s'22 = 0 exactly (found by Hypothesis): s_y = 50 N/m, phi = pi, f_x = -20 N, kappa_o = kappa_f = 5 1/m. By
    eq. (20) s'22 = s_22 + f_x kappa_o kappa_f / K with K = 10 1/m and s_22 = 50 N/m (phi = pi):
    50 - 20 * 25 / 10 = 0. The energy reference's U_ss = K^2 s'22 is then 0 and its H^fs (eq. (22)) has no finite
    value: it is returned as inf/nan (as the closed form's), not raised as a division warning."""
    contact = Contact(position=(0.0, 0.0), angle=0.0, object_curvature=5.0, finger_curvature=5.0,
                      stiffness=(50.0, 50.0), force=(-20.0, 0.0), stiffness_angle=math.pi, mode="sliding")
    assert graspopt.sliding_margin(contact) == pytest.approx(0.0, abs=1e-12)
    _, H_ref, U_ss = energy_derivatives(contact)
    assert abs(U_ss) <= 1e-10
    assert not np.all(np.isfinite(H_ref))
