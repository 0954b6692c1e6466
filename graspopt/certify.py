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

The affine coefficients are not derived a second time: at fixed locations they are read off the one
implementation, :func:`graspopt.mechanics.contact_terms` / ``friction_direction_terms`` for G, H^fr and X, and the
declared constraints of :data:`graspopt.constraints.CONSTRAINTS` for every other row (each is affine in (s, f) at
fixed geometry; :func:`graspopt.constraints.affine_coefficients` evaluates it at s = f = 0 and unit values).

Force rows (bounds, friction cones, force budget, normal-force limits) are relaxed by ``force_rtol`` times the
problem's own force scale F (N, the largest force value, bound, normal-force limit or load component; default
``force_rtol`` 1e-8): with three sliding fingers, fixing the locations fixes the normal forces by equilibrium, and
a point where the NLP sits on a force bound would otherwise read as infeasible. The relaxation is relative so that
scaling all stiffnesses and forces by c scales t* by c exactly (an absolute 1e-8 N certified 2 % above the
reachable value at c = 1e-8). Measured on random problems with F of 1-10 N, a relaxation of 1e-6 N lifts t* by up
to 5e-6 relative where |t*| is small (the relaxation is a real one), while 1e-8 to 1e-7 N (1e-8 of F) never turned
a feasible NLP point infeasible (1e-9 of F did, once: Clarabel's "infeasible_inaccurate" at the degenerate
optimum of flagship_sliding, where three sliding fingers fix the normal forces on their bounds): the NLP
returns points within 1e-10 relative of its force bounds (``bound_relax_factor`` 1e-10) and polishes
equilibrium to ~1e-16 relative (see docs/optimizer.md). Where Clarabel still fails (an error, or
"infeasible_inaccurate" on a feasible set that is nearly one point), the SDP is solved again with the relaxation
10x larger, up to 1e-6 of F, and the certificate's message says so (a looser relaxation only raises t*: the
bound stays valid).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
import time
import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from . import constraints as cons
from .conventions import Status, force_scale, is_success, scaling_diagonal
from .mechanics import ContactParameters, contact_terms, friction_direction_terms, load_gradient_hessian
from .model import Contact, GraspInputError
from .problem import Problem, Variable, characteristic_length
from .result import SolveResult

__all__ = ["Certificate", "FixedLocationSDP", "certify", "global_search", "GlobalSearchResult",
           "CVXPY_STATUS", "FORCE_RTOL", "problem_force_scale"]  # noqa: F822 - built on first use by the module __getattr__

class _LazyCvxpy:
    """cvxpy, imported on first use: it costs ~0.7 s, which every ``import graspopt`` would otherwise pay."""

    def __getattr__(self, name: str) -> Any:
        import cvxpy

        return getattr(cvxpy, name)


cp = _LazyCvxpy()

@functools.cache
def _cvxpy_status() -> dict[str, Status]:
    """:data:`CVXPY_STATUS`: cvxpy status (cvxpy's own constants) -> graspopt status; others map to "error"."""
    from cvxpy import settings as st

    table = {st.OPTIMAL: Status.OPTIMAL, st.OPTIMAL_INACCURATE: Status.ACCEPTABLE,
             st.USER_LIMIT: Status.ITERATION_LIMIT}
    for status in st.INF_OR_UNB:  # the SDP's variables are bounded: "unbounded" is a numerical failure
        table[status] = Status.INFEASIBLE if status.startswith("infeasible") else Status.ERROR
    for status in st.ERROR + st.INACCURATE:
        table.setdefault(status, Status.ERROR)
    return table


def __getattr__(name: str) -> Any:
    if name == "CVXPY_STATUS":  # built on first use: cvxpy is imported lazily
        return _cvxpy_status()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: default relaxation of the certificate's force rows, relative to the problem's force scale
FORCE_RTOL = 1e-8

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

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))

    @property
    def success(self) -> bool:
        """``status`` is optimal or acceptable (a property, as :attr:`SolveResult.success`)."""
        return is_success(self.status)


def _frame(problem: Problem, k: int, location: float | None):
    finger = problem.fingers[k]
    if finger.frame is not None:
        (px, py), theta, kappa_o = finger.frame
        return float(px), float(py), float(theta), float(kappa_o)
    position, theta, kappa_o = problem.shape.contact_frame(float(location))
    return float(position[0]), float(position[1]), float(theta), float(kappa_o)


_AFFINE = ("stiffness_x", "stiffness_y", "force_x", "force_y")  # the SDP's variables, per finger


def _contact_GH(v: ContactParameters) -> tuple:
    """G (3 entries) and H^fr (6 lower-triangle entries) of one contact at f_y = given, rolling form."""
    G, H = contact_terms(*v, sliding=False)
    return tuple(G) + tuple(H[i][j] for i in range(3) for j in range(i + 1))


def _contact_X(v: ContactParameters) -> tuple:
    return friction_direction_terms(v.px, v.py, v.angle, v.object_curvature, v.finger_curvature, v.stiffness_x,
                                    v.stiffness_y, v.stiffness_angle, v.force_x)


def _coefficients(function, v: ContactParameters) -> np.ndarray:
    """(outputs, 5) array: constant and d/d(s_x, s_y, f_x, f_y) of an affine function of one contact."""
    return np.array(cons.affine_coefficients(function, v, _AFFINE))


_TRIL = [(i, j) for i in range(3) for j in range(i + 1)]


class FixedLocationSDP:
    """The fixed-location SDP of one problem, with the geometry as cvxpy Parameters (re-solved cheaply).

    ``FixedLocationSDP(problem).solve(locations, stiffness_angles)`` returns a :class:`Certificate`. Bounds,
    budgets, margins and the load are taken from ``problem`` (constants of this object).
    """

    def __init__(self, problem: Problem, *, force_rtol: float = FORCE_RTOL) -> None:
        if not isinstance(problem, Problem):
            raise TypeError(f"expected a graspopt.problem.Problem, got {type(problem).__name__}")
        _check_rtol(force_rtol)
        from .optimize import _scales

        self.problem = problem
        self.force_rtol = float(force_rtol)
        sc = _scales(problem)
        self._s_ref, self._f_ref = sc.s_ref, sc.f_ref
        self.L_c = characteristic_length(problem)
        #: the relaxation of the force rows (N): force_rtol times the problem's own force scale
        self.force_relaxation = self.force_rtol * problem_force_scale(problem, self.L_c)
        self._build()

    def _build(self) -> None:
        problem, s_ref, f_ref = self.problem, self._s_ref, self._f_ref
        n = len(problem.fingers)
        c = problem.constraints
        relax = self.force_relaxation / f_ref  # in units of f_ref
        d = np.array(scaling_diagonal(self.L_c))
        refs = {"force": f_ref, "stiffness": s_ref, "length": self.L_c}
        # physical (s_x, s_y, f_x, f_y) = (s_ref, s_ref, f_ref, f_ref) * (sigma, nu): scales of the coefficients
        self._z_scale = np.array([1.0, s_ref, s_ref, f_ref, f_ref])
        self._sigma = cp.Variable((n, 2), name="stiffness")  # s / s_ref
        self._nu = cp.Variable((n, 2), name="force")  # f / f_ref
        self._tau = cp.Variable(name="t")  # t / s_ref
        sigma, nu, tau = self._sigma, self._nu, self._tau
        # per finger: (parameter, coefficient function of ContactParameters, row scale) filled by solve()
        self._params: list[list[tuple[Any, Any, np.ndarray]]] = [[] for _ in range(n)]

        def affine(k, function, n_out, row_scale, name):
            param = cp.Parameter((n_out, 5), name=f"{name}{k}")
            self._params[k].append((param, function, np.asarray(row_scale, dtype=float)))
            return param @ z[k]

        G_e, H_e = load_gradient_hessian(problem.load)
        Gsum = G_e / f_ref
        M = (d[:, None] * H_e * d[None, :]) / s_ref
        basis = []
        for i, j in _TRIL:
            E = np.zeros((3, 3))
            E[i, j] = E[j, i] = d[i] * d[j] / s_ref
            basis.append(E)
        gh_scale = np.concatenate([np.full(3, 1.0 / f_ref), np.ones(6)])
        z = [cp.hstack([1.0, sigma[k, 0], sigma[k, 1], nu[k, 0], nu[k, 1]]) for k in range(n)]
        cons_: list = []
        X_cols, margins = [], []
        rows = {spec.name: [] for spec in cons.CONSTRAINTS}
        for k, finger in enumerate(problem.fingers):
            sliding = finger.mode == "sliding"
            GH = affine(k, _contact_GH, 9, gh_scale, "GH")
            Gsum = Gsum + GH[:3]
            M = M + sum(GH[3 + e] * basis[e] for e in range(6))
            if sliding:
                cons_.append(nu[k, 1] == 0)
                X_cols.append(affine(k, _contact_X, 3, d / s_ref, "X"))
            for spec in cons.CONSTRAINTS:
                if spec.scope in (cons.FINGER, cons.TOTAL) and spec.present(c) and cons.applies(spec, finger):
                    ref = refs[spec.reference]
                    value = affine(k, lambda v, spec=spec, finger=finger: spec.pieces(v, finger), len(spec.labels),
                                   np.full(len(spec.labels), 1.0 / ref), spec.name)
                    rows[spec.name].append(value)
                    if spec.name == "sliding_margin":
                        margins.append(value[0])
            # the variables' own bounds (stiffness and force of the FingerSpec)
            for comp in range(2):
                lo, hi = _bounds(finger.stiffness, comp)
                if lo == hi:
                    cons_.append(sigma[k, comp] == lo / s_ref)
                else:
                    cons_ += [sigma[k, comp] >= lo / s_ref, sigma[k, comp] <= hi / s_ref]
            for comp in (0,) if sliding else (0, 1):
                lo, hi = _bounds(finger.force, comp)
                cons_ += [nu[k, comp] >= lo / f_ref - relax, nu[k, comp] <= hi / f_ref + relax]
        # the declared constraints, scaled by their reference; force rows relaxed
        for spec in cons.CONSTRAINTS:
            if not spec.present(c) or spec.scope == cons.PAIR:
                continue  # pairs depend on the locations only: checked by solve()
            ref = refs[spec.reference]
            lo, hi = spec.bounds(c, ref)
            slack = relax if spec.reference == "force" and lo != hi else 0.0
            if spec.scope == cons.GRASP:
                values = list(spec.pieces(Gsum, self.L_c, 1.0))  # Gsum is already per f_ref
            elif spec.scope == cons.TOTAL:
                values = [sum(r[i] for r in rows[spec.name]) for i in range(len(spec.labels))] if rows[spec.name] \
                    else []
            else:
                values = [r[i] for r in rows[spec.name] for i in range(len(spec.labels))]
            for value in values:
                if lo == hi:
                    cons_.append(value == lo / ref)
                    continue
                if math.isfinite(lo):
                    cons_.append(value >= lo / ref - slack)
                if math.isfinite(hi):
                    cons_.append(value <= hi / ref + slack)
        m_sl = len(X_cols)
        size = 3 + m_sl
        Z = cp.Variable((size, size), PSD=True, name="Z")
        cons_.append(Z[:3, :3] == M - tau * np.eye(3))
        for j, (X, m) in enumerate(zip(X_cols, margins, strict=True)):
            cons_.append(Z[:3, 3 + j] == X)
            cons_.append(Z[3 + j, 3 + j] == m)
            for i in range(j + 1, m_sl):
                cons_.append(Z[3 + j, 3 + i] == 0)
        self._problem = cp.Problem(cp.Maximize(tau), cons_)

    def _looser(self) -> FixedLocationSDP | None:
        """The same SDP with 10x the force relaxation (built once), or None past :data:`_MAX_RETRY_RTOL`."""
        if self.force_rtol <= 0 or self.force_rtol * 10 > _MAX_RETRY_RTOL * (1 + 1e-9):
            return None
        if getattr(self, "_looser_sdp", None) is None:
            self._looser_sdp = FixedLocationSDP(self.problem, force_rtol=self.force_rtol * 10)
        return self._looser_sdp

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
            v = ContactParameters(*frames[k], finger.tip_curvature, 0.0, 0.0, stiffness_angles[k], 0.0, 0.0)
            for param, function, row_scale in self._params[k]:
                param.value = _coefficients(function, v) * row_scale[:, None] * self._z_scale[None, :]
        message = ""
        c = problem.constraints
        for spec in cons.CONSTRAINTS:  # constraints of the locations alone
            if spec.scope != cons.PAIR or not spec.present(c):
                continue
            lo, hi = spec.bounds(c)
            for i, j in itertools.combinations(range(n), 2):
                value = cons.check_value(spec, spec.pieces(frames[i][:2], frames[j][:2]), c)
                if value < lo * (1 - 2e-9) or value > hi * (1 + 2e-9):
                    shown = math.sqrt(value) if spec.squared else value
                    message = f"{spec.name} violated by fingers {i}, {j} ({shown:.6g} {spec.unit})"
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():  # "inaccurate" is reported through the status instead
                warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
                self._problem.solve(solver=cp.CLARABEL, **_CLARABEL)
            solver_status = str(self._problem.status)
        except cp.error.SolverError as exc:
            solver_status = f"solver error: {exc}"
        elapsed = time.perf_counter() - start
        status = _cvxpy_status().get(solver_status, Status.ERROR)
        if message and is_success(status):
            status = Status.INFEASIBLE
        value, stiffness, forces, contacts = math.nan, (), (), ()
        if is_success(status) or (status == Status.INFEASIBLE and message):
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
        if not message and (status == Status.ERROR or (status == Status.INFEASIBLE
                                                       and solver_status.endswith("inaccurate"))):
            retry = self._looser()
            if retry is not None:  # Clarabel failed at a (near) single-point feasible set: relax 10x, say so
                cert = retry.solve(locations, stiffness_angles, nlp_value=nlp_value)
                note = (f"solved with force_rtol {retry.force_rtol:g} after {solver_status!r} at "
                        f"{self.force_rtol:g}")
                return dataclasses.replace(cert, message=f"{cert.message}; {note}" if cert.message else note,
                                           solve_time=cert.solve_time + elapsed)
        gap = None
        if nlp_value is not None and math.isfinite(value):
            gap = (value - nlp_value) / max(abs(value), 1e-9 * self._s_ref)
        return Certificate(status=status, min_eigenvalue=value, stiffness=stiffness, forces=forces,
                           contacts=contacts, locations=tuple(locations), stiffness_angles=tuple(stiffness_angles),
                           nlp_value=nlp_value, gap=gap, solver_status=solver_status, solve_time=elapsed,
                           message=message)


#: the loosest relaxation a failed solve is retried with (each retry relaxes the force rows 10x more)
_MAX_RETRY_RTOL = 1e-6


def _check_rtol(force_rtol: Any) -> None:
    if isinstance(force_rtol, bool) or not isinstance(force_rtol, (int, float)) or not (
            math.isfinite(force_rtol) and 0 <= force_rtol < 1):
        raise GraspInputError("force_rtol", force_rtol, "must be a finite number in [0, 1) (relative)")


def problem_force_scale(problem: Problem, L_c: float) -> float:
    """F (N): the largest |component| of any finger's force value or bound, of f_min / the normal-force limit, and
    of the load (F_x, F_y, M / L_c); the scale of the certificate's force relaxation (no absolute floor)."""
    forces = [f.force.value for f in problem.fingers]
    forces += [b for f in problem.fingers if f.force.is_free for b in (f.force.lower, f.force.upper)]
    c = problem.constraints
    forces.append((c.min_normal_force, c.max_normal_force or 0.0))
    forces.append((problem.load.moment / L_c, 0.0))
    return force_scale(forces, problem.load.force)


def _bounds(var: Variable, comp: int) -> tuple[float, float]:
    if var.is_free:
        return var.lower[comp], var.upper[comp]
    return var.value[comp], var.value[comp]


def certify(problem_or_result: Problem | SolveResult, *, locations=None, stiffness_angles=None,
            force_rtol: float = FORCE_RTOL) -> Certificate:
    """Global optimum of stiffnesses and forces at fixed contact locations and stiffness angles (SDP).

    Args:
        problem_or_result: a :class:`SolveResult` (its problem, locations and stiffness angles are used, and the
            gap to its min eigenvalue is reported) or a :class:`Problem` (its initial locations and angles).
        locations, stiffness_angles: override the locations / angles (one per finger).
        force_rtol: force rows are relaxed by this fraction of the problem's force scale
            (:func:`problem_force_scale`), see the module docstring.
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
    return FixedLocationSDP(problem, force_rtol=force_rtol).solve(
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
                  force_rtol: float = FORCE_RTOL) -> GlobalSearchResult:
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
    sdp = FixedLocationSDP(problem, force_rtol=force_rtol)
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
