"""Multi-start search of the optimizer: which starts run, with which nlpsol method, and which end point is returned.

:meth:`graspopt.optimize.GraspOptimizer.solve` sets up one call (parameters, bounds, seeded start designs) and
hands the starts to :class:`Search`, which runs them and picks the end point that becomes the
:class:`graspopt.result.SolveResult` (see docs/optimizer.md, "Multi-start search"):

* ``method`` (``[solver] method``): ``"ipopt"`` runs every start with IPOPT; ``"sqp"`` with the fast method
  (CasADi ``sqpmethod``, dense QP solver DAQP, BFGS; :class:`SQPOptions`); ``"auto"`` screens every start with the
  fast method and polishes the best distinct end points with IPOPT, so the returned optimum, its multipliers and
  its status are IPOPT's (an SQP end point stopped on a location bound below the best is run again by IPOPT from
  its start while such reruns pay; the extra starts of "adaptive"/"global" use ``SQPOptions.for_extras()``);
* ``strategy`` (``[solver] strategy``): ``"multistart"`` runs exactly the requested starts; ``"adaptive"`` runs
  them, then more (same seeded generator) while the Boender-Rinnooy Kan estimate of the number of local optima
  not yet seen is at least one half, up to a budget; ``"global"`` is the same with a larger budget, a stricter
  threshold and more polishes (``graspopt.search.check_sdp`` adds the fixed-location SDP at the returned
  locations; ``graspopt solve --global`` runs it).

Every start goes through the Cholesky pivot-order rule of the epigraph slack: M's own order until a start
succeeds, then the diagonal-pivoting order :func:`pivot_order` of the best point so far.
"""

from __future__ import annotations

import bisect
import copy
import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from . import fastcalls
from .conventions import Status, is_success
from .model import GraspInputError
from .problem import SOLVER_METHODS, SOLVER_STRATEGIES
from .result import LocalOptimum

__all__ = ["METHODS", "STRATEGIES", "SQPOptions", "SearchPlan", "Search", "pivot_order", "estimated_unseen",
           "cluster_optima", "BEST_RTOL", "IDENTITY_ORDER"]

METHODS = SOLVER_METHODS
STRATEGIES = SOLVER_STRATEGIES
#: Relative tolerance for "a start reached the best value".
BEST_RTOL = 1e-6
#: Two end points are the same local optimum when their values agree to this relative tolerance (the fast
#: method stops at tol 1e-6 on the scaled NLP: its values are accurate to ~1e-6). Locations do not tell optima
#: apart: an optimum can be a ridge (the flagship's best value is attained along a curve of locations).
OPTIMUM_RTOL = 1e-5
IDENTITY_ORDER = (0, 1, 2)
#: "auto": members of a value group polished at most until IPOPT confirms the group's value
MAX_POLISH_TRIES = 3
#: warm polish: t is re-completed this fraction of |lambda_min| below lambda_min (see Search._recomplete)
RECOMPLETE_DELTA = 1e-4
#: an SQP run stopped by its iteration limit is continued by the warm polish when feasible to this (scaled NLP)
CONTINUE_VIOLATION = 1e-3
#: ... and when its value is within this (relative) of the best SQP value
CONTINUE_RTOL = 1e-3
#: "auto": a location within this fraction of its range from a bound is on that bound (the SQP's active set)
BOUND_FRACTION = 1e-6
#: polish: at most this many Newton steps on the SQP end point's active-set KKT system (see Search._refine)
REFINE_STEPS = 3
#: ... stopping once the KKT residual (max norm, scaled NLP units) is at most this
REFINE_RESIDUAL = 1e-12
#: ... a variable within this of a bound (relative to 1 + |bound|), with a zero multiplier, is held on that bound
REFINE_BOUND_RTOL = 1e-8
#: ... each step's regularization of the normal equations, relative to their largest diagonal entry
REFINE_REGULARIZATION = 1e-12

QP_SOLVERS = ("daqp", "qrqp", "osqp", "qpoases", "proxqp", "hpipm", "highs")
HESSIANS = ("limited-memory", "exact")
CONVEXIFY = (None, "regularize", "eigen-clip", "eigen-reflect")
#: quiet options of each QP solver plugin (they print to stdout otherwise)
_QP_QUIET: dict[str, dict] = {
    "daqp": {},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "polish": True}, "warm_start_primal": True},
    "qpoases": {"printLevel": "none", "sparse": False},
    "proxqp": {},
    "hpipm": {},
    "highs": {"highs": {"output_flag": False}},
}


@dataclass(frozen=True)
class SQPOptions:
    """The fast method: CasADi ``sqpmethod`` on the optimizer's own epigraph NLP (measured in docs/performance.md).

    Attributes:
        qpsol: QP solver plugin (one of :data:`QP_SOLVERS`; DAQP ships with CasADi 3.8).
        hessian: "limited-memory" (BFGS) or "exact" (the Lagrangian Hessian; indefinite, needs ``convexify``).
        lbfgs_memory: BFGS memory (20 reached the best from more starts than CasADi's default 10).
        convexify: None or a ``convexify_strategy`` of sqpmethod.
        max_iter: SQP iteration limit.
        line_search: ``max_iter_ls`` of sqpmethod (CasADi's default 3). 0 takes full steps: 15-50 % cheaper per
            start at the same rate of starts reaching the best (docs/performance.md), but not the default: the
            default search's reliability on the hard problems was measured with 3.
        retry: with ``line_search`` 0, a run that ends in an error (a diverged full step) is run again from the
            same start with the line search (``max_iter_ls`` 3), before any IPOPT rerun.
        tol: ``tol_pr`` and ``tol_du`` (scaled NLP units; the IPOPT polish restores full accuracy).
        polish: "auto": distinct best screening values (groups within BEST_RTOL) whose first end point IPOPT
            polishes; when IPOPT improves on a group's value the group's other members are polished (the extra
            starts of "adaptive"/"global" only when the climb went above every value confirmed so far).
        rerun_failures: "auto": solve every requested start whose SQP run failed again with IPOPT.
        extra_tol, extra_lbfgs_memory: "auto": ``tol`` and ``lbfgs_memory`` of the starts an "adaptive" or
            "global" search adds beyond the requested ones (the IPOPT polish restores full accuracy; about 10 %
            cheaper per start on the superellipses at the same rate of starts reaching the best,
            docs/performance.md). The requested starts keep ``tol`` and ``lbfgs_memory``.
    """

    qpsol: str = "daqp"
    hessian: str = "limited-memory"
    lbfgs_memory: int = 20
    convexify: str | None = None
    max_iter: int = 100
    tol: float = 1e-6
    polish: int = 3
    rerun_failures: bool = True
    line_search: int = 3
    retry: bool = True
    extra_tol: float = 1e-4
    extra_lbfgs_memory: int = 40

    def __post_init__(self) -> None:
        for name, value, allowed in (("qpsol", self.qpsol, QP_SOLVERS), ("hessian", self.hessian, HESSIANS),
                                     ("convexify", self.convexify, CONVEXIFY)):
            if value not in allowed:
                raise GraspInputError(name, value, f"must be one of {allowed}")
        for name, low in (("max_iter", 1), ("polish", 1), ("lbfgs_memory", 1), ("line_search", 0),
                          ("extra_lbfgs_memory", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise GraspInputError(name, value, f"must be an integer >= {low}")
        if not isinstance(self.retry, bool):
            raise GraspInputError("retry", self.retry, "must be true or false")
        for name in ("tol", "extra_tol"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value > 0):
                raise GraspInputError(name, value, "must be a positive number")

    def for_extras(self) -> SQPOptions:
        """The options of the extra starts of "auto" (``extra_tol``, ``extra_lbfgs_memory``)."""
        return dataclasses.replace(self, tol=self.extra_tol, lbfgs_memory=self.extra_lbfgs_memory)

    def nlpsol_options(self) -> dict:
        """The ``sqpmethod`` options dict."""
        opts = {"qpsol": self.qpsol, "qpsol_options": {"error_on_fail": False, **copy.deepcopy(_QP_QUIET[self.qpsol])},
                "hessian_approximation": self.hessian, "max_iter": self.max_iter, "tol_pr": self.tol,
                "tol_du": self.tol, "lbfgs_memory": self.lbfgs_memory, "max_iter_ls": self.line_search,
                "print_header": False,
                "print_iteration": False, "print_status": False, "print_time": False, "error_on_fail": False}
        if self.convexify is not None:
            opts["convexify_strategy"] = self.convexify
        return opts


DEFAULT_SQP = SQPOptions()
_EYE3 = np.eye(3)
_EYE3.setflags(write=False)


def pivot_order(A: np.ndarray) -> tuple[int, ...]:
    """Diagonal-pivoting (pivoted Cholesky) order of ``A - lambda_min(A) I``: largest remaining pivot first.

    Factorizing the epigraph slack in this order puts the (near-)null directions of ``M* - t* I`` last, so
    the ill-determined entries of L are confined to its trailing block.
    """
    A = 0.5 * (A + A.T)
    n = len(A)
    shift = float(fastcalls.eigvalsh(A)[0])
    B = A.tolist()  # plain floats: the n x n (3 x 3) elimination costs less than numpy's per-call overhead
    for i in range(n):
        B[i][i] -= shift
    order, remaining = [], list(range(n))
    while remaining:
        k = max(remaining, key=lambda i: B[i][i])
        order.append(k)
        remaining.remove(k)
        pivot = B[k][k]
        if pivot > 0:
            root = math.sqrt(pivot)
            v = [B[i][k] / root for i in range(n)]
            B = [[B[i][j] - v[i] * v[j] for j in range(n)] for i in range(n)]
    return tuple(order)


def estimated_unseen(n: int, w: int) -> float:
    """Expected number of local optima not yet seen after ``n`` successful starts reached ``w`` distinct ones.

    Boender and Rinnooy Kan's Bayesian estimate of the total, ``w (n - 1) / (n - w - 2)``, minus ``w`` (uniform
    prior on the number of optima, basins of unknown relative size); infinite while ``n <= w + 2``.
    """
    if w < 1:
        return math.inf
    if n <= w + 2:
        return math.inf
    return w * (n - 1) / (n - w - 2) - w


def cluster_optima(points, *, rtol: float = OPTIMUM_RTOL) -> tuple[LocalOptimum, ...]:
    """Group end points ``(value N/m, locations per finger)`` into distinct optima by value, best first.

    Sorted by value, an end point joins the current optimum when its value is within ``rtol`` (relative) of that
    optimum's best member, whose value and locations the optimum keeps.
    """
    optima: list[list] = []  # [value, locations, count]
    for value, locations in sorted(points, key=lambda q: -q[0]):
        if optima and abs(value - optima[-1][0]) <= rtol * max(abs(value), abs(optima[-1][0])):
            optima[-1][2] += 1
        else:
            optima.append([value, tuple(locations), 1])
    return tuple(LocalOptimum(value=float(v), locations=loc, n_starts=c) for v, loc, c in optima)


def _count_distinct(values, rtol: float = OPTIMUM_RTOL, *, ascending: bool = False) -> int:
    """How many optima :func:`cluster_optima` makes of these values (the same rule, values only); ``ascending``:
    ``values`` is a list sorted in ascending order already (the search keeps one, see :meth:`Search.screen`)."""
    count, head = 0, math.nan
    for value in (reversed(values) if ascending else sorted(values, reverse=True)):
        if not (count and abs(value - head) <= rtol * max(abs(value), abs(head))):
            count, head = count + 1, value
    return count


@dataclass(frozen=True)
class SearchPlan:
    """How one solve call searches.

    Attributes:
        method: "auto", "ipopt" or "sqp".
        strategy: "multistart", "adaptive" or "global".
        n_min: starts always run (the requested multistart).
        budget: most starts run (``n_min`` for "multistart" and warm-started solves).
        unseen: stop once :func:`estimated_unseen` is below this.
        polish: "auto": value groups polished by IPOPT, in multiples of ``SQPOptions.polish``.
        batch: starts added between two checks of the stopping rule.
    """

    method: str
    strategy: str
    n_min: int
    budget: int
    unseen: float = 1.0
    polish: int = 1
    batch: int = 10


def make_plan(method: str, strategy: str, n_min: int, max_starts: int | None, *, free_locations: bool,
              warm: bool) -> SearchPlan:
    """The plan of a solve call; ``max_starts`` None: 10 (adaptive) or 50 (global) times ``n_min``, at least 100
    (adaptive) or 500 (global). Without free locations, or from a warm start, exactly ``n_min`` starts run; a
    warm-started "auto" solve is an IPOPT solve."""
    if method not in METHODS:
        raise GraspInputError("solver.method", method, f"must be one of {METHODS}")
    if strategy not in STRATEGIES:
        raise GraspInputError("solver.strategy", strategy, f"must be one of {STRATEGIES}")
    if warm and method == "auto":
        method = "ipopt"  # a warm start is (near) an optimum already: IPOPT from it directly
    if strategy == "multistart" or warm or not free_locations:
        return SearchPlan(method, strategy, n_min, n_min)
    factor, floor = (50, 500) if strategy == "global" else (10, 100)
    budget = max(n_min, max_starts if max_starts is not None else max(factor * n_min, floor))
    if strategy == "global":
        return SearchPlan(method, strategy, n_min, budget, unseen=0.25, polish=2, batch=20)
    return SearchPlan(method, strategy, n_min, budget, unseen=1.0)


class Search:
    """Runs the starts of one solve call (``context``: the call's numbers, see ``graspopt.optimize``).

    ``opt`` (a ``GraspOptimizer``) provides ``complete_start``, ``ipopt_solver(order)``, ``warm_solver(order)``,
    ``sqp_solver(order, options)``, ``location_slots`` and ``design_mask``; ``context`` provides ``run(x0,
    solver)``, ``no_start(message)``, ``with_multipliers(lam_x, lam_g)``, ``problem``, ``lo``, ``hi``, ``p`` and
    ``sc``. ``starts(n)`` gives the first n scaled start designs (one seeded stream); ``progress(done, total)`` is
    called after each start; ``sqp`` configures the fast method.
    """

    def __init__(self, opt, context, starts, plan: SearchPlan, progress=None, sqp: SQPOptions | None = None):
        self.opt, self.context, self.starts, self.plan, self.progress = opt, context, starts, plan, progress
        self.sqp = DEFAULT_SQP if sqp is None else sqp
        self.orders: list[tuple[int, ...]] = []
        self._order, self._best = IDENTITY_ORDER, -math.inf
        self.scale = 1e-9 * context.sc.s_ref
        self._epigraph_slots = None
        self._orders_of: dict[int, tuple] = {}  # id(run) -> (run, its pivot order), the runs that set a new best
        self._run_orders: dict[int, tuple] = {}  # id(run) -> (run, the pivot order it ran in), every start's run
        # "auto": the extra starts beyond the requested ones with the cheaper options
        self._extra_sqp = self.sqp.for_extras() if plan.method == "auto" else self.sqp
        self._location_index = [i for _, i in opt.location_slots if i is not None]
        #: "auto": screened starts rerun by IPOPT from their own start (index -> SQP run time, s), and the count
        #: of those reruns that did / did not reach the best value so far
        self.reruns: dict[int, float] = {}
        self._rerun_hits = self._rerun_misses = 0
        self.rerun_time = 0.0  # s, every IPOPT rerun of a screened start

    # ---- runs
    def _sqp_options(self, index: int) -> SQPOptions:
        return self.sqp if index < self.plan.n_min else self._extra_sqp

    def _run_start(self, z, method: str):
        index = len(self.orders)
        self.orders.append(self._order)
        try:
            x0 = self.opt.complete_start(z, self.context.p, self.context.lo, self._order)
        except (np.linalg.LinAlgError, RuntimeError, ValueError) as exc:
            return self.context.no_start(f"no start point: {exc}", exc)
        if method == "ipopt":
            run = self.context.run(x0, self.opt.ipopt_solver(self._order))
        else:
            options = self._sqp_options(index)
            run = self.context.run(x0, self.opt.sqp_solver(self._order, options))
            if run.status == Status.ERROR and options.retry and options.line_search == 0:
                # a diverged full-step SQP run: the same start once more with the line search
                first = run.time
                run = self.context.run(x0, self.opt.sqp_solver(self._order,
                                                               dataclasses.replace(options, line_search=3)))
                run.time += first
        if method == "sqp" and self.plan.method == "auto" and self._should_rerun(run):
            sqp_time, best = run.time, self._best
            again = self.context.run(x0, self.opt.ipopt_solver(self._order))
            if is_success(again.status) and again.value >= best - BEST_RTOL * max(abs(best), self.scale):
                self._rerun_hits += 1
            else:
                self._rerun_misses += 1
            self.rerun_time += again.time
            if is_success(again.status) and again.value > run.value:
                self.reruns[index] = sqp_time
                again.time += sqp_time
                run = again
            else:
                run.time += again.time  # the start's time includes the rerun tried
        self._run_orders[id(run)] = (run, self.orders[index])
        if is_success(run.status) and run.value > self._best and run.M is not None:
            self._best, self._order = run.value, pivot_order(run.M)
            self._orders_of[id(run)] = (run, self._order)  # the polish of this run reuses it
        return run

    def _should_rerun(self, run) -> bool:
        """"auto": an SQP run that converged below the best value so far with a location on one of its bounds is
        run again by IPOPT from the same start, while such reruns pay: as long as at least half of them (counting
        one prior hit and one prior miss) reached the best value so far.

        The SQP is an active-set method: from many starts of l_bracket (per-piece location bounds) it stops where
        a location reached its bound (1199.3, 1056.1, 409.0 N/m) while IPOPT's interior path from the same start
        reaches the best (1425.55 N/m) from 59 of 60 starts; on problems where IPOPT from such a start is no
        better (the superellipses) the first misses stop the reruns (docs/performance.md)."""
        if not (is_success(run.status) and math.isfinite(self._best) and run.x is not None
                and run.value < self._best - BEST_RTOL * max(abs(self._best), self.scale)):
            return False
        if (self._rerun_hits + 1) < (self._rerun_misses + 1):
            return False
        lo, hi = self.context.lo, self.context.hi
        return any(min(run.x[i] - lo[i], hi[i] - run.x[i]) <= BOUND_FRACTION * (hi[i] - lo[i])
                   for i in self._location_index)

    def locations(self, run) -> tuple[float | None, ...]:
        """Per finger the location parameter at a run's end point (fixed: the problem's; frame: None)."""
        problem = self.context.problem
        out = []
        for (_, i), finger in zip(self.opt.location_slots, problem.fingers, strict=True):
            if i is not None:
                out.append(float(run.x[i]))
            else:
                out.append(None if finger.frame is not None else float(finger.location.value[0]))
        return tuple(out)

    def optima(self, runs, values=None) -> tuple[LocalOptimum, ...]:
        """The distinct optima the successful ``runs`` reached (``values``: per run, default the runs' own)."""
        values = [r.value for r in runs] if values is None else values
        points = [(v, self.locations(r)) for r, v in zip(runs, values, strict=True)
                  if is_success(r.status) and math.isfinite(v) and r.x is not None]
        return cluster_optima(points)

    def screen(self, method: str) -> list:
        """Run starts with ``method`` until the plan's stopping rule or budget says stop."""
        plan, runs = self.plan, []
        total = plan.n_min
        # kept up to date run by run, so that a check of the stopping rule costs no scan of every run: the values
        # of the successful runs (sorted ascending; the distinct values only, no locations needed to count them)
        # and the runs stopped by their iteration limit (the candidates of _crawling)
        ok: list[float] = []
        limited: list = []
        while True:
            for z in self.starts(total)[len(runs):]:
                run = self._run_start(z, method)
                runs.append(run)
                if is_success(run.status) and math.isfinite(run.value) and run.x is not None:
                    bisect.insort(ok, run.value)
                elif run.status == Status.ITERATION_LIMIT:
                    limited.append(run)
                if self.progress is not None:
                    self.progress(len(runs), total)
            if len(runs) >= plan.budget:
                return runs
            # an SQP run stopped by its iteration limit just below the best value (BFGS crawling at a degenerate
            # optimum: half the starts of problems/hard/ellipse_four_mixed.toml) is one more sample of the best
            # basin: it counts as a start that reached an optimum already seen
            top = ok[-1] if ok else math.nan
            near = sum(1 for r in limited if self._crawling(r, top)) if ok else 0
            unseen = estimated_unseen(len(ok) + near, _count_distinct(ok, ascending=True))
            if unseen < plan.unseen or (len(runs) == plan.n_min and math.isinf(unseen)):
                # enough starts; or too few requested to estimate anything (a study or sweep asking for one or
                # two starts per case): exactly those
                return runs
            total = min(plan.budget, len(runs) + plan.batch)

    # ---- the method's runs -> the reported runs
    def groups(self, runs) -> list[list[int]]:
        """Successful runs grouped by value (within BEST_RTOL of the group's largest), the best few."""
        ok = sorted((i for i, r in enumerate(runs) if is_success(r.status) and math.isfinite(r.value)
                     and r.x is not None), key=lambda i: -runs[i].value)
        groups: list[list[int]] = []
        for i in ok:
            head = runs[groups[-1][0]].value if groups else math.nan
            if groups and abs(runs[i].value - head) <= BEST_RTOL * max(abs(head), self.scale):
                groups[-1].append(i)
            elif len(groups) == self.plan.polish * self.sqp.polish:
                break
            else:
                groups.append([i])
        return groups

    def _recomplete(self, x: np.ndarray, M: np.ndarray, order) -> np.ndarray:
        """``x`` with the epigraph variables moved off their degenerate optimum values: t = lambda_min(M) -
        RECOMPLETE_DELTA |lambda_min(M)| and L = chol((M - t I)[order, order]) (design and slacks kept).

        At an SQP optimum t = lambda_min(M), so the last pivot of L is zero, on its bound L_ii >= 0: a degenerate
        start for an interior-point method (measured on the flagship: 33 IPOPT iterations from the raw SQP point,
        10 from the re-completed one, the same optimum; docs/performance.md)."""
        if self._epigraph_slots is None:
            names = {n: i for i, n in enumerate(self.opt.x_names)}
            self._epigraph_slots = (names["t"], [(names[f"L{i}{j}"], i, j) for i in range(3) for j in range(i + 1)])
        t_index, l_slots = self._epigraph_slots
        A = 0.5 * (M + M.T)
        lam = float(fastcalls.eigvalsh(A)[0])
        t0 = lam - RECOMPLETE_DELTA * max(abs(lam), 1e-12)
        shifted = A - t0 * _EYE3
        perm = list(order)
        try:
            L = fastcalls.cholesky(shifted[perm][:, perm])
        except np.linalg.LinAlgError:
            return x
        out = x.copy()
        out[t_index] = t0
        for k, i, j in l_slots:
            out[k] = L[i, j]
        return np.minimum(np.maximum(out, self.context.lo), self.context.hi)

    def _refine(self, run, order):
        """The SQP end point ``run`` (computed in pivot ``order``) refined by Newton steps on its active-set KKT
        system: (x, lam_x, lam_g), or None where a step is not finite.

        The active set is the SQP's: the rows with a nonzero multiplier (and the equalities) held at the bound their
        multiplier's sign names, the variables with a nonzero bound multiplier, or within REFINE_BOUND_RTOL of a
        bound, held on it. Each step solves [H_FF J_AF'; J_AF 0] [dx_F; dlam_A] = -[grad_x L_F; g_A - bound_A]
        (least squares through regularized normal equations: at the flagship's optimum the KKT matrix is
        singular, the optimum a curve of designs), at
        most REFINE_STEPS steps, stopping at a residual of REFINE_RESIDUAL. The multipliers of the held variables
        are then -grad_x L there. From the SQP's ~1e-6 two steps reach ~1e-13 on the flagship sweep. The point is
        only a candidate: IPOPT's own convergence test judges it (:meth:`_polish`)."""
        ctx, opt = self.context, self.opt
        lo, hi, lbg, ubg, p = ctx.lo, ctx.hi, ctx.lbg, ctx.ubg, ctx.p
        x = np.minimum(np.maximum(run.x, lo), hi)
        lam_x, lam_g = run.lam_x, np.array(run.lam_g, dtype=float)
        active = (lbg == ubg) | (lam_g != 0.0)
        target = np.where(lam_g > 0.0, ubg, lbg)
        with np.errstate(invalid="ignore"):  # an infinite bound: never near
            near_lo = x <= lo + REFINE_BOUND_RTOL * (1.0 + np.abs(lo))
            near_hi = x >= hi - REFINE_BOUND_RTOL * (1.0 + np.abs(hi))
        held = (lam_x != 0.0) | near_lo | near_hi
        upper = (lam_x > 0.0) | ((lam_x == 0.0) & near_hi & ~near_lo)
        x[held] = np.where(upper, hi, lo)[held]
        free = ~held
        lam_g[~active] = 0.0
        rows, free_index = np.flatnonzero(active), np.flatnonzero(free)
        n_free = len(free_index)
        size = n_free + len(rows)
        ff, rf = np.ix_(free_index, free_index), np.ix_(rows, free_index)
        K, r = np.zeros((size, size)), np.empty(size)
        for step in range(REFINE_STEPS + 1):
            g, J, grad, H = opt.kkt_values(x, p, lam_g, order)
            stationarity = grad + lam_g @ J
            r[:n_free], r[n_free:] = stationarity[free_index], g[rows] - target[rows]
            residual = float(np.abs(r).max(initial=0.0))
            if not math.isfinite(residual):
                return None
            if residual <= REFINE_RESIDUAL or step == REFINE_STEPS:
                break
            J_active = J[rf]
            K[:n_free, :n_free], K[:n_free, n_free:], K[n_free:, :n_free] = H[ff], J_active.T, J_active
            # the least-squares step through K's regularized normal equations (K is symmetric): K K + mu I is
            # positive definite, and its solution is the minimum-norm one up to mu / sigma^2 in each direction
            normal = K @ K
            normal.flat[::size + 1] += REFINE_REGULARIZATION * max(float(normal.diagonal().max()), 1e-300)
            try:
                d = np.linalg.solve(normal, -(K @ r))
            except np.linalg.LinAlgError:  # a non-finite Hessian entry
                return None
            if not np.isfinite(d).all():
                return None
            x[free_index] += d[:n_free]
            lam_g[rows] += d[n_free:]
        lam_x_held = np.zeros_like(x)
        lam_x_held[held] = -stationarity[held]
        return np.minimum(np.maximum(x, lo), hi), lam_x_held, lam_g

    @staticmethod
    def _crawling(run, top: float) -> bool:
        """Stopped by the iteration limit at a point feasible to CONTINUE_VIOLATION, its value within CONTINUE_RTOL
        below ``top`` (N/m) and not above it."""
        return (run.status == Status.ITERATION_LIMIT and run.x is not None and math.isfinite(run.value)
                and run.violation <= CONTINUE_VIOLATION and top - CONTINUE_RTOL * abs(top) <= run.value <= top)

    def _continuable(self, run, top: float) -> bool:
        """An SQP run stopped by its iteration limit at a point feasible to CONTINUE_VIOLATION (scaled), with its
        multipliers, within CONTINUE_RTOL of the best SQP value ``top``: the warm polish continues it (slow BFGS
        convergence at a degenerate optimum, e.g. problems/hard/ellipse_four_mixed.toml) instead of a cold IPOPT
        rerun of the start. Farther below, the cold rerun (IPOPT's own verdict on the start) is kept: continued
        there, the warm polish stays in that start's lower basin where IPOPT from the start can reach the best
        (l_bracket: 40 instead of 43 of 60 starts reaching the best)."""
        return (run.status == Status.ITERATION_LIMIT and run.x is not None and run.M is not None
                and run.lam_x is not None and run.lam_g is not None and math.isfinite(run.value)
                and run.violation <= CONTINUE_VIOLATION and run.value >= top - CONTINUE_RTOL * abs(top))

    def _polish(self, run, z, cold_first: bool = False):
        """IPOPT from an SQP end point, two ways: warm (its point, clipped to the bounds, and its multipliers: IPOPT
        stays in that basin) and cold (its design completed as a fresh start: IPOPT can climb out of a spurious
        SQP stationary point). The first way tried (warm unless ``cold_first``) is kept when it succeeds at the SQP's
        value or above; otherwise the other is run too and the better kept. (Measured: a cold start from a
        converged point on location bounds can leave the best basin; a warm start from a spurious stationary point
        stays at it.)"""
        ctx, opt = self.context, self.opt
        x = np.minimum(np.maximum(run.x, ctx.lo), ctx.hi)
        known = self._orders_of.get(id(run))
        order = known[1] if known is not None and known[0] is run else pivot_order(run.M)
        tol = BEST_RTOL * max(abs(run.value), self.scale)

        def warm():
            if run.lam_x is None or run.lam_g is None:
                return None
            x0 = self._recomplete(x, run.M, order)
            return ctx.with_multipliers(run.lam_x, run.lam_g).run(x0, opt.warm_solver(order))

        def cold():
            x0 = opt.complete_start(np.where(opt.design_mask, x, z), ctx.p, ctx.lo, order)
            return ctx.run(x0, opt.ipopt_solver(order))

        spent = 0.0  # s, a refined point IPOPT did not accept
        if not cold_first and run.lam_x is not None and run.lam_g is not None:
            ran = self._run_orders.get(id(run))
            if ran is not None and ran[0] is run:
                # the SQP end point refined by Newton steps (in the order it ran in), judged by IPOPT's convergence
                # test without an iteration: on the flagship sweep 0.3 ms instead of ~12 warm iterations (2.9 ms)
                started = time.perf_counter()
                point = self._refine(run, ran[1])
                spent = time.perf_counter() - started  # the refinement counts as solver time, with the IPOPT call
                if point is not None:
                    checked = ctx.with_multipliers(point[1], point[2]).run(point[0], opt.confirm_solver(ran[1]))
                    checked.time += spent
                    if is_success(checked.status) and checked.value >= run.value - tol:
                        return checked
                    spent = checked.time
        ways = (cold, warm) if cold_first else (warm, cold)
        first = ways[0]()
        if first is not None and is_success(first.status) and first.value >= run.value - tol:
            first.time += spent
            return first
        second = ways[1]()
        done = [r for r in (first, second) if r is not None]
        total = spent + sum(r.time for r in done)
        ok = [r for r in done if is_success(r.status)]
        best = max(ok, key=lambda r: r.value) if ok else done[-1]
        best.time = total  # both IPOPT calls count as the polish's time
        return best

    def execute(self) -> Outcome:
        """Run the plan: the runs per start and the run(s) the result is built from."""
        method = self.plan.method
        if method in ("ipopt", "sqp"):
            runs = self.screen(method)
            return Outcome(runs, runs, None, {})
        screened = self.screen("sqp")
        starts = self.starts(len(screened))
        groups = self.groups(screened)
        if not groups:  # no SQP start succeeded: every screened start with IPOPT
            self.orders, self._order, self._best = [], IDENTITY_ORDER, -math.inf
            runs = [self._run_start(z, "ipopt") for z in self.starts(len(screened))]
            return Outcome(runs, runs, None, {"screen": sum(r.time for r in screened)})
        polished: dict[int, object] = {}
        confirmed: list[float] = []  # IPOPT values of the groups polished so far
        for rank, group in enumerate(groups):
            if rank > 0 and self.plan.strategy == "adaptive" and min(group) >= self.plan.n_min:
                # a lower value reached only by extra starts: not polished (measured on the hard problems and
                # flagship_sliding, 30-40 seeds each: such polishes never improved on the best group's, and
                # cost 9-35 ms per solve; docs/performance.md)
                continue
            head = screened[group[0]].value
            tol = BEST_RTOL * max(abs(head), self.scale)
            for n, i in enumerate(group):
                # below the best group the SQP may have stopped at a stationary point that is no optimum: there
                # the cold polish (which can climb out) goes first
                if i in self.reruns:  # already IPOPT's run from its start
                    polished[i] = run = screened[i]
                else:
                    polished[i] = run = self._polish(screened[i], starts[i], cold_first=rank > 0)
                if is_success(run.status) and run.value - head > tol:
                    # IPOPT left this SQP end point for a better one (a stationary point of the epigraph NLP that
                    # is not a local optimum): the group's other members are polished too, every requested start
                    # (so each is judged by IPOPT); the extra starts of "adaptive"/"global" only when it climbed
                    # above every value confirmed so far (the members of one group are one stationary point:
                    # landing on a value already known, the others land there too; docs/performance.md)
                    landed = any(abs(run.value - v) <= BEST_RTOL * max(abs(v), self.scale) or v > run.value
                                 for v in confirmed)
                    confirmed.append(run.value)
                    for j in group[n + 1:]:
                        if (j < self.plan.n_min or not landed) and j not in self.reruns:
                            polished[j] = self._polish(screened[j], starts[j], cold_first=True)
                    break
                if is_success(run.status):
                    confirmed.append(run.value)
                if is_success(run.status) and run.value >= head - tol:
                    break  # IPOPT confirms the group's value
                if n + 1 >= MAX_POLISH_TRIES:
                    break  # IPOPT drifted away from this value from every member tried
        if self.sqp.rerun_failures:
            for i, run in enumerate(screened[:self.plan.n_min]):
                if not is_success(run.status):
                    if self._continuable(run, screened[groups[0][0]].value):
                        # the SQP ran out of iterations at a (nearly) feasible point: IPOPT continues from it
                        polished[i] = self._polish(run, starts[i])
                        continue
                    try:
                        x0 = self.opt.complete_start(starts[i], self.context.p, self.context.lo,
                                                      self.orders[i])
                    except (np.linalg.LinAlgError, RuntimeError, ValueError):
                        continue
                    polished[i] = self.context.run(x0, self.opt.ipopt_solver(self.orders[i]))
        best = max((i for i in polished if is_success(polished[i].status)), key=lambda i: polished[i].value,
                   default=None)
        merged = [polished.get(i, r) for i, r in enumerate(screened)]
        top = polished[best].value if best is not None else math.nan
        tol = BEST_RTOL * max(abs(top), self.scale)
        # an unpolished SQP end point within BEST_RTOL above IPOPT's best is that optimum, feasible only to the SQP's
        # 1e-6: it is recorded at IPOPT's value (otherwise the values would exceed the returned optimum by ~1e-9)
        values = [top if (i not in polished and is_success(r.status) and top < r.value <= top + tol) else r.value
                  for i, r in enumerate(merged)]
        times = [screened[i].time + (polished[i].time if i in polished and i not in self.reruns else 0.0)
                 for i in range(len(screened))]
        timings = {"screen": sum(r.time for r in screened) - self.rerun_time, "rerun": self.rerun_time,
                   "polish": sum(r.time for i, r in polished.items() if i not in self.reruns)}
        if best is None:  # IPOPT failed from every candidate: its verdict is reported (status, message)
            order = sorted(polished)
            return Outcome(merged, [polished[i] for i in order], None, timings, solve_times=times, index_map=order)
        return Outcome(merged, [polished[best]], best, timings, solve_times=times, values=values)


@dataclass
class Outcome:
    """What a :class:`Search` ran: ``runs`` per start (the polish's where a start was polished), ``reported``
    (the runs the result is built from), ``best_index`` (into ``runs``; None: ``reported`` are the starts),
    ``timings`` (s) and per-start ``solve_times`` (screening + polish)."""

    runs: list
    reported: list
    best_index: int | None
    timings: dict
    solve_times: list | None = None
    index_map: list | None = None  # reported[j] is runs[index_map[j]] (None: the same list)
    values: list | None = None  # per start value (N/m) for the summary (None: the runs' values)
