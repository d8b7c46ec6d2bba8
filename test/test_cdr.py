"""The struct CDR codecs against rclpy's own serialization: what we pack, rclpy reads back as the
same message; what rclpy packs, we read back field for field. Bytes are not compared: rclpy
leaves its alignment padding uninitialized and its buffer longer than the message."""
from __future__ import annotations

import math

import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from geo_dmp_ros.nodes import cdr

NAMES = [f"iiwa_joint_{i}" for i in range(1, 8)]


def same(data: bytes, msg) -> bool:
    """rclpy reads ``data`` as ``msg``."""
    return deserialize_message(data, type(msg)) == msg


@pytest.mark.parametrize("frame", ["world", "", "a_frame_name_of_odd_length"])
def test_pose_bytes_match_rclpy(frame: str) -> None:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1765000000, 123456789
    p, q = (0.61, -0.02, 0.2345), (0.1, -0.2, 0.3, math.sqrt(1 - 0.14))
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = p
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = q
    data = cdr.PoseWriter(frame).pack(1765000000, 123456789, p, q)
    assert same(data, msg)
    assert cdr.read_pose(serialize_message(msg)) == (1765000000, 123456789, frame, (*p, *q))


@pytest.mark.parametrize("frame", ["ft_sensor", "tool", "tool_disc_tcp"])
def test_wrench_bytes_match_rclpy(frame: str) -> None:
    w = (1.5, -2.25, -30.125, 0.01, -0.02, 0.003)
    msg = WrenchStamped()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = 7, 999
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = w
    assert same(cdr.WrenchWriter(frame).pack(7, 999, w), msg)
    assert cdr.read_wrench(serialize_message(msg)) == (7, 999, frame, w)


@pytest.mark.parametrize("frame", ["", "base"])
def test_joint_state_bytes_match_rclpy(frame: str) -> None:
    pos = tuple(0.1 * i for i in range(7))
    vel = tuple(-0.01 * i for i in range(7))
    eff = tuple(3.0 + i for i in range(7))
    full = JointState(name=NAMES, position=list(pos), velocity=list(vel), effort=list(eff))
    full.header.frame_id = frame
    full.header.stamp.sec, full.header.stamp.nanosec = 12, 34
    writer = cdr.JointStateWriter(NAMES, frame)
    assert same(writer.pack(12, 34, pos, vel, eff), full)
    only = JointState(name=NAMES, position=list(pos))
    only.header.frame_id = frame
    only.header.stamp.sec, only.header.stamp.nanosec = 12, 34
    assert same(writer.pack(12, 34, pos), only)
    assert cdr.read_joint_state(serialize_message(full)) == (12, 34, NAMES, pos, vel)
    assert cdr.read_joint_state(serialize_message(only)) == (12, 34, NAMES, pos, ())


def test_joint_state_reader_takes_any_names_and_lengths() -> None:
    # A driver's message: other names, other order, no velocities; a bad one: fewer positions.
    msg = JointState(name=["b", "a_long_name"], position=[1.0, 2.0], velocity=[], effort=[5.0])
    assert cdr.read_joint_state(serialize_message(msg)) == (0, 0, ["b", "a_long_name"], (1.0, 2.0), ())


def test_joint_state_reader_remembers_a_layout_and_follows_a_new_one() -> None:
    reader = cdr.JointStateReader()
    pos, vel, eff = tuple(0.1 * i for i in range(7)), tuple(-0.2 * i for i in range(7)), tuple(range(7))
    writer = cdr.JointStateWriter(NAMES)
    first = reader(writer.pack(1, 2, pos, vel, [float(e) for e in eff]))
    assert first == (1, 2, NAMES, pos, vel)
    # The same layout: other stamp and values, read through the remembered layout (same names list).
    pos2 = tuple(-v for v in pos)
    again = reader(writer.pack(3, 4, pos2, vel, [0.0] * 7))
    assert again == (3, 4, NAMES, pos2, vel) and again[2] is first[2]
    # Same size and names, the velocities moved into the efforts: the velocity count tells.
    swapped = JointState(name=NAMES, position=list(pos), velocity=[], effort=list(vel) + [0.0] * 7)
    swapped.header.stamp.sec = 5
    data = cdr.JointStateWriter(NAMES).pack(5, 0, pos, vel, [0.0] * 7)
    other = serialize_message(swapped)[:len(data)]
    assert len(other) == len(data)
    assert reader(other) == cdr.read_joint_state(other) == (5, 0, NAMES, pos, ())
    # Other names, a frame, fewer joints, empty: each parsed in full, then remembered.
    msg = JointState(name=["b", "a_long_name"], position=[1.0, 2.0], velocity=[3.0, 4.0])
    msg.header.frame_id = "base"
    for _ in range(2):  # parsed, then read through its layout
        assert reader(serialize_message(msg)) == (0, 0, ["b", "a_long_name"], (1.0, 2.0), (3.0, 4.0))
    assert reader(cdr.empty_joint_state(7, 8)) == (7, 8, [], (), ())
    assert reader(writer.pack(9, 9, pos)) == (9, 9, NAMES, pos, ())
    with pytest.raises(ValueError):
        reader(writer.pack(0, 0, pos)[:-5] + b"\x07\x00")
    assert reader(writer.pack(9, 10, pos2)) == (9, 10, NAMES, pos2, ())  # the layout survived


def test_empty_joint_state() -> None:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 5, 8_000_000
    assert same(cdr.empty_joint_state(5, 8_000_000), msg)
    assert cdr.read_joint_state(cdr.empty_joint_state(5, 8_000_000)) == (5, 8_000_000, [], (), ())


def test_clock_and_truncated_input() -> None:
    c = Clock()
    c.clock.sec, c.clock.nanosec = 3, 500
    assert same(cdr.clock_bytes(3, 500), c)
    assert cdr.read_clock(serialize_message(c)) == (3, 500)
    data = serialize_message(PoseStamped())
    for cut in (3, 15, len(data) - 1):
        with pytest.raises(ValueError):
            cdr.read_pose(data[:cut])
    with pytest.raises(ValueError):
        cdr.read_joint_state(cdr.JointStateWriter(NAMES).pack(0, 0, [0.0] * 7)[:-5] + b"\x07\x00")


def test_float64_read_back_from_rclpy() -> None:
    from std_msgs.msg import Float64

    assert cdr.read_float64(serialize_message(Float64(data=0.987))) == 0.987
    with pytest.raises(ValueError, match="too short"):
        cdr.read_float64(serialize_message(Float64(data=1.0))[:8])
