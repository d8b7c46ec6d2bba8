"""sim_bridge and impedance_controller as separate processes over DDS: send a desired pose and
normal force, see the arm get there and press."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped, WrenchStamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from bag_ros_helpers import LightProbe  # noqa: E402
from geo_dmp_ros.core.parts import FREEFORM_PARTS  # noqa: E402
from geo_dmp_ros.nodes import conversions as conv  # noqa: E402
from geo_dmp_ros.nodes.qos import SENSOR  # noqa: E402
from geo_dmp_ros.nodes.spinning import spin_for  # noqa: E402

pytestmark = pytest.mark.cell

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _spawn(domain: int, exe: str, *ros_args: str) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    return subprocess.Popen([str(BIN / exe), "--ros-args", *ros_args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
    return proc.stdout.read() if proc.stdout else ""


@pytest.fixture()
def cell_processes(ros_domain: int):
    xy = (0.6, 0.05)
    bridge = _spawn(ros_domain, "sim_bridge", "--params-file", str(ROOT / "config/sim_bridge.yaml"),
                    "-p", "part:=gentle", "-p", f"start_where:=[{xy[0]}, {xy[1]}]", "-p", "start_clearance:=0.01")
    # A generous set-point watchdog (1 s, the most the controller takes): this probe publishes
    # from its own loop in the test process, which this VM's host stalled for over 0.5 s (the
    # watchdogs are tested in test_controller_faults.py and test_cell_faults.py).
    ctl = _spawn(ros_domain, "impedance_controller", "--params-file", str(ROOT / "config/impedance_controller.yaml"),
                 "-p", "setpoint_timeout:=1.0")
    procs = [bridge, ctl]
    try:
        yield xy, procs
    finally:
        logs = [_stop(p) for p in procs]
        print("\n--- sim_bridge ---\n" + logs[0][-3000:] + "\n--- impedance_controller ---\n" + logs[1][-3000:])


def test_arm_reaches_the_desired_pose_and_force(cell_processes, ros_domain: int) -> None:
    (x, y), procs = cell_processes
    part = FREEFORM_PARTS["gentle"]
    p_des = part.point(x, y)
    q_des = part.design_orientation(x, y)
    fn_des = 15.0

    # A probe that keeps up with the 1 kHz wrench on a loaded machine (the EventsExecutor, at
    # SCHED_FIFO): with rclpy's SingleThreadedExecutor, 1.3k callbacks a second starved this
    # process, its set-points fell 528 ms behind and the controller, pressing, retracted.
    probe = LightProbe(ros_domain, "cell_probe")
    node, executor = probe.node, probe.executor
    got: dict[str, list] = {"fn": [], "pose": [], "cmd": []}
    node.create_subscription(WrenchStamped, "ft_sensor/wrench",
                             lambda m: got["fn"].append(conv.measured_normal_force(m.wrench)), SENSOR)
    node.create_subscription(PoseStamped, "tool_pose", lambda m: got["pose"].append(conv.pose_from_msg(m.pose)),
                             SENSOR)
    node.create_subscription(JointState, "joint_commands", lambda m: got["cmd"].append(time.monotonic()), SENSOR)
    pub_pose = node.create_publisher(PoseStamped, "grind/desired_pose", 10)
    pub_wrench = node.create_publisher(WrenchStamped, "grind/desired_wrench", 10)
    try:
        deadline = time.monotonic() + 40.0
        while not (got["pose"] and got["fn"]) and time.monotonic() < deadline:
            assert all(p.poll() is None for p in procs), "a node died at start-up"
            executor.spin_once(timeout_sec=0.05)
        assert got["pose"] and got["fn"], "no tool_pose / wrench from the nodes"

        # Come down from the start (10 mm above) at 10 mm/s: a target stepped onto a hard part
        # hits it at the controller's speed limit (a force spike beyond max_force).
        p_start = got["pose"][-1][0]
        t_start = time.monotonic()
        reached = False
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and not reached:
            stamp = node.get_clock().now().to_msg()
            a = min((time.monotonic() - t_start) * 0.01 / max(np.linalg.norm(p_start - p_des), 1e-6), 1.0)
            pub_pose.publish(conv.pose_stamped(p_start + a * (p_des - p_start), q_des, "world", stamp))
            w = WrenchStamped()
            w.header.stamp, w.header.frame_id = stamp, "tool"
            conv.desired_wrench(fn_des, w.wrench)
            pub_wrench.publish(w)
            spin_for(executor, 0.02, step=0.005)
            if len(got["fn"]) > 600 and len(got["pose"]) > 60:
                fn_recent = np.mean(got["fn"][-500:])
                p_now, q_now = got["pose"][-1]
                n = part.normal(x, y)
                e = p_now - p_des
                tangential = np.linalg.norm(e - (e @ n) * n)
                reached = abs(fn_recent - fn_des) < 1.0 and tangential < 1e-3 and abs(e @ n) < 2e-3
        assert reached, f"not reached: fn {np.mean(got['fn'][-500:]):.2f} N, pose {got['pose'][-1][0]}"
        from geo_dmp_ros.core import quaternion as quat
        assert quat.angle_error_deg(q_des, quat.as_quaternions(got["pose"][-1][1])) < 1.0

        # Disabling stops the command stream; the bridge's reset service answers.
        cli = node.create_client(SetBool, "impedance_controller/enable")
        assert cli.wait_for_service(timeout_sec=10.0)
        fut = cli.call_async(SetBool.Request(data=False))
        executor.spin_until_future_complete(fut, timeout_sec=10.0)
        assert fut.result() is not None and fut.result().success
        t_off = time.monotonic()
        spin_for(executor, 0.6, step=0.02)
        assert not [t for t in got["cmd"] if t > t_off + 0.2], "commands kept coming after disable"
        assert probe.call("sim_bridge/reset", timeout=10.0).success
    finally:
        probe.close()
