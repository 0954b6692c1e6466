"""Where the cases of a study run: a local process pool or a Dask distributed cluster.

Both backends send chunks of cases to :func:`graspopt.study_worker.run_chunk` (looked up when a chunk is submitted,
so a test can wrap it with ``monkeypatch``) and report each chunk's outcome as ``("ok", rows)``, ``("died",
message)`` (the worker process died) or ``("error", traceback)``.

- :class:`LocalBackend`: ``concurrent.futures.ProcessPoolExecutor`` (forkserver, or spawn where there is no
  forkserver); a dead worker breaks the pool, so the runner restarts it.
- :class:`DaskBackend`: Dask distributed (``scheduler=ADDRESS`` or a LocalCluster of ``local_workers`` processes;
  optional, ``pip install graspopt[dask]``).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import sys
import threading
import traceback
from collections.abc import Mapping
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import spawn
from typing import Any

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None

from . import study_worker
from .study_store import BatchError

__all__ = ["LocalBackend", "DaskBackend"]


class LocalBackend:
    """A ``ProcessPoolExecutor`` (forkserver or spawn: no fork of a process that may hold CasADi/BLAS threads)."""

    name = "local"
    breaks_all = True  # a dead worker breaks the whole pool

    def __init__(self, workers: int, *, wait: bool = True):
        """Start ``workers`` processes; with ``wait`` (default) return once they all run (:meth:`wait_ready`),
        else at once (call :meth:`wait_ready` before the first :meth:`submit`: the caller does its own set-up
        meanwhile)."""
        self.workers = workers
        methods = multiprocessing.get_all_start_methods()
        self._context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        if self._context.get_start_method() == "forkserver":
            # The fork server imports graspopt (and CasADi, with the solver plugins: graspopt.study_preload) once;
            # every worker forks from it ready to solve. Only effective when this process has not started its fork
            # server yet.
            self._context.set_forkserver_preload(["__main__", "graspopt.study_preload"])
        self._pool: cf.ProcessPoolExecutor | None = None
        self._starting: list[cf.Future] = []
        self._start_error: BaseException | None = None  # a worker died as the pool started: wait_ready raises it
        with _main_path_for_fork_server():
            self._start()
        if wait:
            self.wait_ready()

    def _start(self) -> None:
        """Start the worker processes (one readiness task per worker: the pool starts every process now); see
        :meth:`wait_ready`."""
        self._pool = cf.ProcessPoolExecutor(self.workers, mp_context=self._context,
                                            initializer=study_worker.worker_init, initargs=(os.getpid(),))
        _widen_result_pipe(self._pool)
        try:
            self._starting = [self._pool.submit(study_worker.worker_ready) for _ in range(self.workers)]
        except (BrokenProcessPool, OSError, RuntimeError) as exc:  # reported by wait_ready, waited for or not
            # A worker that died at once breaks the pool while the next one is still being started: its submit
            # then raises BrokenProcessPool, or OSError("handle is closed") when the pool's manager thread has
            # already closed the queues the new process is given, or RuntimeError once the pool is shut down.
            self._start_error = exc

    def wait_ready(self) -> None:
        """Wait until every worker process has started. A worker that cannot even start (an unimportable __main__,
        e.g. ``python - < script``; a broken install) would otherwise fail every case one after the other: a
        :class:`BatchError` with a message instead (the pool is gone)."""
        starting, self._starting = self._starting, []
        error, self._start_error = self._start_error, None
        if error is not None:
            self._not_started(error)
        try:
            for future in starting:
                future.result(timeout=300)
        except (BrokenProcessPool, cf.TimeoutError) as exc:
            self._not_started(exc)

    def _not_started(self, exc: BaseException) -> None:
        self._shutdown(kill=True)
        raise BatchError(
            f"the worker processes could not start ({type(exc).__name__}: {exc}); see the messages above. A script "
            "that calls run_study must do so under if __name__ == '__main__': (the workers are started with "
            f"{self._context.get_start_method()!r})", exit_status=1) from None

    def describe(self) -> str:
        return f"local process pool, {self.workers} worker{'s' if self.workers != 1 else ''}"

    def submit(self, context, cases):
        return self._pool.submit(study_worker.run_chunk, context, cases)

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
        self.wait_ready()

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

    def close_later(self):
        """Start closing the pool (the workers finish and exit) in a background thread, and return the function that
        waits for it: the caller closes its own files meanwhile (a worker process takes ~5 ms to exit)."""
        closing = threading.Thread(target=self._shutdown, kwargs={"kill": False}, name="graspopt-pool-close",
                                   daemon=True)
        closing.start()
        return closing.join


@contextlib.contextmanager
def _main_path_for_fork_server():
    """While the pool starts (and with it the fork server, if this process has not started it yet): the main
    script's path in ``$GRASPOPT_FORKSERVER_MAIN``, for :func:`graspopt.study_preload.import_main`
    (multiprocessing's own preparation data, ``init_main_from_path``). The environment is restored afterwards."""
    try:
        path = spawn.get_preparation_data("graspopt").get("init_main_from_path")
    except Exception:  # noqa: BLE001 - no preparation data: the workers import the script themselves
        path = None
    saved = dict(os.environ)
    if path:
        os.environ[study_worker.FORKSERVER_MAIN_VARIABLE] = path
    try:
        yield
    finally:
        _restore_environ(saved)


def _widen_result_pipe(pool: cf.ProcessPoolExecutor) -> None:
    """Give the pool's result pipe 1 MiB (Linux ``F_SETPIPE_SZ``; the default 64 KiB holds about a fifth of a
    32-case flagship chunk's rows, ~285 kB pickled). A worker then hands its chunk's rows over in one write and goes
    on with its next chunk, instead of waiting for this process to read them 64 KiB at a time (the write: 0.14 ms
    instead of 0.46, measured in isolation). Where the platform, or the private attribute of the pool's queue, is
    not there: nothing changes."""
    set_size = getattr(fcntl, "F_SETPIPE_SZ", 1031) if fcntl is not None and sys.platform == "linux" else None
    if set_size is None:
        return
    with contextlib.suppress(Exception):
        queue = pool._result_queue  # noqa: SLF001 - a multiprocessing.SimpleQueue: one pipe
        fcntl.fcntl(queue._writer.fileno(), set_size, _RESULT_PIPE_BYTES)  # noqa: SLF001


#: The size asked for the local pool's result pipe (bytes): Linux's default limit for an unprivileged process.
_RESULT_PIPE_BYTES = 1 << 20


def _restore_environ(saved: Mapping[str, str]) -> None:
    for key in [k for k in os.environ if k not in saved]:
        del os.environ[key]
    for key, value in saved.items():
        if os.environ.get(key) != value:
            os.environ[key] = value


class DaskBackend:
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
            self.probe = self.client.submit(study_worker.worker_probe, pure=False).result(timeout=120)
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
                                                               host="127.0.0.1", dashboard_address=":0")
        finally:
            self._saved_environ = saved
            _restore_environ(saved)  # the nannies set OMP_NUM_THREADS & co. in this process's environment

    def describe(self) -> str:
        return f"{self.where}, {self.workers} worker thread{'s' if self.workers != 1 else ''}"

    def submit(self, context, cases):
        if self._context_future is None or self._context_future[0] is not context:
            self._context_future = (context, self.client.scatter(context, broadcast=True, hash=False))
        return self.client.submit(study_worker.run_chunk, self._context_future[1], list(cases), pure=False)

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

    def wait_ready(self) -> None:
        """The workers are connected when the backend is made (nothing to wait for)."""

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
