"""rosbag2 (format version 9) bags with MCAP storage, written from serialized CDR messages.

Layout, as ``ros2 bag record -s mcap`` writes it on Jazzy::

    NAME/
        metadata.yaml      rosbag2_bagfile_information, version 9 (written on close)
        NAME_0.mcap        profile "ros2", schemas "ros2msg", channels "cdr"

Crash safety: the open MCAP chunk is written out and the file flushed to the kernel as soon as
its oldest message is ``chunk_period`` old (checked on every write and by
:meth:`BagWriter.flush_if_due`, which a recorder calls from a timer so a quiet topic does not
hold a chunk back). A SIGKILL therefore loses at most about ``chunk_period`` of data; the rest
is readable with :func:`geo_dmp_ros.io.bag_recover.recover_bag`. ``metadata.yaml`` is written
only by :meth:`BagWriter.close` (atomically: temporary file, fsync, rename), so its presence
means the bag was closed completely. ROS-free: the messages arrive already serialized.

The MCAP file is written by :class:`geo_dmp_ros.io.mcap_writer.McapWriter` (about a
microsecond of Python per message in batches, against about ten in the mcap package's
``Writer``); a recorder passes what it has queued to :meth:`BagWriter.write_many`, one lock
acquisition per batch.
"""
from __future__ import annotations

import os
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Callable, Iterable, Mapping, Sequence

import yaml
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from .atomic_file import write_text_atomic
from .mcap_writer import COMPRESSIONS, McapStatistics, McapWriter

#: rosbag2 metadata format version written here (Jazzy).
BAG_VERSION = 9
#: Default maximum age of the open chunk before it is written out, seconds.
DEFAULT_CHUNK_PERIOD = 0.25
#: Default size at which a chunk is written out regardless of age, bytes.
DEFAULT_CHUNK_SIZE = 1024 * 1024
_TYPENAME = re.compile(r"^[A-Za-z][\w]*/msg/[A-Za-z][\w]*$")

_TYPESTORE: Typestore | None = None


def default_typestore() -> Typestore:
    """The rosbags typestore of ROS 2 Jazzy (common_interfaces), built once per process."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def absolute_topic(name: str) -> str:
    """Topic name with a leading slash, as rosbag2 stores it (``tool_pose`` -> ``/tool_pose``)."""
    name = name.strip()
    if not name or name == "/":
        raise ValueError("empty topic name")
    return name if name.startswith("/") else "/" + name


def qos_to_yaml(profiles: Sequence[Qos]) -> str:
    """Offered QoS profiles in the v9 YAML form used in MCAP channel metadata."""
    if not profiles:
        return ""
    return yaml.safe_dump(dump_qos_v9(list(profiles)), default_flow_style=False, sort_keys=False).strip()


@dataclass
class _Topic:
    name: str
    msgtype: str
    channel_id: int
    rihs01: str
    qos: list[Qos]
    serialization_format: str


@dataclass
class BagSummary:
    """What a closed bag holds (returned by :meth:`BagWriter.close`).

    Attributes
    ----------
    path : Path
        The bag folder.
    counts : dict of str to int
        Messages per topic (absolute topic names).
    start_ns, end_ns : int
        Earliest and latest log (receive) time, nanoseconds since the epoch; 0 if empty.
    """

    path: Path
    counts: dict[str, int] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0

    @property
    def message_count(self) -> int:
        """Total messages over all topics."""
        return sum(self.counts.values())


class BagWriter:
    """Write a rosbag2 v9 bag with MCAP storage from serialized CDR messages.

    Thread-safe: a recorder may call :meth:`write` / :meth:`write_many` from several threads
    and :meth:`flush_if_due` from a timer.

    Parameters
    ----------
    path : str or PathLike
        Bag folder to create; it must not exist (nothing is ever overwritten).
    typestore : rosbags Typestore, optional
        Where message definitions and type hashes come from; default ROS 2 Jazzy.
    chunk_period : float
        Maximum age of the open chunk before it is written out and flushed, seconds (> 0).
        Bounds what a SIGKILL can lose.
    chunk_size : int
        Chunk size that forces a write-out regardless of age, bytes.
    compression : {"zstd", "lz4", "none"}
        MCAP chunk compression (storage-level; rosbag2 readers decompress it transparently).
    custom_data : mapping of str to str, optional
        Stored in ``metadata.yaml`` under ``custom_data``.
    clock : callable, optional
        Seconds, monotonic: what the chunk period is measured with (``time.monotonic``; a test
        passes its own).

    Raises
    ------
    FileExistsError
        If ``path`` exists.
    ValueError
        On a non-positive chunk period or size or an unknown compression.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        typestore: Typestore | None = None,
        chunk_period: float = DEFAULT_CHUNK_PERIOD,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "zstd",
        custom_data: Mapping[str, str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not chunk_period > 0:
            raise ValueError(f"chunk_period must be > 0 s, got {chunk_period!r}")
        if not chunk_size > 0:
            raise ValueError(f"chunk_size must be > 0 bytes, got {chunk_size!r}")
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}")
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path}: exists already, not overwriting")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.mkdir()
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._typestore = typestore or default_typestore()
        self._chunk_period = float(chunk_period)
        self._clock = clock
        self._custom_data = dict(custom_data or {})
        self._lock = threading.Lock()
        self._stream = open(self.mcap_path, "xb")
        try:
            self._writer = McapWriter(self._stream, chunk_size=int(chunk_size), compression=compression,
                                      profile="ros2", library="geo_dmp_ros bag_writer")
        except BaseException:
            self._stream.close()
            raise
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        # The open chunk (numbered by the chunks written before it) and the monotonic time its
        # first message was written.
        self._timed_chunk = -1
        self._pending_since = 0.0
        self._closed = False

    # -- topics -------------------------------------------------------------------------------

    def add_topic(
        self,
        topic: str,
        msgtype: str,
        *,
        msgdef: str | None = None,
        rihs01: str | None = None,
        offered_qos: Sequence[Qos] = (),
        serialization_format: str = "cdr",
    ) -> int:
        """Register a topic; returns the channel id to pass to :meth:`write`.

        Parameters
        ----------
        topic : str
            Topic name; a leading slash is added if missing.
        msgtype : str
            ROS 2 type name, ``pkg/msg/Type``.
        msgdef, rihs01 : str, optional
            Concatenated ros2msg definition and RIHS01 type hash; looked up in the typestore
            when not given (both must then be known to it).
        offered_qos : sequence of rosbags Qos
            The publishers' offered QoS, stored so ``ros2 bag play`` can reproduce it.
        serialization_format : str
            Message encoding, ``cdr`` for ROS 2.

        Raises
        ------
        ValueError
            If the topic is registered already, the type name is malformed, or the type is
            unknown to the typestore and no definition was given.
        """
        name = absolute_topic(topic)
        if not _TYPENAME.match(msgtype):
            raise ValueError(f"{name}: message type must look like pkg/msg/Type, got {msgtype!r}")
        if msgdef is None or rihs01 is None:
            if msgtype not in self._typestore.fielddefs:
                raise ValueError(f"{name}: message type {msgtype} is unknown to the typestore; pass msgdef and rihs01")
            msgdef = self._typestore.generate_msgdef(msgtype, ros_version=2)[0] if msgdef is None else msgdef
            rihs01 = self._typestore.hash_rihs01(msgtype) if rihs01 is None else rihs01
        with self._lock:
            self._check_open()
            if name in self._topics:
                raise ValueError(f"{name}: topic registered twice")
            schema_id = self._schemas.get(msgtype)
            if schema_id is None:
                schema_id = self._writer.register_schema(msgtype, "ros2msg", msgdef.encode("utf-8"))
                self._schemas[msgtype] = schema_id
            channel_id = self._writer.register_channel(
                name,
                serialization_format,
                schema_id,
                {"offered_qos_profiles": qos_to_yaml(offered_qos), "topic_type_hash": rihs01},
            )
            self._topics[name] = _Topic(name, msgtype, channel_id, rihs01, list(offered_qos), serialization_format)
        return channel_id

    def channel_id(self, topic: str) -> int:
        """The channel id of a registered topic.

        Raises
        ------
        KeyError
            If the topic was not registered.
        """
        return self._topics[absolute_topic(topic)].channel_id

    @property
    def topics(self) -> dict[str, str]:
        """Registered topics: absolute name -> type name."""
        return {t.name: t.msgtype for t in self._topics.values()}

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        with self._lock:
            return self._counts(self._writer.statistics())

    def _counts(self, stats: McapStatistics) -> dict[str, int]:
        per_channel = stats.channel_message_counts
        return {t.name: per_channel.get(t.channel_id, 0) for t in self._topics.values()}

    # -- messages -----------------------------------------------------------------------------

    def write(
        self,
        channel_id: int,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Append one serialized message.

        Parameters
        ----------
        channel_id : int
            From :meth:`add_topic`.
        data : bytes
            The CDR-serialized message (with its 4-byte encapsulation header).
        log_time_ns : int
            Receive time, nanoseconds since the epoch (rosbag2's ``recv_timestamp``).
        publish_time_ns : int, optional
            Send time, nanoseconds; defaults to the receive time (so does a value <= 0).
        sequence : int
            Publisher sequence number, if known (stored modulo 2**32).

        Raises
        ------
        ValueError
            On an unknown channel id, a negative time, or a closed bag.
        """
        self.write_many(((channel_id, data, log_time_ns, publish_time_ns, sequence),))

    def write_many(self, items: Iterable[Sequence[Any]]) -> None:
        """Append serialized messages, in order, under one lock acquisition.

        Each item is as :meth:`write`'s arguments; the chunk-period rule is checked once per call
        (a recorder passes what it has queued since its last call).

        Parameters
        ----------
        items : iterable of (channel_id, data, log_time_ns, publish_time_ns, sequence)
            ``data`` bytes-like (copied); times in nanoseconds since the epoch, publish time
            ``None`` or <= 0 for "same as the log time"; sequence stored modulo 2**32.

        Raises
        ------
        ValueError
            On an unknown channel id, a negative (or 64-bit-overflowing) time, a malformed item,
            or a closed bag. The messages before the bad item are written (they count, and
            reach the file like any others); the bad one and those after it are not.
        TypeError
            If an item's data is not bytes-like (same rule: the ones before it are kept).
        """
        with self._lock:
            self._check_open()
            writer = self._writer
            try:
                writer.add_messages(items)
            finally:
                # Also after a bad item: what was written before it follows the usual rules.
                if writer.open_chunk_size:
                    now = self._clock()
                    if writer.chunk_count != self._timed_chunk:  # the open chunk began in this call
                        self._timed_chunk = writer.chunk_count
                        self._pending_since = now
                    elif now - self._pending_since >= self._chunk_period:
                        writer.flush()

    def flush_if_due(self) -> bool:
        """Write out the open chunk if its oldest message is ``chunk_period`` old.

        Returns
        -------
        bool
            True if a chunk was written out.
        """
        with self._lock:
            if self._closed or self._writer.open_chunk_size == 0:
                return False
            if self._clock() - self._pending_since < self._chunk_period:
                return False
            self._writer.flush()  # the chunk and its message indexes, then the stream
            return True

    def flush(self) -> None:
        """Write out the open chunk now and flush the file to the kernel."""
        with self._lock:
            if not self._closed:
                self._writer.flush()

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: bag is closed")

    # -- closing ------------------------------------------------------------------------------

    def close(self) -> BagSummary:
        """Finish the MCAP file (summary, footer) and write ``metadata.yaml``.

        Safe to call twice; the second call only returns the summary.
        """
        with self._lock:
            stats = self._writer.statistics()
            summary = BagSummary(self.path, self._counts(stats), stats.message_start_time, stats.message_end_time)
            if self._closed:
                return summary
            self._closed = True
            info = self._metadata(summary)
            try:
                self._writer.flush()
                self._writer.add_metadata(
                    "rosbag2", {"serialized_metadata": yaml.safe_dump(info, default_flow_style=False, sort_keys=False)}
                )
                self._writer.finish()
                self._stream.flush()
                os.fsync(self._stream.fileno())
            finally:
                self._stream.close()
            write_text_atomic(
                self.path / "metadata.yaml",
                yaml.safe_dump({"rosbag2_bagfile_information": info}, default_flow_style=False, sort_keys=False),
            )
            return summary

    def _metadata(self, summary: BagSummary) -> dict[str, Any]:
        return build_metadata(
            [self.mcap_path.name],
            [(t.name, t.msgtype, t.serialization_format, t.qos, t.rihs01, summary.counts[t.name])
             for t in self._topics.values()],
            summary.start_ns,
            max(0, summary.end_ns - summary.start_ns),
            self._custom_data,
        )

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        # Close even on an exception: what was written so far is worth keeping.
        self.close()


def build_metadata(
    files: Sequence[str],
    topics: Sequence[tuple[str, str, str, Sequence[Qos], str, int]],
    start_ns: int,
    duration_ns: int,
    custom_data: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a one-file v9 MCAP bag.

    Parameters
    ----------
    files : sequence of str
        Storage file names relative to the bag folder.
    topics : sequence of (name, type, serialization_format, offered_qos, rihs01, count)
        One entry per topic.
    start_ns, duration_ns : int
        Earliest log time and span of log times, nanoseconds.
    custom_data : mapping, optional
        Free key-value strings.
    """
    count = sum(t[5] for t in topics)
    return {
        "version": BAG_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": int(duration_ns)},
        "starting_time": {"nanoseconds_since_epoch": int(start_ns)},
        "message_count": int(count),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": name,
                    "type": msgtype,
                    "serialization_format": fmt,
                    "offered_qos_profiles": dump_qos_v9(list(qos)),
                    "type_description_hash": rihs01,
                },
                "message_count": int(n),
            }
            for name, msgtype, fmt, qos, rihs01, n in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": list(files),
        "files": [
            {
                "path": f,
                "starting_time": {"nanoseconds_since_epoch": int(start_ns)},
                "duration": {"nanoseconds": int(duration_ns)},
                "message_count": int(count),
            }
            for f in files
        ],
        # An empty map rather than null: rosbag2 decodes custom_data as a string map.
        "custom_data": dict(custom_data or {}),
        "ros_distro": "jazzy",
    }
