"""Python overhead of ``GraspOptimizer.solve``, measured apart from the solver time (issue 16 item 2).

Per method ("ipopt", "auto", "sqp") with the "multistart" strategy on one problem (default the flagship):
``--repeat`` calls on a built optimizer at multistart 1 and at ``--starts`` starts (default 20); per call the wall
time of the whole call, the time inside the nlpsol calls (``timings["solve"]``) and their difference, the Python
overhead (start completion, conversions, result assembly, the independent checks), per call and per start.
Then one "adaptive" solve of ``--adaptive-starts`` (default 200) starts on ``--adaptive-problem`` (default
problems/hard/superellipse_heavy.toml) per method, ``--adaptive-repeat`` times: the overhead per start of a long
search. Medians printed in ms; ``--fresh`` solves a new (equal) problem object each call, as a study does, so that
nothing keyed on the object can help; ``--many`` (default 20) adds per method the figures per problem of one
``solve_many`` call on that many equal problems (each phase for every problem in turn); ``--phases`` (default 300)
one-start solves run in phases, per method: the set-up, the search's Python, the result's assembly and checks
right after the search and repeated at once (hot), and a fixed probe right after an nlpsol call and repeated
(what the solver's cache footprint costs the Python after it); ``--profile`` prints the
functions that cost most (method ``--profile-method``, default "ipopt"; sorted by ``--profile-sort``).

A/B against another tree (interleaved, same machine state): run this script alternately with that tree's
interpreter, e.g. ``cd /work/main && /work/venv/bin/python <this worktree>/benchmarks/bench_overhead.py --json``.

Run: python benchmarks/bench_overhead.py [--problem flagship] [--repeat 300] [--starts 20] [--fresh]
     [--profile [--profile-method sqp] [--profile-sort cumulative]]
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import json
import pstats
import statistics
import time
from pathlib import Path

import numpy as np

import graspopt
from graspopt.optimize import GraspOptimizer

ROOT = Path(__file__).resolve().parent.parent
METHODS = ("ipopt", "auto", "sqp")


def measure(opt: GraspOptimizer, problem, method: str, multistart: int, repeat: int, *, strategy="multistart",
            fresh: bool = False, warmup: int = 3) -> dict[str, float]:
    """Medians over ``repeat`` calls: whole call, nlpsol calls, overhead (s) per call and per start."""
    for _ in range(warmup):  # solvers of the pivot orders built
        opt.solve(problem, multistart=multistart, method=method, strategy=strategy)
    total, solver, per_start, starts = [], [], [], []
    for i in range(repeat):
        case = dataclasses.replace(problem, name=f"{problem.name}_{i}") if fresh else problem
        start = time.perf_counter()
        result = opt.solve(case, multistart=multistart, method=method, strategy=strategy)
        total.append(time.perf_counter() - start)
        solver.append(result.timings["solve"])
        starts.append(result.multistart.n_starts)
        per_start.append((total[-1] - solver[-1]) / result.multistart.n_starts)
    overhead = [a - b for a, b in zip(total, solver, strict=True)]
    return {"total": statistics.median(total), "solver": statistics.median(solver),
            "overhead": statistics.median(overhead), "overhead_min": min(overhead),
            "per_start": statistics.median(per_start), "starts": statistics.median(starts)}


def measure_many(opt: GraspOptimizer, problem, method: str, n: int, repeat: int) -> dict[str, float]:
    """Medians over ``repeat`` calls of ``solve_many`` on ``n`` equal problems (new names) at multistart 1, per
    problem: the whole call, the nlpsol calls, the overhead (s)."""
    problems = [dataclasses.replace(problem, name=f"{problem.name}_{i}") for i in range(n)]
    opt.solve_many(problems, multistart=1, method=method, strategy="multistart")
    total, solver, overhead = [], [], []
    for _ in range(repeat):
        start = time.perf_counter()
        results = opt.solve_many(problems, multistart=1, method=method, strategy="multistart")
        total.append((time.perf_counter() - start) / n)
        solver.append(sum(r.timings["solve"] for r in results) / n)
        overhead.append(total[-1] - solver[-1])
    return {"total": statistics.median(total), "solver": statistics.median(solver),
            "overhead": statistics.median(overhead), "overhead_min": min(overhead),
            "per_start": statistics.median(overhead), "starts": 1}


def measure_phases(opt: GraspOptimizer, problem, method: str, repeat: int) -> dict[str, float]:
    """Medians over ``repeat`` one-start solves run in phases (``begin``, ``search``, ``result``), in s: the set-up;
    the search's Python (the search minus its nlpsol calls); the result's assembly and independent checks right
    after the search (``cold``: the CPU caches hold the solver's code and data) and the same assembly repeated at
    once on the same search outcome (``hot``); and a fixed probe (a 3x3 ``eigvalsh``, 50 float operations, a
    20-entry dict) timed right after an nlpsol call and again at once. The difference cold - hot is what the
    solver's cache footprint costs the Python code after it (docs/performance.md, round 5)."""
    matrix = np.array([[2.0, 0.1, 0.0], [0.1, 3.0, 0.2], [0.0, 0.2, 4.0]])

    def probe() -> float:
        start = time.perf_counter()
        np.linalg.eigvalsh(matrix)
        v = 0.0
        for i in range(50):
            v = v * 0.5 + i
        {f"k{i}": v for i in range(20)}
        return time.perf_counter() - start

    for _ in range(3):
        opt.solve(problem, multistart=1, method=method, strategy="multistart")
    rows: dict[str, list[float]] = {k: [] for k in ("setup", "search_python", "result_cold", "result_hot",
                                                    "probe_cold", "probe_hot")}
    for i in range(repeat):
        start = time.perf_counter()
        pending = opt.begin(problem, multistart=1, method=method, strategy="multistart")
        rows["setup"].append(time.perf_counter() - start)
        if i % 2:  # the probe's turn: right after the search's last nlpsol call, then again at once
            pending.search()
            rows["probe_cold"].append(probe())
            rows["probe_hot"].append(probe())
            pending.result()
            continue
        start = time.perf_counter()
        pending.search()
        searched = time.perf_counter() - start
        context, starts, search = pending._parts
        outcome = pending._outcome
        rows["search_python"].append(searched - sum(outcome.solve_times or (r.time for r in outcome.runs)))
        start = time.perf_counter()
        opt._complete(context, starts, search, outcome)
        rows["result_cold"].append(time.perf_counter() - start)
        start = time.perf_counter()
        opt._complete(context, starts, search, outcome)
        rows["result_hot"].append(time.perf_counter() - start)
    return {k: statistics.median(v) for k, v in rows.items()}


def _row(label: str, m: dict[str, float]) -> str:
    return (f"| {label} | {m['starts']:.0f} | {m['total'] * 1e3:.3f} | {m['solver'] * 1e3:.3f} | "
            f"{m['overhead'] * 1e3:.3f} | {m['overhead_min'] * 1e3:.3f} | {m['per_start'] * 1e3:.3f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--problem", default="flagship")
    ap.add_argument("--multistart", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=300)
    ap.add_argument("--starts", type=int, default=20, help="the multi-start case (0: skip)")
    ap.add_argument("--starts-repeat", type=int, default=30)
    ap.add_argument("--adaptive-problem", default="hard/superellipse_heavy")
    ap.add_argument("--adaptive-starts", type=int, default=200, help="0: skip the adaptive case")
    ap.add_argument("--adaptive-repeat", type=int, default=3)
    ap.add_argument("--many", type=int, default=20, help="solve_many of this many problems, per problem (0: skip)")
    ap.add_argument("--phases", type=int, default=300,
                    help="one-start solves in phases: set-up, search, result cold and hot, the probe (0: skip)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--fresh", action="store_true", help="a new problem object per call")
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object (s)")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--profile-method", default="ipopt", choices=METHODS, help="the method --profile profiles")
    ap.add_argument("--profile-sort", default="tottime", help="pstats sort key of --profile (tottime, cumulative)")
    args = ap.parse_args(argv)
    methods = [m for m in args.methods.split(",") if m]
    problem = graspopt.load_problem(ROOT / "problems" / f"{args.problem}.toml")
    opt = GraspOptimizer(problem)
    figures: dict[str, dict[str, float]] = {}
    for method in methods:
        figures[f"{method} x{args.multistart}"] = measure(opt, problem, method, args.multistart, args.repeat,
                                                          fresh=args.fresh)
    if args.many:
        for method in methods:
            figures[f"{method} solve_many x{args.many}, per problem"] = measure_many(
                opt, problem, method, args.many, max(args.repeat // args.many, 5))
    if args.starts:
        for method in methods:
            figures[f"{method} x{args.starts}"] = measure(opt, problem, method, args.starts, args.starts_repeat,
                                                          fresh=args.fresh, warmup=1)
    if args.adaptive_starts:
        hard = graspopt.load_problem(ROOT / "problems" / f"{args.adaptive_problem}.toml")
        hard_opt = GraspOptimizer(hard)
        for method in methods:
            figures[f"{method} adaptive x{args.adaptive_starts}"] = measure(
                hard_opt, hard, method, args.adaptive_starts, args.adaptive_repeat, strategy="adaptive",
                fresh=args.fresh, warmup=1)
    phases = {method: measure_phases(opt, problem, method, args.phases) for method in methods} if args.phases else {}
    if args.json:
        print(json.dumps({**figures, **{f"{m} phases": v for m, v in phases.items()}}))
    else:
        print(f"{args.problem} (multistart strategy) and {args.adaptive_problem} (adaptive), medians (ms)"
              + (", a new problem object per call" if args.fresh else ""))
        print("| method x starts | starts run | whole call | nlpsol calls | Python overhead | overhead (min) | "
              "overhead per start |")
        print("| --- | --- | --- | --- | --- | --- | --- |")
        for label, m in figures.items():
            print(_row(label, m))
        if phases:
            print(f"\none-start solves in phases ({args.phases} each; the probe every other solve), medians (us)")
            print("| method | set-up | search's Python | result, right after the search | result repeated (hot) | "
                  "probe after the nlpsol call | probe repeated |")
            print("| --- | --- | --- | --- | --- | --- | --- |")
            for method, m in phases.items():
                print(f"| {method} | " + " | ".join(f"{m[k] * 1e6:.0f}" for k in (
                    "setup", "search_python", "result_cold", "result_hot", "probe_cold", "probe_hot")) + " |")
    if args.profile:
        profile = cProfile.Profile()
        profile.enable()
        for _ in range(args.repeat):
            opt.solve(problem, multistart=args.multistart, method=args.profile_method, strategy="multistart")
        profile.disable()
        pstats.Stats(profile).sort_stats(args.profile_sort).print_stats(30)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
