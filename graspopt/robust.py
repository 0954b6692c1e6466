"""Robust design: maximize the worst-case stability margin over a tolerance box (docs/robust.md).

With ``Problem.robust`` (a :class:`graspopt.tolerances.RobustSpec`), :func:`solve_robust` chooses the design
that maximizes ``min over the box of lambda_min(D H(p + delta) D)`` (N/m): a deviated design is judged at the
deviated parameters without re-equilibration, exactly as :func:`graspopt.analysis.error_budget` does, and the
sliding condition (20) ``s'22 >= sliding_margin`` and the friction cones (with the normal-force bounds) must hold
for every deviation too. Equilibrium (12) holds at the nominal design.

Formulation: a scenario epigraph solved in exchange rounds (a cutting-plane outer loop).

1. the nominal optimum (:func:`graspopt.optimize.solve`) is the first design;
2. round r: the NLP of the nominal problem (:class:`graspopt.optimize.GraspOptimizer`'s variables, rows and
   epigraph) plus, for every scenario u_s in [-1, 1]^P, the exact nonlinear ``D H_s D / s_ref - t I = L_s L_s^T``
   (a Cholesky slack per scenario; sliding fingers with a slack for their deviated s'22), the deviated
   ``s'22 >= sliding_margin`` and, at the corners of the force deviations, the force constraints of the table
   (friction cone, min/max normal force; linear in the force, so the corners are exact); the scenarios' u are NLP
   parameters, so one NLP per capacity (a power of two) is built and re-solved;
3. the worst-case search at the returned design: ``lambda_min`` over all vertices of the box (P <=
   ``vertex_limit``) and uniform samples, then a local IPOPT minimization of ``w^T D H(u) D w`` over (u, |w| = 1)
   from the best candidates; the worst deviations found below the epigraph value become new scenarios;
4. stop when none is worse than the epigraph value (relative ``rtol``) or after ``max_rounds``.

The value returned as guaranteed, :attr:`RobustResult.worst_case_min_eigenvalue`, is the smaller of the final
epigraph value and the smallest lambda_min of an independent verification (seed + 1: every vertex when few, the
samples, the local minimizations), all on the exact model. Every expression (deviation, G, H, s'22, constraint
pieces) is the scalar code of :mod:`graspopt.mechanics`, :mod:`graspopt.sensitivity` and the constraint table
(:mod:`graspopt.constraints`), evaluated on CasADi symbols in the NLPs and on numpy arrays in the sampling.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from . import constraints as cons
from . import optimize as _opt
from .conventions import SUCCESS_STATUSES, Status, scaling_diagonal
from .mechanics import ContactParameters, contact_parameters, contact_terms, friction_direction_terms, load_terms
from .problem import Problem, characteristic_length
from .result import SolveResult
from .robust_result import RobustResult, WorstCase  # noqa: F401 - re-exported
from .sensitivity import LOAD_PARAMETERS, deviated_frame_terms
from .tolerances import BoxRow, RobustSpec, tolerance_box

__all__ = ["solve_robust", "RobustResult", "WorstCase", "worst_case", "deviated_parameters", "deviated_stiffness",
           "sample_box", "box_vertices", "design_values"]

_FRAME_NAMES = ("frame_x", "frame_y", "frame_angle", "location_object", "location_finger")
_FORCE_SPECS = tuple(s for s in cons.CONSTRAINTS if s.scope == cons.FINGER and s.changes_with == {"force"})
_TRI = ((0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2))


# --------------------------------------------------------------------------------------- deviated mechanics

def deviated_parameters(v: ContactParameters, deltas: Mapping[str, Any], sliding: bool = False) -> ContactParameters:
    """The contact parameters after deviations ``deltas`` (parameter name -> delta, in the parameter's unit).

    Curvatures, stiffnesses, stiffness angle and force add their deltas; the frame and location deviations move
    the contact frame exactly by :func:`graspopt.sensitivity.deviated_frame_terms` along the (deviated) local
    circles, as :func:`graspopt.analysis.error_budget` does. A sliding finger keeps f_y = 0 (eq. (19)).
    Floats, numpy arrays or CasADi symbols.
    """
    def d(name):
        return deltas.get(name, 0.0)

    ko, kf = v.object_curvature + d("object_curvature"), v.finger_curvature + d("finger_curvature")
    px, py, theta = v.px, v.py, v.angle
    if any(name in deltas for name in _FRAME_NAMES):
        px, py, theta = deviated_frame_terms(px, py, theta, ko, kf, *(d(n) for n in _FRAME_NAMES))
    fy = 0.0 * v.force_x if sliding else v.force_y + d("force_y")
    return ContactParameters(px, py, theta, ko, kf, v.stiffness_x + d("stiffness_x"), v.stiffness_y + d("stiffness_y"),
                             v.stiffness_angle + d("stiffness_angle"), v.force_x + d("force_x"), fy)


def _deltas(box: Sequence[BoxRow], values: Sequence[ContactParameters], load: Sequence[Any], u: Sequence[Any]):
    """Per finger {name: delta} and the deviated load, ``delta_i = (absolute_i + relative_i * nominal_i) u_i``."""
    per_finger: list[dict[str, Any]] = [{} for _ in values]
    load = list(load)
    for row, ui in zip(box, u, strict=True):
        if row.finger >= 0:
            nominal = getattr(values[row.finger], row.name) if row.name not in _FRAME_NAMES else 0.0
            per_finger[row.finger][row.name] = (row.absolute + row.relative * nominal) * ui
        else:
            j = LOAD_PARAMETERS.index(row.name)
            load[j] = load[j] + (row.absolute + row.relative * load[j]) * ui
    return per_finger, load


def _grasp_parts(values, modes, load, box, u):
    """Rolling part of the deviated H (3x3 nested, load included), and per sliding finger (X, s'22) (eq. (25),
    (20)), so that ``H = H_rolling - sum X X^T / s'22``; plus the deviated contact parameters."""
    per_finger, dev_load = _deltas(box, values, load, u)
    _, H_e = load_terms(*dev_load)
    H = [[H_e[i][j] for j in range(3)] for i in range(3)]
    sliding_parts, deviated = [], []
    for v, mode, deltas in zip(values, modes, per_finger, strict=True):
        w = deviated_parameters(v, deltas, sliding=mode == "sliding")
        deviated.append(w)
        _, Hk = contact_terms(*w, sliding=False)
        for i in range(3):
            for j in range(3):
                H[i][j] = H[i][j] + Hk[i][j]
        if mode == "sliding":
            (s22,) = cons.BY_NAME["sliding_margin"].pieces(w, None)
            X = friction_direction_terms(w.px, w.py, w.angle, w.object_curvature, w.finger_curvature,
                                         w.stiffness_x, w.stiffness_y, w.stiffness_angle, w.force_x)
            sliding_parts.append((X, s22))
    return H, sliding_parts, deviated


def deviated_stiffness(values: Sequence[ContactParameters], modes: Sequence[str], load: Sequence[float],
                       characteristic_length: float, box: Sequence[BoxRow], U: np.ndarray):
    """``D H D`` (S, 3, 3) (N/m) and the deviated s'22 (S, n_sliding) (N/m) for deviations ``U`` (S, P) in
    [-1, 1]^P; ``valid`` (S,): every deviated contact has K > 0, f_x < 0 and (sliding) s'22 > 0."""
    U = np.atleast_2d(np.asarray(U, dtype=float))
    cols = [U[:, i] for i in range(U.shape[1])]
    H, sliding_parts, deviated = _grasp_parts(values, modes, load, box, cols)
    S = U.shape[0]
    Hm = np.empty((S, 3, 3))
    for i in range(3):
        for j in range(3):
            Hm[:, i, j] = np.broadcast_to(H[i][j], (S,))
    margins = np.empty((S, len(sliding_parts)))
    for m, (X, s22) in enumerate(sliding_parts):
        Xv = np.stack([np.broadcast_to(x, (S,)) for x in X], axis=-1)
        s22 = np.broadcast_to(s22, (S,))
        margins[:, m] = s22
        with np.errstate(divide="ignore", invalid="ignore"):
            Hm = Hm - Xv[:, :, None] * Xv[:, None, :] / s22[:, None, None]
    valid = np.all(margins > 0, axis=1)
    for w in deviated:
        valid &= np.broadcast_to(w.object_curvature + w.finger_curvature > 0, (S,))
        valid &= np.broadcast_to(w.force_x < 0, (S,))
    d = np.array(scaling_diagonal(float(characteristic_length)))
    M = Hm * d[None, :, None] * d[None, None, :]
    M = 0.5 * (M + np.swapaxes(M, 1, 2))
    valid &= np.all(np.isfinite(M), axis=(1, 2))
    return M, margins, valid


def box_vertices(P: int) -> np.ndarray:
    """All 2^P vertices of [-1, 1]^P, (2^P, P) (one empty row for P = 0)."""
    if P == 0:
        return np.zeros((1, 0))
    return np.array(list(itertools.product((-1.0, 1.0), repeat=P))).reshape(-1, P)


def sample_box(P: int, n_samples: int, seed: int, vertex_limit: int = 10) -> tuple[np.ndarray, int]:
    """Deviations u in [-1, 1]^P for a search: every vertex when P <= vertex_limit (else 1024 random vertices),
    the center, then ``n_samples`` uniform samples (``numpy.random.default_rng(seed)``). Returns (U, n_vertices)."""
    rng = np.random.default_rng(seed)
    if P <= vertex_limit:
        V = box_vertices(P)
    else:
        V = rng.choice((-1.0, 1.0), size=(1024, P))
    U = np.vstack([V, np.zeros((1, P)), rng.uniform(-1.0, 1.0, size=(n_samples, P))])
    return U, len(V)


def design_values(contacts) -> list[ContactParameters]:
    """The :class:`ContactParameters` of contacts (sliding: f_y = 0)."""
    return [contact_parameters(c) for c in contacts]


def _load_values(problem: Problem) -> tuple[float, ...]:
    load = problem.load
    return (*load.force, *load.point, load.moment)


def _modes(problem: Problem) -> tuple[str, ...]:
    return tuple(f.mode for f in problem.fingers)


# ------------------------------------------------------------------------------------- worst-case search

class _LocalSearch:
    """IPOPT minimization of ``w^T D H(u) D w / s`` over u in [-1, 1]^P and |w| = 1 at a fixed design (its
    parameters), built once per (modes, box)."""

    def __init__(self, modes: tuple[str, ...], box: tuple[BoxRow, ...]) -> None:
        n, P = len(modes), len(box)
        V = ca.SX.sym("V", n, 10)
        load = ca.SX.sym("load", 5)
        L_c, scale = ca.SX.sym("L_c"), ca.SX.sym("scale")
        u, w = ca.SX.sym("u", P), ca.SX.sym("w", 3)
        values = [ContactParameters(*(V[k, j] for j in range(10))) for k in range(n)]
        H, sliding_parts, _ = _grasp_parts(values, modes, [load[i] for i in range(5)], box,
                                           [u[i] for i in range(P)])
        for X, s22 in sliding_parts:
            H = [[H[i][j] - X[i] * X[j] / s22 for j in range(3)] for i in range(3)]
        D = scaling_diagonal(L_c)
        f = sum(w[i] * H[i][j] * D[i] * D[j] * w[j] for i in range(3) for j in range(3)) / scale
        self.solver = ca.nlpsol("robust_worst", "ipopt", {"x": ca.vertcat(u, w), "p": ca.vertcat(
            ca.vec(V), load, L_c, scale), "f": f, "g": ca.dot(w, w)},
            {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "error_on_fail": False,
             "ipopt.tol": 1e-12, "ipopt.max_iter": 200, **_opt.IPOPT_NO_OPTIONS_FILE})
        self.P = P

    def minimize(self, values, load, L_c, scale, u0, w0):
        V = np.array([list(v) for v in values], dtype=float)
        p = np.concatenate([V.ravel(order="F"), load, [L_c, scale]])
        P = self.P
        lbx = np.concatenate([-np.ones(P), -2 * np.ones(3)])
        ubx = np.concatenate([np.ones(P), 2 * np.ones(3)])
        sol = self.solver(x0=np.concatenate([u0, w0]), p=p, lbx=lbx, ubx=ubx, lbg=1.0, ubg=1.0)
        x = np.asarray(sol["x"], dtype=float).ravel()
        return np.clip(x[:P], -1.0, 1.0)


_SEARCHES: dict[tuple, _LocalSearch] = {}


def _local_search(modes, box) -> _LocalSearch:
    key = (tuple(modes), tuple(box))
    if key not in _SEARCHES:
        if len(_SEARCHES) > 32:
            _SEARCHES.clear()
        _SEARCHES[key] = _LocalSearch(tuple(modes), tuple(box))
    return _SEARCHES[key]


def _force_corners(box, k: int, v: ContactParameters, sliding: bool):
    """Finger ``k``'s parameters at every corner of its force deviations (the force rows are linear in the force,
    so their extremes over the box are at these corners); works on numbers and CasADi symbols."""
    rows = [r for r in box if r.finger == k and r.name in ("force_x", "force_y")]
    for corner in itertools.product((-1.0, 1.0), repeat=len(rows)):
        deltas = {r.name: (r.absolute + r.relative * getattr(v, r.name)) * sign
                  for r, sign in zip(rows, corner, strict=True)}
        yield deviated_parameters(v, deltas, sliding=sliding)


def _force_slack(problem: Problem, values, box) -> float:
    """Smallest slack (N) of the force constraints of the table at the corners of each finger's force box."""
    c = problem.constraints
    worst = math.inf
    for k, (v, finger) in enumerate(zip(values, problem.fingers, strict=True)):
        for w in _force_corners(box, k, v, finger.mode == "sliding"):
            for spec in _FORCE_SPECS:
                if not (spec.present(c) and cons.applies(spec, finger)):
                    continue
                lo, hi = spec.bounds(c)
                for piece in spec.pieces(w, finger):
                    worst = min(worst, float(piece) - lo, hi - float(piece))
    return worst


def worst_case(problem: Problem, contacts, box: Sequence[BoxRow] | None = None, *, n_samples: int | None = None,
               seed: int | None = None, refine: int = 6) -> WorstCase:
    """Smallest lambda_min(D H D) (N/m) over the tolerance box at a design (``contacts``): every vertex when few,
    the center and uniform samples, then IPOPT local minimizations from the ``refine`` best distinct points."""
    spec = problem.robust if problem.robust is not None else RobustSpec()
    modes = _modes(problem)
    box = tolerance_box(spec, modes) if box is None else tuple(box)
    n_samples = spec.n_samples if n_samples is None else n_samples
    seed = spec.seed if seed is None else seed
    values = design_values(contacts)
    load = _load_values(problem)
    L_c = characteristic_length(problem, contacts)
    P = len(box)
    U, n_vertices = sample_box(P, n_samples, seed, spec.vertex_limit)
    M, margins, valid = deviated_stiffness(values, modes, load, L_c, box, U)
    lam = np.full(len(U), -math.inf)
    lam[valid] = np.linalg.eigvalsh(M[valid])[:, 0]
    order = np.argsort(lam, kind="stable")
    best_u, best = U[order[0]], float(lam[order[0]])
    sampled = best
    refined = []
    if P and refine and math.isfinite(best):
        search = _local_search(modes, box)
        scale = max(float(np.max(np.abs(M[order[0]]))), 1e-300)
        starts = []
        for i in order:
            if len(starts) >= refine or not math.isfinite(lam[i]):
                break
            if all(np.max(np.abs(U[i] - U[j])) > 0.25 for j in starts):
                starts.append(i)
        for i in starts:
            w0 = np.linalg.eigh(M[i])[1][:, 0]
            u = search.minimize(values, load, L_c, scale, U[i], w0)
            Mu, _, ok = deviated_stiffness(values, modes, load, L_c, box, u[None, :])
            if ok[0]:
                value = float(np.linalg.eigvalsh(Mu[0])[0])
                refined.append((value, tuple(float(x) for x in u)))
                if value < best:
                    best, best_u = value, u
    refined.sort()
    sliding_u = None
    min_margin = math.nan
    if margins.shape[1]:
        per_point = margins.min(axis=1)
        j = int(np.argmin(per_point))
        min_margin, sliding_u = float(per_point[j]), U[j]
    deviation = _deviation(box, values, load, best_u)
    return WorstCase(min_eigenvalue=best, u=np.asarray(best_u, dtype=float), deviation=deviation,
                     n_samples=n_samples, n_vertices=n_vertices, seed=seed, n_refined=len(refined),
                     refined=tuple(refined), min_sliding_margin=min_margin,
                     min_force_slack=_force_slack(problem, values, box), n_invalid=int(np.count_nonzero(~valid)),
                     sampled_min_eigenvalue=sampled, sliding_u=sliding_u)


def _deviation(box, values, load, u) -> dict[str, float]:
    out = {}
    for row, ui in zip(box, u, strict=True):
        nominal = (load[LOAD_PARAMETERS.index(row.name)] if row.finger < 0 else
                   (0.0 if row.name in _FRAME_NAMES else getattr(values[row.finger], row.name)))
        out[row.label] = float((row.absolute + row.relative * nominal) * ui)
    return out


# -------------------------------------------------------------------------------------------- scenario NLP

_SCENARIO_FUNCTIONS: dict[tuple, ca.Function] = {}


def _scenario_function(modes: tuple[str, ...], box: tuple[BoxRow, ...]) -> ca.Function:
    """One scenario's rows as a CasADi function (built once per (modes, box), inlined into every round's NLP):
    inputs the nominal contact values V (n x 10), the load (5), L_c, s_ref, u (P), the s'22 slacks m (scaled by
    s_ref), the Cholesky slack L (6) and t; outputs the equality rows ``(m s_ref - s'22(u)) / s_ref`` and
    ``D H(u) D / s_ref - t I - L L^T`` (lower triangle), the deviated s'22 (N/m) and D H(u) D / s_ref (9)."""
    key = (tuple(modes), tuple(box))
    fun = _SCENARIO_FUNCTIONS.get(key)
    if fun is not None:
        return fun
    n, P = len(modes), len(box)
    n_sl = sum(1 for m in modes if m == "sliding")
    V, load = ca.SX.sym("V", n, 10), ca.SX.sym("load", 5)
    L_c, s_ref, u, t = ca.SX.sym("L_c"), ca.SX.sym("s_ref"), ca.SX.sym("u", P), ca.SX.sym("t")
    m, Lv = ca.SX.sym("m", n_sl), ca.SX.sym("L", 6)
    values = [ContactParameters(*(V[k, j] for j in range(10))) for k in range(n)]
    H, sliding_parts, _ = _grasp_parts(values, modes, [load[i] for i in range(5)], box, [u[i] for i in range(P)])
    rows, margins = [], []
    for q, (X, s22) in enumerate(sliding_parts):
        rows.append((m[q] * s_ref - s22) / s_ref)
        margins.append(s22)
        H = [[H[i][j] - X[i] * X[j] / (m[q] * s_ref) for j in range(3)] for i in range(3)]
    D = scaling_diagonal(L_c)
    M = [[H[i][j] * D[i] * D[j] / s_ref for j in range(3)] for i in range(3)]
    L = dict(zip(_TRI, (Lv[i] for i in range(6)), strict=True))
    for i, j in _TRI:
        llt = sum(L[i, k] * L[j, k] for k in range(j + 1))
        rows.append(M[i][j] - (t if i == j else 0) - llt)
    Mv = ca.vertcat(*[M[i][j] for i in range(3) for j in range(3)])
    fun = ca.Function("scenario", [V, load, L_c, s_ref, u, m, Lv, t],
                      [ca.vertcat(*rows), ca.vertcat(*margins) if margins else ca.SX(0, 1), Mv])
    if len(_SCENARIO_FUNCTIONS) > 32:
        _SCENARIO_FUNCTIONS.clear()
    _SCENARIO_FUNCTIONS[key] = fun
    return fun


class _ScenarioNLP:
    """The nominal NLP of a :class:`GraspOptimizer` plus the exact epigraph and constraints of ``capacity``
    scenarios whose deviations u_s are NLP parameters (appended to the optimizer's p; unused slots are u = 0, the
    nominal point again), so the NLP is built once per capacity and re-solved with new scenarios."""

    def __init__(self, opt: _opt.GraspOptimizer, problem: Problem, box: tuple[BoxRow, ...], capacity: int):
        start = time.perf_counter()
        xv, pv, t, g, _, _ = opt._nlp_parts
        self.capacity = capacity
        self._n_p = pv.numel()
        U_sym = ca.SX.sym("U", len(box), capacity)
        scenarios = [U_sym[:, s] for s in range(capacity)]
        idx = opt._p_index
        modes = _modes(problem)
        s_ref, f_ref, L_c = pv[idx["s_ref"]], pv[idx["f_ref"]], pv[idx["L_c"]]
        load = [pv[idx[n]] for n in ("load.force_x", "load.force_y", "load.point_x", "load.point_y", "load.moment")]
        vals = opt._unpack(xv, pv)
        values = [ContactParameters(*(vals[k, j] for j in range(10))) for k in range(len(modes))]
        c = problem.constraints
        extra, rows, kinds = [], [], []  # kinds: (kind, bounds info)
        self._slack_floor = []
        margin_spec = cons.BY_NAME["sliding_margin"]
        fun = _scenario_function(modes, box)
        Vmat = ca.vertcat(*[ca.horzcat(*v) for v in values])
        n_sl = sum(1 for m in modes if m == "sliding")
        M_out, margins = [], []
        for s, u in enumerate(scenarios):
            m_syms = [ca.SX.sym(f"s{s}.margin{m}") for m in range(n_sl)]
            L_syms = [ca.SX.sym(f"s{s}.L{i}{j}") for i, j in _TRI]
            extra += m_syms + L_syms
            kinds += [("margin", None)] * n_sl + [("L", i == j) for i, j in _TRI]
            m_vec = ca.vertcat(*m_syms) if m_syms else ca.SX(0, 1)
            eq, s22, M = fun(Vmat, ca.vertcat(*load), L_c, s_ref, u, m_vec, ca.vertcat(*L_syms), t)
            rows += [(eq[i], "eq") for i in range(eq.numel())]
            margins.append(s22)
            M_out.append(M)
        # force constraints of the table at the corners of every finger's force deviations (exact: linear)
        force_rows = []
        for k, (v, finger) in enumerate(zip(values, problem.fingers, strict=True)):
            if not any(r.finger == k and r.name in ("force_x", "force_y") for r in box):
                continue
            mu = pv[idx[f"fingers[{k}].friction"]]
            for w in _force_corners(box, k, v, finger.mode == "sliding"):
                for spec in _FORCE_SPECS:
                    if not (spec.present(c) and cons.applies(spec, finger)):
                        continue
                    for piece in spec.pieces(w, _opt._FingerData(mu)):
                        if _opt._depends(piece, xv):
                            force_rows.append((piece / f_ref, spec))
        self._margin_spec = margin_spec
        self.n_scenarios = len(scenarios)
        xe = ca.vertcat(*extra) if extra else ca.SX(0, 1)
        self.x = ca.vertcat(xv, xe)
        gr = [r for r, _ in rows] + [r for r, _ in force_rows]
        self._force_specs = [spec for _, spec in force_rows]
        self._n_eq = len(rows)
        epi = opt._epigraph_rows(_opt._IDENTITY_ORDER)
        gv = ca.vertcat(*g, *epi, *gr)
        self.p = ca.vertcat(pv, ca.vec(U_sym))
        self.solver = ca.nlpsol("graspopt_robust", "ipopt", {"x": self.x, "p": self.p, "f": -t, "g": gv}, opt._opts)
        self._kinds = kinds
        self._n_nom_x = xv.numel()
        self._n_nom_g = len(g) + len(epi)
        self._margins = ca.Function("margins", [xv, self.p], [ca.vertcat(*margins)])
        self._M = ca.Function("M", [self.x, self.p], [ca.vertcat(*M_out)])
        self.build_time = time.perf_counter() - start

    def bounds(self, problem: Problem, opt: _opt.GraspOptimizer, sc):
        lo, hi, conflicts = opt._design_bounds(problem, sc)
        lbg, ubg = opt._row_bounds(problem, sc)
        c = problem.constraints
        floor = self._margin_spec.bounds(c, sc.s_ref)[0] / sc.s_ref
        elo = [floor if kind == "margin" else (0.0 if diag else -np.inf) for kind, diag in self._kinds]
        ehi = [np.inf] * len(self._kinds)
        glo, ghi = [0.0] * self._n_eq, [0.0] * self._n_eq
        for spec in self._force_specs:
            a, b = spec.bounds(c, sc.f_ref)
            glo.append(a / sc.f_ref)
            ghi.append(b / sc.f_ref)
        return (np.concatenate([lo, elo]), np.concatenate([hi, ehi]), np.concatenate([lbg, glo]),
                np.concatenate([ubg, ghi]), conflicts)

    def parameters(self, p: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The NLP's parameters: the optimizer's p, then the scenarios U (S <= capacity rows) padded with u = 0."""
        full = np.zeros((self.capacity, U.shape[1] if U.ndim == 2 else 0))
        full[:len(U)] = U
        return np.concatenate([p, full.ravel()])

    def start(self, opt, x_nom0: np.ndarray, p: np.ndarray, lo: np.ndarray) -> np.ndarray:
        """x0: the nominal start (slacks, t, L filled by the optimizer) and, for the scenarios, the deviated s'22
        slacks, a common t0 = min lambda_min - 5 % and the Cholesky factors of M_s - t0 I."""
        x0 = np.concatenate([x_nom0, np.zeros(len(self._kinds))])
        margins = np.asarray(self._margins(x_nom0, p), dtype=float).ravel()
        m_slots = [i for i, (kind, _) in enumerate(self._kinds) if kind == "margin"]
        s_ref = p[opt._p_index["s_ref"]]
        for i, value in zip(m_slots, margins, strict=True):
            floor = lo[self._n_nom_x + i] * 1.5 + 1e-3
            value = value / s_ref
            x0[self._n_nom_x + i] = value if math.isfinite(value) and value > floor else floor
        Ms = np.asarray(self._M(x0, p), dtype=float).reshape(-1, 3, 3)
        M0 = np.asarray(opt._aux(x_nom0, p[:self._n_p])[0], dtype=float)
        allM = np.concatenate([M0[None], Ms])
        allM = 0.5 * (allM + np.swapaxes(allM, 1, 2))
        allM = np.where(np.isfinite(allM), allM, 0.0)
        eig = np.linalg.eigvalsh(allM)
        lam = float(eig[:, 0].min())
        t0 = lam - 0.05 * max(abs(lam), 0.05 * float(np.max(np.abs(eig))), 1e-6)
        x0[opt._x_index["t"]] = t0
        Lc = np.linalg.cholesky(allM[0] - t0 * np.eye(3))
        for i, j in _TRI:
            x0[opt._x_index[f"L{i}{j}"]] = Lc[i, j]
        L_slots = [i for i, (kind, _) in enumerate(self._kinds) if kind == "L"]
        for s in range(self.n_scenarios):
            Lc = np.linalg.cholesky(allM[s + 1] - t0 * np.eye(3))
            for (i, j), slot in zip(_TRI, L_slots[6 * s:6 * s + 6], strict=True):
                x0[self._n_nom_x + slot] = Lc[i, j]
        return x0


_NLPS: dict[tuple, tuple[_opt.GraspOptimizer, _ScenarioNLP]] = {}


def _scenario_nlp(opt: _opt.GraspOptimizer, problem: Problem, box, n_scenarios: int) -> tuple[_ScenarioNLP, float]:
    """The scenario NLP of capacity the next power of two >= max(n_scenarios, 4), built on first use; returns it and
    the build time spent now (s)."""
    capacity = max(4, 1 << max(n_scenarios - 1, 0).bit_length())
    present = tuple(spec.present(problem.constraints) for spec in _FORCE_SPECS)
    key = (id(opt), _modes(problem), tuple(box), capacity, present)
    entry = _NLPS.get(key)
    if entry is not None and entry[0] is opt:
        return entry[1], 0.0
    nlp = _ScenarioNLP(opt, problem, tuple(box), capacity)
    if len(_NLPS) > 16:
        _NLPS.clear()
    _NLPS[key] = (opt, nlp)
    return nlp, nlp.build_time


# -------------------------------------------------------------------------------------------------- result

# -------------------------------------------------------------------------------------------------- solve

def _x_from_result(opt, problem, result: SolveResult, lo, hi, p) -> np.ndarray:
    z = opt._start_designs(problem, lo, hi, 1, 0, result)[0]
    return opt._complete_start(z, p, lo)


def solve_robust(problem: Problem, *, multistart: int | None = None, seed: int | None = None) -> SolveResult:
    """Maximize the worst-case lambda_min(D H D) (N/m) of ``problem`` over its tolerance box (``problem.robust``).

    Returns the :class:`SolveResult` of the returned design (constraints checked at the nominal parameters as
    for any solve) with ``result.robust`` a :class:`RobustResult`. ``multistart``/``seed`` are those of the
    nominal solve that gives the first design.
    """
    t_start = time.perf_counter()
    spec = problem.robust if problem.robust is not None else RobustSpec()
    nominal_problem = replace(problem, robust=None)
    timings: dict[str, float] = {}
    nominal = _opt.solve(nominal_problem, multistart=multistart, seed=seed)
    timings["nominal_solve"] = time.perf_counter() - t_start
    box = tolerance_box(spec, _modes(problem))
    if not nominal.success:
        return nominal
    t0 = time.perf_counter()
    nominal_wc = worst_case(problem, nominal.contacts, box, seed=spec.seed + 1)
    timings["nominal_verification"] = time.perf_counter() - t0
    nominal_design = {"min_eigenvalue": nominal.min_eigenvalue,
                      "worst_case_min_eigenvalue": nominal_wc.min_eigenvalue}
    if not box:
        robust = RobustResult(nominal.min_eigenvalue, nominal.min_eigenvalue, nominal.min_eigenvalue, {}, nominal_wc,
                              0, 0, (), True, nominal_design, {}, time.perf_counter() - t_start, timings,
                              "empty tolerance box: the nominal optimum")
        return replace(nominal, robust=robust)

    opt = _opt._CACHE.get(nominal_problem)
    sc = _opt._scales(nominal_problem)
    p = opt._parameters(nominal_problem, sc)
    lo_n, hi_n, _ = opt._design_bounds(nominal_problem, sc)
    lbg_n, ubg_n = opt._row_bounds(nominal_problem, sc)
    context = _opt._Context(opt, nominal_problem, sc, p, lo_n, hi_n, lbg_n, ubg_n,
                            nominal.seed if nominal.seed is not None else 0, t_start)
    # first scenarios: the worst points of the nominal optimum's search (its vertices, samples, local minima)
    scenarios = [nominal_wc.u] + [np.array(u) for _, u in nominal_wc.refined[1:4]]
    starts = [_x_from_result(opt, nominal_problem, nominal, lo_n, hi_n, p)]
    # round 1 also starts from the problem's own seeded starts (start 0: its initial guess)
    for z in opt._start_designs(nominal_problem, lo_n, hi_n, spec.starts, spec.seed, None):
        try:
            starts.append(opt._complete_start(z, p, lo_n))
        except (np.linalg.LinAlgError, ValueError):
            continue
    history = []
    best = None  # (verified worst, epigraph, x, contacts, locations, run, WorstCase, n_scenarios)
    build_time = solve_time = search_time = 0.0
    converged = False
    rounds = 0
    for round_number in range(1, spec.max_rounds + 1):
        rounds = round_number
        U = _dedupe(scenarios)
        nlp, built = _scenario_nlp(opt, nominal_problem, box, len(U))
        build_time += built
        lo, hi, lbg, ubg, conflicts = nlp.bounds(nominal_problem, opt, sc)
        p_full = nlp.parameters(p, U)
        round_best = None
        for x_nom0 in starts:
            try:
                x0 = nlp.start(opt, x_nom0, p_full, lo)
            except np.linalg.LinAlgError:
                continue
            t1 = time.perf_counter()
            sol = nlp.solver(x0=x0, p=p_full, lbx=lo, ubx=hi, lbg=lbg, ubg=ubg)
            solve_time += time.perf_counter() - t1
            stats = nlp.solver.stats()
            status = _opt.STATUS_TABLE.get(str(stats.get("return_status")), Status.ERROR)
            x = np.asarray(sol["x"], dtype=float).ravel()
            if status not in SUCCESS_STATUSES or not np.all(np.isfinite(x)):
                continue
            value = float(x[opt._x_index["t"]] * sc.s_ref)
            if round_best is None or value > round_best[0]:
                round_best = (value, x, status, sol, stats)
        if round_best is None:
            history.append((math.nan, math.nan, len(U)))
            break
        value, x, status, sol, stats = round_best
        x_nom = x[:len(opt.x_names)]
        contacts, locations, _ = context.contacts(x_nom)
        t1 = time.perf_counter()
        wc = worst_case(problem, contacts, box, seed=spec.seed)
        search_time += time.perf_counter() - t1
        history.append((value, wc.min_eigenvalue, len(U)))
        verified = min(value, wc.min_eigenvalue)
        candidate = (verified, value, x, status, sol, stats, len(U))
        if best is None or verified > best[0]:
            best = candidate
        starts = [x_nom]
        tol = spec.rtol * max(abs(value), 1e-9 * sc.s_ref)
        new = [np.array(u) for lam, u in wc.refined if lam < value - tol]
        if wc.min_eigenvalue < value - tol and not any(np.array_equal(wc.u, u) for u in new):
            new.insert(0, wc.u)
        margin_floor = cons.BY_NAME["sliding_margin"].bounds(problem.constraints, sc.s_ref)[0]
        if wc.sliding_u is not None and wc.min_sliding_margin < margin_floor * (1 - spec.rtol):
            new.append(wc.sliding_u)
        if not new:
            converged = True
            break
        new = [u for u in new if not any(np.max(np.abs(u - v)) <= 1e-9 for v in U)]
        if not new:  # the worst points are scenarios already (e.g. deviations no design can keep valid)
            break
        scenarios = list(U) + new[:4]

    if best is None:
        robust = RobustResult(nominal_wc.min_eigenvalue, nominal.min_eigenvalue, math.nan, nominal_wc.deviation,
                              nominal_wc, 0, rounds, tuple(history), False, nominal_design,
                              _half_widths(box, nominal, problem), time.perf_counter() - t_start, timings,
                              "the scenario NLP failed in every round: the nominal optimum is returned")
        return replace(nominal, robust=robust)
    verified, value, x, status, sol, stats, n_scen = best
    x_nom = x[:len(opt.x_names)]
    n_g = len(opt.g_names)
    M = np.asarray(opt._aux(x_nom, p)[0], dtype=float)
    run = _opt._Run(x_nom, np.asarray(sol["lam_g"], dtype=float).ravel()[:n_g],
                    np.asarray(sol["lam_x"], dtype=float).ravel()[:len(opt.x_names)], status,
                    str(stats.get("return_status")), int(stats.get("iter_count", 0)), solve_time,
                    float(np.linalg.eigvalsh(0.5 * (M + M.T))[0] * sc.s_ref), 0.0, M)
    result = context.finish([run])
    t1 = time.perf_counter()
    check = worst_case(problem, result.contacts, box, seed=spec.seed + 1)
    timings.update(build=build_time, robust_solve=solve_time, search=search_time,
                   verification=time.perf_counter() - t1)
    guaranteed = min(value, check.min_eigenvalue)
    message = "robust optimum"
    margin = problem.constraints.sliding_margin

    def holds_over_box(wc: WorstCase) -> bool:
        return wc.min_force_slack >= -1e-9 * sc.f_ref and (
            math.isnan(wc.min_sliding_margin) or wc.min_sliding_margin >= margin * (1 - spec.rtol))

    if nominal_wc.min_eigenvalue > guaranteed and holds_over_box(nominal_wc):
        message = "the nominal optimum has the better verified worst case: returned"
        result, check, guaranteed = nominal, nominal_wc, nominal_wc.min_eigenvalue
    if not holds_over_box(check):
        message += (f"; NOT every deviation keeps the constraints: smallest force slack {check.min_force_slack:.3g} N,"
                    f" smallest s'22 {check.min_sliding_margin:.3g} N/m (sliding_margin {margin:g} N/m)")
    robust = RobustResult(
        worst_case_min_eigenvalue=guaranteed, nominal_min_eigenvalue=result.min_eigenvalue, epigraph=value,
        worst_deviation=check.deviation, verification=check, n_scenarios=n_scen, rounds=rounds,
        history=tuple(history), converged=converged, nominal_design=nominal_design,
        box=_half_widths(box, result, problem), solve_time=time.perf_counter() - t_start, timings=timings,
        message=message)
    timings_all = dict(result.timings, robust_total=robust.solve_time)
    return replace(result, robust=robust, problem=problem, timings=timings_all)


def _dedupe(scenarios) -> np.ndarray:
    out: list[np.ndarray] = []
    for u in scenarios:
        u = np.asarray(u, dtype=float)
        if not any(np.max(np.abs(u - v)) <= 1e-9 for v in out):
            out.append(u)
    return np.array(out)


def _half_widths(box, result: SolveResult, problem: Problem) -> dict[str, float]:
    values = design_values(result.contacts)
    load = _load_values(problem)
    return {label: abs(v) for label, v in _deviation(box, values, load, np.ones(len(box))).items()}
