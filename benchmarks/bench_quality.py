"""Time of one wrench-space quality evaluation (graspopt.grasp_quality: qhull hulls for Q1 and Q-infinity) and of
building a rounded polygon (graspopt.shapes.Polygon, with its validation), in milliseconds.

Random grasps of n fingers around a disk (friction 0.5, so 2 primitive wrenches per finger); Q-infinity's
Minkowski sum is pruned to its hull's vertices after each finger. Prints the median of ``--repeat`` calls.

Run: python benchmarks/bench_quality.py [--repeat 50]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from graspopt import Contact, grasp_quality
from graspopt.shapes import Polygon


def grasp(n: int, seed: int = 0) -> list[Contact]:
    rng = np.random.default_rng(seed)
    out = []
    for a in np.sort(rng.uniform(0, 2 * math.pi, n)):
        out.append(Contact(position=(0.05 * math.cos(a), 0.05 * math.sin(a)),
                           angle=a + math.pi + rng.uniform(-0.3, 0.3), object_curvature=20.0,
                           finger_curvature=100.0, stiffness=(500.0, 500.0),
                           force=(-1.0, 0.0)))
    return out


def median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=50)
    args = parser.parse_args()
    print("grasp_quality (friction 0.5):")
    for n in (2, 3, 4, 6, 8, 12, 16):
        contacts = grasp(n)
        q = grasp_quality(contacts, 0.5, characteristic_length=0.05)
        ms = median_ms(lambda c=contacts: grasp_quality(c, 0.5, characteristic_length=0.05), args.repeat)
        print(f"  {n:2d} fingers: {ms:8.3f} ms  (force closure {q.force_closure}, Q1 {q.epsilon_l1:.4f}, "
              f"Q-inf {q.epsilon_linf:.4f})")
    print("Polygon (star polygon, fillet radius 0.1 mm):")
    for n in (6, 24, 96):
        angles = np.linspace(0, 2 * math.pi, n, endpoint=False)
        radii = 0.05 * (1 + 0.3 * np.cos(3 * angles))
        vertices = np.c_[radii * np.cos(angles), radii * np.sin(angles)].tolist()
        ms = median_ms(lambda v=vertices: Polygon(v, 1e-4), max(3, args.repeat // 5))
        print(f"  {n:3d} vertices: {ms:8.3f} ms")


if __name__ == "__main__":
    main()
