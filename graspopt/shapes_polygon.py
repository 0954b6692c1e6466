"""Simple polygons with every corner rounded (convex corners convex arcs, reflex corners concave arcs of
curvature -1/r), parameterized by arc length (m). Part of :mod:`graspopt.shapes`, which re-exports
:class:`Polygon` and states the conventions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import numpy as np

from .shapes_base import (
    _CA,
    _NP,
    TWO_PI,
    LocalGeometry,
    Shape,
    ShapeError,
    _is_casadi,
    _positive,
    _prepare,
    _scalar,
    _vector,
    point_pairs,
)
from .shapes_curve import _self_intersects, _shoelace


class _Piece(NamedTuple):
    t0: float  # start (m of arc length)
    t1: float  # end (m)
    kind: str  # "line", "arc" (convex, curvature 1/r) or "concave_arc" (reflex corner, curvature -1/r)
    px: float  # line: start point; arc: centre (m)
    py: float
    phi0: float  # outward normal angle at the start (rad)
    tx: float  # line: unit tangent (exact, from the vertices)
    ty: float
    sign: float  # arc: +1 convex, -1 concave


@dataclass(frozen=True)
class Polygon(Shape):
    """Simple polygon (convex or not) with every corner rounded by a circular fillet of ``fillet_radius`` r (m).

    ``vertices`` (m, object frame) may be given counter-clockwise or clockwise; they are stored counter-clockwise
    (a clockwise list is reversed, keeping ``vertices[0]`` first). A convex corner with exterior angle ``a > 0`` is
    a convex arc (curvature 1/r, normal turning by ``a``), a reflex corner (``a < 0``) a concave arc (curvature
    -1/r); each fillet is tangent to both edges at ``r tan(|a|/2)`` from the vertex.

    ``t`` is the arc length (m) along the rounded boundary, in ``[0, perimeter)``, periodic, counter-clockwise,
    starting where the fillet of ``vertices[0]`` meets edge 0 (``vertices[0] -> vertices[1]``): the pieces are
    line 0, the fillet of vertex 1, line 1, ..., the fillet of vertex 0; zero-length lines (fillets that meet)
    are omitted. As for :class:`RoundedRectangle` the curvature jumps at the joints, so a free location must stay
    inside one piece (:meth:`piece_bounds`, :meth:`piece_expression`).

    Validated: at least 3 vertices, no repeated vertex, no vertex on the line of its neighbours, no
    self-intersection (of the polygon or of the rounded boundary), and ``r`` small enough that the two fillets of
    every edge fit on it (the error names the edge and the largest radius that fits).
    """

    vertices: tuple[tuple[float, float], ...]
    fillet_radius: float
    kind: ClassVar[str] = "polygon"
    _pieces: tuple[_Piece, ...] = field(init=False, repr=False, compare=False)
    _exterior: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = _polygon_vertices(self.vertices)
        n = len(pts)
        original = list(range(n))  # user's index of each stored vertex, for messages
        if _shoelace(pts.T) < 0:
            pts = np.concatenate([pts[:1], pts[:0:-1]])
            original = [0] + original[:0:-1]
        object.__setattr__(self, "vertices", tuple((float(x), float(y)) for x, y in pts))
        r = _positive("fillet_radius", self.fillet_radius)
        object.__setattr__(self, "fillet_radius", r)
        edges = np.roll(pts, -1, axis=0) - pts
        lengths = np.hypot(edges[:, 0], edges[:, 1])
        d = edges / lengths[:, None]
        dp = np.roll(d, 1, axis=0)  # direction of the edge arriving at vertex i
        exterior = np.arctan2(dp[:, 0] * d[:, 1] - dp[:, 1] * d[:, 0], np.sum(dp * d, axis=1))
        for i in range(n):
            if abs(exterior[i]) < 1e-9:
                raise ShapeError(f"vertices[{original[i]}]", self.vertices[i],
                                 "lies on the straight line through its neighbours; remove it")
        object.__setattr__(self, "_exterior", tuple(float(a) for a in exterior))
        tangent = r * np.tan(np.abs(exterior) / 2)  # distance from vertex i to its fillet's ends (m)
        need = tangent + np.roll(tangent, -1)
        fits = lengths / (need / r)  # the largest radius that fits each edge (m)
        violated = np.flatnonzero(need > lengths * (1 + 1e-12))
        if violated.size:
            j = int(violated[np.argmin(fits[violated])])
            a, b = original[j], original[(j + 1) % n]
            edge = n - 1 if {a, b} == {0, n - 1} else min(a, b)  # the edge's number in the given order
            raise ShapeError("fillet_radius", r,
                             f"too large for edge {edge} (vertices[{a}] -> vertices[{b}], length {lengths[j]:.6g} m):"
                             f" its two fillets need {need[j]:.6g} m; the largest radius that fits this edge is "
                             f"{fits[j]:.6g} m (every edge: {fits.min():.6g} m)")
        pieces = []
        t, phi = 0.0, math.atan2(-d[0, 0], d[0, 1])  # outward normal of edge 0: its direction turned by -90 deg
        for j in range(n):
            k = (j + 1) % n
            tx, ty = float(d[j, 0]), float(d[j, 1])
            line = float(lengths[j] - tangent[j] - tangent[k])
            start = pts[j] + tangent[j] * d[j]
            if line > 1e-12 * lengths[j]:
                pieces.append(_Piece(t, t + line, "line", float(start[0]), float(start[1]), phi, tx, ty, 0.0))
                t += line
            sign = 1.0 if exterior[k] > 0 else -1.0
            joint = pts[k] - tangent[k] * d[j]
            cx, cy = joint[0] - sign * r * ty, joint[1] + sign * r * tx  # T - sign r n, n = (t_y, -t_x)
            arc = r * abs(float(exterior[k]))
            pieces.append(_Piece(t, t + arc, "arc" if sign > 0 else "concave_arc", float(cx), float(cy), phi,
                                 0.0, 0.0, sign))
            t += arc
            phi += float(exterior[k])
        object.__setattr__(self, "_pieces", tuple(pieces))
        # the polygon is simple; its rounded boundary could still cross itself where a fillet reaches a nearby edge:
        # checked on the chords of the arcs (8 per arc, each piece by its own formula)
        samples = [np.stack(self._piece(p, np.linspace(p.t0, p.t1, 2 if p.kind == "line" else 9)[:-1])[:2])
                   for p in pieces]
        if _self_intersects(np.concatenate(samples, axis=1).T):
            raise ShapeError("fillet_radius", r, "the rounded boundary intersects itself (a fillet reaches another "
                                                 "edge); use a smaller fillet_radius")

    @property
    def exterior_angles(self) -> tuple[float, ...]:
        """Signed exterior angle a_i (rad) at each stored vertex: > 0 convex, < 0 reflex; they sum to 2 pi."""
        return self._exterior

    @property
    def perimeter(self) -> float:
        """Boundary length (m) = period: the sum of the straight parts and the fillet arcs r |a_i|."""
        return self._pieces[-1].t1

    @property
    def period(self) -> float:
        return self.perimeter

    @property
    def area(self) -> float:
        """Polygon area minus r^2 (tan(a/2) - a/2) per convex corner, plus r^2 (tan(|a|/2) - |a|/2) per reflex
        corner (m^2)."""
        r = self.fillet_radius
        corners = sum(math.copysign(r * r * (math.tan(abs(a) / 2) - abs(a) / 2), a) for a in self._exterior)
        return _shoelace(np.array(self.vertices).T) - corners

    def to_dict(self) -> dict[str, Any]:
        return {"shape": self.kind, "vertices": [list(v) for v in self.vertices],
                "fillet_radius": self.fillet_radius}

    # pieces ---------------------------------------------------------------------------------------------

    @property
    def is_piecewise(self) -> bool:
        return True

    @property
    def pieces(self) -> list[tuple[float, float, str]]:
        """``(t_start, t_end, kind)``, kind ``"line"``, ``"arc"`` (convex fillet) or ``"concave_arc"``."""
        return [(p.t0, p.t1, p.kind) for p in self._pieces]

    def piece_index(self, t: float) -> int:
        tw = self.wrap(t)
        starts = np.array([p.t0 for p in self._pieces])
        return int(np.clip(np.searchsorted(starts, tw, side="right") - 1, 0, len(starts) - 1))

    def piece_bounds(self, t: float) -> tuple[float, float]:
        """(t_start, t_end) (m) of the piece containing numeric ``t`` (wrapped into ``[0, perimeter)``)."""
        piece = self._pieces[self.piece_index(t)]
        return (piece.t0, piece.t1)

    def piece_expression(self, index: int, t: Any) -> LocalGeometry:
        """:class:`LocalGeometry` of piece ``index`` alone at ``t`` (float, array or CasADi symbol).

        No ``if_else`` and no wrap-around: for a CasADi symbol the optimizer must bound ``t`` to the piece; outside
        it the expression is the analytic continuation (line or full circle). Numeric ``t`` outside the closed
        piece (tolerance 1e-9 perimeter) raises :class:`ShapeError`.
        """
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) \
                or not 0 <= index < len(self._pieces):
            raise ShapeError("index", index, f"expected a piece index in 0..{len(self._pieces) - 1}")
        piece = self._pieces[int(index)]
        t, F, mode = _prepare(t)
        if mode != "casadi":
            tol = 1e-9 * self.perimeter
            if np.any(t < piece.t0 - tol) or np.any(t > piece.t1 + tol):
                raise ShapeError("t", t.tolist(),
                                 f"outside piece {index} ({piece.kind}) [{piece.t0!r}, {piece.t1!r}] (m)")
        x, y, dx, dy, _, _, angle, kappa = self._piece(piece, t)
        return LocalGeometry(_vector(x, y, mode), _vector(dx, dy, mode), _scalar(angle, t, mode),
                             _scalar(kappa, t, mode))

    # evaluation -----------------------------------------------------------------------------------------

    def _piece(self, piece: _Piece, t: Any) -> tuple[Any, ...]:
        """Formulas of one piece, finite for every real t (so if_else/where branches stay finite)."""
        F = _CA if _is_casadi(t) else _NP
        zero = 0.0 * t
        if piece.kind == "line":
            d = t - piece.t0
            return (piece.px + d * piece.tx, piece.py + d * piece.ty, piece.tx + zero, piece.ty + zero, zero, zero,
                    piece.phi0 + zero, zero)
        r, sign = self.fillet_radius, piece.sign
        phi = piece.phi0 + sign * (t - piece.t0) / r
        c, s = F.cos(phi), F.sin(phi)
        return (piece.px + sign * r * c, piece.py + sign * r * s, -s, c, -sign * c / r, -sign * s / r, phi,
                sign / r + zero)

    def _evaluate(self, t, F):
        period = self.perimeter
        lap = F.floor(t / period)  # derivative 0 in CasADi
        tw = t - period * lap
        values = self._piece(self._pieces[0], tw)
        for piece in self._pieces[1:]:
            inside = tw >= piece.t0
            values = tuple(F.where(inside, new, old) for new, old in zip(self._piece(piece, tw), values,
                                                                         strict=True))
        x, y, dx, dy, ddx, ddy, angle, kappa = values
        return x, y, dx, dy, ddx, ddy, angle + TWO_PI * lap, kappa


def _polygon_vertices(vertices: Any) -> np.ndarray:
    """Vertices as an (N, 2) array, validated: N >= 3, finite, no repeated vertex, no self-intersection."""
    pts = point_pairs("vertices", vertices)
    n = len(pts)
    if n < 3:
        raise ShapeError("vertices", vertices, f"a polygon needs at least 3 vertices, got {n}")
    size = float(np.ptp(pts, axis=0).max())
    for i in range(n):
        for j in range(i + 1, n):
            if np.hypot(*(pts[i] - pts[j])) <= 1e-12 * size:
                hint = " (do not repeat the first vertex at the end)" if (i, j) == (0, n - 1) else ""
                raise ShapeError(f"vertices[{j}]", pts[j].tolist(), f"repeats vertices[{i}]{hint}")
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        for j in range(i + 1, n):
            if (j - i) % n in (1, n - 1):
                continue
            c, e = pts[j], pts[(j + 1) % n]
            if _segments_meet(a, b, c, e, 1e-12 * size * size):
                raise ShapeError("vertices", vertices,
                                 f"the polygon intersects itself: edge {i} (vertices[{i}] -> vertices[{(i + 1) % n}]) "
                                 f"meets edge {j} (vertices[{j}] -> vertices[{(j + 1) % n}])")
    if not abs(_shoelace(pts.T)) > 1e-12 * size * size:
        raise ShapeError("vertices", vertices, "the polygon encloses no area")
    return pts


def _segments_meet(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, tol: float) -> bool:
    """Whether the closed segments ab and cd share a point (touching counts; ``tol`` in m^2 for collinearity)."""
    def orient(p, q, s):
        value = (q[0] - p[0]) * (s[1] - p[1]) - (q[1] - p[1]) * (s[0] - p[0])
        return 0 if abs(value) <= tol else (1 if value > 0 else -1)

    def on_segment(p, q, s):  # s collinear with pq: inside its bounding box
        return min(p[0], q[0]) <= s[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= s[1] <= max(p[1], q[1])

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if o1 * o2 < 0 and o3 * o4 < 0:
        return True
    return ((o1 == 0 and on_segment(a, b, c)) or (o2 == 0 and on_segment(a, b, d))
            or (o3 == 0 and on_segment(c, d, a)) or (o4 == 0 and on_segment(c, d, b)))
