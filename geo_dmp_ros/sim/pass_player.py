"""The simulated craftsman's hand in the cell: plays a :class:`~geo_dmp_ros.core.demo_pass.DemoPass`
against measured feedback, one call per control cycle.

It waits for contact before the line starts and gives up (lifting the tool) when contact or
tracking is lost, so the ``demonstrator`` node and ROS-free tests drive the cell the same way.
No ROS and no MuJoCo: the caller feeds it the time, the measured normal force and TCP position.

Frames and units: world frame, metres, seconds, newtons; orientations wxyz.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..core import quaternion as quat
from ..core.craftsman import CELL_STYLE
from ..core.demo_pass import DemoPass, Segment, straight_segment

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Command:
    """What to send this cycle: desired pose (p (3,), q (4,) wxyz), desired normal force (N),
    and the segment it comes from ('' once the player is finished)."""

    p: Array
    q: Array
    fn: float
    segment: str


@dataclass
class PlayerResult:
    """How a played pass went: ``success``, ``message`` (why it failed, or a summary),
    ``pass_time`` (s from the start of the line to its end), ``total_time`` (s)."""

    success: bool
    message: str
    pass_time: float
    total_time: float


@dataclass
class PassPlayer:
    """Plays a :class:`DemoPass` (optionally after a transfer) one control cycle at a time.

    Call :meth:`step` every cycle with the current time and the latest measurements; send the
    returned :class:`Command`. The player keeps each segment's own timing, except that after a
    ``wait_for_contact`` segment it holds the last sample until the measured force has stayed
    above ``contact_fraction`` of the desired force for ``settle_time``, and after a
    ``wait_to_arrive`` segment until the measured position is within ``arrive_tolerance`` and
    still (it moved less than ``still_speed`` x ``still_window`` over the last ``still_window``:
    an arm converging on the pose at mm/s would open the next recording moving). It
    fails (and then lifts the tool along its axis, no force asked) when contact does not come
    within ``contact_timeout``, the tool does not arrive within ``arrive_timeout``, contact is
    lost during the line for ``lost_contact_time``, or the measured position stays more than
    ``max_error`` (in the air ``max_error_air``) from the desired one for ``max_error_time``
    (e.g. the controller stopped in FAULT).

    Attributes
    ----------
    demo_pass : DemoPass
    transfer : Segment or None
        Played first.
    result : PlayerResult or None
        Set when the player is finished.
    """

    demo_pass: DemoPass
    transfer: Segment | None = None
    contact_fraction: float = 0.8
    settle_time: float = 0.2
    contact_timeout: float = 4.0
    release_force: float = 0.5
    lost_contact_time: float = 1.0
    max_error: float = 0.01
    max_error_air: float = 0.05
    max_error_time: float = 1.0
    arrive_tolerance: float = 0.003
    arrive_timeout: float = 5.0
    still_speed: float = 0.0005
    still_window: float = 0.1
    result: PlayerResult | None = None
    _segments: list[Segment] = field(default_factory=list, init=False, repr=False)
    _k: int = field(default=0, init=False, repr=False)
    _t0: float | None = field(default=None, init=False, repr=False)
    _seg_t0: float = field(default=0.0, init=False, repr=False)
    _settled_since: float | None = field(default=None, init=False, repr=False)
    _lost_since: float | None = field(default=None, init=False, repr=False)
    _far_since: float | None = field(default=None, init=False, repr=False)
    _still_from: tuple[float, Array] | None = field(default=None, init=False, repr=False)
    _pass_t0: float | None = field(default=None, init=False, repr=False)
    _pass_time: float = field(default=0.0, init=False, repr=False)
    _failure: str = field(default="", init=False, repr=False)
    _released: int = field(default=-1, init=False, repr=False)
    _last: Command | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self._segments = ([self.transfer] if self.transfer is not None else []) + list(self.demo_pass.segments)

    @property
    def finished(self) -> bool:
        return self.result is not None

    @property
    def segment(self) -> str:
        """Name of the segment being played ('aborting' while lifting after a failure, '' when
        finished)."""
        if self.finished:
            return ""
        if self._failure:
            return "aborting"
        return self._segments[self._k].name

    def step(self, now: float, fn: float | None = None, p: ArrayLike | None = None) -> Command:
        """The command for time ``now`` (s, any monotonic clock) given the measured normal force
        ``fn`` (N) and TCP position ``p`` (3,) m (None while unknown)."""
        if self._t0 is None:
            self._t0 = self._seg_t0 = now
        if self.finished:
            assert self._last is not None
            return Command(self._last.p, self._last.q, 0.0, "")
        while True:
            seg = self._segments[self._k]
            local = now - self._seg_t0
            held = (seg.wait_for_contact or seg.wait_to_arrive) and not self._failure and self._released != self._k
            if local <= seg.duration or held:
                break
            if self._k + 1 == len(self._segments):
                return self._finish(now)
            self._leave(seg.name, self._seg_t0 + seg.duration)
            self._seg_t0 += seg.duration
            self._k += 1
        pd, qd, fd = seg.sample(local)
        if not self._failure:
            self._monitor(seg, now, local, pd, fd, fn, p)
            if self._failure:
                return self.step(now, fn, p)
        if seg.name == "pass" and self._pass_t0 is None:
            self._pass_t0 = now
        self._last = Command(pd, qd, fd, self.segment)
        return self._last

    # -- internals ----------------------------------------------------------------------------
    def _leave(self, name: str, at: float) -> None:
        if name == "pass" and self._pass_t0 is not None:
            self._pass_time = at - self._pass_t0

    def _monitor(self, seg: Segment, now: float, local: float, pd: Array, fd: float,
                 fn: float | None, p: ArrayLike | None) -> None:
        if p is not None:
            err = float(np.linalg.norm(np.asarray(p, float) - pd))
            if err > (self.max_error_air if seg.name in ("transfer", "approach", "lift") else self.max_error):
                self._far_since = now if self._far_since is None else self._far_since
                if now - self._far_since > self.max_error_time:
                    return self._fail(now, f"the tool stayed {err * 1e3:.1f} mm from the desired pose during "
                                           f"{seg.name} (controller in FAULT?)")
            else:
                self._far_since = None
        if seg.wait_for_contact and local > seg.duration:
            if fn is not None and fn >= self.contact_fraction * fd:
                self._settled_since = now if self._settled_since is None else self._settled_since
                if now - self._settled_since >= self.settle_time:
                    self._release(seg, now)  # contact made: the next segment starts now
            else:
                self._settled_since = None
                if local - seg.duration > self.contact_timeout:
                    got = "no force reading" if fn is None else f"{fn:.1f} N"
                    return self._fail(now, f"no contact within {self.contact_timeout:g} s of touching "
                                           f"({got}, {fd:.1f} N asked)")
        if seg.wait_to_arrive and local > seg.duration:
            pa = None if p is None else np.asarray(p, float)
            there = pa is not None and np.linalg.norm(pa - pd) < self.arrive_tolerance
            if there and self._still(now, pa):
                self._release(seg, now)
            elif local - seg.duration > self.arrive_timeout:
                return self._fail(now, f"the tool did not arrive at the end of the {seg.name} within "
                                       f"{self.arrive_timeout:g} s" + ("" if not there else " (it did not come to rest)"))
            elif not there:
                self._still_from = None
        if seg.name == "pass":
            if fn is not None and fn < self.release_force:
                self._lost_since = now if self._lost_since is None else self._lost_since
                if now - self._lost_since > self.lost_contact_time:
                    frac = 100.0 * local / seg.duration
                    return self._fail(now, f"contact lost at {frac:.0f} % of the line ({fn:.1f} N)")
            else:
                self._lost_since = None
        return None

    def _still(self, now: float, p: Array) -> bool:
        """Whether the tool has stayed within ``still_speed * still_window`` of where it was
        ``still_window`` s ago (the reference restarts whenever it moves further)."""
        if self._still_from is None or np.linalg.norm(p - self._still_from[1]) > self.still_speed * self.still_window:
            self._still_from = (now, p)
        return now - self._still_from[0] >= self.still_window

    def _release(self, seg: Segment, now: float) -> None:
        # End a held segment now: the next cycle moves on to the next segment.
        self._released = self._k
        self._seg_t0 = now - seg.duration
        self._settled_since = self._still_from = None

    def _fail(self, now: float, why: str) -> None:
        # Give up: drop what is left and lift the tool along its axis from the last command.
        self._failure = why
        if self._pass_t0 is not None and self._segments[self._k].name == "pass":
            self._pass_time = now - self._pass_t0
        src = self._last if self._last is not None else Command(*self._segments[self._k].sample(0.0), "")
        back = -quat.rotate(src.q, [0.0, 0.0, 1.0])
        style = CELL_STYLE
        abort = straight_segment("lift", src.p, src.p + style.clearance * back, src.q, 0.0,
                                 style.clearance / style.lift_speed, style.rate)
        self._segments = self._segments[: self._k] + [abort]
        self._k = len(self._segments) - 1
        self._seg_t0 = now

    def _finish(self, now: float) -> Command:
        assert self._t0 is not None
        total = now - self._t0
        if self._failure:
            self.result = PlayerResult(False, self._failure, self._pass_time, total)
        else:
            if any(seg.name == "pass" for seg in self._segments):
                msg = f"{self.demo_pass.description}: line {self._pass_time:.2f} s, whole pass {total:.2f} s"
            else:
                msg = f"{self.demo_pass.description} in {total:.2f} s"
            self.result = PlayerResult(True, msg, self._pass_time, total)
        last = self._segments[-1]
        self._last = Command(last.p[-1].copy(), last.q[-1].copy(), 0.0, "")
        return self._last
