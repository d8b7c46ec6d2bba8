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
    # Below the release force: contact is lost once that lasted release_time (3 cycles).
    grace = int(round(PARAMS.release_time / PARAMS.dt)) - 1
    assert grace == 2
    for _ in range(grace):
        _, state, info = _step(state, tgt, 0.1)
        assert info.phase == law.Phase.CONTACT
    _, state, info = _step(state, tgt, 0.1)
    assert info.phase == law.Phase.APPROACH
    # Without the grace time: at once.
    state, tgt = _here(15.0)
    params = law.LawParams(release_time=0.0)
    _, state, _ = _step(state, tgt, 3.0, params)
    _, state, info = _step(state, tgt, 0.1, params)
    assert info.phase == law.Phase.APPROACH


def test_a_one_cycle_dip_keeps_the_force_reference_and_its_feedforward() -> None:
    # A facet edge or a noise spike reads below the release force for one cycle: the ramped
    # reference and the compliance feedforward carry on (dropping them pulls the tool off).
    state, tgt = _here(15.0)
    state = law.LawState(q_ref=state.q_ref, phase=law.Phase.CONTACT, contact_time=1.0)
    q1, state, _ = _step(state, tgt, 15.0)
    q2, state, info = _step(state, tgt, 0.2)
    assert info.phase == law.Phase.CONTACT and state.ff_force == pytest.approx(15.0)
    assert state.contact_time == pytest.approx(1.0 + 2 * PARAMS.dt)
    ff = ROBOT.jacobian(state.q_ref).T @ np.concatenate([15.0 * tgt.rot[:, 2], np.zeros(3)]) / PARAMS.stiffness
    assert np.abs(q2 - q1).max() < 0.05 * np.abs(ff).max()  # no set-point jump: only the admittance's step
    _, state, info = _step(state, tgt, 15.0)
    assert info.phase == law.Phase.CONTACT and state.below_release == 0.0


def _measure_tilted(state: law.LawState, fn: float, across: np.ndarray, v: np.ndarray | None) -> law.Measured:
    # The part pushes back along a normal tilted from the tool axis: -fn along z_tool plus
    # ``across`` (N, world, perpendicular to z_tool) on the tool.
    p, r = ROBOT.fk_matrix(state.q_ref)
    p_ref, r_ref, j_ref = ROBOT.fk_jacobian(state.q_ref)
    return law.Measured(state.q_ref, p, r, fn, -fn * r[:, 2] + across, p_ref, r_ref, j_ref, v)


def _contact_state() -> tuple[law.LawState, law.Targets, np.ndarray, np.ndarray]:
    state, tgt = _here(12.0)
    state = law.LawState(q_ref=state.q_ref, phase=law.Phase.CONTACT, contact_time=10.0)
    x, y = tgt.rot[:, 0], tgt.rot[:, 1]
    return state, tgt, x, y


def _run_tilted(state, tgt, fn, across, v, n):
    q_set = None
    for _ in range(n):
        meas = _measure_tilted(state, fn, across, v)
        q_set, state, _ = law.control_step(meas, tgt, state, PARAMS, ROBOT.q_min, ROBOT.q_max, ROBOT.qd_max,
                                           DEFAULT_POSTURE)
    return q_set, state


def test_the_reaction_across_the_tool_axis_is_fed_forward() -> None:
    # The pen on the chamfer: the normal 30 degrees off the tool axis, the part pushes the tool
    # sideways with tan(30) fn. The arm must push back with it, or its lateral compliance
    # (~0.4 mm/N) lets the tool drift off the 5.7 mm wide face whenever the force changes.
    state, tgt, x, y = _contact_state()
    fn = 12.0
    across = -np.tan(np.deg2rad(30.0)) * fn * y
    q_set, state = _run_tilted(state, tgt, fn, across, 0.02 * x, 200)  # sliding along x at 20 mm/s
    np.testing.assert_allclose(state.lateral, -across / fn, atol=1e-6)
    # The torque at the reference is J^T of the whole push: fn_d along z plus the reaction's
    # direction across it, scaled by the reference (not the measured force).
    jac = ROBOT.jacobian(state.q_ref)
    tau = PARAMS.stiffness * (q_set - state.q_ref)
    push = 12.0 * (tgt.rot[:, 2] + state.lateral)
    np.testing.assert_allclose(tau, jac.T @ np.concatenate([push, np.zeros(3)]), atol=1e-6)
    # Bounded: a normal 80 degrees off the axis is fed forward as lateral_ff_max_ratio.
    state2, _ = _contact_state()[:2]
    _, state2 = _run_tilted(state2, tgt, fn, -np.tan(np.deg2rad(80.0)) * fn * y, 0.02 * x, 300)
    assert np.linalg.norm(state2.lateral) == pytest.approx(PARAMS.lateral_ff_max_ratio, rel=1e-6)
    # Switched off: along the axis only, as before.
    off = law.LawParams(lateral_ff_gain=0.0)
    state3, _ = _contact_state()[:2]
    meas = _measure_tilted(state3, fn, across, 0.02 * x)
    q3, state3, _ = law.control_step(meas, tgt, state3, off, ROBOT.q_min, ROBOT.q_max, ROBOT.qd_max, DEFAULT_POSTURE)
    tau3 = off.stiffness * (q3 - state3.q_ref)
    axial = ROBOT.jacobian(state3.q_ref).T @ np.concatenate([12.0 * tgt.rot[:, 2], np.zeros(3)])
    np.testing.assert_allclose(tau3, axial, atol=1e-6)


def test_friction_is_not_fed_forward() -> None:
    # Kinetic friction acts along the sliding velocity: that part of the measured force is left
    # out (a normal across the velocity is kept); at rest (static friction) nothing is learned.
    state, tgt, x, y = _contact_state()
    fn, mu = 12.0, 0.3
    v = 0.02 * x
    friction = -mu * fn * x  # on the tool, against the motion
    tilt = -np.tan(np.deg2rad(20.0)) * fn * y
    _, state = _run_tilted(state, tgt, fn, friction + tilt, v, 200)
    np.testing.assert_allclose(state.lateral, -tilt / fn, atol=1e-6)
    # Stuck (not sliding): the estimate holds whatever the tangential force does.
    held = state.lateral.copy()
    _, state = _run_tilted(state, tgt, fn, 5.0 * x + tilt, np.zeros(3), 50)
    np.testing.assert_allclose(state.lateral, held, atol=1e-12)
    # Out of contact it holds too (the next touch-down starts with it).
    _, state, info = _step(state, law.Targets(tgt.p, tgt.rot, 0.0), 0.0)
    assert info.phase == law.Phase.FREE
    np.testing.assert_allclose(state.lateral, held, atol=1e-12)


def test_the_retract_ramps_the_lateral_feedforward_out_without_a_jump() -> None:
    state, tgt, x, y = _contact_state()
    fn = 12.0
    across = -np.tan(np.deg2rad(30.0)) * fn * y
    q_last, state = _run_tilted(state, tgt, fn, across, 0.02 * x, 100)
    state = law.trip(state, "test")
    steps = []
    for _ in range(int(np.ceil(PARAMS.retract_ramp_time / PARAMS.dt)) + 2):
        meas = _measure_tilted(state, fn, across, 0.02 * x)
        q_set, state, info = law.control_step(meas, tgt, state, PARAMS, ROBOT.q_min, ROBOT.q_max, ROBOT.qd_max,
                                              DEFAULT_POSTURE)
        steps.append(np.abs(q_set - q_last).max())
        q_last = q_set
    assert info.phase == law.Phase.FAULT and state.ff_force == 0.0
    # Each step of the ramp takes out at most the share of one retract step of the whole push.
    jac = ROBOT.jacobian(state.q_ref)
    whole = np.abs(np.linalg.lstsq(np.diag(PARAMS.stiffness), jac.T @ np.concatenate(
        [fn * (tgt.rot[:, 2] + state.lateral), np.zeros(3)]), rcond=None)[0]).max()
    assert max(steps) < 0.5 * whole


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
