"""Grasp drawings: the input adapter (results, reports or bare contacts), geometry helpers, and
:func:`plot_grasp` (object, fingertips, springs to ground, forces, friction cones, load, scale bars).

Part of :mod:`graspopt.plot`, which re-exports the public names; the conventions are stated there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch, Patch, Polygon, Wedge
from matplotlib.path import Path as MplPath
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

from .conventions import DEFINITENESS_RTOL, default_characteristic_length, scaled_stiffness
from .eigen import symmetric_eigen
from .model import Contact, GraspInputError, Load
from .sensitivity import REPEATED_TOLERANCE
from .style import (
    OKABE_ITO,
    format_length,
    length_unit,
    set_length_axes,
    styled,
)

_OUTLINE_POINTS = 400
_SURFACE_POINTS = 81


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


#: Marks a ``load=`` argument the caller did not give (bare contacts need it: None means "no load").
_REQUIRED: Any = object()


def _grasp_data(obj, *, shape=None, load=_REQUIRED, characteristic_length=None, eigenvalues=None,
                eigenvectors=None) -> GraspData:
    """Extract contacts, shape, load, L_c (and eigen-decomposition) from contacts or a result-like object.

    ``obj`` is a :class:`Contact`, a sequence of them, or any object with ``.contacts`` and optionally
    ``.problem`` (with ``.shape``, ``.load``, ``.characteristic_length``), ``.shape``, ``.load``,
    ``.characteristic_length``, ``.eigenvalues``, ``.eigenvectors``. Explicit keyword values win over the
    object's. L_c follows :func:`graspopt.conventions.default_characteristic_length`. Bare contacts carry no
    load, so ``load`` must then be given (``load=None`` for a grasp without one): a figure must never drop
    the load and print the eigenvalues of another grasp.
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
    if load is _REQUIRED:
        if own is None:
            raise GraspInputError("load", "missing", "bare contacts need load= (a graspopt.model.Load, or None "
                                  "for a grasp without external load); or pass the result or report")
        load = attr("load")
    if load is not None and not isinstance(load, Load):
        raise GraspInputError("load", load, "expected a graspopt.model.Load")
    length = _first(characteristic_length, attr("characteristic_length"))
    if length is not None:
        length = _check_length("characteristic_length", length)
    else:
        length = default_characteristic_length(None, shape if hasattr(shape, "characteristic_length") else None,
                                               [c.position for c in contacts])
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
    values, vectors = symmetric_eigen(scaled_stiffness(H, data.characteristic_length))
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


#: the smallest drawing length (m)
_MIN_SCENE = 1e-6


def _scene_size(data: GraspData) -> float:
    """A drawing length (m): the largest of L_c, the half-extent of the outline and contact points and the smallest
    fingertip radius, and at least 1 um (so that a grasp whose contacts nearly coincide still has a size to draw
    at: drawn lengths far below that underflow in the squares of their norms)."""
    points = [np.asarray(c.position) for c in data.contacts]
    if data.shape is not None:
        points.extend(np.asarray(data.shape.outline(64), dtype=float).T)
    points = np.array(points)
    half = 0.5 * float(np.max(np.ptp(points, axis=0))) if len(points) > 1 else 0.0
    radii = [1.0 / abs(c.finger_curvature) for c in data.contacts if c.finger_curvature != 0]
    return max(data.characteristic_length, half, min(radii) if radii else 0.0, _MIN_SCENE)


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


def _add_scale_bar(ax: Axes, extent: _Extent, unit: str = "m") -> AnchoredSizeBar:
    pts = np.hstack(extent.points)
    span = float(np.max(np.ptp(pts, axis=1)))
    length = _nice_length(span)
    bar = AnchoredSizeBar(ax.transData, length, f"{format_length(length, unit)} {unit}", loc="lower right",
                          frameon=False, size_vertical=0.0, color=OKABE_ITO["black"], pad=0.4, sep=3, borderpad=0.6)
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
    """Four significant digits, without exponent between 1e3 and 1e6 (eigenvalues in N/m); zero as "0"."""
    if value == 0:
        return "0"
    return f"{value:.0f}" if 1e3 <= abs(value) < 1e6 else f"{value:.4g}"


def _shown_eigenvalues(values: np.ndarray) -> np.ndarray:
    """The eigenvalues as printed: those below ``DEFINITENESS_RTOL`` of the largest magnitude are exactly 0.

    Round-off leaves a zero eigenvalue (a free direction) at about 1e-13 of the scale, e.g. -2.4e-29 N/m; the
    figures print it as 0, the value the stability rule (:mod:`graspopt.conventions`) reads it as.
    """
    values = np.asarray(values, dtype=float)
    scale = float(np.max(np.abs(values))) if values.size else 0.0
    return np.where(np.abs(values) <= DEFINITENESS_RTOL * scale, 0.0, values)


def _repeated_groups(values: np.ndarray) -> list[list[int]]:
    """Groups (indices, >= 2 each) of eigenvalues equal within ``REPEATED_TOLERANCE`` of the largest magnitude."""
    values = np.asarray(values, dtype=float)
    scale = max(float(np.max(np.abs(values))), 1e-300) if values.size else 1.0
    order = np.argsort(values, kind="stable")
    groups, current = [], [int(order[0])] if values.size else []
    for i, j in zip(order[:-1], order[1:], strict=True):
        if values[j] - values[i] <= REPEATED_TOLERANCE * scale:
            current.append(int(j))
        else:
            groups.append(current)
            current = [int(j)]
    groups.append(current)
    return [sorted(g) for g in groups if len(g) >= 2]


def _repeated_note(values: np.ndarray) -> str:
    """A sentence for the figure when eigenvalues repeat, else ""."""
    parts = []
    shown = _shown_eigenvalues(values)
    for group in _repeated_groups(values):
        names = " = ".join(f"$\\lambda_{i + 1}$" for i in group)
        parts.append(f"{names} = {_number(shown[group[0]])} N/m is repeated: the modes shown are one arbitrary "
                     "basis of its eigenspace")
    return "; ".join(parts)


def _axes_unit(units: str, size: float) -> str:
    return length_unit(units, size)


# ----------------------------------------------------------------------------------------------------------
# plot_grasp
# ----------------------------------------------------------------------------------------------------------


def _ground(anchor_end: np.ndarray, direction: np.ndarray, width: float) -> np.ndarray:
    """Polyline (2, n) of a hatched ground at a spring's far end: a base across the spring and short strokes."""
    across = np.array([-direction[1], direction[0]])
    base = [anchor_end - width * across, anchor_end + width * across]
    pts = [base[0], base[1], np.full(2, np.nan)]
    for s in np.linspace(-1.0, 1.0, 5):
        start = anchor_end + s * width * across
        pts += [start, start + 0.5 * width * (direction - across), np.full(2, np.nan)]
    return np.array(pts).T


def _draw_finger(ax: Axes, contact: Contact, index: int, size: float, s_max: float,
                 extent: _Extent) -> np.ndarray:
    """Fingertip surface, finger body, springs and their ground of one finger. Returns the spring anchor (m).

    Both springs have one drawn length (0.35 of the scene size); the stiffness is the line width (from 0.6 to
    2.6 points over 0..max s) and the label (gid ``stiffness-label-k``).
    """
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
    length = SPRING_LENGTH * size
    for axis, (colour, label) in enumerate(((OKABE_ITO["orange"], "x"), (OKABE_ITO["green"], "y"))):
        direction = frame[:, axis]
        pts = _spring_points(anchor, direction, length, 0.035 * size, 4)
        (spring,) = ax.plot(pts[0], pts[1], color=colour, lw=_spring_width(contact.stiffness[axis], s_max),
                            solid_joinstyle="miter", zorder=4, ls="-" if axis == 0 else (0, (4, 1)))
        spring.set_gid(f"spring-{index}-{label}")
        extent.add(pts)
        ground = _ground(anchor + length * direction, direction, 0.06 * size)
        (g,) = ax.plot(ground[0], ground[1], color="0.3", lw=0.9, zorder=4)
        g.set_gid(f"ground-{index}-{label}")
        extent.add(ground[:, np.isfinite(ground[0])])
    side = R[:, 1]
    label_at = p - 0.5 * depth * n + 0.16 * size * side
    ax.text(*label_at, str(index), ha="center", va="center", fontsize=9, color=OKABE_ITO["blue"],
            fontweight="bold", zorder=7, gid=f"finger-label-{index}")
    extent.add(label_at)
    text_at = anchor - 0.16 * size * side
    ax.text(*text_at, f"{_number(contact.stiffness[0])}, {_number(contact.stiffness[1])} N/m", ha="center",
            va="center", fontsize=6.5, color="0.2", zorder=7, gid=f"stiffness-label-{index}",
            bbox=dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor="none", alpha=0.8))
    extent.add(text_at)
    return anchor


#: Drawn length of every spring, as a fraction of the scene size.
SPRING_LENGTH = 0.35


def _spring_width(stiffness: float, s_max: float) -> float:
    """Line width (points) of a spring of ``stiffness`` (N/m): 0.6 + 2.0 s / s_max."""
    return 0.6 + 2.0 * stiffness / s_max if s_max > 0 else 0.6


def _add_force_bar(ax: Axes, force_scale: float, f_max: float, unit_text: str) -> AnchoredSizeBar | None:
    """A scale for the force arrows: a bar of a round force (N) at the drawing's m-per-N scale."""
    if not (force_scale > 0 and f_max > 0):
        return None
    force = _nice_length(2.5 * f_max)  # 1, 2 or 5 x 10^k N, about half the largest force
    bar = AnchoredSizeBar(ax.transData, force * force_scale, f"{force:g} N", loc="lower left", frameon=False,
                          size_vertical=0.0, color=OKABE_ITO["vermillion"], pad=0.4, sep=3, borderpad=0.6)
    bar.set_gid("force-scale-bar")
    bar.force_newtons = force  # what the bar stands for, read by the tests
    ax.add_artist(bar)
    return bar


@styled
def plot_grasp(grasp, *, shape=None, load=_REQUIRED, ax: Axes | None = None, legend: bool = True,
               scale_bar: bool = True, units: str = "auto") -> Figure:
    """Drawing of a grasp: object, fingertips, springs, contact forces, friction cones and load.

    Args:
        grasp: a result-like object (see :func:`_grasp_data`: a ``SolveResult``, an analysis report), or bare
            contacts (a :class:`Contact` or a sequence), which then need ``load=``.
        shape: object shape with ``outline(n) -> (2, n)`` (m); default the result's. Without one, short arcs
            of the local object circles (curvature kappa_o, eq. (3)) are drawn at the contacts.
        load: external :class:`Load` (None: no load); default the result's; required for bare contacts.
        ax: axes to draw into; a new figure when None.
        legend, scale_bar: draw a legend (right of the axes: a figure legend in a new figure, an axes legend
            anchored outside given axes, which a constrained or tight layout makes room for), a length
            scale bar and a force scale bar.
        units: "auto" (mm for objects under 1 m), "m" or "mm": the unit of the tick labels and scale bar. The
            drawn data stay in metres.

    What is drawn, all in the object frame, equal aspect:

    * the outline (gid ``outline-0`` for a shape; ``outline-k`` per contact without one), filled grey;
    * contact points (gid ``contacts``) and the object origin (``origin``);
    * each fingertip's surface (gid ``fingertip-k``): the local circle of curvature kappa_f in L_f, whose
      centre is ``p - (1/kappa_f) (cos theta, sin theta)`` (the finger lies on the -x side of L_f); convex
      tips at most the hemisphere, flat tips a segment, concave tips an arc; the finger body behind it,
      numbered as in the problem file (``fingers[0]`` is 0, gid ``finger-label-k``);
    * the spring axes of the finger frame b_f as zig-zags (gids ``spring-k-x``, ``spring-k-y``) from the back
      of the fingertip along ``Rot(theta + phi) u1`` and ``Rot(theta + phi) u2`` to a hatched ground
      (``ground-k-x``, ``ground-k-y``), all of one drawn length; the stiffness is the line width and the
      label ``s_x, s_y N/m`` (``stiffness-label-k``);
    * the force each finger exerts ON THE OBJECT, ``-Rot(theta) f_L`` (N; ``f_L`` is the paper's reaction
      convention, eq. (16)), as an arrow starting at the contact point (gid ``force-k``); one length scale
      (m/N) for all forces and the load, shown by the force scale bar (``force-scale-bar``);
    * friction cones of rolling contacts with a friction coefficient: wedges of half-angle ``atan(mu)``
      about the inward normal ``(cos theta, sin theta)`` at the contact point (gid ``friction-cone-k``);
    * the external load force F as an arrow starting at its point q (gid ``load``) and its moment M
      (gid ``load-moment``, counter-clockwise positive);
    * a length scale bar (gid ``scale-bar``) in ``units``.

    Returns:
        The figure.
    """
    data = _grasp_data(grasp, shape=shape, load=load)
    own_figure = ax is None
    fig, ax = _figure_and_axes(ax, (6.0, 4.2))
    size = _scene_size(data)
    unit = _axes_unit(units, size)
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
    forces = [force_on_object(c) for c in data.contacts]
    load_force = np.asarray(data.load.force) if data.load is not None else np.zeros(2)
    f_max = max(max(float(np.linalg.norm(f)) for f in forces), float(np.linalg.norm(load_force)))
    force_scale = 0.45 * size / f_max if f_max > 0 else 0.0

    any_cone = False
    for k, contact in enumerate(data.contacts):
        _draw_finger(ax, contact, k, size, s_max, extent)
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
        Patch(facecolor=OKABE_ITO["blue"], alpha=0.35, edgecolor=OKABE_ITO["blue"], label="fingertip k"),
        Line2D([], [], color=OKABE_ITO["orange"], lw=1.6, label=r"spring $x_b$ (width $\propto s_x$)"),
        Line2D([], [], color=OKABE_ITO["green"], lw=1.6, ls=(0, (4, 1)),
               label=r"spring $y_b$ (width $\propto s_y$)"),
        Line2D([], [], ls="none", marker=r"$\longrightarrow$", ms=18, color=OKABE_ITO["vermillion"],
               label="force on the object"),
    ]
    if any_cone:
        handles.append(Patch(facecolor=OKABE_ITO["yellow"], alpha=0.55, edgecolor=OKABE_ITO["orange"], ls="--",
                             label=r"friction cone ($\arctan\mu$)"))

    if data.load is not None:
        q = np.asarray(data.load.point)
        if np.any(load_force != 0):
            vector = force_scale * load_force
            _arrow(ax, q, vector, OKABE_ITO["purple"], "load", lw=2.4)
            extent.add(q + vector)
            extent.add(q)
            handles.append(Line2D([], [], ls="none", marker=r"$\longrightarrow$", ms=18, color=OKABE_ITO["purple"],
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
                    va="bottom", fontsize=8, color=OKABE_ITO["purple"], gid="load-moment-label")
            extent.add(q[:, None] + 1.6 * radius * np.array([[-1, 1], [-1, 1]]))
            if not np.any(load_force != 0):
                handles.append(Line2D([], [], color=OKABE_ITO["purple"], lw=1.8, label="external moment"))

    extent.apply(ax, margin=0.14 if scale_bar else 0.08)  # room for the scale bars in the corners
    set_length_axes(ax, unit)
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.yaxis.set_major_locator(MaxNLocator(5))
    if scale_bar:
        _add_scale_bar(ax, extent, unit)
        _add_force_bar(ax, force_scale, f_max, unit)
    if legend and own_figure:  # constrained layout makes room for a figure legend, not for an axes one
        fig.legend(handles=handles, loc="outside right upper", fontsize=7.5)
    elif legend:  # the caller's axes: right of them (as the charts' legends), never over the object or arrows
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=6.5,
                  frameon=False)
    return fig


