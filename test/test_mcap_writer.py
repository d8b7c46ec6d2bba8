"""The lean MCAP writer (io/mcap_writer.py), read back by independent readers.

The mcap package's readers (seeking: summary and chunk indexes; non-seeking: the summary
ignored; the stream reader on a file cut after a flushed chunk, as bag_recover does) and
rosbags' rosbag2 reader (through BagWriter) must see exactly what was written, in every
compression; the summary's statistics, chunk indexes, message indexes, summary offsets and CRC
are checked against values worked out here from the written messages. ``write_many`` with a bad
item keeps what came before it.
"""
from __future__ import annotations

import io
import random
import shutil
import struct
import zlib
from array import array
from pathlib import Path

import pytest
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer
from rosbags.rosbag2 import Reader as RosbagsReader

from geo_dmp_ros.io.bag_reader import iter_raw, open_bag
from geo_dmp_ros.io.bag_recover import recover_bag
from geo_dmp_ros.io.bag_writer import BagWriter
from geo_dmp_ros.io.mcap_writer import MAGIC, McapWriter

T0 = 1_700_000_000 * 10**9
COMPRESSIONS = ["zstd", "lz4", "none"]
TOPICS = {"/joint_states": "sensor_msgs/msg/JointState", "/ft_sensor/wrench": "geometry_msgs/msg/WrenchStamped",
          "/tool_pose": "geometry_msgs/msg/PoseStamped", "/clock": "rosgraph_msgs/msg/Clock",
          "/tool_pose_ref": "geometry_msgs/msg/PoseStamped"}


def _messages(n: int, channels: list[int], seed: int = 0) -> list[tuple[int, bytes, int, int, int]]:
    """(channel, data, log_time, publish_time, sequence): 100-300 bytes each, log times jittered by
    up to 3 ms around a 1 ms grid (so chunks overlap in time and are not in order inside)."""
    rng = random.Random(seed)
    out = []
    for i in range(n):
        cid = channels[i % len(channels)]
        data = bytes(rng.getrandbits(8) for _ in range(rng.randrange(100, 301)))
        log = T0 + i * 10**6 + rng.randrange(-3 * 10**6, 3 * 10**6)
        out.append((cid, data, log, log - rng.randrange(1, 10**5), i // len(channels)))
    return out


def _mcap_file(compression: str, messages_per_channel: int = 60, chunk_size: int = 4000,
               ) -> tuple[bytes, list[tuple[int, bytes, int, int, int]], dict[int, str]]:
    """An MCAP file written by McapWriter: two schemas, three channels, several chunks, metadata."""
    out = io.BytesIO()
    w = McapWriter(out, chunk_size=chunk_size, compression=compression, profile="ros2", library="test lib")
    s1 = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
    s2 = w.register_schema("std_msgs/msg/Int32", "ros2msg", b"int32 data")
    topics = {w.register_channel("/a", "cdr", s1, {"offered_qos_profiles": "", "topic_type_hash": "RIHS01_aa"}): "/a",
              w.register_channel("/b", "cdr", s2): "/b",
              w.register_channel("/c", "cdr", s1, {"k": "v\u00e9"}): "/c"}
    msgs = _messages(3 * messages_per_channel, list(topics))
    w.add_messages(msgs[:50])
    for m in msgs[50:60]:
        w.add_message(m[0], m[2], m[1], m[3], m[4])
    w.add_messages(iter(msgs[60:]))  # any iterable
    w.add_metadata("first", {"x": "1"})
    w.add_metadata("rosbag2", {"serialized_metadata": "version: 9\n"})
    w.finish()
    return out.getvalue(), msgs, topics


def _message_tuple(topic: str, m: Message) -> tuple[str, bytes, int, int, int]:
    return topic, bytes(m.data), m.log_time, m.publish_time, m.sequence


def _expected(msgs, topics) -> list[tuple[str, bytes, int, int, int]]:
    return [(topics[c], d, log, pub, seq) for c, d, log, pub, seq in msgs]


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_mcap_reader_reads_messages_and_summary(compression: str) -> None:
    data, msgs, topics = _mcap_file(compression)
    want = _expected(msgs, topics)
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    header = reader.get_header()
    assert (header.profile, header.library) == ("ros2", "test lib")
    # In file order, and in log-time order (the reader merges chunks by their indexed times).
    got = [_message_tuple(c.topic, m) for _, c, m in reader.iter_messages(log_time_order=False)]
    assert got == want
    got = [_message_tuple(c.topic, m) for _, c, m in reader.iter_messages()]
    assert got == sorted(want, key=lambda m: m[2])
    assert [bytes(m.data) for _, _, m in reader.iter_messages(topics=["/b"])] == [
        m[1] for m in sorted(want, key=lambda m: m[2]) if m[0] == "/b"]

    summary = reader.get_summary()
    assert {s.id: (s.name, s.encoding, s.data) for s in summary.schemas.values()} == {
        1: ("std_msgs/msg/String", "ros2msg", b"string data"), 2: ("std_msgs/msg/Int32", "ros2msg", b"int32 data")}
    assert {c.id: (c.topic, c.schema_id, c.message_encoding, c.metadata) for c in summary.channels.values()} == {
        1: ("/a", 1, "cdr", {"offered_qos_profiles": "", "topic_type_hash": "RIHS01_aa"}),
        2: ("/b", 2, "cdr", {}), 3: ("/c", 1, "cdr", {"k": "v\u00e9"})}
    st = summary.statistics
    logs = [m[2] for m in msgs]
    assert (st.message_count, st.schema_count, st.channel_count, st.attachment_count, st.metadata_count) == (
        180, 2, 3, 0, 2)
    assert (st.message_start_time, st.message_end_time) == (min(logs), max(logs))
    assert dict(st.channel_message_counts) == {1: 60, 2: 60, 3: 60}
    assert st.chunk_count == len(summary.chunk_indexes) >= 5
    assert [m.name for m in reader.iter_metadata()] == ["first", "rosbag2"]
    assert [(mi.name, mi.length > 0) for mi in summary.metadata_indexes] == [("first", True), ("rosbag2", True)]

    # Every chunk as indexed: its record, times, sizes, compression; its messages, in file order.
    seen = []
    stream = io.BytesIO(data)
    for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        assert data[ci.chunk_start_offset] == 0x06
        assert struct.unpack_from("<Q", data, ci.chunk_start_offset + 1)[0] == ci.chunk_length - 9
        stream.seek(ci.chunk_start_offset + 9)
        chunk = Chunk.read(ReadDataStream(stream))
        records = [r for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)]
        assert chunk.uncompressed_crc != 0  # written, as the mcap package's writer does by default
        assert chunk.compression == ci.compression == {"none": ""}.get(compression, compression)
        assert (chunk.uncompressed_size, len(chunk.data)) == (ci.uncompressed_size, ci.compressed_size)
        times = [r.log_time for r in records]
        assert (chunk.message_start_time, chunk.message_end_time) == (min(times), max(times))
        assert (ci.message_start_time, ci.message_end_time) == (min(times), max(times))
        assert set(ci.message_index_offsets) == {r.channel_id for r in records}
        seen += records
        _check_message_indexes(data, ci, chunk, records)
    assert [(topics[r.channel_id], r.data, r.log_time, r.publish_time, r.sequence) for r in seen] == want
    _check_summary_offsets_and_crc(data)


def _check_message_indexes(data: bytes, ci, chunk: Chunk, records: list[Message]) -> None:
    """The message index records right after the chunk: one per channel, contiguous, and each entry
    (log_time, offset) pointing at that channel's message in the uncompressed chunk records."""
    raw = chunk.data if not chunk.compression else _decompressed(chunk)
    pos = ci.chunk_start_offset + ci.chunk_length
    end = pos + ci.message_index_length
    found = {}
    while pos < end:
        op, length, cid, nbytes = struct.unpack_from("<BQHI", data, pos)
        assert op == 0x07 and length == 6 + nbytes and ci.message_index_offsets[cid] == pos
        entries = struct.unpack_from(f"<{nbytes // 8}Q", data, pos + 15)
        found[cid] = list(zip(entries[0::2], entries[1::2]))
        pos += 9 + length
    assert pos == end
    for cid, entries in found.items():
        mine = [r for r in records if r.channel_id == cid]
        assert [t for t, _ in entries] == [r.log_time for r in mine]
        for (t, off), r in zip(entries, mine):
            op, _, channel, seq, log, pub = struct.unpack_from("<BQHIQQ", raw, off)
            assert (op, channel, seq, log, pub) == (0x05, cid, r.sequence, t, r.publish_time)


def _decompressed(chunk: Chunk) -> bytes:
    if chunk.compression == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    import lz4.frame
    return lz4.frame.decompress(chunk.data)


def _check_summary_offsets_and_crc(data: bytes) -> None:
    """Summary offsets tile the summary section by opcode group; the footer's CRC is right."""
    assert data[:8] == MAGIC and data[-8:] == MAGIC
    footer = len(data) - 8 - 29
    op, length, summary_start, offsets_start, crc = struct.unpack_from("<BQQQI", data, footer)
    assert (op, length) == (0x02, 20)
    assert crc == zlib.crc32(data[summary_start:footer + 25])
    assert data[summary_start - 13] == 0x0F  # DataEnd right before the summary
    groups, pos = [], offsets_start
    while pos < footer:
        op, length, group_op, start, size = struct.unpack_from("<BQBQQ", data, pos)
        assert (op, length) == (0x0E, 17)
        groups.append((group_op, start, size))
        pos += 26
    assert [g[0] for g in groups] == [0x03, 0x04, 0x0B, 0x08, 0x0D]
    assert groups[0][1] == summary_start and groups[-1][1] + groups[-1][2] == offsets_start
    for (group_op, start, size), nxt in zip(groups, groups[1:] + [(None, offsets_start, 0)]):
        assert start + size == nxt[1]
        pos = start
        while pos < start + size:
            assert data[pos] == group_op
            pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
        assert pos == start + size


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_summary_ignored_and_file_cut_after_a_flushed_chunk(tmp_path: Path, compression: str) -> None:
    data, msgs, topics = _mcap_file(compression)
    want = _expected(msgs, topics)
    got = [_message_tuple(c.topic, m) for _, c, m in NonSeekingReader(io.BytesIO(data), validate_crcs=True)
           .iter_messages(log_time_order=False)]
    assert got == want  # front to back: channels from the data section, every chunk

    # A writer killed after a flush: what is on disk is whole records up to the flushed chunk.
    path = tmp_path / "live.mcap"
    with path.open("wb") as fh:
        w = McapWriter(fh, chunk_size=1 << 20, compression=compression, profile="ros2")
        sid = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        ids = [w.register_channel("/a", "cdr", sid), w.register_channel("/b", "cdr", sid)]
        msgs = _messages(40, ids, seed=3)
        w.add_messages(msgs[:25])
        assert path.stat().st_size < 200  # still in the open chunk
        w.flush()
        flushed = path.read_bytes()
        w.add_messages(msgs[25:])
        w.flush()
        two_chunks = path.read_bytes()
        w.finish()
    assert len(two_chunks) > len(flushed)
    for cut in (flushed, two_chunks[: (len(flushed) + len(two_chunks)) // 2]):
        records = []
        try:
            for r in StreamReader(io.BytesIO(cut), validate_crcs=True, emit_chunks=True).records:  # as bag_recover
                records.append(r)
        except (McapError, struct.error, EOFError):
            pass  # the cut
        inner = [x for r in records for x in (breakup_chunk(r, validate_crc=True) if isinstance(r, Chunk) else [r])]
        assert [(r.id, r.topic) for r in inner if isinstance(r, Channel)] == [(1, "/a"), (2, "/b")]
        assert [r.name for r in inner if isinstance(r, Schema)] == ["std_msgs/msg/String"]
        got = [(m.channel_id, bytes(m.data), m.log_time, m.publish_time, m.sequence)
               for m in inner if isinstance(m, Message)]
        assert got == msgs[:25]


def test_same_content_as_the_mcap_package_writer() -> None:
    """The mcap package's Writer and this one, given the same: the same header profile, schemas,
    channels, statistics and messages as the mcap reader sees them."""
    msgs = _messages(300, [1, 2, 3], seed=7)
    files = []
    for ours in (False, True):
        out = io.BytesIO()
        if ours:
            w = McapWriter(out, profile="ros2")
        else:
            w = Writer(out, compression=CompressionType.ZSTD)
            w.start(profile="ros2")
        s = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        for t in ("/a", "/b", "/c"):
            w.register_channel(t, "cdr", s, {"topic_type_hash": "RIHS01_x" + t})
        for c, d, log, pub, seq in msgs:
            w.add_message(c, log, d, pub, seq)
        w.add_metadata("rosbag2", {"serialized_metadata": "x"})
        w.finish()
        files.append(out.getvalue())
    views = []
    for data in files:
        reader = make_reader(io.BytesIO(data), validate_crcs=True)
        sm = reader.get_summary()
        st = sm.statistics
        views.append((
            reader.get_header().profile,
            {k: (v.name, v.encoding, v.data) for k, v in sm.schemas.items()},
            {k: (v.topic, v.schema_id, v.message_encoding, v.metadata) for k, v in sm.channels.items()},
            (st.message_count, st.schema_count, st.channel_count, st.metadata_count, st.chunk_count,
             st.message_start_time, st.message_end_time, dict(st.channel_message_counts)),
            [(ci.message_start_time, ci.message_end_time, sorted(ci.message_index_offsets), ci.uncompressed_size > 0)
             for ci in sm.chunk_indexes],
            [_message_tuple(c.topic, m) for _, c, m in reader.iter_messages()],
            [(m.name, m.metadata) for m in reader.iter_metadata()],
        ))
    assert views[0] == views[1]
    assert views[1][3][0] == 300


def test_chunk_size_rule_and_empty_file() -> None:
    out = io.BytesIO()
    w = McapWriter(out, chunk_size=1000, compression="none")
    sid = w.register_schema("s", "ros2msg", b"")
    cid = w.register_channel("/a", "cdr", sid)
    msgs = _messages(100, [cid], seed=5)
    w.add_messages(msgs[:50])
    assert 0 < w.open_chunk_size <= 1000 and w.chunk_count > 0
    for c, d, log, pub, seq in msgs[50:]:
        w.add_message(c, log, d, pub, seq)
        assert w.open_chunk_size <= 1000  # a full chunk does not wait for the next call
    w.finish()
    sm = make_reader(io.BytesIO(out.getvalue())).get_summary()
    sizes = [ci.uncompressed_size for ci in sm.chunk_indexes]
    # Written out as soon as it exceeds chunk_size: over 1000 bytes, by less than one message.
    assert all(1000 < s <= 1000 + 31 + 300 for s in sizes[:-1]) and 0 < sizes[-1] <= 1000 + 31 + 300
    assert sum(sizes) == sum(31 + len(m[1]) for m in msgs)
    assert sm.statistics.chunk_count == len(sizes) >= 20

    out = io.BytesIO()
    w = McapWriter(out, profile="ros2")
    w.register_channel("/nothing", "cdr", w.register_schema("s", "ros2msg", b"x"))
    w.flush()  # nothing to write out
    w.finish()
    reader = make_reader(io.BytesIO(out.getvalue()))
    sm = reader.get_summary()
    st = sm.statistics
    assert (st.message_count, st.chunk_count, st.channel_count, st.message_start_time, st.message_end_time) == (
        0, 0, 1, 0, 0)
    assert sm.chunk_indexes == [] and list(reader.iter_messages()) == []
    with pytest.raises(ValueError, match="finished"):
        w.add_message(1, 5, b"x")


def test_chunks_written_out_by_size_reach_the_os_at_once(tmp_path: Path) -> None:
    path = tmp_path / "sized.mcap"
    with path.open("wb") as fh:  # buffered, as BagWriter opens it
        w = McapWriter(fh, chunk_size=1500, compression="zstd")
        cid = w.register_channel("/a", "cdr", w.register_schema("s", "ros2msg", b""))
        msgs = _messages(60, [cid], seed=11) + [(cid, b"tail", T0, T0, 0)]
        w.add_messages(msgs[:60])
        w.add_messages(msgs[60:])  # (the 60th may have filled a chunk: this one stays open)
        n_chunks = w.chunk_count
        assert n_chunks >= 5 and w.open_chunk_size > 0
        on_disk = path.read_bytes()  # no flush called: what a kill would leave
        records = []
        with pytest.raises((McapError, EOFError, struct.error)):
            for r in StreamReader(io.BytesIO(on_disk), validate_crcs=True).records:
                records.append(r)
        got = [r for r in records if isinstance(r, Message)]  # (the stream reader opens the chunks)
        assert [bytes(m.data) for m in got] == [m[1] for m in msgs[:len(got)]]
        w.finish()
    chunks = sorted(make_reader(path.open("rb")).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) == n_chunks + 1  # the open one, written by finish
    assert sum(c.uncompressed_size for c in chunks[:n_chunks]) == sum(31 + len(m.data) for m in got)


def test_message_fields_are_normalized() -> None:
    """Publish time unknown (None, 0, negative) -> the log time; sequence modulo 2**32; integral
    floats and numpy-free buffers (bytearray, memoryview, array of doubles) taken as they are."""
    out = io.BytesIO()
    w = McapWriter(out)
    cid = w.register_channel("/a", "cdr", 0)
    doubles = array("d", [1.5, -2.0, 3.25])
    w.add_messages([
        (cid, b"p", 10, None, 1),
        (cid, bytearray(b"q"), 11, 0, 2**32 + 7),
        (cid, memoryview(b"rs"), 12, -5, -1),
        (cid, memoryview(doubles), 13.0, 9.0, 3),
        (cid, b"", 14, 2, 0),
        (cid, b"t", 15, 0, 4),
    ])
    w.finish()
    got = [(bytes(m.data), m.log_time, m.publish_time, m.sequence)
           for _, _, m in make_reader(io.BytesIO(out.getvalue())).iter_messages(log_time_order=False)]
    assert got == [(b"p", 10, 10, 1), (b"q", 11, 11, 7), (b"rs", 12, 12, 0xFFFFFFFF),
                   (doubles.tobytes(), 13, 9, 3), (b"", 14, 2, 0), (b"t", 15, 15, 4)]


def test_add_messages_keeps_what_came_before_a_bad_item() -> None:
    out = io.BytesIO()
    w = McapWriter(out, chunk_size=600, compression="lz4")
    cid = w.register_channel("/a", "cdr", 0)
    good = _messages(30, [cid], seed=9)
    bad_items = [((cid + 5,) + good[0][1:], ValueError, "unknown channel id 6"),
                 ((cid, b"x", -1, 0, 0), ValueError, "log time must be >= 0 ns"),
                 ((cid, b"x", 2**64, 0, 0), ValueError, "does not fit in 64 bits"),
                 ((cid, b"x", 1, 2**64, 0), ValueError, "publish time"),
                 ((cid, b"x", "soon", 0, 0), ValueError, "log time must be an integer"),
                 ((cid, b"x", 1), ValueError, "must be \\(channel_id"),
                 ((cid, "text", 5, 0, 0), TypeError, "bytes-like"),
                 ((cid, None, 5, 0, 0), TypeError, "bytes-like")]
    written = []
    for k, (bad, error, match) in enumerate(bad_items):
        batch = good[3 * k:3 * k + 3]
        with pytest.raises(error, match=match):
            w.add_messages(batch + [bad] + good[29:])
        written += batch
        assert w.statistics().message_count == len(written)
    w.finish()
    got = [(m.channel_id, bytes(m.data), m.log_time, m.publish_time, m.sequence)
           for _, _, m in make_reader(io.BytesIO(out.getvalue()), validate_crcs=True).iter_messages(
               log_time_order=False)]
    assert got == written and len(got) == 24


# -- through BagWriter ------------------------------------------------------------------------


def _bag_messages(bag: BagWriter, n: int, seed: int = 1) -> tuple[dict[int, str], list]:
    ids = {bag.add_topic(t, ty): t for t, ty in TOPICS.items()}
    return ids, _messages(n, list(ids), seed)


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_rosbags_reads_bags_written_in_batches(tmp_path: Path, compression: str) -> None:
    path = tmp_path / f"b_{compression}"
    with BagWriter(path, compression=compression, chunk_size=3000) as bag:
        ids, msgs = _bag_messages(bag, 1000)
        for a in range(0, 900, 30):
            bag.write_many(msgs[a:a + 30])
        for c, d, log, pub, seq in msgs[900:]:
            bag.write(c, d, log, pub, seq)
        assert bag.counts == {t: 200 for t in TOPICS}
    want = sorted(((ids[c], log, d) for c, d, log, _, _ in msgs), key=lambda m: m[1])
    with RosbagsReader(path) as reader:
        assert {k: (v.msgtype, v.msgcount) for k, v in reader.topics.items()} == {t: (TOPICS[t], 200) for t in TOPICS}
        assert reader.message_count == 1000
        assert (reader.start_time, reader.end_time) == (want[0][1], want[-1][1] + 1)
        got = [(conn.topic, stamp, bytes(raw)) for conn, stamp, raw in reader.messages()]
    assert [g[1] for g in got] == sorted(g[1] for g in got)  # merged across chunks by their indexed times
    assert sorted(got) == sorted(want)
    # The project's reader (metadata.yaml against the summary) and its fast chunk walk agree.
    info = open_bag(path)
    assert {t: ti.count for t, ti in info.topics.items()} == {t: 200 for t in TOPICS}
    assert (info.start_ns, info.end_ns) == (want[0][1], want[-1][1])
    assert sorted((r.topic, r.log_time_ns, r.data) for r in iter_raw(info)) == sorted(want)
    with (path / f"{path.name}_0.mcap").open("rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().library == "geo_dmp_ros bag_writer"
        assert reader.get_summary().statistics.chunk_count > 20


def test_write_many_with_a_bad_item_keeps_the_messages_before_it(tmp_path: Path) -> None:
    path = tmp_path / "bad"
    bag = BagWriter(path, chunk_size=2000)
    ids, msgs = _bag_messages(bag, 100)
    cid = next(iter(ids))
    with pytest.raises(ValueError, match="unknown channel id 99"):
        bag.write_many(msgs[:40] + [(99, b"x", T0, T0, 0)] + msgs[40:])
    assert sum(bag.counts.values()) == 40
    with pytest.raises(ValueError, match="log time must be >= 0"):
        bag.write_many(msgs[40:50] + [(cid, b"x", -1, None, 0)] + msgs[50:])
    with pytest.raises(ValueError, match="log time must be >= 0"):
        bag.write(cid, b"x", -3)
    assert sum(bag.counts.values()) == 50
    bag.write_many(msgs[50:])
    summary = bag.close()
    assert summary.message_count == 100 and summary.counts == {t: 20 for t in TOPICS}
    logs = [m[2] for m in msgs]
    assert (summary.start_ns, summary.end_ns) == (min(logs), max(logs))
    with pytest.raises(ValueError, match="closed"):
        bag.write_many(msgs[:1])
    with RosbagsReader(path) as reader:
        got = sorted((conn.topic, stamp, bytes(raw)) for conn, stamp, raw in reader.messages())
    assert got == sorted((ids[c], log, d) for c, d, log, _, _ in msgs)


class _Clock:
    """A clock the test moves (BagWriter's ``clock``): the chunk period without sleeping."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_chunk_period_restarts_with_a_chunk_written_out_by_size(tmp_path: Path) -> None:
    """A call whose messages fill a chunk leaves an open chunk that holds only its own messages:
    its clock starts then, not with the earlier call's messages."""
    clock = _Clock()
    bag = BagWriter(tmp_path / "p", chunk_period=1.0, chunk_size=5000, clock=clock)
    _, msgs = _bag_messages(bag, 100)
    bag.write_many(msgs[:2])
    clock.t += 0.6
    bag.write_many(msgs[2:40])  # > 5000 bytes: the chunk with the first two goes out by size
    clock.t += 0.6  # 1.2 s after the first two, 0.6 s after the open chunk's first message
    assert not bag.flush_if_due()
    clock.t += 0.45
    assert bag.flush_if_due()
    assert bag.close().message_count == 40


def test_write_many_follows_the_chunk_period(tmp_path: Path) -> None:
    """The open chunk goes to disk once its oldest message is chunk_period old (checked per
    write_many call); a kill then leaves it recoverable."""
    path = tmp_path / "live"
    clock = _Clock()
    bag = BagWriter(path, chunk_period=0.2, clock=clock)
    ids, msgs = _bag_messages(bag, 200)
    mcap = path / "live_0.mcap"
    start = mcap.stat().st_size  # header, schemas and channels may still sit in the stream buffer
    bag.write_many(msgs[:50])
    clock.t += 0.1
    bag.write_many(msgs[50:60])
    assert mcap.stat().st_size == start  # not due yet
    clock.t += 0.11
    bag.write_many(msgs[60:100])  # the oldest message is due: the chunk (with these) goes out
    flushed = mcap.stat().st_size
    assert flushed > start
    clock.t += 0.1
    bag.write_many(msgs[100:150])  # a new chunk starts its own clock
    clock.t += 0.1
    bag.write_many(msgs[150:150])  # 0.1 s into the new chunk: not due
    assert mcap.stat().st_size == flushed
    snapshot = tmp_path / "snap"
    shutil.copytree(path, snapshot)  # what a SIGKILL would leave
    bag.write_many(msgs[150:])
    bag.close()
    report = recover_bag(snapshot)
    assert report.message_count == 100
    got = sorted(r.data for r in iter_raw(report.output))
    assert got == sorted(m[1] for m in msgs[:100])
    with RosbagsReader(path) as reader:
        assert reader.message_count == 200
