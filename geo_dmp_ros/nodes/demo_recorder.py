"""demo_recorder: record demonstrations into rosbag2 bags (MCAP storage), one bag per demonstration.

Subscribes to the configured topics as soon as it starts (so DDS matching is done before a
demonstration begins) with raw, serialized messages, which go into the bag without being
deserialized. The subscriptions are not served by the executor: an intake thread takes every
waiting message of every topic each ``5 ms`` (``take_message`` on the raw handle). That avoids
the executor's per-callback overhead: under three 1 kHz streams the recorder measured about
19 % of a core this way against about 68 % with one executor callback per message. The DDS
history (``qos_depth``) buffers between takes. Taken messages go through an in-memory queue to
a writer thread, so a disk that stalls (writeback throttling on a busy machine) delays writing
but never stops the takes. Messages received while no demonstration is being recorded are dropped,
except the last one of each latched topic (below).

Latched topics (every publisher offers transient local: the surface marker, the planned path)
are subscribed transient local, and reliable when every publisher is (a best-effort reader gets
no history), whatever ``reliability`` says, so the recorder receives their message even when it
starts after it was published; a publisher that is not transient local (or not reliable) makes
the subscription fall back. The recorder keeps the last message of each latched topic and, as
rosbag2 does, writes it at the start of every new bag (stamped with the bag's start time; its
publish time kept), since such a message comes once, usually before any bag starts.

Services (std_srvs/Trigger)
    ``~/start``  open a new bag ``<output_dir>/<prefix>_<YYYYmmdd-HHMMSS>[_k]``; the response
                 message is the bag's absolute path.
    ``~/stop``   close it; the message is ``<path> closed: <topic> <count>, ...``.
    ``~/status`` what the open bag holds so far and how many publishers each subscription has
                 matched: ``<path>: <topic> <count> (<n> publishers), ...`` (a best-effort
                 sample from a publisher not yet matched on the recorder's side is lost).

Parameters
    ``topics`` (string[], default joint_states, ft_sensor/wrench, tool_pose): each ``name`` or
        ``name:pkg/msg/Type``; a name without type uses the topic contract's type when it has
        one, else the type is discovered from the ROS graph.
    ``output_dir`` (string, default ``recordings``, relative to the working directory),
    ``prefix`` (string, default ``demo``).
    ``chunk_period`` (double s, 0.01-0.5, default 0.25): the bag's open chunk is written out
        at least this often, bounding what a SIGKILL loses.
    ``compression`` (``zstd`` | ``lz4`` | ``none``, default zstd): MCAP chunk compression.
    ``qos_depth`` (int 1-100000, default 1000): subscription history depth, the buffer that
        absorbs scheduling hiccups.
    ``reliability`` (``auto`` | ``best_effort`` | ``reliable``, default auto): ``auto``
        subscribes once a publisher is seen, reliable when every publisher offers reliable
        (lost samples are then resent) and best effort otherwise, and falls back to best
        effort if a best-effort publisher joins later (a reliable subscription would silently
        not match it). ``best_effort`` matches every publisher from the start.
    ``autostart`` (bool, default false): start recording a bag at once.

SIGINT and SIGTERM close the open bag completely (metadata.yaml written) before exiting: the
signal only wakes the executor, which then leaves ``spin`` between two callbacks, so a signal
never lands in the middle of a write.
"""
from __future__ import annotations

import collections
import importlib
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from rcl_interfaces.msg import ParameterDescriptor, ParameterType, FloatingPointRange, IntegerRange
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from std_srvs.srv import Trigger

from ..io.bag_writer import BagWriter
from .intake import IntakeGroup
from .qos import keep_last
from .realtime import promoted
from .runner import run_node
from .signals import leave_spin_on

#: Types of the topic contract (DESIGN.md), used when a configured topic names no type.
KNOWN_TYPES = {
    "joint_states": "sensor_msgs/msg/JointState",
    "ft_sensor/wrench": "geometry_msgs/msg/WrenchStamped",
    "tool_pose": "geometry_msgs/msg/PoseStamped",
    "sim/tool_pose": "geometry_msgs/msg/PoseStamped",
    "joint_commands": "sensor_msgs/msg/JointState",
    "grind/desired_pose": "geometry_msgs/msg/PoseStamped",
    "grind/desired_wrench": "geometry_msgs/msg/WrenchStamped",
    "grind/reference_path": "nav_msgs/msg/Path",
    "grind/tool_markers": "visualization_msgs/msg/MarkerArray",
    "surface/marker": "visualization_msgs/msg/Marker",
}
DEFAULT_TOPICS = ["joint_states", "ft_sensor/wrench", "tool_pose"]
#: Period of the intake thread, seconds (the DDS history must hold this much of each stream).
POLL_PERIOD = 0.005
#: Taken but unwritten data beyond this (a disk stalled for minutes) is dropped and counted.
MAX_QUEUED_BYTES = 512 * 1024 * 1024
#: Queued messages handed to the bag per write_many call (one lock acquisition each).
WRITE_BATCH = 512


def _take_waiting(sub: Any) -> list[tuple[bytes, dict[str, Any]]]:
    """Every message waiting on a raw subscription, with its rmw info, oldest first (one handle
    context for all of them: this runs for every message of every 1 kHz stream)."""
    out: list[tuple[bytes, dict[str, Any]]] = []
    handle, msg_type = sub.handle, sub.msg_type
    take = handle.take_message
    with handle:
        while (taken := take(msg_type, True)) is not None:
            out.append(taken)
    return out


def _stamps(info: dict[str, Any]) -> tuple[int, int, int]:
    """(receive time ns, source time ns, publisher sequence) of a taken message's rmw info; the
    receive time is now if the middleware gave none, the source time the receive time."""
    recv = info.get("received_timestamp") or time.time_ns()
    return recv, info.get("source_timestamp") or recv, info.get("publication_sequence_number") or 0


def message_class(type_name: str) -> Any:
    """The Python message class of ``pkg/msg/Type``.

    Raises
    ------
    ValueError
        If the name is malformed or the package is not installed.
    """
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise ValueError(f"message type must look like pkg/msg/Type, got {type_name!r}")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError):
        raise ValueError(f"message type {type_name} is not installed") from None


def _qos_time(d: Duration) -> QosTime:
    ns = int(d.nanoseconds)
    return QosTime(ns // 10**9, ns % 10**9)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile as rosbags' Qos (what rosbag2 stores as ``offered_qos_profiles``)."""

    def pick(enum: Any, value: Any) -> Any:
        try:
            return enum[value.name]
        except (KeyError, AttributeError):
            return enum.UNKNOWN

    return Qos(
        pick(QosHistory, profile.history),
        int(profile.depth),
        pick(QosReliability, profile.reliability),
        pick(QosDurability, profile.durability),
        _qos_time(profile.deadline),
        _qos_time(profile.lifespan),
        pick(QosLiveliness, profile.liveliness),
        _qos_time(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


@dataclass
class _Stream:
    """One configured topic: its subscription and, while recording, its bag channel."""

    name: str  # as configured (relative names stay relative)
    msgtype: str | None
    resolved: str = ""
    channel: int | None = None
    subscription: Any = None
    reliable: bool = False  # QoS of the current subscription
    latched: bool = False  # transient local subscription: every publisher offers transient local
    publishers: int = -1  # publishers on the graph when its QoS was last decided
    #: Latched: the last message received (data, received ns, source ns, publication sequence).
    last: tuple[bytes, int, int, int] | None = None
    replayed: Any = None  # the bag ``last`` was last written into at its start


class DemoRecorder(Node):
    """Records the configured topics into one bag per demonstration (see module docstring)."""

    def __init__(self) -> None:
        super().__init__("demo_recorder")
        self.declare_parameter(
            "topics", DEFAULT_TOPICS,
            ParameterDescriptor(type=ParameterType.PARAMETER_STRING_ARRAY, description="name or name:pkg/msg/Type"),
        )
        self.declare_parameter("output_dir", "recordings")
        self.declare_parameter("prefix", "demo")
        self.declare_parameter(
            "chunk_period", 0.25,
            ParameterDescriptor(floating_point_range=[FloatingPointRange(from_value=0.01, to_value=0.5)]),
        )
        self.declare_parameter("compression", "zstd", ParameterDescriptor(additional_constraints="zstd|lz4|none"))
        self.declare_parameter(
            "qos_depth", 1000, ParameterDescriptor(integer_range=[IntegerRange(from_value=1, to_value=100000)])
        )
        self.declare_parameter(
            "reliability", "auto", ParameterDescriptor(additional_constraints="auto|best_effort|reliable")
        )
        self.declare_parameter("autostart", False)
        self.declare_parameter(
            "thread_priority", 40, ParameterDescriptor(
                description="SCHED_FIFO priority of the intake (and, 2 below, the process's other threads) where "
                            "permitted; 0 = normal scheduling", integer_range=[IntegerRange(from_value=0, to_value=99)]))

        self._compression = self._choice("compression", ("zstd", "lz4", "none"))
        self._reliability = self._choice("reliability", ("auto", "best_effort", "reliable"))
        self._depth = int(self.get_parameter("qos_depth").value)
        self._chunk_period = float(self.get_parameter("chunk_period").value)
        # _lock guards the writer and the streams' channels (writer thread, services, discovery);
        # _take_lock the takes (intake thread, stop). Taken messages wait in _queue, so a slow
        # disk delays writing but never taking.
        self._lock = threading.Lock()
        self._take_lock = threading.Lock()
        self._queue: collections.deque[tuple[BagWriter, int, bytes, int, int, int]] = collections.deque()
        # Bytes queued = in - out; one writer thread per counter, so no update is lost.
        self._bytes_in = 0
        self._bytes_out = 0
        self._overflow = 0
        self._writer: BagWriter | None = None
        self._start_ns = 0
        self._intake_group = IntakeGroup()
        self._streams = [self._parse_topic(t) for t in self.get_parameter("topics").value]
        if not self._streams:
            raise ValueError("parameter topics: no topic to record")
        for s in self._streams:
            if s.msgtype is not None and self._reliability != "auto":
                self._subscribe(s, self._reliability == "reliable")

        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/stop", self._on_stop)
        self.create_service(Trigger, "~/status", self._on_status)
        # Subscribes topics whose type or publishers are not known yet, adapts auto QoS; also
        # bounds how long a signal waits for the executor (below).
        self.create_timer(0.1, self._discover)

        # A signal only wakes the executor; the guard condition's callback then leaves spin().
        leave_spin_on(self, signal.SIGINT, signal.SIGTERM)

        self._stop_intake = threading.Event()
        self._have_data = threading.Event()
        self._intake = threading.Thread(target=self._intake_loop, name="recorder_intake", daemon=True)
        self._writing = threading.Thread(target=self._writer_loop, name="recorder_writer", daemon=True)
        self._intake.start()
        self._writing.start()
        self.get_logger().info(
            f"recording ({self._reliability} QoS) "
            + ", ".join(f"{s.name} [{s.msgtype or 'type from graph'}]" for s in self._streams)
            + f" into {Path(str(self.get_parameter('output_dir').value)).resolve()}"
        )
        if self.get_parameter("autostart").value:
            ok, message = self.start_bag()
            self._log(ok, f"start: {message}")

    # -- setup --------------------------------------------------------------------------------

    def _choice(self, name: str, allowed: Sequence[str]) -> str:
        value = str(self.get_parameter(name).value)
        if value not in allowed:
            raise ValueError(f"parameter {name}: {value!r} is not one of {', '.join(allowed)}")
        return value

    def _parse_topic(self, entry: str) -> _Stream:
        name, _, msgtype = entry.strip().partition(":")
        name, msgtype = name.strip(), msgtype.strip()
        if not name:
            raise ValueError(f"parameter topics: empty topic name in {entry!r}")
        if msgtype:
            message_class(msgtype)  # fail now, not at the first message
            return _Stream(name, msgtype)
        return _Stream(name, KNOWN_TYPES.get(name.lstrip("/")))

    def _subscribe(self, s: _Stream, reliable: bool, latched: bool = False) -> None:
        """(Re)subscribe ``s`` (transient local if ``latched``); an old subscription is replaced
        only once the new one exists."""
        assert s.msgtype is not None
        qos = keep_last(self._depth, reliable=reliable, latched=latched)
        sub = self.create_subscription(
            message_class(s.msgtype), s.name, lambda _msg: None, qos, callback_group=self._intake_group, raw=True
        )
        with self._take_lock, self._lock:
            old, s.subscription = s.subscription, sub
            s.resolved = sub.topic_name
            s.reliable = reliable
            if not latched:
                s.last = None  # no longer a latched topic: nothing to repeat in the next bags
            s.latched = latched
        if old is not None:
            self.destroy_subscription(old)

    def _wanted_qos(self, name: str) -> tuple[bool, bool] | None:
        """(reliable, latched) for the publishers of ``name`` now; None when none is seen.

        Latched: every publisher offers transient local. Reliable: as ``reliability`` says
        (auto: every publisher reliable), and for a latched topic whose publishers are all
        reliable always (a best-effort reader is sent no history)."""
        pubs = self.get_publishers_info_by_topic(name)
        if not pubs:
            return None
        all_reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in pubs)
        latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in pubs)
        if self._reliability == "auto":
            reliable = all_reliable
        else:
            reliable = self._reliability == "reliable" or (latched and all_reliable)
        return reliable, latched

    def _adapt(self, s: _Stream) -> None:
        """Re-subscribe ``s`` when its publishers need other QoS: best effort once a best-effort
        publisher joins a reliable subscription (auto, or a latched topic), volatile once a
        volatile one joins a transient-local subscription, transient local (and reliable when
        they are) once every publisher offers it."""
        auto = self._reliability == "auto"
        n = self.count_publishers(s.resolved)
        # Checked every time where a joining publisher may not match (as before: auto reliable),
        # else only when the publisher count changes (cheap on the 1 kHz streams).
        if not ((auto and s.reliable) or s.latched) and n == s.publishers:
            return
        s.publishers = n
        wanted = self._wanted_qos(s.resolved)
        if wanted is None:
            return
        reliable, latched = wanted
        if latched != s.latched:
            if latched:
                self.get_logger().info(f"{s.resolved}: every publisher is transient local; subscribing transient "
                                       f"local ({'reliable' if reliable else 'best effort'}) to record it in every bag")
            else:
                self.get_logger().warning(f"{s.resolved}: a volatile publisher appeared; subscribing volatile")
            self._subscribe(s, reliable, latched)
        elif s.reliable and not reliable:
            self.get_logger().warning(f"{s.resolved}: a best-effort publisher appeared; subscribing best effort")
            self._subscribe(s, False, latched)

    def _discover(self) -> None:
        auto = self._reliability == "auto"
        for s in [s for s in self._streams if s.subscription is not None]:
            self._adapt(s)
        pending = [s for s in self._streams if s.subscription is None]
        if not pending:
            return
        graph = dict(self.get_topic_names_and_types()) if any(s.msgtype is None for s in pending) else {}
        for s in pending:
            name = self.resolve_topic_name(s.name)
            if s.msgtype is None:
                types = graph.get(name, [])
                if len(types) > 1:
                    self.get_logger().warning(f"{name}: several types on the graph ({types}); give one as name:type")
                if len(types) != 1:
                    continue
                s.msgtype = types[0]
            wanted = self._wanted_qos(name)
            if wanted is None and auto:
                continue  # no publisher yet: its QoS decides ours
            reliable, latched = wanted if wanted is not None else (self._reliability == "reliable", False)
            try:
                self._subscribe(s, reliable, latched)
            except ValueError as exc:
                self.get_logger().error(f"{name}: cannot record: {exc}")
                with self._take_lock, self._lock:
                    self._streams.remove(s)
                continue
            s.publishers = self.count_publishers(name)
            self.get_logger().info(f"{name}: subscribed [{s.msgtype}, {'reliable' if reliable else 'best effort'}"
                                   + (", transient local]" if latched else "]"))
            with self._lock:
                if self._writer is not None:
                    self._add_channel(self._writer, s)

    # -- recording ----------------------------------------------------------------------------

    def _intake_loop(self) -> None:
        # Real-time priority, below the cell's control loops: at normal priority, in geo-dmp bench
        # cell on a loaded machine, the recorder lost bursts of 41-277 messages of every topic at
        # once (clock included) in 4 of 5 runs, while another subscriber received them all.
        with promoted(int(self.get_parameter("thread_priority").value), self.get_logger().warning, "the intake"):
            while not self._stop_intake.wait(POLL_PERIOD):
                try:
                    self._take_all()
                except Exception as exc:  # never let the intake die silently: log and keep going
                    self.get_logger().error(f"intake: {type(exc).__name__}: {exc}")

    def _writer_loop(self) -> None:
        while not self._stop_intake.is_set():
            self._have_data.wait(self._chunk_period / 2)
            self._have_data.clear()
            try:
                with self._lock:
                    self._write_queued()
            except Exception as exc:
                self.get_logger().error(f"writer: {type(exc).__name__}: {exc}")

    def _take_all(self) -> None:
        """Take every waiting message of every topic into the queue (recording) or drop it (idle;
        a latched topic's last message is kept, and written at the start of the next bag).

        Taking never waits for the disk: a slow write (writeback throttling on a busy machine)
        would otherwise stop the takes and let the DDS history overflow.
        """
        with self._take_lock:
            writer = self._writer  # set after the channels on start, cleared before them on stop
            queued = 0
            for s in self._streams:
                sub, channel = s.subscription, s.channel
                if sub is None:
                    continue
                recording = writer is not None and channel is not None
                latched = s.latched
                taken = _take_waiting(sub)
                if not (recording or latched):
                    continue  # not recording: dropped
                if not latched:  # a stream while recording: the common case, every 1 kHz message
                    start_ns = self._start_ns
                    for data, info in taken:
                        recv, src, seq = _stamps(info)
                        if recv >= start_ns:  # else it waited in the DDS history from before the start
                            queued += self._enqueue(writer, channel, data, recv, src, seq)
                    continue
                # A latched topic's state at the bag's start: its last message, written with the
                # bag's start time once per bag (before the topic's first message in the bag).
                replay = None
                if recording and s.replayed is not writer:
                    s.replayed, replay = writer, s.last
                for data, info in taken:
                    recv, src, seq = _stamps(info)
                    last = s.last
                    if last is not None and last[2] == src and last[3] == seq and last[0] == data:
                        continue  # the same sample again (the history of a new subscription)
                    s.last = (data, recv, src, seq)
                    if not recording:
                        continue  # not recording: only kept
                    if recv < self._start_ns:
                        replay = s.last  # newer than the one kept: the state at the start
                        continue  # waited in the DDS history from before the demonstration started
                    if replay is not None:
                        queued += self._enqueue(writer, channel, replay[0], self._start_ns, replay[2], replay[3])
                        replay = None
                    queued += self._enqueue(writer, channel, data, recv, src, seq)
                if replay is not None:
                    queued += self._enqueue(writer, channel, replay[0], self._start_ns, replay[2], replay[3])
            if queued:
                self._have_data.set()

    def _enqueue(self, writer: BagWriter, channel: int, data: bytes, recv: int, src: int, seq: int) -> int:
        """Queue one message for the writer thread (caller holds ``self._take_lock``); 1 if queued."""
        if self._bytes_in - self._bytes_out > MAX_QUEUED_BYTES:
            self._overflow += 1  # the disk has stalled for long: count, never block
            return 0
        self._queue.append((writer, channel, data, recv, src, seq))
        self._bytes_in += len(data)
        return 1

    def _write_queued(self) -> None:
        """Write the queued messages of the open bag (caller holds ``self._lock``), up to
        ``WRITE_BATCH`` per :meth:`BagWriter.write_many` call."""
        current = self._writer
        queue = self._queue
        while queue:
            batch = []
            size = 0
            while queue and len(batch) < WRITE_BATCH:
                item = queue.popleft()  # (writer, channel, data, recv, src, seq)
                size += len(item[2])
                if item[0] is current:
                    batch.append(item[1:])
                # else: taken just after its bag was closed
            self._bytes_out += size
            if not batch:
                continue
            try:
                current.write_many(batch)
            except (OSError, ValueError) as exc:
                # Disk full or similar: keep what was written (write_many keeps the messages before
                # a bad one), stop instead of failing per message.
                self.get_logger().error(f"writing {current.path} failed ({exc}); closing the bag")
                self._close_locked()
                return
        if current is not None:
            current.flush_if_due()

    def _add_channel(self, writer: BagWriter, s: _Stream) -> None:
        assert s.msgtype is not None
        offered = [to_bag_qos(p.qos_profile) for p in self.get_publishers_info_by_topic(s.resolved)]
        s.channel = writer.add_topic(s.resolved, s.msgtype, offered_qos=offered)

    def _new_bag_path(self) -> Path:
        out = Path(str(self.get_parameter("output_dir").value)).expanduser().resolve()
        stem = f"{self.get_parameter('prefix').value}_{time.strftime('%Y%m%d-%H%M%S')}"
        path, k = out / stem, 1
        while path.exists():
            path, k = out / f"{stem}_{k}", k + 1
        return path

    def start_bag(self) -> tuple[bool, str]:
        """Open a new bag and record into it; returns (success, absolute path or reason)."""
        with self._lock:
            if self._writer is not None:
                return False, f"already recording to {self._writer.path}"
            try:
                path = self._new_bag_path()
                writer = BagWriter(path, chunk_period=self._chunk_period, compression=self._compression,
                                   custom_data={"recorded_by": self.get_fully_qualified_name()})
                for s in self._streams:
                    if s.subscription is not None:
                        self._add_channel(writer, s)
            except (OSError, ValueError) as exc:
                return False, f"cannot open a bag: {exc}"
            self._start_ns = time.time_ns()
            self._writer = writer
            return True, str(path)

    def stop_bag(self) -> tuple[bool, str]:
        """Close the open bag; returns (success, ``<path> closed: <topic> <count>, ...`` or reason)."""
        self._take_all()  # what was received before the stop request belongs to the demonstration
        with self._lock:
            self._write_queued()
            return self._close_locked()

    def _close_locked(self) -> tuple[bool, str]:
        writer, self._writer = self._writer, None
        if writer is None:
            return False, "not recording"
        for s in self._streams:
            s.channel = None
        summary = writer.close()
        counts = ", ".join(f"{k} {v}" for k, v in summary.counts.items())
        lost, self._overflow = self._overflow, 0
        if lost:
            self.get_logger().error(f"{summary.path}: {lost} messages dropped while the disk stalled")
        return True, f"{summary.path} closed: {counts}" + (f"; {lost} dropped (disk stalled)" if lost else "")

    def _on_start(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        resp.success, resp.message = self.start_bag()
        self._log(resp.success, f"start: {resp.message}")
        return resp

    def _on_stop(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        resp.success, resp.message = self.stop_bag()
        self._log(resp.success, f"stop: {resp.message}")
        return resp

    def _on_status(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        """What the open bag holds so far: ``<path>: <topic> <count> (<n> publishers), ...`` (after
        taking what has arrived; ``n`` matched on the recorder's side); success false when not
        recording."""
        self._take_all()
        with self._take_lock:
            matched = {s.resolved: s.subscription.get_publisher_count()
                       for s in self._streams if s.subscription is not None}
        with self._lock:
            self._write_queued()
            writer = self._writer
            if writer is None:
                resp.success, resp.message = False, "not recording"
            else:
                resp.success = True
                resp.message = f"{writer.path}: " + ", ".join(
                    f"{k} {v} ({matched.get(k, 0)} publishers)" for k, v in writer.counts.items())
        return resp

    def _log(self, ok: bool, message: str) -> None:
        # rclpy fixes a log call site's severity at its first call: one call site per severity.
        if ok:
            self.get_logger().info(message)
        else:
            self.get_logger().warning(message)

    def destroy_node(self) -> None:
        """Stop the intake, close an open bag completely (metadata written), destroy the node."""
        self._stop_intake.set()
        self._have_data.set()
        self._intake.join(timeout=5.0)
        self._writing.join(timeout=30.0)
        if self._writer is not None:
            ok, message = self.stop_bag()
            print(f"[demo_recorder] {message}", flush=True)  # the ROS logger may be shut down already
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``demo_recorder``."""
    try:
        return run_node(DemoRecorder, args)
    except ValueError as exc:  # a bad parameter: one line, not a traceback
        print(f"demo_recorder: error: {exc}", flush=True)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
