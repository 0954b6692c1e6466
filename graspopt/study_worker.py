"""The worker side of a study: solve a chunk of cases and return one row per case (never raises for a case).

Each worker process keeps one :class:`graspopt.optimize.GraspOptimizer` per problem structure (a worker-global
cache), so the NLP is built once per worker and structure and re-solved case after case with new parameter values.
A case whose own input is rejected by the problem-file reader is ``invalid`` (finished); anything else that raises
is ``failed`` with its traceback (re-run with ``retry_failed``).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import pickle
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Mapping, Sequence
from typing import Any

import orjson

from .conventions import Status, is_success
from .keypaths import format_path
from .problem_file import ProblemFileError
from .study import Case, base_scan_clean, case_problem, case_reader

__all__ = ["run_chunk", "run_case", "design_values", "design_key_path", "quality_values", "solve_case_problem",
           "begin_case_problem"]

#: Worker-global cache: problem structure key -> GraspOptimizer (built once per worker process and structure).
#: The environment variable that gives the local pool's fork server the coordinator's main script (see
#: :func:`graspopt.study_preload.import_main`).
FORKSERVER_MAIN_VARIABLE = "GRASPOPT_FORKSERVER_MAIN"

_OPTIMIZERS: dict[Any, Any] = {}
_MAX_OPTIMIZERS = 32
#: The design quantities of a finger, in column order, and whether each is a vector.
_DESIGN_FIELDS = (("location", False), ("stiffness", True), ("force", True), ("stiffness_angle", False))


def worker_init(coordinator: int | None = None) -> None:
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


def worker_ready() -> int:
    """A no-op task that makes the pool start a worker process."""
    return os.getpid()


_WORKER_NAME: tuple[int, str] | None = None


def worker_name() -> str:
    """``host:pid`` of this process (computed once per process: a forked child has its own pid)."""
    global _WORKER_NAME
    pid = os.getpid()
    if _WORKER_NAME is None or _WORKER_NAME[0] != pid:
        _WORKER_NAME = (pid, f"{socket.gethostname()}:{pid}")
    return _WORKER_NAME[1]


def worker_probe() -> dict[str, Any]:
    """Run on a Dask worker before a study: can it import graspopt's optimizer, and which versions does it have."""
    from . import optimize  # noqa: F401 - the import is the check
    from .results_io import versions

    found = versions()
    return {"graspopt": found.get("graspopt"), "casadi": found.get("casadi"), "worker": worker_name(),
            "python": sys.version.split()[0]}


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


class _SolvedInOneStep:
    """A solve in the phases of :class:`graspopt.optimize.PendingSolve` that runs whole in :meth:`search`
    (``solve``: a function of no arguments that returns the :class:`SolveResult`)."""

    __slots__ = ("_solve", "_result")

    def __init__(self, solve):
        self._solve, self._result = solve, None

    def search(self) -> None:
        if self._result is None:
            self._result = self._solve()

    def result(self):
        self.search()
        return self._result


def begin_case_problem(problem, multistart: int | None):
    """:func:`solve_case_problem` in phases: ``(pending, build time in s)``, ``pending.search()`` running the
    search and ``pending.result()`` returning the :class:`SolveResult` (:class:`graspopt.optimize.PendingSolve`;
    a chunk runs each phase for all its cases in turn, the same code case after case with warm CPU caches). A
    problem with a ``[robust]`` table goes through the dispatcher :func:`graspopt.solving.solve` (the worst-case
    design of :mod:`graspopt.robust`, its NLP built per case: its build time is in the result's timings, 0 here),
    whole in its search phase; any other through the worker's cached optimizer."""
    if getattr(problem, "robust", None) is not None:
        from .solving import solve

        return _SolvedInOneStep(lambda: solve(problem, multistart=multistart)), 0.0
    opt, build_time = _optimizer_for(problem)
    return opt.begin(problem, multistart=multistart), build_time


def solve_case_problem(problem, multistart: int | None):
    """Solve one case's problem (:func:`begin_case_problem`, every phase at once): ``(SolveResult, build time in
    s)``."""
    pending, build_time = begin_case_problem(problem, multistart)
    return pending.result(), build_time


def quality_values(result) -> dict[str, Any]:
    """``force_closure`` (0/1), ``epsilon_l1`` and ``epsilon_linf`` (dimensionless) of the returned design
    (:func:`graspopt.quality.grasp_quality` with each contact's own friction coefficient, a sliding contact
    contributing its normal only, and the result's L_c), as :func:`graspopt.analysis.analyze` reports them; all
    None without contacts or when a rolling contact's friction coefficient is unknown."""
    from .quality import grasp_quality

    empty = {"force_closure": None, "epsilon_l1": None, "epsilon_linf": None}
    contacts = result.contacts
    if not contacts or any(c.friction is None and c.mode != "sliding" for c in contacts):
        return empty
    quality = grasp_quality(contacts, [c.friction or 0.0 for c in contacts],
                            characteristic_length=result.characteristic_length)
    return {"force_closure": int(bool(quality.force_closure)), "epsilon_l1": _finite_or_none(quality.epsilon_l1),
            "epsilon_linf": _finite_or_none(quality.epsilon_linf)}


def _robust_value(result) -> float | None:
    robust = getattr(result, "robust", None)
    return None if robust is None else _finite_or_none(robust.worst_case_min_eigenvalue)


@functools.lru_cache(maxsize=1024)
def design_key_path(finger: int, name: str, component: int | None = None) -> str:
    """``fingers[k].name`` or ``fingers[k].name[i]`` (0-based), the spelling of the problem files
    (:func:`graspopt.keypaths.format_path`; cached: the same few paths for every case of a study)."""
    return format_path("fingers", finger, name, *(() if component is None else (component,)))


def design_values(result) -> dict[str, float]:
    """Key path -> value (SI units: location as the shape's parameter, N/m, N, rad) of every free design
    component of a solve result, in finger order; empty without contacts. A component is free when its bounds
    differ; f_y of a sliding finger is held at 0 (eq. (19)) and is not a design variable."""
    out: dict[str, float] = {}
    if not result.contacts:
        return out
    for k, (spec, contact) in enumerate(zip(result.problem.fingers, result.contacts, strict=True)):
        values = {"location": (result.locations[k],), "stiffness": tuple(contact.stiffness),
                  "force": tuple(contact.force), "stiffness_angle": (contact.stiffness_angle,)}
        for name, vector in _DESIGN_FIELDS:
            var = getattr(spec, name)
            if var is None or not var.is_free:
                continue
            for i, (lo, hi) in enumerate(zip(var.lower, var.upper, strict=True)):
                if hi <= lo or (name == "force" and i == 1 and contact.mode == "sliding"):
                    continue
                value = values[name][i]
                out[design_key_path(k, name, i if vector else None)] = None if value is None else float(value)
    return out


def _finite_or_none(value: Any) -> float | None:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _json(data: Any) -> str:
    """Compact JSON of a row value. orjson: ~30x faster than ``json.dumps`` on a result (0.01 ms against 0.2-0.4
    ms, ~3 % of a flagship case); it writes null for a non-finite float, which ``SolveResult.to_dict`` has
    already turned into None or "inf" (and problem files refuse). Other types go through ``json_ready``."""
    try:
        return orjson.dumps(data, option=orjson.OPT_SERIALIZE_NUMPY).decode()
    except TypeError:
        from .results_io import json_ready

        return json.dumps(json_ready(data), separators=(",", ":"), allow_nan=False)


#: The row keys of a case's result, dropped when a later step fails (the row of a failed case has none of them).
_RESULT_KEYS = ("stable", "min_eigenvalue", "worst_case_min_eigenvalue", "force_closure", "epsilon_l1", "epsilon_linf",
                "eigenvalues", "design", "result")


class _CaseRun:
    """One case on its way through the worker's steps (problem and search, result, row): its row, the wall and CPU
    time of its steps so far, and what a step hands to the next. ``done``: the row is final (an invalid or failed
    case), later steps are skipped."""

    __slots__ = ("row", "wall", "cpu", "pending", "result", "done")

    def __init__(self, case: Mapping[str, Any]):
        self.row: dict[str, Any] = {"id": case["id"], "worker": worker_name(), "started_at": time.time(),
                                    "build_time": 0.0}
        self.wall = self.cpu = 0.0
        self.pending = self.result = None
        self.done = False

    def step(self, fn, *args) -> None:
        """Run ``fn(self, *args)`` unless the row is final, timed; an exception makes the case "failed" with its
        traceback (never raised: the chunk goes on)."""
        if self.done:
            return
        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            fn(self, *args)
        except Exception as exc:  # noqa: BLE001 - a failing case is recorded with its traceback, the study goes on
            for key in _RESULT_KEYS:
                self.row.pop(key, None)
            self.row.update(status=Status.FAILED.value, success=0,
                            error="".join(traceback.format_exception(exc)).strip())
            self.done = True
        finally:
            self.wall += time.perf_counter() - t0
            self.cpu += time.thread_time() - c0

    def close(self) -> dict[str, Any]:
        """The finished row, with the case's time (s; its steps' wall time), CPU time and end time."""
        row = self.row
        row["case_time"] = self.wall
        # CPU time of this thread (s; not a column): what the runner sizes its chunks by, the same on a loaded machine
        row["cpu_time"] = self.cpu
        row["finished_at"] = time.time()
        return row


def _begin_step(run: _CaseRun, context, case, base_scanned, reader, begin) -> None:
    """The case's problem (an invalid one ends the case) and its solve set up (``begin``)."""
    try:
        problem = case_problem(context["problem"], Case(case["id"], case["index"], case["params"], case["mode"]),
                               source=context.get("source"), default_name=context.get("default_name", "problem"),
                               base_scanned=base_scanned, reader=reader)
    except ProblemFileError as exc:  # this combination of values is not a valid problem: a finished case
        run.row.update(status=Status.INVALID.value, success=0, stable=0, error=str(exc))
        run.done = True
        return
    run.pending, run.row["build_time"] = begin(problem, context.get("multistart"))


def _search_step(run: _CaseRun) -> None:
    run.pending.search()


def _result_step(run: _CaseRun) -> None:
    run.result, run.pending = run.pending.result(), None


def _row_step(run: _CaseRun) -> None:
    """The row's columns from the case's result."""
    result, run.result = run.result, None
    ms = result.multistart
    good = [v for v, s in zip(ms.values, ms.statuses, strict=True) if is_success(s) and math.isfinite(v)]
    data = result.to_dict()  # its "success" and "stable" are the result's (computed once, not twice)
    run.row.update(
        status=str(Status(result.status).value),
        success=int(bool(data["success"] if "success" in data else result.success)),
        stable=int(bool(data["stable"] if "stable" in data else result.stable)),
        min_eigenvalue=_finite_or_none(result.min_eigenvalue),
        worst_case_min_eigenvalue=_robust_value(result),
        **quality_values(result),
        eigenvalues=_json([_finite_or_none(v) for v in result.eigenvalues]),
        design=_json(design_values(result)),
        n_starts=int(ms.n_starts),
        n_reached_best=int(ms.n_reached_best),
        starts_min=min(good) if good else None,
        starts_max=max(good) if good else None,
        solve_time=_finite_or_none(result.timings.get("total", result.timings.get("solve"))),
        result=_json(data),
        error=None if result.success else (result.diagnosis or result.message or None),
    )


def _solved_at_once(problem, multistart):
    """:func:`solve_case_problem` in the shape of :func:`begin_case_problem` (the case solved in its first step)."""
    result, build_time = solve_case_problem(problem, multistart)
    return _SolvedInOneStep(lambda: result), build_time


def _run_cases(context: Mapping[str, Any], cases: Sequence[Mapping[str, Any]], *, base_scanned: bool, reader: Any,
               begin) -> list[dict[str, Any]]:
    """Each step for every case in turn: every problem and set-up, every search, every result, then every row (the
    same Python code case after case, with warm CPU caches: after an IPOPT call it costs up to 3x more)."""
    runs = []
    for case in cases:
        runs.append(run := _CaseRun(case))
        run.step(_begin_step, context, case, base_scanned, reader, begin)
    for run in runs:
        run.step(_search_step)
    for run in runs:
        run.step(_result_step)
    for run in runs:
        run.step(_row_step)
    return [run.close() for run in runs]


def run_case(context: Mapping[str, Any], case: Mapping[str, Any], *, base_scanned: bool = False,
             reader: Any = None) -> dict[str, Any]:
    """Solve one case (a dict with id, index, params, mode) of the study ``context`` (raw problem, source,
    default_name, multistart) by :func:`solve_case_problem`; its result row. Never raises for the case (``failed``
    with the traceback). ``base_scanned``, ``reader``: see :func:`graspopt.study.case_problem`."""
    return _run_cases(context, [case], base_scanned=base_scanned, reader=reader, begin=_solved_at_once)[0]


#: Worker-global cache: digest of (raw problem, source, default_name) -> its CaseReader (or None), the few last.
_READERS: dict[bytes, Any] = {}
_MAX_READERS = 4


def chunk_reader(context: Mapping[str, Any]):
    """The :class:`graspopt.problem_cases.CaseReader` of the study ``context``'s raw problem (None when it is not a
    valid problem by itself), cached per worker under the SHA-1 of the pickled (problem, source, default_name): a
    chunk's context arrives as a new copy, and equal pickles are equal dicts, types included."""
    problem, source, default_name = context.get("problem"), context.get("source"), context.get("default_name",
                                                                                               "problem")
    try:
        key = hashlib.sha1(pickle.dumps((problem, source, default_name), protocol=pickle.HIGHEST_PROTOCOL)).digest()
    except Exception:  # noqa: BLE001 - an unpicklable context: no cache, a reader of its own
        key = None
    if key is not None and key in _READERS:
        return _READERS[key]
    reader = case_reader(problem, source=source, default_name=default_name)
    if key is not None:
        if len(_READERS) >= _MAX_READERS:
            _READERS.pop(next(iter(_READERS)))
        _READERS[key] = reader
    return reader


def run_chunk(context: Mapping[str, Any], cases: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Worker entry point: one result row per case, the rows of :func:`run_case` (its times aside), each step run
    for every case in turn: every case's problem and set-up (:func:`begin_case_problem`), every search, every
    result, then every row (see :func:`_run_cases`). The study's raw problem is read once per worker
    (:func:`chunk_reader`: a valid problem is scanned and read once, each case re-reads only what its values
    change), else scanned once for the chunk (:func:`graspopt.study.base_scan_clean`) and each case read in
    full."""
    reader = chunk_reader(context)
    scanned = reader is not None or base_scan_clean(context.get("problem"))
    return _run_cases(context, cases, base_scanned=scanned, reader=reader, begin=begin_case_problem)
