"""Fault injection for the batch tests (not part of graspopt): a wrapper of the worker's chunk function.

:func:`install` replaces ``graspopt.study_worker.run_chunk`` in the coordinating process (with pytest's
``monkeypatch``, or for good in a driver subprocess); the backends look the function up when they submit a chunk,
so the workers receive this wrapper (pickled by reference: the workers import this module from the tests folder,
which is on their ``sys.path``). In the worker, for each case it selects, it sleeps (``slow``), makes the worker
process exit at once (``crash``) or makes the case's solve raise (``fail``, through the worker's
``solve_case_problem``), then runs the case with graspopt's own :func:`graspopt.study_worker.run_case`.

A selector is ``"*"`` (every case), ``{"index": {3, 5}}`` (positions in the plan) or ``{"id": "0123abcd"}`` (a
case id prefix).
"""

from __future__ import annotations

import functools
import os
import time
from typing import Any
from unittest import mock

from graspopt import study_worker


def selected(selector: Any, case: dict) -> bool:
    if selector is None:
        return False
    if selector == "*":
        return True
    if "index" in selector:
        return case["index"] in selector["index"]
    return case["id"].startswith(selector["id"])


def _injected_failure(problem, multistart):
    raise RuntimeError("injected failure (tests/batch_faults.py)")


def faulty_chunk(faults: dict, context, cases):
    rows = []
    for case in cases:
        if selected(faults.get("slow"), case):
            time.sleep(faults.get("seconds", 1.0))
        if selected(faults.get("crash"), case):
            os._exit(70)  # the worker process dies without cleaning up
        if selected(faults.get("fail"), case):
            with mock.patch.object(study_worker, "solve_case_problem", _injected_failure):
                rows.append(study_worker.run_case(context, case))
        else:
            rows.append(study_worker.run_case(context, case))
    return rows


def install(monkeypatch=None, **faults) -> None:
    """Make the workers run :func:`faulty_chunk` with ``faults`` (slow=, crash=, fail= selectors; seconds=)."""
    wrapper = functools.partial(faulty_chunk, faults)
    if monkeypatch is None:
        study_worker.run_chunk = wrapper
    else:
        monkeypatch.setattr(study_worker, "run_chunk", wrapper)


def process_alive(pid: int) -> bool:
    """The process ``pid`` runs (Linux ``/proc``; a zombie, exited but not yet reaped, counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False
