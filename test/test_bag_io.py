"""Bag writer, reader and recovery: written here, read back by independent readers.

rosbags.rosbag2.Reader and, separately, mcap.reader + mcap_ros2.decoder must see exactly what
was written; killed or damaged files give one clear error and ``recover_bag`` gets back what
was flushed.
"""
from __future__ import annotations

import shutil
import time
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as RosbagsReader

from geo_dmp_ros.io.bag_reader import (
    CorruptBagError,
    IncompleteBagError,
    MissingTopicError,
    iter_messages,
    iter_raw,
    open_bag,
)
from geo_dmp_ros.io.bag_recover import recover_bag
from geo_dmp_ros.io.bag_writer import BagWriter, default_typestore

STORE = default_typestore()
T = STORE.types
T0 = 1_700_000_000 * 10**9
N = {"/joint_states": 50, "/ft_sensor/wrench": 40, "/tool_pose": 30}


def _header(ns: int, frame: str):
    return T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](ns // 10**9, ns % 10**9), frame)


def _joint(i: int) -> bytes:
    import numpy as np

    msg = T["sensor_msgs/msg/JointState"](
        _header(T0 + i * 10**6, ""),
        [f"j{k}" for k in range(7)],
        np.arange(7, dtype=float) + i,
        np.zeros(7),
        np.zeros(7),
    )
    return STORE.serialize_cdr(msg, "sensor_msgs/msg/JointState")


def _wrench(i: int) -> bytes:
    V = T["geometry_msgs/msg/Vector3"]
    msg = T["geometry_msgs/msg/WrenchStamped"](
        _header(T0 + i * 10**6, "tool"), T["geometry_msgs/msg/Wrench"](V(0.0, 0.0, -float(i)), V(0.0, 0.0, 0.0))
    )
    return STORE.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped")


def _pose(i: int) -> bytes:
    msg = T["geometry_msgs/msg/PoseStamped"](
        _header(T0 + i * 10**6, "world"),
        T["geometry_msgs/msg/Pose"](
            T["geometry_msgs/msg/Point"](0.001 * i, 0.0, 0.5), T["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0)
        ),
    )
    return STORE.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped")


MAKERS = {"/joint_states": _joint, "/ft_sensor/wrench": _wrench, "/tool_pose": _pose}
TYPES = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/ft_sensor/wrench": "geometry_msgs/msg/WrenchStamped",
    "/tool_pose": "geometry_msgs/msg/PoseStamped",
}


def _write_bag(path: Path, **kw) -> Path:
    with BagWriter(path, **kw) as bag:
        ids = {t: bag.add_topic(t.lstrip("/"), TYPES[t]) for t in TYPES}
        for i in range(max(N.values())):
            for t, n in N.items():
                if i < n:
                    bag.write(ids[t], MAKERS[t](i), T0 + i * 10**6 + 1000, T0 + i * 10**6, sequence=i)
    return path


@pytest.fixture()
def bag(tmp_path: Path) -> Path:
    return _write_bag(tmp_path / "demo_0001")


def test_layout_is_rosbag2_v9_mcap(bag: Path) -> None:
    assert sorted(p.name for p in bag.iterdir()) == ["demo_0001_0.mcap", "metadata.yaml"]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["demo_0001_0.mcap"]
    assert meta["message_count"] == sum(N.values())
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert {k: v["message_count"] for k, v in topics.items()} == N
    assert {k: v["topic_metadata"]["type"] for k, v in topics.items()} == TYPES
    assert all(v["topic_metadata"]["type_description_hash"].startswith("RIHS01_") for v in topics.values())
    assert meta["starting_time"]["nanoseconds_since_epoch"] == T0 + 1000
    assert meta["duration"]["nanoseconds"] == (max(N.values()) - 1) * 10**6
    assert meta["files"][0]["message_count"] == sum(N.values())


def test_rosbags_reader_reads_everything(bag: Path) -> None:
    with RosbagsReader(bag) as reader:
        assert {k: (v.msgtype, v.msgcount) for k, v in reader.topics.items()} == {
            t: (TYPES[t], N[t]) for t in N
        }
        seen: dict[str, list] = {t: [] for t in N}
        for conn, stamp, raw in reader.messages():
            seen[conn.topic].append((stamp, STORE.deserialize_cdr(raw, conn.msgtype)))
    assert [m.wrench.force.z for _, m in seen["/ft_sensor/wrench"]] == [-float(i) for i in range(N["/ft_sensor/wrench"])]
    assert [m.pose.position.x for _, m in seen["/tool_pose"]] == pytest.approx([0.001 * i for i in range(30)])
    assert [s for s, _ in seen["/joint_states"]] == [T0 + i * 10**6 + 1000 for i in range(50)]
    assert list(seen["/joint_states"][3][1].position) == [3.0 + k for k in range(7)]


def test_mcap_ros2_decoder_reads_everything(bag: Path) -> None:
    with (bag / "demo_0001_0.mcap").open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == "ros2"
        assert {s.name: s.encoding for s in summary.schemas.values()} == {v: "ros2msg" for v in TYPES.values()}
        assert all(c.message_encoding == "cdr" for c in summary.channels.values())
        assert all("offered_qos_profiles" in c.metadata for c in summary.channels.values())
        counts: dict[str, int] = {}
        forces, seqs = [], []
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/ft_sensor/wrench":
                forces.append(decoded.wrench.force.z)
                seqs.append(message.sequence)
                assert message.publish_time == message.log_time - 1000
                assert decoded.header.frame_id == "tool"
        assert counts == N
        assert forces == [-float(i) for i in range(40)]
        assert seqs == list(range(40))
        names = [m.name for m in reader.iter_metadata()]
        assert names == ["rosbag2"]


def test_own_reader_info_and_messages(bag: Path) -> None:
    info = open_bag(bag)
    assert info.has_metadata
    assert {k: v.count for k, v in info.topics.items()} == N
    assert info.message_count == sum(N.values())
    assert info.duration == pytest.approx(0.049)
    got = [(raw.topic, msg) for raw, msg in iter_messages(info, ["tool_pose"])]
    assert len(got) == 30 and all(t == "/tool_pose" for t, _ in got)
    assert got[-1][1].pose.position.x == pytest.approx(0.029)
    times = [r.log_time_ns for r in iter_raw(info)]
    assert times == sorted(times) and len(times) == sum(N.values())
    # A lone .mcap file reads the same.
    lone = open_bag(bag / "demo_0001_0.mcap")
    assert not lone.has_metadata and {k: v.count for k, v in lone.topics.items()} == N


def test_missing_topic_is_named(bag: Path) -> None:
    with pytest.raises(MissingTopicError, match="no topic /camera/image.*topics: /ft_sensor/wrench"):
        list(iter_raw(bag, ["camera/image"]))


def test_writer_refuses_bad_use(tmp_path: Path, bag: Path) -> None:
    with pytest.raises(FileExistsError):
        BagWriter(bag)
    w = BagWriter(tmp_path / "x")
    with pytest.raises(ValueError, match="pkg/msg/Type"):
        w.add_topic("a", "PoseStamped")
    with pytest.raises(ValueError, match="unknown to the typestore"):
        w.add_topic("a", "my_msgs/msg/Thing")
    cid = w.add_topic("a", "std_msgs/msg/String")
    with pytest.raises(ValueError, match="registered twice"):
        w.add_topic("/a", "std_msgs/msg/String")
    with pytest.raises(ValueError, match="unknown channel"):
        w.write(cid + 7, b"\x00\x01\x00\x00", 1)
    w.write(cid, STORE.serialize_cdr(T["std_msgs/msg/String"]("hi"), "std_msgs/msg/String"), 5)
    assert w.close().counts == {"/a": 1}
    with pytest.raises(ValueError, match="closed"):
        w.write(cid, b"", 6)
    with pytest.raises(ValueError, match="chunk_period"):
        BagWriter(tmp_path / "y", chunk_period=0)


def test_chunks_reach_disk_before_close(tmp_path: Path) -> None:
    """What a SIGKILL would leave: the file as it is on disk while the writer is still open."""
    w = BagWriter(tmp_path / "live", chunk_period=0.05)
    cid = w.add_topic("ft_sensor/wrench", "geometry_msgs/msg/WrenchStamped")
    for i in range(200):
        w.write(cid, _wrench(i), T0 + i * 10**6)
    time.sleep(0.06)
    assert w.flush_if_due()  # the timer's job: the open chunk is old enough
    assert not w.flush_if_due()  # nothing pending any more
    snapshot = tmp_path / "snap"
    shutil.copytree(tmp_path / "live", snapshot)  # as a kill would leave it: no metadata.yaml
    for i in range(200, 210):
        w.write(cid, _wrench(i), T0 + i * 10**6)  # still in the open chunk
    w.close()
    with pytest.raises(IncompleteBagError, match="recover"):
        open_bag(snapshot)
    report = recover_bag(snapshot)
    assert report.counts == {"/ft_sensor/wrench": 200}
    assert report.output == tmp_path / "snap_recovered"
    with RosbagsReader(report.output) as reader:
        forces = [STORE.deserialize_cdr(raw, c.msgtype).wrench.force.z for c, _, raw in reader.messages()]
    assert forces == [-float(i) for i in range(200)]
    assert (snapshot / "live_0.mcap").exists() and not (snapshot / "metadata.yaml").exists()  # original kept


def test_truncated_bag_is_reported_and_recoverable(tmp_path: Path) -> None:
    full = _write_bag(tmp_path / "full", chunk_size=2000, compression="none")  # several chunks
    cut = tmp_path / "cut"
    cut.mkdir()
    data = (full / "full_0.mcap").read_bytes()
    (cut / "cut_0.mcap").write_bytes(data[: len(data) // 2])
    shutil.copy(full / "metadata.yaml", cut / "metadata.yaml")
    with pytest.raises(CorruptBagError, match="lists full_0.mcap, which is missing"):
        open_bag(cut)
    (cut / "metadata.yaml").unlink()
    with pytest.raises(IncompleteBagError, match="not closed"):
        open_bag(cut / "cut_0.mcap")
    report = recover_bag(cut / "cut_0.mcap", out=tmp_path / "fixed")
    assert 0 < report.message_count < sum(N.values())
    assert "cut record" in report.note
    info = open_bag(tmp_path / "fixed")
    assert info.message_count == report.message_count
    # Every recovered message is one that was written, in order, with nothing invented.
    want = {t: [MAKERS[t](i) for i in range(n)] for t, n in N.items()}
    for topic, ti in info.topics.items():
        got = [r.data for r in iter_raw(info, [topic])]
        assert got == want[topic][: ti.count]


def test_corrupt_data_raises_one_clear_error(tmp_path: Path, bag: Path) -> None:
    mcap = bag / "demo_0001_0.mcap"
    with mcap.open("rb") as fh:
        chunk = make_reader(fh).get_summary().chunk_indexes[0]
    data = bytearray(mcap.read_bytes())
    mid = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[mid : mid + 64] = bytes(64)  # zero a stretch inside the first chunk's payload
    mcap.write_bytes(bytes(data))
    with pytest.raises(CorruptBagError, match="damaged"):
        list(iter_raw(bag))


def test_metadata_inconsistent_with_data(tmp_path: Path, bag: Path) -> None:
    meta_path = bag / "metadata.yaml"
    doc = yaml.safe_load(meta_path.read_text())
    doc["rosbag2_bagfile_information"]["message_count"] += 5
    meta_path.write_text(yaml.safe_dump(doc))
    with pytest.raises(CorruptBagError, match="says 125 messages"):
        open_bag(bag)
    meta_path.write_text("rosbag2_bagfile_information: [unclosed")
    with pytest.raises(CorruptBagError, match="not valid rosbag2 metadata"):
        open_bag(bag)


def test_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        open_bag(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="not a bag folder"):
        open_bag(tmp_path / "empty")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"hello world, not mcap at all" * 10)
    with pytest.raises(CorruptBagError, match="bad magic"):
        open_bag(junk)
    with pytest.raises(ValueError, match="bad magic"):
        recover_bag(junk)


def test_recover_refuses_complete_bag(bag: Path) -> None:
    with pytest.raises(ValueError, match="complete.*nothing to recover"):
        recover_bag(bag)


def test_io_and_bag_cli_stay_ros_free() -> None:
    """The bag modules and `geo-dmp bag` must work without rclpy (DESIGN.md layers)."""
    import subprocess
    import sys

    code = (
        "import sys; import geo_dmp_ros.io.bag_writer, geo_dmp_ros.io.bag_reader, geo_dmp_ros.io.bag_recover, "
        "geo_dmp_ros.io.bag_demo, geo_dmp_ros.cli.bag_cmds; print('rclpy' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
