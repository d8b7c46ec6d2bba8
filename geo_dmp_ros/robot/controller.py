"""The grinding controller: a robot model plus the control law's state, one call per cycle.

:class:`GrindingController` does the kinematics the pure :func:`control_law.control_step`
needs (FK of the measured joints, FK and Jacobian of the reference) and turns the F/T reading
into the law's inputs. The impedance_controller node and the simulated tests both use it.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..core import quaternion as quat
from . import control_law as law
from . import model as desc
from .kinematics import DEFAULT_POSTURE, RobotModel

Array = NDArray[np.float64]


class GrindingController:
    """Pose tracking with normal-force admittance for one robot model.

    Parameters
    ----------
    robot : RobotModel
        Injected model (its TCP is the controlled frame; its F/T frame gives the wrench's axes).
    params : LawParams
    posture : array_like, shape (7,), optional
        Null-space posture, rad; default :data:`DEFAULT_POSTURE`.
    """

    def __init__(self, robot: RobotModel, params: law.LawParams = law.LawParams(),
                 posture: ArrayLike | None = None) -> None:
        self.robot = robot
        self.params = params
        self.posture = DEFAULT_POSTURE.copy() if posture is None else robot.check_q(posture, "posture")
        self.state: law.LawState | None = None
        self.targets: law.Targets | None = None
        self.last_info: law.StepInfo | None = None

    def reset(self, q: ArrayLike) -> None:
        """Start from rest at the measured joints ``q`` (7,) rad; targets = the current pose."""
        qq = self.robot.check_q(q)
        self.state = law.initial_state(qq)
        p, r = self.robot.fk_matrix(qq)
        self.targets = law.Targets(p, r, 0.0)

    def set_targets(self, p: ArrayLike, q_wxyz: ArrayLike, fn: float) -> None:
        """Desired TCP pose (p (3,) m, quaternion wxyz) and normal force fn (N, >= 0).

        Raises
        ------
        ValueError
            If a value is not finite, the quaternion is not unit, or fn is outside [0, max).
        """
        rot = quat.to_matrix(quat.as_quaternions(q_wxyz, "desired orientation"))
        t = law.Targets(np.asarray(p, float).copy(), rot, float(fn))
        law.check_targets(t, self.params)
        self.targets = t

    def update(self, q: ArrayLike, wrench: ArrayLike) -> Array:
        """One cycle: measured joints (7,) rad and F/T reading (6,) (environment on tool,
        sensor frame, N and N m) -> joint impedance set-point (7,) rad."""
        if self.state is None or self.targets is None:
            raise RuntimeError("GrindingController.update before reset()")
        qq = self.robot.check_q(q)
        w = np.asarray(wrench, float)
        if w.shape != (6,) or not np.isfinite(w).all():
            raise ValueError(f"wrench: expected 6 finite values, got {w!r}")
        (p, r), (_, r_s) = self.robot.placements(qq, (self.robot.tcp_frame, desc.FT_FRAME))
        p_ref, r_ref, j_ref = self.robot.fk_jacobian(self.state.q_ref)
        meas = law.Measured(qq, p, r, float(-w[2]), r_s @ w[:3], p_ref, r_ref, j_ref)
        q_set, self.state, self.last_info = law.control_step(
            meas, self.targets, self.state, self.params, self.robot.q_min, self.robot.q_max,
            self.robot.qd_max, self.posture)
        return q_set
