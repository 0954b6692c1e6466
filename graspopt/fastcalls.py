"""Fast numeric calls of the solve loop: the same computations as their public counterparts, without the
wrappers that cost more than the work on 3x3 matrices and 40-entry vectors (measured in docs/performance.md,
"Python overhead per call"; each is checked bit for bit against its counterpart in tests/test_overhead.py and
tests/test_buffers.py).

- :func:`eigvalsh`, :func:`cholesky`, :func:`lstsq`: numpy's LAPACK gufuncs called directly; any failure goes
  through ``np.linalg`` for its error. (The eigenvectors of ``D H D`` come from :mod:`graspopt.eigen`.)
- :func:`dm_values`, :func:`dm_matrix`: a dense CasADi DM as a float array.
- :class:`Buffered`: a CasADi Function evaluated on bound numpy arrays (``Function.buffer``).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["eigvalsh", "cholesky", "lstsq", "dm_values", "dm_matrix", "Buffered"]

try:  # numpy's LAPACK gufuncs, called by np.linalg.eigvalsh after argument checks that cost more than them
    from numpy.linalg import _umath_linalg as _LAPACK
except ImportError:  # pragma: no cover - numpy without the private module: the public functions
    _LAPACK = None


def eigvalsh(M: np.ndarray) -> np.ndarray:
    """``np.linalg.eigvalsh(M)`` (ascending) of a finite symmetric float matrix: the same LAPACK routine without
    numpy's wrapper; a failure goes through the wrapper for its error."""
    if _LAPACK is not None:
        try:
            w = _LAPACK.eigvalsh_lo(M, signature="d->d")
        except (RuntimeWarning, TypeError, ValueError):
            w = None
        if w is not None and np.isfinite(w).all():
            return w
    return np.linalg.eigvalsh(M)


def cholesky(A: np.ndarray) -> np.ndarray:
    """``np.linalg.cholesky(A)`` of a float matrix (see :func:`eigvalsh`): LinAlgError when A is not positive
    definite."""
    if _LAPACK is not None:
        try:
            L = _LAPACK.cholesky_lo(A, signature="d->d")
        except (RuntimeWarning, TypeError, ValueError):
            L = None
        if L is not None and np.isfinite(L).all():
            return L
    return np.linalg.cholesky(A)


_EPS = np.finfo(float).eps


def lstsq(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.lstsq(A, b, rcond=None)[0]`` for a float matrix and vector: the same LAPACK call (and rcond)
    without numpy's wrapper; a failure goes through the wrapper for its error."""
    if _LAPACK is not None and A.ndim == 2 and A.shape[0] > 0 and A.shape[1] > 0:
        m, n = A.shape
        try:
            x = _LAPACK.lstsq(A, b[:, np.newaxis], _EPS * max(n, m), signature="ddd->ddid")[0]
        except (RuntimeWarning, TypeError, ValueError):
            x = None
        if x is not None and np.isfinite(x).all():
            return x[:, 0].copy()
    return np.linalg.lstsq(A, b, rcond=None)[0]


def dm_values(dm: ca.DM) -> np.ndarray:
    """The entries of a dense column DM as a float array (``np.asarray(dm)`` costs ~5 us, this ~1 us)."""
    if not dm.is_dense():
        return np.asarray(dm.full(), dtype=float).ravel()
    return np.array(dm.nonzeros(), dtype=float)


def dm_matrix(dm: ca.DM) -> np.ndarray:
    """A dense DM as a float array (its nonzeros are column-major)."""
    if not dm.is_dense():
        return np.asarray(dm.full(), dtype=float)
    n, m = dm.shape
    return np.array(dm.nonzeros(), dtype=float).reshape(m, n).T


class Buffered:
    """A CasADi Function evaluated on bound numpy arrays (``Function.buffer``: no DM conversions, ~20 us less per
    call than a DM call and its output conversions; the same numbers, the same routine). ``inputs[name]`` and
    ``outputs[name]`` are the bound arrays (nonzeros, column-major); :meth:`evaluate` returns False when the
    evaluation reports a failure (the caller then repeats the call the ordinary way, for its exception).
    Only for Functions whose inputs and outputs are all dense."""

    __slots__ = ("function", "buffer", "evaluate", "inputs", "outputs")

    def __init__(self, function: ca.Function) -> None:
        self.function = function  # kept alive with its buffer
        fb, evaluate = function.buffer()
        self.inputs = {n: np.zeros(function.nnz_in(i)) for i, n in enumerate(function.name_in())}
        self.outputs = {n: np.zeros(function.nnz_out(i)) for i, n in enumerate(function.name_out())}
        for i, n in enumerate(function.name_in()):
            fb.set_arg(i, memoryview(self.inputs[n]))
        for i, n in enumerate(function.name_out()):
            fb.set_res(i, memoryview(self.outputs[n]))
        self.buffer, self.evaluate = fb, evaluate

    @staticmethod
    def applicable(function) -> bool:
        """True for a real CasADi Function with dense inputs and outputs (anything else: the ordinary call)."""
        return (isinstance(function, ca.Function)
                and all(function.sparsity_in(i).is_dense() for i in range(function.n_in()))
                and all(function.sparsity_out(i).is_dense() for i in range(function.n_out())))

    def __call__(self) -> bool:
        try:
            self.evaluate()
        except SystemError as exc:
            # an exception raised inside the evaluation (a signal handler's, e.g. KeyboardInterrupt on Ctrl-C
            # while IPOPT checks for signals): the DM call reports it as NonIpopt_Exception_Thrown, stop the same way
            if isinstance(exc.__context__, KeyboardInterrupt):
                raise KeyboardInterrupt("a signal interrupted the IPOPT solve") from exc.__context__
            raise
        return self.buffer.ret() == 0
