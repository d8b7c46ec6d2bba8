"""impedance_controller: desired pose + normal force -> joint impedance set-points, 125 Hz.

Topics (relative names)
- sub ``joint_states`` (sensor_msgs/JointState), ``ft_sensor/wrench`` (geometry_msgs/
  WrenchStamped, environment on tool, frame ``sensor_frame``), ``grind/desired_pose``
  (geometry_msgs/PoseStamped, TCP in ``world_frame``), ``grind/desired_wrench``
  (geometry_msgs/WrenchStamped in the tool frame; force.z = desired normal force, positive =
  press)
- pub ``joint_commands`` (sensor_msgs/JointState, position = set-point), ``tool_pose``
  (geometry_msgs/PoseStamped: FK of the measured joints, ``world``; only while joint_states
  are fresh), ``diagnostics`` (diagnostic_msgs/DiagnosticArray every ``diagnostics_period``:
  state, fault, phase, watchdog events and rejection counters), ``~/status`` (the one status
  convention, :mod:`.status`: JSON on change, reliable + transient local, depth 10: ``state``,
  ``reason`` = the latched fault or "", ``phase``, ``enabled``, ``retract_done``, ``rejected`` =
  the topic.reason keys seen so far), ``grind/tool_markers``
  (visualization_msgs/MarkerArray in ``world_frame``, reliable, volatile: ns ``tool`` a CYLINDER
  of the mounted tool from the F/T sensor to the TCP along the tool axis, ns ``force`` an ARROW
  from the TCP along the measured force in the world, 5 mm/N, deleted below 0.5 N; every
  ``rate / marker_rate``-th cycle after its command, only while joint_states are fresh)
- srv ``~/enable`` (std_srvs/SetBool): true = (re)start from the measured joints holding the
  current pose (clears any fault); false = stop commanding (the arm holds its last set-point).
  ``~/reset_fault`` (std_srvs/Trigger): clear a latched fault (retract or sensor fault) and
  restart from the measured joints holding the current pose; refused while the sensors are
  stale.

What happens when things go wrong (docs/faults.md): every input the cycle uses is checked at
the boundary (:mod:`geo_dmp_ros.robot.safety`; rejected messages are counted per topic and
reason and change nothing; of the joint states that came since the last wake-up only the newest
is read), the watchdogs and limits run each cycle (:class:`~geo_dmp_ros.robot.safety.
Supervisor`, :mod:`geo_dmp_ros.robot.control_law`), and the last gate before a joint command
keeps it finite, inside the joint limits and within ``1.5 qd_max / rate`` of the previous one.

The cycle runs at ``rate`` in the driver's time: each time the ``joint_states`` stamps have
advanced by 1/rate (``tick_source`` joint_states; the simulated cell stamps with its simulated
time), so the law's fixed period holds when the simulation runs slower than real time or a
message is dropped; when joint_states stop, the cycle goes on at the wall-clock rate for the
watchdogs and ``~/status``. ``tick_source`` timer paces it by the wall clock alone. The stamp
pacing is :func:`~geo_dmp_ros.robot.controller.cycle_due` (lockstep:
:func:`~geo_dmp_ros.robot.controller.lockstep_cycle_due`); the F/T readings a cycle sees are
windowed by :class:`~geo_dmp_ros.robot.ft_window.FtWindow` (the law's boxcar or peak, the 20 ms
pressing mean).

The cycle runs in its own thread ("control"), not in executor callbacks: the four input streams
are read as raw CDR batches (:mod:`.intake`, :mod:`.cdr`), woken by joint_states, so no 1 kHz
stream costs an executor callback per message; services, parameters and diagnostics stay on
the executor. ``legacy_io`` true restores one callback per message (for comparison).
``lockstep`` true: the cycle waits for its F/T readings and set-points and answers the driver
every cycle, with all watchdogs on simulated time (docs/robot_cell.md, "Real time on two cores,
and lockstep").

Driver profiles (:mod:`.driver_params`, ``config/profiles/``): the topics above are this
package's contract; a profile names a real driver's instead (lbr_fri_ros2_stack: ``/lbr/...``,
joints ``lbr_A1`` ... ``lbr_A7``, std_msgs/Float64MultiArray commands, the wrench in
``lbr_link_ee`` turned into the F/T frame through the URDF). ``force_estimate`` true treats the
wrench as estimated from joint torques (:mod:`geo_dmp_ros.robot.force_estimate`: a bias
captured before contact, the driver's dead zone undone, an optional lead against its filter's
lag); docs/real_arm.md.

Parameters: see ``config/impedance_controller.yaml``; every number has a range-checked
descriptor and combinations are checked on set (a bad value is refused with its reason).
High-rate streams use sensor-data QoS.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from ..core import quaternion as quat
from ..robot import control_law as law
from ..robot import model as desc
from ..robot import safety
from ..robot.controller import GrindingController, cycle_due, lockstep_cycle_due
from ..robot.force_estimate import EstimateCorrection, EstimateParams
from ..robot.ft_window import FtWindow
from ..robot.kinematics import RobotModel
from . import cdr
from . import conversions as conv
from .driver_params import declare_profile_parameters, profile_from_parameters
from .intake import IntakeGroup, RawIntake, SubscriptionWaiter
from .markers import TOOL_DIAMETER, ToolMarkers
from .qos import SENSOR, best_effort, keep_last
from .realtime import promoted
from .runner import run_node
from .status import StatusPublisher

#: Lockstep: joint_states silent this long (wall clock, s) means the driver is gone, not waiting
#: for this controller's command: the watchdogs then count wall time.
LOCKSTEP_BACKSTOP = 1.0
#: Lockstep: wall-clock seconds a cycle waits for the set-points of a stream that asks for force.
LOCKSTEP_PRESSING_WAIT = 3.0
#: After a cycle the control thread sleeps this fraction of the period before it waits for the
#: joint_states that make the next one due (one wake-up per driver message otherwise).
REST_FRACTION = 0.7


@dataclass(frozen=True)
class _Param:
    name: str
    default: Any
    lo: float | None
    hi: float | None
    description: str
    read_only: bool = False


#: Every parameter: name, default, range (None: not a number), description, read-only.
PARAMETERS: tuple[_Param, ...] = (
    _Param("tool", "disc", None, None, "mounted tool: disc | pen", True),
    _Param("rate", 125.0, 10.0, 1000.0, "control rate, Hz", True),
    _Param("tick_source", "joint_states", None, None, "what paces the control cycle: joint_states "
           "(a cycle each time their header stamps have advanced by 1/rate: the cycle keeps step "
           "with the driver's clock, e.g. a simulation running slower than real time, and a dropped "
           "message does not slow it) | timer (the wall clock)", True),
    _Param("legacy_io", False, None, None, "inputs as rclpy messages, one executor callback each, and "
           "message objects published (the design before the control thread: for comparison in "
           "geo-dmp bench cell)", True),
    _Param("lockstep", False, None, None, "lockstep simulation: the cycle waits for the F/T readings and "
           "(while a set-point stream runs) the set-points stamped up to its joint_states stamp, all "
           "watchdogs run on those stamps (simulated time), and every cycle answers with a command or "
           "an empty JointState the driver waits for", True),
    _Param("lockstep_wait", 0.3, 0.05, 30.0, "lockstep: wall-clock seconds a cycle waits for its "
           "set-point before taking the stream as ended (at least LOCKSTEP_PRESSING_WAIT, 3 s, while "
           "the stream asks for force)", True),
    _Param("thread_priority", 45, 0, 99, "SCHED_FIFO priority of the control thread where permitted "
           "(0 = normal scheduling): rate-monotonic, below the 1 kHz loops (the simulation's physics "
           "60, the stepper 50: short steps every millisecond) and above the recorder (40)", True),
    _Param("world_frame", "world", None, None, "frame_id required on grind/desired_pose", True),
    _Param("tool_frame", "", None, None, "frame_id accepted on grind/desired_wrench besides 'tool' "
           "('' = the mounted tool's TCP frame, tool_<tool>_tcp)", True),
    _Param("sensor_frame", desc.FT_FRAME, None, None, "frame_id required on the wrench (the driver profile's "
           "sensor_frame)", True),
    _Param("force_estimate", False, None, None, "the wrench is estimated from joint torques (no F/T sensor): "
           "capture its bias before contact, undo the driver's dead zone (estimate_threshold), lead its "
           "filter by estimate_lag", True),
    _Param("estimate_threshold", [2.0, 2.0, 2.0, 0.5, 0.5, 0.5], None, None, "force_estimate: the driver's dead "
           "zone per axis, N and N m", True),
    _Param("estimate_bias_time", 0.2, 0.01, 10.0, "force_estimate: time constant of the bias capture, s", True),
    _Param("estimate_settle", 0.5, 0.0, 10.0, "force_estimate: s with no force asked before the bias is "
           "captured again", True),
    _Param("estimate_lag", 0.0, 0.0, 0.1, "force_estimate: first-order lead against the estimate's filter, s "
           "(0 = off)", True),
    _Param("start_enabled", True, None, None, "command from start-up"),
    _Param("diagnostics_period", 1.0, 0.1, 60.0, "s between diagnostics messages", True),
    _Param("marker_rate", 25.0, 0.0, 1000.0, "Hz of grind/tool_markers (the tool and the measured force, "
           "for viewers), published every round(rate / marker_rate)-th cycle after its command; at most "
           "rate; 0 = off"),
    # control law
    _Param("stiffness", 1500.0, 10.0, 20000.0, "the arm's joint stiffness, N m/rad"),
    _Param("admittance_gain", 0.002, 1e-5, 0.05, "m/(N s): normal offset speed per newton of error"),
    _Param("approach_speed", 0.01, 0.001, 0.1, "largest normal offset speed, m/s"),
    _Param("contact_force", 2.0, 0.1, 50.0, "contact detected above, N"),
    _Param("release_force", 0.5, 0.0, 50.0, "contact lost below, N"),
    _Param("ff_ramp_time", 0.3, 0.01, 5.0, "force reference ramp after contact, s"),
    _Param("tangential_gain", 4.0, 0.0, 50.0, "integral gain on the tangential error, 1/s"),
    _Param("tangential_deadband", 5e-5, 0.0, 0.005, "tangential error dead band, m"),
    _Param("max_tangential_correction", 0.005, 0.0, 0.05, "bound of the tangential correction, m"),
    _Param("max_offset", 0.03, 0.001, 0.1, "m beyond the desired pose without contact -> retract"),
    _Param("max_force", 60.0, 1.0, 150.0, "measured normal force that trips a retract, N; desired "
           "forces must be below it"),
    _Param("max_speed", 0.25, 0.01, 1.0, "commanded TCP speed limit (clipped), m/s"),
    _Param("max_angular_speed", 1.0, 0.05, 3.0, "commanded TCP angular speed limit (clipped), rad/s"),
    _Param("max_cartesian_speed", 0.5, 0.02, 2.0, "measured TCP speed or desired pose stream speed "
           "that trips a retract, m/s"),
    _Param("joint_margin_deg", 3.0, 0.0, 20.0, "deg from the joint limits -> retract"),
    _Param("retract_speed", 0.05, 0.005, 0.25, "lift-off speed of a retract, m/s"),
    _Param("retract_ramp_time", 0.03, 0.008, 1.0, "time to ramp the force out in a retract, s"),
    _Param("lift_distance", 0.01, 0.0, 0.1, "how far a retract lifts along -z_tool, m"),
    # watchdogs and input checks
    _Param("sensor_timeout", 0.05, 0.005, 1.0, "joint_states / wrench older than this -> no commands, s"),
    _Param("sensor_recovery", 0.5, 0.005, 10.0, "sensor gaps up to this are ridden through; longer "
           "latch a fault, s"),
    _Param("setpoint_timeout", 0.05, 0.005, 1.0, "set-point stream silent this long -> retract "
           "(pressing) or hold, s"),
    _Param("confirm_ticks", 2, 1, 10, "consecutive cycles a watchdog condition must hold"),
    _Param("max_stamp_age", 0.5, 0.01, 60.0, "largest |now - stamp| of a stamped input, s"),
    _Param("quaternion_tol", 1e-3, 1e-6, 0.1, "largest |norm - 1| of a desired orientation"),
    _Param("max_jump", 0.05, 0.001, 0.5, "largest desired position step from the last accepted, m"),
    _Param("max_jump_angle_deg", 20.0, 0.1, 180.0, "largest desired orientation step, deg"),
    _Param("workspace_min", [0.2, -0.6, 0.1], None, None, "desired positions box, lower corner (world, m)"),
    _Param("workspace_max", [1.0, 0.6, 1.0], None, None, "desired positions box, upper corner (world, m)"),
)
_BY_NAME = {p.name: p for p in PARAMETERS}


def _law_params(v: dict[str, Any]) -> law.LawParams:
    return law.LawParams(
        dt=1.0 / float(v["rate"]), stiffness=np.full(7, float(v["stiffness"])),
        admittance_gain=v["admittance_gain"], approach_speed=v["approach_speed"],
        contact_force=v["contact_force"], release_force=v["release_force"], ff_ramp_time=v["ff_ramp_time"],
        tangential_gain=v["tangential_gain"], tangential_deadband=v["tangential_deadband"],
        max_tangential_correction=v["max_tangential_correction"], max_offset=v["max_offset"],
        max_force=v["max_force"], max_speed=v["max_speed"], max_angular_speed=v["max_angular_speed"],
        max_cartesian_speed=v["max_cartesian_speed"], joint_margin=math.radians(v["joint_margin_deg"]),
        retract_speed=v["retract_speed"], retract_ramp_time=v["retract_ramp_time"],
        lift_distance=v["lift_distance"])


def _safety_params(v: dict[str, Any]) -> safety.SafetyParams:
    return safety.SafetyParams(
        sensor_timeout=v["sensor_timeout"], sensor_recovery=v["sensor_recovery"],
        setpoint_timeout=v["setpoint_timeout"], confirm_ticks=int(v["confirm_ticks"]),
        max_stamp_age=v["max_stamp_age"], quaternion_tol=v["quaternion_tol"], max_jump=v["max_jump"],
        max_jump_angle=math.radians(v["max_jump_angle_deg"]),
        workspace_min=np.asarray(v["workspace_min"], float), workspace_max=np.asarray(v["workspace_max"], float),
        max_cartesian_speed=v["max_cartesian_speed"])


def _marker_every(v: dict[str, Any]) -> int:
    """Cycles from one grind/tool_markers to the next (0 = off); ValueError above the control rate."""
    marker_rate, rate = float(v["marker_rate"]), float(v["rate"])
    if marker_rate <= 0.0:
        return 0
    if marker_rate > rate:
        raise ValueError(f"marker_rate {marker_rate:g} Hz is above the control rate {rate:g} Hz")
    return max(1, round(rate / marker_rate))


def _descriptor(p: _Param) -> ParameterDescriptor:
    lo_hi = f" [{p.lo:g}, {p.hi:g}]" if p.lo is not None and p.hi is not None else ""
    d = ParameterDescriptor(description=p.description + lo_hi, read_only=p.read_only)
    if isinstance(p.default, bool) or p.lo is None or p.hi is None:
        return d
    if isinstance(p.default, int):
        d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi), step=1)]
    else:
        d.floating_point_range = [FloatingPointRange(from_value=float(p.lo), to_value=float(p.hi), step=0.0)]
    return d


_LEVEL = {safety.Mode.RUNNING: DiagnosticStatus.OK, safety.Mode.HOLDING: DiagnosticStatus.OK,
          safety.Mode.DISABLED: DiagnosticStatus.WARN, safety.Mode.WAITING: DiagnosticStatus.WARN,
          safety.Mode.SENSOR_LOST: DiagnosticStatus.ERROR, safety.Mode.FAULT: DiagnosticStatus.ERROR,
          safety.Mode.SENSOR_FAULT: DiagnosticStatus.ERROR}


class ImpedanceController(Node):
    """Grinding controller node around :class:`GrindingController` and :class:`safety.Supervisor`."""

    def __init__(self) -> None:
        super().__init__("impedance_controller")
        for p in PARAMETERS:
            value = [float(x) for x in p.default] if isinstance(p.default, list) else p.default
            self.declare_parameter(p.name, value, _descriptor(p))
        v = self._values()
        try:
            law_params, safety_params = _law_params(v), _safety_params(v)
            self._marker_every = _marker_every(v)
        except ValueError as exc:
            raise ValueError(f"impedance_controller: bad parameters: {exc}") from None
        tool = str(v["tool"])
        self.rate = float(v["rate"])
        self.world_frame = str(v["world_frame"])
        robot = RobotModel(tool)
        declare_profile_parameters(self, skip=("sensor_frame",))
        try:
            self.profile = profile_from_parameters(self).bind(robot)
            self._estimate = (EstimateCorrection(EstimateParams(
                tuple(float(x) for x in v["estimate_threshold"]), float(v["estimate_bias_time"]),
                float(v["estimate_settle"]), float(v["estimate_lag"]))) if v["force_estimate"] else None)
        except ValueError as exc:
            raise ValueError(f"impedance_controller: driver profile: {exc}") from None
        self._convert_wrench = not self.profile.identity_wrench  # the 1 kHz path skips a no-op
        self.tool_frames = tuple(dict.fromkeys([str(v["tool_frame"]) or robot.tcp_frame, "tool"]))
        self.sensor_frame = str(v["sensor_frame"])
        self.controller = GrindingController(robot, law_params)
        self.supervisor = safety.Supervisor(safety_params, enabled=bool(v["start_enabled"]))
        self.rejections = safety.RejectionCounter()
        self._speed = safety.SpeedMonitor(safety_params.speed_window)
        self._max_step = 1.5 * robot.qd_max / self.rate
        # The tool drawn on grind/tool_markers: from the F/T sensor to the TCP; the measured force
        # (sensor frame) turned into the world through the TCP's rotation.
        (p_s, r_s), (p_t, r_t) = robot.placements(np.zeros(7), (desc.FT_FRAME, robot.tcp_frame))
        self._r_tcp_sensor = r_t.T @ r_s
        self._tool_markers = ToolMarkers(self.world_frame, float(np.linalg.norm(p_t - p_s)),
                                         TOOL_DIAMETER.get(tool, 0.05))
        self._marker_countdown = 0
        self._shown: tuple[np.ndarray, np.ndarray, int] | None = None  # this cycle's TCP (p, R, stamp ns)
        self._shown_wrench = np.zeros(6)  # this cycle's wrench (sensor frame)

        self._q: np.ndarray | None = None
        self._qd: np.ndarray | None = None
        # The F/T readings: the cycle's boxcar (or peak) for the law, the 20 ms pressing mean.
        self._ft = FtWindow()
        self._pose_target: tuple[np.ndarray, np.ndarray] | None = None
        self._fn_target = 0.0
        self._last_pose: tuple[np.ndarray, np.ndarray] | None = None  # jump reference
        self._last_cmd: np.ndarray | None = None
        self._last_status: dict[str, Any] = {}  # the last one published
        self._log_times: dict[tuple[str, str], float] = {}

        qos = SENSOR
        self.legacy_io = bool(v["legacy_io"])
        self.lockstep = bool(v["lockstep"])
        self.lockstep_wait = float(v["lockstep_wait"])
        self.thread_priority = int(v["thread_priority"])
        if self.lockstep and self.legacy_io:
            raise ValueError("impedance_controller: lockstep needs the control thread (legacy_io false)")
        prof = self.profile
        self._float_commands = prof.command_type == "float64_multi_array"
        self.pub_cmd = self.create_publisher(Float64MultiArray if self._float_commands else JointState,
                                             prof.command_topic, qos)
        self._float_cmd = Float64MultiArray()
        self.pub_pose = self.create_publisher(PoseStamped, "tool_pose", qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.pub_status = StatusPublisher(self)
        self.pub_markers = self.create_publisher(
            MarkerArray, "grind/tool_markers",
            keep_last(5, reliable=True))
        self.create_service(SetBool, "~/enable", self._on_enable)
        self.create_service(Trigger, "~/reset_fault", self._on_reset_fault)
        self._cmd = JointState()
        self._pose = PoseStamped()
        self._cmd_writer = cdr.JointStateWriter(prof.joint_names)
        self._pose_writer = cdr.PoseWriter(self.world_frame)
        # The cycle: on the driver's messages (its clock), with a wall-clock timer behind it that
        # runs the watchdogs when they stop; or on the timer alone.
        self.tick_source = str(v["tick_source"])
        if self.tick_source not in ("joint_states", "timer"):
            raise ValueError(f"impedance_controller: tick_source must be joint_states or timer, "
                             f"got {self.tick_source!r}")
        self._tick_stamp_ns: int | None = None  # joint_states stamp at the last cycle
        self._last_tick = -math.inf  # monotonic time of the last cycle
        # Lockstep: the simulated time (s) of the newest joint_states, the wall time it came,
        # and the stamps (ns) of the newest F/T reading and set-points.
        self._sim_now = 0.0
        self._sim_seen = -math.inf
        self._stamp_ns = {"wrench": -1, "pose": -1, "force": -1}
        self._stream_on = False
        self._lock = threading.RLock()  # the control thread vs the executor (services, parameters)
        self._closing = threading.Event()
        if self.legacy_io:
            self.create_subscription(JointState, prof.joint_states_topic, self._on_joints_msg, qos)
            self.create_subscription(WrenchStamped, prof.wrench_topic, self._on_wrench_msg, qos)
            self.create_subscription(PoseStamped, "grind/desired_pose", self._on_desired_pose_msg, qos)
            self.create_subscription(WrenchStamped, "grind/desired_wrench", self._on_desired_wrench_msg, qos)
            self.create_timer(1.0 / self.rate, self._on_timer)
            self._thread: threading.Thread | None = None
        else:
            # Read by the control thread, not the executor: joint_states wake it (a wait set),
            # the rest is taken in a batch at each cycle. The DDS history holds a cycle and more.
            group = IntakeGroup()
            batch = best_effort(64)
            self._in_joints = RawIntake(self, JointState, prof.joint_states_topic, batch, group)
            self._read_joints = cdr.JointStateReader()
            self._in_wrench = RawIntake(self, WrenchStamped, prof.wrench_topic, batch, group)
            self._in_pose = RawIntake(self, PoseStamped, "grind/desired_pose", batch, group)
            self._in_force = RawIntake(self, WrenchStamped, "grind/desired_wrench", batch, group)
            self._wrench_waiter = SubscriptionWaiter(self, [self._in_wrench])
            self._setpoint_waiter = SubscriptionWaiter(self, [self._in_pose, self._in_force])
            self._thread = threading.Thread(target=self._control_loop, name="control", daemon=True)
            self._thread.start()
        self.create_timer(float(v["diagnostics_period"]), self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self._publish_status(force=True)
        self.get_logger().info(
            f"impedance_controller: tool {tool}, {self.rate:.0f} Hz, enabled {self.supervisor.enabled}, "
            f"max force {law_params.max_force:g} N, watchdogs: sensors {safety_params.sensor_timeout * 1e3:.0f} ms, "
            f"set-points {safety_params.setpoint_timeout * 1e3:.0f} ms; desired_wrench frames {self.tool_frames}; "
            + ("legacy io (executor callbacks)" if self.legacy_io else "control thread")
            + (", lockstep" if self.lockstep else ""))

    # -- parameters -------------------------------------------------------------------------
    def _values(self) -> dict[str, Any]:
        return {p.name: self.get_parameter(p.name).value for p in PARAMETERS}

    @staticmethod
    def _built(v: dict[str, Any]) -> tuple[law.LawParams, safety.SafetyParams, int]:
        """The law's and the supervisor's parameters and the marker period for the values ``v``;
        ValueError or TypeError with the reason if they do not go together."""
        for name in ("workspace_min", "workspace_max"):
            arr = v[name]
            if arr is None or len(arr) != 3:
                raise ValueError(f"{name} must be 3 values (m)")
        return _law_params(v), _safety_params(v), _marker_every(v)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a change (on-set): the stored values with the requested ones must build the
        law's and the supervisor's parameters. Nothing is applied here (:meth:`_on_parameters_set`)."""
        ours = [prm for prm in params if prm.name in _BY_NAME]  # others (use_sim_time) are rclpy's
        if not ours:
            return SetParametersResult(successful=True)
        v = self._values()
        for prm in ours:
            v[prm.name] = prm.value
        try:
            self._built(v)
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        """Apply a stored change (post-set): rebuild the law's and the supervisor's parameters
        from the stored values and swap them in under ``_lock``, so a control cycle runs wholly
        on the old ones or wholly on the new.

        The cycles that run between the on-set callback and this one still use the old values,
        as they would have while the request was on its way. The values are rebuilt, not kept
        from the on-set callback, so what is applied is what is stored; they were validated
        there, and fail here only if two changes were set at once from two threads, each valid
        with the old values but not together: then the old parameters stay, with an error.
        """
        ours = [prm for prm in params if prm.name in _BY_NAME]
        if not ours:
            return
        try:
            law_params, safety_params, marker_every = self._built(self._values())
        except (ValueError, TypeError) as exc:
            self.get_logger().error(f"parameters {', '.join(p.name for p in ours)} stored but not applied: {exc}")
            return
        with self._lock:
            self.controller.params = law_params
            self.supervisor.params = safety_params
            self._marker_every = marker_every
            self.supervisor.pose.arm_gap = self.supervisor.force.arm_gap = safety_params.setpoint_timeout
            self._speed.window = safety_params.speed_window
        self.get_logger().info("parameters set: " + ", ".join(f"{p.name}={p.value}" for p in ours))

    # -- clocks -----------------------------------------------------------------------------
    def _now(self) -> float:
        """The time stamps are checked against, s: the driver's simulated time in lockstep."""
        if self.lockstep:
            return self._sim_now
        return self.get_clock().now().nanoseconds * 1e-9

    def _sup_now(self) -> float:
        """The watchdogs' clock, s: monotonic wall time, or in lockstep the simulated time of the
        newest joint_states (so a slow machine never trips one); when joint_states have stopped
        for LOCKSTEP_BACKSTOP s of wall time (the driver is gone, not waiting for us), the wall
        time since then is added so the sensor watchdog still fires."""
        if not self.lockstep:
            return time.monotonic()
        silent = time.monotonic() - self._sim_seen
        return self._sim_now + (silent if silent > LOCKSTEP_BACKSTOP else 0.0)

    def _stamp_out_ns(self) -> int:
        """Stamp of what this cycle publishes: in lockstep the cycle's joint_states stamp."""
        if self.lockstep and self._tick_stamp_ns is not None:
            return self._tick_stamp_ns
        return self.get_clock().now().nanoseconds

    # -- inputs (decoded; from the control thread's batches or the legacy callbacks) ---------
    def _reject(self, topic: str, rej: safety.Rejected) -> None:
        n = self.rejections.add(topic, rej)
        key = (topic, rej.reason)
        now = time.monotonic()
        if now - self._log_times.get(key, -math.inf) >= 1.0:
            self._log_times[key] = now
            self.get_logger().warning(f"{topic} rejected ({rej.reason}, {n} so far): {rej}")
        self._publish_status()

    def _joints_in(self, stamp_ns: int, names: Sequence[str], position: Sequence[float],
                   velocity: Sequence[float], t: float, now: float) -> tuple[bool, bool]:
        """Accept a joint state: (accepted, whether its stamp makes a cycle due). ``t`` is the
        watchdogs' time of its arrival, ``now`` the :meth:`_now` its stamp is checked against
        (read once per batch: the clock costs more than the check)."""
        try:
            try:
                q = self.profile.model_order(names, position)
            except ValueError as exc:
                raise safety.Rejected("nonfinite" if "NaN" in str(exc) else "malformed", str(exc)) from None
            if self.lockstep:
                self._sim_now, self._sim_seen = stamp_ns * 1e-9, time.monotonic()
                t = now = self._sim_now
            safety.check_stamp(stamp_ns * 1e-9, now, self.supervisor.params.max_stamp_age)
        except safety.Rejected as rej:
            self._reject("joint_states", rej)
            return False, False
        self._q, self._qd = q, _velocities(names, velocity, len(position), self.profile.joint_names)
        self.supervisor.on_joint_state(t)
        if self.tick_source != "joint_states":
            return True, False
        # Lockstep: the cycles are on the simulated time's grid of 1/rate, where the driver waits.
        due = (lockstep_cycle_due if self.lockstep else cycle_due)(stamp_ns, self._tick_stamp_ns, self.rate)
        if due:
            self._tick_stamp_ns = stamp_ns
        return True, due

    def _wrench_in(self, stamp_ns: int, frame: str, wrench: Sequence[float], t: float, now: float) -> None:
        if self.lockstep and self._sim_seen == -math.inf:
            return  # no simulated time yet to check its stamp against
        try:
            w = safety.check_measured_wrench(wrench, frame, stamp_ns * 1e-9, now,
                                             self.sensor_frame, self.supervisor.params)
        except safety.Rejected as rej:
            self._reject("ft_sensor/wrench", rej)
            return
        if self._convert_wrench:
            w = self.profile.wrench_to_sensor(w)
        if self._estimate is not None:
            w = self._estimate.correct(w, stamp_ns * 1e-9, force_asked=self._fn_target > 0.0)
        self._ft.add(stamp_ns, w)
        self._stamp_ns["wrench"] = stamp_ns
        self.supervisor.on_wrench(stamp_ns * 1e-9 if self.lockstep else t)

    def _desired_pose_in(self, stamp_ns: int, frame: str, p: Sequence[float], q_wxyz: Sequence[float],
                         t: float, now: float) -> None:
        sp = self.supervisor.params
        stamp = stamp_ns * 1e-9
        try:
            pp, qq = safety.check_desired_pose(p, q_wxyz, frame, stamp, now, self.world_frame, sp,
                                               self._last_pose)
            t_s = stamp if stamp != 0.0 else t
            speed = self._speed.speed_if(t_s, pp)
            if speed is not None and speed > sp.max_cartesian_speed:
                reason = (f"desired pose stream moves at {speed:.2f} m/s, above max_cartesian_speed "
                          f"{sp.max_cartesian_speed:g} m/s")
                self.supervisor.request_trip(reason + ": retracting", "speed_trips")
                raise safety.Rejected("speed", reason)
        except safety.Rejected as rej:
            self._reject("grind/desired_pose", rej)
            return
        self._speed.add(t_s, pp)
        self._pose_target = self._last_pose = (pp, qq)
        self._stamp_ns["pose"] = max(self._stamp_ns["pose"], stamp_ns)
        self.supervisor.on_desired_pose(t)

    def _desired_wrench_in(self, stamp_ns: int, frame: str, wrench: Sequence[float], t: float, now: float) -> None:
        try:
            fn = safety.check_desired_force(wrench, frame, stamp_ns * 1e-9, now, self.tool_frames,
                                            self.controller.params.max_force, self.supervisor.params)
        except safety.Rejected as rej:
            self._reject("grind/desired_wrench", rej)
            return
        self._fn_target = fn
        self._stamp_ns["force"] = max(self._stamp_ns["force"], stamp_ns)
        self.supervisor.on_desired_wrench(t)

    # -- legacy_io: one executor callback per message -------------------------------------------
    def _on_joints_msg(self, msg: JointState) -> None:
        if self._joints_in(conv.stamp_to_ns(msg.header.stamp), msg.name, msg.position, msg.velocity,
                           time.monotonic(), self._now())[1]:
            self._tick()

    def _on_wrench_msg(self, msg: WrenchStamped) -> None:
        self._wrench_in(conv.stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                        conv.wrench_from_msg(msg.wrench), time.monotonic(), self._now())

    def _on_desired_pose_msg(self, msg: PoseStamped) -> None:
        p, q = conv.pose_from_msg(msg.pose)
        self._desired_pose_in(conv.stamp_to_ns(msg.header.stamp), msg.header.frame_id, p, q, time.monotonic(),
                              self._now())

    def _on_desired_wrench_msg(self, msg: WrenchStamped) -> None:
        self._desired_wrench_in(conv.stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                                conv.wrench_from_msg(msg.wrench), time.monotonic(), self._now())

    def _on_timer(self) -> None:
        if self.tick_source == "timer":
            self._tick()
            return
        # Paced by joint_states: while they come, they tick; when they stop (driver hung or dead,
        # or all rejected) this keeps the watchdogs and ~/status going at the wall-clock rate.
        now = time.monotonic()
        if now - self._last_tick > 2.5 / self.rate and self.supervisor.joints.age(now) > self.supervisor.params.sensor_timeout:
            self._tick()

    # -- the control thread ---------------------------------------------------------------------
    def _control_loop(self) -> None:
        """Wake on joint_states (or every period when they stop), run the cycle when due."""
        waiter = SubscriptionWaiter(self, [self._in_joints])
        period = 1.0 / self.rate
        with promoted(self.thread_priority, self.get_logger().warning, "the control thread"):
            self._cycles(waiter, period)

    def _cycles(self, waiter: SubscriptionWaiter, period: float) -> None:
        while not self._closing.is_set():
            try:
                # Right after a cycle the next one is most of a period away: sleep through the
                # driver messages in between (they wait in the DDS history) instead of waking
                # for each one. Not in lockstep, where the driver's time may run faster.
                rest = self._last_tick + REST_FRACTION * period - time.monotonic()
                if rest > 0.0 and not self.lockstep:
                    time.sleep(rest)
                ready = waiter.wait(period)
                if self._closing.is_set():
                    break
                with self._lock:
                    self._serve(ready)
            except Exception as exc:  # noqa: BLE001 - never let the cycle die silently
                if self._closing.is_set() or not self.context.ok():
                    break
                self.get_logger().error(f"control thread: {type(exc).__name__}: {exc}", throttle_duration_sec=1.0)
                time.sleep(period)

    def _serve(self, ready: bool) -> None:
        now = time.monotonic()
        due = False
        if ready:
            batch = self._in_joints.drain()
            stamps_now = self._now()  # after the take: every stamp taken is before it
            # Free running, the newest state is the one the cycle uses and the one whose stamp
            # says whether a cycle is due: the older ones of the batch are dropped unread
            # (decoding and checking all eight of a cycle cost about as much as its law), and a
            # refused newest one falls back to the one before it. Lockstep reads every one: the
            # cycle is due on the grid's stamp, which need not be the newest before the driver
            # waits for commands.
            for data in (batch if self.lockstep else reversed(batch)):
                try:
                    sec, nsec, names, pos, vel = self._read_joints(data)
                except ValueError as exc:
                    self._reject("joint_states", safety.Rejected("malformed", str(exc)))
                    continue
                accepted, due_here = self._joints_in(sec * 1_000_000_000 + nsec, names, pos, vel, now, stamps_now)
                due = due or due_here
                if accepted and not self.lockstep:
                    break
        if self.tick_source == "timer":
            due = now - self._last_tick >= 1.0 / self.rate - 2e-4
        if due:
            if self.lockstep:
                self._await_cycle_inputs()
                # The driver waited for this cycle's command while we waited for its inputs: that
                # silence is ours, not a driver gone (the backstop of _sup_now).
                self._sim_seen = time.monotonic()
            self._take_batch(time.monotonic())
            self._tick()
            return
        # No cycle due: joint_states stopped or all refused; the watchdogs go on at the wall rate.
        sup = self.supervisor
        if now - self._last_tick > 2.5 / self.rate and sup.joints.age(self._sup_now()) > sup.params.sensor_timeout:
            if not (self.lockstep and self._tick_stamp_ns is None):  # lockstep: no time before joint_states
                self._take_batch(now)
            self._tick()

    def _take_batch(self, now: float) -> None:
        """Everything that came since the last cycle, oldest first."""
        wrenches, poses, forces = self._in_wrench.drain(), self._in_pose.drain(), self._in_force.drain()
        stamps_now = self._now()  # after the takes: every stamp taken is before it
        for stamp_ns, frame, w in self._decoded(wrenches, cdr.read_wrench, "ft_sensor/wrench"):
            self._wrench_in(stamp_ns, frame, w, now, stamps_now)
        t_sp = self._sim_now if self.lockstep else now
        for stamp_ns, frame, (px, py, pz, qx, qy, qz, qw) in self._decoded(poses, cdr.read_pose, "grind/desired_pose"):
            self._desired_pose_in(stamp_ns, frame, (px, py, pz), (qw, qx, qy, qz), t_sp, stamps_now)
        for stamp_ns, frame, w in self._decoded(forces, cdr.read_wrench, "grind/desired_wrench"):
            self._desired_wrench_in(stamp_ns, frame, w, t_sp, stamps_now)

    def _decoded(self, batch: list[bytes], read: Callable[[bytes], tuple], topic: str) -> Iterator[tuple]:
        """(stamp ns, frame, values) of each message of a batch; a malformed one is rejected."""
        for data in batch:
            try:
                sec, nsec, frame, values = read(data)
            except ValueError as exc:
                self._reject(topic, safety.Rejected("malformed", str(exc)))
                continue
            yield sec * 1_000_000_000 + nsec, frame, values

    def _await_cycle_inputs(self) -> None:
        """Lockstep: wait until the F/T readings up to this cycle's stamp have come and, while a
        set-point stream runs (its set-points came on time last cycle), the set-points stamped up
        to it, so the cycle sees the same inputs however busy the machine is. A stream whose next
        set-point does not come within ``lockstep_wait`` s of wall time has ended."""
        t_ns = self._tick_stamp_ns
        assert t_ns is not None
        tol = 500_000  # half a 1 kHz period
        stamps = self._stamp_ns
        self._wait_for(lambda: stamps["wrench"] >= t_ns - tol, self._wrench_waiter, 0.5)
        period_ns = int(1e9 / self.rate)
        on_time = stamps["pose"] >= t_ns - period_ns - tol and stamps["force"] >= t_ns - period_ns - tol
        if not on_time:
            self._stream_on = False
            return
        # A stream that asks for force waits longer: its end would be a retract (a stepper starved
        # for 0.3 s beside two other cells ended a coverage pass that way); one that asks for 0 N
        # (a pass's unloaded end) ends at the usual wait.
        wait = self.lockstep_wait if self._fn_target <= 0.0 else max(self.lockstep_wait, LOCKSTEP_PRESSING_WAIT)
        if self._wait_for(lambda: stamps["pose"] >= t_ns - tol and stamps["force"] >= t_ns - tol,
                          self._setpoint_waiter, wait):
            if not self._stream_on:
                self.get_logger().info("lockstep: a set-point stream runs; each cycle waits for its set-point")
            self._stream_on = True
        elif self._stream_on:
            self._stream_on = False
            self.get_logger().info(f"lockstep: no set-point for t = {t_ns * 1e-9:.3f} s within "
                                   f"{wait:g} s: the stream has ended")

    def _wait_for(self, condition: Callable[[], bool], waiter: SubscriptionWaiter, timeout: float) -> bool:
        """Take batches until ``condition`` holds (True) or ``timeout`` s of wall time passed."""
        if condition():
            return True
        end = time.monotonic() + timeout
        while True:
            self._take_batch(time.monotonic())
            if condition():
                return True
            left = end - time.monotonic()
            if left <= 0.0 or self._closing.is_set():
                return False
            waiter.wait(min(left, 0.02))

    # -- services ---------------------------------------------------------------------------
    def _on_enable(self, req: SetBool.Request, resp: SetBool.Response) -> SetBool.Response:
        with self._lock:
            return self._enable(req, resp)

    def _enable(self, req: SetBool.Request, resp: SetBool.Response) -> SetBool.Response:
        why = self.supervisor.set_enabled(bool(req.data), self._sup_now())
        resp.success = not why
        resp.message = why or ("enabled: holding the current pose" if req.data else
                               "disabled: not commanding (the arm holds its last set-point)")
        if req.data and not why:
            self._clear_targets()
        self._publish_status()
        return resp

    def _on_reset_fault(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        with self._lock:
            return self._reset_fault(req, resp)

    def _reset_fault(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        sup = self.supervisor
        before = sup.fault
        why = "controller disabled (call ~/enable true)" if not sup.enabled else sup.reset(self._sup_now())
        resp.success = not why
        resp.message = why or (f"cleared ({before})" if before else "no fault: restarted holding the current pose")
        if not why:
            self._clear_targets()
            self.get_logger().info(f"~/reset_fault: {resp.message}")
        self._publish_status()
        return resp

    def _clear_targets(self) -> None:
        # A fresh start holds the current pose until new set-points arrive; the jump check of
        # the next ones refers to where the arm is.
        self._pose_target = None
        self._fn_target = 0.0
        self._speed.clear()
        if self._q is not None:
            p, r = self.controller.robot.fk_matrix(self._q)
            self._last_pose = (p, quat.from_matrix(r))

    # -- cycle ------------------------------------------------------------------------------
    def _cycle_wrench(self) -> np.ndarray:
        """The wrench the law sees this cycle (:meth:`FtWindow.cycle_wrench`), also shown on the
        markers."""
        w = self._ft.cycle_wrench(self.controller.params.max_force)
        self._shown_wrench = w
        return w

    def _tick(self) -> None:
        """One control cycle, then (every ``rate / marker_rate``-th) the viewers' markers: after the
        command is out, so they never delay it."""
        self._cycle()
        if self._marker_every:
            self._marker_countdown -= 1
            if self._marker_countdown <= 0:
                self._marker_countdown = self._marker_every
                self._publish_markers()

    def _cycle(self) -> None:
        sup, ctl = self.supervisor, self.controller
        now = self._sup_now()
        self._last_tick = time.monotonic()
        force_asked = self._fn_target > 0.0
        decision = sup.tick(now, ctl.pressing(self._ft.pressing_mean(), force_asked), force_asked=force_asked)
        q = self._q
        stamp_ns = self._stamp_out_ns()
        self._shown, self._shown_wrench = None, self._ft.latest
        if q is not None and sup.joints.age(now) <= sup.params.sensor_timeout:
            p, r = ctl.robot.fk_matrix(q)
            self._shown = (p, r, stamp_ns)
            self._publish_tool_pose(p, quat.from_matrix(r), stamp_ns)
        if not decision.command or q is None:
            self._acknowledge(stamp_ns)
            self._publish_status()
            return
        if sup.needs_reset:
            ctl.reset(q)
            p, r = ctl.commanded_pose()
            self._last_pose = (p, quat.from_matrix(r))
            self._clear_targets()
            if self._last_cmd is not None and np.abs(self._last_cmd - q).max() > 0.05:
                self._last_cmd = None  # the arm is elsewhere (e.g. the driver restarted): start afresh
        if decision.trip:
            ctl.trip(decision.trip)
        if self._pose_target is not None and not ctl.in_fault:
            try:
                ctl.set_targets(self._pose_target[0], self._pose_target[1], self._fn_target)
            except ValueError:
                pass  # e.g. max_force lowered below the desired force: update() retracts
        try:
            q_set = ctl.update(q, self._cycle_wrench(), self._qd)
            q_set = safety.limit_step(q_set, self._last_cmd, self._max_step)
        except ValueError as exc:
            self.get_logger().error(f"control step failed, not commanding: {exc}", throttle_duration_sec=1.0)
            self._acknowledge(stamp_ns)
            return
        fault_before = sup.mode == safety.Mode.FAULT
        sup.after_step(ctl.fault)
        if sup.mode == safety.Mode.FAULT and not fault_before:
            self.get_logger().error(f"FAULT: {sup.fault}; retracting (clear with ~/reset_fault or ~/enable true)")
        if self.legacy_io:
            conv.joint_state(self.profile.joint_names, q_set, conv.stamp_from_ns(stamp_ns), msg=self._cmd)
            self.pub_cmd.publish(self._cmd)
        elif self._float_commands:  # the driver's order is the chain's (the profile maps the names)
            self._float_cmd.data = q_set.tolist()
            self.pub_cmd.publish(self._float_cmd)
        else:
            sec, nsec = divmod(stamp_ns, 1_000_000_000)
            self.pub_cmd.publish(self._cmd_writer.pack(sec, nsec, q_set.tolist()))
        self._last_cmd = q_set
        self._publish_status()

    def _publish_markers(self) -> None:
        """grind/tool_markers: the tool at the measured TCP and the force the law saw this cycle
        (the arrow deleted while the F/T readings are stale); nothing while joint_states are."""
        if self._shown is None:
            return
        p, r, stamp_ns = self._shown
        sup = self.supervisor
        force = None
        if sup.wrench.age(self._sup_now()) <= sup.params.sensor_timeout:
            force = (r @ self._r_tcp_sensor) @ self._shown_wrench[:3]
        self.pub_markers.publish(self._tool_markers.update(stamp_ns, p, r, force))

    def _publish_tool_pose(self, p: np.ndarray, q_wxyz: np.ndarray, stamp_ns: int) -> None:
        if self.legacy_io:
            conv.pose_stamped(p, q_wxyz, self.world_frame, conv.stamp_from_ns(stamp_ns), self._pose)
            self.pub_pose.publish(self._pose)
            return
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        self.pub_pose.publish(self._pose_writer.pack(sec, nsec, p.tolist(),
                                                     (q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0])))

    def _acknowledge(self, stamp_ns: int) -> None:
        """Lockstep: a cycle that does not command still answers the driver, which waits for it,
        with an empty JointState (no positions: hold the set-point you have)."""
        if self.lockstep and self._tick_stamp_ns is not None:
            sec, nsec = divmod(stamp_ns, 1_000_000_000)
            self.pub_cmd.publish(Float64MultiArray() if self._float_commands else cdr.empty_joint_state(sec, nsec))

    # -- reporting --------------------------------------------------------------------------
    def _status(self) -> dict[str, Any]:
        sup, ctl = self.supervisor, self.controller
        info = ctl.last_info
        return {"state": sup.mode.value, "reason": sup.fault,
                "phase": info.phase.name if info is not None else "",
                "enabled": sup.enabled, "retract_done": ctl.retract_done if ctl.in_fault else False,
                "rejected": self.rejections.reasons()}

    def _publish_status(self, force: bool = False) -> None:
        status = self._status()
        if status == self._last_status and not force:
            return
        if status["state"] != self._last_status.get("state"):
            text = f"state {status['state']}" + (f": {status['reason']}" if status["reason"] else "")
            if status["state"] in ("running", "holding"):
                self.get_logger().info(text)
            else:
                self.get_logger().warning(text)
        self._last_status = status
        self.pub_status.publish(**status)

    def _publish_diagnostics(self) -> None:
        sup = self.supervisor
        st = self._status()
        values = {"state": st["state"], "fault": st["reason"], "phase": st["phase"], "enabled": str(st["enabled"]),
                  "rejected_total": str(self.rejections.total), "last_rejection": self.rejections.last,
                  "joint_states_age_ms": f"{min(sup.joints.age(self._sup_now()), 1e9) * 1e3:.0f}",
                  "ft_sensor_wrench_age_ms": f"{min(sup.wrench.age(self._sup_now()), 1e9) * 1e3:.0f}",
                  "last_sensor_gap_ms": f"{sup.last_gap * 1e3:.0f}"}
        values.update({f"events.{k}": str(n) for k, n in sup.events.items()})
        values.update({f"rejected.{k}": str(n) for k, n in self.rejections.flat().items()})
        status = DiagnosticStatus(level=_LEVEL[sup.mode], name=f"{self.get_name()}: safety",
                                  message=st["state"] + (f": {st['reason']}" if st["reason"] else ""),
                                  hardware_id="iiwa14",
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(msg)

    def destroy_node(self) -> None:
        """Stop the control thread, then destroy the node."""
        self._closing.set()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(timeout=2.0)
        super().destroy_node()


def _velocities(names: Sequence[str], velocity: Sequence[float], n_positions: int,
                expected: Sequence[str] = desc.JOINT_NAMES) -> np.ndarray | None:
    """Joint speeds (7,) rad/s from a joint state's names and velocities, in the model's joint
    order (``expected``: the driver's names of the model's joints); None when it has none (or
    bad ones): the measured TCP speed limit is then not checked."""
    if len(velocity) != n_positions or len(velocity) == 0:
        return None
    arr = np.asarray(velocity, float)
    if len(names) and list(names) != list(expected):
        index = {n: i for i, n in enumerate(names)}
        arr = arr[[index[n] for n in expected]]
    return arr if arr.shape == (7,) and np.isfinite(arr).all() else None


def main(args: Sequence[str] | None = None) -> int:
    return run_node(ImpedanceController, args)



if __name__ == "__main__":
    raise SystemExit(main())
