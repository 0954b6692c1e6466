"""Energy reference: the grasp's potential energy built directly from frames and contact constraints.

This module is deliberately independent of the closed forms in :mod:`graspopt.mechanics`: it builds the
finger translation from the geometry of Section II (eqs. (1)-(11)) for a *finite* object displacement
``eps = (x, y, zeta)`` and evaluates the spring energy (8). Derivatives come from CasADi's automatic
differentiation of this energy, never from the closed forms.

Geometry of one contact (object frame = base frame at eps = 0):

* Local surfaces are circles of curvature kappa (1/m). A surface point at arc a in its local frame is
  ``c(kappa, a) = rho (cos(kappa a) - 1, sin(kappa a))``, rho = 1/kappa, written regularly as
  ``(-kappa a^2 / 2 sinc^2(kappa a / 2), a sinc(kappa a))`` so that kappa = 0 (flat) is exact.
* The object's local frame ``L_o`` is ``L_f`` turned by pi; its surface point moves with the object:
  ``Rot(zeta) (p + Rot(theta + pi) c(kappa_o, a_o)) + (x, y)``.
* The finger's surface point before the motion is ``p + Rot(theta) c(kappa_f, a_f)``; the finger only
  translates, by the difference ``d`` of the two points (contact points coincide).
* Tangency (normals opposite): ``kappa_f a_f = zeta + kappa_o a_o``, parameterized by the slide s as
  ``a_o = -zeta/K + kappa_f s``, ``a_f = zeta/K + kappa_o s`` (regular at zero curvatures).
  Rolling (``a_o + a_f = 0``) is s = 0; sliding lets s go to a local minimum of U.
* Spring energy (8): ``U = 1/2 (x_f0 + x_f)^T S (x_f0 + x_f)``, ``x_f = Rot(theta + phi)^T d`` (finger frame
  b_f), ``x_f0 = S^-1 Rot(phi)^T f_L`` (9).
* Dead load: ``U_e = -F . (Rot(zeta) q + t - q) - M zeta``.

Units: eps in (m, m, rad), energies in J.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import casadi as ca
import numpy as np

from .model import Contact, Load

__all__ = [
    "contact_energy_expression",
    "contact_energy",
    "load_energy",
    "grasp_energy",
    "energy_derivatives",
    "grasp_energy_derivatives",
]


def _sinc(x):
    """sin(x)/x, exact at 0 (series below 1e-3: truncation error < 1e-21)."""
    small = ca.fabs(x) < 1e-3
    safe = ca.if_else(small, 1.0, x)  # keeps the unused branch finite (SX if_else evaluates both)
    return ca.if_else(small, 1 - x**2 / 6 + x**4 / 120 - x**6 / 5040, ca.sin(safe) / safe)


def _surface_point(kappa, a):
    """Point of the local circle of curvature kappa at arc a, in its local frame (eq. (3))."""
    h = _sinc(kappa * a / 2)
    return ca.vertcat(-kappa * a**2 / 2 * h**2, a * _sinc(kappa * a))


def _rot(angle):
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))


def contact_energy_expression(eps, s, params):
    """U_k(eps, s) (J) of one finger as a CasADi expression.

    Args:
        eps: object displacement (x, y, zeta), a 3-vector (m, m, rad).
        s: slide parameter (m); 0 is the rolling contact.
        params: (px, py, theta, kappa_o, kappa_f, sx, sy, phi, fx, fy) as in :class:`Contact`.
    """
    px, py, theta, kappa_o, kappa_f, sx, sy, phi, fx, fy = (params[i] for i in range(10))
    x, y, zeta = eps[0], eps[1], eps[2]
    K = kappa_o + kappa_f
    a_o = -zeta / K + kappa_f * s
    a_f = zeta / K + kappa_o * s
    p = ca.vertcat(px, py)
    object_point = _rot(zeta) @ (p + _rot(theta + ca.pi) @ _surface_point(kappa_o, a_o)) + ca.vertcat(x, y)
    finger_point = p + _rot(theta) @ _surface_point(kappa_f, a_f)
    d = object_point - finger_point
    x_f = _rot(theta + phi).T @ d
    f_b = _rot(phi).T @ ca.vertcat(fx, fy)
    x_f0 = ca.vertcat(f_b[0] / sx, f_b[1] / sy)
    e = x_f0 + x_f
    return 0.5 * (sx * e[0] ** 2 + sy * e[1] ** 2)


@lru_cache(maxsize=1)
def _energy_functions():
    eps = ca.SX.sym("eps", 3)
    s = ca.SX.sym("s")
    params = ca.SX.sym("params", 10)
    U = contact_energy_expression(eps, s, params)
    z = ca.vertcat(eps, s)
    grad, hess = ca.gradient(U, z), ca.hessian(U, z)[0]
    energy = ca.Function("U", [eps, s, params], [U], ["eps", "s", "params"], ["U"])
    derivs = ca.Function("dU", [eps, s, params], [U, grad, hess], ["eps", "s", "params"],
                         ["U", "grad", "hess"])
    return energy, derivs


def _params(contact: Contact) -> list[float]:
    return [*contact.position, contact.angle, contact.object_curvature, contact.finger_curvature,
            *contact.stiffness, contact.stiffness_angle, *contact.force]


def _minimize_slide(derivs, eps, params, s0=0.0, tol=1e-15, max_iter=60):
    """Local minimum of U over the slide s by damped Newton from s0 (sliding contact, eq. (18))."""
    s = s0
    for _ in range(max_iter):
        _, g, h = derivs(eps, s, params)
        g, h = float(g[3]), float(h[3, 3])
        if h <= 0:
            raise ArithmeticError("sliding contact lost its local energy minimum (d2U/ds2 <= 0, eq. (20))")
        step = g / h
        s -= step
        if abs(step) <= tol * max(1.0, abs(s)):
            break
    return s


def contact_energy(contact: Contact, eps) -> float:
    """U_k (J) of one contact at a finite object displacement eps = (x, y, zeta) (m, m, rad).

    Rolling contacts keep s = 0; sliding contacts slide to the local minimum of U reached from s = 0.
    """
    energy, derivs = _energy_functions()
    eps = np.asarray(eps, dtype=float).reshape(3)
    params = _params(contact)
    s = 0.0 if contact.mode == "rolling" else _minimize_slide(derivs, eps, params)
    return float(energy(eps, s, params))


def load_energy(load: Load | None, eps) -> float:
    """U_e (J) of the dead load: ``-F . (Rot(zeta) q + t - q) - M zeta``."""
    if load is None:
        return 0.0
    x, y, zeta = np.asarray(eps, dtype=float).reshape(3)
    F, q = np.asarray(load.force), np.asarray(load.point)
    c, s = np.cos(zeta), np.sin(zeta)
    moved = np.array([c * q[0] - s * q[1] + x, s * q[0] + c * q[1] + y])
    return float(-F @ (moved - q) - load.moment * zeta)


def grasp_energy(contacts: Sequence[Contact], eps, load: Load | None = None) -> float:
    """Total potential energy U(eps) = U_e + sum U_k (eq. (11)), in J."""
    return load_energy(load, eps) + sum(contact_energy(c, eps) for c in contacts)


def energy_derivatives(contact: Contact) -> tuple[np.ndarray, np.ndarray, float]:
    """Gradient and Hessian of the energy reference at eps = 0, by CasADi AD of the energy.

    Rolling: derivatives of U(eps, 0). Sliding: U^fs(eps) = min_s U(eps, s); at eps = 0 the minimum is s = 0
    (f_y = 0), so by the envelope and implicit-function theorems G = U_eps and
    H = U_ee - U_es U_ss^-1 U_se.

    Returns:
        ``(G, H, U_ss)``: G (3,), H (3, 3), and d2U/ds2 at the contact (N/m, for the check of eq. (20):
        ``U_ss = K^2 s'22``). A sliding contact with U_ss = 0 has no finite H (eq. (22)): its entries are then
        inf or nan, as the closed form's, without a warning.
    """
    _, derivs = _energy_functions()
    _, grad, hess = derivs(np.zeros(3), 0.0, _params(contact))
    grad, hess = np.array(grad).ravel(), np.array(hess)
    G, Uee, Ues, Uss = grad[:3], hess[:3, :3], hess[:3, 3], hess[3, 3]
    if contact.mode == "rolling":
        return G, Uee, float(Uss)
    with np.errstate(divide="ignore", invalid="ignore"):  # U_ss = 0: H^fs undefined (eq. (22)), inf/nan entries
        return G, Uee - np.outer(Ues, Ues) / Uss, float(Uss)


@lru_cache(maxsize=1)
def _load_derivatives_function():
    """Gradient and Hessian of U_e(eps; F, q, M) at eps, built once."""
    eps = ca.SX.sym("eps", 3)
    F, q, M = ca.SX.sym("F", 2), ca.SX.sym("q", 2), ca.SX.sym("M")
    Ue = -ca.dot(F, _rot(eps[2]) @ q + eps[:2] - q) - M * eps[2]
    return ca.Function("dUe", [eps, F, q, M], [ca.gradient(Ue, eps), ca.hessian(Ue, eps)[0]])


def grasp_energy_derivatives(contacts: Sequence[Contact], load: Load | None = None):
    """G and H of the whole grasp from the energy reference (AD), load included by AD of U_e too."""
    G = np.zeros(3)
    H = np.zeros((3, 3))
    if load is not None:
        g, h = _load_derivatives_function()(np.zeros(3), load.force, load.point, load.moment)
        G += np.array(g).ravel()
        H += np.array(h)
    for contact in contacts:
        Gk, Hk, _ = energy_derivatives(contact)
        G += Gk
        H += Hk
    return G, H
