"""The results database of a study (``<folder>/study.sqlite``, SQLite in WAL mode) and the run lock.

Only the coordinating process writes the database, in transactions of many rows. A file that is not a readable
graspopt study database (garbage, truncated, empty, another program's SQLite file) is refused with
:class:`CorruptStoreError` (exit status 2) naming the file; :func:`move_aside` (``graspopt batch --fresh``) keeps
it under another name so a new study can start. See docs/batch.md for the tables.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import socket
import sqlite3
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from .results_io import versions
from .study import StudyPlan

__all__ = [
    "BatchError",
    "StudyBusyError",
    "StoreMismatchError",
    "CorruptStoreError",
    "ResultStore",
    "StudyLock",
    "database_path",
    "move_aside",
    "unreadable",
    "DATABASE_NAME",
    "LOCK_NAME",
    "SCHEMA_VERSION",
]

DATABASE_NAME = "study.sqlite"
LOCK_NAME = "study.lock"
#: 2: the ``stable``, ``design`` and ``eigenvalues`` columns; 3: ``force_closure``, ``epsilon_l1``,
#: ``epsilon_linf`` and ``worst_case_min_eigenvalue`` (each added in place to an older database, NULL in its rows)
SCHEMA_VERSION = 3


class BatchError(Exception):
    """A batch run could not start or go on; ``exit_status`` is the command's exit status (2: bad input)."""

    def __init__(self, message: str, exit_status: int = 2):
        super().__init__(message)
        self.exit_status = exit_status


class StudyBusyError(BatchError):
    """Another run holds the study's lock."""


class StoreMismatchError(BatchError):
    """The results database was made for another problem (or multistart count)."""


class CorruptStoreError(BatchError):
    """The results database cannot be read (not SQLite, damaged, truncated, empty, or not a study database)."""


#: Columns of the ``cases`` table written by a run, in order.
CASE_COLUMNS = ("id", "case_index", "params", "mode", "status", "success", "stable", "min_eigenvalue",
                "worst_case_min_eigenvalue", "force_closure", "epsilon_l1", "epsilon_linf", "eigenvalues",
                "design", "n_starts", "n_reached_best", "starts_min", "starts_max", "solve_time", "build_time",
                "case_time", "worker", "started_at", "finished_at", "error", "result", "run_id")
#: The statement of :meth:`ResultStore.write` (sqlite3 keeps it compiled in its statement cache).
_WRITE_SQL = (f"INSERT INTO cases ({', '.join(CASE_COLUMNS)}) VALUES ({', '.join('?' for _ in CASE_COLUMNS)}) "
              f"ON CONFLICT (id) DO UPDATE SET {', '.join(f'{c} = excluded.{c}' for c in CASE_COLUMNS if c != 'id')}, "
              "attempts = cases.attempts + 1")
#: JSON columns decoded by :meth:`ResultStore.rows`.
_JSON_COLUMNS = ("params", "eigenvalues", "design")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS cases (
    id TEXT PRIMARY KEY,          -- graspopt.study.case_id: sha1 of the canonical values and mode, 16 hex
    case_index INTEGER,           -- position in the plan of the run that stored it
    params TEXT NOT NULL,         -- JSON: key path -> value
    mode TEXT NOT NULL,           -- rolling | sliding | as_given
    status TEXT NOT NULL,         -- graspopt.conventions.Status: optimal|acceptable|...|invalid|failed
    success INTEGER,              -- 1 when the solve succeeded (graspopt.result.SolveResult.success)
    stable INTEGER,               -- 1 when the returned grasp is a stable equilibrium (SolveResult.stable)
    min_eigenvalue REAL,          -- N/m, lambda_min of D H D at the solution (NULL without a point)
    worst_case_min_eigenvalue REAL, -- N/m, guaranteed worst case over the [robust] box (NULL: not robust)
    force_closure INTEGER,        -- 1 when the design is in force closure (graspopt.quality.grasp_quality)
    epsilon_l1 REAL,              -- Ferrari-Canny Q1 of the design (dimensionless; 0 without force closure)
    epsilon_linf REAL,            -- Q-infinity of the design (dimensionless; 0 without force closure)
    eigenvalues TEXT,             -- JSON: ascending eigenvalues of D H D (N/m)
    design TEXT,                  -- JSON: key path of each free design variable -> its value (SI units)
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
#: Columns added after schema version 1, with their SQL type (added to an older database when opened).
_ADDED_COLUMNS = {"stable": "INTEGER", "eigenvalues": "TEXT", "design": "TEXT", "worst_case_min_eigenvalue": "REAL",
                  "force_closure": "INTEGER", "epsilon_l1": "REAL", "epsilon_linf": "REAL"}
_TABLES = {"meta", "cases", "runs"}


_VERSIONS: dict[str, str | None] = {}


def process_versions() -> dict[str, str | None]:
    """:func:`graspopt.results_io.versions` read once per process (a copy; reading the installed packages'
    metadata takes ~25 ms, which a notebook running study after study would pay for each)."""
    if not _VERSIONS:
        _VERSIONS.update(versions())
    return dict(_VERSIONS)


def now_iso() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def unreadable(path: Path, what: str) -> CorruptStoreError:
    return CorruptStoreError(
        f"{path}: {what}; the study's results cannot be read from it. Move it aside (e.g. mv {path} "
        f"{path}.broken) or run graspopt batch with --fresh (it keeps the file as {path.name}.broken-<time>) to "
        "start the study afresh")


def _has_sqlite_header(path: Path) -> bool:
    with open(path, "rb") as handle:
        return handle.read(16) == b"SQLite format 3\x00"


class ResultStore:
    """The SQLite results database of a study (WAL journal). Only the coordinating process writes to it.

    Tables: ``cases`` (one row per case, see the schema in this module), ``meta`` (key -> JSON: problem, study,
    fingerprint, versions, seeds, created) and ``runs`` (one row per run: backend, counts, outcome). Opening an
    existing file checks that it is a readable study database (:class:`CorruptStoreError` otherwise).
    """

    def __init__(self, path: str | os.PathLike, *, readonly: bool = False):
        self.path = Path(path)
        exists = self.path.exists()
        if exists and not self.path.is_file():
            raise BatchError(f"{self.path}: not a file (a results database is a regular file)")
        if readonly and not exists:
            raise BatchError(f"{self.path}: no results database there")
        if exists:
            self._check_file()
        if not readonly:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        sides = [self.path.with_name(self.path.name + suffix) for suffix in ("-wal", "-shm")]
        created = [side for side in sides if not side.exists()]  # removed again if the file is refused
        target = f"{self.path.resolve().as_uri()}?mode=ro" if readonly else str(self.path)
        try:
            self.conn = sqlite3.connect(target, uri=readonly, timeout=30, isolation_level=None)
        except sqlite3.Error as exc:
            raise BatchError(f"{self.path}: cannot open the results database: {exc}") from None
        try:
            if exists:
                self._check_contents()
            if not readonly:
                self.conn.execute("PRAGMA journal_mode=WAL")
                self.conn.execute("PRAGMA synchronous=NORMAL")  # WAL + NORMAL: a committed case survives a kill
                self.conn.executescript(_SCHEMA)
                self._add_columns()
        except (sqlite3.DatabaseError, UnicodeDecodeError, CorruptStoreError) as exc:
            self.conn.close()
            for side in created:  # the empty journal files this connection made next to a refused file
                if side.is_file() and side.stat().st_size == 0 or side.name.endswith("-shm"):
                    side.unlink(missing_ok=True)
            if isinstance(exc, CorruptStoreError):
                raise
            raise unreadable(self.path, f"the database is damaged ({exc})") from None
        except BaseException:
            self.conn.close()
            raise

    def _check_file(self) -> None:
        try:
            size = self.path.stat().st_size
            header = _has_sqlite_header(self.path) if size else False
        except OSError as exc:
            raise BatchError(f"{self.path}: cannot read the results database: {exc.strerror}") from None
        if size == 0:
            raise unreadable(self.path, "the file is empty (0 bytes), not a results database")
        if not header:
            raise unreadable(self.path, "not an SQLite database (its header is not 'SQLite format 3')")

    def _check_contents(self) -> None:
        """Every page readable (``PRAGMA quick_check``) and the study's tables present."""
        problems = [r[0] for r in self.conn.execute("PRAGMA quick_check")]
        if problems != ["ok"]:
            raise unreadable(self.path, f"the database is damaged ({'; '.join(problems[:3])})")
        tables = {r[0] for r in self.conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if not _TABLES <= tables:
            raise unreadable(self.path, "an SQLite database without the tables of a graspopt study "
                                         f"(missing: {', '.join(sorted(_TABLES - tables))})")

    def _add_columns(self) -> None:
        have = {r[1] for r in self.conn.execute("PRAGMA table_info(cases)")}
        for name, kind in _ADDED_COLUMNS.items():
            if name not in have:
                self.conn.execute(f"ALTER TABLE cases ADD COLUMN {name} {kind}")

    def close(self) -> None:
        """Close the database connection (the store can no longer be read or written)."""
        self.conn.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- meta
    def meta(self) -> dict[str, Any]:
        """The ``meta`` table, values decoded from JSON."""
        with self._reading():
            return {k: json.loads(v) for k, v in self.conn.execute("SELECT key, value FROM meta")}

    @contextlib.contextmanager
    def _reading(self):
        """Damage that ``quick_check`` does not see (a record's bytes) surfaces when a value is read or decoded."""
        try:
            yield
        except (sqlite3.DatabaseError, ValueError, TypeError) as exc:  # JSONDecodeError, UnicodeDecodeError
            raise unreadable(self.path, f"a stored value cannot be read ({type(exc).__name__}: {exc})") from None

    def set_meta(self, values: Mapping[str, Any]) -> None:
        """Insert or replace ``meta`` entries (JSON values), in one transaction."""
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
                "or run with --fresh to start afresh (the old database is kept under another name)")
        update = {"study": plan.study.to_dict(), "study_name": plan.study.name, "updated": now_iso(),
                  "schema_version": SCHEMA_VERSION}
        if not meta:
            update.update(
                fingerprint=fingerprint, problem=plan.problem, source=plan.source,
                multistart=plan.study.multistart, sampling_seed=plan.study.seed, solver_seed=plan.base.solver.seed,
                versions=process_versions(), created=now_iso())
        self.set_meta(update)

    # ---- cases
    def statuses(self) -> dict[str, str]:
        """Case id -> stored status."""
        with self._reading():
            return dict(self.conn.execute("SELECT id, status FROM cases"))

    def write(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Insert or replace (a re-run failed case: attempts + 1) case rows, in one transaction."""
        if not rows:
            return
        values = [tuple(map(row.get, CASE_COLUMNS)) for row in rows]
        try:
            with self._transaction():
                self.conn.executemany(_WRITE_SQL, values)  # one statement, compiled once per connection
        except sqlite3.DatabaseError as exc:  # damage found only now, a full disk, an I/O error: the run stops
            if isinstance(exc, sqlite3.OperationalError):
                raise BatchError(f"{self.path}: cannot store results: {exc} (the cases stored so far are kept)",
                                 exit_status=1) from None
            raise unreadable(self.path, f"the database is damaged ({exc})") from None

    def rows(self, *, with_result: bool = False) -> list[dict[str, Any]]:
        """Every stored case in plan order: the ``cases`` columns, with ``params`` (key path -> value),
        ``design`` (key path of each free design variable -> value) and ``eigenvalues`` decoded from JSON;
        ``result`` (the solve's JSON text) only with ``with_result``. A column that an older database opened
        read-only lacks is None in every row."""
        columns = [c for c in (*CASE_COLUMNS, "attempts") if with_result or c != "result"]
        out = []
        with self._reading():
            have = {r[1] for r in self.conn.execute("PRAGMA table_info(cases)")}
            missing = {c: None for c in columns if c not in have}  # an older database opened read-only
            present = [c for c in columns if c in have]
            for values in self.conn.execute(f"SELECT {', '.join(present)} FROM cases ORDER BY case_index, id"):
                row = {**missing, **dict(zip(present, values, strict=True))}
                row = {c: row[c] for c in columns}
                for name in _JSON_COLUMNS:
                    if row[name] is not None:
                        row[name] = json.loads(row[name])
                kinds = {"params": (dict,), "design": (dict, type(None)), "eigenvalues": (list, type(None))}
                for name, allowed in kinds.items():
                    if not isinstance(row[name], allowed):
                        raise ValueError(f"case {row['id']!r}: {name} is not a JSON {allowed[0].__name__}")
                out.append(row)
        return out

    # ---- runs
    def begin_run(self, info: Mapping[str, Any]) -> int:
        """Record the start of a run (outcome 'running'); returns its id."""
        with self._transaction():
            cursor = self.conn.execute(
                "INSERT INTO runs (started_at, pid, host, argv, backend, workers, chunk_size, planned, pending, "
                "outcome) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'running')",
                (now_iso(), os.getpid(), socket.gethostname(), json.dumps(list(sys.argv)), info.get("backend"),
                 info.get("workers"), info.get("chunk_size"), info.get("planned"), info.get("pending")))
        return int(cursor.lastrowid)

    def checkpoint(self) -> bool:
        """Copy the write-ahead journal into the database file now (``PRAGMA wal_checkpoint(PASSIVE)``: a reader
        in the way is not waited for), so that closing the store has little left to copy. True when it ran; an
        error is left to the next write or the close."""
        try:
            self.conn.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchall()
        except sqlite3.Error:
            return False
        return True

    def end_run(self, run_id: int, *, stored: int, failed: int, outcome: str) -> None:
        """Record the end of a run (completed, interrupted or crashed)."""
        with self._transaction():
            self.conn.execute("UPDATE runs SET finished_at = ?, stored = ?, failed = ?, outcome = ? WHERE id = ?",
                              (now_iso(), stored, failed, outcome, run_id))

    @contextlib.contextmanager
    def _transaction(self):
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        self.conn.execute("COMMIT")


def database_path(db_or_dir: str | os.PathLike) -> Path:
    """``study.sqlite`` itself, or the one in a study's folder; :class:`BatchError` when there is none."""
    path = Path(db_or_dir)
    if path.is_dir():
        path = path / DATABASE_NAME
    if not path.is_file():
        raise BatchError(f"{db_or_dir}: no results database ({DATABASE_NAME}) there")
    return path


def move_aside(database: str | os.PathLike) -> Path | None:
    """Rename ``database`` (and its ``-wal``/``-shm`` files) to ``<name>.broken-<UTC time>`` so that a new study
    starts there; returns the new name of the database, or None when there was none. Call it under the lock."""
    database = Path(database)
    if not database.exists() and not database.is_symlink():
        return None
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S%fZ")
    target = database.with_name(f"{database.name}.broken-{stamp}")
    for suffix in ("-wal", "-shm"):
        side = database.with_name(database.name + suffix)
        if side.exists():
            os.replace(side, target.with_name(target.name + suffix))
    os.replace(database, target)
    return target


class StudyLock:
    """An exclusive ``flock`` on ``<dir>/study.lock`` held for a run (released when the process ends, however)."""

    def __init__(self, directory: str | os.PathLike):
        self.path = Path(directory) / LOCK_NAME
        self._handle: IO[str] | None = None

    def acquire(self) -> StudyLock:
        """Take the lock, or raise :class:`StudyBusyError` naming the holder."""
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
        handle.write(f"pid {os.getpid()} on {socket.gethostname()} since {now_iso()}\n")
        handle.flush()
        self._handle = handle
        return self

    def release(self) -> None:
        """Drop the lock."""
        if self._handle is not None:
            self._handle.close()  # closing the file drops the flock
            self._handle = None

    def __enter__(self) -> StudyLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
