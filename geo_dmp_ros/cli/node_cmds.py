"""``geo-dmp bench nodes``: the dmp_stepper's 1 kHz stream, measured from another process
(the bench: :mod:`geo_dmp_ros.bench.stepper_stream`).

The stepper runs as its own process (``.venv/bin/dmp_stepper``, on a ROS_DOMAIN_ID of its own,
discovery on this machine) and learns a slow chamfer pass from a CSV so that one pass outlasts
the measurement. This (the bench) process is the subscriber: it starts the pass, records the
receive time and header stamp of every ``grind/desired_pose``, echoes every 8th set-point back
as ``tool_pose`` (the impedance controller's 125 Hz, so the stepper runs closed loop), and
samples the CPU time of both processes from ``/proc/<pid>/stat`` over the window, and the CPU
time the host stole from this virtual machine (``/proc/stat``), which no priority inside it
can win back.

Reported: mean rate, period deviation |period - 1/rate| (p50, p99, max) and largest gap, from
the receive times (what a subscriber sees) and from the header stamps (when the stepper
published), the stepper's own count of missed periods, and CPU per process in % of one core.
"""
from __future__ import annotations

import argparse

from .main import CliError, Command

BENCH_DOMAIN_ID = 69


def _add_bench_nodes(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=30.0, help="measuring window, s")
    p.add_argument("--warmup", type=float, default=2.0, help="seconds of streaming before the window")
    p.add_argument("--method", default="geo", help="stepper method: geo | quat | riemannian")
    p.add_argument("--rate", type=float, default=1000.0, help="stepper rate_hz")
    p.add_argument("--echo-every", type=int, default=8,
                   help="echo every Nth set-point as tool_pose (0 = no feedback)")
    p.add_argument("--subscriber-priority", type=int, default=40,
                   help="SCHED_FIFO priority of the measuring subscriber during the window (0 = normal)")
    p.add_argument("--stepper-priority", type=int, default=50, help="the stepper's thread_priority parameter")
    p.add_argument("--baseline", type=float, default=0.0,
                   help="then run a bare sleep loop (no ROS) this many seconds: the machine's own floor")
    p.add_argument("--domain", type=int, default=BENCH_DOMAIN_ID, help="ROS_DOMAIN_ID of the run")
    p.add_argument("--out", default="bench_nodes.json", help="JSON file for the results")


def _run_bench_nodes(args: argparse.Namespace) -> int:
    if args.duration <= 0 or args.warmup < 0:
        raise CliError("--duration must be > 0 and --warmup >= 0")
    if not 0 <= args.domain <= 101:
        raise CliError("--domain must be in 0-101")
    from ..bench.stepper_stream import run_stepper_stream_bench

    return run_stepper_stream_bench(args)


BENCHES = {
    "nodes": Command("dmp_stepper rate, period jitter, gaps and CPU, measured from another process",
                     _add_bench_nodes, _run_bench_nodes),
}
