"""Kinematics and rigid-body dynamics of the iiwa 14 with pinocchio: FK, frame Jacobians,
gravity torques and a damped least-squares inverse kinematics.

Conventions: joint vectors have shape (7,) in chain order (:data:`model.JOINT_NAMES`), rad.
Poses are in the world (= robot base) frame: position (3,) in m and rotation matrix (3, 3) or
quaternion (4,) wxyz. Jacobians are (6, 7), rows (v_x, v_y, v_z, w_x, w_y, w_z) of the frame
origin in world-aligned axes (pinocchio's LOCAL_WORLD_ALIGNED).

Each :class:`RobotModel` owns its pinocchio ``Data``: use one instance per thread.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..core import quaternion as quat
from . import model as desc

Array = NDArray[np.float64]

#: Shoulder (joint 2) height and the shoulder-to-wrist reach of the straight arm, m.
SHOULDER_HEIGHT = 0.36
SHOULDER_TO_WRIST = 0.42 + 0.40


class UnreachableTargetError(ValueError):
    """IK refused a target: out of reach, outside the joint limits, or not converged."""


@dataclass(frozen=True)
class IkOptions:
    """Settings of :meth:`RobotModel.solve_ik`.

    Attributes
    ----------
    max_iterations : int
    pos_tol : float
        Position tolerance, m.
    rot_tol : float
        Orientation tolerance, rad.
    damping : float
        DLS damping lambda (m ~ rad scale); larger is more robust near singularities, slower.
    max_step : float
        Largest joint step per iteration, rad (keeps the linearization valid).
    posture_gain : float
        Null-space pull towards the posture, per iteration (0..1).
    limit_margin : float
        Distance kept from every joint limit, rad.
    """

    max_iterations: int = 200
    pos_tol: float = 1e-6
    rot_tol: float = 1e-5
    damping: float = 1e-2
    max_step: float = 0.3
    posture_gain: float = 0.05
    limit_margin: float = np.deg2rad(2.0)


@dataclass(frozen=True)
class IkResult:
    """Outcome of a converged IK: joints (7,) rad, iterations used, final errors (m, rad)."""

    q: Array
    iterations: int
    pos_error: float
    rot_error: float


#: A comfortable elbow-up working posture above the parts (rad), used as the IK null-space
#: default and as the reset posture.
DEFAULT_POSTURE = np.deg2rad([0.0, 35.0, 0.0, -85.0, 0.0, 60.0, 0.0])


class RobotModel:
    """The iiwa 14 with one tool mounted, in pinocchio.

    Parameters
    ----------
    tool : {'disc', 'pen'}
        The mounted tool; its TCP frame is the default frame of every call.
    urdf : str, optional
        URDF XML text; default: the package's iiwa14.urdf with ``tool`` mounted.
    """

    def __init__(self, tool: str = "disc", urdf: str | None = None) -> None:
        self.tool = tool
        self.tcp_frame = desc.tcp_frame(tool)
        self.urdf = urdf if urdf is not None else desc.load_urdf(tool)
        self.model = pin.buildModelFromXML(self.urdf)
        self.data = self.model.createData()
        if self.model.nq != 7:
            raise ValueError(f"expected a 7-joint arm, URDF has nq={self.model.nq}")
        names = tuple(self.model.names[1:])
        if names != desc.JOINT_NAMES:
            raise ValueError(f"URDF joints {names} differ from {desc.JOINT_NAMES}")
        self.q_min = np.array(self.model.lowerPositionLimit, float)
        self.q_max = np.array(self.model.upperPositionLimit, float)
        self.qd_max = desc.QD_MAX.copy()
        self.tau_max = desc.TAU_MAX.copy()
        self._tcp_id = self.frame_id(self.tcp_frame)

    # -- frames ---------------------------------------------------------------------------
    def frame_id(self, name: str) -> int:
        """Pinocchio id of frame ``name``; ValueError if the URDF has no such frame."""
        if not self.model.existFrame(name):
            raise ValueError(f"frame {name!r} not in the robot model (tool {self.tool!r})")
        return int(self.model.getFrameId(name))

    def check_q(self, q: ArrayLike, name: str = "q") -> Array:
        """Validate a joint vector: shape (7,), finite. Returns it as float array."""
        arr = np.asarray(q, dtype=float)
        if arr.shape != (7,):
            raise ValueError(f"{name}: expected 7 joint values (rad), got shape {arr.shape}")
        if not np.isfinite(arr).all():
            raise ValueError(f"{name}: contains NaN or inf: {arr}")
        return arr

    def within_limits(self, q: ArrayLike, margin: float = 0.0) -> bool:
        """Whether every joint lies inside its position limits shrunk by ``margin`` rad."""
        arr = np.asarray(q, float)
        return bool((arr >= self.q_min + margin).all() and (arr <= self.q_max - margin).all())

    # -- forward kinematics ---------------------------------------------------------------
    def fk_matrix(self, q: ArrayLike, frame: str | None = None) -> tuple[Array, Array]:
        """Pose of ``frame`` (default: TCP): position (3,) m and rotation matrix (3, 3)."""
        qq = self.check_q(q)
        fid = self._tcp_id if frame is None else self.frame_id(frame)
        pin.forwardKinematics(self.model, self.data, qq)
        m = pin.updateFramePlacement(self.model, self.data, fid)
        return m.translation.copy(), m.rotation.copy()

    def fk(self, q: ArrayLike, frame: str | None = None) -> tuple[Array, Array]:
        """Pose of ``frame`` (default: TCP): position (3,) m and quaternion (4,) wxyz."""
        p, r = self.fk_matrix(q, frame)
        return p, quat.from_matrix(r)

    def placements(self, q: ArrayLike, frames: tuple[str, ...]) -> list[tuple[Array, Array]]:
        """Poses (position (3,), rotation (3, 3)) of several frames from one FK pass."""
        qq = self.check_q(q)
        pin.forwardKinematics(self.model, self.data, qq)
        out = []
        for name in frames:
            m = pin.updateFramePlacement(self.model, self.data, self.frame_id(name))
            out.append((m.translation.copy(), m.rotation.copy()))
        return out

    def jacobian(self, q: ArrayLike, frame: str | None = None) -> Array:
        """Frame Jacobian (6, 7), world-aligned, linear rows first."""
        return self.fk_jacobian(q, frame)[2]

    def fk_jacobian(self, q: ArrayLike, frame: str | None = None) -> tuple[Array, Array, Array]:
        """Position (3,), rotation (3, 3) and world-aligned Jacobian (6, 7) of ``frame`` in
        one kinematics pass (the controller's per-cycle call)."""
        qq = self.check_q(q)
        fid = self._tcp_id if frame is None else self.frame_id(frame)
        jac = pin.computeFrameJacobian(self.model, self.data, qq, fid, pin.LOCAL_WORLD_ALIGNED)
        m = self.data.oMf[fid]
        return m.translation.copy(), m.rotation.copy(), np.array(jac)

    # -- dynamics -------------------------------------------------------------------------
    def gravity(self, q: ArrayLike) -> Array:
        """Joint torques (7,) N m that hold the arm (with its tool) still against gravity."""
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, self.check_q(q)))

    def mass_matrix(self, q: ArrayLike) -> Array:
        """Joint-space inertia (7, 7), kg m^2 (without motor armature)."""
        m = pin.crba(self.model, self.data, self.check_q(q))
        return np.triu(m) + np.triu(m, 1).T

    # -- inverse kinematics ---------------------------------------------------------------
    def solve_ik(
        self,
        p_target: ArrayLike,
        q_target: ArrayLike,
        q_init: ArrayLike,
        posture: ArrayLike | None = None,
        options: IkOptions = IkOptions(),
        frame: str | None = None,
    ) -> IkResult:
        """Damped least-squares IK with joint limits and a null-space posture task.

        Parameters
        ----------
        p_target : array_like, shape (3,)
            Target position of ``frame`` in the world, m.
        q_target : array_like, shape (4,)
            Target orientation, quaternion wxyz.
        q_init : array_like, shape (7,)
            Start of the iteration, rad (the current joints: the solution stays on its branch).
        posture : array_like, shape (7,), optional
            Preferred joints for the redundant degree of freedom; default :data:`DEFAULT_POSTURE`.
        options : IkOptions
        frame : str, optional
            Frame to place; default the TCP.

        Returns
        -------
        IkResult

        Raises
        ------
        UnreachableTargetError
            If the target is beyond the arm's reach, or the iteration does not reach the
            tolerances within the joint limits (the best residual is in the message).
        ValueError
            If an input has the wrong shape or is not finite.
        """
        pt = np.asarray(p_target, float)
        if pt.shape != (3,) or not np.all(np.isfinite(pt)):
            raise ValueError(f"p_target: expected 3 finite values (m), got {pt!r}")
        rt = quat.to_matrix(quat.as_quaternions(q_target, "q_target"))
        q = np.clip(self.check_q(q_init, "q_init"), self.q_min + options.limit_margin,
                    self.q_max - options.limit_margin)
        q_post = DEFAULT_POSTURE if posture is None else self.check_q(posture, "posture")
        fid = self._tcp_id if frame is None else self.frame_id(frame)
        self._check_reach(pt, rt, fid)
        lam2 = options.damping**2
        eye6 = np.eye(6)
        pos_err = rot_err = np.inf
        for it in range(options.max_iterations + 1):
            jac = pin.computeFrameJacobian(self.model, self.data, q, fid, pin.LOCAL_WORLD_ALIGNED)
            m = self.data.oMf[fid]
            e = np.concatenate([pt - m.translation, pin.log3(rt @ m.rotation.T)])
            pos_err, rot_err = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
            if pos_err < options.pos_tol and rot_err < options.rot_tol:
                return IkResult(q.copy(), it, pos_err, rot_err)
            if it == options.max_iterations:
                break
            dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * eye6, e)
            # Posture in the exact null space (undamped pseudo-inverse), so that it cannot
            # leave a residual in the pose task; the damped step handles singularities.
            null = np.eye(7) - np.linalg.pinv(jac, rcond=1e-6) @ jac
            dq += null @ (options.posture_gain * (q_post - q))
            step = np.max(np.abs(dq))
            if step > options.max_step:
                dq *= options.max_step / step
            q = np.clip(q + dq, self.q_min + options.limit_margin, self.q_max - options.limit_margin)
        raise UnreachableTargetError(
            f"IK did not reach the target p={np.round(pt, 4).tolist()} within the joint limits "
            f"({options.max_iterations} iterations; residual {pos_err * 1e3:.3g} mm, "
            f"{np.rad2deg(rot_err):.3g} deg)"
        )

    def _check_reach(self, pt: Array, rt: Array, fid: int) -> None:
        # The wrist centre (joint 6) lies a fixed distance behind the frame along its z axis;
        # farther than the straight arm from the shoulder is out of reach, whatever the joints.
        if fid == self._tcp_id or self.model.frames[fid].parentJoint == 7:
            jid6 = self.model.getJointId(desc.JOINT_NAMES[5])
            zero = pin.neutral(self.model)
            pin.forwardKinematics(self.model, self.data, zero)
            m_f = pin.updateFramePlacement(self.model, self.data, fid)
            # Wrist centre in the frame's own axes (the straight arm makes it a z offset).
            offset = m_f.rotation.T @ (self.data.oMi[jid6].translation - m_f.translation)
            wrist = pt + rt @ offset
            reach = float(np.linalg.norm(wrist - np.array([0.0, 0.0, SHOULDER_HEIGHT])))
            if reach > SHOULDER_TO_WRIST:
                raise UnreachableTargetError(
                    f"target p={np.round(pt, 4).tolist()} is out of reach: its wrist centre is "
                    f"{reach:.3f} m from the shoulder, the arm reaches {SHOULDER_TO_WRIST:.2f} m"
                )
