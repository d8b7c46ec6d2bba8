"""The motions a grind is made of, on a node the caller spins: transit and touch-down above a
pass's start, lift-off, start the stepper and wait for the pass's end.

``grind_sequencer`` runs them in order for a ``~/grind`` or ``~/cover`` request; the cell
probe and the pass-end tests use them directly. Each function spins ``node`` itself
(``rclpy.spin_once``) and removes the subscriptions, publishers and clients it made before it
returns. Every waiting loop polls ``cancel`` (a callable, None = never): once it returns True
the motion ends at once with the reason "cancelled" (the caller then makes the cell safe).
"""
from __future__ import annotations

import os
import re
import time
from contextlib import contextmanager
from typing import Callable, Iterator, Sequence

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from ..core import quaternion as quat
from .conversions import pose_from_msg, pose_stamped, stamp_from_ns, stamp_to_ns, wrench_stamped
from .controller_status import ControllerFaultWatch
from .qos import SENSOR
from .realtime import promote_threads, restore_threads
from .status import STATUS_QOS, Status, status_collector

#: Is the caller asking to stop? (polled by every waiting loop; None: never).
Cancel = Callable[[], bool] | None
#: What a cancelled motion returns as its reason.
CANCELLED = "cancelled"


def call_service(node: Node, client, request, timeout: float):
    if not client.wait_for_service(timeout_sec=timeout):
        raise TimeoutError(f"service {client.srv_name} not available after {timeout:.0f} s")
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    if not future.done():
        raise TimeoutError(f"service {client.srv_name} did not answer within {timeout:.0f} s")
    return future.result()


def _waypoints(p0: np.ndarray, q0: np.ndarray, p1: np.ndarray, q1: np.ndarray, lift: float,
               speed: float) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Up to a safe height, across, down: the corners (and speeds) of a transit that stays
    clear of the part."""
    z_safe = max(p0[2], p1[2]) + lift
    up = np.array([p0[0], p0[1], z_safe])
    over = np.array([p1[0], p1[1], z_safe])
    return [(up, q0, speed), (over, q1, speed), (p1, q1, speed)]


def lockstep_from_env() -> bool:
    """Whether the cell runs in lockstep: ``GEO_DMP_LOCKSTEP=1``, as a cell's ``env.sh`` from
    ``scripts/cell_up.sh --lockstep`` exports."""
    return os.environ.get("GEO_DMP_LOCKSTEP", "0") == "1"


def hover_above(node: Node, pose: PoseStamped, tool_frame: str, clearance: float = 0.02,
                tol: float = 0.002, timeout: float = 60.0, speed: float = 0.12, turn_rate: float = 0.5,
                rate_hz: float = 100.0, lift: float = 0.03, touch_speed: float = 0.005,
                standoff: float = 0.001, slow_zone: float = 0.005, descent_speed: float = 0.02,
                priority: int = 40, controller: str = "/impedance_controller", lockstep: bool | None = None,
                cancel: Cancel = None) -> str:
    """Bring the tool, with zero force, just above the pass's first pose: up to a safe height,
    across to ``clearance`` above the start (back along the tool axis), down at
    ``descent_speed`` (m/s) to ``slow_zone`` above the stop, then at ``touch_speed`` to
    ``standoff`` (m) above the start (the slow zone is where a surface a few millimetres off
    the model would be touched, gently), so the pass begins with the controller's
    force-controlled approach over that last millimetre instead of striking the part (an arm
    sent straight onto the surface hits it at the controller's speed limit). Stopping short of
    contact also means this client never presses: a stall of this process (a gap in its
    set-points) then only holds the arm instead of tripping the controller's retract. While it
    streams, the process asks for SCHED_FIFO ``priority`` (0: never), as the stepper does, so
    that other work on the machine does not open gaps in the stream.

    The target moves at ``speed`` (m/s) and ``turn_rate`` (rad/s), so no set-point ever jumps
    (the controller refuses jumps). Returns "" once the tool is within ``tol`` of that point,
    else why not: the controller is in (or went into) a fault, or the tool is not there after
    ``timeout`` (s) or twice the legs' planned time plus 10 s, whichever is longer."""
    p, q = pose_from_msg(pose.pose)
    z_tool = quat.rotate(q, np.array([0.0, 0.0, 1.0]))
    hover = p - clearance * z_tool
    touch = p - standoff * z_tool
    # Down at descent_speed while clear of the slow zone: at touch_speed all the way the last
    # 19 mm took 3.8 s of every approach. (In the air 0.12 m/s, against the controller's 0.5 m/s
    # limit; at 0.08 a coverage's transit took 2.9 s, demoV1. Down at 0.04 m/s, two lockstep
    # grinds' touch-downs differed by 0.025 mm in one of three runs of test_lockstep: 0.02.)
    descent = ([(p - (standoff + slow_zone) * z_tool, q, descent_speed)] if clearance > standoff + slow_zone
               else [])

    def legs(at_p: np.ndarray, at_q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
        return _waypoints(at_p, at_q, hover, q, lift, speed) + descent + [(touch, q, touch_speed)]

    return follow_legs(node, legs, pose.header.frame_id or "world", tool_frame, tol, timeout, turn_rate, rate_hz,
                       priority, controller, lockstep, "the hover pose above the start", cancel)


def lift_off(node: Node, tool_frame: str, lift: float = 0.03, speed: float = 0.04, frame: str = "world",
             tol: float = 0.002, timeout: float = 30.0, turn_rate: float = 0.5, rate_hz: float = 100.0,
             priority: int = 40, controller: str = "/impedance_controller", lockstep: bool | None = None,
             cancel: Cancel = None) -> str:
    """Lift the tool ``lift`` (m) straight up (world z) from where it is, with zero force, at
    ``speed`` (m/s): the end of a pass, or the safe state after a failed one. Returns "" once
    there, else why not (as :func:`hover_above`)."""
    def legs(at_p: np.ndarray, at_q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
        return [(at_p + np.array([0.0, 0.0, lift]), at_q, speed)]

    return follow_legs(node, legs, frame, tool_frame, tol, timeout, turn_rate, rate_hz, priority, controller,
                       lockstep, f"the pose {1000 * lift:.0f} mm above the part", cancel)


Legs = list[tuple[np.ndarray, np.ndarray, float]]


def follow_legs(node: Node, make_legs: Callable[[np.ndarray, np.ndarray], Legs], frame: str, tool_frame: str,
                tol: float, timeout: float, turn_rate: float, rate_hz: float, priority: int, controller: str,
                lockstep: bool | None, what: str, cancel: Cancel = None) -> str:
    """Stream zero-force set-points on ``grind/desired_pose`` / ``grind/desired_wrench`` that
    move the target through ``make_legs(measured p, q)``: (position m, orientation, speed m/s)
    corners, each reached at its speed and ``turn_rate`` (rad/s). Returns "" once the tool is
    within ``tol`` (m) of the last corner, else why not (``what`` names it). See
    :func:`hover_above` for pacing, lockstep, priority and the timeout. The publishers and
    subscriptions it makes on ``node`` are destroyed before it returns."""
    if lockstep is None:
        lockstep = lockstep_from_env()
    with scoped(node):
        return _follow(node, make_legs, frame, tool_frame, tol, timeout, turn_rate, rate_hz, priority, controller,
                       lockstep, what, cancel or (lambda: False))


def _follow(node: Node, make_legs: Callable[[np.ndarray, np.ndarray], Legs], frame: str, tool_frame: str,
            tol: float, timeout: float, turn_rate: float, rate_hz: float, priority: int, controller: str,
            lockstep: bool, what: str, cancel: Callable[[], bool]) -> str:
    """The body of :func:`follow_legs` (which removes what this makes on ``node``)."""
    pub_pose = node.create_publisher(PoseStamped, "grind/desired_pose", SENSOR)
    pub_wrench = node.create_publisher(WrenchStamped, "grind/desired_wrench", SENSOR)
    measured: list[tuple[np.ndarray, np.ndarray]] = []
    stamps: list[int] = []  # their header stamps: the controller's cycles (lockstep pacing)

    def on_pose(m: PoseStamped) -> None:
        measured.append(pose_from_msg(m.pose))
        stamps.append(stamp_to_ns(m.header.stamp))

    node.create_subscription(PoseStamped, "tool_pose", on_pose, SENSOR)
    watch = ControllerFaultWatch(node, f"{controller}/status")

    def in_fault() -> str:
        """Why the approach cannot go on ("" while it can)."""
        fault = watch.fault()
        if not fault:
            return ""
        if watch.predates:
            return f"the controller is in a fault ({fault}): clear it with {controller}/reset_fault first"
        return f"the controller went into a fault on the way to {what} ({fault})"

    end = time.monotonic() + timeout
    while not measured and time.monotonic() < end and not cancel():
        rclpy.spin_once(node, timeout_sec=0.05)
    if cancel():
        return CANCELLED
    if not measured:
        return f"no tool_pose within {timeout:.0f} s (is the controller up?)"
    if why := in_fault():
        return why
    target_p, target_q = measured[-1]
    legs = make_legs(target_p, target_q)
    touch = legs[-1][0]
    # The time the legs take at their speeds: a long transit is not cut off by ``timeout``.
    planned, at_p, at_q = 0.0, target_p, target_q
    for goal_p, goal_q, leg_speed in legs:
        planned += max(float(np.linalg.norm(goal_p - at_p)) / leg_speed, float(quat.distance(at_q, goal_q)) / turn_rate)
        at_p, at_q = goal_p, goal_q
    end = max(end, time.monotonic() + 2.0 * planned + 10.0)
    dt = 1.0 / rate_hz
    promotion = promote_threads(priority)
    try:
        last = time.monotonic()
        next_publish = last
        seen, cycle = len(stamps), stamps[-1]
        while time.monotonic() < end:
            if cancel():
                # The stream stops at a zero-force set-point: the controller holds the arm there.
                return CANCELLED
            now = time.monotonic()
            if lockstep:
                # One set-point per control cycle, for the next one: each tool_pose the controller
                # publishes (stamped with its cycle's simulated time T) asks for T + its period.
                if len(stamps) == seen:
                    rclpy.spin_once(node, timeout_sec=0.01)
                    continue
                gap = stamps[seen] - cycle  # every cycle in order, each exactly once
                cycle = stamps[seen]
                seen += 1
                period_ns = gap if 0 < gap <= 50_000_000 else 8_000_000
                elapsed = period_ns * 1e-9
                stamp = stamp_from_ns(cycle + period_ns)
            else:
                if now < next_publish:  # spin_once returns early on every message: pace by the clock
                    rclpy.spin_once(node, timeout_sec=next_publish - now)
                    continue
                next_publish = now + dt
                # Advance by the time that passed, but never more than two periods of it: a stall
                # of this process (or of the whole machine, the simulation standing still with it)
                # is not made up by a jump of the target (0.1 s at the touch-down's 5 mm/s: 0.5 mm
                # deeper at once).
                elapsed, last = min(now - last, 2.0 * dt), now
                stamp = node.get_clock().now().to_msg()
            if legs:
                goal_p, goal_q, leg_speed = legs[0]
                step = goal_p - target_p
                dist = float(np.linalg.norm(step))
                ang = float(quat.distance(target_q, goal_q))
                # The step honours both limits: translation and rotation.
                frac = min(1.0, leg_speed * elapsed / dist if dist > 1e-9 else 1.0,
                           turn_rate * elapsed / ang if ang > 1e-9 else 1.0)
                target_p = target_p + frac * step
                target_q = quat.slerp(target_q, goal_q, frac)
                if frac >= 1.0:
                    legs.pop(0)
            pub_pose.publish(pose_stamped(target_p, target_q, frame, stamp))
            pub_wrench.publish(wrench_stamped(np.zeros(6), tool_frame, stamp))
            if why := in_fault():
                return why
            # (In lockstep the pose of the cycle just served, so the approach ends on the same cycle
            # however late this process reads.)
            here = measured[seen - 1] if lockstep else measured[-1]
            if not legs and np.linalg.norm(here[0] - touch) < tol:
                return ""
        return (f"the tool did not reach {what} in time "
                f"({np.linalg.norm(measured[-1][0] - touch) * 1e3:.1f} mm away)")
    finally:
        restore_threads(promotion)



@contextmanager
def scoped(node: Node) -> Iterator[None]:
    """Destroy the subscriptions, publishers and clients made on ``node`` inside the block when
    it ends: a client that runs several passes (coverage) must not pile up callbacks."""
    subs, pubs, clients = set(node.subscriptions), set(node.publishers), set(node.clients)
    try:
        yield
    finally:
        for sub in [x for x in node.subscriptions if x not in subs]:
            node.destroy_subscription(sub)
        for pub in [x for x in node.publishers if x not in pubs]:
            node.destroy_publisher(pub)
        for cli in [x for x in node.clients if x not in clients]:
            node.destroy_client(cli)


def start_and_wait(node: Node, stepper: str, wait: bool, timeout: float, done_timeout: float,
                   silence_timeout: float = 5.0, controller: str = "/impedance_controller",
                   fault_grace: float = 0.5, cancel: Cancel = None) -> tuple[bool, str, float]:
    """See :func:`_start_and_wait` (this wrapper removes what it subscribed to afterwards)."""
    with scoped(node):
        return _start_and_wait(node, stepper, wait, timeout, done_timeout, silence_timeout, controller, fault_grace,
                               cancel or (lambda: False))


def _start_and_wait(node: Node, stepper: str, wait: bool, timeout: float, done_timeout: float,
                    silence_timeout: float, controller: str, fault_grace: float,
                    cancel: Callable[[], bool]) -> tuple[bool, str, float]:
    """Trigger ``stepper``/start (retrying while it has not learned the latched reference yet)
    and, with ``wait``, spin until ``grind/progress`` reaches 1. Returns (ok, message, final
    progress); not ok when the pass faulted, ``done_timeout`` (s) passed, the stepper went
    silent (no ``grind/progress`` for ``silence_timeout`` s: killed or hung), or ``controller``
    (its ``/status``; '' = not watched) reported a fault or sensor fault during the pass.

    A pass that ends any way but complete ends the wait within about 0.1 s of its status
    (``fault``, ``idle``). When the controller faults, the stepper (which watches the controller
    too) ends the pass and says so; its status is awaited for ``fault_grace`` s, so the wait ends
    within ~0.6 s of the controller's fault even if the stepper is dead, with a message that
    says both what the controller reported and whether the stepper still streams.

    Once ``cancel()`` is True the pass is stopped (``stepper``/stop: its stream ends with zero
    force) and the answer is (False, "cancelled: <the stop's answer>", progress)."""
    progress = [0.0]
    heard = [time.monotonic()]
    status: list[Status] = []

    def on_progress(m: Float64) -> None:
        progress[0], heard[0] = m.data, time.monotonic()

    node.create_subscription(Float64, "grind/progress", on_progress, SENSOR)
    node.create_subscription(String, f"{stepper}/status", status_collector(status), STATUS_QOS)
    watch = ControllerFaultWatch(node, f"{controller}/status") if controller else None
    client = node.create_client(Trigger, f"{stepper}/start")
    deadline = time.monotonic() + timeout
    while True:
        res = call_service(node, client, Trigger.Request(), timeout)
        retry = any(w in res.message.lower() for w in ("no reference", "no skill", "learning"))
        if res.success or not retry or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    if not res.success or not wait:
        return res.success, res.message, progress[0]
    t_end = time.monotonic() + done_timeout
    heard[0] = time.monotonic()
    # Only this pass's status counts (the latched history of earlier passes comes in too).
    number = re.match(r"started pass (\d+)", res.message)
    mine = int(number.group(1)) if number else None
    ctl_since: float | None = None  # when this client first saw the controller's fault
    while progress[0] < 1.0 - 1e-9:
        if cancel():
            stop = call_service(node, node.create_client(Trigger, f"{stepper}/stop"), Trigger.Request(), timeout)
            return False, f"{CANCELLED}: {stepper}/stop: {stop.message}", progress[0]
        now = time.monotonic()
        if now > t_end:
            return False, f"the pass did not end within {done_timeout:.0f} s", progress[0]
        if now - heard[0] > silence_timeout:
            return False, (f"the stepper went silent: no grind/progress for {silence_timeout:.0f} s "
                           f"(killed or hung?)"), progress[0]
        rclpy.spin_once(node, timeout_sec=0.1)
        # A pass that ends any other way (fault, stop) ends the wait too, with its reason.
        ended = [s for s in status if s.state in ("fault", "done", "idle") and mine is not None
                 and s.get("pass") == mine]
        if ended:
            return ended[-1].state != "fault", ended[-1].text, progress[0]
        # The controller faulted (retract, sensors): the stepper should end the pass and say so
        # (above); without its word within fault_grace, say what is known.
        ctl_fault = watch.fault() if watch is not None else ""
        if not ctl_fault:
            ctl_since = None
            continue
        now = time.monotonic()
        if ctl_since is None:
            ctl_since = now
        if now - ctl_since < fault_grace:
            continue
        quiet = now - heard[0]
        if quiet > 0.5 * fault_grace:  # grind/progress comes at ~50 Hz while the stepper streams
            stepper_said = (f"the stepper went silent: no grind/progress for {quiet:.1f} s (killed or hung?) "
                            f"and its pass has not ended")
        else:
            stepper_said = (f"{stepper} still streams (grind/progress {quiet:.2f} s ago) and has not ended "
                            f"the pass: call {stepper}/stop")
        return False, (f"the controller faulted during the pass ({ctl_fault} on {controller}/status) "
                       f"at progress {progress[0]:.3f}; {stepper_said}"), progress[0]
    # Let the stepper publish its final zero-force set-point before the caller moves on.
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    return True, res.message, progress[0]


def plan_request(start: Sequence[float], goal: Sequence[float], frame_id: str, tolerance: float = 0.0) -> GetPlan.Request:
    req = GetPlan.Request()
    for pose, xyz in ((req.start, start), (req.goal, goal)):
        pose.header.frame_id = frame_id
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(v) for v in xyz)
        pose.pose.orientation.w = 1.0
    req.tolerance = float(tolerance)
    return req



def set_parameter(node: Node, target: str, name: str, value: float | str, timeout: float) -> None:
    """Set a double or string parameter of node ``target`` (its standard set_parameters service)."""
    req = SetParameters.Request()
    if isinstance(value, str):
        pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    else:
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
    req.parameters = [Parameter(name=name, value=pv)]
    with scoped(node):
        res = call_service(node, node.create_client(SetParameters, f"{target}/set_parameters"), req, timeout)
    if not res.results or not res.results[0].successful:
        why = res.results[0].reason if res.results else "no answer"
        raise ValueError(f"{target} refused {name} = {value}: {why}")


def wait_learned(node: Node, status: list[Status], since: int, samples: int, timeout: float, cancel: Cancel = None,
                 spin: bool = True) -> str:
    """Wait until the stepper's status (messages after index ``since``) says it learned the
    reference of ``samples`` samples just planned: "" then, else why not. ``spin``: spin
    ``node`` while waiting (False: another thread spins the node that fills ``status``)."""
    tag = f"grind/reference ({samples} samples)"
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for m in status[since:]:
            if tag in m.reason and m.state == "idle":
                return ""
            if tag in m.reason and m.state == "refused":
                return f"the stepper could not learn the pass: {m.text}"
        if cancel is not None and cancel():
            return CANCELLED
        if spin:
            rclpy.spin_once(node, timeout_sec=0.05)
        else:
            time.sleep(0.02)
    return f"the stepper did not learn the planned pass ({tag}) within {timeout:.0f} s"



__all__ = ["CANCELLED", "Cancel", "call_service", "follow_legs", "hover_above", "lift_off", "lockstep_from_env",
           "plan_request", "scoped", "set_parameter", "start_and_wait", "wait_learned"]
