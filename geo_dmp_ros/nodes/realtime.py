"""SCHED_FIFO for a process's threads while a real-time stream runs (Linux; no-op elsewhere).

An rclpy process that streams at 1 kHz is more than its loop thread: the loop needs the GIL
(shared with the executor thread) and takes and publishes through locks the middleware's own
threads hold. On a busy machine any of them preempted by unrelated work holds the stream back,
so :func:`promote_threads` raises the calling thread to ``priority`` and every other thread of
the process that runs with normal scheduling to lower real-time priorities, and
:func:`restore_threads` puts them back. Where real-time scheduling is not permitted nothing
changes and the reason is returned.
"""
from __future__ import annotations

import os
import threading
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable, Iterator


@dataclass
class Promotion:
    """What :func:`promote_threads` changed.

    Attributes
    ----------
    caller : bool
        The calling thread runs at SCHED_FIFO.
    others : list of int
        Thread ids raised from normal scheduling (to be restored).
    refused : str
        Why real-time scheduling is unavailable ("" when it worked).
    """

    caller: bool = False
    others: list[int] = field(default_factory=list)
    refused: str = ""


def checked_priority(value: int) -> int:
    """A ``thread_priority`` parameter: a SCHED_FIFO priority 1-99, or 0 for normal scheduling;
    ValueError otherwise."""
    priority = int(value)
    if not 0 <= priority <= 99:
        raise ValueError(f"thread_priority must be in [0, 99], got {priority}")
    return priority


def promote_threads(priority: int, favoured: dict[int, int] | None = None, others: int | None = None) -> Promotion:
    """Raise the calling thread to SCHED_FIFO ``priority``, the other threads of this process
    to ``others`` (default ``priority - 2``; ``favoured`` maps thread ids to their own priority).

    Only threads that run with normal scheduling (SCHED_OTHER) are touched. Threads created
    later keep normal scheduling, unless the calling thread creates them.
    """
    out = Promotion()
    if priority <= 0:
        return out
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        out.refused = f"SCHED_FIFO priority {priority} not permitted: {exc}"
        return out
    out.caller = True
    me = threading.get_native_id()
    low = max(1, priority - 2) if others is None else max(1, others)
    favoured = favoured or {}
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = list(favoured)
    for tid in tids:
        if tid == me:
            continue
        try:
            if os.sched_getscheduler(tid) != os.SCHED_OTHER:
                continue
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(max(1, favoured.get(tid, low))))
            out.others.append(tid)
        except OSError:  # the thread ended meanwhile
            continue
    return out


def restore_threads(promotion: Promotion) -> None:
    """Back to normal scheduling for everything :func:`promote_threads` raised (call it from the
    same thread)."""
    for tid in promotion.others:
        try:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            continue
    promotion.others = []
    if promotion.caller:
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
        promotion.caller = False


@contextmanager
def promoted(priority: int, warn: Callable[[str], None], what: str,
             favoured: dict[int, int] | None = None) -> Iterator[Promotion]:
    """:func:`promote_threads` for the block, :func:`restore_threads` after it; a refusal is
    passed to ``warn`` as "<why>: <what> runs with normal scheduling"."""
    promotion = promote_threads(priority, favoured)
    if promotion.refused:
        warn(f"{promotion.refused}: {what} runs with normal scheduling")
    try:
        yield promotion
    finally:
        restore_threads(promotion)
