"""Faults across the running cell: sim_bridge and impedance_controller as processes on a
ROS_DOMAIN_ID of their own (``module_ros_domain``), a probe node injecting bad messages, stopping
streams, setting bad parameters over SetParameters, and killing nodes with SIGKILL.

Behaviour is asserted with generous time bounds (the precise "within 100 ms" figures come from
``geo-dmp bench faults``). The controller runs with ``setpoint_timeout:=1.0`` and
``sensor_recovery:=5.0`` so that the probe and the bridge, Python processes on a possibly
loaded machine, do not trip the watchdogs by stalling (seen here, 2 cores shared with other
test runs: probe stalls of 0.7 s, bridge gaps over 2 s); the driver-hang test lowers
sensor_recovery for its own run (parameters are live), and the 50 ms / 0.5 s defaults are
exercised in simulated time in test_controller_faults.py. Setting up a pressing state is
retried after such a stall.
"""
from __future__ import annotations

import itertools
import signal
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402

from geo_dmp_ros.bench.cell_probe import CellProbe  # noqa: E402
from geo_dmp_ros.bench.faults import Grinder, bridge_process, command_stream_ok, controller_process  # noqa: E402
from geo_dmp_ros.dds_env import may_use_shared_memory  # noqa: E402
from geo_dmp_ros.robot.kinematics import RobotModel  # noqa: E402

pytestmark = pytest.mark.cell

CONTROLLER_ARGS = ["-p", "setpoint_timeout:=1.0", "-p", "sensor_recovery:=5.0"]
ROBOT = RobotModel("disc")
MAX_STEP = 1.5 * ROBOT.qd_max * 0.008 + 1e-6  # the controller's last gate per cycle


@pytest.fixture(scope="module")
def cell(module_ros_domain: int):
    bridge = bridge_process(module_ros_domain).start()
    ctl = controller_process(module_ros_domain, CONTROLLER_ARGS).start()
    probe = CellProbe(module_ros_domain, "cell_faults_probe")
    diags: list[DiagnosticArray] = []
    probe.node.create_subscription(DiagnosticArray, "diagnostics", diags.append, 10)
    try:
        up = probe.wait_until(lambda: bool(probe.truth) and bool(probe.cmds)
                              and probe.state().get("state") == "running", 60.0)
        assert up, "the cell did not come up:\n" + bridge.log_tail() + ctl.log_tail()
        yield {"bridge": bridge, "ctl": ctl, "probe": probe, "grinder": Grinder(probe), "diags": diags}
    finally:
        probe.stream(None)
        print("\n--- sim_bridge ---\n" + bridge.log_tail(2000) + "\n--- impedance_controller ---\n" + ctl.log_tail(5000))
        probe.close()
        ctl.close()
        bridge.close()


def _press(cell, attempts: int = 4) -> None:
    probe, grinder = cell["probe"], cell["grinder"]
    for _ in range(attempts):
        if probe.state().get("state") not in ("running", "holding"):
            probe.stream(None)
            probe.spin_for(0.05)
            res = probe.reset_fault()
            if not res.success:
                probe.spin_for(1.0)
                continue
        if grinder.press() and probe.state().get("state") == "running":
            return
        print(f"pressing set-up failed, retrying: fn {probe.fn_recent():.1f} N, {probe.state()}")
    pytest.fail(f"could not press: fn {probe.fn_recent():.1f} N, {probe.state()}")


def _diag_values(cell) -> dict[str, str]:
    """The controller's latest diagnostics as key -> value."""
    return {kv.key: kv.value for kv in cell["diags"][-1].status[0].values}


def test_bad_messages_never_reach_a_joint_command(cell) -> None:
    probe, grinder = cell["probe"], cell["grinder"]
    _press(cell)
    p, q, f = grinder.p_surface, grinder.q, grinder.fn
    probe.stream(None)
    bad = [
        (np.array([np.nan, 0.05, 0.25]), q, f), (p, np.array([0.0, np.inf, 0.0, 0.0]), f),
        (p, 1.01 * q, f),                                   # non-unit quaternion (1e-2 > 1e-3)
        (p, q, f, "base_link"), (p, q, f, "world", "sensor"),  # wrong frames
        (p, q, f, "world", "tool", time.time_ns() - 3_000_000_000),  # 3 s old
        (p + np.array([0.3, 0.0, 0.0]), q, f),              # 0.3 m jump
        (np.array([0.6, 0.05, -0.5]), q, f),               # outside the workspace box
        (p, q, 500.0), (p, q, -20.0), (p, q, float("nan")), (p, q, 60.0),  # absurd forces
    ]
    expected = {"grind/desired_pose." + r for r in ("nonfinite", "quaternion", "frame", "stale_stamp", "jump",
                                                    "workspace")}
    expected |= {"grind/desired_wrench." + r for r in ("frame", "stale_stamp", "force_range", "nonfinite")}
    # The counters (on diagnostics) are the cell's since it started: this test's are the increase.
    before = _diag_values(cell) if cell["diags"] else {}
    n_cmd = len(probe.cmds)
    t_start = time.monotonic()
    k = 0
    nxt = time.monotonic()
    # At least 1.5 s; on until every kind was seen (best-effort streams drop some under load).
    while time.monotonic() - t_start < 10.0:
        if time.monotonic() - t_start > 1.5 and expected <= set(probe.state().get("rejected", [])):
            break
        probe.publish(p, q, f)  # the good stream goes on at 125 Hz, a bad message after each
        probe.publish(*bad[k % len(bad)])
        k += 1
        nxt += 0.008
        probe.spin_for(max(nxt - time.monotonic(), 0.0))
    probe.stream(lambda t: (p, q, f))
    assert probe.wait_until(lambda: len(probe.cmds) > n_cmd + 50, 15.0), "the controller stopped commanding"
    cmds = probe.cmds[n_cmd:]
    ok, why = command_stream_ok(cmds, MAX_STEP)
    assert ok, why
    # Nothing moved the arm towards the bad targets, and it still presses with the good force.
    p_now, _ = probe.tool()
    assert np.linalg.norm(p_now - p) < 3e-3
    assert abs(probe.fn_fresh() - f) < 2.0
    st = probe.state()
    assert st["state"] == "running", st
    # Seen once in 22 runs of this module beside a busy loop (on UDP and on shared memory alike):
    # the probe's latest status listed no rejection at all. The log says whether the controller
    # rejected anything.
    assert expected <= set(st["rejected"]), (f"{sorted(expected - set(st['rejected']))} not rejected; "
                                             f"{len(probe.status)} statuses heard\n{cell['ctl'].log_tail()}")
    # The counters are on diagnostics (about 1 Hz).
    n_diag = len(cell["diags"])
    assert probe.wait_until(lambda: len(cell["diags"]) > n_diag, 15.0)
    values = _diag_values(cell)
    assert values["state"] in ("running", "fault") and "events.setpoint_lost_retracts" in values

    def added(key: str) -> int:
        return int(values.get(key, 0)) - int(before.get(key, 0))

    # (best-effort streams may drop some under load: the counts are of what arrived)
    assert 0 < added("rejected.grind/desired_pose.nonfinite") <= 2 * (k // len(bad) + 1)
    assert 0 < added("rejected.grind/desired_wrench.force_range") <= 3 * (k // len(bad) + 1)
    assert added("rejected_total") >= len(expected)


def test_out_of_range_parameters_are_refused(cell) -> None:
    probe = cell["probe"]
    refused = {"max_force": 500.0, "setpoint_timeout": -1.0, "confirm_ticks": 0, "sensor_timeout": 5.0,
               "max_jump": 0.0, "rate": 250.0}
    for name, value in refused.items():
        [(ok, reason)] = probe.set_parameters({name: value})
        assert not ok and reason, (name, value)
    # Combinations the law or the supervisor refuse (the on-set-parameters callback).
    [(ok, reason)] = probe.set_parameters({"contact_force": 0.2})
    assert not ok and "release_force" in reason
    [(ok, reason)] = probe.set_parameters({"workspace_min": [1.5, 0.0, 0.0]})
    assert not ok and "workspace" in reason
    [(ok, reason)] = probe.set_parameters({"sensor_recovery": 0.01})
    assert not ok and "sensor_recovery" in reason
    [(ok, reason)] = probe.set_parameters({"max_force": 50})  # an integer for a double
    assert not ok
    # A refused value changed nothing; a good one is taken.
    assert probe.get_parameters(["max_force", "setpoint_timeout", "confirm_ticks", "contact_force", "rate",
                                 "workspace_min"]) == {
        "max_force": 60.0, "setpoint_timeout": 1.0, "confirm_ticks": 2, "contact_force": 2.0, "rate": 125.0,
        "workspace_min": [0.2, -0.6, 0.1]}
    assert probe.set_parameters({"max_force": 55.0}) == [(True, "")]
    assert probe.get_parameters(["max_force"]) == {"max_force": 55.0}
    assert probe.set_parameters({"max_force": 60.0}) == [(True, "")]


def _retracted(probe: CellProbe, p0: np.ndarray, z: np.ndarray, what: str) -> None:
    assert probe.wait_until(lambda: probe.state().get("state") == "fault", 15.0), probe.state()
    assert what in probe.state()["reason"], probe.state()
    assert probe.wait_until(lambda: probe.fn_recent(0.05) < 1.0, 15.0), probe.fn_recent()
    # lifted off along -z_tool (the simulation may run slower than real time under load)
    assert probe.wait_until(lambda: float((p0 - probe.tool()[0]) @ z) > 0.007, 15.0), probe.tool()[0]


def test_limits_trip_a_safe_retract(cell) -> None:
    probe, grinder = cell["probe"], cell["grinder"]
    # Over-force: the limit is lowered below the force being pressed.
    _press(cell)
    p0, r0 = probe.tool()
    assert probe.set_parameters({"max_force": 12.0}) == [(True, "")]
    _retracted(probe, p0, r0[:, 2], "above the limit 12 N")
    assert probe.set_parameters({"max_force": 60.0}) == [(True, "")]
    # Excessive speed: the desired pose runs away along the surface at 1 m/s.
    _press(cell)
    p0, r0 = probe.tool()
    p, q, f = grinder.p_surface.copy(), grinder.q, grinder.fn
    x = r0[:, 0]
    n_cmd = len(probe.cmds)
    # 8 mm a set-point stamped 8 ms apart (1 m/s), by count and not by time, both: timed, a stall
    # of this process made the whole 40 mm one step whose stamps said under 0.5 m/s, and the arm
    # went after it until the force tripped (78 N, in the suite); stamped when sent, stalls of
    # 16 ms and more between the sends did the same (86 N, in the suite).
    steps, t0 = itertools.count(1), time.time_ns()

    def runaway(_t: float) -> tuple[np.ndarray, np.ndarray, float, int]:
        k = next(steps)
        return p + min(k * 0.008, 0.04) * x, q, f, t0 + k * 8_000_000

    probe.stream(runaway)
    _retracted(probe, p0, r0[:, 2], "max_cartesian_speed")
    probe.stream(None)
    ok, why = command_stream_ok(probe.cmds[n_cmd:], MAX_STEP)
    assert ok, why
    assert abs(float((probe.tool()[0] - p0) @ x)) < 0.02  # it did not follow the runaway


def test_setpoint_stream_stop_while_pressing_retracts_and_reset_restores(cell) -> None:
    probe, grinder = cell["probe"], cell["grinder"]
    _press(cell)
    p0, r0 = probe.tool()
    n_status = len(probe.status)
    t0 = time.monotonic()
    probe.stream(None)  # the stepper dies
    assert probe.wait_until(lambda: probe.state().get("state") == "fault", 15.0), probe.state()
    assert "set-point stream lost" in probe.state()["reason"]
    t_fault = next(t for t, s in probe.status[n_status:] if s["state"] == "fault")
    assert t_fault - t0 < 5.0  # the 1 s watchdog, with room for a loaded machine
    assert probe.wait_until(lambda: probe.fn_recent(0.05) < 1.0, 15.0)
    assert probe.wait_until(lambda: float((p0 - probe.tool()[0]) @ r0[:, 2]) > 0.008, 15.0)
    probe.spin_for(0.5)
    lifted = float((p0 - probe.tool()[0]) @ r0[:, 2])
    assert 0.008 < lifted < 0.015, lifted  # 10 mm, then held
    # Latched: set-points coming back do not move the arm until the fault is cleared.
    grinder.hold_stream()
    probe.spin_for(0.5)
    assert probe.state()["state"] == "fault" and probe.fn_fresh() < 1.0
    probe.stream(None)
    res = probe.reset_fault()
    assert res.success and "set-point stream lost" in res.message
    _press(cell)  # the cell is usable again without restarting a node


def test_driver_hang_stops_commands_and_latches(cell) -> None:
    probe = cell["probe"]
    _press(cell)
    assert probe.set_parameters({"sensor_recovery": 0.5}) == [(True, "")]
    try:
        _driver_hang(cell)
    finally:
        probe.set_parameters({"sensor_recovery": 5.0})


def _driver_hang(cell) -> None:
    probe, bridge = cell["probe"], cell["bridge"]
    n_status = len(probe.status)
    bridge.signal(signal.SIGSTOP)  # joint_states and the wrench stop
    try:
        probe.spin_for(1.5)
        # Drain what is still queued: on a loaded machine this process can run a second behind.
        assert probe.wait_until(lambda: not probe.fn or probe.fn[-1][0] < time.monotonic() - 0.3, 10.0)
        probe.spin_for(0.3)
        # Judged by header stamps (both nodes stamp with the wall clock), not by receipt times.
        last_sensor = probe.sensor_stamp
        last_cmd = max((c[1] for c in probe.cmds), default=0.0)
        assert last_cmd - last_sensor < 0.5, \
            f"commands went on for {last_cmd - last_sensor:.2f} s after the last joint_states"
    finally:
        bridge.signal(signal.SIGCONT)
    assert probe.wait_until(lambda: probe.driver_alive_since(time.monotonic() - 0.05), 10.0)
    probe.spin_for(0.5)
    states = [s["state"] for _, s in probe.status[n_status:]]
    assert "sensor_lost" in states and states[-1] == "sensor_fault", states
    n_cmd = len(probe.cmds)
    probe.spin_for(0.3)
    assert len(probe.cmds) == n_cmd, "commanding again before the fault was cleared"
    assert cell["ctl"].alive() and bridge.alive()
    assert probe.reset_fault().success
    assert probe.wait_until(lambda: len(probe.cmds) > n_cmd + 20, 15.0)


def test_controller_sigkill_while_pressing_and_restart(cell) -> None:
    probe, grinder, ctl, bridge = cell["probe"], cell["grinder"], cell["ctl"], cell["bridge"]
    _press(cell)
    p_pressed, _ = probe.tool()
    assert probe.fn_fresh() > 0.5 * grinder.fn
    t_kill = time.monotonic()
    ctl.kill()  # SIGKILL while pressing
    probe.spin_for(1.0)
    assert bridge.alive() and probe.wait_until(lambda: probe.driver_alive_since(t_kill + 1.0), 10.0), \
        "the bridge stopped with the controller"
    # The drive's command watchdog holds the measured joints: the spring's pre-load, and with it
    # the pressing force, goes; the arm stays where it was.
    assert probe.wait_until(lambda: probe.fn_recent(0.05) < 1.0, 10.0), probe.fn_recent(0.05)
    p_held, _ = probe.tool()
    assert np.linalg.norm(p_held - p_pressed) < 3e-3, (p_held, p_pressed)
    probe.spin_for(0.5)
    assert np.linalg.norm(probe.tool()[0] - p_held) < 5e-4 and probe.fn_fresh(0.05) < 1.0
    probe.stream(None)
    n_cmd = len(probe.cmds)
    ctl.start()
    if not probe.wait_until(lambda: len(probe.cmds) > n_cmd + 10 and probe.state().get("state") == "running", 60.0):
        t_check = time.monotonic()
        restarted = ctl.log_tail().rsplit("--- start", 1)[-1]  # the restarted process's own log
        deaf = "state waiting" in restarted and "state running" not in restarted
        if deaf and may_use_shared_memory() and probe.wait_until(lambda: probe.driver_alive_since(t_check), 2.0):
            # The bridge publishes (this probe hears it) and the restarted process, up and
            # waiting for its sensors, hears nothing (nor does this probe hear its status): Fast
            # DDS 2.14's shared memory after a SIGKILL (eProsima/Fast-DDS#5053), which the
            # project's UDP profile (dds_env) avoids; on it, this is a failure.
            pytest.xfail("the controller restarted after its SIGKILL hears nothing while the bridge publishes "
                         "(Fast DDS after SIGKILL, eProsima/Fast-DDS#5053): " + restarted[-600:])
        pytest.fail(ctl.log_tail())
    p_now, _ = probe.tool()
    target = p_now + 0.02 * grinder.normal  # up off the part
    probe.stream(lambda t: (p_now + min(t, 1.0) * (target - p_now), grinder.q, 0.0))
    assert probe.wait_until(lambda: np.linalg.norm(probe.tool()[0] - target) < 2e-3, 10.0), probe.tool()[0]
    probe.stream(None)
