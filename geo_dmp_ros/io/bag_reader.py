"""Read rosbag2 bags with MCAP storage (a bag folder or a lone ``.mcap`` file), ROS-free.

:func:`open_bag` checks a bag and tells what it holds (topics, types, counts, times);
:func:`iter_raw` yields its serialized messages in log-time order and :func:`iter_messages`
deserializes them with rosbags' typestore (types the bag defines but the Jazzy store lacks are
registered from the bag's own schemas). :func:`read_topics` reads whole topics at once, and
:func:`read_columns` a few fields of whole topics of common types as numpy arrays, both from
the MCAP chunks directly (:mod:`.mcap_chunks`, :mod:`.cdr_columns`): many times faster.

Every problem is reported as one :class:`ValueError` naming the file: :class:`IncompleteBagError`
for a recording that was not closed (run ``geo-dmp bag recover``), :class:`CorruptBagError` for
truncated or damaged data, :class:`MissingTopicError` when a needed topic is absent.
"""
from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np
import yaml
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.summary import Summary
from numpy.typing import NDArray
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from .bag_writer import BAG_VERSION, absolute_topic, default_typestore
from .cdr_columns import check_fields, decode_columns
from .mcap_chunks import DamagedMcapError, Messages, join_messages, read_channels

_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LEN = 1 + 8 + 20  # opcode, length, summary_start + summary_offset_start + crc
#: libyaml's safe loader when PyYAML has it: the pure-Python one takes ~40 ms per metadata.yaml.
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class IncompleteBagError(ValueError):
    """The recording was not closed (no ``metadata.yaml`` or no MCAP summary): recover it."""


class CorruptBagError(ValueError):
    """The bag's files are truncated, damaged or inconsistent with ``metadata.yaml``."""


class MissingTopicError(ValueError):
    """A topic that was asked for is not in the bag."""


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag.

    Attributes
    ----------
    name : str
        Absolute topic name (``/tool_pose``).
    msgtype : str
        ROS 2 type name (``geometry_msgs/msg/PoseStamped``).
    count : int
        Number of messages.
    msgdef : str
        Concatenated ros2msg definition stored in the bag.
    rihs01 : str
        Type hash, ``RIHS01_...`` (empty if the bag does not say).
    offered_qos : str
        Offered QoS profiles as stored (YAML text, may be empty).
    """

    name: str
    msgtype: str
    count: int
    msgdef: str
    rihs01: str
    offered_qos: str


@dataclass(frozen=True)
class BagInfo:
    """What a bag holds.

    Attributes
    ----------
    path : Path
        The bag folder, or the lone ``.mcap`` file.
    files : tuple of Path
        Its MCAP storage files, in order.
    topics : dict of str to TopicInfo
        By absolute topic name.
    message_count : int
        Total number of messages.
    start_ns, end_ns : int
        Earliest and latest log (receive) time, nanoseconds since the epoch (0 if empty).
    has_metadata : bool
        True for a bag folder with ``metadata.yaml``; False for a lone ``.mcap``.
    """

    path: Path
    files: tuple[Path, ...]
    topics: dict[str, TopicInfo]
    message_count: int
    start_ns: int
    end_ns: int
    has_metadata: bool

    @property
    def duration(self) -> float:
        """Seconds from the first to the last message."""
        return max(0, self.end_ns - self.start_ns) * 1e-9

    def resolve_topic(self, name: str) -> str:
        """The bag's name for topic ``name`` (``tool_pose`` and ``/tool_pose`` are the same).

        Only exact (absolute) names match: taking ``/sim/tool_pose`` for ``tool_pose`` would
        silently swap the measured pose for the simulator's ground truth.

        Raises
        ------
        MissingTopicError
            Naming the topic, listing the topics the bag has and any namespaced look-alikes.
        """
        want = absolute_topic(name)
        if want in self.topics:
            return want
        have = ", ".join(sorted(self.topics)) or "none"
        alike = [t for t in sorted(self.topics) if t.endswith(want)]
        hint = f"; did you mean {' or '.join(alike)}?" if alike else ""
        raise MissingTopicError(f"{self.path}: no topic {want} in the bag (topics: {have}){hint}")


@dataclass(frozen=True)
class BagMessage:
    """One serialized message as stored.

    Attributes
    ----------
    topic : str
        Absolute topic name.
    msgtype : str
        ROS 2 type name.
    log_time_ns : int
        Receive time, nanoseconds since the epoch.
    publish_time_ns : int
        Send time, nanoseconds since the epoch.
    sequence : int
        Publisher sequence number (0 if unknown).
    data : bytes
        CDR-serialized message.
    """

    topic: str
    msgtype: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


def _check_mcap_file(path: Path) -> None:
    """Refuse files that are not MCAP, or whose end (footer) is missing."""
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such file") from None
    with path.open("rb") as fh:
        head = fh.read(len(_MAGIC))
        if head != _MAGIC:
            kind = "empty" if not head else "not an MCAP file (bad magic)"
            raise CorruptBagError(f"{path}: {kind}")
        if size < 2 * len(_MAGIC) + _FOOTER_LEN:
            raise IncompleteBagError(
                f"{path}: truncated or not closed (no MCAP footer); run `geo-dmp bag recover {path}`"
            )
        fh.seek(size - len(_MAGIC) - _FOOTER_LEN)
        tail = fh.read()
    if tail[-len(_MAGIC):] != _MAGIC or tail[0] != 0x02:
        raise IncompleteBagError(
            f"{path}: truncated or not closed (no MCAP footer); run `geo-dmp bag recover {path}`"
        )


def _read_summary(path: Path) -> Summary:
    try:
        with path.open("rb") as fh:
            summary = SeekingReader(fh).get_summary()
    except (McapError, struct.error, ValueError, EOFError) as exc:
        raise CorruptBagError(f"{path}: damaged MCAP summary ({exc})") from None
    if summary is None or summary.statistics is None:
        raise IncompleteBagError(f"{path}: MCAP file has no summary; run `geo-dmp bag recover {path}`")
    return summary


def _topic_infos(summary: Summary, path: Path) -> dict[str, TopicInfo]:
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    out: dict[str, TopicInfo] = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        if schema is None:
            raise CorruptBagError(f"{path}: channel {ch.topic} has no schema")
        if ch.message_encoding != "cdr":
            raise CorruptBagError(f"{path}: channel {ch.topic} is {ch.message_encoding!r}, expected cdr")
        prev = out.get(ch.topic)
        n = int(counts.get(cid, 0))
        if prev is not None:
            if prev.msgtype != schema.name:
                raise CorruptBagError(f"{path}: topic {ch.topic} has two types ({prev.msgtype}, {schema.name})")
            n += prev.count
        out[ch.topic] = TopicInfo(
            ch.topic,
            schema.name,
            n,
            schema.data.decode("utf-8", "replace"),
            ch.metadata.get("topic_type_hash", ""),
            ch.metadata.get("offered_qos_profiles", ""),
        )
    return out


def _bag_files(path: Path) -> tuple[tuple[Path, ...], dict[str, Any] | None]:
    """The storage files of a bag folder (from metadata.yaml) or a lone .mcap."""
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such bag")
    if path.is_file():
        if path.suffix != ".mcap":
            raise ValueError(f"{path}: not a bag (expected a bag folder or an .mcap file)")
        return (path,), None
    meta_path = path / "metadata.yaml"
    if not meta_path.is_file():
        if any(path.glob("*.mcap")):
            raise IncompleteBagError(
                f"{path}: no metadata.yaml, the recording was not closed (killed?); "
                f"run `geo-dmp bag recover {path}`"
            )
        raise ValueError(f"{path}: not a bag folder (no metadata.yaml, no .mcap file)")
    try:
        doc = yaml.load(meta_path.read_text(encoding="utf-8"), Loader=_YAML_LOADER)
        info = doc["rosbag2_bagfile_information"]
        version = int(info["version"])
        storage = info["storage_identifier"]
        rel = list(info["relative_file_paths"])
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise CorruptBagError(f"{meta_path}: not valid rosbag2 metadata ({type(exc).__name__}: {exc})") from None
    if version > BAG_VERSION:
        raise ValueError(f"{meta_path}: bag format version {version} is newer than supported ({BAG_VERSION})")
    if storage != "mcap":
        raise ValueError(f"{meta_path}: storage {storage!r} is not supported (only mcap)")
    if info.get("compression_mode"):
        raise ValueError(f"{meta_path}: rosbag2 {info['compression_mode']} compression is not supported")
    if not rel:
        raise CorruptBagError(f"{meta_path}: lists no storage files")
    files = tuple(path / Path(p).name for p in rel)
    for f in files:
        if not f.is_file():
            raise CorruptBagError(f"{meta_path}: lists {f.name}, which is missing")
    return files, info


def open_bag(path: str | os.PathLike[str]) -> BagInfo:
    """Check a bag and say what it holds.

    Parameters
    ----------
    path : str or PathLike
        A rosbag2 folder (with ``metadata.yaml``) or a lone ``.mcap`` file.

    Returns
    -------
    BagInfo

    Raises
    ------
    FileNotFoundError
        If the path does not exist.
    IncompleteBagError
        If the recording was not closed (no ``metadata.yaml`` or no MCAP footer/summary).
    CorruptBagError
        If a file is truncated or damaged, or the counts in ``metadata.yaml`` disagree with
        the MCAP statistics.
    ValueError
        If the path is not a bag, or the bag uses an unsupported storage or compression.
    """
    path = Path(path)
    files, meta = _bag_files(path)
    topics: dict[str, TopicInfo] = {}
    total, start, end = 0, None, 0
    for f in files:
        _check_mcap_file(f)
        summary = _read_summary(f)
        for name, ti in _topic_infos(summary, f).items():
            prev = topics.get(name)
            if prev is not None:
                if prev.msgtype != ti.msgtype:
                    raise CorruptBagError(f"{path}: topic {name} has two types ({prev.msgtype}, {ti.msgtype})")
                ti = TopicInfo(name, ti.msgtype, prev.count + ti.count, ti.msgdef, ti.rihs01, ti.offered_qos)
            topics[name] = ti
        st = summary.statistics
        assert st is not None
        total += st.message_count
        if st.message_count:
            start = st.message_start_time if start is None else min(start, st.message_start_time)
            end = max(end, st.message_end_time)
    if meta is not None:
        _check_counts(path, meta, topics, total)
    return BagInfo(path, files, topics, total, start or 0, end, meta is not None)


def _check_counts(path: Path, meta: dict[str, Any], topics: dict[str, TopicInfo], total: int) -> None:
    try:
        listed = {
            absolute_topic(t["topic_metadata"]["name"]): int(t["message_count"])
            for t in meta.get("topics_with_message_count", [])
        }
        meta_total = int(meta["message_count"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CorruptBagError(f"{path}/metadata.yaml: malformed topic list ({exc})") from None
    if meta_total != total:
        raise CorruptBagError(f"{path}: metadata.yaml says {meta_total} messages, the MCAP data hold {total}")
    for name, n in listed.items():
        have = topics[name].count if name in topics else 0
        if have != n:
            raise CorruptBagError(f"{path}: metadata.yaml says {n} messages on {name}, the MCAP data hold {have}")


def iter_raw(
    path: str | os.PathLike[str] | BagInfo, topics: Iterable[str] | None = None
) -> Iterator[BagMessage]:
    """Yield a bag's serialized messages in log-time order (per storage file).

    Parameters
    ----------
    path : str, PathLike or BagInfo
        The bag (see :func:`open_bag`).
    topics : iterable of str, optional
        Only these topics (resolved with :meth:`BagInfo.resolve_topic`); default all.

    Raises
    ------
    MissingTopicError
        If a requested topic is not in the bag.
    CorruptBagError
        If a chunk is damaged (CRC mismatch, bad compression); raised when it is reached.
    """
    info = path if isinstance(path, BagInfo) else open_bag(path)
    wanted = None if topics is None else {info.resolve_topic(t) for t in topics}
    for f in info.files:
        with f.open("rb") as fh:
            reader = SeekingReader(fh, validate_crcs=True)
            it = reader.iter_messages(topics=sorted(wanted) if wanted is not None else None, log_time_order=True)
            while True:
                try:
                    schema, channel, msg = next(it)
                except StopIteration:
                    break
                except Exception as exc:  # mcap, zstd, lz4 and struct errors all mean damaged data
                    raise CorruptBagError(f"{f}: damaged data ({type(exc).__name__}: {exc})") from None
                yield BagMessage(
                    channel.topic,
                    schema.name if schema is not None else "",
                    msg.log_time,
                    msg.publish_time,
                    msg.sequence,
                    msg.data,
                )


def typestore_for(info: BagInfo) -> Typestore:
    """A typestore that knows every type in the bag.

    The Jazzy store is used as is when it knows all types; otherwise a fresh one is extended
    with the definitions the bag carries.

    Raises
    ------
    CorruptBagError
        If a definition stored in the bag cannot be parsed.
    """
    base = default_typestore()
    missing = {t.msgtype: t.msgdef for t in info.topics.values() if t.msgtype not in base.fielddefs}
    if not missing:
        return base
    store = get_typestore(Stores.ROS2_JAZZY)
    for msgtype, msgdef in missing.items():
        try:
            store.register(get_types_from_msg(msgdef, msgtype))
        except Exception as exc:  # rosbags raises several parser error types
            raise CorruptBagError(f"{info.path}: cannot parse the stored definition of {msgtype} ({exc})") from None
    return store


def iter_messages(
    path: str | os.PathLike[str] | BagInfo, topics: Iterable[str] | None = None
) -> Iterator[tuple[BagMessage, Any]]:
    """Yield ``(raw, message)`` pairs, the message deserialized by rosbags' typestore.

    Same arguments and errors as :func:`iter_raw`; a message that does not deserialize raises
    :class:`CorruptBagError` naming its topic and time.
    """
    info = path if isinstance(path, BagInfo) else open_bag(path)
    store = typestore_for(info)
    for raw in iter_raw(info, topics):
        yield raw, _deserialize(store, info, raw.topic, raw.msgtype, raw.log_time_ns, raw.data)


def _deserialize(store: Typestore, info: BagInfo, topic: str, msgtype: str, log_time_ns: int, data: bytes) -> Any:
    try:
        return store.deserialize_cdr(data, msgtype)
    except Exception as exc:  # truncated CDR raises struct/Index/Value errors
        raise CorruptBagError(
            f"{info.path}: message on {topic} at {log_time_ns} ns does not deserialize as {msgtype} "
            f"({type(exc).__name__})"
        ) from None


def _read_raw(info: BagInfo, topics: Iterable[str]) -> dict[str, Messages]:
    """Whole topics (absolute names in the bag), file after file, each file's in log-time order."""
    parts: dict[str, list[Messages]] = {t: [] for t in topics}
    for f in info.files:
        summary = _read_summary(f)
        groups = {cid: ch.topic for cid, ch in summary.channels.items() if ch.topic in parts}
        try:
            got = read_channels(f, summary, groups)
        except DamagedMcapError as exc:
            raise CorruptBagError(f"{f}: damaged data ({exc})") from None
        for topic, msgs in got.items():
            parts[topic].append(msgs)
    return {t: join_messages(p) for t, p in parts.items()}


def header_stamp_ns(msg: Any) -> int:
    """Integer nanoseconds of a decoded stamped message's ``header.stamp``."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def read_topics(
    path: str | os.PathLike[str] | BagInfo, topics: Sequence[str]
) -> dict[str, list[tuple[BagMessage, Any]]]:
    """All messages of the given topics, deserialized, keyed by the requested names.

    The messages of each topic are in log-time order (ties in file order), file after file
    for a bag of several storage files: what :func:`iter_messages` yields for the topic.

    Raises
    ------
    MissingTopicError
        Naming the first requested topic the bag lacks (and the topics it has).
    CorruptBagError
        If a chunk the topics are in is damaged, or a message does not deserialize.
    """
    info = path if isinstance(path, BagInfo) else open_bag(path)
    names = {t: info.resolve_topic(t) for t in topics}
    store = typestore_for(info)
    by_bag: dict[str, list[tuple[BagMessage, Any]]] = {}
    for name, msgs in _read_raw(info, set(names.values())).items():
        msgtype = info.topics[name].msgtype
        buf = msgs.buffer
        by_bag[name] = [
            (BagMessage(name, msgtype, log, pub, seq, buf[a:a + n]),
             _deserialize(store, info, name, msgtype, log, buf[a:a + n]))
            for log, pub, seq, a, n in zip(msgs.log_time.tolist(), msgs.publish_time.tolist(), msgs.sequence.tolist(),
                                           msgs.start.tolist(), msgs.size.tolist())
        ]
    return {t: by_bag[n] for t, n in names.items()}


@dataclass(frozen=True)
class Columns:
    """Some fields of a topic's messages as arrays, one row per message in log-time order.

    Attributes
    ----------
    topic : str
        Absolute topic name.
    msgtype : str
        ROS 2 type name.
    log_time_ns : ndarray of int64, shape (N,)
        Receive times, nanoseconds since the epoch.
    fields : dict of str to ndarray
        The decoded fields, first axis N (see :func:`read_columns`).
    """

    topic: str
    msgtype: str
    log_time_ns: NDArray[np.int64]
    fields: dict[str, NDArray[Any]]

    def __len__(self) -> int:
        return len(self.log_time_ns)

    def __getitem__(self, name: str) -> NDArray[Any]:
        """A decoded field; KeyError naming the fields read when it was not."""
        try:
            return self.fields[name]
        except KeyError:
            raise KeyError(f"{self.topic}: column {name!r} was not read (read: {', '.join(self.fields)})") from None


def read_columns(
    path: str | os.PathLike[str] | BagInfo, spec: Mapping[str, Iterable[str] | None]
) -> dict[str, Columns]:
    """Fields of whole topics as numpy arrays, decoded from the CDR bytes without a message
    object per message (messages of an unusual layout, e.g. big-endian, through rosbags).

    Parameters
    ----------
    path : str, PathLike or BagInfo
        The bag (see :func:`open_bag`).
    spec : mapping of str to iterable of str or None
        Topic (as for :meth:`BagInfo.resolve_topic`) to the fields wanted, None for all of
        its type's. Per type:

        - ``geometry_msgs/msg/PoseStamped``: ``stamp`` (N,) int64 ns, ``frame_id`` (N,)
          object (str), ``position`` (N, 3) m, ``orientation`` (N, 4) (w, x, y, z);
        - ``geometry_msgs/msg/WrenchStamped``: ``stamp``, ``frame_id``, ``force`` (N, 3) N,
          ``torque`` (N, 3) N m;
        - ``rosgraph_msgs/msg/Clock``: ``clock`` (N,) int64 ns;
        - ``sensor_msgs/msg/JointState``: ``stamp``, ``frame_id``, ``position`` (N, J) in
          the messages' joint order (names not compared; J must not vary).

        Stamps are ``sec * 10**9 + nanosec``.

    Returns
    -------
    dict of str to Columns
        Keyed by the requested names; rows in the order :func:`read_topics` gives.

    Raises
    ------
    MissingTopicError
        Naming the first requested topic the bag lacks.
    ValueError
        If a topic's type has no columnar decoder or lacks a field, or a JointState topic's
        joint count varies.
    CorruptBagError
        As :func:`read_topics`.
    """
    info = path if isinstance(path, BagInfo) else open_bag(path)
    names = {t: info.resolve_topic(t) for t in spec}
    for t, name in names.items():
        try:
            check_fields(info.topics[name].msgtype, spec[t])
        except ValueError as exc:
            raise ValueError(f"{info.path}: topic {name}: {exc}") from None
    raw = _read_raw(info, set(names.values()))
    store: Typestore | None = None  # built only if a message needs rosbags

    def deserializer(name: str, msgtype: str, msgs: Messages) -> Callable[[int], Any]:
        def deserialize(i: int) -> Any:
            nonlocal store
            if store is None:
                store = typestore_for(info)
            return _deserialize(store, info, name, msgtype, int(msgs.log_time[i]), msgs.data(i))

        return deserialize

    out: dict[str, Columns] = {}
    for t, name in names.items():
        msgs = raw[name]
        msgtype = info.topics[name].msgtype
        try:
            fields = decode_columns(msgtype, msgs.buffer, msgs.start, msgs.size, spec[t],
                                    deserializer(name, msgtype, msgs))
        except CorruptBagError:
            raise
        except ValueError as exc:  # a JointState's joint count varies
            raise ValueError(f"{info.path}: topic {name}: {exc}") from None
        out[t] = Columns(name, msgtype, msgs.log_time.astype(np.int64), fields)
    return out


__all__ = [
    "header_stamp_ns",
    "BagInfo",
    "BagMessage",
    "Columns",
    "CorruptBagError",
    "IncompleteBagError",
    "MissingTopicError",
    "TopicInfo",
    "iter_messages",
    "iter_raw",
    "open_bag",
    "read_columns",
    "read_topics",
    "typestore_for",
]
