"""Demonstrations through bags: write_demo_bag -> read_demo_bag round trip, and its errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from geo_dmp_ros.core import quaternion as quat
from geo_dmp_ros.core.demonstration import Demonstration
from geo_dmp_ros.io.bag_demo import read_demo_bag, write_demo_bag
from geo_dmp_ros.io.bag_reader import MissingTopicError
from geo_dmp_ros.io.bag_writer import BagWriter, default_typestore


def _demo(n: int = 250, dt: float = 0.008) -> Demonstration:
    t = np.arange(n) * dt
    s = t / t[-1]
    p = np.column_stack([0.4 + 0.2 * s, 0.05 * np.sin(3 * s), 0.3 - 0.01 * s**2])
    axis = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    half = 0.4 * s  # rotation angle 0.8 rad over the pass
    q = np.column_stack([np.cos(half), np.sin(half)[:, None] * axis])
    q = quat.multiply(q, np.array([0.0, 1.0, 0.0, 0.0]))  # tool z pointing down
    fn = 10 + 3 * np.sin(2 * np.pi * s)
    return Demonstration.from_arrays(t, p, q, fn)


def test_round_trip_same_stamps(tmp_path: Path) -> None:
    demo = _demo()
    summary = write_demo_bag(tmp_path / "d", demo)
    assert summary.counts == {"/tool_pose": 250, "/ft_sensor/wrench": 250}
    back = read_demo_bag(tmp_path / "d")
    assert len(back) == len(demo)
    np.testing.assert_allclose(back.t, demo.t - demo.t[0], atol=1e-9)
    np.testing.assert_allclose(back.p, demo.p, atol=1e-12)
    np.testing.assert_allclose(back.q, demo.q, atol=1e-12)  # same sign: xyzw <-> wxyz handled
    np.testing.assert_allclose(back.fn, demo.fn, atol=1e-12)


def test_round_trip_1khz_wrench_interpolated(tmp_path: Path) -> None:
    demo = _demo()
    summary = write_demo_bag(tmp_path / "d", demo, wrench_rate=1000.0)
    assert summary.counts["/ft_sensor/wrench"] == int(round(demo.duration * 1000)) + 1
    back = read_demo_bag(tmp_path / "d", time_source="receive")
    np.testing.assert_allclose(back.fn, demo.fn, atol=1e-6)


def test_sign_convention_in_the_messages(tmp_path: Path) -> None:
    """The bag holds force.z = -fn (environment on tool) and ROS xyzw quaternions."""
    demo = _demo(n=10)
    write_demo_bag(tmp_path / "d", demo)
    with (tmp_path / "d" / "d_0.mcap").open("rb") as fh:
        for _, channel, _, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=["/tool_pose", "/ft_sensor/wrench"]
        ):
            if channel.topic == "/ft_sensor/wrench":
                fz = msg.wrench.force.z
            else:
                o = msg.pose.orientation
                q_xyzw = (o.x, o.y, o.z, o.w)
    np.testing.assert_allclose(q_xyzw, np.roll(demo.q[-1], -1), atol=1e-12)
    assert fz == pytest.approx(-demo.fn[-1])


def test_missing_topics_are_named(tmp_path: Path) -> None:
    store = default_typestore()
    T = store.types
    with BagWriter(tmp_path / "posesonly") as bag:
        cid = bag.add_topic("tool_pose", "geometry_msgs/msg/PoseStamped")
        for i in range(5):
            msg = T["geometry_msgs/msg/PoseStamped"](
                T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](1, i), "world"),
                T["geometry_msgs/msg/Pose"](
                    T["geometry_msgs/msg/Point"](0.0, 0.0, 0.0), T["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0)
                ),
            )
            bag.write(cid, store.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped"), 10**9 + i)
    with pytest.raises(MissingTopicError, match=r"no topic /ft_sensor/wrench.*topics: /tool_pose"):
        read_demo_bag(tmp_path / "posesonly")
    with pytest.raises(MissingTopicError, match="no topic /sim/tool_pose"):
        read_demo_bag(tmp_path / "posesonly", pose_topic="sim/tool_pose")
    with pytest.raises(ValueError, match="is geometry_msgs/msg/PoseStamped, expected geometry_msgs/msg/WrenchStamped"):
        read_demo_bag(tmp_path / "posesonly", wrench_topic="tool_pose")


def test_namespaced_topics_need_their_full_name(tmp_path: Path) -> None:
    demo = _demo(n=20)
    write_demo_bag(tmp_path / "ns", demo, pose_topic="/cell1/tool_pose", wrench_topic="/cell1/ft_sensor/wrench")
    # No guessing: a namespaced topic is named in the error, not silently taken.
    with pytest.raises(MissingTopicError, match="no topic /tool_pose.*did you mean /cell1/tool_pose"):
        read_demo_bag(tmp_path / "ns")
    back = read_demo_bag(tmp_path / "ns", "/cell1/tool_pose", "cell1/ft_sensor/wrench")
    np.testing.assert_allclose(back.p, demo.p)


def test_bad_samples_are_refused(tmp_path: Path) -> None:
    demo = _demo(n=20)
    bad_q = demo.q.copy()
    bad_q[7] *= 1.5  # not a unit quaternion
    write_demo_bag(tmp_path / "badq", Demonstration(demo.t, demo.p, bad_q, demo.fn))
    with pytest.raises(ValueError, match="badq.*not a unit quaternion"):
        read_demo_bag(tmp_path / "badq")
    bad_p = demo.p.copy()
    bad_p[3, 1] = np.nan
    write_demo_bag(tmp_path / "nan", Demonstration(demo.t, bad_p, demo.q, demo.fn))
    with pytest.raises(ValueError, match="NaN or inf at sample 3"):
        read_demo_bag(tmp_path / "nan")
    with pytest.raises(ValueError, match="time_source"):
        read_demo_bag(tmp_path / "nan", time_source="wall")


def test_stamp_gaps_find_where_a_recording_lost_messages(tmp_path: Path) -> None:
    from geo_dmp_ros.io.bag_demo import stamp_gaps
    from geo_dmp_ros.tools.record_demos import _checked

    whole = _demo()
    write_demo_bag(tmp_path / "whole", whole)
    assert stamp_gaps(tmp_path / "whole") == []
    # Samples 100-149 (0.4 s at 8 ms) and 200-209 (80 ms) lost, as a starved recorder drops them.
    keep = np.r_[0:100, 150:200, 210:250]
    holed = Demonstration.from_arrays(whole.t[keep], whole.p[keep], whole.q[keep], whole.fn[keep])
    write_demo_bag(tmp_path / "holed", holed)
    gaps = stamp_gaps(tmp_path / "holed", "tool_pose", 0.2)
    assert len(gaps) == 1 and gaps[0][0] == pytest.approx(99 * 0.008) and gaps[0][1] == pytest.approx(0.408)
    assert len(stamp_gaps(tmp_path / "holed", "tool_pose", 0.05)) == 2
    # record_demos fails such a pass (and so retries it), saying where it lost what.
    assert _checked(str(tmp_path / "whole"), "demonstrated", 0.2).code == 0
    bad = _checked(str(tmp_path / "holed"), "demonstrated", 0.2)
    assert bad.code == 1 and "lost tool_pose messages (1 gap(s) over 0.2 s: 408 ms at 0.79 s)" in bad.message
    with pytest.raises(MissingTopicError):
        stamp_gaps(tmp_path / "whole", "joint_states")
