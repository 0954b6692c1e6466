"""Example design problems used by the benchmarks, the tests and the documentation.

:func:`flagship_problem` is the reference optimization problem of graspopt (docs/optimizer.md): three fingers
on an ellipse holding a 0.2 kg object against gravity, with free contact locations, stiffnesses and forces and
a total stiffness budget.
"""

from __future__ import annotations

import math

from .model import Load
from .problem import Constraints, FingerSpec, Problem, SolverOptions, Variable
from .shapes import Ellipse

__all__ = ["flagship_problem"]


def flagship_problem(*, stiffness_budget: float = 3000.0, multistart: int = 20, seed: int = 0) -> Problem:
    """Three fingers on an ellipse (semi-axes 0.05 m x 0.03 m) holding 0.2 kg against gravity.

    * Shape: ``Ellipse((0.05, 0.03))``, location parameter t (rad), ``p(t) = (a cos t, b sin t)``;
      L_c = sqrt(a b) = 0.03873 m.
    * Load: gravity on 0.2 kg at the origin, F = (0, -1.962) N.
    * Finger 0 is frictionless (sliding, eq. (18)-(22)); fingers 1 and 2 roll (friction mu = 0.5). All tips
      are hemispheres of radius 10 mm (kappa_f = 100 1/m), stiffness angle phi = pi (fixed).
    * Free per finger: location t_k in ``t0_k +- 1.2 rad`` with ``t0_k = pi/2 + 2 pi k / 3 + 0.3`` (the initial
      guess), stiffness (s_x, s_y) in [50, 2000] N/m each (initial 400), force f_x in [-10, -0.1] N
      (initial -1.5), f_y in [-5, 5] N (initial 0; fixed at 0 for the sliding finger).
    * Constraints: min normal force 0.1 N, total stiffness ``sum(s_x + s_y) <= stiffness_budget``
      (3000 N/m), sliding margin s'22 >= 1 N/m.

    With all fingers rolling the optimum would be the trivial ``budget / 2`` (lambda_min <= trace of the
    translational block / 2); the frictionless finger makes it a genuine trade-off. Best value found by
    multi-start and confirmed by :func:`graspopt.certify.global_search` (SDP grid + NLP refinement):
    lambda_min = 1474.4526 N/m, with the sliding finger on top (t = pi/2) at its minimum force and minimum s_y,
    the rolling fingers near the ends of the major axis, and the budget active.
    """
    fingers = []
    for k in range(3):
        t0 = math.pi / 2 + 2 * math.pi * k / 3 + 0.3
        fingers.append(FingerSpec(
            stiffness=Variable.free((400.0, 400.0), (50.0, 50.0), (2000.0, 2000.0)),
            force=Variable.free((-1.5, 0.0), (-10.0, -5.0), (-0.1, 5.0)),
            location=Variable.free((t0,), (t0 - 1.2,), (t0 + 1.2,)),
            mode="sliding" if k == 0 else "rolling",
            friction=0.5,
            tip_curvature=100.0,
        ))
    return Problem(
        fingers=tuple(fingers),
        shape=Ellipse((0.05, 0.03)),
        load=Load(force=(0.0, -1.962)),
        constraints=Constraints(min_normal_force=0.1, stiffness_budget=stiffness_budget),
        solver=SolverOptions(multistart=multistart, seed=seed),
        name="flagship",
        description="3 fingers (1 frictionless, 2 rolling) on a 0.05 x 0.03 m ellipse, 0.2 kg under gravity, "
                    "free locations/stiffnesses/forces, stiffness budget 3000 N/m",
    )
