"""demo_recorder as its own process: three ~1 kHz streams from a probe, start/stop, signals, SIGKILL.

Counts are compared exactly with what the probe published; bags are read back with rosbags and,
separately, with mcap + mcap_ros2. Each test on its own ROS_DOMAIN_ID (``ros_domain``).
"""
from __future__ import annotations

import re
import signal
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as RosbagsReader

from bag_ros_helpers import Probe, StreamPublisher, bag_path_of, read_log, start_node, stop_process, wait_exit
from geo_dmp_ros.io.bag_reader import IncompleteBagError, open_bag
from geo_dmp_ros.io.bag_recover import recover_bag
from geo_dmp_ros.io.bag_writer import default_typestore

pytestmark = pytest.mark.cell

TOPICS = ["/joint_states", "/ft_sensor/wrench", "/tool_pose"]


def recorder_status(probe: Probe) -> dict[str, tuple[int, int]]:
    """The recorder's ~/status as {topic: (messages in the open bag, publishers matched)}."""
    res = probe.call("/demo_recorder/status")
    assert res.success, res.message
    items = re.findall(r"(\S+) (\d+) \((\d+) publishers\)", res.message.split(": ", 1)[1])
    return {t: (int(n), int(p)) for t, n, p in items}


def wait_recorded(probe: Probe, want: dict[str, int], timeout: float = 20.0) -> dict[str, int]:
    """Ask the recorder's ~/status until the open bag holds ``want`` ({topic: count}) or the time
    is up; returns the last counts (what arrived is taken by that call, not waited for blindly)."""
    end = time.monotonic() + timeout
    while True:
        counts = {t: n for t, (n, _) in recorder_status(probe).items()}
        if counts == want or time.monotonic() > end:
            return counts
        probe.spin_until(lambda: False, 0.05)


def wait_matched_publishers(probe: Probe, topic: str, want: int, timeout: float = 20.0) -> bool:
    """Wait until the recorder's subscription to ``topic`` has matched ``want`` publishers on its
    own side (a publisher's matched count says only that the publisher has matched it)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if recorder_status(probe).get(topic, (0, 0))[1] == want:
            return True
        probe.spin_until(lambda: False, 0.05)
    return False


@pytest.fixture()
def cell(tmp_path: Path, ros_domain: int):
    """A recorder process and a probe on the test's own domain; both ended afterwards."""
    log = tmp_path / "recorder.log"
    proc = start_node("demo_recorder", ros_domain, {"output_dir": str(tmp_path / "bags"), "prefix": "demo"}, log)
    probe = Probe(ros_domain)
    streams = StreamPublisher(probe)
    try:
        streams.wait_matched()
        yield proc, probe, streams, log
    finally:
        streams.stop()
        stop_process(proc, signal.SIGKILL)
        probe.close()


def _counts_rosbags(bag: Path) -> dict[str, int]:
    with RosbagsReader(bag) as reader:
        return {t: i.msgcount for t, i in reader.topics.items()}


def _counts_mcap(bag: Path) -> tuple[dict[str, int], list[float]]:
    counts: dict[str, int] = {}
    forces: list[float] = []
    with (bag / f"{bag.name}_0.mcap").open("rb") as fh:
        for _, channel, _, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/ft_sensor/wrench":
                forces.append(msg.wrench.force.z)
    return counts, forces


def test_start_stop_records_one_bag_each_with_every_message(cell) -> None:
    proc, probe, streams, log = cell
    not_rec = probe.call("/demo_recorder/stop")
    assert not not_rec.success and "not recording" in not_rec.message

    first = bag_path_of(probe.call("/demo_recorder/start"))
    again = probe.call("/demo_recorder/start")
    assert not again.success and str(first) in again.message
    streams.publish(2500)  # 2.5 s of three 1 kHz streams
    want = {t: 2500 for t in TOPICS}
    assert wait_recorded(probe, want) == want
    stopped = probe.call("/demo_recorder/stop")
    assert bag_path_of(stopped) == first

    streams.publish(200)  # between demonstrations: dropped
    second = bag_path_of(probe.call("/demo_recorder/start"))
    assert second != first
    streams.publish(700)
    assert wait_recorded(probe, {t: 700 for t in TOPICS}) == {t: 700 for t in TOPICS}
    assert bag_path_of(probe.call("/demo_recorder/stop")) == second

    assert _counts_rosbags(first) == want, read_log(log)
    counts, forces = _counts_mcap(first)
    assert counts == want
    assert forces == [-float(i) for i in range(2500)]  # every message, in order
    info = open_bag(second)
    assert {t: v.count for t, v in info.topics.items()} == {t: 700 for t in TOPICS}
    assert {t: v.msgtype for t, v in info.topics.items()} == {
        "/joint_states": "sensor_msgs/msg/JointState",
        "/ft_sensor/wrench": "geometry_msgs/msg/WrenchStamped",
        "/tool_pose": "geometry_msgs/msg/PoseStamped",
    }
    _, forces2 = _counts_mcap(second)
    assert forces2 == [-float(i) for i in range(2700, 3400)]
    qos = info.topics["/tool_pose"].offered_qos
    assert "best_effort" in qos  # the probe's offered QoS was recorded
    assert proc.poll() is None  # still running


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_closes_bag_completely(cell, sig: int) -> None:
    proc, probe, streams, log = cell
    bag = bag_path_of(probe.call("/demo_recorder/start"))
    streams.publish(1200)
    assert wait_recorded(probe, {t: 1200 for t in TOPICS}) == {t: 1200 for t in TOPICS}
    proc.send_signal(sig)
    code = wait_exit(proc, 15.0)
    assert code == 0, read_log(log)
    assert (bag / "metadata.yaml").is_file()
    assert _counts_rosbags(bag) == {t: 1200 for t in TOPICS}
    counts, forces = _counts_mcap(bag)
    assert counts == {t: 1200 for t in TOPICS}
    assert "closed" in read_log(log)


def test_sigkill_loses_at_most_half_a_second(cell) -> None:
    proc, probe, streams, log = cell
    bag = bag_path_of(probe.call("/demo_recorder/start"))
    streams.start()
    # 2.5 s of streams at 1 kHz, by what was published (not by the clock: a loaded machine
    # publishes slower).
    end = time.monotonic() + 30.0
    while min(streams.published.values(), default=0) < 2500 and time.monotonic() < end:
        probe.spin_until(lambda: False, 0.05)
    proc.send_signal(signal.SIGKILL)
    kill_ns = time.time_ns()
    published = {"/" + t: n for t, n in streams.published.items()}
    proc.wait(5)
    streams.stop()

    with pytest.raises(IncompleteBagError, match="recover"):
        open_bag(bag)
    report = recover_bag(bag)
    assert not (bag / "metadata.yaml").exists()  # the original is left as it was
    with RosbagsReader(report.output) as reader:
        counts = {t: i.msgcount for t, i in reader.topics.items()}
        store = default_typestore()
        forces = [
            store.deserialize_cdr(raw, c.msgtype).wrench.force.z
            for c, _, raw in reader.messages()
            if c.topic == "/ft_sensor/wrench"
        ]
        last_ns = reader.end_time
    assert set(counts) == set(TOPICS)
    print(f"SIGKILL: lost {(kill_ns - last_ns) / 1e6:.0f} ms; published {published}, recovered {counts}")
    for topic in TOPICS:
        # At ~1 kHz, 0.5 s is 500 messages; what is missing must be at most that.
        assert published[topic] - counts[topic] <= 500, (topic, published[topic], counts[topic])
    assert kill_ns - last_ns <= 0.5e9
    assert forces == [-float(i) for i in range(len(forces))]  # a gap-free prefix


def test_bad_parameter_is_one_clear_error(tmp_path: Path, ros_domain: int) -> None:
    log = tmp_path / "rec.log"
    proc = start_node("demo_recorder", ros_domain, {"compression": "brotli", "output_dir": str(tmp_path)}, log)
    try:
        code = wait_exit(proc, 20.0)
    finally:
        stop_process(proc, signal.SIGKILL)
    assert code == 2
    assert "compression: 'brotli' is not one of zstd, lz4, none" in read_log(log)


def test_auto_qos_follows_the_publishers(tmp_path: Path, ros_domain: int) -> None:
    """auto: reliable while every publisher is reliable; best effort once a best-effort one joins."""
    from geometry_msgs.msg import PoseStamped

    from bag_ros_helpers import BEST_EFFORT, RELIABLE

    log = tmp_path / "rec.log"
    proc = start_node("demo_recorder", ros_domain, {"output_dir": str(tmp_path / "bags"), "topics": ["tool_pose"]},
                      log)
    probe = Probe(ros_domain)
    try:
        rel = probe.node.create_publisher(PoseStamped, "tool_pose", RELIABLE)
        assert probe.spin_until(lambda: rel.get_subscription_count() >= 1, 20.0), read_log(log)
        assert probe.spin_until(
            lambda: "/tool_pose: subscribed [geometry_msgs/msg/PoseStamped, reliable]" in read_log(log), 10.0), \
            read_log(log)
        bag = bag_path_of(probe.call("/demo_recorder/start"))
        msg = PoseStamped()
        for i in range(300):
            msg.pose.position.x = float(i)
            rel.publish(msg)
            time.sleep(0.001)
        be = probe.node.create_publisher(PoseStamped, "tool_pose", BEST_EFFORT)
        assert probe.spin_until(lambda: "best-effort publisher appeared" in read_log(log), 20.0), read_log(log)
        # The switch is done: the recorder's one subscription is the best-effort one (the reliable
        # one is gone) and both publishers have matched it.
        from rclpy.qos import ReliabilityPolicy

        def switched() -> bool:
            subs = probe.node.get_subscriptions_info_by_topic("/tool_pose")
            return (len(subs) == 1 and subs[0].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                    and be.get_subscription_count() == 1 and rel.get_subscription_count() == 1)

        assert probe.spin_until(switched, 20.0), read_log(log)
        # Best effort: a sample from a publisher the recorder's side has not matched yet is lost.
        assert wait_matched_publishers(probe, "/tool_pose", 2), (recorder_status(probe), read_log(log))
        for i in range(300, 600):
            msg.pose.position.x = float(i)
            (rel if i % 2 else be).publish(msg)
            time.sleep(0.001)
        assert wait_recorded(probe, {"/tool_pose": 600}) == {"/tool_pose": 600}
        assert bag_path_of(probe.call("/demo_recorder/stop")) == bag
    finally:
        stop_process(proc)
        probe.close()
    with (bag / f"{bag.name}_0.mcap").open("rb") as fh:
        xs = [m.pose.position.x for _, _, _, m in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert xs == [float(i) for i in range(600)]
