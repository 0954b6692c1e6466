"""Wrench-space grasp quality: force closure and the Ferrari-Canny metrics Q1 and Q-infinity.

Definitions (see ``docs/quality.md``): finger k pushes with unit normal force along its unit inward normal
``n_k = (cos theta_k, sin theta_k)`` (the x axis of its contact frame ``L_f``) at ``p_k`` (m). With friction
coefficient ``mu_k > 0`` its primitive forces are the two friction-cone edges ``Rot(+-atan mu_k) n_k``; with
``mu_k = 0`` (frictionless, or a sliding contact whatever its coefficient) the normal ``n_k`` alone. A primitive
wrench is ``(f_x, f_y, (p_k x f) / L_c)`` (dimensionless: N per N of normal force, the moment divided by the
characteristic length L_c in m).

- Q1 (``epsilon_l1``): radius of the largest origin-centred ball inside the convex hull of all primitive wrenches
  (Ferrari and Canny 1992: the sum of the normal forces is at most 1).
- Q-infinity (``epsilon_linf``): the same for the Minkowski sum of the fingers' hulls, each with the origin
  (every normal force at most 1).

The grasp is in force closure when the origin lies strictly inside the hull (the primitive wrenches positively
span R^3); both metrics are 0 otherwise. Hulls are computed by qhull (``scipy.spatial.ConvexHull``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .model import GraspInputError, _finite_scalar

__all__ = ["GraspQuality", "grasp_quality", "primitive_wrenches", "CLOSURE_TOLERANCE"]

#: the origin is strictly inside a hull when its distance to every facet exceeds this (dimensionless wrench units)
CLOSURE_TOLERANCE = 1e-10


@dataclass(frozen=True)
class GraspQuality:
    """Wrench-space quality of a grasp (all values dimensionless; moments divided by L_c).

    Attributes:
        force_closure: the primitive wrenches positively span R^3 (the origin is inside their hull).
        epsilon_l1: Ferrari-Canny Q1, radius of the largest origin-centred ball in the hull of the primitive
            wrenches; 0 when not in force closure.
        epsilon_linf: Q-infinity, the same radius for the Minkowski sum of the fingers' hulls (each with the
            origin); 0 when not in force closure. Always >= ``epsilon_l1``.
        wrenches: the primitive wrenches ``(f_x, f_y, (p x f)/L_c)``, one row each, shape ``(m, 3)`` (read-only),
            finger by finger (cone edge ``+atan mu`` first).
        finger_of_wrench: index of the finger of each row of ``wrenches``.
        grasp_matrix_rank: rank of the grasp matrix (the columns ``(n, p x n / L_c)`` and, with friction, the
            tangent ``(t, p x t / L_c)`` of every finger), equal to the rank of ``wrenches``; 3 is needed for
            force closure.
        characteristic_length: L_c (m) used to scale the moments.
    """

    force_closure: bool
    epsilon_l1: float
    epsilon_linf: float
    wrenches: np.ndarray = field(compare=False)
    finger_of_wrench: tuple[int, ...]
    grasp_matrix_rank: int
    characteristic_length: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (the wrenches as lists)."""
        return {"force_closure": self.force_closure, "epsilon_l1": self.epsilon_l1,
                "epsilon_linf": self.epsilon_linf, "grasp_matrix_rank": self.grasp_matrix_rank,
                "characteristic_length": self.characteristic_length,
                "wrenches": self.wrenches.tolist(), "finger_of_wrench": list(self.finger_of_wrench)}


def _frictions(friction: Any, n: int) -> list[float]:
    if isinstance(friction, (str, bytes)):
        raise GraspInputError("friction", friction, "expected a coefficient >= 0 or one per finger")
    if isinstance(friction, Sequence) or isinstance(friction, np.ndarray):
        values = list(friction)
        if len(values) != n:
            raise GraspInputError("friction", friction, f"expected one coefficient per finger ({n}), got {len(values)}")
        names = [f"friction[{k}]" for k in range(n)]
    else:
        values, names = [friction] * n, ["friction"] * n
    out = []
    for name, value in zip(names, values, strict=True):
        mu = _finite_scalar(name, value)
        if mu < 0:
            raise GraspInputError(name, mu, "the friction coefficient must be >= 0")
        out.append(mu)
    return out


def primitive_wrenches(contacts: Sequence[Any], friction: Any, *,
                       characteristic_length: float) -> tuple[np.ndarray, tuple[int, ...]]:
    """Primitive wrenches ``(f_x, f_y, (p x f)/L_c)`` (rows) and the finger index of each row.

    ``contacts`` are :class:`graspopt.Contact` (or objects with ``position``, ``angle`` and ``mode``);
    ``friction`` is one coefficient mu >= 0 for all fingers or a sequence with one per finger.
    """
    if isinstance(contacts, (str, bytes)) or not isinstance(contacts, Sequence):
        raise GraspInputError("contacts", contacts, "expected a sequence of contacts")
    if len(contacts) == 0:
        raise GraspInputError("contacts", contacts, "at least one contact is needed")
    lc = _finite_scalar("characteristic_length", characteristic_length)
    if not lc > 0:
        raise GraspInputError("characteristic_length", lc, "must be > 0 (m)")
    mus = _frictions(friction, len(contacts))
    rows, owner = [], []
    for k, (contact, mu) in enumerate(zip(contacts, mus, strict=True)):
        try:
            (px, py), theta, mode = contact.position, float(contact.angle), contact.mode
        except (AttributeError, TypeError, ValueError):
            raise GraspInputError(f"contacts[{k}]", contact,
                                  "expected a Contact (position, angle, mode)") from None
        beta = 0.0 if (mode == "sliding" or mu == 0.0) else math.atan(mu)
        for edge in ((0.0,) if beta == 0.0 else (beta, -beta)):
            fx, fy = math.cos(theta + edge), math.sin(theta + edge)
            rows.append((fx, fy, (px * fy - py * fx) / lc))
            owner.append(k)
    return np.array(rows, dtype=float), tuple(owner)


def _ball_radius(points: np.ndarray) -> float:
    """Radius of the largest origin-centred ball inside conv(points) (R^3); 0 if the origin is not inside."""
    if len(points) < 4:
        return 0.0
    centred = points - points.mean(axis=0)
    scale = max(float(np.abs(points).max()), 1e-300)
    if np.linalg.matrix_rank(centred, tol=1e-12 * scale) < 3:  # flat hull: no interior
        return 0.0
    try:
        hull = ConvexHull(points)
    except QhullError:  # nearly flat input that qhull cannot triangulate: no usable interior
        return 0.0
    # equations: unit outward normal a and offset b with a . x + b <= 0 inside; distance of the origin is -b
    radius = float(np.min(-hull.equations[:, 3]))
    return radius if radius > CLOSURE_TOLERANCE * scale else 0.0


def _minkowski_vertices(wrenches: np.ndarray, owner: tuple[int, ...], n: int) -> np.ndarray:
    """Candidate vertices of the Minkowski sum of conv({0} + finger k's wrenches) over the fingers.

    The vertices of a Minkowski sum are sums of vertices, so the partial sums are pruned to their hull's
    vertices after each finger (once they span R^3), which keeps the enumeration small.
    """
    owner_array = np.array(owner)
    sums = np.zeros((1, 3))
    for k in range(n):
        vertices = np.vstack([np.zeros(3), wrenches[owner_array == k]])
        sums = (sums[:, None, :] + vertices[None, :, :]).reshape(-1, 3)
        if len(sums) > 32 and np.linalg.matrix_rank(sums - sums.mean(axis=0), tol=1e-9) == 3:
            try:
                sums = sums[ConvexHull(sums).vertices]
            except QhullError:  # keep every candidate: correct, only slower
                pass
    return sums


def grasp_quality(contacts: Sequence[Any], friction: Any, *, characteristic_length: float) -> GraspQuality:
    """Force closure, Ferrari-Canny Q1 and Q-infinity of the contacts (moments scaled by L_c in m).

    A sliding contact contributes its normal only, whatever its coefficient. Degenerate wrench sets (rank < 3,
    or fewer than 4 primitive wrenches) are not in force closure and have both metrics 0.
    """
    wrenches, owner = primitive_wrenches(contacts, friction, characteristic_length=characteristic_length)
    scale = float(np.abs(wrenches).max())
    rank = int(np.linalg.matrix_rank(wrenches, tol=1e-12 * scale))
    q1 = _ball_radius(wrenches) if rank == 3 else 0.0
    qinf = _ball_radius(_minkowski_vertices(wrenches, owner, len(contacts))) if q1 > 0.0 else 0.0
    wrenches.setflags(write=False)
    return GraspQuality(force_closure=q1 > 0.0, epsilon_l1=q1, epsilon_linf=qinf, wrenches=wrenches,
                        finger_of_wrench=owner, grasp_matrix_rank=rank,
                        characteristic_length=float(characteristic_length))

