"""The simulated grinding cell: a MuJoCo iiwa 14 in joint impedance mode with an F/T sensor,
a tool and a workpiece. Pure Python (no ROS): the tests, benches and the ROS sim bridge drive it.

One :class:`Cell` owns one MuJoCo model/data pair and one pinocchio model (for gravity
compensation, as the real arm's controller uses its own model); nothing is global.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..core.parts import ChamferPart, FreeFormPart, get_part
from ..robot import model as desc
from ..robot.kinematics import DEFAULT_POSTURE, RobotModel
from .impedance import damping_from_ratio, impedance_torque
from .scene import ContactParams, build_model

Array = NDArray[np.float64]


@dataclass(frozen=True)
class CellState:
    """A snapshot of the arm.

    Attributes
    ----------
    t : float
        Simulated time since reset, s.
    q, qd : ndarray, shape (7,)
        Joint positions (rad) and velocities (rad/s).
    tau : ndarray, shape (7,)
        Joint torques commanded in the last step (after the limits), N m.
    q_set : ndarray, shape (7,)
        The impedance set-point in force, rad.
    saturated : bool
        Whether a torque limit clipped the last step.
    """

    t: float
    q: Array
    qd: Array
    tau: Array
    q_set: Array
    saturated: bool


class Cell:
    """MuJoCo grinding cell driven by joint impedance set-points.

    Parameters
    ----------
    part : {'gentle', 'curved', 'ridge', 'chamfer'}
    tool : {'disc', 'pen'}
    stiffness : float or array_like (7,)
        Joint stiffness K, N m/rad (1500 as in the paper).
    damping_ratio : float
        Joint damping ratio; D_i = 2 zeta sqrt(K_i M_ii(q)) with the current inertia.
    contact : ContactParams
    ft_noise : tuple of float
        Standard deviation of the F/T noise (force N, torque N m); (0, 0) = noise-free.
    seed : int, optional
        Seed of the noise generator.
    timestep : float
        Physics step, s.
    """

    def __init__(
        self,
        part: str = "gentle",
        tool: str = "disc",
        stiffness: float | ArrayLike = 1500.0,
        damping_ratio: float = 0.7,
        contact: ContactParams = ContactParams(),
        ft_noise: tuple[float, float] = (0.0, 0.0),
        seed: int | None = None,
        timestep: float = 0.001,
    ) -> None:
        self.part_name = part
        self.part: FreeFormPart | ChamferPart = get_part(part)
        self.tool = tool
        self.robot = RobotModel(tool)
        self.model = build_model(part, tool, contact, timestep)
        self.data = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        k = np.broadcast_to(np.asarray(stiffness, float), (7,)).copy()
        if not np.all(np.isfinite(k)) or np.any(k <= 0):
            raise ValueError(f"stiffness must be positive and finite, got {k}")
        self.stiffness = k
        self.damping_ratio = float(damping_ratio)
        self._two_zeta_sqrt_k = damping_from_ratio(k, np.ones(7), self.damping_ratio)
        if ft_noise[0] < 0 or ft_noise[1] < 0:
            raise ValueError(f"ft_noise standard deviations must be >= 0, got {ft_noise}")
        self.ft_noise = (float(ft_noise[0]), float(ft_noise[1]))
        self._rng = np.random.default_rng(seed)

        m = self.model
        self._qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in desc.JOINT_NAMES])
        self._dadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in desc.JOINT_NAMES])
        # Diagonal of the joint-space inertia in MuJoCo's CSR layout: last entry of each row.
        self._mdiag = (m.M_rowadr + m.M_rownnz - 1)[self._dadr]
        if not (np.array_equal(self._qadr, np.arange(7)) and np.array_equal(self._dadr, np.arange(7))):
            raise ValueError("the arm's joints must be the model's first 7 degrees of freedom")
        self._qslice = self._dslice = slice(0, 7)
        self._f_adr = m.sensor_adr[m.sensor("ft_force").id]
        self._t_adr = m.sensor_adr[m.sensor("ft_torque").id]
        self._sensor_body = m.body(desc.FT_FRAME).id
        self._tcp_body = m.body(desc.tcp_frame(tool)).id
        self._tool_geom = m.geom("tool_tip").id
        self._tool_bodies = self._subtree(self._sensor_body)
        # What the sensor carries (its tool side and the tool), for the bias compensation.
        mass, com = self._sensor_load()
        # As wrench() uses them every step: the load's m g_z (N) and its centre of mass (m), floats.
        self._load_mg = float(mass * self.model.opt.gravity[2])
        self._load_com_xyz: tuple[float, float, float] = tuple(com.tolist())
        self._q_set = DEFAULT_POSTURE.copy()
        self._tau = np.zeros(7)
        self._saturated = False
        self.reset()

    # -- set-up ---------------------------------------------------------------------------
    def _subtree(self, root: int) -> set[int]:
        bodies = {root}
        for b in range(root + 1, self.model.nbody):
            if self.model.body_parentid[b] in bodies:
                bodies.add(b)
        return bodies

    def _sensor_load(self) -> tuple[float, Array]:
        # Mass and centre of mass (sensor frame) of everything the sensor holds, from the model
        # in its reference pose: what a bias calibration of the real sensor measures.
        d = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        r_s = d.xmat[self._sensor_body].reshape(3, 3)
        p_s = d.xpos[self._sensor_body]
        mass, moment = 0.0, np.zeros(3)
        for b in self._tool_bodies:
            mb = float(self.model.body_mass[b])
            mass += mb
            moment += mb * (r_s.T @ (d.xipos[b] - p_s))
        return mass, (moment / mass if mass > 0 else np.zeros(3))

    # -- reset ----------------------------------------------------------------------------
    def reset(self, q0: ArrayLike | None = None) -> CellState:
        """Put the arm at rest at ``q0`` (default: the working posture), set-point = q0."""
        q = DEFAULT_POSTURE.copy() if q0 is None else self.robot.check_q(q0, "q0")
        if not self.robot.within_limits(q):
            raise ValueError(f"q0 outside the joint limits: {np.rad2deg(q).round(2).tolist()} deg")
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._qadr] = q
        self._tau = self.robot.gravity(q)
        # Held by the impedance from the first instant: the sensor reads no free fall.
        self.data.qfrc_applied[self._dadr] = self._tau
        mujoco.mj_forward(self.model, self.data)
        self._q_set = q.copy()
        self._saturated = False
        return self.state

    def reset_to_pose(self, p: ArrayLike, q_wxyz: ArrayLike, q_init: ArrayLike | None = None) -> CellState:
        """Reset with the TCP at pose (p (3,) m, q (4,) wxyz), found by IK.

        Raises
        ------
        UnreachableTargetError
            If the pose cannot be reached.
        """
        res = self.robot.solve_ik(p, q_wxyz, DEFAULT_POSTURE if q_init is None else q_init)
        return self.reset(res.q)

    def pose_above(self, where: float | tuple[float, float], clearance: float = 0.01) -> tuple[Array, Array]:
        """Design pose ``clearance`` m off the part along its normal.

        ``where`` is (x, y) in the world for a free-form part, or the angle phi (rad) on the
        chamfer's centre line. Returns (p (3,), q (4,) wxyz) with z_tool = -normal.
        """
        if isinstance(self.part, FreeFormPart):
            x, y = where  # type: ignore[misc]
            if not bool(self.part.contains(x, y)):
                raise ValueError(f"({x}, {y}) is outside part {self.part_name!r}")
            n = self.part.normal(x, y)
            return self.part.point(x, y) + clearance * n, self.part.design_orientation(x, y)
        phi = float(where)  # type: ignore[arg-type]
        n = self.part.chamfer_normal(phi)
        return self.part.edge_point(phi) + clearance * n, self.part.design_orientation(phi)

    def reset_above(self, where: float | tuple[float, float], clearance: float = 0.01) -> CellState:
        """Reset with the tool ``clearance`` m above the part (see :meth:`pose_above`)."""
        return self.reset_to_pose(*self.pose_above(where, clearance))

    # -- stepping -------------------------------------------------------------------------
    def step(self, q_set: ArrayLike, n_steps: int = 1) -> None:
        """Hold the impedance set-point ``q_set`` (7,) rad for ``n_steps`` physics steps.

        Raises
        ------
        ValueError
            If q_set is not 7 finite values inside the joint limits: nothing unsafe reaches
            the joints.
        """
        qs = np.array(q_set, dtype=float)  # a copy: the caller may reuse its array
        # One comparison pass covers NaN too (NaN fails both); details only on failure.
        if qs.shape != (7,) or not ((qs >= self.robot.q_min).all() and (qs <= self.robot.q_max).all()):
            self.robot.check_q(qs, "q_set")
            raise ValueError(f"q_set outside the joint limits: {np.rad2deg(qs).round(2).tolist()} deg")
        self._q_set = qs
        m, d = self.model, self.data
        pm, pd = self.robot.model, self.robot.data
        k, tau_max, mdiag = self.stiffness, self.robot.tau_max, self._mdiag
        qsl, dsl = self._qslice, self._dslice
        for _ in range(int(n_steps)):
            q = d.qpos[qsl]
            gravity = pin.computeGeneralizedGravity(pm, pd, q)
            # D_i = 2 zeta sqrt(K_i M_ii(q)) with MuJoCo's current inertia (armature included).
            damping = self._two_zeta_sqrt_k * np.sqrt(d.M[mdiag])
            tau, sat = impedance_torque(qs, q, d.qvel[dsl], gravity, k, damping, tau_max)
            d.qfrc_applied[dsl] = tau
            mujoco.mj_step(m, d)
            self._tau, self._saturated = tau, sat

    # -- readings -------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulated time since reset, s."""
        return float(self.data.time)

    @property
    def q(self) -> Array:
        """Joint positions (7,), rad."""
        return self.data.qpos[self._qadr].copy()

    @property
    def qd(self) -> Array:
        """Joint velocities (7,), rad/s."""
        return self.data.qvel[self._dadr].copy()

    def joint_lists(self) -> tuple[list[float], list[float], list[float]]:
        """Joint positions (rad), velocities (rad/s) and the last step's torques (N m), 7 each,
        as lists: what a driver publishes every step, without :attr:`state`'s copies."""
        return self.data.qpos[self._qslice].tolist(), self.data.qvel[self._dslice].tolist(), self._tau.tolist()

    @property
    def state(self) -> CellState:
        return CellState(self.t, self.q, self.qd, self._tau.copy(), self._q_set.copy(), self._saturated)

    def tool_pose(self) -> tuple[Array, Array]:
        """Ground-truth TCP pose: position (3,) m, quaternion (4,) wxyz, world frame."""
        return self.robot.fk(self.q)

    def sensor_pose(self) -> tuple[Array, Array]:
        """F/T sensor frame pose in the world: position (3,) m, rotation matrix (3, 3)."""
        return self.robot.fk_matrix(self.q, desc.FT_FRAME)

    def wrench(self) -> Array:
        """F/T reading (6,): force (N) and torque about the sensor origin (N m) that the
        environment exerts on the tool, in the sensor frame, the tool's weight compensated,
        plus the configured noise.

        MuJoCo's force/torque sensor gives the force the sensor's parent exerts on the held
        subtree; at rest that balances the load's weight and the environment, so the
        environment's share is minus the reading minus the weight.
        """
        # In floats, not numpy on 3-vectors: this runs every physics step (1 kHz).
        d = self.data
        raw = d.sensordata
        fx, fy, fz = raw[self._f_adr:self._f_adr + 3].tolist()
        tx, ty, tz = raw[self._t_adr:self._t_adr + 3].tolist()
        # Load weight in the sensor frame: R^T (m g) with g along -z world is m g_z R[2, :].
        mg = self._load_mg
        r20, r21, r22 = d.xmat[self._sensor_body, 6:9].tolist()
        wx, wy, wz = mg * r20, mg * r21, mg * r22
        cx, cy, cz = self._load_com_xyz
        # The weight's moment about the sensor origin, c x w.
        out = np.array([-fx - wx, -fy - wy, -fz - wz, -tx - (cy * wz - cz * wy), -ty - (cz * wx - cx * wz),
                        -tz - (cx * wy - cy * wx)])
        if self.ft_noise != (0.0, 0.0):
            out = out + np.concatenate([self._rng.normal(0.0, self.ft_noise[0], 3),
                                        self._rng.normal(0.0, self.ft_noise[1], 3)])
        return out

    def normal_force(self) -> float:
        """Measured normal force fn (N): the force the tool presses along +z_tool (the
        environment pushes back along -z), positive in contact."""
        return float(-self.wrench()[2])

    def in_contact(self) -> bool:
        """Whether the tool tip touches the workpiece."""
        d = self.data
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 == self._tool_geom or c.geom2 == self._tool_geom:
                return True
        return False

    def contact_force_world(self) -> Array:
        """Exact total contact force (3,) the workpiece exerts on the tool, world frame, N
        (ground truth from the solver, for tests; the F/T reading is :meth:`wrench`)."""
        d = self.data
        total = np.zeros(3)
        f6 = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 != self._tool_geom and c.geom2 != self._tool_geom:
                continue
            mujoco.mj_contactForce(self.model, d, i, f6)
            frame = c.frame.reshape(3, 3)  # rows: contact normal (geom1 -> geom2), tangents
            f_world = frame.T @ f6[:3]  # force on geom2 from geom1
            total += f_world if c.geom2 == self._tool_geom else -f_world
        return total

    def tool_normal_world(self) -> Array:
        """z axis of the TCP (the pressing direction) in the world, (3,)."""
        _, r = self.robot.fk_matrix(self.q)
        return r[:, 2].copy()

