"""Cost of the structural degeneracy check (graspopt.degeneracy.null_directions) that every solve runs first.

Measured (best of ``--repeat`` runs, the machine may be shared): the check on every catalog problem (problems/ and
problems/hard/, none degenerate), on the catalog with every finger switched to sliding, and on three frictionless
fingers on a circle (degenerate); and the whole ``solve`` of that degenerate problem (the NLP built and its
answer returned without an IPOPT start) against the same problem with one finger rolling (solved by IPOPT).

Usage: ``python benchmarks/bench_degeneracy.py [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import glob
import math
import time
from pathlib import Path

import graspopt
from graspopt import degeneracy
from graspopt.degeneracy import null_directions
from graspopt.optimize import clear_cache, solve
from graspopt.problem import FingerSpec, Problem, SolverOptions, Variable
from graspopt.shapes import Circle

ROOT = Path(__file__).resolve().parents[1]


def circle_problem(modes) -> Problem:
    fingers = tuple(FingerSpec(stiffness=Variable.free((400.0, 400.0), (50.0, 50.0), (2000.0, 2000.0)),
                               force=Variable.free((-1.5, 0.0), (-10.0, -1.0), (-0.1, 1.0)),
                               location=Variable.free((2 * math.pi * k / 3,), (2 * math.pi * k / 3 - 0.5,),
                                                      (2 * math.pi * k / 3 + 0.5,)), mode=mode)
                    for k, mode in enumerate(modes))
    return Problem(fingers=fingers, shape=Circle(0.04), solver=SolverOptions(multistart=10, seed=0), name="circle")


def best(func, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    paths = sorted(glob.glob(str(ROOT / "problems" / "*.toml")) + glob.glob(str(ROOT / "problems" / "hard" / "*.toml")))
    problems = [graspopt.load_problem(p) for p in paths]
    sliding = [p.with_modes("sliding") for p in problems]
    for label, group in (("catalog", problems), ("catalog, all sliding", sliding)):
        t = best(lambda group=group: [null_directions(p) for p in group], args.repeat)
        found = sum(bool(null_directions(p)) for p in group)
        print(f"null_directions on {len(group)} {label} problems: {1e3 * t / len(group):.2f} ms per problem "
              f"(max over the set included), {found} degenerate")
    degenerate = circle_problem(["sliding"] * 3)
    t = best(lambda: null_directions(degenerate), args.repeat)
    kind = null_directions(degenerate)[0].kind
    print(f"null_directions, 3 frictionless fingers on a circle: {1e3 * t:.2f} ms -> {kind}")
    for label, problem in (("3 sliding (degenerate)", degenerate),
                           ("2 sliding + 1 rolling", circle_problem(["sliding", "sliding", "rolling"]))):
        clear_cache()
        start = time.perf_counter()
        result = solve(problem)
        first = time.perf_counter() - start
        again = best(lambda problem=problem: solve(problem), args.repeat)
        print(f"solve, {label}: status {result.status}, {result.multistart.n_starts} IPOPT starts, "
              f"{1e3 * first:.1f} ms with the NLP build, {1e3 * again:.1f} ms cached")
    # what the check saves: the degenerate problem solved by IPOPT with the check switched off in this process
    original = degeneracy.null_directions
    degeneracy.null_directions = lambda problem: ()
    try:
        start = time.perf_counter()
        result = solve(degenerate)
        elapsed = time.perf_counter() - start
    finally:
        degeneracy.null_directions = original
    print(f"solve, 3 sliding without the check: status {result.status}, best lambda_min "
          f"{result.min_eigenvalue:.3g} N/m, {result.multistart.n_starts} IPOPT starts, {1e3 * elapsed:.0f} ms")


if __name__ == "__main__":
    main()
