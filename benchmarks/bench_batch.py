"""Batch throughput: cases per second of a 500-case sweep of the flagship problem.

The flagship problem (problems/flagship.toml: 3 fingers on an ellipse, one frictionless, free locations, stiffnesses
and forces, gravity load, stiffness budget) swept over ``constraints.stiffness_budget`` (25 values, 1500-4000 N/m)
x ``load.force[1]`` (20 values, -0.5 to -5 N) = 500 cases, ``multistart`` starts per case (default 1).

``--method sqp`` (or ipopt) runs a copy of the problem with that ``[solver] method``: the fast method is a stand-in
for a cheaper solve, which shows what the study layer costs more clearly. Measured (the machine may be shared: the
variants alternate run by run, ``--repeat`` times, and the medians are printed):

* per case in this process (``--steps`` cases, medians): each step a study adds to (or shares with) a bare solve:
  the case's problem (and, for comparison, the same by the full problem-file reader), the solve, the quality
  columns, ``to_dict`` + JSON, pickling, the store write (alone, and 25 rows a transaction as a run writes them),
  progress;
* bare loop vs worker code: the same cases solved in this process (case problem + the cached optimizer's solve)
  against ``graspopt.study_worker.run_chunk`` (adds the row: quality, design values, the result's JSON);
* bare ``multiprocessing.Pool(2)``: ``graspopt.solve`` of each case's problem in a plain pool (``Pool.map``, its
  default chunks; pool start-up included), returning only the status: the target of the study runner (issue 16:
  ``run_study`` on 2 workers >= 95 % of it);
* the same pool over ``GraspOptimizer.solve_many`` of chunks of 32 cases (each phase of a solve for every case of
  the chunk in turn, as a study's chunk runs them): the yardstick of the study layer's own cost;
* ``run_study`` on the local process pool with 1 and 2 workers (SQLite store, lock, chunks, IPC; pool start-up
  included; no figures);
* for the pools, the CPU time of all the run's processes per case (this process, and its workers: the bare pool's
  reaped children, ``run_study``'s workers reporting their own CPU time through a wrapper of ``run_chunk``), which
  another engineer's load disturbs less than the wall clock;
* ``run_study`` on a Dask LocalCluster of 2 single-threaded worker processes, started before the clock (the
  scheduling overhead), with Dask's default settings and with those graspopt uses for its own LocalCluster
  (``DaskBackend.LOCAL_CLUSTER_CONFIG``), and the cluster started by the run (``dask_local=2``); best of
  ``--repeat``.

Usage: ``python benchmarks/bench_batch.py [--cases-budget 25 --cases-load 20] [--multistart 1] [--method sqp]
[--repeat 3] [--steps 200] [--no-dask]``.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import resource
import sqlite3
import statistics
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def flagship_raw(method: str | None = None) -> dict:
    """The flagship problem file as a dict; ``method`` sets its ``[solver] method`` (a copy)."""
    path = ROOT / "problems" / "flagship.toml"
    if path.is_file():
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    else:
        from graspopt.examples import flagship_problem
        from graspopt.problem_file import problem_to_file_dict

        raw = problem_to_file_dict(flagship_problem())
    if method is not None:
        raw["solver"] = {**raw.get("solver", {}), "method": method}
    return raw


def make_plan(n_budget: int, n_load: int, multistart: int, method: str | None = None):
    from graspopt.study import plan_study

    study = {"name": "bench-flagship", "multistart": multistart, "modes": ["as_given"],
             "parameters": [{"path": "constraints.stiffness_budget", "linspace": [1500.0, 4000.0, n_budget]},
                            {"path": "load.force[1]", "linspace": [-0.5, -5.0, n_load]}]}
    return plan_study(flagship_raw(method), study=study, source="problems/flagship.toml", default_name="flagship")


def _cpu(who: int = resource.RUSAGE_SELF) -> float:
    """CPU time (user + system, s) of this process (or of its reaped children)."""
    usage = resource.getrusage(who)
    return usage.ru_utime + usage.ru_stime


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


def bare_pool(plan, processes: int = 2) -> tuple[float, dict, float]:
    """``multiprocessing.Pool(processes)`` (the platform's default start method) over ``graspopt.solve``:
    (wall, statuses, CPU time of this process and its workers)."""
    c0, k0, t0 = _cpu(), _cpu(resource.RUSAGE_CHILDREN), time.perf_counter()
    with multiprocessing.Pool(processes, initializer=_pool_init, initargs=(plan,)) as pool:
        statuses_list = pool.map(_pool_solve, range(len(plan.cases)))
        pool.close()
        pool.join()  # the workers reaped: their CPU time is in RUSAGE_CHILDREN
    wall, cpu = time.perf_counter() - t0, _cpu() - c0 + _cpu(resource.RUSAGE_CHILDREN) - k0
    statuses: dict = {}
    for status in statuses_list:
        statuses[status] = statuses.get(status, 0) + 1
    return wall, statuses, cpu


def _pool_solve_many(indices: list[int]) -> list[str]:
    from graspopt.optimize import optimizer_for

    plan = _POOL_PLAN
    problems = [plan.problem_for(plan.cases[i]) for i in indices]
    opt = optimizer_for(problems[0])
    return [str(r.status) for r in opt.solve_many(problems, multistart=plan.study.multistart)]


def bare_pool_many(plan, processes: int = 2, chunk: int = 32) -> tuple[float, dict, float]:
    """:func:`bare_pool` over ``GraspOptimizer.solve_many`` of chunks of ``chunk`` cases (each phase for every case
    of a chunk in turn, as a study's chunk runs them): the yardstick of the study layer's own cost."""
    c0, k0, t0 = _cpu(), _cpu(resource.RUSAGE_CHILDREN), time.perf_counter()
    chunks = [list(range(i, min(i + chunk, len(plan.cases)))) for i in range(0, len(plan.cases), chunk)]
    with multiprocessing.Pool(processes, initializer=_pool_init, initargs=(plan,)) as pool:
        statuses_list = [s for part in pool.map(_pool_solve_many, chunks, chunksize=1) for s in part]
        pool.close()
        pool.join()
    wall, cpu = time.perf_counter() - t0, _cpu() - c0 + _cpu(resource.RUSAGE_CHILDREN) - k0
    statuses: dict = {}
    for status in statuses_list:
        statuses[status] = statuses.get(status, 0) + 1
    return wall, statuses, cpu


def _context(plan) -> dict:
    return {"problem": plan.problem, "source": plan.source, "default_name": plan.base.name,
            "multistart": plan.study.multistart}


def worker_code(plan) -> float:
    from graspopt import study_worker

    study_worker._OPTIMIZERS.clear()
    t0 = time.perf_counter()
    study_worker.run_chunk(_context(plan), [c.to_dict() for c in plan.cases])
    return time.perf_counter() - t0


def study_layer_steps(plan, n: int) -> dict[str, float]:
    """Median ms a case of each step a study adds to (or shares with) a bare solve, in this process, over the first
    ``n`` cases: the case's problem, the solve, and the parts of a stored row (worker and coordinator side)."""
    import json
    import pickle

    from graspopt import study_worker
    from graspopt.optimize import GraspOptimizer, structure_key
    from graspopt.study import case_problem
    from graspopt.study_progress import Progress
    from graspopt.study_store import ResultStore

    cases = plan.cases[:n]
    context = _context(plan)
    opt = GraspOptimizer(plan.problem_for(cases[0]))
    times: dict[str, list[float]] = {}

    def timed(name, fn):
        t0 = time.perf_counter()
        out = fn()
        times.setdefault(name, []).append(time.perf_counter() - t0)
        return out

    study_worker.run_chunk(context, [cases[0].to_dict()])  # the worker cache built
    with tempfile.TemporaryDirectory() as tmp, ResultStore(Path(tmp) / "s.sqlite") as store:
        progress = Progress("bench", len(cases), quiet=True, stream=None)
        rows: list[dict] = []
        for case in cases:
            problem = timed("the case's problem (plan.problem_for)", lambda c=case: plan.problem_for(c))
            timed("  the same by the full reader (no CaseReader)", lambda c=case: case_problem(
                plan.problem, c, source=plan.source, default_name=plan.base.name, base_scanned=True))
            timed("optimizer cache lookup (structure_key)", lambda p=problem: structure_key(p))
            result = timed("the solve", lambda p=problem: opt.solve(p, multistart=plan.study.multistart))
            timed("SolveResult.stable", lambda r=result: r.stable)
            timed("quality columns (quality_values)", lambda r=result: study_worker.quality_values(r))
            timed("design values by key path", lambda r=result: study_worker.design_values(r))
            timed("SolveResult.to_dict() + its JSON", lambda r=result: study_worker._json(r.to_dict()))
            row = timed("run_case (all of the above, worker side)", lambda c=case: study_worker.run_case(
                context, c.to_dict()))
            data = timed("pickle the row (worker -> coordinator)", lambda r=row: pickle.dumps(r))
            row = timed("unpickle the row", lambda d=data: pickle.loads(d))
            row.update(case_index=case.index, params=json.dumps(case.params), mode=case.mode, run_id=1)
            timed("store write (1 row, own transaction)", lambda r=row: store.write([r]))
            timed("progress update", lambda r=row: progress.update([r]))
            rows.append(row)
        for i in range(0, len(rows) - 24, 25):  # a chunk's rows in one transaction, as a run stores them
            batch = [dict(r, id=f"{r['id']}-{i}") for r in rows[i:i + 25]]
            t0 = time.perf_counter()
            store.write(batch)
            times.setdefault("store write (25 rows a transaction), a row", []).append(
                (time.perf_counter() - t0) / len(batch))
    return {name: 1e3 * statistics.median(values) for name, values in times.items()}


def inprocess(plan, repeat: int) -> tuple[list[float], list[float]]:
    """Seconds of a bare loop (case problem + cached optimizer solve) and of ``study_worker.run_chunk`` over the
    same cases, interleaved ``repeat`` times."""
    bares, workers = [], []
    for _ in range(repeat):
        bares.append(bare(plan)[0])
        workers.append(worker_code(plan))
    return bares, workers


_CPU_DIR = "GRASPOPT_BENCH_CPU_DIR"


def _cpu_chunk(context, cases):
    """``study_worker.run_chunk`` in a worker, then the worker's CPU time so far written to
    ``$GRASPOPT_BENCH_CPU_DIR/<pid>`` (the local pool's workers are children of the fork server, not of this
    process; a Dask worker started before the run has no such directory)."""
    from graspopt import study_worker

    rows = study_worker.run_chunk(context, cases)
    if os.environ.get(_CPU_DIR):
        (Path(os.environ[_CPU_DIR]) / str(os.getpid())).write_text(repr(time.process_time()))
    return rows


def batch_run(plan, **kwargs) -> tuple[float, float, str, float]:
    """(wall of run_study, first case start -> last case end, backend, CPU time of this process + the workers)."""
    from graspopt import study_worker
    from graspopt.batch import DATABASE_NAME, run_study

    cpu_dir = Path(os.environ[_CPU_DIR])  # set before the fork server started: its workers inherit it
    for old in cpu_dir.iterdir():
        old.unlink()
    with tempfile.TemporaryDirectory() as tmp:
        original = study_worker.run_chunk
        study_worker.run_chunk = _cpu_chunk  # looked up at each submit; the workers run the real one
        try:
            c0, t0 = _cpu(), time.perf_counter()
            summary = run_study(plan, out=tmp, quiet=True, **kwargs)
            wall, cpu = time.perf_counter() - t0, _cpu() - c0
        finally:
            study_worker.run_chunk = original
        cpu += sum(float(f.read_text()) for f in cpu_dir.iterdir())
        assert summary.stored == len(plan.cases) and summary.failed == 0, summary
        conn = sqlite3.connect(Path(tmp) / DATABASE_NAME)
        first, last = conn.execute("SELECT min(started_at), max(finished_at) FROM cases").fetchone()
        conn.close()
    return wall, last - first, summary.backend + f", chunks of {summary.chunk_size}", cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases-budget", type=int, default=25)
    parser.add_argument("--cases-load", type=int, default=20)
    parser.add_argument("--multistart", type=int, default=1)
    parser.add_argument("--method", choices=("auto", "ipopt", "sqp"), default=None,
                        help="[solver] method of the problem (a copy; default: the file's, i.e. 'auto')")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--steps", type=int, default=200, help="cases of the per-step breakdown (0: none)")
    parser.add_argument("--no-dask", action="store_true")
    args = parser.parse_args()

    plan = make_plan(args.cases_budget, args.cases_load, args.multistart, args.method)
    n = len(plan.cases)
    cpu_dir = tempfile.TemporaryDirectory()
    os.environ[_CPU_DIR] = cpu_dir.name  # before any worker process starts
    print(f"flagship sweep: {n} cases, multistart {args.multistart}, method {plan.base.solver.method!r}, "
          f"{os.cpu_count()} cores, load average at start {os.getloadavg()[0]:.2f}")

    if args.steps:
        print(f"  per case, in this process (median ms over {min(args.steps, n)} cases):")
        for name, ms in study_layer_steps(plan, args.steps).items():
            print(f"    {name:46s} {ms:7.3f}")
    bares, workers = inprocess(plan, args.repeat)
    t_bare, t_worker = statistics.median(bares), statistics.median(workers)
    print(f"  bare loop, one process (problem + solve)  {1e3 * t_bare / n:6.3f} ms a case  {n / t_bare:6.1f} "
          f"cases/s (median of {args.repeat}, interleaved)")
    print(f"  study_worker.run_chunk, one process       {1e3 * t_worker / n:6.3f} ms a case  {n / t_worker:6.1f} "
          f"cases/s: the worker side of the study layer {1e3 * (t_worker - t_bare) / n:+.3f} ms a case "
          f"({100 * (t_worker / t_bare - 1):+.1f} %; pairwise "
          f"{', '.join(f'{100 * (w / b - 1):+.1f}' for b, w in zip(bares, workers, strict=True))} %)")

    batch_run(plan, workers=2)  # starts the fork server (it imports graspopt once per process)
    runs: dict[int, list] = {1: [], 2: []}
    pools, pools_many = [], []
    for _ in range(args.repeat):  # interleaved: the machine's load changes during the run
        pools.append(bare_pool(plan))
        pools_many.append(bare_pool_many(plan))
        runs[2].append(batch_run(plan, workers=2))
        runs[1].append(batch_run(plan, workers=1))
    t_pool = statistics.median(r[0] for r in pools)
    print(f"  bare multiprocessing.Pool(2)    {t_pool:6.2f} s  {n / t_pool:7.1f} cases/s   (median; every run: "
          f"{', '.join(f'{n / r[0]:.0f}' for r in pools)} cases/s; CPU of all its processes "
          f"{1e3 * statistics.median(r[2] for r in pools) / n:.3f} ms a case; statuses {pools[0][1]})")
    t_many = statistics.median(r[0] for r in pools_many)
    print(f"  bare Pool(2) over solve_many    {t_many:6.2f} s  {n / t_many:7.1f} cases/s   (chunks of 32; every run: "
          f"{', '.join(f'{n / r[0]:.0f}' for r in pools_many)} cases/s; CPU of all its processes "
          f"{1e3 * statistics.median(r[2] for r in pools_many) / n:.3f} ms a case)")
    walls = {}
    for workers_ in (1, 2):
        wall = walls[workers_] = statistics.median(r[0] for r in runs[workers_])
        span = statistics.median(r[1] for r in runs[workers_])
        cpu = statistics.median(r[3] for r in runs[workers_])
        every = ", ".join(f"{n / r[0]:.0f}" for r in runs[workers_])
        print(f"  run_study, local pool, {workers_} worker{'s' if workers_ > 1 else ' '} {wall:6.2f} s  "
              f"{n / wall:7.1f} cases/s   (median; every run: {every} cases/s; first start to last end: "
              f"{n / span:.1f} cases/s; CPU of all its processes {1e3 * cpu / n:.3f} ms a case; "
              f"{runs[workers_][0][2]})")
    print(f"  1 worker vs bare loop: {100 * (walls[1] / t_bare - 1):+.1f} %; speed-up 2 workers vs 1: "
          f"{walls[1] / walls[2]:.2f}x, vs bare loop: {t_bare / walls[2]:.2f}x")
    ratios = [p[0] / r[0] for p, r in zip(pools, runs[2], strict=True)]
    print(f"  run_study (2 workers) vs bare Pool(2): {100 * statistics.median(ratios):.1f} % of its throughput "
          f"(median of pairwise ratios: {', '.join(f'{100 * x:.0f}' for x in ratios)} %; target >= 95 %, reached "
          f"by {sum(x >= 0.95 for x in ratios)} of {len(ratios)} pairs)")
    many = [p[0] / r[0] for p, r in zip(pools_many, runs[2], strict=True)]
    print(f"  run_study (2 workers) vs bare Pool(2) over solve_many: {100 * statistics.median(many):.1f} % (pairwise: "
          f"{', '.join(f'{100 * x:.0f}' for x in many)} %; the study layer's own cost, the phases alike)")
    cpu_ratios = [p[2] / r[3] for p, r in zip(pools, runs[2], strict=True)]
    print(f"  CPU time a case, bare Pool(2) / run_study (2 workers): {100 * statistics.median(cpu_ratios):.1f} % "
          f"(pairwise: {', '.join(f'{100 * x:.0f}' for x in cpu_ratios)} %; less sensitive to the other load "
          "of a shared machine than the wall clock)")
    def best(fn, *a, **k):
        return min((fn(*a, **k) for _ in range(args.repeat)), key=lambda r: r[0])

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
            wall, span, _, _ = best(batch_run, plan, scheduler=cluster.scheduler_address)
        os.environ.clear()
        os.environ.update(saved)  # the nannies export OMP_NUM_THREADS & co. into this process
        print(f"  run_study, {label:24s}{wall:6.2f} s  {n / wall:7.1f} cases/s   (first start to last end: "
              f"{n / span:.1f} cases/s; overhead vs local pool (2 workers): {100 * (wall / walls[2] - 1):+.1f} %)")
    wall, span, _, _ = best(batch_run, plan, dask_local=2)
    print(f"  run_study, dask_local=2 (start-up incl.) {wall:5.2f} s  {n / wall:7.1f} cases/s   "
          f"({100 * (wall / walls[2] - 1):+.1f} % vs local pool)")
    print("  (Dask's default MALLOC_TRIM_THRESHOLD_=65536 in the workers' environment slows IPOPT: graspopt's own "
          "LocalCluster unsets it)")


if __name__ == "__main__":
    main()
