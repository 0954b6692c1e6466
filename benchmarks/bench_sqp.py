"""Fast-path choices on the optimizer's own NLP (issue 16 item 1): nlpsol plugins, QP solvers, Hessians.

Part 1, per problem (default: the flagship and four_fingers): every variant solves the same epigraph NLP
(``GraspOptimizer._nlp_parts``) from the same N seeded starts as the IPOPT path (same parameters, bounds, start
completion and pivot-order rule: the optimizer's start loop, re-implemented here for any nlpsol plugin). Printed
per variant: the median wall time of one solver call (ms), how many starts end successfully, how many reach
IPOPT's best value (within 1e-6 relative), and the variant's best value relative to IPOPT's. The IPOPT row is
``graspopt.solve(method="ipopt")`` itself.

Part 2: "auto" (GraspOptimizer.solve(method="auto"): SQP on every start, IPOPT polish of the best distinct end
points) against ``graspopt.solve`` (IPOPT on every start) at ``--multistart`` starts, interleaved (A B A B ...),
after one warm-up call each: median wall time of the whole call, the ratio, the relative difference of the optima,
and the starts reaching the best.

Part 3 (``--counts``): per catalog problem (problems/*.toml with free locations, the nominal NLP) the starts
reaching the best summed over seeds 0-2 with "ipopt" and "auto" (strategy "multistart", ``--multistart``
starts: issue 16's "at least as many starts reaching the best"), the worst relative difference of the optima, and
the IPOPT reruns of bound-stopped SQP end points "auto" kept.

Run: python benchmarks/bench_sqp.py [--starts 100] [--seed 0] [--multistart 20] [--repeat 15] [--counts]
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import statistics
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

import graspopt
from graspopt import multistart as ms
from graspopt.conventions import is_success
from graspopt.optimize import GraspOptimizer

ROOT = Path(__file__).resolve().parent.parent
RTOL = 1e-6


@contextlib.contextmanager
def quiet_stdout():
    """Silence C-level stdout (qpOASES prints its banner on every construction)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def variants(opt: GraspOptimizer) -> list[tuple[str, str, dict]]:
    """(label, nlpsol plugin, options) of every measured choice."""
    quiet = {"print_time": False, "error_on_fail": False}
    def fo(**kw):  # sqpmethod options: BFGS(10), tol 1e-8 unless given
        return ms.SQPOptions(**{"lbfgs_memory": 10, "tol": 1e-8, **kw})

    sqp = [
        ("sqpmethod daqp BFGS(20) tol 1e-6 DEFAULT", ms.DEFAULT_SQP),
        ("sqpmethod daqp BFGS(10)", fo()),
        ("sqpmethod daqp BFGS(20)", fo(lbfgs_memory=20)),
        ("sqpmethod daqp BFGS(40)", fo(lbfgs_memory=40)),
        ("sqpmethod daqp BFGS(40) tol 1e-6", fo(lbfgs_memory=40, tol=1e-6)),
        ("sqpmethod daqp BFGS(20) tol 1e-6 max_iter 60", fo(lbfgs_memory=20, tol=1e-6, max_iter=60)),
        ("sqpmethod daqp BFGS(10) regularize", fo(convexify="regularize")),
        ("sqpmethod daqp exact regularize", fo(hessian="exact", convexify="regularize")),
        ("sqpmethod daqp exact eigen-clip", fo(hessian="exact", convexify="eigen-clip")),
        ("sqpmethod daqp exact eigen-reflect", fo(hessian="exact", convexify="eigen-reflect")),
        ("sqpmethod qrqp BFGS(10)", fo(qpsol="qrqp")),
        ("sqpmethod qrqp BFGS(20) tol 1e-6", fo(qpsol="qrqp", lbfgs_memory=20, tol=1e-6)),
        ("sqpmethod qpoases BFGS(10)", fo(qpsol="qpoases")),
        ("sqpmethod qpoases BFGS(20) tol 1e-6", fo(qpsol="qpoases", lbfgs_memory=20, tol=1e-6)),
        ("sqpmethod hpipm BFGS(20) tol 1e-6", fo(qpsol="hpipm", lbfgs_memory=20, tol=1e-6)),
        ("sqpmethod osqp BFGS(10)", fo(qpsol="osqp")),
    ]
    out = [(label, "sqpmethod", o.nlpsol_options()) for label, o in sqp]
    out += [
        ("feasiblesqpmethod daqp BFGS", "feasiblesqpmethod",
         {**quiet, "qpsol": "daqp", "hessian_approximation": "limited-memory", "print_header": False,
          "print_iteration": False, "print_status": False}),
        ("blocksqp (qpOASES, SR1/BFGS)", "blocksqp", {**quiet, "print_header": False, "print_iteration": False}),
        ("fatrop", "fatrop", {**quiet, "structure_detection": "auto", "fatrop.print_level": 0}),
        ("ipopt MUMPS (opt._opts, via screen)", "ipopt", dict(opt._opts)),
        ("ipopt SPRAL", "ipopt", {**opt._opts, "ipopt.linear_solver": "spral"}),
        ("ipopt MA27 (dense-ish LDL)", "ipopt", {**opt._opts, "ipopt.linear_solver": "ma27"}),
        ("ipopt L-BFGS", "ipopt", {**opt._opts, "ipopt.hessian_approximation": "limited-memory"}),
        ("ipopt tol 1e-6", "ipopt", {**opt._opts, "ipopt.tol": 1e-6}),
    ]
    return out


def prepare(opt: GraspOptimizer, problem, n_starts: int, seed: int):
    """The solve call's set-up (as GraspOptimizer.solve): context, start designs, or a failed SolveResult."""
    from graspopt.optimize import _Context, _scales

    sc = _scales(problem)
    p = opt._parameters(problem, sc)
    lo, hi, conflicts = opt._design_bounds(problem, sc)
    lbg, ubg = opt._row_bounds(problem, sc)
    context = _Context(opt, problem, sc, p, lo, hi, lbg, ubg, seed, time.perf_counter())
    if conflicts:
        return context, None, context.failed("infeasible", "contradictory bounds", "; ".join(conflicts))
    return context, opt._start_designs(problem, lo, hi, n_starts, seed, None), None


def screen(opt: GraspOptimizer, problem, starts: int, seed: int, plugin: str, options: dict) -> list:
    """Every seeded start with an nlpsol ``plugin`` and ``options`` on the optimizer's NLP (pivot-order rule as
    the optimizer's); the runs."""
    context, designs, failed = prepare(opt, problem, starts, seed)
    if failed is not None:
        raise SystemExit(f"the problem cannot be solved: {failed.message}")
    xv, pv, t, g, _, _ = opt._nlp_parts
    solvers = {}
    runs, order, best = [], ms.IDENTITY_ORDER, -math.inf
    for z in designs:
        if order not in solvers:
            gv = ca.cse(ca.vertcat(*g, *opt._epigraph_rows(order)))
            solvers[order] = ca.nlpsol("bench", plugin, {"x": xv, "p": pv, "f": -t, "g": gv}, options)
        try:
            x0 = opt._complete_start(z, context.p, context.lo, order)
        except (np.linalg.LinAlgError, ValueError) as exc:
            runs.append(context.no_start(str(exc)))
            continue
        run = context.run(x0, solvers[order])
        runs.append(run)
        if is_success(run.status) and run.value > best and run.M is not None:
            best, order = run.value, ms.pivot_order(run.M)
    return runs


def rel(a: float, b: float) -> float:
    return (a - b) / abs(b) if math.isfinite(a) else math.nan


def part1(name: str, problem, starts: int, seed: int) -> None:
    opt = GraspOptimizer(problem)
    ref = graspopt.solve(problem, multistart=starts, seed=seed, method="ipopt", strategy="multistart")
    top = ref.min_eigenvalue
    print(f"\n## {name}: {starts} starts, seed {seed}; IPOPT best {top:.10g} N/m")
    print(f"| {'method':40s} | median ms/start | successful | reach best | best - IPOPT best (rel) |")
    print(f"|{'-' * 42}|-----------------|------------|------------|-------------------------|")
    ms = ref.multistart
    print(f"| {'graspopt.solve (IPOPT, MUMPS)':40s} | {statistics.median(ms.solve_times) * 1e3:15.3f} | "
          f"{sum(is_success(s) for s in ms.statuses):10d} | {ms.n_reached_best:10d} | {0.0:23.2e} |")
    for label, plugin, options in variants(opt):
        try:
            with quiet_stdout():
                runs = screen(opt, problem, starts, seed, plugin, options)
        except RuntimeError as exc:
            reason = str(exc).strip().splitlines()[-1][:70]
            print(f"| {label:40s} | not available: {reason} |")
            continue
        ok = [r.value for r in runs if is_success(r.status) and math.isfinite(r.value)]
        n_best = sum(1 for v in ok if abs(v - top) <= RTOL * abs(top))
        best = max(ok, default=math.nan)
        failures = {r.message for r in runs if not is_success(r.status)}
        note = "" if ok else f" ({', '.join(sorted(failures))[:60]})"
        print(f"| {label:40s} | {statistics.median(r.time for r in runs) * 1e3:15.3f} | {len(ok):10d} | "
              f"{n_best:10d} | {rel(best, top):23.2e} |{note}")


def part2(name: str, problem, multistart: int, seed: int, repeat: int, options: ms.SQPOptions) -> None:
    opt = GraspOptimizer(problem)

    def auto_solve():
        return opt.solve(problem, multistart=multistart, seed=seed, method="auto", strategy="multistart",
                         sqp_options=options)

    def ipopt_solve():
        return opt.solve(problem, multistart=multistart, seed=seed, method="ipopt", strategy="multistart")

    ipopt_solve()  # warm-up: the pivot-order solvers
    auto_solve()  # warm-up: SQP and polish solvers
    t_auto, t_ipopt, auto, ipopt = [], [], None, None
    for _ in range(repeat):
        start = time.perf_counter()
        auto = auto_solve()
        t_auto.append(time.perf_counter() - start)
        start = time.perf_counter()
        ipopt = ipopt_solve()
        t_ipopt.append(time.perf_counter() - start)
    ratio = statistics.median(b / a for a, b in zip(t_auto, t_ipopt, strict=True))
    print(f"\n## {name}: auto vs IPOPT, multistart {multistart}, seed {seed}, {repeat} interleaved pairs")
    print(f"  options: {options}")
    print(f"  IPOPT path: median {statistics.median(t_ipopt) * 1e3:.2f} ms (min {min(t_ipopt) * 1e3:.2f}), "
          f"optimum {ipopt.min_eigenvalue:.12g} N/m, {ipopt.status}, reach best {ipopt.multistart.n_reached_best}"
          f"/{multistart}")
    print(f"  auto      : median {statistics.median(t_auto) * 1e3:.2f} ms (min {min(t_auto) * 1e3:.2f}), "
          f"optimum {auto.min_eigenvalue:.12g} N/m, {auto.status}, reach best {auto.multistart.n_reached_best}"
          f"/{multistart}; screen {auto.timings['screen'] * 1e3:.2f} ms, polish {auto.timings['polish'] * 1e3:.2f}"
          f" ms, total {auto.timings['total'] * 1e3:.2f} ms")
    print(f"  speed-up (IPOPT / auto, median of pair ratios): {ratio:.2f}x; optimum rel diff "
          f"{rel(auto.min_eigenvalue, ipopt.min_eigenvalue):.2e}")


def part3(multistart: int, seeds=(0, 1, 2)) -> None:
    print(f"\n## starts reaching the best, multistart {multistart}, strategy multistart, seeds {list(seeds)} summed")
    print("| problem | ipopt | auto | worst optimum diff (rel) | reruns kept |")
    print("|---|---|---|---|---|")
    searches = []
    original = ms.Search.execute

    def spy(self):
        searches.append(self)
        return original(self)

    ms.Search.execute = spy
    try:
        for path in sorted((ROOT / "problems").glob("*.toml")):
            if "study" in path.stem:
                continue
            problem = graspopt.load_problem(path).replace(robust=None)
            opt = GraspOptimizer(problem)
            n = {"ipopt": 0, "auto": 0}
            worst, reruns = 0.0, 0
            for seed in seeds:
                out = {m: opt.solve(problem, multistart=multistart, seed=seed, method=m, strategy="multistart")
                       for m in n}
                reruns += len(searches[-1].reruns)
                for m, r in out.items():
                    n[m] += r.multistart.n_reached_best
                worst = max(worst, abs(rel(out["auto"].min_eigenvalue, out["ipopt"].min_eigenvalue)))
            print(f"| {path.stem} | {n['ipopt']} | {n['auto']} | {worst:.1e} | {reruns} |", flush=True)
    finally:
        ms.Search.execute = original


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--starts", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--multistart", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--problems", nargs="*", default=["flagship", "four_fingers"])
    ap.add_argument("--skip-table", action="store_true", help="only part 2")
    ap.add_argument("--counts", action="store_true", help="also part 3 (catalog counts, ipopt vs auto)")
    args = ap.parse_args(argv)
    problems = {n: graspopt.load_problem(ROOT / "problems" / f"{n}.toml") for n in args.problems}
    if not args.skip_table:
        for name, problem in problems.items():
            part1(name, problem, args.starts, args.seed)
    for name, problem in problems.items():
        part2(name, problem, args.multistart, args.seed, args.repeat, ms.DEFAULT_SQP)
    if args.counts:
        part3(args.multistart)


if __name__ == "__main__":
    main()
