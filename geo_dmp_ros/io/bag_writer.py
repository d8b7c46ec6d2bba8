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
"""
from __future__ import annotations

import os
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Mapping, Sequence

import yaml
from mcap.writer import CompressionType, Writer
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from .atomic_file import write_text_atomic

#: rosbag2 metadata format version written here (Jazzy).
BAG_VERSION = 9
#: Default maximum age of the open chunk before it is written out, seconds.
DEFAULT_CHUNK_PERIOD = 0.25
#: Default size at which a chunk is written out regardless of age, bytes.
DEFAULT_CHUNK_SIZE = 1024 * 1024
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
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
    count: int = 0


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

    Thread-safe: a recorder may call :meth:`write` from several executor threads and
    :meth:`flush_if_due` from a timer.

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
    ) -> None:
        if not chunk_period > 0:
            raise ValueError(f"chunk_period must be > 0 s, got {chunk_period!r}")
        if not chunk_size > 0:
            raise ValueError(f"chunk_size must be > 0 bytes, got {chunk_size!r}")
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}, got {compression!r}")
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path}: exists already, not overwriting")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.mkdir()
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._typestore = typestore or default_typestore()
        self._chunk_period = float(chunk_period)
        self._custom_data = dict(custom_data or {})
        self._lock = threading.Lock()
        self._stream = open(self.mcap_path, "xb")
        self._writer = Writer(self._stream, chunk_size=int(chunk_size), compression=_COMPRESSION[compression])
        self._writer.start(profile="ros2", library="geo_dmp_ros bag_writer (mcap-python)")
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._by_channel: dict[int, _Topic] = {}
        self._pending = 0  # messages in the open chunk
        self._pending_since = 0.0  # monotonic time of the first of them
        self._start_ns: int | None = None
        self._end_ns = 0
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
            info = _Topic(name, msgtype, channel_id, rihs01, list(offered_qos), serialization_format)
            self._topics[name] = info
            self._by_channel[channel_id] = info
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
        return {t.name: t.count for t in self._topics.values()}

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
            Send time, nanoseconds; defaults to the receive time.
        sequence : int
            Publisher sequence number, if known.

        Raises
        ------
        ValueError
            On an unknown channel id or a negative time.
        """
        if log_time_ns < 0:
            raise ValueError(f"log time must be >= 0 ns, got {log_time_ns}")
        pub = log_time_ns if publish_time_ns is None or publish_time_ns <= 0 else publish_time_ns
        with self._lock:
            self._check_open()
            info = self._by_channel.get(channel_id)
            if info is None:
                raise ValueError(f"unknown channel id {channel_id}")
            self._writer.add_message(channel_id, int(log_time_ns), bytes(data), int(pub), int(sequence) & 0xFFFFFFFF)
            info.count += 1
            if self._start_ns is None or log_time_ns < self._start_ns:
                self._start_ns = int(log_time_ns)
            self._end_ns = max(self._end_ns, int(log_time_ns))
            now = time.monotonic()
            if self._pending == 0:
                self._pending_since = now
            self._pending += 1
            if now - self._pending_since >= self._chunk_period:
                self._flush_locked()

    def flush_if_due(self) -> bool:
        """Write out the open chunk if its oldest message is ``chunk_period`` old.

        Returns
        -------
        bool
            True if a chunk was written out.
        """
        with self._lock:
            if self._closed or self._pending == 0:
                return False
            if time.monotonic() - self._pending_since < self._chunk_period:
                return False
            self._flush_locked()
            return True

    def flush(self) -> None:
        """Write out the open chunk now and flush the file to the kernel."""
        with self._lock:
            if not self._closed:
                self._flush_locked()

    def _flush_locked(self) -> None:
        self._writer.flush()  # finalizes the chunk (+ message index) and flushes the stream
        self._pending = 0

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: bag is closed")

    # -- closing ------------------------------------------------------------------------------

    def close(self) -> BagSummary:
        """Finish the MCAP file (summary, footer) and write ``metadata.yaml``.

        Safe to call twice; the second call only returns the summary.
        """
        with self._lock:
            summary = BagSummary(self.path, self.counts, self._start_ns or 0, self._end_ns)
            if self._closed:
                return summary
            self._closed = True
            info = self._metadata()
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

    def _metadata(self) -> dict[str, Any]:
        start = self._start_ns or 0
        duration = max(0, self._end_ns - start)
        return build_metadata(
            [self.mcap_path.name],
            [(t.name, t.msgtype, t.serialization_format, t.qos, t.rihs01, t.count) for t in self._topics.values()],
            start,
            duration,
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
