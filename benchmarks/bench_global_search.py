"""Reliability and wall time of the global strategies (graspopt/search.py) per problem.

For every problem of tests/data/global_reference.json with free locations and every strategy, runs seeds
0..N-1 and prints how many seeds reach the brute-force reference within 1e-6 relative, the median and total
wall time, and the time relative to the earlier default (IPOPT on exactly ``[solver] multistart`` starts, the
first row); the "default" row is ``graspopt.solve(problem, seed=s)`` as it is now. A markdown table (for
docs/performance.md) and, with ``--json``, the raw figures are written.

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
    files = sorted((ROOT / "problems").glob("*.toml")) + sorted(HARD.glob("*.toml"))
    problems = {}
    for path in files:
        if "study" in path.read_text():
            continue
        problem = load_problem(path)
        if gs.free_location_ranges(problem) and (not args.only or problem.name in args.only):
            problems[problem.name] = problem
    strategies = {k: v for k, v in STRATEGIES.items() if not args.strategies or k in args.strategies}
    rows = []
    for name, problem in problems.items():
        solve(problem, multistart=1)  # NLP build outside the timings (cached by structure)
        base_time = None
        for label, fn in strategies.items():
            values, times, starts = [], [], []
            for seed in range(args.seeds):
                t0 = time.perf_counter()
                out = fn(problem, seed)
                times.append(time.perf_counter() - t0)
                values.append(out.value)
                starts.append(out.n_starts)
            med = statistics.median(times)
            if base_time is None:
                base_time = med
            row = {"problem": name, "strategy": label, "seeds": args.seeds, "values": values,
                   "median_time_s": med, "total_time_s": sum(times), "relative_time": med / base_time,
                   "median_starts": statistics.median(starts)}
            rows.append(row)
            print(f"{name:28s} {label:26s} median {med * 1e3:7.1f} ms  x{med / base_time:4.2f}  "
                  f"starts {row['median_starts']:5.1f}  best {max(values):.10g}  worst {min(values):.6g}", flush=True)
    # counted against the reference at the end (it may still be being built while this runs)
    reference = json.loads(REFERENCE_FILE.read_text())["problems"]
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
