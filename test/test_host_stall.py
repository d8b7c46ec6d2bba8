"""A stall of the whole machine mid-pass (as this VM's host causes now and then) leaves the grind alone.

A real-time cell (each node its own process) reproduces a demonstrated pass with the 1 kHz
stepper and the 125 Hz controller; while it presses, every node of the cell is frozen at once
(SIGSTOP, then SIGCONT 150 ms later), as when the host deschedules the whole VM. The simulation
stood still meanwhile, so the pass must go on where it was: the first set-point after the freeze
is one period on from the last (the stepper does not make up the stalled time, which jolted the
arm: 50 ms of feed at once took the force from 20 N to 6 N), nothing faults, and the measured
force stays with the commanded one through the resumption (no worse than elsewhere in the pass).
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from std_msgs.msg import Float64

from bag_ros_helpers import Probe
from cell_grind import DEMO, REPRODUCE, ROOT, TOPICS, cell_env, sh, start_recording, stop_recording
from geo_dmp_ros.experiments.cell_report import moving_average, pass_window, read_streams

pytestmark = pytest.mark.cell

FREEZE_S = 0.15
#: Where the pass is frozen, as the stepper's progress (fraction of the path): this
#: demonstration presses steadily, 20-26 N, from 3 s to 9 s into its ~14 s pass.
FREEZE_AT = 0.4
#: A controller log line saying it faulted: (wall time, s since the epoch; the line).
FAULT_LINE = re.compile(r"^\[\w+\] \[(\d+\.\d+)\] \[impedance_controller\]: (state (?:fault|sensor_fault).*)$", re.M)


def freeze(pids: list[int], seconds: float) -> float:
    """SIGSTOP every process, SIGCONT them ``seconds`` later; how long the first was stopped, s."""
    t0 = time.monotonic()
    for pid in pids:
        os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(max(0.0, seconds - (time.monotonic() - t0)))  # the stall itself, not a wait
    finally:
        for pid in pids:
            os.kill(pid, signal.SIGCONT)
    return time.monotonic() - t0


def stalled_grind(run: Path, domain: int, nodes: tuple[str, ...] = (), seconds: float = FREEZE_S,
                  stepper_params: tuple[str, ...] = ()) -> tuple[Path, float, list[tuple[float, str]], str]:
    """One grind in a fresh real-time cell, frozen for ``seconds`` once the pass is at FREEZE_AT:
    every node, or only ``nodes`` (names as in the run's pids/); ``stepper_params`` are the
    stepper's extra ``NAME:=VALUE``. Returns (its bag, the freeze's wall time in s since the
    epoch, the controller's faults as (time, line), the grind client's error output or '' when
    it succeeded)."""
    extra = [a for p in stepper_params for a in ("--with-param", f"dmp_stepper:{p}")]
    up = sh(ROOT / "scripts/cell_up.sh", run, "--part", "curved", "--tool", "disc", "--domain", domain,
            "--record-topics", TOPICS, "--with", "dmp_stepper", "--with-param", f"dmp_stepper:demo_bag:={DEMO}",
            "--with-param", "dmp_stepper:tool_frame:=tool_disc_tcp", *extra, timeout=240)
    env = cell_env(domain)
    grind, probe = None, None
    try:
        assert up.returncode == 0, up.stderr
        pids = [int(p.read_text()) for p in sorted((run / "pids").glob("*.pid"))
                if not nodes or p.stem in nodes]
        assert len(pids) >= (len(nodes) or 6), pids
        probe = Probe(domain, "host_stall_probe")
        progress: list[float] = []
        probe.node.create_subscription(Float64, "grind/progress", lambda m: progress.append(m.data), 10)
        bag = start_recording(env)
        grind = subprocess.Popen(REPRODUCE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        assert probe.spin_until(lambda: bool(progress) and progress[-1] >= FREEZE_AT, 120.0), progress[-3:]
        t_freeze = time.time()
        frozen = freeze(pids, seconds)
        print(f"froze {', '.join(nodes) or 'the cell'} for {frozen * 1e3:.0f} ms at progress {progress[-1]:.3f}")
        out, err = grind.communicate(timeout=300)
        stop_recording(env)
        log = (run / "logs" / "impedance_controller.log").read_text()
        faults = [(float(t), line) for t, line in FAULT_LINE.findall(log)]
        if grind.returncode == 0:
            stepper_log = (run / "logs" / "dmp_stepper.log").read_text()
            assert "geo pass complete" in stepper_log, stepper_log[-2000:]
        return bag, t_freeze, faults, "" if grind.returncode == 0 else err + out
    finally:
        if probe is not None:
            probe.close()
        if grind is not None and grind.poll() is None:
            grind.kill()
            grind.communicate()
        down = sh(ROOT / "scripts/cell_down.sh", run, timeout=60)
        assert down.returncode == 0, down.stderr


def unfaulted_stalled_grind(tmp_path: Path, domain: int, *args) -> tuple[Path, Path]:
    """:func:`stalled_grind` (extra ``args`` passed on) until a grind has no fault: (its bag, its
    run folder). A real-time grind: this VM's host now and then stalls one process for 60-150
    ms, which the controller's 50 ms watchdogs rightly retract on. Such a fault away from the
    freeze says nothing about it: that attempt is run again (at most three). One at the freeze
    fails the test."""
    for attempt in range(3):
        run = tmp_path / f"cell{attempt}"
        bag, t_freeze, faults, failed = stalled_grind(run, domain, *args)
        at_freeze = [line for t, line in faults if t_freeze - 0.1 <= t <= t_freeze + 1.5]
        assert not at_freeze, f"the freeze faulted the grind: {at_freeze}"
        if not faults:
            assert not failed, failed
            return bag, run
        print(f"attempt {attempt + 1}: a real-time fault away from the freeze, run again: {faults}")
    pytest.fail("three attempts, each faulted by a stall of this VM away from the freeze")


def longest_silence(t: np.ndarray, window: tuple[float, float]) -> tuple[int, int]:
    """The indices of the two messages (times ``t``, s) around their longest gap inside
    ``window`` (the pass, s)."""
    inside = np.flatnonzero((t > window[0]) & (t < window[1]))
    i = int(np.argmax(np.diff(t[inside])))
    return int(inside[i]), int(inside[i + 1])


def force_error_maxima(s, window: tuple[float, float], t_resume: float) -> tuple[float, float]:
    """The measured force's (25 ms centred mean) worst distance from the commanded one, N: from
    50 ms before ``t_resume`` to 300 ms after it, and while pressing steadily elsewhere (3-9 s
    into the pass: this demonstration's force steps; 7 N here)."""
    err = np.abs(moving_average(s.t_wrench, s.fn) - np.interp(s.t_wrench, s.t_des_wrench, s.fn_des))
    near = (s.t_wrench >= t_resume - 0.05) & (s.t_wrench <= t_resume + 0.3)
    steady = (s.t_wrench > window[0] + 3.0) & (s.t_wrench < window[0] + 9.0) & ~near
    assert near.any() and steady.any()
    return float(err[near].max()), float(err[steady].max())


@pytest.mark.skipif(not DEMO.is_dir(), reason="bags/curved_raster not shipped")
def test_a_stall_of_the_whole_cell_mid_pass_neither_jolts_nor_faults_the_grind(tmp_path, ros_domain):
    bag, _ = unfaulted_stalled_grind(tmp_path, ros_domain)
    s = read_streams(bag)
    window = pass_window(s)
    assert window is not None
    # The freeze: the longest silence of the set-point stream while pressing.
    before, after = longest_silence(s.t_des, window)
    gap = s.t_des[after] - s.t_des[before]
    print(f"set-point gap {gap * 1e3:.0f} ms at {s.t_des[before] - window[0]:.2f} s into the pass")
    assert gap >= 0.8 * FREEZE_S, "the freeze did not fall inside the pass"
    # One period on, not the stalled time made up: at this pass's feed (<= 30 mm/s) one 1 ms
    # period is <= 0.03 mm; 50 ms made up would be ~1 mm. (The first set-point after a stall was
    # computed before it; a make-up shows in the next ones.)
    steps = np.linalg.norm(np.diff(s.p_des[before:after + 10], axis=0), axis=1)
    inside = (s.t_des > window[0]) & (s.t_des < window[1])
    typical = float(np.median(np.linalg.norm(np.diff(s.p_des[inside], axis=0), axis=1)))
    print(f"largest set-point step across the freeze {steps.max() * 1e3:.3f} mm (typical {typical * 1e3:.3f} mm)")
    assert steps.max() < 0.1e-3, steps
    # The measured force stays with the commanded one through the resumption: no further off
    # than the pass's own worst while pressing steadily elsewhere. Made-up time: 11.5 N.
    near, steady = force_error_maxima(s, window, s.t_des[after])
    print(f"force error: max {near:.2f} N around the resumption, {steady:.2f} N elsewhere")
    assert near <= steady + 1.0


#: How long the bridge alone is frozen: the host once descheduled it for 56 ms mid-pass.
BRIDGE_FREEZE_S = 0.06


@pytest.mark.skipif(not DEMO.is_dir(), reason="bags/curved_raster not shipped")
def test_a_stall_of_the_bridge_alone_mid_pass_is_not_run_ahead_of(tmp_path, ros_domain):
    """Only the simulation stalls (SIGSTOP of sim_bridge, 60 ms): the stepper hears no tool_pose
    and holds its phase (pose_hold_after) instead of running on from the last pose, so the
    force stays with the commanded one when the arm moves again. Without the hold
    (pose_hold_after 0) it was 12.7-15.5 N off against 7.1 N elsewhere (two runs)."""
    bag, run = unfaulted_stalled_grind(tmp_path, ros_domain, ("sim_bridge",), BRIDGE_FREEZE_S)
    s = read_streams(bag)
    window = pass_window(s)
    assert window is not None
    # The freeze: the longest silence of the simulation's wrench while pressing (the stepper's
    # set-points go on).
    before, after = longest_silence(s.t_wrench, window)
    gap = s.t_wrench[after] - s.t_wrench[before]
    near, steady = force_error_maxima(s, window, s.t_wrench[after])
    print(f"bridge silent {gap * 1e3:.0f} ms; force error max {near:.2f} N around the resumption, "
          f"{steady:.2f} N elsewhere")
    assert gap >= 0.8 * BRIDGE_FREEZE_S, "the freeze did not fall inside the pass"
    assert near <= steady + 1.0
    stepper_log = (run / "logs" / "dmp_stepper.log").read_text()
    assert "the phase held" in stepper_log, stepper_log[-2000:]
