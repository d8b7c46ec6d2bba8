"""trajectory_generator: answers "grind from A to B" with a position-orientation-force reference.

Subscribes (reliable, transient local)
    ``surface/model`` (std_msgs/UInt8MultiArray, see ``surface_msgs``); or parameter
    ``model_path`` loads a model file at start.
Services
    ``~/plan_grind`` (nav_msgs/srv/GetPlan): start and goal poses on the part (only their
    positions are used; the tool orientation comes from the encoded orientation field). Answers
    the Path; an empty Path means refused, with the reason logged and published on ``~/status``.
    ``~/plan_coverage`` (nav_msgs/srv/GetPlan, reused: no custom services in this package):
    passes that tile the demonstrated support (:func:`geo_dmp_ros.core.coverage.plan_coverage`).
    Request: ``tolerance`` = step-over, m (0 = half the tool footprint); ``start`` and ``goal``
    = the first pass and its direction, or both positions (0, 0, 0) to let the generator run
    the passes along the support's narrowest direction. Answer: a Path of 2 N poses, the start
    and goal of each pass in execution order (pass k = poses[2k], poses[2k + 1]; orientation =
    the planned tool orientation there), each a valid ``~/plan_grind`` request; empty = refused
    (reason on ``~/status``). It does not publish ``grind/reference``: a client plans each pass
    with ``~/plan_grind`` when it runs it (``geo-dmp grind --coverage``).
Publishes (reliable, transient local)
    ``grind/reference`` (sensor_msgs/PointCloud2, fields t, x, y, z, qw, qx, qy, qz, fn: see
    ``reference_msgs``), ``grind/reference_path`` (nav_msgs/Path, for viewers), ``grind/coverage``
    (nav_msgs/Path, the latest coverage's start/goal pairs as answered), ``~/status`` (the one
    status convention, :mod:`.status`): ``state`` ``ready`` (a model to plan on), ``planned``,
    ``refused`` (why, in ``reason``), ``error`` (a model that did not load; the previous one is
    kept); plans carry ``kind`` (grind or coverage) and ``samples`` or ``passes``; a coverage's
    reason is its summary (passes, length, coverage fraction, trimmed passes, refused lines).
Parameters
    ``feed`` (m/s, (0, 0.5]), ``step`` (m, (0, 0.01]), ``frame_id`` (world), ``model_path``;
    for coverage ``tool`` (disc or pen: the default footprint, ``core.coverage.TOOL_FOOTPRINT_WIDTH``),
    ``footprint_width`` (m, 0 = the tool's), ``coverage_width`` (m, 0 = the whole support;
    otherwise only the rectangle with the edge start-goal and this extent to its left, negative
    to its right, as ``plan_coverage``'s ``width``), ``edge_margin`` (m, -1 = a quarter of the
    support radius), ``min_pass_length`` (m); ``force_mode`` (``field``: the encoded force
    field, default; ``mean``: one constant force, the field's mean over the demonstrations, the
    baseline that shows what the field buys; or a constant force in newtons, as text), for
    ``~/plan_grind`` and the coverage alike. Read at each request (``ros2 param set`` or the
    SetParameters service between requests).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from nav_msgs.msg import Path as PathMsg
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import UInt8MultiArray

from ..core.coverage import footprint_of, plan_coverage
from ..core.surface_planner import constant_force_of, plan_pass
from .conversions import pose_stamped
from .qos import LATCHED
from .reference_msgs import reference_to_cloud
from .runner import run_node
from .status import StatusPublisher
from .surface_msgs import model_from_bytes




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
        self.declare_parameter("tool", "disc", ParameterDescriptor(description="tool whose footprint coverage uses: disc or pen"))
        self.declare_parameter("footprint_width", 0.0, _range(0.0, 0.2, "coverage: tool footprint width, m (0 = the tool's)"))
        self.declare_parameter("coverage_width", 0.0, _range(-2.0, 2.0, "coverage: rectangle extent across start-goal, m "
                                                                      "(0 = the whole support)"))
        self.declare_parameter("edge_margin", -1.0, _range(-1.0, 0.2, "coverage: passes stop this short of the support's "
                                                                    "edge, m (-1 = a quarter of the support radius)"))
        self.declare_parameter("min_pass_length", 0.02, _range(0.0, 2.0, "coverage: shortest pass kept, m"))
        self.declare_parameter("force_mode", "field", ParameterDescriptor(
            description="field (the encoded force), mean (one constant force: the field's mean) or newtons"))
        self._model = None
        self._ref_pub = self.create_publisher(PointCloud2, "grind/reference", LATCHED)
        self._path_pub = self.create_publisher(PathMsg, "grind/reference_path", LATCHED)
        self._coverage_pub = self.create_publisher(PathMsg, "grind/coverage", LATCHED)
        self._status_pub = StatusPublisher(self)
        self.create_subscription(UInt8MultiArray, "surface/model", self._on_model, LATCHED)
        self.create_service(GetPlan, "~/plan_grind", self._on_plan)
        self.create_service(GetPlan, "~/plan_coverage", self._on_coverage)
        path = self.get_parameter("model_path").value
        if path:
            try:
                self._model = model_from_bytes(Path(path).read_bytes(), path)
                self._status("ready", f"model loaded from {path}")
            except (OSError, ValueError) as exc:
                self._status("error", f"model_path: {exc}")

    def _status(self, state: str, reason: str, **fields: object) -> None:
        text = self._status_pub.publish(state, reason, **fields).text
        # rclpy ties a severity to each call site: one call per level.
        if state in ("error", "refused"):
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _on_model(self, msg: UInt8MultiArray) -> None:
        try:
            self._model = model_from_bytes(msg.data)
        except ValueError as exc:
            # Keep the previous model: a bad message must not take planning down.
            self._status("error", f"{exc} (keeping the previous model)")
            return
        self._status("ready", "model received")

    def _request(self, req: GetPlan.Request, resp: GetPlan.Response) -> tuple[str, np.ndarray, np.ndarray]:
        """(frame, start, goal) of a GetPlan request, with the answer's header set; ValueError if
        a point is unusable or there is no model yet."""
        frame = self._param("frame_id")
        resp.plan.header.frame_id = frame
        resp.plan.header.stamp = self.get_clock().now().to_msg()
        start, goal = self._point(req.start, "start", frame), self._point(req.goal, "goal", frame)
        if self._model is None:
            raise ValueError("no surface model yet (encode the part first)")
        return frame, start, goal

    def _on_plan(self, req: GetPlan.Request, resp: GetPlan.Response) -> GetPlan.Response:
        gp = self._param
        try:
            frame, start, goal = self._request(req, resp)
            ref = plan_pass(self._model, start, goal, step=gp("step"), feed=gp("feed"),
                            constant_force=constant_force_of(self._model, str(gp("force_mode"))))
        except ValueError as exc:
            self._status("refused", str(exc), kind="grind")
            return resp
        stamp = resp.plan.header.stamp
        resp.plan.poses = [pose_stamped(p, q, frame, stamp) for p, q in zip(ref.p, ref.q)]
        self._ref_pub.publish(reference_to_cloud(ref, stamp, frame))
        self._path_pub.publish(resp.plan)
        self._status("planned", f"{len(ref)} samples, {ref.path_length() * 1000:.1f} mm, {ref.duration:.1f} s",
                     kind="grind", samples=len(ref))
        return resp

    def _on_coverage(self, req: GetPlan.Request, resp: GetPlan.Response) -> GetPlan.Response:
        gp = self._param  # read at each request: a parameter set between requests applies to the next
        try:
            frame, start, goal = self._request(req, resp)
            tool = str(gp("tool"))
            fw = float(gp("footprint_width"))
            footprint = footprint_of(tool, fw if fw > 0 else None)
            step_over = float(req.tolerance) if req.tolerance > 0 else 0.5 * footprint
            auto = not np.any(start) and not np.any(goal)
            width = float(gp("coverage_width"))
            if auto and width != 0.0:
                raise ValueError(f"coverage_width {width} m needs a start and goal (the rectangle's first edge)")
            margin = float(gp("edge_margin"))
            cov = plan_coverage(self._model, step_over, footprint_width=footprint, tool=tool,
                                start=None if auto else start, goal=None if auto else goal,
                                width=width if width != 0.0 else None, step=float(gp("step")),
                                feed=float(gp("feed")), edge_margin=margin if margin >= 0 else None,
                                min_length=float(gp("min_pass_length")),
                                constant_force=constant_force_of(self._model, str(gp("force_mode"))))
        except ValueError as exc:
            self._status("refused", f"coverage: {exc}", kind="coverage")
            return resp
        stamp = resp.plan.header.stamp
        for cp in cov.passes:
            resp.plan.poses.append(pose_stamped(cp.start, cp.plan.q[0], frame, stamp))
            resp.plan.poses.append(pose_stamped(cp.goal, cp.plan.q[-1], frame, stamp))
        self._coverage_pub.publish(resp.plan)
        total = sum(cp.length for cp in cov.passes)
        refused = "; ".join(f"line {k}: {why}" for k, why in cov.refused) or "none"
        self._status("planned", f"coverage: {len(cov.passes)} passes, {total:.3f} m, "
                     f"{sum(cp.plan.duration for cp in cov.passes):.1f} s at step-over {1000 * step_over:.1f} mm "
                     f"(footprint {1000 * footprint:.1f} mm), covering {100 * cov.fraction:.1f} % of "
                     f"{1e4 * cov.area:.0f} cm^2; trimmed passes {cov.trimmed or 'none'}; refused lines: {refused}",
                     kind="coverage", passes=len(cov.passes))
        return resp

    def _param(self, name: str):
        return self.get_parameter(name).value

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
