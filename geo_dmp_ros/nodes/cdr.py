"""The cell's 1 kHz messages on the wire: CDR bytes packed and read with ``struct``.

rclpy turns a message object into its C form on every ``publish`` and back on every take
(60-90 us of Python for a PoseStamped here); a ``bytes`` payload goes to the middleware as it
is (``Publisher.publish`` accepts serialized messages) and a raw take hands the bytes over.
Packing the few fields the cell uses with ``struct`` costs a few microseconds, so the 1 kHz
streams (``joint_states``, ``ft_sensor/wrench``, ``grind/desired_pose``,
``grind/desired_wrench``) are published and read this way, and the nodes decode only the
fields they use.

The format is plain little-endian CDR (XCDR1, the encapsulation every ROS 2 middleware
writes): a 4-byte encapsulation header, then the fields in order, each primitive aligned to
its size counted from the end of that header; strings are a uint32 length that includes the
terminating NUL, then the bytes; sequences are a uint32 count, then the elements.
``test/test_cdr.py`` checks every function against rclpy's own ``serialize_message`` and
``deserialize_message``.
"""
from __future__ import annotations

import struct
from typing import Sequence

#: CDR little-endian encapsulation (representation id 0x0001, options 0).
ENCAPSULATION = b"\x00\x01\x00\x00"

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_F64X6 = struct.Struct("<6d")
_F64X7 = struct.Struct("<7d")
_FLOAT64 = struct.Struct("<d")

Stamp = tuple[int, int]  # (sec, nanosec)


def _pad(offset: int, align: int) -> int:
    """Bytes of padding before a field of ``align`` bytes at payload ``offset``."""
    return -offset % align


def _string(text: str) -> bytes:
    raw = text.encode()
    return _U32.pack(len(raw) + 1) + raw + b"\x00"


def _header(sec: int, nanosec: int, frame_id: str) -> bytes:
    return _STAMP.pack(sec, nanosec) + _string(frame_id)


def _align8(body: bytes) -> bytes:
    return body + b"\x00" * _pad(len(body), 8)


# -- writers ------------------------------------------------------------------------------------

class PoseWriter:
    """``geometry_msgs/PoseStamped`` bytes for one frame: the header's frame is packed once.

    Parameters
    ----------
    frame_id : str
        Header frame of every message.
    """

    def __init__(self, frame_id: str) -> None:
        head = _STAMP.size + len(_string(frame_id))
        self._frame = _string(frame_id) + b"\x00" * _pad(head, 8)
        self._body = struct.Struct(f"<iI{len(self._frame)}s7d")

    def pack(self, sec: int, nanosec: int, p: Sequence[float], q_xyzw: Sequence[float]) -> bytes:
        """Serialized PoseStamped: position ``p`` (3,) m, orientation ``q_xyzw`` (4,) as in ROS."""
        return ENCAPSULATION + self._body.pack(sec, nanosec, self._frame, p[0], p[1], p[2],
                                               q_xyzw[0], q_xyzw[1], q_xyzw[2], q_xyzw[3])


class WrenchWriter:
    """``geometry_msgs/WrenchStamped`` bytes for one frame."""

    def __init__(self, frame_id: str) -> None:
        head = _STAMP.size + len(_string(frame_id))
        self._frame = _string(frame_id) + b"\x00" * _pad(head, 8)
        self._body = struct.Struct(f"<iI{len(self._frame)}s6d")

    def pack(self, sec: int, nanosec: int, w: Sequence[float]) -> bytes:
        """Serialized WrenchStamped: ``w`` (6,) = force (N) then torque (N m)."""
        return ENCAPSULATION + self._body.pack(sec, nanosec, self._frame, w[0], w[1], w[2], w[3], w[4], w[5])


class JointStateWriter:
    """``sensor_msgs/JointState`` bytes for fixed joint names (and frame), 7 joints.

    ``velocity`` and ``effort`` are either 7 values each or both left out (empty sequences),
    as a command carries positions only.
    """

    def __init__(self, names: Sequence[str], frame_id: str = "") -> None:
        if len(names) != 7:
            raise ValueError(f"JointStateWriter packs 7 joints, got {len(names)} names")
        head = _STAMP.pack(0, 0) + _string(frame_id)
        head += b"\x00" * _pad(len(head), 4) + _U32.pack(len(names))
        for n in names:
            head += b"\x00" * _pad(len(head), 4) + _string(n)
        head += b"\x00" * _pad(len(head), 4)
        # After the stamp: frame, names, then position's count and the padding to its doubles.
        count_at = len(head)
        fixed = head[_STAMP.size:] + _U32.pack(7) + b"\x00" * _pad(count_at + 4, 8)
        self._fixed = fixed
        # Three sequences of 7 doubles: each count (4 bytes) then 4 bytes of padding, aligned.
        self._full = struct.Struct(f"<iI{len(fixed)}s7dI4x7dI4x7d")
        self._positions = struct.Struct(f"<iI{len(fixed)}s7dII")

    def pack(self, sec: int, nanosec: int, position: Sequence[float],
             velocity: Sequence[float] | None = None, effort: Sequence[float] | None = None) -> bytes:
        """Serialized JointState: 7 positions (rad), and 7 velocities (rad/s) and efforts (N m)
        or none."""
        if velocity is None or effort is None:
            return ENCAPSULATION + self._positions.pack(sec, nanosec, self._fixed, *position, 0, 0)
        return ENCAPSULATION + self._full.pack(sec, nanosec, self._fixed, *position, 7, *velocity, 7, *effort)


def empty_joint_state(sec: int, nanosec: int) -> bytes:
    """Serialized JointState with a stamp and nothing else (no frame, names or values)."""
    return ENCAPSULATION + _STAMP.pack(sec, nanosec) + _string("") + b"\x00" * 3 + struct.pack("<4I", 0, 0, 0, 0)


def clock_bytes(sec: int, nanosec: int) -> bytes:
    """Serialized ``rosgraph_msgs/Clock``."""
    return ENCAPSULATION + _STAMP.pack(sec, nanosec)


# -- readers ------------------------------------------------------------------------------------

def _read_header(data: bytes) -> tuple[int, int, str, int]:
    """(sec, nanosec, frame_id, payload offset after the header)."""
    if len(data) < 16 or data[1] != 1:
        raise ValueError("not a little-endian CDR message" if len(data) >= 16 else
                         f"message of {len(data)} bytes is too short")
    sec, nanosec = _STAMP.unpack_from(data, 4)
    (n,) = _U32.unpack_from(data, 12)
    end = 16 + n
    if n < 1 or end > len(data):
        raise ValueError("malformed header frame_id")
    return sec, nanosec, data[16:end - 1].decode(errors="replace"), end - 4


def _read_stamped_doubles(data: bytes, what: str, values: struct.Struct) -> tuple[int, int, str, tuple[float, ...]]:
    """(sec, nanosec, frame_id, doubles) of a stamped message whose body is ``values``."""
    sec, nanosec, frame, off = _read_header(data)
    off += _pad(off, 8)
    if 4 + off + values.size > len(data):
        raise ValueError(f"{what} of {len(data)} bytes is too short")
    return sec, nanosec, frame, values.unpack_from(data, 4 + off)


def read_pose(data: bytes) -> tuple[int, int, str, tuple[float, ...]]:
    """(sec, nanosec, frame_id, (px, py, pz, qx, qy, qz, qw)) of a serialized PoseStamped."""
    return _read_stamped_doubles(data, "PoseStamped", _F64X7)


def read_wrench(data: bytes) -> tuple[int, int, str, tuple[float, ...]]:
    """(sec, nanosec, frame_id, (fx, fy, fz, tx, ty, tz)) of a serialized WrenchStamped."""
    return _read_stamped_doubles(data, "WrenchStamped", _F64X6)


def read_joint_state(data: bytes) -> tuple[int, int, list[str], tuple[float, ...], tuple[float, ...]]:
    """(sec, nanosec, names, positions, velocities) of a serialized JointState (efforts are
    not read: nothing in the cell uses them on the way in)."""
    return _parse_joint_state(data)[0]


def _parse_joint_state(data: bytes) -> tuple[tuple[int, int, list[str], tuple[float, ...], tuple[float, ...]],
                                            tuple[int, int, int]]:
    """:func:`read_joint_state`'s fields, and where the values are: the byte offsets in
    ``data`` of the first position, of the velocity count and of the first velocity."""
    sec, nanosec, _frame, off = _read_header(data)
    size = len(data)

    def u32(at: int) -> tuple[int, int]:
        at += _pad(at, 4)
        if 4 + at + 4 > size:
            raise ValueError("JointState is truncated")
        return _U32.unpack_from(data, 4 + at)[0], at + 4

    n, off = u32(off)
    names = []
    for _ in range(n):
        length, off = u32(off)
        if 4 + off + length > size or length < 1:
            raise ValueError("JointState name is malformed")
        names.append(data[4 + off:4 + off + length - 1].decode(errors="replace"))
        off += length
    seqs, starts = [], []
    for _ in range(2):
        count, off = u32(off)
        starts.append(off)  # the count's byte offset in data: payload offset off - 4, plus the header's 4
        if count:
            off += _pad(off, 8)
        if 4 + off + 8 * count > size:
            raise ValueError("JointState is truncated")
        starts.append(4 + off)
        seqs.append(struct.unpack_from(f"<{count}d", data, 4 + off))
        off += 8 * count
    return (sec, nanosec, names, seqs[0], seqs[1]), (starts[1], starts[2], starts[3])


class JointStateReader:
    """:func:`read_joint_state` for one driver's stream, its layout remembered.

    A driver's joint states differ only in their stamps and values. A message of the last
    parsed one's size whose bytes from the frame through the position count, and whose
    velocity count, equal that one's is read with two precompiled unpacks, and its ``names``
    is the same list object (callers must not change it); anything else is parsed in full and
    its layout remembered. About 1 us against 9 us per message (offline, this machine).
    """

    def __init__(self) -> None:
        self._size = -1
        self._prefix = b""  # bytes 12 (after the stamp) up to the first position
        self._names: list[str] = []
        self._vel_count_at = 0
        self._vel_count = b""
        self._positions = struct.Struct("<0d")
        self._velocities = struct.Struct("<0d")
        self._velocities_at = 0

    def __call__(self, data: bytes) -> tuple[int, int, list[str], tuple[float, ...], tuple[float, ...]]:
        """(sec, nanosec, names, positions, velocities), as :func:`read_joint_state`."""
        at = 12 + len(self._prefix)
        vc = self._vel_count_at
        if (len(data) == self._size and data[12:at] == self._prefix
                and data[vc:vc + 4] == self._vel_count):
            sec, nanosec = _STAMP.unpack_from(data, 4)
            return (sec, nanosec, self._names, self._positions.unpack_from(data, at),
                    self._velocities.unpack_from(data, self._velocities_at))
        fields, (pos_at, vel_count_at, vel_at) = _parse_joint_state(data)
        self._size, self._names = len(data), fields[2]
        self._prefix = bytes(data[12:pos_at])
        self._vel_count_at, self._vel_count = vel_count_at, bytes(data[vel_count_at:vel_count_at + 4])
        self._positions = struct.Struct(f"<{len(fields[3])}d")
        self._velocities = struct.Struct(f"<{len(fields[4])}d")
        self._velocities_at = vel_at
        return fields


def read_clock(data: bytes) -> tuple[int, int]:
    """(sec, nanosec) of a serialized rosgraph_msgs/Clock."""
    if len(data) < 12:
        raise ValueError(f"Clock of {len(data)} bytes is too short")
    return _STAMP.unpack_from(data, 4)


def read_float64(data: bytes) -> float:
    """The value of a serialized std_msgs/Float64."""
    if len(data) < 12:
        raise ValueError(f"Float64 of {len(data)} bytes is too short")
    return _FLOAT64.unpack_from(data, 4)[0]


__all__ = ["ENCAPSULATION", "JointStateReader", "JointStateWriter", "PoseWriter", "WrenchWriter", "clock_bytes", "empty_joint_state", "read_clock",
           "read_float64", "read_joint_state", "read_pose", "read_wrench"]
