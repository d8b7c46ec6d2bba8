"""The fast bag reading: ``read_topics`` (MCAP chunks walked by io/mcap_chunks.py) against the
mcap library's own reader, ``read_columns`` (io/cdr_columns.py) against rosbags' decoded
messages, on the shipped bags and on bags written here in the layouts MCAP allows (zstd, lz4,
none; big and tiny chunks; no message indexes; no chunks; messages outside chunks) with awkward
messages (frame ids of many lengths on one topic, big-endian, padded); damaged data raise
CorruptBagError naming the file. The converted readers (demonstrations, execution streams,
removal samples) give what the message-by-message code gave.
"""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import SeekingReader
from mcap.writer import CompressionType, IndexType, Writer

from geo_dmp_ros.core.demonstration import Demonstration, stamps_usable
from geo_dmp_ros.experiments.cell_report import TOPICS, read_streams
from geo_dmp_ros.experiments.removal import GROUND_TRUTH_TOPICS, SETPOINT_TOPICS, _pose_and_force
from geo_dmp_ros.io.bag_demo import read_demo_bag
from geo_dmp_ros.io.bag_reader import (CorruptBagError, MissingTopicError, header_stamp_ns, open_bag, read_columns,
                                       read_topics)
from geo_dmp_ros.io.bag_writer import BagWriter, build_metadata, default_typestore

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(p for p in (ROOT / "bags").glob("*/*") if (p / "metadata.yaml").is_file())
STORE = default_typestore()
T = STORE.types
POSE, WRENCH, CLOCK, JOINTS = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/WrenchStamped",
                               "rosgraph_msgs/msg/Clock", "sensor_msgs/msg/JointState")
T0 = 1_700_000_000 * 10**9
#: Frame ids of every length from 0 to 9 and some (two of them multi-byte UTF-8): several
#: message lengths, and equal lengths with different frames (CDR pads the pose to 8 bytes).
FRAMES = ["", "w", "ab", "abc", "tool", "world", "tool_0", "base_li", "tool_tcp", "\u00e9t\u00e9", "\u6d4b", "x" * 19]


def _time(ns: int):
    return T["builtin_interfaces/msg/Time"](ns // 10**9, ns % 10**9)


def _header(ns: int, frame: str):
    return T["std_msgs/msg/Header"](_time(ns), frame)


def _pose(i: int, frame: str, stamp: int | None = None):
    r = np.random.default_rng(i)
    return T[POSE](_header(T0 + i * 10**6 if stamp is None else stamp, frame), T["geometry_msgs/msg/Pose"](
        T["geometry_msgs/msg/Point"](*r.normal(size=3)), T["geometry_msgs/msg/Quaternion"](*r.normal(size=4))))


def _wrench(i: int, frame: str, stamp: int | None = None):
    r = np.random.default_rng(1000 + i)
    V = T["geometry_msgs/msg/Vector3"]
    return T[WRENCH](_header(T0 + i * 10**6 + 7 if stamp is None else stamp, frame),
                     T["geometry_msgs/msg/Wrench"](V(*r.normal(size=3)), V(*r.normal(size=3))))


def _joints(i: int, names: list[str], velocity: bool, stamp: int | None = None):
    r = np.random.default_rng(2000 + i)
    return T[JOINTS](_header(T0 + i * 10**6 if stamp is None else stamp, FRAMES[i % len(FRAMES)]), names,
                     r.normal(size=len(names)),
                     r.normal(size=len(names)) if velocity else np.zeros(0), np.zeros(0))


def _awkward_messages(n: int = 120) -> list[tuple[str, str, int, bytes]]:
    """(topic, type, log time, data): every type, awkward layouts, log times out of file order
    with ties (within a topic and across topics)."""
    out = []
    for i in range(n):
        log = T0 + (i // 3) * 10**6 - (5 * 10**6 if i % 10 == 9 else 0)  # ties, and late arrivals
        frame = FRAMES[i % len(FRAMES)]
        pose = STORE.serialize_cdr(_pose(i, frame), POSE, little_endian=i % 7 != 3)  # some big-endian
        if i % 11 == 5:
            pose = bytes(pose) + b"\x00\x00\x00"  # padding rosbags accepts (up to 3 bytes)
        out.append(("/tool_pose", POSE, log, bytes(pose)))
        out.append(("/ft_sensor/wrench", WRENCH, log, bytes(STORE.serialize_cdr(_wrench(i, frame[::-1]), WRENCH))))
        names = [["a", "bb"], ["joint_1", "j2"], ["shoulder", "elbow_joint"]][i % 3]
        joints = _joints(i, names, velocity=i % 2 == 0)
        out.append(("/joint_states", JOINTS, log, bytes(STORE.serialize_cdr(joints, JOINTS, little_endian=i % 13 != 4))))
        out.append(("/clock", CLOCK, log + 1, bytes(STORE.serialize_cdr(T[CLOCK](_time(i * 8 * 10**6)), CLOCK))))
    return out


def _write_bag(path: Path, messages: list[tuple[str, str, int, bytes]], **kw) -> Path:
    with BagWriter(path, **kw) as bag:
        ids: dict[str, int] = {}
        for k, (topic, msgtype, log, data) in enumerate(messages):
            if topic not in ids:
                ids[topic] = bag.add_topic(topic, msgtype)
            bag.write(ids[topic], data, log, log - 500, sequence=k)
    return path


def _write_lone_mcap(path: Path, messages: list[tuple[str, str, int, bytes]], channels_per_topic: int = 1,
                     **kw) -> Path:
    """A lone .mcap written by the mcap library with the given options (``Writer``'s)."""
    with path.open("wb") as fh:
        w = Writer(fh, **kw)
        w.start(profile="ros2", library="test")
        schemas: dict[str, int] = {}
        chans: dict[str, list[int]] = {}
        for k, (topic, msgtype, log, data) in enumerate(messages):
            if msgtype not in schemas:
                schemas[msgtype] = w.register_schema(msgtype, "ros2msg",
                                                     STORE.generate_msgdef(msgtype, ros_version=2)[0].encode())
            if topic not in chans:
                chans[topic] = [w.register_channel(topic, "cdr", schemas[msgtype]) for _ in range(channels_per_topic)]
            w.add_message(chans[topic][k % channels_per_topic], log, data, log - 500, k)
        w.finish()
    return path


def _library(path: Path) -> dict[str, list[tuple[int, int, int, bytes]]]:
    """Every topic's messages as the mcap library reads them, in log-time order."""
    info = open_bag(path)
    out: dict[str, list[tuple[int, int, int, bytes]]] = {t: [] for t in info.topics}
    for f in info.files:
        with f.open("rb") as fh:
            for _, channel, m in SeekingReader(fh, validate_crcs=True).iter_messages(log_time_order=True):
                out[channel.topic].append((m.log_time, m.publish_time, m.sequence, bytes(m.data)))
    return out


def _ours(path: Path) -> dict[str, list[tuple[int, int, int, bytes]]]:
    info = open_bag(path)
    got = read_topics(info, sorted(info.topics))
    for topic, msgs in got.items():
        assert all(r.topic == topic and r.msgtype == info.topics[topic].msgtype for r, _ in msgs)
    return {t: [(r.log_time_ns, r.publish_time_ns, r.sequence, r.data) for r, _ in msgs] for t, msgs in got.items()}


def _reference(msgtype: str, name: str, msgs: list) -> np.ndarray:
    """A column as the message-by-message code computed it from rosbags' messages."""
    if name == "stamp":
        return np.array([header_stamp_ns(m) for m in msgs], dtype=np.int64)
    if name == "clock":
        return np.array([m.clock.sec * 10**9 + m.clock.nanosec for m in msgs], dtype=np.int64)
    if name == "frame_id":
        return np.array([m.header.frame_id for m in msgs], dtype=object)
    if msgtype == JOINTS:
        return np.array([m.position for m in msgs], dtype=float).reshape(len(msgs), -1)
    if name in ("force", "torque"):
        return np.array([[getattr(m.wrench, name).x, getattr(m.wrench, name).y, getattr(m.wrench, name).z]
                         for m in msgs]).reshape(-1, 3)
    v = [getattr(m.pose, name) for m in msgs]
    if name == "orientation":
        return np.array([[o.w, o.x, o.y, o.z] for o in v]).reshape(-1, 4)
    return np.array([[p.x, p.y, p.z] for p in v]).reshape(-1, 3)


def _assert_columns_match(path: Path) -> None:
    """read_columns of every topic of a supported type equals rosbags' decoding, bit for bit."""
    info = open_bag(path)
    lib = _library(path)
    wanted = [t for t, ti in info.topics.items() if ti.msgtype in (POSE, WRENCH, CLOCK, JOINTS)]
    cols = read_columns(info, {t: None for t in wanted})
    assert wanted and set(cols) == set(wanted)
    for topic in wanted:
        c, msgtype = cols[topic], info.topics[topic].msgtype
        msgs = [STORE.deserialize_cdr(data, msgtype) for *_, data in lib[topic]]
        assert c.topic == topic and c.msgtype == msgtype and len(c) == len(msgs)
        np.testing.assert_array_equal(c.log_time_ns, [m[0] for m in lib[topic]])
        for name, values in c.fields.items():
            want = _reference(msgtype, name, msgs)
            assert values.shape == want.shape and values.dtype == want.dtype, (topic, name)
            assert np.array_equal(values, want), (topic, name)


@pytest.mark.skipif(not SHIPPED, reason="no shipped bags")
@pytest.mark.parametrize("bag", SHIPPED, ids=lambda p: p.relative_to(ROOT / "bags").as_posix())
def test_shipped_bags_read_as_the_mcap_library_reads_them(bag: Path) -> None:
    assert _ours(bag) == _library(bag)
    _assert_columns_match(bag)


@pytest.mark.parametrize("compression,chunk_size", [("zstd", 1 << 20), ("zstd", 700), ("lz4", 900), ("none", 500)])
def test_awkward_messages_in_every_compression(tmp_path: Path, compression: str, chunk_size: int) -> None:
    bag = _write_bag(tmp_path / "b", _awkward_messages(), compression=compression, chunk_size=chunk_size)
    with (bag / "b_0.mcap").open("rb") as fh:
        n_chunks = len(SeekingReader(fh).get_summary().chunk_indexes)
    assert n_chunks >= (1 if chunk_size > 1000 else 20)
    ours, lib = _ours(bag), _library(bag)
    assert ours == lib
    logs = [m[0] for m in ours["/tool_pose"]]
    assert logs == sorted(logs) and len(set(logs)) < len(logs)  # ties were there to keep in order
    _assert_columns_match(bag)
    # A subset of the fields, a topic named without its slash.
    sub = read_columns(bag, {"tool_pose": ("position",), "joint_states": ("stamp",)})
    assert set(sub["tool_pose"].fields) == {"position"} and set(sub["joint_states"].fields) == {"stamp"}
    with pytest.raises(KeyError, match="column 'stamp' was not read"):
        sub["tool_pose"]["stamp"]


@pytest.mark.parametrize("layout", ["unchunked", "no message indexes", "two channels on a topic"])
def test_mcap_layouts_the_bag_writer_does_not_make(tmp_path: Path, layout: str) -> None:
    kw = {"unchunked": {"use_chunking": False},
          "no message indexes": {"index_types": IndexType.CHUNK, "chunk_size": 800, "compression": CompressionType.LZ4},
          "two channels on a topic": {"channels_per_topic": 2, "chunk_size": 600}}[layout]
    path = _write_lone_mcap(tmp_path / "lone.mcap", _awkward_messages(60), **kw)
    with path.open("rb") as fh:
        summary = SeekingReader(fh).get_summary()
    if layout == "unchunked":
        assert not summary.chunk_indexes
    elif layout == "no message indexes":
        assert summary.chunk_indexes and not any(ci.message_index_offsets for ci in summary.chunk_indexes)
    else:
        assert len(summary.channels) == 8
    assert _ours(path) == _library(path)
    _assert_columns_match(path)


def test_a_bag_of_two_storage_files_reads_file_after_file(tmp_path: Path) -> None:
    msgs = _awkward_messages(80)
    bag = _write_bag(tmp_path / "two", msgs[:150], chunk_size=900)
    (_write_bag(tmp_path / "second", msgs[150:], compression="lz4") / "second_0.mcap").rename(bag / "two_1.mcap")
    counts = {t: sum(1 for m in msgs if m[0] == t) for t in dict.fromkeys(m[0] for m in msgs)}
    types = {m[0]: m[1] for m in msgs}
    logs = [m[2] for m in msgs]
    meta = build_metadata(["two_0.mcap", "two_1.mcap"],
                          [(t, types[t], "cdr", [], STORE.hash_rihs01(types[t]), n) for t, n in counts.items()],
                          min(logs), max(logs) - min(logs))
    (bag / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": meta}, sort_keys=False))
    assert len(open_bag(bag).files) == 2
    assert _ours(bag) == _library(bag)
    _assert_columns_match(bag)


# --- A hand-made MCAP file: messages outside chunks and inside, as the spec allows --------------


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _string(s: str) -> bytes:
    return struct.pack("<I", len(s)) + s.encode()


def _message(channel: int, seq: int, log: int, data: bytes) -> bytes:
    return _record(0x05, struct.pack("<HIQQ", channel, seq, log, log) + data)


def _handmade_mcap(path: Path, loose: list[tuple[int, bytes]], chunked: list[tuple[int, bytes]],
                   counted: int | None = None) -> Path:
    """Loose messages, then one uncompressed chunk, then loose again (the first half of
    ``loose`` before the chunk): channel 1, /tool_pose PoseStamped. ``counted`` overrides the
    message count of the statistics."""
    msgdef = STORE.generate_msgdef(POSE, ros_version=2)[0].encode()
    schema = _record(0x03, struct.pack("<H", 1) + _string(POSE) + _string("ros2msg") + struct.pack("<I", len(msgdef))
                     + msgdef)
    channel = _record(0x04, struct.pack("<HH", 1, 1) + _string("/tool_pose") + _string("cdr") + struct.pack("<I", 0))
    half = len(loose) // 2
    out = bytearray(b"\x89MCAP0\r\n" + _record(0x01, _string("ros2") + _string("test")) + schema + channel)
    out += b"".join(_message(1, k, log, data) for k, (log, data) in enumerate(loose[:half]))
    records = b"".join(_message(1, 100 + k, log, data) for k, (log, data) in enumerate(chunked))
    logs = [log for log, _ in chunked]
    chunk_start = len(out)
    out += _record(0x06, struct.pack("<QQQI", min(logs), max(logs), len(records), zlib.crc32(records)) + _string("")
                   + struct.pack("<Q", len(records)) + records)
    chunk_len = len(out) - chunk_start
    out += b"".join(_message(1, 200 + k, log, data) for k, (log, data) in enumerate(loose[half:]))
    out += _record(0x0F, struct.pack("<I", 0))
    summary_start = len(out)
    every = [log for log, _ in loose + chunked]
    n = len(every) if counted is None else counted
    out += schema + channel + _record(0x0B, struct.pack("<QHIIIIQQI", n, 1, 1, 0, 0, 1, min(every), max(every), 10)
                                      + struct.pack("<HQ", 1, n))
    out += _record(0x08, struct.pack("<QQQQ", min(logs), max(logs), chunk_start, chunk_len)
                   + struct.pack("<IQ", 0, 0)  # no message indexes
                   + _string("") + struct.pack("<QQ", len(records), len(records)))
    out += _record(0x02, struct.pack("<QQI", summary_start, 0, 0)) + b"\x89MCAP0\r\n"
    path.write_bytes(bytes(out))
    return path


def test_messages_outside_chunks_are_read_too(tmp_path: Path) -> None:
    data = [bytes(STORE.serialize_cdr(_pose(i, FRAMES[i % len(FRAMES)]), POSE)) for i in range(30)]
    loose = [(T0 + 3 * i, data[i]) for i in range(10)]
    chunked = [(T0 + 3 * i - 1, data[i]) for i in range(10, 30)]  # interleaved in time with the loose ones
    path = _handmade_mcap(tmp_path / "mixed.mcap", loose, chunked)
    got = read_topics(path, ["tool_pose"])["tool_pose"]
    assert len(got) == 30
    logs = [r.log_time_ns for r, _ in got]
    assert logs == sorted(logs)
    assert sorted(r.data for r, _ in got) == sorted(data)
    cols = read_columns(path, {"tool_pose": ("stamp", "frame_id")})["tool_pose"]
    np.testing.assert_array_equal(cols.log_time_ns, logs)
    np.testing.assert_array_equal(cols["stamp"], [header_stamp_ns(m) for _, m in got])
    assert list(cols["frame_id"]) == [m.header.frame_id for _, m in got]
    # Statistics that count more messages than the file holds: damaged.
    wrong = _handmade_mcap(tmp_path / "wrong.mcap", loose, chunked, counted=31)
    with pytest.raises(CorruptBagError, match="wrong.mcap: damaged data.*counts 31 messages on /tool_pose.*hold 30"):
        read_topics(wrong, ["tool_pose"])


# --- Damaged data ----------------------------------------------------------------------------


def _first_chunk(path: Path):
    with path.open("rb") as fh:
        return min(SeekingReader(fh).get_summary().chunk_indexes, key=lambda ci: ci.chunk_start_offset)


def _damage(path: Path, at: int, new: bytes) -> None:
    data = bytearray(path.read_bytes())
    data[at:at + len(new)] = new
    path.write_bytes(bytes(data))


def _last_record(path: Path, start: int, end: int) -> int:
    """Where the last record of the uncompressed records ``start:end`` of a file begins."""
    data = path.read_bytes()
    while True:
        _, length = struct.unpack_from("<BQ", data, start)
        if start + 9 + length >= end:
            return start
        start += 9 + length


def _assert_damaged(path: Path, match: str) -> None:
    topics = ["tool_pose", "ft_sensor/wrench", "joint_states", "clock"]
    for read in (lambda: read_topics(path, topics), lambda: read_columns(path, dict.fromkeys(topics))):
        with pytest.raises(CorruptBagError, match=match):
            read()


def test_damaged_chunks_raise_corrupt_bag_error(tmp_path: Path) -> None:
    messages = _awkward_messages(60)
    # CRC mismatch: one byte of the last record of an uncompressed chunk changed.
    bag = _write_bag(tmp_path / "crc", messages, compression="none", chunk_size=2000)
    ci = _first_chunk(bag / "crc_0.mcap")
    _damage(bag / "crc_0.mcap", ci.chunk_start_offset + ci.chunk_length - 3, b"\xa5")
    _assert_damaged(bag, r"crc_0.mcap: damaged data \(chunk at byte \d+: CRC mismatch\)")
    # Bad compression: a stretch of a zstd chunk zeroed.
    bag = _write_bag(tmp_path / "zstd", messages, compression="zstd", chunk_size=2000)
    ci = _first_chunk(bag / "zstd_0.mcap")
    _damage(bag / "zstd_0.mcap", ci.chunk_start_offset + ci.chunk_length // 2, bytes(32))
    _assert_damaged(bag, "zstd_0.mcap: damaged data")
    # Truncated records (the chunk's CRC set to 0, unchecked, so that the reading meets them): the
    # last message of a chunk, and the first record of a chunk without message indexes.
    bag = _write_bag(tmp_path / "trunc", messages, compression="none", chunk_size=2000)
    ci = _first_chunk(bag / "trunc_0.mcap")
    last = _last_record(bag / "trunc_0.mcap", ci.chunk_start_offset + 9 + 40, ci.chunk_start_offset + ci.chunk_length)
    _damage(bag / "trunc_0.mcap", ci.chunk_start_offset + 9 + 24, bytes(4))
    _damage(bag / "trunc_0.mcap", last + 1, struct.pack("<Q", 10**6))
    _assert_damaged(bag, "trunc_0.mcap: damaged data.*truncated")
    lone = _write_lone_mcap(tmp_path / "lone.mcap", messages, index_types=IndexType.CHUNK,
                            compression=CompressionType.NONE, chunk_size=2000)
    ci = _first_chunk(lone)
    _damage(lone, ci.chunk_start_offset + 9 + 24, bytes(4))
    _damage(lone, ci.chunk_start_offset + 9 + 40 + 1, struct.pack("<Q", 10**6))
    _assert_damaged(lone, "lone.mcap: damaged data.*truncated")


def test_bad_message_indexes_are_not_trusted(tmp_path: Path) -> None:
    """The mcap library does not read message index records: a file whose indexes are wrong
    reads the same (the chunk is walked instead)."""
    bag = _write_bag(tmp_path / "b", _awkward_messages(60), compression="none", chunk_size=2000)
    mcap = bag / "b_0.mcap"
    with mcap.open("rb") as fh:
        summary = SeekingReader(fh).get_summary()
    pose = next(cid for cid, ch in summary.channels.items() if ch.topic == "/tool_pose")
    ci = min(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    _damage(mcap, ci.message_index_offsets[pose] + 1 + 8 + 2 + 4 + 8, struct.pack("<Q", 3))  # first entry's offset
    assert _ours(bag) == _library(bag)
    _assert_columns_match(bag)


def test_damaged_messages_raise_as_rosbags_does(tmp_path: Path) -> None:
    good = [bytes(STORE.serialize_cdr(_pose(i, "world"), POSE)) for i in range(6)]
    no_nul = bytearray(good[0])
    no_nul[4 + 12 + 5] = ord("!")  # frame_id "world" loses its NUL terminator
    for k, bad in enumerate([good[1] + b"\x00" * 4, good[2][:-1], bytes(no_nul), good[3].replace(b"world", b"w\xffrld")]):
        msgs = [("/tool_pose", POSE, T0 + i, d) for i, d in enumerate(good + [bad])]
        bag = _write_bag(tmp_path / f"bad{k}", msgs)
        with pytest.raises(CorruptBagError, match=f"bad{k}: message on /tool_pose at {T0 + 6} ns does not deserialize"):
            read_topics(bag, ["tool_pose"])
        with pytest.raises(CorruptBagError, match=f"bad{k}: message on /tool_pose at {T0 + 6} ns does not deserialize"):
            read_columns(bag, {"tool_pose": ("position",)})


def test_read_columns_refuses_what_it_cannot_decode(tmp_path: Path) -> None:
    msgs = [("/tool_pose", POSE, T0 + i, bytes(STORE.serialize_cdr(_pose(i, "w"), POSE))) for i in range(3)]
    msgs += [("/note", "std_msgs/msg/String", T0, bytes(STORE.serialize_cdr(T["std_msgs/msg/String"]("hi"),
                                                                           "std_msgs/msg/String")))]
    msgs += [("/joints", JOINTS, T0 + i, bytes(STORE.serialize_cdr(_joints(i, ["a", "b", "c"][:2 + i % 2], True), JOINTS)))
             for i in range(4)]
    bag = _write_bag(tmp_path / "b", msgs)
    with pytest.raises(MissingTopicError, match="no topic /nope"):
        read_columns(bag, {"nope": None})
    with pytest.raises(ValueError, match="topic /note: no columnar decoder for std_msgs/msg/String"):
        read_columns(bag, {"note": None})
    with pytest.raises(ValueError, match="PoseStamped has no column force"):
        read_columns(bag, {"tool_pose": ("force",)})
    with pytest.raises(ValueError, match=r"topic /joints: .*joint count varies \(\[2, 3\]\)"):
        read_columns(bag, {"joints": ("position",)})
    assert len(read_columns(bag, {"joints": ("stamp",)})["joints"]) == 4  # the stamps stack


# --- The converted readers give what the message-by-message code gave ------------------------


def _old_read_demo_bag(path: Path, pose_topic: str = "tool_pose", wrench_topic: str = "ft_sensor/wrench") -> Demonstration:
    """read_demo_bag as it was, on rosbags' messages (time source auto)."""
    data = read_topics(path, [pose_topic, wrench_topic])
    pose_raw, pose = zip(*data[pose_topic])
    wr_raw, wr = zip(*data[wrench_topic])
    header = stamps_usable([header_stamp_ns(m) for m in pose]) and stamps_usable([header_stamp_ns(m) for m in wr])

    def times(raws, msgs):
        if header:
            return np.array([header_stamp_ns(m) for m in msgs], dtype=np.int64)
        return np.array([r.log_time_ns for r in raws], dtype=np.int64)

    p = [[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in pose]
    q = [[m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z] for m in pose]
    return Demonstration.from_streams(times(pose_raw, pose), p, q, times(wr_raw, wr), [-m.wrench.force.z for m in wr])


def _assert_same_demo(a: Demonstration, b: Demonstration) -> None:
    for name in ("t", "p", "q", "fn"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@pytest.mark.skipif(not SHIPPED, reason="no shipped bags")
@pytest.mark.parametrize("bag", SHIPPED[:2], ids=lambda p: p.relative_to(ROOT / "bags").as_posix())
def test_read_demo_bag_as_before(bag: Path) -> None:
    _assert_same_demo(read_demo_bag(bag), _old_read_demo_bag(bag))


def _execution_messages(lockstep: bool) -> list[tuple[str, str, int, bytes]]:
    """An execution bag's topics, stamped with simulated time from 5 s (lockstep) or wall time
    with one wrench stamp unset (so removal falls back to receive times)."""
    epoch = 5 * 10**9 if lockstep else T0
    out = []
    for i in range(400):
        log = T0 + 2 * 10**9 + i * 10**6 + (i * 7919) % 300_000  # received later, jittered, out of order
        stamp = epoch + i * 10**6
        wrench = bytes(STORE.serialize_cdr(_wrench(i, FRAMES[i % len(FRAMES)], 0 if i == 13 and not lockstep else stamp),
                                           WRENCH))
        out += [("ft_sensor/wrench", WRENCH, log, wrench), ("grind/desired_wrench", WRENCH, log, wrench)]
        if i % 8 == 0:
            pose = bytes(STORE.serialize_cdr(_pose(i, FRAMES[i % len(FRAMES)], stamp), POSE))
            out += [("sim/tool_pose", POSE, log + 3, pose), ("grind/desired_pose", POSE, log + 3, pose)]
            joints = _joints(i, ["a", "b"], True, stamp)
            out.append(("joint_commands", JOINTS, log, bytes(STORE.serialize_cdr(joints, JOINTS))))
            out.append(("clock", CLOCK, log, bytes(STORE.serialize_cdr(T[CLOCK](_time(stamp)), CLOCK))))
    return out


def _old_read_streams(bag: Path) -> dict[str, object]:
    """read_streams as it was, on rosbags' messages."""
    data = read_topics(bag, ["sim/tool_pose", "ft_sensor/wrench", "grind/desired_pose", "grind/desired_wrench",
                             "joint_commands", "clock"])
    t0 = min(raw.log_time_ns for msgs in data.values() for raw, _ in msgs[:1])
    lockstep = data["ft_sensor/wrench"][0][1].header.stamp.sec < 1e8
    log_t0 = t0
    if lockstep:
        t0 = min(header_stamp_ns(m) for name in TOPICS for _, m in data[name][:1])

    def when(raw, m):
        if lockstep:
            stamp = m.clock if hasattr(m, "clock") else m.header.stamp
            return (stamp.sec * 1_000_000_000 + stamp.nanosec - t0) * 1e-9
        return (raw.log_time_ns - t0) * 1e-9

    def t(name):
        return np.array([when(r, m) for r, m in data[name]])

    def p(name):
        return np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for _, m in data[name]])

    def q(name):
        return np.array([[m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z]
                         for _, m in data[name]])

    return {"t_pose": t("sim/tool_pose"), "p": p("sim/tool_pose"), "q": q("sim/tool_pose"),
            "t_wrench": t("ft_sensor/wrench"), "fn": np.array([-1.0 * m.wrench.force.z for _, m in data["ft_sensor/wrench"]]),
            "t_des": t("grind/desired_pose"), "p_des": p("grind/desired_pose"), "q_des": q("grind/desired_pose"),
            "t_des_stamp": np.array([(header_stamp_ns(m) - t0) * 1e-9 for _, m in data["grind/desired_pose"]]),
            "t_des_wrench": t("grind/desired_wrench"),
            "fn_des": np.array([1.0 * m.wrench.force.z for _, m in data["grind/desired_wrench"]]),
            "t_cmd": t("joint_commands"), "t_clock": t("clock"),
            "sim_clock": np.array([m.clock.sec + 1e-9 * m.clock.nanosec for _, m in data["clock"]]),
            "t_clock_log": np.array([(r.log_time_ns - log_t0) * 1e-9 for r, _ in data["clock"]]), "lockstep": lockstep}


def _old_pose_and_force(bag: Path, topics: tuple[str, str], sign: float) -> tuple[np.ndarray, ...]:
    """removal's bag reading as it was, on rosbags' messages."""
    data = read_topics(bag, topics)
    poses, wrenches = data[topics[0]], data[topics[1]]
    st_p = np.array([header_stamp_ns(m) for _, m in poses], dtype=np.int64)
    st_w = np.array([header_stamp_ns(m) for _, m in wrenches], dtype=np.int64)
    if stamps_usable(st_p) and stamps_usable(st_w):
        tp, tw = st_p, st_w
    else:
        tp = np.array([r.log_time_ns for r, _ in poses], dtype=np.int64)
        tw = np.array([r.log_time_ns for r, _ in wrenches], dtype=np.int64)
    p = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for _, m in poses], float)
    q = np.array([[m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z]
                  for _, m in poses], float)
    return tp, p, q, tw, sign * np.array([m.wrench.force.z for _, m in wrenches], float)


@pytest.mark.parametrize("lockstep", [False, True])
def test_execution_streams_and_removal_samples_as_before(tmp_path: Path, lockstep: bool) -> None:
    bag = _write_bag(tmp_path / "grind", _execution_messages(lockstep), chunk_size=4000)
    s, old = read_streams(bag), _old_read_streams(bag)
    assert s.lockstep is old["lockstep"] is lockstep
    for name, want in old.items():
        if name != "lockstep":
            got = getattr(s, name)
            assert got.dtype == want.dtype and np.array_equal(got, want), name
    info = open_bag(bag)
    for topics, sign in ((GROUND_TRUTH_TOPICS, -1.0), (SETPOINT_TOPICS, 1.0)):
        for got, want in zip(_pose_and_force(info, topics, sign, "test"), _old_pose_and_force(bag, topics, sign)):
            assert got.dtype == want.dtype and np.array_equal(got, want)
