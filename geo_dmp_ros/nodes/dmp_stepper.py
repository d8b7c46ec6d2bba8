"""dmp_stepper: learn a grinding skill, then stream its set-points at 1 kHz, fed back by the robot.

The skill is learned from the latest ``grind/reference`` (the trajectory generator's planned
position-orientation-force reference, see :mod:`geo_dmp_ros.nodes.reference_msgs`) or from one
recorded demonstration (parameter ``demo_bag``, or ``demo_csv``: the paper's single-trajectory
path, e.g. the chamfer). Whichever source arrived last is the one learned. On ``~/start`` a
dedicated thread sleeping to *absolute* deadlines streams ``grind/desired_pose`` and
``grind/desired_wrench``; each period it feeds the latest measured ``tool_pose`` to the skill:

- ``geo`` (:class:`~geo_dmp_ros.core.skill.SynchronizedSkill`): one progress variable for
  position, orientation and force, advanced only while the robot keeps up (phase stopping). If
  the robot is held back the set-point waits for it.
- ``quat`` / ``riemannian`` (:class:`~geo_dmp_ros.core.skill.TimeIndexedSkill`, the paper's
  time-based baselines): their clock keeps running. They are stepped (``fast_step``, ~20 us of
  float maths) at ``baseline_step_hz`` (dt = 1/baseline_step_hz, default 250 Hz, the rate the
  offline experiment integrates them at) and the stream interpolates between consecutive steps
  (one baseline step of delay). By default they run on their own state (``baseline_feedback``
  false: the skill started with ``feedback=False`` continues from its own state, the open-loop
  DMP), as a time-indexed DMP runs on a robot. With ``baseline_feedback`` true the measured
  pose and its finite-difference velocity replace the DMP state, as the offline experiment's
  hold scenario does; in this cell that loop runs away (the controller follows a set-point that leads the
  measured pose by the measured velocity: a quat chamfer pass accelerated to 0.2 m/s off the
  part in 2 s), so it is for study only.

Timing: the period is ``1/rate_hz``; deadline k is ``t0 + k * period`` (``time.monotonic_ns``).
A late tick publishes at once; whole missed periods are skipped and counted, not made up: the
next set-point is one period on from the last, so a stall never turns into a burst or a jump. The
stream's time is its ticks, not the clock: while it stalled the arm held its last set-point (and
when the whole machine stalled, the simulation stood still too), so where the pass goes on is
where it was. Making up the stalled time instead moved the set-point ahead at once: a 120 ms stall
of the whole cell made up 50 ms at 20 mm/s (the old ``MAX_CATCHUP_S``), and the jolt took the
measured force from 20 N to 6 N on the coated part (test_host_stall checks the step on the curved
one).

Policy
    * Everything takes effect at the next ``~/start``: a reference (or bag, CSV, ``method``)
      received while a pass runs is *queued*, learned when the pass ends and used by the next
      start; the running pass is never swapped. ``~/start`` is refused while learning.
    * Every set-point is checked before it is published
      (:func:`~geo_dmp_ros.core.setpoint_stream.check_setpoint`): finite, unit quaternion,
      desired force in [0, ``max_force``] (a regression ripple in [-``negative_force_tolerance``,
      0) is published as 0 N), and a position step from the previous set-point below ``max_jump``.
      A violation stops the stream (status ``fault``); the bad value is never published.
    * The stream ends (pass complete, ``~/stop``, fault, shutdown) with the last valid pose and
      zero desired force, published for :data:`FINAL_PERIODS` periods (best-effort QoS: one
      message may be lost), so the controller stops pressing.
    * Without any ``tool_pose`` the set-points themselves are taken as the measurement (open
      loop), with one warning per start.
    * A pass never hangs. It ends the same way (final zero-force set-points, status
      ``fault: pass N: <why>; streaming stopped at progress ...``) when

      - the impedance controller reports ``fault`` (its safe retract: a lost set-point stream,
        a limit, "no contact within 30 mm", ...) or ``sensor_fault`` on its latched JSON
        status (``controller_status_topic``): ``the controller faulted: <its reason> (state
        fault on /impedance_controller/status)``. The subscription's callback (executor
        thread, one JSON string per controller state change; a fault replayed from the
        controller's history, published before this node subscribed, is no news:
        :class:`~.controller_status.ControllerFaultWatch`) sets the pass's stop event, which
        the loop checks every period anyway: nothing is added per set-point, and the pass ends
        within a period of the callback. ``sensor_lost`` does not end a pass: the controller
        carries on when its sensors are back within its ``sensor_recovery`` (0.5 s) and
        latches ``sensor_fault`` otherwise (and a geo pass waiting on a held arm meets the
        stall bound below). While the controller reports a fault, ``~/start`` is refused (a
        fault latched by a controller that is gone, no publisher left, is not held against a
        start);
      - (``geo`` only) the progress has advanced by no more than :data:`STALL_EPSILON_M`
        (0.1 mm of path) for ``stall_timeout`` s (default 3): ``progress stalled at 0.393 for
        3.0 s ...``. The robot is not following (retracted, disabled, stuck): phase stopping
        makes the set-point wait for it, for ever without this bound. Phase stopping holds the
        set-point legitimately while the arm is held back or the controller's approach closes
        the last millimetre (0.1 s at its 10 mm/s), and the controller's own sensor recovery
        takes 0.5 s; 3 s is well above those, and still far below the client's 600 s. The
        slowest legitimate feed, the chamfer's 17 mm/s at the pass ends at ``speed`` 0.01, makes
        0.5 mm in 3 s, well above the epsilon. The check runs every :data:`STALL_CHECK_PERIODS`
        (50) periods after the set-point is computed: one integer countdown per period, two
        float comparisons per check. The bound counts the stream's own periods (in lockstep its
        simulated time), not the wall clock: a stream thread descheduled for a while does not
        look stalled, since the arm waited for it. The time-based
        baselines' progress is their clock, which always advances, so for them only the
        controller ends a pass early.
    * SIGTERM and Ctrl-C shut down through ``destroy_node``, so a running pass also ends with
      its zero-force set-point.

Real time: while a pass runs the process asks for SCHED_FIFO (``thread_priority``; see
:meth:`DmpStepper._stream_body`), the interpreter switches threads every 100 us instead of
5 ms, the garbage collector's long-lived objects are frozen, and ``tool_pose`` is taken by the
stream thread itself (below), so no executor callback stands between two set-points.

Topics (relative names)
    - sub ``grind/reference`` (sensor_msgs/PointCloud2, reliable + transient local, depth 1)
    - sub ``tool_pose`` (geometry_msgs/PoseStamped in ``frame_id``; best effort, depth 1: the
      newest sample), taken once per period by the stream thread from a companion node
      ``<name>_feedback`` that no executor spins (an rclpy executor spends ~0.3 ms of Python
      per message). Remap it globally (``-r tool_pose:=/robot/tool_pose``); a remap aimed at
      the node by name (``-r dmp_stepper:tool_pose:=...``) does not reach the companion.
      Poses in another frame, non-finite or non-unit are skipped and counted in the final
      status.
    - pub ``grind/desired_pose`` (geometry_msgs/PoseStamped in ``frame_id``, sensor-data QoS)
    - pub ``grind/desired_wrench`` (geometry_msgs/WrenchStamped in ``tool_frame``, sensor-data
      QoS; force.z = desired normal force, N, positive = press; the rest zero)
    - pub ``grind/progress`` (std_msgs/Float64, fraction of the pass in [0, 1], ~``progress_rate_hz``)
    - sub ``controller_status_topic`` (default ``/impedance_controller/status``: the
      controller's ``~/status``, read for its current state: a fault ends a running pass)
    - pub ``~/status`` (the one status convention, :mod:`.status`: JSON, reliable + transient
      local, depth 10, on every change) with ``state`` one of ``idle``, ``learning``,
      ``running``, ``done``, ``refused`` (a request or parameter refused; the state before it
      is kept), ``fault``, and ``reason``. A pass's ``running`` and how it ended (``done``,
      ``fault``, ``idle`` when stopped) carry the field ``pass`` (N as in the ``~/start``
      answer, "started pass N: ...", and the reason starts with ``pass N:``), so a client can
      tell its pass from the latched history; how it ended also carries the pass's counts:
      ``setpoints``, ``seconds`` (of streaming), ``missed_periods``, ``max_late_us``,
      ``progress``, ``pose_holds`` and ``held_periods`` (the phase held for want of a new
      ``tool_pose``: ``pose_hold_after``).

Services (std_srvs/Trigger)
    - ``~/start``: refused (success false, reason) with no skill, while learning, while a
      pass runs, or while the controller reports a fault (see the policy).
    - ``~/stop``: ends the stream (see above); refused when nothing runs.

Parameters (doubles need a decimal point on the command line: ``-p rate_hz:=500.0``)
    ``method`` (geo | quat | riemannian, default geo; anything else refused, the old one kept),
    ``rate_hz`` (double 10-2000, default 1000), ``speed`` (feed factor 0.01-10, default 1),
    ``frame_id`` (world), ``tool_frame`` (tool), ``demo_bag`` / ``demo_csv`` (paths, default
    none; at most one), ``bag_pose_topic`` (tool_pose), ``bag_wrench_topic`` (ft_sensor/wrench),
    ``trim_still`` (bool, default true: learn a bag or CSV from the tool's first motion to its
    last, :meth:`~geo_dmp_ros.core.demonstration.Demonstration.without_still_ends`),
    ``max_force`` (N, default 60), ``max_jump`` (m, default 0.01), ``negative_force_tolerance``
    (N, default 0.5), ``progress_rate_hz`` (default 50), ``baseline_step_hz`` (default 250),
    ``start_from_measured`` (bool, default false: start the DMPs from the measured pose
    instead of the reference's start), ``baseline_feedback`` (bool, default false: see quat /
    riemannian above), ``thread_priority`` (int 0-99, default 50: the stream
    thread asks for SCHED_FIFO at this priority, as ros2_control does for its loop, and falls
    back to normal scheduling with a warning where that is not permitted; 0 = do not ask),
    ``controller_status_topic`` (string, read-only, default ``/impedance_controller/status``:
    the controller status watched for faults, '' = do not watch), ``stall_timeout`` (s,
    double 0-600, default 3.0: a geo pass whose progress has not advanced for this long ends
    with a fault; 0 = never; read at each ``~/start``; in lockstep counted in simulated time),
    ``pose_hold_after`` (s, double 0-1, default 0.012: a geo pass's phase holds while no new
    valid tool_pose has come for this long; 0 = never; read at each ``~/start``; not in
    lockstep), ``legacy_io`` (bool, read-only, default false: publish message objects and take tool_pose
    deserialized, the design before the CDR path, for ``geo-dmp bench cell``), ``lockstep``
    (bool, read-only, default false: see below), ``lockstep_timeout`` (s, default 5: lockstep
    only, no new tool_pose for this long of wall time ends the pass with a fault).

Lockstep (``lockstep`` true, in a cell started with ``scripts/cell_up.sh --lockstep``): the
set-points are stamped and paced in simulated time instead of the wall clock. Each
``tool_pose`` the controller publishes, stamped with its cycle's simulated time T, asks for the
set-points up to T plus the controller's period (the gap between two tool_pose stamps, 8 ms
until two have come); the stream thread then waits for the next one. The skill is fed that
tool_pose for the cycle's set-points, nothing is ever late (no missed periods), and the pass
gives the same result however busy the machine is (docs/robot_cell.md).
"""
from __future__ import annotations

import gc
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from geometry_msgs.msg import PoseStamped, WrenchStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from ..core.demonstration import Demonstration
from ..core.setpoint_stream import P3, Q4, GeoSource, Row, TimeSource, check_setpoint
from ..core.skill import SynchronizedSkill, TimeIndexedSkill, fit_skill
from . import cdr
from . import conversions as conv
from .controller_status import ControllerFaultWatch
from .intake import SubscriptionWaiter
from .parameters import Pending
from .qos import LATEST, SENSOR, best_effort
from .realtime import promoted
from .reference_msgs import REFERENCE_QOS, cloud_to_reference
from .runner import run_node
from .signals import interrupt_on, keep_waking
from .status import StatusPublisher

#: Methods this node runs (``classical`` is an offline baseline only).
STEPPER_METHODS: tuple[str, ...] = ("geo", "quat", "riemannian")
#: Periods for which the final zero-force set-point is repeated.
FINAL_PERIODS = 5
#: A measured orientation further than this from unit norm is ignored.
MEASURED_NORM_TOL = 1e-2
#: tool_pose: best effort (matches any publisher), only the newest sample is kept.
FEEDBACK_QOS = LATEST
#: Lockstep: every tool_pose is kept until taken, in order (each is one control cycle).
LOCKSTEP_FEEDBACK_QOS = best_effort(50)

#: Lockstep: the control period assumed until two tool_pose stamps tell it (the controller's
#: 125 Hz), and the longest gap between two tool_pose stamps taken as one period, ns.
DEFAULT_CYCLE_NS = 8_000_000
MAX_CYCLE_NS = 50_000_000
#: Periods between two stall checks (50 ms at 1 kHz).
STALL_CHECK_PERIODS = 50
#: Path progress (m of the combined progress lambda) below which a geo pass counts as stalled.
STALL_EPSILON_M = 1e-4
#: Default ``pose_hold_after``, s: one and a half of the controller's 8 ms cycles (tool_pose
#: comes once per cycle). A 30-100 ms freeze of the bridge mid-pass (the host once stalled it
#: for 56 ms) put the force up to 12.7-19.8 N off without the hold, 9.3-12.7 N holding after
#: 25 ms, 5.1-6.9 N after 12 ms (the pass's worst elsewhere 4.7-5.7 N; /tmp-free numbers in
#: docs/dmp_stepper.md). No hold came from tool_pose jitter in a pass beside a busy core.
POSE_HOLD_AFTER_S = 0.012


@dataclass
class _Learned:
    skill: SynchronizedSkill | TimeIndexedSkill
    method: str
    source: str
    summary: str


@dataclass
class _Job:
    demo: Demonstration
    method: str
    source: str


@dataclass
class _Run:
    skill: SynchronizedSkill | TimeIndexedSkill
    method: str
    source: str
    speed: float
    period_ns: int
    sub: int
    progress_every: int
    max_force: float
    max_jump: float
    neg_tol: float
    start_from_measured: bool
    baseline_feedback: bool
    priority: int
    stop: threading.Event
    stall_timeout: float = 0.0  # s; 0 = no stall check
    pose_hold_after: float = 0.0  # s without a new tool_pose after which a geo pass's phase holds; 0 = never
    lockstep_timeout: float = 5.0  # s of wall time without a new tool_pose (lockstep only)
    stopped_by: str = "~/stop"
    controller_fault: str = ""  # set (before ``stop``) when the controller's fault ends the pass
    progress: float = 0.0
    published: int = 0
    missed: int = 0
    max_late_ns: int = 0
    held_periods: int = 0  # periods the phase held for want of a new tool_pose
    holds: int = 0  # how many times it started holding
    seconds: float = 0.0  # of streaming, from the first set-point to the end
    outcome: str = ""
    number: int = 0  # the pass's number since the node started (in ~/status and the ~/start answer)


def _counts(run: _Run) -> dict[str, float | int]:
    """The counts a pass's final ``~/status`` carries."""
    return {"setpoints": run.published, "seconds": round(run.seconds, 3), "missed_periods": run.missed,
            "max_late_us": round(run.max_late_ns / 1e3), "progress": round(run.progress, 4),
            "pose_holds": run.holds, "held_periods": run.held_periods}


def _range(lo: float, hi: float, text: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi)])


class DmpStepper(Node):
    """The 1 kHz DMP stepper (see module docstring)."""

    def __init__(self) -> None:
        super().__init__("dmp_stepper")
        dp = self.declare_parameter
        dp("method", "geo", ParameterDescriptor(description="skill: geo (synchronized), quat or riemannian (time-based)",
                                                additional_constraints="one of: " + ", ".join(STEPPER_METHODS)))
        dp("rate_hz", 1000.0, _range(10.0, 2000.0, "set-point rate, Hz"))
        dp("speed", 1.0, _range(0.01, 10.0, "feed factor on the demonstrated speed"))
        dp("frame_id", "world", ParameterDescriptor(description="frame of poses", read_only=True))
        dp("tool_frame", "tool", ParameterDescriptor(description="frame of desired_wrench", read_only=True))
        dp("demo_bag", "", ParameterDescriptor(description="learn from this demonstration bag"))
        dp("demo_csv", "", ParameterDescriptor(description="learn from this demonstration CSV"))
        dp("bag_pose_topic", "tool_pose", ParameterDescriptor(description="pose topic in demo_bag"))
        dp("bag_wrench_topic", "ft_sensor/wrench", ParameterDescriptor(description="wrench topic in demo_bag"))
        dp("trim_still", True, ParameterDescriptor(
            description="learn demo_bag / demo_csv from the tool's first motion to its last (the wait before "
                        "and after, where the recording began and ended, is not part of the skill)"))
        dp("max_force", 60.0, _range(0.0, 1000.0, "largest desired normal force published, N"))
        dp("max_jump", 0.01, _range(1e-5, 1.0, "largest position step between set-points, m"))
        dp("negative_force_tolerance", 0.5, _range(0.0, 10.0, "desired forces in [-tol, 0) go out as 0 N"))
        dp("progress_rate_hz", 50.0, _range(1.0, 1000.0, "grind/progress rate, Hz"))
        dp("baseline_step_hz", 250.0, _range(10.0, 2000.0, "step rate of the time-based baselines, Hz"))
        dp("start_from_measured", False, ParameterDescriptor(description="start the DMPs at the measured pose"))
        dp("baseline_feedback", False, ParameterDescriptor(
            description="quat/riemannian: measured pose and velocity as the DMP state (runs away in the cell)"))
        dp("thread_priority", 50, ParameterDescriptor(
            description="SCHED_FIFO priority of the stream thread (0 = normal scheduling)",
            integer_range=[IntegerRange(from_value=0, to_value=99)]))
        dp("controller_status_topic", "/impedance_controller/status", ParameterDescriptor(
            description="the impedance controller's JSON status: fault or sensor_fault there ends a running pass "
                        "and refuses ~/start ('' = do not watch)", read_only=True))
        dp("legacy_io", False, ParameterDescriptor(
            description="publish rclpy message objects and take tool_pose deserialized (the design before the "
                        "CDR fast path: for comparison in geo-dmp bench cell)", read_only=True))
        dp("lockstep", False, ParameterDescriptor(
            description="lockstep simulation: set-points stamped and paced in simulated time, one control "
                        "cycle ahead of each tool_pose the controller publishes", read_only=True))
        dp("lockstep_timeout", 5.0, _range(0.1, 600.0, "lockstep: no new tool_pose for this long (wall clock) "
                                                       "ends the pass with a fault, s"))
        dp("stall_timeout", 3.0, _range(0.0, 600.0, "a geo pass whose progress has not advanced (0.1 mm) for this "
                                                    "long ends with a fault, s (0 = never)"))
        dp("pose_hold_after", POSE_HOLD_AFTER_S, _range(0.0, 1.0, "a geo pass's phase holds while no new tool_pose "
                                                                  "has come for this long (the robot's state is "
                                                                  "unknown: a stalled driver), s (0 = never)"))

        self.frame_id = str(self.get_parameter("frame_id").value)
        self.tool_frame = str(self.get_parameter("tool_frame").value)
        self.legacy_io = bool(self.get_parameter("legacy_io").value)
        self.lockstep = bool(self.get_parameter("lockstep").value)
        self._pose_writer = cdr.PoseWriter(self.frame_id)
        self._wrench_writer = cdr.WrenchWriter(self.tool_frame)
        self._measured_stamp_ns = -1  # header stamp of the newest valid tool_pose taken
        self._took = False  # whether the last _take_measured found a message
        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        self._learned: _Learned | None = None
        self._job: _Job | None = None
        self._learning: _Job | None = None
        self._demo: tuple[Demonstration, str] | None = None
        self._run: _Run | None = None
        self._passes = 0
        self._thread: threading.Thread | None = None
        self._streaming = False  # from ~/start until the stream's final status (under _cv)
        self._closing = False
        self._state = "idle"
        self._measured: tuple[P3, Q4] | None = None
        self._executor_tid = 0

        self.pub_status = StatusPublisher(self)
        self.pub_pose = self.create_publisher(PoseStamped, "grind/desired_pose", SENSOR)
        self.pub_wrench = self.create_publisher(WrenchStamped, "grind/desired_wrench", SENSOR)
        self.pub_progress = self.create_publisher(Float64, "grind/progress", 10)

        method = str(self.get_parameter("method").value)
        if method not in STEPPER_METHODS:
            self._refuse(f"parameter method {method!r} refused: choose one of {', '.join(STEPPER_METHODS)}; "
                         "keeping geo")
            self.set_parameters([Parameter("method", Parameter.Type.STRING, "geo")])
        self._method = str(self.get_parameter("method").value)
        bag = str(self.get_parameter("demo_bag").value)
        csv = str(self.get_parameter("demo_csv").value)
        if bag and csv:
            raise ValueError("set at most one of demo_bag and demo_csv")
        if bag or csv:
            demo, source = self._load_file(bag, csv)  # a bad file at start-up ends the node
            self._demo = (demo, source)
            self._job = _Job(demo, self._method, source)
        else:
            self._set_status("idle", "no skill yet: publish grind/reference or set demo_bag / demo_csv")
        self._pending_file: Pending[tuple[Demonstration, str]] = Pending()  # loaded on set, queued after
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)

        self.create_subscription(PointCloud2, "grind/reference", self._on_reference, REFERENCE_QOS)
        ctl_topic = str(self.get_parameter("controller_status_topic").value)
        self._controller = (ControllerFaultWatch(self, ctl_topic, on_news=self._on_controller_news)
                            if ctl_topic else None)
        # tool_pose is taken by the stream thread itself, once per period, from a subscription of
        # a companion node that no executor spins: an rclpy executor spends ~0.3 ms of Python
        # (and of the GIL) per message, which at a 1 kHz tool_pose starves the stream.
        self._feedback_node = Node(f"{self.get_name()}_feedback", namespace=self.get_namespace(),
                                   context=self.context, start_parameter_services=False)
        self._feedback = self._feedback_node.create_subscription(PoseStamped, "tool_pose", lambda _m: None,
                                                                 LOCKSTEP_FEEDBACK_QOS if self.lockstep else FEEDBACK_QOS,
                                                                 raw=not self.legacy_io)
        self._feedback_waiter = SubscriptionWaiter(self._feedback_node, [self._feedback])
        self._ignored_poses = 0
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/stop", self._on_stop)
        # Ctrl-C as SIGTERM (run_node): a normal shutdown through destroy_node, so a running pass
        # still ends with its zero-force set-point (rclpy's own SIGINT handler would invalidate
        # the context first). A Python handler runs only when the executor's wait returns: the
        # timer bounds that wait.
        interrupt_on(signal.SIGINT)
        keep_waking(self)
        self._learner = threading.Thread(target=self._learn_loop, name="dmp_learner", daemon=True)
        self._learner.start()
        self.get_logger().info(f"dmp_stepper: method {self._method}, {self.get_parameter('rate_hz').value:g} Hz, "
                               f"frame {self.frame_id}, tool frame {self.tool_frame}")

    # -- status ---------------------------------------------------------------------------------

    def _set_status(self, state: str, reason: str, **fields: object) -> None:
        """Publish ``state``, ``reason`` and ``fields`` on ``~/status`` and log them (never called
        from the 1 kHz loop body)."""
        if state != "refused":
            self._state = state
        text = f"{state}: {reason}"
        try:
            self.pub_status.publish(state, reason, **fields)
        except Exception:  # noqa: BLE001 - the context is gone (Ctrl-C): the log still has it
            pass
        if state in ("refused", "fault"):
            self.get_logger().error(text) if state == "fault" else self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _refuse(self, reason: str) -> str:
        self._set_status("refused", reason)
        return reason

    # -- sources --------------------------------------------------------------------------------

    def _load_file(self, bag: str, csv: str, pose_topic: str | None = None,
                   wrench_topic: str | None = None) -> tuple[Demonstration, str]:
        """The demonstration in ``bag`` (its topics: the given ones, else the parameters') or
        ``csv``, and where it came from."""
        if bag:
            from ..io.bag_demo import read_demo_bag

            demo = read_demo_bag(Path(bag).expanduser(),
                                 pose_topic=pose_topic or str(self.get_parameter("bag_pose_topic").value),
                                 wrench_topic=wrench_topic or str(self.get_parameter("bag_wrench_topic").value))
            source = f"bag {bag}"
        else:
            from ..io.csv_io import read_demo_csv

            demo, source = read_demo_csv(Path(csv).expanduser()), f"CSV {csv}"
        if not self.get_parameter("trim_still").value:
            return demo, source
        # Quat-DMP learns time: the wait before the tool set off (how long the recorder's start
        # took) would shift its whole fit (docs/chamfer_quality.md).
        moving = demo.without_still_ends()
        still_s = demo.duration - moving.duration
        return moving, (f"{source} ({still_s:.3f} s standing still trimmed)" if still_s > 0.0 else source)

    def _queue(self, demo: Demonstration, method: str, source: str) -> None:
        """Queue a learning job (the latest wins); it runs as soon as no pass is running."""
        with self._cv:
            self._demo = (demo, source)
            self._job = _Job(demo, method, source)
            running = self._is_running()
            self._cv.notify_all()
        if running:
            self._set_status("running", f"{method} skill from {source} queued: learned when this pass ends, "
                                        "used at the next ~/start")

    def _on_reference(self, msg: PointCloud2) -> None:
        if msg.header.frame_id not in ("", self.frame_id):
            self._refuse(f"grind/reference in frame {msg.header.frame_id!r} ignored (expected {self.frame_id!r})")
            return
        try:
            demo = cloud_to_reference(msg)
        except ValueError as exc:
            self._refuse(f"grind/reference ignored: {exc}")
            return
        self._queue(demo, self._method, f"grind/reference ({len(demo)} samples)")

    def _file_key(self, changes: dict[str, object]) -> tuple[str, str, str, str] | None:
        """What a change loads, (bag, csv, pose topic, wrench topic) with the values ``changes``
        gives and the stored ones otherwise; ``None`` when it loads no file (neither demo_bag
        nor demo_csv set to a path)."""
        def value(name: str) -> str:
            return str(changes[name] if name in changes else self.get_parameter(name).value)

        bag, csv = value("demo_bag"), value("demo_csv")
        if not (("demo_bag" in changes and bag) or ("demo_csv" in changes and csv)):
            return None
        return bag, csv, value("bag_pose_topic"), value("bag_wrench_topic")

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a change (on-set): the method, and that a new demo_bag / demo_csv loads. Only
        the refusal's status is published; the loaded file waits in ``_pending_file`` for
        :meth:`_on_parameters_set`, which applies the change."""
        changes = {p.name: p.value for p in params}
        method = str(changes.get("method", self._method))
        if method not in STEPPER_METHODS:
            reason = f"parameter method {method!r} refused: choose one of {', '.join(STEPPER_METHODS)}; keeping {self._method}"
            self._refuse(reason)
            return SetParametersResult(successful=False, reason=reason)
        key = self._file_key(changes)
        if key is not None:
            bag, csv = key[0], key[1]
            if bag and csv:
                reason = "set at most one of demo_bag and demo_csv (clear the other with '')"
                self._refuse(reason)
                return SetParametersResult(successful=False, reason=reason)
            try:
                self._pending_file.put(key, self._load_file(*key))
            except (OSError, ValueError) as exc:
                reason = f"demonstration refused, keeping the current skill: {exc}"
                self._refuse(reason)
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        """Apply a stored change (post-set): take the new method, queue the new demonstration
        (or the current one again under a new method).

        A pass that started since the on-set callback is no hazard: :meth:`_queue` (under
        ``_cv``) only queues, the learner waits for the pass to end, and the running pass keeps
        its skill. Everything else the stepper reads at the next ``~/start``.
        """
        changed = {p.name: p.value for p in params}
        if not changed.keys() & {"method", "demo_bag", "demo_csv"}:
            return
        method = str(self.get_parameter("method").value)
        key = self._file_key(changed)
        loaded: tuple[Demonstration, str] | None = None
        if key is not None:
            loaded = self._pending_file.take(key)
            if loaded is None:  # not the file the on-set callback loaded: another set came between
                try:
                    loaded = self._load_file(*key)
                except (OSError, ValueError) as exc:
                    self._refuse(f"demonstration refused, keeping the current skill: {exc}")
        changed_method = method != self._method
        self._method = method
        if loaded is not None:
            self._queue(loaded[0], method, loaded[1])
        elif changed_method:
            if self._demo is not None:
                self._queue(self._demo[0], method, self._demo[1])
            else:
                self._set_status(self._state, f"method {method}; no skill yet")

    def _take_measured(self) -> tuple[P3, Q4] | None:
        """The newest valid ``tool_pose`` (or the previous one if none arrived since); called by
        the stream thread only. Poses in another frame, non-finite or with a non-unit
        quaternion are skipped and counted (reported when the stream ends). In lockstep the
        subscription keeps every tool_pose and each call takes the oldest waiting one."""
        handle = self._feedback.handle
        with handle:
            taken = handle.take_message(PoseStamped, not self.legacy_io)
        self._took = taken is not None
        if taken is None:
            return self._measured
        if self.legacy_io:
            msg = taken[0]
            frame = msg.header.frame_id
            p, q = conv.pose_tuples_from_msg(msg.pose)
            stamp_ns = conv.stamp_to_ns(msg.header.stamp)
        else:
            try:
                sec, nsec, frame, (px, py, pz, qx, qy, qz, qw) = cdr.read_pose(taken[0])
            except ValueError:
                self._ignored_poses += 1
                return self._measured
            p, q, stamp_ns = (px, py, pz), (qw, qx, qy, qz), sec * 1_000_000_000 + nsec
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        if ((frame and frame != self.frame_id) or not (math.isfinite(p[0]) and math.isfinite(p[1])
                                                         and math.isfinite(p[2]) and math.isfinite(n))
                or abs(n - 1.0) > MEASURED_NORM_TOL):
            self._ignored_poses += 1
            return self._measured
        self._measured = (p, (q[0] / n, q[1] / n, q[2] / n, q[3] / n))
        self._measured_stamp_ns = stamp_ns
        return self._measured

    def _await_cycle(self, after_ns: int, stop: threading.Event, timeout: float) -> str:
        """Lockstep: wait for a tool_pose stamped after ``after_ns`` (the controller's next cycle);
        "" when it came, else why not (stopped, or none for ``timeout`` s of wall time)."""
        end = time.monotonic() + timeout
        while True:
            self._take_measured()
            if self._measured_stamp_ns > after_ns:
                return ""
            if stop.is_set():
                return "stopped"
            left = end - time.monotonic()
            if left <= 0.0:
                return (f"fault: lockstep: no tool_pose from the controller for {timeout:g} s (is it running, "
                        "in lockstep?)")
            self._feedback_waiter.wait(min(left, 0.02))

    def _on_controller_news(self, state: str, reason: str) -> None:
        """A status the controller published while this node watched (executor thread, once per
        controller state change; ``state`` "" when it is not a fault): a fault ends a running
        pass (the loop checks ``run.stop`` every period). A fault from before this node
        subscribed is no news: it refuses the next start (:meth:`_controller_in_fault`)."""
        if not state:
            return
        assert self._controller is not None
        with self._cv:
            run = self._run if self._streaming else None
        if run is not None and not run.stop.is_set():
            run.controller_fault = self._controller_said(state, reason)
            run.stopped_by = "the controller's fault"
            run.stop.set()

    def _controller_in_fault(self) -> str:
        """The controller's fault if it reports one and is still there, else ""."""
        if self._controller is None:
            return ""
        state, reason = self._controller.fault_state()
        if not state or self.count_publishers(self._controller.subscription.topic_name) == 0:
            return ""  # (a fault latched by a controller that is gone: a new one publishes its own state)
        return self._controller_said(state, reason)

    def _controller_said(self, state: str, reason: str) -> str:
        """A controller fault as this node reports it: "<reason> (state <state> on <topic>)"."""
        assert self._controller is not None
        return f"{reason} (state {state} on {self._controller.subscription.topic_name})"

    # -- learning -------------------------------------------------------------------------------

    def _is_running(self) -> bool:
        return self._streaming

    def _learn_loop(self) -> None:
        while True:
            with self._cv:
                while not self._closing and (self._job is None or self._is_running()):
                    self._cv.wait(0.5)
                if self._closing:
                    return
                job, self._job = self._job, None
                self._learning = job
            assert job is not None
            self._set_status("learning", f"{job.method} skill from {job.source}")
            t0 = time.monotonic()
            try:
                skill = fit_skill(job.demo, job.method)
            except Exception as exc:  # noqa: BLE001 - any failure to learn is reported, the old skill kept
                with self._cv:
                    self._learning = None
                    kept = self._learned.summary if self._learned else "no skill"
                self._set_status("refused", f"learning {job.method} from {job.source} failed: {exc}; keeping {kept}")
                self._set_status("idle", kept)
                continue
            if isinstance(skill, SynchronizedSkill):
                what = f"{skill.length:.3f} m of progress"
            else:
                what = f"{skill.duration:.2f} s"
            summary = (f"{job.method} skill learned from {job.source}: {what}, "
                       f"{job.demo.duration:.2f} s demonstrated (fit {time.monotonic() - t0:.1f} s)")
            with self._cv:
                self._learned = _Learned(skill, job.method, job.source, summary)
                self._learning = None
                pending = self._job is not None
            if not pending:
                self._set_status("idle", summary)

    # -- services -------------------------------------------------------------------------------

    def _on_start(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        self._executor_tid = threading.get_native_id()  # the thread that runs the callbacks
        with self._cv:
            reason = ""
            if self._is_running():
                run = self._run
                assert run is not None
                reason = (f"a {run.method} pass is already running (progress {run.progress:.3f}): ~/stop it first; "
                          "a reference received meanwhile is used at the next start")
            elif self._learning is not None or self._job is not None:
                job = self._learning or self._job
                assert job is not None
                reason = f"still learning the {job.method} skill from {job.source}: try again in a moment"
            elif self._learned is None:
                reason = ("no skill learned: no reference on grind/reference and no demo_bag / demo_csv yet "
                          "(a reference is learned within about a second of arriving)")
            elif ctl_fault := self._controller_in_fault():
                reason = (f"the controller is in a fault: {ctl_fault}; clear it (impedance_controller/reset_fault) "
                          "first")
            if not reason:
                learned = self._learned
                assert learned is not None
                gp = self.get_parameter
                rate = float(gp("rate_hz").value)
                period_ns = int(round(1e9 / rate))
                run = _Run(
                    skill=learned.skill, method=learned.method, source=learned.source,
                    speed=float(gp("speed").value), period_ns=period_ns,
                    sub=max(1, int(round(rate / float(gp("baseline_step_hz").value)))),
                    progress_every=max(1, int(round(rate / float(gp("progress_rate_hz").value)))),
                    max_force=float(gp("max_force").value), max_jump=float(gp("max_jump").value),
                    neg_tol=float(gp("negative_force_tolerance").value),
                    start_from_measured=bool(gp("start_from_measured").value),
                    baseline_feedback=bool(gp("baseline_feedback").value),
                    priority=int(gp("thread_priority").value), stop=threading.Event(),
                    stall_timeout=float(gp("stall_timeout").value),
                    pose_hold_after=float(gp("pose_hold_after").value),
                    lockstep_timeout=float(gp("lockstep_timeout").value))
                self._passes += 1
                run.number = self._passes
                self._run = run
                self._thread = threading.Thread(target=self._stream, args=(run,), name="dmp_stream", daemon=True)
                self._streaming = True
                self._thread.start()
        if reason:
            resp.success, resp.message = False, self._refuse("start: " + reason)
        else:
            resp.success = True
            resp.message = (f"started pass {run.number}: the {run.method} pass from {run.source}: "
                            f"speed {run.speed:g}, {1e9 / run.period_ns:g} Hz")
        return resp

    def _on_stop(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        with self._cv:
            run, thread = self._run, self._thread
            running = self._is_running()
        if not running or run is None or thread is None:
            resp.success, resp.message = False, self._refuse("stop: no pass is running")
            return resp
        run.stop.set()
        thread.join(timeout=5.0)
        resp.success = not thread.is_alive()
        resp.message = (f"stopped at progress {run.progress:.3f} after {run.published} set-points, "
                        f"{run.missed} missed periods"
                        if resp.success else "the stream thread did not end within 5 s")
        return resp

    # -- the stream thread ----------------------------------------------------------------------

    def _stream(self, run: _Run) -> None:
        """The stream thread: run the pass, then publish how it ended (and only then let the
        learner or a new ~/start in, so "done" comes before "learning" and a start that
        follows "done" is not refused)."""
        try:
            state, reason = self._stream_body(run)
        except Exception as exc:  # noqa: BLE001 - reported, the node lives on
            state, reason = "fault", f"stream thread failed: {type(exc).__name__}: {exc}"
        gc.unfreeze()
        with self._cv:
            self._streaming = False
            self._set_status(state, f"pass {run.number}: {reason}", **{"pass": run.number}, **_counts(run))
            self._cv.notify_all()

    def _stream_body(self, run: _Run) -> tuple[str, str]:
        """Run the pass with the whole process at real-time priority (:mod:`.realtime`): the
        stream thread at ``thread_priority``, the executor one below, the middleware's threads
        two below, back to normal scheduling afterwards.

        The stream thread alone is not enough on a busy machine: it shares the GIL with the
        executor thread and takes and publishes through DDS locks whose threads, preempted by
        the rest of the machine, hold it back. Measured here at load 6-8 on 2 cores, 6 s passes
        with a 1 kHz tool_pose: ~1000 missed periods at normal scheduling, 3-6 with the stream
        and executor threads at SCHED_FIFO, none with the whole process. Learning waits for the
        pass to end, so no thread but the stream's computes at real-time priority, and the
        stream sleeps most of each period.
        """
        favoured = {self._executor_tid: run.priority - 1} if self._executor_tid else None
        with promoted(run.priority, self.get_logger().warning, "the stream", favoured):
            return self._stream_run(run)

    def _stream_run(self, run: _Run) -> tuple[str, str]:
        """Start the skill and stream until done, stopped or a refused set-point; returns the
        final (state, reason)."""
        self._ignored_poses = 0
        meas = self._take_measured()
        p0 = q0 = None
        if run.start_from_measured and meas is not None:
            p0, q0 = meas
        dt = run.period_ns * 1e-9
        try:
            if isinstance(run.skill, SynchronizedSkill):
                src: GeoSource | TimeSource = GeoSource(run.skill, run.speed, p0, q0, dt)
            else:
                src = TimeSource(run.skill, run.speed, p0, q0, dt, run.sub, run.baseline_feedback)
        except ValueError as exc:
            return "fault", f"the {run.method} skill cannot start: {exc}"
        if run.stop.is_set():
            if run.controller_fault:
                return "fault", f"the controller faulted: {run.controller_fault}; nothing published"
            return "idle", f"stopped by {run.stopped_by} before the first set-point"
        row = src.first
        max_jump2 = run.max_jump * run.max_jump
        fn, bad = check_setpoint(row, (row[0], row[1], row[2]), run.max_force, run.neg_tol, max_jump2)
        if bad:
            return "fault", f"first set-point refused: {bad}; nothing published"
        if meas is None:
            self.get_logger().warning("no tool_pose received yet: the set-points are fed back as the measurement "
                                      "(open loop) until one arrives")
        pub_pose, pub_wrench, pub_prog = self.pub_pose.publish, self.pub_wrench.publish, self.pub_progress.publish
        if self.legacy_io:
            pose_msg = PoseStamped()
            pose_msg.header.frame_id = self.frame_id
            wrench_msg = WrenchStamped()
            wrench_msg.header.frame_id = self.tool_frame
            force = wrench_msg.wrench.force
            pose, pstamp, wstamp = pose_msg.pose, pose_msg.header.stamp, wrench_msg.header.stamp

            def emit(ns: int, row: Row, fn: float) -> None:
                pstamp.sec = wstamp.sec = ns // 1_000_000_000
                pstamp.nanosec = wstamp.nanosec = ns % 1_000_000_000
                conv.set_pose_from_row(pose, row)
                force.z = fn
                pub_pose(pose_msg)
                pub_wrench(wrench_msg)
        else:  # CDR bytes straight to the middleware (nodes/cdr.py): a few us instead of ~70 per message
            pack_pose, pack_wrench = self._pose_writer.pack, self._wrench_writer.pack

            def emit(ns: int, row: Row, fn: float) -> None:
                sec, nsec = divmod(ns, 1_000_000_000)
                pub_pose(pack_pose(sec, nsec, (row[0], row[1], row[2]), (row[4], row[5], row[6], row[3])))
                pub_wrench(pack_wrench(sec, nsec, (0.0, 0.0, fn, 0.0, 0.0, 0.0)))
        prog_msg = Float64()
        advance = src.advance
        take_measured = self._take_measured
        prog_every = run.progress_every
        period_ns = run.period_ns
        max_force, neg_tol = run.max_force, run.neg_tol
        stop = run.stop
        mono, wall, sleep = time.monotonic_ns, time.time_ns, time.sleep
        progress, done, k, late_max = 0.0, False, 0, 0
        outcome = ""
        # Lockstep: set-points are stamped in simulated time, one control cycle ahead of the
        # newest tool_pose (the controller's cycle at stamp T asks for those up to T + its period).
        lockstep = self.lockstep
        stamp = horizon = cycle = 0
        if lockstep:
            # Start at the newest cycle; from then on every cycle is taken in order.
            self._took = True
            while self._took:
                self._take_measured()
            outcome = self._await_cycle(self._measured_stamp_ns, stop, run.lockstep_timeout)
            stamp = cycle = self._measured_stamp_ns
            horizon = cycle + DEFAULT_CYCLE_NS
            stamp += period_ns
        # The stall check (geo only; the baselines' progress is their clock): every
        # STALL_CHECK_PERIODS periods, has the progress advanced by more than stall_eps since
        # t_anchor? The controller's faults need nothing here: its callback sets ``stop``.
        check = STALL_CHECK_PERIODS
        stall_ns = (int(run.stall_timeout * 1e9) if run.stall_timeout > 0.0 and isinstance(src, GeoSource)
                    else 1 << 62)
        stall_eps = STALL_EPSILON_M / src.length if isinstance(src, GeoSource) else 0.0
        anchor = 0.0
        # The pose hold (geo, real time): after hold_after periods without a new valid
        # tool_pose the phase stands still until one comes. Phase stopping alone lets the
        # set-point run on from the last pose of a stalled driver (this host once descheduled
        # the bridge for 56 ms), and the arm's lunge when it moves again throws the force off.
        hold_after = (max(1, round(run.pose_hold_after / dt)) if run.pose_hold_after > 0.0 and isinstance(src, GeoSource)
                      else 1 << 62)
        since_pose = 0
        self._set_status("running", f"pass {run.number}: {run.method} pass from {run.source}: "
                                    f"speed {run.speed:g}, {1e9 / period_ns:g} Hz" + (", lockstep" if lockstep else ""),
                         **{"pass": run.number})
        m = self._measured
        gc.collect()
        gc.freeze()  # the long-lived objects leave the collector's view: short gen-2 pauses
        t0 = mono()
        t_anchor = stamp if lockstep else 0
        while not outcome:
            emit(stamp if lockstep else wall(), row, fn)
            run.published += 1
            run.progress = progress
            if run.published % prog_every == 0:
                prog_msg.data = progress
                pub_prog(prog_msg)
            if done:
                outcome = "done"
                break
            if stop.is_set():
                outcome = "stopped"
                break
            if lockstep:
                stamp += period_ns
                if stamp > horizon:  # this cycle's set-points are out: wait for the next cycle
                    outcome = self._await_cycle(cycle, stop, run.lockstep_timeout)
                    if outcome:
                        stamp -= period_ns
                        break
                    last, cycle = cycle, self._measured_stamp_ns
                    gap = cycle - last
                    horizon = cycle + (gap if 0 < gap <= MAX_CYCLE_NS else DEFAULT_CYCLE_NS)
                    stamp = max(stamp, cycle + period_ns)
                m = self._measured
            else:
                m_last, m = m, take_measured()
                # _take_measured returns a new tuple for a new valid pose, the same one otherwise.
                since_pose = 0 if m is not m_last else since_pose + 1
            if since_pose >= hold_after and m is not None:
                run.holds += since_pose == hold_after
                run.held_periods += 1
                nxt = row
            elif m is None:
                nxt, progress, done = advance((row[0], row[1], row[2]), (row[3], row[4], row[5], row[6]), 1)
            else:
                nxt, progress, done = advance(m[0], m[1], 1)
            fn, bad = check_setpoint(nxt, (row[0], row[1], row[2]), max_force, neg_tol, max_jump2)
            if bad:
                outcome = "fault: set-point refused: " + bad
                break
            row = nxt
            check -= 1
            if not check:
                check = STALL_CHECK_PERIODS
                t_stream = stamp if lockstep else run.published * period_ns  # the stream's own time
                if progress - anchor > stall_eps:
                    anchor, t_anchor = progress, t_stream
                elif t_stream - t_anchor > stall_ns:
                    why = (f"no new tool_pose for {since_pose * dt:.1f} s" if since_pose >= hold_after
                           else "the measured tool_pose does not follow the set-points")
                    outcome = (f"fault: progress stalled at {progress:.3f} for {(t_stream - t_anchor) * 1e-9:.1f} s "
                               f"(less than {STALL_EPSILON_M * 1e3:g} mm of path; stall_timeout "
                               f"{run.stall_timeout:g} s): {why}")
                    break
            if lockstep:
                continue
            k += 1
            deadline = t0 + k * period_ns
            now = mono()
            if now < deadline:
                sleep((deadline - now) * 1e-9)
            else:  # late: publish at once, skip (and count) the whole periods missed
                late = now - deadline
                if late > late_max:
                    late_max = late
                skip = late // period_ns
                k += skip
                run.missed += skip
        elapsed = (mono() - t0) * 1e-9
        run.seconds = elapsed
        run.progress = progress
        gc.unfreeze()
        run.max_late_ns = late_max
        # The end of every stream: the last valid pose with zero desired force, a few times.
        for _ in range(FINAL_PERIODS if run.published else 0):
            stamp += period_ns
            emit(stamp if lockstep else wall(), row, 0.0)
            if not lockstep:
                sleep(period_ns * 1e-9)
        prog_msg.data = progress
        pub_prog(prog_msg)
        if outcome == "stopped" and run.controller_fault:
            outcome = "fault: the controller faulted: " + run.controller_fault
        run.outcome = outcome
        stats = (f"{run.published} set-points in {elapsed:.2f} s ({run.published / max(elapsed, 1e-9):.1f} Hz), "
                 f"{run.missed} missed periods, latest tick {late_max / 1e3:.0f} us late"
                 + (f", {self._ignored_poses} tool_pose messages ignored (frame, NaN or non-unit quaternion)"
                    if self._ignored_poses else "")
                 + (f", the phase held {run.holds} time(s) for {run.held_periods * dt:.3f} s without a new tool_pose"
                    if run.holds else ""))
        if outcome == "done":
            return "done", f"{run.method} pass complete (progress {progress:.3f}): {stats}"
        if outcome == "stopped":
            return "idle", f"stopped by {run.stopped_by} at progress {progress:.3f}: {stats}"
        return "fault", (f"{outcome[len('fault: '):]}; streaming stopped at progress {progress:.3f} "
                         f"with a final 0 N set-point at the last valid pose ({stats})")

    def destroy_node(self) -> None:
        """End a running pass (final zero-force set-point) and the learner, then destroy the node."""
        with self._cv:
            self._closing = True
            run, thread = self._run, self._thread
            self._cv.notify_all()
        if run is not None and thread is not None and thread.is_alive():
            run.stopped_by = "shutdown"
            run.stop.set()
            thread.join(timeout=5.0)
        self._learner.join(timeout=5.0)
        self._feedback_node.destroy_node()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``dmp_stepper``."""
    # The 1 kHz thread shares the interpreter with the executor: hand the GIL over after 100 us
    # instead of 5 ms. Measured in `geo-dmp bench nodes`: the executor's 10 Hz wake-up alone
    # held set-points back by ~0.45 ms at the 99th percentile with 0.5 ms, ~0.12 ms with 0.1 ms.
    sys.setswitchinterval(0.0001)
    try:
        return run_node(DmpStepper, args)
    except (ValueError, FileNotFoundError, InvalidParameterValueException, InvalidParameterTypeException) as exc:
        print(f"dmp_stepper: error: {exc}", flush=True)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
