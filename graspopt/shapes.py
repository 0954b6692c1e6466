"""Object boundaries as smooth closed curves of a contact-location parameter ``t``.

Every shape is a counter-clockwise closed curve ``p(t)`` in the object frame (m). For a location ``t`` it
gives the point, the tangent ``dp/dt``, the direction of the *outward* normal (the tangent turned by -90 deg)
and the signed curvature ``kappa = (x'y'' - y'x'') / |p'|^3`` (1/m; convex > 0, concave < 0).

Every formula is written once in scalar arithmetic, so the same code evaluates on

* a Python float ``t``: points/tangents are numpy arrays of shape ``(2,)``, angles/curvatures are floats;
* a numpy array ``t`` of shape ``(N,)``: arrays of shape ``(2, N)`` and ``(N,)``;
* a scalar CasADi ``SX``/``MX``/``DM`` ``t``: ``2x1`` ``vertcat`` and scalar expressions, twice
  differentiable in ``t`` (the NLP uses exact Hessians). ``p[0]``, ``p[1]`` work in every case.

Parameter ranges (``period``):

* :class:`Circle`, :class:`Ellipse`, :class:`Superellipse`, :class:`FourierCurve`: an angle-like parameter,
  periodic with period ``2 pi`` and valid for every real ``t``.
* :class:`RoundedRectangle`, :class:`Polygon`: arc length (m) in ``[0, perimeter)``, also periodic. Its curvature jumps
  between ``0`` and ``1/r`` at the joints of its :attr:`~Shape.pieces`, so a free contact location must stay
  inside one piece (see :meth:`RoundedRectangle.piece_expression`).

``normal_angle`` is continuous in ``t`` for all shapes, with ``normal_angle(t + period) = normal_angle(t) +
2 pi`` (no branch cut). Only its sine and cosine matter to the mechanics, so a ``2 pi`` offset is harmless.

The formulas of :class:`Circle`, :class:`Ellipse` and :class:`Superellipse` are plain arithmetic on their
size fields (``radius``, ``semi_axes``), so a copy whose sizes are CasADi symbols (validation bypassed)
evaluates symbolically too, with a CasADi ``t``; ``area`` and ``characteristic_length`` then are expressions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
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
    _curvature,
    _is_casadi,
    _normal_angle,
    _positive,
    _positive_pair,
    _prepare,
    _real,
    _scalar,
    _vector,
)
from .shapes_curve import FourierCurve, curve_through_points
from .shapes_polygon import Polygon

__all__ = [
    "ShapeError",
    "Shape",
    "LocalGeometry",
    "Circle",
    "Ellipse",
    "Superellipse",
    "RoundedRectangle",
    "Polygon",
    "FourierCurve",
    "curve_through_points",
    "shape_from_dict",
    "SHAPE_KEYS",
    "Fingertip",
    "hemispherical_tip",
    "flat_tip",
    "concave_tip",
]


# ----------------------------------------------------------------------------------------------------------
# concrete shapes


@dataclass(frozen=True)
class Circle(Shape):
    """Circle of ``radius`` (m) about the origin: ``p(t) = r (cos t, sin t)``, ``t`` in rad, period 2 pi.

    The outward normal angle is ``t`` and the curvature is exactly ``1/r``.
    """

    radius: float
    kind: ClassVar[str] = "circle"

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _positive("radius", self.radius))

    def _evaluate(self, t, F):
        r = self.radius
        c, s = F.cos(t), F.sin(t)
        return r * c, r * s, -r * s, r * c, -r * c, -r * s, t + 0.0 * t, 1.0 / r + 0.0 * t

    @property
    def period(self) -> float:
        return TWO_PI

    @property
    def area(self) -> float:
        return math.pi * self.radius**2

    def to_dict(self) -> dict[str, Any]:
        return {"shape": self.kind, "radius": self.radius}


@dataclass(frozen=True)
class Ellipse(Shape):
    """Ellipse with ``semi_axes = (a, b)`` (m): ``p(t) = (a cos t, b sin t)``, ``t`` in rad, period 2 pi.

    Curvature ``a b / (a^2 sin^2 t + b^2 cos^2 t)^(3/2)``; the normal ``(b cos t, a sin t)`` always has a
    positive component along ``(cos t, sin t)``, so ``normal_angle`` is smooth with no branch cut.
    """

    semi_axes: tuple[float, float]
    kind: ClassVar[str] = "ellipse"

    def __post_init__(self) -> None:
        object.__setattr__(self, "semi_axes", _positive_pair("semi_axes", self.semi_axes))

    def _evaluate(self, t, F):
        a, b = self.semi_axes
        c, s = F.cos(t), F.sin(t)
        dx, dy = -a * s, b * c
        ddx, ddy = -a * c, -b * s
        return a * c, b * s, dx, dy, ddx, ddy, _normal_angle(t, dx, dy, F), _curvature(dx, dy, ddx, ddy, F)

    @property
    def period(self) -> float:
        return TWO_PI

    @property
    def area(self) -> float:
        return math.pi * self.semi_axes[0] * self.semi_axes[1]

    def to_dict(self) -> dict[str, Any]:
        return {"shape": self.kind, "semi_axes": list(self.semi_axes)}


@dataclass(frozen=True)
class Superellipse(Shape):
    """Rounded box ``|x/a|^n + |y/b|^n = 1`` with ``semi_axes = (a, b)`` (m) and an even integer ``exponent``.

    Parameterization (``t`` in rad, period 2 pi): ``p(t) = (a cos t, b sin t) / S(t)^(1/n)`` with
    ``S = cos^n t + sin^n t``, i.e. ``t`` is the polar angle of ``(x/a, y/b)``. For even ``n``, ``S`` is a
    trigonometric polynomial with ``S >= 2^(1 - n/2) > 0``, so the curve is analytic (C^inf) in ``t`` and its
    CasADi expressions have finite derivatives of every order. Non-even ``n`` is rejected: the curve
    itself is then not smooth enough at the four axis points (its curvature behaves like ``|y|^(n-2)``), and
    ``|c|^n`` has undefined higher derivatives at ``c = 0``. ``n = 2`` is the ellipse; large ``n`` approaches
    the box ``2a x 2b`` (corner curvature grows with ``n``).
    """

    semi_axes: tuple[float, float]
    exponent: int = 4
    kind: ClassVar[str] = "superellipse"
    MAX_EXPONENT: ClassVar[int] = 100

    def __post_init__(self) -> None:
        object.__setattr__(self, "semi_axes", _positive_pair("semi_axes", self.semi_axes))
        n = _real("exponent", self.exponent)
        if n < 2:
            raise ShapeError("exponent", self.exponent, "must be >= 2 (n < 2 is not a smooth convex curve)")
        if n != round(n) or round(n) % 2:
            raise ShapeError("exponent", self.exponent,
                             "must be an even integer (2, 4, 6, ...) for a smooth (C^inf) boundary")
        if n > self.MAX_EXPONENT:
            raise ShapeError("exponent", self.exponent, f"must be <= {self.MAX_EXPONENT} (ill-conditioned)")
        object.__setattr__(self, "exponent", int(round(n)))

    def _evaluate(self, t, F):
        a, b = self.semi_axes
        n = self.exponent
        c, s = F.cos(t), F.sin(t)
        if n == 2:
            u, du, ddu = 1.0 + 0.0 * t, 0.0 * t, 0.0 * t
        else:
            S = c**n + s**n
            g, dg = c * s, c * c - s * s
            h = s ** (n - 2) - c ** (n - 2)
            dh = (n - 2) * (c * s ** (n - 3) + s * c ** (n - 3))
            dS = n * g * h
            ddS = n * (dg * h + g * dh)
            u = S ** (-1.0 / n)
            du = -(1.0 / n) * S ** (-1.0 / n - 1.0) * dS
            ddu = (1.0 / n) * (1.0 / n + 1.0) * S ** (-1.0 / n - 2.0) * dS * dS \
                - (1.0 / n) * S ** (-1.0 / n - 1.0) * ddS
        x, y = a * c * u, b * s * u
        dx, dy = a * (-s * u + c * du), b * (c * u + s * du)
        ddx = a * (-c * u - 2.0 * s * du + c * ddu)
        ddy = b * (-s * u + 2.0 * c * du + s * ddu)
        # The normal is never antiparallel to (cos t, sin t) (it is D^-1 times a vector with a positive
        # component along it, D = diag(a, b)), so the reference angle t gives a continuous normal angle.
        return x, y, dx, dy, ddx, ddy, _normal_angle(t, dx, dy, F), _curvature(dx, dy, ddx, ddy, F)

    @property
    def period(self) -> float:
        return TWO_PI

    @property
    def area(self) -> float:
        a, b = self.semi_axes
        n = self.exponent
        return 4.0 * a * b * math.gamma(1.0 + 1.0 / n) ** 2 / math.gamma(1.0 + 2.0 / n)

    def to_dict(self) -> dict[str, Any]:
        return {"shape": self.kind, "semi_axes": list(self.semi_axes), "exponent": self.exponent}


class _Segment(NamedTuple):
    t0: float  # start (m of arc length)
    t1: float  # end (m)
    kind: str  # "line" or "arc"
    px: float  # line: start point; arc: centre (m)
    py: float
    phi0: float  # outward normal angle at the start (rad)
    nx: float  # line: outward normal direction (exact)
    ny: float


@dataclass(frozen=True)
class RoundedRectangle(Shape):
    """Rectangle ``2w x 2h`` (``half_size = (w, h)``, m) with circular corners of ``corner_radius`` r (m).

    ``t`` is the arc length (m) in ``[0, perimeter)``, periodic, counter-clockwise, starting at the lower
    end ``(w, -(h - r))`` of the right side. :attr:`pieces` lists ``(t_start, t_end, kind)`` with kind
    ``"line"`` (curvature 0) or ``"arc"`` (curvature 1/r); zero-length sides (r = w or r = h) are omitted.
    Each piece is half-open ``[t_start, t_end)``. The curvature (and the second derivative of ``p``) jumps at
    the joints, so **the optimizer must keep a free contact location inside one piece**: bound ``t`` by
    :meth:`piece_bounds` and use :meth:`piece_expression` (an analytic expression of that piece alone, valid
    on its closed range). The generic methods (:meth:`point`, :meth:`curvature`, ...) work on the whole
    period (CasADi: an ``if_else`` chain over the pieces, all branches finite) and are exact within a piece.
    The normal angle is piecewise linear and continuous: 0 on the right side, pi/2 on the top, etc.
    """

    half_size: tuple[float, float]
    corner_radius: float
    kind: ClassVar[str] = "rounded_rectangle"
    _segments: tuple[_Segment, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        w, h = _positive_pair("half_size", self.half_size)
        object.__setattr__(self, "half_size", (w, h))
        r = _positive("corner_radius", self.corner_radius)
        if r > min(w, h):
            raise ShapeError("corner_radius", r, f"must be <= min(half_size) = {min(w, h)!r} (m)")
        object.__setattr__(self, "corner_radius", r)
        centres = [(w - r, h - r), (-(w - r), h - r), (-(w - r), -(h - r)), (w - r, -(h - r))]
        normals = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]
        lengths = [2 * (h - r), 2 * (w - r)] * 2
        segments = []
        t = 0.0
        for i in range(4):
            phi = i * math.pi / 2
            nx, ny = normals[i]
            cx, cy = centres[i - 1]
            if lengths[i] > 0:
                segments.append(_Segment(t, t + lengths[i], "line", cx + r * nx, cy + r * ny, phi, nx, ny))
                t += lengths[i]
            arc = math.pi * r / 2
            segments.append(_Segment(t, t + arc, "arc", *centres[i], phi, 0.0, 0.0))
            t += arc
        segments[-1] = segments[-1]._replace(t1=self.perimeter)
        object.__setattr__(self, "_segments", tuple(segments))

    @property
    def perimeter(self) -> float:
        """Boundary length (m) = period."""
        w, h = self.half_size
        r = self.corner_radius
        return 4.0 * (w + h) - 8.0 * r + TWO_PI * r

    @property
    def period(self) -> float:
        return self.perimeter

    @property
    def area(self) -> float:
        w, h = self.half_size
        return 4.0 * w * h - (4.0 - math.pi) * self.corner_radius**2

    def to_dict(self) -> dict[str, Any]:
        return {"shape": self.kind, "half_size": list(self.half_size), "corner_radius": self.corner_radius}

    # pieces ---------------------------------------------------------------------------------------------

    @property
    def is_piecewise(self) -> bool:
        return True

    @property
    def pieces(self) -> list[tuple[float, float, str]]:
        return [(s.t0, s.t1, s.kind) for s in self._segments]

    def piece_index(self, t: float) -> int:
        tw = self.wrap(t)
        starts = np.array([s.t0 for s in self._segments])
        return int(np.clip(np.searchsorted(starts, tw, side="right") - 1, 0, len(starts) - 1))

    def piece_bounds(self, t: float) -> tuple[float, float]:
        """(t_start, t_end) (m) of the piece containing numeric ``t`` (wrapped into ``[0, perimeter)``)."""
        seg = self._segments[self.piece_index(t)]
        return (seg.t0, seg.t1)

    def piece_expression(self, index: int, t: Any) -> LocalGeometry:
        """:class:`LocalGeometry` of piece ``index`` alone at ``t`` (float, array or CasADi symbol).

        No ``if_else`` and no wrap-around: for a CasADi symbol the optimizer must bound ``t`` to the piece
        (``pieces[index][:2]``); outside it the expression is the analytic continuation (straight line or full
        circle). Numeric ``t`` outside the closed piece (tolerance 1e-9 perimeter) raises :class:`ShapeError`.
        """
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) \
                or not 0 <= index < len(self._segments):
            raise ShapeError("index", index, f"expected a piece index in 0..{len(self._segments) - 1}")
        seg = self._segments[int(index)]
        t, F, mode = _prepare(t)
        if mode != "casadi":
            tol = 1e-9 * self.perimeter
            if np.any(t < seg.t0 - tol) or np.any(t > seg.t1 + tol):
                raise ShapeError("t", t.tolist(),
                                 f"outside piece {index} ({seg.kind}) [{seg.t0!r}, {seg.t1!r}] (m)")
        x, y, dx, dy, _, _, angle, kappa = self._segment(seg, t)
        return LocalGeometry(_vector(x, y, mode), _vector(dx, dy, mode), _scalar(angle, t, mode),
                             _scalar(kappa, t, mode))

    # evaluation -----------------------------------------------------------------------------------------

    def _segment(self, seg: _Segment, t: Any) -> tuple[Any, ...]:
        """Formulas of one piece, finite for every real t (so if_else/where branches stay finite)."""
        F = _CA if _is_casadi(t) else _NP
        zero = 0.0 * t
        if seg.kind == "line":
            tx, ty = -seg.ny, seg.nx
            d = t - seg.t0
            return (seg.px + d * tx, seg.py + d * ty, tx + zero, ty + zero, zero, zero,
                    seg.phi0 + zero, zero)
        r = self.corner_radius
        phi = seg.phi0 + (t - seg.t0) / r
        c, s = F.cos(phi), F.sin(phi)
        return seg.px + r * c, seg.py + r * s, -s, c, -c / r, -s / r, phi, 1.0 / r + zero

    def _evaluate(self, t, F):
        period = self.perimeter
        lap = F.floor(t / period)  # derivative 0 in CasADi
        tw = t - period * lap
        values = self._segment(self._segments[0], tw)
        for seg in self._segments[1:]:
            inside = tw >= seg.t0
            values = tuple(F.where(inside, new, old) for new, old in zip(self._segment(seg, tw), values,
                                                                         strict=True))
        x, y, dx, dy, ddx, ddy, angle, kappa = values
        return x, y, dx, dy, ddx, ddy, angle + TWO_PI * lap, kappa


# ----------------------------------------------------------------------------------------------------------
# problem files


_SPECS: dict[str, tuple[type[Shape], tuple[str, ...], tuple[str, ...]]] = {
    "circle": (Circle, ("radius",), ()),
    "ellipse": (Ellipse, ("semi_axes",), ()),
    "superellipse": (Superellipse, ("semi_axes", "exponent"), ()),
    "rounded_rectangle": (RoundedRectangle, ("half_size", "corner_radius"), ()),
    "polygon": (Polygon, ("vertices", "fillet_radius"), ()),
    "curve": (FourierCurve, ("points",), ("harmonics",)),
}


#: Problem-file keys of each shape kind: ``{kind: (required, optional)}`` (besides ``"shape"``).
SHAPE_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    kind: (required, optional) for kind, (_, required, optional) in _SPECS.items()
}


def shape_from_dict(d: Mapping[str, Any]) -> Shape:
    """Shape from a problem-file dict: ``{"shape": name, ...}`` (inverse of ``Shape.to_dict``).

    ``circle``: radius; ``ellipse``: semi_axes; ``superellipse``: semi_axes, exponent; ``rounded_rectangle``:
    half_size, corner_radius; ``polygon``: vertices (list of [x, y]), fillet_radius; ``curve``: points (list of
    [x, y]) and optional harmonics. Lengths in m.
    Unknown or missing keys raise :class:`ShapeError` naming the key.
    """
    if not isinstance(d, Mapping):
        raise ShapeError("shape", d, "expected a dict with a 'shape' key")
    if "shape" not in d:
        raise ShapeError("shape", None, f"missing key 'shape' (one of {sorted(_SPECS)})")
    name = d["shape"]
    if not isinstance(name, str) or name not in _SPECS:
        raise ShapeError("shape", name, f"unknown shape; expected one of {sorted(_SPECS)}")
    cls, required, optional = _SPECS[name]
    for key in d:
        if key != "shape" and key not in required + optional:
            raise ShapeError(str(key), d[key],
                             f"unknown key for shape {name!r}; expected {list(required + optional)}")
    for key in required:
        if key not in d:
            raise ShapeError(key, None, f"missing key {key!r} for shape {name!r}")
    return cls(**{k: d[k] for k in required + optional if k in d})


# ----------------------------------------------------------------------------------------------------------
# fingertips


def hemispherical_tip(radius: float) -> float:
    """Curvature kappa_f = 1/r (1/m) of a hemispherical (round) fingertip of ``radius`` r (m)."""
    return 1.0 / _positive("radius", radius)


def flat_tip() -> float:
    """Curvature kappa_f = 0 (1/m) of a flat fingertip."""
    return 0.0


def concave_tip(radius: float) -> float:
    """Curvature kappa_f = -1/r (1/m) of a concave (cupped) fingertip of ``radius`` r (m)."""
    return -1.0 / _positive("radius", radius)


class Fingertip:
    """Fingertip curvature helpers (1/m): ``hemispherical_tip``, ``flat_tip``, ``concave_tip``."""

    hemispherical_tip = staticmethod(hemispherical_tip)
    flat_tip = staticmethod(flat_tip)
    concave_tip = staticmethod(concave_tip)
