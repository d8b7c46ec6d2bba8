"""How the nodes end on a signal: the two ways, each in one place.

- :func:`interrupt_on`: the signal raises ``KeyboardInterrupt`` in the main thread, which
  :func:`~.runner.run_node` turns into a normal shutdown (``destroy_node``, then the context).
  ``run_node`` does this for SIGTERM; the stepper also for SIGINT, so that Ctrl-C does not let
  rclpy's own SIGINT handler invalidate the context before ``destroy_node`` has ended a running
  pass with its zero-force set-point.
- :func:`leave_spin_on`: the signal only wakes the executor through a guard condition, whose
  callback then leaves ``spin`` (``ExternalShutdownException``) between two callbacks, so a
  signal never lands in the middle of one (the recorder closes its bag completely, the player
  stops its thread). The player also triggers the returned guard condition itself to leave.

A Python signal handler runs only when the executor's wait returns: a node whose executor may
have nothing else to wake it keeps a timer (:func:`keep_waking`) that bounds that wait.
"""
from __future__ import annotations

import signal
from typing import Any

from rclpy.executors import ExternalShutdownException
from rclpy.guard_condition import GuardCondition
from rclpy.node import Node
from rclpy.timer import Timer

#: Longest wait, s, of an executor before a Python signal handler runs (:func:`keep_waking`).
WAKE_PERIOD = 0.1


def _raise_interrupt(_signo: int, _frame: Any) -> None:
    raise KeyboardInterrupt


def interrupt_on(*signums: signal.Signals) -> None:
    """Each of ``signums`` raises ``KeyboardInterrupt`` in the main thread from now on."""
    for signum in signums:
        signal.signal(signum, _raise_interrupt)


def _leave_spin() -> None:
    raise ExternalShutdownException()


def leave_spin_on(node: Node, *signums: signal.Signals) -> GuardCondition:
    """Each of ``signums`` wakes ``node``'s executor, which then leaves ``spin``; returns the
    guard condition (trigger it to leave the same way)."""
    guard = node.create_guard_condition(_leave_spin)

    def _wake(_signo: int, _frame: Any) -> None:
        try:
            guard.trigger()
        except Exception:  # a second signal while shutting down: the node is already going
            pass

    for signum in signums:
        signal.signal(signum, _wake)
    return guard


def keep_waking(node: Node, period: float = WAKE_PERIOD) -> Timer:
    """A do-nothing timer on ``node``: its executor's wait, and so a signal's wait, lasts at
    most ``period`` s."""
    return node.create_timer(period, lambda: None)


__all__ = ["WAKE_PERIOD", "interrupt_on", "keep_waking", "leave_spin_on"]
