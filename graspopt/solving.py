"""The one entry point of a design solve, :func:`graspopt.solve`.

A problem without a ``robust`` spec is solved by the max-min-eigenvalue NLP of :mod:`graspopt.optimize`
(:func:`graspopt.optimize.solve`); with one, by the worst-case design of :mod:`graspopt.robust`
(:func:`graspopt.robust.solve_robust`, docs/robust.md). Both return a :class:`graspopt.result.SolveResult`.
This module sits above both, so neither needs to know the other's layer.
"""

from __future__ import annotations

from typing import Any

from . import optimize, robust
from .problem import Problem
from .result import SolveResult

__all__ = ["solve"]


def solve(problem: Problem, *, multistart: int | None = None, seed: int | None = None, **options: Any) -> SolveResult:
    """Maximize lambda_min of the scaled grasp stiffness ``D H D`` (N/m) of ``problem``: the nominal value, or the
    worst case over the tolerance box when ``problem.robust`` is set (then ``result.robust`` holds the guarantee and
    its verification).

    Args:
        problem: the :class:`graspopt.problem.Problem`.
        multistart: number of seeded starts (default ``problem.solver.multistart``).
        seed: start-generator seed (default ``problem.solver.seed``).
        options: further keyword arguments of :func:`graspopt.optimize.solve` (``method``, ``strategy``,
            ``progress``; nominal problems only, ``progress`` is ignored for robust ones).
    """
    if isinstance(problem, Problem) and problem.robust is not None:
        options.pop("progress", None)  # the robust solver reports no per-start progress
        if options:
            raise TypeError(f"solve: {sorted(options)} do not apply to a robust problem")
        return robust.solve_robust(problem, multistart=multistart, seed=seed)
    return optimize.solve(problem, multistart=multistart, seed=seed, **options)
