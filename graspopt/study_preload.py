"""Imported by the local pool's fork server only (:class:`graspopt.study_backends.LocalBackend`): what every worker
needs before its first case, loaded once in the server so that each forked worker starts with it.

The modules a study's row uses (the solve, its result and JSON, the quality columns) and the CasADi plugins the
solve methods open (the ``ipopt`` and ``sqpmethod`` NLP solvers, the ``sqpmethod`` QP solver): loading the plugins
takes a worker ~14 ms of its first case (measured on the flagship), the server ~5 ms once. No solve runs here.

The ``ipopt`` plugin loads CasADi's own OpenBLAS, which starts its thread pool; like numpy's OpenBLAS (already loaded
by the imports) it shuts the pool down before every fork (its ``pthread_atfork`` handler: the server is down to one
thread after forking a worker, checked by hand), so a worker starts single-threaded and builds its pools anew.

So are the modules a worker needs to unpickle its pool's pipes and locks (``multiprocessing.popen_forkserver``,
``multiprocessing.synchronize``: ~1-2 ms of each worker's start otherwise).

The coordinator's main script is imported here too, as ``__mp_main__`` (:func:`import_main`): Python 3.11's fork
server never does it although ``__main__`` is in its preload list, so every worker ran the script again as it
started (~15 ms a worker for the ``graspopt`` command, which imports ``graspopt.cli``).
"""

from __future__ import annotations

import concurrent.futures.process  # noqa: F401 - a worker's loop
import contextlib
import multiprocessing.popen_forkserver  # noqa: F401 - unpickling the pool's pipes and locks in a worker
import multiprocessing.synchronize  # noqa: F401
import os
import sys
import threading
from multiprocessing import process, spawn

import casadi as ca

from . import optimize, quality, result, study_worker  # noqa: F401 - the imports are the point
from .multistart import SQPOptions


def load_plugins() -> None:
    """Load the CasADi solver plugins of graspopt's solve methods (a plugin that is missing is left to the solve,
    which reports it)."""
    for name in ("ipopt", "sqpmethod"):
        with contextlib.suppress(Exception):
            ca.load_nlpsol(name)
    with contextlib.suppress(Exception):
        ca.load_conic(SQPOptions().qpsol)


def import_main() -> None:
    """Import the coordinator's main script (``$GRASPOPT_FORKSERVER_MAIN``, set by the coordinator while the server
    starts) as ``__mp_main__``, as multiprocessing does in a worker that finds ``__main__`` without it: the workers
    forked from here then find it and skip the import. CPython's fork server reads the script's path from a
    ``main_path`` key that its preparation data calls ``init_main_from_path`` (3.11), so it never preloads
    ``__main__`` itself. An import that fails (a script that starts processes at import time, a path that is no
    file) is left to the workers, which then fail as before. As in a worker, the script's code under
    ``if __name__ == "__main__":`` does not run; a script that starts threads as it is imported should start them
    there (a thread in the server when it forks a worker is what the fork server is there to avoid): the server
    says so on stderr when the import leaves more Python threads than it found."""
    path = os.environ.get(study_worker.FORKSERVER_MAIN_VARIABLE)
    if not path or getattr(sys.modules.get("__main__"), "__file__", None) == path:
        return
    current = process.current_process()
    threads = threading.active_count()
    current._inheriting = True  # noqa: SLF001 - starting a process while importing it is an error, as in a worker
    try:
        spawn.import_main_path(path)
    except BaseException:  # noqa: BLE001, S110 - SystemExit included: the workers import it themselves then
        pass
    finally:
        del current._inheriting  # noqa: SLF001
    if threading.active_count() > threads:
        print(f"graspopt: warning: {path} started threads as it was imported; the study's worker processes are "
              "forked from a process that runs them (a thread that holds a lock then can hang a worker): start them "
              "under if __name__ == '__main__':", file=sys.stderr)


load_plugins()
import_main()
