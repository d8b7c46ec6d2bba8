"""``geo-dmp bag ...`` (info, recover, export, import) and ``geo-dmp bench recorder``.

The bag tools work offline, without ROS. The recorder benchmark starts ROS processes (the
``demo_recorder`` console script and three ``rate_publisher`` processes) but imports no rclpy
itself: it drives them with parameters and signals and measures them through ``/proc``.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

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

BENCH_STREAMS = (("joint_states", "joint"), ("ft_sensor/wrench", "wrench"), ("tool_pose", "pose"))


def _add_bench_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=60.0, help="seconds of publishing (default 60; 600 for the soak)")
    p.add_argument("--rate", type=float, default=1000.0, help="rate of each of the three publishers, Hz")
    p.add_argument("--domain", type=int, default=47, help="ROS_DOMAIN_ID of the run (default 47)")
    p.add_argument("--sample", type=float, default=1.0, help="recorder RSS/CPU sampling period, s")
    p.add_argument("--qos-depth", type=int, default=None, help="recorder history depth (default: the node's)")
    p.add_argument("--reliability", choices=("best_effort", "reliable"), default="best_effort",
                   help="QoS of publishers and recorder (best_effort = sensor data, the default)")
    p.add_argument("--out", default="bench_recorder.json", help="JSON file for the results (with the RSS samples)")
    p.add_argument("--work", help="folder kept for the bag and the recorder log (default: a temporary one, removed)")


def _proc_stats(pid: int) -> tuple[float, float]:
    """(RSS in MB, CPU seconds) of a process, from /proc."""
    with open(f"/proc/{pid}/status") as fh:
        rss = next(int(line.split()[1]) for line in fh if line.startswith("VmRSS:")) / 1024.0
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return rss, cpu


def _slope(xs: list[float], ys: list[float]) -> float:
    n = len(xs)
    if n < 2:
        return 0.0
    mx, my = sum(xs) / n, sum(ys) / n
    den = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / den if den else 0.0


def _sequence_gaps(info: Any, published: dict[str, int]) -> list[dict[str, Any]]:
    """Where messages are missing, from the publishers' sequence numbers (one publisher per topic).

    RTPS numbers a writer's samples from 1, so losses at the start and at the end (against the
    published count) are found too. A gap on every topic at the same time points at a stall of
    the whole machine; scattered gaps at the recorder not keeping up.
    """
    from ..io.bag_reader import iter_raw

    last: dict[str, int] = {t: 0 for t in published}
    gaps: list[dict[str, Any]] = []
    for m in iter_raw(info):
        prev = last.get(m.topic, 0)
        if m.sequence != prev + 1:
            gaps.append({"topic": m.topic, "t_s": (m.log_time_ns - info.start_ns) / 1e9,
                         "missing": m.sequence - prev - 1})
        last[m.topic] = m.sequence
    for topic, n in published.items():
        if last[topic] < n:
            gaps.append({"topic": topic, "t_s": info.duration, "missing": n - last[topic]})
    return gaps


def _bench_recorder(args: argparse.Namespace) -> int:
    if not args.duration > 0 or not args.rate > 0:
        raise CliError("--duration and --rate must be > 0")
    from ..io.bag_reader import open_bag

    exe = Path(sys.executable).parent / "demo_recorder"
    recorder_cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "geo_dmp_ros.nodes.demo_recorder"]
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="geo_dmp_bench_"))
    work.mkdir(parents=True, exist_ok=True)
    out_dir = work / "bags"
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    count = int(round(args.duration * args.rate))
    procs: list[subprocess.Popen] = []
    rec_log = (work / "recorder.log").open("w")
    print(f"bench recorder: 3 x {args.rate:g} Hz for {args.duration:g} s ({count} messages each), "
          f"domain {args.domain}, work folder {work}", flush=True)
    samples: list[dict[str, float]] = []
    try:
        rec = subprocess.Popen(recorder_cmd + ["--ros-args", "-p", f"output_dir:={out_dir}", "-p", "prefix:=bench",
                                               "-p", "autostart:=true", "-p", f"reliability:={args.reliability}"]
                               + (["-p", f"qos_depth:={args.qos_depth}"] if args.qos_depth else []),
                               env=env, stdout=rec_log, stderr=subprocess.STDOUT)
        procs.append(rec)
        pubs = [
            subprocess.Popen([sys.executable, "-m", "geo_dmp_ros.nodes.rate_publisher", "--topic", topic, "--kind", kind,
                              "--rate", str(args.rate), "--count", str(count), "--wait-subscribers", "1",
                              "--reliability", args.reliability,
                              # reliable: a history that covers a stall of the recorder of ~1 s
                              "--depth", str(int(args.rate)) if args.reliability == "reliable" else "10"],
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
            for topic, kind in BENCH_STREAMS
        ]
        procs += pubs
        t0 = time.monotonic()
        _, cpu0 = _proc_stats(rec.pid)
        next_print = t0
        while any(p.poll() is None for p in pubs):
            if rec.poll() is not None:
                raise CliError(f"the recorder exited early (code {rec.returncode}); see {work / 'recorder.log'}")
            rss, cpu = _proc_stats(rec.pid)
            now = time.monotonic() - t0
            samples.append({"t": now, "rss_mb": rss, "cpu_s": cpu - cpu0, "load1": os.getloadavg()[0]})
            if time.monotonic() >= next_print:
                print(f"  t={now:6.1f} s  recorder RSS {rss:6.1f} MB  CPU {100 * (cpu - cpu0) / max(now, 1e-9):5.1f} %",
                      flush=True)
                next_print += 10.0
            if now > args.duration + 120:
                raise CliError("publishers did not finish in time (no subscriber matched?)")
            time.sleep(args.sample)
        reports = []
        for p, (topic, _) in zip(pubs, BENCH_STREAMS):
            lines = [ln for ln in (p.stdout.read() if p.stdout else "").splitlines() if ln.strip()]
            rep = json.loads(lines[-1]) if lines else {"topic": topic, "error": "no report"}
            if "error" in rep:
                raise CliError(f"publisher {topic}: {rep['error']}")
            reports.append(rep)
        time.sleep(1.0)  # the last messages reach the recorder
        rec.send_signal(signal.SIGINT)
        try:
            code = rec.wait(30)
        except subprocess.TimeoutExpired:
            raise CliError("the recorder did not exit within 30 s of SIGINT") from None
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(5)
        rec_log.close()
    bags = sorted(out_dir.glob("bench_*"))
    if len(bags) != 1:
        raise CliError(f"expected one bag in {out_dir}, found {len(bags)}; see {work / 'recorder.log'}")
    info = open_bag(bags[0])
    recorded = {t: v.count for t, v in info.topics.items()}
    gaps = _sequence_gaps(info, {rep["topic"]: int(rep["published"]) for rep in reports})
    rows = []
    for rep in reports:
        pub_n = int(rep["published"])
        got = recorded.get(rep["topic"], 0)
        span = (rep["last_ns"] - rep["first_ns"]) / 1e9
        rows.append({"topic": rep["topic"], "published": pub_n, "recorded": got, "dropped": pub_n - got,
                     "achieved_rate_hz": (pub_n - 1) / span if span > 0 else 0.0})
    steady = [s for s in samples if s["t"] >= min(10.0, 0.2 * args.duration)] or samples
    rss = [s["rss_mb"] for s in steady]
    elapsed = samples[-1]["t"] if samples else 0.0
    result: dict[str, Any] = {
        "duration_s": args.duration, "rate_hz": args.rate, "exit_code": code,
        "bag": str(bags[0]), "bag_bytes": sum(f.stat().st_size for f in info.files),
        "topics": rows, "dropped_total": sum(r["dropped"] for r in rows),
        "recorder_rss_mb": {"first": rss[0] if rss else 0.0, "last": rss[-1] if rss else 0.0,
                            "max": max(rss) if rss else 0.0,
                            "slope_mb_per_min": 60.0 * _slope([s["t"] for s in steady], rss)},
        "recorder_cpu_percent": 100.0 * samples[-1]["cpu_s"] / elapsed if elapsed > 0 else 0.0,
        "reliability": args.reliability,
        "qos_depth": args.qos_depth,
        "gaps": gaps,
        "load1_max": max((s["load1"] for s in samples), default=0.0),
        "rss_samples": [(round(s["t"], 2), round(s["rss_mb"], 2)) for s in samples],
    }
    print()
    print(f"{'topic':<20} {'published':>10} {'recorded':>10} {'dropped':>8} {'rate Hz':>9}")
    for r in rows:
        print(f"{r['topic']:<20} {r['published']:>10} {r['recorded']:>10} {r['dropped']:>8} {r['achieved_rate_hz']:>9.1f}")
    m = result["recorder_rss_mb"]
    print(f"recorder RSS: first {m['first']:.1f} MB, last {m['last']:.1f} MB, max {m['max']:.1f} MB, "
          f"slope {m['slope_mb_per_min']:+.2f} MB/min (after warm-up)")
    print(f"recorder CPU: {result['recorder_cpu_percent']:.1f} % of one core; SIGINT exit code {code}; "
          f"bag {result['bag_bytes'] / 1e6:.1f} MB; QoS {args.reliability}; "
          f"machine load (1 min) up to {result['load1_max']:.1f} on {os.cpu_count()} cores")
    for g in gaps[:20]:
        print(f"  gap on {g['topic']} at t={g['t_s']:.2f} s: {g['missing']} message(s) missing")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"JSON report (with the RSS samples): {out}")
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if result["dropped_total"] == 0 and code == 0 else 1


COMMANDS = {"bag": Command("bag tools: info, recover, export (to CSV), import (from CSV)", _add_bag_args, _run_bag)}
BENCHES = {
    "recorder": Command(
        "demo_recorder under three 1 kHz publishers (separate processes): counts vs published, RSS and CPU over time",
        _add_bench_args, _bench_recorder,
    )
}
