"""The local pool's start and end around the store: on a new database the workers start while the store is made, a
refusal of the store stops them, the result pipe holds a chunk's rows, and ``run_study`` returns only once the
workers have exited (their exit overlapped with the store's close). ``graspopt batch`` leaves no journal files, and
the workers find the coordinator's main script imported by the fork server instead of running it again."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import batch_faults
import pytest

from graspopt import study_backends, study_store
from graspopt.study import plan_study
from graspopt.study_runner import run_study
from graspopt.study_store import BatchError

ROOT = Path(__file__).resolve().parents[1]
F_GETPIPE_SZ = 1032  # Linux fcntl.h


_alive = batch_faults.process_alive  # a zombie (exited, not yet reaped by the fork server) is gone


def _plan(n: int = 4):
    raw = tomllib.loads((ROOT / "problems" / "flagship.toml").read_text(encoding="utf-8"))
    return plan_study(raw, study={"multistart": 1, "parameters": [
        {"path": "constraints.stiffness_budget", "linspace": [1500.0, 4000.0, n]}]})


@pytest.fixture
def started(monkeypatch):
    """The worker pids of every LocalBackend started in the test (recorded once its workers run)."""
    pids: list[int] = []
    wait_ready = study_backends.LocalBackend.wait_ready

    def recording(self):
        wait_ready(self)
        pids.extend(self._pool._processes)

    monkeypatch.setattr(study_backends.LocalBackend, "wait_ready", recording)
    return pids


@pytest.mark.skipif(sys.platform != "linux", reason="F_SETPIPE_SZ is Linux's")
def test_the_result_pipe_holds_a_chunks_rows():
    """A chunk of 32 flagship rows pickles to ~285 kB: the pipe is widened from Linux's 64 KiB to 1 MiB, so a worker
    writes them at once and goes on with its next chunk."""
    import fcntl

    backend = study_backends.LocalBackend(1)
    try:
        queue = backend._pool._result_queue
        assert fcntl.fcntl(queue._reader.fileno(), F_GETPIPE_SZ) == study_backends._RESULT_PIPE_BYTES == 1 << 20
    finally:
        backend.close()


def test_a_run_returns_after_its_workers_exited(tmp_path, started):
    summary = run_study(_plan(), out=tmp_path, workers=2, quiet=True)
    assert summary.stored == 4 and summary.failed == 0
    assert len(started) == 2
    assert not any(_alive(pid) for pid in started)


def test_a_new_database_starts_the_workers_before_the_store_is_made(tmp_path, monkeypatch, started):
    """The pool is started (not yet waited for) before the store opens; a store that refuses then stops it: the
    error reaches the caller and no worker is left running."""
    order: list[str] = []
    init = study_backends.LocalBackend.__init__
    store_init = study_store.ResultStore.__init__
    pids: list[int] = []

    def backend_init(self, *args, **kwargs):
        init(self, *args, **kwargs)
        order.append(f"pool, wait={kwargs.get('wait', True)}")
        pids.extend(self._pool._processes)

    def store_init_recording(self, *args, **kwargs):
        order.append("store")
        store_init(self, *args, **kwargs)

    def refusing(self, plan):
        raise BatchError("refused by the test")

    monkeypatch.setattr(study_backends.LocalBackend, "__init__", backend_init)
    monkeypatch.setattr(study_store.ResultStore, "__init__", store_init_recording)
    monkeypatch.setattr(study_store.ResultStore, "prepare", refusing)
    with pytest.raises(BatchError, match="refused by the test"):
        run_study(_plan(), out=tmp_path, workers=2, quiet=True)
    assert order == ["pool, wait=False", "store"]
    assert len(pids) == 2 and not any(_alive(pid) for pid in pids)


def test_a_resumed_study_starts_its_workers_only_for_pending_cases(tmp_path, started):
    """On an existing database the store comes first: a study with every case stored starts no worker."""
    plan = _plan()
    run_study(plan, out=tmp_path, workers=2, quiet=True)
    started.clear()
    summary = run_study(plan, out=tmp_path, workers=2, quiet=True)
    assert summary.skipped == 4 and summary.run == 0
    assert started == []


def test_the_batch_command_leaves_no_journal_files(tmp_path):
    """After ``graspopt batch`` (its figures read the rows back) only the database is left of SQLite's files: the
    last connection is a read-write one, which removes study.sqlite-wal and -shm when it closes (a read-only one
    leaves them). The database keeps its WAL journal mode."""
    import sqlite3

    from graspopt import cli

    study = tmp_path / "study.toml"
    text = (ROOT / "problems" / "flagship.toml").read_text(encoding="utf-8")
    study.write_text(text + '\n[study]\nname = "journal"\nmultistart = 1\n[[study.parameters]]\n'
                     'path = "constraints.stiffness_budget"\nvalues = [2000.0, 3000.0]\n', encoding="utf-8")
    out = tmp_path / "out"
    assert cli.main(["batch", str(study), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    names = {p.name for p in out.iterdir()}
    assert "study.sqlite" in names and any(n.endswith(".png") for n in names)
    assert not names & {"study.sqlite-wal", "study.sqlite-shm"}
    conn = sqlite3.connect(out / "study.sqlite")
    try:
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert conn.execute("SELECT count(*) FROM cases").fetchone()[0] == 2
    finally:
        conn.close()


def test_the_workers_find_the_main_script_imported_by_the_fork_server(tmp_path):
    """A script that runs a study: its module-level code runs in the coordinator and once in the fork server (as
    ``__mp_main__``), not again in each worker as it starts (CPython 3.11's fork server does not preload
    ``__main__`` by itself). A function defined in the script still reaches the workers."""
    import subprocess

    log = tmp_path / "imports.log"
    script = tmp_path / "run.py"
    script.write_text(f'''
import os, sys, tomllib
sys.path.insert(0, {str(ROOT / "tests")!r})
with open({str(log)!r}, "a") as handle:
    handle.write(f"{{__name__}} {{os.getpid()}}\\n")

from graspopt import study_worker
from graspopt.study import plan_study
from graspopt.study_runner import run_study


def chunk_in_main(context, cases):
    rows = study_worker.run_chunk(context, cases)
    for row in rows:
        row["error"] = f"main chunk in {{os.getpid()}}"
    return rows


if __name__ == "__main__":
    raw = tomllib.loads(open({str(ROOT / "problems" / "flagship.toml")!r}, encoding="utf-8").read())
    plan = plan_study(raw, study={{"multistart": 1, "parameters": [
        {{"path": "constraints.stiffness_budget", "values": [2000.0, 3000.0, 4000.0]}}]}})
    study_worker.run_chunk = chunk_in_main  # looked up at each submit: the workers unpickle __main__.chunk_in_main
    summary = run_study(plan, out={str(tmp_path / "out")!r}, workers=2, quiet=True, chunk_size=1)
    print(summary.stored, summary.failed)
''', encoding="utf-8")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["3", "0"]
    entries = [line.split() for line in log.read_text(encoding="utf-8").splitlines()]
    assert [name for name, _ in entries] == ["__main__", "__mp_main__"]  # the coordinator, then the fork server
    import sqlite3

    conn = sqlite3.connect(tmp_path / "out" / "study.sqlite")
    try:
        rows = conn.execute("SELECT worker, error FROM cases").fetchall()
    finally:
        conn.close()
    workers = {int(w.rsplit(":", 1)[1]) for w, _ in rows}
    assert {e.rsplit(" ", 1)[1] for _, e in rows} <= {str(pid) for pid in workers}  # the script's function ran there
    assert not workers & {int(pid) for _, pid in entries}


def test_a_main_script_that_starts_a_thread_as_it_is_imported_gets_a_warning(tmp_path):
    """The fork server imports the main script; a thread the script starts at import time then runs in the process
    that forks the workers: the run still completes, and stderr says what to change."""
    import subprocess

    script = tmp_path / "threads.py"
    script.write_text(f'''
import threading, time, tomllib
threading.Thread(target=time.sleep, args=(0.2,), daemon=True).start()  # at import time: a bad habit

from graspopt.study import plan_study
from graspopt.study_runner import run_study

if __name__ == "__main__":
    raw = tomllib.loads(open({str(ROOT / "problems" / "flagship.toml")!r}, encoding="utf-8").read())
    plan = plan_study(raw, study={{"multistart": 1, "parameters": [
        {{"path": "constraints.stiffness_budget", "values": [2000.0, 3000.0]}}]}})
    summary = run_study(plan, out={str(tmp_path / "out")!r}, workers=2, quiet=True)
    print(summary.stored, summary.failed)
''', encoding="utf-8")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["2", "0"]
    assert "started threads as it was imported" in proc.stderr and "if __name__ == '__main__'" in proc.stderr
