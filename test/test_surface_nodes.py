"""surface_encoder and trajectory_generator as separate processes: encode bags, plan grinds,
refuse bad requests with reasons, keep the previous model when an encode fails (on the module's
``module_ros_domain``)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from nav_msgs.srv import GetPlan
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from bag_ros_helpers import Probe, read_log, start_node, stop_process
from geo_dmp_ros.core.parts import get_freeform_part
from geo_dmp_ros.core.craftsman import SURFACE_EXPERIMENT_STYLE, raster_demonstrations
from geo_dmp_ros.io.bag_demo import write_demo_bag
from geo_dmp_ros.nodes.reference_msgs import cloud_to_reference
from geo_dmp_ros.nodes.status import STATUS_QOS, parse_status

pytestmark = pytest.mark.cell

LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture(scope="module")
def cell(tmp_path_factory, module_ros_domain):
    tmp = tmp_path_factory.mktemp("surface_nodes")
    part = get_freeform_part("gentle")
    style = SURFACE_EXPERIMENT_STYLE.replace(pass_spacing=0.04, repeats=1, rate=250.0)
    demos = raster_demonstrations(part, np.random.default_rng(3), style)
    for i, d in enumerate(demos):
        write_demo_bag(tmp / "demos" / f"pass_{i}", d)
    procs = [
        start_node("surface_encoder", module_ros_domain,
                   {"demo_dir": str(tmp / "demos"), "model_path": str(tmp / "model.npz")}, tmp / "enc.log"),
        start_node("trajectory_generator", module_ros_domain, {"feed": 0.05}, tmp / "gen.log"),
    ]
    probe = Probe(module_ros_domain)
    status: list[str] = []
    refs: list[PointCloud2] = []
    probe.node.create_subscription(String, "/trajectory_generator/status", lambda m: status.append(parse_status(m.data).text), STATUS_QOS)
    probe.node.create_subscription(PointCloud2, "grind/reference", refs.append, LATCHED)
    try:
        yield {"tmp": tmp, "part": part, "probe": probe, "status": status, "refs": refs, "procs": procs}
    finally:
        probe.close()
        for p in procs:
            stop_process(p)
        assert all(p.poll() is not None for p in procs)


def plan(probe, start, goal, frame="world"):
    client = probe.node.create_client(GetPlan, "/trajectory_generator/plan_grind")
    assert client.wait_for_service(timeout_sec=20)
    req = GetPlan.Request()
    for pose, xyz in ((req.start, start), (req.goal, goal)):
        pose.header.frame_id = frame
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(v) for v in xyz)
    fut = client.call_async(req)
    probe.executor.spin_until_future_complete(fut, timeout_sec=20)
    assert fut.done()
    return fut.result().plan


def test_encode_then_plan_a_grind_across_the_passes(cell):
    probe, part = cell["probe"], cell["part"]
    res = probe.call("/surface_encoder/encode", timeout=120)
    assert res.success, res.message + read_log(cell["tmp"] / "enc.log")
    assert (cell["tmp"] / "model.npz").is_file()
    assert probe.spin_until(lambda: "ready: model received" in cell["status"], 20), cell["status"]
    start, goal = part.point(0.55, -0.08), part.point(0.65, 0.08)
    path = plan(probe, start, goal)
    assert len(path.poses) > 50
    pts = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in path.poses])
    assert np.abs(pts[:, 2] - part.height(pts[:, 0], pts[:, 1])).max() < 0.0015
    assert probe.spin_until(lambda: len(cell["refs"]) > 0, 10)
    ref = cloud_to_reference(cell["refs"][-1])
    assert len(ref) == len(path.poses)
    assert np.all(ref.fn > 5.0)
    assert ref.duration == pytest.approx(ref.path_length() / 0.05, rel=0.02)


@pytest.mark.parametrize(
    "start,goal,frame,reason",
    [
        ((0.9, 0.0, 0.2), (0.6, 0.0, 0.215), "world", "refused"),
        ((0.6, 0.0, 0.215), (0.6, 0.0, 0.215), "world", "refused"),
        ((math.nan, 0.0, 0.2), (0.6, 0.0, 0.215), "world", "NaN"),
        ((0.55, 0.0, 0.21), (0.65, 0.0, 0.21), "map", "frame"),
    ],
)
def test_bad_requests_are_refused_with_a_reason(cell, start, goal, frame, reason):
    probe = cell["probe"]
    assert probe.spin_until(lambda: "model received" in cell["status"] or any("model" in s for s in cell["status"]), 30)
    n = len(cell["status"])
    path = plan(probe, start, goal, frame)
    assert len(path.poses) == 0
    assert probe.spin_until(lambda: len(cell["status"]) > n, 5)
    assert cell["status"][-1].startswith("refused") and reason in cell["status"][-1], cell["status"][-1]


def test_failed_encode_keeps_the_previous_model(cell, tmp_path):
    probe, part = cell["probe"], cell["part"]
    assert probe.call("/surface_encoder/encode", timeout=120).success
    # Corrupt one bag: the next encode fails with a reason, planning still works.
    mcap = next((cell["tmp"] / "demos" / "pass_0").glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:200])
    res = probe.call("/surface_encoder/encode", timeout=120)
    assert not res.success and "pass_0" in res.message
    assert len(plan(probe, part.point(0.56, -0.05), part.point(0.64, 0.05)).poses) > 20
    assert all(p.poll() is None for p in cell["procs"])
