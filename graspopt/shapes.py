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
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, ClassVar, NamedTuple

import casadi as ca
import numpy as np

from .model import _finite_scalar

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

TWO_PI = 2.0 * math.pi
_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


class ShapeError(ValueError):
    """Invalid shape input. The message names the field and the offending value."""

    def __init__(self, field_name: str, value: Any, reason: str):
        self.field = field_name
        self.value = value
        self.reason = reason
        text = repr(value)
        if len(text) > 120:
            text = text[:117] + "..."
        super().__init__(f"{field_name} = {text}: {reason}")


class LocalGeometry(NamedTuple):
    """Boundary geometry at ``t``: point (m), tangent dp/dt, outward normal angle (rad), curvature (1/m)."""

    point: Any
    tangent: Any
    normal_angle: Any
    curvature: Any


# ----------------------------------------------------------------------------------------------------------
# backend selection and argument handling

_NP = SimpleNamespace(sin=np.sin, cos=np.cos, atan2=np.arctan2, sqrt=np.sqrt, floor=np.floor, where=np.where)
_CA = SimpleNamespace(sin=ca.sin, cos=ca.cos, atan2=ca.atan2, sqrt=ca.sqrt, floor=ca.floor, where=ca.if_else)


def _is_casadi(value: Any) -> bool:
    return isinstance(value, _CASADI_TYPES)


def _prepare(t: Any) -> tuple[Any, SimpleNamespace, str]:
    """(t, ops, mode) with mode in {"scalar", "array", "casadi"}; numeric t is validated finite."""
    if _is_casadi(t):
        if t.shape != (1, 1):
            raise ShapeError("t", t.shape, "a CasADi location must be a scalar (1x1)")
        return t, _CA, "casadi"
    if isinstance(t, (bool, np.bool_, str, bytes)):
        raise ShapeError("t", t, "expected a real number, a numpy array or a CasADi scalar")
    try:
        arr = np.asarray(t, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError("t", t, "expected a real number, a numpy array or a CasADi scalar") from None
    if not np.all(np.isfinite(arr)):
        raise ShapeError("t", t, "must be finite (no NaN or infinity)")
    return arr, _NP, ("scalar" if arr.ndim == 0 else "array")


def _vector(x: Any, y: Any, mode: str) -> Any:
    if mode == "casadi":
        return ca.vertcat(x, y)
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    return np.stack([x, y])


def _scalar(v: Any, t: Any, mode: str) -> Any:
    if mode == "casadi":
        return v if _is_casadi(v) else type(t)(v)
    v = np.broadcast_to(np.asarray(v, dtype=float), np.shape(t))
    return float(v) if mode == "scalar" else np.array(v)


# ----------------------------------------------------------------------------------------------------------
# input validation


def _real(name: str, value: Any) -> float:
    return _finite_scalar(name, value, ShapeError)


def _positive(name: str, value: Any) -> float:
    value = _real(name, value)
    if not value > 0:
        raise ShapeError(name, value, "must be > 0 (m)")
    return value


def _positive_pair(name: str, value: Any) -> tuple[float, float]:
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or len(value) != 2:
        raise ShapeError(name, value, "expected a pair of positive lengths (m)")
    try:
        pair = tuple(_real(name, v) for v in value)
    except ShapeError:
        raise ShapeError(name, value, "expected a pair of finite real numbers (m)") from None
    if not (pair[0] > 0 and pair[1] > 0):
        raise ShapeError(name, value, "both lengths must be > 0 (m)")
    return pair  # type: ignore[return-value]


def _curvature(dx: Any, dy: Any, ddx: Any, ddy: Any, F: SimpleNamespace) -> Any:
    """Signed curvature (x'y'' - y'x'') / |p'|^3 (1/m) of a counter-clockwise curve."""
    speed2 = dx * dx + dy * dy
    return (dx * ddy - dy * ddx) / (speed2 * F.sqrt(speed2))


def _normal_angle(ref: Any, dx: Any, dy: Any, F: SimpleNamespace) -> Any:
    """Angle (rad) of the outward normal n = (y', -x'), measured from a reference angle ``ref``.

    ``ref + atan2(u x n, u . n)`` with ``u = (cos ref, sin ref)`` equals the normal's direction (mod 2 pi) and
    is continuous wherever ``n`` is not antiparallel to ``u``; each shape picks ``ref`` to guarantee that.
    """
    c, s = F.cos(ref), F.sin(ref)
    return ref + F.atan2(-c * dx - s * dy, c * dy - s * dx)


# ----------------------------------------------------------------------------------------------------------
# base class


class Shape(ABC):
    """A counter-clockwise closed boundary curve of a planar object, parameterized by a location ``t``.

    Subclasses implement :meth:`_evaluate`, :attr:`period`, :attr:`area` and :meth:`to_dict`.
    """

    kind: ClassVar[str] = ""

    @abstractmethod
    def _evaluate(self, t: Any, F: SimpleNamespace) -> tuple[Any, ...]:
        """(x, y, x', y', x'', y'', normal_angle, curvature) at t with the ops F (numpy or casadi)."""

    @property
    @abstractmethod
    def period(self) -> float:
        """Length of the parameter range (2 pi for angle parameters, the perimeter in m for arc length)."""

    @property
    @abstractmethod
    def area(self) -> float:
        """Enclosed area (m^2)."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """Problem-file description; :func:`shape_from_dict` is its inverse."""

    # public evaluation -----------------------------------------------------------------------------------

    def geometry(self, t: Any) -> LocalGeometry:
        """Point (m), tangent dp/dt, outward normal angle (rad) and curvature (1/m) at ``t`` in one call."""
        t, F, mode = _prepare(t)
        x, y, dx, dy, _, _, angle, kappa = self._evaluate(t, F)
        return LocalGeometry(_vector(x, y, mode), _vector(dx, dy, mode), _scalar(angle, t, mode),
                             _scalar(kappa, t, mode))

    def point(self, t: Any) -> Any:
        """Boundary point p(t) (m) in the object frame."""
        t, F, mode = _prepare(t)
        x, y = self._evaluate(t, F)[:2]
        return _vector(x, y, mode)

    def tangent(self, t: Any) -> Any:
        """Tangent dp/dt (m per unit of t), counter-clockwise; not normalized."""
        t, F, mode = _prepare(t)
        dx, dy = self._evaluate(t, F)[2:4]
        return _vector(dx, dy, mode)

    def normal(self, t: Any) -> Any:
        """Unit outward normal (the unit tangent turned by -90 deg)."""
        t, F, mode = _prepare(t)
        angle = self._evaluate(t, F)[6]
        return _vector(F.cos(angle), F.sin(angle), mode)

    def normal_angle(self, t: Any) -> Any:
        """Direction (rad) of the outward normal; continuous, grows by 2 pi per period."""
        t, F, mode = _prepare(t)
        return _scalar(self._evaluate(t, F)[6], t, mode)

    def curvature(self, t: Any) -> Any:
        """Signed curvature kappa_o (1/m): convex > 0, flat 0, concave < 0."""
        t, F, mode = _prepare(t)
        return _scalar(self._evaluate(t, F)[7], t, mode)

    def contact_frame(self, t: Any) -> tuple[Any, Any, Any]:
        """``(position (m), angle (rad), object_curvature (1/m))`` of the finger frame ``L_f`` at ``t``.

        ``angle`` = outward normal angle + pi: the x axis of ``L_f`` points into the object, as
        :class:`graspopt.Contact` expects.
        """
        g = self.geometry(t)
        return g.point, g.normal_angle + math.pi, g.curvature

    def outline(self, n: int = 400) -> np.ndarray:
        """``n`` boundary points (m), shape ``(2, n)``, counter-clockwise, at evenly spaced ``t``."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 3:
            raise ShapeError("n", n, "expected an integer >= 3")
        return self.point(np.linspace(0.0, self.period, int(n), endpoint=False))

    def wrap(self, t: float) -> float:
        """Numeric ``t`` mapped into ``[0, period)``."""
        t = _real("t", t)
        value = t % self.period
        return 0.0 if value >= self.period else value

    # derived quantities ----------------------------------------------------------------------------------

    @property
    def characteristic_length(self) -> float:
        """sqrt(area / pi) (m): radius of the circle of equal area (scales rotational stiffness)."""
        ratio = self.area / math.pi
        return math.sqrt(ratio) if isinstance(ratio, float) else ratio**0.5  # also for symbolic sizes

    # pieces (smooth shapes have a single one that wraps around) ------------------------------------------

    @property
    def is_piecewise(self) -> bool:
        """True when the curvature jumps at piece joints (a free location must stay within one piece)."""
        return False

    @property
    def pieces(self) -> list[tuple[float, float, str]]:
        """``(t_start, t_end, kind)`` of the smooth pieces; a smooth shape is one periodic piece."""
        return [(0.0, self.period, "smooth")]

    def piece_index(self, t: float) -> int:
        """Index into :attr:`pieces` of the piece containing numeric ``t`` (wrapped into one period)."""
        _real("t", t)
        return 0

    def piece_bounds(self, t: float) -> tuple[float, float]:
        """Bounds (lo, hi) for a free location starting at ``t``; ``(-inf, inf)`` for a smooth shape."""
        _real("t", t)
        return (-math.inf, math.inf)

    def piece_expression(self, index: int, t: Any) -> LocalGeometry:
        """:class:`LocalGeometry` of piece ``index`` at ``t``; for a smooth shape, :meth:`geometry`."""
        if index != 0:
            raise ShapeError("index", index, "a smooth shape has a single piece, index 0")
        return self.geometry(t)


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
    if isinstance(vertices, (str, bytes, Mapping)):
        raise ShapeError("vertices", vertices, "expected a sequence of [x, y] pairs (m)")
    try:
        pts = np.asarray(vertices, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError("vertices", vertices, "expected a sequence of [x, y] pairs (m)") from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ShapeError("vertices", vertices, f"expected a sequence of [x, y] pairs (m), got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ShapeError("vertices", vertices, "must be finite (no NaN or infinity)")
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


@dataclass(frozen=True)
class FourierCurve(Shape):
    """Smooth closed curve through user ``points`` (m): least-squares Fourier series of ``harmonics`` terms.

    ``x(t) = a_0 + sum_k (a_k cos kt + b_k sin kt)`` and likewise ``y`` (``t`` in rad, period 2 pi; analytic,
    so every CasADi derivative exists). The parameters ``t_i`` of the points start as normalized chord
    lengths ``2 pi s_i / L`` of the affinely normalized polygon (unit second moment of area; these are the
    exact angles for an evenly sampled ellipse); when the problem is overdetermined (``4K + 1 < N``) they are
    then refined by parameter correction (orthogonal-distance fit). ``t = 0`` is the parameter of the first
    point (the curve passes close to it); ``t`` is angle-like, not arc length. Clockwise input is reversed
    (keeping the first point); a repeated closing point and consecutive duplicates are dropped. Non-convex
    outlines (concave contacts, curvature < 0) are allowed.

    ``harmonics`` K defaults to ``max(1, min(12, N // 6))`` for N distinct points (at most ``(N - 1) // 2``).
    Validated: >= 5 distinct points; the fitted curve has no cusp, no self-intersection, and winds once
    counter-clockwise. ``fit_rms`` is the RMS distance (m) between the points and the curve at the ``t_i``.
    The normal angle is measured from a smooth reference (``t`` plus a Fourier fit of the normal's deviation
    from ``t``), so it is continuous with no branch cut.
    """

    points: tuple[tuple[float, float], ...]
    harmonics: int | None = None
    kind: ClassVar[str] = "curve"
    MIN_POINTS: ClassVar[int] = 5
    DEFAULT_HARMONICS: ClassVar[int] = 12
    PARAMETER_ITERATIONS: ClassVar[int] = 100
    _coef: np.ndarray = field(init=False, repr=False, compare=False)  # (2, 2K+1): a_0, a_1, b_1, a_2, ...
    _ref: np.ndarray = field(init=False, repr=False, compare=False)  # (2K+1,): normal-angle reference
    fit_rms: float = field(init=False, compare=False)

    def __post_init__(self) -> None:
        pts = _points_array(self.points)
        object.__setattr__(self, "points", tuple((float(x), float(y)) for x, y in pts))
        distinct = _clean_points(pts)
        n = len(distinct)
        if n < self.MIN_POINTS:
            raise ShapeError("points", self.points,
                             f"need at least {self.MIN_POINTS} distinct points, got {n}")
        max_k = (n - 1) // 2
        if self.harmonics is None:
            k = max(1, min(self.DEFAULT_HARMONICS, n // 6))
        else:
            k = _real("harmonics", self.harmonics)
            if k != round(k) or not 1 <= k <= max_k:
                raise ShapeError("harmonics", self.harmonics,
                                 f"must be an integer in 1..{max_k} ((N - 1) // 2 for N = {n} points)")
            k = int(round(k))
        object.__setattr__(self, "harmonics", k)
        if _shoelace(distinct.T) < 0:
            distinct = np.concatenate([distinct[:1], distinct[:0:-1]])
        coef, t_i = _fit_fourier(distinct, k, self.PARAMETER_ITERATIONS)
        object.__setattr__(self, "_coef", coef)
        residual = _fourier_basis(t_i, k) @ coef.T - distinct
        object.__setattr__(self, "fit_rms", float(np.sqrt(np.mean(np.sum(residual**2, axis=1)))))
        object.__setattr__(self, "_ref", np.zeros(2 * k + 1))
        self._check_fitted_curve()

    def _check_fitted_curve(self) -> None:
        m = max(512, 32 * self.harmonics)
        t = np.linspace(0.0, TWO_PI, m, endpoint=False)
        x, y, dx, dy, *_ = self._series(t, _NP)
        speed = np.hypot(dx, dy)
        if speed.min() < 1e-3 * speed.mean():
            raise ShapeError("points", self.points, "the fitted curve has a cusp (zero tangent); "
                                                    "use fewer harmonics or smoother points")
        if _self_intersects(np.stack([x, y], axis=1)):
            raise ShapeError("points", self.points, "the fitted curve is self-intersecting; use fewer "
                                                    "harmonics or points that outline a simple closed curve")
        angle = np.unwrap(np.arctan2(-dx, dy))
        turning = angle[-1] - angle[0] + (angle[1] - angle[0] + angle[-1] - angle[-2]) / 2
        if abs(turning - TWO_PI) > 0.5 or _shoelace(np.stack([x, y])) <= 0:
            raise ShapeError("points", self.points, "the fitted curve does not wind once counter-clockwise")
        # Reference for the normal angle: t + low-order Fourier fit of (unwrapped normal angle - t), which is
        # periodic because the curve turns exactly once. The atan2 deviation from it stays small, far from
        # the +-pi branch cut, so normal_angle is continuous.
        spectrum = np.fft.rfft(angle - t) / m  # t is an even grid: the least-squares fit is the FFT
        ref = np.zeros(2 * self.harmonics + 1)
        ref[0] = spectrum[0].real
        ref[1::2] = 2.0 * spectrum[1:self.harmonics + 1].real
        ref[2::2] = -2.0 * spectrum[1:self.harmonics + 1].imag
        object.__setattr__(self, "_ref", ref)
        deviation = self._series(t, _NP)[6] - angle
        if np.abs(deviation).max() > math.pi / 2:  # never seen for curves that pass the checks above
            raise ShapeError("points", self.points, "the fitted curve's normal turns too abruptly; use fewer "
                                                    "harmonics or smoother points")

    def _series(self, t: Any, F: SimpleNamespace) -> tuple[Any, ...]:
        (ax, ay), ref = self._coef[:, 0], self._ref[0]
        x, y, dx, dy, ddx, ddy, g = ax + 0.0 * t, ay + 0.0 * t, 0.0, 0.0, 0.0, 0.0, ref + t
        for k in range(1, self.harmonics + 1):
            ck, sk = F.cos(k * t), F.sin(k * t)
            (cx, cy), (sx, sy) = self._coef[:, 2 * k - 1], self._coef[:, 2 * k]
            x = x + cx * ck + sx * sk
            y = y + cy * ck + sy * sk
            dx = dx + k * (sx * ck - cx * sk)
            dy = dy + k * (sy * ck - cy * sk)
            ddx = ddx - k * k * (cx * ck + sx * sk)
            ddy = ddy - k * k * (cy * ck + sy * sk)
            g = g + self._ref[2 * k - 1] * ck + self._ref[2 * k] * sk
        return x, y, dx, dy, ddx, ddy, g

    def _evaluate(self, t, F):
        x, y, dx, dy, ddx, ddy, ref = self._series(t, F)
        return x, y, dx, dy, ddx, ddy, _normal_angle(ref, dx, dy, F), _curvature(dx, dy, ddx, ddy, F)

    @property
    def coefficients(self) -> np.ndarray:
        """Fourier coefficients (m), shape (2, 2K+1): rows x, y; columns a_0, a_1, b_1, a_2, b_2, ..."""
        return self._coef.copy()

    @property
    def period(self) -> float:
        return TWO_PI

    @property
    def area(self) -> float:
        """pi sum_k k (a^x_k b^y_k - b^x_k a^y_k) (m^2), exact for the Fourier series."""
        c = self._coef
        return float(math.pi * sum(k * (c[0, 2 * k - 1] * c[1, 2 * k] - c[0, 2 * k] * c[1, 2 * k - 1])
                                   for k in range(1, self.harmonics + 1)))

    def to_dict(self) -> dict[str, Any]:
        return {"shape": self.kind, "points": [list(p) for p in self.points], "harmonics": self.harmonics}


def curve_through_points(points: Sequence[Sequence[float]], n_harmonics: int | None = None) -> FourierCurve:
    """Smooth closed :class:`FourierCurve` through ``points`` ((N, 2) in m) with ``n_harmonics`` terms
    (default ``max(1, min(12, N // 6))``)."""
    return FourierCurve(points=points, harmonics=n_harmonics)


# ----------------------------------------------------------------------------------------------------------
# helpers for the fitted curve


def _points_array(points: Any) -> np.ndarray:
    if isinstance(points, (str, bytes, Mapping)):
        raise ShapeError("points", points, "expected a sequence of [x, y] pairs (m)")
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError("points", points, "expected a sequence of [x, y] pairs (m)") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ShapeError("points", points, f"expected shape (N, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError("points", points, "must be finite (no NaN or infinity)")
    return arr


def _clean_points(pts: np.ndarray) -> np.ndarray:
    """Drop consecutive duplicates (cyclically, so a repeated closing point too)."""
    if len(pts) == 0:
        return pts
    keep = np.any(pts != np.roll(pts, 1, axis=0), axis=1)
    keep[0] = True
    pts = pts[keep]
    while len(pts) > 1 and np.all(pts[-1] == pts[0]):
        pts = pts[:-1]
    return pts


def _whitened(pts: np.ndarray) -> np.ndarray:
    """Points mapped by the inverse square root of the polygon's central second area moment (a circle for an
    ellipse, whatever the sampling); the points unchanged if the polygon is degenerate."""
    x, y = pts.T
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = cross.sum() / 2
    if not area > 0:
        return pts
    cx, cy = ((x + x1) * cross).sum() / (6 * area), ((y + y1) * cross).sum() / (6 * area)
    ixx = ((x * x + x * x1 + x1 * x1) * cross).sum() / (12 * area) - cx * cx
    iyy = ((y * y + y * y1 + y1 * y1) * cross).sum() / (12 * area) - cy * cy
    ixy = ((x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y) * cross).sum() / (24 * area) - cx * cy
    w, v = np.linalg.eigh(np.array([[ixx, ixy], [ixy, iyy]]))
    if not w[0] > 1e-12 * w[1]:
        return pts
    return (pts - [cx, cy]) @ (v @ np.diag(w**-0.5) @ v.T)


def _fit_fourier(pts: np.ndarray, k: int, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares Fourier coefficients (2, 2k+1) and parameters t_i of counter-clockwise points (N, 2).

    Start: chord-length parameters of the affinely normalized points (:func:`_whitened`; exact angles for
    evenly sampled ellipses). Then, if the problem stays overdetermined (4k + 1 < N), parameter correction:
    Levenberg-Marquardt on the t_i (t_0 fixed) of the variable-projection residual (coefficients eliminated by
    least squares, Kaufman's Jacobian), i.e. an orthogonal-distance fit. A step is accepted only if it keeps
    the t_i cyclically ordered and lowers the residual. With too few harmonics an orthogonal-distance fit can
    drift towards cusps, so the result is the last iterate whose parameterization is still regular (min/mean
    speed on a fine grid at least half that of the chord-length fit).
    """
    n = len(pts)
    q = _whitened(pts)
    chords = np.linalg.norm(np.roll(q, -1, axis=0) - q, axis=1)
    t = TWO_PI * np.concatenate([[0.0], np.cumsum(chords)[:-1]]) / chords.sum()
    kk = np.arange(1, k + 1)
    grid = np.linspace(0.0, TWO_PI, 256, endpoint=False)
    grid_c, grid_s = np.cos(np.outer(grid, kk)), np.sin(np.outer(grid, kk))

    def solve(t):
        basis = _fourier_basis(t, k)
        coef = np.linalg.lstsq(basis, pts, rcond=None)[0]
        r = basis @ coef - pts
        return basis, coef, r, float(np.sum(r * r))

    def regularity(coef):
        speed = np.hypot(*((-grid_s * kk) @ coef[1::2] + (grid_c * kk) @ coef[2::2]).T)
        return speed.min() / speed.mean()

    basis, coef, r, cost = solve(t)
    if not 4 * k + 1 < n:
        iterations = 0
    min_regularity = 0.5 * regularity(coef)
    result = (coef, t)
    lam = 1e-3
    for _ in range(iterations):
        if cost <= 1e-28 * n * float(np.sum(pts * pts)):
            break
        # Normal matrix H = D^T P D with D = [diag(x'); diag(y')], P = I - Q Q^T per coordinate, i.e.
        # H = diag(|p'|^2) - U U^T with U = [x' Q, y' Q]; solve (H + lam diag(|p'|^2)) dt = -D^T r (Woodbury).
        q_basis = np.linalg.qr(basis)[0]
        c, s = np.cos(np.outer(t, kk)), np.sin(np.outer(t, kk))
        d = (-s * kk) @ coef[1::2] + (c * kk) @ coef[2::2]  # dp/dt at t_i, (N, 2)
        u = np.hstack([d[1:, :1] * q_basis[1:], d[1:, 1:] * q_basis[1:]])
        sigma = np.sum(d[1:] ** 2, axis=1)
        grad = np.sum(d[1:] * r[1:], axis=1)
        scale = sigma  # damping scaled by |p'(t_i)|^2, so large lam gives a short gradient step
        accepted = False
        while lam < 1e8:
            diag = sigma + lam * scale
            u_scaled = u / diag[:, None]
            inner = np.eye(u.shape[1]) - u.T @ u_scaled

            def woodbury(rhs, diag=diag, u_scaled=u_scaled, inner=inner):
                return rhs / diag + u_scaled @ np.linalg.solve(inner, u_scaled.T @ rhs)

            step = woodbury(-grad)
            for _ in range(2):  # iterative refinement: Woodbury loses digits when H is nearly singular
                step += woodbury(-grad - (diag * step - u @ (u.T @ step)))
            t_new = t.copy()
            t_new[1:] += step
            if np.all(np.diff(np.append(t_new, t_new[0] + TWO_PI)) > 0):
                new = solve(t_new)
                if new[3] < cost:
                    accepted = True
                    break
            lam *= 10.0
        if not accepted:
            break
        improvement = cost - new[3]
        t, (basis, coef, r, cost) = t_new, new
        lam = max(lam / 10.0, 1e-12)
        current = regularity(coef)
        if current >= min_regularity:
            result = (coef, t)
        elif current < 0.2 * min_regularity:  # degenerating: stop
            break
        if improvement <= 1e-10 * cost:
            break
    coef, t = result
    return coef.T, t


def _fourier_basis(t: np.ndarray, k: int) -> np.ndarray:
    cols = [np.ones_like(t)]
    for j in range(1, k + 1):
        cols += [np.cos(j * t), np.sin(j * t)]
    return np.stack(cols, axis=1)


def _shoelace(xy: np.ndarray) -> float:
    """Signed area (m^2) of the closed polygon with vertices xy (2, N); > 0 when counter-clockwise."""
    x, y = xy
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _self_intersects(poly: np.ndarray, chunk: int = 512) -> bool:
    """Whether two non-adjacent edges of the closed polygon poly (M, 2) properly cross."""
    ax, ay = poly[:, 0], poly[:, 1]
    dx, dy = np.roll(ax, -1) - ax, np.roll(ay, -1) - ay
    m = len(poly)
    idx = np.arange(m)
    for lo in range(0, m, chunk):
        sl = slice(lo, lo + chunk)
        rx, ry = ax[None, :] - ax[sl, None], ay[None, :] - ay[sl, None]  # a_j - a_i
        dix, diy = dx[sl, None], dy[sl, None]
        o1 = dix * ry - diy * rx  # side of a_j w.r.t. edge i
        o2 = o1 + dix * dy[None, :] - diy * dx[None, :]  # side of b_j = a_j + d_j
        o3 = dx[None, :] * ry - dy[None, :] * rx  # = -(side of a_i w.r.t. edge j)
        o4 = o3 - (dx[None, :] * diy - dy[None, :] * dix)  # side of b_i, same sign convention
        hit = (o1 * o2 < 0) & (o3 * o4 < 0)
        diff = (idx[None, :] - idx[sl, None]) % m
        if np.any(hit & (diff > 1) & (diff < m - 1)):
            return True
    return False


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
