"""The tolerance box of robust design: which parameters deviate, by how much (docs/robust.md).

A :class:`RobustSpec` (``Problem.robust``, the ``[robust]`` table of a problem file) names half-widths of
parameter deviations with the names, units and "p%" form of :func:`graspopt.analysis.error_budget`
(:data:`graspopt.sensitivity.PARAMETERS`, ``LOAD_PARAMETERS``): a key is a parameter name (every finger, or the
load) or a row label ``fingers[k].<name>`` (0-based; ``finger[k].<name>`` as in error_budget also accepted) or
``load.<name>`` that overrides the name for one finger. A value is absolute (float, in the parameter's unit) or
relative ("10%" of the nominal value, which for a design variable is the design's own value).

:func:`tolerance_box` resolves a spec against a problem's fingers into :class:`BoxRow` entries: the deviation of
row i is ``delta_i = (absolute_i + relative_i * p_i) u_i`` with ``u_i`` in [-1, 1] and ``p_i`` the nominal value
(the set of deviations is the interval ``p_i +- (absolute_i + relative_i |p_i|)``; for a negative nominal value a
relative row's u_i points the other way, which keeps the expression smooth in a design variable that changes sign).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from .model import GraspInputError
from .sensitivity import LOAD_PARAMETERS, PARAMETER_UNITS, PARAMETERS

__all__ = ["RobustSpec", "BoxRow", "tolerance_box", "parse_tolerance", "ZERO_NOMINAL_PARAMETERS"]

#: parameters whose nominal value is 0 (a deviation of the frame or of the contact location): "p%" is meaningless
ZERO_NOMINAL_PARAMETERS = frozenset({"frame_x", "frame_y", "frame_angle", "location_object", "location_finger"})

_LABEL = re.compile(r"^(?:fingers?)\[(\d+)\]\.([a-z_]+)$")
_LOAD_LABEL = re.compile(r"^load\.([a-z_]+)$")


def parse_tolerance(key: str, spec: Any) -> tuple[float, float]:
    """``(absolute, relative)`` half-width of one tolerance value: a number >= 0 or a string "p%"."""
    where = f"robust.tolerances.{key}"
    name = _split_key(key)[1]
    if isinstance(spec, str):
        text = spec.strip()
        if not text.endswith("%"):
            raise GraspInputError(where, spec, "a string tolerance must be a percentage, e.g. '10%'")
        try:
            rel = float(text[:-1]) / 100.0
        except ValueError:
            raise GraspInputError(where, spec, "not a percentage, e.g. '10%'") from None
        if not (math.isfinite(rel) and rel >= 0):
            raise GraspInputError(where, spec, "must be finite and >= 0")
        if name in ZERO_NOMINAL_PARAMETERS:
            raise GraspInputError(where, spec, f"{name} has nominal value 0: give an absolute tolerance "
                                               f"({PARAMETER_UNITS[name]})")
        return 0.0, rel
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        value = float(spec)
        if not (math.isfinite(value) and value >= 0):
            raise GraspInputError(where, spec, "must be finite and >= 0")
        return value, 0.0
    raise GraspInputError(where, spec, f"expected a number (absolute, {PARAMETER_UNITS.get(name, '')}) or 'p%' "
                                       "(relative)")


def _split_key(key: str) -> tuple[int | None, str]:
    """(finger index or None for 'every finger' / -1 for the load, parameter name) of a tolerance key."""
    if key in PARAMETERS:
        return None, key
    if key in LOAD_PARAMETERS:
        return -1, key
    m = _LABEL.match(key)
    if m and m.group(2) in PARAMETERS:
        return int(m.group(1)), m.group(2)
    m = _LOAD_LABEL.match(key)
    if m and "load_" + m.group(1) in LOAD_PARAMETERS:
        return -1, "load_" + m.group(1)
    raise GraspInputError(f"robust.tolerances.{key}", key,
                          f"unknown parameter name or row label; expected one of {PARAMETERS + LOAD_PARAMETERS} or "
                          "a label such as 'fingers[1].force_x' or 'load.force_y'")


@dataclass(frozen=True)
class RobustSpec:
    """Robust design: maximize the worst-case lambda_min of D H D over a tolerance box (docs/robust.md).

    Attributes:
        tolerances: name or row label -> half-width (float in the parameter's unit, or "p%"), as error_budget.
        n_samples: uniform samples of the box used by the worst-case search and by the final verification.
        seed: seed of those samples (the verification uses seed + 1).
        max_rounds: most scenario-exchange rounds (each adds the worst deviations found to the scenarios).
        vertex_limit: the box's 2^P vertices are all enumerated when P <= vertex_limit (else 1024 random ones).
        rtol: a round stops when the worst case found is within rtol (relative) of the scenario epigraph value.
        starts: starts of the first round's scenario NLP besides the nominal optimum: the problem's initial guess
            and seeded starts spread over the bounds (as the nominal multistart).
    """

    tolerances: Mapping[str, float | str] = field(default_factory=dict)
    n_samples: int = 2000
    seed: int = 0
    max_rounds: int = 8
    vertex_limit: int = 10
    rtol: float = 1e-6
    starts: int = 4

    def __post_init__(self) -> None:
        if not isinstance(self.tolerances, Mapping):
            raise GraspInputError("robust.tolerances", self.tolerances, "expected a table of name = tolerance")
        clean = {}
        for key, spec in self.tolerances.items():
            if not isinstance(key, str):
                raise GraspInputError("robust.tolerances", key, "keys must be parameter names or row labels")
            _split_key(key)
            parse_tolerance(key, spec)
            clean[key] = spec.strip() if isinstance(spec, str) else float(spec)
        object.__setattr__(self, "tolerances", MappingProxyType(clean))
        for name, minimum in (("n_samples", 0), ("max_rounds", 1), ("vertex_limit", 0), ("starts", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise GraspInputError(f"robust.{name}", value, f"must be an integer >= {minimum}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise GraspInputError("robust.seed", self.seed, "must be an integer")
        if isinstance(self.rtol, bool) or not isinstance(self.rtol, (int, float)) or not (
                math.isfinite(self.rtol) and self.rtol > 0):
            raise GraspInputError("robust.rtol", self.rtol, "must be a finite number > 0")
        object.__setattr__(self, "rtol", float(self.rtol))

    def __hash__(self) -> int:
        return hash((tuple(sorted(self.tolerances.items())), self.n_samples, self.seed, self.max_rounds,
                     self.vertex_limit, self.rtol, self.starts))

    def check_fingers(self, n_fingers: int) -> None:
        """Raise if a row label names a finger that does not exist (0-based)."""
        for key in self.tolerances:
            k, _ = _split_key(key)
            if k is not None and k >= n_fingers:
                raise GraspInputError(f"robust.tolerances.{key}", key,
                                      f"finger {k} does not exist ({n_fingers} fingers, 0-based)")

    def to_dict(self) -> dict[str, Any]:
        """The spec as the ``[robust]`` table of a problem file."""
        return {"tolerances": dict(self.tolerances), "n_samples": self.n_samples, "seed": self.seed,
                "max_rounds": self.max_rounds, "vertex_limit": self.vertex_limit, "rtol": self.rtol,
                "starts": self.starts}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RobustSpec:
        """Inverse of :meth:`to_dict` (validated)."""
        return cls(**dict(data))


@dataclass(frozen=True)
class BoxRow:
    """One toleranced parameter: ``delta = (absolute + relative * nominal) u``, u in [-1, 1].

    Attributes:
        label: ``fingers[k].<name>`` or ``load.<name>``. finger: k, or -1 for the load. name: the parameter.
        unit: its SI unit. absolute: absolute half-width (unit). relative: relative half-width (-).
    """

    label: str
    finger: int
    name: str
    unit: str
    absolute: float
    relative: float

    def half_width(self, nominal: float) -> float:
        """Half-width of the deviation (unit) at a nominal value."""
        return self.absolute + self.relative * abs(float(nominal))


def tolerance_box(spec: RobustSpec, modes: Sequence[str]) -> tuple[BoxRow, ...]:
    """The rows of the box for fingers in ``modes`` (label beats name; zero half-widths dropped; force_y only for
    rolling fingers, a sliding finger has f_y = 0 (eq. (19))). Order: finger by finger in :data:`PARAMETERS`
    order, then the load."""
    spec.check_fingers(len(modes))
    parsed = {key: (_split_key(key), parse_tolerance(key, value)) for key, value in spec.tolerances.items()}
    rows = []
    for k, mode in enumerate(modes):
        for name in PARAMETERS:
            if name == "force_y" and mode == "sliding":
                continue
            chosen = None
            for (finger, pname), tol in parsed.values():
                if pname == name and finger == k:
                    chosen = tol
                elif pname == name and finger is None and chosen is None:
                    chosen = tol
            if chosen is not None and (chosen[0] > 0 or chosen[1] > 0):
                rows.append(BoxRow(f"fingers[{k}].{name}", k, name, PARAMETER_UNITS[name], *chosen))
    for name in LOAD_PARAMETERS:
        tol = next((t for (finger, pname), t in parsed.values() if finger == -1 and pname == name), None)
        if tol is not None and (tol[0] > 0 or tol[1] > 0):
            rows.append(BoxRow("load." + name.removeprefix("load_"), -1, name, PARAMETER_UNITS[name], *tol))
    return tuple(rows)
