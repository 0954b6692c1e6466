"""Physical description of a planar grasp: contacts and the external load.

Frozen dataclasses, SI units throughout. Conventions follow the reference paper (Section II) and
``docs/conventions.md``:

* The base frame is the initial object frame. An object displacement ``eps = (x, y, zeta)`` (m, m, rad)
  maps an object point ``q`` to ``Rot(zeta) q + (x, y)``.
* Each finger has a local contact frame ``L_f`` with origin ``position`` and x axis at ``angle`` in the
  object frame. That x axis is the finger's outward normal: it points *into* the object. The object's local
  frame ``L_o`` is ``L_f`` turned by pi (x axis = outward normal of the object).
* The finger spring ``S = diag(s_x, s_y)`` acts in the finger frame ``b_f`` with
  ``^{Lf}R_{bf} = Rot(stiffness_angle)``; ``stiffness_angle = pi`` is the paper's ``-I_2``.
* ``force = (f_x, f_y)`` is the contact force ``^{Lf}f`` in ``L_f``; ``f_x < 0`` pushes (eq. (16)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "GraspInputError",
    "Contact",
    "Load",
    "MODES",
    "SLIDING_FY_TOLERANCE",
]

MODES = ("rolling", "sliding")

#: A sliding contact must have ``|f_y| <= SLIDING_FY_TOLERANCE * max(1, |f_x|)`` (eq. (19)).
SLIDING_FY_TOLERANCE = 1e-9


class GraspInputError(ValueError):
    """Invalid physical input. The message names the field and the offending value."""

    def __init__(self, field_name: str, value: Any, reason: str):
        self.field = field_name
        self.value = value
        self.reason = reason
        text = repr(value)
        if len(text) > 120:  # e.g. a whole dataclass passed where a number belongs
            text = f"{text[:100]}... ({type(value).__name__})"
        super().__init__(f"{field_name} = {text}: {reason}")


def _finite_scalar(name: str, value: Any, error: type[ValueError] = GraspInputError) -> float:
    """``value`` as a finite float, else ``error(name, value, reason)`` (GraspInputError or ShapeError)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "iuf":
            value = value.item()
        else:
            raise error(name, value, "expected a real number")
    value = float(value)
    if not math.isfinite(value):
        raise error(name, value, "must be finite (no NaN or infinity)")
    return value


def _finite_vector(name: str, value: Any, size: int = 2) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise GraspInputError(name, value, f"expected a sequence of {size} real numbers")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise GraspInputError(name, value, f"expected a sequence of {size} real numbers") from None
    if arr.shape != (size,):
        raise GraspInputError(name, value, f"expected shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise GraspInputError(name, value, "must be finite (no NaN or infinity)")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class Contact:
    """One finger contact, described in its local contact frame ``L_f``.

    Attributes:
        position: ``^o p_{Lf}`` (m), origin of ``L_f`` (the contact point) in the object frame.
        angle: theta (rad), direction of ``L_f``'s x axis in the object frame; the finger's outward normal,
            pointing into the object (= the object's outward normal + pi).
        object_curvature: kappa_o (1/m), signed local curvature of the object: convex > 0, flat 0, concave < 0.
        finger_curvature: kappa_f (1/m), signed local curvature of the fingertip (hemisphere of radius r: 1/r).
            ``kappa_o + kappa_f`` must be > 0 (eq. (4)).
        stiffness: (s_x, s_y) (N/m), finger spring stiffness along the axes of the finger frame ``b_f``.
        stiffness_angle: phi (rad), ``^{Lf}R_{bf} = Rot(phi)``; pi is the paper's ``-I_2``.
        force: (f_x, f_y) (N), contact force ``^{Lf}f`` in ``L_f``; ``f_x < 0`` pushes (eq. (16)).
        mode: ``"rolling"`` (eq. (14)) or ``"sliding"`` (frictionless, eq. (18)); sliding needs ``f_y = 0``.
        friction: Coulomb friction coefficient mu (dimensionless) for the friction-cone check of rolling
            contacts, or ``None`` when unknown (the cone is then not checked).
    """

    position: tuple[float, float]
    angle: float
    object_curvature: float
    finger_curvature: float
    stiffness: tuple[float, float]
    force: tuple[float, float]
    stiffness_angle: float = math.pi
    mode: str = "rolling"
    friction: float | None = field(default=None)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "position", _finite_vector("position", self.position))
        set_(self, "angle", _finite_scalar("angle", self.angle))
        set_(self, "object_curvature", _finite_scalar("object_curvature", self.object_curvature))
        set_(self, "finger_curvature", _finite_scalar("finger_curvature", self.finger_curvature))
        K = self.object_curvature + self.finger_curvature
        if not K > 0:
            raise GraspInputError(
                "object_curvature + finger_curvature",
                K,
                "must be > 0 (1/m): the fingertip would not touch the object at a single point",
            )
        stiffness = _finite_vector("stiffness", self.stiffness)
        if not (stiffness[0] > 0 and stiffness[1] > 0):
            raise GraspInputError("stiffness", stiffness, "both spring stiffnesses must be > 0 (N/m)")
        set_(self, "stiffness", stiffness)
        set_(self, "stiffness_angle", _finite_scalar("stiffness_angle", self.stiffness_angle))
        force = _finite_vector("force", self.force)
        if not force[0] < 0:
            raise GraspInputError(
                "force", force, "the normal component f_x must be < 0 (N): a finger can only push (eq. (16))"
            )
        set_(self, "force", force)
        if self.mode not in MODES:
            raise GraspInputError("mode", self.mode, f"must be one of {MODES}")
        if self.mode == "sliding" and abs(force[1]) > SLIDING_FY_TOLERANCE * max(1.0, abs(force[0])):
            raise GraspInputError(
                "force",
                force,
                "a sliding (frictionless) contact must have f_y = 0 (eq. (19)); it cannot be in equilibrium",
            )
        if self.friction is not None:
            mu = _finite_scalar("friction", self.friction)
            if mu < 0:
                raise GraspInputError("friction", mu, "the friction coefficient must be >= 0")
            set_(self, "friction", mu)

    @classmethod
    def checked(cls, *, position, angle, object_curvature, finger_curvature, stiffness, force,
                stiffness_angle=math.pi, mode="rolling", friction=None) -> Contact:
        """The constructor's contact, with its checks done on plain floats only (~5x faster; the optimizer builds
        contacts from the floats it computed). Any value that is not a float or fails a check goes through the
        constructor, which raises its error."""
        (px, py), (sx, sy), (fx, fy) = position, stiffness, force
        finite = math.isfinite
        if (type(px) is float and type(py) is float and type(angle) is float and type(object_curvature) is float
                and type(finger_curvature) is float and type(sx) is float and type(sy) is float
                and type(fx) is float and type(fy) is float and type(stiffness_angle) is float
                and finite(px) and finite(py) and finite(angle) and finite(object_curvature)
                and finite(finger_curvature) and finite(sx) and finite(sy) and finite(fx) and finite(fy)
                and finite(stiffness_angle) and object_curvature + finger_curvature > 0 and sx > 0 and sy > 0
                and fx < 0 and mode in MODES
                and (mode != "sliding" or abs(fy) <= SLIDING_FY_TOLERANCE * max(1.0, abs(fx)))
                and (friction is None or (type(friction) is float and finite(friction) and friction >= 0))):
            contact = object.__new__(cls)
            set_ = object.__setattr__
            set_(contact, "position", (px, py))
            set_(contact, "angle", angle)
            set_(contact, "object_curvature", object_curvature)
            set_(contact, "finger_curvature", finger_curvature)
            set_(contact, "stiffness", (sx, sy))
            set_(contact, "force", (fx, fy))
            set_(contact, "stiffness_angle", stiffness_angle)
            set_(contact, "mode", mode)
            set_(contact, "friction", friction)
            return contact
        return cls(position=position, angle=angle, object_curvature=object_curvature,
                   finger_curvature=finger_curvature, stiffness=stiffness, force=force,
                   stiffness_angle=stiffness_angle, mode=mode, friction=friction)

    def replace_checked(self, **changes: Any) -> Contact:
        """:meth:`replace` through :meth:`checked`."""
        values = {name: getattr(self, name) for name in self.__dataclass_fields__}
        unknown = set(changes) - set(values)
        if unknown:
            raise TypeError(f"unknown Contact field(s): {sorted(unknown)}")
        values.update(changes)
        return Contact.checked(**values)

    @classmethod
    def from_surface(
        cls,
        point,
        normal_angle: float,
        object_curvature: float,
        finger_curvature: float,
        stiffness,
        force,
        *,
        stiffness_angle: float = math.pi,
        mode: str = "rolling",
        friction: float | None = None,
    ) -> Contact:
        """Build a contact from the object's surface point (m) and its *outward* normal angle (rad).

        The finger frame ``L_f`` points into the object: ``angle = normal_angle + pi``.
        """
        return cls(
            position=point,
            angle=float(normal_angle) + math.pi,
            object_curvature=object_curvature,
            finger_curvature=finger_curvature,
            stiffness=stiffness,
            force=force,
            stiffness_angle=stiffness_angle,
            mode=mode,
            friction=friction,
        )

    @property
    def total_curvature(self) -> float:
        """K = kappa_o + kappa_f (1/m), the relative curvature of the contact."""
        return self.object_curvature + self.finger_curvature

    @property
    def normal_force(self) -> float:
        """-f_x (N), magnitude of the normal contact force."""
        return -self.force[0]

    def replace(self, **changes: Any) -> Contact:
        """A copy with some fields changed (validated again)."""
        values = {name: getattr(self, name) for name in self.__dataclass_fields__}
        unknown = set(changes) - set(values)
        if unknown:
            raise TypeError(f"unknown Contact field(s): {sorted(unknown)}")
        values.update(changes)
        return Contact(**values)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (m, rad, 1/m, N/m, N)."""
        return {
            "position": list(self.position),
            "angle": self.angle,
            "object_curvature": self.object_curvature,
            "finger_curvature": self.finger_curvature,
            "stiffness": list(self.stiffness),
            "stiffness_angle": self.stiffness_angle,
            "force": list(self.force),
            "mode": self.mode,
            "friction": self.friction,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Contact:
        """Inverse of :meth:`to_dict`."""
        return cls(**data)


@dataclass(frozen=True)
class Load:
    """External dead load on the object: a force fixed in space applied at an object point, plus a moment.

    Potential ``U_e(eps) = -F . (Rot(zeta) q + t - q) - M zeta`` with ``eps = (t, zeta)``. Hence (see
    :func:`graspopt.mechanics.load_gradient_hessian`)::

        G_e = -(F_x, F_y, q x F + M)
        H_e = (F . q) v_z v_z^T

    A load applied off the origin contributes to H: gravity ``F = (0, -m g)`` at ``q = (0, h)`` gives
    ``H_e,33 = -m g h`` (the inverted pendulum destabilizes).

    Attributes:
        force: F (N), in the base frame (= initial object frame); fixed in space.
        point: q (m), point of application in the object frame.
        moment: M (N m), a pure moment about the z axis (counter-clockwise positive).
    """

    force: tuple[float, float] = (0.0, 0.0)
    point: tuple[float, float] = (0.0, 0.0)
    moment: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", _finite_vector("load.force", self.force))
        object.__setattr__(self, "point", _finite_vector("load.point", self.point))
        object.__setattr__(self, "moment", _finite_scalar("load.moment", self.moment))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values: force (N), point (m), moment (N m)."""
        return {"force": list(self.force), "point": list(self.point), "moment": self.moment}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Load:
        """Inverse of :meth:`to_dict`."""
        return cls(**data)
