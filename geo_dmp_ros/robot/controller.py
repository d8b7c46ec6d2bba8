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

    @property
    def in_fault(self) -> bool:
        """Whether the law is in FAULT (retracting or holding after a retract)."""
        return self.state is not None and self.state.phase == law.Phase.FAULT

    @property
    def retract_done(self) -> bool:
        """Whether a FAULT retract has finished (force feedforward out, lift done)."""
        return self.state is not None and law.is_safe(self.state, self.params)

    @property
    def fault(self) -> str:
        """Why the law is in FAULT ('' otherwise)."""
        return self.state.fault if self.state is not None else ""

    def trip(self, reason: str) -> None:
        """Start a safe retract now (a watchdog's call); no effect before :meth:`reset`."""
        if self.state is not None:
            self.state = law.trip(self.state, reason)

    def commanded_pose(self) -> tuple[Array, Array]:
        """TCP pose (p (3,) m, rotation (3, 3)) of the law's kinematic reference q_ref."""
        if self.state is None:
            raise RuntimeError("GrindingController.commanded_pose before reset()")
        return self.robot.fk_matrix(self.state.q_ref)

    def update(self, q: ArrayLike, wrench: ArrayLike, qd: ArrayLike | None = None) -> Array:
        """One cycle: measured joints (7,) rad, F/T reading (6,) (environment on tool, sensor
        frame, N and N m) and optionally measured joint speeds (7,) rad/s (for the TCP speed
        limit) -> joint impedance set-point (7,) rad.

        Targets that the law refuses at this point (e.g. after ``params.max_force`` was lowered
        below the desired force) trip a safe retract instead of raising.
        """
        if self.state is None or self.targets is None:
            raise RuntimeError("GrindingController.update before reset()")
        qq = self.robot.check_q(q)
        w = np.asarray(wrench, float)
        if w.shape != (6,) or not np.isfinite(w).all():
            raise ValueError(f"wrench: expected 6 finite values, got {w!r}")
        p, r, jac = self.robot.fk_jacobian(qq)
        _, r_s = self.robot.fk_matrix(qq, desc.FT_FRAME)
        v = None
        if qd is not None:
            qdd = np.asarray(qd, float)
            if qdd.shape != (7,) or not np.isfinite(qdd).all():
                raise ValueError(f"joint speeds: expected 7 finite values, got {qdd!r}")
            v = jac[:3] @ qdd
        p_ref, r_ref, j_ref = self.robot.fk_jacobian(self.state.q_ref)
        meas = law.Measured(qq, p, r, float(-w[2]), r_s @ w[:3], p_ref, r_ref, j_ref, v)
        if self.state.phase != law.Phase.FAULT:
            reason = law.limit_fault(meas, self.params)
            if not reason:
                try:
                    law.check_targets(self.targets, self.params)
                except ValueError as exc:
                    reason = f"targets refused by the law: {exc}"
            if reason:
                self.state = law.trip(self.state, reason)
        q_set, self.state, self.last_info = law.control_step(
            meas, self.targets, self.state, self.params, self.robot.q_min, self.robot.q_max,
            self.robot.qd_max, self.posture)
        return q_set
