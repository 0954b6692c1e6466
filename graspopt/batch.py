"""Batch studies: the public names of the study layer in one place (a facade; nothing is defined here).

- :mod:`graspopt.study_runner`: :func:`run_study` (run or resume a study), :class:`BatchSummary`;
- :mod:`graspopt.study_store`: :class:`ResultStore` (the SQLite database), :class:`StudyLock`, the errors;
- :mod:`graspopt.study_backends`: the local process pool and Dask;
- :mod:`graspopt.study_worker`: :func:`run_chunk` (the worker side);
- :mod:`graspopt.study_export`: :func:`export_csv`, :func:`sweep_series` (1-D), :func:`sweep_grid` (2-D).

The commands ``graspopt batch`` and ``graspopt export`` are in :mod:`graspopt.cli_study`; see docs/batch.md.
"""

from __future__ import annotations

from .conventions import Status
from .study_export import SweepGrid, export_csv, export_rows, sweep_grid, sweep_series, user_float
from .study_runner import BatchSummary, run_study
from .study_store import (
    DATABASE_NAME,
    LOCK_NAME,
    BatchError,
    CorruptStoreError,
    ResultStore,
    StoreMismatchError,
    StudyBusyError,
    StudyLock,
)
from .study_worker import design_values, quality_values, run_chunk

__all__ = [
    "BatchError",
    "StudyBusyError",
    "StoreMismatchError",
    "CorruptStoreError",
    "BatchSummary",
    "ResultStore",
    "StudyLock",
    "run_study",
    "run_chunk",
    "design_values",
    "quality_values",
    "export_csv",
    "export_rows",
    "sweep_series",
    "sweep_grid",
    "SweepGrid",
    "user_float",
    "DATABASE_NAME",
    "LOCK_NAME",
    "FAILED",
    "INVALID",
    "FINISHED_STATUSES",
]

#: Status of a case whose run raised or whose worker died (re-run with ``retry_failed``).
FAILED = Status.FAILED
#: Status of a case whose own input the problem-file reader rejected (a finished case).
INVALID = Status.INVALID
#: Statuses of finished cases: the solver's vocabulary and "invalid" (every status but "failed").
FINISHED_STATUSES = tuple(s for s in Status if s is not Status.FAILED)
