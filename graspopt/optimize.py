"""Grasp optimizer: maximize the minimum eigenvalue of the scaled grasp stiffness matrix (IPOPT via CasADi).

Formulation (see docs/optimizer.md). Decision variables, per finger, whatever the :class:`Problem` marks free:
the contact-location parameter t on the shape (contact frame from ``shape.contact_frame(t)``), the stiffness
(s_x, s_y) (N/m), the force (f_x, f_y) in L_f (N; f_y = 0 for sliding fingers, eq. (19)), the stiffness angle
phi (rad); plus an epigraph variable t and a lower-triangular slack L::

    maximize    t
    subject to  P^T (D H D / s_ref - t I) P = L L^T,  diag(L) >= 0  (D H D - t s_ref I is PSD; P a pivot order)
                D (G_e + sum_k G_k) / f_ref = 0                       (equilibrium, eqs. (12), (15)/(21))
                -f_xk >= f_min                                         (pushing, eq. (16))
                |f_yk| <= mu_k (-f_xk)             rolling fingers      (friction cone)
                m_k = s'22,k >= sliding_margin     sliding fingers      (eq. (20))
                sum (s_xk + s_yk) <= stiffness budget, sum -f_xk <= force budget (optional)
                |p_i - p_j| >= min contact distance (optional)
                bounds of every free variable

with ``D = diag(1, 1, 1/L_c)`` (L_c = :func:`graspopt.problem.characteristic_length`), H the grasp stiffness
matrix (rolling (17); sliding (22) corrected: ``H^fr - X X^T / m_k`` with X of (25)). Stiffnesses, the slack
m_k and t are divided by a reference stiffness s_ref, forces by a reference force f_ref.

The NLP (SX graphs, exact Hessian) is built once per problem *structure* (:func:`structure_key`): everything a
study varies (load, bounds, budgets, margins, friction, fixed values, tip curvatures, L_c, scales) is in the
parameter vector p or in the bounds, so :meth:`GraspOptimizer.solve` never rebuilds. :func:`solve` caches
optimizers by structure key.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import os
import threading
import time
import traceback as _tb
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from . import constraints as cons
from . import degeneracy
from .checks import (  # noqa: F401 - ConstraintRow re-exported
    ACTIVE_RTOL,
    FEASIBILITY_RTOL,
    ConstraintRow,
    _diagnosis,
    _row,
    _row_tuples,
    constraint_rows,
)
from .conventions import SUCCESS_STATUSES, Status, scaling_diagonal
from .eigen import symmetric_eigen
from .fastcalls import Buffered as _Buffered
from .fastcalls import cholesky as _cholesky
from .fastcalls import dm_matrix as _dm_matrix
from .fastcalls import dm_values as _dm_values
from .fastcalls import eigvalsh as _eigvalsh
from .fastcalls import lstsq as _lstsq
from .keypaths import format_path
from .mechanics import (
    ContactParameters,
    _load_sums,
    _w_columns,
    contact_parameters,
    contact_terms,
    friction_direction_terms,
    grasp_gradient_hessian,
    load_terms,
    sliding_margin,
)
from .model import Contact, GraspInputError
from .multistart import BEST_RTOL, DEFAULT_SQP, IDENTITY_ORDER, Search, SQPOptions, make_plan, pivot_order
from .problem import Problem
from .result import MultistartSummary, SolveResult
from .structure import (  # noqa: F401 - re-exported (tests, certify, benchmarks)
    _ROW_MAKING,
    _SIZE_FIELDS,
    FingerStructure,
    StructureError,
    _describe_key_difference,
    _finger_structure,
    _location_bounds,
    _parametric_shape,
    _piece_offset,
    _Scales,
    _scales,
    _shape_sizes,
    _XSlot,
    structure_key,
)
from .version import __version__

__all__ = [
    "GraspOptimizer",
    "PendingSolve",
    "solve",
    "optimizer_for",
    "structure_key",
    "STATUS_TABLE",
    "constraint_rows",
    "clear_cache",
    "StructureError",
    "FEASIBILITY_RTOL",
]

#: IPOPT ``return_status`` -> graspopt status. Anything not listed maps to "error".
STATUS_TABLE: dict[str, Status] = {
    "Solve_Succeeded": Status.OPTIMAL,
    "Solved_To_Acceptable_Level": Status.ACCEPTABLE,
    "Feasible_Point_Found": Status.ACCEPTABLE,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_CpuTime_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_WallTime_Exceeded": Status.ITERATION_LIMIT,
    "Restoration_Failed": Status.ERROR,
    "Search_Direction_Becomes_Too_Small": Status.ERROR,
    "Diverging_Iterates": Status.ERROR,
    "User_Requested_Stop": Status.ERROR,
    "Error_In_Step_Computation": Status.ERROR,
    "Not_Enough_Degrees_Of_Freedom": Status.ERROR,
    "Invalid_Problem_Definition": Status.ERROR,
    "Invalid_Option": Status.ERROR,
    "Invalid_Number_Detected": Status.ERROR,
    "Unrecoverable_Exception": Status.ERROR,
    "NonIpopt_Exception_Thrown": Status.ERROR,
    "Insufficient_Memory": Status.ERROR,
    "Internal_Error": Status.ERROR,
}

_TRI = ((0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2))
_EYE3 = np.eye(3)
_EYE3.setflags(write=False)
_IDENTITY_ORDER = IDENTITY_ORDER
#: IPOPT reads an options file ``ipopt.opt`` from the working directory as a solver is made, unless told not to: a
#: stray file there would change graspopt's solves silently (an option graspopt does not set, such as
#: ``hessian_approximation``: the flagship then takes ~200 iterations instead of ~21).
IPOPT_NO_OPTIONS_FILE = {"ipopt.option_file_name": ""}
#: IPOPT options of a warm start from a converged point of another method (see GraspOptimizer.warm_solver)
_WARM = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-6, "ipopt.warm_start_bound_push": 1e-9,
         "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.warm_start_slack_bound_push": 1e-9}
#: IPOPT options of the verification of a point refined by Newton steps on its KKT system (see
#: GraspOptimizer.confirm_solver): no iteration, only IPOPT's convergence test at the given point and multipliers;
#: bound pushes of 1e-12 (with the warm polish's 1e-9 IPOPT refused all 132 refined flagship-sweep points, 1e-12: 2)
_CONFIRM = {**_WARM, "ipopt.max_iter": 0, "ipopt.warm_start_bound_push": 1e-12,
            "ipopt.warm_start_mult_bound_push": 1e-12, "ipopt.warm_start_slack_bound_push": 1e-12}
_pivot_order = pivot_order


def _symbolic_shape(shape, p: _Slots):
    """A copy of a parametric shape whose size fields are SX parameters (validation bypassed on purpose)."""
    if shape is None or not _parametric_shape(shape):
        return shape
    proxy = object.__new__(type(shape))
    for f in dataclasses.fields(shape):
        object.__setattr__(proxy, f.name, getattr(shape, f.name))
    for name in _SIZE_FIELDS[shape.kind]:
        value = getattr(shape, name)
        if isinstance(value, (tuple, list)):
            object.__setattr__(proxy, name, tuple(p.add(f"shape.{name}{i}") for i in range(len(value))))
        else:
            object.__setattr__(proxy, name, p.add(f"shape.{name}"))
    return proxy


# -------------------------------------------------------------------------------------------- NLP builder

class _Slots:
    """Named scalar SX symbols stacked into one vector."""

    def __init__(self) -> None:
        self.names: list[str] = []
        self.syms: list[ca.SX] = []

    def add(self, name: str) -> ca.SX:
        sym = ca.SX.sym(name)
        self.names.append(name)
        self.syms.append(sym)
        return sym

    def vector(self) -> ca.SX:
        return ca.vertcat(*self.syms) if self.syms else ca.SX(0, 1)

    def index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}


@dataclass(frozen=True)
class _Row:
    """One NLP row: a piece of a declared constraint (``spec``), a slack's tie ``(slack - value) / ref = 0``, or
    an entry of the epigraph ``sdp``."""

    name: str
    group: str
    kind: str  # "spec", "slack" or "sdp"
    spec: cons.ConstraintSpec | None = None


class _FingerData(NamedTuple):
    """The finger data a constraint expression reads besides the contact parameters (friction may be symbolic)."""

    friction: Any


def _depends(expr, x) -> bool:
    return bool(ca.depends_on(expr, x)) if x.numel() else False


class GraspOptimizer:
    """The max-min-eigenvalue NLP of one problem structure, built once and re-solved with new numbers.

    ``GraspOptimizer(problem)`` builds the CasADi/IPOPT NLP (SX, exact Hessian). :meth:`solve` accepts any
    problem with the same :func:`structure_key` and raises :class:`StructureError` otherwise.

    Attributes:
        key: the structure key.
        build_time: wall time (s) of the NLP construction.
        x_names, p_names, g_names: names of the NLP's variables, parameters and constraint rows.
    """

    def __init__(self, problem: Problem) -> None:
        if not isinstance(problem, Problem):
            raise TypeError(f"GraspOptimizer needs a graspopt.problem.Problem, got {type(problem).__name__}")
        start = time.perf_counter()
        self.key = structure_key(problem)
        self._n = len(problem.fingers)
        self._tags = tuple(format_path("fingers", k) for k in range(self._n))  # "fingers[k]"
        self._matched: tuple | None = None  # (fingers, shape, constraints, solver) of the last problem that matched
        self._structure = tuple(_finger_structure(f) for f in problem.fingers)
        self._build(problem)
        self.build_time = time.perf_counter() - start

    # ---- construction
    def _build(self, problem: Problem) -> None:
        x, p = _Slots(), _Slots()
        s_ref, f_ref, L_c = p.add("s_ref"), p.add("f_ref"), p.add("L_c")
        load = [p.add(n) for n in ("load.force_x", "load.force_y", "load.point_x", "load.point_y", "load.moment")]
        G_e, H_e = load_terms(*load)
        G = [G_e[i] for i in range(3)]
        H = [[H_e[i][j] for j in range(3)] for i in range(3)]
        finger_values: list[ContactParameters] = []
        locations = []
        margin_exprs = []  # per sliding finger: s'22 expression (N/m)
        rows: list[_Row] = []
        g: list[ca.SX] = []
        self._x_kind: list[_XSlot] = []
        refs = {"force": f_ref, "stiffness": s_ref, "length": L_c}
        c = problem.constraints

        def free(name, kind, k, comp=0):
            self._x_kind.append(_XSlot(kind, k, comp))
            return x.add(name)

        def add_rows(spec, values, prefix):
            ref = refs[spec.reference] ** (2 if spec.squared else 1)
            for label, value in zip(spec.labels, values, strict=True):
                rows.append(_Row(f"{prefix}{label}", spec.name, "spec", spec))
                g.append(value / ref)

        positions = []
        self._slack_specs: list[cons.ConstraintSpec] = []
        shape = _symbolic_shape(problem.shape, p)
        for k, finger in enumerate(problem.fingers):
            loc_mode, s_free, f_free, a_free, mode = self._structure[k]
            free_kinds = self._structure[k].free_kinds
            tag = format_path("fingers", k)
            t_loc = ca.SX(math.nan)
            if loc_mode == "frame":
                px, py, theta, kappa_o = (p.add(f"{tag}.{n}") for n in ("px", "py", "theta", "kappa_o"))
            else:
                t_loc = free(f"{tag}.location", "location", k) if loc_mode == "free" else p.add(f"{tag}.location")
                if loc_mode == "free" and getattr(shape, "is_piecewise", False):
                    # a free location stays in one piece: that piece's own (smooth) expression
                    offset = p.add(f"{tag}.location_offset")
                    geo = shape.piece_expression(shape.piece_index(finger.location.value[0]), t_loc - offset)
                    position, theta, kappa_o = geo.point, geo.normal_angle + math.pi, geo.curvature
                else:
                    position, theta, kappa_o = shape.contact_frame(t_loc)
                px, py = position[0], position[1]
            positions.append((px, py))
            kappa_f = p.add(f"{tag}.tip_curvature")
            mu = p.add(f"{tag}.friction")
            if s_free:
                sx = free(f"{tag}.stiffness_x", "stiffness", k, 0) * s_ref
                sy = free(f"{tag}.stiffness_y", "stiffness", k, 1) * s_ref
            else:
                sx, sy = p.add(f"{tag}.stiffness_x"), p.add(f"{tag}.stiffness_y")
            if f_free:
                fx = free(f"{tag}.force_x", "force", k, 0) * f_ref
                fy = free(f"{tag}.force_y", "force", k, 1) * f_ref if mode == "rolling" else ca.SX(0)
            else:
                fx = p.add(f"{tag}.force_x")
                fy = p.add(f"{tag}.force_y") if mode == "rolling" else ca.SX(0)
            phi = free(f"{tag}.stiffness_angle", "angle", k) if a_free else p.add(f"{tag}.stiffness_angle")
            v = ContactParameters(px, py, theta, kappa_o, kappa_f, sx, sy, phi, fx, fy)
            Gk, Hk = contact_terms(*v, sliding=False)
            # the finger's declared constraints; those that no free variable changes are checked before solving,
            # those that are bounds of one free variable are its bounds (see _design_bounds)
            slacks = {}
            for spec in cons.CONSTRAINTS:
                if spec.scope != cons.FINGER or not (spec.present(c) and cons.applies(spec, finger)):
                    continue
                if not spec.changes_with & free_kinds:
                    continue
                if spec.variable_bound is not None:
                    continue  # a bound of the (free) variable
                values = spec.pieces(v, _FingerData(mu))
                if spec.nlp_slack:
                    ref = refs[spec.reference]
                    slacks[spec.name] = slack = free(f"{tag}.{spec.name}", "slack", k) * ref
                    self._slack_specs.append(spec)
                    rows.append(_Row(f"{tag}.{spec.name}", spec.name, "slack", spec))
                    g.append((slack - values[0]) / ref)
                else:
                    add_rows(spec, values, f"{tag}.{spec.name}")
            if mode == "sliding":
                (s22,) = cons.BY_NAME["sliding_margin"].pieces(v, finger)
                X = friction_direction_terms(px, py, theta, kappa_o, kappa_f, sx, sy, phi, fx)
                margin_exprs.append(s22)
                m = slacks.get("sliding_margin", s22)
                Hk = [[Hk[i][j] - X[i] * X[j] / m for j in range(3)] for i in range(3)]
            for i in range(3):
                G[i] = G[i] + Gk[i]
                for j in range(3):
                    H[i][j] = H[i][j] + Hk[i][j]
            finger_values.append(v)
            locations.append(t_loc)

        xs_design = x.vector()
        any_free = frozenset().union(*(s.free_kinds for s in self._structure))
        constant = set()  # constraints no free variable can change: checked before solving
        for spec in cons.CONSTRAINTS:
            if not spec.present(c) or spec.scope == cons.FINGER:
                continue
            if spec.scope == cons.GRASP:  # equilibrium: the rows that depend on a design variable
                for label, value in zip(spec.labels, spec.pieces(G, L_c, refs[spec.reference]), strict=True):
                    if _depends(value, xs_design):  # pieces of the GRASP scope are already divided by the reference
                        rows.append(_Row(f"{spec.name}{label}", spec.name, "spec", spec))
                        g.append(value)
                    else:
                        constant.add(f"{spec.name}{label}")
            elif spec.scope == cons.TOTAL:
                if not spec.changes_with & any_free:
                    constant.add(spec.name)
                    continue
                total = [0] * len(spec.labels)
                for v, finger in zip(finger_values, problem.fingers, strict=True):
                    if cons.applies(spec, finger):
                        total = [a + b for a, b in zip(total, spec.pieces(v, _FingerData(0.0)), strict=True)]
                add_rows(spec, total, spec.name)
            elif spec.scope == cons.PAIR:
                for i in range(self._n):
                    for j in range(i + 1, self._n):
                        kinds = self._structure[i].free_kinds | self._structure[j].free_kinds
                        if spec.changes_with & kinds:
                            add_rows(spec, spec.pieces(positions[i], positions[j]), f"{spec.name}.{i}-{j}")
                        else:
                            constant.add(f"{spec.name}.{i}-{j}")
        for k, (structure, finger) in enumerate(zip(self._structure, problem.fingers, strict=True)):
            for spec in cons.CONSTRAINTS:
                # all finger constraints, present or not: presence of a variable bound is not part of the structure
                if spec.scope == cons.FINGER and cons.applies(spec, finger) and not (
                        spec.changes_with & structure.free_kinds):
                    constant.add(f"fingers[{k}].{spec.name}")
        self._constant_rows = frozenset(constant)

        # epigraph: D H D / s_ref - t I = P L L^T P^T (P: the pivot order, see _solver_for); rows "sdp.ab" are
        # always the lower-triangle entries (a, b) of M itself, whatever the order
        t = free("t", "t", None)
        Lsym = {}
        for i, j in _TRI:
            Lsym[i, j] = free(f"L{i}{j}", "L", None, 3 * i + j)
        D = scaling_diagonal(L_c)
        M = [[H[i][j] * D[i] * D[j] / s_ref for j in range(3)] for i in range(3)]
        for i, j in _TRI:
            rows.append(_Row(f"sdp.{i}{j}", "sdp", "sdp"))

        xv, pv = x.vector(), p.vector()
        self._nlp_parts = (xv, pv, t, tuple(g), M, Lsym)
        gv = ca.vertcat(*g, *self._epigraph_rows(_IDENTITY_ORDER))
        self.x_names, self.p_names = tuple(x.names), tuple(p.names)
        self.g_names = tuple(r.name for r in rows)
        self._rows = tuple(rows)
        self._x_index, self._p_index = x.index(), p.index()
        opts = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.tol": problem.solver.tol,
            "ipopt.max_iter": problem.solver.max_iter,
            "error_on_fail": False,
            # IPOPT relaxes every bound by 1e-8 relative by default; 1e-10 keeps the returned point feasible
            # relative to small bounds (a friction cone at f_min) at no measured cost in robustness or speed.
            "ipopt.bound_relax_factor": 1e-10,
            # no residual check / iterative refinement of the KKT solves: 8-10 % faster, same iterates measured
            "ipopt.fast_step_computation": "yes",
            **IPOPT_NO_OPTIONS_FILE,
        }
        self._opts = opts
        self._solver = self._make_solver(_IDENTITY_ORDER)
        self._solvers: dict[tuple[int, ...], ca.Function] = {}  # other pivot orders, built on first use
        self.order_build_time = 0.0
        Mm = ca.vertcat(*[ca.horzcat(*row) for row in M])
        margins = ca.vertcat(*margin_exprs) if margin_exprs else ca.SX(0, 1)
        self._aux = ca.Function("aux", [xv, pv], [Mm, margins, gv], ["x", "p"], ["M", "margins", "g"])
        # M alone, for the per-start and per-run evaluations (called with DMs, see _Context)
        self._aux_M = ca.Function("aux_M", [xv, pv], [Mm], ["x", "p"], ["M"])
        # complete_start's margin slacks and M in one call: each slack = s'22 / s_ref where that is above
        # 1.5 lo + 1e-3 and finite, else that floor (the same floating-point operations as in Python)
        lov = ca.SX.sym("lo", xv.numel())
        slack_idx = [i for i, slot in enumerate(self._x_kind) if slot.kind == "slack"]
        sliding_pos = {k: j for j, k in enumerate(k for k, s in enumerate(self._structure) if s.mode == "sliding")}
        filled = [xv[i] for i in range(xv.numel())]
        for i in slack_idx:
            value = margins[sliding_pos[self._x_kind[i].finger]] / s_ref
            floor = lov[i] * 1.5 + 1e-3
            filled[i] = ca.if_else(ca.logic_and(value > floor, value < ca.inf), value, floor)
        slack_syms = ca.vertcat(*[xv[i] for i in slack_idx]) if slack_idx else ca.SX(0, 1)
        slack_vals = ca.vertcat(*[filled[i] for i in slack_idx]) if slack_idx else ca.SX(0, 1)
        M_filled = ca.substitute(Mm, slack_syms, slack_vals) if slack_idx else Mm
        self._start_point = ca.Function("start_point", [xv, pv, lov], [ca.vertcat(*filled), M_filled],
                                        ["x", "p", "lo"], ["x0", "M"])
        values = ca.vertcat(*[ca.horzcat(*v, t_loc) for v, t_loc in zip(finger_values, locations, strict=True)])
        self._unpack = ca.Function("unpack", [xv, pv], [values], ["x", "p"], ["values"])
        self._sliding = tuple(k for k, s in enumerate(self._structure) if s.mode == "sliding")
        self._sqp_solvers: dict[tuple, ca.Function] = {}
        #: per finger (finger, x index of its free location or None)
        self.location_slots = tuple((k, self._x_index.get(f"fingers[{k}].location")) for k in range(self._n))
        #: True for the design entries of x (location, stiffness, force, angle), False for slacks, t and L
        self.design_mask = np.array([slot.kind in ("location", "stiffness", "force", "angle")
                                     for slot in self._x_kind])
        # complete_start's slots: per margin slack (x index, index into the margins output), t and L
        self._margin_slots = tuple((i, sliding_pos[slot.finger]) for i, slot in enumerate(self._x_kind)
                                   if slot.kind == "slack")
        self._t_slot = self._x_index["t"]
        self._L_slots = np.array([self._x_index[f"L{i}{j}"] for i, j in _TRI])
        self._L_rows, self._L_cols = np.array([i for i, _ in _TRI]), np.array([j for _, j in _TRI])
        self._s_ref_slot = self._p_index["s_ref"]
        self._design_slots = [i for i, slot in enumerate(self._x_kind) if slot.kind in ("location", "stiffness",
                                                                                          "force", "angle")]
        self._bound_names = tuple(f"bound:{n}" for n in self.x_names)  # multiplier names of the bounds
        self._dm_cache: dict[str, tuple[bytes, ca.DM]] = {}  # the last DM per solver input (bounds, p)
        self._p_dm: tuple[np.ndarray | None, ca.DM | None] = (None, None)  # the last call's p and its DM
        self._order_index: dict[tuple[int, ...], tuple] = {}  # np.ix_(order, order) per pivot order
        self._lo_dm: tuple[np.ndarray | None, ca.DM | None] = (None, None)  # and its lower bounds of x
        self._buffers: dict[int, tuple] = {}  # id(Function) -> (Function, its _Buffered or None), see _buffered

    def _epigraph_rows(self, order: tuple[int, ...]) -> list:
        """Rows ``M_ab - t delta_ab - (L L^T)_{ij}`` for (a, b) in M's lower triangle, i = pos(a), j = pos(b).

        ``order`` lists M's indices in factorization order: ``M[order][:, order] - t I = L L^T``.
        """
        _, _, t, _, M, Lsym = self._nlp_parts
        pos = {a: i for i, a in enumerate(order)}
        rows = []
        for a, b in _TRI:
            i, j = max(pos[a], pos[b]), min(pos[a], pos[b])
            llt = sum(Lsym[i, k] * Lsym[j, k] for k in range(j + 1))
            rows.append(M[a][b] - (t if a == b else 0) - llt)
        return rows

    def _make_solver(self, order: tuple[int, ...]) -> ca.Function:
        xv, pv, t, g, _, _ = self._nlp_parts
        # common-subexpression elimination: ~10 % fewer SX instructions in g, J_g and the Hessian
        gv = ca.cse(ca.vertcat(*g, *self._epigraph_rows(order)))
        return ca.nlpsol("graspopt", "ipopt", {"x": xv, "p": pv, "f": -t, "g": gv}, self._opts)

    def _solver_for(self, order: tuple[int, ...]) -> ca.Function:
        """The IPOPT solver whose Cholesky slack factorizes M in pivot ``order`` (others built on first use, ~5 ms)."""
        if order == _IDENTITY_ORDER:
            return self._solver
        solver = self._solvers.get(order)
        if solver is None:
            start = time.perf_counter()
            solver = self._solvers[order] = self._make_solver(order)
            self.order_build_time += time.perf_counter() - start
        return solver

    def sqp_solver(self, order: tuple[int, ...] = _IDENTITY_ORDER, options: SQPOptions = DEFAULT_SQP) -> ca.Function:
        """The fast method (``sqpmethod``, :class:`graspopt.multistart.SQPOptions`) on the same NLP as IPOPT's
        solver in pivot ``order`` (built on first use, cached per order and options)."""
        key = (tuple(order), options)
        solver = self._sqp_solvers.get(key)
        if solver is None:
            start = time.perf_counter()
            xv, pv, t, g, _, _ = self._nlp_parts
            gv = ca.cse(ca.vertcat(*g, *self._epigraph_rows(tuple(order))))
            solver = self._sqp_solvers[key] = ca.nlpsol("graspopt_sqp", "sqpmethod",
                                                        {"x": xv, "p": pv, "f": -t, "g": gv},
                                                        options.nlpsol_options())
            self.order_build_time += time.perf_counter() - start
        return solver

    def ipopt_solver(self, order: tuple[int, ...] = _IDENTITY_ORDER) -> ca.Function:
        """The IPOPT solver of pivot ``order`` (the interface :mod:`graspopt.multistart` runs starts through)."""
        return self._solver_for(order)

    def complete_start(self, z: np.ndarray, p: np.ndarray, lo: np.ndarray,
                       order: tuple[int, ...] = _IDENTITY_ORDER) -> np.ndarray:
        """A start design ``z`` completed into an NLP point (slacks, t0, L0; see :meth:`_complete_start`)."""
        return self._complete_start(z, p, lo, order)

    def warm_solver(self, order: tuple[int, ...] = _IDENTITY_ORDER) -> ca.Function:
        """IPOPT in pivot ``order`` for warm starts (primal point and multipliers given): the optimizer's options
        with ``warm_start_init_point`` and barrier parameter and bound pushes small, so IPOPT stays in the basin
        of the given point (built on first use)."""
        return self._ipopt_variant("warm", order, _WARM)

    def confirm_solver(self, order: tuple[int, ...] = _IDENTITY_ORDER) -> ca.Function:
        """IPOPT in pivot ``order`` with no iteration allowed (``max_iter`` 0, warm start, bound pushes 1e-12):
        "optimal" exactly when the given point and multipliers pass IPOPT's own convergence test (``tol`` on the
        scaled KKT error, as at the end of any IPOPT run), otherwise "iteration_limit" (built on first use)."""
        return self._ipopt_variant("confirm", order, _CONFIRM)

    def _ipopt_variant(self, name: str, order: tuple[int, ...], options: dict) -> ca.Function:
        """IPOPT on the NLP in pivot ``order`` with the optimizer's options updated by ``options`` (built on first
        use, cached per ``name`` and order; its build time counted in ``order_build_time``)."""
        key = (name, tuple(order))
        solver = self._sqp_solvers.get(key)
        if solver is None:
            start = time.perf_counter()
            xv, pv, t, g, _, _ = self._nlp_parts
            gv = ca.cse(ca.vertcat(*g, *self._epigraph_rows(tuple(order))))
            nlp = {"x": xv, "p": pv, "f": -t, "g": gv}
            solver = self._sqp_solvers[key] = ca.nlpsol(f"graspopt_{name}", "ipopt", nlp, {**self._opts, **options})
            self.order_build_time += time.perf_counter() - start
        return solver

    def kkt_values(self, x: np.ndarray, p: np.ndarray, lam_g: np.ndarray,
                   order: tuple[int, ...] = _IDENTITY_ORDER) -> tuple[np.ndarray, ...]:
        """The NLP's KKT terms at ``x`` with constraint multipliers ``lam_g`` (CasADi's signs: the Lagrangian is
        f + lam_g' g + lam_x' x) in pivot ``order``: (g, J = dg/dx, grad f, Hessian of f + lam_g' g), dense arrays
        in scaled NLP units (the functions are built on first use per order, buffered)."""
        key = ("kkt", tuple(order))
        function = self._sqp_solvers.get(key)
        if function is None:
            start = time.perf_counter()
            xv, pv, t, g, _, _ = self._nlp_parts
            gv = ca.vertcat(*g, *self._epigraph_rows(tuple(order)))
            lam = ca.SX.sym("lam_g", gv.shape[0])
            f = -t
            hess = ca.hessian(f + ca.dot(lam, gv), xv)[0]
            function = self._sqp_solvers[key] = ca.Function(
                "graspopt_kkt", [xv, pv, lam], [ca.densify(gv), ca.densify(ca.jacobian(gv, xv)),
                                                 ca.densify(ca.gradient(f, xv)), ca.densify(hess)],
                ["x", "p", "lam_g"], ["g", "J", "grad_f", "H"])
            self.order_build_time += time.perf_counter() - start
        n, m = len(x), len(lam_g)
        buffered = self._buffered(function)
        if buffered is not None:
            inputs, out = buffered.inputs, buffered.outputs
            inputs["x"][:], inputs["p"][:], inputs["lam_g"][:] = x, p, lam_g
            if buffered():  # the outputs are column-major
                return (out["g"].copy(), out["J"].reshape(n, m).T.copy(), out["grad_f"].copy(),
                        out["H"].reshape(n, n).T.copy())
        res = function.call({"x": ca.DM(x), "p": ca.DM(p), "lam_g": ca.DM(lam_g)})
        # C-ordered like the buffered outputs: the products with them then round the same
        return (_dm_values(res["g"]), _dm_matrix(res["J"]).copy(), _dm_values(res["grad_f"]),
                _dm_matrix(res["H"]).copy())

    # ---- numbers of one problem
    def _check_structure(self, problem: Problem) -> None:
        if not isinstance(problem, Problem):
            raise TypeError(f"expected a graspopt.problem.Problem, got {type(problem).__name__}")
        # structure_key reads only these (frozen) fields: the same objects as at the last match, the same key
        parts = (problem.fingers, problem.shape, problem.constraints, problem.solver)
        last = self._matched
        if last is not None and all(a is b for a, b in zip(parts, last, strict=True)):
            return
        key = structure_key(problem)
        if key == self.key:
            self._matched = parts
        if key != self.key:
            raise StructureError(
                "problem structure differs from the optimizer's (" + _describe_key_difference(key, self.key)
                + "); build a new GraspOptimizer(problem) or use graspopt.solve")

    def _parameters(self, problem: Problem, sc: _Scales) -> np.ndarray:
        load = problem.load
        values = {"s_ref": sc.s_ref, "f_ref": sc.f_ref, "L_c": sc.L_c,
                  "load.force_x": load.force[0], "load.force_y": load.force[1],
                  "load.point_x": load.point[0], "load.point_y": load.point[1], "load.moment": load.moment}
        for k, (tag, finger) in enumerate(zip(self._tags, problem.fingers, strict=True)):
            if finger.frame is not None:
                (px, py), theta, kappa_o = finger.frame
                values.update({f"{tag}.px": px, f"{tag}.py": py, f"{tag}.theta": theta, f"{tag}.kappa_o": kappa_o})
            else:
                values[f"{tag}.location"] = finger.location.value[0]
                if finger.location.is_free and getattr(problem.shape, "is_piecewise", False):
                    values[f"{tag}.location_offset"] = _piece_offset(problem, k)
            values[f"{tag}.tip_curvature"] = finger.tip_curvature
            values[f"{tag}.friction"] = finger.friction
            values[f"{tag}.stiffness_x"], values[f"{tag}.stiffness_y"] = finger.stiffness.value
            values[f"{tag}.force_x"], values[f"{tag}.force_y"] = finger.force.value
            values[f"{tag}.stiffness_angle"] = finger.stiffness_angle.value[0]
        if problem.shape is not None and _parametric_shape(problem.shape):
            values.update(_shape_sizes(problem.shape))
        return np.array([values[name] for name in self.p_names], dtype=float)  # p_names: in index order

    def _design_bounds(self, problem: Problem, sc: _Scales):
        """Scaled bounds (lo, hi) per x entry: the variables' own bounds intersected with the declared constraints
        that bound one variable (:func:`graspopt.constraints.variable_bounds`), and the slacks' bounds."""
        lo, hi, conflicts, _ = self._design_bounds_forces(problem, sc)
        return lo, hi, conflicts

    def _design_bounds_forces(self, problem: Problem, sc: _Scales):
        """:meth:`_design_bounds` and the physical bounds (N) of each free force component, {(finger, comp):
        (lower, upper)} (the equilibrium polish reads them)."""
        forces = {}
        c = problem.constraints
        refs = {"force": sc.f_ref, "stiffness": sc.s_ref, "length": sc.L_c}
        n = len(self.x_names)
        lo, hi = [-math.inf] * n, [math.inf] * n  # filled as floats, one array each at the end
        conflicts = []
        slack_specs = iter(self._slack_specs)
        fingers, s_ref, f_ref = problem.fingers, sc.s_ref, sc.f_ref
        for i, (kind, k, comp) in enumerate(self._x_kind):
            if k is None:
                if kind == "L" and comp in (0, 4, 8):
                    lo[i] = 0.0
                continue
            if kind == "location":
                a, b = _location_bounds(problem, k)
            elif kind == "stiffness":
                a, b = cons.variable_bounds(fingers[k], c, ("stiffness_x", "stiffness_y")[comp], s_ref)
                a, b = a / s_ref, b / s_ref
            elif kind == "force":
                a, b = forces[k, comp] = cons.variable_bounds(fingers[k], c, ("force_x", "force_y")[comp], f_ref)
                a, b = a / f_ref, b / f_ref
            elif kind == "angle":
                a, b = cons.variable_bounds(fingers[k], c, "stiffness_angle")
            elif kind == "slack":
                spec = next(slack_specs)
                ref = refs[spec.reference]
                a, b = spec.bounds(c, ref)
                a, b = a / ref, b / ref
            else:
                continue
            lo[i], hi[i] = a, b = float(a), float(b)  # as the array stores them
            if a > b:
                conflicts.append(f"{self.x_names[i]}: lower {a:.6g} > upper {b:.6g} (scaled)")
        lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
        return lo, hi, conflicts, forces

    def _row_bounds(self, problem: Problem, sc: _Scales):
        """Scaled bounds of the NLP rows: those of the declared constraints; 0 for slack ties and the epigraph."""
        c = problem.constraints
        refs = {"force": sc.f_ref, "stiffness": sc.s_ref, "length": sc.L_c}
        lbg, ubg = np.zeros(len(self._rows)), np.zeros(len(self._rows))
        for i, row in enumerate(self._rows):
            if row.kind != "spec":
                continue
            spec = row.spec
            ref = refs[spec.reference] ** (2 if spec.squared else 1)
            a, b = spec.bounds(c, refs[spec.reference])
            lbg[i], ubg[i] = a / ref, b / ref
        return lbg, ubg

    def _start_designs(self, problem: Problem, lo, hi, n_starts: int, seed: int, warm_start):
        """Design part of x0 (scaled) for every start: start 0 = the problem's values (or the warm start)."""
        return self._start_stream(problem, lo, hi, seed, warm_start)(n_starts)

    def _start_stream(self, problem: Problem, lo, hi, seed: int, warm_start, sc: _Scales | None = None):
        """``take(n)``: the first n start designs (scaled), drawn on demand from one seeded stream (start 0 = the
        problem's values or the warm start, then uniform over the bounds), so longer searches extend shorter ones."""
        sc = _scales(problem) if sc is None else sc
        design = self._design_slots
        base = [0.0] * len(self.x_names)
        lo_list, hi_list = lo.tolist(), hi.tolist()
        values_of = {}  # per finger (location, stiffness, force, angle) of start 0
        for i in design:
            kind, k, comp = self._x_kind[i]
            values = values_of.get(k)
            if values is None:
                finger = problem.fingers[k]
                if warm_start is not None:
                    contact = warm_start.contacts[k]
                    values = (warm_start.locations[k], contact.stiffness, contact.force, contact.stiffness_angle)
                else:
                    values = (None if finger.location is None else finger.location.value[0], finger.stiffness.value,
                              finger.force.value, finger.stiffness_angle.value[0])
                values_of[k] = values
            location, stiffness, force, angle = values
            if kind == "location":
                value = location
            elif kind == "stiffness":
                value = stiffness[comp] / sc.s_ref
            elif kind == "force":
                value = force[comp] / sc.f_ref
            else:
                value = angle
            base[i] = min(max(value, lo_list[i]), hi_list[i])
        base = np.array(base, dtype=float)
        starts = [base]
        rng = []  # the seeded generator, made on the first draw (start 0 needs none)

        def take(n: int) -> list[np.ndarray]:
            # rows of len(design) uniforms drawn in order: the same stream as one draw per start
            if n > len(starts):
                if not rng:
                    rng.append(np.random.default_rng(seed))
                u = rng[0].random((n - len(starts), len(design)))
                z = np.tile(base, (len(u), 1))
                z[:, design] = lo[design] + u * (hi[design] - lo[design])
                starts.extend(z)
            return starts[:n]

        return take

    def _complete_start(self, z: np.ndarray, p: np.ndarray, lo: np.ndarray,
                        order: tuple[int, ...] = _IDENTITY_ORDER) -> np.ndarray:
        """Fill the margin slacks, t0 = lambda_min(M0) - 5 % and L0 = chol((M0 - t0 I)[order, order]) into a start."""
        if self._margin_slots:
            buffered = self._buffered(self._start_point)
            if buffered is not None:
                inputs = buffered.inputs
                inputs["x"][:], inputs["p"][:], inputs["lo"][:] = z, p, lo
            if buffered is not None and buffered():
                x0, M0 = buffered.outputs["x0"].copy(), buffered.outputs["M"].reshape(3, 3).T.copy()
            else:
                p_dm = self._dm_of_p(p)
                last, lo_dm = self._lo_dm
                out = self._start_point.call({"x": ca.DM(z), "p": p_dm, "lo": lo_dm if lo is last else ca.DM(lo)})
                x0, M0 = _dm_values(out["x0"]), _dm_matrix(out["M"])
        else:
            x0 = z.copy()
            M0 = self._M_at(x0, p)
        M0 = 0.5 * (M0 + M0.T)
        if not np.isfinite(M0).all():
            M0 = np.eye(3)
        eig = _eigvalsh(M0).tolist()  # finite (M0 is): np.abs(eig).max() is the largest abs
        lam = eig[0]
        t0 = lam - 0.05 * max(abs(lam), 0.05 * max(abs(e) for e in eig), 1e-6)
        index = self._order_index.get(order)
        if index is None:
            index = self._order_index[order] = np.ix_(order, order)
        Lc = _cholesky((M0 - t0 * _EYE3)[index])
        x0[self._t_slot] = t0
        x0[self._L_slots] = Lc[self._L_rows, self._L_cols]
        return x0

    def _buffered(self, function) -> _Buffered | None:
        """The buffered evaluation of ``function`` (made on first use, kept per Function; None where it does not
        apply: see :meth:`_Buffered.applicable`). Not for concurrent use from several threads."""
        hit = self._buffers.get(id(function))
        if hit is not None and hit[0] is function:
            return hit[1]
        buffered = _Buffered(function) if _Buffered.applicable(function) else None
        self._buffers[id(function)] = (function, buffered)
        return buffered

    def _M_at(self, x: np.ndarray, p: np.ndarray, x_dm: ca.DM | None = None) -> np.ndarray:
        """M = D H D / s_ref at the NLP point ``x`` (``_aux_M``, buffered where it applies; ``x_dm``: x as a DM)."""
        buffered = self._buffered(self._aux_M)
        if buffered is not None:
            buffered.inputs["x"][:], buffered.inputs["p"][:] = x, p
            if buffered():
                return buffered.outputs["M"].reshape(3, 3).T.copy()
        return _dm_matrix(self._aux_M.call({"x": ca.DM(x) if x_dm is None else x_dm, "p": self._dm_of_p(p)})["M"])

    def _dm_of_p(self, p: np.ndarray) -> ca.DM:
        """The DM of the parameter vector ``p`` (the current call's, converted once in :class:`_Context`)."""
        last, dm = self._p_dm
        return dm if p is last else ca.DM(p)

    def _cached_dm(self, name: str, values: np.ndarray) -> ca.DM:
        """``ca.DM(values)``, reusing the last call's DM of input ``name`` when the numbers are bit-identical
        (bounds rarely change between calls; a numpy -> DM conversion costs ~15 us)."""
        key = values.tobytes()
        hit = self._dm_cache.get(name)
        if hit is not None and hit[0] == key:
            return hit[1]
        dm = ca.DM(values)
        self._dm_cache[name] = (key, dm)
        return dm

    # ---- solving
    def solve(self, problem: Problem, *, multistart: int | None = None, seed: int | None = None,
              warm_start: SolveResult | None = None, method: str | None = None, strategy: str | None = None,
              progress=None, sqp_options: SQPOptions | None = None) -> SolveResult:
        """Solve ``problem`` (same structure as the optimizer's) from seeded starts.

        Args:
            problem: a :class:`Problem` with ``structure_key(problem) == self.key``.
            multistart: number of starts (default ``problem.solver.multistart``; the "adaptive" and "global"
                strategies may run more, see docs/optimizer.md); start 0 is the problem's own initial guess (or
                ``warm_start``'s solution), the others uniform over the bounds.
            seed: seed of the start generator (default ``problem.solver.seed``); same seed, same result.
            warm_start: a previous :class:`SolveResult` of a problem of this structure whose solution is used as
                start 0 (sweeps); exactly ``multistart`` starts run then.
            method: "auto", "ipopt" or "sqp" (default ``problem.solver.method``).
            strategy: "adaptive", "multistart" or "global" (default ``problem.solver.strategy``).
            progress: optional callable ``progress(done, total)`` called after each start.
            sqp_options: the fast method's settings (:class:`graspopt.multistart.SQPOptions`; default its defaults).

        Returns:
            :class:`SolveResult`; failures are reported through its status, never raised (except a structure
            mismatch or invalid arguments, which raise).
        """
        return self.begin(problem, multistart=multistart, seed=seed, warm_start=warm_start, method=method,
                          strategy=strategy, progress=progress, sqp_options=sqp_options).result()

    def solve_many(self, problems, *, multistart: int | None = None, seed: int | None = None,
                   method: str | None = None, strategy: str | None = None, sqp_options: SQPOptions | None = None,
                   progress=None, chunk: int = 32) -> list[SolveResult]:
        """:meth:`solve` of each of ``problems`` (all of this optimizer's structure), the same results (timings
        aside), in chunks of ``chunk`` problems: each phase of :meth:`begin` for every problem of a chunk in turn
        (every set-up, every search, then every result's assembly and independent checks). The same Python code so
        runs problem after problem with warm CPU caches (after an IPOPT call it costs up to 3x more; see
        docs/performance.md); the chunks bound what is held at once. ``progress(done, total)`` is called after
        each result. The other arguments as :meth:`solve`'s, for every problem; raises before any solve when a
        problem's structure differs."""
        problems = list(problems)
        for problem in problems:
            self._check_structure(problem)
        if progress is not None and not callable(progress):
            raise GraspInputError("progress", type(progress).__name__, "must be callable as progress(done, total)")
        if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
            raise GraspInputError("chunk", chunk, "must be an integer >= 1")
        results: list[SolveResult] = []
        for first in range(0, len(problems), int(chunk)):
            pending = [self.begin(problem, multistart=multistart, seed=seed, method=method, strategy=strategy,
                                  sqp_options=sqp_options) for problem in problems[first:first + int(chunk)]]
            for p in pending:
                p.search()
            for p in pending:
                results.append(p.result())
                if progress is not None:
                    progress(len(results), len(problems))
        return results

    def begin(self, problem: Problem, *, multistart: int | None = None, seed: int | None = None,
              warm_start: SolveResult | None = None, method: str | None = None, strategy: str | None = None,
              progress=None, sqp_options: SQPOptions | None = None) -> PendingSolve:
        """:meth:`solve` in phases (the same arguments, errors and result): this call checks the arguments and sets
        up the search's numbers (bounds, parameters, starts); :meth:`PendingSolve.search` runs the search over the
        starts, :meth:`PendingSolve.result` the result's assembly from the best start and the independent checks
        (and the search, if not yet run). The time between the phases is not counted in the result's timings."""
        t_start = time.perf_counter()
        self._check_structure(problem)
        n_starts = problem.solver.multistart if multistart is None else multistart
        if isinstance(n_starts, bool) or not isinstance(n_starts, (int, np.integer)) or n_starts < 1:
            raise GraspInputError("multistart", n_starts, "must be an integer >= 1")
        seed = problem.solver.seed if seed is None else seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise GraspInputError("seed", seed, "must be an integer")
        if progress is not None and not callable(progress):
            raise GraspInputError("progress", type(progress).__name__, "must be callable as progress(done, total)")
        n_starts, seed = int(n_starts), int(seed)
        if warm_start is not None:
            if not isinstance(warm_start, SolveResult) or len(warm_start.contacts) != self._n:
                raise GraspInputError("warm_start", type(warm_start).__name__,
                                      f"expected a SolveResult with {self._n} contacts")
            for k, f in enumerate(problem.fingers):
                if f.location is not None and f.location.is_free and warm_start.locations[k] is None:
                    raise GraspInputError(f"warm_start.locations[{k}]", None, "finger has a free location")
        plan = make_plan(problem.solver.method if method is None else method,
                         problem.solver.strategy if strategy is None else strategy, n_starts,
                         problem.solver.max_starts, free_locations=any(i is not None for _, i in self.location_slots),
                         warm=warm_start is not None)
        sc = _scales(problem)
        p = self._parameters(problem, sc)
        lo, hi, conflicts, force_bounds = self._design_bounds_forces(problem, sc)
        lbg, ubg = self._row_bounds(problem, sc)
        context = _Context(self, problem, sc, p, lo, hi, lbg, ubg, seed, t_start)
        context.force_bounds = force_bounds

        # infeasible before any solve: contradictory bounds
        if conflicts:
            return PendingSolve.ready(context.failed(Status.INFEASIBLE, "contradictory bounds",
                                                     "bounds: " + "; ".join(conflicts)))
        starts = self._start_stream(problem, lo, hi, seed, warm_start, sc)
        if sqp_options is not None and not isinstance(sqp_options, SQPOptions):
            pre = self._prechecks(context, starts)
            if pre is not None:
                return PendingSolve.ready(pre)
            raise GraspInputError("sqp_options", type(sqp_options).__name__, "expected a multistart.SQPOptions")
        # the checks of violated constant constraints and of degeneracy run after the search, and only when its
        # result does not already rule them out (see _prechecks): their results are those of checking first
        # Cholesky pivot order: M's own order until a start succeeds (so start 0, warm or not, is solved as
        # before), then the diagonal-pivoting order of M* - t* I at the best point so far (its near-null
        # directions last; see docs/optimizer.md)
        return PendingSolve(self, context, starts, Search(self, context, starts, plan, progress, sqp_options))

    def _search(self, context: _Context, starts, search: Search):
        """The search phase of :meth:`solve` (see :meth:`begin`): its outcome, or the pre-checks' result when the
        search raised and they explain why (else the exception propagates)."""
        built_before = self.order_build_time
        try:
            outcome = search.execute()
        except Exception:
            pre = self._prechecks(context, starts)
            if pre is not None:
                return pre
            raise
        context.order_build_time = self.order_build_time - built_before
        return outcome

    def _complete(self, context: _Context, starts, search: Search, outcome) -> SolveResult:
        """The last phase of :meth:`solve`: the result of a finished search (see :meth:`begin`)."""
        try:
            result = context.finish(outcome.reported, annotation=(search, outcome))
        except (GraspInputError, np.linalg.LinAlgError, RuntimeError, ValueError) as exc:
            pre = self._prechecks(context, starts)
            if pre is not None:
                return pre
            failed = context.failed(Status.ERROR, f"{type(exc).__name__}: {exc}",
                                    "the solution could not be evaluated", runs=outcome.runs)
            return dataclasses.replace(failed, traceback=_traceback_text(exc))
        if not _rules_out_prechecks(result):
            pre = self._prechecks(context, starts)
            if pre is not None:
                return pre
        return result

    def _prechecks(self, context: _Context, starts) -> SolveResult | None:
        """The result of a problem that needs no search, or None: a constraint no free variable can change is
        violated (status "infeasible"), or every admissible design has a zero-stiffness direction
        (:func:`graspopt.degeneracy.null_directions`, status "degenerate"); both evaluated at start 0."""
        z0 = starts(1)[0]
        pre = context.constant_violations(z0)
        if pre:
            return context.failed(Status.INFEASIBLE, "a constraint no free variable can change is violated", pre,
                                  x=z0)
        null = degeneracy.null_directions(context.problem)  # lambda_min <= 0 for every design: nothing to solve
        if null:
            failed = context.failed(Status.DEGENERATE, "every admissible design has a zero-stiffness direction",
                                    "; ".join(d.describe() for d in null), x=z0)
            return dataclasses.replace(failed, null_directions=tuple(d.direction for d in null))
        return None


class PendingSolve:
    """A solve in phases (:meth:`GraspOptimizer.begin`): set up; :meth:`search` runs the search, :meth:`result`
    the result (each once; a later call returns the same). A solve that ended while being set up (contradictory
    bounds, a failed pre-check) is :meth:`ready` at once."""

    __slots__ = ("_opt", "_parts", "_outcome", "_result", "_paused_at")

    def __init__(self, opt: GraspOptimizer | None, context: _Context | None = None, starts=None,
                 search: Search | None = None):
        self._opt, self._parts, self._outcome, self._result = opt, (context, starts, search), None, None
        self._paused_at = time.perf_counter()

    @classmethod
    def ready(cls, result: SolveResult) -> PendingSolve:
        """A solve whose result is known already."""
        pending = cls(None)
        pending._result = result
        return pending

    def _resume(self) -> None:
        """The time since the last phase ended left out of the result's timings."""
        self._parts[0].t_start += time.perf_counter() - self._paused_at

    def search(self) -> None:
        """Run the search over the starts (:meth:`GraspOptimizer.solve`'s errors propagate)."""
        if self._result is not None or self._outcome is not None:
            return
        self._resume()
        outcome = self._opt._search(*self._parts)
        if isinstance(outcome, SolveResult):
            self._result, self._opt, self._parts = outcome, None, None
            return
        self._outcome, self._paused_at = outcome, time.perf_counter()

    def result(self) -> SolveResult:
        """The :class:`SolveResult` (what :meth:`GraspOptimizer.solve` returns)."""
        if self._result is None:
            self.search()
        if self._result is None:
            self._resume()
            self._result = self._opt._complete(*self._parts, self._outcome)
            self._opt = self._parts = self._outcome = None
        return self._result


#: A successful result with lambda_min(D H D) above this times the largest diagonal entry of D H D rules out
#: degeneracy: at a degenerate problem's feasible points lambda_min(D H D) is rounding noise or lifted by the
#: equilibrium residual alone (at most ~FEASIBILITY_RTOL relative; module docstring of graspopt.degeneracy). Not
#: the scale-free definiteness margin: it divides by the diagonal, so a diagonal entry of pure rounding noise (H_33
#: ~ 1e-16 at a degenerate design) makes it ~1.
_NOT_DEGENERATE_RTOL = 1e-4


def _rules_out_prechecks(result: SolveResult) -> bool:
    """True when ``result`` proves both pre-checks of :meth:`GraspOptimizer._prechecks` would pass: it is a
    success (the independent check found every constraint satisfied at the returned point, the constant ones
    included, whose values no design changes) and lambda_min(D H D) > 1e-4 max_i (D H D)_ii (a design with a
    clearly positive definite H exists, so not every design has a zero-stiffness direction)."""
    if not result.success:
        return False
    eig = float(result.eigenvalues[0])
    return eig > _NOT_DEGENERATE_RTOL * float(np.diag(result.scaled_H).max())


def _grasp_gradient(contacts, load) -> list[float]:
    """G of :func:`graspopt.mechanics.grasp_gradient_hessian` (the same operations: ``G_e + sum_k W_k f_k``,
    eq. (12)) without H, as a list of 3 floats."""
    G = _load_sums(load)[0]
    for contact in contacts:
        (px, py), (fx, fy), theta = contact.position, contact.force, contact.angle
        if type(px) is float and type(py) is float and type(theta) is float and type(fx) is float and (
                type(fy) is float):  # plain floats: _w_columns' operations written out
            c, s = math.cos(theta), math.sin(theta)
            G = [G[0] + (c * fx + -s * fy), G[1] + (s * fx + c * fy),
                 G[2] + ((px * s - py * c) * fx + (px * c + py * s) * fy)]
            continue
        v = contact_parameters(contact)
        w1, w2 = _w_columns(v.px, v.py, v.angle)
        G = [G[i] + float(w1[i] * v.force_x + w2[i] * v.force_y) for i in range(3)]
    return G


def _max_abs(values) -> float:
    """``np.abs(values).max()`` of a few floats: NaN when any is NaN."""
    out = 0.0 if values else math.nan
    for v in values:
        if v != v:
            return math.nan
        v = abs(v)
        if v > out:
            out = v
    return out


def _with_force(contact: Contact, force) -> Contact:
    """``contact.replace_checked(force=...)`` (the force as floats) without the field dict."""
    return Contact.checked(position=contact.position, angle=contact.angle, object_curvature=contact.object_curvature,
                           finger_curvature=contact.finger_curvature, stiffness=contact.stiffness,
                           force=(float(force[0]), float(force[1])), stiffness_angle=contact.stiffness_angle,
                           mode=contact.mode, friction=contact.friction)


def _traceback_text(exc: BaseException) -> str:
    """The formatted traceback of ``exc`` (kept in ``SolveResult.traceback`` when a run ends in status "error")."""
    return "".join(_tb.format_exception(type(exc), exc, exc.__traceback__))


class _Run:
    """One nlpsol call: its end point x, multipliers, status, message, iterations, time (s), value (lambda_min of
    the scaled H at x, N/m; NaN if none), violation (max scaled NLP constraint/bound violation), M (D H D / s_ref
    at x) and the traceback of the exception that ended it, if any. The multipliers may be given as CasADi DMs:
    they are converted to arrays on first access (most runs' multipliers are never read)."""

    __slots__ = ("x", "_lam_g", "_lam_x", "status", "message", "iterations", "time", "value", "violation", "M",
                 "traceback", "x_dm")

    def __init__(self, x, lam_g, lam_x, status, message, iterations, time, value, violation, M=None, traceback=""):
        self.x, self._lam_g, self._lam_x = x, lam_g, lam_x
        self.status, self.message, self.iterations, self.time = status, message, iterations, time
        self.value, self.violation, self.M, self.traceback = value, violation, M, traceback
        self.x_dm = None  # x as the solver's DM output, when known

    @property
    def lam_g(self) -> np.ndarray | None:
        if isinstance(self._lam_g, ca.DM):
            self._lam_g = _dm_values(self._lam_g)
        return self._lam_g

    @property
    def lam_x(self) -> np.ndarray | None:
        if isinstance(self._lam_x, ca.DM):
            self._lam_x = _dm_values(self._lam_x)
        return self._lam_x

    def multiplier_dms(self) -> tuple[ca.DM, ca.DM]:
        """(lam_x, lam_g) as DMs (a warm start's inputs) without a round trip through numpy."""
        lam_x, lam_g = self._lam_x, self._lam_g
        return (lam_x if isinstance(lam_x, ca.DM) else ca.DM(lam_x),
                lam_g if isinstance(lam_g, ca.DM) else ca.DM(lam_g))

    def __repr__(self) -> str:
        return (f"_Run(status={self.status!r}, message={self.message!r}, iterations={self.iterations}, "
                f"value={self.value!r}, violation={self.violation!r})")


class _Context:
    """Numbers of one solve call: runs the starts and translates the best into a SolveResult."""

    def __init__(self, opt: GraspOptimizer, problem, sc, p, lo, hi, lbg, ubg, seed, t_start):
        self.opt, self.problem, self.sc, self.p = opt, problem, sc, p
        self.lo, self.hi, self.lbg, self.ubg = lo, hi, lbg, ubg
        # CasADi inputs converted once per solve call (numpy -> DM costs ~0.06 ms per start otherwise), the
        # bounds' DMs reused from the previous call when its numbers are the same
        p_dm = opt._cached_dm("p", p)
        self._p_dm = p_dm
        self._dm = {"p": p_dm, "lbx": opt._cached_dm("lbx", lo), "ubx": opt._cached_dm("ubx", hi),
                    "lbg": opt._cached_dm("lbg", lbg), "ubg": opt._cached_dm("ubg", ubg)}
        opt._p_dm, opt._lo_dm = (p, p_dm), (lo, self._dm["lbx"])
        self.seed, self.t_start = seed, t_start
        self._lam0 = (0.0, 0.0)  # the initial multipliers (lam_x0, lam_g0): nlpsol's default 0
        self.order_build_time = 0.0
        self.force_bounds: dict[tuple[int, int], tuple[float, float]] | None = None  # see _design_bounds_forces

    def run(self, x0: np.ndarray, solver: ca.Function | None = None) -> _Run:
        opt = self.opt
        solver = opt._solver if solver is None else solver
        buffered = opt._buffered(solver)
        if buffered is not None:  # the inputs copied into the bound arrays (lam_x0 = lam_g0 = 0: nlpsol's default)
            inputs = buffered.inputs
            inputs["x0"][:], inputs["p"][:], inputs["lbx"][:], inputs["ubx"][:] = x0, self.p, self.lo, self.hi
            inputs["lbg"][:], inputs["ubg"][:] = self.lbg, self.ubg
            lam_x0, lam_g0 = self._lam0
            inputs["lam_x0"][:], inputs["lam_g0"][:] = lam_x0, lam_g0
        start = time.perf_counter()
        try:
            if buffered is not None and buffered():
                elapsed = time.perf_counter() - start  # the nlpsol call only (stats and conversions excluded)
                stats = buffered.buffer.stats()
                out = buffered.outputs
                x, g, lam_g, lam_x, x_dm = out["x"].copy(), out["g"], out["lam_g"].copy(), out["lam_x"].copy(), None
            else:  # the ordinary call (a solver that is no plain Function, or a failed buffered evaluation)
                start = time.perf_counter()
                dms = self._dm
                if not isinstance(self._lam0[0], float):  # initial multipliers given: as DMs too
                    dms = {**dms, "lam_x0": ca.DM(self._lam0[0]), "lam_g0": ca.DM(self._lam0[1])}
                sol = solver(x0=ca.DM(x0), **dms)
                elapsed = time.perf_counter() - start  # the nlpsol call only (stats and conversions excluded)
                stats = solver.stats()
                x, g, lam_g, lam_x, x_dm = _dm_values(sol["x"]), _dm_values(sol["g"]), sol["lam_g"], sol["lam_x"], \
                    sol["x"]
        except RuntimeError as exc:  # CasADi's (and IPOPT's) errors; anything else is a bug and propagates
            return _Run(None, None, None, Status.ERROR, f"{type(exc).__name__}: {exc}", 0,
                        time.perf_counter() - start, math.nan, math.inf, traceback=_traceback_text(exc))
        message = str(stats.get("return_status", "unknown"))
        if message == "NonIpopt_Exception_Thrown":
            # CasADi checks for signals inside IPOPT and turns the handler's exception (KeyboardInterrupt on
            # Ctrl-C) into this status: the caller asked to stop, so stop instead of running the next start
            raise KeyboardInterrupt("a signal interrupted the IPOPT solve")
        status = STATUS_TABLE.get(message, Status.ERROR)
        violation = max(
            float(np.maximum(self.lbg - g, g - self.ubg).max(initial=0.0)),
            float(np.maximum(self.lo - x, x - self.hi).max(initial=0.0)),
        )
        value, M = math.nan, None
        if np.isfinite(x).all():
            M = opt._M_at(x, self.p, x_dm)
            M = 0.5 * (M + M.T)
            if np.isfinite(M).all():
                value = float(_eigvalsh(M)[0] * self.sc.s_ref)
            else:
                M = None
        else:
            status, message = Status.ERROR, message + " (non-finite point)"
        iterations = stats.get("iter_count", 0)
        if not isinstance(iterations, (int, np.integer)) or not 0 <= iterations <= 10 * self.problem.solver.max_iter:
            iterations = 0  # IPOPT failed before iterating: the counter is garbage
        iterations = int(iterations)
        run = _Run(x, lam_g, lam_x, status, message, iterations, elapsed, value, violation, M)
        run.x_dm = x_dm
        return run

    def with_multipliers(self, lam_x: np.ndarray, lam_g: np.ndarray) -> _Context:
        """This call's numbers with initial multipliers (warm-started IPOPT polish of an SQP end point)."""
        ctx = object.__new__(_Context)  # a shallow copy (copy.copy's protocol costs more than the copy)
        ctx.__dict__.update(self.__dict__)
        ctx._lam0 = (lam_x, lam_g)  # as DMs only where the ordinary call needs them (see run)
        return ctx

    def no_start(self, message: str, exc: BaseException | None = None) -> _Run:
        """The run of a start that could not be completed into an NLP point (``exc``'s traceback kept)."""
        return _Run(None, None, None, Status.ERROR, message, 0, 0.0, math.nan, math.inf,
                    traceback="" if exc is None else _traceback_text(exc))

    def annotate(self, result: SolveResult, search: Search, outcome) -> SolveResult:
        """The result with the search's multi-start summary (every start, the local optima)."""
        ms = result.multistart
        summary, timings = self._annotation(ms.best_index, ms.n_reached_best, result.timings, search, outcome)
        return dataclasses.replace(result, multistart=summary, timings=timings)

    def _annotation(self, best: int, n_best: int, base_timings: dict, search: Search, outcome):
        """The search's multi-start summary and timings, from those of the reported runs (``best``, ``n_best``)."""
        runs, plan = outcome.runs, search.plan
        if outcome.best_index is not None:
            best = outcome.best_index
        elif outcome.index_map is not None and best >= 0:
            best = outcome.index_map[best]
        if outcome.best_index is not None:  # auto: IPOPT's best polish among every start's runs
            top, scale = runs[best].value, 1e-9 * self.sc.s_ref
            n_best = sum(1 for r in runs if r.status in SUCCESS_STATUSES and math.isfinite(r.value)
                         and abs(r.value - top) <= BEST_RTOL * max(abs(top), scale))
        values = tuple(outcome.values if outcome.values is not None else (r.value for r in runs))
        summary = MultistartSummary(
            n_starts=len(runs), n_reached_best=n_best, values=values,
            statuses=tuple(r.status for r in runs), iterations=tuple(r.iterations for r in runs),
            solve_times=tuple(outcome.solve_times or (r.time for r in runs)), best_index=best, rtol=BEST_RTOL,
            method=plan.method, strategy=plan.strategy, local_optima=search.optima(runs, values))
        timings = dict(base_timings)
        timings.update(outcome.timings)
        timings["solve"] = sum(summary.solve_times)
        if outcome.best_index is not None:
            timings["best_start"] = outcome.reported[0].time
        timings["total"] = time.perf_counter() - self.t_start
        return summary, timings

    # ---- contacts from an NLP point
    def design_values(self, x: np.ndarray, x_dm: ca.DM | None = None) -> np.ndarray:
        """Per finger the 10 contact parameters and the location at x (``x_dm``: x as a DM, if at hand)."""
        opt = self.opt
        buffered = opt._buffered(opt._unpack)
        if buffered is not None:
            buffered.inputs["x"][:], buffered.inputs["p"][:] = x, self.p
            if buffered():  # the (n, 11) output's nonzeros are column-major
                return buffered.outputs["values"].reshape(11, opt._n).T.copy()
        values = _dm_matrix(opt._unpack.call({"x": ca.DM(x) if x_dm is None else x_dm, "p": self._p_dm})["values"])
        return values.reshape(opt._n, 11)

    def contacts(self, x: np.ndarray):
        """Contacts at x, with tiny bound violations clipped, and the equilibrium polished (see docs)."""
        contacts, locations, x, _, _ = self.contacts_gh(x)
        return contacts, locations, x

    def contacts_gh(self, x: np.ndarray, x_dm: ca.DM | None = None):
        """:meth:`contacts` and the grasp's G, H there (:func:`graspopt.mechanics.grasp_gradient_hessian`);
        ``x_dm``: x as a DM (used when no bound clips x)."""
        clipped = np.minimum(np.maximum(x, self.lo), self.hi)
        if x_dm is not None and not np.array_equal(clipped, x):
            x_dm = None
        x = clipped
        values = self.design_values(x, x_dm).tolist()
        problem = self.problem
        contacts = []
        for row, finger in zip(values, problem.fingers, strict=True):
            px, py, angle, kappa_o, kappa_f, sx, sy, phi, fx, fy = row[:10]
            if finger.mode == "sliding":
                fy = 0.0
            elif finger.force.is_free:  # clip a tiny friction-cone violation (the polish restores equilibrium)
                fy = min(max(fy, finger.friction * fx), -finger.friction * fx)
            contacts.append(Contact.checked(position=(px, py), angle=angle, object_curvature=kappa_o,
                                            finger_curvature=kappa_f, stiffness=(sx, sy), force=(fx, fy),
                                            stiffness_angle=phi, mode=finger.mode, friction=finger.friction))
        locations = tuple(None if finger.frame is not None else float(row[10])
                          for row, finger in zip(values, problem.fingers, strict=True))
        contacts, G, H = self._polish(contacts)
        return contacts, locations, x, G, H

    def _polish(self, contacts):
        """Remove the last ~1e-9 of equilibrium residual by a minimum-norm change of free, inactive forces.

        Only applied when the change is below 1e-7 f_ref (IPOPT's own accuracy); a genuinely infeasible point
        is left as it is. Returns the contacts and their G, H.
        """
        problem, sc = self.problem, self.sc
        G = _grasp_gradient(contacts, problem.load)
        d2 = 1.0 / sc.L_c  # D = diag(1, 1, 1/L_c): r = D G entry by entry
        r0, r1, r2 = G[0], G[1], d2 * G[2]
        r_max = _max_abs((r0, r1, r2))
        if r_max == 0.0:
            return (contacts, *grasp_gradient_hessian(contacts, problem.load))
        columns, slots = [], []
        bounds = self.force_bounds
        f_ref, L_c = sc.f_ref, sc.L_c
        for k, (c, finger) in enumerate(zip(contacts, problem.fingers, strict=True)):
            if not finger.force.is_free:
                continue
            comps = (0,) if c.mode == "sliding" else (0, 1)
            for comp in comps:
                if bounds is not None and (k, comp) in bounds:
                    lo, hi = bounds[k, comp]
                else:
                    lo, hi = cons.variable_bounds(finger, problem.constraints, ("force_x", "force_y")[comp], f_ref)
                v = c.force[comp]
                if min(v - lo, hi - v) <= 1e-6 * max(abs(lo), abs(hi), f_ref):
                    continue  # at a bound: keep it there
                if c.mode == "rolling" and finger.friction * abs(c.force[0]) - abs(c.force[1]) <= 1e-6 * f_ref:
                    continue  # on the friction cone
                th = c.angle
                # column comp of R = Rot(theta): (cos, sin) or (-sin, cos)
                u0, u1 = (math.cos(th), math.sin(th)) if comp == 0 else (-math.sin(th), math.cos(th))
                columns.append((u0, u1, (c.position[0] * u1 - c.position[1] * u0) / L_c))
                slots.append((k, comp))
        if not columns:
            return (contacts, *grasp_gradient_hessian(contacts, problem.load))
        A = np.array(columns).T
        delta = _lstsq(A, np.array((-r0, -r1, -r2)))
        delta = delta.tolist()
        if _max_abs(delta) > 1e-7 * f_ref:
            return (contacts, *grasp_gradient_hessian(contacts, problem.load))
        new = [list(c.force) for c in contacts]
        for (k, comp), d in zip(slots, delta, strict=True):
            new[k][comp] += d
        moved = {k for k, _ in slots}  # the other contacts keep their forces (the same floats)
        polished = [_with_force(c, f) if k in moved else c for k, (c, f) in enumerate(zip(contacts, new, strict=True))]
        G2, H2 = grasp_gradient_hessian(polished, problem.load)
        g0, g1, g2 = G2.tolist()
        if _max_abs((g0, g1, d2 * g2)) < r_max:
            return polished, G2, H2
        return (contacts, *grasp_gradient_hessian(contacts, problem.load))

    def constant_violations(self, z: np.ndarray) -> str:
        if not self.opt._constant_rows:
            return ""  # every constraint depends on a free variable: nothing to check before solving
        try:
            contacts, locations, _ = self.contacts(z)
        except GraspInputError as exc:
            return f"the fixed data give no valid contact ({exc})"
        rows = constraint_rows(self.problem, contacts, locations, scales=self.sc)
        bad = [r for r in rows if r.name in self.opt._constant_rows and r.relative_violation >
               FEASIBILITY_RTOL]
        return "; ".join(f"{r.name} violated by {r.violation:.3g} {r.unit}" for r in bad)

    # ---- results
    def _common(self):
        return {"versions": _versions(), "seed": self.seed, "timestamp": _timestamp(),
                "characteristic_length": self.sc.L_c, "problem": self.problem}

    def failed(self, status, message, diagnosis, x=None, runs=()):
        n = len(self.problem.fingers)
        contacts, locations, gh = (), tuple(None for _ in range(n)), None
        if x is not None:
            try:
                contacts, locations, _, G, H = self.contacts_gh(x)
                gh = (G, H)
            except GraspInputError:
                contacts = ()
        return self._result(status, message, diagnosis, contacts, locations, runs, None, None, best=None, gh=gh)

    def finish(self, runs: list[_Run], annotation=None) -> SolveResult:
        """The result of the reported ``runs``; ``annotation`` = (search, outcome): with the search's multi-start
        summary and timings (as :meth:`annotate` adds them)."""
        values = [r.value for r in runs]
        ok = [i for i, r in enumerate(runs) if r.status in SUCCESS_STATUSES and math.isfinite(r.value)]
        if ok:
            best = max(ok, key=lambda i: values[i])
        else:
            finite = [i for i, r in enumerate(runs) if r.x is not None]
            if not finite:
                result = self._result(Status.ERROR, runs[0].message, "IPOPT produced no point", (), (None,) * len(
                    self.problem.fingers), runs, None, None, best=None, annotation=annotation)
                return dataclasses.replace(result, traceback=next((r.traceback for r in runs if r.traceback), ""))
            best = min(finite, key=lambda i: runs[i].violation)
        run = runs[best]
        try:
            contacts, locations, x, G, H = self.contacts_gh(run.x, getattr(run, "x_dm", None))
        except GraspInputError as exc:
            return self._result(Status.ERROR, f"{run.message}; no valid contact at the solution: {exc}",
                                f"contact could not be built: {exc}", (), (None,) * len(self.problem.fingers),
                                runs, run, None, best=best, annotation=annotation)
        if ok:
            status, message = run.status, run.message
        else:
            statuses = {r.status for r in runs}
            status = next(s for s in (Status.INFEASIBLE, Status.ITERATION_LIMIT, Status.ERROR)
                          if s in statuses or s == Status.ERROR)
            message = run.message
        return self._result(status, message, None, contacts, locations, runs, run, x, best=best, gh=(G, H),
                            annotation=annotation)

    def _result(self, status, message, diagnosis, contacts, locations, runs, run, x, *, best, gh=None,
                annotation=None):
        problem, sc, opt = self.problem, self.sc, self.opt
        residuals, groups, active, margins = {}, {}, (), ()
        eq_res, min_eig = math.nan, math.nan
        if contacts:
            D = np.diag(scaling_diagonal(sc.L_c))
            G, H = grasp_gradient_hessian(contacts, problem.load) if gh is None else gh
            SH = D @ H @ D
            SH = 0.5 * (SH + SH.T)
            eigval, eigvec = symmetric_eigen(SH)
            min_eig = float(eigval[0])
            g0, g1, g2 = G.tolist()
            eq_res = _max_abs((g0, g1, float(D[2, 2]) * g2))  # max |D G|
            row_tuples = _row_tuples(problem, contacts, locations, scales=sc, G=G)  # constraint_rows' rows
            violated, active_names = set(), []
            # each row's properties (ConstraintRow.violation, relative_violation, active), evaluated once; the
            # builtin max/min written as the comparisons they make (the same values, NaN included)
            for name, group, value, lower, upper, scale, _ in row_tuples:
                violation, above = lower - value, value - upper  # max(lower - value, value - upper, 0.0)
                if above > violation:
                    violation = above
                if 0.0 > violation:
                    violation = 0.0
                relative = violation / scale
                residuals[name] = violation
                worst = groups.get(group, 0.0)  # max(worst, relative)
                groups[group] = relative if relative > worst else worst
                if relative > FEASIBILITY_RTOL:
                    violated.add(group)
                if lower != upper:
                    gap, gap_upper = abs(value - lower), abs(value - upper)  # min(gap, gap_upper)
                    if gap_upper < gap:
                        gap = gap_upper
                    if gap <= ACTIVE_RTOL * scale:
                        active_names.append(name)
            active = tuple(active_names)
            margins = tuple(sliding_margin(c) for c in contacts)
            if violated and status in SUCCESS_STATUSES:
                status = Status.INFEASIBLE
                message = message + " (but the returned point violates constraints)"
            if status not in SUCCESS_STATUSES and diagnosis is None:
                diagnosis = _diagnosis([_row(*t) for t in row_tuples], status)
        else:
            nan3, nan33 = np.full(3, np.nan), np.full((3, 3), np.nan)
            G, H, SH, eigval, eigvec = nan3, nan33, nan33, nan3, nan33
            if diagnosis is None:
                diagnosis = "no point to diagnose"
        multipliers = {}
        if run is not None and run.lam_g is not None:
            multipliers = dict(zip(opt.g_names, run.lam_g.tolist(), strict=True))
            multipliers.update(zip(opt._bound_names, run.lam_x.tolist(), strict=True))
        epigraph = math.nan
        if run is not None and run.x is not None:
            epigraph = float(run.x[opt._t_slot] * sc.s_ref)
        solve_time = sum(r.time for r in runs)
        ok_values = [r.value for r in runs if r.status in SUCCESS_STATUSES and math.isfinite(r.value)]
        if ok_values:
            top = max(ok_values)
            n_best = sum(1 for v in ok_values if abs(v - top) <= BEST_RTOL * max(abs(top), 1e-9 * sc.s_ref))
        else:
            n_best = 0
        best_index = -1 if best is None else best
        timings = {"build": opt.build_time, "build_orders": self.order_build_time, "solve": solve_time,
                   "best_start": run.time if run is not None else 0.0,
                   "total": time.perf_counter() - self.t_start}
        if annotation is None:
            summary = MultistartSummary(
                n_starts=len(runs), n_reached_best=n_best, values=tuple(r.value for r in runs),
                statuses=tuple(r.status for r in runs), iterations=tuple(r.iterations for r in runs),
                solve_times=tuple(r.time for r in runs), best_index=best_index, rtol=BEST_RTOL)
        else:
            summary, timings = self._annotation(best_index, n_best, timings, *annotation)
        return SolveResult(
            status=Status(status), min_eigenvalue=min_eig, contacts=tuple(contacts),
            locations=tuple(locations), G=G, H=H, scaled_H=SH, eigenvalues=eigval, eigenvectors=eigvec,
            epigraph=epigraph, residuals=residuals, residual_groups=groups, equilibrium_residual=eq_res,
            active_constraints=active, multipliers=multipliers, sliding_margins=margins,
            iterations=run.iterations if run is not None else 0, timings=timings, multistart=summary,
            message=message, diagnosis=diagnosis, **self._common())


# ------------------------------------------------------------------------------------------- versions

_IPOPT_VERSION: list[str | None] = []


def _ipopt_version() -> str | None:
    if not _IPOPT_VERSION:
        version = None
        try:
            folder = os.path.dirname(ca.__file__)
            for name in os.listdir(folder):
                if name.startswith("libipopt.so.") and name.count(".") >= 4:
                    version = name[len("libipopt.so."):]
                elif name.startswith("libipopt.") and name.endswith(".dylib") and name.count(".") >= 4:
                    version = name[len("libipopt."):-len(".dylib")]
        except OSError:
            version = None
        _IPOPT_VERSION.append(version)
    return _IPOPT_VERSION[0]


_VERSIONS: list[dict[str, str | None]] = []


def _versions() -> dict[str, str | None]:
    """{"graspopt", "casadi", "ipopt", "numpy"} versions (looked up once per process; a new dict per call)."""
    if not _VERSIONS:
        _VERSIONS.append({"graspopt": __version__, "casadi": ca.__version__, "ipopt": _ipopt_version(),
                          "numpy": np.__version__})
    return dict(_VERSIONS[0])


_STAMP: list = [None, ""]  # the last whole second (UTC, s since the epoch) and its ISO 8601 text


def _timestamp() -> str:
    """``datetime.now(UTC).isoformat(timespec="seconds")``, formatted once per second."""
    second = math.floor(time.time())
    if second != _STAMP[0]:
        _STAMP[1] = _dt.datetime.fromtimestamp(second, _dt.UTC).isoformat(timespec="seconds")
        _STAMP[0] = second
    return _STAMP[1]


# ---------------------------------------------------------------------------------------------- solve

class _OptimizerCache:
    """Bounded LRU cache of optimizers by structure key (thread-safe lookup)."""

    def __init__(self, maxsize: int = 64) -> None:
        self.maxsize = maxsize
        self._items: OrderedDict[tuple, GraspOptimizer] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, problem: Problem) -> GraspOptimizer:
        key = structure_key(problem)
        with self._lock:
            opt = self._items.get(key)
            if opt is not None:
                self._items.move_to_end(key)
                return opt
        opt = GraspOptimizer(problem)
        with self._lock:
            self._items[key] = opt
            while len(self._items) > self.maxsize:
                self._items.popitem(last=False)
        return opt

    def clear(self) -> None:
        with self._lock:
            self._items.clear()


_CACHE = _OptimizerCache()


def clear_cache() -> None:
    """Forget the optimizers :func:`solve` has built."""
    _CACHE.clear()


def optimizer_for(problem: Problem) -> GraspOptimizer:
    """The cached optimizer of ``problem``'s structure (the one :func:`solve` uses; built on first use)."""
    return _CACHE.get(problem)


def solve(problem: Problem, *, multistart: int | None = None, seed: int | None = None, method: str | None = None,
          strategy: str | None = None, progress=None) -> SolveResult:
    """Maximize the minimum eigenvalue of the scaled grasp stiffness ``D H D`` (N/m) of ``problem``.

    One-shot form of ``GraspOptimizer(problem).solve(problem, ...)``; optimizers are cached by
    :func:`structure_key`, so solving many problems of one structure builds the NLP once.

    Args:
        problem: the :class:`graspopt.problem.Problem`.
        multistart: number of seeded starts (default ``problem.solver.multistart``).
        seed: start-generator seed (default ``problem.solver.seed``).
        method: "auto" (SQP screening, IPOPT polish), "ipopt" or "sqp" (default ``problem.solver.method``).
        strategy: "adaptive" (more starts while unseen optima are expected), "multistart" (exactly
            ``multistart``) or "global" (exhaustive, budgeted) (default ``problem.solver.strategy``).
        progress: optional ``progress(done, total)`` called after each start.

    The nominal design: a ``problem.robust`` spec is ignored here; :func:`graspopt.solve`
    (:mod:`graspopt.solving`) dispatches robust problems to :func:`graspopt.robust.solve_robust`.
    """
    if not isinstance(problem, Problem):
        raise TypeError(f"solve needs a graspopt.problem.Problem, got {type(problem).__name__}")
    return _CACHE.get(problem).solve(problem, multistart=multistart, seed=seed, method=method, strategy=strategy,
                                     progress=progress)
