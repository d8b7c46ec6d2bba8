"""``geo-dmp bench recorder``: demo_recorder under three 1 kHz publishers, each a process of its own.

It starts ROS processes (the ``demo_recorder`` console script and three
:mod:`~geo_dmp_ros.bench.rate_publisher` processes) but imports no rclpy itself: it drives them
with parameters and signals and measures them through ``/proc``.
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

from .output import BenchError
from .processes import ros_env, start_process, stop_process

BENCH_STREAMS = (("joint_states", "joint"), ("ft_sensor/wrench", "wrench"), ("tool_pose", "pose"))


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


def run_recorder_bench(args: argparse.Namespace) -> int:
    """Run ``geo-dmp bench recorder`` with the command's (validated) arguments: print the
    table, write ``args.out``; returns the exit code (0: nothing dropped and a clean SIGINT
    exit). Raises :class:`~.output.BenchError` when the run could not be measured."""
    from ..io.bag_reader import open_bag

    exe = Path(sys.executable).parent / "demo_recorder"
    recorder_cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "geo_dmp_ros.nodes.demo_recorder"]
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="geo_dmp_bench_"))
    work.mkdir(parents=True, exist_ok=True)
    out_dir = work / "bags"
    env = ros_env(args.domain)
    count = int(round(args.duration * args.rate))
    procs: list[subprocess.Popen] = []
    rec_log = (work / "recorder.log").open("w")
    print(f"bench recorder: 3 x {args.rate:g} Hz for {args.duration:g} s ({count} messages each), "
          f"domain {args.domain}, work folder {work}", flush=True)
    samples: list[dict[str, float]] = []
    try:
        rec = start_process(recorder_cmd + ["--ros-args", "-p", f"output_dir:={out_dir}", "-p", "prefix:=bench",
                                            "-p", "autostart:=true", "-p", f"reliability:={args.reliability}"]
                            + (["-p", f"qos_depth:={args.qos_depth}"] if args.qos_depth else []), env, rec_log)
        procs.append(rec)
        pubs = [
            subprocess.Popen([sys.executable, "-m", "geo_dmp_ros.bench.rate_publisher", "--topic", topic, "--kind", kind,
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
                raise BenchError(f"the recorder exited early (code {rec.returncode}); see {work / 'recorder.log'}")
            rss, cpu = _proc_stats(rec.pid)
            now = time.monotonic() - t0
            samples.append({"t": now, "rss_mb": rss, "cpu_s": cpu - cpu0, "load1": os.getloadavg()[0]})
            if time.monotonic() >= next_print:
                print(f"  t={now:6.1f} s  recorder RSS {rss:6.1f} MB  CPU {100 * (cpu - cpu0) / max(now, 1e-9):5.1f} %",
                      flush=True)
                next_print += 10.0
            if now > args.duration + 120:
                raise BenchError("publishers did not finish in time (no subscriber matched?)")
            time.sleep(args.sample)
        reports = []
        for p, (topic, _) in zip(pubs, BENCH_STREAMS):
            lines = [ln for ln in (p.stdout.read() if p.stdout else "").splitlines() if ln.strip()]
            rep = json.loads(lines[-1]) if lines else {"topic": topic, "error": "no report"}
            if "error" in rep:
                raise BenchError(f"publisher {topic}: {rep['error']}")
            reports.append(rep)
        time.sleep(1.0)  # the last messages reach the recorder
        rec.send_signal(signal.SIGINT)
        try:
            code = rec.wait(30)
        except subprocess.TimeoutExpired:
            raise BenchError("the recorder did not exit within 30 s of SIGINT") from None
    finally:
        for p in procs:
            stop_process(p, signal.SIGKILL, timeout=5.0)
        rec_log.close()
    bags = sorted(out_dir.glob("bench_*"))
    if len(bags) != 1:
        raise BenchError(f"expected one bag in {out_dir}, found {len(bags)}; see {work / 'recorder.log'}")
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
