"""Closed-form force/moment vector G and grasp stiffness matrix H (paper Section II.D, docs/conventions.md).

Every formula is written once in scalar arithmetic (:func:`contact_terms`), so the same code evaluates on
Python floats, on numpy arrays of any shape (a batch of contacts, broadcast element by element) and on
CasADi SX/MX symbols (the optimizer differentiates through it).

Notation (all in the object frame unless said otherwise): ``R = Rot(theta)`` is the orientation of ``L_f``,
``W = [R ; p x R]`` (3x2), ``S_L = Rot(phi) S Rot(phi)^T`` (N/m), ``f_L = (f_x, f_y)`` (N),
``^{L}p_o = -R^T p`` (m), ``K = kappa_o + kappa_f`` (1/m), ``v_z = (0, 0, 1)``.

* rolling, eqs. (15), (17): ``G = W f_L``,
  ``H^fr = W S_L W^T + f_L . (^{L}p_o - u1 / K) v_z v_z^T``
* sliding, eqs. (21), (22 corrected in docs/conventions.md): ``G = W u1 f_x`` (f_y = 0) and
  ``H^fs = H^fr - X X^T / s'22`` with ``X = W S_L u2 - (kappa_f f_x / K) v_z`` (25) and
  ``s'22 = u2^T S_L u2 + (kappa_o kappa_f / K) f_x`` (20).

Units: G = (N, N, N m); H blocks: translation N/m, coupling N, rotation N m/rad.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from .model import Contact, Load

__all__ = [
    "ContactParameters",
    "contact_parameters",
    "contact_terms",
    "sliding_margin_terms",
    "friction_direction_terms",
    "contact_gradient_hessian",
    "sliding_margin",
    "friction_direction",
    "friction_difference",
    "load_gradient_hessian",
    "load_terms",
    "grasp_gradient_hessian",
    "contact_hessian_magnitude",
    "grasp_hessian_magnitude",
    "is_symbolic",
]


class ContactParameters(NamedTuple):
    """The ten scalars of one contact, in the call order of :func:`contact_terms` (floats, numpy or CasADi)."""

    px: Any  #: contact position x (m)
    py: Any  #: contact position y (m)
    angle: Any  #: theta, angle of L_f (rad)
    object_curvature: Any  #: kappa_o (1/m)
    finger_curvature: Any  #: kappa_f (1/m)
    stiffness_x: Any  #: s_x (N/m)
    stiffness_y: Any  #: s_y (N/m)
    stiffness_angle: Any  #: phi (rad)
    force_x: Any  #: f_x in L_f (N); pushing is f_x < 0
    force_y: Any  #: f_y in L_f (N)


def is_symbolic(*values: Any) -> bool:
    """True when any value is a CasADi symbol or matrix (SX, MX, DM)."""
    return any(isinstance(v, (ca.SX, ca.MX, ca.DM)) for v in values)


def _trig(*values: Any):
    """(sin, cos) for the values' kind: ``math``'s on plain Python floats/ints (numpy scalars would make every
    following operation a numpy scalar one, ~3x slower; the same IEEE operations), CasADi's on symbols, numpy's
    otherwise (arrays, numpy scalars)."""
    for v in values:
        kind = type(v)
        if kind is not float and kind is not int:
            break
    else:
        return math.sin, math.cos
    if is_symbolic(*values):
        return ca.sin, ca.cos
    return np.sin, np.cos


def _w_columns(px, py, theta, trig=None):
    """Columns of ``W = [R ; p x R]`` (eq. (15)): two 3-vectors as tuples of scalars (``trig``: (sin, cos) to use,
    default :func:`_trig`'s choice)."""
    sin, cos = _trig(px, py, theta) if trig is None else trig
    c, s = cos(theta), sin(theta)
    # R = [[c, -s], [s, c]]; column j: (R0j, R1j, px R1j - py R0j)
    w1 = (c, s, px * s - py * c)
    w2 = (-s, c, px * c + py * s)
    return w1, w2


def _stiffness_local(sx, sy, phi, trig=None):
    """``S_L = Rot(phi) diag(sx, sy) Rot(phi)^T`` (N/m) as (S11, S12, S22)."""
    sin, cos = _trig(sx, sy, phi) if trig is None else trig
    c, s = cos(phi), sin(phi)
    s11 = sx * c * c + sy * s * s
    s22 = sx * s * s + sy * c * c
    s12 = (sx - sy) * c * s
    return s11, s12, s22


def sliding_margin_terms(kappa_o, kappa_f, sx, sy, phi, fx):
    """``s'22 = u2^T S_L u2 + kappa_o kappa_f / (kappa_o + kappa_f) f_x`` (N/m), eq. (20)."""
    _, _, s22 = _stiffness_local(sx, sy, phi)
    return s22 + kappa_o * kappa_f / (kappa_o + kappa_f) * fx


def friction_direction_terms(px, py, theta, kappa_o, kappa_f, sx, sy, phi, fx):
    """``X = W S_L u2 - (kappa_f f_x / K) v_z`` (eq. (25)) as a tuple of 3 scalars."""
    w1, w2 = _w_columns(px, py, theta)
    _, s12, s22 = _stiffness_local(sx, sy, phi)
    K = kappa_o + kappa_f
    return tuple(w1[i] * s12 + w2[i] * s22 for i in range(2)) + (
        w1[2] * s12 + w2[2] * s22 - kappa_f * fx / K,
    )


def contact_terms(px, py, theta, kappa_o, kappa_f, sx, sy, phi, fx, fy, sliding=False):
    """G_k and H_k of one contact in scalar arithmetic; floats, numpy arrays or CasADi symbols.

    Args:
        px, py: contact position ``^o p_{Lf}`` (m).
        theta: angle of ``L_f`` (rad). kappa_o, kappa_f: curvatures (1/m). sx, sy: stiffness (N/m).
        phi: stiffness angle (rad). fx, fy: contact force in ``L_f`` (N).
        sliding: False (rolling, (15)/(17)), True (sliding, (21)/(22 corrected)), or, for numpy batches,
            an array of 0/1 selecting the mode element by element. For sliding, fy must be 0 (eq. (19)).

    Returns:
        ``(G, H)``: G a tuple of 3 scalars, H a 3x3 nested tuple (symmetric).
    """
    args = (px, py, theta, kappa_o, kappa_f, sx, sy, phi, fx, fy, sliding)
    try:
        return _contact_terms(*args)
    except (ZeroDivisionError, ValueError, OverflowError):
        if _trig(px, py, theta)[0] is not math.sin and _trig(sx, sy, phi)[0] is not math.sin:
            raise  # not the plain-float path: numpy's or CasADi's own error
        # plain floats where numpy scalars give inf/nan (a zero sliding margin, math.sin(inf)): numpy's
        # trigonometry as before, so the result (or the error) is the one of numpy scalar arithmetic
        return _contact_terms(*args, trig=(np.sin, np.cos))


def _contact_terms(px, py, theta, kappa_o, kappa_f, sx, sy, phi, fx, fy, sliding=False, trig=None):
    w1, w2 = _w_columns(px, py, theta, trig)
    s11, s12, s22 = _stiffness_local(sx, sy, phi, trig)
    K = kappa_o + kappa_f
    # W S_L = [w1 s11 + w2 s12, w1 s12 + w2 s22]
    a = tuple(w1[i] * s11 + w2[i] * s12 for i in range(3))
    b = tuple(w1[i] * s12 + w2[i] * s22 for i in range(3))
    G = tuple(w1[i] * fx + w2[i] * fy for i in range(3))
    # ^{L}p_o = -R^T p: (-(c px + s py), s px - c py); (c, s) = (w1[0], w1[1])
    c, s = w1[0], w1[1]
    lpo1 = -(c * px + s * py)
    lpo2 = s * px - c * py
    geometric = fx * (lpo1 - 1.0 / K) + fy * lpo2
    # upper triangle only, mirrored below: H is exactly symmetric in floating point
    upper = {(i, j): a[i] * w1[j] + b[i] * w2[j] for i in range(3) for j in range(i, 3)}
    upper[2, 2] = upper[2, 2] + geometric
    if sliding is not False and sliding is not None:
        X = (b[0], b[1], b[2] - kappa_f * fx / K)
        margin = s22 + kappa_o * kappa_f / K * fx
        scale = (1.0 / margin) if sliding is True else (sliding / margin)
        upper = {(i, j): h - scale * (X[i] * X[j]) for (i, j), h in upper.items()}
    H = tuple(tuple(upper[min(i, j), max(i, j)] for j in range(3)) for i in range(3))
    return G, H


def contact_parameters(contact: Contact) -> ContactParameters:
    """The :class:`ContactParameters` of a :class:`graspopt.model.Contact`."""
    (px, py), (sx, sy), (fx, fy) = contact.position, contact.stiffness, contact.force
    return ContactParameters(px, py, contact.angle, contact.object_curvature, contact.finger_curvature, sx, sy,
                             contact.stiffness_angle, fx, fy)


def contact_gradient_hessian(contact: Contact) -> tuple[np.ndarray, np.ndarray]:
    """G_k (3,) and H_k (3, 3) of one contact as numpy arrays, eqs. (15)/(17) or (21)/(22 corrected).

    G is in (N, N, N m); H in N/m (translation), N (coupling), N m/rad (rotation).
    """
    if not isinstance(contact, Contact):
        raise TypeError(f"contact: expected a graspopt Contact, got {type(contact).__name__}")
    G, H = contact_terms(*contact_parameters(contact), sliding=contact.mode == "sliding")
    return np.array(G, dtype=float), np.array(H, dtype=float)


def sliding_margin(contact: Contact) -> float:
    """s'22 of eq. (20) (N/m), defined for any mode; a sliding contact is feasible only where it is > 0."""
    return float(
        sliding_margin_terms(contact.object_curvature, contact.finger_curvature, *contact.stiffness,
                             contact.stiffness_angle, contact.force[0])
    )


def friction_direction(contact: Contact) -> np.ndarray:
    """X of eq. (25), the direction in which losing friction costs stiffness: (N/m, N/m, N)."""
    v = contact_parameters(contact)
    return np.array(friction_direction_terms(v.px, v.py, v.angle, v.object_curvature, v.finger_curvature,
                                             v.stiffness_x, v.stiffness_y, v.stiffness_angle, v.force_x),
                    dtype=float)


def friction_difference(contact: Contact) -> np.ndarray:
    """``H^fd = H^fr - H^fs = X X^T / s'22`` (eq. (24)) at the contact's parameters with f_y = 0."""
    X = friction_direction(contact)
    return np.outer(X, X) / sliding_margin(contact)


def load_gradient_hessian(load: Load | None) -> tuple[np.ndarray, np.ndarray]:
    """G_e and H_e of an external dead load (see :class:`graspopt.model.Load`).

    ``U_e = -F . (Rot(zeta) q + t - q) - M zeta``:  ``G_e = -(F_x, F_y, q x F + M)``,
    ``H_e = (F . q) v_z v_z^T``.
    """
    if load is None:
        return np.zeros(3), np.zeros((3, 3))
    (Fx, Fy), (qx, qy) = load.force, load.point
    G, H = load_terms(float(Fx), float(Fy), float(qx), float(qy), float(load.moment))
    return np.array(G, dtype=float), np.array(H, dtype=float)


def load_terms(Fx, Fy, qx, qy, moment):
    """G_e and H_e of :func:`load_gradient_hessian` in scalar arithmetic (floats, numpy or CasADi); N, N m."""
    zero = 0 * Fx
    G = (-Fx, -Fy, -(qx * Fy - qy * Fx + moment))
    H = ((zero, zero, zero), (zero, zero, zero), (zero, zero, Fx * qx + Fy * qy))
    return G, H


def grasp_gradient_hessian(
    contacts: Iterable[Contact] | Sequence[Contact], load: Load | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Grasp totals ``G = G_e + sum G_k``, ``H = H_e + sum H_k`` (eq. (12)) as numpy arrays.

    Summed entry by entry in scalar arithmetic (plain floats for plain-float contacts: the same additions, in the
    same order, as summing the arrays of :func:`load_gradient_hessian` and :func:`contact_gradient_hessian`)."""
    G, H = _load_sums(load)
    for contact in contacts:
        if not isinstance(contact, Contact):
            raise TypeError(f"contact: expected a graspopt Contact, got {type(contact).__name__}")
        terms = _float_terms(contact)
        if terms is None:
            Gk, Hk = contact_terms(*contact_parameters(contact), sliding=contact.mode == "sliding")
            G = [G[i] + float(Gk[i]) for i in range(3)]
            H = [[H[i][j] + float(Hk[i][j]) for j in range(3)] for i in range(3)]
        else:
            g0, g1, g2, h00, h01, h02, h11, h12, h22 = terms
            G = [G[0] + g0, G[1] + g1, G[2] + g2]
            (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = H
            H = [[a00 + h00, a01 + h01, a02 + h02], [a10 + h01, a11 + h11, a12 + h12],
                 [a20 + h02, a21 + h12, a22 + h22]]
    return np.array(G, dtype=float), np.array(H, dtype=float)


def _plain_float_fields(contact: Contact) -> tuple[float, ...] | None:
    """(p_x, p_y, s_x, s_y, f_x, f_y, theta, kappa_o, kappa_f, phi) of a contact whose fields are all plain Python
    floats (the float fast paths' precondition), else None."""
    (px, py), (sx, sy), (fx, fy) = contact.position, contact.stiffness, contact.force
    theta, ko, kf, phi = contact.angle, contact.object_curvature, contact.finger_curvature, contact.stiffness_angle
    flt = float
    if not (type(px) is flt and type(py) is flt and type(theta) is flt and type(ko) is flt and type(kf) is flt
            and type(sx) is flt and type(sy) is flt and type(phi) is flt and type(fx) is flt and type(fy) is flt):
        return None
    return px, py, sx, sy, fx, fy, theta, ko, kf, phi


def _float_terms(contact: Contact):
    """G_k and the upper triangle of H_k of a plain-float contact, (g0, g1, g2, h00, h01, h02, h11, h12, h22): the
    operations of :func:`contact_terms` in the same order (the same bits), without its tuples and dicts; None when
    a field is no plain float or the arithmetic fails (then :func:`contact_terms` decides, with its fallback)."""
    fields = _plain_float_fields(contact)
    if fields is None:
        return None
    px, py, sx, sy, fx, fy, theta, ko, kf, phi = fields
    try:
        c, s = math.cos(theta), math.sin(theta)
        w12, w22 = px * s - py * c, px * c + py * s  # w1 = (c, s, w12), w2 = (-s, c, w22)
        cp, sp = math.cos(phi), math.sin(phi)
        s11 = sx * cp * cp + sy * sp * sp
        s22 = sx * sp * sp + sy * cp * cp
        s12 = (sx - sy) * cp * sp
        K = ko + kf
        a0, a1, a2 = c * s11 + -s * s12, s * s11 + c * s12, w12 * s11 + w22 * s12
        b0, b1, b2 = c * s12 + -s * s22, s * s12 + c * s22, w12 * s12 + w22 * s22
        g0, g1, g2 = c * fx + -s * fy, s * fx + c * fy, w12 * fx + w22 * fy
        geometric = fx * (-(c * px + s * py) - 1.0 / K) + fy * (s * px - c * py)
        h00, h01, h02 = a0 * c + b0 * -s, a0 * s + b0 * c, a0 * w12 + b0 * w22
        h11, h12 = a1 * s + b1 * c, a1 * w12 + b1 * w22
        h22 = a2 * w12 + b2 * w22 + geometric
        if contact.mode == "sliding":
            x2 = b2 - kf * fx / K
            scale = 1.0 / (s22 + ko * kf / K * fx)
            h00, h01, h02 = h00 - scale * (b0 * b0), h01 - scale * (b0 * b1), h02 - scale * (b0 * x2)
            h11, h12, h22 = h11 - scale * (b1 * b1), h12 - scale * (b1 * x2), h22 - scale * (x2 * x2)
    except (ZeroDivisionError, ValueError, OverflowError):
        return None
    return g0, g1, g2, h00, h01, h02, h11, h12, h22


def _load_sums(load: Load | None) -> tuple[list[float], list[list[float]]]:
    """G_e and H_e of :func:`load_gradient_hessian` as lists of floats (the starting point of the grasp's sums)."""
    if load is None:
        return [0.0, 0.0, 0.0], [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    (Fx, Fy), (qx, qy) = load.force, load.point
    G, H = load_terms(float(Fx), float(Fy), float(qx), float(qy), float(load.moment))
    return [float(g) for g in G], [[float(h) for h in row] for row in H]


def contact_hessian_magnitude(contact: Contact) -> np.ndarray:
    """Magnitude of the terms whose sum is H_k (3, 3; the units of H_k): :func:`contact_terms`' products evaluated
    on absolute values, so that the rounding error of every computed entry is at most a few ulps of it.

    H_ij can cancel to rounding noise (three frictionless fingers on a circle: H_33 ~ 1e-16 of its terms); the
    magnitude tells noise from a small genuine entry (:func:`graspopt.conventions.definiteness_noise`).
    """
    v = contact_parameters(contact)
    c, s = abs(math.cos(v.angle)), abs(math.sin(v.angle))
    px, py = abs(v.px), abs(v.py)
    w1 = (c, s, px * s + py * c)
    w2 = (s, c, px * c + py * s)
    cp, sp = abs(math.cos(v.stiffness_angle)), abs(math.sin(v.stiffness_angle))
    sx, sy = abs(v.stiffness_x), abs(v.stiffness_y)
    s11, s22, s12 = sx * cp * cp + sy * sp * sp, sx * sp * sp + sy * cp * cp, (sx + sy) * cp * sp
    K = v.object_curvature + v.finger_curvature
    a = [w1[i] * s11 + w2[i] * s12 for i in range(3)]
    b = [w1[i] * s12 + w2[i] * s22 for i in range(3)]
    M = np.array([[a[i] * w1[j] + b[i] * w2[j] for j in range(3)] for i in range(3)])
    M[2, 2] += abs(v.force_x) * (c * px + s * py + 1.0 / abs(K)) + abs(v.force_y) * (s * px + c * py)
    if contact.mode == "sliding":
        X = np.array([b[0], b[1], b[2] + abs(v.finger_curvature * v.force_x / K)])
        margin = abs(sliding_margin(contact))
        M = M + (np.outer(X, X) / margin if margin > 0 else np.inf)
    return 0.5 * (M + M.T)


def grasp_hessian_magnitude(contacts: Iterable[Contact], load: Load | None = None) -> np.ndarray:
    """Magnitude of the terms whose sum is the grasp's H (eq. (12)): the contacts' :func:`contact_hessian_magnitude`
    and the load's ``|F_x q_x| + |F_y q_y|`` in the rotation entry (3, 3)."""
    M = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    if load is not None:
        M[2][2] = float(abs(load.force[0] * load.point[0]) + abs(load.force[1] * load.point[1]))
    for contact in contacts:
        Mk = _float_magnitude(contact)
        if Mk is None:
            Mk = contact_hessian_magnitude(contact).tolist()
        (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = M
        (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = Mk
        M = [[a00 + b00, a01 + b01, a02 + b02], [a10 + b10, a11 + b11, a12 + b12], [a20 + b20, a21 + b21, a22 + b22]]
    return np.array(M, dtype=float)


def _float_magnitude(contact: Contact) -> list[list[float]] | None:
    """:func:`contact_hessian_magnitude` of a plain-float contact as nested lists: its operations in the same
    order on floats (the same bits, without the small numpy arrays); None when a field is no plain float or the
    arithmetic fails (then :func:`contact_hessian_magnitude` decides)."""
    fields = _plain_float_fields(contact)
    if fields is None:
        return None
    px, py, sx, sy, fx, fy, theta, ko, kf, phi = fields
    try:
        c, s = abs(math.cos(theta)), abs(math.sin(theta))
        px, py = abs(px), abs(py)
        w1 = (c, s, px * s + py * c)
        w2 = (s, c, px * c + py * s)
        cp, sp = abs(math.cos(phi)), abs(math.sin(phi))
        sx, sy = abs(sx), abs(sy)
        s11, s22, s12 = sx * cp * cp + sy * sp * sp, sx * sp * sp + sy * cp * cp, (sx + sy) * cp * sp
        K = ko + kf
        w10, w11, w12 = w1
        w20, w21, w22 = w2
        a0, a1, a2 = w10 * s11 + w20 * s12, w11 * s11 + w21 * s12, w12 * s11 + w22 * s12
        b0, b1, b2 = w10 * s12 + w20 * s22, w11 * s12 + w21 * s22, w12 * s12 + w22 * s22
        m00, m01, m02 = a0 * w10 + b0 * w20, a0 * w11 + b0 * w21, a0 * w12 + b0 * w22
        m10, m11, m12 = a1 * w10 + b1 * w20, a1 * w11 + b1 * w21, a1 * w12 + b1 * w22
        m20, m21, m22 = a2 * w10 + b2 * w20, a2 * w11 + b2 * w21, a2 * w12 + b2 * w22
        m22 = m22 + (abs(fx) * (c * px + s * py + 1.0 / abs(K)) + abs(fy) * (s * px + c * py))
        if contact.mode == "sliding":
            x0, x1, x2 = b0, b1, b2 + abs(kf * fx / K)
            margin = abs(sliding_margin(contact))
            if margin > 0:
                m00, m01, m02 = m00 + x0 * x0 / margin, m01 + x0 * x1 / margin, m02 + x0 * x2 / margin
                m10, m11, m12 = m10 + x1 * x0 / margin, m11 + x1 * x1 / margin, m12 + x1 * x2 / margin
                m20, m21, m22 = m20 + x2 * x0 / margin, m21 + x2 * x1 / margin, m22 + x2 * x2 / margin
            else:
                inf = math.inf
                m00, m01, m02, m10, m11, m12, m20, m21, m22 = (v + inf for v in (m00, m01, m02, m10, m11, m12,
                                                                                 m20, m21, m22))
    except (ZeroDivisionError, ValueError, OverflowError):
        return None
    return [[0.5 * (m00 + m00), 0.5 * (m01 + m10), 0.5 * (m02 + m20)],
            [0.5 * (m10 + m01), 0.5 * (m11 + m11), 0.5 * (m12 + m21)],
            [0.5 * (m20 + m02), 0.5 * (m21 + m12), 0.5 * (m22 + m22)]]


def to_casadi(G, H):
    """Stack scalar-arithmetic (G, H) from :func:`contact_terms` into CasADi column / matrix."""
    return ca.vertcat(*G), ca.vertcat(*[ca.horzcat(*row) for row in H])


def to_numpy(G, H):
    """Stack scalar-arithmetic (G, H) into numpy arrays of shape (..., 3) and (..., 3, 3)."""
    G = np.stack(np.broadcast_arrays(*G), axis=-1)
    rows = [np.stack(np.broadcast_arrays(*row), axis=-1) for row in H]
    return G, np.stack(rows, axis=-2)
