"""A ROS client for machines without the ``ros2`` CLI: ask ``grind_sequencer`` for a grind
(``~/grind``) or a coverage (``~/cover``) and follow it to its end; or run a stepper that learned
from a demonstration (:func:`reproduce`).

Equivalent on a full Jazzy install::

    ros2 service call /grind_sequencer/grind nav_msgs/srv/GetPlan \
      "{start: {header: {frame_id: world}, pose: {position: {x: 0.55, y: -0.05, z: 0.24}}},
        goal: {header: {frame_id: world}, pose: {position: {x: 0.65, y: 0.05, z: 0.24}}}}"
    # then watch /grind_sequencer/status (or ~/outcome); /grind_sequencer/cancel stops it safely

Interrupting a client (Ctrl-C) while it follows a grind cancels the grind.
"""
from __future__ import annotations

import json
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Sequence

import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.srv import GetPlan
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from ..nodes.conversions import stamp_to_ns
from ..nodes.grind_motion import call_service, hover_above, plan_request, scoped, set_parameter, start_and_wait
from ..nodes.grind_sequencer import HISTORY
from ..tools.client_node import client_node

#: How long the sequencer may stay silent (no ``~/progress``, published at 5 Hz while a grind
#: runs) before a following client gives up on it.
SEQUENCER_SILENCE_S = 10.0


@dataclass(frozen=True)
class GrindOutcome:
    """What a grind request came to (``bag``: the recording of it, "" when none was asked for;
    ``recording_warning``: why its stop was not confirmed, "" when it was)."""

    planned: bool
    samples: int
    started: bool
    message: str
    final_progress: float
    bag: str = ""
    recording_warning: str = ""


@dataclass
class Recording:
    """A bag being recorded around a request: its path, once started, and the stop's answer."""

    recorder: str
    bag: str = ""
    stop_message: str = ""
    stopped: bool = False

    @property
    def warning(self) -> str:
        """Why the bag may be unfinished ("" once the stop was confirmed)."""
        if self.stopped:
            return ""
        return (f"{self.recorder}/stop was not confirmed ({self.stop_message}): the bag {self.bag} may be "
                f"unfinished; geo-dmp bag recover {self.bag}")


@contextmanager
def recording(node: Node, recorder: str | None, timeout: float,
              on_start: Callable[[str], None] | None = None) -> Iterator[Recording | None]:
    """Record the block to a bag: ``recorder``/start before it (``on_start(bag path)``), and
    ``recorder``/stop after it in any case (an error or Ctrl-C included), from this process,
    so no Python start-up of a service-call process sits between the recording and the grind.
    ``recorder`` None: nothing is recorded (yields None). Raises TimeoutError when the
    recorder does not answer the start, ValueError when it refuses to start. A stop that is not
    confirmed (the recorder died mid-grind) does not raise: the grind's result stands and
    ``stop_message`` says why (its bag can be recovered with ``geo-dmp bag recover``)."""
    if recorder is None:
        yield None
        return
    rec = Recording(recorder)
    answer = call_service(node, node.create_client(Trigger, f"{recorder}/start"), Trigger.Request(), timeout)
    if not answer.success:
        raise ValueError(f"{recorder}/start refused: {answer.message}")
    rec.bag = answer.message.split()[0] if answer.message.split() else ""
    if on_start is not None:
        on_start(rec.bag)
    try:
        yield rec
    finally:
        try:
            stop = call_service(node, node.create_client(Trigger, f"{recorder}/stop"), Trigger.Request(),
                                min(timeout, STOP_TIMEOUT_S))
            rec.stopped, rec.stop_message = bool(stop.success), str(stop.message)
        except TimeoutError as exc:
            rec.stop_message = str(exc)


#: How long the recorder's stop is waited for, s: a recorder killed mid-grind must not hold the
#: client up for the whole service timeout.
STOP_TIMEOUT_S = 10.0


def _follow_job(node: Node, sequencer: str, outcomes: list[dict[str, Any]], stamp_ns: int, done_timeout: float,
                heard: list[float], on_update: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Spin until the sequencer's final outcome for the request answered at ``stamp_ns``; call
    ``on_update`` with each outcome of it. Raises TimeoutError when the sequencer goes silent or
    the job outlasts ``done_timeout`` (s). Ctrl-C cancels the job (``sequencer``/cancel)."""
    seen = 0
    end = time.monotonic() + done_timeout
    try:
        while True:
            mine = [o for o in outcomes if o.get("plan_stamp_ns") == stamp_ns]
            for o in mine[seen:]:
                if on_update is not None:
                    on_update(o)
            seen = len(mine)
            if mine and mine[-1].get("final"):
                return mine[-1]
            now = time.monotonic()
            if now > end:
                raise TimeoutError(f"the grind did not end within {done_timeout:.0f} s")
            if now - heard[0] > SEQUENCER_SILENCE_S and not _heard_in_backlog(node, heard):
                raise TimeoutError(f"{sequencer} went silent: no progress for {SEQUENCER_SILENCE_S:.0f} s "
                                   f"(killed or hung?)")
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        res = call_service(node, node.create_client(Trigger, f"{sequencer}/cancel"), Trigger.Request(), 10.0)
        print(f"interrupted: {res.message}", flush=True)
        raise


def _heard_in_backlog(node: Node, heard: list[float], most: int = 200) -> bool:
    """Serve what already waits for ``node`` (up to ``most`` callbacks) and say whether the
    sequencer's progress was among it: a client starved for seconds on a loaded machine finds
    the progress it missed queued, which is not the sequencer's silence."""
    before = heard[0]
    for _ in range(most):
        rclpy.spin_once(node, timeout_sec=0.0)
        if heard[0] != before:
            return True
    return False


def _request(node: Node, sequencer: str, service: str, req: GetPlan.Request, timeout: float, wait: bool,
             done_timeout: float, on_update: Callable[[dict[str, Any]], None] | None = None
             ) -> tuple[GetPlan.Response, dict[str, Any]]:
    """Call ``sequencer``/``service`` and (``wait``) follow the job to its end: (answer, the
    job's last outcome; for a refusal, the refusal)."""
    outcomes: list[dict[str, Any]] = []
    heard = [time.monotonic()]

    def on_outcome(m: String) -> None:
        try:
            outcomes.append(json.loads(m.data))
        except ValueError:
            pass

    def on_progress(_m: Float64) -> None:
        heard[0] = time.monotonic()

    node.create_subscription(String, f"{sequencer}/outcome", on_outcome, HISTORY)
    node.create_subscription(Float64, f"{sequencer}/progress", on_progress, 10)
    answer = call_service(node, node.create_client(GetPlan, f"{sequencer}/{service}"), req, timeout)
    stamp_ns = stamp_to_ns(answer.plan.header.stamp)
    heard[0] = time.monotonic()
    if answer.plan.poses and not wait:
        return answer, {}
    if not answer.plan.poses:  # the refusal's reason comes as its outcome
        end = time.monotonic() + 2.0
        while time.monotonic() < end and not any(o.get("plan_stamp_ns") == stamp_ns for o in outcomes):
            rclpy.spin_once(node, timeout_sec=0.05)
        mine = [o for o in outcomes if o.get("plan_stamp_ns") == stamp_ns]
        return answer, mine[-1] if mine else {"state": "refused", "message": f"see {sequencer}'s log"}
    return answer, _follow_job(node, sequencer, outcomes, stamp_ns, done_timeout, heard, on_update)


@contextmanager
def grind_client_node(name: str) -> Iterator[Node]:
    """rclpy initialised with Python's own SIGINT handling (Ctrl-C raises KeyboardInterrupt and
    the context stays up to cancel the running grind) and a node ``name`` for the block
    (:func:`~geo_dmp_ros.tools.client_node.client_node`)."""
    with client_node(name, unique=False, signal_handler_options=SignalHandlerOptions.NO) as node:
        yield node


def request_grind(start: Sequence[float], goal: Sequence[float], frame_id: str = "world",
                  sequencer: str = "/grind_sequencer", wait: bool = True, timeout: float = 30.0,
                  done_timeout: float = 900.0, recorder: str | None = None,
                  on_record: Callable[[str], None] | None = None) -> GrindOutcome:
    """Ask ``sequencer`` for a grind from ``start`` to ``goal`` (world points on the part, m).
    With ``wait``, follow it until it ends (transit, touch-down, pass, lift-off). With
    ``recorder`` (a demo_recorder node, e.g. ``/demo_recorder``), record it to a bag (see
    :func:`recording`; ``on_record(bag path)`` when the recording starts)."""
    with grind_client_node("geo_dmp_grind_client") as node:
        return grind_with(node, start, goal, frame_id, sequencer, wait, timeout, done_timeout, recorder, on_record)


def grind_with(node: Node, start: Sequence[float], goal: Sequence[float], frame_id: str = "world",
               sequencer: str = "/grind_sequencer", wait: bool = True, timeout: float = 30.0,
               done_timeout: float = 900.0, recorder: str | None = None,
               on_record: Callable[[str], None] | None = None) -> GrindOutcome:
    """:func:`request_grind` through an existing ``node`` (several jobs from one process)."""
    if recorder is not None and not wait:
        raise ValueError("recording a grind needs wait (the bag would stop before the grind ends)")
    with scoped(node), recording(node, recorder, timeout, on_record) as rec:
        answer, out = _request(node, sequencer, "grind", plan_request(start, goal, frame_id), timeout, wait,
                               done_timeout)
    bag, warning = _recorded(rec)
    n = len(answer.plan.poses)
    if not n:
        return GrindOutcome(False, 0, False, out.get("message", "refused"), 0.0, bag, warning)
    if not wait:
        return GrindOutcome(True, n, True, f"accepted by {sequencer}", 0.0)
    passes = out.get("passes") or [{}]
    return GrindOutcome(True, n, out.get("state") == "done", f"{out.get('state')}: {out.get('message')}",
                        float(passes[-1].get("final_progress", 0.0)), bag, warning)


@dataclass(frozen=True)
class PassOutcome:
    """One pass of a coverage run: its place in the sequence, its ends (world, m), what came of it."""

    index: int
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    samples: int
    completed: bool
    message: str
    final_progress: float
    seconds: float


@dataclass(frozen=True)
class CoverageOutcome:
    """What a coverage run came to: the generator's plan (or refusal), each pass run, the lift."""

    planned: bool
    message: str
    planned_passes: int
    passes: list[PassOutcome] = field(default_factory=list)
    lift_message: str = ""
    bag: str = ""
    recording_warning: str = ""

    @property
    def completed(self) -> bool:
        """Every planned pass ran to its end and the tool was lifted off afterwards."""
        return (self.planned and len(self.passes) == self.planned_passes and all(p.completed for p in self.passes)
                and not self.lift_message)

    @property
    def passes_done(self) -> int:
        """Passes that ran to their end."""
        return sum(p.completed for p in self.passes)

    def summary(self, timed: bool = False) -> str:
        """Passes done of those planned (``timed``: and their seconds), whether the tool was
        lifted off, and the plan."""
        done = self.passes_done
        took = f" in {sum(p.seconds for p in self.passes):.1f} s" if timed else ""
        lifted = "yes" if not self.lift_message else f"no ({self.lift_message})"
        return f"{done}/{self.planned_passes} passes done{took}; lifted off: {lifted}; plan: {self.message}"

    @property
    def why_not(self) -> str:
        """Why the coverage did not run to its end ("" when it did): the first failed pass, or
        the lift-off."""
        if self.completed:
            return ""
        failed = next((p for p in self.passes if not p.completed), None)
        if failed is not None:
            return f"pass {failed.index + 1} failed: {failed.message}"
        if self.lift_message:
            return f"the tool was not lifted off: {self.lift_message}"
        return f"{len(self.passes)} of {self.planned_passes} passes ran"


def request_coverage(step_over: float, start: Sequence[float] | None = None, goal: Sequence[float] | None = None,
                     width: float = 0.0, frame_id: str = "world", generator: str = "/trajectory_generator",
                     sequencer: str = "/grind_sequencer", timeout: float = 30.0, done_timeout: float = 7200.0,
                     on_pass: Callable[[PassOutcome, int], None] | None = None,
                     force_mode: str | None = None, recorder: str | None = None,
                     on_record: Callable[[str], None] | None = None) -> CoverageOutcome:
    """Cover the demonstrated area through ``sequencer``/cover: set the generator's
    ``coverage_width`` (``width`` m with ``start``/``goal``: only the rectangle with the edge
    start-goal and this extent to its left; else 0, the whole support) and, unless None, its
    ``force_mode`` (field, mean or newtons); ask for passes at ``step_over`` m (0 = the
    generator's default), first from ``start`` towards ``goal`` or the generator's choice when
    both are None; follow them to the end. ``on_pass(outcome, planned)`` after each pass.
    ``recorder``, ``on_record``: record the passes to one bag, as :func:`request_grind`."""
    if (start is None) != (goal is None):
        raise ValueError("give both start and goal, or neither")
    with grind_client_node("geo_dmp_coverage_client") as node:
        return cover_with(node, step_over, start, goal, width, frame_id, generator, sequencer, timeout, done_timeout,
                          on_pass, force_mode, recorder, on_record)


def cover_with(node: Node, step_over: float, start: Sequence[float] | None = None,
               goal: Sequence[float] | None = None, width: float = 0.0, frame_id: str = "world",
               generator: str = "/trajectory_generator", sequencer: str = "/grind_sequencer", timeout: float = 30.0,
               done_timeout: float = 7200.0, on_pass: Callable[[PassOutcome, int], None] | None = None,
               force_mode: str | None = None, recorder: str | None = None,
               on_record: Callable[[str], None] | None = None) -> CoverageOutcome:
    """:func:`request_coverage` through an existing ``node`` (several jobs from one process)."""
    if (start is None) != (goal is None):
        raise ValueError("give both start and goal, or neither")
    set_parameter(node, generator, "coverage_width", width if start is not None else 0.0, timeout)
    if force_mode is not None:
        set_parameter(node, generator, "force_mode", force_mode, timeout)
    zero = (0.0, 0.0, 0.0)
    req = plan_request(start if start is not None else zero, goal if goal is not None else zero, frame_id,
                       step_over)
    reported = [0]

    def on_update(o: dict[str, Any]) -> None:
        for rec in o.get("passes", [])[reported[0]:]:
            if on_pass is not None:
                on_pass(_pass_outcome(rec), int(o.get("planned_passes", 0)))
        reported[0] = max(reported[0], len(o.get("passes", [])))

    with scoped(node), recording(node, recorder, timeout, on_record) as rec:
        answer, out = _request(node, sequencer, "cover", req, timeout, True, done_timeout, on_update)
    bag, warning = _recorded(rec)
    if not answer.plan.poses:
        return CoverageOutcome(False, out.get("message", "refused"), 0, bag=bag, recording_warning=warning)
    return CoverageOutcome(True, out.get("plan_summary", ""), int(out.get("planned_passes", 0)),
                           [_pass_outcome(r) for r in out.get("passes", [])], out.get("lift_message", ""), bag,
                           warning)


def _recorded(rec: Recording | None) -> tuple[str, str]:
    """(bag, warning) of a recording, ("", "") when none was asked for."""
    return ("", "") if rec is None else (rec.bag, rec.warning)


def _pass_outcome(rec: dict[str, Any]) -> PassOutcome:
    return PassOutcome(int(rec["index"]), tuple(rec["start"]), tuple(rec["goal"]), int(rec["samples"]),
                       bool(rec["completed"]), str(rec["message"]), float(rec["final_progress"]),
                       float(rec["seconds"]))


def reproduce(first_pose: PoseStamped, stepper: str = "/dmp_stepper", tool_frame: str = "tool_pen_tcp",
              timeout: float = 30.0, done_timeout: float = 600.0, recorder: str | None = None,
              on_record: Callable[[str], None] | None = None) -> GrindOutcome:
    """Run a stepper that learned from a demonstration: hover above its first pose, start, wait
    (``recorder``, ``on_record``: record it all to a bag, as :func:`request_grind`)."""
    rclpy.init()
    node = rclpy.create_node("geo_dmp_reproduce_client")
    try:
        return reproduce_with(node, first_pose, stepper, tool_frame, timeout, done_timeout, recorder, on_record)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def reproduce_with(node: Node, first_pose: PoseStamped, stepper: str = "/dmp_stepper",
                   tool_frame: str = "tool_pen_tcp", timeout: float = 30.0, done_timeout: float = 600.0,
                   recorder: str | None = None, on_record: Callable[[str], None] | None = None) -> GrindOutcome:
    """:func:`reproduce` through an existing ``node`` (several reproductions from one process)."""
    with scoped(node), recording(node, recorder, timeout, on_record) as rec:
        why = hover_above(node, first_pose, tool_frame)
        if not why:
            started, message, progress = start_and_wait(node, stepper, True, timeout, done_timeout)
    bag, warning = _recorded(rec)
    if why:
        return GrindOutcome(True, 0, False, why, 0.0, bag, warning)
    return GrindOutcome(True, 0, started, message, progress, bag, warning)


#: After the simulation's reset, how long the controller is given to read the joints where they
#: jumped to before it is enabled again (it holds what it measures when enabled), s: ~12 of its
#: cycles; and how long the jump is waited for at most (none: the arm was already at the start).
RESET_SETTLE_S = 0.1
RESET_JUMP_TIMEOUT_S = 2.0
#: A joint that moved more than this (rad) between two joint_states: the reset has taken effect.
RESET_JUMP_RAD = 0.01


def restart_cell(node: Node, sim: str = "/sim_bridge", controller: str = "/impedance_controller",
                 timeout: float = 10.0) -> str:
    """Bring a simulated cell back to its start configuration between two runs, as if it had
    just come up: the controller disabled (nothing commanded while the simulation jumps), the
    simulation reset (``sim``/reset), and once ``joint_states`` show the jump (or after
    :data:`RESET_JUMP_TIMEOUT_S` without one: the arm was at the start already) and
    :data:`RESET_SETTLE_S` more, the controller enabled again, holding where the arm now is.
    Returns the controller's answer; raises ValueError when a service refuses, TimeoutError
    when one does not answer within ``timeout`` (s)."""
    import numpy as np
    from sensor_msgs.msg import JointState
    from std_srvs.srv import SetBool

    from ..nodes.qos import SENSOR

    latest: list[np.ndarray] = []

    def on_joints(m: JointState) -> None:
        latest[:] = [np.asarray(m.position, dtype=float)]

    def enable(on: bool) -> str:
        answer = call_service(node, node.create_client(SetBool, f"{controller}/enable"), SetBool.Request(data=on),
                              timeout)
        if not answer.success:
            raise ValueError(f"{controller}/enable {str(on).lower()} refused: {answer.message}")
        return str(answer.message)

    def spin(seconds: float, until: Callable[[], bool] = lambda: False) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not until():
            rclpy.spin_once(node, timeout_sec=0.01)

    with scoped(node):
        node.create_subscription(JointState, "joint_states", on_joints, SENSOR)
        enable(False)
        spin(1.0, lambda: bool(latest))
        before = latest[0] if latest else None
        answer = call_service(node, node.create_client(Trigger, f"{sim}/reset"), Trigger.Request(), timeout)
        if not answer.success:
            raise ValueError(f"{sim}/reset refused: {answer.message}")

        def jumped() -> bool:
            return (before is not None and bool(latest) and latest[0].shape == before.shape
                    and float(np.abs(latest[0] - before).max()) > RESET_JUMP_RAD)

        spin(RESET_JUMP_TIMEOUT_S, jumped)
        spin(RESET_SETTLE_S)
        return enable(True)


__all__ = ["CoverageOutcome", "GrindOutcome", "PassOutcome", "Recording", "cover_with", "grind_client_node",
           "grind_with", "recording", "reproduce", "reproduce_with", "request_coverage", "request_grind",
           "restart_cell"]
