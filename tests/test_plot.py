"""Figures (graspopt.plot): they render headless and their artists carry the right data.

Expected geometry is derived here by hand from the conventions of docs/conventions.md, never read back from plot.py:

* L_f's x axis n = (cos theta, sin theta) points into the object; the finger lies on the -x side, so a
  fingertip of curvature kappa_f is the circle of radius |1/kappa_f| about ``p - (1/kappa_f) n``, and touches
  the object at p.
* The force the finger exerts on the object is ``-Rot(theta) f_L = -(f_x n + f_y t)``, t = (-sin, cos) theta.
* An eigenvector v of D H D, D = diag(1, 1, 1/L_c), is the displacement eps = a (v_x, v_y, v_z / L_c); the
  object point q moves to Rot(eps_z) q + (eps_x, eps_y), and U - U(0) = 1/2 a^2 lambda to second order
  (G = 0) because eps^T H eps = a^2 v^T D H D v.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import matplotlib.image as mpimg
import numpy as np
import pytest
from conftest import contacts as random_contacts
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.axes import Axes
from matplotlib.figure import Figure

import graspopt.shapes as shapes  # noqa: E402
from graspopt import Contact, GraspInputError, Load
from graspopt.energy import grasp_energy
from graspopt.mechanics import grasp_gradient_hessian
from graspopt.plot import (
    plot_eigenvalues,
    plot_energy_landscape,
    plot_error_budget,
    plot_grasp,
    plot_modes,
    plot_sensitivities,
    plot_sweep,
    plot_sweep_grid,  # noqa: E402
    render_example_figures,
    save_figure,
)

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"

W, R_TIP, SX, SY, FN = 0.03, 0.02, 2000.0, 800.0, 10.0


def rot(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def block_contacts(friction=0.5):
    """The Cutkosky-Kao block (as problems/block.toml): fingers at (+-w, 0) on flat faces, pointing into the block
    (angles pi and 0)."""
    common = dict(object_curvature=0.0, finger_curvature=1 / R_TIP, stiffness=(SX, SY), force=(-FN, 0.0),
                  stiffness_angle=math.pi, friction=friction)
    return [Contact(position=(W, 0.0), angle=math.pi, **common), Contact(position=(-W, 0.0), angle=0.0, **common)]


def ellipse_grasp():
    """Three rolling fingers on an ellipse, different forces (tangential parts too) and tilted springs."""
    shape = shapes.Ellipse(semi_axes=(0.05, 0.03))
    specs = [(0.3, (1500.0, 600.0), (-6.0, 1.0), math.pi, 0.6),
             (2.4, (900.0, 1200.0), (-4.0, -0.5), math.pi + 0.4, None),
             (4.2, (2000.0, 400.0), (-8.0, 0.0), 2.5, 0.3)]
    contacts = []
    for t, stiffness, force, phi, mu in specs:
        p, angle, kappa_o = shape.contact_frame(t)
        contacts.append(Contact(position=tuple(p), angle=float(angle), object_curvature=float(kappa_o),
                                finger_curvature=60.0, stiffness=stiffness, force=force, stiffness_angle=phi,
                                friction=mu))
    return shape, contacts


def by_gid(container, gid):
    found = [a for a in container.findobj() if a.get_gid() == gid]
    assert len(found) == 1, f"expected one artist with gid {gid!r}, found {len(found)}"
    return found[0]


def line_xy(line):
    return np.vstack([np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)])


def scaled_eigen(contacts, load, L):
    _, H = grasp_gradient_hessian(contacts, load)
    D = np.diag([1.0, 1.0, 1.0 / L])
    return np.linalg.eigh(D @ H @ D)


def check_layout(fig):
    """Render with a renderer and check what a reader sees: no two tick labels of an axis overlap, every
    legend lies inside the figure, and every axis label that names a length, energy or stiffness has a unit."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    page = fig.bbox
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        for axis in (ax.xaxis, ax.yaxis):
            boxes = [t.get_window_extent(renderer) for t in axis.get_ticklabels()
                     if t.get_visible() and t.get_text()]
            boxes = [b for b in boxes if page.overlaps(b)]
            for i, first in enumerate(boxes):
                for second in boxes[i + 1:]:
                    inter = first.intersection(first, second)
                    assert inter is None or inter.width * inter.height <= 1.0, (ax.get_title(), axis.axis_name)
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            if label and not label.startswith("mode"):
                assert re.search(r"\((m|mm|N/m|N|J|mJ|\$\\mu\$J|1/m|% per %|N/m per [^)]+)\)", label), label
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None] + list(fig.legends)
    for legend in legends:
        box = legend.get_window_extent(renderer)
        assert page.x0 - 1 <= box.x0 and box.x1 <= page.x1 + 1 and page.y0 - 1 <= box.y0 and box.y1 <= page.y1 + 1
    # figure-level legends, titles and notes (of the figure and its subfigures) do not cover one another
    containers = [fig, *fig.subfigs]
    own = [a for f in containers for a in (*f.legends, f._suptitle, f._supxlabel, *f.texts)
           if a is not None and a.get_visible() and (not hasattr(a, "get_text") or a.get_text())]
    own = list({id(a): a for a in own}.values())  # a suptitle is also one of the figure's texts
    boxes = [a.get_window_extent(renderer) for a in own]
    for i, first in enumerate(boxes):
        for second in boxes[i + 1:]:
            inter = first.intersection(first, second)
            assert inter is None or inter.width * inter.height <= 1.0, "figure-level texts overlap"
    return renderer


def line_width(ax, gid):
    return by_gid(ax, gid).get_linewidth()


def write_png(fig, path):
    written = save_figure(fig, path)
    image = mpimg.imread(written)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert np.ptp(image[..., :3]) > 0  # not blank
    return written


# ---------------------------------------------------------------------------------------------------------
# plot_grasp


def test_block_example_is_the_notes_grasp():
    # The test grasp itself: H = diag(2 s_x, 2 s_y, 2 s_y w^2 + 2 f_n (r - w)) and G = 0 (problems/block.toml).
    G, H = grasp_gradient_hessian(block_contacts())
    expected = np.diag([2 * SX, 2 * SY, 2 * SY * W**2 + 2 * FN * (R_TIP - W)])
    assert np.max(np.abs(H - expected)) <= 1e-12 * np.max(np.abs(expected))
    assert np.max(np.abs(G)) <= 1e-12 * FN


def test_grasp_outline_tips_forces_springs_cones(tmp_path):
    shape, contacts = ellipse_grasp()
    load = Load(force=(0.5, -2.0), point=(0.01, 0.005), moment=0.02)
    fig = plot_grasp(contacts, shape=shape, load=load, units="m")
    assert isinstance(fig, Figure)
    ax = fig.axes[0]

    outline = line_xy(by_gid(ax, "outline-0"))
    q = shape.outline(400)
    np.testing.assert_allclose(outline[:, :400], q, rtol=0, atol=1e-15)
    np.testing.assert_allclose(outline[:, -1], q[:, 0], rtol=0, atol=1e-15)  # closed

    forces = []
    springs = []
    widths = []
    for k, c in enumerate(contacts):
        p = np.array(c.position)
        n = np.array([math.cos(c.angle), math.sin(c.angle)])
        t = np.array([-math.sin(c.angle), math.cos(c.angle)])
        # fingertip circle: radius 1/kappa_f about p - n / kappa_f, touching at p, on the finger side
        tip = line_xy(by_gid(ax, f"fingertip-{k}"))
        r = 1 / c.finger_curvature
        centre = p - r * n
        np.testing.assert_allclose(np.linalg.norm(tip - centre[:, None], axis=0), r, rtol=1e-12)
        assert np.min(np.linalg.norm(tip - p[:, None], axis=0)) <= 1e-15
        assert np.all((tip - p[:, None]).T @ n <= 1e-15)
        # force on the object: starts at p, along -(f_x n + f_y t)
        arrow = by_gid(ax, f"force-{k}")
        np.testing.assert_allclose(arrow.xyann, p, rtol=0, atol=1e-15)
        expected = -(c.force[0] * n + c.force[1] * t)
        drawn = np.array(arrow.xy) - p
        assert abs(drawn[0] * expected[1] - drawn[1] * expected[0]) <= 1e-12 * np.linalg.norm(drawn) * np.linalg.norm(
            expected)
        assert drawn @ expected > 0
        forces.append(np.linalg.norm(drawn) / np.linalg.norm(expected))
        # springs: from one anchor along Rot(theta + phi) u1, u2, to a ground; one drawn length for every
        # spring, the stiffness in the line width (0.6 + 2 s / s_max points) and in the label
        frame = rot(c.angle + c.stiffness_angle)
        sx_line = line_xy(by_gid(ax, f"spring-{k}-x"))
        sy_line = line_xy(by_gid(ax, f"spring-{k}-y"))
        np.testing.assert_allclose(sx_line[:, 0], sy_line[:, 0], rtol=0, atol=1e-15)
        anchor = sx_line[:, 0]
        assert abs((anchor - p) @ t) <= 1e-15 and (anchor - p) @ n < 0  # behind the tip, on its axis
        for axis, line in ((0, sx_line), (1, sy_line)):
            span = line[:, -1] - line[:, 0]
            np.testing.assert_allclose(span / np.linalg.norm(span), frame[:, axis], atol=1e-12)
            springs.append(np.linalg.norm(span))
            widths.append((line_width(ax, f"spring-{k}-{'xy'[axis]}") - 0.6) / c.stiffness[axis])
            ground = line_xy(by_gid(ax, f"ground-{k}-{'xy'[axis]}"))
            base = ground[:, :2]  # the ground's base line is centred on the spring's far end, across it
            np.testing.assert_allclose(base.mean(axis=1), line[:, -1], atol=1e-15)
            assert abs((base[:, 1] - base[:, 0]) @ frame[:, axis]) <= 1e-15
        assert by_gid(ax, f"stiffness-label-{k}").get_text() == f"{c.stiffness[0]:.4g}, {c.stiffness[1]:.4g} N/m"
        assert by_gid(ax, f"finger-label-{k}").get_text() == str(k)  # numbered as fingers[k]
        # friction cone only where mu is given: half-angle atan(mu) about n, apex at p
        if c.friction is None:
            assert not [a for a in ax.findobj() if a.get_gid() == f"friction-cone-{k}"]
        else:
            cone = by_gid(ax, f"friction-cone-{k}")
            np.testing.assert_allclose(cone.center, p, atol=1e-15)
            assert math.isclose(cone.theta2 - cone.theta1, 2 * math.degrees(math.atan(c.friction)), rel_tol=1e-12)
            mid = math.radians((cone.theta1 + cone.theta2) / 2)
            np.testing.assert_allclose([math.cos(mid), math.sin(mid)], n, atol=1e-12)
    np.testing.assert_allclose(forces, forces[0], rtol=1e-12)  # one force scale
    np.testing.assert_allclose(springs, springs[0], rtol=1e-12)  # one drawn spring length
    np.testing.assert_allclose(widths, 2.0 / max(max(c.stiffness) for c in contacts), rtol=1e-12)
    # the force scale bar: its drawn length per newton is the arrows' length per newton
    force_bar = by_gid(ax, "force-scale-bar")
    newtons = float(force_bar.txt_label.get_children()[0].get_text().removesuffix(" N"))
    assert math.isclose(force_bar.size_bar.get_children()[0].get_width() / newtons, forces[0], rel_tol=1e-12)

    load_arrow = by_gid(ax, "load")
    np.testing.assert_allclose(load_arrow.xyann, load.point, atol=1e-15)
    drawn = np.array(load_arrow.xy) - np.array(load.point)
    np.testing.assert_allclose(drawn / np.linalg.norm(load.force), forces[0] * np.array(load.force)
                               / np.linalg.norm(load.force), rtol=1e-12)
    by_gid(ax, "load-moment")

    points = line_xy(by_gid(ax, "contacts"))
    np.testing.assert_allclose(points, np.array([c.position for c in contacts]).T, atol=0)

    bar = by_gid(ax, "scale-bar")
    label = bar.txt_label.get_children()[0].get_text()
    width = bar.size_bar.get_children()[0].get_width()
    assert label == f"{width:g} m"
    mantissa = width / 10 ** math.floor(math.log10(width))
    assert min(abs(mantissa - m) for m in (1, 2, 5)) < 1e-9
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    assert ax.get_aspect() == 1.0
    # nothing off-canvas: every artist lies inside the limits
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    for k in range(3):
        for gid in (f"fingertip-{k}", f"spring-{k}-x", f"spring-{k}-y"):
            xy = line_xy(by_gid(ax, gid))
            assert x0 <= xy[0].min() and xy[0].max() <= x1 and y0 <= xy[1].min() and xy[1].max() <= y1
        end = by_gid(ax, f"force-{k}").xy
        assert x0 <= end[0] <= x1 and y0 <= end[1] <= y1
    write_png(fig, tmp_path / "grasp.png")


def test_grasp_without_shape_draws_local_circles(tmp_path):
    # block (flat faces, kappa_o = 0) plus a convex and a concave object patch, flat and concave tips
    contacts = block_contacts(friction=None) + [
        Contact(position=(0.0, 0.04), angle=-math.pi / 2, object_curvature=25.0, finger_curvature=0.0,
                stiffness=(500.0, 500.0), force=(-3.0, 0.0), mode="sliding"),
        Contact(position=(0.0, -0.04), angle=math.pi / 2, object_curvature=40.0, finger_curvature=-15.0,
                stiffness=(500.0, 500.0), force=(-3.0, 0.0)),
    ]
    fig = plot_grasp(contacts, load=None)
    ax = fig.axes[0]
    assert not [a for a in ax.findobj() if (a.get_gid() or "").startswith("friction-cone")]
    for k, c in enumerate(contacts):
        p = np.array(c.position)
        n = np.array([math.cos(c.angle), math.sin(c.angle)])
        surface = line_xy(by_gid(ax, f"outline-{k}"))
        tip = line_xy(by_gid(ax, f"fingertip-{k}"))
        for kappa, pts, centre_sign in ((c.object_curvature, surface, +1), (c.finger_curvature, tip, -1)):
            # object circle centre p + n / kappa_o (inside), finger circle centre p - n / kappa_f
            if kappa == 0:
                np.testing.assert_allclose((pts - p[:, None]).T @ n, 0.0, atol=1e-15)
            else:
                centre = p + centre_sign * n / kappa
                np.testing.assert_allclose(np.linalg.norm(pts - centre[:, None], axis=0), 1 / abs(kappa),
                                           rtol=1e-12)
            assert np.min(np.linalg.norm(pts - p[:, None], axis=0)) <= 1e-15
    write_png(fig, tmp_path / "grasp_no_shape.png")


@settings(max_examples=20)
@given(contact=random_contacts(), mu=st.one_of(st.none(), st.floats(0.05, 2.0)))
def test_grasp_random_contact_force_and_tip(contact, mu):
    contact = contact.replace(friction=mu)
    fig = plot_grasp([contact], load=None, legend=False, scale_bar=False)
    ax = fig.axes[0]
    p = np.array(contact.position)
    n = np.array([math.cos(contact.angle), math.sin(contact.angle)])
    t = np.array([-n[1], n[0]])
    arrow = by_gid(ax, "force-0")
    np.testing.assert_allclose(arrow.xyann, p, atol=1e-15)
    drawn = np.array(arrow.xy) - p
    expected = -(contact.force[0] * n + contact.force[1] * t)
    np.testing.assert_allclose(drawn / np.linalg.norm(drawn), expected / np.linalg.norm(expected), atol=1e-12)
    tip = line_xy(by_gid(ax, "fingertip-0"))
    kf = contact.finger_curvature
    if kf == 0:
        np.testing.assert_allclose((tip - p[:, None]).T @ n, 0.0, atol=1e-13)
    else:
        centre = p - n / kf
        np.testing.assert_allclose(np.linalg.norm(tip - centre[:, None], axis=0), 1 / abs(kf), rtol=1e-10)
    cones = [a for a in ax.findobj() if a.get_gid() == "friction-cone-0"]
    assert len(cones) == (1 if (mu is not None and contact.mode == "rolling") else 0)
    frame = rot(contact.angle + contact.stiffness_angle)
    span = line_xy(by_gid(ax, "spring-0-y"))
    span = span[:, -1] - span[:, 0]
    np.testing.assert_allclose(span / np.linalg.norm(span), frame[:, 1], atol=1e-12)


def test_grasp_accepts_result_like_object_and_axes(tmp_path):
    shape, contacts = ellipse_grasp()
    load = Load(force=(0.0, -1.0), point=(0.0, 0.01))
    result = SimpleNamespace(contacts=tuple(contacts), problem=SimpleNamespace(shape=shape, load=load),
                             characteristic_length=0.04)
    fig = Figure()
    ax = fig.add_subplot(1, 2, 2)
    assert plot_grasp(result, ax=ax) is fig
    np.testing.assert_allclose(line_xy(by_gid(ax, "outline-0"))[:, :400], shape.outline(400), atol=1e-15)
    np.testing.assert_allclose(by_gid(ax, "load").xyann, load.point, atol=1e-15)
    write_png(fig, tmp_path / "grasp_in_axes.png")


def test_grasp_legend_in_caller_axes_covers_nothing_drawn(tmp_path):
    """In the caller's axes (here a grid of two, constrained layout) the legend lies right of the axes: its box
    overlaps neither the data area (the object, springs, arrows) nor the other axes, and stays in the figure."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    shape, contacts = ellipse_grasp()
    load = Load(force=(0.0, -1.0), point=(0.0, 0.01))
    result = SimpleNamespace(contacts=tuple(contacts), problem=SimpleNamespace(shape=shape, load=load),
                             characteristic_length=0.04)
    fig = Figure(figsize=(9, 4), layout="constrained")
    left, right = fig.subplots(1, 2)
    plot_grasp(result, ax=left)
    plot_grasp(result, ax=right)
    FigureCanvasAgg(fig)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in (left, right):
        box = ax.get_legend().get_window_extent(renderer)
        assert not box.overlaps(ax.get_window_extent(renderer))
        outline = by_gid(ax, "outline-0").get_window_extent(renderer)
        assert not box.overlaps(outline)
    assert not left.get_legend().get_window_extent(renderer).overlaps(right.get_window_extent(renderer))
    check_layout(fig)
    write_png(fig, tmp_path / "grasp_legends_in_axes.png")


def test_bad_inputs_name_the_field():
    contacts = block_contacts()
    with pytest.raises(GraspInputError, match=r"contacts\[1\]"):
        plot_grasp([contacts[0], "finger"], load=None)
    with pytest.raises(GraspInputError, match="contacts"):
        plot_grasp([], load=None)
    with pytest.raises(GraspInputError, match="shape"):
        plot_grasp(contacts, shape=object(), load=None)
    with pytest.raises(GraspInputError, match="load"):
        plot_grasp(contacts, load=(1.0, 2.0))
    with pytest.raises(GraspInputError, match="ax"):
        plot_grasp(contacts, ax="axes", load=None)
    with pytest.raises(GraspInputError, match="eigenvectors"):
        plot_modes(contacts, [1.0, 2.0, 3.0], np.eye(2), characteristic_length=0.03, load=None)
    with pytest.raises(GraspInputError, match="characteristic_length"):
        plot_modes(contacts, characteristic_length=-1.0, load=None)
    with pytest.raises(GraspInputError, match="amplitude"):
        plot_modes(contacts, characteristic_length=0.03, amplitude=0.0, load=None)
    with pytest.raises(GraspInputError, match="axes"):
        plot_modes(contacts, characteristic_length=0.03, axes=[Figure().add_subplot()], load=None)
    with pytest.raises(GraspInputError, match="units"):
        plot_grasp(contacts, load=None, units="inch")
    # bare contacts carry no load: every function that takes them asks for it
    for draw in (plot_grasp, plot_modes, plot_energy_landscape):
        with pytest.raises(GraspInputError, match="load"):
            draw(contacts)


# ---------------------------------------------------------------------------------------------------------
# plot_modes


def test_modes_are_rigid_motions_of_the_eigenvectors(tmp_path):
    shape, contacts = ellipse_grasp()
    L = shape.characteristic_length
    values, vectors = scaled_eigen(contacts, None, L)
    a = 0.004
    fig = plot_modes(contacts, values, vectors, characteristic_length=L, shape=shape, amplitude=a, load=None,
                     units="m")
    assert len(fig.axes) == 3
    q = shape.outline(400)
    q = np.hstack([q, q[:, :1]])
    positions = np.array([c.position for c in contacts]).T
    for i, ax in enumerate(fig.axes):
        v = vectors[:, i]
        zeta = a * v[2] / L
        moved = rot(zeta) @ q + a * v[:2, None]
        np.testing.assert_allclose(line_xy(by_gid(ax, "outline-displaced-0")), moved, rtol=0, atol=1e-15)
        np.testing.assert_allclose(line_xy(by_gid(ax, "outline-original-0")), q, rtol=0, atol=1e-15)
        np.testing.assert_allclose(line_xy(by_gid(ax, "contacts-displaced")),
                                   rot(zeta) @ positions + a * v[:2, None], atol=1e-15)
        shown = float(re.search(r"= (\S+) N/m", ax.get_title()).group(1))
        assert math.isclose(shown, values[i], rel_tol=5e-4)
        centres = [x for x in ax.findobj() if x.get_gid() == "rotation-centre"]
        if centres:  # the drawn centre is the fixed point of the rigid motion
            c = line_xy(centres[0])[:, 0]
            np.testing.assert_allclose(rot(zeta) @ c + a * v[:2], c, atol=1e-12)
        assert ax.get_xlabel() == "x (m)" and ax.get_aspect() == 1.0
    write_png(fig, tmp_path / "modes.png")


def test_modes_default_amplitude_and_result_like_input(tmp_path):
    # no shape: the local flat faces of the block are displaced; eigen-decomposition from the result
    contacts = block_contacts()
    L = 0.025
    values, vectors = scaled_eigen(contacts, None, L)
    result = SimpleNamespace(contacts=contacts, problem=SimpleNamespace(shape=None, load=Load()),
                             eigenvalues=values, eigenvectors=vectors, characteristic_length=L)
    fig = plot_modes(result)
    for i, ax in enumerate(fig.axes):
        v = vectors[:, i]
        a = 0.15 * L
        for k in range(2):
            original = line_xy(by_gid(ax, f"outline-original-{k}"))
            moved = rot(a * v[2] / L) @ original + a * v[:2, None]
            np.testing.assert_allclose(line_xy(by_gid(ax, f"outline-displaced-{k}")), moved, atol=1e-15)
    # without eigen-decomposition the figure computes that of D H D itself: same panels
    fig2 = plot_modes(contacts, characteristic_length=L, load=None)
    for ax, ax2 in zip(fig.axes, fig2.axes, strict=True):
        assert ax.get_title().split("\n")[0] == ax2.get_title().split("\n")[0]
    write_png(fig, tmp_path / "modes_block.png")


# ---------------------------------------------------------------------------------------------------------
# plot_energy_landscape

UNITS = {"J": 1.0, "mJ": 1e3, r"$\mu$J": 1e6}


def energy_factor(ax):
    unit = re.search(r"\(([^()]*)\)$", ax.get_ylabel()).group(1)
    return UNITS[unit]


def test_energy_quadratic_model_is_half_a2_lambda(tmp_path):
    contacts = block_contacts()
    L = 0.0391
    values, vectors = scaled_eigen(contacts, None, L)
    amplitudes = np.linspace(-0.02, 0.02, 21)
    fig = plot_energy_landscape(contacts, None, values, vectors, characteristic_length=L, amplitudes=amplitudes,
                                units="m")
    ax = fig.axes[0]
    factor = energy_factor(ax)
    assert ax.get_xlabel().startswith("amplitude $a$ (m)")
    for i, lam in enumerate(values):
        quad = by_gid(fig, f"quadratic-mode-{i}")
        np.testing.assert_allclose(quad.get_xdata(), amplitudes, atol=0)
        np.testing.assert_allclose(np.asarray(quad.get_ydata()) / factor, 0.5 * amplitudes**2 * lam, rtol=1e-12,
                                   atol=1e-15 * lam)
        exact = by_gid(fig, f"energy-mode-{i}")
        a = np.asarray(exact.get_xdata())
        U = np.asarray(exact.get_ydata()) / factor
        np.testing.assert_allclose(a, amplitudes, atol=0)
        v = vectors[:, i]
        if abs(v[2]) < 1e-12:
            # pure translation of a rolling grasp: contact points move rigidly, U is exactly quadratic
            np.testing.assert_allclose(U, 0.5 * a**2 * lam, rtol=1e-9, atol=1e-12 * lam * a.max() ** 2)
        else:
            # rotation: exact energy = reference energy, and -> 1/2 a^2 lambda as a -> 0 (error O(a^4))
            j = np.argmin(np.abs(a - 0.002))
            eps = a[j] * np.array([v[0], v[1], v[2] / L])
            assert math.isclose(U[j], grasp_energy(contacts, eps) - grasp_energy(contacts, np.zeros(3)),
                                rel_tol=1e-10)
            assert abs(U[j] / (0.5 * a[j] ** 2 * lam) - 1) < 1e-2
            k = np.argmax(a)
            assert abs(U[k] / (0.5 * a[k] ** 2 * lam) - 1) > abs(U[j] / (0.5 * a[j] ** 2 * lam) - 1)
    write_png(fig, tmp_path / "energy.png")


def test_energy_with_load_has_linear_term():
    # a load off equilibrium: G != 0, quadratic = a G.Dv + 1/2 a^2 lambda
    contacts = block_contacts()
    load = Load(force=(0.0, -2.0), point=(0.01, 0.0))
    L = 0.03
    values, vectors = scaled_eigen(contacts, load, L)
    G, _ = grasp_gradient_hessian(contacts, load)
    amplitudes = np.linspace(-0.01, 0.01, 11)
    fig = plot_energy_landscape(contacts, load, values, vectors, characteristic_length=L, amplitudes=amplitudes)
    ax = fig.axes[0]
    factor = energy_factor(ax)
    for i, lam in enumerate(values):
        Dv = vectors[:, i] * np.array([1.0, 1.0, 1.0 / L])
        quad = np.asarray(by_gid(fig, f"quadratic-mode-{i}").get_ydata()) / factor
        np.testing.assert_allclose(quad, amplitudes * (G @ Dv) + 0.5 * amplitudes**2 * lam, rtol=1e-12,
                                   atol=1e-14)


def test_energy_curve_stops_where_sliding_contact_loses_its_minimum(tmp_path):
    # two sliding fingers across a circle (R = 5 cm): along the squeeze mode the slide's minimum vanishes
    R = 0.05
    contacts = [Contact.from_surface((R * math.cos(t), R * math.sin(t)), t, 1 / R, 50.0, (1000.0, 400.0),
                                     (-10.0, 0.0), mode="sliding") for t in (0.0, math.pi)]
    L = R
    values, vectors = scaled_eigen(contacts, None, L)
    amplitudes = np.linspace(-0.5 * L, 0.5 * L, 41)
    fig = plot_energy_landscape(contacts, None, values, vectors, characteristic_length=L, amplitudes=amplitudes)
    ax = fig.axes[0]
    factor = energy_factor(ax)
    stopped = 0
    U0 = grasp_energy(contacts, np.zeros(3))
    for i in range(3):
        v = vectors[:, i]
        exact = by_gid(fig, f"energy-mode-{i}")
        a = np.asarray(exact.get_xdata())
        np.testing.assert_allclose(a, amplitudes[(amplitudes >= a[0]) & (amplitudes <= a[-1])], atol=0)  # contiguous
        for end, step in ((a[-1], +1), (a[0], -1)):
            index = int(np.argmin(np.abs(amplitudes - end)))
            nxt = index + step
            if 0 <= nxt < amplitudes.size:
                stopped += 1
                with pytest.raises(ArithmeticError):
                    grasp_energy(contacts, amplitudes[nxt] * np.array([v[0], v[1], v[2] / L]))
                eps = end * np.array([v[0], v[1], v[2] / L])
                last = np.asarray(exact.get_ydata())[-1 if step > 0 else 0] / factor
                assert math.isclose(last, grasp_energy(contacts, eps) - U0, rel_tol=1e-12)
        if a.size < amplitudes.size:
            by_gid(fig, f"energy-end-{i}")
    assert stopped >= 2
    write_png(fig, tmp_path / "energy_sliding.png")


def test_energy_from_result_like_object_defaults():
    contacts = block_contacts()
    L = 0.04
    values, vectors = scaled_eigen(contacts, None, L)
    result = SimpleNamespace(contacts=contacts, problem=SimpleNamespace(shape=None, load=None),
                             eigenvalues=values, eigenvectors=vectors, characteristic_length=L)
    ax = plot_energy_landscape(result).axes[0]
    a = np.asarray(by_gid(ax, "quadratic-mode-0").get_xdata())
    np.testing.assert_allclose([a.min(), a.max()], [-0.5 * L, 0.5 * L], rtol=1e-15)


# ---------------------------------------------------------------------------------------------------------
# bar charts, sweeps


def patches(ax, gid):
    found = [p for p in ax.patches if p.get_gid() == gid]
    assert found, gid
    return found


def test_eigenvalue_bars(tmp_path):
    designs = {"rolling": [3.0e3, 800.0, 1600.0], "sliding": SimpleNamespace(eigenvalues=np.array([-50.0, 900, 20]))}
    fig = plot_eigenvalues(designs)
    ax = fig.axes[0]
    for name, expected in (("rolling", [800.0, 1600.0, 3.0e3]), ("sliding", [-50.0, 20.0, 900.0])):
        heights = [r.get_height() for r in patches(ax, f"eigenvalues-{name}")]
        np.testing.assert_allclose(heights, expected, atol=0)
    r0, s0 = (patches(ax, f"eigenvalues-{n}")[0] for n in ("rolling", "sliding"))
    assert r0.get_x() + r0.get_width() <= s0.get_x() + 1e-12  # side by side within the group
    assert "N/m" in ax.get_ylabel()
    write_png(fig, tmp_path / "eigenvalues.png")
    with pytest.raises(GraspInputError, match="designs"):
        plot_eigenvalues({})


def typical_step(unit, value):
    """The typical increase the figure states, written again from its documented rule: 1 mm for lengths,
    1 deg for angles, 1 % of the value, or a fixed step (1/m: 1, N: 0.1, N/m: 1, N m: 1e-3) when the value is 0."""
    if unit == "m":
        return 1e-3, "1 mm"
    if unit == "rad":
        return math.pi / 180, "1 deg"
    if value != 0:
        return 0.01 * abs(value), "1 %"
    return {"1/m": 1.0, "N": 0.1, "N/m": 1.0, "N m": 1e-3}[unit], None


def test_sensitivity_bars_are_changes_for_typical_steps(tmp_path):
    from graspopt.sensitivity import grasp_sensitivities

    shape, contacts = ellipse_grasp()
    load = Load(force=(0.0, -1.0), point=(0.01, 0.0))
    sens = grasp_sensitivities(contacts, load, characteristic_length=shape.characteristic_length)
    fig = plot_sensitivities(sens)
    ax = fig.axes[0]
    assert "N/m" in ax.get_xlabel()
    ticks = [t.get_text() for t in ax.get_yticklabels()]
    heights = {}
    for g in ["fingers[0]", "fingers[1]", "fingers[2]", "load"]:
        for bar, label in zip(patches(ax, f"sensitivities-{g}"), [lbl for lbl, k in zip(sens.labels, sens.fingers,
                                                                 strict=True) if (f"fingers[{k}]" if k >= 0
                                                                                  else "load") == g], strict=True):
            heights[label] = bar.get_width()
    assert set(heights) == set(sens.labels)
    for i, label in enumerate(sens.labels):
        step, text = typical_step(sens.units[i], float(sens.values[i]))
        # the bar is the change of lambda_min for the stated step (first order)
        expected = step * sens.d_min_eigenvalue_up[i]
        assert math.isclose(heights[label], expected, rel_tol=1e-12, abs_tol=1e-15)
        if text is not None:
            assert f"{label} (+{text})" in ticks
    # the derivative itself, checked independently on one row: lambda_min of D H D after a finite change
    i = next(j for j, (k, n) in enumerate(zip(sens.fingers, sens.names, strict=True)) if k == 0 and n == "stiffness_x")
    h = 1e-3 * contacts[0].stiffness[0]
    lam = [scaled_eigen([contacts[0].replace(stiffness=(contacts[0].stiffness[0] + d, contacts[0].stiffness[1]))]
                        + contacts[1:], load, shape.characteristic_length)[0][0] for d in (h, -h)]
    assert math.isclose((lam[0] - lam[1]) / (2 * h), sens.d_min_eigenvalue_up[i], rel_tol=1e-6)  # central, O(h^2)
    check_layout(fig)
    write_png(fig, tmp_path / "sensitivities.png")
    # raw derivatives only on request, one panel per unit, never mixed on one axis
    per_unit = plot_sensitivities(sens, change="per_unit")
    units = list(dict.fromkeys(sens.units))
    assert len(per_unit.axes) == len(units)
    for panel, unit in zip(per_unit.axes, units, strict=True):
        assert panel.get_xlabel().endswith(f"(N/m per {unit})")
        assert all(t.get_text().endswith(f"({unit})") for t in panel.get_yticklabels())
    # the largest effects only: the rows kept are the 5 largest bars, the rest is counted on the figure
    top = plot_sensitivities(sens, top=5)
    kept = sorted(abs(p.get_width()) for p in top.axes[0].patches if (p.get_gid() or "").startswith("sens"))
    assert kept == sorted(sorted(abs(h) for h in heights.values())[-5:])
    assert by_gid(top, "rows-left-out").get_text() == f"the 5 largest; {len(sens.labels) - 5} smaller rows not shown"
    check_layout(top)
    elastic = plot_sensitivities(sens, change="elasticity").axes[0]
    assert "%" in elastic.get_xlabel()
    with pytest.raises(GraspInputError, match="change"):
        plot_sensitivities(sens, change="raw")
    with pytest.raises(GraspInputError, match="sensitivity"):
        plot_sensitivities([1.0, 2.0])


def test_error_budget(tmp_path):
    contributions = {"s_x": 3.0, "f_x": -12.0, "frame_angle": 5.0}
    rng = np.random.default_rng(0)
    losses = rng.normal(10.0, 13.0, 500)
    fig = plot_error_budget(contributions, losses)
    ax = fig.axes[0]
    widths = [r.get_width() for r in patches(ax, "contributions")]
    np.testing.assert_allclose(widths, [-12.0, 5.0, 3.0], atol=0)  # sorted by magnitude
    (rss,) = patches(ax, "total")
    assert math.isclose(rss.get_width(), math.sqrt(9 + 144 + 25), rel_tol=1e-15)
    rng_line = line_xy(by_gid(ax, "monte-carlo-range"))
    np.testing.assert_allclose(rng_line[0], np.percentile(losses, [5, 95]), rtol=1e-15)
    assert math.isclose(line_xy(by_gid(ax, "monte-carlo-std"))[0, 0], np.std(losses, ddof=1), rel_tol=1e-12)
    assert "N/m" in ax.get_xlabel()
    write_png(fig, tmp_path / "budget.png")
    assert math.isclose(line_xy(by_gid(ax, "monte-carlo-max"))[0, 0], losses.max(), rel_tol=0)
    ax_only = plot_error_budget([("s_x", 1.0), ("f_x", -2.0)], total="sum").axes[0]
    assert not [a for a in ax_only.findobj() if a.get_gid() == "monte-carlo-range"]
    assert patches(ax_only, "total")[0].get_width() == 3.0
    with pytest.raises(GraspInputError, match="total"):
        plot_error_budget({"s_x": 1.0}, total="max")


def test_error_budget_from_analysis_object(tmp_path):
    analysis = pytest.importorskip("graspopt.analysis")
    budget = analysis.error_budget(block_contacts(), n_samples=300, seed=1)
    fig = plot_error_budget(budget)
    ax = fig.axes[0]
    widths = [r.get_width() for r in patches(ax, "contributions")]
    expected = sorted((item.contribution for item in budget.items), key=lambda c: -abs(c))
    np.testing.assert_allclose(widths, expected, atol=0)
    assert math.isclose(patches(ax, "total")[0].get_width(), sum(item.contribution for item in budget.items),
                        rel_tol=1e-12)
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels[: len(budget.items)] == [item.label for item in
                                           sorted(budget.items, key=lambda i: -abs(i.contribution))]
    rng = line_xy(by_gid(ax, "monte-carlo-range"))[0]
    np.testing.assert_allclose(rng, [budget.mc_loss_quantiles["5%"], budget.mc_loss_quantiles["95%"]], atol=0)
    write_png(fig, tmp_path / "budget_analysis.png")
    ax = plot_error_budget(budget, top=3).axes[0]
    widths = [r.get_width() for r in patches(ax, "contributions")]
    assert len(widths) == 4 and math.isclose(widths[3], sum(abs(c) for c in expected[3:]), rel_tol=1e-12)
    assert [t.get_text() for t in ax.get_yticklabels()][3] == f"{len(expected) - 3} others"


def test_sweep_lines_and_bands(tmp_path):
    x = np.array([10.0, 20.0, 40.0, 80.0])
    rolling = (x**0.5 * 100, x**0.5 * 80, x**0.5 * 100)
    sliding_x = np.array([80.0, 10.0, 40.0])  # own x, unsorted
    sliding = (sliding_x, -sliding_x, -sliding_x - 50.0, -sliding_x + 5.0)
    fig = plot_sweep(x, {"rolling": rolling, "sliding": sliding}, xlabel="fingertip curvature (1/m)")
    ax = fig.axes[0]
    line = line_xy(by_gid(ax, "sweep-rolling"))
    np.testing.assert_allclose(line, np.vstack([x, rolling[0]]), atol=0)
    line = line_xy(by_gid(ax, "sweep-sliding"))
    np.testing.assert_allclose(line, np.vstack([[10.0, 40.0, 80.0], [-10.0, -40.0, -80.0]]), atol=0)
    band = np.vstack([p.vertices for p in by_gid(ax, "sweep-band-rolling").get_paths()])
    assert math.isclose(band[:, 1].min(), rolling[1].min()) and math.isclose(band[:, 1].max(), rolling[2].max())
    assert ax.get_xlabel() == "fingertip curvature (1/m)" and "N/m" in ax.get_ylabel()
    write_png(fig, tmp_path / "sweep.png")
    with pytest.raises(GraspInputError, match="values_by_mode"):
        plot_sweep(None, {"rolling": rolling}, xlabel="x (m)")
    with pytest.raises(GraspInputError, match="xlabel"):
        plot_sweep(x, {"rolling": rolling}, xlabel="")


def test_functions_draw_into_given_axes():
    fig = Figure()
    axes = [fig.add_subplot(2, 3, i + 1) for i in range(6)]
    contacts = block_contacts()
    values, vectors = scaled_eigen(contacts, None, 0.03)
    assert plot_eigenvalues({"a": values}, ax=axes[0]) is fig
    from graspopt.sensitivity import grasp_sensitivities

    assert plot_sensitivities(grasp_sensitivities(contacts, None, characteristic_length=0.03), ax=axes[1]) is fig
    assert plot_error_budget({"s_x": 1.0}, [0.5, 1.0], ax=axes[2]) is fig
    assert plot_sweep([1, 2], {"m": ([1, 2], [0, 0], [1, 1])}, xlabel="p (m)", ax=axes[3]) is fig
    assert plot_energy_landscape(contacts, None, values, vectors, characteristic_length=0.03,
                                 amplitudes=[-0.001, 0.0, 0.001], ax=axes[4]) is fig
    assert isinstance(axes[4], Axes) and len(axes[4].lines) >= 6
    sub = Figure().subfigures(1, 2)[1]
    sub_axes = [sub.add_subplot(1, 3, i + 1) for i in range(3)]
    assert plot_modes(contacts, values, vectors, characteristic_length=0.03, axes=sub_axes,
                      load=None) is sub_axes[0].get_figure(root=True)
    assert sub._suptitle is None  # the caller's axes: no title added over them


# ---------------------------------------------------------------------------------------------------------
# saving, headless use, example


def test_save_figure_formats_and_atomic_replace(tmp_path, monkeypatch):
    fig = plot_eigenvalues({"a": [1.0, 2.0, 3.0]})
    magic = {".png": b"\x89PNG", ".svg": b"<?xml", ".pdf": b"%PDF"}
    for suffix, head in magic.items():
        path = save_figure(fig, tmp_path / f"sub/figure{suffix}")
        assert path.read_bytes().startswith(head)
    assert save_figure(fig, tmp_path / "noext").name == "noext.png"
    # no dates, fixed SVG id salt: the same figure drawn twice gives the same bytes in every format
    for suffix in magic:
        first = save_figure(plot_eigenvalues({"a": [1.0, 2.0, 3.0]}), tmp_path / f"a{suffix}").read_bytes()
        assert save_figure(plot_eigenvalues({"a": [1.0, 2.0, 3.0]}), tmp_path / f"a{suffix}").read_bytes() == first
    with pytest.raises(GraspInputError, match="format"):
        save_figure(fig, tmp_path / "figure.jpg")
    with pytest.raises(GraspInputError, match="fig"):
        save_figure("figure", tmp_path / "figure.png")
    # a failing render leaves the old file and no temporary behind
    target = tmp_path / "keep.png"
    target.write_bytes(b"old")

    def broken(*args, **kwargs):
        raise RuntimeError("render failed")

    monkeypatch.setattr(fig, "savefig", broken)
    with pytest.raises(RuntimeError, match="render failed"):
        save_figure(fig, target)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_headless_without_pyplot(tmp_path):
    # a fresh interpreter with no display and no backend chosen: figures render, pyplot is never imported
    code = ("import sys; from graspopt.plot import render_example_figures; "
            f"paths = render_example_figures({str(tmp_path)!r}); "
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'; "
            "print(sorted(p.name for p in paths.values()))")
    env = {k: v for k, v in os.environ.items() if k not in ("MPLBACKEND", "DISPLAY", "WAYLAND_DISPLAY")}
    out = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "['energy.png', 'grasp.png', 'modes.png']"
    for name in ("grasp", "modes", "energy"):
        image = mpimg.imread(tmp_path / f"{name}.png")
        assert image.shape[0] > 300 and image.shape[1] > 300


def test_render_example_figures_with_result(tmp_path):
    shape, contacts = ellipse_grasp()
    values, vectors = scaled_eigen(contacts, None, shape.characteristic_length)
    result = SimpleNamespace(contacts=contacts, problem=SimpleNamespace(shape=shape, load=Load()),
                             eigenvalues=values, eigenvectors=vectors,
                             characteristic_length=shape.characteristic_length)
    paths = render_example_figures(tmp_path / "out", result, suffix=".svg")
    assert sorted(paths) == ["energy", "grasp", "modes"]
    assert all(p.suffix == ".svg" and p.stat().st_size > 1000 for p in paths.values())


# ---------------------------------------------------------------------------------------------------------
# numbers printed = numbers of the object drawn; repeated and zero eigenvalues


def title_value(ax):
    return float(re.search(r"= (\S+) N/m", ax.get_title()).group(1))


def test_modes_figure_prints_the_eigenvalues_of_the_grasp_with_its_load():
    from graspopt.analysis import analyze

    contacts = block_contacts()
    load = Load(force=(0.0, -3.0), point=(0.004, 0.012))  # above the centre: the load changes H_zeta_zeta
    L = 0.03
    with_load = scaled_eigen(contacts, load, L)[0]
    without = scaled_eigen(contacts, None, L)[0]
    assert np.max(np.abs(with_load - without) / with_load) > 1e-3  # the load matters at 4 digits
    fig = plot_modes(contacts, load=load, characteristic_length=L)
    for i, ax in enumerate(fig.axes):
        assert math.isclose(title_value(ax), with_load[i], rel_tol=5e-4)
    report = analyze(contacts, load, characteristic_length=L)
    for ax, value in zip(plot_modes(report).axes, report.eigenvalues, strict=True):
        assert math.isclose(title_value(ax), value, rel_tol=5e-4)
    energy = plot_energy_landscape(report)  # one panel per mode, its eigenvalue in the title
    shown = [title_value(ax) for ax in energy.axes]
    np.testing.assert_allclose(shown, report.eigenvalues, rtol=5e-4)


def test_repeated_and_zero_eigenvalues_are_said():
    # block with s_x = s_y = s and r = w - s w^2 / f_n: H = diag(2 s, 2 s, 2 s w^2 + 2 f_n (r - w)) = diag(2s, 2s, 0)
    s_, w, fn = 200.0, 0.03, 10.0
    r = w - s_ * w**2 / fn
    common = dict(object_curvature=0.0, finger_curvature=1 / r, stiffness=(s_, s_), force=(-fn, 0.0),
                  stiffness_angle=math.pi)
    contacts = [Contact(position=(w, 0.0), angle=math.pi, **common), Contact(position=(-w, 0.0), angle=0.0, **common)]
    values = scaled_eigen(contacts, None, w)[0]
    assert abs(values[0]) <= 1e-9 * values[-1] and math.isclose(values[1], 2 * s_) and math.isclose(values[2], 2 * s_)
    fig = plot_modes(contacts, load=None, characteristic_length=w)
    assert "= 0 N/m" in fig.axes[0].get_title()
    assert "(repeated)" in fig.axes[1].get_title() and "(repeated)" in fig.axes[2].get_title()
    assert "(repeated)" not in fig.axes[0].get_title()
    note = by_gid(fig, "repeated-note").get_text()
    assert "$\\lambda_2$ = $\\lambda_3$ = 400 N/m" in note and "arbitrary basis" in note
    check_layout(fig)
    # a simple spectrum says nothing
    assert not [a for a in plot_modes(block_contacts(), load=None).findobj() if a.get_gid() == "repeated-note"]
    bars = plot_eigenvalues({"design": values}).axes[0]
    assert [t.get_text() for t in bars.texts if t.get_text()][:3] == ["0", "400", "400"]


# ---------------------------------------------------------------------------------------------------------
# sweeps


def test_sweep_legend_lists_only_modes_with_data():
    x = np.array([1.0, 2.0, 3.0])
    nan = np.full(3, np.nan)
    fig = plot_sweep(x, {"rolling": (x, x - 1, x + 1), "sliding": (nan, nan, nan)}, xlabel="p (m)")
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["rolling: range over starts", "rolling: best"]
    assert not [a for a in ax.findobj() if (a.get_gid() or "").endswith("sliding")]
    check_layout(fig)


def test_sweep_grid_heat_map_and_lines(tmp_path):
    from matplotlib.colors import to_rgba

    x = np.array([0.5, 1.0, 2.0])
    y = np.array([300.0, 100.0])  # unsorted on purpose
    rolling = np.array([[1.0, 2.0, np.nan], [3.0, 4.0, 5.5]])
    fig = plot_sweep_grid(x, y, {"rolling": rolling, "sliding": np.full((2, 3), np.nan)},
                          xlabel="tip curvature (1/m)", ylabel="stiffness budget (N/m)")
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in panels] == ["rolling"]  # a mode without data gets no panel
    ax = panels[0]
    mesh = by_gid(ax, "sweep-grid-rolling")
    grid = np.ma.filled(mesh.get_array().reshape(2, 3).astype(float), np.nan)
    np.testing.assert_array_equal(grid, rolling[::-1])  # rows in ascending y: 100, 300
    assert [t.get_text() for t in ax.get_yticklabels()] == ["100", "300"]
    texts = sorted(float(t.get_text()) for t in ax.texts if t.get_gid() == "sweep-value-rolling")
    assert texts == sorted(v for v in rolling.ravel() if np.isfinite(v))
    assert len([p for p in ax.patches if p.get_gid() == "sweep-failed-rolling"]) == 1
    colorbar = [a for a in fig.axes if a not in panels][0]
    assert colorbar.get_ylabel().endswith("(N/m)")
    assert to_rgba(mesh.cmap(mesh.norm(5.5))) == to_rgba(mesh.cmap(1.0))  # the scale ends at the data
    check_layout(fig)
    write_png(fig, tmp_path / "grid.png")
    lines = plot_sweep_grid(x, y, {"rolling": rolling}, xlabel="tip curvature (1/m)",
                            ylabel="stiffness budget (N/m)", kind="lines")
    ax = lines.axes[0]
    for i in range(2):  # one curve per value of the other parameter
        np.testing.assert_array_equal(line_xy(by_gid(ax, f"sweep-rolling-{i}")), np.vstack([x, rolling[i]]))
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        "rolling, stiffness budget (N/m) = 100", "rolling, stiffness budget (N/m) = 300"]
    check_layout(lines)
    with pytest.raises(GraspInputError, match="values_by_mode"):
        plot_sweep_grid(x, y, {"rolling": rolling.T}, xlabel="a (m)", ylabel="b (N)")


# ---------------------------------------------------------------------------------------------------------
# rolling vs sliding


def test_comparison_figure_reads_the_comparison(tmp_path):
    import graspopt
    from graspopt.plot import plot_comparison

    problem = graspopt.load_problem(PROBLEMS / "block.toml")
    comparison = graspopt.compare(problem, multistart=1)
    fig = plot_comparison(comparison)
    top, middle, bottom = fig.subfigs
    bars_ax = top.axes[0]
    for name, d in comparison.designs.items():
        for model, e in d.evaluations.items():
            heights = [r.get_height() for r in patches(bars_ax, f"eigenvalues-{name} design as {model}")]
            np.testing.assert_array_equal(heights, np.sort(e.eigenvalues))
    # the sliding design of the block has a zero eigenvalue (2.8e-14 N/m in the result): printed as 0
    assert comparison.designs["sliding"].min_eigenvalue < 1e-9
    labels = [t.get_text() for t in bars_ax.texts]
    assert "0" in labels and not any("e-" in t for t in labels)
    # legend right of the bars, inside the figure
    renderer = check_layout(fig)
    assert bars_ax.get_legend().get_window_extent(renderer).x0 >= bars_ax.get_window_extent(renderer).x1
    # each design's finger layout, from its own result
    for ax, d in zip(middle.axes, comparison.designs.values(), strict=True):
        assert d.design in ax.get_title() and str(d.status) in ax.get_title()
        for k, c in enumerate(d.result.contacts):
            np.testing.assert_allclose(by_gid(ax, f"force-{k}").xyann, c.position, atol=1e-15)
    # the displacement is stated over the mode panels only
    assert fig._suptitle is None and middle._suptitle is not None
    assert "displacement" in bottom._suptitle.get_text() and "displacement" not in middle._suptitle.get_text()
    for ax, d in zip(bottom.axes, comparison.designs.values(), strict=True):
        assert math.isclose(title_value(ax) if "= 0 N/m" not in ax.get_title() else 0.0,
                            float(np.where(abs(d.min_eigenvalue) < 1e-9, 0.0, d.min_eigenvalue)), rel_tol=5e-4)
    write_png(fig, tmp_path / "compare.png")


def test_failed_designs_are_named_on_the_bars():
    fig = plot_eigenvalues({"rolling": [1.0, 2.0, 3.0]}, failed=["sliding (infeasible)"])
    assert by_gid(fig, "failed-designs").get_text() == "no eigenvalues (failed): sliding (infeasible)"


# ---------------------------------------------------------------------------------------------------------
# style, units, layout


def test_style_is_a_context_not_global_state():
    import matplotlib

    from graspopt.style import STYLE

    before = dict(matplotlib.rcParams)
    fig = plot_grasp(block_contacts(), load=None)
    assert dict(matplotlib.rcParams) == before
    ax = fig.axes[0]
    assert ax.xaxis.label.get_fontsize() == STYLE["axes.labelsize"]
    assert ax.get_xticklabels()[0].get_fontsize() == STYLE["xtick.labelsize"]


def test_units_mm_label_the_metre_data():
    contacts = block_contacts()
    fig = plot_grasp(contacts, load=None)  # auto: a 6 cm block is drawn in mm
    ax = fig.axes[0]
    assert ax.get_xlabel() == "x (mm)" and ax.get_ylabel() == "y (mm)"
    check_layout(fig)
    for tick, text in zip(ax.get_xticks(), ax.get_xticklabels(), strict=True):
        if text.get_text():
            assert math.isclose(float(text.get_text()), tick * 1e3, rel_tol=1e-9, abs_tol=1e-9)
    bar = by_gid(ax, "scale-bar")
    width = bar.size_bar.get_children()[0].get_width()
    assert bar.txt_label.get_children()[0].get_text() == f"{width * 1e3:g} mm"
    np.testing.assert_allclose(line_xy(by_gid(ax, "contacts")), np.array([c.position for c in contacts]).T)
    assert plot_grasp(contacts, load=None, units="m").axes[0].get_xlabel() == "x (m)"


def test_every_figure_type_is_laid_out_cleanly():
    from graspopt.shape_plots import plot_shapes

    shape, contacts = ellipse_grasp()
    load = Load(force=(0.0, -2.0), point=(0.005, 0.0))
    L = shape.characteristic_length
    values, vectors = scaled_eigen(contacts, load, L)
    result = SimpleNamespace(contacts=tuple(contacts), problem=SimpleNamespace(shape=shape, load=load),
                             eigenvalues=values, eigenvectors=vectors, characteristic_length=L)
    for fig in (plot_grasp(result), plot_modes(result), plot_energy_landscape(result),
                plot_eigenvalues({"rolling": values, "sliding": values * 0.5}),
                plot_error_budget({"s_x": 3.0, "f_x": -12.0}, [0.5, 1.0, 2.0]),
                plot_sweep([1.0, 2.0], {"rolling": ([1.0, 2.0], [0.5, 1.5], [1.5, 2.5])}, xlabel="p (m)"),
                plot_shapes({"ellipse": shape})):
        check_layout(fig)


def test_layout_check_detects_crowding():
    # the checker itself: crowded tick labels and a legend outside the figure are caught
    fig = Figure(figsize=(1.5, 1.5))
    ax = fig.add_subplot()
    ax.set_xticks(np.arange(40))
    ax.set_xlabel("x (m)")
    with pytest.raises(AssertionError):
        check_layout(fig)
    fig = Figure(figsize=(3, 3))
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1], label="a line")
    ax.set_xlabel("x (m)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.5, 1.0))
    with pytest.raises(AssertionError):
        check_layout(fig)


@pytest.mark.slow
def test_gallery_commands_render(tmp_path):
    """docs/figures.md: every figure type shown, each produced by its documented command (run into tmp_path)."""
    import importlib.util

    import graspopt.plot

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("readme_figures", root / "tools" / "readme_figures.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    text = (root / "docs" / "figures.md").read_text()
    gallery = tool.gallery_section(text)
    for name in graspopt.plot.__all__:  # every figure function is in the gallery or the function list
        if name.startswith("plot_"):
            assert f"`{name}(" in text, name
    for name in ("plot_grasp", "plot_modes", "plot_energy", "sensitivities", "error budget", "plot_sweep",
                 "sweep grid", "plot_shapes", "compare"):
        assert name.split("_")[-1] in gallery, name
    images = tool.render_gallery(tmp_path)
    assert len(images) >= 9
    for image in images:
        pixels = mpimg.imread(image)
        assert pixels.ndim == 3 and np.ptp(pixels[..., :3]) > 0, image.name
        assert (root / "docs" / "figures" / image.name).exists(), image.name  # the gallery shows it
    assert not list(Path.cwd().glob("sweep*.png"))  # the Python blocks wrote into tmp_path, not here
