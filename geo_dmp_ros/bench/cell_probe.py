"""The probe node of the fault bench and the multi-process cell tests: :class:`CellProbe`.

A ROS node in its own context on a given ROS_DOMAIN_ID that streams set-points from a thread
(125 Hz, absolute deadlines), records what the cell publishes (joint commands, the F/T reading,
the ground-truth tool pose, the controller's status), injects bad messages, and calls services
and SetParameters.
"""
from __future__ import annotations

import json
import threading
import time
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
from ..nodes import conversions as conv
from ..nodes.qos import SENSOR, latched
from ..nodes.spinning import spin_for, spin_until

CONTROLLER = "impedance_controller"

#: A set-point: (position (3,) m, quaternion wxyz (4,), desired normal force N), or None = send
#: nothing; a fourth element, when there, is its header stamp (ns; default: the wall clock when sent).
Setpoint = tuple[np.ndarray, np.ndarray, float] | tuple[np.ndarray, np.ndarray, float, int]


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

    def fn_fresh(self, seconds: float = 0.2, timeout: float = 10.0) -> float:
        """:meth:`fn_recent` once a reading has come within the last ``seconds``, spinning up
        to ``timeout`` s for one (nan if none came): on a loaded machine this process may be
        behind the 1 kHz stream when it asks, which says nothing about the cell."""
        self.wait_until(lambda: np.isfinite(self.fn_recent(seconds)), timeout)
        return self.fn_recent(seconds)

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
                    self.publish(sp[0], sp[1], sp[2], stamp_ns=sp[3] if len(sp) > 3 else None)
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
