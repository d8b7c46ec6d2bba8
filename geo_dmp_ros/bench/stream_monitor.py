"""An rclpy probe for ``geo-dmp bench nodes``: drives a running dmp_stepper and records its stream.

The CLI imports it only when the bench runs (it is ROS). The probe runs in the *calling*
process: it waits for the stepper's skill, starts the pass, records
the receive time (``time.monotonic_ns``) and header stamp of every ``grind/desired_pose``, echoes
every ``echo_every``-th set-point back as ``tool_pose`` (the 125 Hz of the impedance controller
by default, so the stepper runs closed loop), and stops the pass at the end.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..nodes.conversions import stamp_to_ns
from ..nodes.qos import SENSOR, best_effort
from ..nodes.realtime import promote_threads, restore_threads
from ..nodes.spinning import spin_for, spin_until
from ..nodes.status import STATUS_QOS, Status, status_collector

#: Deep best-effort queue: a briefly descheduled monitor still receives what was sent.
MONITOR_QOS = best_effort(200)


@dataclass
class StreamRecord:
    """What the monitor saw.

    Attributes
    ----------
    recv_ns, stamp_ns : list of int
        Receive time (monotonic clock of this process) and header stamp (wall clock of the
        publisher) of every desired pose inside the measuring window.
    window_s : tuple of float
        (start, end) of the window, monotonic seconds.
    start_message, stop_message : str
        The stepper's ``~/start`` and ``~/stop`` answers.
    statuses : list of Status
        Every ``~/status`` received (and the monitor's own notes, state ``monitor``).
    """

    recv_ns: list[int] = field(default_factory=list)
    stamp_ns: list[int] = field(default_factory=list)
    window_s: tuple[float, float] = (0.0, 0.0)
    start_message: str = ""
    stop_message: str = ""
    statuses: list[Status] = field(default_factory=list)


def make_light_executor(context: Context) -> Executor:
    """rclpy's EventsExecutor (C++; a 1 kHz subscription costs it ~5 % of a core, the
    SingleThreadedExecutor ~40 %), or the SingleThreadedExecutor where it is missing."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


class StreamMonitor:
    """Probe node in its own context on ``domain`` (no signal handlers: the caller owns them)."""

    def __init__(self, domain: int, stepper: str = "dmp_stepper", echo_every: int = 8) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("stream_monitor", context=self.context)
        self.executor = make_light_executor(self.context)
        self.executor.add_node(self.node)
        self.stepper = stepper
        self.record = StreamRecord()
        self._recording = False
        self._count = 0
        self._echo_every = max(0, int(echo_every))
        self._pub = self.node.create_publisher(PoseStamped, "tool_pose", SENSOR)
        self.node.create_subscription(PoseStamped, "grind/desired_pose", self._on_pose, MONITOR_QOS)
        self.node.create_subscription(String, f"{stepper}/status", status_collector(self.record.statuses), STATUS_QOS)
        self.first_pose_ns = 0

    def _on_pose(self, msg: PoseStamped) -> None:
        now = time.monotonic_ns()
        if not self.first_pose_ns:
            self.first_pose_ns = now
        if self._recording:
            self.record.recv_ns.append(now)
            self.record.stamp_ns.append(stamp_to_ns(msg.header.stamp))
        self._count += 1
        if self._echo_every and self._count % self._echo_every == 0:
            self._pub.publish(msg)

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        return spin_until(self.executor, cond, timeout, step=0.02)

    def spin_for(self, seconds: float) -> None:
        spin_for(self.executor, seconds)

    def call(self, service: str, timeout: float = 15.0) -> Trigger.Response:
        client = self.node.create_client(Trigger, f"{self.stepper}/{service}")
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(f"{self.stepper}/{service} did not appear within {timeout} s")
            future = client.call_async(Trigger.Request())
            self.executor.spin_until_future_complete(future, timeout_sec=timeout)
            if not future.done() or future.result() is None:
                raise TimeoutError(f"{self.stepper}/{service} did not answer within {timeout} s")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def measure(self, duration: float, warmup: float, on_window: Callable[[str], None] | None = None,
                ready_timeout: float = 60.0, priority: int = 0) -> StreamRecord:
        """Wait for a learned skill, start, skip ``warmup`` s, record ``duration`` s, stop.

        ``on_window('begin' | 'end')`` is called at the window's edges (e.g. to sample CPU).
        ``priority`` > 0 runs this process (the spinning thread at ``priority``, the middleware's
        threads below it) at SCHED_FIFO from ``~/start`` to ``~/stop``, so the receive times
        show the stream rather than the monitor's own scheduling on a busy machine;
        :attr:`StreamRecord.statuses` notes when that is refused.
        """
        learned = self.spin_until(lambda: any(s.state == "idle" and "learned" in s.reason for s in self.record.statuses),
                                  ready_timeout)
        if not learned:
            said = [s.text for s in self.record.statuses[-3:]]
            raise TimeoutError(f"{self.stepper} learned no skill within {ready_timeout} s: {said}")
        promotion = promote_threads(priority)
        if promotion.refused:
            self.record.statuses.append(Status("monitor", promotion.refused))
        try:
            return self._measure(duration, warmup, on_window)
        finally:
            restore_threads(promotion)

    def _measure(self, duration: float, warmup: float, on_window: Callable[[str], None] | None) -> StreamRecord:
        resp = self.call("start")
        self.record.start_message = resp.message
        if not resp.success:
            raise RuntimeError(f"{self.stepper}/start refused: {resp.message}")
        if not self.spin_until(lambda: self.first_pose_ns > 0, 30.0):
            raise TimeoutError("no grind/desired_pose within 30 s of ~/start")
        self.spin_for(warmup)
        if on_window:
            on_window("begin")
        t0 = time.monotonic()
        self._recording = True
        self.spin_for(duration)
        self._recording = False
        t1 = time.monotonic()
        if on_window:
            on_window("end")
        self.record.window_s = (t0, t1)
        self.record.stop_message = self.call("stop").message
        self.spin_for(0.2)
        return self.record

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
