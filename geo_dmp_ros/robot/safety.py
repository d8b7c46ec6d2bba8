"""What the grinding controller does when things go wrong: input checks and watchdogs (pure).

The impedance_controller node feeds every incoming message through the checks here and every
control tick through :class:`Supervisor`; this module knows no ROS (times are plain seconds,
frames plain strings), so the tests drive it directly.

Input checks (:func:`check_desired_pose`, :func:`check_desired_force`,
:func:`check_measured_wrench`, :func:`check_stamp`) raise :class:`Rejected` with one of the
reason codes in :data:`REASONS` and a message that says what was expected. A rejected message
changes nothing: the last accepted value stays in force and the watchdogs do not see it.

Watchdogs (:class:`Supervisor`, one call of :meth:`Supervisor.tick` per control cycle):

- **Sensors** (``joint_states``, ``ft_sensor/wrench``): stale for more than
  ``sensor_timeout`` -> SENSOR_LOST: no joint commands (the arm holds its last set-point on
  the driver side). Back within ``sensor_recovery`` -> the controller carries on where it
  was (counted as a sensor gap). Lost longer while it was busy (pressing, following a
  set-point stream, retracting) -> SENSOR_FAULT, latched until a reset; while idle (holding
  a pose, no stream) -> it restarts from the measured joints when they return.
- **Set-points** (``grind/desired_pose``, ``grind/desired_wrench``): a stream is watched once
  two messages arrived within ``setpoint_timeout`` of each other. Stale for more than
  ``setpoint_timeout`` while the controller presses (a force is wanted, or contact is felt)
  and the stream's latest desired wrench asks for a force -> a safe retract
  (:func:`geo_dmp_ros.robot.control_law.trip`), FAULT, latched. Stale while not pressing, or
  after the stream asked for 0 N (a pass that ended unloaded, its tool still resting on the
  part) -> HOLDING: the last pose is held, a new stream takes over again.
- **Set-point speed**: a desired pose stream moving faster than ``max_cartesian_speed``
  (over ``speed_window``) trips a safe retract too (:class:`SpeedMonitor`).

A condition must hold on ``confirm_ticks`` consecutive ticks before it acts, so a tick that
runs late (the controller itself stalled, its input callbacks not yet run) does not trip.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

#: Why an input was rejected.
REASONS: dict[str, str] = {
    "nonfinite": "a value is NaN or inf",
    "quaternion": "the orientation is not a unit quaternion (norm off by more than quaternion_tol)",
    "frame": "the header frame_id is not the expected one",
    "stale_stamp": "the header stamp is older (or further ahead) than max_stamp_age",
    "force_range": "the desired normal force is outside [0, max_force)",
    "jump": "the desired pose jumps more than max_jump / max_jump_angle from the last accepted one",
    "workspace": "the desired position is outside the workspace box",
    "speed": "the desired pose stream moves faster than max_cartesian_speed",
    "malformed": "the message does not have the expected content (e.g. joints missing)",
}


class Rejected(ValueError):
    """An input refused at the boundary: ``reason`` is a key of :data:`REASONS`."""

    def __init__(self, reason: str, message: str) -> None:
        if reason not in REASONS:
            raise KeyError(f"unknown rejection reason {reason!r}")
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class SafetyParams:
    """Limits of the input checks and the watchdogs.

    Attributes
    ----------
    sensor_timeout : float
        joint_states / wrench older than this -> no commands, s.
    sensor_recovery : float
        A sensor gap up to this long is ridden through; longer latches SENSOR_FAULT, s.
    setpoint_timeout : float
        Set-point stream silent for longer -> retract (pressing) or hold, s.
    confirm_ticks : int
        Consecutive ticks a watchdog condition must hold before it acts.
    max_stamp_age : float
        Largest |now - header stamp| of an input with a non-zero stamp, s.
    quaternion_tol : float
        Largest deviation of a quaternion's norm from 1.
    max_jump : float
        Largest distance of a desired position from the last accepted one, m.
    max_jump_angle : float
        Largest rotation of a desired orientation from the last accepted one, rad.
    workspace_min, workspace_max : ndarray, shape (3,)
        Box (world, m) that desired positions must lie in.
    max_cartesian_speed : float
        Fastest desired pose stream accepted, m/s (faster trips a retract).
    speed_window : float
        Time span over which the stream's speed is estimated, s.
    """

    sensor_timeout: float = 0.05
    sensor_recovery: float = 0.5
    setpoint_timeout: float = 0.05
    confirm_ticks: int = 2
    max_stamp_age: float = 0.5
    quaternion_tol: float = 1e-3
    max_jump: float = 0.05
    max_jump_angle: float = math.radians(20.0)
    workspace_min: Array = field(default_factory=lambda: np.array([0.2, -0.6, 0.1]))
    workspace_max: Array = field(default_factory=lambda: np.array([1.0, 0.6, 1.0]))
    max_cartesian_speed: float = 0.5
    speed_window: float = 0.03

    def __post_init__(self) -> None:
        lo = np.asarray(self.workspace_min, float)
        hi = np.asarray(self.workspace_max, float)
        if lo.shape != (3,) or hi.shape != (3,) or not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise ValueError(f"SafetyParams: workspace_min/max must be 3 finite values (m), got {lo}, {hi}")
        if not (lo < hi).all():
            raise ValueError(f"SafetyParams: workspace_min {lo.tolist()} must be below workspace_max {hi.tolist()}")
        object.__setattr__(self, "workspace_min", lo.copy())
        object.__setattr__(self, "workspace_max", hi.copy())
        positive = ("sensor_timeout", "setpoint_timeout", "max_stamp_age", "quaternion_tol", "max_jump",
                    "max_jump_angle", "max_cartesian_speed", "speed_window")
        for name in positive:
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SafetyParams.{name} must be finite and > 0, got {getattr(self, name)}")
        if not self.sensor_recovery >= self.sensor_timeout:
            raise ValueError(f"SafetyParams: sensor_recovery ({self.sensor_recovery} s) must be >= "
                             f"sensor_timeout ({self.sensor_timeout} s)")
        if int(self.confirm_ticks) != self.confirm_ticks or self.confirm_ticks < 1:
            raise ValueError(f"SafetyParams.confirm_ticks must be an integer >= 1, got {self.confirm_ticks}")


# -- input checks -----------------------------------------------------------------------------
def check_stamp(stamp: float, now: float, max_age: float) -> None:
    """Refuse a header stamp (s) further than ``max_age`` from ``now`` (s); 0 = unstamped, accepted."""
    if stamp == 0.0:
        return
    age = now - stamp
    if not abs(age) <= max_age:
        when = f"{age:.3f} s old" if age > 0 else f"{-age:.3f} s in the future"
        raise Rejected("stale_stamp", f"stamp {when} (limit {max_age} s)")


def check_frame(frame_id: str, accepted: tuple[str, ...], what: str) -> None:
    """Refuse a frame_id not in ``accepted``."""
    if frame_id not in accepted:
        raise Rejected("frame", f"{what} in frame {frame_id!r}, expected {' or '.join(repr(a) for a in accepted)}")


def check_desired_pose(p: ArrayLike, q_wxyz: ArrayLike, frame_id: str, stamp: float, now: float,
                       world_frame: str, params: SafetyParams,
                       last: tuple[Array, Array] | None = None) -> tuple[Array, Array]:
    """Validate a desired TCP pose.

    Parameters
    ----------
    p : array_like, shape (3,)
        Position, m, world.
    q_wxyz : array_like, shape (4,)
        Orientation (w, x, y, z).
    frame_id : str
        The message's frame; must be ``world_frame``.
    stamp, now : float
        Header stamp and current time, s (stamp 0 = not stamped).
    world_frame : str
    params : SafetyParams
    last : tuple of ndarray, optional
        Last accepted (or currently commanded) pose (p (3,), q wxyz (4,)) for the jump check.

    Returns
    -------
    p : ndarray, shape (3,)
    q : ndarray, shape (4,)
        Renormalized quaternion, sign continued from ``last``.

    Raises
    ------
    Rejected
        With reason nonfinite, quaternion, frame, stale_stamp, workspace or jump.
    """
    # In floats, not numpy: this runs for every set-point (1 kHz), and numpy's per-call
    # overhead on 3- and 4-vectors made it the controller's costliest check.
    pp = np.asarray(p, float)
    qq = np.asarray(q_wxyz, float)
    if pp.shape != (3,) or qq.shape != (4,):
        raise Rejected("malformed", f"desired pose: expected a position (3,) and a quaternion (4,), "
                                    f"got shapes {pp.shape} and {qq.shape}")
    x, y, z = pp.tolist()
    qw, qx, qy, qz = qq.tolist()
    norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(norm)):
        raise Rejected("nonfinite", f"desired pose contains NaN or inf: p {pp.tolist()}, q {qq.tolist()}")
    if abs(norm - 1.0) > params.quaternion_tol:
        raise Rejected("quaternion", f"desired orientation has norm {norm:.6g}, expected 1 within {params.quaternion_tol}")
    qw, qx, qy, qz = qw / norm, qx / norm, qy / norm, qz / norm
    check_frame(frame_id, (world_frame,), "desired pose")
    check_stamp(stamp, now, params.max_stamp_age)
    (x0, y0, z0), (x1, y1, z1) = params.workspace_min.tolist(), params.workspace_max.tolist()
    if not (x0 <= x <= x1 and y0 <= y <= y1 and z0 <= z <= z1):
        raise Rejected("workspace", f"desired position {np.round(pp, 4).tolist()} m outside the workspace box "
                                    f"{params.workspace_min.tolist()} .. {params.workspace_max.tolist()}")
    if last is not None:
        (lx, ly, lz), (lw, la, lb, lc) = last[0].tolist(), last[1].tolist()
        dist = math.sqrt((x - lx) ** 2 + (y - ly) ** 2 + (z - lz) ** 2)
        if dist > params.max_jump:
            raise Rejected("jump", f"desired position jumps {dist * 1e3:.1f} mm from the last accepted one "
                                   f"(limit {params.max_jump * 1e3:.0f} mm)")
        dot = qw * lw + qx * la + qy * lb + qz * lc
        if dot < 0:
            qw, qx, qy, qz, dot = -qw, -qx, -qy, -qz, -dot
        angle = 2.0 * math.acos(min(dot, 1.0))
        if angle > params.max_jump_angle:
            raise Rejected("jump", f"desired orientation turns {math.degrees(angle):.1f} deg from the last accepted "
                                   f"one (limit {math.degrees(params.max_jump_angle):.0f} deg)")
    return np.array([x, y, z]), np.array([qw, qx, qy, qz])


def check_desired_force(wrench: ArrayLike, frame_id: str, stamp: float, now: float,
                        tool_frames: tuple[str, ...], max_force: float, params: SafetyParams) -> float:
    """Validate a desired wrench ((6,): force N, torque N m, tool frame) and return the desired
    normal force fn_d = force.z, N.

    Raises
    ------
    Rejected
        With reason nonfinite, frame, stale_stamp or force_range (fn_d outside [0, max_force)).
    """
    w = np.asarray(wrench, float)
    if w.shape != (6,) or not np.isfinite(w).all():
        raise Rejected("nonfinite", f"desired wrench contains NaN or inf: {w.tolist()}")
    check_frame(frame_id, tool_frames, "desired wrench")
    check_stamp(stamp, now, params.max_stamp_age)
    fn = float(w[2])
    if not 0.0 <= fn < max_force:
        raise Rejected("force_range", f"desired normal force {fn:g} N outside [0, {max_force:g}) N")
    return fn


def limit_step(q_set: Array, q_prev: Array | None, max_step: Array) -> Array:
    """The last gate before a joint command: finite, and no joint moves more than
    ``max_step`` (7,) rad from the previous command ``q_prev`` (None: no previous command).

    Raises
    ------
    ValueError
        If q_set is not 7 finite values.
    """
    q = np.asarray(q_set, float)
    if q.shape != (7,) or not np.isfinite(q).all():
        raise ValueError(f"joint command must be 7 finite values, got {q!r}")
    if q_prev is None:
        return q.copy()
    return q_prev + np.clip(q - q_prev, -max_step, max_step)


def check_measured_wrench(wrench: ArrayLike, frame_id: str, stamp: float, now: float,
                          sensor_frame: str, params: SafetyParams) -> Array:
    """Validate an F/T reading (6,) in ``sensor_frame``; returns it as an array.

    Raises
    ------
    Rejected
        With reason nonfinite, frame or stale_stamp.
    """
    w = np.asarray(wrench, float)
    if w.shape != (6,) or not np.isfinite(w).all():
        raise Rejected("nonfinite", f"F/T reading contains NaN or inf: {w.tolist()}")
    check_frame(frame_id, (sensor_frame,), "F/T reading")
    check_stamp(stamp, now, params.max_stamp_age)
    return w.copy()


class RejectionCounter:
    """Counts rejected inputs per (topic, reason)."""

    def __init__(self) -> None:
        self.counts: dict[tuple[str, str], int] = {}
        self.last: str = ""

    def add(self, topic: str, rejection: Rejected) -> int:
        """Count one rejection; returns the new count for (topic, reason)."""
        key = (topic, rejection.reason)
        self.counts[key] = self.counts.get(key, 0) + 1
        self.last = f"{topic}: {rejection}"
        return self.counts[key]

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def flat(self) -> dict[str, int]:
        """``{"topic.reason": count}``, sorted."""
        return {f"{t}.{r}": n for (t, r), n in sorted(self.counts.items())}

    def reasons(self) -> list[str]:
        """The distinct ``topic.reason`` keys seen so far, sorted."""
        return sorted(f"{t}.{r}" for t, r in self.counts)


# -- watchdogs --------------------------------------------------------------------------------
class StreamWatch:
    """Age of a message stream.

    ``armed`` once two messages arrived within ``arm_gap`` s of each other (a stream, not a
    one-off message), or right after the first one when ``arm_gap`` is None.
    """

    def __init__(self, arm_gap: float | None = None) -> None:
        self.arm_gap = arm_gap
        self.last: float | None = None
        self.armed = False
        self.count = 0

    def feed(self, t: float) -> None:
        """A message arrived at time ``t`` (s)."""
        if self.arm_gap is None or (self.last is not None and t - self.last <= self.arm_gap):
            self.armed = True
        self.last = t
        self.count += 1

    def age(self, t: float) -> float:
        """Seconds since the last message (inf if none)."""
        return math.inf if self.last is None else t - self.last

    def disarm(self) -> None:
        """Forget the stream (it must arm again before it is watched)."""
        self.armed = False
        self.last = None


class SpeedMonitor:
    """Speed of a desired position stream over a sliding window.

    Parameters
    ----------
    window : float
        Time span of the estimate, s; shorter spans give no estimate.
    """

    def __init__(self, window: float) -> None:
        self.window = window
        self._hist: deque[tuple[float, Array]] = deque()

    def speed_if(self, t: float, p: Array) -> float | None:
        """Speed (m/s) the stream would have with sample (t, p) added; None if too short."""
        hist = self._hist
        while len(hist) > 1 and t - hist[1][0] >= self.window:
            hist.popleft()
        if not hist:
            return None
        t0, p0 = hist[0]
        span = t - t0
        if span < self.window * 0.5 or span <= 0:
            return None
        dx, dy, dz = p[0] - p0[0], p[1] - p0[1], p[2] - p0[2]
        return math.sqrt(dx * dx + dy * dy + dz * dz) / span

    def add(self, t: float, p: Array) -> None:
        """Record an accepted sample."""
        if self._hist and t < self._hist[-1][0]:
            self._hist.clear()  # time went backwards (clock change): start over
        self._hist.append((t, np.asarray(p, float).copy()))

    def clear(self) -> None:
        self._hist.clear()


class Mode(str, Enum):
    """What the controller is doing (the ``state`` on ``~/status`` and ``diagnostics``)."""

    WAITING = "waiting"            # no joint_states yet
    DISABLED = "disabled"          # ~/enable false: not commanding
    RUNNING = "running"            # following the set-points
    HOLDING = "holding"            # the set-point stream ended (not pressing): holding the last pose
    FAULT = "fault"                # safe retract, then hold; latched until a reset
    SENSOR_LOST = "sensor_lost"    # joint_states / wrench stale: not commanding
    SENSOR_FAULT = "sensor_fault"  # lost longer than sensor_recovery: latched until a reset


@dataclass(frozen=True)
class Decision:
    """What one tick must do: ``command`` (publish a joint command this cycle) and ``trip``
    (a reason to start a safe retract before the step, '' for none)."""

    command: bool
    trip: str = ""


class Supervisor:
    """The watchdog state machine of the controller (one instance per controller).

    Feed it message arrivals (:meth:`on_joint_state`, :meth:`on_wrench`,
    :meth:`on_desired_pose`, :meth:`on_desired_wrench`, accepted messages only), call
    :meth:`tick` once per control cycle and :meth:`after_step` with the law's fault after the
    step; :meth:`reset` clears a latched fault.

    Parameters
    ----------
    params : SafetyParams
    enabled : bool
        Start enabled (commanding once joint states arrive).
    """

    def __init__(self, params: SafetyParams, enabled: bool = True) -> None:
        self.params = params
        self.enabled = enabled
        self.mode = Mode.WAITING
        self.fault = ""
        self.joints = StreamWatch()
        self.wrench = StreamWatch()
        self.pose = StreamWatch(params.setpoint_timeout)
        self.force = StreamWatch(params.setpoint_timeout)
        self.events: dict[str, int] = {"setpoint_lost_retracts": 0, "setpoint_stream_ends": 0,
                                       "sensor_gaps": 0, "sensor_faults": 0, "limit_trips": 0,
                                       "speed_trips": 0, "resets": 0}
        self.last_gap = 0.0
        self._lost_since: float | None = None
        self._mode_before_loss = Mode.RUNNING
        self._sensor_ticks = 0
        self._setpoint_ticks = 0
        self._pending_trip = ""
        self._needs_reset = True
        self._fault_before_loss = ""
        self._active_at_loss = False
        self._activity = ""

    # -- inputs -----------------------------------------------------------------------------
    def on_joint_state(self, t: float) -> None:
        self.joints.feed(t)

    def on_wrench(self, t: float) -> None:
        self.wrench.feed(t)

    def on_desired_pose(self, t: float) -> None:
        self.pose.feed(t)
        if self.mode == Mode.HOLDING and self.pose.armed:
            self.mode = Mode.RUNNING

    def on_desired_wrench(self, t: float) -> None:
        self.force.feed(t)

    def request_trip(self, reason: str, kind: str = "limit_trips") -> None:
        """Ask for a safe retract at the next tick (e.g. the set-point stream is too fast)."""
        if not self._pending_trip and self.mode not in (Mode.FAULT, Mode.SENSOR_FAULT):
            self._pending_trip = reason
            self.events[kind] = self.events.get(kind, 0) + 1

    # -- control ----------------------------------------------------------------------------
    @property
    def needs_reset(self) -> bool:
        """Whether the controller must restart from the measured joints before the next step."""
        return self._needs_reset

    def sensors_fresh(self, t: float) -> bool:
        """Whether both sensor streams are younger than ``sensor_timeout``."""
        timeout = self.params.sensor_timeout
        return self.joints.age(t) <= timeout and self.wrench.age(t) <= timeout

    def setpoints_stale(self, t: float) -> float:
        """Age (s) of the stalest watched set-point stream beyond the timeout, 0 if none is."""
        worst = 0.0
        for watch in (self.pose, self.force):
            if watch.armed and watch.age(t) > self.params.setpoint_timeout:
                worst = max(worst, watch.age(t))
        return worst

    def tick(self, t: float, pressing: bool, force_asked: bool = True) -> Decision:
        """Decide this control cycle.

        Parameters
        ----------
        t : float
            Now, s (same clock as the inputs' arrival times).
        pressing : bool
            Whether the controller presses or wants to (a force is wanted, contact is felt).
        force_asked : bool
            Whether the latest desired wrench asks for a force. A set-point stream that goes
            silent after asking for none ended unloaded (a stepper's pass ends with 0 N set-points,
            and the tool may still rest on the part): hold, do not retract. Only a stream lost
            while it asks for force retracts.
        """
        p = self.params
        if not self.enabled:
            self.mode = Mode.DISABLED
            return Decision(False)
        if self.joints.last is None or self.wrench.last is None:
            self.mode = Mode.WAITING
            return Decision(False)
        if self.mode in (Mode.WAITING, Mode.DISABLED):
            self.mode = Mode.RUNNING
            self._needs_reset = True
        # Sensors.
        stale = not self.sensors_fresh(t)
        self._sensor_ticks = self._sensor_ticks + 1 if stale else 0
        if self.mode == Mode.SENSOR_FAULT:
            return Decision(False)
        if self.mode == Mode.SENSOR_LOST:
            assert self._lost_since is not None
            gap = t - self._lost_since
            # Only a loss while something was going on (pressing, a set-point stream, a retract)
            # latches; an idle controller restarts from the measured joints when they return.
            critical = self._active_at_loss or self._mode_before_loss == Mode.FAULT
            if not stale:
                self.last_gap = gap
                self.events["sensor_gaps"] += 1
                self._lost_since = None
                if gap <= p.sensor_recovery:
                    self.mode, self.fault = self._mode_before_loss, self._fault_before_loss
                else:  # idle (a critical loss latched below before the sensors came back)
                    self.mode, self.fault = Mode.RUNNING, ""
                    self._needs_reset = True
                    self.pose.disarm()
                    self.force.disarm()
            elif gap > p.sensor_recovery and critical:
                self.mode = Mode.SENSOR_FAULT
                self.events["sensor_faults"] += 1
                self.fault = (f"{self._stale_names(t)} stale for more than {p.sensor_recovery:.2f} s "
                              f"while {self._activity}: not commanding until ~/reset_fault or ~/enable")
                return Decision(False)
            else:
                return Decision(False)
        elif self._sensor_ticks >= p.confirm_ticks:
            self._mode_before_loss, self._fault_before_loss = self.mode, self.fault
            self._lost_since = t - max(self.joints.age(t), self.wrench.age(t))
            streaming = self.pose.armed or self.force.armed
            self._active_at_loss = pressing or streaming
            self._activity = ("pressing" if pressing else "following set-points" if streaming
                              else "retracting" if self.mode == Mode.FAULT else "idle")
            self.mode = Mode.SENSOR_LOST
            self.fault = f"{self._stale_names(t)} stale ({self._stale_age(t) * 1e3:.0f} ms): not commanding"
            return Decision(False)
        elif stale:
            # Not confirmed yet: hold this cycle's command back (nothing fresh to act on).
            return Decision(False)
        # Set-points.
        trip = ""
        if self._pending_trip:
            trip, self._pending_trip = self._pending_trip, ""
            self.mode, self.fault = Mode.FAULT, trip
        elif self.mode in (Mode.RUNNING,):
            age = self.setpoints_stale(t)
            self._setpoint_ticks = self._setpoint_ticks + 1 if age > 0 else 0
            if self._setpoint_ticks >= p.confirm_ticks:
                self._setpoint_ticks = 0
                which = "grind/desired_pose" if self.pose.armed and self.pose.age(t) > p.setpoint_timeout \
                    else "grind/desired_wrench"
                if pressing and force_asked:
                    trip = (f"set-point stream lost: no {which} for {age * 1e3:.0f} ms while pressing "
                            f"(limit {p.setpoint_timeout * 1e3:.0f} ms): retracting")
                    self.mode, self.fault = Mode.FAULT, trip
                    self.events["setpoint_lost_retracts"] += 1
                else:
                    self.mode = Mode.HOLDING
                    self.events["setpoint_stream_ends"] += 1
                self.pose.disarm()
                self.force.disarm()
        return Decision(True, trip)

    def after_step(self, law_fault: str) -> None:
        """Report the law's fault after a step (a limit it tripped on its own)."""
        if law_fault and self.mode != Mode.FAULT:
            self.mode, self.fault = Mode.FAULT, law_fault
            self.events["limit_trips"] += 1
        self._needs_reset = False

    def reset(self, t: float) -> str:
        """Clear a latched fault and restart from the measured joints; '' or why not.

        Refused while the sensors are lost (older than ``sensor_recovery``: nothing to restart
        from).
        """
        if self._stale_age(t) > self.params.sensor_recovery:
            return (f"cannot reset: {self._stale_names(t) or 'joint_states/ft_sensor/wrench'} stale "
                    f"({min(self._stale_age(t), 1e9):.2f} s)")
        self.mode, self.fault = Mode.RUNNING, ""
        self._needs_reset = True
        self._pending_trip = ""
        self._lost_since = None
        self._sensor_ticks = self._setpoint_ticks = 0
        self.pose.disarm()
        self.force.disarm()
        self.events["resets"] += 1
        return ""

    def set_enabled(self, enabled: bool, t: float) -> str:
        """``~/enable``: true restarts from the measured joints (clears faults), false stops."""
        if enabled:
            self.enabled = True
            if self.joints.last is None:
                self.mode = Mode.WAITING
                self._needs_reset = True
                return ""
            return self.reset(t)
        self.enabled = False
        self.mode = Mode.DISABLED
        self.pose.disarm()
        self.force.disarm()
        return ""

    # -- helpers ----------------------------------------------------------------------------
    def _stale_names(self, t: float) -> str:
        timeout = self.params.sensor_timeout
        names = [n for n, w in (("joint_states", self.joints), ("ft_sensor/wrench", self.wrench))
                 if w.age(t) > timeout]
        return " and ".join(names)

    def _stale_age(self, t: float) -> float:
        return max(self.joints.age(t), self.wrench.age(t))
