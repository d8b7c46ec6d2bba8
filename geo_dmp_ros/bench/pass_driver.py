"""The pass driver of ``geo-dmp bench cell``: :class:`PassDriver` runs in the bench process.

It waits until the cell is ready (stepper learned, recorder and the external subscriber
(:mod:`.cell_subscriber`) subscribed), starts the recorder, brings the tool above the
demonstration's first pose (:func:`~geo_dmp_ros.nodes.grind_motion.hover_above`, as
:func:`~geo_dmp_ros.clients.grind_client.reproduce` does), starts the stepper, calls back at the
pass's edges (its ``running`` and its ``done`` status) and stops the recorder.
"""
from __future__ import annotations

import re
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..nodes.controller_status import ControllerFaultWatch
from ..nodes.qos import latched
from ..nodes.status import Status, status_collector
from .cell_subscriber import SUBSCRIBED, SUBSCRIBER_NODE

#: How long (s) the stepper has to end the pass itself once the controller reported a fault.
FAULT_GRACE = 2.0
_LATCHED = latched(50)


@dataclass
class PassRecord:
    """What the driver saw of one pass (wall clock ns unless said otherwise)."""

    bag: str = ""
    start_call_ns: int = 0
    start_message: str = ""
    final: Status | None = None  # how the stepper said the pass ended, with its counts
    recorder_stop: str = ""
    statuses: list[Status] = field(default_factory=list)
    hover_s: float = 0.0

    @property
    def final_status(self) -> str:
        """:attr:`final` as a person reads it ("state: reason"; "" before the end)."""
        return self.final.text if self.final is not None else ""


class PassFailed(RuntimeError):
    """The pass could not be run or did not complete; the message says why. ``record`` is what
    :meth:`PassDriver.run_pass` saw up to the failure (None before it began)."""

    record: PassRecord | None = None


class PassDriver:
    """The bench's ROS client on ``domain`` (default context, no signal handlers).

    ``alive()`` is polled while waiting: it returns "" while every node lives, else what died
    (and its log); the driver then raises :class:`PassFailed` with that text.
    """

    def __init__(self, domain: int, alive: Callable[[], str], stepper: str = "dmp_stepper",
                 recorder: str = "demo_recorder", controller: str = "impedance_controller") -> None:
        rclpy.init(domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("cell_bench")
        self.alive = alive
        self.stepper, self.recorder, self.controller = stepper, recorder, controller
        self.statuses: list[Status] = []
        self.node.create_subscription(String, f"/{stepper}/status", status_collector(self.statuses), _LATCHED)
        self._controller_watch = ControllerFaultWatch(self.node, f"/{controller}/status")

    def _check_alive(self) -> None:
        dead = self.alive()
        if dead:
            raise PassFailed(dead)

    def _spin_until(self, cond: Callable[[], bool], timeout: float, what: str, step: float = 0.02) -> None:
        end = time.monotonic() + timeout
        next_check = 0.0
        while not cond():
            now = time.monotonic()
            if now > end:
                raise PassFailed(f"{what} within {timeout:.0f} s")
            if now >= next_check:
                self._check_alive()
                next_check = now + 0.5
            rclpy.spin_once(self.node, timeout_sec=step)

    def call(self, service: str, timeout: float = 20.0) -> Trigger.Response:
        client = self.node.create_client(Trigger, service)
        try:
            self._spin_until(client.service_is_ready, timeout, f"{service} did not appear")
            future = client.call_async(Trigger.Request())
            self._spin_until(future.done, timeout, f"{service} did not answer", step=0.005)
            if future.result() is None:
                raise PassFailed(f"{service} failed: {future.exception()}")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def _subscribed(self, topics: Sequence[str], node_name: str) -> bool:
        for t in topics:
            names = {i.node_name for i in self.node.get_subscriptions_info_by_topic(t)}
            if node_name not in names:
                return False
        return True

    def wait_ready(self, recorded: Sequence[str], timeout: float = 120.0) -> str:
        """Until the stepper has learned its skill and the recorder and the subscriber are
        subscribed to their topics; returns the stepper's "learned" status."""
        def learned() -> bool:
            for s in self.statuses:
                if s.state == "refused" and "failed" in s.reason:
                    raise PassFailed(f"{self.stepper} could not learn: {s.text}")
            return any(s.state == "idle" and "learned" in s.reason for s in self.statuses)

        self._spin_until(learned, timeout, f"{self.stepper} learned no skill")
        rec = ["/" + t.strip("/") for t in recorded]
        self._spin_until(lambda: self._subscribed(rec, self.recorder), 30.0,
                         f"{self.recorder} did not subscribe to all of {', '.join(rec)}", step=0.1)
        sub = ["/" + t for t in SUBSCRIBED if t != "sim/real_time_factor"]
        self._spin_until(lambda: self._subscribed(sub, SUBSCRIBER_NODE), 30.0,
                         f"{SUBSCRIBER_NODE} did not subscribe to all of {', '.join(sub)}", step=0.1)
        return next(s.text for s in reversed(self.statuses) if s.state == "idle")

    def hover(self, first: PoseStamped, tool_frame: str, lockstep: bool) -> None:
        """Bring the tool just above ``first`` (a node of its own, destroyed afterwards, so
        nothing of the approach keeps running during the pass); in ``lockstep`` the approach's
        set-points are paced and stamped by the controller's cycles (simulated time)."""
        from ..nodes.grind_motion import hover_above

        node = rclpy.create_node("cell_bench_hover")
        try:
            why = hover_above(node, first, tool_frame, lockstep=lockstep)
        finally:
            node.destroy_node()
        if why:
            raise PassFailed(f"hover above the first pose: {why}")

    def run_pass(self, first: PoseStamped, tool_frame: str, on_edge: Callable[[str], None],
                 timeout: float = 600.0, lockstep: bool = False) -> PassRecord:
        """Recorder start, hover, stepper start; ``on_edge('begin')`` when the stepper reports
        the pass running, ``on_edge('end')`` when it reports how it ended; recorder stop.
        Raises :class:`PassFailed` when a step fails (the recorder is stopped anyway)."""
        rec = PassRecord()
        try:
            self._run_pass(rec, first, tool_frame, on_edge, timeout, lockstep)
        except PassFailed as exc:
            exc.record = rec
            raise
        return rec

    def _run_pass(self, rec: PassRecord, first: PoseStamped, tool_frame: str, on_edge: Callable[[str], None],
                  timeout: float, lockstep: bool) -> None:
        resp = self.call(f"/{self.recorder}/start")
        if not resp.success:
            raise PassFailed(f"{self.recorder}/start refused: {resp.message}")
        rec.bag = resp.message
        try:
            t0 = time.monotonic()
            self.hover(first, tool_frame, lockstep)
            rec.hover_s = time.monotonic() - t0
            self._check_alive()
            seen = len(self.statuses)
            rec.start_call_ns = time.time_ns()
            resp = self.call(f"/{self.stepper}/start")
            rec.start_message = resp.message
            if not resp.success:
                raise PassFailed(f"{self.stepper}/start refused: {resp.message}")
            number = re.match(r"started pass (\d+)", resp.message)
            mine = int(number.group(1)) if number else None
            began = [False]

            def ended() -> bool:
                nonlocal seen
                while seen < len(self.statuses):
                    s = self.statuses[seen]
                    seen += 1
                    if s.get("pass") is None or (mine is not None and s.get("pass") != mine):
                        continue
                    if s.state == "running" and not began[0]:
                        began[0] = True
                        on_edge("begin")
                    elif s.state in ("done", "fault", "idle"):
                        if not began[0]:
                            raise PassFailed(f"the pass ended before it ran: {s.text}")
                        on_edge("end")
                        rec.final = s
                        return True
                # A stepper that does not watch the controller would wait for a retracted arm
                # (phase stopping) until the timeout: give it FAULT_GRACE s to end the pass.
                fault = self._controller_watch.fault()
                if fault and time.monotonic() - self._controller_watch.since > FAULT_GRACE:
                    raise PassFailed(f"{self.controller} reported {fault!r} and "
                                     f"{self.stepper} did not end the pass within {FAULT_GRACE:g} s")
                return False

            # Each status wakes the spin at once: the long step only paces the liveness checks,
            # and keeps this process idle during the pass.
            self._spin_until(ended, timeout, "the pass did not end", step=0.1)
            end = time.monotonic() + 0.3  # the final zero-force set-points reach the recorder
            while time.monotonic() < end:
                rclpy.spin_once(self.node, timeout_sec=0.05)
        finally:
            rec.statuses = list(self.statuses)
            try:
                rec.recorder_stop = self.call(f"/{self.recorder}/stop").message
            except PassFailed as exc:
                rec.recorder_stop = f"stop failed: {exc}"
        if rec.final is None or rec.final.state != "done":
            raise PassFailed(f"the pass did not complete: {rec.final_status}")

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown()
