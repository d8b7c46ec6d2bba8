"""How a robot driver names and shapes what it exchanges with the controller: a driver profile.

The cell's own driver (``sim_bridge`` by default) speaks this package's contract: JointState
on ``joint_states`` and ``joint_commands`` with the model's joint names, and the F/T sensor's
wrench on ``ft_sensor/wrench`` in frame ``ft_sensor``, the wrench the environment exerts on
the tool. A real arm's driver speaks its own: lbr_fri_ros2_stack publishes ``lbr_A1`` ...
``lbr_A7`` on ``/lbr/joint_states``, takes 7 positions as std_msgs/Float64MultiArray on
``/lbr/forward_position_controller/commands`` and publishes a wrench estimated from the joint
torques in its flange frame ``lbr_link_ee``. A :class:`DriverProfile` holds that mapping; the
impedance controller converts at its boundary, and ``sim_bridge`` can present the same
profile so the real-arm path runs here.

ROS-free: the nodes read the fields from parameters (``nodes/driver_params.py``; the
shipped profiles are ``config/profiles/*.yaml``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import model as desc

Array = NDArray[np.float64]

#: Command message types a profile can name.
COMMAND_TYPES = ("joint_state", "float64_multi_array")


@dataclass(frozen=True)
class DriverProfile:
    """One driver's names, message shapes and wrench convention.

    Attributes
    ----------
    name : str
        What the profile is called (logs, status).
    joint_states_topic, wrench_topic, command_topic : str
        The driver's topics (relative names are resolved in the node's namespace).
    command_type : {'joint_state', 'float64_multi_array'}
        sensor_msgs/JointState with names, or std_msgs/Float64MultiArray of 7 positions in the
        order of ``joint_names`` (ros2_control's forward position controller).
    joint_names : tuple of 7 str
        The driver's joint names, in the model's chain order (``joint_names[i]`` is the
        driver's name of ``model.JOINT_NAMES[i]``).
    wrench_frame : str
        The frame_id the driver's wrench messages carry.
    wrench_frame_is : str
        The robot model's frame that ``wrench_frame`` is (the same rigid frame under this
        package's name): the transform to the F/T frame comes from the URDF.
    wrench_sign : {1.0, -1.0}
        +1: the message carries the wrench the environment exerts on the tool (this package's
        convention); -1: the wrench the tool exerts on the environment.
    """

    name: str = "default"
    joint_states_topic: str = "joint_states"
    wrench_topic: str = "ft_sensor/wrench"
    command_topic: str = "joint_commands"
    command_type: str = "joint_state"
    joint_names: tuple[str, ...] = desc.JOINT_NAMES
    wrench_frame: str = desc.FT_FRAME
    wrench_frame_is: str = desc.FT_FRAME
    wrench_sign: float = 1.0
    _to_sensor: Array = field(default=None, repr=False, compare=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.command_type not in COMMAND_TYPES:
            raise ValueError(f"driver profile {self.name!r}: command_type must be one of {COMMAND_TYPES}, "
                             f"got {self.command_type!r}")
        if len(self.joint_names) != 7:
            missing = len(desc.JOINT_NAMES) - len(self.joint_names)
            what = f"{missing} joint name(s) missing" if missing > 0 else f"{-missing} joint name(s) too many"
            raise ValueError(f"driver profile {self.name!r}: joint_names must name the 7 joints in chain order "
                             f"({what}: got {list(self.joint_names)}; the model's joints are "
                             f"{list(desc.JOINT_NAMES)})")
        if any(not n for n in self.joint_names) or len(set(self.joint_names)) != 7:
            raise ValueError(f"driver profile {self.name!r}: joint_names must be 7 distinct, non-empty names, "
                             f"got {list(self.joint_names)}")
        if self.wrench_sign not in (1.0, -1.0):
            raise ValueError(f"driver profile {self.name!r}: wrench_sign must be 1 or -1, got {self.wrench_sign}")
        for topic in ("joint_states_topic", "wrench_topic", "command_topic"):
            if not getattr(self, topic):
                raise ValueError(f"driver profile {self.name!r}: {topic} is empty")
        if not self.wrench_frame:
            raise ValueError(f"driver profile {self.name!r}: wrench_frame is empty")

    # -- joints -----------------------------------------------------------------------------
    def model_order(self, names: Sequence[str], values: Sequence[float]) -> Array:
        """Joint values (7,) in the model's order from a driver message's names and values
        (names empty: the values are already in ``joint_names`` order). ValueError names a
        joint that is missing."""
        vals = np.asarray(values, float)
        if len(names) == 0:
            if vals.shape != (7,):
                raise ValueError(f"expected 7 joint values, got {vals.shape[0] if vals.ndim == 1 else vals.shape}")
            out = vals
        else:
            if len(names) != len(vals):
                raise ValueError(f"{len(names)} names but {len(vals)} values")
            index = {n: i for i, n in enumerate(names)}
            missing = [n for n in self.joint_names if n not in index]
            if missing:
                raise ValueError(f"joint {missing[0]!r} missing (profile {self.name!r} expects {list(self.joint_names)}, "
                                 f"got {list(names)})")
            out = vals[[index[n] for n in self.joint_names]]
        if not np.isfinite(out).all():
            raise ValueError(f"joint values contain NaN or inf: {out.tolist()}")
        return out

    # -- wrench -----------------------------------------------------------------------------
    def bind(self, robot: "RobotModelLike") -> "DriverProfile":
        """This profile with its wrench transform computed from ``robot``'s URDF (a new object).
        ValueError names a frame the model does not have, or one not fixed to the F/T sensor."""
        to_sensor = wrench_transform(robot, self.wrench_frame_is, desc.FT_FRAME) * self.wrench_sign
        out = DriverProfile(**{k: getattr(self, k) for k in self.__dataclass_fields__ if not k.startswith("_")})
        object.__setattr__(out, "_to_sensor", to_sensor)
        return out

    @property
    def identity_wrench(self) -> bool:
        """Whether the driver's wrench already is this package's (frame ft_sensor, sign +1)."""
        return self.wrench_frame_is == desc.FT_FRAME and self.wrench_sign == 1.0

    def wrench_to_sensor(self, wrench: ArrayLike) -> Array:
        """The driver's wrench (6,) (force N, torque N m, in ``wrench_frame`` with its sign) as
        the environment's wrench on the tool in the F/T frame, about its origin. Needs
        :meth:`bind` first (unless :attr:`identity_wrench`)."""
        w = np.asarray(wrench, float)
        if self.identity_wrench:
            return w
        if self._to_sensor is None:
            raise RuntimeError(f"driver profile {self.name!r}: call bind(robot) before converting wrenches")
        return self._to_sensor @ w

    def wrench_from_sensor(self, wrench: ArrayLike) -> Array:
        """The inverse of :meth:`wrench_to_sensor`: what such a driver would publish."""
        w = np.asarray(wrench, float)
        if self.identity_wrench:
            return w
        if self._to_sensor is None:
            raise RuntimeError(f"driver profile {self.name!r}: call bind(robot) before converting wrenches")
        return np.linalg.solve(self._to_sensor, w)


class RobotModelLike:  # pragma: no cover - typing only
    """What :func:`wrench_transform` needs of :class:`~geo_dmp_ros.robot.kinematics.RobotModel`."""

    def placements(self, q: ArrayLike, frames: tuple[str, ...]) -> list[tuple[Array, Array]]: ...

    def frame_id(self, name: str) -> int: ...


def wrench_transform(robot: RobotModelLike, frame_from: str, frame_to: str) -> Array:
    """The (6, 6) matrix that maps a wrench (force; torque about the origin) expressed in
    ``frame_from`` to the same wrench expressed in ``frame_to`` about its origin. Both frames
    must be rigidly attached to each other (checked at two joint configurations).

    With ``R``, ``p`` the pose of ``frame_from`` in ``frame_to``: ``f' = R f`` and
    ``tau' = R tau + p x (R f)``.
    """
    for name in (frame_from, frame_to):
        robot.frame_id(name)  # ValueError names a frame the URDF lacks
    mats = []
    for q in (np.zeros(7), np.array([0.3, -0.4, 0.5, -1.0, 0.7, 0.6, -0.8])):
        (p_a, r_a), (p_b, r_b) = robot.placements(q, (frame_from, frame_to))
        r = r_b.T @ r_a
        p = r_b.T @ (p_a - p_b)
        m = np.zeros((6, 6))
        m[:3, :3] = r
        m[3:, 3:] = r
        m[3:, :3] = _skew(p) @ r
        mats.append(m)
    if not np.allclose(mats[0], mats[1], atol=1e-9):
        raise ValueError(f"frames {frame_from!r} and {frame_to!r} move against each other: a wrench "
                         f"frame must be fixed to the F/T sensor (the flange or the tool)")
    return mats[0]


def _skew(v: Array) -> Array:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


__all__ = ["COMMAND_TYPES", "DriverProfile", "wrench_transform"]
