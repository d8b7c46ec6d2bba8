"""Live demonstrations for the encoder: buffer ``tool_pose`` and ``ft_sensor/wrench`` between a
start and a stop, then cut the recording into passes where the tool pressed.

The same data a ``demo_recorder`` bag holds, taken straight off the wire (a live craftsman, or a
``bag_player`` replaying recorded bags as live data), turned into
:class:`~geo_dmp_ros.core.demonstration.Demonstration` objects the way
:func:`~geo_dmp_ros.io.bag_demo.read_demo_bag` turns a bag into one: header stamps when every
stamp is set and none goes backwards, else receive times; fn = -force.z interpolated onto the
pose times.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node

from ..core.demonstration import Demonstration, stamps_usable
from .conversions import stamp_to_ns
from .qos import best_effort

#: Best effort matches reliable and best-effort publishers alike; a deep queue rides out an
#: executor busy for a moment (1 s of a 1 kHz wrench).
CAPTURE_QOS = best_effort(1000)


@dataclass
class _Streams:
    pose_stamp: list[int] = field(default_factory=list)
    pose_recv: list[int] = field(default_factory=list)
    pose: list[tuple[float, ...]] = field(default_factory=list)
    wrench_stamp: list[int] = field(default_factory=list)
    wrench_recv: list[int] = field(default_factory=list)
    fn: list[float] = field(default_factory=list)
    other_frame: int = 0


class DemoCapture:
    """Subscribes only while capturing (1 kHz deserialization costs a core's fifth otherwise).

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
        self._subs: list = []
        self._streams = _Streams()
        self._t_start = 0.0

    @property
    def running(self) -> bool:
        """True between :meth:`start` and :meth:`stop`."""
        return bool(self._subs)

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
        node = self._node
        self._subs = [node.create_subscription(PoseStamped, self._topics[0], self._on_pose, CAPTURE_QOS),
                      node.create_subscription(WrenchStamped, self._topics[1], self._on_wrench, CAPTURE_QOS)]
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
            Samples, seconds and passes, for the service answer.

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
        for sub in self._subs:
            self._node.destroy_subscription(sub)
        self._subs = []
        s = self._streams
        seconds = time.monotonic() - self._t_start
        got = (f"{len(s.pose)} {self._topics[0]} and {len(s.fn)} {self._topics[1]} messages in {seconds:.1f} s"
               + (f" ({s.other_frame} poses not in {self._frame_id!r} left out)" if s.other_frame else ""))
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

    def _on_pose(self, msg: PoseStamped) -> None:
        s = self._streams
        if msg.header.frame_id and msg.header.frame_id != self._frame_id:
            s.other_frame += 1
            return
        pp, o = msg.pose.position, msg.pose.orientation
        s.pose_stamp.append(stamp_to_ns(msg.header.stamp))
        s.pose_recv.append(time.time_ns())
        s.pose.append((pp.x, pp.y, pp.z, o.w, o.x, o.y, o.z))

    def _on_wrench(self, msg: WrenchStamped) -> None:
        s = self._streams
        s.wrench_stamp.append(stamp_to_ns(msg.header.stamp))
        s.wrench_recv.append(time.time_ns())
        s.fn.append(-msg.wrench.force.z)
