"""surface_encoder: encode demonstration bags of a part into a surface/force/orientation model.

Services (std_srvs/Trigger)
    ``~/encode``: read the demonstrations named by ``demo_bags`` (bag folders recorded by
    ``demo_recorder``), ``demo_csvs`` and ``demo_dir``, add the captured passes, encode them,
    save the model to ``model_path`` (atomic write) and publish it. On any failure the answer
    says why and the previous model stays published.
    ``~/capture_start``, ``~/capture_stop``: live demonstrations (:mod:`.demo_capture`):
    between the two, ``capture_pose_topic`` and ``capture_wrench_topic`` are buffered; the stop
    cuts them into passes as bags are cut (each run pressing with more than 2 N for 0.5 s,
    dips shorter than 0.3 s bridged: :meth:`~geo_dmp_ros.core.demonstration.Demonstration.contact_segments`)
    and keeps them for the next ``~/encode``. A craftsman demonstrating live, or a ``bag_player`` replaying
    recorded bags, feeds the encoder with no bag file in between.
    ``~/capture_clear``: forget the captured passes.
Publishes (reliable, transient local)
    ``~/status`` (the one status convention, :mod:`.status`): ``state`` ``published`` (a model
    is published; the reason says where from), ``capturing``, ``captured`` (passes held for
    ``~/encode``), ``idle`` (captured passes forgotten), ``refused`` (a service call refused,
    why), ``error`` (the model file at start does not load), and ``reason``.
    ``surface/model`` (std_msgs/UInt8MultiArray): the model file's bytes (the versioned .npz of
    ``io/surface_model_file.py``), so a trajectory generator on another machine needs no shared
    file system.
    ``surface/cloud`` (sensor_msgs/PointCloud2, fields x, y, z, fn): the encoded surface and
    force field on a grid over the support, for viewers.
    ``surface/marker`` (visualization_msgs/Marker, TRIANGLE_LIST in ``frame_id``): the encoded
    surface meshed over the support (:func:`geo_dmp_ros.core.surface_mesh.surface_mesh`), each
    point coloured by the encoded force (viridis over the mesh's min..max force, named in the
    marker's ``text``), for RViz and Foxglove's 3D panel; with every model published.
Parameters
    ``demo_bags``, ``demo_csvs`` (string arrays), ``demo_dir`` (every bag folder in it),
    ``model_path`` (string), ``capture_pose_topic`` (``tool_pose``), ``capture_wrench_topic``
    (``ft_sensor/wrench``), ``load_on_start``
    (bool, publish an existing model file at start), ``surface_method``, ``force_method``,
    ``orientation_method`` (see ``geo-dmp encode --help``), ``frame_id`` (world).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import UInt8MultiArray
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker

from ..core.demonstration import Demonstration
from ..core.surface_mesh import surface_mesh
from ..core.surface_model import encode
from .demo_capture import DemoCapture
from .markers import surface_marker
from .qos import LATCHED
from .runner import run_node
from .status import StatusPublisher
from .surface_msgs import cloud_from_fields, model_from_bytes, model_to_bytes




def read_demonstrations(bags: list[str], csvs: list[str], demo_dir: str = "", allow_none: bool = False) -> list:
    """Demonstrations from bag folders, CSV files and every bag folder (holding a
    metadata.yaml) directly under ``demo_dir``; ValueError naming the bad input (and, unless
    ``allow_none``, when nothing is given)."""
    from ..io.bag_demo import read_demo_passes
    from ..io.csv_io import read_demo_csv

    found = sorted(str(p.parent) for p in Path(demo_dir).glob("*/metadata.yaml")) if demo_dir else []
    if demo_dir and not Path(demo_dir).is_dir():
        raise ValueError(f"demo_dir {demo_dir!r} is not a folder")
    # Recorded bags hold the approach and lift-off in the air too: keep the passes in contact.
    demos = [d for b in [*bags, *found] if b for d in read_demo_passes(b)] + [read_demo_csv(c) for c in csvs if c]
    if not demos and not allow_none:
        raise ValueError("no demonstrations given (set demo_bags, demo_csvs or demo_dir, or capture passes)")
    return demos


class SurfaceEncoder(Node):
    """Thin node around :func:`geo_dmp_ros.core.surface_model.encode`."""

    def __init__(self) -> None:
        super().__init__("surface_encoder")
        self.declare_parameter("demo_bags", [""], ParameterDescriptor(description="bag folders of demonstrations"))
        self.declare_parameter("demo_csvs", [""], ParameterDescriptor(description="CSV demonstrations"))
        self.declare_parameter("demo_dir", "", ParameterDescriptor(description="encode every bag folder in it"))
        self.declare_parameter("model_path", "surface_model.npz", ParameterDescriptor(description="where the model is saved"))
        self.declare_parameter("load_on_start", True)
        self.declare_parameter("surface_method", "ridge")
        self.declare_parameter("force_method", "ridge")
        self.declare_parameter("orientation_method", "relative")
        self.declare_parameter("frame_id", "world")
        self.declare_parameter("capture_pose_topic", "tool_pose")
        self.declare_parameter("capture_wrench_topic", "ft_sensor/wrench")
        self._model_pub = self.create_publisher(UInt8MultiArray, "surface/model", LATCHED)
        self._cloud_pub = self.create_publisher(PointCloud2, "surface/cloud", LATCHED)
        self._marker_pub = self.create_publisher(Marker, "surface/marker", LATCHED)
        self._status_pub = StatusPublisher(self)
        self.create_service(Trigger, "~/encode", self._on_encode)
        self._capture = DemoCapture(self, self.get_parameter("capture_pose_topic").value,
                                    self.get_parameter("capture_wrench_topic").value,
                                    self.get_parameter("frame_id").value)
        self._captured: list[Demonstration] = []
        self.create_service(Trigger, "~/capture_start", self._on_capture_start)
        self.create_service(Trigger, "~/capture_stop", self._on_capture_stop)
        self.create_service(Trigger, "~/capture_clear", self._on_capture_clear)
        path = Path(self.get_parameter("model_path").value)
        if self.get_parameter("load_on_start").value and path.is_file():
            try:
                self._publish(path.read_bytes(), f"loaded {path}")
            except ValueError as exc:
                self._status("error", str(exc))

    def _status(self, state: str, reason: str) -> None:
        text = self._status_pub.publish(state, reason).text
        # rclpy ties a severity to each call site: one call per level.
        if state in ("error", "refused"):
            self.get_logger().error(text)
        else:
            self.get_logger().info(text)

    def _publish(self, blob: bytes, what: str) -> None:
        model = model_from_bytes(blob, what)
        self._model_pub.publish(UInt8MultiArray(data=blob))
        self._cloud_pub.publish(self._cloud(model))
        try:
            mesh = surface_mesh(model)
        except ValueError as exc:  # the model stays published; only its view is missing
            self.get_logger().warning(f"surface/marker not published: {exc}")
        else:
            self._marker_pub.publish(surface_marker(mesh, self.get_parameter("frame_id").value,
                                                    self.get_clock().now().to_msg()))
        self._status("published", what)

    def _cloud(self, model) -> PointCloud2:
        lo, hi = model.support.uv.min(axis=0), model.support.uv.max(axis=0)
        n = 60
        u, v = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
        uv = np.column_stack([u.ravel(), v.ravel()])
        uv = uv[model.support.contains(uv)]
        p, _q, f, _ = model.query(uv, check=False)
        stamp = self.get_clock().now().to_msg()
        return cloud_from_fields({"x": p[:, 0], "y": p[:, 1], "z": p[:, 2], "fn": f},
                                 self.get_parameter("frame_id").value, stamp)

    def _answer(self, resp: Trigger.Response, ok: bool, text: str, state: str = "refused") -> Trigger.Response:
        """Answer the call with ``text``; on ``~/status`` as ``state`` (``refused`` when not ``ok``)."""
        resp.success, resp.message = ok, text
        self._status(state if ok else "refused", text)
        return resp

    def _on_capture_start(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        try:
            return self._answer(resp, True, self._capture.start(), "capturing")
        except RuntimeError as exc:
            return self._answer(resp, False, f"capture_start refused: {exc}")

    def _on_capture_stop(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        try:
            passes, summary = self._capture.stop()
        except (RuntimeError, ValueError) as exc:
            return self._answer(resp, False, f"capture_stop: {exc}; {len(self._captured)} captured passes kept")
        self._captured.extend(passes)
        return self._answer(resp, True, f"captured {summary}; {len(self._captured)} captured passes held for ~/encode",
                            "captured")

    def _on_capture_clear(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        n, self._captured = len(self._captured), []
        return self._answer(resp, True, f"{n} captured passes forgotten", "idle")

    def _on_encode(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        t0 = time.perf_counter()
        if self._capture.running:
            return self._answer(resp, False, "encode refused: a capture is running: ~/capture_stop it first")
        try:
            demos = read_demonstrations(list(self.get_parameter("demo_bags").value),
                                        list(self.get_parameter("demo_csvs").value),
                                        self.get_parameter("demo_dir").value,
                                        allow_none=bool(self._captured)) + self._captured
            model = encode(demos,
                           surface_method=self.get_parameter("surface_method").value,
                           force_method=self.get_parameter("force_method").value,
                           orientation_method=self.get_parameter("orientation_method").value)
            blob = model_to_bytes(model)
            path = Path(self.get_parameter("model_path").value)
            from ..io.surface_model_file import save_surface_model

            save_surface_model(path, model)
            self._publish(blob, f"{len(demos)} demonstrations -> {path}")
        except (ValueError, FileNotFoundError, OSError) as exc:
            return self._answer(resp, False, f"encode refused: {exc}")
        resp.success = True
        resp.message = f"encoded {len(demos)} demonstrations in {time.perf_counter() - t0:.2f} s -> {path}"
        return resp


def main(args: list[str] | None = None) -> int:
    return run_node(SurfaceEncoder, args)


if __name__ == "__main__":
    raise SystemExit(main())
