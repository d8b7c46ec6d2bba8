"""Fault injection into a running sim_bridge + impedance_controller pair (for ``geo-dmp bench
faults`` and the multi-process fault tests).

:class:`NodeProcess` starts a node executable as a child process on a given ROS_DOMAIN_ID
(discovery on this machine only) and signals it by its own PID only (SIGKILL, SIGSTOP/SIGCONT,
SIGTERM). :class:`CellProbe` is a ROS node in its own context that streams set-points from a
thread (125 Hz, absolute deadlines), records what the cell publishes (joint commands, the F/T
reading, the ground-truth tool pose, the controller's status), injects bad messages, and calls
services and SetParameters. :func:`run_fault_bench` plays each fault of the bench and returns
one :class:`FaultResult` per fault.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool, Trigger

from ..core import quaternion as quat
from ..robot import model as desc
from . import conversions as conv
from .qos import SENSOR, latched
from .spinning import spin_for, spin_until

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
CONTROLLER = "impedance_controller"

#: A set-point: (position (3,) m, quaternion wxyz (4,), desired normal force N), or None = send nothing.
Setpoint = tuple[np.ndarray, np.ndarray, float]


# -- processes --------------------------------------------------------------------------------
class NodeProcess:
    """One node executable as a child process (its own process group), output to a log file.

    Parameters
    ----------
    exe : str
        Console script name (next to this Python interpreter).
    ros_args : sequence of str
        Arguments after ``--ros-args``.
    domain_id : int
        ROS_DOMAIN_ID for the child; discovery is kept on localhost.
    """

    def __init__(self, exe: str, ros_args: Sequence[str], domain_id: int) -> None:
        self.exe = exe
        self.ros_args = list(ros_args)
        self.domain_id = domain_id
        self.proc: subprocess.Popen | None = None
        self._log = tempfile.NamedTemporaryFile("w+", prefix=f"{exe}_", suffix=".log", delete=False)
        self.log_path = Path(self._log.name)

    def start(self) -> "NodeProcess":
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        self._log.write(f"--- start {time.strftime('%H:%M:%S')}\n")
        self._log.flush()
        self.proc = subprocess.Popen([str(BIN / self.exe), "--ros-args", *self.ros_args], env=env,
                                     stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True)
        return self

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def signal(self, sig: int) -> None:
        """Send ``sig`` to this process only (by its PID)."""
        if self.alive():
            os.kill(self.pid, sig)

    def kill(self) -> None:
        """SIGKILL, then reap."""
        if self.proc is None:
            return
        if self.alive():
            os.kill(self.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)

    def stop(self, timeout: float = 10.0) -> None:
        """SIGCONT (in case it is stopped) and SIGTERM; SIGKILL after ``timeout``."""
        if self.proc is None:
            return
        if self.alive():
            os.kill(self.pid, signal.SIGCONT)
            os.kill(self.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.kill(self.pid, signal.SIGKILL)
                self.proc.wait(timeout=10)

    def log_tail(self, chars: int = 3000) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")[-chars:]

    def close(self) -> None:
        self.stop()
        self._log.close()
        self.log_path.unlink(missing_ok=True)


def bridge_process(domain_id: int, part: str = "gentle", where: tuple[float, float] = (0.6, 0.05),
                   clearance: float = 0.01, extra: Sequence[str] = ()) -> NodeProcess:
    """A sim_bridge with the tool ``clearance`` m above ``where`` on ``part``."""
    return NodeProcess("sim_bridge", ["--params-file", str(ROOT / "config/sim_bridge.yaml"), "-p", f"part:={part}",
                                      "-p", f"start_where:=[{where[0]}, {where[1]}]",
                                      "-p", f"start_clearance:={clearance}", *extra], domain_id)


def controller_process(domain_id: int, extra: Sequence[str] = ()) -> NodeProcess:
    """An impedance_controller with the package configuration plus ``extra`` ros args."""
    return NodeProcess(CONTROLLER, ["--params-file", str(ROOT / "config/impedance_controller.yaml"), *extra],
                       domain_id)


# -- the probe --------------------------------------------------------------------------------
def _param_value(value: Any) -> ParameterValue:
    v = ParameterValue()
    if isinstance(value, bool):
        v.type, v.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, int):
        v.type, v.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, float):
        v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, value
    elif isinstance(value, str):
        v.type, v.string_value = ParameterType.PARAMETER_STRING, value
    elif isinstance(value, (list, tuple)):
        v.type, v.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, [float(x) for x in value]
    else:
        raise TypeError(f"unsupported parameter value {value!r}")
    return v


class CellProbe:
    """A probe node on ``domain_id``: set-point streaming, recording, injection, service calls.

    Recorded (receipt time ``time.monotonic()`` first):
    ``cmds`` (t, stamp s, q (7,)), ``fn`` (t, normal force N), ``truth`` (t, p (3,), rot (3, 3))
    from ``sim/tool_pose``, ``status`` (t, dict) from the controller's ``~/status``;
    ``sensor_stamp``: the header stamp (s) of the newest ``ft_sensor/wrench``. Stamps, unlike
    receipt times, do not move when this process falls behind its queues on a loaded machine.
    """

    def __init__(self, domain_id: int, name: str = "fault_probe") -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.cmds: list[tuple[float, float, np.ndarray]] = []
        self.fn: list[tuple[float, float]] = []
        self.sensor_stamp = 0.0
        self.truth: list[tuple[float, np.ndarray, np.ndarray]] = []
        self.status: list[tuple[float, dict]] = []
        self.rtf: list[float] = []
        self._clients: dict[str, Any] = {}
        qos = SENSOR
        n = self.node
        n.create_subscription(JointState, "joint_commands", self._on_cmd, qos)
        # The driver's 1 kHz F/T stream doubles as its liveness (joint_states come with it).
        n.create_subscription(WrenchStamped, "ft_sensor/wrench", self._on_wrench, qos)
        n.create_subscription(PoseStamped, "sim/tool_pose", self._on_truth, qos)
        n.create_subscription(Float64, "sim/real_time_factor", lambda m: self.rtf.append(m.data), 10)
        # Deep, so that no transition is lost: a controller starved past sensor_recovery publishes
        # sensor_lost and sensor_fault one cycle (8 ms) apart, and a depth-1 reader kept only the
        # second (test_driver_hang saw ['sensor_fault'] once in a full suite run).
        n.create_subscription(String, f"{CONTROLLER}/status", self._on_status, latched(100))
        self.pub_pose = n.create_publisher(PoseStamped, "grind/desired_pose", qos)
        self.pub_wrench = n.create_publisher(WrenchStamped, "grind/desired_wrench", qos)
        self._setpoint: Callable[[float], Setpoint | None] | None = None
        self._stream_t0 = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.sent = 0

    # -- recording --------------------------------------------------------------------------
    def _on_cmd(self, m: JointState) -> None:
        self.cmds.append((time.monotonic(), conv.stamp_to_sec(m.header.stamp), np.asarray(m.position, float)))

    def _on_wrench(self, m: WrenchStamped) -> None:
        self.fn.append((time.monotonic(), conv.measured_normal_force(m.wrench)))
        self.sensor_stamp = max(self.sensor_stamp, conv.stamp_to_sec(m.header.stamp))

    def _on_truth(self, m: PoseStamped) -> None:
        p, q = conv.pose_from_msg(m.pose)
        self.truth.append((time.monotonic(), p, quat.to_matrix(quat.as_quaternions(q))))

    def _on_status(self, m: String) -> None:
        self.status.append((time.monotonic(), json.loads(m.data)))

    def spin_for(self, seconds: float) -> None:
        spin_for(self.executor, seconds)

    def wait_until(self, pred: Callable[[], bool], timeout: float) -> bool:
        return spin_until(self.executor, pred, timeout)

    def state(self) -> dict:
        """The controller's latest status ({} before the first)."""
        return self.status[-1][1] if self.status else {}

    def fn_recent(self, seconds: float = 0.2) -> float:
        """Mean measured normal force over the last ``seconds``, N (nan if none)."""
        t_end = time.monotonic() - seconds
        vals = [f for t, f in self.fn[-2000:] if t >= t_end]
        return float(np.mean(vals)) if vals else float("nan")

    def tool(self) -> tuple[np.ndarray, np.ndarray]:
        """Latest ground-truth TCP pose (p (3,), rot (3, 3))."""
        _, p, r = self.truth[-1]
        return p, r

    # -- set-points -------------------------------------------------------------------------
    def publish(self, p: Sequence[float], q: Sequence[float], fn: float, frame: str = "world",
                tool_frame: str = "tool", stamp_ns: int | None = None) -> None:
        """One desired pose and desired wrench (any values: this is also the injector)."""
        ns = time.time_ns() if stamp_ns is None else stamp_ns
        stamp = conv.stamp_from_ns(ns)
        msg = PoseStamped()
        msg.header.frame_id, msg.header.stamp = frame, stamp
        pp, qq = msg.pose.position, msg.pose.orientation
        pp.x, pp.y, pp.z = (float(v) for v in p)
        qq.w, qq.x, qq.y, qq.z = (float(v) for v in q)
        self.pub_pose.publish(msg)
        w = WrenchStamped()
        w.header.frame_id, w.header.stamp = tool_frame, stamp
        w.wrench.force.z = float(fn)
        self.pub_wrench.publish(w)
        self.sent += 1

    def stream(self, setpoint: Callable[[float], Setpoint | None] | None, rate: float = 125.0) -> None:
        """Stream ``setpoint(t)`` (t = s since this call) from a thread at ``rate``; None stops."""
        with self.lock:
            self._setpoint = setpoint
            self._stream_t0 = time.monotonic()
        if setpoint is not None and self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._stream_loop, args=(rate,), daemon=True)
            self._thread.start()

    def _stream_loop(self, rate: float) -> None:
        period = 1.0 / rate
        nxt = time.monotonic()
        while not self._stop.is_set():
            with self.lock:
                fn, t0 = self._setpoint, self._stream_t0
            if fn is not None:
                sp = fn(time.monotonic() - t0)
                if sp is not None:
                    self.publish(sp[0], sp[1], sp[2])
            nxt += period
            delay = nxt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                nxt = time.monotonic()

    # -- services ---------------------------------------------------------------------------
    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 10.0) -> Any:
        """Call a service; the response, or raise TimeoutError."""
        cli = self.client(srv_type, name, timeout)
        fut = cli.call_async(request)
        self.executor.spin_until_future_complete(fut, timeout_sec=timeout)
        if not fut.done() or fut.result() is None:
            raise TimeoutError(f"service {name} did not answer within {timeout:.0f} s")
        return fut.result()

    def client(self, srv_type: Any, name: str, timeout: float = 10.0) -> Any:
        """A (cached) client of service ``name``, once the service is available."""
        cli = self._clients.get(name)
        if cli is None:
            cli = self._clients[name] = self.node.create_client(srv_type, name)
        if not cli.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"service {name} not available after {timeout:.0f} s")
        return cli

    def driver_alive_since(self, t: float) -> bool:
        """Whether the driver published (ft_sensor/wrench) after time ``t``."""
        return bool(self.fn) and self.fn[-1][0] > t

    def reset_fault(self) -> Trigger.Response:
        return self.call(Trigger, f"{CONTROLLER}/reset_fault", Trigger.Request())

    def enable(self, on: bool) -> SetBool.Response:
        return self.call(SetBool, f"{CONTROLLER}/enable", SetBool.Request(data=on))

    def set_parameters(self, values: dict[str, Any], node: str = CONTROLLER) -> list[tuple[bool, str]]:
        """SetParameters on ``node``: (successful, reason) per parameter."""
        req = SetParameters.Request()
        req.parameters = [ParameterMsg(name=k, value=_param_value(v)) for k, v in values.items()]
        res = self.call(SetParameters, f"{node}/set_parameters", req)
        return [(r.successful, r.reason) for r in res.results]

    def get_parameters(self, names: Sequence[str], node: str = CONTROLLER) -> dict[str, Any]:
        """GetParameters on ``node``: {name: value} (None for an unset one)."""
        res = self.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=list(names)))
        out: dict[str, Any] = {}
        for name, v in zip(names, res.values):
            out[name] = {ParameterType.PARAMETER_BOOL: v.bool_value, ParameterType.PARAMETER_INTEGER: v.integer_value,
                         ParameterType.PARAMETER_DOUBLE: v.double_value, ParameterType.PARAMETER_STRING: v.string_value,
                         ParameterType.PARAMETER_DOUBLE_ARRAY: list(v.double_array_value)}.get(v.type)
        return out

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


# -- scenarios --------------------------------------------------------------------------------
@dataclass
class FaultResult:
    """One row of the fault bench."""

    fault: str
    survived: bool
    lost: str
    detect_ms: float | None = None
    safe_ms: float | None = None
    details: dict[str, Any] = field(default_factory=dict)


def command_stream_ok(cmds: list[tuple[float, float, np.ndarray]], max_step: np.ndarray) -> tuple[bool, str]:
    """Whether joint commands are finite, inside the joint limits, and no joint moves more than
    ``max_step`` (7,) rad per control period between consecutive commands (by their stamps)."""
    if not cmds:
        return True, "no commands"
    q = np.array([c[2] for c in cmds])
    if not np.isfinite(q).all():
        return False, "a non-finite joint command"
    if not ((q >= desc.Q_MIN).all() and (q <= desc.Q_MAX).all()):
        return False, "a joint command outside the joint limits"
    stamps = np.array([c[1] for c in cmds])
    periods = np.maximum(np.round(np.diff(stamps) / 0.008), 1.0)
    steps = np.abs(np.diff(q, axis=0)) / periods[:, None]
    worst = float((steps / max_step).max()) if len(steps) else 0.0
    if worst > 1.0:
        return False, f"a joint command step {worst:.2f} x the bound"
    return True, f"{len(cmds)} commands finite, in limits, largest step {worst:.2f} x the bound"


class Grinder:
    """The pressing scenario every fault starts from: come down from the start pose onto the
    part at 10 mm/s and press ``fn`` N at one point of the ``gentle`` part."""

    def __init__(self, probe: CellProbe, where: tuple[float, float] = (0.6, 0.05), fn: float = 15.0) -> None:
        from ..core.parts import FREEFORM_PARTS

        part = FREEFORM_PARTS["gentle"]
        self.probe = probe
        self.p_surface = part.point(*where)
        self.q = part.design_orientation(*where)
        self.normal = -quat.to_matrix(self.q)[:, 2]  # out of the part
        self.fn = fn

    def press(self, timeout: float = 30.0, descend_speed: float = 0.01, travel_speed: float = 0.02) -> bool:
        """Stream a move in the air from the current tool pose to above the point (at least
        10 mm up), a descent to the surface at ``descend_speed`` and the press; True once the
        force is within 1 N of ``fn`` for 0.3 s."""
        pr = self.probe
        if not pr.wait_until(lambda: bool(pr.truth), timeout):
            return False
        p0, _ = pr.tool()
        height = max(float((p0 - self.p_surface) @ self.normal), 0.01)
        hover = self.p_surface + height * self.normal
        t_travel = float(np.linalg.norm(hover - p0)) / travel_speed
        t_descend = height / descend_speed

        def sp(t: float) -> Setpoint:
            if t < t_travel:
                return p0 + (t / t_travel) * (hover - p0), self.q, 0.0
            a = min((t - t_travel) / t_descend, 1.0)
            return hover + a * (self.p_surface - hover), self.q, self.fn

        pr.stream(sp)
        good_since: list[float] = []

        def pressed() -> bool:
            ok = abs(pr.fn_recent(0.1) - self.fn) < 1.0
            if not ok:
                good_since.clear()
                return False
            if not good_since:
                good_since.append(time.monotonic())
            return time.monotonic() - good_since[0] > 0.3

        return pr.wait_until(pressed, timeout)

    def hold_stream(self, fn: float | None = None) -> None:
        """Keep streaming the pressing set-point (or ``fn``)."""
        force = self.fn if fn is None else fn
        self.probe.stream(lambda t: (self.p_surface, self.q, force))


def time_to_safe(probe: CellProbe, t0: float, z_tool: np.ndarray, p0: np.ndarray,
                 timeout: float = 2.0) -> float | None:
    """Spin ``timeout`` s, then the seconds from ``t0`` until the measured force is below 1 N
    (and stays there for 20 ms) and the tool has moved away (>= 0.3 mm along -z_tool from
    ``p0``); None if that did not happen."""
    probe.spin_for(timeout)
    fn = np.array([(t, f) for t, f in probe.fn if t >= t0])
    t_force = None
    if len(fn):
        low = fn[:, 1] < 1.0
        for i in np.flatnonzero(low):
            window = (fn[:, 0] >= fn[i, 0]) & (fn[:, 0] <= fn[i, 0] + 0.02)
            if low[window].all():
                t_force = float(fn[i, 0])
                break
    t_away = next((t for t, p, _ in probe.truth if t >= t0 and float((p0 - p) @ z_tool) >= 3e-4), None)
    if t_force is None or t_away is None:
        return None
    return max(t_force, t_away) - t0


def inject_while_holding(probe: CellProbe, good: Setpoint, bad: Sequence[tuple], seconds: float) -> int:
    """For ``seconds``, publish the ``good`` set-point every 8 ms and one of the ``bad``
    messages (publish() argument tuples) in between; returns how many bad ones were sent."""
    probe.stream(None)
    end = time.monotonic() + seconds
    k = 0
    nxt = time.monotonic()
    while time.monotonic() < end:
        probe.publish(*good)
        probe.publish(*bad[k % len(bad)])
        k += 1
        nxt += 0.008
        probe.spin_for(max(nxt - time.monotonic(), 0.0))
    return k


#: Watchdog parameters while the bench sets a scene up, and (the controller's defaults) while
#: it injects a fault.
SETUP_WATCHDOGS = {"setpoint_timeout": 0.3, "sensor_recovery": 2.0}
DEFAULT_WATCHDOGS = {"setpoint_timeout": 0.05, "sensor_recovery": 0.5}


def run_fault_bench(domain_id: int, log: Callable[[str], None] = print) -> tuple[list[FaultResult], dict]:
    """Start a bridge and a controller on ``domain_id``, inject each fault, return the rows
    and run information. Every node started here is stopped before returning."""
    from ..robot.kinematics import RobotModel

    bridge = bridge_process(domain_id).start()
    ctl = controller_process(domain_id).start()
    probe = CellProbe(domain_id, "fault_bench_probe")
    grinder = Grinder(probe)
    max_step = 1.5 * RobotModel("disc").qd_max * 0.008 + 1e-6
    rows: list[FaultResult] = []
    info: dict[str, Any] = {"domain_id": domain_id, "setup_retries": []}

    def ready(timeout: float = 60.0) -> bool:
        return probe.wait_until(lambda: bool(probe.truth) and bool(probe.cmds)
                                and probe.state().get("state") == "running", timeout)

    def watchdogs(values: dict[str, float]) -> None:
        res = probe.set_parameters(values)
        if not all(ok for ok, _ in res):
            raise RuntimeError(f"could not set the watchdog parameters {values}: {res}")

    def pressing(label: str, attempts: int = 3) -> bool:
        # A fresh pressing state. The probe and the bridge are Python processes on a possibly
        # loaded machine: the set-up runs with relaxed watchdogs (SETUP_WATCHDOGS) so that their
        # own stalls do not trip them; every injection runs with the defaults (DEFAULT_WATCHDOGS).
        watchdogs(SETUP_WATCHDOGS)
        for k in range(attempts):
            if probe.state().get("state") != "running" or k > 0:
                probe.stream(None)
                probe.spin_for(0.05)
                res = probe.reset_fault()
                if not res.success:  # e.g. a restarted driver not yet discovered: give it time
                    log(f"  {label}: reset_fault refused: {res.message}")
                    probe.spin_for(1.0)
                    continue
            if grinder.press() and probe.state().get("state") == "running":
                return True
            info["setup_retries"].append({"row": label, "state": probe.state()})
            log(f"  {label}: pressing set-up failed (fn {probe.fn_recent():.1f} N, {probe.state().get('fault')}); retry")
        return False

    def retract_row(name: str, inject: Callable[[], float], lost: str) -> None:
        if not pressing(name):
            rows.append(FaultResult(name, False, "could not set up the pressing state"))
            return
        p0, r0 = probe.tool()
        watchdogs(DEFAULT_WATCHDOGS)
        n_status = len(probe.status)
        t0 = inject()
        safe = time_to_safe(probe, t0, r0[:, 2], p0)
        st = next(((t, s) for t, s in probe.status[n_status:] if s["state"] == "fault"), None)
        detect = (st[0] - t0) if st else None
        lifted = float((p0 - probe.tool()[0]) @ r0[:, 2])
        survived = bridge.alive() and ctl.alive() and st is not None and safe is not None
        rows.append(FaultResult(name, survived, lost, None if detect is None else detect * 1e3,
                                None if safe is None else safe * 1e3,
                                {"fault": st[1]["fault"] if st else "", "lifted_mm": lifted * 1e3,
                                 "fn_after": probe.fn_recent()}))
        log(f"  {name}: detected {_ms(detect)} ms, safe {_ms(safe)} ms, lifted {lifted * 1e3:.1f} mm")

    try:
        if not ready():
            raise RuntimeError("the cell did not come up:\n" + bridge.log_tail() + ctl.log_tail())

        # 1. The set-point stream stops while pressing (stepper killed or stalled).
        def stop_stream() -> float:
            probe.stream(None)
            return time.monotonic()
        retract_row("set-point stream stops (pressing 15 N)", stop_stream,
                    "the grind: retracted 10 mm, fault latched until ~/reset_fault")

        # 2-3. Bad desired poses, then absurd desired forces, while pressing: none may reach a
        # joint command, and the cell presses on with the good stream.
        def injection_row(name: str, label: str, good: Setpoint, bad: list, with_rejected: bool) -> None:
            n_cmd = len(probe.cmds)
            k = inject_while_holding(probe, good, bad, 1.0)
            probe.stream(lambda t: good)
            probe.spin_for(0.3)
            ok, why = command_stream_ok(probe.cmds[n_cmd:], max_step)
            f_after = probe.fn_recent()
            survived = ok and probe.state().get("state") == "running" and abs(f_after - good[2]) < 2.0
            extra = {"rejected": probe.state().get("rejected")} if with_rejected else {}
            rows.append(FaultResult(name, survived, f"nothing: {k} rejected and counted", None, None,
                                    {"commands": why, "fn_after": f_after, **extra, "state": probe.state()}))
            log(f"  {label}: survived {survived}; {why}; fn {f_after:.1f} N")

        name = "bad desired poses (NaN, inf, |q| 1.1, frame, stale, 0.2 m jump, outside box)"
        if pressing(name):
            p, q, f = grinder.p_surface, grinder.q, grinder.fn
            bad = [(np.array([np.nan, 0.0, 0.0]), q, f), (p, np.array([np.inf, 0.0, 0.0, 0.0]), f),
                   (p, 1.1 * q, f), (p, q, f, "base_link"), (p, q, f, "world", "tool", time.time_ns() - 5_000_000_000),
                   (p + np.array([0.2, 0.0, 0.0]), q, f), (np.array([0.6, 0.05, -0.3]), q, f)]
            watchdogs(DEFAULT_WATCHDOGS)
            injection_row(name, "bad poses", (p, q, f), bad, with_rejected=True)
            name = "absurd desired forces (500, -10, NaN, inf, 60 N)"
            forces = [(p, q, v) for v in (500.0, -10.0, float("nan"), float("inf"), 60.0)]
            injection_row(name, "absurd forces", (p, q, f), forces, with_rejected=False)
        else:
            rows.append(FaultResult(name, False, "could not set up the pressing state"))

        # 4. Over-force: max_force lowered below the pressing force.
        probe.client(SetParameters, f"{CONTROLLER}/set_parameters")

        def lower_max_force() -> float:
            t0 = time.monotonic()
            res = probe.set_parameters({"max_force": 12.0})
            if not res[0][0]:
                log(f"  max_force refused: {res[0][1]}")
            return t0
        retract_row("over-force (max_force lowered to 12 N while pressing 15 N)", lower_max_force,
                    "the grind: retracted, fault latched until ~/reset_fault")
        probe.set_parameters({"max_force": 60.0})

        # 5. Excessive speed command: the desired pose runs away at 1 m/s along the surface.
        def run_away() -> float:
            p, q = grinder.p_surface.copy(), grinder.q
            direction = quat.to_matrix(q)[:, 0]
            probe.stream(lambda t: (p + min(t, 0.04) * 1.0 * direction, q, grinder.fn))
            return time.monotonic()
        retract_row("excessive speed command (1 m/s set-point stream)", run_away,
                    "the grind: retracted, fault latched until ~/reset_fault")

        # 6. joint_states and the wrench stop: the driver hangs (SIGSTOP for 1 s).
        name = "joint_states + wrench stop (driver hung 1 s)"
        if pressing(name):
            n_cmd, n_status = len(probe.cmds), len(probe.status)
            t0 = time.monotonic()
            watchdogs(DEFAULT_WATCHDOGS)
            bridge.signal(signal.SIGSTOP)
            probe.spin_for(1.0)
            last_seen = max((t for t, _ in probe.fn if t <= t0 + 1.0), default=t0)
            after = [c for c in probe.cmds[n_cmd:] if c[0] > last_seen]
            t_silent = max((c[0] for c in after), default=last_seen) - t0
            bridge.signal(signal.SIGCONT)
            probe.spin_for(1.0)
            states = [s["state"] for _, s in probe.status[n_status:]]
            survived = bridge.alive() and ctl.alive() and "sensor_lost" in states and "sensor_fault" in states
            st = next(((t, s) for t, s in probe.status[n_status:] if s["state"] == "sensor_lost"), None)
            back = pressing(name + " (after)")
            rows.append(FaultResult(name, survived and back,
                                    "the grind and 1 s of driver data; the arm held its last set-point; "
                                    "fault latched until ~/reset_fault",
                                    None if st is None else (st[0] - t0) * 1e3, t_silent * 1e3,
                                    {"commands_after_last_state": len(after), "states": states, "pressed_again": back}))
            log(f"  driver hung: states {states}, commands stopped after {t_silent * 1e3:.0f} ms, back {back}")
        else:
            rows.append(FaultResult(name, False, "could not set up the pressing state"))

        # 7. Controller SIGKILL while pressing, restart: the drive's command watchdog takes the
        # pressing force off (holds the measured joints) and the arm stays where it was.
        pressed = pressing("impedance_controller SIGKILL", attempts=5)
        watchdogs(DEFAULT_WATCHDOGS)
        p_pressed, _ = probe.tool()
        t_kill = time.monotonic()
        ctl.kill()
        unloaded = probe.wait_until(lambda: probe.fn_recent(0.05) < 1.0, 10.0)
        t_safe = time.monotonic() - t_kill if unloaded else None
        probe.spin_for(0.5)
        drift = float(np.linalg.norm(probe.tool()[0] - p_pressed))
        bridge_ok = bridge.alive() and probe.driver_alive_since(t_kill + 0.5)
        probe.stream(None)
        t_restart = time.monotonic()
        ctl.start()
        n_cmd = len(probe.cmds)
        up = probe.wait_until(lambda: len(probe.cmds) > n_cmd and probe.state().get("state") == "running", 60.0)
        t_up = time.monotonic() - t_restart
        p_now, _ = probe.tool()
        target = p_now + 0.02 * grinder.normal  # up off the part
        probe.stream(lambda t: (p_now + min(t / 1.0, 1.0) * (target - p_now), grinder.q, 0.0))
        probe.spin_for(2.5)
        moved = float(np.linalg.norm(probe.tool()[0] - p_now))
        probe.stream(None)
        rows.append(FaultResult("impedance_controller SIGKILL " + ("while pressing " if pressed else "") + "+ restart",
                                bridge_ok and unloaded and drift < 3e-3 and up and moved > 0.015,
                                f"the grind and the controller's state (faults, counters); the drive held the "
                                f"measured joints (force off, arm within {drift * 1e3:.2f} mm); commanding again "
                                f"{t_up:.1f} s after the restart",
                                None, None if t_safe is None else t_safe * 1e3,
                                {"drift_mm": drift * 1e3, "restart_s": t_up, "moved_mm": moved * 1e3,
                                 "pressing_at_kill": pressed}))
        log(f"  controller kill: force off after {_ms(t_safe)} ms (drift {drift * 1e3:.2f} mm), "
            f"back after {t_up:.1f} s, moved {moved * 1e3:.1f} mm")

        # 8. sim_bridge SIGKILL while pressing (if the set-up succeeds) + restart.
        pressed = pressing("sim_bridge SIGKILL", attempts=5)
        watchdogs(DEFAULT_WATCHDOGS)
        n_status = len(probe.status)
        t_kill = time.monotonic()
        bridge.kill()
        probe.spin_for(1.5)
        states = [s["state"] for _, s in probe.status[n_status:]]
        ctl_ok = ctl.alive() and "sensor_lost" in states and (not pressed or "sensor_fault" in states)
        st = next(((t, s) for t, s in probe.status[n_status:] if s["state"] == "sensor_lost"), None)
        t_restart = time.monotonic()
        bridge.start()
        came = probe.wait_until(lambda: probe.driver_alive_since(t_restart), 60.0)
        t_up = time.monotonic() - t_restart
        probe.spin_for(0.5)
        back = came and pressing("sim_bridge restart", attempts=5)
        rows.append(FaultResult("sim_bridge SIGKILL " + ("while pressing " if pressed else "") + "+ restart",
                                ctl_ok and came and back,
                                f"the simulation state (the arm restarts at its start pose); streams back "
                                f"{t_up:.1f} s after the restart, then ~/reset_fault",
                                None if st is None else (st[0] - t_kill) * 1e3, None,
                                {"states": states, "pressing_at_kill": pressed, "pressed_again": back}))
        log(f"  bridge kill: states {states}, back {back}")
    finally:
        probe.stream(None)
        info["real_time_factor"] = list(probe.rtf)
        info["controller_log"] = ctl.log_tail(6000)
        info["bridge_log"] = bridge.log_tail(2000)
        probe.close()
        ctl.close()
        bridge.close()
    return rows, info


def _ms(v: float | None) -> str:
    return "-" if v is None else f"{v * 1e3:.0f}"


def rows_as_dicts(rows: Sequence[FaultResult]) -> list[dict[str, Any]]:
    return [asdict(r) for r in rows]
