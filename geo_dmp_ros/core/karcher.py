"""Weighted intrinsic (Karcher) means of many groups of quaternions at once.

:func:`geo_dmp_ros.core.quaternion.intrinsic_mean` averages one set; the orientation field and
the DTW barycentre need thousands of small weighted means per call, so this module runs the same
fixed-point iteration (eqs. 5-7) for all groups together with numpy: each step maps every sample
into the tangent space of its group's current mean, sums the weighted logs per group with
``bincount`` and moves every mean along its own step.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import quaternion as quat

Array = NDArray[np.float64]


def grouped_intrinsic_mean(
    q: ArrayLike,
    group: ArrayLike,
    n_groups: int,
    weights: ArrayLike | None = None,
    q_init: ArrayLike | None = None,
    tol: float = 1e-10,
    max_iter: int = 50,
) -> Array:
    """Weighted intrinsic means on S3 of samples partitioned into groups.

    For every group g solves argmin_m sum_{j in g} w_j d(m, q_j)^2 by iterating
    m <- m * exp(sum_j w_j log(conj(m) q_j) / sum_j w_j), each q_j on the hemisphere of m.

    Parameters
    ----------
    q : array_like, shape (P, 4)
        Unit quaternions (w, x, y, z), any signs.
    group : array_like of int, shape (P,)
        Group index of each sample, in [0, n_groups).
    n_groups : int
        Number of groups G; every group must hold at least one sample of positive weight.
    weights : array_like, shape (P,), optional
        Non-negative weights (uniform when omitted).
    q_init : array_like, shape (G, 4), optional
        Start of the iteration; the highest-weight sample of each group when omitted.
    tol : float
        Stop when every group's step is below this (half-angle radians).
    max_iter : int
        Iteration limit.

    Returns
    -------
    ndarray, shape (G, 4)
        The means, sign-canonical (w >= 0).

    Raises
    ------
    ValueError
        On mismatched shapes, non-finite values, negative weights, a group index out of
        range, or a group without positive weight.
    """
    qs = np.asarray(q, dtype=float)
    g = np.asarray(group)
    if qs.ndim != 2 or qs.shape[1] != 4:
        raise ValueError(f"grouped_intrinsic_mean: q must have shape (P, 4), got {qs.shape}")
    if g.shape != (len(qs),) or not np.issubdtype(g.dtype, np.integer):
        raise ValueError(f"grouped_intrinsic_mean: group must be {len(qs)} integers, got shape {g.shape} dtype {g.dtype}")
    if n_groups < 1:
        raise ValueError(f"grouped_intrinsic_mean: n_groups must be >= 1, got {n_groups}")
    if len(g) and (g.min() < 0 or g.max() >= n_groups):
        raise ValueError(f"grouped_intrinsic_mean: group index out of range [0, {n_groups})")
    if not np.all(np.isfinite(qs)):
        raise ValueError("grouped_intrinsic_mean: q contains NaN or inf")
    w = np.ones(len(qs)) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (len(qs),) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("grouped_intrinsic_mean: weights must be finite, non-negative, one per sample")
    wsum = np.bincount(g, weights=w, minlength=n_groups)
    if np.any(wsum <= 0):
        empty = int(np.flatnonzero(wsum <= 0)[0])
        raise ValueError(f"grouped_intrinsic_mean: group {empty} has no sample with positive weight")

    if q_init is None:
        # The highest-weight sample of each group: sort by (group, -weight), take each first.
        order = np.lexsort((-w, g))
        first = order[np.searchsorted(g[order], np.arange(n_groups))]
        mean = qs[first].copy()
    else:
        mean = np.array(q_init, dtype=float, copy=True)
        if mean.shape != (n_groups, 4):
            raise ValueError(f"grouped_intrinsic_mean: q_init must have shape ({n_groups}, 4), got {mean.shape}")
    mean /= np.linalg.norm(mean, axis=1, keepdims=True)

    wn = w / wsum[g]
    active = np.ones(n_groups, dtype=bool)
    for _ in range(max_iter):
        # Only samples whose group has not converged yet take part in the next step.
        sel = active[g]
        gs = g[sel]
        tangent = quat.log_shortest(quat.multiply(quat.conjugate(mean[gs]), qs[sel])) * wn[sel, None]
        step = np.zeros((n_groups, 3))
        for k in range(3):
            step[:, k] = np.bincount(gs, weights=tangent[:, k], minlength=n_groups)
        idx = np.flatnonzero(active)
        mean[idx] = quat.multiply(mean[idx], quat.exp(step[idx]))
        mean[idx] /= np.linalg.norm(mean[idx], axis=1, keepdims=True)
        active[idx] = np.linalg.norm(step[idx], axis=1) >= tol
        if not active.any():
            break
    return quat.canonical(mean)


def padded_intrinsic_mean(
    q: ArrayLike,
    weights: ArrayLike,
    tol: float = 1e-10,
    max_iter: int = 50,
) -> Array:
    """Weighted intrinsic means of Q sets of K quaternions (padding has weight 0).

    Parameters
    ----------
    q : array_like, shape (Q, K, 4)
        Unit quaternions; padded entries may hold any unit quaternion.
    weights : array_like, shape (Q, K)
        Non-negative weights; each row needs a positive entry. Zero marks padding.
    tol, max_iter : float, int
        As in :func:`grouped_intrinsic_mean`.

    Returns
    -------
    ndarray, shape (Q, 4)
        The means, sign-canonical.
    """
    qs = np.asarray(q, dtype=float)
    w = np.asarray(weights, dtype=float)
    if qs.ndim != 3 or qs.shape[2] != 4 or w.shape != qs.shape[:2]:
        raise ValueError(f"padded_intrinsic_mean: expected q (Q, K, 4) and weights (Q, K), got {qs.shape}, {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("padded_intrinsic_mean: weights must be finite and non-negative")
    wsum = w.sum(axis=1)
    if np.any(wsum <= 0):
        raise ValueError(f"padded_intrinsic_mean: row {int(np.flatnonzero(wsum <= 0)[0])} has no positive weight")
    wn = w / wsum[:, None]
    mean = qs[np.arange(len(qs)), np.argmax(w, axis=1)].copy()
    mean /= np.linalg.norm(mean, axis=1, keepdims=True)
    for _ in range(max_iter):
        rel = quat.multiply(quat.conjugate(mean)[:, None, :], qs)
        step = np.einsum("qk,qkj->qj", wn, quat.log_shortest(rel))
        mean = quat.multiply(mean, quat.exp(step))
        mean /= np.linalg.norm(mean, axis=1, keepdims=True)
        if np.max(np.linalg.norm(step, axis=1), initial=0.0) < tol:
            break
    return quat.canonical(mean)
