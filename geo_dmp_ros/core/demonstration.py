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
#: A pass of a recording presses with more than PASS_FORCE newtons for at least PASS_MIN_S
#: seconds; dips below it shorter than PASS_BRIDGE_S seconds (a light touch, force ripple) do not
#: end it. The air between passes (lift, move, touch down) lasts longer.
PASS_FORCE = 2.0
PASS_MIN_S = 0.5
PASS_BRIDGE_S = 0.3
#: Pose samples further than this outside the force samples' time span are dropped, seconds.
MAX_FORCE_EXTRAPOLATION = 0.05
#: The tool stands still (:meth:`Demonstration.without_still_ends`) while it moves slower than
#: STILL_SPEED m/s and turns slower than STILL_TURN_RATE rad/s: an arm settling after a move
#: creeps at well under 0.1 mm/s, a hand or a pass setting off crosses 2 mm/s within a few
#: milliseconds.
STILL_SPEED = 0.002
STILL_TURN_RATE = 0.02
#: ... and it has set off once it is STILL_TRAVEL m or STILL_TURN rad from where it stood (a
#: tremor of a few hundredths of a millimetre is not setting off).
STILL_TRAVEL = 0.0005
STILL_TURN = float(np.radians(0.5))


def stamps_usable(stamps_ns: ArrayLike) -> bool:
    """Header stamps can time a recording when every one is set (> 0) and none goes backwards."""
    st = np.asarray(stamps_ns, dtype=np.int64)
    return bool(np.all(st > 0) and np.all(np.diff(st) >= 0))


def sorted_unique(t: NDArray[np.int64]) -> NDArray[np.intp]:
    """Indices that sort ``t`` and keep the first sample of each repeated stamp."""
    order = np.argsort(t, kind="stable")
    keep = np.ones(len(order), dtype=bool)
    keep[1:] = np.diff(t[order]) > 0
    return order[keep]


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

    @classmethod
    def from_streams(
        cls, t_pose_ns: ArrayLike, p: ArrayLike, q: ArrayLike, t_force_ns: ArrayLike, fn: ArrayLike,
        max_extrapolation: float = MAX_FORCE_EXTRAPOLATION,
    ) -> "Demonstration":
        """Merge a pose stream and a force stream sampled at their own times (a recording).

        Parameters
        ----------
        t_pose_ns : array_like of int, shape (N,)
            Pose sample times, nanoseconds (any epoch; in any order, repeats allowed).
        p : array_like, shape (N, 3)
            Tool positions, m.
        q : array_like, shape (N, 4)
            Tool orientations (w, x, y, z).
        t_force_ns : array_like of int, shape (M,)
            Force sample times, nanoseconds, same epoch.
        fn : array_like, shape (M,)
            Normal force, N.
        max_extrapolation : float
            Pose samples further than this (s) outside the force's time span are dropped (the
            force there is unknown); those within it take the nearest end value.

        Returns
        -------
        Demonstration
            ``t`` in seconds from the first kept pose sample; the force linearly interpolated
            onto the pose times. Samples are sorted by time and a repeated stamp keeps its
            first sample.

        Raises
        ------
        ValueError
            If there are fewer than 3 poses or 2 forces, the streams hardly overlap in time,
            or the samples are invalid (see :meth:`from_arrays`).
        """
        tp = np.asarray(t_pose_ns, dtype=np.int64).reshape(-1)
        tw = np.asarray(t_force_ns, dtype=np.int64).reshape(-1)
        if len(tp) < 3:
            raise ValueError(f"{len(tp)} pose samples (at least 3 needed)")
        if len(tw) < 2:
            raise ValueError(f"{len(tw)} force samples (at least 2 needed)")
        ip, iw = sorted_unique(tp), sorted_unique(tw)
        tp, tw = tp[ip], tw[iw]
        p_arr = np.asarray(p, dtype=float)[ip]
        q_arr = np.asarray(q, dtype=float)[ip]
        f_arr = np.asarray(fn, dtype=float).reshape(-1)[iw]
        tol = int(max_extrapolation * 1e9)
        inside = (tp >= tw[0] - tol) & (tp <= tw[-1] + tol)
        if inside.sum() < 3:
            raise ValueError(f"the pose and force samples hardly overlap in time "
                             f"({int(inside.sum())} pose samples within the force's span)")
        tp, p_arr, q_arr = tp[inside], p_arr[inside], q_arr[inside]
        t0 = tp[0]
        # Interpolate in seconds relative to t0: epoch nanoseconds do not fit a float exactly.
        t = (tp - t0) * 1e-9
        return cls.from_arrays(t, p_arr, q_arr, np.interp(t, (tw - t0) * 1e-9, f_arr))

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

    def without_still_ends(self, min_speed: float = STILL_SPEED, min_turn_rate: float = STILL_TURN_RATE,
                           min_travel: float = STILL_TRAVEL, min_turn: float = STILL_TURN) -> "Demonstration":
        """The recording from the last still sample before the tool sets off to the first still
        sample after it comes to rest, time from 0.

        A recording begins and ends where someone pressed record, with the tool standing still
        for however long that took. A time-based method (Quat-DMP) learns the wait as part of the
        skill, and its fit moves with it: of three lockstep recordings of one chamfer pass, cut
        0.13-0.23 s before the tool set off, every one moved 1.144 s before its first contact
        once trimmed here, and Quat-DMP's nominal error was 3.92-3.96 deg on all three
        (docs/chamfer_quality.md, "Where the demonstration is cut"). Setting off is the motion
        that takes the tool ``min_travel`` or ``min_turn`` away from where the recording began
        (and coming to rest, the last one that brings it to where it ends): an arm still
        settling when the recording begins twitches past the speed threshold a few
        hundredths of a millimetre, and a cut at that first moving sample lands cycles early.

        Parameters
        ----------
        min_speed : float
            Moving means faster than this between two samples, m/s, ...
        min_turn_rate : float
            ... or turning faster than this, rad/s.
        min_travel : float
            Setting off (coming to rest) is the motion that takes the tool further than this
            from its first (to its last) position, m, ...
        min_turn : float
            ... or turns it more than this from its first (to its last) orientation, rad.

        Returns
        -------
        Demonstration
            The motion with one still sample either side; the whole recording when the tool
            never goes that far, and from the first sample (to the last) when it never stood
            still before (after) it.
        """
        dt = np.diff(self.t)
        speed = np.linalg.norm(np.diff(self.p, axis=0), axis=1) / dt
        turn = quat.distance(self.q[1:], self.q[:-1]) / dt
        still = np.flatnonzero(~((speed > min_speed) | (turn > min_turn_rate)))  # steps i -> i + 1

        def away(p0: NDArray[np.float64], q0: NDArray[np.float64]) -> NDArray[np.bool_]:
            return (np.linalg.norm(self.p - p0, axis=1) > min_travel) | (quat.distance(self.q, q0) > min_turn)

        left, arrived = np.flatnonzero(away(self.p[0], self.q[0])), np.flatnonzero(away(self.p[-1], self.q[-1]))
        if len(left) == 0 or len(arrived) == 0:
            return self
        before = still[still < left[0]]  # the last still step before the tool had gone
        after = still[still >= arrived[-1]]  # the first still step once it was there
        start = int(before[-1]) + 1 if len(before) else 0
        end = int(after[0]) if len(after) else len(self) - 1
        piece = self.slice(start, end + 1)
        return Demonstration(piece.t - piece.t[0], piece.p, piece.q, piece.fn)

    def contact_segments(self, fn_min: float = PASS_FORCE, min_duration: float = PASS_MIN_S,
                         bridge: float = PASS_BRIDGE_S, min_samples: int = 10) -> list["Demonstration"]:
        """Every pass in the recording, in time order: each run pressing with more than
        ``fn_min`` newtons, runs less than ``bridge`` seconds apart joined into one, kept when
        it lasts ``min_duration`` seconds and ``min_samples`` samples (shorter touches are left
        out). Empty when there is none."""
        pressing = np.concatenate([[False], self.fn > fn_min, [False]])
        edges = np.flatnonzero(np.diff(pressing.astype(np.int8))).tolist()
        runs: list[list[int]] = []
        for a, b in zip(edges[::2], edges[1::2]):
            if runs and self.t[a] - self.t[runs[-1][1] - 1] < bridge:
                runs[-1][1] = b
            else:
                runs.append([a, b])
        return [self.slice(a, b) for a, b in runs
                if b - a >= min_samples and self.t[b - 1] - self.t[a] >= min_duration]

    def contact_segment(self, fn_min: float = PASS_FORCE, min_samples: int = 10) -> "Demonstration":
        """The longest run of samples pressing with more than ``fn_min`` newtons (no bridging,
        no shortest duration): the pass itself, without the approach and lift-off in the air.

        Raises
        ------
        ValueError
            If no run of at least ``min_samples`` samples presses that hard.
        """
        runs = self.contact_segments(fn_min, min_duration=0.0, bridge=0.0, min_samples=min_samples)
        if not runs:
            raise ValueError(f"no contact: the tool never pressed with more than {fn_min} N for {min_samples} samples")
        return max(runs, key=len)

    def passes(self) -> list["Demonstration"]:
        """The passes of a recording as the encoder takes them (:meth:`contact_segments` with
        the PASS_* defaults).

        Raises
        ------
        ValueError
            If there is none; the message gives the thresholds, the recorded duration and the
            largest force.
        """
        found = self.contact_segments()
        if not found:
            raise ValueError(f"no pass: the tool never pressed with more than {PASS_FORCE:g} N for {PASS_MIN_S:g} s "
                             f"({self.duration:.1f} s recorded, max {float(self.fn.max()):.1f} N)")
        return found

