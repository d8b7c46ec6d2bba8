"""``geo-dmp bench faults``: inject each fault into a running sim_bridge + impedance_controller
and print what survived, what was lost and the time to a safe state.

The bench starts its own bridge and controller (package configuration, default parameters) on
``--domain`` (discovery on this machine only), plays the faults of
:func:`geo_dmp_ros.bench.faults.run_fault_bench` in turn (each from a fresh pressing
state, cleared with ``~/reset_fault``), stops every node it started and writes the rows as
JSON. It needs rclpy (the probe is a ROS node); the other ``geo-dmp`` commands do not.
"""
from __future__ import annotations

import argparse
import os
import time

from ..bench.output import write_json
from .main import CliError, Command

BENCH_DOMAIN_ID = 101  # the fault bench's own ROS_DOMAIN_ID


def _add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--domain", type=int, default=BENCH_DOMAIN_ID, help="ROS_DOMAIN_ID for the bench's nodes (0-101)")
    p.add_argument("--out", default="bench_faults.json", help="JSON file for the results")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def _fmt_ms(v: float | None) -> str:
    return "-" if v is None else f"{v:.0f}"


def _run(args: argparse.Namespace) -> int:
    if not 0 <= args.domain <= 101:
        raise CliError(f"--domain must be 0-101, got {args.domain}")
    try:
        from ..bench.faults import rows_as_dicts, run_fault_bench
    except ImportError as exc:
        raise CliError(f"bench faults needs rclpy and the ROS message packages: {exc}") from None

    t0 = time.monotonic()
    log = (lambda _s: None) if args.quiet else (lambda s: print(s, flush=True))
    log(f"bench faults: starting sim_bridge + impedance_controller on ROS_DOMAIN_ID={args.domain}")
    try:
        rows, info = run_fault_bench(args.domain, log)
    except RuntimeError as exc:
        raise CliError(str(exc)) from None
    head = ("fault", "survived", "what was lost", "detected (ms)", "safe (ms)", "safe after detection (ms)")
    table = [(r.fault, "yes" if r.survived else "NO", r.lost, _fmt_ms(r.detect_ms), _fmt_ms(r.safe_ms),
              _fmt_ms(r.safe_ms - r.detect_ms if r.safe_ms is not None and r.detect_ms is not None
                      and r.safe_ms >= r.detect_ms else None)) for r in rows]
    widths = [max(len(head[i]), *(len(row[i]) for row in table)) for i in range(len(head))]
    widths[2] = min(widths[2], 70)
    line = "  ".join(f"{{:<{w}}}" for w in widths)
    print(line.format(*head))
    print(line.format(*("-" * w for w in widths)))
    for row in table:
        print(line.format(*row))
    print("detected: the controller's ~/status reports it; safe: normal force < 1 N and the tool moving away "
          "(retracts), or the last joint command (driver hung); times from the injection, as the probe sees them. "
          "Injections run with the default watchdogs; the scenes are set up with relaxed ones.")
    out = {"machine": {"cpus": os.cpu_count(), "load": os.getloadavg()}, "seconds": time.monotonic() - t0,
           "domain_id": args.domain, "rows": rows_as_dicts(rows),
           "logs": {"impedance_controller": info.get("controller_log", ""), "sim_bridge": info.get("bridge_log", "")}}
    write_json(out, args.out)
    return 0 if all(r.survived for r in rows) else 1


BENCHES = {"faults": Command("inject faults into a running bridge + controller: survived, lost, time to safe",
                             _add_args, _run)}
