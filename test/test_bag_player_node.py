"""bag_player as its own process: replays into a probe and into demo_recorder, each test on its
own ROS_DOMAIN_ID (``ros_domain``).

Counts and order are asserted, not timing.
"""
from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState

from bag_ros_helpers import RELIABLE, Probe, bag_path_of, read_log, start_node, stop_process, wait_exit
from geo_dmp_ros.io.bag_reader import iter_messages, open_bag
from geo_dmp_ros.io.bag_writer import BagWriter, default_typestore

STORE = default_typestore()
T = STORE.types
T0 = 1_700_000_000 * 10**9
N_WRENCH, N_JOINT, N_POSE = 400, 400, 50  # 0.4 s at 1 kHz, poses at 125 Hz


def _make_bag(path: Path, n_wrench: int = N_WRENCH, n_joint: int = N_JOINT, n_pose: int = N_POSE) -> Path:
    H = T["std_msgs/msg/Header"]
    Time = T["builtin_interfaces/msg/Time"]
    V = T["geometry_msgs/msg/Vector3"]
    events = []
    for i in range(n_wrench):
        ns = T0 + i * 10**6
        m = T["geometry_msgs/msg/WrenchStamped"](H(Time(ns // 10**9, ns % 10**9), "tool"),
                                                 T["geometry_msgs/msg/Wrench"](V(0.0, 0.0, -float(i)), V(0.0, 0.0, 0.0)))
        events.append((ns + 10, "/ft_sensor/wrench", STORE.serialize_cdr(m, "geometry_msgs/msg/WrenchStamped")))
    for i in range(n_joint):
        ns = T0 + i * 10**6
        m = T["sensor_msgs/msg/JointState"](H(Time(ns // 10**9, ns % 10**9), ""), ["a"], np.array([float(i)]),
                                               np.zeros(0), np.zeros(0))
        events.append((ns + 20, "/joint_states", STORE.serialize_cdr(m, "sensor_msgs/msg/JointState")))
    for i in range(n_pose):
        ns = T0 + i * 8 * 10**6
        m = T["geometry_msgs/msg/PoseStamped"](
            H(Time(ns // 10**9, ns % 10**9), "world"),
            T["geometry_msgs/msg/Pose"](T["geometry_msgs/msg/Point"](float(i), 0.0, 0.0),
                                        T["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0)),
        )
        events.append((ns + 30, "/tool_pose", STORE.serialize_cdr(m, "geometry_msgs/msg/PoseStamped")))
    events.sort()
    types = {"/ft_sensor/wrench": "geometry_msgs/msg/WrenchStamped", "/joint_states": "sensor_msgs/msg/JointState",
             "/tool_pose": "geometry_msgs/msg/PoseStamped"}
    with BagWriter(path) as bag:
        ids = {t: bag.add_topic(t, ty) for t, ty in types.items()}
        for ns, topic, data in events:
            bag.write(ids[topic], data, ns)
    return path


def test_restamp_patches_only_the_header_stamp() -> None:
    from geo_dmp_ros.nodes.bag_player import restamped, starts_with_header

    ns = T0 + 123_456_789
    m = T["geometry_msgs/msg/PoseStamped"](
        T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](ns // 10**9, ns % 10**9), "world"),
        T["geometry_msgs/msg/Pose"](T["geometry_msgs/msg/Point"](1.0, 2.0, 3.0),
                                    T["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0)),
    )
    data = STORE.serialize_cdr(m, "geometry_msgs/msg/PoseStamped")
    out = STORE.deserialize_cdr(restamped(data, T0, 1_800_000_000 * 10**9, rate=2.0), "geometry_msgs/msg/PoseStamped")
    assert out.header.stamp.sec * 10**9 + out.header.stamp.nanosec == 1_800_000_000 * 10**9 + 123_456_789 // 2
    assert out.header.frame_id == "world" and out.pose.position.z == 3.0
    assert starts_with_header(STORE.generate_msgdef("geometry_msgs/msg/WrenchStamped", ros_version=2)[0])
    assert not starts_with_header(STORE.generate_msgdef("std_msgs/msg/String", ros_version=2)[0])


class Sink:
    """Probe subscriptions that keep what arrives, in order."""

    def __init__(self, probe: Probe) -> None:
        self.got: dict[str, list[float]] = {"/ft_sensor/wrench": [], "/joint_states": [], "/tool_pose": []}
        self.order: list[str] = []
        self.wrench_stamps: list[int] = []
        n = probe.node
        self.subs = [
            n.create_subscription(WrenchStamped, "/ft_sensor/wrench", self._on_wrench, RELIABLE),
            n.create_subscription(JointState, "/joint_states", lambda m: self._keep("/joint_states", m.position[0]), RELIABLE),
            n.create_subscription(PoseStamped, "/tool_pose", lambda m: self._keep("/tool_pose", m.pose.position.x), RELIABLE),
        ]

    def _on_wrench(self, m: WrenchStamped) -> None:
        self.wrench_stamps.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
        self._keep("/ft_sensor/wrench", -m.wrench.force.z)

    def _keep(self, topic: str, value: float) -> None:
        self.got[topic].append(value)
        self.order.append(topic)

    def counts(self) -> dict[str, int]:
        return {t: len(v) for t, v in self.got.items()}


def _wait_publishers(probe: Probe, sink: Sink, n: int, timeout: float = 20.0) -> None:
    assert probe.spin_until(lambda: all(s.get_publisher_count() >= n for s in sink.subs), timeout), "player not matched"


@pytest.mark.cell
def test_replays_counts_and_order(tmp_path: Path, ros_domain: int) -> None:
    bag = _make_bag(tmp_path / "rec")
    log = tmp_path / "player.log"
    proc = start_node("bag_player", ros_domain, {"bag": str(bag), "start_paused": True, "reliability": "reliable"},
                      log)
    probe = Probe(ros_domain)
    try:
        sink = Sink(probe)
        _wait_publishers(probe, sink, 1)
        probe.spin_until(lambda: False, 0.3)
        assert sink.counts() == {t: 0 for t in sink.got}  # paused: nothing before ~/play
        resp = probe.call("/bag_player/play")
        assert resp.success and f"{N_WRENCH + N_JOINT + N_POSE} messages" in resp.message
        want = {"/ft_sensor/wrench": N_WRENCH, "/joint_states": N_JOINT, "/tool_pose": N_POSE}
        assert probe.spin_until(lambda: sink.counts() == want, 15.0), (sink.counts(), read_log(log))
        assert sink.got["/ft_sensor/wrench"] == [float(i) for i in range(N_WRENCH)]
        assert sink.got["/joint_states"] == [float(i) for i in range(N_JOINT)]
        assert sink.got["/tool_pose"] == [float(i) for i in range(N_POSE)]
        # Playback again once finished: a second full pass.
        assert probe.spin_until(lambda: "played" in read_log(log), 10.0)
        assert probe.call("/bag_player/play").success
        twice = {t: 2 * n for t, n in want.items()}
        assert probe.spin_until(lambda: sink.counts() == twice, 15.0), sink.counts()
        assert proc.poll() is None
    finally:
        stop_process(proc)
        probe.close()
    assert proc.returncode == 0, read_log(log)


@pytest.mark.cell
def test_topic_filter_loop_and_refused_bag_change(tmp_path: Path, ros_domain: int) -> None:
    bag = _make_bag(tmp_path / "small", n_wrench=50, n_joint=50, n_pose=7)
    broken = tmp_path / "killed"
    broken.mkdir()
    (broken / "killed_0.mcap").write_bytes((bag / "small_0.mcap").read_bytes()[:600])
    log = tmp_path / "player.log"
    proc = start_node("bag_player", ros_domain, {"bag": str(bag), "topics": ["ft_sensor/wrench"], "loop": True,
                                                 "start_paused": True, "reliability": "reliable", "rate": 2.0,
                                                 "restamp": True}, log)
    probe = Probe(ros_domain)
    try:
        sink = Sink(probe)
        assert probe.spin_until(lambda: sink.subs[0].get_publisher_count() >= 1, 20.0)
        assert probe.node.get_publishers_info_by_topic("/joint_states") == []  # filtered out: no publisher
        # A bag that does not open is refused with its reason; the node keeps the old one.
        client = probe.node.create_client(SetParameters, "/bag_player/set_parameters")
        assert client.wait_for_service(timeout_sec=10)
        req = SetParameters.Request(parameters=[ParameterMsg(
            name="bag", value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(broken)))])
        fut = client.call_async(req)
        probe.executor.spin_until_future_complete(fut, timeout_sec=10)
        result = fut.result().results[0]
        assert not result.successful and "recover" in result.reason
        before_play = time.time_ns()
        assert probe.call("/bag_player/play").success
        assert probe.spin_until(lambda: len(sink.got["/ft_sensor/wrench"]) >= 150, 15.0), sink.counts()
        # restamp: header stamps are playback times (the bag's are from 2023), 1 ms / rate 2 apart.
        assert min(sink.wrench_stamps) >= before_play
        assert sink.wrench_stamps[1] - sink.wrench_stamps[0] == 500_000
        assert sink.got["/joint_states"] == [] and sink.got["/tool_pose"] == []
        w = sink.got["/ft_sensor/wrench"]
        assert w[:150] == [float(i % 50) for i in range(150)]  # three passes, each in order
        again = probe.call("/bag_player/play")
        assert not again.success and "already playing" in again.message
    finally:
        stop_process(proc, signal.SIGINT)
        probe.close()
    assert proc.returncode == 0, read_log(log)


@pytest.mark.cell
def test_replay_into_recorder_gives_same_bag(tmp_path: Path, ros_domain: int) -> None:
    src = _make_bag(tmp_path / "orig")
    plog, rlog = tmp_path / "player.log", tmp_path / "rec.log"
    rec = start_node("demo_recorder", ros_domain, {"output_dir": str(tmp_path / "out"), "reliability": "reliable"},
                     rlog)
    # wait_for_subscribers: play only once every topic's publisher has matched the recorder (a
    # fixed wait after the graph showed both lost every message once, under the suite's load).
    player = start_node("bag_player", ros_domain, {"bag": str(src), "start_paused": True, "reliability": "reliable",
                                                   "exit_when_done": True, "wait_for_subscribers": 1}, plog)
    probe = Probe(ros_domain)
    try:
        topics = ["/ft_sensor/wrench", "/joint_states", "/tool_pose"]
        assert probe.spin_until(
            lambda: all(
                any(e.node_name == "demo_recorder" for e in probe.node.get_subscriptions_info_by_topic(t))
                and probe.node.get_publishers_info_by_topic(t) for t in topics
            ), 20.0)
        out = bag_path_of(probe.call("/demo_recorder/start"))
        assert probe.call("/bag_player/play").success
        code = wait_exit(player, 20.0)  # exit_when_done: leaves after the last message
        assert code == 0, read_log(plog)
        stopped = probe.call("/demo_recorder/stop")
        assert bag_path_of(stopped) == out
    finally:
        stop_process(player, signal.SIGKILL)
        stop_process(rec)
        probe.close()
    a, b = open_bag(src), open_bag(out)
    assert {t: v.count for t, v in b.topics.items()} == {t: v.count for t, v in a.topics.items()}
    orig = [(r.topic, r.data) for r, _ in iter_messages(a)]
    again = [(r.topic, r.data) for r, _ in iter_messages(b)]
    per_topic = lambda seq, t: [d for tt, d in seq if tt == t]  # noqa: E731
    for t in a.topics:
        assert per_topic(again, t) == per_topic(orig, t)  # byte-identical messages, same order


@pytest.mark.cell
def test_unreadable_bag_is_one_clear_error(tmp_path: Path, ros_domain: int) -> None:
    killed = tmp_path / "killed"
    killed.mkdir()
    (killed / "killed_0.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(100))
    for name, bag, want in (("missing", tmp_path / "nope", "no such bag"), ("killed", killed, "geo-dmp bag recover")):
        log = tmp_path / f"{name}.log"
        proc = start_node("bag_player", ros_domain, {"bag": str(bag)}, log)
        try:
            code = wait_exit(proc, 20.0)
        finally:
            stop_process(proc, signal.SIGKILL)
        assert code == 2, read_log(log)
        assert want in read_log(log)


@pytest.mark.cell
def test_wait_for_subscribers_holds_playback_until_the_subscriber_is_matched(tmp_path: Path, ros_domain: int) -> None:
    """Not paused, and nobody listening yet: the player waits for the subscriptions, so a
    subscriber that appears 1.5 s later still gets every message from the first."""
    bag = _make_bag(tmp_path / "rec", n_wrench=100, n_joint=100, n_pose=13)
    log = tmp_path / "player.log"
    proc = start_node("bag_player", ros_domain, {"bag": str(bag), "reliability": "reliable", "wait_for_subscribers": 1,
                                                 "exit_when_done": True}, log)
    probe = Probe(ros_domain)
    try:
        probe.spin_until(lambda: False, 1.5)
        assert proc.poll() is None, read_log(log)  # still waiting, not played and gone
        sink = Sink(probe)
        want = {"/ft_sensor/wrench": 100, "/joint_states": 100, "/tool_pose": 13}
        assert probe.spin_until(lambda: sink.counts() == want, 20.0), (sink.counts(), read_log(log))
        assert sink.got["/ft_sensor/wrench"] == [float(i) for i in range(100)]
        assert wait_exit(proc, 10.0) == 0, read_log(log)
    finally:
        stop_process(proc)
        probe.close()
