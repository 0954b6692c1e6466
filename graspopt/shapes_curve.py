"""Smooth closed curves fitted through points: :class:`FourierCurve` (exact derivatives of a truncated
Fourier series) and :func:`curve_through_points`. Part of :mod:`graspopt.shapes`, which re-exports them and
states the conventions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np

from .shapes_base import _NP, TWO_PI, Shape, ShapeError, _curvature, _normal_angle, _real, point_pairs


@dataclass(frozen=True)
class FourierCurve(Shape):
    """Smooth closed curve through user ``points`` (m): least-squares Fourier series of ``harmonics`` terms.

    ``x(t) = a_0 + sum_k (a_k cos kt + b_k sin kt)`` and likewise ``y`` (``t`` in rad, period 2 pi; analytic,
    so every CasADi derivative exists). The parameters ``t_i`` of the points start as normalized chord
    lengths ``2 pi s_i / L`` of the affinely normalized polygon (unit second moment of area; these are the
    exact angles for an evenly sampled ellipse); when the problem is overdetermined (``4K + 1 < N``) they are
    then refined by parameter correction (orthogonal-distance fit). ``t = 0`` is the parameter of the first
    point (the curve passes close to it); ``t`` is angle-like, not arc length. Clockwise input is reversed
    (keeping the first point); a repeated closing point and consecutive duplicates are dropped. Non-convex
    outlines (concave contacts, curvature < 0) are allowed.

    ``harmonics`` K defaults to ``max(1, min(12, N // 6))`` for N distinct points (at most ``(N - 1) // 2``).
    Validated: >= 5 distinct points; the fitted curve has no cusp, no self-intersection, and winds once
    counter-clockwise. ``fit_rms`` is the RMS distance (m) between the points and the curve at the ``t_i``.
    The normal angle is measured from a smooth reference (``t`` plus a Fourier fit of the normal's deviation
    from ``t``), so it is continuous with no branch cut.
    """

    points: tuple[tuple[float, float], ...]
    harmonics: int | None = None
    kind: ClassVar[str] = "curve"
    MIN_POINTS: ClassVar[int] = 5
    DEFAULT_HARMONICS: ClassVar[int] = 12
    PARAMETER_ITERATIONS: ClassVar[int] = 100
    _coef: np.ndarray = field(init=False, repr=False, compare=False)  # (2, 2K+1): a_0, a_1, b_1, a_2, ...
    _ref: np.ndarray = field(init=False, repr=False, compare=False)  # (2K+1,): normal-angle reference
    fit_rms: float = field(init=False, compare=False)

    def __post_init__(self) -> None:
        pts = _points_array(self.points)
        object.__setattr__(self, "points", tuple((float(x), float(y)) for x, y in pts))
        distinct = _clean_points(pts)
        n = len(distinct)
        if n < self.MIN_POINTS:
            raise ShapeError("points", self.points,
                             f"need at least {self.MIN_POINTS} distinct points, got {n}")
        max_k = (n - 1) // 2
        if self.harmonics is None:
            k = max(1, min(self.DEFAULT_HARMONICS, n // 6))
        else:
            k = _real("harmonics", self.harmonics)
            if k != round(k) or not 1 <= k <= max_k:
                raise ShapeError("harmonics", self.harmonics,
                                 f"must be an integer in 1..{max_k} ((N - 1) // 2 for N = {n} points)")
            k = int(round(k))
        object.__setattr__(self, "harmonics", k)
        if _shoelace(distinct.T) < 0:
            distinct = np.concatenate([distinct[:1], distinct[:0:-1]])
        coef, t_i = _fit_fourier(distinct, k, self.PARAMETER_ITERATIONS)
        object.__setattr__(self, "_coef", coef)
        residual = _fourier_basis(t_i, k) @ coef.T - distinct
        object.__setattr__(self, "fit_rms", float(np.sqrt(np.mean(np.sum(residual**2, axis=1)))))
        object.__setattr__(self, "_ref", np.zeros(2 * k + 1))
        self._check_fitted_curve()

    def _check_fitted_curve(self) -> None:
        m = max(512, 32 * self.harmonics)
        t = np.linspace(0.0, TWO_PI, m, endpoint=False)
        x, y, dx, dy, *_ = self._series(t, _NP)
        speed = np.hypot(dx, dy)
        if speed.min() < 1e-3 * speed.mean():
            raise ShapeError("points", self.points, "the fitted curve has a cusp (zero tangent); "
                                                    "use fewer harmonics or smoother points")
        if _self_intersects(np.stack([x, y], axis=1)):
            raise ShapeError("points", self.points, "the fitted curve is self-intersecting; use fewer "
                                                    "harmonics or points that outline a simple closed curve")
        angle = np.unwrap(np.arctan2(-dx, dy))
        turning = angle[-1] - angle[0] + (angle[1] - angle[0] + angle[-1] - angle[-2]) / 2
        if abs(turning - TWO_PI) > 0.5 or _shoelace(np.stack([x, y])) <= 0:
            raise ShapeError("points", self.points, "the fitted curve does not wind once counter-clockwise")
        # Reference for the normal angle: t + low-order Fourier fit of (unwrapped normal angle - t), which is
        # periodic because the curve turns exactly once. The atan2 deviation from it stays small, far from
        # the +-pi branch cut, so normal_angle is continuous.
        spectrum = np.fft.rfft(angle - t) / m  # t is an even grid: the least-squares fit is the FFT
        ref = np.zeros(2 * self.harmonics + 1)
        ref[0] = spectrum[0].real
        ref[1::2] = 2.0 * spectrum[1:self.harmonics + 1].real
        ref[2::2] = -2.0 * spectrum[1:self.harmonics + 1].imag
        object.__setattr__(self, "_ref", ref)
        deviation = self._series(t, _NP)[6] - angle
        if np.abs(deviation).max() > math.pi / 2:  # never seen for curves that pass the checks above
            raise ShapeError("points", self.points, "the fitted curve's normal turns too abruptly; use fewer "
                                                    "harmonics or smoother points")

    def _series(self, t: Any, F: SimpleNamespace) -> tuple[Any, ...]:
        (ax, ay), ref = self._coef[:, 0], self._ref[0]
        x, y, dx, dy, ddx, ddy, g = ax + 0.0 * t, ay + 0.0 * t, 0.0, 0.0, 0.0, 0.0, ref + t
        for k in range(1, self.harmonics + 1):
            ck, sk = F.cos(k * t), F.sin(k * t)
            (cx, cy), (sx, sy) = self._coef[:, 2 * k - 1], self._coef[:, 2 * k]
            x = x + cx * ck + sx * sk
            y = y + cy * ck + sy * sk
            dx = dx + k * (sx * ck - cx * sk)
            dy = dy + k * (sy * ck - cy * sk)
            ddx = ddx - k * k * (cx * ck + sx * sk)
            ddy = ddy - k * k * (cy * ck + sy * sk)
            g = g + self._ref[2 * k - 1] * ck + self._ref[2 * k] * sk
        return x, y, dx, dy, ddx, ddy, g

    def _evaluate(self, t, F):
        x, y, dx, dy, ddx, ddy, ref = self._series(t, F)
        return x, y, dx, dy, ddx, ddy, _normal_angle(ref, dx, dy, F), _curvature(dx, dy, ddx, ddy, F)

    @property
    def coefficients(self) -> np.ndarray:
        """Fourier coefficients (m), shape (2, 2K+1): rows x, y; columns a_0, a_1, b_1, a_2, b_2, ..."""
        return self._coef.copy()

    @property
    def period(self) -> float:
        return TWO_PI

    @property
    def area(self) -> float:
        """pi sum_k k (a^x_k b^y_k - b^x_k a^y_k) (m^2), exact for the Fourier series."""
        c = self._coef
        return float(math.pi * sum(k * (c[0, 2 * k - 1] * c[1, 2 * k] - c[0, 2 * k] * c[1, 2 * k - 1])
                                   for k in range(1, self.harmonics + 1)))

    def to_dict(self) -> dict[str, Any]:
        return {"shape": self.kind, "points": [list(p) for p in self.points], "harmonics": self.harmonics}


def curve_through_points(points: Sequence[Sequence[float]], n_harmonics: int | None = None) -> FourierCurve:
    """Smooth closed :class:`FourierCurve` through ``points`` ((N, 2) in m) with ``n_harmonics`` terms
    (default ``max(1, min(12, N // 6))``)."""
    return FourierCurve(points=points, harmonics=n_harmonics)


# ----------------------------------------------------------------------------------------------------------
# helpers for the fitted curve


def _points_array(points: Any) -> np.ndarray:
    return point_pairs("points", points)


def _clean_points(pts: np.ndarray) -> np.ndarray:
    """Drop consecutive duplicates (cyclically, so a repeated closing point too)."""
    if len(pts) == 0:
        return pts
    keep = np.any(pts != np.roll(pts, 1, axis=0), axis=1)
    keep[0] = True
    pts = pts[keep]
    while len(pts) > 1 and np.all(pts[-1] == pts[0]):
        pts = pts[:-1]
    return pts


def _whitened(pts: np.ndarray) -> np.ndarray:
    """Points mapped by the inverse square root of the polygon's central second area moment (a circle for an
    ellipse, whatever the sampling); the points unchanged if the polygon is degenerate."""
    x, y = pts.T
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = cross.sum() / 2
    if not area > 0:
        return pts
    cx, cy = ((x + x1) * cross).sum() / (6 * area), ((y + y1) * cross).sum() / (6 * area)
    ixx = ((x * x + x * x1 + x1 * x1) * cross).sum() / (12 * area) - cx * cx
    iyy = ((y * y + y * y1 + y1 * y1) * cross).sum() / (12 * area) - cy * cy
    ixy = ((x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y) * cross).sum() / (24 * area) - cx * cy
    w, v = np.linalg.eigh(np.array([[ixx, ixy], [ixy, iyy]]))
    if not w[0] > 1e-12 * w[1]:
        return pts
    return (pts - [cx, cy]) @ (v @ np.diag(w**-0.5) @ v.T)


def _fit_fourier(pts: np.ndarray, k: int, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares Fourier coefficients (2, 2k+1) and parameters t_i of counter-clockwise points (N, 2).

    Start: chord-length parameters of the affinely normalized points (:func:`_whitened`; exact angles for
    evenly sampled ellipses). Then, if the problem stays overdetermined (4k + 1 < N), parameter correction:
    Levenberg-Marquardt on the t_i (t_0 fixed) of the variable-projection residual (coefficients eliminated by
    least squares, Kaufman's Jacobian), i.e. an orthogonal-distance fit. A step is accepted only if it keeps
    the t_i cyclically ordered and lowers the residual. With too few harmonics an orthogonal-distance fit can
    drift towards cusps, so the result is the last iterate whose parameterization is still regular (min/mean
    speed on a fine grid at least half that of the chord-length fit).
    """
    n = len(pts)
    q = _whitened(pts)
    chords = np.linalg.norm(np.roll(q, -1, axis=0) - q, axis=1)
    t = TWO_PI * np.concatenate([[0.0], np.cumsum(chords)[:-1]]) / chords.sum()
    kk = np.arange(1, k + 1)
    grid = np.linspace(0.0, TWO_PI, 256, endpoint=False)
    grid_c, grid_s = np.cos(np.outer(grid, kk)), np.sin(np.outer(grid, kk))

    def solve(t):
        basis = _fourier_basis(t, k)
        coef = np.linalg.lstsq(basis, pts, rcond=None)[0]
        r = basis @ coef - pts
        return basis, coef, r, float(np.sum(r * r))

    def regularity(coef):
        speed = np.hypot(*((-grid_s * kk) @ coef[1::2] + (grid_c * kk) @ coef[2::2]).T)
        return speed.min() / speed.mean()

    basis, coef, r, cost = solve(t)
    if not 4 * k + 1 < n:
        iterations = 0
    min_regularity = 0.5 * regularity(coef)
    result = (coef, t)
    lam = 1e-3
    for _ in range(iterations):
        if cost <= 1e-28 * n * float(np.sum(pts * pts)):
            break
        # Normal matrix H = D^T P D with D = [diag(x'); diag(y')], P = I - Q Q^T per coordinate, i.e.
        # H = diag(|p'|^2) - U U^T with U = [x' Q, y' Q]; solve (H + lam diag(|p'|^2)) dt = -D^T r (Woodbury).
        q_basis = np.linalg.qr(basis)[0]
        c, s = np.cos(np.outer(t, kk)), np.sin(np.outer(t, kk))
        d = (-s * kk) @ coef[1::2] + (c * kk) @ coef[2::2]  # dp/dt at t_i, (N, 2)
        u = np.hstack([d[1:, :1] * q_basis[1:], d[1:, 1:] * q_basis[1:]])
        sigma = np.sum(d[1:] ** 2, axis=1)
        grad = np.sum(d[1:] * r[1:], axis=1)
        scale = sigma  # damping scaled by |p'(t_i)|^2, so large lam gives a short gradient step
        accepted = False
        while lam < 1e8:
            diag = sigma + lam * scale
            u_scaled = u / diag[:, None]
            inner = np.eye(u.shape[1]) - u.T @ u_scaled

            def woodbury(rhs, diag=diag, u_scaled=u_scaled, inner=inner):
                return rhs / diag + u_scaled @ np.linalg.solve(inner, u_scaled.T @ rhs)

            step = woodbury(-grad)
            for _ in range(2):  # iterative refinement: Woodbury loses digits when H is nearly singular
                step += woodbury(-grad - (diag * step - u @ (u.T @ step)))
            t_new = t.copy()
            t_new[1:] += step
            if np.all(np.diff(np.append(t_new, t_new[0] + TWO_PI)) > 0):
                new = solve(t_new)
                if new[3] < cost:
                    accepted = True
                    break
            lam *= 10.0
        if not accepted:
            break
        improvement = cost - new[3]
        t, (basis, coef, r, cost) = t_new, new
        lam = max(lam / 10.0, 1e-12)
        current = regularity(coef)
        if current >= min_regularity:
            result = (coef, t)
        elif current < 0.2 * min_regularity:  # degenerating: stop
            break
        if improvement <= 1e-10 * cost:
            break
    coef, t = result
    return coef.T, t


def _fourier_basis(t: np.ndarray, k: int) -> np.ndarray:
    cols = [np.ones_like(t)]
    for j in range(1, k + 1):
        cols += [np.cos(j * t), np.sin(j * t)]
    return np.stack(cols, axis=1)


def _shoelace(xy: np.ndarray) -> float:
    """Signed area (m^2) of the closed polygon with vertices xy (2, N); > 0 when counter-clockwise."""
    x, y = xy
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _self_intersects(poly: np.ndarray, chunk: int = 512) -> bool:
    """Whether two non-adjacent edges of the closed polygon poly (M, 2) properly cross."""
    ax, ay = poly[:, 0], poly[:, 1]
    dx, dy = np.roll(ax, -1) - ax, np.roll(ay, -1) - ay
    m = len(poly)
    idx = np.arange(m)
    for lo in range(0, m, chunk):
        sl = slice(lo, lo + chunk)
        rx, ry = ax[None, :] - ax[sl, None], ay[None, :] - ay[sl, None]  # a_j - a_i
        dix, diy = dx[sl, None], dy[sl, None]
        o1 = dix * ry - diy * rx  # side of a_j w.r.t. edge i
        o2 = o1 + dix * dy[None, :] - diy * dx[None, :]  # side of b_j = a_j + d_j
        o3 = dx[None, :] * ry - dy[None, :] * rx  # = -(side of a_i w.r.t. edge j)
        o4 = o3 - (dx[None, :] * diy - dy[None, :] * dix)  # side of b_i, same sign convention
        hit = (o1 * o2 < 0) & (o3 * o4 < 0)
        diff = (idx[None, :] - idx[sl, None]) % m
        if np.any(hit & (diff > 1) & (diff < m - 1)):
            return True
    return False


