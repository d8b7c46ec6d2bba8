"""The iiwa 14 model: pinocchio FK/Jacobian/IK against MuJoCo compiling the same URDF."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from geo_dmp_ros.core import quaternion as quat
from geo_dmp_ros.robot import model as desc
from geo_dmp_ros.robot.kinematics import DEFAULT_POSTURE, RobotModel, UnreachableTargetError


@pytest.fixture(scope="module", params=["disc", "pen"])
def robot(request: pytest.FixtureRequest) -> RobotModel:
    return RobotModel(request.param)


def _mujoco(robot: RobotModel) -> tuple[mujoco.MjModel, mujoco.MjData]:
    m = mujoco.MjSpec.from_string(robot.urdf).compile()
    return m, mujoco.MjData(m)


def test_urdf_keeps_only_the_mounted_tool() -> None:
    full = desc.load_urdf(None)
    assert "tool_pen_tcp" in full and "tool_disc_tcp" in full
    disc = desc.load_urdf("disc")
    assert "tool_disc_tcp" in disc and "tool_pen" not in disc
    with pytest.raises(ValueError, match="unknown tool"):
        desc.load_urdf("drill")


def test_limits_match_the_data_sheet(robot: RobotModel) -> None:
    np.testing.assert_allclose(np.rad2deg(robot.q_max), [170, 120, 170, 120, 170, 120, 175], atol=1e-6)
    np.testing.assert_allclose(robot.q_min, -robot.q_max)


def test_fk_agrees_with_mujoco(robot: RobotModel) -> None:
    m, d = _mujoco(robot)
    rng = np.random.default_rng(1)
    frames = [desc.FLANGE_FRAME, desc.FT_FRAME, robot.tcp_frame]
    for _ in range(20):
        q = rng.uniform(robot.q_min, robot.q_max)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for name in frames:
            p, r = robot.fk_matrix(q, name)
            body = m.body(name).id
            assert np.max(np.abs(d.xpos[body] - p)) < 1e-6
            assert np.max(np.abs(d.xmat[body].reshape(3, 3) - r)) < 1e-6


def test_straight_arm_geometry(robot: RobotModel) -> None:
    # Zero configuration: the flange sits 0.36 + 0.42 + 0.40 + 0.126 m above the base.
    p, _ = robot.fk_matrix(np.zeros(7), desc.FLANGE_FRAME)
    np.testing.assert_allclose(p, [0.0, 0.0, 1.306], atol=1e-12)


def test_gravity_agrees_with_mujoco(robot: RobotModel) -> None:
    m, d = _mujoco(robot)
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = rng.uniform(robot.q_min, robot.q_max)
        d.qpos[:] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(robot.gravity(q), d.qfrc_bias, atol=1e-8)


def test_jacobian_matches_finite_differences(robot: RobotModel) -> None:
    q = DEFAULT_POSTURE + 0.1
    jac = robot.jacobian(q)
    eps = 1e-6
    p0, r0 = robot.fk_matrix(q)
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = eps
        p1, r1 = robot.fk_matrix(q + dq)
        np.testing.assert_allclose((p1 - p0) / eps, jac[:3, i], atol=1e-5)
        w = (r1 @ r0.T - np.eye(3)) / eps  # skew matrix of the angular velocity
        np.testing.assert_allclose([w[2, 1], w[0, 2], w[1, 0]], jac[3:, i], atol=1e-5)


def test_ik_converges_to_reachable_targets(robot: RobotModel) -> None:
    rng = np.random.default_rng(3)
    for _ in range(10):
        q_true = DEFAULT_POSTURE + rng.uniform(-0.4, 0.4, 7)
        p, qw = robot.fk(q_true)
        res = robot.solve_ik(p, qw, DEFAULT_POSTURE)
        p_sol, q_sol = robot.fk(res.q)
        assert np.linalg.norm(p_sol - p) < 1e-5
        assert quat.angle_error_deg(qw, q_sol) < 1e-3
        assert robot.within_limits(res.q)


def test_ik_grinding_pose_above_parts(robot: RobotModel) -> None:
    down = quat.frame_from_z_and_x([0.0, 0.0, -1.0], [1.0, 0.0, 0.0])
    for x, y in [(0.45, -0.15), (0.6, 0.0), (0.75, 0.15)]:
        res = robot.solve_ik([x, y, 0.22], down, DEFAULT_POSTURE)
        assert res.pos_error < 1e-5 and res.iterations < 50


def test_ik_refuses_out_of_reach(robot: RobotModel) -> None:
    down = quat.frame_from_z_and_x([0.0, 0.0, -1.0], [1.0, 0.0, 0.0])
    with pytest.raises(UnreachableTargetError, match="out of reach"):
        robot.solve_ik([1.4, 0.0, 0.3], down, DEFAULT_POSTURE)
    # Inside the reach sphere but not attainable within the joint limits (through the base).
    with pytest.raises(UnreachableTargetError, match="did not reach"):
        robot.solve_ik([0.0, 0.0, 0.05], down, DEFAULT_POSTURE)


def test_bad_inputs_raise_value_error(robot: RobotModel) -> None:
    with pytest.raises(ValueError, match="7 joint values"):
        robot.fk(np.zeros(6))
    with pytest.raises(ValueError, match="NaN"):
        robot.fk(np.full(7, np.nan))
    with pytest.raises(ValueError, match="p_target"):
        robot.solve_ik([np.nan, 0, 0], [1, 0, 0, 0], DEFAULT_POSTURE)
    with pytest.raises(ValueError, match="frame"):
        robot.fk(np.zeros(7), "no_such_frame")
