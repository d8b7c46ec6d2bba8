"""Shared pieces of the recorder and player tests: nodes as separate processes, an rclpy probe.

Each test passes its own ROS_DOMAIN_ID (from the ``ros_domain`` fixtures, conftest.py); discovery
is kept on this machine; every process a test starts is ended by PID. The processes are
:mod:`geo_dmp_ros.bench.processes`' (``ros_env``, ``start_node``, ``stop_process`` are exported
from here for the tests).
"""
from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from geo_dmp_ros.bench.processes import ros_env, start_node, stop_process
from geo_dmp_ros.bench.stream_monitor import make_light_executor
from geo_dmp_ros.nodes.realtime import promote_threads, restore_threads
from geo_dmp_ros.nodes.spinning import spin_until

BEST_EFFORT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
RELIABLE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


class Probe:
    """An rclpy node in the test process, in its own context and domain."""

    def __init__(self, domain: int, name: str = "probe") -> None:
        self.context = Context()
        # No signal handlers: the test process is pytest's, not a node's.
        rclpy.init(context=self.context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients: dict[str, Any] = {}

    def call(self, service: str, timeout: float = 15.0, resend: bool = False) -> Trigger.Response:
        """Call the Trigger ``service``. One client per service for the probe's life: a new
        client's response reader must be discovered by the server before it answers (else
        Fast DDS drops the response: "failed to send response (timeout)"), a race each new
        client runs again. ``resend``: an idempotent call not answered within ``timeout`` is
        sent once more (the first call of a fresh pair can lose that race)."""
        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.node.create_client(Trigger, service)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"service {service} did not appear in {timeout} s")
        for _attempt in range(2 if resend else 1):
            future = client.call_async(Trigger.Request())
            self.executor.spin_until_future_complete(future, timeout_sec=timeout)
            if future.done():
                return future.result()
            client.remove_pending_request(future)
        raise TimeoutError(f"service {service} did not answer in {timeout} s")

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        return spin_until(self.executor, cond, timeout, step=0.02)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


PROBE_PRIORITY = 20  # SCHED_FIFO for this process while a light probe lives, below the stepper's 50


class LightProbe(Probe):
    """A probe that keeps up with 1 kHz streams on a loaded machine: the C++ EventsExecutor (a
    1 kHz subscription costs rclpy's SingleThreadedExecutor ~40 % of a core) and, where
    permitted, SCHED_FIFO :data:`PROBE_PRIORITY` for this process until :meth:`close`."""

    def __init__(self, domain: int, name: str = "probe") -> None:
        super().__init__(domain, name)
        self.executor.remove_node(self.node)
        self.executor.shutdown(timeout_sec=1.0)
        self.executor = make_light_executor(self.context)
        self.executor.add_node(self.node)
        self._promotion = promote_threads(PROBE_PRIORITY)

    def close(self) -> None:
        restore_threads(self._promotion)
        super().close()


class StreamPublisher:
    """Publishes joint_states, ft_sensor/wrench and tool_pose at ~1 kHz each from one thread.

    Deadlines are absolute (a late tick publishes at once, none is skipped), so ``count``
    messages per topic are sent in about ``count`` ms. ``published`` counts per topic.
    """

    TOPICS = ("joint_states", "ft_sensor/wrench", "tool_pose")

    def __init__(self, probe: Probe, qos: QoSProfile = BEST_EFFORT) -> None:
        from geometry_msgs.msg import PoseStamped, WrenchStamped
        from sensor_msgs.msg import JointState

        self.node = probe.node
        self.pubs = {
            "joint_states": self.node.create_publisher(JointState, "joint_states", qos),
            "ft_sensor/wrench": self.node.create_publisher(WrenchStamped, "ft_sensor/wrench", qos),
            "tool_pose": self.node.create_publisher(PoseStamped, "tool_pose", qos),
        }
        self.msgs = {"joint_states": JointState(), "ft_sensor/wrench": WrenchStamped(), "tool_pose": PoseStamped()}
        self.msgs["joint_states"].name = [f"j{k}" for k in range(7)]
        self.published = {t: 0 for t in self.TOPICS}
        self.last_ns = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def wait_matched(self, subscribers: int = 1, timeout: float = 20.0) -> None:
        end = time.monotonic() + timeout
        while any(p.get_subscription_count() < subscribers for p in self.pubs.values()):
            if time.monotonic() > end:
                raise TimeoutError("recorder subscriptions not matched")
            time.sleep(0.02)

    def publish(self, count: int, rate: float = 1000.0) -> None:
        """Publish ``count`` messages per topic in the calling thread."""
        start = time.monotonic()
        for i in range(count):
            if self._stop.is_set():
                return
            delay = start + i / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            ns = time.time_ns()
            for topic in self.TOPICS:
                msg = self.msgs[topic]
                msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 10**9, ns % 10**9
                if topic == "joint_states":
                    msg.position = [float(self.published[topic])] * 7
                elif topic == "ft_sensor/wrench":
                    msg.wrench.force.z = -float(self.published[topic])
                else:
                    msg.pose.position.x = float(self.published[topic])
                    msg.pose.orientation.w = 1.0
                self.pubs[topic].publish(msg)
                self.published[topic] += 1
            self.last_ns = ns

    def start(self, count: int = 10**9) -> None:
        self._thread = threading.Thread(target=self.publish, args=(count,), daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)


def bag_path_of(response: Trigger.Response) -> Path:
    """The bag path a recorder's start/stop response names (its first word)."""
    assert response.success, response.message
    return Path(response.message.split()[0])


def wait_exit(proc: subprocess.Popen, timeout: float) -> int | None:
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        return None


def read_log(log: Path) -> str:
    return log.read_text(errors="replace") if log.exists() else ""


__all__: Sequence[str] = [
    "BEST_EFFORT", "RELIABLE", "Probe", "StreamPublisher", "bag_path_of", "read_log", "ros_env",
    "start_node", "stop_process", "wait_exit",
]


def start_grinding_nodes(run: Path, sh: Callable[..., subprocess.CompletedProcess], demo_dir: Path) -> None:
    """In a cell that scripts/cell_up.sh brought up in ``run``: start surface_encoder (on the
    bags in ``demo_dir``), trajectory_generator and dmp_stepper (disc tool) with
    scripts/start_node.sh, wait for their services and encode. ``sh(*args, timeout=...)`` runs a
    command on the cell's domain."""
    root = Path(__file__).resolve().parents[1]
    for node, params in (("surface_encoder", [f"demo_dir:={demo_dir}", f"model_path:={run}/model.npz"]),
                         ("trajectory_generator", []), ("dmp_stepper", ["tool_frame:=tool_disc_tcp"])):
        args: list[Any] = [root / "scripts/start_node.sh", run, node]
        for p in params:
            args += ["-p", p]
        started = sh(*args)
        assert started.returncode == 0, started.stderr
    py = [sys.executable, "-m"]
    waited = sh(*py, "geo_dmp_ros.tools.wait_for", "--quiet", "--timeout", "90", "--services",
                "/surface_encoder/encode", "/trajectory_generator/plan_grind", "/dmp_stepper/start", timeout=120)
    assert waited.returncode == 0, waited.stderr
    enc = sh(*py, "geo_dmp_ros.tools.call_trigger", "/surface_encoder/encode", "--timeout", "300", timeout=320)
    assert enc.returncode == 0, enc.stderr
