"""Build tests/data/global_reference.json: brute-force best values over the free contact locations.

For every problem of the catalog (``problems/*.toml`` without a ``[study]`` or ``[robust]`` table) and of
``problems/hard/``:

1. **Grid.** Each free contact location takes ``n`` evenly spaced values over its range (its ``min``/``max``
   intersected with the smooth piece of its initial value on piecewise shapes, as the NLP bounds it); at every
   point of the product grid the fixed-location SDP (:class:`graspopt.certify.FixedLocationSDP`: the global
   optimum over stiffnesses and forces at those locations) is solved. ``n`` is chosen so that the grid has at
   most ``--max-grid`` points (default 4096).
2. **Candidates.** The grid's local maxima (no better neighbour in the grid, 3^d - 1 neighbours), best first,
   at most ``--candidates``.
3. **SDP refinement.** From each candidate, Nelder-Mead on the SDP value itself over the free locations (clipped
   to their ranges): a search that never calls the NLP.
4. **NLP refinement.** From each SDP-refined point, one IPOPT start (``graspopt.solve(..., multistart=1)``) with the
   SDP's optimal stiffnesses and forces as initial values, and the SDP re-solved at the NLP's locations.

5. **Multistart cross-check.** One IPOPT ``graspopt.solve(..., multistart=--starts)`` with a seed outside 0..29
   (uniform random starts), so that a basin the grid missed still enters the reference.

The reference value is the best of steps 3 to 5 (each an attained, feasible design), and its source is recorded,
with whether the grid-based steps alone reach it (``grid_reaches_reference``);
problems without free locations get the SDP value at their fixed locations (where the SDP applies). Every
number is stored with how it was obtained, so that ``tests/test_global_reference.py`` can regenerate a subset.

Run: python benchmarks/build_global_reference.py [--only NAME ...] [--max-grid 4096] [--out PATH]
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import itertools
import json
import math
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

import graspopt
from graspopt.certify import FORCE_RTOL, FixedLocationSDP
from graspopt.problem import Variable

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "tests" / "data" / "global_reference.json"
#: Relative tolerance of "the same value" (the issue's target).
RTOL = 1e-6
#: Seed of the multistart cross-check: outside the seeds 0..29 the tests count.
MULTISTART_SEED = 1000


def problem_files() -> list[Path]:
    """Catalog problems (no [study] table, no [robust] table: a robust solve maximizes another objective) and the
    hard set, in a fixed order."""
    catalog = [p for p in sorted((ROOT / "problems").glob("*.toml"))
               if not {"study", "robust"} & set(tomllib.loads(p.read_text()))]
    return catalog + sorted((ROOT / "problems" / "hard").glob("*.toml"))


def free_fingers(problem) -> list[int]:
    return [k for k, f in enumerate(problem.fingers) if f.location is not None and f.location.is_free]


def location_range(problem, k: int) -> tuple[float, float]:
    """[min, max] of finger k's free location, intersected with the piece of its initial value (piecewise)."""
    loc = problem.fingers[k].location
    lo, hi = loc.lower[0], loc.upper[0]
    shape = problem.shape
    if getattr(shape, "is_piecewise", False):
        t0 = loc.value[0]
        offset = math.floor(t0 / shape.period) * shape.period
        a, b = shape.piece_bounds(t0)
        lo, hi = max(lo, a + offset), min(hi, b + offset)
    return float(lo), float(hi)


def grid_size(n_free: int, max_grid: int) -> int:
    """Points per free location: the largest n with n ** n_free <= max_grid (at least 3)."""
    if n_free == 0:
        return 1
    n = int(math.floor(max_grid ** (1.0 / n_free) + 1e-9))
    return max(n, 3)


def full_locations(problem, free: list[int], point) -> list[float | None]:
    locations = [None if f.location is None else f.location.value[0] for f in problem.fingers]
    for k, v in zip(free, point, strict=True):
        locations[k] = float(v)
    return locations


def sdp_value(sdp: FixedLocationSDP, problem, free, point) -> tuple[float, object]:
    cert = sdp.solve(full_locations(problem, free, point))
    return (cert.min_eigenvalue if cert.success else math.nan), cert


def grid_search(problem, n: int, sdp: FixedLocationSDP | None = None) -> dict:
    """SDP value at every point of the n^d product grid over the free locations."""
    free = free_fingers(problem)
    ranges = [location_range(problem, k) for k in free]
    axes = [np.linspace(lo, hi, n) for lo, hi in ranges]
    sdp = sdp or FixedLocationSDP(problem)
    shape = tuple(n for _ in free)
    values = np.full(shape, np.nan)
    for idx in itertools.product(*(range(n) for _ in free)):
        values[idx] = sdp_value(sdp, problem, free, [axes[j][i] for j, i in enumerate(idx)])[0]
    return {"free": free, "ranges": ranges, "axes": axes, "values": values}


def local_maxima(values: np.ndarray) -> list[tuple[int, ...]]:
    """Grid indices whose value is finite and >= every finite neighbour's (3^d - 1 neighbours), best first."""
    out = []
    d = values.ndim
    for idx in itertools.product(*(range(s) for s in values.shape)):
        v = values[idx]
        if not math.isfinite(v):
            continue
        ok = True
        for step in itertools.product((-1, 0, 1), repeat=d):
            if not any(step):
                continue
            j = tuple(i + s for i, s in zip(idx, step, strict=True))
            if all(0 <= a < b for a, b in zip(j, values.shape, strict=True)) and values[j] > v:
                ok = False
                break
        if ok:
            out.append(idx)
    out.sort(key=lambda i: -values[i])
    return out


def refine_sdp(problem, sdp, free, ranges, point) -> tuple[np.ndarray, float]:
    """Nelder-Mead on the SDP value over the free locations (clipped to their ranges), from ``point``."""
    lo = np.array([r[0] for r in ranges])
    hi = np.array([r[1] for r in ranges])
    width = hi - lo

    def negative(u):
        x = np.clip(lo + u * width, lo, hi)
        v = sdp_value(sdp, problem, free, x)[0]
        return -v if math.isfinite(v) else 1e12

    u0 = (np.asarray(point) - lo) / width
    simplex = [u0] + [u0 + 0.02 * np.eye(len(free))[i] * (1 if u0[i] < 0.5 else -1) for i in range(len(free))]
    res = minimize(negative, u0, method="Nelder-Mead",
                   options={"initial_simplex": np.array(simplex), "xatol": 1e-10, "fatol": 1e-9, "maxfev": 600})
    x = np.clip(lo + res.x * width, lo, hi)
    return x, sdp_value(sdp, problem, free, x)[0]


def start_problem(problem, free, point, cert):
    """The problem with initial locations ``point`` and initial stiffnesses/forces from an SDP certificate."""
    fingers = list(problem.fingers)

    def clipped(var, value):
        if not var.is_free:
            return var
        v = tuple(min(max(x, a), b) for x, a, b in zip(value, var.lower, var.upper, strict=True))
        return Variable(value=v, lower=var.lower, upper=var.upper)

    for j, k in enumerate(free):
        loc = fingers[k].location
        fingers[k] = dataclasses.replace(fingers[k], location=clipped(loc, (float(point[j]),)))
    if cert is not None and cert.success and cert.stiffness:
        for k, f in enumerate(fingers):
            fingers[k] = dataclasses.replace(f, stiffness=clipped(f.stiffness, cert.stiffness[k]),
                                             force=clipped(f.force, cert.forces[k]))
    return problem.replace(fingers=tuple(fingers))


def build_one(path: Path, max_grid: int, n_candidates: int, n_starts: int = 200) -> dict:
    t0 = time.perf_counter()
    problem = graspopt.load_problem(path)
    free = free_fingers(problem)
    angles_free = [k for k, f in enumerate(problem.fingers) if f.stiffness_angle.is_free]
    sdp = FixedLocationSDP(problem)
    entry = {"file": str(path.relative_to(ROOT)), "name": problem.name, "free_fingers": free,
             "stiffness_angles_free": angles_free, "rtol": RTOL}
    if not free:
        value, cert = sdp_value(sdp, problem, [], [])
        entry.update({"method": "fixed locations: fixed-location SDP at the given locations",
                      "sdp_status": cert.status, "reference": value if math.isfinite(value) else None,
                      "reference_locations": full_locations(problem, [], []),
                      "time_s": time.perf_counter() - t0})
        return entry
    n = grid_size(len(free), max_grid)
    g = grid_search(problem, n, sdp)
    values = g["values"]
    t_grid = time.perf_counter() - t0
    maxima = local_maxima(values)[:n_candidates]
    candidates = []
    for idx in maxima:
        cell = np.array([g["axes"][j][i] for j, i in enumerate(idx)])
        x_sdp, v_sdp = refine_sdp(problem, sdp, free, g["ranges"], cell)
        _, cert = sdp_value(sdp, problem, free, x_sdp)
        result = graspopt.solve(start_problem(problem, free, x_sdp, cert), multistart=1, method="ipopt",
                                strategy="multistart")
        nlp_loc = [result.locations[k] for k in free] if result.contacts else None
        v_nlp = result.min_eigenvalue if result.success else None
        v_sdp_at_nlp = sdp_value(sdp, problem, free, nlp_loc)[0] if nlp_loc is not None else math.nan
        candidates.append({
            "grid_index": [int(i) for i in idx], "grid_locations": cell.tolist(), "grid_value": float(values[idx]),
            "sdp_refined_locations": x_sdp.tolist(), "sdp_refined_value": v_sdp if math.isfinite(v_sdp) else None,
            "nlp_status": result.status, "nlp_locations": nlp_loc, "nlp_value": v_nlp,
            "sdp_at_nlp_locations": v_sdp_at_nlp if math.isfinite(v_sdp_at_nlp) else None,
        })
    best_val, best_loc, source = -math.inf, None, None
    for c in candidates:
        if c["sdp_refined_value"] is not None and c["sdp_refined_value"] > best_val:
            best_val, best_loc, source = c["sdp_refined_value"], c["sdp_refined_locations"], "sdp_nelder_mead"
        if c["nlp_value"] is not None and c["nlp_value"] > best_val:
            best_val, best_loc, source = c["nlp_value"], c["nlp_locations"], "nlp_from_sdp_refined"
    grid_best_value = best_val
    ms = graspopt.solve(problem, multistart=n_starts, seed=MULTISTART_SEED, method="ipopt", strategy="multistart")
    ms_value = ms.min_eigenvalue if ms.success else None
    if ms_value is not None and ms_value > best_val:
        best_val, best_loc, source = ms_value, [ms.locations[k] for k in free], "nlp_multistart"
    finite = values[np.isfinite(values)]
    gi = np.unravel_index(np.nanargmax(values), values.shape) if finite.size else None
    sdp_check = sdp_value(sdp, problem, free, best_loc)[0] if best_loc is not None else math.nan
    entry.update({
        "method": ("product grid of fixed-location SDPs over the free locations, Nelder-Mead on the SDP value "
                   "from the grid's local maxima, one NLP start from each refined point; reference = best "
                   "attained value of the last two steps"),
        "ranges": g["ranges"], "points_per_location": n, "n_grid": int(values.size),
        "n_grid_feasible": int(finite.size),
        "grid_best": {"value": float(values[gi]) if gi is not None else None,
                      "locations": [float(g["axes"][j][i]) for j, i in enumerate(gi)] if gi is not None else None,
                      "index": [int(i) for i in gi] if gi is not None else None},
        "n_grid_local_maxima": len(local_maxima(values)),
        "candidates": candidates,
        "reference": best_val if math.isfinite(best_val) else None,
        "reference_locations": full_locations(problem, free, best_loc) if best_loc is not None else None,
        "reference_source": source,
        "grid_refined_best": grid_best_value if math.isfinite(grid_best_value) else None,
        "multistart": {"starts": n_starts, "seed": MULTISTART_SEED, "value": ms_value,
                       "n_reached_best": ms.multistart.n_reached_best},
        "grid_reaches_reference": bool(math.isfinite(grid_best_value)
                                       and grid_best_value >= best_val - RTOL * abs(best_val)),
        "sdp_at_reference": sdp_check if math.isfinite(sdp_check) else None,
        "grid_time_s": t_grid, "time_s": time.perf_counter() - t0,
    })
    return entry


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=None, help="problem names (the TOML 'name') to rebuild")
    ap.add_argument("--max-grid", type=int, default=4096, help="largest number of grid points per problem")
    ap.add_argument("--candidates", type=int, default=12, help="grid local maxima refined per problem")
    ap.add_argument("--starts", type=int, default=200, help="starts of the multistart cross-check")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    data = {"problems": {}}
    if args.out.exists():
        data = json.loads(args.out.read_text())
    for path in problem_files():
        name = graspopt.load_problem(path).name
        if args.only and name not in args.only:
            continue
        entry = build_one(path, args.max_grid, args.candidates, args.starts)
        data["problems"][name] = entry
        ref = entry["reference"]
        print(f"{name:32s} reference {ref!s:>22} N/m  grid {entry.get('n_grid', 1):6d} "
              f"({entry.get('points_per_location', 1)}/loc)  local maxima {entry.get('n_grid_local_maxima', '-')}"
              f"  via {entry.get('reference_source', entry['method'][:20])}  grid reaches it: "
              f"{entry.get('grid_reaches_reference', '-')}  {entry['time_s']:.1f} s", flush=True)
    data.update({
        "generated_by": "benchmarks/build_global_reference.py", "max_grid": args.max_grid,
        "sdp_force_rtol": FORCE_RTOL,
        "candidates": args.candidates, "multistart_starts": args.starts,
        "generated_at": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "versions": {"graspopt": graspopt.__version__, "python": sys.version.split()[0]},
    })
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n")
    tmp.replace(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
