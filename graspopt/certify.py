"""Global certificate at fixed contact locations: the max-min-eigenvalue problem as an SDP (cvxpy + Clarabel).

For fixed contact locations and stiffness angles phi_k, everything in the grasp stiffness is affine in the
stiffnesses s_k = (s_x, s_y) and forces f_k = (f_x, f_y) (paper eqs. (15), (17), (20), (25)):

* ``W S_L W^T = s_x a a^T + s_y b b^T`` with ``a = W Rot(phi) u1``, ``b = W Rot(phi) u2``;
* the geometric term ``(f_x (^{L}p_o . u1 - 1/K) + f_y ^{L}p_o . u2) v_z v_z^T`` of (17);
* for sliding fingers ``X = W S_L u2 - (kappa_f f_x / K) v_z`` (25) and ``s'22 = u2^T S_L u2 +
  (kappa_o kappa_f / K) f_x`` (20) are affine too, and ``H^fs = H^fr - X X^T / s'22`` (22, corrected).

So with ``D = diag(1, 1, 1/L_c)``, ``D H D >= t I`` is, by the Schur complement (cf. (28)), the linear matrix
inequality::

    [ D (H_e + sum_k H^fr_k) D - t I    D X_1  ...  D X_m ]
    [ (D X_1)^T                         s'22,1            ]  >=  0
    [ ...                                        ...      ]
    [ (D X_m)^T                                  s'22,m   ]

(sliding fingers 1..m; ``H^fr`` at f_y = 0 for them), and maximizing t subject to it, to the (linear)
equilibrium G = 0, the bounds, friction cones, sliding margins and budgets is a convex SDP whose optimum is
global. :func:`certify` solves it and compares with an NLP result; :func:`global_search` grids contact
locations with the SDP and refines the best grid points with the NLP.

Force bounds are relaxed by ``force_relaxation`` (default 1e-8 N): with three sliding fingers, fixing the
locations fixes the normal forces by equilibrium, and a point where the NLP sits on a force bound would
otherwise read as infeasible (docs/optimizer.md). A prototype used 1e-6 N; measured on random problems, 1e-6 N
lifts t* by up to 5e-6 relative where |t*| is small (the relaxation is a real one), while 1e-8 N never turned a
feasible NLP point infeasible: the NLP returns points within 1e-10 relative of its force bounds
(``bound_relax_factor`` 1e-10) and polishes equilibrium to ~1e-16 N.
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .model import Contact, GraspInputError
from .problem import Problem, Variable, characteristic_length
from .result import SolveResult

__all__ = ["Certificate", "FixedLocationSDP", "certify", "global_search", "GlobalSearchResult", "CVXPY_STATUS"]

class _LazyCvxpy:
    """cvxpy, imported on first use: it costs ~0.7 s, which every ``import graspopt`` would otherwise pay."""

    def __getattr__(self, name: str) -> Any:
        import cvxpy

        return getattr(cvxpy, name)


cp = _LazyCvxpy()

#: cvxpy status (the values of cvxpy.OPTIMAL, ...) -> graspopt status vocabulary.
CVXPY_STATUS = {
    "optimal": "optimal",
    "optimal_inaccurate": "acceptable",
    "infeasible": "infeasible",
    "infeasible_inaccurate": "infeasible",
    "unbounded": "error",
    "unbounded_inaccurate": "error",
    "user_limit": "iteration_limit",
    "solver_error": "error",
}

_CLARABEL = {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, "tol_ktratio": 1e-7,
             "max_iter": 200}


@dataclass(frozen=True)
class Certificate:
    """Global optimum of the fixed-location SDP.

    Attributes:
        status: "optimal", "acceptable" (inaccurate), "infeasible", "iteration_limit" or "error".
        min_eigenvalue: t* (N/m), the global max of lambda_min(D H D) at these locations (NaN if none).
        stiffness: optimal (s_x, s_y) (N/m) per finger.
        forces: optimal (f_x, f_y) (N) per finger in L_f (f_y = 0 for sliding fingers).
        contacts: the optimal contacts (empty when infeasible or when a contact cannot be built).
        locations: the fixed location parameters (None for frame-given fingers).
        stiffness_angles: the fixed phi_k (rad).
        nlp_value: the NLP's min eigenvalue (N/m) it is compared with, or None.
        gap: ``(t* - nlp_value) / max(|t*|, 1e-9 s_ref)``: >= 0 up to solver accuracy; None without an NLP value.
        solver_status: cvxpy's status string.
        solve_time: wall time (s) of the SDP solve (cvxpy canonicalization included on the first solve).
        message: notes (e.g. a violated constraint the SDP cannot change).
    """

    status: str
    min_eigenvalue: float
    stiffness: tuple[tuple[float, float], ...]
    forces: tuple[tuple[float, float], ...]
    contacts: tuple[Contact, ...]
    locations: tuple[float | None, ...]
    stiffness_angles: tuple[float, ...]
    nlp_value: float | None
    gap: float | None
    solver_status: str
    solve_time: float
    message: str = ""

    @property
    def success(self) -> bool:
        return self.status in ("optimal", "acceptable")


def _frame(problem: Problem, k: int, location: float | None):
    finger = problem.fingers[k]
    if finger.frame is not None:
        (px, py), theta, kappa_o = finger.frame
        return float(px), float(py), float(theta), float(kappa_o)
    position, theta, kappa_o = problem.shape.contact_frame(float(location))
    return float(position[0]), float(position[1]), float(theta), float(kappa_o)


def _geometry(px, py, theta, kappa_o, kappa_f, phi):
    """Coefficient vectors of one finger's affine G, H, X, s'22 in (s_x, s_y, f_x, f_y)."""
    c, s = math.cos(theta), math.sin(theta)
    w1 = np.array([c, s, px * s - py * c])
    w2 = np.array([-s, c, px * c + py * s])
    W = np.column_stack([w1, w2])
    cp_, sp_ = math.cos(phi), math.sin(phi)
    a = W @ np.array([cp_, sp_])  # W Rot(phi) u1
    b = W @ np.array([-sp_, cp_])  # W Rot(phi) u2
    K = kappa_o + kappa_f
    lpo1 = -(c * px + s * py)
    lpo2 = s * px - c * py
    return {
        "w1": w1, "w2": w2, "A": np.outer(a, a), "B": np.outer(b, b),
        "c_fx": lpo1 - 1.0 / K, "c_fy": lpo2,
        # X = s_x a (u2 . Rot(phi) u1) + s_y b (u2 . Rot(phi) u2) - (kappa_f / K) f_x v_z
        "X_sx": a * sp_, "X_sy": b * cp_, "X_fx": np.array([0.0, 0.0, -kappa_f / K]),
        # s'22 = s_x sin^2 phi + s_y cos^2 phi + (kappa_o kappa_f / K) f_x
        "m_sx": sp_ * sp_, "m_sy": cp_ * cp_, "m_fx": kappa_o * kappa_f / K,
    }


class FixedLocationSDP:
    """The fixed-location SDP of one problem, with the geometry as cvxpy Parameters (re-solved cheaply).

    ``FixedLocationSDP(problem).solve(locations, stiffness_angles)`` returns a :class:`Certificate`. Bounds,
    budgets, margins and the load are taken from ``problem`` (constants of this object).
    """

    def __init__(self, problem: Problem, *, force_relaxation: float = 1e-8) -> None:
        if not isinstance(problem, Problem):
            raise TypeError(f"expected a graspopt.problem.Problem, got {type(problem).__name__}")
        if not (force_relaxation >= 0 and math.isfinite(force_relaxation)):
            raise GraspInputError("force_relaxation", force_relaxation, "must be a finite number >= 0 (N)")
        from .optimize import _scales

        self.problem = problem
        self.force_relaxation = float(force_relaxation)
        sc = _scales(problem)
        self._s_ref, self._f_ref = sc.s_ref, sc.f_ref
        self.L_c = characteristic_length(problem)
        self._build()

    def _build(self) -> None:
        problem, s_ref, f_ref = self.problem, self._s_ref, self._f_ref
        n = len(problem.fingers)
        c = problem.constraints
        relax = self.force_relaxation / f_ref
        D = np.diag([1.0, 1.0, 1.0 / self.L_c])
        self._sigma = cp.Variable((n, 2), name="stiffness")  # s / s_ref
        self._nu = cp.Variable((n, 2), name="force")  # f / f_ref
        self._tau = cp.Variable(name="t")  # t / s_ref
        sigma, nu, tau = self._sigma, self._nu, self._tau
        P = {}
        cons = []
        G = _load_G(problem.load) / f_ref * np.array([1.0, 1.0, 1.0 / self.L_c])
        H_e = D @ _load_H(problem.load) @ D / s_ref
        M = H_e
        X_cols, margins = [], []
        Gsum = G
        ratio = f_ref / s_ref
        f_min = max(c.min_normal_force, 1e-9 * f_ref)
        for k, finger in enumerate(problem.fingers):
            sliding = finger.mode == "sliding"
            P[k] = {name: cp.Parameter(shape, name=f"{name}{k}") for name, shape in (
                ("w1", 3), ("w2", 3), ("A", (3, 3)), ("B", (3, 3)), ("c_fx", ()), ("c_fy", ()),
                ("X_sx", 3), ("X_sy", 3), ("X_fx", 3), ("m_sx", ()), ("m_sy", ()), ("m_fx", ()))}
            p = P[k]
            sx, sy, fx, fy = sigma[k, 0], sigma[k, 1], nu[k, 0], nu[k, 1]
            # D w (w of G) scaled: G_k / f_ref = fx w1 + fy w2 (unscaled f = f_ref nu)
            Gk = cp.multiply(fx, p["w1"]) + (0 if sliding else cp.multiply(fy, p["w2"]))
            Gsum = Gsum + cp.multiply(np.array([1.0, 1.0, 1.0 / self.L_c]), Gk)
            geo = ratio * (p["c_fx"] * fx + (0 if sliding else p["c_fy"] * fy))
            e33 = np.zeros((3, 3))
            e33[2, 2] = 1.0 / self.L_c**2
            M = M + D @ (sx * p["A"] + sy * p["B"]) @ D + geo * e33
            if sliding:
                cons.append(fy == 0)
                X = D @ (sx * p["X_sx"] + sy * p["X_sy"] + ratio * fx * p["X_fx"])
                m = sx * p["m_sx"] + sy * p["m_sy"] + ratio * fx * p["m_fx"]
                X_cols.append(X)
                margins.append(m)
                cons.append(m >= max(c.sliding_margin, 1e-9 * s_ref) / s_ref)
            # bounds
            for comp in range(2):
                lo, hi = _bounds(finger.stiffness, comp)
                if lo == hi:
                    cons.append(sigma[k, comp] == lo / s_ref)
                else:
                    cons += [sigma[k, comp] >= lo / s_ref, sigma[k, comp] <= hi / s_ref]
            lo, hi = _bounds(finger.force, 0)
            hi = min(hi, -f_min)
            cons += [nu[k, 0] >= lo / f_ref - relax, nu[k, 0] <= hi / f_ref + relax]
            if not sliding:
                lo, hi = _bounds(finger.force, 1)
                cons += [nu[k, 1] >= lo / f_ref - relax, nu[k, 1] <= hi / f_ref + relax]
                mu = finger.friction
                cons += [nu[k, 1] <= -mu * nu[k, 0] + relax, -nu[k, 1] <= -mu * nu[k, 0] + relax]
        cons.append(Gsum == 0)
        if c.stiffness_budget is not None:
            cons.append(cp.sum(sigma) <= c.stiffness_budget / s_ref)
        if c.force_budget is not None:
            cons.append(-cp.sum(nu[:, 0]) <= c.force_budget / f_ref + relax)
        m_sl = len(X_cols)
        size = 3 + m_sl
        Z = cp.Variable((size, size), PSD=True, name="Z")
        cons.append(Z[:3, :3] == M - tau * np.eye(3))
        for j, (X, m) in enumerate(zip(X_cols, margins, strict=True)):
            cons.append(Z[:3, 3 + j] == X)
            cons.append(Z[3 + j, 3 + j] == m)
            for i in range(j + 1, m_sl):
                cons.append(Z[3 + j, 3 + i] == 0)
        self._params = P
        self._problem = cp.Problem(cp.Maximize(tau), cons)

    def solve(self, locations=None, stiffness_angles=None, *, nlp_value: float | None = None) -> Certificate:
        """Global optimum at the given locations (default: the problem's initial values) and stiffness angles.

        Args:
            locations: per finger the location parameter (ignored, may be None, for frame-given fingers).
            stiffness_angles: per finger phi_k (rad); default the problem's values.
            nlp_value: an NLP min eigenvalue (N/m) at the same locations to compute the gap with.
        """
        problem = self.problem
        n = len(problem.fingers)
        if locations is None:
            locations = [None if f.location is None else f.location.value[0] for f in problem.fingers]
        if stiffness_angles is None:
            stiffness_angles = [f.stiffness_angle.value[0] for f in problem.fingers]
        locations, stiffness_angles = list(locations), [float(a) for a in stiffness_angles]
        if len(locations) != n or len(stiffness_angles) != n:
            raise GraspInputError("locations/stiffness_angles", (locations, stiffness_angles),
                                  f"expected one value per finger ({n})")
        frames = []
        for k, finger in enumerate(problem.fingers):
            if finger.location is not None and locations[k] is None:
                raise GraspInputError(f"locations[{k}]", None, "finger has a location on the shape")
            frames.append(_frame(problem, k, locations[k]))
            g = _geometry(*frames[k], finger.tip_curvature, stiffness_angles[k])
            for name, param in self._params[k].items():
                param.value = g[name]
        message = ""
        c = problem.constraints
        if c.min_contact_distance is not None:
            for i, j in itertools.combinations(range(n), 2):
                d = math.dist(frames[i][:2], frames[j][:2])
                if d < c.min_contact_distance * (1 - 1e-9):
                    message = f"min_contact_distance violated by fingers {i}, {j} ({d:.6g} m)"
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():  # "inaccurate" is reported through the status instead
                warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
                self._problem.solve(solver=cp.CLARABEL, **_CLARABEL)
            solver_status = str(self._problem.status)
        except cp.error.SolverError as exc:
            solver_status = f"solver error: {exc}"
        elapsed = time.perf_counter() - start
        status = CVXPY_STATUS.get(solver_status, "error")
        if message and status in ("optimal", "acceptable"):
            status = "infeasible"
        value, stiffness, forces, contacts = math.nan, (), (), ()
        if status in ("optimal", "acceptable") or (status == "infeasible" and message):
            sigma, nu = self._sigma.value, self._nu.value
            if sigma is not None and self._tau.value is not None:
                value = float(self._tau.value) * self._s_ref
                stiffness = tuple((float(a) * self._s_ref, float(b) * self._s_ref) for a, b in sigma)
                forces = tuple((float(a) * self._f_ref, 0.0 if f.mode == "sliding" else float(b) * self._f_ref)
                               for (a, b), f in zip(nu, problem.fingers, strict=True))
                try:
                    contacts = tuple(
                        Contact(position=frames[k][:2], angle=frames[k][2], object_curvature=frames[k][3],
                                finger_curvature=f.tip_curvature, stiffness=stiffness[k], force=forces[k],
                                stiffness_angle=stiffness_angles[k], mode=f.mode, friction=f.friction)
                        for k, f in enumerate(problem.fingers))
                except GraspInputError as exc:
                    message = (message + "; " if message else "") + f"no valid contact at the SDP optimum: {exc}"
        gap = None
        if nlp_value is not None and math.isfinite(value):
            gap = (value - nlp_value) / max(abs(value), 1e-9 * self._s_ref)
        return Certificate(status=status, min_eigenvalue=value, stiffness=stiffness, forces=forces,
                           contacts=contacts, locations=tuple(locations), stiffness_angles=tuple(stiffness_angles),
                           nlp_value=nlp_value, gap=gap, solver_status=solver_status, solve_time=elapsed,
                           message=message)


def _bounds(var: Variable, comp: int) -> tuple[float, float]:
    if var.is_free:
        return var.lower[comp], var.upper[comp]
    return var.value[comp], var.value[comp]


def _load_G(load) -> np.ndarray:
    (Fx, Fy), (qx, qy) = load.force, load.point
    return np.array([-Fx, -Fy, -(qx * Fy - qy * Fx + load.moment)])


def _load_H(load) -> np.ndarray:
    (Fx, Fy), (qx, qy) = load.force, load.point
    H = np.zeros((3, 3))
    H[2, 2] = Fx * qx + Fy * qy
    return H


def certify(problem_or_result: Problem | SolveResult, *, locations=None, stiffness_angles=None,
            force_relaxation: float = 1e-8) -> Certificate:
    """Global optimum of stiffnesses and forces at fixed contact locations and stiffness angles (SDP).

    Args:
        problem_or_result: a :class:`SolveResult` (its problem, locations and stiffness angles are used, and the
            gap to its min eigenvalue is reported) or a :class:`Problem` (its initial locations and angles).
        locations, stiffness_angles: override the locations / angles (one per finger).
        force_relaxation: force bounds are relaxed by this much (N), see the module docstring.
    """
    nlp_value = None
    if isinstance(problem_or_result, SolveResult):
        result = problem_or_result
        problem = result.problem
        if locations is None:
            locations = result.locations
        if stiffness_angles is None and result.contacts:
            stiffness_angles = [c.stiffness_angle for c in result.contacts]
        if result.success and math.isfinite(result.min_eigenvalue):
            nlp_value = result.min_eigenvalue
        if result.contacts == () and locations is not None and any(
                v is None and f.location is not None for v, f in zip(locations, problem.fingers, strict=True)):
            locations = None
    elif isinstance(problem_or_result, Problem):
        problem = problem_or_result
    else:
        raise TypeError(f"certify needs a Problem or a SolveResult, got {type(problem_or_result).__name__}")
    return FixedLocationSDP(problem, force_relaxation=force_relaxation).solve(
        locations, stiffness_angles, nlp_value=nlp_value)


@dataclass(frozen=True)
class GlobalSearchResult:
    """Result of :func:`global_search`.

    Attributes:
        best: the best refined NLP :class:`SolveResult` (None without refinement or when none succeeded).
        best_certificate: the SDP certificate at the best grid point.
        grid: (N, n_free) location parameters of the grid points evaluated.
        values: (N,) SDP optimum (N/m) at each grid point (NaN where infeasible).
        refined: the NLP results started from the best grid points.
        time: wall time (s).
    """

    best: SolveResult | None
    best_certificate: Certificate | None
    grid: np.ndarray
    values: np.ndarray
    refined: tuple[SolveResult, ...]
    time: float


def global_search(problem: Problem, *, points_per_finger: int = 8, refine: int = 3,
                  force_relaxation: float = 1e-8) -> GlobalSearchResult:
    """Grid the free contact locations, solve the fixed-location SDP at each point, refine the best with the NLP.

    Each free location takes ``points_per_finger`` evenly spaced values within its bounds (intersected with its
    shape piece), the full product grid is evaluated (``points_per_finger ** n_free`` SDPs, stiffness angles at
    their initial values), and the ``refine`` best grid points start a one-start NLP solve each.
    """
    from .optimize import _location_bounds, solve

    if isinstance(points_per_finger, bool) or not isinstance(points_per_finger, int) or points_per_finger < 1:
        raise GraspInputError("points_per_finger", points_per_finger, "must be an integer >= 1")
    if isinstance(refine, bool) or not isinstance(refine, int) or refine < 0:
        raise GraspInputError("refine", refine, "must be an integer >= 0")
    start = time.perf_counter()
    free = [k for k, f in enumerate(problem.fingers) if f.location is not None and f.location.is_free]
    axes = []
    for k in free:
        lo, hi = _location_bounds(problem, k)
        if points_per_finger == 1:
            axes.append(np.array([(lo + hi) / 2]))
        else:
            axes.append(np.linspace(lo, hi, points_per_finger))
    sdp = FixedLocationSDP(problem, force_relaxation=force_relaxation)
    base = [None if f.location is None else f.location.value[0] for f in problem.fingers]
    grid = np.array(list(itertools.product(*axes))) if free else np.zeros((1, 0))
    values = np.full(len(grid), np.nan)
    certificates: list[Certificate | None] = [None] * len(grid)
    for i, point in enumerate(grid):
        locations = list(base)
        for k, v in zip(free, point, strict=True):
            locations[k] = float(v)
        cert = sdp.solve(locations)
        certificates[i] = cert
        if cert.success:
            values[i] = cert.min_eigenvalue
    order = [i for i in np.argsort(-np.nan_to_num(values, nan=-np.inf)) if math.isfinite(values[i])]
    best_cert = certificates[order[0]] if order else None
    refined = []
    for i in order[:refine]:
        fingers = list(problem.fingers)
        cert = certificates[i]
        for k, finger in enumerate(fingers):
            loc = finger.location
            new = {}
            if k in free:
                value = min(max(grid[i][free.index(k)], loc.lower[0]), loc.upper[0])
                new["location"] = Variable(value=(value,), lower=loc.lower, upper=loc.upper)
            new["stiffness"] = _with_value(finger.stiffness, cert.stiffness[k])
            new["force"] = _with_value(finger.force, cert.forces[k])
            fingers[k] = replace(finger, **new)
        refined.append(solve(problem.replace(fingers=tuple(fingers)), multistart=1))
    ok = [r for r in refined if r.success]
    best = max(ok, key=lambda r: r.min_eigenvalue) if ok else None
    return GlobalSearchResult(best=best, best_certificate=best_cert, grid=grid, values=values,
                              refined=tuple(refined), time=time.perf_counter() - start)


def _with_value(var: Variable, value: Any) -> Variable:
    if not var.is_free:
        return var
    clipped = tuple(min(max(v, lo), hi) for v, lo, hi in zip(value, var.lower, var.upper, strict=True))
    return Variable(value=clipped, lower=var.lower, upper=var.upper)
