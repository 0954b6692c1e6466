"""graspopt against the tools a user could pick instead, on the flagship's own NLP (issue 16 item 4).

Every method solves the same epigraph NLP (graspopt.optimize.GraspOptimizer's variables, rows, bounds and scaled
parameters: maximize t s.t. D H D / s_ref - t I = L L^T and the design constraints) from the same K completed
starts (the IPOPT path's seeded starts: t0 = lambda_min - 5 %, L0 = chol), in one interleaved run (for each start,
every method in turn):

* graspopt IPOPT: the optimizer's own nlpsol call; graspopt SQP: the fast method (GraspOptimizer.sqp_solver);
* SciPy SLSQP with finite-difference gradients, SciPy SLSQP with exact CasADi gradients and Jacobians, SciPy
  trust-constr with exact CasADi first derivatives (BFGS Hessians);
* pydrake MathematicalProgram with IPOPT and with SNOPT (constraints evaluated by CasADi with exact Jacobians
  through AutoDiffXd), when pydrake is installed (``pip install -e ".[bench]"``); skipped cleanly otherwise.

Printed per method: the median wall time of one solve call (ms), the ratio to graspopt IPOPT's median, how many
starts end feasible (scaled violation <= 1e-6) at the best value graspopt reached (1e-6 relative), and the best
feasible value (N/m). A method's ratio counts only where it reaches that optimum. Also printed: whole
``graspopt.solve(multistart=K)`` and ``method="auto"`` calls per start.

Run: python benchmarks/bench_peers.py [--starts 5] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
from bench_sqp import prepare
from scipy.optimize import BFGS, Bounds, NonlinearConstraint, minimize

import graspopt
from graspopt import multistart as ms
from graspopt.optimize import _IDENTITY_ORDER, GraspOptimizer

ROOT = Path(__file__).resolve().parent.parent
RTOL = 1e-6
FEAS = 1e-6


class Nlp:
    """The optimizer's NLP in numbers: f = -t, g, their derivatives (CasADi), bounds, starts."""

    def __init__(self, problem, opt: GraspOptimizer, starts: int, seed: int):
        self.problem, self.opt = problem, opt
        context, designs, failed = prepare(opt, problem, starts, seed)
        if failed is not None:
            raise SystemExit(f"the problem cannot be solved: {failed.message}")
        self.context = context
        self.p = context.p
        self.lo, self.hi, self.lbg, self.ubg = context.lo, context.hi, context.lbg, context.ubg
        self.x0 = [opt._complete_start(z, self.p, self.lo, _IDENTITY_ORDER) for z in designs]
        xv, pv, t, g, _, _ = opt._nlp_parts
        gv = ca.vertcat(*g, *opt._epigraph_rows(_IDENTITY_ORDER))
        f = -t
        self.f = ca.Function("f", [xv, pv], [f])
        self.df = ca.Function("df", [xv, pv], [ca.gradient(f, xv)])
        self.g = ca.Function("g", [xv, pv], [gv])
        self.jg = ca.Function("jg", [xv, pv], [ca.densify(ca.jacobian(gv, xv))])
        self.eq = np.flatnonzero(self.lbg == self.ubg)
        self.low = np.flatnonzero((self.lbg != self.ubg) & np.isfinite(self.lbg))
        self.up = np.flatnonzero((self.lbg != self.ubg) & np.isfinite(self.ubg))
        self.t_index = opt._x_index["t"]

    def G(self, x) -> np.ndarray:
        return np.asarray(self.g(x, self.p), dtype=float).ravel()

    def J(self, x) -> np.ndarray:
        return np.asarray(self.jg(x, self.p), dtype=float)

    def value(self, x) -> tuple[float, float]:
        """(lambda_min of D H D in N/m, max scaled violation of rows and bounds) at x."""
        x = np.asarray(x, dtype=float)
        g = self.G(x)
        violation = max(float(np.max(np.maximum(self.lbg - g, g - self.ubg), initial=0.0)),
                        float(np.max(np.maximum(self.lo - x, x - self.hi), initial=0.0)))
        M = np.asarray(self.opt._aux(x, self.p)[0], dtype=float)
        return float(np.linalg.eigvalsh(0.5 * (M + M.T))[0] * self.context.sc.s_ref), violation

    # ---- SciPy
    def scipy_constraints(self, exact: bool) -> list[dict]:
        eq, low, up = self.eq, self.low, self.up
        cons = [{"type": "eq", "fun": lambda x: self.G(x)[eq]},
                {"type": "ineq", "fun": lambda x: np.concatenate([self.G(x)[low] - self.lbg[low],
                                                                  self.ubg[up] - self.G(x)[up]])}]
        if exact:
            cons[0]["jac"] = lambda x: self.J(x)[eq]
            cons[1]["jac"] = lambda x: np.vstack([self.J(x)[low], -self.J(x)[up]])
        return cons

    def bounds(self) -> Bounds:
        return Bounds(self.lo, self.hi)

    def fun(self, x) -> float:
        return float(self.f(x, self.p))

    def grad(self, x) -> np.ndarray:
        return np.asarray(self.df(x, self.p), dtype=float).ravel()


def slsqp(nlp: Nlp, x0, exact: bool):
    res = minimize(nlp.fun, x0, jac=nlp.grad if exact else None, method="SLSQP", bounds=nlp.bounds(),
                   constraints=nlp.scipy_constraints(exact), options={"maxiter": 500, "ftol": 1e-10})
    return res.x


def trust_constr(nlp: Nlp, x0):
    con = NonlinearConstraint(nlp.G, nlp.lbg, nlp.ubg, jac=nlp.J, hess=BFGS())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = minimize(nlp.fun, x0, jac=nlp.grad, hess=BFGS(), method="trust-constr", bounds=nlp.bounds(),
                       constraints=[con], options={"maxiter": 2000, "gtol": 1e-8, "xtol": 1e-10})
    return res.x


# ---- pydrake
def drake_methods(nlp: Nlp) -> dict:
    """name -> solve(x0) for the pydrake solvers that are installed and licensed (empty without pydrake)."""
    try:
        from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
        from pydrake.solvers import IpoptSolver, MathematicalProgram, SnoptSolver, SolverOptions
    except ImportError:
        return {}
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(len(nlp.lo), "x")
    lo, hi = nlp.lo.copy(), nlp.hi.copy()
    prog.AddBoundingBoxConstraint(lo, hi, x)
    c = np.zeros(len(lo))
    c[nlp.t_index] = -1.0
    prog.AddLinearCost(c, 0.0, x)

    def rows(z):
        if z.dtype == object:  # AutoDiffXd: value and chain rule through CasADi's exact Jacobian
            v = ExtractValue(z).ravel()
            return InitializeAutoDiff(nlp.G(v), nlp.J(v) @ ExtractGradient(z)).ravel()
        return nlp.G(z)

    prog.AddConstraint(rows, nlp.lbg, nlp.ubg, x)
    out = {}
    for name, solver, opts in (("pydrake IPOPT", IpoptSolver(), {"tol": 1e-8, "print_level": 0}),
                               ("pydrake SNOPT", SnoptSolver(), {"Major optimality tolerance": 1e-8,
                                                                 "Major feasibility tolerance": 1e-9})):
        if not solver.available() or not solver.enabled():
            print(f"  {name}: not available in this pydrake build, skipped")
            continue
        options = SolverOptions()
        for key, value in opts.items():
            options.SetOption(solver.solver_id(), key, value)

        def solve(x0, solver=solver, options=options):
            return np.asarray(solver.Solve(prog, x0, options).GetSolution(x), dtype=float)

        out[name] = solve
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--starts", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--problem", default="flagship")
    args = ap.parse_args(argv)
    problem = graspopt.load_problem(ROOT / "problems" / f"{args.problem}.toml")
    opt = GraspOptimizer(problem)
    nlp = Nlp(problem, opt, args.starts, args.seed)
    sqp = opt.sqp_solver(ms.IDENTITY_ORDER, ms.DEFAULT_SQP)
    dm = nlp.context._dm

    def via(solver):
        return lambda x0: np.asarray(solver(x0=ca.DM(x0), **dm)["x"], dtype=float).ravel()

    methods = {"graspopt IPOPT": via(opt._solver), "graspopt SQP (daqp, BFGS)": via(sqp),
               "SciPy SLSQP (finite differences)": lambda x0: slsqp(nlp, x0, exact=False),
               "SciPy SLSQP (exact CasADi derivatives)": lambda x0: slsqp(nlp, x0, exact=True),
               "SciPy trust-constr (exact 1st, BFGS)": lambda x0: trust_constr(nlp, x0)}
    drake = drake_methods(nlp)
    if not drake:
        print("  pydrake not installed (pip install drake, or the bench extra): pydrake rows skipped")
    methods.update(drake)
    for solve in methods.values():  # warm-up (first calls allocate)
        solve(nlp.x0[0])
    times = {m: [] for m in methods}
    ends = {m: [] for m in methods}
    whole = {"graspopt.solve (IPOPT path)": [], "graspopt auto": []}
    for x0 in nlp.x0:  # interleaved: every method on this start, then the next start
        for name, solve in methods.items():
            start = time.perf_counter()
            x = solve(x0)
            times[name].append(time.perf_counter() - start)
            ends[name].append(nlp.value(x))
    for _ in range(3):
        start = time.perf_counter()
        graspopt.solve(problem, multistart=args.starts, seed=args.seed, method="ipopt", strategy="multistart")
        whole["graspopt.solve (IPOPT path)"].append((time.perf_counter() - start) / args.starts)
        start = time.perf_counter()
        opt.solve(problem, multistart=args.starts, seed=args.seed, method="auto", strategy="multistart")
        whole["graspopt auto"].append((time.perf_counter() - start) / args.starts)
    feasible = [v for m in ("graspopt IPOPT", "graspopt SQP (daqp, BFGS)") for v, viol in ends[m] if viol <= FEAS]
    top = max(feasible)
    ref = statistics.median(times["graspopt IPOPT"])
    print(f"\n{args.problem}: {args.starts} starts (seed {args.seed}), best value graspopt reached {top:.10g} N/m")
    print(f"| {'method':40s} | median ms/solve | x graspopt IPOPT | reach best | best feasible value (N/m) |")
    print(f"|{'-' * 42}|-----------------|------------------|------------|---------------------------|")
    for name in methods:
        med = statistics.median(times[name])
        ok = [v for v, viol in ends[name] if viol <= FEAS]
        n_best = sum(1 for v in ok if abs(v - top) <= RTOL * abs(top))
        best = max(ok, default=math.nan)
        ratio = f"{med / ref:16.2f}" if n_best else f"{'(no optimum)':>16s}"
        print(f"| {name:40s} | {med * 1e3:15.3f} | {ratio} | {n_best:4d} / {len(ends[name]):3d} | {best:25.10g} |")
    for name, values in whole.items():
        med = statistics.median(values)
        label = name + " per start"
        print(f"| {label:40s} | {med * 1e3:15.3f} | {med / ref:16.2f} | {'':10s} | {'(whole call)':>25s} |")


if __name__ == "__main__":
    main()
