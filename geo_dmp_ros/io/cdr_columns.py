"""Chosen fields of many CDR messages of one type, decoded at once into numpy arrays.

Messages of one topic nearly always share one layout (the same frame id, the same joint names):
the bytes that fix the layout (string lengths and contents, sequence counts) are then equal, and
every field sits at the same offset in every message. :func:`decode_columns` groups the messages
by length, takes the layout of one message of a group (a *template*, walked field by field and
checked as rosbags' deserializer checks), finds the messages whose layout bytes equal the
template's (equal bytes, equal layout, equally valid) and reads their fields for all of them at
once from an ``(n, length)`` byte array. What fits no template (big-endian, damaged or
otherwise unusual data) is left to rosbags, one message at a time: it decodes it or raises.

Little-endian CDR (XCDR1) only, as ROS 2 writes it: a 4-byte encapsulation header ``00 01``
and alignment counted from the end of that header; strings are a uint32 length (with the NUL)
and the bytes; sequences a uint32 count, the elements aligned to their size when there are any.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

import numpy as np
from numpy.typing import NDArray

_LE_CDR = b"\x00\x01"
_U32 = struct.Struct("<I")
#: Templates tried per message length before the rest is left to rosbags (a topic whose every
#: message has another layout would otherwise cost one pass over the group per message).
_MAX_TEMPLATES = 16

#: Fields :func:`decode_columns` reads per type: name -> (dtype, shape of one message's value).
FIELDS: dict[str, dict[str, tuple[str, tuple[int, ...]]]] = {
    "geometry_msgs/msg/PoseStamped": {
        "stamp": ("int64", ()), "frame_id": ("object", ()), "position": ("float64", (3,)),
        "orientation": ("float64", (4,)),
    },
    "geometry_msgs/msg/WrenchStamped": {
        "stamp": ("int64", ()), "frame_id": ("object", ()), "force": ("float64", (3,)), "torque": ("float64", (3,)),
    },
    "rosgraph_msgs/msg/Clock": {"clock": ("int64", ())},
    "sensor_msgs/msg/JointState": {"stamp": ("int64", ()), "frame_id": ("object", ()), "position": ("float64", (-1,))},
}


@dataclass
class _Layout:
    """Where one message's fields are (byte offsets into the message, header included)."""

    offsets: dict[str, int] = field(default_factory=dict)
    #: (offset, length) spans whose bytes fix the layout: equal bytes there, equal layout.
    fixed: list[tuple[int, int]] = field(default_factory=lambda: [(0, 2)])
    frame_id: str = ""
    joints: int = 0


class _Unusual(Exception):
    """The message is not one the fast path reads: rosbags decides (decodes it or raises)."""


class _Walker:
    """Steps through one little-endian CDR message, noting offsets and layout bytes, and
    refusing (:class:`_Unusual`) what rosbags would refuse: fields beyond the end, strings
    without their NUL or not UTF-8, more than 3 bytes left over."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 4
        self.layout = _Layout()

    def skip(self, size: int, align: int) -> int:
        """Skip a field of ``size`` bytes aligned to ``align``; its offset."""
        self.pos += -(self.pos - 4) % align
        start = self.pos
        self.pos += size
        if self.pos > len(self.data):
            raise _Unusual
        return start

    def count(self, element: int = 0) -> int:
        """A uint32 length or count (part of the layout), of elements of at least ``element`` bytes."""
        start = self.skip(4, 4)
        self.layout.fixed.append((start, 4))
        n = _U32.unpack_from(self.data, start)[0]
        if self.pos + n * element > len(self.data):
            raise _Unusual
        return n

    def string(self) -> str:
        n = self.count(1)
        if n < 1 or self.data[self.pos + n - 1] != 0:
            raise _Unusual
        self.layout.fixed.append((self.pos, n))
        start, self.pos = self.pos, self.pos + n
        try:
            return self.data[start:start + n - 1].decode("utf-8")
        except UnicodeDecodeError:
            raise _Unusual from None

    def header(self) -> None:
        self.layout.offsets["stamp"] = self.skip(8, 4)
        self.layout.frame_id = self.string()

    def doubles(self) -> tuple[int, int]:
        """A sequence of float64: (offset of the first, count)."""
        n = self.count(8)
        return (self.skip(8 * n, 8) if n else self.pos), n

    def end(self) -> _Layout:
        """The layout, if the message ends here (up to 3 bytes of padding after)."""
        if not self.pos <= len(self.data) <= self.pos + 3:
            raise _Unusual
        return self.layout


def _layout(msgtype: str, data: bytes) -> _Layout | None:
    """The layout of one message, or None when rosbags has to decide (not little-endian CDR,
    or damaged)."""
    if data[:2] != _LE_CDR:
        return None
    w = _Walker(data)
    off = w.layout.offsets
    try:
        if msgtype == "geometry_msgs/msg/PoseStamped":
            w.header()
            off["position"] = w.skip(24, 8)
            off["orientation"] = w.skip(32, 8)
        elif msgtype == "geometry_msgs/msg/WrenchStamped":
            w.header()
            off["force"] = w.skip(24, 8)
            off["torque"] = w.skip(24, 8)
        elif msgtype == "rosgraph_msgs/msg/Clock":
            off["clock"] = w.skip(8, 4)
        else:
            assert msgtype == "sensor_msgs/msg/JointState", msgtype
            w.header()
            for _ in range(w.count(5)):  # names
                w.string()
            off["position"], w.layout.joints = w.doubles()
            w.doubles()  # velocity
            w.doubles()  # effort
        return w.end()
    except _Unusual:
        return None


def _stamp_ns(rows: NDArray[np.uint8], at: int) -> NDArray[np.int64]:
    """builtin_interfaces/Time (int32 sec, uint32 nanosec) at byte ``at`` of every row, in ns."""
    sec = np.ascontiguousarray(rows[:, at:at + 4]).view("<i4")[:, 0].astype(np.int64)
    nsec = np.ascontiguousarray(rows[:, at + 4:at + 8]).view("<u4")[:, 0].astype(np.int64)
    return sec * 1_000_000_000 + nsec


def _doubles(rows: NDArray[np.uint8], at: int, n: int) -> NDArray[np.float64]:
    """``n`` float64 from byte ``at`` of every row: shape (rows, n)."""
    return np.ascontiguousarray(rows[:, at:at + 8 * n]).view("<f8")


def _from_message(msgtype: str, name: str, msg: Any) -> Any:
    """One field of a message rosbags decoded, as :func:`decode_columns` gives it."""
    if name == "stamp":
        return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    if name == "clock":
        return int(msg.clock.sec) * 1_000_000_000 + int(msg.clock.nanosec)
    if name == "frame_id":
        return msg.header.frame_id
    if msgtype == "sensor_msgs/msg/JointState":
        return np.asarray(msg.position, dtype=np.float64)
    if name in ("force", "torque"):
        v = getattr(msg.wrench, name)
        return [v.x, v.y, v.z]
    v = getattr(msg.pose, name)
    return [v.x, v.y, v.z] if name == "position" else [v.w, v.x, v.y, v.z]  # ROS xyzw -> wxyz


def check_fields(msgtype: str, fields: Iterable[str] | None) -> tuple[str, ...]:
    """The fields to decode (all the type has when ``fields`` is None).

    Raises
    ------
    ValueError
        If the type has no columnar decoder or lacks a field.
    """
    have = FIELDS.get(msgtype)
    if have is None:
        raise ValueError(f"no columnar decoder for {msgtype} (only {', '.join(sorted(FIELDS))})")
    names = tuple(have) if fields is None else tuple(fields)
    bad = [f for f in names if f not in have]
    if bad:
        raise ValueError(f"{msgtype} has no column {', '.join(bad)} (columns: {', '.join(have)})")
    return names


def decode_columns(
    msgtype: str,
    buffer: bytes,
    start: NDArray[np.int64],
    size: NDArray[np.int64],
    fields: Iterable[str] | None,
    deserialize: Callable[[int], Any],
) -> dict[str, NDArray[Any]]:
    """Decode fields of many serialized messages of one type into arrays.

    Parameters
    ----------
    msgtype : str
        One of :data:`FIELDS`' types.
    buffer : bytes
        Where the CDR-serialized messages (encapsulation header included) lie.
    start, size : ndarray of int64, shape (N,)
        Message ``i`` is ``buffer[start[i]:start[i] + size[i]]``.
    fields : iterable of str, optional
        Which of the type's fields (:data:`FIELDS`); default all.
    deserialize : callable
        ``deserialize(i)`` decodes message ``i`` with rosbags (or raises for damaged data):
        used on the messages that fit no layout.

    Returns
    -------
    dict of str to ndarray
        Per field, row ``i`` from message ``i``: ``stamp``, ``clock`` (N,) int64 nanoseconds
        (``sec * 10**9 + nanosec``); ``frame_id`` (N,) object (str); ``position`` (N, 3) m and
        ``orientation`` (N, 4) (w, x, y, z: reordered from ROS's x, y, z, w) of a pose;
        ``force`` (N, 3) N and ``torque`` (N, 3) N m of a wrench; ``position`` (N, J) of a
        JointState (rad or m, in the message's joint order; the names are not compared).

    Raises
    ------
    ValueError
        If the type or a field is unknown, or a JointState topic's joint count varies; and
        whatever ``deserialize`` raises for a damaged message.
    """
    names = check_fields(msgtype, fields)
    n = len(start)
    layouts: list[_Layout] = []
    which = np.full(n, -1, dtype=np.int64)  # the layout of each message, -1: rosbags decodes it
    groups: list[tuple[NDArray[np.int64], NDArray[np.uint8]]] = []
    for length in np.unique(size).tolist():
        idx = np.flatnonzero(size == length)
        rows = np.frombuffer(b"".join([buffer[a:a + length] for a in start[idx].tolist()]),
                             dtype=np.uint8).reshape(len(idx), length)
        open_ = np.arange(len(idx))
        for _ in range(_MAX_TEMPLATES):
            if not len(open_):
                break
            first = int(start[idx[open_[0]]])
            layout = _layout(msgtype, buffer[first:first + length])
            if layout is None:  # big-endian or damaged: leave it to rosbags
                open_ = open_[1:]
                continue
            cols = np.concatenate([np.arange(a, a + k) for a, k in layout.fixed])
            same = np.all(rows[open_[:, None], cols] == rows[open_[0], cols], axis=1)
            which[idx[open_[same]]] = len(layouts)
            layouts.append(layout)
            groups.append((idx[open_[same]], rows[open_[same]]))
            open_ = open_[~same]
    slow = np.flatnonzero(which < 0)
    slow_msgs = [deserialize(int(i)) for i in slow]
    width = 3  # values per row of a vector field (a JointState's: its joint count)
    if msgtype == "sensor_msgs/msg/JointState" and "position" in names:
        joints = {layout.joints for layout in layouts} | {len(m.position) for m in slow_msgs}
        if len(joints) > 1:
            raise ValueError(f"{msgtype}: the joint count varies ({sorted(joints)}), the positions do not stack")
        width = joints.pop() if joints else 0

    out: dict[str, NDArray[Any]] = {}
    for name in names:
        dtype, shape = FIELDS[msgtype][name]
        out[name] = np.empty((n, *(width if s < 0 else s for s in shape)), dtype=dtype)
    for layout, (sel, rows) in zip(layouts, groups):
        for name in names:
            at = layout.offsets.get(name, 0)
            if name == "frame_id":
                out[name][sel] = layout.frame_id
            elif name in ("stamp", "clock"):
                out[name][sel] = _stamp_ns(rows, at)
            elif name == "orientation":
                out[name][sel] = _doubles(rows, at, 4)[:, [3, 0, 1, 2]]  # ROS xyzw -> wxyz
            else:
                out[name][sel] = _doubles(rows, at, width)
    for i, msg in zip(slow, slow_msgs):
        for name in names:
            out[name][i] = _from_message(msgtype, name, msg)
    return out
