"""``geo-dmp bench sim``: simulation and controller costs, real-time factor of the ROS bridge.

In this process: MuJoCo steps, the cell's step with its F/T reading (paced and unpaced), the
grinding controller's cycle and a warm IK solve, on a cell pressing 15 N on the curved part.
Then (unless ``--no-ros``) the real node pair, sim_bridge and impedance_controller, as child
processes (no rclpy in this one): the bridge reports its own real-time factor per window.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import time
from typing import Any

import numpy as np

from ..config_paths import config_file
from .output import BenchError, print_rows, write_json
from .processes import BIN, ros_env, start_process, stop_process

#: Targets of issue 4: the bridge holds real time at 1 kHz with both streams published; a
#: controller cycle (kinematics + law) below 1 ms at the 99th percentile.
RTF_TARGET = 0.99
CYCLE_P99_TARGET_US = 1000.0
BENCH_DOMAIN_ID = 29


def grinding_pose_cell(part: str, tool: str | None, press: float):
    """A :class:`~geo_dmp_ros.sim.cell.Cell` of ``part`` with the tool 10 mm above its middle
    (``tool`` None: the pen on the chamfer, the disc elsewhere), then pressing ``press`` N
    there for 1.5 s (``press`` 0: hovering); for ``geo-dmp render`` and the sim bench."""
    from ..robot import control_law as law
    from ..robot.controller import GrindingController
    from ..sim.cell import Cell

    tool = tool or ("pen" if part == "chamfer" else "disc")
    cell = Cell(part, tool)
    where: Any = np.deg2rad(270.0) if part == "chamfer" else (cell.part.center[0], cell.part.center[1])
    cell.reset_above(where, 0.01)
    if press > 0:
        ctl = GrindingController(cell.robot, law.LawParams())
        ctl.reset(cell.q)
        p, q = cell.pose_above(where, 0.0)
        ctl.set_targets(p, q, press)
        for _ in range(int(1.5 / 0.008)):
            cell.step(ctl.update(cell.q, cell.wrench()), 8)
    return cell


def _percentiles(samples_s: list[float]) -> dict[str, float]:
    us = np.asarray(samples_s) * 1e6
    return {"p50": float(np.percentile(us, 50)), "p99": float(np.percentile(us, 99)),
            "max": float(us.max()), "n": int(us.size)}


def _pressing_cell():
    from ..robot import control_law as law
    from ..robot.controller import GrindingController

    cell = grinding_pose_cell("curved", "disc", 15.0)
    ctl = GrindingController(cell.robot, law.LawParams())
    ctl.reset(cell.q)
    p, q = cell.pose_above((0.6, 0.0), 0.0)
    ctl.set_targets(p, q, 15.0)
    for _ in range(100):
        cell.step(ctl.update(cell.q, cell.wrench()), 8)
    return cell, ctl


def _bench_physics(seconds: float) -> dict[str, Any]:
    import mujoco

    cell, ctl = _pressing_cell()
    q_set = ctl.update(cell.q, cell.wrench())
    m, d = cell.model, cell.data
    n = 2000
    step_t, cell_t = [], []
    for _ in range(n):
        t0 = time.perf_counter()
        mujoco.mj_step(m, d)
        step_t.append(time.perf_counter() - t0)
    cell.step(q_set, 200)
    for _ in range(n):
        t0 = time.perf_counter()
        cell.step(q_set)
        cell.wrench()
        cell_t.append(time.perf_counter() - t0)
    # Unpaced: as fast as the cell can go (impedance + physics + F/T reading).
    t0 = time.perf_counter()
    k = 0
    while time.perf_counter() - t0 < 1.0:
        cell.step(q_set)
        cell.wrench()
        k += 1
    max_rate = k / (time.perf_counter() - t0)
    # Paced to wall time at 1 kHz with absolute deadlines, no ROS.
    dt = cell.dt
    start = time.monotonic()
    k = 0
    while time.monotonic() - start < seconds:
        delay = start + k * dt - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        cell.step(q_set)
        cell.wrench()
        k += 1
    rtf = k * dt / (time.monotonic() - start)
    return {"mj_step_us": _percentiles(step_t), "cell_step_us": _percentiles(cell_t),
            "max_rate_hz": max_rate, "rtf_no_ros": rtf, "in_contact": cell.in_contact()}


def _bench_controller(cycles: int) -> dict[str, Any]:
    cell, ctl = _pressing_cell()
    robot = cell.robot
    cycle_t, ik_t = [], []
    for _ in range(cycles):
        q, w = cell.q, cell.wrench()
        t0 = time.perf_counter()
        q_set = ctl.update(q, w)
        cycle_t.append(time.perf_counter() - t0)
        cell.step(q_set, 8)
    p, qw = cell.tool_pose()
    for i in range(min(cycles, 300)):
        # A full IK solve to a nearby pose, warm-started (what a fresh target costs).
        target = p + 0.002 * np.array([np.cos(i), np.sin(i), 0.0])
        t0 = time.perf_counter()
        robot.solve_ik(target, qw, cell.q)
        ik_t.append(time.perf_counter() - t0)
    return {"controller_cycle_us": _percentiles(cycle_t), "ik_solve_us": _percentiles(ik_t),
            "phase": ctl.last_info.phase.name if ctl.last_info else ""}


def _bench_ros(seconds: float) -> dict[str, Any]:
    # The real node pair (no rclpy in this process): the bridge reports its own real-time
    # factor per window; the controller subscribes to both 1 kHz streams.
    env = ros_env(BENCH_DOMAIN_ID, unbuffered=False)
    window = max(1.0, seconds / 3.0)
    bridge = subprocess.Popen(
        [str(BIN / "sim_bridge"), "--ros-args", "--params-file", str(config_file("sim_bridge.yaml")),
         "-p", "part:=curved", "-p", f"rtf_report_period:={window}"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctl = start_process([str(BIN / "impedance_controller"), "--ros-args", "--params-file",
                         str(config_file("impedance_controller.yaml"))], env, subprocess.DEVNULL)
    rtfs: list[float] = []
    lines: list[str] = []
    try:
        deadline = time.monotonic() + seconds + 30.0
        assert bridge.stdout is not None
        os.set_blocking(bridge.stdout.fileno(), False)
        while time.monotonic() < deadline and len(rtfs) < 4:
            line = bridge.stdout.readline()
            if not line:
                if bridge.poll() is not None:
                    break
                time.sleep(0.05)
                continue
            lines.append(line.rstrip())
            match = re.search(r"real-time factor ([0-9.]+)", line)
            if match:
                rtfs.append(float(match.group(1)))
    finally:
        for proc in (ctl, bridge):
            stop_process(proc)
    if not rtfs:
        raise BenchError("sim_bridge reported no real-time factor: " + " | ".join(lines[-5:]))
    steady = rtfs[1:] if len(rtfs) > 1 else rtfs  # the first window includes start-up
    return {"rtf_ros_windows": rtfs, "rtf_ros": float(np.mean(steady)), "window_s": window}


def run_sim_bench(args: argparse.Namespace) -> int:
    """Run ``geo-dmp bench sim`` with the command's (validated) arguments: print the table,
    write ``args.out``; returns the exit code."""
    results: dict[str, Any] = {"machine": {"cpus": os.cpu_count()}}
    results.update(_bench_physics(args.seconds))
    results.update(_bench_controller(args.cycles))
    if not args.no_ros:
        results.update(_bench_ros(args.seconds))
    cyc = results["controller_cycle_us"]
    checks = {"controller_cycle_p99_below_1ms": cyc["p99"] < CYCLE_P99_TARGET_US}
    if "rtf_ros" in results:
        checks["bridge_holds_real_time"] = results["rtf_ros"] >= RTF_TARGET
    results["targets"] = {"rtf": RTF_TARGET, "controller_cycle_p99_us": CYCLE_P99_TARGET_US}
    results["checks"] = checks

    rows = [
        ("mj_step, in contact (us)", f"{results['mj_step_us']['p50']:.1f} p50 / {results['mj_step_us']['p99']:.1f} p99", ""),
        ("cell step + F/T (us)", f"{results['cell_step_us']['p50']:.1f} p50 / {results['cell_step_us']['p99']:.1f} p99", ""),
        ("cell unpaced rate (Hz)", f"{results['max_rate_hz']:.0f}", ""),
        ("real-time factor, no ROS", f"{results['rtf_no_ros']:.3f}", ""),
    ]
    if "rtf_ros" in results:
        rows.append(("real-time factor, ROS bridge", f"{results['rtf_ros']:.3f} (windows {', '.join(f'{r:.3f}' for r in results['rtf_ros_windows'])})",
                     f">= {RTF_TARGET}: {'ok' if checks['bridge_holds_real_time'] else 'MISSED'}"))
    rows.append(("controller cycle (us)", f"{cyc['p50']:.0f} p50 / {cyc['p99']:.0f} p99",
                 f"p99 < {CYCLE_P99_TARGET_US:.0f}: {'ok' if checks['controller_cycle_p99_below_1ms'] else 'MISSED'}"))
    ik = results["ik_solve_us"]
    rows.append(("full IK solve, warm (us)", f"{ik['p50']:.0f} p50 / {ik['p99']:.0f} p99", ""))
    print_rows(rows, 40)
    write_json(results, args.out)
    return 0
