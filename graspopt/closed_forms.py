"""The paper's closed-form parameter derivatives and displacement directions (Section III), as functions.

Each function takes a :class:`graspopt.model.Contact` and returns numpy arrays in the object frame. Every one
is tested against CasADi AD of the mechanics code (:mod:`graspopt.sensitivity`), which in turn is tested
against finite differences of the energy reference. Where the printed formula is misprinted or singular at
zero curvature, the form implemented is the one of docs/conventions.md and the docstring says so.

Notation (docs/conventions.md): ``R = Rot(theta)`` orientation of L_f, ``W = [R ; p x R]`` (3x2), ``S_L = Rot(phi) S
Rot(phi)^T`` (N/m), ``f_L = (f_x, f_y)`` (N), ``^{L}p_o = -R^T p`` (m), ``K = kappa_o + kappa_f`` (1/m),
``s_22 = u2^T S_L u2``, ``s_12 = u1^T S_L u2``, ``s'22 = s_22 + (kappa_o kappa_f / K) f_x`` (20),
``X = W S_L u2 - (kappa_f f_x / K) v_z`` (25), ``Omega = Rot(pi/2)``. "x" between 3-vectors is the cross
product of configuration space (the paper's circled times).

Units: derivatives of G are in (N, N, N m) per unit of the parameter, of H in (N/m, N, N m/rad) per unit of
the parameter (1/m for curvatures, N/m for stiffnesses, N for forces, m for frame translations and locations,
rad for angles).

Parameter conventions (what is held, frame deviations, the sign of location_finger): see
:mod:`graspopt.sensitivity`. In particular (81) is implemented with a_f measured forward along the fingertip,
``d/da_f = -d/dy_Lo + kappa_f d/dzeta_Lo``, the negative of the printed form.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .model import Contact, GraspInputError

__all__ = [
    "dH_rolling_dcurvature",
    "dH_sliding_dobject_curvature",
    "sliding_curvature_direction",
    "finger_centre_direction",
    "dH_sliding_dfinger_curvature",
    "object_centre_direction",
    "dsliding_margin_dcurvatures",
    "stiffness_directions",
    "dH_rolling_dstiffness",
    "sliding_stiffness_directions",
    "dH_sliding_dstiffness",
    "dsliding_margin_dstiffness",
    "dG_dforce",
    "dH_rolling_dforce",
    "outside_in_margin",
    "dH_sliding_dforce_x",
    "dsliding_margin_dforce_x",
    "dG_dframe",
    "dH_rolling_dframe",
    "frame_x_split",
    "dH_sliding_dframe",
    "dH_sliding_dframe_x_centres",
    "dH_dstiffness_angle",
    "location_derivatives",
    "friction_direction",
    "friction_null_space",
    "object_curvature_null_space",
    "finger_curvature_null_space",
    "stiffness_null_spaces",
    "null_space_basis",
    "grasp_friction_difference",
    "closed_form_sensitivity",
    "closed_form_margin_sensitivity",
]

_VZ = np.array([0.0, 0.0, 1.0])
_OMEGA = np.array([[0.0, -1.0], [1.0, 0.0]])


def _rot(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _cross2(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _W(p: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``W = [R ; p x R]`` (3x2) of a frame at p with orientation R (eq. (15), Appendix A (84))."""
    return np.vstack([R, [_cross2(p, R[:, 0]), _cross2(p, R[:, 1])]])


@dataclass(frozen=True)
class _Terms:
    p: np.ndarray
    R: np.ndarray
    W: np.ndarray
    Rphi: np.ndarray
    SL: np.ndarray
    f: np.ndarray
    ko: float
    kf: float
    K: float
    lpo: np.ndarray
    s22: float
    s12: float
    sp: float
    X: np.ndarray


def _terms(contact: Contact) -> _Terms:
    if not isinstance(contact, Contact):
        raise GraspInputError("contact", contact, "expected a graspopt.Contact")
    p = np.array(contact.position)
    R = _rot(contact.angle)
    W = _W(p, R)
    Rphi = _rot(contact.stiffness_angle)
    SL = Rphi @ np.diag(contact.stiffness) @ Rphi.T
    f = np.array(contact.force)
    ko, kf = contact.object_curvature, contact.finger_curvature
    K = ko + kf
    s22, s12 = SL[1, 1], SL[0, 1]
    sp = s22 + ko * kf / K * f[0]
    X = W @ SL[:, 1] - (kf * f[0] / K) * _VZ
    return _Terms(p, R, W, Rphi, SL, f, ko, kf, K, -R.T @ p, s22, s12, sp, X)


def _sym(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a b^T + b a^T``."""
    return np.outer(a, b) + np.outer(b, a)


def _cross3(a, b) -> np.ndarray:
    return np.cross(np.asarray(a, float), np.asarray(b, float))


def _require_sliding_force(contact: Contact) -> None:
    if abs(contact.force[1]) > 1e-9 * max(1.0, abs(contact.force[0])):
        raise GraspInputError("force", contact.force, "sliding-contact formulas need f_y = 0 (eq. (19))")


# ---------------------------------------------------------------------------------------------- curvature


def dH_rolling_dcurvature(contact: Contact) -> np.ndarray:
    """Eq. (33): ``dH^fr/dkappa_o = dH^fr/dkappa_f = f_x / K^2 v_z v_z^T`` (only the rotation entry: N m^2/rad
    per unit of curvature, i.e. (N m/rad) / (1/m)).

    Negative semi-definite since f_x < 0. dG^fr/dkappa = 0 (32).
    """
    t = _terms(contact)
    return t.f[0] / t.K**2 * np.outer(_VZ, _VZ)


def sliding_curvature_direction(contact: Contact) -> np.ndarray:
    """Q of eq. (36), ``Q = d alpha_o^fs / d eps`` up to sign, in the form regular at kappa_f = 0:

    ``Q = (kappa_f X - s'22 v_z) / (K s'22)``, which equals the printed ``kappa_f X_kf / (K s'22)`` with X_kf
    of (37) (curvature-centre frame of the finger, singular at kappa_f = 0). Units: arc length (m) per unit
    displacement (m, m, rad), i.e. (1, 1, m).
    """
    t = _terms(contact)
    return (t.kf * t.X - t.sp * _VZ) / (t.K * t.sp)


def dH_sliding_dobject_curvature(contact: Contact) -> np.ndarray:
    """Eq. (35): ``dH^fs/dkappa_o = f_x Q Q^T`` with Q of (36) (regular form). Negative semi-definite.

    dG^fs/dkappa_o = 0 (34). Requires f_y = 0.
    """
    _require_sliding_force(contact)
    t = _terms(contact)
    Q = sliding_curvature_direction(contact)
    return t.f[0] * np.outer(Q, Q)


def finger_centre_direction(contact: Contact) -> np.ndarray:
    """X_kf of eq. (37): ``W_kf S_L u2 - f_x v_z`` with W_kf the W of the finger's curvature-centre frame
    (origin ``p - R u1 / kappa_f``, parallel to L_f, eq. (38)). Singular at kappa_f = 0 (then use
    :func:`sliding_curvature_direction`). Equals ``W S_L u2 - (s_22/kappa_f + f_x) v_z``.
    """
    t = _terms(contact)
    if t.kf == 0:
        raise GraspInputError("finger_curvature", 0.0, "X_kf of (37) needs kappa_f != 0 (curvature centre)")
    p_kf = t.p - t.R[:, 0] / t.kf
    return _W(p_kf, t.R) @ t.SL[:, 1] - t.f[0] * _VZ


def object_centre_direction(contact: Contact) -> np.ndarray:
    """X_koS2 of eq. (41): ``W_ko ^{ko}S u2``, W_ko of the object's curvature-centre frame at
    ``p + R u1 / kappa_o`` taken parallel to L_o (docs/conventions.md), so ``R_ko = -R`` and ``^{ko}S = S_L``:
    ``X_koS2 = -(W S_L u2 + (s_22 / kappa_o) v_z)``. Singular at kappa_o = 0 (use the regular
    ``kappa_o X_koS2 = -(kappa_o X + s'22 v_z)`` of :func:`dH_sliding_dfinger_curvature`).
    """
    t = _terms(contact)
    if t.ko == 0:
        raise GraspInputError("object_curvature", 0.0, "X_koS2 of (41) needs kappa_o != 0 (curvature centre)")
    p_ko = t.p + t.R[:, 0] / t.ko
    return _W(p_ko, -t.R) @ t.SL[:, 1]


def dH_sliding_dfinger_curvature(contact: Contact) -> np.ndarray:
    """Eq. (40) in the form regular at kappa_o = 0:

    ``dH^fs/dkappa_f = f_x (kappa_o X + s'22 v_z)(kappa_o X + s'22 v_z)^T / (K s'22)^2``,
    equal to the printed ``f_x kappa_o^2 X_koS2 X_koS2^T / (K s'22)^2`` since ``kappa_o X_koS2 = -(kappa_o X +
    s'22 v_z)``. Negative semi-definite. dG^fs/dkappa_f = 0 (34).
    """
    _require_sliding_force(contact)
    t = _terms(contact)
    d = t.ko * t.X + t.sp * _VZ
    return t.f[0] * np.outer(d, d) / (t.K * t.sp) ** 2


def dsliding_margin_dcurvatures(contact: Contact) -> tuple[float, float]:
    """Eq. (43): ``(ds'22/dkappa_o, ds'22/dkappa_f) = (kappa_f^2 f_x / K^2, kappa_o^2 f_x / K^2)`` (N)."""
    t = _terms(contact)
    return t.kf**2 * t.f[0] / t.K**2, t.ko**2 * t.f[0] / t.K**2


# ---------------------------------------------------------------------------------------------- stiffness


def stiffness_directions(contact: Contact) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (50): ``X_1 = W Rot(phi) u1``, ``X_2 = W Rot(phi) u2`` (dimensionless, m in the third entry)."""
    t = _terms(contact)
    return t.W @ t.Rphi[:, 0], t.W @ t.Rphi[:, 1]


def dH_rolling_dstiffness(contact: Contact) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (48)-(49): ``dH^fr/ds_x = X_1 X_1^T``, ``dH^fr/ds_y = X_2 X_2^T`` (PSD); dG/ds = 0 (47)."""
    X1, X2 = stiffness_directions(contact)
    return np.outer(X1, X1), np.outer(X2, X2)


def sliding_stiffness_directions(contact: Contact) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (55) ``X'_1 = X_1 - (u2^T Rot(phi) u1 / s'22) X`` and eq. (57) as corrected in docs/conventions.md
    (the printed (57) is garbled): ``X'_ko = X_2 - (u2^T Rot(phi) u2 / s'22) X``."""
    t = _terms(contact)
    X1, X2 = stiffness_directions(contact)
    return X1 - (t.Rphi[1, 0] / t.sp) * t.X, X2 - (t.Rphi[1, 1] / t.sp) * t.X


def dH_sliding_dstiffness(contact: Contact) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (54), (56): ``dH^fs/ds_x = X'_1 X'_1^T``, ``dH^fs/ds_y = X'_ko X'_ko^T`` (PSD); dG/ds = 0 (53)."""
    _require_sliding_force(contact)
    a, b = sliding_stiffness_directions(contact)
    return np.outer(a, a), np.outer(b, b)


def dsliding_margin_dstiffness(contact: Contact) -> tuple[float, float]:
    """Eq. (58): ``ds'22/ds_x = (u2^T Rot(phi) u1)^2``, ``ds'22/ds_y = (u2^T Rot(phi) u2)^2`` (dimensionless)."""
    t = _terms(contact)
    return t.Rphi[1, 0] ** 2, t.Rphi[1, 1] ** 2


def dH_dstiffness_angle(contact: Contact, mode: str | None = None) -> np.ndarray:
    """dH/dphi (not in the paper; derived here the same way): with ``dS_L/dphi = Omega S_L - S_L Omega``,
    rolling ``W (dS_L/dphi) W^T``; sliding additionally ``-(T X^T + X T^T)/s'22 + (dS_22/dphi) X X^T/s'22^2`` with
    ``T = W (dS_L/dphi) u2``. dG/dphi = 0 (f_L held). Units: those of H per rad."""
    t = _terms(contact)
    dS = _OMEGA @ t.SL - t.SL @ _OMEGA
    dH = t.W @ dS @ t.W.T
    if (contact.mode if mode is None else mode) == "sliding":
        _require_sliding_force(contact)
        T = t.W @ dS[:, 1]
        dH = dH - _sym(T, t.X) / t.sp + dS[1, 1] * np.outer(t.X, t.X) / t.sp**2
    return dH


# ---------------------------------------------------------------------------------------------- force


def dG_dforce(contact: Contact) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (59), (63): ``dG/df_x = W u1``, ``dG/df_y = W u2`` (rolling; sliding has only f_x)."""
    t = _terms(contact)
    return t.W[:, 0].copy(), t.W[:, 1].copy()


def outside_in_margin(contact: Contact) -> float:
    """``^{L}p_o . u1 - 1/K`` (m): condition (61) holds (and (60) is PSD) exactly when it is > 0."""
    t = _terms(contact)
    return float(t.lpo[0] - 1.0 / t.K)


def dH_rolling_dforce(contact: Contact) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (60) ``dH^fr/df_x = (^{L}p_o . u1 - 1/K) v_z v_z^T`` and eq. (62) as corrected in docs/conventions.md
    ``dH^fr/df_y = +(^{L}p_o . u2) v_z v_z^T`` (the printed minus sign is a misprint). Units m (N m/rad per N)."""
    t = _terms(contact)
    vv = np.outer(_VZ, _VZ)
    return (t.lpo[0] - 1.0 / t.K) * vv, t.lpo[1] * vv


def dH_sliding_dforce_x(contact: Contact) -> np.ndarray:
    """Eq. (64) in the regular form of docs/conventions.md (the printed coefficient ``1/(^{kf}p_{ko} . u1)`` is
    ``kappa_o kappa_f / K``):

    ``dH^fs/df_x = (^{L}p_o . u1 - 1/K) v_z v_z^T + (kappa_f/K)(v_z X^T + X v_z^T)/s'22
    + (kappa_o kappa_f / K) X X^T / s'22^2``.
    """
    _require_sliding_force(contact)
    t = _terms(contact)
    return ((t.lpo[0] - 1.0 / t.K) * np.outer(_VZ, _VZ) + (t.kf / t.K) * _sym(_VZ, t.X) / t.sp
            + (t.ko * t.kf / t.K) * np.outer(t.X, t.X) / t.sp**2)


def dsliding_margin_dforce_x(contact: Contact) -> float:
    """Eq. (68): ``ds'22/df_x = kappa_o kappa_f / K`` (1/m)."""
    t = _terms(contact)
    return t.ko * t.kf / t.K


# ---------------------------------------------------------------------------------------------- frame


def dG_dframe(contact: Contact, mode: str | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eqs. (71) (rolling) and (76) (sliding, f_y = 0): derivatives of G w.r.t. (x_Lo, y_Lo, zeta_Lo):
    ``(-f_y v_z, f_x v_z, W Omega f_L)``; for sliding ``(0, f_x v_z, W u2 f_x)``."""
    t = _terms(contact)
    if (contact.mode if mode is None else mode) == "sliding":
        _require_sliding_force(contact)
    return -t.f[1] * _VZ, t.f[0] * _VZ, t.W @ (_OMEGA @ t.f)


def dH_rolling_dframe(contact: Contact) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eqs. (72), (74), (75): derivatives of H^fr w.r.t. (x_Lo, y_Lo, zeta_Lo), with X_S1 = W S_L u1,
    X_S2 = W S_L u2:

    * (72) ``-v_z X_S2^T - X_S2 v_z^T + f_x v_z v_z^T``
    * (74) ``v_z X_S1^T + X_S1 v_z^T + f_y v_z v_z^T``
    * (75) ``W Omega S_L W^T + W S_L Omega^T W^T - (f_L^T Omega ^{L}p_o) v_z v_z^T``
    """
    t = _terms(contact)
    XS1, XS2 = t.W @ t.SL[:, 0], t.W @ t.SL[:, 1]
    vv = np.outer(_VZ, _VZ)
    dx = -_sym(_VZ, XS2) + t.f[0] * vv
    dy = _sym(_VZ, XS1) + t.f[1] * vv
    dz = t.W @ _OMEGA @ t.SL @ t.W.T + t.W @ t.SL @ _OMEGA.T @ t.W.T - float(t.f @ _OMEGA @ t.lpo) * vv
    return dx, dy, dz


def frame_x_split(contact: Contact) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The split of (72) into two rank-one terms and the direction (73):
    ``(1/f_x)(X_S2 - f_x v_z)(X_S2 - f_x v_z)^T`` (NEGATIVE semi-definite, since f_x < 0),
    ``-(1/f_x) X_S2 X_S2^T`` (POSITIVE semi-definite), and ``X_S2 - f_x v_z`` (73).

    The paper's text after (72) states the reverse definiteness (docs/conventions.md): with f_x < 0 the first
    term is NSD and the second PSD. Returns (first, second, direction_73).
    """
    t = _terms(contact)
    XS2 = t.W @ t.SL[:, 1]
    d = XS2 - t.f[0] * _VZ
    return np.outer(d, d) / t.f[0], -np.outer(XS2, XS2) / t.f[0], d


def dH_sliding_dframe(contact: Contact) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eqs. (77), (78) and (79) as corrected in docs/conventions.md, derivatives of H^fs w.r.t. (x_Lo, y_Lo, zeta_Lo):

    * (77) ``dH^fr/dx_Lo + s_22 (v_z X^T + X v_z^T) / s'22``
    * (78) ``dH^fr/dy_Lo - s_12 (v_z X^T + X v_z^T) / s'22``
    * (79) ``dH^fr/dzeta_Lo - (T X^T + X T^T) / s'22`` with ``T = W Omega S_L u2`` (the printed (79) puts an
      equals sign where the minus belongs)

    with the rolling derivatives (72), (74), (75) taken at f_y = 0.
    """
    _require_sliding_force(contact)
    t = _terms(contact)
    dx, dy, dz = dH_rolling_dframe(contact.replace(force=(contact.force[0], 0.0)))
    T = t.W @ _OMEGA @ t.SL[:, 1]
    return (dx + t.s22 * _sym(_VZ, t.X) / t.sp, dy - t.s12 * _sym(_VZ, t.X) / t.sp, dz - _sym(T, t.X) / t.sp)


def dH_sliding_dframe_x_centres(contact: Contact) -> np.ndarray:
    """The second line of (77), in the curvature-centre form (needs kappa_o != 0):

    ``dH^fs/dx_Lo = f_x [ (v_z X_koS2^T + X_koS2 v_z^T) / ((^{kf}p_{ko} . u1) s'22) + v_z v_z^T ]``

    with X_koS2 of (41) (object's curvature-centre frame parallel to L_o, docs/conventions.md) and
    ``1 / (^{kf}p_{ko} . u1) = kappa_o kappa_f / K`` (the distance between the centres of curvature is
    ``1/kappa_o + 1/kappa_f``). Equal to :func:`dH_sliding_dframe`'s first entry.
    """
    _require_sliding_force(contact)
    t = _terms(contact)
    Xko = object_centre_direction(contact)
    return t.f[0] * ((t.ko * t.kf / t.K) * _sym(_VZ, Xko) / t.sp + np.outer(_VZ, _VZ))


def location_derivatives(contact: Contact, mode: str | None = None):
    """Eqs. (80)-(81): ``(dG/da_o, dH/da_o, dG/da_f, dH/da_f)`` from the frame derivatives:

    ``d/da_o = d/dy_Lo + kappa_o d/dzeta_Lo`` (80, as printed) and, with a_f measured FORWARD along the
    fingertip (``^oA_{Lf}' = ^oA_{Lf} ^{Lf}A_{Cf}(a_f)``), ``d/da_f = -d/dy_Lo + kappa_f d/dzeta_Lo`` — the
    negative of the printed (81), which corresponds to the shift entering inverted (``A_Cf^-1``, as in (5)).
    """
    mode = contact.mode if mode is None else mode
    _, gy, gz = dG_dframe(contact, mode)
    _, hy, hz = dH_sliding_dframe(contact) if mode == "sliding" else dH_rolling_dframe(contact)
    ko, kf = contact.object_curvature, contact.finger_curvature
    return gy + ko * gz, hy + ko * hz, -gy + kf * gz, -hy + kf * hz


# ---------------------------------------------------------------------------------------------- directions


def friction_direction(contact: Contact) -> np.ndarray:
    """X^fd of eq. (25): ``W S_L u2 - (kappa_f f_x / K) v_z``; ``H^fr - H^fs = X X^T / s'22`` (24)."""
    return _terms(contact).X.copy()


def null_space_basis(direction) -> tuple[np.ndarray, np.ndarray]:
    """Basis (Y, Z) of the null space of ``d d^T``: ``Y = v_z x d``, ``Z = d x Y`` (the construction of (26),
    (39), (42), (51)-(52)). When d is parallel to v_z, Y vanishes and the basis is (v_x, v_y)."""
    d = np.asarray(direction, dtype=float)
    Y = _cross3(_VZ, d)
    if np.linalg.norm(Y) <= 1e-12 * np.linalg.norm(d):
        return np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    return Y, _cross3(d, Y)


def friction_null_space(contact: Contact) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (26): ``Y^fd = v_z x X^fd = I_23^T Omega R S_L u2``, ``Z^fd = X^fd x Y^fd``; both annihilate (24)."""
    t = _terms(contact)
    Y = np.append(_OMEGA @ t.R @ t.SL[:, 1], 0.0)
    return Y, _cross3(t.X, Y)


def object_curvature_null_space(contact: Contact) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (39) (derivation (88)), null space of (35): ``Y_kf = I_23^T Omega R S_L u2`` and
    ``Z_kf = [(f_x - ^{kf}p_o^T Omega S_L u2) R S_L u2 ; ||S_L u2||^2]``, ``^{kf}p_o = -R^T p_kf``,
    ``p_kf = p - R u1/kappa_f``. Needs kappa_f != 0 (at kappa_f = 0, Q is parallel to v_z and the null space is
    span(v_x, v_y): use ``null_space_basis(sliding_curvature_direction(c))``)."""
    t = _terms(contact)
    if t.kf == 0:
        raise GraspInputError("finger_curvature", 0.0, "(39) needs kappa_f != 0; use null_space_basis(Q)")
    a = t.R @ t.SL[:, 1]
    p_kf = t.p - t.R[:, 0] / t.kf
    kpo = -t.R.T @ p_kf
    Y = np.append(_OMEGA @ a, 0.0)
    Z = np.append((t.f[0] - kpo @ _OMEGA @ t.SL[:, 1]) * a, a @ a)
    return Y, Z


def finger_curvature_null_space(contact: Contact) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (42), null space of (40): ``Y_koS2 = I_23^T Omega R_ko S_L u2`` and
    ``Z_koS2 = [-(R_ko S_L u2)(^{ko}p_o^T Omega S_L u2) ; ||S_L u2||^2]`` with the object's curvature-centre frame
    at ``p_ko = p + R u1/kappa_o`` parallel to L_o (``R_ko = -R``, docs/conventions.md),
    ``^{ko}p_o = -R_ko^T p_ko``. Needs kappa_o != 0 (at kappa_o = 0 the direction of (40) is v_z and the null
    space span(v_x, v_y))."""
    t = _terms(contact)
    if t.ko == 0:
        raise GraspInputError("object_curvature", 0.0, "(42) needs kappa_o != 0; use null_space_basis")
    Rko = -t.R
    a = Rko @ t.SL[:, 1]
    p_ko = t.p + t.R[:, 0] / t.ko
    kpo = -Rko.T @ p_ko
    return np.append(_OMEGA @ a, 0.0), np.append(-a * float(kpo @ _OMEGA @ t.SL[:, 1]), a @ a)


def stiffness_null_spaces(contact: Contact) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Eqs. (51)-(52), null spaces of (48) and (49), with ``^oR_bf = R Rot(phi)``:

    * (51) ``Y_1 = I_23^T ^oR_bf u2``, ``Z_1 = [-^oR_bf u1 (^{L}p_o^T Rot(phi) u2) ; 1]`` (= X_1 x Y_1)
    * (52) ``Y_2 = -I_23^T ^oR_bf u1``, ``Z_2 = X_2 x Y_2 = [-^oR_bf u2 (p x ^oR_bf u2) ; 1]``.

    The printed Z_2 of (52), ``-[^oR_bf u2 (^{L}p_o^T Rot(phi) u1) ; 1]``, is the negative of X_2 x Y_2 (a sign
    slip that does not change the null space); here Z_2 is the cross product, as defined.
    """
    t = _terms(contact)
    Rbf = t.R @ t.Rphi
    Y1 = np.append(Rbf[:, 1], 0.0)
    Z1 = np.append(-Rbf[:, 0] * float(t.lpo @ t.Rphi[:, 1]), 1.0)
    Y2 = np.append(-Rbf[:, 0], 0.0)
    Z2 = np.append(-Rbf[:, 1] * _cross2(t.p, Rbf[:, 1]), 1.0)
    return (Y1, Z1), (Y2, Z2)


def grasp_friction_difference(contacts: Sequence[Contact]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eqs. (28)-(29): ``H^fd = X_Lf S'22^-1 X_Lf^T`` with ``X_Lf = [X_1, ..., X_n]`` (3 x n) and
    ``S'22 = diag(s'22_k)``, evaluated with f_y = 0. Returns (H^fd, X_Lf, diag of S'22)."""
    terms = [_terms(c.replace(force=(c.force[0], 0.0), mode="rolling")) for c in contacts]
    Xs = np.column_stack([t.X for t in terms]) if terms else np.zeros((3, 0))
    sp = np.array([t.sp for t in terms])
    return Xs @ np.diag(1.0 / sp) @ Xs.T if terms else np.zeros((3, 3)), Xs, sp


# ---------------------------------------------------------------------------------------------- dispatch


def closed_form_sensitivity(contact: Contact, parameter: str, *, mode: str | None = None
                            ) -> tuple[np.ndarray, np.ndarray]:
    """``(dG, dH)`` of one contact parameter from the closed forms above (parameter names of
    :data:`graspopt.sensitivity.PARAMETERS`); mode defaults to the contact's."""
    from .sensitivity import _check_parameter

    mode = contact.mode if mode is None else mode
    _check_parameter(contact, parameter, mode)
    sliding = mode == "sliding"
    zero = np.zeros(3)
    if parameter in ("object_curvature", "finger_curvature"):
        if not sliding:
            return zero, dH_rolling_dcurvature(contact)
        if parameter == "object_curvature":
            return zero, dH_sliding_dobject_curvature(contact)
        return zero, dH_sliding_dfinger_curvature(contact)
    if parameter in ("stiffness_x", "stiffness_y"):
        pair = dH_sliding_dstiffness(contact) if sliding else dH_rolling_dstiffness(contact)
        return zero, pair[parameter == "stiffness_y"]
    if parameter == "stiffness_angle":
        return zero, dH_dstiffness_angle(contact, mode)
    if parameter in ("force_x", "force_y"):
        gx, gy = dG_dforce(contact)
        if parameter == "force_y":
            return gy, dH_rolling_dforce(contact)[1]
        return gx, (dH_sliding_dforce_x(contact) if sliding else dH_rolling_dforce(contact)[0])
    if parameter in ("frame_x", "frame_y", "frame_angle"):
        i = ("frame_x", "frame_y", "frame_angle").index(parameter)
        H = dH_sliding_dframe(contact) if sliding else dH_rolling_dframe(contact)
        return dG_dframe(contact, mode)[i], H[i]
    go, ho, gf, hf = location_derivatives(contact, mode)
    return (go, ho) if parameter == "location_object" else (gf, hf)


def closed_form_margin_sensitivity(contact: Contact, parameter: str) -> float:
    """``ds'22/dp`` (eq. (20)) from (43), (58), (68); 0 for force_y, frame deviations and locations, and
    ``dS_22/dphi = u2^T (Omega S_L - S_L Omega) u2`` for the stiffness angle (derived here)."""
    from .sensitivity import PARAMETERS

    if parameter not in PARAMETERS:
        raise GraspInputError("parameter", parameter, f"unknown contact parameter; expected one of {PARAMETERS}")
    if parameter in ("object_curvature", "finger_curvature"):
        return dsliding_margin_dcurvatures(contact)[parameter == "finger_curvature"]
    if parameter in ("stiffness_x", "stiffness_y"):
        return dsliding_margin_dstiffness(contact)[parameter == "stiffness_y"]
    if parameter == "force_x":
        return dsliding_margin_dforce_x(contact)
    if parameter == "stiffness_angle":
        t = _terms(contact)
        return float((_OMEGA @ t.SL - t.SL @ _OMEGA)[1, 1])
    return 0.0
