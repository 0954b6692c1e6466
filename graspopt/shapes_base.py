"""The shape machinery shared by every object boundary: :class:`Shape` (the interface: point, outward
normal angle, signed curvature on numpy and CasADi), :class:`LocalGeometry`, :class:`ShapeError` and the numeric
helpers. Part of :mod:`graspopt.shapes`, which re-exports the public names and states the conventions.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from types import SimpleNamespace
from typing import Any, ClassVar, NamedTuple

import casadi as ca
import numpy as np

from .model import _finite_scalar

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


def point_pairs(name: str, value: Any) -> np.ndarray:
    """``value`` as a finite (N, 2) float array of [x, y] pairs (m), or a :class:`ShapeError` naming ``name``."""
    if isinstance(value, (str, bytes, Mapping)):
        raise ShapeError(name, value, "expected a sequence of [x, y] pairs (m)")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(name, value, "expected a sequence of [x, y] pairs (m)") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ShapeError(name, value, f"expected a sequence of [x, y] pairs (m), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError(name, value, "must be finite (no NaN or infinity)")
    return arr
