"""``grind_sequencer``: one service call grinds from A to B, as ``ros2 service call`` would make
it (a raw nav_msgs/srv/GetPlan request from this process), in a lockstep cell brought up by
scripts/cell_up.sh with the encoder, the generator and the stepper, each its own process
(on the test's ``ros_domain``). One cell, in order: a refusal off the support, a grind run to
its end (progress, the lift-off), a second request while one runs (refused: busy), a cancel
during the pass (the stepper stopped, the tool lifted, the controller not faulted), nothing to
cancel afterwards, and Ctrl-C on ``geo-dmp grind`` cancelling its grind."""
from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bag_ros_helpers import Probe, start_grinding_nodes
from geo_dmp_ros.core.parts import get_freeform_part
from geo_dmp_ros.nodes.controller_status import CONTROLLER_STATUS_QOS
from geo_dmp_ros.nodes.grind_motion import plan_request
from geo_dmp_ros.nodes.grind_sequencer import HISTORY
from geo_dmp_ros.nodes.status import parse_status

pytestmark = pytest.mark.cell

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags" / "curved_raster"
SEQ = "/grind_sequencer"


def _env(domain: int) -> dict[str, str]:
    return dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}", ROS_DOMAIN_ID=str(domain))


def _sh(domain: int, *args, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout, env=_env(domain))


class SequencerProbe(Probe):
    """The sequencer's status and outcomes, the controller's status, the tool pose; GetPlan calls."""

    def __init__(self, domain: int) -> None:
        super().__init__(domain, "sequencer_probe")
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import qos_profile_sensor_data
        from std_msgs.msg import Float64, String

        n = self.node
        self.status: list[str] = []
        self.outcomes: list[dict] = []
        self.controller: list[dict] = []
        self.progress: list[float] = []
        self.z: list[float] = []
        n.create_subscription(String, f"{SEQ}/status", lambda m: self.status.append(parse_status(m.data).text), HISTORY)
        n.create_subscription(String, f"{SEQ}/outcome", lambda m: self.outcomes.append(json.loads(m.data)), HISTORY)
        n.create_subscription(Float64, f"{SEQ}/progress", lambda m: self.progress.append(m.data), 10)
        n.create_subscription(String, "/impedance_controller/status",
                              lambda m: self.controller.append(json.loads(m.data)), CONTROLLER_STATUS_QOS)
        n.create_subscription(PoseStamped, "tool_pose", lambda m: self.z.append(m.pose.position.z),
                              qos_profile_sensor_data)

    def request(self, service: str, start, goal, timeout: float = 60.0):
        from nav_msgs.srv import GetPlan

        client = self.node.create_client(GetPlan, f"{SEQ}/{service}")
        try:
            assert client.wait_for_service(timeout_sec=timeout), f"{SEQ}/{service} did not appear"
            future = client.call_async(plan_request(start, goal, "world"))
            self.executor.spin_until_future_complete(future, timeout_sec=timeout)
            assert future.done(), f"{SEQ}/{service} did not answer"
            return future.result()
        finally:
            self.node.destroy_client(client)

    def outcome_of(self, answer, final: bool = True, timeout: float = 240.0) -> dict:
        """The (final) outcome of the request ``answer`` answered."""
        stamp = answer.plan.header.stamp.sec * 1_000_000_000 + answer.plan.header.stamp.nanosec

        def mine() -> list[dict]:
            return [o for o in self.outcomes if o["plan_stamp_ns"] == stamp and (o["final"] or not final)]

        assert self.spin_until(lambda: bool(mine()), timeout), f"no outcome; status {self.status[-5:]}"
        return mine()[-1]


@pytest.mark.skipif(not BAGS.is_dir(), reason="bags/curved_raster not shipped")
def test_grind_service_runs_refuses_and_cancels(tmp_path, ros_domain):
    run = tmp_path / "cell"
    sh = functools.partial(_sh, ros_domain)
    up = sh(ROOT / "scripts/cell_up.sh", run, "--part", "curved", "--tool", "disc", "--domain", ros_domain,
            "--lockstep")
    probe = None
    try:
        assert up.returncode == 0, up.stderr
        start_grinding_nodes(run, sh, BAGS)
        probe = SequencerProbe(ros_domain)
        part = get_freeform_part("curved")

        # Off the support: refused at once, with the generator's reason.
        answer = probe.request("grind", (0.2, 0.5, 0.1), (0.25, 0.5, 0.1))
        assert not answer.plan.poses
        out = probe.outcome_of(answer)
        assert out["state"] == "refused" and "generator refused" in out["message"], out

        # A short grind to its end: accepted with its plan, progress up to 1, lifted off.
        a, b = part.point(0.65, -0.02), part.point(0.65, 0.02)
        answer = probe.request("grind", a, b)
        assert len(answer.plan.poses) > 20 and answer.plan.header.frame_id == "world"
        out = probe.outcome_of(answer)
        assert out["state"] == "done", out
        assert out["passes"][0]["completed"] and out["lift_message"] == "", out
        assert probe.spin_until(lambda: bool(probe.progress) and max(probe.progress) > 0.999, 5.0), probe.progress[-5:]
        probe.spin_until(lambda: False, 0.3)
        assert probe.z[-1] > min(a[2], b[2]) + 0.02, (probe.z[-1], a, b)  # lifted off the part

        # Another grind while one runs: refused, busy. Then cancel it during the pass.
        a, b = part.point(0.62, -0.03), part.point(0.62, 0.03)
        answer = probe.request("grind", a, b)
        assert answer.plan.poses
        second = probe.request("grind", a, b)
        assert not second.plan.poses
        busy = probe.outcome_of(second)
        assert busy["state"] == "refused" and "busy" in busy["message"], busy
        n = len(probe.status)
        assert probe.spin_until(lambda: any(s.startswith("grinding") for s in probe.status[n:]), 120.0), probe.status
        probe.spin_until(lambda: False, 1.0)
        cancel = probe.call(f"{SEQ}/cancel")
        assert cancel.success, cancel.message
        t0 = time.monotonic()
        out = probe.outcome_of(answer, timeout=60.0)
        assert out["state"] == "cancelled", out
        assert out["passes"][0]["message"].startswith("cancelled: /dmp_stepper/stop: stopped at progress"), out
        assert out["lift_message"] == "", out
        assert time.monotonic() - t0 < 30.0
        probe.spin_until(lambda: False, 0.3)
        assert probe.z[-1] > min(a[2], b[2]) + 0.02, (probe.z[-1], a, b)
        assert probe.controller and probe.controller[-1]["state"] not in ("fault", "sensor_fault"), probe.controller[-1]
        again = probe.call(f"{SEQ}/cancel")
        assert not again.success and "nothing to cancel" in again.message
        assert probe.spin_until(lambda: probe.status[-1].startswith("idle"), 5.0), probe.status[-3:]

        # Ctrl-C on the thin client cancels its grind.
        n_out, n = len(probe.outcomes), len(probe.status)
        client = subprocess.Popen([str(ROOT / ".venv/bin/geo-dmp"), "grind", "--start", *map(str, a),
                                   "--goal", *map(str, b)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True, env=_env(ros_domain))
        try:
            assert probe.spin_until(lambda: any(s.startswith("grinding") for s in probe.status[n:]), 120.0), \
                probe.status[n:]
            client.send_signal(signal.SIGINT)
            said, _ = client.communicate(timeout=60)
        finally:
            if client.poll() is None:
                client.kill()
        assert client.returncode != 0 and "interrupted: cancelling grind" in said, said
        assert probe.spin_until(lambda: any(o["final"] for o in probe.outcomes[n_out:]), 60.0)
        assert [o for o in probe.outcomes[n_out:] if o["final"]][-1]["state"] == "cancelled", probe.outcomes[n_out:]
    finally:
        if probe is not None:
            probe.close()
        down = sh(ROOT / "scripts/cell_down.sh", run, timeout=60)
        assert down.returncode == 0, down.stderr
