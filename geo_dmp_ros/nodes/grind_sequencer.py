"""grind_sequencer: one service call grinds from A to B, or covers the demonstrated area.

A grind is a sequence: plan the reference, lift to a safe height, transit above the start,
touch down, let the stepper learn the reference, run the pass, lift off. This node owns that
sequence, so a user (or a cell's HMI) needs nothing but ``ros2 service call``::

    ros2 service call /grind_sequencer/grind nav_msgs/srv/GetPlan \\
      "{start: {header: {frame_id: world}, pose: {position: {x: 0.55, y: -0.05, z: 0.24}}},
        goal: {header: {frame_id: world}, pose: {position: {x: 0.65, y: 0.05, z: 0.24}}}}"

Services
    ``~/grind`` (nav_msgs/srv/GetPlan): grind from ``start`` to ``goal`` (positions on the
    part in ``header.frame_id``, default ``world``; the orientation comes from the encoded
    field). The node asks ``<generator>/plan_grind`` for the reference and answers at once:
    the planned Path when the grind is accepted, an empty Path when it is refused (no model, a
    point off the support, another grind running, ...; the reason on ``~/status``,
    ``~/outcome`` and in the log). An accepted grind then runs in the background.
    ``~/cover`` (nav_msgs/srv/GetPlan): cover the demonstrated area with passes, as the
    generator's ``~/plan_coverage`` tiles it (``tolerance`` = step-over, m, 0 = the generator's
    default; ``start`` and ``goal`` = the first pass and its direction, or both (0, 0, 0) for
    the generator's choice; its ``coverage_width`` and ``force_mode`` parameters apply).
    Answers the passes (2 N poses: start and goal of each) or an empty Path; then runs each pass
    as ``~/grind`` does, lifting between them. The first pass that fails ends the sequence.
    ``~/cancel`` (std_srvs/srv/Trigger): stop the running grind safely. A transit stops where it
    is, with zero force (the controller holds the arm); a running pass is stopped with the
    stepper's ``~/stop`` (its stream ends with zero force); then the tool is lifted off.
    Refused when nothing runs.
Publishes
    ``~/status`` (the one status convention, :mod:`.status`: JSON ``state`` and ``reason``,
    reliable, transient local, depth 10); states: idle, refused, accepted, approaching,
    grinding, lifting, done, failed, cancelled. A job's statuses carry its ``job`` (the id).
    ``~/progress`` (std_msgs/Float64, 5 Hz while a grind runs): the passes done plus the
    running pass's progress, over the passes planned (0 .. 1).
    ``~/outcome`` (std_msgs/String, reliable, transient local, depth 10): a JSON object after
    each pass and at the end (``"final": true``): ``id``, ``kind`` (grind or cover),
    ``plan_stamp_ns`` (the answer's ``plan.header.stamp``, which identifies the request),
    ``state``, ``message``, ``planned_passes``, ``passes`` (index, start, goal, samples,
    completed, message, final_progress, seconds), ``lift_message`` ("" = lifted off). A refused
    request gets one final outcome with state ``refused``.
Parameters
    ``generator`` (/trajectory_generator), ``stepper`` (/dmp_stepper), ``controller``
    (/impedance_controller): the nodes it drives. ``tool_frame`` (tool_disc_tcp): frame of the
    zero-force set-points of the transit. ``lift`` (m, 0.03): lift after a pass and before a
    transit. ``lockstep`` (false): pace the transit by the controller's cycles (a cell brought
    up with ``--lockstep``). ``service_timeout`` (s, 30): for each call to the other nodes.
    ``pass_timeout`` (s, 600): the longest a pass may run.

The motions run in a thread of their own on a second node (``grind_sequencer_motion``, spun
by that thread), so this node's executor stays free for ``~/cancel`` while they run.
"""
from __future__ import annotations

import json
import threading
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import rclpy
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from .conversions import stamp_to_ns
from .grind_motion import CANCELLED, call_service, hover_above, lift_off, plan_request, start_and_wait, wait_learned
from .qos import SENSOR
from .runner import run_node
from .status import STATUS_QOS, Status, StatusPublisher, status_collector

#: ``~/outcome`` (as ``~/status``): a late subscriber gets the recent history.
HISTORY = STATUS_QOS


@dataclass
class PassRecord:
    """One pass as it ran: its place, its ends (m), what came of it."""

    index: int
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    samples: int = 0
    completed: bool = False
    message: str = ""
    final_progress: float = 0.0
    seconds: float = 0.0


@dataclass
class Job:
    """A grind or a coverage the node accepted, and how far it has come."""

    id: int
    kind: str  # "grind" | "cover"
    plan_stamp_ns: int
    frame: str
    passes: list[PassRecord]
    cancel: threading.Event = field(default_factory=threading.Event)
    done: list[PassRecord] = field(default_factory=list)
    running_progress: float = 0.0
    state: str = "accepted"
    message: str = ""
    lift_message: str = ""
    plan_summary: str = ""

    def outcome(self, final: bool) -> dict[str, Any]:
        return {"id": self.id, "kind": self.kind, "plan_stamp_ns": self.plan_stamp_ns, "state": self.state,
                "final": final, "message": self.message, "planned_passes": len(self.passes),
                "passes": [asdict(p) for p in self.done], "lift_message": self.lift_message,
                "plan_summary": self.plan_summary}


def _xyz(pose: Any) -> tuple[float, float, float]:
    p = pose.pose.position
    return (float(p.x), float(p.y), float(p.z))


def _range(lo: float, hi: float, text: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi)])


class GrindSequencer(Node):
    """Owns the grind sequence (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("grind_sequencer")
        self.declare_parameter("generator", "/trajectory_generator")
        self.declare_parameter("stepper", "/dmp_stepper")
        self.declare_parameter("controller", "/impedance_controller")
        self.declare_parameter("tool_frame", "tool_disc_tcp")
        self.declare_parameter("lift", 0.03, _range(0.005, 0.2, "lift after a pass and before a transit, m"))
        self.declare_parameter("lockstep", False)
        self.declare_parameter("service_timeout", 30.0, _range(1.0, 600.0, "each call to another node, s"))
        self.declare_parameter("pass_timeout", 600.0, _range(1.0, 7200.0, "the longest a pass may run, s"))
        self._lock = threading.Lock()
        self._job: Job | None = None
        self._jobs = 0
        self._stepper_status: list[Status] = []
        self._status_pub = StatusPublisher(self)
        self._outcome_pub = self.create_publisher(String, "~/outcome", HISTORY)
        self._progress_pub = self.create_publisher(Float64, "~/progress", 10)
        gp = self.get_parameter
        # Kept on this node (spun all the time): the history is never mistaken for news.
        self.create_subscription(String, f"{gp('stepper').value}/status",
                                 status_collector(self._stepper_status), STATUS_QOS)
        self.create_subscription(Float64, "grind/progress", self._on_pass_progress, SENSOR)
        self.create_service(GetPlan, "~/grind", self._on_grind)
        self.create_service(GetPlan, "~/cover", self._on_cover)
        self.create_service(Trigger, "~/cancel", self._on_cancel)
        self.create_timer(0.2, self._publish_progress)
        # The motions' own node, spun only by the thread that runs them (and by a request's
        # planning call, which runs only while no job does).
        self._motion = rclpy.create_node("grind_sequencer_motion", context=self.context)
        self._plan_client = self._motion.create_client(GetPlan, f"{gp('generator').value}/plan_grind")
        self._cover_client = self._motion.create_client(GetPlan, f"{gp('generator').value}/plan_coverage")
        self._status("idle", "waiting for ~/grind or ~/cover")

    # -- what it says --------------------------------------------------------------------------
    def _status(self, state: str, text: str, job: int | None = None) -> None:
        self._status_pub.publish(state, text, **({} if job is None else {"job": job}))
        # rclpy ties a severity to each call site: one call per level.
        if state in ("refused", "failed"):
            self.get_logger().warning(f"{state}: {text}")
        else:
            self.get_logger().info(f"{state}: {text}")

    def _publish_outcome(self, job: Job, final: bool) -> None:
        self._outcome_pub.publish(String(data=json.dumps(job.outcome(final))))

    def _on_pass_progress(self, msg: Float64) -> None:
        job = self._job
        if job is not None:
            job.running_progress = float(msg.data)

    def _publish_progress(self) -> None:
        job = self._job
        if job is None or not job.passes:
            return
        done = sum(p.completed for p in job.done)
        value = min(1.0, (done + min(job.running_progress, 1.0)) / len(job.passes))
        self._progress_pub.publish(Float64(data=value))

    # -- requests ------------------------------------------------------------------------------
    def _refuse(self, kind: str, resp: GetPlan.Response, reason: str) -> GetPlan.Response:
        resp.plan.poses = []
        self._jobs += 1
        job = Job(self._jobs, kind, stamp_to_ns(resp.plan.header.stamp), resp.plan.header.frame_id, [])
        job.state, job.message = "refused", reason
        self._status("refused", f"{kind} {job.id}: {reason}", job.id)
        self._publish_outcome(job, final=True)
        return resp

    def _accept(self, kind: str, req: GetPlan.Request, resp: GetPlan.Response) -> GetPlan.Response:
        """Plan the request (``kind`` grind or cover) and, if the generator accepts it, start the
        job's thread; answer the plan (empty = refused)."""
        resp.plan.header.frame_id = req.start.header.frame_id or "world"
        resp.plan.header.stamp = self.get_clock().now().to_msg()
        with self._lock:
            if self._job is not None:
                return self._refuse(kind, resp, f"busy: {self._job.kind} {self._job.id} is {self._job.state} "
                                                f"(~/cancel it first)")
            self._job = Job(0, kind, 0, "", [])  # a placeholder: no second request while this one plans
        try:
            plan = self._plan(kind, req)
        except (TimeoutError, ValueError) as exc:
            self._job = None
            return self._refuse(kind, resp, str(exc))
        if not plan.plan.poses:
            self._job = None
            said = self._generator_said()
            gen = self.get_parameter("generator").value
            return self._refuse(kind, resp, f"the generator refused: {said}" if said
                                else f"the generator refused (see {gen}'s log)")
        poses = list(plan.plan.poses)
        if kind == "grind":
            passes = [PassRecord(0, _xyz(req.start), _xyz(req.goal), len(poses))]
        else:
            passes = [PassRecord(k // 2, _xyz(poses[k]), _xyz(poses[k + 1])) for k in range(0, len(poses) - 1, 2)]
        self._jobs += 1
        job = Job(self._jobs, kind, stamp_to_ns(resp.plan.header.stamp), resp.plan.header.frame_id, passes)
        job.message = f"{len(passes)} pass{'es' if len(passes) != 1 else ''} planned"
        job.plan_summary = self._generator_said() if kind == "cover" else f"{len(poses)} samples"
        self._job = job
        resp.plan.poses = poses
        self._status("accepted", f"{kind} {job.id}: {job.message}", job.id)
        self._publish_outcome(job, final=False)
        threading.Thread(target=self._run, args=(job, poses), name=f"{kind}-{job.id}", daemon=True).start()
        return resp

    def _plan(self, kind: str, req: GetPlan.Request) -> GetPlan.Response:
        timeout = float(self.get_parameter("service_timeout").value)
        if kind == "grind":
            return call_service(self._motion, self._plan_client, req, timeout)
        return call_service(self._motion, self._cover_client, req, timeout)

    def _generator_said(self) -> str:
        """The generator's latest word on its ``~/status`` ("" if none within 1 s): why it
        refused, or a coverage's summary."""
        said: list[Status] = []
        gen = self.get_parameter("generator").value
        sub = self._motion.create_subscription(String, f"{gen}/status", status_collector(said), STATUS_QOS)
        try:
            end = time.monotonic() + 1.0
            while time.monotonic() < end and not said:
                rclpy.spin_once(self._motion, timeout_sec=0.05)
            # The rest of the latched history comes in the same burst.
            for _ in range(5):
                rclpy.spin_once(self._motion, timeout_sec=0.02)
        finally:
            self._motion.destroy_subscription(sub)
        return said[-1].text if said else ""

    def _on_grind(self, req: GetPlan.Request, resp: GetPlan.Response) -> GetPlan.Response:
        return self._accept("grind", req, resp)

    def _on_cover(self, req: GetPlan.Request, resp: GetPlan.Response) -> GetPlan.Response:
        return self._accept("cover", req, resp)

    def _on_cancel(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        job = self._job
        if job is None or job.id == 0:
            resp.success, resp.message = False, "nothing to cancel: no grind is running"
            return resp
        job.cancel.set()
        resp.success, resp.message = True, f"cancelling {job.kind} {job.id} ({job.state})"
        self._status("cancelled", f"{job.kind} {job.id}: cancel requested while {job.state}", job.id)
        return resp

    # -- the sequence (its own thread) ---------------------------------------------------------
    def _run(self, job: Job, poses: list) -> None:
        try:
            self._sequence(job, poses)
        except Exception as exc:  # noqa: BLE001 - reported; the node takes the next request
            job.state, job.message = "failed", f"the sequence failed: {type(exc).__name__}: {exc}"
        finally:
            self._status(job.state, f"{job.kind} {job.id}: {job.message}", job.id)
            self._publish_outcome(job, final=True)
            with self._lock:
                self._job = None
            self._status("idle", "waiting for ~/grind or ~/cover")

    def _sequence(self, job: Job, poses: list) -> None:
        gp = self.get_parameter
        stepper, controller = gp("stepper").value, gp("controller").value
        tool_frame, lift, lockstep = gp("tool_frame").value, float(gp("lift").value), bool(gp("lockstep").value)
        timeout, pass_timeout = float(gp("service_timeout").value), float(gp("pass_timeout").value)
        cancelled = job.cancel.is_set
        for rec in job.passes:
            t0 = time.monotonic()
            job.running_progress = 0.0
            since = len(self._stepper_status)
            why = ""
            if job.kind == "cover":  # each pass's reference (a grind's was planned on acceptance)
                ref = call_service(self._motion, self._plan_client, plan_request(rec.start, rec.goal, job.frame), timeout)
                poses = list(ref.plan.poses)
                rec.samples = len(poses)
                if not poses:
                    why = f"plan refused: {self._generator_said() or 'see the generator log'}"
            if not why:
                job.state = "approaching"
                self._status("approaching", f"{job.kind} {job.id}: pass {rec.index + 1}/{len(job.passes)}: "
                                            f"transit and touch-down above {rec.start}", job.id)
                why = hover_above(self._motion, poses[0], tool_frame, lift=lift, controller=controller,
                                  lockstep=lockstep, cancel=cancelled)
            if not why:
                why = wait_learned(self._motion, self._stepper_status, since, rec.samples, timeout, cancelled,
                                   spin=False)
            ok, message, progress = False, why, 0.0
            if not why:
                job.state = "grinding"
                self._status("grinding", f"{job.kind} {job.id}: pass {rec.index + 1}/{len(job.passes)}", job.id)
                ok, message, progress = start_and_wait(self._motion, stepper, True, timeout, pass_timeout,
                                                       controller=controller, cancel=cancelled)
            rec.completed, rec.message, rec.final_progress = ok, message, progress
            rec.seconds = time.monotonic() - t0
            job.done.append(rec)
            self._publish_outcome(job, final=False)
            if not ok:
                break
        job.state = "lifting"
        job.lift_message = lift_off(self._motion, tool_frame, lift=lift, frame=job.frame, controller=controller,
                                    lockstep=lockstep)
        completed = sum(p.completed for p in job.done)
        last = job.done[-1] if job.done else None
        if completed == len(job.passes) and not job.lift_message:
            job.state = "done"
            job.message = f"{completed}/{len(job.passes)} passes done; {last.message if last else ''}"
        elif cancelled() or (last is not None and last.message.startswith(CANCELLED)):
            job.state = "cancelled"
            job.message = f"cancelled after {completed}/{len(job.passes)} passes"
        else:
            job.state = "failed"
            failed = next((p for p in job.done if not p.completed), None)
            job.message = (f"pass {failed.index + 1}/{len(job.passes)} failed: {failed.message}" if failed is not None
                           else f"the tool was not lifted off: {job.lift_message}")
        if job.lift_message and job.state != "failed":
            job.message += f"; not lifted off: {job.lift_message}"

    def destroy_node(self) -> None:
        job = self._job
        if job is not None:
            job.cancel.set()
        self._motion.destroy_node()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(GrindSequencer, args)


__all__ = ["GrindSequencer", "Job", "PassRecord", "main"]
