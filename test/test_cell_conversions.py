"""nodes.conversions (the one xyzw module), the render command, and the cell's layering."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("geometry_msgs")
from geometry_msgs.msg import Pose, Wrench  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from geo_dmp_ros.nodes import conversions as conv  # noqa: E402
from geo_dmp_ros.robot.model import JOINT_NAMES  # noqa: E402


def test_pose_round_trip_and_xyzw_order() -> None:
    q_wxyz = np.array([0.5, 0.5, -0.5, 0.5])
    msg = conv.pose_to_msg([1.0, 2.0, 3.0], q_wxyz)
    assert (msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w) == (0.5, -0.5, 0.5, 0.5)
    p, q = conv.pose_from_msg(msg)
    np.testing.assert_allclose(p, [1, 2, 3])
    np.testing.assert_allclose(q, q_wxyz)
    assert isinstance(conv.pose_stamped(p, q, "world", conv.stamp_from_ns(5)).pose, Pose)


def test_wrench_signs() -> None:
    # The environment pushes the tool back along -z_tool with 12 N: fn = +12 N.
    w = conv.wrench_to_msg([0.1, -0.2, -12.0], [0.01, 0.02, 0.03])
    assert conv.measured_normal_force(w) == pytest.approx(12.0)
    np.testing.assert_allclose(conv.wrench_from_msg(w), [0.1, -0.2, -12.0, 0.01, 0.02, 0.03])
    d = conv.desired_wrench(15.0, Wrench())
    assert conv.desired_normal_force(d) == 15.0 and d.force.x == 0.0


def test_joint_state_helpers() -> None:
    stamp = conv.stamp_from_ns(1_500_000_000)
    assert conv.stamp_to_sec(stamp) == pytest.approx(1.5)
    msg = conv.joint_state(JOINT_NAMES, np.arange(7.0), stamp)
    np.testing.assert_allclose(conv.joint_positions(msg, JOINT_NAMES), np.arange(7.0))
    shuffled = JointState(name=list(reversed(JOINT_NAMES)), position=list(np.arange(7.0)))
    np.testing.assert_allclose(conv.joint_positions(shuffled, JOINT_NAMES), np.arange(7.0)[::-1])
    with pytest.raises(ValueError, match="lacks"):
        conv.joint_positions(JointState(name=["a"] * 7, position=[0.0] * 7), JOINT_NAMES)
    with pytest.raises(ValueError, match="NaN"):
        conv.joint_positions(JointState(position=[np.nan] * 7), JOINT_NAMES)
    with pytest.raises(ValueError, match="names"):
        conv.joint_positions(JointState(name=list(JOINT_NAMES), position=[0.0] * 6), JOINT_NAMES)


def test_robot_and_sim_layers_do_not_load_rclpy() -> None:
    code = ("import sys, geo_dmp_ros.robot.controller, geo_dmp_ros.sim.cell, geo_dmp_ros.sim.render; "
            "print('rclpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_render_command_writes_a_picture(tmp_path) -> None:
    from geo_dmp_ros.cli.main import main
    from geo_dmp_ros.sim.cell import Cell
    from geo_dmp_ros.sim.render import RenderUnavailable, render

    try:
        render(Cell("gentle", "disc"), width=32, height=24)
    except RenderUnavailable as exc:
        pytest.skip(str(exc))
    out = tmp_path / "cell.png"
    assert main(["render", "--part", "ridge", "--out", str(out), "--width", "160", "--height", "120",
                 "--press", "0"]) == 0
    from PIL import Image

    img = np.asarray(Image.open(out))
    assert img.shape == (120, 160, 3)
    assert img.std() > 10  # a scene, not a blank frame
