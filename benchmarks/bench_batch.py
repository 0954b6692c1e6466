"""Batch throughput: cases per second of a 500-case sweep of the flagship problem.

The flagship problem (problems/flagship.toml: 3 fingers on an ellipse, one frictionless, free locations, stiffnesses
and forces, gravity load, stiffness budget) swept over ``constraints.stiffness_budget`` (25 values, 1500-4000 N/m)
x ``load.force[1]`` (20 values, -0.5 to -5 N) = 500 cases, ``multistart`` starts per case (default 1).

Measured, each the best of ``--repeat`` runs (the machine may be shared):

* bare: the same cases solved in this process, one after the other (problem built from the file dict + the cached
  optimizer's solve): the floor every runner is compared with;
* worker code in-process: ``graspopt.batch.run_chunk`` here (adds the result's JSON serialization);
* ``run_study`` on the local process pool with 1 and 2 workers (SQLite store, lock, chunks, IPC; pool start-up
  included; no figures);
* ``run_study`` on a Dask LocalCluster of 2 single-threaded worker processes, started before the clock (the
  scheduling overhead), with Dask's default settings and with those graspopt uses for its own LocalCluster
  (``_DaskBackend.LOCAL_CLUSTER_CONFIG``), and the cluster started by the run (``dask_local=2``).

Usage: ``python benchmarks/bench_batch.py [--cases-budget 25 --cases-load 20] [--multistart 1] [--repeat 2]``.
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def flagship_raw() -> dict:
    path = ROOT / "problems" / "flagship.toml"
    if path.is_file():
        return tomllib.loads(path.read_text(encoding="utf-8"))
    from graspopt.examples import flagship_problem
    from graspopt.problem_file import problem_to_file_dict

    return problem_to_file_dict(flagship_problem())


def make_plan(n_budget: int, n_load: int, multistart: int):
    from graspopt.study import plan_study

    study = {"name": "bench-flagship", "multistart": multistart, "modes": ["as_given"],
             "parameters": [{"path": "constraints.stiffness_budget", "linspace": [1500.0, 4000.0, n_budget]},
                            {"path": "load.force[1]", "linspace": [-0.5, -5.0, n_load]}]}
    return plan_study(flagship_raw(), study=study, source="problems/flagship.toml", default_name="flagship")


def bare(plan) -> tuple[float, dict]:
    from graspopt.optimize import GraspOptimizer, structure_key

    cache: dict = {}
    statuses: dict = {}
    t0 = time.perf_counter()
    for case in plan.cases:
        problem = plan.problem_for(case)
        key = structure_key(problem)
        opt = cache.get(key) or cache.setdefault(key, GraspOptimizer(problem))
        result = opt.solve(problem, multistart=plan.study.multistart)
        statuses[result.status] = statuses.get(result.status, 0) + 1
    return time.perf_counter() - t0, statuses


def worker_code(plan) -> float:
    import graspopt.batch as batch

    batch._OPTIMIZERS.clear()
    context = {"problem": plan.problem, "source": plan.source, "default_name": plan.base.name,
               "multistart": plan.study.multistart, "hooks": {}}
    t0 = time.perf_counter()
    batch.run_chunk(context, [c.to_dict() for c in plan.cases])
    return time.perf_counter() - t0


def batch_run(plan, **kwargs) -> tuple[float, float, str]:
    """(wall of run_study, first case start -> last case end, backend)."""
    from graspopt.batch import DATABASE_NAME, run_study

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = run_study(plan, out=tmp, quiet=True, plots=False, **kwargs)
        wall = time.perf_counter() - t0
        assert summary.stored == len(plan.cases) and summary.failed == 0, summary
        conn = sqlite3.connect(Path(tmp) / DATABASE_NAME)
        first, last = conn.execute("SELECT min(started_at), max(finished_at) FROM cases").fetchone()
        conn.close()
    return wall, last - first, summary.backend + f", chunks of {summary.chunk_size}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases-budget", type=int, default=25)
    parser.add_argument("--cases-load", type=int, default=20)
    parser.add_argument("--multistart", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--no-dask", action="store_true")
    args = parser.parse_args()

    plan = make_plan(args.cases_budget, args.cases_load, args.multistart)
    n = len(plan.cases)
    print(f"flagship sweep: {n} cases, multistart {args.multistart}, {os.cpu_count()} cores, load average at start "
          f"{os.getloadavg()[0]:.2f}")

    def best(fn, *a, **k):
        runs = [fn(*a, **k) for _ in range(args.repeat)]
        return min(runs, key=lambda r: r[0] if isinstance(r, tuple) else r)

    t_bare, statuses = best(bare, plan)
    print(f"  bare solves, one process        {t_bare:7.2f} s  {n / t_bare:7.1f} cases/s   statuses {statuses}")
    t_worker = best(worker_code, plan)
    print(f"  worker code in-process          {t_worker:7.2f} s  {n / t_worker:7.1f} cases/s   "
          f"(+{100 * (t_worker / t_bare - 1):.1f} % for the result's JSON)")
    walls = {}
    for workers in (1, 2):
        runs = [batch_run(plan, workers=workers) for _ in range(args.repeat)]
        wall, span, backend = min(runs)
        walls[workers] = wall
        every = ", ".join(f"{n / r[0]:.0f}" for r in runs)
        print(f"  run_study, local pool, {workers} worker{'s' if workers > 1 else ' '} {wall:7.2f} s  "
              f"{n / wall:7.1f} cases/s   (every run: {every} cases/s; first start to last end: {n / span:.1f} "
              f"cases/s; {backend})")
    print("  (the first local-pool run of this process also starts the fork server, which imports graspopt once)")
    print(f"  overhead of store + scheduling, 1 worker vs bare: {100 * (walls[1] / t_bare - 1):+.1f} %; "
          f"speed-up 2 workers vs 1: {walls[1] / walls[2]:.2f}x, vs bare: {t_bare / walls[2]:.2f}x")
    if args.no_dask:
        return
    try:
        from distributed import LocalCluster
    except ImportError:
        print("  Dask: not installed (pip install 'graspopt[dask]')")
        return
    import dask

    from graspopt.batch import _DaskBackend

    settings = (("Dask, default settings", {}), ("Dask, graspopt settings", _DaskBackend.LOCAL_CLUSTER_CONFIG))
    for label, config in settings:
        saved = dict(os.environ)
        with dask.config.set(config), LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                                    host="127.0.0.1", dashboard_address=None) as cluster:
            wall, span, backend = best(batch_run, plan, scheduler=cluster.scheduler_address)
        os.environ.clear()
        os.environ.update(saved)  # the nannies export OMP_NUM_THREADS & co. into this process
        print(f"  run_study, {label:24s}{wall:6.2f} s  {n / wall:7.1f} cases/s   (first start to last end: "
              f"{n / span:.1f} cases/s; overhead vs local pool (2 workers): {100 * (wall / walls[2] - 1):+.1f} %)")
    wall, span, backend = best(batch_run, plan, dask_local=2)
    print(f"  run_study, dask_local=2 (start-up incl.) {wall:5.2f} s  {n / wall:7.1f} cases/s   "
          f"({100 * (wall / walls[2] - 1):+.1f} % vs local pool)")
    print("  (Dask's default MALLOC_TRIM_THRESHOLD_=65536 in the workers' environment slows IPOPT: graspopt's own "
          "LocalCluster unsets it)")


if __name__ == "__main__":
    main()
