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
span R^3); both metrics are 0 otherwise. Small wrench sets (at most ``FAST_MAX_WRENCHES`` primitive wrenches)
take a fast path without qhull: the ball radius is the smallest support value over every candidate facet normal
(the cross products of triples for Q1, of summands' edges for Q-infinity); larger sets and the cases the fast path
cannot decide with a clear margin go to qhull (``scipy.spatial.ConvexHull``), the reference the tests check it
against.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .model import GraspInputError, _finite_scalar

__all__ = ["GraspQuality", "grasp_quality", "primitive_wrenches", "CLOSURE_TOLERANCE", "FAST_MAX_WRENCHES"]

#: the origin is strictly inside a hull when its distance to every facet exceeds this (dimensionless wrench units)
CLOSURE_TOLERANCE = 1e-10
#: wrench sets up to this many rows take the fast path (no qhull); larger ones go to qhull
FAST_MAX_WRENCHES = 16
#: the fast path decides a threshold comparison (closure, Q-infinity > 0) only outside this factor of the threshold
_MARGIN = 2.0
_EPS = float(np.finfo(float).eps)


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
    if type(friction) is float and 0.0 <= friction < math.inf:  # the common cases first: plain valid floats
        return [friction] * n
    if type(friction) in (list, tuple) and len(friction) == n and all(
            type(mu) is float and 0.0 <= mu < math.inf for mu in friction):
        return list(friction)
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
    rows, owner = _wrench_rows(contacts, friction, characteristic_length)
    return np.array(rows, dtype=float).reshape(-1, 3), owner


def _wrench_rows(contacts: Sequence[Any], friction: Any, characteristic_length: float,
                 ) -> tuple[list[float], tuple[int, ...]]:
    """The primitive wrenches as one flat list of floats (3 a row) and the owner of each row, inputs checked."""
    if type(contacts) not in (list, tuple) and (isinstance(contacts, (str, bytes))
                                                or not isinstance(contacts, Sequence)):
        raise GraspInputError("contacts", contacts, "expected a sequence of contacts")
    if len(contacts) == 0:
        raise GraspInputError("contacts", contacts, "at least one contact is needed")
    lc = characteristic_length
    if not (type(lc) is float and 0.0 < lc < math.inf):  # the common case first: a plain valid float
        lc = _finite_scalar("characteristic_length", characteristic_length)
        if not lc > 0:
            raise GraspInputError("characteristic_length", lc, "must be > 0 (m)")
    mus = _frictions(friction, len(contacts))
    rows: list[float] = []
    owner: list[int] = []
    cos, sin = math.cos, math.sin
    for k, (contact, mu) in enumerate(zip(contacts, mus, strict=True)):
        try:
            (px, py), theta, mode = contact.position, float(contact.angle), contact.mode
        except (AttributeError, TypeError, ValueError):
            raise GraspInputError(f"contacts[{k}]", contact,
                                  "expected a Contact (position, angle, mode)") from None
        if mode == "sliding" or mu == 0.0:
            fx, fy = cos(theta), sin(theta)
            rows += (fx, fy, (px * fy - py * fx) / lc)
            owner.append(k)
        else:
            beta = math.atan(mu)
            fx, fy, gx, gy = cos(theta + beta), sin(theta + beta), cos(theta - beta), sin(theta - beta)
            rows += (fx, fy, (px * fy - py * fx) / lc, gx, gy, (px * gy - py * gx) / lc)
            owner += (k, k)
    return rows, tuple(owner)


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
    or fewer than 4 primitive wrenches) are not in force closure and have both metrics 0. Up to
    ``FAST_MAX_WRENCHES`` primitive wrenches the hulls are not built (see :func:`_fast_quality`); the values are
    those of the qhull path to rounding.
    """
    flat, owner = _wrench_rows(contacts, friction, characteristic_length)
    m, n, fast = len(owner), len(contacts), None
    # sum: not finite when a moment overflowed (inf, or inf - inf = nan); such sets go to qhull
    if m <= FAST_MAX_WRENCHES and math.isfinite(sum(flat)):
        rows = np.array(flat + _TAIL_ROWS, dtype=float).reshape(-1, 3)
        wrenches = rows[:m]
        fast = _fast_quality(rows, owner, n)
    else:
        wrenches = np.array(flat, dtype=float).reshape(-1, 3)
    rank, q1, qinf = fast if fast is not None else _qhull_quality(wrenches, owner, n)
    wrenches.setflags(write=False)
    return GraspQuality(force_closure=q1 > 0.0, epsilon_l1=q1, epsilon_linf=qinf, wrenches=wrenches,
                        finger_of_wrench=owner, grasp_matrix_rank=rank,
                        characteristic_length=float(characteristic_length))


def _matrix_rank(wrenches: np.ndarray) -> int:
    """Rank of the primitive wrenches (singular values above 1e-12 times the largest component); 0 when a moment
    overflowed (L_c far too small for the positions: no rank to speak of, and LAPACK would print DLASCL errors)."""
    if not np.isfinite(wrenches).all():
        return 0
    return int(np.linalg.matrix_rank(wrenches, tol=1e-12 * float(np.abs(wrenches).max())))


def _qhull_quality(wrenches: np.ndarray, owner: tuple[int, ...], n: int) -> tuple[int, float, float]:
    """(rank, Q1, Q-infinity) with qhull hulls: the reference path, and the path for large wrench sets."""
    rank = _matrix_rank(wrenches)
    q1 = _ball_radius(wrenches) if rank == 3 else 0.0
    qinf = _ball_radius(_minkowski_vertices(wrenches, owner, n)) if q1 > 0.0 else 0.0
    return rank, q1, qinf


#: rows appended to the wrenches: the origin, then the unit axes (candidate directions e_x = e_y x e_z, ...)
_TAIL = np.vstack([np.zeros(3), np.eye(3)])
_TAIL_ROWS = _TAIL.ravel().tolist()
#: (factor, term) -> component: N_c = a_(c+1) b_(c+2) - a_(c+2) b_(c+1)
_COMPONENTS = np.array([[[1, 2, 0], [2, 0, 1]], [[2, 0, 1], [1, 2, 0]]], dtype=np.intp)
#: added to every support value and normal length so that an exactly zero normal (collinear points, parallel
#: edges) gives the ratio _DEGENERATE_RATIO, larger than any radius: Q1 <= h(e_x) <= 1 (unit forces) and
#: Q-infinity <= the number of fingers
_TINY = 1e-300
_DEGENERATE_RATIO = 1e6


@functools.lru_cache(maxsize=32)  # up to ~0.3 MB each (16 wrenches)
def _layout(owner: tuple[int, ...]) -> tuple[np.ndarray, int, np.ndarray]:
    """Candidate facet normals of the fast path as index arrays, for m >= 4 wrenches owned by fingers ``owner``.

    The rows X are the m wrenches followed by ``_TAIL`` (the origin at row m, the unit axes after it). Every
    candidate is a cross product ``(X[h_a] - X[t_a]) x (X[h_b] - X[t_b])``, listed in both orders (both
    signs). Returns

    - the index array ``(2, 2, 2, 3, C)`` into the flattened rows (head/tail, factor, term of the cross
      product, component, candidate; outer axes first, so that each step works on contiguous halves);
    - the number of Q1 candidates, which come first: the normals of every triple of wrenches, then the six
      unit axes ``+-e_x = +-(e_y x e_z)``, ... (their supports give the largest |component|). The Q-infinity
      candidates follow: the pairs of summand edges (``w_k1``, ``w_k2``, ``w_k2 - w_k1``) from two fingers, one
      pair per triangle (its plane), then the six unit axes again;
    - the rows of each finger's summand ``conv({0, w_k1[, w_k2]})`` padded with the origin, slot by slot
      (the first rows of every finger, then the second ones, then the origin: 3 n rows).
    """
    m = len(owner)
    zero, ex, ey, ez = m, m + 1, m + 2, m + 3
    triples = [((j, i), (k, i)) for i, j, k in itertools.combinations(range(m), 3)]
    rows: dict[int, list[int]] = {}
    for j, k in enumerate(owner):
        rows.setdefault(k, []).append(j)
    pad, edges = [], []
    for k in sorted(rows):
        own = rows[k]
        pad.append(own + [zero] * (3 - len(own)))
        finger_edges = [(own[0], zero)] if len(own) == 1 else [(own[0], zero), (own[1], zero), (own[1], own[0])]
        edges += [(k, edge) for edge in finger_edges]
    minkowski = [(e, h) for (f, e), (g, h) in itertools.combinations(edges, 2)
                 if f != g or (e[1] == zero and h[1] == zero)]
    axes = [((ey, zero), (ez, zero)), ((ez, zero), (ex, zero)), ((ex, zero), (ey, zero))]
    both = [(a, b) if sign else (b, a) for group in (triples, axes, minkowski, axes) for sign in (1, 0)
            for a, b in group]
    rows_of = np.array([[a[0], b[0], a[1], b[1]] for a, b in both], dtype=np.intp).T.reshape(2, 2, 1, 1, -1)
    index = 3 * rows_of + _COMPONENTS[None, :, :, :, None]  # (point, factor, term, component, candidate)
    index = np.broadcast_to(index, (2, 2, 2, 3, len(both))).copy()
    return index, 2 * (len(triples) + len(axes)), np.array(pad, dtype=np.intp).T.ravel()


def _surely_full_rank(wrenches: np.ndarray, scale: float) -> bool:
    """True when the smallest singular value of the wrenches is surely above twice the rank tolerance
    1e-12 * scale (so numpy's SVD rank is 3): lambda_min(W^T W) >= 4 det / trace^2, with the rounding of the
    Gram matrix and of its determinant bounded by 100 m eps trace^3."""
    with np.errstate(over="ignore", invalid="ignore"):  # huge moments (L_c far too small): inf, and then False
        (a, b, c), (_, d, e), (_, _, f) = (wrenches.T @ wrenches).tolist()
    det = a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d)
    trace = a + d + f
    tol = 2e-12 * scale
    try:
        return det > tol * tol * trace * trace + 100.0 * len(wrenches) * _EPS * trace**3
    except OverflowError:  # a finite trace above ~5.6e102: not sure (qhull decides)
        return False


def _fast_quality(rows: np.ndarray, owner: tuple[int, ...], n: int) -> tuple[int, float, float] | None:
    """(rank, Q1, Q-infinity) of the finite wrenches ``rows[:m]`` (m = len(owner), followed by ``_TAIL`` in
    ``rows``) without building hulls, or None to leave the case to qhull.

    The radius of the largest origin-centred ball in a polytope P containing the origin is the minimum of its
    support function ``h(u) = max_{x in P} u . x`` over unit directions u, reached at the nearest facet's normal;
    any other direction gives ``h(u) >= radius``. So the minimum over a finite set of directions that contains
    every facet normal is the radius, and no facet test is needed:

    - Q1, ``P = conv(W)``: every facet holds three affinely independent wrenches, so the normals of all triples
      ``(w_j - w_i) x (w_k - w_i)`` (both signs) contain the facet normals. ``h(u) = max_i w_i . u``. If the
      origin is not inside, some facet has ``h < 0`` and the minimum is <= 0 (no closure).
    - Q-infinity, ``P = sum_k conv({0} + W_k)``: a facet of a Minkowski sum is a sum of faces of the summands
      whose edges span it, so its normal is the cross product of two edges of the summands (of one triangle, or
      of two fingers). ``h(u) = sum_k max(0, max_j w_kj . u)``.

    Closure, and Q-infinity > 0, are decided only when the radius is outside a factor ``_MARGIN`` of the
    threshold (``CLOSURE_TOLERANCE`` times the largest component of the set, as the qhull path uses): there the
    two paths agree whatever their rounding. The rank is 3 in closure (the ball of radius Q1 bounds every
    singular value from below); otherwise it comes from the Gram determinant when that is conclusive, else from
    the SVD as on the qhull path.
    """
    m = len(owner)
    wrenches = rows[:m]
    if m < 4:  # no interior: Q1 = 0 (as on the qhull path)
        scale = float(np.abs(wrenches).max())
        return (3 if _surely_full_rank(wrenches, scale) else _matrix_rank(wrenches)), 0.0, 0.0
    index, n_q1, pad = _layout(owner)
    points = rows.ravel()[index]
    factors = points[0] - points[1]  # the edge vectors a, b (rotated components), (2, 2, 3, C)
    terms = factors[0] * factors[1]
    normals = terms[0] - terms[1]
    norm = np.hypot(np.hypot(normals[0], normals[1]), normals[2]) + _TINY
    # max(0, max_j w_kj . u) per finger (the padding rows are the origin), shape (n, C)
    per_finger = (rows[pad] @ normals).reshape(3, n, -1).max(axis=0)
    support = np.empty(len(norm))
    per_finger[:, :n_q1].max(axis=0, out=support[:n_q1])  # max(0, h(u)) of conv(W)
    per_finger[:, n_q1:].sum(axis=0, out=support[n_q1:])  # h(u) of the Minkowski sum
    ratio = (support + _DEGENERATE_RATIO * _TINY) / norm
    scale = float(support[n_q1 - 6:n_q1].max())  # the largest |component| of the wrenches
    # with the origin among the points, the minimum is 0 rather than negative when the origin is outside
    radius = float(ratio[:n_q1 - 6].min())
    threshold = CLOSURE_TOLERANCE * scale
    if threshold / _MARGIN < radius < threshold * _MARGIN or math.isnan(radius):
        return None
    if radius <= threshold or radius > 2.0:  # Q1 <= h(e_x) <= 1: above, every triple was collinear (no interior)
        return (3 if _surely_full_rank(wrenches, scale) else _matrix_rank(wrenches)), 0.0, 0.0
    q1 = radius
    radius = float(ratio[n_q1:].min())
    threshold = CLOSURE_TOLERANCE * float(support[-6:].max())  # the largest |component| of the sum's vertices
    if threshold / _MARGIN < radius < threshold * _MARGIN or math.isnan(radius):
        return 3, q1, _ball_radius(_minkowski_vertices(wrenches, owner, n))
    return 3, q1, radius if radius > threshold else 0.0
