"""impedance_controller: desired pose + normal force -> joint impedance set-points, 125 Hz.

Topics (relative names)
- sub ``joint_states`` (sensor_msgs/JointState), ``ft_sensor/wrench`` (geometry_msgs/
  WrenchStamped, environment on tool, sensor frame), ``grind/desired_pose`` (geometry_msgs/
  PoseStamped, TCP in ``world``), ``grind/desired_wrench`` (geometry_msgs/WrenchStamped in the
  tool frame; force.z = desired normal force, positive = press)
- pub ``joint_commands`` (sensor_msgs/JointState, position = set-point), ``tool_pose``
  (geometry_msgs/PoseStamped: FK of the measured joints, ``world``)
- srv ``~/enable`` (std_srvs/SetBool): true = (re)start from the measured joints holding the
  current pose (also leaves FAULT); false = stop commanding (the arm holds its last set-point).

Parameters: see ``config/impedance_controller.yaml``. High-rate streams use sensor-data QoS.
"""
from __future__ import annotations

import time
from typing import Sequence

import numpy as np
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from ..core import quaternion as quat
from ..robot import control_law as law
from ..robot import model as desc
from ..robot.controller import GrindingController
from ..robot.kinematics import RobotModel
from . import conversions as conv
from .runner import run_node


class ImpedanceController(Node):
    """Grinding controller node around :class:`GrindingController`."""

    def __init__(self) -> None:
        super().__init__("impedance_controller")
        p = self.declare_parameter
        tool = str(p("tool", "disc").value)
        self.rate = float(p("rate", 125.0).value)
        self.world_frame = str(p("world_frame", "world").value)
        self.state_timeout = float(p("state_timeout", 0.1).value)
        enabled = bool(p("start_enabled", True).value)
        params = law.LawParams(
            dt=1.0 / self.rate,
            stiffness=np.full(7, float(p("stiffness", 1500.0).value)),
            admittance_gain=float(p("admittance_gain", 0.002).value),
            approach_speed=float(p("approach_speed", 0.01).value),
            contact_force=float(p("contact_force", 2.0).value),
            release_force=float(p("release_force", 0.5).value),
            ff_ramp_time=float(p("ff_ramp_time", 0.3).value),
            tangential_gain=float(p("tangential_gain", 4.0).value),
            tangential_deadband=float(p("tangential_deadband", 5e-5).value),
            max_tangential_correction=float(p("max_tangential_correction", 0.005).value),
            max_offset=float(p("max_offset", 0.03).value),
            max_force=float(p("max_force", 60.0).value),
            max_speed=float(p("max_speed", 0.25).value),
            max_angular_speed=float(p("max_angular_speed", 1.0).value),
            joint_margin=np.deg2rad(float(p("joint_margin_deg", 3.0).value)),
            retract_speed=float(p("retract_speed", 0.02).value),
        )
        self.controller = GrindingController(RobotModel(tool), params)
        self.enabled = enabled
        self._q: np.ndarray | None = None
        self._q_time = 0.0
        self._wrench = np.zeros(6)
        self._pose_target: tuple[np.ndarray, np.ndarray] | None = None
        self._fn_target = 0.0
        self._needs_reset = True
        self._reported_fault = ""

        qos = qos_profile_sensor_data
        self.pub_cmd = self.create_publisher(JointState, "joint_commands", qos)
        self.pub_pose = self.create_publisher(PoseStamped, "tool_pose", qos)
        self.create_subscription(JointState, "joint_states", self._on_joints, qos)
        self.create_subscription(WrenchStamped, "ft_sensor/wrench", self._on_wrench, qos)
        self.create_subscription(PoseStamped, "grind/desired_pose", self._on_desired_pose, qos)
        self.create_subscription(WrenchStamped, "grind/desired_wrench", self._on_desired_wrench, qos)
        self.create_service(SetBool, "~/enable", self._on_enable)
        self._cmd = JointState()
        self._pose = PoseStamped()
        self.create_timer(1.0 / self.rate, self._tick)
        self.get_logger().info(f"impedance_controller: tool {tool}, {self.rate:.0f} Hz, enabled {enabled}")

    # -- inputs -----------------------------------------------------------------------------
    def _on_joints(self, msg: JointState) -> None:
        try:
            self._q = conv.joint_positions(msg, desc.JOINT_NAMES)
            self._q_time = time.monotonic()
        except ValueError as exc:
            self.get_logger().warn(f"joint_states ignored: {exc}", throttle_duration_sec=1.0)

    def _on_wrench(self, msg: WrenchStamped) -> None:
        w = conv.wrench_from_msg(msg.wrench)
        if np.isfinite(w).all():
            self._wrench = w

    def _on_desired_pose(self, msg: PoseStamped) -> None:
        if msg.header.frame_id not in ("", self.world_frame):
            self.get_logger().warn(f"desired pose in frame {msg.header.frame_id!r} ignored "
                                   f"(expected {self.world_frame!r})", throttle_duration_sec=1.0)
            return
        p, q = conv.pose_from_msg(msg.pose)
        try:
            q = quat.as_quaternions(q, "desired orientation")
            if not np.isfinite(p).all():
                raise ValueError("desired position contains NaN or inf")
        except ValueError as exc:
            self.get_logger().warn(f"desired pose ignored: {exc}", throttle_duration_sec=1.0)
            return
        self._pose_target = (p, q)

    def _on_desired_wrench(self, msg: WrenchStamped) -> None:
        fn = conv.desired_normal_force(msg.wrench)
        if not np.isfinite(fn) or fn < 0 or fn >= self.controller.params.max_force:
            self.get_logger().warn(f"desired normal force {fn} N ignored", throttle_duration_sec=1.0)
            return
        self._fn_target = fn

    def _on_enable(self, req: SetBool.Request, resp: SetBool.Response) -> SetBool.Response:
        self.enabled = bool(req.data)
        if self.enabled:
            self._needs_reset = True
            # A fresh start holds the current pose until new targets arrive.
            self._pose_target = None
            self._fn_target = 0.0
        resp.success, resp.message = True, "enabled" if self.enabled else "disabled"
        return resp

    # -- cycle ------------------------------------------------------------------------------
    def _tick(self) -> None:
        if self._q is None:
            return
        q = self._q
        stamp = self.get_clock().now().to_msg()
        p, r = self.controller.robot.fk_matrix(q)
        conv.pose_stamped(p, quat.from_matrix(r), self.world_frame, stamp, self._pose)
        self.pub_pose.publish(self._pose)
        if not self.enabled:
            return
        if time.monotonic() - self._q_time > self.state_timeout:
            self.get_logger().warn("joint_states stale: not commanding", throttle_duration_sec=1.0)
            return
        ctl = self.controller
        if self._needs_reset:
            ctl.reset(q)
            self._needs_reset = False
            self._reported_fault = ""
        if self._pose_target is not None:
            try:
                ctl.set_targets(self._pose_target[0], self._pose_target[1], self._fn_target)
            except ValueError as exc:
                self.get_logger().warn(f"targets refused: {exc}", throttle_duration_sec=1.0)
        try:
            q_set = ctl.update(q, self._wrench)
        except ValueError as exc:
            self.get_logger().error(f"control step failed, not commanding: {exc}", throttle_duration_sec=1.0)
            return
        info = ctl.last_info
        if info is not None and info.fault and info.fault != self._reported_fault:
            self.get_logger().error(f"FAULT: {info.fault}; stopped (call ~/enable true to restart)")
            self._reported_fault = info.fault
        conv.joint_state(desc.JOINT_NAMES, q_set, stamp, msg=self._cmd)
        self.pub_cmd.publish(self._cmd)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(ImpedanceController, args)


if __name__ == "__main__":
    raise SystemExit(main())
