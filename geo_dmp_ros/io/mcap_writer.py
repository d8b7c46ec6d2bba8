"""A lean MCAP writer: chunked, indexed, with a full summary (https://mcap.dev/spec).

The mcap package's ``Writer`` builds a ``Message`` dataclass, several struct writes and
statistics updates per message: about ten microseconds of Python each on the project's 2-core
machine. Here a message costs a few bytearray appends and ONE ``struct.pack_into`` (the Message
record's fixed part), and its index entry two ints appended to a list: under a microsecond
when they come in batches (:meth:`McapWriter.add_messages`). Everything per chunk (start and end times,
counts, message index records, CRC, compression) is worked out once, when the chunk is written,
mostly by C code (``min``/``max`` over list slices, ``array``, ``zlib``, zstd / lz4).

File layout::

    magic, Header
    Schema / Channel records, where they are registered (outside chunks)
    Chunk, its Message Index records (one per channel in the chunk)   ... repeated
    Metadata records, where they are added
    DataEnd
    summary: Schemas, Channels, Statistics, Chunk Indexes, Metadata Indexes
    Summary Offsets, Footer, magic

Schema and Channel records are written to the stream when registered, so every chunk that
reaches the disk is preceded by the records needed to decode it, and a file cut anywhere after a
complete chunk reads with the summary ignored. Each chunk is flushed to the operating system as
soon as it is written. As with the mcap package's defaults, chunks carry the CRC32 of their
uncompressed records and the footer the summary's CRC; the data section CRC is not computed (0).

Not thread-safe: the caller serializes calls (``BagWriter`` holds its lock).
"""
from __future__ import annotations

import struct
import sys
import zlib
from array import array
from dataclasses import dataclass, field
from typing import Any, BinaryIO, Callable, Iterable, Mapping, Sequence

import lz4.frame
import zstandard

from .mcap_records import (MAGIC, MESSAGE_INDEX_HEAD, OP_CHANNEL, OP_CHUNK, OP_CHUNK_INDEX, OP_DATA_END,
                           OP_FOOTER, OP_HEADER, OP_MESSAGE, OP_MESSAGE_INDEX, OP_METADATA, OP_METADATA_INDEX,
                           OP_SCHEMA, OP_STATISTICS, OP_SUMMARY_OFFSET, RECORD, U32, U64)

#: Header ``library`` field written unless another is given.
LIBRARY = "geo_dmp_ros mcap_writer"
#: Chunk compressions: name accepted here -> name stored in the Chunk record.
COMPRESSIONS = {"zstd": "zstd", "lz4": "lz4", "none": ""}

#: Message record: opcode, length, channel_id, sequence, log_time, publish_time; the data follow.
_MESSAGE = struct.Struct("<BQHIQQ")
_MESSAGE_BLANK = bytes(_MESSAGE.size)
_MESSAGE_FIXED = _MESSAGE.size - RECORD.size  # content bytes before the data (22)
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_CHUNK_INDEX_HEAD = struct.Struct("<QQQQ")  # start, end, chunk offset, chunk length
_STATISTICS_HEAD = struct.Struct("<QHIIIIQQ")
_SUMMARY_OFFSET = struct.Struct("<BQBQQ")  # record opcode, length, group opcode, start, length
_FOOTER_FIELDS = struct.Struct("<BQQQ")  # opcode, length, summary_start, summary_offset_start
_U16_U64 = struct.Struct("<HQ")
_U64_PAIR = struct.Struct("<QQ")
_BIG_ENDIAN = sys.byteorder == "big"  # array('Q') is native; MCAP is little-endian
_MAX_ID = 0xFFFF
_MAX_TIME = 1 << 64


def _string(text: str) -> bytes:
    raw = text.encode("utf-8")
    return U32.pack(len(raw)) + raw


def _string_map(entries: Mapping[str, str]) -> bytes:
    body = b"".join(_string(str(k)) + _string(str(v)) for k, v in entries.items())
    return U32.pack(len(body)) + body


def _u16_u64_map(entries: Iterable[tuple[int, int]]) -> bytes:
    body = b"".join(_U16_U64.pack(k, v) for k, v in entries)
    return U32.pack(len(body)) + body


def _record(opcode: int, content: bytes) -> bytes:
    return RECORD.pack(opcode, len(content)) + content


def _compressor(compression: str) -> Callable[[Any], bytes] | None:
    if compression == "zstd":
        return zstandard.ZstdCompressor(level=3).compress  # zstandard.compress's level, context kept
    if compression == "lz4":
        return lz4.frame.compress
    return None


@dataclass(frozen=True)
class McapStatistics:
    """What an MCAP file holds so far (messages in the open chunk included).

    Attributes
    ----------
    message_count : int
        Messages written.
    schema_count, channel_count, metadata_count : int
        Records registered / written.
    chunk_count : int
        Chunks written out (the open chunk is not one yet).
    message_start_time, message_end_time : int
        Earliest and latest message log time, nanoseconds; 0 when there is no message.
    channel_message_counts : dict of int to int
        Messages per channel id, for channels that have any.
    """

    message_count: int
    schema_count: int
    channel_count: int
    metadata_count: int
    chunk_count: int
    message_start_time: int
    message_end_time: int
    channel_message_counts: dict[int, int] = field(default_factory=dict)


class McapWriter:
    """Write an MCAP file: chunked messages with message indexes, and a full summary.

    The magic and Header record are written at once. Register schemas and channels, add
    messages (:meth:`add_message`, or :meth:`add_messages` for many at a cost of about a
    microsecond each), optionally metadata, then :meth:`finish`.

    Parameters
    ----------
    stream : binary file object
        Where the file goes, positioned at its start (offsets in the file are counted from the
        first byte written here). Only ``write`` and ``flush`` are used; it is not closed.
    chunk_size : int
        A chunk is written out as soon as its uncompressed records exceed this, bytes (> 0).
    compression : {"zstd", "lz4", "none"}
        Chunk compression.
    profile : str
        Header profile (``"ros2"`` for rosbag2).
    library : str
        Header library string.

    Raises
    ------
    ValueError
        On a non-positive chunk size or an unknown compression.
    """

    def __init__(
        self,
        stream: BinaryIO,
        *,
        chunk_size: int = 1024 * 1024,
        compression: str = "zstd",
        profile: str = "",
        library: str = LIBRARY,
    ) -> None:
        if not chunk_size > 0:
            raise ValueError(f"chunk_size must be > 0 bytes, got {chunk_size!r}")
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}")
        self._stream = stream
        self._chunk_size = int(chunk_size)
        self._compression_field = _string(COMPRESSIONS[compression])
        self._compress = _compressor(compression)
        self._pos = 0  # bytes written = offset of the next record
        self._finished = False
        # The open chunk: its records, and per registered channel its index entries, flat
        # [log_time, offset, log_time, offset, ...] (offsets into the uncompressed records).
        self._buf = bytearray()
        self._index: dict[int, list[int]] = {}
        self._schemas: list[bytes] = []  # whole records, repeated in the summary
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        # Statistics of the chunks written out.
        self._channel_counts: dict[int, int] = {}
        self._start_time: int | None = None
        self._end_time = 0
        self._write(MAGIC + _record(OP_HEADER, _string(profile) + _string(library)))

    # -- schemas and channels -----------------------------------------------------------------

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Write a Schema record; returns its id (1, 2, ...).

        Parameters
        ----------
        name : str
            Schema name (for ros2: the type name, ``pkg/msg/Type``).
        encoding : str
            Schema encoding (``ros2msg``).
        data : bytes
            The schema text, encoded.

        Raises
        ------
        ValueError
            After finish, or past 65535 schemas.
        """
        self._check_writable()
        schema_id = len(self._schemas) + 1
        if schema_id > _MAX_ID:
            raise ValueError("too many schemas (an MCAP file holds at most 65535)")
        raw = bytes(data)
        content = struct.pack("<H", schema_id) + _string(name) + _string(encoding) + U32.pack(len(raw)) + raw
        record = _record(OP_SCHEMA, content)
        self._write(record)
        self._schemas.append(record)
        return schema_id

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: Mapping[str, str] | None = None
    ) -> int:
        """Write a Channel record; returns its id (1, 2, ...) for the messages.

        Parameters
        ----------
        topic : str
            Channel topic.
        message_encoding : str
            Message encoding (``cdr``).
        schema_id : int
            From :meth:`register_schema`, or 0 for none.
        metadata : mapping of str to str, optional
            Channel metadata (for ros2: ``offered_qos_profiles``, ``topic_type_hash``).

        Raises
        ------
        ValueError
            On an unknown schema id, after finish, or past 65535 channels.
        """
        self._check_writable()
        if not (schema_id == 0 or 1 <= schema_id <= len(self._schemas)):
            raise ValueError(f"unknown schema id {schema_id!r}")
        channel_id = len(self._channels) + 1
        if channel_id > _MAX_ID:
            raise ValueError("too many channels (an MCAP file holds at most 65535)")
        content = (struct.pack("<HH", channel_id, int(schema_id)) + _string(topic) + _string(message_encoding)
                   + _string_map(metadata or {}))
        record = _record(OP_CHANNEL, content)
        self._write(record)
        self._channels.append(record)
        self._index[channel_id] = []
        return channel_id

    # -- messages -----------------------------------------------------------------------------

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = 0, sequence: int = 0
    ) -> None:
        """Add one message to the open chunk (see :meth:`add_messages` for the rules).

        Parameters
        ----------
        channel_id : int
            From :meth:`register_channel`.
        log_time : int
            Receive time, nanoseconds (since the epoch for rosbag2).
        data : bytes-like
            The serialized message.
        publish_time : int
            Send time, nanoseconds; 0 (or None) for unknown: the log time is stored.
        sequence : int
            Publisher sequence number.
        """
        self.add_messages(((channel_id, data, log_time, publish_time, sequence),))

    def add_messages(self, items: Iterable[Sequence[Any]]) -> None:
        """Add messages to the open chunk, in order; a chunk is written out whenever it is full.

        Parameters
        ----------
        items : iterable of (channel_id, data, log_time, publish_time, sequence)
            ``channel_id`` from :meth:`register_channel`; ``data`` any bytes-like object (copied);
            ``log_time`` the receive time in nanoseconds, an integer in [0, 2**64); ``publish_time``
            the send time in nanoseconds, where 0, None or a negative value means unknown and the
            log time is stored (the spec's rule); ``sequence`` is stored modulo 2**32. Times and
            ids that are not ints (floats, numpy scalars) are converted as ``int()`` does.

        Raises
        ------
        ValueError
            On an unknown channel id, a log time outside [0, 2**64) (or a publish time past it),
            an item that is not a 5-tuple, or after finish.
        TypeError
            If ``data`` is not bytes-like.

        Notes
        -----
        An item is checked before anything of it is stored, and the items before a bad one stay
        written: an error never loses what was already added, nor leaves a partial record.
        """
        if self._finished:
            raise ValueError("MCAP writer is finished")
        buf, index, limit = self._buf, self._index, self._chunk_size
        pack_into, blank = _MESSAGE.pack_into, _MESSAGE_BLANK
        for item in items:
            off = len(buf)
            if off > limit:
                self._write_chunk()  # empties buf and the index lists in place
                off = 0
            try:
                cid, data, log, pub, seq = item
                entries = index[cid]  # KeyError: not a registered channel
                buf += blank
                buf += data
                # The length comes from what was appended: right for any buffer type.
                pack_into(buf, off, OP_MESSAGE, len(buf) - off - 9, cid, seq, log, pub or log)
            except BaseException as exc:
                del buf[off:]  # no partial record left behind
                if not isinstance(exc, Exception):
                    raise
                self._add_checked(item)  # struct or type trouble: normalize, or raise ValueError
                continue
            entries += (log, off)
        if len(buf) > limit:
            self._write_chunk()

    def _add_checked(self, item: Sequence[Any]) -> None:
        """The slow path of :meth:`add_messages`: validate and normalize one item, then append it."""
        try:
            cid, data, log, pub, seq = item
        except (TypeError, ValueError):
            raise ValueError(f"a message must be (channel_id, data, log_time, publish_time, sequence), "
                             f"got {item!r:.200}") from None
        entries = self._index.get(cid) if isinstance(cid, (int, float)) else None
        if entries is None:
            raise ValueError(f"unknown channel id {cid!r}")
        try:
            log = int(log)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"log time must be an integer number of ns, got {log!r}") from None
        if log < 0:
            raise ValueError(f"log time must be >= 0 ns, got {log}")
        if log >= _MAX_TIME:
            raise ValueError(f"log time {log} ns does not fit in 64 bits")
        try:
            pub = int(pub) if pub else 0
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"publish time must be an integer number of ns, got {pub!r}") from None
        if pub >= _MAX_TIME:
            raise ValueError(f"publish time {pub} ns does not fit in 64 bits")
        try:
            seq = int(seq) & 0xFFFFFFFF if seq else 0
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"sequence must be an integer, got {seq!r}") from None
        raw = bytes(memoryview(data))  # TypeError if not bytes-like
        buf = self._buf
        off = len(buf)
        buf += _MESSAGE.pack(OP_MESSAGE, _MESSAGE_FIXED + len(raw), int(cid), seq, log, pub if pub > 0 else log)
        buf += raw
        entries += (log, off)

    # -- metadata, flushing, finishing --------------------------------------------------------

    def add_metadata(self, name: str, metadata: Mapping[str, str]) -> None:
        """Write a Metadata record (name and string key-value pairs), indexed in the summary.

        Raises
        ------
        ValueError
            After finish.
        """
        self._check_writable()
        record = _record(OP_METADATA, _string(name) + _string_map(metadata))
        offset = self._pos
        self._write(record)
        self._metadata_indexes.append(_record(OP_METADATA_INDEX, _U64_PAIR.pack(offset, len(record)) + _string(name)))

    def flush(self) -> None:
        """Write out the open chunk (if it holds any message) and flush the stream."""
        self._check_writable()
        self._write_chunk()
        self._stream.flush()

    def finish(self) -> None:
        """Write out the open chunk, then DataEnd, the summary, the footer and the closing magic.

        The stream is flushed, not closed. Nothing can be added afterwards.
        """
        self._check_writable()
        self._write_chunk()
        self._finished = True
        self._write(_record(OP_DATA_END, U32.pack(0)))  # data section CRC not computed
        summary_start = self._pos
        summary = bytearray()
        offsets = bytearray()
        stats = self.statistics()
        statistics = _record(OP_STATISTICS, _STATISTICS_HEAD.pack(
            stats.message_count, stats.schema_count, stats.channel_count, 0, stats.metadata_count,
            stats.chunk_count, stats.message_start_time, stats.message_end_time,
        ) + _u16_u64_map(sorted(stats.channel_message_counts.items())))
        # Grouped by opcode (the spec's rule), each group located by a Summary Offset record.
        for opcode, records in ((OP_SCHEMA, self._schemas), (OP_CHANNEL, self._channels),
                                (OP_STATISTICS, [statistics]), (OP_CHUNK_INDEX, self._chunk_indexes),
                                (OP_METADATA_INDEX, self._metadata_indexes)):
            if records:
                group = b"".join(records)
                offsets += _SUMMARY_OFFSET.pack(OP_SUMMARY_OFFSET, 17, opcode, summary_start + len(summary), len(group))
                summary += group
        summary_offset_start = summary_start + len(summary)
        summary += offsets
        footer = _FOOTER_FIELDS.pack(OP_FOOTER, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(footer, zlib.crc32(summary))  # summary start through the footer's fields
        self._write(bytes(summary) + footer + U32.pack(crc) + MAGIC)
        self._stream.flush()

    # -- state --------------------------------------------------------------------------------

    @property
    def open_chunk_size(self) -> int:
        """Uncompressed bytes of the open chunk's records (0: no message waiting)."""
        return len(self._buf)

    @property
    def chunk_count(self) -> int:
        """Chunks written out so far."""
        return len(self._chunk_indexes)

    def statistics(self) -> McapStatistics:
        """Counts and times of everything added so far, the open chunk's messages included."""
        counts = dict(self._channel_counts)
        start, end = self._start_time, self._end_time
        for cid, entries in self._index.items():
            if entries:
                counts[cid] = counts.get(cid, 0) + len(entries) // 2
                times = entries[0::2]
                lo, hi = min(times), max(times)
                start = lo if start is None or lo < start else start
                end = max(end, hi)
        return McapStatistics(
            message_count=sum(counts.values()),
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes),
            message_start_time=start or 0,
            message_end_time=end,
            channel_message_counts=dict(sorted(counts.items())),
        )

    # -- internals ----------------------------------------------------------------------------

    def _check_writable(self) -> None:
        if self._finished:
            raise ValueError("MCAP writer is finished")

    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._pos += len(data)

    def _write_chunk(self) -> None:
        """Write the open chunk and its message indexes, index it, flush the stream, empty it."""
        buf = self._buf
        if not buf:
            return
        chunk_start = self._pos
        start, end = None, 0
        counts: list[tuple[int, int]] = []
        indexes: list[bytes] = []
        for cid, entries in self._index.items():
            if not entries:
                continue
            times = entries[0::2]
            lo, hi = min(times), max(times)
            start = lo if start is None or lo < start else start
            end = max(end, hi)
            counts.append((cid, len(entries) // 2))
            flat = array("Q", entries)
            if _BIG_ENDIAN:
                flat.byteswap()
            raw = flat.tobytes()
            indexes.append(MESSAGE_INDEX_HEAD.pack(OP_MESSAGE_INDEX, 6 + len(raw), cid, len(raw)) + raw)
        assert start is not None  # a non-empty chunk holds a message
        payload = self._compress(buf) if self._compress is not None else bytes(buf)
        content_head = (_CHUNK_HEAD.pack(start, end, len(buf), zlib.crc32(buf)) + self._compression_field
                        + U64.pack(len(payload)))
        head = RECORD.pack(OP_CHUNK, len(content_head) + len(payload)) + content_head
        chunk_length = len(head) + len(payload)
        where, index_offsets = chunk_start + chunk_length, []
        for (cid, _), record in zip(counts, indexes):
            index_offsets.append((cid, where))
            where += len(record)
        message_index = b"".join(indexes)
        self._stream.write(head)
        self._stream.write(payload)
        self._stream.write(message_index)
        self._pos = where
        self._stream.flush()  # a complete chunk goes to the OS at once: a kill loses only the open one
        self._chunk_indexes.append(_record(OP_CHUNK_INDEX, (
            _CHUNK_INDEX_HEAD.pack(start, end, chunk_start, chunk_length) + _u16_u64_map(index_offsets)
            + U64.pack(len(message_index)) + self._compression_field + _U64_PAIR.pack(len(payload), len(buf))
        )))
        for cid, n in counts:
            self._channel_counts[cid] = self._channel_counts.get(cid, 0) + n
        self._start_time = start if self._start_time is None or start < self._start_time else self._start_time
        self._end_time = max(self._end_time, end)
        buf.clear()  # in place: add_messages holds references to buf and the lists
        for entries in self._index.values():
            entries.clear()
