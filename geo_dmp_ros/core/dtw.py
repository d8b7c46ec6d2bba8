"""Dynamic time warping of demonstrations of the same pass, and their mean as one reference.

The craftsman repeats a pass at a different, uneven speed each time; DTW pairs the samples that
belong to the same place on the part (Section II.A of the paper) so the repeats can be averaged
into a single, less noisy demonstration.

Cost of a pair of samples: ``|p_a - p_b| + rot_weight * d(q_a, q_b)`` (metres; ``rot_weight``
in metres per radian turns the SO(3) angle into a length). The accumulated cost follows the
classical step pattern D[i, j] = c[i, j] + min(D[i-1, j-1], D[i-1, j], D[i, j-1]).

Speed: a row of D is computed with numpy in one pass. Inside row i the recursion along j,
D[i, j] = min(t[j], c[i, j] + D[i, j-1]) with t[j] = c[i, j] + min(D[i-1, j-1], D[i-1, j]),
unrolls to D[i, j] = C[j] + min_{k <= j} (t[k] - C[k]) with C the running sum of c[i, :], a
``minimum.accumulate``. So the work is O(N M) numpy operations in N vectorized rows, and an
optional Sakoe-Chiba band limits it to the cells near the diagonal.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.distance import cdist

from . import quaternion as quat
from .demonstration import Demonstration
from .karcher import grouped_intrinsic_mean

Array = NDArray[np.float64]

#: Largest accumulated-cost matrix (cells) held in memory; beyond it use a band or decimate.
MAX_CELLS = 25_000_000
#: Rows of pair costs computed together.
_BLOCK = 128


@dataclass(frozen=True)
class DtwAlignment:
    """A monotone alignment of sequence a (length N) with sequence b (length M).

    Attributes
    ----------
    index_a, index_b : ndarray of int, shape (L,)
        Matched sample indices, non-decreasing, from (0, 0) to (N-1, M-1).
    cost : float
        Accumulated cost along the path (metres).
    mean_cost : float
        cost / L: the average distance of matched samples (metres).
    """

    index_a: NDArray[np.intp]
    index_b: NDArray[np.intp]
    cost: float
    mean_cost: float


def _check_points(name: str, p: ArrayLike) -> Array:
    arr = np.asarray(p, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) < 1:
        raise ValueError(f"{name}: expected positions of shape (N, 3) with N >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    return arr


def dtw_align(
    p_a: ArrayLike,
    p_b: ArrayLike,
    q_a: ArrayLike | None = None,
    q_b: ArrayLike | None = None,
    rot_weight: float = 0.0,
    band: float | None = None,
) -> DtwAlignment:
    """Align two sample sequences by DTW on position (and optionally orientation).

    Parameters
    ----------
    p_a : array_like, shape (N, 3)
        Positions of sequence a, metres.
    p_b : array_like, shape (M, 3)
        Positions of sequence b, metres.
    q_a, q_b : array_like, shape (N, 4) and (M, 4), optional
        Orientations (w, x, y, z); used only when ``rot_weight > 0``.
    rot_weight : float
        Metres per radian of orientation distance added to the position distance.
    band : float, optional
        Sakoe-Chiba band half-width as a fraction of max(N, M) around the (scaled) diagonal;
        None searches the whole matrix.

    Returns
    -------
    DtwAlignment

    Raises
    ------
    ValueError
        On bad shapes, NaN, a negative weight, a band outside (0, 1], orientations missing
        while ``rot_weight > 0``, or a matrix larger than :data:`MAX_CELLS` (decimate first).
    """
    a = _check_points("dtw_align: p_a", p_a)
    b = _check_points("dtw_align: p_b", p_b)
    n, m = len(a), len(b)
    if not np.isfinite(rot_weight) or rot_weight < 0:
        raise ValueError(f"dtw_align: rot_weight must be finite and >= 0, got {rot_weight}")
    use_rot = rot_weight > 0
    if use_rot:
        if q_a is None or q_b is None:
            raise ValueError("dtw_align: rot_weight > 0 needs both q_a and q_b")
        qa = quat.as_quaternions(q_a, name="dtw_align: q_a", tol=1e-2)
        qb = quat.as_quaternions(q_b, name="dtw_align: q_b", tol=1e-2)
        if qa.shape != (n, 4) or qb.shape != (m, 4):
            raise ValueError(f"dtw_align: orientations must match positions ({n}, {m}), got {qa.shape[0]}, {qb.shape[0]}")
    if band is not None and not (0.0 < band <= 1.0):
        raise ValueError(f"dtw_align: band must be in (0, 1] (fraction of the longer sequence), got {band}")

    # Column window of each row: the whole row, or a band around the scaled diagonal.
    if band is None:
        lo = np.zeros(n, dtype=np.intp)
        hi = np.full(n, m, dtype=np.intp)
    else:
        centre = np.arange(n) * ((m - 1) / max(n - 1, 1))
        half = max(band * max(n, m), (m - 1) / max(n - 1, 1) + 1.0, 1.0)
        lo = np.clip(np.floor(centre - half), 0, m - 1).astype(np.intp)
        hi = np.clip(np.ceil(centre + half) + 1, 1, m).astype(np.intp)
        lo[0], hi[-1] = 0, m
    cells = int(np.sum(hi - lo)) if band is not None else n * m
    if cells > MAX_CELLS:
        raise ValueError(
            f"dtw_align: {n} x {m} samples need {cells} cells (limit {MAX_CELLS}); "
            "decimate the demonstrations or pass a band"
        )

    acc = np.full((n, m), np.inf) if band is not None else np.empty((n, m))
    block = np.empty((0, m))
    for i in range(n):
        j0, j1 = int(lo[i]), int(hi[i])
        if i % _BLOCK == 0:
            # Pair costs for a block of rows at once (cdist runs in C).
            rows = slice(i, min(i + _BLOCK, n))
            c0, c1 = int(lo[rows].min()), int(hi[rows].max())
            block = cdist(a[rows], b[c0:c1])
            if use_rot:
                dots = np.abs(qa[rows] @ qb[c0:c1].T)
                block += rot_weight * 2.0 * np.arccos(np.minimum(dots, 1.0))
        c = block[i % _BLOCK, j0 - c0:j1 - c0]
        run = np.cumsum(c)
        if i == 0:
            acc[0, j0:j1] = run
            continue
        prev = acc[i - 1]
        up = prev[j0:j1]
        diag = np.empty_like(up)
        diag[1:] = prev[j0:j1 - 1]
        diag[0] = prev[j0 - 1] if j0 > 0 else np.inf
        t = c + np.minimum(diag, up)
        with np.errstate(invalid="ignore"):
            acc[i, j0:j1] = run + np.minimum.accumulate(t - run)
    total = float(acc[n - 1, m - 1])
    if not np.isfinite(total):
        raise ValueError("dtw_align: no path inside the band; widen the band")

    # Backtrack, preferring the diagonal on ties.
    ia, ib = [n - 1], [m - 1]
    i, j = n - 1, m - 1
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            d, u, left = acc[i - 1, j - 1], acc[i - 1, j], acc[i, j - 1]
            if d <= u and d <= left:
                i, j = i - 1, j - 1
            elif u <= left:
                i -= 1
            else:
                j -= 1
        ia.append(i)
        ib.append(j)
    index_a = np.asarray(ia[::-1], dtype=np.intp)
    index_b = np.asarray(ib[::-1], dtype=np.intp)
    return DtwAlignment(index_a, index_b, total, total / len(index_a))


def _strictly_increasing(t: Array) -> Array:
    """Spread runs of equal time stamps evenly up to the next distinct value."""
    t = np.maximum.accumulate(np.asarray(t, dtype=float))
    first = np.flatnonzero(np.concatenate([[True], np.diff(t) > 0]))
    if len(first) == len(t):
        return t
    knots_t = t[first]
    if first[-1] != len(t) - 1:
        # A run at the end: extend with the median step of the distinct part.
        steps = np.diff(knots_t)
        dt = float(np.median(steps)) if len(steps) else 1e-3
        first = np.append(first, len(t) - 1)
        knots_t = np.append(knots_t, knots_t[-1] + dt * (len(t) - 1 - first[-2]))
    return np.interp(np.arange(len(t)), first, knots_t)


def dtw_mean(
    demos: list[Demonstration],
    reference: int | None = None,
    iterations: int = 2,
    rot_weight: float = 0.0,
    band: float | None = None,
) -> Demonstration:
    """Mean of several demonstrations of the same pass (DTW barycentre averaging).

    Every demonstration is aligned to the current reference; each reference sample becomes the
    mean of the samples matched to it (every demonstration weighs the same, however many of its
    samples match): arithmetic mean of position and force, intrinsic mean of orientation
    (eqs. 5-7), mean of the time since each demonstration's start. The mean is the reference of
    the next iteration.

    Parameters
    ----------
    demos : list of Demonstration
        At least one demonstration of the same pass.
    reference : int, optional
        Index of the demonstration that starts the iteration; the one with the median number
        of samples when omitted. The mean has as many samples as it.
    iterations : int
        Align-and-average rounds (>= 1).
    rot_weight, band : float
        As in :func:`dtw_align`.

    Returns
    -------
    Demonstration
        The mean pass: t from 0, positions (m), orientations, force (N).

    Raises
    ------
    ValueError
        On an empty list, a bad reference index or iteration count, or the errors of
        :func:`dtw_align`.
    """
    if not demos:
        raise ValueError("dtw_mean: no demonstrations")
    if iterations < 1:
        raise ValueError(f"dtw_mean: iterations must be >= 1, got {iterations}")
    if reference is None:
        reference = int(np.argsort([len(d) for d in demos])[(len(demos) - 1) // 2])
    if not 0 <= reference < len(demos):
        raise ValueError(f"dtw_mean: reference index {reference} out of range for {len(demos)} demonstrations")
    if len(demos) == 1:
        d = demos[0]
        return Demonstration.from_arrays(d.t - d.t[0], d.p, d.q, d.fn)

    ref = demos[reference]
    p_ref, q_ref = ref.p, ref.q
    n = len(ref)
    t_mean = ref.t - ref.t[0]
    f_mean = ref.fn
    for _ in range(iterations):
        groups, pos, ori, frc, tim, wts = [], [], [], [], [], []
        for d in demos:
            al = dtw_align(p_ref, d.p, q_ref, d.q, rot_weight=rot_weight, band=band)
            # Equal weight per demonstration: 1 / (its samples matched to this reference sample).
            per_ref = np.bincount(al.index_a, minlength=n)
            groups.append(al.index_a)
            wts.append(1.0 / per_ref[al.index_a])
            pos.append(d.p[al.index_b])
            ori.append(d.q[al.index_b])
            frc.append(d.fn[al.index_b])
            tim.append(d.t[al.index_b] - d.t[0])
        g = np.concatenate(groups)
        w = np.concatenate(wts)
        wsum = np.bincount(g, weights=w, minlength=n)
        p_all = np.concatenate(pos)
        p_ref = np.stack([np.bincount(g, weights=w * p_all[:, k], minlength=n) for k in range(3)], axis=1) / wsum[:, None]
        f_mean = np.bincount(g, weights=w * np.concatenate(frc), minlength=n) / wsum
        t_mean = np.bincount(g, weights=w * np.concatenate(tim), minlength=n) / wsum
        q_ref = quat.make_continuous(grouped_intrinsic_mean(np.concatenate(ori), g, n, weights=w))
    return Demonstration.from_arrays(_strictly_increasing(t_mean), p_ref, q_ref, f_mean)
