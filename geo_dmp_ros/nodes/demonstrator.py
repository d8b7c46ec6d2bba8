"""demonstrator: the stand-in for the craftsman (simulation only).

On ``~/demonstrate`` it drags the arm through one human-like pass of
:mod:`geo_dmp_ros.core.craftsman` (a raster line over a free-form part, or the chamfer edge of
the C) by streaming the desired tool pose and normal force to the impedance controller at
``rate`` (125 Hz) from a worker thread sleeping to absolute deadlines, fed back by the measured
``tool_pose`` and ``ft_sensor/wrench``: it moves in the air to the hover pose above the line's
start when the tool is elsewhere, comes down, waits until it feels the force, grinds along the
line, eases off and lifts. The service answers when the pass is done. Successive successful
demonstrations walk through the raster lines (``pass_index``, then the next, ...; after the
last line the raster starts again with ``seed + 1``, so repeats differ).

Topics (relative names)
- sub ``tool_pose`` (geometry_msgs/PoseStamped, world), ``ft_sensor/wrench`` (geometry_msgs/
  WrenchStamped, environment on tool: fn = -force.z); best effort, depth 1, and polled for the
  latest sample by the worker rather than called back per message (the 1 kHz wrench would
  otherwise cost a tenth of a core). In lockstep the wrench is kept to depth 32 and each cycle
  takes the reading stamped at its tool_pose (the simulation steps on meanwhile), so a
  demonstration is the same whatever the load
- pub ``grind/desired_pose`` (geometry_msgs/PoseStamped, world), ``grind/desired_wrench``
  (geometry_msgs/WrenchStamped, force.z = desired normal force), only while a pass or a move
  is being played (so another node, e.g. the dmp_stepper, can drive the cell otherwise)

Services (std_srvs/Trigger)
- ``~/demonstrate``: play the next pass; success and a message with the pass duration
  (``... line 9.40 s, whole pass 11.95 s``), or failure and why (busy, no feedback, no contact,
  contact lost, tool far from the desired pose).
- ``~/prepare``: only move (in the air) to the hover pose above the next pass's start and wait
  there until the tool is at rest, so a recording started afterwards holds the approach, the
  pass and the lift alone, and opens with the tool still.
- ``~/repeat``: the next demonstration plays the last successful one again (its recording was
  rejected, say), instead of walking on; refused while a pass plays or before the first.
- ``~/status``: the node's status as on the topic below, asked for.

Publishes ``~/status`` (the one status convention, :mod:`.status`; JSON on change, reliable,
transient local, depth 10): ``state`` (``idle`` or the segment being played), ``reason`` (the
last demonstration's result, or the pass being played), ``part``, ``demonstrations`` (count),
``next`` (the next pass; not while one plays) and ``last`` (the last result).

Parameters (validated when set, refused while a demonstration runs; changing one restarts the
walk at ``pass_index``)
- ``part`` (string, gentle): gentle | curved | ridge | coated | chamfer, as the sim_bridge's
- ``pattern`` (string, auto): raster | chamfer | auto (raster on free-form parts)
- ``pass_index`` (int, 0), ``n_passes`` (int, 5), ``step_over`` (double m, 0 = spread over the
  part), ``direction`` (x | y), ``margin`` (double m, 0.02): the raster (see
  :func:`geo_dmp_ros.core.craftsman.raster_lines`)
- ``seed`` (int, 0): the craftsman's variation; ``speed`` (double factor 0.1-10, 1.0): on every
  speed of the pass (human feed 15-30 mm/s at 1)
- ``rate`` (double Hz, 125), ``world_frame`` (world), ``tool_frame`` (tool_disc_tcp)
- ``contact_timeout`` (double s, 4.0): longest wait for the force after touching
- ``feedback_timeout`` (double s, 0.5): feedback older than this counts as missing
- ``first_feedback_timeout`` (double s, 10.0): how long a demonstration waits for feedback while
  none has come since start-up (the subscriptions match the cell's publishers in seconds on a
  busy machine)
- ``enable_service`` (string, ``impedance_controller/enable``): called with true before each
  pass (clears a controller FAULT; the controller then holds the current pose); empty = never
- ``thread_priority`` (int 0-99, 50): SCHED_FIFO priority of the whole process while a pass is
  played, as the dmp_stepper's stream (:mod:`.realtime`; 0 = normal scheduling). At normal
  scheduling, beside a cell whose bridge, controller and recorder run at real-time priority, the
  125 Hz stream went silent for 61 ms in the suite and the controller, pressing, retracted.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any, Sequence

import numpy as np
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.subscription import Subscription
from std_srvs.srv import SetBool, Trigger

from ..core import craftsman as cm
from ..core.demo_pass import DemoPass
from ..sim.pass_player import PassPlayer
from . import conversions as conv
from .intake import IntakeGroup
from .qos import LATEST, SENSOR, best_effort
from .realtime import checked_priority, promoted
from .runner import run_node
from .status import Status, StatusPublisher

#: Parameters that choose the passes (a change restarts the walk through the lines).
PASS_PARAMETERS = ("part", "pattern", "pass_index", "n_passes", "step_over", "direction", "margin",
                   "seed", "speed")

# Lockstep: the wrench readings kept, more than a control cycle's steps (8 at 1 kHz / 125 Hz).
LOCKSTEP_WRENCH_QOS = best_effort(32)


class Demonstrator(Node):
    """The simulated craftsman behind ``~/demonstrate``."""

    def __init__(self) -> None:
        super().__init__("demonstrator")
        p = self.declare_parameter
        p("part", "gentle")
        p("pattern", "auto")
        p("pass_index", 0)
        p("n_passes", 5)
        p("step_over", 0.0)
        p("direction", "x")
        p("margin", 0.02)
        p("seed", 0)
        p("speed", 1.0)
        self.rate = float(p("rate", 125.0).value)
        self.world_frame = str(p("world_frame", "world").value)
        self.tool_frame = str(p("tool_frame", "tool_disc_tcp").value)
        self.contact_timeout = float(p("contact_timeout", 4.0).value)
        self.feedback_timeout = float(p("feedback_timeout", 0.5).value)
        self.first_feedback_timeout = float(p("first_feedback_timeout", 10.0).value)
        enable_service = str(p("enable_service", "impedance_controller/enable").value)
        # Lockstep: paced by the controller's tool_pose (one set-point per control cycle, stamped
        # and timed in simulated time) instead of the wall clock.
        self.lockstep = bool(p("lockstep", False).value)
        self.thread_priority = checked_priority(p("thread_priority", 50).value)
        if not 10.0 <= self.rate <= 1000.0:
            raise ValueError(f"rate must be in [10, 1000] Hz, got {self.rate}")
        if not self.contact_timeout > 0 or not self.feedback_timeout > 0 or not self.first_feedback_timeout > 0:
            raise ValueError("contact_timeout, feedback_timeout and first_feedback_timeout must be > 0 s")
        self._config = self._read_config({})
        self._check_config(self._config)  # bad parameters stop the node at start-up
        self._pending_config: dict[str, object] | None = None  # stored while a demonstration ran
        self._config_lock = threading.Lock()  # orders a change's post-set against ~/demonstrate's start and end
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)

        self._lock = threading.Lock()
        self._pose: tuple[np.ndarray, np.ndarray, float] | None = None  # p, q, monotonic time
        self._pose_stamp_ns = -1  # header stamp of the newest tool_pose taken
        self._fn: tuple[float, float] | None = None  # fn, monotonic time
        self._fn_stamps: deque[tuple[int, float]] = deque(maxlen=LOCKSTEP_WRENCH_QOS.depth)  # lockstep: (stamp ns, fn)
        self._busy = threading.Lock()
        self._count = 0
        self._state = "idle"
        self._last = ""
        self._stop = threading.Event()

        services = ReentrantCallbackGroup()
        qos = SENSOR
        # Feedback is polled (the latest sample) by whoever needs it, not called back per
        # message: the 1 kHz wrench would cost a tenth of a core in executor callbacks.
        polled = IntakeGroup()
        self._sub_pose = self.create_subscription(PoseStamped, "tool_pose", lambda _m: None, LATEST,
                                                  callback_group=polled)
        # In lockstep the simulation runs on to the next cycle while the worker answers this one,
        # so the newest wrench is any of the next cycle's steps: the worker keeps the recent ones
        # and takes the one stamped at the cycle (see _cycle_force).
        self._sub_wrench = self.create_subscription(WrenchStamped, "ft_sensor/wrench", lambda _m: None,
                                                    LOCKSTEP_WRENCH_QOS if self.lockstep else LATEST,
                                                    callback_group=polled)
        self.pub_pose = self.create_publisher(PoseStamped, "grind/desired_pose", qos)
        self.pub_wrench = self.create_publisher(WrenchStamped, "grind/desired_wrench", qos)
        self.create_service(Trigger, "~/demonstrate", self._on_demonstrate, callback_group=services)
        self.create_service(Trigger, "~/prepare", self._on_prepare, callback_group=services)
        self.create_service(Trigger, "~/repeat", self._on_repeat, callback_group=services)
        self.create_service(Trigger, "~/status", self._on_status, callback_group=services)
        self._status_pub = StatusPublisher(self)
        self._enable = (self.create_client(SetBool, enable_service, callback_group=services)
                        if enable_service else None)
        first = self._make_pass(0)
        self.get_logger().info(f"demonstrator: part {self._config['part']}, next: {first.description}")
        self._publish_status()

    # -- parameters ---------------------------------------------------------------------------
    def _read_config(self, override: dict[str, object]) -> dict[str, object]:
        cfg = {name: self.get_parameter(name).value for name in PASS_PARAMETERS}
        cfg.update(override)
        return cfg

    def _lines(self, cfg: dict[str, object]) -> int:
        return 1 if cfg["part"] == "chamfer" else int(cfg["n_passes"])  # type: ignore[call-overload]

    def _check_config(self, cfg: dict[str, object]) -> None:
        if int(cfg["pass_index"]) < 0 or int(cfg["pass_index"]) >= self._lines(cfg):  # type: ignore[call-overload]
            raise ValueError(f"pass_index must be in [0, {self._lines(cfg) - 1}], got {cfg['pass_index']}")
        self._build(cfg, int(cfg["pass_index"]), 0)  # type: ignore[call-overload]

    def _build(self, cfg: dict[str, object], index: int, round_: int) -> DemoPass:
        return cm.make_pass(
            str(cfg["part"]), str(cfg["pattern"]), index, int(cfg["n_passes"]),  # type: ignore[call-overload]
            step_over=float(cfg["step_over"]), direction=str(cfg["direction"]),  # type: ignore[arg-type]
            margin=float(cfg["margin"]), seed=int(cfg["seed"]) + round_,  # type: ignore[arg-type, call-overload]
            speed=float(cfg["speed"]))  # type: ignore[arg-type]

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a change (on-set): pass parameters only, none while a demonstration runs,
        and the passes they choose must build. Nothing is applied here (:meth:`_on_parameters_set`)."""
        fixed = [prm.name for prm in params if prm.name not in PASS_PARAMETERS]
        if fixed:
            return SetParametersResult(successful=False, reason=f"{fixed} can only be set at start-up")
        changes = {prm.name: prm.value for prm in params}
        if self._busy.locked():
            return SetParametersResult(successful=False, reason="a demonstration is running")
        cfg = self._read_config(changes)
        try:
            self._check_config(cfg)
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        """Apply a stored change (post-set): the new passes, the walk restarted at ``pass_index``.

        The services run on a reentrant group beside the parameter services, so a demonstration
        may have started since the on-set callback found none. It took its pass from the old
        configuration and counts itself when it ends; swapping the configuration under it would
        count it against the new walk (and mix the new ``speed`` into its move). So, under
        ``_config_lock``, which a demonstration also holds while it takes ``_busy`` and while it
        ends: with no demonstration running the change is applied at once (one that starts now
        waits for it and plays the new passes); otherwise it is left in ``_pending_config`` and
        the demonstration applies it as it ends (:meth:`_finish`).
        """
        if not {prm.name for prm in params} & set(PASS_PARAMETERS):
            return
        cfg = self._read_config({})
        with self._config_lock:
            if self._busy.locked():
                self._pending_config = cfg
            else:
                self._apply_config(cfg)

    def _apply_config(self, cfg: dict[str, object]) -> None:
        """Take ``cfg`` and restart the walk at its ``pass_index`` (``_config_lock`` held)."""
        self._config = cfg
        self._count = 0
        self._pending_config = None

    def _finish(self) -> None:
        """End a demonstration (``_busy`` held): apply a change stored while it ran, let the next in."""
        with self._config_lock:
            self._state = "idle"
            if self._pending_config is not None:
                self._apply_config(self._pending_config)
            self._busy.release()

    def _make_pass(self, offset: int) -> DemoPass:
        """The pass ``offset`` demonstrations after the next one."""
        cfg = self._config
        k = int(cfg["pass_index"]) + self._count + offset  # type: ignore[call-overload]
        lines = self._lines(cfg)
        return self._build(cfg, k % lines, k // lines)

    # -- feedback -----------------------------------------------------------------------------
    @staticmethod
    def _take_all(sub: Subscription) -> list[Any]:
        msgs = []
        while True:
            try:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, False)
            except InvalidHandle:  # destroyed while shutting down
                return msgs
            if taken is None:
                return msgs
            msgs.append(taken[0])

    @classmethod
    def _take_latest(cls, sub: Subscription) -> Any:
        msgs = cls._take_all(sub)
        return msgs[-1] if msgs else None

    def _feedback(self) -> tuple[float | None, np.ndarray | None, np.ndarray | None]:
        """The latest measured normal force (N) and TCP pose (p, q wxyz), None where missing
        or older than ``feedback_timeout``."""
        with self._lock:
            now = time.monotonic()
            pose = self._take_latest(self._sub_pose)
            if pose is not None:
                p, q = conv.pose_from_msg(pose.pose)
                if np.isfinite(p).all() and np.isfinite(q).all() and abs(np.linalg.norm(q) - 1.0) < 1e-2:
                    self._pose = (p, q, now)
                    self._pose_stamp_ns = conv.stamp_to_ns(pose.header.stamp)
            for wrench in self._take_all(self._sub_wrench):
                fn = conv.measured_normal_force(wrench.wrench)
                if np.isfinite(fn):
                    self._fn = (fn, now)
                    if self.lockstep:  # only _cycle_force reads them
                        self._fn_stamps.append((conv.stamp_to_ns(wrench.header.stamp), fn))
            pose_t, fn_t = self._pose, self._fn
        fresh_pose = pose_t is not None and now - pose_t[2] < self.feedback_timeout
        fresh_fn = fn_t is not None and now - fn_t[1] < self.feedback_timeout
        return (fn_t[0] if fresh_fn else None,  # type: ignore[index]
                pose_t[0] if fresh_pose else None,  # type: ignore[index]
                pose_t[1] if fresh_pose else None)  # type: ignore[index]

    def _cycle_force(self, cycle_ns: int) -> float | None:
        """Lockstep: the measured normal force (N) of the simulation step at ``cycle_ns`` (the
        newest reading stamped at or before it), waiting up to ``feedback_timeout`` for a
        reading stamped at or after it; None when none comes."""
        end = time.monotonic() + self.feedback_timeout
        while not (self._fn_stamps and self._fn_stamps[-1][0] >= cycle_ns):
            if time.monotonic() > end:
                return None
            time.sleep(0.0002)
            self._feedback()
        with self._lock:
            return next((fn for stamp, fn in reversed(self._fn_stamps) if stamp <= cycle_ns), None)

    # -- services -----------------------------------------------------------------------------
    def _on_demonstrate(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        resp.success, resp.message = self._run(prepare_only=False)
        return resp

    def _on_prepare(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        resp.success, resp.message = self._run(prepare_only=True)
        return resp

    def _on_repeat(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        with self._config_lock:  # as _run: not during a parameter change, nor a demonstration
            if not self._busy.acquire(blocking=False):
                resp.success, resp.message = False, f"busy ({self._state})"
                return resp
        try:
            if self._count == 0:
                resp.success, resp.message = False, "nothing to repeat: no pass demonstrated since the walk started"
            else:
                self._count -= 1
                resp.success, resp.message = True, f"next: {self._make_pass(0).description} again"
        finally:
            self._finish()
            self._publish_status()
        return resp

    def _status(self) -> Status:
        try:
            nxt = self._make_pass(0).description
        except ValueError as exc:
            nxt = f"none ({exc})"
        return Status(self._state, self._last, {"part": self._config["part"], "next": nxt,
                                                "demonstrations": self._count, "last": self._last})

    def _publish_status(self) -> None:
        st = self._status()
        self._status_pub.publish(st.state, st.reason, **st.fields)

    def _on_status(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        resp.success = True
        resp.message = self._status().to_json()
        return resp

    def _run(self, prepare_only: bool) -> tuple[bool, str]:
        with self._config_lock:  # not while a parameter change is being applied (_on_parameters_set)
            if not self._busy.acquire(blocking=False):
                return False, f"busy ({self._state})"
        try:
            try:
                demo = self._make_pass(0)
            except ValueError as exc:
                return False, f"cannot demonstrate: {exc}"
            fn, p, q, waited = self._wait_feedback()
            if p is None or q is None:
                return False, f"no tool_pose for {waited:.1f} s: is the impedance_controller running?"
            if not prepare_only and fn is None:
                return False, "no ft_sensor/wrench: is the sim_bridge running?"
            hover_p, hover_q = demo.hover_pose
            transfer = cm.transfer(p, q, hover_p, hover_q, demo.travel_height, float(self._config["speed"]))  # type: ignore[arg-type]
            # Already above (within 1 mm): held at the hover pose itself until at rest, as after a
            # move: the arm may still be converging (on the start-up pose too), and the controller
            # restarts its hold just below. So a recording started after ~/prepare opens with the
            # tool still, and the pass sets off from rest (a settling arm shifts where the
            # recording's motion begins, which Quat-DMP learns as timing).
            move = transfer or cm.hold(hover_p, hover_q)
            if prepare_only:
                what = "moved" if transfer is not None else "already"
                demo = DemoPass(demo.part, demo.pattern, demo.index, (move,),
                                f"{what} above the start of {demo.description}", demo.travel_height)
                move = None
            self._reset_controller()
            player = PassPlayer(demo, move, contact_timeout=self.contact_timeout)
            ok, msg = self._play(player)
            if prepare_only:
                return ok, msg
            self._last = msg
            if ok:
                self._count += 1
                self.get_logger().info(f"demonstrated {msg}")
            else:
                self.get_logger().error(f"demonstration failed: {msg}")
            return ok, msg
        finally:
            self._finish()
            self._publish_status()

    def _wait_feedback(self) -> tuple[float | None, np.ndarray | None, np.ndarray | None, float]:
        """The feedback, waited for up to ``feedback_timeout``, or ``first_feedback_timeout`` while
        none has ever come (the first call after start-up: on a busy machine the subscriptions
        took over 0.5 s to match the cell's publishers); (fn, p, q, seconds waited)."""
        t0 = time.monotonic()
        never = self._pose is None or self._fn is None
        deadline = t0 + (max(self.feedback_timeout, self.first_feedback_timeout) if never else self.feedback_timeout)
        while True:
            fn, p, q = self._feedback()
            if (p is not None and fn is not None) or time.monotonic() > deadline or self._stop.is_set():
                return fn, p, q, time.monotonic() - t0
            time.sleep(0.01)

    def _reset_controller(self) -> None:
        if self._enable is None:
            return
        if not self._enable.wait_for_service(timeout_sec=1.0):
            self.get_logger().warning(f"{self._enable.srv_name} not available: controller not re-enabled")
            return
        done = threading.Event()
        fut = self._enable.call_async(SetBool.Request(data=True))
        fut.add_done_callback(lambda _f: done.set())
        if not done.wait(2.0) or fut.result() is None or not fut.result().success:
            self.get_logger().warning(f"{self._enable.srv_name} did not confirm")

    def _play(self, player: PassPlayer) -> tuple[bool, str]:
        """Stream the player's commands at ``rate`` until it finishes (worker thread)."""
        result: dict[str, tuple[bool, str]] = {}

        def loop() -> None:
            with promoted(self.thread_priority, self.get_logger().warning, "the demonstration stream"):
                stream()

        def stream() -> None:
            period = 1.0 / self.rate
            pose_msg, wrench_msg = PoseStamped(), WrenchStamped()
            nxt = time.monotonic()
            # Real time: the player's clock advances one period per cycle, so a stall of this
            # process (or of the whole machine, the simulation standing still with it) is not made
            # up by a jump of the hand: the craftsman goes on where he was.
            clock = nxt
            period_ns = int(round(1e9 / self.rate))
            cycle_ns = -1
            origin_ns: int | None = None  # lockstep: the pass's first cycle, the player's time 0
            while not self._stop.is_set():
                fn, p, _ = self._feedback()
                if self.lockstep:
                    # The set-point for the controller's next cycle, in simulated time.
                    if self._pose_stamp_ns == cycle_ns or self._pose_stamp_ns < 0:
                        if time.monotonic() - nxt > self.feedback_timeout:
                            fn, p = None, None  # no controller cycle for too long: the player says so
                            nxt = time.monotonic()
                        else:
                            time.sleep(0.0005)
                            continue
                    else:
                        cycle_ns, nxt = self._pose_stamp_ns, time.monotonic()
                    # The player's clock counts from the pass's first cycle, in whole ns: the
                    # stamps count from the bridge's start-up, and a difference of two such
                    # seconds in doubles ("held for 0.2 s yet?") rounds either side of the
                    # threshold with the start-up time, so it came out a cycle early or late.
                    if origin_ns is None:
                        origin_ns = cycle_ns
                    if p is not None:
                        fn = self._cycle_force(cycle_ns)
                    now = (cycle_ns + period_ns - origin_ns) * 1e-9
                    stamp = conv.stamp_from_ns(cycle_ns + period_ns)
                else:
                    now = clock
                    stamp = self.get_clock().now().to_msg()
                cmd = player.step(now, fn, p)
                segment = player.segment or "idle"
                if segment != self._state:  # a few times a pass: the stream's period allows it
                    self._state = segment
                    if player.segment:  # the end is published with its result, by _run
                        self._status_pub.publish(segment, f"playing {player.demo_pass.description}",
                                                 part=self._config["part"], demonstrations=self._count,
                                                 last=self._last)
                conv.pose_stamped(cmd.p, cmd.q, self.world_frame, stamp, pose_msg)
                wrench_msg.header.stamp, wrench_msg.header.frame_id = stamp, self.tool_frame
                conv.desired_wrench(cmd.fn, wrench_msg.wrench)
                self.pub_pose.publish(pose_msg)
                self.pub_wrench.publish(wrench_msg)
                if player.result is not None:
                    result["r"] = (player.result.success, player.result.message)
                    return
                if self.lockstep:
                    continue
                nxt += period
                clock += period
                delay = nxt - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    nxt = time.monotonic()  # fell behind: skip the missed cycles
            result["r"] = (False, "interrupted: the node is shutting down")

        worker = threading.Thread(target=loop, name="demonstrator", daemon=True)
        worker.start()
        worker.join()
        return result.get("r", (False, "the worker thread stopped without a result"))

    def destroy_node(self) -> None:
        self._stop.set()
        super().destroy_node()


def _create() -> Demonstrator:
    try:
        return Demonstrator()
    except (ValueError, TypeError) as exc:
        raise SystemExit(f"demonstrator: bad parameters: {exc}") from None


def main(args: Sequence[str] | None = None) -> int:
    return run_node(_create, args, threads=4)


if __name__ == "__main__":
    raise SystemExit(main())
