"""A synthetic high-rate publisher for recorder tests and ``geo-dmp bench recorder``.

``python -m geo_dmp_ros.bench.rate_publisher --topic joint_states --kind joint --rate 1000
--count 5000`` publishes ``count`` messages at ``rate`` Hz from a thread sleeping to absolute
deadlines (a ``create_timer`` loop drops ticks at 1 kHz), after waiting for ``--wait-subscribers``
matched subscriptions (plus ``--settle`` seconds), then prints one JSON line ``{"topic", "published", "first_ns",
"last_ns"}``. SIGINT/SIGTERM stop it early; it still prints what it published.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from typing import Any, Callable, Sequence

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile

from ..nodes.qos import keep_last


def _makers() -> dict[str, tuple[Any, Callable[[Any, int, int], None]]]:
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from sensor_msgs.msg import JointState

    def joint(msg: Any, i: int, ns: int) -> None:
        msg.position = [0.001 * i + k for k in range(7)]

    def wrench(msg: Any, i: int, ns: int) -> None:
        msg.wrench.force.z = -10.0 - 0.001 * i

    def pose(msg: Any, i: int, ns: int) -> None:
        msg.pose.position.x = 1e-5 * i
        msg.pose.orientation.w = 1.0

    return {"joint": (JointState, joint), "wrench": (WrenchStamped, wrench), "pose": (PoseStamped, pose)}


def publish_at_rate(
    node: Node,
    topic: str,
    kind: str,
    rate: float,
    count: int,
    stop: threading.Event,
    qos: QoSProfile,
    wait_subscribers: int = 0,
    wait_timeout: float = 20.0,
    settle: float = 1.0,
) -> dict[str, Any]:
    """Publish ``count`` synthetic messages at ``rate`` Hz (absolute deadlines); returns a report.

    ``kind`` is ``joint`` (sensor_msgs/JointState, 7 joints), ``wrench`` or ``pose``. The
    header stamp of each message is the wall time at which it is published. After the
    subscribers are matched it waits ``settle`` seconds more: the publisher seeing a
    subscription does not mean the subscription has matched the publisher yet, and best-effort
    samples sent in between are lost without the recorder being at fault.
    """
    cls, fill = _makers()[kind]
    pub = node.create_publisher(cls, topic, qos)
    deadline = time.monotonic() + wait_timeout
    while pub.get_subscription_count() < wait_subscribers and not stop.is_set():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{topic}: no {wait_subscribers} subscriber(s) after {wait_timeout} s")
        time.sleep(0.01)
    if wait_subscribers > 0:
        stop.wait(settle)
    msg = cls()
    if kind == "joint":
        msg.name = [f"iiwa_joint_{k + 1}" for k in range(7)]
    msg.header.frame_id = {"joint": "", "wrench": "tool", "pose": "world"}[kind]
    period = 1.0 / rate
    start = time.monotonic()
    first = last = 0
    n = 0
    while n < count and not stop.is_set():
        target = start + n * period
        delay = target - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        ns = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 10**9, ns % 10**9
        fill(msg, n, ns)
        pub.publish(msg)
        first = first or ns
        last = ns
        n += 1
    return {"topic": pub.topic_name, "published": n, "first_ns": first, "last_ns": last}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--topic", required=True)
    ap.add_argument("--kind", choices=("joint", "wrench", "pose"), required=True)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--count", type=int, required=True)
    ap.add_argument("--wait-subscribers", type=int, default=1)
    ap.add_argument("--reliability", choices=("best_effort", "reliable"), default="best_effort")
    ap.add_argument("--depth", type=int, default=10)
    ap.add_argument("--settle", type=float, default=1.0, help="seconds to wait after the subscribers matched")
    ns = ap.parse_args(argv)
    rclpy.init(args=[])
    node = Node(f"rate_publisher_{ns.kind}")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    qos = keep_last(ns.depth, reliable=ns.reliability == "reliable")
    try:
        report = publish_at_rate(node, ns.topic, ns.kind, ns.rate, ns.count, stop, qos, ns.wait_subscribers,
                                 settle=ns.settle)
        time.sleep(0.5)  # let the last samples leave before the publisher goes away
    except TimeoutError as exc:
        print(json.dumps({"topic": ns.topic, "error": str(exc)}), flush=True)
        return 3
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps(report), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
