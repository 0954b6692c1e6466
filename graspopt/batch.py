"""Batch studies, the run: cases on a local process pool or a Dask cluster, stored in SQLite, resumable.

``run_study(plan)`` sends the cases of a :class:`graspopt.study.StudyPlan` in chunks to workers. Each worker keeps
one :class:`graspopt.optimize.GraspOptimizer` per problem structure (a worker-global cache), so the NLP is built
once per worker and structure and re-solved case after case with new parameter values. Only the coordinating
process writes the results database ``results/<study>/study.sqlite`` (WAL journal; one transaction per finished
chunk), so a run killed at any moment keeps every committed case and a re-run resumes: stored cases are skipped,
``failed`` ones (an exception, or the worker died) re-run with ``retry_failed``. Solved-but-unsuccessful cases
(``infeasible``, ``iteration_limit``, ``error``) are finished results, as are ``invalid`` cases (the combination
of values was rejected by the problem-file reader). A lock file ``study.lock`` (``flock``) refuses a second run
on the same folder. Command line: ``graspopt batch FILE`` and ``graspopt export DB_OR_DIR``; see docs/batch.md.

Backends: ``concurrent.futures.ProcessPoolExecutor`` (forkserver, or spawn where there is no forkserver; a dead
worker breaks the pool: the cases in flight are re-run one at a time in a fresh pool, and the one that kills its
worker again is recorded as failed); Dask distributed (``scheduler=ADDRESS`` or ``dask_local=N``; optional,
``pip install graspopt[dask]``).

Test hooks (environment variables read by the coordinator when a run starts, applied in the workers):
``GRASPOPT_FAIL_CASE`` (the case raises), ``GRASPOPT_CRASH_CASE`` (the worker process exits abruptly),
``GRASPOPT_SLOW_CASE`` (the case first sleeps ``GRASPOPT_SLOW_SECONDS``, default 1 s). Each is a comma-separated
list of selectors; a selector is ``*``, a case id (or a prefix of at least 4 hex digits), ``index=N``,
``mode=M`` or ``PATH=VALUE`` (a study key path and a TOML value), several joined by ``&`` must all match.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import datetime as _dt
import io
import json
import math
import multiprocessing
import os
import signal
import socket
import sqlite3
import sys
import threading
import time
import tomllib
import traceback
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import IO, Any

from .problem_file import ProblemFileError
from .results_io import atomic_open, results_dir, save_figure_atomic, versions
from .study import Case, StudyPlan, _canonical_value, parse_key_path

__all__ = [
    "BatchError",
    "StudyBusyError",
    "StoreMismatchError",
    "BatchSummary",
    "ResultStore",
    "StudyLock",
    "run_study",
    "run_chunk",
    "export_csv",
    "sweep_series",
    "write_sweep_figures",
    "register_batch_commands",
    "register_cli_commands",
    "main",
    "DATABASE_NAME",
    "LOCK_NAME",
    "FAILED",
    "INVALID",
    "FINISHED_STATUSES",
]

DATABASE_NAME = "study.sqlite"
LOCK_NAME = "study.lock"
SCHEMA_VERSION = 1
#: Status of a case whose run raised or whose worker died (re-run with ``retry_failed``).
FAILED = "failed"
#: Status of a case whose combination of values the problem-file reader rejected (a finished case).
INVALID = "invalid"
#: Statuses of finished cases: the solver's vocabulary (graspopt.result.STATUSES) and "invalid".
FINISHED_STATUSES = ("optimal", "acceptable", "infeasible", "iteration_limit", "error", INVALID)
_SUCCESS = ("optimal", "acceptable")
_PROGRESS_INTERVAL = 2.0
_POLL = 0.25


class BatchError(Exception):
    """A batch run could not start or go on; ``exit_status`` is the command's exit status (2: bad input)."""

    def __init__(self, message: str, exit_status: int = 2):
        super().__init__(message)
        self.exit_status = exit_status


class StudyBusyError(BatchError):
    """Another run holds the study's lock."""


class StoreMismatchError(BatchError):
    """The results database was made for another problem (or multistart count)."""


# ============================================================================================== test hooks

def _parse_selectors(name: str, text: str | None) -> list[list[tuple[str, Any, Any]]]:
    """``"index=3,mode=sliding&finger_defaults.friction=0.5"`` -> [[("index", 3, None)], [...]]."""
    if not text or not text.strip():
        return []
    alternatives, depth, start = [], 0, 0
    for i, char in enumerate(text):  # split at commas outside [...] (values may be arrays)
        depth += {"[": 1, "]": -1}.get(char, 0)
        if char == "," and depth == 0:
            alternatives.append(text[start:i])
            start = i + 1
    alternatives.append(text[start:])
    out = []
    for alternative in alternatives:
        conditions = []
        for term in alternative.split("&"):
            term = term.strip()
            if not term:
                raise BatchError(f"{name}={text!r}: empty selector")
            if term == "*":
                conditions.append(("all", None, None))
                continue
            key, sep, value = term.partition("=")
            key = key.strip()
            if not sep:
                if len(key) < 4 or any(c not in "0123456789abcdef" for c in key.lower()):
                    raise BatchError(f"{name}={text!r}: {term!r} is not '*', a case id (at least 4 hex digits), "
                                     "index=N, mode=M or PATH=VALUE")
                conditions.append(("id", key.lower(), None))
            elif key == "index":
                try:
                    conditions.append(("index", int(value), None))
                except ValueError:
                    raise BatchError(f"{name}={text!r}: index needs an integer, got {value!r}") from None
            elif key == "mode":
                conditions.append(("mode", value.strip(), None))
            else:
                try:
                    parse_key_path(key)
                except ValueError as exc:
                    raise BatchError(f"{name}={text!r}: {exc}") from None
                try:
                    parsed = tomllib.loads(f"v = {value.strip()}")["v"]
                except tomllib.TOMLDecodeError:
                    parsed = value.strip()
                conditions.append(("param", key, _canonical_value(parsed)))
        out.append(conditions)
    return out


def _same_value(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_value(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def _selected(selectors: list[list[tuple[str, Any, Any]]], case: Mapping[str, Any]) -> bool:
    for conditions in selectors:
        ok = True
        for kind, key, value in conditions:
            if kind == "all":
                continue
            if kind == "id":
                ok = case["id"].startswith(key)
            elif kind == "index":
                ok = case["index"] == key
            elif kind == "mode":
                ok = case["mode"] == key
            else:
                ok = key in case["params"] and _same_value(_canonical_value(case["params"][key]), value)
            if not ok:
                break
        if ok:
            return True
    return False


def _hooks_from_environment() -> dict[str, Any]:
    hooks: dict[str, Any] = {}
    for kind in ("FAIL", "CRASH", "SLOW"):
        name = f"GRASPOPT_{kind}_CASE"
        selectors = _parse_selectors(name, os.environ.get(name))
        if selectors:
            hooks[kind.lower()] = selectors
    if "slow" in hooks:
        text = os.environ.get("GRASPOPT_SLOW_SECONDS", "1")
        try:
            seconds = float(text)
        except ValueError:
            raise BatchError(f"GRASPOPT_SLOW_SECONDS={text!r}: expected a number of seconds") from None
        hooks["slow_seconds"] = seconds
    return hooks


# ============================================================================================== worker side

#: Worker-global cache: problem structure key -> GraspOptimizer (built once per worker process and structure).
_OPTIMIZERS: dict[Any, Any] = {}
_MAX_OPTIMIZERS = 32


def _worker_init(coordinator: int | None = None) -> None:
    """Process-pool worker start: Ctrl-C is the coordinator's business (it stops the run and the pool), and the
    worker exits when the coordinating process is gone (killed with SIGKILL: nobody else would stop it)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if coordinator:
        threading.Thread(target=_watch_coordinator, args=(coordinator,), name="graspopt-watchdog",
                         daemon=True).start()


def _process_gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # the pid now belongs to another user's process
        return True
    try:  # a killed process that its parent has not reaped yet is a zombie
        with open(f"/proc/{pid}/stat", encoding="ascii") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except (OSError, IndexError):
        return False


def _watch_coordinator(pid: int) -> None:
    while True:
        time.sleep(0.5)
        if _process_gone(pid):
            os._exit(1)


def _worker_ready() -> int:
    return os.getpid()


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _optimizer_for(problem) -> tuple[Any, float]:
    """The cached optimizer of the problem's structure, and its build time if it was built now (else 0)."""
    from .optimize import GraspOptimizer, structure_key

    key = structure_key(problem)
    opt = _OPTIMIZERS.get(key)
    if opt is not None:
        return opt, 0.0
    opt = GraspOptimizer(problem)
    if len(_OPTIMIZERS) >= _MAX_OPTIMIZERS:
        _OPTIMIZERS.pop(next(iter(_OPTIMIZERS)))
    _OPTIMIZERS[key] = opt
    return opt, float(opt.build_time)


def _finite_or_none(value: Any) -> float | None:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _result_json(data: dict[str, Any]) -> str:
    try:
        return json.dumps(data, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError):
        from .results_io import json_ready

        return json.dumps(json_ready(data), separators=(",", ":"), allow_nan=False)


def _run_case(context: Mapping[str, Any], case: Mapping[str, Any]) -> dict[str, Any]:
    from .study import case_problem

    hooks = context.get("hooks") or {}
    started, t0 = time.time(), time.perf_counter()
    row: dict[str, Any] = {"id": case["id"], "worker": _worker_name(), "started_at": started, "build_time": 0.0}
    try:
        if hooks.get("slow") and _selected(hooks["slow"], case):
            time.sleep(float(hooks.get("slow_seconds", 1.0)))
        if hooks.get("crash") and _selected(hooks["crash"], case):
            os._exit(70)  # test hook: the worker process dies without cleaning up
        if hooks.get("fail") and _selected(hooks["fail"], case):
            raise RuntimeError(f"injected failure of case {case['id']} (test hook GRASPOPT_FAIL_CASE)")
        try:
            problem = case_problem(context["problem"], Case(case["id"], case["index"], case["params"], case["mode"]),
                                   source=context.get("source"), default_name=context.get("default_name", "problem"))
        except ValueError as exc:  # ProblemFileError: this combination of values is not a valid problem
            row.update(status=INVALID, success=0, error=str(exc))
            return row
        opt, build_time = _optimizer_for(problem)
        result = opt.solve(problem, multistart=context.get("multistart"))
        ms = result.multistart
        good = [v for v, s in zip(ms.values, ms.statuses, strict=True) if s in _SUCCESS and math.isfinite(v)]
        row.update(
            status=result.status,
            success=int(bool(result.success)),
            min_eigenvalue=_finite_or_none(result.min_eigenvalue),
            n_starts=int(ms.n_starts),
            n_reached_best=int(ms.n_reached_best),
            starts_min=min(good) if good else None,
            starts_max=max(good) if good else None,
            solve_time=_finite_or_none(result.timings.get("total", result.timings.get("solve"))),
            build_time=build_time,
            result=_result_json(result.to_dict()),
            error=None if result.success else (result.diagnosis or result.message or None),
        )
    except Exception as exc:  # noqa: BLE001 - a failing case is recorded, the study goes on
        row.update(status=FAILED, success=0, error="".join(traceback.format_exception(exc)).strip())
    finally:
        row["case_time"] = time.perf_counter() - t0
        row["finished_at"] = time.time()
    return row


def run_chunk(context: Mapping[str, Any], cases: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Worker entry point: solve ``cases`` (dicts with id, index, params, mode) of the study ``context`` (raw
    problem, source, multistart, hooks) one after the other; one result row per case, never raises for a case."""
    return [_run_case(context, case) for case in cases]


def _worker_probe() -> dict[str, Any]:
    """Run on a Dask worker before a study: can it import graspopt's optimizer, and which versions does it have."""
    import casadi

    from . import __version__, optimize  # noqa: F401 - the import is the check

    return {"graspopt": __version__, "casadi": casadi.__version__, "worker": _worker_name(),
            "python": sys.version.split()[0]}


# ============================================================================================== the store

_CASE_COLUMNS = ("id", "case_index", "params", "mode", "status", "success", "min_eigenvalue", "n_starts",
                 "n_reached_best", "starts_min", "starts_max", "solve_time", "build_time", "case_time", "worker",
                 "started_at", "finished_at", "error", "result", "run_id")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS cases (
    id TEXT PRIMARY KEY,          -- graspopt.study.case_id: sha1 of the canonical values and mode, 16 hex
    case_index INTEGER,           -- position in the plan of the run that stored it
    params TEXT NOT NULL,         -- JSON: key path -> value
    mode TEXT NOT NULL,           -- rolling | sliding | as_given
    status TEXT NOT NULL,         -- optimal|acceptable|infeasible|iteration_limit|error|invalid|failed
    success INTEGER,              -- 1 when the solve succeeded (graspopt.result.SolveResult.success)
    min_eigenvalue REAL,          -- N/m, lambda_min of D H D at the solution (NULL without a point)
    n_starts INTEGER,
    n_reached_best INTEGER,
    starts_min REAL,              -- N/m, lowest / highest lambda_min over the successful starts
    starts_max REAL,
    solve_time REAL,              -- s, the solve (all starts) as timed by the optimizer
    build_time REAL,              -- s, NLP construction done for this case (0: the worker's cached NLP)
    case_time REAL,               -- s, the whole case in the worker (problem, solve, serialization)
    worker TEXT,                  -- host:pid
    started_at REAL,              -- unix time (s), in the worker
    finished_at REAL,
    error TEXT,                   -- traceback (failed), reason (invalid), diagnosis (unsuccessful)
    result TEXT,                  -- JSON: SolveResult.to_dict()
    attempts INTEGER NOT NULL DEFAULT 1,
    run_id INTEGER
);
CREATE INDEX IF NOT EXISTS cases_status ON cases (status);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    started_at TEXT, finished_at TEXT, pid INTEGER, host TEXT, argv TEXT, backend TEXT, workers INTEGER,
    chunk_size INTEGER, planned INTEGER, pending INTEGER, stored INTEGER, failed INTEGER, outcome TEXT
);
"""


def _now_iso() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


class ResultStore:
    """The SQLite results database of a study (WAL journal). Only the coordinating process writes to it.

    Tables: ``cases`` (one row per case, see the schema in this module), ``meta`` (key -> JSON: problem, study,
    fingerprint, versions, seeds, created) and ``runs`` (one row per run: backend, counts, outcome).
    """

    def __init__(self, path: str | os.PathLike, *, readonly: bool = False):
        self.path = Path(path)
        if readonly:
            if not self.path.is_file():
                raise BatchError(f"{self.path}: no results database there")
            self.conn = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True, timeout=30,
                                        isolation_level=None)
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.conn = sqlite3.connect(self.path, timeout=30, isolation_level=None)
        self.conn.execute("PRAGMA journal_mode=WAL")
        self.conn.execute("PRAGMA synchronous=NORMAL")  # WAL + NORMAL: a committed case survives a killed process
        self.conn.executescript(_SCHEMA)

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- meta
    def meta(self) -> dict[str, Any]:
        return {k: json.loads(v) for k, v in self.conn.execute("SELECT key, value FROM meta")}

    def set_meta(self, values: Mapping[str, Any]) -> None:
        with self._transaction():
            self.conn.executemany("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)",
                                  [(k, json.dumps(v, allow_nan=False)) for k, v in values.items()])

    def prepare(self, plan: StudyPlan) -> None:
        """Record the study's problem and spec, or check that the database was made for the same problem."""
        meta = self.meta()
        fingerprint = plan.fingerprint()
        if meta and meta.get("fingerprint") != fingerprint:
            raise StoreMismatchError(
                f"{self.path} holds results of a different problem or multistart count (fingerprint "
                f"{str(meta.get('fingerprint'))[:12]}, this study {fingerprint[:12]}): give another --out folder, "
                "or delete the folder to start afresh")
        update = {"study": plan.study.to_dict(), "study_name": plan.study.name, "updated": _now_iso()}
        if not meta:
            update.update(
                schema_version=SCHEMA_VERSION, fingerprint=fingerprint, problem=plan.problem, source=plan.source,
                multistart=plan.study.multistart, sampling_seed=plan.study.seed, solver_seed=plan.base.solver.seed,
                versions=versions(), created=_now_iso())
        self.set_meta(update)

    # ---- cases
    def statuses(self) -> dict[str, str]:
        return dict(self.conn.execute("SELECT id, status FROM cases"))

    def write(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Insert or replace (a re-run failed case: attempts + 1) case rows, in one transaction."""
        if not rows:
            return
        columns = ", ".join(_CASE_COLUMNS)
        marks = ", ".join("?" for _ in _CASE_COLUMNS)
        updates = ", ".join(f"{c} = excluded.{c}" for c in _CASE_COLUMNS if c != "id")
        sql = (f"INSERT INTO cases ({columns}) VALUES ({marks}) ON CONFLICT (id) DO UPDATE SET {updates}, "
               "attempts = cases.attempts + 1")
        with self._transaction():
            self.conn.executemany(sql, [tuple(row.get(c) for c in _CASE_COLUMNS) for row in rows])

    def rows(self, *, with_result: bool = False) -> list[dict[str, Any]]:
        columns = [c for c in (*_CASE_COLUMNS, "attempts") if with_result or c != "result"]
        cursor = self.conn.execute(f"SELECT {', '.join(columns)} FROM cases ORDER BY case_index, id")
        out = []
        for values in cursor:
            row = dict(zip(columns, values, strict=True))
            row["params"] = json.loads(row["params"])
            out.append(row)
        return out

    # ---- runs
    def begin_run(self, info: Mapping[str, Any]) -> int:
        with self._transaction():
            cursor = self.conn.execute(
                "INSERT INTO runs (started_at, pid, host, argv, backend, workers, chunk_size, planned, pending, "
                "outcome) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'running')",
                (_now_iso(), os.getpid(), socket.gethostname(), json.dumps(list(sys.argv)), info.get("backend"),
                 info.get("workers"), info.get("chunk_size"), info.get("planned"), info.get("pending")))
        return int(cursor.lastrowid)

    def end_run(self, run_id: int, *, stored: int, failed: int, outcome: str) -> None:
        with self._transaction():
            self.conn.execute("UPDATE runs SET finished_at = ?, stored = ?, failed = ?, outcome = ? WHERE id = ?",
                              (_now_iso(), stored, failed, outcome, run_id))

    @contextlib.contextmanager
    def _transaction(self):
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        self.conn.execute("COMMIT")


class StudyLock:
    """An exclusive ``flock`` on ``<dir>/study.lock`` held for a run (released when the process ends, however)."""

    def __init__(self, directory: str | os.PathLike):
        self.path = Path(directory) / LOCK_NAME
        self._handle: IO[str] | None = None

    def acquire(self) -> StudyLock:
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        handle = open(self.path, "a+", encoding="utf-8")  # noqa: SIM115 - held until release()
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.seek(0)
            holder = handle.read().strip() or "unknown process"
            handle.close()
            raise StudyBusyError(f"another graspopt batch run is using {self.path.parent} ({holder}); wait for it "
                                 "to finish or stop it (two runs on one results database are refused)") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} on {socket.gethostname()} since {_now_iso()}\n")
        handle.flush()
        self._handle = handle
        return self

    def release(self) -> None:
        if self._handle is not None:
            self._handle.close()  # closing the file drops the flock
            self._handle = None

    def __enter__(self) -> StudyLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


# ============================================================================================== backends

class _LocalBackend:
    """A ``ProcessPoolExecutor`` (forkserver or spawn: no fork of a process that may hold CasADi/BLAS threads)."""

    name = "local"
    breaks_all = True  # a dead worker breaks the whole pool

    def __init__(self, workers: int):
        self.workers = workers
        methods = multiprocessing.get_all_start_methods()
        self._context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        if self._context.get_start_method() == "forkserver":
            # The fork server imports graspopt (and CasADi) once; every worker forks from it ready to solve. Only
            # effective when this process has not started its fork server yet.
            self._context.set_forkserver_preload(["__main__", "graspopt.batch", "graspopt.optimize"])
        self._pool: cf.ProcessPoolExecutor | None = None
        self._start()

    def _start(self) -> None:
        self._pool = cf.ProcessPoolExecutor(self.workers, mp_context=self._context, initializer=_worker_init,
                                            initargs=(os.getpid(),))
        # A worker that cannot even start (an unimportable __main__, e.g. ``python - < script``; a broken install)
        # would otherwise fail every case one after the other: stop with a message instead.
        try:  # one task per worker: the pool starts every worker process now, in parallel
            for future in [self._pool.submit(_worker_ready) for _ in range(self.workers)]:
                future.result(timeout=300)
        except (BrokenProcessPool, cf.TimeoutError) as exc:
            self._shutdown(kill=True)
            raise BatchError(
                f"the worker processes could not start ({type(exc).__name__}: {exc}); see the messages above. A script "
                "that calls run_study must do so under if __name__ == '__main__': (the workers are started with "
                f"{self._context.get_start_method()!r})", exit_status=1) from None

    def describe(self) -> str:
        return f"local process pool, {self.workers} worker{'s' if self.workers != 1 else ''}"

    def submit(self, context, cases):
        return self._pool.submit(run_chunk, context, cases)

    def wait(self, futures, timeout: float):
        if not futures:
            return set()
        done, _ = cf.wait(futures, timeout=timeout, return_when=cf.FIRST_COMPLETED)
        return done

    def outcome(self, future) -> tuple[str, Any]:
        try:
            return "ok", future.result()
        except BrokenProcessPool as exc:
            return "died", f"the worker process died while this case was in flight ({exc})"
        except cf.CancelledError:
            return "died", "cancelled"
        except Exception as exc:  # noqa: BLE001
            return "error", "".join(traceback.format_exception(exc)).strip()

    def restart(self) -> None:
        self._shutdown(kill=True)
        self._start()

    def _shutdown(self, *, kill: bool) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=not kill, cancel_futures=True)
        if kill:
            for process in processes:
                with contextlib.suppress(Exception):
                    if process.is_alive():
                        process.terminate()
            for process in processes:
                with contextlib.suppress(Exception):
                    process.join(timeout=5)

    def close(self, *, kill: bool = False) -> None:
        self._shutdown(kill=kill)


def _restore_environ(saved: Mapping[str, str]) -> None:
    for key in [k for k in os.environ if k not in saved]:
        del os.environ[key]
    for key, value in saved.items():
        if os.environ.get(key) != value:
            os.environ[key] = value


class _DaskBackend:
    """Chunks as Dask futures on a distributed cluster (an existing scheduler, or a LocalCluster for the run)."""

    name = "dask"
    breaks_all = False

    def __init__(self, *, scheduler: str | None = None, local_workers: int | None = None):
        try:
            import distributed
        except ImportError:
            raise BatchError("Dask is not installed: pip install 'graspopt[dask]' (or dask[distributed]) to use "
                             "--scheduler / --dask-local", exit_status=1) from None
        self._distributed = distributed
        self._cluster = None
        self._saved_environ: dict[str, str] = dict(os.environ)
        try:
            if scheduler is not None:
                self.client = distributed.Client(scheduler, timeout="30s")
                self.where = f"Dask scheduler {scheduler}"
            else:
                self._start_local_cluster(local_workers)
                self.client = distributed.Client(self._cluster)
                self.where = f"Dask LocalCluster on 127.0.0.1 ({local_workers} worker processes)"
            self.client.wait_for_workers(local_workers or 1, timeout=120)
        except BatchError:
            raise
        except Exception as exc:  # noqa: BLE001 - cannot connect / start: a clear message
            self.close()
            raise BatchError(f"cannot use Dask ({scheduler or 'LocalCluster'}): {type(exc).__name__}: {exc}",
                             exit_status=1) from None
        self.workers = max(1, sum(self.client.nthreads().values()))
        try:
            self.probe = self.client.submit(_worker_probe, pure=False).result(timeout=120)
        except Exception as exc:  # noqa: BLE001
            self.close()
            raise BatchError(f"the Dask workers cannot run graspopt (install graspopt where the workers run): "
                             f"{type(exc).__name__}: {exc}", exit_status=1) from None
        self._context_future = None

    #: Settings of the LocalCluster started for a run. Dask's default MALLOC_TRIM_THRESHOLD_=65536 in the workers'
    #: environment fixes glibc's mmap threshold: IPOPT's allocations then go through mmap/munmap and a solve takes
    #: ~30 % longer (measured on the flagship problem). Nobody sees the profiler without a dashboard.
    LOCAL_CLUSTER_CONFIG = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                            "distributed.worker.profile.enabled": False}

    def _start_local_cluster(self, n: int) -> None:
        import dask

        saved = dict(os.environ)
        try:
            with dask.config.set(self.LOCAL_CLUSTER_CONFIG):
                self._cluster = self._distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                               host="127.0.0.1", dashboard_address=None)
        finally:
            self._saved_environ = saved
            _restore_environ(saved)  # the nannies set OMP_NUM_THREADS & co. in this process's environment

    def describe(self) -> str:
        return f"{self.where}, {self.workers} worker thread{'s' if self.workers != 1 else ''}"

    def submit(self, context, cases):
        if self._context_future is None or self._context_future[0] is not context:
            self._context_future = (context, self.client.scatter(context, broadcast=True, hash=False))
        return self.client.submit(run_chunk, self._context_future[1], list(cases), pure=False)

    def wait(self, futures, timeout: float):
        done = {f for f in futures if f.done()}
        if done or not futures:
            return done
        with contextlib.suppress(TimeoutError):
            self._distributed.wait(list(futures), timeout=timeout, return_when="FIRST_COMPLETED")
        return {f for f in futures if f.done()}

    def outcome(self, future) -> tuple[str, Any]:
        try:
            return "ok", future.result()
        except self._distributed.KilledWorker as exc:
            return "died", f"the Dask worker died while solving this case ({exc})"
        except cf.CancelledError:
            return "died", "cancelled"
        except Exception as exc:  # noqa: BLE001
            return "error", "".join(traceback.format_exception(exc)).strip()

    def restart(self) -> None:  # pragma: no cover - Dask reschedules by itself
        pass

    def close(self, *, kill: bool = False) -> None:
        client = getattr(self, "client", None)
        if client is not None:
            with contextlib.suppress(Exception):
                client.close(timeout=10)
        if self._cluster is not None:
            with contextlib.suppress(Exception):
                self._cluster.close(timeout=30)
            _restore_environ(self._saved_environ)
        self.client = None
        self._cluster = None


# ============================================================================================== progress

def _is_terminal(stream) -> bool:
    """A terminal with a width (a pseudo-terminal of size 0 would hide the bar: plain lines then)."""
    if not getattr(stream, "isatty", lambda: False)():
        return False
    try:
        return os.get_terminal_size(stream.fileno()).columns > 0
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        return True  # a terminal-like stream without a descriptor (tests): let tqdm decide


class _Progress:
    """tqdm bar on a terminal; plain lines every ~2 s otherwise; nothing when quiet."""

    def __init__(self, name: str, total: int, *, quiet: bool, stream: IO[str] | None):
        self.name, self.total = name, total
        self.stream = sys.stderr if stream is None else stream
        self.quiet = quiet
        self.done = self.succeeded = self.unsuccessful = self.failed = 0
        self.t0 = time.perf_counter()
        self._last = self.t0
        self._bar = None
        if not quiet and total and _is_terminal(self.stream):
            from tqdm import tqdm

            self._bar = tqdm(total=total, file=self.stream, unit="case", desc=name, dynamic_ncols=True,
                             smoothing=0.1)

    def update(self, rows: Iterable[Mapping[str, Any]]) -> None:
        n = 0
        for row in rows:
            n += 1
            if row["status"] == FAILED:
                self.failed += 1
            elif row.get("success"):
                self.succeeded += 1
            else:
                self.unsuccessful += 1
        self.done += n
        if self.quiet or not n:
            return
        if self._bar is not None:
            self._bar.set_postfix_str(self._counts(), refresh=False)
            self._bar.update(n)
            return
        now = time.perf_counter()
        if now - self._last >= _PROGRESS_INTERVAL or self.done == self.total:
            self._last = now
            print(self.line(), file=self.stream, flush=True)

    def _counts(self) -> str:
        return f"ok {self.succeeded}, unsuccessful {self.unsuccessful}, failed {self.failed}"

    def rate(self) -> float:
        elapsed = time.perf_counter() - self.t0
        return self.done / elapsed if elapsed > 0 else 0.0

    def line(self) -> str:
        rate = self.rate()
        left = self.total - self.done
        eta = f"{left / rate:.0f} s" if rate > 0 else "?"
        share = 100.0 * self.done / self.total if self.total else 100.0
        return (f"[{self.name}] {self.done}/{self.total} cases ({share:.0f} %), {self._counts()}; "
                f"{rate:.1f} cases/s, ETA {eta}")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


# ============================================================================================== the run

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
        backend: the backend's description. chunk_size: cases per chunk. figures: files written.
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
    figures: list[Path] = dataclasses.field(default_factory=list)
    warnings: list[str] = dataclasses.field(default_factory=list)

    @property
    def exit_status(self) -> int:
        """0: every case finished; 1: some cases failed; 128 + signal (130 for Ctrl-C): interrupted."""
        if self.interrupted:
            return 128 + (self.signal or signal.SIGINT)
        return 1 if self.failed_total or self.missing else 0

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data.update(directory=str(self.directory), database=str(self.database),
                    figures=[str(f) for f in self.figures], exit_status=self.exit_status)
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


def _default_chunk_size(pending: int, workers: int) -> int:
    """8 to 16 chunks per worker for short studies (load balance), at most 16 cases a chunk (IPC amortized; a
    killed run loses at most the chunks in flight)."""
    return max(1, min(16, math.ceil(pending / (8 * workers))))


def _failed_row(case: Case, message: str) -> dict[str, Any]:
    now = time.time()
    return {"id": case.id, "status": FAILED, "success": 0, "error": message, "started_at": None,
            "finished_at": now, "worker": None}


def run_study(plan: StudyPlan, *, out: str | os.PathLike | None = None, workers: int | None = None,
              scheduler: str | None = None, dask_local: int | None = None, retry_failed: bool = False,
              chunk_size: int | None = None, quiet: bool = False, plots: bool = True,
              progress_stream: IO[str] | None = None) -> BatchSummary:
    """Run (or resume) a study; results in ``<out>/study.sqlite`` (default ``results/<study name>/``).

    Args:
        plan: the planned study (:func:`graspopt.study.load_study` / :func:`graspopt.study.plan_study`).
        out: the study's folder (database, lock, figures).
        workers: local process-pool size (default: all cores, ``os.cpu_count()``).
        scheduler: address of an existing Dask scheduler (``tcp://host:8786``) instead of the local pool.
        dask_local: start a Dask LocalCluster of this many single-threaded worker processes for the run.
        retry_failed: re-run cases stored as "failed" (exception or dead worker).
        chunk_size: cases per task sent to a worker (default: see :func:`_default_chunk_size`).
        quiet: no progress output.
        plots: write ``sweep_<parameter>.png`` figures at the end (not after an interrupted run).
        progress_stream: where progress goes (default stderr; a tqdm bar when it is a terminal).

    Returns:
        :class:`BatchSummary`. Raises :class:`BatchError` (lock held, database of another problem, Dask
        unavailable, bad test hooks) before anything runs.
    """
    if sum(x is not None for x in (workers, scheduler, dask_local)) > 1:
        raise BatchError("give at most one of workers, scheduler and dask_local")
    for name, value in (("workers", workers), ("dask_local", dask_local), ("chunk_size", chunk_size)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise BatchError(f"{name} = {value!r}: must be an integer >= 1")
    hooks = _hooks_from_environment()
    directory = results_dir(plan.study.name, out)
    summary = BatchSummary(study=plan.study.name, directory=directory, database=directory / DATABASE_NAME,
                           planned=len(plan.cases))
    t_start = time.perf_counter()
    with StudyLock(directory), ResultStore(summary.database) as store:
        store.prepare(plan)
        stored = store.statuses()
        todo = [c for c in plan.cases if c.id not in stored or (retry_failed and stored[c.id] == FAILED)]
        summary.skipped = len(plan.cases) - len(todo)
        if todo:
            _run_cases(plan, todo, store, summary, workers=workers, scheduler=scheduler, dask_local=dask_local,
                       chunk_size=chunk_size, quiet=quiet, hooks=hooks, progress_stream=progress_stream)
        stored = store.statuses()
        summary.failed_total = sum(stored.get(c.id) == FAILED for c in plan.cases)
        summary.missing = sum(c.id not in stored for c in plan.cases)
        summary.elapsed = time.perf_counter() - t_start
        if plots and not summary.interrupted:
            try:
                summary.figures = write_sweep_figures(plan, store.rows(), directory)
            except Exception as exc:  # noqa: BLE001 - the stored results matter more than a figure
                summary.warnings.append(f"sweep figures not drawn: {type(exc).__name__}: {exc}")
    return summary


def _run_cases(plan: StudyPlan, todo: list[Case], store: ResultStore, summary: BatchSummary, *, workers, scheduler,
               dask_local, chunk_size, quiet, hooks, progress_stream) -> None:
    if scheduler is not None or dask_local is not None:
        backend: Any = _DaskBackend(scheduler=scheduler, local_workers=dask_local)
        probe = backend.probe
        mine = versions()
        for name in ("graspopt", "casadi"):
            if probe.get(name) != mine.get(name):
                summary.warnings.append(f"the Dask workers have {name} {probe.get(name)}, this process "
                                        f"{mine.get(name)}: results may differ")
    else:
        backend = _LocalBackend(workers or os.cpu_count() or 1)
    size = chunk_size or _default_chunk_size(len(todo), backend.workers)
    summary.backend, summary.chunk_size, summary.run = backend.describe(), size, len(todo)
    context = {"problem": plan.problem, "source": plan.source, "default_name": plan.base.name,
               "multistart": plan.study.multistart, "hooks": hooks, "fingerprint": plan.fingerprint()}
    run_id = store.begin_run({"backend": summary.backend, "workers": backend.workers, "chunk_size": size,
                              "planned": len(plan.cases), "pending": len(todo)})
    by_id = {c.id: c for c in todo}
    queue = deque(todo[i:i + size] for i in range(0, len(todo), size))
    suspects: deque[Case] = deque()  # cases in flight when a worker died: re-run one at a time
    inflight: dict[Any, tuple[list[Case], bool]] = {}
    max_inflight = 2 * backend.workers
    progress = _Progress(plan.study.name, len(todo), quiet=quiet, stream=progress_stream)
    outcome = "completed"

    def submit(cases: list[Case], isolated: bool) -> None:
        payload = [{"id": c.id, "index": c.index, "params": c.params, "mode": c.mode} for c in cases]
        inflight[backend.submit(context, payload)] = (cases, isolated)

    def store_rows(rows: list[dict[str, Any]]) -> None:
        for row in rows:
            case = by_id[row["id"]]
            row.update(case_index=case.index, params=json.dumps(case.params, allow_nan=False), mode=case.mode,
                       run_id=run_id)
        store.write(rows)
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
                        submit(queue.popleft(), False)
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
        summary.rate = progress.rate()
        summary.succeeded, summary.unsuccessful, summary.failed = (progress.succeeded, progress.unsuccessful,
                                                                   progress.failed)
        backend.close(kill=outcome != "completed")
        with contextlib.suppress(sqlite3.Error):
            store.end_run(run_id, stored=summary.stored, failed=summary.failed, outcome=outcome)


# ============================================================================================== figures

_UNITS = {"friction": "-", "semi_axes": "m", "radius": "m", "half_size": "m", "corner_radius": "m", "exponent": "-",
          "force": "N", "point": "m", "moment": "N m", "stiffness": "N/m", "location": "shape parameter",
          "stiffness_angle": "rad", "angle": "rad", "position": "m", "object_curvature": "1/m",
          "tip_curvature": "1/m", "tip_radius": "m", "min_normal_force": "N", "stiffness_budget": "N/m",
          "force_budget": "N", "sliding_margin": "N/m", "min_contact_distance": "m", "characteristic_length": "m",
          "multistart": "-", "seed": "-", "tol": "-", "max_iter": "-"}


def _axis_label(label: str, path: str) -> str:
    names = [t for t in parse_key_path(path) if isinstance(t, str)]
    for name in reversed(names):
        if name in _UNITS:
            return f"{label} ({_UNITS[name]})"
    return label


def _file_stem(label: str) -> str:
    stem = "".join(c if c.isalnum() or c in "._-" else "_" for c in label).strip("_.")
    return stem or "parameter"


def sweep_series(plan: StudyPlan, rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, tuple[list, ...]]]:
    """Per swept parameter (label) with numeric values, per mode: ``(x, best, lo, hi)`` lists over the parameter's
    values, from the stored rows of the plan's cases. At each x: ``best`` = the largest min eigenvalue (N/m) of the
    successful cases there (over the other parameters' values), ``lo``/``hi`` = the lowest/highest min eigenvalue
    reached by a successful start of any of those cases. NaN where no case at x succeeded."""
    ids = {c.id for c in plan.cases}
    rows = [r for r in rows if r["id"] in ids]
    series: dict[str, dict[str, tuple[list, ...]]] = {}
    for p in plan.study.parameters:
        if len({json.dumps(_canonical_value(v)) for v in p.values}) < 2:
            continue
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p.values):
            continue
        per_mode: dict[str, tuple[list, ...]] = {}
        for mode in plan.study.modes:
            xs, best, lo, hi = [], [], [], []
            for x in sorted({float(v) for v in p.values}):
                at = [r for r in rows if r["mode"] == mode and r["params"].get(p.path) is not None
                      and float(r["params"][p.path]) == x]
                ok = [r for r in at if r.get("success") and r.get("min_eigenvalue") is not None]
                xs.append(x)
                best.append(max((r["min_eigenvalue"] for r in ok), default=math.nan))
                lows = [r["starts_min"] for r in ok if r.get("starts_min") is not None]
                highs = [r["starts_max"] for r in ok if r.get("starts_max") is not None]
                lo.append(min(lows, default=best[-1]))
                hi.append(max(highs, default=best[-1]))
            per_mode[mode] = (xs, best, lo, hi)
        series[p.label] = per_mode
    return series


def _draw_sweep(series: Mapping[str, tuple[list, ...]], xlabel: str):
    try:
        from .plot import plot_sweep
    except ImportError:
        plot_sweep = None
    if plot_sweep is not None:
        return plot_sweep(None, dict(series), xlabel=xlabel)
    from matplotlib.figure import Figure  # pragma: no cover - only without graspopt.plot

    fig = Figure(figsize=(6.5, 4.2), layout="constrained")  # pragma: no cover
    ax = fig.add_subplot()  # pragma: no cover
    for mode, (xs, best, lo, hi) in series.items():  # pragma: no cover
        ax.fill_between(xs, lo, hi, alpha=0.2, linewidth=0)
        ax.plot(xs, best, marker="o", ms=4, label=mode)
    ax.set_xlabel(xlabel)  # pragma: no cover
    ax.set_ylabel("minimum eigenvalue of D H D (N/m)")  # pragma: no cover
    ax.legend()  # pragma: no cover
    return fig  # pragma: no cover


def write_sweep_figures(plan: StudyPlan, rows: Sequence[Mapping[str, Any]], directory: str | os.PathLike
                        ) -> list[Path]:
    """``sweep_<parameter>.png`` in ``directory`` for every numeric swept parameter (see :func:`sweep_series`),
    one curve per mode with the spread over starts; written atomically. Returns the files."""
    files = []
    by_label = {p.label: p for p in plan.study.parameters}
    for label, series in sweep_series(plan, rows).items():
        if all(all(math.isnan(b) for b in s[1]) for s in series.values()):
            continue
        fig = _draw_sweep(series, _axis_label(label, by_label[label].path))
        fig = getattr(fig, "figure", fig)
        files.append(save_figure_atomic(fig, Path(directory) / f"sweep_{_file_stem(label)}.png"))
    return files


# ============================================================================================== export

_EXPORT_COLUMNS = ("mode", "status", "success", "min_eigenvalue", "n_starts", "n_reached_best", "starts_min",
                   "starts_max", "solve_time", "build_time", "case_time", "worker", "finished_at", "attempts",
                   "error")


def _database_path(db_or_dir: str | os.PathLike) -> Path:
    path = Path(db_or_dir)
    if path.is_dir():
        path = path / DATABASE_NAME
    if not path.is_file():
        raise BatchError(f"{db_or_dir}: no results database ({DATABASE_NAME}) there")
    return path


def _csv_value(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return value


def export_csv(db_or_dir: str | os.PathLike, out: str | os.PathLike | None = None) -> Path | None:
    """Write the cases of a results database as CSV, one row per case: id, one column per parameter (its label;
    JSON for array values), mode, status, success, min_eigenvalue (N/m), starts, timings (s), worker, error (first
    line). ``out`` default: ``study.csv`` next to the database; ``"-"``: stdout (returns None)."""
    import csv

    database = _database_path(db_or_dir)
    with ResultStore(database, readonly=True) as store:
        meta, rows = store.meta(), store.rows()
    labels = {p["path"]: p["label"] for p in (meta.get("study") or {}).get("parameters", [])}
    paths = list(labels)
    for row in rows:
        paths.extend(k for k in row["params"] if k not in paths)
    header = ["id", *[labels.get(p, p) for p in paths], *_EXPORT_COLUMNS]

    def write(handle) -> None:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(header)
        for row in rows:
            error = (row.get("error") or "").strip().splitlines()
            values = {**row, "error": error[-1] if error else None}
            writer.writerow([row["id"], *[_csv_value(row["params"].get(p)) for p in paths],
                             *[_csv_value(values.get(c)) for c in _EXPORT_COLUMNS]])

    if out is not None and str(out) == "-":
        write(sys.stdout)
        return None
    target = database.with_suffix(".csv") if out is None else Path(out)
    with atomic_open(target, "w") as handle:
        write(handle)
    return target


# ============================================================================================== command line

def _configure_batch(parser, *, common: bool = False) -> None:
    from .cli import _positive_int  # the CLI is loaded when its parser is configured

    parser.add_argument("file", metavar="FILE", help="problem file (TOML) with a [study] table (docs/batch.md)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive_int, metavar="N",
                       help="local worker processes (default: all cores)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:8786)")
    where.add_argument("--dask-local", type=_positive_int, metavar="N",
                       help="start a Dask LocalCluster of N single-threaded worker processes for the run")
    parser.add_argument("--chunk-size", type=_positive_int, metavar="N", help="cases per task (default: automatic)")
    parser.add_argument("--retry-failed", action="store_true", help="re-run the cases stored as failed")
    parser.add_argument("--no-plots", action="store_true", help="do not draw the sweep_<parameter>.png figures")
    parser.add_argument("--dry-run", action="store_true", help="plan and count the cases, run nothing")
    if not common:  # the registry's common options, described for a study
        helps = {"out": "the study's folder (default: results/<study name>)",
                 "multistart": "starts per case (overrides [study] multistart)",
                 "seed": "multi-start seed of every case ([solver] seed)"}
        for action in parser._actions:
            if action.dest in helps:
                action.help = helps[action.dest]
    if common:
        parser.add_argument("--out", metavar="DIR", type=Path, help="the study's folder (default results/<study>)")
        parser.add_argument("-q", "--quiet", action="store_true", help="no progress, no summary")
        parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
        parser.add_argument("--multistart", type=_positive_int, metavar="N", help="starts per case (overrides "
                                                                                   "[study] multistart)")


def _configure_export(parser, *, common: bool = False) -> None:
    parser.add_argument("database", metavar="DB_OR_DIR", help="study.sqlite or the study's folder")
    if common:
        parser.add_argument("--out", metavar="CSV", help="CSV file (default: study.csv next to the database; "
                                                         "'-': stdout)")
        parser.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
        parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    else:
        for action in parser._actions:  # the registry's common --out is a folder; here it is the CSV file
            if action.dest == "out":
                action.metavar, action.type = "CSV", str
                action.help = "CSV file (default: study.csv next to the database; '-': stdout)"


def _say(args, text: str, *, err: bool = False) -> None:
    if not getattr(args, "quiet", False) and not (getattr(args, "json", False) and not err):
        print(text, file=sys.stderr if err else sys.stdout)


def _run_batch(args) -> int:
    from .study import load_study

    overrides = dict(getattr(args, "overrides", None) or [])
    if getattr(args, "seed", None) is not None:
        overrides["solver.seed"] = args.seed
    try:
        plan = load_study(args.file, overrides=overrides or None, multistart=getattr(args, "multistart", None))
    except ProblemFileError as exc:
        print(f"graspopt: error: {exc}", file=sys.stderr)
        _emit(args, {"ok": False, "command": "batch", **exc.to_dict()})
        return 2
    directory = results_dir(plan.study.name, args.out)
    if args.dry_run:
        stored: dict[str, str] = {}
        if (directory / DATABASE_NAME).is_file():
            with ResultStore(directory / DATABASE_NAME, readonly=True) as store:
                stored = store.statuses()
        n_stored = sum(c.id in stored for c in plan.cases)
        n_failed = sum(stored.get(c.id) == FAILED for c in plan.cases)
        _say(args, f"study {plan.study.name}: {len(plan.cases)} cases ({len(plan.study.parameters)} parameters, "
                   f"{plan.study.combine}, modes {', '.join(plan.study.modes)}); {n_stored} stored in "
                   f"{directory / DATABASE_NAME} ({n_failed} failed)")
        _emit(args, {"ok": True, "command": "batch", "dry_run": True, "study": plan.study.name,
                     "cases": [c.to_dict() for c in plan.cases], "stored": n_stored, "failed": n_failed})
        return 0
    try:
        summary = run_study(plan, out=directory, workers=args.workers, scheduler=args.scheduler,
                            dask_local=args.dask_local, retry_failed=args.retry_failed, chunk_size=args.chunk_size,
                            quiet=args.quiet or args.json, plots=not args.no_plots)
    except BatchError as exc:
        print(f"graspopt: error: {exc}", file=sys.stderr)
        _emit(args, {"ok": False, "command": "batch", "error": str(exc)})
        return exc.exit_status
    for text in summary.warnings:
        _say(args, f"graspopt: warning: {text}", err=True)
    s = summary
    if s.interrupted:
        _say(args, f"interrupted: {s.stored} cases stored by this run are kept in {s.database}; run the same "
                   "command again to resume", err=True)
    _say(args, f"study {s.study}: {s.planned} cases; {s.skipped} already stored, {s.stored} run now "
               f"({s.succeeded} succeeded, {s.unsuccessful} unsuccessful, {s.failed} failed) in {s.elapsed:.1f} s "
               f"({s.rate:.1f} cases/s, {s.backend or 'nothing to run'})")
    if s.failed_total:
        _say(args, f"{s.failed_total} cases are failed (see the error column); re-run them with --retry-failed")
    _say(args, f"results: {s.database}" + (f"; figures: {', '.join(f.name for f in s.figures)}" if s.figures else ""))
    _emit(args, {"ok": s.exit_status == 0, "command": "batch", **s.to_dict()})
    return s.exit_status


def _run_export(args) -> int:
    try:
        target = export_csv(args.database, args.out)
    except BatchError as exc:
        print(f"graspopt: error: {exc}", file=sys.stderr)
        _emit(args, {"ok": False, "command": "export", "error": str(exc)})
        return 2
    if target is not None:
        _say(args, f"wrote {target}")
    _emit(args, {"ok": True, "command": "export", "out": None if target is None else str(target)})
    return 0


def _emit(args, data: Mapping[str, Any]) -> None:
    if getattr(args, "json", False):
        from .results_io import json_ready

        print(json.dumps(json_ready(dict(data)), indent=2, allow_nan=False))


_BATCH_HELP = "run a batch study (the [study] table of a problem file), resumable"
_BATCH_DESCRIPTION = (
    "Run every case of the [study] table of a problem file on a local process pool (default: all cores) or a Dask "
    "cluster. Results go to results/<study>/study.sqlite (or --out DIR); re-running resumes (stored cases are "
    "skipped). Exit 0 when every case finished, 1 when some failed, 2 on invalid input, 130 when interrupted.")
_BATCH_EXAMPLES = """
    graspopt batch problems/study-friction.toml
    graspopt batch problems/study-friction.toml --workers 2 --out /tmp/friction
    graspopt batch problems/study-friction.toml --dask-local 4
    graspopt batch problems/study-friction.toml --scheduler tcp://10.0.0.5:8786 --retry-failed
"""
_EXPORT_HELP = "export the cases of a batch study's database as CSV"


def register_batch_commands(subparsers) -> None:
    """Add the ``batch`` and ``export`` subcommands to an argparse ``subparsers`` (``set_defaults(func=...)``:
    ``args.func(args)`` returns the exit status)."""
    import argparse

    p = subparsers.add_parser("batch", help=_BATCH_HELP, description=_BATCH_DESCRIPTION,
                              epilog="examples:" + _BATCH_EXAMPLES,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    _configure_batch(p, common=True)
    p.set_defaults(func=_run_batch)
    p = subparsers.add_parser("export", help=_EXPORT_HELP, description=_EXPORT_HELP)
    _configure_export(p, common=True)
    p.set_defaults(func=_run_export)


def register_cli_commands() -> None:
    """Register ``batch`` and ``export`` with :mod:`graspopt.cli`'s command registry (done on import)."""
    from . import cli

    cli.register_command("batch", help=_BATCH_HELP, run=_run_batch, configure=_configure_batch,
                         description=_BATCH_DESCRIPTION, examples=_BATCH_EXAMPLES, replace=True)
    cli.register_command("export", help=_EXPORT_HELP, run=_run_export, configure=_configure_export,
                         problem_options=False, description=_EXPORT_HELP, replace=True,
                         examples="graspopt export results/friction-sweep --out friction.csv")


def main(argv: Sequence[str] | None = None) -> int:
    """``graspopt batch ...`` / ``graspopt export ...`` (the full command line when :mod:`graspopt.cli` exists)."""
    try:
        from . import cli
    except ImportError:  # pragma: no cover - standalone parser
        import argparse

        parser = argparse.ArgumentParser(prog="graspopt")
        register_batch_commands(parser.add_subparsers(dest="command", required=True))
        args = parser.parse_args(argv)
        return int(args.func(args))
    register_cli_commands()
    return cli.main(argv)


with contextlib.suppress(ImportError):
    register_cli_commands()
