"""The paper's closed-form derivatives and directions (graspopt.closed_forms) against CasADi AD of the mechanics
(graspopt.sensitivity; itself checked against the energy reference in test_sensitivity.py), and the properties
of the directions and null spaces."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import contacts
from hypothesis import assume, given, settings

import graspopt
from graspopt import Contact
from graspopt import closed_forms as cf
from graspopt.sensitivity import contact_sensitivities, contact_sensitivity

RTOL = 1e-8


def well_conditioned(contact, factor=1e-2):
    if contact.mode == "rolling":
        return True
    return abs(graspopt.sliding_margin(contact)) > factor * max(contact.stiffness)


def rel(a, b, floor=0.0):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b).max() / max(np.abs(b).max(), floor, 1e-300)


def natural_size(sens, name, contact):
    """Denominator floor for derivatives that vanish: 1e-6 |H| / (parameter scale), with |H| the larger of the
    contact's H and its rolling H (H^fs can cancel to much less than its terms)."""
    if name.endswith("curvature"):
        scale = contact.total_curvature
    elif name in ("stiffness_x", "stiffness_y"):
        scale = contact.stiffness[name == "stiffness_y"]
    elif name.startswith("force"):
        scale = abs(contact.force[0])
    elif name.endswith("angle"):
        scale = 1.0
    else:
        scale = 1.0 / max(abs(contact.object_curvature), abs(contact.finger_curvature), 10.0)
    H_rolling = graspopt.contact_gradient_hessian(contact.replace(mode="rolling"))[1]
    H_size = max(np.abs(sens.H).max(), np.abs(H_rolling).max())
    return 1e-6 * H_size / scale, 1e-6 * np.abs(sens.G).max() / scale


@settings(max_examples=300)
@given(contact=contacts())
def test_every_closed_form_equals_ad(contact):
    """(32)-(36), (40), (43), (47)-(50), (53)-(58), (59)-(64 regular), (68), (71)-(79 corrected), (80)-(81), and the
    stiffness-angle derivative (derived here), relative 1e-8."""
    assume(well_conditioned(contact))
    sens = contact_sensitivities(contact)
    for i, name in enumerate(sens.parameters):
        dG, dH = sens.get(name)
        dG_cf, dH_cf = cf.closed_form_sensitivity(contact, name)
        H_floor, G_floor = natural_size(sens, name, contact)
        assert rel(dG_cf, dG, G_floor) <= RTOL, name
        assert rel(dH_cf, dH, H_floor) <= RTOL, name
        margin = cf.closed_form_margin_sensitivity(contact, name)
        assert abs(margin - sens.d_sliding_margin[i]) <= RTOL * max(abs(sens.d_sliding_margin[i]),
                                                                     1e-6 * max(contact.stiffness)), name


@settings(max_examples=100)
@given(contact=contacts(mode="rolling"))
def test_sliding_closed_forms_of_a_rolling_contact_equal_ad_in_sliding_mode(contact):
    """The same contact differentiated in both modes (rolling has f_y; the sliding forms take f_y = 0)."""
    contact = contact.replace(force=(contact.force[0], 0.0))
    assume(well_conditioned(contact.replace(mode="sliding")))
    for mode in ("rolling", "sliding"):
        sens = contact_sensitivities(contact, mode=mode)
        for name in sens.parameters:
            dG, dH = sens.get(name)
            dG_cf, dH_cf = cf.closed_form_sensitivity(contact, name, mode=mode)
            H_floor, G_floor = natural_size(sens, name, contact)
            assert rel(dG_cf, dG, G_floor) <= RTOL and rel(dH_cf, dH, H_floor) <= RTOL, (mode, name)


def test_individual_forms_on_a_hand_checked_case():
    """Paper's setting phi = pi (^{Lf}R_{bf} = -I_2), contact on the x axis with R = -I, p = (l, 0). By hand:
    S_L = S, W = [R ; p x R] = [[-1, 0], [0, -1], [0, -l]], so X_1 = W Rot(pi) u1 = (1, 0, 0),
    X_2 = W Rot(pi) u2 = (0, 1, l), W S_L u2 = (0, -s_y, -s_y l), ^{L}p_o = -R^T p = (l, 0)."""
    l, sx, sy, fx, ko, kf = 0.03, 800.0, 300.0, -4.0, 10.0, 40.0
    c = Contact(position=(l, 0.0), angle=math.pi, object_curvature=ko, finger_curvature=kf, stiffness=(sx, sy),
                force=(fx, 0.0))
    X1, X2 = cf.stiffness_directions(c)
    assert np.allclose(X1, [1, 0, 0], atol=1e-15) and np.allclose(X2, [0, 1, l], atol=1e-15)
    K = ko + kf
    dfx, dfy = cf.dH_rolling_dforce(c)
    assert dfx[2, 2] == pytest.approx(l - 1 / K, rel=1e-14) and dfy[2, 2] == pytest.approx(0.0, abs=1e-17)
    assert cf.outside_in_margin(c) == pytest.approx(l - 1 / K, rel=1e-14)
    # X = W S_L u2 - (kappa_f f_x / K) v_z
    assert np.allclose(cf.friction_direction(c), [0, -sy, -sy * l - kf * fx / K], rtol=1e-14, atol=1e-12)
    assert cf.dsliding_margin_dforce_x(c) == pytest.approx(ko * kf / K, rel=1e-15)
    assert np.allclose(cf.dsliding_margin_dcurvatures(c), (kf**2 * fx / K**2, ko**2 * fx / K**2), rtol=1e-15)
    assert np.allclose(cf.dsliding_margin_dstiffness(c), (0.0, 1.0), atol=1e-15)
    assert np.allclose(cf.dH_rolling_dcurvature(c), np.diag([0, 0, fx / K**2]), rtol=1e-15, atol=0)


def test_misprint_62_sign():
    """(62 corrected): dH^fr/df_y = +(^{L}p_o . u2) v_z v_z^T. The printed minus would disagree with AD."""
    c = Contact(position=(0.01, 0.04), angle=0.3, object_curvature=5.0, finger_curvature=40.0, stiffness=(500, 300),
                force=(-3.0, 0.5))
    dH = contact_sensitivity(c, "force_y")[1]
    R = np.array([[math.cos(0.3), -math.sin(0.3)], [math.sin(0.3), math.cos(0.3)]])
    lpo2 = (-R.T @ np.array(c.position))[1]
    assert abs(lpo2) > 1e-3
    assert dH[2, 2] == pytest.approx(lpo2, rel=1e-13)


# ------------------------------------------------------------------------------------- directions, null spaces


@settings(max_examples=150)
@given(contact=contacts())
def test_rank_one_derivatives_factor_through_their_directions(contact):
    """(35)-(36), (40)-(41), (48)-(50), (54)-(57): each derivative is (coefficient) d d^T for the stated
    direction d, and the null-space bases (Y, Z) annihilate it."""
    assume(well_conditioned(contact))
    sliding = contact.replace(force=(contact.force[0], 0.0), mode="sliding")
    assume(well_conditioned(sliding))
    X1, X2 = cf.stiffness_directions(contact)
    X = cf.friction_direction(sliding)
    K, s22 = sliding.total_curvature, graspopt.sliding_margin(sliding)
    # (derivative, direction d, coefficient, natural size of d: a d below 1e-9 of it is a vanishing derivative)
    pairs = [(cf.dH_rolling_dstiffness(contact)[0], X1, 1.0, 1.0),
             (cf.dH_rolling_dstiffness(contact)[1], X2, 1.0, 1.0)]
    a, b = cf.sliding_stiffness_directions(sliding)
    dsx, dsy = cf.dH_sliding_dstiffness(sliding)
    ref = 1.0 + np.linalg.norm(X) / abs(s22)
    pairs += [(dsx, a, 1.0, ref), (dsy, b, 1.0, ref)]
    Q = cf.sliding_curvature_direction(sliding)
    pairs.append((cf.dH_sliding_dobject_curvature(sliding), Q, sliding.force[0],
                  (abs(sliding.finger_curvature) * np.linalg.norm(X) + abs(s22)) / (K * abs(s22))))
    d40 = sliding.object_curvature * X + s22 * np.array([0, 0, 1.0])
    pairs.append((cf.dH_sliding_dfinger_curvature(sliding), d40, sliding.force[0] / (K * s22) ** 2,
                  abs(sliding.object_curvature) * np.linalg.norm(X) + abs(s22)))
    for M, d, coef, size_d in pairs:
        assert rel(M, coef * np.outer(d, d), 1e-12 * abs(coef) * size_d**2) <= 1e-12
        if np.linalg.norm(d) < 1e-9 * size_d:
            continue
        Y, Z = cf.null_space_basis(d)
        size = max(np.abs(M).max(), 1e-300)
        assert np.abs(M @ Y).max() <= 1e-9 * size * np.linalg.norm(Y)
        assert np.abs(M @ Z).max() <= 1e-9 * size * np.linalg.norm(Z)
        assert np.linalg.matrix_rank(np.column_stack([Y, Z])) == 2


@settings(max_examples=150)
@given(contact=contacts())
def test_printed_null_space_forms_equal_the_cross_product_definitions(contact):
    """(51), (52), (39)/(88), (42) as printed (explicit forms) against v_z x X and X x Y of their directions;
    (52)'s printed Z is the negative of X_2 x Y_2 (same null space)."""
    (Y1, Z1), (Y2, Z2) = cf.stiffness_null_spaces(contact)
    X1, X2 = cf.stiffness_directions(contact)
    for X, Y, Z in ((X1, Y1, Z1), (X2, Y2, Z2)):
        assert rel(Y, np.cross([0, 0, 1.0], X)) <= 1e-14
        assert rel(Z, np.cross(X, Y), 1.0) <= 1e-13
    # printed (52): Z_2 = -[^oR_bf u2 (^{L}p_o^T Rot(phi) u1) ; 1]
    R = np.array([[math.cos(contact.angle), -math.sin(contact.angle)],
                  [math.sin(contact.angle), math.cos(contact.angle)]])
    P = np.array([[math.cos(contact.stiffness_angle), -math.sin(contact.stiffness_angle)],
                  [math.sin(contact.stiffness_angle), math.cos(contact.stiffness_angle)]])
    lpo = -R.T @ np.array(contact.position)
    printed_Z2 = -np.append((R @ P)[:, 1] * (lpo @ P[:, 0]), 1.0)
    assert rel(printed_Z2, -Z2, 1.0) <= 1e-13
    s = contact.replace(force=(contact.force[0], 0.0), mode="sliding")
    assume(well_conditioned(s))
    if s.finger_curvature != 0:
        Y, Z = cf.object_curvature_null_space(s)
        Xkf = cf.finger_centre_direction(s)
        assert rel(Y, np.cross([0, 0, 1.0], Xkf)) <= 1e-13
        assert rel(Z, np.cross(Xkf, Y), 1e-9 * np.abs(Z).max()) <= 1e-9
        # (36): Q = kappa_f X_kf / (K s'22)
        K, s22 = s.total_curvature, graspopt.sliding_margin(s)
        assert rel(cf.sliding_curvature_direction(s), s.finger_curvature * Xkf / (K * s22)) <= 1e-9
    if s.object_curvature != 0:
        Y, Z = cf.finger_curvature_null_space(s)
        Xko = cf.object_centre_direction(s)
        assert rel(Y, np.cross([0, 0, 1.0], Xko)) <= 1e-13
        assert rel(Z, np.cross(Xko, Y), 1e-9 * np.abs(Z).max()) <= 1e-9
        # (40) as printed: f_x kappa_o^2 X_ko X_ko^T / (K s'22)^2
        K, s22 = s.total_curvature, graspopt.sliding_margin(s)
        printed = s.force[0] * s.object_curvature**2 * np.outer(Xko, Xko) / (K * s22) ** 2
        assert rel(printed, cf.dH_sliding_dfinger_curvature(s)) <= 1e-9
        # (77), second line (curvature-centre form) against AD
        dH = contact_sensitivity(s, "frame_x")[1]
        assert rel(cf.dH_sliding_dframe_x_centres(s), dH, 1e-9 * np.abs(dH).max()) <= 1e-8


def test_zero_curvature_null_spaces_fall_back_to_translations():
    """At kappa_f = 0 the direction (36) is parallel to v_z; at kappa_o = 0 so is (40)'s: null space (v_x, v_y)."""
    base = dict(position=(0.02, 0.01), angle=0.5, stiffness=(500, 300), force=(-2.0, 0.0), mode="sliding")
    flat_tip = Contact(object_curvature=20.0, finger_curvature=0.0, **base)
    Q = cf.sliding_curvature_direction(flat_tip)
    assert np.allclose(Q[:2], 0, atol=0) and Q[2] == pytest.approx(-1 / 20.0)
    Y, Z = cf.null_space_basis(Q)
    assert np.array_equal(Y, [1, 0, 0]) and np.array_equal(Z, [0, 1, 0])
    with pytest.raises(graspopt.GraspInputError, match="kappa_f != 0"):
        cf.object_curvature_null_space(flat_tip)
    flat_object = Contact(object_curvature=0.0, finger_curvature=20.0, **base)
    M = cf.dH_sliding_dfinger_curvature(flat_object)
    assert np.allclose(M, np.diag([0, 0, -2.0 / 20.0**2]), rtol=1e-14, atol=0)
    with pytest.raises(graspopt.GraspInputError, match="kappa_o != 0"):
        cf.finger_curvature_null_space(flat_object)


@settings(max_examples=150)
@given(contact=contacts(mode="rolling"))
def test_frame_x_split_72_definiteness_and_73(contact):
    """(72) = first + second with first NSD and second PSD (f_x < 0; docs/conventions.md corrects the paper's text), and
    (73) is the first term's direction."""
    first, second, d73 = cf.frame_x_split(contact)
    dx = cf.dH_rolling_dframe(contact)[0]
    assert rel(first + second, dx, 1e-12 * np.abs(first).max()) <= 1e-9
    size = max(np.abs(first).max(), np.abs(second).max())
    assert np.linalg.eigvalsh(first)[-1] <= 1e-10 * size
    assert np.linalg.eigvalsh(second)[0] >= -1e-10 * size
    assert rel(first, np.outer(d73, d73) / contact.force[0]) <= 1e-12


def test_frame_x_quadratic_form_vanishes_on_span_vx_vy_but_they_are_not_kernel_vectors():
    """docs/conventions.md on (72) with phi = pi: v_x, v_y make the quadratic form vanish on their span, but (72)
    maps them to nonzero vectors (they are not in its null space)."""
    c = Contact(position=(0.03, 0.01), angle=math.pi, object_curvature=10.0, finger_curvature=40.0,
                stiffness=(800, 300), force=(-3.0, 0.4))
    dx = cf.dH_rolling_dframe(c)[0]
    for v in (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([1.0, 1.0, 0])):
        assert abs(v @ dx @ v) <= 1e-12 * np.abs(dx).max()
    assert np.abs(dx @ [0, 1.0, 0]).max() > 1.0  # = -s_y v_z -...: not a kernel vector


@settings(max_examples=60)
@given(a=contacts(mode="sliding"), b=contacts(mode="sliding"), c=contacts(mode="sliding"))
def test_grasp_friction_difference_28_29(a, b, c):
    """(28)-(29): H^fd of the grasp = X_Lf S'22^-1 X_Lf^T = sum of the per-finger H^fr - H^fs (mechanics)."""
    grasp = [a, b, c]
    assume(all(well_conditioned(x) for x in grasp))
    H_fd, Xs, sp = cf.grasp_friction_difference(grasp)
    H_r = graspopt.grasp_gradient_hessian([x.replace(mode="rolling") for x in grasp])[1]
    H_s = graspopt.grasp_gradient_hessian(grasp)[1]
    assert Xs.shape == (3, 3) and sp.shape == (3,)
    assert rel(H_fd, H_r - H_s, 1e-9 * np.abs(H_r).max()) <= 1e-7


def test_two_finger_example_31():
    """(30)-(31) corrected: X_Lf columns (0, -+s_y, -kappa_f f_x/K - s_y l_x); H^fd null space v_x."""
    ko, kf, sx, sy, fx, lx = 20.0, 50.0, 900.0, 400.0, -3.0, 0.04
    common = dict(object_curvature=ko, finger_curvature=kf, stiffness=(sx, sy), force=(fx, 0.0), mode="sliding")
    grasp = [Contact(position=(lx, 0.0), angle=math.pi, **common), Contact(position=(-lx, 0.0), angle=0.0, **common)]
    _, Xs, _ = cf.grasp_friction_difference(grasp)
    K = ko + kf
    bottom = -kf * fx / K - sy * lx
    assert np.allclose(Xs, [[0, 0], [-sy, sy], [bottom, bottom]], rtol=1e-14, atol=1e-12)


def test_closed_form_input_errors():
    c = Contact(position=(0.02, 0.01), angle=0.5, object_curvature=5.0, finger_curvature=20.0, stiffness=(5, 3),
                force=(-2.0, 0.4))
    with pytest.raises(graspopt.GraspInputError, match="f_y = 0"):
        cf.dH_sliding_dforce_x(c)
    with pytest.raises(graspopt.GraspInputError, match="contact"):
        cf.friction_direction((0, 0))
    with pytest.raises(graspopt.GraspInputError, match="parameter"):
        cf.closed_form_sensitivity(c, "stiffness")
    with pytest.raises(graspopt.GraspInputError, match="parameter"):
        cf.closed_form_margin_sensitivity(c, "nope")
