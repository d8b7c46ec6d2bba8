"""The bench of ``geo-dmp bench cell``: the whole cell in a running grind, today's design against the new one.

Each run ("variant") starts its own cell, every node a process of its own on a private
ROS_DOMAIN_ID (discovery on this machine only, the binaries next to this interpreter):
sim_bridge (the chamfer, the pen, the arm at ``tools.start_joints``' hover pose),
impedance_controller, dmp_stepper (learning ``bags/chamfer/edge``), demo_recorder (recording
every topic of the cell) and an external subscriber (:func:`geo_dmp_ros.bench.cell_subscriber.
run_subscriber`: raw takes, no executor) that keeps the receive time of every message of the
1 kHz streams, ``joint_commands`` and ``clock``. The four nodes run at niceness ``--nice`` where
permitted, as ``scripts/cell_up.sh`` starts them; the subscriber at normal priority. The bench
process then runs one pass (:class:`~geo_dmp_ros.bench.pass_driver.PassDriver`) as
:func:`~geo_dmp_ros.clients.grind_client.reproduce` does
(recorder ``~/start``, hover above the demonstration's first pose, stepper ``~/start``, wait,
recorder ``~/stop``), stops every process it started (by PID, on Ctrl-C and failures too) and
measures, over the pass (from the stepper's ``running`` status to its ``done``):

- CPU of each node, in cores, from ``/proc/<pid>/stat`` (utime + stime, all threads), their sum,
  the subscriber's, and the CPU the host stole from this virtual machine (``/proc/stat``);
- the simulation's real-time factor: simulated time (``clock``) per wall second of its receipt;
- the stepper's missed periods (its final status);
- the rates the external subscriber received, from the middleware's receive times;
- the recorder's completeness: ``grind/desired_pose`` messages in the bag sent after the
  stepper's ``~/start`` over what the stepper published (its "N set-points" plus the
  :data:`~geo_dmp_ros.nodes.dmp_stepper.FINAL_PERIODS` final zero-force ones);
- the grind: force error RMS in contact and the largest orientation error
  (:func:`geo_dmp_ros.experiments.cell_report.grind_metrics` on the bag, after the nodes stopped).

Variants: ``baseline`` passes ``-p legacy_io:=true -p thread_priority:=0`` to sim_bridge,
impedance_controller and dmp_stepper (the old path: rclpy message objects through the executor,
the simulation at normal scheduling), ``new`` runs the defaults. ``--runs N`` alternates them N times and reports each metric's median and min-max.
``--lockstep`` adds ``-p lockstep:=true`` to those three nodes (and the
hover runs on the controller's cycles); ``--speed`` is the stepper's feed factor (the smoke test
runs at 0.5: at full pace the pass sometimes faults where it re-lands after the demonstration's
force dip, ~40 % along). The 1 kHz rates have no target (they follow the real-time factor); a
failed run is reported with its reason and log, and its partial measurements are kept in the
JSON (and shown, marked ``*``, when no run of the variant completed).
"""
from __future__ import annotations

import argparse
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

from ..config_paths import SOURCE_TREE, config_dir
from ..dds_env import apply_local_dds
from .measure import cpu_seconds, steal_seconds, stream_stats
from .output import BenchError, print_rows, write_json
from .processes import BIN, ros_env, start_process, stop_processes

if TYPE_CHECKING:
    from ..nodes.status import Status

#: The demonstration the stepper learns (a bag of the source tree; bags are not installed).
DEMO_BAG = SOURCE_TREE / "bags" / "chamfer" / "edge"
_LEGACY = ["-p", "legacy_io:=true"]
#: Extra arguments of each variant, per node. The baseline is the design before the CDR path and
#: the control thread, with its scheduling: the bridge's physics at normal priority (the
#: stepper's SCHED_FIFO 50, its default, was already there; the legacy controller has no control
#: thread to schedule).
VARIANTS: dict[str, dict[str, list[str]]] = {
    "baseline": {"sim_bridge": [*_LEGACY, "-p", "thread_priority:=0"], "impedance_controller": _LEGACY,
                 "dmp_stepper": _LEGACY},
    "new": {},
}
LOCKSTEP_ARGS = ["-p", "lockstep:=true"]
#: The nodes that take the variant's and lockstep's arguments.
CELL_NODES = ("sim_bridge", "impedance_controller", "dmp_stepper")
NODES = ("sim_bridge", "impedance_controller", "dmp_stepper", "demo_recorder")
RECORDED_TOPICS = ("joint_states", "ft_sensor/wrench", "tool_pose", "sim/tool_pose", "grind/desired_pose",
                   "grind/desired_wrench", "joint_commands", "clock")
#: Streams whose received rate is reported: topic -> nominal rate, Hz.
STREAMS = {"joint_states": 1000.0, "ft_sensor/wrench": 1000.0, "grind/desired_pose": 1000.0, "joint_commands": 125.0}
CPU_SUM_TARGET = 1.2
RTF_TARGET = 0.99
COMMANDS_HZ, COMMANDS_TOL_HZ = 125.0, 1.0
COMPLETENESS_TARGET = 99.9


@dataclass(frozen=True)
class Metric:
    """One row of the table: ``key`` in a run's ``metrics``, how to print it and its target."""

    key: str
    label: str
    fmt: str
    target: str = ""
    check: Callable[[float], bool] | None = None


METRICS: tuple[Metric, ...] = (
    Metric("cpu_sim_bridge", "CPU sim_bridge (cores)", ".3f"),
    Metric("cpu_impedance_controller", "CPU impedance_controller (cores)", ".3f"),
    Metric("cpu_dmp_stepper", "CPU dmp_stepper (cores)", ".3f"),
    Metric("cpu_demo_recorder", "CPU demo_recorder (cores)", ".3f"),
    Metric("cpu_nodes_sum", "CPU the four nodes (cores)", ".3f", f"<= {CPU_SUM_TARGET:g}",
           lambda v: v <= CPU_SUM_TARGET),
    Metric("cpu_subscriber", "CPU external subscriber (cores)", ".3f"),
    Metric("host_steal_ms", "CPU stolen by the host (ms)", ".0f"),
    Metric("real_time_factor", "simulation real-time factor", ".4f", f">= {RTF_TARGET:g}", lambda v: v >= RTF_TARGET),
    Metric("missed_periods", "stepper missed periods", ".0f", "0", lambda v: v == 0),
    Metric("rate_joint_states", "received joint_states (Hz)", ".2f", "1000 nominal"),
    Metric("rate_ft_sensor_wrench", "received ft_sensor/wrench (Hz)", ".2f", "1000 nominal"),
    Metric("rate_grind_desired_pose", "received grind/desired_pose (Hz)", ".2f", "1000 nominal"),
    Metric("rate_joint_commands", "received joint_commands (Hz)", ".2f", f"{COMMANDS_HZ:g} +- {COMMANDS_TOL_HZ:g}",
           lambda v: abs(v - COMMANDS_HZ) <= COMMANDS_TOL_HZ),
    Metric("recorder_completeness_pct", "recorder: desired_pose in bag / published (%)", ".3f",
           f">= {COMPLETENESS_TARGET:g}", lambda v: v >= COMPLETENESS_TARGET),
    Metric("setpoints", "set-points published (stepper's count)", ".0f"),
    Metric("pass_s", "pass duration (s, stepper's count)", ".2f"),
    Metric("force_error_rms_n", "grind: force error RMS in contact (N)", ".3f"),
    Metric("orientation_error_max_deg", "grind: max orientation error (deg)", ".3f"),
)


def _key(topic: str) -> str:
    return topic.replace("/", "_")


# -- child processes ----------------------------------------------------------------------------
@dataclass
class Child:
    """A process the bench started, its log and (after stopping) its exit code."""

    name: str
    proc: subprocess.Popen
    log: Path
    code: int | None = None

    def dead(self) -> str:
        rc = self.proc.poll()
        return "" if rc is None else f"{self.name} exited with code {rc}: read {self.log}"


def _nice_prefix(niceness: int) -> list[str]:
    """``nice -n N`` when it changes anything here (``nice`` execs: the PID stays the node's)."""
    if niceness == 0 or shutil.which("nice") is None:
        return []
    try:
        got = subprocess.run(["nice", "-n", str(niceness), "nice"], capture_output=True, text=True, timeout=10)
        now = subprocess.run(["nice"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return []
    return ["nice", "-n", str(niceness)] if got.stdout.strip() != now.stdout.strip() else []


def stop_children(children: Sequence[Child], timeout: float = 15.0) -> None:
    """Stop every child still running (:func:`~.processes.stop_processes`: SIGTERM by PID, up
    to ``timeout`` s for all, SIGKILL what is left, the bench's signals held off meanwhile);
    records each exit code."""
    for c, code in zip(children, stop_processes([c.proc for c in children], timeout)):
        c.code = code


# -- one run ------------------------------------------------------------------------------------
def variant_args(variant: str, extra: list[str]) -> dict[str, list[str]]:
    """The extra ``--ros-args`` of each of CELL_NODES in ``variant``, ``extra`` (lockstep) after."""
    return {n: VARIANTS[variant].get(n, []) + extra for n in CELL_NODES}


@dataclass
class RunSpec:
    variant: str
    index: int
    domain: int
    folder: Path
    ros_extra: dict[str, list[str]]  # per node (CELL_NODES)


@dataclass
class RunResult:
    variant: str
    index: int
    domain: int
    folder: str
    completed: bool = False
    failure: str = ""
    metrics: dict[str, float | None] = field(default_factory=dict)
    details: dict[str, Any] = field(default_factory=dict)
    logs: dict[str, str] = field(default_factory=dict)
    exit_codes: dict[str, int | None] = field(default_factory=dict)


def _sample(children: dict[str, Child]) -> dict[str, Any]:
    out: dict[str, Any] = {"mono": time.monotonic(), "wall_ns": time.time_ns(), "steal": steal_seconds(),
                           "bench": cpu_seconds(), "load_avg": list(os.getloadavg())}
    for name, c in children.items():
        try:
            out[name] = cpu_seconds(c.proc.pid)
        except (OSError, ValueError, IndexError):
            out[name] = float("nan")  # gone: the run fails on it anyway
    return out


def _final_counts(status: Status | None) -> tuple[int | None, float | None, int | None]:
    """(set-points, seconds, missed periods) from the stepper's final status (its counts)."""
    if status is None:
        return None, None, None
    return status.get("setpoints"), status.get("seconds"), status.get("missed_periods")


def _window(t: np.ndarray, w0: int, w1: int) -> np.ndarray:
    return (t >= w0) & (t <= w1)


def _analyse(res: RunResult, edges: dict[str, dict[str, Any]], rec: Any, sub_file: Path, final_periods: int,
             grind: bool) -> None:
    from ..io.bag_reader import iter_raw
    from .cell_subscriber import load_subscriber_record

    b, e = edges["begin"], edges["end"]
    wall = e["mono"] - b["mono"]
    m = res.metrics
    d = res.details
    d["window_s"] = wall
    d["load_avg_at_start"] = b["load_avg"]
    cores = {n: (e[n] - b[n]) / wall for n in NODES}
    for n, v in cores.items():
        m[f"cpu_{n}"] = v
    m["cpu_nodes_sum"] = float(sum(cores.values()))
    m["cpu_subscriber"] = (e["subscriber"] - b["subscriber"]) / wall
    d["cpu_bench_cores"] = (e["bench"] - b["bench"]) / wall
    m["host_steal_ms"] = 1e3 * (e["steal"] - b["steal"])

    n_sp, pass_s, missed = _final_counts(rec.final)
    m["setpoints"], m["pass_s"], m["missed_periods"] = n_sp, pass_s, missed
    d["stepper_final_status"] = rec.final_status
    d["stepper_start"] = rec.start_message
    d["hover_s"] = rec.hover_s

    sub = load_subscriber_record(sub_file)
    w0, w1 = b["wall_ns"], e["wall_ns"]
    streams: dict[str, Any] = {}
    for topic, hz in STREAMS.items():
        t = sub[topic]
        sel = _window(t, w0, w1)
        if topic == "grind/desired_pose":
            sel &= sub["desired_pose_source_ns"] >= rec.start_call_ns  # the stepper's, not the hover's
        times = np.sort(t[sel])
        if len(times) >= 2:
            st = stream_stats(times, 1.0 / hz)
            m[f"rate_{_key(topic)}"] = st["mean_hz"]
            streams[topic] = st
        else:
            m[f"rate_{_key(topic)}"] = 0.0
            streams[topic] = {"n": int(len(times))}
    d["received"] = streams
    mine = np.sort(sub["grind/desired_pose"][sub["desired_pose_source_ns"] >= rec.start_call_ns])
    d["subscriber_desired_pose_after_start"] = int(len(mine))
    if len(mine):  # how well the window (the statuses as the bench saw them) fits the stream
        d["window_begin_after_first_setpoint_ms"] = (w0 - int(mine[0])) * 1e-6
        d["window_end_after_last_setpoint_ms"] = (w1 - int(mine[-1])) * 1e-6

    ct, cs = sub["clock"], sub["clock_sim_ns"]
    sel = _window(ct, w0, w1)
    if np.count_nonzero(sel) >= 2:
        ct, cs = ct[sel], cs[sel]
        m["real_time_factor"] = float((cs[-1] - cs[0]) / (ct[-1] - ct[0]))
    else:
        m["real_time_factor"] = None
    rt = sub["sim/real_time_factor"]
    d["sim_rtf_reports_in_pass"] = [float(v) for v in sub["rtf_reports"][_window(rt, w0, w1)]]

    bag = Path(rec.bag)
    in_bag = sum(1 for raw in iter_raw(bag, ["grind/desired_pose"]) if raw.publish_time_ns >= rec.start_call_ns)
    expected = None if n_sp is None else n_sp + final_periods
    d["recorder"] = {"bag": str(bag), "desired_pose_in_bag_after_start": in_bag, "published": expected,
                     "stop": rec.recorder_stop}
    m["recorder_completeness_pct"] = None if not expected else 100.0 * in_bag / expected

    m["force_error_rms_n"] = m["orientation_error_max_deg"] = None
    if grind:
        from ..experiments.cell_report import grind_metrics

        t0 = time.monotonic()
        try:
            g, _ = grind_metrics(bag, "chamfer")
        except (ValueError, OSError) as exc:
            d["grind_error"] = str(exc)
        else:
            m["force_error_rms_n"] = g["force_error_n"]["rms"]
            m["orientation_error_max_deg"] = g["orientation_error_deg"]["max"]
            d["grind"] = {k: g[k] for k in ("contact_s", "force_error_n", "orientation_error_deg", "position_error_mm")}
        d["grind_metrics_s"] = time.monotonic() - t0


def run_once(spec: RunSpec, q0: str, method: str, speed: float, nice: list[str], first_pose: Any,
             pass_timeout: float, grind: bool, log: Callable[[str], None], lockstep: bool = False) -> RunResult:
    """Start the cell of one run, run its pass, stop every process, measure."""
    from .pass_driver import PassDriver, PassFailed
    from ..nodes.dmp_stepper import FINAL_PERIODS

    res = RunResult(spec.variant, spec.index, spec.domain, str(spec.folder))
    logs, bags = spec.folder / "logs", spec.folder / "bags"
    logs.mkdir(parents=True, exist_ok=True)
    bags.mkdir(parents=True, exist_ok=True)
    sub_file = spec.folder / "subscriber.npz"
    binary = BIN
    env = ros_env(spec.domain)
    config = config_dir()
    x = {n: spec.ros_extra.get(n, []) for n in CELL_NODES}
    commands = {
        "sim_bridge": [*nice, str(binary / "sim_bridge"), "--ros-args", "--params-file", str(config / "sim_bridge.yaml"),
                       "-p", "part:=chamfer", "-p", "tool:=pen", "-p", f"initial_joints:={q0}", *x["sim_bridge"]],
        "impedance_controller": [*nice, str(binary / "impedance_controller"), "--ros-args", "--params-file",
                                 str(config / "impedance_controller.yaml"), "-p", "tool:=pen", *x["impedance_controller"]],
        "dmp_stepper": [*nice, str(binary / "dmp_stepper"), "--ros-args", "-p", f"demo_bag:={DEMO_BAG}",
                        "-p", "tool_frame:=tool_pen_tcp", "-p", f"method:={method}", "-p", f"speed:={float(speed)}",
                        *x["dmp_stepper"]],
        "demo_recorder": [*nice, str(binary / "demo_recorder"), "--ros-args",
                          "-p", f"topics:=[{','.join(RECORDED_TOPICS)}]", "-p", f"output_dir:={bags}"],
        "subscriber": [sys.executable, "-m", "geo_dmp_ros.bench.cell_subscriber", "--out", str(sub_file)],
    }
    children: dict[str, Child] = {}
    driver = None
    edges: dict[str, dict[str, Any]] = {}
    rec = None
    try:
        for name, cmd in commands.items():
            # A session of its own: a Ctrl-C on the terminal reaches the bench only, which then
            # stops every node in order (by PID).
            children[name] = Child(name, start_process(cmd, env, logs / f"{name}.log", new_session=True),
                                   logs / f"{name}.log")
            res.logs[name] = str(logs / f"{name}.log")
        res.details["pids"] = {n: c.proc.pid for n, c in children.items()}
        pids = ", ".join(f"{n} {c.proc.pid}" for n, c in children.items())
        log(f"  started on ROS_DOMAIN_ID {spec.domain} ({pids}); logs in {logs}")

        def alive() -> str:
            return "; ".join(filter(None, (c.dead() for c in children.values())))

        def on_edge(edge: str) -> None:
            edges[edge] = _sample(children)

        driver = PassDriver(spec.domain, alive)
        t0 = time.monotonic()
        learned = driver.wait_ready(RECORDED_TOPICS)
        log(f"  cell ready after {time.monotonic() - t0:.1f} s ({learned.split(': ', 1)[-1]}); hover, pass ...")
        rec = driver.run_pass(first_pose, "tool_pen_tcp", on_edge, timeout=pass_timeout, lockstep=lockstep)
        res.completed = True
        log(f"  {rec.final_status}")
    except PassFailed as exc:
        res.failure = str(exc)
        rec = exc.record
    except Exception as exc:  # noqa: BLE001 - reported in the table, the other runs go on
        res.failure = f"{type(exc).__name__}: {exc}"
    finally:
        if driver is not None:
            driver.close()
        stop_children(list(children.values()))
        res.exit_codes = {n: c.code for n, c in children.items()}
    if res.failure and "read " not in res.failure:
        res.failure += f" (logs in {logs})"
    # A node that did not stop cleanly is noted with its log.
    bad = [c.dead() for c in children.values() if c.code not in (0, None)]
    if bad:
        res.details["unclean_exits"] = bad
    if rec is not None and "begin" in edges and "end" in edges:
        # Measured for a failed pass too (up to where it ended): only completed runs are summarized.
        try:
            _analyse(res, edges, rec, sub_file, FINAL_PERIODS, grind)
        except (OSError, ValueError, KeyError) as exc:
            res.details["analysis_error"] = f"{type(exc).__name__}: {exc}"
            if res.completed:
                res.completed = False
                res.failure = f"measuring the run failed: {type(exc).__name__}: {exc} (logs in {logs})"
    if rec is not None:
        res.details.setdefault("stepper_statuses", [s.text for s in rec.statuses[-6:]])
    return res


# -- summary and table ----------------------------------------------------------------------------
def summarize(results: Sequence[RunResult], variants: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Per variant: runs, completed runs, and per metric median / min / max over the completed
    runs; when none completed, over the failed runs measured up to where their pass ended
    (``partial`` true)."""
    out: dict[str, dict[str, Any]] = {}
    for v in variants:
        runs = [r for r in results if r.variant == v]
        done = [r for r in runs if r.completed]
        used = done or [r for r in runs if r.metrics]
        metrics: dict[str, Any] = {}
        for mt in METRICS:
            vals = [float(r.metrics[mt.key]) for r in used if r.metrics.get(mt.key) is not None]
            vals = [x for x in vals if math.isfinite(x)]
            metrics[mt.key] = ({"median": float(np.median(vals)), "min": min(vals), "max": max(vals), "n": len(vals)}
                               if vals else None)
        out[v] = {"runs": len(runs), "completed": len(done), "partial": not done and bool(used), "metrics": metrics}
    return out


def _cell(stat: dict[str, Any] | None, fmt: str, spread: bool, partial: bool) -> str:
    if stat is None:
        return "-"
    s = format(stat["median"], fmt)
    if spread and stat["n"] > 1:
        s += f" [{format(stat['min'], fmt)}-{format(stat['max'], fmt)}]"
    return s + ("*" if partial else "")


def table_rows(summary: dict[str, dict[str, Any]], variants: Sequence[str], runs: int,
               judged: str | None) -> tuple[list[tuple[str, str, str]], int]:
    """(rows, value width): one value column per variant, then the target and the mark of ``judged``."""
    spread = runs > 1
    cols = {v: [f"{summary[v]['completed']}/{summary[v]['runs']}"
                + ("" if summary[v]["completed"] == summary[v]["runs"] else " FAILED")] for v in variants}
    for mt in METRICS:
        for v in variants:
            cols[v].append(_cell(summary[v]["metrics"][mt.key], mt.fmt, spread, summary[v]["partial"]))
    width = {v: max(len(v), *(len(c) for c in cols[v])) for v in variants}
    header = "  ".join(f"{v:>{width[v]}}" for v in variants)
    rows = [("metric" + (" (median [min-max])" if spread else ""), header, "target" + (f" ({judged})" if judged else ""))]
    labels = [("passes completed", "all", "passes_completed")] + [(mt.label, mt.target, mt.key) for mt in METRICS]
    checks = checks_of(summary, judged) if judged is not None else {}
    for i, (label, target, key) in enumerate(labels):
        value = "  ".join(f"{cols[v][i]:>{width[v]}}" for v in variants)
        verdict = target
        if key in checks:
            verdict += ": " + {None: "?", True: "ok", False: "MISSED"}[checks[key]]
        rows.append((label, value, verdict))
    return rows, len(header)


def checks_of(summary: dict[str, dict[str, Any]], variant: str) -> dict[str, bool | None]:
    """Per judged metric (and ``passes_completed``): met, missed, or None (not measured)."""
    out: dict[str, bool | None] = {"passes_completed": summary[variant]["completed"] == summary[variant]["runs"] > 0}
    for mt in METRICS:
        if mt.check is not None:
            stat = summary[variant]["metrics"][mt.key]
            out[mt.key] = None if stat is None else bool(mt.check(stat["median"]))
    return out


# -- the command ------------------------------------------------------------------------------------
def _interrupt(_signo: int, _frame: object) -> None:
    raise KeyboardInterrupt


def run_cell_bench(args: argparse.Namespace, variants: Sequence[str], domains: Sequence[int]) -> int:
    """Run ``geo-dmp bench cell`` with the command's (validated) arguments, ``variants`` (names
    of :data:`VARIANTS`) and ``domains`` (the ROS_DOMAIN_IDs the runs take in turn): print the
    table, write ``args.out``; returns the exit code (0: every pass completed). Raises
    :class:`~.output.BenchError` when the bench cannot start."""
    demo_bag = DEMO_BAG
    if not demo_bag.is_dir():
        raise BenchError(f"the demonstration bag {demo_bag} is missing")
    apply_local_dds(os.environ)  # before rclpy: DDS on this machine, as the nodes get it
    try:
        from geometry_msgs.msg import PoseStamped  # rclpy's message packages from here on
        from ..nodes.conversions import pose_to_msg
    except ImportError as exc:
        raise BenchError(f"bench cell needs rclpy and the ROS message packages: {exc}") from None
    from ..io.bag_demo import read_demo_bag

    joints = subprocess.run([sys.executable, "-m", "geo_dmp_ros.tools.start_joints", "--part", "chamfer", "--tool", "pen"],
                            capture_output=True, text=True, timeout=120)
    if joints.returncode != 0:
        raise BenchError(f"start_joints failed: {joints.stderr.strip()}")
    q0 = joints.stdout.strip()
    demo = read_demo_bag(demo_bag)
    first = PoseStamped()
    first.header.frame_id = "world"
    pose_to_msg(demo.p[0], demo.q[0], first.pose)

    keep = bool(args.work)
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="geo_dmp_bench_cell_"))
    work.mkdir(parents=True, exist_ok=True)
    work = work.resolve()
    nice = _nice_prefix(args.nice)
    extra = LOCKSTEP_ARGS if args.lockstep else []
    specs = []
    for k in range(args.runs):
        for v in variants:
            i = len(specs)
            specs.append(RunSpec(v, k + 1, domains[i % len(domains)], work / f"{v}_{k + 1}", variant_args(v, extra)))
    print(f"bench cell: {len(specs)} run(s) ({', '.join(f'{s.variant} {s.index}' for s in specs)}), method "
          f"{args.method}, speed {args.speed:g}{', lockstep' if args.lockstep else ''}, nodes "
          f"{'at niceness ' + str(args.nice) if nice else 'at normal niceness'}; work folder {work}", flush=True)
    log = lambda s: print(s, flush=True)  # noqa: E731
    results: list[RunResult] = []
    old_term = signal.signal(signal.SIGTERM, _interrupt)
    t_start = time.monotonic()
    try:
        for s in specs:
            log(f"{s.variant} run {s.index}/{args.runs}:")
            r = run_once(s, q0, args.method, args.speed, nice, first, args.pass_timeout, not args.no_grind_metrics, log,
                         args.lockstep)
            if not r.completed:
                log(f"  FAILED: {r.failure}")
            results.append(r)
    except KeyboardInterrupt:
        print(f"bench cell: interrupted; every process it started is stopped; logs in {work}", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, old_term)

    summary = summarize(results, variants)
    judged = "new" if "new" in variants else None
    rows, width = table_rows(summary, variants, args.runs, judged)
    print()
    print_rows(rows, width)
    if any(summary[v]["partial"] for v in variants):
        print("* no pass of the variant completed: measured over the failed pass(es), up to where they ended")
    for r in results:
        if not r.completed:
            print(f"{r.variant} run {r.index} FAILED: {r.failure}")
        for line in r.details.get("unclean_exits", []):
            if line not in r.failure:
                print(f"{r.variant} run {r.index}: {line}")
    print(f"CPU over the pass (from the stepper's running to its done) in cores of {os.cpu_count()}; rates as "
          f"received by the external subscriber; load average at the end "
          f"{', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    # A node that exited uncleanly is named above with its log: keep the folder that holds it.
    kept_for = [r for r in results if not r.completed or r.details.get("unclean_exits")]
    results_json: dict[str, Any] = {
        "machine": {"cpus": os.cpu_count(), "load_avg_end": list(os.getloadavg())},
        "config": {"variants": variants, "runs": args.runs, "method": args.method, "speed": args.speed,
                   "lockstep": args.lockstep, "domains": domains, "nice": args.nice if nice else 0,
                   "variant_args": {v: variant_args(v, extra) for v in variants}, "initial_joints": q0,
                   "demo_bag": str(demo_bag), "recorded_topics": list(RECORDED_TOPICS)},
        "seconds": time.monotonic() - t_start,
        "work": str(work) if keep or kept_for else None,
        "targets": {"cpu_nodes_sum_cores": CPU_SUM_TARGET, "real_time_factor": RTF_TARGET, "missed_periods": 0,
                    "joint_commands_hz": [COMMANDS_HZ - COMMANDS_TOL_HZ, COMMANDS_HZ + COMMANDS_TOL_HZ],
                    "recorder_completeness_pct": COMPLETENESS_TARGET},
        "summary": summary,
        "checks": {v: checks_of(summary, v) for v in variants},
        "runs": [r.__dict__ for r in results],
    }
    write_json(results_json, args.out)
    if not keep:
        if not kept_for:
            shutil.rmtree(work, ignore_errors=True)
        else:
            print(f"kept {work} for the logs of the failed run(s) or unclean exit(s)")
    return 0 if all(r.completed for r in results) else 1
