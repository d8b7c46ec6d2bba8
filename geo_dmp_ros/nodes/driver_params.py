"""The driver-profile parameters, declared alike on ``impedance_controller`` and ``sim_bridge``.

A profile file (``config/profiles/<name>.yaml``) sets them for both nodes at once (its
``/**:`` section applies to every node it is given to)::

    impedance_controller --ros-args --params-file config/impedance_controller.yaml \\
      --params-file config/profiles/lbr_fri_ros2_stack.yaml

Parameters (read-only: they shape the node's topics at start)
    ``driver_profile`` (name, default ``default``), ``joint_states_topic``, ``wrench_topic``,
    ``command_topic``, ``command_type`` (``joint_state`` | ``float64_multi_array``),
    ``driver_joint_names`` (7 names in chain order; [] = the model's), ``sensor_frame`` (the
    wrench messages' frame_id), ``sensor_frame_is`` (the model frame it is; '' = the same
    name), ``wrench_sign`` (1: the environment's wrench on the tool; -1: the opposite).
"""
from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from ..robot import model as desc
from ..robot.driver_profile import DriverProfile

#: name -> (default, description)
PROFILE_PARAMETERS: dict[str, tuple[object, str]] = {
    "driver_profile": ("default", "name of the driver profile (config/profiles/<name>.yaml)"),
    "joint_states_topic": ("joint_states", "the driver's joint state topic"),
    "wrench_topic": ("ft_sensor/wrench", "the driver's wrench topic"),
    "command_topic": ("joint_commands", "the driver's position command topic"),
    "command_type": ("joint_state", "joint_state (sensor_msgs/JointState) | float64_multi_array "
                                    "(std_msgs/Float64MultiArray, 7 positions in driver_joint_names order)"),
    "driver_joint_names": ([""], "the driver's 7 joint names in chain order ([''] or []: the model's)"),
    "sensor_frame": (desc.FT_FRAME, "frame_id of the driver's wrench messages"),
    "sensor_frame_is": ("", "the robot model's frame that sensor_frame is ('' = the same name)"),
    "wrench_sign": (1.0, "1: the wrench the environment exerts on the tool; -1: the opposite"),
}


def declare_profile_parameters(node: Node, skip: tuple[str, ...] = ()) -> None:
    """Declare the profile parameters on ``node`` (read-only), except those in ``skip``
    (declared by the node itself)."""
    for name, (default, text) in PROFILE_PARAMETERS.items():
        if name not in skip:
            node.declare_parameter(name, default, ParameterDescriptor(description=text, read_only=True))


def profile_from_parameters(node: Node) -> DriverProfile:
    """The :class:`DriverProfile` the node's parameters describe (ValueError says what is wrong)."""
    get = lambda name: node.get_parameter(name).value  # noqa: E731
    names = tuple(n for n in (get("driver_joint_names") or []) if n)
    frame = str(get("sensor_frame"))
    return DriverProfile(
        name=str(get("driver_profile")), joint_states_topic=str(get("joint_states_topic")),
        wrench_topic=str(get("wrench_topic")), command_topic=str(get("command_topic")),
        command_type=str(get("command_type")), joint_names=names or desc.JOINT_NAMES,
        wrench_frame=frame, wrench_frame_is=str(get("sensor_frame_is")) or frame,
        wrench_sign=float(get("wrench_sign")))


__all__ = ["PROFILE_PARAMETERS", "declare_profile_parameters", "profile_from_parameters"]
