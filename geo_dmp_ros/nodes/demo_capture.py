"""Live demonstrations for the encoder: buffer ``tool_pose`` and ``ft_sensor/wrench`` between a
start and a stop, then cut the recording into passes where the tool pressed.

The same data a ``demo_recorder`` bag holds, taken straight off the wire (a live craftsman, or a
``bag_player`` replaying recorded bags, as live data), turned into
:class:`~geo_dmp_ros.core.demonstration.Demonstration` objects the way
:func:`~geo_dmp_ros.io.bag_demo.read_demo_bag` turns a bag into one: header stamps when every
stamp is set and none goes backwards, else receive times; fn = -force.z interpolated onto the
pose times.

The two 1 kHz streams are not executor callbacks (0.3-0.45 ms of Python each here: 2,000 a second
took most of a core, and a busy machine made the encoder drop wrenches): their subscriptions sit
in an :class:`~.intake.IntakeGroup` with a deep history, and a 50 Hz timer takes what waits as raw
bytes and decodes only the fields used. The writers' sequence numbers count what was lost on
the way, and the stop says so.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node

from ..core.demonstration import Demonstration, stamps_usable
from . import cdr
from .intake import IntakeGroup, RawIntake
from .qos import best_effort

#: Best effort matches reliable and best-effort publishers alike; the history holds what comes
#: between two takes, and more: 5 s of a 1 kHz wrench rides out a process starved for seconds.
CAPTURE_QOS = best_effort(5000)
#: How often the waiting messages are taken, s.
TAKE_PERIOD_S = 0.02


@dataclass
class _Streams:
    pose_stamp: list[int] = field(default_factory=list)
    pose_recv: list[int] = field(default_factory=list)
    pose: list[tuple[float, ...]] = field(default_factory=list)
    wrench_stamp: list[int] = field(default_factory=list)
    wrench_recv: list[int] = field(default_factory=list)
    fn: list[float] = field(default_factory=list)
    other_frame: int = 0
    unreadable: int = 0
    lost: dict[str, int] = field(default_factory=dict)  # topic -> messages lost on the way
    last_seq: dict[str, int] = field(default_factory=dict)  # topic -> the writer's last sequence number

    def count_lost(self, topic: str, info: dict[str, Any]) -> None:
        """Count the messages lost before this one: a gap in its writer's sequence numbers (a
        number that does not follow on is taken as a new writer: a player started again)."""
        seq = info.get("publication_sequence_number")
        if not isinstance(seq, int) or seq <= 0:
            return
        last = self.last_seq.get(topic)
        if last is not None and seq > last + 1:
            self.lost[topic] = self.lost.get(topic, 0) + seq - last - 1
        self.last_seq[topic] = seq


class DemoCapture:
    """Subscribes only while capturing.

    Parameters
    ----------
    node : rclpy.node.Node
        The node the subscriptions are created on; its executor must spin.
    pose_topic, wrench_topic : str
        geometry_msgs/PoseStamped (world frame) and geometry_msgs/WrenchStamped (tool frame).
    frame_id : str
        Frame the poses must be in; poses in another frame are counted and left out.
    """

    def __init__(self, node: Node, pose_topic: str, wrench_topic: str, frame_id: str) -> None:
        self._node = node
        self._topics = (pose_topic, wrench_topic)
        self._frame_id = frame_id
        self._intakes: list[RawIntake] = []
        self._timer = None
        self._streams = _Streams()
        self._t_start = 0.0

    @property
    def running(self) -> bool:
        """True between :meth:`start` and :meth:`stop`."""
        return bool(self._intakes)

    def start(self) -> str:
        """Subscribe and start buffering; returns what is being captured.

        Raises
        ------
        RuntimeError
            If a capture is already running.
        """
        if self.running:
            raise RuntimeError("a capture is already running: ~/capture_stop it first")
        self._streams = _Streams()
        node, group = self._node, IntakeGroup()
        self._intakes = [RawIntake(node, PoseStamped, self._topics[0], CAPTURE_QOS, group),
                         RawIntake(node, WrenchStamped, self._topics[1], CAPTURE_QOS, group)]
        self._timer = node.create_timer(TAKE_PERIOD_S, self._take)
        self._t_start = time.monotonic()
        return f"capturing {self._topics[0]} and {self._topics[1]}"

    def stop(self) -> tuple[list[Demonstration], str]:
        """Unsubscribe and cut the buffered streams into passes.

        Returns
        -------
        passes : list of Demonstration
            As :meth:`Demonstration.passes` cuts them (the passes a bag of the same data
            gives).
        summary : str
            Samples, seconds, messages lost on the way and passes, for the service answer.

        Raises
        ------
        RuntimeError
            If no capture is running.
        ValueError
            If the streams hold no pass (nothing received, too few samples, no contact); the
            message says which.
        """
        if not self.running:
            raise RuntimeError("no capture is running: ~/capture_start first")
        self._node.destroy_timer(self._timer)
        self._take()
        for intake in self._intakes:
            self._node.destroy_subscription(intake.subscription)
        self._intakes, self._timer = [], None
        s = self._streams
        seconds = time.monotonic() - self._t_start
        lost = ", ".join(f"{n} {topic}" for topic, n in s.lost.items())
        got = (f"{len(s.pose)} {self._topics[0]} and {len(s.fn)} {self._topics[1]} messages in {seconds:.1f} s"
               + f" ({lost or 'none'} lost on the way)"
               + (f" ({s.other_frame} poses not in {self._frame_id!r} left out)" if s.other_frame else "")
               + (f" ({s.unreadable} unreadable messages left out)" if s.unreadable else ""))
        if not s.pose or not s.fn:
            raise ValueError(f"nothing to encode: {got}")
        header = stamps_usable(s.pose_stamp) and stamps_usable(s.wrench_stamp)
        tp, tw = (s.pose_stamp, s.wrench_stamp) if header else (s.pose_recv, s.wrench_recv)
        arr = np.array(s.pose)
        try:
            passes = Demonstration.from_streams(tp, arr[:, 0:3], arr[:, 3:7], tw, s.fn).passes()
        except ValueError as exc:
            raise ValueError(f"{got}: {exc}") from None
        times = "header" if header else "receive"
        return passes, f"{len(passes)} passes from {got} ({times} times)"

    def _take(self) -> None:
        """Take and decode every waiting message (the timer's callback, and once at the stop)."""
        if not self._intakes:
            return
        s = self._streams
        poses, wrenches = self._intakes
        for data, info in poses.drain_info():
            s.count_lost(self._topics[0], info)
            try:
                sec, nsec, frame, (px, py, pz, qx, qy, qz, qw) = cdr.read_pose(data)
            except ValueError:
                s.unreadable += 1
                continue
            if frame and frame != self._frame_id:
                s.other_frame += 1
                continue
            s.pose_stamp.append(sec * 1_000_000_000 + nsec)
            s.pose_recv.append(int(info.get("received_timestamp") or time.time_ns()))
            s.pose.append((px, py, pz, qw, qx, qy, qz))
        for data, info in wrenches.drain_info():
            s.count_lost(self._topics[1], info)
            try:
                sec, nsec, _frame, (_fx, _fy, fz, _tx, _ty, _tz) = cdr.read_wrench(data)
            except ValueError:
                s.unreadable += 1
                continue
            s.wrench_stamp.append(sec * 1_000_000_000 + nsec)
            s.wrench_recv.append(int(info.get("received_timestamp") or time.time_ns()))
            s.fn.append(-fz)
