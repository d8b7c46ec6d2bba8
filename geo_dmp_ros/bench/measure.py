"""What the benches measure a process and the machine by: CPU time from ``/proc``, the CPU the
host stole, the rate and period statistics of a stream of event times, and a bare sleep loop
as the machine's own floor."""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np


def stream_stats(times_ns: Sequence[int], period_s: float) -> dict[str, float]:
    """Rate and period statistics of a stream of event times.

    Parameters
    ----------
    times_ns : sequence of int
        Event times, ns, non-decreasing (at least 2).
    period_s : float
        Nominal period, s.

    Returns
    -------
    dict
        ``n``, ``mean_hz``, ``deviation_us`` (p50, p99, max of |period - period_s|),
        ``max_gap_ms``, ``gaps_over_5ms``.
    """
    t = np.asarray(times_ns, dtype=np.int64)
    if t.size < 2:
        raise ValueError(f"need at least 2 events for stream statistics, got {t.size}")
    periods = np.diff(t) * 1e-9
    if np.any(periods < 0):
        raise ValueError("event times must be non-decreasing")
    dev_us = np.abs(periods - period_s) * 1e6
    return {
        "n": int(t.size),
        "mean_hz": float((t.size - 1) / ((t[-1] - t[0]) * 1e-9)),
        "deviation_us": {"p50": float(np.percentile(dev_us, 50)), "p99": float(np.percentile(dev_us, 99)),
                         "max": float(dev_us.max())},
        "max_gap_ms": float(periods.max() * 1e3),
        "gaps_over_5ms": int(np.count_nonzero(periods > 0.005)),
    }


def cpu_seconds(pid: int | str = "self") -> float:
    """User + system CPU time (s) of a process (all its threads) from ``/proc/<pid>/stat``."""
    text = Path(f"/proc/{pid}/stat").read_text()
    fields = text[text.rindex(")") + 2:].split()  # after "pid (comm) ": field 3 is fields[0]
    utime, stime = int(fields[11]), int(fields[12])
    return (utime + stime) / os.sysconf("SC_CLK_TCK")


def steal_seconds() -> float:
    """CPU time stolen from this (virtual) machine by its host so far, s, all CPUs together
    (``/proc/stat``): while a vCPU is descheduled no thread in it runs, at any priority."""
    fields = Path("/proc/stat").read_text().splitlines()[0].split()
    return int(fields[8]) / os.sysconf("SC_CLK_TCK") if len(fields) > 8 else 0.0


def sleep_loop_baseline(seconds: float, rate: float, priority: int) -> dict[str, Any]:
    """The machine's own floor: a bare Python loop sleeping to absolute deadlines (no ROS, no
    work), at SCHED_FIFO ``priority`` where permitted, for ``seconds``. Returns its wake-up
    times' :func:`stream_stats`, the wake-up lateness (p50, p99, max, us) and the host steal."""
    period_ns = int(round(1e9 / rate))
    fifo = False
    if priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            fifo = True
        except (OSError, AttributeError):
            pass
    wakes: list[int] = []
    steal0 = steal_seconds()
    try:
        t0 = time.monotonic_ns()
        end = t0 + int(seconds * 1e9)
        k = 0
        while True:
            k += 1
            deadline = t0 + k * period_ns
            now = time.monotonic_ns()
            if now >= end:
                break
            if now < deadline:
                time.sleep((deadline - now) * 1e-9)
            else:
                k += (now - deadline) // period_ns
            wakes.append(time.monotonic_ns())
    finally:
        if fifo:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    stats: dict[str, Any] = stream_stats(wakes, 1.0 / rate)
    stats["fifo"] = fifo
    stats["host_steal_ms"] = 1e3 * (steal_seconds() - steal0)
    return stats
