"""Imported by the local pool's fork server only (:class:`graspopt.study_backends.LocalBackend`): what every worker
needs before its first case, loaded once in the server so that each forked worker starts with it.

The modules a study's row uses (the solve, its result and JSON, the quality columns) and the CasADi plugins the
solve methods open (the ``ipopt`` and ``sqpmethod`` NLP solvers, the ``sqpmethod`` QP solver): loading the plugins
takes a worker ~14 ms of its first case (measured on the flagship), the server ~5 ms once. No solve runs here.

The ``ipopt`` plugin loads CasADi's own OpenBLAS, which starts its thread pool; like numpy's OpenBLAS (already loaded
by the imports) it shuts the pool down before every fork (its ``pthread_atfork`` handler: the server is down to one
thread after forking a worker, checked by hand), so a worker starts single-threaded and builds its pools anew.
"""

from __future__ import annotations

import contextlib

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


load_plugins()
