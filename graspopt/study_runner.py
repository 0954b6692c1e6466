"""Run (or resume) a study: the cases of a :class:`graspopt.study.StudyPlan` on a backend, stored as they finish.

``run_study(plan)`` sends the pending cases in chunks to workers (:mod:`graspopt.study_backends`); only this
(coordinating) process writes the results database (:mod:`graspopt.study_store`), one transaction per batch of
finished chunks, so a run killed at any moment keeps every committed case and a re-run resumes: stored cases are
skipped, ``failed`` ones (an exception, or the worker died) re-run with ``retry_failed``. Solved-but-unsuccessful
cases and ``invalid`` ones are finished results. A lock file refuses a second run on the same folder. The run
returns a :class:`BatchSummary`; figures are drawn by :mod:`graspopt.plot` from the stored rows (the CLI asks).
"""

from __future__ import annotations

import contextlib
import dataclasses
import html
import json
import math
import os
import signal
import sqlite3
import threading
import time
from collections import deque
from pathlib import Path
from typing import IO, Any

from .conventions import Status
from .results_io import html_table, results_dir
from .study import Case, StudyPlan
from .study_backends import DaskBackend, LocalBackend
from .study_progress import Progress
from .study_store import DATABASE_NAME, BatchError, ResultStore, StudyLock, move_aside, process_versions

__all__ = ["BatchSummary", "run_study"]

_POLL = 0.25


@dataclasses.dataclass
class BatchSummary:
    """What a run did.

    Attributes:
        study: the study's name. directory, database: where the results are.
        planned: cases in the plan. skipped: already stored (or failed and not retried). run: cases sent to
            workers. stored: cases stored by this run. succeeded / unsuccessful / failed: among those stored by
            this run (unsuccessful = solved with another status, or invalid). failed_total: cases of the plan whose
            stored status is "failed" after the run. missing: cases of the plan not stored (interrupted run).
        interrupted: stopped by Ctrl-C / SIGTERM (``signal`` gives which). elapsed (s), rate (stored cases/s).
        backend: the backend's description. chunk_size: cases per chunk (automatic chunks: the largest sent).
        moved_aside: with ``fresh``, where the previous database was moved (None: there was none).
    """

    study: str
    directory: Path
    database: Path
    planned: int = 0
    skipped: int = 0
    run: int = 0
    stored: int = 0
    succeeded: int = 0
    unsuccessful: int = 0
    failed: int = 0
    failed_total: int = 0
    missing: int = 0
    interrupted: bool = False
    signal: int | None = None
    elapsed: float = 0.0
    rate: float = 0.0
    backend: str = ""
    chunk_size: int = 0
    moved_aside: Path | None = None
    warnings: list[str] = dataclasses.field(default_factory=list)

    @property
    def exit_status(self) -> int:
        """0: every case finished; 1: some cases failed; 128 + signal (130 for Ctrl-C): interrupted."""
        if self.interrupted:
            return 128 + (self.signal or signal.SIGINT)
        return 1 if self.failed_total or self.missing else 0

    def __repr__(self) -> str:
        state = "interrupted" if self.interrupted else "finished"
        return (f"BatchSummary({self.study!r}, {state}: {self.stored}/{self.planned - self.skipped} cases stored, "
                f"{self.succeeded} succeeded, {self.failed_total} failed, {self.missing} missing, "
                f"{self.rate:.3g} cases/s)")

    def _repr_html_(self) -> str:
        """A compact table for Jupyter: the counts of the run and where its results are."""
        rows = [[name, str(getattr(self, name))] for name in ("planned", "skipped", "run", "stored", "succeeded",
                                                               "unsuccessful", "failed", "failed_total", "missing")]
        rows += [["rate (cases/s)", f"{self.rate:.3g}"], ["elapsed (s)", f"{self.elapsed:.3g}"],
                 ["database", str(self.database)]]
        state = "interrupted" if self.interrupted else "finished"
        return f"<p><b>Study</b> {html.escape(self.study)} ({state})</p>" + html_table(["", "value"], rows)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields, with ``exit_status``."""
        data = dataclasses.asdict(self)
        data.update(directory=str(self.directory), database=str(self.database), exit_status=self.exit_status,
                    moved_aside=None if self.moved_aside is None else str(self.moved_aside))
        return data


class _StopFlag:
    """SIGINT/SIGTERM set a flag the run loop checks (a second Ctrl-C raises KeyboardInterrupt at once)."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _StopFlag:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def _handler(self, signum, frame) -> None:
        if self.signal is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signal = signum

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

    @property
    def stopped(self) -> bool:
        return self.signal is not None


def default_chunk_size(pending: int, workers: int) -> int:
    """8 to 16 chunks per worker for short studies (the workers finish together), at most 16 cases a chunk (IPC
    amortized: a round trip costs ~0.2 ms against ~8 ms a case; a killed run loses at most the chunks in flight)."""
    return max(1, min(16, math.ceil(pending / (8 * workers))))


#: An automatic chunk holds about this much work (s of the worker's CPU time: on a loaded machine a case's wall time
#: grows, its work does not) once the run has timed some cases, and at most MAX_CHUNK cases.
CHUNK_SECONDS = 0.15
MAX_CHUNK = 32


def timed_chunk_size(case_time: float, pending: int, workers: int) -> int:
    """The automatic chunk size once a case's mean time (s of CPU time, NLP construction excluded) is known: about
    :data:`CHUNK_SECONDS` of work (a round trip costs the coordinator ~1 ms, so a fast solve wants more cases a
    chunk), at most :data:`MAX_CHUNK` and ``ceil(pending / (8 workers))`` cases, at least 1."""
    by_time = math.ceil(CHUNK_SECONDS / case_time) if case_time > 0 else MAX_CHUNK
    return max(1, min(MAX_CHUNK, math.ceil(pending / (8 * workers)), by_time))


def guided_chunk_size(size: int, queued: int, workers: int) -> int:
    """The next automatic chunk of a run: ``size`` cases while many are queued, then ``ceil(queued / (2 workers))``
    (at least 1; guided scheduling), so that the last chunks are small and the workers finish within a case or two
    of each other instead of a whole chunk apart."""
    return max(1, min(size, math.ceil(queued / (2 * workers))))


def _failed_row(case: Case, message: str) -> dict[str, Any]:
    return {"id": case.id, "status": Status.FAILED.value, "success": 0, "error": message, "started_at": None,
            "finished_at": time.time(), "worker": None}


def run_study(plan: StudyPlan, *, out: str | os.PathLike | None = None, workers: int | None = None,
              scheduler: str | None = None, dask_local: int | None = None, retry_failed: bool = False,
              fresh: bool = False, chunk_size: int | None = None, quiet: bool = False,
              progress_stream: IO[str] | None = None) -> BatchSummary:
    """Run (or resume) a study; results in ``<out>/study.sqlite`` (default ``results/<study name>/``).

    Args:
        plan: the planned study (:func:`graspopt.study.load_study` / :func:`graspopt.study.plan_study`).
        out: the study's folder (database, lock).
        workers: local process-pool size (default: all cores, ``os.cpu_count()``).
        scheduler: address of an existing Dask scheduler (``tcp://host:8786``) instead of the local pool.
        dask_local: start a Dask LocalCluster of this many single-threaded worker processes for the run.
        retry_failed: re-run cases stored as "failed" (exception or dead worker).
        fresh: move an existing database aside (``study.sqlite.broken-<time>``) and start the study anew.
        chunk_size: cases per task sent to a worker (default: automatic, :func:`default_chunk_size` at first, then
            :func:`timed_chunk_size` and :func:`guided_chunk_size` at the end of the run).
        quiet: no progress output.
        progress_stream: where progress goes (default stderr; a tqdm bar when it is a terminal).

    Returns:
        :class:`BatchSummary`. Raises :class:`graspopt.study_store.BatchError` (lock held, database of another
        problem or unreadable, Dask unavailable) before anything runs.
    """
    if sum(x is not None for x in (workers, scheduler, dask_local)) > 1:
        raise BatchError("give at most one of workers, scheduler and dask_local")
    for name, value in (("workers", workers), ("dask_local", dask_local), ("chunk_size", chunk_size)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise BatchError(f"{name} = {value!r}: must be an integer >= 1")
    directory = results_dir(plan.study.name, out)
    summary = BatchSummary(study=plan.study.name, directory=directory, database=directory / DATABASE_NAME,
                           planned=len(plan.cases))
    t_start = time.perf_counter()
    closing: list = []  # what waits for the pool's workers to exit, once the store is closed
    with StudyLock(directory):
        if fresh:
            summary.moved_aside = move_aside(summary.database)
        # A new database means every case runs: the local pool's workers start while the store is made
        early = (_backend(summary, workers=workers, scheduler=None, dask_local=None, wait=False)
                 if plan.cases and scheduler is None and dask_local is None and not summary.database.exists()
                 else None)
        try:
            with ResultStore(summary.database) as store:
                store.prepare(plan)
                stored = store.statuses()
                todo = [c for c in plan.cases
                        if c.id not in stored or (retry_failed and stored[c.id] == Status.FAILED)]
                summary.skipped = len(plan.cases) - len(todo)
                if todo:
                    backend, early = early, None  # _run_cases closes it
                    _run_cases(plan, todo, store, summary, workers=workers, scheduler=scheduler,
                               dask_local=dask_local, chunk_size=chunk_size, quiet=quiet,
                               progress_stream=progress_stream, backend=backend, closing=closing,
                               stored=stored)  # kept up to date with every row written (the only writer)
        finally:
            if early is not None:
                early.close(kill=True)
            for wait in closing:
                wait()
    summary.failed_total = sum(stored.get(c.id) == Status.FAILED for c in plan.cases)
    summary.missing = sum(c.id not in stored for c in plan.cases)
    summary.elapsed = time.perf_counter() - t_start
    return summary


def _backend(summary: BatchSummary, *, workers, scheduler, dask_local, wait: bool = True):
    if scheduler is None and dask_local is None:
        return LocalBackend(workers or os.cpu_count() or 1, wait=wait)
    backend = DaskBackend(scheduler=scheduler, local_workers=dask_local)
    mine = process_versions()
    for name in ("graspopt", "casadi"):
        if backend.probe.get(name) != mine.get(name):
            summary.warnings.append(f"the Dask workers have {name} {backend.probe.get(name)}, this process "
                                    f"{mine.get(name)}: results may differ")
    return backend


def _run_cases(plan: StudyPlan, todo: list[Case], store: ResultStore, summary: BatchSummary, *, workers, scheduler,
               dask_local, chunk_size, quiet, progress_stream, backend=None, closing: list | None = None,
               stored: dict[str, str] | None = None) -> None:
    """Run ``todo`` on ``backend`` (default: the one the arguments name, started here) and close it; a backend that
    can close in the background (the local pool) puts the function that waits for it into ``closing`` after a
    completed run. ``stored`` (case id -> stored status) gets the status of every row written."""
    if backend is None:
        backend = _backend(summary, workers=workers, scheduler=scheduler, dask_local=dask_local)
    backend.wait_ready()
    size = chunk_size or default_chunk_size(len(todo), backend.workers)
    summary.backend, summary.chunk_size, summary.run = backend.describe(), size, len(todo)
    context = {"problem": plan.problem, "source": plan.source, "default_name": plan.base.name,
               "multistart": plan.study.multistart}
    run_id = store.begin_run({"backend": summary.backend, "workers": backend.workers, "chunk_size": size,
                              "planned": len(plan.cases), "pending": len(todo)})
    by_id = {c.id: c for c in todo}
    queue = deque(todo)  # cases not yet sent
    timed = [0.0, 0]  # seconds and count of the cases stored so far (NLP construction excluded)
    largest = 0

    def next_chunk() -> list[Case]:
        nonlocal largest
        n = size
        if not chunk_size:
            if timed[1]:
                n = timed_chunk_size(timed[0] / timed[1], len(todo), backend.workers)
            n = guided_chunk_size(n, len(queue), backend.workers)
        chunk = [queue.popleft() for _ in range(min(n, len(queue)))]
        largest = max(largest, len(chunk))
        return chunk
    suspects: deque[Case] = deque()  # cases in flight when a worker died: re-run one at a time
    inflight: dict[Any, tuple[list[Case], bool]] = {}
    max_inflight = 2 * backend.workers
    progress = Progress(plan.study.name, len(todo), quiet=quiet, stream=progress_stream)
    outcome = "completed"
    checkpointed = False

    def submit(cases: list[Case], isolated: bool) -> None:
        payload = [{"id": c.id, "index": c.index, "params": c.params, "mode": c.mode} for c in cases]
        inflight[backend.submit(context, payload)] = (cases, isolated)

    def store_rows(rows: list[dict[str, Any]]) -> None:
        if not rows:
            return
        for row in rows:
            case = by_id[row["id"]]
            work = row.get("cpu_time", row.get("case_time"))  # a worker of an older graspopt: the wall time
            if work is not None:
                timed[0] += max(0.0, work - (row.get("build_time") or 0.0))
                timed[1] += 1
            row.update(case_index=case.index, params=json.dumps(case.params, allow_nan=False), mode=case.mode,
                       run_id=run_id)
        store.write(rows)
        if stored is not None:
            stored.update((row["id"], row["status"]) for row in rows)
        summary.stored += len(rows)
        progress.update(rows)

    try:
        with _StopFlag() as stop:
            while (queue or suspects or inflight) and not stop.stopped:
                if suspects:
                    if not inflight:
                        submit([suspects.popleft()], True)
                else:
                    while queue and len(inflight) < max_inflight:
                        submit(next_chunk(), False)
                done = backend.wait(list(inflight), _POLL)
                rows: list[dict[str, Any]] = []
                broken = False
                for future in done:
                    cases, isolated = inflight.pop(future)
                    kind, payload = backend.outcome(future)
                    if kind == "ok":
                        rows.extend(payload)
                    elif kind == "died":
                        broken = broken or backend.breaks_all
                        if isolated:
                            rows.extend(_failed_row(c, payload) for c in cases)
                        else:
                            suspects.extend(cases)
                    else:
                        rows.extend(_failed_row(c, f"the chunk failed in the worker: {payload}") for c in cases)
                if broken:
                    for future in list(inflight):
                        cases, _ = inflight.pop(future)
                        kind, payload = backend.outcome(future) if future.done() else ("died", "")
                        if kind == "ok":
                            rows.extend(payload)
                        else:
                            suspects.extend(cases)
                store_rows(rows)
                if not queue and not checkpointed:
                    # every case sent: the journal is copied into the database while the last chunks run, not when
                    # the store closes after them (~4 ms of a flagship sweep's end)
                    store.checkpoint()  # once (a failed one is left to the close)
                    checkpointed = True
                if broken:
                    backend.restart()
            if stop.stopped:
                outcome = "interrupted"
                summary.interrupted, summary.signal = True, stop.signal
    except KeyboardInterrupt:
        outcome = "interrupted"
        summary.interrupted, summary.signal = True, signal.SIGINT
    except BaseException:
        outcome = "crashed"
        raise
    finally:
        progress.close()
        summary.chunk_size = max(largest, 1) if not chunk_size else size
        summary.rate = progress.rate()
        summary.succeeded, summary.unsuccessful, summary.failed = (progress.succeeded, progress.unsuccessful,
                                                                   progress.failed)
        if outcome == "completed" and closing is not None and hasattr(backend, "close_later"):
            closing.append(backend.close_later())  # the workers exit while the store records the run and closes
        else:
            backend.close(kill=outcome != "completed")
        with contextlib.suppress(sqlite3.Error):
            store.end_run(run_id, stored=summary.stored, failed=summary.failed, outcome=outcome)
