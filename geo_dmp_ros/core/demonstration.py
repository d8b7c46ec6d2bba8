"""A demonstration (or a reference): time-stamped tool poses and normal force.

This is the one record type the whole core speaks: CSV files, bags, DMP rollouts and planned
references all become a :class:`Demonstration`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import quaternion as quat

Array = NDArray[np.float64]

#: Allowed deviation of a quaternion norm from 1 before a demonstration is refused.
QUAT_NORM_TOL = 1e-2


@dataclass(frozen=True)
class Demonstration:
    """Tool poses and normal force sampled in time.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Time stamps, seconds, strictly increasing.
    p : ndarray, shape (N, 3)
        Tool position, metres, world frame.
    q : ndarray, shape (N, 4)
        Tool orientation, unit quaternions (w, x, y, z), sign-continuous.
    fn : ndarray, shape (N,)
        Normal force the tool presses along +z_tool, newtons.
    """

    t: Array
    p: Array
    q: Array
    fn: Array

    @classmethod
    def from_arrays(
        cls, t: ArrayLike, p: ArrayLike, q: ArrayLike, fn: ArrayLike | None = None, min_samples: int = 3
    ) -> "Demonstration":
        """Validate arrays and build a demonstration.

        Raises
        ------
        ValueError
            On NaN or inf, too few samples, non-increasing time, non-unit quaternions beyond
            :data:`QUAT_NORM_TOL`, or mismatched lengths; the message says which.
        """
        t_arr = np.asarray(t, dtype=float).reshape(-1)
        p_arr = np.asarray(p, dtype=float)
        q_arr = np.asarray(q, dtype=float)
        n = len(t_arr)
        f_arr = np.zeros(n) if fn is None else np.asarray(fn, dtype=float).reshape(-1)
        if p_arr.ndim != 2 or p_arr.shape[1] != 3:
            raise ValueError(f"positions: expected shape (N, 3), got {p_arr.shape}")
        if q_arr.ndim != 2 or q_arr.shape[1] != 4:
            raise ValueError(f"orientations: expected shape (N, 4) in (w, x, y, z), got {q_arr.shape}")
        lengths = {"t": n, "positions": len(p_arr), "orientations": len(q_arr), "force": len(f_arr)}
        if len(set(lengths.values())) != 1:
            raise ValueError("mismatched lengths: " + ", ".join(f"{k}={v}" for k, v in lengths.items()))
        if n < min_samples:
            raise ValueError(f"too few samples: {n} (at least {min_samples} needed)")
        for name, arr in (("t", t_arr), ("positions", p_arr), ("orientations", q_arr), ("force", f_arr)):
            if not np.all(np.isfinite(arr)):
                bad = int(np.flatnonzero(~np.all(np.isfinite(arr.reshape(n, -1)), axis=1))[0])
                raise ValueError(f"{name}: NaN or inf at sample {bad}")
        dt = np.diff(t_arr)
        if np.any(dt <= 0):
            k = int(np.argmax(dt <= 0))
            raise ValueError(f"time is not strictly increasing at sample {k + 1} (t={t_arr[k + 1]!r} after {t_arr[k]!r})")
        q_unit = quat.as_quaternions(q_arr, name="orientations", tol=QUAT_NORM_TOL)
        return cls(t_arr, p_arr, quat.make_continuous(q_unit), f_arr)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample."""
        return float(self.t[-1] - self.t[0])

    def path_length(self) -> float:
        """Total arc length of the positions, metres."""
        return float(np.sum(np.linalg.norm(np.diff(self.p, axis=0), axis=1)))

    def geodesic_length(self) -> float:
        """Total geodesic length of the orientations (sum of rotation angles), radians."""
        return float(np.sum(quat.distance(self.q[1:], self.q[:-1])))

    def slice(self, start: int, stop: int) -> "Demonstration":
        """Samples [start, stop) as a new demonstration (no copy of validation)."""
        return Demonstration(self.t[start:stop], self.p[start:stop], self.q[start:stop], self.fn[start:stop])

    def contact_segment(self, fn_min: float = 2.0, min_samples: int = 10) -> "Demonstration":
        """The longest run of samples pressing with more than ``fn_min`` newtons: the pass
        itself, without the approach and lift-off in the air a recorded demonstration has.

        Raises
        ------
        ValueError
            If no run of at least ``min_samples`` samples presses that hard.
        """
        pressing = np.concatenate([[False], self.fn > fn_min, [False]])
        edges = np.flatnonzero(np.diff(pressing.astype(np.int8)))
        starts, stops = edges[::2], edges[1::2]
        if len(starts) == 0 or int(np.max(stops - starts)) < min_samples:
            raise ValueError(f"no contact: the tool never pressed with more than {fn_min} N for {min_samples} samples")
        k = int(np.argmax(stops - starts))
        return self.slice(int(starts[k]), int(stops[k]))

