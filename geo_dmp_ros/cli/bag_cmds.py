"""``geo-dmp bag ...`` (info, recover, export, import) and ``geo-dmp bench recorder``.

The bag tools work offline, without ROS. The recorder benchmark is
:mod:`geo_dmp_ros.bench.recorder` (ROS processes, no rclpy in this one).
"""
from __future__ import annotations

import argparse
import json
import time

from .main import CliError, Command


# -- bag info / recover / export / import -------------------------------------------------------


def _add_bag_args(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="bag_command", required=True, metavar="ACTION")
    info = sub.add_parser("info", help="topics, types, counts and times of a bag")
    info.add_argument("bag", help="bag folder or .mcap file")
    info.add_argument("--json", action="store_true", help="print JSON instead of a table")
    rec = sub.add_parser("recover", help="turn a killed recording into a complete bag (the original is kept)")
    rec.add_argument("bag", help="bag folder without metadata.yaml, or a .mcap without footer")
    rec.add_argument("--out", help="new bag folder (default: BAG_recovered)")
    exp = sub.add_parser("export", help="write a bag's demonstration (tool pose + normal force) as CSV")
    exp.add_argument("bag")
    exp.add_argument("--out", required=True, help="CSV file (t,x,y,z,qw,qx,qy,qz,fn)")
    exp.add_argument("--pose-topic", default="tool_pose")
    exp.add_argument("--wrench-topic", default="ft_sensor/wrench")
    exp.add_argument("--time-source", choices=("auto", "header", "receive"), default="auto")
    imp = sub.add_parser("import", help="write a demonstration CSV as a bag (PoseStamped + WrenchStamped)")
    imp.add_argument("csv")
    imp.add_argument("--out", required=True, help="new bag folder")
    imp.add_argument("--wrench-rate", type=float, default=None, help="write the wrench at this rate, Hz")
    imp.add_argument("--pose-topic", default="tool_pose")
    imp.add_argument("--wrench-topic", default="ft_sensor/wrench")


def _fmt_time(ns: int) -> str:
    if not ns:
        return "-"
    return time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(ns / 1e9)) + f".{(ns // 10**6) % 1000:03d} UTC"


def _bag_info(args: argparse.Namespace) -> int:
    from ..io.bag_reader import open_bag

    info = open_bag(args.bag)
    size = sum(f.stat().st_size for f in info.files)
    if args.json:
        print(json.dumps({
            "path": str(info.path), "files": [str(f) for f in info.files], "bytes": size,
            "message_count": info.message_count, "start_ns": info.start_ns, "end_ns": info.end_ns,
            "duration_s": info.duration, "has_metadata": info.has_metadata,
            "topics": {t.name: {"type": t.msgtype, "count": t.count} for t in info.topics.values()},
        }, indent=2))
        return 0
    print(f"bag:       {info.path}{'' if info.has_metadata else ' (lone MCAP file, no metadata.yaml)'}")
    print(f"files:     {', '.join(f.name for f in info.files)} ({size / 1e6:.2f} MB)")
    print(f"start:     {_fmt_time(info.start_ns)}")
    print(f"duration:  {info.duration:.3f} s")
    print(f"messages:  {info.message_count}")
    width = max([len(t) for t in info.topics] + [5])
    print(f"{'topic':<{width}}  {'type':<36} {'count':>8} {'rate Hz':>8}")
    for t in sorted(info.topics.values(), key=lambda x: x.name):
        rate = (t.count - 1) / info.duration if info.duration > 0 and t.count > 1 else 0.0
        print(f"{t.name:<{width}}  {t.msgtype:<36} {t.count:>8} {rate:>8.1f}")
    return 0


def _bag_recover(args: argparse.Namespace) -> int:
    from ..io.bag_recover import recover_bag

    r = recover_bag(args.bag, args.out)
    print(f"recovered {r.message_count} messages from {r.source} into {r.output}")
    print(f"  read {r.bytes_read} of {r.bytes_total} bytes; stopped at: {r.note}"
          + (f"; {r.skipped_chunks} damaged chunk(s) skipped" if r.skipped_chunks else ""))
    if r.message_count:
        print(f"  span {_fmt_time(r.start_ns)} .. {_fmt_time(r.end_ns)} ({(r.end_ns - r.start_ns) / 1e9:.3f} s)")
    for topic, n in sorted(r.counts.items()):
        print(f"  {topic}: {n}")
    return 0


def _bag_export(args: argparse.Namespace) -> int:
    from ..io.bag_demo import read_demo_bag
    from ..io.csv_io import write_demo_csv

    demo = read_demo_bag(args.bag, args.pose_topic, args.wrench_topic, time_source=args.time_source)
    write_demo_csv(args.out, demo)
    print(f"{args.out}: {len(demo)} samples, {demo.duration:.3f} s, path {demo.path_length():.4f} m")
    return 0


def _bag_import(args: argparse.Namespace) -> int:
    from ..io.bag_demo import write_demo_bag
    from ..io.csv_io import read_demo_csv

    demo = read_demo_csv(args.csv)
    s = write_demo_bag(args.out, demo, pose_topic=args.pose_topic, wrench_topic=args.wrench_topic,
                       wrench_rate=args.wrench_rate)
    print(f"{s.path}: " + ", ".join(f"{k} {v}" for k, v in s.counts.items()))
    return 0


def _run_bag(args: argparse.Namespace) -> int:
    return {"info": _bag_info, "recover": _bag_recover, "export": _bag_export, "import": _bag_import}[
        args.bag_command
    ](args)


# -- bench recorder -----------------------------------------------------------------------------

#: The recorder bench's default ROS_DOMAIN_ID.
BENCH_DOMAIN_ID = 47


def _add_bench_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=60.0, help="seconds of publishing (default 60; 600 for the soak)")
    p.add_argument("--rate", type=float, default=1000.0, help="rate of each of the three publishers, Hz")
    p.add_argument("--domain", type=int, default=BENCH_DOMAIN_ID,
                   help=f"ROS_DOMAIN_ID of the run (default {BENCH_DOMAIN_ID})")
    p.add_argument("--sample", type=float, default=1.0, help="recorder RSS/CPU sampling period, s")
    p.add_argument("--qos-depth", type=int, default=None, help="recorder history depth (default: the node's)")
    p.add_argument("--reliability", choices=("best_effort", "reliable"), default="best_effort",
                   help="QoS of publishers and recorder (best_effort = sensor data, the default)")
    p.add_argument("--out", default="bench_recorder.json", help="JSON file for the results (with the RSS samples)")
    p.add_argument("--work", help="folder kept for the bag and the recorder log (default: a temporary one, removed)")


def _bench_recorder(args: argparse.Namespace) -> int:
    if not args.duration > 0 or not args.rate > 0:
        raise CliError("--duration and --rate must be > 0")
    from ..bench.recorder import run_recorder_bench

    return run_recorder_bench(args)


COMMANDS = {"bag": Command("bag tools: info, recover, export (to CSV), import (from CSV)", _add_bag_args, _run_bag)}
BENCHES = {
    "recorder": Command(
        "demo_recorder under three 1 kHz publishers (separate processes): counts vs published, RSS and CPU over time",
        _add_bench_args, _bench_recorder,
    )
}
