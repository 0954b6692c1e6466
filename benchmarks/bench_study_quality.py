"""What the wrench-space quality columns cost a study case: ``graspopt.study_worker.quality_values`` (force
closure, Q1, Q-infinity by qhull) on the flagship's optimum, against the case's solve (one start).

Usage: ``python benchmarks/bench_study_quality.py [--repeat 500]``; prints milliseconds per call.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=500)
    args = parser.parse_args()
    import graspopt
    from graspopt.study_worker import quality_values

    problem = graspopt.load_problem(ROOT / "problems" / "flagship.toml")
    result = graspopt.solve(problem, multistart=1)
    for _ in range(20):
        quality_values(result)
    t0 = time.perf_counter()
    for _ in range(args.repeat):
        quality = quality_values(result)
    t_quality = (time.perf_counter() - t0) / args.repeat
    n_solves = max(1, args.repeat // 10)
    t0 = time.perf_counter()
    for _ in range(n_solves):
        graspopt.solve(problem, multistart=1)
    t_solve = (time.perf_counter() - t0) / n_solves
    print(f"flagship, load average {os.getloadavg()[0]:.2f}: quality_values {1e3 * t_quality:.3f} ms a case, "
          f"solve (1 start) {1e3 * t_solve:.2f} ms ({100 * t_quality / t_solve:.1f} %); {quality}")


if __name__ == "__main__":
    main()
