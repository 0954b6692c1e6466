"""Build a design problem in Python (no TOML file), solve it and print the optimized design.

A 0.3 kg ellipse (semi-axes 60 mm x 35 mm) under gravity, held by three rolling fingers with 10 mm tips. The
contact locations (ellipse parameter t, rad), the stiffnesses (N/m) and the forces (N, in each finger's contact
frame, f_x < 0 pushes) are free; a stiffness budget of 3000 N/m makes the optimum non-trivial.

    python examples/01_problem_in_code.py [--multistart N]
"""

from __future__ import annotations

import argparse
import math

import graspopt
from graspopt import Constraints, Ellipse, FingerSpec, Load, Problem, Variable


def build_problem() -> Problem:
    """Three rolling fingers on an ellipse, everything free within bounds, gravity at the centre."""
    def finger(t0: float) -> FingerSpec:
        return FingerSpec(
            location=Variable.free([t0], [t0 - 1.0], [t0 + 1.0]),                    # rad, ellipse parameter
            stiffness=Variable.free([500.0, 500.0], [50.0, 50.0], [2000.0, 2000.0]),  # N/m, (s_x, s_y)
            force=Variable.free([-2.0, 0.0], [-10.0, -5.0], [-0.1, 5.0]),              # N, (f_x, f_y) in L_f
            mode="rolling", friction=0.5, tip_curvature=1 / 0.01,                      # 1/m: a 10 mm tip
        )

    return Problem(
        fingers=tuple(finger(t0) for t0 in (math.pi / 2, math.pi * 7 / 6, -math.pi / 6)),
        shape=Ellipse(semi_axes=(0.06, 0.035)),
        load=Load(force=(0.0, -0.3 * 9.81)),                                           # N, fixed in space
        constraints=Constraints(min_normal_force=0.1, stiffness_budget=3000.0),
        name="ellipse-in-code",
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--multistart", type=int, default=10)
    args = parser.parse_args(argv)

    problem = build_problem()
    result = graspopt.solve(problem, multistart=args.multistart, seed=0)
    print(f"status {result.status}, stable {result.stable}, "
          f"min eigenvalue of D H D {result.min_eigenvalue:.6f} N/m (L_c = {result.characteristic_length:.4f} m)")
    print(f"{'finger':>6} {'t (rad)':>10} {'s_x':>11} {'s_y':>11} {'f_x':>10} {'f_y':>10}   (N/m, N)")
    for k, (t, c) in enumerate(zip(result.locations, result.contacts, strict=True)):
        print(f"{k:>6} {t:10.7f} {c.stiffness[0]:11.6f} {c.stiffness[1]:11.6f} {c.force[0]:10.7f} "
              f"{c.force[1]:10.7f}")
    total = sum(sum(c.stiffness) for c in result.contacts)
    print(f"stiffness used {total:.1f} of {problem.constraints.stiffness_budget:.0f} N/m")
    return 0 if result.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
