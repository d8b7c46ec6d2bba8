"""``geo-dmp bench nodes``: the dmp_stepper's 1 kHz stream, measured from another process.

The stepper runs as its own process (``.venv/bin/dmp_stepper``, on a ROS_DOMAIN_ID of its own,
discovery on this machine) and learns a slow chamfer pass from a CSV so that one pass outlasts
the measurement. This (the bench) process is the subscriber (:class:`~.stream_monitor.
StreamMonitor`): it starts the pass, records the receive time and header stamp of every
``grind/desired_pose``, echoes every 8th set-point back as ``tool_pose`` (the impedance
controller's 125 Hz, so the stepper runs closed loop), and samples the CPU time of both
processes from ``/proc/<pid>/stat`` over the window, and the CPU time the host stole from this
virtual machine (``/proc/stat``), which no priority inside it can win back.

Reported: mean rate, period deviation |period - 1/rate| (p50, p99, max) and largest gap, from
the receive times (what a subscriber sees) and from the header stamps (when the stepper
published), the stepper's own count of missed periods, and CPU per process in % of one core.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import Any

from ..dds_env import apply_local_dds
from .measure import cpu_seconds, sleep_loop_baseline, steal_seconds, stream_stats
from .output import BenchError, print_rows, write_json
from .processes import BIN, ros_env, start_process, stop_process

#: Targets of issue 5 for the stepper on this machine (the rate target scales with ``--rate``).
RATE_TARGET_HZ = 999.5
P99_DEVIATION_TARGET_US = 300.0
MAX_GAP_TARGET_MS = 5.0
CPU_TARGET_PERCENT = 25.0


def run_stepper_stream_bench(args: argparse.Namespace) -> int:
    """Run ``geo-dmp bench nodes`` with the command's (validated) arguments: print the table,
    write ``args.out``; returns the exit code. Raises :class:`~.output.BenchError` when
    nothing could be measured."""
    from ..core.craftsman import CHAMFER_EXPERIMENT_STYLE, chamfer_demonstration
    from ..core.parts import CHAMFER_PART
    from ..io.csv_io import write_demo_csv

    apply_local_dds(os.environ)  # before rclpy: DDS on this machine, as the nodes get it
    from .stream_monitor import StreamMonitor  # rclpy only from here on

    arc = CHAMFER_PART.radius * CHAMFER_PART.sweep
    move_s = args.duration + args.warmup + 15.0  # one pass outlasts the window
    mean_speed = arc / move_s
    style = CHAMFER_EXPERIMENT_STYLE.replace(feed_speed=(mean_speed, mean_speed), rest=0.5)
    noisy, _ = chamfer_demonstration(style=style)
    env = ros_env(args.domain)
    period = 1.0 / args.rate
    cpu: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="bench_nodes_") as tmp:
        csv = Path(tmp) / "chamfer_slow.csv"
        write_demo_csv(csv, noisy)
        log = Path(tmp) / "dmp_stepper.log"
        proc = start_process(
            [str(BIN / "dmp_stepper"), "--ros-args", "-p", f"demo_csv:={csv}", "-p", f"method:={args.method}",
             "-p", f"rate_hz:={float(args.rate)}", "-p", f"thread_priority:={int(args.stepper_priority)}"], env, log)
        monitor = None
        try:
            monitor = StreamMonitor(args.domain, echo_every=args.echo_every)

            def on_window(edge: str) -> None:
                cpu[f"stepper_{edge}"] = cpu_seconds(proc.pid)
                cpu[f"bench_{edge}"] = cpu_seconds()
                cpu[f"wall_{edge}"] = time.monotonic()
                cpu[f"steal_{edge}"] = steal_seconds()

            print(f"bench nodes: dmp_stepper (pid {proc.pid}, domain {args.domain}) learning a "
                  f"{move_s:.0f} s chamfer pass; measuring {args.duration:g} s after {args.warmup:g} s of warm-up ...",
                  flush=True)
            rec = monitor.measure(args.duration, args.warmup, on_window, priority=args.subscriber_priority)
        except (TimeoutError, RuntimeError) as exc:
            raise BenchError(f"{exc}; stepper log: {log.read_text()[-1500:]}") from exc
        finally:
            if monitor is not None:
                monitor.close()
            code = stop_process(proc)
            stepper_log = log.read_text(errors="replace")
    if len(rec.recv_ns) < 2:
        raise BenchError(f"no stream recorded; stepper log: {stepper_log[-1500:]}")
    wall = cpu["wall_end"] - cpu["wall_begin"]
    recv = stream_stats(rec.recv_ns, period)
    stamp = stream_stats(sorted(rec.stamp_ns), period)
    cpu_pct = {"dmp_stepper": 100.0 * (cpu["stepper_end"] - cpu["stepper_begin"]) / wall,
               "bench_subscriber": 100.0 * (cpu["bench_end"] - cpu["bench_begin"]) / wall}
    # The stepper's own count: its final status for the stopped pass.
    missed = next((s.get("missed_periods") for s in reversed(rec.statuses) if s.get("missed_periods") is not None),
                  None)
    rate_target = RATE_TARGET_HZ * args.rate / 1000.0
    baseline = sleep_loop_baseline(args.baseline, args.rate, args.subscriber_priority) if args.baseline > 0 else None
    checks = {
        "mean_rate": recv["mean_hz"] >= rate_target,
        "p99_deviation": recv["deviation_us"]["p99"] <= P99_DEVIATION_TARGET_US,
        "no_gap_over_5ms": recv["max_gap_ms"] <= MAX_GAP_TARGET_MS,
        "stepper_cpu": cpu_pct["dmp_stepper"] < CPU_TARGET_PERCENT,
    }
    results: dict[str, Any] = {
        "machine": {"cpus": os.cpu_count(), "load_avg": list(os.getloadavg())},
        "config": {"duration_s": args.duration, "warmup_s": args.warmup, "method": args.method,
                   "rate_hz": args.rate, "echo_every": args.echo_every, "domain": args.domain,
                   "stepper_priority": args.stepper_priority, "subscriber_priority": args.subscriber_priority},
        "monitor_notes": [s.text for s in rec.statuses if s.state == "monitor"],
        "window_s": wall,
        "received": recv,
        "stamped": stamp,
        "stepper_missed_periods": missed,
        "stepper_stop": rec.stop_message,
        "cpu_percent_of_core": cpu_pct,
        "host_steal_ms": 1e3 * (cpu["steal_end"] - cpu["steal_begin"]),
        "targets": {"mean_hz": rate_target, "p99_deviation_us": P99_DEVIATION_TARGET_US,
                    "max_gap_ms": MAX_GAP_TARGET_MS, "stepper_cpu_percent": CPU_TARGET_PERCENT},
        "checks": checks,
        "baseline_sleep_loop": baseline,
        "stepper_exit_code": code,
    }

    def verdict(ok: bool) -> str:
        return "ok" if ok else "MISSED"

    rows = [
        ("set-points received", f"{recv['n']} in {wall:.1f} s", ""),
        ("mean rate (Hz)", f"{recv['mean_hz']:.2f} received / {stamp['mean_hz']:.2f} stamped",
         f">= {rate_target:g}: {verdict(checks['mean_rate'])}"),
        ("|period - 1/rate| p50 / p99 / max (us), received",
         f"{recv['deviation_us']['p50']:.0f} / {recv['deviation_us']['p99']:.0f} / {recv['deviation_us']['max']:.0f}",
         f"p99 <= {P99_DEVIATION_TARGET_US:.0f}: {verdict(checks['p99_deviation'])}"),
        ("|period - 1/rate| p50 / p99 / max (us), stamped",
         f"{stamp['deviation_us']['p50']:.0f} / {stamp['deviation_us']['p99']:.0f} / {stamp['deviation_us']['max']:.0f}", ""),
        ("largest gap (ms) received / stamped", f"{recv['max_gap_ms']:.2f} / {stamp['max_gap_ms']:.2f}",
         f"<= {MAX_GAP_TARGET_MS:g}: {verdict(checks['no_gap_over_5ms'])}"),
        ("missed periods (stepper's count)", "?" if missed is None else str(missed), ""),
        ("CPU dmp_stepper (% of a core)", f"{cpu_pct['dmp_stepper']:.1f}",
         f"< {CPU_TARGET_PERCENT:g}: {verdict(checks['stepper_cpu'])}"),
        ("CPU bench subscriber (% of a core)", f"{cpu_pct['bench_subscriber']:.1f}", ""),
        ("CPU stolen by the host in the window (ms)", f"{results['host_steal_ms']:.0f}", ""),
        ("load average (1, 5, 15 min)", ", ".join(f"{v:.2f}" for v in results["machine"]["load_avg"]), ""),
    ]
    if baseline is not None:
        rows += [
            (f"bare sleep loop, no ROS, {args.baseline:g} s: rate (Hz)", f"{baseline['mean_hz']:.2f}", ""),
            ("  |period - 1/rate| p50 / p99 / max (us)",
             f"{baseline['deviation_us']['p50']:.0f} / {baseline['deviation_us']['p99']:.0f} / "
             f"{baseline['deviation_us']['max']:.0f}", ""),
            ("  largest gap (ms), host steal (ms)", f"{baseline['max_gap_ms']:.2f}, {baseline['host_steal_ms']:.0f}", ""),
        ]
    print_rows(rows, 36)
    write_json(results, args.out)
    return 0
