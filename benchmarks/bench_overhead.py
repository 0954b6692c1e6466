"""Python overhead of one ``GraspOptimizer.solve`` call, measured apart from the solver time (issue 16 item 2).

Per method ("ipopt", "auto", "sqp") on one problem (default the flagship) at ``--multistart`` starts (default 1)
with the "multistart" strategy: ``--repeat`` calls on a built optimizer; per call the wall time of the whole
call, the time inside the nlpsol calls (``timings["solve"]``) and their difference, the Python overhead
(start completion, conversions, result assembly and the independent checks). Medians printed in ms, and with
``--profile`` the functions that cost most outside CasADi.

Run: python benchmarks/bench_overhead.py [--problem flagship] [--multistart 1] [--repeat 300] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import time
from pathlib import Path

import graspopt
from graspopt.optimize import GraspOptimizer

ROOT = Path(__file__).resolve().parent.parent


def measure(opt: GraspOptimizer, problem, method: str, multistart: int, repeat: int) -> dict[str, float]:
    for _ in range(5):  # warm-up: solvers of the pivot orders
        opt.solve(problem, multistart=multistart, method=method, strategy="multistart")
    total, solver = [], []
    for _ in range(repeat):
        start = time.perf_counter()
        result = opt.solve(problem, multistart=multistart, method=method, strategy="multistart")
        total.append(time.perf_counter() - start)
        solver.append(result.timings["solve"])
    overhead = [a - b for a, b in zip(total, solver, strict=True)]
    return {"total": statistics.median(total), "solver": statistics.median(solver),
            "overhead": statistics.median(overhead), "overhead_min": min(overhead)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--problem", default="flagship")
    ap.add_argument("--multistart", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=300)
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args(argv)
    problem = graspopt.load_problem(ROOT / "problems" / f"{args.problem}.toml")
    opt = GraspOptimizer(problem)
    print(f"{args.problem}, multistart {args.multistart}, {args.repeat} calls per method (medians, ms)")
    print("| method | whole call | nlpsol calls | Python overhead | overhead (min) |")
    print("| --- | --- | --- | --- | --- |")
    for method in ("ipopt", "auto", "sqp"):
        m = measure(opt, problem, method, args.multistart, args.repeat)
        print(f"| {method} | {m['total'] * 1e3:.3f} | {m['solver'] * 1e3:.3f} | {m['overhead'] * 1e3:.3f} | "
              f"{m['overhead_min'] * 1e3:.3f} |")
    if args.profile:
        profile = cProfile.Profile()
        profile.enable()
        for _ in range(args.repeat):
            opt.solve(problem, multistart=args.multistart, method="ipopt", strategy="multistart")
        profile.disable()
        pstats.Stats(profile).sort_stats("tottime").print_stats(20)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
