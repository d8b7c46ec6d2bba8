"""The grinding controller: a robot model plus the control law's state, one call per cycle.

:class:`GrindingController` does the kinematics the pure :func:`control_law.control_step`
needs (FK of the measured joints, FK and Jacobian of the reference) and turns the F/T reading
into the law's inputs. The impedance_controller node and the simulated tests both use it.

When a cycle is due, paced by the driver's ``joint_states`` stamps (its clock, e.g. a
simulation's), is decided by :func:`cycle_due` (free running) and :func:`lockstep_cycle_due`
(lockstep, on the simulated time's grid); the F/T readings a cycle sees are windowed by
:class:`~geo_dmp_ros.robot.ft_window.FtWindow`.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..core import quaternion as quat
from . import control_law as law
from . import model as desc
from .kinematics import DEFAULT_POSTURE, RobotModel

Array = NDArray[np.float64]

#: Free running: a joint_states stamp this much short of a whole control period after the last
#: cycle's is on time (half a 1 kHz driver period: 1 kHz stamps pace a 125 Hz cycle), ns.
EARLY_TOLERANCE_NS = 500_000
#: Lockstep: a joint_states stamp this close to the control period's grid is on it, ns.
GRID_TOLERANCE_NS = 250_000


def cycle_due(stamp_ns: int, last_ns: int | None, rate: float) -> bool:
    """Whether a joint_states stamp makes a control cycle due (free running, stamp-paced).

    A cycle is due when the stamps have advanced by a control period ``1/rate`` since the last
    cycle's (less :data:`EARLY_TOLERANCE_NS`), so the law's fixed period holds in the driver's
    time whatever the wall clock does and a dropped message does not slow the cycle.

    Parameters
    ----------
    stamp_ns : int
        The joint_states header stamp, ns.
    last_ns : int or None
        The stamp of the last cycle's joint_states, ns (None before the first cycle).
    rate : float
        Control rate, Hz.

    Returns
    -------
    bool
        True for the first stamp, a whole period on, or a stamp going back (the driver
        restarted).
    """
    return last_ns is None or stamp_ns < last_ns or stamp_ns - last_ns >= 1e9 / rate - EARLY_TOLERANCE_NS


def lockstep_cycle_due(stamp_ns: int, last_ns: int | None, rate: float) -> bool:
    """Whether a joint_states stamp makes a control cycle due in lockstep.

    The cycles are on the simulated time's grid of ``1/rate`` (rounded to whole ns), where the
    driver waits for the command: a stamp within :data:`GRID_TOLERANCE_NS` of a grid point,
    other than the last cycle's stamp, is due.

    Parameters
    ----------
    stamp_ns, last_ns, rate
        As for :func:`cycle_due`, the stamps in simulated time.

    Returns
    -------
    bool
    """
    period_ns = int(round(1e9 / rate))
    off = stamp_ns % period_ns
    return min(off, period_ns - off) < GRID_TOLERANCE_NS and (last_ns is None or stamp_ns != last_ns)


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

    def pressing(self, fn_mean: float | None, force_asked: bool) -> bool:
        """Whether the tool presses or is meant to (the watchdogs' "pressing", which decides
        between a retract and a hold when the set-points stop).

        Contact felt (the mean normal force of the last readings above ``contact_force``: an arm
        accelerating in the air reads its tool's inertia, over a newton at the start of a fast
        move, so a single reading is not used; a touch below the threshold with no force
        wanted is safe to hold), a retract still under way, a force wanted (ignored during a
        retract), or the law approaching or in contact.

        Parameters
        ----------
        fn_mean : float or None
            Mean measured normal force over the pressing window, N
            (:meth:`~geo_dmp_ros.robot.ft_window.FtWindow.pressing_mean`; None: no readings).
        force_asked : bool
            Whether the latest desired normal force is above 0 N.

        Returns
        -------
        bool
        """
        if fn_mean is not None and fn_mean > self.params.contact_force:
            return True
        if self.in_fault:
            return not self.retract_done
        st = self.state
        return force_asked or (st is not None and st.phase in (law.Phase.APPROACH, law.Phase.CONTACT))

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
