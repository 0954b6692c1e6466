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

__all__ = ["solve", "solve_many"]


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


def solve_many(problems, *, multistart: int | None = None, seed: int | None = None, method: str | None = None,
               strategy: str | None = None, progress=None) -> list[SolveResult]:
    """:func:`solve` of each of ``problems``, the results in their order and the same as one by one (timings
    aside). The nominal problems of each structure go through one cached optimizer's
    :meth:`graspopt.optimize.GraspOptimizer.solve_many` (each phase of a solve for every problem in turn, with warm
    CPU caches: ~0.1-0.25 ms less a problem on the flagship); robust problems are solved one by one (``method``
    and ``strategy`` do not apply to them and raise TypeError there, as in :func:`solve`).

    Args:
        problems: :class:`graspopt.problem.Problem` objects, of any structures.
        multistart, seed, method, strategy: as in :func:`solve`, for every problem (None: each problem's own).
        progress: optional ``progress(done, total)``, called after each problem's result.
    """
    problems = list(problems)
    for i, problem in enumerate(problems):
        if not isinstance(problem, Problem):
            raise TypeError(f"solve_many: problems[{i}] is a {type(problem).__name__}, not a graspopt Problem")
    if progress is not None and not callable(progress):
        raise TypeError(f"solve_many: progress must be callable as progress(done, total), not {progress!r}")
    options = {k: v for k, v in (("method", method), ("strategy", strategy)) if v is not None}
    results: list[SolveResult | None] = [None] * len(problems)
    done = 0

    def one_done(*_) -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, len(problems))

    groups: dict[Any, list[int]] = {}
    for i, problem in enumerate(problems):
        if problem.robust is not None:
            results[i] = solve(problem, multistart=multistart, seed=seed, **options)
            one_done()
        else:
            groups.setdefault(optimize.structure_key(problem), []).append(i)
    for indices in groups.values():
        opt = optimize.optimizer_for(problems[indices[0]])
        solved = opt.solve_many([problems[i] for i in indices], multistart=multistart, seed=seed, progress=one_done,
                                **options)
        for i, result in zip(indices, solved, strict=True):
            results[i] = result
    return results
