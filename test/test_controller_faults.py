"""Watchdogs, limits and input checks of the grinding controller, without ROS: the pure
supervisor (robot/safety.py) and control law driving the MuJoCo cell in simulated time.

Each test fails without the behaviour it names: e.g. without the set-point watchdog the arm
keeps pressing 15 N after the stream stops; without the retract ramp a fault steps the joint
set-point by the whole compliance feedforward.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from geo_dmp_ros.core import quaternion as quat
from geo_dmp_ros.robot import control_law as law
from geo_dmp_ros.robot import safety
from geo_dmp_ros.robot.controller import GrindingController
from geo_dmp_ros.robot.kinematics import DEFAULT_POSTURE, RobotModel
from geo_dmp_ros.sim.cell import Cell

DT = 0.008
STEPS = 8  # 1 kHz physics per 125 Hz cycle
XY = (0.6, 0.05)


@pytest.fixture(scope="module")
def cell() -> Cell:
    return Cell("gentle", "disc")


class Loop:
    """The node's cycle in simulated time: sensors at 1 kHz, set-points at 125 Hz while
    ``streaming``, supervisor tick, law step, last gate (what impedance_controller wires up)."""

    def __init__(self, cell: Cell, params: law.LawParams = law.LawParams(),
                 sparams: safety.SafetyParams = safety.SafetyParams()) -> None:
        self.cell = cell
        self.ctl = GrindingController(cell.robot, params)
        self.sup = safety.Supervisor(sparams)
        self.max_step = 1.5 * cell.robot.qd_max * DT
        self.target: tuple[np.ndarray, np.ndarray, float] | None = None
        self.streaming = True
        self.sensors = True
        self.last_cmd: np.ndarray | None = None
        self.log: list[dict] = []

    def run(self, seconds: float, until=None) -> None:
        for _ in range(int(round(seconds / DT))):
            self.cycle()
            if until is not None and until(self):
                return

    def cycle(self) -> None:
        c, sup, ctl = self.cell, self.sup, self.ctl
        t = c.t
        if self.streaming and self.target is not None:
            sup.on_desired_pose(t)
            sup.on_desired_wrench(t)
        fn_d = self.target[2] if self.target is not None else 0.0
        pressing = fn_d > 0 or c.normal_force() > ctl.params.release_force or (
            ctl.state is not None and ctl.state.phase in (law.Phase.APPROACH, law.Phase.CONTACT))
        d = sup.tick(t, pressing, force_asked=fn_d > 0)
        cmd = None
        if d.command:
            if sup.needs_reset:
                ctl.reset(c.q)
            if d.trip:
                ctl.trip(d.trip)
            if self.target is not None and self.streaming and not ctl.in_fault:
                try:
                    ctl.set_targets(*self.target)
                except ValueError:
                    pass  # as the node: refused targets keep the previous ones (update() retracts)
            q_set = ctl.update(c.q, c.wrench(), c.qd)
            cmd = safety.limit_step(q_set, self.last_cmd, self.max_step)
            sup.after_step(ctl.fault)
            self.last_cmd = cmd
        for _ in range(STEPS):
            c.step(cmd if cmd is not None else c.state.q_set, 1)
            if self.sensors:
                sup.on_joint_state(c.t)
                sup.on_wrench(c.t)
        p, r = c.robot.fk_matrix(c.q)
        v = c.robot.jacobian(c.q)[:3] @ c.qd
        self.log.append({"t": c.t, "fn": c.normal_force(), "p": p, "z": r[:, 2], "v": v, "cmd": cmd,
                         "mode": sup.mode})

    def press(self, fn: float = 15.0) -> None:
        p, q = self.cell.pose_above(XY, 0.0)
        self.target = (p, q, fn)
        self.run(2.0)
        assert abs(self.cell.normal_force() - fn) < 1.0, self.cell.normal_force()


def _start(cell: Cell, **sp) -> Loop:
    cell.reset_above(XY, 0.003)
    loop = Loop(cell, sparams=safety.SafetyParams(**sp))
    loop.sup.on_joint_state(cell.t)
    loop.sup.on_wrench(cell.t)
    return loop


def _time_to_safe(log: list[dict], t0: float) -> float | None:
    """Sim seconds from t0 until fn < 1 N and the tool moves away along -z_tool."""
    for e in log:
        if e["t"] >= t0 and e["fn"] < 1.0 and -(e["v"] @ e["z"]) > 1e-3:
            return e["t"] - t0
    return None


def _max_command_step(log: list[dict]) -> float:
    cmds = [e["cmd"] for e in log if e["cmd"] is not None]
    return float(np.abs(np.diff(np.array(cmds), axis=0)).max())


# -- set-point watchdog -----------------------------------------------------------------------
def test_setpoint_stream_stopping_while_pressing_retracts_within_100_ms(cell: Cell) -> None:
    loop = _start(cell)
    loop.press(15.0)
    p_press = cell.tool_pose()[0]
    z = cell.robot.fk_matrix(cell.q)[1][:, 2]
    t_stop = cell.t
    n0 = len(loop.log)
    loop.streaming = False  # the stepper is killed: no more set-points
    loop.run(1.0)
    after = loop.log[n0:]
    t_detect = next(e["t"] for e in after if e["mode"] == safety.Mode.FAULT)
    assert t_detect - t_stop < 0.05 + 3 * DT  # the default 50 ms watchdog, confirmed on 2 ticks
    assert "set-point stream lost" in loop.sup.fault
    safe = _time_to_safe(after, t_detect)
    assert safe is not None and safe < 0.1, safe  # force < 1 N and moving away within 100 ms
    lift = float((p_press - cell.tool_pose()[0]) @ z)
    assert 0.009 < lift < 0.013  # lifted 10 mm along -z_tool, then held
    assert cell.normal_force() < 0.5 and loop.ctl.retract_done
    assert _max_command_step(loop.log[n0 - 5:]) <= 1.5 * cell.robot.qd_max.max() * DT
    # Latched: a stream that comes back is ignored until the reset.
    loop.streaming = True
    loop.run(0.3)
    assert loop.sup.mode == safety.Mode.FAULT and cell.normal_force() < 0.5
    assert loop.sup.reset(cell.t) == ""
    loop.press(15.0)  # usable again without a restart
    assert loop.sup.mode == safety.Mode.RUNNING and loop.sup.events["setpoint_lost_retracts"] == 1


@pytest.mark.parametrize("force_asked, mode", [(True, safety.Mode.FAULT), (False, safety.Mode.HOLDING)])
def test_a_stream_that_asked_for_no_force_ends_rather_than_is_lost(force_asked: bool, mode: safety.Mode) -> None:
    """Contact felt throughout; the stream goes silent. Asking for force, that is a lost stream:
    retract. Asking for 0 N (a pass's unloaded end, a hover stream lifting off the part), it is
    an end: hold (seen in a coverage: the next pass's lift-off stalled 0.3 s with the tool still
    on the part, and the controller retracted, 'no grind/desired_pose for 305 ms while pressing')."""
    sup = safety.Supervisor(safety.SafetyParams())
    for k in range(200):
        t = k * DT
        sup.on_joint_state(t)
        sup.on_wrench(t)
        if k < 100:  # the stream runs for 0.1 s, then stops
            sup.on_desired_pose(t)
            sup.on_desired_wrench(t)
        sup.tick(t, pressing=True, force_asked=force_asked)
    assert sup.mode == mode, (sup.mode, sup.fault)
    assert sup.events["setpoint_lost_retracts"] == int(force_asked)
    assert sup.events["setpoint_stream_ends"] == int(not force_asked)
    assert ("set-point stream lost" in sup.fault) == force_asked


def test_setpoint_stream_ending_in_free_space_holds_the_pose(cell: Cell) -> None:
    loop = _start(cell)
    p, q = cell.pose_above(XY, 0.02)
    loop.target = (p, q, 0.0)
    loop.run(1.0)
    loop.streaming = False
    loop.run(0.5)
    assert loop.sup.mode == safety.Mode.HOLDING and loop.sup.fault == ""
    assert np.linalg.norm(cell.tool_pose()[0] - p) < 5e-4  # held where it was sent, no lift
    # A new stream takes over without a reset.
    p2 = p + np.array([0.0, 0.01, 0.0])
    loop.target = (p2, q, 0.0)
    loop.streaming = True
    loop.run(1.0)
    assert loop.sup.mode == safety.Mode.RUNNING
    assert np.linalg.norm(cell.tool_pose()[0] - p2) < 5e-4


def test_one_off_set_point_is_not_watched() -> None:
    sup = safety.Supervisor(safety.SafetyParams())
    sup.on_joint_state(0.0)
    sup.on_wrench(0.0)
    sup.on_desired_pose(0.0)  # one message is not a stream
    for k in range(1, 30):
        t = k * DT
        sup.on_joint_state(t)
        sup.on_wrench(t)
        assert sup.tick(t, pressing=True).trip == ""
    assert sup.mode == safety.Mode.RUNNING


# -- sensor watchdog --------------------------------------------------------------------------
def _feed(sup: safety.Supervisor, t0: float, t1: float, joints: bool = True, wrench: bool = True,
          pressing: bool = False) -> list[safety.Decision]:
    out = []
    t = t0
    while t < t1 - 1e-9:
        for k in range(8):
            tk = t + k * 0.001
            if joints:
                sup.on_joint_state(tk)
            if wrench:
                sup.on_wrench(tk)
        t += DT
        out.append(sup.tick(t, pressing))
    return out


@pytest.mark.parametrize("lost", ["joints", "wrench"])
def test_sensor_gap_stops_commands_then_rides_through(lost: str) -> None:
    sup = safety.Supervisor(safety.SafetyParams())
    assert all(d.command for d in _feed(sup, 0.0, 1.0)[1:])
    kw = {"joints": lost != "joints", "wrench": lost != "wrench"}
    during = _feed(sup, 1.0, 1.2, **kw)
    # Commands stop once the stream is 50 ms old (confirmed on two ticks) and stay off.
    first_off = next(i for i, d in enumerate(during) if not d.command)
    assert first_off * DT <= 0.05 + 2 * DT
    assert not any(d.command for d in during[first_off:])
    assert sup.mode == safety.Mode.SENSOR_LOST and ("joint_states" if lost == "joints" else "ft_sensor") in sup.fault
    # Back within sensor_recovery (0.5 s): carries on where it was, the gap is counted.
    back = _feed(sup, 1.2, 1.4)
    assert back[-1].command and sup.mode == safety.Mode.RUNNING and sup.events["sensor_gaps"] == 1


def test_long_sensor_loss_while_pressing_latches_until_reset() -> None:
    sup = safety.Supervisor(safety.SafetyParams())
    _feed(sup, 0.0, 0.5, pressing=True)
    _feed(sup, 0.5, 1.2, joints=False, pressing=True)
    assert sup.mode == safety.Mode.SENSOR_FAULT and "while pressing" in sup.fault
    assert "cannot reset" in sup.reset(1.2)  # nothing fresh to restart from
    back = _feed(sup, 1.2, 1.5, pressing=True)
    assert not any(d.command for d in back)  # latched: still silent with fresh sensors
    assert sup.reset(1.5) == "" and sup.needs_reset
    assert _feed(sup, 1.5, 1.6)[-1].command and sup.mode == safety.Mode.RUNNING


def test_long_sensor_loss_while_idle_restarts_from_the_measured_joints() -> None:
    # E.g. the driver restarted while the controller only held a pose: no latch, a fresh start.
    sup = safety.Supervisor(safety.SafetyParams())
    _feed(sup, 0.0, 0.5)
    sup.after_step("")
    assert not sup.needs_reset
    lost = _feed(sup, 0.5, 2.0, joints=False, wrench=False)
    assert not any(d.command for d in lost[7:]) and sup.mode == safety.Mode.SENSOR_LOST
    back = _feed(sup, 2.0, 2.1)
    assert back[-1].command and sup.mode == safety.Mode.RUNNING and sup.needs_reset
    assert sup.last_gap > 1.0 and sup.events["sensor_faults"] == 0


def test_a_late_tick_does_not_trip() -> None:
    # The controller itself stalled 80 ms: its first tick sees old data (callbacks not run
    # yet), the next one fresh data. One stale tick is not enough (confirm_ticks = 2).
    sup = safety.Supervisor(safety.SafetyParams())
    _feed(sup, 0.0, 0.5)
    d = sup.tick(0.58, pressing=True)
    assert not d.command  # nothing fresh to act on this cycle
    sup.on_joint_state(0.581)
    sup.on_wrench(0.581)
    assert sup.tick(0.582, pressing=True).command and sup.mode == safety.Mode.RUNNING


def test_disable_and_enable() -> None:
    sup = safety.Supervisor(safety.SafetyParams())
    _feed(sup, 0.0, 0.2)
    assert sup.set_enabled(False, 0.2) == ""
    assert not any(d.command for d in _feed(sup, 0.2, 0.4)) and sup.mode == safety.Mode.DISABLED
    sup.request_trip("x")
    assert sup.set_enabled(True, 0.4) == "" and sup.needs_reset
    d = _feed(sup, 0.4, 0.5)
    assert d[-1].command and d[-1].trip == "" and sup.mode == safety.Mode.RUNNING


# -- limits -----------------------------------------------------------------------------------
def test_over_force_trips_a_smooth_retract(cell: Cell) -> None:
    loop = _start(cell)
    loop.press(15.0)
    n0 = len(loop.log)
    t0 = cell.t
    loop.ctl.params = replace(loop.ctl.params, max_force=12.0)  # the limit drops below the force
    loop.run(0.6)
    assert loop.sup.mode == safety.Mode.FAULT and "above the limit 12 N" in loop.sup.fault
    safe = _time_to_safe(loop.log[n0:], t0)
    assert safe is not None and safe < 0.1
    # No set-point jump: the feedforward (about 4 mm of compliance at 15 N) ramps out.
    assert _max_command_step(loop.log[n0 - 2:]) < 0.5 * cell.robot.qd_max.min() * DT


def test_fault_retract_ramps_the_feedforward_and_lifts() -> None:
    robot = RobotModel("disc")
    p, r = robot.fk_matrix(DEFAULT_POSTURE)
    params = law.LawParams()
    state = law.LawState(q_ref=DEFAULT_POSTURE.copy(), phase=law.Phase.CONTACT, contact_time=5.0, ff_force=20.0)
    state = law.trip(state, "watchdog")
    assert state.phase == law.Phase.FAULT and state.fault_ff == 20.0
    tgt = law.Targets(p + np.array([0.05, 0, 0]), r, 10.0)  # ignored
    ffs, lifts = [], []
    for _ in range(40):
        p_ref, r_ref, j_ref = robot.fk_jacobian(state.q_ref)
        meas = law.Measured(state.q_ref, p_ref, r_ref, 0.0, np.zeros(3), p_ref, r_ref, j_ref)
        _, state, info = law.control_step(meas, tgt, state, params, robot.q_min, robot.q_max,
                                          robot.qd_max, DEFAULT_POSTURE)
        ffs.append(state.ff_force)
        lifts.append(state.lift)
    n_ramp = int(np.ceil(params.retract_ramp_time / params.dt))
    assert ffs[n_ramp] == 0.0 and all(a >= b for a, b in zip(ffs, ffs[1:]))
    assert lifts[-1] == pytest.approx(params.lift_distance)
    assert law.is_safe(state, params) and info.fault == "watchdog"
    p_end, _ = robot.fk_matrix(state.q_ref)
    assert (p - p_end) @ r[:, 2] == pytest.approx(params.lift_distance, rel=1e-2)
    assert np.linalg.norm(p_end - p - ((p_end - p) @ r[:, 2]) * r[:, 2]) < 1e-4  # straight back


def test_measured_tcp_speed_trips_a_retract() -> None:
    robot = RobotModel("disc")
    state = law.initial_state(DEFAULT_POSTURE)
    p, r, j = robot.fk_jacobian(DEFAULT_POSTURE)
    tgt = law.Targets(p, r, 0.0)
    for speed, tripped in ((0.4, False), (0.6, True)):
        meas = law.Measured(DEFAULT_POSTURE, p, r, 0.0, np.zeros(3), p, r, j, np.array([speed, 0, 0]))
        _, new, info = law.control_step(meas, tgt, state, law.LawParams(), robot.q_min, robot.q_max,
                                        robot.qd_max, DEFAULT_POSTURE)
        assert (new.phase == law.Phase.FAULT) == tripped
    assert "TCP speed 0.60 m/s" in info.fault


def test_a_fast_set_point_stream_is_detected() -> None:
    for v, fast in ((0.1, False), (0.45, False), (1.0, True)):
        mon = safety.SpeedMonitor(0.03)
        speeds = []
        for k in range(20):
            t, pos = k * 0.001, np.array([0.6 + v * k * 0.001, 0.0, 0.3])
            s = mon.speed_if(t, pos)
            if s is not None:
                speeds.append(s)
            mon.add(t, pos)
        assert speeds and (max(speeds) > 0.5) == fast, (v, max(speeds))


def test_speed_trip_through_the_supervisor(cell: Cell) -> None:
    loop = _start(cell)
    loop.press(15.0)
    loop.sup.request_trip("desired pose stream moves at 1.0 m/s", "speed_trips")
    t0 = cell.t
    loop.run(0.3)
    assert loop.sup.mode == safety.Mode.FAULT and loop.sup.events["speed_trips"] == 1
    safe = _time_to_safe(loop.log[-int(0.3 / DT):], t0)
    assert safe is not None and safe < 0.1


def test_targets_made_invalid_by_a_parameter_change_retract() -> None:
    robot = RobotModel("disc")
    ctl = GrindingController(robot)
    ctl.reset(DEFAULT_POSTURE)
    p, q = robot.fk(DEFAULT_POSTURE)
    ctl.set_targets(p, q, 30.0)
    ctl.params = replace(ctl.params, max_force=20.0)
    ctl.update(DEFAULT_POSTURE, np.zeros(6))
    assert ctl.in_fault and "targets refused" in ctl.fault


# -- the last gate ----------------------------------------------------------------------------
def test_last_gate_limits_each_joint_step_and_refuses_nan() -> None:
    prev = np.zeros(7)
    step = np.full(7, 0.01)
    out = safety.limit_step(np.full(7, 0.5), prev, step)
    np.testing.assert_allclose(out, 0.01)
    np.testing.assert_allclose(safety.limit_step(np.full(7, 0.005), prev, step), 0.005)
    np.testing.assert_allclose(safety.limit_step(np.full(7, 0.5), None, step), 0.5)
    with pytest.raises(ValueError, match="finite"):
        safety.limit_step(np.array([np.nan] * 7), prev, step)


# -- input checks -----------------------------------------------------------------------------
P = safety.SafetyParams()
POS = np.array([0.6, 0.05, 0.25])
Q = quat.from_axis_angle([1.0, 0.0, 0.0], np.pi)
NOW = 1000.0


def _reason(fn, *args) -> str:
    with pytest.raises(safety.Rejected) as exc:
        fn(*args)
    assert str(exc.value)  # a message that says what was expected
    return exc.value.reason


def test_desired_pose_checks() -> None:
    ok = safety.check_desired_pose
    last = (POS, Q)
    p, q = ok(POS + 0.01, Q * (1 + 5e-4), "world", NOW - 0.1, NOW, "world", P, last)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert ok(POS, Q, "world", 0.0, NOW, "world", P, last)  # unstamped: accepted
    assert _reason(ok, [np.nan, 0, 0], Q, "world", 0.0, NOW, "world", P) == "nonfinite"
    assert _reason(ok, POS, [np.inf, 0, 0, 0], "world", 0.0, NOW, "world", P) == "nonfinite"
    assert _reason(ok, POS, Q * 1.002, "world", 0.0, NOW, "world", P) == "quaternion"
    assert _reason(ok, POS, [0, 0, 0, 0], "world", 0.0, NOW, "world", P) == "quaternion"
    assert _reason(ok, POS, Q, "base_link", 0.0, NOW, "world", P) == "frame"
    assert _reason(ok, POS, Q, "", 0.0, NOW, "world", P) == "frame"
    assert _reason(ok, POS, Q, "world", NOW - 0.6, NOW, "world", P) == "stale_stamp"
    assert _reason(ok, POS, Q, "world", NOW + 0.6, NOW, "world", P) == "stale_stamp"
    assert _reason(ok, [0.6, 0.0, -0.2], Q, "world", 0.0, NOW, "world", P) == "workspace"
    assert _reason(ok, [0.0, 0.0, 0.5], Q, "world", 0.0, NOW, "world", P) == "workspace"
    assert _reason(ok, POS + [0.06, 0, 0], Q, "world", 0.0, NOW, "world", P, last) == "jump"
    turned = quat.multiply(Q, quat.from_axis_angle([0, 0, 1], np.deg2rad(25)))
    assert _reason(ok, POS, turned, "world", 0.0, NOW, "world", P, last) == "jump"
    assert ok(POS, -Q, "world", 0.0, NOW, "world", P, last)[1] @ Q > 0  # same rotation, other sign
    assert _reason(ok, POS[:2], Q, "world", 0.0, NOW, "world", P) == "malformed"
    assert _reason(ok, POS, Q[:3], "world", 0.0, NOW, "world", P) == "malformed"


def test_desired_and_measured_wrench_checks() -> None:
    df = safety.check_desired_force
    frames = ("tool_disc_tcp", "tool")
    assert df([0, 0, 15.0, 0, 0, 0], "tool", 0.0, NOW, frames, 60.0, P) == 15.0
    assert df([0, 0, 0.0, 0, 0, 0], "tool_disc_tcp", NOW, NOW, frames, 60.0, P) == 0.0
    for fz in (-1.0, 60.0, 500.0):
        assert _reason(df, [0, 0, fz, 0, 0, 0], "tool", 0.0, NOW, frames, 60.0, P) == "force_range"
    assert _reason(df, [0, 0, np.nan, 0, 0, 0], "tool", 0.0, NOW, frames, 60.0, P) == "nonfinite"
    assert _reason(df, [0, 0, 5, 0, np.inf, 0], "tool", 0.0, NOW, frames, 60.0, P) == "nonfinite"
    assert _reason(df, [0, 0, 5, 0, 0, 0], "world", 0.0, NOW, frames, 60.0, P) == "frame"
    assert _reason(df, [0, 0, 5, 0, 0, 0], "tool", NOW - 1.0, NOW, frames, 60.0, P) == "stale_stamp"
    mw = safety.check_measured_wrench
    assert mw(np.zeros(6), "ft_sensor", NOW, NOW, "ft_sensor", P).shape == (6,)
    assert _reason(mw, [np.nan] * 6, "ft_sensor", 0.0, NOW, "ft_sensor", P) == "nonfinite"
    assert _reason(mw, np.zeros(6), "tool", 0.0, NOW, "ft_sensor", P) == "frame"
    assert _reason(mw, np.zeros(6), "ft_sensor", NOW - 2.0, NOW, "ft_sensor", P) == "stale_stamp"


def test_rejections_are_counted_per_topic_and_reason() -> None:
    counter = safety.RejectionCounter()
    for reason in ("nonfinite", "nonfinite", "frame"):
        counter.add("grind/desired_pose", safety.Rejected(reason, "x"))
    counter.add("grind/desired_wrench", safety.Rejected("force_range", "y"))
    assert counter.flat() == {"grind/desired_pose.frame": 1, "grind/desired_pose.nonfinite": 2,
                              "grind/desired_wrench.force_range": 1}
    assert counter.total == 4 and counter.last == "grind/desired_wrench: y"
    with pytest.raises(KeyError):
        safety.Rejected("bogus", "z")


@pytest.mark.parametrize("bad", [
    {"sensor_timeout": 0.0}, {"setpoint_timeout": -0.05}, {"max_stamp_age": float("nan")},
    {"sensor_recovery": 0.01}, {"confirm_ticks": 0}, {"max_jump": 0.0},
    {"workspace_min": np.array([1.0, 0.0, 0.0]), "workspace_max": np.array([0.5, 1.0, 1.0])},
    {"workspace_min": np.array([0.0, 0.0])}])
def test_bad_safety_params_are_refused(bad: dict) -> None:
    with pytest.raises(ValueError, match="SafetyParams"):
        safety.SafetyParams(**bad)


@pytest.mark.parametrize("bad", [{"retract_speed": 0.0}, {"retract_ramp_time": -1.0}, {"lift_distance": 0.5},
                                 {"max_cartesian_speed": 0.0}, {"release_force": 3.0}])
def test_bad_law_params_are_refused(bad: dict) -> None:
    with pytest.raises(ValueError, match="LawParams"):
        law.LawParams(**bad)
