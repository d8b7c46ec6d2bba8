"""trajectory_generator: answers "grind from A to B" with a position-orientation-force reference.

Subscribes (reliable, transient local)
    ``surface/model`` (std_msgs/UInt8MultiArray, see ``surface_msgs``); or parameter
    ``model_path`` loads a model file at start.
Services
    ``~/plan_grind`` (nav_msgs/srv/GetPlan): start and goal poses on the part (only their
    positions are used; the tool orientation comes from the encoded orientation field). Answers
    the Path; an empty Path means refused, with the reason logged and published on ``~/status``.
Publishes (reliable, transient local)
    ``grind/reference`` (sensor_msgs/PointCloud2, fields t, x, y, z, qw, qx, qy, qz, fn: see
    ``reference_msgs``), ``grind/reference_path`` (nav_msgs/Path, for viewers), ``~/status``.
Parameters
    ``feed`` (m/s, (0, 0.5]), ``step`` (m, (0, 0.01]), ``frame_id`` (world), ``model_path``.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from nav_msgs.msg import Path as PathMsg
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String, UInt8MultiArray

from ..core.surface_planner import plan_pass
from .conversions import pose_stamped
from .reference_msgs import reference_to_cloud
from .runner import run_node
from .surface_msgs import model_from_bytes

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _range(lo: float, hi: float, text: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi)])


class TrajectoryGenerator(Node):
    """Thin node around :func:`geo_dmp_ros.core.surface_planner.plan_pass`."""

    def __init__(self) -> None:
        super().__init__("trajectory_generator")
        self.declare_parameter("feed", 0.02, _range(1e-4, 0.5, "feed rate along the pass, m/s"))
        self.declare_parameter("step", 0.001, _range(1e-4, 0.01, "sample spacing of the reference, m"))
        self.declare_parameter("frame_id", "world")
        self.declare_parameter("model_path", "")
        self._model = None
        self._ref_pub = self.create_publisher(PointCloud2, "grind/reference", LATCHED)
        self._path_pub = self.create_publisher(PathMsg, "grind/reference_path", LATCHED)
        self._status_pub = self.create_publisher(String, "~/status", LATCHED)
        self.create_subscription(UInt8MultiArray, "surface/model", self._on_model, LATCHED)
        self.create_service(GetPlan, "~/plan_grind", self._on_plan)
        path = self.get_parameter("model_path").value
        if path:
            try:
                self._model = model_from_bytes(Path(path).read_bytes(), path)
                self._status(f"model loaded from {path}")
            except (OSError, ValueError) as exc:
                self._status(f"error: model_path: {exc}")

    def _status(self, text: str) -> None:
        self._status_pub.publish(String(data=text))
        # rclpy ties a severity to each call site: one call per level.
        if text.startswith(("error", "refused")):
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _on_model(self, msg: UInt8MultiArray) -> None:
        try:
            self._model = model_from_bytes(msg.data)
        except ValueError as exc:
            # Keep the previous model: a bad message must not take planning down.
            self._status(f"error: {exc} (keeping the previous model)")
            return
        self._status("model received")

    def _on_plan(self, req: GetPlan.Request, resp: GetPlan.Response) -> GetPlan.Response:
        frame = self.get_parameter("frame_id").value
        resp.plan.header.frame_id = frame
        resp.plan.header.stamp = self.get_clock().now().to_msg()
        try:
            start, goal = self._point(req.start, "start", frame), self._point(req.goal, "goal", frame)
            if self._model is None:
                raise ValueError("no surface model yet (encode the part first)")
            ref = plan_pass(self._model, start, goal, step=self.get_parameter("step").value,
                            feed=self.get_parameter("feed").value)
        except ValueError as exc:
            self._status(f"refused: {exc}")
            return resp
        stamp = resp.plan.header.stamp
        resp.plan.poses = [pose_stamped(p, q, frame, stamp) for p, q in zip(ref.p, ref.q)]
        self._ref_pub.publish(reference_to_cloud(ref, stamp, frame))
        self._path_pub.publish(resp.plan)
        self._status(f"planned {len(ref)} samples, {ref.path_length() * 1000:.1f} mm, {ref.duration:.1f} s")
        return resp

    @staticmethod
    def _point(pose, what: str, frame: str) -> np.ndarray:
        if pose.header.frame_id not in ("", frame):
            raise ValueError(f"{what} is in frame {pose.header.frame_id!r}; this generator plans in {frame!r} (no tf here)")
        p = pose.pose.position
        xyz = np.array([p.x, p.y, p.z], dtype=float)
        if not all(math.isfinite(v) for v in xyz):
            raise ValueError(f"{what} has a NaN or inf coordinate")
        return xyz


def main(args: list[str] | None = None) -> int:
    return run_node(TrajectoryGenerator, args)


if __name__ == "__main__":
    raise SystemExit(main())
