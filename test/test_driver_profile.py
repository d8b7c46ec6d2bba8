"""Driver profiles without ROS: joint-name maps, the wrench frame from the URDF, refusals that
name what is missing; the joint-torque estimate and the controller's correction of it."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from geo_dmp_ros.robot import model as desc
from geo_dmp_ros.robot.driver_profile import DriverProfile, wrench_transform
from geo_dmp_ros.robot.force_estimate import EstimateCorrection, EstimateParams
from geo_dmp_ros.robot.kinematics import RobotModel
from geo_dmp_ros.sim.wrench_estimate import EstimatedWrench, dead_zone

ROOT = Path(__file__).resolve().parents[1]
LBR = ROOT / "config" / "profiles" / "lbr_fri_ros2_stack.yaml"
LBR_NAMES = tuple(f"lbr_A{i}" for i in range(1, 8))


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel("disc")


def _lbr(robot: RobotModel, sign: float = 1.0) -> DriverProfile:
    return DriverProfile(name="lbr", joint_names=LBR_NAMES, wrench_frame="lbr_link_ee", wrench_frame_is="iiwa_flange",
                         wrench_sign=sign, command_type="float64_multi_array").bind(robot)


def test_joint_names_map_in_the_model_order_and_a_missing_one_is_named():
    prof = DriverProfile(joint_names=LBR_NAMES)
    shuffled = ["lbr_A3", "lbr_A1", "lbr_A2", "lbr_A7", "lbr_A5", "lbr_A6", "lbr_A4"]
    values = [3.0, 1.0, 2.0, 7.0, 5.0, 6.0, 4.0]
    assert prof.model_order(shuffled, values).tolist() == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    assert prof.model_order([], [1, 2, 3, 4, 5, 6, 7]).tolist() == [1, 2, 3, 4, 5, 6, 7]  # Float64MultiArray
    with pytest.raises(ValueError, match="'lbr_A4' missing"):
        prof.model_order(shuffled[:6] + ["iiwa_joint_4"], values)
    with pytest.raises(ValueError, match="NaN"):
        prof.model_order([], [0, 0, float("nan"), 0, 0, 0, 0])


def test_a_profile_with_a_missing_joint_or_an_unknown_frame_is_refused_with_the_name(robot):
    with pytest.raises(ValueError, match="1 joint name.s. missing"):
        DriverProfile(joint_names=LBR_NAMES[:6])
    with pytest.raises(ValueError, match="command_type"):
        DriverProfile(command_type="trajectory")
    with pytest.raises(ValueError, match="'lbr_link_ee' not in the robot model"):
        DriverProfile(wrench_frame="lbr_link_ee", wrench_frame_is="lbr_link_ee").bind(robot)
    with pytest.raises(ValueError, match="move against each other"):
        wrench_transform(robot, "iiwa_link_3", desc.FT_FRAME)


def test_the_flange_wrench_is_the_sensor_wrench_moved_by_the_urdf_transform(robot):
    prof = _lbr(robot)
    # A pure normal force on the tool, in the sensor frame, about its origin.
    w_sensor = np.array([0.0, 0.0, -15.0, 0.0, 0.0, 0.0])
    w_flange = prof.wrench_from_sensor(w_sensor)
    assert np.allclose(prof.wrench_to_sensor(w_flange), w_sensor)
    # Force magnitude is kept; the flange and the sensor are rigid, offsets give torques r x f.
    assert np.linalg.norm(w_flange[:3]) == pytest.approx(15.0)
    (p_f, r_f), (p_s, r_s) = robot.placements(np.zeros(7), ("iiwa_flange", desc.FT_FRAME))
    f_world = r_s @ w_sensor[:3]
    assert np.allclose(r_f @ w_flange[:3], f_world)
    torque_world = np.cross(p_s - p_f, f_world)  # about the flange's origin
    assert np.allclose(r_f @ w_flange[3:], torque_world, atol=1e-9)
    # The opposite sign convention flips the whole wrench.
    assert np.allclose(_lbr(robot, -1.0).wrench_from_sensor(w_sensor), -w_flange)


def test_the_shipped_lbr_profile_names_the_driver_and_its_rate():
    text = yaml.safe_load(LBR.read_text())
    both = text["/**"]["ros__parameters"]
    assert tuple(both["driver_joint_names"]) == LBR_NAMES
    assert both["joint_states_topic"] == "/lbr/joint_states"
    assert both["command_topic"] == "/lbr/forward_position_controller/commands"
    assert both["sensor_frame"] == "lbr_link_ee" and both["command_type"] == "float64_multi_array"
    ctl = text["/**/impedance_controller"]["ros__parameters"]
    bridge = text["/**/sim_bridge"]["ros__parameters"]
    assert ctl["rate"] == 100.0 and 1000 / bridge["state_divider"] == ctl["rate"]
    assert bridge["lockstep_steps"] == bridge["state_divider"]
    assert ctl["contact_force"] > max(ctl["estimate_threshold"][:3])


def test_the_estimate_lags_has_a_dead_zone_and_drifts():
    est = EstimatedWrench(0.001, cutoff_hz=10.0, drift=0.0, noise=0.0)
    step = np.array([0.0, 0.0, -20.0, 0.0, 0.0, 0.0])
    readings = []
    for _ in range(200):
        est.step(step)
        readings.append(est.reading()[2])
    # First order at 10 Hz: 63 % of the (dead-zoned) step after one time constant, 15.9 ms.
    assert readings[15] == pytest.approx(-(20.0 * (1 - np.exp(-2 * np.pi * 10 * 0.016)) - 2.0), abs=0.3)
    assert readings[-1] == pytest.approx(-18.0, abs=0.01)  # the 2 N dead zone
    assert dead_zone([1.5, -2.5, 0.0, 0.4, 0.6, -0.2], [2, 2, 2, 0.5, 0.5, 0.5]).tolist() == \
        pytest.approx([0.0, -0.5, 0.0, 0.0, 0.1, 0.0])
    drifting = EstimatedWrench(0.001, drift=0.5, noise=0.0, threshold=np.zeros(6), seed=3)
    for _ in range(10_000):
        drifting.step(np.zeros(6))
    assert 0.05 < np.abs(drifting.reading()[:3]).max() < 5.0  # ~0.5 N/sqrt(s) over 10 s


def test_the_correction_captures_the_bias_before_contact_and_undoes_the_dead_zone():
    corr = EstimateCorrection(EstimateParams(bias_time=0.1, settle=0.5))
    bias = np.array([0.0, 0.0, 3.0, 0.0, 0.0, 0.0])  # reads +1 N (3 N less the 2 N dead zone) in the air
    t = 0.0
    for _ in range(100):  # 1 s in the air, nothing asked
        t += 0.01
        out = corr.correct(dead_zone(bias, corr.params.threshold), t, force_asked=False)
    assert out[2] == pytest.approx(0.0, abs=0.01)
    # Pressing 15 N (the environment pushes along -z): the estimate reads -15 + 3 less the dead zone.
    for _ in range(50):
        t += 0.01
        out = corr.correct(dead_zone(bias + [0, 0, -15.0, 0, 0, 0], corr.params.threshold), t, force_asked=True)
    assert out[2] == pytest.approx(-15.0, abs=0.01)  # the bias frozen while pressing
    with pytest.raises(ValueError, match="threshold"):
        EstimateParams(threshold=(2.0, 2.0))
