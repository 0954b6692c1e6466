"""Fast path (prototype of issue 16): screen multi-start starts with CasADi SQP, polish the best with IPOPT.

The NLP is the optimizer's own epigraph formulation (``maximize t`` s.t. ``D H D / s_ref - t I = P L L^T P^T`` and the
design constraints; see docs/optimizer.md), taken from :class:`graspopt.optimize.GraspOptimizer`'s symbolic parts,
with the same parameters, bounds, seeded starts and Cholesky pivot-order rule as the IPOPT path. Only the nlpsol
plugin differs:

* :func:`sqp_solve` runs every start with ``sqpmethod`` (a small dense QP solver, quasi-Newton Hessian);
* :func:`screen_and_polish` ("auto") runs every start with the fast method, then IPOPT from the best *distinct*
  end points (distinct min eigenvalues, N/m), so the returned optimum, its multipliers and status are IPOPT's.

This module reads private members of :mod:`graspopt.optimize` on purpose: it is the measured prototype of an
integration into that module (``[solver] method``), not a second optimizer.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
import weakref
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .conventions import is_success
from .model import GraspInputError
from .optimize import (
    _IDENTITY_ORDER,
    BEST_RTOL,
    GraspOptimizer,
    _Context,
    _pivot_order,
    _Run,
    _scales,
)
from .problem import Problem
from .result import MultistartSummary, SolveResult

__all__ = ["FastOptions", "Screening", "build_solver", "screen", "sqp_solve", "screen_and_polish"]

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
class FastOptions:
    """The fast method: CasADi ``sqpmethod`` on the optimizer's NLP.

    Attributes:
        qpsol: QP solver plugin (one of :data:`QP_SOLVERS`).
        hessian: "limited-memory" (BFGS) or "exact" (the Lagrangian Hessian; indefinite, needs ``convexify``).
        lbfgs_memory: BFGS memory (CasADi's default is 10; 20 reached the best from more starts).
        convexify: None or a ``convexify_strategy`` of sqpmethod ("regularize", "eigen-clip", "eigen-reflect").
        max_iter: SQP iteration limit.
        tol: ``tol_pr`` and ``tol_du`` of sqpmethod (scaled NLP units; 1e-6 screens faster and more starts
            succeed than at 1e-8, and the IPOPT polish restores full accuracy).
        polish: number of distinct best screening values (N/m, groups within BEST_RTOL) whose first end point is
            polished by IPOPT in :func:`screen_and_polish`; when IPOPT improves on a group's value (the SQP stopped
            at a stationary point that is no local optimum) every member of the group is polished.
        warm_polish: polish with IPOPT warm-started from the SQP point and multipliers (``mu_init`` 1e-4)
            rather than a cold start completed from the SQP design (t0 = lambda_min - 5 %, L0 = chol).
        rerun_failures: in :func:`screen_and_polish`, solve every start whose SQP run did not succeed again with
            IPOPT from the same start (the IPOPT path's run of that start), so no start is lost to an SQP failure.
    """

    qpsol: str = "daqp"
    hessian: str = "limited-memory"
    lbfgs_memory: int = 20
    convexify: str | None = None
    max_iter: int = 100
    tol: float = 1e-6
    polish: int = 3
    warm_polish: bool = False
    rerun_failures: bool = True

    def __post_init__(self) -> None:
        if self.qpsol not in QP_SOLVERS:
            raise ValueError(f"qpsol = {self.qpsol!r}: must be one of {QP_SOLVERS}")
        if self.hessian not in HESSIANS:
            raise ValueError(f"hessian = {self.hessian!r}: must be one of {HESSIANS}")
        if self.convexify not in CONVEXIFY:
            raise ValueError(f"convexify = {self.convexify!r}: must be one of {CONVEXIFY}")
        for name in ("max_iter", "polish", "lbfgs_memory"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} = {value!r}: must be an integer >= 1")
        if not (isinstance(self.tol, (int, float)) and math.isfinite(self.tol) and self.tol > 0):
            raise ValueError(f"tol = {self.tol!r}: must be a positive number")

    def nlpsol_options(self) -> dict:
        """The ``sqpmethod`` options dict."""
        opts = {"qpsol": self.qpsol, "qpsol_options": {"error_on_fail": False, **copy.deepcopy(_QP_QUIET[self.qpsol])},
                "hessian_approximation": self.hessian, "max_iter": self.max_iter, "tol_pr": self.tol,
                "tol_du": self.tol, "lbfgs_memory": self.lbfgs_memory, "print_header": False,
                "print_iteration": False, "print_status": False, "print_time": False, "error_on_fail": False}
        if self.convexify is not None:
            opts["convexify_strategy"] = self.convexify
        return opts


DEFAULT_OPTIONS = FastOptions()

# per optimizer: (plugin, frozen options, pivot order) -> nlpsol Function (built on first use)
_SOLVERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _freeze(value):
    if isinstance(value, dict):
        return tuple(sorted((k, _freeze(v)) for k, v in value.items()))
    return value


def build_solver(optimizer: GraspOptimizer, plugin: str, options: dict,
                 order: tuple[int, ...] = _IDENTITY_ORDER) -> ca.Function:
    """An nlpsol ``plugin`` on ``optimizer``'s epigraph NLP (pivot ``order``), cached on the optimizer.

    Same variables x, parameters p and rows g (names ``optimizer.x_names``, ``p_names``, ``g_names``) as the IPOPT
    solver; objective ``-t`` (t: the epigraph variable, scaled by s_ref).
    """
    if not isinstance(optimizer, GraspOptimizer):
        raise TypeError(f"build_solver needs a GraspOptimizer, got {type(optimizer).__name__}")
    cache = _SOLVERS.setdefault(optimizer, {})
    key = (plugin, _freeze(options), tuple(order))
    solver = cache.get(key)
    if solver is None:
        xv, pv, t, g, _, _ = optimizer._nlp_parts
        gv = ca.cse(ca.vertcat(*g, *optimizer._epigraph_rows(tuple(order))))
        solver = cache[key] = ca.nlpsol(f"graspopt_{plugin}", plugin, {"x": xv, "p": pv, "f": -t, "g": gv}, options)
    return solver


def _ipopt_options(optimizer: GraspOptimizer, warm: bool) -> dict:
    opts = dict(optimizer._opts)
    if warm:
        opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4,
                     "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9})
    return opts


@dataclass(frozen=True)
class Screening:
    """Every start of one solve call run with the fast method.

    Attributes:
        runs: per start, the run (end point, status, min eigenvalue in N/m, wall time of the solver call in s).
        orders: per start, the Cholesky pivot order of the slack it was solved with.
        context: the numbers of the call (parameters, bounds), shared with the polish.
        starts: per start, the design part of x0 (scaled).
    """

    runs: tuple
    orders: tuple
    context: _Context
    starts: tuple


def _prepare(optimizer: GraspOptimizer, problem: Problem, multistart: int | None, seed: int | None):
    """The IPOPT path's set-up (GraspOptimizer.solve): context, starts, or a failed SolveResult."""
    t_start = time.perf_counter()
    optimizer._check_structure(problem)
    n_starts = problem.solver.multistart if multistart is None else multistart
    if isinstance(n_starts, bool) or not isinstance(n_starts, (int, np.integer)) or n_starts < 1:
        raise GraspInputError("multistart", n_starts, "must be an integer >= 1")
    seed = problem.solver.seed if seed is None else seed
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise GraspInputError("seed", seed, "must be an integer")
    sc = _scales(problem)
    p = optimizer._parameters(problem, sc)
    lo, hi, conflicts = optimizer._design_bounds(problem, sc)
    lbg, ubg = optimizer._row_bounds(problem, sc)
    context = _Context(optimizer, problem, sc, p, lo, hi, lbg, ubg, int(seed), t_start)
    if conflicts:
        return context, None, context.failed("infeasible", "contradictory bounds", "bounds: " + "; ".join(conflicts))
    starts = optimizer._start_designs(problem, lo, hi, int(n_starts), int(seed), None)
    pre = context.constant_violations(starts[0])
    if pre:
        return context, None, context.failed("infeasible", "a constraint no free variable can change is violated",
                                             pre, x=starts[0])
    return context, starts, None


def screen(optimizer: GraspOptimizer, problem: Problem, *, multistart: int | None = None, seed: int | None = None,
           options: FastOptions = DEFAULT_OPTIONS, plugin: str = "sqpmethod",
           plugin_options: dict | None = None) -> Screening | SolveResult:
    """Run every seeded start of ``problem`` with the fast method (a failed SolveResult when nothing can run).

    Same starts as the IPOPT path (:meth:`GraspOptimizer.solve` with the same ``multistart`` and ``seed``), same
    pivot-order rule (M's own order until a start succeeds, then the diagonal-pivoting order at the best point).
    ``plugin``/``plugin_options`` replace sqpmethod and ``options`` (benchmarks of other nlpsol plugins).
    """
    context, starts, failed = _prepare(optimizer, problem, multistart, seed)
    if failed is not None:
        return failed
    opts = options.nlpsol_options() if plugin_options is None else plugin_options
    runs, orders = [], []
    order, best = _IDENTITY_ORDER, -math.inf
    for z in starts:
        orders.append(order)
        try:
            x0 = optimizer._complete_start(z, context.p, context.lo, order)
        except (np.linalg.LinAlgError, RuntimeError, ValueError) as exc:
            runs.append(_Run(None, None, None, "error", f"no start point: {exc}", 0, 0.0, math.nan, math.inf))
            continue
        run = context.run(x0, build_solver(optimizer, plugin, opts, order))
        runs.append(run)
        if is_success(run.status) and run.value > best and run.M is not None:
            best, order = run.value, _pivot_order(run.M)
    return Screening(tuple(runs), tuple(orders), context, tuple(starts))


def sqp_solve(optimizer: GraspOptimizer, problem: Problem, *, multistart: int | None = None,
              seed: int | None = None, options: FastOptions = DEFAULT_OPTIONS) -> SolveResult:
    """``method = "sqp"``: every start with the fast method; the result is the best SQP end point's."""
    screening = screen(optimizer, problem, multistart=multistart, seed=seed, options=options)
    if isinstance(screening, SolveResult):
        return screening
    return screening.context.finish(list(screening.runs))


def _groups(runs, scale: float, n: int) -> list[list[int]]:
    """The successful runs grouped by value (within BEST_RTOL of the group's largest), the ``n`` best groups."""
    ok = sorted((i for i, r in enumerate(runs) if is_success(r.status) and math.isfinite(r.value) and r.x is not None),
                key=lambda i: -runs[i].value)
    groups: list[list[int]] = []
    for i in ok:
        head = runs[groups[-1][0]].value if groups else math.nan
        if groups and abs(runs[i].value - head) <= BEST_RTOL * max(abs(head), scale):
            groups[-1].append(i)
        elif len(groups) == n:
            break
        else:
            groups.append([i])
    return groups


def _polish_run(optimizer: GraspOptimizer, context: _Context, run: _Run, z, order, warm: bool) -> _Run:
    solver = build_solver(optimizer, "ipopt", _ipopt_options(optimizer, warm), order)
    if warm:
        ctx = copy.copy(context)
        ctx._dm = {**context._dm, "lam_x0": ca.DM(run.lam_x), "lam_g0": ca.DM(run.lam_g)}
        return ctx.run(run.x, solver)
    design = np.where([kind in ("location", "stiffness", "force", "angle") for kind, _, _ in optimizer._x_kind],
                      np.minimum(np.maximum(run.x, context.lo), context.hi), z)
    x0 = optimizer._complete_start(design, context.p, context.lo, order)
    return context.run(x0, solver)


def screen_and_polish(optimizer: GraspOptimizer, problem: Problem, multistart: int | None = None,
                      seed: int | None = None, *, options: FastOptions = DEFAULT_OPTIONS) -> SolveResult:
    """``method = "auto"``: screen every start with SQP, polish the best distinct end points with IPOPT.

    The returned optimum, contacts, multipliers, status and iterations are those of IPOPT's best polish (the
    normal :class:`SolveResult` of the IPOPT path, same independent checks). ``multistart`` summarizes every
    start: the IPOPT value where a start was polished, the SQP value otherwise; ``n_reached_best`` counts starts
    within BEST_RTOL of IPOPT's best. When no SQP start succeeds every start is solved by IPOPT (the IPOPT path).
    ``timings["solve"]`` is the sum of all solver calls (screening and polish), ``timings["screen"]`` the SQP part.
    """
    screening = screen(optimizer, problem, multistart=multistart, seed=seed, options=options)
    if isinstance(screening, SolveResult):
        return screening
    context, runs = screening.context, list(screening.runs)
    screen_time = sum(r.time for r in runs)
    scale = 1e-9 * context.sc.s_ref
    groups = _groups(runs, scale, options.polish)
    if not groups:  # no SQP start succeeded: the IPOPT path
        return optimizer.solve(problem, multistart=len(runs), seed=context.seed)
    polished: dict[int, _Run] = {}

    def polish(i: int) -> _Run:
        polished[i] = _polish_run(optimizer, context, runs[i], screening.starts[i], _pivot_order(runs[i].M),
                                  options.warm_polish)
        return polished[i]

    for group in groups:
        head = runs[group[0]].value
        first = polish(group[0])
        if is_success(first.status) and first.value - head > BEST_RTOL * max(abs(head), scale):
            # IPOPT left this SQP end point for a better one (a stationary point of the epigraph NLP that is not
            # a local optimum): polish the group's other members too
            for i in group[1:]:
                polish(i)
    if options.rerun_failures:
        for i, run in enumerate(runs):
            if not is_success(run.status):
                try:
                    x0 = optimizer._complete_start(screening.starts[i], context.p, context.lo, screening.orders[i])
                except (np.linalg.LinAlgError, RuntimeError, ValueError):
                    continue
                polished[i] = context.run(x0, optimizer._solver_for(screening.orders[i]))
    best_polish = max((i for i in polished if is_success(polished[i].status)), key=lambda i: polished[i].value,
                      default=None)
    if best_polish is None:  # IPOPT failed from every candidate: the IPOPT path
        return optimizer.solve(problem, multistart=len(runs), seed=context.seed)
    result = context.finish([polished[best_polish]])
    top = polished[best_polish].value
    merged = [polished.get(i, r) for i, r in enumerate(runs)]
    ok_values = [r.value for r in merged if is_success(r.status) and math.isfinite(r.value)]
    n_best = sum(1 for v in ok_values if abs(v - top) <= BEST_RTOL * max(abs(top), scale))
    summary = MultistartSummary(
        n_starts=len(runs), n_reached_best=n_best, values=tuple(r.value for r in merged),
        statuses=tuple(r.status for r in merged), iterations=tuple(r.iterations for r in merged),
        solve_times=tuple(screening.runs[i].time + (polished[i].time if i in polished else 0.0)
                          for i in range(len(runs))),
        best_index=best_polish, rtol=BEST_RTOL)
    polish_time = sum(r.time for r in polished.values())
    timings = {**result.timings, "solve": screen_time + polish_time, "screen": screen_time, "polish": polish_time,
               "best_start": polished[best_polish].time, "total": time.perf_counter() - context.t_start}
    return dataclasses.replace(result, multistart=summary, timings=timings)
