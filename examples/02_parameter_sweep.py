"""Re-solve one design problem in a loop while changing one parameter (the stiffness budget).

The optimizer is built once for the problem's structure (`GraspOptimizer`) and re-solved with new numbers;
each point is warm-started from the previous optimum and also multi-started, since the best configuration can
change along a sweep.

    python examples/02_parameter_sweep.py [--multistart N] [--points N]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from graspopt import GraspOptimizer, flagship_problem


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--multistart", type=int, default=8)
    parser.add_argument("--points", type=int, default=6)
    args = parser.parse_args(argv)

    base = flagship_problem()
    optimizer = GraspOptimizer(base)  # one NLP build; the budget below is a bound of it, never a rebuild
    print(f"{'budget (N/m)':>12} {'status':>10} {'lambda_min (N/m)':>17} {'stiffness used (N/m)':>21} "
          f"{'iterations':>10}")
    previous = None
    failures = 0
    for budget in np.linspace(1000.0, 4000.0, args.points):
        constraints = dataclasses.replace(base.constraints, stiffness_budget=float(budget))
        problem = base.replace(constraints=constraints)
        result = optimizer.solve(problem, multistart=args.multistart, seed=0, warm_start=previous)
        failures += not result.success
        previous = result if result.success else None
        used = sum(sum(c.stiffness) for c in result.contacts)
        print(f"{budget:12.1f} {result.status:>10} {result.min_eigenvalue:17.4f} {used:21.1f} "
              f"{result.iterations:10d}")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
