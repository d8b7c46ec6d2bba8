"""sim_bridge: the MuJoCo cell as a ROS 2 robot driver.

Physics runs at ``rate`` (1 kHz) in a dedicated thread sleeping to absolute deadlines (paced to
wall time unless ``pace_to_wall_time`` is false; when it falls more than 50 ms behind it
resynchronizes instead of racing, so on a loaded machine the simulation runs slower than real
time). Header stamps advance with the simulated time and are re-anchored to the wall clock at
each resynchronization (never more than 50 ms behind it): the time between two stamps is the
simulated time between them. Every step publishes ``joint_states`` and
``ft_sensor/wrench``, every ``tool_pose_divider`` steps the ground truth ``sim/tool_pose``, and
every ``rtf_report_period`` seconds the real-time factor on ``sim/real_time_factor`` (and the
log).

Topics (relative names: namespaces and remaps work)
- sub ``joint_commands`` (sensor_msgs/JointState; position = joint impedance set-point, rad)
- pub ``joint_states`` (sensor_msgs/JointState: position, velocity, effort = commanded torque)
- pub ``ft_sensor/wrench`` (geometry_msgs/WrenchStamped: environment on tool, frame ``ft_sensor``)
- pub ``sim/tool_pose`` (geometry_msgs/PoseStamped, TCP in ``world``)
- pub ``sim/wrench`` (geometry_msgs/WrenchStamped, with ``sim/tool_pose``: the F/T sensor's exact
  reading, ground truth, when a driver profile publishes another wrench)
- pub ``sim/real_time_factor`` (std_msgs/Float64)
- pub ``clock`` (rosgraph_msgs/Clock, the simulated time, with ``sim/tool_pose``): recorded
  with a grind, it lets the report measure transients in the cell's own time; nodes started
  with ``use_sim_time:=true`` run on it (none here needs to: the controller keeps step with
  ``joint_states``).
- srv ``~/reset`` (std_srvs/Trigger): back to the start configuration, set-point = start.

Command watchdog (what a real drive does when its controller goes silent): once commands have
come, a gap longer than ``command_timeout`` makes the drive hold the joints where they are
measured, which takes the impedance spring's pre-load off: a tool pressing on the part stops
pressing instead of pushing on with the last set-point. The next command is followed again.

Command interpolation (what a real drive does between its controller's set-points): each command
is reached by a linear ramp over ``command_ramp`` s (default 0.008, one 125 Hz control cycle;
:mod:`geo_dmp_ros.sim.command_ramp`). Applied whole, the 8 ms staircase drove a 125 Hz ripple of
the contact force that made up most of its error. 0 applies each command whole at the next step.

The 1 kHz streams go out as CDR bytes (:mod:`.cdr`) and the physics thread takes
``joint_commands`` itself (``legacy_io`` true: message objects and an executor callback per
command, for comparison). ``lockstep`` true: every ``lockstep_steps`` steps the simulation waits
for the controller's command stamped with that simulated time, and every stamp is simulated
time (docs/robot_cell.md, "Real time on two cores, and lockstep").

Driver profiles (:mod:`.driver_params`): the bridge can present another driver's interface,
so the path to a real arm runs here. With ``config/profiles/lbr_fri_ros2_stack.yaml`` it
publishes ``/lbr/joint_states`` (``lbr_A1`` ... ``lbr_A7``) and the wrench on
``/lbr/force_torque_broadcaster/wrench`` in ``lbr_link_ee`` every ``state_divider`` steps
(10: 100 Hz, the driver's update rate), takes std_msgs/Float64MultiArray positions on
``/lbr/forward_position_controller/commands``, and with ``wrench_mode`` ``estimated``
publishes the wrench as a joint-torque estimate would be (:mod:`geo_dmp_ros.sim.wrench_estimate`:
10 Hz low-pass ``estimate_cutoff_hz``, dead zone ``estimate_threshold``, drifting bias
``estimate_drift``, noise ``estimate_noise``). A Float64MultiArray carries no stamp: in lockstep
the command that comes while the bridge waits is the one for that cycle (an empty one, as an
empty JointState, means "hold what you have").

Parameters: see ``config/sim_bridge.yaml``.
"""
from __future__ import annotations

import threading
import time
from typing import Sequence

from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from ..robot import model as desc
from ..sim.cell import Cell
from ..sim.command_ramp import CommandRamp
from ..sim.wrench_estimate import LBR_THRESHOLD, EstimatedWrench
from . import cdr
from . import conversions as conv
from .driver_params import declare_profile_parameters, profile_from_parameters
from .intake import RawIntake, SubscriptionWaiter
from .qos import SENSOR
from .realtime import checked_priority, promoted
from .runner import run_node


class SimBridge(Node):
    """The simulated iiwa 14 cell behind the driver topics."""

    def __init__(self) -> None:
        super().__init__("sim_bridge")
        p = self.declare_parameter
        part = p("part", "gentle").value
        tool = p("tool", "disc").value
        self.rate = float(p("rate", 1000.0).value)
        self.pace = bool(p("pace_to_wall_time", True).value)
        self.pose_divider = max(1, int(p("tool_pose_divider", 8).value))
        self.rtf_period = float(p("rtf_report_period", 5.0).value)
        stiffness = float(p("stiffness", 1500.0).value)
        damping_ratio = float(p("damping_ratio", 0.7).value)
        noise = (float(p("ft_noise_force", 0.0).value), float(p("ft_noise_torque", 0.0).value))
        seed = int(p("seed", 0).value)
        start_where = [float(v) for v in p("start_where", [0.6, 0.0]).value]
        start_clearance = float(p("start_clearance", 0.02).value)
        initial_value = p("initial_joints", Parameter.Type.DOUBLE_ARRAY).value
        initial = [] if initial_value is None else [float(v) for v in initial_value]
        self.world_frame = str(p("world_frame", "world").value)
        self.command_timeout = float(p("command_timeout", 0.5).value)
        # A drive interpolates between its controller's set-points (sim/command_ramp.py): each
        # command is reached by a linear ramp over command_ramp s (0: applied whole, a staircase).
        self.command_ramp = float(p("command_ramp", 0.008).value)
        self.legacy_io = bool(p("legacy_io", False).value)
        self.lockstep = bool(p("lockstep", False).value)
        self.lockstep_steps = int(p("lockstep_steps", 8).value)
        # Longer than the controller waits for a starved stepper's set-points (3 s while
        # pressing): a cycle that waits for its inputs must not see the simulation run free.
        self.lockstep_timeout = float(p("lockstep_timeout", 5.0).value)
        # The physics thread is the plant: SCHED_FIFO where permitted (0 = normal scheduling), so
        # other work on the machine cannot slow it; rate-monotonic with the cell's other loops:
        # above the stepper (50, also 1 kHz) and the controller's 125 Hz cycle (45).
        self.thread_priority = checked_priority(p("thread_priority", 60).value)
        if self.lockstep and self.legacy_io:
            raise ValueError("lockstep needs legacy_io false (the physics thread takes the commands)")
        if not 0.05 <= self.lockstep_timeout <= 60.0:
            raise ValueError(f"lockstep_timeout must be in [0.05, 60] s, got {self.lockstep_timeout}")
        if self.lockstep and not 1 <= self.lockstep_steps <= 1000:
            raise ValueError(f"lockstep_steps must be in [1, 1000], got {self.lockstep_steps}")
        if self.rate <= 0 or 1.0 / self.rate > 0.005:
            raise ValueError(f"rate must be >= 200 Hz, got {self.rate}")
        if not 0.0 <= self.command_ramp <= 0.1:
            raise ValueError(f"command_ramp must be in [0, 0.1] s, got {self.command_ramp}")
        self.ramp_steps = max(1, int(round(self.command_ramp * self.rate)))
        if not 0.0 <= self.command_timeout <= 10.0:
            raise ValueError(f"command_timeout must be in [0, 10] s, got {self.command_timeout}")
        # The driver this bridge presents (default: this package's own contract).
        declare_profile_parameters(self)
        self.state_divider = int(p("state_divider", 1).value)
        self.wrench_mode = str(p("wrench_mode", "sensor").value)
        estimate = (float(p("estimate_cutoff_hz", 10.0).value),
                    [float(x) for x in p("estimate_threshold", list(LBR_THRESHOLD)).value],
                    float(p("estimate_drift", 0.05).value), float(p("estimate_noise", 0.3).value))
        if not 1 <= self.state_divider <= 100:
            raise ValueError(f"state_divider must be in [1, 100], got {self.state_divider}")
        if self.lockstep and self.lockstep_steps % self.state_divider:
            raise ValueError(f"lockstep_steps ({self.lockstep_steps}) must be a multiple of state_divider "
                             f"({self.state_divider}): each cycle's joint_states must go out before the bridge waits")
        if self.wrench_mode not in ("sensor", "estimated"):
            raise ValueError(f"wrench_mode must be sensor or estimated, got {self.wrench_mode!r}")

        self.cell = Cell(part, tool, stiffness, damping_ratio, ft_noise=noise, seed=seed,
                         timestep=1.0 / self.rate)
        try:
            self.profile = profile_from_parameters(self).bind(self.cell.robot)
        except ValueError as exc:
            raise ValueError(f"sim_bridge: driver profile: {exc}") from None
        self.estimator = (EstimatedWrench(1.0 / self.rate, estimate[0], estimate[1], estimate[2], estimate[3], seed)
                          if self.wrench_mode == "estimated" else None)
        self._cycle_stamp_ns = -1  # lockstep, stampless commands: the cycle a command answers
        self._heard = False  # lockstep: a command came while running free
        if initial:
            self.q_start = self.cell.robot.check_q(initial, "initial_joints")
        else:
            where = start_where[0] if part == "chamfer" else (start_where[0], start_where[1])
            self.q_start = self.cell.reset_above(where, start_clearance).q
        self.cell.reset(self.q_start)
        self._ramp = CommandRamp(self.q_start, self.ramp_steps)  # the set-point, interpolated
        self._lock = threading.Lock()
        self._last_command = float("nan")  # monotonic time of the last accepted command; nan: none yet
        self._holding = False

        sensor_qos = SENSOR
        prof = self.profile
        self.pub_js = self.create_publisher(JointState, prof.joint_states_topic, sensor_qos)
        self.pub_w = self.create_publisher(WrenchStamped, prof.wrench_topic, sensor_qos)
        self.pub_pose = self.create_publisher(PoseStamped, "sim/tool_pose", sensor_qos)
        # Ground truth of the force when the driver's wrench is not the F/T sensor's reading.
        self.true_wrench = self.estimator is not None or not prof.identity_wrench
        self.pub_true_w = (self.create_publisher(WrenchStamped, "sim/wrench", sensor_qos) if self.true_wrench
                           else None)
        self.pub_rtf = self.create_publisher(Float64, "sim/real_time_factor", 10)
        self.pub_clock = self.create_publisher(Clock, "clock", 10)
        self._cmd_type = JointState if prof.command_type == "joint_state" else Float64MultiArray
        if self.legacy_io:
            self.create_subscription(self._cmd_type, prof.command_topic, self._on_command, sensor_qos)
        else:  # taken by the physics thread itself, once per step (and waited for in lockstep)
            self._in_cmd = RawIntake(self, self._cmd_type, prof.command_topic, sensor_qos)
            self._cmd_waiter = SubscriptionWaiter(self, [self._in_cmd])
        self.create_service(Trigger, "~/reset", self._on_reset)
        self._js_writer = cdr.JointStateWriter(prof.joint_names)
        self._w_writer = cdr.WrenchWriter(prof.wrench_frame)
        self._true_w_writer = cdr.WrenchWriter(desc.FT_FRAME)
        self._pose_writer = cdr.PoseWriter(self.world_frame)
        self._steps = 0  # physics steps since start-up: lockstep stamps are steps x dt
        self._locked = False  # lockstep: commands are coming, each cycle waits for its own
        self._lockstep_waits = 0

        self._js = JointState()
        self._js.name = list(prof.joint_names)
        self._w = WrenchStamped()
        self._pose = PoseStamped()
        self._clock = Clock()
        self.real_time_factor = float("nan")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._physics_loop, name="physics", daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"sim_bridge: part {part}, tool {tool}, {self.rate:.0f} Hz, K {stiffness} N m/rad, "
            f"paced {self.pace}; driver profile {prof.name}: state on {prof.joint_states_topic} and "
            f"{prof.wrench_topic} ({prof.wrench_frame}, {self.wrench_mode}) at {self.rate / self.state_divider:g} Hz, "
            f"commands on {prof.command_topic} ({prof.command_type})")

    # -- callbacks (executor thread) --------------------------------------------------------
    def _on_command(self, msg: JointState | Float64MultiArray) -> None:
        """legacy_io: one executor callback per command."""
        if isinstance(msg, Float64MultiArray):
            self._accept_command([], msg.data)
        else:
            self._accept_command(list(msg.name), msg.position)

    def _accept_command(self, names: Sequence[str], position: Sequence[float]) -> bool:
        """Take a command's positions as the set-point; an empty command (lockstep's "hold what
        you have") only counts as heard. False when refused."""
        if len(position) == 0 and len(names) == 0:
            with self._lock:
                self._last_command = time.monotonic()
            return True
        try:
            q = self.profile.model_order(names, position)
        except ValueError as exc:
            self.get_logger().warning(f"joint_commands ignored: {exc}", throttle_duration_sec=1.0)
            return False
        if not self.cell.robot.within_limits(q):
            self.get_logger().warning("joint_commands ignored: outside the joint limits", throttle_duration_sec=1.0)
            return False
        with self._lock:
            self._ramp.command(q)
            self._last_command = time.monotonic()
            resumed, self._holding = self._holding, False
        if resumed:
            self.get_logger().info("joint_commands back: following them again")
        return True

    def _take_commands(self) -> int:
        """Physics thread: apply the waiting commands in order; the newest stamp (ns) taken, -1
        if none."""
        first = self._in_cmd.take()
        if first is None:
            return -1  # the usual case: commands come at the controller's rate, steps at 1 kHz
        newest = -1
        for data in [first, *self._in_cmd.drain()]:
            try:
                if self._cmd_type is JointState:
                    sec, nsec, names, pos, _vel = cdr.read_joint_state(data)
                    stamp_ns = sec * 1_000_000_000 + nsec
                else:  # no stamp: it answers the cycle the bridge waits at (100 Hz: rclpy's decoding)
                    names, pos = [], deserialize_message(data, Float64MultiArray).data
                    stamp_ns = self._cycle_stamp_ns
            except Exception as exc:  # noqa: BLE001 - a malformed command is refused, never applied
                self.get_logger().warning(f"joint_commands ignored: {exc}", throttle_duration_sec=1.0)
                continue
            if self._accept_command(names, pos):
                newest = max(newest, stamp_ns)
        return newest

    def _await_command(self, stamp_ns: int) -> None:
        """Lockstep: hold the simulation until the command for the cycle stamped ``stamp_ns``
        (or later) has come. Before the first command, and after ``lockstep_timeout`` s of wall
        time without one (the controller is gone), the simulation runs free, paced, until
        commands come again."""
        self._cycle_stamp_ns = stamp_ns  # what a stampless command that comes now answers
        if not self._locked:
            if self._take_commands() >= 0 or self._heard:
                self._locked, self._heard = True, False
                self.get_logger().info("lockstep: commands are coming; each cycle waits for its command")
            return
        end = time.monotonic() + self.lockstep_timeout
        while not self._stop.is_set():
            if self._take_commands() >= stamp_ns:
                return
            left = end - time.monotonic()
            if left <= 0.0:
                self._locked, self._heard = False, False
                self._lockstep_waits += 1
                self.get_logger().warning(f"lockstep: no joint_commands for the cycle at t = {stamp_ns * 1e-9:.3f} s "
                                       f"within {self.lockstep_timeout:g} s: running free until they come")
                return
            self._cmd_waiter.wait(min(left, 0.05))

    def _on_reset(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        with self._lock:
            self.cell.reset(self.q_start)
            self._ramp.hold(self.q_start)
            self._last_command, self._holding = float("nan"), False
            self._anchor_stamps()  # the simulated time restarted
            if self.estimator is not None:
                self.estimator.reset()
        resp.success, resp.message = True, "cell reset to the start configuration"
        return resp

    # -- physics thread ---------------------------------------------------------------------
    def _physics_loop(self) -> None:
        with promoted(self.thread_priority, self.get_logger().warning, "the physics"):
            self._physics_steps()

    def _physics_steps(self) -> None:
        dt = 1.0 / self.rate
        dt_ns = int(round(1e9 / self.rate))
        start = time.monotonic()
        n = 0
        window_wall, window_steps = start, 0
        self._anchor_stamps()
        while not self._stop.is_set():
            if self.pace:
                target = start + n * dt
                delay = target - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -0.05:  # far behind (a stall): resynchronize, do not race
                    start, n = time.monotonic(), 0
                    self._anchor_stamps()
            if not self.legacy_io and not self._locked and self._take_commands() >= 0:
                self._heard = True  # lockstep: commands are coming (locked at the next cycle)
            with self._lock:
                self._watch_commands()
                self.cell.step(self._ramp.step())
                self._steps += 1
                try:
                    self._publish(self._steps)
                except Exception:
                    if not self.context.ok():
                        break  # shut down (Ctrl-C, SIGTERM) while publishing: stop quietly
                    raise
            if self.lockstep and self._steps % self.lockstep_steps == 0:
                self._await_command(self._steps * dt_ns)
            n += 1
            window_steps += 1
            now = time.monotonic()
            if now - window_wall >= self.rtf_period:
                self.real_time_factor = window_steps * dt / (now - window_wall)
                self.pub_rtf.publish(Float64(data=self.real_time_factor))
                self.get_logger().info(f"real-time factor {self.real_time_factor:.3f} "
                                       f"({window_steps / (now - window_wall):.1f} steps/s)")
                window_wall, window_steps = now, 0

    def _anchor_stamps(self) -> None:
        """Stamps advance with the simulated time from here, starting at the wall clock's now.

        Paced, the simulation lags the wall clock by at most 50 ms before the loop resynchronizes
        and this re-anchors, so stamps stay within 50 ms of the wall clock (stale-stamp checks
        hold) while their differences are the simulated time between the messages: what the
        controller's cycle keeps step with."""
        self._stamp_origin_ns = time.time_ns() - int(round(self.cell.t * 1e9))

    def _stamp_ns(self) -> int:
        if self.lockstep:  # the simulated time alone: every node's clock in lockstep
            return self._steps * int(round(1e9 / self.rate))
        if not self.pace:  # faster than real time: the wall clock (stamps must not run ahead)
            return time.time_ns()
        return self._stamp_origin_ns + int(round(self.cell.t * 1e9))

    def _watch_commands(self) -> None:
        """Hold the measured joints once commands stopped for ``command_timeout`` (lock held)."""
        if self._holding or self.command_timeout <= 0.0 or self._last_command != self._last_command:
            return
        silent = time.monotonic() - self._last_command
        if silent > self.command_timeout:
            self._ramp.hold(self.cell.state.q)
            self._holding = True
            self.get_logger().warning(f"no joint_commands for {silent * 1e3:.0f} ms (command_timeout "
                                   f"{self.command_timeout:g} s): holding the measured joints")

    def _driver_wrench(self, state_due: bool) -> list[float] | None:
        """The wrench the driver publishes this step (None: not due), in its frame and sign;
        the estimator, if any, runs every step."""
        w = self.cell.wrench() if (state_due or self.estimator is not None) else None
        if self.estimator is not None:
            self.estimator.step(w)
            if not state_due:
                return None
            w = self.estimator.reading()
        if not state_due:
            return None
        return (self.profile.wrench_from_sensor(w) if self.true_wrench else w).tolist()

    def _publish(self, n: int) -> None:
        stamp_ns = self._stamp_ns()
        cell = self.cell
        pose_due = n % self.pose_divider == 0
        state_due = n % self.state_divider == 0
        wrench = self._driver_wrench(state_due)
        if self.legacy_io:
            stamp = conv.stamp_from_ns(stamp_ns)
            if state_due:
                st = cell.state
                conv.joint_state(self.profile.joint_names, st.q, stamp, st.qd, st.tau, self._js)
                self.pub_js.publish(self._js)
                conv.wrench_stamped(wrench, self.profile.wrench_frame, stamp, self._w)
                self.pub_w.publish(self._w)
            if pose_due:
                p, q = cell.tool_pose()
                conv.pose_stamped(p, q, self.world_frame, stamp, self._pose)
                self.pub_pose.publish(self._pose)
                self._clock.clock = conv.stamp_from_ns(int(round(cell.t * 1e9)))
                self.pub_clock.publish(self._clock)
            return
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        if state_due:
            self.pub_js.publish(self._js_writer.pack(sec, nsec, *cell.joint_lists()))
            self.pub_w.publish(self._w_writer.pack(sec, nsec, wrench))
        if pose_due:
            p, q = cell.tool_pose()
            self.pub_pose.publish(self._pose_writer.pack(sec, nsec, p.tolist(), (q[1], q[2], q[3], q[0])))
            if self.pub_true_w is not None:
                self.pub_true_w.publish(self._true_w_writer.pack(sec, nsec, cell.wrench().tolist()))
        if self.lockstep:
            if n % self.lockstep_steps == 0:  # each cycle's time, before the bridge waits
                self.pub_clock.publish(cdr.clock_bytes(sec, nsec))
        elif pose_due:
            self.pub_clock.publish(cdr.clock_bytes(*divmod(int(round(cell.t * 1e9)), 1_000_000_000)))

    def destroy_node(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    return run_node(SimBridge, args)


if __name__ == "__main__":
    raise SystemExit(main())
