"""Parameter sensitivities of G, H, s'22 and of the stiffness eigenvalues (paper Section III).

Every derivative here is CasADi automatic differentiation of the *same* closed-form mechanics code that
evaluates G and H (:func:`graspopt.mechanics.contact_terms` on SX symbols), composed with an exact
description of how each parameter moves the contact (:func:`deviated_frame_terms`). The closed forms printed in
the paper live in :mod:`graspopt.closed_forms` and are tested against these results; the independent check of
both is finite differences of the energy reference (:func:`graspopt.energy.energy_derivatives`).

Parameters of one finger (names exactly as below; the parameter's unit in brackets):

* ``object_curvature``: kappa_o [1/m]; ``finger_curvature``: kappa_f [1/m]
* ``stiffness_x``, ``stiffness_y``: s_x, s_y [N/m], spring stiffnesses along the axes of the finger frame b_f
* ``stiffness_angle``: phi [rad], ``^{Lf}R_{bf} = Rot(phi)``
* ``force_x``, ``force_y``: f_x, f_y [N], the contact force in L_f (f_x < 0 pushes, eq. (16)); ``force_y`` only
  for rolling fingers (a sliding finger has f_y = 0, eq. (19))
* ``frame_x``, ``frame_y`` [m], ``frame_angle`` [rad]: the deviation (x_Lo, y_Lo, zeta_Lo) of the object's local
  contact frame L_o, eqs. (69)-(70), in L_o's own axes (x_Lo along the object's outward normal, y_Lo along its
  tangent)
* ``location_object``: a_o [m], arc length along the object's local circle (eqs. (3), (80))
* ``location_finger``: a_f [m], arc length along the fingertip's local circle (eq. (81); sign: see below)

What is held fixed (docs/conventions.md): the contact force is held fixed in L_f (``f_L``), so the spring preload x_f0
changes with the stiffness. For the frame deviations and the locations, phi, f_L and S are held: the finger's
stiffness frame and its force turn with the deviated contact frame. The curvatures stay those of the local
circles (the paper's local model), also when the contact moves along them.

Frame deviation (69)-(70): ``^oA_{Lf}' = ^oA_{Lo} A_trans(x_Lo, y_Lo) A_rot(zeta_Lo) ^{Lo}A_{Lf}`` with
``^{Lo}A_{Lf} = A_rot(pi)``: the contact point moves by ``Rot(theta + pi) (x_Lo, y_Lo) = -R (x_Lo, y_Lo)`` in the
object frame (R = Rot(theta), the orientation of L_f), both frames turn by zeta_Lo about the (moved) contact
point. So frame_x > 0 moves the contact point outward along the object's normal, frame_y > 0 moves it along
L_o's y axis (counter-clockwise around a convex object), frame_angle > 0 turns both contact frames
counter-clockwise.

Location along the object (80): ``^oA_{Lo}' = ^oA_{Lo} ^{Lo}A_{Co}(a_o)`` (eq. (3)): the contact point moves along
the object's local circle by arc a_o in the direction of L_o's y axis (counter-clockwise around a convex
object) and the frames turn by kappa_o a_o. At a_o = 0: ``d/da_o = d/dy_Lo + kappa_o d/dzeta_Lo``, as (80).

Location along the finger (81), SIGN CONVENTION: a_f is measured *forward* along the fingertip surface,
``^oA_{Lf}' = ^oA_{Lf} ^{Lf}A_{Cf}(a_f)``: the contact point moves along the tip's local circle in the direction
of L_f's y axis (counter-clockwise around the fingertip) and the frames turn by kappa_f a_f. Then
``d/da_f = -d/dy_Lo + kappa_f d/dzeta_Lo``, the NEGATIVE of the printed (81) (docs/conventions.md). The printed form is
the derivative with respect to a shift that enters inverted, as ``A_Cf^-1`` does in (5); negate
``location_finger`` results to obtain it.

Sliding fingers: every derivative of a sliding finger is that of H^fs (eq. (22), corrected), with f_y = 0
held; ``force_y`` is not a parameter of a sliding finger.

Eigenvalue sensitivities refer to the scaled stiffness ``D H D``, ``D = diag(1, 1, 1/L_c)`` (N/m):
``d lambda_i / dp = v_i^T D (dH/dp) D v_i`` for simple eigenvalues. Eigenvalues whose relative gap to a
neighbour is below ``repeated_tolerance`` (default 1e-6) are flagged as repeated: they are not differentiable,
their entry is NaN, and for the minimum eigenvalue's cluster the one-sided derivatives (eigenvalues of the
cluster-projected derivative ``V_c^T D dH D V_c``) are reported instead.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from .conventions import default_characteristic_length, scaling_matrix
from .eigen import symmetric_eigen
from .keypaths import format_path
from .mechanics import contact_terms, is_symbolic, load_terms, sliding_margin_terms, to_casadi
from .model import Contact, GraspInputError, Load

#: the older spelling of a finger's row label, ``finger[k].`` (read by :meth:`GraspSensitivity.index`)
_OLD_FINGER_LABEL = re.compile(r"^finger\[(\d+)\]\.")

__all__ = [
    "PARAMETERS",
    "LOAD_PARAMETERS",
    "PARAMETER_UNITS",
    "REPEATED_TOLERANCE",
    "deviated_frame_terms",
    "deviated_contact",
    "perturbed_contact",
    "contact_parameters",
    "contact_sensitivity",
    "contact_sensitivities",
    "ContactSensitivity",
    "grasp_sensitivities",
    "GraspSensitivity",
]

#: Parameter names of one finger, in the order of the AD parameter vector.
PARAMETERS = (
    "object_curvature",
    "finger_curvature",
    "stiffness_x",
    "stiffness_y",
    "stiffness_angle",
    "force_x",
    "force_y",
    "frame_x",
    "frame_y",
    "frame_angle",
    "location_object",
    "location_finger",
)

#: Parameters of the external load (:class:`graspopt.model.Load`).
LOAD_PARAMETERS = ("load_force_x", "load_force_y", "load_point_x", "load_point_y", "load_moment")

#: Unit of each parameter.
PARAMETER_UNITS = {
    "object_curvature": "1/m",
    "finger_curvature": "1/m",
    "stiffness_x": "N/m",
    "stiffness_y": "N/m",
    "stiffness_angle": "rad",
    "force_x": "N",
    "force_y": "N",
    "frame_x": "m",
    "frame_y": "m",
    "frame_angle": "rad",
    "location_object": "m",
    "location_finger": "m",
    "load_force_x": "N",
    "load_force_y": "N",
    "load_point_x": "m",
    "load_point_y": "m",
    "load_moment": "N m",
}

#: Relative eigenvalue gap below which eigenvalues count as repeated (not differentiated).
REPEATED_TOLERANCE = 1e-6

_SLIDING_PARAMETERS = tuple(p for p in PARAMETERS if p != "force_y")


def _sinc(x):
    """sin(x)/x, exact at 0; floats, numpy arrays or CasADi symbols."""
    if is_symbolic(x):
        small = ca.fabs(x) < 1e-3
        safe = ca.if_else(small, 1.0, x)
        return ca.if_else(small, 1 - x**2 / 6 + x**4 / 120 - x**6 / 5040, ca.sin(safe) / safe)
    return np.sinc(np.asarray(x) / np.pi) if isinstance(x, np.ndarray) else float(np.sinc(x / np.pi))


def _trig(*values):
    return (ca.sin, ca.cos) if is_symbolic(*values) else (np.sin, np.cos)


def _circle_point(kappa, a):
    """Point of the local circle of curvature kappa at arc a in its local frame (eq. (3)):
    ``rho (cos(kappa a) - 1, sin(kappa a))``, written regularly (kappa = 0 is the straight line (0, a))."""
    h = _sinc(kappa * a / 2)
    return -kappa * a * a / 2 * h * h, a * _sinc(kappa * a)


def deviated_frame_terms(px, py, theta, kappa_o, kappa_f, x=0.0, y=0.0, zeta=0.0, a_o=0.0, a_f=0.0):
    """Contact frame L_f after a frame deviation and location shifts, exactly (not linearized).

    ``^oA_{Lf}' = ^oA_{Lo} T_o A_rot(pi) ^{Lf}A_{Cf}(a_f)`` with ``T_o = A_trans(x, y) A_rot(zeta) ^{Lo}A_{Co}(a_o)``
    (eqs. (69)-(70), (3)): first the deviation (x, y, zeta) of L_o in L_o's own axes, then the shift a_o along the
    object's local circle, then the shift a_f forward along the fingertip's local circle. Scalar arithmetic:
    floats, numpy arrays or CasADi symbols.

    Args:
        px, py, theta: the undeviated L_f (m, m, rad) in the object frame.
        kappa_o, kappa_f: local curvatures (1/m) of the circles along which a_o and a_f are measured.
        x, y (m), zeta (rad): deviation of L_o in L_o's axes. a_o, a_f: arc lengths (m).

    Returns:
        ``(px', py', theta')`` of the deviated L_f (L_o' is it turned by pi).
    """
    sin, cos = _trig(px, py, theta, kappa_o, kappa_f, x, y, zeta, a_o, a_f)
    co_x, co_y = _circle_point(kappa_o, a_o)
    cz, sz = cos(zeta), sin(zeta)
    # T_o: translation t_o = (x, y) + Rot(zeta) c_o, rotation r = zeta + kappa_o a_o
    to_x = x + cz * co_x - sz * co_y
    to_y = y + sz * co_x + cz * co_y
    r = zeta + kappa_o * a_o
    cf_x, cf_y = _circle_point(kappa_f, a_f)
    cr, sr = cos(r), sin(r)
    # conjugation by A_rot(pi) negates the translation; then compose with A_Cf(a_f); all in L_f axes
    e_x = -to_x + cr * cf_x - sr * cf_y
    e_y = -to_y + sr * cf_x + cr * cf_y
    c, s = cos(theta), sin(theta)
    return px + c * e_x - s * e_y, py + s * e_x + c * e_y, theta + r + kappa_f * a_f


def deviated_contact(contact: Contact, *, frame_x: float = 0.0, frame_y: float = 0.0, frame_angle: float = 0.0,
                     location_object: float = 0.0, location_finger: float = 0.0) -> Contact:
    """The contact with its frames deviated exactly as in :func:`deviated_frame_terms` (phi, f_L, S held)."""
    px, py, theta = deviated_frame_terms(*contact.position, contact.angle, contact.object_curvature,
                                         contact.finger_curvature, frame_x, frame_y, frame_angle,
                                         location_object, location_finger)
    return contact.replace(position=(float(px), float(py)), angle=float(theta))


_FIELD_OF = {
    "object_curvature": "object_curvature",
    "finger_curvature": "finger_curvature",
    "stiffness_angle": "stiffness_angle",
}


def perturbed_contact(contact: Contact, parameter: str, delta: float) -> Contact:
    """The contact with one parameter changed by ``delta`` (in the parameter's unit), exactly.

    Curvatures, stiffnesses, stiffness angle and force components are changed directly (the force is held in
    L_f); frame deviations and locations move the frames by :func:`deviated_contact`. Raises
    :class:`GraspInputError` when the perturbed contact is invalid (e.g. K <= 0 or f_x >= 0).
    """
    _check_parameter(contact, parameter)
    delta = float(delta)
    if parameter in _FIELD_OF:
        name = _FIELD_OF[parameter]
        return contact.replace(**{name: getattr(contact, name) + delta})
    if parameter in ("stiffness_x", "stiffness_y"):
        s = list(contact.stiffness)
        s[parameter == "stiffness_y"] += delta
        return contact.replace(stiffness=tuple(s))
    if parameter in ("force_x", "force_y"):
        f = list(contact.force)
        f[parameter == "force_y"] += delta
        return contact.replace(force=tuple(f))
    return deviated_contact(contact, **{parameter: delta})


def contact_parameters(contact: Contact, mode: str | None = None) -> tuple[str, ...]:
    """The parameter names that apply to a contact in ``mode`` (default its own): all of :data:`PARAMETERS`,
    without ``force_y`` for a sliding contact."""
    mode = contact.mode if mode is None else mode
    return _SLIDING_PARAMETERS if mode == "sliding" else PARAMETERS


def _check_parameter(contact: Contact, parameter: str, mode: str | None = None) -> None:
    if parameter not in PARAMETERS:
        raise GraspInputError("parameter", parameter, f"unknown contact parameter; expected one of {PARAMETERS}")
    if parameter == "force_y" and (contact.mode if mode is None else mode) == "sliding":
        raise GraspInputError("parameter", parameter,
                              "a sliding (frictionless) finger has f_y = 0 (eq. (19)); force_y is not a parameter")


@lru_cache(maxsize=2)
def _contact_function(sliding: bool) -> ca.Function:
    """CasADi Function (frame (3), q (12)) -> (values (13), jacobian (13 x 12)); values = (G, vec(H), s'22)."""
    frame = ca.SX.sym("frame", 3)
    q = ca.SX.sym("q", len(PARAMETERS))
    ko, kf, sx, sy, phi, fx, fy, x, y, zeta, a_o, a_f = (q[i] for i in range(len(PARAMETERS)))
    px, py, theta = deviated_frame_terms(frame[0], frame[1], frame[2], ko, kf, x, y, zeta, a_o, a_f)
    G, H = to_casadi(*contact_terms(px, py, theta, ko, kf, sx, sy, phi, fx, fy, sliding=sliding))
    values = ca.vertcat(G, ca.reshape(H, 9, 1), sliding_margin_terms(ko, kf, sx, sy, phi, fx))
    return ca.Function("contact_sensitivity", [frame, q], [values, ca.jacobian(values, q)], ["frame", "q"],
                       ["values", "jacobian"])


@lru_cache(maxsize=1)
def _load_function() -> ca.Function:
    q = ca.SX.sym("load", len(LOAD_PARAMETERS))
    G, H = to_casadi(*load_terms(*(q[i] for i in range(len(LOAD_PARAMETERS)))))
    values = ca.vertcat(G, ca.reshape(H, 9, 1))
    return ca.Function("load_sensitivity", [q], [values, ca.jacobian(values, q)], ["load"],
                       ["values", "jacobian"])


def _nominal_q(contact: Contact) -> list[float]:
    return [contact.object_curvature, contact.finger_curvature, *contact.stiffness, contact.stiffness_angle,
            *contact.force, 0.0, 0.0, 0.0, 0.0, 0.0]


@dataclass(frozen=True)
class ContactSensitivity:
    """Derivatives of one contact's G_k, H_k and s'22 with respect to its parameters (AD, see module doc).

    Attributes:
        contact: the contact (with ``mode`` the mode differentiated).
        parameters: parameter names, rows of the arrays below.
        values: nominal parameter values (deviations and locations: 0).
        G: G_k (3,) (N, N, N m). H: H_k (3, 3) (N/m, N, N m/rad). sliding_margin: s'22 (N/m), eq. (20).
        dG: (P, 3) dG_k/dp. dH: (P, 3, 3) dH_k/dp. d_sliding_margin: (P,) ds'22/dp (in the units of G, H, s'22
            per unit of the parameter).
    """

    contact: Contact
    parameters: tuple[str, ...]
    values: np.ndarray
    G: np.ndarray
    H: np.ndarray
    sliding_margin: float
    dG: np.ndarray
    dH: np.ndarray
    d_sliding_margin: np.ndarray

    def get(self, parameter: str) -> tuple[np.ndarray, np.ndarray]:
        """(dG (3,), dH (3, 3)) of one parameter."""
        _check_parameter(self.contact, parameter)
        i = self.parameters.index(parameter)
        return self.dG[i].copy(), self.dH[i].copy()


def contact_sensitivities(contact: Contact, *, mode: str | None = None) -> ContactSensitivity:
    """All parameter derivatives of G_k, H_k and s'22 of one contact, by AD of the closed forms.

    Args:
        contact: the contact.
        mode: "rolling" or "sliding" to differentiate H^fr or H^fs (default: the contact's mode); sliding
            requires f_y = 0.
    """
    if not isinstance(contact, Contact):
        raise GraspInputError("contact", contact, "expected a graspopt.Contact")
    if mode is not None and mode != contact.mode:
        contact = contact.replace(mode=mode)
    sliding = contact.mode == "sliding"
    values, jac = _contact_function(sliding)([*contact.position, contact.angle], _nominal_q(contact))
    values, jac = np.array(values).ravel(), np.array(jac)
    params = contact_parameters(contact)
    rows = [PARAMETERS.index(p) for p in params]
    jac = jac[:, rows]
    # CasADi reshape is column-major; H is symmetric, so vec order does not matter, but keep it exact
    dH = jac[3:12].T.reshape(len(rows), 3, 3).transpose(0, 2, 1)
    return ContactSensitivity(
        contact=contact,
        parameters=params,
        values=np.array([_nominal_q(contact)[i] for i in rows]),
        G=values[:3].copy(),
        H=values[3:12].reshape(3, 3).T.copy(),
        sliding_margin=float(values[12]),
        dG=jac[:3].T.copy(),
        dH=dH.copy(),
        d_sliding_margin=jac[12].copy(),
    )


def contact_sensitivity(contact: Contact, parameter: str, *, mode: str | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """``(dG_k/dp (3,), dH_k/dp (3, 3))`` of one contact parameter, by CasADi AD of the closed forms.

    Args:
        contact: the contact; its mode selects H^fr (15)/(17) or H^fs (21)/(22 corrected).
        parameter: one of :data:`PARAMETERS` (see the module docstring for definitions, what is held fixed and
            sign conventions; ``location_finger`` is measured forward along the fingertip, the negative of the
            printed (81)).
        mode: override the contact's mode.

    Returns:
        numpy arrays (3,) and (3, 3), in the units of G (N, N, N m) and H (N/m, N, N m/rad) per unit of the
        parameter.
    """
    if not isinstance(contact, Contact):
        raise GraspInputError("contact", contact, "expected a graspopt.Contact")
    _check_parameter(contact, parameter, mode)
    return contact_sensitivities(contact, mode=mode).get(parameter)


def _eigen_clusters(eigenvalues: np.ndarray, tolerance: float) -> list[list[int]]:
    scale = max(float(np.max(np.abs(eigenvalues))), 1e-300)
    clusters = [[0]]
    for i in range(1, len(eigenvalues)):
        if abs(eigenvalues[i] - eigenvalues[i - 1]) <= tolerance * scale:
            clusters[-1].append(i)
        else:
            clusters.append([i])
    return clusters


@dataclass(frozen=True)
class GraspSensitivity:
    """Sensitivities of a grasp's G, H, each finger's s'22 and the eigenvalues of ``D H D``.

    Rows are the parameters: every applicable parameter of every finger (label ``fingers[k].<name>``, 0-based, the
    key-path spelling of the problem files, :func:`graspopt.keypaths.format_path`), then the
    load's (``load.<name>``, names of :data:`LOAD_PARAMETERS` without the ``load_`` prefix).

    Attributes:
        labels: row labels. fingers: finger index per row (-1 for the load). names: parameter name per row.
        values: nominal values. units: unit of each parameter.
        G (3,), H (3, 3): the grasp totals (eq. (12)), load included.
        characteristic_length: L_c (m) of D = diag(1, 1, 1/L_c).
        eigenvalues: (3,) of D H D ascending (N/m). eigenvectors: (3, 3), columns, unit vectors of D H D in the
            coordinates (x, y, L_c zeta) (m); the displacement is ``D v``.
        repeated: (3,) True where the eigenvalue belongs to a cluster with relative gap < repeated_tolerance.
        dG: (P, 3), dH: (P, 3, 3): derivatives of the totals.
        d_sliding_margin: (P,) derivative of the row's own finger's s'22 (N/m per unit; NaN for the load).
        d_eigenvalues: (P, 3) ``v_i^T D dH D v_i`` (N/m per unit); NaN for repeated eigenvalues.
        d_min_eigenvalue_up / d_min_eigenvalue_down: (P,) one-sided derivatives of lambda_min: increasing the
            parameter by h changes lambda_min by ``h * up``, decreasing it by h by ``-h * down`` (first order).
            Equal to d_eigenvalues[:, 0] when lambda_min is simple.
        min_eigenvalue_gain: (P,) ``max(|up|, |down|)`` = spectral norm of the cluster-projected derivative:
            the first-order change of lambda_min per unit of the parameter, used by the error budget.
        repeated_tolerance: the relative gap used.
    """

    labels: tuple[str, ...]
    fingers: tuple[int, ...]
    names: tuple[str, ...]
    values: np.ndarray
    units: tuple[str, ...]
    G: np.ndarray
    H: np.ndarray
    characteristic_length: float
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    repeated: np.ndarray
    dG: np.ndarray
    dH: np.ndarray
    d_sliding_margin: np.ndarray
    d_eigenvalues: np.ndarray
    d_min_eigenvalue_up: np.ndarray
    d_min_eigenvalue_down: np.ndarray
    min_eigenvalue_gain: np.ndarray
    repeated_tolerance: float = REPEATED_TOLERANCE
    modes: tuple[str, ...] = field(default=())

    @property
    def min_eigenvalue_repeated(self) -> bool:
        """lambda_min is a repeated eigenvalue (its derivative is one-sided)."""
        return bool(self.repeated[0])

    def index(self, label: str) -> int:
        """The row of ``label`` (``fingers[k].<name>``; the older ``finger[k].<name>`` is read as the same row)."""
        try:
            return self.labels.index(_OLD_FINGER_LABEL.sub(r"fingers[\1].", label) if isinstance(label, str)
                                     else label)
        except ValueError:
            raise GraspInputError("label", label, "no such sensitivity row") from None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values: one row per parameter with its derivatives."""
        rows = []
        for i, label in enumerate(self.labels):
            rows.append({
                "label": label,
                "finger": self.fingers[i] if self.fingers[i] >= 0 else None,
                "parameter": self.names[i],
                "value": _num(self.values[i]),
                "unit": self.units[i],
                "dG": _num(self.dG[i]),
                "dH": _num(self.dH[i]),
                "d_sliding_margin": _num(self.d_sliding_margin[i]),
                "d_eigenvalues": _num(self.d_eigenvalues[i]),
                "d_min_eigenvalue_up": _num(self.d_min_eigenvalue_up[i]),
                "d_min_eigenvalue_down": _num(self.d_min_eigenvalue_down[i]),
            })
        return {
            "characteristic_length_m": self.characteristic_length,
            "eigenvalues_N_per_m": _num(self.eigenvalues),
            "eigenvectors": _num(self.eigenvectors),
            "repeated": [bool(r) for r in self.repeated],
            "repeated_tolerance": self.repeated_tolerance,
            "rows": rows,
        }


def _num(value):
    """numpy -> JSON-able (lists of float; NaN/inf -> None)."""
    arr = np.asarray(value, dtype=float)
    if arr.shape == ():
        v = float(arr)
        return v if math.isfinite(v) else None
    return [_num(v) for v in arr]


def grasp_sensitivities(contacts: Sequence[Contact], load: Load | None = None, *,
                        characteristic_length: float | None = None,
                        repeated_tolerance: float = REPEATED_TOLERANCE) -> GraspSensitivity:
    """Sensitivities of the grasp to every parameter of every finger and of the load (AD).

    Args:
        contacts: the fingers' contacts (each differentiated in its own mode).
        load: the external load, or None.
        characteristic_length: L_c (m); default the RMS contact distance from the origin.
        repeated_tolerance: relative eigenvalue gap below which eigenvalues are treated as repeated.
    """
    contacts = list(contacts)
    for i, c in enumerate(contacts):
        if not isinstance(c, Contact):
            raise GraspInputError(f"contacts[{i}]", c, "expected a graspopt.Contact")
    if load is not None and not isinstance(load, Load):
        raise GraspInputError("load", load, "expected a graspopt.Load or None")
    L = default_characteristic_length(characteristic_length, None, [c.position for c in contacts])
    if not (math.isfinite(L) and L > 0):
        raise GraspInputError("characteristic_length", characteristic_length, "must be > 0 (m)")
    load = Load() if load is None else load

    labels, fingers, names, values, units = [], [], [], [], []
    dG, dH, dm = [], [], []
    G, H = np.zeros(3), np.zeros((3, 3))
    for k, c in enumerate(contacts):
        sens = contact_sensitivities(c)
        G += sens.G
        H += sens.H
        for i, name in enumerate(sens.parameters):
            labels.append(format_path("fingers", k, name))
            fingers.append(k)
            names.append(name)
            values.append(sens.values[i])
            units.append(PARAMETER_UNITS[name])
            dG.append(sens.dG[i])
            dH.append(sens.dH[i])
            dm.append(sens.d_sliding_margin[i])
    load_q = [*load.force, *load.point, load.moment]
    lv, lj = (np.array(v) for v in _load_function()(load_q))
    G += lv.ravel()[:3]
    H += lv.ravel()[3:12].reshape(3, 3).T
    for i, name in enumerate(LOAD_PARAMETERS):
        labels.append("load." + name.removeprefix("load_"))
        fingers.append(-1)
        names.append(name)
        values.append(load_q[i])
        units.append(PARAMETER_UNITS[name])
        dG.append(lj[:3, i])
        dH.append(lj[3:12, i].reshape(3, 3).T)
        dm.append(np.nan)
    dG, dH = np.array(dG).reshape(-1, 3), np.array(dH).reshape(-1, 3, 3)

    D = scaling_matrix(L)
    w, V = symmetric_eigen(D @ H @ D)
    clusters = _eigen_clusters(w, repeated_tolerance)
    repeated = np.zeros(3, dtype=bool)
    for cl in clusters:
        if len(cl) > 1:
            repeated[cl] = True
    dHs = D @ dH @ D  # (P, 3, 3)
    d_eig = np.einsum("ji,pjk,ki->pi", V, dHs, V)
    d_eig[:, repeated] = np.nan
    first = clusters[0]
    Vc = V[:, first]
    projected = np.einsum("ji,pjk,kl->pil", Vc, dHs, Vc)
    cluster_eigs = np.linalg.eigvalsh(0.5 * (projected + projected.transpose(0, 2, 1)))
    up, down = cluster_eigs[:, 0], cluster_eigs[:, -1]
    gain = np.maximum(np.abs(up), np.abs(down))
    return GraspSensitivity(
        labels=tuple(labels), fingers=tuple(fingers), names=tuple(names), values=np.array(values, dtype=float),
        units=tuple(units), G=G, H=H, characteristic_length=L, eigenvalues=w, eigenvectors=V,
        repeated=repeated, dG=dG, dH=dH, d_sliding_margin=np.array(dm, dtype=float), d_eigenvalues=d_eig,
        d_min_eigenvalue_up=up, d_min_eigenvalue_down=down, min_eigenvalue_gain=gain,
        repeated_tolerance=repeated_tolerance, modes=tuple(c.mode for c in contacts),
    )
