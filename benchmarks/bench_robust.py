"""Robust design (graspopt.robust): solve time against the number of scenarios.

Prints, for the catalog problem ``problems/robust_top_heavy.toml`` and for the flagship under the issue's example
tolerances:

* the whole robust solve (``graspopt.solve`` with ``[robust]``; first call, then the best of ``--repeat`` calls,
  which reuse the scenario NLPs built by the first): wall time, its parts (nominal
  solve, NLP builds, IPOPT solves of the scenario NLPs, worst-case searches, verification), rounds and scenarios,
  the guaranteed worst case and the ordinary optimum's worst case;
* one scenario NLP at fixed scenario counts (1, 4, 16, 64 random vertices of the box): build time and IPOPT time
  from the nominal optimum.

Run: python benchmarks/bench_robust.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import graspopt
from graspopt import optimize as opt_module
from graspopt import robust
from graspopt.tolerances import RobustSpec, tolerance_box

ROOT = Path(__file__).resolve().parent.parent


def problems():
    top = graspopt.load_problem(ROOT / "problems" / "robust_top_heavy.toml")
    flagship = graspopt.load_problem(ROOT / "problems" / "flagship.toml")
    flagship = replace(flagship, solver=replace(flagship.solver, multistart=8), robust=RobustSpec(tolerances={
        "stiffness_x": "10%", "stiffness_y": "10%", "force_x": 0.2, "finger_curvature": "20%",
        "location_object": 0.001}))
    return {"robust_top_heavy": top, "flagship + issue tolerances": flagship}


def whole_solve(name, problem, repeat):
    best, times = None, []
    for _ in range(repeat):
        start = time.perf_counter()
        result = graspopt.solve(problem)
        elapsed = time.perf_counter() - start
        times.append(elapsed)
        if best is None or elapsed < best[0]:
            best = (elapsed, result)
    elapsed, result = best
    r = result.robust
    parts = ", ".join(f"{k} {v:.3f}" for k, v in r.timings.items())
    print(f"{name}: {len(tolerance_box(problem.robust, [f.mode for f in problem.fingers]))} toleranced parameters")
    print(f"  robust solve: first call {times[0]:.2f} s, then {elapsed:.2f} s (best of {repeat}, NLPs reused):"
          f" {r.rounds} rounds, {r.n_scenarios} "
          f"scenarios; parts (s): {parts}")
    print(f"  worst case {r.worst_case_min_eigenvalue:.1f} N/m (nominal {r.nominal_min_eigenvalue:.1f}); ordinary "
          f"optimum {r.nominal_design['min_eigenvalue']:.1f} N/m, worst case "
          f"{r.nominal_design['worst_case_min_eigenvalue']:.1f} N/m; verified by {r.verification.n_samples} samples"
          f" + {r.verification.n_vertices} vertices + {r.verification.n_refined} local searches")


def fixed_scenarios(name, problem, counts, repeat):
    nominal_problem = replace(problem, robust=None)
    nominal = graspopt.solve(nominal_problem)
    opt = opt_module._CACHE.get(nominal_problem)
    sc = opt_module._scales(nominal_problem)
    p = opt._parameters(nominal_problem, sc)
    lo_n, hi_n, _ = opt._design_bounds(nominal_problem, sc)
    box = tolerance_box(problem.robust, [f.mode for f in problem.fingers])
    rng = np.random.default_rng(0)
    print(f"{name}: one scenario NLP from the nominal optimum")
    for n in counts:
        U = rng.choice((-1.0, 1.0), size=(n, len(box)))
        builds, solves, value = [], [], np.nan
        for _ in range(repeat):
            nlp = robust._ScenarioNLP(opt, nominal_problem, box, n)
            builds.append(nlp.build_time)
            lo, hi, lbg, ubg, _ = nlp.bounds(nominal_problem, opt, sc)
            p_full = nlp.parameters(p, U)
            x0 = nlp.start(opt, robust._x_from_result(opt, nominal_problem, nominal, lo_n, hi_n, p), p_full, lo)
            start = time.perf_counter()
            sol = nlp.solver(x0=x0, p=p_full, lbx=lo, ubx=hi, lbg=lbg, ubg=ubg)
            solves.append(time.perf_counter() - start)
            value = float(np.asarray(sol["x"]).ravel()[opt._x_index["t"]] * sc.s_ref)
        stats = nlp.solver.stats()
        print(f"  {n:4d} scenarios: build {min(builds) * 1e3:7.1f} ms, IPOPT {min(solves) * 1e3:7.1f} ms "
              f"({stats.get('iter_count')} iterations, {stats.get('return_status')}), epigraph {value:.1f} N/m")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    for name, problem in problems().items():
        whole_solve(name, problem, args.repeat)
        fixed_scenarios(name, problem, (1, 4, 16, 64), args.repeat)
        print()


if __name__ == "__main__":
    main()
