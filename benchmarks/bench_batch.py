"""Batch throughput: cases per second of a 500-case sweep of the flagship problem.

The flagship problem (problems/flagship.toml: 3 fingers on an ellipse, one frictionless, free locations, stiffnesses
and forces, gravity load, stiffness budget) swept over ``constraints.stiffness_budget`` (25 values, 1500-4000 N/m)
x ``load.force[1]`` (20 values, -0.5 to -5 N) = 500 cases, ``multistart`` starts per case (default 1).

Measured, each the best of ``--repeat`` runs (the machine may be shared):

* bare: the same cases solved in this process, one after the other (problem built from the file dict + the cached
  optimizer's solve): the floor every runner is compared with;
* bare ``multiprocessing.Pool(2)``: ``graspopt.solve`` of each case's problem in a plain pool (``Pool.map``, its
  default chunks; pool start-up included), returning only the status: the target of the study runner (issue 16:
  ``run_study`` on 2 workers >= 95 % of it);
* worker code in-process: ``graspopt.study_worker.run_chunk`` here (adds the row: stable flag, design values,
  the result's JSON);
* ``run_study`` on the local process pool with 1 and 2 workers (SQLite store, lock, chunks, IPC; pool start-up
  included; no figures);
* ``run_study`` on a Dask LocalCluster of 2 single-threaded worker processes, started before the clock (the
  scheduling overhead), with Dask's default settings and with those graspopt uses for its own LocalCluster
  (``DaskBackend.LOCAL_CLUSTER_CONFIG``), and the cluster started by the run (``dask_local=2``).

Usage: ``python benchmarks/bench_batch.py [--cases-budget 25 --cases-load 20] [--multistart 1] [--repeat 2]``.
"""

from __future__ import annotations

import argparse
import multiprocessing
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
        statuses[str(result.status)] = statuses.get(str(result.status), 0) + 1
    return time.perf_counter() - t0, statuses


_POOL_PLAN = None


def _pool_init(plan) -> None:
    global _POOL_PLAN
    _POOL_PLAN = plan


def _pool_solve(index: int) -> str:
    import graspopt

    plan = _POOL_PLAN
    return str(graspopt.solve(plan.problem_for(plan.cases[index]), multistart=plan.study.multistart).status)


def bare_pool(plan, processes: int = 2) -> tuple[float, dict]:
    """``multiprocessing.Pool(processes)`` (the platform's default start method) over ``graspopt.solve``."""
    t0 = time.perf_counter()
    with multiprocessing.Pool(processes, initializer=_pool_init, initargs=(plan,)) as pool:
        statuses_list = pool.map(_pool_solve, range(len(plan.cases)))
    wall = time.perf_counter() - t0
    statuses: dict = {}
    for status in statuses_list:
        statuses[status] = statuses.get(status, 0) + 1
    return wall, statuses


def worker_code(plan) -> float:
    from graspopt import study_worker

    study_worker._OPTIMIZERS.clear()
    context = {"problem": plan.problem, "source": plan.source, "default_name": plan.base.name,
               "multistart": plan.study.multistart}
    t0 = time.perf_counter()
    study_worker.run_chunk(context, [c.to_dict() for c in plan.cases])
    return time.perf_counter() - t0


def batch_run(plan, **kwargs) -> tuple[float, float, str]:
    """(wall of run_study, first case start -> last case end, backend)."""
    from graspopt.batch import DATABASE_NAME, run_study

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = run_study(plan, out=tmp, quiet=True, **kwargs)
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
          f"({100 * (t_worker / t_bare - 1):+.1f} % for the row and the result's JSON)")
    batch_run(plan, workers=2)  # starts the fork server (it imports graspopt once per process)
    walls, runs = {}, {1: [], 2: []}
    pools = []
    for _ in range(args.repeat):  # interleaved: the machine's load changes during the run
        pools.append(bare_pool(plan))
        runs[2].append(batch_run(plan, workers=2))
        runs[1].append(batch_run(plan, workers=1))
    t_pool, pool_statuses = min(pools, key=lambda r: r[0])
    print(f"  bare multiprocessing.Pool(2)    {t_pool:7.2f} s  {n / t_pool:7.1f} cases/s   (every run: "
          f"{', '.join(f'{n / r[0]:.0f}' for r in pools)} cases/s; statuses {pool_statuses})")
    for workers in (1, 2):
        wall, span, backend = min(runs[workers])
        walls[workers] = wall
        every = ", ".join(f"{n / r[0]:.0f}" for r in runs[workers])
        print(f"  run_study, local pool, {workers} worker{'s' if workers > 1 else ' '} {wall:7.2f} s  "
              f"{n / wall:7.1f} cases/s   (every run: {every} cases/s; first start to last end: {n / span:.1f} "
              f"cases/s; {backend})")
    print(f"  overhead of store + scheduling, 1 worker vs bare: {100 * (walls[1] / t_bare - 1):+.1f} %; "
          f"speed-up 2 workers vs 1: {walls[1] / walls[2]:.2f}x, vs bare: {t_bare / walls[2]:.2f}x")
    ratios = [p[0] / r[0] for p, r in zip(pools, runs[2], strict=True)]
    print(f"  run_study (2 workers) vs bare Pool(2): {100 * t_pool / walls[2]:.1f} % of its throughput, best vs best "
          f"(pairwise: {', '.join(f'{100 * x:.0f}' for x in ratios)} %; target >= 95 %)")
    if args.no_dask:
        return
    try:
        from distributed import LocalCluster
    except ImportError:
        print("  Dask: not installed (pip install 'graspopt[dask]')")
        return
    import dask

    from graspopt.study_backends import DaskBackend

    settings = (("Dask, default settings", {}), ("Dask, graspopt settings", DaskBackend.LOCAL_CLUSTER_CONFIG))
    for label, config in settings:
        saved = dict(os.environ)
        with dask.config.set(config), LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                                    host="127.0.0.1", dashboard_address=":0") as cluster:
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
