"""SCHED_FIFO for a process's threads while a real-time stream runs (Linux; no-op elsewhere).

An rclpy process that streams at 1 kHz is more than its loop thread: the loop needs the GIL
(shared with the executor thread) and takes and publishes through locks the middleware's own
threads hold. On a busy machine any of them preempted by unrelated work holds the stream back,
so :func:`promote_threads` raises the calling thread to ``priority`` and every other thread of
the process that runs with normal scheduling to lower real-time priorities, and
:func:`restore_threads` puts them back. Where real-time scheduling is not permitted nothing
changes and the reason is returned.

Real-time priority is not enough in a virtual machine: a CPU with nothing to run halts, and a
halted virtual CPU is woken by its host, which takes milliseconds when the host is busy. On this
project's 2-core VM a SCHED_FIFO thread sleeping to 1 ms deadlines woke p99 2.0 ms late and the
host counted 1.3 s of 10 as stolen; the cell in a 20 s chamfer pass missed 1176 of its
stepper's periods with 8.1 s stolen. So a promotion also asks the kernel's PM QoS for a CPU wake-up
latency of :data:`CPU_LATENCY_US` (``/dev/cpu_dma_latency``, held while the promotion lasts, as
``cyclictest`` does): the idle CPUs then poll instead of halting (their poll time still counts
as idle), and the same sleeper woke p99 0.06 ms late with 0.05 s stolen. The environment
variable ``GEO_DMP_CPU_LATENCY`` sets the request in microseconds, or ``off``.
"""
from __future__ import annotations

import os
import struct
import threading
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable, Iterator


CPU_LATENCY_US = 0
"""The CPU wake-up latency a promotion asks for, us (0: idle CPUs poll, never halt)."""
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"
CPU_LATENCY_ENV = "GEO_DMP_CPU_LATENCY"


def request_cpu_latency(device: str = CPU_LATENCY_DEVICE) -> tuple[int | None, str]:
    """Ask PM QoS for the CPU wake-up latency :data:`CPU_LATENCY_US` (or ``$GEO_DMP_CPU_LATENCY``).

    Returns
    -------
    fd : int or None
        The open request: it holds until this descriptor is closed (or the process ends).
    refused : str
        Why there is no request ("" when it was made; "off" when the environment turned it off).
    """
    value = os.environ.get(CPU_LATENCY_ENV, "").strip()
    if value.lower() == "off":
        return None, "off"
    try:
        us = int(value) if value else CPU_LATENCY_US
    except ValueError:
        return None, f"{CPU_LATENCY_ENV}={value!r} is neither a number of microseconds nor 'off'"
    if us < 0:
        return None, f"{CPU_LATENCY_ENV}={us} is negative"
    try:
        fd = os.open(device, os.O_WRONLY)
    except OSError as exc:
        return None, f"CPU latency request not permitted ({device}: {exc.strerror})"
    try:
        os.write(fd, struct.pack("i", us))
    except OSError as exc:
        os.close(fd)
        return None, f"CPU latency request refused ({device}: {exc.strerror})"
    return fd, ""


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
    latency_fd : int or None
        The open CPU wake-up latency request (:func:`request_cpu_latency`), if any.
    latency_refused : str
        Why there is no such request ("" when it was made, "off" when turned off).
    """

    caller: bool = False
    others: list[int] = field(default_factory=list)
    refused: str = ""
    latency_fd: int | None = None
    latency_refused: str = ""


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
    later keep normal scheduling, unless the calling thread creates them. Once the caller runs at
    SCHED_FIFO the CPU wake-up latency is requested too (:func:`request_cpu_latency`).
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
    out.latency_fd, out.latency_refused = request_cpu_latency()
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
    if promotion.latency_fd is not None:
        os.close(promotion.latency_fd)
        promotion.latency_fd = None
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
    elif promotion.latency_refused and promotion.latency_refused != "off":
        warn(f"{promotion.latency_refused}: idle CPUs may halt, and wake late, while {what} runs")
    try:
        yield promotion
    finally:
        restore_threads(promotion)
