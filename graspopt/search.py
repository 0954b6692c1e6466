"""Global strategies over the free contact locations measured for issue 17, built on public APIs only.

Over free contact locations the max-min-eigenvalue design problem is nonconvex; at fixed locations it is a
convex SDP (:class:`graspopt.certify.FixedLocationSDP`, global over stiffnesses and forces, eqs. (15), (17),
(20), (22), (25), (28)). The strategies here combine the two:

* :func:`default`: the default solve, ``graspopt.solve(problem, seed=s)`` ("auto" method, "adaptive" strategy:
  :mod:`graspopt.multistart`);
* :func:`multistart`: the earlier default, IPOPT on exactly ``problem.solver.multistart`` uniform random starts
  (``method="ipopt", strategy="multistart"``);
* :func:`screen_and_refine`: a scrambled Halton sample of location tuples over the free ranges, each scored by
  the fixed-location SDP (its value is attained, so it is a lower bound of the best basin it lies in); the
  best-scored tuples, kept apart by a minimum separation (one start per basin rather than many neighbours),
  start one NLP each with the SDP's stiffnesses and forces; refinement stops once the best value has been
  reached from ``confirm`` starts (at least ``min_refine`` run) or after ``max_refine`` starts;
* :func:`basin_hopping`: a short multistart, then perturbation starts from the best design so far (locations
  moved by a normal step of a fraction of their range, stiffnesses and forces kept), moving on improvement;
* :func:`hybrid`: the union of multistart and screening (the best of today's multistart and the screened refinements).

Every strategy returns a :class:`GlobalResult`: the best :class:`graspopt.result.SolveResult`, the distinct
local optima found (value in N/m, locations, number of starts reaching each), the number of starts reaching the
best, and whether the fixed-location SDP at the returned locations agrees with the returned value. Location
parameters follow the shape's parametrization (rad for ellipses/superellipses/curves, arc length in m for
rounded rectangles). The measurements are in docs/performance.md ("Global search"); the strategy chosen for
``graspopt.solve`` is explained in docs/optimizer.md. The NLP starts of the prototypes are IPOPT starts of
exactly the requested number (``method="ipopt", strategy="multistart"``), as measured.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from .certify import FixedLocationSDP
from .model import GraspInputError
from .optimize import solve as _solve
from .problem import Problem, Variable
from .result import SolveResult

__all__ = ["LocalOptimum", "GlobalResult", "free_location_ranges", "halton", "with_start", "cluster_optima",
           "check_sdp", "default", "multistart", "screen_and_refine", "basin_hopping", "hybrid", "STRATEGIES", "RTOL"]

#: Relative tolerance of "two starts reached the same value" (the issue's target, as ``BEST_RTOL``).
RTOL = 1e-6
#: Two optima are the same when their free locations differ by at most this fraction of each range.
LOCATION_TOL = 1e-3
_PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37)


@dataclass(frozen=True)
class LocalOptimum:
    """One distinct local optimum found by a strategy.

    Attributes:
        value: min eigenvalue of ``D H D`` (N/m) at the optimum.
        locations: per finger the location parameter (None for frame-given fingers), or None when the strategy
            only knows the value (the non-reported starts of a plain multistart).
        n_starts: how many starts converged to it.
    """

    value: float
    locations: tuple[float | None, ...] | None
    n_starts: int


@dataclass(frozen=True)
class GlobalResult:
    """Result of a global strategy: the best design and how sure it is.

    Attributes:
        best: the best successful :class:`SolveResult` (None if no start succeeded).
        local_optima: distinct optima, best first (:class:`LocalOptimum`).
        n_starts: NLP starts run.
        n_reached_best: starts whose value is within :data:`RTOL` (relative) of the best.
        n_screened: location tuples scored by the fixed-location SDP (0 for plain multistart).
        sdp_value: t* (N/m) of the fixed-location SDP at the best's locations (None if not computed/failed).
        sdp_agrees: ``|t* - best| <= RTOL |t*|`` (None without ``sdp_value``): the NLP's stiffnesses and forces are
            globally optimal at its locations.
        strategy: the strategy's name.
        time: wall time (s), screening, refinement and the agreement check included.
    """

    best: SolveResult | None
    local_optima: tuple[LocalOptimum, ...]
    n_starts: int
    n_reached_best: int
    n_screened: int
    sdp_value: float | None
    sdp_agrees: bool | None
    strategy: str
    time: float

    @property
    def value(self) -> float:
        """Best min eigenvalue (N/m); NaN without a successful start."""
        return self.best.min_eigenvalue if self.best is not None else math.nan

    def summary(self) -> str:
        """One line for reports and the CLI: "best of 3 local optima, reached from 9 of 20 starts"."""
        n = len(self.local_optima)
        text = (f"best of {n} local optim{'um' if n == 1 else 'a'}, reached from {self.n_reached_best} of "
                f"{self.n_starts} start{'' if self.n_starts == 1 else 's'}")
        if self.sdp_agrees is not None:
            text += "; SDP at these locations " + ("agrees" if self.sdp_agrees else "disagrees")
        return text


# ------------------------------------------------------------------------------------------- helpers

def free_location_ranges(problem: Problem) -> tuple[tuple[int, float, float], ...]:
    """(finger index, min, max) of every free location; on piecewise shapes intersected with the smooth piece of
    its initial value (where the NLP keeps it)."""
    out = []
    shape = problem.shape
    for k, finger in enumerate(problem.fingers):
        loc = finger.location
        if loc is None or not loc.is_free:
            continue
        lo, hi = loc.lower[0], loc.upper[0]
        if getattr(shape, "is_piecewise", False):
            t0 = loc.value[0]
            offset = math.floor(t0 / shape.period) * shape.period
            a, b = shape.piece_bounds(t0)
            lo, hi = max(lo, a + offset), min(hi, b + offset)
        out.append((k, float(lo), float(hi)))
    return tuple(out)


def halton(n: int, d: int, seed: int | None = None) -> np.ndarray:
    """(n, d) points of the Halton sequence in [0, 1)^d (indices 1..n, bases 2, 3, 5, ...); with a ``seed``,
    randomly shifted modulo 1 (Cranley-Patterson), so that each seed gives an independent low-discrepancy set."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise GraspInputError("n", n, "must be an integer >= 0")
    if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or not 0 <= d <= len(_PRIMES):
        raise GraspInputError("d", d, f"must be an integer in 0..{len(_PRIMES)}")
    out = np.zeros((int(n), int(d)))
    for j in range(d):
        base = _PRIMES[j]
        for i in range(n):
            f, r, k = 1.0, 0.0, i + 1
            while k > 0:
                f /= base
                r += f * (k % base)
                k //= base
            out[i, j] = r
    if seed is not None:
        out = (out + np.random.default_rng(seed).random(d)) % 1.0
    return out


def with_start(problem: Problem, locations, stiffness=None, forces=None) -> Problem:
    """The problem with new initial values (clipped to the bounds): ``locations`` per finger (None keeps the
    finger's), optional ``stiffness`` (N/m) and ``forces`` (N) per finger (e.g. a fixed-location SDP optimum)."""

    def clipped(var: Variable, value) -> Variable:
        if not var.is_free:
            return var
        v = tuple(min(max(float(x), a), b) for x, a, b in zip(value, var.lower, var.upper, strict=True))
        return Variable(value=v, lower=var.lower, upper=var.upper)

    fingers = list(problem.fingers)
    for k, finger in enumerate(fingers):
        new = {}
        if locations is not None and locations[k] is not None and finger.location is not None:
            new["location"] = clipped(finger.location, (locations[k],))
        if stiffness:
            new["stiffness"] = clipped(finger.stiffness, stiffness[k])
        if forces:
            new["force"] = clipped(finger.force, forces[k])
        fingers[k] = dataclasses.replace(finger, **new)
    return problem.replace(fingers=tuple(fingers))


def cluster_optima(points, ranges, *, rtol: float = RTOL, location_tol: float = LOCATION_TOL
                   ) -> tuple[LocalOptimum, ...]:
    """Group converged starts into distinct optima, best first.

    Args:
        points: (value (N/m), locations per finger or None) of each successful start.
        ranges: :func:`free_location_ranges` of the problem (the location scale per free finger).
        rtol: values within ``rtol`` (relative) are equal.
        location_tol: free locations within ``location_tol`` of their range width are equal; a start without
            locations joins an optimum by value alone.
    """
    optima: list[list] = []  # [value, locations, count]
    for value, locations in sorted(points, key=lambda p: -p[0]):
        for opt in optima:
            same_value = abs(value - opt[0]) <= rtol * max(abs(value), abs(opt[0]))
            same_place = locations is None or opt[1] is None or all(
                abs(locations[k] - opt[1][k]) <= location_tol * max(hi - lo, 1e-12) for k, lo, hi in ranges)
            if same_value and same_place:
                opt[2] += 1
                if opt[1] is None:
                    opt[1] = locations
                break
        else:
            optima.append([value, locations, 1])
    return tuple(LocalOptimum(value=float(v), locations=None if loc is None else tuple(loc), n_starts=c)
                 for v, loc, c in optima)


def _finish(problem, strategy, t0, best, points, n_starts, n_screened, sdp) -> GlobalResult:
    ranges = free_location_ranges(problem)
    optima = cluster_optima(points, ranges)
    n_best = 0
    sdp_value, agrees = None, None
    if best is not None:
        v = best.min_eigenvalue
        n_best = sum(1 for value, _ in points if abs(value - v) <= RTOL * abs(v))
        sdp = sdp or FixedLocationSDP(problem)
        cert = sdp.solve(best.locations, [c.stiffness_angle for c in best.contacts])
        if cert.success:
            sdp_value = cert.min_eigenvalue
            agrees = abs(sdp_value - v) <= RTOL * max(abs(sdp_value), 1e-12)
    return GlobalResult(best=best, local_optima=optima, n_starts=n_starts, n_reached_best=n_best,
                        n_screened=n_screened, sdp_value=sdp_value, sdp_agrees=agrees, strategy=strategy,
                        time=time.perf_counter() - t0)


def _better(a: SolveResult | None, b: SolveResult) -> SolveResult | None:
    if not b.success or not math.isfinite(b.min_eigenvalue):
        return a
    return b if a is None or b.min_eigenvalue > a.min_eigenvalue else a


# ------------------------------------------------------------------------------------------- strategies

def solve(problem: Problem, *, multistart: int | None = None, seed: int | None = None) -> SolveResult:
    """The prototypes' NLP call: IPOPT from exactly ``multistart`` starts (the path they were measured with)."""
    return _solve(problem, multistart=multistart, seed=seed, method="ipopt", strategy="multistart")


def check_sdp(result: SolveResult) -> SolveResult:
    """``result`` with ``multistart.sdp_value``/``sdp_agrees`` set: the fixed-location SDP (global over stiffnesses
    and forces, :class:`graspopt.certify.FixedLocationSDP`) at its locations and stiffness angles, and whether its
    value (N/m) equals the result's within :data:`RTOL` (None, None when the result failed or the SDP did)."""
    if not result.success or not result.contacts:
        return result
    try:
        cert = FixedLocationSDP(result.problem).solve(result.locations, [c.stiffness_angle for c in result.contacts])
    except (GraspInputError, ValueError, RuntimeError, ArithmeticError):
        return result
    if not cert.success or not math.isfinite(cert.min_eigenvalue):
        return result
    value = float(cert.min_eigenvalue)
    agrees = abs(value - result.min_eigenvalue) <= RTOL * max(abs(value), 1e-12)
    summary = dataclasses.replace(result.multistart, sdp_value=value, sdp_agrees=agrees)
    return dataclasses.replace(result, multistart=summary)


def default(problem: Problem, seed: int = 0, *, check_sdp: bool = False) -> GlobalResult:
    """The default ``graspopt.solve(problem, seed=seed)``; its own local optima and counts."""
    t0 = time.perf_counter()
    result = _solve(problem, seed=seed)
    ms = result.multistart
    best = result if result.success else None
    optima = tuple(LocalOptimum(o.value, o.locations, o.n_starts) for o in ms.local_optima)
    sdp_value, agrees = ms.sdp_value, ms.sdp_agrees
    if check_sdp and best is not None and agrees is None:
        cert = FixedLocationSDP(problem).solve(best.locations, [c.stiffness_angle for c in best.contacts])
        if cert.success:
            sdp_value = cert.min_eigenvalue
            agrees = abs(sdp_value - best.min_eigenvalue) <= RTOL * max(abs(sdp_value), 1e-12)
    return GlobalResult(best=best, local_optima=optima, n_starts=ms.n_starts, n_reached_best=ms.n_reached_best,
                        n_screened=0, sdp_value=sdp_value, sdp_agrees=agrees, strategy="default",
                        time=time.perf_counter() - t0)


def multistart(problem: Problem, seed: int = 0, *, n_starts: int | None = None, check_sdp: bool = True
               ) -> GlobalResult:
    """Today's default: ``graspopt.solve(problem, multistart=n_starts, seed=seed)`` (uniform random starts).

    Its :class:`MultistartSummary` keeps per-start values only, so the optima other than the reported one are
    distinguished by value (their ``locations`` are None).
    """
    t0 = time.perf_counter()
    result = solve(problem, multistart=n_starts, seed=seed)
    ms = result.multistart
    points = [(v, None) for v, s in zip(ms.values, ms.statuses, strict=True)
              if s in ("optimal", "acceptable") and math.isfinite(v)]
    best = result if result.success else None
    if best is not None:  # the reported start is the one with locations
        points = [(v, result.locations if i == 0 else None) for i, (v, _) in enumerate(
            sorted(points, key=lambda p: -p[0]))]
    out = _finish(problem, "multistart", t0, best, points, ms.n_starts, 0, None) if check_sdp else \
        _finish_no_sdp(problem, "multistart", t0, best, points, ms.n_starts)
    return out


def _finish_no_sdp(problem, strategy, t0, best, points, n_starts) -> GlobalResult:
    optima = cluster_optima(points, free_location_ranges(problem))
    v = best.min_eigenvalue if best is not None else math.nan
    n_best = sum(1 for value, _ in points if abs(value - v) <= RTOL * abs(v)) if best is not None else 0
    return GlobalResult(best=best, local_optima=optima, n_starts=n_starts, n_reached_best=n_best, n_screened=0,
                        sdp_value=None, sdp_agrees=None, strategy=strategy, time=time.perf_counter() - t0)


def _screen(problem: Problem, sdp: FixedLocationSDP, n_screen: int, seed: int):
    """SDP score of the problem's own locations and of ``n_screen`` shifted-Halton location tuples."""
    ranges = free_location_ranges(problem)
    base = [None if f.location is None else f.location.value[0] for f in problem.fingers]
    tuples = [list(base)]
    for u in halton(n_screen, len(ranges), seed):
        loc = list(base)
        for (k, lo, hi), x in zip(ranges, u, strict=True):
            loc[k] = lo + x * (hi - lo)
        tuples.append(loc)
    scored = []
    for loc in tuples:
        cert = sdp.solve(loc)
        if cert.success and math.isfinite(cert.min_eigenvalue) and cert.stiffness:
            scored.append((cert.min_eigenvalue, loc, cert))
    scored.sort(key=lambda s: -s[0])
    return ranges, scored


def _separated(scored, ranges, min_separation: float, limit: int):
    """Best-scored tuples, each at least ``min_separation`` (fraction of the ranges, max norm) from those kept."""
    kept = []
    for score, loc, cert in scored:
        if all(max((abs(loc[k] - other[k]) / max(hi - lo, 1e-12) for k, lo, hi in ranges), default=0.0)
               >= min_separation for _, other, _ in kept):
            kept.append((score, loc, cert))
            if len(kept) == limit:
                break
    return kept


def screen_and_refine(problem: Problem, seed: int = 0, *, n_screen: int = 64, min_refine: int = 3,
                      max_refine: int = 8, confirm: int = 2, min_separation: float = 0.15,
                      sdp: FixedLocationSDP | None = None) -> GlobalResult:
    """SDP screening of ``n_screen`` shifted-Halton location tuples (plus the problem's own), NLP refinement of the
    best-scored, mutually separated ones (one start each, SDP stiffnesses/forces as initial values), adaptive stop.

    Refinement runs candidates best score first; after ``min_refine`` starts it stops as soon as the best value
    has been reached from ``confirm`` starts, at the latest after ``max_refine``.
    """
    for name, v, lo in (("n_screen", n_screen, 0), ("min_refine", min_refine, 1), ("max_refine", max_refine, 1),
                        ("confirm", confirm, 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise GraspInputError(name, v, f"must be an integer >= {lo}")
    t0 = time.perf_counter()
    sdp = sdp or FixedLocationSDP(problem)
    ranges, scored = _screen(problem, sdp, n_screen, seed)
    candidates = _separated(scored, ranges, min_separation, max_refine)
    best, points, n_starts = None, [], 0
    for _, loc, cert in candidates:
        result = solve(with_start(problem, loc, cert.stiffness, cert.forces), multistart=1)
        n_starts += 1
        best = _better(best, result)
        if result.success and math.isfinite(result.min_eigenvalue):
            points.append((result.min_eigenvalue, result.locations))
        if best is not None and n_starts >= min_refine:
            v = best.min_eigenvalue
            if sum(1 for value, _ in points if abs(value - v) <= RTOL * abs(v)) >= confirm:
                break
    return _finish(problem, "screen_and_refine", t0, best, points, n_starts, n_screen + 1, sdp)


def basin_hopping(problem: Problem, seed: int = 0, *, n_initial: int = 5, n_hops: int = 15, step: float = 0.15
                  ) -> GlobalResult:
    """Multistart with ``n_initial`` starts, then ``n_hops`` perturbation starts from the best design so far.

    Each hop moves every free location by a normal step of ``step`` times its range width (clipped to the range),
    keeps the best design's stiffnesses and forces as initial values, runs one NLP start and moves to the result
    if it is better (monotone basin hopping). The hops use ``numpy.random.default_rng(seed)``.
    """
    for name, v, lo in (("n_initial", n_initial, 1), ("n_hops", n_hops, 0)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise GraspInputError(name, v, f"must be an integer >= {lo}")
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise GraspInputError("step", step, "must be a finite number > 0 (fraction of the location range)")
    t0 = time.perf_counter()
    ranges = free_location_ranges(problem)
    ms = multistart(problem, seed, n_starts=n_initial, check_sdp=False)
    points = [(o.value, o.locations) for o in ms.local_optima for _ in range(o.n_starts)]
    best, n_starts = ms.best, ms.n_starts
    rng = np.random.default_rng(seed)
    for _ in range(n_hops if best is not None else 0):
        loc = list(best.locations)
        for k, lo, hi in ranges:
            loc[k] = min(max(loc[k] + rng.normal() * step * (hi - lo), lo), hi)
        result = solve(with_start(problem, loc, [c.stiffness for c in best.contacts],
                                  [c.force for c in best.contacts]), multistart=1)
        n_starts += 1
        if result.success and math.isfinite(result.min_eigenvalue):
            points.append((result.min_eigenvalue, result.locations))
        best = _better(best, result)
    return _finish(problem, "basin_hopping", t0, best, points, n_starts, 0, None)


def hybrid(problem: Problem, seed: int = 0, *, n_starts: int | None = None, n_screen: int = 32,
           max_refine: int = 3, sdp: FixedLocationSDP | None = None) -> GlobalResult:
    """Today's multistart plus ``max_refine`` SDP-screened refinements (no adaptive stop); the best of both."""
    t0 = time.perf_counter()
    sdp = sdp or FixedLocationSDP(problem)
    ms = multistart(problem, seed, n_starts=n_starts, check_sdp=False)
    sr = screen_and_refine(problem, seed, n_screen=n_screen, min_refine=max_refine, max_refine=max_refine,
                           confirm=max_refine + 1, sdp=sdp)
    points = [(o.value, o.locations) for o in ms.local_optima for _ in range(o.n_starts)]
    points += [(o.value, o.locations) for o in sr.local_optima for _ in range(o.n_starts)]
    best = ms.best
    if sr.best is not None:
        best = _better(best, sr.best)
    return _finish(problem, "hybrid", t0, best, points, ms.n_starts + sr.n_starts, sr.n_screened, sdp)


#: name -> strategy(problem, seed) with its default settings.
STRATEGIES = {"default": default, "multistart": multistart, "screen_and_refine": screen_and_refine,
              "basin_hopping": basin_hopping, "hybrid": hybrid}
