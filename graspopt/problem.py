"""In-code description of a grasp design problem: what is fixed, what is free, and the constraints.

A :class:`Problem` is what :func:`graspopt.solve` optimizes and what a problem file (TOML) is read into.
All values are SI: m, rad, N, N/m, 1/m. Frozen dataclasses, validated on construction.

Each finger is a :class:`FingerSpec`. Its contact location is either a parameter ``location`` on the object's
shape (``Problem.shape``; the contact frame then follows from the shape, see :mod:`graspopt.shapes`) or a
directly given contact ``frame`` = (position (m), angle (rad), object curvature (1/m)) when there is no shape.
Each of ``location``, ``stiffness``, ``force`` and ``stiffness_angle`` is a :class:`Variable`: fixed (no bounds)
or free (``lower``/``upper`` given, ``value`` is the initial guess).
"""

from __future__ import annotations

import math
import numbers
import os
import re
from dataclasses import dataclass, field, replace
from typing import Any

from .conventions import MAX_MAGNITUDE, MIN_OBJECT_MAGNITUDE, default_characteristic_length
from .model import MODES, GraspInputError, Load, _finite_scalar

__all__ = ["Variable", "FingerSpec", "Constraints", "SolverOptions", "Problem", "finger_contact", "initial_contacts",
           "characteristic_length", "NAME_PATTERN", "MAX_ITER_LIMIT"]

#: Allowed problem names (they name a folder): letters, digits, ``.``, ``_``, ``-``; starting with a letter/digit;
#: at most 100 characters (``\Z``: a trailing newline does not match).
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}\Z")
#: Largest ``SolverOptions.max_iter`` (IPOPT takes a C int).
MAX_ITER_LIMIT = 2**31 - 1


def _vector(name: str, value: Any) -> tuple[float, ...]:
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        value = (value,)
    if value is None or isinstance(value, (str, bytes)):
        raise GraspInputError(name, value, "expected a number or a sequence of numbers")
    try:
        values = tuple(value)
    except TypeError:
        raise GraspInputError(name, value, "expected a number or a sequence of numbers") from None
    if not values:
        raise GraspInputError(name, value, "expected at least one number")
    return tuple(_finite_scalar(f"{name}[{i}]", v) for i, v in enumerate(values))


@dataclass(frozen=True)
class Variable:
    """A scalar or vector design quantity: fixed at ``value``, or free within ``[lower, upper]``.

    Attributes:
        value: the fixed value, or the initial guess of a free variable (tuple, one entry per component).
        lower, upper: component-wise bounds of a free variable; both ``None`` for a fixed one.
    """

    value: tuple[float, ...]
    lower: tuple[float, ...] | None = None
    upper: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        value = _vector("value", self.value)
        object.__setattr__(self, "value", value)
        if (self.lower is None) != (self.upper is None):
            raise GraspInputError("lower/upper", (self.lower, self.upper), "give both bounds or neither")
        if self.lower is not None:
            lower, upper = _vector("lower", self.lower), _vector("upper", self.upper)
            if not len(lower) == len(upper) == len(value):
                raise GraspInputError("lower/upper", (lower, upper), f"expected {len(value)} components")
            for i, (lo, hi) in enumerate(zip(lower, upper, strict=True)):
                if lo > hi:
                    raise GraspInputError(f"min[{i}]", lo, f"min > max ({hi})")
                if not lo <= value[i] <= hi:
                    raise GraspInputError(f"value[{i}]", value[i], f"the initial value is outside [min, max] = "
                                                                   f"[{lo!r}, {hi!r}]")
            object.__setattr__(self, "lower", lower)
            object.__setattr__(self, "upper", upper)

    @classmethod
    def fixed(cls, value) -> Variable:
        """A fixed variable at ``value``."""
        return cls(_vector("value", value))

    @classmethod
    def free(cls, init, lower, upper) -> Variable:
        """A free variable: initial guess ``init`` within ``[lower, upper]``."""
        return cls(_vector("init", init), _vector("min", lower), _vector("max", upper))

    @property
    def is_free(self) -> bool:
        """The variable has bounds (it is optimized)."""
        return self.lower is not None

    @property
    def size(self) -> int:
        """Number of components."""
        return len(self.value)

    def to_dict(self) -> dict[str, Any]:
        """``{value, lower, upper}`` (the dataclass layout; problem files use init/min/max)."""
        return {"value": list(self.value),
                "lower": None if self.lower is None else list(self.lower),
                "upper": None if self.upper is None else list(self.upper)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Variable:
        """Inverse of :meth:`to_dict`."""
        return cls(tuple(data["value"]), None if data.get("lower") is None else tuple(data["lower"]),
                   None if data.get("upper") is None else tuple(data["upper"]))


def _without_tangential_force(force: Variable) -> Variable:
    """A sliding finger's force: f_y = 0 (eq. (19)), free bounds widened to contain 0; f_x unchanged. This is what
    the optimizer and the analysis use for a sliding finger whatever f_y says."""
    if force.value[1] == 0.0 and (not force.is_free or force.lower[1] <= 0.0 <= force.upper[1]):
        return force
    value = (force.value[0], 0.0)
    if not force.is_free:
        return Variable(value)
    return Variable(value, (force.lower[0], min(force.lower[1], 0.0)), (force.upper[0], max(force.upper[1], 0.0)))


def _as_variable(name: str, value: Any, size: int) -> Variable:
    if not isinstance(value, Variable):
        try:
            value = Variable.fixed(value)
        except GraspInputError:
            raise GraspInputError(name, value, f"expected a Variable or {size} real number(s)") from None
    if value.size != size:
        raise GraspInputError(name, value.value, f"expected {size} component(s)")
    return value


@dataclass(frozen=True)
class FingerSpec:
    """One finger of a design problem.

    Attributes:
        stiffness: (s_x, s_y) (N/m) in the finger frame b_f, a :class:`Variable` of size 2.
        force: (f_x, f_y) (N) in the contact frame L_f (f_x < 0 pushes), a :class:`Variable` of size 2.
            For sliding fingers f_y is held at 0 whatever the bounds say (eq. (19)).
        location: contact-location parameter t on the problem's shape (size 1), or ``None`` with ``frame``.
        frame: (position (m, 2-tuple), angle (rad, L_f x axis, into the object), object curvature (1/m))
            when there is no shape; ``None`` with ``location``.
        stiffness_angle: phi (rad), ``^{Lf}R_{bf} = Rot(phi)``; default fixed at pi (the paper's -I_2).
        mode: "rolling" or "sliding".
        friction: Coulomb coefficient mu (-) of the friction cone ``|f_y| <= mu (-f_x)`` for rolling fingers.
        tip_curvature: kappa_f (1/m) of the fingertip: 1/r for a hemispherical tip of radius r, 0 flat,
            < 0 concave. Default 100 1/m (10 mm tip).
    """

    stiffness: Variable
    force: Variable
    location: Variable | None = None
    frame: tuple[tuple[float, float], float, float] | None = None
    stiffness_angle: Variable = field(default_factory=lambda: Variable.fixed(math.pi))
    mode: str = "rolling"
    friction: float = 0.5
    tip_curvature: float = 100.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "stiffness", _as_variable("stiffness", self.stiffness, 2))
        set_(self, "force", _as_variable("force", self.force, 2))
        set_(self, "stiffness_angle", _as_variable("stiffness_angle", self.stiffness_angle, 1))
        if (self.location is None) == (self.frame is None):
            raise GraspInputError("location/frame", (self.location, self.frame),
                                  "give exactly one of a location on the shape or a contact frame")
        if self.location is not None:
            set_(self, "location", _as_variable("location", self.location, 1))
        if self.frame is not None:
            try:
                position, angle, kappa_o = self.frame
            except (TypeError, ValueError):
                raise GraspInputError("frame", self.frame, "expected (position, angle, object_curvature)") \
                    from None
            position = _vector("position", position)
            if len(position) != 2:
                raise GraspInputError("position", position, "expected 2 components (m)")
            set_(self, "frame", ((position[0], position[1]), _finite_scalar("angle", angle),
                                 _finite_scalar("object_curvature", kappa_o)))
        if not isinstance(self.mode, str) or self.mode not in MODES:
            raise GraspInputError("mode", self.mode, f"must be one of {MODES}")
        if self.mode == "sliding":
            set_(self, "force", _without_tangential_force(self.force))
        mu = _finite_scalar("friction", self.friction)
        if mu < 0:
            raise GraspInputError("friction", mu, "must be >= 0")
        set_(self, "friction", mu)
        set_(self, "tip_curvature", _finite_scalar("tip_curvature", self.tip_curvature))
        s = self.stiffness
        for bound in (s.value, s.lower or s.value):
            if min(bound) <= 0:
                raise GraspInputError("stiffness", bound, "stiffnesses must be > 0 (N/m)")
        f = self.force
        for bound in (f.value, f.upper or f.value):
            if bound[0] >= 0:
                raise GraspInputError("force", bound, "f_x must be < 0 (N): a finger can only push (eq. (16))")

    def with_mode(self, mode: str) -> FingerSpec:
        """The same finger in ``mode``; a sliding finger's f_y is held at 0 (its bounds widened to contain 0)."""
        return replace(self, mode=mode)

    def to_dict(self) -> dict[str, Any]:
        """The dataclass fields as plain values (variables as ``{value, lower, upper}``)."""
        return {
            "stiffness": self.stiffness.to_dict(),
            "force": self.force.to_dict(),
            "location": None if self.location is None else self.location.to_dict(),
            "frame": None if self.frame is None else [list(self.frame[0]), self.frame[1], self.frame[2]],
            "stiffness_angle": self.stiffness_angle.to_dict(),
            "mode": self.mode,
            "friction": self.friction,
            "tip_curvature": self.tip_curvature,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FingerSpec:
        """Inverse of :meth:`to_dict`."""
        frame = data.get("frame")
        return cls(
            stiffness=Variable.from_dict(data["stiffness"]),
            force=Variable.from_dict(data["force"]),
            location=None if data.get("location") is None else Variable.from_dict(data["location"]),
            frame=None if frame is None else (tuple(frame[0]), frame[1], frame[2]),
            stiffness_angle=Variable.from_dict(data["stiffness_angle"]),
            mode=data["mode"],
            friction=data["friction"],
            tip_curvature=data["tip_curvature"],
        )


@dataclass(frozen=True)
class Constraints:
    """Optional design constraints (all SI).

    Attributes:
        min_normal_force: f_min (N): every finger pushes with ``-f_x >= f_min`` (eq. (16)).
        stiffness_budget: upper bound (N/m) on ``sum_k (s_xk + s_yk)``, or None.
        force_budget: upper bound (N) on ``sum_k -f_xk``, or None.
        sliding_margin: lower bound (N/m) on ``s'22`` of every sliding finger (eq. (20)).
        min_contact_distance: minimum distance (m) between any two contact points, or None.
        max_normal_force: upper bound (N) on every finger's normal force ``-f_x``, or None (no bound).

    The constraints themselves (expressions, bounds, units) are declared in :mod:`graspopt.constraints`.
    """

    min_normal_force: float = 0.01
    stiffness_budget: float | None = None
    force_budget: float | None = None
    sliding_margin: float = 1.0
    min_contact_distance: float | None = None
    max_normal_force: float | None = None

    def __post_init__(self) -> None:
        for name in ("min_normal_force", "sliding_margin"):
            value = _finite_scalar(name, getattr(self, name))
            if value < 0:
                raise GraspInputError(name, value, "must be >= 0")
            object.__setattr__(self, name, value)
        for name in ("stiffness_budget", "force_budget", "min_contact_distance", "max_normal_force"):
            value = getattr(self, name)
            if value is not None:
                value = _finite_scalar(name, value)
                if value <= 0:
                    raise GraspInputError(name, value, "must be > 0")
                object.__setattr__(self, name, value)
        if self.max_normal_force is not None and self.max_normal_force < self.min_normal_force:
            raise GraspInputError("max_normal_force", self.max_normal_force,
                                  f"must be >= min_normal_force = {self.min_normal_force:g} N")

    def to_dict(self) -> dict[str, Any]:
        """The constraint values by name (None where not set)."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


#: ``SolverOptions.method`` values (see :mod:`graspopt.multistart`)
SOLVER_METHODS = ("auto", "ipopt", "sqp")
#: ``SolverOptions.strategy`` values
SOLVER_STRATEGIES = ("adaptive", "multistart", "global")


@dataclass(frozen=True)
class SolverOptions:
    """Options of the NLP solve (IPOPT through CasADi).

    Attributes:
        multistart: number of seeded starts spread over the bounds (the problem's own initial guess is the
            first).
        seed: seed of the start generator (deterministic for a seed).
        tol: IPOPT ``tol``.
        max_iter: IPOPT ``max_iter``.
        method: "auto" (every start screened by the fast SQP method, the best polished by IPOPT: IPOPT's optimum,
            multipliers and status), "ipopt" (every start with IPOPT) or "sqp" (every start with the fast method).
        strategy: "adaptive" (``multistart`` starts, then more while unseen local optima are expected, up to
            ``max_starts``), "multistart" (exactly ``multistart`` starts) or "global" (exhaustive, budgeted, with the
            fixed-location SDP at the returned locations); see docs/optimizer.md.
        max_starts: budget of the adaptive and global strategies (None: 10 resp. 50 times ``multistart``, at
            least 100 resp. 500).
    """

    multistart: int = 10
    seed: int = 0
    tol: float = 1e-8
    max_iter: int = 500
    method: str = "auto"
    strategy: str = "adaptive"
    max_starts: int | None = None

    def __post_init__(self) -> None:
        for name in ("multistart", "max_iter"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
                raise GraspInputError(name, value, "must be an integer >= 1")
            object.__setattr__(self, name, int(value))
        if self.max_iter > MAX_ITER_LIMIT:
            raise GraspInputError("max_iter", self.max_iter, f"must be <= {MAX_ITER_LIMIT} (IPOPT's limit)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, numbers.Integral) or self.seed < 0:
            raise GraspInputError("seed", self.seed, "must be an integer >= 0")
        object.__setattr__(self, "seed", int(self.seed))
        tol = _finite_scalar("tol", self.tol)
        if tol <= 0:
            raise GraspInputError("tol", tol, "must be > 0")
        if self.method not in SOLVER_METHODS:
            raise GraspInputError("method", self.method, f"must be one of {', '.join(SOLVER_METHODS)}")
        if self.strategy not in SOLVER_STRATEGIES:
            raise GraspInputError("strategy", self.strategy, f"must be one of {', '.join(SOLVER_STRATEGIES)}")
        if self.max_starts is not None:
            if isinstance(self.max_starts, bool) or not isinstance(self.max_starts, numbers.Integral) or \
                    self.max_starts < 1:
                raise GraspInputError("max_starts", self.max_starts, "must be an integer >= 1")
            object.__setattr__(self, "max_starts", int(self.max_starts))

    def to_dict(self) -> dict[str, Any]:
        """The options by field name (``max_starts`` left out when None: TOML has no null)."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__
                if not (name == "max_starts" and self.max_starts is None)}


@dataclass(frozen=True)
class Problem:
    """A grasp design problem.

    Attributes:
        fingers: the fingers (:class:`FingerSpec`), at least one.
        shape: the object's boundary (a :class:`graspopt.shapes.Shape`) or None when every finger gives its
            contact frame directly.
        load: external dead load on the object (:class:`graspopt.model.Load`), default none.
        characteristic_length: L_c (m) of the scaling D = diag(1, 1, 1/L_c) that puts all eigenvalues of
            D H D in N/m; None means: the shape's ``characteristic_length`` (sqrt(area/pi)), or without a
            shape the RMS distance of the contact points from the origin.
        constraints: :class:`Constraints`.
        solver: :class:`SolverOptions`.
        name: names the results folder.
        description: free text.
        source: the problem file it was read from, if any (for messages).
        robust: a :class:`graspopt.tolerances.RobustSpec` (or a dict of its fields): :func:`graspopt.solve`
            then maximizes the worst-case lambda_min over the tolerance box (docs/robust.md); None: nominal design.
    """

    fingers: tuple[FingerSpec, ...]
    shape: Any = None
    load: Load = field(default_factory=Load)
    characteristic_length: float | None = None
    constraints: Constraints = field(default_factory=Constraints)
    solver: SolverOptions = field(default_factory=SolverOptions)
    name: str = "problem"
    description: str = ""
    source: str | None = field(default=None, compare=False)
    robust: Any = None

    def __post_init__(self) -> None:
        if self.fingers is None or isinstance(self.fingers, (str, bytes, FingerSpec)) \
                or not hasattr(self.fingers, "__iter__"):
            raise GraspInputError("fingers", self.fingers, "expected a sequence of FingerSpec")
        fingers = tuple(self.fingers)
        if not fingers:
            raise GraspInputError("fingers", fingers, "a problem needs at least one finger")
        object.__setattr__(self, "fingers", fingers)
        for i, finger in enumerate(fingers):
            if not isinstance(finger, FingerSpec):
                raise TypeError(f"fingers[{i}]: expected a graspopt FingerSpec, got {type(finger).__name__}")
            if finger.location is not None and self.shape is None:
                raise GraspInputError(f"fingers[{i}].location", finger.location.value,
                                      "a location needs an object shape")
        if self.shape is not None and not callable(getattr(self.shape, "contact_frame", None)):
            raise TypeError(f"shape: expected a graspopt shape (with contact_frame), got {type(self.shape).__name__}")
        for name, kind in (("load", Load), ("constraints", Constraints), ("solver", SolverOptions)):
            value = getattr(self, name)
            if value is None:
                object.__setattr__(self, name, kind())
            elif not isinstance(value, kind):
                raise TypeError(f"{name}: expected a graspopt {kind.__name__} (or None), got {type(value).__name__}")
        if not isinstance(self.name, str) or not NAME_PATTERN.match(self.name):
            raise GraspInputError("name", self.name, "cannot name a results folder: use letters, digits, '.', '_' "
                                                     "and '-' only, starting with a letter or digit (at most 100 "
                                                     "characters)")
        if not isinstance(self.description, str):
            raise GraspInputError("description", self.description, "expected a string")
        if isinstance(self.source, os.PathLike):
            object.__setattr__(self, "source", os.fspath(self.source))
        if self.source is not None and not isinstance(self.source, str):
            raise GraspInputError("source", self.source, "expected a file path (str) or None")
        if self.characteristic_length is not None:
            value = _finite_scalar("characteristic_length", self.characteristic_length)
            if value <= 0:
                raise GraspInputError("characteristic_length", value, "must be > 0 (m)")
            if not MIN_OBJECT_MAGNITUDE <= value <= MAX_MAGNITUDE:
                raise GraspInputError("characteristic_length", value,
                                      f"out of range: must be within [{MIN_OBJECT_MAGNITUDE:g}, {MAX_MAGNITUDE:g}] m "
                                      "(the scaling D = diag(1, 1, 1/L_c) of the moments would overflow)")
            object.__setattr__(self, "characteristic_length", value)
        if self.robust is not None:
            from .tolerances import RobustSpec

            robust = self.robust
            if isinstance(robust, dict):
                unknown = sorted(set(robust) - set(RobustSpec.__dataclass_fields__))
                if unknown:
                    raise GraspInputError(f"robust.{unknown[0]}", robust[unknown[0]], "unknown key of the robust spec; "
                                          f"allowed: {', '.join(RobustSpec.__dataclass_fields__)}")
                robust = RobustSpec(**robust)
            if not isinstance(robust, RobustSpec):
                raise GraspInputError("robust", robust, "expected a graspopt.tolerances.RobustSpec or None")
            robust.check_fingers(len(fingers))
            object.__setattr__(self, "robust", robust)

    def with_modes(self, mode: str | tuple[str, ...]) -> Problem:
        """The same problem with every finger in ``mode`` (or one mode per finger)."""
        if isinstance(mode, str):
            modes = (mode,) * len(self.fingers)
        elif mode is None or not hasattr(mode, "__iter__"):
            raise GraspInputError("mode", mode, f"expected one of {MODES} or one per finger")
        else:
            modes = tuple(mode)
        if len(modes) != len(self.fingers):
            raise GraspInputError("mode", modes, f"expected {len(self.fingers)} modes (one per finger), got "
                                                 f"{len(modes)}")
        for i, m in enumerate(modes):
            if not isinstance(m, str) or m not in MODES:
                raise GraspInputError(f"mode[{i}]", m, f"must be one of {MODES}")
        return replace(self, fingers=tuple(f.with_mode(m) for f, m in zip(self.fingers, modes, strict=True)))

    def replace(self, **changes: Any) -> Problem:
        """A copy with ``changes`` applied (:func:`dataclasses.replace`, validated again)."""
        return replace(self, **changes)


def finger_contact(problem: Problem, index: int, *, location: float | None = None,
                   stiffness=None, force=None, stiffness_angle: float | None = None):
    """The :class:`graspopt.model.Contact` of finger ``index`` at given values (default: its initial values).

    The contact frame comes from the shape at the location parameter (``shape.contact_frame(t)``) or from the
    finger's ``frame``. Sliding fingers get ``f_y = 0``.
    """
    from .model import Contact

    finger = problem.fingers[index]
    if finger.frame is not None:
        position, angle, kappa_o = finger.frame
    else:
        t = finger.location.value[0] if location is None else float(location)
        position, angle, kappa_o = problem.shape.contact_frame(t)
        position = tuple(float(v) for v in position)
    stiffness = finger.stiffness.value if stiffness is None else tuple(stiffness)
    force = list(finger.force.value if force is None else force)
    if finger.mode == "sliding":
        force[1] = 0.0
    phi = finger.stiffness_angle.value[0] if stiffness_angle is None else float(stiffness_angle)
    return Contact(position=position, angle=float(angle), object_curvature=float(kappa_o),
                   finger_curvature=finger.tip_curvature, stiffness=stiffness, force=tuple(force),
                   stiffness_angle=phi, mode=finger.mode, friction=finger.friction)


def initial_contacts(problem: Problem):
    """All fingers' contacts at the problem's initial (or fixed) values."""
    return [finger_contact(problem, i) for i in range(len(problem.fingers))]


def characteristic_length(problem: Problem, contacts=None) -> float:
    """L_c (m) used in D = diag(1, 1, 1/L_c), by :func:`graspopt.conventions.default_characteristic_length`
    (the contacts default to the initial ones)."""
    if problem.characteristic_length is None and problem.shape is None:
        contacts = initial_contacts(problem) if contacts is None else contacts
        return default_characteristic_length(None, None, [c.position for c in contacts])
    return default_characteristic_length(problem.characteristic_length, problem.shape)
