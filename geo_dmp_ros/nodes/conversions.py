"""ROS message <-> numpy conversions: the ONLY module that knows ROS's xyzw quaternion order.

Inside the package quaternions are (w, x, y, z); geometry_msgs/Quaternion is (x, y, z, w).
Wrench conventions (see README, "The robot cell"):

- ``ft_sensor/wrench`` carries the wrench the *environment exerts on the tool*, in the sensor
  frame (z along the tool, into the part). The tool presses along +z, so the environment
  pushes back along -z: the measured normal force is ``fn = -force.z``.
- ``grind/desired_wrench`` carries the *desired* wrench in the tool frame with
  ``force.z = fn_d``, the normal force the tool should press with (positive).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped, Wrench, WrenchStamped
from numpy.typing import ArrayLike, NDArray
from sensor_msgs.msg import JointState

Array = NDArray[np.float64]


# -- time -------------------------------------------------------------------------------------
def stamp_from_ns(ns: int, msg: Time | None = None) -> Time:
    """builtin_interfaces/Time from integer nanoseconds."""
    out = Time() if msg is None else msg
    out.sec, out.nanosec = int(ns // 1_000_000_000), int(ns % 1_000_000_000)
    return out


def stamp_to_sec(stamp: Time) -> float:
    """Seconds (float) of a builtin_interfaces/Time."""
    return stamp.sec + 1e-9 * stamp.nanosec


def stamp_to_ns(stamp: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time (exact, unlike :func:`stamp_to_sec`)."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


# -- poses ------------------------------------------------------------------------------------
def pose_to_msg(p: ArrayLike, q_wxyz: ArrayLike, msg: Pose | None = None) -> Pose:
    """geometry_msgs/Pose from position (3,) m and quaternion (4,) wxyz."""
    out = Pose() if msg is None else msg
    pp = np.asarray(p, float)
    qq = np.asarray(q_wxyz, float)
    out.position.x, out.position.y, out.position.z = float(pp[0]), float(pp[1]), float(pp[2])
    o = out.orientation
    o.w, o.x, o.y, o.z = float(qq[0]), float(qq[1]), float(qq[2]), float(qq[3])
    return out


def pose_from_msg(msg: Pose) -> tuple[Array, Array]:
    """(position (3,) m, quaternion (4,) wxyz) from a geometry_msgs/Pose (not validated:
    use core.quaternion.as_quaternions on the result at the boundary)."""
    o = msg.orientation
    return (np.array([msg.position.x, msg.position.y, msg.position.z]),
            np.array([o.w, o.x, o.y, o.z]))


def pose_stamped(p: ArrayLike, q_wxyz: ArrayLike, frame_id: str, stamp: Time,
                 msg: PoseStamped | None = None) -> PoseStamped:
    """geometry_msgs/PoseStamped from position, wxyz quaternion, frame and stamp."""
    out = PoseStamped() if msg is None else msg
    out.header.frame_id = frame_id
    out.header.stamp = stamp
    pose_to_msg(p, q_wxyz, out.pose)
    return out


def pose_tuples_from_msg(msg: Pose) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """((x, y, z) m, (w, x, y, z)) as plain float tuples, for high-rate paths (not validated)."""
    pp, o = msg.position, msg.orientation
    return (pp.x, pp.y, pp.z), (o.w, o.x, o.y, o.z)


def set_pose_from_row(msg: Pose, row: Sequence[float]) -> Pose:
    """Fill a geometry_msgs/Pose from a row (px, py, pz, qw, qx, qy, qz, ...) of floats, without
    numpy: the 1 kHz stepper's set-point rows (:meth:`SynchronizedSkill.fast_step`)."""
    pp, o = msg.position, msg.orientation
    pp.x, pp.y, pp.z = row[0], row[1], row[2]
    o.w, o.x, o.y, o.z = row[3], row[4], row[5], row[6]
    return msg


# -- wrenches ---------------------------------------------------------------------------------
def wrench_to_msg(force: ArrayLike, torque: ArrayLike, msg: Wrench | None = None) -> Wrench:
    """geometry_msgs/Wrench from force (3,) N and torque (3,) N m."""
    out = Wrench() if msg is None else msg
    f = np.asarray(force, float)
    t = np.asarray(torque, float)
    out.force.x, out.force.y, out.force.z = float(f[0]), float(f[1]), float(f[2])
    out.torque.x, out.torque.y, out.torque.z = float(t[0]), float(t[1]), float(t[2])
    return out


def wrench_from_msg(msg: Wrench) -> Array:
    """(6,) array [fx, fy, fz, tx, ty, tz] from a geometry_msgs/Wrench."""
    f, t = msg.force, msg.torque
    return np.array([f.x, f.y, f.z, t.x, t.y, t.z])


def wrench_stamped(wrench6: ArrayLike, frame_id: str, stamp: Time,
                   msg: WrenchStamped | None = None) -> WrenchStamped:
    """geometry_msgs/WrenchStamped from a (6,) wrench [force, torque]."""
    out = WrenchStamped() if msg is None else msg
    w = np.asarray(wrench6, float)
    out.header.frame_id = frame_id
    out.header.stamp = stamp
    wrench_to_msg(w[:3], w[3:], out.wrench)
    return out


def measured_normal_force(msg: Wrench) -> float:
    """Normal force fn (N) from a measured wrench (environment on tool, tool/sensor frame):
    the environment pushes back along -z_tool, so fn = -force.z (positive in contact)."""
    return -float(msg.force.z)


def desired_normal_force(msg: Wrench) -> float:
    """Desired normal force fn_d (N) from ``grind/desired_wrench``: force.z, positive = press."""
    return float(msg.force.z)


def desired_wrench(fn: float, msg: Wrench | None = None) -> Wrench:
    """The ``grind/desired_wrench`` payload for a desired normal force fn (N)."""
    return wrench_to_msg([0.0, 0.0, fn], [0.0, 0.0, 0.0], msg)


# -- joints -----------------------------------------------------------------------------------
def joint_state(names: Sequence[str], position: ArrayLike, stamp: Time,
                velocity: ArrayLike | None = None, effort: ArrayLike | None = None,
                msg: JointState | None = None) -> JointState:
    """sensor_msgs/JointState with positions (rad), optional velocities (rad/s), efforts (N m)."""
    out = JointState() if msg is None else msg
    out.header.stamp = stamp
    out.name = list(names)
    out.position = np.asarray(position, float).tolist()
    out.velocity = [] if velocity is None else np.asarray(velocity, float).tolist()
    out.effort = [] if effort is None else np.asarray(effort, float).tolist()
    return out


def joint_positions(msg: JointState, names: Sequence[str]) -> Array:
    """Positions (len(names),) rad in the order of ``names`` (see :func:`ordered_positions`)."""
    return ordered_positions(msg.name, msg.position, names)


def ordered_positions(msg_names: Sequence[str], position: Sequence[float], names: Sequence[str]) -> Array:
    """Positions (len(names),) rad in the order of ``names``, from a joint state's names and
    positions.

    An unnamed message must have exactly len(names) positions (taken in order).

    Raises
    ------
    ValueError
        If a joint is missing, the sizes disagree, or a value is not finite.
    """
    pos = np.asarray(position, float)
    if len(msg_names) == 0:
        if pos.shape != (len(names),):
            raise ValueError(f"joint state without names has {pos.size} positions, expected {len(names)}")
        out = pos
    else:
        if len(msg_names) != pos.size:
            raise ValueError(f"joint state has {len(msg_names)} names but {pos.size} positions")
        if list(msg_names) == list(names):
            out = pos
        else:
            index = {n: i for i, n in enumerate(msg_names)}
            missing = [n for n in names if n not in index]
            if missing:
                raise ValueError(f"joint state lacks joints {missing}")
            out = pos[[index[n] for n in names]]
    if not np.isfinite(out).all():
        raise ValueError("joint state contains NaN or inf")
    return out
