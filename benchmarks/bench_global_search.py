"""Reliability and wall time of the global strategies (graspopt/search.py) per problem.

For every problem of tests/data/global_reference.json with free locations and every strategy, runs seeds
0..N-1 and prints how many seeds reach the brute-force reference within 1e-6 relative, the median and total
wall time, and the time relative to the earlier default (IPOPT on exactly ``[solver] multistart`` starts, the
first row; the strategies run interleaved seed by seed, the ratio is the median of the per-seed ratios); the
"default" row is ``graspopt.solve(problem, seed=s)`` as it is now. A markdown table (for docs/performance.md)
and, with ``--json``, the raw figures are written.

Run: python benchmarks/bench_global_search.py [--seeds 30] [--only NAME ...] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from pathlib import Path

from graspopt import search as gs
from graspopt.optimize import solve
from graspopt.problem_file import load_problem

ROOT = Path(__file__).resolve().parents[1]
REFERENCE_FILE = ROOT / "tests" / "data" / "global_reference.json"
HARD = ROOT / "problems" / "hard"
RTOL = 1e-6

STRATEGIES = {
    "multistart (IPOPT, 20)": lambda p, s: gs.multistart(p, s, check_sdp=False),
    "default (auto, adaptive)": lambda p, s: gs.default(p, s),
    "multistart x2": lambda p, s: gs.multistart(p, s, n_starts=2 * p.solver.multistart, check_sdp=False),
    "screen 64 + refine 3..8": lambda p, s: gs.screen_and_refine(p, s),
    "hopping 5 + 15": lambda p, s: gs.basin_hopping(p, s, n_initial=5, n_hops=15),
    "hopping 20 + 20": lambda p, s: gs.basin_hopping(p, s, n_initial=20, n_hops=20),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--strategies", nargs="*", default=None, help="subset of: " + ", ".join(STRATEGIES))
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    reference = json.loads(REFERENCE_FILE.read_text())["problems"]
    files = sorted((ROOT / "problems").glob("*.toml")) + sorted(HARD.glob("*.toml"))
    problems = {}
    for path in files:
        if "study" in path.read_text():
            continue
        problem = load_problem(path)
        # the reference covers the nominal problems ([robust] maximizes a worst case, not the nominal value)
        if problem.name in reference and gs.free_location_ranges(problem) and (
                not args.only or problem.name in args.only):
            problems[problem.name] = problem
    strategies = {k: v for k, v in STRATEGIES.items() if not args.strategies or k in args.strategies}
    rows = []
    for name, problem in problems.items():
        solve(problem, multistart=1)  # NLP build outside the timings (cached by structure)
        for fn in strategies.values():
            fn(problem, 0)  # warm-up: the pivot-order and polish solvers of each path
        # interleaved: per seed every strategy in turn (the machine is shared), medians over the seeds
        values = {label: [] for label in strategies}
        times = {label: [] for label in strategies}
        starts = {label: [] for label in strategies}
        for seed in range(args.seeds):
            for label, fn in strategies.items():
                t0 = time.perf_counter()
                out = fn(problem, seed)
                times[label].append(time.perf_counter() - t0)
                values[label].append(out.value)
                starts[label].append(out.n_starts)
        base = next(iter(strategies))
        for label in strategies:
            med = statistics.median(times[label])
            # per seed ratio to the first strategy (same seed, adjacent in time), then the median
            ratio = statistics.median(a / b for a, b in zip(times[label], times[base], strict=True))
            row = {"problem": name, "strategy": label, "seeds": args.seeds, "values": values[label],
                   "median_time_s": med, "total_time_s": sum(times[label]), "relative_time": ratio,
                   "median_starts": statistics.median(starts[label])}
            rows.append(row)
            print(f"{name:28s} {label:26s} median {med * 1e3:7.1f} ms  x{ratio:4.2f}  "
                  f"starts {row['median_starts']:5.1f}  best {max(values[label]):.10g}  "
                  f"worst {min(values[label]):.6g}", flush=True)
    for r in rows:
        ref = reference[r["problem"]]["reference"]
        r["reference"] = ref
        r["reached"] = sum(1 for v in r["values"] if math.isfinite(v) and v >= ref - RTOL * abs(ref))
    print("\n| problem | strategy | seeds reaching ref | median time (ms) | x today | median NLP starts |")
    print("| --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['problem']} | {r['strategy']} | {r['reached']}/{r['seeds']} | {r['median_time_s'] * 1e3:.0f} | "
              f"{r['relative_time']:.2f} | {r['median_starts']:.0f} |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
