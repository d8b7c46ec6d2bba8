"""A demonstration pass as the cell plays it: time-stamped desired tool poses and forces, in segments.

A pass is what a person does with the tool: hover above the start, come down (approach, no
force asked), touch lightly (wait until the contact is felt), press, grind along the line, ease
off and lift. It is a sequence of :class:`Segment` in a :class:`DemoPass`;
:mod:`geo_dmp_ros.core.craftsman` makes them and :mod:`geo_dmp_ros.sim.pass_player` plays one
against measured feedback.

Frames and units: world frame, metres, seconds, newtons; orientations are unit quaternions
wxyz; z_tool points into the part; the desired normal force is what the tool should press with
(positive).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import quaternion as quat
from .demonstration import Demonstration

Array = NDArray[np.float64]

#: Segment names, in the order a pass (with an optional transfer first) plays them.
SEGMENT_NAMES = ("transfer", "approach", "touch", "press", "pass", "release", "lift")


@dataclass(frozen=True)
class Segment:
    """One stretch of desired tool poses and force, sampled in time from 0.

    Attributes
    ----------
    name : str
        One of :data:`SEGMENT_NAMES`.
    t : ndarray, shape (N,)
        Time from the segment's start, s, strictly increasing, t[0] = 0.
    p : ndarray, shape (N, 3)
        Desired TCP position, world, m.
    q : ndarray, shape (N, 4)
        Desired TCP orientation, unit quaternions wxyz, sign-continuous.
    fn : ndarray, shape (N,)
        Desired normal force, N (>= 0).
    wait_for_contact : bool
        Whether the player holds the last sample, after the segment's time, until the measured
        force reaches the last desired force (the craftsman feels the contact before moving).
    wait_to_arrive : bool
        Whether the player holds the last sample, after the segment's time, until the measured
        position is there and at rest (a transfer ends where the pass begins, however slow the
        arm was).
    """

    name: str
    t: Array
    p: Array
    q: Array
    fn: Array
    wait_for_contact: bool = False
    wait_to_arrive: bool = False

    def __post_init__(self) -> None:
        t = np.asarray(self.t, float)
        n = len(t)
        if self.name not in SEGMENT_NAMES:
            raise ValueError(f"segment name {self.name!r} is not one of {SEGMENT_NAMES}")
        if n < 2 or t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise ValueError(f"segment {self.name}: t must start at 0 and increase (>= 2 samples)")
        if np.shape(self.p) != (n, 3) or np.shape(self.q) != (n, 4) or np.shape(self.fn) != (n,):
            raise ValueError(f"segment {self.name}: expected p (N, 3), q (N, 4), fn (N,) with N = {n}")
        for name in ("p", "q", "fn"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"segment {self.name}: {name} contains NaN or inf")
        if np.any(np.asarray(self.fn) < 0):
            raise ValueError(f"segment {self.name}: desired force must be >= 0")
        object.__setattr__(self, "q", quat.make_continuous(quat.as_quaternions(self.q, f"segment {self.name} q")))

    @property
    def duration(self) -> float:
        """Nominal duration, s."""
        return float(self.t[-1])

    def sample(self, t: float) -> tuple[Array, Array, float]:
        """Desired (p (3,), q (4,) wxyz, fn) at time ``t`` s (clamped to the segment): linear in
        position and force, spherical between the neighbouring orientations."""
        tt = min(max(float(t), 0.0), self.duration)
        k = int(np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, len(self.t) - 2))
        u = (tt - self.t[k]) / (self.t[k + 1] - self.t[k])
        p = self.p[k] + u * (self.p[k + 1] - self.p[k])
        q = quat.slerp(self.q[k], self.q[k + 1], u)
        fn = float(self.fn[k] + u * (self.fn[k + 1] - self.fn[k]))
        return p, q, fn


@dataclass(frozen=True)
class DemoPass:
    """A demonstration pass: hover -> approach -> touch -> press -> pass -> release -> lift.

    Attributes
    ----------
    part : str
        Scene part name.
    pattern : str
        ``raster`` or ``chamfer``.
    index : int
        Line of the raster (0 for the chamfer).
    segments : tuple of Segment
    description : str
        One line for logs (line, direction, speed).
    travel_height : float
        World z that clears the part with the hover distance to spare, m (for transfers).
    """

    part: str
    pattern: str
    index: int
    segments: tuple[Segment, ...]
    description: str
    travel_height: float

    def segment(self, name: str) -> Segment:
        """The segment called ``name`` (KeyError if the pass has none)."""
        for seg in self.segments:
            if seg.name == name:
                return seg
        raise KeyError(name)

    @property
    def duration(self) -> float:
        """Nominal duration (contact made at once), s."""
        return float(sum(seg.duration for seg in self.segments))

    @property
    def hover_pose(self) -> tuple[Array, Array]:
        """(p, q) where the pass begins: the hover pose above the start of the line."""
        first = self.segments[0]
        return first.p[0].copy(), first.q[0].copy()

    @property
    def end_pose(self) -> tuple[Array, Array]:
        """(p, q) where the pass ends: the hover pose above the end of the line."""
        last = self.segments[-1]
        return last.p[-1].copy(), last.q[-1].copy()

    def nominal(self) -> Demonstration:
        """The whole pass as one Demonstration of desired values (contact made at once)."""
        ts, ps, qs, fs = [], [], [], []
        t0 = 0.0
        for k, seg in enumerate(self.segments):
            sl = slice(1, None) if k else slice(None)  # segments share their end samples
            ts.append(seg.t[sl] + t0)
            ps.append(seg.p[sl])
            qs.append(seg.q[sl])
            fs.append(seg.fn[sl])
            t0 += seg.duration
        return Demonstration.from_arrays(np.concatenate(ts), np.concatenate(ps), np.concatenate(qs),
                                         np.concatenate(fs))


def min_jerk(u: Array) -> Array:
    """The minimum-jerk blend 10 u^3 - 15 u^4 + 6 u^5 of ``u`` (N,) clipped to [0, 1]; (N,) in [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def sample_times(duration: float, rate: float) -> Array:
    """Times (N,) from 0 to ``duration`` s inclusive, evenly spaced at least ``rate`` Hz (N >= 2)."""
    n = max(2, int(np.ceil(duration * rate)) + 1)
    return np.linspace(0.0, duration, n)


def straight_segment(name: str, p0: Array, p1: Array, q: Array | tuple[Array, Array],
                     fn: float | tuple[float, float], duration: float, rate: float, wait: bool = False) -> Segment:
    """A min-jerk straight move from ``p0`` (3,) to ``p1`` (3,) m in ``duration`` s sampled at
    ``rate`` Hz: orientation ``q`` (4,) wxyz, or slerped between two; force ``fn`` N constant,
    or linear in time between two values; ``wait`` sets :attr:`Segment.wait_for_contact`."""
    t = sample_times(duration, rate)
    s = min_jerk(t / duration)
    p = p0 + s[:, None] * (p1 - p0)
    if isinstance(q, tuple):
        qq = quat.slerp(q[0], q[1], s)
    else:
        qq = np.broadcast_to(q, (len(t), 4)).copy()
    f0, f1 = fn if isinstance(fn, tuple) else (fn, fn)
    f = f0 + (t / duration) * (f1 - f0)
    return Segment(name, t, p, qq, f, wait)
