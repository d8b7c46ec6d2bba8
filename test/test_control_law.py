"""The pure control law: admittance response to a force error, contact phases, limits."""
from __future__ import annotations

import numpy as np
import pytest

from geo_dmp_ros.core import quaternion as quat
from geo_dmp_ros.robot import control_law as law
from geo_dmp_ros.robot.kinematics import DEFAULT_POSTURE, RobotModel

ROBOT = RobotModel("disc")
PARAMS = law.LawParams()


def _measure(state: law.LawState, fn: float, q: np.ndarray | None = None) -> law.Measured:
    qm = state.q_ref if q is None else q
    p, r = ROBOT.fk_matrix(qm)
    p_ref, r_ref, j_ref = ROBOT.fk_jacobian(state.q_ref)
    return law.Measured(qm, p, r, fn, -fn * r[:, 2], p_ref, r_ref, j_ref)


def _step(state, targets, fn, params=PARAMS):
    return law.control_step(_measure(state, fn), targets, state, params, ROBOT.q_min, ROBOT.q_max,
                            ROBOT.qd_max, DEFAULT_POSTURE)


def _here(fn_d: float) -> tuple[law.LawState, law.Targets]:
    state = law.initial_state(DEFAULT_POSTURE)
    p, r = ROBOT.fk_matrix(DEFAULT_POSTURE)
    return state, law.Targets(p, r, fn_d)


def test_no_force_wanted_holds_the_pose() -> None:
    state, tgt = _here(0.0)
    q_set, state, info = _step(state, tgt, 0.0)
    assert info.phase == law.Phase.FREE
    np.testing.assert_allclose(q_set, DEFAULT_POSTURE, atol=1e-9)


def test_force_error_step_moves_along_the_tool_axis_at_the_admittance_rate() -> None:
    # In contact, measured 10 N below the reference: the offset grows by k_a * error * dt.
    state, tgt = _here(15.0)
    state = law.LawState(q_ref=state.q_ref, phase=law.Phase.CONTACT, contact_time=1.0)
    fn = 14.0
    q_set, new, info = _step(state, tgt, fn)
    assert info.phase == law.Phase.CONTACT
    assert new.offset == pytest.approx(PARAMS.admittance_gain * (15.0 - fn) * PARAMS.dt, rel=1e-9)
    # The reference moved that far along +z_tool (into the part), nothing else.
    p_new, _ = ROBOT.fk_matrix(new.q_ref)
    dz = (p_new - tgt.p) @ tgt.rot[:, 2]
    assert dz == pytest.approx(new.offset, rel=1e-3)
    assert np.linalg.norm((p_new - tgt.p) - dz * tgt.rot[:, 2]) < 1e-7
    # Too much force: the offset shrinks (back off), clipped at the approach speed.
    _, new2, _ = _step(state, tgt, 15.0 + 50.0 / 1.0 * 0.5)
    assert new2.offset == pytest.approx(-PARAMS.approach_speed * PARAMS.dt)


def test_force_feedforward_leads_the_set_point_by_the_joint_compliance() -> None:
    state, tgt = _here(20.0)
    state = law.LawState(q_ref=state.q_ref, phase=law.Phase.CONTACT, contact_time=10.0)
    q_set, new, _ = _step(state, tgt, 20.0)
    jac = ROBOT.jacobian(new.q_ref)
    tau = PARAMS.stiffness * (q_set - new.q_ref)
    # The impedance's torque at the reference is J^T of 20 N along +z_tool.
    np.testing.assert_allclose(tau, jac.T @ np.concatenate([20.0 * tgt.rot[:, 2], np.zeros(3)]), atol=1e-6)


def test_approach_then_contact_detection() -> None:
    state, tgt = _here(15.0)
    _, state, info = _step(state, tgt, 0.0)
    assert info.phase == law.Phase.APPROACH
    assert state.offset == pytest.approx(PARAMS.approach_speed * PARAMS.dt)  # full approach speed
    _, state, info = _step(state, tgt, 3.0)
    assert info.phase == law.Phase.CONTACT
    _, state, info = _step(state, tgt, 1.0)  # hysteresis: still in contact
    assert info.phase == law.Phase.CONTACT
    _, state, info = _step(state, tgt, 0.1)
    assert info.phase == law.Phase.APPROACH


def test_over_force_stops_and_backs_off() -> None:
    state, tgt = _here(15.0)
    q_set, state, info = _step(state, tgt, 80.0)
    assert info.phase == law.Phase.FAULT and "above the limit" in info.fault
    p0, r0 = ROBOT.fk_matrix(DEFAULT_POSTURE)
    p1, _ = ROBOT.fk_matrix(q_set)
    assert (p1 - p0) @ r0[:, 2] == pytest.approx(-PARAMS.retract_speed * PARAMS.dt, rel=1e-3)
    # Later targets are ignored: the retract lifts lift_distance straight back, then holds.
    far = law.Targets(tgt.p + np.array([0.05, 0, 0]), tgt.rot, 10.0)
    for _ in range(int(PARAMS.lift_distance / (PARAMS.retract_speed * PARAMS.dt)) + 5):
        q_hold, state, info = _step(state, far, 0.0)
    assert info.phase == law.Phase.FAULT and law.is_safe(state, PARAMS)
    q_again, state, _ = _step(state, far, 0.0)
    np.testing.assert_allclose(q_again, q_hold, atol=1e-12)
    p2, _ = ROBOT.fk_matrix(q_hold)
    assert (p0 - p2) @ r0[:, 2] == pytest.approx(PARAMS.lift_distance, rel=1e-2)
    assert np.linalg.norm((p2 - p0) - ((p2 - p0) @ r0[:, 2]) * r0[:, 2]) < 1e-4


def test_no_surface_within_max_offset_faults() -> None:
    state, tgt = _here(15.0)
    params = law.LawParams(max_offset=0.0005)
    info = None
    for _ in range(10):
        _, state, info = _step(state, tgt, 0.0, params)
    assert info is not None and info.phase == law.Phase.FAULT and "no contact" in info.fault


def test_cartesian_speed_limit() -> None:
    state, tgt = _here(0.0)
    far = law.Targets(tgt.p + np.array([0.1, 0.0, 0.0]), tgt.rot, 0.0)
    q_set, state, info = _step(state, far, 0.0)
    assert info.speed_limited
    p1, _ = ROBOT.fk_matrix(state.q_ref)
    assert np.linalg.norm(p1 - tgt.p) == pytest.approx(PARAMS.max_speed * PARAMS.dt, rel=2e-2)


def test_joint_margin_stops_the_motion() -> None:
    q = DEFAULT_POSTURE.copy()
    q[3] = ROBOT.q_min[3] + PARAMS.joint_margin + 1e-4  # elbow at its margin
    state = law.initial_state(q)
    p, r = ROBOT.fk_matrix(q)
    # Ask the TCP to come closer to the base: the elbow must bend past its margin.
    tgt = law.Targets(p - np.array([0.02, 0.0, 0.0]), r, 0.0)
    info = None
    for _ in range(20):
        q_set, state, info = _step(state, tgt, 0.0)
        assert ROBOT.within_limits(q_set, PARAMS.joint_margin - 1e-12)
    assert info is not None and info.phase == law.Phase.FAULT and "joint 4" in info.fault


def test_bad_targets_are_refused() -> None:
    state, tgt = _here(10.0)
    with pytest.raises(ValueError, match="position"):
        _step(state, law.Targets(np.array([np.nan, 0, 0]), tgt.rot, 10.0), 0.0)
    with pytest.raises(ValueError, match="normal force"):
        _step(state, law.Targets(tgt.p, tgt.rot, 500.0), 0.0)
    with pytest.raises(ValueError, match="orientation"):
        _step(state, law.Targets(tgt.p, 2 * tgt.rot, 10.0), 0.0)
    with pytest.raises(ValueError, match="must be > 0"):
        law.LawParams(dt=0.0)
    with pytest.raises(ValueError, match="unit quaternion"):
        from geo_dmp_ros.robot.controller import GrindingController
        GrindingController(ROBOT).set_targets(tgt.p, [1.0, 1.0, 0.0, 0.0], 10.0)
    assert quat.as_quaternions([1, 0, 0, 0]).shape == (4,)
