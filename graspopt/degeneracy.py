"""Structurally degenerate problems: a direction of zero stiffness that no admissible design can remove.

The quadratic form of the grasp stiffness along a direction eps = (x, y, zeta) is a sum over the fingers and the
load (eq. (12)): ``eps^T H eps = eps^T H_e eps + sum_k eps^T H_k eps``. Which directions each term can leave at
zero, whatever the free variables:

* a **rolling** finger, eqs. (15), (17): ``H^fr = W S_L W^T + g v_z v_z^T`` with S_L positive definite (s > 0).
  ``eps^T W S_L W^T eps = 0`` only where ``W^T eps = 0``, i.e. for a rotation about the contact point p,
  ``eps = (p_y, -p_x, 1)``, and there the form is the geometric term g, which vanishes for every admissible
  force only in special geometries (checked numerically);
* a **sliding** (frictionless) finger, eq. (22 corrected): ``H^fs = H^fr - X X^T / s'22`` is the stiffness with
  the slide minimized out; a rigid motion that carries the object's osculating circle at the contact into itself
  slides the object under the tip without compressing the spring: the rotation about the centre of curvature
  ``c = p + u1 / kappa_o`` (u1 the inward normal), ``eps = (c_y, -c_x, 1)``, or for a flat face (kappa_o = 0)
  the translation along the face. Multiplied by kappa_o the direction ``(kappa_o p_y + u1_y, -(kappa_o p_x +
  u1_x), kappa_o)`` covers both. It does not depend on the stiffness, the force or the tip (the product of the
  form with s'22 is ``(R^2 a + R b)(a + b / R) - (R a + b)^2 = 0`` on a circle of radius R, with a = s'_22 of S_L
  and b = kappa_f f_x / K);
* the **load**: along the rotation about c its energy changes by ``F . (q - c) zeta^2 / 2``: zero exactly when
  ``F . (q - c) = 0`` (or for a translation).

A rigid rotation about a point c other than the origin is a curve in eps = (x, y, zeta), not a line: its energy
is ``eps^T H_k eps + G_k . eps''`` per term, and the ``G_k`` terms cancel in the sum at equilibrium (G = 0), so
the grasp's form ``eps^T H eps`` along ``eps = (c_y, -c_x, 1)`` is zero at every equilibrium design.

So a direction is zero-stiffness for every admissible design when it is the null direction of every finger
for every admissible value of that finger's location, and the load adds nothing along it: three frictionless
fingers on a circle share the circle's centre (rotation about it), two frictionless fingers on
parallel flat faces share the translation along the faces. :func:`null_directions` finds such directions from
each finger's geometry on a grid of its admissible locations, verifies the zero energy numerically on sampled
stiffnesses, forces and stiffness angles (relative to the finger's own stiffness scale), and describes the cause.
Then lambda_min(D H D) <= 0 for every design, and :func:`graspopt.optimize.solve` returns status "degenerate"
(the check runs once the search is done, unless the search found a clearly positive definite optimum, which rules
degeneracy out; the result is that of checking first: no start, the contacts of the initial guess).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .conventions import scaling_diagonal
from .mechanics import contact_terms, load_gradient_hessian, sliding_margin_terms
from .problem import Problem, characteristic_length

__all__ = ["NullDirection", "null_directions", "DEGENERACY_RTOL"]

#: a finger's form along a direction counts as zero when |eps^T D H_k D eps| <= DEGENERACY_RTOL * |D H_k D| (unit eps)
DEGENERACY_RTOL = 1e-9
#: locations per free location range, and samples of the other free variables per location
_LOCATIONS, _SAMPLES = 25, 6


@dataclass(frozen=True)
class NullDirection:
    """A zero-stiffness direction shared by every admissible design.

    Attributes:
        direction: unit 3-vector in the scaled coordinates (x, y, L_c zeta) of the eigenvectors of D H D (the
            object displacement is ``D direction``); sign fixed so that the largest component is positive.
        kind: "rotation" (about ``centre``) or "translation".
        centre: the centre of the rotation (m), None for a translation.
        cause: a sentence naming the fingers and why (for the diagnosis).
    """

    direction: tuple[float, float, float]
    kind: str
    centre: tuple[float, float] | None
    cause: str

    def describe(self) -> str:
        d = ", ".join(f"{v:+.4f}" for v in self.direction)
        return f"(x, y, L_c zeta) = ({d}): {self.cause}"


def _frames(problem: Problem, k: int) -> np.ndarray:
    """(m, 4) array of (p_x, p_y, theta, kappa_o) over the finger's admissible locations (one row if fixed)."""
    finger = problem.fingers[k]
    if finger.frame is not None:
        (px, py), theta, kappa_o = finger.frame
        return np.array([[px, py, theta, kappa_o]], dtype=float)
    loc = finger.location
    if loc.is_free:
        # the variable's whole range: it contains the optimizer's (one piece of a piecewise shape), and more
        # locations can only give more differing directions, never a degeneracy the optimizer's range lacks
        ts = np.linspace(loc.lower[0], loc.upper[0], _LOCATIONS)
    else:
        ts = np.array([loc.value[0]])
    position, theta, kappa_o = problem.shape.contact_frame(ts)  # every location in one evaluation
    return np.column_stack([position[0], position[1], theta, kappa_o]).astype(float)


def _candidate(frame: np.ndarray, sliding: bool) -> np.ndarray:
    """The only direction (unnormalized, unscaled (x, y, zeta)) along which the finger can have zero form."""
    px, py, theta, kappa_o = frame
    if not sliding:
        return np.array([py, -px, 1.0])  # rotation about the contact point: W^T eps = 0
    u1 = (math.cos(theta), math.sin(theta))  # L_f's x axis, into the object
    return np.array([kappa_o * py + u1[1], -(kappa_o * px + u1[0]), kappa_o])


def _candidates(frames: np.ndarray, sliding: bool) -> np.ndarray:
    """:func:`_candidate` of every row of ``frames`` (m, 4) as an (m, 3) array."""
    px, py, theta, kappa_o = frames.T
    if not sliding:
        return np.column_stack([py, -px, np.ones_like(px)])
    return np.column_stack([kappa_o * py + np.sin(theta), -(kappa_o * px + np.cos(theta)), kappa_o])


def _unit_scaled(eps: np.ndarray, L_c: float) -> np.ndarray:
    """eps (x, y, zeta) -> unit vector in (x, y, L_c zeta), sign: largest component positive."""
    v = eps / np.array(scaling_diagonal(L_c))
    v = v / np.linalg.norm(v)
    v = np.where(np.abs(v) <= 1e-12, 0.0, v)  # rounding noise of the frame's trigonometry
    return v if v[np.argmax(np.abs(v))] > 0 else -v


def _samples(var, rng: np.random.Generator) -> np.ndarray:
    """(n, size) values of a variable: its value and, when free, its bounds' corners and random interior points."""
    value = np.asarray(var.value, dtype=float)
    if not var.is_free:
        return value[None, :]
    lo, hi = np.asarray(var.lower, dtype=float), np.asarray(var.upper, dtype=float)
    return np.vstack([value, lo, hi, rng.uniform(lo, hi, size=(_SAMPLES, value.size))])


def _finger_zero(problem: Problem, k: int, frame: np.ndarray, eps: np.ndarray, L_c: float,
                 rng: np.random.Generator) -> bool:
    """True when eps^T H_k eps = 0 (relative to |D H_k D|) for sampled stiffnesses, forces and angles at frame."""
    finger = problem.fingers[k]
    sliding = finger.mode == "sliding"
    s = _samples(finger.stiffness, rng)
    f = _samples(finger.force, rng)
    phi = _samples(finger.stiffness_angle, rng)[:, 0]
    n = max(len(s), len(f), len(phi))
    s, f, phi = s[np.arange(n) % len(s)], f[np.arange(n) % len(f)], phi[np.arange(n) % len(phi)]
    fy = np.zeros(n) if sliding else f[:, 1]
    px, py, theta, kappa_o = frame
    kappa_f = finger.tip_curvature
    with np.errstate(divide="ignore", invalid="ignore"):
        margin = sliding_margin_terms(kappa_o, kappa_f, s[:, 0], s[:, 1], phi, f[:, 0])
        G, H = contact_terms(px, py, theta, kappa_o, kappa_f, s[:, 0], s[:, 1], phi, f[:, 0], fy, sliding=sliding)
    G = np.stack(np.broadcast_arrays(*G), axis=-1)  # (n, 3)
    H = np.stack([np.stack(np.broadcast_arrays(*row), axis=-1) for row in H], axis=-2)  # (n, 3, 3)
    keep = np.all(np.isfinite(H), axis=(1, 2)) & (np.asarray(margin) > 0 if sliding else True)
    if not np.any(keep):
        return False
    d = np.array(scaling_diagonal(L_c))
    DHD = H[keep] * d[None, :, None] * d[None, None, :]
    v = _unit_scaled(eps, L_c)
    form = np.einsum("i,nij,j->n", v, DHD, v) + _curvature_term(G[keep], v, L_c)
    size = np.linalg.norm(DHD, axis=(1, 2))
    return bool(np.all(np.abs(form) <= DEGENERACY_RTOL * size))


def _curvature_term(G: np.ndarray, v: np.ndarray, L_c: float) -> np.ndarray:
    """``G . eps''`` of the rigid rotation along ``eps = D v`` (N/m): rotating by zeta about c moves the origin
    along the curve ``c - Rot(zeta) c``, whose second derivative is ``zeta'^2 c``; with ``c = (-eps_y, eps_x) /
    eps_zeta`` that is ``eps_zeta (G_y eps_x - G_x eps_y)`` (0 for a translation). The energy along the rigid
    motion is ``eps^T H eps + G . eps''``; summed over fingers and load G = 0 at equilibrium, so the grasp's
    form eps^T H eps is zero at every admissible (equilibrium) design when every term's energy is zero."""
    ex, ey, ez = v[0], v[1], v[2] / L_c
    return ez * (G[..., 1] * ex - G[..., 0] * ey)


def null_directions(problem: Problem) -> tuple[NullDirection, ...]:
    """Directions along which ``eps^T H eps = 0`` for every admissible design of ``problem`` (empty if none).

    A direction qualifies when, for every finger, it is the finger's own null direction (module docstring) at
    every admissible location of that finger, the finger's form along it is zero for sampled stiffnesses, forces
    and stiffness angles within their bounds, and the load's ``(F . q) zeta^2`` is zero along it. Then
    lambda_min(D H D) <= 0 for every design: no stable grasp exists. Seeded (deterministic), a few ms.
    """
    L_c = characteristic_length(problem)
    rng = np.random.default_rng(0)
    common: np.ndarray | None = None
    frames = [_frames(problem, k) for k in range(len(problem.fingers))]
    # first every finger's candidate direction at every location (the usual way out: two differ), then the
    # energies along it (in the order of a finger-by-finger scan, so the samples drawn are the same)
    d = np.array(scaling_diagonal(L_c))
    for k, finger in enumerate(problem.fingers):
        sliding = finger.mode == "sliding"
        if common is None:
            common = _unit_scaled(_candidate(frames[k][0], sliding), L_c)
        V = _candidates(frames[k], sliding) / d  # every location at once; unit rows as in _unit_scaled
        V = V / np.linalg.norm(V, axis=1)[:, None]
        V = np.where(np.abs(V) <= 1e-12, 0.0, V)
        if np.any(np.abs(np.abs(V @ common) - 1.0) > 1e-9):
            return ()  # two fingers (or two locations of one finger) have different null directions
    for k, finger in enumerate(problem.fingers):
        sliding = finger.mode == "sliding"
        for frame in frames[k]:
            if not _finger_zero(problem, k, frame, _candidate(frame, sliding), L_c, rng):
                return ()
    if common is None:
        return ()
    G_e, H_e = load_gradient_hessian(problem.load)
    zeta = common[2] / L_c  # unscaled rotation component per unit scaled vector
    load_form = H_e[2, 2] * zeta * zeta + float(_curvature_term(G_e, common, L_c))  # F . (q - c) zeta^2
    if abs(load_form) > DEGENERACY_RTOL * _stiffness_size(problem):
        return ()
    return (_describe(problem, common, L_c),)


def _stiffness_size(problem: Problem) -> float:
    values = [v for f in problem.fingers for v in (f.stiffness.upper if f.stiffness.is_free else f.stiffness.value)]
    return max(values)


def _describe(problem: Problem, v: np.ndarray, L_c: float) -> NullDirection:
    sliding = [k for k, f in enumerate(problem.fingers) if f.mode == "sliding"]
    rolling = [k for k, f in enumerate(problem.fingers) if f.mode != "sliding"]
    names = ", ".join(f"fingers[{k}]" for k in range(len(problem.fingers)))
    zeta = v[2] / L_c
    if abs(v[2]) <= 1e-12:
        kind, centre = "translation", None
        motion = f"a translation along ({v[0]:+.4f}, {v[1]:+.4f})"
        why = ("the frictionless contacts of " + names + " are on flat faces parallel to it: a sliding finger "
               "cannot resist a motion that slides the object along its own surface (eq. (22): H^fs has this "
               "null vector whatever s, f and the tip)")
    else:
        # eps = zeta (c_y, -c_x, 1): rotation about c
        cx, cy = (0.0 if abs(c) <= 1e-12 * L_c else c for c in (-v[1] / zeta, v[0] / zeta))
        kind, centre = "rotation", (float(cx), float(cy))
        motion = f"a rotation about ({cx:.6g}, {cy:.6g}) m"
        parts = []
        if sliding:
            parts.append("the frictionless (sliding) " + ", ".join(f"fingers[{k}]" for k in sliding)
                         + " touch the object where its centre of curvature is this point, so the rotation slides "
                           "the object along its own osculating circle under the tips (eq. (22): H^fs has this null "
                           "vector whatever s, f and the tip)")
        if rolling:
            parts.append("the rolling " + ", ".join(f"fingers[{k}]" for k in rolling)
                         + " touch the object at this point and their geometric term vanishes (eqs. (15), (17))")
        why = "; ".join(parts)
    cause = (f"{motion} has zero stiffness for every admissible design: {why}; the load adds no stiffness along "
             "it. Give a finger friction (mode = \"rolling\") or move a contact so that the fingers' null "
             "directions differ")
    return NullDirection(direction=tuple(float(x) for x in v), kind=kind, centre=centre, cause=cause)
