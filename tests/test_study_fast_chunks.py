"""The local pool's run: the automatic chunks are sized by the cases' CPU time in the worker (a row's ``cpu_time``),
not by their wall time, which another load on the machine stretches; the fork server's preload leaves no thread in
a forked worker."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

from graspopt import study_backends, study_worker
from graspopt.study import plan_study
from graspopt.study_runner import run_study

ROOT = Path(__file__).resolve().parents[1]


def heavy_chunk(context, cases):
    """The real chunk, its rows claiming 1 s of CPU time a case (a module-level function: the workers import it)."""
    rows = study_worker.run_chunk(context, cases)
    for row in rows:
        row["cpu_time"] = 1.0
    return rows


def test_rows_carry_their_cpu_time():
    raw = tomllib.loads((ROOT / "problems" / "flagship.toml").read_text(encoding="utf-8"))
    plan = plan_study(raw, study={"multistart": 1, "parameters": [{"path": "constraints.stiffness_budget",
                                                                   "values": [2000.0, 3000.0]}]})
    context = {"problem": plan.problem, "default_name": plan.base.name, "multistart": 1}
    for row in study_worker.run_chunk(context, [c.to_dict() for c in plan.cases]):
        assert row["status"] == "optimal"
        assert 0.0 < row["cpu_time"] <= row["case_time"] + 0.01  # one thread: its CPU time within its wall time


def test_chunks_follow_the_cpu_time_of_the_cases(tmp_path, monkeypatch):
    """40 cases on 2 workers: the first chunks are ceil(40 / 16) = 3 cases; then 1 s of CPU time a case makes every
    chunk one case (ceil(0.15 s / 1 s)), where the cases' wall time (a few ms) would have kept 3 a chunk until the
    last 8 cases."""
    raw = tomllib.loads((ROOT / "problems" / "flagship.toml").read_text(encoding="utf-8"))
    plan = plan_study(raw, study={"multistart": 1, "parameters": [
        {"path": "constraints.stiffness_budget", "linspace": [1500.0, 4000.0, 40]}]})
    sizes: list[int] = []
    submit = study_backends.LocalBackend.submit

    def recording(self, context, cases):
        sizes.append(len(cases))
        return submit(self, context, cases)

    monkeypatch.setattr(study_backends.LocalBackend, "submit", recording)
    monkeypatch.setattr(study_worker, "run_chunk", heavy_chunk)
    summary = run_study(plan, out=tmp_path, workers=2, quiet=True)
    assert summary.stored == 40 and summary.failed == 0
    assert sum(sizes) == 40 and sizes[:4] == [3, 3, 3, 3]  # 2 chunks a worker in flight before any row is back
    assert set(sizes[4:]) == {1}


def test_the_fork_servers_preload_is_fork_safe():
    """graspopt.study_preload loads the ipopt plugin, whose OpenBLAS (CasADi's own) starts a thread pool in the fork
    server. A forked worker gets only the forking thread, so the pools must be shut down around the fork (OpenBLAS's
    pthread_atfork handler; they start again when used): the forking process is down to one thread after it, and
    a forked child solves."""
    code = """
import os
import graspopt.study_preload
def threads():
    return len(os.listdir('/proc/self/task'))
before = threads()
pid = os.fork()
if pid == 0:
    from graspopt.examples import flagship_problem
    from graspopt.optimize import GraspOptimizer
    problem = flagship_problem()
    os._exit(0 if GraspOptimizer(problem).solve(problem, multistart=1).success else 3)
after = threads()
_, status = os.waitpid(pid, 0)
print(before, after, os.waitstatus_to_exitcode(status))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    before, after, child = map(int, out.stdout.split())
    if os.cpu_count() > 1 and "OPENBLAS_NUM_THREADS" not in os.environ:
        assert before >= 2  # the pools exist before the fork
    assert after == 1  # ... and were shut down for it
    assert child == 0  # the forked child solved
