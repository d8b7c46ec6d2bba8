"""Spinning an executor for a while or until something holds: what every probe and client of
the tests and benches does between its checks."""
from __future__ import annotations

import time
from typing import Callable

from rclpy.executors import Executor


def spin_for(executor: Executor, seconds: float, step: float = 0.01) -> None:
    """Run ``executor``'s callbacks for ``seconds`` (s), waiting at most ``step`` s at a time."""
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        executor.spin_once(timeout_sec=min(step, left))


def spin_until(executor: Executor, cond: Callable[[], bool], timeout: float, step: float = 0.01) -> bool:
    """Run ``executor``'s callbacks until ``cond()`` holds or ``timeout`` (s) passes; the last
    ``cond()``."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        executor.spin_once(timeout_sec=step)
    return cond()
