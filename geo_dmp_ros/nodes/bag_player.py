"""bag_player: publish a bag's topics with the recorded types and timing, as live data.

Messages go out serialized exactly as recorded (no deserialization), from a playback thread
that sleeps to absolute deadlines: message k is published at ``t_start + (log_time_k -
log_time_0) / rate``, so the recorded receive-time spacing is kept (scaled by ``rate``) and a
late message is published at once rather than shifting everything after it.

Services (std_srvs/Trigger)
    ``~/play``  start playback (refused while playing); the message names the bag, the message
                count and the rate.

Parameters
    ``bag`` (string, required): bag folder or lone ``.mcap``. May be changed at run time; a bag
        that does not open is refused with the reason and the previous one kept.
    ``rate`` (double 0.01-100, default 1.0): time scale (2.0 plays twice as fast).
    ``topics`` (string[], default all): only these topics.
    ``loop`` (bool, default false): start over at the end.
    ``start_paused`` (bool, default false): wait for ``~/play`` instead of playing at once.
    ``qos_depth`` (int 1-100000, default 1000): publisher history depth.
    ``reliability`` (``recorded`` | ``reliable`` | ``best_effort``, default recorded: as the
        recorded publishers offered, reliable when the bag does not say).
    ``exit_when_done`` (bool, default false): leave (exit code 0) one second after the end.
    ``wait_for_subscribers`` (int 0-100, default 0): before playing, wait until every played
        topic has this many matched subscriptions (at most :data:`SUBSCRIBER_WAIT_S`, then play
        with a warning), so a freshly started player does not send its first messages before
        discovery has connected the nodes it plays to.
    ``restamp`` (bool, default false): shift the header stamps of messages that start with a
        ``std_msgs/Header`` to the playback time (``now + (stamp - first log time) / rate``), so
        nodes that refuse stale stamps take the replay as live data. The stamp is patched in the
        serialized bytes; nothing else changes.

Topics are published under the bag's (absolute) names; remap them with ``--ros-args -r
/tool_pose:=/replay/tool_pose``.
"""
from __future__ import annotations

import signal
import struct
import threading
import time
from pathlib import Path
from typing import Any, Sequence

import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from ..io.bag_reader import BagInfo, TopicInfo, iter_raw, open_bag
from .demo_recorder import message_class
from .parameters import Pending
from .qos import keep_last
from .runner import run_node
from .signals import keep_waking, leave_spin_on


def recorded_qos(topic: TopicInfo, depth: int, reliability: str) -> QoSProfile:
    """Publisher QoS for a recorded topic: reliability and durability as recorded, if known."""
    rel, dur = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE
    if reliability == "best_effort":
        rel = ReliabilityPolicy.BEST_EFFORT
    elif reliability == "recorded" and topic.offered_qos:
        try:
            profiles = yaml.safe_load(topic.offered_qos) or []
            first = profiles[0] if isinstance(profiles, list) and profiles else {}
        except yaml.YAMLError:
            first = {}
        if str(first.get("reliability", "")).lower() in ("best_effort", "2"):
            rel = ReliabilityPolicy.BEST_EFFORT
        if str(first.get("durability", "")).lower() in ("transient_local", "1"):
            dur = DurabilityPolicy.TRANSIENT_LOCAL
    return keep_last(depth, reliable=rel == ReliabilityPolicy.RELIABLE, latched=dur == DurabilityPolicy.TRANSIENT_LOCAL)


def starts_with_header(msgdef: str) -> bool:
    """True if a ros2msg definition's first field is a ``std_msgs/Header``."""
    for line in msgdef.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            return line.split()[0] in ("std_msgs/Header", "std_msgs/msg/Header", "Header")
    return False


def restamped(data: bytes, t_bag0: int, t_new0: int, rate: float = 1.0) -> bytes:
    """CDR message with its leading header stamp moved to ``t_new0 + (stamp - t_bag0) / rate``.

    The stamp (int32 sec, uint32 nanosec) follows the 4-byte encapsulation header; its byte
    order is the encapsulation's (``00 01`` little endian, ``00 00`` big endian).
    """
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        return data
    fmt = "<iI" if data[1] == 1 else ">iI"
    sec, nsec = struct.unpack_from(fmt, data, 4)
    stamp = sec * 10**9 + nsec
    new = t_new0 + int((stamp - t_bag0) / rate)
    if new < 0:
        return data
    out = bytearray(data)
    struct.pack_into(fmt, out, 4, new // 10**9, new % 10**9)
    return bytes(out)


#: Longest wait for wait_for_subscribers, s.
SUBSCRIBER_WAIT_S = 30.0


class BagPlayer(Node):
    """Replays a bag (see module docstring)."""

    def __init__(self) -> None:
        super().__init__("bag_player")
        self.declare_parameter("bag", "")
        self.declare_parameter(
            "rate", 1.0, ParameterDescriptor(floating_point_range=[FloatingPointRange(from_value=0.01, to_value=100.0)])
        )
        self.declare_parameter("topics", Parameter.Type.STRING_ARRAY,
                               ParameterDescriptor(type=ParameterType.PARAMETER_STRING_ARRAY))
        self.declare_parameter("loop", False)
        self.declare_parameter("start_paused", False)
        self.declare_parameter(
            "qos_depth", 1000, ParameterDescriptor(integer_range=[IntegerRange(from_value=1, to_value=100000)])
        )
        self.declare_parameter(
            "reliability", "recorded", ParameterDescriptor(additional_constraints="recorded|reliable|best_effort")
        )
        self.declare_parameter("exit_when_done", False)
        self.declare_parameter(
            "wait_for_subscribers", 0, ParameterDescriptor(integer_range=[IntegerRange(from_value=0, to_value=100)])
        )
        self.declare_parameter("restamp", False)

        self._reliability = str(self.get_parameter("reliability").value)
        if self._reliability not in ("recorded", "reliable", "best_effort"):
            raise ValueError(f"parameter reliability: {self._reliability!r} is not one of recorded, reliable, best_effort")
        path = str(self.get_parameter("bag").value)
        if not path:
            raise ValueError("parameter bag: no bag given (--ros-args -p bag:=PATH)")
        self._lock = threading.Lock()
        self._topic_pubs: dict[str, Any] = {}
        self._info, self._selected = self._load(path, self._topic_filter())
        self._make_publishers()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._pending_bag: Pending[tuple[BagInfo, list[str]]] = Pending()  # opened on set, swapped in after
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)

        self.create_service(Trigger, "~/play", self._on_play)
        self._wake = leave_spin_on(self, signal.SIGINT, signal.SIGTERM)  # also left when done (exit_when_done)
        keep_waking(self)  # bounds how long a signal waits for the executor
        self.get_logger().info(
            f"{self._info.path}: {sum(self._info.topics[t].count for t in self._selected)} messages on "
            + ", ".join(self._selected) + f", {self._info.duration:.2f} s"
        )
        if not self.get_parameter("start_paused").value:
            self.play()

    # -- bag ----------------------------------------------------------------------------------

    def _topic_filter(self) -> list[str]:
        try:
            value = self.get_parameter("topics").value
        except ParameterUninitializedException:  # declared without default: all topics
            return []
        return list(value) if value else []

    def _load(self, path: str, topics: list[str]) -> tuple[BagInfo, list[str]]:
        info = open_bag(Path(path).expanduser())
        selected = [info.resolve_topic(t) for t in topics] if topics else sorted(info.topics)
        for name in selected:
            message_class(info.topics[name].msgtype)  # a type this machine cannot publish fails here
        return info, selected

    def _make_publishers(self) -> None:
        depth = int(self.get_parameter("qos_depth").value)
        for name in self._selected:
            if name not in self._topic_pubs:
                ti = self._info.topics[name]
                self._topic_pubs[name] = self.create_publisher(
                    message_class(ti.msgtype), name, recorded_qos(ti, depth, self._reliability)
                )

    def _bag_key(self, changes: dict[str, Any]) -> tuple[str, tuple[str, ...]]:
        """(bag, topics) with the values ``changes`` gives and the stored ones otherwise."""
        path = str(changes.get("bag", self.get_parameter("bag").value))
        topics = list(changes.get("topics", self._topic_filter()) or [])
        return path, tuple(topics)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a change of ``bag`` or ``topics`` (on-set): refused while playing, or if the
        bag does not open or lacks a topic. The opened bag waits in ``_pending_bag`` for
        :meth:`_on_parameters_set`, which swaps it in."""
        changes = {p.name: p.value for p in params}
        if "bag" not in changes and "topics" not in changes:
            return SetParametersResult(successful=True)
        if self.playing:
            return SetParametersResult(successful=False, reason="playing: wait for the end before changing the bag")
        key = self._bag_key(changes)
        try:
            self._pending_bag.put(key, self._load(key[0], list(key[1])))
        except (OSError, ValueError) as exc:
            self.get_logger().error(f"bag refused, keeping {self._info.path}: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        """Swap in the bag of a stored change (post-set) and make its publishers, under
        ``_lock``: :meth:`play` takes the bag and topics under the same lock, so a playback gets
        the old pair or the new one, never half of each. A playback that started since the on-set
        callback (which refuses while playing) keeps the bag it took; the new one plays at the
        next ``~/play``."""
        changed = {p.name: p.value for p in params}
        if "bag" not in changed and "topics" not in changed:
            return
        key = self._bag_key(changed)
        loaded = self._pending_bag.take(key)
        if loaded is None:  # not the bag the on-set callback opened: another set came between
            try:
                loaded = self._load(key[0], list(key[1]))
            except (OSError, ValueError) as exc:
                self.get_logger().error(f"bag {key[0]} stored but not opened, keeping {self._info.path}: {exc}")
                return
        info, selected = loaded
        with self._lock:
            self._info, self._selected = info, selected
            self._make_publishers()
        self.get_logger().info(f"next ~/play plays {info.path}")

    # -- playback -----------------------------------------------------------------------------

    @property
    def playing(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def play(self) -> tuple[bool, str]:
        """Start the playback thread; returns (success, description or reason)."""
        if self.playing:
            return False, f"already playing {self._info.path}"
        rate = float(self.get_parameter("rate").value)
        loop = bool(self.get_parameter("loop").value)
        with self._lock:
            info, selected = self._info, list(self._selected)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, args=(info, selected, rate, loop), name="bag_playback",
                                        daemon=True)
        self._thread.start()
        count = sum(info.topics[t].count for t in selected)
        return True, f"playing {info.path}: {count} messages at rate {rate:g}" + (", looping" if loop else "")

    def _wait_for_subscribers(self, topics: list[str]) -> None:
        """Block (the playback thread) until each topic's publisher has wait_for_subscribers
        matched subscriptions, stop is asked, or SUBSCRIBER_WAIT_S passes."""
        want = int(self.get_parameter("wait_for_subscribers").value)
        if want <= 0:
            return
        deadline = time.monotonic() + SUBSCRIBER_WAIT_S
        while not self._stop.is_set():
            short = [t for t in topics if self._topic_pubs[t].get_subscription_count() < want]
            if not short:
                return
            if time.monotonic() > deadline:
                self.get_logger().warning(f"playing although {', '.join(short)} has fewer than {want} subscribers "
                                          f"after {SUBSCRIBER_WAIT_S:g} s")
                return
            self._stop.wait(0.01)

    def _run(self, info: BagInfo, topics: list[str], rate: float, loop: bool) -> None:
        self._wait_for_subscribers(topics)
        try:
            while True:
                sent = self._play_once(info, topics, rate)
                if self._stop.is_set():
                    return
                self.get_logger().info(f"{info.path}: played {sent} messages")
                if not loop:
                    break
        except (OSError, ValueError) as exc:
            self.get_logger().error(f"playback stopped: {exc}")
            return
        if self.get_parameter("exit_when_done").value and not self._stop.wait(1.0):
            self._wake.trigger()

    def _play_once(self, info: BagInfo, topics: list[str], rate: float) -> int:
        t_bag0: int | None = None
        t_wall0 = 0.0
        t_epoch0 = 0
        sent = 0
        pubs = {t: self._topic_pubs[t] for t in topics}
        restamp = bool(self.get_parameter("restamp").value)
        stamped = {t for t in topics if starts_with_header(info.topics[t].msgdef)} if restamp else set()
        for msg in iter_raw(info, topics):
            if t_bag0 is None:
                t_bag0, t_wall0, t_epoch0 = msg.log_time_ns, time.monotonic(), time.time_ns()
            delay = t_wall0 + (msg.log_time_ns - t_bag0) * 1e-9 / rate - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                return sent
            if self._stop.is_set():
                return sent
            data = restamped(msg.data, t_bag0, t_epoch0, rate) if msg.topic in stamped else msg.data
            pubs[msg.topic].publish(data)
            sent += 1
        return sent

    def _on_play(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        resp.success, resp.message = self.play()
        if resp.success:
            self.get_logger().info(resp.message)
        else:
            self.get_logger().warning(resp.message)
        return resp

    def destroy_node(self) -> None:
        """Stop the playback thread, then destroy the node."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``bag_player``."""
    try:
        return run_node(BagPlayer, args)
    except (ValueError, FileNotFoundError) as exc:  # a bad bag or parameter: one line
        print(f"bag_player: error: {exc}", flush=True)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
