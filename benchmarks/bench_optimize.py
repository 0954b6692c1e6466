"""Benchmark of the grasp optimizer on the flagship problem (graspopt.examples.flagship_problem).

Prints: NLP build time, median IPOPT solve time and iterations over N starts, fraction of starts reaching the
best value, and the same problem solved by scipy's SLSQP with finite-difference gradients on the same model,
from the same starts, with the time ratio.

SLSQP alternative ("the obvious approach"): maximize lambda_min(D H D) computed by numpy ``eigvalsh`` of the
closed-form H (graspopt.mechanics.contact_terms on floats, sliding H^fs of (22) corrected), subject to the
same constraints, generated from the same declared table (graspopt.constraints.CONSTRAINTS: equilibrium,
friction cones, sliding margin, budgets, ...; those that bound one variable are the variables' bounds, as in
the NLP), with the same variable scaling (s / s_ref, f / f_ref) and SLSQP's default finite-difference gradients.

The IPOPT solve time per start is the wall time of the IPOPT call alone (``multistart.solve_times``); the
"total per start" adds start generation, result assembly and the independent checks (``timings["total"]``).
``--robust N`` also counts the starts reaching the best over seeds 0, 1, 2 with N starts each.

Run: python benchmarks/bench_optimize.py [--starts 20] [--seed 0] [--repeat 3] [--robust 100]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
import warnings

import numpy as np
from scipy.optimize import minimize

from graspopt import constraints as cons
from graspopt.conventions import scaling_diagonal
from graspopt.examples import flagship_problem
from graspopt.mechanics import ContactParameters, contact_terms, load_gradient_hessian
from graspopt.model import Contact
from graspopt.optimize import FEASIBILITY_RTOL, GraspOptimizer, _scales, constraint_rows


class SlsqpModel:
    """The flagship model in numpy for SLSQP: design z = scaled (location, s, f) in the NLP's order."""

    def __init__(self, problem, opt: GraspOptimizer):
        self.problem, self.opt = problem, opt
        self.sc = _scales(problem)
        self.slots = [(i, kind, k, comp) for i, (kind, k, comp) in enumerate(opt._x_kind)
                      if kind in ("location", "stiffness", "force", "angle")]
        lo, hi, _ = opt._design_bounds(problem, self.sc)
        self.bounds = [(lo[i], hi[i]) for i, *_ in self.slots]
        self.D = np.array(scaling_diagonal(self.sc.L_c))
        self.refs = {"force": self.sc.f_ref, "stiffness": self.sc.s_ref, "length": self.sc.L_c}
        self.G_e, self.H_e = load_gradient_hessian(problem.load)
        self._cache = {}

    def values(self, z):
        """Per finger (ContactParameters, location t)."""
        out = []
        problem, sc = self.problem, self.sc
        design = {(kind, k, comp): v for (_, kind, k, comp), v in zip(self.slots, z, strict=True)}
        for k, f in enumerate(problem.fingers):
            t = design.get(("location", k, 0), f.location.value[0])
            position, theta, kappa_o = problem.shape.contact_frame(float(t))
            sx = design.get(("stiffness", k, 0), f.stiffness.value[0] / sc.s_ref) * sc.s_ref
            sy = design.get(("stiffness", k, 1), f.stiffness.value[1] / sc.s_ref) * sc.s_ref
            fx = design.get(("force", k, 0), f.force.value[0] / sc.f_ref) * sc.f_ref
            fy = 0.0 if f.mode == "sliding" else design.get(("force", k, 1), f.force.value[1] / sc.f_ref) * sc.f_ref
            out.append((ContactParameters(float(position[0]), float(position[1]), float(theta), float(kappa_o),
                                          f.tip_curvature, sx, sy, f.stiffness_angle.value[0], fx, fy), t))
        return out

    def GH(self, z):
        key = np.asarray(z, dtype=float).tobytes()
        value = self._cache.get(key)
        if value is None:  # one evaluation per point, shared by objective and constraints
            if len(self._cache) > 256:
                self._cache.clear()
            value = self._cache[key] = self._GH_eval(z)
        return value

    def _GH_eval(self, z):
        G, H = self.G_e.copy(), self.H_e.copy()
        for (v, _), f in zip(self.values(z), self.problem.fingers, strict=True):
            Gk, Hk = contact_terms(*v, sliding=f.mode == "sliding")
            G += np.array(Gk)
            H += np.array(Hk)
        return G, H

    def objective(self, z):
        _, H = self.GH(z)
        M = self.D[:, None] * H * self.D[None, :] / self.sc.s_ref
        if not np.all(np.isfinite(M)):
            return 1e6
        return -float(np.linalg.eigvalsh(0.5 * (M + M.T))[0])

    def _rows(self, z, equality: bool):
        """Every declared constraint present in the problem, as SLSQP rows (``== 0`` or ``>= 0``), scaled."""
        c = self.problem.constraints
        G, _ = self.GH(z)
        values = self.values(z)
        rows = []
        for spec in cons.CONSTRAINTS:
            if not spec.present(c) or spec.variable_bound is not None:
                continue  # bounds of one variable are in self.bounds
            ref = self.refs[spec.reference] ** (2 if spec.squared else 1)
            lo, hi = spec.bounds(c, self.refs[spec.reference])
            if spec.scope == cons.GRASP:
                pieces = spec.pieces(G, self.sc.L_c, 1.0)
            elif spec.scope == cons.FINGER:
                pieces = [p for (v, _), f in zip(values, self.problem.fingers, strict=True) if cons.applies(spec, f)
                          for p in spec.pieces(v, f)]
            elif spec.scope == cons.TOTAL:
                terms = [spec.pieces(v, f) for (v, _), f in zip(values, self.problem.fingers, strict=True)
                         if cons.applies(spec, f)]
                pieces = [sum(t[i] for t in terms) for i in range(len(spec.labels))]
            else:
                positions = [(v.px, v.py) for v, _ in values]
                pieces = [p for i in range(len(positions)) for j in range(i + 1, len(positions))
                          for p in spec.pieces(positions[i], positions[j])]
            for p in pieces:
                if lo == hi:
                    if equality:
                        rows.append((p - lo) / ref)
                elif not equality:
                    if math.isfinite(lo):
                        rows.append((p - lo) / ref)
                    if math.isfinite(hi):
                        rows.append((hi - p) / ref)
        return np.array(rows, dtype=float)

    def equality(self, z):
        return self._rows(z, equality=True)

    def inequality(self, z):
        return self._rows(z, equality=False)

    def contacts(self, z):
        return [Contact(position=(v.px, v.py), angle=v.angle, object_curvature=v.object_curvature,
                        finger_curvature=v.finger_curvature, stiffness=(v.stiffness_x, v.stiffness_y),
                        stiffness_angle=v.stiffness_angle, force=(v.force_x, v.force_y), mode=f.mode,
                        friction=f.friction)
                for (v, _), f in zip(self.values(z), self.problem.fingers, strict=True)]

    def solve(self, z0):
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = minimize(self.objective, z0, method="SLSQP", bounds=self.bounds,
                           constraints=[{"type": "eq", "fun": self.equality}, {"type": "ineq", "fun": self.inequality}],
                           options={"maxiter": 500, "ftol": 1e-10})
        elapsed = time.perf_counter() - start
        z = np.clip(res.x, [b[0] for b in self.bounds], [b[1] for b in self.bounds])
        try:
            contacts = self.contacts(z)
            locations = [t for _, t in self.values(z)]
            rows = constraint_rows(self.problem, contacts, locations)
            feasible = all(r.relative_violation <= FEASIBILITY_RTOL for r in rows)
        except ValueError:
            feasible = False
        return -self.objective(z) * self.sc.s_ref, feasible, elapsed, int(res.nit), bool(res.success)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3, help="repeat the IPOPT multi-start to time it")
    parser.add_argument("--robust", type=int, default=0, help="starts per seed (seeds 0, 1, 2) to count")
    args = parser.parse_args()
    problem = flagship_problem(multistart=args.starts, seed=args.seed)

    builds = []
    for _ in range(5):
        opt = GraspOptimizer(problem)
        builds.append(opt.build_time)
    print(f"flagship problem: {problem.description}")
    print(f"NLP: {len(opt.x_names)} variables, {len(opt.g_names)} constraints, {len(opt.p_names)} parameters")
    print(f"build time (GraspOptimizer(problem), SX + nlpsol): median {1e3 * statistics.median(builds):.1f} ms "
          f"(min {1e3 * min(builds):.1f}, max {1e3 * max(builds):.1f}) over {len(builds)} builds")

    times, results, rep_medians = [], [], []
    for _ in range(args.repeat):
        res = opt.solve(problem, multistart=args.starts, seed=args.seed)
        times.extend(res.multistart.solve_times)
        rep_medians.append(statistics.median(res.multistart.solve_times))
        results.append(res)
    res = results[-1]
    ms = res.multistart
    print(f"IPOPT: status {res.status}, best min eigenvalue {res.min_eigenvalue:.6f} N/m, "
          f"equilibrium residual {res.equilibrium_residual:.2e} N")
    print(f"  per start: median solve {1e3 * statistics.median(times):.2f} ms over {len(times)} solves "
          f"(p10 {1e3 * np.percentile(times, 10):.2f}, p90 {1e3 * np.percentile(times, 90):.2f}; medians of the "
          f"{args.repeat} repeats {', '.join(f'{1e3 * t:.2f}' for t in rep_medians)}), "
          f"median iterations {statistics.median(ms.iterations):.0f} (mean {statistics.mean(ms.iterations):.1f})")
    print(f"  starts reaching the best (rel. 1e-6): {ms.n_reached_best}/{ms.n_starts} "
          f"= {100 * ms.fraction_reached_best:.0f} %; statuses {dict(_count(ms.statuses))}")
    totals = [r.timings["total"] / r.multistart.n_starts for r in results]
    overhead = [(r.timings["total"] - r.timings["solve"] - r.timings["build_orders"]) / r.multistart.n_starts
                for r in results]
    print(f"  total per start incl. start generation, result assembly and checks: median "
          f"{1e3 * statistics.median(totals):.2f} ms (outside IPOPT {1e3 * statistics.median(overhead):.2f} ms); "
          f"solvers built for new pivot orders: {1e3 * sum(r.timings['build_orders'] for r in results):.1f} ms "
          f"in total ({len(opt._solvers)} orders)")
    if args.robust:
        reached = [opt.solve(problem, multistart=args.robust, seed=s).multistart for s in range(3)]
        print(f"  robustness: {' + '.join(f'{m.n_reached_best}/{m.n_starts}' for m in reached)} starts reach the best "
              f"(seeds 0, 1, 2)")

    model = SlsqpModel(problem, opt)
    sc = _scales(problem)
    lo, hi, _ = opt._design_bounds(problem, sc)
    starts = opt._start_designs(problem, lo, hi, args.starts, args.seed, None)
    idx = [i for i, *_ in model.slots]
    out = [model.solve(z[idx]) for z in starts]
    values = [v for v, feasible, *_ in out if feasible]
    best = max([res.min_eigenvalue] + values)
    slsqp_times = [t for _, _, t, _, _ in out]
    reached = sum(1 for v, feasible, *_ in out if feasible and abs(v - best) <= 1e-6 * abs(best))
    reached4 = sum(1 for v, feasible, *_ in out if feasible and abs(v - best) <= 1e-4 * abs(best))
    print(f"SLSQP (scipy, finite differences, lambda_min by eigvalsh): best feasible "
          f"{max(values) if values else math.nan:.6f} N/m; {len(values)}/{len(out)} end feasible")
    print(f"  per start: median solve {1e3 * statistics.median(slsqp_times):.2f} ms, median iterations "
          f"{statistics.median([o[3] for o in out]):.0f}; reaching the best within 1e-6: {reached}/{len(out)}, "
          f"within 1e-4: {reached4}/{len(out)}")
    ratio = statistics.median(slsqp_times) / statistics.median(times)
    print(f"speed ratio SLSQP / IPOPT (median per start): {ratio:.1f}x")
    print(f"overall best: IPOPT {res.min_eigenvalue:.6f} vs SLSQP {max(values) if values else math.nan:.6f} N/m")
    print("targets: build <= 20 ms, median solve <= 5 ms, >= 95 % of starts at the best, >= 10x faster than SLSQP")


def _count(items):
    counts = {}
    for item in items:
        counts[str(item)] = counts.get(str(item), 0) + 1
    return counts.items()


if __name__ == "__main__":
    main()
