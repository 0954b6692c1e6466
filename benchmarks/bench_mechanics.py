"""Throughput of the batched G/H evaluation (graspopt.batch_eval), in contact evaluations per second.

One "contact evaluation" is G_k (3) and H_k (3x3) of one finger contact, eqs. (15)/(17) or (21)/(22 corrected).
Random contacts (both curvature signs, tilted stiffness frames), half of them sliding. Prints the best of
``--repeat`` runs for:

* ``evaluate_contacts`` (chunked numpy, 1 and 2 threads), without and with the eigenvalues of D H_k D;
* ``evaluate_grasps`` (3 fingers per grasp + load, min eigenvalue of D H D per grasp);
* for comparison: ``contact_terms`` on the whole arrays at once (unchunked numpy), a CasADi ``Function.map``
  of the same expressions, and a Python loop over ``contact_gradient_hessian``.

Target: at least 1,000,000 contact evaluations of G and H per second on a 2-core machine.

Run: python benchmarks/bench_mechanics.py [--n 1000000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import math
import time

import casadi as ca
import numpy as np

import graspopt
from graspopt.batch_eval import evaluate_contacts, evaluate_grasps
from graspopt.mechanics import contact_terms, to_casadi

TARGET = 1_000_000


def random_contacts(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    kappa_o = rng.uniform(-20.0, 60.0, n)
    kappa_f = rng.uniform(25.0, 120.0, n)
    sliding = rng.random(n) < 0.5
    fy = np.where(sliding, 0.0, rng.uniform(-2.0, 2.0, n))
    return {
        "position": rng.uniform(-0.05, 0.05, (n, 2)),
        "angle": rng.uniform(-math.pi, math.pi, n),
        "object_curvature": kappa_o,
        "finger_curvature": kappa_f,
        "stiffness": rng.uniform(100.0, 3000.0, (n, 2)),
        "force": np.column_stack([rng.uniform(-10.0, -0.5, n), fy]),
        "stiffness_angle": rng.uniform(-math.pi, math.pi, n),
        "sliding": sliding,
    }


def best_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def report(label: str, count: int, seconds: float, unit: str = "contacts") -> float:
    rate = count / seconds
    print(f"  {label:<58s} {seconds * 1e3:9.1f} ms  {rate / 1e6:7.2f} M {unit}/s")
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1_000_000, help="contacts per batch")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    n, repeat = args.n, args.repeat
    data = random_contacts(n)
    print(f"graspopt {graspopt.__version__}: {n} contacts, best of {repeat}")

    print("batched G and H (graspopt.batch_eval.evaluate_contacts):")
    rates = {}
    for workers in (1, 2):
        t = best_time(lambda w=workers: evaluate_contacts(**data, eigenvalues=None, workers=w), repeat)
        rates[workers] = report(f"G, H, s'22; {workers} thread(s)", n, t)
    for method in ("auto", "closed_form", "eigvalsh"):
        t = best_time(lambda m=method: evaluate_contacts(**data, eigenvalues=m, workers=2), repeat)
        report(f"G, H + eigenvalues of D H_k D ({method}); 2 threads", n, t)

    print("batched grasps (evaluate_grasps, 3 fingers + load, min eigenvalue of D H D):")
    m = n // 3
    grasp = {k: v[: 3 * m].reshape((m, 3) + v.shape[1:]) for k, v in data.items()}
    for workers in (1, 2):
        t = best_time(lambda w=workers: evaluate_grasps(**grasp, load_force=(0.0, -1.962), workers=w), repeat)
        report(f"{m} grasps; {workers} thread(s) [grasps/s]", m, t, "grasps")
        report(f"  = contact evaluations; {workers} thread(s)", 3 * m, t)

    print("for comparison:")
    cols = [data["position"][:, 0], data["position"][:, 1], data["angle"], data["object_curvature"],
            data["finger_curvature"], data["stiffness"][:, 0], data["stiffness"][:, 1], data["stiffness_angle"],
            data["force"][:, 0], data["force"][:, 1]]
    t = best_time(lambda: contact_terms(*cols, sliding=False), repeat)
    report("contact_terms on whole arrays (unchunked, rolling only)", n, t)
    sym = ca.SX.sym("q", 10)
    G, H = to_casadi(*contact_terms(*(sym[i] for i in range(10)), sliding=False))
    fn = ca.Function("GH", [sym], [ca.vertcat(G, ca.reshape(H, 9, 1))])
    k = min(n, 200_000)
    mapped = fn.map(k, "serial")
    Q = np.array([c[:k] for c in cols])
    t = best_time(lambda: mapped(Q), repeat)
    report(f"CasADi Function.map serial ({k} contacts, rolling only)", k, t)
    loop_n = min(n, 20_000)
    contacts = [graspopt.Contact(position=data["position"][i], angle=data["angle"][i],
                                 object_curvature=data["object_curvature"][i],
                                 finger_curvature=data["finger_curvature"][i], stiffness=data["stiffness"][i],
                                 force=data["force"][i], stiffness_angle=data["stiffness_angle"][i],
                                 mode="sliding" if data["sliding"][i] else "rolling") for i in range(loop_n)]
    t = best_time(lambda: [graspopt.contact_gradient_hessian(c) for c in contacts], 1)
    report(f"Python loop over contact_gradient_hessian ({loop_n})", loop_n, t)

    best = max(rates.values())
    verdict = "meets" if best >= TARGET else "MISSES"
    print(f"best batched G/H rate: {best / 1e6:.2f} M contacts/s -> {verdict} the target of "
          f"{TARGET / 1e6:.0f} M contacts/s")


if __name__ == "__main__":
    main()
