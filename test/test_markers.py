"""Views of a grind: the encoded surface mesh and its TRIANGLE_LIST marker, the tool markers, and
(separate processes) the latched surface marker and planned path read back from recorded bags
started after they were published, with the controller's tool markers, each test on its own
ROS_DOMAIN_ID (``ros_domain``)."""
from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as RosbagsReader
from visualization_msgs.msg import Marker

from geo_dmp_ros.core.parts import get_freeform_part
from geo_dmp_ros.core.surface_mesh import surface_mesh
from geo_dmp_ros.core.surface_model import encode
from geo_dmp_ros.core.craftsman import SURFACE_EXPERIMENT_STYLE, raster_demonstrations
from geo_dmp_ros.nodes.markers import FORCE_ARROW_MIN, FORCE_ARROW_SCALE, ToolMarkers, surface_marker, viridis

PART = get_freeform_part("gentle")


@pytest.fixture(scope="module")
def model():
    demos = raster_demonstrations(PART, np.random.default_rng(3),
                                  SURFACE_EXPERIMENT_STYLE.replace(pass_spacing=0.04, repeats=1, rate=250.0))
    return encode(demos)


@pytest.fixture(scope="module")
def mesh(model):
    return surface_mesh(model)


# -- the mesh (no ROS) ------------------------------------------------------------------------

def test_mesh_lies_on_the_support_and_the_surface(model, mesh) -> None:
    v, tri, f = mesh.vertices, mesh.triangles, mesh.force
    assert v.shape[1] == 3 and tri.shape[1] == 3 and f.shape == (len(v),) and mesh.normals.shape == v.shape
    # A 48-cell grid over a ~0.35 m support: about 1500 vertices, two triangles per inner vertex.
    assert 1000 < len(v) < 2304 and 1.6 * len(v) < len(tri) < 2.0 * len(v)
    assert tri.min() == 0 and tri.max() == len(v) - 1 and len(np.unique(tri)) == len(v)  # every vertex used
    uv, off = model.project(v)
    assert model.support.contains(uv).all()
    assert np.abs(off).max() < 1e-9  # on the encoded surface
    assert np.abs(v[:, 2] - PART.height(v[:, 0], v[:, 1])).max() < 0.002  # ... which is the part
    assert np.allclose(f, model.force(uv))
    lo, hi = mesh.force_range
    demo_f = model.force(model.support.uv)
    assert np.isfinite(f).all() and lo < hi
    assert demo_f.min() - 3.0 < lo < hi < demo_f.max() + 3.0  # the field, a little beyond the demo points
    # Counter-clockwise seen from the tool's side; no degenerate triangles.
    n = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
    assert (np.einsum("ij,ij->i", n, mesh.normals[tri].mean(axis=1)) > 0).all()
    assert np.linalg.norm(n, axis=1).min() > 0.25 * mesh.cell ** 2


def test_mesh_cell_and_refusals(model, mesh) -> None:
    fine = surface_mesh(model, cell=mesh.cell / 2)
    assert 3.0 * len(mesh.triangles) < len(fine.triangles) < 5.0 * len(mesh.triangles)
    with pytest.raises(ValueError, match="cell must be positive"):
        surface_mesh(model, cell=0.0)
    with pytest.raises(ValueError, match="no grid cell"):
        surface_mesh(model, cell=1.0)


# -- the markers --------------------------------------------------------------------------------

def _scales_positive(m: Marker) -> bool:
    return m.scale.x > 0 and m.scale.y > 0 and m.scale.z > 0


def test_surface_marker_is_a_coloured_triangle_list(mesh) -> None:
    m = surface_marker(mesh, "world", Time(sec=5, nanosec=7))
    assert m.type == Marker.TRIANGLE_LIST and m.action == Marker.ADD and m.header.frame_id == "world"
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (5, 7)
    assert len(m.points) == 3 * len(mesh.triangles) and len(m.points) % 3 == 0
    assert len(m.colors) == len(m.points)
    assert all(c.a > 0 for c in m.colors) and m.color.a > 0 and _scales_positive(m)
    assert m.pose.orientation.w == 1.0
    k = int(mesh.triangles[0, 1])
    assert (m.points[1].x, m.points[1].y, m.points[1].z) == tuple(mesh.vertices[k])
    rgb = np.array([[c.r, c.g, c.b] for c in m.colors])
    f = mesh.force[mesh.triangles.reshape(-1)]  # the force at each point
    assert np.allclose(rgb[np.argmin(f)], viridis([0.0], 0.0, 1.0)[0, :3])  # the field's minimum: viridis' start
    assert np.allclose(rgb[np.argmax(f)], viridis([1.0], 0.0, 1.0)[0, :3])  # ... its maximum: the end
    lo, hi = mesh.force_range
    assert m.text == f"force {lo:.1f}..{hi:.1f} N (viridis)"


def test_viridis() -> None:
    c = viridis([0.0, 5.0, 10.0, 20.0], 0.0, 10.0)
    assert c.shape == (4, 4) and np.all(c[:, 3] == 1.0)
    assert np.allclose(c[0, :3], (0.267, 0.005, 0.329)) and np.allclose(c[2, :3], (0.993, 0.906, 0.144))
    assert np.allclose(c[3], c[2])  # clipped
    assert np.allclose(viridis([3.0, 3.0], 3.0, 3.0), viridis([0.5], 0.0, 1.0))  # a flat field: the middle


def _rot_x(a: float) -> np.ndarray:
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def test_tool_markers_cylinder_and_force_arrow() -> None:
    tm = ToolMarkers("world", 0.14, 0.08)
    p, r = np.array([0.6, 0.0, 0.2]), _rot_x(np.pi)  # tool axis (z_tool) pointing down
    msg = tm.update(1_500_000_000, p, r, np.array([0.0, 0.0, 10.0]))
    tool, arrow = msg.markers
    for m in (tool, arrow):
        assert m.header.frame_id == "world" and (m.header.stamp.sec, m.header.stamp.nanosec) == (1, 500_000_000)
        assert _scales_positive(m) and m.color.a > 0
    assert (tool.ns, tool.type, tool.action) == ("tool", Marker.CYLINDER, Marker.ADD)
    c = tool.pose.position
    assert np.allclose([c.x, c.y, c.z], p + 0.07 * np.array([0.0, 0.0, 1.0]))  # behind the TCP, along -z_tool
    q = tool.pose.orientation
    assert np.allclose(np.abs([q.w, q.x, q.y, q.z]), [0.0, 1.0, 0.0, 0.0], atol=1e-9)
    assert (tool.scale.x, tool.scale.y, tool.scale.z) == (0.08, 0.08, 0.14)
    assert (arrow.ns, arrow.type, arrow.action) == ("force", Marker.ARROW, Marker.ADD)
    assert len(arrow.points) == 2
    a, b = ([pt.x, pt.y, pt.z] for pt in arrow.points)
    assert np.allclose(a, p) and np.allclose(np.subtract(b, a), [0.0, 0.0, 10.0 * FORCE_ARROW_SCALE])
    # Below the threshold (or unknown): the arrow is deleted, never drawn with zero length.
    for f in (np.zeros(3), np.array([0.0, 0.9 * FORCE_ARROW_MIN, 0.0]), None):
        arrow = tm.update(2_000_000_000, p, r, f).markers[1]
        assert arrow.action == Marker.DELETE and len(arrow.points) == 0
    arrow = tm.update(3_000_000_000, p, r, np.array([2.0, 0.0, 0.0])).markers[1]
    assert arrow.action == Marker.ADD and len(arrow.points) == 2 and 0 < arrow.scale.z <= 0.3 * 2.0 * FORCE_ARROW_SCALE
    with pytest.raises(ValueError):
        ToolMarkers("world", 0.0, 0.08)


def test_marker_rate_parameter() -> None:
    from geo_dmp_ros.nodes import impedance_controller as ic

    p = ic._BY_NAME["marker_rate"]
    assert p.default == 25.0 and (p.lo, p.hi) == (0.0, 1000.0) and not p.read_only
    assert ic._marker_every({"marker_rate": 25.0, "rate": 125.0}) == 5
    assert ic._marker_every({"marker_rate": 0.0, "rate": 125.0}) == 0
    assert ic._marker_every({"marker_rate": 125.0, "rate": 125.0}) == 1
    with pytest.raises(ValueError, match="above the control rate"):
        ic._marker_every({"marker_rate": 200.0, "rate": 125.0})
    yaml_text = (Path(__file__).resolve().parents[1] / "config/impedance_controller.yaml").read_text()
    assert re.search(r"^\s+marker_rate: 25\.0\s", yaml_text, re.M)


# -- separate processes: latched views in the bags ------------------------------------------------

#: The controller's driver, as its own process: joint_states and ft_sensor/wrench, freshly stamped,
#: at 200 Hz (argv: 7 joint positions, then the force in the sensor frame, N).
FEED = """
import sys, time
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from geo_dmp_ros.robot.model import FT_FRAME, JOINT_NAMES

vals = [float(x) for x in sys.argv[1:]]
rclpy.init()
node = rclpy.create_node("joint_feed")
js_pub = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
w_pub = node.create_publisher(WrenchStamped, "ft_sensor/wrench", qos_profile_sensor_data)
js = JointState(name=list(JOINT_NAMES), position=vals[:7], velocity=[0.0] * 7)
w = WrenchStamped()
w.header.frame_id = FT_FRAME
w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = vals[7:10]
t0, k = time.monotonic(), 0
try:
    while True:
        ns = time.time_ns()
        for msg in (js, w):
            msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 10**9, ns % 10**9
        js_pub.publish(js)
        w_pub.publish(w)
        k += 1
        time.sleep(max(0.0, t0 + k / 200.0 - time.monotonic()))
except KeyboardInterrupt:
    pass
"""


def _bag_messages(bag: Path) -> list[tuple[str, int, int, object]]:
    """(topic, log time, publish time, decoded message) of a bag, read with mcap + mcap_ros2."""
    with (bag / f"{bag.name}_0.mcap").open("rb") as fh:
        return [(ch.topic, m.log_time, m.publish_time, dec)
                for _, ch, m, dec in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]


@pytest.mark.cell
def test_latched_views_are_in_every_bag(model, tmp_path: Path, ros_domain: int) -> None:
    from nav_msgs.srv import GetPlan
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from bag_ros_helpers import Probe, bag_path_of, read_log, ros_env, start_node, stop_process
    from geo_dmp_ros.io.bag_writer import default_typestore
    from geo_dmp_ros.io.surface_model_file import save_surface_model
    from geo_dmp_ros.robot.kinematics import RobotModel
    from geo_dmp_ros.nodes.status import parse_status
    from geo_dmp_ros.robot.model import FT_FRAME

    save_surface_model(tmp_path / "model.npz", model)
    logs = {n: tmp_path / f"{n}.log" for n in ("enc", "gen", "ctl", "rec", "feed")}
    procs = [
        start_node("surface_encoder", ros_domain, {"model_path": str(tmp_path / "model.npz")}, logs["enc"]),
        start_node("trajectory_generator", ros_domain, {"feed": 0.05}, logs["gen"]),
        # Generous watchdogs and no real time: FEED (below) is the controller's driver.
        start_node("impedance_controller", ros_domain, {"thread_priority": 0, "setpoint_timeout": 0.5,
                                                        "sensor_timeout": 0.5, "sensor_recovery": 10.0}, logs["ctl"]),
    ]
    probe = Probe(ros_domain)
    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    status: list[str] = []
    probe.node.create_subscription(String, "/surface_encoder/status", lambda m: status.append(parse_status(m.data).text), latched)
    q = np.array([0.0, 0.6, 0.0, -1.3, 0.0, 1.2, 0.0])
    force_sensor = np.array([1.0, -2.0, -8.0])  # environment on tool: 8 N pressing, a little sideways
    feed = subprocess.Popen([sys.executable, "-c", FEED, *(repr(float(x)) for x in (*q, *force_sensor))],
                            env=ros_env(ros_domain), stdout=logs["feed"].open("w"), stderr=subprocess.STDOUT)
    rec = None
    all_logs = lambda: "\n".join(f"--- {n}\n{read_log(p)[-3000:]}" for n, p in logs.items())  # noqa: E731
    try:
        assert probe.spin_until(lambda: any(s.startswith("published:") for s in status), 30), all_logs()
        client = probe.node.create_client(GetPlan, "/trajectory_generator/plan_grind")
        assert client.wait_for_service(timeout_sec=20)
        req = GetPlan.Request()
        for pose, xyz in ((req.start, PART.point(0.55, -0.08)), (req.goal, PART.point(0.65, 0.08))):
            pose.header.frame_id = "world"
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(v) for v in xyz)
        # The generator may still be taking the model: plan until it answers a path (asking again
        # if an answer is lost, as a first answer can be while the client is being matched).
        plan = None
        for _ in range(40):
            fut = client.call_async(req)
            probe.executor.spin_until_future_complete(fut, timeout_sec=5)
            if not fut.done():
                client.remove_pending_request(fut)
                continue
            plan = fut.result().plan
            if plan.poses:
                break
            probe.spin_until(lambda: False, 0.25)
        assert plan is not None and len(plan.poses) > 50, all_logs()
        latched_at = time.time_ns()

        # The recorder starts after both views were latched.
        topics = ["surface/marker", "grind/reference_path", "grind/tool_markers"]
        rec = start_node("demo_recorder", ros_domain, {"output_dir": str(tmp_path / "bags"), "topics": topics},
                         logs["rec"])
        for t in topics:
            assert probe.spin_until(lambda t=t: f"/{t}: subscribed" in read_log(logs["rec"]), 30), all_logs()
        assert "/surface/marker: subscribed [visualization_msgs/msg/Marker, reliable, transient local]" in read_log(logs["rec"])

        def counts() -> dict[str, int]:
            res = probe.call("/demo_recorder/status")
            assert res.success, res.message
            return {t: int(n) for t, n in re.findall(r"(\S+) (\d+) \(\d+ publishers\)", res.message.split(": ", 1)[1])}

        bags = []
        for _ in range(2):  # the first bag from the history the recorder got, the second from what it kept
            bags.append(bag_path_of(probe.call("/demo_recorder/start")))
            assert probe.spin_until(lambda: (lambda c: c.get("/surface/marker") == 1 and c.get("/grind/reference_path") == 1
                                             and c.get("/grind/tool_markers", 0) >= 10)(counts()), 30), \
                (counts(), all_logs())
            assert bag_path_of(probe.call("/demo_recorder/stop")) == bags[-1]
            probe.spin_until(lambda: False, 0.3)  # between the bags: nothing recorded
    finally:
        stop_process(feed, signal.SIGINT)
        probe.close()
        for p in procs + ([rec] if rec is not None else []):
            stop_process(p)
    assert [p.returncode for p in procs] == [0, 0, 0], all_logs()

    robot = RobotModel("disc")
    (p_s, r_s), (p_t, r_t) = robot.placements(q, (FT_FRAME, robot.tcp_frame))
    force_world = r_s @ force_sensor
    store = default_typestore()
    for bag in bags:
        summary = [(m[0], m[1], m[2]) for m in _bag_messages(bag)]  # for the messages of failures
        with RosbagsReader(bag) as reader:  # an independent reader: rosbags
            assert {t: i.msgcount for t, i in reader.topics.items() if t != "/grind/tool_markers"} == \
                {"/surface/marker": 1, "/grind/reference_path": 1}, (summary, all_logs())
            start = reader.start_time
            by_topic = {c.topic: (ts, store.deserialize_cdr(raw, c.msgtype))
                        for c, ts, raw in reader.messages() if c.topic != "/grind/tool_markers"}
        ts_m, marker = by_topic["/surface/marker"]
        ts_p, path = by_topic["/grind/reference_path"]
        if bag == bags[0]:
            # The recorder's history (a 0.4 MB marker) may still be on its way when the first bag
            # starts: then it is recorded when it comes.
            assert start <= min(ts_m, ts_p) and max(ts_m, ts_p) - start < 5e9, (summary, all_logs())
        else:
            assert ts_m == ts_p == start, (summary, all_logs())  # kept from before: stamped with the bag's start
        assert marker.type == Marker.TRIANGLE_LIST and marker.header.frame_id == "world"
        assert len(marker.points) % 3 == 0 and len(marker.points) > 3000 and len(marker.colors) == len(marker.points)
        assert path.header.frame_id == "world" and len(path.poses) == len(plan.poses)
        assert all(p.header.frame_id == "world" for p in path.poses)

        msgs = _bag_messages(bag)  # and mcap + mcap_ros2
        views = [m for m in msgs if m[0] != "/grind/tool_markers"]
        assert sorted(m[1] for m in views) == sorted([ts_m, ts_p])
        assert all(m[2] < latched_at for m in views), (latched_at, summary)  # their publish time kept
        if bag != bags[0]:
            assert msgs[0][0] in ("/surface/marker", "/grind/reference_path") and msgs[0][1] == start, summary
        tool_msgs = [m[3] for m in msgs if m[0] == "/grind/tool_markers"]
        assert len(tool_msgs) >= 10 and all(m[1] >= start for m in msgs), summary
        for arr in tool_msgs:
            tool, arrow = arr.markers
            assert tool.type == Marker.CYLINDER and tool.header.frame_id == arrow.header.frame_id == "world"
            c = tool.pose.position
            assert np.allclose([c.x, c.y, c.z], p_t - 0.5 * np.linalg.norm(p_t - p_s) * r_t[:, 2], atol=1e-6)
            assert arrow.type == Marker.ARROW and arrow.action == Marker.ADD and len(arrow.points) == 2, \
                (arrow, all_logs())
            a, b = (np.array([pt.x, pt.y, pt.z]) for pt in arrow.points)
            assert np.allclose(a, p_t, atol=1e-6)
            assert np.allclose(b - a, FORCE_ARROW_SCALE * force_world, atol=1e-6)


@pytest.mark.cell
@pytest.mark.parametrize("reliability", ["auto", "best_effort"])
def test_recorder_repeats_a_latched_topic_at_each_bag_start(reliability: str, tmp_path: Path, ros_domain: int) -> None:
    """The last message of a topic whose publishers are all transient local opens every bag
    (stamped with its start), whether it came before the recorder subscribed (history) or
    during an earlier bag; once a volatile publisher joins, the topic is no longer repeated."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from bag_ros_helpers import RELIABLE, Probe, bag_path_of, read_log, start_node, stop_process

    log = tmp_path / "rec.log"
    probe = Probe(ros_domain)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = probe.node.create_publisher(String, "views/latched", latched)
    pub.publish(String(data="v1"))  # before the recorder exists
    proc = start_node("demo_recorder", ros_domain, {"output_dir": str(tmp_path / "bags"), "reliability": reliability,
                                                    "topics": ["views/latched:std_msgs/msg/String"]}, log)
    bags: list[tuple[Path, int, int]] = []

    def status_count() -> int:
        res = probe.call("/demo_recorder/status")
        assert res.success, res.message
        found = re.search(r"/views/latched (\d+)", res.message)
        return int(found.group(1)) if found else 0

    def bag(want: int, during=None) -> None:
        t0 = time.time_ns()
        path = bag_path_of(probe.call("/demo_recorder/start"))
        t1 = time.time_ns()
        if during is not None:
            during()
        assert probe.spin_until(lambda: status_count() == want, 20), (status_count(), read_log(log))
        assert bag_path_of(probe.call("/demo_recorder/stop")) == path
        bags.append((path, t0, t1))

    try:
        # auto: subscribed when the publisher is seen; best_effort: at start, then re-subscribed.
        assert probe.spin_until(lambda: "transient local" in read_log(log), 30), read_log(log)
        assert probe.spin_until(lambda: pub.get_subscription_count() == 1, 20)
        bag(2, lambda: pub.publish(String(data="v2")))  # v1 from the history at the start, then v2
        bag(1)  # v2, kept from the last bag
        bag(1)
        pub_volatile = probe.node.create_publisher(String, "views/latched", RELIABLE)
        assert probe.spin_until(lambda: "a volatile publisher appeared" in read_log(log), 20), read_log(log)
        assert probe.spin_until(lambda: pub_volatile.get_subscription_count() == 1, 20)
        bag(0)  # no longer latched: nothing repeated
    finally:
        probe.close()
        stop_process(proc)
    got = []
    for path, t0, t1 in bags:
        msgs = _bag_messages(path)
        got.append([m[3].data for m in msgs])
        if msgs:
            assert t0 <= msgs[0][1] <= t1  # the first one at the bag's start ...
            assert msgs[0][2] < t0  # ... published before it
    assert got == [["v1", "v2"], ["v2"], ["v2"], []]
    if reliability == "best_effort":
        assert "every publisher is transient local; subscribing transient local (reliable)" in read_log(log)
