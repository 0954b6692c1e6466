"""Figures of grasps, their stiffness modes and design studies (matplotlib, headless).

Every function here only *consumes* data: contacts, a load, a shape, eigen-decompositions, study values, or a
result-like object (anything with ``.contacts``, ``.problem`` (``.shape``, ``.load``), ``.eigenvalues``,
``.eigenvectors``, ``.characteristic_length``, such as the optimizer's ``SolveResult``). Nothing is solved or
optimized; the only computations are closed forms (:func:`graspopt.mechanics.grasp_gradient_hessian`), the
energy reference (:func:`graspopt.energy.grasp_energy`) and, where no eigen-decomposition is given, a 3x3
``numpy.linalg.eigh`` of the scaled stiffness matrix.

Conventions (``docs/conventions.md``): the base frame is the initial object frame; a displacement
``eps = (x, y, zeta)`` (m, m, rad) moves an object point ``q`` to ``Rot(zeta) q + (x, y)``. Eigenvalues and
eigenvectors are those of the scaled matrix ``D H D`` with ``D = diag(1, 1, 1/L_c)`` (N/m), eigenvectors as
the *columns* of a (3, m) array (``numpy.linalg.eigh`` layout); the eigenvector ``v`` corresponds to the
displacement ``eps = D v = (v_x, v_y, v_zeta / L_c)``.

The figures are :class:`matplotlib.figure.Figure` objects built without ``pyplot``, so they render on any
machine without a display and never touch the global pyplot state. Every function takes an optional ``ax``
(or ``axes``) to draw into and returns the figure. Colours are the Okabe-Ito colour-blind-safe palette, and
line styles/hatches double the colour cue. Lengths are in metres on every drawing axis, with equal aspect.
:func:`save_figure` writes PNG by default, SVG or PDF by suffix, atomically.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch, Patch, Polygon, Wedge
from matplotlib.path import Path as MplPath
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

from .model import Contact, GraspInputError, Load

__all__ = [
    "OKABE_ITO",
    "GraspData",
    "plot_grasp",
    "plot_modes",
    "plot_energy_landscape",
    "plot_eigenvalues",
    "plot_sensitivities",
    "plot_error_budget",
    "plot_sweep",
    "save_figure",
    "render_example_figures",
    "block_example",
    "force_on_object",
    "mode_displacement",
    "energy_along_mode",
]

#: Okabe & Ito (2008) colour-blind-safe palette.
OKABE_ITO = {
    "black": "#000000",
    "orange": "#E69F00",
    "sky_blue": "#56B4E9",
    "green": "#009E73",
    "yellow": "#F0E442",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "purple": "#CC79A7",
}
#: Colour cycle for series (modes, designs, finger groups), in order.
SERIES_COLOURS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#D55E00", "#56B4E9", "#000000", "#F0E442")
SERIES_LINESTYLES = ("-", "--", "-.", ":")
SERIES_HATCHES = ("", "//", "..", "xx", "\\\\", "++", "oo", "--")
SERIES_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")

_OUTLINE_POINTS = 400
_SURFACE_POINTS = 81
_FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}


# ----------------------------------------------------------------------------------------------------------
# Input adapter
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GraspData:
    """What the figures need from a grasp, whatever form it came in.

    Attributes:
        contacts: the contacts (:class:`graspopt.model.Contact`).
        shape: the object's shape (anything with ``outline(n) -> (2, n)``, m) or None.
        load: the external load or None.
        characteristic_length: L_c (m) of ``D = diag(1, 1, 1/L_c)``.
        eigenvalues: (m,) eigenvalues of ``D H D`` (N/m), or None when the input carried none.
        eigenvectors: (3, m) eigenvectors (columns) of ``D H D``, or None.
    """

    contacts: tuple[Contact, ...]
    shape: Any
    load: Load | None
    characteristic_length: float
    eigenvalues: np.ndarray | None
    eigenvectors: np.ndarray | None


def _first(*values):
    for value in values:
        if value is not None:
            return value
    return None


def _check_contacts(contacts) -> tuple[Contact, ...]:
    if isinstance(contacts, Contact):
        contacts = (contacts,)
    try:
        contacts = tuple(contacts)
    except TypeError:
        raise GraspInputError("contacts", contacts, "expected a sequence of Contact or a result with .contacts") \
            from None
    if not contacts:
        raise GraspInputError("contacts", contacts, "at least one contact is needed")
    for i, contact in enumerate(contacts):
        if not isinstance(contact, Contact):
            raise GraspInputError(f"contacts[{i}]", contact, "expected a graspopt.model.Contact")
    return contacts


def _check_length(name: str, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise GraspInputError(name, value, "expected a length in m") from None
    if not (math.isfinite(value) and value > 0):
        raise GraspInputError(name, value, "must be a finite length > 0 (m)")
    return value


def _check_eigen(eigenvalues, eigenvectors) -> tuple[np.ndarray, np.ndarray]:
    try:
        values = np.asarray(eigenvalues, dtype=float).reshape(-1)
        vectors = np.asarray(eigenvectors, dtype=float)
    except (TypeError, ValueError):
        raise GraspInputError("eigenvalues/eigenvectors", (eigenvalues, eigenvectors),
                              "expected numeric arrays") from None
    if vectors.ndim == 1 and vectors.shape == (3,):
        vectors = vectors.reshape(3, 1)
    if vectors.ndim != 2 or vectors.shape[0] != 3 or vectors.shape[1] != values.size or values.size == 0:
        raise GraspInputError("eigenvectors", vectors.shape,
                              f"expected shape (3, {values.size}): one eigenvector of D H D per column")
    if not (np.all(np.isfinite(values)) and np.all(np.isfinite(vectors))):
        raise GraspInputError("eigenvalues/eigenvectors", (values, vectors), "must be finite")
    return values, vectors


def _rms_length(contacts: Sequence[Contact]) -> float:
    rms = math.sqrt(sum(c.position[0] ** 2 + c.position[1] ** 2 for c in contacts) / len(contacts))
    return rms if rms > 0 else 1.0


def _grasp_data(obj, *, shape=None, load=None, characteristic_length=None, eigenvalues=None,
                eigenvectors=None) -> GraspData:
    """Extract contacts, shape, load, L_c (and eigen-decomposition) from contacts or a result-like object.

    ``obj`` is a :class:`Contact`, a sequence of them, or any object with ``.contacts`` and optionally
    ``.problem`` (with ``.shape``, ``.load``, ``.characteristic_length``), ``.shape``, ``.load``,
    ``.characteristic_length``, ``.eigenvalues``, ``.eigenvectors``. Explicit keyword values win over the
    object's. L_c falls back to the shape's ``characteristic_length``, then to the RMS distance of the
    contact points from the object origin (as :func:`graspopt.problem.characteristic_length` does).
    """
    problem = None
    if hasattr(obj, "contacts") and not isinstance(obj, Contact):
        contacts = _check_contacts(obj.contacts)
        problem = getattr(obj, "problem", None)
        own = obj
    else:
        contacts = _check_contacts(obj)
        own = None

    def attr(name):
        return _first(getattr(own, name, None), getattr(problem, name, None))

    shape = _first(shape, attr("shape"))
    if shape is not None and not callable(getattr(shape, "outline", None)):
        raise GraspInputError("shape", shape, "expected a shape with an outline(n) -> (2, n) method")
    load = _first(load, attr("load"))
    if load is not None and not isinstance(load, Load):
        raise GraspInputError("load", load, "expected a graspopt.model.Load")
    length = _first(characteristic_length, attr("characteristic_length"),
                    getattr(shape, "characteristic_length", None) if shape is not None else None)
    length = _rms_length(contacts) if length is None else _check_length("characteristic_length", length)
    values = _first(eigenvalues, getattr(own, "eigenvalues", None))
    vectors = _first(eigenvectors, getattr(own, "eigenvectors", None))
    if values is not None and vectors is not None:
        values, vectors = _check_eigen(values, vectors)
    else:
        values = vectors = None
    return GraspData(contacts, shape, load, length, values, vectors)


def _scaled_eigen(data: GraspData) -> tuple[np.ndarray, np.ndarray]:
    """The data's eigen-decomposition, or that of ``D H D`` from the closed forms (eq. (12)) when absent."""
    if data.eigenvalues is not None:
        return data.eigenvalues, data.eigenvectors
    from .mechanics import grasp_gradient_hessian

    _, H = grasp_gradient_hessian(data.contacts, data.load)
    D = np.diag([1.0, 1.0, 1.0 / data.characteristic_length])
    values, vectors = np.linalg.eigh(D @ H @ D)
    return values, vectors


# ----------------------------------------------------------------------------------------------------------
# Geometry helpers
# ----------------------------------------------------------------------------------------------------------


def _rot(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _local_circle(kappa: float, a: np.ndarray) -> np.ndarray:
    """Point of the local circle of curvature kappa at arc a in its local frame, (2, n) (eq. (3)).

    ``rho (cos(kappa a) - 1, sin(kappa a))`` written regularly so kappa = 0 is the straight line (0, a).
    """
    a = np.asarray(a, dtype=float)
    sinc = lambda x: np.sinc(x / np.pi)  # sin(x)/x
    return np.vstack([-kappa * a**2 / 2 * sinc(kappa * a / 2) ** 2, a * sinc(kappa * a)])


def _normal(contact: Contact) -> np.ndarray:
    """Unit x axis of L_f in the object frame: the finger's outward normal, pointing into the object."""
    return np.array([math.cos(contact.angle), math.sin(contact.angle)])


def force_on_object(contact: Contact) -> np.ndarray:
    """The force (N) the finger exerts on the object, in the object frame: ``-Rot(theta) f_L``.

    ``f_L`` (``contact.force``) follows the paper's reaction convention (``G = W f_L = dU/deps``, ``f_x < 0``
    pushes), so the force acting on the object is its negative; it points into the object when ``f_y = 0``.
    """
    return -_rot(contact.angle) @ np.asarray(contact.force)


def _closed(points: np.ndarray) -> np.ndarray:
    if points.shape[1] > 1 and not np.allclose(points[:, 0], points[:, -1]):
        points = np.hstack([points, points[:, :1]])
    return points


def _outline_pieces(data: GraspData, size: float) -> tuple[list[np.ndarray], bool]:
    """The object's outline as (2, n) pieces (m, object frame), and whether it is the shape's closed curve.

    Without a shape: one arc of the local object circle per contact (curvature kappa_o, in L_o, eq. (3)).
    """
    if data.shape is not None:
        points = np.asarray(data.shape.outline(_OUTLINE_POINTS), dtype=float)
        if points.ndim != 2 or points.shape[0] != 2:
            raise GraspInputError("shape.outline(n)", points.shape, "expected an array of shape (2, n)")
        return [_closed(points)], True
    pieces = []
    for contact in data.contacts:
        half = 0.45 * size
        if contact.object_curvature > 0:
            half = min(half, math.pi / contact.object_curvature)
        a = np.linspace(-half, half, _SURFACE_POINTS)
        local = _local_circle(contact.object_curvature, a)
        pieces.append(np.asarray(contact.position)[:, None] + _rot(contact.angle + math.pi) @ local)
    return pieces, False


def _scene_size(data: GraspData) -> float:
    """A drawing length (m): the larger of L_c and the half-extent of the outline and contact points."""
    points = [np.asarray(c.position) for c in data.contacts]
    if data.shape is not None:
        points.extend(np.asarray(data.shape.outline(64), dtype=float).T)
    points = np.array(points)
    half = 0.5 * float(np.max(np.ptp(points, axis=0))) if len(points) > 1 else 0.0
    return max(data.characteristic_length, half)


class _Extent:
    """Bounding box of everything drawn (annotations do not enter matplotlib's autoscaling)."""

    def __init__(self) -> None:
        self.points: list[np.ndarray] = []

    def add(self, points) -> None:
        points = np.asarray(points, dtype=float)
        self.points.append(points.reshape(2, -1) if points.ndim == 2 else points.reshape(2, 1))

    def apply(self, ax: Axes, margin: float = 0.08) -> None:
        pts = np.hstack(self.points)
        lo, hi = pts.min(axis=1), pts.max(axis=1)
        span = max(float(np.max(hi - lo)), 1e-12)
        pad = margin * span
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal", adjustable="box")


def _nice_length(span: float) -> float:
    """1, 2 or 5 times a power of ten, about a fifth of ``span``."""
    target = span / 5
    exponent = 10 ** math.floor(math.log10(target))
    for mantissa in (5, 2, 1):
        if mantissa * exponent <= target:
            return mantissa * exponent
    return exponent


def _figure_and_axes(ax: Axes | None, figsize) -> tuple[Figure, Axes]:
    if ax is None:
        fig = Figure(figsize=figsize, layout="constrained")
        return fig, fig.add_subplot()
    if not isinstance(ax, Axes):
        raise GraspInputError("ax", ax, "expected a matplotlib Axes or None")
    return _root_figure(ax), ax


def _root_figure(ax: Axes) -> Figure:
    try:
        return ax.get_figure(root=True)
    except TypeError:  # matplotlib < 3.10
        return ax.figure


def _add_scale_bar(ax: Axes, extent: _Extent) -> AnchoredSizeBar:
    pts = np.hstack(extent.points)
    span = float(np.max(np.ptp(pts, axis=1)))
    length = _nice_length(span)
    bar = AnchoredSizeBar(ax.transData, length, f"{length:g} m", loc="lower right", frameon=False,
                          size_vertical=0.0, color=OKABE_ITO["black"], pad=0.4, sep=3, borderpad=0.6)
    bar.set_gid("scale-bar")
    ax.add_artist(bar)
    return bar


def _spring_points(start: np.ndarray, direction: np.ndarray, length: float, width: float, coils: int = 5):
    """Zig-zag spring polyline (2, n) from ``start`` to ``start + length * direction``."""
    across = np.array([-direction[1], direction[0]])
    lead = 0.2
    ts = [0.0, lead]
    offsets = [0.0, 0.0]
    teeth = 2 * coils
    for i in range(teeth):
        ts.append(lead + (1 - 2 * lead) * (i + 0.5) / teeth)
        offsets.append(width if i % 2 == 0 else -width)
    ts += [1 - lead, 1.0]
    offsets += [0.0, 0.0]
    ts, offsets = np.array(ts), np.array(offsets)
    return start[:, None] + np.outer(direction, ts * length) + np.outer(across, offsets)


def _arrow(ax: Axes, start, vector, colour: str, gid: str, *, lw: float = 2.0, zorder: float = 6):
    start = np.asarray(start, dtype=float)
    end = start + np.asarray(vector, dtype=float)
    arrow = ax.annotate("", xy=tuple(end), xytext=tuple(start), xycoords="data", textcoords="data",
                        arrowprops=dict(arrowstyle="-|>", color=colour, lw=lw, shrinkA=0, shrinkB=0,
                                        mutation_scale=14), zorder=zorder)
    arrow.set_gid(gid)
    return arrow


def _number(value: float) -> str:
    """Four significant digits, without exponent between 1e3 and 1e6 (eigenvalues in N/m)."""
    return f"{value:.0f}" if 1e3 <= abs(value) < 1e6 else f"{value:.4g}"


def _label_axes_m(ax: Axes) -> None:
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


# ----------------------------------------------------------------------------------------------------------
# plot_grasp
# ----------------------------------------------------------------------------------------------------------


def _draw_finger(ax: Axes, contact: Contact, index: int, size: float, spring_scale: float,
                 extent: _Extent) -> np.ndarray:
    """Fingertip surface, finger body and spring axes of one finger. Returns the spring anchor (m)."""
    p = np.asarray(contact.position)
    n = _normal(contact)
    R = _rot(contact.angle)
    kf = contact.finger_curvature
    reach = 0.3 * size
    if kf > 0:
        half = (1.0 / kf) * min(math.pi / 2, reach * kf)  # at most the hemisphere
    else:
        half = reach
    a = np.linspace(-half, half, _SURFACE_POINTS)
    local = _local_circle(kf, a)  # finger surface in L_f (eq. (3))
    surface = p[:, None] + R @ local
    depth = max(float(-local[0].min()), 0.0) + 0.12 * size
    back = p[:, None] + R @ np.array([[-depth, -depth], [local[1, -1], local[1, 0]]])
    body = Polygon(np.hstack([surface, back]).T, closed=True, facecolor=OKABE_ITO["blue"], alpha=0.18,
                   edgecolor=OKABE_ITO["blue"], lw=0.8, zorder=2)
    body.set_gid(f"finger-{index}")
    ax.add_patch(body)
    (tip,) = ax.plot(surface[0], surface[1], color=OKABE_ITO["blue"], lw=2.0, zorder=3)
    tip.set_gid(f"fingertip-{index}")
    extent.add(surface)
    extent.add(back)
    anchor = p - depth * n
    frame = _rot(contact.angle + contact.stiffness_angle)
    for axis, (colour, label) in enumerate(((OKABE_ITO["orange"], "x"), (OKABE_ITO["green"], "y"))):
        direction = frame[:, axis]
        length = spring_scale * contact.stiffness[axis]
        coils = max(2, round(6 * length / (0.45 * size)))  # a short (soft) spring gets fewer coils
        pts = _spring_points(anchor, direction, length, 0.035 * size, coils)
        (spring,) = ax.plot(pts[0], pts[1], color=colour, lw=1.4, solid_joinstyle="miter", zorder=4,
                            ls="-" if axis == 0 else (0, (4, 1)))
        spring.set_gid(f"spring-{index}-{label}")
        extent.add(pts)
    side = R[:, 1]
    label_at = p - 0.5 * depth * n + 0.16 * size * side
    ax.text(*label_at, str(index + 1), ha="center", va="center", fontsize=10, color=OKABE_ITO["blue"],
            fontweight="bold", zorder=7, gid=f"finger-label-{index}")
    extent.add(label_at)
    return anchor


def plot_grasp(grasp, *, shape=None, load=None, ax: Axes | None = None, legend: bool = True,
               scale_bar: bool = True) -> Figure:
    """Drawing of a grasp: object, fingertips, springs, contact forces, friction cones and load (m).

    Args:
        grasp: contacts (a :class:`Contact` or a sequence) or a result-like object (see :func:`_grasp_data`).
        shape: object shape with ``outline(n) -> (2, n)`` (m); default the result's. Without one, short arcs
            of the local object circles (curvature kappa_o, eq. (3)) are drawn at the contacts.
        load: external :class:`Load`; default the result's.
        ax: axes to draw into; a new figure when None.
        legend, scale_bar: draw a legend (right of the axes in a new figure, inside given axes) and a scale
            bar (m).

    What is drawn, all in the object frame (m), equal aspect:

    * the outline (gid ``outline-0`` for a shape; ``outline-k`` per contact without one), filled grey;
    * contact points (gid ``contacts``) and the object origin (``origin``);
    * each fingertip's surface (gid ``fingertip-k``): the local circle of curvature kappa_f in L_f, whose
      centre is ``p - (1/kappa_f) (cos theta, sin theta)`` (the finger lies on the -x side of L_f); convex
      tips at most the hemisphere, flat tips a segment, concave tips an arc; the finger body behind it;
    * the spring axes of the finger frame b_f as zig-zags (gids ``spring-k-x``, ``spring-k-y``) from the back
      of the fingertip along ``Rot(theta + phi) u1`` and ``Rot(theta + phi) u2``, lengths proportional to
      s_x and s_y (one scale for all fingers);
    * the force each finger exerts ON THE OBJECT, ``-Rot(theta) f_L`` (N; ``f_L`` is the paper's reaction
      convention, eq. (16)), as an arrow starting at the contact point (gid ``force-k``); one length scale
      (m/N) for all forces and the load;
    * friction cones of rolling contacts with a friction coefficient: wedges of half-angle ``atan(mu)``
      about the inward normal ``(cos theta, sin theta)`` at the contact point (gid ``friction-cone-k``);
    * the external load force F as an arrow starting at its point q (gid ``load``) and its moment M
      (gid ``load-moment``, counter-clockwise positive);
    * a scale bar (gid ``scale-bar``) labelled in metres.

    Returns:
        The figure.
    """
    data = _grasp_data(grasp, shape=shape, load=load)
    own_figure = ax is None
    fig, ax = _figure_and_axes(ax, (7.5, 5.2))
    size = _scene_size(data)
    extent = _Extent()
    handles = []

    pieces, closed = _outline_pieces(data, size)
    for j, piece in enumerate(pieces):
        if closed:
            fill = Polygon(piece.T, closed=True, facecolor="0.88", edgecolor="none", zorder=0)
            fill.set_gid("object")
            ax.add_patch(fill)
        (line,) = ax.plot(piece[0], piece[1], color=OKABE_ITO["black"], lw=1.5, zorder=1)
        line.set_gid(f"outline-{j}")
        extent.add(piece)
    handles.append(Line2D([], [], color=OKABE_ITO["black"], lw=1.5,
                          label="object" if closed else "object surface near contacts"))
    (origin,) = ax.plot([0.0], [0.0], marker="+", color=OKABE_ITO["black"], ms=9, ls="none", zorder=5)
    origin.set_gid("origin")
    extent.add(np.zeros(2))
    handles.append(Line2D([], [], marker="+", color=OKABE_ITO["black"], ls="none", ms=9,
                          label="object frame origin"))

    s_max = max(max(c.stiffness) for c in data.contacts)
    spring_scale = 0.45 * size / s_max
    forces = [force_on_object(c) for c in data.contacts]
    load_force = np.asarray(data.load.force) if data.load is not None else np.zeros(2)
    f_max = max(max(float(np.linalg.norm(f)) for f in forces), float(np.linalg.norm(load_force)))
    force_scale = 0.45 * size / f_max if f_max > 0 else 0.0

    any_cone = False
    for k, contact in enumerate(data.contacts):
        _draw_finger(ax, contact, k, size, spring_scale, extent)
        p = np.asarray(contact.position)
        if contact.mode == "rolling" and contact.friction is not None:
            half_angle = math.degrees(math.atan(contact.friction))
            theta = math.degrees(contact.angle)
            radius = 0.35 * size
            cone = Wedge(tuple(p), radius, theta - half_angle, theta + half_angle, facecolor=OKABE_ITO["yellow"],
                         alpha=0.55, edgecolor=OKABE_ITO["orange"], lw=0.8, ls="--", zorder=2)
            cone.set_gid(f"friction-cone-{k}")
            ax.add_patch(cone)
            extent.add(p[:, None] + radius * np.array([[math.cos(math.radians(theta + s * half_angle))
                                                        for s in (-1, 0, 1)],
                                                       [math.sin(math.radians(theta + s * half_angle))
                                                        for s in (-1, 0, 1)]]))
            any_cone = True
        vector = force_scale * forces[k]
        _arrow(ax, p, vector, OKABE_ITO["vermillion"], f"force-{k}")
        extent.add(p + vector)
    positions = np.array([c.position for c in data.contacts]).T
    (points,) = ax.plot(positions[0], positions[1], ls="none", marker="o", ms=5, color=OKABE_ITO["black"],
                        zorder=8)
    points.set_gid("contacts")

    handles += [
        Line2D([], [], ls="none", marker="o", ms=5, color=OKABE_ITO["black"], label="contact point"),
        Patch(facecolor=OKABE_ITO["blue"], alpha=0.35, edgecolor=OKABE_ITO["blue"], label="fingertip"),
        Line2D([], [], color=OKABE_ITO["orange"], lw=1.4, label=r"spring $x_b$ (length $\propto s_x$)"),
        Line2D([], [], color=OKABE_ITO["green"], lw=1.4, ls=(0, (4, 1)),
               label=r"spring $y_b$ (length $\propto s_y$)"),
        Line2D([], [], ls="none", marker=r"$\longrightarrow$", ms=22, color=OKABE_ITO["vermillion"],
               label="force on the object"),
    ]
    if any_cone:
        handles.append(Patch(facecolor=OKABE_ITO["yellow"], alpha=0.55, edgecolor=OKABE_ITO["orange"], ls="--",
                             label=r"friction cone (half-angle $\arctan\mu$)"))

    if data.load is not None:
        q = np.asarray(data.load.point)
        if np.any(load_force != 0):
            vector = force_scale * load_force
            _arrow(ax, q, vector, OKABE_ITO["purple"], "load", lw=2.4)
            extent.add(q + vector)
            extent.add(q)
            handles.append(Line2D([], [], ls="none", marker=r"$\longrightarrow$", ms=22, color=OKABE_ITO["purple"],
                                  label="external load"))
        if data.load.moment != 0:
            radius = 0.12 * size
            sign = 1.0 if data.load.moment > 0 else -1.0
            angles = np.linspace(math.radians(-60), math.radians(210), 40)[:: int(sign)]
            arc = q[:, None] + radius * np.vstack([np.cos(angles), np.sin(angles)])
            moment = FancyArrowPatch(path=MplPath(arc.T), arrowstyle="-|>", color=OKABE_ITO["purple"], lw=1.8,
                                     mutation_scale=12, zorder=6)
            moment.set_gid("load-moment")
            ax.add_patch(moment)
            ax.text(*(q + np.array([0.0, 1.25 * radius])), f"M = {data.load.moment:.3g} N m", ha="center",
                    va="bottom", fontsize=8, color=OKABE_ITO["purple"])
            extent.add(q[:, None] + 1.6 * radius * np.array([[-1, 1], [-1, 1]]))
            if not np.any(load_force != 0):
                handles.append(Line2D([], [], color=OKABE_ITO["purple"], lw=1.8, label="external moment"))

    extent.apply(ax)
    _label_axes_m(ax)
    if scale_bar:
        _add_scale_bar(ax, extent)
    if legend and own_figure:  # constrained layout makes room for a figure legend, not for an axes one
        fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    elif legend:  # the caller's axes: stay inside them
        ax.legend(handles=handles, loc="best", fontsize=7, framealpha=0.85)
    return fig


# ----------------------------------------------------------------------------------------------------------
# plot_modes
# ----------------------------------------------------------------------------------------------------------


def mode_displacement(eigenvector, characteristic_length: float, amplitude: float) -> np.ndarray:
    """``eps = a D v = a (v_x, v_y, v_zeta / L_c)`` (m, m, rad) of an eigenvector v of ``D H D``.

    ``eps^T H eps = a^2 v^T D H D v``, so a unit v displaced by a (m) stores ``a^2 lambda / 2`` (J).
    """
    v = np.asarray(eigenvector, dtype=float).reshape(3)
    return amplitude * np.array([v[0], v[1], v[2] / characteristic_length])


def _rigid_motion(points: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """``Rot(zeta) q + (x, y)`` for object points q (2, n)."""
    return _rot(eps[2]) @ points + eps[:2, None]


def plot_modes(grasp, eigenvalues=None, eigenvectors=None, *, characteristic_length: float | None = None,
               shape=None, amplitude: float | None = None, axes=None) -> Figure:
    """The object displaced along each eigenvector of the scaled stiffness matrix (as Figures 4 and 8).

    The eigenvector v (a column of ``eigenvectors``) of ``D H D``, ``D = diag(1, 1, 1/L_c)``, is the object
    displacement ``eps = a D v = a (v_x, v_y, v_zeta / L_c)`` (m, m, rad); each panel shows the outline
    ``Rot(a v_zeta / L_c) q + a (v_x, v_y)`` (solid, gid ``outline-displaced-j``) over the original outline
    (dashed, gid ``outline-original-j``), the displaced contact points, and the centre of the finite rotation
    (gid ``rotation-centre``) when the mode turns the object. Titles give the eigenvalues in N/m.

    Args:
        grasp: contacts or a result-like object (contacts, shape, L_c and eigen-decomposition taken from it).
        eigenvalues: (m,) eigenvalues of ``D H D`` (N/m). With ``eigenvectors``; default the result's, else
            computed from the closed-form H (eq. (12)) with ``numpy.linalg.eigh``.
        eigenvectors: (3, m) eigenvectors as columns.
        characteristic_length: L_c (m); default the result's or shape's (see :func:`_grasp_data`).
        shape: outline source (``outline(n)``); without one, local arcs at the contacts are displaced.
        amplitude: a (m), the drawn displacement scale; default 0.15 L_c (exaggerated so the motion shows).
        axes: a sequence of m axes to draw into; a new figure with one panel per mode when None.

    Returns:
        The figure.
    """
    data = _grasp_data(grasp, shape=shape, characteristic_length=characteristic_length,
                       eigenvalues=eigenvalues, eigenvectors=eigenvectors)
    values, vectors = _scaled_eigen(data)
    L = data.characteristic_length
    a = 0.15 * L if amplitude is None else float(amplitude)
    if not (math.isfinite(a) and a > 0):
        raise GraspInputError("amplitude", amplitude, "must be a finite length > 0 (m)")
    m = values.size
    own_figure = axes is None
    if own_figure:
        fig = Figure(figsize=(3.6 * m + 0.6, 4.2), layout="constrained")
        axes = [fig.add_subplot(1, m, i + 1) for i in range(m)]
    else:
        axes = list(axes)
        if len(axes) != m or not all(isinstance(x, Axes) for x in axes):
            raise GraspInputError("axes", axes, f"expected {m} matplotlib Axes, one per mode")
        fig = _root_figure(axes[0])
    size = _scene_size(data)
    pieces, closed = _outline_pieces(data, size)
    positions = np.array([c.position for c in data.contacts]).T
    extent = _Extent()
    moved_all = []
    for i in range(m):
        eps = mode_displacement(vectors[:, i], L, a)
        moved_all.append([_rigid_motion(piece, eps) for piece in pieces])
        for piece in pieces + moved_all[-1]:
            extent.add(piece)
    for i, ax in enumerate(axes):
        colour = SERIES_COLOURS[i % len(SERIES_COLOURS)]
        eps = mode_displacement(vectors[:, i], L, a)
        for j, (piece, moved) in enumerate(zip(pieces, moved_all[i], strict=True)):
            (orig,) = ax.plot(piece[0], piece[1], color="0.45", lw=1.2, ls="--", zorder=1)
            orig.set_gid(f"outline-original-{j}")
            if closed:
                fill = Polygon(moved.T, closed=True, facecolor=colour, alpha=0.12, edgecolor="none", zorder=0)
                ax.add_patch(fill)
            (disp,) = ax.plot(moved[0], moved[1], color=colour, lw=1.8, zorder=2)
            disp.set_gid(f"outline-displaced-{j}")
        ax.plot(positions[0], positions[1], ls="none", marker="o", ms=4, color="0.45", zorder=3)
        moved_contacts = _rigid_motion(positions, eps)
        (mc,) = ax.plot(moved_contacts[0], moved_contacts[1], ls="none", marker="o", ms=4, color=colour,
                        zorder=4)
        mc.set_gid("contacts-displaced")
        ax.plot([0.0], [0.0], marker="+", color="0.45", ms=8, ls="none", zorder=3)
        (mo,) = ax.plot([eps[0]], [eps[1]], marker="+", color=colour, ms=8, ls="none", zorder=4)
        mo.set_gid("origin-displaced")
        if abs(eps[2]) > 1e-12:
            centre = np.linalg.solve(np.eye(2) - _rot(eps[2]), eps[:2])  # fixed point of the rigid motion
            if np.linalg.norm(centre) <= 1.5 * size:  # farther away it is nearly a translation
                (rc,) = ax.plot([centre[0]], [centre[1]], marker="x", ms=8, mew=2, ls="none",
                                color=OKABE_ITO["vermillion"], zorder=5)
                rc.set_gid("rotation-centre")
                extent.add(centre)
        v = np.round(vectors[:, i], 2) + 0.0  # no "-0.00"
        ax.set_title(f"mode {i + 1}: $\\lambda$ = {_number(values[i])} N/m\n"
                     f"v = ({v[0]:.2f}, {v[1]:.2f}, {v[2]:.2f})", fontsize=10)
        _label_axes_m(ax)
    for ax in axes:
        extent.apply(ax)
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.yaxis.set_major_locator(MaxNLocator(5))
    handles = [Line2D([], [], color="0.45", ls="--", lw=1.2, label="initial"),
               Line2D([], [], color=SERIES_COLOURS[0], lw=1.8, label="displaced"),
               Line2D([], [], marker="x", mew=2, ls="none", color=OKABE_ITO["vermillion"],
                      label="centre of rotation")]
    container = axes[0].figure  # the (sub)figure holding the panels
    container.suptitle(f"displacement $\\varepsilon = a\\,(v_x, v_y, v_\\zeta/L_c)$, a = {a:.3g} m, "
                 f"$L_c$ = {L:.3g} m (eigenvectors of $DHD$)", fontsize=10)
    if own_figure:
        fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=8, frameon=False)
    else:
        axes[-1].legend(handles=handles, fontsize=8, frameon=False)
    return fig


# ----------------------------------------------------------------------------------------------------------
# plot_energy_landscape
# ----------------------------------------------------------------------------------------------------------


def _energy_unit(magnitude: float) -> tuple[str, float]:
    if magnitude >= 1.0:
        return "J", 1.0
    if magnitude >= 1e-3:
        return "mJ", 1e3
    return r"$\mu$J", 1e6


def energy_along_mode(contacts, load, eigenvector, characteristic_length: float, amplitudes):
    """Exact energy change ``U(a D v) - U(0)`` (J) along an eigen-direction, from the energy reference.

    Evaluated from a = 0 outwards on each side; a sliding contact that loses its local energy minimum
    (:func:`graspopt.energy.grasp_energy` raises ArithmeticError, eq. (20)) ends that side.

    Returns:
        ``(a, dU, a_failed)``: the amplitudes that could be evaluated (ascending, contiguous about 0, m),
        the energies (J), and the amplitudes (m) where evaluation first failed on each side (may be empty).
    """
    from .energy import grasp_energy

    amplitudes = np.sort(np.asarray(amplitudes, dtype=float).reshape(-1))
    U0 = grasp_energy(contacts, np.zeros(3), load)
    failed = []
    sides = []
    for side in (amplitudes[amplitudes >= 0], amplitudes[amplitudes < 0][::-1]):
        good_a, good_u = [], []
        for a in side:
            try:
                U = grasp_energy(contacts, mode_displacement(eigenvector, characteristic_length, a), load)
            except ArithmeticError:
                failed.append(float(a))
                break
            good_a.append(a)
            good_u.append(U - U0)
        sides.append((good_a, good_u))
    (pa, pu), (na, nu) = sides
    a = np.array(na[::-1] + pa, dtype=float)
    dU = np.array(nu[::-1] + pu, dtype=float)
    return a, dU, failed


def plot_energy_landscape(contacts, load=None, eigenvalues=None, eigenvectors=None, *,
                          characteristic_length: float | None = None, amplitudes=None,
                          ax: Axes | None = None) -> Figure:
    """Exact potential energy along each eigen-direction against the quadratic model of G and H.

    Along ``eps(a) = a D v`` (v an eigenvector of ``D H D``; a in m, the rotation scaled by L_c) the figure
    shows the exact ``U(eps) - U(0)`` of the energy reference (solid, gid ``energy-mode-i``;
    :func:`graspopt.energy.grasp_energy`, eqs. (8), (11)) and the second-order model
    ``G . eps + 1/2 eps^T H eps`` (dashed, gid ``quadratic-mode-i``; G, H from
    :func:`graspopt.mechanics.grasp_gradient_hessian`, eq. (12)), which in equilibrium (G = 0) equals
    ``a^2 lambda / 2``. Where they part, the linear stability analysis stops describing the grasp. A curve
    ends (marker ``x``) where a sliding contact loses its energy minimum. Energies in J, mJ or microjoule as
    the y label says.

    Args:
        contacts: contacts or a result-like object (contacts, load, L_c, eigen-decomposition taken from it).
        load: the external :class:`Load` (default the result's, else none).
        eigenvalues, eigenvectors: of ``D H D`` (N/m; vectors as columns). Default the result's, else
            computed from the closed-form H.
        characteristic_length: L_c (m).
        amplitudes: the amplitudes a (m) to evaluate; default 41 values in [-0.5 L_c, 0.5 L_c].
        ax: axes to draw into.

    Returns:
        The figure.
    """
    from .mechanics import grasp_gradient_hessian

    data = _grasp_data(contacts, load=load, characteristic_length=characteristic_length,
                       eigenvalues=eigenvalues, eigenvectors=eigenvectors)
    values, vectors = _scaled_eigen(data)
    L = data.characteristic_length
    if amplitudes is None:
        amplitudes = np.linspace(-0.5 * L, 0.5 * L, 41)
    amplitudes = np.sort(np.asarray(amplitudes, dtype=float).reshape(-1))
    if amplitudes.size < 2 or not np.all(np.isfinite(amplitudes)):
        raise GraspInputError("amplitudes", amplitudes, "expected at least two finite amplitudes (m)")
    G, H = grasp_gradient_hessian(data.contacts, data.load)
    own_figure = ax is None
    fig, ax = _figure_and_axes(ax, (8.6, 4.4))

    curves = []
    for i in range(values.size):
        v = vectors[:, i]
        a_exact, dU, failed = energy_along_mode(data.contacts, data.load, v, L, amplitudes)
        eps = np.array([mode_displacement(v, L, a) for a in amplitudes])
        quadratic = eps @ G + 0.5 * np.einsum("ni,ij,nj->n", eps, H, eps)
        curves.append((a_exact, dU, failed, quadratic))
    magnitude = max([float(np.max(np.abs(c[3]))) for c in curves]
                    + [float(np.max(np.abs(c[1]))) for c in curves if c[1].size])
    unit, factor = _energy_unit(magnitude)

    handles = []
    any_failed = False
    for i, (a_exact, dU, failed, quadratic) in enumerate(curves):
        colour = SERIES_COLOURS[i % len(SERIES_COLOURS)]
        label = f"mode {i + 1}: $\\lambda$ = {_number(values[i])} N/m"
        (exact,) = ax.plot(a_exact, dU * factor, color=colour, lw=2.0, ls=SERIES_LINESTYLES[0], label=label)
        exact.set_gid(f"energy-mode-{i}")
        handles.append(exact)
        (quad,) = ax.plot(amplitudes, quadratic * factor, color=colour, lw=1.3, ls=(0, (5, 2)), zorder=3)
        quad.set_gid(f"quadratic-mode-{i}")
        if failed and a_exact.size:
            ends = [a_exact[0]] if any(f < 0 for f in failed) else []
            ends += [a_exact[-1]] if any(f >= 0 for f in failed) else []
            ends_u = [float(dU[0]) if e == a_exact[0] else float(dU[-1]) for e in ends]
            (stop,) = ax.plot(ends, np.array(ends_u) * factor, ls="none", marker="x", ms=9, mew=2, color=colour)
            stop.set_gid(f"energy-end-{i}")
            any_failed = True
    ax.axhline(0.0, color="0.6", lw=0.8, zorder=0)
    ax.set_xlabel(r"amplitude $a$ (m),  $\varepsilon = a\,(v_x, v_y, v_\zeta / L_c)$" + f",  $L_c$ = {L:.3g} m")
    ax.set_ylabel(f"$U(\\varepsilon) - U(0)$ ({unit})")
    handles.append(Line2D([], [], color="0.3", lw=2.0, label="exact energy (energy reference)"))
    handles.append(Line2D([], [], color="0.3", lw=1.3, ls=(0, (5, 2)),
                          label=r"quadratic model $G\cdot\varepsilon + \frac{1}{2}\varepsilon^T H \varepsilon$"))
    if any_failed:
        handles.append(Line2D([], [], color="0.3", ls="none", marker="x", ms=9, mew=2,
                              label="a sliding contact loses its energy minimum beyond"))
    if own_figure:
        fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    else:
        ax.legend(handles=handles, fontsize=7, frameon=False, loc="best")
    ax.set_ylim(bottom=min(ax.get_ylim()[0], -0.05 * magnitude * factor))
    return fig


# ----------------------------------------------------------------------------------------------------------
# Bar charts and sweeps
# ----------------------------------------------------------------------------------------------------------


def plot_eigenvalues(designs: Mapping[str, Any], *, ax: Axes | None = None) -> Figure:
    """Grouped bars of the eigenvalues of ``D H D`` (N/m) of several designs, e.g. rolling vs sliding.

    Args:
        designs: name -> eigenvalues (a sequence, N/m) or a result-like object with ``.eigenvalues``. Each
            design's eigenvalues are sorted ascending; group i holds every design's i-th smallest (bars in
            the order of the mapping, gid ``eigenvalues-<name>``).
        ax: axes to draw into.

    Returns:
        The figure.
    """
    if not isinstance(designs, Mapping) or not designs:
        raise GraspInputError("designs", designs, "expected a non-empty mapping name -> eigenvalues")
    table = {}
    for name, value in designs.items():
        value = getattr(value, "eigenvalues", value)
        try:
            arr = np.sort(np.asarray(value, dtype=float).reshape(-1))
        except (TypeError, ValueError):
            raise GraspInputError(f"designs[{name!r}]", value, "expected eigenvalues (N/m)") from None
        if arr.size == 0 or not np.all(np.isfinite(arr)):
            raise GraspInputError(f"designs[{name!r}]", value, "expected finite eigenvalues (N/m)")
        table[str(name)] = arr
    m = max(arr.size for arr in table.values())
    fig, ax = _figure_and_axes(ax, (max(5.0, 1.2 + 0.9 * m * len(table) ** 0.5 + 1.0), 4.0))
    width = 0.8 / len(table)
    for j, (name, arr) in enumerate(table.items()):
        x = np.arange(arr.size) + (j - (len(table) - 1) / 2) * width
        bars = ax.bar(x, arr, width=width * 0.95, color=SERIES_COLOURS[j % len(SERIES_COLOURS)],
                      hatch=SERIES_HATCHES[j % len(SERIES_HATCHES)], edgecolor="white", linewidth=0.5, label=name,
                      gid=f"eigenvalues-{name}")
        ax.bar_label(bars, fmt="{:.4g}", fontsize=7, padding=2)
    ax.set_xticks(np.arange(m), [f"$\\lambda_{i + 1}$" + (" (min)" if i == 0 else "") for i in range(m)])
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.set_ylabel("eigenvalue of $DHD$ (N/m)")
    ax.set_xlabel("mode (ascending eigenvalue)")
    ax.margins(y=0.12)
    ax.legend(fontsize=8, frameon=False)
    return fig


def _names_values(names, values, what: str, *, allow_nan: bool = False):
    names = [str(n) for n in names]
    try:
        values = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise GraspInputError(what, values, "expected numbers") from None
    if values.size != len(names) or not names:
        raise GraspInputError(what, values, f"expected one value per name ({len(names)})")
    if not np.all(np.isfinite(values) | (allow_nan & np.isnan(values))):
        raise GraspInputError(what, values, "must be finite" + (" or NaN" if allow_nan else ""))
    return names, values


def plot_sensitivities(names: Sequence[str], values, *, groups: Sequence[str] | None = None,
                       units: Sequence[str] | None = None, ax: Axes | None = None,
                       xlabel: str = r"$\partial\lambda_{min}/\partial p$ (N/m per unit of p)") -> Figure:
    """Horizontal bars of the sensitivities ``d lambda_min / d p`` of every parameter, grouped by finger.

    Args:
        names: parameter names (tick labels), e.g. ``"s_x"``.
        values: the derivatives (N/m per unit of the parameter, e.g. dimensionless for a stiffness in N/m,
            1/m for a force in N, N/m per rad for an angle). NaN (not differentiable: a repeated minimum
            eigenvalue) is drawn as "n/a".
        groups: a group label per parameter (e.g. ``"finger 1"``); bars of a group are drawn together in one
            colour (gid ``sensitivities-<group>``), groups in order of first appearance.
        units: each parameter's unit, appended to its tick label as "name (unit)".
        ax: axes to draw into.
        xlabel: the value axis label (state the unit).

    Returns:
        The figure.
    """
    names, values = _names_values(names, values, "values", allow_nan=True)
    groups = ["" for _ in names] if groups is None else [str(g) for g in groups]
    if len(groups) != len(names):
        raise GraspInputError("groups", groups, f"expected one group per name ({len(names)})")
    if units is not None:
        units = [str(u) for u in units]
        if len(units) != len(names):
            raise GraspInputError("units", units, f"expected one unit per name ({len(names)})")
        names = [f"{n} ({u})" for n, u in zip(names, units, strict=True)]
    order = list(dict.fromkeys(groups))
    fig, ax = _figure_and_axes(ax, (6.5, 1.4 + 0.28 * (len(names) + len(order))))
    y = 0.0
    ticks, labels = [], []
    for g_index, group in enumerate(order):
        idx = [i for i, g in enumerate(groups) if g == group]
        ys = y - np.arange(len(idx))
        ax.barh(ys, values[idx], height=0.75, color=SERIES_COLOURS[g_index % len(SERIES_COLOURS)],
                hatch=SERIES_HATCHES[g_index % len(SERIES_HATCHES)], edgecolor="white", linewidth=0.5,
                label=group or None, gid=f"sensitivities-{group}")
        for yy, i in zip(ys, idx, strict=True):
            if np.isnan(values[i]):
                ax.text(0.0, yy, " n/a (repeated eigenvalue)", va="center", ha="left", fontsize=7, color="0.3")
        ticks += list(ys)
        labels += [names[i] for i in idx]
        y = ys[-1] - 1.5
    ax.set_yticks(ticks, labels, fontsize=8)
    ax.axvline(0.0, color="0.3", lw=0.8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("parameter")
    if any(order):
        ax.legend(fontsize=8, frameon=False, loc="best")
    return fig


def _budget_items(budget) -> tuple[list[str], np.ndarray, float, str, float | None, dict | None]:
    """(names, contributions, total, total label, predicted std, Monte Carlo stats) of an ErrorBudget-like."""
    names = [str(item.label) for item in budget.items]
    values = np.array([float(item.contribution) for item in budget.items], dtype=float)
    std = getattr(budget, "predicted_std", None)
    std = float(std) if std is not None and math.isfinite(float(std)) else None
    stats = None
    quantiles = getattr(budget, "mc_loss_quantiles", None) or {}
    if getattr(budget, "n_samples", 0) and all(k in quantiles for k in ("5%", "50%", "95%")):
        valid = int(budget.n_samples) - int(getattr(budget, "n_invalid", 0))
        stats = {"lo": quantiles["5%"], "median": quantiles["50%"], "hi": quantiles["95%"],
                 "mean": float(budget.mc_loss_mean), "std": float(budget.mc_loss_std),
                 "max": float(budget.mc_loss_max), "n": valid}
    return names, values, float(budget.worst_case_loss), "worst case (sum)", std, stats


def plot_error_budget(contributions, monte_carlo_losses=None, *, total: str = "rss", top: int | None = None,
                      ax: Axes | None = None) -> Figure:
    """Error budget of ``lambda_min`` (N/m): first-order contributions, their total, and a Monte Carlo check.

    Args:
        contributions: mapping (or sequence of pairs) parameter -> the first-order loss of ``lambda_min``
            (N/m) caused by that parameter's tolerance, drawn as horizontal bars sorted by magnitude (gid
            ``contributions``); or an :class:`graspopt.analysis.ErrorBudget` (its items' ``contribution`` =
            ``|d lambda_min/dp| tol``, its ``worst_case_loss``, ``predicted_std`` and Monte Carlo statistics).
        monte_carlo_losses: optional sampled losses ``lambda_min(nominal) - lambda_min(perturbed)`` (N/m),
            drawn on the same axis as a bottom row: 5-95 % range (gid ``monte-carlo-range``), median, mean,
            maximum (gid ``monte-carlo-max``) and the standard deviation (gid ``monte-carlo-std``, ddof = 1).
        total: the total bar (gid ``total``) for plain contributions: ``"rss"`` = ``sqrt(sum c_i^2)``, the
            combined loss if the c_i are independent 1-sigma effects; ``"sum"`` = ``sum |c_i|``, the first-order
            worst case if the c_i are worst-case effects of tolerance half-widths. An ErrorBudget always shows
            its worst case (and its first-order standard deviation, gid ``predicted-std``).
        top: show only the ``top`` largest contributions and the remaining ones as one bar "k others"
            (combined like the total); the total always includes every contribution.
        ax: axes to draw into.

    Returns:
        The figure.
    """
    predicted_std = None
    stats = None
    if hasattr(contributions, "items") and hasattr(contributions, "worst_case_loss"):
        names, values, total_value, total_label, predicted_std, stats = _budget_items(contributions)
        if not names:
            raise GraspInputError("contributions", contributions, "the error budget has no toleranced parameter")
    else:
        if isinstance(contributions, Mapping):
            pairs = list(contributions.items())
        else:
            try:
                pairs = [tuple(p) for p in contributions]
            except TypeError:
                raise GraspInputError("contributions", contributions, "expected a mapping name -> loss (N/m)") \
                    from None
        if not pairs or any(len(p) != 2 for p in pairs):
            raise GraspInputError("contributions", contributions, "expected a mapping name -> loss (N/m)")
        names, values = _names_values([p[0] for p in pairs], [p[1] for p in pairs], "contributions")
        if total == "rss":
            total_value, total_label = float(np.sqrt(np.sum(values**2))), "root-sum-square"
        elif total == "sum":
            total_value, total_label = float(np.sum(np.abs(values))), "worst case (sum)"
        else:
            raise GraspInputError("total", total, 'expected "rss" or "sum"')
    order = np.argsort(-np.abs(values), kind="stable")
    names, values = [names[i] for i in order], values[order]
    if top is not None:
        if isinstance(top, bool) or not isinstance(top, int) or top < 1:
            raise GraspInputError("top", top, "expected an integer >= 1")
        if len(names) > top + 1:
            rest = values[top:]
            combined = float(np.sqrt(np.sum(rest**2))) if total_label == "root-sum-square" \
                else float(np.sum(np.abs(rest)))
            names = names[:top] + [f"{rest.size} others"]
            values = np.append(values[:top], combined)
    if monte_carlo_losses is not None:
        losses = np.asarray(monte_carlo_losses, dtype=float).reshape(-1)
        losses = losses[np.isfinite(losses)]
        if losses.size == 0:
            raise GraspInputError("monte_carlo_losses", monte_carlo_losses, "expected finite losses (N/m)")
        lo, median, hi = np.percentile(losses, [5, 50, 95])
        stats = {"lo": lo, "median": median, "hi": hi, "mean": float(losses.mean()),
                 "std": float(losses.std(ddof=1)) if losses.size > 1 else 0.0, "max": float(losses.max()),
                 "n": losses.size}
    rows = len(names) + 1 + (1 if stats is not None else 0)
    own_figure = ax is None
    fig, ax = _figure_and_axes(ax, (8.0, 1.5 + 0.3 * rows))
    y = -np.arange(len(names), dtype=float)
    ax.barh(y, values, height=0.7, color=SERIES_COLOURS[0], label="first-order contribution", gid="contributions")
    y_total = y[-1] - 1.3
    ax.barh([y_total], [total_value], height=0.7, color=SERIES_COLOURS[1], hatch="//", edgecolor="white",
            label=total_label, gid="total")
    ticks, labels = list(y) + [y_total], names + ["total"]
    if predicted_std is not None:
        ax.plot([predicted_std], [y_total], marker="^", ms=7, color=OKABE_ITO["black"], ls="none",
                label="first-order standard deviation", gid="predicted-std")
    if stats is not None:
        y_mc = y_total - 1.3
        (rng,) = ax.plot([stats["lo"], stats["hi"]], [y_mc, y_mc], color=SERIES_COLOURS[2], lw=5,
                         solid_capstyle="butt", label=f"Monte Carlo 5-95 % (n = {stats['n']})")
        rng.set_gid("monte-carlo-range")
        ax.plot([stats["median"]], [y_mc], marker="|", ms=14, mew=2, color=OKABE_ITO["black"], ls="none",
                label="Monte Carlo median")
        ax.plot([stats["mean"]], [y_mc], marker="D", ms=6, color=OKABE_ITO["vermillion"], ls="none",
                label="Monte Carlo mean")
        ax.plot([stats["max"]], [y_mc], marker="s", ms=6, color=OKABE_ITO["purple"], ls="none",
                label="Monte Carlo maximum", gid="monte-carlo-max")
        ax.plot([stats["std"]], [y_mc], marker="^", ms=7, color=SERIES_COLOURS[1], ls="none",
                label="Monte Carlo standard deviation", gid="monte-carlo-std")
        ticks.append(y_mc)
        labels.append("Monte Carlo")
    ax.set_yticks(ticks, labels, fontsize=8)
    ax.axvline(0.0, color="0.3", lw=0.8)
    ax.set_xlabel(r"loss of $\lambda_{min}$ (N/m)")
    if own_figure:
        fig.legend(loc="outside right upper", fontsize=8, frameon=False)
    else:
        ax.legend(fontsize=7, frameon=False, loc="best")
    return fig


def plot_sweep(x, values_by_mode: Mapping[str, Sequence], *, xlabel: str, ax: Axes | None = None,
               ylabel: str = r"minimum eigenvalue $\lambda_{min}$ of $DHD$ (N/m)") -> Figure:
    """Minimum eigenvalue against a swept parameter, one line per mode, the spread over starts as a band.

    Args:
        x: the swept parameter values shared by the modes (or None when every mode brings its own).
        values_by_mode: mode name -> ``(best, lo, hi)`` over ``x``, or ``(x, best, lo, hi)`` with its own x:
            the best ``lambda_min`` over the multistart runs (line, gid ``sweep-<mode>``) and the lowest and
            highest over the starts (band, gid ``sweep-band-<mode>``), in N/m. NaN (failed points) leave gaps.
        xlabel: the swept parameter's label with its unit, e.g. ``"fingertip curvature (1/m)"``.
        ax: axes to draw into.
        ylabel: the value axis label.

    Returns:
        The figure.
    """
    if not isinstance(values_by_mode, Mapping) or not values_by_mode:
        raise GraspInputError("values_by_mode", values_by_mode, "expected a mapping mode -> (x, best, lo, hi)")
    if not isinstance(xlabel, str) or not xlabel:
        raise GraspInputError("xlabel", xlabel, "give the swept parameter's name and unit")
    fig, ax = _figure_and_axes(ax, (6.5, 4.2))
    for j, (mode, series) in enumerate(values_by_mode.items()):
        series = list(series)
        if len(series) == 3:
            if x is None:
                raise GraspInputError(f"values_by_mode[{mode!r}]", "(best, lo, hi)", "needs the shared x")
            series = [x, *series]
        if len(series) != 4:
            raise GraspInputError(f"values_by_mode[{mode!r}]", len(series), "expected (x, best, lo, hi)")
        xs, best, lo, hi = (np.asarray(s, dtype=float).reshape(-1) for s in series)
        if not (xs.size == best.size == lo.size == hi.size) or xs.size == 0:
            raise GraspInputError(f"values_by_mode[{mode!r}]", (xs.size, best.size, lo.size, hi.size),
                                  "x, best, lo and hi must have the same length")
        order = np.argsort(xs, kind="stable")
        xs, best, lo, hi = xs[order], best[order], lo[order], hi[order]
        colour = SERIES_COLOURS[j % len(SERIES_COLOURS)]
        band = ax.fill_between(xs, lo, hi, color=colour, alpha=0.2, linewidth=0, label=f"{mode}: range over starts")
        band.set_gid(f"sweep-band-{mode}")
        (line,) = ax.plot(xs, best, color=colour, lw=1.8, ls=SERIES_LINESTYLES[j % len(SERIES_LINESTYLES)],
                          marker=SERIES_MARKERS[j % len(SERIES_MARKERS)], ms=4, label=f"{mode}: best")
        line.set_gid(f"sweep-{mode}")
    ax.axhline(0.0, color="0.6", lw=0.8, zorder=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8, frameon=False)
    return fig


# ----------------------------------------------------------------------------------------------------------
# Output
# ----------------------------------------------------------------------------------------------------------


def save_figure(fig: Figure, path, *, dpi: int = 150) -> Path:
    """Write a figure atomically; the format follows the suffix (.png, .svg, .pdf; none means .png).

    The file is rendered to a temporary file in the same directory and moved into place with
    :func:`os.replace`, so a reader never sees a half-written figure. Creation dates are left out of SVG and
    PDF files and SVG ids are salted with a fixed string, so that unchanged figures give unchanged files.

    Returns:
        The path written.
    """
    if not isinstance(fig, Figure):
        raise GraspInputError("fig", fig, "expected a matplotlib Figure")
    path = Path(path)
    if path.suffix == "":
        path = path.with_suffix(".png")
    fmt = _FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise GraspInputError("path", str(path), f"unsupported figure format; use one of {sorted(_FORMATS)}")
    path.parent.mkdir(parents=True, exist_ok=True)
    metadata = {"png": {"Software": None}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}[fmt]
    from .results_io import atomic_open

    # a fixed hash salt makes SVG element ids, hence the file, reproducible
    with atomic_open(path, "wb") as stream, rc_context({"svg.hashsalt": "graspopt"}):
        fig.savefig(stream, format=fmt, dpi=dpi, metadata=metadata, bbox_inches="tight", pad_inches=0.1)
    return path


# ----------------------------------------------------------------------------------------------------------
# Example
# ----------------------------------------------------------------------------------------------------------


class _Rectangle:
    """Axis-aligned rectangle centred at the origin: a minimal shape with ``outline(n)`` (m) for the example."""

    def __init__(self, half_width: float, half_height: float):
        self.half_width, self.half_height = float(half_width), float(half_height)
        self.area = 4 * self.half_width * self.half_height
        self.characteristic_length = math.sqrt(self.area / math.pi)

    def outline(self, n: int) -> np.ndarray:
        """n points counter-clockwise from (w, -h), corners included."""
        w, h = self.half_width, self.half_height
        corners = np.array([[w, -h], [w, h], [-w, h], [-w, -h], [w, -h]])
        sides = np.linalg.norm(np.diff(corners, axis=0), axis=1)
        counts = np.maximum(1, np.round(n * sides / sides.sum()).astype(int))
        counts[-1] = max(1, n - counts[:-1].sum())
        pts = [corners[i] + np.outer(np.arange(c) / c, corners[i + 1] - corners[i]) for i, c in enumerate(counts)]
        return np.vstack(pts).T


def block_example(half_width: float = 0.03, half_height: float = 0.04, tip_radius: float = 0.02,
                  stiffness=(2000.0, 800.0), normal_force: float = 10.0, friction: float | None = 0.5):
    """The block grasp of ``docs/conventions.md``: two rolling fingers on opposite flat faces.

    Fingers at ``(+-w, 0)``, pointing into the block (angles pi and 0), kappa_o = 0, hemispherical tips of
    radius r, phi = pi, normal force f_n: ``H = diag(2 s_x, 2 s_y, 2 s_y w^2 + 2 f_n (r - w))``.

    Returns:
        ``(contacts, shape)``: the two contacts and a rectangle outline of half-sizes (w, h) (m).
    """
    common = dict(object_curvature=0.0, finger_curvature=1.0 / tip_radius, stiffness=stiffness,
                  force=(-normal_force, 0.0), stiffness_angle=math.pi, mode="rolling", friction=friction)
    contacts = (Contact(position=(half_width, 0.0), angle=math.pi, **common),
                Contact(position=(-half_width, 0.0), angle=0.0, **common))
    return contacts, _Rectangle(half_width, half_height)


def render_example_figures(out_dir, result=None, *, suffix: str = ".png") -> dict[str, Path]:
    """Draw the grasp, its modes and its energy landscape and save them into ``out_dir``.

    Args:
        out_dir: directory (created if needed).
        result: contacts or a result-like object; default the block example (:func:`block_example`).
        suffix: file format (.png, .svg or .pdf).

    Returns:
        name -> path for ``grasp``, ``modes`` and ``energy``.
    """
    out_dir = Path(out_dir)
    if result is None:
        contacts, shape = block_example()
        data = _grasp_data(contacts, shape=shape)
    else:
        data = _grasp_data(result)
    values, vectors = _scaled_eigen(data)
    figures = {
        "grasp": plot_grasp(data.contacts, shape=data.shape, load=data.load),
        "modes": plot_modes(data.contacts, values, vectors, characteristic_length=data.characteristic_length,
                            shape=data.shape),
        "energy": plot_energy_landscape(data.contacts, data.load, values, vectors,
                                        characteristic_length=data.characteristic_length),
    }
    return {name: save_figure(fig, out_dir / f"{name}{suffix}") for name, fig in figures.items()}
