"""Sensitivities by AD (graspopt.sensitivity) against finite differences of the energy reference, the meaning
of every parameter, eigenvalue sensitivities, and the paper's conclusions as properties over random grasps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import contacts
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

import graspopt
from graspopt import Contact, Load
from graspopt.closed_forms import friction_null_space, outside_in_margin
from graspopt.energy import energy_derivatives
from graspopt.sensitivity import (
    LOAD_PARAMETERS,
    PARAMETERS,
    contact_parameters,
    contact_sensitivities,
    contact_sensitivity,
    deviated_contact,
    grasp_sensitivities,
    perturbed_contact,
)
from graspopt.shapes import Circle, Ellipse


def well_conditioned(contact, factor=1e-2):
    """Sliding contacts with s'22 near 0 make H^fs blow up (1/s'22); keep them away from it."""
    if contact.mode == "rolling":
        return True
    return abs(graspopt.sliding_margin(contact)) > factor * max(contact.stiffness)


def parameter_scale(contact, name):
    """Natural size of a parameter (sets the finite-difference step and the error's denominator)."""
    if name.endswith("curvature"):
        return contact.total_curvature
    if name in ("stiffness_x", "stiffness_y"):
        return contact.stiffness[name == "stiffness_y"]
    if name.startswith("force"):
        return abs(contact.force[0])
    if name.endswith("angle"):
        return 1.0
    return 1.0 / max(abs(contact.object_curvature), abs(contact.finger_curvature), 10.0)  # lengths (m)


def energy_fd(contact, name, h):
    """Central difference of the energy reference's (G, H) over an exactly perturbed contact."""
    Gp, Hp, _ = energy_derivatives(perturbed_contact(contact, name, h))
    Gm, Hm, _ = energy_derivatives(perturbed_contact(contact, name, -h))
    return (Gp - Gm) / (2 * h), (Hp - Hm) / (2 * h)


def richardson_fd(contact, name, h):
    """Two Richardson steps over three central differences (h, h/2, h/4): truncation O(h^6). (One step, O(h^4),
    left 1.04e-8 of truncation error in dH/dkappa_o of a sliding contact whose eq. (20) denominator is small,
    s_22 + kappa_o kappa_f / (kappa_o + kappa_f) f_x = 9.25 of s_22 = 50 N/m; two steps leave 7e-14 there.)"""
    D1, D2, D4 = (energy_fd(contact, name, h / k) for k in (1, 2, 4))
    R1 = [(4 * b - a) / 3 for a, b in zip(D1, D2, strict=True)]  # O(h^4), steps h and h/2
    R2 = [(4 * b - a) / 3 for a, b in zip(D2, D4, strict=True)]  # O(h^4), steps h/2 and h/4
    return tuple((16 * b - a) / 15 for a, b in zip(R1, R2, strict=True))


def test_richardson_reference_by_hand():
    """The extrapolation on a function with known derivatives: for f(k) = exp(k) the O(h^6) combination of central
    differences at k = 0.3, h = 0.1 is within 1e-10 of exp(0.3) (one Richardson step: ~2e-7)."""
    import math

    def central(h):
        return (math.exp(0.3 + h) - math.exp(0.3 - h)) / (2 * h)

    r1 = (4 * central(0.05) - central(0.1)) / 3
    r2 = (4 * central(0.025) - central(0.05)) / 3
    assert abs((16 * r2 - r1) / 15 - math.exp(0.3)) <= 1e-10 * math.exp(0.3)
    assert abs(r1 - math.exp(0.3)) > 1e-8  # the one-step combination alone is not that accurate


def scaled_error(approx, exact, value, scale):
    """max |approx - exact| relative to the derivative's natural size max(|exact|, |value| / scale)."""
    return np.abs(approx - exact).max() / (np.abs(exact).max() + np.abs(value).max() / scale)


@settings(max_examples=150)
@given(contact=contacts())
@example(contact=Contact(position=(0.0, 0.0), angle=0.0, object_curvature=3.0, finger_curvature=98.0,
                         stiffness=(50.0, 50.0), force=(-14.0, 0.0), stiffness_angle=math.pi, mode="sliding"))
def test_ad_equals_finite_differences_of_energy_reference(contact):
    """Every parameter, both modes: AD of the closed forms equals Richardson central differences of the
    independent energy reference (the perturbed contacts are built exactly, so this also checks that the AD
    parameterization of frames and locations is the one documented)."""
    assume(well_conditioned(contact))
    sens = contact_sensitivities(contact)
    H_rolling = graspopt.contact_gradient_hessian(contact.replace(mode="rolling"))[1]
    H_size = max(np.abs(sens.H).max(), np.abs(H_rolling).max())
    for name in sens.parameters:
        scale = parameter_scale(contact, name)
        G_fd, H_fd = richardson_fd(contact, name, 1e-4 * scale)
        dG, dH = sens.get(name)
        assert scaled_error(G_fd, dG, sens.G, scale) <= 1e-8, name
        assert scaled_error(H_fd, dH, H_size, scale) <= 1e-8, name


@pytest.mark.parametrize("mode", ["rolling", "sliding"])
def test_finite_difference_step_study(mode):
    """Step study of the plain central difference: the error falls like h^2 (factor ~100 per decade) over
    several decades, so the agreement with AD is convergence, not coincidence."""
    contact = Contact(position=(0.03, -0.012), angle=2.2, object_curvature=15.0, finger_curvature=60.0,
                      stiffness=(900.0, 350.0), stiffness_angle=2.7, force=(-4.0, 0.0 if mode == "sliding" else 1.1),
                      mode=mode)
    sens = contact_sensitivities(contact)
    for name in sens.parameters:
        scale = parameter_scale(contact, name)
        dG, dH = sens.get(name)
        errors = []
        for h in (1e-1, 1e-2, 1e-3):
            _, H_fd = energy_fd(contact, name, h * scale)
            errors.append(scaled_error(H_fd, dH, sens.H, scale))
        if errors[0] < 1e-12:  # H linear in this parameter: central differences are exact
            assert max(errors) < 1e-11, (name, errors)
            continue
        assert errors[1] < errors[0] / 30 and errors[2] < errors[1] / 30, (name, errors)
        assert errors[2] < 1e-6, (name, errors)


def test_public_api_shapes_names_and_errors():
    c = Contact(position=(0.02, 0.01), angle=0.4, object_curvature=5.0, finger_curvature=40.0, stiffness=(500, 200),
                force=(-2.0, 0.3))
    for name in PARAMETERS:
        dG, dH = graspopt.sensitivity.contact_sensitivity(c, name)
        assert isinstance(dG, np.ndarray) and dG.shape == (3,) and dH.shape == (3, 3)
    assert contact_parameters(c) == PARAMETERS
    assert "force_y" not in contact_parameters(c, "sliding")
    with pytest.raises(graspopt.GraspInputError, match="parameter.*unknown contact parameter"):
        contact_sensitivity(c, "stiffness")
    sliding = c.replace(force=(-2.0, 0.0), mode="sliding")
    with pytest.raises(graspopt.GraspInputError, match="force_y is not a parameter"):
        contact_sensitivity(sliding, "force_y")
    with pytest.raises(graspopt.GraspInputError, match="contact"):
        contact_sensitivity("not a contact", "force_x")
    with pytest.raises(graspopt.GraspInputError, match="sliding"):  # mode override needs f_y = 0
        contact_sensitivity(c, "force_x", mode="sliding")


def test_mode_override_uses_the_sliding_hessian():
    c = Contact(position=(0.02, 0.01), angle=0.4, object_curvature=5.0, finger_curvature=40.0, stiffness=(500, 200),
                force=(-2.0, 0.0))
    dG_r, dH_r = contact_sensitivity(c, "stiffness_y")
    dG_s, dH_s = contact_sensitivity(c, "stiffness_y", mode="sliding")
    _, dH_ref = contact_sensitivity(c.replace(mode="sliding"), "stiffness_y")
    assert np.array_equal(dH_s, dH_ref) and not np.allclose(dH_r, dH_s)


# ------------------------------------------------------------------------------------- meaning of parameters


def test_location_object_moves_along_the_object_circle():
    """On a circular object, deviated_contact(location_object=a) is the shape's own contact frame at the
    arc a further counter-clockwise (t + a/r): an independent check of (3)/(80) and its sign."""
    r, t = 0.04, 0.7
    shape = Circle(radius=r)
    p, angle, kappa = shape.contact_frame(t)
    c = Contact(position=p, angle=angle, object_curvature=kappa, finger_curvature=50.0, stiffness=(500, 300),
                force=(-2.0, 0.0))
    for a in (1e-3, -5e-3, 0.02):
        moved = deviated_contact(c, location_object=a)
        p2, angle2, _ = shape.contact_frame(t + a / r)
        assert np.allclose(moved.position, p2, rtol=0, atol=1e-15)
        assert math.isclose(math.remainder(moved.angle - angle2, 2 * math.pi), 0.0, abs_tol=1e-14)


def test_location_object_derivative_follows_a_general_shape():
    """On an ellipse (varying curvature) the first-order motion is along the unit tangent, turning at kappa_o."""
    shape = Ellipse(semi_axes=(0.05, 0.03))
    t, h = 1.1, 1e-6
    p, angle, kappa = shape.contact_frame(t)
    c = Contact(position=p, angle=angle, object_curvature=kappa, finger_curvature=50.0, stiffness=(500, 300),
                force=(-2.0, 0.0))
    tangent = np.asarray(shape.tangent(t), float).ravel()
    ds = np.linalg.norm(tangent)
    moved = deviated_contact(c, location_object=h * ds)
    p2, angle2, _ = shape.contact_frame(t + h)
    assert np.allclose(moved.position, p2, rtol=0, atol=1e-12 * ds)  # second order: kappa' h^2
    assert abs(moved.angle - angle2) <= 1e-9


def test_location_finger_moves_along_the_fingertip():
    """a_f > 0 moves the contact point counter-clockwise around the fingertip's centre (forward along the tip,
    docs/conventions.md (81)); the frame's x axis stays the tip's outward normal."""
    rf = 0.01
    c = Contact(position=(0.03, 0.02), angle=2.0, object_curvature=10.0, finger_curvature=1 / rf,
                stiffness=(500, 300), force=(-2.0, 0.0))
    R = np.array([[math.cos(c.angle), -math.sin(c.angle)], [math.sin(c.angle), math.cos(c.angle)]])
    centre = np.array(c.position) - rf * R[:, 0]
    for a in (1e-3, -4e-3):
        moved = deviated_contact(c, location_finger=a)
        radial = np.array(moved.position) - centre
        assert math.isclose(np.linalg.norm(radial), rf, rel_tol=1e-13)
        assert math.isclose(math.atan2(radial[1], radial[0]), math.remainder(c.angle + a / rf, 2 * math.pi),
                            abs_tol=1e-13)
        assert math.isclose(moved.angle, c.angle + a / rf, abs_tol=1e-14)


def test_frame_deviation_is_expressed_in_the_object_frame_axes():
    """(69)-(70): x_Lo moves along the object's outward normal (-R u1), y_Lo along L_o's y axis (-R u2), zeta_Lo
    turns both frames about the contact point."""
    c = Contact(position=(0.03, 0.02), angle=2.0, object_curvature=10.0, finger_curvature=50.0,
                stiffness=(500, 300), force=(-2.0, 0.0))
    R = np.array([[math.cos(c.angle), -math.sin(c.angle)], [math.sin(c.angle), math.cos(c.angle)]])
    p = np.array(c.position)
    assert np.allclose(deviated_contact(c, frame_x=1e-3).position, p - 1e-3 * R[:, 0], atol=1e-17)
    assert np.allclose(deviated_contact(c, frame_y=1e-3).position, p - 1e-3 * R[:, 1], atol=1e-17)
    turned = deviated_contact(c, frame_angle=0.1)
    assert np.allclose(turned.position, p, atol=0) and math.isclose(turned.angle, c.angle + 0.1)
    # the deviation translates in L_o's axes BEFORE turning (A_trans then A_rot)
    both = deviated_contact(c, frame_x=1e-3, frame_angle=0.1)
    assert np.allclose(both.position, p - 1e-3 * R[:, 0], atol=1e-17)


def test_force_is_held_in_the_contact_frame_and_stiffness_frame_turns_with_it():
    """For frame deviations only the frame moves: G = W f_L with f_L fixed (71), so at f_y = 0 the force
    turns with the normal: dG/dzeta_Lo = W Omega f_L."""
    c = Contact(position=(0.03, 0.0), angle=math.pi, object_curvature=0.0, finger_curvature=50.0,
                stiffness=(500, 300), force=(-2.0, 0.0))
    dG, _ = contact_sensitivity(c, "frame_angle")
    # R = -I: W Omega f_L = [R Omega f ; p x R Omega f], Omega f = (0, -2), R Omega f = (0, 2), p x (0, 2) = 0.06
    assert np.allclose(dG, [0.0, 2.0, 0.06], rtol=0, atol=1e-15)


def test_location_derivatives_are_the_printed_combinations():
    """(80) as printed; (81) with our sign convention (location_finger forward along the finger), the negative of
    the printed (81) combination."""
    c = Contact(position=(0.02, -0.01), angle=1.0, object_curvature=12.0, finger_curvature=45.0,
                stiffness=(700, 250), stiffness_angle=2.5, force=(-3.0, 0.7))
    for mode_contact in (c, c.replace(force=(-3.0, 0.0), mode="sliding")):
        s = contact_sensitivities(mode_contact)
        gy, hy = s.get("frame_y")
        gz, hz = s.get("frame_angle")
        go, ho = s.get("location_object")
        gf, hf = s.get("location_finger")
        assert np.allclose(go, gy + 12.0 * gz, rtol=1e-13, atol=1e-15)
        assert np.allclose(ho, hy + 12.0 * hz, rtol=1e-13, atol=1e-12)
        assert np.allclose(gf, -gy + 45.0 * gz, rtol=1e-13, atol=1e-15)
        assert np.allclose(hf, -hy + 45.0 * hz, rtol=1e-13, atol=1e-12)


# ------------------------------------------------------------------------------------- grasp / eigenvalues


def three_finger_grasp():
    shape = Ellipse(semi_axes=(0.05, 0.03))
    out = []
    for t, mode, s, fy in ((0.2, "rolling", (900, 400), 0.3), (2.3, "sliding", (700, 500), 0.0),
                           (4.1, "rolling", (1100, 300), -0.2)):
        p, angle, kappa = shape.contact_frame(t)
        out.append(Contact(position=p, angle=angle, object_curvature=kappa, finger_curvature=80.0, stiffness=s,
                           stiffness_angle=math.pi + 0.2 * t, force=(-3.0, fy), mode=mode))
    return out


def test_grasp_sensitivities_are_sums_and_load_rows_match_hand_derivation():
    grasp = three_finger_grasp()
    load = Load(force=(0.3, -1.9), point=(0.01, 0.02), moment=0.004)
    sens = grasp_sensitivities(grasp, load)
    G, H = graspopt.grasp_gradient_hessian(grasp, load)
    assert np.allclose(sens.G, G, rtol=0, atol=1e-14) and np.allclose(sens.H, H, rtol=0, atol=1e-11)
    for k, c in enumerate(grasp):
        cs = contact_sensitivities(c)
        for name in cs.parameters:
            i = sens.index(f"fingers[{k}].{name}")
            assert sens.labels[i] == f"fingers[{k}].{name}"  # the key-path spelling of the problem files
            assert sens.index(f"finger[{k}].{name}") == i  # the older spelling names the same row
            assert np.array_equal(sens.dG[i], cs.get(name)[0]) and np.array_equal(sens.dH[i], cs.get(name)[1])
    assert len(sens.labels) == 12 + 11 + 12 + len(LOAD_PARAMETERS)
    # G_e = -(F_x, F_y, q x F + M), H_e = (F . q) v_z v_z^T, differentiated by hand
    Fx, Fy = load.force
    qx, qy = load.point
    expected = {
        "load.force_x": ([-1, 0, qy], qx), "load.force_y": ([0, -1, -qx], qy), "load.point_x": ([0, 0, -Fy], Fx),
        "load.point_y": ([0, 0, Fx], Fy), "load.moment": ([0, 0, -1], 0.0),
    }
    for label, (dG, dH33) in expected.items():
        i = sens.index(label)
        assert np.allclose(sens.dG[i], dG, rtol=0, atol=1e-15)
        assert np.allclose(sens.dH[i], np.diag([0, 0, dH33]), rtol=0, atol=1e-15)


def test_eigenvalue_sensitivities_equal_finite_differences_of_exact_eigenvalues():
    grasp = three_finger_grasp()
    load = Load(force=(0.0, -1.962), point=(0.0, 0.01))
    L = 0.04
    sens = grasp_sensitivities(grasp, load, characteristic_length=L)
    assert not sens.repeated.any()
    D = np.diag([1, 1, 1 / L])

    def eigs(cs):
        H = graspopt.grasp_gradient_hessian(cs, load)[1]
        return np.linalg.eigvalsh(D @ H @ D)

    for i, (k, name) in enumerate(zip(sens.fingers, sens.names, strict=True)):
        if k < 0:
            continue
        h = 1e-4 * parameter_scale(grasp[k], name)
        plus = [perturbed_contact(c, name, h) if j == k else c for j, c in enumerate(grasp)]
        minus = [perturbed_contact(c, name, -h) if j == k else c for j, c in enumerate(grasp)]
        fd = (eigs(plus) - eigs(minus)) / (2 * h)
        assert np.allclose(fd, sens.d_eigenvalues[i], rtol=1e-6, atol=1e-7 * np.abs(sens.eigenvalues).max()
                           / parameter_scale(grasp[k], name)), name
        assert sens.d_min_eigenvalue_up[i] == pytest.approx(sens.d_eigenvalues[i, 0], rel=1e-10, abs=1e-12)
        assert sens.d_min_eigenvalue_down[i] == pytest.approx(sens.d_eigenvalues[i, 0], rel=1e-10, abs=1e-12)


def test_repeated_minimum_eigenvalue_is_flagged_with_one_sided_derivatives():
    """Block between two hemispherical tips (docs/conventions.md worked check):
    H = diag(2 s_x, 2 s_y, 2 s_y w^2 + 2 f (r - w)).
    With s_x = s_y = s and L_c = w: D H D = diag(2s, 2s, 2s + 2 f (r - w)/w^2). With r > w, lambda_min = 2s is
    double (x and y). dH/ds_x of finger 0 is X_1 X_1^T with X_1 = W Rot(pi) u1 = (1, 0, 0): it moves only the x
    eigenvalue, so the cluster-projected derivative is diag(1, 0): up = 0 (raising s_x leaves y at 2s), down = 1
    (lowering s_x by h lowers lambda_min by h)."""
    w, r, s, f = 0.03, 0.05, 400.0, 3.0
    common = dict(object_curvature=0.0, finger_curvature=1 / r, stiffness=(s, s), force=(-f, 0.0))
    grasp = [Contact(position=(w, 0.0), angle=math.pi, **common), Contact(position=(-w, 0.0), angle=0.0, **common)]
    sens = grasp_sensitivities(grasp, characteristic_length=w)
    assert np.allclose(sens.eigenvalues[:2], 2 * s) and sens.repeated[0] and sens.repeated[1]
    assert not sens.repeated[2] and sens.min_eigenvalue_repeated
    assert np.all(np.isnan(sens.d_eigenvalues[:, :2]))
    i = sens.index("fingers[0].stiffness_x")
    # d(D H D)/ds_x of finger 0 = X_1 X_1^T with X_1 = W Rot(pi) u1 = (1, 0, 0): moves only the x eigenvalue
    assert sens.d_min_eigenvalue_up[i] == pytest.approx(0.0, abs=1e-12)
    assert sens.d_min_eigenvalue_down[i] == pytest.approx(1.0, rel=1e-12)
    assert sens.min_eigenvalue_gain[i] == pytest.approx(1.0, rel=1e-12)
    # check the one-sided claims against exact eigenvalues
    for h, expected in ((1.0, 0.0), (-1.0, -1.0)):
        moved = [perturbed_contact(grasp[0], "stiffness_x", h), grasp[1]]
        H = graspopt.grasp_gradient_hessian(moved)[1]
        lam = np.linalg.eigvalsh(np.diag([1, 1, 1 / w]) @ H @ np.diag([1, 1, 1 / w]))[0]
        assert lam - 2 * s == pytest.approx(expected, abs=1e-9)


def test_sensitivity_input_errors():
    with pytest.raises(graspopt.GraspInputError, match=r"contacts\[0\]"):
        grasp_sensitivities(["x"])
    c = three_finger_grasp()[0]
    with pytest.raises(graspopt.GraspInputError, match="characteristic_length"):
        grasp_sensitivities([c], characteristic_length=-1.0)
    with pytest.raises(graspopt.GraspInputError, match="load"):
        grasp_sensitivities([c], load=(0, 1))
    with pytest.raises(graspopt.GraspInputError, match="label"):
        grasp_sensitivities([c]).index("finger[3].force_x")
    with pytest.raises(graspopt.GraspInputError, match="force"):  # perturbation that makes the finger pull
        perturbed_contact(c, "force_x", 10.0)


# ------------------------------------------------------------------------------------- the paper's conclusions


def nonzero_part(M):
    return max(np.abs(M).max(), 1e-300)


@settings(max_examples=150)
@given(contact=contacts(mode="sliding"))
def test_rolling_minus_sliding_is_psd_with_null_space_26(contact):
    """Section III.A: H^fr - H^fs is PSD when s'22 > 0 (rolling enhances stability), rank one, and (26)'s Y, Z
    span its null space."""
    s22 = graspopt.sliding_margin(contact)
    assume(s22 > 1e-2 * max(contact.stiffness))
    H_r = graspopt.contact_gradient_hessian(contact.replace(mode="rolling"))[1]
    H_s = graspopt.contact_gradient_hessian(contact)[1]
    H_fd = H_r - H_s
    w = np.linalg.eigvalsh(H_fd)
    assert w[0] >= -1e-10 * nonzero_part(H_fd)
    Y, Z = friction_null_space(contact)
    assert np.linalg.matrix_rank(np.column_stack([Y, Z]), tol=1e-9 * max(np.linalg.norm(Y), np.linalg.norm(Z))) == 2
    for v in (Y, Z):
        assert np.abs(H_fd @ v).max() <= 1e-9 * nonzero_part(H_fd) * np.linalg.norm(v)


@settings(max_examples=150)
@given(contact=contacts())
def test_stiffness_derivatives_psd_curvature_derivatives_nsd_in_both_modes(contact):
    """(48)-(49), (54), (56): dH/ds PSD; (33), (35), (40): dH/dkappa NSD — rolling and sliding alike (AD)."""
    assume(well_conditioned(contact))
    sens = contact_sensitivities(contact)
    for name, sign in (("stiffness_x", 1), ("stiffness_y", 1), ("object_curvature", -1), ("finger_curvature", -1)):
        dH = sens.get(name)[1]
        size = max(np.abs(dH).max(), np.abs(sens.H).max() / parameter_scale(contact, name))
        w = np.linalg.eigvalsh(sign * dH)
        assert w[0] >= -1e-10 * size, (name, w)
        assert w[1] <= 1e-10 * size  # all of them are rank one


@settings(max_examples=150)
@given(contact=contacts())
def test_sliding_margin_falls_with_curvature_and_rises_with_stiffness(contact):
    """(43): ds'22/dkappa <= 0; (58): ds'22/ds >= 0 (AD)."""
    sens = contact_sensitivities(contact)
    d = dict(zip(sens.parameters, sens.d_sliding_margin, strict=True))
    assert d["object_curvature"] <= 0 and d["finger_curvature"] <= 0
    assert d["stiffness_x"] >= 0 and d["stiffness_y"] >= 0


@settings(max_examples=150)
@given(contact=contacts(mode="rolling"))
def test_condition_61_decides_the_sign_of_60(contact):
    """(60): dH^fr/df_x = (^{L}p_o . u1 - 1/K) v_z v_z^T is PSD exactly when (61) holds."""
    margin = outside_in_margin(contact)
    assume(abs(margin) > 1e-9)
    dH = contact_sensitivity(contact, "force_x")[1]
    assert np.abs(dH - np.diag([0.0, 0.0, dH[2, 2]])).max() <= 1e-12 * abs(dH[2, 2])
    assert (dH[2, 2] > 0) == (margin > 0)
    assert np.linalg.eigvalsh(math.copysign(1, margin) * dH)[0] >= 0


@settings(max_examples=100)
@given(t=st.floats(1e2, 1e6), c=st.floats(0.5, 50.0), s22=st.floats(10.0, 5000.0), fx=st.floats(-20.0, -0.05),
       ratio=st.floats(0.1, 10.0))
def test_limits_44_45(t, c, s22, fx, ratio):
    """(44): kappa_o, kappa_f -> +inf gives s'22 -> -inf; (45): opposite infinities give +inf.

    Along kappa_o = t, kappa_f = ratio t: s'22 = s_22 + t ratio/(1 + ratio) f_x <= s_22 - t min(1, ratio)/2 |f_x|.
    Along kappa_o = t, kappa_f = c - t (K = c > 0): kappa_o kappa_f / K = t (c - t)/c, so for t > c
    s'22 = s_22 + t (t - c)/c |f_x| >= s_22 + (t - c) |f_x| — both bounds grow without limit in t."""
    phi = math.pi / 2  # s_22 = s_x with phi = pi/2; use s_x = s22, s_y arbitrary
    rising = dict(stiffness=(s22, 100.0), stiffness_angle=phi, force=(fx, 0.0), position=(0.0, 0.0), angle=0.0)
    a = Contact(object_curvature=t, finger_curvature=ratio * t, **rising)
    assert graspopt.sliding_margin(a) <= s22 - t * min(1.0, ratio) / 2 * abs(fx) * (1 - 1e-12)
    assume(t > 2 * c)
    for ko, kf in ((t, c - t), (c - t, t)):
        b = Contact(object_curvature=ko, finger_curvature=kf, **rising)
        assert graspopt.sliding_margin(b) >= s22 + (t - c) * abs(fx) * (1 - 1e-6)


@settings(max_examples=60)
@given(a=contacts(), b=contacts(), c=contacts())
def test_grasp_level_consequences(a, b, c):
    """Over random three-finger grasps: every eigenvalue of D H D rises with every stiffness and falls with every
    curvature (v^T (dH/dp) v of a PSD / NSD derivative), and making every finger roll (f_y = 0) raises every
    eigenvalue (Weyl, since H^fr - H^fs is PSD when the sliding margins are positive)."""
    grasp = [x for x in (a, b, c) if well_conditioned(x)]
    assume(len(grasp) >= 2)
    sens = grasp_sensitivities(grasp)
    size = np.abs(sens.eigenvalues).max()
    for i, name in enumerate(sens.names):
        d = sens.d_eigenvalues[i][~sens.repeated]
        scale = parameter_scale(grasp[sens.fingers[i]], name) if sens.fingers[i] >= 0 else 1.0
        if name in ("stiffness_x", "stiffness_y"):
            assert np.all(d >= -1e-9 * size / scale), (name, d)
        if name in ("object_curvature", "finger_curvature"):
            assert np.all(d <= 1e-9 * size / scale), (name, d)
    sliding = [x.replace(force=(x.force[0], 0.0), mode="sliding") for x in grasp]
    assume(all(graspopt.sliding_margin(x) > 1e-2 * max(x.stiffness) for x in sliding))
    rolling = [x.replace(mode="rolling") for x in sliding]
    L = sens.characteristic_length
    D = np.diag([1, 1, 1 / L])
    w_r = np.linalg.eigvalsh(D @ graspopt.grasp_gradient_hessian(rolling)[1] @ D)
    w_s = np.linalg.eigvalsh(D @ graspopt.grasp_gradient_hessian(sliding)[1] @ D)
    assert np.all(w_r >= w_s - 1e-9 * np.abs(w_r).max())
