"""The F/T readings as the control cycle sees them: a per-cycle boxcar and a 20 ms pressing mean.

The F/T sensor reads faster than the control law runs (1 kHz readings, a 125 Hz cycle).
:class:`FtWindow` takes every accepted reading (:meth:`FtWindow.add`) and gives each cycle

- **the law's wrench** (:meth:`FtWindow.cycle_wrench`): the mean of the readings since the
  last cycle, an anti-alias boxcar over the control period (one 1 kHz sample every 8 ms folded
  the tool's ~116 Hz contact ripple into a few hertz the force loop chased), or the cycle's
  strongest reading when that one presses harder than ``max_force``, so the force limit holds
  for every raw reading; the latest reading when none came;
- **the pressing mean** (:meth:`FtWindow.pressing_mean`): the mean normal force over the
  readings of the last :data:`PRESSING_WINDOW_NS` by their stamps (whatever the driver's
  rate), for deciding whether the tool presses: a moving arm's F/T reading carries the tool's
  inertia, a few newtons of zero-mean ripple that is not contact
  (:meth:`~geo_dmp_ros.robot.controller.GrindingController.pressing`).

Readings are wrenches (6,) in the sensor frame, environment on tool, N and N m; the normal
force is ``fn = -w[2]`` (positive = the tool presses). No ROS: stamps are integer nanoseconds.
"""
from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Whether the tool presses is judged on the mean normal force over this long (by the readings'
#: stamps, whatever the driver's rate), ns.
PRESSING_WINDOW_NS = 20_000_000


class FtWindow:
    """The F/T readings since the last control cycle, and the normal force over the last 20 ms.

    Parameters
    ----------
    window_ns : int
        Span of the pressing mean, ns (default :data:`PRESSING_WINDOW_NS`).

    Attributes
    ----------
    latest : ndarray, shape (6,)
        The newest reading (zeros before the first), sensor frame, N and N m.
    """

    def __init__(self, window_ns: int = PRESSING_WINDOW_NS) -> None:
        self.window_ns = window_ns
        self.latest: Array = np.zeros(6)
        self._sum = np.zeros(6)
        self._count = 0
        self._peak: Array = np.zeros(6)
        self._recent: deque[tuple[int, float]] = deque()  # (stamp ns, fn) over window_ns
        self._fn_sum = 0.0  # their sum

    @property
    def count(self) -> int:
        """Readings since the last :meth:`cycle_wrench`."""
        return self._count

    def add(self, stamp_ns: int, w: Array) -> None:
        """Take one accepted reading.

        Parameters
        ----------
        stamp_ns : int
            The reading's stamp, ns. A stamp before the previous one (the driver restarted, its
            clock went back) empties the pressing window first.
        w : ndarray, shape (6,)
            The wrench, sensor frame (environment on tool), N and N m; kept by reference.
        """
        self.latest = w
        self._sum += w
        self._count += 1
        if -w[2] > -self._peak[2] or self._count == 1:
            self._peak = w
        recent = self._recent
        if recent and stamp_ns < recent[-1][0]:
            recent.clear()  # the driver's clock went back (it restarted)
            self._fn_sum = 0.0
        fn = float(-w[2])
        recent.append((stamp_ns, fn))
        self._fn_sum += fn
        while recent[0][0] < stamp_ns - self.window_ns:
            self._fn_sum -= recent.popleft()[1]

    def cycle_wrench(self, max_force: float) -> Array:
        """The wrench the law sees this cycle, and a fresh start for the next cycle's readings.

        Parameters
        ----------
        max_force : float
            The law's force limit, N: a cycle whose strongest reading presses harder
            (``-w[2] > max_force``) gets that reading instead of the mean.

        Returns
        -------
        ndarray, shape (6,)
            The mean of the readings since the last call, the strongest of them when it is over
            ``max_force``, or :attr:`latest` when none came; sensor frame, N and N m.
        """
        n = self._count
        w = self._sum / n if n else self.latest
        if n and -self._peak[2] > max_force:
            w = self._peak
        self._sum[:] = 0.0
        self._count = 0
        return w

    def pressing_mean(self) -> float | None:
        """Mean normal force ``-w[2]`` (N) of the readings stamped within the last ``window_ns``
        of the newest one; None before any reading."""
        recent = self._recent
        return self._fn_sum / len(recent) if recent else None


__all__ = ["PRESSING_WINDOW_NS", "FtWindow"]
