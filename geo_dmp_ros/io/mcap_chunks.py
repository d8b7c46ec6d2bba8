"""The messages of chosen channels of one MCAP file, read straight from its records.

The mcap library's ``SeekingReader.iter_messages`` builds an object per record of every chunk
(asked-for channels or not) and merges them through a heap in Python; for a bag of 1 kHz topics
that is most of the time spent reading it. :func:`read_channels` instead visits only the chunks
the summary says hold a wanted channel, decompresses each (zstd, lz4 or none) and checks its
CRC; the chunk's message index records (written after it) say where the wanted messages are,
and their headers are read for all of them at once with numpy. A chunk without a usable index
is walked record by record (:func:`struct.unpack_from`). One stable sort by log time gives the
mcap library's order (ties in file order).

Files without chunk indexes, and files whose chunks hold fewer messages than their statistics
count (messages outside chunks, which the MCAP spec allows), are read front to back instead.
Record layouts: https://mcap.dev/spec.
"""
from __future__ import annotations

import mmap
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Mapping, Sequence

import lz4.frame
import numpy as np
import zstandard
from mcap.records import ChunkIndex
from mcap.summary import Summary
from numpy.typing import NDArray

from .mcap_records import MAGIC, MESSAGE_INDEX_HEAD, OP_CHUNK, OP_DATA_END, OP_MESSAGE, OP_MESSAGE_INDEX, RECORD, U64

_MAGIC_LEN = len(MAGIC)
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc
_CHANNEL = struct.Struct("<H")
_CHUNK = struct.Struct("<QQQII")  # start, end, uncompressed size, uncompressed crc, compression length
#: A Message record's opcode, length and fixed fields; its data follow.
_HEAD = np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                  ("log_time", "<u8"), ("publish_time", "<u8")])
_FIXED = _HEAD.itemsize - RECORD.size  # bytes of a Message body before its data
_BATCH = 1 << 16  # message headers gathered at a time


class DamagedMcapError(ValueError):
    """An MCAP file's data are damaged: truncated record, bad compression, CRC mismatch, or
    fewer or more messages than its summary counts."""


@dataclass(frozen=True)
class Messages:
    """Messages of one group, in log-time order (ties in file order).

    Attributes
    ----------
    log_time, publish_time : ndarray of uint64, shape (N,)
        Nanoseconds since the epoch.
    sequence : ndarray of uint32, shape (N,)
    buffer : bytes
        Where the messages' data lie (shared by the groups of a file).
    start, size : ndarray of int64, shape (N,)
        Message ``i``'s data are ``buffer[start[i]:start[i] + size[i]]``.
    """

    log_time: NDArray[np.uint64]
    publish_time: NDArray[np.uint64]
    sequence: NDArray[np.uint32]
    buffer: bytes
    start: NDArray[np.int64]
    size: NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.log_time)

    def data(self, i: int) -> bytes:
        """The serialized data of message ``i``."""
        a = int(self.start[i])
        return self.buffer[a:a + int(self.size[i])]


def join_messages(parts: Sequence[Messages]) -> Messages:
    """Messages of several files one after the other, in one buffer of their own."""
    if len(parts) == 1:
        return parts[0]
    size = np.concatenate([np.zeros(0, np.int64)] + [m.size for m in parts])
    buffer = b"".join(m.buffer[a:a + n] for m in parts for a, n in zip(m.start.tolist(), m.size.tolist()))
    start = np.concatenate([[0], np.cumsum(size)[:-1]]).astype(np.int64) if len(size) else size

    def cat(name: str, dtype: str) -> NDArray[Any]:
        return np.concatenate([np.zeros(0, dtype)] + [getattr(m, name) for m in parts])

    return Messages(cat("log_time", "u8"), cat("publish_time", "u8"), cat("sequence", "u4"), buffer, start, size)


def read_channels(path: Path, summary: Summary, groups: Mapping[int, str]) -> dict[str, Messages]:
    """The messages of some channels of an MCAP file, grouped, each group in log-time order.

    Parameters
    ----------
    path : Path
        The MCAP file (its summary already read: ``summary``).
    summary : mcap.summary.Summary
        Its summary: channels, statistics and chunk indexes.
    groups : mapping of int to str
        Wanted channel ids to the group (a topic name) their messages go to; channels of one
        group are merged.

    Returns
    -------
    dict of str to Messages
        Per group, sorted by log time, messages with equal log times in file order (the mcap
        library's order).

    Raises
    ------
    DamagedMcapError
        On a truncated record, an unknown or broken compression, a chunk CRC mismatch, or a
        group whose message count differs from the summary's statistics.
    """
    names = list(dict.fromkeys(groups.values()))
    number = {cid: names.index(g) for cid, g in groups.items()}
    expected = _expected_counts(summary, groups)
    with path.open("rb") as fh:
        segments = _indexed_chunks(fh, summary, number) if summary.chunk_indexes else None
        if segments is not None:
            found = np.bincount(np.concatenate([np.zeros(0, np.int64)] + [numbers for _, numbers, _ in segments]),
                                minlength=len(names))
            if expected is None or [expected[g] for g in names] != found.tolist():
                segments = None  # messages outside chunks, or no statistics to tell
        if segments is None:
            segments = _read_linearly(fh, number)
    out = _collect(segments, names)
    if expected is not None:
        for g, n in expected.items():
            if len(out[g]) != n:
                raise DamagedMcapError(f"the summary counts {n} messages on {g}, the data hold {len(out[g])}")
    return out


#: The wanted Message records of a chunk (or of a run of messages outside chunks) back to back in
#: file order, the group number of each and where each begins.
_Segment = tuple[bytes, NDArray[np.int64], NDArray[np.int64]]


def _expected_counts(summary: Summary, groups: Mapping[int, str]) -> dict[str, int] | None:
    """Messages per group by the statistics; None when the file does not say."""
    st = summary.statistics
    if st is None or (not st.channel_message_counts and st.message_count):
        return None
    counts = {g: 0 for g in groups.values()}
    for cid, g in groups.items():
        counts[g] += int(st.channel_message_counts.get(cid, 0))
    return counts


def _indexed_chunks(fh: BinaryIO, summary: Summary, number: Mapping[int, int]) -> list[_Segment]:
    """The wanted messages of the chunks that may hold a wanted channel, in file order."""
    chosen: dict[int, ChunkIndex] = {}
    for ci in summary.chunk_indexes:
        # No message index offsets: the writer did not index the chunk, so it may hold anything.
        if not ci.message_index_offsets or any(cid in number for cid in ci.message_index_offsets):
            chosen[ci.chunk_start_offset] = ci
    segments = []
    for start in sorted(chosen):
        ci = chosen[start]
        fh.seek(start)
        blob = fh.read(ci.chunk_length + ci.message_index_length)
        where = f"chunk at byte {start}"
        if len(blob) < ci.chunk_length or ci.chunk_length < RECORD.size:
            raise DamagedMcapError(f"{where}: truncated")
        op, length = RECORD.unpack_from(blob, 0)
        if op != OP_CHUNK or length != ci.chunk_length - RECORD.size:
            raise DamagedMcapError(f"{where}: not a chunk record as indexed (opcode {op:#04x}, length {length})")
        records = _chunk_records(memoryview(blob)[RECORD.size:ci.chunk_length], where)
        segments.append(_indexed_messages(blob, ci, records, number) or _walk(records, number, where))
    return segments


def _indexed_messages(blob: bytes, ci: ChunkIndex, records: bytes, number: Mapping[int, int]) -> _Segment | None:
    """A chunk's wanted messages found by its message index records, or None if it has none or
    they do not fit it (then the chunk is walked: the mcap library does not read message
    indexes, so a file with bad ones still reads)."""
    if not ci.message_index_offsets or not ci.message_index_length:
        return None
    offsets, channels = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
    for cid, file_offset in ci.message_index_offsets.items():
        if cid not in number:
            continue
        at = file_offset - ci.chunk_start_offset
        if not ci.chunk_length <= at <= len(blob) - MESSAGE_INDEX_HEAD.size:
            return None
        op, length, channel, nbytes = MESSAGE_INDEX_HEAD.unpack_from(blob, at)
        if op != OP_MESSAGE_INDEX or channel != cid or nbytes % 16 or 2 + 4 + nbytes > length \
                or at + MESSAGE_INDEX_HEAD.size + nbytes > len(blob):
            return None
        entries = np.frombuffer(blob, dtype="<u8", count=nbytes // 8, offset=at + MESSAGE_INDEX_HEAD.size).reshape(-1, 2)
        if len(entries) and int(entries[:, 1].max()) > len(records) - _HEAD.itemsize:
            return None
        offsets.append(entries[:, 1].astype(np.int64))
        channels.append(np.full(len(entries), cid, dtype=np.int64))
    at, cid = np.concatenate(offsets), np.concatenate(channels)
    order = np.argsort(at, kind="stable")
    at, cid = at[order], cid[order]
    # Each must be a Message record of its channel, inside the chunk, none overlapping the next.
    head = _heads(np.frombuffer(records, dtype=np.uint8), at)
    length = head["length"].astype(np.int64)  # a damaged length >= 2**63 turns negative: refused
    end = at + RECORD.size + length
    if not (np.all(head["op"] == OP_MESSAGE) and np.array_equal(head["channel"], cid) and np.all(length >= _FIXED)
            and np.all(end <= len(records)) and np.all(end[:-1] <= at[1:])):
        return None
    lookup = np.zeros(1 << 16, dtype=np.int64)
    lookup[list(number)] = list(number.values())
    # Only the wanted records are kept: the rest of the chunk is let go.
    kept = b"".join([records[a:b] for a, b in zip(at.tolist(), end.tolist())])
    return kept, lookup[cid], np.concatenate([[0], np.cumsum(end - at)[:-1]]).astype(np.int64)


def _heads(buf: NDArray[np.uint8], offsets: NDArray[np.int64]) -> NDArray[np.void]:
    """The fixed part of the Message records at ``offsets`` (each fully inside ``buf``)."""
    out = np.empty(len(offsets), dtype=_HEAD)
    cols = np.arange(_HEAD.itemsize)
    for a in range(0, len(offsets), _BATCH):  # bounds the (rows, 31) index array
        rows = buf[offsets[a:a + _BATCH, None] + cols]
        out[a:a + _BATCH] = rows.view(_HEAD)[:, 0]
    return out


def _read_linearly(fh: BinaryIO, number: Mapping[int, int]) -> list[_Segment]:
    """Walk every record of the data section: messages, and the messages inside chunks."""
    segments: list[_Segment] = []
    loose: list[bytes] = []  # consecutive Message records outside chunks, one segment

    def close_loose() -> None:
        if loose:
            segments.append(_walk(b"".join(loose), number, "messages outside chunks"))
            loose.clear()

    with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        _, _, summary_start, _, _ = _FOOTER.unpack_from(mm, len(mm) - _MAGIC_LEN - _FOOTER.size)
        end = summary_start or len(mm) - _MAGIC_LEN - _FOOTER.size
        if not _MAGIC_LEN <= end <= len(mm):
            raise DamagedMcapError(f"footer points at byte {end}, outside the file")
        pos = _MAGIC_LEN
        while pos < end:
            where = f"record at byte {pos}"
            if pos + RECORD.size > end:
                raise DamagedMcapError(f"{where}: truncated")
            op, length = RECORD.unpack_from(mm, pos)
            start, pos = pos, pos + RECORD.size + length
            if pos > end:
                raise DamagedMcapError(f"{where}: truncated ({length} bytes announced)")
            if op == OP_MESSAGE:
                loose.append(mm[start:pos])
            elif op == OP_CHUNK:
                close_loose()
                segments.append(_walk(_chunk_records(memoryview(mm[start + RECORD.size:pos]), where), number, where))
            elif op == OP_DATA_END:
                break
        close_loose()
    return segments


def _chunk_records(body: memoryview, where: str) -> bytes:
    """The uncompressed records of a chunk, from the chunk record's body."""
    try:
        _, _, size, crc, name_len = _CHUNK.unpack_from(body, 0)
        name_end = _CHUNK.size + name_len
        compression = bytes(body[_CHUNK.size:name_end]).decode("utf-8")
        (data_len,) = U64.unpack_from(body, name_end)
    except (struct.error, UnicodeDecodeError) as exc:
        raise DamagedMcapError(f"{where}: damaged chunk header ({exc})") from None
    start = name_end + U64.size
    if start + data_len > len(body):
        raise DamagedMcapError(f"{where}: truncated ({data_len} bytes of records announced)")
    payload = body[start:start + data_len]
    try:
        if compression == "":
            records = bytes(payload)
        elif compression == "zstd":
            records = _unzstd(payload)
        elif compression == "lz4":
            records = _unlz4(payload)
        else:
            raise DamagedMcapError(f"{where}: unknown compression {compression!r}")
    except (zstandard.ZstdError, RuntimeError) as exc:  # lz4 raises RuntimeError
        raise DamagedMcapError(f"{where}: {compression} decompression failed ({exc})") from None
    if len(records) != size:
        raise DamagedMcapError(f"{where}: {len(records)} bytes decompressed, {size} announced")
    if crc and zlib.crc32(records) != crc:
        raise DamagedMcapError(f"{where}: CRC mismatch")
    return records


def _unzstd(data: memoryview) -> bytes:
    """Decompress one or more zstd frames (a writer may split a chunk into several)."""
    parts, rest = [], bytes(data)
    while rest:
        obj = zstandard.ZstdDecompressor().decompressobj()
        parts.append(obj.decompress(rest))
        if not obj.eof:
            raise zstandard.ZstdError("truncated frame")
        rest = obj.unused_data
    return b"".join(parts)


def _unlz4(data: memoryview) -> bytes:
    """Decompress one or more lz4 frames."""
    parts, pos, raw = [], 0, bytes(data)
    while pos < len(raw):
        out, used = lz4.frame.decompress(raw[pos:], return_bytes_read=True)
        parts.append(out)
        pos += used
    return b"".join(parts)


def _walk(records: bytes, number: Mapping[int, int], where: str) -> _Segment:
    """The wanted Message records among ``records`` (whole records, back to back)."""
    kept: list[bytes] = []
    numbers: list[int] = []
    offsets: list[int] = []
    size = 0
    unpack_record, unpack_channel = RECORD.unpack_from, _CHANNEL.unpack_from
    pos, end = 0, len(records)
    try:
        while pos < end:
            op, length = unpack_record(records, pos)
            start, pos = pos, pos + RECORD.size + length
            if pos > end:
                raise DamagedMcapError(f"{where}: record at byte {start} of the records truncated")
            if op != OP_MESSAGE:
                continue
            if length < _FIXED:
                raise DamagedMcapError(f"{where}: message record of {length} bytes, too short")
            k = number.get(unpack_channel(records, start + RECORD.size)[0])
            if k is not None:
                kept.append(records[start:pos])
                numbers.append(k)
                offsets.append(size)
                size += pos - start
    except struct.error:
        raise DamagedMcapError(f"{where}: record at byte {pos} of the records truncated") from None
    return b"".join(kept), np.array(numbers, dtype=np.int64), np.array(offsets, dtype=np.int64)


def _collect(segments: list[_Segment], names: list[str]) -> dict[str, Messages]:
    """The groups' messages from all segments, in one buffer, each group sorted by log time."""
    buffer = b"".join(records for records, _, _ in segments)
    buf = np.frombuffer(buffer, dtype=np.uint8)
    bases = np.cumsum([0] + [len(records) for records, _, _ in segments], dtype=np.int64)
    number = np.concatenate([np.zeros(0, np.int64)] + [numbers for _, numbers, _ in segments])
    at = np.concatenate([np.zeros(0, np.int64)] + [base + offsets for base, (_, _, offsets) in zip(bases, segments)])
    out = {}
    for k, g in enumerate(names):
        offsets = at[number == k]
        head = _heads(buf, offsets)
        order = np.argsort(head["log_time"], kind="stable")  # ties keep file order
        head, offsets = head[order], offsets[order]
        out[g] = Messages(head["log_time"].copy(), head["publish_time"].copy(), head["sequence"].copy(), buffer,
                          offsets + _HEAD.itemsize, head["length"].astype(np.int64) - _FIXED)
    return out
