"""A pass never hangs (issue 10, item 4): the stepper ends a running pass with zero force when
the impedance controller reports a fault on its latched status, or when the geo progress stalls;
the grind client ends its wait on either and on a controller fault by itself.

Multi-process like test_dmp_stepper.py: ``.venv/bin/dmp_stepper`` started with Popen on the
test's ROS_DOMAIN_ID (``ros_domain``) and ended by PID; an rclpy probe in this process plays
the controller (its JSON ``~/status``, latched) and the robot (``tool_pose``); the client
(``grind_motion.start_and_wait``) runs in a process of its own. Behaviour is asserted, with
generous time bounds only: a pass ends "at once" here if it ends seconds before it could have
completed.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped, WrenchStamped  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from std_msgs.msg import Float64, String  # noqa: E402

from bag_ros_helpers import LightProbe, read_log, ros_env, start_node, stop_process  # noqa: E402
from geo_dmp_ros.core.craftsman import CHAMFER_EXPERIMENT_STYLE, chamfer_demonstration  # noqa: E402
from geo_dmp_ros.io.csv_io import write_demo_csv  # noqa: E402
from geo_dmp_ros.nodes import conversions as conv  # noqa: E402
from geo_dmp_ros.nodes.status import STATUS_QOS, parse_status  # noqa: E402

pytestmark = pytest.mark.cell

STEPPER = "dmp_stepper"
CONTROLLER_STATUS = "/impedance_controller/status"
DEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
#: A noise-free 60 mm/s chamfer pass (7 s at speed 1, pressing up to 22 N).
DEMO = chamfer_demonstration(style=CHAMFER_EXPERIMENT_STYLE.replace(feed_speed=(0.06, 0.06), rest=0.4).noise_free())[0]
NO_CONTACT = {"state": "fault", "reason": "no contact within 30 mm", "phase": "FAULT", "enabled": True,
              "retract_done": False, "rejected": []}
RUNNING = {"state": "running", "reason": "", "phase": "FREE", "enabled": True, "retract_done": False, "rejected": []}

#: The grind client in a process of its own (its own rclpy default context): start the pass,
#: wait, print the outcome and when it came (time.monotonic is system-wide).
CLIENT = """
import json, sys, time
import rclpy
from geo_dmp_ros.nodes.grind_motion import start_and_wait
rclpy.init()
node = rclpy.create_node("pass_ends_client")
try:
    ok, message, progress = start_and_wait(node, "/dmp_stepper", True, 30.0, float(sys.argv[1]))
    print(json.dumps({"ok": ok, "message": message, "progress": progress, "t": time.monotonic()}), flush=True)
finally:
    node.destroy_node()
    rclpy.try_shutdown()
"""


class PassProbe(LightProbe):
    """The controller's status (latched, as the controller publishes it), the robot's tool_pose
    (an echo of every 4th set-point, or a fixed pose), and what the stepper publishes."""

    def __init__(self, domain: int) -> None:
        super().__init__(domain, "pass_ends_probe")
        n = self.node
        self.status: list[str] = []
        self.forces: list[float] = []
        self.poses = 0
        self.progress: list[float] = []
        self.echo = False
        self.hold: PoseStamped | None = None
        self.last_msg: PoseStamped | None = None
        self.last_pose_t = 0.0  # time.monotonic() of the last set-point received
        self.pub_ctl = n.create_publisher(String, CONTROLLER_STATUS, STATUS_QOS)  # as the controller publishes
        self.pub_tool = n.create_publisher(PoseStamped, "tool_pose", qos_profile_sensor_data)
        n.create_subscription(String, f"{STEPPER}/status", lambda m: self.status.append(parse_status(m.data).text), STATUS_QOS)
        n.create_subscription(PoseStamped, "grind/desired_pose", self._on_pose, DEEP)
        n.create_subscription(WrenchStamped, "grind/desired_wrench",
                              lambda m: self.forces.append(conv.desired_normal_force(m.wrench)), DEEP)
        n.create_subscription(Float64, "grind/progress", lambda m: self.progress.append(m.data), 50)

    def _on_pose(self, msg: PoseStamped) -> None:
        self.poses += 1
        self.last_pose_t = time.monotonic()
        self.last_msg = msg
        if self.poses % 4:
            return
        if self.echo:
            self.pub_tool.publish(msg)
        elif self.hold is not None:
            self.pub_tool.publish(self.hold)

    def controller(self, status: dict) -> None:
        self.pub_ctl.publish(String(data=json.dumps(status)))

    def ended(self, since: int = 0) -> list[str]:
        return [s for s in self.status[since:] if re.match(r"(fault|done|idle): pass \d+:", s)]

    def wait_ended(self, timeout: float, since: int = 0) -> str:
        if not self.spin_until(lambda: bool(self.ended(since)), timeout):
            raise AssertionError(f"the pass did not end within {timeout} s; status {self.status[since:]}")
        return self.ended(since)[-1]

    def assert_stream_ended_unloaded(self) -> None:
        self.spin_until(lambda: False, 0.3)  # the final set-points
        assert self.forces and self.forces[-1] == 0.0, "the stream must end with zero desired force"
        n = self.poses
        self.spin_until(lambda: False, 0.3)
        assert self.poses == n, "set-points went on after the pass ended"


def _demo_csv(tmp_path: Path) -> str:
    path = tmp_path / "chamfer.csv"
    write_demo_csv(path, DEMO)
    return str(path)


@pytest.fixture()
def stepper(tmp_path: Path, request, ros_domain: int):
    """``dmp_stepper`` learned from the chamfer CSV on the test's domain; yields (process, probe)."""
    params = request.param
    log = tmp_path / "dmp_stepper.log"
    proc = start_node(STEPPER, ros_domain, {"demo_csv": _demo_csv(tmp_path), **params}, log)
    probe = None
    try:
        probe = PassProbe(ros_domain)
        probe.controller(RUNNING)  # a controller that is up, following set-points
        if not probe.spin_until(lambda: any(s.startswith("idle:") and "geo skill learned" in s
                                            for s in probe.status), 60.0):
            raise AssertionError(f"the stepper did not learn its skill: {probe.status}")
        yield proc, probe
    finally:
        if probe is not None:
            probe.close()
        code = stop_process(proc)
        print(f"\n--- dmp_stepper (exit {code}) ---\n" + read_log(log)[-4000:])
        assert code == 0, f"dmp_stepper exited with {code}"


def _client(domain: int, done_timeout: float = 120.0) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", CLIENT, str(done_timeout)], env=ros_env(domain),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _client_result(proc: subprocess.Popen, timeout: float = 60.0) -> dict:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        stop_process(proc)
        out, err = proc.communicate()
        raise AssertionError(f"the client did not return within {timeout} s: {out} {err}")
    assert proc.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def _wait_pressing(probe: PassProbe, client: subprocess.Popen) -> None:
    """Until the stepper's pass (started by the client) asks for more than 5 N."""
    ok = probe.spin_until(lambda: client.poll() is not None or (bool(probe.forces) and probe.forces[-1] > 5.0), 60.0)
    assert ok and client.poll() is None, f"the pass never pressed: {probe.status} {client.poll()}"


# -- (i) the controller faults: the stepper ends the pass, the client returns with its reason ----

@pytest.mark.parametrize("stepper", [{"speed": 0.25}], indirect=True)
def test_a_controller_fault_ends_the_pass_unloaded(stepper, ros_domain) -> None:
    """A 28 s pass (speed 0.25) pressing; the controller retracts ("no contact within 30 mm"):
    the stepper ends the pass with zero force and a status naming the controller and its
    reason, the client returns with it, and the next start is refused until the controller is
    out of its fault."""
    _, probe = stepper
    mark = len(probe.status)
    client = _client(ros_domain)
    try:
        _wait_pressing(probe, client)
        t_fault = time.monotonic()
        probe.controller(NO_CONTACT)
        end = probe.wait_ended(10.0, since=mark)
        t_end = time.monotonic()
        probe.assert_stream_ended_unloaded()
        assert re.match(r"fault: pass \d+: the controller faulted: no contact within 30 mm \(state fault on "
                        + re.escape(CONTROLLER_STATUS) + r"\)", end), end
        assert "final 0 N set-point" in end
        assert max(probe.forces) > 5.0
        assert probe.progress[-1] < 0.8, "the pass ran on"  # it ended long before it could complete
        assert t_end - t_fault < 10.0
        res = _client_result(client)
    finally:
        if client.poll() is None:
            stop_process(client)
    print(res)
    assert not res["ok"] and res["message"] == end, res
    assert res["t"] - t_fault < 10.0, "the client waited on"

    # The controller still reports its fault: no new pass until it is cleared.
    n = probe.poses
    refused = probe.call(f"{STEPPER}/start")
    assert not refused.success and "the controller is in a fault: no contact within 30 mm" in refused.message
    probe.spin_until(lambda: False, 0.3)
    assert probe.poses == n, "a pass started against a faulted controller"
    probe.controller(RUNNING)  # reset_fault: the controller follows set-points again
    assert probe.spin_until(lambda: probe.call(f"{STEPPER}/start").success, 20.0)
    assert probe.spin_until(lambda: probe.poses > n + 200, 10.0)
    assert probe.call(f"{STEPPER}/stop").success


# -- (ii) the robot stops following: the geo progress stalls, the pass ends -----------------------

@pytest.mark.parametrize("stepper", [{"stall_timeout": 1.0}], indirect=True)
def test_a_stalled_progress_ends_the_pass_unloaded(stepper) -> None:
    """Closed loop until the pass presses, then tool_pose stays where the robot stopped (it
    retracted, or is stuck): phase stopping holds the set-point, and after stall_timeout the
    pass ends with zero force and says where and for how long it stalled."""
    _, probe = stepper
    mark = len(probe.status)
    probe.echo = True
    assert probe.call(f"{STEPPER}/start").success
    assert probe.spin_until(lambda: bool(probe.forces) and probe.forces[-1] > 5.0 and bool(probe.progress), 30.0), \
        probe.status[mark:]
    probe.hold = probe.last_msg
    probe.echo = False
    at_hold = probe.progress[-1]
    end = probe.wait_ended(20.0, since=mark)
    probe.assert_stream_ended_unloaded()
    m = re.match(r"fault: pass \d+: progress stalled at (\d\.\d+) for (\d+\.\d) s \(less than 0\.1 mm of path; "
                 r"stall_timeout 1 s\)", end)
    assert m, end
    assert float(m.group(2)) >= 1.0
    assert abs(float(m.group(1)) - at_hold) < 0.05, (at_hold, end)
    assert "final 0 N set-point" in end
    assert probe.progress[-1] < 0.8


# -- a stepper frozen for a second resumes where the pass was ----------------------------------

@pytest.mark.parametrize("stepper", [{}], indirect=True)
def test_a_stepper_frozen_for_a_second_resumes_instead_of_jumping_ahead(stepper) -> None:
    """SIGSTOP the stepper for 1 s mid-pass (as a SIGKILLed DDS participant once froze it for
    2 s): the 60 mm/s pass resumes where it was (a late tick makes up no time) and
    completes, instead of catching up 60 mm at once, which its own set-point gate refuses
    (max_jump)."""
    import signal

    proc, probe = stepper
    mark = len(probe.status)
    probe.echo = True
    assert probe.call(f"{STEPPER}/start").success
    assert probe.spin_until(lambda: bool(probe.progress) and probe.progress[-1] > 0.2, 30.0), probe.status[mark:]
    os.kill(proc.pid, signal.SIGSTOP)
    try:  # frozen until no set-point has come for 1 s
        assert probe.spin_until(lambda: time.monotonic() - probe.last_pose_t >= 1.0, 10.0)
    finally:
        os.kill(proc.pid, signal.SIGCONT)
    end = probe.wait_ended(30.0, since=mark)
    assert end.startswith("done: pass"), end
    missed = int(re.search(r"(\d+) missed periods", end).group(1))
    assert missed >= 900, end  # the freeze was counted


# -- the client watches the controller itself: a stepper that does not still ends its wait ------

@pytest.mark.parametrize("stepper", [{"speed": 0.25, "controller_status_topic": "''", "stall_timeout": 0.0}],
                         indirect=True)
def test_the_client_ends_its_wait_on_a_controller_fault_by_itself(stepper, ros_domain) -> None:
    """With the stepper blind to the controller (controller_status_topic '') and no stall check,
    only the client sees the fault: it returns, saying what the controller reported and that the
    stepper still streams, while the stepper carries on until it is stopped."""
    _, probe = stepper
    mark = len(probe.status)
    client = _client(ros_domain)
    try:
        _wait_pressing(probe, client)
        t_fault = time.monotonic()
        probe.controller(NO_CONTACT)
        res = _client_result(client)
    finally:
        if client.poll() is None:
            stop_process(client)
    print(res)
    assert not res["ok"], res
    assert res["message"].startswith(f"the controller faulted during the pass (fault: no contact within 30 mm on "
                                     f"{CONTROLLER_STATUS})"), res
    assert "/dmp_stepper still streams" in res["message"], res
    assert res["t"] - t_fault < 10.0, "the client waited on"
    assert not probe.ended(mark), "the stepper was told not to watch the controller"
    n = probe.poses
    assert probe.spin_until(lambda: probe.poses > n + 200, 10.0)
    assert probe.call(f"{STEPPER}/stop").success
    end = probe.wait_ended(10.0, since=mark)
    assert end.startswith("idle: pass ") and "stopped by ~/stop" in end, end
    probe.assert_stream_ended_unloaded()


@pytest.mark.parametrize("stepper", [{"speed": 0.25}], indirect=True)
def test_the_client_ends_its_wait_on_a_controller_fault_when_the_stepper_hangs(stepper, ros_domain) -> None:
    """The stepper hangs (SIGSTOP) mid-pass, then the controller faults (its set-point watchdog
    would retract): the client does not wait for the 5 s silence timeout; it says what the
    controller reported and that the stepper went silent. Resumed, the stepper ends the pass."""
    import signal

    proc, probe = stepper
    mark = len(probe.status)
    client = _client(ros_domain)
    stopped = False
    try:
        _wait_pressing(probe, client)
        proc.send_signal(signal.SIGSTOP)  # our own process, by PID
        stopped = True
        probe.spin_until(lambda: False, 0.3)
        probe.controller({**NO_CONTACT, "reason": "set-point stream lost while pressing"})
        res = _client_result(client)
    finally:
        if stopped:
            proc.send_signal(signal.SIGCONT)
        if client.poll() is None:
            stop_process(client)
    print(res)
    assert not res["ok"], res
    assert res["message"].startswith("the controller faulted during the pass (fault: set-point stream lost while "
                                     "pressing on "), res
    # Not the silence timeout ("no grind/progress for 5 s", 4.7 s after the fault): the
    # controller's fault ended the wait, and the client measured the stepper's silence (0.8 s).
    assert re.search(r"the stepper went silent: no grind/progress for \d+\.\d s", res["message"]), res
    end = probe.wait_ended(20.0, since=mark)  # resumed: the latched fault (or its own late tick) ends it
    assert end.startswith("fault: pass "), end
    probe.assert_stream_ended_unloaded()
