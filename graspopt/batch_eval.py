"""Vectorized evaluation of G, H and the stiffness eigenvalues for many contacts or grasps at once.

For sweeps that need no optimization: the closed forms of :func:`graspopt.mechanics.contact_terms` evaluated
on numpy arrays (the same code the optimizer differentiates), in cache-sized chunks, optionally on several
threads (numpy releases the GIL inside its array loops).

Eigenvalues are those of the scaled stiffness ``D H D``, ``D = diag(1, 1, 1/L_c)`` (N/m), ascending. Methods:

* ``"auto"`` (default): the trigonometric closed form for symmetric 3x3 matrices (Smith 1961), with
  ``np.linalg.eigvalsh`` for the matrices whose eigenvalues are nearly repeated (there the closed form loses
  accuracy, to about sqrt(machine epsilon)); accurate to ~1e-13 relative to the largest |eigenvalue|.
* ``"closed_form"``: the trigonometric form only (fastest; ~1e-8 relative near repeated eigenvalues).
* ``"eigvalsh"``: LAPACK on the (N, 3, 3) stack.
* ``None``: no eigenvalues.

Inputs broadcast like numpy arrays. Entries that do not describe a valid contact (K = kappa_o + kappa_f <= 0,
a stiffness <= 0, f_x >= 0, a sliding contact with f_y != 0 or s'22 <= 0, non-finite values) are marked in the
``valid`` mask instead of raising (a sweep may cross such regions); their values are whatever the formulas give
(possibly inf/NaN). Wrong shapes or types raise :class:`graspopt.model.GraspInputError`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from .conventions import scaling_diagonal
from .mechanics import ContactParameters, contact_terms, load_terms, sliding_margin_terms
from .model import SLIDING_FY_TOLERANCE, Contact, GraspInputError, Load

__all__ = [
    "BatchEvaluation",
    "evaluate_contacts",
    "evaluate_grasps",
    "stack_contacts",
    "stack_grasps",
    "symmetric_eigenvalues_3x3",
    "EIGEN_METHODS",
]

EIGEN_METHODS = ("auto", "closed_form", "eigvalsh", None)

#: contacts per chunk: keeps the ~100 temporaries of contact_terms in the CPU caches
_CHUNK = 16384


@dataclass(frozen=True)
class BatchEvaluation:
    """Result of :func:`evaluate_contacts` / :func:`evaluate_grasps` over a batch of leading shape ``B``.

    Attributes:
        G: (*B, 3) force/moment vector (N, N, N m), eq. (12)/(15)/(21).
        H: (*B, 3, 3) stiffness matrix (N/m, N, N m/rad), eq. (12)/(17)/(22 corrected).
        sliding_margin: (*B,) s'22 (N/m) of eq. (20) for contacts; for grasps (*B, n), per finger.
        characteristic_length: (*B,) L_c (m) used in D = diag(1, 1, 1/L_c).
        eigenvalues: (*B, 3) of D H D, ascending (N/m), or None.
        min_eigenvalue: (*B,) smallest eigenvalue of D H D (N/m), or None.
        valid: (*B,) True where every contact is valid (see module doc).
    """

    G: np.ndarray
    H: np.ndarray
    sliding_margin: np.ndarray
    characteristic_length: np.ndarray
    eigenvalues: np.ndarray | None
    min_eigenvalue: np.ndarray | None
    valid: np.ndarray

    @property
    def scaled_H(self) -> np.ndarray:
        """D H D (N/m), (*B, 3, 3)."""
        d = np.stack(np.broadcast_arrays(*scaling_diagonal(np.asarray(self.characteristic_length, dtype=float))),
                     axis=-1)
        return self.H * d[..., :, None] * d[..., None, :]


def _array(name: str, value: Any, trailing: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise GraspInputError(name, value, "expected an array of real numbers") from None
    if trailing is not None and (arr.ndim == 0 or arr.shape[-1] != trailing):
        raise GraspInputError(name, getattr(value, "shape", value), f"expected a last axis of length {trailing}")
    return arr


def symmetric_eigenvalues_3x3(a, b, c, d, e, f, *, method: str = "auto") -> np.ndarray:
    """Ascending eigenvalues (..., 3) of the symmetric matrices ``[[a, d, e], [d, b, f], [e, f, c]]``.

    ``method``: ``"auto"``, ``"closed_form"`` or ``"eigvalsh"`` (see the module doc).
    """
    if method not in ("auto", "closed_form", "eigvalsh"):
        raise GraspInputError("method", method, "expected 'auto', 'closed_form' or 'eigvalsh'")
    a, b, c, d, e, f = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (a, b, c, d, e, f)))
    if method == "eigvalsh":
        return np.linalg.eigvalsh(_assemble(a, b, c, d, e, f))
    with np.errstate(all="ignore"):
        q = (a + b + c) / 3.0
        aq, bq, cq = a - q, b - q, c - q
        p = np.sqrt((aq * aq + bq * bq + cq * cq + 2.0 * (d * d + e * e + f * f)) / 6.0)
        ip = np.where(p > 0, 1.0 / np.where(p > 0, p, 1.0), 0.0)
        A, B, C, D, E, F = aq * ip, bq * ip, cq * ip, d * ip, e * ip, f * ip
        r = 0.5 * (A * (B * C - F * F) - D * (D * C - F * E) + E * (D * F - B * E))
        r = np.clip(r, -1.0, 1.0)
        phi = np.arccos(r) / 3.0
        hi = q + 2.0 * p * np.cos(phi)
        lo = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
        mid = 3.0 * q - hi - lo
    out = np.stack([lo, mid, hi], axis=-1)
    if method == "auto":
        # near r = +-1 two eigenvalues (nearly) coincide and arccos amplifies rounding: use LAPACK there
        bad = (np.abs(r) > 1.0 - 1e-3) | ~np.isfinite(r)
        if np.any(bad):
            finite = bad & np.isfinite(a) & np.isfinite(b) & np.isfinite(c) & np.isfinite(d) & np.isfinite(e) \
                & np.isfinite(f)
            out[finite] = np.linalg.eigvalsh(_assemble(a[finite], b[finite], c[finite], d[finite], e[finite],
                                                       f[finite]))
    return out


def _assemble(a, b, c, d, e, f) -> np.ndarray:
    """Symmetric (..., 3, 3) from the six entries."""
    out = np.empty(np.shape(a) + (3, 3))
    for (i, j), v in zip(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)), (a, b, c, d, e, f), strict=True):
        out[..., i, j] = v
        if i != j:
            out[..., j, i] = v
    return out


def _contact_chunk(cols: np.ndarray, sliding: np.ndarray, out: np.ndarray) -> None:
    """(11, m) inputs (the :class:`ContactParameters` rows, then the mode) -> ``out`` (10, m): G (3), H upper
    triangle (00, 01, 02, 11, 12, 22), s'22."""
    mode: bool | np.ndarray
    if sliding.all():
        mode = True
    elif not sliding.any():
        mode = False
    else:
        mode = cols[10]  # 0/1 per contact: contact_terms scales the sliding correction by it
    with np.errstate(all="ignore"):
        G, H = contact_terms(*cols[:10], sliding=mode)
        vals = (*G, H[0][0], H[0][1], H[0][2], H[1][1], H[1][2], H[2][2])
        for i, v in enumerate(vals):
            out[i] = v
        if mode is not True and mode is not False:
            # a rolling contact whose s'22 is exactly 0 gets 0/0 from the mixed-mode scaling: redo those
            redo = ~sliding & ~np.all(np.isfinite(out[3:9]), axis=0)
            if redo.any():
                G, H = contact_terms(*cols[:10, redo], sliding=False)
                for i, v in enumerate((*G, H[0][0], H[0][1], H[0][2], H[1][1], H[1][2], H[2][2])):
                    out[i, redo] = v
        v = ContactParameters(*cols[:10])
        out[9] = sliding_margin_terms(v.object_curvature, v.finger_curvature, v.stiffness_x, v.stiffness_y,
                                      v.stiffness_angle, v.force_x)


def _valid(cols: np.ndarray, sliding: np.ndarray, margin: np.ndarray) -> np.ndarray:
    v = ContactParameters(*cols[:10])
    ok = (np.all(np.isfinite(cols[:10]), axis=0) & (v.object_curvature + v.finger_curvature > 0)
          & (v.stiffness_x > 0) & (v.stiffness_y > 0) & (v.force_x < 0))
    slide_ok = (np.abs(v.force_y) <= SLIDING_FY_TOLERANCE * np.maximum(1.0, np.abs(v.force_x))) & (margin > 0)
    return ok & (~sliding | slide_ok)


def _run_chunks(cols: np.ndarray, sliding: np.ndarray, workers: int, chunk: int) -> np.ndarray:
    m = cols.shape[1]
    out = np.empty((10, m))
    bounds = [(i, min(i + chunk, m)) for i in range(0, m, chunk)]

    def work(span):
        i, j = span
        _contact_chunk(cols[:, i:j], sliding[i:j], out[:, i:j])

    if workers > 1 and len(bounds) > 1:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(work, bounds))
    else:
        for span in bounds:
            work(span)
    return out


def _contact_columns(position, angle, object_curvature, finger_curvature, stiffness, force, stiffness_angle,
                     sliding):
    position = _array("position", position, 2)
    stiffness = _array("stiffness", stiffness, 2)
    force = _array("force", force, 2)
    scalars = [_array(n, v) for n, v in (("angle", angle), ("object_curvature", object_curvature),
                                          ("finger_curvature", finger_curvature),
                                          ("stiffness_angle", stiffness_angle))]
    sliding = np.asarray(sliding)
    if sliding.dtype.kind not in "bif":
        raise GraspInputError("sliding", sliding, "expected booleans (True = sliding contact)")
    fields = [*ContactParameters(position[..., 0], position[..., 1], scalars[0], scalars[1], scalars[2],
                                 stiffness[..., 0], stiffness[..., 1], scalars[3], force[..., 0], force[..., 1]),
              sliding.astype(float)]
    try:
        fields = np.broadcast_arrays(*fields)
    except ValueError:
        shapes = {n: np.shape(v) for n, v in zip(
            ("position", "angle", "object_curvature", "finger_curvature", "stiffness", "stiffness_angle", "force",
             "sliding"), (position, *scalars[:3], stiffness, scalars[3], force, sliding), strict=True)}
        raise GraspInputError("arrays", shapes, "the inputs do not broadcast to one batch shape") from None
    shape = fields[0].shape
    cols = np.empty((11, int(np.prod(shape, dtype=int))))
    for i, f in enumerate(fields):
        cols[i].reshape(shape)[...] = f
    return cols, cols[10] != 0, shape


def _check_options(method, workers):
    if method not in EIGEN_METHODS:
        raise GraspInputError("eigenvalues", method, f"expected one of {EIGEN_METHODS}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise GraspInputError("workers", workers, "expected an integer >= 1")


def _eigen(Hu: np.ndarray, L: np.ndarray, method):
    if method is None:
        return None, None
    a, d, e, b, f, c = Hu
    with np.errstate(all="ignore"):
        scaled = (a, b, c / L / L, d, e / L, f / L)
    finite = np.logical_and.reduce([np.isfinite(x) for x in scaled])
    if finite.all():
        w = symmetric_eigenvalues_3x3(*scaled, method=method)
    else:  # e.g. a tiny L_c overflowing D H D: no eigenvalues for those entries
        w = np.full(a.shape + (3,), np.nan)
        w[finite] = symmetric_eigenvalues_3x3(*(x[finite] for x in scaled), method=method)
    return w, w[..., 0]


def _characteristic_length(value, default: np.ndarray, shape) -> np.ndarray:
    if value is None:
        return default
    L = _array("characteristic_length", value)
    try:
        L = np.broadcast_to(L, shape).reshape(-1)
    except ValueError:
        raise GraspInputError("characteristic_length", np.shape(value), f"does not broadcast to {shape}") from None
    if not np.all(np.isfinite(L) & (L > 0)):
        raise GraspInputError("characteristic_length", value, "must be finite and > 0 (m)")
    return L


def evaluate_contacts(position, angle, object_curvature, finger_curvature, stiffness, force, *,
                      stiffness_angle=math.pi, sliding=False, characteristic_length=None,
                      eigenvalues: str | None = "auto", workers: int = 1, chunk: int = _CHUNK) -> BatchEvaluation:
    """G_k, H_k (and optionally the eigenvalues of D H_k D) of a batch of single contacts.

    Args:
        position: (*B, 2) contact positions ``^o p_Lf`` (m). angle: (*B,) theta of L_f (rad).
        object_curvature, finger_curvature: (*B,) kappa_o, kappa_f (1/m).
        stiffness: (*B, 2) (s_x, s_y) (N/m). force: (*B, 2) (f_x, f_y) in L_f (N).
        stiffness_angle: (*B,) phi (rad), default pi. sliding: (*B,) booleans (True = sliding, H^fs).
        characteristic_length: L_c (m), scalar or (*B,); default |p| of each contact (1 m at the origin).
        eigenvalues: eigenvalue method (module doc) or None. workers: threads. chunk: contacts per chunk.

    All arrays broadcast against each other. Returns a :class:`BatchEvaluation` of batch shape B.
    """
    _check_options(eigenvalues, workers)
    cols, sliding, shape = _contact_columns(position, angle, object_curvature, finger_curvature, stiffness,
                                            force, stiffness_angle, sliding)
    out = _run_chunks(cols, sliding, workers, max(int(chunk), 1))
    rho = np.hypot(cols[0], cols[1])
    L = _characteristic_length(characteristic_length, np.where(rho > 0, rho, 1.0), shape)
    valid = _valid(cols, sliding, out[9])
    w, wmin = _eigen(out[3:9], L, eigenvalues)
    G = out[:3].T.reshape(shape + (3,))
    H = _assemble(out[3], out[6], out[8], out[4], out[5], out[7]).reshape(shape + (3, 3))
    return BatchEvaluation(
        G=G, H=H, sliding_margin=out[9].reshape(shape), characteristic_length=L.reshape(shape),
        eigenvalues=None if w is None else w.reshape(shape + (3,)),
        min_eigenvalue=None if wmin is None else wmin.reshape(shape), valid=valid.reshape(shape),
    )


def evaluate_grasps(position, angle, object_curvature, finger_curvature, stiffness, force, *,
                    stiffness_angle=math.pi, sliding=False, load_force=(0.0, 0.0), load_point=(0.0, 0.0),
                    load_moment=0.0, characteristic_length=None, eigenvalues: str | None = "auto",
                    workers: int = 1, chunk: int = _CHUNK) -> BatchEvaluation:
    """Grasp totals ``G = G_e + sum_k G_k``, ``H = H_e + sum_k H_k`` (eq. (12)) for a batch of grasps.

    The contact arrays are those of :func:`evaluate_contacts` with the fingers on the LAST batch axis: a batch of
    N grasps of n fingers has ``position`` (N, n, 2), ``angle`` (N, n), and so on (anything that broadcasts).

    Args:
        load_force: (*B, 2) F (N) in the base frame; load_point: (*B, 2) q (m) in the object frame;
            load_moment: (*B,) M (N m) — the dead load of :class:`graspopt.model.Load`.
        characteristic_length: L_c (m), scalar or (*B,); default the RMS distance of each grasp's contact
            points from the origin (1 m if all are at the origin).
        eigenvalues, workers, chunk: as for :func:`evaluate_contacts`.

    Returns:
        :class:`BatchEvaluation` of batch shape B (the contact shape without the finger axis);
        ``sliding_margin`` is (*B, n) and ``valid`` is True where every finger is valid.
    """
    _check_options(eigenvalues, workers)
    cols, sliding, shape = _contact_columns(position, angle, object_curvature, finger_curvature, stiffness,
                                            force, stiffness_angle, sliding)
    if len(shape) < 1 or shape[-1] < 1:
        raise GraspInputError("position", shape, "expected at least one finger on the last axis")
    n = shape[-1]
    batch = shape[:-1]
    m = int(np.prod(batch, dtype=int))
    chunk = max(int(chunk) // n, 1) * n
    out = _run_chunks(cols, sliding, workers, chunk)
    valid = _valid(cols, sliding, out[9]).reshape(m, n).all(axis=1)
    sums = out[:9].reshape(9, m, n).sum(axis=2)
    lf = _array("load_force", load_force, 2)
    lp = _array("load_point", load_point, 2)
    lm = _array("load_moment", load_moment)
    try:
        Fx, Fy, qx, qy, M = (np.broadcast_to(v, batch).reshape(-1) for v in
                             (lf[..., 0], lf[..., 1], lp[..., 0], lp[..., 1], lm))
    except ValueError:
        raise GraspInputError("load", {"load_force": lf.shape, "load_point": lp.shape, "load_moment": lm.shape},
                              f"does not broadcast to the batch shape {batch}") from None
    G_e, H_e = load_terms(Fx, Fy, qx, qy, M)  # one implementation of the load's G and H, on arrays
    for i in range(3):
        sums[i] += G_e[i]
    sums[8] += H_e[2][2]
    valid &= np.isfinite(Fx) & np.isfinite(Fy) & np.isfinite(qx) & np.isfinite(qy) & np.isfinite(M)
    r2 = (cols[0] ** 2 + cols[1] ** 2).reshape(m, n).mean(axis=1)
    rms = np.sqrt(r2)
    L = _characteristic_length(characteristic_length, np.where(rms > 0, rms, 1.0), batch)
    w, wmin = _eigen(sums[3:9], L, eigenvalues)
    G = sums[:3].T.reshape(batch + (3,))
    H = _assemble(sums[3], sums[6], sums[8], sums[4], sums[5], sums[7]).reshape(batch + (3, 3))
    return BatchEvaluation(
        G=G, H=H, sliding_margin=out[9].reshape(shape), characteristic_length=L.reshape(batch),
        eigenvalues=None if w is None else w.reshape(batch + (3,)),
        min_eigenvalue=None if wmin is None else wmin.reshape(batch), valid=valid.reshape(batch),
    )


def stack_contacts(contacts: Sequence[Contact]) -> dict[str, np.ndarray]:
    """Keyword arrays for :func:`evaluate_contacts` from a sequence of :class:`Contact` (batch shape (N,))."""
    contacts = list(contacts)
    for i, c in enumerate(contacts):
        if not isinstance(c, Contact):
            raise GraspInputError(f"contacts[{i}]", c, "expected a graspopt.Contact")
    return {
        "position": np.array([c.position for c in contacts], dtype=float).reshape(-1, 2),
        "angle": np.array([c.angle for c in contacts], dtype=float),
        "object_curvature": np.array([c.object_curvature for c in contacts], dtype=float),
        "finger_curvature": np.array([c.finger_curvature for c in contacts], dtype=float),
        "stiffness": np.array([c.stiffness for c in contacts], dtype=float).reshape(-1, 2),
        "force": np.array([c.force for c in contacts], dtype=float).reshape(-1, 2),
        "stiffness_angle": np.array([c.stiffness_angle for c in contacts], dtype=float),
        "sliding": np.array([c.mode == "sliding" for c in contacts], dtype=bool),
    }


def stack_grasps(grasps: Sequence[Sequence[Contact]], loads: Sequence[Load | None] | None = None
                 ) -> dict[str, np.ndarray]:
    """Keyword arrays for :func:`evaluate_grasps` from N grasps of the same number n of contacts (and
    optionally one load per grasp)."""
    grasps = [list(g) for g in grasps]
    if not grasps:
        raise GraspInputError("grasps", grasps, "expected at least one grasp")
    n = len(grasps[0])
    if n == 0 or any(len(g) != n for g in grasps):
        raise GraspInputError("grasps", [len(g) for g in grasps], "every grasp needs the same number (>= 1) of "
                              "contacts")
    flat = stack_contacts([c for g in grasps for c in g])
    out = {k: v.reshape((len(grasps), n) + v.shape[1:]) for k, v in flat.items()}
    if loads is not None:
        loads = [Load() if x is None else x for x in loads]
        if len(loads) != len(grasps):
            raise GraspInputError("loads", len(loads), f"expected one load per grasp ({len(grasps)})")
        out["load_force"] = np.array([x.force for x in loads], dtype=float)
        out["load_point"] = np.array([x.point for x in loads], dtype=float)
        out["load_moment"] = np.array([x.moment for x in loads], dtype=float)
    return out
