"""Compare rolling and sliding designs of one problem and print the table.

`graspopt.compare` optimizes the problem three times (every finger rolling, every finger sliding, the modes as
given) and evaluates each optimum under both contact models: a design optimized for rolling contacts loses
stiffness when its fingers slide (H^fr - H^fs = X X^T / s'22, eq. (24)).

    python examples/03_rolling_vs_sliding.py [PROBLEM.toml] [--multistart N]
"""

from __future__ import annotations

import argparse
import math

import graspopt


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problem", nargs="?", help="a problem file (default: the flagship problem)")
    parser.add_argument("--multistart", type=int, default=8)
    args = parser.parse_args(argv)

    problem = graspopt.load_problem(args.problem) if args.problem else graspopt.flagship_problem()
    comparison = graspopt.compare(problem, multistart=args.multistart, seed=0)

    print(f"{problem.name}: minimum eigenvalue of D H D (N/m), L_c = {comparison.characteristic_length:.4f} m")
    print(f"{'design':>9} {'status':>10} {'optimized':>10} {'if rolling':>11} {'if sliding':>11}")
    for name, design in comparison.designs.items():
        rolling = design.evaluations["rolling"].min_eigenvalue
        sliding = design.evaluations["sliding"].min_eigenvalue
        print(f"{name:>9} {design.status:>10} {design.min_eigenvalue:10.3f} {rolling:11.3f} {sliding:11.3f}")
    rolling, sliding = comparison.designs["rolling"], comparison.designs["sliding"]
    if rolling.result.success and sliding.result.success:
        gain = rolling.min_eigenvalue - sliding.min_eigenvalue
        print(f"rolling contacts allow {gain:.3f} N/m more than frictionless ones")
    for note in comparison.notes:
        print("note:", note)
    ok = all(d.result.success and math.isfinite(d.min_eigenvalue) for d in comparison.designs.values())
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
