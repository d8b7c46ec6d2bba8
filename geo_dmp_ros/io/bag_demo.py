"""Demonstrations in bags: tool poses (PoseStamped) and the F/T sensor's wrench (WrenchStamped).

:func:`read_demo_bag` turns a recorded bag into a :class:`Demonstration`;
:func:`write_demo_bag` writes one as synthetic messages (no ROS needed), so tests and the
shipped sample bags can be produced offline.

Conventions (DESIGN.md topic contract): ``tool_pose`` is the tool centre point in the world
frame; ``ft_sensor/wrench`` is the force the environment exerts on the tool, in the tool frame,
so the normal force the tool presses with is ``fn = -force.z``. ROS quaternions are (x, y, z, w);
the core's are (w, x, y, z): for bag data the reorder happens when writing here and when reading
in :func:`~geo_dmp_ros.io.bag_reader.read_columns` (its orientations are w, x, y, z), not in
the rclpy-side conversions module (this layer must not import it).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..core.demonstration import Demonstration, stamps_usable
from .bag_reader import BagInfo, open_bag, read_columns
from .bag_writer import BagSummary, BagWriter, default_typestore

POSE_TYPE = "geometry_msgs/msg/PoseStamped"
WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"
#: Epoch of synthetic bags written by :func:`write_demo_bag` (2024-01-01T00:00:00Z), ns.
DEFAULT_START_NS = 1_704_067_200 * 10**9


def read_demo_bag(
    path: str | os.PathLike[str] | BagInfo,
    pose_topic: str = "tool_pose",
    wrench_topic: str = "ft_sensor/wrench",
    time_source: str = "auto",
) -> Demonstration:
    """Read a demonstration from a bag.

    Parameters
    ----------
    path : str, PathLike or BagInfo
        Bag folder or lone ``.mcap`` (see :func:`geo_dmp_ros.io.bag_reader.open_bag`).
    pose_topic : str
        ``geometry_msgs/msg/PoseStamped`` topic of the tool pose, world frame.
    wrench_topic : str
        ``geometry_msgs/msg/WrenchStamped`` topic of the F/T sensor, tool frame.
    time_source : {"auto", "header", "receive"}
        Header stamps, receive (log) times, or header stamps when both topics have them set
        and non-decreasing (``auto``).

    Returns
    -------
    Demonstration
        ``t`` (N,) seconds from the first pose sample (t[0] = 0), ``p`` (N, 3) metres,
        ``q`` (N, 4) unit quaternions (w, x, y, z), ``fn`` (N,) newtons: ``-force.z``
        linearly interpolated onto the pose times. Pose samples are sorted by time and
        repeated stamps keep their first sample; pose samples more than
        :data:`~geo_dmp_ros.core.demonstration.MAX_FORCE_EXTRAPOLATION` outside the wrench's time span are dropped (the
        force there is unknown), those within it take the nearest end value
        (:meth:`Demonstration.from_streams`).

    Raises
    ------
    FileNotFoundError
        If the bag does not exist.
    ValueError
        If the bag is incomplete, corrupt (see ``open_bag``), lacks a topic (the message names
        it), a topic has the wrong type or too few messages, the pose frames are mixed, or the
        samples are invalid (NaN, non-unit quaternions: see ``Demonstration.from_arrays``).
    """
    if time_source not in ("auto", "header", "receive"):
        raise ValueError(f"time_source must be auto, header or receive, got {time_source!r}")
    info = path if isinstance(path, BagInfo) else open_bag(path)
    names = {"pose": info.resolve_topic(pose_topic), "wrench": info.resolve_topic(wrench_topic)}
    for key, want in (("pose", POSE_TYPE), ("wrench", WRENCH_TYPE)):
        got = info.topics[names[key]].msgtype
        if got != want:
            raise ValueError(f"{info.path}: topic {names[key]} is {got}, expected {want}")
    data = read_columns(info, {names["pose"]: ("stamp", "frame_id", "position", "orientation"),
                               names["wrench"]: ("stamp", "force")})
    pose, wr = data[names["pose"]], data[names["wrench"]]
    if len(pose) < 3:
        raise ValueError(f"{info.path}: topic {names['pose']} has {len(pose)} messages (at least 3 needed)")
    if len(wr) < 2:
        raise ValueError(f"{info.path}: topic {names['wrench']} has {len(wr)} messages (at least 2 needed)")
    frames = sorted(set(pose["frame_id"]))
    if len(frames) > 1:
        raise ValueError(f"{info.path}: topic {names['pose']} mixes frames {frames}")

    source = time_source
    if source == "auto":
        # Header stamps are usable when all are set and they never go backwards.
        source = "header" if stamps_usable(pose["stamp"]) and stamps_usable(wr["stamp"]) else "receive"
    t_pose, t_wrench = (pose["stamp"], wr["stamp"]) if source == "header" else (pose.log_time_ns, wr.log_time_ns)
    p, q, fn = pose["position"], pose["orientation"], -wr["force"][:, 2]
    try:
        return Demonstration.from_streams(t_pose, p, q, t_wrench, fn)
    except ValueError as exc:
        raise ValueError(f"{info.path}: {names['pose']} and {names['wrench']} ({source} times): {exc}") from None


def read_demo_passes(path: str | os.PathLike[str] | BagInfo, **kwargs: Any) -> list[Demonstration]:
    """The passes of a recorded bag: :func:`read_demo_bag` (``kwargs`` go to it) cut by
    :meth:`Demonstration.passes`, without the approach, lift-off and travel in the air.

    Raises
    ------
    ValueError
        As :func:`read_demo_bag`, and when the tool never pressed long enough to make a pass.
    """
    try:
        return read_demo_bag(path, **kwargs).passes()
    except ValueError as exc:
        where = path.path if isinstance(path, BagInfo) else path
        raise ValueError(f"{where}: {exc}") from None


def stamp_gaps(path: str | os.PathLike[str] | BagInfo, topic: str = "tool_pose",
               longer_than: float = 0.2) -> list[tuple[float, float]]:
    """Where a recorded topic lost messages: its header stamps jump by more than
    ``longer_than`` (s).

    A lockstep simulation keeps the cell in step, not the recorder: starved of CPU it drops
    best-effort samples (a chamfer recording made while another cell started beside it lost
    0.66 s of ``tool_pose``), and a demonstration with such a hole teaches the skill a jump.

    Parameters
    ----------
    path : str, PathLike or BagInfo
        The bag (see :func:`~geo_dmp_ros.io.bag_reader.open_bag`).
    topic : str
        A stamped topic in it.
    longer_than : float
        The largest step between consecutive stamps that is not a gap, s.

    Returns
    -------
    list of (float, float)
        Each gap's start (s after the topic's first stamp) and length (s), in stamp order;
        empty for a recording without one (or with fewer than two messages).
    """
    stamps = np.sort(read_columns(path, {topic: ["stamp"]})[topic]["stamp"].astype(np.int64))
    if len(stamps) < 2:
        return []
    steps = np.diff(stamps) * 1e-9
    where = np.nonzero(steps > longer_than)[0]
    return [(float((stamps[i] - stamps[0]) * 1e-9), float(steps[i])) for i in where]


def write_demo_bag(
    path: str | os.PathLike[str],
    demo: Demonstration,
    *,
    pose_topic: str = "tool_pose",
    wrench_topic: str = "ft_sensor/wrench",
    start_ns: int = DEFAULT_START_NS,
    frame_id: str = "world",
    tool_frame: str = "tool",
    wrench_rate: float | None = None,
) -> BagSummary:
    """Write a demonstration as a bag of PoseStamped and WrenchStamped messages.

    Parameters
    ----------
    path : str or PathLike
        Bag folder to create (must not exist).
    demo : Demonstration
        Times (s), positions (m), quaternions (w, x, y, z) and normal force (N).
    pose_topic, wrench_topic : str
        Topic names.
    start_ns : int
        Stamp of ``demo.t == 0``, nanoseconds since the epoch; header stamps and log times
        are ``start_ns + t``.
    frame_id, tool_frame : str
        Header frames of the poses and of the wrenches.
    wrench_rate : float, optional
        Write the wrench at this rate (Hz), force linearly interpolated over the demo's time
        span, as a 1 kHz sensor would; default: one wrench per pose sample.

    Returns
    -------
    BagSummary

    Raises
    ------
    FileExistsError
        If ``path`` exists.
    ValueError
        On a non-positive wrench rate or a start time that puts a stamp before the epoch.
    """
    store = default_typestore()
    T = store.types
    t = np.asarray(demo.t, dtype=float)
    stamps = start_ns + np.round(t * 1e9).astype(np.int64)
    if stamps.min() < 0:
        raise ValueError("start_ns + t must not be negative")
    if wrench_rate is None:
        tw, fw, wstamps = t, np.asarray(demo.fn, dtype=float), stamps
    else:
        if not wrench_rate > 0:
            raise ValueError(f"wrench_rate must be > 0 Hz, got {wrench_rate!r}")
        tw = np.arange(t[0], t[-1] + 0.5 / wrench_rate, 1.0 / wrench_rate)
        fw = np.interp(tw, t, demo.fn)
        wstamps = start_ns + np.round(tw * 1e9).astype(np.int64)

    def header(ns: int, frame: str) -> Any:
        return T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](int(ns // 10**9), int(ns % 10**9)), frame)

    Vec = T["geometry_msgs/msg/Vector3"]
    events: list[tuple[int, int, bytes]] = []  # (time, order, data): write in time order
    for k, ns in enumerate(stamps):
        w, x, y, z = (float(v) for v in demo.q[k])
        msg = T[POSE_TYPE](
            header(int(ns), frame_id),
            T["geometry_msgs/msg/Pose"](
                T["geometry_msgs/msg/Point"](*(float(v) for v in demo.p[k])),
                T["geometry_msgs/msg/Quaternion"](x, y, z, w),  # core wxyz -> ROS xyzw
            ),
        )
        events.append((int(ns), 0, store.serialize_cdr(msg, POSE_TYPE)))
    for k, ns in enumerate(wstamps):
        msg = T[WRENCH_TYPE](
            header(int(ns), tool_frame),
            T["geometry_msgs/msg/Wrench"](Vec(0.0, 0.0, -float(fw[k])), Vec(0.0, 0.0, 0.0)),
        )
        events.append((int(ns), 1, store.serialize_cdr(msg, WRENCH_TYPE)))
    events.sort(key=lambda e: (e[0], e[1]))
    with BagWriter(Path(path)) as bag:
        chans = (bag.add_topic(pose_topic, POSE_TYPE), bag.add_topic(wrench_topic, WRENCH_TYPE))
        for seq, (ns, which, data) in enumerate(events):
            bag.write(chans[which], data, ns, ns, seq)
    return bag.close()
