"""Time of one wrench-space quality evaluation (graspopt.grasp_quality) on the fast path (no qhull, up to
``FAST_MAX_WRENCHES`` primitive wrenches) and on the qhull path, and of building a rounded polygon
(graspopt.shapes.Polygon, with its validation), in microseconds.

- The catalog problems' optima (``graspopt.solve``, one start) and random grasps of n fingers around a disk
  (friction 0.5: 2 primitive wrenches per finger; the qhull path only above 6 fingers). For each: the whole
  ``grasp_quality`` call with the fast path and with the qhull path (``FAST_MAX_WRENCHES`` set to 0 for that
  call), and the two paths alone on the same wrenches (``_fast_quality``, ``_qhull_quality``). The variants
  alternate call by call (the machine is shared); medians of ``--repeat`` calls, and the largest difference of
  the values.
- ``study_worker.quality_values`` (the study's quality columns) on the flagship optimum, both ways.

Run: python benchmarks/bench_quality.py [--repeat 400]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import numpy as np

import graspopt
from graspopt import Contact, grasp_quality, quality
from graspopt.quality import _TAIL, _fast_quality, _qhull_quality, primitive_wrenches
from graspopt.shapes import Polygon

ROOT = Path(__file__).resolve().parents[1]
CATALOG = ("flagship", "flagship_sliding", "four_fingers", "block", "bean", "l_bracket", "paper_two_fingers",
           "robust_top_heavy")


def grasp(n: int, seed: int = 0) -> list[Contact]:
    rng = np.random.default_rng(seed)
    out = []
    for a in np.sort(rng.uniform(0, 2 * math.pi, n)):
        out.append(Contact(position=(0.05 * math.cos(a), 0.05 * math.sin(a)),
                           angle=a + math.pi + rng.uniform(-0.3, 0.3), object_curvature=20.0,
                           finger_curvature=100.0, stiffness=(500.0, 500.0),
                           force=(-1.0, 0.0)))
    return out


def interleaved_us(variants: dict, repeat: int) -> dict[str, float]:
    """Median microseconds of each variant, the variants alternating call by call."""
    times: dict[str, list[float]] = {name: [] for name in variants}
    for fn in variants.values():  # warm caches
        fn()
    for _ in range(repeat):
        for name, fn in variants.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: 1e6 * statistics.median(values) for name, values in times.items()}


def qhull_only(fn):
    """fn run with the fast path switched off (every wrench set above FAST_MAX_WRENCHES)."""
    def run():
        saved = quality.FAST_MAX_WRENCHES
        quality.FAST_MAX_WRENCHES = 0
        try:
            return fn()
        finally:
            quality.FAST_MAX_WRENCHES = saved
    return run


def compare(label: str, contacts, mus, lc: float, repeat: int) -> None:
    wrenches, owner = primitive_wrenches(contacts, mus, characteristic_length=lc)
    rows = np.vstack([wrenches, _TAIL])  # the fast path's input: the wrenches, the origin, the unit axes
    n = len(contacts)
    call = lambda: grasp_quality(contacts, mus, characteristic_length=lc)  # noqa: E731
    fast, ref = call(), qhull_only(call)()
    diff = max(abs(fast.epsilon_l1 - ref.epsilon_l1), abs(fast.epsilon_linf - ref.epsilon_linf))
    same = (fast.force_closure, fast.grasp_matrix_rank) == (ref.force_closure, ref.grasp_matrix_rank)
    us = interleaved_us({"fast": call, "qhull": qhull_only(call),
                         "fast alone": lambda: _fast_quality(rows, owner, n),
                         "qhull alone": lambda: _qhull_quality(wrenches, owner, n)}, repeat)
    taken = "fast" if len(wrenches) <= quality.FAST_MAX_WRENCHES and _fast_quality(rows, owner, n) else "qhull"
    print(f"  {label:22s} {len(wrenches):2d} wrenches ({taken:5s}): grasp_quality {us['fast']:7.1f} us "
          f"(qhull path {us['qhull']:7.1f} us, x{us['qhull'] / us['fast']:5.1f}); paths alone "
          f"{us['fast alone']:6.1f} / {us['qhull alone']:6.1f} us; closure {fast.force_closure} "
          f"Q1 {fast.epsilon_l1:.4f} Q-inf {fast.epsilon_linf:.4f}, verdicts {'same' if same else 'DIFFER'}, "
          f"|diff| {diff:.1e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=400)
    args = parser.parse_args()
    from graspopt.study_worker import quality_values

    print("grasp_quality on the catalog optima (graspopt.solve, one start):")
    flagship = None
    for name in CATALOG:
        result = graspopt.solve(graspopt.load_problem(ROOT / "problems" / f"{name}.toml"), multistart=1)
        if not result.contacts:
            print(f"  {name}: no contacts")
            continue
        flagship = result if name == "flagship" else flagship
        compare(name, result.contacts, [c.friction or 0.0 for c in result.contacts], result.characteristic_length,
                args.repeat)
    print("grasp_quality on random grasps around a disk (friction 0.5):")
    for n in (2, 3, 4, 6, 8, 12, 16):
        compare(f"{n} fingers", grasp(n), 0.5, 0.05, max(10, args.repeat // 4))
    if flagship is not None:
        us = interleaved_us({"fast": lambda: quality_values(flagship),
                             "qhull": qhull_only(lambda: quality_values(flagship))}, args.repeat)
        print(f"study_worker.quality_values (flagship optimum): {us['fast']:.1f} us "
              f"(qhull path {us['qhull']:.1f} us, x{us['qhull'] / us['fast']:.1f})")
    print("Polygon (star polygon, fillet radius 0.1 mm):")
    for n in (6, 24, 96):
        angles = np.linspace(0, 2 * math.pi, n, endpoint=False)
        radii = 0.05 * (1 + 0.3 * np.cos(3 * angles))
        vertices = np.c_[radii * np.cos(angles), radii * np.sin(angles)].tolist()
        us = interleaved_us({"polygon": lambda v=vertices: Polygon(v, 1e-4)}, max(3, args.repeat // 20))
        print(f"  {n:3d} vertices: {us['polygon'] / 1e3:8.3f} ms")


if __name__ == "__main__":
    main()
